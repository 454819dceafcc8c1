"""Bifurcation sweeps and motion classification on an independent 1-DOF backlash oscillator
(x'' + 2 zeta x' + g(x) = f0 + f1 cos W tau, known period doubling), on the seed pair and on a
generic config system; the classification rules on synthetic Poincare sections."""

from __future__ import annotations

import numpy as np
import pytest

import geardyn as g
from geardyn.analysis.classify import ClassifyOptions, classify, detect_period, spectrum
from geardyn.analysis.poincare import AttractorRecord, RecordSettings, record_attractor
from geardyn.continuation.start import solve_periodic
from geardyn.errors import ConfigError
from geardyn.io.config import loads_config
from geardyn.stability.floquet import floquet
from geardyn.studies.diagram import (
    SweepPlan,
    bifurcation,
    initial_state,
    merge_ranges,
    parameter,
    run_sweep,
)
from oscillators import OSC_TOML


def oscillator(zeta: float, f0: float, f1: float, b: float = 1.0) -> g.System:
    return g.System(
        mass=[[1.0]], damping=[[2.0 * zeta]], stiffness=[[0.0]],
        backlash=[g.Backlash(coordinate=[1.0], load=[1.0], stiffness=1.0, half_gap=b)],
        forcing=[g.Forcing(0, cos=f0, dof=1), g.Forcing(1, cos=f1, dof=1)],
    )




# ---- the known period doubling ---------------------------------------------------------------


def test_up_sweep_finds_the_period_doubling_of_the_lower_branch():
    # zeta = 0.05, f0 = f1 = 0.2: HB continuation has a period doubling near W = 0.51-0.54 on
    # the single-sided (lower) branch; an up sweep from W = 0.45 follows that branch (a
    # fresh start at W >= 0.49 lands on the coexisting double-sided branch instead)
    s = oscillator(0.05, 0.2, 0.2)
    res = bifurcation(s, "omega", np.linspace(0.45, 0.52, 8), mode="up",
                      classify_options=ClassifyOptions(n_peaks=6))
    labels = {round(v, 3): m for v, m, _ in res.labels_by_value()}
    assert all(labels[w] == "period-1" for w in (0.45, 0.47, 0.49, 0.5))
    assert labels[0.51] == "period-2" and labels[0.52] == "period-2"
    p2 = [p for p in res.points if p.value > 0.505]
    for p in p2:
        assert p.motion.settled and p.motion.lyapunov < 0
        assert p.motion.impact == "single_sided"
        # two distinct points, alternating
        assert abs(p.q[-1] - p.q[-2]) > 1e-3 and abs(p.q[-1] - p.q[-3]) < 1e-6
    # the spectrum of a period-2 orbit has lines at odd multiples of W/2
    assert p2[-1].motion.peaks[0] == pytest.approx(1.0)
    assert any(abs(f % 1.0 - 0.5) < 1e-9 for f in p2[-1].motion.peaks)
    assert not any(abs(f % 1.0 - 0.5) < 1e-9 for f in res.points[0].motion.peaks)
    text = [r["text"] for r in res.regimes()["motion"]]
    assert text[1].startswith("period-2 for 0.51 <= omega <= 0.52")


def test_unstable_period_one_orbit_gives_way_to_a_subharmonic_attractor():
    # zeta = 0.1, f0 = 0.2, f1 = 0.6, W = 1.3: the period-1 HB orbit has a multiplier < -1
    s = oscillator(0.1, 0.2, 0.6)
    sol = solve_periodic(s, 1.3, 60)
    mu = floquet(sol).multipliers
    assert sol.converged and np.min(mu.real) < -1.0 and abs(mu[0].imag) < 1e-9
    m = classify(record_attractor(s, 1.3))
    assert m.motion == "periodic" and m.period >= 2 and m.period % 2 == 0
    assert m.lyapunov < 0


