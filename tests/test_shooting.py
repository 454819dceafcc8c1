"""Shooting on the exact Poincare map (geardyn.shooting) against independent truth: the
reference integrator (solve_ivp restarted at every kink), harmonic balance converging with
its harmonics (HB orbits, multipliers, folds, period doublings, Neimark-Sacker and grazing
points, period-2 branches), dense sampling, and finite differences."""

from __future__ import annotations

import numpy as np
import pytest

import geardyn as g
from geardyn.continuation.frc import default_options, frequency_response, parameter_response, trace
from geardyn.continuation.shooting import period_doubled_branch, period_one_defect
from geardyn.continuation.switching import period_doubled_branch as hb_period_doubled_branch
from geardyn.errors import ConfigError, ConvergenceError, NumericalError
from geardyn.integrate import ReferenceOptions, simulate
from geardyn.shooting import (
    PeriodicOrbit,
    ShootingFrequencyProblem,
    ShootingOptions,
    ShootingParameterProblem,
    floquet_of,
    shoot,
)
from geardyn.stability.floquet import FloquetResult, floquet

TIGHT = ReferenceOptions(rtol=1e-13, atol=1e-13)


def oscillator() -> g.System:
    """1-DOF on a preloaded dead zone, lightly damped: coexisting orbits (test_stability)."""
    return g.System(mass=[[1.0]], damping=[[0.05]], stiffness=[[0.0]],
                    backlash=[g.Backlash(coordinate=[1.0], load=[1.0], stiffness=1.0,
                                         half_gap=1.0)],
                    forcing=[g.Forcing(0, cos=0.5, dof=1), g.Forcing(1, cos=0.3, dof=1)])


def hardening(zeta=0.05, f1=0.3) -> g.System:
    """x'' + 2 zeta x' + x + g(x) = f1 cos(W tau): two folds (test_continuation)."""
    return g.System(mass=[[1.0]], damping=[[2 * zeta]], stiffness=[[1.0]],
                    backlash=[g.Backlash(coordinate=[1.0], load=[1.0], stiffness=1.0,
                                         half_gap=1.0)],
                    forcing=[g.Forcing(1, cos=f1, dof=1)])


def preloaded(zeta=0.05, f1=0.2) -> g.System:
    """Preloaded contact that separates: period doublings (test_switching_and_sweeps)."""
    return g.System(mass=[[1.0]], damping=[[2 * zeta]], stiffness=[[0.0]],
                    backlash=[g.Backlash(coordinate=[1.0], load=[1.0], stiffness=1.0,
                                         half_gap=1.0)],
                    forcing=[g.Forcing(0, cos=0.2, dof=1), g.Forcing(1, cos=f1, dof=1)])


#: orbits of the oscillator (W, HB start a0, a1, b1), as in test_stability
ORBITS = {"stable_low": (0.6, (1.5, 0.5, 0.0)), "saddle": (0.6, (1.5, -1.0, 0.0)),
          "stable_high": (0.85, (1.5, 3.0, 0.0)), "flip": (0.56, (0.6, 2.07, 0.51))}


def hb_orbit(name: str, n_harmonics: int) -> g.PeriodicSolution:
    W, guess = ORBITS[name]
    init = np.zeros((1, 2 * n_harmonics + 1))
    init[0, :3] = guess
    return g.solve_periodic(oscillator(), W, n_harmonics, initial=init)


def hb_state(sol) -> np.ndarray:
    t = np.zeros(1)
    return np.concatenate([sol.displacement(t)[:, 0], sol.velocity(t)[:, 0]])


def match(a, b) -> float:
    """Largest distance between two multiplier sets matched by sorting."""
    a = np.sort_complex(np.asarray(a, dtype=complex))
    b = np.sort_complex(np.asarray(b, dtype=complex))
    return float(np.max(np.abs(a - b)))


# ---- single orbits ----------------------------------------------------------------------------
@pytest.fixture(scope="module")
def orbits():
    return {name: shoot(oscillator(), ORBITS[name][0], initial=hb_orbit(name, 40))
            for name in ORBITS}


