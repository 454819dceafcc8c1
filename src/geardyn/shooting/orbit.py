"""A periodic orbit of the exact Poincare map, with the measurement interface of
:class:`geardyn.harmonic.solution.PeriodicSolution` (so continuation events, branch tables
and plots treat both alike).

Everything is evaluated from the exact flow: the orbit keeps its state at every grid point
and switching instant of one period (the *knots*), and a value inside a knot interval is the
Taylor polynomial of ``exp(L_s r)`` of that interval's contact state (``r <= h``, exact to
round-off, :mod:`geardyn.integrate.exact`). Extremes are exact too: a cubic-Hermite bound on
every interval (values and slopes at the knots, the fourth-derivative bound of the
integrator) selects the intervals that can hold an extreme beyond the best knot value, and on
those Newton on the derivative of the Taylor polynomial locates it to round-off.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from geardyn import aot
from geardyn.harmonic.solution import ImpactInfo, classify_impact
from geardyn.integrate.exact import ExactEvents, ExactPropagator, ExactTrajectory
from geardyn.model.system import System
from geardyn.stability.floquet import (
    STABILITY_TOL,
    FloquetResult,
    liouville_determinant,
    real_if_close,
    sort_by_modulus,
)
from geardyn.status import Outcome, Status

#: the exact integrator's compiled kernels (:mod:`geardyn.aot`)
_K = aot.lazy("exact")


@dataclass(frozen=True)
class Knots:
    """States of one orbit period at every grid point and switching instant, in time order:
    ``tau`` (``K``), augmented states ``y`` (``N x K``), contact states ``s`` (``n_el x K``,
    the state in effect after the knot)."""

    tau: np.ndarray
    y: np.ndarray
    s: np.ndarray


def merge_knots(prop: ExactPropagator, traj: ExactTrajectory) -> Knots:
    """Grid knots and events of ``traj`` (recorded with ``knots=True``) in one time order
    (:func:`geardyn.integrate._exact_kernels.merge_knots`)."""
    gt, gz, gs = traj.knot_tau, traj.knot_z, traj.knot_s
    ev = traj.events
    total = gt.size + len(ev)
    tau = np.empty(total)
    y = np.empty((prop.N, total))
    s = np.empty((gs.shape[0], total), dtype=np.int64)
    _K.merge_knots(gt, gz, gs, prop._table, prop.steps_per_period, ev.tau, ev.element,
                   ev.state, ev.z, prop._static.hs * prop.omega, tau, y, s)
    return Knots(tau, y, s)


def _taylor_eval(prop: ExactPropagator, s: np.ndarray, Y: np.ndarray, r: np.ndarray,
                 P: int) -> np.ndarray:
    """``exp(L_s r_j) Y[:, j]`` for one contact state (``r <= h``)."""
    L = prop.generator_cached(s)
    term = Y.copy()
    acc = Y.copy()
    for k in range(1, P + 1):
        term = (L @ term) * (r / k)
        acc += term
    return acc


def evaluate_knots(prop: ExactPropagator, knots: Knots, taus: np.ndarray) -> np.ndarray:
    """Augmented states ``y(taus)`` (``N x len(taus)``), ``taus`` within the knots' span."""
    taus = np.asarray(taus, dtype=float).reshape(-1)
    i = np.clip(np.searchsorted(knots.tau, taus, side="right") - 1, 0, knots.tau.size - 1)
    r = taus - knots.tau[i]
    out = np.empty((knots.y.shape[0], taus.size))
    P = prop.taylor_degree
    states = knots.s[:, i]
    codes = (states + 1).T @ (3 ** np.arange(states.shape[0])) if states.size else np.zeros(
        taus.size, dtype=np.int64)
    for c in np.unique(codes):
        sel = np.flatnonzero(codes == c)
        out[:, sel] = _taylor_eval(prop, states[:, sel[0]], knots.y[:, i[sel]], r[sel], P)
    return out


