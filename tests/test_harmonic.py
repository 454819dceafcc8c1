"""Harmonic balance against independent truth: analytic linear response, finite-difference
Jacobians, AFT vs exact integrals, Newton's convergence order and accurate time integration."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import geardyn as g
from geardyn.harmonic.aft import dead_zone
from geardyn.harmonic.basis import HarmonicBasis, evaluate, samples, to_complex, to_real
from geardyn.harmonic.residual import HBProblem


def oscillator(zeta=0.05, b=1.0, f0=0.5, f1=0.3, k_lin=0.0, kvar=()):
    """1-DOF backlash oscillator x'' + 2 zeta x' + k_lin x + g(x) = f0 + f1 cos(W tau)."""
    return g.System(
        mass=[[1.0]],
        damping=[[2 * zeta]],
        stiffness=[[k_lin]],
        backlash=[g.Backlash(coordinate=[1.0], load=[1.0], stiffness=1.0, half_gap=b,
                             stiffness_variation=kvar)],
        forcing=[g.Forcing(0, cos=f0, dof=1), g.Forcing(1, cos=f1, dof=1)],
    )


def linear_frf(system: g.System, W: float, n_harmonics: int) -> np.ndarray:
    """Analytic steady state of the b = 0 system: (K_lin - (hW)^2 M + i hW C) X = F_h."""
    K = system.linear_stiffness()
    table = system.forcing_table(W)
    # element offsets act as forcing k0 * load * (w . x - E) -> + k0 load E
    rhs_extra = np.zeros((system.n_dof, n_harmonics + 1), dtype=complex)
    for e in system.backlash:
        for t in e.offset:
            c = t.cos if t.harmonic == 0 else 0.5 * (t.cos - 1j * t.sin)
            rhs_extra[:, t.harmonic] += e.stiffness * e.load * c
    out = np.zeros((system.n_dof, 2 * n_harmonics + 1))
    for h in range(n_harmonics + 1):
        if h < table.shape[1]:
            fh = table[:, h, 0] if h == 0 else 0.5 * (table[:, h, 0] - 1j * table[:, h, 1])
        else:
            fh = np.zeros(system.n_dof)
        fh = fh + rhs_extra[:, h]
        Z = K - (h * W) ** 2 * system.mass + 1j * h * W * system.damping
        X = np.linalg.solve(Z, fh)
        if h == 0:
            out[:, 0] = X.real
        else:
            out[:, 2 * h - 1] = 2 * X.real
            out[:, 2 * h] = -2 * X.imag
    return out


# ---- basis ------------------------------------------------------------------------------


def test_complex_real_round_trip_and_sampling():
    rng = np.random.default_rng(1)
    A = rng.normal(size=(3, 11))
    assert np.allclose(to_real(to_complex(A), 5), A)
    t = 2 * np.pi * np.arange(64) / 64
    assert np.allclose(samples(A, 64), evaluate(A, t))
    basis = HarmonicBasis(5)
    assert np.allclose(basis.trig_matrix(t) @ A[0], evaluate(A[0], t))


@pytest.mark.parametrize("derivative", [0, 1, 2])
def test_evaluate_many_phases_matches_extended_precision(derivative):
    # above OUTER_MAX phases x harmonics evaluate runs Horner in e^{it}; both branches must
    # agree with the sum in extended precision (and with FFT sampling on a uniform grid)
    from geardyn.harmonic import basis as B

    rng = np.random.default_rng(7)
    N = 400
    real = rng.normal(size=(2, 2 * N + 1)) / (1.0 + np.arange(2 * N + 1)) ** 2
    t = rng.uniform(-3.0, 40.0, size=(7, 300))
    assert t.size * (N + 1) > B.OUTER_MAX
    n = np.arange(N + 1)
    c = to_complex(real).astype(np.clongdouble) * np.where(n == 0, 1, 2)
    c = c * (1j * n.astype(np.longdouble)) ** derivative
    phase = np.exp(1j * np.multiply.outer(t.astype(np.longdouble), n.astype(np.longdouble)))
    exact = np.real(np.tensordot(c, phase, axes=([-1], [-1]))).astype(float)
    got = evaluate(real, t, derivative)
    assert got.shape == (2, 7, 300)
    scale = np.max(np.abs(exact))
    assert np.max(np.abs(got - exact)) < 1e-13 * scale * N ** derivative
    grid = 2 * np.pi * np.arange(4096) / 4096
    if derivative == 0:
        assert np.max(np.abs(evaluate(real, grid) - samples(real, 4096))) < 1e-13


