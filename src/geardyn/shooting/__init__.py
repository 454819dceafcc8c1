"""Shooting on the exact Poincare map of a system with constant element stiffness.

* :func:`shoot` finds a periodic orbit (stable or not) of period ``n T`` by Newton on the
  exact map ``P(z) - z`` with its exact monodromy (:mod:`geardyn.integrate.exact`), and
  returns a :class:`PeriodicOrbit` with the measurement interface of a harmonic-balance
  :class:`~geardyn.harmonic.solution.PeriodicSolution` and its Floquet multipliers;
* :class:`ShootingFrequencyProblem` and :class:`ShootingParameterProblem` plug shooting into
  the continuation driver (:func:`geardyn.continuation.frc.trace` with
  ``stability=floquet_of``);
* :func:`period_doubled_branch` switches to the period-2 branch at a period doubling.
"""

from geardyn.shooting.newton import ShootingOptions, shoot, shooting_scale
from geardyn.shooting.orbit import PeriodicOrbit
from geardyn.shooting.problem import (
    ShootingFrequencyProblem,
    ShootingParameterProblem,
    floquet_of,
)
from geardyn.shooting.switching import period_doubled_branch, period_doubled_orbit

__all__ = [
    "PeriodicOrbit",
    "ShootingFrequencyProblem",
    "ShootingOptions",
    "ShootingParameterProblem",
    "floquet_of",
    "period_doubled_branch",
    "period_doubled_orbit",
    "shoot",
    "shooting_scale",
]