@pytest.mark.parametrize("name", ["saddle", "stable_high", "flip"])
def test_harmonic_balance_converges_to_the_shooting_orbit(orbits, name):
    """The shooting orbit is the limit of HB: its state error falls steeply with the harmonics
    (measured from 40 to 160 harmonics: 1.9e-5 -> 5.9e-8 for the saddle, 3.7e-5 -> 6.0e-7 for
    stable_high, 4.9e-6 -> 2.7e-7 for flip) and so does the error of HB's exact monodromy
    along its orbit."""
    orbit = orbits[name]
    assert orbit.converged and orbit.residual <= 1e-11
    errs, merrs = [], []
    for n in (40, 160):
        hb = hb_orbit(name, n)
        errs.append(np.max(np.abs(hb_state(hb) - orbit.state)))
        merrs.append(match(floquet(hb).multipliers, orbit.multipliers))
    assert errs[1] < errs[0] / 10 and errs[1] < 1e-6
    assert merrs[1] < merrs[0] / 10 and merrs[1] < 1e-5 * max(1, orbit.floquet.max_modulus)


def test_coexisting_orbits_at_one_frequency(orbits):
    """At W = 0.6 the stable no-impact orbit and the impacting saddle coexist; shooting keeps
    each (stable or not), and each is a fixed point of the reference integrator's map."""
    low, saddle = orbits["stable_low"], orbits["saddle"]
    assert abs(low.amplitude() - saddle.amplitude()) > 0.5
    assert low.stable and not saddle.stable
    mu = saddle.multipliers
    assert mu[0].imag == 0 and mu[0].real > 1  # a saddle: real multiplier outside
    for orbit in (low, saddle):
        ref = simulate(orbit.system, orbit.omega, 1, method="reference", options=TIGHT,
                       x0=orbit.state[:1], v0=orbit.state[1:], record="poincare")
        assert np.max(np.abs(ref.poincare()[-1] - orbit.state)) < 1e-10


@pytest.mark.parametrize(("preset", "omega"), [("table1", 0.3), ("table1", 0.55),
                                               ("paper", 0.3), ("paper", 0.5)])
def test_gear_pair_orbit_from_the_static_state_is_the_reference_steady_state(preset, omega):
    """Table 1 as printed (torque fluctuation, mesh at the 20th harmonic) and the paper preset:
    shooting from the static state lands on the orbit the reference integrator reaches, to
    1e-10 of its peak-to-peak."""
    gs = g.preset(preset).to_system()
    W = gs.base_frequency(omega)
    orbit = shoot(gs.system, W)
    assert orbit.converged
    ref = simulate(gs.system, W, 1, method="reference", options=TIGHT, x0=orbit.state[:2],
                   v0=orbit.state[2:], record="all", steps_per_period=400)
    ptp = np.ptp(ref.x, axis=1)
    assert np.max(np.abs(ref.poincare()[-1] - orbit.state)[:2] / ptp) < 1e-10
    got = orbit.displacement(ref.tau)
    assert np.max(np.abs(got - ref.x).max(axis=1) / ptp) < 1e-10


def test_floquet_result_and_liouville(orbits):
    fl = orbits["flip"].floquet
    assert isinstance(fl, FloquetResult) and fl.method == "shooting"
    assert fl.liouville_error < 1e-10
    assert fl.leading_kind == "real-" and not fl.stable
    assert fl.max_modulus == pytest.approx(abs(orbits["flip"].multipliers[0]))


def test_extremes_are_exact(orbits):
    """Extremes of q and u against dense sampling: never exceeded, and approached as the
    sampling refines (an extreme between samples is short by ~f'' (dt/2)^2 / 2)."""
    for orbit in orbits.values():
        for which in ("q", "u"):
            lo, hi = orbit.extremes(0, which)
            tau = np.linspace(0, orbit.period, 20001)
            f = orbit.q(tau) if which == "q" else orbit.u(tau)
            assert f.max() <= hi + 1e-13 and f.min() >= lo - 1e-13
            assert hi - f.max() < 1e-6 and f.min() - lo < 1e-6


