"""Basins of attraction over a grid of initial conditions of one coordinate.

Grid. Initial states at ``tau = 0`` (phase 0 of every excitation): DOF ``dof`` (0-based; the
first, ``x1``, by default) takes the grid values ``x0`` (columns) and its velocity the values
``v0`` (rows); every other DOF starts at the static equilibrium at rest. For the 2-DOF gear
pair that varies ``x1 = rb1 theta1 / bc`` and ``x1'`` with gear 2 at equilibrium, i.e. the
mesh coordinate ``q = x1 - x2`` and the shaft deflection together. The default ranges are the
static equilibrium +- 3 ``sx`` and 0 +- 3 ``sv`` (:func:`~geardyn.studies.diagram.
state_scales`: ``sx`` the half gap, ``sv = sx max(W, highest natural frequency)``).

Each cell is integrated past its transient and classified like a bifurcation point
(:func:`~geardyn.analysis.poincare.record_attractor`,
:func:`~geardyn.analysis.classify.classify`). Attractors are identified after the whole grid
is done, scanning the cells row by row (:func:`identify_attractors`), so their numbering does
not depend on which worker finished first:

* two periodic cells share an attractor if they have the same period and their ``n`` Poincare
  points coincide as sets (Hausdorff distance) within ``match_tol`` (default 1e-2) of the
  motion's scale (peak-to-peak of ``q`` and ``q'`` over the window, the larger of the two
  cells');
* two quasi-periodic or two chaotic cells share an attractor if the centroids and the
  extents of their Poincare point clouds agree within ``cloud_tol`` (default 0.1) of that
  scale (a heuristic: a chaotic attractor is a set, its sampled points differ cell to cell).

Harmonic-balance solutions (:func:`hb_solutions`) are marked on the figure: ``solve_periodic``
from the static start and from every periodic attractor found (period <= 4, its waveform as
the first guess, subharmonic basis), with Floquet stability; their Poincare points
``(x_dof(kT), x_dof'(kT))`` are comparable to the grid's coordinates.

Rows are the chunks: each row is a task of the sweep machinery (:mod:`geardyn.sweeps`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from geardyn.analysis.classify import ClassifyOptions, Motion, classify, motion_scale
from geardyn.analysis.poincare import RecordSettings, steps_and_samples
from geardyn.errors import NumericalError, require
from geardyn.model.system import System
from geardyn.status import Outcome, Status
from geardyn.studies.diagram import state_scales

#: Newmark steps aimed at per chunk of rows (~0.3 s on one core)
CHUNK_STEPS = 20_000_000


@dataclass(frozen=True)
class BasinPlan:
    """Everything that determines a basin computation (its :meth:`identity`).

    ``system`` at base frequency ``W``; ``dof`` the varied DOF (0-based); ``x_values`` and
    ``v_values`` the absolute initial values of that DOF's displacement (columns) and velocity
    (rows); ``x_eq`` the static equilibrium the other DOFs start from (computed if ``None``).
    """

    system: System
    W: float
    x_values: tuple[float, ...]
    v_values: tuple[float, ...]
    dof: int = 0
    settings: RecordSettings = field(default_factory=RecordSettings)
    classify: ClassifyOptions = field(default_factory=ClassifyOptions)
    match_tol: float = 1e-2
    cloud_tol: float = 0.1
    rows_per_chunk: int | None = None
    x_eq: tuple[float, ...] | None = None
    #: ``exact`` or ``newmark`` (default: exact whenever the stiffness is time-invariant)
    integrator: str | None = None

    def __post_init__(self) -> None:
        from geardyn.analysis.recording import check_integrator, default_integrator
        from geardyn.integrate import static_equilibrium

        if self.integrator is None:
            object.__setattr__(self, "integrator", default_integrator(self.system))
        check_integrator(self.integrator, self.system)
        require(math.isfinite(self.W) and self.W > 0, "omega", "a finite number > 0", self.W)
        for name in ("x_values", "v_values"):
            vals = tuple(float(v) for v in getattr(self, name))
            require(len(vals) >= 1 and all(math.isfinite(v) for v in vals), name,
                    "at least one finite number", vals)
            object.__setattr__(self, name, vals)
        require(isinstance(self.dof, int) and 0 <= self.dof < self.system.n_dof, "--dof",
                f"between 1 and {self.system.n_dof}", self.dof + 1 if isinstance(self.dof, int)
                else self.dof)
        for name in ("match_tol", "cloud_tol"):
            v = getattr(self, name)
            require(math.isfinite(v) and v > 0, name, "a finite number > 0", v)
        if self.x_eq is None:
            object.__setattr__(self, "x_eq",
                               tuple(float(v) for v in static_equilibrium(self.system, self.W)))
        if self.rows_per_chunk is None:
            nsp, _ = steps_and_samples(self.system, self.W, self.settings)
            work = len(self.x_values) * (self.settings.transient + self.settings.record) * nsp
            object.__setattr__(self, "rows_per_chunk",
                               int(max(1, min(CHUNK_STEPS // max(1, work),
                                              -(-len(self.v_values) // 16)))))
        require(isinstance(self.rows_per_chunk, int) and self.rows_per_chunk >= 1,
                "chunk_size", "an integer >= 1", self.rows_per_chunk)

    @property
    def shape(self) -> tuple[int, int]:
        """``(rows, columns) = (len(v_values), len(x_values))``."""
        return len(self.v_values), len(self.x_values)

    def identity(self) -> dict[str, Any]:
        from geardyn.io.store import to_jsonable

        s = self.system
        return to_jsonable({
            "system": {"mass": s.mass, "damping": s.damping, "stiffness": s.stiffness,
                       "backlash": [e.__dict__ for e in s.backlash],
                       "forcing": [f.__dict__ for f in s.forcing]},
            "W": self.W, "dof": self.dof, "x_values": list(self.x_values),
            "v_values": list(self.v_values), "x_eq": list(self.x_eq or ()),
            "settings": self.settings.as_dict(), "classify": self.classify.as_dict(),
            "rows_per_chunk": self.rows_per_chunk, "integrator": self.integrator,
        })

    def initial(self, row: int, col: int) -> tuple[np.ndarray, np.ndarray]:
        x = np.array(self.x_eq, dtype=float)
        v = np.zeros(self.system.n_dof)
        x[self.dof] = self.x_values[col]
        v[self.dof] = self.v_values[row]
        return x, v

    def tasks(self) -> list[Any]:
        from geardyn.sweeps.runner import Task

        k = self.rows_per_chunk
        n = len(self.v_values)
        return [Task(f"rows{j:05d}-{min(j + k, n) - 1:05d}",
                     BasinChunk(self, tuple(range(j, min(j + k, n)))))
                for j in range(0, n, k)]


@dataclass(frozen=True)
class BasinChunk:
    plan: BasinPlan
    rows: tuple[int, ...]


@dataclass(frozen=True)
class Cell:
    """One grid cell: its attractor's Poincare points and classification."""

    row: int
    col: int
    q: np.ndarray
    dq: np.ndarray
    x_poincare: np.ndarray  # varied DOF's x at the recorded period ends
    v_poincare: np.ndarray
    x_final: np.ndarray
    v_final: np.ndarray
    scale: tuple[float, float]  # peak-to-peak of q and q' over the window
    motion: Motion


