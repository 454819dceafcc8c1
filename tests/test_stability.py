"""Floquet stability: exact monodromy, Magnus integration and Hill's method.

Every check is against something computed independently of the code under test:
the analytic multipliers of a linear system, Liouville's formula, ``solve_ivp`` of the
variational equation along the HB trajectory with switching instants found by
``brentq``, and shooting on the nonlinear equations of motion.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.linalg import expm
from scipy.optimize import brentq, linear_sum_assignment

from geardyn import (
    Backlash,
    ConfigError,
    Forcing,
    GearPair,
    HarmonicBasis,
    System,
    TrigTerm,
    solve_periodic,
)
from geardyn.stability.floquet import FloquetResult, contact_schedule, floquet, monodromy
from geardyn.stability.hill import hill, snap_unpaired

# -- systems and solutions ---------------------------------------------------------------------
N_OSC = 40


def oscillator(stiffness_variation: tuple[TrigTerm, ...] = ()) -> System:
    """1-DOF oscillator on a preloaded dead zone: lightly damped, several coexisting orbits."""
    return System(
        mass=[[1.0]],
        damping=[[0.05]],
        stiffness=[[0.0]],
        backlash=[Backlash(coordinate=[1.0], load=[1.0], stiffness=1.0, half_gap=1.0,
                           stiffness_variation=stiffness_variation)],
        forcing=[Forcing(0, cos=0.5, dof=1), Forcing(1, cos=0.3, dof=1)],
    )


def oscillator_solution(omega: float, guess: tuple[float, float, float],
                        system: System | None = None):
    """Solve from ``x = a0 + a1 cos + b1 sin`` (the static start lies inside the gap)."""
    init = np.zeros((1, 2 * N_OSC + 1))
    init[0, :3] = guess
    return solve_periodic(system or oscillator(), omega, N_OSC, initial=init)


# branches of the oscillator (found by arc-length continuation while writing these tests)
STABLE_LOW = (0.6, (1.5, 0.5, 0.0))  # no impact, amplitude 0.468
SADDLE = (0.6, (1.5, -1.0, 0.0))  # middle branch, amplitude 1.573, multiplier +4.035
STABLE_HIGH = (0.85, (1.5, 3.0, 0.0))  # double-sided impacts, amplitude 5.314
FLIP = (0.56, (0.6, 2.07, 0.51))  # double-sided impacts, multiplier -1.382


@pytest.fixture(scope="module")
def gear_system() -> System:
    return GearPair(f0=0.0).to_system().system


@pytest.fixture(scope="module")
def gear_solutions(gear_system):
    return {W: solve_periodic(gear_system, W, 30) for W in (3.0, 6.0, 9.0)}


@pytest.fixture(scope="module")
def osc_solutions():
    return {name: oscillator_solution(W, g) for name, (W, g) in
            {"stable_low": STABLE_LOW, "saddle": SADDLE, "stable_high": STABLE_HIGH,
             "flip": FLIP}.items()}


def match_error(a: np.ndarray, b: np.ndarray) -> float:
    """Largest distance between two multiplier sets after optimal pairing."""
    cost = np.abs(np.asarray(a)[:, None] - np.asarray(b)[None, :])
    rows, cols = linear_sum_assignment(cost)
    return float(cost[rows, cols].max())


# -- an independent model of the variational equation -----------------------------------------
def trig(terms, omega: float, tau: float, derivative: int = 0) -> float:
    """``sum c cos(h W tau) + s sin(h W tau)`` (or its tau-derivative), written out again."""
    out = 0.0
    for t in terms:
        w = t.harmonic * omega
        c, s = np.cos(w * tau), np.sin(w * tau)
        out += (t.cos * c + t.sin * s) if derivative == 0 else w * (t.sin * c - t.cos * s)
    return out


def element_k(e: Backlash, omega: float, tau: float) -> float:
    return e.stiffness * (1.0 + trig(e.stiffness_variation, omega, tau))


def jacobian(system: System, omega: float, tau: float, chi: np.ndarray) -> np.ndarray:
    n = system.n_dof
    K = np.array(system.stiffness, dtype=float)
    for c, e in zip(chi, system.backlash, strict=True):
        K += c * element_k(e, omega, tau) * np.outer(e.load, e.coordinate)
    minv = np.linalg.inv(system.mass)
    return np.block([[np.zeros((n, n)), np.eye(n)], [-minv @ K, -minv @ system.damping]])


def brentq_switches(sol, n_grid: int = 4000) -> np.ndarray:
    """Switching instants in ``[0, T]`` by sign changes on a grid and ``brentq`` on ``sol.u``."""
    T = sol.period
    grid = np.linspace(0.0, T, n_grid + 1)
    out = [0.0, T]
    for i, e in enumerate(sol.system.backlash):
        for level in (e.half_gap, -e.half_gap):
            f = lambda tau, i=i, level=level: float(sol.u(np.array(tau), i)) - level  # noqa: E731
            vals = sol.u(grid, i) - level
            for k in np.nonzero(np.sign(vals[:-1]) * np.sign(vals[1:]) < 0)[0]:
                out.append(brentq(f, grid[k], grid[k + 1], xtol=1e-15, rtol=1e-15))
    return np.unique(np.array(out))


def integrated_monodromy(sol) -> np.ndarray:
    """``solve_ivp`` of ``Phi' = A(tau) Phi`` along the HB trajectory, split at the switches."""
    system, W = sol.system, sol.omega
    n2 = 2 * system.n_dof
    breaks = brentq_switches(sol)
    phi = np.eye(n2)
    for a, b in zip(breaks[:-1], breaks[1:], strict=True):
        mid = np.array(0.5 * (a + b))
        chi = np.array([float(abs(float(sol.u(mid, i))) > e.half_gap) if e.half_gap else 1.0
                        for i, e in enumerate(system.backlash)])

        def rhs(tau, y, chi=chi):
            return (jacobian(system, W, tau, chi) @ y.reshape(n2, n2)).ravel()

        r = solve_ivp(rhs, (a, b), phi.ravel(), method="DOP853", rtol=1e-12, atol=1e-14)
        phi = r.y[:, -1].reshape(n2, n2)
    return phi


