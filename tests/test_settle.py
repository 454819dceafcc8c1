"""A transient that has settled ends early (``RecordSettings.settle_tol``): the test on
synthetic Poincare sequences, the phase of the point that stands for the transient's end on a
map with a known period-3 attractor, and on backlash oscillators (not in the other tests'
parameter sets) against the full transient: the same window for a settled subharmonic, every
period and the same bits for a chaotic motion that never settles."""

from __future__ import annotations

import numpy as np
import pytest

import geardyn as g
from geardyn.analysis.classify import classify
from geardyn.analysis.poincare import (
    SETTLE_MAX_PERIOD,
    RecordSettings,
    record_attractor,
    record_attractor_exact,
    settle,
    settled_period,
)
from geardyn.errors import ConfigError
from geardyn.integrate.exact import ExactPropagator


def orbit(n: int, k: int) -> np.ndarray:
    """Point ``k`` of a period-``n`` cycle in the plane (distinct points, unit size)."""
    a = 2.0 * np.pi * (k % n) / n
    return np.array([np.cos(a) + 2.0, np.sin(a)])


def test_settled_period_finds_the_smallest_period_to_the_tolerance():
    rng = np.random.default_rng(1)
    for n in (1, 2, 3, 7, SETTLE_MAX_PERIOD):
        P = np.stack([orbit(n, k) for k in range(2 * n + 5)], axis=1)
        assert settled_period(P, 1e-12) == n
        noisy = P + 1e-15 * rng.standard_normal(P.shape)
        assert settled_period(noisy, 1e-12) == n
        # still converging: the last returns differ by 1e-9 of the size
        assert settled_period(P + 1e-9 * rng.standard_normal(P.shape), 1e-12) == 0
    # a period above the largest tested, a random sequence, too few points
    n = SETTLE_MAX_PERIOD + 1
    assert settled_period(np.stack([orbit(n, k) for k in range(3 * n)], axis=1), 1e-12) == 0
    assert settled_period(rng.standard_normal((4, 200)), 1e-12) == 0
    assert settled_period(np.ones((2, 3)), 1e-12) == 0
    assert settled_period(np.ones((2, 4)), 1e-12) == 1


@pytest.mark.parametrize("n_periods", [300, 301, 302, 57])
def test_settle_returns_the_point_of_the_transients_phase(n_periods):
    # z_(k+1) = o_(k+1) + c (z_k - o_k): attracted to the period-3 cycle o_k, the state after
    # N periods is o_N + c^N (z_0 - o_0)
    c = 0.02
    calls = []

    def step(z, k, start=[0]):  # noqa: B006 (the period count, carried between calls)
        pts = []
        for _ in range(k):
            j = start[0]
            z = orbit(3, j + 1) + c * (z - orbit(3, j))
            start[0] += 1
            pts.append(z)
        calls.append(k)
        return np.stack(pts, axis=1), z

    z0 = np.array([5.0, -3.0])
    z, ran, n = settle(step, z0, n_periods, 1e-12)
    assert n == 3 and ran < n_periods and sum(calls) == ran
    exact = orbit(3, n_periods) + c ** n_periods * (z0 - orbit(3, 0))
    assert np.max(np.abs(z - exact)) <= 1e-12 * 3.0
    # tol 0: every period, one call
    calls.clear()

    def step0(z, k, start=[0]):  # noqa: B006
        return step(z, k, start)

    z, ran, n = settle(step0, z0, n_periods, 0.0)
    assert (ran, n, calls) == (n_periods, 0, [n_periods])


def test_settle_tol_is_validated():
    with pytest.raises(ConfigError, match="settle_tol: must be a number in"):
        RecordSettings(settle_tol=1e-3)
    with pytest.raises(ConfigError, match="settle_tol"):
        RecordSettings(settle_tol=-1.0)
    assert RecordSettings(settle_tol=0).settle_tol == 0.0


def oscillator(zeta: float, f0: float, f1: float) -> g.System:
    return g.System(
        mass=[[1.0]], damping=[[2.0 * zeta]], stiffness=[[0.0]],
        backlash=[g.Backlash(coordinate=[1.0], load=[1.0], stiffness=1.0, half_gap=1.0)],
        forcing=[g.Forcing(0, cos=f0, dof=1), g.Forcing(1, cos=f1, dof=1)],
    )


@pytest.mark.parametrize("recorder", [record_attractor_exact, record_attractor])
def test_a_settled_subharmonic_records_the_window_of_the_full_transient(recorder):
    # zeta = 0.12, f0 = 0.25, f1 = 0.6, W = 1.25: a subharmonic attractor (its period-1 HB
    # orbit is unstable), settled long before 300 periods
    s = oscillator(0.12, 0.25, 0.6)
    full = recorder(s, 1.25, settings=RecordSettings(settle_tol=0.0))
    fast = recorder(s, 1.25, settings=RecordSettings())
    m_full, m_fast = classify(full), classify(fast)
    assert m_full.motion == m_fast.motion and m_full.period == m_fast.period >= 2
    assert fast.stats["settled_period"] == m_full.period
    assert fast.stats["transient_periods"] < 300 == full.stats["transient_periods"]
    assert fast.steps < full.steps
    # the same points in the same order (the phase of the cycle is kept)
    scale = np.max(np.abs(full.x_poincare))
    for a, b in ((fast.x_poincare, full.x_poincare), (fast.v_poincare, full.v_poincare)):
        assert np.max(np.abs(a - b)) <= 1e-9 * scale
    assert np.allclose(fast.u_max, full.u_max, rtol=0, atol=1e-9 * scale)
    if recorder is record_attractor:
        # Newmark: the window is integrated from the point of the same phase
        assert fast.lyapunov_per_period == pytest.approx(full.lyapunov_per_period, rel=1e-6)
    else:
        # exact: the window is the settled cycle and its exponent the leading Floquet
        # exponent of the cycle's exact monodromy: that of the orbit from another point of it
        # (the full window's end), and what the tangent's growth averaged over the full
        # window estimates (to the averaging error of 100 periods)
        assert fast.stats["window"] == "one settled cycle"
        n = fast.stats["settled_period"]
        prop = ExactPropagator(s, 1.25)
        z = np.concatenate([full.x_poincare[:, -1], full.v_poincare[:, -1]])
        mu = np.linalg.eigvals(prop.trajectory(z, n).monodromy)
        assert fast.lyapunov_per_period == pytest.approx(np.log(np.abs(mu).max()) / n,
                                                         rel=1e-9)
        assert fast.lyapunov_per_period == pytest.approx(full.lyapunov_per_period, rel=2e-2)
        # the grid steps of the transient's chunks and of one cycle, not of the window
        assert fast.steps == (fast.stats["transient_periods"] + n) * fast.steps_per_period


