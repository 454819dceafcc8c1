"""Start-up of the ``geardyn`` command: wall time of whole commands, and where it goes.

Usage: ``python benchmarks/bench_startup.py [--repeats N] [--quick] [--json] [--geardyn PATH]``

Each command runs in a fresh process (``subprocess``), ``--repeats`` times (default 5); the
table gives the median, min and max wall time and the median CPU time (user + sys of the
child: under load the wall time also counts the waiting for a core, the CPU time does not):

* ``geardyn --help`` (imports every subcommand module, nothing heavy);
* ``geardyn check --preset table1`` (config: pydantic; no numerics);
* ``geardyn solve --preset paper --omega 0.25`` with the figure worker (the default) and
  with ``GEARDYN_FIGURE_WORKER=0`` (the figure drawn in the process);
* ``geardyn frc --preset paper --from 0.2 --to 0.45 --out DIR --force`` twice:
  ``fresh`` into an empty folder every time (computes the curve: numba kernels loaded from
  numba's on-disk cache, the Floquet multipliers, the files with frc.png), and ``rerun``
  into the folder of the previous run (the same run: ``geardyn frc`` resumes from its
  checkpoint, so no numerics; config, output guard and all the files, frc.png included).

Then ``python -X importtime`` of ``import geardyn.cli.main`` and of the fresh frc command:
the ten top-level imports with the largest cumulative time. The script used is the
``geardyn`` console script next to ``sys.executable`` (not a pyenv shim, which adds about
0.1 s of bash), else the one on ``PATH``. The header says whether ``PYTHONDONTWRITEBYTECODE``
is set: then every geardyn module is compiled from source at every start (about 60 ms for
the frc command on the reference machine), which an installed package does not do.
"""

from __future__ import annotations

import argparse
import os
import re
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from _common import emit_json, header  # noqa: E402

FRC = ["frc", "--preset", "paper", "--from", "0.2", "--to", "0.45"]
SOLVE = ["solve", "--preset", "paper", "--omega", "0.25"]


def console_script(explicit: str | None) -> list[str]:
    """The command that runs ``geardyn``: ``explicit``, the console script of this Python,
    the one on PATH, or ``python -m geardyn.cli.main``."""
    if explicit:
        return [explicit]
    here = Path(sys.executable).with_name("geardyn")
    if here.exists():
        return [str(here)]
    found = shutil.which("geardyn")
    return [found] if found else [sys.executable, "-m", "geardyn.cli.main"]


