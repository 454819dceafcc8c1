"""Compiled kernels of the exact event-driven integrator (:mod:`geardyn.integrate.exact`).

Everything here works on the *augmented* state ``y = [x, v, 1, cos(w_1 tau), sin(w_1 tau),
...]`` (``N = 2 n + 1 + 2 m`` components, ``w_j = h_j W`` the distinct excitation rates) and
the generator ``L_s`` of contact state ``s`` (``y' = L_s y``, block upper triangular: the
oscillator block is a rotation, the forcing and offsets enter through the coupling columns).
See the docstring of :mod:`geardyn.integrate.exact` for the scheme and its guarantee; the
comments here say why each piece is written the way it is.

Tuples passed to every kernel (built once per propagator in Python):

``sysf`` (floats): ``MK, MC, MF, MFW, ML, WC, EO, gap, om, d, table, binom, crow, cdrow,
ctn`` with ``MK = M^-1 K``, ``MC = M^-1 C``, ``MF = M^-1 [F0, Fc_1, Fs_1, ...]`` (``n x (1 +
2m)``), ``MFW = dMF/dW``, ``ML[e] = k0_e M^-1 load_e``, ``WC[e]`` the element coordinate,
``EO[e] = [E0_e, Ec_e1, Es_e1, ...]``, ``gap`` the half gaps, ``om`` the rates ``w_j``, ``d``
the diagonal scaling of the bounds (``y~ = d * y``), ``table[k]`` the exact oscillator states at
grid point ``k`` of a period, ``binom`` binomial coefficients, ``crow[e]`` the row of ``u_e``
(``u_e = crow[e] . y``), ``cdrow[e]`` that of ``u_e'`` and ``ctn[e] = |crow[e] / d|_2``.

``sysi`` (ints): ``n, m, nsp, nonlinear flags (array)``; ``sysx`` (floats): ``h, T, W``.

``cache``: per contact state (direct-mapped slots keyed by the base-3 state index):
``key, Lc, Ez, Fz, Fok, Sz, B4h, Pd, rho, alpha, Mz, Rk, Gz, Pw`` (see :func:`ensure_slot`).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

STATUS_OK, STATUS_BLOWUP, STATUS_CHATTER, STATUS_EVENT_CAPACITY = 0, 1, 2, 3

#: highest Taylor degree (a step has |L~ h|_F <= 1, which needs 19; the cap only guards)
PMAX = 40
#: deepest Bernstein subdivision (an interval of 2^-50 of a step is below round-off in time)
MAX_DEPTH = 52
_EPS = 2.220446049250313e-16
#: Taylor remainder target relative to |y~| (below the rounding of one matrix-vector product)
_TAYLOR_TOL = 1e-17

# counters
C_STEPS, C_FLAGGED, C_EVENTS, C_SEGMENTS, C_ZERO, C_BUILDS, C_TAYLOR, C_SPLITS = range(8)
N_COUNTERS = 8


# ---- generator and per-state matrices ----------------------------------------------------------
@njit(cache=True)
def build_generator(s, sysf, sysi, L):
    """``L_s`` (``N x N``) of contact state ``s`` (``s_e`` in ``{-1, 0, 1}``; linear elements
    carry ``+1``): ``M x'' = F - K x - C v - sum_e |s_e| k0_e load_e (w_e.x - E_e - s_e b_e)``."""
    MK, MC, MF, ML, WC, EO, gap, om = (sysf[0], sysf[1], sysf[2], sysf[4], sysf[5], sysf[6],
                                       sysf[7], sysf[8])
    n, m = sysi[0], sysi[1]
    N = 2 * n + 1 + 2 * m
    no = 1 + 2 * m
    for i in range(N):
        for j in range(N):
            L[i, j] = 0.0
    for i in range(n):
        L[i, n + i] = 1.0
        for j in range(n):
            L[n + i, j] = -MK[i, j]
            L[n + i, n + j] = -MC[i, j]
        for o in range(no):
            L[n + i, 2 * n + o] = MF[i, o]
    for e in range(s.size):
        se = s[e]
        if se == 0:
            continue
        for i in range(n):
            mle = ML[e, i]
            if mle == 0.0:
                continue
            for j in range(n):
                L[n + i, j] -= mle * WC[e, j]
            for o in range(no):
                L[n + i, 2 * n + o] += mle * EO[e, o]
            L[n + i, 2 * n] += mle * se * gap[e]
    for j in range(m):
        c = 2 * n + 1 + 2 * j
        L[c, c + 1] = -om[j]
        L[c + 1, c] = om[j]


@njit(cache=True)
def norm_bound(base, sysf, sysi, L):
    """A bound on ``|D L_s D^-1|_F`` over every contact state: the base state (every
    nonlinear element in the gap; its generator is left in ``L``) plus, per element, the
    larger norm of its increment to either flank (triangle inequality)."""
    d = sysf[9]
    nonlin = sysi[3]
    N = L.shape[0]
    build_generator(base, sysf, sysi, L)
    bound = scaled_norm(L, d)
    L2 = np.empty((N, N))
    s = base.copy()
    for e in range(base.size):
        if nonlin[e] == 0:
            continue
        inc = 0.0
        for se in (-1, 1):
            s[e] = se
            build_generator(s, sysf, sysi, L2)
            acc = 0.0
            for i in range(N):
                for j in range(N):
                    v = d[i] * (L2[i, j] - L[i, j]) / d[j]
                    acc += v * v
            inc = max(inc, math.sqrt(acc))
        s[e] = base[e]
        bound += inc
    return bound


@njit(cache=True)
def setup_frequency(W, forcing, Minv, w_r0, c_norm, e_norm, hs, n, MF, MFW, d, om):
    """The frequency-dependent arrays of a propagator: ``MF = M^-1 [F0, Fc_1, Fs_1, ...]``
    with ``W**omega_power``, its ``W``-derivative ``MFW``, the rates ``om = h_j W`` and the
    scaling ``d`` (x by the highest stiffness rate ``w_r``, each oscillator pair by its
    largest coupling into the accelerations over ``w_r``). ``forcing`` rows are ``(dof,
    cos column, sin column or -1, cos, sin, omega_power)``."""
    no = MF.shape[1]
    m = (no - 1) // 2
    F = np.zeros((n, no))
    Fw = np.zeros((n, no))
    for r in range(forcing.shape[0]):
        dof = int(forcing[r, 0])
        cc = int(forcing[r, 1])
        cs = int(forcing[r, 2])
        pw = forcing[r, 5]
        scale = W**pw
        rate = pw * W ** (pw - 1.0) if pw != 0.0 else 0.0
        F[dof, cc] += scale * forcing[r, 3]
        Fw[dof, cc] += rate * forcing[r, 3]
        if cs >= 0:
            F[dof, cs] += scale * forcing[r, 4]
            Fw[dof, cs] += rate * forcing[r, 4]
    for i in range(n):
        for o in range(no):
            a = 0.0
            b = 0.0
            for j in range(n):
                a += Minv[i, j] * F[j, o]
                b += Minv[i, j] * Fw[j, o]
            MF[i, o] = a
            MFW[i, o] = b
    top = 0.0
    for j in range(m):
        om[j] = hs[j] * W
        top = max(top, om[j])
    w_r = w_r0 if w_r0 > 0.0 else max(c_norm, top, 1.0)
    for i in range(n):
        d[i] = w_r
        d[n + i] = 1.0
    for q in range(1 + m):
        acc = 0.0
        cols = 1 if q == 0 else 2
        for c in range(cols):
            o = 0 if q == 0 else 2 * q - 1 + c
            for i in range(n):
                acc += MF[i, o] * MF[i, o]
        cq = math.sqrt(acc) + e_norm[q]
        v = cq / w_r if cq > 0.0 else 1.0
        if q == 0:
            d[2 * n] = v
        else:
            d[2 * n + 2 * q - 1] = v
            d[2 * n + 2 * q] = v


@njit(cache=True)
def gap_rows(crow, L, d, cdrow, ctn):
    """``cdrow = crow L`` (the rows of ``u'``, the same in every state) and ``ctn = |crow/d|``."""
    ne, N = crow.shape
    for e in range(ne):
        acc2 = 0.0
        for j in range(N):
            acc = 0.0
            for i in range(N):
                acc += crow[e, i] * L[i, j]
            cdrow[e, j] = acc
            v = crow[e, j] / d[j]
            acc2 += v * v
        ctn[e] = math.sqrt(acc2)


@njit(cache=True)
def static_state(MK, MF0, ML, WC, E0, gap, nonlin, out):
    """Equilibrium at rest under the mean loads: for each contact state (nonlinear elements
    only, base 3) solve ``(K + sum_e |s_e| k0 load_e w_e^T) x = F0 + sum_e |s_e| k0 load_e
    (E0_e + s_e b_e)`` (all divided by ``M``) and return the first ``x`` consistent with its own
    states (else the least inconsistent); 1 if one was consistent."""
    n = MK.shape[0]
    ne = ML.shape[0]
    nl = 0
    for e in range(ne):
        nl += nonlin[e]
    A = np.empty((n, n))
    b = np.empty(n)
    x = np.empty(n)
    s = np.empty(ne, dtype=np.int64)
    best = 1e300
    found = 0
    total = 1
    for _ in range(nl):
        total *= 3
    for idx in range(total):
        rem = idx
        for e in range(ne):
            if nonlin[e] == 0:
                s[e] = 1
            else:
                s[e] = rem % 3 - 1
                rem //= 3
        for i in range(n):
            b[i] = MF0[i]
            for j in range(n):
                A[i, j] = MK[i, j]
        for e in range(ne):
            if s[e] == 0:
                continue
            for i in range(n):
                for j in range(n):
                    A[i, j] += ML[e, i] * WC[e, j]
                b[i] += ML[e, i] * (E0[e] + s[e] * gap[e])
        # Gaussian elimination with partial pivoting
        ok = True
        for c in range(n):
            piv = c
            for r in range(c + 1, n):
                if abs(A[r, c]) > abs(A[piv, c]):
                    piv = r
            if A[piv, c] == 0.0:
                ok = False
                break
            if piv != c:
                for j in range(n):
                    A[c, j], A[piv, j] = A[piv, j], A[c, j]
                b[c], b[piv] = b[piv], b[c]
            for r in range(c + 1, n):
                f = A[r, c] / A[c, c]
                for j in range(c, n):
                    A[r, j] -= f * A[c, j]
                b[r] -= f * b[c]
        if not ok:
            continue
        for i in range(n - 1, -1, -1):
            acc = b[i]
            for j in range(i + 1, n):
                acc -= A[i, j] * x[j]
            x[i] = acc / A[i, i]
        viol = 0.0
        umax = 1.0
        for e in range(ne):
            if nonlin[e] == 0:
                continue
            u = -E0[e]
            for j in range(n):
                u += WC[e, j] * x[j]
            umax = max(umax, abs(u))
            if s[e] > 0:
                viol = max(viol, gap[e] - u)
            elif s[e] < 0:
                viol = max(viol, u + gap[e])
            else:
                viol = max(viol, abs(u) - gap[e])
        if viol <= 1e-12 * umax:
            for i in range(n):
                out[i] = x[i]
            return 1
        if viol < best:
            best = viol
            for i in range(n):
                out[i] = x[i]
            found = 1
    if found == 0:
        for i in range(n):
            out[i] = 0.0
    return 0


@njit(cache=True)
def osc_table(nsp, hs, table):
    """``table[k] = [1, cos(2 pi r_jk / nsp), sin(...), ...]`` with ``r_jk = h_j k mod nsp``:
    the exact oscillator states at the grid points of one period (each angle's cosine and
    sine computed once, by the library functions, never by a recurrence)."""
    c = np.empty(nsp)
    s = np.empty(nsp)
    f = 2.0 * math.pi / nsp
    for r in range(nsp):
        c[r] = math.cos(f * r)
        s[r] = math.sin(f * r)
    for k in range(nsp):
        table[k, 0] = 1.0
        for j in range(hs.size):
            r = (hs[j] * k) % nsp
            table[k, 1 + 2 * j] = c[r]
            table[k, 2 + 2 * j] = s[r]


@njit(cache=True)
def scaled_norm(L, d):
    """Frobenius norm of ``D L D^-1`` (an upper bound of its 2-norm)."""
    N = L.shape[0]
    acc = 0.0
    for i in range(N):
        for j in range(N):
            v = d[i] * L[i, j] / d[j]
            acc += v * v
    return math.sqrt(acc)


@njit(cache=True)
def taylor_degree(alpha):
    """Smallest ``P`` with ``alpha^(P+1)/(P+1)! e^alpha <= 1e-17`` (capped at ``PMAX``): the
    remainder of the degree-``P`` Taylor polynomial of ``exp(L~ t)``, ``|L~ t| <= alpha``."""
    term = math.exp(alpha)
    for P in range(PMAX + 1):
        term *= alpha / (P + 1)
        if term <= _TAYLOR_TOL:
            return P
    return PMAX


@njit(cache=True)
def taylor_remainder(alpha, P):
    """``alpha^(P+1)/(P+1)! e^alpha``: bound of ``|sum_{k>P} (L~ t)^k / k!|_2``."""
    term = math.exp(alpha)
    for k in range(P + 1):
        term *= alpha / (k + 1)
    return term


@njit(cache=True)
def _lmul(Lt, X, out, n2):
    """``out = Lt X`` for a generator's structure: only the ``2n`` rows of ``[x, v]`` are full;
    the constant row is zero and the oscillator rows are ``2 x 2`` rotations."""
    N, p = X.shape
    for i in range(n2):
        for j in range(p):
            acc = 0.0
            for r in range(N):
                acc += Lt[i, r] * X[r, j]
            out[i, j] = acc
    for j in range(p):
        out[n2, j] = 0.0
    for c in range(n2 + 1, N, 2):
        for j in range(p):
            out[c, j] = Lt[c, c + 1] * X[c + 1, j]
            out[c + 1, j] = Lt[c + 1, c] * X[c, j]


@njit(cache=True, inline="always")
def state_index(s):
    idx = 0
    p = 1
    for e in range(s.size):
        idx += (s[e] + 1) * p
        p *= 3
    return idx


@njit(cache=True)
def ensure_slot(s, want_dW, sysf, sysi, sysx, cache, counters):
    """Slot of contact state ``s`` in the cache, built on first use (direct-mapped).

    Per state: ``Lc`` the generator; ``Mz[k]`` the ``z = [x, v]`` rows of the Taylor powers
    ``(h L)^k / k!`` (``k <= P``): a segment of length ``r h`` has the Taylor vectors
    ``r^k M_k y``, so one set of powers serves every segment of the state; ``Rk[e, k] =
    c_e (h L)^k / k!`` the rows that give the Taylor coefficients of ``u_e`` directly;
    ``Ez = sum_k Mz[k]`` the ``z`` rows of ``exp(L h)``; ``Sz`` the ``z`` rows of the source of
    the frequency sensitivity and ``Gz[k]`` the powers of its Van Loan block, ``Fz = sum_k
    Gz[k]`` (only when ``want_dW``); ``alpha = |L~ h|_F``, ``Pd`` its Taylor degree, ``rho``
    the remainder factor; ``B4h[e] = |c~_e^T L~^4|_2 sup_{r<=h} |exp(L~ r)|_2 h^4 / 384``, the
    cubic-Hermite error bound of ``u_e`` over a step per unit ``|y~|`` (the sup is bounded by
    ``exp(max(0, mu) h)``, ``mu`` a Gershgorin bound of the logarithmic 2-norm). The powers are
    formed unscaled: a diagonal similarity scales every term of a product's sum alike, so it
    changes no cancellation; the scaling only enters the bounds. ``Pw[j] = Phi^(2^j)``
    (``Phi`` the z block of ``exp(L h)``) for the tangent over runs of full steps.
    """
    key, Lc, Ez, Fz, Fok, Sz, B4h, Pd, rho, alpha_h, Mz, Rk, Gz, Pw = cache
    idx = state_index(s)
    slot = idx % key.size
    if key[slot] == idx and (Fok[slot] == 1 or not want_dW):
        return slot
    n = sysi[0]
    h, W = sysx[0], sysx[2]
    d = sysf[9]
    crow = sysf[12]
    MFW = sysf[3]
    N = Lc.shape[1]
    n2 = 2 * n
    ne = crow.shape[0]
    L = Lc[slot]
    Pcap = Mz.shape[1] - 1
    if key[slot] != idx:
        counters[C_BUILDS] += 1
        build_generator(s, sysf, sysi, L)
        alpha = scaled_norm(L, d) * h
        P = min(taylor_degree(alpha), Pcap)
        Pd[slot] = P
        alpha_h[slot] = alpha
        rho[slot] = taylor_remainder(alpha, P)
        Lh = np.empty((N, N))
        for i in range(N):
            for j in range(N):
                Lh[i, j] = L[i, j] * h
        X = np.eye(N)
        X2 = np.empty((N, N))
        for i in range(n2):
            for j in range(N):
                Ez[slot, i, j] = 0.0
        for kk in range(P + 1):
            for i in range(n2):
                for j in range(N):
                    Mz[slot, kk, i, j] = X[i, j]
                    Ez[slot, i, j] += X[i, j]
            for e in range(ne):
                for j in range(N):
                    acc = 0.0
                    for i in range(N):
                        acc += crow[e, i] * X[i, j]
                    Rk[slot, e, kk, j] = acc
            if kk < P:
                _lmul(Lh, X, X2, n2)
                f = 1.0 / (kk + 1)
                for i in range(N):
                    for j in range(N):
                        X[i, j] = X2[i, j] * f
        # Phi^(2^j) (Phi = exp(A h), the z block of Ez) by squaring: the tangent over a run
        # of full steps in this state is applied at the run's end, by its binary digits
        for i in range(n2):
            for j in range(n2):
                Pw[slot, 0, i, j] = Ez[slot, i, j]
        for jj in range(1, Pw.shape[1]):
            for i in range(n2):
                for j in range(n2):
                    acc = 0.0
                    for r in range(n2):
                        acc += Pw[slot, jj - 1, i, r] * Pw[slot, jj - 1, r, j]
                    Pw[slot, jj, i, j] = acc
        # logarithmic norm bound (Gershgorin on the symmetric part of L~)
        mu = -1e300
        for i in range(N):
            r = L[i, i]
            for j in range(N):
                if j != i:
                    r += 0.5 * abs(d[i] * L[i, j] / d[j] + d[j] * L[j, i] / d[i])
            mu = max(mu, r)
        lam = math.exp(max(0.0, mu) * h)
        for e in range(ne):
            v = np.empty(N)
            for j in range(N):
                v[j] = crow[e, j] / d[j]
            w = np.empty(N)
            for _ in range(4):  # v <- v L~  (row vector times the scaled generator)
                for j in range(N):
                    acc = 0.0
                    for i in range(N):
                        acc += v[i] * d[i] * L[i, j] / d[j]
                    w[j] = acc
                for j in range(N):
                    v[j] = w[j]
            nv = 0.0
            for j in range(N):
                nv += v[j] * v[j]
            B4h[slot, e] = math.sqrt(nv) * lam * h**4 / 384.0
        # source of the frequency sensitivity in the time-scaled form sigma = W tau:
        # deta/dtau = L eta + S y with S = dL/dW - L/W on the z rows (module doc of exact)
        for i in range(n2):
            for j in range(N):
                Sz[slot, i, j] = -L[i, j] / W
        for i in range(n):
            for o in range(MFW.shape[1]):
                Sz[slot, n + i, 2 * n + o] += MFW[i, o]
        key[slot] = idx
        Fok[slot] = 0
    if want_dW and Fok[slot] == 0:
        # Van Loan: (h Z)^k / k! of Z = [[L, 0], [S, L]] is [[X_k, 0], [G_k, X_k]] with
        # G_k = (h / k) (S X_{k-1} + L G_{k-1}); S has only z rows and the oscillator rows of L
        # act on themselves, so G_k lives on the z rows
        P = Pd[slot]
        X = np.eye(N)
        X2 = np.empty((N, N))
        Lh = np.empty((N, N))
        for i in range(N):
            for j in range(N):
                Lh[i, j] = L[i, j] * h
        G = np.zeros((n2, N))
        G2 = np.empty((n2, N))
        for i in range(n2):
            for j in range(N):
                Gz[slot, 0, i, j] = 0.0
                Fz[slot, i, j] = 0.0
        for kk in range(1, P + 1):
            f = h / kk
            for i in range(n2):
                for j in range(N):
                    acc = 0.0
                    for r in range(N):
                        acc += Sz[slot, i, r] * X[r, j]
                    for r in range(n2):
                        acc += L[i, r] * G[r, j]
                    G2[i, j] = f * acc
            _lmul(Lh, X, X2, n2)
            for i in range(N):
                for j in range(N):
                    X[i, j] = X2[i, j] / kk
            for i in range(n2):
                for j in range(N):
                    G[i, j] = G2[i, j]
                    Gz[slot, kk, i, j] = G2[i, j]
                    Fz[slot, i, j] += G2[i, j]
        Fok[slot] = 1
    return slot


# ---- root isolation on a step --------------------------------------------------------------------
@njit(cache=True, inline="always")
def _horner(a, j0, deg, t):
    """``q(t) = sum_k a[j0 + k] t^k`` (``k <= deg``), ``q'(t)`` and ``sum |a_k t^k|``."""
    f = a[j0 + deg]
    df = 0.0
    mag = abs(a[j0 + deg])
    for k in range(deg - 1, -1, -1):
        df = df * t + f
        f = f * t + a[j0 + k]
        mag = mag * t + abs(a[j0 + k])
    return f, df, mag


@njit(cache=True, inline="always")
def _polish(a, j0, deg, lo, hi, qlo, qhi):
    """Root of ``q`` in ``[lo, hi]`` where ``q`` is monotone decreasing, ``q(hi) < 0``:
    safeguarded Newton (from the regula-falsi point) until ``|q|`` is at its evaluation
    round-off or the bracket is two ulp."""
    if qlo <= 0.0:
        return lo
    a_, b_ = lo, hi
    t = lo + (hi - lo) * qlo / (qlo - qhi)
    if not (lo < t < hi):
        t = 0.5 * (lo + hi)
    for _ in range(200):
        f, df, mag = _horner(a, j0, deg, t)
        if abs(f) <= 4.0 * (deg + 1) * _EPS * mag:
            return t
        if f > 0.0:
            a_ = t
        else:
            b_ = t
        if b_ - a_ <= 4.0 * _EPS * max(1.0, b_):
            return b_
        tn = t - f / df if df != 0.0 else 0.5 * (a_ + b_)
        if not (a_ < tn < b_):
            tn = 0.5 * (a_ + b_)
        t = tn
    return t


@njit(cache=True, inline="always")
def first_root(a, deg, m, strip, binom, stk, lo_s, hi_s, tmp_l, tmp_r, counters):
    """First ``t`` in ``[0, 1]`` where ``G(t) = sum_k a_k t^k`` goes below ``-m``, located at
    its zero crossing to round-off; ``-1`` if ``G >= -m`` on all of ``[0, 1]``.

    ``G >= 0`` is the side of the current contact state. A start on the threshold (``strip``,
    or ``|a_0| <= m``) divides out ``t`` (up to ``t^3``: ``u``, ``u'`` and ``u''`` are
    continuous across a switch, ``u'''`` is not, so only ``a_0..a_2`` may be shared with the
    previous state); then ``G`` enters the firing side at once if the first kept coefficient
    is ``< -m`` (return 0). The rest is Bernstein subdivision, left half first: on an interval
    the polynomial lies in the hull of its Bernstein coefficients, so an interval whose
    coefficients are all ``>= -m`` holds no significant crossing; one whose right end is
    ``< -m`` and whose coefficients decrease (the derivative's coefficients ``<= 0``) holds
    exactly the first crossing, which Newton polishes. Intervals are visited in time order,
    so the crossing found is the first.
    """
    j0 = 0
    if strip or abs(a[0]) <= m:
        j0 = 1
        while j0 < 3 and j0 < deg and abs(a[j0]) <= m:
            j0 += 1
    if a[j0] < -m:
        return 0.0
    dq = deg - j0
    # cheap exclusion first: q(t) >= a_0 + min(0, a_1) - sum_{k>=2} |a_k| on [0, 1]
    low = a[j0] + min(0.0, a[j0 + 1]) if dq >= 1 else a[j0]
    for k in range(2, dq + 1):
        low -= abs(a[j0 + k])
    if low >= -m:
        return -1.0
    # cheap certificate of the common transversal crossing: q(1) < -m and q' < 0 on [0, 1]
    # (q'(t) <= a_1 + max(0, 2 a_2) + sum_{k>=3} k |a_k|): exactly one root, polish it
    q1 = 0.0
    for k in range(dq + 1):
        q1 += a[j0 + k]
    if q1 < -m and dq >= 1:
        dhi = a[j0 + 1] + (max(0.0, 2.0 * a[j0 + 2]) if dq >= 2 else 0.0)
        for k in range(3, dq + 1):
            dhi += k * abs(a[j0 + k])
        if dhi < 0.0:
            return _polish(a, j0, dq, 0.0, 1.0, a[j0], q1)
    # Bernstein coefficients c_i = sum_k C(i, k) / C(dq, k) a_k
    for k in range(dq + 1):
        tmp_l[k] = a[j0 + k] / binom[dq, k]
    for i in range(dq + 1):
        acc = 0.0
        for k in range(i + 1):
            acc += binom[i, k] * tmp_l[k]
        stk[0, i] = acc
    lo_s[0] = 0.0
    hi_s[0] = 1.0
    top = 1
    while top > 0:
        top -= 1
        lo = lo_s[top]
        hi = hi_s[top]
        cmin = stk[top, 0]
        mono = True
        for i in range(1, dq + 1):
            cmin = min(cmin, stk[top, i])
            if stk[top, i] > stk[top, i - 1]:
                mono = False
        if cmin >= -m:
            continue
        narrow = hi - lo <= 2.0**-MAX_DEPTH
        if stk[top, dq] < -m and (mono or narrow):
            return _polish(a, j0, dq, lo, hi, stk[top, 0], stk[top, dq])
        if narrow:
            continue  # a dip below -m narrower than 2^-52 of the step: round-off, a graze
        # de Casteljau at the midpoint
        counters[C_SPLITS] += 1
        for i in range(dq + 1):
            tmp_r[i] = stk[top, i]
        tmp_l[0] = tmp_r[0]
        for r in range(1, dq + 1):
            for i in range(dq - r + 1):
                tmp_r[i] = 0.5 * (tmp_r[i] + tmp_r[i + 1])
            tmp_l[r] = tmp_r[0]
        mid = 0.5 * (lo + hi)
        # right half (tmp_r holds it in place: tmp_r[i] for i = 0..dq) below, left on top
        for i in range(dq + 1):
            stk[top, i] = tmp_r[i]
            stk[top + 1, i] = tmp_l[i]
        lo_s[top] = mid
        hi_s[top] = hi
        lo_s[top + 1] = lo
        hi_s[top + 1] = mid
        top += 2
    return -1.0


# ---- one step: cheap exclusion test --------------------------------------------------------------
@njit(cache=True)
def _hermite_range(p0, d0, p1, d1, h):
    """Min and max over ``[0, h]`` of the cubic Hermite interpolant of ``(p0, d0), (p1, d1)``."""
    m0 = d0 * h
    m1 = d1 * h
    c2 = 3.0 * (p1 - p0) - 2.0 * m0 - m1
    c3 = 2.0 * (p0 - p1) + m0 + m1
    lo = min(p0, p1)
    hi = max(p0, p1)
    # H'(t) = m0 + 2 c2 t + 3 c3 t^2
    A = 3.0 * c3
    B = 2.0 * c2
    C = m0
    if abs(A) > 1e-300:
        disc = B * B - 4.0 * A * C
        if disc >= 0.0:
            sq = math.sqrt(disc)
            q = -0.5 * (B + math.copysign(sq, B))
            for r in range(2):
                if r == 0:
                    t = q / A
                else:
                    t = C / q if q != 0.0 else -1.0
                if 0.0 < t < 1.0:
                    v = p0 + t * (m0 + t * (c2 + t * c3))
                    lo = min(lo, v)
                    hi = max(hi, v)
    elif abs(B) > 1e-300:
        t = -C / B
        if 0.0 < t < 1.0:
            v = p0 + t * (m0 + t * (c2 + t * c3))
            lo = min(lo, v)
            hi = max(hi, v)
    return lo, hi


@njit(cache=True, inline="always")
def _scaled_norm_vec(y, d):
    acc = 0.0
    for i in range(y.size):
        v = d[i] * y[i]
        acc += v * v
    return math.sqrt(acc)


@njit(cache=True, inline="always")
def _dot(a, b):
    acc = 0.0
    for i in range(a.size):
        acc += a[i] * b[i]
    return acc


@njit(cache=True, inline="always")
def _cheap_test(y, ynew, s, slot, sysf, sysi, sysx, cache):
    """True if no element can change contact state inside the step (module doc of exact)."""
    gap = sysf[7]
    d = sysf[9]
    crow, cdrow, ctn = sysf[12], sysf[13], sysf[14]
    nonlin = sysi[3]
    h = sysx[0]
    B4h = cache[6]
    N = y.size
    ny = _scaled_norm_vec(y, d)
    for e in range(s.size):
        if nonlin[e] == 0:
            continue
        u0 = _dot(crow[e], y)
        du0 = _dot(cdrow[e], y)
        u1 = _dot(crow[e], ynew)
        du1 = _dot(cdrow[e], ynew)
        lo, hi = _hermite_range(u0, du0, u1, du1, h)
        b = gap[e]
        delta = B4h[slot, e] * ny + 64.0 * N * _EPS * (ctn[e] * ny + b)
        se = s[e]
        if se > 0:
            if not lo - delta > b:
                return False
        elif se < 0:
            if not hi + delta < -b:
                return False
        else:
            if not (hi + delta < b and lo - delta > -b):
                return False
    return True


# ---- one step: resolution by Taylor polynomials -------------------------------------------------
@njit(cache=True, inline="always")
def _horner_rows(M, slot, P, r, out):
    """``out = sum_{k<=P} r^k M[slot, k]`` (Horner over the powers; every entry independent)."""
    a, b = out.shape
    for i in range(a):
        for j in range(b):
            out[i, j] = M[slot, P, i, j]
    for kk in range(P - 1, -1, -1):
        for i in range(a):
            for j in range(b):
                out[i, j] = out[i, j] * r + M[slot, kk, i, j]


@njit(cache=True, inline="always")
def _resolve(y, s, k, th0, want_dW, Y, eta, sysf, sysi, sysx, cache, samp_k, samp_th,
             samp_z, ptr, store, ev_tau, ev_elem, ev_state, ev_z, counters, max_events,
             work):
    """Advance ``y`` (at ``th0`` inside grid step ``k``) to the end of the step, switching the
    contact state at every crossing. Returns ``(status, ptr, moved)``; ``moved`` is False when
    nothing was advanced (no crossing, no partial start): the caller then takes the exact
    full-step matrices for ``y``, the tangent and the sensitivity.

    A segment of length ``w = r h`` from ``y`` in state ``s`` has the Taylor coefficients
    ``r^k (Rk[e, k] . y)`` of ``u_e`` (root search, :func:`first_root`) and the end state
    ``(sum_k r'^k Mz[k]) y`` at a fraction ``r'`` of ``h``; the first ``2n`` columns of that
    sum are ``exp(A_s r' h)``, the tangent's propagator (no saltation), and the powers of the
    Van Loan block give the sensitivity the same way. The oscillators at the end are the exact
    rotation of the grid point's values by the offset.
    """
    gap, om = sysf[7], sysf[8]
    d = sysf[9]
    table = sysf[10]
    binom = sysf[11]
    ctn = sysf[14]
    n, nsp, nonlin = sysi[0], sysi[2], sysi[3]
    h, T = sysx[0], sysx[1]
    Pd, rho = cache[7], cache[8]
    Mz, Rk, Gz = cache[10], cache[11], cache[12]
    bk, acoef, stk, lo_s, hi_s, tl, tr, C, Fc, zbuf, Ybuf, ebuf = work
    n2 = 2 * n
    N = y.size
    ne = s.size
    q = Y.shape[1]
    kn = k % nsp
    tau_k = (k // nsp) * T + kn * h
    th = th0
    forced = -1
    forced_prev = 0
    zero_run = 0
    n_ev = 0
    moved = th0 > 0.0
    key, Fok = cache[0], cache[4]
    while True:
        idx = state_index(s)
        slot = idx % key.size
        if key[slot] != idx or (want_dW and Fok[slot] == 0):
            slot = ensure_slot(s, want_dW, sysf, sysi, sysx, cache, counters)
        P = Pd[slot]
        w = h - th
        rw = w / h
        counters[C_TAYLOR] += 1
        ny = _scaled_norm_vec(y, d)
        # sum_k |p~_k| <= e^alpha |y~| with alpha <= 1 (the step rule): the rounding scale
        mag = 2.72 * ny
        t_best = 2.0
        e_best = -1
        new_best = 0
        for e in range(ne):
            if nonlin[e] == 0:
                continue
            f = 1.0
            for kk in range(P + 1):
                acc = 0.0
                for j in range(N):
                    acc += Rk[slot, e, kk, j] * y[j]
                bk[kk] = acc * f
                f *= rw
            b = gap[e]
            m = ctn[e] * (rho[slot] * ny + 32.0 * (N + P) * _EPS * mag) + 32.0 * _EPS * b
            se = s[e]
            nf = 2 if se == 0 else 1
            for fn in range(nf):
                # G = sg * u + lev >= 0 on the side of the current state
                if se > 0:
                    sg, lev, new = 1.0, -b, 0
                elif se < 0:
                    sg, lev, new = -1.0, -b, 0
                elif fn == 0:
                    sg, lev, new = -1.0, b, 1
                else:
                    sg, lev, new = 1.0, b, -1
                for kk in range(P + 1):
                    acoef[kk] = sg * bk[kk]
                acoef[0] += lev
                # after a switch the function leading back to the previous state starts on
                # its threshold: divide out t (the far flank of the gap does not)
                strip = e == forced and new == forced_prev
                t = first_root(acoef, P, m, strip, binom, stk, lo_s, hi_s, tl, tr, counters)
                if t >= 0.0 and t < t_best:
                    t_best = t
                    e_best = e
                    new_best = new
        t_end = t_best if e_best >= 0 else 1.0
        # samples inside (th, th + t_end w]
        while ptr < samp_k.size and samp_k[ptr] == k and samp_th[ptr] > th \
                and (samp_th[ptr] - th) <= t_end * w * (1.0 + 4.0 * _EPS):
            rs = min(samp_th[ptr] - th, w) / h
            _horner_rows(Mz, slot, P, rs, C)
            for i in range(n2):
                acc = 0.0
                for j in range(N):
                    acc += C[i, j] * y[j]
                samp_z[i, ptr] = acc
            ptr += 1
        if e_best < 0 and not moved:
            return STATUS_OK, ptr, False
        ell = t_end * w
        r = ell / h
        _horner_rows(Mz, slot, P, r, C)  # z rows of exp(L ell)
        for i in range(n2):
            acc = 0.0
            for j in range(N):
                acc += C[i, j] * y[j]
            zbuf[i] = acc
        if q > 0:
            for i in range(n2):
                for c in range(q):
                    acc = 0.0
                    for j in range(n2):
                        acc += C[i, j] * Y[j, c]
                    Ybuf[i, c] = acc
            for i in range(n2):
                for c in range(q):
                    Y[i, c] = Ybuf[i, c]
        if want_dW:
            _horner_rows(Gz, slot, P, r, Fc)
            for i in range(n2):
                acc = 0.0
                for j in range(n2):
                    acc += C[i, j] * eta[j]
                for j in range(N):
                    acc += Fc[i, j] * y[j]
                ebuf[i] = acc
            for i in range(n2):
                eta[i] = ebuf[i]
        counters[C_SEGMENTS] += 1
        th_new = th + ell
        for i in range(n2):
            y[i] = zbuf[i]
        for j in range(om.size):  # the exact oscillators: the grid values rotated by th_new
            a = om[j] * th_new
            ca = math.cos(a)
            sa = math.sin(a)
            c0 = table[kn, 1 + 2 * j]
            s0 = table[kn, 2 + 2 * j]
            y[n2 + 1 + 2 * j] = c0 * ca - s0 * sa
            y[n2 + 2 + 2 * j] = s0 * ca + c0 * sa
        moved = True
        if e_best < 0:
            return STATUS_OK, ptr, True
        # a crossing: switch the element that fired
        counters[C_EVENTS] += 1
        n_ev += 1
        if store:
            c = counters[C_EVENTS] - 1
            if c >= ev_tau.size:
                return STATUS_EVENT_CAPACITY, ptr, True
            ev_tau[c] = tau_k + th_new
            ev_elem[c] = e_best
            ev_state[c] = new_best
            for i in range(n2):
                ev_z[i, c] = y[i]
        if t_best == 0.0:
            counters[C_ZERO] += 1
            zero_run += 1
            if zero_run > 2 * ne + 2:
                return STATUS_CHATTER, ptr, True
        else:
            zero_run = 0
        if n_ev > max_events:
            return STATUS_CHATTER, ptr, True
        forced = e_best
        forced_prev = s[e_best]
        s[e_best] = new_best
        th = th_new
        if h - th <= 1e-14 * h:
            return STATUS_OK, ptr, True


@njit(cache=True)
def classify(y, crow, cdrow, gap, nonlin, s):
    """Contact states at ``y``; on a threshold the sign of ``u'`` decides (the resolution of
    the first step corrects what it cannot: a start on the threshold is divided out)."""
    for e in range(s.size):
        if nonlin[e] == 0:
            s[e] = 1
            continue
        u = _dot(crow[e], y)
        b = gap[e]
        if u > b:
            s[e] = 1
        elif u < -b:
            s[e] = -1
        else:
            s[e] = 0
            du = _dot(cdrow[e], y)
            if u == b and du > 0.0:
                s[e] = 1
            elif u == -b and du < 0.0:
                s[e] = -1


@njit(cache=True)
def interval_range(L, row, y, r, P):
    """Min and max over ``[0, r]`` of ``f(s) = row . exp(L s) y`` (``r <= h``): its Taylor
    polynomial in ``t = s / r`` (exact to round-off), 33 samples, then Newton on ``f' = 0``
    from the best ones (a polynomial this close to its cubic part has at most a few extrema,
    never two within a sample spacing of each other without a sampled value between)."""
    N = y.size
    a = np.empty(P + 1)
    v = y.copy()
    w = np.empty(N)
    for k in range(P + 1):
        a[k] = _dot(row, v)
        f = r / (k + 1)
        for i in range(N):
            acc = 0.0
            for j in range(N):
                acc += L[i, j] * v[j]
            w[i] = f * acc
        for i in range(N):
            v[i] = w[i]
    lo = 1e300
    hi = -1e300
    t_lo = 0.0
    t_hi = 0.0
    for j in range(33):
        t = j / 32.0
        val = a[P]
        for k in range(P - 1, -1, -1):
            val = val * t + a[k]
        if val < lo:
            lo, t_lo = val, t
        if val > hi:
            hi, t_hi = val, t
    for which in range(2):
        t = t_lo if which == 0 else t_hi
        for _ in range(40):
            d1 = 0.0
            d2 = 0.0
            for k in range(P, 0, -1):
                d1 = d1 * t + k * a[k]
            for k in range(P, 1, -1):
                d2 = d2 * t + k * (k - 1) * a[k]
            if d2 == 0.0:
                break
            tn = min(1.0, max(0.0, t - d1 / d2))
            done = abs(tn - t) <= 1e-15
            t = tn
            if done:
                break
        val = a[P]
        for k in range(P - 1, -1, -1):
            val = val * t + a[k]
        lo = min(lo, val)
        hi = max(hi, val)
    return lo, hi


@njit(cache=True)
def merge_knots(gt, gz, gs, table, nsp, ev_tau, ev_elem, ev_state, ev_z, om, tau, y, s):
    """Grid knots (``gt``, ``gz``, ``gs``; the contact state recorded after each grid point)
    and events in one time order, with augmented states: the oscillators from the exact
    table on the grid and from ``cos``/``sin`` at the events, and the full contact state after
    each event (the state of the grid knot before it with the step's events applied). A grid
    knot at the instant of an event sorts after it (its state includes the switch)."""
    n2 = gz.shape[0]
    N = y.shape[0]
    K = gt.size
    ne = gs.shape[0]
    cur = np.empty(ne, dtype=np.int64)
    i = 0
    j = 0
    out = 0
    last = -1
    while i < K or j < ev_tau.size:
        take_event = j < ev_tau.size and (i >= K or ev_tau[j] <= gt[i])
        if take_event:
            # the grid knot before the event starts the step it lies in
            g = i - 1 if i > 0 else 0
            if g != last:
                for e in range(ne):
                    cur[e] = gs[e, g]
                last = g
            cur[ev_elem[j]] = ev_state[j]
            tau[out] = ev_tau[j]
            for r in range(n2):
                y[r, out] = ev_z[r, j]
            y[n2, out] = 1.0
            for q in range(om.size):
                ph = om[q] * ev_tau[j]
                y[n2 + 1 + 2 * q, out] = math.cos(ph)
                y[n2 + 2 + 2 * q, out] = math.sin(ph)
            for e in range(ne):
                s[e, out] = cur[e]
            j += 1
        else:
            tau[out] = gt[i]
            for r in range(n2):
                y[r, out] = gz[r, i]
            kk = i % nsp
            for r in range(N - n2):
                y[n2 + r, out] = table[kk, r]
            for e in range(ne):
                s[e, out] = gs[e, i]
            i += 1
        out += 1


@njit(cache=True)
def knot_extremes(tau, y, s, row, drow, Ls, codes, d, b4, P):
    """Min and max of ``f = row . y`` over the knots' span (``f' = drow . y``), exact: the
    cubic Hermite interpolant of every knot interval, widened by ``b4 |y~| r^4 / 384`` (a
    bound of its error), selects the intervals that can reach beyond the best knot value;
    on those :func:`interval_range` maximises the interval's Taylor polynomial. ``Ls[c]`` is
    the generator of contact state code ``c`` (``codes[k]`` of interval ``k``)."""
    K = tau.size
    lo = 1e300
    hi = -1e300
    for k in range(K):
        v = _dot(row, y[:, k])
        lo = min(lo, v)
        hi = max(hi, v)
    yk = np.empty(y.shape[0])
    for k in range(K - 1):
        r = tau[k + 1] - tau[k]
        if r <= 0.0:
            continue
        p0 = _dot(row, y[:, k])
        p1 = _dot(row, y[:, k + 1])
        d0 = _dot(drow, y[:, k])
        d1 = _dot(drow, y[:, k + 1])
        hlo, hhi = _hermite_range(p0, d0, p1, d1, r)
        for i in range(y.shape[0]):
            yk[i] = y[i, k]
        delta = b4 * _scaled_norm_vec(yk, d) * r**4 / 384.0 + 1e-13 * (abs(hlo) + abs(hhi))
        if hhi + delta > hi or hlo - delta < lo:
            vlo, vhi = interval_range(Ls[codes[k]], row, yk, r, P)
            lo = min(lo, vlo)
            hi = max(hi, vhi)
    return lo, hi


@njit(cache=True, inline="always")
def _flush_tangent(Pw, slot, m, Y, Ybuf):
    """``Y <- Phi^m Y`` for ``m`` pending full steps of one state, by the binary digits of
    ``m`` (the powers commute)."""
    n2, q = Y.shape
    j = 0
    while m > 0:
        if m & 1:
            for i in range(n2):
                for c in range(q):
                    acc = 0.0
                    for r in range(n2):
                        acc += Pw[slot, j, i, r] * Y[r, c]
                    Ybuf[i, c] = acc
            for i in range(n2):
                for c in range(q):
                    Y[i, c] = Ybuf[i, c]
        m >>= 1
        j += 1


# ---- the run -------------------------------------------------------------------------------------
@njit(cache=True)
def propagate(y, s, k0, th0, n_steps, want_dW, Y, eta, lyap, sysf, sysi, sysx, cache,
              rec_start, rec_stride, rec_z, rec_s, poi_z, log_growth, samp_k, samp_th, samp_z,
              store, ev_tau, ev_elem, ev_state, ev_z, counters, max_abs, max_events):
    """Advance ``y`` from ``th0`` inside grid step ``k0`` (``th0 = 0``: at grid point ``k0``)
    through ``n_steps`` grid steps. Records ``z`` (and ``s``) at grid points
    ``rec_start + j rec_stride`` (``j < rec_z.shape[1]``), at every ``nsp``-th grid point from
    ``k0`` in ``poi_z`` (with the tangent renormalised there when ``lyap``), and at the sorted
    sample instants ``(samp_k, samp_th)``. Returns ``(status, grid index reached)``."""
    n, nsp, nonlin = sysi[0], sysi[2], sysi[3]
    table = sysf[10]
    Ez, Fz = cache[2], cache[3]
    n2 = 2 * n
    N = y.size
    ne = s.size
    q = Y.shape[1]
    Pm = PMAX + 1
    work = (np.empty(Pm), np.empty(Pm), np.empty((2 * MAX_DEPTH + 4, Pm)),
            np.empty(2 * MAX_DEPTH + 4), np.empty(2 * MAX_DEPTH + 4), np.empty(Pm),
            np.empty(Pm), np.empty((n2, N)), np.empty((n2, N)), np.empty(n2),
            np.empty((n2, max(q, 1))), np.empty(n2))
    ynew = np.empty(N)
    Ynew = np.empty((n2, q))
    enew = np.empty(n2)
    any_nl = False
    for e in range(ne):
        if nonlin[e] != 0:
            any_nl = True
    n_rec = rec_z.shape[1]
    ptr = 0
    k = k0
    # records at the start
    if th0 == 0.0:
        while ptr < samp_k.size and samp_k[ptr] == k and samp_th[ptr] == 0.0:
            for i in range(n2):
                samp_z[i, ptr] = y[i]
            ptr += 1
        j = k - rec_start
        if j >= 0 and j % rec_stride == 0 and j // rec_stride < n_rec:
            for i in range(n2):
                rec_z[i, j // rec_stride] = y[i]
            for e in range(ne):
                rec_s[e, j // rec_stride] = s[e]
        if poi_z.shape[1] > 0:
            for i in range(n2):
                poi_z[i, 0] = y[i]
    th = th0
    slot = ensure_slot(s, want_dW, sysf, sysi, sysx, cache, counters)
    Pw = cache[13]
    pending = 0  # full steps whose tangent propagation is still to be applied (one state)
    for _ in range(n_steps):
        kn = (k + 1) % nsp
        need = th > 0.0 or (ptr < samp_k.size and samp_k[ptr] == k and samp_th[ptr] > 0.0)
        full = False
        if not need:
            for i in range(n2):
                acc = 0.0
                for j in range(N):
                    acc += Ez[slot, i, j] * y[j]
                ynew[i] = acc
            for i in range(n2, N):
                ynew[i] = table[kn, i - n2]
            if any_nl and not _cheap_test(y, ynew, s, slot, sysf, sysi, sysx, cache):
                need = True
            else:
                full = True
        if need:
            counters[C_FLAGGED] += 1
            if pending > 0:  # the resolution propagates the tangent itself, from here
                _flush_tangent(Pw, slot, pending, Y, Ynew)
                pending = 0
            status, ptr, moved = _resolve(y, s, k, th, want_dW, Y, eta, sysf, sysi, sysx,
                                          cache, samp_k, samp_th, samp_z, ptr, store, ev_tau,
                                          ev_elem, ev_state, ev_z, counters, max_events, work)
            if status != STATUS_OK:
                return status, k
            # the state may have changed (and a slot been rebuilt): look it up again
            slot = ensure_slot(s, want_dW, sysf, sysi, sysx, cache, counters)
            if not moved:  # no crossing: the exact full step after all
                for i in range(n2):
                    acc = 0.0
                    for j in range(N):
                        acc += Ez[slot, i, j] * y[j]
                    ynew[i] = acc
                full = True
        if full:
            if q > 0:
                pending += 1
            if want_dW:
                for i in range(n2):
                    acc = 0.0
                    for j in range(n2):
                        acc += Ez[slot, i, j] * eta[j]
                    for j in range(N):
                        acc += Fz[slot, i, j] * y[j]
                    enew[i] = acc
                for i in range(n2):
                    eta[i] = enew[i]
            for i in range(n2):
                y[i] = ynew[i]
        for i in range(n2, N):  # the oscillators from the exact table (no drift)
            y[i] = table[kn, i - n2]
        th = 0.0
        k += 1
        counters[C_STEPS] += 1
        for i in range(n2):
            if not abs(y[i]) <= max_abs:
                return STATUS_BLOWUP, k
        while ptr < samp_k.size and samp_k[ptr] == k and samp_th[ptr] == 0.0:
            for i in range(n2):
                samp_z[i, ptr] = y[i]
            ptr += 1
        j = k - rec_start
        if j >= 0 and j % rec_stride == 0 and j // rec_stride < n_rec:
            for i in range(n2):
                rec_z[i, j // rec_stride] = y[i]
            for e in range(ne):
                rec_s[e, j // rec_stride] = s[e]
        if pending > 0 and (k - k0) % nsp == 0:
            # once a period at least, so that a run never exceeds nsp < 2^len(Pw)
            _flush_tangent(Pw, slot, pending, Y, Ynew)
            pending = 0
        if (k - k0) % nsp == 0 and (k - k0) // nsp < poi_z.shape[1]:
            pi = (k - k0) // nsp
            for i in range(n2):
                poi_z[i, pi] = y[i]
            if lyap and q == 1:
                nrm = 0.0
                for i in range(n2):
                    nrm += Y[i, 0] * Y[i, 0]
                nrm = math.sqrt(nrm)
                log_growth[pi - 1] = math.log(nrm)
                for i in range(n2):
                    Y[i, 0] /= nrm
    if pending > 0:
        _flush_tangent(Pw, slot, pending, Y, Ynew)
    return STATUS_OK, k
