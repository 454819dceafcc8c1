"""Second methods for the continuation results: period-2 branches against time integration,
and frequency sweeps by time integration (state carried over) against the predicted folds."""

from __future__ import annotations

import numpy as np
import pytest

import geardyn as g
from geardyn.analysis.frequency_sweep import frequency_sweep
from geardyn.continuation.frc import default_options, frequency_response
from geardyn.continuation.switching import odd_fraction, period_doubled_branch
from geardyn.integrate import simulate


def preloaded(zeta=0.05, f1=0.2):
    """x'' + 2 zeta x' + g(x) = 0.2 + f1 cos(W tau), b = 1: preloaded contact that separates."""
    return g.System(
        mass=[[1.0]], damping=[[2 * zeta]], stiffness=[[0.0]],
        backlash=[g.Backlash(coordinate=[1.0], load=[1.0], stiffness=1.0, half_gap=1.0)],
        forcing=[g.Forcing(0, cos=0.2, dof=1), g.Forcing(1, cos=f1, dof=1)],
    )


def hardening(zeta=0.05, f1=0.3):
    return g.System(
        mass=[[1.0]], damping=[[2 * zeta]], stiffness=[[1.0]],
        backlash=[g.Backlash(coordinate=[1.0], load=[1.0], stiffness=1.0, half_gap=1.0)],
        forcing=[g.Forcing(1, cos=f1, dof=1)],
    )


@pytest.fixture(scope="module")
def pd_branches():
    s = preloaded()
    br = frequency_response(s, 0.45, 0.7, 20)
    pds = [sp for sp in br.special_points if sp.kind == "period_doubling"]
    return s, br, pds


def test_period_doubling_points_have_a_multiplier_at_minus_one(pd_branches):
    _, _, pds = pd_branches
    assert len(pds) >= 2 and all(p.located for p in pds)
    for p in pds:
        mu = np.asarray(p.multipliers)
        assert np.min(np.abs(mu + 1.0)) < 1e-3


def test_period_two_branch_matches_time_integration(pd_branches):
    s, _, pds = pd_branches
    b2 = period_doubled_branch(pds[0].solution, default_options(0.45, 0.7))
    assert "rejoined the period-1 branch" in b2.stop_reason
    assert all(p.solution.basis.subharmonic == 2 for p in b2.points)
    stable = [p for p in b2.points if p.stability.stable and odd_fraction(p.solution) > 1e-2]
    assert stable, "the period-2 branch has a stable stretch"
    p = stable[len(stable) // 2]
    sol = p.solution
    x0 = sol.displacement(np.array([0.0]))[:, 0]
    v0 = sol.velocity(np.array([0.0]))[:, 0]
    W = sol.omega
    r = simulate(s, W, 40, method="reference", x0=x0, v0=v0, record="poincare")
    P = r.poincare_x[0]
    # period 2: alternate Poincare points differ, every second one repeats
    assert abs(P[-1] - P[-2]) > 1e-3
    assert abs(P[-1] - P[-3]) < 1e-6
    # and they are the HB period-2 orbit at tau = 0 and tau = T
    hb = sol.displacement(np.array([0.0, 2 * np.pi / W]))[0]
    assert min(abs(P[-1] - hb[0]), abs(P[-1] - hb[1])) < 1e-4
    assert abs(P[-1] - P[-2]) == pytest.approx(abs(hb[0] - hb[1]), abs=2e-4)


def test_jumps_of_time_integration_sweeps_occur_at_the_predicted_folds():
    s = hardening()
    br = frequency_response(s, 0.8, 1.6, 15)
    folds = sorted(f.lam for f in br.folds())
    assert len(folds) == 2
    lower, upper = folds
    omegas = np.linspace(0.9, 1.4, 101)  # resolution 0.005
    up = frequency_sweep(s, omegas).amplitude
    down = frequency_sweep(s, omegas[::-1]).amplitude[::-1]
    d_up = np.diff(up)
    d_down = np.diff(down)
    jump_up_sweep = omegas[int(np.argmin(d_up))]  # the big drop of the up-sweep
    jump_down_sweep = omegas[int(np.argmax(d_down)) + 1]  # the big rise of the down-sweep
    h = omegas[1] - omegas[0]
    assert abs(jump_up_sweep - upper) <= 1.5 * h
    assert abs(jump_down_sweep - lower) <= 1.5 * h
    # inside the hysteresis range the two sweeps sit on the two stable HB branches
    W = 0.5 * (lower + upper)
    i = int(np.argmin(abs(omegas - W)))
    stable_amps = []
    for k in range(len(br.points) - 1):
        a, b = br.points[k], br.points[k + 1]
        if (a.lam - omegas[i]) * (b.lam - omegas[i]) <= 0 and a.stability.stable:
            sol = g.solve_periodic(s, omegas[i], 15, initial=a.solution)
            stable_amps.append(sol.amplitude())
    assert len(stable_amps) == 2
    assert max(up[i], down[i]) == pytest.approx(max(stable_amps), rel=2e-3)
    assert min(up[i], down[i]) == pytest.approx(min(stable_amps), rel=2e-3)
