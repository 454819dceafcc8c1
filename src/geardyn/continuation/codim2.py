"""Codimension-2 points on boundary curves, and the isolas a fold curve reveals.

Along a boundary curve (:mod:`geardyn.continuation.boundaries`) every point carries a set of
test functions; a sign change between consecutive points brackets a codimension-2 point,
which is then located by the bracketing secant search of
:func:`geardyn.continuation.events.locate` (each trial a full corrector solve *on the
boundary curve*); if the search fails it is kept as bracketed. The tests, all smooth and
with simple zeros:

* on a **fold** curve: the quadratic coefficient ``<w, R_AA[v, v]>`` (zero at a **cusp**:
  the two folds of a branch merge and the jump between them vanishes), ``<w, R_W>`` (zero
  where the fold curve turns in ``p``: an **isola** is born or dies, or an isola merges with
  a branch; told apart by the sign of the reduced Hessian, :func:`isola_kind`), the
  Hill-matrix test ``<w, H'(0) v>`` (a double multiplier +1: **1:1 resonance**);
* on a **period-doubling** curve: the same Hill test on the odd block (**1:2 resonance**);
* on a **Neimark-Sacker** curve: ``kappa - cos(2 pi / k)`` with ``kappa = Re mu`` of the
  critical pair (strong resonances **1:1, 1:2, 1:3, 1:4**); past 1:1 or 1:2 the pair is real
  and the curve a neutral saddle, so it ends there;
* on the other curves: the ``p``-component of the tangent (a **turning point**: two of
  their points at one ``p`` merge, e.g. a period-2 region closes);
* everywhere: the other boundaries' matrices (``sign(det M) sigma_min(M)/sigma_max(M)`` of
  ``dR/dA``, of the period-doubling matrix and, with two or more DOF, of the bialternate
  product; a bialternate zero counts only when the critical pair is complex) give
  **fold-flip**, **fold-Neimark-Sacker**, **flip-Neimark-Sacker** points, and the grazing
  tests ``u_ext -+ b`` (:mod:`geardyn.continuation.events`) give **fold-grazing**,
  **flip-grazing**, **NS-grazing** and **double grazing** points.

The tracing itself is :mod:`geardyn.continuation.twoparameter`.
"""

from __future__ import annotations

import numpy as np

from geardyn.continuation import events
from geardyn.continuation.boundaries import BoundaryProblem, Codim2Point, second_compound
from geardyn.continuation.types import BranchPoint

#: (curve kind, test) -> codimension-2 kind
NAMES = {
    ("fold", "cusp"): "cusp",
    ("fold", "isola"): "isola",
    ("fold", "bt"): "resonance_1_1",
    ("fold", "flip"): "fold_flip",
    ("fold", "ns"): "fold_neimark_sacker",
    ("period_doubling", "fold"): "fold_flip",
    ("period_doubling", "bt"): "resonance_1_2",
    ("period_doubling", "ns"): "flip_neimark_sacker",
    ("neimark_sacker", "r1"): "resonance_1_1",
    ("neimark_sacker", "r2"): "resonance_1_2",
    ("neimark_sacker", "r3"): "resonance_1_3",
    ("neimark_sacker", "r4"): "resonance_1_4",
    ("neimark_sacker", "fold"): "fold_neimark_sacker",
    ("neimark_sacker", "flip"): "flip_neimark_sacker",
    ("grazing", "fold"): "fold_grazing",
    ("grazing", "flip"): "flip_grazing",
    ("grazing", "ns"): "ns_grazing",
}
#: turning points in p of the other boundaries: two of their points at one p merge
TURNING_NAMES = {"period_doubling": "flip_turning", "neimark_sacker": "ns_turning",
                 "grazing": "grazing_turning"}
TURNING_DETAIL = {"period_doubling": "two period-doubling points merge: the period-2 region "
                                     "between them ends",
                  "neimark_sacker": "two Neimark-Sacker points merge",
                  "grazing": "two grazing points merge: the impact region between them ends"}
GRAZING_NAMES = {"fold": "fold_grazing", "period_doubling": "flip_grazing",
                 "neimark_sacker": "ns_grazing", "grazing": "double_grazing"}
