"""The kernels of :mod:`geardyn.harmonic._kernels` in NumPy, for problems with few harmonics.

Same functions, same arguments, same results to round-off (sums and products run in
another order). A problem with few harmonics costs microseconds per kernel call either way;
what the compiled version costs on top is the start-up of numba (its import and its
one-time set-up at the first cached call, about 0.6 s), which a short command such as
``geardyn frc`` on a 2-DOF pair would otherwise spend most of its time on. Which of the two
a problem uses is decided by :func:`geardyn.harmonic.kernels.select`.

Where the compiled kernels loop (root polishing, convolutions, matrix filling) these work
on whole arrays: all roots of a signal are polished together, products are
:func:`numpy.convolve` of the two-sided sequences, matrices are filled by index arrays
built once per harmonic count.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

TWO_PI = 2.0 * np.pi
_EPS = float(np.finfo(float).eps)


def to_complex(real):
    """One-sided complex coefficients of a real coefficient vector ``[a0, a1, b1, ...]``."""
    m = (real.size + 1) // 2
    c = np.empty(m, dtype=np.complex128)
    c[0] = real[0]
    c[1:] = 0.5 * real[1:2 * m - 1:2] - 0.5j * real[2:2 * m:2]
    return c


def spectrum(c, n_grid):
    """``irfft`` input whose transform samples the signal ``c`` on an ``n_grid`` grid."""
    spec = np.zeros(n_grid // 2 + 1, dtype=np.complex128)
    spec[: c.size] = c * n_grid
    return spec


@lru_cache(maxsize=64)
def _orders(size):
    """``1j * [1, 2, ..., size - 1]`` (read-only; the exponents of the harmonics)."""
    n1 = 1j * np.arange(1, size)
    n1.setflags(write=False)
    return n1


@lru_cache(maxsize=64)
def _indicator_orders(kmax):
    """``(-1j k, 1j 2 pi k)`` for ``k = 1..kmax`` (read-only)."""
    k = np.arange(1, kmax + 1)
    out = (-1j * k, 1j * TWO_PI * k)
    for x in out:
        x.setflags(write=False)
    return out


def _powers(c, t):
    """``e^{int}`` for ``n = 1..c.size-1`` (rows: phases)."""
    return np.exp(t[:, None] * _orders(c.size))


def _values(c, t):
    """``Re sum_n w_n c_n e^{int}`` (``w_0 = 1``, ``w_n = 2``) at the phases ``t``."""
    if c.size == 1:
        return np.full(t.size, c[0].real)
    return c[0].real + 2.0 * (_powers(c, t) @ c[1:]).real


def _value_slope(c, t):
    """The signal and its first derivative at the phase ``t`` (a float)."""
    if c.size == 1:
        return c[0].real, 0.0
    n1 = _orders(c.size)
    p = np.exp(t * n1) * c[1:]
    return c[0].real + 2.0 * float(p.sum().real), 2.0 * float((n1 * p).sum().real)


def _brackets(d, levels):
    """Grid cells ``[i, i+1]`` (cyclic) where the samples ``d`` cross a level: the cell
    indices, the level of each and the offsets ``d - level`` at both ends."""
    n_grid = d.size
    lev = np.array(levels, dtype=float)
    # d - level > 0 exactly when d > level (IEEE subtraction keeps the sign), and the
    # offsets are the same subtractions, taken at the bracketing samples only
    above = np.empty((lev.size, n_grid + 1), dtype=bool)
    np.greater(d, lev[:, None], out=above[:, :n_grid])
    above[:, n_grid] = above[:, 0]
    which, i = np.nonzero(above[:, :-1] != above[:, 1:])
    j = i + 1
    j[j == n_grid] = 0
    level = lev[which]
    return i, level, d[i] - level, d[j] - level


def _crossings(c, d, levels):
    """Phases in ``[0, 2 pi)`` where ``c`` (sampled as ``d``) crosses any of ``levels``
    (unsorted): the roots of the compiled ``crossings``, all brackets at once.

    Newton from the linear interpolant on all brackets together until every step is below
    ``1e-13`` or every residual at round-off (the compiled kernel's tests, applied to the
    whole set). A root that does not end converged in its grid cell (Newton wandered off)
    is found again by the compiled kernel's safeguarded iteration (:func:`_safeguarded`)."""
    i, level, flo, fhi = _brackets(d, levels)
    if i.size == 0:
        return np.empty(0)
    h = TWO_PI / d.size
    tiny = 64.0 * _EPS * (np.abs(level) + 2.0 * np.abs(c).sum())
    lo = i * h
    t = lo + h * flo / (flo - fhi)
    if c.size > 1:
        n1 = _orders(c.size)
        W = np.empty((c.size - 1, 2), dtype=np.complex128)  # value and slope, doubled
        W[:, 0] = 2.0 * c[1:]
        W[:, 1] = n1 * W[:, 0]
        base = c[0].real - level
        converged = np.zeros(i.size, dtype=bool)
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            for _ in range(60):
                V = (np.exp(t[:, None] * n1) @ W).real
                f = base + V[:, 0]
                step = f / V[:, 1]
                t = t - step
                converged = (np.abs(step) <= 1e-13) | (np.abs(f) <= tiny)
                if converged.all():
                    break
        bad = ~(converged & (t >= lo) & (t <= lo + h))
    else:
        bad = np.ones(i.size, dtype=bool)  # a constant crosses nothing (no bracket either)
    if bad.any():
        for k in np.flatnonzero(bad):
            t[k] = _safeguarded(c, level[k], lo[k], flo[k], fhi[k], h, tiny[k])
    return np.mod(t, TWO_PI)


