"""How the harmonic-balance cost grows with harmonics and DOFs; AFT vs exact-segment forces.

Usage: ``python benchmarks/bench_scaling.py [--quick] [--repeats R] [--json]``

Everything through the public API (``geardyn.System``, ``geardyn.solve_periodic``,
``geardyn.HBOptions``), side by side in one run, BLAS pinned to one thread
(``_common.pinned_blas``: threadpoolctl, with SciPy's own OpenBLAS loaded first),
each time the median of ``--repeats`` solves after one warm-up solve (numba kernels compiled or
loaded from the cache). A *solve* is ``solve_periodic`` started from the converged
coefficients scaled by 1.01 (a nearby start, as a continuation step gives), so the Newton
iteration count stays about the same across a table and the time measures the cost of the
iterations.

System: a generic chain of ``n`` unit masses (:func:`chain`), each grounded by a spring 0.2,
neighbours coupled by a linear spring 1 or, on the backlash links, by a dead-zone element
(stiffness 1, half gap 0.5, ``q = x_i - x_{i+1}``); Rayleigh damping ``0.05 M + 0.05 K``; a mean
load 0.4 and a harmonic load 0.3 at DOF 1 at ``W = 0.3``. The response is impacting (the
elements separate), so the nonlinear force and its Jacobian carry the cost.

Tables:

* harmonics ``H`` = 5..400, 2-DOF chain, one element, exact segments: time per solve and per
  Newton iteration, and the local log-log slope (cost ~ ``H^slope``);
* DOFs ``n`` = 2..32 at ``H = 10``, one element (on the first link) or one on every link
  (``n - 1``): the same figures against ``n``;
* AFT vs exact at ``H = 20`` (2-DOF chain): solve time, time per Newton iteration (the
  iteration counts differ: a coarse AFT residual can meet the tolerance sooner) and the
  largest coefficient difference from the exact-segment solution (relative to the largest
  coefficient) vs AFT samples per period.

Prints Markdown tables; ``--json`` adds one line ``{"bench": "scaling", ...}`` (the figures
``benchmarks/run_all.py`` collects).
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import statistics
import sys
import time

import numpy as np

import geardyn as g

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from _common import emit_json, header, pinned_blas  # noqa: E402


def chain(n: int, elements: str = "one") -> g.System:
    """``n``-DOF chain, backlash on the first link (``one``) or on every link (``all``)."""
    K = np.diag(np.full(n, 0.2))
    backlash = []
    for i in range(n - 1):
        w = np.zeros(n)
        w[i], w[i + 1] = 1.0, -1.0
        if i == 0 or elements == "all":
            backlash.append(g.Backlash(coordinate=w, load=w, stiffness=1.0, half_gap=0.5))
        else:
            K = K + np.outer(w, w)
    K_all = K + sum(np.outer(e.load, e.coordinate) * e.stiffness for e in backlash)
    M = np.eye(n)
    C = 0.05 * M + 0.05 * K_all
    return g.System(mass=M, damping=C, stiffness=K, backlash=tuple(backlash),
                    forcing=(g.Forcing(0, cos=0.4, dof=1), g.Forcing(1, cos=0.3, dof=1)))


W = 0.3


def median_time(fn, repeats: int) -> float:
    fn()  # warm-up (compile or load kernels, caches)
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def nearby(system: g.System, H: int, options: g.HBOptions | None = None,
           repeats: int = 5, start: g.PeriodicSolution | None = None) -> dict:
    """Time of a solve from a nearby start; the converged solution."""
    sol = g.solve_periodic(system, W, H, options, initial=start)
    A = sol.coefficients.copy()
    A[:, 1:] *= 1.01
    last = {}

    def solve() -> None:
        last["sol"] = g.solve_periodic(system, W, H, options, initial=A)

    t = median_time(solve, repeats)
    s = last["sol"]
    return {"time_s": t, "iterations": int(s.iterations), "residual": float(s.residual),
            "regime": s.impact(0).regime, "solution": sol}


def slopes(xs: list[float], ts: list[float]) -> list[float | None]:
    out: list[float | None] = [None]
    for i in range(1, len(xs)):
        out.append(math.log(ts[i] / ts[i - 1]) / math.log(xs[i] / xs[i - 1]))
    return out


def run(quick: bool = False, repeats: int | None = None) -> dict:
    reps = repeats or (3 if quick else 7)
    H_list = [5, 10, 20, 50, 100] if quick else [5, 10, 20, 50, 100, 200, 400]
    n_list = [2, 4, 8, 16] if quick else [2, 4, 8, 16, 32]
    m_list = [64, 256, 1024] if quick else [64, 128, 256, 512, 1024, 2048, 4096]
    out: dict = {"bench": "scaling", "quick": quick, "repeats": reps,
                 "load_before": os.getloadavg()[0]}
    with pinned_blas():
        s2 = chain(2)
        rows = []
        prev = None
        for H in H_list:
            r = nearby(s2, H, repeats=reps if H <= 100 else max(1, reps // 2), start=prev)
            prev = r.pop("solution")
            rows.append({"H": H, **r, "per_iteration_s": r["time_s"] / max(1, r["iterations"])})
        for row, sl in zip(rows, slopes([r["H"] for r in rows],
                                        [r["per_iteration_s"] for r in rows]), strict=True):
            row["slope"] = sl
        out["harmonics"] = rows

        rows = []
        for elements in ("one", "all"):
            sub = []
            for n in n_list:
                r = nearby(chain(n, elements), 10, repeats=reps)
                r.pop("solution")
                sub.append({"n": n, "elements": elements,
                            "n_elements": 1 if elements == "one" else n - 1, **r,
                            "per_iteration_s": r["time_s"] / max(1, r["iterations"])})
            for row, sl in zip(sub, slopes([r["n"] for r in sub],
                                           [r["per_iteration_s"] for r in sub]), strict=True):
                row["slope"] = sl
            rows += sub
        out["dofs"] = rows

        H = 20
        ex = nearby(s2, H, repeats=reps)
        ref = ex.pop("solution").coefficients
        scale = float(np.max(np.abs(ref)))
        ex_it = ex["time_s"] / max(1, ex["iterations"])
        rows = [{"method": "exact", "samples": None, "time_s": ex["time_s"],
                 "iterations": ex["iterations"], "per_iteration_s": ex_it, "rel_error": 0.0,
                 "ratio_to_exact": 1.0, "ratio_per_iteration": 1.0}]
        for m in m_list:
            r = nearby(s2, H, g.HBOptions(method="aft", aft_samples=m), repeats=reps)
            sol = r.pop("solution")
            err = float(np.max(np.abs(sol.coefficients - ref)) / scale)
            it = r["time_s"] / max(1, r["iterations"])
            rows.append({"method": "aft", "samples": m, "time_s": r["time_s"],
                         "iterations": r["iterations"], "per_iteration_s": it,
                         "rel_error": err, "ratio_to_exact": r["time_s"] / ex["time_s"],
                         "ratio_per_iteration": it / ex_it})
        out["aft"] = rows
    out["load_after"] = os.getloadavg()[0]
    return out


def report(res: dict) -> None:
    print(header("bench_scaling"))
    print(f"python {platform.python_version()}, numpy {np.__version__}, BLAS 1 thread, "
          f"median of {res['repeats']}, load average {res['load_before']:.2f} before, "
          f"{res['load_after']:.2f} after\n")
    print("### HB cost vs harmonics (2-DOF chain, 1 element, exact segments, W = 0.3)\n")
    print("| H | unknowns | solve [ms] | Newton it. | per iteration [ms] | slope d log t / d log H "
          "| regime |")
    print("|---|---|---|---|---|---|---|")
    for r in res["harmonics"]:
        sl = "" if r["slope"] is None else f"{r['slope']:.2f}"
        print(f"| {r['H']} | {2 * (2 * r['H'] + 1)} | {r['time_s'] * 1e3:.2f} | "
              f"{r['iterations']} | {r['per_iteration_s'] * 1e3:.3f} | {sl} | {r['regime']} |")
    print("\n### HB cost vs DOFs (chain, H = 10, exact segments)\n")
    print("| n DOF | elements | unknowns | solve [ms] | Newton it. | per iteration [ms] | "
          "slope d log t / d log n |")
    print("|---|---|---|---|---|---|---|")
    for r in res["dofs"]:
        sl = "" if r["slope"] is None else f"{r['slope']:.2f}"
        print(f"| {r['n']} | {r['n_elements']} | {r['n'] * 21} | {r['time_s'] * 1e3:.2f} | "
              f"{r['iterations']} | {r['per_iteration_s'] * 1e3:.3f} | {sl} |")
    print("\n### AFT vs exact-segment force coefficients (2-DOF chain, H = 20)\n")
    print("| method | samples/period | solve [ms] | Newton it. | time / exact | per iteration "
          "/ exact | max coefficient error / max coefficient |")
    print("|---|---|---|---|---|---|---|")
    for r in res["aft"]:
        print(f"| {r['method']} | {r['samples'] or ''} | {r['time_s'] * 1e3:.2f} | "
              f"{r['iterations']} | {r['ratio_to_exact']:.2f} | "
              f"{r['ratio_per_iteration']:.2f} | {r['rel_error']:.1e} |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer sizes and repeats")
    ap.add_argument("--repeats", type=int, default=None)
    ap.add_argument("--json", action="store_true", help="also print one JSON line")
    args = ap.parse_args()
    res = run(args.quick, args.repeats)
    report(res)
    if args.json:
        emit_json(res)


if __name__ == "__main__":
    main()
