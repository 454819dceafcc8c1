"""Amplitude-frequency curves: computation time, whole-command time, and two baselines.

1. The issue's case: a 2-DOF gear pair (Table 1 with f0 = 0, ct1 = ct2 = 50 N m s/rad,
   e0 = 0.1, J2 = 0.1 kg m^2: asymmetric, so both torsional modes resonate) with the mesh
   engaged at the ends of the range, omega 0.05..0.6, 15 harmonics, Floquet stability at
   every point: points and computation seconds (median of 5) on the compiled kernels
   (once compiled) and on the NumPy kernels (what a command runs for up to 31 harmonics, which
   spares it numba's start-up), and the wall time of the whole ``geardyn frc``
   command in a fresh process (min and median of 5) with and without the figure worker and
   on either kernel set, with a start-up breakdown.
2. A "textbook" harmonic balance, the way a script without continuation does it (the
   comparison with an established toolbox, pyHarm, is ``bench_toolbox.py``):
   ``scipy.optimize.fsolve`` on the AFT residual with a
   finite-difference Jacobian, no continuation (each point starts from the previous
   solution), the same harmonics and the same frequencies as the continuation points; no
   stability. Reports the largest amplitude difference and the time ratio.
3. The continued curve with stability vs a brute-force up-and-down Newmark sweep at the same
   frequency resolution (150 base periods per frequency, 140 transient, the state carried
   over); both find the jumps.

4. Table 1 as printed (torque fluctuation f0 = 1: the base frequency is the rotation, the
   mesh its 20th harmonic), omega 0.1..0.6 with the CLI's default 300 harmonics (15 per mesh
   harmonic) and Floquet stability: points, seconds, per point; the structured solves
   preconditioned by a reference point's factorisation (the default) against direct
   factorisations at every solve (the method before), with the largest difference between
   the two curves.

Run: ``python benchmarks/bench_frc.py`` (Markdown tables on stdout; ``--quick`` skips 3).
"""

from __future__ import annotations

import shutil
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np
from threadpoolctl import threadpool_limits

import geardyn as g
from geardyn.continuation.frc import frequency_response

ISSUE_SETS = {"f0": 0.0, "ct1": 50.0, "ct2": 50.0, "e0": 0.1, "J2": 0.1}
ISSUE_RANGE = (0.05, 0.6)
HARMONICS = 15


def timed(fn, repeats=3):
    ts, out = [], None
    for _ in range(repeats):
        t = time.perf_counter()
        out = fn()
        ts.append(time.perf_counter() - t)
    return statistics.median(ts), out


def _console_script() -> list[str]:
    """The installed ``geardyn`` script of this Python (the figure worker needs it: only the
    console script forks one), else ``python -m geardyn.cli.main``."""
    from pathlib import Path

    exe = Path(sys.executable).with_name("geardyn")
    return [str(exe)] if exe.exists() else [sys.executable, "-m", "geardyn.cli.main"]


def command_wall_time(repeats: int = 5, env: dict | None = None) -> tuple[float, float, str]:
    """Min and median wall time of ``geardyn frc`` for the issue's case in a fresh process
    (``env``: extra environment variables)."""
    import os

    argv = ["frc", "--preset", "table1", "--from", str(ISSUE_RANGE[0]), "--to",
            str(ISSUE_RANGE[1]), "--harmonics", str(HARMONICS)]
    for k, v in ISSUE_SETS.items():
        argv += ["--set", f"{k}={v}"]
    full_env = {k: v for k, v in os.environ.items()
                if k not in ("GEARDYN_KERNELS", "GEARDYN_FIGURE_WORKER")} | (env or {})
    walls, line = [], ""
    subprocess.run([*_console_script(), "--help"], capture_output=True, check=True)
    for _ in range(repeats):
        out = tempfile.mkdtemp(prefix="bench_frc.")
        try:
            t = time.perf_counter()
            r = subprocess.run([*_console_script(), *argv, "--out", out], env=full_env,
                               capture_output=True, text=True, check=True)
            walls.append(time.perf_counter() - t)
            line = r.stdout.splitlines()[0]
        finally:
            shutil.rmtree(out, ignore_errors=True)
    return min(walls), statistics.median(walls), line


#: the commit that resolved issue 4 (its RESULTS.md: the command at 0.69/0.73 s min/median
#: on the machine of that day)
ISSUE4_COMMIT = "9fc1e97"


