"""Two-parameter continuation of the codimension-1 boundaries of periodic branches: fold,
period-doubling, Neimark-Sacker and grazing curves in the plane of the base frequency ``W``
and a model parameter ``p``.

Unknowns ``Y = [A, W]`` (``A`` the HB coefficients; a shooting family's initial state), the
continuation parameter ``lam = p / p_scale``, driven by the one-parameter
:class:`~geardyn.continuation.driver.Continuation` unchanged: the problem it traces is
``G(Y, lam) = [R(A, W; p); g(A, W; p)] = 0`` with one scalar test function ``g`` that vanishes
on the boundary (a *minimally augmented* system; Govaerts, *Numerical Methods for
Bifurcations of Dynamical Equilibria*, SIAM 2000, ch. 4; the default of BifurcationKit's
fold and Hopf continuation). Why minimally augmented rather than the standard extended
system ``[R; R_A v; <c, v> - 1]``: it adds one unknown instead of ``n + 1`` (the bordered
solves are of the size the driver already factorises), ``g`` is a smooth function that
changes sign across the boundary (so the same machinery also detects boundaries), and its
gradient costs one pair of directional Jacobian evaluations.

The test functions (:class:`Condition` s), each from a bordered matrix
``[[M, b], [c^T, 0]] [v; g] = [0; 1]`` and its adjoint ``[[M^T, c], [b^T, 0]] [w; g] = [0; 1]``,
``g_z = -w^T M_z v`` (the borders ``b ~ w``, ``c ~ v`` follow the curve):

* **fold**: ``M = dR/dA``; ``g_A = -w^T R_AA[v, .] = -(dR_A/de along v)^T w`` (one pair of
  Jacobian evaluations at ``A +- h v``, using the symmetry of ``R_AA``), ``g_W`` from the exact
  ``dR_A/dW``, ``g_p`` from the ``p +- h`` evaluations that give ``R_p``. Byproducts: the
  quadratic coefficient ``<w, R_AA[v, v]>`` (zero at a cusp) and ``<w, R_W>`` (zero where the
  fold curve turns in ``p``: isola births and deaths).
* **period doubling**: ``M`` = the odd-harmonic block of the period-2 Jacobian at the
  embedded period-1 solution (:meth:`HBFamily.flip_matrix`); its ``A``-gradient by the same
  symmetry trick in the doubled basis.
* **Neimark-Sacker**: ``M = Phi (.) Phi - I`` with ``Phi (.) Phi`` the bialternate product
  (second compound matrix, eigenvalues ``mu_i mu_j``, ``i < j``) of the monodromy: singular
  when a complex pair sits on the unit circle (``mu mu-bar = 1``; a real pair with
  ``mu_1 mu_2 = 1`` is a neutral saddle, told apart by the multipliers). Its gradient by
  forward differences of ``g`` with the borders held (``n + 2`` monodromies per iteration).
* **grazing**: ``g = u_ext(A; p) -+ b(p)``, an extreme of the gap coordinate ``u = q - E`` on
  a flank; gradient by the envelope theorem (:meth:`HBFamily.extreme`).

:func:`continue_boundary` starts from a point of the boundary (a located special point of a
continued branch), continues it in both directions of ``p`` over the requested range through
every turning point (a fold curve goes through the cusp onto the other fold, past the
parameter values where the branch through the start frequency loses its folds), closes
loops, and detects and locates the codimension-2 points on it
(:mod:`geardyn.continuation.codim2`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.linalg

from geardyn.continuation.driver import Continuation
from geardyn.continuation.family import directional_jacobian
from geardyn.continuation.types import BranchPoint
from geardyn.errors import ConfigError, require
from geardyn.status import Outcome, Status

#: the boundary kinds (the ``kind`` column of ``curves.csv``)
KINDS = ("fold", "period_doubling", "neimark_sacker", "grazing")
#: relative finite-difference step in the parameter
P_STEP = 1e-6


# -- bordered solves ---------------------------------------------------------------------------
def bordered_null(M: np.ndarray, b: np.ndarray, c: np.ndarray
                  ) -> tuple[float, np.ndarray, np.ndarray]:
    """``(g, v, w)`` of ``[[M, b], [c^T, 0]] [v; g] = [0; 1]`` and its transpose: ``g`` is zero
    exactly when ``M`` is singular (if the bordered matrix is not), ``v``/``w`` approximate
    the right/left null vectors (``c^T v = b^T w = 1``)."""
    n = M.shape[0]
    K = np.zeros((n + 1, n + 1))
    K[:n, :n] = M
    K[:n, n] = b
    K[n, :n] = c
    e = np.zeros(n + 1)
    e[n] = 1.0
    lu = scipy.linalg.lu_factor(K, check_finite=False)
    vg = scipy.linalg.lu_solve(lu, e, check_finite=False)
    wg = scipy.linalg.lu_solve(lu, e, trans=1, check_finite=False)
    return float(vg[n]), vg[:n], wg[:n]


def smallest_singular_pair(M: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Left and right singular vectors of the smallest singular value: the initial borders."""
    U, _, Vt = np.linalg.svd(M)
    return U[:, -1].copy(), Vt[-1].copy()


