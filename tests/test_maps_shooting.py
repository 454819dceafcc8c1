"""Two-parameter maps by shooting (``geardyn map --solver shooting``: studies/maps.py,
continuation/shooting_family.py) against independent truth: one-parameter shooting
continuations at fixed forcing levels (their located folds and period doublings), the
harmonic-balance curves within its truncation error, the orbits' own exact Floquet
multipliers and extremes, and finite differences of the family's exact quantities."""

from __future__ import annotations

import json

import numpy as np
import pytest

import geardyn as g
from geardyn.cli.main import main
from geardyn.continuation import shooting as sc
from geardyn.continuation import shooting_family as sf
from geardyn.continuation.twoparameter import continue_boundary, crossings
from geardyn.io.config import loads_config
from geardyn.io.store import read_csv
from geardyn.studies.maps import _hb_family, _shooting_family
from geardyn.studies.parameters import builder
from oscillators import PRELOAD, SPRING

FORCE = "system.forcing[1].cos"
AMPLITUDE = "system.forcing[2].cos"
RANGE = (0.05, 0.4)
OMEGA = (0.8, 1.5)


@pytest.fixture(scope="module")
def spring():
    return loads_config(SPRING)


@pytest.fixture(scope="module")
def maps(spring):
    """The fold and grazing curves of the spring by shooting and by harmonic balance."""
    kw = dict(grid=None, curves=["fold", "grazing"])
    return {s: g.studies.map(spring, FORCE, *RANGE, *OMEGA, solver=s, **kw)
            for s in ("shooting", "hb")}


def _curves(result, kind, detail=""):
    return [t.curve for t in result.curves if t.curve.kind == kind and t.curve.detail == detail]


def _at(family, curves, p):
    return sorted(float(q.A[-1]) for c in curves for q in crossings(family, c, p))


def test_shooting_fold_curve_passes_through_one_parameter_shooting_folds(spring, maps):
    """At three forcing levels the fold curve's points are the folds that one-parameter
    shooting continuations in W locate (an independent computation: the sign change of the
    branch tangent's W-component), to 1e-6 relative."""
    result = maps["shooting"]
    assert result.success and [t.id for t in result.curves].count("fold-1") == 1
    (curve,) = _curves(result, "fold")
    assert curve.success and curve.points[0].solution.method == "shooting"
    fam = _shooting_family(spring, FORCE, RANGE)
    build = builder(spring, FORCE)
    for f in (0.12, 0.25, 0.38):
        branch = sc.frequency_response(build(f), OMEGA[0], OMEGA[1], stability=False)
        reference = sorted(s.lam for s in branch.special_points if s.kind == "fold")
        found = _at(fam, [curve], f)
        assert len(reference) == 2 and len(found) == 2, (f, reference, found)
        np.testing.assert_allclose(found, reference, rtol=1e-6, atol=0)


def test_shooting_and_hb_fold_curves_agree_within_the_truncation_error(spring, maps):
    """The shooting curve (exact orbits) and the HB curve (15 harmonics) are within 1e-3 of
    each other in W at every forcing level; so is their cusp, within 1 % in both
    coordinates."""
    sh, hb = maps["shooting"], maps["hb"]
    fam_sh, fam_hb = _shooting_family(spring, FORCE, RANGE), _hb_family(spring, FORCE, RANGE)
    for f in (0.1, 0.2, 0.3, 0.4):
        a = _at(fam_sh, _curves(sh, "fold"), f)
        b = _at(fam_hb, _curves(hb, "fold"), f)
        assert len(a) == len(b) == 2
        np.testing.assert_allclose(a, b, rtol=1e-3, atol=0)
    (c_sh,) = [c for c in sh.codim2 if c["kind"] == "cusp"]
    (c_hb,) = [c for c in hb.codim2 if c["kind"] == "cusp"]
    assert c_sh["located"] and c_hb["located"]
    assert c_sh[FORCE] == pytest.approx(c_hb[FORCE], rel=1e-2)
    assert c_sh["W"] == pytest.approx(c_hb["W"], rel=1e-2)