def _launcher(src: str, folder: str) -> list[str]:
    """A console script for the package in ``src`` (the figure worker needs one)."""
    import os

    exe = os.path.join(folder, "geardyn")
    with open(exe, "w") as fh:
        fh.write(f"#!{sys.executable}\nimport sys\nsys.path.insert(0, {src!r})\n"
                 "from geardyn.cli.main import entry\nentry()\n")
    os.chmod(exe, 0o755)
    return [exe]


def against_issue4(repeats: int = 9) -> tuple[dict[str, list[float]], str] | None:
    """The whole command of today against the issue-4 command (``git archive`` of
    :data:`ISSUE4_COMMIT`), alternating in fresh processes on this machine; ``None`` without
    the git history."""
    import os
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    tmp = tempfile.mkdtemp(prefix="bench_frc_issue4.")
    try:
        arch = subprocess.run(["git", "-C", str(root), "archive", ISSUE4_COMMIT, "src"],
                              capture_output=True)
        if arch.returncode != 0:
            return None
        subprocess.run(["tar", "-x", "-C", tmp], input=arch.stdout, check=True)
        argv = ["frc", "--preset", "table1", "--from", str(ISSUE_RANGE[0]), "--to",
                str(ISSUE_RANGE[1]), "--harmonics", str(HARMONICS)]
        for k, v in ISSUE_SETS.items():
            argv += ["--set", f"{k}={v}"]
        env = {k: v for k, v in os.environ.items()
               if k not in ("GEARDYN_KERNELS", "GEARDYN_FIGURE_WORKER", "PYTHONPATH")}
        os.makedirs(os.path.join(tmp, "old"))
        os.makedirs(os.path.join(tmp, "new"))
        runs = {f"issue 4 ({ISSUE4_COMMIT})": _launcher(os.path.join(tmp, "src"),
                                                        os.path.join(tmp, "old")),
                "today": _launcher(str(root / "src"), os.path.join(tmp, "new"))}
        walls: dict[str, list[float]] = {k: [] for k in runs}
        for i in range(repeats + 1):  # the first round is untimed (bytecode, page cache)
            for name, exe in runs.items():
                out = tempfile.mkdtemp(dir=tmp)
                t = time.perf_counter()
                subprocess.run([*exe, *argv, "--out", out], env=env, capture_output=True,
                               check=True)
                if i:
                    walls[name].append(time.perf_counter() - t)
                shutil.rmtree(out, ignore_errors=True)
        return walls, " ".join(argv)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def import_breakdown() -> list[tuple[str, float]]:
    """Fresh-process wall time of the pieces the command needs (min of 3 each)."""
    steps = [("python -c pass", "pass"),
             ("import numpy", "import numpy"),
             ("import geardyn.cli.main", "import geardyn.cli.main"),
             ("config (pydantic)", "import geardyn.io.config"),
             ("NumPy kernels (what a command runs up to 31 harmonics)",
              "import geardyn.harmonic._kernels_np"),
             ("kernels compiled ahead of time, first call",
              "import numpy as np; from geardyn import aot; k = aot.kernels('hb'); "
              "k.to_complex(np.ones(3))"),
            ("numba kernels, first call (cache)",
              "import numpy as np; from geardyn.harmonic import _kernels as k; "
              "a = np.eye(3); k.bordered_solve(a, np.ones(3), np.ones(3), 1.0, np.ones(4))"),
             ("matplotlib Figure + Agg", "import matplotlib.figure, "
              "matplotlib.backends.backend_agg"),
             ("xarray (no longer imported by frc)", "import xarray")]
    out = []
    for name, code in steps:
        ts = []
        for _ in range(3):
            t = time.perf_counter()
            subprocess.run([sys.executable, "-c", code], check=True)
            ts.append(time.perf_counter() - t)
        out.append((name, min(ts)))
    return out


def textbook_sweep(system, lams, n_harmonics):
    """fsolve (finite-difference Jacobian) on the AFT residual at each ``lam`` in turn, from
    the last converged solution (on failure once more from the static state). Returns the
    amplitudes (NaN where it failed) and the number of converged points."""
    from scipy.optimize import fsolve

    from geardyn.harmonic.basis import HarmonicBasis
    from geardyn.harmonic.newton import HBOptions
    from geardyn.harmonic.residual import HBProblem
    from geardyn.harmonic.solution import PeriodicSolution

    basis = HarmonicBasis(n_harmonics)
    hb = HBProblem(system, basis, method="aft")
    start = g.solve_periodic(system, float(lams[0]), basis, HBOptions(method="aft"))
    static = start.coefficients.copy()
    static[:, 1:] = 0.0  # the mean only
    static = static.ravel()
    good = start.coefficients.ravel().copy()
    amps, converged = [], 0
    for lam in lams:
        for guess in (good, static):
            A = fsolve(lambda a, lam=lam: hb.residual(a, lam), guess, xtol=1e-12)
            if np.max(np.abs(hb.residual(A, lam))) <= 1e-9 * hb.scale(A, lam):
                break
        else:
            amps.append(np.nan)
            continue
        good, converged = A, converged + 1
        sol = PeriodicSolution(system, float(lam), basis, hb.split(A).copy(), True, 0, 0.0,
                               "aft")
        amps.append(sol.amplitude())
    return np.array(amps), converged


