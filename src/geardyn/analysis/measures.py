"""Response measures of periodic solutions and branches, as table rows for the CSV files.

Column meanings (``frc.csv``): ``amplitude`` is half the peak-to-peak of ``q = w . x`` of the
first element (exact extremes of the trigonometric polynomial); ``q_max``, ``q_min``,
``q_mean`` its extremes and mean; ``rms_dte_m`` the RMS of the fluctuating part of the
dynamic transmission error ``rb1 th1 - rb2 th2 = bc q`` in metres (gear pairs only);
``impact`` the regime of ``u = q - E``; ``max_multiplier`` the largest Floquet multiplier
modulus.
"""

from __future__ import annotations

import numpy as np

FRC_COLUMNS = ("omega", "omega_mesh", "amplitude", "q_max", "q_min", "q_mean", "rms_dte_m",
               "stable", "impact", "max_multiplier", "branch")


def ac_rms(real: np.ndarray) -> float:
    """RMS of the fluctuating part of a signal with real coefficients ``[a0, a1, b1, ...]``."""
    return float(np.sqrt(0.5 * np.sum(np.asarray(real)[1:] ** 2)))


def _moments(sol, index: int) -> tuple[float, float]:
    """Mean and RMS of the fluctuating part of ``q`` of element ``index``: from the Fourier
    coefficients of an HB solution, from exact samples of a shooting orbit."""
    if hasattr(sol, "element_coordinate_coefficients"):
        q = sol.element_coordinate_coefficients(index)
        return float(q[0]), ac_rms(q)
    return sol.coordinate_moments(index)


def solution_row(sol, *, omega: float, omega_mesh: float | None,
                 dte_scale: float | None, stability=None, branch: int = 0) -> dict:
    """One ``frc.csv`` row for a solution (further elements add ``q2_max`` ...)."""
    row: dict = {"omega": omega, "omega_mesh": omega_mesh}
    n_el = sol.system.n_elements
    if n_el:
        lo, hi = sol.extremes(0, "q")
        mean, rms = _moments(sol, 0)
        row.update(amplitude=0.5 * (hi - lo), q_max=hi, q_min=lo, q_mean=mean)
        row["rms_dte_m"] = rms * dte_scale if dte_scale is not None else None
        row["impact"] = sol.impact(0).regime
    else:
        row.update(amplitude=None, q_max=None, q_min=None, q_mean=None, rms_dte_m=None,
                   impact="")
    if stability is not None:
        row["stable"] = bool(stability.stable)
        row["max_multiplier"] = float(stability.max_modulus)
    else:
        row["stable"] = None
        row["max_multiplier"] = None
    row["branch"] = branch
    for e in range(1, n_el):
        lo, hi = sol.extremes(e, "q")
        row[f"q{e + 1}_max"] = hi
        row[f"q{e + 1}_min"] = lo
        row[f"q{e + 1}_mean"] = _moments(sol, e)[0]
        row[f"impact{e + 1}"] = sol.impact(e).regime
    return row
