"""Which time integrator records an attractor: the seam where integrators plug in.

A recorder has the signature of :func:`geardyn.analysis.poincare.record_attractor`
``(system, W, x0, v0, settings) -> AttractorRecord`` (Poincare states at ``tau = k T``, the
waveform of ``q``, the extremes of ``u``, the largest Lyapunov exponent). Sweeps name theirs
(``integrator="newmark"``) and look it up here, so that another integrator (the exact,
event-driven one) becomes available to every sweep by one :func:`register` call.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from geardyn.analysis.poincare import record_attractor
from geardyn.errors import ConfigError

#: integrator name -> recorder
RECORDERS: dict[str, Callable[..., Any]] = {"newmark": record_attractor}

#: integrators announced but not in this build, with what to say about them
PLANNED = {"exact": "the exact event-driven integrator is not available yet (it lands from "
                    "another branch); use --integrator newmark"}


def register(name: str, recorder: Callable[..., Any]) -> None:
    """Make ``recorder`` available as ``integrator=name``."""
    RECORDERS[name] = recorder


def recorder(name: str) -> Callable[..., Any]:
    """The recorder of integrator ``name`` (:class:`ConfigError` naming the choices)."""
    rec = RECORDERS.get(name)
    if rec is not None:
        return rec
    if name in PLANNED:
        raise ConfigError(f"--integrator {name}: {PLANNED[name]}")
    raise ConfigError(f"--integrator: one of {', '.join(sorted(RECORDERS))} (got {name!r})")


__all__ = ["PLANNED", "RECORDERS", "recorder", "register"]
