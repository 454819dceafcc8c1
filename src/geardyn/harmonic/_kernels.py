"""Compiled kernels of the exact dead-zone projection (numba, cached on disk).

One call does what :mod:`geardyn.harmonic.exact` describes for one element: bracket the
switching instants on the sampled ``u`` (sampled by the caller's FFT, or here by
:func:`sample_real`), polish them by safeguarded Newton, classify the segments, build the
closed-form indicator coefficients and the products (direct convolutions restricted to the
coefficients needed), and optionally fill the Toeplitz-plus-Hankel matrix of ``k g'(u)``.
The arithmetic follows the NumPy reference implementation step by step, so results agree
with it to round-off.

Everything here is private; the public functions live in :mod:`geardyn.harmonic.exact`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from geardyn import jit

jit.watch()  # a first run on a machine compiles; the CLI says so on a terminal

TWO_PI = 2.0 * np.pi
_EPS = float(np.finfo(float).eps)


@njit(cache=True)
def to_complex(real):
    """One-sided complex coefficients of a real coefficient vector ``[a0, a1, b1, ...]``."""
    m = (real.size + 1) // 2
    c = np.empty(m, dtype=np.complex128)
    c[0] = real[0]
    for n in range(1, m):
        c[n] = complex(0.5 * real[2 * n - 1], -0.5 * real[2 * n])
    return c


@njit(cache=True)
def spectrum(c, n_grid):
    """``irfft`` input whose transform samples the signal ``c`` on an ``n_grid`` grid."""
    spec = np.zeros(n_grid // 2 + 1, dtype=np.complex128)
    for n in range(c.size):
        spec[n] = c[n] * n_grid
    return spec


@njit(cache=True)
def _value(c, t):
    """``Re sum_n w_n c_n e^{int}`` (``w_0 = 1``, ``w_n = 2``) by a running product."""
    z = complex(math.cos(t), math.sin(t))
    p = 1.0 + 0.0j
    s = 0.0j
    for n in range(1, c.size):
        p = p * z
        s += c[n] * p
    return c[0].real + 2.0 * s.real


@njit(cache=True)
def _value_slope(c, t):
    """Signal and its first derivative at ``t``."""
    z = complex(math.cos(t), math.sin(t))
    p = 1.0 + 0.0j
    s = 0.0j
    d = 0.0j
    for n in range(1, c.size):
        p = p * z
        v = c[n] * p
        s += v
        d += n * v
    # derivative weight 2 (i n): Re(2 i n v) = -2 n Im(v)
    return c[0].real + 2.0 * s.real, -2.0 * d.imag


@njit(cache=True)
def _slope_curvature(c, t):
    """First and second derivatives at ``t``."""
    z = complex(math.cos(t), math.sin(t))
    p = 1.0 + 0.0j
    d1 = 0.0j
    d2 = 0.0j
    for n in range(1, c.size):
        p = p * z
        v = c[n] * p
        d1 += n * v
        d2 += (n * n) * v
    return -2.0 * d1.imag, -2.0 * d2.real


@njit(cache=True)
def _sign(x):
    if x > 0.0:
        return 1.0
    if x < 0.0:
        return -1.0
    return 0.0


@njit(cache=True)
def _sort_small(a):
    """``a`` sorted in place by insertion and returned: the arrays here are short and come
    nearly sorted (phases found in grid order, one wrap at most), so this is linear in
    practice, and it compiles in a fraction of the time numba's generic quicksort for
    ``np.sort`` takes on a cold cache (measured: benchmarks/bench_startup.py)."""
    for i in range(1, a.size):
        v = a[i]
        j = i - 1
        while j >= 0 and a[j] > v:
            a[j + 1] = a[j]
            j -= 1
        a[j + 1] = v
    return a


@njit(cache=True)
def crossings(c, d, level):
    """Sorted phases in ``[0, 2 pi)`` where ``c`` (sampled as ``d``) crosses ``level``.

    Same algorithm as the reference: sign changes of the samples bracket the roots, linear
    interpolation starts Newton, steps leaving the bracket are replaced by bisection,
    tangencies without a sign change are skipped.
    """
    n_grid = d.size
    h = TWO_PI / n_grid
    count = 0
    for i in range(n_grid):
        j = i + 1 if i + 1 < n_grid else 0
        if (d[i] - level > 0.0) != (d[j] - level > 0.0):
            count += 1
    out = np.empty(count)
    if count == 0:
        return out
    amp = abs(level)
    for n in range(c.size):
        amp += 2.0 * abs(c[n])
    tiny = 64.0 * _EPS * amp
    k = 0
    for i in range(n_grid):
        j = i + 1 if i + 1 < n_grid else 0
        flo = d[i] - level
        fhi = d[j] - level
        if (flo > 0.0) == (fhi > 0.0):
            continue
        lo = i * h
        hi = lo + h
        t = lo + h * flo / (flo - fhi)
        for _ in range(60):
            f, df = _value_slope(c, t)
            f -= level
            if _sign(f) == _sign(flo):
                lo = t
                flo = f
            else:
                hi = t
            tn = t - f / df if df != 0.0 else math.nan
            if not math.isfinite(tn) or tn < lo or tn > hi:
                tn = 0.5 * (lo + hi)
            small = abs(f) <= tiny
            done = small or abs(tn - t) <= 1e-13
            if not small:
                t = tn
            if done:
                break
        out[k] = t % TWO_PI  # Python (and np.mod) semantics: in [0, 2 pi)
        k += 1
    return _sort_small(out)


@njit(cache=True)
def contact_segments(c, d, half_gap):
    """Segment starts and contact states (``+1``, ``0``, ``-1``) of the signal ``c``."""
    if half_gap == 0.0:
        times = crossings(c, d, 0.0)
    else:
        tp = crossings(c, d, half_gap)
        tm = crossings(c, d, -half_gap)
        times = _sort_small(np.concatenate((tp, tm)))
    m = times.size
    if m == 0:
        starts = np.zeros(1)
        mids = np.zeros(1)
    else:
        starts = times
        mids = np.empty(m)
        for i in range(m):
            end = times[i + 1] if i + 1 < m else times[0] + TWO_PI
            mids[i] = 0.5 * (times[i] + end)
    states = np.empty(starts.size, dtype=np.int8)
    for i in range(starts.size):
        um = _value(c, mids[i])
        if half_gap == 0.0:
            states[i] = 1 if um >= 0.0 else -1
        elif um > half_gap:
            states[i] = 1
        elif um < -half_gap:
            states[i] = -1
        else:
            states[i] = 0
    return starts, states


_BLOCK = 32


@njit(cache=True)
def _add_exponentials(out, t, sign, kmax):
    """``out[k] += sign * e^{-ikt}`` for ``k = 1..kmax``.

    ``e^{-ikt} = e^{-i B m t} e^{-i r t}`` (``k = B m + r``) from ``B + kmax/B`` exactly
    rounded exponentials: each value is one complex product of correctly rounded numbers,
    as accurate as evaluating ``exp(-ikt)`` directly (whose argument ``k t`` is rounded
    too), at a fraction of the trigonometric calls.
    """
    small = np.empty(_BLOCK, dtype=np.complex128)
    for r in range(_BLOCK):
        small[r] = complex(math.cos(r * t), -math.sin(r * t))
    for m in range(kmax // _BLOCK + 1):
        base = m * _BLOCK
        big = complex(math.cos(base * t), -math.sin(base * t)) if m > 0 else 1.0 + 0.0j
        r0 = 1 if m == 0 else 0
        r1 = min(_BLOCK, kmax - base + 1)
        for r in range(r0, r1):
            out[base + r] += sign * (big * small[r])


@njit(cache=True)
def indicator_coefficients(starts, states, state, kmax):
    """One-sided coefficients ``0..kmax`` of the indicator of the segments in ``state``."""
    out = np.zeros(kmax + 1, dtype=np.complex128)
    m = starts.size
    total = 0.0
    for i in range(m):
        if states[i] != state:
            continue
        ta = starts[i]
        tb = starts[i + 1] if i + 1 < m else starts[0] + TWO_PI
        total += tb - ta
        _add_exponentials(out, ta, 1.0, kmax)
        _add_exponentials(out, tb, -1.0, kmax)
    out[0] = total / TWO_PI
    for k in range(1, kmax + 1):
        out[k] = out[k] / (1j * k * TWO_PI)
    return out


@njit(cache=True)
def _at(a, j):
    """Two-sided coefficient ``j`` of a real signal with one-sided coefficients ``a``."""
    if j >= 0:
        return a[j]
    return a[-j].conjugate()


@njit(cache=True)
def product(a, b, kmax):
    """One-sided coefficients ``0..kmax`` of the product of two real signals (exact)."""
    na = a.size - 1
    nb = b.size - 1
    out = np.zeros(kmax + 1, dtype=np.complex128)
    top = min(kmax, na + nb)
    for k in range(top + 1):
        s = 0.0j
        for j in range(max(-na, k - nb), min(na, k + nb) + 1):
            s += _at(a, j) * _at(b, k - j)
        out[k] = s
    return out


@njit(cache=True)
def real_product_matrix(c, n_harmonics):
    """Real-basis matrix of multiplication by ``c(t)`` (one-sided ``c_0..c_2N``).

    With ``c^-_{mn} = c_{m-n}`` and ``c^+_{mn} = c_{m+n}`` (two-sided indices): the cos-cos
    block is ``Re(c^- + c^+)``, cos-sin ``Im(c^-) - Im(c^+)``, sin-cos ``-Im(c^- + c^+)``,
    sin-sin ``Re(c^-) - Re(c^+)``; the constant row is halved.
    """
    N = n_harmonics
    H = 2 * N + 1
    T = np.empty((H, H))
    T[0, 0] = 0.5 * (2.0 * c[0].real)
    for n in range(1, N + 1):
        cm = c[n].conjugate()  # c_{0-n}
        cp = c[n]
        T[0, 2 * n - 1] = 0.5 * (cm + cp).real
        T[0, 2 * n] = 0.5 * (cm.imag - cp.imag)
    for m in range(1, N + 1):
        cm = c[m]
        cp = c[m]
        T[2 * m - 1, 0] = (cm + cp).real
        T[2 * m, 0] = -(cm + cp).imag
        r1 = 2 * m - 1
        r2 = 2 * m
        for n in range(1, N + 1):
            k = m - n
            cm = c[k] if k >= 0 else c[-k].conjugate()
            cp = c[m + n]
            T[r1, 2 * n - 1] = cm.real + cp.real
            T[r1, 2 * n] = cm.imag - cp.imag
            T[r2, 2 * n - 1] = -(cm.imag + cp.imag)
            T[r2, 2 * n] = cm.real - cp.real
    return T


@njit(cache=True)
def to_real(c, n_harmonics):
    """Real ``[a0, a1, b1, ...]`` (``N`` harmonics) from one-sided ``c_0..``."""
    out = np.zeros(2 * n_harmonics + 1)
    out[0] = c[0].real
    for k in range(1, min(c.size - 1, n_harmonics) + 1):
        out[2 * k - 1] = 2.0 * c[k].real
        out[2 * k] = -2.0 * c[k].imag
    return out


@njit(cache=True)
def indicators(uc, d, half_gap, kmax):
    """Contact segments of ``u`` (sampled as ``d``) and the coefficients ``0..kmax`` of the
    indicators of the drive-flank (``+1``) and back-flank (``-1``) segments."""
    starts, states = contact_segments(uc, d, half_gap)
    chi_p = indicator_coefficients(starts, states, 1, kmax)
    chi_m = indicator_coefficients(starts, states, -1, kmax)
    return starts, states, chi_p, chi_m


@njit(cache=True)
def dead_zone(uc, kc, d, half_gap, n_harmonics):
    """Exact coefficients of ``k g(u)`` (one-sided ``0..N``) and of ``k g'(u)``
    (one-sided ``0..2N``) with the contact segments; ``d`` samples ``u`` on the root grid.
    Products by direct convolution (for few harmonics)."""
    N = n_harmonics
    du = uc.size - 1
    dk = kc.size - 1
    kmax = max(N + du + dk, 2 * N + dk)
    starts, states, chi_p, chi_m = indicators(uc, d, half_gap, kmax)
    chi = chi_p + chi_m
    p = product(kc, uc, du + dk)  # k u
    force = product(chi, p, N)
    if half_gap != 0.0:
        force -= half_gap * product(chi_p - chi_m, kc, N)
    stiff = product(chi, kc, 2 * N)
    return force, stiff, starts, states


@njit(cache=True)
def dead_zone_real(u_real, kc, d, half_gap, n_harmonics):
    """:func:`dead_zone` with the force in the real basis."""
    uc = to_complex(u_real)
    force, stiff, starts, states = dead_zone(uc, kc, d, half_gap, n_harmonics)
    return to_real(force, n_harmonics), stiff, starts, states


@njit(cache=True)
def shifted_product_matrix(c, n_harmonics, shift):
    """``real_product_matrix(c) - shift I``."""
    T = real_product_matrix(c, n_harmonics)
    for i in range(T.shape[0]):
        T[i, i] -= shift
    return T


@njit(cache=True)
def diag_times(g, T, out):
    """``out = G T`` for the harmonic-diagonal complex multiplier ``g`` (real basis)."""
    H = T.shape[0]
    g0 = g[0].real
    for b in range(H):
        out[0, b] = g0 * T[0, b]
    for h in range(1, (H - 1) // 2 + 1):
        gr = g[h].real
        gi = g[h].imag
        a = 2 * h - 1
        for b in range(H):
            ta = T[a, b]
            tb = T[a + 1, b]
            out[a, b] = gr * ta + gi * tb
            out[a + 1, b] = -gi * ta + gr * tb


@njit(cache=True)
def extremes(c, x):
    """Min and max of the signal ``c`` (samples ``x`` on a uniform grid): the grid's
    extreme samples polished by 8 clipped Newton steps on ``x' = 0``."""
    n_grid = x.size
    i_min = 0
    i_max = 0
    for i in range(1, n_grid):
        if x[i] < x[i_min]:
            i_min = i
        if x[i] > x[i_max]:
            i_max = i
    lim = np.pi / n_grid
    res = np.empty(2)
    for which in range(2):
        t = TWO_PI * (i_min if which == 0 else i_max) / n_grid
        for _ in range(8):
            d1, d2 = _slope_curvature(c, t)
            step = d1 / d2 if d2 != 0.0 else 0.0
            step = min(max(step, -lim), lim)
            t = t - step
        res[which] = _value(c, t)
    return min(res[0], x[i_min]), max(res[1], x[i_max])