def second_compound(P: np.ndarray) -> np.ndarray:
    """Bialternate product ``P (.) P`` (second compound matrix): entry ``((i, j), (k, l))``,
    ``i > j``, ``k > l``, is ``det [[p_ik, p_il], [p_jk, p_jl]]``; its eigenvalues are the
    products ``mu_i mu_j`` of pairs of eigenvalues of ``P`` (Govaerts 2000, sec. 4.4)."""
    ii, jj = np.tril_indices(P.shape[0], -1)  # the pairs i > j
    return P[np.ix_(ii, ii)] * P[np.ix_(jj, jj)] - P[np.ix_(ii, jj)] * P[np.ix_(jj, ii)]


# -- conditions --------------------------------------------------------------------------------
@dataclass
class Context:
    """One evaluation of the periodic residual, shared with the condition."""

    A: np.ndarray
    W: float
    p: float
    R: np.ndarray
    RA: np.ndarray
    RW: np.ndarray
    Rp: np.ndarray
    RAp: np.ndarray  # d(dR/dA)/dp
    h: float  # the (signed) parameter step of the differences
    family: Any
    central: bool = False  # R_p, RAp (and d_dp) by central differences

    def d_dp(self, f: Callable[[float], Any], f0: Any) -> Any:
        """``df/dp`` by the scheme of ``R_p`` (``f0 = f(p)``)."""
        if self.central:
            return (f(self.p + self.h) - f(self.p - self.h)) / (2.0 * self.h)
        return (f(self.p + self.h) - f0) / self.h


class Condition:
    """A scalar test function ``g`` that vanishes on a boundary, with its gradient."""

    kind: str = ""
    detail: str = ""

    def initialize(self, ctx: Context) -> None:
        """Choose the borders at the start point."""

    def evaluate(self, ctx: Context) -> tuple[float, np.ndarray, float, float, dict]:
        """``(g, dg/dA, dg/dW, dg/dp, info)`` at the context's point."""
        raise NotImplementedError

    def accept(self, info: dict) -> None:
        """Follow the curve: the borders become the null vectors of the accepted point."""


class _Bordered(Condition):
    """A singular-matrix condition (fold, period doubling, Neimark-Sacker)."""

    def __init__(self) -> None:
        self.b: np.ndarray | None = None
        self.c: np.ndarray | None = None

    def matrix(self, ctx: Context) -> np.ndarray:
        raise NotImplementedError

    def initialize(self, ctx: Context) -> None:
        self.b, self.c = smallest_singular_pair(self.matrix(ctx))

    def accept(self, info: dict) -> None:
        v, w = info.get("v"), info.get("w")
        if v is not None and w is not None and np.all(np.isfinite(v)) and np.all(np.isfinite(w)):
            self.c = v / np.linalg.norm(v)
            self.b = w / np.linalg.norm(w)


class FoldCondition(_Bordered):
    """``dR/dA`` singular (a turning point of the branch in ``W``)."""

    kind = "fold"

    def matrix(self, ctx: Context) -> np.ndarray:
        return ctx.RA

    def evaluate(self, ctx: Context):
        g, v, w = bordered_null(ctx.RA, self.b, self.c)
        fam = ctx.family
        # R_AA[v, .] as a matrix: the derivative of dR/dA along v (one pair of evaluations)
        D = directional_jacobian(lambda a: fam.evaluate(a, ctx.W, ctx.p)[1], ctx.A, v)
        gA = -(D.T @ w)
        gW = -float(w @ (fam.jacobian_dW(ctx.A, ctx.W, ctx.p) @ v))
        gp = -float(w @ (ctx.RAp @ v))
        nv, nw = float(np.linalg.norm(v)), float(np.linalg.norm(w))
        info = {"v": v, "w": w, "g": g, "D": D,
                # normal-form coefficients, made scale-free (their signs are what matters)
                "quadratic": float(w @ (D @ v)) / (nw * nv * nv),
                "w_RW": float(w @ ctx.RW) / (nw * max(float(np.linalg.norm(ctx.RW)), 1e-300))}
        return g, gA, gW, gp, info


