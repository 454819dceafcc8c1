"""Branch switching at a period-doubling point of a shooting branch.

At a period-doubling orbit ``z*`` (a Floquet multiplier at ``-1`` with eigenvector ``phi``)
the twice-iterated map ``P^2`` has the multiplier ``+1`` along ``phi`` (``Phi^2 phi = phi``):
the period-2 branch crosses the period-1 branch there, tangent to ``(phi, 0)`` in
``(z, W)`` (a pitchfork of ``P^2``). The period-2 problem (``periods = 2``) is continued from
``z*`` with that tangent, so the first corrector lands on the bifurcating branch; the period-1
branch is recognised by ``|P(z) - z|`` (zero on it) and avoided by trying both senses of
``phi``. The analogue for harmonic balance is :mod:`geardyn.continuation.switching`.
"""

from __future__ import annotations

import numpy as np

from geardyn.continuation.driver import BranchPoint, Continuation, ContinuationOptions
from geardyn.continuation.frc import Branch
from geardyn.errors import NumericalError
from geardyn.integrate.exact import ExactOptions
from geardyn.shooting.newton import shooting_scale
from geardyn.shooting.orbit import PeriodicOrbit
from geardyn.shooting.problem import ShootingFrequencyProblem, floquet_of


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
) -> Branch:
    """Trace the period-2 branch born at the period-doubling orbit ``orbit`` (period 1, a
    located special point's ``solution``); ``options`` bound the new branch (``lam = W``).

    Both senses of the flip eigenvector are tried; the first point whose one-period defect
    (:func:`period_one_defect`) exceeds ``min_defect`` starts the branch, which is followed
    until it ends or rejoins the period-1 branch (the defect falls below 0.03 of its peak).
    Raises :class:`NumericalError` if neither sense reaches a period-2 orbit.
    """
    if orbit.periods != 1:
        raise NumericalError(f"period doubling: needs a period-1 orbit (got periods = "
                             f"{orbit.periods})")
    system = orbit.system
    problem = ShootingFrequencyProblem(system, periods=2, options=exact)
    stab = floquet_of if stability is True else (stability or None)
    phi, mu = flip_vector(orbit)
    phi = problem.unknowns(phi)  # the tangent in the problem's (velocity-scaled) unknowns
    phi /= np.linalg.norm(phi)
    W = orbit.omega
    z0 = problem.unknowns(orbit.state)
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
        return _follow(cont, first, direction, {"born_at": W, "period": 2,
                                                "flip_multiplier": [mu.real, mu.imag]})
    raise NumericalError(f"period doubling at W={W:.6g}: no period-2 orbit found along the "
                         f"flip eigenvector (multiplier {mu:.4g})")


def _follow(cont: Continuation, first: BranchPoint, direction: int, meta: dict) -> Branch:
    """Continue from ``first`` until the branch ends or rejoins the period-1 branch."""
    first = BranchPoint(0, first.lam, first.A, first.tangent, first.iterations, first.ds,
                        first.solution, first.stability)
    cont.restore([first], [], cont.options.ds)
    d0 = peak = period_one_defect(first.solution)
    reason = None
    for p in cont:
        d = period_one_defect(p.solution)
        peak = max(peak, d)
        # back at a period doubling of the period-1 branch (beyond it lies the time-shifted
        # copy of this branch): the defect, an amplitude, falls like sqrt(|W - W_pd|); 0.03
        # of its peak is the harmonic-balance rule (odd-harmonic energy below 1e-3 of its
        # peak) in amplitude, once the branch has grown away from its birth
        if peak > 20.0 * d0 and d < 0.03 * peak:
            reason = f"rejoined the period-1 branch at W = {p.lam:.8g}"
            break
    return Branch(tuple(cont.points), tuple(cont.special_points), reason or cont.stop_reason,
                  "omega", meta={**meta, "direction": direction})


def period_doubled_orbit(orbit: PeriodicOrbit, options: ContinuationOptions, **kw
                         ) -> PeriodicOrbit:
    """The first period-2 orbit of :func:`period_doubled_branch` past the bifurcation."""
    br = period_doubled_branch(orbit, options, **kw)
    return br.points[min(1, len(br.points) - 1)].solution
