"""Poincare sections of the attractor reached from one initial state.

:func:`record_attractor` integrates a :class:`~geardyn.model.system.System` past its transient
and records, once per base period ``T = 2 pi / W`` (at ``tau = k T``, phase 0 of every
excitation), the state ``(x, v)``; also the sampled waveform of ``q = w . x`` of the first
element (for the spectrum), the extremes of every element deflection ``u = q - E`` (impact
regime) and the largest Lyapunov exponent from the tangent dynamics
(:mod:`geardyn.integrate.tangent`). This is the per-point work of the bifurcation diagrams of
seed Figs. 5a, 6a, 7a and of the basins of attraction.

Step and sample counts. ``m`` waveform samples per period (default :func:`default_samples`:
the power of two >= ``4 (H + 1)``, at least 32, with ``H`` the highest excitation harmonic:
128 for the seed pair with its mesh at the 20th harmonic, so the mesh line and its first
harmonic are resolved). The Newmark step count per period is :func:`default_record_steps`,
``ceil(400 max(1, H, w_max / W))`` (:data:`RECORD_STEPS_PER_FASTEST_PERIOD` = 400 steps in the
period of the fastest time scale, half the 800 of the integrator's own default
:func:`geardyn.integrate.newmark.default_steps_per_period`), rounded up to a multiple of ``m``
so that every sample falls on a step.

Why 400 and not 800 (``scripts/steps_convergence.py``, 300 + 100 periods from the static
equilibrium, compared with 3200 steps per fastest period). The error of the scheme is second
order in the step, and a Poincare diagram needs its points to a fraction of
``ClassifyOptions.period_tol = 1e-3`` of the motion's scale, not to 1e-8:

* seed pair ``GearPair()`` at ``omega = 0.3``, ``c0 = 0.1, 0.5, 1, 2, 3`` (9 984 instead of
  19 968 steps per base period): largest Poincare difference 1.1e-6 to 5.4e-6 of ``ptp(q)``
  (800: 2.7e-8 to 1.8e-6), ``lambda T = -46.826`` against ``-46.827`` (2e-5 relative);
* 1-DOF backlash oscillator (``zeta = 0.05``, ``f0 = f1 = 0.2``): at ``W = 0.45`` (period 1,
  near grazing) 3.0e-5 of ``ptp(q)`` and ``lambda T`` within 0.6 % (800: 7.9e-6, 0.16 %); at
  ``W = 0.6`` (double-sided impacts) 7.9e-6 and 0.005 %;
* chaotic oscillator (``f1 = 0.6``, ``W = 1``): the class and ``lambda T`` (0.54 at 400, 0.52
  at 800, 0.54 at 3200) agree to the scatter of a 100-period average.

Every class is the same as at 3200 and the differences are 30 to 1000 times below
``period_tol``; the integration costs half. Pass ``steps_per_period`` for a finer step.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from geardyn.errors import require
from geardyn.integrate._excitation import static_equilibrium
from geardyn.integrate.newmark import (
    NewmarkOptions,
    highest_natural_frequency,
    prepare,
    run_newmark,
)
from geardyn.integrate.response import RecordPlan
from geardyn.integrate.tangent import run_tangent, sample_coordinate, start_direction
from geardyn.model.system import System

#: Newmark steps in the period of the fastest time scale when recording an attractor (module
#: docstring: measured accuracy of this choice)
RECORD_STEPS_PER_FASTEST_PERIOD = 400
#: a settled transient (:class:`RecordSettings`): the largest period tested, in base periods,
#: and the consecutive returns that must agree
SETTLE_MAX_PERIOD = 16
SETTLE_RETURNS = 3
#: base periods of the transient's first chunk between two tests, and of its largest (the
#: chunks double: a transient that never settles costs a few more compiled calls, about 1 %)
SETTLE_CHUNKS = (8, 64)


def _int(value: object, name: str, lo: int) -> int:
    require(isinstance(value, int | np.integer) and not isinstance(value, bool) and value >= lo,
            name, f"an integer >= {lo}", value)
    return int(value)


@dataclass(frozen=True)
class RecordSettings:
    """How each attractor is recorded.

    ``transient``: base periods integrated and discarded (default 300, as the seed's Newmark
    runs); ``record``: base periods recorded (one Poincare point each, default 100).
    ``steps_per_period`` / ``samples_per_period``: Newmark steps and waveform samples per
    base period (``None``: module docstring). ``lyapunov``: integrate the tangent dynamics;
    ``lyapunov_warmup``: periods at the end of the transient over which the tangent vector
    aligns with the leading direction before its growth is averaged (taken from the transient,
    so the work does not grow).

    ``settle_tol``: the transient ends early once it has settled: its Poincare points repeat
    with a period ``n <= SETTLE_MAX_PERIOD`` to ``settle_tol`` of their size
    (``|P_j - P_(j-n)|_inf <= settle_tol max |P|``) on ``SETTLE_RETURNS`` consecutive returns
    (:func:`settled_period`). The orbit is then ``nT``-periodic to round-off and the periods
    left would change nothing but the time; the window starts from the settled point of the
    same phase as the transient's last (``transient - j`` a multiple of ``n``). A strongly
    damped pair settles in a few periods (the seed pair at ``omega = 0.3``: in 1 to 3 of
    300), a chaotic or quasi-periodic motion never. ``0`` integrates every transient period.

    ``settled_cycle`` (the exact recorder, :func:`record_attractor_exact`): the window of a
    settled transient is its one ``nT`` cycle, integrated once with its exact monodromy: the
    ``record`` Poincare points, waveform samples and deflection extremes are the cycle's
    (which the window would repeat to round-off), and the largest Lyapunov exponent is the
    leading Floquet exponent ``log max |mu| / (n T)`` of that monodromy (what the tangent's
    growth averaged over the window estimates). ``False`` integrates the whole window.
    """

    transient: int = 300
    record: int = 100
    steps_per_period: int | None = None
    samples_per_period: int | None = None
    lyapunov: bool = True
    lyapunov_warmup: int = 10
    settle_tol: float = 1e-12
    settled_cycle: bool = True

    def __post_init__(self) -> None:
        object.__setattr__(self, "transient", _int(self.transient, "transient", 0))
        object.__setattr__(self, "record", _int(self.record, "record", 4))
        object.__setattr__(self, "lyapunov_warmup",
                           _int(self.lyapunov_warmup, "lyapunov_warmup", 0))
        if self.steps_per_period is not None:
            object.__setattr__(self, "steps_per_period",
                               _int(self.steps_per_period, "steps_per_period", 2))
        if self.samples_per_period is not None:
            object.__setattr__(self, "samples_per_period",
                               _int(self.samples_per_period, "samples_per_period", 4))
        require(isinstance(self.lyapunov, bool), "lyapunov", "true or false", self.lyapunov)
        require(isinstance(self.settled_cycle, bool), "settled_cycle", "true or false",
                self.settled_cycle)
        tol = self.settle_tol
        require(isinstance(tol, int | float) and not isinstance(tol, bool)
                and math.isfinite(tol) and 0.0 <= tol <= 1e-6, "settle_tol",
                "a number in [0, 1e-6] (0: the full transient)", tol)
        object.__setattr__(self, "settle_tol", float(tol))

    def as_dict(self) -> dict:
        return {k: getattr(self, k) for k in self.__dataclass_fields__}


def settled_period(points: np.ndarray, tol: float, max_period: int = SETTLE_MAX_PERIOD) -> int:
    """The smallest ``n <= max_period`` with ``|P_j - P_(j-n)|_inf <= tol max |P|`` for the
    last :data:`SETTLE_RETURNS` points ``P_j`` of ``points`` (states as columns, one per base
    period; ``max |P|`` over the points compared), else 0."""
    P = np.asarray(points, dtype=float)
    k = P.shape[1]
    r = SETTLE_RETURNS
    for n in range(1, max_period + 1):
        if k < n + r:
            break
        a, b = P[:, k - r:], P[:, k - r - n:k - n]
        scale = max(float(np.abs(a).max()), float(np.abs(b).max()), 1e-300)
        if float(np.abs(a - b).max()) <= tol * scale:
            return n
    return 0


def settle(step: Callable[[np.ndarray, int], tuple[np.ndarray, np.ndarray]], z: np.ndarray,
           n_periods: int, tol: float) -> tuple[np.ndarray, int, int]:
    """The transient: ``n_periods`` base periods from the state ``z`` by ``step(z, k) ->
    (points, z_end)`` (``points``: the ``k`` states after each period, as columns), in
    chunks of :data:`SETTLE_CHUNKS`, ended early once settled (:class:`RecordSettings`).

    Returns the state that stands for the one after ``n_periods`` periods, the periods
    integrated and the period it settled on (0: not settled, every period integrated)."""
    if n_periods <= 0:
        return z, 0, 0
    if tol <= 0.0:
        _, z = step(z, n_periods)
        return z, n_periods, 0
    keep = 2 * SETTLE_MAX_PERIOD + SETTLE_RETURNS + 1
    hist = z.reshape(-1, 1)
    done, chunk = 0, SETTLE_CHUNKS[0]
    while done < n_periods:
        k = min(chunk, n_periods - done)
        points, z = step(z, k)
        done += k
        hist = np.concatenate([hist, points], axis=1)[:, -keep:]
        if done < n_periods:
            n = settled_period(hist, tol)
            if n:
                back = (done - n_periods) % n  # the point of the same phase as period n_periods
                return hist[:, hist.shape[1] - 1 - back].copy(), done, n
        chunk = min(2 * chunk, SETTLE_CHUNKS[1])
    return z, done, 0


def default_samples(system: System) -> int:
    """Waveform samples per base period: power of two >= ``4 (H + 1)``, at least 32."""
    need = max(32, 4 * (system.max_harmonic() + 1))
    return 1 << (need - 1).bit_length()


def default_record_steps(system: System, omega: float) -> int:
    """``ceil(400 max(1, H, w_max / W))`` Newmark steps per base period (module docstring):
    ``H`` the highest excitation harmonic, ``w_max`` the highest natural frequency with every
    element in contact at its peak stiffness."""
    fastest = max(1.0, float(system.max_harmonic()), highest_natural_frequency(system) / omega)
    return int(math.ceil(RECORD_STEPS_PER_FASTEST_PERIOD * fastest))


def steps_and_samples(system: System, omega: float, settings: RecordSettings
                      ) -> tuple[int, int]:
    """``(N, m)``: Newmark steps and waveform samples per period, ``m`` dividing ``N``."""
    m = settings.samples_per_period or default_samples(system)
    n = settings.steps_per_period or default_record_steps(system, omega)
    # round up, never down: the step only gets finer
    return int(math.ceil(n / m) * m), int(m)


@dataclass(frozen=True)
class AttractorRecord:
    """The recorded window of one trajectory (see :func:`record_attractor`).

    ``x_poincare``, ``v_poincare`` (``n_dof x (record + 1)``): the state at ``tau = k T`` from
    the start of the window to its end. ``q``, ``dq`` (``record * m``): waveform samples of
    the first element's ``q = w . x`` and ``q'`` (the first DOF if there is no element).
    ``u_min``, ``u_max`` (``n_el``): deflection extremes over every step of the window.
    ``lyapunov``: largest Lyapunov exponent per unit ``tau`` (``nan`` if not computed);
    ``log_growth`` its per-period terms. ``W``: base frequency; ``period``: ``T``.
    """

    W: float
    period: float
    x_poincare: np.ndarray
    v_poincare: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    u_min: np.ndarray
    u_max: np.ndarray
    half_gaps: np.ndarray
    lyapunov: float
    log_growth: np.ndarray
    samples_per_period: int
    steps_per_period: int
    steps: int
    wall_time: float
    stats: dict

    @property
    def n_record(self) -> int:
        return int(self.x_poincare.shape[1] - 1)

    @property
    def qvec(self) -> np.ndarray:
        return np.asarray(self.stats["qvec"])

    @property
    def poincare_q(self) -> np.ndarray:
        """``q`` at the end of each recorded period (``record`` points)."""
        return self.qvec @ self.x_poincare[:, 1:]

    @property
    def poincare_dq(self) -> np.ndarray:
        """``q'`` at the end of each recorded period (``record`` points)."""
        return self.qvec @ self.v_poincare[:, 1:]

    @property
    def final_state(self) -> tuple[np.ndarray, np.ndarray]:
        """``(x, v)`` at the end of the window (``tau = k T``: continue from here)."""
        return self.x_poincare[:, -1].copy(), self.v_poincare[:, -1].copy()

    @property
    def lyapunov_per_period(self) -> float:
        """Largest Lyapunov exponent per base period (``lyapunov * T``)."""
        return float(self.lyapunov * self.period)


