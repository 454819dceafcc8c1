"""Shooting on the exact Poincare map of a system with constant element stiffness.

* :func:`shoot` finds a periodic orbit (stable or not) of period ``n T`` by Newton on the
  exact map ``P(z) - z`` with its exact monodromy (:mod:`geardyn.integrate.exact`), and
  returns a :class:`PeriodicOrbit` with the measurement interface of a harmonic-balance
  :class:`~geardyn.harmonic.solution.PeriodicSolution` and its Floquet multipliers;
* :class:`ShootingFrequencyProblem` and :class:`ShootingParameterProblem` plug shooting into
  the continuation driver (:func:`geardyn.continuation.frc.trace` with
  ``stability=floquet_of``);
* continuation by shooting (frequency and parameter responses, period-2 branch switching)
  lives one layer up, in :mod:`geardyn.continuation.shooting`.
"""

from geardyn.shooting.newton import ShootingOptions, shoot, shooting_scale
from geardyn.shooting.orbit import PeriodicOrbit
from geardyn.shooting.problem import (
    ShootingFrequencyProblem,
    ShootingParameterProblem,
    floquet_of,
)

__all__ = [
    "PeriodicOrbit",
    "ShootingFrequencyProblem",
    "ShootingOptions",
    "ShootingParameterProblem",
    "floquet_of",
    "shoot",
    "shooting_scale",
]
