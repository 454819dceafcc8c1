"""Two-parameter maps (``geardyn map``): where in the plane of the frequency ``omega`` and a
parameter each regime exists, and where its boundaries lie.

:func:`map` (also :func:`regime_map`) does two things:

1. **Boundary curves.** Frequency branches over ``[omega_from, omega_to]`` at ``starts``
   parameter values (interior points of the range) give special points (folds,
   period doublings, Neimark-Sacker and grazing points); each one not already on a traced
   curve starts a boundary curve, continued in two parameters over the whole range
   (:func:`geardyn.continuation.twoparameter.continue_boundary`: minimally augmented
   systems, both ways, through cusps and turning points, past the parameter values where
   the start branch loses them), with its codimension-2 points (cusps, isola births and
   deaths, strong resonances, fold-flip, grazing intersections) located or bracketed.
2. **Regime chart.** A grid of ``N`` omegas by ``M`` parameter values, every cell
   classified by time integration the way ``geardyn bifurcation`` does it, in three chains
   (``static``, ``up``, ``down``: :mod:`geardyn.studies.chart`), on any executor, resumable.

It returns a :class:`MapResult`: the curves (``curves_table()`` = ``curves.csv``), the
codimension-2 points (``points()`` = ``points.json``), the chart (``map_table()`` =
``map.csv``), ``to_dataset()`` (``map.nc``), ``figure()`` (``map.png``) and ``write(folder)``.

Frequencies: ``omega`` is ``w1/w0`` of a gear pair (``W = base_per_omega * omega``) or ``W``
of a generic system; the parameter is a gear parameter (SI units) or a config key path of a
generic system (``system.forcing[2].cos``). The solver (:data:`SOLVERS`) is harmonic
balance (``hb``) or shooting on the exact Poincare map (``shooting``: start branches by
shooting continuation, curves by :class:`~geardyn.continuation.shooting_family.ShootingFamily`,
every point an exact orbit; needs time-invariant element stiffness).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from geardyn.analysis.classify import ClassifyOptions
from geardyn.analysis.poincare import RecordSettings
from geardyn.errors import ConfigError, ConvergenceError, NumericalError, interrupt_cause
from geardyn.status import Outcome, Status
from geardyn.studies.chart import CHAINS

#: the boundary kinds and their short names on the command line
KINDS = ("fold", "period_doubling", "neimark_sacker", "grazing")
SHORT = {"fold": "fold", "pd": "period_doubling", "ns": "neimark_sacker",
         "grazing": "grazing"}
#: the map.csv columns (the parameter's own name replaces NAME)
MAP_COLUMNS = ("omega", "NAME", "chain", "motion", "period", "lyapunov", "impact")
#: the curves.csv columns
CURVE_COLUMNS = ("curve", "kind", "omega", "NAME", "amplitude")
#: the journal of the finished boundary curves inside a map's folder (a rerun restores them)
CURVES_JOURNAL = "curves.journal.jsonl"
#: the inputs that decide the boundary curves (the chart's do not)
CURVE_INPUTS = ("param", "from", "to", "omega_from", "omega_to", "curves", "solver", "starts",
                "start_at", "start_max_step", "max_curves", "max_points")
#: default names of the inputs in error messages (the command line passes its options')
NAMES = {"param": "param", "start": "start", "stop": "stop", "omega_from": "omega_from",
         "omega_to": "omega_to", "grid": "grid", "curves": "curves", "solver": "solver",
         "starts": "starts", "integrator": "integrator", "max_points": "max_points",
         "start_at": "start_at", "start_max_step": "start_max_step",
         "max_curves": "max_curves"}


def _family_builder(problem: Any, param: str, p_range: tuple[float, float] | None = None
                    ) -> Callable[[float], Any]:
    """``value -> System`` of ``problem`` over ``param`` (systems built by
    :func:`~geardyn.studies.parameters.builder`; for a gear parameter the system is affine in,
    interpolated over ``p_range``: :func:`~geardyn.studies.parameters.affine_builder`)."""
    from geardyn.studies.parameters import affine_builder, builder

    build = builder(problem, param)
    if problem.gear is not None and p_range is not None:
        pair = problem.gear.pair

        def check(v: float) -> None:  # the gear field's own rule, as the exact build
            variant_check(pair, param, v)


        build = affine_builder(build, *p_range, check=check) or build
    return build


def _hb_family(problem: Any, param: str, p_range: tuple[float, float] | None = None) -> Any:
    """The harmonic-balance family of ``problem`` over ``param``
    (:class:`~geardyn.continuation.family.HBFamily`; systems by :func:`_family_builder`)."""
    from geardyn.continuation.family import HBFamily

    hbo = problem.hb_options()
    return HBFamily(_family_builder(problem, param, p_range), problem.basis(), hbo.method,
                    hbo.aft_samples)


def _shooting_family(problem: Any, param: str, p_range: tuple[float, float] | None = None,
                     solver_name: str = "solver") -> Any:
    """The shooting family of ``problem`` over ``param``
    (:class:`~geardyn.continuation.shooting_family.ShootingFamily`: exact orbits of
    ``problem.solver.subharmonic`` base periods, systems by :func:`_family_builder`, the
    velocity scale of the problem's own system for every parameter value). A system with
    time-varying element stiffness is a one-line :class:`ConfigError` naming
    ``solver_name``."""
    from geardyn.continuation.shooting_family import ShootingFamily
    from geardyn.integrate.exact import require_time_invariant
    from geardyn.shooting.problem import default_velocity_scale
    from geardyn.studies.steady import shooting_options

    what, other = f"{solver_name} shooting", f"{solver_name} hb"
    require_time_invariant(problem.system, what, other)
    return ShootingFamily(_family_builder(problem, param, p_range),
                          periods=problem.solver.subharmonic,
                          options=shooting_options(problem).exact,
                          velocity_scale=default_velocity_scale(problem.system),
                          what=what, other=other)


def variant_check(pair: Any, name: str, value: float) -> None:
    """Raise the :class:`ConfigError` the gear pair gives for ``name = value`` (its field
    rule: the other fields are the pair's, validated)."""
    from geardyn.model.params import _check
    from geardyn.studies.parameters import _typed

    key = name.removeprefix("gear.")
    _check(key, _typed(key, value))


#: solver name -> family builder ``(problem, param, parameter range) -> family``
SOLVERS: dict[str, Callable[..., Any]] = {"hb": _hb_family, "shooting": _shooting_family}
#: solvers announced but not in this build
PLANNED_SOLVERS: dict[str, str] = {}


# -- options -------------------------------------------------------------------------------------


@dataclass(frozen=True)
class MapOptions:
    """The inputs of :func:`map` besides the problem (what identifies a run).

    ``grid = (N, M)``: ``N`` omegas by ``M`` parameter values (``None``: curves only);
    ``curves``: the boundary kinds traced; ``starts``: parameter values whose frequency
    branches give the start points (``starts`` interior points of the range, or the values
    ``start_at``); ``start_max_step``: the largest arclength step of those branches
    (``None``: the ``frc`` default, range / 60); ``max_curves``: bound on the curves traced
    (``None``: one from every special point not on a traced curve), the special points taken
    the first and last of each kind along each start branch first (for folds: the jumps of
    full sweeps), then the largest amplitude first; ``max_points``: bound per boundary curve
    (each way).
    """

    param: str
    start: float
    stop: float
    omega_from: float
    omega_to: float
    grid: tuple[int, int] | None = (40, 20)
    curves: tuple[str, ...] = KINDS
    solver: str = "hb"
    starts: int = 3
    chains: tuple[str, ...] = CHAINS
    #: the chart's integrator (``None``: exact whenever the element stiffness is
    #: time-invariant, else newmark; :func:`resolve_options` fills it in)
    integrator: str | None = None
    settings: RecordSettings = field(default_factory=RecordSettings)
    classify: ClassifyOptions = field(default_factory=ClassifyOptions)
    max_points: int = 600
    #: omegas per chart chunk (``None``: from the problem, about 0.3 s of work each)
    omegas_per_chunk: int | None = None
    start_at: tuple[float, ...] | None = None
    start_max_step: float | None = None
    max_curves: int | None = None

    def identity(self) -> dict[str, Any]:
        return {"param": self.param, "from": self.start, "to": self.stop,
                "omega_from": self.omega_from, "omega_to": self.omega_to,
                "grid": list(self.grid) if self.grid else None, "curves": list(self.curves),
                "solver": self.solver, "starts": self.starts, "chains": list(self.chains),
                "integrator": self.integrator, "settings": self.settings.as_dict(),
                "classify": self.classify.as_dict(), "max_points": self.max_points,
                "omegas_per_chunk": self.omegas_per_chunk,
                "start_at": list(self.start_at) if self.start_at is not None else None,
                "start_max_step": self.start_max_step, "max_curves": self.max_curves}

    def chart_plan(self, problem: Any) -> Any:
        """The :class:`~geardyn.studies.chart.ChartPlan` of the grid."""
        from geardyn.studies.chart import ChartPlan

        return ChartPlan(problem, self.param, self.omegas(), self.values(), self.settings,
                         self.classify, self.chains, self.integrator, self.omegas_per_chunk)

    def start_values(self) -> list[float]:
        """The parameter values of the start branches: ``start_at``, else ``starts``
        interior points of the range."""
        if self.start_at is not None:
            return [float(v) for v in self.start_at]
        return [float(v) for v in np.linspace(self.start, self.stop, self.starts + 2)[1:-1]]

    def omegas(self) -> tuple[float, ...]:
        return tuple(float(w) for w in np.linspace(self.omega_from, self.omega_to,
                                                   self.grid[0]))

    def values(self) -> tuple[float, ...]:
        return tuple(float(v) for v in np.linspace(self.start, self.stop, self.grid[1]))


def parse_curves(text: str, name: str = "--curves") -> tuple[str, ...]:
    """``"fold,pd,ns,grazing"`` -> the boundary kinds (``ConfigError`` naming the option);
    ``"none"`` -> no curves (the regime chart alone)."""
    if text.strip().lower() == "none":
        return ()
    out = []
    for item in (t.strip() for t in text.split(",")):
        if not item:
            continue
        kind = SHORT.get(item, item if item in KINDS else None)
        if kind is None:
            raise ConfigError(f"{name}: each item one of fold, pd, ns, grazing (got {item!r})")
        if kind not in out:
            out.append(kind)
    if not out:
        raise ConfigError(f"{name}: name at least one of fold, pd, ns, grazing, or none")
    return tuple(out)


def check_options(problem: Any, o: MapOptions, names: dict[str, str] | None = None) -> None:
    """Reject inputs that cannot work, naming the input (``names``) and the rule."""
    from geardyn.studies.parameters import is_gear_parameter, variant

    n = {**NAMES, **(names or {})}
    if problem.gear is not None and not is_gear_parameter(o.param):
        from geardyn.model.params import PARAMETERS

        raise ConfigError(f"{n['param']} {o.param}: must be a gear parameter (known: "
                          f"{', '.join(PARAMETERS)})")
    if problem.gear is None and not o.param.startswith("system."):
        raise ConfigError(f"{n['param']} {o.param}: a generic [system] takes a config key "
                          f"path (e.g. system.forcing[2].cos)")
    for key in ("start", "stop", "omega_from", "omega_to"):
        v = getattr(o, key)
        if not math.isfinite(v):
            raise ConfigError(f"{n[key]}: must be a finite number (got {v!r})")
    if o.start == o.stop:
        raise ConfigError(f"{n['stop']}: must differ from {n['start']} (both {o.start:g})")
    for key in ("omega_from", "omega_to"):
        if getattr(o, key) <= 0:
            raise ConfigError(f"{n[key]}: must be a finite number > 0 (got {getattr(o, key)!r})")
    if o.omega_from == o.omega_to:
        raise ConfigError(f"{n['omega_to']}: must differ from {n['omega_from']} (both "
                          f"{o.omega_from:g})")
    if o.grid is not None:
        if len(o.grid) != 2 or not all(isinstance(k, int) and k >= 1 for k in o.grid):
            raise ConfigError(f"{n['grid']}: must be NxM with integers N, M >= 1 (got "
                              f"{o.grid!r})")
    if not o.curves and o.grid is None:
        raise ConfigError(f"{n['curves']} none: nothing to compute without the regime chart "
                          f"(name a boundary kind or give the grid)")
    for kind in o.curves:
        if kind not in KINDS:
            raise ConfigError(f"{n['curves']}: each one of fold, pd, ns, grazing (got {kind!r})")
    if o.solver in PLANNED_SOLVERS:
        raise ConfigError(f"{n['solver']} {o.solver}: {PLANNED_SOLVERS[o.solver]}")
    if o.solver not in SOLVERS:
        raise ConfigError(f"{n['solver']}: one of {', '.join([*SOLVERS, *PLANNED_SOLVERS])} "
                          f"(got {o.solver!r})")
    if o.solver == "shooting":  # the exact map needs time-invariant element stiffness
        from geardyn.integrate.exact import require_time_invariant

        require_time_invariant(problem.system, f"{n['solver']} shooting", f"{n['solver']} hb")
    if not (isinstance(o.starts, int) and o.starts >= 1):
        raise ConfigError(f"{n['starts']}: must be an integer >= 1 (got {o.starts!r})")
    if o.start_at is not None:
        lo_, hi_ = sorted((o.start, o.stop))
        if not o.start_at:
            raise ConfigError(f"{n['start_at']}: name at least one value")
        for v in o.start_at:
            if not (math.isfinite(v) and lo_ <= v <= hi_):
                raise ConfigError(f"{n['start_at']}: each value within [{lo_:g}, {hi_:g}] "
                                  f"(got {v!r})")
    if o.start_max_step is not None and not (math.isfinite(o.start_max_step)
                                             and o.start_max_step > 0):
        raise ConfigError(f"{n['start_max_step']}: must be a finite number > 0 (got "
                          f"{o.start_max_step!r})")
    if o.max_curves is not None and not (isinstance(o.max_curves, int) and o.max_curves >= 1):
        raise ConfigError(f"{n['max_curves']}: must be an integer >= 1 (got "
                          f"{o.max_curves!r})")
    if not (isinstance(o.max_points, int) and o.max_points >= 2):
        raise ConfigError(f"{n['max_points']}: must be an integer >= 2 (got {o.max_points!r})")
    if o.grid is not None:
        from geardyn.analysis.recording import check_integrator

        check_integrator(o.integrator or "newmark", problem.system, n.get("integrator",
                                                                          "integrator"))
    maps = []
    for v in (o.start, o.stop):
        try:
            system_v, fmap_v = variant(problem, {o.param: v})
        except ConfigError as exc:
            raise ConfigError(f"{n['start'] if v == o.start else n['stop']} {v:g}: {exc}"
                              ) from None
        if o.solver == "shooting":  # (the parameter may be a stiffness variation)
            require_time_invariant(system_v, f"{n['solver']} shooting at {o.param} = {v:g}",
                                   f"{n['solver']} hb")
        maps.append(fmap_v)
    if maps[0].base_per_omega != maps[1].base_per_omega:
        raise ConfigError(f"{n['param']} {o.param}: the range changes the base frequency "
                          f"(the torque fluctuation switches on or off); keep both ends on one "
                          f"side of it")


# -- the result -----------------------------------------------------------------------------------


@dataclass
class TracedCurve:
    """One boundary curve of a map: its id, the curve (W, parameter, solutions, its
    codimension-2 points) and the special point it started from."""

    id: str
    curve: Any  # BoundaryCurve
    omega: np.ndarray
    source: dict
    seconds: float = 0.0  # computation time of the curve (run.json, not the result files)


@dataclass
class MapResult(Outcome):
    """The result of :func:`map` (like ``solve_ivp``'s: arrays, a status and a message)."""

    problem: Any
    options: MapOptions
    curves: list[TracedCurve]
    codim2: list[dict]
    chart: Any = None  # ChartOutcome
    status: Status = Status.SUCCESS
    message: str = ""
    curves_s: float = 0.0
    chart_s: float = 0.0
    notes: list[str] = field(default_factory=list)
    signal: str | None = None

    @property
    def compute_s(self) -> float:
        return self.curves_s + self.chart_s

    @property
    def name(self) -> str:
        return self.options.param

    # -- tables ----------------------------------------------------------------------------
    def curves_table(self) -> dict[str, list]:
        """``curves.csv``: ``curve, kind, omega, NAME, amplitude`` then ``W``, ``detail``,
        ``point`` (index along the curve), one row per point of each curve."""
        cols: dict[str, list] = {k.replace("NAME", self.name): [] for k in CURVE_COLUMNS}
        cols.update({"W": [], "detail": [], "point": []})
        for t in self.curves:
            c = t.curve
            for k, (om, p, a, W) in enumerate(zip(t.omega, c.p, c.amplitude, c.W,
                                                  strict=True)):
                cols["curve"].append(t.id)
                cols["kind"].append(c.kind)
                cols["omega"].append(float(om))
                cols[self.name].append(float(p))
                cols["amplitude"].append(float(a))
                cols["W"].append(float(W))
                cols["detail"].append(c.detail)
                cols["point"].append(k)
        return cols

    def map_table(self) -> dict[str, list]:
        """``map.csv``: ``omega, NAME, chain, motion, period, lyapunov, impact`` then
        ``amplitude`` (half the peak-to-peak of q over the recorded window: which of
        coexisting attractors), ``lyapunov_per_period``, ``flank``, ``settled``, ``W``,
        ``error``; one row per cell and chain (empty without a grid)."""
        names = [k.replace("NAME", self.name) for k in MAP_COLUMNS]
        cols: dict[str, list] = {k: [] for k in names + ["amplitude", "lyapunov_per_period",
                                                           "flank", "settled", "W", "error"]}
        if self.chart is None:
            return cols
        plan = self.chart.plan
        for c in self.chart.cells:
            m = c.motion
            cols["omega"].append(plan.omegas[c.i])
            cols[self.name].append(plan.values[c.j])
            cols["chain"].append(c.chain)
            cols["motion"].append(m.motion)
            cols["period"].append("" if m.period is None else m.period)
            cols["lyapunov"].append(m.lyapunov)
            cols["impact"].append(m.impact)
            cols["amplitude"].append(c.amplitude)
            cols["lyapunov_per_period"].append(m.lyapunov_per_period)
            cols["flank"].append(m.flank)
            cols["settled"].append(int(m.settled))
            cols["W"].append(c.W)
            cols["error"].append(c.error)
        return cols

    def points(self) -> dict[str, Any]:
        """``points.json``: the codimension-2 points, the curves (why each stopped), the start
        points, notes, figure settings and provenance."""
        curves = [{"curve": t.id, "kind": t.curve.kind, "detail": t.curve.detail,
                   "points": len(t.curve.points), "closed": t.curve.closed,
                   "stop_reasons": list(t.curve.stop_reasons),
                   "status": t.curve.status.value, "start": t.source} for t in self.curves]
        return {"parameter": self.name, "points": self.codim2, "curves": curves,
                "notes": self.notes, "status": self.status.value, "message": self.message,
                "plot": self.plot_settings(), **self._provenance()}

    def _provenance(self) -> dict[str, Any]:
        return {"parameters": self.problem.parameters(),
                "solver": self.problem.solver_settings(), "options": self.options.identity()}

    def isolas(self, curve: str, value: float) -> list[Any]:
        """The branches at ``param = value`` through the points of fold curve ``curve`` (an
        id of :attr:`curves`) there: frequency continuations both ways over the map's
        frequency window, each stopped when it closes on itself
        (:func:`geardyn.continuation.twoparameter.trace_isola`; ``branch.meta["closed"]``
        says whether it is a closed curve). Where the branch from the ends of the window
        misses a fold curve's point, this finds the isola it lies on."""
        from geardyn.continuation.twoparameter import crossings, trace_isola
        from geardyn.studies.parameters import variant

        t = next((t for t in self.curves if t.id == curve), None)
        if t is None or t.curve.kind != "fold":
            folds = ", ".join(c.id for c in self.curves if c.curve.kind == "fold") or "none"
            raise ConfigError(f"curve: {curve!r} is not a fold curve of this map (fold "
                              f"curves: {folds})")
        o = self.options
        family = SOLVERS[o.solver](self.problem, o.param, (o.start, o.stop))
        fmap = variant(self.problem, {o.param: value})[1]
        window = sorted((fmap.base(o.omega_from), fmap.base(o.omega_to)))
        return [trace_isola(family, q.A[:-1], q.A[-1], value, window)
                for q in crossings(family, t.curve, value)]

    # -- figure ------------------------------------------------------------------------------
    def plot_settings(self) -> dict[str, Any]:
        from geardyn.studies.parameters import unit_of

        o = self.options
        return {"param": self.name, "x_label": self.problem.frequency.label(),
                "y_label": f"{self.name} [{unit_of(self.problem, self.name)}]",
                "title": self.title(), "chains": list(o.chains),
                "omega_range": sorted([o.omega_from, o.omega_to]),
                "param_range": sorted([o.start, o.stop])}

    def title(self) -> str:
        problem, o = self.problem, self.options
        if problem.pair is not None:
            p = problem.pair
            shown = ", ".join(f"{k} = {getattr(p, k):g}" for k in ("c0", "e0", "f0")
                              if k != o.param)
            head = f"preset {problem.preset}" if problem.preset else "gear pair"
            head += f": {shown}, b/bc = {p.b / p.bc:g}"
        else:
            head = "generic system"
        if o.curves:
            head += (", curves by shooting (exact orbits)" if o.solver == "shooting"
                     else f", curves by HB ({problem.n_harmonics} harmonics)")
        if o.grid is not None:
            st = o.settings
            head += (f"\nchart {o.grid[0]} x {o.grid[1]}, {st.transient} + {st.record} "
                     f"periods per cell ({o.integrator})")
        return head

    def _figure_args(self) -> tuple[tuple, dict]:
        s = self.plot_settings()
        cells = None
        if self.chart is not None:
            t = self.map_table()
            cells = {"omega": t["omega"], "param": t[self.name], "chain": t["chain"],
                     "motion": t["motion"], "period": t["period"], "impact": t["impact"]}
        c = self.curves_table()
        curves = {"curve": c["curve"], "kind": c["kind"], "omega": c["omega"],
                  "param": c[self.name]}
        points = [{"kind": p["kind"], "omega": p["omega"], "param": p[self.name],
                   "located": p["located"]} for p in self.codim2]
        return (cells, curves, points), {k: s[k] for k in ("param", "x_label", "y_label",
                                                           "title", "chains", "omega_range",
                                                           "param_range")}

    def figure(self) -> Any:
        """``map.png`` as a matplotlib figure (:func:`geardyn.plots.maps.draw_map`)."""
        from geardyn.plots.maps import draw_map

        args, kwargs = self._figure_args()
        return draw_map(*args, **kwargs)

    # -- output -------------------------------------------------------------------------------
    def dataset_spec(self, attrs: dict | None = None) -> Any:
        """The ``map.nc`` dataset: the chart over ``(chain, param, omega)`` (motion and
        impact as CF flag codes, period, Lyapunov exponent) and every curve point over
        ``curve_point``; every parameter, option and the codimension-2 points as attributes."""
        from geardyn import __version__
        from geardyn.harmonic.solution import REGIMES
        from geardyn.io import netcdf3
        from geardyn.io.store import nc_attrs
        from geardyn.studies.chart import MOTIONS

        o = self.options
        data: dict[str, Any] = {}
        coords: dict[str, Any] = {}
        if self.chart is not None:
            plan = self.chart.plan
            shape = (len(plan.chains), len(plan.values), len(plan.omegas))
            motion = np.full(shape, -1, dtype=np.int8)
            impact = np.full(shape, -1, dtype=np.int8)
            period = np.zeros(shape, dtype=np.int32)
            lyap = np.full(shape, np.nan)
            amp = np.full(shape, np.nan)
            for c in self.chart.cells:
                k = plan.chains.index(c.chain)
                motion[k, c.j, c.i] = MOTIONS.index(c.motion.motion)
                impact[k, c.j, c.i] = (REGIMES.index(c.motion.impact)
                                       if c.motion.impact in REGIMES else -1)
                period[k, c.j, c.i] = c.motion.period or 0
                lyap[k, c.j, c.i] = c.motion.lyapunov
                amp[k, c.j, c.i] = c.amplitude
            dims = ("chain", "param", "omega")
            data["amplitude"] = (dims, amp, {"long_name": "half the peak-to-peak of q over "
                                                          "the recorded window",
                                             "units": "dimensionless"})
            data["motion"] = (dims, motion, {
                "long_name": "motion class", "flag_values": np.arange(len(MOTIONS),
                                                                      dtype=np.int8),
                "flag_meanings": " ".join(m.replace("-", "_") for m in MOTIONS)})
            data["period"] = (dims, period, {"long_name": "period in base periods (0: not "
                                                          "periodic)"})
            data["lyapunov"] = (dims, lyap, {"long_name": "largest Lyapunov exponent",
                                             "units": "1/tau"})
            data["impact"] = (dims, impact, {"long_name": "impact regime of u = q - E",
                                             "flag_values": np.arange(len(REGIMES),
                                                                      dtype=np.int8),
                                             "flag_meanings": " ".join(REGIMES)})
            coords["omega"] = ("omega", np.array(plan.omegas),
                               {"long_name": self.problem.frequency.label()})
            coords["param"] = ("param", np.array(plan.values), {"long_name": self.name})
            coords["chain"] = ("chain", np.arange(len(plan.chains), dtype=np.int32),
                               {"long_name": "chain: " + " ".join(plan.chains)})
        table = self.curves_table()
        if table["curve"]:
            ids = [t.id for t in self.curves]
            data["curve"] = ("curve_point", np.array([ids.index(c) for c in table["curve"]],
                                                     dtype=np.int32),
                             {"long_name": "curve index: " + " ".join(ids)})
            data["curve_omega"] = ("curve_point", np.array(table["omega"]),
                                   {"long_name": "omega of the boundary point"})
            data["curve_param"] = ("curve_point", np.array(table[self.name]),
                                   {"long_name": self.name})
            data["curve_amplitude"] = ("curve_point", np.array(table["amplitude"]),
                                       {"long_name": "amplitude of q (dimensionless)"})
        meta = {"geardyn_version": __version__, **self._provenance(),
                "title": f"geardyn two-parameter map over (omega, {self.name})",
                "parameter": self.name, "codim2_points": self.codim2,
                "curves": self.points()["curves"], "status": self.status.value,
                "message": self.message, "config_toml": self.problem.to_toml(),
                "figure": self.plot_settings(), "grid": list(o.grid) if o.grid else None,
                **(attrs or {})}
        return netcdf3.dataset(data, coords, nc_attrs(meta))

    def to_dataset(self) -> Any:
        """The result as an :class:`xarray.Dataset` (what ``map.nc`` holds)."""
        return self.dataset_spec().to_xarray()

    def write(self, out: Any, *, figures: Any = None, attrs: dict | None = None
              ) -> list[Path]:
        """Write ``curves.csv``, ``points.json``, ``map.csv`` (with a grid), ``config.toml``,
        ``map.nc`` and ``map.png`` into ``out`` (a path or an
        :class:`~geardyn.io.store.OutputFolder`)."""
        from geardyn.io.store import as_output
        from geardyn.plots import schedule
        from geardyn.plots.maps import draw_map

        out = as_output(out, "map", {"map": self.options.identity()})
        written = [out.write_csv("curves.csv", self.curves_table()),
                   out.write_json("points.json", self.points())]
        if self.chart is not None:
            written.append(out.write_csv("map.csv", self.map_table()))
        written.append(out.write_text("config.toml", self.problem.to_toml()))
        written.append(out.write_netcdf("map.nc", self.dataset_spec(attrs)))
        args, kwargs = self._figure_args()
        written += schedule(out, figures, "map.png", draw_map, *args, **kwargs)()
        return written

    def summary(self) -> list[str]:
        """The lines ``geardyn map`` prints."""
        o = self.options
        kinds: dict[str, int] = {}
        for t in self.curves:
            kinds[t.curve.kind] = kinds.get(t.curve.kind, 0) + 1
        lines = [f"map: {o.param} from {o.start:g} to {o.stop:g}, omega from "
                 f"{o.omega_from:g} to {o.omega_to:g}: "
                 + (", ".join(f"{n} {k} curve(s)" for k, n in kinds.items()) or "no curves")
                 + f" in {self.curves_s:.2f} s"
                 + (f"; chart {o.grid[0]} x {o.grid[1]} x {len(o.chains)} chains in "
                    f"{self.chart_s:.1f} s" if self.chart is not None else "")]
        for p in self.codim2:
            lines.append(f"  {p['kind']} at omega = {p['omega']:.6g}, {o.param} = "
                         f"{p[o.param]:.6g} ({p['status']}, on {p['curve']})")
        if self.chart is not None:
            counts: dict[str, int] = {}
            for c in self.chart.cells:
                counts[c.motion.label] = counts.get(c.motion.label, 0) + 1
            lines.append("  cells: " + ", ".join(f"{n} {k}" for k, n in sorted(counts.items())))
        lines += [f"  note: {n}" for n in self.notes]
        return lines


# -- the study ----------------------------------------------------------------------------------


def resolve_options(problem: Any, o: MapOptions) -> MapOptions:
    """``o`` with its defaults that depend on the problem filled in (the integrator)."""
    import dataclasses

    from geardyn.analysis.recording import default_integrator

    if o.integrator is None:
        o = dataclasses.replace(o, integrator=default_integrator(problem.system))
    return o


def map(problem: Any, param: str, start: float, stop: float, omega_from: float,
        omega_to: float, *, grid: tuple[int, int] | None = (40, 20),
        curves: Sequence[str] = KINDS, solver: str = "hb", starts: int = 3,
        chains: Sequence[str] = CHAINS, integrator: str | None = None,
        settings: RecordSettings | None = None,
        classify_options: ClassifyOptions | None = None, max_points: int = 600,
        omegas_per_chunk: int | None = None, start_at: Sequence[float] | None = None,
        start_max_step: float | None = None, max_curves: int | None = None,
        jobs: int | None = 1,
        scheduler: str | None = None, client: Any = None,
        executor: Any = None, out: str | Path | None = None, store: Any = None,
        journal: str | Path | None = None, progress: Any = False, on_chunk: Any = None,
        status: Callable[[str], None] | None = None,
        names: dict[str, str] | None = None) -> MapResult:
    """The two-parameter map of ``problem`` over ``omega`` in ``[omega_from, omega_to]`` and
    ``param`` in ``[start, stop]`` (module docstring).

    ``problem``: a :class:`~geardyn.io.config.Problem`, :class:`~geardyn.GearPair`,
    :class:`~geardyn.System` or preset name. ``grid = (N, M)`` (``None``: the curves only);
    ``curves``: kinds among fold, period_doubling (pd), neimark_sacker (ns), grazing;
    ``solver``: ``hb`` or ``shooting`` (exact orbits; time-invariant element stiffness only);
    ``starts`` / ``start_at`` (values), ``start_max_step``, ``max_curves``: where the
    curves start and how many (:class:`MapOptions`);
    ``chains``, ``settings``,
    ``classify_options``, ``integrator``, ``omegas_per_chunk``: the chart
    (:class:`~geardyn.studies.chart.ChartPlan`; the integrator defaults to exact whenever the
    element stiffness is time-invariant).
    Executors: ``jobs`` local processes (``1``: this process; ``None``: every core), a Dask
    ``scheduler`` or ``client``, or an ``executor``. ``out``: a folder whose ``chunks/`` keeps
    the chart's finished chunks and whose :data:`CURVES_JOURNAL` the finished boundary curves
    (a rerun resumes both), or an explicit chunk ``store`` and curves ``journal`` (a path).
    ``progress``: ``True`` for a status line (curves) then a bar (chart) on a terminal,
    ``None`` for them when stderr is a terminal (or a
    :class:`~geardyn.sweeps.progress.Progress` for the chart); ``status(text)`` is told
    what the curve stage is doing. Bad input raises :class:`~geardyn.errors.ConfigError`;
    Ctrl-C / SIGTERM return what finished (status ``interrupted``).
    """
    from geardyn.io.config import as_problem

    problem = as_problem(problem)
    curves = tuple(parse_curves(",".join(curves) if len(curves) else "none",
                                (names or {}).get("curves", "curves")))
    o = MapOptions(str(param).strip(), float(start), float(stop), float(omega_from),
                   float(omega_to), None if grid is None else tuple(int(k) for k in grid),
                   curves, str(solver), int(starts), tuple(chains), integrator,
                   settings or RecordSettings(), classify_options or ClassifyOptions(),
                   int(max_points), omegas_per_chunk,
                   None if start_at is None else tuple(float(v) for v in start_at),
                   None if start_max_step is None else float(start_max_step),
                   None if max_curves is None else int(max_curves))
    o = resolve_options(problem, o)
    check_options(problem, o, names)
    from geardyn.sweeps.progress import LiveStatus, Progress

    result = MapResult(problem, o, [], [])
    t0 = time.perf_counter()
    # the two stages show one display each, one after the other (rich allows one at once)
    live = LiveStatus("map curves", enabled=(None if progress is None else
                                              bool(progress) and not isinstance(progress,
                                                                                Progress)))

    def report(text: str) -> None:
        live.update(text)
        if status is not None:
            status(text)

    try:
        if journal is None and out is not None:
            journal = Path(out) / CURVES_JOURNAL
        if o.curves:
            with live:
                _trace_boundaries(problem, o, result, report, journal)
    except BaseException as exc:
        cause = exc if isinstance(exc, KeyboardInterrupt) else interrupt_cause(exc)
        if cause is None:
            raise
        import signal as _signal

        result.curves_s = time.perf_counter() - t0
        result.signal = _signal.Signals(int(getattr(cause, "signum", _signal.SIGINT))).name
        result.status = Status.INTERRUPTED
        result.message = (f"interrupted ({result.signal}) while tracing the boundary curves: "
                          f"{len(result.curves)} finished curve(s) kept")
        return result
    result.curves_s = time.perf_counter() - t0
    if o.grid is not None:
        result.chart = _chart(problem, o, jobs=jobs, scheduler=scheduler, client=client,
                              executor=executor, out=out, store=store, progress=progress,
                              on_chunk=on_chunk)
        result.chart_s = result.chart.compute_s
        if not Status(result.chart.status).success:
            result.status = Status(result.chart.status)
            result.message = result.chart.message
            result.signal = result.chart.signal
            return result
    bad = [t for t in result.curves if not t.curve.status.success]
    result.message = (f"{len(result.curves)} boundary curve(s), {len(result.codim2)} "
                      f"codimension-2 point(s)"
                      + (f", {o.grid[0]} x {o.grid[1]} chart" if o.grid else "")
                      + (f"; {len(bad)} curve(s) stopped early (see points.json)" if bad
                         else ""))
    return result


#: the same function under a name that does not shadow the builtin
regime_map = map


def _chart(problem: Any, o: MapOptions, *, jobs, scheduler, client, executor, out, store,
           progress, on_chunk) -> Any:
    from geardyn.studies.chart import run_chart
    from geardyn.sweeps.executor import make_executor
    from geardyn.sweeps.progress import Progress

    plan = o.chart_plan(problem)
    if out is not None and store is None:
        from geardyn.io.store import fingerprint
        from geardyn.sweeps.store import ChunkStore

        store = ChunkStore(out, fingerprint({"map-chart": plan.identity()}))
    ex = make_executor(jobs=jobs, scheduler=scheduler, client=client, executor=executor)
    try:
        if isinstance(progress, Progress):
            return run_chart(plan, executor=ex, store=store, progress=progress,
                             on_chunk=on_chunk)
        with Progress(plan.n_chunks(), f"map chart {o.param}",
                      enabled=bool(progress) if progress is not None else None) as bar:
            return run_chart(plan, executor=ex, store=store, progress=bar, on_chunk=on_chunk)
    finally:
        if ex is not executor:
            ex.close()


def _trace_boundaries(problem: Any, o: MapOptions, result: MapResult,
                      status: Callable[[str], None] | None,
                      journal_path: str | Path | None = None) -> None:
    """Start branches at the start values, a boundary curve from every special point that
    is not on a traced curve yet (into ``result``). With a journal, each finished curve is
    saved as it ends and restored by a rerun of the same inputs (which then follows the
    special points that no restored curve holds, in the same order: the same curves)."""
    from geardyn.continuation.journal import Journal

    family = SOLVERS[o.solver](problem, o.param, (o.start, o.stop))
    journal = Journal(journal_path) if journal_path is not None else None
    try:
        _trace_into(problem, o, result, status, family, journal)
    finally:  # a stopped run leaves every finished line written, and its file closed
        if journal is not None:
            journal.close()


def _trace_into(problem: Any, o: MapOptions, result: MapResult,
                status: Callable[[str], None] | None, family: Any, journal: Any) -> None:
    """The body of :func:`_trace_boundaries` (its journal opened and closed by it)."""
    from geardyn.continuation.twoparameter import (
        boundary_options,
        continue_boundary,
        onto_boundary,
    )
    from geardyn.io.store import fingerprint
    from geardyn.studies.parameters import variant

    lo, hi = sorted((o.start, o.stop))
    if journal is not None:
        ident = o.identity()
        key = fingerprint({"map-curves": {k: ident[k] for k in CURVE_INPUTS},
                           "problem": problem.document})
        records = journal.load()
        if not records or records[0].get("journal") != key:
            journal.remove()
            journal.append({"journal": key})
            records = []
        for rec in records[1:]:
            if "curve" in rec:
                result.curves.append(_restore_curve(family, rec["curve"]))
                result.codim2 += rec["curve"]["codim2_points"]
            elif "done" in rec:  # every curve finished: nothing to recompute
                result.notes += rec["done"]["notes"]
                return
    fmaps: dict[float, Any] = {}

    def fmap_at(p: float) -> Any:
        if p not in fmaps:
            if len(fmaps) > 256:
                fmaps.clear()
            fmaps[p] = variant(problem, {o.param: p})[1]
        return fmaps[p]

    # every start branch first, then the curves from their special points in the order of
    # _ranked (the sweeps' jumps first), so that max_curves keeps those
    candidates: list[tuple[tuple[int, float], Any, Any, tuple[float, float], Any]] = []
    for p_s in o.start_values():
        system, fmap = variant(problem, {o.param: p_s})
        W_lo, W_hi = sorted((fmap.base(o.omega_from), fmap.base(o.omega_to)))
        # curves are followed a quarter of the window beyond it (a boundary that leaves and
        # comes back is kept whole), never below half its lowest frequency
        window = (max(W_lo - 0.25 * (W_hi - W_lo), 0.5 * W_lo), W_hi + 0.25 * (W_hi - W_lo))
        if status is not None:
            status(f"branch at {o.param} = {p_s:.6g}")
        try:
            branch = _start_branch(problem, o.solver, system, W_lo, W_hi, o.start_max_step)
        except (ConvergenceError, NumericalError, ArithmeticError) as exc:
            result.notes.append(f"start branch at {o.param} = {p_s:.6g}: {exc}")
            continue
        if not branch.status.success:
            result.notes.append(f"start branch at {o.param} = {p_s:.6g}: "
                                f"{branch.stop_reason}")
        candidates += [(key, p_s, sp, window, fmap) for key, sp in _ranked(branch, o.curves)]
    candidates.sort(key=lambda c: c[0])

    count: dict[str, int] = {}
    for t in result.curves:  # restored
        count[t.curve.kind] = count.get(t.curve.kind, 0) + 1
    for i_c, (_, p_s, sp, window, fmap) in enumerate(candidates):
        if o.max_curves is not None and len(result.curves) >= o.max_curves:
            # the special points left that no traced curve holds (their located W at p_s)
            left = sum(not _on_traced(family, result.curves, c[2].kind, c[2].detail,
                                      float(c[2].lam), c[1], tol=1e-6)
                       for c in candidates[i_c:])
            if left:
                result.notes.append(f"max_curves {o.max_curves} reached: {left} special "
                                    f"point(s) of the start branches not followed")
            break
        where = f"{sp.kind} at omega = {fmap.omega(sp.lam):.6g}, {o.param} = {p_s:.6g}"
        # the special point corrected onto its boundary's own condition (a period doubling
        # located by the multipliers sits within the HB truncation error of it)
        start = onto_boundary(family, sp.kind, _start_unknowns(family, sp.solution, p_s),
                              sp.solution.omega, p_s, sp.detail, hi - lo)
        if start is None:
            result.notes.append(f"{where}: not continued (no point of its boundary "
                                f"nearby)")
            continue
        if _on_traced(family, result.curves, sp.kind, sp.detail, float(start.A[-1]), p_s):
            continue
        cid = f"{sp.kind}-{count.get(sp.kind, 0) + 1}"
        if status is not None:
            status(f"{cid} from omega = {fmap.omega(sp.lam):.6g}, {o.param} = {p_s:.6g}")
        opts = boundary_options(lo, hi, hi - lo, max_points=o.max_points)
        t0 = time.perf_counter()
        try:
            curve = continue_boundary(family, sp.kind, start.A[:-1], start.A[-1], p_s,
                                      (lo, hi), detail=sp.detail, options=opts,
                                      W_range=window)
        except (ConvergenceError, NumericalError, ArithmeticError) as exc:
            result.notes.append(f"{where}: not continued ({exc})")
            continue
        if len(curve.points) < 2:
            result.notes.append(f"{where}: not continued ({'; '.join(curve.stop_reasons)})")
            continue
        count[sp.kind] = count.get(sp.kind, 0) + 1
        omega = np.array([fmap_at(float(p)).omega(float(W))
                          for W, p in zip(curve.W, curve.p, strict=True)])
        source = {"kind": sp.kind, "omega": fmap.omega(sp.lam), o.param: p_s,
                  "located": sp.located, "detail": sp.detail}
        traced = TracedCurve(cid, curve, omega, source, time.perf_counter() - t0)
        result.curves.append(traced)
        points = [{"kind": c.kind, "omega": float(fmap_at(c.p).omega(c.W)), o.param: c.p,
                   "located": c.located, "status": "located" if c.located else "bracketed",
                   "curve": cid, "curve_kind": c.curve_kind, "W": c.W,
                   "amplitude": c.amplitude, "detail": c.detail} for c in curve.codim2]
        result.codim2 += points
        if journal is not None:
            journal.append({"curve": _curve_record(traced, points)})
    if journal is not None:
        journal.append({"done": {"notes": result.notes}})


def _curve_record(t: TracedCurve, points: list[dict]) -> dict:
    """What rebuilds ``t`` without solving anything (its points as the frc journal keeps
    them), with its codimension-2 points as ``result.codim2`` holds them."""
    from geardyn.continuation.journal import point_record

    c = t.curve
    return {"id": t.id, "kind": c.kind, "detail": c.detail, "p_scale": c.p_scale,
            "closed": c.closed, "stop_reasons": list(c.stop_reasons), "start": c.start,
            "status": c.status.value, "points": [point_record(q) for q in c.points],
            "codim2": [{**cp.as_dict(), "index": cp.index} for cp in c.codim2],
            "omega": [float(w) for w in t.omega], "source": t.source,
            "seconds": t.seconds, "codim2_points": points}


def _restore_curve(family: Any, rec: dict) -> TracedCurve:
    """The :class:`TracedCurve` of a :func:`_curve_record` (the points' solutions rebuilt
    by the family from their unknowns, nothing solved)."""
    from geardyn.continuation.boundaries import (
        BoundaryCurve,
        BoundaryProblem,
        Codim2Point,
        condition,
    )
    from geardyn.continuation.journal import restore_point

    prob = BoundaryProblem(family, condition(rec["kind"], rec["detail"]), rec["p_scale"])
    codim2 = tuple(Codim2Point(kind=c["kind"], W=c["W"], p=c["p"], located=c["located"],
                               amplitude=c["amplitude"], curve_kind=c["curve_kind"],
                               detail=c["detail"], index=c["index"],
                               multipliers=tuple(complex(a, b) for a, b in c["multipliers"]))
                   for c in rec["codim2"])
    curve = BoundaryCurve(rec["kind"], rec["detail"],
                          tuple(restore_point(prob, r) for r in rec["points"]),
                          rec["p_scale"], codim2, rec["closed"], tuple(rec["stop_reasons"]),
                          rec["start"], Status(rec["status"]))
    return TracedCurve(rec["id"], curve, np.array(rec["omega"], dtype=float), rec["source"],
                       rec["seconds"])


def _ranked(branch: Any, kinds: Sequence[str]) -> list[tuple[tuple[int, float], Any]]:
    """The special points of ``branch`` of the ``kinds`` that start curves, each with its
    rank: first the first and the last of each kind along the branch (for folds, the jumps
    of full up- and down-sweeps, which follow the branch from its ends to its first fold),
    then the others; within a rank, the larger amplitude first."""
    pts = [sp for sp in branch.special_points if sp.kind in kinds and sp.solution is not None]
    ends: set[int] = set()
    for kind in kinds:
        idx = [i for i, sp in enumerate(pts) if sp.kind == kind]
        if idx:
            ends.update((idx[0], idx[-1]))
    return [((0 if i in ends else 1, -float(sp.solution.amplitude())), sp)
            for i, sp in enumerate(pts)]


def _start_branch(problem: Any, solver: str, system: Any, W_lo: float, W_hi: float,
                  max_step: float | None = None) -> Any:
    """The frequency branch over ``[W_lo, W_hi]`` whose special points start the curves:
    harmonic balance (``hb``) or shooting continuation on the exact Poincare map
    (``shooting``: :func:`geardyn.continuation.shooting.frequency_response`, the settings of
    ``geardyn frc --solver shooting``); ``max_step``: the largest arclength step (``None``:
    the default of ``frc``)."""
    from geardyn.continuation.frc import default_options

    step = {} if max_step is None else {"ds_max": float(max_step)}
    if solver == "shooting":
        from geardyn.continuation.shooting import frequency_response as shooting_response
        from geardyn.studies.steady import shooting_options

        so = shooting_options(problem)
        return shooting_response(system, W_lo, W_hi, periods=problem.solver.subharmonic,
                                 shooting=so,
                                 options=default_options(W_lo, W_hi, tol=max(so.tol, 1e-11),
                                                         max_points=1500, **step))
    from geardyn.continuation.frc import frequency_response

    hbo = problem.hb_options()
    return frequency_response(system, W_lo, W_hi, problem.basis(), hb_options=hbo,
                              options=default_options(W_lo, W_hi, tol=max(hbo.tol, 1e-10),
                                                      max_points=1500, **step))


def _start_unknowns(family: Any, solution: Any, p: float) -> np.ndarray:
    """The family's unknowns of a start branch's solution: a shooting family's (scaled)
    state at ``tau = 0`` of the orbit, else the HB coefficients."""
    unknowns = getattr(family, "unknowns", None)
    if unknowns is not None:
        return unknowns(solution.state, p)
    return solution.coefficients.ravel()


def _on_traced(family: Any, traced: list[TracedCurve], kind: str, detail: str, W: float,
               p: float, tol: float = 1e-7) -> bool:
    """Whether the point at base frequency ``W`` of the boundary ``kind`` at ``p`` lies on a
    traced curve of its kind (the curves corrected at ``p``; within ``tol`` relative)."""
    from geardyn.continuation.twoparameter import crossings

    for t in traced:
        if t.curve.kind != kind or t.curve.detail != detail:
            continue
        for x in crossings(family, t.curve, p):
            if abs(x.A[-1] - W) <= tol * max(1.0, abs(W)):
                return True
    return False


__all__ = ["CURVES_JOURNAL", "KINDS", "MapOptions", "MapResult", "check_options", "map",
           "parse_curves", "regime_map"]
