"""The largest Lyapunov exponent of the attractor reached from an initial state.

The exponent comes from the tangent (variational) dynamics integrated alongside the Newmark
trajectory (:mod:`geardyn.integrate.tangent`): the dead-zone force is continuous and piecewise
linear, so the variational equation is ``M y'' + C y' + K y + sum_e |s_e| k_e load_e
(w_e . y) = 0`` with the contact states ``s_e`` of the trajectory; no saltation matrix is
needed at a contact change (the vector field does not jump). A step in which a contact state
changes is cut at the interpolated switching instant and linearised piece by piece, which keeps
the exponent second-order accurate in the step (a whole-step linearisation in one state makes
an O(dt) error at every kink, several per cent of the exponent at 800 steps per period).

Units: per unit ``tau`` (``lambda``); per base period ``lambda T`` with ``T = 2 pi / W``. For a
stable periodic orbit ``lambda T = log |mu_max|`` (``mu_max`` the Floquet multiplier of largest
modulus over one base period; for an ``n``-periodic orbit over ``n T`` it is
``log |mu_max| / n``), so the exponent is negative; it is zero on a torus (quasi-periodic
motion) and positive on a chaotic attractor.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from geardyn.analysis.poincare import RecordSettings, record_attractor
from geardyn.model.system import System


@dataclass(frozen=True)
class LyapunovEstimate:
    """``per_tau`` (``lambda``) and ``per_period`` (``lambda T``); ``log_growth`` the tangent
    growth per recorded period and ``running`` the estimate after each of them (its spread
    over the last half is a convergence check)."""

    per_tau: float
    per_period: float
    period: float
    log_growth: np.ndarray

    @property
    def running(self) -> np.ndarray:
        k = np.arange(1, self.log_growth.size + 1)
        return np.cumsum(self.log_growth) / (k * self.period)


def largest_lyapunov(system: System, omega: float, x0: np.ndarray | None = None,
                     v0: np.ndarray | None = None, *, transient: int = 300,
                     periods: int = 100, warmup: int = 10,
                     steps_per_period: int | None = None) -> LyapunovEstimate:
    """The largest Lyapunov exponent of ``system`` at base frequency ``W = omega`` after
    ``transient`` periods from ``(x0, v0)`` (default: static equilibrium at rest), averaged over
    ``periods`` base periods (the tangent aligns over the last ``warmup`` transient periods)."""
    rec = record_attractor(system, omega, x0, v0, RecordSettings(
        transient=transient, record=periods, steps_per_period=steps_per_period,
        lyapunov=True, lyapunov_warmup=warmup))
    return LyapunovEstimate(per_tau=rec.lyapunov, per_period=rec.lyapunov_per_period,
                            period=rec.period, log_growth=rec.log_growth.copy())


def floquet_exponent(multipliers: np.ndarray, period: float) -> float:
    """``log max |mu| / period``: the largest Lyapunov exponent of a periodic orbit whose
    monodromy over ``period`` has the Floquet ``multipliers``."""
    return float(np.log(np.max(np.abs(np.asarray(multipliers)))) / period)


__all__ = ["LyapunovEstimate", "floquet_exponent", "largest_lyapunov"]
