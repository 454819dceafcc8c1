"""The amplitude-frequency study (seed Figs. 4-7b): everything ``geardyn frc`` does, as one
library call.

:func:`frc` traces the periodic steady states from ``start`` to ``stop`` by
pseudo-arclength continuation (:func:`geardyn.continuation.frc.frequency_response`, or
:func:`~geardyn.continuation.frc.parameter_response` in a model parameter at fixed
``omega``), with the Floquet stability of every point, its folds, jumps, period doublings,
Neimark-Sacker and grazing points; optionally one curve per value of a ``family`` parameter,
the linear overlay (no backlash, seed Fig. 4) and the period-2 branches born at the
period-doubling points. It returns a :class:`FrequencyResponse`: per-point arrays, the
special points, the options, ``table()`` (the rows of ``frc.csv``), ``to_dataset()`` (an
xarray Dataset) and ``write(folder)``.

Frequencies: ``omega`` is the user's frequency (``w1/w0`` for a gear pair, ``W`` for a
generic system); the continuation runs in the base frequency ``W`` through the problem's
:class:`~geardyn.model.frequency.FrequencyMap`.

Resume: with ``journal=PATH`` every point is appended to a JSON-lines journal as it is found
(:mod:`geardyn.continuation.journal`); a study stopped at any instant (Ctrl-C, SIGTERM, even
``kill -9``) and started again with the same inputs and journal continues from its last
saved point and computes the same bytes as an uninterrupted run. A journal of other inputs
is discarded. Ctrl-C / SIGTERM during the study return the finished points with status
``interrupted`` instead of raising.
"""

from __future__ import annotations

import math
import re
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from geardyn import interrupts
from geardyn.errors import ConfigError, ConvergenceError, NumericalError, interrupt_cause
from geardyn.status import Outcome, Status

#: every continuation point as it is found (append-only JSON lines)
JOURNAL = "frc.journal.jsonl"
#: the frc.csv columns every row has, in order (a leading parameter / family / curve column
#: comes first when used; further elements add q2_max ...)
COLUMNS = ("omega", "omega_mesh", "amplitude", "q_max", "q_min", "q_mean", "rms_dte_m",
           "stable", "impact", "max_multiplier", "branch", "period", "omega_base",
           "iterations", "step")
#: default names of the inputs in error messages (the command line passes its options')
NAMES = {"start": "start", "stop": "stop", "param": "param", "omega": "omega",
         "family": "family", "max_points": "max_points", "step": "step",
         "max_step": "max_step", "solver": "solver", "at": "at"}


# -- options ----------------------------------------------------------------------------------


@dataclass(frozen=True)
class FRCOptions:
    """The inputs of :func:`frc` besides the problem (what identifies a run).

    ``param``: ``omega`` or the continued model parameter (at fixed ``omega``); ``family``:
    ``(name, values)``, one curve per value; ``step``/``max_step``: first and largest
    arclength step (default range/100 and range/60); ``stability``: Floquet multipliers of
    every point.
    """

    start: float
    stop: float
    param: str = "omega"
    omega: float | None = None
    family: tuple[str, tuple[float, ...]] | None = None
    compare_linear: bool = False
    period_doubling: bool = False
    max_points: int = 1000
    step: float | None = None
    max_step: float | None = None
    stability: bool = True
    #: values of the continuation parameter at which every crossing of the traced curves
    #: is solved exactly (``at.csv``)
    at: tuple[float, ...] = ()
    #: ``hb`` (harmonic balance) or ``shooting`` (exact orbits on the exact Poincare map)
    solver: str = "hb"

    def identity(self) -> dict[str, Any]:
        """JSON-ready description (the run fingerprint hashes it)."""
        return {"param": self.param, "from": self.start, "to": self.stop,
                "omega": self.omega,
                "family": [self.family[0], list(self.family[1])] if self.family else None,
                "compare_linear": self.compare_linear, "max_points": self.max_points,
                "period_doubling": self.period_doubling, "step": self.step,
                "max_step": self.max_step, "stability": self.stability,
                **({"at": list(self.at)} if self.at else {}),
                **({"solver": self.solver} if self.solver != "hb" else {})}


@dataclass(frozen=True)
class CurveSpec:
    """One traced curve: a family value (or none), nonlinear or linear (b = 0)."""

    index: int
    label: dict[str, Any]
    family_value: float | None
    linear: bool

    @property
    def key(self) -> str:
        return f"{self.index}:" + ",".join(f"{k}={v}" for k, v in sorted(self.label.items()))


@dataclass
class CurveResult:
    """What one curve produced: its rows (in order), special points, jumps, branches."""

    spec: CurveSpec
    rows: list[dict] = field(default_factory=list)
    multipliers: list[list[complex]] = field(default_factory=list)
    special: list[dict] = field(default_factory=list)
    jumps: list[dict] = field(default_factory=list)
    branches: list[tuple[str, int, Any]] = field(default_factory=list)  # (id, period, Branch)
    stop_reason: str = "not started"
    status: Status = Status.SUCCESS
    seconds: float = 0.0
    notes: list[str] = field(default_factory=list)  # e.g. a period-2 switch that failed
    at_rows: list[dict] = field(default_factory=list)  # the solutions at options.at
    #: the curve's omega <-> W map (a family value may move the base frequency: f0 > 0 on a
    #: gear pair puts it at the rotation), set when the curve is traced; what its rows, stop
    #: line and solutions at given values are converted by
    fmap: Any = None


