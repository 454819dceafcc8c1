"""How a periodic solution starts from nothing: Newton from the static state, and when that
fails, the excitation homotopy.

The homotopy grows every time-varying excitation from zero (the static problem, whose
solution is the static equilibrium) to its full value by pseudo-arclength continuation in
the excitation factor. It belongs here, not in :mod:`geardyn.harmonic`: it is a continuation,
and a residual never knows its driver. :func:`solve_periodic` is the public cold start
(``geardyn.solve_periodic``): :func:`geardyn.harmonic.newton.solve_periodic` with the
homotopy as its fallback when ``HBOptions.homotopy`` is set.
"""

from __future__ import annotations

import numpy as np

from geardyn.continuation.driver import Continuation
from geardyn.continuation.problem import ParameterProblem
from geardyn.continuation.types import ContinuationOptions
from geardyn.errors import ConvergenceError, NumericalError
from geardyn.harmonic import newton
from geardyn.harmonic.basis import HarmonicBasis
from geardyn.harmonic.newton import HBOptions, NewtonResult
from geardyn.harmonic.residual import HBProblem
from geardyn.harmonic.solution import PeriodicSolution
from geardyn.model.system import System
from geardyn.status import Status


def excitation_homotopy(system: System, basis: HarmonicBasis, omega: float, A0: np.ndarray,
                        options: HBOptions) -> NewtonResult | None:
    """Grow the excitation from 0 (static state) to 1 by pseudo-arclength continuation.

    The fallback when Newton from the static state fails (strong contact loss, grazing):
    natural-parameter steps would stall at the folds that grazing creates, arclength steps
    go round them. Returns ``None`` if the path does not reach the full excitation.
    """
    problem = ParameterProblem(system.scaled_excitation, omega, basis, options.method,
                               options.aft_samples)
    copt = ContinuationOptions(lam_min=-0.5, lam_max=1.0, ds=0.05, ds_max=0.2, ds_min=1e-6,
                               max_points=400, tol=options.tol, locate_events=False)
    cont = Continuation(problem, A0, 0.0, copt, stability=None, n_dof=system.n_dof)
    try:
        points = cont.run()
    except ConvergenceError:
        return None
    last = points[-1]
    if last.lam != 1.0:
        return None
    return NewtonResult(last.A, True, sum(p.iterations for p in points), last.solution.residual,
                        (last.solution.residual,),
                        f"converged (excitation homotopy, {len(points)} steps)", Status.SUCCESS)


#: Transients (orbit periods from the static state) tried in turn for a stable orbit: the
#: flow needs a few hundred periods where weakly damped unstable orbits lie near the static
#: state, and an exact period costs microseconds.
ATTRACTOR_TRANSIENTS = (1, 16, 128, 512)


def _attracting_orbit(system: System, omega: float, periods: int):
    """The exact orbit a cold start begins from: the first stable one that shooting finds
    from the flow of the static state after one of :data:`ATTRACTOR_TRANSIENTS` (one
    propagator, the flow carried on), else the first converged one (unstable), else
    ``None``. Shooting converges to unstable orbits too, and a cold start that lands on one
    where an attractor coexists surprises every user who compares it with a simulation."""
    from geardyn.integrate.exact import ExactPropagator
    from geardyn.shooting import shoot

    try:
        prop = ExactPropagator(system, omega)
        z = prop.static_state()
    except (ArithmeticError, NumericalError):
        return None
    first, done = None, 0
    for transient in ATTRACTOR_TRANSIENTS:
        try:
            z = prop.trajectory(z, (transient - done) * periods, monodromy=False,
                                events=False).z_end
            done = transient
            orbit = shoot(system, omega, periods=periods, initial=z, raise_on_failure=False)
        except (ArithmeticError, NumericalError):
            continue
        if not orbit.converged:
            continue
        if orbit.stable:
            return orbit
        first = first or orbit
    return first


def shooting_start(system: System, basis: HarmonicBasis, omega: float, A0: np.ndarray,
                   options: HBOptions) -> NewtonResult | None:
    """Newton from the exact periodic orbit (:func:`geardyn.shoot` from the static state) in
    the basis: the fast cold start where the static guess fails and the excitation homotopy
    would take hundreds of continuation steps. ``None`` when the exact method does not apply
    (a time-varying element stiffness) or shooting does not converge."""
    from geardyn.integrate.exact import applies

    if not applies(system):
        return None
    orbit = _attracting_orbit(system, omega, basis.subharmonic)
    if orbit is None:
        return None
    problem = HBProblem(system, basis, method=options.method, aft_samples=options.aft_samples)
    A = newton.resize_coefficients(orbit, system.n_dof, basis).ravel()
    res = newton._newton_on(problem, omega, A, options)
    if not res.converged:
        return None
    return NewtonResult(res.A, True, res.iterations, res.residual, res.history,
                        f"converged (from the exact shooting orbit, {orbit.iterations} shooting "
                        f"iterations)", Status.SUCCESS)


def _cold_start(system, basis, omega, A0, options) -> NewtonResult | None:
    """The fallbacks of a failed cold start, fastest first: the shooting orbit, then the
    excitation homotopy."""
    res = shooting_start(system, basis, omega, A0, options) if options.shooting_start else None
    if res is None and options.homotopy:
        res = excitation_homotopy(system, basis, omega, A0, options)
    return res


def solve_periodic(
    system: System,
    omega: float,
    basis: HarmonicBasis | int | None = None,
    options: HBOptions | None = None,
    initial: np.ndarray | PeriodicSolution | None = None,
    *,
    raise_on_failure: bool = True,
) -> PeriodicSolution:
    """Periodic steady state of ``system`` at base frequency ``W = omega`` by IHBM (seed
    Eq. 11-18), from the static equilibrium (or ``initial``); when Newton fails from there,
    from the exact orbit found by shooting (``options.shooting_start``, time-invariant element
    stiffness), else by the excitation homotopy (``options.homotopy``).

    The arguments are those of :func:`geardyn.harmonic.newton.solve_periodic`: ``basis`` a
    :class:`HarmonicBasis` or a harmonic count (default
    :func:`~geardyn.harmonic.basis.default_harmonics`), ``initial`` coefficients, a previous
    solution or a shooting orbit. A solve that does not converge raises
    :class:`~geardyn.errors.ConvergenceError` with its residual, or with
    ``raise_on_failure=False`` returns the solution with ``success`` false and a ``message``
    that says what to try.
    """
    options = options or HBOptions()
    fallback = _cold_start if (options.homotopy or options.shooting_start) else None
    return newton.solve_periodic(system, omega, basis, options, initial,
                                 raise_on_failure=raise_on_failure, fallback=fallback)


__all__ = ["excitation_homotopy", "solve_periodic"]
