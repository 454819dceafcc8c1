"""Classification of a recorded attractor: periodic (period n), quasi-periodic or chaotic.

Rules, applied to the ``P`` Poincare points ``z_k = (q(kT), q'(kT))`` of the first element
(:class:`~geardyn.analysis.poincare.AttractorRecord`), each coordinate divided by the
peak-to-peak of its sampled waveform over the window (the scale of the motion, so the
tolerance means the same for a rattling and for a nearly linear response):

1. **periodic, period n**: the smallest ``n <= max_period`` whose return distance
   ``max_k |z_{k+n} - z_k|`` (max-norm, over the second half of the window) is below
   ``period_tol``; the points then form ``n`` clusters (an ``nT``-periodic orbit).
2. otherwise, by the largest Lyapunov exponent per base period ``lambda T``
   (:mod:`geardyn.integrate.tangent`): **chaotic** if ``lambda T > lyapunov_tol``;
   **quasi-periodic** if ``|lambda T| <= lyapunov_tol`` (the points fill a closed curve,
   the motion on a torus has a zero exponent); if ``lambda T < -lyapunov_tol`` the orbit
   is attracting but has not settled inside the window (a period above ``max_period`` or a
   slow transient near a bifurcation): **periodic**, with the period of the smallest return
   distance and ``settled = False``.

Also reported: the dominant spectrum (:func:`spectrum`, FFT peak frequencies of ``q`` in
harmonics of the base frequency ``W``, and ``broadband``, the normalised spectral entropy:
small for the few lines of periodic motion, large for the continuous spectrum of chaos), and
the impact regime of every element from the extremes of ``u = q - E`` over the window
(:func:`geardyn.harmonic.solution.classify_impact`: ``no_impact``, ``single_sided``,
``double_sided``, ``no_contact``; MODEL.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from geardyn import aot
from geardyn.analysis.poincare import AttractorRecord
from geardyn.errors import require
from geardyn.harmonic.solution import classify_impact

#: the compiled kernel of the period test (ahead of time where installed: :mod:`geardyn.aot`)
_K = aot.lazy("analysis")

MOTIONS = ("periodic", "quasi-periodic", "chaotic")


@dataclass(frozen=True)
class ClassifyOptions:
    """Tolerances of :func:`classify` (module docstring).

    ``period_tol``: return distance, relative to the motion's scale, below which points
    coincide (default 1e-3). ``max_period``: largest period tested (capped at a quarter of
    the recorded periods). ``lyapunov_tol``: ``|lambda T|`` below which the exponent counts
    as zero (default 0.02 per base period: a distance grows or shrinks by less than 2 % per
    period). ``n_peaks``: spectral peaks reported.
    """

    period_tol: float = 1e-3
    max_period: int = 32
    lyapunov_tol: float = 0.02
    n_peaks: int = 3

    def __post_init__(self) -> None:
        for name in ("period_tol", "lyapunov_tol"):
            v = getattr(self, name)
            require(isinstance(v, int | float) and math.isfinite(v) and v > 0, name,
                    "a finite number > 0", v)
        for name in ("max_period", "n_peaks"):
            v = getattr(self, name)
            require(isinstance(v, int) and not isinstance(v, bool) and v >= 1, name,
                    "an integer >= 1", v)

    def as_dict(self) -> dict:
        return {k: getattr(self, k) for k in self.__dataclass_fields__}


@dataclass(frozen=True)
class Motion:
    """The classification of one attractor.

    ``motion`` in :data:`MOTIONS`; ``period`` (base periods) for periodic motion, else
    ``None``; ``settled``: the periodic points met ``period_tol``; ``return_distance``: the
    smallest normalised return distance found (and ``return_period`` its ``n``);
    ``lyapunov`` per unit ``tau`` and ``lyapunov_per_period``; ``impact`` / ``flank`` of the
    first element (``impacts``: all elements); ``peaks``: dominant frequencies of ``q`` in
    harmonics of ``W`` (``peak_amplitudes``: their amplitudes); ``broadband``: normalised
    spectral entropy of ``q`` (:func:`spectrum`).
    """

    motion: str
    period: int | None
    settled: bool
    return_distance: float
    return_period: int
    lyapunov: float
    lyapunov_per_period: float
    impact: str
    flank: str
    impacts: tuple[tuple[str, str], ...]
    peaks: tuple[float, ...]
    peak_amplitudes: tuple[float, ...]
    broadband: float

    @property
    def label(self) -> str:
        """``period-n``, ``quasi-periodic`` or ``chaotic``."""
        return f"period-{self.period}" if self.motion == "periodic" else self.motion

    def as_dict(self) -> dict:
        d = {k: getattr(self, k) for k in self.__dataclass_fields__}
        d["impacts"] = [list(t) for t in self.impacts]
        d["peaks"] = list(self.peaks)
        d["peak_amplitudes"] = list(self.peak_amplitudes)
        return d


def motion_scale(samples: np.ndarray) -> float:
    """Peak-to-peak of a sampled signal, guarded against a motionless coordinate."""
    s = np.asarray(samples, dtype=float)
    if not s.size:
        return 1e-12
    hi, lo = float(s.max()), float(s.min())  # (array methods: np.ptp's wrapper costs more)
    return max(hi - lo, 1e-12 * max(1.0, hi, -lo))


def return_distances(points: np.ndarray, max_period: int) -> np.ndarray:
    """``d[n-1] = max_k |z_{k+n} - z_k|_inf`` over the second half of the points, n = 1..max."""
    z = np.ascontiguousarray(points, dtype=float)
    return _K.return_distances(z.reshape(z.shape[0], -1), int(max_period))




def detect_period(points: np.ndarray, max_period: int, tol: float) -> tuple[int | None, int,
                                                                            float]:
    """``(n, n_best, d_best)``: the smallest period ``n`` with return distance below ``tol``
    (``None`` if none), and the period of the smallest distance with that distance."""
    d = return_distances(points, max_period)
    hit = np.nonzero(d < tol)[0]
    best = int(np.argmin(d))
    return (int(hit[0]) + 1 if hit.size else None), best + 1, float(d[best])


def spectrum(q: np.ndarray, samples_per_period: int, n_peaks: int = 3
             ) -> tuple[np.ndarray, np.ndarray, float]:
    """Dominant frequencies of ``q`` (in harmonics of ``W``), their amplitudes, ``broadband``.

    FFT of the mean-free samples over the whole window of ``P`` periods (bin ``k`` is
    harmonic ``k / P`` of ``W``), without a window function: the record spans a whole number
    of base periods, so every harmonic of ``W`` (and of ``W / n`` for ``n`` dividing ``P``)
    falls on a bin and periodic motion has a pure line spectrum; only incommensurate and
    continuous spectra leak. Peaks are local maxima of the magnitude, strongest first, with
    their amplitudes (a sinusoid of amplitude ``a`` on a bin reads ``a``). ``broadband`` is the
    normalised spectral entropy ``-sum p_k log p_k / log K`` of the power shares ``p_k`` of the
    ``K`` non-zero bins: near 0 for a few lines, 1 for white noise. Measured on the 1-DOF
    backlash oscillator over 100 periods: 0.02 (period 1), 0.14 (period 8), 0.36-0.52
    (chaotic).
    """
    x = np.asarray(q, dtype=float)
    N = x.size
    if N < 8:
        return np.zeros(0), np.zeros(0), 0.0
    P = N / samples_per_period
    mag = np.abs(np.fft.rfft(x - x.mean())) * (2.0 / N)
    power = mag[1:] ** 2
    total = float(power.sum())
    if total <= 0.0 or not math.isfinite(total):
        return np.zeros(0), np.zeros(0), 0.0
    share = power / total
    share = share[share > 0.0]
    broadband = float(-np.sum(share * np.log(share)) / math.log(power.size))
    inner = mag[1:-1]
    is_peak = (inner >= mag[:-2]) & (inner > mag[2:])
    idx = np.nonzero(is_peak)[0] + 1
    top = idx[np.argsort(-mag[idx], kind="stable")][:n_peaks]
    return top / P, mag[top], min(1.0, max(0.0, broadband))


def classify(record: AttractorRecord, options: ClassifyOptions | None = None) -> Motion:
    """Classify the attractor of ``record`` (module docstring)."""
    opt = options or ClassifyOptions()
    P = record.n_record
    max_period = max(1, min(opt.max_period, P // 4))
    sq = motion_scale(record.q)
    sdq = motion_scale(record.dq)
    z = np.column_stack([record.poincare_q / sq, record.poincare_dq / sdq])
    n, n_best, d_best = detect_period(z, max_period, opt.period_tol)
    lam = float(record.lyapunov)
    lam_T = float(record.lyapunov_per_period)
    settled = n is not None
    if settled:
        motion, period = "periodic", n
    elif math.isfinite(lam_T) and lam_T > opt.lyapunov_tol:
        motion, period = "chaotic", None
    elif math.isfinite(lam_T) and lam_T < -opt.lyapunov_tol:
        motion, period = "periodic", n_best
    else:
        # |lambda T| small, or no exponent computed: a torus (or undecided without lambda)
        motion, period = "quasi-periodic", None
    impacts = tuple(classify_impact(float(lo), float(hi), float(b))
                    for lo, hi, b in zip(record.u_min, record.u_max, record.half_gaps,
                                         strict=True))
    peaks, amps, broadband = spectrum(record.q, record.samples_per_period, opt.n_peaks)
    impact, flank = impacts[0] if impacts else ("", "")
    return Motion(
        motion=motion, period=period, settled=settled, return_distance=d_best,
        return_period=n_best, lyapunov=lam, lyapunov_per_period=lam_T, impact=impact,
        flank=flank, impacts=impacts, peaks=tuple(float(p) for p in peaks),
        peak_amplitudes=tuple(float(a) for a in amps), broadband=float(broadband),
    )


__all__ = ["MOTIONS", "ClassifyOptions", "Motion", "classify", "detect_period",
           "motion_scale", "return_distances", "spectrum"]
