"""Structured solve of the HB Jacobian ``K_m`` (seed Eq. 18) for many harmonics.

``K_m = L + sum_e (load_e w_e^T) (x) T_e``: the linear part ``L`` is block-diagonal by
harmonic (one complex ``n x n`` block ``Z_h = K - (h nu)^2 M + i h nu C`` per harmonic) and
each dead-zone element adds a term of rank one in DOF space times a Toeplitz-plus-Hankel
matrix ``T_e`` in harmonic space. Shifting the full-contact stiffness into ``L``
(``L' = L + sum_e k0_e load_e w_e^T (x) I``, ``T_e' = T_e - k0_e I``) keeps ``L'`` invertible
even for systems without linear stiffness. With ``z_e = (w_e^T (x) I) x``, Woodbury gives

    (I + G T') z = V L'^-1 r,    x = L'^-1 (r - U T' z)

where ``G_fe = w_f^T Z_h'^-1 load_e`` is diagonal by harmonic. The dense system shrinks
from ``n (2N+1)`` to ``n_elements (2N+1)`` unknowns: for the gear pair a factor 8 in the LU.

The pseudo-arclength continuation solves ``K_m`` bordered by one row and column,
``[[K_m, b], [c^T, d]]``. Block elimination with ``K_m^-1`` fails at folds, where ``K_m`` is
singular while the bordered matrix is not; :meth:`WoodburyJacobian.solve_bordered` instead
applies Woodbury to the bordered matrix itself (``diag(L', 1)`` plus the element terms and
the border), so its capacitance matrix (``n_elements (2N+1) + 1`` unknowns) is singular
exactly when the bordered matrix is: ``det = det(L') det(capacitance)``.

Along a branch the capacitance matrices of neighbouring points differ little, so
:meth:`WoodburyJacobian.solve_bordered` can also take the LU factors of a *reference*
bordered capacitance (:meth:`WoodburyJacobian.bordered_factor`, built at an earlier point)
and solve by GMRES preconditioned with them: a few products with the capacitance instead of
a new ``O(H^3)`` factorisation. The products need no ``T_e`` either: ``T_e' z`` is the
truncated product of two trigonometric polynomials, done by FFT (``O(H log H)``) when the
one-sided coefficients of ``k g'(u)`` are given. The GMRES answer is accepted only when its
true residual is below :data:`GMRES_RTOL` of the right side; otherwise ``None`` is returned
and the caller refreshes the reference.
"""

from __future__ import annotations

import warnings

import numpy as np


