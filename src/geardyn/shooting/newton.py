"""Shooting: periodic orbits by Newton on the exact Poincare map ``P(z) - z = 0``.

``P`` maps the state ``z = [x, v]`` at ``tau = 0`` to the state ``periods`` base periods
later (:class:`geardyn.integrate.exact.ExactPropagator`); its Jacobian is the exact monodromy
``Phi`` (no saltation), so Newton's matrix is ``Phi - I`` and the Floquet multipliers of the
converged orbit are the eigenvalues of the same product. Steps are damped by halving until
the residual decreases (Armijo), as in the harmonic-balance solver
(:func:`geardyn.harmonic.newton.newton`); stagnation, a singular matrix and a failed line
search end the iteration with a message saying what to try.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from geardyn.errors import ConfigError, ConvergenceError, require
from geardyn.integrate.exact import ExactOptions, ExactPropagator
from geardyn.model.system import System
from geardyn.shooting.orbit import PeriodicOrbit, merge_knots


@dataclass(frozen=True)
class ShootingOptions:
    """Options of :func:`shoot`.

    ``tol``: convergence when ``max |P(z) - z| <= tol * scale`` (:func:`shooting_scale`).
    ``max_iterations``: Newton iterations. ``transient_periods``: orbit periods integrated
    from the static state before Newton when no initial state is given (a stable orbit is
    approached by the flow itself; Newton then needs one or two steps); if Newton fails from
    there, the flow is continued (four times as many periods each time, at most
    ``max_transient_periods`` in all) and Newton retried: one period suffices for a strongly
    damped pair, a lightly damped one gets the transient it needs. ``max_halvings``: step
    halvings of the line search. ``exact``: options of the integrator.
    """

    tol: float = 1e-11
    max_iterations: int = 40
    transient_periods: int = 1
    max_transient_periods: int = 256
    max_halvings: int = 20
    exact: ExactOptions | None = None

    def __post_init__(self) -> None:
        require(math.isfinite(self.tol) and 0 < self.tol < 1, "tol", "in (0, 1)", self.tol)
        for name, lo in (("max_iterations", 1), ("transient_periods", 0), ("max_halvings", 0),
                         ("max_transient_periods", 0)):
            v = getattr(self, name)
            require(isinstance(v, int | np.integer) and not isinstance(v, bool) and v >= lo,
                    name, f"an integer >= {lo}", v)
        if self.exact is not None and not isinstance(self.exact, ExactOptions):
            raise ConfigError(f"exact: must be ExactOptions (got {type(self.exact).__name__})")


def shooting_scale(system: System, z: np.ndarray) -> float:
    """Scale of the relative residual: the largest state component, at least the largest
    half gap (the length scale of the dead zones)."""
    b = max((e.half_gap for e in system.backlash), default=0.0)
    return max(float(np.max(np.abs(z))) if np.size(z) else 0.0, b, 1e-300)


def initial_state(system: System, W: float, initial, prop: ExactPropagator,
                  transient: int) -> np.ndarray:
    """``z`` at ``tau = 0`` from ``initial``: a state ``[x, v]``, a
    :class:`~geardyn.harmonic.solution.PeriodicSolution` or :class:`PeriodicOrbit` (its
    state at ``tau = 0``), or ``None`` (the static equilibrium at rest, then ``transient``
    base periods of the flow)."""
    from geardyn.harmonic.solution import PeriodicSolution

    n = system.n_dof
    if initial is None:
        z = prop.static_state()
        if transient:
            z = prop.trajectory(z, int(transient), monodromy=False, events=False).z_end
        return z
    if isinstance(initial, PeriodicOrbit):
        return np.array(initial.state, dtype=float)
    if isinstance(initial, PeriodicSolution):
        t0 = np.zeros(1)
        return np.concatenate([initial.displacement(t0)[:, 0], initial.velocity(t0)[:, 0]])
    try:
        z = np.array(initial, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise ConfigError(f"initial: must be a state [x, v], a PeriodicSolution, a "
                          f"PeriodicOrbit or None (got {type(initial).__name__})") from None
    require(z.size == 2 * n and bool(np.all(np.isfinite(z))), "initial",
            f"{2 * n} finite numbers [x, v]", z.tolist())
    return z


def orbit_from(prop: ExactPropagator, periods: int, z: np.ndarray, traj=None, *,
               converged: bool = True, iterations: int = 0, residual: float = 0.0,
               message: str = "", history: tuple = (), meta: dict | None = None
               ) -> PeriodicOrbit:
    """The :class:`PeriodicOrbit` through ``z`` (``traj``: its run with monodromy and knots,
    recomputed when not given)."""
    if traj is None or traj.knot_tau is None or traj.monodromy is None:
        traj = prop.trajectory(z, periods, monodromy=True, knots=True)
    return PeriodicOrbit(
        system=prop.system, omega=prop.omega, periods=int(periods), state=z,
        monodromy=traj.monodromy, events=traj.events, converged=converged,
        iterations=iterations, residual=residual, message=message, history=history,
        meta=dict(meta or {}, **{"events_per_period": len(traj.events) / periods,
                                 "grid_steps_per_period": prop.steps_per_period}),
        knots=merge_knots(prop, traj), propagator=prop)


def shoot(
    system: System,
    W: float,
    *,
    periods: int = 1,
    initial=None,
    options: ShootingOptions | None = None,
    raise_on_failure: bool = True,
) -> PeriodicOrbit:
    """Periodic orbit of period ``periods * 2 pi / W`` by Newton on the exact Poincare map.

    ``initial``: a state ``[x, v]`` at ``tau = 0``, a harmonic-balance
    :class:`~geardyn.harmonic.solution.PeriodicSolution`, another :class:`PeriodicOrbit`, or
    ``None`` (static equilibrium at rest, ``transient_periods`` orbit periods of the flow,
    then Newton, with longer transients on failure: :class:`ShootingOptions`). Stable and
    unstable orbits alike. Raises :class:`ConvergenceError` with the
    residual if Newton fails, unless ``raise_on_failure=False``: then the orbit comes back
    with ``converged=False`` and a ``message`` saying what to try.
    """
    if not isinstance(system, System):
        hint = (" (for a GearSystem pass gs.system and gs.base_frequency(omega))"
                if hasattr(system, "base_frequency") else "")
        raise ConfigError(f"system: must be a geardyn System (got {type(system).__name__}){hint}")
    require(np.isfinite(W) and W > 0, "W", "a finite number > 0", W)
    require(isinstance(periods, int | np.integer) and not isinstance(periods, bool)
            and periods >= 1, "periods", "an integer >= 1", periods)
    options = options or ShootingOptions()
    periods = int(periods)
    prop = ExactPropagator(system, W, options.exact)
    done = options.transient_periods
    z = initial_state(system, W, initial, prop, done * periods)
    res = newton_shooting(prop, periods, z, options)
    if initial is None:
        # the cold start failed: let the flow approach the attractor longer, then retry
        while not res["converged"] and done < options.max_transient_periods:
            more = min(max(3 * done, 4), options.max_transient_periods - done)
            z = prop.trajectory(z, more * periods, monodromy=False, events=False).z_end
            done += more
            res = newton_shooting(prop, periods, z, options) | {"transient": done}
    orbit = orbit_from(prop, periods, res["z"], res["traj"], converged=res["converged"],
                       iterations=res["iterations"], residual=res["residual"],
                       message=res["message"], history=res["history"],
                       meta={"transient_periods": done if initial is None else 0})
    if not orbit.converged and raise_on_failure:
        raise ConvergenceError(f"shooting did not converge ({orbit.message})",
                               residual=orbit.residual, iterations=orbit.iterations,
                               where=f"W={W:.6g}")
    return orbit


def newton_shooting(prop: ExactPropagator, periods: int, z0: np.ndarray,
                    options: ShootingOptions) -> dict:
    """Damped Newton on ``P(z) - z`` from ``z0``; every trial runs with monodromy and knots
    (cheap: the knots are the grid states the run visits anyway), so the last accepted run
    is the orbit's."""
    system = prop.system
    n2 = 2 * system.n_dof
    eye = np.eye(n2)

    def run(z):
        traj = prop.trajectory(z, periods, monodromy=True, knots=True)
        R = traj.z_end - z
        return traj, R, float(np.max(np.abs(R)) / shooting_scale(system, z))

    z = np.array(z0, dtype=float)
    traj, R, norm = run(z)
    history = [norm]
    message = "converged"
    it = 0
    stall = 0
    while norm > options.tol:
        if not np.isfinite(norm):
            message = "non-finite residual: the orbit blew up (try another initial state)"
            break
        if it >= options.max_iterations:
            message = ("maximum number of iterations reached: try more max_iterations, more "
                       "transient_periods, or a start from continuation or HB (initial=)")
            break
        it += 1
        J = traj.monodromy - eye
        try:
            dz = np.linalg.solve(J, -R)
        except np.linalg.LinAlgError:
            dz = np.linalg.lstsq(J, -R, rcond=None)[0]
        if not np.all(np.isfinite(dz)):
            message = ("singular Newton matrix (a Floquet multiplier at +1: a fold or branch "
                       "point); continue the branch through it instead")
            break
        lam = 1.0
        for _ in range(options.max_halvings + 1):
            zt = z + lam * dz
            tt, Rt, nt = run(zt)
            if np.isfinite(nt) and (nt < norm * (1.0 - 1e-4 * lam) or nt <= options.tol):
                break
            lam *= 0.5
        else:
            message = ("line search failed (no decrease along the Newton step): the start is "
                       "far from an orbit or the map is not smooth there (grazing); try "
                       "initial= from a time integration, HB or continuation")
            break
        stall = stall + 1 if nt > 0.9 * norm else 0
        z, traj, R, norm = zt, tt, Rt, nt
        history.append(norm)
        if stall >= 8:
            message = "stagnated (the residual stopped decreasing); try another initial state"
            break
    converged = norm <= options.tol
    if converged:
        message = "converged"
    return {"z": z, "traj": traj, "converged": converged, "iterations": it,
            "residual": norm, "message": message, "history": tuple(history)}
