"""Harmonic-balance residual and Jacobians (seed Eq. 10, 14, 18-19).

With ``t = nu tau`` (``nu = W/s`` the basis frequency) the system reads
``nu^2 M x_tt + nu C x_t + K x + f_nl(x, t) = F(t)`` (seed Eq. 10). With ``x = S A``
(seed Eq. 13, DOF-major ``A = [A_1; A_2; ...]``) the Galerkin residual, divided by the
norms of the basis functions (so each row is one Fourier coefficient), is

    R(A, W) = L(W) A + F_nl(A) - P(W)

``-R`` is the right side ``R_m1 A0 + R_m2`` of seed Eq. 18, ``dR/dA`` is ``K_m`` and
``dR/dW`` is the ``R_m3`` term. The residual knows nothing of who drives it (Newton,
continuation, a closing equation).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from geardyn.errors import ConfigError
from geardyn.harmonic import aft, exact
from geardyn.harmonic.basis import (
    HarmonicBasis,
    real_product_matrix,
    to_real,
    trig_terms_to_real,
)
from geardyn.model.system import System

METHODS = ("exact", "aft")


def derivative_matrix(basis: HarmonicBasis) -> np.ndarray:
    """``D`` with ``coef(dx/dt) = D coef(x)``: ``cos n <- n b_n``, ``sin n <- -n a_n``."""
    D = np.zeros((basis.size, basis.size))
    n = np.arange(1, basis.n_harmonics + 1)
    D[2 * n - 1, 2 * n] = n
    D[2 * n, 2 * n - 1] = -n
    return D


def default_aft_samples(n_harmonics: int, degree: int) -> int:
    """Power of two with at least ``8 max(N, degree of u) + 2`` samples (kinks alias badly)."""
    need = 8 * max(n_harmonics, degree, 4) + 2
    return int(2 ** int(np.ceil(np.log2(need))))


@dataclass
class ElementData:
    """One backlash element in the basis: coordinate, load, offset and stiffness coefficients."""

    coordinate: np.ndarray
    load: np.ndarray
    half_gap: float
    offset: np.ndarray  # real coefficients of E(t), degree >= N
    stiffness: np.ndarray  # real coefficients of k(t)


@dataclass
class HBProblem:
    """The harmonic-balance equations of a :class:`System` in a :class:`HarmonicBasis`.

    ``method`` is ``"exact"`` (segment-wise closed-form Galerkin integrals, no sampling
    error) or ``"aft"`` (FFT with ``aft_samples`` samples per period).
    """

    system: System
    basis: HarmonicBasis
    method: str = "exact"
    aft_samples: int | None = None
    elements: list[ElementData] = field(init=False)
    root_grid: int = field(init=False)

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise ConfigError(f"method: must be one of {', '.join(METHODS)} (got {self.method!r})")
        s = self.basis.subharmonic
        N = self.basis.n_harmonics
        self.elements = []
        degree = N
        for e in self.system.backlash:
            offset = trig_terms_to_real(e.offset, s, self.basis.size)
            kvar = trig_terms_to_real(e.stiffness_variation, s)
            kvar[0] += 1.0
            self.elements.append(
                ElementData(np.asarray(e.coordinate), np.asarray(e.load), e.half_gap,
                            offset, e.stiffness * kvar)
            )
            degree = max(degree, (offset.size - 1) // 2)
        if self.aft_samples is None:
            self.aft_samples = default_aft_samples(N, degree)
        if self.aft_samples < 2 * N + 1:
            raise ConfigError(
                f"aft_samples: must be >= 2*harmonics+1 = {2 * N + 1} (got {self.aft_samples})"
            )
        # grid that brackets the switching instants: several points per zero of the
        # highest harmonic present in u
        self.root_grid = int(2 ** int(np.ceil(np.log2(max(256, 16 * degree)))))
        self._D = derivative_matrix(self.basis)
        self._D2 = self._D @ self._D
        self._I = np.eye(self.basis.size)
        sysm = self.system
        self._KI = np.kron(sysm.stiffness, self._I)
        self._CD = np.kron(sysm.damping, self._D)
        self._MD2 = np.kron(sysm.mass, self._D2)
        self._klin = np.kron(sysm.linear_stiffness(), self._I)
        self._loadw = [np.outer(e.load, e.coordinate) for e in self.elements]

    # -- sizes ------------------------------------------------------------------------------
    @property
    def n_unknowns(self) -> int:
        return self.system.n_dof * self.basis.size

    def split(self, A: np.ndarray) -> np.ndarray:
        """``(n_dof, 2N+1)`` view of a flat coefficient vector."""
        return np.asarray(A).reshape(self.system.n_dof, self.basis.size)

    # -- linear part --------------------------------------------------------------------------
    def linear_matrix(self, omega: float) -> np.ndarray:
        """``nu^2 M D^2 + nu C D + K`` in the DOF-major real basis (the linear part of K_m)."""
        nu = self.basis.frequency(omega)
        return self._KI + nu * self._CD + nu**2 * self._MD2

    def linear_matrix_domega(self, omega: float) -> np.ndarray:
        nu = self.basis.frequency(omega)
        return (self._CD + 2.0 * nu * self._MD2) / self.basis.subharmonic

    def _table_to_vector(self, table: np.ndarray) -> np.ndarray:
        s = self.basis.subharmonic
        N = self.basis.n_harmonics
        out = np.zeros((self.system.n_dof, self.basis.size))
        for h in range(table.shape[1]):
            k = h * s
            if k > N:
                break
            if k == 0:
                out[:, 0] += table[:, 0, 0]
            else:
                out[:, 2 * k - 1] += table[:, h, 0]
                out[:, 2 * k] += table[:, h, 1]
        return out.ravel()

    def forcing(self, omega: float) -> np.ndarray:
        """``P`` (seed Eq. 9-10) as a flat coefficient vector."""
        return self._table_to_vector(self.system.forcing_table(omega))

    def forcing_domega(self, omega: float) -> np.ndarray:
        return self._table_to_vector(self.system.forcing_rate_table(omega))

    def truncated_forcing_harmonics(self) -> list[int]:
        """Forcing/offset/stiffness harmonics of ``W`` that the basis cannot represent."""
        N = self.basis.n_harmonics
        return [h for h in self.system.forcing_harmonics() if h * self.basis.subharmonic > N]

    # -- nonlinear part -----------------------------------------------------------------------
    def element_u(self, A: np.ndarray, index: int) -> np.ndarray:
        """Real coefficients of ``u = w . x - E`` of element ``index``."""
        e = self.elements[index]
        q = e.coordinate @ self.split(A)
        u = -e.offset.copy()
        u[: q.size] += q
        return u

    def nonlinear(
        self, A: np.ndarray, want_jacobian: bool = True
    ) -> tuple[np.ndarray, np.ndarray | None, list]:
        """Force coefficients ``F_nl(A)``, their Jacobian (``K_n`` term) and contact segments."""
        F, Ts, segments = self.nonlinear_parts(A, want_jacobian)
        J = None
        if want_jacobian:
            J = np.zeros((self.n_unknowns, self.n_unknowns))
            for i, T in enumerate(Ts):
                _add_kron(J, self._loadw[i], T)
        return F, J, segments

    def nonlinear_parts(
        self, A: np.ndarray, want_jacobian: bool = True
    ) -> tuple[np.ndarray, list[np.ndarray], list]:
        """Force coefficients and, per element, the harmonic-space matrix ``T_e`` of
        ``k g'(u)`` (the Jacobian is ``sum_e (load_e w_e^T) (x) T_e``)."""
        N = self.basis.n_harmonics
        n = self.system.n_dof
        F = np.zeros((n, self.basis.size))
        Ts = []
        segments = []
        for i, e in enumerate(self.elements):
            u = self.element_u(A, i)
            if self.method == "exact":
                fc, c2, seg = exact.dead_zone_coefficients(u, e.stiffness, e.half_gap, N,
                                                           self.root_grid)
            else:
                fc, c2, seg = aft.dead_zone_coefficients(u, e.stiffness, e.half_gap, N,
                                                         self.aft_samples)
            segments.append(seg)
            F += np.outer(e.load, to_real(fc, N))
            if want_jacobian:
                Ts.append(real_product_matrix(c2, N))
        return F.ravel(), Ts, segments

    def linear_apply(self, A: np.ndarray, omega: float) -> np.ndarray:
        """``L(W) A`` without forming ``L``: ``K X + nu C X D^T + nu^2 M X (D^2)^T``."""
        nu = self.basis.frequency(omega)
        X = self.split(A)
        s = self.system
        Xd = np.zeros_like(X)
        n = np.arange(1, self.basis.n_harmonics + 1)
        Xd[:, 1::2] = n * X[:, 2::2]
        Xd[:, 2::2] = -n * X[:, 1::2]
        Xdd = np.zeros_like(X)
        Xdd[:, 1:] = -(self.basis.orders[1:] ** 2) * X[:, 1:]
        return (s.stiffness @ X + nu * (s.damping @ Xd) + nu**2 * (s.mass @ Xdd)).ravel()

    def residual(self, A: np.ndarray, omega: float) -> np.ndarray:
        F, _, _ = self.nonlinear(A, want_jacobian=False)
        return self.linear_apply(A, omega) + F - self.forcing(omega)

    def evaluate(
        self, A: np.ndarray, omega: float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, list]:
        """Residual ``R``, ``dR/dA`` and ``dR/dW`` at ``(A, W)`` and the contact segments."""
        F, Jn, segments = self.nonlinear(A)
        L = self.linear_matrix(omega)
        R = L @ A + F - self.forcing(omega)
        JA = L + Jn
        JW = self.linear_matrix_domega(omega) @ A - self.forcing_domega(omega)
        return R, JA, JW, segments

    def evaluate_structured(self, A: np.ndarray, omega: float):
        """Residual and a factorised Jacobian with ``solve`` (Woodbury, see ``linsolve``);
        for many harmonics far cheaper than the dense ``K_m``."""
        from geardyn.harmonic.linsolve import WoodburyJacobian

        F, Ts, _ = self.nonlinear_parts(A)
        R = self.linear_apply(A, omega) + F - self.forcing(omega)
        s = self.system
        jac = WoodburyJacobian(
            s.mass, s.damping, s.stiffness, [e.load for e in self.elements],
            [e.coordinate for e in self.elements], [float(e.stiffness[0]) for e in self.elements],
            Ts, self.basis.frequency(omega), self.basis.n_harmonics)
        return R, jac

    def scale(self, A: np.ndarray, omega: float) -> float:
        """Magnitude against which residuals are judged (forcing and linear forces)."""
        P = self.forcing(omega)
        KA = self.system.linear_stiffness() @ self.split(A)
        return float(max(np.max(np.abs(P), initial=0.0), np.max(np.abs(KA), initial=0.0),
                         1e-300))


def _add_kron(J: np.ndarray, small: np.ndarray, T: np.ndarray) -> None:
    """``J += kron(small, T)`` without forming the product: only non-zero DOF blocks."""
    H = T.shape[0]
    for i, j in zip(*np.nonzero(small), strict=True):
        J[i * H : (i + 1) * H, j * H : (j + 1) * H] += small[i, j] * T