def record_attractor(
    system: System,
    omega: float,
    x0: np.ndarray | None = None,
    v0: np.ndarray | None = None,
    settings: RecordSettings | None = None,
    *,
    options: NewmarkOptions | None = None,
) -> AttractorRecord:
    """Integrate ``settings.transient`` base periods from ``(x0, v0)`` at ``tau = 0`` (default:
    the static equilibrium at rest; ended early once settled, :class:`RecordSettings`), then
    record ``settings.record`` periods. ``stats["transient_periods"]`` gives the transient
    periods integrated, ``stats["settled_period"]`` the period it settled on (0: not settled).

    The transient runs in the plain compiled Newmark kernel, in chunks while it tests whether
    it has settled (each restarts from its Poincare state: the pieces agree with one run to
    rounding, and exactly with ``settle_tol = 0``); the window (and the last
    ``lyapunov_warmup`` transient periods) in the tangent kernel, which follows the same
    trajectory (to rounding: it restarts from the Poincare state, recomputing the acceleration
    from equilibrium). Raises :class:`~geardyn.errors.IntegrationError` on blow-up.
    """
    settings = settings or RecordSettings()
    require(np.isfinite(omega) and omega > 0, "omega", "a finite number > 0", omega)
    n = system.n_dof
    x = static_equilibrium(system, omega) if x0 is None else np.array(x0, dtype=float)
    v = np.zeros(n) if v0 is None else np.array(v0, dtype=float)
    require(x.shape == (n,) and bool(np.all(np.isfinite(x))), "x0", f"{n} finite numbers", x0)
    require(v.shape == (n,) and bool(np.all(np.isfinite(v))), "v0", f"{n} finite numbers", v0)
    nsp, m = steps_and_samples(system, omega, settings)
    opts = replace(options or NewmarkOptions(), steps_per_period=nsp)
    prepared = prepare(system, omega, opts)
    warm = min(settings.lyapunov_warmup, settings.transient) if settings.lyapunov else 0
    plain = settings.transient - warm
    tally = {"steps": 0, "wall": 0.0, "periods": 0}

    def step(z: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
        # period_offset: a blow-up reports its time from the start of the transient
        raw = run_newmark(system, omega, k, z[:n], z[n:], RecordPlan(0, 1, 0), opts, prepared,
                          period_offset=tally["periods"])
        tally["periods"] += k
        tally["steps"] += raw.steps
        tally["wall"] += raw.wall_time
        pts = np.concatenate([raw.x_poincare[:, 1:], raw.v_poincare[:, 1:]])
        return pts, pts[:, -1].copy()

    z, ran, settled = settle(step, np.concatenate([x, v]), plain, settings.settle_tol)
    x, v = z[:n].copy(), z[n:].copy()
    steps, wall = tally["steps"], tally["wall"]
    qvec = sample_coordinate(system)
    run = run_tangent(system, omega, settings.record, x, v, samples_per_period=m, n_warm=warm,
                      tangent=settings.lyapunov, options=opts, prepared=prepared, qvec=qvec)
    stats = dict(run.stats)
    stats["qvec"] = qvec.tolist()
    stats["transient_periods"] = ran + warm
    stats["settled_period"] = settled
    return AttractorRecord(
        W=float(omega), period=run.period, x_poincare=run.x_poincare,
        v_poincare=run.v_poincare, q=run.q, dq=run.dq, u_min=run.u_min, u_max=run.u_max,
        half_gaps=np.array([e.half_gap for e in system.backlash], dtype=float),
        lyapunov=run.lyapunov, log_growth=run.log_growth, samples_per_period=m,
        steps_per_period=nsp, steps=steps + run.steps, wall_time=wall + run.wall_time,
        stats=stats,
    )


def record_attractor_exact(
    system: System,
    omega: float,
    x0: np.ndarray | None = None,
    v0: np.ndarray | None = None,
    settings: RecordSettings | None = None,
    *,
    options=None,
) -> AttractorRecord:
    """:func:`record_attractor` with the exact event-driven integrator
    (:class:`geardyn.integrate.exact.ExactPropagator`; time-invariant element stiffness).

    The transient runs the exact flow in chunks that carry the contact state (the same bits
    as one run) and end it once settled; the window (after the
    ``lyapunov_warmup`` periods of the tangent) another, with the tangent of the exact flow
    (the homogeneous block of the same exponentials: no saltation) renormalised once per base
    period for the largest Lyapunov exponent, and the state recorded at the waveform samples
    (grid points: the grid is a multiple of them). The deflection extremes are taken in the
    run over every grid point of the window and made consistent with the contact states the
    exact flow visited (every contact change is located exactly), so the impact regime is
    exact. ``steps`` counts grid
    steps; ``settings.steps_per_period`` does not apply (the grid follows the flow's fastest
    time scale).
    """
    from geardyn.integrate.exact import ExactPropagator

    settings = settings or RecordSettings()
    require(np.isfinite(omega) and omega > 0, "omega", "a finite number > 0", omega)
    n = system.n_dof
    x = static_equilibrium(system, omega) if x0 is None else np.array(x0, dtype=float)
    v = np.zeros(n) if v0 is None else np.array(v0, dtype=float)
    require(x.shape == (n,) and bool(np.all(np.isfinite(x))), "x0", f"{n} finite numbers", x0)
    require(v.shape == (n,) and bool(np.all(np.isfinite(v))), "v0", f"{n} finite numbers", v0)
    m = settings.samples_per_period or default_samples(system)
    t0 = time.perf_counter()
    prop = ExactPropagator(system, omega, options, align=m)
    nsp = prop.steps_per_period
    warm = min(settings.lyapunov_warmup, settings.transient) if settings.lyapunov else 0
    plain = settings.transient - warm
    n2 = 2 * n
    tally = {"steps": 0, "s": None, "periods": 0}

    def step(z: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
        # the contact state is carried from chunk to chunk, so the pieces are one run
        # period_offset: a blow-up reports its time from the start of the transient
        r = prop._run(z, 0.0, k * nsp, s0=tally["s"], n_poi=k + 1, store_events=False,
                      period_offset=tally["periods"])
        tally["periods"] += k
        tally["steps"] += r["stats"]["grid_steps"]
        tally["s"] = r["s"]
        return r["poi_z"][:, 1:], r["y"][:n2].copy()

    stride = nsp // m
    R = settings.record
    z, ran, settled = settle(step, np.concatenate([x, v]), plain, settings.settle_tol)
    if settled and settings.settled_cycle:
        # the window starts warm periods later: warm mod n into the cycle (a settled cycle
        # needs no warm-up of the tangent, its monodromy is exact)
        rec = _settled_cycle(system, prop, z, settled, settings, m, warm % settled,
                             (ran, tally["steps"], t0))
        if rec is not None:
            return rec
    steps = tally["steps"]
    total = warm + R
    d = start_direction(n)
    # the window: its waveform samples, and the deflection extremes and contact states over
    # every grid point of it (taken in the run, not recorded)
    r = prop._run(z, 0.0, total * nsp, tangent=d[:, None] if settings.lyapunov else None,
                  lyap=settings.lyapunov, rec=(warm * nsp, stride, R * m), n_poi=total + 1,
                  store_events=False, extremes=(warm * nsp, total * nsp))
    qvec = sample_coordinate(system)
    xs = r["rec_z"]
    q, dq = qvec @ xs[:n], qvec @ xs[n:]
    u_min, u_max = _exact_deflection_extremes(system, r["extremes"])
    lyap = float("nan")
    log_growth = np.zeros(0)
    if settings.lyapunov:
        log_growth = r["log_growth"][warm:]
        lyap = float(np.sum(log_growth) / (log_growth.size * prop.period))
    stats = dict(r["stats"])
    stats["qvec"] = qvec.tolist()
    stats["integrator"] = "exact"
    stats["transient_periods"] = ran + warm
    stats["settled_period"] = settled
    poi = r["poi_z"][:, warm:]
    return AttractorRecord(
        W=float(omega), period=prop.period, x_poincare=poi[:n].copy(), v_poincare=poi[n:].copy(),
        q=q, dq=dq, u_min=u_min, u_max=u_max,
        half_gaps=np.array([e.half_gap for e in system.backlash], dtype=float),
        lyapunov=lyap, log_growth=log_growth, samples_per_period=m, steps_per_period=nsp,
        steps=steps + int(stats["grid_steps"]), wall_time=time.perf_counter() - t0,
        stats=stats,
    )


def _settled_cycle(system: System, prop, z: np.ndarray, n: int, settings: RecordSettings,
                   m: int, offset: int, transient: tuple[int, int, float]
                   ) -> AttractorRecord | None:
    """The window of a settled transient from its one ``nT`` cycle from ``z``
    (:class:`RecordSettings`, ``settled_cycle``), the window's first point ``offset`` periods
    into the cycle; ``None`` if the cycle does not close to ``settle_tol`` (then the caller
    integrates the window). ``transient``: its periods and grid steps, and the recording's
    start time (``perf_counter``)."""
    nsp = prop.steps_per_period
    n2 = 2 * system.n_dof
    R = settings.record
    stride = nsp // m
    r = prop._run(z, 0.0, n * nsp, tangent=np.eye(n2) if settings.lyapunov else None,
                  rec=(0, stride, n * m), n_poi=n + 1, store_events=False,
                  extremes=(0, n * nsp))
    cyc = r["poi_z"]
    scale = max(float(np.abs(cyc).max()), 1e-300)
    if float(np.abs(cyc[:, n] - cyc[:, 0]).max()) > settings.settle_tol * scale:
        return None
    poi = cyc[:, (offset + np.arange(R + 1)) % n]
    xs = r["rec_z"][:, (offset * m + np.arange(R * m)) % (n * m)]
    qvec = sample_coordinate(system)
    nd = system.n_dof
    u_min, u_max = _exact_deflection_extremes(system, r["extremes"])
    lyap = float("nan")
    log_growth = np.zeros(0)
    if settings.lyapunov:
        mu = np.linalg.eigvals(r["Y"])
        lam_T = float(np.log(np.max(np.abs(mu)))) / n  # per base period
        lyap = lam_T / prop.period
        log_growth = np.full(R, lam_T)
    stats = dict(r["stats"])
    ran, transient_steps, t0 = transient
    stats.update(qvec=qvec.tolist(), integrator="exact", settled_period=n,
                 window="one settled cycle", transient_periods=ran)
    return AttractorRecord(
        W=float(prop.omega), period=prop.period, x_poincare=poi[:nd].copy(),
        v_poincare=poi[nd:].copy(), q=qvec @ xs[:nd], dq=qvec @ xs[nd:], u_min=u_min,
        u_max=u_max, half_gaps=np.array([e.half_gap for e in system.backlash], dtype=float),
        lyapunov=lyap, log_growth=log_growth, samples_per_period=m, steps_per_period=nsp,
        steps=transient_steps + int(stats["grid_steps"]),
        wall_time=time.perf_counter() - t0, stats=stats)


def _exact_deflection_extremes(system: System, ext: np.ndarray
                               ) -> tuple[np.ndarray, np.ndarray]:
    """Extremes of every element's ``u = w . x - E`` over the window's grid points, moved
    just across a flank (``+-b``) where the exact flow visited that contact state between
    grid points (a short contact the grid misses) or the gap: the regime
    (:func:`geardyn.harmonic.solution.classify_impact`) is then the exact one. ``ext[e] =
    [min u, max u, visits of -1, 0, 1]`` from the run (:func:`..integrate._exact_kernels
    .propagate`)."""
    lo, hi = [], []
    for e, el in enumerate(system.backlash):
        a, b_ = float(ext[e, 0]), float(ext[e, 1])
        b = el.half_gap
        left, gap, right = ext[e, 2], ext[e, 3], ext[e, 4]
        if right and b_ <= b:
            b_ = float(np.nextafter(b, np.inf))
        if left and a >= -b:
            a = float(np.nextafter(-b, -np.inf))
        if gap and a > b:
            a = b
        if gap and b_ < -b:
            b_ = -b
        lo.append(a)
        hi.append(b_)
    return np.array(lo), np.array(hi)


__all__ = ["RECORD_STEPS_PER_FASTEST_PERIOD", "SETTLE_CHUNKS", "SETTLE_MAX_PERIOD",
           "SETTLE_RETURNS", "AttractorRecord", "RecordSettings", "default_record_steps",
           "default_samples", "record_attractor", "record_attractor_exact", "settle",
           "settled_period", "steps_and_samples"]