# ---- linear limit -------------------------------------------------------------------------


@pytest.mark.parametrize("omega", [0.11, 0.5, 2.3])
def test_gear_pair_linear_limit_matches_analytic_frf(omega):
    gs = g.GearPair(b=0.0, f0=1.0).to_system()
    W = gs.base_frequency(omega)
    sol = g.solve_periodic(gs.system, W, 45)
    ref = linear_frf(gs.system, W, 45)
    scale = np.max(np.abs(ref))
    assert sol.converged
    assert np.max(np.abs(sol.coefficients - ref)) <= 1e-9 * scale


def test_generic_linear_limit_matches_analytic_frf():
    sys3 = g.System(
        mass=[[2.0, 0.1, 0.0], [0.1, 1.0, 0.0], [0.0, 0.0, 1.5]],
        damping=[[0.2, -0.05, 0.0], [-0.05, 0.1, 0.0], [0.0, 0.0, 0.3]],
        stiffness=[[3.0, -1.0, 0.0], [-1.0, 2.0, -0.5], [0.0, -0.5, 1.0]],
        backlash=[g.Backlash(coordinate=[1.0, 0.0, -1.0], load=[1.0, 0.0, -1.0], stiffness=2.0,
                             half_gap=0.0, offset=[g.TrigTerm(0, cos=0.1),
                                                   g.TrigTerm(2, cos=0.05, sin=0.02)])],
        forcing=[g.Forcing(1, cos=1.0, dof=1), g.Forcing(3, sin=0.4, dof=2, omega_power=2)],
    )
    W = 0.9
    sol = g.solve_periodic(sys3, W, 8)
    ref = linear_frf(sys3, W, 8)
    assert np.max(np.abs(sol.coefficients - ref)) <= 1e-9 * np.max(np.abs(ref))


# ---- Jacobians ----------------------------------------------------------------------------


@pytest.mark.parametrize("method", ["exact", "aft"])
def test_analytic_jacobians_match_finite_differences(method):
    gs = g.GearPair(f0=0.0, ct1=50.0, ct2=50.0).to_system()
    prob = HBProblem(gs.system, HarmonicBasis(12), method=method, aft_samples=512)
    rng = np.random.default_rng(3)
    W = 5.0
    sol = g.solve_periodic(gs.system, W, 12)
    A = sol.coefficients.ravel() + 0.05 * rng.normal(size=prob.n_unknowns)
    R, JA, JW, _ = prob.evaluate(A, W)
    h = 1e-7
    fd = np.empty_like(JA)
    for j in range(A.size):
        dA = np.zeros_like(A)
        dA[j] = h
        fd[:, j] = (prob.residual(A + dA, W) - prob.residual(A - dA, W)) / (2 * h)
    fdW = (prob.residual(A, W + h) - prob.residual(A, W - h)) / (2 * h)
    tol = 1e-6 * np.max(np.abs(JA))
    if method == "aft":
        # the sampled residual is piecewise smooth: a sample crossing the kink inside the
        # FD stencil would spoil the difference; with random A this is improbable
        tol = 1e-5 * np.max(np.abs(JA))
    assert np.max(np.abs(fd - JA)) <= tol
    assert np.max(np.abs(fdW - JW)) <= 1e-6 * max(1.0, np.max(np.abs(JW)))


# ---- exact vs AFT --------------------------------------------------------------------------


def test_aft_force_coefficients_converge_to_exact():
    gs = g.GearPair(f0=0.0, ct1=50.0, ct2=50.0).to_system()
    W = 5.0
    sol = g.solve_periodic(gs.system, W, 15)
    A = sol.coefficients.ravel()
    exact_F, _, _ = HBProblem(gs.system, HarmonicBasis(15), "exact").nonlinear(A, False)
    errors = []
    for n in (64, 256, 1024, 4096):
        F, _, _ = HBProblem(gs.system, HarmonicBasis(15), "aft", aft_samples=n).nonlinear(A, False)
        errors.append(np.max(np.abs(F - exact_F)))
    errors = np.array(errors)
    assert np.all(np.diff(np.log(errors)) < 0)
    # kinks: the sampling error falls like n^-2 (fit over a factor 64 in n)
    slope = np.polyfit(np.log([64, 256, 1024, 4096]), np.log(errors), 1)[0]
    assert slope < -1.7
    # the exact integral equals brute-force quadrature of k g(u) on a fine grid
    n_fine = 2**18
    u = samples(HBProblem(gs.system, HarmonicBasis(15)).element_u(A, 0), n_fine)
    f = np.fft.rfft(dead_zone(u, 1.0))[:16] / n_fine
    F_quad = np.outer(gs.system.backlash[0].load, to_real(f, 15)).ravel()
    assert np.max(np.abs(F_quad - exact_F)) < 1e-8 * np.max(np.abs(exact_F))


