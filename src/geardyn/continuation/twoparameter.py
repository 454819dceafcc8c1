"""Tracing boundary curves in two parameters, and the isolas they reveal.

:func:`continue_boundary` continues one boundary (:mod:`geardyn.continuation.boundaries`)
from a point of it over a parameter range, both ways, through every turning point, closing
loops, with the codimension-2 points on it detected and located
(:mod:`geardyn.continuation.codim2`). :func:`trace_isola` traces the branch at a fixed
parameter value through a point of a fold curve: a frequency continuation both ways that
stops when it closes on itself (an isola, when no branch from the ends of the range meets it).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from geardyn.continuation import codim2 as c2
from geardyn.continuation.boundaries import (
    BoundaryCurve,
    BoundaryProblem,
    Codim2Point,
    Condition,
    closes,
    condition,
    distance,
)
from geardyn.continuation.driver import Continuation
from geardyn.continuation.types import BranchPoint, ContinuationOptions
from geardyn.errors import ConfigError, ConvergenceError, require
from geardyn.status import Status


def boundary_options(p_from: float, p_to: float, p_scale: float, **overrides
                     ) -> ContinuationOptions:
    """Options in ``lam = p / p_scale``: the range, steps in the weighted norm
    ``|dA|^2/n_dof + dW^2/n_dof + dlam^2`` (a curve across the range is ~100 points)."""
    lo, hi = sorted((p_from / p_scale, p_to / p_scale))
    kw = dict(lam_min=lo, lam_max=hi, ds=0.01, ds_min=1e-8, ds_max=0.05, max_points=600,
              tol=1e-9, max_corrector=12, max_angle=0.35, locate_events=False)
    kw.update(overrides)
    return ContinuationOptions(**kw)


def continue_boundary(
    family,
    kind: str,
    A0: np.ndarray,
    W0: float,
    p0: float,
    p_range: tuple[float, float],
    *,
    detail: str = "",
    p_scale: float | None = None,
    options: ContinuationOptions | None = None,
    stability: Callable | bool | None = True,
    directions: tuple[int, ...] = (1, -1),
    codim2: bool = True,
    W_range: tuple[float, float] | None = None,
    on_point: Callable[[BranchPoint], None] | None = None,
) -> BoundaryCurve:
    """Continue the boundary ``kind`` through ``(A0, W0, p0)`` over ``p_range``.

    The start is corrected at fixed ``p0`` (``A0``, ``W0`` need only be close: a special point
    of a continued branch), then the curve is traced both ways from it (``directions``:
    ``+1`` along the tangent oriented to increasing ``p``, ``-1`` against it) until each way
    reaches an end of the range, the step size fails, or the curve closes on itself (then it
    is traced once). ``stability`` (default: exact Floquet multipliers) is computed at every
    point: the codimension-2 tests need it. ``codim2`` detects and locates the
    codimension-2 points (:func:`geardyn.continuation.codim2.scan`). ``W_range`` bounds the
    base frequency too: a way stops at the first point outside it. A start that does not
    converge raises :class:`~geardyn.errors.ConvergenceError`; a curve that stops early keeps
    its points, its ``status`` and ``message`` say why.
    """
    lo, hi = sorted(float(v) for v in p_range)
    require(lo < hi, "p_range", "two different values", p_range)
    require(lo <= p0 <= hi, "p0", f"within the range [{lo:g}, {hi:g}]", p0)
    if p_scale is None:
        p_scale = hi - lo
    stability = _stability(stability, family)
    cond = condition(kind, detail)
    prob = BoundaryProblem(family, cond, p_scale)
    Y0 = np.concatenate([np.asarray(A0, dtype=float).ravel(), [float(W0)]])
    lam0 = p0 / p_scale
    prob.initialize(Y0, lam0)
    opts = options or boundary_options(lo, hi, p_scale)
    first = start_point(Continuation(prob, Y0, lam0, opts, stability=stability,
                                     n_dof=family.n_dof), Y0, lam0, where=f"{kind} at p={p0:.6g}")
    cond.accept(prob.info(first.A, first.lam))
    if on_point is not None:
        on_point(first)
    at_start = _snapshot(cond)
    halves: list[list[BranchPoint]] = []
    reasons: list[str] = []
    found: list[Codim2Point] = []
    closed = False
    status = Status.SUCCESS
    for direction in directions:
        _restore(cond, at_start)
        cont = _restored(prob, first, direction, opts, stability, family.n_dof)
        pts, reason, closed, st = _run(cont, prob, first, on_point if not halves else None,
                                       found if codim2 else None, kind, W_range)
        halves.append(pts)
        reasons.append(reason)
        if not st.success and status.success:
            status = st
        if closed:
            break
    points, start = _join(halves)
    return BoundaryCurve(kind, cond.detail, tuple(points), float(p_scale),
                         tuple(c2.deduplicate(found)), closed, tuple(reasons), start, status)


def _stability(stability, family=None):
    """The stability function of ``True``: the family's own (``family.stability``: a
    shooting family's exact multipliers) or the exact Floquet multipliers of an HB solution."""
    if stability is True:
        own = getattr(family, "stability", None)
        if own is not None:
            return own
        from geardyn.stability.floquet import floquet

        return floquet
    return stability or None