#: kappa of the strong resonances 1:k (cos(2 pi / k))
RESONANCES = {"r1": 1.0, "r2": -1.0, "r3": -0.5, "r4": 0.0}


# -- test functions ----------------------------------------------------------------------------
def _det_sign(M: np.ndarray) -> float:
    return float(np.linalg.slogdet(M)[0])


def signed_smallest(M: np.ndarray) -> float:
    """``sign(det M) sigma_min / sigma_max``: continuous, zero exactly where ``M`` is
    singular, changing sign with a simple real eigenvalue through zero."""
    sign, _ = np.linalg.slogdet(M)
    s = np.linalg.svd(M, compute_uv=False)
    return float(sign * s[-1] / max(s[0], 1e-300))


def critical_pair(mu: np.ndarray) -> tuple[complex, complex]:
    """The pair of multipliers whose product is closest to 1 (the Neimark-Sacker pair)."""
    mu = np.asarray(mu, dtype=complex)
    best, pair = np.inf, (mu[0], mu[-1])
    for i in range(mu.size):
        for j in range(i):
            d = abs(mu[i] * mu[j] - 1.0)
            if d < best:
                best, pair = d, (mu[i], mu[j])
    return pair


def kappa(mu: np.ndarray) -> float:
    """``Re(mu_1 + mu_2)/2`` of the critical pair: ``cos theta`` on the unit circle, ``> 1`` or
    ``< -1`` once the pair is real (a neutral saddle)."""
    a, b = critical_pair(mu)
    return float(np.real(a + b) / 2.0)


def _grazing_tests(sol, skip: str = "") -> dict[str, float]:
    out = {}
    for i, e in enumerate(sol.system.backlash):
        if e.half_gap == 0.0:
            continue
        lo, hi = sol.extremes(i, "u")
        b = e.half_gap
        for key, val in ((f"e{i + 1}:u_max-b", hi - b), (f"e{i + 1}:u_min-b", lo - b),
                         (f"e{i + 1}:u_max+b", hi + b), (f"e{i + 1}:u_min+b", lo + b)):
            if key != skip:
                out["graze:" + key] = val
    return out


#: tests of another boundary's matrix: along a curve only the sign of its determinant is
#: kept (one LU); where it changes, the smooth :func:`signed_smallest` (an SVD) locates it
MATRIX_TESTS = ("fold", "flip", "ns")


def _matrix(prob: BoundaryProblem, pt: BranchPoint, name: str) -> np.ndarray:
    fam = prob.family
    A, W, p = prob.split(pt.A, pt.lam)
    if name == "fold":
        return fam.evaluate(A, W, p)[1]
    if name == "flip":
        return fam.flip_matrix(A, W, p)
    C = second_compound(np.asarray(pt.stability.monodromy))
    return C - np.eye(C.shape[0])


def smooth_test(prob: BoundaryProblem, pt: BranchPoint, kind: str, name: str) -> float:
    """A test of :func:`point_tests` as a smooth function with a simple zero (what the
    secant search needs): :func:`signed_smallest` for the matrix tests."""
    if name in MATRIX_TESTS:
        return signed_smallest(_matrix(prob, pt, name))
    return point_tests(prob, pt, kind)[name]


def point_tests(prob: BoundaryProblem, pt: BranchPoint, kind: str) -> dict[str, float]:
    """Every test function of a point of a ``kind`` curve (memoised on its solution); for
    :data:`MATRIX_TESTS` only the sign of the determinant."""
    sol = pt.solution
    memo = getattr(sol, "_memo", None)
    key = ("codim2-tests", kind)
    if memo is not None and key in memo:
        return _with_turn(memo[key], pt, kind)
    fam = prob.family
    A, W, p = prob.split(pt.A, pt.lam)
    out: dict[str, float] = {}
    info = None
    if kind == "fold":
        out["cusp"] = float(sol.meta["quadratic"])
        out["isola"] = float(sol.meta["w_RW"])
    else:
        out["fold"] = _det_sign(fam.evaluate(A, W, p)[1])
    if kind in ("fold", "period_doubling") and hasattr(fam, "exponent_jacobian"):
        info = prob.info(pt.A, pt.lam)
        H = (fam.exponent_jacobian(W, p) if kind == "fold"
             else fam.flip_exponent_jacobian(W, p))
        v, w = info["v"], info["w"]
        out["bt"] = float(w @ (H @ v)) / (np.linalg.norm(w) * np.linalg.norm(v))
    if kind != "period_doubling":
        out["flip"] = _det_sign(fam.flip_matrix(A, W, p))
    stab = pt.stability
    if stab is not None:
        mu = np.asarray(stab.multipliers)
        if kind == "neimark_sacker":
            k = kappa(mu)
            for name, target in RESONANCES.items():
                out[name] = k - target
        elif mu.size >= 4:
            C = second_compound(np.asarray(stab.monodromy))
            out["ns"] = _det_sign(C - np.eye(C.shape[0]))
    out.update(_grazing_tests(sol, skip=prob.condition.detail if kind == "grazing" else ""))
    if memo is not None:
        memo[key] = out
    return _with_turn(out, pt, kind)


