"""Two-parameter continuation of boundaries (continuation/boundaries.py, twoparameter.py,
codim2.py) checked against independent references: one-parameter frequency continuations at
fixed parameter values, fine scans for the cusp, Floquet multipliers of the monodromy, the
exact extremes of the gap coordinate, a time integration for an isola, and finite
differences for every Jacobian."""

from __future__ import annotations

import numpy as np
import pytest

import geardyn as g
from geardyn.continuation.boundaries import BoundaryProblem, condition, second_compound
from geardyn.continuation.family import HBFamily, extremum
from geardyn.continuation.frc import default_options, frequency_response
from geardyn.continuation.twoparameter import continue_boundary, crossings, trace_isola
from geardyn.harmonic.basis import HarmonicBasis, evaluate
from geardyn.stability.floquet import floquet

BASIS = HarmonicBasis(15)


def spring(f=0.25, zeta=0.04):
    """x'' + 2 zeta x' + x + g(x) = f cos(W tau): contact stiffens a linear spring (folds of a
    hardening resonance, a cusp where they merge)."""
    return g.System(mass=[[1.0]], damping=[[2 * zeta]], stiffness=[[1.0]],
                    backlash=[g.Backlash(coordinate=[1.0], load=[1.0], stiffness=1.0,
                                         half_gap=1.0)],
                    forcing=[g.Forcing(1, cos=f, dof=1)])


def preload(f=0.15, c=0.12, f0=0.2):
    """A preloaded impact oscillator: no spring, mean force f0 against a dead zone; period
    doubling, folds and grazing."""
    return g.System(mass=[[1.0]], damping=[[c]], stiffness=[[0.0]],
                    backlash=[g.Backlash(coordinate=[1.0], load=[1.0], stiffness=1.0,
                                         half_gap=1.0)],
                    forcing=[g.Forcing(0, cos=f0, dof=1), g.Forcing(1, cos=f, dof=1)])


def two_dof(f=0.3, c=0.04):
    """Two grounded masses with a dead zone between them: Neimark-Sacker points."""
    return g.System(mass=[[1.0, 0.0], [0.0, 1.0]], damping=[[c, 0.0], [0.0, c]],
                    stiffness=[[1.0, 0.0], [0.0, 0.5]],
                    backlash=[g.Backlash(coordinate=[1.0, -1.0], load=[1.0, -1.0],
                                         stiffness=1.0, half_gap=1.0)],
                    forcing=[g.Forcing(1, cos=f, dof=1)])


def special(system, lo, hi, kind, **kw):
    br = frequency_response(system, lo, hi, BASIS, **kw)
    return [s for s in br.special_points if s.kind == kind]


def start_curve(build, p0, kind, lo, hi, p_range, index=0, **kw):
    sp = special(build(p0), lo, hi, kind)[index]
    fam = HBFamily(build, BASIS)
    curve = continue_boundary(fam, kind, sp.solution.coefficients.ravel(), sp.solution.omega,
                              p0, p_range, detail=sp.detail, **kw)
    return fam, curve


# -- folds -------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def fold_curve():
    return start_curve(spring, 0.25, "fold", 0.6, 2.0, (0.05, 0.6))


def test_fold_curve_passes_through_the_folds_of_frequency_continuations(fold_curve):
    fam, curve = fold_curve
    assert curve.success and not curve.closed
    for f in (0.15, 0.3, 0.5):
        reference = sorted(s.lam for s in special(spring(f), 0.6, 2.0, "fold",
                                                  stability=False))
        found = sorted(q.A[-1] for q in crossings(fam, curve, f))
        assert len(reference) == 2 and len(found) == 2
        np.testing.assert_allclose(found, reference, rtol=0, atol=1e-6)


def test_fold_curve_points_solve_the_branch_equations_with_a_singular_jacobian(fold_curve):
    fam, curve = fold_curve
    for q in curve.points[::10]:
        A, W, p = q.A[:-1], q.A[-1], q.lam * curve.p_scale
        R, RA, _ = fam.evaluate(A, W, p)
        assert np.max(np.abs(R)) <= 1e-8 * fam.scale(A, W, p)
        s = np.linalg.svd(RA, compute_uv=False)
        assert s[-1] <= 1e-8 * s[0]


def test_one_fold_curve_holds_both_folds_through_the_cusp(fold_curve):
    """Continued towards small forcing, the upper fold goes round the cusp and comes back
    as the lower fold: both folds of the start branch are on one curve."""
    fam, curve = fold_curve
    assert len(crossings(fam, curve, 0.25)) == 2
    assert curve.p.min() < 0.15 < curve.p.max()
    assert [c.kind for c in curve.codim2].count("cusp") == 1


def _fold_count(f):
    lo, hi = 0.95, 1.15
    br = frequency_response(spring(f), lo, hi, BASIS, stability=False,
                            options=default_options(lo, hi, ds=1e-3, ds_max=2e-3,
                                                    max_points=20000))
    return len(br.folds())