class PeriodDoublingCondition(_Bordered):
    """The period-doubling matrix of the family singular (a multiplier at -1)."""

    kind = "period_doubling"

    def matrix(self, ctx: Context) -> np.ndarray:
        return ctx.family.flip_matrix(ctx.A, ctx.W, ctx.p)

    def evaluate(self, ctx: Context):
        fam = ctx.family
        M = self.matrix(ctx)
        g, v, w = bordered_null(M, self.b, self.c)
        gA = -fam.flip_gradient(ctx.A, ctx.W, ctx.p, v, w)
        gW = -float(w @ (fam.flip_matrix_dW(ctx.A, ctx.W, ctx.p) @ v))
        Mp = ctx.d_dp(lambda q: fam.flip_matrix(ctx.A, ctx.W, q), M)
        gp = -float(w @ (Mp @ v))
        return g, gA, gW, gp, {"v": v, "w": w, "g": g, "M": M}


class NeimarkSackerCondition(_Bordered):
    """``Phi (.) Phi - I`` singular: a pair of multipliers with product 1 (module text)."""

    kind = "neimark_sacker"

    def matrix(self, ctx: Context) -> np.ndarray:
        P = ctx.family.monodromy(ctx.A, ctx.W, ctx.p)
        C = second_compound(P)
        return C - np.eye(C.shape[0])

    def _g(self, fam, A, W, p) -> float:
        C = second_compound(fam.monodromy(A, W, p))
        return bordered_null(C - np.eye(C.shape[0]), self.b, self.c)[0]

    def evaluate(self, ctx: Context):
        fam = ctx.family
        M = self.matrix(ctx)
        g, v, w = bordered_null(M, self.b, self.c)
        # forward differences of g with the borders held: the monodromy's dependence on the
        # switching instants has no cheaper closed form here
        A = ctx.A
        hA = 1e-7 * max(1.0, float(np.max(np.abs(A))))
        gA = np.empty(A.size)
        for j in range(A.size):
            Aj = A.copy()
            Aj[j] += hA
            gA[j] = (self._g(fam, Aj, ctx.W, ctx.p) - g) / hA
        hW = 1e-7 * max(1.0, abs(ctx.W))
        gW = (self._g(fam, A, ctx.W + hW, ctx.p) - g) / hW
        gp = ctx.d_dp(lambda q: self._g(fam, A, ctx.W, q), g)
        return g, gA, gW, gp, {"v": v, "w": w, "g": g}


class GrazingCondition(Condition):
    """An extreme of ``u = q - E`` of one element on a flank: ``u_max - b``, ``u_min - b``,
    ``u_max + b`` or ``u_min + b`` = 0 (the ``detail`` of a grazing special point, e.g.
    ``e1:u_max-b``)."""

    kind = "grazing"

    def __init__(self, detail: str) -> None:
        self.detail = detail
        self.element, self.which, self.flank = parse_grazing(detail)

    def _value(self, fam, A, W, p) -> tuple[float, np.ndarray]:
        value, grad = fam.extreme(A, W, p, self.element, self.which)
        return value - self.flank * fam.half_gap(p, self.element), grad

    def evaluate(self, ctx: Context):
        fam = ctx.family
        g, gA = self._value(fam, ctx.A, ctx.W, ctx.p)
        if hasattr(fam, "extreme_dW"):  # HB: u is written in the phase, its W-derivative 0
            gW = fam.extreme_dW(ctx.A, ctx.W, ctx.p, self.element, self.which)
        else:  # a family whose orbit moves with W (shooting): a central difference
            hW = 1e-7 * max(1.0, abs(ctx.W))
            gW = (self._value(fam, ctx.A, ctx.W + hW, ctx.p)[0]
                  - self._value(fam, ctx.A, ctx.W - hW, ctx.p)[0]) / (2 * hW)
        gp = ctx.d_dp(lambda q: self._value(fam, ctx.A, ctx.W, q)[0], g)
        return g, gA, gW, gp, {"g": g}