def _issue_curve(kernels_choice: str):
    """Compute times (median of 5, after a warm-up) of the issue's curve on one kernel set
    (``aot``: compiled ahead of time, ``jit``: the same JIT-compiled, ``numpy``), with and
    without Floquet stability; the branch (``None``: no extension installed)."""
    from _common import hb_kernels

    with threadpool_limits(1), hb_kernels(kernels_choice) as present:
        if not present:
            return None
        gs = g.GearPair(**ISSUE_SETS).to_system()
        Wa, Wb = gs.base_frequency(ISSUE_RANGE[0]), gs.base_frequency(ISSUE_RANGE[1])
        frequency_response(gs.system, Wa, Wb, HARMONICS)  # compile / load the kernels
        t_hb, br = timed(lambda: frequency_response(gs.system, Wa, Wb, HARMONICS), 5)
        t_nostab, _ = timed(lambda: frequency_response(gs.system, Wa, Wb, HARMONICS,
                                                       stability=False), 5)
    return gs, t_hb, t_nostab, br


def main() -> None:
    quick = "--quick" in sys.argv
    runs = {name: _issue_curve(name) for name in ("aot", "jit", "numpy")}
    runs = {k: v for k, v in runs.items() if v is not None}
    gs, t_hb, t_nostab, br = runs["aot" if "aot" in runs else "jit"]
    amp = br.amplitude()
    peaks = [gs.omega_from_base(br.lam[j]) for j in range(1, amp.size - 1)
             if amp[j] > amp[j - 1] and amp[j] > amp[j + 1]]
    regimes = sorted({p.solution.impact(0).regime for p in br.points})
    amp_np = runs["numpy"][3].amplitude()
    same_curve = amp_np.size == amp.size and float(np.max(np.abs(amp_np - amp))) < 1e-9
    print("## issue case: 2-DOF gear pair, both resonances, 15 harmonics\n")
    print("| kernels | points | harmonics | compute (with Floquet) | compute (no stability) | "
          "peaks (omega) | impact regimes |")
    print("|---|---|---|---|---|---|---|")
    labels = {"aot": "compiled ahead of time (what a command runs)",
              "jit": "JIT-compiled (numba), once compiled",
              "numpy": "NumPy (what a command runs up to 31 harmonics without the extension)"}
    for name, (_, th, tn, b) in runs.items():
        label = labels[name]
        print(f"| {label} | {len(b.points)} | {HARMONICS} | {th:.3f} s | {tn:.3f} s | "
              f"{', '.join(f'{p:.3f}' for p in peaks)} | {', '.join(regimes)} |")
    print(f"\nthe two kernel sets trace the same curve (amplitudes within 1e-9): {same_curve}\n")
    print("| whole `geardyn frc` command (fresh process, 5 runs) | min | median |")
    print("|---|---|---|")
    line = ""
    for label, env in (("default (auto: compiled ahead of time), figure worker", {}),
                       ("default, figure drawn in-process", {"GEARDYN_FIGURE_WORKER": "0"}),
                       ("NumPy kernels, figure worker", {"GEARDYN_KERNELS": "numpy"}),
                       ("without the extension (GEARDYN_AOT=0: auto = NumPy), figure worker",
                        {"GEARDYN_AOT": "0"}),
                       ("JIT kernels (GEARDYN_AOT=0, numba start-up), figure worker",
                        {"GEARDYN_KERNELS": "numba", "GEARDYN_AOT": "0"})):
        lo, med, line = command_wall_time(env=env)
        print(f"| {label} | {lo:.2f} s | {med:.2f} s |")
    print(f"\ncommand output: `{line}`\n")
    side = against_issue4()
    if side is None:
        print("(the issue-4 command: no git history here, skipped)\n")
    else:
        walls, args = side
        print("| whole command, alternating in fresh processes (9 runs each) | min | median | "
              "median / issue 4 |")
        print("|---|---|---|---|")
        ref = statistics.median(next(iter(walls.values())))
        for name, w in walls.items():
            print(f"| {name} | {min(w):.2f} s | {statistics.median(w):.2f} s | "
                  f"{statistics.median(w) / ref:.2f} |")
        print(f"\n`geardyn {args}`, each with its own defaults (the figure worker; "
              "issue 4 on the NumPy kernels, today on the kernels compiled ahead of time where "
              "installed)\n")
    print("| start-up piece (fresh process) | wall |")
    print("|---|---|")
    for name, t in import_breakdown():
        print(f"| {name} | {t:.2f} s |")

    # -- textbook HB baseline --------------------------------------------------------------
    with threadpool_limits(1):  # against the compiled curve: the fastest geardyn has
        lams = br.lam
        t_tb, (amps, converged) = timed(lambda: textbook_sweep(gs.system, lams, HARMONICS), 1)
    ok = np.isfinite(amps)
    diff = np.abs(amps[ok] - amp[ok])
    same = diff < 1e-2 * np.max(amp)  # on the same branch (elsewhere it jumped to another)
    print("\n## textbook HB (fsolve + FD Jacobian on the AFT residual, no continuation) vs "
          "geardyn (exact IHBM + continuation + Floquet)\n")
    print("| points | geardyn (with Floquet) | textbook (no stability) | ratio | "
          "textbook converged | on the same branch | max amplitude diff there |")
    print("|---|---|---|---|---|---|---|")
    print(f"| {lams.size} | {t_hb:.3f} s | {t_tb:.2f} s | {t_tb / t_hb:.0f}x | "
          f"{converged} | {int(same.sum())} | {diff[same].max():.2e} |")
    print("\n(same frequencies as the continuation points, same harmonics; without "
          "continuation the sweep cannot follow the curve through its folds and lands on "
          "another branch there; the difference on the same branch is the AFT sampling error "
          "of the kinked dead zone vs the exact integrals)")
    _torque_fluctuation_table()
    if quick:
        return
    _sweep_table()