def test_mean_and_rms_are_exact(orbits):
    """Mean and RMS of q from the knots' Taylor polynomials, against the periodic trapezoidal
    rule on 2^18 exact samples (its error ~ n^-4, below 1e-13 here) and against harmonic
    balance at 160 harmonics (its own accuracy), on each orbit and on a gear pair with torque
    fluctuation (the mesh at the rotation's 20th harmonic, 80 switches a period)."""
    cases = [(o, hb_orbit(name, 160)) for name, o in orbits.items()]
    gs = g.preset("paper").replace(f0=1.0).to_system()
    cases.append((shoot(gs.system, gs.base_frequency(0.25)), None))
    for orbit, hb in cases:
        mean, rms = orbit.coordinate_moments(0)
        n = 1 << 18
        q = orbit.q(np.arange(n) * (orbit.period / n))
        scale = max(1.0, float(np.max(np.abs(q))))
        assert abs(mean - q.mean()) < 1e-13 * scale
        assert abs(rms - np.sqrt(np.mean((q - q.mean()) ** 2))) < 1e-13 * scale
        if hb is not None:
            c = hb.element_coordinate_coefficients(0)
            assert mean == pytest.approx(c[0], abs=1e-6)
            assert rms == pytest.approx(np.sqrt(0.5 * np.sum(c[1:] ** 2)), abs=1e-6)


def test_impact_regime_matches_harmonic_balance(orbits):
    for name, orbit in orbits.items():
        hb = hb_orbit(name, 160)
        a, b = orbit.impact(0), hb.impact(0)
        assert (a.regime, a.flank, a.switches) == (b.regime, b.flank, b.switches)
        assert a.contact_fraction == pytest.approx(b.contact_fraction, abs=1e-6)
        assert a.u_max == pytest.approx(b.u_max, abs=1e-6)


def test_fourier_coefficients_and_a_warm_harmonic_balance_start(orbits):
    """The FFT of exact samples: aliasing falls like n_samples^-4 (doubling the samples moves
    nothing beyond 1e-12), and the coefficients are those HB converges to; HB started from
    them converges at once."""
    orbit = orbits["stable_high"]
    c = orbit.fourier(60)
    c2 = orbit.fourier(60, n_samples=2 * 4096)
    assert np.max(np.abs(c - c2)) < 1e-12
    hb = hb_orbit("stable_high", 160)
    assert np.max(np.abs(c[:, :41] - hb.coefficients[:, :41])) < 1e-6
    warm = g.solve_periodic(orbit.system, orbit.omega, 60, initial=c)
    assert warm.converged and warm.iterations <= 3
    assert np.max(np.abs(warm.coefficients - c)) < 1e-5  # HB's own truncation error


def test_subharmonic_orbit_and_its_fourier_layout():
    """periods = 2: the orbit's coefficients are in the phase W tau / 2 (a subharmonic-2 basis);
    the period-1 orbit shot as period 2 has only even harmonics there."""
    s = hardening()
    o2 = shoot(s, 0.9, periods=2)
    assert o2.period == pytest.approx(2 * 2 * np.pi / 0.9)
    c = o2.fourier(20)
    odd = c[:, 1::4].tolist() + c[:, 2::4].tolist()  # harmonics 1, 3, 5, ... of W/2
    assert np.max(np.abs(odd)) < 1e-12
    o1 = shoot(s, 0.9)
    assert np.max(np.abs(c[:, 0] - o1.fourier(10)[:, 0])) < 1e-12
    assert np.allclose(o2.monodromy, o1.monodromy @ o1.monodromy, rtol=0, atol=1e-12)


# ---- failure as a value, bad input --------------------------------------------------------------
def test_failure_is_a_value_with_a_message():
    s = oscillator()
    bad = ShootingOptions(max_iterations=1, transient_periods=0)
    orbit = shoot(s, 0.6, initial=[5.0, -3.0], options=bad, raise_on_failure=False)
    assert not orbit.converged and orbit.residual > bad.tol
    assert "maximum number of iterations" in orbit.message and "initial=" in orbit.message
    with pytest.raises(ConvergenceError, match="shooting did not converge"):
        shoot(s, 0.6, initial=[5.0, -3.0], options=bad)


@pytest.mark.parametrize(("kw", "match"), [
    (dict(W=-1.0), "W"), (dict(periods=0), "periods"), (dict(initial=[1.0]), "initial"),
    (dict(initial="x"), "initial")])
def test_bad_input_names_the_parameter(kw, match):
    args = dict(W=0.6) | kw
    W = args.pop("W")
    with pytest.raises(ConfigError, match=match):
        shoot(oscillator(), W, **args)
    with pytest.raises(ConfigError, match="GearSystem"):
        shoot(g.preset("table1").to_system(), 0.3)
    with pytest.raises(ConfigError, match="tol"):
        ShootingOptions(tol=0.0)