def parse_grazing(detail: str) -> tuple[int, str, float]:
    """``"e1:u_max-b"`` -> ``(0, "max", +1.0)`` (element index, extreme, flank sign)."""
    try:
        elem, test = detail.split(":")
        element = int(elem.removeprefix("e")) - 1
        which = {"u_max": "max", "u_min": "min"}[test[:5]]
        flank = {"-b": 1.0, "+b": -1.0}[test[5:]]
    except (ValueError, KeyError):
        raise ConfigError(f"grazing: cannot read the test {detail!r} (expected e.g. "
                          f"'e1:u_max-b')") from None
    require(element >= 0, "grazing element", ">= 1", element + 1)
    return element, which, flank


def condition(kind: str, detail: str = "") -> Condition:
    """The :class:`Condition` of a boundary ``kind`` (``detail``: the grazing test)."""
    if kind == "fold":
        return FoldCondition()
    if kind == "period_doubling":
        return PeriodDoublingCondition()
    if kind == "neimark_sacker":
        return NeimarkSackerCondition()
    if kind == "grazing":
        return GrazingCondition(detail)
    raise ConfigError(f"boundary kind: one of {', '.join(KINDS)} (got {kind!r})")


def _try(fn, *args):
    try:
        return fn(*args)
    except ConfigError:
        return None


# -- the augmented problem the driver traces ---------------------------------------------------
class BoundaryProblem:
    """``G([A, W], lam) = [R; g]`` for :class:`~geardyn.continuation.driver.Continuation`;
    ``p = lam * p_scale``."""

    def __init__(self, family, cond: Condition, p_scale: float = 1.0) -> None:
        self.family = family
        self.condition = cond
        self.p_scale = float(p_scale)
        self.basis = getattr(family, "basis", None)  # the driver picks its kernels by it
        self._last: tuple | None = None  # (Y, lam, info) of the last evaluation

    def split(self, Y: np.ndarray, lam: float) -> tuple[np.ndarray, float, float]:
        return np.asarray(Y[:-1], dtype=float), float(Y[-1]), float(lam) * self.p_scale

    def context(self, Y: np.ndarray, lam: float) -> Context:
        """The residual at ``(A, W, p)`` with ``R_p`` and ``d(dR/dA)/dp`` by a forward
        difference (backward at the upper edge of the parameter's valid values): one more
        system per evaluation instead of two. Its O(h) error only slows Newton's
        convergence from quadratic to linear at a rate ~h = 1e-6 per iteration; what the
        corrector converges to, and every located point, are exact. A family with
        ``central_p_differences`` (shooting: near a grazing the exact map's second
        derivatives grow like ``1/sqrt(penetration)``, and the forward difference's error
        with them, down to a rate of 0.1 per iteration) gets central differences (one more
        system per evaluation; one-sided at an edge of the valid values)."""
        A, W, p = self.split(Y, lam)
        if not (math.isfinite(W) and W > 0):  # a trial beyond W = 0: a failed trial
            raise ConfigError(f"W: must be a finite number > 0 (got {W!r})")
        fam = self.family
        R, RA, RW = fam.evaluate(A, W, p)
        h = P_STEP * max(1.0, abs(p))
        if getattr(fam, "central_p_differences", False):
            plus, minus = _try(fam.evaluate, A, W, p + h), _try(fam.evaluate, A, W, p - h)
            if plus is not None and minus is not None:
                return Context(A, W, p, R, RA, RW, (plus[0] - minus[0]) / (2.0 * h),
                               (plus[1] - minus[1]) / (2.0 * h), h, fam, True)
        other = _try(fam.evaluate, A, W, p + h)
        if other is None:
            h = -h
            other = _try(fam.evaluate, A, W, p + h)
        if other is None:
            raise ConfigError(f"parameter: no valid value within {abs(h):g} of {p:g}")
        return Context(A, W, p, R, RA, RW, (other[0] - R) / h, (other[1] - RA) / h, h, fam)

    def initialize(self, Y: np.ndarray, lam: float) -> None:
        self.condition.initialize(self.context(Y, lam))

    def evaluate(self, Y: np.ndarray, lam: float):
        try:
            ctx = self.context(Y, lam)
            g, gA, gW, gp, info = self.condition.evaluate(ctx)
        except (ConfigError, np.linalg.LinAlgError, ValueError, FloatingPointError):
            # a corrector trial outside the parameter's valid values (c0 < 0, ...) or at a
            # singular bordered matrix: a failed trial, the driver halves its step
            n = Y.size
            nan = np.full(n, np.nan)
            return nan, np.full((n, n), np.nan), nan
        n = ctx.A.size
        G = np.empty(n + 1)
        G[:n] = ctx.R
        G[n] = g
        J = np.empty((n + 1, n + 1))
        J[:n, :n] = ctx.RA
        J[:n, n] = ctx.RW
        J[n, :n] = gA
        J[n, n] = gW
        Jl = np.empty(n + 1)
        Jl[:n] = ctx.Rp
        Jl[n] = gp
        info = {**info, "RW": ctx.RW, "Rp": ctx.Rp}
        self._last = (np.array(Y, dtype=float), float(lam), info)
        return G, J, Jl * self.p_scale

    def scale(self, Y: np.ndarray, lam: float) -> float:
        A, W, p = self.split(Y, lam)
        try:
            return self.family.scale(A, W, p)
        except ConfigError:  # outside the valid values: the residual is NaN already
            return 1.0

    def omega(self, lam: float) -> float:  # the frequency is an unknown here
        return float("nan")

    def info(self, Y: np.ndarray, lam: float) -> dict:
        """The condition's byproducts at ``(Y, lam)`` (null vectors, normal-form
        coefficients), re-evaluated unless the last evaluation was there."""
        last = self._last
        if last is None or last[1] != float(lam) or not np.array_equal(last[0], Y):
            self.evaluate(Y, lam)
        return self._last[2]

    def solution(self, Y: np.ndarray, lam: float, **diag):
        A, W, p = self.split(Y, lam)
        info = self.info(Y, lam)
        keep = {k: info[k] for k in ("quadratic", "w_RW", "g") if k in info}
        return self.family.solution(A, W, p, converged=diag.get("converged", True),
                                    iterations=diag.get("iterations", 0),
                                    residual=diag.get("residual", 0.0),
                                    meta={"p": p, "boundary": self.condition.kind, **keep})


