"""Pseudo-arclength continuation of periodic solutions (the seed traces its curves point by
point; we follow them through every turning point).

``Continuation`` is an iterator over :class:`BranchPoint`: tangent predictor, the
pseudo-arclength closing equation (seed Eq. 18 with ``dW`` free and one more equation),
step size tied to the corrector's iteration count, halving on failure down to ``ds_min``
and then a clean stop that keeps the finished branch and says where and why. Events
(folds, stability changes, grazing) are detected between consecutive points and located by
a secant search on the arclength (:mod:`geardyn.continuation.events`).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator

import numpy as np

from geardyn.continuation import events
from geardyn.continuation.types import BranchPoint, ContinuationOptions, SpecialPoint
from geardyn.errors import ConvergenceError, GeardynError
from geardyn.harmonic import kernels
from geardyn.harmonic.solution import PeriodicSolution
from geardyn.status import Status

#: a preconditioned (GMRES) structured solve needing more Krylov iterations than this moves
#: the reference factorisation to the current step's start point (a refresh costs about as
#: much as 20-30 iterations with hundreds of harmonics)
REFRESH_ITERATIONS = 8


class Continuation:
    """Iterator over the points of one branch; ``stop_reason`` and ``special_points`` are
    filled as it runs.

    ``problem`` has ``evaluate(A, lam) -> (R, dR/dA, dR/dlam)``, ``scale(A, lam)`` and
    ``solution(A, lam, **diag)``. ``stability(solution)`` (optional) returns an object with
    ``multipliers`` (complex array).
    """

    def __init__(self, problem, A0: np.ndarray, lam0: float, options: ContinuationOptions,
                 stability: Callable[[PeriodicSolution], object] | None = None,
                 n_dof: int = 1) -> None:
        self.problem = problem
        self.options = options
        self.stability = stability
        self.wA = 1.0 / max(1, n_dof)
        self.A0 = np.asarray(A0, dtype=float).ravel()
        self.lam0 = float(lam0)
        self.points: list[BranchPoint] = []
        self.special_points: list[SpecialPoint] = []
        self.stop_reason = "not started"
        #: why the branch ended (:mod:`geardyn.status`); ``stop_reason`` says it in words
        self.status = Status.SUCCESS
        self.last_residual = float("nan")
        self._kernels = None  # the module of the dense bordered solves, set on first use
        #: arclength of the next step (set before every point is yielded: with the points and
        #: the special points it is the whole state a resumed run needs)
        self.next_ds = options.ds
        self._restored: str | None = None
        #: index of the branch point whose bordered capacitance LU preconditions the
        #: structured (Woodbury) solves of the current steps: part of the saved state, so a
        #: resumed run solves with the very same preconditioner (``None``: the next step's
        #: start point)
        self.reference_index: int | None = None
        self._reference: tuple | None = None  # (index, LU factors or None)
        self._anchor: BranchPoint | None = None  # start point of the current step

    def restore(self, points: list[BranchPoint], special_points: list[SpecialPoint],
                next_ds: float, stop_reason: str | None = None,
                reference_index: int | None = None) -> None:
        """Continue from saved state instead of starting: ``points`` (the last one is the
        point the next step leaves from; it needs its solution and stability), the special
        points found so far and the step ``next_ds``. With ``stop_reason`` the branch is
        finished and the iterator yields nothing more. The points are not yielded again."""
        if not points:
            raise ValueError("restore: needs at least one point")
        self.points = list(points)
        self.special_points = list(special_points)
        self.next_ds = float(next_ds)
        self._restored = stop_reason or ""
        self.reference_index = reference_index
        self._reference = None

    # -- linear algebra of the augmented system -----------------------------------------------
    def _dot(self, y1: np.ndarray, y2: np.ndarray) -> float:
        return float(self.wA * (y1[:-1] @ y2[:-1]) + y1[-1] * y2[-1])

    def _linearize(self, A: np.ndarray, lam: float) -> tuple:
        """``(R, dR/dA, dR/dlam)``; ``dR/dA`` is a dense array or, where the problem offers
        ``linearize``, possibly a structured Jacobian with ``solve`` and ``solve_bordered``."""
        lin = getattr(self.problem, "linearize", None)
        return lin(A, lam) if lin is not None else self.problem.evaluate(A, lam)

    def _bordered(self, JA, Jl: np.ndarray, row: np.ndarray, corner: float,
                  rhs: np.ndarray) -> np.ndarray:
        """Solve ``[[JA, Jl], [row, corner]] y = rhs`` (the pseudo-arclength system)."""
        if not isinstance(JA, np.ndarray):
            return self._structured_bordered(JA, Jl, row, corner, rhs)
        if self._kernels is None:  # chosen once: the kernels of the problem's basis
            basis = getattr(self.problem, "basis", None)
            if basis is None:  # not harmonic balance (shooting): a small dense solve
                from geardyn.harmonic import _kernels_np

                self._kernels = _kernels_np
            else:
                self._kernels = kernels.select(basis.n_harmonics)
        args = [np.ascontiguousarray(a, dtype=float) for a in (JA, Jl, row)]
        try:
            return self._kernels.bordered_solve(*args, float(corner),
                                                np.ascontiguousarray(rhs, dtype=float))
        except np.linalg.LinAlgError:
            from geardyn.harmonic._kernels_np import bordered_matrix

            return np.linalg.lstsq(bordered_matrix(JA, Jl, row, corner), rhs, rcond=None)[0]

    def _structured_bordered(self, JA, Jl, row, corner, rhs) -> np.ndarray:
        """Bordered solve with a structured Jacobian: GMRES preconditioned by the reference
        point's factorisation when there is one (refreshed at the step's start point when
        it no longer converges), else (or when that fails too) the direct solve."""
        if getattr(JA, "prefers_preconditioning", False) and self._anchored():
            for refresh in (False, True):
                if refresh:
                    if self.reference_index == self._anchor.index:
                        break
                    self.reference_index = self._anchor.index
                factor = self._reference_factor()
                if factor is None:
                    break
                info: dict = {}
                x = JA.solve_bordered(Jl, row, corner, rhs, factor=factor, info=info)
                if x is not None:
                    if info.get("iterations", 0) > REFRESH_ITERATIONS:
                        # the reference has drifted: the next solves use this step's start
                        self.reference_index = self._anchor.index
                    return x
        return JA.solve_bordered(Jl, row, corner, rhs)

    def _anchored(self) -> bool:
        a = self._anchor
        return (a is not None and 0 <= a.index < len(self.points)
                and self.points[a.index] is a)

    def _reference_factor(self):
        """LU factors of the bordered capacitance at the reference point (built from that
        point alone: its coefficients, parameter and tangent), ``None`` if singular."""
        if self.reference_index is None or not 0 <= self.reference_index < len(self.points):
            self.reference_index = self._anchor.index
        idx = self.reference_index
        if self._reference is None or self._reference[0] != idx:
            r = self.points[idx]
            _, JA, Jl = self._linearize(r.A, r.lam)
            factor = (JA.bordered_factor(Jl, self.wA * r.tangent[:-1], float(r.tangent[-1]))
                      if hasattr(JA, "bordered_factor") else None)
            self._reference = (idx, factor)
        return self._reference[1]

    def _tangent(self, JA, Jl: np.ndarray, t_prev: np.ndarray) -> np.ndarray:
        n = Jl.shape[0]
        rhs = np.zeros(n + 1)
        rhs[n] = 1.0
        t = self._bordered(JA, Jl, self.wA * t_prev[:-1], t_prev[-1], rhs)
        t /= np.sqrt(self._dot(t, t))
        if self._dot(t, t_prev) < 0:
            t = -t
        return t

    def correct(self, y_pred: np.ndarray, t: np.ndarray, fixed_lam: bool = False,
                strict: bool = False) -> tuple[np.ndarray, int, bool, tuple]:
        """Newton on ``[R(A, lam); <t, y - y_pred>] = 0`` (or ``lam`` fixed).

        Returns ``y``, the iterations, success and ``(R, dR/dA, dR/dlam)`` at ``y``;
        ``last_residual`` keeps the relative residual of that last evaluation. A trial the
        problem cannot evaluate (outside its domain) is a failure, unless ``strict`` (the
        start point: its error is the user's to see) or it is the very first evaluation.
        """
        y = y_pred.copy()
        tol = self.options.tol
        last = None
        row = self.wA * t[:-1]
        for it in range(self.options.max_corrector + 1):
            try:
                R, JA, Jl = self._linearize(y[:-1], y[-1])
            except _TRIAL_FAILURES:
                if strict and it == 0:
                    raise
                # a diverging trial left the problem's domain (a shooting problem at W <= 0,
                # a blow-up of the flow): a failed corrector, the step is retried shorter
                self.last_residual = float("inf")
                return y, it, False, (None, None, None)
            scale = self.problem.scale(y[:-1], y[-1])
            norm = float(np.maximum.reduce(np.abs(R), axis=None)) / scale
            self.last_residual = norm
            if not np.isfinite(norm):
                return y, it, False, (R, JA, Jl)
            if norm <= tol:
                return y, it, True, (R, JA, Jl)
            if it == self.options.max_corrector or (last is not None and norm > 1e3 * last):
                break
            last = norm if last is None else min(last, norm)
            if fixed_lam:
                dA = JA.solve(-R) if not isinstance(JA, np.ndarray) else _solve(JA, -R)
                y[:-1] += dA
                continue
            rhs = np.empty(R.size + 1)
            np.negative(R, out=rhs[:-1])
            rhs[-1] = -self._dot(t, y - y_pred)
            y = y + self._bordered(JA, Jl, row, t[-1], rhs)
        return y, self.options.max_corrector, False, (R, JA, Jl)

    # -- points -----------------------------------------------------------------------------
    def _make_point(self, y: np.ndarray, t: np.ndarray, iterations: int, ds: float,
                    residual: float | None = None, stability: bool = True) -> BranchPoint:
        """The branch point at the converged ``y``; ``residual`` is the corrector's last
        relative residual at ``y`` (re-evaluated when not given). Without ``stability`` the
        point has none yet (:meth:`with_stability` adds it once the point is kept)."""
        if residual is None:
            R, _, _ = self.problem.evaluate(y[:-1], y[-1])
            residual = float(np.max(np.abs(R)) / self.problem.scale(y[:-1], y[-1]))
        sol = self.problem.solution(y[:-1], y[-1], converged=True, iterations=iterations,
                                    residual=residual)
        stab = self.stability(sol) if stability and self.stability is not None else None
        return BranchPoint(len(self.points), float(y[-1]), y[:-1].copy(), t.copy(),
                           iterations, ds, sol, stab)

    def with_stability(self, q: BranchPoint) -> BranchPoint:
        """``q`` with its stability (computed here when a step left it out)."""
        if q.stability is not None or self.stability is None:
            return q
        return BranchPoint(q.index, q.lam, q.A, q.tangent, q.iterations, q.ds, q.solution,
                           self.stability(q.solution))

    def step_from(self, p: BranchPoint, ds: float, stability: bool = True
                  ) -> tuple[BranchPoint | None, int]:
        """Predictor-corrector step of arclength ``ds`` from ``p`` (no acceptance tests);
        without ``stability`` the point's stability is left out (:meth:`with_stability`):
        a step that may still be refused does not pay for it."""
        self._anchor = p
        y0 = np.concatenate([p.A, [p.lam]])
        y_pred = self._predict(p, y0, ds)
        y, it, ok, (R, JA, Jl) = self.correct(y_pred, p.tangent)
        if not ok:
            return None, it
        d = y - y_pred
        if self._dot(d, d) > (MAX_CORRECTION * ds) ** 2:
            # the corrector ran off to another strand of the curve that crosses the
            # predictor's hyperplane (on a smooth curve that turns by at most max_angle in a
            # step it moves about max_angle / 2 * ds): refused, the step is retried shorter
            return None, it
        res = self.last_residual
        t = self._tangent(JA, Jl, p.tangent)
        return self._make_point(y, t, it, ds, res, stability), it

    def _predict(self, p: BranchPoint, y0: np.ndarray, ds: float) -> np.ndarray:
        """The predictor of a step ``ds`` from ``p`` (at ``y0``): the cubic Hermite
        extrapolation of the last step of the branch (the points and unit tangents at its
        ends, parametrised by the chord length), else the tangent ``y0 + ds t``.

        The tangent predictor is off the curve by ``kappa ds^2 / 2``; the cubic by
        ``O(ds^4)``, which leaves the corrector one Newton step on most steps of a smooth
        branch instead of two (the corrector's equations, the tolerance and so the
        converged points' accuracy are the same either way). It stays the tangent when
        the step before turned by more than ``max_angle / 2`` (a kink, such as a grazing,
        or a point just after one: the cubic would extrapolate across it) or when the
        cubic departs from the tangent line by more than ``max_angle / 4 * ds``."""
        y_lin = y0 + ds * p.tangent
        i = p.index
        if i < 1 or i >= len(self.points) or self.points[i] is not p:
            return y_lin  # the branch's first point, or a trial point off the list
        prev = self.points[i - 1]
        if self._dot(p.tangent, prev.tangent) < np.cos(0.5 * self.options.max_angle):
            return y_lin
        y1 = np.concatenate([prev.A, [prev.lam]])
        d = y0 - y1
        h = np.sqrt(self._dot(d, d))
        if not h > 0.0:
            return y_lin
        # Hermite basis on [prev, p] = [0, 1], evaluated past p at 1 + ds / h
        x = 1.0 + ds / h
        x2 = x * x
        x3 = x2 * x
        y = ((2.0 * x3 - 3.0 * x2 + 1.0) * y1 + ((x3 - 2.0 * x2 + x) * h) * prev.tangent
             + (3.0 * x2 - 2.0 * x3) * y0 + ((x3 - x2) * h) * p.tangent)
        dev = y - y_lin
        if self._dot(dev, dev) > (0.25 * self.options.max_angle * ds) ** 2:
            return y_lin
        return y

    def start(self) -> BranchPoint:
        """Solve at fixed ``lam0`` from ``A0`` and build the initial tangent."""
        y = np.concatenate([self.A0, [self.lam0]])
        y, it, ok, (R, JA, Jl) = self.correct(y, np.zeros_like(y), fixed_lam=True,
                                              strict=True)
        if not ok:
            raise ConvergenceError(
                "continuation could not converge at its start point",
                residual=self.last_residual, iterations=it, where=f"lam={self.lam0:.6g}")
        res = self.last_residual
        guess = np.zeros_like(y)
        guess[-1] = float(self.options.direction)
        t = self._tangent(JA, Jl, guess)
        if t[-1] * self.options.direction < 0:
            t = -t
        return self._make_point(y, t, it, 0.0, res)

    def __iter__(self) -> Iterator[BranchPoint]:
        opt = self.options
        if self._restored is None:
            p = self.start()
            self.points.append(p)
            self.stop_reason = "running"
            self.next_ds = opt.ds
            yield p
        else:
            if self._restored:
                self.stop_reason = self._restored
                self.status = status_of(self._restored)
                return
            p = self.points[-1]
            self.stop_reason = "running"
        ds = self.next_ds
        while True:
            if len(self.points) >= opt.max_points:
                self.stop_reason = (f"max_points ({opt.max_points}) reached at lam = "
                                    f"{p.lam:.8g}; raise max_points (--max-points) to go on")
                self.status = Status.MAX_POINTS
                return
            q, it = self.step_from(p, ds, stability=False)
            if q is not None and (self._dot(q.tangent, p.tangent) < np.cos(opt.max_angle)
                                  or not self._forward(p, q)):
                q = None  # curve bends too much within one step: refine
            if q is None:
                ds *= 0.5
                if ds < opt.ds_min:
                    self.stop_reason = (
                        f"step size fell below ds_min={opt.ds_min:g} at lam={p.lam:.8g} "
                        f"(corrector failed {it} iterations in, residual "
                        f"{self.last_residual:.2e}); try more harmonics, the other dead-zone "
                        f"method, or a smaller ds_min")
                    self.status = Status.STEP_TOO_SMALL
                    return
                continue
            if not opt.lam_min <= q.lam <= opt.lam_max:
                bound = opt.lam_max if q.lam > opt.lam_max else opt.lam_min
                last = self._point_on_bound(p, q, bound)
                q = last if last is not None else self.with_stability(q)
                if opt.locate_events:
                    self.special_points += events.detect(self, p, q)
                self.points.append(q)
                self.stop_reason = f"reached lam = {bound:.8g}"
                yield q
                return
            q = self.with_stability(q)  # the step is kept
            if opt.locate_events:
                self.special_points += events.detect(self, p, q)
            q = BranchPoint(len(self.points), q.lam, q.A, q.tangent, q.iterations, q.ds,
                            q.solution, q.stability)
            self.points.append(q)
            grow = np.sqrt(opt.target_iterations / max(it, 1))
            ds = float(np.clip(ds * np.clip(grow, 0.5, 2.0), opt.ds_min, opt.ds_max))
            self.next_ds = ds
            yield q
            p = q

    def _forward(self, p: BranchPoint, q: BranchPoint) -> bool:
        """Whether the step ``p -> q`` runs forward along both tangents. The new tangent is
        oriented by ``<t_p, t_q> > 0``; where a step jumps a fold much sharper than itself
        (the curve turns by nearly 180 degrees within it) that rule flips the orientation and
        the branch would run back on itself: the secant then points against ``t_q``."""
        sec = np.concatenate([q.A - p.A, [q.lam - p.lam]])
        return self._dot(sec, p.tangent) > 0 and self._dot(sec, q.tangent) > 0

    def _point_on_bound(self, p: BranchPoint, q: BranchPoint, bound: float
                        ) -> BranchPoint | None:
        """The branch point with ``lam == bound``, by a fixed-``lam`` corrector."""
        f = (bound - p.lam) / (q.lam - p.lam)
        A = p.A + f * (q.A - p.A)
        y, it, ok, (R, JA, Jl) = self.correct(np.concatenate([A, [bound]]), q.tangent,
                                              fixed_lam=True)
        if not ok:
            return None
        res = self.last_residual
        t = self._tangent(JA, Jl, q.tangent)
        return self._make_point(y, t, it, q.ds, res)

    def run(self) -> list[BranchPoint]:
        """Exhaust the iterator and return the points."""
        for _ in self:
            pass
        return self.points


#: largest corrector displacement from the predictor, in step lengths
MAX_CORRECTION = 0.5

#: what a problem's evaluation may raise at a corrector trial that went astray
_TRIAL_FAILURES = (GeardynError, ArithmeticError, np.linalg.LinAlgError)


def status_of(stop_reason: str) -> Status:
    """The :class:`~geardyn.status.Status` of a branch that stopped for ``stop_reason`` (the
    driver's words, as a journal keeps them)."""
    if stop_reason.startswith("max_points"):
        return Status.MAX_POINTS
    if stop_reason.startswith("step size fell below"):
        return Status.STEP_TOO_SMALL
    if stop_reason.startswith("interrupted"):
        return Status.INTERRUPTED
    return Status.SUCCESS


def _solve(Z: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    try:
        return np.linalg.solve(Z, rhs)
    except np.linalg.LinAlgError:
        return np.linalg.lstsq(Z, rhs, rcond=None)[0]