def compute_rows(chunk: BasinChunk) -> list[Cell]:
    """The task function: every cell of the chunk's rows (runs in a worker)."""
    from geardyn.analysis.recording import recorder

    plan = chunk.plan
    out = []
    for j in chunk.rows:
        for i in range(len(plan.x_values)):
            x0, v0 = plan.initial(j, i)
            try:
                rec = recorder(plan.integrator)(plan.system, plan.W, x0, v0, plan.settings)
            except NumericalError as exc:  # say which cell of the grid failed
                raise NumericalError(
                    f"basin cell row {j + 1}, column {i + 1} (x{plan.dof + 1}(0) = "
                    f"{plan.x_values[i]:.6g}, x{plan.dof + 1}'(0) = {plan.v_values[j]:.6g}): "
                    f"{exc}") from None
            x, v = rec.final_state
            out.append(Cell(row=j, col=i, q=rec.poincare_q.copy(), dq=rec.poincare_dq.copy(),
                            x_poincare=rec.x_poincare[plan.dof, 1:].copy(),
                            v_poincare=rec.v_poincare[plan.dof, 1:].copy(), x_final=x,
                            v_final=v, scale=(motion_scale(rec.q), motion_scale(rec.dq)),
                            motion=classify(rec, plan.classify)))
    return out


