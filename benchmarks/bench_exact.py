"""The exact event-driven integrator and shooting against Newmark and harmonic balance, side by
side in one run, on seed Table 1 as printed (``geardyn.preset("table1")``: torque fluctuation
f0 = 1, the base frequency is the rotation and the mesh its 20th harmonic; ``omega = 0.3``).

1. **Steady state.** Reference: the kink-restarted ``solve_ivp`` integrator (DOP853,
   rtol = atol = 1e-13) iterated to a Poincare fixed point from a fine Newmark steady state
   (independent of the exact integrator). Error: the largest ``|x - x_ref|`` over one period
   over the peak-to-peak of ``x_ref`` (worst DOF), on a grid of 2048 points per mesh cycle.
   Shooting: :func:`geardyn.shooting.shoot` from the static state (default options: one
   transient period, Newton on the exact map), the whole call timed (propagator set-up,
   transient, Newton, the orbit object). HB and Newmark at 1e-6: the project's equal-accuracy
   measurement (:func:`geardyn.analysis.timing.steady_state_timing`: the smallest harmonic
   count / step count on its ladders that meets the target; HB cold from the static state,
   Newmark from rest until the Poincare map settles). Newmark is also run at 8, 16 and 32
   times its default step count to show where its error goes (second order: 1e-10 is out of
   reach at any practical step).
2. **Curve.** omega 0.1..0.6 with Floquet stability at every point: shooting continuation
   (:class:`~geardyn.shooting.ShootingFrequencyProblem` through the unchanged driver
   :func:`geardyn.continuation.frc.trace`) against harmonic balance at the CLI's 300
   harmonics (``frequency_response``); points, seconds, and the largest amplitude difference
   between the curves (HB interpolated at the shooting points).
3. **Per base period.** Exact integrator: time per period and contact events per second; the
   error is round-off at any requested accuracy. Newmark: steps per period for 1e-6 (from 1.)
   and its time per period; for 1e-10, the step count its measured second-order error law
   needs, and the time that would take at its measured ns/step (extrapolated, labelled so).
4. **Throughput for bifurcation diagrams**: base periods per second with and without the
   tangent (largest Lyapunov exponent) propagation, exact (:meth:`ExactPropagator.lyapunov`)
   against Newmark (:func:`geardyn.integrate.tangent.run_tangent`, default steps).
5. **Recording an attractor** (the bifurcation diagrams' and regime charts' unit of work):
   :func:`~geardyn.analysis.poincare.record_attractor_exact` against the Newmark
   :func:`~geardyn.analysis.poincare.record_attractor` on the same default
   :class:`~geardyn.analysis.poincare.RecordSettings` (300 transient + 100 recorded base
   periods, Lyapunov tangent on), from the static state; base periods per second and their
   ratio. ``--recording``: this section only (no reference orbit needed).
6. **Per continuation point** (what a shooting curve pays besides its runs): a propagator's
   set-up (a frequency continuation builds one at every corrector step) and the mean and RMS
   of ``q`` that every row of a curve's table carries: exact from the knots' Taylor
   polynomials (:meth:`~geardyn.shooting.PeriodicOrbit.coordinate_moments`) against the
   periodic trapezoidal rule on 4096 exact samples (how they were computed before; error
   ~n^-4), on the same orbit, with the difference of the two.

Times are wall clock after a warm-up (compiled kernels loaded or compiled), BLAS pinned to one
thread, median of ``--repeats``; the load average is printed with every table (other
processes on the two cores slow every figure). Run: ``python benchmarks/bench_exact.py``
(``--quick``: fewer repeats, no 300-harmonic HB curve; ``--json``: the JSON line for
``run_all.py``).
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import sys
import time
import warnings

import numpy as np

import geardyn as g
from geardyn.analysis.poincare import RecordSettings, record_attractor, record_attractor_exact
from geardyn.analysis.timing import rel_err, steady_state_timing
from geardyn.continuation.frc import default_options, frequency_response, trace
from geardyn.harmonic.basis import HarmonicBasis
from geardyn.integrate import (
    NewmarkOptions,
    ReferenceOptions,
    default_steps_per_period,
    simulate,
    steady_state,
)
from geardyn.integrate.exact import ExactPropagator
from geardyn.integrate.newmark import prepare
from geardyn.integrate.tangent import run_tangent
from geardyn.shooting import ShootingFrequencyProblem, floquet_of, shoot

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from _common import emit_json, header, load_average, pinned_blas  # noqa: E402

OMEGA = 0.3
TIGHT = ReferenceOptions(rtol=1e-13, atol=1e-13)


def timed(fn, repeats: int):
    ts, out = [], None
    for _ in range(repeats):
        t = time.perf_counter()
        out = fn()
        ts.append(time.perf_counter() - t)
    return statistics.median(ts), min(ts), out


def fmt(t: float) -> str:
    return f"{t * 1e3:.3g} ms" if t < 1 else f"{t:.3g} s"


def reference_orbit(system, W, mesh):
    nsp0 = default_steps_per_period(system, W)
    fine = steady_state(system, W, tol=1e-12, steps_per_period=8 * nsp0, max_periods=50_000,
                        record_orbit=False)
    grid = 2048 * mesh
    ref = steady_state(system, W, method="reference", tol=1e-12, x0=fine.x, v0=fine.v,
                       steps_per_period=grid, max_periods=200, options=TIGHT)
    assert ref.converged, "reference did not settle"
    return ref


def steady_state_section(gs, repeats: int, out: dict) -> dict:
    system, W, mesh = gs.system, gs.base_frequency(OMEGA), gs.mesh_harmonic
    t0 = time.perf_counter()
    ref = reference_orbit(system, W, mesh)
    tau, x_ref = ref.orbit.tau[:-1], ref.orbit.x[:, :-1]
    print(f"  reference: {ref.periods} periods, {time.perf_counter() - t0:.1f} s")
    shoot(system, W)  # warm-up (kernels)
    t_med, t_min, orbit = timed(lambda: shoot(system, W), repeats * 6)
    err_exact = rel_err(orbit.sample(tau)[: system.n_dof], x_ref)
    print(f"  shooting: {fmt(t_med)} (min {fmt(t_min)}), error {err_exact:.2e}")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        t0 = time.perf_counter()
        eq = steady_state_timing(system, W, mesh_harmonic=mesh, target=1e-6, repeats=repeats)
    print(f"  HB/Newmark at 1e-6: {time.perf_counter() - t0:.1f} s")
    nsp0 = default_steps_per_period(system, W)
    nm_rows = []
    for f in (1, 8, 16, 32):
        nsp = f * nsp0
        tn, _, ss = timed(lambda nsp=nsp: steady_state(
            system, W, tol=1e-12, steps_per_period=nsp, max_periods=2000, record_orbit=True),
            1)
        r = simulate(system, W, 1, method="reference", x0=ref.x, v0=ref.v,
                     steps_per_period=nsp, options=TIGHT)
        nm_rows.append((nsp, rel_err(ss.orbit.x, r.x), tn, ss.periods))
        print(f"  Newmark {nsp} steps/period: error {nm_rows[-1][1]:.2e}, {fmt(tn)}")
    out.update(steady_exact_s=t_med, steady_exact_error=err_exact,
               steady_hb_s=eq.hb_seconds, steady_hb_harmonics=eq.hb_harmonics,
               steady_hb_error=eq.hb_error, steady_newmark_s=eq.newmark_seconds,
               steady_newmark_error=eq.newmark_error,
               steady_newmark_steps=eq.newmark_steps_per_period)
    print(f"\n### 1. Steady state, Table 1 as printed, omega = {OMEGA} (W = {W:g}), load "
          f"{load_average():.2f}\n")
    print("| method | setting | error (of peak-to-peak) | time | time / exact |")
    print("|---|---|---|---|---|")
    print(f"| exact shooting from the static state | {len(orbit.events)} events/period, "
          f"{orbit.iterations} Newton it., transient {orbit.meta['transient_periods']} period | "
          f"{err_exact:.1e} | {fmt(t_med)} | 1 |")
    print(f"| HB cold start (equal accuracy 1e-6) | {eq.hb_harmonics} harmonics | "
          f"{eq.hb_error:.1e} | {fmt(eq.hb_seconds)} | {eq.hb_seconds / t_med:.0f} |")
    print(f"| Newmark from rest (equal accuracy 1e-6) | {eq.newmark_steps_per_period} "
          f"steps/period, {eq.newmark_periods} periods | {eq.newmark_error:.1e} | "
          f"{fmt(eq.newmark_seconds)} | {eq.newmark_seconds / t_med:.0f} |")
    for nsp, err, tn, per in nm_rows:
        print(f"| Newmark, tol 1e-12 | {nsp} steps/period, {per} periods | {err:.1e} | "
              f"{fmt(tn)} | {tn / t_med:.0f} |")
    return {"ref": ref, "nm_rows": nm_rows, "eq": eq, "orbit": orbit}


def curve_section(gs, repeats: int, quick: bool, out: dict) -> None:
    system = gs.system
    W0, W1 = gs.base_frequency(0.1), gs.base_frequency(0.6)
    opts = default_options(W0, W1, tol=1e-10)

    def run_shooting():
        o = shoot(system, W0)
        prob = ShootingFrequencyProblem(system)
        return trace(prob, prob.unknowns(o), W0, W1, stability=floquet_of, n_dof=2,
                     options=opts)

    run_shooting()  # warm-up
    t_med, t_min, br = timed(run_shooting, repeats)
    out.update(curve_exact_s=t_med, curve_exact_points=len(br.points))
    print(f"\n### 2. Curve, omega 0.1..0.6 with Floquet stability, load {load_average():.2f}\n")
    print("| method | points | special points | unstable points | time | per point | "
          "time / shooting |")
    print("|---|---|---|---|---|---|---|")
    print(f"| shooting continuation | {len(br.points)} | {len(br.special_points)} | "
          f"{int(np.sum(~br.stable()))} | {fmt(t_med)} (min {fmt(t_min)}) | "
          f"{fmt(t_med / len(br.points))} | 1 |")
    if quick:
        print("\n(--quick: the 300-harmonic HB curve is not run)")
        return
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        t0 = time.perf_counter()
        hb = frequency_response(system, W0, W1, HarmonicBasis(300))
        t_hb = time.perf_counter() - t0
    out.update(curve_hb_s=t_hb, curve_hb_points=len(hb.points))
    amp_hb = np.interp(br.lam, hb.lam, hb.amplitude())
    diff = float(np.max(np.abs(br.amplitude() - amp_hb)) / np.max(hb.amplitude()))
    print(f"| HB, 300 harmonics | {len(hb.points)} | {len(hb.special_points)} | "
          f"{int(np.sum(~hb.stable()))} | {fmt(t_hb)} | {fmt(t_hb / len(hb.points))} | "
          f"{t_hb / t_med:.1f} |")
    print(f"\nlargest amplitude difference between the curves (HB interpolated at the "
          f"shooting points, over the peak amplitude): {diff:.1e}")
    out["curve_amplitude_difference"] = diff


def per_period_section(gs, steady: dict, repeats: int, out: dict) -> None:
    system, W = gs.system, gs.base_frequency(OMEGA)
    ref = steady["ref"]
    z = np.concatenate([ref.x, ref.v])
    prop = ExactPropagator(system, W)
    n_per = 50
    prop.trajectory(z, 2, monodromy=False, events=False)
    t_med, t_min, tr = timed(lambda: prop.trajectory(z, n_per, monodromy=False,
                                                     events=False), repeats)
    per_exact = t_med / n_per
    ev = tr.stats["events"] / n_per
    out.update(period_exact_s=per_exact, events_per_period=ev,
               events_per_s=ev / per_exact)
    eq = steady["eq"]
    nsp6 = eq.newmark_steps_per_period
    opts = NewmarkOptions(steps_per_period=nsp6)
    simulate(system, W, 2, x0=ref.x, v0=ref.v, record="poincare", options=opts)
    tn, _, _ = timed(lambda: simulate(system, W, n_per // 5, x0=ref.x, v0=ref.v,
                                      record="poincare", options=opts), repeats)
    per_nm6 = tn / (n_per // 5)
    ns_step = per_nm6 / nsp6 * 1e9
    # error law of the second-order scheme, from the steps ladder of section 1
    rows = steady["nm_rows"]
    (n1, e1, _, _), (n2, e2, _, _) = rows[1], rows[-1]
    order = math.log(e1 / e2) / math.log(n2 / n1)
    n10 = n2 * (e2 / 1e-10) ** (1.0 / order)
    per_nm10 = n10 * ns_step * 1e-9
    out.update(period_newmark_1e6_s=per_nm6, newmark_ns_per_step=ns_step,
               newmark_steps_1e10=n10, period_newmark_1e10_s=per_nm10)
    print(f"\n### 3. Per base period, load {load_average():.2f}\n")
    print("| method | accuracy | steps per period | events per period | time per period | "
          "events per second | Newmark / exact |")
    print("|---|---|---|---|---|---|---|")
    print(f"| exact | round-off (measured {out['steady_exact_error']:.0e}) | "
          f"{prop.steps_per_period} grid | {ev:.0f} | {fmt(per_exact)} | "
          f"{ev / per_exact:.3g} | 1 |")
    print(f"| Newmark | 1e-6 ({eq.newmark_error:.1e}) | {nsp6} | - | {fmt(per_nm6)} | - | "
          f"{per_nm6 / per_exact:.1f} |")
    print(f"| Newmark (extrapolated) | 1e-10 | {n10:.3g} (error ~ N^-{order:.2f}, from "
          f"{n1} and {n2}) | - | {fmt(per_nm10)} at {ns_step:.0f} ns/step | - | "
          f"{per_nm10 / per_exact:.0f} |")


def throughput_section(gs, steady: dict, repeats: int, out: dict) -> None:
    system, W = gs.system, gs.base_frequency(OMEGA)
    ref = steady["ref"]
    z = np.concatenate([ref.x, ref.v])
    n_per = 50
    prop = ExactPropagator(system, W)
    prop.lyapunov(z, 2)
    t_plain, _, _ = timed(lambda: prop.trajectory(z, n_per, monodromy=False, events=False),
                          repeats)
    t_tan, _, (lyap_exact, _, _) = timed(lambda: prop.lyapunov(z, n_per), repeats)
    nopts = NewmarkOptions()
    pr = prepare(system, W, nopts)
    n_nm = 10
    run_tangent(system, W, 2, ref.x, ref.v, samples_per_period=1, prepared=pr)
    t_nm, _, _ = timed(lambda: run_tangent(system, W, n_nm, ref.x, ref.v, samples_per_period=1,
                                           tangent=False, prepared=pr), repeats)
    t_nm_tan, _, run = timed(lambda: run_tangent(system, W, n_nm, ref.x, ref.v,
                                                 samples_per_period=1, tangent=True,
                                                 prepared=pr), repeats)
    rate = {"exact": n_per / t_plain, "exact_tangent": n_per / t_tan,
            "newmark": n_nm / t_nm, "newmark_tangent": n_nm / t_nm_tan}
    out.update({f"periods_per_s_{k}": v for k, v in rate.items()})
    out["newmark_steps_per_s"] = n_nm * pr.nsp / t_nm
    print(f"\n### 4. Throughput for bifurcation diagrams (Table 1, omega = {OMEGA}), load "
          f"{load_average():.2f}\n")
    print("| integrator | steps per period | base periods / s (no tangent) | "
          "base periods / s (with Lyapunov tangent) | Lyapunov exponent |")
    print("|---|---|---|---|---|")
    print(f"| exact | {prop.steps_per_period} grid + events | {rate['exact']:.4g} | "
          f"{rate['exact_tangent']:.4g} | {lyap_exact:.6g} |")
    print(f"| Newmark | {pr.nsp} ({n_nm * pr.nsp / t_nm / 1e6:.1f} M steps/s) | "
          f"{rate['newmark']:.4g} | {rate['newmark_tangent']:.4g} | {run.lyapunov:.6g} |")
    print(f"| ratio exact / Newmark | | {rate['exact'] / rate['newmark']:.1f} | "
          f"{rate['exact_tangent'] / rate['newmark_tangent']:.1f} | |")

def recording_section(gs, repeats: int, out: dict) -> None:
    system, W = gs.system, gs.base_frequency(OMEGA)
    # every period integrated (settle_tol = 0): the integrators' throughput; then the
    # defaults, where a settled transient ends early and a settled exact window is one cycle
    st = RecordSettings(settle_tol=0.0)
    default = RecordSettings()
    warm = RecordSettings(transient=2, record=4)
    rate, recs, t_def, rec_def = {}, {}, {}, {}
    for name, fn in (("exact", record_attractor_exact), ("newmark", record_attractor)):
        fn(system, W, settings=warm)
        t, _, recs[name] = timed(lambda fn=fn: fn(system, W, settings=st), repeats)
        rate[name] = (st.transient + st.record) / t
        t_def[name], _, rec_def[name] = timed(lambda fn=fn: fn(system, W, settings=default),
                                              repeats)
    out.update({f"record_periods_per_s_{k}": v for k, v in rate.items()})
    out.update({f"record_default_s_{k}": v for k, v in t_def.items()})
    print(f"\n### 5. Recording an attractor (Table 1, omega = {OMEGA}, {st.transient} + "
          f"{st.record} base periods, Lyapunov on), load {load_average():.2f}\n")
    print("| recorder | steps per period | base periods / s (every period) | Lyapunov exponent "
          "| time, defaults | periods integrated, defaults | Lyapunov exponent, defaults |")
    print("|---|---|---|---|---|---|---|")
    for name in rate:
        r, d = recs[name], rec_def[name]
        print(f"| {name} | {r.steps_per_period} | {rate[name]:.4g} | {r.lyapunov:.6g} | "
              f"{fmt(t_def[name])} | {d.steps / d.steps_per_period:.0f} | {d.lyapunov:.6g} |")
    print(f"| ratio exact / Newmark | | {rate['exact'] / rate['newmark']:.2f} | | "
          f"{t_def['newmark'] / t_def['exact']:.2f} | | |")


def per_point_section(gs, repeats: int, out: dict) -> None:
    system = gs.system
    W = gs.base_frequency(0.3)
    ExactPropagator(system, W)  # the system's static part, once
    n = 2000
    Ws = W * (1.0 + 1e-9 * np.arange(repeats * n))
    it = iter(Ws)

    def setups():
        for _ in range(n):
            ExactPropagator(system, float(next(it)))

    t_setup, _, _ = timed(setups, repeats)
    orb = shoot(system, W)
    row, _ = orb._rows(0, "q")
    orb.extremes(0)  # the knots and their states, as a curve's row has them

    def exact():
        for _ in range(20):
            orb._memo.pop(("moments", 0), None)
            m = orb.coordinate_moments(0)
        return m

    def sampled():
        for _ in range(20):
            tau = np.arange(4096) * (orb.period / 4096)
            q = row[: system.n_dof] @ orb.sample(tau)[: system.n_dof]
            m = (float(q.mean()), float(np.sqrt(np.mean((q - q.mean()) ** 2))))
        return m

    t_ex, _, m_ex = timed(exact, repeats)
    t_sa, _, m_sa = timed(sampled, repeats)
    out.update(setup_us=t_setup / n * 1e6, moments_exact_us=t_ex / 20 * 1e6,
               moments_sampled_us=t_sa / 20 * 1e6)
    print(f"\n### 6. Per continuation point, load {load_average():.2f}\n")
    print("| piece | time | note |")
    print("|---|---|---|")
    print(f"| propagator set-up (one per corrector step) | {t_setup / n * 1e6:.1f} us | "
          f"{ExactPropagator(system, W).steps_per_period} grid steps per period |")
    print(f"| mean and RMS of q, exact (knot polynomials) | {t_ex / 20 * 1e6:.0f} us | "
          f"{orb.knots.tau.size} knots, Taylor degree {orb.propagator.taylor_degree} |")
    print(f"| mean and RMS of q, 4096 exact samples (before) | {t_sa / 20 * 1e6:.0f} us | "
          f"differences {abs(m_ex[0] - m_sa[0]):.1e} (mean), {abs(m_ex[1] - m_sa[1]):.1e} "
          f"(RMS) |")
    print(f"| ratio samples / exact | {t_sa / t_ex:.1f} | |")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--recording", action="store_true", help="section 5 only")
    args = ap.parse_args(argv)
    repeats = 3 if args.quick else args.repeats
    print(header("bench_exact"))
    gs = g.preset("table1").to_system()
    out: dict = {"bench": "exact", "load_start": load_average()}
    with pinned_blas():
        if args.recording:
            recording_section(gs, repeats, out)
            if args.json:
                emit_json(out)
            return 0
        steady = steady_state_section(gs, repeats, out)
        curve_section(gs, repeats, args.quick, out)
        per_period_section(gs, steady, repeats, out)
        throughput_section(gs, steady, repeats, out)
        recording_section(gs, repeats, out)
        per_point_section(gs, repeats, out)
    out["load_end"] = load_average()
    print(f"\nload average at the end: {out['load_end']:.2f}")
    if args.json:
        emit_json(out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
