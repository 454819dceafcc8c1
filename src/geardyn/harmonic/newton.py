"""Newton-Raphson (IHBM) solve of one periodic steady state (seed Eq. 11-18).

Each iteration solves ``K_m dA = -R`` (seed Eq. 18 with ``dW = 0``) with the analytic
Jacobian and takes the step, halved while the residual norm does not decrease
(backtracking). Stagnation and divergence are detected and reported with the residual.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from geardyn.errors import ConvergenceError, require
from geardyn.harmonic.basis import HarmonicBasis, default_harmonics
from geardyn.harmonic.residual import METHODS, HBProblem
from geardyn.harmonic.solution import PeriodicSolution
from geardyn.model.contact import contact_states
from geardyn.model.system import System
from geardyn.status import Outcome, Status


@dataclass(frozen=True)
class HBOptions:
    """Algorithm options of the harmonic-balance solver.

    ``tol``: convergence when ``max|R| <= tol * scale`` (scale = largest forcing or linear
    force coefficient). ``max_iterations``: Newton iterations. ``method``: ``exact`` or
    ``aft``. ``aft_samples``: samples per period for AFT (default from the harmonics).
    ``homotopy``: when Newton from the static state fails, grow the excitation from zero by
    arclength continuation (its iterations are added to ``iterations``); the homotopy is a
    continuation, so it is applied by :func:`geardyn.continuation.start.solve_periodic` (the
    public ``geardyn.solve_periodic``), not by this module's Newton solver.
    ``shooting_start``: there, before the homotopy, start from the exact periodic orbit found
    by shooting when the element stiffness is time-invariant (its Fourier coefficients are
    the HB solution to the truncation error, so Newton converges in a few steps).
    """

    tol: float = 1e-10
    max_iterations: int = 60
    method: str = "exact"
    aft_samples: int | None = None
    max_halvings: int = 30
    homotopy: bool = True
    shooting_start: bool = True

    def __post_init__(self) -> None:
        require(np.isfinite(self.tol) and 0 < self.tol < 1, "tol", "in (0, 1)", self.tol)
        require(self.max_iterations >= 1, "max_iterations", ">= 1", self.max_iterations)
        require(self.method in METHODS, "method", f"one of {', '.join(METHODS)}", self.method)
        if self.aft_samples is not None:
            require(self.aft_samples >= 3, "aft_samples", ">= 3", self.aft_samples)


@dataclass(frozen=True)
class NewtonResult(Outcome):
    """Outcome of :func:`newton`: the last iterate and why it stopped (:mod:`geardyn.status`)."""

    A: np.ndarray
    converged: bool
    iterations: int
    residual: float  # relative max-norm
    history: tuple[float, ...]
    message: str
    status: Status = Status.SUCCESS


#: what to try when the harmonic-balance Newton fails, by the way it failed
HINTS = {
    Status.MAX_ITERATIONS: "raise solver.max_iterations or start closer (a continuation, or "
                           "a shooting orbit as initial guess)",
    Status.STAGNATED: "more harmonics (--harmonics), the other dead-zone method (--method), or "
                      "a better start (continuation from a converged point)",
    Status.SINGULAR: "a nearby frequency (this may be a bifurcation point) or more harmonics",
    Status.NONFINITE: "check the parameters (overflowing coefficients) or lower the frequency",
}


def _result(A, converged, it, norm, history, status: Status, text: str) -> NewtonResult:
    message = text if converged else f"{text}; try {HINTS.get(status, 'a better start')}"
    return NewtonResult(A, converged, it, norm, tuple(history), message,
                        Status.SUCCESS if converged else status)


def newton(
    fun,
    A0: np.ndarray,
    scale_fun,
    tol: float,
    max_iterations: int,
    max_halvings: int = 30,
) -> NewtonResult:
    """Damped Newton on ``fun(A) -> (R, J)``; the residual measured relative to ``scale_fun(A)``."""
    A = np.array(A0, dtype=float)
    R, J = fun(A)
    norm = _rel(R, scale_fun(A))
    history = [norm]
    if not np.isfinite(norm):
        return _result(A, False, 0, norm, history, Status.NONFINITE,
                       "non-finite residual at start")
    it = 0
    stall = 0
    while norm > tol and it < max_iterations:
        it += 1
        try:
            dA = J.solve(-R) if hasattr(J, "solve") else np.linalg.solve(J, -R)
        except np.linalg.LinAlgError:
            if hasattr(J, "solve"):
                return _result(A, False, it, norm, history, Status.SINGULAR,
                               "singular Jacobian")
            dA = np.linalg.lstsq(J, -R, rcond=None)[0]
        if not np.all(np.isfinite(dA)):
            return _result(A, False, it, norm, history, Status.SINGULAR, "singular Jacobian")
        lam = 1.0
        for _ in range(max_halvings):
            At = A + lam * dA
            Rt, Jt = fun(At)
            nt = _rel(Rt, scale_fun(At))
            if np.isfinite(nt) and nt < norm * (1.0 - 1e-4 * lam) or nt <= tol:
                break
            lam *= 0.5
        else:
            return _result(A, False, it, norm, history, Status.STAGNATED,
                           "line search failed (no decrease along the Newton step)")
        A, R, J = At, Rt, Jt
        stall = stall + 1 if nt > 0.9 * norm else 0
        norm = nt
        history.append(norm)
        if stall >= 8:
            return _result(A, False, it, norm, history, Status.STAGNATED, "stagnated")
    ok = norm <= tol
    return _result(A, ok, it, norm, history, Status.MAX_ITERATIONS,
                   "converged" if ok else "maximum number of iterations reached")


def _rel(R: np.ndarray, scale: float) -> float:
    return float(np.max(np.abs(R)) / scale) if R.size else 0.0


def default_basis(system: System, n_harmonics: int | None = None, subharmonic: int = 1
                  ) -> HarmonicBasis:
    """Basis with ``n_harmonics`` (default :func:`~geardyn.harmonic.basis.default_harmonics`,
    the rule the command line uses too)."""
    if n_harmonics is None:
        n_harmonics = default_harmonics(system, subharmonic)
    return HarmonicBasis(n_harmonics, subharmonic)


def static_guess(problem: HBProblem, omega: float) -> np.ndarray:
    """Mean (static) equilibrium under the mean forcing, embedded in the basis.

    Solved as the harmonic balance with ``N = 0``: the averaged piecewise-linear problem.
    The first Newton step of the full problem from here is the linearised response in the
    static contact state.
    """
    s = problem.system
    p0 = HBProblem(s, HarmonicBasis(0, problem.basis.subharmonic), method="exact")
    A = np.zeros(problem.n_unknowns)
    n = s.n_dof

    def fun(a):
        R, J, _, _ = p0.evaluate(a, omega)
        return R, J

    best = None
    for a0 in _contact_state_guesses(s, p0.forcing(omega)):
        res = newton(fun, a0, lambda a: p0.scale(a, omega), 1e-12, 50)
        if best is None or res.residual < best.residual:
            best = res
        if res.converged:
            break
    A.reshape(n, -1)[:, 0] = best.A
    return A


def _contact_state_guesses(system: System, force0: np.ndarray) -> list[np.ndarray]:
    """Static solutions of every contact-state combination that is self-consistent.

    Each element is assumed on its drive flank, back flank or separated; the mean problem
    is then linear. Consistent combinations come first; the piecewise-linear Newton that
    follows polishes them (offset and stiffness harmonics couple into the mean).
    """
    elements = system.backlash
    consistent, others = [], []
    for states in contact_states(len(elements), limit=81):
        K = np.array(system.stiffness)
        rhs = np.array(force0, dtype=float)
        for st, e in zip(states, elements, strict=True):
            if st:
                K = K + e.stiffness * np.outer(e.load, e.coordinate)
                e0 = sum(t.cos for t in e.offset if t.harmonic == 0)
                rhs = rhs + e.stiffness * e.load * (e0 + st * e.half_gap)
        try:
            x = np.linalg.solve(K, rhs)
        except np.linalg.LinAlgError:
            continue
        ok = True
        for st, e in zip(states, elements, strict=True):
            u = e.coordinate @ x - sum(t.cos for t in e.offset if t.harmonic == 0)
            ok &= (u > e.half_gap) if st == 1 else (u < -e.half_gap) if st == -1 else (
                abs(u) <= e.half_gap)
        (consistent if ok else others).append(x)
    return consistent + others + [np.zeros(system.n_dof)]


def solve_periodic(
    system: System,
    omega: float,
    basis: HarmonicBasis | int | None = None,
    options: HBOptions | None = None,
    initial: np.ndarray | PeriodicSolution | None = None,
    *,
    raise_on_failure: bool = True,
    fallback: Callable[..., NewtonResult | None] | None = None,
) -> PeriodicSolution:
    """Periodic steady state of ``system`` at base frequency ``W = omega`` by IHBM.

    ``basis`` is a :class:`HarmonicBasis` or a harmonic count. ``initial`` is a coefficient
    array ``(n_dof, 2N+1)`` (or a previous solution, or anything with ``fourier(N)`` such as a
    shooting orbit, re-sized to this basis); by default the static equilibrium. ``fallback``
    ``(system, basis, omega, A0, options)`` is tried when Newton from the static state fails
    (:func:`geardyn.continuation.start.solve_periodic` passes the excitation homotopy).
    Raises :class:`ConvergenceError` with the residual if Newton fails, unless
    ``raise_on_failure=False``, in which case the solution has ``converged=False``, its
    ``status`` and a ``message`` that says what to try.
    """
    require(np.isfinite(omega) and omega > 0, "omega", "a finite number > 0", omega)
    options = options or HBOptions()
    if not isinstance(basis, HarmonicBasis):
        basis = default_basis(system, basis)
    problem = HBProblem(system, basis, method=options.method, aft_samples=options.aft_samples)
    missing = problem.truncated_forcing_harmonics()
    if missing:
        warnings.warn(
            f"harmonics: {basis.n_harmonics} harmonics cannot represent forcing harmonic(s) "
            f"{missing} of the base frequency; raise --harmonics",
            stacklevel=2,
        )
    if initial is None:
        A0 = static_guess(problem, omega)
    else:
        A0 = resize_coefficients(initial, system.n_dof, basis).ravel()
    res = _newton_on(problem, omega, A0, options)
    if not res.converged and initial is None and fallback is not None:
        res = fallback(system, basis, omega, A0, options) or res
    sol = PeriodicSolution(
        system=system,
        omega=float(omega),
        basis=basis,
        coefficients=problem.split(res.A).copy(),
        converged=res.converged,
        iterations=res.iterations,
        residual=res.residual,
        method=options.method,
        history=res.history,
        meta={"message": res.message, "status": res.status.value,
              "aft_samples": problem.aft_samples},
    )
    if not res.converged and raise_on_failure:
        raise ConvergenceError(
            f"harmonic balance did not converge ({res.message})",
            residual=res.residual,
            iterations=res.iterations,
            where=f"W={omega:.6g}",
        )
    return sol


#: above this many harmonics the Woodbury solve beats the dense LU (measured in
#: benchmarks/bench_hb.py)
STRUCTURED_MIN_HARMONICS = 40


def _newton_on(problem: HBProblem, omega: float, A0: np.ndarray, options: HBOptions
               ) -> NewtonResult:
    structured = (problem.basis.n_harmonics >= STRUCTURED_MIN_HARMONICS
                  and problem.system.n_elements >= 1
                  and problem.system.n_elements < problem.system.n_dof)

    def fun(a):
        if structured:
            return problem.evaluate_structured(a, omega)
        R, J, _, _ = problem.evaluate(a, omega)
        return R, J

    return newton(fun, A0, lambda a: problem.scale(a, omega), options.tol,
                  options.max_iterations, options.max_halvings)


def resize_coefficients(
    initial: np.ndarray | PeriodicSolution, n_dof: int, basis: HarmonicBasis
) -> np.ndarray:
    """Coefficients re-sized (truncated or zero-padded) to ``basis``; subharmonic-aware."""
    if not isinstance(initial, PeriodicSolution | np.ndarray) and hasattr(initial, "fourier"):
        # e.g. a shooting orbit of period subharmonic x T: its exact Fourier coefficients
        initial = initial.fourier(basis.n_harmonics)
    if isinstance(initial, PeriodicSolution):
        src = np.asarray(initial.coefficients)
        ratio = basis.subharmonic // initial.basis.subharmonic
        if ratio > 1:  # harmonic n of the old basis is harmonic n*ratio of the new one
            n_old = (src.shape[1] - 1) // 2
            out = np.zeros((n_dof, 2 * n_old * ratio + 1))
            out[:, 0] = src[:, 0]
            for n in range(1, n_old + 1):
                out[:, 2 * n * ratio - 1] = src[:, 2 * n - 1]
                out[:, 2 * n * ratio] = src[:, 2 * n]
            src = out
    else:
        src = np.asarray(initial, dtype=float).reshape(n_dof, -1)
    out = np.zeros((n_dof, basis.size))
    m = min(src.shape[1], basis.size)
    out[:, :m] = src[:, :m]
    return out
