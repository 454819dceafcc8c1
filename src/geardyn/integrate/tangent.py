"""Newmark with its tangent (variational) map: Poincare samples, waveform samples, deflection
extremes and the largest Lyapunov exponent in one compiled call.

This is the recording half of a bifurcation or basin computation (:mod:`geardyn.analysis`):
the transient is integrated by :func:`geardyn.integrate.newmark.run_newmark`, the recorded
window by :func:`run_tangent`, which advances the same Newmark scheme (the same arithmetic as
the kernels of :mod:`.newmark`, so the trajectory agrees with theirs to rounding) and, alongside,
one tangent vector.

Tangent map. One Newmark step solves ``A_s dx = F + P2 v + M a - K x - sum_e |s_e| k_e load_e
(u_e - s_e b_e)`` for the contact state ``s`` consistent at the new point. The dead zone is
continuous and piecewise linear, so the step is a continuous, piecewise-linear map of the state
``(x, v, a)``; its derivative on the piece of the step's state ``s`` is exact and needs no
saltation matrix (the vector field has no jump at a kink, only its slope changes):

    A_s d(dx) = P2 dv + M da - K dx - sum_e |s_e| k_e(tau_{n+1}) load_e (w_e . dx),
    dv' = (2/dt) d(dx) - dv,   da' = (4/dt^2) d(dx) - (4/dt) dv - da,   dx' = dx + d(dx).

This is the Newmark discretisation of the variational equation ``M y'' + C y' + K y +
sum_e |s_e| k_e load_e (w_e . y) = 0`` linearised with the contact state of the current step.
Used as is in a step where a contact state changes, it would charge the whole step to the new
state: an O(dt) error at every kink, which measured several per cent of the exponent at 800
steps per period and did not converge monotonically. Such a step is therefore cut where the
deflection, interpolated linearly between the step's ends, crosses ``+-b``; each piece is one
Newmark tangent step of its own length in the state of its midpoint (element stiffness
interpolated in time), and at every cut the tangent acceleration restarts from the linearised
equilibrium of the new state (it jumps there; ``y`` and ``y'`` do not). The exponent is then
second order in the step (measured: the same to 1e-4 at 800 and 25 600 steps per period). The
trajectory itself is not changed: it is the plain Newmark one.

The tangent starts as ``(dx, dv) = (1, ..., 1) / sqrt(2 n)`` with ``da`` from the linearised
equilibrium, is integrated through ``n_warm`` periods to align with the leading direction, and
over each of the ``n_rec`` recorded periods its growth ``|(dx, dv)|`` is logged and it is
renormalised (once per base period: growth or decay over one period stays far inside the
range of a double for any damping met in practice). The largest Lyapunov exponent is
``sum(log_growth) / (n_rec T)`` per unit ``tau`` (``T = 2 pi / W``).

Samples. ``samples_per_period`` (``m``, dividing ``N``) instants per recorded period, at
``tau = k T + j T / m``, of ``q = qvec . x`` and ``dq = qvec . v`` (for the FFT spectrum); the
extremes of every element deflection ``u_e = w_e . x - E_e(tau)`` over every step of the
recorded window (impact regime, :func:`geardyn.harmonic.solution.classify_impact`).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
from numba import njit

from geardyn.errors import IntegrationError, require
from geardyn.integrate.newmark import (
    _FMA,
    STATUS_BLOWUP,
    STATUS_OK,
    NewmarkOptions,
    _blown2,
    _entries2,
    _excitation2,
    _fallback,
    _fallback2,
    _initial2,
    _initial_state,
    _iteration2,
    _newmark_coefficients,
    _Prepared,
    _setup2,
    _solve_small,
    prepare,
)
from geardyn.model.system import System


@dataclass(frozen=True)
class TangentRun:
    """What :func:`run_tangent` records over ``n_rec`` base periods.

    ``x_poincare``, ``v_poincare`` (``n_dof x (n_rec + 1)``): the state at every period start
    of the recorded window, its start included. ``q``, ``dq`` (``n_rec * m``): samples of
    ``qvec . x`` and ``qvec . v`` at ``m`` instants per period. ``u_min``, ``u_max``
    (``n_el``): extremes of the element deflections over every step. ``log_growth``
    (``n_rec``): log of the tangent-vector growth over each recorded period (zeros when the
    tangent was not integrated). ``period``: ``T``.
    """

    x_poincare: np.ndarray
    v_poincare: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    u_min: np.ndarray
    u_max: np.ndarray
    log_growth: np.ndarray
    period: float
    samples_per_period: int
    steps: int
    wall_time: float
    stats: dict

    @property
    def lyapunov(self) -> float:
        """Largest Lyapunov exponent per unit ``tau`` (``nan`` without a tangent)."""
        if not self.stats.get("tangent", False) or self.log_growth.size == 0:
            return float("nan")
        return float(np.sum(self.log_growth) / (self.log_growth.size * self.period))

    @property
    def final_state(self) -> tuple[np.ndarray, np.ndarray]:
        return self.x_poincare[:, -1].copy(), self.v_poincare[:, -1].copy()


# ---- compiled kernels ----------------------------------------------------------------------
# The trajectory half of a step is that of the kernels of .newmark: the scalar kernel calls the
# same step helpers, the generic one writes its step loop out as ``_run_generic`` does and
# shares its set-up and fallback (see the note in .newmark on what a helper call costs).


@njit(cache=True, fastmath=_FMA)
def _tangent_scalar2(x0, v0, dt, nsp, n_warm, n_rec, M, C, K, Minv, P2, Ainv,
                     load, coord, k0, gap, rot_c, rot_s, F0, Fc, Fs, E0, Ec, Es,
                     state_tol, max_iter, max_abs, qvec, stride, tangent,
                     x_poi, v_poi, q_smp, dq_smp, u_ext, log_growth, counters):
    """2-DOF, 1-element, constant stiffness: the arithmetic of ``_run_scalar2`` (balanced sums,
    FMA contraction) plus tangent."""
    nh = rot_c.size
    a1, a4, a5 = _newmark_coefficients(dt)
    m11, m12, m21, m22 = _entries2(M)
    p11, p12, p21, p22 = _entries2(P2)
    k11, k12, k21, k22 = _entries2(K)
    c11, c12, c21, c22 = _entries2(C)
    n11, n12, n21, n22 = _entries2(Minv)
    l1, l2 = load[0, 0], load[0, 1]
    w1, w2 = coord[0, 0], coord[0, 1]
    qv1, qv2 = qvec[0], qvec[1]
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
    E = e0  # the offset at the window start (phase 0), set for n_warm = 0 by the first step
    for j in range(nh):
        E += ec[j]
    # tangent: (1, 1, 1, 1)/2 in (x, v), acceleration from the linearised equilibrium
    tx1 = tx2 = tv1 = tv2 = 0.5
    ta1 = ta2 = 0.0
    if tangent:
        sc = kc * (w1 * tx1 + w2 * tx2) if s != 0 else 0.0
        t1 = -(c11 * tv1 + c12 * tv2) - (k11 * tx1 + k12 * tx2) - sc * l1
        t2 = -(c21 * tv1 + c22 * tv2) - (k21 * tx1 + k22 * tx2) - sc * l2
        ta1 = n11 * t1 + n12 * t2
        ta2 = n21 * t1 + n22 * t2
    umin = u
    umax = u
    u_prev = u

    iters = 0
    fallbacks = 0
    unresolved = 0
    step = 0
    n_periods = n_warm + n_rec
    for p in range(n_periods):
        rec = p >= n_warm
        pr = p - n_warm
        if rec:
            if pr == 0:
                x_poi[0, 0], x_poi[1, 0], v_poi[0, 0], v_poi[1, 0] = x1, x2, v1, v2
                # deflection at the window start (E is at phase 0 here)
                umin = w1 * x1 + w2 * x2 - E
                umax = umin
        # sample at jstep = 0, stride, 2 stride, ... (a countdown: an integer division per
        # step measured several ns, the divider's throughput)
        slot = pr * (nsp // stride)
        left = 0
        for jstep in range(nsp):
            if rec:
                if left == 0:
                    q_smp[slot] = qv1 * x1 + qv2 * x2
                    dq_smp[slot] = qv1 * v1 + qv2 * v2
                    slot += 1
                    left = stride
                left -= 1
            step += 1
            F1, F2, E = _excitation2(jstep == nsp - 1, zr, zi, rot_c, rot_s, f01, f02, e0, fc1,
                                     fc2, fs1, fs2, ec, es)
            r1 = (F1 + (p11 * v1 + p12 * v2)) + ((m11 * acc1 + m12 * acc2) - (k11 * x1 + k12 * x2))
            r2 = (F2 + (p21 * v1 + p22 * v2)) + ((m21 * acc1 + m22 * acc2) - (k21 * x1 + k22 * x2))
            un = w1 * x1 + w2 * x2 - E
            s_prev = s
            ok, s, d1, d2, unew, it = _iteration2(max_iter, s, un, r1, r2, b, tol, w1, w2,
                                                  i11, i12, i21, i22, g1, g2)
            iters += it
            if not ok:
                fallbacks += 1
                s, d1, d2, bad = _fallback2(un, r1, r2, b, tol, w1, w2, i11, i12, i21, i22,
                                            g1, g2)
                if bad:
                    unresolved += 1
                unew = un + (w1 * d1 + w2 * d2)
            if tangent and s != s_prev:
                # a kink inside the step: linearise piece by piece (module docstring)
                tx1, tx2, tv1, tv2, ta1, ta2 = _kink_tangent2(
                    u_prev, unew, s_prev, s, b, dt, kc, m11, m12, m21, m22, c11, c12, c21, c22,
                    k11, k12, k21, k22, n11, n12, n21, n22,
                    l1, l2, w1, w2, tx1, tx2, tv1, tv2, ta1, ta2)
            elif tangent:
                # the same step linearised in the state s it ended in (module docstring)
                k = s + 1
                y1 = (p11 * tv1 + p12 * tv2) + ((m11 * ta1 + m12 * ta2) - (k11 * tx1 + k12 * tx2))
                y2 = (p21 * tv1 + p22 * tv2) + ((m21 * ta1 + m22 * ta2) - (k21 * tx1 + k22 * tx2))
                e1 = i11[k] * y1 + i12[k] * y2
                e2 = i21[k] * y1 + i22[k] * y2
                if s != 0:
                    c = w1 * tx1 + w2 * tx2
                    e1 -= c * g1[k]
                    e2 -= c * g2[k]
                nt1 = a1 * e1 - tv1
                nt2 = a1 * e2 - tv2
                ta1 = a4 * e1 - (a5 * tv1 + ta1)
                ta2 = a4 * e2 - (a5 * tv2 + ta2)
                tv1, tv2 = nt1, nt2
                tx1 += e1
                tx2 += e2
            nv1 = a1 * d1 - v1
            nv2 = a1 * d2 - v2
            acc1 = a4 * d1 - (a5 * v1 + acc1)
            acc2 = a4 * d2 - (a5 * v2 + acc2)
            v1, v2 = nv1, nv2
            x1 += d1
            x2 += d2
            u_prev = unew
            if rec:
                umin = min(umin, unew)
                umax = max(umax, unew)
            if _blown2(x1, x2, v1, v2, max_abs):
                counters[0] += iters
                counters[1] += fallbacks
                counters[2] += unresolved
                return STATUS_BLOWUP, step
        if tangent:
            nrm = math.sqrt(tx1 * tx1 + tx2 * tx2 + tv1 * tv1 + tv2 * tv2)
            if rec:
                log_growth[pr] = math.log(nrm) if nrm > 0.0 else -np.inf
            if nrm > 0.0 and nrm < np.inf:
                tx1 /= nrm
                tx2 /= nrm
                tv1 /= nrm
                tv2 /= nrm
                ta1 /= nrm
                ta2 /= nrm
        if rec:
            x_poi[0, pr + 1], x_poi[1, pr + 1] = x1, x2
            v_poi[0, pr + 1], v_poi[1, pr + 1] = v1, v2
    u_ext[0, 0] = umin
    u_ext[1, 0] = umax
    counters[0] += iters
    counters[1] += fallbacks
    counters[2] += unresolved
    return STATUS_OK, step


@njit(cache=True)
def _tangent_generic(x0, v0, dt, nsp, n_warm, n_rec, M, C, K, Minv, P2, A0, Ainv, varying,
                     load, coord, k0, gap, rot_c, rot_s, F0, Fc, Fs, E0, Ec, Es, Kc, Ks,
                     state_tol, max_iter, max_abs, qvec, stride, tangent,
                     x_poi, v_poi, q_smp, dq_smp, u_ext, log_growth, counters):
    """Any system: the arithmetic of ``_run_generic`` plus the tangent (module docstring)."""
    n = x0.size
    ne = k0.size
    nh = rot_c.size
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
    tx = np.full(n, 1.0 / math.sqrt(2.0 * n))
    tv = np.full(n, 1.0 / math.sqrt(2.0 * n))
    ta = np.zeros(n)
    ty = np.empty(n)
    te = np.empty(n)
    umin = np.empty(ne)
    umax = np.empty(ne)
    u_prev = np.empty(ne)
    kk_prev = np.empty(ne)
    s_prev = np.zeros(ne, dtype=np.int64)
    k_mid = np.empty(ne)
    s_mid = np.zeros(ne, dtype=np.int64)
    cuts = np.empty(2 * ne + 2)
    iters = 0
    fallbacks = 0
    unresolved = 0

    _initial_state(x, v, F0, Fc, C, K, Minv, E0, Ec, Kc, k0, coord, gap, load, r0, kk, s, u_prev,
                   a)
    for e in range(ne):
        umin[e] = u_prev[e]
        umax[e] = u_prev[e]
        kk_prev[e] = kk[e]
    if tangent:
        _tangent_accel(s, kk, C, K, Minv, load, coord, tx, tv, ta, ty)

    step = 0
    status = STATUS_OK
    m_per = nsp // stride
    for p in range(n_warm + n_rec):
        rec = p >= n_warm
        pr = p - n_warm
        if rec and pr == 0:
            for i in range(n):
                x_poi[i, 0] = x[i]
                v_poi[i, 0] = v[i]
            if n_warm > 0:
                # deflections at the window start (phase 0 of every harmonic)
                for e in range(ne):
                    u = -E0[e]
                    for j in range(nh):
                        u -= Ec[e, j]
                    for j in range(n):
                        u += coord[e, j] * x[j]
                    umin[e] = u
                    umax[e] = u
        slot = pr * m_per
        left = 0
        for jstep in range(nsp):
            if rec and left == 0:
                left = stride
                qa = 0.0
                qb = 0.0
                for i in range(n):
                    qa += qvec[i] * x[i]
                    qb += qvec[i] * v[i]
                q_smp[slot] = qa
                dq_smp[slot] = qb
                slot += 1
            if rec:
                left -= 1
            step += 1
            if jstep == nsp - 1:
                for j in range(nh):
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
            kink = False
            for e in range(ne):
                s_prev[e] = s[e]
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
                        piv = Aw[kcol, kcol]
                        for i in range(kcol + 1, n):
                            f = Aw[i, kcol] / piv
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
            if tangent:
                for e in range(ne):
                    if s[e] != s_prev[e]:
                        kink = True
            if kink:
                # a kink inside the step: linearise piece by piece (module docstring)
                _kink_tangent(u_prev, unew, s_prev, s, gap, kk_prev, kk, dt, M, C, K, Minv, load,
                              coord, tx, tv, ta, Aw, ty, te, k_mid, s_mid, cuts)
            elif tangent:
                for i in range(n):
                    acc = 0.0
                    for j in range(n):
                        acc += P2[i, j] * tv[j] + M[i, j] * ta[j] - K[i, j] * tx[j]
                    ty[i] = acc
                for e in range(ne):
                    if s[e] != 0:
                        c = 0.0
                        for j in range(n):
                            c += coord[e, j] * tx[j]
                        c *= kk[e]
                        for i in range(n):
                            ty[i] -= c * load[e, i]
                if varying:
                    for i in range(n):
                        for j in range(n):
                            Aw[i, j] = A0[i, j]
                    for e in range(ne):
                        if s[e] != 0:
                            for i in range(n):
                                li = kk[e] * load[e, i]
                                for j in range(n):
                                    Aw[i, j] += li * coord[e, j]
                    _solve_small(Aw, ty, te)
                else:
                    idx = 0
                    mult = 1
                    for e in range(ne):
                        idx += (s[e] + 1) * mult
                        mult *= 3
                    for i in range(n):
                        acc = 0.0
                        for j in range(n):
                            acc += Ainv[idx, i, j] * ty[j]
                        te[i] = acc
                for i in range(n):
                    nt = a1 * te[i] - tv[i]
                    ta[i] = a4 * te[i] - a5 * tv[i] - ta[i]
                    tv[i] = nt
                    tx[i] += te[i]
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
            for e in range(ne):
                u_prev[e] = unew[e]
                kk_prev[e] = kk[e]
            if rec:
                for e in range(ne):
                    umin[e] = min(umin[e], unew[e])
                    umax[e] = max(umax[e], unew[e])
        if status != STATUS_OK:
            break
        if tangent:
            acc = 0.0
            for i in range(n):
                acc += tx[i] * tx[i] + tv[i] * tv[i]
            nrm = math.sqrt(acc)
            if rec:
                log_growth[pr] = math.log(nrm) if nrm > 0.0 else -np.inf
            if nrm > 0.0 and nrm < np.inf:
                for i in range(n):
                    tx[i] /= nrm
                    tv[i] /= nrm
                    ta[i] /= nrm
        if rec:
            for i in range(n):
                x_poi[i, pr + 1] = x[i]
                v_poi[i, pr + 1] = v[i]
    for e in range(ne):
        u_ext[0, e] = umin[e]
        u_ext[1, e] = umax[e]
    counters[0] += iters
    counters[1] += fallbacks
    counters[2] += unresolved
    return status, step


@njit(cache=True)
def _substep2(h, st, kc, m11, m12, m21, m22, c11, c12, c21, c22, k11, k12, k21, k22,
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


@njit(cache=True)
def _accel2(st, kc, c11, c12, c21, c22, k11, k12, k21, k22, n11, n12, n21, n22,
            l1, l2, w1, w2, tx1, tx2, tv1, tv2):
    """Tangent acceleration from the linearised equilibrium in state ``st`` (2-DOF)."""
    f = kc * (w1 * tx1 + w2 * tx2) if st != 0 else 0.0
    t1 = -(c11 * tv1 + c12 * tv2) - (k11 * tx1 + k12 * tx2) - f * l1
    t2 = -(c21 * tv1 + c22 * tv2) - (k21 * tx1 + k22 * tx2) - f * l2
    return n11 * t1 + n12 * t2, n21 * t1 + n22 * t2


@njit(cache=True)
def _kink_tangent2(u0, u1, s_start, s_end, b, dt, kc, m11, m12, m21, m22, c11, c12, c21, c22,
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
            ta1, ta2 = _accel2(st, kc, c11, c12, c21, c22, k11, k12, k21, k22, n11, n12, n21,
                               n22, l1, l2, w1, w2, tx1, tx2, tv1, tv2)
            cur = st
        h = (hi - lo) * dt
        if h > 1e-12 * dt:
            tx1, tx2, tv1, tv2, ta1, ta2 = _substep2(
                h, st, kc, m11, m12, m21, m22, c11, c12, c21, c22, k11, k12, k21, k22,
                l1, l2, w1, w2, tx1, tx2, tv1, tv2, ta1, ta2)
        lo = hi
        if lo >= 1.0:
            break
    if cur != s_end:
        ta1, ta2 = _accel2(s_end, kc, c11, c12, c21, c22, k11, k12, k21, k22, n11, n12, n21,
                           n22, l1, l2, w1, w2, tx1, tx2, tv1, tv2)
    return tx1, tx2, tv1, tv2, ta1, ta2


@njit(cache=True)
def _tangent_accel(s, kk, C, K, Minv, load, coord, tx, tv, ta, ty):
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


@njit(cache=True)
def _kink_tangent(u0, u1, s_start, s_end, gap, k_start, k_end, dt, M, C, K, Minv, load, coord,
                  tx, tv, ta, Aw, ty, te, k_mid, s_mid, cuts):
    """Tangent over a step in which some contact state changes (any system).

    As :func:`_kink_tangent2`: cuts where an interpolated deflection crosses its ``+-b``,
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
            _tangent_accel(s_mid, k_mid, C, K, Minv, load, coord, tx, tv, ta, ty)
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
            _solve_small(Aw, ty, te)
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
        _tangent_accel(s_end, k_end, C, K, Minv, load, coord, tx, tv, ta, ty)


