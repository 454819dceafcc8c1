"""geardyn: nonlinear dynamics of geared systems with backlash.

The public API (imported lazily, so that ``import geardyn`` and the CLI start fast):

- model: :class:`GearPair` (SI, seed Table 1 preset), :func:`preset`, the generic
  :class:`System` with :class:`Backlash` elements, :class:`Forcing` and :class:`TrigTerm`;
- harmonic balance: :func:`solve_periodic`, :class:`HBOptions`, :class:`HarmonicBasis`,
  :class:`PeriodicSolution`;
- continuation: :func:`frequency_response`, :func:`parameter_response`,
  :class:`ContinuationOptions`;
- stability: :func:`floquet`, :func:`hill`;
- time integration: :func:`simulate`, :func:`steady_state`, :class:`TimeResponse`;
- shooting on the exact Poincare map: :func:`shoot`, :class:`PeriodicOrbit`,
  :class:`ShootingOptions`;
- studies (:mod:`geardyn.studies`: one call each, a result that writes itself): ``solve``,
  ``frc``, ``simulation``, ``comparison``, ``bifurcation``, ``basins``; :func:`problem` builds
  the resolved problem they take from a preset, a config file, a GearPair or a System;
- outcomes: :class:`Status` (every result's ``status``, ``success``, ``message``);
- errors: :class:`GeardynError`, :class:`ConfigError`, :class:`NumericalError`,
  :class:`ConvergenceError`, :class:`IntegrationError`.
"""

from __future__ import annotations

import importlib

__version__ = "0.1.0"

_EXPORTS = {
    "GeardynError": "geardyn.errors",
    "ConfigError": "geardyn.errors",
    "NumericalError": "geardyn.errors",
    "ConvergenceError": "geardyn.errors",
    "IntegrationError": "geardyn.errors",
    "GearPair": "geardyn.model.params",
    "GearSystem": "geardyn.model.params",
    "preset": "geardyn.model.params",
    "System": "geardyn.model.system",
    "Backlash": "geardyn.model.system",
    "Forcing": "geardyn.model.system",
    "TrigTerm": "geardyn.model.system",
    "HarmonicBasis": "geardyn.harmonic.basis",
    "HBOptions": "geardyn.harmonic.newton",
    "solve_periodic": "geardyn.continuation.start",
    "PeriodicSolution": "geardyn.harmonic.solution",
    "frequency_response": "geardyn.continuation.frc",
    "parameter_response": "geardyn.continuation.frc",
    "Branch": "geardyn.continuation.frc",
    "ContinuationOptions": "geardyn.continuation.driver",
    "floquet": "geardyn.stability.floquet",
    "hill": "geardyn.stability.hill",
    "simulate": "geardyn.integrate",
    "steady_state": "geardyn.integrate",
    "TimeResponse": "geardyn.integrate",
    "shoot": "geardyn.shooting",
    "PeriodicOrbit": "geardyn.shooting",
    "ShootingOptions": "geardyn.shooting",
    "Status": "geardyn.status",
    "problem": "geardyn.io.config",
}

#: submodules reachable as attributes (imported on first use)
_SUBMODULES = ("studies", "plots")

__all__ = sorted(_EXPORTS) + list(_SUBMODULES) + ["__version__"]


def __getattr__(name: str):
    if name in _SUBMODULES:
        return importlib.import_module(f"geardyn.{name}")
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'geardyn' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return __all__