def test_a_chaotic_motion_never_settles_and_gives_the_same_bits():
    # zeta = 0.05, f0 = 0.2, f1 = 0.6, W = 1: chaotic (positive exponent)
    s = oscillator(0.05, 0.2, 0.6)
    full = record_attractor_exact(s, 1.0, settings=RecordSettings(settle_tol=0.0))
    fast = record_attractor_exact(s, 1.0, settings=RecordSettings())
    assert classify(full).motion == "chaotic"
    assert fast.stats["settled_period"] == 0 and fast.stats["transient_periods"] == 300
    # the chunks carry the contact state: the pieces are the one run of the full transient
    assert np.array_equal(fast.x_poincare, full.x_poincare)
    assert np.array_equal(fast.v_poincare, full.v_poincare)


def test_the_tangent_sees_the_mesh_exponent_of_two_identical_gears():
    # the seed pair (two identical gears) at c0 = 3, omega = 0.3: the leading Floquet
    # multiplier is the relative (mesh) motion's, real, above the in-phase motion's complex
    # pair; the in-phase motion does not feel the mesh, so a tangent started along (1, ..., 1)
    # stays in it and reports the in-phase exponent
    from dataclasses import replace

    from geardyn.integrate.tangent import start_direction

    gs = replace(g.GearPair(), c0=3.0).to_system()
    W = gs.base_frequency(0.3)
    window = record_attractor_exact(gs.system, W, settings=RecordSettings(settled_cycle=False))
    newmark = record_attractor(gs.system, W)
    cycle = record_attractor_exact(gs.system, W)
    z = np.concatenate([window.x_poincare[:, -1], window.v_poincare[:, -1]])
    prop = ExactPropagator(gs.system, W)
    mu = np.linalg.eigvals(prop.trajectory(z, 1).monodromy)
    logs = np.sort(np.log(np.abs(mu)))[::-1]
    assert abs(mu[np.argmax(np.abs(mu))].imag) == 0.0 and logs[0] - logs[1] > 0.1
    assert cycle.lyapunov_per_period == pytest.approx(logs[0], rel=1e-9)
    assert window.lyapunov_per_period == pytest.approx(logs[0], rel=1e-5)
    assert newmark.lyapunov_per_period == pytest.approx(logs[0], rel=1e-3)
    # and the in-phase exponent, which (1, ..., 1) reports, is below it
    inphase, _, _ = prop.lyapunov(z, 100, n_warm=10, direction=np.ones(4) / 2.0)
    assert inphase * prop.period < logs[0] - 0.1
    d = start_direction(2)
    assert abs(d[0] - d[1]) > 0.1 and abs(d[2] - d[3]) > 0.1 and abs(d @ d - 1.0) < 1e-15


def test_a_sweep_reports_the_periods_it_integrated():
    from geardyn.studies.diagram import bifurcation

    s = oscillator(0.12, 0.25, 0.6)
    fast = bifurcation(s, "omega", [1.2, 1.25, 1.3])
    full = bifurcation(s, "omega", [1.2, 1.25, 1.3], settings=RecordSettings(settle_tol=0.0))
    done, nominal = fast.periods_integrated()
    assert nominal == 3 * 400 and done < nominal
    assert full.periods_integrated() == (nominal, nominal)
    assert f"; {done} of {nominal} base periods integrated" in fast.report()[0]
    assert "base periods integrated" not in full.report()[0]
    assert [p.motion.label for p in fast.points] == [p.motion.label for p in full.points]


@pytest.mark.parametrize("recorder", [record_attractor_exact, record_attractor])
def test_a_blow_up_in_a_later_chunk_reports_its_time_from_the_start(recorder):
    # negative damping: the motion grows until the integrator stops it, in the third chunk
    # of the transient (periods 16 to 32); the time is that of the one-piece run
    from geardyn.errors import IntegrationError

    s = g.System(mass=[[1.0]], damping=[[-0.2]], stiffness=[[1.0]],
                 backlash=[g.Backlash(coordinate=[1.0], load=[1.0], stiffness=1.0,
                                      half_gap=1.0)],
                 forcing=[g.Forcing(1, cos=0.2, dof=1)])
    times = []
    for tol in (1e-12, 0.0):
        with pytest.raises(IntegrationError) as err:
            recorder(s, 0.7, settings=RecordSettings(settle_tol=tol))
        times.append(err.value.time)
    assert times[0] == times[1] > 16 * 2 * np.pi / 0.7