def test_period_one_poincare_points_equal_the_hb_solution():
    # W = 0.3: a single period-1 attractor with separation (single-sided impacts)
    s = oscillator(0.05, 0.2, 0.2)
    W = 0.3
    # 100 harmonics (from the 40-harmonic solution): the dead zone's harmonics decay slowly
    sol = solve_periodic(s, W, 100, initial=solve_periodic(s, W, 40))
    t = np.array([0.0])
    q_hb, dq_hb = float(sol.displacement(t)[0, 0]), float(sol.velocity(t)[0, 0])
    lo, hi = sol.extremes(0, "q")
    for nsp, tol in ((1600, 1e-4), (6400, 1e-5)):  # Newmark is second order in the step
        res = bifurcation(s, "omega", [W], settings=RecordSettings(steps_per_period=nsp))
        p = res.points[0]
        assert p.motion.label == "period-1" and p.motion.impact == sol.impact(0).regime
        assert np.max(np.abs(p.q - q_hb)) < tol * (hi - lo)
        assert np.max(np.abs(p.dq - dq_hb)) < tol * (hi - lo) * W


def test_fresh_runs_are_seeded_and_expose_coexisting_attractors():
    s = oscillator(0.05, 0.2, 0.2)
    # run 0 is the static equilibrium at rest; runs >= 1 the same draw at every value
    x0, v0 = initial_state(s, 0.46, 0)
    assert np.allclose(v0, 0) and x0[0] == pytest.approx(1.2)
    a = initial_state(s, 0.46, 3, seed=7)
    b = initial_state(s, 0.47, 3, seed=7)
    c = initial_state(s, 0.46, 3, seed=8)
    assert np.array_equal(a[0], b[0]) and not np.array_equal(a[0], c[0])
    res = bifurcation(s, "omega", [0.46, 0.47], runs=4)
    labels = dict((round(v, 3), m) for v, m, _ in res.labels_by_value())
    assert " + " in labels[0.46] and " + " in labels[0.47]  # two attractors each
    single = bifurcation(s, "omega", [0.46, 0.47], runs=1)
    for p in single.points:  # run 0 does not depend on how many runs there are
        twin = next(q for q in res.points if q.index == p.index and q.run == 0)
        assert np.array_equal(p.q, twin.q)


# ---- parameters of every kind ----------------------------------------------------------------


def test_gear_parameter_sweep_rebuilds_the_pair_and_validates():
    pair = g.GearPair(f0=0.0)
    spec = parameter(pair, "c0", omega=0.3)
    s1, W1 = spec.build(0.5)
    s2, W2 = spec.build(2.0)
    assert W1 == W2 == pair.to_system().base_frequency(0.3)
    assert not np.array_equal(s1.damping, s2.damping)
    res = bifurcation(pair, "c0", [0.5, 2.0], omega=0.3,
                      settings=RecordSettings(transient=60, record=20))
    assert [p.motion.motion for p in res.points] == ["periodic", "periodic"]
    assert res.plan.spec.label == "c0 [dimensionless]"
    assert parameter(pair, "km", omega=0.3).label == "km [N/m]"
    with pytest.raises(ConfigError, match="not a gear parameter"):
        parameter(pair, "kmm", omega=0.3)
    with pytest.raises(ConfigError, match="--omega: required"):
        parameter(pair, "c0")
    with pytest.raises(ConfigError, match="c0"):
        parameter(pair, "c0", omega=0.3).build(-1.0)


def test_omega_of_a_gear_pair_maps_to_the_base_frequency():
    pair = g.GearPair()
    _, W = parameter(pair, "omega").build(0.3)
    assert W == pytest.approx(pair.to_system().base_frequency(0.3))
    mesh = g.GearPair(f0=0.0)
    _, Wm = parameter(mesh, "omega").build(0.3)
    assert Wm == pytest.approx(20 * 0.3)  # mesh frequency is the base without fluctuation


def test_config_key_path_sweep_of_a_generic_system():
    problem = loads_config(OSC_TOML)
    spec = parameter(problem, "system.damping[1][1]", omega=0.5)
    system, W = spec.build(0.3)
    assert system.damping[0, 0] == 0.3 and W == 0.5
    res = bifurcation(problem, "system.damping[1][1]", [0.1, 0.3], omega=0.5,
                      settings=RecordSettings(transient=100, record=20))
    lam = [p.motion.lyapunov for p in res.points]
    assert lam[1] < lam[0] < 0  # more damping, faster contraction
    with pytest.raises(ConfigError):
        parameter(problem, "system.nothing", omega=0.5).build(1.0)


def test_down_sweep_runs_from_the_largest_value():
    s = oscillator(0.05, 0.2, 0.2)
    plan = SweepPlan(parameter(s, "omega"), (0.5, 0.46, 0.48), mode="down",
                     settings=RecordSettings(transient=100, record=20))
    assert plan.chain_order() == [0, 2, 1]
    res = run_sweep(plan)
    assert [p.value for p in res.points] == [0.5, 0.46, 0.48]  # output in the given order


