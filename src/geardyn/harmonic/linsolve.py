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
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import lu_factor, lu_solve


class WoodburyJacobian:
    """Factorised ``K_m`` with a :meth:`solve` for one or several right-hand sides."""

    def __init__(self, M, C, K, loads, coords, k0s, Ts, nu: float, n_harmonics: int):
        self.n = M.shape[0]
        self.N = n_harmonics
        self.H = 2 * n_harmonics + 1
        self.loads = [np.asarray(v) for v in loads]
        self.coords = [np.asarray(v) for v in coords]
        Kc = np.array(K, dtype=float)
        for ld, w, k0 in zip(self.loads, self.coords, k0s, strict=True):
            Kc = Kc + k0 * np.outer(ld, w)
        h = np.arange(self.N + 1) * nu
        Z = Kc[None] - (h**2)[:, None, None] * M[None] + 1j * h[:, None, None] * C[None]
        self.Zinv = np.linalg.inv(Z)  # (N+1, n, n)
        ne = len(self.loads)
        H = self.H
        S = np.eye(ne * H)
        for f in range(ne):
            for e in range(ne):
                g = np.einsum("i,kij,j->k", self.coords[f], self.Zinv, self.loads[e])
                Te = Ts[e] - k0s[e] * np.eye(H)
                S[f * H:(f + 1) * H, e * H:(e + 1) * H] += _diag_times(g, Te)
        self.Tp = [Ts[e] - k0s[e] * np.eye(H) for e in range(ne)]
        self.lu = lu_factor(S)

    def _Linv(self, r: np.ndarray) -> np.ndarray:
        """``L'^-1 r`` for ``r`` of shape ``(n*H,)`` or ``(n*H, k)``."""
        vec = r.ndim == 1
        R = r.reshape(self.n, self.H, -1)
        Rc = np.empty((self.N + 1, self.n, R.shape[2]), dtype=complex)
        Rc[0] = R[:, 0, :]
        Rc[1:] = np.transpose(R[:, 1::2, :] - 1j * R[:, 2::2, :], (1, 0, 2))
        X = self.Zinv @ Rc  # (N+1, n, k)
        out = np.empty_like(R)
        out[:, 0, :] = X[0].real
        out[:, 1::2, :] = np.transpose(X[1:].real, (1, 0, 2))
        out[:, 2::2, :] = np.transpose(-X[1:].imag, (1, 0, 2))
        out = out.reshape(self.n * self.H, -1)
        return out[:, 0] if vec else out

    def solve(self, r: np.ndarray) -> np.ndarray:
        vec = r.ndim == 1
        r2 = r.reshape(r.shape[0], -1)
        y = self._Linv(r2)
        H = self.H
        Y = y.reshape(self.n, H, -1)
        rhs = np.concatenate([np.einsum("i,ihk->hk", w, Y) for w in self.coords], axis=0)
        z = lu_solve(self.lu, rhs)
        corr = np.zeros_like(r2)
        C3 = corr.reshape(self.n, H, -1)
        for e, (ld, Tp) in enumerate(zip(self.loads, self.Tp, strict=True)):
            tz = Tp @ z[e * H:(e + 1) * H]
            C3 += ld[:, None, None] * tz[None]
        x = self._Linv(r2 - corr)
        return x[:, 0] if vec else x


def _diag_times(g: np.ndarray, T: np.ndarray) -> np.ndarray:
    """Real-basis matrix of the harmonic-diagonal complex multiplier ``g`` times ``T``."""
    out = np.empty_like(T)
    out[0] = g[0].real * T[0]
    gr = g[1:].real[:, None]
    gi = g[1:].imag[:, None]
    out[1::2] = gr * T[1::2] + gi * T[2::2]
    out[2::2] = -gi * T[1::2] + gr * T[2::2]
    return out