class WoodburyJacobian:
    """Factorised ``K_m`` with a :meth:`solve` for one or several right-hand sides.

    ``Ts`` are the element matrices ``T_e``, or a callable returning new ones (which the
    Jacobian then owns and may overwrite): the element
    terms, the capacitance matrix and its LU are built on the first solve (a Jacobian that
    is never solved with, as after a converged Newton step, costs none of them).
    """

    def __init__(self, M, C, K, loads, coords, k0s, Ts, nu: float, n_harmonics: int,
                 stiffs=None):
        self.n = M.shape[0]
        self.N = n_harmonics
        self.H = 2 * n_harmonics + 1
        self.loads = [np.asarray(v) for v in loads]
        self.coords = [np.asarray(v) for v in coords]
        self.k0s = [float(k) for k in k0s]
        Kc = np.array(K, dtype=float)
        for ld, w, k0 in zip(self.loads, self.coords, self.k0s, strict=True):
            Kc = Kc + k0 * np.outer(ld, w)
        h = np.arange(self.N + 1) * nu
        Z = Kc[None] - (h**2)[:, None, None] * M[None] + 1j * h[:, None, None] * C[None]
        self.Zinv = np.linalg.inv(Z)  # (N+1, n, n)
        self._Ts = Ts
        self._Tp = None
        self._S = None
        self._lu = None
        #: one-sided coefficients ``0..2N`` of ``k g'(u)`` per element (matrix-free products)
        self._stiffs = None if stiffs is None else [np.asarray(c, dtype=complex) for c in stiffs]
        self._samples = None
        self._g = None

    @property
    def Tp(self) -> list[np.ndarray]:
        """The shifted element matrices ``T_e' = T_e - k0_e I``."""
        if self._Tp is None:
            owned = callable(self._Ts)  # fresh matrices from the callable: shift in place
            Ts = self._Ts() if owned else self._Ts
            diag = np.arange(self.H)
            self._Tp = []
            for T, k0 in zip(Ts, self.k0s, strict=True):
                Tp = np.asarray(T, dtype=float) if owned else np.array(T, dtype=float)
                Tp[diag, diag] -= k0
                self._Tp.append(Tp)
            self._Ts = None
        return self._Tp

    @property
    def S(self) -> np.ndarray:
        """The capacitance matrix ``I + G T'`` (``n_elements (2N+1)`` square)."""
        if self._S is None:
            from geardyn.harmonic import kernels

            kn = kernels.select((self.H - 1) // 2)
            ne = len(self.loads)
            H = self.H
            S = np.empty((ne * H, ne * H))
            block = np.empty((H, H))
            for f in range(ne):
                for e in range(ne):
                    g = np.einsum("i,kij,j->k", self.coords[f], self.Zinv, self.loads[e])
                    kn.diag_times(np.ascontiguousarray(g), self.Tp[e], block)
                    S[f * H:(f + 1) * H, e * H:(e + 1) * H] = block
            S[np.arange(ne * H), np.arange(ne * H)] += 1.0
            self._S = S
        return self._S

    @property
    def lu(self):
        """LU factors of the capacitance matrix (``scipy.linalg.lu_factor``)."""
        if self._lu is None:
            from scipy.linalg import lu_factor

            self._lu = lu_factor(self.S, check_finite=False)
        return self._lu

    def _Linv(self, r: np.ndarray, transpose: bool = False) -> np.ndarray:
        """``L'^-1 r`` (or ``L'^-T r``) for ``r`` of shape ``(n*H,)`` or ``(n*H, k)``.

        In the complex form ``L'^T`` has the blocks ``Z_h^H`` (``D^T = -D``), so its inverse
        uses the conjugate transposes of ``Z_h^-1``.
        """
        vec = r.ndim == 1
        R = r.reshape(self.n, self.H, -1)
        Rc = np.empty((self.N + 1, self.n, R.shape[2]), dtype=complex)
        Rc[0] = R[:, 0, :]
        Rc[1:] = np.transpose(R[:, 1::2, :] - 1j * R[:, 2::2, :], (1, 0, 2))
        Zi = np.conj(np.transpose(self.Zinv, (0, 2, 1))) if transpose else self.Zinv
        X = Zi @ Rc  # (N+1, n, k)
        out = np.empty_like(R)
        out[:, 0, :] = X[0].real
        out[:, 1::2, :] = np.transpose(X[1:].real, (1, 0, 2))
        out[:, 2::2, :] = np.transpose(-X[1:].imag, (1, 0, 2))
        out = out.reshape(self.n * self.H, -1)
        return out[:, 0] if vec else out

    def _coordinates(self, y: np.ndarray) -> np.ndarray:
        """``V y``: the element coordinates ``w_e^T (x) I`` of ``y`` (``(n*H, k)``), stacked."""
        Y = y.reshape(self.n, self.H, -1)
        return np.concatenate([np.einsum("i,ihk->hk", w, Y) for w in self.coords], axis=0)

    def _element_forces(self, z: np.ndarray, cols: int) -> np.ndarray:
        """``U T' z``: the element terms applied to stacked coordinates ``z``."""
        H = self.H
        corr = np.zeros((self.n, H, cols))
        for e, ld in enumerate(self.loads):
            tz = self.apply_Tp(e, z[e * H:(e + 1) * H].reshape(H, cols))
            corr += ld[:, None, None] * tz[None]
        return corr.reshape(self.n * H, cols)

    # -- matrix-free products ----------------------------------------------------------------
    @property
    def g(self) -> list[list[np.ndarray]]:
        """``g[f][e]``: the harmonic-diagonal multipliers ``w_f^T Z_h'^-1 load_e`` of ``G``."""
        if self._g is None:
            self._g = [[np.einsum("i,kij,j->k", wf, self.Zinv, le) for le in self.loads]
                       for wf in self.coords]
        return self._g

    def _grid_size(self) -> int:
        # products of degree 2N (k g') and N, outputs 0..N: no aliasing with > 4N samples
        return 1 << int(np.ceil(np.log2(4 * self.N + 2)))

    def _stiff_samples(self) -> list[np.ndarray]:
        if self._samples is None:
            Mg = self._grid_size()
            self._samples = []
            for c in self._stiffs:
                spec = np.zeros(Mg // 2 + 1, dtype=complex)
                m = min(c.size, Mg // 2 + 1)
                spec[:m] = c[:m] * Mg
                self._samples.append(np.fft.irfft(spec, Mg))
        return self._samples

    def apply_Tp(self, e: int, Z: np.ndarray) -> np.ndarray:
        """``T_e' Z`` for ``Z`` of shape ``(H, k)`` (by FFT when the coefficients are known)."""
        if self._stiffs is None:
            return self.Tp[e] @ Z
        N, Mg = self.N, self._grid_size()
        spec = np.zeros((Mg // 2 + 1, Z.shape[1]), dtype=complex)
        spec[0] = Z[0] * Mg
        spec[1:N + 1] = (0.5 * Mg) * (Z[1::2] - 1j * Z[2::2])
        prod = np.fft.irfft(spec, Mg, axis=0) * self._stiff_samples()[e][:, None]
        c = np.fft.rfft(prod, axis=0)[:N + 1] / Mg
        out = np.empty_like(Z)
        out[0] = c[0].real
        out[1::2] = 2.0 * c[1:].real
        out[2::2] = -2.0 * c[1:].imag
        return out - self.k0s[e] * Z

    def apply_Tp_transpose(self, e: int, Z: np.ndarray) -> np.ndarray:
        """``T_e'^T Z``: ``T_e`` is the Galerkin matrix of a multiplication, so with the basis
        norms ``W = diag(2, 1, ..., 1)`` it satisfies ``T^T = W T W^-1``."""
        if self._stiffs is None:
            return self.Tp[e].T @ Z
        Zs = np.array(Z, dtype=float)
        Zs[0] *= 0.5
        out = self.apply_Tp(e, Zs)
        out[0] *= 2.0
        return out

    def apply_S(self, Z: np.ndarray) -> np.ndarray:
        """``S Z = (I + G T') Z`` for stacked element coordinates ``Z`` (``(ne H, k)``)."""
        H = self.H
        ne = len(self.loads)
        TZ = [self.apply_Tp(e, Z[e * H:(e + 1) * H]) for e in range(ne)]
        out = np.array(Z, dtype=float)
        for f in range(ne):
            blk = out[f * H:(f + 1) * H]
            for e in range(ne):
                blk += _diag_apply(self.g[f][e], TZ[e])
        return out

    def solve(self, r: np.ndarray) -> np.ndarray:
        from scipy.linalg import lu_solve

        vec = r.ndim == 1
        r2 = r.reshape(r.shape[0], -1)
        y = self._Linv(r2)
        z = lu_solve(self.lu, self._coordinates(y), check_finite=False)
        x = self._Linv(r2 - self._element_forces(z, r2.shape[1]))
        return x[:, 0] if vec else x

    def _bordered_parts(self, b: np.ndarray, c: np.ndarray, d: float, dense: bool = False):
        """``(V L'^-1 b, the last row's element part, its corner)`` of the bordered
        capacitance (see :meth:`solve_bordered`); ``dense``: with the matrices ``T_e'``."""
        H = self.H
        yb = self._Linv(b)
        Yc = self._Linv(c, transpose=True).reshape(self.n, H)  # L'^-T c
        if dense:
            row = np.concatenate([-((ld @ Yc) @ Tp)  # -c^T L'^-1 U_e T'_e
                                  for ld, Tp in zip(self.loads, self.Tp, strict=True)])
        else:
            row = np.concatenate([-self.apply_Tp_transpose(e, (ld @ Yc)[:, None])[:, 0]
                                  for e, ld in enumerate(self.loads)])
        return self._coordinates(yb)[:, 0], row, float(d - c @ yb)

    def bordered_capacitance(self, b: np.ndarray, c: np.ndarray, d: float) -> np.ndarray:
        """The dense bordered capacitance matrix (``n_elements H + 1`` square)."""
        col, row, corner = self._bordered_parts(b, c, d, dense=True)
        m = col.size
        cap = np.empty((m + 1, m + 1))
        cap[:m, :m] = self.S
        cap[:m, m] = col
        cap[m, :m] = row
        cap[m, m] = corner
        return cap

    @property
    def prefers_preconditioning(self) -> bool:
        """Whether preconditioned GMRES beats a fresh factorisation at this size."""
        return self.N >= PRECONDITION_MIN_HARMONICS

    def bordered_factor(self, b: np.ndarray, c: np.ndarray, d: float):
        """LU factors of the bordered capacitance, for preconditioning the solves of nearby
        Jacobians (``solve_bordered(..., factor=...)``); ``None`` if it is singular."""
        from scipy.linalg import lu_factor

        cap = self.bordered_capacitance(b, c, d)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # singular: reported by the pivots below
            lu = lu_factor(np.asfortranarray(cap), overwrite_a=True, check_finite=False)
        diag = np.abs(np.diag(lu[0]))
        if not np.all(np.isfinite(lu[0])) or diag.min() <= 1e-14 * diag.max():
            return None
        return lu

    def solve_bordered(self, b: np.ndarray, c: np.ndarray, d: float, rhs: np.ndarray,
                       factor=None, info: dict | None = None) -> np.ndarray | None:
        """Solve ``[[K_m, b], [c^T, d]] [x; s] = rhs`` (``rhs`` of length ``n*H + 1``).

        Woodbury on the bordered matrix: with ``z = V x`` and ``s`` as unknowns,

            [ I + G T'              V L'^-1 b      ] [z]   [ V L'^-1 r        ]
            [ -c^T L'^-1 U T'   d - c^T L'^-1 b    ] [s] = [ rho - c^T L'^-1 r ]

        then ``x = L'^-1 (r - U T' z - b s)``. One dense solve of ``n_elements H + 1``; or,
        with ``factor`` (:meth:`bordered_factor` of a nearby Jacobian), GMRES preconditioned
        by it, returning ``None`` when that does not reach :data:`GMRES_RTOL` (``info``:
        see :func:`gmres`).
        """
        nH = self.n * self.H
        r = rhs[:nH]
        rho = float(rhs[nH])
        yr = self._Linv(r)
        top = self._coordinates(yr)[:, 0]
        f = np.concatenate([top, [rho - c @ yr]])
        if factor is None:
            sol = _solve_dense(self.bordered_capacitance(b, c, d), f)
        else:
            col, row, corner = self._bordered_parts(b, c, d)
            m = col.size

            def apply(v):
                out = np.empty(m + 1)
                out[:m] = self.apply_S(v[:m, None])[:, 0] + col * v[m]
                out[m] = row @ v[:m] + corner * v[m]
                return out

            from scipy.linalg import lu_solve

            sol = gmres(apply, lambda v: lu_solve(factor, v, check_finite=False), f,
                        info=info)
            if sol is None:
                return None
        z, s = sol[:-1], sol[-1]
        x = self._Linv(r - self._element_forces(z[:, None], 1)[:, 0] - b * s)
        return np.concatenate([x, [s]])


#: from this many harmonics on, continuation preconditions its bordered solves with a
#: reference factorisation (below, a fresh factorisation of the small capacitance matrix is
#: cheaper than the GMRES iterations; measured in benchmarks/bench_frc.py: equal at about 100
#: harmonics, 2x faster with 200)
PRECONDITION_MIN_HARMONICS = 120

#: relative true residual a preconditioned GMRES solve must reach to be accepted
GMRES_RTOL = 1e-13
#: Krylov dimension before GMRES gives up (the caller then refreshes its preconditioner)
GMRES_MAXITER = 30


def gmres(apply, precond, b: np.ndarray, rtol: float = GMRES_RTOL,
          maxiter: int = GMRES_MAXITER, info: dict | None = None) -> np.ndarray | None:
    """Right-preconditioned GMRES (no restart) for ``apply(x) = b``; ``precond(v)``
    approximates the inverse. Returns ``x`` when ``|b - apply(x)| <= rtol |b|`` (checked
    on the true residual), else ``None``; ``info["iterations"]`` gets the Krylov size."""
    beta = float(np.linalg.norm(b))
    if info is not None:
        info["iterations"] = 0
    if beta == 0.0:
        return np.zeros_like(b)
    n = b.size
    V = np.empty((maxiter + 1, n))
    Z = np.empty((maxiter, n))
    R = np.zeros((maxiter + 1, maxiter))  # Hessenberg, reduced to triangular by Givens
    cs = np.zeros(maxiter)
    sn = np.zeros(maxiter)
    g = np.zeros(maxiter + 1)
    g[0] = beta
    V[0] = b / beta
    for j in range(maxiter):
        Z[j] = precond(V[j])
        w = apply(Z[j])
        h = np.zeros(j + 2)
        for _ in range(2):  # classical Gram-Schmidt, twice (as good as modified)
            c = V[:j + 1] @ w
            w = w - c @ V[:j + 1]
            h[:j + 1] += c
        hn = float(np.linalg.norm(w))
        h[j + 1] = hn
        for i in range(j):  # previous rotations
            h[i], h[i + 1] = cs[i] * h[i] + sn[i] * h[i + 1], -sn[i] * h[i] + cs[i] * h[i + 1]
        rho = float(np.hypot(h[j], h[j + 1]))
        if rho == 0.0:
            return None
        cs[j], sn[j] = h[j] / rho, h[j + 1] / rho
        h[j], h[j + 1] = rho, 0.0
        g[j], g[j + 1] = cs[j] * g[j], -sn[j] * g[j]
        R[:j + 2, j] = h
        est = abs(g[j + 1])
        done = est <= 0.1 * rtol * beta or hn <= 1e-300
        if done or j == maxiter - 1:
            if info is not None:
                info["iterations"] = j + 1
            from scipy.linalg import solve_triangular

            y = solve_triangular(R[:j + 1, :j + 1], g[:j + 1], check_finite=False)
            x = y @ Z[:j + 1]
            res = float(np.linalg.norm(b - apply(x)))
            return x if res <= rtol * beta else None
        V[j + 1] = w / hn
    return None


def _solve_dense(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    try:
        return np.linalg.solve(A, b)
    except np.linalg.LinAlgError:
        return np.linalg.lstsq(A, b, rcond=None)[0]


def _diag_apply(g: np.ndarray, Y: np.ndarray) -> np.ndarray:
    """The real-basis harmonic-diagonal multiplier ``g`` (complex, ``N+1``) applied to ``Y``
    (``(2N+1, k)``): the vector form of :func:`_kernels.diag_times`."""
    out = np.empty_like(Y)
    out[0] = g[0].real * Y[0]
    gr = g[1:].real[:, None]
    gi = g[1:].imag[:, None]
    out[1::2] = gr * Y[1::2] + gi * Y[2::2]
    out[2::2] = -gi * Y[1::2] + gr * Y[2::2]
    return out


def _diag_times(g: np.ndarray, T: np.ndarray) -> np.ndarray:
    """Real-basis matrix of the harmonic-diagonal complex multiplier ``g`` times ``T``."""
    out = np.empty_like(T)
    out[0] = g[0].real * T[0]
    gr = g[1:].real[:, None]
    gi = g[1:].imag[:, None]
    out[1::2] = gr * T[1::2] + gi * T[2::2]
    out[2::2] = -gi * T[1::2] + gr * T[2::2]
    return out
