"""Shooting problems for the continuation driver (:mod:`geardyn.continuation.driver`).

Both implement the driver's protocol (:mod:`geardyn.continuation.problem`): the unknowns
``A`` are the orbit's state ``z = [x, v]`` at ``tau = 0`` and

    R(z, lam) = P_lam(z) - z,    dR/dz = Phi - I,    dR/dlam,

with ``P`` the exact ``periods``-fold Poincare map and ``Phi`` its exact monodromy.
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
        p = self.items.get(key)
        if p is None:
            p = self.items[key] = make()
            if len(self.items) > self.size:
                self.items.popitem(last=False)
        else:
            self.items.move_to_end(key)
        return p


@dataclass
class ShootingFrequencyProblem:
    """Shooting with the base frequency ``W`` as the continuation parameter."""

    system: System
    periods: int = 1
    options: ExactOptions | None = None
    _props: _Propagators = field(default_factory=_Propagators, init=False, repr=False)
    _last: tuple | None = field(default=None, init=False, repr=False)

    @property
    def n_unknowns(self) -> int:
        return 2 * self.system.n_dof

    def propagator(self, W: float) -> ExactPropagator:
        W = float(W)
        return self._props.get(W, lambda: ExactPropagator(self.system, W, self.options))

    def evaluate(self, A: np.ndarray, lam: float):
        prop = self.propagator(lam)
        z = np.asarray(A, dtype=float)
        traj = prop.trajectory(z, self.periods, monodromy=True, dW=True, knots=True)
        self._last = (z.copy(), float(lam), traj)
        n2 = z.size
        return traj.z_end - z, traj.monodromy - np.eye(n2), traj.dW

    def scale(self, A: np.ndarray, lam: float) -> float:
        return shooting_scale(self.system, A)

    def omega(self, lam: float) -> float:
        return float(lam)

    def solution(self, A: np.ndarray, lam: float, **diag) -> PeriodicOrbit:
        z = np.asarray(A, dtype=float)
        last = self._last
        traj = last[2] if (last is not None and last[1] == float(lam)
                           and np.array_equal(last[0], z)) else None
        return orbit_from(self.propagator(lam), self.periods, z.copy(), traj, **diag)


@dataclass
class ShootingParameterProblem:
    """Shooting at fixed ``W`` with a model parameter ``lam`` as continuation parameter;
    ``build(lam)`` returns the :class:`System` (a gear pair with ``c0 = lam``, ...)."""

    build: Callable[[float], System]
    W: float
    periods: int = 1
    options: ExactOptions | None = None
    rel_step: float = 1e-6
    _props: _Propagators = field(default_factory=_Propagators, init=False, repr=False)
    _last: tuple | None = field(default=None, init=False, repr=False)

    def propagator(self, lam: float) -> ExactPropagator:
        lam = float(lam)

        def make():
            system = self.build(lam)
            system = getattr(system, "system", system)  # a GearSystem carries its System
            return ExactPropagator(system, self.W, self.options)

        return self._props.get(lam, make)

    @property
    def n_unknowns(self) -> int:
        return 2 * self.propagator(0.0).system.n_dof if self._last is None else \
            self._last[0].size

    def evaluate(self, A: np.ndarray, lam: float):
        z = np.asarray(A, dtype=float)
        prop = self.propagator(lam)
        traj = prop.trajectory(z, self.periods, monodromy=True, knots=True)
        self._last = (z.copy(), float(lam), traj)
        h = self.rel_step * max(1.0, abs(lam))
        zp = self.propagator(lam + h).trajectory(z, self.periods, monodromy=False,
                                                 events=False).z_end
        zm = self.propagator(lam - h).trajectory(z, self.periods, monodromy=False,
                                                 events=False).z_end
        return traj.z_end - z, traj.monodromy - np.eye(z.size), (zp - zm) / (2.0 * h)

    def scale(self, A: np.ndarray, lam: float) -> float:
        return shooting_scale(self.propagator(lam).system, A)

    def omega(self, lam: float) -> float:
        return float(self.W)

    def solution(self, A: np.ndarray, lam: float, **diag) -> PeriodicOrbit:
        z = np.asarray(A, dtype=float)
        last = self._last
        traj = last[2] if (last is not None and last[1] == float(lam)
                           and np.array_equal(last[0], z)) else None
        return orbit_from(self.propagator(lam), self.periods, z.copy(), traj, **diag)


def floquet_of(orbit: PeriodicOrbit):
    """The driver's stability function for shooting problems: the orbit's own multipliers."""
    return orbit.floquet
