"""Studies: each is one library call that returns a result object which writes itself.

* :func:`solve`: one periodic steady state (``geardyn solve``) -> ``SteadyState``;
* :func:`frc`: amplitude-frequency curves with stability, families, the linear overlay,
  period-2 branches and journal resume (``geardyn frc``) -> ``FrequencyResponse``;
* :func:`simulation`: a time response (``geardyn simulate``) -> ``Simulation``;
* :func:`comparison`: HB against time integration (``geardyn compare``, seed Fig. 3) ->
  ``Comparison``;
* :func:`bifurcation`: Poincare bifurcation diagrams (``geardyn bifurcation``) ->
  ``BifurcationResult``;
* :func:`basins`: basins of attraction (``geardyn basins``) -> ``BasinResult``;
* :func:`map` (also :func:`regime_map`): two-parameter maps, boundary curves with their
  codimension-2 points and regime charts (``geardyn map``) -> ``MapResult``.

Every result has ``status``, ``success`` and ``message`` (:mod:`geardyn.status`), its data
as arrays and tables, ``to_dataset()`` (an :class:`xarray.Dataset`) and ``write(folder)``
(the files of the command, with every parameter that produced them). Studies sit above the
numerics: they may use :mod:`geardyn.io` and :mod:`geardyn.plots`; the numerics never do.
"""

from __future__ import annotations

import importlib

_EXPORTS = {
    "solve": "geardyn.studies.steady",
    "frc": "geardyn.studies.curves",
    "simulation": "geardyn.studies.timeresponse",
    "comparison": "geardyn.studies.crosscheck",
    "bifurcation": "geardyn.studies.diagram",
    "basins": "geardyn.studies.attractors",
    "map": "geardyn.studies.maps",
    "regime_map": "geardyn.studies.maps",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'geardyn.studies' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return __all__