def _with_turn(tests: dict[str, float], pt: BranchPoint, kind: str) -> dict[str, float]:
    """``tests`` and, off fold curves, ``dp/ds`` (the curve turns in ``p``): from the point's
    tangent, not memoised with its solution (the start point is left both ways)."""
    if kind == "fold":
        return tests
    return {**tests, "turn": float(pt.tangent[-1])}


def ends_curve(kind: str, p: BranchPoint, q: BranchPoint) -> bool:
    """A Neimark-Sacker curve ends where its pair turns real (through 1:1 or 1:2)."""
    if kind != "neimark_sacker" or q.stability is None:
        return False
    return abs(kappa(np.asarray(q.stability.multipliers))) > 1.0


# -- detection and location --------------------------------------------------------------------
def scan(cont, prob: BoundaryProblem, p: BranchPoint, q: BranchPoint, kind: str
         ) -> list[Codim2Point]:
    """The codimension-2 points between consecutive points ``p`` and ``q`` of a curve."""
    tp, tq = point_tests(prob, p, kind), point_tests(prob, q, kind)
    out = []
    for name, a in tp.items():
        b = tq.get(name)
        if b is None or not (np.isfinite(a) and np.isfinite(b)) or a * b >= 0:
            continue
        if max(abs(a), abs(b)) <= DEGENERATE * _test_scale(p, name):
            continue  # zero along the curve (a symmetric orbit grazes both flanks at once)
        if name in ("r3", "r4") and abs(kappa(np.asarray(q.stability.multipliers))) > 1:
            continue  # kappa passed these values as a real pair: no resonance

        def test(r: BranchPoint, name=name) -> float:
            return smooth_test(prob, r, kind, name)

        if name in MATRIX_TESTS:  # the determinant's sign changed: its smooth values
            a, b = test(p), test(q)
        r, ok = events.locate(cont, p, q, test)
        src = r if r is not None else (p if abs(a) <= abs(b) else q)
        if r is None:
            ok = False
        point = _record(prob, kind, name, src, ok, p, q, a, b)
        if point is not None:
            out.append(point)
    return out


#: a test this small (relative to its scale) at both ends of a step vanishes along the curve:
#: a sign change of round-off, no codimension-2 point
DEGENERATE = 1e-9


def _test_scale(pt: BranchPoint, name: str) -> float:
    """The scale of a test: the gaps for grazing tests (a distance in u), 1 for the others
    (normalised)."""
    if name.startswith("graze:"):
        return max([1.0] + [e.half_gap for e in pt.solution.system.backlash])
    return 1.0


def _record(prob, kind, name, src, ok, p, q, a, b) -> Codim2Point | None:
    if ok:
        A, W, pp = prob.split(src.A, src.lam)
    else:  # bracketed: interpolate the position between the two points
        f = a / (a - b)
        Ap, Wp, pp_ = prob.split(p.A, p.lam)
        Aq, Wq, pq = prob.split(q.A, q.lam)
        W, pp = Wp + f * (Wq - Wp), pp_ + f * (pq - pp_)
    mu = tuple(np.asarray(src.stability.multipliers)) if src.stability is not None else ()
    detail = ""
    if name.startswith("graze:"):
        c2kind = GRAZING_NAMES[kind]
        detail = name.removeprefix("graze:")
    elif name == "ns":
        if not _complex_pair(mu):
            return None  # a neutral saddle (real pair with product 1): no bifurcation
        c2kind = NAMES[(kind, name)]
    elif name == "turn":
        c2kind, detail = TURNING_NAMES[kind], TURNING_DETAIL[kind]
    elif (kind, name) == ("fold", "isola"):
        c2kind, detail = isola_kind(prob, src) if ok else ("isola", "bracketed: not "
                                                            "classified")
    else:
        c2kind = NAMES[(kind, name)]
        if c2kind == "cusp":
            detail = "the two folds merge: the jump between them vanishes"
    return Codim2Point(c2kind, float(W), float(pp), bool(ok),
                       float(src.solution.amplitude()), kind, detail, int(q.index), mu,
                       src.solution)


