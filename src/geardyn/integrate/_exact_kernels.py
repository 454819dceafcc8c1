"""Compiled kernels of the exact event-driven integrator (:mod:`geardyn.integrate.exact`).

Everything here works on the *augmented* state ``y = [x, v, 1, cos(w_1 tau), sin(w_1 tau),
...]`` (``N = 2 n + 1 + 2 m`` components, ``w_j = h_j W`` the distinct excitation rates) and
the generator ``L_s`` of contact state ``s`` (``y' = L_s y``, block upper triangular: the
oscillator block is a rotation, the forcing and offsets enter through the coupling columns).
See the docstring of :mod:`geardyn.integrate.exact` for the scheme and its guarantee; the
comments here say why each piece is written the way it is.

Only what runs inside a run is compiled: the run loop (:func:`propagate`), the per-state
matrices it builds on first use (:func:`ensure_slot`) and the shooting orbit's knot helpers.
What runs once per propagator (the frequency arrays, the grid's norm bound, the oscillator
table, the static state, the classification of a start) is NumPy in
:mod:`geardyn.integrate.exact`: compiling it cost seconds on a fresh clone, running it costs
microseconds. Compilation time grows with the code numba and LLVM see, and a helper with
``inline="always"`` is copied (and typed again) at every call site, so only the helpers of
the common path of a grid step are inlined; the rest are ordinary calls (LLVM still inlines
the small ones).

Tuples passed to every kernel (built once per propagator in Python):

``sysf`` (floats): ``MK, MC, MF, MFW, ML, WC, EO, gap, om, d, table, binom, crow, cdrow,
ctn`` with ``MK = M^-1 K``, ``MC = M^-1 C``, ``MF = M^-1 [F0, Fc_1, Fs_1, ...]`` (``n x (1 +
2m)``), ``MFW = dMF/dW``, ``ML[e] = k0_e M^-1 load_e``, ``WC[e]`` the element coordinate,
``EO[e] = [E0_e, Ec_e1, Es_e1, ...]``, ``gap`` the half gaps, ``om`` the rates ``w_j``, ``d``
the diagonal scaling of the bounds (``y~ = d * y``), ``table[k]`` the exact oscillator states at
grid point ``k`` of a period, ``binom`` binomial coefficients, ``crow[e]`` the row of ``u_e``
(``u_e = crow[e] . y``), ``cdrow[e]`` that of ``u_e'`` and ``ctn[e] = |crow[e] / d|_2``.

``sysi`` (ints): ``n, m, nsp, nonlinear flags (array)``; ``sysx`` (floats): ``h, T, W``.

``cache``: per contact state (direct-mapped slots keyed by the base-3 index of the
nonlinear elements' states, :func:`state_index`):
``key, Lc, Ez, Fz, Fok, Sz, B4h, Pd, rho, alpha, Mz, Rk, Gz, Pw`` (see :func:`ensure_slot`).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from geardyn import jit
from geardyn.integrate._constants import (  # noqa: F401 - the kernels' constants, re-exported
    C_BUILDS,
    C_EVENTS,
    C_FLAGGED,
    C_SEGMENTS,
    C_SPLITS,
    C_STEPS,
    C_TAYLOR,
    C_ZERO,
    EPS,
    MAX_DEPTH,
    N_COUNTERS,
    PMAX,
    STATUS_BLOWUP,
    STATUS_CHATTER,
    STATUS_EVENT_CAPACITY,
    STATUS_OK,
    TAYLOR_TOL,
)

jit.watch()  # a first run on a machine compiles; the CLI says so on a terminal

#: numba fastmath flags of the run loop and its inlined pieces (as the Newmark kernels): only
#: ``contract`` (a multiply and an add may fuse into one FMA, rounded once)
FMA = {"contract"}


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
def frequency_setup(W, pws, MFps, hs, w_r0, c_norm, e_norm, n, MF, MFW, d, om):
    """The frequency-dependent arrays of a propagator, into ``MF``, ``MFW``, ``d``, ``om``
    (:func:`geardyn.integrate.exact._frequency_arrays` says what they are). Compiled: a
    frequency continuation builds a propagator at every corrector step, and these few
    small-array operations cost ~40 us in NumPy."""
    m = hs.size
    nc = MF.shape[1]
    for i in range(n):
        for c in range(nc):
            MF[i, c] = 0.0
            MFW[i, c] = 0.0
    for t in range(pws.size):
        pw = pws[t]
        f = W**pw
        fw = pw * W ** (pw - 1.0) if pw != 0.0 else 0.0
        for i in range(n):
            for c in range(nc):
                MF[i, c] += f * MFps[t, i, c]
                if pw != 0.0:
                    MFW[i, c] += fw * MFps[t, i, c]
    om_max = 0.0
    for j in range(m):
        om[j] = hs[j] * W
        om_max = max(om_max, om[j])
    w_r = w_r0 if w_r0 > 0.0 else max(c_norm, om_max, 1.0)
    for i in range(n):
        d[i] = w_r
        d[n + i] = 1.0
    for g in range(1 + m):  # the constant, then each cos/sin pair
        acc = 0.0
        for i in range(n):
            if g == 0:
                acc += MF[i, 0] * MF[i, 0]
            else:
                acc += MF[i, 2 * g - 1] * MF[i, 2 * g - 1] + MF[i, 2 * g] * MF[i, 2 * g]
        cq = math.sqrt(acc) + e_norm[g]
        v = cq / w_r if cq > 0.0 else 1.0
        if g == 0:
            d[2 * n] = v
        else:
            d[2 * n + 2 * g - 1] = v
            d[2 * n + 2 * g] = v


@njit(cache=True)
def norm_bound(L, d, n, ML, WC, EO1, e0b):
    """A bound on ``|D L_s D^-1|_F`` over every contact state: the base state (every nonlinear
    element in the gap; its generator ``L``) plus, per element, the larger norm of its
    increment to either flank (triangle inequality). The increment of element ``e`` to state
    ``s_e`` is ``-k0 M^-1 load_e w_e^T`` on the ``x`` columns and ``k0 M^-1 load_e (E_e + s_e
    b_e)`` on the oscillator columns (:func:`build_generator`): an outer
    product, whose Frobenius norm is the product of its factors' norms; the larger flank is
    the one with ``|E0_e + s_e b_e| = |E0_e| + b_e``.

    ``ML``, ``WC``, ``EO1`` (the oscillator columns of ``EO``) and ``e0b = |E0_e| + b_e``:
    the rows of the nonlinear elements."""
    bound = scaled_norm(L, d)
    n2 = 2 * n
    for e in range(ML.shape[0]):
        a2 = 0.0
        bx2 = 0.0
        for j in range(n):
            dv = d[n + j] * ML[e, j]
            a2 += dv * dv
            dx = WC[e, j] / d[j]
            bx2 += dx * dx
        bo2 = 0.0
        for j in range(EO1.shape[1]):
            do = EO1[e, j] / d[n2 + 1 + j]
            bo2 += do * do
        b0 = e0b[e] / d[n2]
        bound += math.sqrt(a2 * (bx2 + b0 * b0 + bo2))
    return bound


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
        if term <= TAYLOR_TOL:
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
def state_index(s, nonlin):
    """Index of the contact states ``s`` among the ``3^m`` combinations of the ``m``
    nonlinear elements (:func:`geardyn.model.contact.state_index` of their states): a
    linear element's ``+1`` takes no digit, so with a slot per combination the direct-mapped
    cache has no collisions (with the digit, a linear element sent every state to one slot
    of three)."""
    idx = 0
    p = 1
    for e in range(s.size):
        if nonlin[e] != 0:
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
    key, Lc, Ez, Fz, Fok, Sz, B4h, Pd, rho, alpha_h, Mz, Rk, Gz, Pw, ealpha, Fk = cache
    idx = state_index(s, sysi[3])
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
    Pcap = Mz.shape[2] // n2 - 1
    table = sysf[10]
    if key[slot] != idx:
        counters[C_BUILDS] += 1
        build_generator(s, sysf, sysi, L)
        alpha = scaled_norm(L, d) * h
        P = min(taylor_degree(alpha), Pcap)
        Pd[slot] = P
        alpha_h[slot] = alpha
        rho[slot] = taylor_remainder(alpha, P)
        ealpha[slot] = math.exp(alpha)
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
                    Mz[slot, j, kk * n2 + i] = X[i, j]
                    Ez[slot, i, j] += X[i, j]
            for e in range(ne):
                for j in range(N):
                    acc = 0.0
                    for i in range(N):
                        acc += crow[e, i] * X[i, j]
                    Rk[slot, e, j, kk] = acc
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
        # the forced part of the full step from every grid point of a period (the oscillators
        # there are the table's): a full step is then z <- Phi z + Fk[k]
        for kk in range(Fk.shape[1]):
            for i in range(n2):
                acc = 0.0
                for j in range(n2, N):
                    acc += Ez[slot, i, j] * table[kk, j - n2]
                Fk[slot, kk, i] = acc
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
                Gz[slot, j, i] = 0.0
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
                    Gz[slot, j, kk * n2 + i] = G2[i, j]
                    Fz[slot, i, j] += G2[i, j]
        Fok[slot] = 1
    return slot


# ---- root isolation on a step --------------------------------------------------------------------
@njit(cache=True, fastmath=FMA, inline="always")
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


@njit(cache=True, fastmath=FMA)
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
        if abs(f) <= 4.0 * (deg + 1) * EPS * mag:
            return t
        if f > 0.0:
            a_ = t
        else:
            b_ = t
        if b_ - a_ <= 4.0 * EPS * max(1.0, b_):
            return b_
        tn = t - f / df if df != 0.0 else 0.5 * (a_ + b_)
        if not (a_ < tn < b_):
            tn = 0.5 * (a_ + b_)
        t = tn
    return t


@njit(cache=True, fastmath=FMA, inline="always")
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

    Inlined in the run loop up to the two cheap tests that settle nearly every call (an
    ordinary call here cost ~10% of the throughput: its array arguments are reference counts
    taken and dropped per call); the polish and the subdivision are ordinary calls (they run
    at an event or a near-graze only).
    """
    j0 = 0
    if strip or abs(a[0]) <= m:
        j0 = 1
        while j0 < 3 and j0 < deg and abs(a[j0]) <= m:
            j0 += 1
    if a[j0] < -m:
        return 0.0
    dq = deg - j0
    # cheap exclusion first: q(t) >= a_0 + min(0, a_1) - sum_{k>=2} |a_k| on [0, 1];
    # cheap certificate of the common transversal crossing: q(1) < -m and q' < 0 on [0, 1]
    # (q'(t) <= a_1 + max(0, 2 a_2) + sum_{k>=3} k |a_k|): exactly one root, polish it.
    # The three sums in one pass (three dependent chains in flight, not one after another),
    # each in its own order as alone
    low = a[j0] + min(0.0, a[j0 + 1]) if dq >= 1 else a[j0]
    q1 = a[j0] + a[j0 + 1] if dq >= 1 else a[j0]
    dhi = 0.0
    if dq >= 1:
        dhi = a[j0 + 1] + (max(0.0, 2.0 * a[j0 + 2]) if dq >= 2 else 0.0)
    if dq >= 2:
        ak = a[j0 + 2]
        low -= abs(ak)
        q1 += ak
    for k in range(3, dq + 1):
        ak = a[j0 + k]
        low -= abs(ak)
        q1 += ak
        dhi += k * abs(ak)
    if low >= -m:
        return -1.0
    if q1 < -m and dq >= 1 and dhi < 0.0:
        return _polish(a, j0, dq, 0.0, 1.0, a[j0], q1)
    return _bernstein_root(a, j0, dq, m, binom, stk, lo_s, hi_s, tmp_l, tmp_r, counters)