@dataclass(frozen=True)
class PeriodicOrbit(Outcome):
    """A periodic orbit of period ``periods * T`` (``T = 2 pi / W``) found by shooting.

    ``state`` is ``z = [x, v]`` at ``tau = 0``; ``monodromy`` the exact Jacobian of the
    ``periods``-fold Poincare map there (its eigenvalues are the Floquet multipliers: no
    saltation, :mod:`geardyn.integrate.exact`); ``events`` the contact changes over one orbit
    period; ``converged``, ``iterations``, ``residual`` (``max |P(z) - z| / scale``),
    ``message`` as for :func:`geardyn.shoot`. ``history``: the residual per Newton iteration.
    """

    system: System
    omega: float
    periods: int
    state: np.ndarray
    monodromy: np.ndarray
    events: ExactEvents = field(repr=False)
    converged: bool = True
    iterations: int = 0
    residual: float = 0.0
    message: str = ""
    history: tuple[float, ...] = ()
    meta: dict = field(default_factory=dict, compare=False, repr=False)
    knots: Knots = field(default=None, repr=False, compare=False)
    propagator: ExactPropagator = field(default=None, repr=False, compare=False)

    def __post_init__(self) -> None:
        z = np.array(self.state, dtype=float)
        z.setflags(write=False)
        object.__setattr__(self, "state", z)
        object.__setattr__(self, "_memo", {})

    method = "shooting"

    @property
    def status(self) -> Status:
        """:class:`~geardyn.status.Status` of the shooting Newton that found the orbit."""
        if self.converged:
            return Status.SUCCESS
        text = self.message.lower()
        return (Status.MAX_ITERATIONS if "iterations" in text else
                Status.NONFINITE if "finite" in text else Status.STAGNATED)

    # -- time --------------------------------------------------------------------------------
    @property
    def period(self) -> float:
        """Period of the orbit in ``tau``: ``2 pi periods / W``."""
        return 2.0 * np.pi * self.periods / self.omega

    def _z(self, tau) -> np.ndarray:
        tau = np.asarray(tau, dtype=float)
        t = np.mod(tau.reshape(-1), self.period)
        y = evaluate_knots(self.propagator, self.knots, t)
        n2 = 2 * self.system.n_dof
        return y[:n2].reshape((n2,) + tau.shape)

    def displacement(self, tau) -> np.ndarray:
        """``x(tau)``, shape ``(n_dof,) + tau.shape`` (exact)."""
        return self._z(tau)[: self.system.n_dof]

    def velocity(self, tau) -> np.ndarray:
        """``dx/dtau`` (exact)."""
        return self._z(tau)[self.system.n_dof:]

    def q(self, tau, index: int = 0) -> np.ndarray:
        """Element coordinate ``q = w . x`` at ``tau``."""
        return np.tensordot(self.system.backlash[index].coordinate, self.displacement(tau),
                            axes=(0, 0))

    def u(self, tau, index: int = 0) -> np.ndarray:
        """Element deflection ``u = q - E(tau)`` (the dead-zone argument)."""
        tau = np.asarray(tau, dtype=float)
        E = self.propagator.excitation.offset(tau)[index]
        return self.q(tau, index) - E

    # -- stability ------------------------------------------------------------------------------
    @property
    def multipliers(self) -> np.ndarray:
        """Floquet multipliers: eigenvalues of the monodromy, by modulus (descending)."""
        return self.floquet.multipliers

    @property
    def floquet(self) -> FloquetResult:
        """The multipliers as a :class:`~geardyn.stability.floquet.FloquetResult`
        (``method="shooting"``; ``det_liouville`` checks ``det`` of the exact monodromy)."""
        out = self._memo.get("floquet")
        if out is None:
            phi = np.asarray(self.monodromy)
            mu = real_if_close(sort_by_modulus(np.linalg.eigvals(phi)))
            mm = float(np.abs(mu[0]))
            out = self._memo["floquet"] = FloquetResult(
                multipliers=mu, max_modulus=mm, stable=bool(mm < 1.0 - STABILITY_TOL),
                monodromy=phi, det=float(np.linalg.det(phi)),
                det_liouville=liouville_determinant(self.system, self.period),
                period=self.period, method="shooting", tol=STABILITY_TOL)
        return out

    @property
    def stable(self) -> bool:
        return self.floquet.stable

    # -- measures --------------------------------------------------------------------------------
    def _rows(self, index: int, which: str) -> tuple[np.ndarray, np.ndarray]:
        prop = self.propagator
        if which == "u":
            return prop._crow[index], prop._cdrow[index]
        if which != "q":
            from geardyn.errors import ConfigError

            raise ConfigError(f"which: must be 'q' or 'u' (got {which!r})")
        row = np.zeros(prop.N)
        row[: self.system.n_dof] = self.system.backlash[index].coordinate
        drow = np.zeros(prop.N)
        drow[self.system.n_dof: 2 * self.system.n_dof] = self.system.backlash[index].coordinate
        return row, drow

    def _knot_states(self) -> tuple[np.ndarray, np.ndarray]:
        out = self._memo.get("knot_states")
        if out is None:
            out = self._memo["knot_states"] = knot_states(self.propagator, self.knots)
        return out

    def extremes(self, index: int = 0, which: str = "q") -> tuple[float, float]:
        """Exact min and max over the orbit of ``q`` or ``u`` of element ``index``."""
        key = ("extremes", index, which)
        out = self._memo.get(key)
        if out is None:
            row, drow = self._rows(index, which)
            out = self._memo[key] = exact_extremes(self.propagator, self.knots, row, drow,
                                                   self._knot_states())
        return out

    def amplitude(self, index: int = 0) -> float:
        """Half the peak-to-peak of ``q`` of element ``index``."""
        lo, hi = self.extremes(index, "q")
        return 0.5 * (hi - lo)

    def impact(self, index: int = 0) -> ImpactInfo:
        """Impact regime of element ``index`` from the exact extremes of ``u`` and the exact
        switching instants (``contact_fraction``, ``switches`` per orbit period)."""
        key = ("impact", index)
        info = self._memo.get(key)
        if info is not None:
            return info
        e = self.system.backlash[index]
        lo, hi = self.extremes(index, "u")
        regime, flank = classify_impact(lo, hi, e.half_gap)
        if e.half_gap == 0.0:
            frac, switches = 1.0, 0
        else:
            sel = self.events.element == index
            t_ev = self.events.tau[sel]
            s_ev = self.events.state[sel]
            s0 = int(self.knots.s[index, 0])
            bounds = np.concatenate([[0.0], t_ev, [self.period]])
            states = np.concatenate([[s0], s_ev])
            frac = float(np.sum(np.diff(bounds)[states != 0]) / self.period)
            switches = int(t_ev.size)
        info = self._memo[key] = ImpactInfo(regime, flank, lo, hi, frac, switches)
        return info

    def coordinate_moments(self, index: int = 0) -> tuple[float, float]:
        """Mean and RMS of the fluctuating part of ``q`` of element ``index`` over the orbit,
        exact: the integrals of ``q`` and ``(q - mean)^2`` over every knot interval are those of
        its Taylor polynomial (:func:`geardyn.shooting.orbit.knot_moments`)."""
        key = ("moments", index)
        hit = self._memo.get(key)
        if hit is None:
            row, _ = self._rows(index, "q")
            hit = self._memo[key] = knot_moments(self.propagator, self.knots, row,
                                                 self._knot_states())
        return hit

    def fourier(self, n_harmonics: int, n_samples: int | None = None) -> np.ndarray:
        """Real Fourier coefficients ``[a0, a1, b1, ..., aN, bN]`` per DOF (``n_dof x (2N+1)``)
        in the phase ``W tau / periods``: the layout of :class:`PeriodicSolution` (a basis
        with ``subharmonic = periods``), to start a harmonic-balance solve warm.

        By FFT of ``n_samples`` exact samples (default ``max(4096, 16 N)`` rounded up to a
        power of two). ``x`` is ``C^2`` with jumps in ``x'''`` at the switches, so its
        coefficients fall like ``n^-4`` and the aliasing error of harmonic ``n`` like
        ``(n_samples - n)^-4`` (tests check it against a doubled ``n_samples``).
        """
        from geardyn.errors import require
        from geardyn.harmonic.basis import to_real

        require(isinstance(n_harmonics, int | np.integer) and n_harmonics >= 0, "n_harmonics",
                "an integer >= 0", n_harmonics)
        if n_samples is None:
            n_samples = 1 << max(12, int(math.ceil(math.log2(16 * max(n_harmonics, 1)))))
        require(n_samples > 2 * n_harmonics, "n_samples", f"> 2 n_harmonics = "
                f"{2 * n_harmonics}", n_samples)
        tau = np.arange(n_samples) * (self.period / n_samples)
        x = self.sample(tau)[: self.system.n_dof]
        c = np.fft.rfft(x, axis=1) / n_samples
        return to_real(c, int(n_harmonics))

    def sample(self, tau) -> np.ndarray:
        """``[x, v]`` at sorted or unsorted ``tau`` in ``[0, period]`` by the compiled flow
        from ``state`` (faster than :meth:`displacement` for many points)."""
        return self.propagator.sample(self.state, np.mod(np.asarray(tau, dtype=float),
                                                         self.period))

    def waveform(self, n_samples: int = 1024) -> dict[str, np.ndarray]:
        """One orbit period sampled uniformly: ``tau``, every ``x_i``, ``v_i``, ``q_e``, ``u_e``
        (the columns of :meth:`PeriodicSolution.waveform`)."""
        tau = np.arange(n_samples) * (self.period / n_samples)
        z = self.sample(tau)
        n = self.system.n_dof
        out: dict[str, np.ndarray] = {"tau": tau}
        for i, name in enumerate(self.system.labels):
            out[name] = z[i]
        for i, name in enumerate(self.system.labels):
            out["v" + name[1:] if name.startswith("x") else "v_" + name] = z[n + i]
        E = self.propagator.excitation.offset(tau)
        for e in range(self.system.n_elements):
            suffix = "" if self.system.n_elements == 1 else str(e + 1)
            q = self.system.backlash[e].coordinate @ z[:n]
            out["q" + suffix] = q
            out["u" + suffix] = q - E[e]
        return out

    def as_dict(self) -> dict:
        """JSON-ready summary."""
        return {
            "omega_base": self.omega, "period_tau": self.period, "periods": self.periods,
            "state": self.state.tolist(), "converged": self.converged,
            "iterations": self.iterations, "residual": self.residual, "message": self.message,
            "method": self.method,
            "multipliers": [[float(m.real), float(m.imag)] for m in self.multipliers],
            "events": int(len(self.events)),
            "impact": [self.impact(i).__dict__ for i in range(self.system.n_elements)],
        }