def start_point(cont: Continuation, Y0: np.ndarray, lam0: float, where: str = ""
                ) -> BranchPoint:
    """The first point: ``Y0`` corrected at fixed ``lam0``, with the tangent the null vector
    of ``[dG/dY, dG/dlam]`` (well defined at a turning point in ``lam`` too, where the
    driver's own start, which fixes the sense of ``lam``, is not)."""
    y0 = np.concatenate([np.asarray(Y0, dtype=float), [float(lam0)]])
    y, it, ok, _ = cont.correct(y0, np.zeros_like(y0), fixed_lam=True)
    if not ok:
        raise ConvergenceError("the continuation could not converge at its start point",
                               residual=float(cont.last_residual), iterations=it, where=where)
    res = cont.last_residual
    G, J, Jl = cont.problem.evaluate(y[:-1], y[-1])  # dense, also for a structured solver
    t = np.linalg.svd(np.column_stack([J, Jl]))[2][-1]
    t = t / np.sqrt(cont._dot(t, t))
    if t[-1] < 0 or (t[-1] == 0 and t[np.argmax(np.abs(t))] < 0):
        t = -t
    return cont._make_point(y, t, it, 0.0, res)


def _restored(prob, first: BranchPoint, direction: int, opts: ContinuationOptions,
              stability, n_dof: int) -> Continuation:
    """A driver that leaves ``first`` along ``direction`` times its tangent."""
    cont = Continuation(prob, first.A, first.lam, opts, stability=stability, n_dof=n_dof)
    p = BranchPoint(0, first.lam, first.A, direction * first.tangent, first.iterations, 0.0,
                    first.solution, first.stability)
    cont.restore([p], [], opts.ds)
    return cont


def _join(halves: list[list[BranchPoint]]) -> tuple[list[BranchPoint], int]:
    """The two halves (each from the start point) as one curve, re-indexed; and the index
    of the start point."""
    rest = halves[1][1:] if len(halves) > 1 else []
    points = list(reversed(rest)) + halves[0]
    return [BranchPoint(i, q.lam, q.A, q.tangent, q.iterations, q.ds, q.solution,
                        q.stability) for i, q in enumerate(points)], len(rest)


def _snapshot(cond: Condition) -> dict:
    return {k: (v.copy() if isinstance(v, np.ndarray) else v) for k, v in vars(cond).items()}


def _restore(cond: Condition, state: dict) -> None:
    for k, v in state.items():
        setattr(cond, k, v.copy() if isinstance(v, np.ndarray) else v)


#: corners (where a curve's tangent jumps: a fold or grazing of the contact pattern, where
#: the residual is not twice differentiable) a way may pass before it stops
MAX_CORNERS = 30
#: steps below this arclength, this many in a row, mean the driver is creeping up to a
#: corner (each longer step bends too much and is refused): pass it instead
CORNER_DS, CORNER_STEPS = 1e-6, 6


