"""Run every benchmark, collect its key figures and write ``benchmarks/RESULTS.md``.

Usage: ``python benchmarks/run_all.py [--quick] [--only NAME ...] [--out PATH]``

Each benchmark runs in its own fresh process (``sys.executable benchmarks/bench_X.py``), one
after the other, with ``OPENBLAS_NUM_THREADS``, ``MKL_NUM_THREADS`` and ``OMP_NUM_THREADS`` set
to 1 (BLAS pinned to one thread from the start; the benchmarks also pin it with threadpoolctl).
Figures are collected by one of two mechanisms:

* the benchmarks that take ``--json`` (``bench_newmark``, ``bench_scaling``,
  ``bench_steady_state``, ``bench_bifurcation``, ``bench_startup`` and the step-convergence
  study ``scripts/steps_convergence.py``) print one line ``{"bench": ...}`` with their
  figures (medians of their own repeats), from which the summary and ratios are computed
  (``bench_startup``'s tables are reproduced as printed);
* the others (``bench_hb``, ``bench_frc``, ``bench_toolbox``, maintained separately) are
  read from the Markdown tables they print, reproduced verbatim.

``--quick`` passes ``--quick`` to every benchmark that has it (a smoke pass of a few minutes;
``bench_hb`` has none and runs in full). ``RESULTS.md`` gets the machine (CPU model and cores
from ``/proc/cpuinfo``), the Python, NumPy, SciPy and numba versions, and per benchmark the
command, its wall time, the load average before and after (other processes on the cores slow
every figure), the key figures with their ratios, and the full output.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(HERE))
from _common import JSON_PREFIX, load_average  # noqa: E402

#: (name, script, takes --json, takes --quick, extra arguments, timeout [s]);
#: ``bifurcation_800`` is the same sweep at the earlier step (800 per fastest period, 19 968
#: steps per base period) on 100 values, for the ratio to the current default
BENCHES = (
    ("newmark", "bench_newmark.py", True, True, [], 600),
    ("scaling", "bench_scaling.py", True, True, [], 900),
    ("hb", "bench_hb.py", False, False, [], 900),
    ("steady_state", "bench_steady_state.py", True, True, [], 1200),
    ("frc", "bench_frc.py", False, True, [], 1200),
    ("startup", "bench_startup.py", True, True, [], 900),
    # every command on an empty JIT cache against the cache it filled (tables as printed)
    ("firstrun", "bench_firstrun.py", True, True, [], 1200),
    ("bifurcation", "bench_bifurcation.py", True, True, [], 900),
    ("bifurcation_800", "bench_bifurcation.py", True, True,
     ["--steps-per-period", "19968", "--no-target"], 900),
    ("steps_convergence", "../scripts/steps_convergence.py", True, True, [], 900),
    ("toolbox", "bench_toolbox.py", False, False, [], 1800),
    # exact integrator and shooting vs Newmark and HB (tables as printed)
    ("exact", "bench_exact.py", True, True, [], 1800),
    # the 100 x 100 chart itself (--full), not only its extrapolation
    ("maps", "bench_maps.py", True, True, ["--full"], 1800),
)

PINNED_ENV = {"OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}


# ---- machine -------------------------------------------------------------------------------


def machine() -> dict:
    info: dict = {"cpu": platform.processor() or platform.machine(), "logical_cpus": 0,
                  "physical_cores": None, "mhz": None}
    cores = set()
    try:
        with open("/proc/cpuinfo") as f:
            phys = core = None
            for line in f:
                key, _, val = line.partition(":")
                key, val = key.strip(), val.strip()
                if key == "model name":
                    info["cpu"] = val
                elif key == "processor":
                    info["logical_cpus"] += 1
                elif key == "cpu MHz" and info["mhz"] is None:
                    info["mhz"] = float(val)
                elif key == "physical id":
                    phys = val
                elif key == "core id":
                    core = val
                    cores.add((phys, core))
    except OSError:
        info["logical_cpus"] = os.cpu_count() or 0
    info["physical_cores"] = len(cores) or None
    import numba
    import numpy
    import scipy

    info.update(python=platform.python_version(), numpy=numpy.__version__,
                scipy=scipy.__version__, numba=numba.__version__,
                platform=platform.platform())
    return info


# ---- running -------------------------------------------------------------------------------


def run_bench(name: str, script: str, json_flag: bool, quick_flag: bool, extra: list[str],
              timeout: float, quick: bool) -> dict:
    cmd = [sys.executable, str((HERE / script).resolve())]
    if json_flag:
        cmd.append("--json")
    cmd += extra
    if quick and quick_flag:
        cmd.append("--quick")
    env = {**os.environ, **PINNED_ENV}
    env["PYTHONPATH"] = str(ROOT / "src") + os.pathsep + env.get("PYTHONPATH", "")
    shown = "python " + " ".join(str(Path(c).relative_to(ROOT)) if c.startswith(str(ROOT))
                                 else c for c in cmd[1:])
    print(f"[run_all] {shown}  (load {load_average():.2f})", flush=True)
    load0 = load_average()
    t0 = time.perf_counter()
    try:
        proc = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True,
                              timeout=timeout)
        rc, out, err = proc.returncode, proc.stdout, proc.stderr
    except subprocess.TimeoutExpired as e:
        rc = -1
        out = e.stdout.decode() if isinstance(e.stdout, bytes) else (e.stdout or "")
        err = f"timed out after {timeout:.0f} s"
    wall = time.perf_counter() - t0
    data = None
    text_lines = []
    for line in out.splitlines():
        if line.startswith(JSON_PREFIX):
            data = json.loads(line)
        else:
            text_lines.append(line)
    print(f"[run_all]   {name}: exit {rc}, {wall:.1f} s", flush=True)
    return {"name": name, "command": shown, "rc": rc, "wall_s": wall, "load_before": load0,
            "load_after": load_average(), "data": data, "text": "\n".join(text_lines).strip(),
            "stderr": err.strip()[-2000:]}


# ---- summaries -----------------------------------------------------------------------------


def markdown_tables(text: str) -> list[list[str]]:
    """The Markdown tables of ``text`` (each a list of its lines)."""
    tables, cur = [], []
    for line in text.splitlines():
        if line.startswith("|"):
            cur.append(line)
        elif cur:
            tables.append(cur)
            cur = []
    if cur:
        tables.append(cur)
    return tables


def _f(x: float | None, fmt: str = ".3g") -> str:
    return "" if x is None else format(x, fmt)


def summary_newmark(d: dict) -> list[str]:
    ref = d["reference"]
    out = ["| case | kernel | M steps/s | ns/step | flops/step | GFLOP/s | fraction of "
           "reference | ns/step / FMA latency |", "|---|---|---|---|---|---|---|---|"]
    for r in d["rows"]:
        out.append(f"| {r['label']} | {r['kernel']} | {r['steps_per_s'] / 1e6:.1f} | "
                   f"{r['ns_per_step']:.2f} | {r['flops_per_step']:.0f} | {r['gflops']:.2f} | "
                   f"{r['fraction_of_reference']:.2f} | {r['fma_latencies_per_step']:.1f} |")
    rows = d["rows"]
    out += ["", f"- machine references: dependent FMA latency {ref['fma_latency_ns']:.3f} ns; "
            f"the scalar step without contact logic ({ref['linear_flops_per_step']} flops) "
            f"{ref['linear_ns_per_step']:.2f} ns/step",
            f"- ratio generic / scalar kernel (seed pair, f0 > 0): "
            f"{rows[1]['ns_per_step'] / rows[0]['ns_per_step']:.2f}x slower"]
    jit = [r for r in rows if r.get("build") == "JIT" and "(JIT)" in r["kernel"]]
    if jit and rows[0].get("build") != "JIT":
        out.append(f"- the scalar kernel compiled ahead of time against JIT (seed pair, same "
                   f"run): {rows[0]['ns_per_step'] / jit[0]['ns_per_step']:.2f}x the time")
    return out


def summary_scaling(d: dict) -> list[str]:
    out = ["HB cost per Newton iteration vs harmonics (2-DOF chain, exact segments):", "",
           "| H | per iteration [ms] | solve [ms] | slope |", "|---|---|---|---|"]
    for r in d["harmonics"]:
        out.append(f"| {r['H']} | {r['per_iteration_s'] * 1e3:.3f} | {r['time_s'] * 1e3:.2f} "
                   f"| {_f(r['slope'], '.2f')} |")
    h = d["harmonics"]
    out += ["", f"- ratio H = {h[-1]['H']} / H = {h[0]['H']}: "
            f"{h[-1]['per_iteration_s'] / h[0]['per_iteration_s']:.0f}x per iteration", "",
            "HB cost per Newton iteration vs DOFs (H = 10):", "",
            "| n | elements | per iteration [ms] | slope |", "|---|---|---|---|"]
    for r in d["dofs"]:
        out.append(f"| {r['n']} | {r['n_elements']} | {r['per_iteration_s'] * 1e3:.3f} | "
                   f"{_f(r['slope'], '.2f')} |")
    out.append("")
    for el in ("one", "all"):
        sub = [r for r in d["dofs"] if r["elements"] == el]
        out.append(f"- ratio n = {sub[-1]['n']} / n = {sub[0]['n']} ({el} element"
                   f"{'s' if el == 'all' else ''}): "
                   f"{sub[-1]['per_iteration_s'] / sub[0]['per_iteration_s']:.0f}x")
    out += ["", "AFT vs exact segments (H = 20):", "",
            "| method | samples | time / exact | per iteration / exact | coefficient error |",
            "|---|---|---|---|---|"]
    for r in d["aft"]:
        out.append(f"| {r['method']} | {r['samples'] or ''} | {r['ratio_to_exact']:.2f} | "
                   f"{r['ratio_per_iteration']:.2f} | {r['rel_error']:.1e} |")
    return out


def summary_steady_state(d: dict) -> list[str]:
    out = ["Time to the periodic steady state at equal accuracy (IHBM cold start from the static "
           "state; IHBM from the solution at a 1 % higher frequency, as a continuation step; "
           "Newmark from rest until the Poincare map settles), against shaft damping ct:", "",
           "| f0 | ct [N m s/rad] | IHBM harmonics | IHBM cold | IHBM warm | Newmark periods | "
           "Newmark | Newmark / IHBM cold | Newmark / IHBM warm | Newmark / IHBM cold (CLI "
           "defaults) |", "|---|---|---|---|---|---|---|---|---|---|"]
    for r in d["rows"]:
        out.append(f"| {r['f0']:g} | {r['ct']:g} | {r['hb_N']} | {r['hb_s'] * 1e3:.3g} ms | "
                   f"{r['warm_s'] * 1e3:.3g} ms | {r['nm_periods']} | {r['nm_s'] * 1e3:.3g} ms "
                   f"| {r['ratio']:.3g} | {r['nm_s'] / r['warm_s']:.3g} | "
                   f"{r['ratio_defaults']:.3g} |")
    for s in d.get("skipped", []):
        out.append(f"| {s['f0']:g} | {s['ct']:g} | not run (--full) | | | | | | | |")
    return out


def summary_bifurcation(d: dict) -> list[str]:
    steps = (f"{d['steps_per_period']} Newmark steps per base period"
             if d.get("integrator", "newmark") == "newmark" else "exact integrator")
    out = [f"GearPair() at omega = {d['omega']}, {steps}, "
           f"{d['periods_per_value']} base periods per value, every one integrated", "",
           "| run | workers | values | wall [s], median (min) | periods/s/core | M steps/s/core "
           "| speedup vs 1 worker | CPU [s] | periods per CPU s |",
           "|---|---|---|---|---|---|---|---|---|"]
    for r in d["rows"]:
        pc = r.get("periods_per_cpu_s")
        out.append(f"| {r['run']} | {r['workers']} | {r['values']} | {r['wall_s']:.2f} "
                   f"({r.get('wall_min_s', r['wall_s']):.2f}) | "
                   f"{r['periods_per_s_per_core']:.0f} | {r['msteps_per_s_per_core']:.1f} | "
                   f"{r['speedup_vs_1_worker']:.2f} | {r.get('cpu_s', 0):.2f} | "
                   f"{'' if pc is None else f'{pc:.0f}'} |")
    if d.get("target"):
        t0 = d["target"][0]
        out += ["", f"The target side by side: {t0['values']} values x (300 + 100) base periods "
                f"on {t0['workers']} workers (median of {d['repeats']})", "",
                "| integrator | transient | wall [s], median (min) | base periods integrated "
                "| Newmark / exact |", "|---|---|---|---|---|"]
        by = {(t["integrator"], t["transient"]): t for t in d["target"]}
        for t in d["target"]:
            ex = by[("exact", t["transient"])]
            ratio = t["wall_s"] / ex["wall_s"] if t["integrator"] == "newmark" else 1.0
            out.append(f"| {t['integrator']} | {t['transient']} | {t['wall_s']:.2f} "
                       f"({t['wall_min_s']:.2f}) | {t['periods_integrated']:.0f} | "
                       f"{ratio:.2f} |")
        out += ["", f"- issue 11: exact {d['target_wall_s']:.2f} s with the default (target: "
                f"under 3 s), {d['target_ratio_settled']:.2f}x faster than Newmark with the "
                f"default and {d['target_ratio_full']:.2f}x with every period (target: 4x)"]
    return out


def summary_convergence(d: dict) -> list[str]:
    out = [f"Accuracy of the Poincare recording against steps per fastest period (compared with "
           f"{d['finest']}; justifies the 400 default of `geardyn.analysis.poincare`):", "",
           "| case | steps/fastest period | N per base period | motion | lambda T "
           "| diff / ptp(q) | wall [s] |", "|---|---|---|---|---|---|---|"]
    for r in d["rows"]:
        out.append(f"| {r['case']} | {r['per_fastest']} | {r['steps_per_period']} | "
                   f"{r['motion']} | {r['lyapunov_per_period']:.5g} | "
                   f"{r['poincare_rel_diff']:.1e} ({r['diff_kind']}) | {r['wall']:.2f} |")
    return out


SUMMARIES = {"steps_convergence": summary_convergence, "newmark": summary_newmark,
             "scaling": summary_scaling, "steady_state": summary_steady_state,
             "bifurcation": summary_bifurcation}


def write_results(path: Path, mach: dict, results: list[dict], quick: bool,
                  total: float) -> None:
    now = _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%d %H:%M UTC")
    lines = ["# Benchmark results", "",
             f"Generated by `python benchmarks/run_all.py{' --quick' if quick else ''}` on "
             f"{now} in {total / 60:.1f} min. Every figure is from that run on this machine; "
             f"times are medians of each benchmark's own repeats (stated in its output). The "
             f"load average (1 min) before and after each benchmark is given: other processes "
             f"on the cores slow every figure.", "",
             "## Machine", "",
             f"- CPU: {mach['cpu']}, {mach['logical_cpus']} logical CPUs"
             + (f" ({mach['physical_cores']} physical cores)" if mach["physical_cores"] else "")
             + (f", {mach['mhz']:.0f} MHz" if mach["mhz"] else ""),
             f"- {mach['platform']}",
             f"- Python {mach['python']}, NumPy {mach['numpy']}, SciPy {mach['scipy']}, "
             f"numba {mach['numba']}",
             f"- BLAS pinned to one thread ({', '.join(f'{k}=1' for k in PINNED_ENV)}, and "
             f"threadpoolctl inside the benchmarks)", "",
             "## Summary", "",
             "| benchmark | command | exit | wall [s] | load before / after |",
             "|---|---|---|---|---|"]
    for r in results:
        lines.append(f"| {r['name']} | `{r['command']}` | {r['rc']} | {r['wall_s']:.1f} | "
                     f"{r['load_before']:.2f} / {r['load_after']:.2f} |")
    by = {r["name"]: r["data"] for r in results if r["data"]}
    if "bifurcation" in by and "bifurcation_800" in by:
        new, old = by["bifurcation"]["rows"], by["bifurcation_800"]["rows"]
        per_value = [(o["wall_s"] / o["values"]) / (n["wall_s"] / n["values"])
                     for n, o in zip(new, old, strict=True)]
        lines += ["", "Bifurcation sweep, recording default "
                  f"({by['bifurcation']['steps_per_period']} steps per base period) against the "
                  f"earlier step ({by['bifurcation_800']['steps_per_period']}): time per value "
                  "faster by " + ", ".join(f"{x:.2f}x ({n['run']})"
                                           for x, n in zip(per_value, new, strict=True)) + "."]
    for r in results:
        lines += ["", f"## {r['name']}", "", f"`{r['command']}` (exit {r['rc']}, "
                  f"{r['wall_s']:.1f} s, load {r['load_before']:.2f} / {r['load_after']:.2f})",
                  ""]
        if r["rc"] != 0:
            lines += ["Failed:", "", "```", r["stderr"] or "(no stderr)", "```", ""]
        kind = (r["data"] or {}).get("bench")
        if kind in SUMMARIES:
            try:
                lines += ["### Key figures", ""] + SUMMARIES[kind](r["data"]) + [""]
            except (KeyError, IndexError, TypeError, ZeroDivisionError) as e:
                lines += [f"(summary failed: {e!r})", ""]
        elif r["text"]:
            tables = markdown_tables(r["text"])
            if tables:
                lines += ["### Key figures (tables as printed)", ""]
                for t in tables:
                    lines += t + [""]
        lines += ["<details><summary>full output</summary>", "", "```", r["text"], "```", "",
                  "</details>"]
    path.write_text("\n".join(lines).rstrip() + "\n")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="a fast pass (--quick everywhere)")
    ap.add_argument("--only", nargs="*", default=None, help="benchmark names to run")
    ap.add_argument("--out", type=Path, default=HERE / "RESULTS.md")
    args = ap.parse_args()
    mach = machine()
    t0 = time.perf_counter()
    results = []
    for name, script, js, qk, extra, timeout in BENCHES:
        if args.only and name not in args.only:
            continue
        results.append(run_bench(name, script, js, qk, extra, timeout, args.quick))
    total = time.perf_counter() - t0
    write_results(args.out, mach, results, args.quick, total)
    print(f"[run_all] wrote {args.out} ({total / 60:.1f} min)")
    failed = [r["name"] for r in results if r["rc"] != 0]
    if failed:
        print(f"[run_all] failed: {', '.join(failed)}", file=sys.stderr)
        sys.exit(1)


if __name__ == "__main__":
    main()
