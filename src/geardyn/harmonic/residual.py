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
from functools import cached_property

import numpy as np

from geardyn.errors import ConfigError
from geardyn.harmonic import aft, exact, kernels
from geardyn.harmonic.basis import (
    HarmonicBasis,
    real_product_matrix,
    to_complex,
    to_real,
    trig_terms_to_real,
)
from geardyn.harmonic.exact import ContactSegments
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
                ElementData(np.array(e.coordinate, dtype=float), np.array(e.load, dtype=float),
                            e.half_gap,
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
        self.root_grid = exact.root_grid(degree)
        sysm = self.system
        n = sysm.n_dof
        # writable copies: the compiled kernels are specialised on writable arrays
        self._M = np.array(sysm.mass, dtype=float)
        self._C = np.array(sysm.damping, dtype=float)
        self._K = np.array(sysm.stiffness, dtype=float)
        self._klin_small = sysm.linear_stiffness()
        self._loadw = [np.outer(e.load, e.coordinate) for e in self.elements]
        self._loadws = (np.array(self._loadw) if self._loadw else np.zeros((0, n, n)))
        self._kc = [np.array(to_complex(e.stiffness), dtype=complex) for e in self.elements]
        self._offsets = [np.array(-e.offset, dtype=float) for e in self.elements]
        # forcing terms the basis holds: (flat index of cos, of sin or -1, power, cos, sin)
        H = self.basis.size
        terms = []
        for f in sysm.forcing:
            k = f.harmonic * s
            if k > N:
                continue
            row = (f.dof - 1) * H
            if k == 0:
                terms.append((row, -1, f.omega_power, f.cos, f.sin))
            else:
                terms.append((row + 2 * k - 1, row + 2 * k, f.omega_power, f.cos, f.sin))
        self._forcing_terms = terms
        self._forcing_cache: tuple = (None, None, None, None)
        #: no term scales with a power of W: P is the same at every W, dP/dW zero
        self._forcing_constant = all(p == 0 for _, _, p, _, _ in terms)
        # one element, few harmonics, exact integrals: residual and Jacobian in one
        # compiled call (the products by direct convolution, as exact.element_terms does)
        du = (self._offsets[0].size - 1) // 2 if self.elements else 0
        self._fused_single = (
            self.method == "exact" and len(self.elements) == 1
            and (N + 1) * (2 * (du + self._kc[0].size - 1) + 1) <= exact.FFT_PRODUCT_WORK)

    @cached_property
    def _kn(self):
        """The kernel implementation for this basis (:func:`geardyn.harmonic.kernels.select`)."""
        return kernels.select(self.basis.n_harmonics)

    @property
    def kernel_backend(self) -> str:
        """``"numba"`` (compiled, ahead of time or JIT) or ``"numpy"``: which kernels
        evaluate this problem."""
        return "numpy" if self._kn.__name__.endswith("_np") else "numba"

    # dense Kronecker forms of the linear part, built on first use (large for many harmonics)
    @cached_property
    def _D(self) -> np.ndarray:
        return derivative_matrix(self.basis)

    @cached_property
    def _D2(self) -> np.ndarray:
        return self._D @ self._D

    @cached_property
    def _I(self) -> np.ndarray:
        return np.eye(self.basis.size)

    @cached_property
    def _KI(self) -> np.ndarray:
        return np.kron(self.system.stiffness, self._I)

    @cached_property
    def _CD(self) -> np.ndarray:
        return np.kron(self.system.damping, self._D)

    @cached_property
    def _MD2(self) -> np.ndarray:
        return np.kron(self.system.mass, self._D2)

    @cached_property
    def _klin(self) -> np.ndarray:
        return np.kron(self.system.linear_stiffness(), self._I)

    # -- sizes ------------------------------------------------------------------------------
    @property
    def n_unknowns(self) -> int:
        return self.system.n_dof * self.basis.size

    @cached_property
    def _shape(self) -> tuple[int, int]:
        return (self.system.n_dof, self.basis.size)

    def split(self, A: np.ndarray) -> np.ndarray:
        """``(n_dof, 2N+1)`` view of a flat coefficient vector."""
        return np.asarray(A).reshape(self._shape)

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

    def _forcing_pair(self, omega: float) -> tuple[np.ndarray, np.ndarray]:
        """``P(W)`` and ``dP/dW`` (flat), cached for the last ``W`` (do not modify)."""
        w, P, dP, _ = self._forcing_cache
        if w is not None and (w == omega or self._forcing_constant):
            return P, dP
        P = np.zeros(self.n_unknowns)
        dP = np.zeros(self.n_unknowns)
        # accumulated in the order of the forcing terms, as System.forcing_table does
        for ic, js, p, c, sn in self._forcing_terms:
            scale = omega**p
            P[ic] += scale * c
            if js >= 0:
                P[js] += scale * sn
            if p != 0:
                rate = p * omega ** (p - 1)
                dP[ic] += rate * c
                if js >= 0:
                    dP[js] += rate * sn
        self._forcing_cache = (float(omega), P, dP, float(np.max(np.abs(P), initial=0.0)))
        return P, dP

    def forcing(self, omega: float) -> np.ndarray:
        """``P`` (seed Eq. 9-10) as a flat coefficient vector."""
        return self._forcing_pair(omega)[0].copy()

    def forcing_domega(self, omega: float) -> np.ndarray:
        return self._forcing_pair(omega)[1].copy()

    def truncated_forcing_harmonics(self) -> list[int]:
        """Forcing/offset/stiffness harmonics of ``W`` that the basis cannot represent."""
        N = self.basis.n_harmonics
        return [h for h in self.system.forcing_harmonics() if h * self.basis.subharmonic > N]

    # -- nonlinear part -----------------------------------------------------------------------
    def element_u(self, A: np.ndarray, index: int) -> np.ndarray:
        """Real coefficients of ``u = w . x - E`` of element ``index``."""
        e = self.elements[index]
        q = e.coordinate @ self.split(A)
        u = self._offsets[index].copy()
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
        F, stiffs, segments = self._element_terms(A, want_jacobian)
        Ts = [self._product_matrix(c) for c in stiffs] if want_jacobian else []
        return F, Ts, segments

    def _product_matrix(self, c: np.ndarray) -> np.ndarray:
        if self.method == "exact":  # one-sided coefficients 0..2N
            return self._kn.real_product_matrix(c, self.basis.n_harmonics)
        return real_product_matrix(c, self.basis.n_harmonics)  # two-sided (AFT)

    def _element_terms(self, A: np.ndarray, want_jacobian: bool = True
                       ) -> tuple[np.ndarray, list[np.ndarray], list]:
        """Force coefficients ``F_nl`` (flat), per element the coefficients of ``k g'(u)``
        (one-sided for ``exact``, two-sided for ``aft``) and the contact segments."""
        N = self.basis.n_harmonics
        X = np.array(self.split(A), dtype=float)
        F = np.zeros((self.system.n_dof, self.basis.size))
        stiffs = []
        segments = []
        exact_method = self.method == "exact"
        kn = self._kn
        for i, e in enumerate(self.elements):
            if exact_method:
                u = kn.element_u(X, e.coordinate, self._offsets[i])
                fr, c, seg = exact.element_terms(u, self._kc[i], e.half_gap, N,
                                                 self.root_grid, backend=kn)
            else:
                u = self._offsets[i].copy()
                u[: X.shape[1]] += e.coordinate @ X
                fc, c, seg = aft.dead_zone_coefficients(u, e.stiffness, e.half_gap, N,
                                                        self.aft_samples)
                fr = to_real(fc, N)
            segments.append(seg)
            F += np.outer(e.load, fr)
            stiffs.append(c)
        return F.ravel(), stiffs, segments

    def _linear_terms(self, A: np.ndarray, omega: float) -> tuple[np.ndarray, np.ndarray]:
        """``L(W) A`` and ``dL/dW A`` without forming ``L``."""
        nu = self.basis.frequency(omega)
        LA, dLA = self._kn.linear_apply(self._K, self._C, self._M, float(nu),
                                  np.array(self.split(A), dtype=float))
        dLA /= self.basis.subharmonic
        return LA.ravel(), dLA.ravel()

    def linear_apply(self, A: np.ndarray, omega: float) -> np.ndarray:
        """``L(W) A`` without forming ``L``: ``K X + nu C X D^T + nu^2 M X (D^2)^T``."""
        return self._linear_terms(A, omega)[0]

    def residual(self, A: np.ndarray, omega: float) -> np.ndarray:
        F, _, _ = self.nonlinear_parts(A, want_jacobian=False)
        return self.linear_apply(A, omega) + F - self._forcing_pair(omega)[0]

    def _dense_jacobian(self, Ts: list[np.ndarray], omega: float) -> np.ndarray:
        kn = self._kn
        H = self.basis.size
        if len(Ts) == 1:
            stack = Ts[0][None]
        elif Ts:
            stack = np.array(Ts)
        else:
            stack = np.zeros((0, H, H))
        return kn.assemble_dense(self._K, self._C, self._M, float(self.basis.frequency(omega)),
                                 self.basis.n_harmonics, self._loadws, stack)

    def evaluate(
        self, A: np.ndarray, omega: float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, list]:
        """Residual ``R``, ``dR/dA`` and ``dR/dW`` at ``(A, W)`` and the contact segments."""
        if self._fused_single:
            return self._evaluate_single(A, omega)
        F, Ts, segments = self.nonlinear_parts(A)
        LA, dLA = self._linear_terms(A, omega)
        P, dP = self._forcing_pair(omega)
        R = LA + F - P
        JA = self._dense_jacobian(Ts, omega)
        JW = dLA - dP
        return R, JA, JW, segments

    def _evaluate_single(self, A: np.ndarray, omega: float):
        """:meth:`evaluate` for one element with few harmonics: two kernel calls."""
        kn = self._kn
        e = self.elements[0]
        X = np.array(self.split(A), dtype=float)
        P, dP = self._forcing_pair(omega)
        common = (self._kc[0], e.half_gap, e.load, self._loadw[0], self._K, self._C, self._M,
                  float(self.basis.frequency(omega)), float(self.basis.subharmonic), P, dP)
        B = self._root_basis
        if B is not None:  # u sampled by a matrix product: one call
            R, JA, JW, starts, states = kn.evaluate_single(X, e.coordinate, self._offsets[0],
                                                           B, *common)
        else:  # by FFT: two calls
            grid = self.root_grid
            u, spec = kn.element_u_spectrum(X, e.coordinate, self._offsets[0], grid)
            R, JA, JW, starts, states = kn.dense_single(X, u, np.fft.irfft(spec, grid),
                                                        *common)
        return R, JA, JW, [ContactSegments(starts, states)]

    @cached_property
    def _root_basis(self) -> np.ndarray | None:
        """Sampling matrix of ``u`` on the root grid (:func:`exact.sampling_matrix`)."""
        return exact.sampling_matrix(self._offsets[0].size, self.root_grid)

    def evaluate_structured(self, A: np.ndarray, omega: float):
        """Residual and a factorised Jacobian with ``solve`` (Woodbury, see ``linsolve``);
        for many harmonics far cheaper than the dense ``K_m``."""
        R, jac, _, _ = self.evaluate_structured_full(A, omega)
        return R, jac

    def evaluate_structured_full(self, A: np.ndarray, omega: float):
        """:meth:`evaluate` with the Jacobian as a :class:`WoodburyJacobian` (its element
        matrices and factorisation built on its first solve): ``R``, ``dR/dA``, ``dR/dW``
        and the contact segments."""
        from geardyn.harmonic.linsolve import WoodburyJacobian

        F, stiffs, segments = self._element_terms(A)
        LA, dLA = self._linear_terms(A, omega)
        P, dP = self._forcing_pair(omega)
        R = LA + F - P
        s = self.system
        jac = WoodburyJacobian(
            s.mass, s.damping, s.stiffness, [e.load for e in self.elements],
            [e.coordinate for e in self.elements], [float(e.stiffness[0]) for e in self.elements],
            lambda: [self._product_matrix(c) for c in stiffs], self.basis.frequency(omega),
            self.basis.n_harmonics,
            stiffs=stiffs if self.method == "exact" else None)  # one-sided 0..2N
        return R, jac, dLA - dP, segments

    def scale(self, A: np.ndarray, omega: float) -> float:
        """Magnitude against which residuals are judged (forcing and linear forces)."""
        self._forcing_pair(omega)
        p_max = self._forcing_cache[3]
        KA = self._klin_small @ self.split(A)
        lin = float(np.maximum.reduce(np.abs(KA), axis=None)) if KA.size else 0.0
        return max(p_max, lin, 1e-300)


def _add_kron(J: np.ndarray, small: np.ndarray, T: np.ndarray) -> None:
    """``J += kron(small, T)`` without forming the product: only non-zero DOF blocks."""
    H = T.shape[0]
    for i, j in zip(*np.nonzero(small), strict=True):
        J[i * H : (i + 1) * H, j * H : (j + 1) * H] += small[i, j] * T
