"""``geardyn paper``: reproduce the seed's Figs. 3-7 and its timing claim, with a report."""

from __future__ import annotations

import argparse
import sys

from geardyn.cli import common

NAME = "paper"
HELP = "reproduce the seed paper (Figs. 3-7, timing) and write report.md/report.html"
DESCRIPTION = """\
Run every computation behind the seed's results and write to --out DIR:
  fig3_waveform/, fig3_table1/  IHBM vs Newmark waveforms (geardyn compare), preset paper
                                and Table 1 as printed
  timing/                       IHBM vs Newmark time to the steady state at equal accuracy
                                (timing.json, timing.csv, timing.png), against the seed's
                                13.51 s vs 78.84 s
  fig4_backlash/, fig4_table1/  amplitude-frequency curves with and without backlash
                                (geardyn frc --compare-linear)
  fig4_poincare/                up-sweeps of time integration against omega with the HB
                                branch overlaid (geardyn bifurcation --hb): the jumps
  fig5a_c0/, fig6a_e0/, fig7a_f0/  Poincare bifurcation diagrams (geardyn bifurcation)
  fig5b_c0/, fig6b_e0/          three amplitude-frequency curves each (frc --family)
  fig7b_f0/                     three curves by shooting continuation of the exact orbits
                                (frc --solver shooting): folds and unstable branches
  fig7b_sweep/                  the same three by up/down Newmark sweeps (sweep.csv/png)
  fig5a_map_c0/ ... fig7b_map_f0/  the regime charts and fold curves behind Figs. 5-7
                                over (omega, parameter) (geardyn map)
  report.md, report.html        the choices made where the seed is silent, a claim-by-claim
                                table with verdicts decided by stated rules, the timing,
                                every figure (report.html embeds them: no network needed)
  paper.json, logs/             the state of every stage, each stage's console output
Order: with two or more jobs, first the kernels of every stage, compiled (first run on a
machine) or loaded on both cores; the timing stage, alone (it measures); then the serial
stages (compare, frc, and the maps that trace fold curves) one after another in a side
process while the others (bifurcation, regime charts, sweep) run on the worker pool.
Each sub-folder is an ordinary geardyn run folder (CSV, netCDF, config.toml, run.json)
that 'geardyn plot' can redraw. Units: omega = w1/w0 (dimensionless), c0, e0, f0
dimensionless, amplitudes of q = x1 - x2 dimensionless, times in seconds. Progress is
printed per stage; a rerun on the same DIR skips finished stages and resumes interrupted
ones. A failed stage is reported (exit status 3) without stopping the others. --quick:
coarse resolution (fewer values, periods, points; looser timing target), same model and
operating points. The gear parameters of the presets used (paper, table1) are listed below."""

EPILOG = common.parameter_help()


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--quick", action="store_true",
                        help="coarse version (well under a minute): fewer bifurcation values "
                        "and periods, shorter curves, timing at error 1e-4 instead of 1e-6")
    parser.add_argument("--jobs", metavar="J", type=common.positive_int,
                        help="worker processes of the parallel stages (default: every core; "
                        "with 2 or more, the serial stages run beside them in one more "
                        "process); results do not depend on it")
    common.add_debug_option(parser)
    common.add_output_options(parser)


def run(args: argparse.Namespace) -> int:
    import time

    from geardyn.io.store import command_line
    from geardyn.paper import PaperSettings, stages
    from geardyn.paper.run import run_paper

    settings = PaperSettings(quick=args.quick, jobs=args.jobs)
    # the plan is the identity: a folder made by another plan is refused without --force
    plan = [list(s.argv) for s in stages(PaperSettings(quick=args.quick))]
    out = common.open_output(args, NAME, {"settings": settings.identity(), "stages": plan})
    t0 = time.perf_counter()

    def echo(text: str) -> None:
        print(f"paper: {text}", file=sys.stderr, flush=True)

    with out.guard():
        state = run_paper(out.path, settings, force=args.force, echo=echo,
                          command_line=command_line(args.argv))
        for name in ("report.md", "report.html", "paper.json"):
            out._record(name)
        failed = [k for k, r in state["stages"].items() if r["exit"]]
        out.update(status="complete" if not failed else "failed", failed_stages=failed,
                   seconds=time.perf_counter() - t0,
                   timing=common.timing(time.perf_counter() - t0))
    print(f"paper: {len(state['stages'])} stages in {state['seconds']:.1f} s; "
          f"{len(failed)} failed{': ' + ', '.join(failed) if failed else ''}")
    print(f"  wrote {out.path}/report.md and report.html")
    if failed:
        from geardyn.errors import NumericalError

        raise NumericalError(f"stage(s) {', '.join(failed)} failed; see {out.path}/logs/ (the "
                             f"report and the other stages were written)")
    return 0


def replot(directory) -> list:
    """Redraw every stage's figures from its data and rebuild the report."""
    import importlib
    import json
    from pathlib import Path

    from geardyn.paper import PaperSettings
    from geardyn.paper.build import write_report
    from geardyn.paper.run import STATE
    from geardyn.plots.paper import sweep_figure, timing_figure

    d = Path(directory)
    state = json.loads((d / STATE).read_text())
    settings = PaperSettings(quick=bool(state["settings"].get("quick")))
    paths = []
    for key in state["stages"]:
        sub = d / key
        if not (sub / "run.json").is_file():
            continue
        command = json.loads((sub / "run.json").read_text())["command"]
        if command in ("paper-timing", "paper-sweep"):
            from geardyn.io.store import read_csv, write_figure

            if command == "paper-timing":
                data = json.loads((sub / "timing.json").read_text())
                paths.append(write_figure(sub / "timing.png", timing_figure(data)))
            else:
                meta = json.loads((sub / "sweep.json").read_text())
                paths.append(write_figure(sub / "sweep.png",
                                          sweep_figure(read_csv(sub / "sweep.csv"), meta)))
            continue
        module = importlib.import_module(f"geardyn.cli.{command}")
        paths += module.replot(sub)
    return paths + write_report(d, settings, state)
