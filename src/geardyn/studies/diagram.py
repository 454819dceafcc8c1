"""Poincare bifurcation diagrams against any parameter (seed Figs. 5a, 6a, 7a: c0, e0, f0).

For each parameter value the system is integrated past its transient and the Poincare points
``(q, q')`` of the first element are recorded once per base period
(:func:`geardyn.analysis.poincare.record_attractor`), then classified
(:func:`geardyn.analysis.classify.classify`: periodic with period n, quasi-periodic, chaotic;
largest Lyapunov exponent, spectrum, impact regime).

The parameter (:class:`GearParameter`, :class:`SystemParameter`): any :class:`GearPair` field
by name (``c0``, ``e0``, ``f0``, ``Tdm``, ``km``, ``b``, ...; SI units, the pair rebuilt by
``GearPair.replace(**{name: value}).to_system()``), ``omega`` (the rotational frequency
``w1/w0`` of a gear pair, mapped to the base frequency ``W``; ``W`` itself for a generic
system), or, for a generic config system, a key path such as ``system.damping[1][1]``.

Sweep modes (:class:`SweepPlan`):

* ``fresh``: every value starts anew, run 0 from the static equilibrium at rest and runs
  ``1..K-1`` from a seeded spread around it (:func:`initial_state`), exposing coexisting
  attractors; values are independent and run in parallel, in chunks of several values;
* ``up`` / ``down``: the state at the end of one value is the initial state of the next,
  smaller to larger value (``up``) or larger to smaller (``down``), like a slow quasi-static
  sweep that follows one attractor until it disappears. Each run is a chain, sequential by
  nature (``K`` runs are ``K`` chains in parallel); every value is its own chunk, so an
  interrupted sweep resumes from the last saved state.

Chunks run on any :mod:`geardyn.sweeps` executor and are saved as they finish; the results do
not depend on the executor, the number of workers or on interruptions (no shared random state:
the initial spread of run ``r`` is drawn from ``SeedSequence([seed, r])``).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from geardyn.analysis.classify import MOTIONS, ClassifyOptions, Motion, classify
from geardyn.analysis.poincare import RecordSettings, steps_and_samples
from geardyn.errors import ConfigError, NumericalError, require
from geardyn.model.system import System
from geardyn.status import Outcome, Status
from geardyn.studies.parameters import GearParameter, SystemParameter, parameter

MODES = ("fresh", "up", "down")
#: Newmark steps per chunk aimed at by the default chunking (~0.3 s on one core)
CHUNK_STEPS = 20_000_000
MAX_VALUES_PER_CHUNK = 64


# ---- initial states --------------------------------------------------------------------------


def state_scales(system: System, omega: float) -> tuple[float, float]:
    """``(x scale, v scale)`` of the initial spread: the largest half gap (1 without one) and
    that times ``max(W, highest natural frequency)`` (a velocity at that amplitude)."""
    from geardyn.integrate.newmark import highest_natural_frequency

    gaps = [e.half_gap for e in system.backlash if e.half_gap > 0]
    sx = max(gaps) if gaps else 1.0
    return sx, sx * max(float(omega), highest_natural_frequency(system))


def initial_state(system: System, omega: float, run: int, seed: int = 0, spread: float = 2.0
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Initial state of run ``run``: the static equilibrium at rest for run 0; for ``run >= 1``
    the equilibrium plus ``spread * (sx, sv) * U(-1, 1)`` per DOF (:func:`state_scales`),
    drawn from ``SeedSequence([seed, run])`` (the same draw at every parameter value)."""
    from geardyn.integrate import static_equilibrium

    x = static_equilibrium(system, omega)
    v = np.zeros(system.n_dof)
    if run == 0:
        return x, v
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), int(run)]))
    r = rng.uniform(-1.0, 1.0, size=2 * system.n_dof)
    sx, sv = state_scales(system, omega)
    return x + spread * sx * r[:system.n_dof], v + spread * sv * r[system.n_dof:]


# ---- one point -------------------------------------------------------------------------------


@dataclass(frozen=True)
class PointResult:
    """One (parameter value, run): Poincare points, classification, final state."""

    index: int
    value: float
    run: int
    W: float
    q: np.ndarray
    dq: np.ndarray
    x_final: np.ndarray
    v_final: np.ndarray
    motion: Motion
    steps: int
    steps_per_period: int
    wall_time: float = field(default=0.0, compare=False)