def encode_cells(cells: Sequence[Cell]) -> tuple[dict[str, np.ndarray], dict]:
    from geardyn.studies.diagram import PointResult, encode_points

    pts = [PointResult(index=c.row, value=float(c.col), run=0, W=0.0, q=c.q, dq=c.dq,
                       x_final=c.x_final, v_final=c.v_final, motion=c.motion, steps=0,
                       steps_per_period=0) for c in cells]
    arrays, meta = encode_points(pts)
    arrays["x_poincare"] = np.stack([c.x_poincare for c in cells])
    arrays["v_poincare"] = np.stack([c.v_poincare for c in cells])
    arrays["scale"] = np.array([c.scale for c in cells])
    arrays["col"] = np.array([c.col for c in cells], dtype=np.int64)
    return arrays, meta


def decode_cells(arrays: Mapping[str, np.ndarray], meta: Mapping[str, Any]) -> list[Cell]:
    from geardyn.studies.diagram import decode_points

    pts = decode_points(arrays, meta)
    return [Cell(row=p.index, col=int(arrays["col"][k]), q=p.q, dq=p.dq,
                 x_poincare=arrays["x_poincare"][k].copy(),
                 v_poincare=arrays["v_poincare"][k].copy(), x_final=p.x_final,
                 v_final=p.v_final, scale=(float(arrays["scale"][k][0]),
                                           float(arrays["scale"][k][1])), motion=p.motion)
            for k, p in enumerate(pts)]


# ---- attractor identification ----------------------------------------------------------------


@dataclass(frozen=True)
class Attractor:
    """One attractor of the grid: ``id`` (1-based, in row-major order of first appearance),
    its motion, the representative cell's Poincare points (the ``n`` points of an ``n``-periodic
    orbit; every point otherwise) in ``(q, q')`` and in the varied DOF's ``(x, x')``."""

    id: int
    motion: str
    period: int | None
    label: str
    cells: int
    q: np.ndarray
    dq: np.ndarray
    x: np.ndarray
    v: np.ndarray
    lyapunov: float
    impact: str
    first_cell: tuple[int, int]

    def as_dict(self) -> dict[str, Any]:
        return {"id": self.id, "motion": self.motion, "period": self.period,
                "label": self.label, "cells": self.cells, "lyapunov": self.lyapunov,
                "impact": self.impact, "first_cell": list(self.first_cell),
                "poincare_q": self.q.tolist(), "poincare_dq": self.dq.tolist(),
                "poincare_x": self.x.tolist(), "poincare_v": self.v.tolist()}


def _signature(c: Cell) -> np.ndarray:
    n = c.motion.period if c.motion.motion == "periodic" and c.motion.period else c.q.size
    return np.column_stack([c.q[-n:], c.dq[-n:]])


def _hausdorff(a: np.ndarray, b: np.ndarray) -> float:
    d = np.max(np.abs(a[:, None, :] - b[None, :, :]), axis=2)
    return float(max(d.min(axis=1).max(), d.min(axis=0).max()))


