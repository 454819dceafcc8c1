"""Newmark with its tangent (variational) map: Poincare samples, waveform samples, deflection
extremes and the largest Lyapunov exponent in one compiled call.

This is the recording half of a bifurcation or basin computation (:mod:`geardyn.analysis`):
the transient is integrated by :func:`geardyn.integrate.newmark.run_newmark`, the recorded
window by :func:`run_tangent`, which runs the same compiled kernel (:mod:`._kernels`, with
its tangent on and the sample record instead of the state record, so the trajectory is the
one of :func:`~geardyn.integrate.newmark.run_newmark`) and, alongside, one tangent vector.

Tangent map. One Newmark step solves ``A_s dx = F + P2 v + M a - K x - sum_e |s_e| k_e load_e
(u_e - s_e b_e)`` for the contact state ``s`` consistent at the new point. The dead zone is
continuous and piecewise linear, so the step is a continuous, piecewise-linear map of the state
``(x, v, a)``; its derivative on the piece of the step's state ``s`` is exact and needs no
saltation matrix (the vector field has no jump at a kink, only its slope changes):

    A_s d(dx) = P2 dv + M da - K dx - sum_e |s_e| k_e(tau_{n+1}) load_e (w_e . dx),
    dv' = (2/dt) d(dx) - dv,   da' = (4/dt^2) d(dx) - (4/dt) dv - da,   dx' = dx + d(dx).

This is the Newmark discretisation of the variational equation ``M y'' + C y' + K y +
sum_e |s_e| k_e load_e (w_e . y) = 0`` linearised with the contact state of the current step.
Used as is in a step where a contact state changes, it would charge the whole step to the new
state: an O(dt) error at every kink, which measured several per cent of the exponent at 800
steps per period and did not converge monotonically. Such a step is therefore cut where the
deflection, interpolated linearly between the step's ends, crosses ``+-b``; each piece is one
Newmark tangent step of its own length in the state of its midpoint (element stiffness
interpolated in time), and at every cut the tangent acceleration restarts from the linearised
equilibrium of the new state (it jumps there; ``y`` and ``y'`` do not). The exponent is then
second order in the step (measured: the same to 1e-4 at 800 and 25 600 steps per period). The
trajectory itself is not changed: it is the plain Newmark one.

The tangent starts along :func:`start_direction` (``(dx, dv)``) with ``da`` from the linearised
equilibrium, is integrated through ``n_warm`` periods to align with the leading direction, and
over each of the ``n_rec`` recorded periods its growth ``|(dx, dv)|`` is logged and it is
renormalised (once per base period: growth or decay over one period stays far inside the
range of a double for any damping met in practice). The largest Lyapunov exponent is
``sum(log_growth) / (n_rec T)`` per unit ``tau`` (``T = 2 pi / W``).

Samples. ``samples_per_period`` (``m``, dividing ``N``) instants per recorded period, at
``tau = k T + j T / m``, of ``q = qvec . x`` and ``dq = qvec . v`` (for the FFT spectrum); the
extremes of every element deflection ``u_e = w_e . x - E_e(tau)`` over every step of the
recorded window (impact regime, :func:`geardyn.harmonic.solution.classify_impact`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from geardyn.errors import IntegrationError, require
from geardyn.integrate._constants import STATUS_OK
from geardyn.integrate.newmark import NewmarkOptions, _Prepared, _run_kernel, prepare
from geardyn.model.system import System


@dataclass(frozen=True)
class TangentRun:
    """What :func:`run_tangent` records over ``n_rec`` base periods.

    ``x_poincare``, ``v_poincare`` (``n_dof x (n_rec + 1)``): the state at every period start
    of the recorded window, its start included. ``q``, ``dq`` (``n_rec * m``): samples of
    ``qvec . x`` and ``qvec . v`` at ``m`` instants per period. ``u_min``, ``u_max``
    (``n_el``): extremes of the element deflections over every step. ``log_growth``
    (``n_rec``): log of the tangent-vector growth over each recorded period (zeros when the
    tangent was not integrated). ``period``: ``T``.
    """

    x_poincare: np.ndarray
    v_poincare: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    u_min: np.ndarray
    u_max: np.ndarray
    log_growth: np.ndarray
    period: float
    samples_per_period: int
    steps: int
    wall_time: float
    stats: dict

    @property
    def lyapunov(self) -> float:
        """Largest Lyapunov exponent per unit ``tau`` (``nan`` without a tangent)."""
        if not self.stats.get("tangent", False) or self.log_growth.size == 0:
            return float("nan")
        return float(np.sum(self.log_growth) / (self.log_growth.size * self.period))

    @property
    def final_state(self) -> tuple[np.ndarray, np.ndarray]:
        return self.x_poincare[:, -1].copy(), self.v_poincare[:, -1].copy()


# ---- Python driver ---------------------------------------------------------------------------


def sample_coordinate(system: System) -> np.ndarray:
    """The sampled coordinate: ``q = w . x`` of the first element, else the first DOF."""
    if system.n_elements:
        return np.ascontiguousarray(system.backlash[0].coordinate, dtype=float)
    e = np.zeros(system.n_dof)
    e[0] = 1.0
    return e


def start_direction(n_dof: int) -> np.ndarray:
    """The unit vector in ``(x, v)`` (``2 n_dof`` components) along which every integrator's
    Lyapunov tangent starts: in no invariant subspace of a symmetric system
    (:func:`._kernel_parts.tangent_start`, the one rule)."""
    from geardyn import aot

    start = aot.module("newmark").tangent_start
    n2 = 2 * int(n_dof)
    return np.array([start(n2, i) for i in range(n2)])


def run_tangent(
    system: System,
    omega: float,
    n_rec: int,
    x0: np.ndarray,
    v0: np.ndarray,
    *,
    samples_per_period: int,
    n_warm: int = 0,
    tangent: bool = True,
    options: NewmarkOptions | None = None,
    prepared: _Prepared | None = None,
    qvec: np.ndarray | None = None,
) -> TangentRun:
    """Integrate ``n_warm + n_rec`` base periods from ``(x0, v0)`` at ``tau = 0`` and record the
    last ``n_rec`` (see :class:`TangentRun` and the module docstring).

    ``samples_per_period`` must divide the step count per period. Raises
    :class:`~geardyn.errors.IntegrationError` on blow-up.
    """
    options = options or NewmarkOptions()
    pr = prepared or prepare(system, omega, options)
    ex = pr.ex
    n, ne = ex.n_dof, ex.n_elements
    m = int(samples_per_period)
    require(m >= 1 and pr.nsp % m == 0, "samples_per_period",
            f"a divisor of the {pr.nsp} steps per period", samples_per_period)
    require(n_rec >= 1 and n_warm >= 0, "n_rec", "an integer >= 1 (n_warm >= 0)", n_rec)
    qv = sample_coordinate(system) if qvec is None else np.ascontiguousarray(qvec, dtype=float)
    x_poi = np.zeros((n, n_rec + 1))
    v_poi = np.zeros((n, n_rec + 1))
    q = np.zeros(n_rec * m)
    dq = np.zeros(n_rec * m)
    u_ext = np.zeros((2, ne))
    log_growth = np.zeros(n_rec)
    counters = np.zeros(3, dtype=np.int64)
    t0 = time.perf_counter()
    status, step = _run_kernel(
        pr, options, x0, v0, int(n_warm), int(n_rec), tangent=bool(tangent),
        x_rec=np.zeros((n, 0)), v_rec=np.zeros((n, 0)), qvec=qv, q_stride=pr.nsp // m,
        q_smp=q, dq_smp=dq, x_poi=x_poi, v_poi=v_poi, u_ext=u_ext, log_growth=log_growth,
        counters=counters)
    wall = time.perf_counter() - t0
    T = 2.0 * np.pi / omega
    if status != STATUS_OK:
        raise IntegrationError(
            f"Newmark solution blew up (|x| > {options.max_abs:g} or non-finite)",
            time=step * pr.dt, where=f"W={omega:.6g}, step {step}, dt={pr.dt:.3g}")
    return TangentRun(
        x_poincare=x_poi, v_poincare=v_poi, q=q, dq=dq, u_min=u_ext[0].copy(),
        u_max=u_ext[1].copy(), log_growth=log_growth, period=float(T),
        samples_per_period=m, steps=int(step), wall_time=wall,
        stats={"state_iterations": int(counters[0]), "fallback_steps": int(counters[1]),
               "unresolved_steps": int(counters[2]), "kernel": pr.kernel,
               "steps_per_period": pr.nsp, "dt": pr.dt, "tangent": bool(tangent)},
    )


__all__ = ["TangentRun", "run_tangent", "sample_coordinate", "start_direction"]