def forcing(system: System, omega: float, tau: float) -> np.ndarray:
    f = np.zeros(system.n_dof)
    for term in system.forcing:
        f[term.dof - 1] += omega**term.omega_power * trig([term], omega, tau)
    return f


def shooting(sol, iterations: int = 8) -> tuple[np.ndarray, np.ndarray]:
    """Newton shooting on the nonlinear equations, variational equation alongside.

    Each contact state is integrated separately (terminal events at ``u = +-b``), so the
    integrator never steps over a kink. Returns the initial state and the monodromy of
    the true periodic orbit next to the HB solution.
    """
    system, W, T = sol.system, sol.omega, sol.period
    n = system.n_dof
    e = system.backlash[0]  # one element suffices here
    b = e.half_gap
    minv = np.linalg.inv(system.mass)

    def u_of(tau, x):
        return e.coordinate @ x - trig(e.offset, W, tau)

    def du_of(tau, v):
        return e.coordinate @ v - trig(e.offset, W, tau, derivative=1)

    def flow(z0):
        tau, z, phi = 0.0, z0.copy(), np.eye(2 * n)
        u = u_of(0.0, z[:n])
        state = 1 if u > b else (-1 if u < -b else 0)
        while tau < T - 1e-14:
            def rhs(t, y, state=state):
                x, v = y[:n], y[n:2 * n]
                u = u_of(t, x)
                g = 0.0 if state == 0 else u - state * b
                acc = minv @ (forcing(system, W, t) - system.damping @ v
                              - system.stiffness @ x - element_k(e, W, t) * g * e.load)
                A = jacobian(system, W, t, np.array([float(state != 0)]))
                return np.concatenate([v, acc, (A @ y[2 * n:].reshape(2 * n, 2 * n)).ravel()])

            events = []
            for level, direction in ((b, -1 if state == 1 else 1), (-b, 1 if state == -1 else -1)):
                if (state == 1 and level < 0) or (state == -1 and level > 0):
                    continue
                ev = lambda t, y, level=level: u_of(t, y[:n]) - level  # noqa: E731
                ev.terminal, ev.direction = True, direction
                events.append(ev)
            r = solve_ivp(rhs, (tau, T), np.concatenate([z, phi.ravel()]), method="DOP853",
                          rtol=1e-12, atol=1e-13, events=events)
            y = r.y[:, -1]
            tau, z, phi = r.t[-1], y[:2 * n], y[2 * n:].reshape(2 * n, 2 * n)
            if r.status == 1:  # crossed a level: the state flips between gap and contact
                du = du_of(tau, z[n:])
                state = 0 if state != 0 else (1 if du > 0 else -1)
        return z, phi

    z0 = np.concatenate([sol.displacement(np.array([0.0]))[:, 0],
                         sol.velocity(np.array([0.0]))[:, 0]])
    for _ in range(iterations):
        zT, phi = flow(z0)
        step = np.linalg.solve(phi - np.eye(2 * n), -(zT - z0))
        z0 = z0 + step
        if np.max(np.abs(step)) < 1e-11:
            break
    _, phi = flow(z0)
    return z0, phi


