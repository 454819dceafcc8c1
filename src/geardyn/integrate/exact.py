"""Exact event-driven integration of a system with constant element stiffness (issue 11).

Model. Between contact changes every element ``e`` is in one state ``s_e`` in ``{-1, 0, +1}``
and its dead-zone force is linear, ``g(u) = |s_e| (u - s_e b_e)``, so with constant element
stiffness the equations of motion (module :mod:`geardyn.model.system`)

    M x'' + C x' + K x + sum_e load_e k0_e g(w_e . x - E_e(tau)) = F(tau)

are linear with constant coefficients under trigonometric forcing. Appending the forcing's
oscillators to the state, ``y = [x, v, 1, cos(w_1 tau), sin(w_1 tau), ..., sin(w_m tau)]`` with
``w_j = h_j W`` the distinct harmonics of forcing and offsets (``omega_power`` factors included),
makes them autonomous and homogeneous: ``y' = L_s y`` with the block upper-triangular
generator

    L_s = [[0, I, 0], [-M^-1 K_s, -M^-1 C, M^-1 B_s], [0, 0, R]],
    K_s = K + sum_e |s_e| k0_e load_e w_e^T,
    B_s = [F0 + sum_e |s_e| k0_e load_e (E0_e + s_e b_e), Fc_1 + ..., Fs_1 + ..., ...],

``R`` the rotation generators ``[[0, -w_j], [w_j, 0]]`` (:func:`._exact_kernels.build_generator`).
``y(tau + r) = exp(L_s r) y(tau)`` is exact for constant and harmonic forcing and for any
stiffness, a singular one included (a free rigid-body mode in the gap is a Jordan block of
``L_s``: we never diagonalise; the exponential is a Taylor polynomial of the scaled
generator, see below). ``u_e = c_e . y`` with ``c_e = [w_e, 0, -E0_e, -Ec_e1, -Es_e1, ...]``.

Time-varying element stiffness makes ``L_s`` depend on ``tau``: there is no closed form, and
we refuse such systems with a :class:`ConfigError` naming the Newmark method rather than
approximate them silently (the Magnus scheme of :mod:`geardyn.stability.floquet` would be the
way to extend this).

Grid. A fixed step ``h = T / N`` (``N`` grid steps per base period ``T = 2 pi / W``, so every
period starts on a grid point) with ``|D L_s D^-1|_F h <= step_norm`` (default 1) for every
contact state, ``D`` a diagonal scaling that balances ``x`` against ``v`` (by the highest
stiffness rate) and the oscillator states against the forcing they carry (a triangle
inequality over the elements bounds every state's norm, so the rule holds for all ``3^n_el``
states without visiting them). Per state, built lazily in a small direct-mapped cache:
``exp(L_s h)`` (degree-``P`` Taylor/Horner in the scaled coordinates, ``P ~ 19`` for a
remainder ``<= 1e-17``), the bound constants below and, for the frequency derivative, a Van
Loan block. A full step costs one ``2n x N`` matrix-vector product; the oscillator states
are reset from an exact table at every grid point (``cos(2 pi (h_j k mod N) / N)``), so no
phase error accumulates.

Event detection with a guarantee. ``G`` denotes an event function of element ``e`` in its
current state, signed so that ``G >= 0`` there (``u - b`` in state ``+1``, ``-u - b`` in
``-1``, ``b - u`` and ``u + b`` in the gap); a contact change is a crossing of ``G`` below
zero.

1. Every step is first tested cheaply. The cubic Hermite interpolant ``H`` of ``u`` from its
   exact end values and slopes satisfies ``|u - H| <= max|u''''| h^4 / 384`` on the step, and
   ``|u''''(r)| = |c~^T L~^4 y~(r)| <= |c~^T L~^4|_2 exp(max(0, mu) h) |y~(0)|_2`` with
   ``~`` the scaled quantities and ``mu >= mu_2(L~)`` (Gershgorin bound of the logarithmic norm,
   ``|exp(L~ r)|_2 <= exp(mu r)``). If ``[min H - delta, max H + delta]`` lies inside the
   current state's region (``delta`` that bound plus a rounding margin), no crossing can occur
   in the step. Nearly every step passes this test.
2. A step that fails it is resolved exactly: ``y(tau_k + t w) = sum_{k<=P} t^k p_k + r(t)``,
   ``p_k = (w L_s)^k y / k!``, ``|r~| <= alpha^(P+1) / (P+1)! e^alpha |y~|`` (``alpha >=
   |L~| w``), so ``G`` is a polynomial in ``t in [0, 1]`` up to a margin ``m`` (that remainder
   plus the rounding of the coefficients: ``m ~ 1e-13 |c~| |y~|``). The powers
   ``M_k = (h L_s)^k / k!`` are formed once per contact state, so that ``p_k = (w/h)^k M_k y``
   for any segment: the coefficients of ``u`` are ``(w/h)^k (c M_k) . y`` (``P + 1`` dot
   products) and the state, the tangent and the sensitivity at the end of a segment are one
   Horner sum of precomputed matrices (no chain of matrix-vector products). The polynomial lies in
   the convex hull of its Bernstein coefficients on any sub-interval. Sub-intervals are
   visited in time order (left half first): one whose coefficients are all ``>= -m`` holds
   no significant crossing; one whose right end lies below ``-m`` and whose coefficients
   decrease (so does ``G``) holds exactly the first crossing, located by safeguarded Newton
   until ``|G|`` is at its evaluation round-off (at a grazing crossing that is ``sqrt(eps)``
   in time). Hence **every excursion of ``G`` below ``-m`` is found, the first one first**, no
   matter how short, grazing included; excursions shallower than ``m`` (round-off in ``u``)
   are grazes without contact.
3. At the crossing the element switches and the rest of the step is resolved again from the
   event point in the new state. There the function leading back starts on its threshold:
   ``t`` is divided out of its polynomial (``u``, ``u'``, ``u''`` are continuous across the
   switch, so up to ``t^3``), which keeps its sign on ``(0, 1]`` and its roots.

No saltation. The dead-zone force is continuous in ``u``, so the vector field is continuous
across every switching surface: the saltation matrix ``I + (f+ - f-) n^T / (n^T f-)`` is the
identity, and the Jacobian of the flow (the monodromy, over a period) is the product of the
homogeneous blocks ``exp(A_s r)`` of the same exponentials (``A_s`` the ``[x, v]`` block of
``L_s``). The same holds for the frequency derivative: in the time-scaled form ``sigma = W
tau`` the period is fixed (``2 pi n``), switching instants move with ``W`` but contribute
``(f+ - f-) dsigma/dW = 0``, and ``eta = dy/dW`` obeys ``eta' = L_s eta + S_s y`` with
``S_s = dL_s/dW - L_s / W`` (on the ``[x, v]`` rows; written in ``tau``); over a step that is
the lower-left block of ``exp([[L, 0], [S, L]] h)`` (Van Loan). Tests compare both with finite
differences of the map.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from geardyn import aot
from geardyn.errors import ConfigError, IntegrationError, require
from geardyn.integrate import _constants as C
from geardyn.integrate._excitation import Excitation, static_equilibrium
from geardyn.model.system import System

#: the compiled kernels (ahead of time where installed, else JIT: :mod:`geardyn.aot`)
K = aot.lazy("exact")

__all__ = ["ExactEvents", "ExactOptions", "ExactPropagator", "ExactTrajectory"]


@dataclass(frozen=True)
class ExactOptions:
    """Options of the exact integrator.

    ``step_norm``: bound on ``|D L_s D^-1|_F h`` of every contact state (the grid step in units
    of the fastest time scale); it trades grid steps against steps resolved by Taylor
    polynomials and never changes results beyond round-off. ``max_events_per_step``: guard
    against chatter. ``max_abs``: blow-up threshold on ``|x|, |v|``. ``cache_slots``: contact
    states whose matrices are kept (all of them up to 4 nonlinear elements).
    """

    step_norm: float = 1.0
    max_events_per_step: int = 1000
    max_abs: float = 1e12
    cache_slots: int = 81

    def __post_init__(self) -> None:
        require(math.isfinite(self.step_norm) and 0.0 < self.step_norm <= 1.5, "step_norm",
                "in (0, 1.5]", self.step_norm)
        for name in ("max_events_per_step", "cache_slots"):
            v = getattr(self, name)
            require(isinstance(v, int | np.integer) and not isinstance(v, bool) and v >= 1,
                    name, "an integer >= 1", v)
        require(self.max_abs > 0, "max_abs", "> 0", self.max_abs)


#: (frozen: one instance serves every propagator built without options)
_DEFAULT_OPTIONS = ExactOptions()


@dataclass(frozen=True)
class ExactEvents:
    """Contact changes: instants ``tau``, the ``element`` that switched, its new ``state`` and
    the state ``z = [x, v]`` (``2n x n_events``) there."""

    tau: np.ndarray
    element: np.ndarray
    state: np.ndarray
    z: np.ndarray = field(repr=False)

    def __len__(self) -> int:
        return int(self.tau.size)


@dataclass(frozen=True)
class ExactTrajectory:
    """One run of :meth:`ExactPropagator.trajectory` over ``n_periods`` base periods from
    ``tau = tau0`` (a period start).

    ``z_end`` the final ``[x, v]``; ``poincare`` (``2n x (n_periods + 1)``) the state at every
    period start; ``monodromy`` the Jacobian of ``z_end`` with respect to the initial ``z``
    (``None`` if not requested); ``dW`` the derivative of ``z_end`` with respect to ``W`` at
    fixed phase ``W tau`` (``None`` if not requested); ``events``; ``knots``: the state at
    every grid point (``knot_tau``, ``knot_z``, contact states ``knot_s``) when recorded;
    ``stats``: counters.
    """

    z0: np.ndarray
    z_end: np.ndarray
    poincare: np.ndarray = field(repr=False)
    monodromy: np.ndarray | None
    dW: np.ndarray | None
    events: ExactEvents
    knot_tau: np.ndarray | None = field(repr=False)
    knot_z: np.ndarray | None = field(repr=False)
    knot_s: np.ndarray | None = field(repr=False)
    s0: np.ndarray = field(repr=False, default=None)
    stats: dict = field(default_factory=dict)


def _binomials(p: int) -> np.ndarray:
    b = np.zeros((p + 1, p + 1))
    for i in range(p + 1):
        for k in range(i + 1):
            b[i, k] = math.comb(i, k)
    return b


_BINOM = _binomials(C.PMAX)

_STATUS_TEXT = {
    C.STATUS_BLOWUP: "exact solution blew up (|x| or |v| above max_abs, or non-finite)",
    C.STATUS_CHATTER: "contact chatter: more than max_events_per_step switches in one step or "
                      "repeated switches without progress",
}


@dataclass(frozen=True)
class _Static:
    """What a propagator needs of its system that does not depend on ``W`` (kept per system:
    a frequency continuation builds a propagator at every corrector step)."""

    n: int
    m: int
    N: int
    ne: int
    hs: np.ndarray
    hs_int: np.ndarray
    Minv: np.ndarray
    MK: np.ndarray
    MC: np.ndarray
    ML: np.ndarray
    WC: np.ndarray
    EO: np.ndarray
    gap: np.ndarray
    nonlin: np.ndarray
    base: np.ndarray
    crow: np.ndarray
    forcing: tuple
    #: ``(omega_power, M^-1 F_p)``: the forcing matrix of each power, ``MF = sum W^p M^-1 F_p``
    mf_terms: tuple
    w_r: float
    c_norm: float
    e_norm: np.ndarray
    #: events per grid step seen so far (sizes the event buffers of the next runs)
    hints: dict = field(default_factory=dict)
    #: oscillator tables by steps per period (a continuation's grids repeat)
    tables: dict = field(default_factory=dict)
    #: the frequency-independent factors of :func:`._exact_kernels.norm_bound` (the
    #: nonlinear elements')
    bound_parts: tuple = ()
    #: ``mf_terms`` as arrays for the compiled set-up: the powers, the matrices stacked
    mf_pws: np.ndarray = None
    mf_stack: np.ndarray = None


_STATIC: dict[int, tuple[System, _Static]] = {}


def varying_element(system: System) -> int | None:
    """Index of the first element whose stiffness varies in time (``None``: the exact method
    applies, every contact state being linear time-invariant)."""
    for i, e in enumerate(system.backlash):
        if e.stiffness_variation and e.stiffness != 0.0:
            return i
    return None


def applies(system: System) -> bool:
    """Whether the exact (and shooting) methods apply: no element stiffness varies in time.
    The rule of the problem that picks them by default, never of the machine."""
    return varying_element(system) is None


def require_time_invariant(system: System, what: str = "method exact",
                           other: str = "method newmark") -> None:
    """A one-line :class:`ConfigError` naming ``other`` when the exact method does not apply."""
    i = varying_element(system)
    if i is not None:
        raise ConfigError(f"{what}: needs time-invariant element stiffness "
                          f"(system.backlash[{i + 1}].stiffness_variation is set); use {other}")


def _static(system: System) -> _Static:
    hit = _STATIC.get(id(system))
    if hit is not None and hit[0] is system:
        return hit[1]
    require_time_invariant(system)
    ex = Excitation.from_system(system, 1.0)
    n, ne = system.n_dof, system.n_elements
    hs_int = np.asarray(ex.harmonics, dtype=np.int64)
    m = hs_int.size
    col = {int(h): j for j, h in enumerate(hs_int)}
    Minv = np.linalg.inv(np.asarray(system.mass))
    MK = Minv @ np.asarray(system.stiffness)
    MC = Minv @ np.asarray(system.damping)
    ML = (ex.k0[:, None] * ex.load) @ Minv.T if ne else np.zeros((0, n))
    WC = np.array(ex.coord, dtype=float).reshape(ne, n)
    EO = np.zeros((ne, 1 + 2 * m))
    EO[:, 0] = ex.E0
    EO[:, 1::2] = ex.Ec
    EO[:, 2::2] = ex.Es
    gap = np.array(ex.gap, dtype=float)
    nonlin = (gap > 0.0).astype(np.int64)
    N = 2 * n + 1 + 2 * m
    crow = np.zeros((ne, N))
    crow[:, :n] = WC
    crow[:, 2 * n:] = -EO
    forcing = []
    for f in system.forcing:
        if f.harmonic == 0:  # sin(0 tau) = 0: the sin part of harmonic 0 never acts
            forcing.append((f.dof - 1, 0, -1, f.cos, 0.0, f.omega_power))
        else:
            j = col[f.harmonic]
            forcing.append((f.dof - 1, 1 + 2 * j, 2 + 2 * j, f.cos, f.sin, f.omega_power))
    terms: dict[float, np.ndarray] = {}
    for dof, cc, cs, fc, fs, pw in forcing:
        F = terms.setdefault(float(pw), np.zeros((n, 1 + 2 * m)))
        F[dof, cc] += fc
        if cs >= 0:
            F[dof, cs] += fs
    mf_terms = tuple((pw, Minv @ F) for pw, F in terms.items())
    K_all = MK + (ML.T @ WC if ne else 0.0)
    w_r = math.sqrt(max(np.linalg.norm(MK, 2), np.linalg.norm(K_all, 2)))
    ml_norm = np.linalg.norm(ML, axis=1) if ne else np.zeros(0)
    e_norm = np.zeros(1 + m)
    e_norm[0] = float(np.sum(ml_norm * (np.abs(EO[:, 0]) + gap)))
    for j in range(m):
        e_norm[1 + j] = float(np.sum(ml_norm * np.hypot(EO[:, 1 + 2 * j], EO[:, 2 + 2 * j])))
    st = _Static(n=n, m=m, N=N, ne=ne, hs=hs_int.astype(float), hs_int=hs_int, Minv=Minv,
                 MK=MK, MC=MC, ML=ML, WC=WC, EO=EO, gap=gap, nonlin=nonlin,
                 base=np.where(nonlin == 1, 0, 1).astype(np.int64), crow=crow,
                 forcing=tuple(forcing), mf_terms=mf_terms, w_r=w_r,
                 c_norm=float(np.linalg.norm(MC, 2)),
                 e_norm=e_norm,
                 bound_parts=(ML[nonlin != 0], WC[nonlin != 0],
                              EO[nonlin != 0, 1:],
                              np.abs(EO[nonlin != 0, 0]) + gap[nonlin != 0]),
                 mf_pws=np.array([pw for pw, _ in mf_terms], dtype=float),
                 mf_stack=(np.ascontiguousarray(np.stack([F for _, F in mf_terms]))
                           if mf_terms else np.zeros((0, n, 1 + 2 * m))))
    if len(_STATIC) >= 16:
        _STATIC.pop(next(iter(_STATIC)))
    _STATIC[id(system)] = (system, st)
    return st


# ---- set-up of a propagator (NumPy: once per propagator, not worth compiling) --------------------
def _frequency_arrays(st: _Static, W: float):
    """The frequency-dependent arrays of a propagator: ``MF = M^-1 [F0, Fc_1, Fs_1, ...]``
    with ``W**omega_power``, its ``W``-derivative ``MFW``, the scaling ``d`` (x by the highest
    stiffness rate ``w_r``, each oscillator pair by its largest coupling into the
    accelerations over ``w_r``) and the rates ``om = h_j W``, by
    :func:`._exact_kernels.frequency_setup` (compiled: a frequency continuation builds a
    propagator at every corrector step, and in NumPy these small-array operations cost
    more than the rest of the set-up)."""
    n, m = st.n, st.m
    MF = np.empty((n, 1 + 2 * m))
    MFW = np.empty((n, 1 + 2 * m))
    d = np.empty(2 * n + 1 + 2 * m)
    om = np.empty(m)
    K.frequency_setup(float(W), st.mf_pws, st.mf_stack, st.hs, float(st.w_r),
                      float(st.c_norm), st.e_norm, n, MF, MFW, d, om)
    return MF, MFW, d, om


def _osc_table(nsp: int, hs: np.ndarray) -> np.ndarray:
    """``table[k] = [1, cos(2 pi r_jk / nsp), sin(...), ...]`` with ``r_jk = h_j k mod nsp``:
    the exact oscillator states at the grid points of one period (each angle's cosine and
    sine computed once, never by a recurrence)."""
    ang = (2.0 * math.pi / nsp) * np.arange(nsp)
    c, s = np.cos(ang), np.sin(ang)
    table = np.empty((nsp, 1 + 2 * hs.size))
    table[:, 0] = 1.0
    r = (np.arange(nsp)[:, None] * hs[None, :]) % nsp
    table[:, 1::2] = c[r]
    table[:, 2::2] = s[r]
    return table


#: the extremes table of a run that takes none (:meth:`ExactPropagator._run`; never written)
_NO_EXTREMES = np.zeros((0, 5))


class ExactPropagator:
    """Exact flow of ``system`` at base frequency ``W`` (module docstring).

    ``align``: a recording grid of ``align`` points per period that the step grid must
    contain (its step count per period becomes a multiple of ``align``), so recording on it
    costs nothing. Raises :class:`ConfigError` for a time-varying element stiffness.

    States passed in and out are ``z = [x_1..x_n, v_1..v_n]``; times are ``tau``.
    """

    def __init__(self, system: System, omega: float, options: ExactOptions | None = None, *,
                 align: int | None = None):
        if not isinstance(system, System):
            raise ConfigError(f"system: must be a geardyn System (got {type(system).__name__})")
        require(math.isfinite(omega) and omega > 0, "omega", "a finite number > 0", omega)
        st = _static(system)
        self.system = system
        self.omega = W = float(omega)
        self.options = options = options or _DEFAULT_OPTIONS
        n, m, N, ne = st.n, st.m, st.N, st.ne
        self.n, self.m, self.N, self.n_elements = n, m, N, ne
        self._static = st
        MF, MFW, d, om = _frequency_arrays(st, W)
        self.scaling = d
        T = 2.0 * np.pi / W
        self.period = T
        # the grid: a bound on |L~_s|_F over every state (base state + element increments)
        L = np.empty((N, N))
        sysf0 = self._pack(st.MK, st.MC, MF, MFW, st.ML, st.WC, st.EO, st.gap, om, d,
                           np.zeros((1, 1 + 2 * m)), st.crow, st.crow, np.zeros(ne),
                           np.zeros((1, ne)), np.zeros((1, ne)), 0.0)
        sysi0 = (n, m, 1, st.nonlin)
        K.build_generator(st.base, sysf0, sysi0, L)
        ML, WC, EO1, e0b = st.bound_parts
        self.norm_bound = float(K.norm_bound(L, d, n, ML, WC, EO1, e0b))
        n_min = max(1, int(math.ceil(T * self.norm_bound / options.step_norm)))
        if align is not None:
            require(isinstance(align, int | np.integer) and align >= 1, "steps_per_period",
                    "an integer >= 1", align)
            nsp = int(align) * int(math.ceil(n_min / int(align)))
        else:
            nsp = n_min
        self.steps_per_period = nsp
        self.align = align
        self.h = h = T / nsp
        table = st.tables.get(nsp)
        if table is None:
            if len(st.tables) >= 8:
                st.tables.pop(next(iter(st.tables)))
            table = st.tables[nsp] = _osc_table(nsp, st.hs_int)
        self._table = table
        crow = st.crow
        cdrow = crow @ L  # u' = c L y: the same in every contact state (u is C^1)
        cd = crow / d
        ctn = np.sqrt((cd * cd).sum(axis=1))  # |c_e / d|_2
        self._crow, self._cdrow = crow, cdrow
        self._nonlin = st.nonlin
        self._gap = st.gap
        self._nonlin_list, self._gap_list = st.nonlin.tolist(), st.gap.tolist()
        # the oscillator parts of u_e, u_e' and |y~|^2 at every grid point of a period (the
        # grid step forms u, u' at its end from [x, v] and these)
        n2 = 2 * n
        uo = table @ crow[:, n2:].T
        duo = table @ cdrow[:, n2:].T
        self._uo = uo
        # max_k |table~[k]|^2: each cos/sin pair has modulus 1 (to rounding, hence the
        # factor), so it is d_1^2 + sum_j d_cj^2 with no pass over the table
        do = d[n2:]
        on2 = float(do[0] * do[0] + (do[1::2] * do[1::2]).sum()) * (1.0 + 16.0 * C.EPS)
        self._sysf = self._pack(st.MK, st.MC, MF, MFW, st.ML, st.WC, st.EO, st.gap, om, d,
                                table, crow, cdrow, ctn, uo, duo, on2)
        self._sysi = (n, m, nsp, st.nonlin)
        self._sysx = np.array([h, T, W])
        self._generators: dict = {}
        self._bounds: dict = {}
        self._excitation = None
        slots = int(min(options.cache_slots, 3 ** int(st.nonlin.sum())))
        # Taylor powers up to the degree the norm bound needs (every state's degree is below)
        pcap = int(K.taylor_degree(self.norm_bound * h)) + 1
        self._cache = (np.full(slots, -1, dtype=np.int64), np.empty((slots, N, N)),
                       np.empty((slots, 2 * n, N)), np.empty((slots, 2 * n, N)),
                       np.zeros(slots, dtype=np.int64), np.empty((slots, 2 * n, N)),
                       np.empty((slots, max(ne, 1))), np.zeros(slots, dtype=np.int64),
                       np.empty(slots), np.empty(slots), np.empty((slots, N, (pcap + 1) * 2 * n)),
                       np.empty((slots, max(ne, 1), N, pcap + 1)),
                       np.empty((slots, N, (pcap + 1) * 2 * n)),
                       np.empty((slots, max(1, nsp.bit_length()), 2 * n, 2 * n)),
                       np.empty(slots), np.empty((slots, nsp, 2 * n)))

    @property
    def excitation(self) -> Excitation:
        """The system's harmonic tables at ``W`` (:class:`~._excitation.Excitation`)."""
        if self._excitation is None:
            self._excitation = Excitation.from_system(self.system, self.omega)
        return self._excitation

    @staticmethod
    def _pack(MK, MC, MF, MFW, ML, WC, EO, gap, om, d, table, crow, cdrow, ctn, uo, duo, on2):
        c = np.ascontiguousarray
        return (c(MK), c(MC), c(MF), c(MFW), c(ML.reshape(-1, MK.shape[0])),
                c(WC.reshape(-1, MK.shape[0])), c(EO), c(gap), c(om), c(d), c(table),
                c(_BINOM), c(crow), c(cdrow), c(ctn), c(uo, dtype=float), c(duo, dtype=float),
                np.array([float(on2)]))

    # -- states ---------------------------------------------------------------------------------
    def oscillators(self, tau: float) -> np.ndarray:
        """``[1, cos(w_j tau), sin(w_j tau), ...]`` at ``tau`` (exact; by the table on grid)."""
        k, th = self._grid(tau)
        if th == 0.0:
            return self._table[k % self.steps_per_period].copy()
        ph = self.excitation.harmonics * self.omega * float(tau)
        out = np.ones(1 + 2 * self.m)
        out[1::2] = np.cos(ph)
        out[2::2] = np.sin(ph)
        return out

    def augment(self, z: np.ndarray, tau: float = 0.0) -> np.ndarray:
        """The augmented state ``[x, v, 1, cos, sin, ...]`` of ``z = [x, v]`` at ``tau``."""
        z = self._state(z)
        return np.concatenate([z, self.oscillators(tau)])

    def deflections(self, z: np.ndarray, tau: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """``u_e`` and ``u_e'`` of every element at ``(z, tau)``."""
        y = self.augment(z, tau)
        return self._crow @ y, self._cdrow @ y

    def grid_deflections(self, x: np.ndarray, k0: int) -> np.ndarray:
        """``u_e`` (``n_el x K``) at the grid points ``k0, ..., k0 + K - 1`` from the
        displacements ``x`` there (``n x K``): ``w_e . x - E_e`` with ``E_e`` from the exact
        oscillator table (no trigonometric evaluation)."""
        x = np.asarray(x, dtype=float)
        k = (int(k0) + np.arange(x.shape[1])) % self.steps_per_period
        return self._crow[:, : self.n] @ x + self._uo[k].T

    def classify(self, z: np.ndarray, tau: float = 0.0) -> np.ndarray:
        """Contact states at ``(z, tau)``; on a threshold the sign of ``u'`` (then ``u''``)
        decides, and the resolution of the first step corrects what these cannot."""
        return self._classify(self.augment(z, tau))

    def _classify(self, y: np.ndarray) -> np.ndarray:
        """Contact states at the augmented state ``y``; on a threshold the sign of ``u'``
        decides (the resolution of the first step corrects what it cannot: a start on the
        threshold is divided out)."""
        out = []
        for u, du, b, nl in zip((self._crow @ y).tolist(), (self._cdrow @ y).tolist(),
                                self._gap_list, self._nonlin_list, strict=True):
            if not nl or u > b or (u == b and du > 0.0):
                out.append(1)
            elif u < -b or (u == -b and du < 0.0):
                out.append(-1)
            else:
                out.append(0)
        return np.array(out, dtype=np.int64)

    def generator(self, s) -> np.ndarray:
        """``L_s`` of contact states ``s`` (module docstring)."""
        L = np.empty((self.N, self.N))
        K.build_generator(np.asarray(s, dtype=np.int64), self._sysf, self._sysi, L)
        return L

    def static_state(self) -> np.ndarray:
        """The equilibrium under the mean forcing and mean offsets at rest, ``z = [x, 0]``
        (:func:`~geardyn.integrate.static_equilibrium` at this ``W``)."""
        return np.concatenate([static_equilibrium(self.system, self.omega), np.zeros(self.n)])

    def generator_cached(self, s) -> np.ndarray:
        """:meth:`generator`, kept per contact state."""
        key = tuple(int(v) for v in s)
        L = self._generators.get(key)
        if L is None:
            L = self._generators[key] = self.generator(s)
        return L

    @property
    def taylor_degree(self) -> int:
        """Taylor degree that evaluates ``exp(L_s r) y`` to round-off for every ``r <= h``."""
        return int(K.taylor_degree(self.norm_bound * self.h))

    def derivative_bound(self, row: np.ndarray, s) -> float:
        """``|row~ L~_s^4|_2 sup_{r<=h} |exp(L~_s r)|_2``: bounds the fourth derivative of
        ``f = row . y`` per unit ``|y~|_2`` over a step in contact state ``s`` (module doc)."""
        key = (row.tobytes(), tuple(int(v) for v in s))
        out = self._bounds.get(key)
        if out is None:
            d = self.scaling
            Lt = d[:, None] * self.generator_cached(s) / d[None, :]
            sym = 0.5 * (Lt + Lt.T)
            diag = np.diag(sym)
            mu = float(np.max(diag + np.sum(np.abs(sym), axis=1) - np.abs(diag)))
            v = row / d
            for _ in range(4):
                v = v @ Lt
            out = self._bounds[key] = float(np.linalg.norm(v) * math.exp(max(0.0, mu) * self.h))
        return out

    def _state(self, z) -> np.ndarray:
        z = np.array(z, dtype=float).reshape(-1)
        n2 = 2 * self.n
        if z.size != n2 or not math.isfinite(float(z.sum())):
            raise ConfigError(f"y0: must be {n2} finite numbers [x, v] (got {z.tolist()!r})")
        return z

    def _grid(self, tau: float) -> tuple[int, float]:
        """Grid step ``k`` and offset ``th in [0, h)`` of ``tau`` (``tau_k = (k // N) T +
        (k % N) h``); offsets within ``1e-13 h`` of a grid point snap to it."""
        T, h, nsp = self.period, self.h, self.steps_per_period
        p = math.floor(tau / T)
        r = tau - p * T
        j = math.floor(r / h)
        th = r - j * h
        if th >= h * (1.0 - 1e-13):
            j, th = j + 1, 0.0
        elif th <= 1e-13 * h:
            th = 0.0
        return p * nsp + j, th

    def _grid_many(self, taus: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`_grid` of many instants at once (the same arithmetic, vectorised)."""
        T, h, nsp = self.period, self.h, self.steps_per_period
        p = np.floor(taus / T)
        r = taus - p * T
        j = np.floor(r / h)
        th = r - j * h
        up = th >= h * (1.0 - 1e-13)
        j = np.where(up, j + 1, j)
        th = np.where(up | (th <= 1e-13 * h), 0.0, th)
        return (p * nsp + j).astype(np.int64), th

    def grid_time(self, k: int) -> float:
        nsp = self.steps_per_period
        return (k // nsp) * self.period + (k % nsp) * self.h

    # -- the compiled run -----------------------------------------------------------------------
    def _run(self, z0, tau0: float, n_steps: int, *, s0=None, tangent=None, want_dW=False,
             lyap=False, rec=None, n_poi=0, samples=None, store_events=True, extremes=None,
             period_offset=0):
        n2 = 2 * self.n
        z0 = self._state(z0)
        k0, th0 = self._grid(tau0)
        y = np.concatenate([z0, self.oscillators(tau0)])
        if s0 is None:
            s = self._classify(y)
        else:
            s = np.array(s0, dtype=np.int64)
        Y = (np.zeros((n2, 0)) if tangent is None
             else np.array(tangent, dtype=float).reshape(n2, -1).copy(order="C"))
        eta = np.zeros(n2)
        rs, rstride, rcount = rec if rec is not None else (0, 1, 0)
        rec_z = np.zeros((n2, rcount))
        rec_s = np.zeros((self.n_elements, rcount), dtype=np.int64)
        poi_z = np.zeros((n2, n_poi))
        log_growth = np.zeros(max(n_poi - 1, 0))
        if samples is None:
            sk, sth = np.zeros(0, dtype=np.int64), np.zeros(0)
        else:
            sk, sth = samples
        samp_z = np.zeros((n2, sk.size))
        # event buffer sized from the last run (a retry repeats the whole run)
        per_step = self._static.hints.get("events_per_step", 0.0)
        cap = int(64 + 1.5 * per_step * (n_steps + 1)) if store_events else 0
        counters = np.zeros(C.N_COUNTERS, dtype=np.int64)
        # extremes and contact-state visits over the grid points ext_lo..ext_hi (run-relative
        # ``extremes = (first, last)`` grid points from k0; none: an empty table)
        ext_lo, ext_hi = (k0 + extremes[0], k0 + extremes[1]) if extremes else (0, -1)
        n_ext = self.n_elements if extremes else 0
        builds = 0  # state builds of earlier tries (a retry finds their slots built)
        while True:
            ext = _NO_EXTREMES
            if n_ext:
                ext = np.zeros((n_ext, 5))
                ext[:, 0] = np.inf
                ext[:, 1] = -np.inf
            ev_tau = np.zeros(cap)
            ev_elem = np.zeros(cap, dtype=np.int64)
            ev_state = np.zeros(cap, dtype=np.int64)
            ev_z = np.zeros((n2, cap))
            yy, ss, YY, ee = y.copy(), s.copy(), Y.copy(), eta.copy()
            builds += int(counters[C.C_BUILDS])
            counters[:] = 0
            status, k_end = K.propagate(
                yy, ss, k0, th0, int(n_steps), bool(want_dW), YY, ee, bool(lyap), self._sysf,
                self._sysi, self._sysx, self._cache, int(rs), int(rstride), rec_z, rec_s,
                poi_z, log_growth, sk, sth, samp_z, bool(store_events), ev_tau, ev_elem,
                ev_state, ev_z, counters, float(self.options.max_abs),
                int(self.options.max_events_per_step), int(ext_lo), int(ext_hi), ext)
            if status == C.STATUS_EVENT_CAPACITY:
                cap = max(4 * cap, int(counters[C.C_EVENTS]) * 2)
                continue
            break
        if status != C.STATUS_OK:
            # period_offset: earlier periods of a run continued in pieces
            raise IntegrationError(_STATUS_TEXT[status], where=f"W={self.omega:.6g}",
                                   time=self.grid_time(int(k_end))
                                   + period_offset * self.period)
        n_ev = int(counters[C.C_EVENTS]) if store_events else 0
        if counters[C.C_STEPS]:
            h = self._static.hints
            rate = float(counters[C.C_EVENTS]) / float(counters[C.C_STEPS])
            h["events_per_step"] = max(h.get("events_per_step", 0.0), rate)
        events = ExactEvents(ev_tau[:n_ev].copy(), ev_elem[:n_ev].copy(),
                             ev_state[:n_ev].copy(), ev_z[:, :n_ev].copy())
        stats = {
            "grid_steps": int(counters[C.C_STEPS]),
            "grid_steps_per_period": self.steps_per_period,
            "flagged_steps": int(counters[C.C_FLAGGED]),
            "events": int(counters[C.C_EVENTS]),
            "taylor_segments": int(counters[C.C_TAYLOR]),
            "zero_length_events": int(counters[C.C_ZERO]),
            "state_builds": builds + int(counters[C.C_BUILDS]),
            "subdivisions": int(counters[C.C_SPLITS]),
        }
        return dict(y=yy, s=ss, Y=YY, eta=ee, rec_z=rec_z, rec_s=rec_s, poi_z=poi_z,
                    log_growth=log_growth, samp_z=samp_z, events=events, stats=stats, s0=s,
                    extremes=ext)

    # -- public API -----------------------------------------------------------------------------
    def sample(self, y0, taus, tau0: float = 0.0) -> np.ndarray:
        """The exact ``[x, v]`` (``2n x len(taus)``) at ``taus >= tau0`` from ``y0`` at ``tau0``."""
        taus = np.asarray(taus, dtype=float).reshape(-1)
        require(bool(np.all(np.isfinite(taus))) and (taus.size == 0 or taus.min() >= tau0),
                "taus", f"finite and >= tau0 = {tau0}", taus.min() if taus.size else taus)
        order = np.argsort(taus, kind="stable")
        sk, sth = self._grid_many(taus[order])
        k0, th0 = self._grid(tau0)
        k_last = int(sk.max()) if sk.size else k0
        n_steps = k_last - k0 + (1 if sth.size and sth[-1] > 0 else 0)
        r = self._run(y0, tau0, max(n_steps, 0), samples=(sk, sth), store_events=False)
        out = np.empty_like(r["samp_z"])
        out[:, order] = r["samp_z"]
        return out

    def flow(self, y0, tau0: float, tau1: float) -> np.ndarray:
        """``[x, v]`` at ``tau1`` from ``y0`` at ``tau0``."""
        require(np.isfinite(tau1) and tau1 >= tau0, "tau1", f"finite and >= tau0 = {tau0}",
                tau1)
        return self.sample(y0, [tau1], tau0)[:, 0]

    def trajectory(self, y0, n_periods: int = 1, *, tau0: float = 0.0,
                   monodromy: bool = True, dW: bool = False, knots: bool = False,
                   events: bool = True, s0=None) -> ExactTrajectory:
        """``n_periods`` base periods from ``y0`` at the period start ``tau0`` (see
        :class:`ExactTrajectory`)."""
        require(isinstance(n_periods, int | np.integer) and n_periods >= 0, "n_periods",
                "an integer >= 0", n_periods)
        k0, th0 = self._grid(tau0)
        require(th0 == 0.0 and k0 % self.steps_per_period == 0, "tau0",
                "a multiple of the base period", tau0)
        nsp = self.steps_per_period
        n_steps = int(n_periods) * nsp
        tangent = np.eye(2 * self.n) if monodromy else None
        rec = (k0, 1, n_steps + 1) if knots else None
        r = self._run(y0, tau0, n_steps, s0=s0, tangent=tangent, want_dW=dW, rec=rec,
                      n_poi=int(n_periods) + 1, store_events=events or knots)
        ktau = kz = ks = None
        if knots:
            kk = k0 + np.arange(n_steps + 1)
            ktau = (kk // nsp) * self.period + (kk % nsp) * self.h
            kz, ks = r["rec_z"], r["rec_s"]
        return ExactTrajectory(
            z0=self._state(y0), z_end=r["y"][: 2 * self.n].copy(), poincare=r["poi_z"],
            monodromy=r["Y"] if monodromy else None, dW=r["eta"] if dW else None,
            events=r["events"], knot_tau=ktau, knot_z=kz, knot_s=ks, s0=r["s0"],
            stats=r["stats"])

    def poincare(self, y0, n_periods: int = 1) -> tuple[np.ndarray, np.ndarray, ExactEvents]:
        """``(z(n T), monodromy, events)`` of ``n_periods`` base periods from ``y0`` at 0."""
        t = self.trajectory(y0, n_periods, monodromy=True)
        return t.z_end, t.monodromy, t.events

    def lyapunov(self, y0, n_periods: int, *, n_warm: int = 0, direction=None
                 ) -> tuple[float, np.ndarray, np.ndarray]:
        """Largest Lyapunov exponent (per unit ``tau``) from the tangent of the exact flow.

        The tangent is the homogeneous block of the same exponentials (no saltation, module
        docstring), started along ``direction`` (default
        :func:`geardyn.integrate.tangent.start_direction`), carried
        through ``n_warm`` periods, then renormalised once per period over ``n_periods``.
        Returns ``(exponent, log growth per period, final z)``.
        """
        for name, v, lo in (("n_periods", n_periods, 1), ("n_warm", n_warm, 0)):
            require(isinstance(v, int | np.integer) and v >= lo, name, f"an integer >= {lo}",
                    v)
        n2 = 2 * self.n
        if direction is None:
            from geardyn.integrate.tangent import start_direction

            d = start_direction(self.n)
        else:
            d = np.array(direction, dtype=float).reshape(n2)
        total = int(n_warm) + int(n_periods)
        r = self._run(y0, 0.0, total * self.steps_per_period, tangent=d[:, None], lyap=True,
                      n_poi=total + 1, store_events=False)
        g = r["log_growth"][int(n_warm):]
        return float(np.sum(g) / (g.size * self.period)), g, r["y"][:n2].copy()


def run_exact(system: System, omega: float, n_periods: int, x0: np.ndarray, v0: np.ndarray,
              plan, steps_per_period: int, options: ExactOptions | None = None,
              period_offset: int = 0, prepared: ExactPropagator | None = None):
    """:func:`geardyn.integrate.simulate`'s back end for ``method="exact"``: ``n_periods``
    from ``(x0, v0)`` at ``tau = 0``, recording per ``plan`` on the grid of
    ``steps_per_period`` points per period (exact at every sample)."""
    from geardyn.integrate.response import RawRun

    nsp = int(steps_per_period)
    prop = prepared
    if prop is None or (plan.count and (prop.align is None or prop.steps_per_period % nsp)):
        prop = ExactPropagator(system, omega, options, align=nsp if plan.count else None)
    r_ = prop.steps_per_period // nsp if plan.count else 1
    rec = (plan.start * r_, plan.stride * r_, plan.count) if plan.count else None
    import time

    t0 = time.perf_counter()
    z0 = np.concatenate([np.asarray(x0, dtype=float), np.asarray(v0, dtype=float)])
    r = prop._run(z0, 0.0, int(n_periods) * prop.steps_per_period, rec=rec,
                  n_poi=int(n_periods) + 1, store_events=False, period_offset=period_offset)
    wall = time.perf_counter() - t0
    n = system.n_dof
    stats = dict(r["stats"])
    stats["events_per_period"] = stats["events"] / max(int(n_periods), 1)
    return RawRun(
        tau=plan.times(nsp, prop.period), x=r["rec_z"][:n], v=r["rec_z"][n:],
        x_poincare=r["poi_z"][:n], v_poincare=r["poi_z"][n:], steps=stats["grid_steps"],
        wall_time=wall, stats=stats)
