"""Pseudo-arclength continuation: turning points, located folds, analytic linear curve,
coexisting solutions and stability changes."""

from __future__ import annotations

import numpy as np
import pytest

import geardyn as g
from geardyn.continuation.frc import frequency_response, parameter_response
from geardyn.harmonic.residual import HBProblem


def hardening(zeta=0.05, f1=0.3):
    """x'' + 2 zeta x' + x + g(x) = f1 cos(W tau): contact stiffens a linear spring."""
    return g.System(
        mass=[[1.0]], damping=[[2 * zeta]], stiffness=[[1.0]],
        backlash=[g.Backlash(coordinate=[1.0], load=[1.0], stiffness=1.0, half_gap=1.0)],
        forcing=[g.Forcing(1, cos=f1, dof=1)],
    )


@pytest.fixture(scope="module")
def branch():
    return frequency_response(hardening(), 0.5, 2.0, 15)


def test_branch_passes_both_folds_and_reaches_the_end(branch):
    lam = branch.lam
    assert branch.stop_reason.startswith("reached lam = 2")
    assert lam[-1] == pytest.approx(2.0, abs=1e-12)
    folds = branch.folds()
    assert len(folds) == 2 and all(f.located for f in folds)
    upper, lower = max(f.lam for f in folds), min(f.lam for f in folds)
    # the curve really goes back: lam decreases between the folds
    d = np.diff(lam)
    assert np.any(d < 0) and np.any(d > 0)
    assert lower < upper
    # at a located fold the lam-component of the tangent vanishes: lam is extremal there
    i_max = int(np.argmax(d < 0))  # last point before lam first decreases
    assert upper >= lam[i_max] - 1e-12
    assert abs(upper - lam[i_max]) < 5e-3


def test_every_point_solves_the_hb_equations(branch):
    prob = HBProblem(branch.points[0].solution.system, branch.points[0].solution.basis)
    for p in branch.points:
        R = prob.residual(p.A, p.lam)
        assert np.max(np.abs(R)) <= 1e-8 * prob.scale(p.A, p.lam)


def test_stability_changes_exactly_at_the_folds(branch):
    stable = branch.stable()
    lam = branch.lam
    upper, lower = sorted(f.lam for f in branch.folds())[::-1]
    i_up = int(np.argmax(np.diff(lam) < 0))
    # stable on the resonant branch up to the upper fold, unstable on the middle branch
    assert stable[: i_up - 1].all()
    middle = [i for i in range(i_up + 1, len(lam)) if lower + 1e-3 < lam[i] < upper - 1e-3
              and np.all(np.diff(lam[i_up:i + 1]) < 0)]
    assert middle and not stable[middle].any()
    # at the folds a multiplier sits on +1, up to the truncation error of the 15-harmonic
    # orbit (the monodromy is that of the exact piecewise-linear flow along it)
    for f in branch.folds():
        mu = np.asarray(f.multipliers)
        assert np.min(np.abs(mu - 1.0)) < 1e-3


def test_coexisting_solutions_match_fixed_frequency_solves(branch):
    upper, lower = sorted(f.lam for f in branch.folds())[::-1]
    W = 0.5 * (upper + lower)
    lam = branch.lam
    crossings = [i for i in range(len(lam) - 1) if (lam[i] - W) * (lam[i + 1] - W) < 0]
    assert len(crossings) == 3  # lower, middle, upper solution coexist
    amps = []
    for i in crossings:
        p = branch.points[i]
        s = g.solve_periodic(p.solution.system, W, p.solution.basis, initial=p.solution)
        amps.append(s.amplitude())
    assert len({round(a, 6) for a in amps}) == 3


def test_linear_curve_matches_analytic_amplitude():
    zeta, f1 = 0.05, 0.3
    s = g.System(mass=[[1.0]], damping=[[2 * zeta]], stiffness=[[1.0]],
                 forcing=[g.Forcing(1, cos=f1, dof=1)],
                 backlash=[g.Backlash(coordinate=[1.0], load=[1.0], stiffness=1.0,
                                      half_gap=0.0)])
    br = frequency_response(s, 0.5, 2.0, 3, stability=False)
    W = br.lam
    analytic = f1 / np.sqrt((2.0 - W**2) ** 2 + (2 * zeta * W) ** 2)
    assert np.max(np.abs(br.amplitude() - analytic) / analytic) < 1e-9
    assert not br.folds()


def test_parameter_continuation_in_a_gear_parameter():
    pair = g.GearPair(f0=0.0, ct1=50.0, ct2=50.0)

    def build(c0):
        return pair.replace(c0=c0).to_system().system

    W = pair.to_system().base_frequency(0.25)
    br = parameter_response(build, "c0", W, 0.5, 3.0, 10, stability=False)
    assert br.stop_reason.startswith("reached")
    assert br.lam[-1] == pytest.approx(3.0)
    # an independent fixed-parameter solve at the end agrees
    s = g.solve_periodic(build(3.0), W, 10, initial=br.points[-1].solution)
    assert np.max(np.abs(s.coefficients - br.points[-1].solution.coefficients)) < 1e-8


def test_options_are_validated():
    from geardyn.continuation.driver import ContinuationOptions

    with pytest.raises(g.ConfigError, match="lam_max"):
        ContinuationOptions(lam_min=1.0, lam_max=0.5)
    with pytest.raises(g.ConfigError, match="ds"):
        ContinuationOptions(lam_min=0.0, lam_max=1.0, ds=1.0, ds_max=0.1)
