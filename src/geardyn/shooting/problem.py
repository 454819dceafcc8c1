"""Shooting problems for the continuation driver (:mod:`geardyn.continuation.driver`).

Both implement the driver's protocol (:mod:`geardyn.continuation.problem`): the unknowns
are the orbit's state ``z = [x, v]`` at ``tau = 0`` with the velocities scaled,
``A = S z = [x, v / nu]`` (``nu``: ``velocity_scale``, by default the highest natural
frequency with every element in contact), and

    R(A, lam) = S (P_lam(z) - z),    dR/dA = S (Phi - I) S^-1,    dR/dlam = S dP/dlam,

with ``P`` the exact ``periods``-fold Poincare map and ``Phi`` its exact monodromy. The
scaling is for the driver's arclength ``|dA|^2 / n_dof + dlam^2``: unscaled, the velocities
(``~ omega x`` with the mesh frequency ``omega``) would dominate it and the steps would follow
the loops the state at phase 0 makes rather than the response (measured on Table 1,
omega 0.1..0.6: 80 % of the raw arclength in ``v``, 4 times the points). ``unknowns(z)`` and
``state(A)`` convert; the start of :func:`geardyn.continuation.frc.trace` is
``problem.unknowns(orbit.state)``.
``solution(z, lam)`` returns a :class:`~geardyn.shooting.orbit.PeriodicOrbit`, whose
``floquet`` is the stability the driver's events read: pass
``stability=lambda orbit: orbit.floquet`` (the multipliers come with the Jacobian, no extra
work).

* :class:`ShootingFrequencyProblem` (``lam = W``): ``dR/dW`` is exact, the Van Loan block of
  the time-scaled generator propagated with the state (:mod:`geardyn.integrate.exact`; no
  event terms, the field is continuous).
* :class:`ShootingParameterProblem` (``lam`` any model parameter, ``build(lam)`` gives the
  system): ``dR/dlam`` by central differences of the map, step ``rel_step * max(1, |lam|)``
  (the system depends on ``lam`` through the nondimensionalisation).
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from geardyn.cache import lru_get
from geardyn.errors import require
from geardyn.integrate.exact import ExactOptions, ExactPropagator
from geardyn.model.system import System
from geardyn.shooting.newton import orbit_from, shooting_scale
from geardyn.shooting.orbit import PeriodicOrbit


class _Propagators:
    """The last few propagators by ``(lam, W)`` (a corrector revisits its points)."""

    def __init__(self, size: int = 6):
        self.size = size
        self.items: OrderedDict = OrderedDict()

    def get(self, key, make):
        return lru_get(self.items, key, make, self.size)


def default_velocity_scale(system: System) -> float:
    """Highest undamped natural frequency with every element in contact (1 if none)."""
    lam = np.linalg.eigvals(np.linalg.solve(system.mass, system.linear_stiffness()))
    w = float(np.sqrt(np.max(np.abs(lam)))) if lam.size else 0.0
    return w if w > 0.0 else 1.0


class _Scaled:
    """The velocity scaling ``A = S z`` shared by both problems."""

    def _init_scaling(self, system: System) -> None:
        nu = self.velocity_scale
        if nu is None:
            nu = default_velocity_scale(system)
        require(np.isfinite(nu) and nu > 0, "velocity_scale", "a finite number > 0", nu)
        n = system.n_dof
        self._s = np.concatenate([np.ones(n), np.full(n, 1.0 / float(nu))])

    def unknowns(self, state) -> np.ndarray:
        """``A = [x, v / nu]`` of a state ``z = [x, v]`` (or of an orbit's state)."""
        z = getattr(state, "state", state)
        return self._s * np.asarray(z, dtype=float)

    def state(self, A) -> np.ndarray:
        """``z = [x, v]`` of the unknowns ``A``."""
        return np.asarray(A, dtype=float) / self._s

    def _residual(self, traj, z):
        S = self._s
        return S * (traj.z_end - z), (S[:, None] * (traj.monodromy - np.eye(z.size))) / S

    def scale(self, A: np.ndarray, lam: float) -> float:
        return shooting_scale(self._system(lam), A)

    def _cached(self, z, lam):
        last = self._last
        if last is not None and last[1] == float(lam) and np.array_equal(last[0], z):
            return last[2]
        return None

    def solution(self, A: np.ndarray, lam: float, **diag) -> PeriodicOrbit:
        z = self.state(A)
        return orbit_from(self.propagator(lam), self.periods, z, self._cached(z, lam), **diag)


@dataclass
class ShootingFrequencyProblem(_Scaled):
    """Shooting with the base frequency ``W`` as the continuation parameter."""

    system: System
    periods: int = 1
    options: ExactOptions | None = None
    velocity_scale: float | None = None
    _props: _Propagators = field(default_factory=_Propagators, init=False, repr=False)
    _last: tuple | None = field(default=None, init=False, repr=False)

    def __post_init__(self) -> None:
        require(isinstance(self.periods, int | np.integer) and self.periods >= 1, "periods",
                "an integer >= 1", self.periods)
        self._init_scaling(self.system)

    @property
    def n_unknowns(self) -> int:
        return 2 * self.system.n_dof

    def _system(self, lam: float) -> System:
        return self.system

    def propagator(self, W: float) -> ExactPropagator:
        W = float(W)
        return self._props.get(W, lambda: ExactPropagator(self.system, W, self.options))

    def evaluate(self, A: np.ndarray, lam: float):
        z = self.state(A)
        traj = self.propagator(lam).trajectory(z, self.periods, monodromy=True, dW=True,
                                               knots=True)
        self._last = (z, float(lam), traj)
        R, JA = self._residual(traj, z)
        return R, JA, self._s * traj.dW

    def omega(self, lam: float) -> float:
        return float(lam)


@dataclass
class ShootingParameterProblem(_Scaled):
    """Shooting at fixed ``W`` with a model parameter ``lam`` as continuation parameter;
    ``build(lam)`` returns the :class:`System` (or a gear pair's ``GearSystem``) and
    ``lam0`` is any valid value (it fixes the sizes and the velocity scale)."""

    build: Callable[[float], System]
    W: float
    lam0: float
    periods: int = 1
    options: ExactOptions | None = None
    rel_step: float = 1e-6
    velocity_scale: float | None = None
    _props: _Propagators = field(default_factory=_Propagators, init=False, repr=False)
    _last: tuple | None = field(default=None, init=False, repr=False)

    def __post_init__(self) -> None:
        require(isinstance(self.periods, int | np.integer) and self.periods >= 1, "periods",
                "an integer >= 1", self.periods)
        require(np.isfinite(self.rel_step) and 0 < self.rel_step < 1e-2, "rel_step",
                "in (0, 1e-2)", self.rel_step)
        self._init_scaling(self._system(self.lam0))

    def _system(self, lam: float) -> System:
        return self.propagator(lam).system

    def propagator(self, lam: float) -> ExactPropagator:
        lam = float(lam)

        def make():
            system = self.build(lam)
            system = getattr(system, "system", system)  # a GearSystem carries its System
            return ExactPropagator(system, self.W, self.options)

        return self._props.get(lam, make)

    @property
    def n_unknowns(self) -> int:
        return 2 * self._system(self.lam0).n_dof

    def evaluate(self, A: np.ndarray, lam: float):
        z = self.state(A)
        traj = self.propagator(lam).trajectory(z, self.periods, monodromy=True, knots=True)
        self._last = (z, float(lam), traj)
        h = self.rel_step * max(1.0, abs(lam))
        zp = self.propagator(lam + h).trajectory(z, self.periods, monodromy=False,
                                                 events=False).z_end
        zm = self.propagator(lam - h).trajectory(z, self.periods, monodromy=False,
                                                 events=False).z_end
        R, JA = self._residual(traj, z)
        return R, JA, self._s * (zp - zm) / (2.0 * h)

    def omega(self, lam: float) -> float:
        return float(self.W)


def floquet_of(orbit: PeriodicOrbit):
    """The driver's stability function for shooting problems: the orbit's own multipliers."""
    return orbit.floquet
