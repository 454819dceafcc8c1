"""The time dependence of a :class:`~geardyn.model.system.System` as dense coefficient arrays.

Every time-dependent quantity (forcing ``F``, element offsets ``E_e``, relative element
stiffness ``k_e / k0_e``) is a finite sum over the *distinct* harmonics ``h >= 1`` that occur
anywhere in the system, ``X(tau) = X0 + sum_j Xc[:, j] cos(h_j W tau) + Xs[:, j] sin(h_j W tau)``.
Both integrators work on these arrays: Newmark advances ``exp(i h_j W tau)`` by a rotation per
step, the reference integrator evaluates ``cos``/``sin`` exactly.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from geardyn.model.system import System


@dataclass(frozen=True)
class Excitation:
    """Dense harmonic tables of one system at base frequency ``W``.

    ``harmonics`` (``nh``,) are the distinct harmonics ``>= 1``; ``F0`` (``n_dof``), ``Fc``,
    ``Fs`` (``n_dof, nh``) the forcing (``W**omega_power`` included); ``E0``, ``Ec``, ``Es``
    (``n_el``, ``n_el x nh``) the offsets; ``Kc``, ``Ks`` (``n_el x nh``) the relative stiffness
    variation; ``k0``, ``gap`` (``n_el``) mean stiffness and half-gap; ``load``, ``coord``
    (``n_el x n_dof``) the element vectors.
    """

    omega: float
    harmonics: np.ndarray
    F0: np.ndarray
    Fc: np.ndarray
    Fs: np.ndarray
    E0: np.ndarray
    Ec: np.ndarray
    Es: np.ndarray
    Kc: np.ndarray
    Ks: np.ndarray
    k0: np.ndarray
    gap: np.ndarray
    load: np.ndarray
    coord: np.ndarray

    @classmethod
    def from_system(cls, system: System, omega: float) -> Excitation:
        hs = [h for h in system.forcing_harmonics() if h >= 1]
        col = {h: j for j, h in enumerate(hs)}
        n, ne, nh = system.n_dof, system.n_elements, len(hs)
        F0 = np.zeros(n)
        Fc = np.zeros((n, nh))
        Fs = np.zeros((n, nh))
        table = system.forcing_table(omega)
        F0[:] = table[:, 0, 0]  # sin(0 tau) = 0: the sin part of harmonic 0 never acts
        for h, j in col.items():
            if h < table.shape[1]:
                Fc[:, j] = table[:, h, 0]
                Fs[:, j] = table[:, h, 1]
        E0 = np.zeros(ne)
        Ec = np.zeros((ne, nh))
        Es = np.zeros((ne, nh))
        Kc = np.zeros((ne, nh))
        Ks = np.zeros((ne, nh))
        for i, e in enumerate(system.backlash):
            for t in e.offset:
                if t.harmonic == 0:
                    E0[i] += t.cos
                else:
                    Ec[i, col[t.harmonic]] += t.cos
                    Es[i, col[t.harmonic]] += t.sin
            for t in e.stiffness_variation:
                if t.harmonic > 0:  # harmonic 0 is forbidden by Backlash (mean is k0)
                    Kc[i, col[t.harmonic]] += t.cos
                    Ks[i, col[t.harmonic]] += t.sin
        k0 = np.array([e.stiffness for e in system.backlash], dtype=float)
        gap = np.array([e.half_gap for e in system.backlash], dtype=float)
        load = np.array([e.load for e in system.backlash], dtype=float).reshape(ne, n)
        coord = np.array([e.coordinate for e in system.backlash], dtype=float).reshape(ne, n)
        return cls(float(omega), np.array(hs, dtype=np.int64), F0, Fc, Fs, E0, Ec, Es, Kc, Ks,
                   k0, gap, load, coord)

    # -- sizes ------------------------------------------------------------------------------
    @property
    def n_dof(self) -> int:
        return int(self.F0.size)

    @property
    def n_elements(self) -> int:
        return int(self.k0.size)

    @property
    def varying_stiffness(self) -> bool:
        """True if some element stiffness depends on time."""
        return bool(np.any(self.Kc != 0.0) or np.any(self.Ks != 0.0))

    @property
    def period(self) -> float:
        return 2.0 * np.pi / self.omega

    # -- exact evaluation -------------------------------------------------------------------
    def trig(self, tau: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """``cos`` and ``sin`` of ``h_j W tau``, each of shape ``(nh,) + tau.shape``."""
        arg = np.multiply.outer(self.harmonics * self.omega, np.asarray(tau, dtype=float))
        return np.cos(arg), np.sin(arg)

    def forcing(self, tau: np.ndarray | float) -> np.ndarray:
        """``F(tau)``, shape ``(n_dof,) + tau.shape``."""
        c, s = self.trig(tau)
        return _combine(self.F0, self.Fc, self.Fs, c, s)

    def offset(self, tau: np.ndarray | float) -> np.ndarray:
        """``E_e(tau)``, shape ``(n_el,) + tau.shape``."""
        c, s = self.trig(tau)
        return _combine(self.E0, self.Ec, self.Es, c, s)

    def offset_rate(self, tau: np.ndarray | float) -> np.ndarray:
        """``dE_e/dtau``, shape ``(n_el,) + tau.shape``."""
        c, s = self.trig(tau)
        w = self.harmonics * self.omega
        return _combine(np.zeros_like(self.E0), self.Es * w, -self.Ec * w, c, s)

    def stiffness(self, tau: np.ndarray | float) -> np.ndarray:
        """``k_e(tau)``, shape ``(n_el,) + tau.shape``."""
        c, s = self.trig(tau)
        rel = _combine(np.ones_like(self.k0), self.Kc, self.Ks, c, s)
        return self.k0.reshape(self.k0.shape + (1,) * (rel.ndim - 1)) * rel


def _combine(x0: np.ndarray, xc: np.ndarray, xs: np.ndarray, c: np.ndarray, s: np.ndarray
             ) -> np.ndarray:
    """``x0 + xc @ c + xs @ s`` broadcast over the trailing (time) axes of ``c`` and ``s``."""
    extra = c.ndim - 1
    out = np.tensordot(xc, c, axes=([1], [0])) + np.tensordot(xs, s, axes=([1], [0]))
    return out + x0.reshape(x0.shape + (1,) * extra)


def dead_zone(u: np.ndarray | float, b: float | np.ndarray) -> np.ndarray:
    """``g(u) = u - b (u > b), 0 (|u| <= b), u + b (u < -b)``."""
    u = np.asarray(u, dtype=float)
    return u - np.clip(u, -b, b)


def contact_state(u: np.ndarray | float, b: float | np.ndarray) -> np.ndarray:
    """Contact state ``+1`` (``u > b``), ``-1`` (``u < -b``) or ``0`` (in the gap)."""
    u = np.asarray(u, dtype=float)
    return np.where(u > b, 1, np.where(u < -b, -1, 0)).astype(np.int64)


#: up to this many elements every combination of contact states is tried; above, the
#: active-set iteration (:func:`static_equilibrium`)
STATIC_ENUMERATE_MAX = 6


def static_equilibrium(system: System, omega: float = 1.0) -> np.ndarray:
    """Equilibrium under the mean forcing and mean offsets (exact, by contact-state search).

    Solves ``K x + sum_e load_e k0_e g(w_e . x - E0_e) = F0`` (``F0`` at ``W = omega``; it
    depends on ``W`` only through harmonic-0 terms with ``omega_power > 0``). Up to
    :data:`STATIC_ENUMERATE_MAX` elements every combination of contact states is tried in
    turn (``3**n_el`` small linear solves) and the first whose solution is consistent with
    its own states is returned; above that, an active-set iteration (from every element in
    contact on its loaded flank, each solution's own states set the next), which settles a
    monotone dead-zone system in a few solves where ``3**n_el`` would never end. If no
    state is consistent (a degenerate system), the least inconsistent one.
    """
    ex = Excitation.from_system(system, omega)
    n, ne = ex.n_dof, ex.n_elements
    K = np.array(system.stiffness)
    if ne == 0:
        return np.linalg.solve(K, ex.F0)

    def attempt(s: np.ndarray) -> tuple[np.ndarray | None, float, np.ndarray | None]:
        A = K + sum(abs(s[e]) * ex.k0[e] * np.outer(ex.load[e], ex.coord[e]) for e in range(ne))
        rhs = ex.F0 + sum(abs(s[e]) * ex.k0[e] * ex.load[e] * (ex.E0[e] + s[e] * ex.gap[e])
                          for e in range(ne))
        try:
            x = np.linalg.solve(A, rhs)
        except np.linalg.LinAlgError:
            return None, np.inf, None
        u = ex.coord @ x - ex.E0
        viol = float(np.max(_violation(u, s, ex.gap)))
        return x, viol / max(1.0, float(np.max(np.abs(u)))), u

    best, best_violation = None, np.inf
    if ne > STATIC_ENUMERATE_MAX:
        s = np.ones(ne, dtype=np.int64)
        for _ in range(8 * ne + 8):
            x, viol, u = attempt(s)
            if x is None:
                break
            if viol <= 1e-12:
                return x
            if viol < best_violation:
                best, best_violation = x, viol
            s_new = contact_state(u, ex.gap)
            if np.array_equal(s_new, s):
                break
            s = s_new
        return best if best is not None else np.zeros(n)
    for idx in range(3**ne):
        s = np.array([(idx // 3**e) % 3 - 1 for e in range(ne)])
        x, viol, _ = attempt(s)
        if x is None:
            continue
        if viol <= 1e-12:
            return x
        if viol < best_violation:
            best, best_violation = x, viol
    return best if best is not None else np.zeros(n)


def _violation(u: np.ndarray, s: np.ndarray, b: np.ndarray) -> np.ndarray:
    """How far ``u`` lies outside the region of contact state ``s`` (0 inside)."""
    return np.where(s > 0, np.maximum(b - u, 0.0),
                    np.where(s < 0, np.maximum(u + b, 0.0),
                             np.maximum(np.abs(u) - b, 0.0)))