# -- the result ---------------------------------------------------------------------------------


@dataclass
class FrequencyResponse(Outcome):
    """The result of :func:`frc` (like ``scipy.integrate.solve_ivp``'s: arrays per point, a
    status and a message).

    Per point (one row of ``frc.csv``, in the order traced): :attr:`omega`,
    :attr:`omega_base` (``W``), :attr:`amplitude`, :attr:`q_max`, :attr:`q_min`,
    :attr:`stable`, :attr:`max_multiplier`, :attr:`multipliers` (complex, padded with NaN),
    :attr:`impact`, :attr:`branch`, :attr:`period`, :attr:`iterations`, :attr:`step`;
    ``column(name)`` gives any column. ``special_points`` and ``jumps`` are dicts (kind,
    omega, located, amplitude, multipliers, ...); ``curves`` holds each curve's branches
    (:class:`geardyn.continuation.frc.Branch`, with every solution) and why it stopped.
    """

    problem: Any
    options: FRCOptions
    curves: list[CurveResult]
    status: Status = Status.SUCCESS
    message: str = ""
    compute_s: float = 0.0
    restored_points: int = 0
    computed_points: int = 0
    signal: str | None = None  # the signal that interrupted the run
    journal: Path | None = None

    # -- per point ---------------------------------------------------------------------
    @property
    def rows(self) -> list[dict]:
        return [r for c in self.curves for r in c.rows]

    @property
    def special_points(self) -> list[dict]:
        return [s for c in self.curves for s in c.special]

    @property
    def jumps(self) -> list[dict]:
        return [j for c in self.curves for j in c.jumps]

    @property
    def stop_reasons(self) -> list[str]:
        return [c.stop_reason for c in self.curves]

    def column(self, name: str) -> np.ndarray:
        """Column ``name`` of :meth:`table` as an array (floats where numeric, ``NaN`` for
        missing values; strings for ``impact``, ``branch``, ``curve``)."""
        values = [r.get(name) for r in self.rows]
        if name in ("impact", "branch", "curve"):
            return np.array(["" if v is None else str(v) for v in values])
        return np.array([np.nan if v is None else float(v) for v in values], dtype=float)

    omega = property(lambda self: self.column("omega"))
    omega_base = property(lambda self: self.column("omega_base"))
    amplitude = property(lambda self: self.column("amplitude"))
    q_max = property(lambda self: self.column("q_max"))
    q_min = property(lambda self: self.column("q_min"))
    max_multiplier = property(lambda self: self.column("max_multiplier"))
    impact = property(lambda self: self.column("impact"))
    branch = property(lambda self: self.column("branch"))
    period = property(lambda self: self.column("period"))
    iterations = property(lambda self: self.column("iterations"))
    step = property(lambda self: self.column("step"))

    @property
    def stable(self) -> np.ndarray:
        """``True``/``False`` per point (``False`` also where stability was not computed:
        see ``options.stability``)."""
        return np.array([bool(r.get("stable")) for r in self.rows])

    @property
    def multipliers(self) -> np.ndarray:
        """Floquet multipliers per point, ``(points, n)``, decreasing modulus, NaN-padded."""
        mults = [m for c in self.curves for m in c.multipliers]
        width = max((len(m) for m in mults), default=0)
        out = np.full((len(mults), width), np.nan + 0j, dtype=complex)
        for i, m in enumerate(mults):
            m = np.asarray(m, dtype=complex)
            out[i, : m.size] = m[np.argsort(-np.abs(m), kind="stable")]
        return out

    @property
    def lead_columns(self) -> list[str]:
        """The leading columns of :meth:`table`: the continued parameter (when not omega),
        the family parameter, ``curve`` (with the linear overlay)."""
        o = self.options
        return (([o.param] if o.param != "omega" else []) + ([o.family[0]] if o.family else [])
                + (["curve"] if o.compare_linear else []))

    def table(self) -> dict[str, list]:
        """The ``frc.csv`` columns (name -> values, one per point)."""
        rows = self.rows
        names = list(dict.fromkeys(self.lead_columns + list(COLUMNS)))
        for r in rows:
            for k in r:
                if k not in names:
                    names.append(k)
        return {n: [r.get(n) for r in rows] for n in names}

    def at_table(self) -> dict[str, list]:
        """``at.csv``: one row per crossing of a traced curve with each value of
        ``options.at`` (every coexisting solution the run found there, solved exactly), in
        the columns of ``frc.csv`` plus the Floquet multipliers' moduli ``mu1_abs, mu2_abs,
        ...`` in decreasing order."""
        rows = [r for c in self.curves for r in c.at_rows]
        names = list(dict.fromkeys(self.lead_columns + list(COLUMNS)))
        for r in rows:
            for k in r:
                if k not in names and not k.startswith("mu"):
                    names.append(k)
        width = max((int(k[2:].split("_")[0]) for r in rows for k in r if k.startswith("mu")),
                    default=0)
        names += [f"mu{i}_abs" for i in range(1, width + 1)]
        return {n: [r.get(n) for r in rows] for n in names}

    def points(self) -> dict[str, Any]:
        """The ``points.json`` document: special points, jumps, stop reasons, figure
        settings and provenance."""
        out = {"special_points": self.special_points, "jumps": self.jumps,
               "stop_reasons": self.stop_reasons, "plot": self.plot_settings(),
               **self._provenance()}
        notes = [n for c in self.curves for n in c.notes]
        if notes:
            out["notes"] = notes
        out["status"] = self.status.value
        out["message"] = self.message
        if self.status is Status.INTERRUPTED:
            out["interrupted"] = True
        return out

    def _provenance(self) -> dict[str, Any]:
        return {"parameters": self.problem.parameters(),
                "solver": self.problem.solver_settings(), "param": self.options.param,
                "stop_reasons": self.stop_reasons, "options": self.options.identity()}

    def plot_settings(self) -> dict[str, Any]:
        """What ``frc.png`` needs besides the table (axis labels, grouping, title)."""
        from geardyn.studies.parameters import unit_of

        o, problem = self.options, self.problem
        x = o.param
        if x == "omega":
            xlabel = problem.frequency.label()
        else:
            xlabel = f"{x} [{unit_of(problem, x)}] at omega = {o.omega:g}"
        ylabel = ("amplitude of q = x1 - x2, (q_max - q_min)/2 (dimensionless)"
                  if problem.is_gear_pair
                  else "amplitude of q1, (q_max - q_min)/2 (dimensionless)")
        return {"x": x, "xlabel": xlabel, "ylabel": ylabel, "title": self.title(),
                "group_by": [c for c in self.lead_columns if c != x]}

    def title(self) -> str:
        problem, o = self.problem, self.options
        # shooting has no harmonic basis: the title names the method instead
        how = (f"{problem.n_harmonics} harmonics" if o.solver == "hb"
               else "shooting (exact orbits)")
        if problem.pair is not None:
            p = problem.pair
            varied = {o.family[0] if o.family else None, o.param}
            shown = ", ".join(f"{k} = {getattr(p, k):g}" for k in ("c0", "e0", "f0")
                              if k not in varied)
            name = f"preset {problem.preset}" if problem.preset else "gear pair"
            return f"{name}: {shown}, b/bc = {p.b / p.bc:g}, {how}"
        return f"generic system, {how}"

    # -- output ---------------------------------------------------------------------------
    def dataset_spec(self, attrs: dict | None = None) -> Any:
        """The ``frc.nc`` dataset (:mod:`geardyn.io.netcdf3`): every column over ``point``,
        every parameter, option and the special points as attributes."""
        from geardyn import __version__
        from geardyn.io.netcdf3 import table_dataset
        from geardyn.io.store import nc_attrs

        meta = {"geardyn_version": __version__, **self._provenance(),
                "special_points": self.special_points, "jumps": self.jumps,
                "status": self.status.value, "message": self.message,
                "config_toml": self.problem.to_toml(),
                "title": "geardyn amplitude-frequency curve (frc)", **(attrs or {})}
        return table_dataset(self.table(), nc_attrs(meta))

    def to_dataset(self) -> Any:
        """The result as an :class:`xarray.Dataset` (what ``frc.nc`` holds)."""
        return self.dataset_spec().to_xarray()

    def figure(self) -> Any:
        """``frc.png`` as a matplotlib figure (:func:`geardyn.plots.frc.figure`)."""
        from geardyn.plots.frc import figure

        return figure(self.table(), self.points())

    def write(self, out: Any, *, figures: Any = None, attrs: dict | None = None
              ) -> list[Path]:
        """Write ``frc.csv``, ``points.json`` and (unless interrupted) ``config.toml``,
        ``frc.nc`` and ``frc.png`` into ``out`` (a folder path or an
        :class:`~geardyn.io.store.OutputFolder`). ``figures`` is a figure worker
        (:mod:`geardyn.plots.worker`) that draws ``frc.png`` while the other files are
        written; ``attrs`` add provenance (e.g. the command line) to the dataset and
        ``points.json``."""
        from geardyn.io.store import as_output
        from geardyn.plots import schedule
        from geardyn.plots.frc import figure

        out = as_output(out, "frc", self.identity())
        cols = self.table()
        points = {**self.points(), **(attrs or {})}
        written = [out.write_csv("frc.csv", cols), out.write_json("points.json", points)]
        if self.status is Status.INTERRUPTED:
            return written
        wait = schedule(out, figures, "frc.png", figure, cols, points)
        if self.options.at:
            written.append(out.write_csv("at.csv", self.at_table()))
        written.append(out.write_text("config.toml", self.problem.to_toml()))
        written.append(out.write_netcdf("frc.nc", self.dataset_spec(attrs)))
        written += wait()
        return written

    def identity(self) -> dict[str, Any]:
        return study_identity(self.problem, self.options)

    def _stop_text(self, reason: str, fmap: Any = None) -> str:
        """A stop reason in the user's parameter: the driver's ``lam`` is ``W`` on a
        frequency curve (``omega`` by the curve's map ``fmap``, else the problem's), the
        parameter itself otherwise."""
        m = re.search(r"reached lam = (\S+)$", reason)
        if m is None:
            return reason
        try:
            lam = float(m.group(1))
        except ValueError:
            return reason
        if self.options.param == "omega":
            text = f"reached the end of the range, W = {lam:.8g} (omega = " \
                   f"{(fmap or self.problem.frequency).omega(lam):.8g})"
        else:
            text = f"reached the end of the range, {self.options.param} = {lam:.8g}"
        return reason[:m.start()] + text

    def summary(self) -> list[str]:
        """The lines ``geardyn frc`` prints."""
        o = self.options
        n = len(self.rows)
        lines = [f"frc: {len(self.curves)} curve(s), {n} points, "
                 f"{len(self.special_points)} special points in {self.compute_s:.2f} s of "
                 f"computation" + (f" (resumed: {self.restored_points} saved points reused, "
                                   f"{self.computed_points} computed)"
                                   if self.restored_points else "")]
        lines += [f"  stopped: {self._stop_text(c.stop_reason, c.fmap)}" for c in self.curves]
        lines += [f"  {n}" for c in self.curves for n in c.notes]
        for j in self.jumps:
            lines.append(f"  {j['kind']} at {o.param} = {j['at']:.6g}"
                         + ("" if j["located"] else " (bracketed)"))
        for v in o.at:  # the coexisting solutions found at each value (at.csv)
            found = [r for c in self.curves for r in c.at_rows if r.get(o.param) == v]
            stable = sum(1 for r in found if r.get("stable") is True)
            lines.append(f"  at {o.param} = {v:g}: {len(found)} solution(s) on the traced "
                         f"curves, {stable} stable" + ("" if found else " (none crossed)"))
        return lines


