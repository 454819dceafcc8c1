"""A shooting family over a model parameter ``p``: the protocol of
:mod:`geardyn.continuation.family` (what :mod:`geardyn.continuation.boundaries` needs) with
the orbit's state at ``tau = 0`` as unknowns.

Unknowns ``A = S z``: the state ``z = [x, v]`` with the velocities divided by a fixed
``velocity_scale`` ``nu`` (:class:`~geardyn.shooting.problem.ShootingFrequencyProblem`: the
driver's arclength would otherwise follow the velocities). ``nu`` is one number for the whole
family (the unknowns must mean the same at every ``p``: ``R_p`` is a difference in ``p`` at
fixed ``A``); by default that of the first system built. Then

* ``R = S (P(z) - z)``, ``dR/dA = S (Phi - I) S^-1``, ``dR/dW = S dP/dW`` (exact: the
  one-parameter shooting problem's :meth:`~ShootingFrequencyProblem.evaluate`);
* ``monodromy = dR/dA + I`` (``S Phi S^-1``: the multipliers), ``flip_matrix = dR/dA + 2 I``
  (``Phi + I``, singular at a multiplier ``-1``), ``flip_matrix_dW = jacobian_dW``,
  ``flip_gradient = d(w^T Phi v)/dA`` = the fold's ``(dR_A/de along v)^T w`` (one pair of
  exact monodromies at ``A +- h v``, :func:`~geardyn.continuation.family.directional_jacobian`);
* ``extreme``: the exact extreme of ``u = q - E`` over the shot period
  (:meth:`PeriodicOrbit.extremes`) and, by the envelope theorem, its gradient
  ``c^T Phi(t*, 0) S^-1`` with ``Phi(t*, 0)`` the state transition to the extremal phase
  ``t*`` (the flow's tangent to the last grid point before ``t*``, then the exponentials of
  the contact states between it and ``t*``); ``t*`` by Newton on ``u'`` in the knot interval
  that holds the extreme.

Second derivatives in ``W`` (:meth:`jacobian_dW`, :meth:`extreme_dW`) are central differences
of exact quantities (monodromies, extremes; exact to round-off ``delta ~ 1e-14``) with the
relative step :data:`W_STEP` = ``1e-5``: truncation ``~ (h W)^2 |f'''| / 6 ~ 1e-10``, round-off
``delta / (h W) ~ 1e-9`` of the quantity's scale (the balance ``h ~ delta^(1/3)``; the tests
compare it with a step ten times smaller). Second derivatives in ``A`` are the driver's
directional differences of the exact monodromy.

Not provided: ``exponent_jacobian`` / ``flip_exponent_jacobian`` (the Hill matrix of harmonic
balance); :func:`geardyn.continuation.codim2.point_tests` skips the 1:1 and 1:2 resonance
tests on fold and period-doubling curves of a shooting family (the other codimension-2 tests,
cusps and isolas included, work unchanged). ``stability`` is the orbits' own exact Floquet
multipliers (:func:`geardyn.continuation.twoparameter.continue_boundary` uses it by default).
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from geardyn.cache import lru_get
from geardyn.continuation.family import CACHE_SIZE, directional_jacobian
from geardyn.errors import IntegrationError
from geardyn.integrate.exact import ExactOptions, require_time_invariant
from geardyn.model.system import System
from geardyn.shooting.newton import orbit_from
from geardyn.shooting.orbit import PeriodicOrbit
from geardyn.shooting.problem import (
    ShootingFrequencyProblem,
    default_velocity_scale,
    floquet_of,
)

#: relative step in ``W`` of the second derivatives (module docstring)
W_STEP = 1e-5
#: evaluations kept per family (a corrector iteration revisits its point several times)
EVAL_CACHE = 16


@dataclass
class ShootingFamily:
    """Shooting on the exact Poincare map of ``build(p)`` at base frequency ``W``
    (``periods`` base periods per orbit; module docstring). ``build(p)`` may return a
    gear pair's ``GearSystem`` (its ``system`` is taken). Every system must have
    time-invariant element stiffness (:func:`geardyn.integrate.exact.applies`)."""

    build: Callable[[float], System]
    periods: int = 1
    options: ExactOptions | None = None
    velocity_scale: float | None = None
    #: what the one-line error of a time-varying stiffness names (the study's solver option)
    what: str = "solver shooting"
    other: str = "solver hb"
    systems: OrderedDict = field(default_factory=OrderedDict, repr=False)
    _cache: OrderedDict = field(default_factory=OrderedDict, init=False, repr=False)
    _evals: OrderedDict = field(default_factory=OrderedDict, init=False, repr=False)
    _n_dof: int | None = field(default=None, init=False, repr=False)

    #: the driver's stability function for this family's solutions (exact multipliers)
    stability = staticmethod(floquet_of)
    #: ``R_p`` and ``d(dR/dA)/dp`` by central differences
    #: (:meth:`geardyn.continuation.boundaries.BoundaryProblem.context`: near a grazing the
    #: exact map's second derivatives are large and a forward difference slows Newton down)
    central_p_differences = True

    # -- problems ------------------------------------------------------------------------------
    def system(self, p: float) -> System:
        """``build(p)`` (cached), checked for time-invariant element stiffness."""
        key = float(p)

        def make() -> System:
            sysm = self.build(key)
            sysm = getattr(sysm, "system", sysm)  # a GearSystem carries its System
            require_time_invariant(sysm, self.what, self.other)
            return sysm

        sysm = lru_get(self.systems, key, make, CACHE_SIZE)
        if self._n_dof is None:
            self._n_dof = sysm.n_dof
        if self.velocity_scale is None:
            self.velocity_scale = default_velocity_scale(sysm)
        return sysm

    def problem(self, p: float) -> ShootingFrequencyProblem:
        """The one-parameter (frequency) shooting problem at ``p`` (cached), in this family's
        unknowns (:func:`geardyn.continuation.twoparameter.trace_isola` traces it)."""
        key = float(p)

        def make() -> ShootingFrequencyProblem:
            sysm = self.system(key)  # (sets the velocity scale the problem takes)
            return ShootingFrequencyProblem(sysm, self.periods, self.options,
                                            velocity_scale=self.velocity_scale)

        return lru_get(self._cache, key, make, CACHE_SIZE)

    @property
    def n_dof(self) -> int:
        if self._n_dof is None:
            raise RuntimeError("ShootingFamily: n_dof is known after the first problem is "
                               "built")
        return self._n_dof

    @property
    def n_unknowns(self) -> int:
        return 2 * self.n_dof

    def unknowns(self, state, p: float) -> np.ndarray:
        """The unknowns ``A = S z`` of a state ``z`` (or of an orbit's ``state``)."""
        return self.problem(p).unknowns(state)

    def state(self, A: np.ndarray, p: float) -> np.ndarray:
        return self.problem(p).state(A)

    # -- the periodic residual -------------------------------------------------------------------
    def _run(self, A: np.ndarray, W: float, p: float):
        """``(R, dR/dA, dR/dW, trajectory)`` at ``(A, W, p)``, memoised."""
        A = np.asarray(A, dtype=float)

        def make():
            prob = self.problem(p)
            try:
                R, JA, JW = prob.evaluate(A, W)
            except IntegrationError as exc:  # a corrector trial that blows up: a failed trial
                raise FloatingPointError(str(exc)) from exc
            return R, JA, JW, prob._last[2]

        return lru_get(self._evals, (float(p), float(W), A.tobytes()), make, EVAL_CACHE)

    def evaluate(self, A: np.ndarray, W: float, p: float):
        """``(R, dR/dA, dR/dW)`` at ``(A, W)`` of ``build(p)`` (dense, exact)."""
        R, JA, JW, _ = self._run(A, W, p)
        return R, JA, JW

    def residual(self, A: np.ndarray, W: float, p: float) -> np.ndarray:
        return self._run(A, W, p)[0]

    def scale(self, A: np.ndarray, W: float, p: float) -> float:
        return self.problem(p).scale(A, W)

    def solution(self, A: np.ndarray, W: float, p: float, *, converged: bool = True,
                 iterations: int = 0, residual: float = 0.0, meta: dict | None = None
                 ) -> PeriodicOrbit:
        """The :class:`~geardyn.shooting.orbit.PeriodicOrbit` through the state of ``A``
        (amplitude, exact extremes, multipliers; ``meta`` kept)."""
        prob = self.problem(p)
        traj = self._run(A, W, p)[3]
        return orbit_from(prob.propagator(W), self.periods, prob.state(A), traj,
                          converged=converged, iterations=int(iterations),
                          residual=float(residual), meta=dict(meta or {}))

    def jacobian_dW(self, A: np.ndarray, W: float, p: float) -> np.ndarray:
        """``d(dR/dA)/dW`` by a central difference of the exact monodromy (step
        :data:`W_STEP` ``* W``)."""
        h = W_STEP * abs(W)
        return (self._run(A, W + h, p)[1] - self._run(A, W - h, p)[1]) / (2.0 * h)

    # -- period doubling: Phi + I ------------------------------------------------------------------
    def flip_matrix(self, A: np.ndarray, W: float, p: float) -> np.ndarray:
        """``S (Phi + I) S^-1 = dR/dA + 2 I``: singular at a Floquet multiplier ``-1``."""
        JA = self._run(A, W, p)[1]
        return JA + 2.0 * np.eye(JA.shape[0])

    def flip_matrix_dW(self, A: np.ndarray, W: float, p: float) -> np.ndarray:
        return self.jacobian_dW(A, W, p)

    def flip_gradient(self, A: np.ndarray, W: float, p: float, v: np.ndarray,
                      w: np.ndarray) -> np.ndarray:
        """``d(w^T (Phi + I) v)/dA = (d(dR/dA)/de along v)^T w`` (the symmetry of ``R_AA``:
        one pair of exact monodromies at ``A +- h v``)."""
        D = directional_jacobian(lambda a: self._run(a, W, p)[1], np.asarray(A, float), v)
        return D.T @ w

    # -- Neimark-Sacker: the monodromy ------------------------------------------------------------
    def monodromy(self, A: np.ndarray, W: float, p: float) -> np.ndarray:
        """``S Phi S^-1 = dR/dA + I`` (exact; the multipliers of the orbit)."""
        JA = self._run(A, W, p)[1]
        return JA + np.eye(JA.shape[0])

    # -- grazing: extremes of the gap coordinate --------------------------------------------------
    def half_gap(self, p: float, element: int) -> float:
        return float(self.system(p).backlash[element].half_gap)

    def _extreme_value(self, A: np.ndarray, W: float, p: float, element: int, which: str
                       ) -> float:
        lo, hi = self.solution(A, W, p).extremes(element, "u")
        return hi if which == "max" else lo

    def extreme_dW(self, A: np.ndarray, W: float, p: float, element: int, which: str
                   ) -> float:
        """``d u_ext/dW`` at fixed state: a central difference of the exact extreme (step
        :data:`W_STEP` ``* W``; the orbit moves with ``W`` at fixed ``z``)."""
        h = W_STEP * abs(W)
        return (self._extreme_value(A, W + h, p, element, which)
                - self._extreme_value(A, W - h, p, element, which)) / (2.0 * h)

    def extreme(self, A: np.ndarray, W: float, p: float, element: int, which: str
                ) -> tuple[float, np.ndarray]:
        """``max`` or ``min`` over the shot period of ``u = q - E`` of ``element`` (exact) and
        its gradient over ``A``: ``c^T Phi(t*, 0) S^-1`` at the extremal phase ``t*``
        (envelope theorem: ``u'(t*) = 0``, or ``t*`` at an end of the period)."""
        if which not in ("max", "min"):
            raise ValueError(f"which: 'max' or 'min' (got {which!r})")
        orbit = self.solution(A, W, p)
        lo, hi = orbit.extremes(element, "u")
        value = hi if which == "max" else lo
        t_star = extremal_phase(orbit, element, which)
        phi = transition(orbit, t_star)
        prop = orbit.propagator
        n2 = 2 * self.n_dof
        grad_z = prop._crow[element][:n2] @ phi
        return value, grad_z / self.problem(p)._s


# -- helpers -----------------------------------------------------------------------------------
def extremal_phase(orbit: PeriodicOrbit, element: int, which: str) -> float:
    """The phase ``t*`` in ``[0, period]`` of the ``max``/``min`` of ``u`` of ``element`` over
    the orbit's knots: in every knot interval where ``u'`` changes sign the right way (and the
    two next to the best knot) the extremum of the interval's Taylor polynomial by safeguarded
    Newton on ``u'``; the best of those."""
    prop, knots = orbit.propagator, orbit.knots
    sign = 1.0 if which == "max" else -1.0
    row, drow = prop._crow[element], prop._cdrow[element]
    f = sign * (row @ knots.y)
    df = sign * (drow @ knots.y)
    tau = knots.tau
    kb = int(np.argmax(f))
    best_t, best_f = float(tau[kb]), float(f[kb])
    cand = set(np.flatnonzero((df[:-1] > 0) & (df[1:] <= 0)).tolist())
    cand.update(k for k in (kb - 1, kb) if 0 <= k < tau.size - 1)
    P = prop.taylor_degree
    for k in sorted(cand):
        r = float(tau[k + 1] - tau[k])
        if r <= 0.0 or not (df[k] > 0 >= df[k + 1]):
            continue
        L = prop.generator_cached(knots.s[:, k])
        y0 = knots.y[:, k:k + 1]
        a, b = 0.0, r
        t = 0.5 * r
        for _ in range(60):
            y = _taylor(L, y0, t, P)
            g = sign * float(drow @ y[:, 0])
            if g > 0:
                a = t
            else:
                b = t
            g2 = sign * float(drow @ (L @ y)[:, 0])
            step = -g / g2 if g2 < 0 else np.inf
            if abs(step) <= 1e-15 * r or b - a <= 1e-15 * r:
                break  # converged (t is the last Newton iterate)
            tn = t + step
            t = tn if a < tn < b else 0.5 * (a + b)
        val = sign * float(row @ _taylor(L, y0, t, P)[:, 0])
        if val > best_f:
            best_t, best_f = float(tau[k]) + t, val
    return best_t


def _taylor(L: np.ndarray, Y: np.ndarray, r: float, P: int) -> np.ndarray:
    """``exp(L r) Y`` by its degree-``P`` Taylor polynomial (``r`` at most a grid step)."""
    term = Y.copy()
    acc = Y.copy()
    for k in range(1, P + 1):
        term = (L @ term) * (r / k)
        acc = acc + term
    return acc


def transition(orbit: PeriodicOrbit, t: float) -> np.ndarray:
    """``Phi(t, 0)``: the Jacobian of the state at ``t`` (``0 <= t <= period``) with respect to
    the orbit's state at ``0`` (exact: the flow's tangent over the grid steps before ``t``,
    then the homogeneous exponentials of the contact states between the last grid point and
    ``t``, split at the switching instants; no saltation)."""
    prop = orbit.propagator
    n2 = 2 * orbit.system.n_dof
    k, th = prop._grid(t)
    r = prop._run(orbit.state, 0.0, int(k), tangent=np.eye(n2), store_events=False)
    phi = r["Y"]
    if th == 0.0:
        return phi
    t_k = prop.grid_time(int(k))
    s = np.array(r["s"], dtype=np.int64)
    ev = orbit.events
    sel = np.flatnonzero((ev.tau > t_k) & (ev.tau < t))
    P = prop.taylor_degree  # exp(A_s r) to round-off for r <= h (the grid's rule)
    last = t_k
    for i in sel[np.argsort(ev.tau[sel], kind="stable")]:
        phi = _taylor(prop.generator_cached(s)[:n2, :n2], phi, float(ev.tau[i]) - last, P)
        s[int(ev.element[i])] = int(ev.state[i])
        last = float(ev.tau[i])
    return _taylor(prop.generator_cached(s)[:n2, :n2], phi, t - last, P)


__all__ = ["W_STEP", "ShootingFamily", "extremal_phase", "transition"]
