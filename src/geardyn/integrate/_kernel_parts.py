"""Compiled pieces of the Newmark kernels (:mod:`._kernels`) that run once per call or on rare
steps: set-up, the excitation table, the initial state, the all-combinations fallback of the
contact-state iteration and the tangent map across a kink.

None of these is called on the common path of a step: a call there costs what the step costs
(see :mod:`._kernels`). Two kinds:

* real functions (the excitation table, the fallbacks, the kink tangents): a call from a
  kernel is a real call, whose argument passing and reference counts only matter on the rare
  steps that take it;
* ``inline="always"`` pieces (set-up, the varying-stiffness solve, the helpers of the real
  functions), inlined by numba into their caller before typing: each compiled function costs
  its own pass through numba and LLVM plus a Python wrapper that unboxes every argument
  (0.1-1 s each, measured), so a piece used in one or two places is cheaper to compile inline;
  and the solve runs in a step loop, where a call costs (see :func:`solve_state`).

Everything is compiled with the kernels' :data:`FMA` flags, so the rounding of a piece is the
same wherever it runs. The kernels' disk cache does not see edits of a piece: clear
``integrate/__pycache__`` after one.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from geardyn import jit

jit.watch()  # a first run on a machine compiles; the CLI says so on a terminal

#: numba fastmath flags of every Newmark kernel and piece: only ``contract`` (a multiply and an
#: add may fuse into one FMA, rounded once); no reassociation, NaN and infinity semantics kept.
#: With the sums of the step written as balanced trees this shortens the step's dependency
#: chain: measured 14.2 -> 12.1 ns per step on the seed pair (Xeon 2.6 GHz); results change at
#: the rounding level only.
FMA = {"contract"}

#: the golden angle (radians): the tangent's start direction has components cos(1 + g i)
GOLDEN_ANGLE = 2.399963229728653


@njit(cache=True, fastmath=FMA, inline="always")
def tangent_start(n2, i):
    """Component ``i`` of the tangent's start direction in ``(x, v)`` (``n2 = 2 n``
    components): ``cos(1 + g i)`` with ``g`` the golden angle, normalised (every integrator's
    Lyapunov tangent starts here).

    Its components have distinct magnitudes, so it lies in no invariant subspace of a
    symmetric system. With two identical gears (the seed's pair) the in-phase and the
    relative motion decouple in the linear part and the mesh acts on the relative one only:
    ``(1, ..., 1)`` is purely in-phase, its growth is the in-phase exponent, and the mesh's
    exponent (a positive one in chaos) is seen only once rounding has seeded it."""
    acc = 0.0
    for j in range(n2):
        c = math.cos(1.0 + GOLDEN_ANGLE * j)
        acc += c * c
    return math.cos(1.0 + GOLDEN_ANGLE * i) / math.sqrt(acc)


@njit(cache=True, fastmath=FMA, inline="always")
def newmark_coefficients(dt):
    """``2/dt``, ``4/dt^2``, ``4/dt`` of the velocity and acceleration updates."""
    return 2.0 / dt, 4.0 / (dt * dt), 4.0 / dt


@njit(cache=True, fastmath=FMA, inline="always")
def entries2(A):
    """The four entries of a 2x2 matrix, row by row."""
    return A[0, 0], A[0, 1], A[1, 0], A[1, 1]


@njit(cache=True, fastmath=FMA)
def excitation_table(nsp, rot_c, rot_s, F0, Fc, Fs, E0, Ec, Es, k0, Kc, Ks, varying):
    """Forcing, element offsets and (``varying``) element stiffness at ``tau_{k+1}`` for the
    ``nsp`` steps ``k`` of one base period: columns ``F`` (``n_dof``), ``E`` (``n_el``) and
    ``k`` (``n_el``, only if ``varying``).

    The phases ``exp(i h_j W tau)`` advance by one complex multiply per step and are exactly 1
    at the period end (last row), so rounding cannot accumulate beyond one period; every
    period repeats the same rows, which is why one table serves a whole run.
    """
    n = F0.size
    ne = E0.size
    nh = rot_c.size
    tab = np.empty((nsp, n + ne + (ne if varying else 0)))
    zr = np.empty(nh)
    zi = np.empty(nh)
    for j in range(nh):
        zr[j] = 1.0
        zi[j] = 0.0
    for k in range(nsp):
        if k == nsp - 1:
            for j in range(nh):  # exact phase 0 at the period end: no drift
                zr[j] = 1.0
                zi[j] = 0.0
        else:
            for j in range(nh):
                cr = zr[j] * rot_c[j] - zi[j] * rot_s[j]
                ci = zr[j] * rot_s[j] + zi[j] * rot_c[j]
                zr[j] = cr
                zi[j] = ci
        for i in range(n):
            acc = F0[i]
            for j in range(nh):
                acc += Fc[i, j] * zr[j] + Fs[i, j] * zi[j]
            tab[k, i] = acc
        for e in range(ne):
            acc = E0[e]
            for j in range(nh):
                acc += Ec[e, j] * zr[j] + Es[e, j] * zi[j]
            tab[k, n + e] = acc
            if varying:
                rel = 1.0
                for j in range(nh):
                    rel += Kc[e, j] * zr[j] + Ks[e, j] * zi[j]
                tab[k, n + ne + e] = k0[e] * rel
    return tab


@njit(cache=True, fastmath=FMA, inline="always")
def solve_small(A, b, out):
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


@njit(cache=True, fastmath=FMA, inline="always")
def violation(u, s, b):
    """Distance of ``u`` outside the region of contact state ``s``."""
    if s > 0:
        return max(b - u, 0.0)
    if s < 0:
        return max(u + b, 0.0)
    return max(abs(u) - b, 0.0)


# ---- any system ------------------------------------------------------------------------------


@njit(cache=True, fastmath=FMA, inline="always")
def initial_state(x, v, table, C, K, Minv, coord, gap, load, r0, kk, s, u0, a):
    """Stiffness ``kk``, deflections ``u0``, contact states ``s`` and acceleration ``a`` from
    equilibrium at ``tau = 0`` (phase 0: the last row of ``table``)."""
    n = x.size
    ne = gap.size
    row = table.shape[0] - 1
    varying = table.shape[1] > n + ne
    for i in range(n):
        acc = table[row, i]
        for j in range(n):
            acc -= C[i, j] * v[j] + K[i, j] * x[j]
        r0[i] = acc
    for e in range(ne):
        if varying:
            kk[e] = table[row, n + ne + e]
        u = -table[row, n + e]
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


@njit(cache=True, fastmath=FMA, inline="always")
def assemble(s, kk, load, coord, A0, Aw):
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


@njit(cache=True, fastmath=FMA, inline="always")
def solve_state(s, kk, load, coord, A0, Aw, rhs, out):
    """``out = A_s^-1 rhs`` with ``A_s`` assembled in ``Aw`` (``rhs`` clobbered): the solve of a
    contact-state trial with time-varying stiffness. Inlined: as two calls per trial it ran
    the 1- and 2-DOF varying-stiffness cases at half the speed (9 and 6 against 17 and 14 M
    steps/s)."""
    assemble(s, kk, load, coord, A0, Aw)
    solve_small(Aw, rhs, out)


@njit(cache=True, fastmath=FMA)
def fallback(s, varying, Ainv, A0, load, coord, kk, gap, state_tol, r0, un, rhs, Aw, dx,
             unew, s_try, best_s, best_dx):
    """Every state combination in turn: the first consistent one, else the least inconsistent
    (a cycle of the state iteration, rare and only near kinks). Sets ``s``, ``dx`` and
    ``unew``; returns True if no combination was consistent. (Written out: as four inlined
    helpers it compiled 0.6 s slower.)"""
    n = r0.size
    ne = s.size
    best = np.inf
    n_comb = 1
    for _ in range(ne):
        n_comb *= 3
    for comb in range(n_comb):
        cc = comb
        idx = 0  # of the inverse of s_try (as in the kernels: digit e is s_e + 1)
        mult = 1
        for e in range(ne):
            s_try[e] = cc % 3 - 1
            idx += (s_try[e] + 1) * mult
            mult *= 3
            cc //= 3
        for i in range(n):
            rhs[i] = r0[i]
        for e in range(ne):
            if s_try[e] != 0:
                c = kk[e] * (un[e] - s_try[e] * gap[e])
                for i in range(n):
                    rhs[i] -= c * load[e, i]
        if varying:
            solve_state(s_try, kk, load, coord, A0, Aw, rhs, dx)
        else:
            for i in range(n):
                acc = 0.0
                for j in range(n):
                    acc += Ainv[idx, i, j] * rhs[j]
                dx[i] = acc
        worst = -np.inf
        for e in range(ne):
            acc = un[e]
            for j in range(n):
                acc += coord[e, j] * dx[j]
            unew[e] = acc
            worst = max(worst, violation(acc, s_try[e], gap[e]) - state_tol[e])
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
        acc = un[e]
        for j in range(n):
            acc += coord[e, j] * dx[j]
        unew[e] = acc
    return best > 0.0


@njit(cache=True, fastmath=FMA, inline="always")
def tangent_accel(s, kk, C, K, Minv, load, coord, tx, tv, ta, ty):
    """``ta`` from the linearised equilibrium in states ``s`` with stiffnesses ``kk``."""
    n = tx.size
    for i in range(n):
        acc = 0.0
        for j in range(n):
            acc -= C[i, j] * tv[j] + K[i, j] * tx[j]
        ty[i] = acc
    for e in range(kk.size):
        if s[e] != 0:
            c = 0.0
            for j in range(n):
                c += coord[e, j] * tx[j]
            for i in range(n):
                ty[i] -= kk[e] * c * load[e, i]
    for i in range(n):
        acc = 0.0
        for j in range(n):
            acc += Minv[i, j] * ty[j]
        ta[i] = acc


@njit(cache=True, fastmath=FMA)
def kink_tangent(u0, u1, s_start, s_end, gap, k_start, k_end, dt, M, C, K, Minv, load, coord,
                 tx, tv, ta, Aw, ty, te, k_mid, s_mid, cuts):
    """Tangent over a step in which some contact state changes (any system).

    As :func:`kink_tangent2`: cuts where an interpolated deflection crosses its ``+-b``,
    one Newmark tangent step per piece in the states of its midpoint, the element stiffness
    interpolated linearly in time to the piece end, and the tangent acceleration restarted
    from the linearised equilibrium at every cut.
    """
    n = tx.size
    ne = gap.size
    nc = 0
    for e in range(ne):
        du = u1[e] - u0[e]
        if du != 0.0:
            for side in range(2):
                th = ((gap[e] if side == 0 else -gap[e]) - u0[e]) / du
                if 0.0 < th < 1.0:
                    # insertion into the sorted cuts (a handful at most)
                    k = nc
                    while k > 0 and cuts[k - 1] > th:
                        cuts[k] = cuts[k - 1]
                        k -= 1
                    cuts[k] = th
                    nc += 1
    cuts[nc] = 1.0
    nc += 1
    lo = 0.0
    for e in range(ne):
        s_mid[e] = s_start[e]  # the states the tangent acceleration is consistent with
    for c in range(nc):
        hi = cuts[c]
        if hi <= lo:
            continue
        changed = False
        for e in range(ne):
            mid = u0[e] + 0.5 * (lo + hi) * (u1[e] - u0[e])
            st = 1 if mid > gap[e] else (-1 if mid < -gap[e] else 0)
            if st != s_mid[e]:
                changed = True
                s_mid[e] = st
            k_mid[e] = k_start[e] + lo * (k_end[e] - k_start[e])
        if changed:
            tangent_accel(s_mid, k_mid, C, K, Minv, load, coord, tx, tv, ta, ty)
        h = (hi - lo) * dt
        if h > 1e-12 * dt:
            q = 4.0 / (h * h)
            r = 2.0 / h
            p = 4.0 / h
            for e in range(ne):
                k_mid[e] = k_start[e] + hi * (k_end[e] - k_start[e])
            for i in range(n):
                acc = 0.0
                for j in range(n):
                    Aw[i, j] = q * M[i, j] + r * C[i, j] + K[i, j]
                    acc += (p * M[i, j] + C[i, j]) * tv[j] + M[i, j] * ta[j] - K[i, j] * tx[j]
                ty[i] = acc
            for e in range(ne):
                if s_mid[e] != 0:
                    c2 = 0.0
                    for j in range(n):
                        c2 += coord[e, j] * tx[j]
                    for i in range(n):
                        li = k_mid[e] * load[e, i]
                        ty[i] -= li * c2
                        for j in range(n):
                            Aw[i, j] += li * coord[e, j]
            solve_small(Aw, ty, te)
            for i in range(n):
                nt = r * te[i] - tv[i]
                ta[i] = q * te[i] - p * tv[i] - ta[i]
                tv[i] = nt
                tx[i] += te[i]
        lo = hi
    same = True
    for e in range(ne):
        if s_mid[e] != s_end[e]:
            same = False
    if not same:
        tangent_accel(s_end, k_end, C, K, Minv, load, coord, tx, tv, ta, ty)


# ---- 2 DOF, 1 element, constant stiffness (every quantity a scalar) --------------------------


@njit(cache=True, fastmath=FMA, inline="always")
def setup2(Ainv, kc, l1, l2):
    """Per state ``s`` (index ``s + 1``) the entries of ``A_s^-1`` and ``A_s^-1 (kc load)``."""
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
    return i11, i12, i21, i22, g1, g2


@njit(cache=True, fastmath=FMA, inline="always")
def initial2(x1, x2, v1, v2, F1, F2, E, w1, w2, b, kc, l1, l2,
             c11, c12, c21, c22, k11, k12, k21, k22, n11, n12, n21, n22):
    """Deflection, contact state and acceleration from equilibrium at ``tau = 0`` (forcing
    ``F1, F2`` and offset ``E`` there)."""
    u = w1 * x1 + w2 * x2 - E
    s = 1 if u > b else (-1 if u < -b else 0)
    g = u - s * b if s != 0 else 0.0
    r1 = F1 - (c11 * v1 + c12 * v2) - (k11 * x1 + k12 * x2) - kc * g * l1
    r2 = F2 - (c21 * v1 + c22 * v2) - (k21 * x1 + k22 * x2) - kc * g * l2
    return u, s, n11 * r1 + n12 * r2, n21 * r1 + n22 * r2


@njit(cache=True, fastmath=FMA)
def fallback2(un, r1, r2, b, tol, w1, w2, i11, i12, i21, i22, g1, g2):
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
        worst = violation(uu, st, b) - tol
        if worst < best:
            best, bs, bd1, bd2 = worst, st, t1, t2
    return bs, bd1, bd2, best > 0.0


@njit(cache=True, fastmath=FMA, inline="always")
def substep2(h, st, kc, m11, m12, m21, m22, c11, c12, c21, c22, k11, k12, k21, k22,
             l1, l2, w1, w2, tx1, tx2, tv1, tv2, ta1, ta2):
    """One Newmark tangent step of length ``h`` in contact state ``st`` (2-DOF, explicit)."""
    q = 4.0 / (h * h)
    r = 2.0 / h
    sk = kc if st != 0 else 0.0
    A11 = q * m11 + r * c11 + k11 + sk * l1 * w1
    A12 = q * m12 + r * c12 + k12 + sk * l1 * w2
    A21 = q * m21 + r * c21 + k21 + sk * l2 * w1
    A22 = q * m22 + r * c22 + k22 + sk * l2 * w2
    f = sk * (w1 * tx1 + w2 * tx2)
    p = 4.0 / h
    y1 = (p * m11 + c11) * tv1 + (p * m12 + c12) * tv2 + m11 * ta1 + m12 * ta2 \
        - k11 * tx1 - k12 * tx2 - f * l1
    y2 = (p * m21 + c21) * tv1 + (p * m22 + c22) * tv2 + m21 * ta1 + m22 * ta2 \
        - k21 * tx1 - k22 * tx2 - f * l2
    det = A11 * A22 - A12 * A21
    e1 = (A22 * y1 - A12 * y2) / det
    e2 = (A11 * y2 - A21 * y1) / det
    nv1 = r * e1 - tv1
    nv2 = r * e2 - tv2
    na1 = q * e1 - p * tv1 - ta1
    na2 = q * e2 - p * tv2 - ta2
    return tx1 + e1, tx2 + e2, nv1, nv2, na1, na2


@njit(cache=True, fastmath=FMA, inline="always")
def accel2(st, kc, c11, c12, c21, c22, k11, k12, k21, k22, n11, n12, n21, n22,
           l1, l2, w1, w2, tx1, tx2, tv1, tv2):
    """Tangent acceleration from the linearised equilibrium in state ``st`` (2-DOF)."""
    f = kc * (w1 * tx1 + w2 * tx2) if st != 0 else 0.0
    t1 = -(c11 * tv1 + c12 * tv2) - (k11 * tx1 + k12 * tx2) - f * l1
    t2 = -(c21 * tv1 + c22 * tv2) - (k21 * tx1 + k22 * tx2) - f * l2
    return n11 * t1 + n12 * t2, n21 * t1 + n22 * t2


@njit(cache=True, fastmath=FMA)
def kink_tangent2(u0, u1, s_start, s_end, b, dt, kc, m11, m12, m21, m22, c11, c12, c21, c22,
                  k11, k12, k21, k22, n11, n12, n21, n22, l1, l2, w1, w2,
                  tx1, tx2, tv1, tv2, ta1, ta2):
    """Tangent over a step in which the contact state changes (2-DOF, one element).

    The step is cut where the deflection, interpolated linearly from ``u0`` (at ``tau_n``) to
    ``u1`` (at ``tau_{n+1}``), crosses ``+-b``; each piece is one Newmark tangent step in the
    state of its midpoint, and at every cut the tangent acceleration restarts from the
    linearised equilibrium of the new state (it jumps there; displacement and velocity do
    not: the vector field is continuous, so there is no saltation).
    """
    du = u1 - u0
    c1 = 2.0
    c2 = 2.0
    if du != 0.0:
        ta_ = (b - u0) / du
        tb_ = (-b - u0) / du
        if ta_ > tb_:
            ta_, tb_ = tb_, ta_
        if 0.0 < ta_ < 1.0:
            c1 = ta_
        if 0.0 < tb_ < 1.0:
            if c1 > 1.0:
                c1 = tb_
            else:
                c2 = tb_
    cur = s_start  # the state the tangent acceleration is consistent with
    lo = 0.0
    for piece in range(3):
        hi = c1 if piece == 0 else (c2 if piece == 1 else 1.0)
        if hi > 1.0:
            hi = 1.0
        if hi <= lo and piece < 2:
            continue
        mid = u0 + 0.5 * (lo + hi) * du
        st = 1 if mid > b else (-1 if mid < -b else 0)
        if st != cur:
            ta1, ta2 = accel2(st, kc, c11, c12, c21, c22, k11, k12, k21, k22, n11, n12, n21,
                              n22, l1, l2, w1, w2, tx1, tx2, tv1, tv2)
            cur = st
        h = (hi - lo) * dt
        if h > 1e-12 * dt:
            tx1, tx2, tv1, tv2, ta1, ta2 = substep2(
                h, st, kc, m11, m12, m21, m22, c11, c12, c21, c22, k11, k12, k21, k22,
                l1, l2, w1, w2, tx1, tx2, tv1, tv2, ta1, ta2)
        lo = hi
        if lo >= 1.0:
            break
    if cur != s_end:
        ta1, ta2 = accel2(s_end, kc, c11, c12, c21, c22, k11, k12, k21, k22, n11, n12, n21,
                          n22, l1, l2, w1, w2, tx1, tx2, tv1, tv2)
    return tx1, tx2, tv1, tv2, ta1, ta2

