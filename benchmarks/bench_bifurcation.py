"""Bifurcation-sweep throughput: integrated base periods per second per core, and scaling.

Usage: ``python benchmarks/bench_bifurcation.py [--values N] [--scaling-values N]
[--omega W] [--jobs J] [--steps-per-period N] [--integrator exact|newmark] [--no-target]
[--quick] [--json]``

Case: the seed pair ``GearPair()`` (Table 1, torque fluctuation on: the base is the rotation,
the mesh its 20th harmonic; 9 984 Newmark steps per base period at ``omega = 0.3``, the
recording default of 400 steps per fastest period, see ``geardyn.analysis.poincare`` for its
measured accuracy; the exact integrator's grid follows the flow),
a ``fresh`` sweep of ``c0`` over [0.1, 3] with 300 transient + 100 recorded base periods per
value, the Lyapunov exponent on (tangent dynamics over the recorded periods), every chunk saved
to a temporary folder as the CLI does. Rows (``--integrator``, default newmark, every period
integrated: ``settle_tol = 0``):

* ``1 worker, this process``: the serial executor (no pool) on ``--scaling-values`` values;
* ``1 worker`` / ``2 workers``: the local process pool on the same values (start-up of the
  pool included), for the scaling.

The target side by side (unless ``--no-target``): ``--values`` (400) values on ``--jobs``
workers (default: every core), the case of issue 11 (``400 values x (300 + 100) periods``,
exact under 3 s and at least 4x faster than Newmark), for both integrators in one pool, with
the default transient rule (a settled transient ends early, ``RecordSettings.settle_tol``) and
with every period integrated; the base periods each actually integrated are counted.

Throughput is base periods integrated (transient included) per wall-clock second, and per
core; every row is the median of ``--repeats`` runs (3), with the fastest in brackets, and the
CPU seconds the workers used (``/proc/PID/stat``), whose ratio to the wall time shows how much
of the cores the sweep had when other processes ran. The machine's load average is printed:
other processes on the cores slow every row.
Kernels are compiled (or loaded from numba's cache) before timing, in this process and in the
workers. ``--json`` adds one line ``{"bench": "bifurcation", ...}`` (``benchmarks/run_all.py``).
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time

import numpy as np

from geardyn import GearPair
from geardyn.analysis.poincare import RecordSettings, steps_and_samples
from geardyn.studies.diagram import SweepPlan, parameter, run_sweep
from geardyn.sweeps.executor import ProcessExecutor, SerialExecutor, cpu_count
from geardyn.sweeps.store import ChunkStore

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from _common import emit_json, header, load_average  # noqa: E402


def plan_for(n_values: int, omega: float, settings: RecordSettings,
             integrator: str = "newmark") -> SweepPlan:
    """A fresh ``c0`` sweep over [0.1, 3] of ``GearPair()`` at ``omega``."""
    spec = parameter(GearPair(), "c0", omega)
    return SweepPlan(spec, tuple(np.linspace(0.1, 3.0, n_values)), mode="fresh",
                     settings=settings, integrator=integrator)


def _cpu_seconds(pids: list[int] | None) -> float:
    """CPU seconds (user + system) used so far by ``pids`` (``None``: this process)."""
    if pids is None:
        t = os.times()
        return t.user + t.system
    tick = os.sysconf("SC_CLK_TCK")
    total = 0.0
    for pid in pids:
        with open(f"/proc/{pid}/stat") as f:
            fields = f.read().rsplit(")", 1)[1].split()
        total += (int(fields[11]) + int(fields[12])) / tick  # utime, stime
    return total


def _worker_pids(executor) -> list[int] | None:
    pool = getattr(executor, "_pool", None)
    procs = getattr(pool, "_processes", None) if pool is not None else None
    return sorted(procs) if procs else None


def timed(plan: SweepPlan, executor, pids: list[int] | None = None) -> tuple[float, int, float]:
    """(wall seconds, Newmark steps, CPU seconds of the workers, or of this process)."""
    with tempfile.TemporaryDirectory() as d:
        c0 = _cpu_seconds(pids)
        t0 = time.perf_counter()
        res = run_sweep(plan, executor=executor, store=ChunkStore(d, f"{id(plan):064x}"))
        wall = time.perf_counter() - t0
        cpu = _cpu_seconds(pids) - c0
    periods = sum(p.steps / p.steps_per_period for p in res.points)
    return wall, sum(p.steps for p in res.points), cpu, periods


def _repeat(plan: SweepPlan, executor, repeats: int, pids: list[int] | None) -> dict:
    runs = [timed(plan, executor, pids) for _ in range(repeats)]
    walls = sorted(r[0] for r in runs)
    med = statistics.median(walls)
    return {"wall_s": med, "wall_min_s": walls[0], "walls_s": [r[0] for r in runs],
            "steps": runs[0][1], "cpu_s": statistics.median(r[2] for r in runs),
            "periods_integrated": runs[0][3]}


def run(quick: bool = False, values: int = 400, scaling_values: int = 40, omega: float = 0.3,
        jobs: int | None = None, steps_per_period: int | None = None,
        repeats: int | None = None, integrator: str = "newmark",
        side_by_side: bool = True) -> dict:
    if quick:
        values, scaling_values = 40, 8
    repeats = repeats or (1 if quick else 3)
    jobs = jobs or cpu_count()
    # the throughput rows integrate every period (settle_tol = 0: no settled transient ends)
    settings = RecordSettings(transient=300, record=100, steps_per_period=steps_per_period,
                              settle_tol=0.0)
    periods = settings.transient + settings.record
    gs = GearPair().to_system()
    W = gs.base_frequency(omega)
    nsp, m = steps_and_samples(gs.system, W, settings)
    out: dict = {"bench": "bifurcation", "quick": quick, "omega": omega, "W": W,
                 "integrator": integrator,
                 "steps_per_period": nsp, "samples_per_period": m, "repeats": repeats,
                 "periods_per_value": periods, "load_before": load_average()}
    warm = RecordSettings(transient=2, record=4)
    for integ in ("exact", "newmark"):
        run_sweep(plan_for(2, omega, warm, integ))  # compile
    rows = []
    small = plan_for(scaling_values, omega, settings, integrator)
    rows.append(("1 worker, this process", 1, scaling_values,
                 _repeat(small, SerialExecutor(), repeats, None)))
    for n in (1, 2):
        pool = ProcessExecutor(n)
        try:
            # warm the workers (interpreter start, imports, numba cache) outside the timing
            timed(plan_for(2 * n, omega, warm, integrator), pool)
            rows.append((f"{n} worker{'s' if n > 1 else ''}, process pool", n, scaling_values,
                         _repeat(small, pool, repeats, _worker_pids(pool))))
        finally:
            pool.close()
    target_rows = []
    if side_by_side:
        # the issue-11 case, both integrators side by side in one pool, with the settled
        # transients ended (the default) and with every period integrated
        pool = ProcessExecutor(jobs)
        try:
            for integ in ("exact", "newmark"):
                timed(plan_for(2 * jobs, omega, warm, integ), pool)
            for rule, tol in (("settled ends (default)", RecordSettings().settle_tol),
                              ("every period", 0.0)):
                for integ in ("exact", "newmark"):
                    st = RecordSettings(transient=300, record=100, settle_tol=tol)
                    target = plan_for(values, omega, st, integ)
                    r = _repeat(target, pool, repeats, _worker_pids(pool))
                    target_rows.append({"integrator": integ, "transient": rule,
                                        "settle_tol": tol, "workers": jobs, "values": values,
                                        "values_per_chunk": target.values_per_chunk,
                                        "chunks": target.n_chunks(), **r})
        finally:
            pool.close()
    base = rows[1][3]["wall_s"] / rows[1][2]  # 1-worker pool: seconds per value
    out["rows"] = [
        {"run": label, "workers": n, "values": v, "base_periods": v * periods,
         **r, "periods_per_s": v * periods / r["wall_s"],
         "periods_per_s_per_core": v * periods / r["wall_s"] / n,
         "periods_per_cpu_s": v * periods / r["cpu_s"] if r["cpu_s"] > 0 else None,
         "msteps_per_s_per_core": r["steps"] / r["wall_s"] / n / 1e6,
         "speedup_vs_1_worker": base / (r["wall_s"] / v)}
        for label, n, v, r in rows]
    out["target"] = target_rows
    by = {(t["integrator"], t["settle_tol"] > 0): t for t in target_rows}
    if by:
        out["target_wall_s"] = by[("exact", True)]["wall_s"]
        for key, settled in (("target_ratio_settled", True), ("target_ratio_full", False)):
            out[key] = by[("newmark", settled)]["wall_s"] / by[("exact", settled)]["wall_s"]
    out["load_after"] = load_average()
    return out


def report(res: dict) -> None:
    print(f"GearPair() at omega = {res['omega']} (W = {res['W']:.4g}), c0 in [0.1, 3], fresh, "
          f"{res['periods_per_value']} base periods per value (300 transient + 100 recorded, "
          f"every one integrated), integrator {res['integrator']}"
          + (f" ({res['steps_per_period']} Newmark steps per period)"
             if res["integrator"] == "newmark" else "")
          + f", {res['samples_per_period']} "
          f"samples per period, Lyapunov on; load average {res['load_before']:.2f} before\n")
    print(f"median of {res['repeats']} repeat(s) (min in brackets); CPU s: user + system "
          f"time of the workers (of this process for the serial row) over the run\n")
    print("| run | workers | values | base periods | wall [s] | periods/s | periods/s/core "
          "| M steps/s/core | speedup vs 1 worker | CPU [s] | periods per CPU s |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for r in res["rows"]:
        pc = r["periods_per_cpu_s"]
        print(f"| {r['run']} | {r['workers']} | {r['values']} | {r['base_periods']} | "
              f"{r['wall_s']:.2f} ({r['wall_min_s']:.2f}) | {r['periods_per_s']:.0f} | "
              f"{r['periods_per_s_per_core']:.0f} | {r['msteps_per_s_per_core']:.1f} | "
              f"{r['speedup_vs_1_worker']:.2f} | {r['cpu_s']:.2f} | "
              f"{'' if pc is None else f'{pc:.0f}'} |")
    if res["target"]:
        t0 = res["target"][0]
        print(f"\n### The target side by side: {t0['values']} values x (300 + 100) base periods "
              f"on {t0['workers']} workers\n")
        print("| integrator | transient | wall [s], median (min) | base periods integrated | "
              "chunks | Newmark / exact |")
        print("|---|---|---|---|---|---|")
        by = {(t["integrator"], t["transient"]): t for t in res["target"]}
        for t in res["target"]:
            ex = by[("exact", t["transient"])]
            ratio = t["wall_s"] / ex["wall_s"] if t["integrator"] == "newmark" else 1.0
            print(f"| {t['integrator']} | {t['transient']} | {t['wall_s']:.2f} "
                  f"({t['wall_min_s']:.2f}) | {t['periods_integrated']:.0f} | {t['chunks']} | "
                  f"{ratio:.2f} |")
        print(f"\nissue 11: exact under 3 s on 2 cores ({res['target_wall_s']:.2f} s with the "
              f"default), at least 4x faster than Newmark ({res['target_ratio_settled']:.2f}x "
              f"with the default, {res['target_ratio_full']:.2f}x with every period)")
    print(f"\nload average {res['load_after']:.2f} after the run")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--values", type=int, default=400, help="values of the target case")
    ap.add_argument("--scaling-values", type=int, default=40,
                    help="values of the 1-vs-2-worker rows")
    ap.add_argument("--omega", type=float, default=0.3, help="w1/w0 (dimensionless)")
    ap.add_argument("--jobs", type=int, default=None, help="workers of the target row")
    ap.add_argument("--steps-per-period", type=int, default=None,
                    help="Newmark steps per base period (default: the recording default; "
                    "19968 = the earlier 800 per fastest period)")
    ap.add_argument("--repeats", type=int, default=None,
                    help="repeats of every row (default 3, --quick 1); the median is shown")
    ap.add_argument("--quick", action="store_true",
                    help="a smoke run: 8 scaling values, 40 target values")
    ap.add_argument("--integrator", choices=("exact", "newmark"), default="newmark",
                    help="integrator of the throughput rows (default newmark)")
    ap.add_argument("--no-target", action="store_true",
                    help="skip the side-by-side target (exact and Newmark, 400 values)")
    ap.add_argument("--json", action="store_true", help="also print one JSON line")
    args = ap.parse_args()
    print(header("bench_bifurcation"))
    res = run(args.quick, args.values, args.scaling_values, args.omega, args.jobs,
              args.steps_per_period, args.repeats, args.integrator, not args.no_target)
    report(res)
    if args.json:
        emit_json(res)


if __name__ == "__main__":
    main()
