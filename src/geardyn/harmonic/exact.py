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
from functools import lru_cache
from types import ModuleType

import numpy as np

from geardyn.harmonic import kernels
from geardyn.harmonic.basis import to_complex, two_sided

TWO_PI = 2.0 * np.pi


def root_grid(degree: int) -> int:
    """Samples per period of the grid that brackets the switching instants of a signal of
    the given trigonometric ``degree``: the power of two >= max(256, 16 degree), several
    points per zero of the highest harmonic (the one rule every caller uses)."""
    return int(2 ** int(np.ceil(np.log2(max(256, 16 * int(degree))))))


#: most entries of a :func:`grid_basis` matrix worth its product: beyond (about 31 harmonics)
#: sampling by FFT is cheaper (a 2-DOF pair, AMD EPYC: 5.9 against 10.8 us at 30 harmonics,
#: 20 against 13 us at 45)
SAMPLE_MATRIX_MAX = 1 << 16


def sampling_matrix(size: int, n_grid: int) -> np.ndarray | None:
    """:func:`grid_basis` where sampling by its product is cheaper than an FFT
    (:data:`SAMPLE_MATRIX_MAX`), else ``None`` (sample by ``irfft``)."""
    return grid_basis(size, n_grid) if size * n_grid <= SAMPLE_MATRIX_MAX else None


@lru_cache(maxsize=32)
def grid_basis(size: int, n_grid: int) -> np.ndarray:
    """``B`` with ``real @ B`` the samples at ``t_j = 2 pi j / n_grid`` of real coefficients
    ``[a0, a1, b1, a2, b2, ...]`` (``size`` of them): rows ``1, cos t, sin t, cos 2t, ...``
    (the angles reduced exactly, ``n j mod n_grid``). Shared by its callers: read it only."""
    j = np.arange(n_grid)
    B = np.empty((size, n_grid))
    B[0] = 1.0
    for k in range(1, size):
        n = (k + 1) // 2
        ang = TWO_PI * ((n * j) % n_grid) / n_grid
        B[k] = np.cos(ang) if k % 2 else np.sin(ang)
    return B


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


def _grid(c: np.ndarray, n_grid: int) -> np.ndarray:
    """Samples of the signal ``c`` (one-sided complex) at ``t_j = 2 pi j / n_grid``."""
    from geardyn.harmonic import _kernels_np as kn

    return np.fft.irfft(kn.spectrum(np.array(c, dtype=complex), n_grid), n_grid)


def crossings(c: np.ndarray, level: float, n_grid: int) -> np.ndarray:
    """Sorted phases in ``[0, 2 pi)`` where the signal ``c`` crosses ``level``.

    Sign changes on an ``n_grid`` grid bracket the roots; each is polished by Newton steps
    kept inside its bracket (bisection when a step leaves it). Tangencies that do not
    change sign are not switching instants of the dead zone and are skipped. (A root error
    ``dt`` perturbs the force coefficients by ``O(dt^2)`` only: ``g`` is continuous and
    vanishes at the switch.) Kernel: :func:`geardyn.harmonic._kernels.crossings`.
    """
    c = np.array(c, dtype=complex)
    return kernels.select(c.size - 1).crossings(c, _grid(c, n_grid), float(level))


def contact_segments(u: np.ndarray, half_gap: float, n_grid: int) -> ContactSegments:
    """Contact segments of an element whose ``u`` has one-sided coefficients ``u``."""
    u = np.array(u, dtype=complex)
    kn = kernels.select(u.size - 1)
    starts, states = kn.contact_segments(u, _grid(u, n_grid), float(half_gap))
    return ContactSegments(starts=starts, states=states)