# ---- continuation through the existing driver ---------------------------------------------------
@pytest.fixture(scope="module")
def hardening_branches():
    s = hardening()
    o = shoot(s, 0.5)
    prob = ShootingFrequencyProblem(s)
    sh = trace(prob, prob.unknowns(o), 0.5, 2.0, stability=floquet_of, n_dof=1,
               options=default_options(0.5, 2.0, tol=1e-10))
    hb = {n: frequency_response(s, 0.5, 2.0, n) for n in (15, 40)}
    return sh, hb


def test_shooting_continuation_traces_through_both_folds(hardening_branches):
    sh, _ = hardening_branches
    assert sh.stop_reason.startswith("reached lam = 2")
    folds = sh.folds()
    assert len(folds) == 2 and all(f.located for f in folds)
    for f in folds:  # a multiplier on +1 at a located fold: the exact monodromy says so
        assert np.min(np.abs(np.asarray(f.multipliers) - 1.0)) < 1e-6
    # stable up to the upper fold, unstable on the middle branch
    lam, stable = sh.lam, sh.stable()
    i_up = int(np.argmax(np.diff(lam) < 0))
    assert stable[: i_up - 1].all()
    lower, upper = sorted(f.lam for f in folds)
    middle = [i for i in range(i_up + 1, len(lam)) if lower + 1e-3 < lam[i] < upper - 1e-3
              and np.all(np.diff(lam[i_up:i + 1]) < 0)]
    assert middle and not stable[middle].any()


def test_folds_and_grazing_points_agree_with_converging_harmonic_balance(hardening_branches):
    """HB's folds approach the shooting folds as its harmonics grow (measured: 2e-8 at 15
    harmonics, 1.5e-10 at 40); grazing points (where u_max = b) agree to round-off."""
    sh, hb = hardening_branches
    kinds = sorted((s.kind, s.detail) for s in sh.special_points)
    assert kinds == sorted((s.kind, s.detail) for s in hb[40].special_points)
    f_sh = sorted(f.lam for f in sh.folds())
    err = {n: max(abs(a - b) for a, b in zip(f_sh, sorted(f.lam for f in br.folds()),
                                             strict=True)) for n, br in hb.items()}
    assert err[40] < err[15] / 10 and err[40] < 1e-9
    g_sh = sorted(s.lam for s in sh.special_points if s.kind == "grazing")
    g_hb = sorted(s.lam for s in hb[40].special_points if s.kind == "grazing")
    assert np.max(np.abs(np.subtract(g_sh, g_hb))) < 1e-9


def test_every_branch_point_is_a_periodic_orbit(hardening_branches):
    sh, _ = hardening_branches
    for p in sh.points[::25]:
        orbit = p.solution
        assert isinstance(orbit, PeriodicOrbit)
        z = orbit.propagator.trajectory(orbit.state, 1, monodromy=False).z_end
        assert np.max(np.abs(z - orbit.state)) <= 1e-9 * max(1.0, np.max(np.abs(z)))


@pytest.fixture(scope="module")
def pd_branches():
    s = preloaded()
    hb = {n: frequency_response(s, 0.45, 0.7, n) for n in (20, 60)}
    o = shoot(s, 0.45, initial=hb[20].points[0].solution)
    prob = ShootingFrequencyProblem(s)
    sh = trace(prob, prob.unknowns(o), 0.45, 0.7, stability=floquet_of, n_dof=1)
    return s, sh, hb


def test_period_doublings_agree_with_converging_harmonic_balance(pd_branches):
    """Measured: HB's period doublings are off by 2.6e-6 at 20 harmonics and 1.1e-7 at 60."""
    _, sh, hb = pd_branches
    pd_sh = sorted(s.lam for s in sh.special_points if s.kind == "period_doubling")
    assert len(pd_sh) == 2
    for s in sh.special_points:
        if s.kind == "period_doubling":
            assert s.located and np.min(np.abs(np.asarray(s.multipliers) + 1.0)) < 1e-6
    err = {}
    for n, br in hb.items():
        pd = sorted(s.lam for s in br.special_points if s.kind == "period_doubling")
        err[n] = max(abs(a - b) for a, b in zip(pd_sh, pd, strict=True))
    assert err[60] < err[20] / 5 and err[60] < 1e-6


