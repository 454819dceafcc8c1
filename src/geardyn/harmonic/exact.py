"""Exact Galerkin integrals of the piecewise-linear dead-zone force.

The relative displacement ``u(t) = w . x(t) - E(t)`` of an element is a trigonometric
polynomial, so the instants where it crosses ``+b`` and ``-b`` can be found to machine
precision (bracketed on a fine grid, then safeguarded Newton). Between them the dead-zone
force ``k(t) g(u)`` is ``k (u - b)``, ``0`` or ``k (u + b)``: a trigonometric polynomial
times the indicator of a union of intervals. The Fourier coefficients of an interval
indicator are closed-form, so the force coefficients of seed Eq. 19 (``R_m2``) and the
Jacobian (``K_n`` term of seed Eq. 14) carry no sampling error: only the truncation of the
response to ``N`` harmonics remains.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from geardyn.harmonic.basis import to_complex, two_sided

TWO_PI = 2.0 * np.pi


@dataclass(frozen=True)
class ContactSegments:
    """Contact state of one element over one basis period.

    ``starts[i]`` begins segment ``i`` (phases, sorted, in ``[starts[0], starts[0] + 2 pi)``),
    which ends at ``starts[i+1]`` (the last one at ``starts[0] + 2 pi``). ``states[i]`` is
    ``+1`` (``u > b``, drive flank), ``0`` (separated) or ``-1`` (``u < -b``, back flank).
    """

    starts: np.ndarray
    states: np.ndarray

    @property
    def ends(self) -> np.ndarray:
        return np.append(self.starts[1:], self.starts[0] + TWO_PI)


def eval_onesided(c: np.ndarray, t: np.ndarray, derivative: int = 0) -> np.ndarray:
    """Real signal with one-sided complex coefficients ``c`` (and derivatives) at phases ``t``."""
    n = np.arange(c.size)
    w = np.where(n == 0, 1.0, 2.0) * (1j * n) ** derivative
    # powers of e^{it} by a running product: one complex exp per phase instead of one per
    # harmonic (the product's round-off grows like n eps, negligible for n < 10^4)
    z = np.exp(1j * np.asarray(t, dtype=float))
    powers = np.empty(np.shape(t) + (c.size,), dtype=complex)
    powers[..., 0] = 1.0
    if c.size > 1:
        powers[..., 1:] = z[..., None]
        np.cumprod(powers[..., 1:], axis=-1, out=powers[..., 1:])
    return np.real(powers @ (c * w))


def crossings(c: np.ndarray, level: float, n_grid: int) -> np.ndarray:
    """Sorted phases in ``[0, 2 pi)`` where the signal ``c`` crosses ``level``.

    Sign changes on an ``n_grid`` grid bracket the roots; each is polished by Newton steps
    kept inside its bracket (bisection when a step leaves it). Tangencies that do not
    change sign are not switching instants of the dead zone and are skipped.
    """
    spec = np.zeros(n_grid // 2 + 1, dtype=complex)
    spec[: c.size] = c * n_grid
    spec[0] -= level * n_grid
    d = np.fft.irfft(spec, n_grid)
    pos = d > 0.0
    idx = np.nonzero(pos != np.roll(pos, -1))[0]
    if idx.size == 0:
        return idx.astype(float)
    h = TWO_PI / n_grid
    lo = idx * h
    hi = lo + h
    flo = d[idx]
    fhi = d[(idx + 1) % n_grid]
    t = lo + h * flo / (flo - fhi)  # linear interpolation start
    # |f| below this is round-off in evaluating the signal: the root is found
    tiny = 64.0 * np.finfo(float).eps * (np.sum(2.0 * np.abs(c)) + abs(level))
    active = np.ones(t.size, dtype=bool)
    for _ in range(60):
        ia = np.nonzero(active)[0]
        ta = t[ia]
        f = eval_onesided(c, ta) - level
        df = eval_onesided(c, ta, 1)
        left = np.sign(f) == np.sign(flo[ia])
        lo[ia] = np.where(left, ta, lo[ia])
        flo[ia] = np.where(left, f, flo[ia])
        hi[ia] = np.where(left, hi[ia], ta)
        with np.errstate(divide="ignore", invalid="ignore"):
            tn = ta - f / df
        bad = ~np.isfinite(tn) | (tn < lo[ia]) | (tn > hi[ia])
        tn = np.where(bad, 0.5 * (lo[ia] + hi[ia]), tn)
        # a root error dt perturbs the force coefficients by O(dt^2) only (g is continuous
        # and vanishes at the switch), so 1e-13 is far below round-off in them
        done = (np.abs(f) <= tiny) | (np.abs(tn - ta) <= 1e-13)
        t[ia] = np.where(np.abs(f) <= tiny, ta, tn)
        active[ia[done]] = False
        if not np.any(active):
            break
    return np.sort(np.mod(t, TWO_PI))


def contact_segments(u: np.ndarray, half_gap: float, n_grid: int) -> ContactSegments:
    """Contact segments of an element whose ``u`` has one-sided coefficients ``u``."""
    if half_gap == 0.0:
        times = crossings(u, 0.0, n_grid)
    else:
        times = np.sort(
            np.concatenate([crossings(u, half_gap, n_grid), crossings(u, -half_gap, n_grid)])
        )
    if times.size == 0:
        starts = np.array([0.0])
        mid = np.array([0.0])
    else:
        starts = times
        ends = np.append(times[1:], times[0] + TWO_PI)
        mid = 0.5 * (starts + ends)
    um = eval_onesided(u, mid)
    states = np.where(um > half_gap, 1, np.where(um < -half_gap, -1, 0)).astype(np.int8)
    if half_gap == 0.0:
        states[:] = np.where(um >= 0.0, 1, -1)
    return ContactSegments(starts=starts, states=states)


def indicator_coefficients(seg: ContactSegments, state: int, kmax: int) -> np.ndarray:
    """One-sided complex Fourier coefficients ``0..kmax`` of the indicator of ``state``."""
    sel = seg.states == state
    out = np.zeros(kmax + 1, dtype=complex)
    if not np.any(sel):
        return out
    ta = seg.starts[sel]
    tb = seg.ends[sel]
    k = np.arange(1, kmax + 1)
    out[0] = np.sum(tb - ta) / TWO_PI
    ea = np.exp(-1j * np.multiply.outer(ta, k))
    eb = np.exp(-1j * np.multiply.outer(tb, k))
    out[1:] = np.sum(ea - eb, axis=0) / (1j * k * TWO_PI)
    return out


def product_onesided(a: np.ndarray, b: np.ndarray, kmax: int) -> np.ndarray:
    """One-sided coefficients ``0..kmax`` of the product of two real signals."""
    from scipy.signal import convolve  # lazy: keeps CLI start-up fast

    na, nb = a.size - 1, b.size - 1
    full = convolve(two_sided(a), two_sided(b))
    centre = na + nb
    out = np.zeros(kmax + 1, dtype=complex)
    m = min(kmax, centre)
    out[: m + 1] = full[centre : centre + m + 1]
    return out


def dead_zone_coefficients(
    u_real: np.ndarray,
    k_real: np.ndarray,
    half_gap: float,
    n_harmonics: int,
    n_grid: int,
) -> tuple[np.ndarray, np.ndarray, ContactSegments]:
    """Exact coefficients of ``k(t) g(u(t))`` and of ``k(t) g'(u(t))``.

    Parameters are real coefficient vectors of ``u`` and ``k``. Returns the one-sided
    complex coefficients ``0..N`` of the force, the two-sided coefficients ``-2N..2N`` of
    ``k g'(u)`` (for :func:`geardyn.harmonic.basis.real_product_matrix`) and the segments.
    """
    N = n_harmonics
    uc = to_complex(u_real)
    kc = to_complex(k_real)
    seg = contact_segments(uc, half_gap, n_grid)
    du, dk = uc.size - 1, kc.size - 1
    kmax = max(N + du + dk, 2 * N + dk)
    chi_p = indicator_coefficients(seg, 1, kmax)
    chi_m = indicator_coefficients(seg, -1, kmax)
    p = product_onesided(kc, uc, du + dk)  # k u
    force = product_onesided(chi_p + chi_m, p, N)
    if half_gap != 0.0:
        force -= half_gap * product_onesided(chi_p - chi_m, kc, N)
    stiff = product_onesided(chi_p + chi_m, kc, 2 * N)
    return force, two_sided(stiff), seg
