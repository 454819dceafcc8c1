"""Newmark throughput on the seed gear pair: steps per second after compilation.

Usage: ``python benchmarks/bench_newmark.py [--periods P] [--repeats R]``

Cases: ``GearPair()`` (torque fluctuation on: base = rotation, mesh at harmonic 20, the
default step is 800 per fastest period, about 20 000 steps per base period) and
``GearPair(f0=0)`` (base = mesh frequency). Each is run once to compile (the kernels are
cached on disk, so only the first ever run pays for it), then ``repeats`` times with only the
Poincare samples stored; the median wall time of the compiled call gives steps/s. BLAS is
pinned to one thread (threadpoolctl); the kernels use none, but the set-up does.

The arithmetic of one step of the scalar 2-DOF kernel, counted from the source: phase
rotation (6 flops) and forcing/offset update (12 flops) per distinct harmonic, right side
(24), element deflection (4), one contact-state trial (about 18; 1.005 trials per step on
average here) and the Newmark update (14): about 60 + 18 nh flops, 96 for the seed pair with
torque fluctuation (nh = 2: harmonics 1 and 20) and 78 without (nh = 1). The script prints
the resulting GFLOP/s. The dependent chain x -> r -> dx -> x is some 20-30 cycles of latency,
so one step costs at least ~10 ns on a 2-3 GHz core: a hand-written C loop at ~70 M steps/s is
at that bound, and so is the compiled scalar kernel.
"""

from __future__ import annotations

import argparse
import platform
import statistics
import time

import numpy as np
from threadpoolctl import threadpool_limits

from geardyn import GearPair
from geardyn.integrate import NewmarkOptions, static_equilibrium
from geardyn.integrate.newmark import prepare, run_newmark
from geardyn.integrate.response import RecordPlan

C_REFERENCE_STEPS_PER_S = 70e6  # hand-written C loop, one core, 2-DOF pair (brief)


def bench(label: str, system, omega: float, periods: int, repeats: int, kernel: str) -> dict:
    opts = NewmarkOptions(kernel=kernel)
    pr = prepare(system, omega, opts)
    x0 = static_equilibrium(system)
    v0 = np.zeros(system.n_dof)
    plan = RecordPlan(0, 1, 0)
    t = time.perf_counter()
    run_newmark(system, omega, 1, x0, v0, plan, opts, pr)  # compile (or load from cache)
    first = time.perf_counter() - t
    walls = []
    for _ in range(repeats):
        raw = run_newmark(system, omega, periods, x0, v0, plan, opts, pr)
        walls.append(raw.wall_time)
    med = statistics.median(walls)
    steps = raw.steps
    rate = steps / med
    iters = raw.stats["state_iterations"] / steps
    flops = 60 + 18 * pr.ex.harmonics.size  # scalar kernel estimate (module docstring)
    print(f"{label:<34s} kernel={pr.kernel:<7s} N/period={pr.nsp:<6d}"
          f" harmonics={pr.ex.harmonics.size}"
          f"  steps={steps:>9d}  median {med * 1e3:8.2f} ms  {rate / 1e6:6.1f} M steps/s"
          f"  ({1e9 / rate:5.1f} ns/step, {iters:.3f} state trials/step,"
          f" {rate / C_REFERENCE_STEPS_PER_S:.2f}x of C, ~{flops * rate / 1e9:.1f} GFLOP/s"
          f" at ~{flops} flops/step)  first call {first:.2f} s")
    return {"label": label, "rate": rate}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--periods", type=int, default=400)
    ap.add_argument("--repeats", type=int, default=7)
    args = ap.parse_args()
    print(f"python {platform.python_version()} on {platform.machine()}, "
          f"{args.repeats} repeats, median")
    with threadpool_limits(limits=1):
        rot = GearPair().to_system()
        mesh = GearPair(f0=0.0).to_system()
        cases = [
            ("GearPair() omega=0.3 (mesh h=20)", rot.system, rot.base_frequency(0.3),
             args.periods // 10 or 1),
            ("GearPair(f0=0) omega=0.35 (W=7)", mesh.system, mesh.base_frequency(0.35),
             args.periods * 5),
        ]
        for label, system, W, periods in cases:
            for kernel in ("auto", "generic"):
                bench(label, system, W, periods, args.repeats, kernel)


if __name__ == "__main__":
    main()