def test_period_two_branch_from_a_period_doubling(pd_branches):
    """The period-2 branch born at the first doubling: genuine period-2 orbits (fixed points
    of P^2 under the reference integrator, not of P), ending at the second doubling; its
    folds agree with HB's period-2 branch (subharmonic basis, 40 harmonics) to HB's
    accuracy."""
    s, sh, _ = pd_branches
    pd = min((x for x in sh.special_points if x.kind == "period_doubling"),
             key=lambda x: x.lam)
    b2 = period_doubled_branch(pd.solution, default_options(0.45, 0.7))
    assert b2.stop_reason.startswith("rejoined the period-1 branch")
    pd_hi = max(x.lam for x in sh.special_points if x.kind == "period_doubling")
    assert abs(b2.points[-1].lam - pd_hi) < 1e-3
    mid = b2.points[len(b2.points) // 2].solution
    assert mid.periods == 2 and period_one_defect(mid) > 1e-2
    ref = simulate(s, mid.omega, 2, method="reference", options=TIGHT, x0=mid.state[:1],
                   v0=mid.state[1:], record="poincare")
    P = ref.poincare()
    assert np.max(np.abs(P[2] - mid.state)) < 1e-9
    assert np.max(np.abs(P[1] - mid.state)) > 1e-2
    hb1 = frequency_response(s, 0.45, 0.7, 40)
    hb_pd = min((x for x in hb1.special_points if x.kind == "period_doubling"),
                key=lambda x: x.lam)
    hb2 = hb_period_doubled_branch(hb_pd.solution, default_options(0.45, 0.7))
    f_sh = sorted(f.lam for f in b2.folds())
    f_hb = sorted(f.lam for f in hb2.folds())
    assert len(f_sh) == len(f_hb) == 2
    assert np.max(np.abs(np.subtract(f_sh, f_hb))) < 1e-8


def test_period_doubling_switch_needs_a_period_one_orbit(pd_branches):
    s = pd_branches[0]
    o2 = shoot(s, 0.5, periods=2)
    with pytest.raises(NumericalError, match="period-1"):
        period_doubled_branch(o2, default_options(0.45, 0.7))


def test_neimark_sacker_points_agree_with_converging_harmonic_balance():
    """A lightly damped asymmetric gear pair (Table 1 with f0 = 0, ct = 5 N m s/rad, c0 = 0.2,
    J2 = 0.1 kg m^2) loses stability through a complex pair; HB's points approach the
    shooting ones (measured: 1.4e-5 at 20 harmonics, 2e-6 at 40 in omega)."""
    gs = g.preset("table1").replace(f0=0.0, ct1=5.0, ct2=5.0, c0=0.2, J2=0.1).to_system()
    s = gs.system
    a, b = gs.base_frequency(0.12), gs.base_frequency(0.137)
    hb = {n: frequency_response(s, a, b, n) for n in (20, 40)}
    o = shoot(s, a, initial=hb[40].points[0].solution)
    prob = ShootingFrequencyProblem(s)
    sh = trace(prob, prob.unknowns(o), a, b, stability=floquet_of, n_dof=2)
    ns = sorted(x.lam for x in sh.special_points if x.kind == "neimark_sacker")
    assert len(ns) == 2
    for x in sh.special_points:
        if x.kind == "neimark_sacker":  # the leading multipliers: a complex pair on the circle
            mu = np.asarray(x.multipliers)
            assert x.located and abs(abs(mu[0]) - 1.0) < 1e-6 and abs(mu[0].imag) > 1e-3
            assert mu[1] == pytest.approx(np.conj(mu[0]))
    err = {}
    for n, br in hb.items():
        ns_hb = sorted(x.lam for x in br.special_points if x.kind == "neimark_sacker")
        err[n] = max(abs(u - v) for u, v in zip(ns, ns_hb, strict=True))
    assert err[40] < err[20] / 3


def test_parameter_continuation_matches_harmonic_balance():
    """Continuation in e0 at fixed W (paper preset, omega 0.3): the grazing point where
    contact begins agrees with HB's to round-off, and every branch point is an orbit."""
    pair = g.preset("paper")

    def build(e0):
        return pair.replace(e0=e0).to_system().system

    W = pair.to_system().base_frequency(0.3)
    hb = parameter_response(build, "e0", W, 0.1, 0.5, 40)
    o = shoot(build(0.1), W, initial=hb.points[0].solution)
    prob = ShootingParameterProblem(build, W, lam0=0.1)
    sh = trace(prob, prob.unknowns(o), 0.1, 0.5, stability=floquet_of, n_dof=2,
               parameter="e0", options=default_options(0.1, 0.5, tol=1e-10))
    assert sh.stop_reason.startswith("reached lam = 0.5")
    g_sh = [x.lam for x in sh.special_points if x.kind == "grazing"]
    g_hb = [x.lam for x in hb.special_points if x.kind == "grazing"]
    assert len(g_sh) == len(g_hb) == 1 and abs(g_sh[0] - g_hb[0]) < 1e-9
    for p in sh.points[::30]:
        again = shoot(build(p.lam), W, initial=p.solution)  # from corrector tol 1e-10 to 1e-11
        assert again.iterations <= 1 and abs(again.amplitude() - p.solution.amplitude()) < 1e-9


def test_frequency_derivative_of_the_problem_matches_finite_differences():
    s = hardening()
    prob = ShootingFrequencyProblem(s)
    A = prob.unknowns(shoot(s, 0.9))
    _, JA, JW = prob.evaluate(A, 0.9)
    h = 1e-6
    fd = (prob.evaluate(A, 0.9 + h)[0] - prob.evaluate(A, 0.9 - h)[0]) / (2 * h)
    assert np.max(np.abs(JW - fd)) < 1e-7 * max(1.0, np.max(np.abs(fd)))
    j = 1
    dA = np.zeros(2)
    dA[j] = 1e-6
    fd = (prob.evaluate(A + dA, 0.9)[0] - prob.evaluate(A - dA, 0.9)[0]) / 2e-6
    assert np.max(np.abs(JA[:, j] - fd)) < 1e-7


def test_gear_pair_folds_and_period_doubling_agree_with_converging_harmonic_balance():
    """The paper preset (hardening by contact, the seed's jump phenomenon): the two folds and
    the period doubling of the shooting continuation are the limit of HB's (measured in
    omega: the folds off by 2.6e-7 at 10 harmonics and 1.4e-9 / 7e-11 at 40, the period
    doubling by 3.6e-6 and 5.5e-8)."""
    gs = g.preset("paper").to_system()
    s = gs.system
    a, b = gs.base_frequency(0.2), gs.base_frequency(0.45)
    o = shoot(s, a)
    prob = ShootingFrequencyProblem(s)
    sh = trace(prob, prob.unknowns(o), a, b, stability=floquet_of, n_dof=2)
    assert sh.stop_reason.startswith("reached")

    def points(br):
        return {k: sorted(x.lam for x in br.special_points if x.kind == k)
                for k in ("fold", "period_doubling")}

    ref = points(sh)
    assert len(ref["fold"]) == 2 and len(ref["period_doubling"]) == 1
    err = {}
    for n in (10, 40):
        got = points(frequency_response(s, a, b, n))
        err[n] = max(abs(u - v) for k in ref for u, v in zip(ref[k], got[k], strict=True))
    assert err[40] < err[10] / 10 and err[40] < 1e-5 * b


def test_harmonic_balance_converges_to_the_exact_orbit_as_n_to_the_minus_3():
    """The orbit is C^2 with jumps in x''' at the contact changes (the dead zone is continuous
    with a kink): HB's waveform error against the exact orbit falls algebraically, as N^-3."""
    gs = g.preset("paper").to_system()
    W = gs.base_frequency(0.3)
    orbit = g.shoot(gs.system, W, options=g.ShootingOptions(tol=1e-13))
    tau = np.linspace(0.0, orbit.period, 2001)
    ref = orbit.displacement(tau)
    errs = []
    for N in (20, 40, 80):
        sol = g.solve_periodic(gs.system, W, N, initial=orbit)
        errs.append(float(np.max(np.abs(sol.displacement(tau) - ref)) / np.ptp(ref)))
    rates = -np.diff(np.log(errs)) / np.log(2.0)
    assert errs[-1] < 1e-6
    assert np.all((rates > 2.6) & (rates < 3.4)), (errs, rates)
