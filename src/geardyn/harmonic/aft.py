"""Alternating frequency-time (AFT) evaluation of the dead-zone force.

The response is sampled at ``n_samples`` equidistant phases, the force evaluated pointwise
and transformed back with the FFT. The Jacobian returned is the exact Jacobian of this
sampled residual (the DFT coefficients of ``k g'(u)`` with wrap-around indices), so Newton
converges in a finite number of steps once the sampled contact pattern settles. The
sampling error of the kinks decays only like ``n_samples**-2``; :mod:`geardyn.harmonic.exact`
has none.
"""

from __future__ import annotations

import numpy as np

from geardyn.harmonic.basis import samples


def dead_zone(u: np.ndarray, b: float) -> np.ndarray:
    """Seed Eq. 5: ``u - b`` above ``b``, ``0`` inside ``[-b, b]``, ``u + b`` below ``-b``."""
    return np.where(u > b, u - b, np.where(u < -b, u + b, 0.0))


def dead_zone_slope(u: np.ndarray, b: float) -> np.ndarray:
    if b == 0.0:
        return np.ones_like(u)
    return (np.abs(u) > b).astype(float)


def dead_zone_coefficients(
    u_real: np.ndarray,
    k_real: np.ndarray,
    half_gap: float,
    n_harmonics: int,
    n_samples: int,
) -> tuple[np.ndarray, np.ndarray, None]:
    """AFT counterpart of :func:`geardyn.harmonic.exact.dead_zone_coefficients`."""
    N = n_harmonics
    u = samples(u_real, n_samples)
    k = samples(k_real, n_samples)
    force = np.fft.rfft(k * dead_zone(u, half_gap))[: N + 1] / n_samples
    stiff = np.fft.fft(k * dead_zone_slope(u, half_gap)) / n_samples
    idx = np.arange(-2 * N, 2 * N + 1) % n_samples
    return force, stiff[idx], None
