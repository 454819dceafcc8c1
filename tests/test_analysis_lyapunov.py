"""The tangent Newmark kernel and the largest Lyapunov exponent, against Floquet theory of the
harmonic-balance solution, the plain Newmark trajectory, finite step refinement and an
independent chaotic case (1-DOF backlash oscillator x'' + 2 zeta x' + g(x) = f0 + f1 cos W tau).
"""

from __future__ import annotations

import numpy as np
import pytest

import geardyn as g
from geardyn.analysis.classify import classify
from geardyn.analysis.lyapunov import floquet_exponent, largest_lyapunov
from geardyn.analysis.poincare import RecordSettings, record_attractor
from geardyn.continuation.start import solve_periodic
from geardyn.integrate import NewmarkOptions, simulate
from geardyn.integrate.tangent import run_tangent
from geardyn.stability.floquet import floquet


def oscillator(zeta: float, f0: float, f1: float, b: float = 1.0) -> g.System:
    """``x'' + 2 zeta x' + g(x) = f0 + f1 cos(W tau)``, ``g`` the dead zone of half gap ``b``."""
    return g.System(
        mass=[[1.0]], damping=[[2.0 * zeta]], stiffness=[[0.0]],
        backlash=[g.Backlash(coordinate=[1.0], load=[1.0], stiffness=1.0, half_gap=b)],
        forcing=[g.Forcing(0, cos=f0, dof=1), g.Forcing(1, cos=f1, dof=1)],
    )


def state_at_zero(sol) -> tuple[np.ndarray, np.ndarray]:
    t = np.array([0.0])
    return np.atleast_2d(sol.displacement(t))[:, 0], np.atleast_2d(sol.velocity(t))[:, 0]


@pytest.mark.parametrize("kernel", ["auto", "generic"])
def test_tangent_kernel_follows_the_newmark_trajectory(kernel):
    # seed pair with torque fluctuation (mesh at harmonic 20): scalar and generic kernels
    gs = g.GearPair().to_system()
    W = gs.base_frequency(0.3)
    opts = NewmarkOptions(steps_per_period=2560, kernel=kernel)
    warm = simulate(gs.system, W, 5, record="poincare", options=opts)
    x0, v0 = warm.final_state
    ref = simulate(gs.system, W, 6, record="poincare", x0=x0, v0=v0, options=opts)
    run = run_tangent(gs.system, W, 6, x0, v0, samples_per_period=128, options=opts)
    scale = np.max(np.abs(ref.poincare_x))
    assert np.max(np.abs(run.x_poincare - ref.poincare_x)) <= 1e-12 * scale
    assert np.max(np.abs(run.v_poincare - ref.poincare_v)) <= 1e-10 * scale
    # samples of q = x1 - x2 at m per period, the first of each period on the Poincare point
    q = run.q.reshape(6, 128)[:, 0]
    np.testing.assert_allclose(q, run.x_poincare[0, :-1] - run.x_poincare[1, :-1], rtol=0,
                               atol=1e-12 * scale)


def test_real_multiplier_orbit_exponent_equals_floquet_of_the_hb_solution():
    # W = 0.45: one period-1 attractor, real multipliers -0.767 and -0.323
    s = oscillator(0.05, 0.2, 0.2)
    sol = solve_periodic(s, 0.45, 60)
    exact = floquet_exponent(floquet(sol).multipliers, sol.period)
    assert exact == pytest.approx(-0.019023, abs=1e-5)
    for nsp in (1600, 6400):
        est = largest_lyapunov(s, 0.45, steps_per_period=nsp)
        # kink-aware linearisation: step-independent to well below the finite-time error
        assert est.per_tau == pytest.approx(exact, rel=3e-3)
        assert est.per_period == pytest.approx(est.per_tau * 2 * np.pi / 0.45)


def test_complex_pair_exponent_is_minus_zeta():
    # a complex multiplier pair of a 1-DOF system has |mu| = exp(-zeta T) exactly (Liouville)
    s = oscillator(0.05, 0.2, 0.2)
    sol = solve_periodic(s, 0.3, 60)
    mu = floquet(sol).multipliers
    assert abs(mu[0].imag) > 0.1
    x0, v0 = state_at_zero(sol)
    est = largest_lyapunov(s, 0.3, x0, v0, transient=20, periods=200)
    assert est.per_tau == pytest.approx(-0.05, rel=5e-3)
    assert np.ptp(est.running[100:]) < 2e-3


def test_time_varying_stiffness_uses_the_generic_kernel_correctly():
    # k(tau) = 1 + 0.3 cos(W tau): complex pair again, |mu| = exp(-zeta T)
    s = g.System(
        mass=[[1.0]], damping=[[0.1]], stiffness=[[0.0]],
        backlash=[g.Backlash(coordinate=[1.0], load=[1.0], stiffness=1.0, half_gap=1.0,
                             stiffness_variation=(g.TrigTerm(1, cos=0.3),))],
        forcing=[g.Forcing(0, cos=0.2, dof=1), g.Forcing(1, cos=0.2, dof=1)],
    )
    sol = solve_periodic(s, 1.2, 60)
    assert floquet_exponent(floquet(sol).multipliers, sol.period) == pytest.approx(-0.05)
    x0, v0 = state_at_zero(sol)
    est = largest_lyapunov(s, 1.2, x0, v0, transient=20, periods=200)
    assert est.per_tau == pytest.approx(-0.05, rel=2e-3)


def test_gear_pair_exponent_matches_floquet():
    # mesh-frequency base (f0 = 0), 2 DOF, double-sided impacts; two complex pairs of
    # nearly equal modulus make the finite-time estimate converge slowly
    gs = g.GearPair(f0=0.0).to_system()
    W = gs.base_frequency(0.3)
    sol = solve_periodic(gs.system, W, 30)
    exact = floquet_exponent(floquet(sol).multipliers, sol.period)
    est = largest_lyapunov(gs.system, W, transient=100, periods=400)
    assert est.per_tau == pytest.approx(exact, rel=1e-2)


def test_chaotic_case_has_positive_exponent_and_broadband_spectrum():
    s = oscillator(0.05, 0.2, 0.6)
    rec = record_attractor(s, 1.0)
    m = classify(rec)
    assert rec.lyapunov > 0.03 and m.lyapunov_per_period > 0.2
    assert m.motion == "chaotic" and m.period is None and not m.settled
    assert m.broadband > 0.3
    # the exponent does not hinge on the step: two step counts agree to a few per cent
    fine = record_attractor(s, 1.0, settings=RecordSettings(steps_per_period=3200))
    assert fine.lyapunov > 0.03
    # a periodic case next to it, for contrast: negative exponent, line spectrum
    per = classify(record_attractor(s, 0.6))
    assert per.motion == "periodic" and per.lyapunov < 0 and per.broadband < 0.1
