"""Accurate reference integration: ``solve_ivp`` restarted at every kink of the dead zone.

Between kinks every element stays in one contact state ``s_e`` in ``{-1, 0, +1}`` and the
equations are linear with smooth (trigonometric) coefficients, so a high-order method meets
its tolerance without fighting a discontinuous derivative. Each piece is integrated with the
state frozen; terminal events at ``u_e = +-b_e`` (with the crossing direction that leaves the
current state) end it, the state of the element that fired is switched, and integration
restarts from the event point. An element with ``b = 0`` is linear and has no events. Every
base period is its own run ending exactly at ``tau = (k+1) T``, so the Poincare samples are
solver end points, not interpolated.

Slow (Python right-hand side) and meant for validation. Limitation: a crossing pair inside
one solver step (a graze shorter than the step) is not seen; at ``rtol ~ 1e-11`` the steps
are short enough that this has not been an issue in the cases tested.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp

from geardyn.errors import IntegrationError, require
from geardyn.integrate._excitation import Excitation
from geardyn.integrate.response import RawRun, RecordPlan
from geardyn.model.system import System

SOLVERS = ("DOP853", "Radau")


@dataclass(frozen=True)
class ReferenceOptions:
    """Options of the reference integrator.

    ``solver``: ``DOP853`` (explicit, 8th order) or ``Radau`` (implicit, analytic Jacobian).
    ``rtol``, ``atol``: solver tolerances. ``max_events_per_period``: guard against chatter
    (a state switching without progress). ``max_abs``: blow-up threshold on ``|x|, |v|``.
    """

    solver: str = "DOP853"
    rtol: float = 1e-11
    atol: float = 1e-12
    max_events_per_period: int = 10_000
    max_abs: float = 1e12

    def __post_init__(self) -> None:
        require(self.solver in SOLVERS, "solver", f"one of {', '.join(SOLVERS)}", self.solver)
        require(math.isfinite(self.rtol) and 0 < self.rtol < 1, "rtol", "in (0, 1)", self.rtol)
        require(math.isfinite(self.atol) and self.atol > 0, "atol", "> 0", self.atol)
        require(self.max_events_per_period >= 1, "max_events_per_period", ">= 1",
                self.max_events_per_period)


class _Model:
    """Right-hand side, Jacobian and kink events of the system frozen in a contact state."""

    def __init__(self, system: System, omega: float):
        self.ex = Excitation.from_system(system, omega)
        self.n = system.n_dof
        self.Minv = np.linalg.inv(system.mass)
        self.MC = self.Minv @ system.damping
        self.K = np.array(system.stiffness, dtype=float)
        self.outer = np.array([np.outer(l, w) for l, w in zip(self.ex.load, self.ex.coord,
                                                              strict=True)])

    def element_u(self, t: float, x: np.ndarray) -> np.ndarray:
        return self.ex.coord @ x - self.ex.offset(t)

    def element_du(self, t: float, v: np.ndarray) -> np.ndarray:
        return self.ex.coord @ v - self.ex.offset_rate(t)

    def rhs(self, s: np.ndarray):
        ex, n, Minv, MC, K = self.ex, self.n, self.Minv, self.MC, self.K
        active = np.abs(s).astype(float)
        shift = s * ex.gap
        if not ex.varying_stiffness:
            return self._affine_rhs(active, shift)

        def fun(t: float, y: np.ndarray) -> np.ndarray:
            x, v = y[:n], y[n:]
            c, sn = ex.trig(t)
            F = ex.F0 + ex.Fc @ c + ex.Fs @ sn
            E = ex.E0 + ex.Ec @ c + ex.Es @ sn
            k = ex.k0 * (1.0 + ex.Kc @ c + ex.Ks @ sn)
            g = active * k * (ex.coord @ x - E - shift)
            f = F - K @ x - ex.load.T @ g
            return np.concatenate([v, Minv @ f - MC @ v])

        return fun

    def _affine_rhs(self, active: np.ndarray, shift: np.ndarray):
        """The same right-hand side for constant element stiffness, written as ``y' = A y +
        b0 + Bc cos + Bs sin`` (the state frozen): a few array operations a call instead of a
        dozen (the solver calls it about 15 times a step)."""
        ex, n = self.ex, self.n
        D = (active * ex.k0)[:, None] * ex.load  # row e: |s_e| k0_e load_e
        A = np.zeros((2 * n, 2 * n))
        A[:n, n:] = np.eye(n)
        A[n:, :n] = -self.Minv @ (self.K + D.T @ ex.coord)
        A[n:, n:] = -self.MC
        b0 = np.concatenate([np.zeros(n), self.Minv @ (ex.F0 + D.T @ (ex.E0 + shift))])
        Bc = np.vstack([np.zeros((n, ex.Fc.shape[1])), self.Minv @ (ex.Fc + D.T @ ex.Ec)])
        Bs = np.vstack([np.zeros((n, ex.Fs.shape[1])), self.Minv @ (ex.Fs + D.T @ ex.Es)])
        rates = ex.harmonics * ex.omega

        def fun(t: float, y: np.ndarray) -> np.ndarray:
            arg = rates * t
            return A @ y + b0 + Bc @ np.cos(arg) + Bs @ np.sin(arg)

        return fun

    def jac(self, s: np.ndarray):
        ex, n = self.ex, self.n
        active = np.abs(s).astype(float)

        def jac(t: float, y: np.ndarray) -> np.ndarray:
            c, sn = ex.trig(t)
            k = ex.k0 * (1.0 + ex.Kc @ c + ex.Ks @ sn)
            Ks = self.K + np.tensordot(active * k, self.outer, axes=(0, 0))
            J = np.zeros((2 * n, 2 * n))
            J[:n, n:] = np.eye(n)
            J[n:, :n] = -self.Minv @ Ks
            J[n:, n:] = -self.MC
            return J

        return jac

    def events(self, s: np.ndarray) -> tuple[list, list[tuple[int, int]]]:
        """Terminal events leaving state ``s`` and, per event, ``(element, new state)``."""
        ex, n = self.ex, self.n
        funcs: list = []
        targets: list[tuple[int, int]] = []

        def make(e: int, level: float, direction: float):
            def ev(t: float, y: np.ndarray) -> float:
                c, sn = ex.trig(t)
                E = ex.E0[e] + ex.Ec[e] @ c + ex.Es[e] @ sn
                return float(ex.coord[e] @ y[:n] - E - level)

            ev.terminal = True
            ev.direction = direction
            return ev

        for e in range(ex.n_elements):
            b = ex.gap[e]
            if b == 0.0:
                continue  # g(u) = u: linear, no kink (and a kink on each side would be one)
            if s[e] == 0:
                funcs.append(make(e, b, 1.0))
                targets.append((e, 1))
                funcs.append(make(e, -b, -1.0))
                targets.append((e, -1))
            elif s[e] > 0:
                funcs.append(make(e, b, -1.0))
                targets.append((e, 0))
            else:
                funcs.append(make(e, -b, 1.0))
                targets.append((e, 0))
        return funcs, targets

    def classify(self, t: float, x: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Contact states at a point; a tie ``u = +-b`` is broken by the sign of ``du/dt``."""
        u = self.element_u(t, x)
        du = self.element_du(t, v)
        b = self.ex.gap
        s = np.where(u > b, 1, np.where(u < -b, -1, 0))
        s = np.where((u == b) & (du > 0), 1, s)
        s = np.where((u == -b) & (du < 0), -1, s)
        s = np.where(b == 0.0, 1, s)  # no gap: g(u) = u, the state +1 everywhere
        return s.astype(np.int64)


