"""A full continued amplitude-frequency curve with stability vs a brute-force up-and-down
time-integration sweep at the same frequency resolution, side by side in one run.

The sweep resolution is the median frequency spacing of the continuation points; each sweep
frequency integrates 150 base periods (140 transient, 10 measured) with the compiled Newmark
scheme, the state carried over. Both find the jumps; the table reports how far apart.

Run: ``python benchmarks/bench_frc.py`` (Markdown table on stdout).
"""

from __future__ import annotations

import statistics
import time

import numpy as np
from threadpoolctl import threadpool_limits

import geardyn as g
from geardyn.analysis.frequency_sweep import frequency_sweep
from geardyn.continuation.frc import frequency_response


def timed(fn, repeats=3):
    ts, out = [], None
    for _ in range(repeats):
        t = time.perf_counter()
        out = fn()
        ts.append(time.perf_counter() - t)
    return statistics.median(ts), out


def main() -> None:
    cases = [("paper preset, omega 0.2..0.45", g.preset("paper"), 0.2, 0.45),
             ("table1 f0=0, omega 0.05..0.6", g.GearPair(f0=0.0), 0.05, 0.6)]
    rows = []
    with threadpool_limits(1):
        g.simulate(g.preset("paper").to_system().system, 5.0, 2)  # compile Newmark once
        for name, pair, a, b in cases:
            gs = pair.to_system()
            Wa, Wb = gs.base_frequency(a), gs.base_frequency(b)
            t_hb, br = timed(lambda gs=gs, Wa=Wa, Wb=Wb: frequency_response(gs.system, Wa,
                                                                              Wb, 15))
            lam = br.lam
            spacing = float(np.median(np.abs(np.diff(lam))))
            omegas = np.arange(Wa, Wb + 0.5 * spacing, spacing)

            def brute(gs=gs, omegas=omegas):
                up = frequency_sweep(gs.system, omegas)
                down = frequency_sweep(gs.system, omegas[::-1])
                return up, down

            t_ti, (up, down) = timed(brute, repeats=1)
            folds = sorted(gs.omega_from_base(f.lam) for f in br.folds())
            jumps = sorted(gs.omega_from_base(0.5 * (j["from"] + j["to"]))
                           for j in up.jumps() + down.jumps())
            rows.append((name, len(br.points), f"{t_hb:.3f} s", omegas.size * 2,
                         f"{t_ti:.2f} s", f"{t_ti / t_hb:.0f}x",
                         ", ".join(f"{f:.4f}" for f in folds) or "-",
                         ", ".join(f"{j:.4f}" for j in jumps) or "-"))
    print("| case | HB points (with Floquet) | HB time | sweep frequencies (up+down) | "
          "sweep time | ratio | folds (omega) | sweep jumps (omega) |")
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        print("| " + " | ".join(str(c) for c in r) + " |")


if __name__ == "__main__":
    main()
