"""A family of periodic problems over a model parameter ``p``: what two-parameter
continuation needs besides the one-parameter protocol of the driver.

:class:`HBFamily` is the harmonic balance of ``build(p)`` at base frequency ``W``; a shooting
family (state ``y0`` instead of the coefficients, ``R = P(y0) - y0``, ``dR/dA = Phi - I``)
implements the same methods and plugs into :mod:`geardyn.continuation.boundaries` unchanged:

* ``evaluate(A, W, p) -> (R, dR/dA, dR/dW)`` (dense), ``residual(A, W, p)``,
  ``scale(A, W, p)``, ``solution(A, W, p, **diag)``, ``n_unknowns``, ``n_dof``;
* ``jacobian_dW(A, W, p)``: ``d(dR/dA)/dW`` (HB: the linear part's, exactly);
* ``flip_matrix(A, W, p)`` and ``flip_gradient(A, W, p, v, w)``: the matrix that is
  singular at a period doubling (HB: the period-2 Jacobian restricted to the odd harmonics
  at the embedded period-1 solution; shooting: ``Phi + I = dR/dA + 2 I``) and the gradient
  over ``A`` of ``w^T M(A) v``;
* ``monodromy(A, W, p)``: ``Phi`` (HB: the exact piecewise-linear monodromy along the
  approximant, :func:`geardyn.stability.floquet.monodromy`; shooting: ``dR/dA + I``);
* ``extreme(A, W, p, element, which) -> (value, d value/dA)``: the extreme ``max``/``min``
  of the gap coordinate ``u = q - E`` over a period and its gradient (envelope theorem:
  ``du(t*)/dA`` at the extremal phase ``t*``), and ``half_gap(p, element)``.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from geardyn.cache import lru_get
from geardyn.continuation.problem import FrequencyProblem
from geardyn.harmonic.basis import HarmonicBasis, to_complex
from geardyn.harmonic.solution import PeriodicSolution
from geardyn.model.system import System

#: problems kept per family (the corrector moves p every iteration: p and p +- h are live)
CACHE_SIZE = 12


@dataclass
class HBFamily:
    """Harmonic balance of ``build(p)`` in ``basis`` (``method``: exact or aft)."""

    build: Callable[[float], System]
    basis: HarmonicBasis
    method: str = "exact"
    aft_samples: int | None = None
    #: systems by parameter value, shared with :meth:`doubled` (building one is the costly
    #: part of an evaluation at a new ``p``)
    systems: OrderedDict = field(default_factory=OrderedDict, repr=False)
    _cache: OrderedDict = field(default_factory=OrderedDict, init=False, repr=False)
    _doubled: HBFamily | None = field(default=None, init=False, repr=False)
    _n_dof: int | None = field(default=None, init=False, repr=False)

    # -- problems ------------------------------------------------------------------------------
    def system(self, p: float) -> System:
        """``build(p)`` (cached)."""
        key = float(p)
        sysm = lru_get(self.systems, key, lambda: self.build(key), CACHE_SIZE)
        if self._n_dof is None:
            self._n_dof = sysm.n_dof
        return sysm

    def problem(self, p: float) -> FrequencyProblem:
        """The one-parameter (frequency) problem at ``p`` (cached)."""
        key = float(p)
        return lru_get(self._cache, key, lambda: FrequencyProblem(
            self.system(key), self.basis, self.method, self.aft_samples), CACHE_SIZE)

    @property
    def n_dof(self) -> int:
        if self._n_dof is None:
            raise RuntimeError("HBFamily: n_dof is known after the first problem is built")
        return self._n_dof

    @property
    def n_unknowns(self) -> int:
        return self.n_dof * self.basis.size

    # -- the periodic residual -------------------------------------------------------------------
    def evaluate(self, A: np.ndarray, W: float, p: float):
        """``(R, dR/dA, dR/dW)`` at ``(A, W)`` of ``build(p)``."""
        return self.problem(p).evaluate(A, W)

    def residual(self, A: np.ndarray, W: float, p: float) -> np.ndarray:
        return self.problem(p).hb.residual(A, W)

    def jacobian_dW(self, A: np.ndarray, W: float, p: float) -> np.ndarray:
        """``d(dR/dA)/dW``: exactly the linear part's (the dead-zone forces are written in
        the phase, their Jacobian does not depend on ``W``)."""
        sysm = self.system(p)
        D, D2 = self._operators()
        nu = self.basis.frequency(W)
        return (np.kron(sysm.damping, D) + 2.0 * nu * np.kron(sysm.mass, D2)) \
            / self.basis.subharmonic

    def _operators(self) -> tuple[np.ndarray, np.ndarray]:
        """The derivative matrix ``D`` of the basis and ``D^2`` (built once per family)."""
        ops = self.__dict__.get("_ops")
        if ops is None:
            from geardyn.harmonic.residual import derivative_matrix

            D = derivative_matrix(self.basis)
            ops = self.__dict__["_ops"] = (D, D @ D)
        return ops

    def scale(self, A: np.ndarray, W: float, p: float) -> float:
        return self.problem(p).scale(A, W)

    def solution(self, A: np.ndarray, W: float, p: float, *, converged: bool = True,
                 iterations: int = 0, residual: float = 0.0, meta: dict | None = None
                 ) -> PeriodicSolution:
        prob = self.problem(p)
        return PeriodicSolution(prob.system, float(W), self.basis,
                                prob.hb.split(A).copy(), converged, int(iterations),
                                float(residual), self.method, meta=dict(meta or {}))

    # -- period doubling: the odd block of the period-2 Jacobian ----------------------------------
    def doubled(self) -> HBFamily:
        """The same family in the basis of ``W/2`` with twice the harmonics."""
        if self._doubled is None:
            b2 = HarmonicBasis(2 * self.basis.n_harmonics, 2 * self.basis.subharmonic)
            self._doubled = HBFamily(self.build, b2, self.method, self.aft_samples,
                                     self.systems)
        return self._doubled

    def _embedding(self) -> tuple[np.ndarray, np.ndarray]:
        """``(index, odd)``: ``A2[index] = A`` embeds a period-1 vector in the doubled basis
        (harmonic ``k`` becomes ``2k``); ``odd`` marks the odd harmonics of the doubled basis."""
        cached = self.__dict__.get("_embed")
        if cached is not None:
            return cached
        n = self.n_dof
        size2 = 2 * (2 * self.basis.n_harmonics) + 1
        k = np.arange(self.basis.size)
        order = (k + 1) // 2  # harmonic of each coefficient
        within = np.where(k == 0, 0, np.where(k % 2 == 1, 4 * order - 1, 4 * order))
        index = (np.arange(n)[:, None] * size2 + within[None, :]).ravel()
        orders2 = np.tile(self.doubled().basis.orders, n)
        self.__dict__["_embed"] = (index, (orders2 % 2) == 1)
        return self.__dict__["_embed"]

    def embed(self, A: np.ndarray) -> np.ndarray:
        index, odd = self._embedding()
        A2 = np.zeros(odd.size)
        A2[index] = A
        return A2

    def flip_matrix(self, A: np.ndarray, W: float, p: float) -> np.ndarray:
        """The odd-harmonic block of the period-2 HB Jacobian at the embedded solution: it
        is singular where a period-2 solution branches off (a multiplier at -1 of the HB
        orbit, as Hill's method sees it; :mod:`geardyn.continuation.switching`)."""
        _, odd = self._embedding()
        J2 = self.doubled().evaluate(self.embed(A), W, p)[1]
        return J2[np.ix_(odd, odd)]

    def flip_matrix_dW(self, A: np.ndarray, W: float, p: float) -> np.ndarray:
        """``dM/dW`` of :meth:`flip_matrix`: the odd block of the doubled linear part's
        (``D`` maps each harmonic to itself, so the block is that of the odd rows of ``D``)."""
        dbl = self.doubled()
        D, D2 = dbl._operators()
        o = (dbl.basis.orders % 2) == 1
        sysm = self.system(p)
        nu = dbl.basis.frequency(W)
        return (np.kron(sysm.damping, D[np.ix_(o, o)])
                + 2.0 * nu * np.kron(sysm.mass, D2[np.ix_(o, o)])) / dbl.basis.subharmonic

    def flip_gradient(self, A: np.ndarray, W: float, p: float, v: np.ndarray,
                      w: np.ndarray) -> np.ndarray:
        """``d(w^T M(A) v)/dA`` for :meth:`flip_matrix` ``M``, by one pair of directional
        evaluations: ``M = P J2 P^T`` with ``J2 = dR2/dA2`` at ``A2 = E A``, so by the symmetry
        of ``R2''`` the gradient is ``E^T (dJ2/de along P^T v)^T P^T w``."""
        index, odd = self._embedding()
        A2 = self.embed(A)
        vf = np.zeros(odd.size)
        vf[odd] = v
        wf = np.zeros(odd.size)
        wf[odd] = w
        D = directional_jacobian(lambda a: self.doubled().evaluate(a, W, p)[1], A2, vf)
        return (D.T @ wf)[index]

    def flip_exponent_jacobian(self, W: float, p: float) -> np.ndarray:
        """:meth:`exponent_jacobian` of the doubled basis on its odd block (the 1:2
        resonance test on period-doubling curves)."""
        _, odd = self._embedding()
        return self.doubled().exponent_jacobian(W, p)[np.ix_(odd, odd)]

    # -- strong resonances: the Hill matrix -------------------------------------------------------
    def exponent_jacobian(self, W: float, p: float) -> np.ndarray:
        """``dH/dlambda`` at ``lambda = 0`` of the Hill matrix ``H(lambda)`` (the HB Jacobian of
        a perturbation ``exp(lambda tau) y(t)``: ``d/dtau -> lambda + nu d/dt``):
        ``C (x) I + 2 nu M (x) D``. At a fold ``w^T H' v`` vanishes where the zero exponent
        becomes double: a multiplier +1 of algebraic multiplicity two (1:1 resonance)."""
        sysm = self.system(p)
        nu = self.basis.frequency(W)
        eye = np.eye(self.basis.size)
        return np.kron(sysm.damping, eye) + 2.0 * nu * np.kron(sysm.mass, self._operators()[0])

    # -- Neimark-Sacker: the monodromy ------------------------------------------------------------
    def monodromy(self, A: np.ndarray, W: float, p: float) -> np.ndarray:
        from geardyn.stability.floquet import monodromy

        return monodromy(self.solution(A, W, p))

    # -- grazing: extremes of the gap coordinate --------------------------------------------------
    def half_gap(self, p: float, element: int) -> float:
        return float(self.system(p).backlash[element].half_gap)

    def extreme_dW(self, A: np.ndarray, W: float, p: float, element: int, which: str
                   ) -> float:
        """``d u_ext/dW`` at fixed coefficients: zero (``u`` is written in the phase)."""
        return 0.0

    def extreme(self, A: np.ndarray, W: float, p: float, element: int, which: str
                ) -> tuple[float, np.ndarray]:
        """``max`` or ``min`` over a period of ``u = q - E`` of ``element`` and its gradient
        over ``A``: by the envelope theorem ``d u(t*; A)/dA`` at the extremal phase ``t*``,
        which is ``coordinate (x) [1, cos t*, sin t*, ...]`` (``u'(t*) = 0`` removes the
        phase's own variation)."""
        sol = self.solution(A, W, p)
        coeffs = sol.element_u_coefficients(element)
        value, t_star = extremum(coeffs, which)
        row = self.basis.trig_matrix(np.array(t_star))
        coord = np.asarray(sol.system.backlash[element].coordinate, dtype=float)
        return value, np.kron(coord, row)


# -- helpers -----------------------------------------------------------------------------------
def directional_jacobian(jacobian: Callable[[np.ndarray], np.ndarray], A: np.ndarray,
                         d: np.ndarray, rel_step: float = 1e-6) -> np.ndarray:
    """``d J(A + e d)/de`` at ``e = 0`` by a central difference (one pair of Jacobian
    evaluations; the exact dead-zone Jacobian is smooth away from grazing)."""
    norm = float(np.linalg.norm(d))
    if norm == 0.0:
        return np.zeros_like(jacobian(A))
    h = rel_step * max(1.0, float(np.linalg.norm(A))) / norm
    return (jacobian(A + h * d) - jacobian(A - h * d)) / (2.0 * h)


def extremum(real: np.ndarray, which: str) -> tuple[float, float]:
    """``(value, phase)`` of the global ``max`` or ``min`` of a real trigonometric
    polynomial: the best of a dense grid, polished by Newton on ``x'(t) = 0`` within that
    grid cell."""
    if which not in ("max", "min"):
        raise ValueError(f"which: 'max' or 'min' (got {which!r})")
    real = np.asarray(real, dtype=float)
    degree = (real.size - 1) // 2
    if degree == 0:
        return float(real[0]), 0.0
    sign = 1.0 if which == "max" else -1.0
    n_grid = int(2 ** int(np.ceil(np.log2(max(64, 16 * degree)))))
    c = to_complex(real)
    spec = np.zeros(n_grid // 2 + 1, dtype=complex)
    spec[: c.size] = c * n_grid
    x = np.fft.irfft(spec, n_grid)
    k = int(np.argmax(sign * x))
    cell = 2.0 * np.pi / n_grid
    t0 = t = cell * k
    n = np.arange(1, degree + 1)
    a, b = real[1::2], real[2::2]
    for _ in range(12):
        cs, sn = np.cos(n * t), np.sin(n * t)
        d1 = float(np.dot(n, b * cs - a * sn))
        d2 = -float(np.dot(n * n, a * cs + b * sn))
        if d2 == 0.0:
            break
        step = -d1 / d2
        t = float(np.clip(t + step, t0 - cell, t0 + cell))  # stay in the best sample's cell
        if abs(step) < 1e-15:
            break
    value = float(real[0] + np.dot(a, np.cos(n * t)) + np.dot(b, np.sin(n * t)))
    return value, t


__all__ = ["HBFamily", "directional_jacobian", "extremum"]
