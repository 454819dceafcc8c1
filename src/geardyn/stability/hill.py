"""Hill's method: Floquet exponents from the harmonic-balance Jacobian.

A perturbation ``y = exp(lambda tau) p(t)`` (``p`` periodic in the basis phase
``t = nu tau``, coefficients ``P`` in the HB basis) of the periodic solution satisfies

    (J_A + lambda (2 nu M (x) D + C (x) I) + lambda^2 M (x) I) P = 0

with ``J_A = dR/dA`` the HB Jacobian (``K_m`` of seed Eq. 14; ``D`` the derivative matrix;
``(x)`` the Kronecker product in the DOF-major layout of the residual). The quadratic
eigenproblem is solved through its companion linearisation. Each true exponent appears
with all its copies ``lambda + i k nu`` (same multiplier ``exp(lambda T)``); truncation makes
the outer copies inaccurate, so the ``2n`` exponents whose eigenvectors are centred on the
low harmonics are kept (``selection="centroid"``), or those closest to the real axis
(``selection="imag"``, cheaper: no eigenvectors). Copies of one exponent are never kept
twice (a period-doubling multiplier has two equally central copies ``+-i nu/2``), and a
multiplier left without a conjugate partner is made real (:func:`snap_unpaired`).

Accuracy and cost. The stiffness ``k g'(u)`` jumps at the switching instants, so its
Fourier coefficients decay only like ``1/k``; even so the multipliers converge like about
``N^-3`` to those of the exact monodromy of the same HB orbit, and faster than that to
those of the true orbit (see :mod:`geardyn.stability.floquet`). The dense eigenproblem of
size ``2 n (2N+1)`` dominates the cost: 10-25 ms per point for the test systems against
0.3-1.2 ms for :func:`geardyn.stability.floquet.floquet`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from geardyn.errors import ConfigError
from geardyn.harmonic.basis import HarmonicBasis
from geardyn.harmonic.residual import HBProblem, derivative_matrix
from geardyn.harmonic.solution import PeriodicSolution
from geardyn.stability.floquet import STABILITY_TOL, multiplier_kind, real_if_close

SELECTIONS = ("centroid", "imag")


@dataclass(frozen=True)
class HillResult:
    """Floquet exponents and multipliers of a periodic solution by Hill's method.

    ``exponents``: the ``2n`` selected exponents ``lambda`` (``|Im|`` about ``<= nu/2``),
    ordered like ``multipliers = exp(lambda T)`` (modulus descending). ``stable`` is
    ``max_modulus < 1 - tol``. ``spectrum`` holds all ``2 n (2N+1)`` Hill eigenvalues.
    """

    exponents: np.ndarray
    multipliers: np.ndarray
    max_modulus: float
    stable: bool
    period: float
    n_harmonics: int
    selection: str
    spectrum: np.ndarray
    tol: float = STABILITY_TOL
    method: str = "hill"

    @property
    def leading_kind(self) -> str:
        """``real+``, ``real-`` or ``complex`` for the largest multiplier (see FloquetResult)."""
        return multiplier_kind(self.multipliers[0])


def hill_matrices(
    problem: HBProblem, A: np.ndarray, omega: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(Delta0, Delta1, Delta2)`` of the quadratic eigenproblem at coefficients ``A``."""
    _, JA, _, _ = problem.evaluate(A, omega)
    s = problem.system
    nu = problem.basis.frequency(omega)
    eye = np.eye(problem.basis.size)
    D = derivative_matrix(problem.basis)
    delta1 = 2.0 * nu * np.kron(s.mass, D) + np.kron(s.damping, eye)
    delta2 = np.kron(s.mass, eye)
    return JA, delta1, delta2


def _companion(delta0: np.ndarray, delta1: np.ndarray, delta2: np.ndarray) -> np.ndarray:
    """First companion form ``[[0, I], [-D2^-1 D0, -D2^-1 D1]]`` (``M`` is positive definite)."""
    m = delta0.shape[0]
    top = np.hstack([np.zeros((m, m)), np.eye(m)])
    rhs = np.linalg.solve(delta2, np.hstack([delta0, delta1]))
    return np.vstack([top, -rhs])


def eigenvector_centroids(vectors: np.ndarray, n_dof: int, n_harmonics: int) -> np.ndarray:
    """Mean harmonic index (power-weighted, two-sided ``e^{ikt}`` basis) of each eigenvector.

    ``vectors`` columns are eigenvectors of the companion form; only their displacement
    half ``P`` is used. A shift ``lambda -> lambda + i m nu`` shifts the centroid by ``-m``.
    """
    m = n_dof * (2 * n_harmonics + 1)
    P = vectors[:m].T.reshape(-1, n_dof, 2 * n_harmonics + 1)
    a, b = P[..., 1::2], P[..., 2::2]
    power_pos = np.sum(np.abs(0.5 * (a - 1j * b)) ** 2, axis=1)  # e^{+ikt}
    power_neg = np.sum(np.abs(0.5 * (a + 1j * b)) ** 2, axis=1)  # e^{-ikt}
    power0 = np.sum(np.abs(P[..., 0]) ** 2, axis=1)
    k = np.arange(1, n_harmonics + 1)
    total = power0 + power_pos.sum(axis=1) + power_neg.sum(axis=1)
    return ((power_pos - power_neg) @ k) / np.maximum(total, 1e-300)


