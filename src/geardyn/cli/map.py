"""``geardyn map``: two-parameter maps over (omega, a parameter): boundary curves (folds,
period doubling, Neimark-Sacker, grazing) with their codimension-2 points, and a regime chart
of the attractors in three chains, resumable."""

from __future__ import annotations

import argparse
import re
from typing import Any

from geardyn.cli import bifurcation as bif
from geardyn.cli import common

NAME = "map"
HELP = "two-parameter map: boundary curves, cusps and isolas, regime chart (resumable)"
DESCRIPTION = """\
Two-parameter map over omega in [--omega-from, --omega-to] and --param in [--from, --to].

Boundary curves: the harmonic-balance branches at --starts parameter values inside the range
give folds, period doublings, Neimark-Sacker and grazing points (--curves); each is continued
as a curve in the plane (minimally augmented systems, both ways, through cusps and turning
points, past where the start branch loses it, so that isolas detaching from the branch show),
with its codimension-2 points located or bracketed: cusps (the jump vanishes), isola births
and deaths, isolas joining a branch, strong resonances, fold-flip and grazing intersections.

Regime chart (unless --no-grid): N omegas by M parameter values (--grid NxM), every cell
integrated (--transient + --record base periods; --integrator: exact event-driven where the
element stiffness is time-invariant, else Newmark) and classified as in 'geardyn
bifurcation' (period-n, quasi-periodic, chaotic by the largest Lyapunov exponent, impact
regime), in three chains: static (from the static equilibrium), up and down (the state
carried over in omega), on --jobs local processes or a Dask cluster. Rerunning the same
command on DIR resumes: from the finished chunks (DIR/chunks) and the finished boundary
curves (DIR/curves.journal.jsonl, removed when the run completes).

Writes to --out DIR:
  curves.csv   curve,kind,omega,NAME,amplitude,W,detail,point: one row per curve point
               (kind: fold, period_doubling, neimark_sacker, grazing)
  points.json  codimension-2 points (kind, omega, NAME, located or bracketed, curve), why
               each curve stopped, the start points
  map.csv      omega,NAME,chain,motion,period,lyapunov,impact,amplitude,...: one row per
               cell and chain (amplitude: half the peak-to-peak of q, which attractor)
  map.png      classes as colours per chain (motion, impact regime), curves on top, cusps
               and isolas marked;  map.nc  everything (netCDF);  config.toml, run.json
Units: omega = w1/w0 (dimensionless) for a gear pair, W for a generic [system]; NAME in its
unit (gear parameters SI; key paths dimensionless); amplitude of q dimensionless; lyapunov
per unit tau. --param: a gear parameter (c0, e0, f0, km, b, ...) or, for a generic [system],
a config key path as --set takes it (system.forcing[2].cos)."""

EPILOG = common.parameter_help()

#: the option names of the study's inputs, for its error messages
OPTION_NAMES = {"param": "--param", "start": "--from", "stop": "--to",
                "omega_from": "--omega-from", "omega_to": "--omega-to", "grid": "--grid",
                "curves": "--curves", "solver": "--solver", "starts": "--starts",
                "integrator": "--integrator", "max_points": "--max-points",
                "start_at": "--start-values", "start_max_step": "--start-max-step",
                "max_curves": "--max-curves"}


def _grid(text: str) -> tuple[int, int]:
    m = re.fullmatch(r"\s*(\d+)\s*[xX]\s*(\d+)\s*", text)
    if m is None or int(m.group(1)) < 1 or int(m.group(2)) < 1:
        raise argparse.ArgumentTypeError(f"must be NxM with integers N, M >= 1 (N omegas by "
                                         f"M parameter values; got {text!r})")
    return int(m.group(1)), int(m.group(2))


def add_arguments(parser: argparse.ArgumentParser) -> None:
    s = parser.add_argument_group("map")
    s.add_argument("--param", metavar="NAME", required=True,
                   help="the parameter: a gear parameter (SI units) or a [system] key path")
    s.add_argument("--from", dest="start", metavar="A", type=common.finite_float,
                   required=True, help="first parameter value (its unit)")
    s.add_argument("--to", dest="stop", metavar="B", type=common.finite_float, required=True,
                   help="last parameter value (its unit)")
    s.add_argument("--omega-from", metavar="W1", type=common.positive_float, required=True,
                   help="first frequency (dimensionless: w1/w0 of a gear pair, W of a "
                   "[system])")
    s.add_argument("--omega-to", metavar="W2", type=common.positive_float, required=True,
                   help="last frequency (dimensionless)")
    s.add_argument("--grid", metavar="NxM", type=_grid, default=(40, 20),
                   help="N omegas by M parameter values (default 40x20)")
    s.add_argument("--no-grid", action="store_true",
                   help="the boundary curves only (no regime chart)")
    s.add_argument("--curves", metavar="LIST", default="fold,pd,ns,grazing",
                   help="boundary kinds to trace: fold, pd, ns, grazing (comma separated; "
                   "default all), or none (the regime chart alone)")
    s.add_argument("--solver", default="hb", metavar="hb|shooting",
                   help="periodic solver of the boundary curves (default hb; shooting: exact "
                   "orbits on the exact Poincare map, time-invariant element stiffness only)")
    s.add_argument("--starts", metavar="K", type=common.positive_int, default=3,
                   help="parameter values (inside the range) whose frequency branches give "
                   "the start points (count; default 3)")
    s.add_argument("--start-values", metavar="V1,V2,...", type=common.float_list,
                   default=None, help="the parameter values of the start branches, instead "
                   "of --starts evenly spaced ones (each within [--from, --to])")
    s.add_argument("--start-max-step", metavar="DS", type=common.positive_float,
                   default=None, help="largest arclength step of the start branches "
                   "(default: frc's, the window / 60; smaller passes superharmonic wiggles "
                   "without crawling)")
    s.add_argument("--max-curves", metavar="K", type=common.positive_int, default=None,
                   help="bound on the boundary curves traced, started from the special "
                   "points of largest amplitude first (default: no bound)")
    s.add_argument("--max-points", metavar="N", type=common.positive_int, default=600,
                   help="bound on the points of a boundary curve, each way (default 600)")
    bif.add_record_options(parser)
    bif.add_executor_options(parser)
    common.add_problem_options(parser)
    common.add_output_options(parser)