def test_shooting_grazing_curves_touch_the_flanks_exactly(spring, maps):
    """Every point of a shooting grazing curve is an orbit whose exact extreme of u sits on
    the flank (to the corrector's tolerance), and the curves agree with harmonic balance's
    within its truncation error."""
    sh, hb = maps["shooting"], maps["hb"]
    fam_sh, fam_hb = _shooting_family(spring, FORCE, RANGE), _hb_family(spring, FORCE, RANGE)
    for detail, which, target in (("e1:u_max-b", 1, 1.0), ("e1:u_min+b", 0, -1.0)):
        (curve,) = _curves(sh, "grazing", detail)
        assert curve.success and len(curve.points) > 20
        for q in curve.points:
            assert q.solution.extremes(0, "u")[which] == pytest.approx(target, abs=1e-8)
            assert q.solution.residual < 1e-8
        for f in (0.15, 0.3):
            a = _at(fam_sh, [curve], f)
            b = _at(fam_hb, _curves(hb, "grazing", detail), f)
            assert len(a) == len(b) >= 1
            np.testing.assert_allclose(a, b, rtol=1e-3, atol=0)


# -- the family's derivatives ------------------------------------------------------------------


@pytest.fixture(scope="module")
def off_orbit(spring):
    """A family and a state near (not on) an impacting orbit at f = 0.3, W = 0.95."""
    fam = sf.ShootingFamily(builder(spring, FORCE))
    p, W = 0.3, 0.95
    orbit = g.shoot(fam.system(p), W)
    assert orbit.impact(0).regime != "no_impact"
    A = fam.unknowns(orbit.state, p) * 1.01 + 0.003
    return fam, A, W, p


def _central(f, x, h):
    return np.array([(f(x + h * e) - f(x - h * e)) / (2 * h) for e in np.eye(x.size)]).T


def test_family_jacobians_match_differences_of_the_residual(off_orbit):
    fam, A, W, p = off_orbit
    R, JA, JW = fam.evaluate(A, W, p)
    h = 1e-6
    np.testing.assert_allclose(JA, _central(lambda a: fam.residual(a, W, p), A, h),
                               rtol=0, atol=1e-8)
    dW = (fam.residual(A, W + h, p) - fam.residual(A, W - h, p)) / (2 * h)
    np.testing.assert_allclose(JW, dW, rtol=0, atol=1e-8)
    np.testing.assert_allclose(fam.monodromy(A, W, p), JA + np.eye(2), rtol=0, atol=0)
    np.testing.assert_allclose(fam.flip_matrix(A, W, p), JA + 2 * np.eye(2), rtol=0, atol=0)


def test_second_derivatives_in_W_match_a_ten_times_finer_difference(off_orbit, monkeypatch):
    """jacobian_dW and extreme_dW (central differences of exact quantities, step W_STEP)
    agree with the same difference at a ten times smaller step to 1e-7 of their scale,
    and jacobian_dW with a difference of the exact dR/dA."""
    fam, A, W, p = off_orbit
    D = fam.jacobian_dW(A, W, p)
    ext = [fam.extreme_dW(A, W, p, 0, w) for w in ("max", "min")]
    monkeypatch.setattr(sf, "W_STEP", sf.W_STEP / 10)
    D_fine = fam.jacobian_dW(A, W, p)
    ext_fine = [fam.extreme_dW(A, W, p, 0, w) for w in ("max", "min")]
    scale = np.max(np.abs(D))
    assert np.max(np.abs(D - D_fine)) < 1e-7 * scale
    np.testing.assert_allclose(ext, ext_fine, rtol=1e-6, atol=1e-9)
    h = 1e-4
    plain = (fam.evaluate(A, W + h, p)[1] - fam.evaluate(A, W - h, p)[1]) / (2 * h)
    assert np.max(np.abs(D - plain)) < 1e-6 * scale
    extremes = [(fam.extreme(A, W + h, p, 0, w)[0] - fam.extreme(A, W - h, p, 0, w)[0])
                / (2 * h) for w in ("max", "min")]
    np.testing.assert_allclose(ext, extremes, rtol=1e-6, atol=1e-9)