def _safeguarded(c, level, lo, flo, fhi, h, tiny):
    """One root in ``[lo, lo + h]`` by Newton steps kept in the shrinking bracket
    (bisection when a step leaves it): the compiled kernel's iteration."""
    hi = lo + h
    t = lo + h * flo / (flo - fhi)
    for _ in range(60):
        f, df = _value_slope(c, t)
        f -= level
        if np.sign(f) == np.sign(flo):
            lo, flo = t, f
        else:
            hi = t
        tn = t - f / df if df != 0.0 else np.nan
        if not np.isfinite(tn) or tn < lo or tn > hi:
            tn = 0.5 * (lo + hi)
        small = abs(f) <= tiny
        done = small or abs(tn - t) <= 1e-13
        if not small:
            t = tn
        if done:
            break
    return t


def crossings(c, d, level):
    """Sorted phases in ``[0, 2 pi)`` where ``c`` (sampled as ``d``) crosses ``level``."""
    return np.sort(_crossings(c, d, (level,)))


def contact_segments(c, d, half_gap):
    """Segment starts and contact states (``+1``, ``0``, ``-1``) of the signal ``c``."""
    levels = (0.0,) if half_gap == 0.0 else (half_gap, -half_gap)
    times = np.sort(_crossings(c, d, levels))
    if times.size == 0:
        starts = np.zeros(1)
        mids = np.zeros(1)
    else:
        starts = times
        mids = np.empty(times.size)
        mids[:-1] = 0.5 * (times[:-1] + times[1:])
        mids[-1] = 0.5 * (times[-1] + times[0] + TWO_PI)
    um = _values(c, mids)
    if half_gap == 0.0:
        states = np.where(um >= 0.0, 1, -1).astype(np.int8)
    else:
        states = (um > half_gap).astype(np.int8) - (um < -half_gap).astype(np.int8)
    return starts, states


def _indicator_sums(starts, states, wanted, kmax):
    """Coefficients ``0..kmax`` of the indicators of the segments in each state of
    ``wanted`` (rows): ``(e^{-ik ta} - e^{-ik tb}) / (2 pi i k)`` summed over the segments."""
    m = starts.size
    bounds = np.empty(m + 1)  # segment i runs from bounds[i] to bounds[i+1]
    bounds[:m] = starts
    bounds[m] = starts[0] + TWO_PI
    sel = (states[None, :] == np.array(wanted)[:, None]).astype(float)
    weights = np.zeros((len(wanted), m + 1))
    weights[:, :m] = sel
    weights[:, 1:] -= sel
    mik, denom = _indicator_orders(kmax)
    out = np.empty((len(wanted), kmax + 1), dtype=np.complex128)
    out[:, 1:] = (weights @ np.exp(bounds[:, None] * mik)) / denom
    out[:, 0] = sel @ (bounds[1:] - bounds[:-1]) / TWO_PI
    return out