def _complex_pair(mu) -> bool:
    if len(mu) < 2:
        return False
    a, b = critical_pair(np.asarray(mu))
    return abs(np.imag(a)) > 1e-6 * max(abs(a), 1e-300) and abs(np.real(a + b) / 2) < 1.0


def isola_kind(prob: BoundaryProblem, pt: BranchPoint) -> tuple[str, str]:
    """``isola`` or ``isola_merge`` at a point of a fold curve with ``<w, R_W> = 0``.

    Lyapunov-Schmidt reduction of the branch equation at fixed ``p`` onto the null direction
    ``x`` (``A = A* + x v + dW phi + ...``, ``R_A phi = -R_W`` in the range): the reduced
    ``g(x, dW) = 1/2 g_xx x^2 + g_xW x dW + 1/2 g_WW dW^2 + g_p dp``. A definite quadratic
    form (``g_xx g_WW > g_xW^2``) means the branches near the point form a small closed loop
    for ``dp`` of one sign and nothing for the other: an isola is born or dies. An
    indefinite one means two branches cross at the point: there an isola joins a branch
    (and separates from it on the other side of ``p``).
    """
    from geardyn.continuation.family import directional_jacobian

    fam = prob.family
    A, W, p = prob.split(pt.A, pt.lam)
    info = prob.info(pt.A, pt.lam)
    v, w, D = info["v"], info["w"], info["D"]
    _, RA, RW = fam.evaluate(A, W, p)
    RAW = fam.jacobian_dW(A, W, p)
    # phi: the particular solution of R_A phi = -R_W (R_W is in the range here), v^T phi = 0
    n = RA.shape[0]
    K = np.zeros((n + 1, n + 1))
    K[:n, :n], K[:n, n], K[n, :n] = RA, w / np.linalg.norm(w), v / np.linalg.norm(v)
    phi = np.linalg.solve(K, np.concatenate([-RW, [0.0]]))[:n]
    Dphi = directional_jacobian(lambda a: fam.evaluate(a, W, p)[1], A, phi)
    hW = 1e-6 * max(1.0, abs(W))
    RWW = (fam.evaluate(A, W + hW, p)[2] - fam.evaluate(A, W - hW, p)[2]) / (2 * hW)
    g_xx = float(w @ (D @ v))
    g_xW = float(w @ (RAW @ v + D @ phi))
    g_WW = float(w @ (RWW + 2.0 * (RAW @ phi) + Dphi @ phi))
    g_p = float(w @ info["Rp"])
    det = g_xx * g_WW - g_xW**2
    if det > 0:
        side = ">" if g_xx * g_p < 0 else "<"
        return "isola", (f"an isola is born or dies here: closed branches exist for "
                         f"p {side} {p:.6g} (reduced Hessian determinant {det:.3g} > 0)")
    return "isola_merge", (f"two branches cross here: an isola joins a branch (reduced "
                           f"Hessian determinant {det:.3g} < 0)")


def deduplicate(points: list[Codim2Point], rtol: float = 1e-6) -> list[Codim2Point]:
    """Drop repeats (a point at the start is seen from both directions)."""
    out: list[Codim2Point] = []
    for c in points:
        if any(o.kind == c.kind and abs(o.W - c.W) <= rtol * max(1.0, abs(c.W))
               and abs(o.p - c.p) <= rtol * max(1.0, abs(c.p)) for o in out):
            continue
        out.append(c)
    return out


__all__ = ["NAMES", "critical_pair", "deduplicate", "ends_curve", "isola_kind", "kappa",
           "point_tests", "scan", "signed_smallest", "smooth_test"]