def same_attractor(a: Cell, b: Cell, match_tol: float, cloud_tol: float) -> bool:
    """The rule of the module docstring."""
    if a.motion.motion != b.motion.motion:
        return False
    scale = np.maximum(np.array(a.scale), np.array(b.scale))
    za, zb = _signature(a) / scale, _signature(b) / scale
    if a.motion.motion == "periodic":
        return a.motion.period == b.motion.period and _hausdorff(za, zb) < match_tol
    centroid = np.max(np.abs(za.mean(axis=0) - zb.mean(axis=0)))
    extent = np.max(np.abs(np.ptp(za, axis=0) - np.ptp(zb, axis=0)))
    return bool(centroid < cloud_tol and extent < cloud_tol)


def identify_attractors(cells: Sequence[Cell], shape: tuple[int, int], match_tol: float,
                        cloud_tol: float) -> tuple[np.ndarray, list[Attractor]]:
    """``(ids, attractors)``: attractor id per cell (``rows x cols``) and their summaries."""
    ids = np.zeros(shape, dtype=np.int64)
    reps: list[Cell] = []
    counts: list[int] = []
    for c in sorted(cells, key=lambda c: (c.row, c.col)):
        for k, r in enumerate(reps):
            if same_attractor(r, c, match_tol, cloud_tol):
                ids[c.row, c.col] = k + 1
                counts[k] += 1
                break
        else:
            reps.append(c)
            counts.append(1)
            ids[c.row, c.col] = len(reps)
    out = []
    for k, r in enumerate(reps):
        n = r.motion.period if r.motion.motion == "periodic" and r.motion.period else r.q.size
        out.append(Attractor(id=k + 1, motion=r.motion.motion, period=r.motion.period,
                             label=r.motion.label, cells=counts[k], q=r.q[-n:], dq=r.dq[-n:],
                             x=r.x_poincare[-n:], v=r.v_poincare[-n:],
                             lyapunov=r.motion.lyapunov, impact=r.motion.impact,
                             first_cell=(r.row, r.col)))
    return ids, out


# ---- harmonic-balance markers ----------------------------------------------------------------


@dataclass(frozen=True)
class HBMarker:
    """A converged harmonic-balance solution: its Poincare points in the grid's coordinates."""

    start: str
    period: int
    stable: bool
    max_multiplier: float
    x: np.ndarray
    v: np.ndarray
    residual: float

    def as_dict(self) -> dict[str, Any]:
        return {"start": self.start, "period": self.period, "stable": self.stable,
                "max_multiplier": self.max_multiplier, "poincare_x": self.x.tolist(),
                "poincare_v": self.v.tolist(), "residual": self.residual}


def fourier_guess(x: np.ndarray, n_harmonics: int) -> np.ndarray:
    """Real coefficients ``[a0, a1, b1, ...]`` per DOF of samples ``x`` (``n_dof x N``, one
    period, end point excluded), truncated or zero-padded to ``n_harmonics``."""
    N = x.shape[1]
    c = np.fft.rfft(x, axis=1) / N
    out = np.zeros((x.shape[0], 2 * n_harmonics + 1))
    out[:, 0] = c[:, 0].real
    for h in range(1, min(n_harmonics, c.shape[1] - 1) + 1):
        out[:, 2 * h - 1] = 2.0 * c[:, h].real
        out[:, 2 * h] = -2.0 * c[:, h].imag
    return out