def indicator_coefficients(starts, states, state, kmax):
    """One-sided coefficients ``0..kmax`` of the indicator of the segments in ``state``."""
    return _indicator_sums(starts, states, (state,), kmax)[0]


def _two_sided(a):
    """Coefficients ``-n..n`` of a real signal with one-sided coefficients ``0..n``."""
    return np.concatenate((a[:0:-1].conj(), a))


def product(a, b, kmax):
    """One-sided coefficients ``0..kmax`` of the product of two real signals (exact)."""
    na = a.size - 1
    nb = b.size - 1
    out = np.zeros(kmax + 1, dtype=np.complex128)
    top = min(kmax, na + nb)
    full = np.convolve(_two_sided(a), _two_sided(b))  # indices -(na+nb)..(na+nb)
    out[: top + 1] = full[na + nb: na + nb + top + 1]
    return out


@lru_cache(maxsize=16)
def _product_gathers(n_harmonics):
    """``(I1, A1, I2, A2)`` with ``T = A1 v[I1] + A2 v[I2]`` for
    ``v = [Re c_0..c_2N, Im c_0..c_2N]``: the block formulas of the compiled
    :func:`real_product_matrix` as two gathers (read-only)."""
    N = n_harmonics
    H = 2 * N + 1
    L = 2 * N + 1  # offset of the imaginary parts in v
    I1 = np.zeros((H, H), dtype=np.intp)
    I2 = np.zeros((H, H), dtype=np.intp)
    A1 = np.zeros((H, H))
    A2 = np.zeros((H, H))
    A1[0, 0] = 1.0
    h = np.arange(1, N + 1)
    I1[0, 2 * h - 1], A1[0, 2 * h - 1] = h, 1.0
    I1[0, 2 * h], A1[0, 2 * h] = L + h, -1.0
    I1[2 * h - 1, 0], A1[2 * h - 1, 0] = h, 2.0
    I1[2 * h, 0], A1[2 * h, 0] = L + h, -2.0
    m = h[:, None]
    n = h[None, :]
    d = np.abs(m - n)
    sg = np.where(m - n < 0, -1.0, 1.0)  # Im c_{-j} = -Im c_j
    p = m + n
    rows_c, rows_s = 2 * m - 1, 2 * m
    cols_c, cols_s = 2 * n - 1, 2 * n
    I1[rows_c, cols_c], A1[rows_c, cols_c] = d, 1.0
    I2[rows_c, cols_c], A2[rows_c, cols_c] = p, 1.0
    I1[rows_c, cols_s], A1[rows_c, cols_s] = L + d, sg
    I2[rows_c, cols_s], A2[rows_c, cols_s] = L + p, -1.0
    I1[rows_s, cols_c], A1[rows_s, cols_c] = L + d, -sg
    I2[rows_s, cols_c], A2[rows_s, cols_c] = L + p, -1.0
    I1[rows_s, cols_s], A1[rows_s, cols_s] = d, 1.0
    I2[rows_s, cols_s], A2[rows_s, cols_s] = p, -1.0
    out = (I1, A1, I2, A2)
    for x in out:
        x.setflags(write=False)
    return out


def real_product_matrix(c, n_harmonics):
    """Real-basis matrix of multiplication by ``c(t)`` (one-sided ``c_0..c_2N``); the block
    formulas of the compiled kernel."""
    I1, A1, I2, A2 = _product_gathers(n_harmonics)
    head = c[: 2 * n_harmonics + 1]
    v = np.concatenate((head.real, head.imag))
    return A1 * v[I1] + A2 * v[I2]


def to_real(c, n_harmonics):
    """Real ``[a0, a1, b1, ...]`` (``N`` harmonics) from one-sided ``c_0..``."""
    out = np.zeros(2 * n_harmonics + 1)
    out[0] = c[0].real
    top = min(c.size - 1, n_harmonics)
    out[1: 2 * top: 2] = 2.0 * c[1: top + 1].real
    out[2: 2 * top + 1: 2] = -2.0 * c[1: top + 1].imag
    return out