@njit(cache=True, fastmath=FMA)
def _bernstein_root(a, j0, dq, m, binom, stk, lo_s, hi_s, tmp_l, tmp_r, counters):
    """The Bernstein subdivision of :func:`first_root` on ``q(t) = sum_k a[j0 + k] t^k``
    (``k <= dq``): its first crossing below ``-m`` in ``[0, 1]``, else ``-1``."""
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
@njit(cache=True, fastmath=FMA, inline="always")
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


@njit(cache=True, fastmath=FMA, inline="always")
def _inside(se, lo, hi, delta, b):
    """Whether ``[lo - delta, hi + delta]`` lies inside the region of contact state ``se``."""
    if se > 0:
        return lo - delta > b
    if se < 0:
        return hi + delta < -b
    return hi + delta < b and lo - delta > -b


@njit(cache=True, fastmath=FMA, inline="always")
def _step_excluded(se, u0, du0, u1, du1, h, delta, b):
    """The exclusion test of one element over a grid step (module doc of exact, 1.): the
    range of the cubic Hermite interpolant widened by ``delta`` inside the state's region.
    First on the hull of its Bernstein control points ``u0, u0 + h du0 / 3, u1 - h du1 / 3,
    u1`` (which contains the range: no division, no root), then, only if that is
    inconclusive, on the range itself; the decision is the range's either way."""
    c1 = u0 + du0 * (h / 3.0)
    c2 = u1 - du1 * (h / 3.0)
    lo = min(min(u0, u1), min(c1, c2))
    hi = max(max(u0, u1), max(c1, c2))
    if _inside(se, lo, hi, delta, b):
        return True
    lo, hi = _hermite_range(u0, du0, u1, du1, h)
    return _inside(se, lo, hi, delta, b)