# ---- Newton ---------------------------------------------------------------------------------


def _newton_orders(history, floor: float = 1e-10) -> np.ndarray:
    """Scale-free convergence orders log(r_k+1 / r_k) / log(r_k / r_k-1) of a residual
    history, over the steps well above the floor where round-off and the switching instants'
    location (to ~1e-12) take over."""
    r = np.array([v for v in history if v > floor])
    return np.log(r[2:] / r[1:-1]) / np.log(r[1:-1] / r[:-2])


@pytest.mark.parametrize("case", ["oscillator_contact_loss", "gear_pair_paper"])
def test_newton_converges_quadratically(case):
    """Newton on the exact piecewise-linear Galerkin residual converges quadratically (its
    Jacobian is exact): the order measured scale-free is at least 2 (pre-asymptotic steps,
    where the constant still falls, give more), not the 1 of a frozen Jacobian or the 1.6
    of a secant."""
    if case == "oscillator_contact_loss":
        system, W, N = oscillator(zeta=0.1, b=1.0, f0=0.2, f1=0.6), 1.3, 25
    else:
        gs = g.preset("paper").to_system()
        system, W, N = gs.system, gs.base_frequency(0.3), 30
    sol = g.solve_periodic(system, W, N)
    if case == "oscillator_contact_loss":
        assert sol.impact(0).regime in ("single_sided", "double_sided")
    A = sol.coefficients * (1 + 0.2 * np.cos(np.arange(sol.coefficients.shape[1])))
    s2 = g.solve_periodic(system, W, N, initial=A,
                          options=g.HBOptions(tol=1e-15, max_iterations=12),
                          raise_on_failure=False)
    orders = _newton_orders(s2.history)
    assert orders.size >= 1, s2.history
    assert np.all(orders > 1.8) and orders[-1] < 4.5, (orders, s2.history)


def test_nonconvergence_raises_with_residual():
    system = oscillator(zeta=0.01, b=1.0, f0=0.0, f1=5.0)
    # no fallback: one Newton iteration from the static state cannot converge here
    opts = g.HBOptions(max_iterations=1, homotopy=False, shooting_start=False)
    with pytest.raises(g.ConvergenceError) as err:
        g.solve_periodic(system, 1.0, 10, options=opts)
    assert err.value.residual > 0
    assert "residual" in str(err.value)
    sol = g.solve_periodic(system, 1.0, 10, options=opts, raise_on_failure=False)
    assert not sol.converged and sol.residual > 1e-10


# ---- against accurate time integration --------------------------------------------------------


def integrate_reference(system: g.System, W: float, x0, v0, periods: int) -> np.ndarray:
    """Independent reference: solve_ivp (DOP853) restarted at every kink of the dead zone.

    Returns the state at the end of ``periods`` base periods.
    """
    M = system.mass
    Minv = np.linalg.inv(M)
    e = system.backlash[0]
    b = e.half_gap
    table = system.forcing_table(W)

    def force(tau):
        h = np.arange(table.shape[1])
        return table[:, :, 0] @ np.cos(h * W * tau) + table[:, :, 1] @ np.sin(h * W * tau)

    def E(tau):
        return sum(t.cos * np.cos(t.harmonic * W * tau) + t.sin * np.sin(t.harmonic * W * tau)
                   for t in e.offset)

    n = system.n_dof

    def rhs(tau, y):
        x, v = y[:n], y[n:]
        u = e.coordinate @ x - E(tau)
        gf = dead_zone(np.array([u]), b)[0]
        a = Minv @ (force(tau) - system.damping @ v - system.stiffness @ x
                    - e.stiffness * e.load * gf)
        return np.concatenate([v, a])

    def ev(level):
        def f(tau, y):
            return e.coordinate @ y[:n] - E(tau) - level
        return f

    events = [ev(b), ev(-b)]
    T = 2 * np.pi / W
    y = np.concatenate([x0, v0])
    t = 0.0
    t_end = periods * T
    while t < t_end:
        r = solve_ivp(rhs, (t, t_end), y, method="DOP853", rtol=1e-12, atol=1e-12,
                      events=events)
        y = r.y[:, -1]
        t = r.t[-1]
        if r.status == 1:  # stopped at an event: step past it and restart
            t = t + 1e-13
    return y