# ---- classification rules on synthetic sections ----------------------------------------------


def synthetic(points_q: np.ndarray, points_dq: np.ndarray, lam_T: float,
              m: int = 32) -> AttractorRecord:
    P = points_q.size
    T = 2 * np.pi
    x = np.concatenate([[points_q[0]], points_q])[None, :]
    v = np.concatenate([[points_dq[0]], points_dq])[None, :]
    t = np.arange(P * m) / m
    q = np.sin(2 * np.pi * t) + 0.1 * np.interp(t, np.arange(P), points_q)
    return AttractorRecord(
        W=1.0, period=T, x_poincare=x, v_poincare=v, q=q, dq=np.cos(2 * np.pi * t),
        u_min=np.array([-2.0]), u_max=np.array([2.0]), half_gaps=np.array([1.0]),
        lyapunov=lam_T / T, log_growth=np.full(P, lam_T), samples_per_period=m,
        steps_per_period=m, steps=0, wall_time=0.0, stats={"qvec": [1.0]})


def test_classification_rules():
    k = np.arange(100)
    # period 3: three points repeated
    rec = synthetic(np.array([0.1, 0.5, 0.9])[k % 3], np.array([0.0, 0.3, -0.3])[k % 3], -0.3)
    m = classify(rec)
    assert (m.motion, m.period, m.settled, m.impact) == ("periodic", 3, True, "double_sided")
    # a closed curve with an irrational rotation number and a zero exponent: quasi-periodic
    phi = 2 * np.pi * k * (np.sqrt(5) - 1) / 2
    m = classify(synthetic(0.5 * np.cos(phi), 0.5 * np.sin(phi), 0.001))
    assert m.motion == "quasi-periodic" and m.period is None
    # the same points with a positive exponent: chaotic
    assert classify(synthetic(0.5 * np.cos(phi), 0.5 * np.sin(phi), 0.4)).motion == "chaotic"
    # unsettled but attracting: periodic with the best return period, not settled
    decay = 0.99 ** k
    m = classify(synthetic(decay * (-1.0) ** k, 0 * k, -0.05))
    assert (m.motion, m.period, m.settled) == ("periodic", 2, False)
    # the tolerance decides
    opt = ClassifyOptions(period_tol=1e-1)
    assert classify(synthetic(decay * (-1.0) ** k, 0 * k, -0.05), opt).settled


def test_detect_period_and_spectrum():
    z = np.column_stack([np.tile([1.0, 2.0, 3.0, 4.0], 25), np.zeros(100)])
    n, best, d = detect_period(z, 10, 1e-9)
    assert n == 4 and best == 4 and d == 0.0
    m = 64
    t = np.arange(100 * m) / m  # 100 periods of W, in periods
    f, a, bb = spectrum(0.3 * np.cos(2 * np.pi * 2 * t) + 0.1 * np.sin(2 * np.pi * 0.5 * t), m)
    assert f[0] == pytest.approx(2.0) and a[0] == pytest.approx(0.3)
    assert f[1] == pytest.approx(0.5) and a[1] == pytest.approx(0.1)
    assert bb < 0.1
    noise = np.random.default_rng(0).standard_normal(100 * m)
    assert spectrum(noise, m)[2] > 0.9


def test_merge_ranges():
    out = merge_ranges([0.1, 0.2, 0.3, 0.4], ["chaotic", "chaotic", "period-1", "chaotic"], "c0")
    assert [r["label"] for r in out] == ["chaotic", "period-1", "chaotic"]
    assert out[0]["text"] == "chaotic for 0.1 <= c0 <= 0.2 (boundary in (0.2, 0.3))"
    assert out[1]["lower"] == [0.2, 0.3] and out[1]["upper"] == [0.3, 0.4]
    assert out[2]["text"].startswith("chaotic at c0 = 0.4")


def test_sweep_plan_validation():
    spec = parameter(oscillator(0.05, 0.2, 0.2), "omega")
    for bad in ({"mode": "sideways"}, {"runs": 0}, {"seed": -1}, {"spread": float("nan")}):
        with pytest.raises(ConfigError):
            SweepPlan(spec, (0.5,), **bad)
    with pytest.raises(ConfigError):
        SweepPlan(spec, ())
    with pytest.raises(ConfigError):
        RecordSettings(record=2)