# ---- Python driver ---------------------------------------------------------------------------


def sample_coordinate(system: System) -> np.ndarray:
    """The sampled coordinate: ``q = w . x`` of the first element, else the first DOF."""
    if system.n_elements:
        return np.ascontiguousarray(system.backlash[0].coordinate, dtype=float)
    e = np.zeros(system.n_dof)
    e[0] = 1.0
    return e


def run_tangent(
    system: System,
    omega: float,
    n_rec: int,
    x0: np.ndarray,
    v0: np.ndarray,
    *,
    samples_per_period: int,
    n_warm: int = 0,
    tangent: bool = True,
    options: NewmarkOptions | None = None,
    prepared: _Prepared | None = None,
    qvec: np.ndarray | None = None,
) -> TangentRun:
    """Integrate ``n_warm + n_rec`` base periods from ``(x0, v0)`` at ``tau = 0`` and record the
    last ``n_rec`` (see :class:`TangentRun` and the module docstring).

    ``samples_per_period`` must divide the step count per period. Raises
    :class:`~geardyn.errors.IntegrationError` on blow-up.
    """
    options = options or NewmarkOptions()
    pr = prepared or prepare(system, omega, options)
    ex = pr.ex
    n, ne = ex.n_dof, ex.n_elements
    m = int(samples_per_period)
    require(m >= 1 and pr.nsp % m == 0, "samples_per_period",
            f"a divisor of the {pr.nsp} steps per period", samples_per_period)
    require(n_rec >= 1 and n_warm >= 0, "n_rec", "an integer >= 1 (n_warm >= 0)", n_rec)
    qv = sample_coordinate(system) if qvec is None else np.ascontiguousarray(qvec, dtype=float)
    x_poi = np.zeros((n, n_rec + 1))
    v_poi = np.zeros((n, n_rec + 1))
    q = np.zeros(n_rec * m)
    dq = np.zeros(n_rec * m)
    u_ext = np.zeros((2, ne))
    log_growth = np.zeros(n_rec)
    counters = np.zeros(3, dtype=np.int64)
    x0 = np.ascontiguousarray(x0, dtype=float)
    v0 = np.ascontiguousarray(v0, dtype=float)
    stride = pr.nsp // m
    t0 = time.perf_counter()
    if pr.kernel == "scalar2":
        status, step = _tangent_scalar2(
            x0, v0, pr.dt, pr.nsp, int(n_warm), int(n_rec), pr.M, pr.C, pr.K, pr.Minv, pr.P2,
            pr.Ainv, ex.load, ex.coord, ex.k0, ex.gap, pr.rot_c, pr.rot_s, ex.F0, ex.Fc,
            ex.Fs, ex.E0, ex.Ec, ex.Es, pr.state_tol, int(options.max_state_iterations),
            float(options.max_abs), qv, stride, bool(tangent), x_poi, v_poi, q, dq, u_ext,
            log_growth, counters)
    else:
        status, step = _tangent_generic(
            x0, v0, pr.dt, pr.nsp, int(n_warm), int(n_rec), pr.M, pr.C, pr.K, pr.Minv, pr.P2,
            pr.A0, pr.Ainv, pr.varying, ex.load, ex.coord, ex.k0, ex.gap, pr.rot_c, pr.rot_s,
            ex.F0, ex.Fc, ex.Fs, ex.E0, ex.Ec, ex.Es, ex.Kc, ex.Ks, pr.state_tol,
            int(options.max_state_iterations), float(options.max_abs), qv, stride,
            bool(tangent), x_poi, v_poi, q, dq, u_ext, log_growth, counters)
    wall = time.perf_counter() - t0
    T = 2.0 * np.pi / omega
    if status != STATUS_OK:
        raise IntegrationError(
            f"Newmark solution blew up (|x| > {options.max_abs:g} or non-finite)",
            time=step * pr.dt, where=f"W={omega:.6g}, step {step}, dt={pr.dt:.3g}")
    return TangentRun(
        x_poincare=x_poi, v_poincare=v_poi, q=q, dq=dq, u_min=u_ext[0].copy(),
        u_max=u_ext[1].copy(), log_growth=log_growth, period=float(T),
        samples_per_period=m, steps=int(step), wall_time=wall,
        stats={"state_iterations": int(counters[0]), "fallback_steps": int(counters[1]),
               "unresolved_steps": int(counters[2]), "kernel": pr.kernel,
               "steps_per_period": pr.nsp, "dt": pr.dt, "tangent": bool(tangent)},
    )


__all__ = ["TangentRun", "run_tangent", "sample_coordinate"]
