"""IHBM vs Newmark time to the periodic steady state at equal accuracy (seed Sec. 4, Fig. 3).

The seed reports 13.51 s for the IHBM against 78.84 s ("300 cycles") for the Newmark method
on its Fig. 3 case, a ratio of 5.8, without saying how accurate either result was. A fair
ratio needs both at the same accuracy, each near its own limit:

* the **reference** is the kink-restarted ``solve_ivp`` integrator (DOP853, rtol 1e-11)
  iterated to a Poincare fixed point; it is independent of both timed methods. It starts
  from the exact orbit where the exact method applies (the fixed point it reaches is its
  own: the start only saves it the transient, 53 periods on the Fig. 3 case), else from a
  fine Newmark steady state. Newmark's error is measured on its own grid: against the exact
  orbit where it applies (exact at any instant, and itself within ``shooting_error`` of the
  reference), else against a reference run sampled on that grid;
* the **error** of a steady state is the largest ``|x - x_ref|`` over one period divided by
  the peak-to-peak of ``x_ref``, per DOF, maximum over the DOFs;
* **IHBM**: the smallest harmonic count on :data:`HB_LADDER` (harmonics per mesh harmonic)
  meeting the target; timed = one cold-start :func:`~geardyn.harmonic.newton.solve_periodic`
  from the static equilibrium;
* **Newmark**: the smallest step count on :data:`NM_LADDER` (times the default steps per
  period) meeting the target with a Poincare tolerance ``target / 100``; timed = one
  :func:`~geardyn.integrate.steady_state` call from the static equilibrium at rest;
* **shooting** (a third column, where the exact method applies): one :func:`geardyn.shoot`
  from the static equilibrium at :data:`SHOOTING_TARGET` (its Newton tolerance), the exact
  orbit's error measured against the same reference (which bounds it from above: the
  reference itself is accurate to about its rtol).

Both are timed after a warm-up (compiled kernels), BLAS on one thread, median of repeats.
``benchmarks/bench_steady_state.py`` runs the same measurement over a damping ladder.
"""

from __future__ import annotations

import math
import statistics
import time
import warnings
from collections.abc import Callable
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

HB_LADDER: tuple[int, ...] = (15, 20, 30, 40, 50, 60, 80)
NM_LADDER: tuple[float, ...] = (1.0, 1.5, 2.0, 3.0, 4.0, 6.0, 8.0)
SEED_TIMING = {"ihbm_s": 13.51, "newmark_s": 78.84, "cycles": 300, "ratio": 78.84 / 13.51}
#: the accuracy asked of shooting (only the exact method reaches it: Newmark would need
#: millions of steps per period, HB thousands of harmonics)
SHOOTING_TARGET = 1e-10


@dataclass(frozen=True)
class SteadyStateTiming:
    """One equal-accuracy comparison (all times in seconds of wall clock)."""

    target: float
    W: float
    mesh_harmonic: int
    reference_periods: int
    hb_harmonics: int
    hb_error: float
    hb_iterations: int
    hb_seconds: float
    hb_repeats: int
    newmark_steps_per_period: int
    newmark_error: float
    newmark_periods: int
    newmark_seconds: float
    newmark_repeats: int
    met_target: bool
    shooting_seconds: float | None = None
    shooting_error: float | None = None
    shooting_target: float | None = None
    shooting_iterations: int | None = None
    shooting_events_per_period: float | None = None
    #: what Newmark's error is measured against on its grid: ``exact orbit`` or
    #: ``reference integrator``
    newmark_reference: str = "reference integrator"

    @property
    def ratio(self) -> float:
        """Newmark time over IHBM time (the seed's 78.84 / 13.51 = 5.8)."""
        return self.newmark_seconds / self.hb_seconds if self.hb_seconds > 0 else math.nan

    def as_dict(self) -> dict[str, Any]:
        return asdict(self) | {"ratio_newmark_over_hb": self.ratio}


def median_time(fn: Callable[[], Any], repeats: int, slow: float) -> tuple[float, int, Any]:
    """``(median wall time, calls, last result)`` of ``fn()`` over ``repeats`` calls (one call
    when the first takes ``slow`` seconds or more)."""
    t = time.perf_counter()
    out = fn()
    times = [time.perf_counter() - t]
    while len(times) < repeats and times[0] < slow:
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times), len(times), out


def rel_err(x: np.ndarray, ref: np.ndarray) -> float:
    """Largest ``|x - ref|`` over time divided by the peak-to-peak of ``ref``, worst DOF."""
    return float(np.max(np.max(np.abs(x - ref), axis=1) / np.ptp(ref, axis=1)))


