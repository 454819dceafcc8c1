"""Liouville's formula at every point of continued branches.

The variational equation ``y' = A(tau) y`` has ``trace A = -trace(M^-1 C)`` whatever the
contact state and the mesh stiffness, so ``det Phi(T) = exp(-trace(M^-1 C) T)`` exactly.
The determinant is taken here from the monodromy matrix itself and the right side from the
system's matrices (not through the library's own ``det`` / ``det_liouville`` fields).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import geardyn as g
from geardyn.continuation.frc import frequency_response

RTOL = 1e-8


def check_branch(system, branch, method):
    M, C = np.asarray(system.mass), np.asarray(system.damping)
    rate = np.trace(np.linalg.solve(M, C))
    assert len(branch.points) >= 20
    worst = 0.0
    for p in branch.points:
        st = p.stability
        assert st.method == method
        phi = np.asarray(st.monodromy)
        assert phi.shape == (2 * system.n_dof, 2 * system.n_dof)
        det = np.linalg.det(phi)
        exact = np.exp(-rate * p.solution.period)
        # not a trivially satisfied identity: the determinant is far from 1 and varies
        assert exact < 0.99
        worst = max(worst, abs(det - exact) / exact)
        assert abs(det - exact) <= RTOL * exact, (p.lam, det, exact)
        # the product of the multipliers is the same determinant
        assert abs(np.prod(st.multipliers).real - exact) <= 1e-7 * exact
    return worst


def contact_states(branch) -> set[str]:
    return {p.solution.impact(0).regime for p in branch.points}


def test_gear_pair_constant_mesh_stiffness_exact_monodromy():
    gs = g.GearPair(f0=0.0, ct1=50, ct2=50, e0=0.1, J2=0.1).to_system()
    br = frequency_response(gs.system, gs.base_frequency(0.05), gs.base_frequency(0.6), 15)
    # through contact loss: the monodromy is a product over several contact intervals
    assert {"no_impact", "single_sided"} <= contact_states(br)
    check_branch(gs.system, br, "exact")


def test_gear_pair_time_varying_mesh_stiffness_magnus():
    gs = g.GearPair(f0=0.0, ct1=50, ct2=50, e0=0.1, J2=0.1).to_system()
    e = gs.system.backlash[0]
    varying = dataclasses.replace(e, stiffness_variation=(g.TrigTerm(1, cos=0.2, sin=0.05),))
    system = dataclasses.replace(gs.system, backlash=(varying,))
    # the Magnus monodromy costs ~50 ms a point: a shorter range, still through contact loss
    br = frequency_response(system, gs.base_frequency(0.13), gs.base_frequency(0.19), 10)
    assert {"no_impact", "single_sided"} <= contact_states(br)
    check_branch(system, br, "integrate")


def test_generic_three_dof_two_backlash_elements():
    k = 1.0
    system = g.System(
        mass=[[1.0, 0.0, 0.0], [0.0, 1.5, 0.0], [0.0, 0.0, 0.8]],
        damping=[[0.08, -0.02, 0.0], [-0.02, 0.1, -0.03], [0.0, -0.03, 0.06]],
        stiffness=[[1.0, 0.0, 0.0], [0.0, 0.5, 0.0], [0.0, 0.0, 0.7]],
        backlash=[
            g.Backlash(coordinate=[1.0, -1.0, 0.0], load=[k, -k, 0.0], stiffness=1.0,
                       half_gap=0.5),
            g.Backlash(coordinate=[0.0, 1.0, -1.0], load=[0.0, k, -k], stiffness=2.0,
                       half_gap=0.3),
        ],
        forcing=[g.Forcing(1, cos=0.3, dof=1)],
    )
    br = frequency_response(system, 0.4, 2.0, 12)
    regimes = {p.solution.impact(i).regime for p in br.points for i in range(2)}
    assert len(regimes) >= 2  # elements open and close along the branch
    check_branch(system, br, "exact")


def test_the_check_would_catch_a_wrong_monodromy():
    """A monodromy that drops one interval's factor violates Liouville's formula."""
    import importlib

    fl = importlib.import_module("geardyn.stability.floquet")

    gs = g.GearPair(f0=0.0, ct1=50, ct2=50, e0=0.3, J2=0.1).to_system()
    sol = g.solve_periodic(gs.system, gs.base_frequency(0.25), 15)
    sched = fl.contact_schedule(sol)
    assert sched.n_intervals >= 2
    factors = fl._exact_factors(gs.system, sol.omega, sched)
    wrong = fl._chain(factors[1:])
    rate = np.trace(np.linalg.solve(gs.system.mass, gs.system.damping))
    exact = np.exp(-rate * sol.period)
    assert abs(np.linalg.det(fl._chain(factors)) - exact) <= RTOL * exact
    assert abs(np.linalg.det(wrong) - exact) > 1e-3 * exact


@pytest.mark.parametrize("steps", [4, 32])
def test_magnus_keeps_liouville_even_with_coarse_steps(steps):
    """The Magnus generator's commutators are traceless: det is exact at any step size."""
    from geardyn.stability.floquet import monodromy

    gs = g.GearPair(f0=0.0, e0=0.3).to_system()
    e = gs.system.backlash[0]
    system = dataclasses.replace(gs.system, backlash=(
        dataclasses.replace(e, stiffness_variation=(g.TrigTerm(1, cos=0.3),
                                                    g.TrigTerm(2, sin=0.1))),))
    sol = g.solve_periodic(system, gs.base_frequency(0.3), 15)
    phi = monodromy(sol, "integrate", steps_per_cycle=steps)
    rate = np.trace(np.linalg.solve(system.mass, system.damping))
    exact = np.exp(-rate * sol.period)
    assert abs(np.linalg.det(phi) - exact) <= RTOL * exact
