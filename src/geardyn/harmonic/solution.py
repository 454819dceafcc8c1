"""The periodic solution returned by the harmonic-balance solver."""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from geardyn.harmonic.basis import HarmonicBasis, evaluate, samples, to_complex
from geardyn.harmonic.exact import ContactSegments, contact_segments, root_grid, sampling_matrix
from geardyn.model.system import System
from geardyn.status import Outcome, Status

#: impact regimes of an element over a period (MODEL.md)
REGIMES = ("no_impact", "single_sided", "double_sided", "no_contact")


@dataclass(frozen=True)
class ImpactInfo:
    """Contact/impact regime of one backlash element over one period.

    ``regime``: ``no_impact`` (contact never lost), ``single_sided`` (separation, only one
    flank touched), ``double_sided`` (both flanks touched) or ``no_contact``.
    ``flank``: ``drive`` (``u > b``), ``back`` (``u < -b``), ``both`` or ``none``.
    ``contact_fraction``: share of the period in contact; ``switches``: number of switching
    instants per period.
    """

    regime: str
    flank: str
    u_min: float
    u_max: float
    contact_fraction: float
    switches: int


def classify_impact(u_min: float, u_max: float, half_gap: float) -> tuple[str, str]:
    """Impact regime and flank from the extremes of ``u`` (MODEL.md)."""
    b = half_gap
    drive = u_max > b
    back = u_min < -b
    if b == 0.0:
        return "no_impact", "drive" if u_min >= 0 else ("back" if u_max <= 0 else "both")
    if drive and back:
        return "double_sided", "both"
    if not drive and not back:
        return "no_contact", "none"
    flank = "drive" if drive else "back"
    lost = (u_min <= b) if drive else (u_max >= -b)
    return ("single_sided" if lost else "no_impact"), flank