def hb_solutions(plan: BasinPlan, attractors: Sequence[Attractor], cells: Sequence[Cell],
                 n_harmonics: int | None = None, max_period: int = 4,
                 hb_options: Any = None) -> list[HBMarker]:
    """Harmonic-balance solutions from the static start and from each periodic attractor
    (module docstring); duplicates (same Poincare points within ``match_tol``) dropped."""
    from geardyn.continuation.start import solve_periodic
    from geardyn.harmonic.basis import HarmonicBasis
    from geardyn.harmonic.newton import default_basis
    from geardyn.integrate import simulate
    from geardyn.stability.floquet import floquet

    system, W, dof = plan.system, plan.W, plan.dof
    H = n_harmonics or default_basis(system).n_harmonics
    by_cell = {(c.row, c.col): c for c in cells}
    starts: list[tuple[str, int, Any]] = [("static", 1, None)]
    for a in attractors:
        if a.motion == "periodic" and a.period and a.period <= max_period:
            starts.append((f"attractor {a.id}", a.period, by_cell[a.first_cell]))
    found: list[HBMarker] = []
    for name, n, cell in starts:
        basis = HarmonicBasis(H * n, n)
        initial = None
        if cell is not None:
            nsp, _ = steps_and_samples(system, W, plan.settings)
            r = simulate(system, W, n, x0=cell.x_final, v0=cell.v_final, steps_per_period=nsp)
            initial = fourier_guess(r.x[:, :-1], basis.n_harmonics)
        try:
            sol = solve_periodic(system, W, basis, hb_options, initial, raise_on_failure=False)
        except (ArithmeticError, np.linalg.LinAlgError):
            continue
        if not sol.converged:
            continue
        T = 2.0 * np.pi / W
        tk = T * np.arange(n)
        x = np.atleast_2d(sol.displacement(tk))[dof]
        v = np.atleast_2d(sol.velocity(tk))[dof]
        try:
            fl = floquet(sol)
            stable, mod = bool(fl.stable), float(fl.max_modulus)
        except (ArithmeticError, np.linalg.LinAlgError, ValueError):
            stable, mod = False, float("nan")
        marker = HBMarker(start=name, period=n, stable=stable, max_multiplier=mod, x=x, v=v,
                          residual=float(sol.residual))
        if not any(_same_marker(marker, m, plan) for m in found):
            found.append(marker)
    return found


def _same_marker(a: HBMarker, b: HBMarker, plan: BasinPlan) -> bool:
    sx = max(float(np.ptp(plan.x_values)), 1e-12)
    sv = max(float(np.ptp(plan.v_values)), 1e-12)
    za = np.column_stack([a.x / sx, a.v / sv])
    zb = np.column_stack([b.x / sx, b.v / sv])
    # a period-2 solution that is really period 1 repeats its point: compare as sets
    return _hausdorff(za, zb) < 1e-6


# ---- the result ------------------------------------------------------------------------------