def run_reference(
    system: System,
    omega: float,
    n_periods: int,
    x0: np.ndarray,
    v0: np.ndarray,
    plan: RecordPlan,
    steps_per_period: int,
    options: ReferenceOptions | None = None,
    period_offset: int = 0,
) -> RawRun:
    """Integrate ``n_periods`` periods from ``(x0, v0)`` at ``tau = 0``; record per ``plan``.

    ``plan`` indexes the grid ``tau_i`` of ``steps_per_period`` points per period (the same
    grid as Newmark's, so the two compare point by point); states there come from the
    solver's dense output. An :class:`IntegrationError`'s ``time`` counts ``period_offset``
    earlier periods (a run continued in pieces).
    """
    options = options or ReferenceOptions()
    model = _Model(system, omega)
    n = system.n_dof
    T = 2.0 * np.pi / omega
    rec_tau = plan.times(steps_per_period, T)
    x_rec = np.zeros((n, plan.count))
    v_rec = np.zeros((n, plan.count))
    x_poi = np.zeros((n, n_periods + 1))
    v_poi = np.zeros((n, n_periods + 1))
    y = np.concatenate([np.asarray(x0, dtype=float), np.asarray(v0, dtype=float)])
    x_poi[:, 0], v_poi[:, 0] = y[:n], y[n:]
    ptr = 0
    if plan.count and rec_tau[0] == 0.0:
        x_rec[:, 0], v_rec[:, 0] = y[:n], y[n:]
        ptr = 1
    s = model.classify(0.0, y[:n], y[n:])
    nfev = njev = n_events = n_segments = 0
    cache: dict[tuple[int, ...], tuple] = {}
    t_off = period_offset * T
    t0 = time.perf_counter()
    for p in range(n_periods):
        t, t_end = p * T, (p + 1) * T
        events_here = 0
        while True:
            key = tuple(int(k) for k in s)
            if key not in cache:
                evs, targets = model.events(s)
                cache[key] = (model.rhs(s), model.jac(s), evs, targets)
            fun, jac, evs, targets = cache[key]
            kw = {"jac": jac} if options.solver == "Radau" else {}
            sol = solve_ivp(fun, (t, t_end), y, method=options.solver, rtol=options.rtol,
                            atol=options.atol, events=evs or None, dense_output=True, **kw)
            n_segments += 1
            nfev += sol.nfev
            njev += sol.njev
            if sol.status < 0:
                raise IntegrationError(f"reference solver failed: {sol.message}", time=t_off + t,
                                       where=f"W={omega:.6g}")
            if sol.status == 1:  # an event ended the piece
                fired = [(sol.t_events[k][0], k) for k in range(len(evs))
                         if sol.t_events[k].size]
                t_new = min(f[0] for f in fired)
                y_new = sol.y_events[min(fired)[1]][0]
            else:
                fired = []
                t_new, y_new = t_end, sol.y[:, -1]
            # dense output for the recorded instants inside (t, t_new]
            hi = np.searchsorted(rec_tau, t_new, side="right")
            if hi > ptr:
                ys = sol.sol(rec_tau[ptr:hi])
                x_rec[:, ptr:hi], v_rec[:, ptr:hi] = ys[:n], ys[n:]
                if rec_tau[hi - 1] == t_new:  # an end point: the solver's own value
                    x_rec[:, hi - 1], v_rec[:, hi - 1] = y_new[:n], y_new[n:]
                ptr = hi
            if not (np.all(np.isfinite(y_new)) and np.max(np.abs(y_new)) <= options.max_abs):
                raise IntegrationError(
                    f"reference solution blew up (|y| > {options.max_abs:g} or non-finite)",
                    time=t_off + t_new, where=f"W={omega:.6g}")
            t, y = t_new, np.array(y_new)
            if not fired:
                break
            s = s.copy()
            for te, k in fired:
                if te == t_new:
                    e, new = targets[k]
                    s[e] = new
            n_events += 1
            events_here += 1
            if events_here > options.max_events_per_period:
                raise IntegrationError(
                    f"more than {options.max_events_per_period} contact events in one period "
                    "(chatter)", time=t_off + t, where=f"W={omega:.6g}")
        x_poi[:, p + 1], v_poi[:, p + 1] = y[:n], y[n:]
    wall = time.perf_counter() - t0
    return RawRun(
        tau=rec_tau, x=x_rec, v=v_rec, x_poincare=x_poi, v_poincare=v_poi, steps=int(nfev),
        wall_time=wall,
        stats={"rhs_evaluations": int(nfev), "jacobian_evaluations": int(njev),
               "events": int(n_events), "segments": int(n_segments),
               "solver": options.solver, "rtol": options.rtol, "atol": options.atol},
    )
