"""The Newmark kernel family (geardyn.integrate._kernels): one step loop per data layout, the
tangent map and the records chosen per call. Checked against exact evaluation (the excitation
table), against each other (tangent on and off, state record and sample record, scalar and
generic layout) and against the accurate reference integrator."""

from __future__ import annotations

import numpy as np
import pytest

import geardyn as g
from geardyn.integrate import NewmarkOptions, simulate, static_equilibrium
from geardyn.integrate.newmark import prepare, run_newmark
from geardyn.integrate.response import RecordPlan
from geardyn.integrate.tangent import run_tangent


def varying_pair() -> g.System:
    """2 DOF, one element with time-varying stiffness (mesh stiffness) and a moving offset: the
    generic kernel with an assembled solve per trial."""
    return g.System(
        mass=[[1.0, 0.0], [0.0, 0.7]], damping=[[0.08, -0.02], [-0.02, 0.06]],
        stiffness=[[0.5, 0.0], [0.0, 0.2]],
        backlash=[g.Backlash(coordinate=[1.0, -1.0], load=[1.0, -1.0], stiffness=3.0,
                             half_gap=0.4, stiffness_variation=[g.TrigTerm(3, cos=0.2)],
                             offset=[g.TrigTerm(3, sin=0.05)])],
        forcing=[g.Forcing(0, cos=0.3, dof=1), g.Forcing(1, cos=0.8, sin=0.1, dof=1)],
    )


@pytest.fixture(scope="module")
def seed_pair():
    gs = g.GearPair().to_system()  # torque fluctuation on: harmonics 1 and 20 of the base
    return gs.system, gs.base_frequency(0.3)


@pytest.mark.parametrize("nsp", [997, 4000])
def test_excitation_table_is_the_exact_excitation_at_every_step_end(nsp):
    s = varying_pair()
    W = 1.3
    pr = prepare(s, W, NewmarkOptions(steps_per_period=nsp))
    assert pr.varying and pr.table.shape == (nsp, 2 + 1 + 1)
    tau = (np.arange(nsp) + 1) * (2 * np.pi / W) / nsp  # the end of step k
    ex = pr.ex
    exact = np.vstack([ex.forcing(tau), ex.offset(tau), ex.stiffness(tau)]).T
    scale = np.max(np.abs(exact), axis=0)
    scale[scale == 0.0] = 1.0  # a column that is zero throughout (no forcing on DOF 2)
    # the rotation recurrence drifts by a fraction of a rounding error per step within a
    # period (measured 3e-17 N to 5e-17 N for N = 997, 4000, 20000)
    assert np.max(np.abs(pr.table - exact) / scale) < 2e-16 * nsp
    # exactly phase 0 at the period end (the last row), whatever the drift before it
    tau0 = np.array([0.0])
    zero = np.concatenate([ex.forcing(tau0)[:, 0], ex.offset(tau0)[:, 0],
                           ex.stiffness(tau0)[:, 0]])
    np.testing.assert_array_equal(pr.table[-1], zero)


@pytest.mark.parametrize("kernel", ["auto", "generic"])
def test_tangent_flag_and_records_leave_the_trajectory_unchanged(seed_pair, kernel):
    # the same kernel family with and without its tangent map, recording samples or states:
    # one arithmetic for the trajectory, so the same numbers to the last bit
    s, W = seed_pair
    opts = NewmarkOptions(steps_per_period=2560, kernel=kernel)
    x0 = static_equilibrium(s, W)
    v0 = np.zeros(2)
    m = 64
    on = run_tangent(s, W, 4, x0, v0, samples_per_period=m, n_warm=2, options=opts)
    off = run_tangent(s, W, 4, x0, v0, samples_per_period=m, n_warm=2, tangent=False,
                      options=opts)
    assert np.isfinite(on.lyapunov) and np.isnan(off.lyapunov)
    for name in ("x_poincare", "v_poincare", "q", "dq", "u_min", "u_max"):
        np.testing.assert_array_equal(getattr(on, name), getattr(off, name), err_msg=name)
    assert on.stats["state_iterations"] == off.stats["state_iterations"]
    # the state record of run_newmark at the sample instants gives the same samples
    stride = 2560 // m
    plan = RecordPlan(2 * 2560, stride, 4 * m)
    nm = run_newmark(s, W, 6, x0, v0, plan, opts)
    qvec = np.array(s.backlash[0].coordinate)
    np.testing.assert_array_equal(qvec @ nm.x, on.q)
    np.testing.assert_array_equal(qvec @ nm.v, on.dq)
    np.testing.assert_array_equal(nm.x_poincare[:, 2:], on.x_poincare)
    assert nm.stats["kernel"] == on.stats["kernel"] == ("scalar2" if kernel == "auto"
                                                        else "generic")


def test_deflection_extremes_are_those_of_every_step(seed_pair):
    s, W = seed_pair
    opts = NewmarkOptions(steps_per_period=2560)
    x0 = static_equilibrium(s, W)
    run = run_tangent(s, W, 3, x0, np.zeros(2), samples_per_period=1, n_warm=1, tangent=False,
                      options=opts)
    full = simulate(s, W, 3, transient_periods=1, options=opts, x0=x0)
    scale = np.ptp(full.u[0])
    assert abs(run.u_min[0] - full.u[0].min()) < 1e-12 * scale
    assert abs(run.u_max[0] - full.u[0].max()) < 1e-12 * scale


def test_scalar_and_generic_kernels_agree_with_the_tangent_on(seed_pair):
    s, W = seed_pair
    x0 = static_equilibrium(s, W)
    runs = [run_tangent(s, W, 5, x0, np.zeros(2), samples_per_period=8, n_warm=1,
                        options=NewmarkOptions(steps_per_period=2560, kernel=k))
            for k in ("scalar2", "generic")]
    scale = np.max(np.abs(runs[0].x_poincare))
    assert np.max(np.abs(runs[0].x_poincare - runs[1].x_poincare)) < 1e-12 * scale
    np.testing.assert_allclose(runs[0].log_growth, runs[1].log_growth, rtol=0, atol=1e-10)
    assert runs[0].stats["state_iterations"] == runs[1].stats["state_iterations"]


def test_generic_kernel_with_varying_stiffness_matches_the_reference():
    s = varying_pair()
    W = 1.3
    ref = simulate(s, W, 4, method="reference", steps_per_period=400)
    assert ref.stats["events"] >= 4
    nm = simulate(s, W, 4, steps_per_period=3200, record_every=8)
    assert nm.stats["kernel"] == "generic" and nm.stats["fallback_steps"] == 0
    err = np.max(np.abs(nm.x - ref.x), axis=1) / np.ptp(ref.x, axis=1)
    assert np.max(err) < 2e-5
    # and the tangent run follows the same trajectory
    tr = run_tangent(s, W, 4, static_equilibrium(s, W), np.zeros(2), samples_per_period=8,
                     options=NewmarkOptions(steps_per_period=3200))
    np.testing.assert_array_equal(tr.x_poincare, nm.poincare_x)