def test_cusp_where_fine_scans_see_the_two_folds_merge(fold_curve):
    """Independent reference: bisection in the forcing on whether a finely stepped
    frequency continuation meets two folds or none."""
    _, curve = fold_curve
    cusp = next(c for c in curve.codim2 if c.kind == "cusp")
    assert cusp.located
    a, b = 0.05, 0.12
    assert _fold_count(a) == 0 and _fold_count(b) == 2
    while b - a > 2e-3 * b:
        m = 0.5 * (a + b)
        a, b = (a, m) if _fold_count(m) == 2 else (m, b)
    assert abs(cusp.p - 0.5 * (a + b)) <= 0.01 * cusp.p
    assert a - 1e-3 * a <= cusp.p <= b + 1e-3 * b  # inside the bracket, to its resolution


# -- period doubling, Neimark-Sacker, grazing --------------------------------------------------


def test_period_doubling_curve_through_the_branches_period_doublings():
    """The curve's Hill-type condition (odd block of the period-2 Jacobian) against the
    Floquet multipliers of the frequency branches: the same points to within the HB
    truncation error, a multiplier at -1, and a period-2 branch born there."""
    from geardyn.continuation.switching import odd_fraction, period_doubled_branch

    fam, curve = start_curve(preload, 0.15, "period_doubling", 0.3, 1.2, (0.1, 0.2))
    assert len(curve.points) > 10
    # the two period doublings at f = 0.15 merge where the curve turns in f, and the
    # branches below it have none
    turn = [c for c in curve.codim2 if c.kind == "flip_turning"]
    assert len(turn) == 1 and turn[0].located
    below = turn[0].p - 0.002
    assert not special(preload(below), 0.3, 1.2, "period_doubling")
    assert len(special(preload(turn[0].p + 0.002), 0.3, 1.2, "period_doubling")) >= 2
    for f in (0.14, 0.17):
        reference = sorted(s.lam for s in special(preload(f), 0.3, 1.2, "period_doubling"))
        found = [q for q in crossings(fam, curve, f)]
        assert found
        for q in found:
            W = q.A[-1]
            assert min(abs(np.array(reference) - W)) < 1e-4
            mu = floquet(q.solution).multipliers
            assert np.min(np.abs(mu + 1.0)) < 1e-3
    # a period-2 branch leaves the curve point (branch switching on the singular odd block)
    q = found[0]
    opts = default_options(q.A[-1], q.A[-1] + 0.05, max_points=8)
    branch = period_doubled_branch(q.solution, opts, stability=False)
    assert max(odd_fraction(p.solution) for p in branch.points) > 1e-6


def test_grazing_curve_keeps_the_extreme_on_the_flank():
    fam, curve = start_curve(preload, 0.15, "grazing", 0.3, 1.2, (0.12, 0.2),
                             W_range=(0.2, 1.4))
    assert curve.detail == "e1:u_min-b"
    for q in curve.points[::5]:
        lo, _ = q.solution.extremes(0, "u")
        assert abs(lo - 1.0) < 1e-9  # u_min = +b: the drive flank is just left
    for f in (0.13, 0.18):
        reference = [s.lam for s in special(preload(f), 0.3, 1.2, "grazing", stability=False)
                     if s.detail == "e1:u_min-b"]
        found = [q.A[-1] for q in crossings(fam, curve, f)]
        assert found and all(min(abs(np.array(reference) - W)) < 1e-6 for W in found)


def test_neimark_sacker_curve_keeps_a_pair_on_the_unit_circle():
    fam, curve = start_curve(two_dof, 0.3, "neimark_sacker", 0.7, 1.4, (0.26, 0.34))
    assert len(curve.points) > 5
    for f in (0.28, 0.32):
        reference = [s.lam for s in special(two_dof(f), 0.7, 1.4, "neimark_sacker")]
        found = crossings(fam, curve, f)
        assert found
        for q in found:
            assert min(abs(np.array(reference) - q.A[-1])) < 1e-6
            mu = floquet(q.solution).multipliers  # sorted by modulus: the critical pair first
            assert abs(mu[0].imag) > 1e-3 and mu[1] == pytest.approx(np.conj(mu[0]))
            assert abs(abs(mu[0]) - 1.0) < 1e-8 and abs(mu[2]) < 1.0 - 1e-3


# -- Jacobians ---------------------------------------------------------------------------------