# -- (a) linear systems --------------------------------------------------------------------------
@pytest.mark.parametrize("omega", [2.5, 6.0])
def test_linear_gear_pair_multipliers_are_analytic(gear_system, omega):
    linear = gear_system.with_half_gaps(0.0)
    sol = solve_periodic(linear, omega, 10)
    res = floquet(sol)
    n = linear.n_dof
    A = np.block([[np.zeros((n, n)), np.eye(n)],
                  [-np.linalg.solve(linear.mass, linear.linear_stiffness()),
                   -np.linalg.solve(linear.mass, linear.damping)]])
    expected = np.exp(np.linalg.eigvals(A) * sol.period)
    assert match_error(res.multipliers, expected) < 1e-13
    assert np.allclose(res.monodromy, expm(A * sol.period), rtol=0, atol=1e-13)
    assert res.stable and res.method == "exact"
    assert contact_schedule(sol).n_intervals == 1


def test_system_without_elements():
    s = System(mass=[[2.0]], damping=[[0.1]], stiffness=[[3.0]], forcing=[Forcing(1, cos=1.0)])
    sol = solve_periodic(s, 1.3, 4)
    lam = np.roots([2.0, 0.1, 3.0])
    assert match_error(floquet(sol).multipliers, np.exp(lam * sol.period)) < 1e-13


def test_undamped_linear_system_is_not_asymptotically_stable():
    s = System(mass=[[1.0]], damping=[[0.0]], stiffness=[[1.0]], forcing=[Forcing(1, cos=1.0)])
    res = floquet(solve_periodic(s, 1.7, 4))
    assert np.allclose(np.abs(res.multipliers), 1.0, atol=1e-13)
    assert not res.stable  # |mu| = 1: not below 1 - tol


# -- (b) Liouville -----------------------------------------------------------------------------
@pytest.mark.parametrize("omega", [3.0, 6.0, 9.0])
def test_liouville_gear_pair_with_impacts(gear_solutions, omega):
    sol = gear_solutions[omega]
    assert sol.impact().regime == "double_sided"  # the schedule really switches
    res = floquet(sol)
    assert contact_schedule(sol).n_intervals >= 5
    expected = np.exp(-np.trace(np.linalg.solve(sol.system.mass, sol.system.damping))
                      * sol.period)
    assert res.det == pytest.approx(expected, rel=1e-8)
    assert res.liouville_error < 1e-8


@pytest.mark.parametrize("name", ["stable_low", "saddle", "stable_high", "flip"])
def test_liouville_oscillator(osc_solutions, name):
    sol = osc_solutions[name]
    res = floquet(sol)
    assert res.det == pytest.approx(np.exp(-0.05 * sol.period), rel=1e-8)


