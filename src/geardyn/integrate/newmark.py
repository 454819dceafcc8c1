"""Newmark average-acceleration integration (``gamma = 1/2``, ``beta = 1/4``), compiled.

Scheme. With ``dt = T / N`` (``T = 2 pi / W`` the base period, ``N = steps_per_period`` an
integer, so every period starts exactly at phase 0) and the increment ``dx = x_{n+1} - x_n``,

    v_{n+1} = (2/dt) dx - v_n,        a_{n+1} = (4/dt^2) dx - (4/dt) v_n - a_n,

and equilibrium at ``tau_{n+1}`` in the contact state ``s`` (``s_e`` in ``{-1, 0, +1}``, on which
the dead zone is linear: ``g(u) = |s| (u - s b)``) gives the linear system

    A_s dx = F_{n+1} + ((4/dt) M + C) v_n + M a_n - K x_n
             - sum_e |s_e| k_e(tau_{n+1}) load_e (u_e - s_e b_e),
    A_s = (4/dt^2) M + (2/dt) C + K + sum_e |s_e| k_e(tau_{n+1}) load_e w_e^T,

with ``u_e = w_e . x_n - E_e(tau_{n+1})``. The increment form keeps the right side free of the
``x / dt^2`` cancellation. The force is piecewise linear, so Newton on it is an iteration on
contact states: start from the previous step's states, solve, classify ``u`` at the new point,
repeat until the states are consistent (within ``state_tol``, which only absorbs rounding at a
kink: ``g`` is continuous). A cycle longer than ``max_state_iterations`` falls back to trying
every state combination (counted in ``stats["fallback_steps"]``; a step where even that finds
no consistent combination takes the least inconsistent one and counts in
``stats["unresolved_steps"]``). The dead zone is continuous, so a kink inside a step costs
``O(dt^2)`` locally and the scheme stays second order overall.

Time dependence. ``F``, ``E_e`` and ``k_e`` are sums over the distinct harmonics ``h_j`` of ``W``;
``exp(i h_j W tau)`` is advanced by one complex multiply per step and reset to exactly 1 at
every period start, so rounding cannot accumulate beyond one period (``N`` multiplies). Every
period therefore sees the same ``N`` values: :func:`prepare` tabulates them once
(``N x (n_dof + n_el [+ n_el])`` numbers, 0.5 MB for the seed pair at 19 956 steps per period)
and a step reads one row.

Cost. With constant element stiffness the ``3**n_el`` matrices ``A_s^-1`` are precomputed and a
step is a few small matrix-vector products; a scalar kernel handles the common 2-DOF,
1-element case. With time-varying stiffness ``A_s`` is assembled and factorised per trial.
The whole run (all periods) is one compiled call: no Python per step, and no call on the
common path of a step (:mod:`._kernels`: the kernel family, shared with :mod:`.tangent`).

Default step. ``N = ceil(800 max(1, H, w_max / W))`` with ``H`` the highest excitation harmonic
(the mesh: 20 for the seed pair with torque fluctuation, 1 without) and ``w_max`` the highest
undamped natural frequency with every element in contact at its peak stiffness: 800 steps in
the period of the fastest time scale, a relative period (phase) error of the trapezoidal rule of
``(2 pi / 800)^2 / 12 ~ 5e-6`` per cycle.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from geardyn import aot
from geardyn.errors import IntegrationError, require
from geardyn.integrate._constants import STATUS_OK
from geardyn.integrate._excitation import Excitation
from geardyn.integrate.response import RawRun, RecordPlan
from geardyn.model.system import System

#: the compiled kernels (ahead of time where installed, else JIT: :mod:`geardyn.aot`)
_NK = aot.lazy("newmark")

#: steps in the period of the fastest time scale (see module docstring)
STEPS_PER_FASTEST_PERIOD = 800

#: largest number of state combinations for which inverses are precomputed
_MAX_PRECOMPUTED_ENTRIES = 2_000_000

@dataclass(frozen=True)
class NewmarkOptions:
    """Options of the Newmark integrator.

    ``steps_per_period``: steps per base period ``T`` (default :func:`default_steps_per_period`).
    ``state_tol``: slack in ``u`` when checking a contact state (default
    ``1e-12 max(1, b_e)``). ``max_state_iterations``: contact-state iterations per step before
    the fallback. ``max_abs``: blow-up threshold on ``|x_i|`` (non-finite values always count).
    ``kernel``: ``auto`` (scalar 2-DOF kernel when it applies), ``generic`` or ``scalar2``.
    """

    steps_per_period: int | None = None
    state_tol: float | None = None
    max_state_iterations: int = 20
    max_abs: float = 1e12
    kernel: str = "auto"

    def __post_init__(self) -> None:
        if self.steps_per_period is not None:
            n = self.steps_per_period
            require(isinstance(n, int | np.integer) and not isinstance(n, bool) and n >= 2,
                    "steps_per_period", "an integer >= 2", n)
        if self.state_tol is not None:
            require(math.isfinite(self.state_tol) and self.state_tol >= 0, "state_tol",
                    "a finite number >= 0", self.state_tol)
        require(self.max_state_iterations >= 1, "max_state_iterations", ">= 1",
                self.max_state_iterations)
        require(self.max_abs > 0, "max_abs", "> 0", self.max_abs)
        require(self.kernel in ("auto", "generic", "scalar2"), "kernel",
                "one of auto, generic, scalar2", self.kernel)


def highest_natural_frequency(system: System) -> float:
    """Highest undamped natural frequency, every element in contact at its peak stiffness."""
    K = np.array(system.stiffness, dtype=float)
    for e in system.backlash:
        peak = e.stiffness * (1.0 + sum(math.hypot(t.cos, t.sin) for t in e.stiffness_variation))
        K = K + peak * np.outer(e.load, e.coordinate)
    lam = np.linalg.eigvals(np.linalg.solve(system.mass, K))
    return float(np.sqrt(np.max(np.abs(lam)))) if lam.size else 0.0


def default_steps_per_period(system: System, omega: float) -> int:
    """``ceil(800 max(1, H, w_max / W))`` steps per base period (module docstring)."""
    fastest = max(1.0, float(system.max_harmonic()), highest_natural_frequency(system) / omega)
    return int(math.ceil(STEPS_PER_FASTEST_PERIOD * fastest))


# ---- Python driver ---------------------------------------------------------------------------


@dataclass(frozen=True)
class _Prepared:
    """Everything the kernels need for one (system, W, N)."""

    ex: Excitation
    nsp: int
    dt: float
    M: np.ndarray
    C: np.ndarray
    K: np.ndarray
    Minv: np.ndarray
    P2: np.ndarray
    A0: np.ndarray
    Ainv: np.ndarray
    varying: bool
    rot_c: np.ndarray
    rot_s: np.ndarray
    state_tol: np.ndarray
    kernel: str
    #: forcing, offsets (and varying stiffness) at the end of each step of a period
    table: np.ndarray


def _array(a) -> np.ndarray:
    """A writable, C-contiguous float64 copy of ``a``."""
    return np.array(a, dtype=float, order="C")


def prepare(system: System, omega: float, options: NewmarkOptions) -> _Prepared:
    """Matrices, inverses per contact state and the excitation table for ``system`` at ``W``."""
    ex = Excitation.from_system(system, omega)
    nsp = options.steps_per_period or default_steps_per_period(system, omega)
    T = 2.0 * np.pi / omega
    dt = T / nsp
    # writable copies, like every array the kernels get: a read-only array is another numba
    # type, so it would compile (and cache) the kernel once more
    M = _array(system.mass)
    C = _array(system.damping)
    K = _array(system.stiffness)
    n, ne = ex.n_dof, ex.n_elements
    A0 = (4.0 / dt**2) * M + (2.0 / dt) * C + K
    varying = ex.varying_stiffness or 3**ne * n * n > _MAX_PRECOMPUTED_ENTRIES
    if varying:
        Ainv = np.zeros((1, n, n))
    else:
        Ainv = np.empty((3**ne, n, n))
        for idx in range(3**ne):
            A = A0.copy()
            for e in range(ne):
                s = (idx // 3**e) % 3 - 1
                if s != 0:
                    A += ex.k0[e] * np.outer(ex.load[e], ex.coord[e])
            Ainv[idx] = np.linalg.inv(A)
    phase = 2.0 * np.pi * ex.harmonics / nsp
    rot_c, rot_s = np.cos(phase), np.sin(phase)
    tol = (np.full(ne, float(options.state_tol)) if options.state_tol is not None
           else 1e-12 * np.maximum(1.0, ex.gap))
    scalar_ok = n == 2 and ne == 1 and not varying
    kernel = options.kernel
    if kernel == "auto":
        kernel = "scalar2" if scalar_ok else "generic"
    require(kernel != "scalar2" or scalar_ok, "kernel",
            "generic unless the system has 2 DOF, 1 element and constant stiffness", kernel)
    table = _NK.excitation_table(int(nsp), rot_c, rot_s, ex.F0, ex.Fc, ex.Fs, ex.E0, ex.Ec, ex.Es,
                             ex.k0, ex.Kc, ex.Ks, bool(varying))
    return _Prepared(ex, int(nsp), float(dt), M, C, K, np.linalg.inv(M),
                     (4.0 / dt) * M + C, A0, Ainv, bool(varying), rot_c, rot_s, tol, kernel,
                     table)


def _run_kernel(pr: _Prepared, options: NewmarkOptions, x0: np.ndarray, v0: np.ndarray,
               n_warm: int, n_rec: int, *, tangent: bool = False, rec_start: int = 0,
               rec_stride: int = 1, x_rec: np.ndarray, v_rec: np.ndarray,
               qvec: np.ndarray, q_stride: int, q_smp: np.ndarray, dq_smp: np.ndarray,
               x_poi: np.ndarray, v_poi: np.ndarray, u_ext: np.ndarray,
               log_growth: np.ndarray, counters: np.ndarray) -> tuple[int, int]:
    """One call of the kernel of ``pr.kernel`` (arguments: :mod:`._kernels`); returns
    ``(status, steps)``."""
    ex = pr.ex
    x0 = _array(x0)
    v0 = _array(v0)
    common = (pr.table, pr.state_tol, int(options.max_state_iterations), float(options.max_abs))
    records = (int(rec_start), int(rec_stride), x_rec, v_rec, _array(qvec), int(q_stride), q_smp,
               dq_smp, x_poi, v_poi, u_ext, log_growth, counters)
    if pr.kernel == "scalar2":
        kernel = _NK.tangent_2dof if tangent else _NK.newmark_2dof
        return kernel(x0, v0, pr.dt, pr.nsp, int(n_warm), int(n_rec), pr.M, pr.C, pr.K, pr.Minv,
                      pr.P2, pr.Ainv, ex.load, ex.coord, ex.k0, ex.gap, *common, *records)
    kernel = _NK.tangent_any if tangent else _NK.newmark_any
    return kernel(x0, v0, pr.dt, pr.nsp, int(n_warm), int(n_rec), pr.M, pr.C, pr.K, pr.Minv,
                  pr.P2, pr.A0, pr.Ainv, pr.varying, ex.load, ex.coord, ex.k0, ex.gap, *common,
                  *records)


def run_newmark(
    system: System,
    omega: float,
    n_periods: int,
    x0: np.ndarray,
    v0: np.ndarray,
    plan: RecordPlan,
    options: NewmarkOptions | None = None,
    prepared: _Prepared | None = None,
    period_offset: int = 0,
) -> RawRun:
    """Integrate ``n_periods`` base periods from ``(x0, v0)`` at ``tau = 0``.

    ``plan`` says which step indices to store (the Poincare samples at every period start
    are always stored). Raises :class:`IntegrationError` on blow-up or non-finite values;
    its ``time`` counts ``period_offset`` earlier periods (a run continued in pieces).
    """
    options = options or NewmarkOptions()
    pr = prepared or prepare(system, omega, options)
    ex = pr.ex
    n = ex.n_dof
    x_rec = np.zeros((n, plan.count))
    v_rec = np.zeros((n, plan.count))
    x_poi = np.zeros((n, n_periods + 1))
    v_poi = np.zeros((n, n_periods + 1))
    counters = np.zeros(3, dtype=np.int64)
    none = np.zeros(0)
    t0 = time.perf_counter()
    status, step = _run_kernel(
        pr, options, x0, v0, 0, int(n_periods), rec_start=plan.start, rec_stride=plan.stride,
        x_rec=x_rec, v_rec=v_rec, qvec=np.zeros(n), q_stride=pr.nsp, q_smp=none, dq_smp=none,
        x_poi=x_poi, v_poi=v_poi, u_ext=np.zeros((2, ex.n_elements)), log_growth=none,
        counters=counters)
    wall = time.perf_counter() - t0
    if n_periods == 0:  # no period, no recorded window: the start is the only Poincare sample
        x_poi[:, 0], v_poi[:, 0] = x0, v0
    if status != STATUS_OK:
        raise IntegrationError(
            f"Newmark solution blew up (|x| > {options.max_abs:g} or non-finite)",
            time=period_offset * 2.0 * np.pi / omega + step * pr.dt,
            where=f"W={omega:.6g}, step {step}, dt={pr.dt:.3g}")
    tau = plan.times(pr.nsp, 2.0 * np.pi / omega)
    return RawRun(
        tau=tau, x=x_rec, v=v_rec, x_poincare=x_poi, v_poincare=v_poi, steps=int(step),
        wall_time=wall,
        stats={"state_iterations": int(counters[0]), "fallback_steps": int(counters[1]),
               "unresolved_steps": int(counters[2]), "kernel": pr.kernel,
               "steps_per_period": pr.nsp, "dt": pr.dt},
    )


__all__ = [
    "NewmarkOptions",
    "default_steps_per_period",
    "highest_natural_frequency",
    "prepare",
    "run_newmark",
]
