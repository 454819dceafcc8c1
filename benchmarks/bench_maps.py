"""Two-parameter maps: the cost of a fold curve across a decade of its parameter, and of a
regime chart, with how the chart grows with the grid and with the workers.

Usage: ``python benchmarks/bench_maps.py [--grids 5,10,20] [--full] [--repeats R] [--quick]
[--json]``

Fold curves (medians of ``--repeats`` runs, kernels compiled first; each the whole
two-parameter continuation from a located fold of a frequency branch, both ways over the
range, the codimension-2 scan on or off):

* ``spring``: ``x'' + 0.08 x' + x + g(x) = f cos(W tau)`` (gap 1), ``f`` from 0.05 to 0.5, the
  fold curve through the cusp (both folds on one curve);
* ``paper``: the paper preset (f0 = 0, 15 harmonics, 2 DOF), ``c0`` from 0.3 to 3, the upper
  fold of the primary resonance.

Each is set beside the one-parameter frequency continuation (with Floquet stability) of
the same problem over its frequency window: the ratio says what the second parameter costs.

Regime charts: the paper preset over ``omega`` in [0.1, 0.6] and ``c0`` in [0.05, 3], 300 +
100 base periods per cell (Lyapunov exponent on), 3 chains, by the exact event-driven
integrator (the charts' default here) and by Newmark side by side, on 1 and 2 local workers,
for the grids ``--grids`` (N x N); the cost per cell and the extrapolation to 100 x 100
(``run_chart`` directly: the map's curve stage is not part of these rows).
``--full`` also runs the 100 x 100 chart on every core. The machine's load average is
printed: other processes on the cores slow every row.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from _common import emit_json, header, load_average, pinned_blas  # noqa: E402

SPRING = """
[system]
mass = [[1.0]]
damping = [[0.08]]
stiffness = [[1.0]]
[[system.backlash]]
coordinate = [1.0]
load = [1.0]
stiffness = 1.0
half_gap = 1.0
[[system.forcing]]
dof = 1
harmonic = 1
cos = 0.25
"""


def _fold_case(name: str):
    """``(family, fold special point, p0, range, frequency window (W), frc call)``."""
    import geardyn as g
    from geardyn.continuation.frc import frequency_response
    from geardyn.io.config import loads_config
    from geardyn.studies.maps import _hb_family
    from geardyn.studies.parameters import variant

    if name == "spring":
        problem, param, p0, rng, window = loads_config(SPRING), "system.forcing[1].cos", 0.25, \
            (0.05, 0.5), (0.6, 2.0)
        W = window
    else:
        problem, param, p0, rng = g.problem("paper"), "c0", 1.0, (0.3, 3.0)
        fmap = problem.frequency
        W = (fmap.base(0.1), fmap.base(0.6))
    system = variant(problem, {param: p0})[0]

    def frc():
        return frequency_response(system, W[0], W[1], problem.basis())

    branch = frc()
    fold = max(branch.folds(), key=lambda s: s.lam)  # the upper fold
    return _hb_family(problem, param, rng), fold, p0, rng, W, frc


def bench_fold(name: str, repeats: int) -> dict:
    from geardyn.continuation.twoparameter import continue_boundary

    fam_of, fold, p0, rng, W, frc = _fold_case(name)
    rows = {}
    for codim2 in (True, False):
        times, points = [], 0
        for _ in range(repeats + 1):  # the first run compiles and fills caches: not timed
            fam = type(fam_of)(fam_of.build, fam_of.basis, fam_of.method, fam_of.aft_samples)
            t = time.perf_counter()
            curve = continue_boundary(fam, "fold", fold.solution.coefficients.ravel(),
                                      fold.solution.omega, p0, rng, codim2=codim2)
            times.append(time.perf_counter() - t)
            points = len(curve.points)
        rows[codim2] = (statistics.median(times[1:]), min(times[1:]), points, curve)
    ftimes = []
    for _ in range(repeats + 1):
        t = time.perf_counter()
        br = frc()
        ftimes.append(time.perf_counter() - t)
    f_med = statistics.median(ftimes[1:])
    curve = rows[True][3]
    return {"case": name, "range": list(rng), "decades": float(np.log10(rng[1] / rng[0])),
            "points": rows[True][2], "s": rows[True][0], "s_min": rows[True][1],
            "s_no_codim2": rows[False][0], "frc_s": f_med, "frc_points": len(br.points),
            "codim2": [c.kind for c in curve.codim2], "stop": list(curve.stop_reasons)}


def _chart_plan(n: int, m: int, integrator: str = "exact"):
    import geardyn as g
    from geardyn.analysis.poincare import RecordSettings
    from geardyn.studies.chart import ChartPlan

    return ChartPlan(g.problem("paper"), "c0", tuple(np.linspace(0.1, 0.6, n)),
                     tuple(np.linspace(0.05, 3.0, m)), RecordSettings(),
                     integrator=integrator)


def _steps(plan) -> int:
    from geardyn.analysis.poincare import steps_and_samples

    total = 0
    per = plan.settings.transient + plan.settings.record
    for j in range(len(plan.values)):
        system, fmap = plan.system(j)
        for w in plan.omegas:
            total += steps_and_samples(system, fmap.base(w), plan.settings)[0] * per
    return total * len(plan.chains)


def bench_chart(n: int, jobs: int, integrator: str) -> dict:
    from geardyn.studies.chart import run_chart
    from geardyn.sweeps.executor import ProcessExecutor, SerialExecutor

    plan = _chart_plan(n, n, integrator)
    steps = _steps(plan) if integrator == "newmark" else None
    ex = SerialExecutor() if jobs == 1 else ProcessExecutor(jobs)
    try:
        if jobs > 1:  # start the pool and compile in the workers before timing
            run_chart(_chart_plan(2, 1, integrator), executor=ex)
        load0 = load_average()
        t = time.perf_counter()
        out = run_chart(plan, executor=ex)
        wall = time.perf_counter() - t
    finally:
        ex.close()
    assert out.status == "success", out.message
    cells = plan.n_cells()
    return {"grid": f"{n}x{n}", "jobs": jobs, "integrator": integrator, "cells": cells,
            "chunks": plan.n_chunks(), "wall_s": wall, "ms_per_cell": 1e3 * wall / cells,
            "Msteps_per_s": steps / wall / 1e6 if steps else None, "load_before": load0,
            "load_after": load_average(), "extrapolated_100x100_s": wall * 30000 / cells}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--grids", default="5,10,20", help="chart sizes N (N x N), comma separated")
    ap.add_argument("--full", action="store_true", help="also the 100 x 100 chart, every core")
    ap.add_argument("--repeats", type=int, default=3, help="timed runs per fold curve")
    ap.add_argument("--quick", action="store_true", help="grids 5 only, one timed run")
    ap.add_argument("--json", action="store_true", help="also print one JSON line")
    args = ap.parse_args()
    if args.quick:
        args.grids, args.repeats, args.full = "5", 1, False
    print(header("bench_maps"))
    res: dict = {"bench": "maps", "load_before": load_average()}
    with pinned_blas():
        # compile the kernels (numba) once before timing
        from geardyn.studies.chart import run_chart

        run_chart(_chart_plan(1, 1, "exact"))
        run_chart(_chart_plan(1, 1, "newmark"))
        folds = [bench_fold(name, args.repeats) for name in ("spring", "paper")]
    print("\n### Fold curves across the parameter (median of "
          f"{args.repeats} runs)\n")
    print("| case | range | decades | points | curve [s] | without codim-2 scan [s] | "
          "frequency branch [s] (points) | curve / branch |")
    print("|---|---|---|---|---|---|---|---|")
    for r in folds:
        print(f"| {r['case']} | {r['range'][0]:g} - {r['range'][1]:g} | {r['decades']:.2f} | "
              f"{r['points']} | {r['s']:.3f} (min {r['s_min']:.3f}) | {r['s_no_codim2']:.3f} | "
              f"{r['frc_s']:.3f} ({r['frc_points']}) | {r['s'] / r['frc_s']:.2f} |")
    for r in folds:
        print(f"- {r['case']}: codimension-2 points {r['codim2'] or 'none'}; stops: "
              f"{'; '.join(r['stop'])}")
    res["folds"] = folds
    charts = []
    for n in (int(k) for k in args.grids.split(",")):
        for jobs in (1, 2):
            for integrator in ("exact", "newmark"):
                charts.append(bench_chart(n, jobs, integrator))
    if args.full:
        charts.append(bench_chart(100, os.cpu_count() or 1, "exact"))
    print("\n### Regime chart, paper preset (omega 0.1-0.6 x c0 0.05-3, 300 + 100 periods, "
          "3 chains)\n")
    print("| grid | workers | integrator | cells | chunks | wall [s] | ms per cell | "
          "M steps/s | 100 x 100 at this rate [s] | load before / after |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for r in charts:
        rate = f"{r['Msteps_per_s']:.1f}" if r["Msteps_per_s"] else "-"
        print(f"| {r['grid']} | {r['jobs']} | {r['integrator']} | {r['cells']} | "
              f"{r['chunks']} | {r['wall_s']:.2f} | {r['ms_per_cell']:.1f} | {rate} | "
              f"{r['extrapolated_100x100_s']:.0f} | {r['load_before']:.2f} / "
              f"{r['load_after']:.2f} |")
    by = {(r["grid"], r["jobs"], r["integrator"]): r for r in charts}
    for n in (int(k) for k in args.grids.split(",")):
        one, two = by.get((f"{n}x{n}", 1, "exact")), by.get((f"{n}x{n}", 2, "exact"))
        if one and two:
            print(f"- {n}x{n} exact: 2 workers {one['wall_s'] / two['wall_s']:.2f}x faster "
                  f"than 1")
        for jobs in (1, 2):
            e, nm = by.get((f"{n}x{n}", jobs, "exact")), by.get((f"{n}x{n}", jobs, "newmark"))
            if e and nm:
                print(f"- {n}x{n}, {jobs} worker(s): exact {nm['wall_s'] / e['wall_s']:.2f}x "
                      f"faster than Newmark")
    grids = sorted({r["cells"] for r in charts if r["jobs"] == 2})
    if len(grids) >= 2:
        pts = [(r["cells"], r["wall_s"]) for r in charts
               if r["jobs"] == 2 and r["integrator"] == "exact"]
        c, t = np.log([p[0] for p in pts]), np.log([p[1] for p in pts])
        slope = float(np.polyfit(c, t, 1)[0])
        print(f"- wall time ~ cells^{slope:.2f} on 2 workers, exact (1 = linear in the grid)")
        res["grid_slope"] = slope
    res["charts"] = charts
    res["load_after"] = load_average()
    print(f"\nload average {res['load_before']:.2f} before, {res['load_after']:.2f} after")
    if args.json:
        emit_json(res)


if __name__ == "__main__":
    main()