# -- (c) exact monodromy against independent integration ---------------------------------------
@pytest.mark.parametrize("case", ["gear6", "gear9", "saddle", "flip", "stable_high"])
def test_exact_monodromy_matches_integration(gear_solutions, osc_solutions, case):
    sol = gear_solutions[float(case[4:])] if case.startswith("gear") else osc_solutions[case]
    phi = monodromy(sol, "exact")
    ref = integrated_monodromy(sol)
    assert np.max(np.abs(phi - ref)) <= 1e-6 * max(1.0, np.max(np.abs(ref)))
    # integrate = exact when the stiffness is constant (the Magnus steps are exact then)
    assert np.allclose(monodromy(sol, "integrate"), phi, rtol=1e-12, atol=1e-13)


@pytest.mark.parametrize("name", ["saddle", "stable_high"])
def test_multipliers_of_true_orbit_by_shooting(osc_solutions, name):
    """The HB orbit (40 harmonics) is close to the true one, so are its multipliers.

    Measured: the exact monodromy of the HB orbit is off by 2.6e-5 (saddle) and 1.0e-5
    (stable_high) from the true orbit's, Hill's method by only 8e-7 and 5e-7.
    """
    sol = osc_solutions[name]
    z0, phi = shooting(sol)
    assert np.max(np.abs(z0[:1] - sol.displacement(np.array([0.0]))[:, 0])) < 1e-5
    true = np.linalg.eigvals(phi)
    scale = max(1.0, floquet(sol).max_modulus)
    assert match_error(floquet(sol).multipliers, true) < 1e-4 * scale
    assert match_error(hill(sol).multipliers, true) < 5e-6 * scale


def test_subharmonic_basis_squares_the_monodromy(gear_system, gear_solutions):
    sol1 = gear_solutions[6.0]
    sol2 = solve_periodic(gear_system, 6.0, HarmonicBasis(60, 2), initial=sol1)
    assert sol2.period == pytest.approx(2 * sol1.period)
    phi1 = monodromy(sol1)
    assert np.allclose(monodromy(sol2), phi1 @ phi1, rtol=0, atol=1e-12)


# -- (d) Hill's method against the exact monodromy ---------------------------------------------
@pytest.mark.parametrize(
    ("name", "stable", "kind"),
    [("stable_low", True, "complex"), ("stable_high", True, "complex"),
     ("saddle", False, "real+"), ("flip", False, "real-")],
)
@pytest.mark.parametrize("selection", ["centroid", "imag"])
def test_hill_matches_exact(osc_solutions, name, stable, kind, selection):
    sol = osc_solutions[name]
    exact = floquet(sol)
    h = hill(sol, selection=selection)
    assert exact.stable is stable and h.stable is stable
    assert exact.leading_kind == kind and h.leading_kind == kind
    assert h.multipliers.size == 2
    # truncation of the Hill matrix (40 harmonics) is the error here: 1.3e-4 for the flip
    assert match_error(h.multipliers, exact.multipliers) < 2e-4 * max(1.0, exact.max_modulus)
    # copies lambda + i k nu are not selected twice: the flip pair is -1.38 and -0.41
    assert np.allclose(np.exp(h.exponents * sol.period), h.multipliers)


def test_snap_unpaired_makes_lone_multipliers_real():
    T = 2.0
    half = np.pi / T  # nu/2
    lone = np.array([0.1 + 1j * (half + 1e-6), -0.3 + 1j * (half - 2e-6)])  # two flips
    snapped = snap_unpaired(lone, T)
    assert np.allclose(snapped.imag, half) and np.allclose(snapped.real, lone.real)
    assert np.allclose(np.exp(snapped * T).imag, 0.0, atol=1e-14)
    pair = np.array([0.1 + 1j * (half - 1e-4), 0.1 - 1j * (half - 1e-4)])  # near-flip pair
    assert np.array_equal(snap_unpaired(pair, T), pair)


