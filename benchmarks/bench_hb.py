"""Harmonic-balance cost, side by side in one run (BLAS pinned to one thread).

- one HB solve from a nearby solution vs harmonic count (mesh base, N = 5..40) and with the
  torque fluctuation on (rotational base, mesh at the 20th harmonic, N = 100..400);
- a full amplitude-frequency curve with stability at every point (2-DOF gear pair, mesh
  engaged, both resonances);
- AFT vs exact-segment integration of the dead-zone force: cost and accuracy.

Run: ``python benchmarks/bench_hb.py`` (prints a Markdown table).
"""

from __future__ import annotations

import statistics
import time

import numpy as np
from threadpoolctl import threadpool_limits

import geardyn as g
from geardyn.continuation.frc import frequency_response
from geardyn.harmonic.basis import HarmonicBasis
from geardyn.harmonic.residual import HBProblem


def median_time(fn, repeats: int = 5) -> float:
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def nearby_solve(system, W, N):
    sol = g.solve_periodic(system, W, N)
    A = sol.coefficients.copy()
    A[:, 1:] *= 1.01  # a nearby start, as a continuation step would give
    return median_time(lambda: g.solve_periodic(system, W, N, initial=A)), sol


def main() -> None:
    rows = []
    with threadpool_limits(1):
        mesh = g.GearPair(f0=0.0).to_system()
        for N in (5, 10, 20, 40):
            t, sol = nearby_solve(mesh.system, mesh.base_frequency(0.3), N)
            rows.append(("HB solve, mesh base (f0=0)", N, f"{t * 1e3:.2f} ms",
                         f"{sol.iterations} it. cold"))
        rot = g.GearPair(f0=1.0).to_system()
        for N in (100, 200, 400):
            t, sol = nearby_solve(rot.system, rot.base_frequency(0.3), N)
            rows.append(("HB solve, rotational base (f0=1)", N, f"{t * 1e3:.1f} ms",
                         f"{sol.iterations} it. cold"))
        # full curve with stability, mesh engaged, both resonances (4 and 7.48 in mesh W)
        sysm = g.GearPair(f0=0.0, e0=0.1).to_system().system
        t_curve = median_time(lambda: frequency_response(sysm, 1.0, 12.0, 15), repeats=3)
        br = frequency_response(sysm, 1.0, 12.0, 15)
        rows.append(("FRC with Floquet, mesh base, W 1..12", 15, f"{t_curve * 1e3:.0f} ms",
                     f"{len(br.points)} points, {t_curve / len(br.points) * 1e3:.2f} ms/pt"))
        # AFT vs exact
        pair = g.GearPair(f0=0.0, ct1=50.0, ct2=50.0).to_system()
        W = pair.base_frequency(0.25)
        sol = g.solve_periodic(pair.system, W, 20)
        A = sol.coefficients.ravel()
        ex = HBProblem(pair.system, HarmonicBasis(20), "exact")
        F_ex, _, _ = ex.nonlinear(A)
        t_ex = median_time(lambda: ex.nonlinear(A), 20)
        rows.append(("force+Jacobian, exact segments", 20, f"{t_ex * 1e3:.3f} ms", "error 0"))
        for n in (128, 512, 2048):
            aft = HBProblem(pair.system, HarmonicBasis(20), "aft", aft_samples=n)
            F, _, _ = aft.nonlinear(A)
            t_a = median_time(lambda aft=aft: aft.nonlinear(A), 20)
            err = np.max(np.abs(F - F_ex)) / np.max(np.abs(F_ex))
            rows.append((f"force+Jacobian, AFT {n} samples", 20, f"{t_a * 1e3:.3f} ms",
                         f"rel. error {err:.1e}"))
    print("| case | harmonics | median time | note |")
    print("|---|---|---|---|")
    for r in rows:
        print("| " + " | ".join(str(c) for c in r) + " |")


if __name__ == "__main__":
    main()