def study_identity(problem: Any, options: FRCOptions) -> dict[str, Any]:
    """What determines a study's results: the options, the preset and the resolved problem."""
    return {**options.identity(), "preset": problem.preset, "problem": problem.document}


# -- validation ---------------------------------------------------------------------------------


def check_options(problem: Any, o: FRCOptions, names: dict[str, str]) -> None:
    """Reject inputs that cannot work, naming the input (``names``) and the rule."""
    from geardyn.studies.parameters import is_gear_parameter, variant

    n = {**NAMES, **names}
    if o.solver not in ("hb", "shooting"):
        raise ConfigError(f"{n['solver']}: must be hb or shooting (got {o.solver!r})")
    if o.solver == "shooting":
        from geardyn.integrate.exact import require_time_invariant

        require_time_invariant(problem.system, f"{n['solver']} shooting", f"{n['solver']} hb")
    if o.param != "omega":
        if problem.gear is not None and not is_gear_parameter(o.param):
            from geardyn.model.params import PARAMETERS

            raise ConfigError(f"{n['param']} {o.param}: unknown gear parameter (known: omega, "
                              f"{', '.join(PARAMETERS)})")
        if problem.gear is None and not o.param.startswith("system."):
            raise ConfigError(f"{n['param']} {o.param}: a generic [system] takes omega or a "
                              f"config key path (e.g. system.forcing[1].cos)")
        if o.omega is None:
            raise ConfigError(f"{n['param']} {o.param}: needs {n['omega']} (the fixed "
                              f"frequency)")
        if not (math.isfinite(o.omega) and o.omega > 0):
            raise ConfigError(f"{n['omega']}: must be a finite number > 0 (got {o.omega!r})")
        for v in (o.start, o.stop):
            variant(problem, {o.param: v})  # validates the ends of the range
    elif not (o.start > 0 and o.stop > 0):
        raise ConfigError(f"{n['start']}/{n['stop']}: frequencies must be > 0 (got "
                          f"{o.start}, {o.stop})")
    for name in ("start", "stop"):
        v = getattr(o, name)
        if not math.isfinite(v):
            raise ConfigError(f"{n[name]}: must be a finite number (got {v!r})")
    if o.start == o.stop:
        raise ConfigError(f"{n['stop']}: must differ from {n['start']} (both {o.start})")
    if o.family is not None:
        fname, values = o.family
        if not values or not all(math.isfinite(v) for v in values):
            raise ConfigError(f"{n['family']}: must be NAME=v1,v2,... of finite numbers")
        if fname == o.param:
            raise ConfigError(f"{n['family']} {fname}: is also the continuation parameter")
        for v in values:
            variant(problem, {fname: v})
    if o.max_points < 1:
        raise ConfigError(f"{n['max_points']}: must be an integer >= 1 (got {o.max_points})")
    for name in ("step", "max_step"):
        v = getattr(o, name)
        if v is not None and not (math.isfinite(v) and v > 0):
            raise ConfigError(f"{n[name]}: must be a finite number > 0 (got {v!r})")
    lo, hi = min(o.start, o.stop), max(o.start, o.stop)
    for v in o.at:
        # the traced curves stop at the range's ends: a value outside it is never crossed
        if not (math.isfinite(v) and lo <= v <= hi):
            raise ConfigError(f"{n['at']} {v:g}: must lie in the traced range {n['start']} "
                              f"{o.start:g} .. {n['stop']} {o.stop:g}")