@dataclass(frozen=True)
class BasinResult(Outcome):
    """The grid's attractor ids (``rows x cols``: row = velocity, column = displacement),
    the attractors, the cells and the harmonic-balance markers. ``problem`` (when run on one)
    gives titles and provenance, ``omega`` the user's frequency. An interrupted sweep, or one
    whose cluster was lost, has that ``status`` and no attractors (its chunks are saved)."""

    plan: BasinPlan
    ids: np.ndarray
    attractors: tuple[Attractor, ...]
    cells: tuple[Cell, ...]
    hb: tuple[HBMarker, ...] = ()
    problem: Any = None
    omega: float | None = None
    status: Status = Status.SUCCESS
    message: str = ""
    compute_s: float = 0.0
    computed_chunks: int | None = None
    signal: str | None = None

    def figure_settings(self) -> dict[str, Any]:
        """Axis labels and title of ``basins.png``."""
        problem, plan = self.problem, self.plan
        dof = plan.dof + 1
        gear = problem is not None and problem.is_gear_pair
        name = "rb1 theta1 / bc" if gear and dof == 1 else (
            "rb2 theta2 / bc" if gear and dof == 2 else f"x{dof}")
        s = plan.settings
        head = ("system" if problem is None else f"preset {problem.preset}" if problem.preset
                else problem.model)
        omega = self.omega if self.omega is not None else plan.W
        title = (f"{head}: basins at omega = {omega:g} (W = {plan.W:.6g}); {s.transient} + "
                 f"{s.record} periods")
        return {"x_label": f"x{dof}(0) = {name} at tau = 0 [dimensionless]" if gear else None,
                "v_label": f"x{dof}'(0) = d x{dof}/d tau at tau = 0 [dimensionless]",
                "title": title}

    def attrs(self) -> dict[str, Any]:
        from geardyn import __version__

        out: dict[str, Any] = {"omega": self.omega, "geardyn_version": __version__,
                               "hb": bool(self.hb) or None, "match_tol": self.plan.match_tol,
                               "figure": self.figure_settings(), "status": self.status.value}
        if self.problem is not None:
            out.update(parameters=self.problem.parameters(),
                       solver=self.problem.solver_settings(),
                       config_toml=self.problem.to_toml())
        return out

    def to_dataset(self) -> Any:
        """The basins as an :class:`xarray.Dataset` (what ``basins.nc`` holds)."""
        return basins_dataset(self, attrs=self.attrs()).to_xarray()

    def figure(self) -> Any:
        """``basins.png`` as a matplotlib figure."""
        from geardyn.plots.basins import draw_basins

        plan = self.plan
        return draw_basins(self.ids, plan.x_values, plan.v_values,
                           x_eq=plan.x_eq[plan.dof], dof=plan.dof,  # type: ignore[index]
                           attractors=[(a.id, a.label, a.cells, a.x, a.v)
                                       for a in self.attractors],
                           hb=[(m.x, m.v, m.stable) for m in self.hb], **self.figure_settings())

    def write(self, out: Any, *, figures: Any = None, attrs: dict | None = None
              ) -> list[Path]:
        """Write ``basins.csv``, ``attractors.json``, ``config.toml``, ``basins.nc`` and
        ``basins.png`` into ``out`` (a path or an :class:`~geardyn.io.store.OutputFolder`)."""
        from geardyn.io.store import as_output
        from geardyn.plots import schedule
        from geardyn.plots.basins import draw_basins

        out = as_output(out, "basins", {"basins": self.plan.identity()})
        summary = {"omega": self.omega, **self.summary()}
        if self.problem is not None:
            summary["omega_meaning"] = self.problem.omega_meaning()
        written = [out.write_csv("basins.csv", self.columns()),
                   out.write_json("attractors.json", summary)]
        if self.problem is not None:
            written.append(out.write_text("config.toml", self.problem.to_toml()))
        written.append(out.write_netcdf("basins.nc", basins_dataset(
            self, attrs={**self.attrs(), **(attrs or {})})))
        plan = self.plan
        written += schedule(
            out, figures, "basins.png", draw_basins, self.ids, plan.x_values, plan.v_values,
            x_eq=plan.x_eq[plan.dof], dof=plan.dof,  # type: ignore[index]
            attractors=[(a.id, a.label, a.cells, a.x, a.v) for a in self.attractors],
            hb=[(m.x, m.v, m.stable) for m in self.hb], **self.figure_settings())()
        return written

    def report(self) -> list[str]:
        """The lines ``geardyn basins`` prints."""
        plan = self.plan
        omega = self.omega if self.omega is not None else plan.W
        lines = [f"basins: omega = {omega:g} (W = {plan.W:.6g}), grid {len(plan.x_values)} x "
                 f"{len(plan.v_values)} over x{plan.dof + 1} in [{plan.x_values[0]:g}, "
                 f"{plan.x_values[-1]:g}], x{plan.dof + 1}' in [{plan.v_values[0]:g}, "
                 f"{plan.v_values[-1]:g}]"]
        for a in self.attractors:
            lines.append(f"  A{a.id}: {a.label}, {100 * a.cells / self.ids.size:.1f}% of the "
                         f"grid, lambda = {a.lyapunov:.4g}/tau, {a.impact}")
        for m in self.hb:
            lines.append(f"  HB ({m.start}): period {m.period}, "
                         f"{'stable' if m.stable else 'unstable'} (|mu| = "
                         f"{m.max_multiplier:.4g}), x = {np.round(m.x, 6).tolist()}")
        return lines

    def columns(self) -> dict[str, list]:
        """``basins.csv``: ``x0, v0, attractor, motion, period`` then ``dx0, row, col,
        lyapunov, impact`` (``dx0 = x0 -`` the equilibrium value of the varied DOF)."""
        p = self.plan
        xe = p.x_eq[p.dof]  # type: ignore[index]
        cells = sorted(self.cells, key=lambda c: (c.row, c.col))
        return {
            "x0": [p.x_values[c.col] for c in cells],
            "v0": [p.v_values[c.row] for c in cells],
            "attractor": [int(self.ids[c.row, c.col]) for c in cells],
            "motion": [c.motion.motion for c in cells],
            "period": ["" if c.motion.period is None else c.motion.period for c in cells],
            "dx0": [p.x_values[c.col] - xe for c in cells],
            "row": [c.row for c in cells],
            "col": [c.col for c in cells],
            "lyapunov": [c.motion.lyapunov for c in cells],
            "impact": [c.motion.impact for c in cells],
        }

    def summary(self) -> dict[str, Any]:
        total = self.ids.size
        return {
            "dof": self.plan.dof + 1,
            "W": self.plan.W,
            "grid": list(self.plan.shape),
            "x_equilibrium": list(self.plan.x_eq or ()),
            "attractors": [dict(a.as_dict(), share=a.cells / total) for a in self.attractors],
            "hb": [m.as_dict() for m in self.hb],
        }


