"""Regime charts: the attractors on a grid over (omega, parameter), three chains per
parameter value so that coexisting attractors show.

Every cell is integrated past its transient and classified the way ``geardyn bifurcation``
does it (:func:`geardyn.analysis.poincare.record_attractor`,
:func:`geardyn.analysis.classify.classify`: period-n, quasi-periodic, chaotic by the largest
Lyapunov exponent; the impact regime of the first element). The chains of one parameter
value ``p_j``:

* ``static``: every omega from the static equilibrium at rest (independent cells);
* ``up``: the final state (at ``tau = k T``) of one omega is the initial state of the next,
  from the smallest omega to the largest, like a slow run-up that follows one attractor
  until it disappears;
* ``down``: the same from the largest omega to the smallest.

Where the chains differ, attractors coexist. A cell whose integration blows up is recorded
as ``unbounded`` and its chain goes on from the static equilibrium.

Chunks (:mod:`geardyn.sweeps`): a ``static`` chunk is several omegas of one ``p_j``; a chain
is a sequence of chunks of consecutive omegas, each starting from the final state of the
one before (the runner's ``successors``). Chunk sizes come from the problem alone (about
:data:`CHUNK_STEPS` integration steps each), never from the worker count, so a resumed run
finds the same chunks; the results depend neither on the executor nor on interruptions.
The integrator is named (:mod:`geardyn.analysis.recording`): another one plugs in there.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from geardyn.analysis.classify import ClassifyOptions, Motion, classify
from geardyn.analysis.poincare import RecordSettings, steps_and_samples
from geardyn.analysis.recording import check_integrator, default_integrator
from geardyn.errors import IntegrationError, require

CHAINS = ("static", "up", "down")
#: what a cell can be (the chart's colour classes come from these and the period)
MOTIONS = ("periodic", "quasi-periodic", "chaotic", "unbounded")
#: integration steps per chunk aimed at (about 0.2-0.5 s on one core with Newmark)
CHUNK_STEPS = 30_000_000


@dataclass(frozen=True)
class ChartPlan:
    """Everything that determines a regime chart (its :meth:`identity`).

    ``problem``: the resolved :class:`~geardyn.io.config.Problem`; ``param``: a gear
    parameter (SI units) or a config key path; ``omegas`` (user frequency: ``w1/w0`` of a
    gear pair, ``W`` of a generic system) and ``values`` (of ``param``) span the grid;
    ``chains`` a subset of :data:`CHAINS`; ``integrator`` a name of
    :data:`geardyn.analysis.recording.RECORDERS` (default
    :func:`~geardyn.analysis.recording.default_integrator` of the first value's system).
    """

    problem: Any
    param: str
    omegas: tuple[float, ...]
    values: tuple[float, ...]
    settings: RecordSettings = field(default_factory=RecordSettings)
    classify: ClassifyOptions = field(default_factory=ClassifyOptions)
    chains: tuple[str, ...] = CHAINS
    integrator: str | None = None
    omegas_per_chunk: int | None = None

    def __post_init__(self) -> None:
        require(len(self.omegas) >= 1 and len(self.values) >= 1, "grid",
                "at least one omega and one parameter value", (self.omegas, self.values))
        for w in self.omegas:
            require(math.isfinite(w) and w > 0, "omega", "finite numbers > 0", w)
        require(all(math.isfinite(v) for v in self.values), "values", "finite numbers",
                self.values)
        require(len(self.chains) >= 1 and all(c in CHAINS for c in self.chains), "chains",
                f"a subset of {', '.join(CHAINS)}", self.chains)
        system = self.system(0)[0]
        if self.integrator is None:
            object.__setattr__(self, "integrator", default_integrator(system))
        check_integrator(self.integrator, system)
        if self.omegas_per_chunk is None:
            object.__setattr__(self, "omegas_per_chunk", default_chunking(self))
        require(isinstance(self.omegas_per_chunk, int) and self.omegas_per_chunk >= 1,
                "chunk_size", "an integer >= 1", self.omegas_per_chunk)

    def identity(self) -> dict[str, Any]:
        return {"param": self.param, "omegas": list(self.omegas), "values": list(self.values),
                "parameters": self.problem.parameters(),
                "settings": self.settings.as_dict(), "classify": self.classify.as_dict(),
                "chains": list(self.chains), "integrator": self.integrator,
                "omegas_per_chunk": self.omegas_per_chunk}

    def system(self, j: int) -> tuple[Any, Any]:
        """``(System, FrequencyMap)`` at parameter value ``values[j]``."""
        from geardyn.studies.parameters import variant

        return variant(self.problem, {self.param: self.values[j]})

    def order(self, chain: str) -> list[int]:
        """Omega indices in the order a chain visits them."""
        idx = sorted(range(len(self.omegas)), key=lambda i: (self.omegas[i], i))
        return idx[::-1] if chain == "down" else idx

    def blocks(self, chain: str) -> list[tuple[int, ...]]:
        order = self.order(chain)
        k = self.omegas_per_chunk
        return [tuple(order[i:i + k]) for i in range(0, len(order), k)]

    def n_chunks(self) -> int:
        per = -(-len(self.omegas) // self.omegas_per_chunk)
        return per * len(self.values) * len(self.chains)

    def n_cells(self) -> int:
        return len(self.omegas) * len(self.values) * len(self.chains)

    def tasks(self) -> list[Any]:
        """Every ``static`` chunk and the first chunk of every chain."""
        from geardyn.sweeps.runner import Task

        out = []
        for j in range(len(self.values)):
            for chain in self.chains:
                blocks = self.blocks(chain)
                first = blocks if chain == "static" else blocks[:1]
                for b, block in enumerate(first):
                    out.append(Task(chunk_key(j, chain, b), ChartChunk(self, j, chain, b,
                                                                        block, None)))
        return out

    def successors(self, task: Any, result: list[MapCell]) -> list[Any]:
        """The next chunk of an ``up``/``down`` chain, from the last cell's final state."""
        from geardyn.sweeps.runner import Task

        c = task.payload
        if c.chain == "static":
            return []
        blocks = self.blocks(c.chain)
        if c.block + 1 >= len(blocks):
            return []
        last = result[-1]
        state = None if last.motion.motion == "unbounded" else (last.x_final, last.v_final)
        return [Task(chunk_key(c.j, c.chain, c.block + 1),
                     ChartChunk(self, c.j, c.chain, c.block + 1, blocks[c.block + 1], state))]


def chunk_key(j: int, chain: str, block: int) -> str:
    return f"p{j:04d}-{chain}-b{block:04d}"


def default_chunking(plan: ChartPlan) -> int:
    """Omegas per chunk: about :data:`CHUNK_STEPS` steps at the grid's costliest corner."""
    worst = 1
    for j in {0, len(plan.values) - 1}:
        system, fmap = plan.system(j)
        W = fmap.base(min(plan.omegas))
        nsp, _ = steps_and_samples(system, W, plan.settings)
        worst = max(worst, nsp * (plan.settings.transient + plan.settings.record))
    return int(max(1, min(len(plan.omegas), CHUNK_STEPS // worst)))


@dataclass(frozen=True)
class ChartChunk:
    """One task: omegas ``indices`` (in chain order) of parameter value ``j``; ``state``
    the initial state carried from the chain's previous chunk (``None``: static)."""

    plan: ChartPlan
    j: int
    chain: str
    block: int
    indices: tuple[int, ...]
    state: tuple[np.ndarray, np.ndarray] | None


@dataclass(frozen=True)
class MapCell:
    """One (omega, parameter value, chain): the classification and the final state."""

    i: int
    j: int
    chain: str
    W: float
    motion: Motion
    x_final: np.ndarray
    v_final: np.ndarray
    steps: int
    wall_time: float = field(default=0.0, compare=False)
    error: str = ""
    #: half the peak-to-peak of q over the recorded window: which attractor (coexisting ones
    #: of one class differ in it)
    amplitude: float = math.nan


def unbounded(message: str) -> Motion:
    return Motion(motion="unbounded", period=None, settled=False, return_distance=math.inf,
                  return_period=0, lyapunov=math.nan, lyapunov_per_period=math.nan,
                  impact="", flank="", impacts=(), peaks=(), peak_amplitudes=(),
                  broadband=math.nan)


def compute_chunk(task: ChartChunk) -> list[MapCell]:
    """The task function: every cell of the chunk, in chain order (runs in a worker)."""
    from geardyn.analysis.recording import recorder
    from geardyn.studies.diagram import initial_state

    plan = task.plan
    record = recorder(plan.integrator)
    system, fmap = plan.system(task.j)
    out = []
    state = task.state
    for i in task.indices:
        W = float(fmap.base(plan.omegas[i]))
        x0, v0 = state if state is not None else initial_state(system, W, 0)
        try:
            rec = record(system, W, x0, v0, plan.settings)
        except IntegrationError as exc:  # a blow-up ends the cell, not the chart
            n = system.n_dof
            out.append(MapCell(i, task.j, task.chain, W, unbounded(str(exc)), np.full(n, np.nan),
                               np.full(n, np.nan), 0, 0.0, str(exc)))
            state = None
            continue
        x, v = rec.final_state
        amplitude = 0.5 * (float(rec.q.max()) - float(rec.q.min()))
        out.append(MapCell(i, task.j, task.chain, W, classify(rec, plan.classify), x, v,
                           rec.steps, rec.wall_time, "", amplitude))
        state = (x, v) if task.chain != "static" else None
    return out


# -- chunk encoding (exact round trip through the store) --------------------------------------

_FLOATS = ("lyapunov", "lyapunov_per_period", "return_distance", "broadband")


def encode_cells(cells: Sequence[MapCell]) -> tuple[dict[str, np.ndarray], dict]:
    arrays = {
        "i": np.array([c.i for c in cells], dtype=np.int64),
        "j": np.array([c.j for c in cells], dtype=np.int64),
        "W": np.array([c.W for c in cells]),
        "x_final": np.stack([c.x_final for c in cells]),
        "v_final": np.stack([c.v_final for c in cells]),
        "steps": np.array([c.steps for c in cells], dtype=np.int64),
        "amplitude": np.array([c.amplitude for c in cells], dtype=float),
        **{k: np.array([getattr(c.motion, k) for c in cells], dtype=float) for k in _FLOATS},
    }
    meta = {"chain": cells[0].chain if cells else "",
            "cells": [{k: v for k, v in c.motion.as_dict().items() if k not in _FLOATS}
                      | {"error": c.error} for c in cells],
            "wall_time": float(sum(c.wall_time for c in cells))}
    return arrays, meta


def decode_cells(arrays: Mapping[str, np.ndarray], meta: Mapping[str, Any]) -> list[MapCell]:
    out = []
    n = max(1, len(meta["cells"]))
    for k, info in enumerate(meta["cells"]):
        motion = Motion(
            motion=info["motion"], period=info["period"], settled=bool(info["settled"]),
            return_distance=float(arrays["return_distance"][k]),
            return_period=int(info["return_period"]), lyapunov=float(arrays["lyapunov"][k]),
            lyapunov_per_period=float(arrays["lyapunov_per_period"][k]),
            impact=info["impact"], flank=info["flank"],
            impacts=tuple(tuple(t) for t in info["impacts"]),
            peaks=tuple(float(p) for p in info["peaks"]),
            peak_amplitudes=tuple(float(a) for a in info["peak_amplitudes"]),
            broadband=float(arrays["broadband"][k]))
        out.append(MapCell(int(arrays["i"][k]), int(arrays["j"][k]), meta["chain"],
                           float(arrays["W"][k]), motion, arrays["x_final"][k].copy(),
                           arrays["v_final"][k].copy(), int(arrays["steps"][k]),
                           float(meta.get("wall_time", 0.0)) / n, info.get("error", ""),
                           float(arrays["amplitude"][k])))
    return out


# -- running ---------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ChartOutcome:
    """The cells of a finished (or stopped) chart, in (chain, parameter, omega) order, and
    the sweep's status and message (:class:`~geardyn.sweeps.runner.SweepOutcome`)."""

    plan: ChartPlan
    cells: tuple[MapCell, ...]
    status: Any
    message: str
    computed: int
    signal: str | None = None
    compute_s: float = 0.0

    def grid(self, chain: str, what: str = "label") -> np.ndarray:
        """``(values, omegas)`` array of a cell property for one chain: ``label``
        (``period-n`` / ``quasi-periodic`` / ``chaotic`` / ``unbounded``), ``impact``,
        ``period`` (0 where not periodic), ``lyapunov``; empty cells are ``""``/NaN."""
        shape = (len(self.plan.values), len(self.plan.omegas))
        numeric = what in ("period", "lyapunov", "lyapunov_per_period", "amplitude")
        out = np.full(shape, np.nan) if numeric else np.full(shape, "", dtype=object)
        for c in self.cells:
            if c.chain != chain:
                continue
            if what == "label":
                out[c.j, c.i] = c.motion.label
            elif what == "period":
                out[c.j, c.i] = c.motion.period or 0
            elif what == "amplitude":
                out[c.j, c.i] = c.amplitude
            else:
                out[c.j, c.i] = getattr(c.motion, what)
        return out


def run_chart(plan: ChartPlan, *, executor: Any = None, store: Any = None,
              progress: Any = None, on_chunk: Any = None) -> ChartOutcome:
    """Run every chunk of ``plan`` (skipping those ``store`` holds); an interruption or a
    lost cluster returns the finished cells with that status."""
    import time

    from geardyn.sweeps.executor import SerialExecutor
    from geardyn.sweeps.runner import MemoryStore
    from geardyn.sweeps.runner import run_sweep as run

    t0 = time.perf_counter()
    outcome = run(plan.tasks(), compute_chunk, executor=executor or SerialExecutor(),
                  store=store if store is not None else MemoryStore(), encode=encode_cells,
                  decode=decode_cells, successors=plan.successors, total=plan.n_chunks(),
                  progress=progress, on_chunk=on_chunk)
    cells = [c for chunk in outcome.results.values() for c in chunk]
    rank = {c: k for k, c in enumerate(plan.chains)}
    cells.sort(key=lambda c: (rank[c.chain], c.j, c.i))
    return ChartOutcome(plan, tuple(cells), outcome.status, outcome.message, outcome.computed,
                        outcome.signal, time.perf_counter() - t0)


__all__ = ["CHAINS", "CHUNK_STEPS", "MOTIONS", "ChartChunk", "ChartOutcome", "ChartPlan",
           "MapCell", "compute_chunk", "decode_cells", "encode_cells", "run_chart"]