def compute_point(system: System, W: float, x0: np.ndarray, v0: np.ndarray, index: int,
                  value: float, run: int, settings: RecordSettings,
                  options: ClassifyOptions, integrator: str = "newmark") -> PointResult:
    from geardyn.analysis.recording import recorder

    rec = recorder(integrator)(system, W, x0, v0, settings)
    x, v = rec.final_state
    return PointResult(index=index, value=float(value), run=run, W=float(W),
                       q=rec.poincare_q.copy(), dq=rec.poincare_dq.copy(), x_final=x,
                       v_final=v, motion=classify(rec, options), steps=rec.steps,
                       steps_per_period=rec.steps_per_period, wall_time=rec.wall_time)


# ---- the plan and its chunks -----------------------------------------------------------------


@dataclass(frozen=True)
class SweepPlan:
    """Everything that determines a bifurcation sweep's results (its :meth:`identity`).

    ``values``: the parameter values in output order; ``mode`` in :data:`MODES`; ``runs``:
    initial conditions per value (``fresh``) or chains (``up``/``down``); ``seed``,
    ``spread``: the initial spread (:func:`initial_state`); ``values_per_chunk``: chunking of
    ``fresh`` sweeps (default :func:`default_chunking`; ``up``/``down`` use one value per
    chunk); ``integrator``: ``exact`` or ``newmark`` (default
    :func:`geardyn.analysis.recording.default_integrator` of the first value's system:
    exact whenever every element stiffness is time-invariant). Executors and progress
    display do not belong here: they do not change results.
    """

    spec: GearParameter | SystemParameter
    values: tuple[float, ...]
    mode: str = "fresh"
    runs: int = 1
    seed: int = 0
    spread: float = 2.0
    settings: RecordSettings = field(default_factory=RecordSettings)
    classify: ClassifyOptions = field(default_factory=ClassifyOptions)
    values_per_chunk: int | None = None
    integrator: str | None = None

    def __post_init__(self) -> None:
        from geardyn.analysis.recording import check_integrator, default_integrator

        vals = tuple(float(v) for v in self.values)
        require(len(vals) >= 1 and all(math.isfinite(v) for v in vals), "values",
                "at least one finite number", self.values)
        object.__setattr__(self, "values", vals)
        require(self.mode in MODES, "mode", f"one of {', '.join(MODES)}", self.mode)
        require(isinstance(self.runs, int) and not isinstance(self.runs, bool)
                and self.runs >= 1, "runs", "an integer >= 1", self.runs)
        require(isinstance(self.seed, int) and not isinstance(self.seed, bool)
                and self.seed >= 0, "seed", "an integer >= 0", self.seed)
        require(math.isfinite(self.spread) and self.spread >= 0, "spread",
                "a finite number >= 0", self.spread)
        system = self.spec.build(vals[0])[0]
        if self.integrator is None:
            object.__setattr__(self, "integrator", default_integrator(system))
        check_integrator(self.integrator, system)
        if self.values_per_chunk is None:
            object.__setattr__(self, "values_per_chunk", default_chunking(self))
        require(isinstance(self.values_per_chunk, int) and self.values_per_chunk >= 1,
                "chunk_size", "an integer >= 1", self.values_per_chunk)

    @property
    def name(self) -> str:
        return self.spec.name

    def identity(self) -> dict[str, Any]:
        return {"parameter": self.spec.identity(), "values": list(self.values),
                "mode": self.mode, "runs": self.runs, "seed": self.seed, "spread": self.spread,
                "settings": self.settings.as_dict(), "classify": self.classify.as_dict(),
                "values_per_chunk": self.values_per_chunk if self.mode == "fresh" else 1,
                "integrator": self.integrator}

    def chain_order(self) -> list[int]:
        """Value indices in sweep order: ascending (``up``) or descending (``down``) value."""
        idx = sorted(range(len(self.values)), key=lambda i: (self.values[i], i))
        return idx if self.mode != "down" else idx[::-1]

    def n_chunks(self) -> int:
        n = len(self.values)
        if self.mode == "fresh":
            return -(-n // self.values_per_chunk)
        return n * self.runs

    def tasks(self) -> list[Any]:
        """The first tasks: every chunk (``fresh``) or the first value of every chain."""
        from geardyn.sweeps.runner import Task

        if self.mode == "fresh":
            k = self.values_per_chunk
            n = len(self.values)
            return [Task(_fresh_key(i, min(i + k, n) - 1),
                         ChunkTask(self, tuple(range(i, min(i + k, n))), None, None))
                    for i in range(0, n, k)]
        first = self.chain_order()[0]
        return [Task(_chain_key(r, first), ChunkTask(self, (first,), r, None))
                for r in range(self.runs)]

    def successors(self, task: Any, result: list[PointResult]) -> list[Any]:
        """The next value of a chain, starting from ``result``'s final state."""
        from geardyn.sweeps.runner import Task

        if self.mode == "fresh":
            return []
        order = self.chain_order()
        pos = order.index(task.payload.indices[0])
        if pos + 1 >= len(order):
            return []
        nxt = order[pos + 1]
        point = result[0]
        run = task.payload.run
        return [Task(_chain_key(run, nxt),
                     ChunkTask(self, (nxt,), run, (point.x_final, point.v_final)))]


def _fresh_key(i0: int, i1: int) -> str:
    return f"v{i0:05d}-{i1:05d}"


def _chain_key(run: int, index: int) -> str:
    return f"r{run:03d}-v{index:05d}"


def default_chunking(plan: SweepPlan) -> int:
    """Values per ``fresh`` chunk: about :data:`CHUNK_STEPS` Newmark steps, at least 16
    chunks when there are 16 values or more, at most :data:`MAX_VALUES_PER_CHUNK` values;
    from the problem alone (never from the worker count), so a rerun with other ``--jobs``
    finds the same chunks."""
    if plan.mode != "fresh":
        return 1
    system, W = plan.spec.build(plan.values[0])
    nsp, _ = steps_and_samples(system, W, plan.settings)
    work = plan.runs * (plan.settings.transient + plan.settings.record) * nsp
    by_work = max(1, CHUNK_STEPS // max(1, work))
    spread = max(1, -(-len(plan.values) // 16))
    return int(min(by_work, spread, MAX_VALUES_PER_CHUNK))


@dataclass(frozen=True)
class ChunkTask:
    """The payload of one chunk: value indices and either every run (``run is None``,
    ``fresh``) or one chain's run with its carried state (``None`` at the chain's start)."""

    plan: SweepPlan
    indices: tuple[int, ...]
    run: int | None
    state: tuple[np.ndarray, np.ndarray] | None


def compute_chunk(task: ChunkTask) -> list[PointResult]:
    """The task function: every (value, run) of the chunk (runs in a worker)."""
    plan = task.plan
    out = []
    for i in task.indices:
        value = plan.values[i]
        system, W = plan.spec.build(value)
        runs = range(plan.runs) if task.run is None else (task.run,)
        for r in runs:
            if task.state is not None:
                x0, v0 = task.state
            else:
                x0, v0 = initial_state(system, W, r, plan.seed, plan.spread)
            try:
                out.append(compute_point(system, W, x0, v0, i, value, r, plan.settings,
                                         plan.classify, plan.integrator))
            except NumericalError as exc:  # say which point of the sweep failed
                raise NumericalError(f"bifurcation point {plan.name} = {value:.6g} (run {r}, "
                                     f"from x0 = {np.asarray(x0).tolist()}): {exc}") from None
    return out


# ---- chunk encoding (exact round trip through the store) ------------------------------------


def encode_points(points: Sequence[PointResult]) -> tuple[dict[str, np.ndarray], dict]:
    arrays = {
        "q": np.stack([p.q for p in points]),
        "dq": np.stack([p.dq for p in points]),
        "x_final": np.stack([p.x_final for p in points]),
        "v_final": np.stack([p.v_final for p in points]),
        "value": np.array([p.value for p in points]),
        "W": np.array([p.W for p in points]),
        "lyapunov": np.array([p.motion.lyapunov for p in points]),
        "lyapunov_per_period": np.array([p.motion.lyapunov_per_period for p in points]),
        "return_distance": np.array([p.motion.return_distance for p in points]),
        "broadband": np.array([p.motion.broadband for p in points]),
        "index": np.array([p.index for p in points], dtype=np.int64),
        "run": np.array([p.run for p in points], dtype=np.int64),
        "steps": np.array([p.steps for p in points], dtype=np.int64),
        "steps_per_period": np.array([p.steps_per_period for p in points], dtype=np.int64),
    }
    meta = {"points": [{k: v for k, v in p.motion.as_dict().items()
                        if k not in ("lyapunov", "lyapunov_per_period", "return_distance",
                                     "broadband")} for p in points],
            "wall_time": float(sum(p.wall_time for p in points))}
    return arrays, meta


def decode_points(arrays: Mapping[str, np.ndarray], meta: Mapping[str, Any]
                  ) -> list[PointResult]:
    out = []
    for k, info in enumerate(meta["points"]):
        motion = Motion(
            motion=info["motion"], period=info["period"], settled=bool(info["settled"]),
            return_distance=float(arrays["return_distance"][k]),
            return_period=int(info["return_period"]), lyapunov=float(arrays["lyapunov"][k]),
            lyapunov_per_period=float(arrays["lyapunov_per_period"][k]),
            impact=info["impact"], flank=info["flank"],
            impacts=tuple(tuple(t) for t in info["impacts"]),
            peaks=tuple(float(p) for p in info["peaks"]),
            peak_amplitudes=tuple(float(a) for a in info["peak_amplitudes"]),
            broadband=float(arrays["broadband"][k]),
        )
        out.append(PointResult(
            index=int(arrays["index"][k]), value=float(arrays["value"][k]),
            run=int(arrays["run"][k]), W=float(arrays["W"][k]), q=arrays["q"][k].copy(),
            dq=arrays["dq"][k].copy(), x_final=arrays["x_final"][k].copy(),
            v_final=arrays["v_final"][k].copy(), motion=motion, steps=int(arrays["steps"][k]),
            steps_per_period=int(arrays["steps_per_period"][k]),
            wall_time=float(meta.get("wall_time", 0.0)) / max(1, len(meta["points"]))))
    return out


# ---- the result ------------------------------------------------------------------------------


@dataclass(frozen=True)
class BifurcationResult(Outcome):
    """Every (value, run) of a sweep, in value order then run order.

    ``problem`` is the resolved :class:`~geardyn.io.config.Problem` (when the sweep was run
    on one: titles and provenance); ``hb`` the harmonic-balance overlay (``param, q,
    stable``) when asked for. ``status`` is ``success`` for a finished sweep; an interrupted
    one or one whose cluster was lost has ``interrupted`` / ``lost`` and only the points of
    its finished chunks (the chunk store keeps them: a rerun resumes).
    """

    plan: SweepPlan
    points: tuple[PointResult, ...]
    problem: Any = None
    hb: Mapping[str, Sequence[float]] | None = None
    status: Status = Status.SUCCESS
    message: str = ""
    compute_s: float = 0.0
    computed_chunks: int | None = None
    signal: str | None = None  # the signal that interrupted the sweep

    @property
    def name(self) -> str:
        return self.plan.name

    def poincare_columns(self) -> dict[str, np.ndarray]:
        """``poincare.csv``: ``param, run, q, dq``, one row per Poincare point."""
        P = self.plan.settings.record
        return {
            "param": np.repeat([p.value for p in self.points], P),
            "run": np.repeat([p.run for p in self.points], P),
            "q": np.concatenate([p.q for p in self.points]),
            "dq": np.concatenate([p.dq for p in self.points]),
        }

    def motion_columns(self) -> dict[str, list]:
        """``motion.csv``: ``param, run, motion, period, lyapunov, impact`` (contract) then
        ``lyapunov_per_period, flank, settled, return_distance, broadband, peaks, W``."""
        pts = self.points
        return {
            "param": [p.value for p in pts],
            "run": [p.run for p in pts],
            "motion": [p.motion.motion for p in pts],
            "period": ["" if p.motion.period is None else p.motion.period for p in pts],
            "lyapunov": [p.motion.lyapunov for p in pts],
            "impact": [p.motion.impact for p in pts],
            "lyapunov_per_period": [p.motion.lyapunov_per_period for p in pts],
            "flank": [p.motion.flank for p in pts],
            "settled": [int(p.motion.settled) for p in pts],
            "return_distance": [p.motion.return_distance for p in pts],
            "broadband": [p.motion.broadband for p in pts],
            "peaks": [" ".join(f"{f:.6g}" for f in p.motion.peaks) for p in pts],
            "W": [p.W for p in pts],
        }

    def labels_by_value(self) -> list[tuple[float, str, str]]:
        """``(value, motion label, impact label)`` per value; coexisting attractors joined by
        ``" + "`` (sorted)."""
        by: dict[int, list[PointResult]] = {}
        for p in self.points:
            by.setdefault(p.index, []).append(p)
        out = []
        for i in sorted(by, key=lambda i: (self.plan.values[i], i)):
            pts = by[i]
            motion = " + ".join(sorted({_label(p.motion) for p in pts}, key=_label_key))
            impact = " + ".join(sorted({p.motion.impact for p in pts}))
            out.append((self.plan.values[i], motion, impact))
        return out

    def regimes(self) -> dict[str, Any]:
        """Parameter ranges of each motion and impact regime (``regimes.json``)."""
        labels = self.labels_by_value()
        values = [v for v, _, _ in labels]
        return {
            "parameter": self.name,
            "unit": self.plan.spec.unit,
            "mode": self.plan.mode,
            "runs": self.plan.runs,
            "motion": merge_ranges(values, [m for _, m, _ in labels], self.name),
            "impact": merge_ranges(values, [i for _, _, i in labels], self.name),
        }

    def summary(self) -> str:
        """The regimes as text, one line each (``regimes.txt``)."""
        reg = self.regimes()
        lines = [f"motion regimes ({self.plan.mode} sweep, {self.plan.runs} run(s) per value):"]
        lines += [f"  {r['text']}" for r in reg["motion"]]
        lines.append("impact regimes:")
        lines += [f"  {r['text']}" for r in reg["impact"]]
        return "\n".join(lines) + "\n"

    def counts(self) -> dict[str, int]:
        out = dict.fromkeys(MOTIONS, 0)
        for p in self.points:
            out[p.motion.motion] += 1
        return out

    # -- output -------------------------------------------------------------------------------
    def figure_settings(self) -> dict[str, Any]:
        """What ``bifurcation.png`` needs besides the tables (labels, metres scale, title)."""
        gear = getattr(self.problem, "gear", None)
        q_label = ("q = x1 - x2 at tau = k T (Poincare section) [dimensionless]"
                   if gear is not None else
                   "q = w . x of element 1 at tau = k T (Poincare section) [dimensionless]")
        return {"x_label": self.plan.spec.label, "q_label": q_label,
                "dte_scale": gear.dte_scale if gear is not None else None,
                "title": self.title()}

    def title(self) -> str:
        plan, problem = self.plan, self.problem
        spec = plan.spec
        fixed = "" if spec.name == "omega" else f" at omega = {spec.omega:g}"
        head = ("system" if problem is None else f"preset {problem.preset}" if problem.preset
                else "gear pair" if problem.is_gear_pair else "system")
        pair = getattr(problem, "pair", None)
        if pair is not None:  # the fixed coefficients the seed varies
            shown = ", ".join(f"{k} = {getattr(pair, k):g}" for k in ("c0", "e0", "f0")
                              if k != spec.name)
            fixed += f" ({shown}, b/bc = {pair.b / pair.bc:g})"
        st = plan.settings
        return (f"{head}: Poincare section against {spec.name}{fixed}\n{plan.mode} sweep, "
                f"{plan.runs} run(s) per value, {st.transient} transient + {st.record} "
                f"recorded base periods")

    def attrs(self) -> dict[str, Any]:
        """Provenance of the dataset: version, parameters, options, figure settings."""
        from geardyn import __version__

        out: dict[str, Any] = {"geardyn_version": __version__,
                               "figure": self.figure_settings(), "status": self.status.value}
        if self.problem is not None:
            out.update(parameters=self.problem.parameters(),
                       solver=self.problem.solver_settings(),
                       config_toml=self.problem.to_toml())
        return out

    def to_dataset(self) -> Any:
        """The sweep as an :class:`xarray.Dataset` (what ``bifurcation.nc`` holds)."""
        return bifurcation_dataset(self, attrs=self.attrs()).to_xarray()

    def figure(self) -> Any:
        """``bifurcation.png`` as a matplotlib figure."""
        from geardyn.plots.bifurcation import draw_bifurcation

        fig, cols = self.figure_settings(), self.poincare_columns()
        return draw_bifurcation(cols["param"], cols["q"], [p.motion.motion for p in self.points],
                                x_label=fig["x_label"], q_label=fig["q_label"],
                                dte_scale=fig["dte_scale"], title=fig["title"], hb=self.hb)

    def write(self, out: Any, *, figures: Any = None, attrs: dict | None = None
              ) -> list[Path]:
        """Write ``poincare.csv``, ``motion.csv``, ``regimes.json``, ``regimes.txt``,
        ``config.toml``, ``bifurcation.nc``, ``hb.csv`` (with the overlay) and
        ``bifurcation.png`` into ``out`` (a path or an
        :class:`~geardyn.io.store.OutputFolder`)."""
        from geardyn.io.store import as_output
        from geardyn.plots import schedule
        from geardyn.plots.bifurcation import draw_bifurcation

        out = as_output(out, "bifurcation", {"sweep": self.plan.identity()})
        written = [out.write_csv("poincare.csv", self.poincare_columns()),
                   out.write_csv("motion.csv", self.motion_columns()),
                   out.write_json("regimes.json", self.regimes()),
                   out.write_text("regimes.txt", self.summary())]
        if self.problem is not None:
            written.append(out.write_text("config.toml", self.problem.to_toml()))
        written.append(out.write_netcdf("bifurcation.nc", bifurcation_dataset(
            self, attrs={**self.attrs(), **(attrs or {})})))
        if self.hb is not None:
            written.append(out.write_csv("hb.csv", dict(self.hb)))
        fig = self.figure_settings()
        cols = self.poincare_columns()
        written += schedule(out, figures, "bifurcation.png", draw_bifurcation, cols["param"],
                            cols["q"], [p.motion.motion for p in self.points],
                            x_label=fig["x_label"], q_label=fig["q_label"],
                            dte_scale=fig["dte_scale"], title=fig["title"], hb=self.hb)()
        return written

    def periods_integrated(self) -> tuple[int, int]:
        """``(integrated, nominal)`` base periods over every point: a settled transient ends
        early (:class:`~geardyn.analysis.poincare.RecordSettings`), so the first can be far
        below ``(transient + record)`` per point."""
        st = self.plan.settings
        done = sum(p.steps / p.steps_per_period for p in self.points if p.steps_per_period)
        return int(round(done)), len(self.points) * (st.transient + st.record)

    def report(self) -> list[str]:
        """The lines ``geardyn bifurcation`` prints."""
        plan, counts = self.plan, self.counts()
        done, nominal = self.periods_integrated()
        settled = (f"; {done} of {nominal} base periods integrated (settled motions end "
                   "early: --settle-tol)" if done < nominal else "")
        return [f"bifurcation: {plan.name} from {plan.values[0]:g} to {plan.values[-1]:g} "
                f"({len(plan.values)} values, {plan.mode}, {plan.runs} run(s)): "
                + ", ".join(f"{n} {m}" for m, n in counts.items()) + settled,
                self.summary().rstrip()]


def _label(m: Motion) -> str:
    return m.label


def _label_key(label: str) -> tuple[int, int, str]:
    if label.startswith("period-"):
        return (0, int(label.split("-")[1]), label)
    return (1 if label == "quasi-periodic" else 2, 0, label)


def merge_ranges(values: Sequence[float], labels: Sequence[str], name: str
                 ) -> list[dict[str, Any]]:
    """Merge consecutive (ascending) values of the same label into ranges.

    Each range: ``label``, ``from``/``to`` (first and last sampled value), ``n_values``, the
    brackets ``lower``/``upper`` in which its boundaries lie (the neighbouring samples;
    ``None`` at the ends of the sweep) and ``text`` like ``chaotic for 0.31 <= c0 <= 0.42
    (boundaries in (0.3, 0.31) and (0.42, 0.43))``.
    """
    out: list[dict[str, Any]] = []
    i = 0
    n = len(values)
    while i < n:
        j = i
        while j + 1 < n and labels[j + 1] == labels[i]:
            j += 1
        lo = [values[i - 1], values[i]] if i > 0 else None
        hi = [values[j], values[j + 1]] if j + 1 < n else None
        if i == j:
            text = f"{labels[i]} at {name} = {values[i]:.6g}"
        else:
            text = f"{labels[i]} for {values[i]:.6g} <= {name} <= {values[j]:.6g}"
        bounds = [f"({r[0]:.6g}, {r[1]:.6g})" for r in (lo, hi) if r is not None]
        if bounds:
            text += f" (boundar{'ies' if len(bounds) > 1 else 'y'} in {' and '.join(bounds)})"
        out.append({"label": labels[i], "from": values[i], "to": values[j],
                    "n_values": j - i + 1, "lower": lo, "upper": hi, "text": text})
        i = j + 1
    return out


# ---- running a sweep -------------------------------------------------------------------------


def run_sweep(plan: SweepPlan, *, executor: Any = None, store: Any = None,
              progress: Any = None, on_chunk: Any = None, problem: Any = None,
              hb: bool = False) -> BifurcationResult:
    """Run every chunk of ``plan`` (skipping those ``store`` holds) and collect the result.

    ``executor``: a :mod:`geardyn.sweeps.executor` executor (default: in this process);
    ``store``: a :class:`~geardyn.sweeps.store.ChunkStore` (default: in memory);
    ``progress``: a :class:`~geardyn.sweeps.progress.Progress`; ``on_chunk(key, computed)``
    after each chunk; ``problem``: the resolved problem (titles, provenance and the ``hb``
    overlay: the period-1 harmonic-balance branch over the range, :func:`hb_overlay`). An
    interruption or a lost cluster returns the finished points with that status.
    """
    import time

    from geardyn.sweeps.executor import SerialExecutor
    from geardyn.sweeps.runner import MemoryStore
    from geardyn.sweeps.runner import run_sweep as run

    t0 = time.perf_counter()
    outcome = run(plan.tasks(), compute_chunk, executor=executor or SerialExecutor(),
                  store=store if store is not None else MemoryStore(), encode=encode_points,
                  decode=decode_points, successors=plan.successors, total=plan.n_chunks(),
                  progress=progress, on_chunk=on_chunk)
    points = [p for chunk in outcome.results.values() for p in chunk]
    points.sort(key=lambda p: (p.index, p.run))
    overlay = None
    if hb and outcome.success:
        if problem is None:
            raise ConfigError("hb: the overlay needs the problem (its harmonics and solver)")
        overlay = hb_overlay(problem, plan)
    return BifurcationResult(plan, tuple(points), problem, overlay, outcome.status,
                             outcome.message, time.perf_counter() - t0, outcome.computed,
                             outcome.signal)


def hb_overlay(problem: Any, plan: SweepPlan) -> dict[str, list]:
    """The period-1 HB branch over the sweep's range: ``param, q, stable`` (q at tau = 0,
    the phase of the Poincare section), by continuation in omega or in the swept parameter."""
    from geardyn.continuation.frc import default_options, frequency_response, parameter_response

    spec, values = plan.spec, plan.values
    lo, hi = min(values), max(values)
    if lo == hi:
        raise ConfigError("hb: the overlay needs a range (the first value differs from the "
                          "last)")
    basis, hbo = problem.basis(), problem.hb_options()
    sys_lo, W_lo = spec.build(lo)
    _, W_hi = spec.build(hi)
    try:
        if spec.name == "omega":  # W is proportional to omega
            branch = frequency_response(sys_lo, W_lo, W_hi, basis, hb_options=hbo,
                                        options=default_options(W_lo, W_hi,
                                                                tol=max(hbo.tol, 1e-10)))
            x = [lo + (p.lam - W_lo) * (hi - lo) / (W_hi - W_lo) for p in branch.points]
        else:
            if W_lo != W_hi:
                raise ConfigError(f"hb: the range of {spec.name} changes the base frequency "
                                  f"(torque fluctuation on/off); keep both ends on one side of "
                                  f"0")
            branch = parameter_response(lambda v: spec.build(v)[0], spec.name, W_lo, lo, hi,
                                        basis, hb_options=hbo,
                                        options=default_options(lo, hi, tol=max(hbo.tol, 1e-10)))
            x = [p.lam for p in branch.points]
    except ArithmeticError as exc:
        raise NumericalError(f"hb overlay: continuation failed: {type(exc).__name__}: "
                             f"{exc}") from exc
    tau0 = np.zeros(1)
    q = [float(p.solution.q(tau0, 0)[0]) for p in branch.points]
    return {"param": x, "q": q, "stable": [int(bool(v)) for v in branch.stable()]}


def bifurcation(
    target: Any,
    param: str,
    values: Iterable[float],
    *,
    omega: float | None = None,
    mode: str = "fresh",
    runs: int = 1,
    seed: int = 0,
    spread: float = 2.0,
    settings: RecordSettings | None = None,
    classify_options: ClassifyOptions | None = None,
    values_per_chunk: int | None = None,
    jobs: int | None = 1,
    scheduler: str | None = None,
    client: Any = None,
    executor: Any = None,
    out: str | Path | None = None,
    store: Any = None,
    hb: bool = False,
    progress: Any = False,
    on_chunk: Any = None,
) -> BifurcationResult:
    """Poincare bifurcation diagram of ``target`` against ``param`` over ``values``.

    ``target``: a :class:`GearPair` (``param`` a field name or ``omega``; ``omega`` the fixed
    ``w1/w0`` otherwise), a :class:`System` (``param="omega"``: ``values`` are ``W``) or a
    resolved :class:`~geardyn.io.config.Problem` (then ``param`` may be a config key path,
    and ``hb=True`` overlays the harmonic-balance branch). Executors: ``jobs`` local
    processes (``1``, the default here: this process; ``None``: every core), a Dask
    ``scheduler`` address or ``client``, or an explicit ``executor``. ``out``: a folder whose
    ``chunks/`` keeps every finished chunk (a rerun with the same arguments resumes), or an
    explicit chunk ``store``. ``progress``: ``True`` for a bar on a terminal, or a
    :class:`~geardyn.sweeps.progress.Progress`. See :class:`SweepPlan` for the rest.

    Local worker processes start by ``forkserver`` (``spawn``), which re-imports the main
    module: in a script, call this under ``if __name__ == "__main__":`` when ``jobs != 1``.
    """
    from geardyn.sweeps.executor import make_executor
    from geardyn.sweeps.progress import Progress

    spec = parameter(target, param, omega)
    problem = target if hasattr(target, "document") else None
    plan = SweepPlan(spec, tuple(values), mode=mode, runs=runs, seed=seed, spread=spread,
                     settings=settings or RecordSettings(),
                     classify=classify_options or ClassifyOptions(),
                     values_per_chunk=values_per_chunk)
    ex = make_executor(jobs=jobs, scheduler=scheduler, client=client, executor=executor)
    if out is not None and store is None:
        from geardyn.io.store import fingerprint
        from geardyn.sweeps.store import ChunkStore

        store = ChunkStore(out, fingerprint({"bifurcation": plan.identity()}))
    try:
        if isinstance(progress, Progress):
            return run_sweep(plan, executor=ex, store=store, progress=progress,
                             on_chunk=on_chunk, problem=problem, hb=hb)
        with Progress(plan.n_chunks(), f"bifurcation {plan.name}",
                      enabled=bool(progress) if progress is not None else None) as bar:
            return run_sweep(plan, executor=ex, store=store, progress=bar, on_chunk=on_chunk,
                             problem=problem, hb=hb)
    finally:
        if ex is not executor:
            ex.close()


# ---- dataset ------------------------------------------------------------------------------


def bifurcation_dataset(result: BifurcationResult, *, attrs: Mapping[str, Any] | None = None
                        ) -> Any:
    """The dataset (:mod:`geardyn.io.netcdf3`) of every point and classification
    (``bifurcation.nc``; ``BifurcationResult.to_dataset()`` as xarray).

    Dimensions ``param`` (the values, in output order), ``run`` and ``point`` (recorded
    periods). Motion and impact are integer codes with CF ``flag_values``/``flag_meanings``;
    ``period`` is 0 where the motion is not periodic. ``attrs`` (every model parameter and
    option, as JSON strings) are added to the sweep's own.
    """
    from geardyn.harmonic.solution import REGIMES
    from geardyn.io import netcdf3
    from geardyn.io.store import nc_attrs

    plan = result.plan
    nv, nr, P = len(plan.values), plan.runs, plan.settings.record
    shape = (nv, nr)
    q = np.full(shape + (P,), np.nan)
    dq = np.full(shape + (P,), np.nan)
    code = np.full(shape, -1, dtype=np.int8)
    impact = np.full(shape, -1, dtype=np.int8)
    period = np.zeros(shape, dtype=np.int32)
    lam = np.full(shape, np.nan)
    lamT = np.full(shape, np.nan)
    broadband = np.full(shape, np.nan)
    settled = np.zeros(shape, dtype=np.int8)
    W = np.full(nv, np.nan)
    for p in result.points:
        i, r = p.index, p.run
        q[i, r], dq[i, r] = p.q, p.dq
        code[i, r] = MOTIONS.index(p.motion.motion)
        impact[i, r] = REGIMES.index(p.motion.impact) if p.motion.impact in REGIMES else -1
        period[i, r] = p.motion.period or 0
        lam[i, r], lamT[i, r] = p.motion.lyapunov, p.motion.lyapunov_per_period
        broadband[i, r] = p.motion.broadband
        settled[i, r] = int(p.motion.settled)
        W[i] = p.W
    motion_flags = {"flag_values": np.arange(len(MOTIONS), dtype=np.int8),
                    "flag_meanings": " ".join(m.replace("-", "_") for m in MOTIONS)}
    impact_flags = {"flag_values": np.arange(len(REGIMES), dtype=np.int8),
                    "flag_meanings": " ".join(REGIMES)}
    dims, dims3 = ("param", "run"), ("param", "run", "point")
    return netcdf3.dataset(
        {
            "q": (dims3, q, {"long_name": "Poincare q of the first element at tau = k T",
                             "units": "dimensionless"}),
            "dq": (dims3, dq, {"long_name": "Poincare dq/dtau", "units": "dimensionless"}),
            "motion": (dims, code, {"long_name": "motion class", **motion_flags}),
            "period": (dims, period, {"long_name": "period in base periods (0: not periodic)"}),
            "lyapunov": (dims, lam, {"long_name": "largest Lyapunov exponent",
                                     "units": "1/tau"}),
            "lyapunov_per_period": (dims, lamT, {"long_name": "largest Lyapunov exponent "
                                                 "per base period", "units": "1/period"}),
            "impact": (dims, impact, {"long_name": "impact regime of u = q - E",
                                      **impact_flags}),
            "settled": (dims, settled, {"long_name": "periodic points met the tolerance"}),
            "broadband": (dims, broadband, {"long_name": "normalised spectral entropy of q"}),
            "W": (("param",), W, {"long_name": "base frequency", "units": "dimensionless"}),
        },
        coords={
            "param": ("param", np.array(plan.values),
                      {"long_name": plan.name, "units": plan.spec.unit}),
            "run": ("run", np.arange(nr)),
            "point": ("point", np.arange(1, P + 1), {"long_name": "recorded base period"}),
        },
        attrs=nc_attrs({"title": f"geardyn Poincare bifurcation diagram against {plan.name}",
                        "parameter": plan.name, "parameter_unit": plan.spec.unit,
                        "sweep": plan.identity(), "regimes": result.regimes(),
                        **(attrs or {})}),
    )


__all__ = ["MODES", "BifurcationResult", "ChunkTask", "GearParameter", "PointResult",
           "SweepPlan", "SystemParameter", "bifurcation", "bifurcation_dataset", "compute_chunk",
           "hb_overlay", "initial_state", "merge_ranges", "parameter", "run_sweep",
           "state_scales"]
