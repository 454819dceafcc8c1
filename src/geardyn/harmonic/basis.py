"""Real Fourier basis in the seed's order and its conversions (seed Eq. 12-13).

A periodic signal of phase ``t`` (``t = nu tau``, ``nu`` the basis frequency) is stored as
the real vector ``[a0, a1, b1, ..., aN, bN]`` with
``x(t) = a0 + sum_n a_n cos(n t) + b_n sin(n t)``. The one-sided complex coefficients
``c_0 = a0``, ``c_n = (a_n - i b_n)/2`` (``c_{-n} = conj(c_n)``) are used internally for
products (convolutions) and FFTs.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from geardyn.errors import require

#: default harmonics per harmonic of the fastest excitation (:func:`default_harmonics`)
HARMONICS_PER_EXCITATION = 15


def default_harmonics(system, subharmonic: int = 1) -> int:
    """The default harmonic count, for the library and the command line alike.

    ``15`` harmonics per harmonic of the fastest excitation: the mesh of a gear pair
    (``system.meta["mesh_harmonic"]``: harmonic ``lcm(z1, z2)`` of ``W`` with torque
    fluctuation, ``1`` without) or the highest forcing, offset or stiffness harmonic of a
    generic system; times ``subharmonic`` (the basis frequency is ``W / subharmonic``).
    """
    top = max(1, int(system.max_harmonic()), int(system.meta.get("mesh_harmonic") or 0))
    return HARMONICS_PER_EXCITATION * top * int(subharmonic)


@dataclass(frozen=True)
class HarmonicBasis:
    """Harmonics ``0..n_harmonics`` of the basis frequency ``nu = W / subharmonic``.

    ``subharmonic = 2`` (or 3) gives the basis of period-2 (period-3) solutions: every
    forcing harmonic ``h`` of ``W`` becomes harmonic ``h * subharmonic`` of the basis.
    """

    n_harmonics: int
    subharmonic: int = 1

    def __post_init__(self) -> None:
        for name in ("n_harmonics", "subharmonic"):
            v = getattr(self, name)
            require(isinstance(v, int | np.integer) and not isinstance(v, bool), name,
                    "an integer", v)
            object.__setattr__(self, name, int(v))
        require(self.n_harmonics >= 0, "harmonics", "an integer >= 0", self.n_harmonics)
        require(self.subharmonic >= 1, "subharmonic", "an integer >= 1", self.subharmonic)

    @property
    def size(self) -> int:
        """Number of real coefficients per signal, ``2N + 1``."""
        return 2 * self.n_harmonics + 1

    @property
    def orders(self) -> np.ndarray:
        """Harmonic order of every real coefficient (``[0, 1, 1, 2, 2, ...]``)."""
        n = np.arange(1, self.n_harmonics + 1)
        return np.concatenate([[0], np.repeat(n, 2)])

    def frequency(self, omega: float) -> float:
        """Basis frequency ``nu`` for base frequency ``W``."""
        return omega / self.subharmonic

    def period(self, omega: float) -> float:
        """Period of the basis in ``tau``: ``2 pi s / W``."""
        return 2.0 * np.pi * self.subharmonic / omega

    def trig_matrix(self, t: np.ndarray) -> np.ndarray:
        """``S`` of seed Eq. 13 for one signal: rows ``[1, cos t, sin t, ..., sin N t]``."""
        t = np.asarray(t, dtype=float)
        n = np.arange(1, self.n_harmonics + 1)
        nt = np.multiply.outer(t, n)
        out = np.empty(t.shape + (self.size,))
        out[..., 0] = 1.0
        out[..., 1::2] = np.cos(nt)
        out[..., 2::2] = np.sin(nt)
        return out


def to_complex(real: np.ndarray) -> np.ndarray:
    """One-sided complex coefficients ``c_0..c_N`` from real ``[a0, a1, b1, ...]`` (last axis)."""
    real = np.asarray(real, dtype=float)
    c = np.empty(real.shape[:-1] + ((real.shape[-1] + 1) // 2,), dtype=complex)
    c[..., 0] = real[..., 0]
    c[..., 1:] = 0.5 * (real[..., 1::2] - 1j * real[..., 2::2])
    return c


def to_real(c: np.ndarray, n_harmonics: int) -> np.ndarray:
    """Real ``[a0, a1, b1, ..., aN, bN]`` from one-sided complex ``c_0..`` (truncated/padded)."""
    c = np.asarray(c)
    out = np.zeros(c.shape[:-1] + (2 * n_harmonics + 1,))
    m = min(c.shape[-1] - 1, n_harmonics)
    out[..., 0] = c[..., 0].real
    out[..., 1 : 2 * m + 1 : 2] = 2.0 * c[..., 1 : m + 1].real
    out[..., 2 : 2 * m + 2 : 2] = -2.0 * c[..., 1 : m + 1].imag
    return out


def two_sided(c: np.ndarray) -> np.ndarray:
    """Two-sided ``c_{-N}..c_N`` from one-sided ``c_0..c_N`` of a real signal."""
    return np.concatenate([np.conj(c[:0:-1]), c])


def samples(real: np.ndarray, n_samples: int) -> np.ndarray:
    """Values at ``t_j = 2 pi j / n_samples`` of signals given by real coefficients (last axis)."""
    c = to_complex(real)
    n = c.shape[-1] - 1
    if 2 * n >= n_samples:
        raise ValueError(f"n_samples={n_samples} too small for {n} harmonics")
    spec = np.zeros(c.shape[:-1] + (n_samples // 2 + 1,), dtype=complex)
    spec[..., : n + 1] = c * n_samples
    return np.fft.irfft(spec, n_samples)


#: largest ``phases x harmonics`` that :func:`evaluate` tabulates ``e^{int}`` for (above,
#: Horner in ``e^{it}``)
OUTER_MAX = 1 << 15


def evaluate(real: np.ndarray, t: np.ndarray, derivative: int = 0) -> np.ndarray:
    """Signals (last axis coefficients) and their ``d^k/dt^k`` at arbitrary phases ``t``.

    Returns an array of shape ``real.shape[:-1] + t.shape``.
    """
    c = to_complex(real)
    n = np.arange(c.shape[-1])
    t = np.asarray(t, dtype=float)
    weight = (1j * n) ** derivative
    weight = weight * np.where(n == 0, 1.0, 2.0)
    # x(t) = Re sum_n w_n c_n e^{int}; w_0 = 1, w_n = 2
    cw = c * weight
    if t.size * n.size <= OUTER_MAX:
        phase = np.exp(1j * np.multiply.outer(t, n))  # t.shape + (N+1,)
        return np.real(np.tensordot(cw, phase, axes=([-1], [-1])))
    # many phases and harmonics: Horner in z = e^{it} (the table of e^{int} would cost an
    # exp per entry and its memory: 1000 harmonics on 40960 phases were 1.2 s and 650 MB)
    z = np.exp(1j * t)
    lead = (1,) * t.ndim
    acc = np.broadcast_to(cw[..., -1].reshape(cw.shape[:-1] + lead),
                          cw.shape[:-1] + t.shape).copy()
    for k in range(n.size - 2, -1, -1):
        acc *= z
        acc += cw[..., k].reshape(cw.shape[:-1] + lead)
    return np.real(acc)



def real_product_matrix(c2: np.ndarray, n_harmonics: int) -> np.ndarray:
    """Real-basis matrix of ``y = c(t) x(t)`` truncated to ``N`` harmonics.

    ``c2`` holds the two-sided complex coefficients ``c_{-2N}..c_{2N}`` of ``c(t)``
    (length ``4N + 1``). The result ``T`` (``(2N+1) x (2N+1)``) maps real coefficients of
    ``x`` to those of ``y``: the Toeplitz-plus-Hankel structure of a product.
    """
    N = n_harmonics
    m = np.arange(N + 1)[:, None]
    n = np.arange(N + 1)[None, :]
    cm = c2[m - n + 2 * N]
    cp = c2[m + n + 2 * N]
    cc = (cm + cp).real
    sc = -(cm + cp).imag
    cs = cm.imag - cp.imag
    ss = cm.real - cp.real
    T = np.empty((2 * N + 1, 2 * N + 1))
    T[0, 0] = cc[0, 0]
    T[0, 1::2] = cc[0, 1:]
    T[0, 2::2] = cs[0, 1:]
    T[1::2, 0] = cc[1:, 0]
    T[2::2, 0] = sc[1:, 0]
    T[1::2, 1::2] = cc[1:, 1:]
    T[1::2, 2::2] = cs[1:, 1:]
    T[2::2, 1::2] = sc[1:, 1:]
    T[2::2, 2::2] = ss[1:, 1:]
    T[0, :] *= 0.5
    return T


def trig_terms_to_real(terms, subharmonic: int, size: int | None = None) -> np.ndarray:
    """Real coefficients, in the basis of phase ``t = W tau / s``, of a sum of ``TrigTerm``."""
    hmax = max((t.harmonic for t in terms), default=0) * subharmonic
    n = hmax if size is None else max(hmax, (size - 1) // 2)
    out = np.zeros(2 * n + 1)
    for term in terms:
        k = term.harmonic * subharmonic
        if k == 0:
            out[0] += term.cos
        else:
            out[2 * k - 1] += term.cos
            out[2 * k] += term.sin
    return out