def curve_specs(o: FRCOptions) -> list[CurveSpec]:
    """The curves of a study, in the order they are traced."""
    values = o.family[1] if o.family else (None,)
    specs = []
    for value in values:
        label = {o.family[0]: value} if o.family else {}
        kinds = ((False, "nonlinear"), (True, "linear")) if o.compare_linear else ((False, None),)
        for linear, curve in kinds:
            specs.append(CurveSpec(len(specs), label | ({"curve": curve} if curve else {}),
                                   value, linear))
    return specs


# -- the study ----------------------------------------------------------------------------------


def frc(problem: Any, start: float, stop: float, *, param: str = "omega",
        omega: float | None = None, family: tuple[str, Sequence[float]] | None = None,
        compare_linear: bool = False, period_doubling: bool = False, max_points: int = 1000,
        step: float | None = None, max_step: float | None = None, stability: bool = True,
        at: Sequence[float] = (), solver: str | None = None,
        journal: str | Path | None = None,
        progress: Callable[[dict], None] | None = None,
        names: dict[str, str] | None = None) -> FrequencyResponse:
    """Amplitude-frequency curves of ``problem`` from ``start`` to ``stop``.

    ``problem``: a :class:`~geardyn.io.config.Problem`, :class:`~geardyn.GearPair`,
    :class:`~geardyn.System` or preset name (:func:`geardyn.io.config.as_problem`; its
    ``[solver]`` settings give the harmonics and the dead-zone method). ``start``, ``stop``:
    the range of ``omega`` (``w1/w0`` of a gear pair, ``W`` of a generic system), or of
    ``param`` (a gear parameter in SI units, or a config key path of a generic system) at
    the fixed ``omega``. ``family = (name, values)``: one curve per value; ``compare_linear``:
    also the curve without backlash; ``period_doubling``: at every located period-doubling
    point, switch to the period-2 branch (base ``W/2``) and trace it. ``at``: values (of
    ``omega``, or of ``param``) where every crossing of the traced curves is solved exactly
    (``at.csv``: all coexisting solutions found there, with their multipliers). ``solver``:
    ``hb`` (harmonic balance) or ``shooting`` (every point an exact orbit with its exact
    multipliers; time-invariant element stiffness); default the problem's ``solver.solver``.
    ``journal``: resume
    file (see the module text). ``progress(event)`` is called after every point with a dict
    (``curve``, ``curves``, ``label``, ``branch``, ``value``, ``points``, ``special``).
    ``names`` renames the inputs in error messages (the command line passes its options).

    Bad input raises :class:`~geardyn.errors.ConfigError`; a curve whose first point does
    not converge raises :class:`~geardyn.errors.ConvergenceError` with its residual. A
    branch that stops early (step too small, max_points) keeps its points: the result's
    ``status`` and ``message`` say so. Ctrl-C / SIGTERM return what finished (status
    ``interrupted``).
    """
    from geardyn.io.config import as_problem

    problem = as_problem(problem)
    fam = None
    if family is not None:
        fam = (str(family[0]), tuple(float(v) for v in family[1]))
    o = FRCOptions(float(start), float(stop), param, None if omega is None else float(omega),
                   fam, bool(compare_linear), bool(period_doubling), int(max_points),
                   None if step is None else float(step),
                   None if max_step is None else float(max_step), bool(stability),
                   tuple(float(v) for v in at), solver or problem.solver.solver)
    check_options(problem, o, names or {})
    study = _Study(problem, o, journal, progress)
    study.names = {**NAMES, **(names or {})}
    return study.run()


