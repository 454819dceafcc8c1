"""Time integration of a :class:`~geardyn.model.system.System`: Newmark and an exact reference.

Two entry points:

* :func:`simulate` integrates a given number of base periods ``T = 2 pi / W`` from an initial
  state at ``tau = 0`` and returns a :class:`TimeResponse` (waveform and Poincare samples).
* :func:`steady_state` integrates until the Poincare map has converged and reports how many
  periods that took (:class:`SteadyState`).

``method="newmark"`` is the compiled average-acceleration scheme (:mod:`.newmark`), fast and
second order in the step; ``method="reference"`` is ``solve_ivp`` restarted at every kink of
the dead zone (:mod:`.reference`), slow and accurate to its tolerance; ``method="exact"`` is
the event-driven matrix-exponential flow (:mod:`.exact`), exact to round-off, for constant
element stiffness (``steps_per_period`` is then only the recording grid).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from geardyn.errors import ConfigError, require
from geardyn.integrate._excitation import Excitation, static_equilibrium
from geardyn.integrate.newmark import (
    NewmarkOptions,
    default_steps_per_period,
    prepare,
    run_newmark,
)
from geardyn.integrate.reference import ReferenceOptions, run_reference
from geardyn.integrate.response import RawRun, RecordPlan, TimeResponse
from geardyn.model.system import System

METHODS = ("newmark", "reference", "exact")
RECORDS = ("all", "poincare", "last")


def _check_common(system: System, omega: float, method: str, options) -> None:
    if not isinstance(system, System):
        hint = (" (for a GearSystem pass gs.system and gs.base_frequency(omega))"
                if hasattr(system, "base_frequency") else "")
        raise ConfigError(f"system: must be a geardyn System (got {type(system).__name__}){hint}")
    require(np.isfinite(omega) and omega > 0, "omega", "a finite number > 0", omega)
    require(method in METHODS, "method", f"one of {', '.join(METHODS)}", method)
    expected = {"newmark": NewmarkOptions, "reference": ReferenceOptions}.get(method)
    if method == "exact":
        from geardyn.integrate.exact import ExactOptions as expected
    if options is not None and not isinstance(options, expected):
        raise ConfigError(f"options: must be {expected.__name__} for method={method!r} "
                          f"(got {type(options).__name__})")


def _initial(system: System, omega: float, x0, v0) -> tuple[np.ndarray, np.ndarray]:
    n = system.n_dof
    x = static_equilibrium(system, omega) if x0 is None else np.array(x0, dtype=float).reshape(-1)
    v = np.zeros(n) if v0 is None else np.array(v0, dtype=float).reshape(-1)
    require(x.size == n and bool(np.all(np.isfinite(x))), "x0", f"{n} finite numbers", x0)
    require(v.size == n and bool(np.all(np.isfinite(v))), "v0", f"{n} finite numbers", v0)
    return x, v


def _steps(system: System, omega: float, steps_per_period: int | None, options) -> int:
    if steps_per_period is None and isinstance(options, NewmarkOptions):
        steps_per_period = options.steps_per_period
    if steps_per_period is None:
        return default_steps_per_period(system, omega)
    n = steps_per_period
    require(isinstance(n, int | np.integer) and not isinstance(n, bool) and n >= 2,
            "steps_per_period", "an integer >= 2", n)
    return int(n)


def _run(system: System, omega: float, method: str, n_periods: int, x0: np.ndarray,
         v0: np.ndarray, plan: RecordPlan, nsp: int, options, prepared=None,
         period_offset: int = 0) -> RawRun:
    if method == "newmark":
        opts = options or NewmarkOptions()
        if opts.steps_per_period != nsp:
            from dataclasses import replace

            opts = replace(opts, steps_per_period=nsp)
        return run_newmark(system, omega, n_periods, x0, v0, plan, opts, prepared,
                           period_offset)
    if method == "exact":
        from geardyn.integrate.exact import run_exact

        return run_exact(system, omega, n_periods, x0, v0, plan, nsp, options, period_offset,
                         prepared)
    return run_reference(system, omega, n_periods, x0, v0, plan, nsp, options, period_offset)


#: Newmark steps per integration chunk: a blow-up keeps the chunks before it, and a long
#: run reports progress per chunk (about 0.05-0.25 s each)
CHUNK_STEPS = 1 << 22
#: recorded samples per period of the fastest time scale by default (a resolution fit for
#: plotting: the Newmark default steps 800 per such period, so about every 4th step)
RECORD_PER_FASTEST_PERIOD = 200


def default_record_every(system: System, omega: float, steps_per_period: int) -> int:
    """Stride of the default recording grid: about :data:`RECORD_PER_FASTEST_PERIOD` samples
    per period of the fastest time scale (``max(1, H, w_max / W)`` per base period), on the
    integration grid of ``steps_per_period`` steps per base period. The same grid serves
    every integrator (Newmark records its steps, the reference and exact integrators the
    instants)."""
    import math

    from geardyn.integrate.newmark import highest_natural_frequency

    fastest = max(1.0, float(system.max_harmonic()), highest_natural_frequency(system) / omega)
    target = int(math.ceil(RECORD_PER_FASTEST_PERIOD * fastest))
    return max(1, int(steps_per_period) // target)


def _plan(first: int, total: int, nsp: int, record: str, stride: int, periods: int
          ) -> RecordPlan:
    """The global recording plan (step indices from ``tau = 0``)."""
    if record == "all":
        return RecordPlan(first * nsp, stride, (periods * nsp) // stride + 1)
    if record == "last":
        return RecordPlan((total - 1) * nsp, stride, nsp // stride + 1)
    return RecordPlan(first * nsp, 1, 0)


def _chunk_plan(plan: RecordPlan, done: int, lo: int, hi: int) -> RecordPlan:
    """The part of ``plan`` (``done`` samples already taken) inside steps ``[lo, hi]``,
    relative to ``lo``."""
    g = plan.start + done * plan.stride
    if done >= plan.count or g > hi:
        return RecordPlan(0, 1, 0)
    start = max(g, lo)
    k = (start - plan.start + plan.stride - 1) // plan.stride  # first sample index >= start
    start = plan.start + k * plan.stride
    if start > hi:
        return RecordPlan(0, 1, 0)
    return RecordPlan(start - lo, plan.stride, min(plan.count - k, (hi - start) // plan.stride
                                                   + 1))


def simulate(
    system: System,
    omega: float,
    periods: int,
    *,
    method: str = "newmark",
    x0: np.ndarray | None = None,
    v0: np.ndarray | None = None,
    steps_per_period: int | None = None,
    record: str = "all",
    record_every: int = 1,
    transient_periods: int = 0,
    options: NewmarkOptions | ReferenceOptions | None = None,
    raise_on_failure: bool = True,
    progress=None,
) -> TimeResponse:
    """Integrate ``transient_periods + periods`` base periods of ``system`` at ``W = omega``.

    Starts at ``tau = 0`` (phase 0 of every excitation) from ``x0`` (default: the static
    equilibrium under the mean loads, :func:`static_equilibrium`) and ``v0`` (default 0).
    The first ``transient_periods`` are integrated and discarded; of the remaining
    ``periods``, ``record`` keeps ``all`` states, only the ``poincare`` samples (one per
    period, at ``tau = k T``), or the ``last`` period; ``record_every`` thins the stored
    steps (:func:`default_record_every` gives a grid fit for plotting). The Poincare
    samples of the recorded periods are always kept. ``all`` stores
    ``periods * N / record_every + 1`` states (``N`` steps per period, ~20 000 for the seed
    pair with torque fluctuation): use ``poincare``, ``last`` or ``record_every`` for long runs.

    ``steps_per_period`` is Newmark's step count per base period (default
    :func:`default_steps_per_period`) and, for ``method="reference"``, the recording grid.
    ``options``: :class:`NewmarkOptions`, :class:`ReferenceOptions` or
    :class:`~geardyn.integrate.exact.ExactOptions` to match ``method``.

    The run goes in chunks of about :data:`CHUNK_STEPS` steps (``progress(done, total)`` is
    called after each, in base periods). A blow-up (``|x|`` beyond the bound, or non-finite
    values) raises :class:`~geardyn.errors.IntegrationError`; with
    ``raise_on_failure=False`` it returns what finished instead: every base period before
    the failure, ``status`` ``blowup`` and a ``message`` that says where and what to try.
    """
    from dataclasses import replace

    from geardyn.errors import IntegrationError
    from geardyn.status import Status

    _check_common(system, omega, method, options)
    for name, val, lo in (("periods", periods, 1), ("transient_periods", transient_periods, 0),
                          ("record_every", record_every, 1)):
        require(isinstance(val, int | np.integer) and not isinstance(val, bool) and val >= lo,
                name, f"an integer >= {lo}", val)
    require(record in RECORDS, "record", f"one of {', '.join(RECORDS)}", record)
    nsp = _steps(system, omega, steps_per_period, options)
    x, v = _initial(system, omega, x0, v0)
    first, total = int(transient_periods), int(transient_periods) + int(periods)
    plan = _plan(first, total, nsp, record, int(record_every), int(periods))
    prepared = None
    if method == "newmark":
        options = replace(options or NewmarkOptions(), steps_per_period=nsp)
        prepared = prepare(system, omega, options)
        chunk = max(1, CHUNK_STEPS // nsp)
    elif method == "exact":  # one propagator (its exponentials) for the whole run
        from geardyn.integrate.exact import ExactPropagator

        prepared = ExactPropagator(system, omega, options)
        chunk = 256
    else:
        chunk = 1
    T = 2.0 * np.pi / omega
    n = system.n_dof
    xs, vs, taus = [], [], []
    px, pv = [x.copy()], [v.copy()]  # Poincare samples from tau = 0
    taken, done, steps, stats = 0, 0, 0, {}
    error, retried = None, False
    t0 = time.perf_counter()
    while done < total:
        m = min(chunk, total - done)
        lo, hi = done * nsp, (done + m) * nsp
        local = _chunk_plan(plan, taken, lo, hi)
        try:
            raw = _run(system, omega, method, m, x, v, local, nsp, options, prepared,
                       period_offset=done)
        except IntegrationError as exc:
            if m > 1 and not retried:  # redo period by period: keep every finished period
                chunk, retried = 1, True
                continue
            error = exc
            break
        if local.count:
            i = lo + local.indices()
            taus.append((i // nsp) * T + (i % nsp) * (T / nsp))
            xs.append(raw.x)
            vs.append(raw.v)
            taken += local.count
        px += [raw.x_poincare[:, j].copy() for j in range(1, m + 1)]
        pv += [raw.v_poincare[:, j].copy() for j in range(1, m + 1)]
        steps += raw.steps
        for key, val in raw.stats.items():
            if isinstance(val, int) and not isinstance(val, bool) and key != "steps_per_period":
                stats[key] = stats.get(key, 0) + val
            else:
                stats[key] = val
        x, v = raw.x_poincare[:, -1].copy(), raw.v_poincare[:, -1].copy()
        done += m
        if progress is not None:
            progress(done, total)
    elapsed = time.perf_counter() - t0
    ex = Excitation.from_system(system, omega)
    tau = np.concatenate(taus) if taus else np.zeros(0)
    X = np.concatenate(xs, axis=1) if xs else np.zeros((n, 0))
    V = np.concatenate(vs, axis=1) if vs else np.zeros((n, 0))
    q = ex.coord @ X
    u = q - ex.offset(tau).reshape(q.shape)
    k = np.arange(first, max(first, done) + 1) if done >= first else np.zeros(0, dtype=int)
    PX = np.array(px).T.reshape(n, -1)[:, k] if k.size else np.zeros((n, 0))
    PV = np.array(pv).T.reshape(n, -1)[:, k] if k.size else np.zeros((n, 0))
    opts = {"steps_per_period": nsp, "record": record, "record_every": int(record_every),
            "transient_periods": first, "periods": int(periods)}
    if options is not None:
        opts.update({key: getattr(options, key) for key in options.__dataclass_fields__})
        opts["steps_per_period"] = nsp
    status, message = Status.SUCCESS, f"integrated {total} base periods"
    if error is not None:
        status = Status.BLOWUP
        message = (f"{error}; kept the {done} base periods before it (try a smaller step, "
                   f"--steps-per-period, the reference method, or check the damping)")
    response = TimeResponse(
        system=system, omega=float(omega), method=method, tau=tau, x=X, v=V, q=q, u=u,
        poincare_tau=T * k, poincare_x=PX, poincare_v=PV, steps=steps,
        wall_time=elapsed, options=opts, stats=stats,
        status=status, message=message, periods_done=done, error=error)
    if error is not None and raise_on_failure:
        raise error
    return response


@dataclass(frozen=True)
class SteadyState:
    """Outcome of :func:`steady_state`.

    ``converged``: the criterion was met within ``max_periods``. ``periods``: base periods
    integrated until it was first met (or ``max_periods``). ``x``, ``v``: the state at
    ``tau = periods T`` (a Poincare point of the steady state). ``distance[j]``: relative
    Poincare distance ``|P_k - P_{k-m}| / |P_k|`` (max-norm over ``[x, v]``) at
    ``k = m + j``, for ``k = m..periods``. ``contraction``: the geometric mean ratio of
    successive distances over the last few periods (about the largest Floquet multiplier
    magnitude of a converging orbit), and ``error_estimate = distance * c / (1 - c)`` the
    distance still to go if the decay stays geometric (``inf`` if ``c >= 1``). ``orbit``:
    the last ``period_multiple`` periods recorded in full from the final state (``None`` if
    not requested).
    """

    converged: bool
    periods: int
    x: np.ndarray
    v: np.ndarray
    distance: np.ndarray
    period_multiple: int
    tol: float
    contraction: float
    error_estimate: float
    method: str
    steps_per_period: int
    wall_time: float
    orbit: TimeResponse | None = field(default=None, repr=False)


def steady_state(
    system: System,
    omega: float,
    *,
    method: str = "newmark",
    tol: float = 1e-8,
    max_periods: int = 5000,
    period_multiple: int = 1,
    x0: np.ndarray | None = None,
    v0: np.ndarray | None = None,
    steps_per_period: int | None = None,
    options: NewmarkOptions | ReferenceOptions | None = None,
    record_orbit: bool = True,
    progress=None,
) -> SteadyState:
    """Integrate until the Poincare map has converged: ``|P_k - P_{k-m}| < tol |P_k|``.

    ``P_k = [x(kT), v(kT)]`` and ``m = period_multiple`` (``m > 1`` for a period-``m``
    orbit). Integrates in growing chunks of periods (8, 16, ... up to 256) with only the
    Poincare samples stored, checks every period, and reports the first ``k`` that meets the
    criterion; the work past it inside the last chunk is discarded. Returns a
    :class:`SteadyState` (``converged=False`` if ``max_periods`` was reached; it does not
    raise for that). Raises :class:`~geardyn.errors.IntegrationError` on blow-up.
    ``progress(periods, distance)`` is called after every chunk.
    """
    _check_common(system, omega, method, options)
    require(np.isfinite(tol) and 0 < tol < 1, "tol", "in (0, 1)", tol)
    for name, val in (("max_periods", max_periods), ("period_multiple", period_multiple)):
        require(isinstance(val, int | np.integer) and not isinstance(val, bool) and val >= 1,
                name, "an integer >= 1", val)
    m = int(period_multiple)
    nsp = _steps(system, omega, steps_per_period, options)
    x, v = _initial(system, omega, x0, v0)
    prepared = None
    if method == "newmark":
        from dataclasses import replace

        nopts = replace(options or NewmarkOptions(), steps_per_period=nsp)
        prepared = prepare(system, omega, nopts)
        options = nopts
    elif method == "exact":
        from geardyn.integrate.exact import ExactPropagator

        prepared = ExactPropagator(system, omega, options)
    P = [np.concatenate([x, v])]
    dist: list[float] = []
    chunk = 8
    hit = None
    t0 = time.perf_counter()
    while hit is None and len(P) - 1 < max_periods:
        n = min(chunk, max_periods - (len(P) - 1))
        raw = _run(system, omega, method, n, x, v, RecordPlan(0, 1, 0), nsp, options,
                   prepared, period_offset=len(P) - 1)
        for k in range(1, n + 1):
            P.append(np.concatenate([raw.x_poincare[:, k], raw.v_poincare[:, k]]))
            kk = len(P) - 1
            if kk >= m:
                d = float(np.max(np.abs(P[kk] - P[kk - m]))
                          / max(float(np.max(np.abs(P[kk]))), np.finfo(float).tiny))
                dist.append(d)
                if d < tol:
                    hit = kk
                    break
        x, v = raw.x_poincare[:, -1].copy(), raw.v_poincare[:, -1].copy()
        chunk = min(2 * chunk, 256)
        if progress is not None:  # (periods so far, latest Poincare distance)
            progress(len(P) - 1, dist[-1] if dist else float("nan"))
    wall = time.perf_counter() - t0
    k_final = hit if hit is not None else len(P) - 1
    state = P[k_final]
    n_dof = system.n_dof
    x, v = state[:n_dof].copy(), state[n_dof:].copy()
    d = np.array(dist)
    c = _contraction(d, m)
    est = float(d[-1] * c / (1.0 - c)) if d.size and c < 1.0 else float("inf")
    orbit = None
    if record_orbit:
        orbit = simulate(system, omega, m, method=method, x0=x, v0=v, steps_per_period=nsp,
                         options=options)
    return SteadyState(
        converged=hit is not None, periods=int(k_final), x=x, v=v, distance=d,
        period_multiple=m, tol=float(tol), contraction=c, error_estimate=est, method=method,
        steps_per_period=nsp, wall_time=wall, orbit=orbit,
    )


def _contraction(d: np.ndarray, m: int, window: int = 10) -> float:
    """Geometric-mean ratio ``d_k / d_{k-1}`` over the last ``window`` distances (per period)."""
    tail = d[-(window + 1):]
    tail = tail[tail > 0]
    if tail.size < 2:
        return float("nan")
    return float(np.exp(np.mean(np.diff(np.log(tail)))))


__all__ = [
    "NewmarkOptions",
    "ReferenceOptions",
    "SteadyState",
    "TimeResponse",
    "default_steps_per_period",
    "simulate",
    "static_equilibrium",
    "steady_state",
]