def indicators(uc, d, half_gap, kmax):
    """Contact segments of ``u`` (sampled as ``d``) and the coefficients ``0..kmax`` of the
    indicators of the drive-flank (``+1``) and back-flank (``-1``) segments."""
    starts, states = contact_segments(uc, d, half_gap)
    chi = _indicator_sums(starts, states, (1, -1), kmax)
    return starts, states, chi[0], chi[1]


def dead_zone(uc, kc, d, half_gap, n_harmonics):
    """Exact coefficients of ``k g(u)`` (one-sided ``0..N``) and of ``k g'(u)``
    (one-sided ``0..2N``) with the contact segments; ``d`` samples ``u`` on the root grid."""
    N = n_harmonics
    du = uc.size - 1
    dk = kc.size - 1
    kmax = max(N + du + dk, 2 * N + dk)
    starts, states, chi_p, chi_m = indicators(uc, d, half_gap, kmax)
    chi = chi_p + chi_m
    if dk == 0:  # constant stiffness: its products are scalings
        k0 = kc[0]
        force = product(chi, k0 * uc, N)
        if half_gap != 0.0:
            force -= half_gap * (k0 * (chi_p - chi_m)[: N + 1])
        return force, k0 * chi[: 2 * N + 1], starts, states
    p = product(kc, uc, du + dk)  # k u
    force = product(chi, p, N)
    if half_gap != 0.0:
        force -= half_gap * product(chi_p - chi_m, kc, N)
    stiff = product(chi, kc, 2 * N)
    return force, stiff, starts, states


def dead_zone_real(u_real, kc, d, half_gap, n_harmonics):
    """:func:`dead_zone` with the force in the real basis."""
    force, stiff, starts, states = dead_zone(to_complex(u_real), kc, d, half_gap, n_harmonics)
    return to_real(force, n_harmonics), stiff, starts, states


def shifted_product_matrix(c, n_harmonics, shift):
    """``real_product_matrix(c) - shift I``."""
    T = real_product_matrix(c, n_harmonics)
    T[np.diag_indices_from(T)] -= shift
    return T


def diag_times(g, T, out):
    """``out = G T`` for the harmonic-diagonal complex multiplier ``g`` (real basis)."""
    H = T.shape[0]
    nh = (H - 1) // 2
    out[0] = g[0].real * T[0]
    gr = g[1: nh + 1].real[:, None]
    gi = g[1: nh + 1].imag[:, None]
    ta = T[1::2]
    tb = T[2::2]
    out[1::2] = gr * ta + gi * tb
    out[2::2] = -gi * ta + gr * tb


def extremes(c, x):
    """Min and max of the signal ``c`` (samples ``x`` on a uniform grid): the grid's
    extreme samples polished by up to 8 clipped Newton steps on ``x' = 0`` (stopped once
    the steps are below ``1e-14``: the value is stationary there, later steps move it by
    round-off only)."""
    n_grid = x.size
    i_min = int(np.argmin(x))
    i_max = int(np.argmax(x))
    t = TWO_PI * np.array([i_min, i_max], dtype=float) / n_grid
    if c.size > 1:
        lim = np.pi / n_grid
        n1 = _orders(c.size)
        W = np.empty((c.size - 1, 2), dtype=np.complex128)
        W[:, 0] = n1 * c[1:]
        W[:, 1] = n1 * W[:, 0]
        for _ in range(8):
            V = (np.exp(t[:, None] * n1) @ W).real
            d2 = V[:, 1]
            # np.clip's bounds, without its wrapper (NaN propagates the same)
            step = np.minimum(np.maximum(V[:, 0] / np.where(d2 != 0.0, d2, np.inf), -lim),
                              lim)
            t = t - step
            if np.abs(step).max() <= 1e-14:
                break
    res = _values(c, t)
    return min(res[0], x[i_min]), max(res[1], x[i_max])


