"""Problems a continuation driver can trace: ``R(A, lam) = 0`` with its two Jacobians.

The driver only ever calls :meth:`evaluate` and :meth:`solution`; it does not know whether
``lam`` is the base frequency or a model parameter.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from geardyn.harmonic.basis import HarmonicBasis
from geardyn.harmonic.residual import HBProblem
from geardyn.harmonic.solution import PeriodicSolution
from geardyn.model.system import System


def use_structured(system: System, basis: HarmonicBasis) -> bool:
    """Whether the Woodbury solve beats the dense LU (the rule of the Newton solver)."""
    from geardyn.harmonic.newton import STRUCTURED_MIN_HARMONICS

    return (basis.n_harmonics >= STRUCTURED_MIN_HARMONICS
            and 1 <= system.n_elements < system.n_dof)


@dataclass
class FrequencyProblem:
    """Harmonic balance with the base frequency ``W`` as the continuation parameter."""

    system: System
    basis: HarmonicBasis
    method: str = "exact"
    aft_samples: int | None = None
    hb: HBProblem = field(init=False)

    def __post_init__(self) -> None:
        self.hb = HBProblem(self.system, self.basis, self.method, self.aft_samples)
        self._structured = use_structured(self.system, self.basis)
        self._last: tuple | None = None  # (A, lam, contact segments) of the last evaluation

    @property
    def n_unknowns(self) -> int:
        return self.hb.n_unknowns

    def evaluate(self, A: np.ndarray, lam: float):
        R, JA, JW, segments = self.hb.evaluate(A, lam)
        self._remember(A, lam, segments)
        return R, JA, JW

    def linearize(self, A: np.ndarray, lam: float):
        """:meth:`evaluate` for the solver: with many harmonics ``dR/dA`` is a structured
        (Woodbury) Jacobian with ``solve`` and ``solve_bordered`` instead of a dense array."""
        if not self._structured:
            return self.evaluate(A, lam)
        R, jac, JW, segments = self.hb.evaluate_structured_full(A, lam)
        self._remember(A, lam, segments)
        return R, jac, JW

    def _remember(self, A: np.ndarray, lam: float, segments: list) -> None:
        if self.method == "exact":
            self._last = (np.array(A, dtype=float), float(lam), segments)

    def scale(self, A: np.ndarray, lam: float) -> float:
        return self.hb.scale(A, lam)

    def omega(self, lam: float) -> float:
        return lam

    def solution(self, A: np.ndarray, lam: float, **diag) -> PeriodicSolution:
        sol = PeriodicSolution(self.system, float(lam), self.basis, self.hb.split(A).copy(),
                               method=self.method, **diag)
        last = self._last
        if last is not None and last[1] == float(lam) and np.array_equal(last[0], A):
            # the contact segments of the evaluation at exactly this point: the same
            # computation the solution would repeat (same u, same root grid)
            for i, seg in enumerate(last[2]):
                sol._memo[("segments", i)] = seg
        return sol


@dataclass
class ParameterProblem:
    """Harmonic balance at fixed ``W`` with a model parameter ``lam`` as continuation
    parameter; ``build(lam)`` returns the :class:`System` (e.g. a gear pair with c0 = lam).

    ``dR/dlam`` is a central difference of the residual (the system depends on ``lam``
    through the nondimensionalisation, which is cheap to rebuild but not linear).
    """

    build: Callable[[float], System]
    omega_base: float
    basis: HarmonicBasis
    method: str = "exact"
    aft_samples: int | None = None
    rel_step: float = 1e-6
    _cache: dict = field(default_factory=dict, init=False)

    def problem(self, lam: float) -> HBProblem:
        key = float(lam)
        if key not in self._cache:
            if len(self._cache) > 8:
                self._cache.clear()
            self._cache[key] = HBProblem(self.build(key), self.basis, self.method,
                                         self.aft_samples)
        return self._cache[key]

    def evaluate(self, A: np.ndarray, lam: float):
        R, JA, _, _ = self.problem(lam).evaluate(A, self.omega_base)
        h = self.rel_step * max(1.0, abs(lam))
        Rp = self.problem(lam + h).residual(A, self.omega_base)
        Rm = self.problem(lam - h).residual(A, self.omega_base)
        return R, JA, (Rp - Rm) / (2 * h)

    def linearize(self, A: np.ndarray, lam: float):
        """:meth:`evaluate` for the solver: with many harmonics ``dR/dA`` is a structured
        (Woodbury) Jacobian instead of a dense array."""
        hb = self.problem(lam)
        if not use_structured(hb.system, self.basis):
            return self.evaluate(A, lam)
        R, jac, _, _ = hb.evaluate_structured_full(A, self.omega_base)
        h = self.rel_step * max(1.0, abs(lam))
        Rp = self.problem(lam + h).residual(A, self.omega_base)
        Rm = self.problem(lam - h).residual(A, self.omega_base)
        return R, jac, (Rp - Rm) / (2 * h)

    def scale(self, A: np.ndarray, lam: float) -> float:
        return self.problem(lam).scale(A, self.omega_base)

    def omega(self, lam: float) -> float:
        return self.omega_base

    def solution(self, A: np.ndarray, lam: float, **diag) -> PeriodicSolution:
        p = self.problem(lam)
        return PeriodicSolution(p.system, float(self.omega_base), self.basis,
                                p.split(A).copy(), method=self.method, **diag)