def options(args: argparse.Namespace) -> Any:
    """The study's :class:`~geardyn.studies.maps.MapOptions` of the command line."""
    from geardyn.studies.maps import MapOptions, parse_curves

    return MapOptions(args.param.strip(), args.start, args.stop, args.omega_from,
                      args.omega_to, None if args.no_grid else args.grid,
                      parse_curves(args.curves), args.solver.strip(), args.starts,
                      integrator=args.integrator,
                      settings=bif.record_settings(args),
                      classify=bif.classify_options(args), max_points=args.max_points,
                      omegas_per_chunk=args.chunk_size,
                      start_at=None if args.start_values is None else tuple(args.start_values),
                      start_max_step=args.start_max_step, max_curves=args.max_curves)


def run(args: argparse.Namespace) -> int:
    from geardyn.studies.maps import check_options, resolve_options

    problem = common.resolve_problem(args)
    common.warn_risky(problem, harmonic_balance=args.solver.strip() == "hb")
    common.warn_unused_by_shooting(args, args.solver.strip() == "shooting")
    o = resolve_options(problem, options(args))
    check_options(problem, o, OPTION_NAMES)  # before the output folder is touched
    identity = {"map": o.identity(), "preset": problem.preset, "problem": problem.document}
    ex = bif.executor(args)
    with bif.closing(ex):
        out = common.open_output(args, NAME, identity)
        with common.figure_worker() as figures:
            return _compute(args, problem, o, ex, out, figures)


def _compute(args: argparse.Namespace, problem: Any, o: Any, ex: Any, out: Any,
             figures: Any) -> int:
    from geardyn.studies.maps import CURVES_JOURNAL
    from geardyn.studies.maps import map as regime_map
    from geardyn.sweeps.store import ChunkStore

    store = ChunkStore(out.path, out.fingerprint) if o.grid is not None else None
    total = o.chart_plan(problem).n_chunks() if o.grid is not None else 0
    ticker = bif.ManifestTicker(out, total)
    with out.guard():
        out.update(executor=ex.describe(), chunks={"dir": "chunks", "done": 0, "total": total})
        with bif.numerical(f"map in {o.param}"):
            # a status line while the curves are traced, then the chart's bar (on a terminal)
            result = regime_map(problem, o.param, o.start, o.stop, o.omega_from, o.omega_to,
                                grid=o.grid, curves=o.curves, solver=o.solver,
                                starts=o.starts, integrator=o.integrator,
                                settings=o.settings, classify_options=o.classify,
                                max_points=o.max_points,
                                omegas_per_chunk=o.omegas_per_chunk, start_at=o.start_at,
                                start_max_step=o.start_max_step, max_curves=o.max_curves,
                                executor=ex, store=store, journal=out.file(CURVES_JOURNAL),
                                progress=args.progress, on_chunk=ticker,
                                names=OPTION_NAMES)
        if result.status.value in ("interrupted", "lost"):
            return bif.stopped(out, result)
        result.write(out, figures=figures, attrs={"command_line": common.command_line(args)})
        out.complete(curves=len(result.curves), codim2_points=len(result.codim2),
                     cells=len(result.chart.cells) if result.chart is not None else 0,
                     computed_chunks=ticker.computed, resumed_chunks=total - ticker.computed,
                     status_detail=result.message, notes=result.notes,
                     timing={**common.timing(result.compute_s), "curves_s": result.curves_s,
                             "chart_s": result.chart_s,
                             "per_curve_s": {t.id: t.seconds for t in result.curves}})
    out.file(CURVES_JOURNAL).unlink(missing_ok=True)  # everything is in the files now
    for line in result.summary():
        print(line)
    print(f"  wrote {out.path}/{{{', '.join(out.outputs)}}}")
    return 0


def replot(directory) -> list:
    """Redraw ``map.png`` from ``map.csv``, ``curves.csv`` and ``points.json``."""
    from pathlib import Path

    from geardyn.io.store import read_csv, write_figure
    from geardyn.plots.maps import draw_map

    d = Path(directory)
    import json

    pts = json.loads((d / "points.json").read_text(encoding="utf-8"))
    s = pts["plot"]
    name = s["param"]
    cells = None
    if (d / "map.csv").is_file():
        t = read_csv(d / "map.csv")
        cells = {"omega": [float(v) for v in t["omega"]],
                 "param": [float(v) for v in t[name]], "chain": t["chain"],
                 "motion": t["motion"], "period": t["period"], "impact": t["impact"]}
    c = read_csv(d / "curves.csv")
    curves = {"curve": c["curve"], "kind": c["kind"], "omega": [float(v) for v in c["omega"]],
              "param": [float(v) for v in c[name]]}
    points = [{"kind": p["kind"], "omega": p["omega"], "param": p[name],
               "located": p["located"]} for p in pts["points"]]
    fig = draw_map(cells, curves, points, param=name, x_label=s["x_label"],
                   y_label=s["y_label"], title=s["title"], chains=s["chains"],
                   omega_range=s["omega_range"], param_range=s["param_range"])
    return [write_figure(d / "map.png", fig)]
