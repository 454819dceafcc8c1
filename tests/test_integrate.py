"""Time integration against independent truth: the analytic linear steady state, an accurate
kink-restarted reference integrator, harmonic balance, and each other."""

from __future__ import annotations

import numpy as np
import pytest

import geardyn as g
from geardyn.errors import ConfigError, IntegrationError
from geardyn.integrate import (
    NewmarkOptions,
    ReferenceOptions,
    default_steps_per_period,
    simulate,
    static_equilibrium,
    steady_state,
)

# ---- helpers --------------------------------------------------------------------------------


def linear_phasors(system: g.System, W: float) -> np.ndarray:
    """Complex amplitudes ``X_h`` (``x = Re sum_h X_h e^{i h W tau}``) of the b = 0 steady state.

    Solves ``(K_lin - (hW)^2 M + i hW C) X_h = F_h + sum_e k0 load_e E_eh`` per harmonic: with
    ``b = 0`` the element force is ``k0 load (w.x - E)``, so the offsets act as forcing.
    """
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


def phasor_state(X: np.ndarray, W: float, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    h = np.arange(X.shape[1])
    e = np.exp(1j * np.outer(h * W, tau))
    return np.real(X @ e), np.real((X * (1j * h * W)) @ e)


def rel_err(a: np.ndarray, b: np.ndarray) -> float:
    """Max over DOFs of max|a - b| relative to the peak-to-peak of ``b``."""
    return float(np.max(np.max(np.abs(a - b), axis=1) / np.ptp(b, axis=1)))


@pytest.fixture(scope="module")
def pair() -> g.System:
    """Seed pair, base = mesh frequency (f0 = 0): double-sided impacts for W in 2..12."""
    return g.GearPair(f0=0.0).to_system().system


@pytest.fixture(scope="module")
def light_pair() -> g.System:
    """Seed pair with shaft damping cut tenfold: stronger impacts, slower decay."""
    return g.GearPair(f0=0.0, ct1=50, ct2=50).to_system().system


def oscillator_varying() -> g.System:
    """1-DOF backlash oscillator with a time-varying element stiffness and a moving offset."""
    return g.System(
        mass=[[1.0]], damping=[[0.1]], stiffness=[[0.3]],
        backlash=[g.Backlash(coordinate=[1.0], load=[1.0], stiffness=2.0, half_gap=0.5,
                             stiffness_variation=[g.TrigTerm(2, cos=0.25, sin=-0.1)],
                             offset=[g.TrigTerm(0, cos=0.1), g.TrigTerm(1, sin=0.3)])],
        forcing=[g.Forcing(0, cos=0.4, dof=1), g.Forcing(1, cos=0.9, sin=0.2, dof=1)],
    )


def chain3() -> g.System:
    """3-DOF chain with two backlash elements (1-2 and 2-3), unequal masses, mixed harmonics."""
    return g.System(
        mass=[[1.0, 0.0, 0.0], [0.0, 1.5, 0.0], [0.0, 0.0, 0.8]],
        damping=[[0.2, -0.05, 0.0], [-0.05, 0.25, -0.05], [0.0, -0.05, 0.15]],
        stiffness=[[2.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.5]],
        backlash=[
            g.Backlash(coordinate=[1.0, -1.0, 0.0], load=[1.0, -1.0, 0.0], stiffness=6.0,
                       half_gap=0.3, offset=[g.TrigTerm(2, cos=0.2)]),
            g.Backlash(coordinate=[0.0, 1.0, -1.0], load=[0.0, 1.0, -1.0], stiffness=4.0,
                       half_gap=0.2),
        ],
        forcing=[g.Forcing(0, cos=0.3, dof=1), g.Forcing(1, cos=1.2, dof=1),
                 g.Forcing(0, cos=-0.3, dof=3), g.Forcing(2, sin=0.4, dof=3, omega_power=1)],
    )


# ---- (a) second order on a smooth (linear) case ------------------------------------------------


def test_newmark_error_falls_at_second_order_on_the_linear_pair(pair):
    s = pair.with_half_gaps(0.0)
    W = 5.0
    X = linear_phasors(s, W)
    x0, v0 = phasor_state(X, W, np.zeros(1))
    Ns = np.array([64, 128, 256, 512, 1024])
    errs = []
    for N in Ns:
        r = simulate(s, W, 3, x0=x0[:, 0], v0=v0[:, 0], steps_per_period=int(N))
        xe, _ = phasor_state(X, W, r.tau)
        errs.append(rel_err(r.x, xe))
    slope = np.polyfit(np.log(2 * np.pi / W / Ns), np.log(errs), 1)[0]
    assert 1.95 < slope < 2.05
    assert errs[-1] < 3e-6  # measured 2.3e-6: (W dt)^2 scale, not a looser constant


# ---- (b) linear steady state = analytic frequency response ---------------------------------------


@pytest.mark.parametrize("W", [3.0, 7.5])
def test_linear_steady_state_equals_frequency_response(pair, W):
    s = pair.with_half_gaps(0.0)
    X = linear_phasors(s, W)
    ss = steady_state(s, W, tol=1e-11, steps_per_period=4000)
    assert ss.converged and ss.periods < 60
    xe, ve = phasor_state(X, W, ss.orbit.tau)
    # trapezoidal phase error (W dt)^2 / 12 with dt = T / 4000: ~2e-7 of the amplitude
    assert rel_err(ss.orbit.x, xe) < 5e-7
    assert rel_err(ss.orbit.v, ve) < 5e-7
    ref = steady_state(s, W, tol=1e-11, method="reference", steps_per_period=100)
    xr, vr = phasor_state(X, W, ref.orbit.tau)
    assert rel_err(ref.orbit.x, xr) < 1e-10  # measured 5e-12 (rtol 1e-11)
    assert rel_err(ref.orbit.v, vr) < 1e-10


# ---- (c) Newmark vs reference with contact loss and impacts --------------------------------------


def test_newmark_matches_reference_with_impacts_at_second_order(light_pair):
    W = 7.0
    ref = simulate(light_pair, W, 10, method="reference", steps_per_period=400)
    assert ref.impact() == ("double_sided", "both")
    assert ref.stats["events"] >= 30  # 4 kinks per period once the transient has passed
    errs = []
    for N in (400, 800, 1600, 3200):
        nm = simulate(light_pair, W, 10, steps_per_period=N, record_every=N // 400)
        np.testing.assert_array_equal(nm.tau, ref.tau)
        errs.append(rel_err(nm.x, ref.x))
    slope = np.polyfit(np.log([400, 800, 1600, 3200]), np.log(errs), 1)[0]
    assert -2.15 < slope < -1.85
    assert errs[1] < 6e-5  # N = 800: measured 4.4e-5


def test_newmark_matches_reference_on_seed_pair_with_mesh_at_harmonic_20():
    gs = g.GearPair().to_system()
    s, W = gs.system, gs.base_frequency(0.3)
    N = default_steps_per_period(s, W)
    assert N >= 800 * 20
    ref = simulate(s, W, 2, method="reference", steps_per_period=N, record_every=20)
    nm = simulate(s, W, 2, record_every=20)
    assert nm.options["steps_per_period"] == N
    assert ref.impact() == ("double_sided", "both")
    assert rel_err(nm.x, ref.x) < 8e-6  # measured 4.2e-6


@pytest.mark.parametrize("make, W", [(oscillator_varying, 1.3), (chain3, 1.1)])
def test_generic_kernel_matches_reference(make, W):
    """Varying element stiffness (assembled solve) and two elements (9 state combinations)."""
    s = make()
    ref = simulate(s, W, 6, method="reference", steps_per_period=400)
    assert ref.stats["events"] >= 6
    errs = []
    for N in (1600, 3200):
        nm = simulate(s, W, 6, steps_per_period=N, record_every=N // 400)
        assert nm.stats["kernel"] == "generic"
        assert nm.stats["fallback_steps"] == 0
        errs.append(rel_err(nm.x, ref.x))
    assert errs[1] < 1.5e-5  # measured 2.6e-6 and 8.5e-6
    assert 3.0 < errs[0] / errs[1] < 5.0  # second order


def test_scalar_and_generic_kernels_agree_to_rounding(light_pair):
    a = simulate(light_pair, 6.0, 5, steps_per_period=600)
    b = simulate(light_pair, 6.0, 5, steps_per_period=600, options=NewmarkOptions(kernel="generic"))
    assert a.stats["kernel"] == "scalar2" and b.stats["kernel"] == "generic"
    assert rel_err(a.x, b.x) < 1e-12
    assert a.stats["state_iterations"] == b.stats["state_iterations"]


@pytest.mark.parametrize("kernel", ["scalar2", "generic"])
def test_state_iteration_fallback_finds_the_same_steps(light_pair, kernel):
    """One trial per step forces the all-combinations fallback at every contact change."""
    base = simulate(light_pair, 6.0, 4, steps_per_period=500,
                    options=NewmarkOptions(kernel=kernel))
    forced = simulate(light_pair, 6.0, 4, steps_per_period=500,
                      options=NewmarkOptions(kernel=kernel, max_state_iterations=1))
    changes = base.stats["state_iterations"] - base.steps
    assert changes > 10
    assert forced.stats["fallback_steps"] == changes
    assert forced.stats["unresolved_steps"] == 0
    assert rel_err(forced.x, base.x) < 1e-12


# ---- (d) both integrators converge to the harmonic-balance solution ----------------------------


@pytest.mark.parametrize("W", [4.0, 7.0])
def test_steady_state_matches_harmonic_balance_with_separation(pair, W):
    hb = g.solve_periodic(pair, W, 40)
    assert hb.impact().regime == "double_sided"
    ref = steady_state(pair, W, tol=1e-10, method="reference", steps_per_period=256)
    assert ref.converged
    tau = ref.orbit.tau
    xh, vh = hb.displacement(tau), hb.velocity(tau)
    # HB with 40 harmonics is itself good to ~1.5e-6 of peak-to-peak here
    assert rel_err(ref.orbit.x, xh) < 5e-6
    assert rel_err(ref.orbit.v, vh) < 3e-4  # v converges more slowly in the harmonics
    assert np.max(np.abs(ref.x - xh[:, 0]) / np.ptp(xh, axis=1)) < 1e-6  # Poincare point
    nm = steady_state(pair, W, tol=1e-10)
    assert nm.converged
    assert abs(nm.periods - ref.periods) <= 1
    xn = hb.displacement(nm.orbit.tau)
    assert rel_err(nm.orbit.x, xn) < 2e-5  # default step: (W dt)^2 error ~5e-6
    nr = np.interp(tau, nm.orbit.tau, nm.orbit.x[0])
    assert np.max(np.abs(nr - ref.orbit.x[0])) / np.ptp(ref.orbit.x[0]) < 2e-5


def test_steady_state_reports_periods_and_contraction(pair):
    ss = steady_state(pair, 7.0, tol=1e-8, record_orbit=False)
    assert ss.converged and ss.orbit is None
    assert ss.distance[-1] < 1e-8 <= ss.distance[-2]
    assert ss.periods == ss.distance.size  # m = 1: one distance per period from k = 1
    assert 0.05 < ss.contraction < 0.4  # Floquet multiplier ~0.16 at W = 7
    assert ss.error_estimate < 1e-8
    two = steady_state(pair, 7.0, tol=1e-8, period_multiple=2)
    assert two.converged and two.periods == two.distance.size + 1  # distances from k = 2
    assert two.orbit.n_periods == 2
    np.testing.assert_allclose(two.x, ss.x, rtol=0, atol=1e-6)
    short = steady_state(pair, 7.0, tol=1e-12, max_periods=5, record_orbit=False)
    assert not short.converged and short.periods == 5


# ---- (e) blow-up ---------------------------------------------------------------------------------


def negative_damping() -> g.System:
    return g.System(mass=[[1.0]], damping=[[-0.4]], stiffness=[[1.0]],
                    forcing=[g.Forcing(1, cos=1.0, dof=1)])


@pytest.mark.parametrize("method", ["newmark", "reference"])
def test_blow_up_raises_integration_error_with_time(method):
    opts = NewmarkOptions(max_abs=1e6) if method == "newmark" else ReferenceOptions(max_abs=1e6)
    with pytest.raises(IntegrationError) as info:
        simulate(negative_damping(), 1.0, 100, method=method, x0=[1.0], options=opts,
                 record="poincare")
    # growth rate 0.2 from an O(1) start: |x| reaches 1e6 near tau = ln(1e6) / 0.2 ~ 69
    assert 50 < info.value.time < 80
    assert "blew up" in str(info.value)


@pytest.mark.parametrize("method", ["newmark", "reference"])
def test_blow_up_time_counts_earlier_chunks_of_steady_state(method):
    """steady_state integrates in chunks; the reported time is from the true start."""
    with pytest.raises(IntegrationError) as info:
        steady_state(negative_damping(), 1.0, method=method, x0=[1.0], max_periods=100)
    assert 120 < info.value.time < 160  # |x| reaches 1e12 near tau = ln(1e12) / 0.2 ~ 138


def test_non_finite_values_raise():
    s = g.System(mass=[[1.0]], damping=[[-50.0]], stiffness=[[1.0]],
                 forcing=[g.Forcing(1, cos=1.0, dof=1)])
    with pytest.raises(IntegrationError):
        simulate(s, 1.0, 200, x0=[1.0], record="poincare", options=NewmarkOptions(max_abs=np.inf))


# ---- recording, continuation and validation ----------------------------------------------------


def test_recording_modes_and_continuation_agree(light_pair):
    W, N = 5.0, 500
    full = simulate(light_pair, W, 6, steps_per_period=N)
    assert full.x.shape == (2, 6 * N + 1) and full.n_periods == 6
    np.testing.assert_allclose(full.tau[[0, N, -1]], [0.0, full.period, 6 * full.period],
                               rtol=0, atol=1e-12)
    np.testing.assert_array_equal(full.poincare_x[:, -1], full.x[:, -1])
    last = simulate(light_pair, W, 2, steps_per_period=N, transient_periods=4, record="last",
                    record_every=5)
    assert last.x.shape == (2, N // 5 + 1)
    np.testing.assert_allclose(last.tau, full.tau[5 * N::5], rtol=0, atol=1e-12)
    np.testing.assert_allclose(last.x, full.x[:, 5 * N::5], rtol=0, atol=1e-12)
    np.testing.assert_allclose(last.poincare_x, full.poincare_x[:, 4:], rtol=0, atol=1e-12)
    poi = simulate(light_pair, W, 6, steps_per_period=N, record="poincare")
    assert poi.x.shape == (2, 0)
    np.testing.assert_allclose(poi.poincare_x, full.poincare_x, rtol=0, atol=1e-12)
    # continuing from the final state of a 3-period run equals one 6-period run
    first = simulate(light_pair, W, 3, steps_per_period=N, record="poincare")
    x3, v3 = first.final_state
    rest = simulate(light_pair, W, 3, steps_per_period=N, x0=x3, v0=v3, record="poincare")
    np.testing.assert_allclose(rest.poincare_x[:, -1], full.poincare_x[:, -1], rtol=0,
                               atol=1e-10)
    # u = q - E is the dead-zone argument
    E = 2.0 + 3.0 * np.sin(W * full.tau)
    np.testing.assert_allclose(full.u[0], full.x[0] - full.x[1] - E, rtol=0, atol=1e-12)


def test_default_start_is_static_equilibrium(pair):
    x = static_equilibrium(pair)
    K = pair.stiffness
    e = pair.backlash[0]
    u = e.coordinate @ x - 2.0
    g_u = u - np.clip(u, -e.half_gap, e.half_gap)
    np.testing.assert_allclose(K @ x + e.load * g_u, [4.0, -4.0], atol=1e-12)
    assert u < -e.half_gap  # back flank (MODEL.md: static x/bc about -1.14)


def test_default_steps_scale_with_the_mesh_harmonic():
    rot = g.GearPair().to_system()
    mesh = g.GearPair(f0=0.0).to_system()
    W = rot.base_frequency(0.3)
    assert default_steps_per_period(rot.system, W) == pytest.approx(800 * 7.483 / 0.3, rel=1e-3)
    # f0 = 0: the mesh is harmonic 1 and the contact mode (sqrt(56) = 7.48) sets the step
    assert default_steps_per_period(mesh.system, 6.0) == int(np.ceil(800 * np.sqrt(56) / 6.0))
    assert default_steps_per_period(rot.system, rot.base_frequency(2.0)) == 800 * 20


def test_validation_messages(pair):
    with pytest.raises(ConfigError, match="method"):
        simulate(pair, 5.0, 1, method="rk4")
    with pytest.raises(ConfigError, match="record"):
        simulate(pair, 5.0, 1, record="some")
    with pytest.raises(ConfigError, match="GearSystem"):
        simulate(g.GearPair().to_system(), 5.0, 1)
    with pytest.raises(ConfigError, match="options"):
        simulate(pair, 5.0, 1, method="reference", options=NewmarkOptions())
    with pytest.raises(ConfigError, match="steps_per_period"):
        simulate(pair, 5.0, 1, steps_per_period=1)
    with pytest.raises(ConfigError, match="x0"):
        simulate(pair, 5.0, 1, x0=[1.0])


def test_reference_affine_rhs_equals_the_general_one():
    # constant element stiffness: the reference integrator's right-hand side is the affine
    # form A y + b(t); it must be the general formula's value in every contact state
    from geardyn.integrate import reference as R

    rng = np.random.default_rng(3)
    for name in ("table1", "paper"):
        system = g.preset(name).to_system().system
        model = R._Model(system, 0.37)
        assert not model.ex.varying_stiffness
        for s in (-1, 0, 1):
            state = np.array([s])
            affine = model.rhs(state)
            active = np.abs(state).astype(float)
            ex, n = model.ex, model.n
            for _ in range(20):
                t = rng.uniform(0.0, 60.0)
                y = rng.normal(size=2 * n)
                c, sn = ex.trig(t)
                k = ex.k0 * (1.0 + ex.Kc @ c + ex.Ks @ sn)
                gforce = active * k * (ex.coord @ y[:n] - (ex.E0 + ex.Ec @ c + ex.Es @ sn)
                                       - state * ex.gap)
                f = ex.F0 + ex.Fc @ c + ex.Fs @ sn - model.K @ y[:n] - ex.load.T @ gforce
                want = np.concatenate([y[n:], model.Minv @ f - model.MC @ y[n:]])
                assert np.allclose(affine(t, y), want, rtol=1e-13,
                                   atol=1e-13 * np.abs(want).max())