@dataclass(frozen=True)
class PeriodicSolution(Outcome):
    """A periodic steady state ``x(tau)`` found by harmonic balance.

    ``coefficients[i]`` are DOF ``i``'s real Fourier coefficients in the seed's order
    ``[a0, a1, b1, ..., aN, bN]`` in the phase ``t = (W / s) tau``; ``omega`` is the base
    frequency ``W``. ``residual`` is the max-norm of the last residual, relative to
    ``scale``; ``history`` the residual norm after every Newton iteration.
    """

    system: System
    omega: float
    basis: HarmonicBasis
    coefficients: np.ndarray
    converged: bool
    iterations: int
    residual: float
    method: str
    history: tuple[float, ...] = ()
    meta: dict = field(default_factory=dict, compare=False)

    def __post_init__(self) -> None:
        # memo of derived quantities (extremes, contact segments, impact): the solution is
        # immutable, so each is computed once
        object.__setattr__(self, "_memo", {})

    # -- outcome (geardyn.status) -------------------------------------------------------------
    @property
    def status(self) -> Status:
        """:class:`~geardyn.status.Status` of the solve that produced this solution."""
        if "status" in self.meta:
            return Status(self.meta["status"])
        return Status.SUCCESS if self.converged else Status.FAILED

    @property
    def message(self) -> str:
        """What the solver says about the solution (and what to try when it failed)."""
        return str(self.meta.get("message") or ("converged" if self.converged
                                                 else "did not converge"))

    # -- time domain ------------------------------------------------------------------------
    @property
    def period(self) -> float:
        """Period in ``tau``."""
        return self.basis.period(self.omega)

    @property
    def harmonic_numbers(self) -> np.ndarray:
        """Harmonic order (of the basis frequency) of each coefficient."""
        return self.basis.orders

    def phase(self, tau: np.ndarray) -> np.ndarray:
        return np.asarray(tau) * self.basis.frequency(self.omega)

    def displacement(self, tau: np.ndarray) -> np.ndarray:
        """``x(tau)``, shape ``(n_dof,) + tau.shape``."""
        return evaluate(self.coefficients, self.phase(tau))

    def velocity(self, tau: np.ndarray) -> np.ndarray:
        """``dx/dtau``."""
        nu = self.basis.frequency(self.omega)
        return nu * evaluate(self.coefficients, self.phase(tau), derivative=1)

    def acceleration(self, tau: np.ndarray) -> np.ndarray:
        nu = self.basis.frequency(self.omega)
        return nu**2 * evaluate(self.coefficients, self.phase(tau), derivative=2)

    def element_coordinate_coefficients(self, index: int) -> np.ndarray:
        """Real coefficients of ``q = w . x`` of element ``index``."""
        return self.system.backlash[index].coordinate @ self.coefficients

    def element_u_coefficients(self, index: int) -> np.ndarray:
        """Real coefficients of ``u = q - E`` (``E`` exact, even beyond ``N``)."""
        from geardyn.harmonic.basis import trig_terms_to_real

        e = self.system.backlash[index]
        q = self.element_coordinate_coefficients(index)
        off = trig_terms_to_real(e.offset, self.basis.subharmonic, q.size)
        u = -off
        u[: q.size] += q
        return u

    def q(self, tau: np.ndarray, index: int = 0) -> np.ndarray:
        """Element coordinate ``q = w . x`` at ``tau``."""
        return evaluate(self.element_coordinate_coefficients(index), self.phase(tau))

    def u(self, tau: np.ndarray, index: int = 0) -> np.ndarray:
        """Element deflection ``u = q - E`` at ``tau`` (argument of the dead zone)."""
        return evaluate(self.element_u_coefficients(index), self.phase(tau))

    def waveform(self, n_samples: int = 1024) -> dict[str, np.ndarray]:
        """One period sampled uniformly: ``tau``, every ``x_i``, ``v_i``, ``q_e`` and ``u_e``."""
        tau = np.arange(n_samples) * (self.period / n_samples)
        out: dict[str, np.ndarray] = {"tau": tau}
        x = samples(self.coefficients, n_samples)
        v = self.velocity(tau)
        for i, name in enumerate(self.system.labels):
            out[name] = x[i]
        for i, name in enumerate(self.system.labels):
            out["v" + name[1:] if name.startswith("x") else "v_" + name] = v[i]
        for e in range(self.system.n_elements):
            suffix = "" if self.system.n_elements == 1 else str(e + 1)
            out["q" + suffix] = samples(self.element_coordinate_coefficients(e), n_samples)
            uc = self.element_u_coefficients(e)
            n_need = max(n_samples, 2 * ((uc.size - 1) // 2) + 2)
            if n_need == n_samples:
                out["u" + suffix] = samples(uc, n_samples)
            else:
                out["u" + suffix] = self.u(tau, e)
        return out

    # -- measures ----------------------------------------------------------------------------
    def extremes(self, index: int = 0, which: str = "q") -> tuple[float, float]:
        """Exact min and max over a period of ``q`` or ``u`` of element ``index``."""
        key = ("extremes", index, which)
        out = self._memo.get(key)
        if out is None:
            c = (self.element_coordinate_coefficients(index) if which == "q"
                 else self.element_u_coefficients(index))
            # without an offset u and q have the same coefficients (bit for bit): one search
            other = self._memo.get(("extremes-of", index, "u" if which == "q" else "q"))
            if other is not None and np.array_equal(other[0], c):
                out = other[1]
            else:
                out = _extremes(c)
            self._memo[key] = out
            self._memo[("extremes-of", index, which)] = (c, out)
        return out

    def contact_segments(self, index: int = 0) -> ContactSegments:
        """Exact contact segments (switching instants, states) of element ``index``, in the
        basis phase ``t`` (:func:`geardyn.harmonic.exact.contact_segments`)."""
        key = ("segments", index)
        seg = self._memo.get(key)
        if seg is None:
            e = self.system.backlash[index]
            uc = to_complex(self.element_u_coefficients(index))
            seg = self._memo[key] = contact_segments(uc, e.half_gap, root_grid(uc.size - 1))
        return seg

    def amplitude(self, index: int = 0) -> float:
        """Half the peak-to-peak of ``q`` of element ``index``."""
        lo, hi = self.extremes(index, "q")
        return 0.5 * (hi - lo)

    def impact(self, index: int = 0) -> ImpactInfo:
        """Impact regime of element ``index`` (MODEL.md), from the exact extremes of ``u``."""
        key = ("impact", index)
        info = self._memo.get(key)
        if info is not None:
            return info
        e = self.system.backlash[index]
        lo, hi = self.extremes(index, "u")
        regime, flank = classify_impact(lo, hi, e.half_gap)
        seg = self.contact_segments(index)
        frac = float(np.sum((seg.ends - seg.starts)[seg.states != 0]) / (2 * np.pi))
        switches = 0 if seg.starts.size == 1 else int(seg.starts.size)
        info = self._memo[key] = ImpactInfo(regime, flank, lo, hi, frac, switches)
        return info

    def as_dict(self) -> dict:
        """JSON-ready summary (coefficients per DOF, diagnostics, impact regimes)."""
        impacts = [self.impact(i).__dict__ for i in range(self.system.n_elements)]
        return {
            "omega_base": self.omega,
            "period_tau": self.period,
            "subharmonic": self.basis.subharmonic,
            "n_harmonics": self.basis.n_harmonics,
            "harmonic_numbers": self.harmonic_numbers.tolist(),
            "coefficients": {
                name: self.coefficients[i].tolist() for i, name in enumerate(self.system.labels)
            },
            "converged": self.converged,
            "iterations": self.iterations,
            "residual": self.residual,
            "residual_history": list(self.history),
            "method": self.method,
            "impact": impacts,
        }


@lru_cache(maxsize=64)
def _extremes_grid(degree: int) -> int:
    """Samples of the dense grid of :func:`_extremes`: a power of two, 16 per harmonic."""
    return int(2 ** int(np.ceil(np.log2(max(64, 16 * degree)))))


def _extremes(real: np.ndarray) -> tuple[float, float]:
    """Min and max of a real trigonometric polynomial: dense grid, then Newton on ``x' = 0``
    (8 steps clipped to half a grid cell; kernel: ``_kernels.extremes``)."""
    from geardyn.harmonic import kernels

    real = np.array(real, dtype=float)
    degree = (real.size - 1) // 2
    if degree == 0:
        return float(real[0]), float(real[0])
    real = real[: 2 * degree + 1]  # a trailing cosine without its sine: dropped, as before
    kn = kernels.select(degree)
    n_grid = _extremes_grid(degree)
    B = sampling_matrix(real.size, n_grid)
    if B is not None:
        lo, hi = kn.extremes_real(real, B)
    else:
        c = kn.to_complex(real)
        lo, hi = kn.extremes(c, np.fft.irfft(kn.spectrum(c, n_grid), n_grid))
    return float(lo), float(hi)