def run_basins(plan: BasinPlan, *, executor: Any = None, store: Any = None,
               progress: Any = None, on_chunk: Any = None, hb: bool = True,
               n_harmonics: int | None = None, hb_options: Any = None, problem: Any = None,
               omega: float | None = None) -> BasinResult:
    """Compute every row chunk (skipping stored ones), identify attractors, solve the HB
    markers (``hb``). An interruption or a lost cluster returns that status (the finished
    chunks are in ``store``; a rerun resumes)."""
    import time

    from geardyn.sweeps.executor import SerialExecutor
    from geardyn.sweeps.runner import MemoryStore, run_sweep

    t0 = time.perf_counter()
    outcome = run_sweep(plan.tasks(), compute_rows, executor=executor or SerialExecutor(),
                        store=store if store is not None else MemoryStore(),
                        encode=encode_cells, decode=decode_cells, progress=progress,
                        on_chunk=on_chunk, total=len(plan.tasks()))
    cells = [c for chunk in outcome.results.values() for c in chunk]
    if not outcome.success:
        return BasinResult(plan, np.zeros(plan.shape, dtype=np.int64), (), tuple(cells),
                           (), problem, omega, outcome.status, outcome.message,
                           time.perf_counter() - t0, outcome.computed, outcome.signal)
    ids, attractors = identify_attractors(cells, plan.shape, plan.match_tol, plan.cloud_tol)
    markers = hb_solutions(plan, attractors, cells, n_harmonics, hb_options=hb_options) \
        if hb else []
    return BasinResult(plan, ids, tuple(attractors), tuple(cells), tuple(markers), problem,
                       omega, Status.SUCCESS, outcome.message, time.perf_counter() - t0,
                       outcome.computed)


def default_ranges(system: System, W: float, dof: int = 0, half_width: float = 3.0
                   ) -> tuple[tuple[float, float], tuple[float, float]]:
    """Default ``(x range, v range)``: equilibrium +- 3 ``sx``, 0 +- 3 ``sv``."""
    from geardyn.integrate import static_equilibrium

    sx, sv = state_scales(system, W)
    xe = float(static_equilibrium(system, W)[dof])
    return (xe - half_width * sx, xe + half_width * sx), (-half_width * sv, half_width * sv)