def test_flip_gradient_and_extreme_gradient_match_differences(off_orbit):
    """flip_gradient (the symmetry trick on the exact monodromy) and the envelope-theorem
    gradient of the extremes (the state transition to the extremal phase) against plain
    central differences of w^T M v and of the exact extreme."""
    fam, A, W, p = off_orbit
    v, w = np.array([0.3, -1.0]), np.array([0.7, 0.2])
    grad = fam.flip_gradient(A, W, p, v, w)
    assert np.max(np.abs(grad)) > 1e-2  # contact: the monodromy depends on the state
    fd = _central(lambda a: w @ fam.flip_matrix(a, W, p) @ v, A, 1e-6)
    np.testing.assert_allclose(grad, fd, rtol=1e-6, atol=1e-9)
    for which in ("max", "min"):
        value, gA = fam.extreme(A, W, p, 0, which)
        lo, hi = fam.solution(A, W, p).extremes(0, "u")
        assert value == (hi if which == "max" else lo)
        fd = _central(lambda a, which=which: fam.extreme(a, W, p, 0, which)[0], A, 1e-6)
        np.testing.assert_allclose(gA, fd, rtol=1e-6, atol=1e-9)


def test_transition_to_a_phase_is_the_jacobian_of_the_state_there(off_orbit):
    fam, A, W, p = off_orbit
    orbit = fam.solution(A, W, p)
    z = orbit.state
    for t in (0.0, 0.37 * orbit.period, orbit.events.tau[0] + 1e-3, orbit.period):
        phi = sf.transition(orbit, t)
        h = 1e-6
        fd = np.column_stack([(orbit.propagator.flow(z + h * e, 0.0, t)
                               - orbit.propagator.flow(z - h * e, 0.0, t)) / (2 * h)
                              for e in np.eye(2)])
        np.testing.assert_allclose(phi, fd, rtol=0, atol=1e-7)


# -- period doubling ---------------------------------------------------------------------------


def test_period_doubling_curve_has_a_multiplier_at_minus_one():
    """The preloaded impact oscillator over the forcing amplitude: every point of the
    period-doubling curve by shooting has an exact Floquet multiplier at -1 (to 1e-8), and
    the curve passes through the period doublings of one-parameter shooting continuations."""
    problem = loads_config(PRELOAD)
    p_range = (0.1, 0.2)
    fam = _shooting_family(problem, AMPLITUDE, p_range)
    build = builder(problem, AMPLITUDE)
    branch = sc.frequency_response(build(0.15), 0.3, 1.2)
    pds = [s for s in branch.special_points if s.kind == "period_doubling"]
    assert pds
    sp = pds[0]
    curve = continue_boundary(fam, "period_doubling", fam.unknowns(sp.solution.state, 0.15),
                              sp.lam, 0.15, p_range)
    assert curve.success and len(curve.points) > 20
    for q in curve.points:
        mu = np.asarray(q.solution.multipliers)
        assert np.min(np.abs(mu + 1.0)) < 1e-8, (q.A[-1], mu)
    f = 0.17
    ref = sorted(s.lam for s in sc.frequency_response(build(f), 0.3, 1.2).special_points
                 if s.kind == "period_doubling")
    for W in _at(fam, [curve], f):
        assert min(abs(np.array(ref) - W)) < 1e-6 * W


def test_fold_curve_passes_a_fold_grazing_corner():
    """The preloaded oscillator: a fold curve meets a grazing (the contact interval at the
    rebound flank appears) where the exact map's second derivatives grow without bound. The
    curve by shooting passes that corner and reaches both ends of the range (before the
    boundary context's central p-differences it crept at ds ~ 2e-6 into max_points), and
    on both sides of it passes through the folds of one-parameter shooting continuations."""
    problem = loads_config(PRELOAD)
    p_range = (0.1, 0.2)
    fam = _shooting_family(problem, AMPLITUDE, p_range)
    build = builder(problem, AMPLITUDE)
    folds = [s for s in sc.frequency_response(build(0.125), 0.3, 1.2, stability=False
                                              ).special_points if s.kind == "fold"]
    sp = min(folds, key=lambda s: abs(s.lam - 0.455))
    curve = continue_boundary(fam, "fold", fam.unknowns(sp.solution.state, 0.125), sp.lam,
                              0.125, p_range)
    assert curve.success and len(curve.points) < 300
    assert sorted(curve.p[[0, -1]]) == pytest.approx(list(p_range), abs=1e-12)
    graze = [c for c in curve.codim2 if c.kind == "fold_grazing"]
    assert graze and 0.105 < graze[0].p < 0.11
    for f in (0.103, 0.115):  # below and above the corner
        ref = [s.lam for s in sc.frequency_response(build(f), 0.3, 1.2, stability=False
                                                    ).special_points if s.kind == "fold"]
        found = _at(fam, [curve], f)
        assert found and all(min(abs(np.array(ref) - W)) < 1e-6 * W for W in found)