def steady_state_timing(system: Any, W: float, *, mesh_harmonic: int = 1,
                        target: float = 1e-6, repeats: int = 5, slow: float = 2.0,
                        max_harmonics: int = 2000) -> SteadyStateTiming:
    """Time one IHBM steady state against one Newmark steady state at error ``target``.

    ``system``, ``W``: the dimensionless problem and its base frequency; ``mesh_harmonic``:
    the harmonic of ``W`` the mesh excites (the ladders scale with it). When a ladder runs
    out before the target is met, its last rung is used and ``met_target`` is false.
    Both methods run on compiled kernels (numba), whatever the harmonic count.
    """
    from threadpoolctl import threadpool_limits

    from geardyn.continuation.start import solve_periodic
    from geardyn.harmonic import kernels
    from geardyn.harmonic.basis import HarmonicBasis
    from geardyn.integrate import default_steps_per_period, simulate, steady_state

    def hb(N: int, initial: Any = None) -> Any:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return solve_periodic(system, W, HarmonicBasis(N), initial=initial,
                                  raise_on_failure=False)

    with threadpool_limits(limits=1), kernels.using("numba"):
        nsp0 = default_steps_per_period(system, W)
        hb(2 * mesh_harmonic)  # compile / load every kernel before timing
        steady_state(system, W, max_periods=2, steps_per_period=nsp0, record_orbit=False)
        exact = _exact_orbit(system, W)
        if exact is not None:
            n = system.n_dof
            x0, v0 = exact.state[:n], exact.state[n:]
        else:
            fine = steady_state(system, W, tol=1e-12, steps_per_period=8 * nsp0,
                                max_periods=50_000, record_orbit=False)
            x0, v0 = fine.x, fine.v
        ref = steady_state(system, W, method="reference", tol=1e-11, x0=x0, v0=v0,
                           steps_per_period=2048 * mesh_harmonic, max_periods=2000)
        if not ref.converged:
            from geardyn.errors import IntegrationError

            raise IntegrationError(f"reference integration did not settle at W = {W:g}")
        ref_tau, ref_x = ref.orbit.tau[:-1], ref.orbit.x[:, :-1]

        chosen = None
        prev = None
        for per in HB_LADDER:
            N = per * mesh_harmonic
            if N > max_harmonics:
                break
            sol = hb(N, initial=prev)
            err = rel_err(sol.displacement(ref_tau), ref_x) if sol.converged else math.inf
            chosen = (N, err)
            if err <= target:
                break
            prev = sol if sol.converged else None
        if chosen is None:
            raise ValueError(f"max_harmonics: must be >= {HB_LADDER[0] * mesh_harmonic}")
        N = chosen[0]
        hb_s, hb_n, sol = median_time(lambda: hb(N), repeats, slow)
        hb_err = rel_err(sol.displacement(ref_tau), ref_x) if sol.converged else math.inf

        nm_choice = None
        for f in NM_LADDER:
            nsp = int(math.ceil(f * nsp0))
            ss = steady_state(system, W, tol=target / 100, steps_per_period=nsp,
                              max_periods=50_000, record_orbit=True)
            if exact is not None:
                on_grid = exact.displacement(ss.orbit.tau)
            else:
                on_grid = simulate(system, W, 1, method="reference", x0=ref.x, v0=ref.v,
                                   steps_per_period=nsp).x
            err = rel_err(ss.orbit.x, on_grid) if ss.converged else math.inf
            nm_choice = (nsp, err, ss.periods)
            if err <= target:
                break
        nsp, nm_err, nm_periods = nm_choice
        nm_s, nm_n, _ = median_time(
            lambda: steady_state(system, W, tol=target / 100, steps_per_period=nsp,
                                 max_periods=50_000, record_orbit=False), repeats, slow)
        shot = _shooting(system, W, ref_tau, ref_x, repeats, slow)
    return SteadyStateTiming(
        target=target, W=W, mesh_harmonic=mesh_harmonic, reference_periods=ref.periods,
        hb_harmonics=N, hb_error=hb_err, hb_iterations=sol.iterations, hb_seconds=hb_s,
        hb_repeats=hb_n, newmark_steps_per_period=nsp, newmark_error=nm_err,
        newmark_periods=nm_periods, newmark_seconds=nm_s, newmark_repeats=nm_n,
        met_target=bool(hb_err <= target and nm_err <= target),
        newmark_reference="exact orbit" if exact is not None else "reference integrator",
        **shot)


def _exact_orbit(system: Any, W: float) -> Any:
    """The exact periodic orbit at :data:`SHOOTING_TARGET` from the static state, or ``None``
    where the exact method does not apply or shooting does not converge."""
    from geardyn.integrate.exact import applies
    from geardyn.shooting import ShootingOptions, shoot

    if not applies(system):
        return None
    orbit = shoot(system, W, options=ShootingOptions(tol=SHOOTING_TARGET / 10),
                  raise_on_failure=False)
    return orbit if orbit.converged else None


def _shooting(system: Any, W: float, ref_tau: np.ndarray, ref_x: np.ndarray, repeats: int,
              slow: float) -> dict[str, Any]:
    """The shooting column: time and error of one exact orbit from the static state."""
    from geardyn.integrate.exact import applies
    from geardyn.shooting import ShootingOptions, shoot

    if not applies(system):
        return {}
    opts = ShootingOptions(tol=SHOOTING_TARGET / 10)
    shoot(system, W, options=opts)  # compile / load the kernels before timing
    t, n, orbit = median_time(lambda: shoot(system, W, options=opts), repeats, slow)
    return {"shooting_seconds": t, "shooting_error": rel_err(orbit.displacement(ref_tau), ref_x),
            "shooting_target": SHOOTING_TARGET, "shooting_iterations": orbit.iterations,
            "shooting_events_per_period": float(orbit.meta.get("events_per_period", 0.0))}


__all__ = ["HB_LADDER", "NM_LADDER", "SEED_TIMING", "SHOOTING_TARGET", "SteadyStateTiming",
           "median_time", "rel_err", "steady_state_timing"]