@njit(cache=True)
def assemble_dense(K, C, M, nu, n_harmonics, loadws, Ts):
    """Dense ``K_m = K (x) I + nu C (x) D + nu^2 M (x) D^2 + sum_e (load w^T)_e (x) T_e``."""
    n = K.shape[0]
    N = n_harmonics
    H = 2 * N + 1
    J = np.zeros((n * H, n * H))
    nu2 = nu * nu
    for i in range(n):
        for j in range(n):
            r0 = i * H
            c0 = j * H
            for e in range(loadws.shape[0]):
                w = loadws[e, i, j]
                if w != 0.0:
                    for a in range(H):
                        for b in range(H):
                            J[r0 + a, c0 + b] += w * Ts[e, a, b]
            k = K[i, j]
            cij = C[i, j]
            mij = M[i, j]
            J[r0, c0] += k
            for h in range(1, N + 1):
                a = 2 * h - 1
                b = 2 * h
                diag = k + nu2 * (mij * (-(h * h)))
                J[r0 + a, c0 + a] += diag
                J[r0 + b, c0 + b] += diag
                J[r0 + a, c0 + b] += nu * (cij * h)
                J[r0 + b, c0 + a] += nu * (cij * (-h))
    return J


@njit(cache=True)
def linear_apply(K, C, M, nu, X):
    """``L(nu) X`` and ``dL/dnu X`` for coefficients ``X`` (``n_dof x (2N+1)``):
    ``K X + nu C X' + nu^2 M X''`` and ``C X' + 2 nu M X''`` (``'`` = ``d/dt``)."""
    n, H = X.shape
    Xd = np.zeros((n, H))
    Xdd = np.zeros((n, H))
    for j in range(n):
        for h in range(1, (H - 1) // 2 + 1):
            a = X[j, 2 * h - 1]
            b = X[j, 2 * h]
            Xd[j, 2 * h - 1] = h * b
            Xd[j, 2 * h] = -h * a
            Xdd[j, 2 * h - 1] = -(h * h) * a
            Xdd[j, 2 * h] = -(h * h) * b
    LX = np.empty((n, H))
    dLX = np.empty((n, H))
    nu2 = nu * nu
    for i in range(n):
        for c in range(H):
            sk = 0.0
            sc = 0.0
            sm = 0.0
            for j in range(n):
                sk += K[i, j] * X[j, c]
                sc += C[i, j] * Xd[j, c]
                sm += M[i, j] * Xdd[j, c]
            LX[i, c] = sk + nu * sc + nu2 * sm
            dLX[i, c] = sc + 2.0 * nu * sm
    return LX, dLX


@njit(cache=True)
def element_u(X, coordinate, neg_offset):
    """Real coefficients of ``u = w . x - E``: ``neg_offset`` holds ``-E`` (at least as long
    as a row of ``X``)."""
    n, H = X.shape
    u = neg_offset.copy()
    for c in range(H):
        s = 0.0
        for j in range(n):
            s += coordinate[j] * X[j, c]
        u[c] += s
    return u


@njit(cache=True)
def u_spectrum(u_real, n_grid):
    """``irfft`` input sampling the signal with real coefficients ``u_real``."""
    return spectrum(to_complex(u_real), n_grid)


@njit(cache=True)
def bordered_solve(JA, col, row, corner, rhs):
    """Solve ``[[JA, col], [row, corner]] y = rhs`` by LU (raises on exact singularity)."""
    n = JA.shape[0]
    Z = np.empty((n + 1, n + 1))
    Z[:n, :n] = JA
    Z[:n, n] = col
    Z[n, :n] = row
    Z[n, n] = corner
    return np.linalg.solve(Z, rhs)


@njit(cache=True)
def element_u_spectrum(X, coordinate, neg_offset, n_grid):
    """:func:`element_u` and its :func:`u_spectrum` in one call."""
    u = element_u(X, coordinate, neg_offset)
    return u, spectrum(to_complex(u), n_grid)


@njit(cache=True)
def dense_single(X, u, d, kc, half_gap, load, loadw, K, C, M, nu, subharmonic, P, dP):
    """Residual, dense Jacobian and ``dR/dW`` of a system with one dead-zone element
    (the common case, fused): ``R = L X + load F_nl - P``, ``K_m``, ``dL/dW X - dP/dW``;
    with the element's segments."""
    N = (X.shape[1] - 1) // 2
    fr, stiff, starts, states = dead_zone_real(u, kc, d, half_gap, N)
    T = real_product_matrix(stiff, N)
    LX, dLX = linear_apply(K, C, M, nu, X)
    n, H = X.shape
    R = np.empty(n * H)
    JW = np.empty(n * H)
    for i in range(n):
        for c in range(H):
            R[i * H + c] = (LX[i, c] + load[i] * fr[c]) - P[i * H + c]
            JW[i * H + c] = dLX[i, c] / subharmonic - dP[i * H + c]
    Ts = np.empty((1, H, H))
    Ts[0] = T
    lw = np.empty((1, n, n))
    lw[0] = loadw
    JA = assemble_dense(K, C, M, nu, N, lw, Ts)
    return R, JA, JW, starts, states


@njit(cache=True)
def sample_real(real, B):
    """Samples of the real coefficients ``real`` (``[a0, a1, b1, ...]``) on the grid of
    ``B`` (:func:`geardyn.harmonic.exact.grid_basis`, one row per coefficient):
    ``real @ B``, the grid :func:`spectrum` and an ``irfft`` give."""
    G = B.shape[1]
    d = np.zeros(G)
    for k in range(real.size):
        r = real[k]
        if r != 0.0:
            for j in range(G):
                d[j] += r * B[k, j]
    return d


@njit(cache=True)
def evaluate_single(X, coordinate, neg_offset, B, kc, half_gap, load, loadw, K, C, M, nu,
                    subharmonic, P, dP):
    """:func:`element_u`, its samples on the root grid (:func:`sample_real`) and
    :func:`dense_single` in one call: residual, dense Jacobian, ``dR/dW`` and the segments
    of a system with one dead-zone element."""
    u = element_u(X, coordinate, neg_offset)
    return dense_single(X, u, sample_real(u, B), kc, half_gap, load, loadw, K, C, M, nu,
                        subharmonic, P, dP)


@njit(cache=True)
def extremes_real(real, B):
    """:func:`extremes` of the real coefficients ``real`` sampled on the grid of ``B``."""
    return extremes(to_complex(real), sample_real(real, B))


@njit(cache=True)
def _propagator(lam, V, Vi, dt, out):
    """``out = Re(V diag(exp(lam dt)) V^-1)``: the exponential of a constant ``A dt``."""
    m = V.shape[0]
    e = np.exp(lam * dt)
    for i in range(m):
        for j in range(m):
            s = 0.0j
            for k in range(m):
                s += (V[i, k] * e[k]) * Vi[k, j]
            out[i, j] = s.real


@njit(cache=True)
def monodromy_single(starts, states, nu, period, min_gap, lam0, V0, Vi0, lam1, V1, Vi1):
    """Monodromy of a system with one dead-zone element and constant stiffness: the
    product over the intervals of :func:`schedule_single` of ``exp(A dtau)``, ``A`` the
    open (``lam0, V0, Vi0``: its eigendecomposition) or the closed (``lam1, ...``) state's
    (:func:`geardyn.stability.floquet.monodromy`, exact method, same steps)."""
    taus, chi = schedule_single(starts, states, nu, period, min_gap)
    m = V0.shape[0]
    F = np.empty((m, m))
    Phi = np.empty((m, m))
    for k in range(taus.size - 1):
        dt = taus[k + 1] - taus[k]
        if chi[k, 0] != 0.0:
            _propagator(lam1, V1, Vi1, dt, F)
        else:
            _propagator(lam0, V0, Vi0, dt, F)
        if k == 0:
            Phi[:, :] = F
            continue
        P = Phi.copy()
        for i in range(m):  # Phi = F @ Phi, by hand: numba's matmul is scipy's BLAS
            for j in range(m):
                s = 0.0
                for q in range(m):
                    s += F[i, q] * P[q, j]
                Phi[i, j] = s
    return Phi


@njit(cache=True)
def schedule_single(starts, states, nu, period, min_gap):
    """Switching instants over ``[0, T]`` and contact indicator per interval of one element
    (:func:`geardyn.stability.floquet.contact_schedule`, same steps)."""
    m = starts.size
    nsw = m if m > 1 else 0
    raw = np.empty(2 + nsw)
    raw[0] = 0.0
    raw[1] = period
    for i in range(nsw):
        raw[2 + i] = (starts[i] % TWO_PI) / nu
    raw = _sort_small(raw)
    taus = np.empty(raw.size)
    k = 0
    for i in range(raw.size):
        t = raw[i]
        if not (t >= 0.0 and t <= period):
            continue
        if k > 0 and not (t - taus[k - 1] > min_gap * period):
            continue
        taus[k] = t
        k += 1
    taus = taus[:k]
    taus[-1] = period
    if taus.size < 2:
        taus = np.array([0.0, period])
    K = taus.size - 1
    chi = np.ones((K, 1))
    for j in range(K):
        ph = (0.5 * (taus[j] + taus[j + 1]) * nu) % TWO_PI
        idx = np.searchsorted(starts, ph, side="right") - 1
        if idx < 0:
            idx = m - 1
        chi[j, 0] = 1.0 if states[idx] != 0 else 0.0
    return taus, chi
