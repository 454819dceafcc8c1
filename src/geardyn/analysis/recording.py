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

from geardyn.analysis.poincare import record_attractor, record_attractor_exact
from geardyn.errors import ConfigError

#: integrator name -> recorder
RECORDERS: dict[str, Callable[..., Any]] = {"newmark": record_attractor,
                                            "exact": record_attractor_exact}

#: integrators announced but not in this build, with what to say about them
PLANNED: dict[str, str] = {}


def default_integrator(system: Any) -> str:
    """``exact`` when every element stiffness is time-invariant (the exact event-driven flow
    applies: no step error), else ``newmark``: a rule of the problem, never of the machine."""
    from geardyn.integrate.exact import applies

    return "exact" if applies(system) else "newmark"


def check_integrator(name: str, system: Any, option: str = "--integrator") -> str:
    """``name`` if it names a recorder that applies to ``system``, else a one-line
    :class:`ConfigError` (the choices, or why exact does not apply)."""
    recorder(name)
    if name == "exact":
        from geardyn.integrate.exact import require_time_invariant

        require_time_invariant(system, f"{option} exact", f"{option} newmark")
    return name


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


__all__ = ["PLANNED", "RECORDERS", "check_integrator", "default_integrator", "recorder",
           "register"]