def test_hill_converges_to_exact_with_harmonics(osc_solutions):
    sol = osc_solutions["saddle"]
    exact = floquet(sol).multipliers
    errors = [match_error(hill(sol, N).multipliers, exact) for N in (20, 40, 80)]
    assert errors[2] < errors[0] / 10  # about N^-3 in practice
    assert errors[2] < 1e-5


def test_hill_gear_pair(gear_solutions):
    sol = gear_solutions[6.0]
    h = hill(sol)
    assert h.multipliers.size == 4
    assert match_error(h.multipliers, floquet(sol).multipliers) < 1e-5


# -- (e) time-varying mesh stiffness -----------------------------------------------------------
@pytest.fixture(scope="module")
def varying_gear():
    s = GearPair(f0=0.0).to_system().system
    e = dataclasses.replace(s.backlash[0],
                            stiffness_variation=(TrigTerm(1, cos=0.2, sin=0.1),
                                                 TrigTerm(2, cos=0.05)))
    s = dataclasses.replace(s, backlash=(e,))
    return solve_periodic(s, 6.0, 30)


def test_varying_stiffness_integrate_matches_solve_ivp(varying_gear):
    sol = varying_gear
    assert sol.impact().regime == "double_sided"
    ref = integrated_monodromy(sol)
    res = floquet(sol)
    assert res.method == "integrate"
    assert np.max(np.abs(res.monodromy - ref)) <= 1e-8 * np.max(np.abs(ref))
    assert res.liouville_error < 1e-10
    # the stiffness variation matters: the constant-stiffness multipliers differ
    const = dataclasses.replace(sol.system, backlash=(dataclasses.replace(
        sol.system.backlash[0], stiffness_variation=()),))
    mu_const = floquet(solve_periodic(const, 6.0, 30)).multipliers
    assert match_error(res.multipliers, mu_const) > 1e-4


def test_magnus_is_sixth_order(varying_gear):
    ref = integrated_monodromy(varying_gear)
    err = [np.max(np.abs(monodromy(varying_gear, "integrate", steps_per_cycle=m) - ref))
           for m in (8, 16)]
    assert err[0] / err[1] > 30  # 2^6 = 64 for a sixth-order scheme


def test_varying_stiffness_oscillator_hill(varying_gear):
    variation = (TrigTerm(1, cos=0.3),)
    sol = oscillator_solution(*STABLE_HIGH, system=oscillator(variation))
    res = floquet(sol)
    assert res.liouville_error < 1e-10
    assert np.max(np.abs(res.monodromy - integrated_monodromy(sol))) < 1e-7
    assert match_error(hill(sol).multipliers, res.multipliers) < 1e-4
    assert match_error(hill(varying_gear).multipliers, floquet(varying_gear).multipliers) < 1e-5


def test_exact_method_refuses_varying_stiffness(varying_gear):
    with pytest.raises(ConfigError, match="stiffness_variation"):
        monodromy(varying_gear, "exact")


# -- API ---------------------------------------------------------------------------------------
def test_result_fields(osc_solutions):
    res = floquet(osc_solutions["saddle"])
    assert isinstance(res, FloquetResult)
    with pytest.raises(dataclasses.FrozenInstanceError):
        res.stable = True  # type: ignore[misc]
    assert np.all(np.diff(np.abs(res.multipliers)) <= 0)
    assert res.max_modulus == pytest.approx(abs(res.multipliers[0]))
    assert res.monodromy.shape == (2, 2)
    assert np.allclose(np.exp(res.exponents * res.period), res.multipliers)


@pytest.mark.parametrize("bad", [{"method": "rk4"}, {"steps_per_cycle": 0}])
def test_bad_options(osc_solutions, bad):
    with pytest.raises(ConfigError):
        monodromy(osc_solutions["saddle"], **bad)
    with pytest.raises(ConfigError):
        hill(osc_solutions["saddle"], selection="nearest")
