"""Time to the periodic steady state: IHBM from a cold start vs Newmark from rest (seed Fig. 3).

The seed (Sec. 4) reports, for its Fig. 3, "300 cycles and 78.84 s" for the Newmark method
to reach the steady state against 13.51 s for the IHBM, a ratio of 5.8. This script measures
the same comparison, side by side in one run, at *equal accuracy*:

* reference: the kink-restarted ``solve_ivp`` integrator (DOP853, rtol 1e-11) iterated to a
  Poincare fixed point (``steady_state(method="reference", tol=1e-11)``, started from a fine
  Newmark steady state so that it settles in a few periods); independent of both methods;
* accuracy: max over one period of ``|x - x_ref|`` divided by the peak-to-peak of ``x_ref``,
  per DOF, maximum over the DOFs; target ``--target`` (default 1e-6);
* IHBM: the smallest harmonic count on the ladder ``{15, 20, 30, 40, 50, 60, 80} x`` the mesh
  harmonic that meets the target; timed = one ``solve_periodic`` from the static equilibrium
  (the default cold start, including its excitation-homotopy fallback when Newton from the
  static state fails), Newton tolerance 1e-10;
* Newmark: the smallest steps per period on the ladder ``{1, 1.5, 2, 3, 4, 6, 8} x`` the
  default (800 per period of the fastest time scale) that meets the target with a Poincare
  tolerance of ``target / 100`` (two orders below the target, so the transient left when
  the criterion fires, about ``distance * c / (1 - c)``, is negligible; the measured error
  includes it); timed = one ``steady_state`` call from the static equilibrium at rest
  (compiled kernel, orbit recording off).

Both are timed after a warm-up (numba kernels compiled or loaded from the cache), with BLAS
pinned to one thread (threadpoolctl), median of ``--repeats`` (a single run when one call
takes longer than ``--slow`` seconds). Cases: the Table 1 pair at ``omega = w1/w0 = 0.3``
(``--omega``) without (f0 = 0: base = mesh, W = 6) and with torque fluctuation (f0 = 1:
base = rotation, W = 0.3, mesh at harmonic 20), each with the shaft damping ct1 = ct2 scaled
down from 500 to 100, 20 and 5 N m s/rad (the mesh damping is unchanged; it does not act on
the in-phase mode, so the slowest transient is set by ct). The second table repeats the
comparison at the CLI defaults (``geardyn compare``: 15 harmonics per mesh harmonic, the
default step, tol 1e-8), whose accuracy is about 3e-5.

Run: ``python benchmarks/bench_steady_state.py`` (about a minute). The f0 = 1 cases below
ct = 100 are left out unless ``--full``: there Newton from the static state fails, the cold
start falls back to the excitation homotopy (hundreds of continuation steps), and at the
harmonic counts equal accuracy needs (800) one solve takes tens of minutes.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import statistics
import sys
import time
import warnings

import numpy as np

import geardyn as g
from geardyn.analysis.timing import HB_LADDER, NM_LADDER, rel_err
from geardyn.analysis.timing import SEED_TIMING as SEED
from geardyn.analysis.timing import median_time as timed
from geardyn.harmonic.basis import HarmonicBasis
from geardyn.integrate import default_steps_per_period, simulate, steady_state

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from _common import emit_json, header, load_average, pinned_blas  # noqa: E402


class Case:
    def __init__(self, f0: float, ct: float, omega: float):
        self.f0, self.ct = f0, ct
        self.gs = g.GearPair(f0=f0, ct1=ct, ct2=ct).to_system()
        self.system = self.gs.system
        self.W = self.gs.base_frequency(omega)
        self.mesh = self.gs.mesh_harmonic
        self.nsp0 = default_steps_per_period(self.system, self.W)
        self._ref_orbits: dict[int, np.ndarray] = {}
        self.cold_times: dict[int, list[float]] = {}
        self.cold_solutions: dict = {}

    def reference(self) -> None:
        """The accurate steady state: reference integrator iterated from a fine Newmark one."""
        fine = steady_state(self.system, self.W, tol=1e-12, steps_per_period=8 * self.nsp0,
                            max_periods=50_000, record_orbit=False)
        grid = 2048 * self.mesh
        ref = steady_state(self.system, self.W, method="reference", tol=1e-11, x0=fine.x,
                           v0=fine.v, steps_per_period=grid, max_periods=2000)
        if not ref.converged:
            raise RuntimeError(f"reference did not settle (f0={self.f0}, ct={self.ct})")
        self.ref = ref
        self.ref_tau = ref.orbit.tau[:-1]
        self.ref_x = ref.orbit.x[:, :-1]
        self.ref_periods = ref.periods

    def ref_orbit(self, nsp: int) -> np.ndarray:
        """The reference orbit on the Newmark grid of ``nsp`` steps per period."""
        if nsp not in self._ref_orbits:
            r = simulate(self.system, self.W, 1, method="reference", x0=self.ref.x,
                         v0=self.ref.v, steps_per_period=nsp)
            self._ref_orbits[nsp] = r.x
        return self._ref_orbits[nsp]

    def hb_error(self, sol) -> float:
        return rel_err(sol.displacement(self.ref_tau), self.ref_x)

    def nm_error(self, ss) -> float:
        return rel_err(ss.orbit.x, self.ref_orbit(ss.steps_per_period))

    def hb_solve(self, N: int, initial=None):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return g.solve_periodic(self.system, self.W, HarmonicBasis(N), initial=initial,
                                    raise_on_failure=False)

    def hb_cold(self, N: int, repeats: int, slow: float):
        """Median time of a cold-start solve at ``N`` harmonics (reusing earlier timings)."""
        times = self.cold_times.setdefault(N, [])
        while not times or (len(times) < repeats and times[0] < slow):
            t = time.perf_counter()
            self.cold_solutions[N] = self.hb_solve(N)
            times.append(time.perf_counter() - t)
        return statistics.median(times), len(times), self.cold_solutions[N]

    def nm_steady(self, nsp: int, tol: float, orbit: bool):
        return steady_state(self.system, self.W, tol=tol, steps_per_period=nsp,
                            max_periods=50_000, record_orbit=orbit)


def choose_hb(case: Case, target: float, max_harmonics: int):
    """Smallest ladder harmonic count meeting ``target``: the first rung from a cold start
    (its time is kept: it is the CLI-default solve), the next ones warm-started from the
    previous rung (the search is not what is timed)."""
    last, prev = None, None
    for per in HB_LADDER:
        N = per * case.mesh
        if N > max_harmonics:
            break
        t = time.perf_counter()
        sol = case.hb_solve(N, initial=prev)
        if prev is None:
            case.cold_times.setdefault(N, []).append(time.perf_counter() - t)
            case.cold_solutions[N] = sol
        err = case.hb_error(sol) if sol.converged else math.inf
        last = (N, sol, err)
        if err <= target:
            return last
        prev = sol if sol.converged else None
    return last


def choose_nm(case: Case, target: float, tol: float):
    last = None
    for f in NM_LADDER:
        nsp = int(math.ceil(f * case.nsp0))
        ss = case.nm_steady(nsp, tol, orbit=True)
        err = case.nm_error(ss) if ss.converged else math.inf
        last = (nsp, ss, err)
        if err <= target:
            return last
    return last


def measure(case: Case, args) -> dict:
    """Both methods at equal accuracy and at the CLI defaults."""
    row: dict = {"f0": case.f0, "ct": case.ct, "W": case.W, "mesh": case.mesh}
    t = time.perf_counter()
    case.reference()
    row["ref_s"] = time.perf_counter() - t
    N, _, _ = choose_hb(case, args.target, args.max_harmonics)
    nsp, ss, nm_err = choose_nm(case, args.target, args.target / 100)
    row["hb_s"], row["hb_n"], sol = case.hb_cold(N, args.repeats, args.slow)
    hb_err = case.hb_error(sol) if sol.converged else math.inf  # of the timed cold solve
    row.update(hb_N=N, hb_err=hb_err, hb_it=sol.iterations,
               hb_msg=sol.meta.get("message", ""), nm_nsp=nsp, nm_err=nm_err,
               nm_periods=ss.periods, nm_contraction=ss.contraction)
    row["nm_s"], row["nm_n"], _ = timed(lambda: case.nm_steady(nsp, args.target / 100, False),
                                        args.repeats, args.slow)
    # a continuation step: the same solve started from the solution at a 1 % higher frequency
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        near = g.solve_periodic(case.system, 1.01 * case.W, HarmonicBasis(N), initial=sol,
                                raise_on_failure=False)
    row["warm_s"], _, warm = timed(lambda: case.hb_solve(N, initial=near), args.repeats,
                                   args.slow)
    row["warm_it"] = warm.iterations
    # the CLI defaults (geardyn compare)
    N0 = 15 * case.mesh
    row["d_hb_s"], _, sol0 = case.hb_cold(N0, args.repeats, args.slow)
    ss0 = case.nm_steady(case.nsp0, 1e-8, True)
    row.update(d_hb_N=N0, d_hb_err=case.hb_error(sol0) if sol0.converged else math.inf,
               d_nm_err=case.nm_error(ss0) if ss0.converged else math.inf,
               d_nm_periods=ss0.periods, d_nm_nsp=case.nsp0, d_hb_it=sol0.iterations)
    row["d_nm_s"], _, _ = timed(lambda: case.nm_steady(case.nsp0, 1e-8, False), args.repeats,
                                args.slow)
    return row


def fmt_time(s: float) -> str:
    return f"{s * 1e3:.3g} ms" if s < 1 else f"{s:.3g} s"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--omega", type=float, default=0.3, help="w1/w0 (default 0.3)")
    ap.add_argument("--target", type=float, default=1e-6,
                    help="accuracy relative to the peak-to-peak (default 1e-6)")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--slow", type=float, default=5.0,
                    help="time a call once if it takes longer than this [s]")
    ap.add_argument("--max-harmonics", type=int, default=1200)
    ap.add_argument("--full", action="store_true",
                    help="include f0 = 1 below ct = 100 (HB cold start via the homotopy: "
                    "tens of minutes)")
    ap.add_argument("--ct", type=float, nargs="*", default=[500.0, 100.0, 20.0, 5.0])
    ap.add_argument("--f0", type=float, nargs="*", default=[0.0, 1.0])
    ap.add_argument("--quick", action="store_true",
                    help="f0 = 0 at ct = 500 and 20 only, 3 repeats")
    ap.add_argument("--json", action="store_true", help="also print one JSON line")
    args = ap.parse_args()
    if args.quick:
        args.f0, args.ct, args.repeats = [0.0], [500.0, 20.0], 3
    print(header("bench_steady_state"))
    load_before = load_average()
    print(f"python {platform.python_version()} on {platform.machine()} "
          f"({platform.processor() or 'cpu'}), BLAS pinned to 1 thread, median of "
          f"{args.repeats}; omega = w1/w0 = {args.omega}, target {args.target:g} of "
          f"peak-to-peak\n")
    rows = []
    skipped: list[tuple[float, float]] = []
    with pinned_blas():
        warm = Case(0.0, 500.0, args.omega)  # compile / load every kernel once
        warm.hb_solve(5)
        warm.nm_steady(warm.nsp0, 1e-6, True)
        Case(1.0, 500.0, args.omega).nm_steady(2000, 1e-6, False)
        for f0 in args.f0:
            for ct in args.ct:
                if not args.full and f0 != 0.0 and ct < 100:
                    skipped.append((f0, ct))
                    continue
                case = Case(f0, ct, args.omega)
                t = time.perf_counter()
                row = measure(case, args)
                print(f"  measured f0={f0:g} ct={ct:g} in {time.perf_counter() - t:.1f} s",
                      flush=True)
                rows.append(row)

    print(f"\n### Equal accuracy (both within {args.target:g} of peak-to-peak of the "
          f"reference)\n")
    print("| f0 | ct [N m s/rad] | W | IHBM harmonics | Newton it. | IHBM error | IHBM time "
          "| Newmark steps/period | periods (mesh cycles) to settle | Newmark error "
          "| Newmark time | Newmark / IHBM | IHBM from a neighbour (it.) |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        ratio = r["nm_s"] / r["hb_s"]
        print(f"| {r['f0']:g} | {r['ct']:g} | {r['W']:g} | {r['hb_N']} | {r['hb_it']} "
              f"| {r['hb_err']:.2e} | {fmt_time(r['hb_s'])} | {r['nm_nsp']} "
              f"| {r['nm_periods']} ({r['nm_periods'] * r['mesh']}) | {r['nm_err']:.2e} "
              f"| {fmt_time(r['nm_s'])} | {ratio:.3g} "
              f"| {fmt_time(r['warm_s'])} ({r['warm_it']}) |")
    for f0, ct in skipped:
        print(f"| {f0:g} | {ct:g} | | | | | not run (--full) | | | | | | |")
    print("\n### At the CLI defaults (geardyn compare: 15 harmonics per mesh harmonic, "
          "default step, tol 1e-8)\n")
    print("| f0 | ct | IHBM harmonics | Newton it. | IHBM error | IHBM time | Newmark steps/period "
          "| periods to settle | Newmark error | Newmark time | Newmark / IHBM |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['f0']:g} | {r['ct']:g} | {r['d_hb_N']} | {r['d_hb_it']} "
              f"| {r['d_hb_err']:.2e} | {fmt_time(r['d_hb_s'])} | {r['d_nm_nsp']} "
              f"| {r['d_nm_periods']} | {r['d_nm_err']:.2e} | {fmt_time(r['d_nm_s'])} "
              f"| {r['d_nm_s'] / r['d_hb_s']:.3g} |")
    print(f"\nseed: IHBM {SEED['ihbm_s']} s, Newmark {SEED['newmark_s']} s for "
          f"{SEED['cycles']} cycles: Newmark / IHBM = {SEED['newmark_s'] / SEED['ihbm_s']:.2f}")
    print("\nWhat sets each cost:")
    for r in rows:
        per_step = r["nm_s"] / (r["nm_periods"] * r["nm_nsp"]) * 1e9
        print(f"- f0={r['f0']:g} ct={r['ct']:g}: Newmark = {r['nm_periods']} periods x "
              f"{r['nm_nsp']} steps x {per_step:.1f} ns/step (Poincare contraction "
              f"{r['nm_contraction']:.3g} per period); IHBM = {r['hb_it']} Newton "
              f"iterations x {r['hb_s'] / max(r['hb_it'], 1) * 1e3:.3g} ms at {r['hb_N']} "
              f"harmonics ({r['hb_msg']}); reference {fmt_time(r['ref_s'])}")
    if args.json:
        keys = ("f0", "ct", "W", "hb_N", "hb_it", "hb_err", "hb_s", "nm_nsp", "nm_periods",
                "nm_err", "nm_s", "warm_s", "warm_it", "d_hb_N", "d_hb_s", "d_hb_err",
                "d_nm_s", "d_nm_err", "d_nm_periods")
        emit_json({"bench": "steady_state", "quick": args.quick, "omega": args.omega,
                   "target": args.target, "repeats": args.repeats,
                   "load_before": load_before, "load_after": load_average(),
                   "rows": [{**{k: r[k] for k in keys}, "ratio": r["nm_s"] / r["hb_s"],
                             "ratio_defaults": r["d_nm_s"] / r["d_hb_s"]} for r in rows],
                   "skipped": [{"f0": f0, "ct": ct} for f0, ct in skipped]})


if __name__ == "__main__":
    main()