@njit(cache=True, fastmath=FMA, inline="always")
def _scaled_norm_vec(y, d):
    acc = 0.0
    for i in range(y.size):
        v = d[i] * y[i]
        acc += v * v
    return math.sqrt(acc)


@njit(cache=True, fastmath=FMA, inline="always")
def _dot(a, b):
    acc = 0.0
    for i in range(a.size):
        acc += a[i] * b[i]
    return acc


# ---- one step: resolution by Taylor polynomials -------------------------------------------------
@njit(cache=True, fastmath=FMA)
def _taylor_vectors(M, slot, P, n2, x, nx, V):
    """``V[k n2 + i] = sum_{j < nx} M[slot, j, k n2 + i] x[j]`` for ``k <= P``: the Taylor
    vectors ``M_k x`` of the stored powers (``M[slot, j, k n2 + i] = (M_k)_ij``), one contiguous
    multiply-add over ``(k, i)`` per column ``j`` (vectorised; no reduction chain)."""
    L = (P + 1) * n2
    for m in range(L):
        V[m] = 0.0
    # two columns per pass over V: half the loads and stores of V, the same sums in the same
    # order (so the same bits)
    j = 0
    while j + 2 <= nx:
        xj = x[j]
        xj1 = x[j + 1]
        for m in range(L):
            V[m] = V[m] + M[slot, j, m] * xj + M[slot, j + 1, m] * xj1
        j += 2
    if j < nx:
        xj = x[j]
        for m in range(L):
            V[m] += M[slot, j, m] * xj