# -- results -----------------------------------------------------------------------------------
@dataclass(frozen=True)
class Codim2Point:
    """A codimension-2 point on a boundary curve: ``kind`` (cusp, isola, ...), where it is
    (``W``, ``p``), whether a secant search converged onto it (``located``) or it is only
    bracketed between two curve points, and what it means (``detail``)."""

    kind: str
    W: float
    p: float
    located: bool
    amplitude: float
    curve_kind: str
    detail: str = ""
    index: int = 0
    multipliers: tuple = ()
    solution: Any = field(default=None, repr=False, compare=False)

    def as_dict(self) -> dict:
        return {"kind": self.kind, "W": self.W, "p": self.p, "located": self.located,
                "amplitude": self.amplitude, "curve_kind": self.curve_kind,
                "detail": self.detail,
                "multipliers": [[float(np.real(m)), float(np.imag(m))]
                                for m in self.multipliers]}


@dataclass(frozen=True)
class BoundaryCurve(Outcome):
    """One boundary curve: its points in order along the curve (both directions from the
    start joined), the codimension-2 points on it and why each direction stopped."""

    kind: str
    detail: str
    points: tuple[BranchPoint, ...]
    p_scale: float
    codim2: tuple[Codim2Point, ...]
    closed: bool
    stop_reasons: tuple[str, ...]
    start: int  # index of the start point in ``points``
    status: Status = Status.SUCCESS

    @property
    def message(self) -> str:
        what = "closed curve" if self.closed else "; ".join(self.stop_reasons)
        return f"{self.kind} curve, {len(self.points)} points: {what}"

    @property
    def W(self) -> np.ndarray:
        return np.array([q.A[-1] for q in self.points])

    @property
    def p(self) -> np.ndarray:
        return np.array([q.lam * self.p_scale for q in self.points])

    @property
    def amplitude(self) -> np.ndarray:
        return np.array([q.solution.amplitude() for q in self.points])

    def solutions(self) -> list:
        return [q.solution for q in self.points]


def distance(cont: Continuation, a: BranchPoint, b: BranchPoint) -> float:
    """Distance of two points in the driver's weighted norm."""
    d = np.concatenate([a.A - b.A, [a.lam - b.lam]])
    return math.sqrt(cont._dot(d, d))


def closes(cont: Continuation, points: list[BranchPoint], q: BranchPoint, far: float,
           d: float) -> bool:
    """Whether ``q`` closes the curve: back within one and a half steps of the first point
    after having been at least four steps away from it."""
    step = max(q.ds, 1e-12)
    return len(points) >= 4 and far > 4.0 * step and d <= 1.5 * step



__all__ = ["KINDS", "BoundaryCurve", "BoundaryProblem", "Codim2Point", "Condition",
           "FoldCondition", "GrazingCondition", "NeimarkSackerCondition",
           "PeriodDoublingCondition", "bordered_null", "closes", "condition", "distance",
           "parse_grazing", "second_compound"]
