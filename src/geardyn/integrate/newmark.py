"""Newmark average-acceleration integration (``gamma = 1/2``, ``beta = 1/4``), compiled.

Scheme. With ``dt = T / N`` (``T = 2 pi / W`` the base period, ``N = steps_per_period`` an
integer, so every period starts exactly at phase 0) and the increment ``dx = x_{n+1} - x_n``,

    v_{n+1} = (2/dt) dx - v_n,        a_{n+1} = (4/dt^2) dx - (4/dt) v_n - a_n,

and equilibrium at ``tau_{n+1}`` in the contact state ``s`` (``s_e`` in ``{-1, 0, +1}``, on which
the dead zone is linear: ``g(u) = |s| (u - s b)``) gives the linear system

    A_s dx = F_{n+1} + ((4/dt) M + C) v_n + M a_n - K x_n
             - sum_e |s_e| k_e(tau_{n+1}) load_e (u_e - s_e b_e),
    A_s = (4/dt^2) M + (2/dt) C + K + sum_e |s_e| k_e(tau_{n+1}) load_e w_e^T,

with ``u_e = w_e . x_n - E_e(tau_{n+1})``. The increment form keeps the right side free of the
``x / dt^2`` cancellation. The force is piecewise linear, so Newton on it is an iteration on
contact states: start from the previous step's states, solve, classify ``u`` at the new point,
repeat until the states are consistent (within ``state_tol``, which only absorbs rounding at a
kink: ``g`` is continuous). A cycle longer than ``max_state_iterations`` falls back to trying
every state combination (counted in ``stats["fallback_steps"]``; a step where even that finds
no consistent combination takes the least inconsistent one and counts in
``stats["unresolved_steps"]``). The dead zone is continuous, so a kink inside a step costs
``O(dt^2)`` locally and the scheme stays second order overall.

Time dependence. ``F``, ``E_e`` and ``k_e`` are sums over the distinct harmonics ``h_j`` of ``W``;
``exp(i h_j W tau)`` is advanced by one complex multiply per step and reset to exactly 1 at
every period start, so rounding cannot accumulate beyond one period (``N`` multiplies).

Cost. With constant element stiffness the ``3**n_el`` matrices ``A_s^-1`` are precomputed and a
step is a few small matrix-vector products; a scalar kernel handles the common 2-DOF,
1-element case. With time-varying stiffness ``A_s`` is assembled and factorised per trial.
The whole run (all periods) is one compiled call: no Python per step.

Default step. ``N = ceil(800 max(1, H, w_max / W))`` with ``H`` the highest excitation harmonic
(the mesh: 20 for the seed pair with torque fluctuation, 1 without) and ``w_max`` the highest
undamped natural frequency with every element in contact at its peak stiffness: 800 steps in
the period of the fastest time scale, a relative period (phase) error of the trapezoidal rule of
``(2 pi / 800)^2 / 12 ~ 5e-6`` per cycle.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
from numba import njit

from geardyn.errors import IntegrationError, require
from geardyn.integrate._excitation import Excitation
from geardyn.integrate.response import RawRun, RecordPlan
from geardyn.model.system import System

#: steps in the period of the fastest time scale (see module docstring)
STEPS_PER_FASTEST_PERIOD = 800

#: largest number of state combinations for which inverses are precomputed
_MAX_PRECOMPUTED_ENTRIES = 2_000_000

STATUS_OK, STATUS_BLOWUP = 0, 1

#: numba fastmath flags of the scalar 2-DOF kernels: only ``contract`` (a multiply and an add
#: may fuse into one FMA, rounded once); no reassociation, NaN and infinity semantics kept. With
#: the sums of the step written as balanced trees this shortens the step's dependency chain:
#: measured 14.2 -> 12.1 ns per step on the seed pair (Xeon 2.6 GHz); results change at the
#: rounding level (4e-14 relative after 60 periods, the same contact-state iterations).
_FMA = {"contract"}


@dataclass(frozen=True)
class NewmarkOptions:
    """Options of the Newmark integrator.

    ``steps_per_period``: steps per base period ``T`` (default :func:`default_steps_per_period`).
    ``state_tol``: slack in ``u`` when checking a contact state (default
    ``1e-12 max(1, b_e)``). ``max_state_iterations``: contact-state iterations per step before
    the fallback. ``max_abs``: blow-up threshold on ``|x_i|`` (non-finite values always count).
    ``kernel``: ``auto`` (scalar 2-DOF kernel when it applies), ``generic`` or ``scalar2``.
    """

    steps_per_period: int | None = None
    state_tol: float | None = None
    max_state_iterations: int = 20
    max_abs: float = 1e12
    kernel: str = "auto"

    def __post_init__(self) -> None:
        if self.steps_per_period is not None:
            n = self.steps_per_period
            require(isinstance(n, int | np.integer) and not isinstance(n, bool) and n >= 2,
                    "steps_per_period", "an integer >= 2", n)
        if self.state_tol is not None:
            require(math.isfinite(self.state_tol) and self.state_tol >= 0, "state_tol",
                    "a finite number >= 0", self.state_tol)
        require(self.max_state_iterations >= 1, "max_state_iterations", ">= 1",
                self.max_state_iterations)
        require(self.max_abs > 0, "max_abs", "> 0", self.max_abs)
        require(self.kernel in ("auto", "generic", "scalar2"), "kernel",
                "one of auto, generic, scalar2", self.kernel)


def highest_natural_frequency(system: System) -> float:
    """Highest undamped natural frequency, every element in contact at its peak stiffness."""
    K = np.array(system.stiffness, dtype=float)
    for e in system.backlash:
        peak = e.stiffness * (1.0 + sum(math.hypot(t.cos, t.sin) for t in e.stiffness_variation))
        K = K + peak * np.outer(e.load, e.coordinate)
    lam = np.linalg.eigvals(np.linalg.solve(system.mass, K))
    return float(np.sqrt(np.max(np.abs(lam)))) if lam.size else 0.0


def default_steps_per_period(system: System, omega: float) -> int:
    """``ceil(800 max(1, H, w_max / W))`` steps per base period (module docstring)."""
    fastest = max(1.0, float(system.max_harmonic()), highest_natural_frequency(system) / omega)
    return int(math.ceil(STEPS_PER_FASTEST_PERIOD * fastest))


# ---- compiled kernels ----------------------------------------------------------------------
# Pieces shared with the tangent kernels of .tangent. How a helper may be called from a step
# loop was measured (seed pair, Xeon 2.6 GHz):
# * with array arguments and numba's reference counting on, every call (``inline="always"``
#   too: numba's IR inlining keeps the argument increfs and decrefs) costs atomic updates per
#   argument: 12 -> 190 ns per step of the scalar kernel. Such helpers are compiled with
#   ``_nrt=False`` (they allocate nothing, so no reference counts), which LLVM then inlines;
#   the scalar ones with the kernels' ``fastmath`` flags (:data:`_FMA`), so the rounding is
#   that of the code written in place (checked bit for bit);
# * the generic kernels' step helpers (forcing, contact iteration, update) were not inlined by
#   LLVM even so (large, many arrays): 35 -> 80..100 ns per step. That loop body is therefore
#   still written out in both generic kernels; only its rare fallback is shared (_fallback);
# * the scalar Newmark update as an inlined helper changed FMA contraction (rounding-level
#   differences), so it stays written out too.
# The kernels' disk cache does not see edits of a helper: clear ``__pycache__`` after one.


@njit(cache=True, _nrt=False)
def _solve_small(A: np.ndarray, b: np.ndarray, out: np.ndarray) -> None:
    """``out = A^-1 b`` by Gaussian elimination with partial pivoting (``A``, ``b`` clobbered)."""
    n = b.size
    for k in range(n):
        p = k
        big = abs(A[k, k])
        for i in range(k + 1, n):
            if abs(A[i, k]) > big:
                big = abs(A[i, k])
                p = i
        if p != k:
            for j in range(n):
                A[k, j], A[p, j] = A[p, j], A[k, j]
            b[k], b[p] = b[p], b[k]
        piv = A[k, k]
        for i in range(k + 1, n):
            f = A[i, k] / piv
            if f != 0.0:
                for j in range(k + 1, n):
                    A[i, j] -= f * A[k, j]
                b[i] -= f * b[k]
    for k in range(n - 1, -1, -1):
        acc = b[k]
        for j in range(k + 1, n):
            acc -= A[k, j] * out[j]
        out[k] = acc / A[k, k]


@njit(cache=True)
def _violation(u: float, s: int, b: float) -> float:
    """Distance of ``u`` outside the region of state ``s``."""
    if s > 0:
        return max(b - u, 0.0)
    if s < 0:
        return max(u + b, 0.0)
    return max(abs(u) - b, 0.0)


@njit(cache=True, inline="always")
def _newmark_coefficients(dt):
    """``2/dt``, ``4/dt^2``, ``4/dt`` of the velocity and acceleration updates."""
    return 2.0 / dt, 4.0 / (dt * dt), 4.0 / dt


@njit(cache=True, inline="always")
def _entries2(A):
    """The four entries of a 2x2 matrix, row by row."""
    return A[0, 0], A[0, 1], A[1, 0], A[1, 1]


# -- generic (any system) pieces


@njit(cache=True)
def _initial_state(x, v, F0, Fc, C, K, Minv, E0, Ec, Kc, k0, coord, gap, load, r0, kk, s, u0,
                   a):
    """Stiffness ``kk``, deflections ``u0``, contact states ``s`` and acceleration ``a`` from
    equilibrium at ``tau = 0`` (all phases 1)."""
    n = x.size
    ne = k0.size
    nh = Fc.shape[1]
    for i in range(n):
        acc = F0[i]
        for j in range(nh):
            acc += Fc[i, j]
        for j in range(n):
            acc -= C[i, j] * v[j] + K[i, j] * x[j]
        r0[i] = acc
    for e in range(ne):
        u = -E0[e]
        rel = 1.0
        for j in range(nh):
            u -= Ec[e, j]
            rel += Kc[e, j]
        kk[e] = k0[e] * rel
        for j in range(n):
            u += coord[e, j] * x[j]
        u0[e] = u
        s[e] = 1 if u > gap[e] else (-1 if u < -gap[e] else 0)
        g = u - s[e] * gap[e] if s[e] != 0 else 0.0
        for i in range(n):
            r0[i] -= kk[e] * g * load[e, i]
    for i in range(n):
        acc = 0.0
        for j in range(n):
            acc += Minv[i, j] * r0[j]
        a[i] = acc


@njit(cache=True)
def _assemble(s, kk, load, coord, A0, Aw):
    """``Aw = A_s = A0 + sum_e |s_e| kk_e load_e w_e^T``."""
    n = A0.shape[0]
    for i in range(n):
        for j in range(n):
            Aw[i, j] = A0[i, j]
    for e in range(s.size):
        if s[e] != 0:
            for i in range(n):
                li = kk[e] * load[e, i]
                for j in range(n):
                    Aw[i, j] += li * coord[e, j]


@njit(cache=True)
def _apply_inverse(s, Ainv, y, out):
    """``out = A_s^-1 y`` with the precomputed inverse of state ``s``."""
    n = y.size
    idx = 0
    mult = 1
    for e in range(s.size):
        idx += (s[e] + 1) * mult
        mult *= 3
    for i in range(n):
        acc = 0.0
        for j in range(n):
            acc += Ainv[idx, i, j] * y[j]
        out[i] = acc


@njit(cache=True)
def _increment(s, varying, Ainv, A0, load, coord, kk, gap, r0, un, rhs, Aw, dx):
    """Increment ``dx`` for contact state ``s`` (``rhs``, ``Aw`` scratch)."""
    n = r0.size
    for i in range(n):
        rhs[i] = r0[i]
    for e in range(s.size):
        if s[e] != 0:
            c = kk[e] * (un[e] - s[e] * gap[e])
            for i in range(n):
                rhs[i] -= c * load[e, i]
    if varying:
        _assemble(s, kk, load, coord, A0, Aw)
        _solve_small(Aw, rhs, dx)
    else:
        _apply_inverse(s, Ainv, rhs, dx)


@njit(cache=True)
def _new_deflections(un, coord, dx, unew):
    """``unew = un + w . dx``."""
    for e in range(un.size):
        acc = un[e]
        for j in range(dx.size):
            acc += coord[e, j] * dx[j]
        unew[e] = acc


@njit(cache=True, inline="always")
def _fallback(s, varying, Ainv, A0, load, coord, kk, gap, state_tol, r0, un, rhs, Aw, dx,
              unew, s_try, best_s, best_dx):
    """Every state combination in turn: the first consistent one, else the least inconsistent
    (a cycle of the state iteration, rare and only near kinks). Sets ``s``, ``dx`` and
    ``unew``; returns True if no combination was consistent."""
    n = r0.size
    ne = s.size
    best = np.inf
    for comb in range(3**ne):
        cc = comb
        for e in range(ne):
            s_try[e] = cc % 3 - 1
            cc //= 3
        _increment(s_try, varying, Ainv, A0, load, coord, kk, gap, r0, un, rhs, Aw, dx)
        _new_deflections(un, coord, dx, unew)
        worst = -np.inf
        for e in range(ne):
            worst = max(worst, _violation(unew[e], s_try[e], gap[e]) - state_tol[e])
        if worst < best:
            best = worst
            for i in range(n):
                best_dx[i] = dx[i]
            for e in range(ne):
                best_s[e] = s_try[e]
        if worst <= 0.0:
            break
    for i in range(n):
        dx[i] = best_dx[i]
    for e in range(ne):
        s[e] = best_s[e]
    _new_deflections(un, coord, dx, unew)
    return best > 0.0


@njit(cache=True)
def _run_generic(x0, v0, dt, nsp, n_periods, M, C, K, Minv, P2, A0, Ainv, varying,
                 load, coord, k0, gap, rot_c, rot_s, F0, Fc, Fs, E0, Ec, Es, Kc, Ks,
                 state_tol, max_iter, max_abs, rec_start, rec_stride, x_rec, v_rec,
                 x_poi, v_poi, counters):
    """All ``n_periods`` periods of Newmark for any system. Returns (status, failing step)."""
    n = x0.size
    ne = k0.size
    nh = rot_c.size
    n_rec = x_rec.shape[1]
    a1, a4, a5 = _newmark_coefficients(dt)
    x = x0.copy()
    v = v0.copy()
    a = np.empty(n)
    zr = np.ones(nh)
    zi = np.zeros(nh)
    kk = k0.copy()
    r0 = np.empty(n)
    rhs = np.empty(n)
    Aw = np.empty((n, n))
    dx = np.empty(n)
    un = np.empty(ne)
    unew = np.empty(ne)
    s = np.zeros(ne, dtype=np.int64)
    s_try = np.zeros(ne, dtype=np.int64)
    best_dx = np.empty(n)
    best_s = np.zeros(ne, dtype=np.int64)
    iters = 0
    fallbacks = 0
    unresolved = 0

    _initial_state(x, v, F0, Fc, C, K, Minv, E0, Ec, Kc, k0, coord, gap, load, r0, kk, s, un, a)

    slot = 0
    next_rec = rec_start
    if next_rec == 0 and n_rec > 0:
        for i in range(n):
            x_rec[i, 0] = x[i]
            v_rec[i, 0] = v[i]
        slot = 1
        next_rec += rec_stride
    for i in range(n):
        x_poi[i, 0] = x[i]
        v_poi[i, 0] = v[i]

    step = 0
    status = STATUS_OK
    for p in range(n_periods):
        for jstep in range(nsp):
            step += 1
            # -- phases, forcing, offsets and stiffness at tau_{n+1}
            if jstep == nsp - 1:
                for j in range(nh):  # exact phase 0 at the period end: no drift
                    zr[j] = 1.0
                    zi[j] = 0.0
            else:
                for j in range(nh):
                    t = zr[j] * rot_c[j] - zi[j] * rot_s[j]
                    zi[j] = zr[j] * rot_s[j] + zi[j] * rot_c[j]
                    zr[j] = t
            for i in range(n):
                acc = F0[i]
                for j in range(nh):
                    acc += Fc[i, j] * zr[j] + Fs[i, j] * zi[j]
                for j in range(n):
                    acc += P2[i, j] * v[j] + M[i, j] * a[j] - K[i, j] * x[j]
                r0[i] = acc
            for e in range(ne):
                u = -E0[e]
                for j in range(nh):
                    u -= Ec[e, j] * zr[j] + Es[e, j] * zi[j]
                for j in range(n):
                    u += coord[e, j] * x[j]
                un[e] = u
                if varying:
                    rel = 1.0
                    for j in range(nh):
                        rel += Kc[e, j] * zr[j] + Ks[e, j] * zi[j]
                    kk[e] = k0[e] * rel
            # -- contact-state iteration
            ok = False
            for _ in range(max_iter):
                iters += 1
                for i in range(n):
                    rhs[i] = r0[i]
                for e in range(ne):
                    if s[e] != 0:
                        c = kk[e] * (un[e] - s[e] * gap[e])
                        for i in range(n):
                            rhs[i] -= c * load[e, i]
                if varying:
                    # assemble A_s and solve by Gaussian elimination, partial pivoting
                    for i in range(n):
                        for j in range(n):
                            Aw[i, j] = A0[i, j]
                    for e in range(ne):
                        if s[e] != 0:
                            for i in range(n):
                                li = kk[e] * load[e, i]
                                for j in range(n):
                                    Aw[i, j] += li * coord[e, j]
                    for kcol in range(n):
                        piv_row = kcol
                        big = abs(Aw[kcol, kcol])
                        for i in range(kcol + 1, n):
                            if abs(Aw[i, kcol]) > big:
                                big = abs(Aw[i, kcol])
                                piv_row = i
                        if piv_row != kcol:
                            for j in range(n):
                                tmp = Aw[kcol, j]
                                Aw[kcol, j] = Aw[piv_row, j]
                                Aw[piv_row, j] = tmp
                            tmp = rhs[kcol]
                            rhs[kcol] = rhs[piv_row]
                            rhs[piv_row] = tmp
                        for i in range(kcol + 1, n):
                            f = Aw[i, kcol] / Aw[kcol, kcol]
                            if f != 0.0:
                                for j in range(kcol + 1, n):
                                    Aw[i, j] -= f * Aw[kcol, j]
                                rhs[i] -= f * rhs[kcol]
                    for kcol in range(n - 1, -1, -1):
                        acc = rhs[kcol]
                        for j in range(kcol + 1, n):
                            acc -= Aw[kcol, j] * dx[j]
                        dx[kcol] = acc / Aw[kcol, kcol]
                else:
                    idx = 0
                    mult = 1
                    for e in range(ne):
                        idx += (s[e] + 1) * mult
                        mult *= 3
                    for i in range(n):
                        acc = 0.0
                        for j in range(n):
                            acc += Ainv[idx, i, j] * rhs[j]
                        dx[i] = acc
                ok = True
                for e in range(ne):
                    acc = un[e]
                    for j in range(n):
                        acc += coord[e, j] * dx[j]
                    unew[e] = acc
                    b = gap[e]
                    if s[e] > 0:
                        viol = b - acc
                    elif s[e] < 0:
                        viol = acc + b
                    else:
                        viol = abs(acc) - b
                    if viol > state_tol[e]:
                        ok = False
                if ok:
                    break
                for e in range(ne):
                    s[e] = 1 if unew[e] > gap[e] else (-1 if unew[e] < -gap[e] else 0)
            if not ok:
                fallbacks += 1
                if _fallback(s, varying, Ainv, A0, load, coord, kk, gap, state_tol, r0, un, rhs,
                             Aw, dx, unew, s_try, best_s, best_dx):
                    unresolved += 1
            # -- Newmark update and blow-up check
            blown = False
            for i in range(n):
                vi = a1 * dx[i] - v[i]
                a[i] = a4 * dx[i] - a5 * v[i] - a[i]
                v[i] = vi
                x[i] += dx[i]
                if not (abs(x[i]) <= max_abs and abs(v[i]) < np.inf):
                    blown = True
            if blown:
                status = STATUS_BLOWUP
                break
            if step == next_rec and slot < n_rec:
                for i in range(n):
                    x_rec[i, slot] = x[i]
                    v_rec[i, slot] = v[i]
                slot += 1
                next_rec += rec_stride
        if status != STATUS_OK:
            break
        for i in range(n):
            x_poi[i, p + 1] = x[i]
            v_poi[i, p + 1] = v[i]
    counters[0] += iters
    counters[1] += fallbacks
    counters[2] += unresolved
    return status, step


# -- scalar 2-DOF, 1-element pieces (every quantity a scalar; compiled under the kernel's _FMA)


@njit(cache=True, inline="always")
def _setup2(Ainv, kc, l1, l2, Fc, Fs, Ec, Es):
    """Per state ``s`` (index ``s + 1``) the entries of ``A_s^-1`` and ``A_s^-1 (kc load)``;
    the harmonic coefficients as contiguous rows."""
    i11 = np.empty(3)
    i12 = np.empty(3)
    i21 = np.empty(3)
    i22 = np.empty(3)
    g1 = np.empty(3)
    g2 = np.empty(3)
    for k in range(3):
        i11[k], i12[k], i21[k], i22[k] = Ainv[k, 0, 0], Ainv[k, 0, 1], Ainv[k, 1, 0], Ainv[k, 1, 1]
        g1[k] = kc * (i11[k] * l1 + i12[k] * l2)
        g2[k] = kc * (i21[k] * l1 + i22[k] * l2)
    return (i11, i12, i21, i22, g1, g2, Fc[0].copy(), Fc[1].copy(), Fs[0].copy(), Fs[1].copy(),
            Ec[0].copy(), Es[0].copy())


@njit(cache=True, inline="always")
def _initial2(x1, x2, v1, v2, f01, f02, e0, fc1, fc2, ec, w1, w2, b, kc, l1, l2,
              c11, c12, c21, c22, k11, k12, k21, k22, n11, n12, n21, n22):
    """Deflection, contact state and acceleration from equilibrium at ``tau = 0``."""
    F1, F2, E = f01, f02, e0
    for j in range(fc1.size):
        F1 += fc1[j]
        F2 += fc2[j]
        E += ec[j]
    u = w1 * x1 + w2 * x2 - E
    s = 1 if u > b else (-1 if u < -b else 0)
    g = u - s * b if s != 0 else 0.0
    r1 = F1 - (c11 * v1 + c12 * v2) - (k11 * x1 + k12 * x2) - kc * g * l1
    r2 = F2 - (c21 * v1 + c22 * v2) - (k21 * x1 + k22 * x2) - kc * g * l2
    return u, s, n11 * r1 + n12 * r2, n21 * r1 + n22 * r2


@njit(cache=True, fastmath=_FMA, _nrt=False)
def _excitation2(last, zr, zi, rot_c, rot_s, f01, f02, e0, fc1, fc2, fs1, fs2, ec, es):
    """Phases advanced to ``tau_{n+1}`` (1 at the period end, ``last``); forcing and offset
    there."""
    F1, F2, E = f01, f02, e0
    if last:
        for j in range(zr.size):  # exact phase 0 at the period end: no drift
            zr[j] = 1.0
            zi[j] = 0.0
            F1 += fc1[j]
            F2 += fc2[j]
            E += ec[j]
    else:
        for j in range(zr.size):
            cr = zr[j] * rot_c[j] - zi[j] * rot_s[j]
            ci = zr[j] * rot_s[j] + zi[j] * rot_c[j]
            zr[j] = cr
            zi[j] = ci
            F1 += fc1[j] * cr + fs1[j] * ci
            F2 += fc2[j] * cr + fs2[j] * ci
            E += ec[j] * cr + es[j] * ci
    return F1, F2, E


@njit(cache=True, fastmath=_FMA, _nrt=False)
def _iteration2(max_iter, s, un, r1, r2, b, tol, w1, w2, i11, i12, i21, i22, g1, g2):
    """Contact-state iteration of one step. Returns (consistent, s, d1, d2, unew,
    iterations)."""
    ok = False
    d1 = 0.0
    d2 = 0.0
    unew = un
    iters = 0
    for _ in range(max_iter):
        iters += 1
        k = s + 1
        d1 = i11[k] * r1 + i12[k] * r2
        d2 = i21[k] * r1 + i22[k] * r2
        if s != 0:
            c = un - s * b
            d1 -= c * g1[k]
            d2 -= c * g2[k]
        unew = un + (w1 * d1 + w2 * d2)
        if s > 0:
            ok = unew >= b - tol
        elif s < 0:
            ok = unew <= -b + tol
        else:
            ok = abs(unew) <= b + tol
        if ok:
            break
        s = 1 if unew > b else (-1 if unew < -b else 0)
    return ok, s, d1, d2, unew, iters


@njit(cache=True, fastmath=_FMA, _nrt=False)
def _fallback2(un, r1, r2, b, tol, w1, w2, i11, i12, i21, i22, g1, g2):
    """One element: the three states in turn, the consistent or least violating one.
    Returns (s, d1, d2, unresolved)."""
    best = np.inf
    bs = 0
    bd1 = 0.0
    bd2 = 0.0
    for st in (-1, 0, 1):
        k = st + 1
        t1 = i11[k] * r1 + i12[k] * r2
        t2 = i21[k] * r1 + i22[k] * r2
        if st != 0:
            c = un - st * b
            t1 -= c * g1[k]
            t2 -= c * g2[k]
        uu = un + w1 * t1 + w2 * t2
        worst = _violation(uu, st, b) - tol
        if worst < best:
            best, bs, bd1, bd2 = worst, st, t1, t2
    return bs, bd1, bd2, best > 0.0


@njit(cache=True, inline="always")
def _blown2(x1, x2, v1, v2, max_abs):
    return not (abs(x1) <= max_abs and abs(x2) <= max_abs
                and abs(v1) < np.inf and abs(v2) < np.inf)


@njit(cache=True, fastmath=_FMA)
def _run_scalar2(x0, v0, dt, nsp, n_periods, M, C, K, Minv, P2, Ainv,
                 load, coord, k0, gap, rot_c, rot_s, F0, Fc, Fs, E0, Ec, Es,
                 state_tol, max_iter, max_abs, rec_start, rec_stride, x_rec, v_rec,
                 x_poi, v_poi, counters):
    """The 2-DOF, 1-element, constant-stiffness case with every quantity in a scalar.

    Same scheme as :func:`_run_generic`, its sums written as balanced trees and compiled with
    FMA contraction (:data:`_FMA`), so results agree with it to rounding; the scalars let the
    compiler keep the state in registers.
    """
    nh = rot_c.size
    n_rec = x_rec.shape[1]
    a1, a4, a5 = _newmark_coefficients(dt)
    m11, m12, m21, m22 = _entries2(M)
    p11, p12, p21, p22 = _entries2(P2)
    k11, k12, k21, k22 = _entries2(K)
    c11, c12, c21, c22 = _entries2(C)
    n11, n12, n21, n22 = _entries2(Minv)
    l1, l2 = load[0, 0], load[0, 1]
    w1, w2 = coord[0, 0], coord[0, 1]
    kc = k0[0]
    b = gap[0]
    tol = state_tol[0]
    i11, i12, i21, i22, g1, g2, fc1, fc2, fs1, fs2, ec, es = _setup2(Ainv, kc, l1, l2, Fc, Fs,
                                                                      Ec, Es)
    f01, f02 = F0[0], F0[1]
    e0 = E0[0]
    zr = np.ones(nh)
    zi = np.zeros(nh)

    x1, x2 = x0[0], x0[1]
    v1, v2 = v0[0], v0[1]
    u, s, acc1, acc2 = _initial2(x1, x2, v1, v2, f01, f02, e0, fc1, fc2, ec, w1, w2, b, kc, l1,
                                 l2, c11, c12, c21, c22, k11, k12, k21, k22, n11, n12, n21, n22)

    slot = 0
    next_rec = rec_start
    if next_rec == 0 and n_rec > 0:
        x_rec[0, 0], x_rec[1, 0], v_rec[0, 0], v_rec[1, 0] = x1, x2, v1, v2
        slot = 1
        next_rec += rec_stride
    x_poi[0, 0], x_poi[1, 0], v_poi[0, 0], v_poi[1, 0] = x1, x2, v1, v2

    iters = 0
    fallbacks = 0
    unresolved = 0
    step = 0
    for p in range(n_periods):
        for jstep in range(nsp):
            step += 1
            F1, F2, E = _excitation2(jstep == nsp - 1, zr, zi, rot_c, rot_s, f01, f02, e0, fc1,
                                     fc2, fs1, fs2, ec, es)
            r1 = (F1 + (p11 * v1 + p12 * v2)) + ((m11 * acc1 + m12 * acc2) - (k11 * x1 + k12 * x2))
            r2 = (F2 + (p21 * v1 + p22 * v2)) + ((m21 * acc1 + m22 * acc2) - (k21 * x1 + k22 * x2))
            un = w1 * x1 + w2 * x2 - E
            ok, s, d1, d2, unew, it = _iteration2(max_iter, s, un, r1, r2, b, tol, w1, w2,
                                                  i11, i12, i21, i22, g1, g2)
            iters += it
            if not ok:
                fallbacks += 1
                s, d1, d2, bad = _fallback2(un, r1, r2, b, tol, w1, w2, i11, i12, i21, i22,
                                            g1, g2)
                if bad:
                    unresolved += 1
            nv1 = a1 * d1 - v1
            nv2 = a1 * d2 - v2
            acc1 = a4 * d1 - (a5 * v1 + acc1)
            acc2 = a4 * d2 - (a5 * v2 + acc2)
            v1, v2 = nv1, nv2
            x1 += d1
            x2 += d2
            if _blown2(x1, x2, v1, v2, max_abs):
                counters[0] += iters
                counters[1] += fallbacks
                counters[2] += unresolved
                return STATUS_BLOWUP, step
            if step == next_rec and slot < n_rec:
                x_rec[0, slot], x_rec[1, slot], v_rec[0, slot], v_rec[1, slot] = x1, x2, v1, v2
                slot += 1
                next_rec += rec_stride
        x_poi[0, p + 1], x_poi[1, p + 1], v_poi[0, p + 1], v_poi[1, p + 1] = x1, x2, v1, v2
    counters[0] += iters
    counters[1] += fallbacks
    counters[2] += unresolved
    return STATUS_OK, step


# ---- Python driver ---------------------------------------------------------------------------


@dataclass(frozen=True)
class _Prepared:
    """Everything the kernels need for one (system, W, N)."""

    ex: Excitation
    nsp: int
    dt: float
    M: np.ndarray
    C: np.ndarray
    K: np.ndarray
    Minv: np.ndarray
    P2: np.ndarray
    A0: np.ndarray
    Ainv: np.ndarray
    varying: bool
    rot_c: np.ndarray
    rot_s: np.ndarray
    state_tol: np.ndarray
    kernel: str


def prepare(system: System, omega: float, options: NewmarkOptions) -> _Prepared:
    """Matrices, inverses per contact state and phase rotations for ``system`` at ``W``."""
    ex = Excitation.from_system(system, omega)
    nsp = options.steps_per_period or default_steps_per_period(system, omega)
    T = 2.0 * np.pi / omega
    dt = T / nsp
    M = np.ascontiguousarray(system.mass, dtype=float)
    C = np.ascontiguousarray(system.damping, dtype=float)
    K = np.ascontiguousarray(system.stiffness, dtype=float)
    n, ne = ex.n_dof, ex.n_elements
    A0 = (4.0 / dt**2) * M + (2.0 / dt) * C + K
    varying = ex.varying_stiffness or 3**ne * n * n > _MAX_PRECOMPUTED_ENTRIES
    if varying:
        Ainv = np.zeros((1, n, n))
    else:
        Ainv = np.empty((3**ne, n, n))
        for idx in range(3**ne):
            A = A0.copy()
            for e in range(ne):
                s = (idx // 3**e) % 3 - 1
                if s != 0:
                    A += ex.k0[e] * np.outer(ex.load[e], ex.coord[e])
            Ainv[idx] = np.linalg.inv(A)
    phase = 2.0 * np.pi * ex.harmonics / nsp
    tol = (np.full(ne, float(options.state_tol)) if options.state_tol is not None
           else 1e-12 * np.maximum(1.0, ex.gap))
    scalar_ok = n == 2 and ne == 1 and not varying
    kernel = options.kernel
    if kernel == "auto":
        kernel = "scalar2" if scalar_ok else "generic"
    require(kernel != "scalar2" or scalar_ok, "kernel",
            "generic unless the system has 2 DOF, 1 element and constant stiffness", kernel)
    return _Prepared(ex, int(nsp), float(dt), M, C, K, np.linalg.inv(M),
                     (4.0 / dt) * M + C, A0, Ainv, bool(varying),
                     np.cos(phase), np.sin(phase), tol, kernel)


def run_newmark(
    system: System,
    omega: float,
    n_periods: int,
    x0: np.ndarray,
    v0: np.ndarray,
    plan: RecordPlan,
    options: NewmarkOptions | None = None,
    prepared: _Prepared | None = None,
    period_offset: int = 0,
) -> RawRun:
    """Integrate ``n_periods`` base periods from ``(x0, v0)`` at ``tau = 0``.

    ``plan`` says which step indices to store (the Poincare samples at every period start
    are always stored). Raises :class:`IntegrationError` on blow-up or non-finite values;
    its ``time`` counts ``period_offset`` earlier periods (a run continued in pieces).
    """
    options = options or NewmarkOptions()
    pr = prepared or prepare(system, omega, options)
    ex = pr.ex
    n = ex.n_dof
    x_rec = np.zeros((n, plan.count))
    v_rec = np.zeros((n, plan.count))
    x_poi = np.zeros((n, n_periods + 1))
    v_poi = np.zeros((n, n_periods + 1))
    counters = np.zeros(3, dtype=np.int64)
    x0 = np.ascontiguousarray(x0, dtype=float)
    v0 = np.ascontiguousarray(v0, dtype=float)
    t0 = time.perf_counter()
    if pr.kernel == "scalar2":
        status, step = _run_scalar2(
            x0, v0, pr.dt, pr.nsp, int(n_periods), pr.M, pr.C, pr.K, pr.Minv, pr.P2, pr.Ainv,
            ex.load, ex.coord, ex.k0, ex.gap, pr.rot_c, pr.rot_s, ex.F0, ex.Fc, ex.Fs, ex.E0,
            ex.Ec, ex.Es, pr.state_tol, int(options.max_state_iterations),
            float(options.max_abs), plan.start, plan.stride, x_rec, v_rec, x_poi, v_poi,
            counters)
    else:
        status, step = _run_generic(
            x0, v0, pr.dt, pr.nsp, int(n_periods), pr.M, pr.C, pr.K, pr.Minv, pr.P2, pr.A0,
            pr.Ainv, pr.varying, ex.load, ex.coord, ex.k0, ex.gap, pr.rot_c, pr.rot_s, ex.F0,
            ex.Fc, ex.Fs, ex.E0, ex.Ec, ex.Es, ex.Kc, ex.Ks, pr.state_tol,
            int(options.max_state_iterations), float(options.max_abs), plan.start,
            plan.stride, x_rec, v_rec, x_poi, v_poi, counters)
    wall = time.perf_counter() - t0
    if status != STATUS_OK:
        raise IntegrationError(
            f"Newmark solution blew up (|x| > {options.max_abs:g} or non-finite)",
            time=period_offset * 2.0 * np.pi / omega + step * pr.dt,
            where=f"W={omega:.6g}, step {step}, dt={pr.dt:.3g}")
    tau = plan.times(pr.nsp, 2.0 * np.pi / omega)
    return RawRun(
        tau=tau, x=x_rec, v=v_rec, x_poincare=x_poi, v_poincare=v_poi, steps=int(step),
        wall_time=wall,
        stats={"state_iterations": int(counters[0]), "fallback_steps": int(counters[1]),
               "unresolved_steps": int(counters[2]), "kernel": pr.kernel,
               "steps_per_period": pr.nsp, "dt": pr.dt},
    )


__all__ = [
    "NewmarkOptions",
    "default_steps_per_period",
    "highest_natural_frequency",
    "prepare",
    "run_newmark",
]