def indicator_coefficients(seg: ContactSegments, state: int, kmax: int) -> np.ndarray:
    """One-sided complex Fourier coefficients ``0..kmax`` of the indicator of ``state``:
    ``(1/2pi) int_{ta}^{tb} e^{-ikt} dt = (e^{-ik ta} - e^{-ik tb}) / (2 pi i k)`` summed
    over the segments."""
    kn = kernels.select(int(kmax) // 2)
    return kn.indicator_coefficients(np.array(seg.starts, dtype=float),
                                     np.array(seg.states, dtype=np.int8),
                                     int(state), int(kmax))


def product_onesided(a: np.ndarray, b: np.ndarray, kmax: int) -> np.ndarray:
    """One-sided coefficients ``0..kmax`` of the product of two real signals (the exact
    convolution of their two-sided coefficient sequences, only the outputs needed)."""
    kn = kernels.select(int(kmax) // 2)
    return kn.product(np.array(a, dtype=complex), np.array(b, dtype=complex), int(kmax))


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
    uc = np.array(to_complex(u_real))
    kc = np.array(to_complex(k_real))
    kn = kernels.select(int(n_harmonics))
    force, stiff, starts, states = kn.dead_zone(uc, kc, _grid(uc, n_grid), float(half_gap),
                                                int(n_harmonics))
    return force, two_sided(stiff), ContactSegments(starts=starts, states=states)


#: above this many complex multiply-adds a product of coefficient sequences is done by FFT
#: (``O(H log H)``) rather than by the direct convolution
FFT_PRODUCT_WORK = 1 << 14


def fft_product(a: np.ndarray, b: np.ndarray, kmax: int) -> np.ndarray:
    """:func:`product_onesided` by FFT: both signals sampled on a grid fine enough that the
    coefficients ``0..kmax`` of the sampled product are not aliased."""
    na, nb = a.size - 1, b.size - 1
    top = min(kmax, na + nb)
    # only a_m with |m| <= top + nb (and b_m with |m| <= top + na) reach outputs 0..top
    a = a[: min(na, top + nb) + 1]
    b = b[: min(nb, top + na) + 1]
    na, nb = a.size - 1, b.size - 1
    M = 1 << int(np.ceil(np.log2(max(na + nb + top, 2 * max(na, nb)) + 2)))
    sa = np.zeros(M // 2 + 1, dtype=complex)
    sb = np.zeros(M // 2 + 1, dtype=complex)
    sa[: na + 1] = a * M
    sb[: nb + 1] = b * M
    prod = np.fft.irfft(sa, M) * np.fft.irfft(sb, M)
    out = np.zeros(kmax + 1, dtype=complex)
    out[: top + 1] = np.fft.rfft(prod)[: top + 1] / M
    return out


def element_terms(
    u_real: np.ndarray, kc: np.ndarray, half_gap: float, n_harmonics: int, n_grid: int,
    *, backend: ModuleType | None = None,
) -> tuple[np.ndarray, np.ndarray, ContactSegments]:
    """Real force coefficients (``N`` harmonics) of ``k g(u)``, one-sided coefficients
    ``0..2N`` of ``k g'(u)`` and the segments, for the HB residual and Jacobian.

    ``u_real`` are the real coefficients of ``u`` (float64, writable), ``kc`` the one-sided
    complex ones of ``k``. Few harmonics: one kernel call (direct convolutions); many:
    the products by FFT, so the force costs ``O(H log H)`` beyond the indicator terms.
    ``backend``: the kernel module (default :func:`geardyn.harmonic.kernels.select`).
    """
    kn = backend if backend is not None else kernels.select(n_harmonics)
    N = n_harmonics
    d = np.fft.irfft(kn.u_spectrum(u_real, n_grid), n_grid)
    du = (u_real.size - 1) // 2
    dk = kc.size - 1
    if (N + 1) * (2 * (du + dk) + 1) <= FFT_PRODUCT_WORK:
        fr, stiff, starts, states = kn.dead_zone_real(u_real, kc, d, half_gap, N)
        return fr, stiff, ContactSegments(starts, states)
    uc = kn.to_complex(u_real)
    kmax = max(N + du + dk, 2 * N + dk)
    starts, states, chi_p, chi_m = kn.indicators(uc, d, half_gap, kmax)
    chi = chi_p + chi_m
    if dk == 0:  # constant stiffness: the products with k are scalings
        k0 = kc[0]
        force = fft_product(chi, k0 * uc, N)
        if half_gap != 0.0:
            force -= half_gap * (k0 * (chi_p - chi_m)[: N + 1])
        stiff = k0 * chi[: 2 * N + 1]
    else:
        force = fft_product(chi, fft_product(kc, uc, du + dk), N)
        if half_gap != 0.0:
            force -= half_gap * fft_product(chi_p - chi_m, kc, N)
        stiff = fft_product(chi, kc, 2 * N)
    return kn.to_real(force, N), stiff, ContactSegments(starts, states)


def dead_zone_real(
    u_real: np.ndarray,
    kc: np.ndarray,
    half_gap: float,
    n_harmonics: int,
    n_grid: int,
    want_matrix: bool = True,
) -> tuple[np.ndarray, np.ndarray | None, ContactSegments]:
    """:func:`dead_zone_coefficients` in the real basis, as the HB residual needs it.

    ``u_real`` are the real coefficients of ``u``, ``kc`` the one-sided complex ones of
    ``k``. Returns the real force coefficients (``N`` harmonics), the real-basis matrix
    ``T`` of multiplication by ``k g'(u)`` (:func:`geardyn.harmonic.basis.real_product_matrix`;
    ``None`` unless ``want_matrix``) and the segments.
    """
    kn = kernels.select(int(n_harmonics))
    fr, stiff, seg = element_terms(np.array(u_real, dtype=float),
                                   np.array(kc, dtype=complex), float(half_gap),
                                   int(n_harmonics), int(n_grid), backend=kn)
    T = kn.real_product_matrix(stiff, int(n_harmonics)) if want_matrix else None
    return fr, T, seg