def knot_states(prop: ExactPropagator, knots: Knots) -> tuple[np.ndarray, np.ndarray]:
    """``(Ls, codes)``: the generator ``Ls[c]`` of every contact state the knot intervals visit
    and the index ``codes[k]`` into it of interval ``k``."""
    s = knots.s
    ne = s.shape[0]
    n_int = max(knots.tau.size - 1, 0)
    codes = ((s[:, :-1] + 1).T @ (3 ** np.arange(ne))).astype(np.int64) if ne else \
        np.zeros(n_int, dtype=np.int64)
    uniq, first, inv = np.unique(codes, return_index=True, return_inverse=True)
    Ls = np.empty((max(uniq.size, 1), prop.N, prop.N))
    for c, k in enumerate(first):
        Ls[c] = prop.generator_cached(s[:, int(k)])
    return Ls, inv.astype(np.int64).reshape(-1)


def knot_moments(prop: ExactPropagator, knots: Knots, row: np.ndarray,
                 states: tuple[np.ndarray, np.ndarray] | None = None) -> tuple[float, float]:
    """Mean and RMS about the mean of ``f = row . y`` over the knots' span, exact to round-off.

    On a knot interval the flow is ``exp(L_s r)`` applied to the knot's state, whose Taylor
    polynomial of degree ``prop.taylor_degree`` is exact for every ``r <= h``: its integrals,
    and those of its square, are sums over its coefficients
    (:func:`geardyn.integrate._exact_kernels.knot_moments`). (Uniform samples cost a Taylor
    evaluation each and converge only like ``n^-4``: ``f`` is ``C^2``, its third derivative
    jumps at the switches.) ``states``: :func:`knot_states` of the knots, if known."""
    Ls, codes = states if states is not None else knot_states(prop, knots)
    mean, rms = _K.knot_moments(knots.tau, knots.y, np.ascontiguousarray(row, dtype=float),
                                Ls, codes, prop.taylor_degree)
    return float(mean), float(rms)