def _run(cont: Continuation, prob: BoundaryProblem, first: BranchPoint, on_point, found,
         kind: str, W_range: tuple[float, float] | None = None):
    """Iterate one way from ``first``: borders follow the curve, codimension-2 points are
    scanned between consecutive points, corners are passed (:func:`hop`), and the run stops
    when the curve closes on itself (or, for Neimark-Sacker, where it ends)."""
    # the start as the driver leaves it: its tangent points this way (the tests that use the
    # tangent, turning points, compare it with the next point's)
    first = cont.points[0] if cont.points else first
    points: list[BranchPoint] = [first]
    far = 0.0
    corners = 0
    budget = cont.options.max_points
    while True:
        creeping = 0
        try:
            for q in cont:
                prob.condition.accept(prob.info(q.A, q.lam))
                if found is not None:
                    found += c2.scan(cont, prob, points[-1], q, kind)
                d = distance(cont, q, first)
                far = max(far, d)
                ended = c2.ends_curve(kind, points[-1], q)
                points.append(q)
                if on_point is not None:
                    on_point(q)
                if closes(cont, points[:-1], q, far, d):
                    return points, "closed on itself", True, Status.SUCCESS
                if W_range is not None and not min(W_range) <= q.A[-1] <= max(W_range):
                    return (points, f"left the frequency window W in [{min(W_range):.6g}, "
                            f"{max(W_range):.6g}] at W = {q.A[-1]:.6g}", False,
                            Status.SUCCESS)
                if ended:
                    return points, ("the Neimark-Sacker pair turned real (a strong "
                                    "resonance): beyond it the curve is a neutral saddle"
                                    ), False, Status.SUCCESS
                creeping = creeping + 1 if q.ds < CORNER_DS else 0
                if creeping >= CORNER_STEPS:
                    break
        except ConvergenceError as exc:
            return points, f"corrector failed ({exc})", False, Status.FAILED
        left = budget - len(points)
        if cont.status is not Status.STEP_TOO_SMALL and creeping < CORNER_STEPS:
            break
        q = hop(cont, points[-1]) if corners < MAX_CORNERS and left >= 2 else None
        if q is None:
            reason = (cont.stop_reason if cont.status is Status.STEP_TOO_SMALL
                      else f"stuck at a corner at lam = {points[-1].lam:.8g}")
            note = f" (after {corners} corner(s))" if corners else ""
            return points, reason + note, False, Status.STEP_TOO_SMALL
        corners += 1
        prob.condition.accept(prob.info(q.A, q.lam))
        if found is not None:
            found += c2.scan(cont, prob, points[-1], q, kind)
        points.append(q)
        if on_point is not None:
            on_point(q)
        opts = ContinuationOptions(**{**cont.options.__dict__, "max_points": left})
        cont = _restored(prob, q, 1, opts, cont.stability, int(round(1 / cont.wA)))
    note = f" (after {corners} corner(s))" if corners else ""
    return points, cont.stop_reason + note, False, cont.status


def hop(cont: Continuation, last: BranchPoint) -> BranchPoint | None:
    """Pass a corner of the curve: where the step size collapsed because the tangent jumps
    (a kink of the residual's derivative: a contact interval appearing at grazing), correct
    from a step of growing length along the last tangent, keep the first point that lies
    beyond it, and give it the null vector of ``[dG/dY, dG/dlam]`` there as tangent, oriented
    along the chord. ``None`` if no length works."""
    y = np.concatenate([last.A, [last.lam]])
    for delta in (1e-4, 1e-3, 1e-2, 3e-2):
        yc, it, ok, _ = cont.correct(y + delta * last.tangent, last.tangent)
        if not ok:
            continue
        chord = yc - y
        if np.sqrt(cont._dot(chord, chord)) < 0.25 * delta:
            continue
        G, J, Jl = cont.problem.evaluate(yc[:-1], yc[-1])
        if not np.all(np.isfinite(J)):
            continue
        t = np.linalg.svd(np.column_stack([J, Jl]))[2][-1]
        t = t / np.sqrt(cont._dot(t, t))
        if cont._dot(t, chord) < 0:
            t = -t
        return cont._make_point(yc, t, it, delta, cont.last_residual)
    return None


