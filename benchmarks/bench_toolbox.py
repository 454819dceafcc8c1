"""geardyn against an established harmonic-balance toolbox on the same problem: pyHarm.

pyHarm (``pip install pyHarm-os``, Apache-2.0, Safran's open-source HB solver for
mechanical systems with contact nonlinearities) traces forced-response curves by
pseudo-arclength continuation of HB solutions, with the nonlinear forces by AFT. Both
tools get the same problem and the same harmonic count:

    two unit masses on ground springs 1 and 1.5, damping 0.03 each, coupled by a backlash
    spring (stiffness 1, half gap 0.1: a bilateral gap, pyHarm's ``PenaltyBilateralGap``),
    force 0.1 cos(W t) on mass 1, W from 0.5 to 3 (both resonances, two folds, grazing),
    15 harmonics.

geardyn: exact integrals of the dead-zone force, continuation with Floquet multipliers at
every point and located events, on either kernel set; pyHarm: its defaults (``scipyroot``
corrector, ``acceptance`` step rule) with 1024 AFT samples per period and ``ds_max`` chosen
to give about as many points, no stability. Both are timed warm (pyHarm's numba kernels
compiled by an untimed first run, best of 3 runs in one process; geardyn median of 5).
The curves are compared point by point: each pyHarm point's distance to geardyn's curve in
the (W, amplitude) plane, scaled by the ranges; and the turning points.

pyHarm pins its own versions of jax, numba and numpy, so it runs in a virtual environment
of its own: ``--setup`` creates ``benchmarks/.venv-pyharm`` from
``benchmarks/requirements-pyharm.txt`` (about 1 GB, from PyPI), ``--pyharm-python PATH``
uses another. Without one the pyHarm rows are skipped with a note.

Run: ``python benchmarks/bench_toolbox.py [--setup] [--pyharm-python PATH]``.
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits

HERE = Path(__file__).resolve().parent
VENV = HERE / ".venv-pyharm"
REQUIREMENTS = HERE / "requirements-pyharm.txt"

CASE = {"mass": [[1.0, 0.0], [0.0, 1.0]], "damping": [[0.03, 0.0], [0.0, 0.03]],
        "stiffness": [[1.0, 0.0], [0.0, 1.5]], "force": 0.1, "half_gap": 0.1,
        "gap_stiffness": 1.0, "nh": 15, "nti": 1024, "w_from": 0.5, "w_to": 3.0,
        "ds0": 0.01, "ds_max": 0.05, "repeats": 3}

TOML = f"""
[system]
mass = {CASE["mass"]}
damping = {CASE["damping"]}
stiffness = {CASE["stiffness"]}
[[system.backlash]]
coordinate = [1.0, -1.0]
load = [1.0, -1.0]
stiffness = {CASE["gap_stiffness"]}
half_gap = {CASE["half_gap"]}
[[system.forcing]]
dof = 1
harmonic = 1
cos = {CASE["force"]}
"""


def geardyn_curve(kernels_choice: str, stability: bool = True):
    """Median of 5 warm runs of the continuation; the branch. ``kernels_choice``: ``aot``
    (compiled ahead of time: what the command runs), ``jit`` (the same kernels JIT-compiled,
    once compiled), ``numpy``."""
    from _common import hb_kernels

    from geardyn.continuation.frc import frequency_response
    from geardyn.io.config import loads_config

    system = loads_config(TOML).system
    with threadpool_limits(1), hb_kernels(kernels_choice) as present:
        if not present:
            return None

        def run():
            return frequency_response(system, CASE["w_from"], CASE["w_to"], CASE["nh"],
                                      stability=stability)
        run()
        times = []
        for _ in range(5):
            t = time.perf_counter()
            br = run()
            times.append(time.perf_counter() - t)
    return statistics.median(times), br


def pyharm_python(explicit: str | None, setup: bool) -> str | None:
    if explicit:
        return explicit
    py = VENV / "bin" / "python"
    if not py.exists() and setup:
        subprocess.run([sys.executable, "-m", "venv", str(VENV)], check=True)
        subprocess.run([str(py), "-m", "pip", "install", "-q", "-r", str(REQUIREMENTS)],
                       check=True)
    return str(py) if py.exists() else None


def pyharm_curve(python: str) -> dict:
    env = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1",
               MKL_NUM_THREADS="1", XLA_FLAGS="--xla_cpu_multi_thread_eigen=false")
    import tempfile

    with tempfile.TemporaryDirectory(prefix="bench_pyharm.") as scratch:  # pyHarm's logs
        res = subprocess.run([python, str(HERE / "_pyharm_case.py"), json.dumps(CASE)],
                             capture_output=True, text=True, env=env, timeout=1800,
                             cwd=scratch)
    if res.returncode != 0:
        raise RuntimeError(f"pyHarm run failed: {res.stderr[-2000:]}")
    return json.loads(res.stdout.strip().splitlines()[-1])


def turning_points(omega: np.ndarray) -> list[float]:
    return [float(omega[i]) for i in range(1, omega.size - 1)
            if (omega[i] - omega[i - 1]) * (omega[i + 1] - omega[i]) < 0]


def curve_distance(om_a, amp_a, om_b, amp_b) -> np.ndarray:
    """For each point of curve a, its distance to the polyline b in the plane scaled by b's
    ranges (a fraction of the plot)."""
    sx = np.ptp(om_b)
    sy = np.ptp(amp_b)
    P = np.column_stack([om_b / sx, amp_b / sy])
    out = []
    for x, y in zip(om_a / sx, amp_a / sy, strict=True):
        d = np.inf
        for p, q in zip(P[:-1], P[1:], strict=True):
            v = q - p
            t = np.clip(np.dot([x, y] - p, v) / max(np.dot(v, v), 1e-300), 0.0, 1.0)
            d = min(d, float(np.hypot(*(p + t * v - [x, y]))))
        out.append(d)
    return np.array(out)


def main() -> None:
    args = sys.argv[1:]
    explicit = args[args.index("--pyharm-python") + 1] if "--pyharm-python" in args else None
    py = pyharm_python(explicit, "--setup" in args)
    from geardyn.harmonic import kernels

    with kernels.command_defaults():  # what `geardyn frc` runs on this problem
        command_runs = ("numpy" if kernels.uses_numpy(CASE["nh"]) else
                        "aot" if kernels.select(CASE["nh"]).__name__.endswith("_aot") else "jit")
    runs = {name: geardyn_curve(name) for name in ("aot", "jit", "numpy")}
    runs = {k: v for k, v in runs.items() if v is not None}
    fastest = "aot" if "aot" in runs else "jit"
    t_nostab, _ = geardyn_curve(fastest, stability=False)
    _, br = runs[fastest]
    om = np.array(br.lam)
    amp = br.amplitude()
    folds = sorted(s.omega for s in br.special_points if s.kind == "fold")
    print("## the same problem in geardyn and pyHarm (2-DOF, bilateral gap, 15 harmonics)\n")
    print("| tool | stability | nonlinear force | points | warm time | per point | "
          "turning points (W) |")
    print("|---|---|---|---|---|---|---|")
    labels = {"aot": "geardyn, compiled ahead of time", "jit": "geardyn, JIT-compiled (numba)",
              "numpy": "geardyn, NumPy kernels"}
    for name, (t, b) in runs.items():
        label = labels[name] + (" (its command)" if name == command_runs else "")
        print(f"| {label} | Floquet at every point, events located | exact integrals | "
              f"{len(b.points)} | {t:.3f} s | {1e3 * t / len(b.points):.2f} ms | "
              f"{', '.join(f'{f:.4f}' for f in folds)} (located) |")
    print(f"| {labels[fastest]} | none | exact integrals | {len(br.points)} | "
          f"{t_nostab:.3f} s | {1e3 * t_nostab / len(br.points):.2f} ms | |")
    if py is None:
        print("\npyHarm: no environment (run with --setup, or --pyharm-python PATH); "
              "its rows are skipped")
        return
    ph = pyharm_curve(py)
    om_p, amp_p = np.array(ph["omega"]), np.array(ph["amplitude"])
    turns = turning_points(om_p)
    print(f"| pyHarm {ph['version']} | none | AFT, {CASE['nti']} samples | {ph['points']} | "
          f"{ph['operate_s']:.3f} s | {1e3 * ph['operate_s'] / ph['points']:.2f} ms | "
          f"{', '.join(f'{f:.4f}' for f in turns)} (nearest computed points) |")
    inside = (om_p >= CASE["w_from"]) & (om_p <= CASE["w_to"])  # pyHarm's last step overshoots
    d = curve_distance(om_p[inside], amp_p[inside], om, amp)
    print(f"\npyHarm's first run (numba compilation included): {ph['first_operate_s']:.2f} s; "
          f"its warm runs: {', '.join(f'{t:.3f}' for t in ph['warm_operate_s'])} s")
    print(f"\ndistance of pyHarm's {int(inside.sum())} points in the range from geardyn's curve "
          f"(fraction of the plot; AFT sampling of the kinked force against exact "
          f"integrals): median {np.median(d):.1e}, max {d.max():.1e}")
    ratios = ", ".join(f"{ph['operate_s'] / t:.1f}x ({labels[k].removeprefix('geardyn, ')})"
                       for k, (t, _) in runs.items())
    print(f"\ntime ratio pyHarm (no stability) / geardyn (with Floquet): {ratios}; the "
          f"command runs {labels[command_runs].removeprefix('geardyn, ')}: "
          f"{ph['operate_s'] / runs[command_runs][0]:.1f}x")


if __name__ == "__main__":
    main()