def exact_extremes(prop: ExactPropagator, knots: Knots, row: np.ndarray, drow: np.ndarray,
                   states: tuple[np.ndarray, np.ndarray] | None = None) -> tuple[float, float]:
    """Min and max over the knots' span of ``f = row . y`` (``f' = drow . y``), exact.

    On a knot interval of length ``r`` the cubic Hermite interpolant ``H`` of ``f`` satisfies
    ``|f - H| <= B4 r^4 / 384`` with ``B4`` a bound of the fourth derivative: ``|row~|
    |L~_s|^4 sup|exp(L~_s r)| |y~|``, and ``|L~_s|`` is at most the grid's norm bound for every
    contact state, ``sup|exp| <= exp(bound h)`` (rigorous; crude only by a constant, which lets
    a few more intervals be refined). Intervals whose widened range reaches beyond the best
    value at the knots are refined on their Taylor polynomial
    (:func:`geardyn.integrate._exact_kernels.knot_extremes`).
    """
    Ls, inv = states if states is not None else knot_states(prop, knots)
    nb = prop.norm_bound
    b4 = float(np.linalg.norm(row / prop.scaling)) * nb**4 * math.exp(nb * prop.h)
    lo, hi = _K.knot_extremes(knots.tau, knots.y, knots.s,
                              np.ascontiguousarray(row, dtype=float),
                              np.ascontiguousarray(drow, dtype=float), Ls, inv,
                              prop.scaling, b4,
                              prop.taylor_degree)
    return float(lo), float(hi)