def select_exponents(
    eigenvalues: np.ndarray, score: np.ndarray, count: int, nu: float, rtol: float = 1e-3
) -> np.ndarray:
    """The ``count`` eigenvalues of smallest ``score``, skipping copies ``lambda + i k nu``.

    Two eigenvalues are copies when they differ by ``i k nu`` with an integer ``k != 0``
    to within ``rtol * nu``. A generous ``rtol`` is harmless: if a genuine conjugate pair
    ``sigma +- i (nu/2 - eps)`` is taken for copies, the next candidate is its other copy
    ``sigma +- i (nu/2 + eps)``, which gives the same multiplier.
    """
    chosen: list[complex] = []
    for i in np.argsort(score, kind="stable"):
        lam = complex(eigenvalues[i])
        if not np.isfinite(lam):
            continue
        duplicate = False
        for c in chosen:
            diff = lam - c
            k = round(diff.imag / nu)
            if k != 0 and abs(diff - 1j * k * nu) <= rtol * nu:
                duplicate = True
                break
        if not duplicate:
            chosen.append(lam)
        if len(chosen) == count:
            break
    return np.array(chosen, dtype=complex)


def snap_unpaired(exponents: np.ndarray, period: float, rtol: float = 1e-3) -> np.ndarray:
    """Make the multipliers closed under conjugation, as those of a real monodromy are.

    A real multiplier ``mu < 0`` comes from exponents ``sigma + i (k + 1/2) nu``; truncation
    moves them off those lines by a little, so ``exp(lambda T)`` gets a small imaginary part
    and no conjugate partner. A multiplier without a partner (within ``rtol |mu|``) is
    therefore real: its exponent's imaginary part is snapped to the nearest multiple of
    ``nu/2 = pi/T``. Genuine complex pairs keep their (approximate) partner and are unchanged.
    """
    lam = np.array(exponents, dtype=complex)
    mu = np.exp(lam * period)
    half = np.pi / period  # nu/2
    paired = np.zeros(lam.size, dtype=bool)
    for i in range(lam.size):
        if paired[i] or mu[i].imag == 0.0:
            continue
        dist = np.abs(mu - np.conj(mu[i]))
        dist[i] = np.inf
        dist[paired] = np.inf
        j = int(np.argmin(dist)) if lam.size > 1 else i
        if j != i and dist[j] <= rtol * max(abs(mu[i]), 1e-300):
            paired[[i, j]] = True
        else:
            lam[i] = lam[i].real + 1j * half * np.round(lam[i].imag / half)
    return lam


def hill(
    solution: PeriodicSolution,
    n_harmonics: int | None = None,
    *,
    selection: str = "centroid",
    tol: float = STABILITY_TOL,
) -> HillResult:
    """Floquet multipliers of ``solution`` by Hill's method.

    ``n_harmonics`` sizes the Hill matrix (default: the solution's basis); a larger value
    pads the solution with zero harmonics, so the switching instants stay those of the
    solution and only the truncation of the perturbation changes (a smaller one truncates
    the solution too). ``selection``: ``centroid`` or ``imag`` (module docstring).
    """
    if selection not in SELECTIONS:
        raise ConfigError(
            f"selection: must be one of {', '.join(SELECTIONS)} (got {selection!r})"
        )
    system = solution.system
    n = system.n_dof
    N = solution.basis.n_harmonics if n_harmonics is None else int(n_harmonics)
    if N < 1:
        raise ConfigError(f"n_harmonics: must be an integer >= 1 (got {n_harmonics!r})")
    basis = HarmonicBasis(N, solution.basis.subharmonic)
    coef = np.zeros((n, basis.size))
    m = min(basis.size, solution.coefficients.shape[1])
    coef[:, :m] = solution.coefficients[:, :m]
    problem = HBProblem(system, basis, method="exact")
    companion = _companion(*hill_matrices(problem, coef.ravel(), solution.omega))
    nu = basis.frequency(solution.omega)
    if selection == "centroid":
        lam, vec = np.linalg.eig(companion)
        score = np.abs(eigenvector_centroids(vec, n, N))
    else:
        lam = np.linalg.eigvals(companion)
        score = np.abs(lam.imag)
    chosen = snap_unpaired(select_exponents(lam, score, 2 * n, nu), solution.period)
    period = solution.period
    mu = real_if_close(np.exp(chosen * period))
    order = np.lexsort((-np.angle(mu), -np.abs(mu)))  # the order of sort_by_modulus
    max_mod = float(np.abs(mu[order[0]]))
    return HillResult(
        exponents=chosen[order],
        multipliers=mu[order],
        max_modulus=max_mod,
        stable=bool(max_mod < 1.0 - tol),
        period=period,
        n_harmonics=N,
        selection=selection,
        spectrum=lam,
        tol=tol,
    )
