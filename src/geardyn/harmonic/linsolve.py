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
"""

from __future__ import annotations

import numpy as np


class WoodburyJacobian:
    """Factorised ``K_m`` with a :meth:`solve` for one or several right-hand sides.

    ``Ts`` are the element matrices ``T_e``, or a callable returning new ones (which the
    Jacobian then owns and may overwrite): the element
    terms, the capacitance matrix and its LU are built on the first solve (a Jacobian that
    is never solved with, as after a converged Newton step, costs none of them).
    """

    def __init__(self, M, C, K, loads, coords, k0s, Ts, nu: float, n_harmonics: int):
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
            from geardyn.harmonic import _kernels as kn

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
        for e, (ld, Tp) in enumerate(zip(self.loads, self.Tp, strict=True)):
            tz = Tp @ z[e * H:(e + 1) * H]
            corr += ld[:, None, None] * tz[None]
        return corr.reshape(self.n * H, cols)

    def solve(self, r: np.ndarray) -> np.ndarray:
        from scipy.linalg import lu_solve

        vec = r.ndim == 1
        r2 = r.reshape(r.shape[0], -1)
        y = self._Linv(r2)
        z = lu_solve(self.lu, self._coordinates(y), check_finite=False)
        x = self._Linv(r2 - self._element_forces(z, r2.shape[1]))
        return x[:, 0] if vec else x

    def solve_bordered(self, b: np.ndarray, c: np.ndarray, d: float, rhs: np.ndarray
                       ) -> np.ndarray:
        """Solve ``[[K_m, b], [c^T, d]] [x; s] = rhs`` (``rhs`` of length ``n*H + 1``).

        Woodbury on the bordered matrix: with ``z = V x`` and ``s`` as unknowns,

            [ I + G T'              V L'^-1 b      ] [z]   [ V L'^-1 r        ]
            [ -c^T L'^-1 U T'   d - c^T L'^-1 b    ] [s] = [ rho - c^T L'^-1 r ]

        then ``x = L'^-1 (r - U T' z - b s)``. One dense solve of ``n_elements H + 1``.
        """
        nH = self.n * self.H
        H = self.H
        r = rhs[:nH]
        rho = float(rhs[nH])
        yr = self._Linv(r)
        yb = self._Linv(b)
        yc = self._Linv(c, transpose=True)  # L'^-T c
        ne = len(self.loads)
        m = ne * H
        cap = np.empty((m + 1, m + 1))
        cap[:m, :m] = self.S
        cap[:m, m] = self._coordinates(yb)[:, 0]
        Yc = yc.reshape(self.n, H)
        for e, (ld, Tp) in enumerate(zip(self.loads, self.Tp, strict=True)):
            cap[m, e * H:(e + 1) * H] = -((ld @ Yc) @ Tp)  # -c^T L'^-1 U_e T'_e
        cap[m, m] = d - c @ yb
        top = self._coordinates(yr)[:, 0]
        sol = _solve_dense(cap, np.concatenate([top, [rho - c @ yr]]))
        z, s = sol[:m], sol[m]
        x = self._Linv(r - self._element_forces(z[:, None], 1)[:, 0] - b * s)
        return np.concatenate([x, [s]])


def _solve_dense(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    try:
        return np.linalg.solve(A, b)
    except np.linalg.LinAlgError:
        return np.linalg.lstsq(A, b, rcond=None)[0]


def _diag_times(g: np.ndarray, T: np.ndarray) -> np.ndarray:
    """Real-basis matrix of the harmonic-diagonal complex multiplier ``g`` times ``T``."""
    out = np.empty_like(T)
    out[0] = g[0].real * T[0]
    gr = g[1:].real[:, None]
    gi = g[1:].imag[:, None]
    out[1::2] = gr * T[1::2] + gi * T[2::2]
    out[2::2] = -gi * T[1::2] + gr * T[2::2]
    return out