def two_dof(f=0.3, c=0.04):
    """Two grounded masses with a dead zone between them (tests/test_boundaries.py):
    Neimark-Sacker points."""
    return g.System(mass=[[1.0, 0.0], [0.0, 1.0]], damping=[[c, 0.0], [0.0, c]],
                    stiffness=[[1.0, 0.0], [0.0, 0.5]],
                    backlash=[g.Backlash(coordinate=[1.0, -1.0], load=[1.0, -1.0],
                                         stiffness=1.0, half_gap=1.0)],
                    forcing=[g.Forcing(1, cos=f, dof=1)])


def test_neimark_sacker_curve_keeps_a_pair_on_the_unit_circle():
    """Two DOF: every point of the Neimark-Sacker curve by shooting has a complex pair of
    exact multipliers on the unit circle (to 1e-8), and the curve passes through the
    Neimark-Sacker points of one-parameter shooting continuations."""
    fam = sf.ShootingFamily(two_dof)
    sp = next(s for s in sc.frequency_response(two_dof(0.3), 0.7, 1.4).special_points
              if s.kind == "neimark_sacker")
    curve = continue_boundary(fam, "neimark_sacker", fam.unknowns(sp.solution.state, 0.3),
                              sp.lam, 0.3, (0.26, 0.34))
    assert len(curve.points) > 5
    for q in curve.points:
        mu = np.asarray(q.solution.multipliers)  # by modulus: the critical pair first
        assert abs(mu[0].imag) > 1e-3 and mu[1] == pytest.approx(np.conj(mu[0]))
        assert abs(abs(mu[0]) - 1.0) < 1e-8 and abs(mu[2]) < 1.0 - 1e-3
    for f in (0.28, 0.32):
        ref = [s.lam for s in sc.frequency_response(two_dof(f), 0.7, 1.4).special_points
               if s.kind == "neimark_sacker"]
        found = _at(fam, [curve], f)
        assert found and all(min(abs(np.array(ref) - W)) < 1e-6 * W for W in found)


# -- the command line --------------------------------------------------------------------------


def test_cli_map_by_shooting_writes_curves_and_points(tmp_path):
    config = tmp_path / "spring.toml"
    config.write_text(SPRING)
    out = tmp_path / "out"
    assert main(["map", "--config", str(config), "--param", FORCE, "--from", "0.05", "--to",
                 "0.4", "--omega-from", "0.8", "--omega-to", "1.5", "--no-grid", "--curves",
                 "fold", "--solver", "shooting", "--out", str(out)]) == 0
    curves = read_csv(out / "curves.csv")
    for col in ("curve", "kind", "omega", FORCE, "amplitude", "W", "detail", "point"):
        assert col in curves, col
    assert set(curves["kind"]) == {"fold"} and len(curves["curve"]) > 20
    points = json.loads((out / "points.json").read_text())
    assert points["options"]["solver"] == "shooting"
    assert [p["kind"] for p in points["points"]] == ["cusp"]
    assert not (out / "map.csv").exists()


def test_cli_map_shooting_on_a_time_varying_stiffness_is_a_one_line_error(tmp_path, capsys):
    cfg = tmp_path / "kvar.toml"
    cfg.write_text(SPRING.replace("half_gap = 1.0\n", "half_gap = 1.0\nstiffness_variation = "
                                  "[{harmonic = 1, cos = 0.2}]\n"))
    out = tmp_path / "never"
    assert main(["map", "--config", str(cfg), "--param", FORCE, "--from", "0.05", "--to",
                 "0.4", "--omega-from", "0.8", "--omega-to", "1.5", "--no-grid",
                 "--solver", "shooting", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--solver shooting: needs time-invariant element stiffness" in err[0]
    assert "--solver hb" in err[0] and not out.exists()
