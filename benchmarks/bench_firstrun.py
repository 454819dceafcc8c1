"""First run on a fresh clone: every command with an empty JIT cache, against the same
command with the cache it just filled.

Usage: ``python benchmarks/bench_firstrun.py [--quick] [--json] [--geardyn PATH]``

Each command runs in a fresh process twice with ``NUMBA_CACHE_DIR`` pointing at a new empty
folder: the first run compiles every numba kernel it calls (what a user's first command on a
fresh clone pays), the second loads them from that cache. ``compile [s]`` is the difference
of the two wall times: the compilation the first run paid. The issue's target: under 10 s of
compilation for every command. Each command's own work is small (a few points, a few periods)
so that the difference is the compilation. ``run.json compile_s``: what the command's own
process says it spent compiling (:mod:`geardyn.jit`; a sweep's worker processes compile on
their own, so it is smaller there). ``--quick``: four commands only.

The install compiles the kernels ahead of time (:mod:`geardyn.aot`), so a first run normally
compiles only what the extensions do not cover. ``--jit`` times an installation without them
(``GEARDYN_AOT=0``: every kernel JIT-compiled on first use, as before). The section "ahead-of-
time build" times what the install pays instead: each unit's extension built alone in a fresh
process with an empty JIT cache (``--no-build`` skips it).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from _common import emit_json, header, load_average  # noqa: E402
from bench_startup import console_script, run_once  # noqa: E402

#: (name, arguments before --out); small runs, so that the difference is the compilation
COMMANDS: list[tuple[str, list[str]]] = [
    ("solve table1 (HB, 300 harmonics)", ["solve", "--preset", "table1", "--omega", "0.3"]),
    ("solve paper (HB, 15 harmonics)", ["solve", "--preset", "paper", "--omega", "0.25"]),
    ("solve --solver shooting", ["solve", "--preset", "table1", "--omega", "0.3", "--solver",
                                 "shooting"]),
    ("frc paper", ["frc", "--preset", "paper", "--from", "0.2", "--to", "0.3"]),
    ("simulate (Newmark)", ["simulate", "--preset", "table1", "--omega", "0.3", "--periods",
                            "5"]),
    ("simulate --method exact", ["simulate", "--preset", "table1", "--omega", "0.3",
                                 "--periods", "5", "--method", "exact"]),
    ("compare", ["compare", "--preset", "paper", "--omega", "0.3"]),
    ("bifurcation (exact)", ["bifurcation", "--preset", "paper", "--param", "omega", "--from",
                             "0.3", "--to", "0.35", "--steps", "3", "--transient", "20",
                             "--record", "8", "--jobs", "1", "--no-progress"]),
    ("bifurcation (Newmark)", ["bifurcation", "--preset", "paper", "--param", "omega",
                               "--from", "0.3", "--to", "0.35", "--steps", "3", "--transient",
                               "20", "--record", "8", "--jobs", "1", "--no-progress",
                               "--integrator", "newmark"]),
    ("basins", ["basins", "--preset", "paper", "--omega", "0.3", "--grid", "3x3",
                "--transient", "20", "--record", "8", "--jobs", "1", "--no-progress"]),
    ("map", ["map", "--preset", "paper", "--param", "c0", "--from", "0.5", "--to", "1",
             "--omega-from", "0.25", "--omega-to", "0.3", "--grid", "2x2", "--curves", "fold",
             "--starts", "1", "--transient", "20", "--record", "8", "--jobs", "1",
             "--no-progress"]),
]
QUICK = ("solve table1 (HB, 300 harmonics)", "frc paper", "simulate --method exact",
         "bifurcation (exact)")


def first_and_second(geardyn: list[str], args: list[str], root: Path, jit: bool = False) -> dict:
    """Wall and CPU time of the command on an empty JIT cache, then on the cache it filled."""
    cache = Path(tempfile.mkdtemp(prefix="jit-", dir=root))
    env = {"NUMBA_CACHE_DIR": str(cache), "GEARDYN_FIGURE_WORKER": "0"}
    if jit:
        env["GEARDYN_AOT"] = "0"
    cmd = [*geardyn, *args, "--out", str(root / "out"), "--force"]
    cold, cold_cpu = run_once(cmd, env)
    told = _told_compile(root / "out")
    warm, warm_cpu = run_once(cmd, env)
    files = sum(1 for _ in cache.rglob("*.nbi"))
    return {"cold_s": cold, "warm_s": warm, "compile_s": cold - warm, "cold_cpu_s": cold_cpu,
            "warm_cpu_s": warm_cpu, "kernels_cached": files, "told_compile_s": told,
            "told_warm_s": _told_compile(root / "out")}


def _told_compile(out: Path) -> float | None:
    """``timing.compile_s`` of the run's ``run.json`` (the command process's own compilation;
    a sweep's workers compile on their own)."""
    try:
        return float(json.loads((out / "run.json").read_text())["timing"]["compile_s"])
    except (OSError, KeyError, TypeError, ValueError):
        return None


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="four commands only")
    ap.add_argument("--json", action="store_true", help="also print one JSON result line")
    ap.add_argument("--geardyn", metavar="PATH", help="the geardyn executable to time")
    ap.add_argument("--jit", action="store_true",
                    help="without the ahead-of-time kernels (GEARDYN_AOT=0)")
    ap.add_argument("--no-build", action="store_true", help="skip timing the extensions' build")
    args = ap.parse_args(argv)
    geardyn = console_script(args.geardyn)
    print(header("bench_firstrun"))
    from geardyn import aot

    built = [u for u in aot.UNITS if aot.available(u)]
    kinds = ("JIT only (GEARDYN_AOT=0)" if args.jit else
             f"ahead-of-time extensions of {', '.join(built) or 'no unit'} (the rest JIT)")
    print(f"\nkernels: {kinds}")
    rows = []
    with tempfile.TemporaryDirectory(prefix="firstrun-") as tmp:
        for name, cmd in COMMANDS:
            if args.quick and name not in QUICK:
                continue
            load0 = load_average()
            r = first_and_second(geardyn, cmd, Path(tmp), jit=args.jit)
            rows.append({"name": name, "command": "geardyn " + " ".join(cmd),
                         "load_before": load0, "load_after": load_average(), **r})
    print("\n### First run (empty JIT cache) against the second (its cache)\n")
    print("| command | first run [s] | second run [s] | compile [s] | under 10 s | "
          "run.json compile_s (first / second) | kernels cached | load before / after |")
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        told = " / ".join("-" if v is None else f"{v:.1f}"
                          for v in (r["told_compile_s"], r["told_warm_s"]))
        print(f"| {r['name']} | {r['cold_s']:.1f} | {r['warm_s']:.1f} | {r['compile_s']:.1f} "
              f"| {'yes' if r['compile_s'] < 10 else 'no'} | {told} | {r['kernels_cached']} | "
              f"{r['load_before']:.2f} / {r['load_after']:.2f} |")
    for r in rows:
        print(f"- {r['name']}: `{r['command']}`")
    worst = max(rows, key=lambda r: r["compile_s"])
    print(f"\nlargest compilation: {worst['name']}, {worst['compile_s']:.1f} s")
    builds = {} if args.no_build else build_times()
    if builds:
        print("\n### Ahead-of-time build (what the install pays; each unit alone, empty JIT "
              "cache)\n")
        print("| unit | extension | build [s] |")
        print("|---|---|---|")
        for unit, seconds in builds.items():
            print(f"| {unit} | `{aot.UNITS[unit][1]}` | {seconds:.1f} |")
        print(f"| all | | {sum(builds.values()):.1f} |")
    if args.json:
        emit_json({"bench": "firstrun", "rows": rows, "max_compile_s": worst["compile_s"],
                   "jit_only": args.jit, "aot_units": built, "build_s": builds})
    return 0


def build_times() -> dict[str, float]:
    """Seconds to build each unit's extension in a fresh process with an empty JIT cache."""
    import subprocess
    import time

    from geardyn import aot

    out = {}
    code = ("import sys, warnings; warnings.simplefilter('ignore'); "
            "from geardyn._aot_build import make_cc; make_cc(sys.argv[1], sys.argv[2]).compile()")
    for unit in aot.UNITS:
        with tempfile.TemporaryDirectory(prefix="aot-") as tmp:
            env = {**os.environ, "NUMBA_CACHE_DIR": str(Path(tmp) / "cache")}
            t = time.perf_counter()
            subprocess.run([sys.executable, "-c", code, unit, tmp], env=env, check=True,
                           capture_output=True)
            out[unit] = time.perf_counter() - t
    return out


if __name__ == "__main__":
    sys.exit(main())
