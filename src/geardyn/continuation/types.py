"""The value types of continuation: options, branch points and special points.

Kept apart from the driver so that the event detection (:mod:`geardyn.continuation.events`),
the journal and the studies can use them without importing the driver (no import cycle).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from geardyn.errors import require


@dataclass(frozen=True)
class ContinuationOptions:
    """Options of the continuation driver (validated when built).

    ``lam_min``/``lam_max``: range of the continuation parameter (the run stops at the
    bounds, with a point exactly on the bound). ``ds``, ``ds_min``, ``ds_max``: arclength
    steps in the weighted norm ``|dA|^2 / n_dof + dlam^2``. ``direction``: initial sense of
    ``lam`` (+1 or -1). ``max_points``: bound on the number of points. ``tol``: corrector
    tolerance (relative residual). ``target_iterations``: the step grows when the corrector
    needs fewer, shrinks when it needs more. ``max_angle``: largest angle (rad) between
    successive tangents before the step is refused and halved.
    """

    lam_min: float
    lam_max: float
    ds: float = 0.02
    ds_min: float = 1e-7
    ds_max: float = 0.1
    direction: int = 1
    max_points: int = 1000
    tol: float = 1e-9
    max_corrector: int = 15
    target_iterations: int = 4
    max_angle: float = 0.3
    locate_events: bool = True

    def __post_init__(self) -> None:
        for name in ("lam_min", "lam_max", "ds", "ds_min", "ds_max", "tol", "max_angle"):
            require(np.isfinite(getattr(self, name)), name, "finite", getattr(self, name))
        require(self.lam_min < self.lam_max, "lam_max", f"> lam_min = {self.lam_min}",
                self.lam_max)
        require(0 < self.ds_min <= self.ds <= self.ds_max, "ds",
                "within [ds_min, ds_max] and ds_min > 0", (self.ds_min, self.ds, self.ds_max))
        require(self.direction in (-1, 1), "direction", "+1 or -1", self.direction)
        require(self.max_points >= 1, "max_points", ">= 1", self.max_points)
        require(self.max_corrector >= 2, "max_corrector", ">= 2", self.max_corrector)


@dataclass(frozen=True)
class BranchPoint:
    """One converged point of a branch."""

    index: int
    lam: float
    A: np.ndarray
    tangent: np.ndarray
    iterations: int
    ds: float
    #: the periodic solution at the point: a PeriodicSolution (harmonic balance) or anything
    #: with its measures (a shooting orbit)
    solution: Any
    stability: object | None = None  # FloquetResult when a stability function is given


@dataclass
class SpecialPoint:
    """A fold, period-doubling, Neimark-Sacker, stability change or grazing point.

    ``located`` is True when a secant search converged onto it; otherwise it is only
    bracketed between points ``index - 1`` and ``index`` and ``lam`` is interpolated.
    """

    kind: str
    lam: float
    omega: float
    located: bool
    index: int
    amplitude: float
    multipliers: list = field(default_factory=list)
    detail: str = ""
    solution: Any = field(default=None, repr=False, compare=False)
    #: continuation parameter of ``solution`` (the branch point it was taken from; ``lam`` is
    #: interpolated when the point is only bracketed)
    source_lam: float | None = field(default=None, repr=False, compare=False)
    #: the problem's unknowns at that branch point (HB coefficients, or a shooting state):
    #: what a journal saves to rebuild ``solution``
    source_A: Any = field(default=None, repr=False, compare=False)

    def as_dict(self) -> dict:
        mult = [[float(np.real(m)), float(np.imag(m))] for m in self.multipliers]
        return {"kind": self.kind, "lam": self.lam, "omega": self.omega,
                "located": self.located, "index": self.index, "amplitude": self.amplitude,
                "multipliers": mult, "detail": self.detail}
