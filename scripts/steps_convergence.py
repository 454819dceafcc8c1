"""Convergence of Poincare points and Lyapunov exponents against Newmark steps per period.

Usage: ``python scripts/steps_convergence.py [--omega W ...] [--c0 C ...] [--per-fastest N ...]
[--no-oscillator]``

For the seed pair ``GearPair()`` (torque fluctuation on, mesh at the 20th harmonic of the
base) at each ``(omega, c0)``, and for the 1-DOF backlash oscillator of the tests
(``x'' + 2 zeta x' + g(x) = f0 + f1 cos W tau``, half gap 1) in a period-1, a period-2 and a
chaotic state (``--no-oscillator`` leaves these out), the attractor is recorded as a
bifurcation sweep does
(:func:`geardyn.analysis.poincare.record_attractor`, 300 transient + 100 recorded base
periods from the static equilibrium) at several step counts ``N = n_f * max(H, w_max / W)``
(``n_f`` steps per period of the fastest time scale, ``--per-fastest``), and compared with the
finest: the largest Poincare difference ``max_k |q_k(N) - q_k(N_ref)|`` relative to the
peak-to-peak of ``q`` over the window (for a chaotic attractor, where single points cannot
converge, the difference of the mean and of the standard deviation of the points instead),
the motion class, and the Lyapunov exponent per period.
Prints a Markdown table and one JSON line (``{"bench": "steps_convergence", "rows": [...]}``,
collected by ``benchmarks/run_all.py``). ``--quick``: ``c0 = 1`` only and step counts 200, 400,
800 and 3200 per fastest period.
"""

from __future__ import annotations

import argparse
import json
import math
import time

import numpy as np

import geardyn as g
from geardyn import GearPair
from geardyn.analysis.classify import ClassifyOptions, classify
from geardyn.analysis.poincare import RecordSettings, record_attractor
from geardyn.integrate.newmark import highest_natural_frequency


def oscillator(zeta: float, f0: float, f1: float) -> g.System:
    return g.System(
        mass=[[1.0]], damping=[[2.0 * zeta]], stiffness=[[0.0]],
        backlash=[g.Backlash(coordinate=[1.0], load=[1.0], stiffness=1.0, half_gap=1.0)],
        forcing=[g.Forcing(0, cos=f0, dof=1), g.Forcing(1, cos=f1, dof=1)],
    )


#: (label, system, W) of the oscillator cases (tests/test_analysis_*.py)
OSCILLATOR_CASES = (
    ("osc zeta=0.05 f=0.2/0.2 W=0.45 (period-1)", (0.05, 0.2, 0.2), 0.45),
    ("osc zeta=0.05 f=0.2/0.2 W=0.6 (double-sided)", (0.05, 0.2, 0.2), 0.6),
    ("osc zeta=0.05 f=0.2/0.6 W=1 (chaotic)", (0.05, 0.2, 0.6), 1.0),
)


def compare(label: str, system: g.System, W: float, per_fastest: list[int], transient: int,
            record: int, rows: list) -> None:
    fastest = max(1.0, system.max_harmonic(), highest_natural_frequency(system) / W)
    recs = {}
    for nf in sorted(per_fastest, reverse=True):
        nsp = int(math.ceil(nf * fastest))
        t0 = time.perf_counter()
        rec = record_attractor(system, W, settings=RecordSettings(
            transient=transient, record=record, steps_per_period=nsp))
        recs[nf] = (rec, time.perf_counter() - t0)
    ref = recs[max(recs)][0]
    ref_motion = classify(ref, ClassifyOptions())
    scale = float(np.ptp(ref.q)) or 1.0
    for nf in sorted(recs):
        rec, wall = recs[nf]
        mot = classify(rec, ClassifyOptions())
        if ref_motion.motion == "chaotic":
            a, b = rec.poincare_q, ref.poincare_q
            diff = max(abs(a.mean() - b.mean()), abs(a.std() - b.std())) / scale
            kind = "stats"
        else:
            diff = float(np.max(np.abs(rec.poincare_q - ref.poincare_q))) / scale
            kind = "points"
        row = {"case": label, "per_fastest": nf, "steps_per_period": rec.steps_per_period,
               "motion": mot.label, "lyapunov_per_period": rec.lyapunov_per_period,
               "poincare_rel_diff": diff, "diff_kind": kind, "wall": wall}
        rows.append(row)
        print(f"| {label} | {nf} | {rec.steps_per_period} | {mot.label} "
              f"| {rec.lyapunov_per_period:.5g} | {diff:.2e} ({kind}) | {wall:.2f} |",
              flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--omega", type=float, nargs="+", default=[0.3])
    ap.add_argument("--c0", type=float, nargs="+", default=[0.1, 0.5, 1.0, 2.0, 3.0])
    ap.add_argument("--per-fastest", type=int, nargs="+",
                    default=[100, 200, 300, 400, 800, 3200])
    ap.add_argument("--transient", type=int, default=300)
    ap.add_argument("--record", type=int, default=100)
    ap.add_argument("--no-oscillator", action="store_true")
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--json", action="store_true", help="accepted for run_all (always printed)")
    args = ap.parse_args()
    if args.quick:
        args.c0, args.per_fastest = [1.0], [200, 400, 800, 3200]
    rows: list = []
    print("| case | steps/fastest period | N per base period | motion | lambda T "
          "| diff / ptp(q) vs finest | wall [s] |")
    print("|---|---|---|---|---|---|---|")
    for om in args.omega:
        for c0 in args.c0:
            gs = GearPair(c0=c0).to_system()
            compare(f"GearPair(c0={c0}) omega={om}", gs.system, gs.base_frequency(om),
                    args.per_fastest, args.transient, args.record, rows)
    if not args.no_oscillator:
        for label, (zeta, f0, f1), W in OSCILLATOR_CASES:
            compare(label, oscillator(zeta, f0, f1), W, args.per_fastest, args.transient,
                    args.record, rows)
    print(json.dumps({"bench": "steps_convergence", "quick": args.quick,
                      "finest": max(args.per_fastest), "rows": rows}))


if __name__ == "__main__":
    main()
