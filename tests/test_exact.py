"""The exact event-driven integrator (geardyn.integrate.exact) against independent truth:
closed-form linear responses (complex FRF, free motion, a free mass in the gap), the matrix
exponential of scipy, solve_ivp with tight tolerances and events, the kink-restarted
reference integrator, and finite differences of its own Poincare map."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.linalg import expm

import geardyn as g
from geardyn.errors import ConfigError
from geardyn.integrate import ReferenceOptions, simulate, static_equilibrium, steady_state
from geardyn.integrate.exact import ExactOptions, ExactPropagator

TIGHT = ReferenceOptions(rtol=1e-13, atol=1e-13)


def linear_phasors(system: g.System, W: float) -> np.ndarray:
    """Complex amplitudes ``X_h`` of the ``b = 0`` steady state (``x = Re sum X_h e^{ihW tau}``):
    ``(K_lin - (hW)^2 M + i hW C) X_h = F_h + sum_e k0 load_e E_eh`` per harmonic."""
    H = system.max_harmonic()
    table = system.forcing_table(W)
    K = system.linear_stiffness()
    X = np.zeros((system.n_dof, H + 1), dtype=complex)
    for h in range(H + 1):
        f = table[:, h, 0] - 1j * table[:, h, 1]
        for e in system.backlash:
            for t in e.offset:
                if t.harmonic == h:
                    f = f + e.stiffness * e.load * (t.cos - 1j * t.sin)
        Z = K - (h * W) ** 2 * system.mass + 1j * h * W * system.damping
        X[:, h] = np.linalg.solve(Z, f)
    return X


def phasor_state(X: np.ndarray, W: float, tau: np.ndarray) -> np.ndarray:
    h = np.arange(X.shape[1])
    e = np.exp(1j * np.outer(h * W, tau))
    return np.vstack([np.real(X @ e), np.real((X * (1j * h * W)) @ e)])


def oscillator(zeta=0.025, f0=0.5, f1=0.3, k_shaft=0.0) -> g.System:
    """1-DOF on a preloaded dead zone (b = 1): several coexisting orbits (test_stability)."""
    return g.System(
        mass=[[1.0]], damping=[[2 * zeta]], stiffness=[[k_shaft]],
        backlash=[g.Backlash(coordinate=[1.0], load=[1.0], stiffness=1.0, half_gap=1.0)],
        forcing=[g.Forcing(0, cos=f0, dof=1), g.Forcing(1, cos=f1, dof=1)],
    )


def rel_ptp(a: np.ndarray, b: np.ndarray) -> float:
    """Max over rows of max|a - b| relative to the peak-to-peak of ``b``."""
    return float(np.max(np.max(np.abs(a - b), axis=1) / np.ptp(b, axis=1)))


# ---- linear systems: closed forms ---------------------------------------------------------------
@pytest.mark.parametrize("preset", ["table1", "paper"])
def test_linear_gear_pair_follows_the_complex_frf(preset):
    """b = 0: the exact flow from the analytic steady state stays on it (mesh offset, torque
    harmonics and the omega_power = 1 mesh-damping forcing all go in through oscillators)."""
    gs = g.preset(preset).to_system()
    s = gs.system.with_half_gaps(0.0)
    W = gs.base_frequency(0.37)
    X = linear_phasors(s, W)
    prop = ExactPropagator(s, W)
    z0 = phasor_state(X, W, np.zeros(1))[:, 0]
    T = 2 * np.pi / W
    tau = np.sort(np.random.default_rng(1).uniform(0.0, 3 * T, 200))
    got = prop.sample(z0, tau)
    assert rel_ptp(got, phasor_state(X, W, tau)) < 1e-12
    z3, phi, events = prop.poincare(z0, 3)
    assert len(events) == 0
    assert np.max(np.abs(z3 - z0)) < 1e-12 * np.max(np.abs(z0))


def test_linear_monodromy_is_the_matrix_exponential():
    gs = g.GearPair(f0=0.0).to_system()
    s = gs.system.with_half_gaps(0.0)
    W = 4.3
    prop = ExactPropagator(s, W)
    _, phi, _ = prop.poincare(np.zeros(4), 2)
    n = 2
    A = np.zeros((4, 4))
    A[:n, n:] = np.eye(n)
    A[n:, :n] = -np.linalg.solve(s.mass, s.linear_stiffness())
    A[n:, n:] = -np.linalg.solve(s.mass, s.damping)
    ref = expm(A * 2 * (2 * np.pi / W))
    assert np.max(np.abs(phi - ref)) < 1e-13 * max(1.0, np.max(np.abs(ref)))
    mu = np.sort_complex(np.linalg.eigvals(phi))
    assert np.allclose(mu, np.sort_complex(np.exp(np.linalg.eigvals(A) * 4 * np.pi / W)),
                       rtol=1e-11, atol=1e-14)


def test_free_mass_in_the_gap_is_a_jordan_block():
    """K = C = 0 in the gap: x'' = F0 + F1 cos(W tau) until contact, the closed form
    x0 + v0 t + F0 t^2/2 + F1 (1 - cos W t)/W^2 (a modal form fails: the generator is not
    diagonalisable). The contact is reached exactly where the closed form says."""
    F0, F1, W = 0.02, 0.05, 0.7
    s = g.System(mass=[[2.0]], damping=[[0.0]], stiffness=[[0.0]],
                 backlash=[g.Backlash(coordinate=[1.0], load=[1.0], stiffness=3.0,
                                      half_gap=1.0)],
                 forcing=[g.Forcing(0, cos=2 * F0, dof=1), g.Forcing(1, cos=2 * F1, dof=1)])
    x0, v0 = -0.3, 0.11
    prop = ExactPropagator(s, W)

    def free(t):
        return x0 + v0 * t + 0.5 * F0 * t**2 + F1 * (1 - np.cos(W * t)) / W**2

    t_contact = float(__import__("scipy.optimize", fromlist=["brentq"]).brentq(
        lambda t: free(t) - 1.0, 0.0, 20.0, xtol=1e-15))
    tau = np.linspace(0.0, 0.999 * t_contact, 50)
    got = prop.sample([x0, v0], tau)
    assert np.max(np.abs(got[0] - free(tau))) < 1e-13
    traj = prop.trajectory([x0, v0], int(math.ceil(t_contact * W / (2 * np.pi))) + 1)
    assert traj.events.tau[0] == pytest.approx(t_contact, abs=1e-12)
    assert traj.events.state[0] == 1


def test_undamped_contact_is_a_closed_form_bounce():
    """Undamped, unforced: free flight into the flank, a half sine of the contact stiffness
    and back out with the velocity reversed (exactly, since nothing dissipates)."""
    k, b, v0 = 4.0, 1.0, 0.5
    s = g.System(mass=[[1.0]], damping=[[0.0]], stiffness=[[0.0]],
                 backlash=[g.Backlash(coordinate=[1.0], load=[1.0], stiffness=k, half_gap=b)])
    prop = ExactPropagator(s, 1.0)
    t1 = b / v0
    wc = math.sqrt(k)
    t2 = t1 + math.pi / wc
    tau = np.array([0.5 * t1, t1 + 0.3, t2 + 0.7])
    got = prop.sample([0.0, v0], tau)
    want_x = np.array([0.5 * b, b + v0 / wc * math.sin(wc * 0.3), b - v0 * 0.7])
    assert np.max(np.abs(got[0] - want_x)) < 1e-13
    assert got[1, 2] == pytest.approx(-v0, abs=1e-13)


# ---- piecewise-linear systems against the reference integrator -----------------------------------
CASES = [("osc", 0.6, (1.5, 0.0)), ("osc", 0.85, (1.5, 1.2)), ("osc", 0.56, (0.6, 2.0)),
         ("table1", 0.3, None), ("table1", 0.45, None), ("paper", 0.3, None),
         ("paper", 0.5, None)]


def _case(name, omega, start):
    if name == "osc":
        return oscillator(), omega, np.array(start, dtype=float)
    gs = g.preset(name).to_system()
    W = gs.base_frequency(omega)
    return gs.system, W, np.concatenate([static_equilibrium(gs.system, W), np.zeros(2)])


@pytest.mark.parametrize(("name", "omega", "start"), CASES)
def test_matches_the_reference_integrator(name, omega, start):
    """Waveform on a recording grid and Poincare points against solve_ivp (DOP853) restarted
    at every kink with rtol = 1e-13: agreement to ~1e-11 of the peak-to-peak."""
    s, W, z0 = _case(name, omega, start)
    n = s.n_dof
    kw = dict(x0=z0[:n], v0=z0[n:], record="all", steps_per_period=40)
    got = simulate(s, W, 3, method="exact", **kw)
    ref = simulate(s, W, 3, method="reference", options=TIGHT, **kw)
    assert got.stats["events"] == ref.stats["events"] > 0
    assert rel_ptp(got.x, ref.x) < 1e-10
    assert rel_ptp(got.v, ref.v) < 1e-10
    assert np.allclose(got.poincare(), ref.poincare(), rtol=0, atol=1e-10 * np.ptp(ref.x))


def test_events_sit_on_the_thresholds_to_round_off():
    s, W, z0 = _case("table1", 0.3, None)
    prop = ExactPropagator(s, W)
    traj = prop.trajectory(z0, 3)
    ev = traj.events
    assert len(ev) > 100
    e = s.backlash[0]
    u = e.coordinate @ ev.z[:2] - prop.excitation.offset(ev.tau)[0]
    assert np.max(np.abs(np.abs(u) - e.half_gap)) < 1e-12 * max(1.0, np.max(np.abs(u)))


# ---- the guarantee of event detection ----------------------------------------------------------
def _grazing_oscillator(k=1.0, c=0.5):
    """x'' + x + k g(x) = c, b = 1, undamped: the free oscillation ``c + A cos(t - t_p)``
    reaches the upper flank iff ``c + A > 1``, first at ``t_p - arccos((1 - c) / A)``, and
    never the lower one for ``A < 1 + c`` (closed forms)."""
    return g.System(mass=[[1.0]], damping=[[0.0]], stiffness=[[1.0]],
                    backlash=[g.Backlash(coordinate=[1.0], load=[1.0], stiffness=k,
                                         half_gap=1.0)],
                    forcing=[g.Forcing(0, cos=c, dof=1)])


def _free(c, A, tp, t):
    t = np.asarray(t, dtype=float)
    return np.array([c + A * np.cos(t - tp), -A * np.sin(t - tp)])


@pytest.mark.parametrize("delta", [1e-3, 1e-6, 1e-9, 1e-11])
def test_near_grazing_excursion_between_two_grid_points_is_found(delta):
    """Peak ``1 + delta`` reached half-way between two grid points, where both grid values
    lie below the flank (a sign check at the samples sees nothing). The exact integrator
    finds the entry at ``t_p - arccos((1 - c)/A)`` with ``u - b`` at round-off (in time that
    is round-off over the entry slope ``~sqrt(2 delta)``), and the motion after the contact
    agrees with solve_ivp with events and a maximum step far below the contact duration."""
    c = 0.5
    s = _grazing_oscillator(c=c)
    prop = ExactPropagator(s, 1.0, ExactOptions(step_norm=1.5))
    h = prop.h
    A = 1.0 - c + delta
    tp = 10.5 * h  # the peak mid-way between grid points 10 and 11
    z0 = _free(c, A, tp, 0.0)
    grid = prop.sample(z0, h * np.arange(30))[0]
    assert np.all(grid < 1.0)  # the grid itself never sees the contact
    traj = prop.trajectory(z0, 1)
    ev = traj.events
    assert len(ev) == 2 and list(ev.state) == [1, 0]
    t_in = tp - math.acos((1.0 - c) / A)
    slope = A * math.sin(math.acos((1.0 - c) / A))
    assert abs(ev.tau[0] - t_in) <= 1e-13 / slope
    assert np.max(np.abs(ev.z[0] - 1.0)) < 1e-14

    # independent reference: the closed-form free flight into the flank, solve_ivp (with
    # steps far below the contact's length) through the contact, closed form again after
    duration = ev.tau[1] - ev.tau[0]

    def contact(t, y):
        return [y[1], c - y[0] - (y[0] - 1.0)]

    def leave(t, y):
        return y[0] - 1.0

    leave.terminal, leave.direction = True, -1
    r = solve_ivp(contact, (t_in, t_in + 10 * duration), [1.0, slope], method="DOP853",
                  rtol=1e-13, atol=1e-16, max_step=duration / 50, events=leave)
    t_out, v_out = r.t_events[0][0], r.y_events[0][0][1]
    assert duration == pytest.approx(t_out - t_in, abs=1e-9)
    dt = 2 * tp - t_out
    want = np.array([c + (1 - c) * math.cos(dt) + v_out * math.sin(dt),
                     -(1 - c) * math.sin(dt) + v_out * math.cos(dt)])
    got = prop.flow(z0, 0.0, 2 * tp)
    assert np.max(np.abs(got - want)) < 1e-12


def test_exact_grazing_changes_nothing_beyond_round_off():
    """``c + A = 1``: a double root of ``u - b`` at the peak. Whatever the integrator decides
    (no event, or a contact of zero measure), the motion is the free one to round-off."""
    c = 0.5
    s = _grazing_oscillator(c=c)
    prop = ExactPropagator(s, 1.0, ExactOptions(step_norm=1.5))
    tp = 7.3 * prop.h
    z0 = _free(c, 1.0 - c, tp, 0.0)
    t = np.linspace(0.0, 4 * tp, 17)
    got = prop.sample(z0, t)
    assert np.max(np.abs(got - _free(c, 1.0 - c, tp, t))) < 1e-13
    traj = prop.trajectory(z0, 1)
    assert len(traj.events) in (0, 2)
    if len(traj.events) == 2:
        assert traj.events.tau[1] - traj.events.tau[0] < 1e-7


def test_a_naive_sign_check_would_miss_it():
    """The excursion is real: on the same grid the grid values never exceed the flank (what
    a step that classifies contact from its end points would see), yet with a stiff contact
    it changes the state by far more than round-off."""
    c = 0.5
    s = _grazing_oscillator(k=50.0, c=c)
    prop = ExactPropagator(s, 1.0, ExactOptions(step_norm=1.5))
    h = prop.h
    A = 1.0 - c + 1e-4
    tp = 5.5 * h
    z0 = _free(c, A, tp, 0.0)
    grid = prop.sample(z0, h * np.arange(12))[0]
    assert np.all(grid < 1.0)
    got = prop.flow(z0, 0.0, 2 * tp)
    assert np.max(np.abs(got - _free(c, A, tp, 2 * tp))) > 1e-6


# ---- no saltation: the monodromy and dP/dW against finite differences ---------------------------
FD_CASES = [("osc", 0.85, (1.5, 1.2)), ("osc", 0.56, (0.6, 2.0)), ("table1", 0.3, None),
            ("paper", 0.5, None)]


@pytest.mark.parametrize(("name", "omega", "start"), FD_CASES)
def test_monodromy_matches_finite_differences(name, omega, start):
    """The Jacobian of the Poincare map is the product of the homogeneous blocks of the same
    exponentials, with no saltation matrix at the (many) switches: central differences of
    the map agree to their own truncation error."""
    s, W, z0 = _case(name, omega, start)
    prop = ExactPropagator(s, W)
    z0 = prop.trajectory(z0, 2, monodromy=False).z_end  # on (or near) the attractor
    traj = prop.trajectory(z0, 1)
    assert len(traj.events) >= 2
    phi = traj.monodromy
    n2 = z0.size
    fd = np.empty((n2, n2))
    for j in range(n2):
        dz = np.zeros(n2)
        dz[j] = 1e-6 * max(1.0, abs(z0[j]))
        fp = prop.trajectory(z0 + dz, 1, monodromy=False).z_end
        fm = prop.trajectory(z0 - dz, 1, monodromy=False).z_end
        fd[:, j] = (fp - fm) / (2 * dz[j])
    scale = max(1.0, np.max(np.abs(phi)))
    assert np.max(np.abs(phi - fd)) < 1e-7 * scale


@pytest.mark.parametrize(("name", "omega", "start"), FD_CASES)
def test_frequency_derivative_matches_finite_differences(name, omega, start):
    """``dP/dW`` at fixed phase (the time-scaled form): exact, no event terms."""
    s, W, z0 = _case(name, omega, start)
    z0 = ExactPropagator(s, W).trajectory(z0, 2, monodromy=False).z_end
    dW = ExactPropagator(s, W).trajectory(z0, 1, dW=True).dW
    h = 1e-6 * W
    fp = ExactPropagator(s, W + h).trajectory(z0, 1, monodromy=False).z_end
    fm = ExactPropagator(s, W - h).trajectory(z0, 1, monodromy=False).z_end
    fd = (fp - fm) / (2 * h)
    assert np.max(np.abs(dW - fd)) < 1e-6 * max(1.0, np.max(np.abs(fd)))


def test_liouville_determinant_of_the_exact_monodromy():
    s, W, z0 = _case("paper", 0.5, None)
    prop = ExactPropagator(s, W)
    _, phi, ev = prop.poincare(z0, 1)
    det = np.exp(-np.trace(np.linalg.solve(s.mass, s.damping)) * 2 * np.pi / W)
    assert np.linalg.det(phi) == pytest.approx(det, rel=1e-10)


# ---- API ----------------------------------------------------------------------------------------
def test_flow_is_a_semigroup_and_sampling_is_order_free():
    s, W, z0 = _case("osc", 0.56, (0.6, 2.0))
    prop = ExactPropagator(s, W)
    t1, t2 = 3.217, 11.93  # off the grid
    a = prop.flow(prop.flow(z0, 0.0, t1), t1, t2)
    b = prop.flow(z0, 0.0, t2)
    assert np.max(np.abs(a - b)) < 1e-13 * np.max(np.abs(b))
    taus = np.array([5.0, 0.0, 2.5, 9.75, 2.5])
    out = prop.sample(z0, taus)
    for j, t in enumerate(taus):
        assert np.allclose(out[:, j], prop.flow(z0, 0.0, t), rtol=0, atol=1e-13)


def test_time_varying_stiffness_is_refused_with_a_pointer_to_newmark():
    s = g.System(mass=[[1.0]], damping=[[0.1]], stiffness=[[0.0]],
                 backlash=[g.Backlash(coordinate=[1.0], load=[1.0], stiffness=1.0,
                                      half_gap=1.0,
                                      stiffness_variation=[g.TrigTerm(1, cos=0.2)])],
                 forcing=[g.Forcing(1, cos=0.3, dof=1)])
    with pytest.raises(ConfigError, match=r"method exact: needs time-invariant element "
                       r"stiffness \(system.backlash\[1\].stiffness_variation is set\); "
                       r"use method newmark"):
        ExactPropagator(s, 1.0)
    with pytest.raises(ConfigError, match="use method newmark"):
        simulate(s, 1.0, 2, method="exact")


@pytest.mark.parametrize(("kw", "match"), [
    (dict(step_norm=0.0), "step_norm"), (dict(step_norm=3.0), "step_norm"),
    (dict(max_events_per_step=0), "max_events_per_step"), (dict(cache_slots=1.5),
                                                           "cache_slots")])
def test_bad_options(kw, match):
    with pytest.raises(ConfigError, match=match):
        ExactOptions(**kw)


def test_bad_inputs_name_the_parameter():
    prop = ExactPropagator(oscillator(), 0.6)
    with pytest.raises(ConfigError, match="y0"):
        prop.flow([1.0, 2.0, 3.0], 0.0, 1.0)
    with pytest.raises(ConfigError, match="tau1"):
        prop.flow([1.0, 0.0], 2.0, 1.0)
    with pytest.raises(ConfigError, match="omega"):
        ExactPropagator(oscillator(), -1.0)
    with pytest.raises(ConfigError, match="options"):
        simulate(oscillator(), 0.6, 2, method="exact", options=g.integrate.NewmarkOptions())


def test_simulate_and_steady_state_return_newmark_types():
    s, W, z0 = _case("paper", 0.3, None)
    r = simulate(s, W, 4, method="exact", record="last", steps_per_period=50)
    assert r.method == "exact" and r.x.shape == (2, 51) and r.poincare_x.shape == (2, 5)
    assert r.stats["events_per_period"] == r.stats["events"] / 4
    ss = steady_state(s, W, method="exact", tol=1e-12)
    assert ss.converged and ss.method == "exact"
    ref = steady_state(s, W, method="reference", tol=1e-12, options=TIGHT, record_orbit=False)
    assert np.max(np.abs(ss.x - ref.x)) < 1e-9 * np.ptp(ss.orbit.x)


def test_lyapunov_tangent_is_the_monodromy_power():
    """On a periodic orbit the tangent after ``n`` periods is ``Phi^n d``: the exponent from
    the tangent propagation equals ``log(|Phi^(w+n) d| / |Phi^w d|) / (n T)`` (monodromy
    powers, computed independently); it tends to ``log|mu_1| / T`` (here a complex pair of
    modulus ``exp(-zeta T)``, so the finite-time value oscillates around it like ``1/n``)."""
    s, W, z0 = _case("osc", 0.85, (1.5, 1.2))
    prop = ExactPropagator(s, W)
    z = prop.trajectory(z0, 300, monodromy=False).z_end
    _, phi, _ = prop.poincare(z, 1)
    d = np.ones(2) / math.sqrt(2.0)
    lyap, growth, _ = prop.lyapunov(z, 200, n_warm=20, direction=d)
    T = 2 * np.pi / W
    w = np.linalg.matrix_power(phi, 20) @ d
    end = np.linalg.matrix_power(phi, 200) @ w
    want = math.log(np.linalg.norm(end) / np.linalg.norm(w)) / (200 * T)
    assert lyap == pytest.approx(want, rel=1e-9)
    assert growth.size == 200
    mu = np.max(np.abs(np.linalg.eigvals(phi)))
    assert lyap == pytest.approx(math.log(mu) / T, rel=1e-2)


def _backlash_chain(n: int, gaps, load: float) -> g.System:
    """``n`` grounded unit masses, neighbours coupled by dead-zone springs of half gaps
    ``gaps``, a mean load at DOF 1 (the far links stay in their gaps when it is small)."""
    K = np.diag(np.full(n, 0.2))
    els = []
    for i in range(n - 1):
        w = np.zeros(n)
        w[i], w[i + 1] = 1.0, -1.0
        els.append(g.Backlash(coordinate=w.tolist(), load=w.tolist(), stiffness=1.0,
                              half_gap=float(gaps[i])))
    return g.System(mass=np.eye(n).tolist(), damping=(0.05 * np.eye(n)).tolist(),
                    stiffness=K.tolist(), backlash=els,
                    forcing=[g.Forcing(0, cos=load, dof=1), g.Forcing(1, cos=0.1, dof=1)])


def _static_residual(system: g.System, x: np.ndarray) -> float:
    from geardyn.integrate._excitation import Excitation, dead_zone

    ex = Excitation.from_system(system, 0.3)
    u = ex.coord @ x - ex.E0
    return float(np.max(np.abs(np.array(system.stiffness) @ x
                               + (ex.load.T * ex.k0) @ dead_zone(u, ex.gap) - ex.F0)))


@pytest.mark.parametrize("load", [0.05, 0.4, 3.0])
def test_static_state_of_many_elements_is_the_equilibrium(load, monkeypatch):
    """With more elements than the enumeration takes (3^n combinations), the active-set
    iteration: the equilibrium equations hold to round-off, the exact propagator's static
    state is it, and on a small chain the iteration gives the enumeration's state."""
    from geardyn.integrate import _excitation

    rng = np.random.default_rng(7)
    big = _backlash_chain(13, rng.uniform(0.05, 0.6, 12), load)
    x = static_equilibrium(big, 0.3)
    assert _static_residual(big, x) < 1e-13
    z = ExactPropagator(big, 0.3).static_state()
    np.testing.assert_allclose(z[:13], x, rtol=0, atol=1e-13)
    assert np.all(z[13:] == 0.0)
    small = _backlash_chain(5, rng.uniform(0.05, 0.6, 4), load)
    enumerated = static_equilibrium(small, 0.3)
    monkeypatch.setattr(_excitation, "STATIC_ENUMERATE_MAX", 0)
    np.testing.assert_allclose(static_equilibrium(small, 0.3), enumerated, rtol=0, atol=1e-13)