@njit(cache=True, fastmath=FMA)
def _horner_vectors(V, P, n2, r, out):
    """``out[i] = sum_{k <= P} r^k V[k n2 + i]``.

    Four Horner chains at a time: one chain is a dependent multiply-add per degree (its
    latency, not the arithmetic, is the cost), four in flight take the time of one. Each
    ``out[i]`` is the same chain as alone (the same bits)."""
    i = 0
    while i + 4 <= n2:
        a0 = V[P * n2 + i]
        a1 = V[P * n2 + i + 1]
        a2 = V[P * n2 + i + 2]
        a3 = V[P * n2 + i + 3]
        for kk in range(P - 1, -1, -1):
            b = kk * n2 + i
            a0 = a0 * r + V[b]
            a1 = a1 * r + V[b + 1]
            a2 = a2 * r + V[b + 2]
            a3 = a3 * r + V[b + 3]
        out[i] = a0
        out[i + 1] = a1
        out[i + 2] = a2
        out[i + 3] = a3
        i += 4
    while i < n2:
        acc = V[P * n2 + i]
        for kk in range(P - 1, -1, -1):
            acc = acc * r + V[kk * n2 + i]
        out[i] = acc
        i += 1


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


@njit(cache=True)
def knot_moments(tau, y, row, Ls, codes, P):
    """Mean and RMS about the mean of ``f = row . y`` over the knots' span, exact to round-off:
    on a knot interval of length ``r`` in contact state code ``c`` (``codes[k]``, generator
    ``Ls[c]``), ``f(tau_k + r u) = sum_j b_j u^j`` with ``b_j = row (L r)^j y_k / j!``, ``j <=
    P`` (the Taylor degree exact for ``r <= h``); ``int f = r sum_j b_j / (j + 1)``, and the
    square's coefficients beyond degree ``P`` are below the truncation of the series itself."""
    K = tau.size
    if K < 2 or tau[K - 1] <= tau[0]:
        return _dot(row, y[:, 0]), 0.0
    N = y.shape[0]
    nc = Ls.shape[0]
    R = np.empty((nc, P + 1, N))  # row L^j / j! per state
    for c in range(nc):
        for i in range(N):
            R[c, 0, i] = row[i]
        for j in range(1, P + 1):
            for i in range(N):
                acc = 0.0
                for m in range(N):
                    acc += R[c, j - 1, m] * Ls[c, m, i]
                R[c, j, i] = acc / j
    B = np.empty((K - 1, P + 1))
    inv = np.empty(2 * P + 2)  # 1 / (m + 1): no division in the loops
    for m in range(2 * P + 2):
        inv[m] = 1.0 / (m + 1)
    span = tau[K - 1] - tau[0]
    s1 = 0.0
    yk = np.empty(N)
    for k in range(K - 1):
        r = tau[k + 1] - tau[k]
        c = codes[k]
        for i in range(N):
            yk[i] = y[i, k]
        rp = 1.0
        acc_int = 0.0
        for j in range(P + 1):
            a = 0.0
            for i in range(N):
                a += R[c, j, i] * yk[i]
            B[k, j] = a * rp
            acc_int += B[k, j] * inv[j]
            rp *= r
        s1 += r * acc_int
    mean = s1 / span
    s2 = 0.0
    for k in range(K - 1):
        r = tau[k + 1] - tau[k]
        B[k, 0] -= mean
        acc = 0.0
        for i in range(P + 1):
            bi = B[k, i]
            # b_i^2 u^(2i) and 2 b_i b_j u^(i+j), i < j, up to degree P
            if 2 * i <= P:
                acc += bi * bi * inv[2 * i]
            cross = 0.0
            for j in range(i + 1, P + 1 - i):
                cross += B[k, j] * inv[i + j]
            acc += 2.0 * bi * cross
        s2 += r * acc
    return mean, math.sqrt(max(s2 / span, 0.0))


