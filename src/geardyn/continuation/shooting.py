"""Continuation of periodic orbits by shooting on the exact Poincare map: frequency and
parameter responses (:func:`frequency_response`, :func:`parameter_response`) through the same
driver as harmonic balance, and branch switching at a period-doubling point.

Shooting problems (:mod:`geardyn.shooting.problem`) implement the driver's protocol with the
orbit's state as unknowns and its exact monodromy as Jacobian; the driver detects folds,
period doublings, Neimark-Sacker and grazing points on them exactly as on HB branches.

Branch switching at a period-doubling point of a shooting branch:

At a period-doubling orbit ``z*`` (a Floquet multiplier at ``-1`` with eigenvector ``phi``)
the twice-iterated map ``P^2`` has the multiplier ``+1`` along ``phi`` (``Phi^2 phi = phi``):
the period-2 branch crosses the period-1 branch there, tangent to ``(phi, 0)`` in
``(z, W)`` (a pitchfork of ``P^2``). The period-2 problem (``periods = 2``) is continued from
``z*`` with that tangent, so the first corrector lands on the bifurcating branch; the period-1
branch is recognised by ``|P(z) - z|`` (zero on it) and avoided by trying both senses of
``phi``. The analogue for harmonic balance is :mod:`geardyn.continuation.switching`.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from geardyn.continuation.driver import (
    BranchPoint,
    Continuation,
    ContinuationOptions,
    status_of,
)
from geardyn.continuation.frc import Branch, default_options, trace
from geardyn.errors import NumericalError
from geardyn.integrate.exact import ExactOptions
from geardyn.model.system import System
from geardyn.shooting.newton import ShootingOptions, shoot, shooting_scale
from geardyn.shooting.orbit import PeriodicOrbit
from geardyn.shooting.problem import (
    ShootingFrequencyProblem,
    ShootingParameterProblem,
    floquet_of,
)


def period_one_defect(orbit: PeriodicOrbit) -> float:
    """``max |P(z) - z| / scale`` of the one-period map at the orbit's state: zero on a
    period-1 orbit, of the order of the period-2 amplitude on a genuine period-2 orbit."""
    prop = orbit.propagator
    z1 = prop.trajectory(orbit.state, 1, monodromy=False, events=False).z_end
    return float(np.max(np.abs(z1 - orbit.state)) / shooting_scale(orbit.system, orbit.state))


def flip_vector(orbit: PeriodicOrbit) -> tuple[np.ndarray, complex]:
    """The real eigenvector of the monodromy for the multiplier nearest ``-1``."""
    mu, V = np.linalg.eig(np.asarray(orbit.monodromy))
    j = int(np.argmin(np.abs(mu + 1.0)))
    v = np.real(V[:, j])
    return v / np.linalg.norm(v), complex(mu[j])


def period_doubled_branch(
    orbit: PeriodicOrbit,
    options: ContinuationOptions,
    *,
    stability=True,
    step: float | None = None,
    exact: ExactOptions | None = None,
    min_defect: float = 1e-6,
    resume: dict | None = None,
    on_state=None,
) -> Branch:
    """Trace the period-2 branch born at the period-doubling orbit ``orbit`` (period 1, a
    located special point's ``solution``); ``options`` bound the new branch (``lam = W``).

    Both senses of the flip eigenvector are tried; the first point whose one-period defect
    (:func:`period_one_defect`) exceeds ``min_defect`` starts the branch, which is followed
    until it ends or rejoins the period-1 branch (the defect falls below 0.03 of its peak).
    Raises :class:`NumericalError` if neither sense reaches a period-2 orbit.
    ``on_state(cont, point)`` is called with every point (see
    :func:`geardyn.continuation.frc.trace`); ``resume`` continues a saved state, which also
    holds the ``direction`` the branch was traced in (``branch.meta["direction"]``).
    """
    if orbit.periods != 1:
        raise NumericalError(f"period doubling: needs a period-1 orbit (got periods = "
                             f"{orbit.periods})")
    system = orbit.system
    problem = ShootingFrequencyProblem(system, periods=2, options=exact)
    stab = floquet_of if stability is True else (stability or None)
    phi, mu = flip_vector(orbit)
    meta = {"born_at": orbit.omega, "period": 2, "flip_multiplier": [mu.real, mu.imag]}
    W = orbit.omega
    z0 = problem.unknowns(orbit.state)
    if resume is not None:
        from geardyn.continuation.journal import restore

        opts = ContinuationOptions(**{**options.__dict__, "direction": resume["direction"]})
        cont = Continuation(problem, z0, W, opts, stability=stab, n_dof=system.n_dof)
        restore(cont, resume)
        return _follow(cont, resume["direction"], meta, on_state)
    phi = problem.unknowns(phi)  # the tangent in the problem's (velocity-scaled) unknowns
    phi /= np.linalg.norm(phi)
    ds = step if step is not None else options.ds
    for sign in (1.0, -1.0):
        cont = Continuation(problem, z0, W, options, stability=stab, n_dof=system.n_dof)
        t = np.concatenate([sign * phi, [0.0]])
        t /= np.sqrt(cont._dot(t, t))
        y0 = np.concatenate([z0, [W]])
        y, it, ok, (R, JA, JW) = cont.correct(y0 + ds * t, t)
        if not ok:
            continue
        res = cont.last_residual
        tangent = cont._tangent(JA, JW, t)
        first = cont._make_point(y, tangent, it, ds, res)
        if period_one_defect(first.solution) < min_defect:
            continue  # fell back onto the period-1 branch
        away = first.lam - W
        direction = (1 if away > 0 else -1) if away != 0 else (1 if tangent[-1] >= 0 else -1)
        opts = ContinuationOptions(**{**options.__dict__, "direction": direction})
        cont.options = opts
        cont.A0, cont.lam0 = first.A, first.lam
        first = BranchPoint(0, first.lam, first.A, first.tangent, first.iterations, first.ds,
                            first.solution, first.stability)
        cont.restore([first], [], opts.ds)
        if on_state is not None:
            on_state(cont, first)
        return _follow(cont, direction, meta, on_state)
    raise NumericalError(f"period doubling at W={W:.6g}: no period-2 orbit found along the "
                         f"flip eigenvector (multiplier {mu:.4g})")


def _follow(cont: Continuation, direction: int, meta: dict, on_state) -> Branch:
    """Continue ``cont`` (its points restored) until the branch ends or rejoins the period-1
    branch."""
    defects = [period_one_defect(p.solution) for p in cont.points]
    d0, peak = defects[0], max(defects)
    reason = None
    if cont._restored:  # a finished branch
        reason = cont._restored
    else:
        for p in cont:
            d = period_one_defect(p.solution)
            peak = max(peak, d)
            # back at a period doubling of the period-1 branch (beyond it lies the
            # time-shifted copy of this branch): the defect, an amplitude, falls like
            # sqrt(|W - W_pd|); 0.03 of its peak is the harmonic-balance rule (odd-harmonic
            # energy below 1e-3 of its peak) in amplitude, once the branch has grown away
            if peak > 20.0 * d0 and d < 0.03 * peak:
                reason = f"rejoined the period-1 branch at W = {p.lam:.8g}"
            if on_state is not None:
                on_state(cont, p)
            if reason is not None:
                break
    return Branch(tuple(cont.points), tuple(cont.special_points), reason or cont.stop_reason,
                  "omega", meta={**meta, "direction": direction},
                  status=status_of(reason) if reason else cont.status, driver=cont)


def period_doubled_orbit(orbit: PeriodicOrbit, options: ContinuationOptions, **kw
                         ) -> PeriodicOrbit:
    """The first period-2 orbit of :func:`period_doubled_branch` past the bifurcation."""
    br = period_doubled_branch(orbit, options, **kw)
    return br.points[min(1, len(br.points) - 1)].solution


def frequency_response(
    system: System,
    W_from: float,
    W_to: float,
    *,
    periods: int = 1,
    shooting: ShootingOptions | None = None,
    options: ContinuationOptions | None = None,
    stability: bool = True,
    initial=None,
    resume: dict | None = None,
    on_state=None,
) -> Branch:
    """Amplitude-frequency curve of ``system`` for base frequencies ``W_from -> W_to`` by
    shooting continuation: every point an exact periodic orbit (period ``periods`` base
    periods) with its exact Floquet multipliers; the first by :func:`geardyn.shoot` from
    ``initial`` (default: the static state and a transient). ``resume``, ``on_state``: see
    :func:`geardyn.continuation.frc.trace`. Needs time-invariant element stiffness."""
    shooting = shooting or ShootingOptions()
    problem = ShootingFrequencyProblem(system, periods=periods, options=shooting.exact)
    A0 = None
    if resume is None:
        start = shoot(system, W_from, periods=periods, initial=initial, options=shooting)
        A0 = problem.unknowns(start.state)
    if options is None:
        options = default_options(W_from, W_to, tol=max(shooting.tol, 1e-11))
    return trace(problem, A0, W_from, W_to, options=options,
                 stability=floquet_of if stability else None, n_dof=system.n_dof,
                 resume=resume, on_state=on_state)


def parameter_response(
    build: Callable[[float], System],
    name: str,
    W: float,
    p_from: float,
    p_to: float,
    *,
    periods: int = 1,
    shooting: ShootingOptions | None = None,
    options: ContinuationOptions | None = None,
    stability: bool = True,
    initial=None,
    resume: dict | None = None,
    on_state=None,
) -> Branch:
    """Continuation by shooting in a model parameter ``name`` at fixed ``W`` (``build(value)``
    gives the system); see :func:`frequency_response`."""
    shooting = shooting or ShootingOptions()
    problem = ShootingParameterProblem(build, W, p_from, periods=periods,
                                       options=shooting.exact)
    A0 = None
    if resume is None:
        start = shoot(build(p_from), W, periods=periods, initial=initial, options=shooting)
        A0 = problem.unknowns(start.state)
    if options is None:
        options = default_options(p_from, p_to, tol=max(shooting.tol, 1e-11))
    return trace(problem, A0, p_from, p_to, options=options,
                 stability=floquet_of if stability else None, n_dof=build(p_from).n_dof,
                 parameter=name, resume=resume, on_state=on_state)