def _visited_states(tr) -> set:
    cur = [int(v) for v in tr.s0]
    visited = {tuple(cur)}
    for e, state in zip(tr.events.element, tr.events.state, strict=True):
        cur[int(e)] = int(state)
        visited.add(tuple(cur))
    return visited


@pytest.mark.parametrize("slots", [1, 2])
def test_fewer_cache_slots_than_contact_states_give_the_same_run(slots):
    """Fewer cache slots than the contact states a run reaches: states that share a slot
    are rebuilt when reached again, and the run is the one with a slot per state, to the
    bit (monodromy and frequency derivative included)."""
    system = _backlash_chain(3, [0.05, 0.08], 0.3)
    z0 = np.array([0.5, -0.4, 0.3, 0.0, 0.2, -0.1])
    kw = dict(monodromy=True, dW=True)
    full = ExactPropagator(system, 0.7).trajectory(z0, 6, **kw)
    small = ExactPropagator(system, 0.7, ExactOptions(cache_slots=slots)).trajectory(z0, 6,
                                                                                     **kw)
    assert len(_visited_states(full)) > slots
    assert small.stats["state_builds"] > full.stats["state_builds"] == len(_visited_states(full))
    for a, b in ((full.z_end, small.z_end), (full.monodromy, small.monodromy),
                 (full.dW, small.dW), (full.poincare, small.poincare),
                 (full.events.tau, small.events.tau)):
        np.testing.assert_array_equal(a, b)


def test_a_linear_element_takes_no_slot_digit():
    """A linear element (no gap) beside a backlash element: each contact state reached is
    built once (the cache is keyed by the nonlinear elements' states only)."""
    system = _backlash_chain(3, [0.0, 0.08], 0.3)
    tr = ExactPropagator(system, 0.7).trajectory(np.array([0.5, -0.4, 0.3, 0.0, 0.2, -0.1]), 6)
    assert len(tr.events) > 10
    assert tr.stats["state_builds"] == len(_visited_states(tr)) >= 2