def basins(system: System, W: float, *, grid: tuple[int, int] = (41, 41),
           x_range: tuple[float, float] | None = None,
           v_range: tuple[float, float] | None = None, dof: int = 0,
           settings: RecordSettings | None = None, classify_options: ClassifyOptions | None = None,
           hb: bool = True, jobs: int | None = 1, scheduler: str | None = None,
           client: Any = None, executor: Any = None, out: Any = None,
           progress: bool | None = False, **plan_options: Any) -> BasinResult:
    """Basins of attraction of ``system`` at base frequency ``W`` (module docstring).

    ``grid = (n_x, n_v)`` points over ``x_range`` (absolute values of DOF ``dof``, 0-based)
    and ``v_range`` (its velocity); defaults :func:`default_ranges`. Executors and ``out``
    as in :func:`geardyn.studies.diagram.bifurcation`.
    """
    from geardyn.sweeps.executor import make_executor
    from geardyn.sweeps.progress import Progress

    xr_, vr_ = default_ranges(system, W, dof)
    x_range = x_range or xr_
    v_range = v_range or vr_
    plan = BasinPlan(system, float(W), tuple(np.linspace(*x_range, grid[0])),
                     tuple(np.linspace(*v_range, grid[1])), dof=dof,
                     settings=settings or RecordSettings(),
                     classify=classify_options or ClassifyOptions(), **plan_options)
    ex = make_executor(jobs=jobs, scheduler=scheduler, client=client, executor=executor)
    store = None
    if out is not None:
        from geardyn.io.store import fingerprint
        from geardyn.sweeps.store import ChunkStore

        store = ChunkStore(out, fingerprint({"basins": plan.identity()}))
    try:
        with Progress(len(plan.tasks()), "basins", enabled=progress) as bar:
            return run_basins(plan, executor=ex, store=store, progress=bar, hb=hb)
    finally:
        if ex is not executor:
            ex.close()


def basins_dataset(result: BasinResult, *, attrs: Mapping[str, Any] | None = None) -> Any:
    """The dataset (:mod:`geardyn.io.netcdf3`; ``BasinResult.to_dataset()`` as xarray):
    attractor id, motion code, period, Lyapunov exponent per cell."""
    from geardyn.analysis.classify import MOTIONS
    from geardyn.io import netcdf3
    from geardyn.io.store import nc_attrs

    plan = result.plan
    shape = plan.shape
    motion = np.full(shape, -1, dtype=np.int8)
    period = np.zeros(shape, dtype=np.int32)
    lam = np.full(shape, np.nan)
    for c in result.cells:
        motion[c.row, c.col] = MOTIONS.index(c.motion.motion)
        period[c.row, c.col] = c.motion.period or 0
        lam[c.row, c.col] = c.motion.lyapunov
    flags = {"flag_values": np.arange(len(MOTIONS), dtype=np.int8),
             "flag_meanings": " ".join(m.replace("-", "_") for m in MOTIONS)}
    return netcdf3.dataset(
        {"attractor": (("v0", "x0"), result.ids.astype(np.int32),
                       {"long_name": "attractor id (1-based, see attrs.attractors)"}),
         "motion": (("v0", "x0"), motion, {"long_name": "motion class", **flags}),
         "period": (("v0", "x0"), period, {"long_name": "period (0: not periodic)"}),
         "lyapunov": (("v0", "x0"), lam, {"long_name": "largest Lyapunov exponent",
                                          "units": "1/tau"})},
        coords={"x0": ("x0", np.array(plan.x_values),
                       {"long_name": f"x{plan.dof + 1}(0)", "units": "dimensionless"}),
                "v0": ("v0", np.array(plan.v_values),
                       {"long_name": f"x{plan.dof + 1}'(0)", "units": "dimensionless"})},
        attrs=nc_attrs({"title": "geardyn basins of attraction", **result.summary(),
                        "plan": plan.identity(), **(attrs or {})}),
    )


__all__ = ["Attractor", "BasinPlan", "BasinResult", "Cell", "HBMarker", "basins",
           "basins_dataset", "default_ranges", "hb_solutions",
           "identify_attractors", "run_basins", "same_attractor"]
