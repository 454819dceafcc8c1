"""Floquet stability of harmonic-balance solutions from the monodromy matrix.

A perturbation ``y = [dx, dv]`` of the periodic solution ``x(tau)`` obeys the variational
equation ``y' = A(tau) y`` with

    A(tau) = [[0, I], [-M^-1 (K + sum_e chi_e(tau) k_e(tau) load_e w_e^T), -M^-1 C]]

where ``chi_e = g'(u_e)`` is ``1`` in contact (``|u_e| > b_e``) and ``0`` in the gap. The
dead zone ``g`` is continuous, so the vector field is continuous and the state transition
matrix needs no saltation (jump) matrices at the switching instants: only ``A`` jumps.

With constant element stiffness ``A`` is constant between switching instants, so the
monodromy ``Phi(T) = prod_k expm(A_k dtau_k)`` is exact (``method="exact"``): the only
approximation left is that the switching instants are those of the truncated HB solution.
With a time-varying stiffness each contact interval is integrated by a sixth-order Magnus
scheme (``method="integrate"``), which reduces to the same exact exponential when ``A`` is
constant and conserves ``det Phi`` (Liouville) to round-off in either case.

Forced (non-autonomous) systems have no trivial multiplier ``+1``, so a solution is
asymptotically stable when every multiplier lies strictly inside the unit circle.

Accuracy. The monodromy is exact *for the HB approximant*; against the true periodic orbit
(Newton shooting on the equations of motion) its multipliers carry the truncation error of
the orbit, whose switching instants are off by about ``N^-3`` (1-DOF oscillator of the
tests: 2.6e-5 at ``N = 40``, 3.4e-6 at 80, 4.2e-7 at 160). Hill's method on the same HB
Jacobian (:mod:`geardyn.stability.hill`) is closer to the true orbit at equal ``N``
(8e-7, 8e-8, 2e-9: the Galerkin eigenvalue errors partly cancel those of the orbit) but
costs 20-40 times more.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from geardyn.errors import ConfigError
from geardyn.harmonic.basis import evaluate, trig_terms_to_real
from geardyn.harmonic.exact import ContactSegments
from geardyn.harmonic.solution import PeriodicSolution
from geardyn.model.system import System

METHODS = ("auto", "exact", "integrate")

#: default margin below 1 that the largest multiplier modulus must keep to count as stable
STABILITY_TOL = 1e-8

#: Magnus steps per shortest time scale (fastest stiffness harmonic or fastest linear mode)
DEFAULT_STEPS_PER_CYCLE = 32

_SQRT15 = float(np.sqrt(15.0))
#: three-point Gauss-Legendre nodes on [0, 1] (the sixth-order Magnus scheme samples A there)
_GAUSS3 = np.array([0.5 - _SQRT15 / 10.0, 0.5, 0.5 + _SQRT15 / 10.0])


# -- contact schedule ---------------------------------------------------------------------------
@dataclass(frozen=True)
class ContactSchedule:
    """Contact state of every element on the intervals of one period ``[0, T]`` in ``tau``.

    ``breaks`` are ``0 = tau_0 < tau_1 < ... < tau_K = T`` (all switching instants of all
    elements, merged); ``chi[k, e]`` is ``1.0`` when element ``e`` is in contact on
    ``[tau_k, tau_{k+1}]`` and ``0.0`` in the gap.
    """

    breaks: np.ndarray
    chi: np.ndarray

    @property
    def durations(self) -> np.ndarray:
        b = self.breaks
        return b[1:] - b[:-1]  # np.diff, without its wrapper

    @property
    def n_intervals(self) -> int:
        return int(self.chi.shape[0])


def element_segments(solution: PeriodicSolution, index: int) -> ContactSegments:
    """Exact contact segments (in the basis phase ``t``) of element ``index`` (computed once
    per solution: :meth:`PeriodicSolution.contact_segments`)."""
    return solution.contact_segments(index)


def _state_at(seg: ContactSegments, phases: np.ndarray) -> np.ndarray:
    """Contact state of ``seg`` at ``phases`` in ``[0, 2 pi)`` (segments wrap past ``2 pi``)."""
    idx = np.searchsorted(seg.starts, phases, side="right") - 1
    # before the first switch we are still in the last segment, which wraps around 2 pi
    idx = np.where(idx < 0, seg.starts.size - 1, idx)
    return seg.states[idx]


def contact_schedule(solution: PeriodicSolution, min_gap: float = 1e-13) -> ContactSchedule:
    """Merge the switching instants of all elements into one schedule over ``[0, T]``.

    Instants closer than ``min_gap * T`` are merged: the interval between them carries no
    weight in the product of exponentials and would only add round-off.
    """
    system = solution.system
    nu = solution.basis.frequency(solution.omega)
    period = solution.period
    if system.n_elements == 1 and not system.backlash[0].is_linear:
        from geardyn.harmonic import kernels

        kn = kernels.select(solution.basis.n_harmonics)
        seg = element_segments(solution, 0)
        taus, chi = kn.schedule_single(np.asarray(seg.starts, dtype=float),
                                       np.asarray(seg.states, dtype=np.int8), float(nu),
                                       float(period), float(min_gap))
        return ContactSchedule(breaks=taus, chi=chi)
    segments: list[ContactSegments | None] = []
    switches = [np.array([0.0, period])]
    for i, e in enumerate(system.backlash):
        if e.is_linear:  # slope 1 everywhere: no switching, nothing to locate
            segments.append(None)
            continue
        seg = element_segments(solution, i)
        segments.append(seg)
        if seg.starts.size > 1:  # a lone segment (no crossing) starts at 0 by convention
            switches.append(np.mod(seg.starts, 2.0 * np.pi) / nu)
    taus = np.sort(np.concatenate(switches))
    taus = taus[(taus >= 0.0) & (taus <= period)]
    keep = np.concatenate([[True], np.diff(taus) > min_gap * period])
    taus = taus[keep]
    taus[-1] = period  # the last kept instant may be a switch within min_gap of T
    if taus.size < 2:
        taus = np.array([0.0, period])
    mid_phase = np.mod(0.5 * (taus[:-1] + taus[1:]) * nu, 2.0 * np.pi)
    chi = np.ones((taus.size - 1, system.n_elements))
    for i, seg in enumerate(segments):
        if seg is not None:
            chi[:, i] = (_state_at(seg, mid_phase) != 0).astype(float)
    return ContactSchedule(breaks=taus, chi=chi)


# -- the variational matrix ------------------------------------------------------------------
def _element_stiffness_terms(system: System) -> list[tuple[np.ndarray, float, tuple]]:
    """``(load w^T, k0, variation terms)`` of every element."""
    return [
        (np.outer(e.load, e.coordinate), e.stiffness, e.stiffness_variation)
        for e in system.backlash
    ]


def element_stiffness(system: System, index: int, omega: float, tau: np.ndarray) -> np.ndarray:
    """``k_e(tau) = k0 (1 + sum_j c_j cos(h_j W tau) + s_j sin(h_j W tau))`` at ``tau``."""
    e = system.backlash[index]
    tau = np.asarray(tau, dtype=float)
    coef = trig_terms_to_real(e.stiffness_variation, 1)
    coef[0] += 1.0
    return e.stiffness * evaluate(coef, omega * tau)


def variational_matrices(
    system: System, omega: float, chi: np.ndarray, tau: np.ndarray
) -> np.ndarray:
    """``A(tau)`` (shape ``tau.shape + (2n, 2n)``) for contact indicators ``chi`` (per element).

    ``chi`` has shape ``tau.shape + (n_elements,)`` or ``(n_elements,)`` (broadcast).
    """
    n = system.n_dof
    tau = np.asarray(tau, dtype=float)
    chi = np.broadcast_to(np.asarray(chi, dtype=float), tau.shape + (system.n_elements,))
    minv = np.linalg.inv(system.mass)
    K = np.broadcast_to(np.asarray(system.stiffness), tau.shape + (n, n)).copy()
    for i, (lw, _, _) in enumerate(_element_stiffness_terms(system)):
        k = element_stiffness(system, i, omega, tau) * chi[..., i]
        K += k[..., None, None] * lw
    A = np.zeros(tau.shape + (2 * n, 2 * n))
    A[..., :n, n:] = np.eye(n)
    A[..., n:, :n] = -minv @ K
    A[..., n:, n:] = -minv @ system.damping
    return A


def has_stiffness_variation(system: System) -> bool:
    return any(e.stiffness_variation and e.stiffness != 0.0 for e in system.backlash)


# -- propagators -------------------------------------------------------------------------------
def _chain(factors: np.ndarray) -> np.ndarray:
    """``F_K ... F_2 F_1`` for a stack ``factors[k] = F_{k+1}`` (applied in order)."""
    out = factors[0]
    for f in factors[1:]:
        out = f @ out
    return out


def _exact_factors(system: System, omega: float, schedule: ContactSchedule) -> np.ndarray:
    """``expm(A_k dtau_k)`` of every interval (``A`` constant there)."""
    n2 = 2 * system.n_dof
    out = np.empty((schedule.n_intervals, n2, n2))
    # A depends only on the contact state: one eigendecomposition per distinct state, then
    # exp(A dt) = V exp(L dt) V^-1 per interval (expm per interval costs 10-100x more);
    # an ill-conditioned eigenbasis (near-defective A) falls back to expm. With constant
    # element stiffness A does not depend on W either, so the states' matrices and
    # decompositions are kept per system and reused at every point of a branch.
    states = _state_cache(system) if not has_stiffness_variation(system) else {}
    durations = schedule.durations
    chi = np.asarray(schedule.chi, dtype=float)
    groups: dict[bytes, list[int]] = {}
    for k in range(chi.shape[0]):
        groups.setdefault(chi[k].tobytes(), []).append(k)
    for key, idx in groups.items():
        entry = states.get(key)
        if entry is None:
            A = variational_matrices(system, omega, chi[idx[0]], np.zeros(()))
            entry = states[key] = (A, _eigen_decomposition(A))
        A, dec = entry
        if dec is None:
            import scipy.linalg

            for k in idx:
                out[k] = scipy.linalg.expm(A * durations[k])
        else:  # every interval of this state at once
            lam, V, Vi = dec
            expo = np.exp(np.multiply.outer(durations[idx], lam))
            out[idx] = np.real((V[None] * expo[:, None, :]) @ Vi)
    return out


#: per system (by identity, a few at a time): contact state -> (A, eigendecomposition)
_STATE_CACHE: dict[int, tuple[System, dict]] = {}
_STATE_CACHE_SIZE = 16


def _state_cache(system: System) -> dict:
    entry = _STATE_CACHE.get(id(system))
    if entry is None or entry[0] is not system:
        if len(_STATE_CACHE) >= _STATE_CACHE_SIZE:
            _STATE_CACHE.pop(next(iter(_STATE_CACHE)))
        entry = _STATE_CACHE[id(system)] = (system, {})
    return entry[1]


def _single_element_states(system: System) -> tuple | None:
    """``(lam, V, V^-1)`` of the open (``chi = 0``) then the closed (``chi = 1``) state of
    a one-element system with constant stiffness (six arrays, kept with the system's
    states), ``None`` when either eigenbasis is ill-conditioned."""
    states = _state_cache(system)
    entry = states.get("single")
    if entry is None:
        decs = []
        for chi in (0.0, 1.0):
            key = np.array([chi]).tobytes()
            if key not in states:
                A = variational_matrices(system, 0.0, np.array([chi]), np.zeros(()))
                states[key] = (A, _eigen_decomposition(A))
            decs.append(states[key][1])
        entry = states["single"] = (() if any(d is None for d in decs) else
                                    tuple(np.ascontiguousarray(a, dtype=complex)
                                          for d in decs for a in d))
    return entry or None


def _single_element_monodromy(solution: PeriodicSolution, min_gap: float = 1e-13
                              ) -> np.ndarray | None:
    """The exact monodromy of a one-element system with constant stiffness in one kernel
    call (:func:`contact_schedule` and :func:`_exact_factors` chained, the same steps);
    ``None`` where that does not apply (several elements, a linear element, stiffness
    variation, an ill-conditioned eigenbasis: the general path)."""
    system = solution.system
    if (system.n_elements != 1 or system.backlash[0].is_linear
            or has_stiffness_variation(system)):
        return None
    dec = _single_element_states(system)
    if dec is None:
        return None
    from geardyn.harmonic import kernels

    kn = kernels.select(solution.basis.n_harmonics)
    seg = element_segments(solution, 0)
    return kn.monodromy_single(np.asarray(seg.starts, dtype=float),
                               np.asarray(seg.states, dtype=np.int8),
                               float(solution.basis.frequency(solution.omega)),
                               float(solution.period), float(min_gap), *dec)


def _eigen_decomposition(A: np.ndarray) -> tuple | None:
    """``(lam, V, V^-1)`` of ``A``, or ``None`` when the eigenbasis is ill-conditioned."""
    lam, V = np.linalg.eig(A)
    return (lam, V, np.linalg.inv(V)) if np.linalg.cond(V) < 1e6 else None


def _commutator(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return a @ b - b @ a


def magnus6_generators(A1: np.ndarray, A2: np.ndarray, A3: np.ndarray, h: np.ndarray
                       ) -> np.ndarray:
    """Sixth-order Magnus generator ``Omega`` from ``A`` at the three Gauss nodes of a step.

    Blanes, Casas & Ros (2000): ``a1 = h A2``, ``a2 = sqrt(15) h (A3 - A1)/3``,
    ``a3 = 10 h (A3 - 2 A2 + A1)/3``, ``C1 = [a1, a2]``, ``C2 = -[a1, 2 a3 + C1]/60``,
    ``Omega = a1 + a3/12 + [-20 a1 - a3 + C1, a2 + C2]/240``. Exactly ``h A`` when ``A``
    is constant; the commutators are traceless, so ``det expm(Omega)`` is exact too.
    """
    h = np.asarray(h)[..., None, None]
    a1 = h * A2
    a2 = (_SQRT15 / 3.0) * h * (A3 - A1)
    a3 = (10.0 / 3.0) * h * (A3 - 2.0 * A2 + A1)
    c1 = _commutator(a1, a2)
    c2 = -_commutator(a1, 2.0 * a3 + c1) / 60.0
    return a1 + a3 / 12.0 + _commutator(-20.0 * a1 - a3 + c1, a2 + c2) / 240.0


def _fastest_rate(system: System, omega: float) -> float:
    """Largest angular rate in ``A(tau)``: stiffness harmonics and linear modes (any contact)."""
    rate = 0.0
    for e in system.backlash:
        for t in e.stiffness_variation:
            rate = max(rate, t.harmonic * omega)
    n_e = system.n_elements
    for chi in (np.zeros(n_e), np.ones(n_e)):
        A = variational_matrices(system, omega, chi, np.zeros(()))
        rate = max(rate, float(np.max(np.abs(np.linalg.eigvals(A)))))
    return rate


def _magnus_factors(
    system: System, omega: float, schedule: ContactSchedule, steps_per_cycle: int
) -> np.ndarray:
    """Magnus step propagators over every interval, each interval split into equal steps."""
    h_max = 2.0 * np.pi / (steps_per_cycle * max(_fastest_rate(system, omega), 1e-300))
    d = schedule.durations
    steps = np.maximum(1, np.ceil(d / h_max)).astype(int)
    h = np.repeat(d / steps, steps)
    interval = np.repeat(np.arange(d.size), steps)
    within = np.concatenate([np.arange(m) for m in steps])
    t0 = schedule.breaks[interval] + within * h
    chi = schedule.chi[interval]
    nodes = t0[:, None] + h[:, None] * _GAUSS3[None, :]
    A = variational_matrices(system, omega, chi[:, None, :], nodes)
    omega_k = magnus6_generators(A[:, 0], A[:, 1], A[:, 2], h)
    import scipy.linalg

    return scipy.linalg.expm(omega_k)


def monodromy(
    solution: PeriodicSolution,
    method: str = "auto",
    *,
    steps_per_cycle: int = DEFAULT_STEPS_PER_CYCLE,
) -> np.ndarray:
    """Monodromy matrix ``Phi(T)`` (``2n x 2n``, state ``[x, x']`` in ``tau``) of ``solution``.

    ``method``: ``"exact"`` (product of matrix exponentials; needs constant element
    stiffness), ``"integrate"`` (sixth-order Magnus steps, at least ``steps_per_cycle`` per
    shortest time scale, split at the switching instants) or ``"auto"`` (``exact`` when the
    stiffness is constant, else ``integrate``).
    """
    if method not in METHODS:
        raise ConfigError(f"method: must be one of {', '.join(METHODS)} (got {method!r})")
    if steps_per_cycle < 1:
        raise ConfigError(f"steps_per_cycle: must be an integer >= 1 (got {steps_per_cycle!r})")
    system = solution.system
    varying = has_stiffness_variation(system)
    if method == "auto":
        method = "integrate" if varying else "exact"
    if method == "exact" and varying:
        raise ConfigError(
            "method: 'exact' needs constant element stiffness (this system has a "
            "stiffness_variation); use 'integrate' or 'auto'"
        )
    if method == "exact":
        phi = _single_element_monodromy(solution)
        if phi is not None:
            return phi
    schedule = contact_schedule(solution)
    if method == "exact":
        factors = _exact_factors(system, solution.omega, schedule)
    else:
        factors = _magnus_factors(system, solution.omega, schedule, steps_per_cycle)
    return _chain(factors)


# -- Floquet multipliers -----------------------------------------------------------------------
@dataclass(frozen=True)
class FloquetResult:
    """Floquet multipliers of a periodic solution.

    ``multipliers`` are the eigenvalues of the monodromy, sorted by modulus (descending);
    ``stable`` is ``max_modulus < 1 - tol`` (forced systems have no trivial multiplier, so
    every multiplier must lie inside the unit circle). ``det`` is ``det(monodromy)`` and
    ``det_liouville`` its exact value ``exp(-trace(M^-1 C) T)`` (Liouville's formula), a
    check of the computation.
    """

    multipliers: np.ndarray
    max_modulus: float
    stable: bool
    monodromy: np.ndarray
    det: float
    det_liouville: float
    period: float
    method: str
    tol: float = STABILITY_TOL

    @property
    def exponents(self) -> np.ndarray:
        """Floquet exponents ``log(mu)/T`` (principal branch: ``|Im| <= pi/T``)."""
        return np.log(self.multipliers.astype(complex)) / self.period

    @property
    def liouville_error(self) -> float:
        """``|det - det_liouville| / det_liouville``."""
        return abs(self.det - self.det_liouville) / self.det_liouville

    @property
    def leading_kind(self) -> str:
        """Where the largest multiplier sits: ``real+``, ``real-`` or ``complex``.

        For an unstable solution this is the kind of instability lost through the unit
        circle: ``real+`` (fold / pitchfork), ``real-`` (period doubling), ``complex``
        (Neimark-Sacker, quasi-periodic motion).
        """
        return multiplier_kind(self.multipliers[0])


def multiplier_kind(mu: complex, rtol: float = 1e-7) -> str:
    """``real+``, ``real-`` or ``complex`` for a multiplier (``|Im| <= rtol |mu|`` is real)."""
    mu = complex(mu)
    if abs(mu.imag) <= rtol * max(abs(mu), 1e-300):
        return "real+" if mu.real >= 0 else "real-"
    return "complex"


def sort_by_modulus(values: np.ndarray) -> np.ndarray:
    """Sorted by modulus, descending; ties broken by argument so the order is reproducible."""
    values = np.asarray(values, dtype=complex)
    order = np.lexsort((-np.angle(values), -np.abs(values)))
    return values[order]


def liouville_determinant(system: System, period: float) -> float:
    """``exp(-trace(M^-1 C) T)``: the exact ``det`` of the monodromy (Liouville)."""
    states = _state_cache(system)
    trace = states.get("trace")
    if trace is None:
        trace = states["trace"] = np.trace(np.linalg.solve(system.mass, system.damping))
    return float(np.exp(-trace * period))


def floquet(
    solution: PeriodicSolution,
    method: str = "auto",
    *,
    tol: float = STABILITY_TOL,
    steps_per_cycle: int = DEFAULT_STEPS_PER_CYCLE,
) -> FloquetResult:
    """Floquet multipliers and stability of ``solution`` (see :func:`monodromy`)."""
    if not solution.converged:
        warnings.warn(
            f"floquet: the solution at W={solution.omega:.6g} did not converge "
            f"(residual {solution.residual:.3e}); its multipliers are not meaningful",
            stacklevel=2,
        )
    resolved = method
    if method == "auto":
        resolved = "integrate" if has_stiffness_variation(solution.system) else "exact"
    phi = monodromy(solution, resolved, steps_per_cycle=steps_per_cycle)
    mu = sort_by_modulus(np.linalg.eigvals(phi))
    mu = real_if_close(mu)
    max_mod = float(np.abs(mu[0]))
    return FloquetResult(
        multipliers=mu,
        max_modulus=max_mod,
        stable=bool(max_mod < 1.0 - tol),
        monodromy=phi,
        det=float(np.linalg.det(phi)),
        det_liouville=liouville_determinant(solution.system, solution.period),
        period=solution.period,
        method=resolved,
        tol=tol,
    )


def real_if_close(mu: np.ndarray, rtol: float = 1e-12) -> np.ndarray:
    """Drop round-off imaginary parts (``|Im| <= rtol |mu|``); the dtype stays complex."""
    mu = mu.copy()
    real = np.abs(mu.imag) <= rtol * np.maximum(np.abs(mu), 1e-300)
    mu[real] = mu[real].real
    return mu