@njit(cache=True, fastmath=FMA)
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


@njit(cache=True, fastmath=FMA, inline="always")
def _grid_values(z, n2, kn, crow, cdrow, uo, duo, d, on2, u, du):
    """``u_e``, ``u_e'`` of every element and ``|y~|`` at grid point ``kn`` of a period, from
    the ``[x, v]`` part of ``z`` (its first ``n2 = 2n`` entries) and the tabulated oscillator
    parts: ``uo[kn, e] = crow[e, 2n:] . table[kn]``, ``duo`` likewise, ``on2`` the largest
    ``|table~[k]|^2`` (the rotation keeps it, up to rounding)."""
    acc = on2
    for i in range(n2):
        v = d[i] * z[i]
        acc += v * v
    for e in range(crow.shape[0]):
        a = uo[kn, e]
        b = duo[kn, e]
        for j in range(n2):
            a += crow[e, j] * z[j]
            b += cdrow[e, j] * z[j]
        u[e] = a
        du[e] = b
    return math.sqrt(acc)


@njit(cache=True, inline="always")
def _take_extremes(ext, u, s):
    """A grid point of the extremes window: ``u`` into ``ext[e, 0:2]`` (min, max), a visit of
    the contact state ``s[e]`` into ``ext[e, 2:5]`` (:func:`propagate`)."""
    for e in range(u.size):
        ext[e, 0] = min(ext[e, 0], u[e])
        ext[e, 1] = max(ext[e, 1], u[e])
        ext[e, 3 + s[e]] += 1.0