@lru_cache(maxsize=16)
def _linear_pattern(n_dof, n_harmonics):
    """Flat indices into the ``(n H)^2`` Jacobian of the entries the linear part fills in
    each DOF block ``(i, j)``: the diagonal (``a = b``) and the ``cos h``/``sin h`` pairs
    (``(2h-1, 2h)`` and ``(2h, 2h-1)``), with ``-h^2`` per diagonal entry and ``h`` per
    pair (read-only)."""
    H = 2 * n_harmonics + 1
    h = np.arange(1, n_harmonics + 1)
    blk_r = (np.arange(n_dof) * H)[:, None, None]
    blk_c = (np.arange(n_dof) * H)[None, :, None]
    a = np.arange(H)[None, None, :]
    diag = ((blk_r + a) * (n_dof * H) + blk_c + a).reshape(n_dof, n_dof, H)
    cs = ((blk_r + 2 * h - 1) * (n_dof * H) + blk_c + 2 * h).reshape(n_dof, n_dof, -1)
    sc = ((blk_r + 2 * h) * (n_dof * H) + blk_c + 2 * h - 1).reshape(n_dof, n_dof, -1)
    hh = np.zeros(H)
    hh[1::2] = -(h * h)
    hh[2::2] = -(h * h)
    out = (diag, cs, sc, hh, h.astype(float))
    for x in out:
        x.setflags(write=False)
    return out


def assemble_dense(K, C, M, nu, n_harmonics, loadws, Ts):
    """Dense ``K_m = K (x) I + nu C (x) D + nu^2 M (x) D^2 + sum_e (load w^T)_e (x) T_e``."""
    n = K.shape[0]
    H = 2 * n_harmonics + 1
    if loadws.shape[0] == 1:
        J = (loadws[0][:, None, :, None] * Ts[0][None, :, None, :]).reshape(n * H, n * H)
    elif loadws.shape[0]:
        J = np.einsum("eij,eab->iajb", loadws, Ts).reshape(n * H, n * H)
    else:
        J = np.zeros((n * H, n * H))
    diag, cs, sc, hh, h = _linear_pattern(n, n_harmonics)
    flat = J.reshape(-1)
    flat[diag] += K[:, :, None] + (nu * nu) * M[:, :, None] * hh
    nuc = (nu * C)[:, :, None] * h
    flat[cs] += nuc
    flat[sc] -= nuc
    return J


