"""Bifurcation-sweep throughput: integrated base periods per second per core, and scaling.

Usage: ``python benchmarks/bench_bifurcation.py [--values N] [--scaling-values N]
[--omega W] [--jobs J] [--quick]``

Case: the seed pair ``GearPair()`` (Table 1, torque fluctuation on: the base is the rotation,
the mesh its 20th harmonic, about 20 000 Newmark steps per base period at ``omega = 0.3``),
a ``fresh`` sweep of ``c0`` over [0.1, 3] with 300 transient + 100 recorded base periods per
value, the Lyapunov exponent on (tangent dynamics over the recorded periods), every chunk saved
to a temporary folder as the CLI does. Rows:

* ``1 worker, this process``: the serial executor (no pool) on ``--scaling-values`` values;
* ``1 worker`` / ``2 workers``: the local process pool on the same values (start-up of the
  pool included), for the scaling;
* ``target``: ``--values`` (400) values on ``--jobs`` workers (default: every core), the case
  the issue sets (``400 values x (300 + 100) periods``, aim ~20 s on 2 cores).

Throughput is base periods integrated (transient included) per wall-clock second, and per
core. The machine's load average is printed: other processes on the cores slow every row.
Kernels are compiled (or loaded from numba's cache) before timing, in this process and in the
workers.
"""

from __future__ import annotations

import argparse
import os
import platform
import tempfile
import time

import numpy as np

from geardyn import GearPair
from geardyn.analysis.bifurcation import SweepPlan, parameter, run_sweep
from geardyn.analysis.poincare import RecordSettings, steps_and_samples
from geardyn.sweeps.executor import ProcessExecutor, SerialExecutor, cpu_count
from geardyn.sweeps.store import ChunkStore


def plan_for(n_values: int, omega: float, settings: RecordSettings) -> SweepPlan:
    spec = parameter(GearPair(), "c0", omega)
    return SweepPlan(spec, tuple(np.linspace(0.1, 3.0, n_values)), mode="fresh",
                     settings=settings)


def timed(plan: SweepPlan, executor) -> tuple[float, int]:
    with tempfile.TemporaryDirectory() as d:
        t0 = time.perf_counter()
        res = run_sweep(plan, executor=executor, store=ChunkStore(d, f"{id(plan):064x}"))
        wall = time.perf_counter() - t0
    return wall, sum(p.steps for p in res.points)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--values", type=int, default=400, help="values of the target case")
    ap.add_argument("--scaling-values", type=int, default=40,
                    help="values of the 1-vs-2-worker rows")
    ap.add_argument("--omega", type=float, default=0.3, help="w1/w0 (dimensionless)")
    ap.add_argument("--jobs", type=int, default=None, help="workers of the target row")
    ap.add_argument("--quick", action="store_true",
                    help="a smoke run: 8 scaling values, 40 target values")
    args = ap.parse_args()
    if args.quick:
        args.values, args.scaling_values = 40, 8
    jobs = args.jobs or cpu_count()
    settings = RecordSettings(transient=300, record=100)
    periods = settings.transient + settings.record
    gs = GearPair().to_system()
    W = gs.base_frequency(args.omega)
    nsp, m = steps_and_samples(gs.system, W, settings)
    print(f"python {platform.python_version()} on {platform.machine()}, {cpu_count()} cores, "
          f"load average {os.getloadavg()[0]:.2f} before the run")
    print(f"GearPair() at omega = {args.omega} (W = {W:.4g}), c0 in [0.1, 3], fresh, "
          f"{settings.transient} + {settings.record} base periods per value, {nsp} Newmark "
          f"steps per period, {m} samples per period, Lyapunov on\n")

    run_sweep(plan_for(2, args.omega, RecordSettings(transient=2, record=4)))  # compile
    rows = []
    small = plan_for(args.scaling_values, args.omega, settings)
    wall, steps = timed(small, SerialExecutor())
    rows.append(("1 worker, this process", 1, args.scaling_values, wall, steps))
    for n in (1, 2):
        pool = ProcessExecutor(n)
        try:
            # warm the workers (interpreter start, imports, numba cache) outside the timing
            timed(plan_for(2 * n, args.omega, RecordSettings(transient=2, record=4)), pool)
            wall, steps = timed(small, pool)
        finally:
            pool.close()
        rows.append((f"{n} worker{'s' if n > 1 else ''}, process pool", n,
                     args.scaling_values, wall, steps))
    pool = ProcessExecutor(jobs)
    try:
        timed(plan_for(2 * jobs, args.omega, RecordSettings(transient=2, record=4)), pool)
        target = plan_for(args.values, args.omega, settings)
        wall, steps = timed(target, pool)
    finally:
        pool.close()
    rows.append((f"target: {jobs} workers", jobs, args.values, wall, steps))

    base = rows[1][3] / rows[1][2]  # 1-worker pool: seconds per value
    print("| run | workers | values | base periods | wall [s] | periods/s | periods/s/core "
          "| M steps/s/core | speedup vs 1 worker |")
    print("|---|---|---|---|---|---|---|---|---|")
    for label, n, values, wall, steps in rows:
        p = values * periods
        speed = base / (wall / values)
        print(f"| {label} | {n} | {values} | {p} | {wall:.2f} | {p / wall:.0f} | "
              f"{p / wall / n:.0f} | {steps / wall / n / 1e6:.1f} | {speed:.2f} |")
    print(f"\nload average {os.getloadavg()[0]:.2f} after the run; chunking "
          f"{target.values_per_chunk} value(s) per chunk, {target.n_chunks()} chunks")


if __name__ == "__main__":
    main()