# ---- the run -------------------------------------------------------------------------------------
@njit(cache=True, fastmath=FMA)
def propagate(y, s, k0, th0, n_steps, want_dW, Y, eta, lyap, sysf, sysi, sysx, cache,
              rec_start, rec_stride, rec_z, rec_s, poi_z, log_growth, samp_k, samp_th, samp_z,
              store, ev_tau, ev_elem, ev_state, ev_z, counters, max_abs, max_events, ext_lo,
              ext_hi, ext):
    """Advance ``y`` from ``th0`` inside grid step ``k0`` (``th0 = 0``: at grid point ``k0``)
    through ``n_steps`` grid steps. Records ``z`` (and ``s``) at grid points
    ``rec_start + j rec_stride`` (``j < rec_z.shape[1]``), at every ``nsp``-th grid point from
    ``k0`` in ``poi_z`` (with the tangent renormalised there when ``lyap``), and at the sorted
    sample instants ``(samp_k, samp_th)``. Over the grid points ``ext_lo..ext_hi`` (unless
    ``ext`` has no rows) ``ext[e] = [min u_e, max u_e, visits of the states -1, 0, 1]``, a
    visit a grid point in the state or a contact change into it in a step of the window: the
    deflection extremes and contact states of a recorded window without recording it at every
    grid point. Returns ``(status, grid index reached)``.

    The loop of a grid step calls nothing on its common path (the full step that passes the
    exclusion test): ``z <- Ez y``, the deflections and slopes at the new grid point from
    ``z`` and tabulated oscillator parts (so the next step starts with them), the test on the
    Bernstein hull of the Hermite cubic; the tangent of a run of such steps is applied once
    at its end (:func:`_flush_tangent`). A step that fails the test is resolved
    (written out in the loop).
    """
    n, nsp, nonlin = sysi[0], sysi[2], sysi[3]
    gap, d, table = sysf[7], sysf[9], sysf[10]
    crow, cdrow, ctn, uo, duo = sysf[12], sysf[13], sysf[14], sysf[15], sysf[16]
    on2 = sysf[17][0]
    h, T = sysx[0], sysx[1]
    key, Ez, Fz, Fok, B4h = cache[0], cache[2], cache[3], cache[4], cache[6]
    Pw, Fk = cache[13], cache[15]
    n2 = 2 * n
    N = y.size
    ne = s.size
    q = Y.shape[1]
    Pm = PMAX + 1
    bk = np.empty(Pm)
    pw = np.empty(Pm)
    acoef = np.empty(Pm)
    stk = np.empty((2 * MAX_DEPTH + 4, Pm))
    lo_s = np.empty(2 * MAX_DEPTH + 4)
    hi_s = np.empty(2 * MAX_DEPTH + 4)
    tl = np.empty(Pm)
    tr = np.empty(Pm)
    zb = np.empty(n2)
    Yb = np.empty((n2, max(q, 1)))
    Cq = np.empty((n2, n2))
    eb = np.empty(n2)
    V = np.empty(Pm * n2)
    om, binom = sysf[8], sysf[11]
    Pd, rho, Mz, Rk, Gz, ealpha = cache[7], cache[8], cache[10], cache[11], cache[12], cache[14]
    zn = np.empty(n2)
    en = np.empty(n2)
    u0 = np.empty(ne)
    du0 = np.empty(ne)
    u1 = np.empty(ne)
    du1 = np.empty(ne)
    any_nl = False
    for e in range(ne):
        if nonlin[e] != 0:
            any_nl = True
    test = any_nl
    rnd = 64.0 * N * EPS  # rounding margin of the test, per unit |y~| (and b)
    n_rec = rec_z.shape[1]
    n_poi = poi_z.shape[1]
    n_samp = samp_k.size
    # the next grid point to record (-1: none)
    rec_i = 0
    if n_rec > 0 and k0 > rec_start:
        rec_i = (k0 - rec_start + rec_stride - 1) // rec_stride
    rec_next = rec_start + rec_i * rec_stride if rec_i < n_rec else -1
    ptr = 0
    k = k0
    kc = k0 % nsp
    # records at the start
    if th0 == 0.0:
        while ptr < n_samp and samp_k[ptr] == k and samp_th[ptr] == 0.0:
            for i in range(n2):
                samp_z[i, ptr] = y[i]
            ptr += 1
        if k == rec_next:
            for i in range(n2):
                rec_z[i, rec_i] = y[i]
            for e in range(ne):
                rec_s[e, rec_i] = s[e]
            rec_i += 1
            rec_next = rec_next + rec_stride if rec_i < n_rec else -1
        if n_poi > 0:
            for i in range(n2):
                poi_z[i, 0] = y[i]
    # deflections, slopes and |y~| at the start of the step (carried from step to step)
    ny0 = _scaled_norm_vec(y, d)
    for e in range(ne):
        u0[e] = _dot(crow[e], y)
        du0[e] = _dot(cdrow[e], y)
    n_ext = ext.shape[0]
    if n_ext > 0 and th0 == 0.0 and ext_lo <= k0 <= ext_hi:
        _take_extremes(ext, u0, s)
    th = th0
    idx = state_index(s, nonlin)
    slot = idx % key.size
    if key[slot] != idx or (want_dW and Fok[slot] == 0):
        slot = ensure_slot(s, want_dW, sysf, sysi, sysx, cache, counters)
    pending = 0  # full steps whose tangent propagation is still to be applied (one state)
    since = 0  # grid steps since the last period start (from k0)
    pi = 0
    for _ in range(n_steps):
        kn = kc + 1
        if kn == nsp:
            kn = 0
        need = th > 0.0 or (ptr < n_samp and samp_k[ptr] == k and samp_th[ptr] > 0.0)
        have = False  # zn holds the exact full step
        carried = False  # u1, du1, ny1 hold the values at its end
        full = False
        ny1 = 0.0
        if not need:
            # z <- Phi z + Fk[k], four rows at a time: a row is a chain of dependent
            # multiply-adds, four in flight cost the latency of one (each row's sum in the
            # same order as alone: the same bits)
            i = 0
            while i + 4 <= n2:
                a0 = Fk[slot, kc, i]
                a1 = Fk[slot, kc, i + 1]
                a2 = Fk[slot, kc, i + 2]
                a3 = Fk[slot, kc, i + 3]
                for j in range(n2):
                    yj = y[j]
                    a0 += Ez[slot, i, j] * yj
                    a1 += Ez[slot, i + 1, j] * yj
                    a2 += Ez[slot, i + 2, j] * yj
                    a3 += Ez[slot, i + 3, j] * yj
                zn[i] = a0
                zn[i + 1] = a1
                zn[i + 2] = a2
                zn[i + 3] = a3
                i += 4
            while i < n2:
                acc = Fk[slot, kc, i]
                for j in range(n2):
                    acc += Ez[slot, i, j] * y[j]
                zn[i] = acc
                i += 1
            have = True
            full = True
            if test:
                ny1 = _grid_values(zn, n2, kn, crow, cdrow, uo, duo, d, on2, u1, du1)
                carried = True
                for e in range(ne):
                    if nonlin[e] == 0:
                        continue
                    b = gap[e]
                    delta = B4h[slot, e] * ny0 + rnd * (ctn[e] * ny0 + b)
                    if not _step_excluded(s[e], u0[e], du0[e], u1[e], du1[e], h, delta, b):
                        full = False
                        need = True
                        break
        if need:
            counters[C_FLAGGED] += 1
            if pending > 0:  # the resolution propagates the tangent itself, from here
                _flush_tangent(Pw, slot, pending, Y, Yb)
                pending = 0
            # the resolution: advance y (at th inside grid step k) to the end of the step,
            # switching the contact state at every crossing; moved is False when nothing was
            # advanced (no crossing, no partial start): the exact full step is taken below.
            # Written out here, not a function: an inlined function's tuple items and array
            # arguments are reference counts taken and dropped on every call. (Nor does a
            # function of its own compile faster: numba links a callee's module into every
            # caller and LLVM optimises and generates its code again there; measured, the
            # total was no smaller.)
            status = STATUS_OK
            tau_k = (k // nsp) * T + kc * h
            forced = -1
            forced_prev = 0
            zero_run = 0
            n_ev = 0
            moved = th > 0.0
            while True:
                idx = state_index(s, nonlin)
                slot = idx % key.size
                if key[slot] != idx or (want_dW and Fok[slot] == 0):
                    slot = ensure_slot(s, want_dW, sysf, sysi, sysx, cache, counters)
                P = Pd[slot]
                ea = ealpha[slot]
                w = h - th
                rw = w / h
                counters[C_TAYLOR] += 1
                ny = _scaled_norm_vec(y, d)
                # sum_k |p~_k| <= e^alpha |y~|: the rounding scale of the coefficients
                mag = ea * ny
                t_best = 2.0
                e_best = -1
                new_best = 0
                # the powers rw^k first, apart from the sums below: the chain of products
                # then runs alongside them (the same products in the same order)
                f = rw
                for kk in range(1, P + 1):
                    pw[kk] = f
                    f *= rw
                for e in range(ne):
                    if nonlin[e] == 0:
                        continue
                    for kk in range(P + 1):
                        bk[kk] = 0.0
                    j = 0
                    while j + 2 <= N:  # two columns per pass (as _taylor_vectors)
                        yj = y[j]
                        yj1 = y[j + 1]
                        for kk in range(P + 1):
                            bk[kk] = (bk[kk] + Rk[slot, e, j, kk] * yj
                                      + Rk[slot, e, j + 1, kk] * yj1)
                        j += 2
                    if j < N:
                        yj = y[j]
                        for kk in range(P + 1):
                            bk[kk] += Rk[slot, e, j, kk] * yj
                    for kk in range(1, P + 1):
                        bk[kk] *= pw[kk]
                    b = gap[e]
                    m = ctn[e] * (rho[slot] * ny + 32.0 * (N + P) * EPS * mag) + 32.0 * EPS * b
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
                        t = first_root(acoef, P, m, strip, binom, stk, lo_s, hi_s, tl, tr,
                                       counters)
                        if t >= 0.0 and t < t_best:
                            t_best = t
                            e_best = e
                            new_best = new
                t_end = t_best if e_best >= 0 else 1.0
                # samples inside (th, th + t_end w]
                while ptr < samp_k.size and samp_k[ptr] == k and samp_th[ptr] > th \
                        and (samp_th[ptr] - th) <= t_end * w * (1.0 + 4.0 * EPS):
                    rs = min(samp_th[ptr] - th, w) / h
                    _taylor_vectors(Mz, slot, P, n2, y, N, V)
                    _horner_vectors(V, P, n2, rs, zb)
                    for i in range(n2):
                        samp_z[i, ptr] = zb[i]
                    ptr += 1
                if e_best < 0 and not moved:
                    status, moved = STATUS_OK, False
                    break
                r = t_end * rw
                _taylor_vectors(Mz, slot, P, n2, y, N, V)
                _horner_vectors(V, P, n2, r, zb)  # z rows of exp(L r h) y
                if q == 1:
                    Lv = (P + 1) * n2
                    for mm in range(Lv):
                        V[mm] = 0.0
                    for j in range(n2):
                        yj = Y[j, 0]
                        for mm in range(Lv):
                            V[mm] += Mz[slot, j, mm] * yj
                    _horner_vectors(V, P, n2, r, eb)
                    for i in range(n2):
                        Y[i, 0] = eb[i]
                elif q > 1:
                    for j in range(n2):  # column j of exp(L r h)'s z block: Horner
                        _horner_vectors(Mz[slot, j], P, n2, r, eb)
                        for i in range(n2):
                            Cq[i, j] = eb[i]
                    for i in range(n2):
                        for c in range(q):
                            acc = 0.0
                            for j in range(n2):
                                acc += Cq[i, j] * Y[j, c]
                            Yb[i, c] = acc
                    for i in range(n2):
                        for c in range(q):
                            Y[i, c] = Yb[i, c]
                if want_dW:
                    _taylor_vectors(Gz, slot, P, n2, y, N, V)
                    Lv = (P + 1) * n2
                    for j in range(n2):
                        ej = eta[j]
                        for mm in range(Lv):
                            V[mm] += Mz[slot, j, mm] * ej
                    _horner_vectors(V, P, n2, r, eb)
                    for i in range(n2):
                        eta[i] = eb[i]
                counters[C_SEGMENTS] += 1
                th_new = th + t_end * w
                for i in range(n2):
                    y[i] = zb[i]
                moved = True
                if e_best < 0:
                    status, moved = STATUS_OK, True
                    break
                for j in range(om.size):  # the exact oscillators: the grid values rotated by th_new
                    a = om[j] * th_new
                    ca = math.cos(a)
                    sa = math.sin(a)
                    c0 = table[kc, 1 + 2 * j]
                    s0 = table[kc, 2 + 2 * j]
                    y[n2 + 1 + 2 * j] = c0 * ca - s0 * sa
                    y[n2 + 2 + 2 * j] = s0 * ca + c0 * sa
                # a crossing: switch the element that fired
                counters[C_EVENTS] += 1
                if n_ext > 0 and ext_lo <= k < ext_hi:
                    ext[e_best, 3 + new_best] += 1.0
                n_ev += 1
                if store:
                    c = counters[C_EVENTS] - 1
                    if c >= ev_tau.size:
                        status, moved = STATUS_EVENT_CAPACITY, True
                        break
                    ev_tau[c] = tau_k + th_new
                    ev_elem[c] = e_best
                    ev_state[c] = new_best
                    for i in range(n2):
                        ev_z[i, c] = y[i]
                if t_best == 0.0:
                    counters[C_ZERO] += 1
                    zero_run += 1
                    if zero_run > 2 * ne + 2:
                        status, moved = STATUS_CHATTER, True
                        break
                else:
                    zero_run = 0
                if n_ev > max_events:
                    status, moved = STATUS_CHATTER, True
                    break
                forced = e_best
                forced_prev = s[e_best]
                s[e_best] = new_best
                th = th_new
                if h - th <= 1e-14 * h:
                    status, moved = STATUS_OK, True
                    break
            if status != STATUS_OK:
                return status, k
            # the state may have changed (and a slot been rebuilt): look it up again
            idx = state_index(s, nonlin)
            slot = idx % key.size
            if key[slot] != idx or (want_dW and Fok[slot] == 0):
                slot = ensure_slot(s, want_dW, sysf, sysi, sysx, cache, counters)
            if moved:
                carried = False
            else:  # no crossing: the exact full step after all
                if not have:
                    for i in range(n2):
                        acc = Fk[slot, kc, i]
                        for j in range(n2):
                            acc += Ez[slot, i, j] * y[j]
                        zn[i] = acc
                    carried = False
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
                    en[i] = acc
                for i in range(n2):
                    eta[i] = en[i]
            for i in range(n2):
                y[i] = zn[i]
        for i in range(n2, N):  # the oscillators from the exact table (no drift)
            y[i] = table[kn, i - n2]
        th = 0.0
        k += 1
        kc = kn
        since += 1
        counters[C_STEPS] += 1
        for i in range(n2):
            if not abs(y[i]) <= max_abs:
                return STATUS_BLOWUP, k
        if carried:
            ny0 = ny1
            for e in range(ne):
                u0[e] = u1[e]
                du0[e] = du1[e]
        elif test or n_ext > 0:
            ny0 = _grid_values(y, n2, kn, crow, cdrow, uo, duo, d, on2, u0, du0)
        if n_ext > 0 and ext_lo <= k <= ext_hi:
            _take_extremes(ext, u0, s)
        while ptr < n_samp and samp_k[ptr] == k and samp_th[ptr] == 0.0:
            for i in range(n2):
                samp_z[i, ptr] = y[i]
            ptr += 1
        if k == rec_next:
            for i in range(n2):
                rec_z[i, rec_i] = y[i]
            for e in range(ne):
                rec_s[e, rec_i] = s[e]
            rec_i += 1
            rec_next = rec_next + rec_stride if rec_i < n_rec else -1
        if since == nsp:
            since = 0
            pi += 1
            if pending > 0:
                # once a period at least, so that a run never exceeds nsp < 2^len(Pw)
                _flush_tangent(Pw, slot, pending, Y, Yb)
                pending = 0
            if pi < n_poi:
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
        _flush_tangent(Pw, slot, pending, Y, Yb)
    return STATUS_OK, k
