"""Branch switching at a period-doubling point: continue the period-2 branch.

At a period-doubling point of a period-1 solution (a Floquet multiplier at -1), the
harmonic balance written in the basis of ``W/2`` (``subharmonic = 2``) has a singular
Jacobian whose null vector lives on the odd (new, half-frequency) harmonics. The period-2
branch leaves along it: the continuation starts at the embedded period-1 solution with the
null vector as initial tangent, so the first corrector lands on the bifurcating branch.
"""

from __future__ import annotations

import numpy as np

from geardyn.continuation.driver import BranchPoint, Continuation, ContinuationOptions
from geardyn.continuation.frc import Branch, default_stability
from geardyn.continuation.problem import FrequencyProblem
from geardyn.errors import NumericalError
from geardyn.harmonic.basis import HarmonicBasis
from geardyn.harmonic.newton import HBOptions, resize_coefficients
from geardyn.harmonic.solution import PeriodicSolution
from geardyn.status import Status


def odd_fraction(sol: PeriodicSolution) -> float:
    """Share of the response norm on the odd harmonics of a subharmonic-2 basis."""
    orders = sol.basis.orders
    A = np.asarray(sol.coefficients)[:, 1:]
    odd = (orders[1:] % 2) == 1
    total = np.sum(A**2)
    return float(np.sum(A[:, odd] ** 2) / total) if total > 0 else 0.0


def period_doubled_branch(
    solution: PeriodicSolution,
    options: ContinuationOptions,
    *,
    hb_options: HBOptions | None = None,
    stability=True,
    step: float | None = None,
    resume: dict | None = None,
    on_state=None,
) -> Branch:
    """Trace the period-2 branch born at the period-doubling point ``solution``.

    ``solution`` is the (located) period-1 solution at the bifurcation; ``options`` bound the
    new branch (``lam`` is the base frequency ``W``). Both senses are tried: the branch is
    continued along ``+phi`` and, if that returns to period 1 at once, along ``-phi``.
    Raises :class:`NumericalError` if no period-2 solution is reached.

    ``on_state(cont, point)`` is called with every new point (see
    :func:`geardyn.continuation.frc.trace`); ``resume`` continues a saved state, which also
    holds the ``direction`` the branch was traced in (``branch.meta["direction"]``).
    """
    hb_options = hb_options or HBOptions()
    system = solution.system
    basis2 = HarmonicBasis(2 * solution.basis.n_harmonics, 2 * solution.basis.subharmonic)
    problem = FrequencyProblem(system, basis2, hb_options.method, hb_options.aft_samples)
    A0 = resize_coefficients(solution, system.n_dof, basis2).ravel()
    W = solution.omega
    R, JA, JW = problem.evaluate(A0, W)
    # null vector of the period-2 Jacobian: the smallest right singular vector, restricted
    # to the odd harmonics (the even ones carry the period-1 fold/branch directions)
    orders = np.tile(basis2.orders, system.n_dof)
    odd = (orders % 2) == 1
    _, sv, Vt = np.linalg.svd(JA[:, odd])
    phi = np.zeros(A0.size)
    phi[odd] = Vt[-1]
    stab = default_stability() if stability is True else (stability or None)
    ds = step if step is not None else options.ds
    meta = {"born_at": W, "period": 2, "singular_value": float(sv[-1])}
    if resume is not None:
        from geardyn.continuation.journal import restore

        opts = ContinuationOptions(**{**options.__dict__, "direction": resume["direction"]})
        cont = Continuation(problem, A0, W, opts, stability=stab, n_dof=system.n_dof)
        restore(cont, resume)
        return _follow(cont, resume["direction"], meta, on_state)
    for sign in (1.0, -1.0):
        cont = Continuation(problem, A0, W, options, stability=stab, n_dof=system.n_dof)
        t = np.concatenate([sign * phi, [0.0]])
        t /= np.sqrt(cont._dot(t, t))
        y0 = np.concatenate([A0, [W]])
        y, it, ok, (R, JA, JW) = cont.correct(y0 + ds * t, t)
        if not ok:
            continue
        res = cont.last_residual
        tangent = cont._tangent(JA, JW, t)
        first = cont._make_point(y, tangent, it, ds, res)
        if odd_fraction(first.solution) < 1e-6:
            continue  # fell back onto the period-1 branch
        cont.A0, cont.lam0 = first.A, first.lam
        # restart the iterator from this point, in the direction the tangent points
        away = first.lam - W
        direction = (1 if away > 0 else -1) if away != 0 else (1 if tangent[-1] >= 0 else -1)
        opts = ContinuationOptions(**{**options.__dict__, "direction": direction})
        cont.options = opts
        cont.next_ds = opts.ds
        return _follow(cont, direction, meta, on_state)
    raise NumericalError(f"period doubling at W={W:.6g}: no period-2 branch found along the "
                         f"critical direction (smallest singular value {sv[-1]:.2e})")


def _follow(cont: Continuation, direction: int, meta: dict, on_state) -> Branch:
    """Run ``cont`` (fresh or restored) until it ends or rejoins the period-1 branch."""
    points: list[BranchPoint] = list(cont.points)  # restored points count as traced
    peak = max((odd_fraction(p.solution) for p in points), default=0.0)
    reason = None
    if cont._restored:  # a finished branch
        reason = cont._restored
    else:
        for p in cont:
            points.append(p)
            frac = odd_fraction(p.solution)
            peak = max(peak, frac)
            if len(points) > 2 and frac < 1e-3 * peak:
                # back on the period-1 branch: the period-2 branch ended at another
                # period-doubling point (beyond it lies the time-shifted copy of itself)
                reason = f"rejoined the period-1 branch at W = {p.lam:.8g}"
            if on_state is not None:
                on_state(cont, p)
            if reason is not None:
                break
    return Branch(tuple(cont.points), tuple(cont.special_points),
                  reason or cont.stop_reason, "omega", meta={**meta, "direction": direction},
                  status=Status.SUCCESS if reason else cont.status, driver=cont)