@pytest.mark.parametrize("kind, build, p0, lo, hi, W_of", [
    ("fold", spring, 0.25, 0.6, 2.0, None),
    ("period_doubling", preload, 0.15, 0.3, 1.2, None),
    ("grazing", preload, 0.15, 0.3, 1.2, None),
    ("neimark_sacker", two_dof, 0.3, 0.7, 1.4, None),
])
def test_augmented_jacobians_match_finite_differences(kind, build, p0, lo, hi, W_of):
    sp = special(build(p0), lo, hi, kind)[0]
    prob = BoundaryProblem(HBFamily(build, BASIS), condition(kind, sp.detail), 0.1)
    Y = np.concatenate([sp.solution.coefficients.ravel(), [sp.solution.omega]])
    lam = p0 / 0.1
    prob.initialize(Y, lam)
    G, J, Jl = prob.evaluate(Y, lam)
    fd = np.empty_like(J)
    for j in range(Y.size):
        h = 1e-6 * max(1.0, abs(Y[j]))
        e = np.zeros(Y.size)
        e[j] = h
        fd[:, j] = (prob.evaluate(Y + e, lam)[0] - prob.evaluate(Y - e, lam)[0]) / (2 * h)
    h = 1e-5
    fdl = (prob.evaluate(Y, lam + h)[0] - prob.evaluate(Y, lam - h)[0]) / (2 * h)
    scale = np.max(np.abs(J[-1]))
    assert np.max(np.abs(J[:-1] - fd[:-1])) <= 1e-6 * np.max(np.abs(J[:-1]))
    assert np.max(np.abs(J[-1] - fd[-1])) <= 1e-5 * scale  # the test function's gradient
    assert np.max(np.abs(Jl - fdl)) <= 1e-4 * max(np.max(np.abs(Jl)), 1e-12)


def test_second_compound_has_the_pair_products_as_eigenvalues():
    rng = np.random.default_rng(3)
    P = rng.normal(size=(4, 4))
    mu = np.linalg.eigvals(P)
    pairs = np.sort_complex(np.array([mu[i] * mu[j] for i in range(4) for j in range(i)]))
    np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(second_compound(P))), pairs,
                               atol=1e-10)


def test_extremum_and_its_envelope_gradient():
    rng = np.random.default_rng(5)
    real = rng.normal(size=21)
    for which, sign in (("max", 1), ("min", -1)):
        value, t = extremum(real, which)
        grid = evaluate(real, np.linspace(0, 2 * np.pi, 20001))
        assert sign * value >= sign * (grid.max() if sign > 0 else grid.min()) - 1e-12
        assert abs(value - (grid.max() if sign > 0 else grid.min())) < 1e-6
        assert abs(float(evaluate(real, np.array(t), 1))) < 1e-9


# -- an isola that detaches --------------------------------------------------------------------


@pytest.fixture(scope="module")
def paper_lower_fold():
    from geardyn.studies.parameters import variant

    problem = g.problem("paper")
    system, fmap = variant(problem, {"c0": 1.0})
    folds = [s for s in frequency_response(system, fmap.base(0.1), fmap.base(0.6),
                                           problem.basis()).special_points
             if s.kind == "fold"]
    lower = min(folds, key=lambda s: s.lam)
    fam = HBFamily(lambda v: variant(problem, {"c0": v})[0], problem.basis())
    curve = continue_boundary(fam, "fold", lower.solution.coefficients.ravel(),
                              lower.solution.omega, 1.0, (0.05, 3.0))
    return problem, fmap, fam, curve


def test_fold_curve_shows_an_isola_no_branch_from_the_ends_meets(paper_lower_fold):
    """Paper preset, (omega, c0): the lower fold of the primary resonance goes on past
    c0 = 2.82, where the resonance detaches from the branch as an isola. At c0 = 2.9 the
    fold curve's point starts a closed branch; the frequency continuation from the end of
    the range never reaches it, and a time integration from the isola's stable solution
    stays on it: a large-amplitude attractor that the one-parameter curve misses."""
    from geardyn.analysis.classify import classify
    from geardyn.analysis.poincare import RecordSettings, record_attractor
    from geardyn.studies.parameters import variant

    problem, fmap, fam, curve = paper_lower_fold
    assert curve.p.max() == pytest.approx(3.0)
    merges = [c for c in curve.codim2 if c.kind == "isola_merge"]
    assert merges and all(c.located for c in merges)
    assert 2.7 < merges[0].p < 2.9
    (q,) = crossings(fam, curve, 2.9)
    iso = trace_isola(fam, q.A[:-1], q.A[-1], 2.9, (fmap.base(0.1), fmap.base(0.6)))
    assert iso.meta["closed"]
    system, _ = variant(problem, {"c0": 2.9})
    main = frequency_response(system, fmap.base(0.1), fmap.base(0.6), problem.basis(),
                              stability=False)
    stable = [p for p in iso.points if p.stability.stable]
    top = max(stable, key=lambda p: p.solution.amplitude())
    # the branch from the ends of the range stays far below the isola's stable solutions
    assert main.success and main.amplitude().max() < 0.6 * top.solution.amplitude()
    sol = top.solution
    x0, v0 = sol.displacement(np.zeros(1))[:, 0], sol.velocity(np.zeros(1))[:, 0]
    rec = record_attractor(system, sol.omega, x0, v0, RecordSettings(transient=200, record=20))
    motion = classify(rec)
    assert motion.label == "period-1"
    q_hb = float(sol.q(np.zeros(1), 0)[0])
    assert abs(rec.poincare_q[-1] - q_hb) <= 1e-2 * sol.amplitude()