@lru_cache(maxsize=16)
def _derivative_maps(size):
    """``(perm, scale, square)`` with ``X' = X[:, perm] * scale`` and ``X'' = X * square``
    in the real basis of ``size = 2N + 1`` coefficients (read-only)."""
    h = np.arange(1, (size - 1) // 2 + 1)
    perm = np.zeros(size, dtype=np.intp)
    perm[1::2] = 2 * h
    perm[2::2] = 2 * h - 1
    scale = np.zeros(size)
    scale[1::2] = h
    scale[2::2] = -h
    square = np.zeros(size)
    square[1::2] = -(h * h)
    square[2::2] = -(h * h)
    for a in (perm, scale, square):
        a.setflags(write=False)
    return perm, scale, square


def linear_apply(K, C, M, nu, X):
    """``L(nu) X`` and ``dL/dnu X`` for coefficients ``X`` (``n_dof x (2N+1)``):
    ``K X + nu C X' + nu^2 M X''`` and ``C X' + 2 nu M X''`` (``'`` = ``d/dt``)."""
    perm, scale, square = _derivative_maps(X.shape[1])
    CXd = C @ (X[:, perm] * scale)
    MXdd = M @ (X * square)
    return K @ X + nu * CXd + (nu * nu) * MXdd, CXd + 2.0 * nu * MXdd


def element_u(X, coordinate, neg_offset):
    """Real coefficients of ``u = w . x - E``: ``neg_offset`` holds ``-E`` (at least as long
    as a row of ``X``)."""
    u = neg_offset.copy()
    u[: X.shape[1]] += coordinate @ X
    return u


def u_spectrum(u_real, n_grid):
    """``irfft`` input sampling the signal with real coefficients ``u_real``."""
    return spectrum(to_complex(u_real), n_grid)


def bordered_matrix(JA, col, row, corner):
    """``[[JA, col], [row, corner]]``."""
    n = JA.shape[0]
    Z = np.empty((n + 1, n + 1))
    Z[:n, :n] = JA
    Z[:n, n] = col
    Z[n, :n] = row
    Z[n, n] = corner
    return Z


def bordered_solve(JA, col, row, corner, rhs):
    """Solve ``[[JA, col], [row, corner]] y = rhs`` by LU (raises on exact singularity)."""
    return np.linalg.solve(bordered_matrix(JA, col, row, corner), rhs)


def element_u_spectrum(X, coordinate, neg_offset, n_grid):
    """:func:`element_u` and its :func:`u_spectrum` in one call."""
    u = element_u(X, coordinate, neg_offset)
    return u, spectrum(to_complex(u), n_grid)


def dense_single(X, u, d, kc, half_gap, load, loadw, K, C, M, nu, subharmonic, P, dP):
    """Residual, dense Jacobian and ``dR/dW`` of a system with one dead-zone element:
    ``R = L X + load F_nl - P``, ``K_m``, ``dL/dW X - dP/dW``; with the element's segments."""
    N = (X.shape[1] - 1) // 2
    fr, stiff, starts, states = dead_zone_real(u, kc, d, half_gap, N)
    T = real_product_matrix(stiff, N)
    LX, dLX = linear_apply(K, C, M, nu, X)
    R = (LX + np.outer(load, fr)).ravel() - P
    JW = (dLX / subharmonic).ravel() - dP
    JA = assemble_dense(K, C, M, nu, N, loadw[None], T[None])
    return R, JA, JW, starts, states


def schedule_single(starts, states, nu, period, min_gap):
    """Switching instants over ``[0, T]`` and contact indicator per interval of one element
    (:func:`geardyn.stability.floquet.contact_schedule`, same steps)."""
    m = starts.size
    switches = np.mod(starts, TWO_PI) / nu if m > 1 else np.empty(0)
    raw = np.sort(np.concatenate(([0.0, period], switches)))
    kept: list[float] = []
    for t in raw:
        if not (0.0 <= t <= period):
            continue
        if kept and not (t - kept[-1] > min_gap * period):
            continue
        kept.append(float(t))
    taus = np.array(kept)
    taus[-1] = period
    if taus.size < 2:
        taus = np.array([0.0, period])
    ph = np.mod(0.5 * (taus[:-1] + taus[1:]) * nu, TWO_PI)
    idx = np.searchsorted(starts, ph, side="right") - 1
    idx = np.where(idx < 0, m - 1, idx)
    chi = np.where(states[idx] != 0, 1.0, 0.0)[:, None]
    return taus, chi


def sample_real(real, B):
    """Samples of the real coefficients ``real`` (``[a0, a1, b1, ...]``) on the grid of
    ``B`` (:func:`geardyn.harmonic.exact.grid_basis`, one row per coefficient)."""
    return real @ B


def evaluate_single(X, coordinate, neg_offset, B, kc, half_gap, load, loadw, K, C, M, nu,
                    subharmonic, P, dP):
    """:func:`element_u`, its samples on the root grid and :func:`dense_single` in one
    call."""
    u = element_u(X, coordinate, neg_offset)
    return dense_single(X, u, sample_real(u, B), kc, half_gap, load, loadw, K, C, M, nu,
                        subharmonic, P, dP)


def extremes_real(real, B):
    """:func:`extremes` of the real coefficients ``real`` sampled on the grid of ``B``."""
    return extremes(to_complex(real), sample_real(real, B))


def monodromy_single(starts, states, nu, period, min_gap, lam0, V0, Vi0, lam1, V1, Vi1):
    """Monodromy of a system with one dead-zone element and constant stiffness (see the
    compiled kernel): the chained ``exp(A dtau)`` over :func:`schedule_single`'s intervals."""
    taus, chi = schedule_single(starts, states, nu, period, min_gap)
    closed = chi[:, 0] != 0.0
    dt = np.diff(taus)
    lam = np.where(closed[:, None], lam1[None], lam0[None])
    V = np.where(closed[:, None, None], V1[None], V0[None])
    Vi = np.where(closed[:, None, None], Vi1[None], Vi0[None])
    factors = np.real((V * np.exp(dt[:, None] * lam)[:, None, :]) @ Vi)
    out = factors[0]
    for f in factors[1:]:
        out = f @ out
    return out