def trace_isola(
    family,
    A0: np.ndarray,
    W0: float,
    p: float,
    W_range: tuple[float, float],
    *,
    options: Any = None,
    stability: Callable | bool | None = True,
    max_points: int = 2000,
) -> Any:
    """The branch at the fixed parameter value ``p`` through ``(A0, W0)`` (e.g. a point of a
    fold curve, where it is a fold of that branch): frequency continuation both ways over
    ``W_range``, stopped when it closes on itself. Returns a
    :class:`~geardyn.continuation.frc.Branch` whose ``meta["closed"]`` says whether the
    branch is a closed curve (an isola, when no branch from the ends of the range meets it)
    and ``meta["start"]`` the index of the start point; its special points (folds,
    stability changes, grazing) are located as on any branch."""
    from geardyn.continuation.frc import Branch, default_options

    lo, hi = sorted(float(v) for v in W_range)
    prob = family.problem(p)
    stab = _stability(stability, family)
    opts = options or default_options(lo, hi, max_points=max_points)
    first = start_point(Continuation(prob, A0, W0, opts, stability=stab, n_dof=family.n_dof),
                        np.asarray(A0, dtype=float).ravel(), W0, where=f"isola at p={p:.6g}")
    halves, reasons, specials, closed = [], [], [], False
    status = Status.SUCCESS
    for direction in (1, -1):
        cont = _restored(prob, first, direction, opts, stab, family.n_dof)
        pts, far = [first], 0.0
        for q in cont:
            d = distance(cont, q, first)
            far = max(far, d)
            pts.append(q)
            if closes(cont, pts[:-1], q, far, d):
                closed = True
                break
        halves.append(pts)
        specials += list(cont.special_points)
        reasons.append("closed on itself" if closed else cont.stop_reason)
        if not cont.status.success:
            status = cont.status
        if closed:
            break
    points, start = _join(halves)
    return Branch(tuple(points), tuple(specials), "; ".join(reasons), "omega",
                  meta={"closed": closed, "start": start, "p": p}, status=status)


def onto_boundary(family, kind: str, A: np.ndarray, W: float, p: float, detail: str = "",
                  p_scale: float = 1.0) -> BranchPoint | None:
    """The point of the boundary ``kind`` at the parameter value ``p`` nearest ``(A, W)``
    (Newton on ``[R; g] = 0`` at fixed ``p``), or ``None`` when it does not converge: where a
    special point of a branch (a period doubling located by the multipliers, say) sits on
    the boundary's own condition."""
    prob = BoundaryProblem(family, condition(kind, detail), p_scale)
    lam = p / p_scale
    Y = np.concatenate([np.asarray(A, dtype=float).ravel(), [float(W)]])
    try:
        prob.initialize(Y, lam)
    except (ConfigError, np.linalg.LinAlgError):
        return None
    opts = ContinuationOptions(lam_min=lam - 1.0, lam_max=lam + 1.0, tol=1e-10,
                               locate_events=False)
    cont = Continuation(prob, Y, lam, opts, stability=None, n_dof=family.n_dof)
    y, it, ok, _ = cont.correct(np.concatenate([Y, [lam]]), np.zeros(Y.size + 1),
                                fixed_lam=True)
    if not ok:
        return None
    return cont._make_point(y, np.zeros_like(y), it, 0.0, cont.last_residual)


def crossings(family, curve: BoundaryCurve, p: float) -> list[BranchPoint]:
    """The points of ``curve`` at the parameter value ``p``: every pair of consecutive
    points that brackets ``p``, interpolated and corrected at fixed ``p`` on the boundary
    (so the values carry the corrector's tolerance, not the interpolation's error)."""
    prob = BoundaryProblem(family, condition(curve.kind, curve.detail), curve.p_scale)
    lam = p / curve.p_scale
    pts = curve.points
    out = []
    for k, (a, b) in enumerate(zip(pts[:-1], pts[1:], strict=True)):
        last = k == len(pts) - 2
        # half-open brackets [a, b): a point exactly at lam is counted once
        if not (a.lam == lam or (a.lam - lam) * (b.lam - lam) < 0 or (last and b.lam == lam)):
            continue
        f = (lam - a.lam) / (b.lam - a.lam)
        Y = a.A + f * (b.A - a.A)
        prob.initialize(Y, lam)
        opts = ContinuationOptions(lam_min=lam - 1.0, lam_max=lam + 1.0, tol=1e-10,
                                   locate_events=False)
        cont = Continuation(prob, Y, lam, opts, stability=None, n_dof=family.n_dof)
        y, it, ok, _ = cont.correct(np.concatenate([Y, [lam]]), np.zeros(Y.size + 1),
                                    fixed_lam=True)
        if ok:
            out.append(cont._make_point(y, np.zeros_like(y), it, 0.0, cont.last_residual))
    return out


__all__ = ["boundary_options", "continue_boundary", "crossings", "onto_boundary", "start_point",
           "trace_isola"]