def run_once(cmd: list[str], env: dict | None = None) -> tuple[float, float]:
    """(wall, user + sys CPU) seconds of one run of ``cmd`` (output discarded; must exit 0);
    ``env``: extra environment variables."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    proc = subprocess.run(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                          timeout=600, env={**os.environ, **(env or {})})
    wall = time.perf_counter() - t
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} exited with {proc.returncode}: {proc.stderr}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu


def timed(name: str, make_cmd, repeats: int, prepare=None, env: dict | None = None) -> dict:
    """Run ``make_cmd()`` once untimed (warm file cache, numba cache, font cache), then
    ``repeats`` times; ``prepare()`` before every run; ``env``: extra variables."""
    if prepare:
        prepare()
    run_once(make_cmd(), env)
    walls, cpus = [], []
    for _ in range(repeats):
        if prepare:
            prepare()
        w, c = run_once(make_cmd(), env)
        walls.append(w)
        cpus.append(c)
    return {"name": name, "median_s": statistics.median(walls), "min_s": min(walls),
            "max_s": max(walls), "cpu_median_s": statistics.median(cpus), "runs": walls}


_LINE = re.compile(r"import time:\s+(\d+) \|\s+(\d+) \|( *)(\S+)")


def import_times(cmd: list[str]) -> list[tuple[str, float, float]]:
    """``(module, self ms, cumulative ms)`` of the top-level imports of ``python -X importtime
    cmd``, largest cumulative first."""
    proc = subprocess.run([sys.executable, "-X", "importtime", *cmd], stdout=subprocess.DEVNULL,
                          stderr=subprocess.PIPE, text=True, timeout=600)
    rows = []
    for line in proc.stderr.splitlines():
        m = _LINE.match(line)
        if m and len(m.group(3)) == 1:  # one space after "|": imported by the program itself
            rows.append((m.group(4), int(m.group(1)) / 1e3, int(m.group(2)) / 1e3))
    return sorted(rows, key=lambda r: -r[2])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=5, help="timed runs per command (default 5)")
    ap.add_argument("--quick", action="store_true", help="3 runs per command")
    ap.add_argument("--json", action="store_true", help="also print one JSON result line")
    ap.add_argument("--geardyn", metavar="PATH", help="the geardyn executable to time")
    args = ap.parse_args(argv)
    repeats = 3 if args.quick else max(1, args.repeats)
    geardyn = console_script(args.geardyn)
    dont_write = bool(os.environ.get("PYTHONDONTWRITEBYTECODE"))
    print(header("bench_startup"))
    print(f"command: {' '.join(geardyn)}; PYTHONDONTWRITEBYTECODE "
          f"{'set (sources compiled at every start)' if dont_write else 'unset'}; "
          f"median of {repeats} runs after one untimed run")
    with tempfile.TemporaryDirectory(prefix="geardyn-bench-startup-") as tmp:
        fresh = Path(tmp) / "fresh"
        rerun = Path(tmp) / "rerun"

        def empty_fresh() -> None:
            shutil.rmtree(fresh, ignore_errors=True)

        results = [
            timed("geardyn --help", lambda: [*geardyn, "--help"], repeats),
            timed("geardyn check --preset table1",
                  lambda: [*geardyn, "check", "--preset", "table1"], repeats),
            timed("geardyn frc ... (fresh folder: computes)",
                  lambda: [*geardyn, *FRC, "--out", str(fresh), "--force"], repeats,
                  prepare=empty_fresh),
            timed("geardyn frc ... (rerun: resumes, no numerics)",
                  lambda: [*geardyn, *FRC, "--out", str(rerun), "--force"], repeats),
            timed("geardyn solve --preset paper --omega 0.25",
                  lambda: [*geardyn, *SOLVE, "--out", str(fresh), "--force"], repeats,
                  prepare=empty_fresh),
            timed("geardyn solve ... (figure in-process)",
                  lambda: [*geardyn, *SOLVE, "--out", str(fresh), "--force"], repeats,
                  prepare=empty_fresh, env={"GEARDYN_FIGURE_WORKER": "0"}),
        ]
        width = max(len(r["name"]) for r in results)
        print(f"\n{'command':<{width}}  median [s]  min [s]  max [s]  cpu [s]")
        for r in results:
            print(f"{r['name']:<{width}}  {r['median_s']:10.3f}  {r['min_s']:7.3f}  "
                  f"{r['max_s']:7.3f}  {r['cpu_median_s']:7.3f}")

        tops = {}
        empty_fresh()
        for label, cmd in (
            ("import geardyn.cli.main", ["-c", "import geardyn.cli.main"]),
            ("geardyn frc (fresh folder)",
             ["-m", "geardyn.cli.main", *FRC, "--out", str(fresh), "--force"]),
        ):
            rows = import_times(cmd)
            total = sum(r[2] for r in rows)
            tops[label] = {"total_ms": total, "top": [list(r) for r in rows[:10]]}
            print(f"\nimport time, {label}: {total:.0f} ms in top-level imports; top 10 "
                  f"(cumulative ms, self ms):")
            for mod, self_ms, cum_ms in rows[:10]:
                print(f"  {cum_ms:8.1f}  {self_ms:8.1f}  {mod}")
    if args.json:
        emit_json({"bench": "startup", "load_average": os.getloadavg()[0],
                   "dont_write_bytecode": dont_write, "repeats": repeats,
                   "commands": results, "import_time": tops})
    return 0


if __name__ == "__main__":
    sys.exit(main())