@pytest.mark.parametrize("zeta,W,regime", [(0.2, 1.3, "single_sided"), (0.1, 0.8, "double_sided")])
def test_hb_waveform_matches_accurate_integration_and_error_falls_with_harmonics(zeta, W, regime):
    # both orbits are stable (at zeta = 0.1, W = 1.3 the orbit is unstable: a multiplier
    # beyond -1, and the integration leaves it)
    system = oscillator(zeta=zeta, b=1.0, f0=0.2, f1=0.6)
    ref_sol = g.solve_periodic(system, W, 60)
    info = ref_sol.impact(0)
    assert info.regime == regime
    x0 = ref_sol.displacement(np.array([0.0]))[:, 0]
    v0 = ref_sol.velocity(np.array([0.0]))[:, 0]
    # integrate from the HB state for many periods: a stable orbit stays on it
    y = integrate_reference(system, W, x0, v0, periods=40)
    ptp = info.u_max - info.u_min
    assert abs(y[0] - x0[0]) < 1e-4 * ptp
    errs = []
    hs = (5, 10, 20, 40)
    for H in hs:
        s = g.solve_periodic(system, W, H, initial=ref_sol)
        errs.append(abs(s.displacement(np.array([0.0]))[0, 0] - y[0]))
    errs = np.array(errs)
    assert errs[-1] < 1e-4 * ptp
    # the error falls with the harmonic count: algebraically (kinks in x''), about H^-3
    rate = np.polyfit(np.log(hs), np.log(errs), 1)[0]
    assert rate < -2.0


# ---- model ------------------------------------------------------------------------------------


def test_gear_pair_dimensionless_numbers_match_model_md():
    d = g.GearPair().dimensionless()
    assert d["w0"] == pytest.approx(2236.068, rel=1e-6)
    assert d["k11"] == pytest.approx(16.0)
    assert d["a1"] == pytest.approx(20.0)
    assert d["c11"] - d["edamp1"] == pytest.approx(4.4721, rel=1e-4)
    assert d["edamp1"] == pytest.approx(0.07155, rel=1e-3)
    K = g.GearPair().to_system().system.linear_stiffness()
    w = np.sort(np.sqrt(np.linalg.eigvals(K).real))
    assert w == pytest.approx([4.0, 7.4833], rel=1e-4)


def test_gear_pair_static_equilibrium_on_back_flank():
    gs = g.GearPair(f0=0.0, e0=0.0).to_system()
    sol = g.solve_periodic(gs.system, gs.base_frequency(0.3), 5)
    u = sol.u(np.array([0.0]))[0]
    assert u == pytest.approx(-8 / 7, rel=1e-10)  # q = 6/7, E = 2: -1.142857
    assert sol.impact(0).regime == "no_impact" and sol.impact(0).flank == "back"


@pytest.mark.parametrize(
    "field,value",
    [("km", -1.0), ("J1", 0.0), ("z1", 2.5), ("b", -1e-6), ("bc", float("nan")), ("c0", -0.1),
     ("z2", 0), ("Tdm", float("inf"))],
)
def test_gear_pair_validation_names_parameter(field, value):
    with pytest.raises(g.ConfigError, match=f"GearPair.{field}: must be"):
        g.GearPair(**{field: value})


def test_system_validation():
    with pytest.raises(g.ConfigError, match="mass"):
        g.System(mass=[[1.0, 0.0], [0.0, -1.0]], damping=np.zeros((2, 2)),
                 stiffness=np.zeros((2, 2)))
    with pytest.raises(g.ConfigError, match="half_gap"):
        g.Backlash(coordinate=[1.0], load=[1.0], half_gap=-1.0)
    with pytest.raises(g.ConfigError, match="dof"):
        g.System(mass=[[1.0]], damping=[[0.0]], stiffness=[[1.0]],
                 forcing=[g.Forcing(1, cos=1.0, dof=2)])


def test_torque_fluctuation_sets_rotational_base():
    gs = g.GearPair(z1=20, z2=30).to_system()
    assert gs.mesh_harmonic == 60
    assert gs.base_frequency(1.0) == pytest.approx(20 / 60)
    hs = {f.harmonic for f in gs.system.forcing}
    assert hs == {0, 3, 2, 60}  # Td at w1 = 3 W, Tl at w2 = 2 W, mesh E' at 60 W
    gs0 = g.GearPair(f0=0.0).to_system()
    assert gs0.base_frequency(1.0) == 20.0 and gs0.mesh_harmonic == 1
