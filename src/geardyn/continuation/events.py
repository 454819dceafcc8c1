"""Detection and location of special points between two consecutive branch points.

Each event has a test function that changes sign across it: the ``lam`` component of the
tangent for a fold, ``|mu| - 1`` of the critical Floquet multiplier for period-doubling
(real, negative) and Neimark-Sacker (complex pair) points, and the distance of an extreme
of ``u`` from a flank (``u_max - b``, ...) for grazing. It is located by a bracketing
secant search (Dekker's scheme) on the arclength from the earlier point, each trial a full
corrector solve; if the search fails the event is kept as *bracketed*.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from geardyn.continuation.types import BranchPoint, SpecialPoint


def _memo(name: str, fn: Callable[[BranchPoint], float]) -> Callable[[BranchPoint], float]:
    """``fn`` evaluated once per point (consecutive pairs share their points; the value is
    kept with the point's solution, checked against the stability object it came from)."""

    def test(p: BranchPoint) -> float:
        memo = getattr(p.solution, "_memo", None)
        if memo is None:
            return fn(p)
        key = ("event-test", name)
        hit = memo.get(key)
        if hit is not None and hit[0] is p.stability:
            return hit[1]
        value = fn(p)
        memo[key] = (p.stability, value)
        return value

    test.__doc__ = fn.__doc__
    return test


def _pd_test(p: BranchPoint) -> float:
    """``det(Phi + I) = prod(1 + mu)``: continuous, changes sign when a real multiplier
    crosses -1 (complex pairs contribute ``|1 + mu|^2 > 0``)."""
    mu = np.asarray(p.stability.multipliers)
    return float(np.real(np.prod(1.0 + mu)))


def _bp_test(p: BranchPoint) -> float:
    """``det(Phi - I) = prod(mu - 1)``: changes sign when a real multiplier crosses +1."""
    mu = np.asarray(p.stability.multipliers)
    return float(np.real(np.prod(mu - 1.0)))


def _ns_test(p: BranchPoint) -> float:
    mu = np.asarray(p.stability.multipliers)
    cplx = mu[np.abs(mu.imag) > 1e-9 * np.maximum(1, np.abs(mu))]
    return float(np.max(np.abs(cplx)) - 1.0) if cplx.size else -1.0


_pd_test = _memo("pd", _pd_test)
_bp_test = _memo("bp", _bp_test)
_ns_test = _memo("ns", _ns_test)


def _fold_test(p: BranchPoint) -> float:
    return float(p.tangent[-1])


_fold_test.needs_stability = False


def _grazing_tests(p: BranchPoint) -> dict[str, float]:
    out = {}
    sol = p.solution
    for i, e in enumerate(sol.system.backlash):
        if e.half_gap == 0.0:
            continue
        lo, hi = sol.extremes(i, "u")
        b = e.half_gap
        out[f"e{i + 1}:u_max-b"] = hi - b
        out[f"e{i + 1}:u_min-b"] = lo - b
        out[f"e{i + 1}:u_max+b"] = hi + b
        out[f"e{i + 1}:u_min+b"] = lo + b
    return out


def locate(cont, p: BranchPoint, q: BranchPoint,
           test: Callable[[BranchPoint], float], max_iter: int = 20
           ) -> tuple[BranchPoint | None, bool]:
    """Root of ``test`` on the arclength ``s in (0, q.ds)`` from ``p`` (Dekker's scheme).

    Each trial is the secant through the two latest trials when it falls inside the
    bracket, else the Illinois-scaled regula falsi of the bracket, else its midpoint; after
    three trials on one side the next is a midpoint. The secant matters at grazing, where
    the test's slope differs on the two sides of the root: it extrapolates along the
    smooth side instead of alternating between the sides. Located means the test function
    has fallen to ``1e-8`` of its values at the ends (a bracket shrinking onto a jump of
    the test function is not a root).
    """
    needs_stability = getattr(test, "needs_stability", True)
    a, fa = 0.0, test(p)
    b, fb = q.ds, test(q)
    ftol = 1e-8 * max(abs(fa), abs(fb))
    if not (np.isfinite(fa) and np.isfinite(fb)) or fa * fb > 0 or b <= 0:
        return None, False
    best = None
    s_prev, f_prev, s_last, f_last = a, fa, b, fb  # the two latest trials
    wa, wb = fa, fb  # bracket values, scaled down at an end kept in place (Illinois)
    same_side = 0
    for _ in range(max_iter):
        lo, hi = min(a, b), max(a, b)
        s = s_last - f_last * (s_last - s_prev) / (f_last - f_prev) \
            if f_last != f_prev else np.nan
        if same_side >= 3 or not lo < s < hi:
            s = b - wb * (b - a) / (wb - wa) if wb != wa else 0.5 * (a + b)
            if same_side >= 3 or not lo < s < hi:
                s = 0.5 * (a + b)
        r, _ = cont.step_from(p, s, stability=needs_stability)
        if r is None:
            return _stable(cont, best), False
        fr = test(r)
        best = r
        if abs(fr) <= ftol:
            return _stable(cont, r), True
        s_prev, f_prev, s_last, f_last = s_last, f_last, s, fr
        if fr * fb < 0:  # the root lies between s and b: a moves
            a, fa, wa = b, fb, wb
            b, fb, wb = s, fr, fr
            same_side = 0
        else:  # b moves, a stays: scale its value
            b, fb, wb = s, fr, fr
            wa *= 0.5
            same_side += 1
        if abs(b - a) <= 1e-13 * q.ds:
            break
    return _stable(cont, best), bool(best is not None and abs(test(best)) <= 1e3 * ftol)


def _stable(cont, r: BranchPoint | None) -> BranchPoint | None:
    return None if r is None else cont.with_stability(r)


def _record(cont, kind: str, p: BranchPoint, q: BranchPoint,
            test: Callable[[BranchPoint], float], detail: str = "") -> SpecialPoint:
    r, ok = locate(cont, p, q, test) if cont.options.locate_events else (None, False)
    if r is None:
        fa, fb = test(p), test(q)
        f = fa / (fa - fb) if fa != fb else 0.5
        lam = p.lam + f * (q.lam - p.lam)
        src, ok = (p if abs(fa) <= abs(fb) else q), False
    else:
        lam, src = r.lam, r
    mult = list(np.asarray(src.stability.multipliers)) if src.stability is not None else []
    return SpecialPoint(kind=kind, lam=float(lam), omega=float(cont.problem.omega(lam)),
                        located=bool(ok), index=q.index if q.index else len(cont.points),
                        amplitude=float(src.solution.amplitude()), multipliers=mult,
                        detail=detail, solution=src.solution, source_lam=float(src.lam),
                        source_A=src.A)


def detect(cont, p: BranchPoint, q: BranchPoint) -> list[SpecialPoint]:
    """All special points between ``p`` and ``q``, located where possible."""
    found: list[SpecialPoint] = []
    if _fold_test(p) * _fold_test(q) < 0:
        found.append(_record(cont, "fold", p, q, _fold_test))
    if p.stability is not None and q.stability is not None:
        if _pd_test(p) * _pd_test(q) < 0:
            found.append(_record(cont, "period_doubling", p, q, _pd_test))
        if _ns_test(p) * _ns_test(q) < 0:
            found.append(_record(cont, "neimark_sacker", p, q, _ns_test))
        if _bp_test(p) * _bp_test(q) < 0 and not any(f.kind == "fold" for f in found):
            # a real multiplier through +1 without a fold: a branch point
            found.append(_record(cont, "branch_point", p, q, _bp_test))
    gp, gq = _grazing_tests(p), _grazing_tests(q)
    for key, val in gp.items():
        if key in gq and val * gq[key] < 0:

            def graze(r: BranchPoint, key=key) -> float:
                return _grazing_tests(r)[key]

            graze.needs_stability = False

            found.append(_record(cont, "grazing", p, q, graze, detail=key))
    return found