F0_RANGE = (0.1, 0.6)
F0_HARMONICS = 300


def _torque_fluctuation_table() -> None:
    import scipy.linalg  # noqa: F401 - its BLAS loaded before the thread limit, so covered

    from geardyn.continuation.driver import Continuation

    gs = g.preset("table1").to_system()
    Wa, Wb = gs.base_frequency(F0_RANGE[0]), gs.base_frequency(F0_RANGE[1])
    rows, branches = [], {}
    with threadpool_limits(1):
        frequency_response(gs.system, Wa, gs.base_frequency(F0_RANGE[0] + 0.005), F0_HARMONICS)
        for name in ("preconditioned (default)", "direct factorisations (before)"):
            anchored = Continuation._anchored
            if name.startswith("direct"):
                Continuation._anchored = lambda self: False
            try:
                t, br = timed(lambda: frequency_response(gs.system, Wa, Wb, F0_HARMONICS), 1)
            finally:
                Continuation._anchored = anchored
            branches[name] = br
            unstable = int(np.sum(~br.stable()))
            rows.append((name, len(br.points), F0_HARMONICS, f"{t:.2f} s",
                         f"{1e3 * t / len(br.points):.1f} ms", unstable, br.stop_reason))
    a, b = branches.values()
    n = min(len(a.points), len(b.points))
    pairs = list(zip(a.points[:n], b.points[:n], strict=True))
    dA = max(float(np.max(np.abs(p.A - q.A))) for p, q in pairs)
    scale = max(float(np.max(np.abs(q.A))) for q in b.points)
    dmu = max(abs(p.stability.max_modulus - q.stability.max_modulus)
              for p, q in pairs)
    print("\n## Table 1 with torque fluctuation (f0 = 1), omega 0.1..0.6, with Floquet\n")
    print("| solves | points | harmonics | compute | per point | unstable points | "
          "stop |")
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        print("| " + " | ".join(str(c) for c in r) + " |")
    print(f"\nlargest difference between the two curves: coefficients {dA / scale:.1e} "
          f"(relative), largest multiplier modulus {dmu:.1e}")


def _sweep_table() -> None:
    from geardyn.analysis.frequency_sweep import frequency_sweep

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
    print("\n## continuation vs brute-force Newmark sweep\n")
    print("| case | HB points (with Floquet) | HB time | sweep frequencies (up+down) | "
          "sweep time | ratio | folds (omega) | sweep jumps (omega) |")
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        print("| " + " | ".join(str(c) for c in r) + " |")


if __name__ == "__main__":
    main()