class _Study:
    """The running study: journal, resume state, progress and the curves so far."""

    def __init__(self, problem: Any, options: FRCOptions, journal: str | Path | None,
                 progress: Callable[[dict], None] | None) -> None:
        from geardyn.continuation.journal import Journal
        from geardyn.io.store import fingerprint

        self.problem = problem
        self.o = options
        self.progress = progress
        self.fingerprint = fingerprint({"command": "frc",
                                        "parameters": study_identity(problem, options)})
        self.journal = Journal(journal) if journal is not None else None
        self.saved = self._saved_states()
        self.curves: list[CurveResult] = []
        self.restored = 0
        self.computed = 0
        self.hb_options = problem.hb_options()
        self.basis = problem.basis()
        self.n_curves = len(curve_specs(options))
        self.names = {}

    # -- journal ------------------------------------------------------------------------------
    def _saved_states(self) -> dict:
        """``(curve key, branch id) -> saved state`` from the journal (a journal of other
        inputs, or none, is discarded and started anew)."""
        if self.journal is None:
            return {}
        records = self.journal.load()
        if not records or records[0].get("journal") != self.fingerprint:
            self.journal.remove()
            self.journal.append({"journal": self.fingerprint})
            return {}
        states: dict = {}
        for rec in records[1:]:
            st = states.setdefault((rec["k"], rec["b"]), {
                "points": [], "special_points": [], "rows": [], "multipliers": [],
                "next_ds": None, "stop_reason": None, "direction": None,
                "reference_index": None})
            if "end" in rec:
                st["stop_reason"] = rec["end"]
                continue
            state = rec["state"]
            st["points"].append(state["point"])
            st["special_points"] += state["special"]
            st["next_ds"] = state["next_ds"]
            st["reference_index"] = state.get("reference_index")
            st["rows"].append(rec["row"])
            stab = state["point"].get("stability")
            st["multipliers"].append([complex(a, b) for a, b in stab["multipliers"]]
                                     if stab else [])
            st["direction"] = rec.get("dir")
        return {k: v for k, v in states.items() if v["points"]}

    def _append(self, record: dict) -> dict:
        return self.journal.append(record) if self.journal is not None else record

    # -- running ------------------------------------------------------------------------------
    def run(self) -> FrequencyResponse:
        from threadpoolctl import threadpool_limits

        from geardyn.harmonic.newton import STRUCTURED_MIN_HARMONICS

        t0 = time.perf_counter()
        status, message, signal_name = Status.SUCCESS, "", None
        if self.basis.n_harmonics >= STRUCTURED_MIN_HARMONICS:
            # the structured solves factorise with scipy's own BLAS: load it now, so that the
            # limit covers it (a library loaded later keeps its default thread count)
            import scipy.linalg  # noqa: F401
        try:
            # one BLAS thread: the factorisations have at most a few hundred unknowns, too
            # small to gain from threads, and on a busy machine a threaded BLAS spins (the
            # 300-harmonic Table 1 curve took 31 s with two threads, 8.6 s with one)
            with threadpool_limits(limits=1):
                for spec in curve_specs(self.o):
                    self.curves.append(CurveResult(spec))
                    self._curve(self.curves[-1])
        except BaseException as exc:
            cause = exc if isinstance(exc, KeyboardInterrupt) else interrupt_cause(exc)
            if cause is None:
                raise
            import signal as _signal

            signum = int(getattr(cause, "signum", _signal.SIGINT))
            signal_name = _signal.Signals(signum).name
            status = Status.INTERRUPTED
            n = sum(len(c.rows) for c in self.curves)
            message = (f"interrupted ({signal_name}): {n} finished points kept"
                       + ("; run again with the same journal to resume"
                          if self.journal is not None else ""))
            if self.curves:
                self.curves[-1].stop_reason = "interrupted"
                self.curves[-1].status = Status.INTERRUPTED
        finally:
            if self.journal is not None:
                self.journal.close()
        if status is Status.SUCCESS:
            failed = [c for c in self.curves if not c.status.success]
            if failed:
                status = failed[0].status
                message = "; ".join(f"curve {c.spec.key}: {c.stop_reason}" for c in failed)
            else:
                message = f"{len(self.curves)} curve(s) traced to the end of the range"
        return FrequencyResponse(self.problem, self.o, self.curves, status, message,
                                 time.perf_counter() - t0, self.restored, self.computed,
                                 signal_name, self.journal.path if self.journal else None)

    def _curve(self, curve: CurveResult) -> None:
        """Trace one curve (its period-1 branch, then its period-2 branches)."""
        from geardyn.continuation.frc import default_options
        from geardyn.studies.parameters import variant

        t0 = time.perf_counter()
        o, spec = self.o, curve.spec
        fixed = {o.family[0]: spec.family_value} if o.family else {}
        if o.param == "omega":
            system, fmap = variant(self.problem, fixed, linear=spec.linear)
            lam_from, lam_to = fmap.base(o.start), fmap.base(o.stop)
            W, to_omega = None, fmap.omega
        else:
            sys0, fmap = variant(self.problem, {**fixed, o.param: o.start}, linear=spec.linear)
            _, fmap1 = variant(self.problem, {**fixed, o.param: o.stop}, linear=spec.linear)
            if fmap.base_per_omega != fmap1.base_per_omega:
                raise ConfigError(f"{self.names.get('param', 'param')} {o.param}: the range "
                                  f"switches the torque fluctuation "
                                  f"on or off (it changes the base frequency); keep both ends "
                                  f"on one side of 0")
            system, lam_from, lam_to = sys0, o.start, o.stop
            W, to_omega = fmap.base(o.omega), None
        span = abs(lam_to - lam_from)
        extra = {}
        if o.step:
            extra["ds"] = min(o.step, o.max_step or span)
        if o.max_step:
            extra["ds_max"] = max(o.max_step, o.step or 0)
        copt = default_options(lam_from, lam_to, tol=max(self.hb_options.tol, 1e-10),
                               max_points=o.max_points, **extra)
        curve.fmap = fmap
        ctx = {"to_omega": to_omega, "curve": curve}
        try:
            branch = self._trace(curve, system, W, fixed, lam_from, lam_to, copt, ctx)
        except ConvergenceError as exc:
            raise ConvergenceError(f"continuation could not start ({exc})",
                                   residual=exc.residual, iterations=exc.iterations,
                                   where=f"{o.param} = {o.start:.6g}") from None
        except ArithmeticError as exc:
            raise NumericalError(f"continuation failed: {type(exc).__name__}: {exc}") from exc
        curve.branches.append((str(spec.index), 1, branch))
        if branch.status.success and branch.points and branch.points[-1].lam == lam_from \
                and len(branch.points) > 1:
            # the branch turned at a fold and left the range where it began (a strand of
            # the curve that does not cross it, e.g. a superharmonic loop): the rest of the
            # curve is traced from the other end, as branch "<curve>r"
            back_opt = default_options(lam_to, lam_from, tol=copt.tol, max_points=o.max_points,
                                       **extra)
            back = self._trace(curve, system, W, fixed, lam_to, lam_from, back_opt, ctx,
                               branch_id=f"{spec.index}r")
            curve.branches.append((f"{spec.index}r", 1, back))
        if o.period_doubling and o.param == "omega":
            curve.branches += self._period_doubled(branch, copt, ctx)
        for branch_id, period, br in curve.branches:
            self._collect(curve, br, branch_id, period, ctx)
        if o.at:
            self._solutions_at(curve, ctx)
        curve.stop_reason = "; ".join(f"branch {b_id}: {br.stop_reason}"
                                      for b_id, _, br in curve.branches)
        bad = [br for _, _, br in curve.branches[:1] if not br.status.success]
        curve.status = bad[0].status if bad else Status.SUCCESS
        curve.seconds = time.perf_counter() - t0

    def _trace(self, curve, system, W, fixed, lam_from, lam_to, copt, ctx, branch_id=None):
        from geardyn.continuation.frc import frequency_response, parameter_response
        from geardyn.studies.parameters import builder

        o, spec = self.o, curve.spec
        bid = str(spec.index) if branch_id is None else branch_id
        resume, on_state, finish = self._recorder(curve, bid, 1, ctx)
        stab = o.stability
        if o.solver == "shooting":
            branch = self._trace_shooting(system, W, fixed, lam_from, lam_to, copt, spec,
                                          resume, on_state)
            finish(branch)
            return branch
        if o.param == "omega":
            branch = frequency_response(system, lam_from, lam_to, self.basis,
                                        hb_options=self.hb_options, options=copt,
                                        stability=stab, resume=resume, on_state=on_state)
        else:
            # a key path is written into the resolved system (no config resolution per value)
            build = builder(self.problem, o.param, fixed, linear=spec.linear)

            branch = parameter_response(build, o.param, W, lam_from, lam_to, self.basis,
                                        hb_options=self.hb_options, options=copt,
                                        stability=stab, resume=resume, on_state=on_state)
        finish(branch)
        return branch

    def _trace_shooting(self, system, W, fixed, lam_from, lam_to, copt, spec, resume,
                        on_state):
        """The curve by shooting continuation (:mod:`geardyn.continuation.shooting`)."""
        from geardyn.continuation import shooting as sc
        from geardyn.studies.parameters import variant
        from geardyn.studies.steady import shooting_options

        o = self.o
        kw = dict(periods=self.problem.solver.subharmonic,
                  shooting=shooting_options(self.problem), options=copt,
                  stability=o.stability, resume=resume, on_state=on_state)
        if o.param == "omega":
            return sc.frequency_response(system, lam_from, lam_to, **kw)

        def build(v):
            return variant(self.problem, {**fixed, o.param: v}, linear=spec.linear)[0]

        return sc.parameter_response(build, o.param, W, lam_from, lam_to, **kw)

    def _recorder(self, curve: CurveResult, branch_id: str, period: int, ctx: dict,
                  journal_id: str | None = None):
        """``(resume state or None, on_state, finish)`` of one branch (``journal_id``: its
        key in the journal when not ``branch_id``)."""
        from geardyn.analysis.measures import solution_row
        from geardyn.continuation.journal import state_record

        o = self.o
        key, jid = curve.spec.key, branch_id if journal_id is None else journal_id
        st = self.saved.get((key, jid))
        # rows go straight into the curve, in the order traced (its branches one after the
        # other): an interruption keeps every finished point
        rows, mults = curve.rows, curve.multipliers
        resume = None
        if st is not None:
            rows += st["rows"]
            mults += st["multipliers"]
            self.restored += len(st["rows"])
            resume = {k: st[k] for k in ("points", "special_points", "next_ds",
                                         "stop_reason", "direction", "reference_index")}
        n_special = [len(st["special_points"]) if st else 0]
        fmap, to_omega = ctx["curve"].fmap, ctx["to_omega"]

        def on_state(cont, p):
            omega = to_omega(p.lam) if o.param == "omega" else o.omega
            row = {o.param: p.lam} if o.param != "omega" else {}
            row.update(curve.spec.label)
            row.update(solution_row(p.solution, omega=omega, omega_mesh=fmap.mesh(omega),
                                    dte_scale=(self.problem.gear.dte_scale
                                               if self.problem.gear is not None else None),
                                    stability=p.stability, branch=branch_id))
            row["period"] = period
            row["omega_base"] = float(p.solution.omega)
            row["iterations"] = int(p.iterations)
            row["step"] = float(p.ds)
            mu = ([] if p.stability is None
                  else [complex(m) for m in np.asarray(p.stability.multipliers)])
            if self.journal is not None:
                rec = {"k": key, "b": jid, "state": state_record(cont, p, n_special[0]),
                       "row": row}
                if period != 1:
                    rec["dir"] = int(cont.options.direction)
                with interrupts.deferred():  # the journal and the rows stay in step
                    # the row as read back: a resumed run restores exactly these bytes
                    row = self.journal.append(rec, part="row")
                    n_special[0] = len(cont.special_points)
                    rows.append(row)
                    mults.append(mu)
                    self.computed += 1
            else:
                rows.append(row)
                mults.append(mu)
                self.computed += 1
            if self.progress is not None:
                self.progress({"curve": curve.spec.index + 1, "curves": self.n_curves,
                               "label": curve.spec.label, "branch": branch_id,
                               "value": (omega if o.param == "omega" else p.lam),
                               "points": sum(len(c.rows) for c in self.curves),
                               "special": len(self.curves_special) + len(cont.special_points)})

        def finish(branch):
            if st is None or st["stop_reason"] is None:
                self._append({"k": key, "b": jid, "end": branch.stop_reason})

        return resume, on_state, finish

    @property
    def curves_special(self) -> list[dict]:
        return [s for c in self.curves for s in c.special]

    def _period_doubled(self, branch, copt, ctx) -> list:
        """Period-2 branches born at the located period-doubling points of ``branch``."""
        from geardyn.continuation.switching import period_doubled_branch

        curve = ctx["curve"]
        out, ends = [], []
        pds = [s for s in branch.special_points if s.kind == "period_doubling" and s.located]
        for attempt, sp in enumerate(pds):
            # the end of a traced branch is detected to within a step, not located
            if any(abs(sp.lam - e) <= copt.ds_max for e in ends):
                continue  # the other end of a period-2 branch already traced
            branch_id = f"{curve.spec.index}.{len(out) + 1}"
            resume, on_state, finish = self._recorder(curve, branch_id, 2, ctx,
                                                      f"{curve.spec.index}:pd{attempt}")
            try:
                if self.o.solver == "shooting":
                    from geardyn.continuation.shooting import period_doubled_branch as switch

                    b2 = switch(sp.solution, copt, stability=self.o.stability, resume=resume,
                                on_state=on_state)
                else:
                    b2 = period_doubled_branch(sp.solution, copt, hb_options=self.hb_options,
                                               stability=self.o.stability, resume=resume,
                                               on_state=on_state)
            except NumericalError as exc:
                keep = [i for i, r in enumerate(curve.rows) if r.get("branch") != branch_id]
                curve.rows[:] = [curve.rows[i] for i in keep]
                curve.multipliers[:] = [curve.multipliers[i] for i in keep]
                curve.notes.append(f"period doubling at W = {sp.lam:.6g}: {exc}")
                continue
            finish(b2)
            ends.append(b2.points[-1].lam)
            out.append((branch_id, 2, b2))
        return out

    def _solutions_at(self, curve: CurveResult, ctx: dict) -> None:
        """Every crossing of the curve's branches with the values of ``options.at``."""
        from geardyn.analysis.measures import solution_row

        o, fmap = self.o, curve.fmap
        dte = self.problem.gear.dte_scale if self.problem.gear is not None else None
        for value in o.at:
            lam = fmap.base(value) if o.param == "omega" else value
            for branch_id, period, br in curve.branches:
                for p in br.at(lam):
                    omega = value if o.param == "omega" else o.omega
                    row = {o.param: value} if o.param != "omega" else {}
                    row.update(curve.spec.label)
                    row.update(solution_row(p.solution, omega=omega,
                                            omega_mesh=fmap.mesh(omega), dte_scale=dte,
                                            stability=p.stability, branch=branch_id))
                    row.update(period=period, omega_base=float(p.solution.omega),
                               iterations=int(p.iterations), step=float(p.ds))
                    if p.stability is not None:
                        mu = np.sort(np.abs(np.asarray(p.stability.multipliers)))[::-1]
                        for k, m in enumerate(mu, 1):
                            row[f"mu{k}_abs"] = float(m)
                    curve.at_rows.append(row)

    def _collect(self, curve: CurveResult, br, branch_id: str, period: int, ctx: dict) -> None:
        o = self.o
        fmap, to_omega = ctx["curve"].fmap, ctx["to_omega"]
        for sp in br.special_points:
            d = sp.as_dict()
            d["omega"] = to_omega(sp.lam) if o.param == "omega" else o.omega
            if o.param != "omega":
                d[o.param] = sp.lam
            d.pop("lam")
            if fmap.mesh_per_omega is not None:
                d["omega_mesh"] = fmap.mesh(d["omega"])
            d.update(curve.spec.label)
            d["branch"] = branch_id
            d["period"] = period
            curve.special.append(d)
        for j in br.jumps():
            at = to_omega(j["lam"]) if o.param == "omega" else j["lam"]
            curve.jumps.append({"kind": j["kind"], "at": at, "parameter": o.param,
                                "amplitude": j["amplitude_before"], "located": j["located"],
                                "branch": branch_id, "period": period, **curve.spec.label})


__all__ = ["COLUMNS", "JOURNAL", "FRCOptions", "FrequencyResponse", "frc"]
