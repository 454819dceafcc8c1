"""``geardyn basins``: basins of attraction over a grid of initial conditions, resumable."""

from __future__ import annotations

import argparse
import math
from typing import Any

from geardyn.cli import common
from geardyn.cli.bifurcation import (
    ManifestTicker,
    add_executor_options,
    add_record_options,
    classify_options,
    closing,
    executor,
    numerical,
    record_settings,
    stopped,
)

NAME = "basins"
HELP = "basins of attraction over a grid of initial conditions (parallel, resumable)"
DESCRIPTION = """\
Basins of attraction at one frequency: a grid of initial states at tau = 0 in which DOF --dof
(default 1: x1) takes --grid values over --x-range and its velocity dx/dtau over --v-range,
every other DOF at the static equilibrium at rest (for the gear pair: x1 = rb1 theta1 / bc and
x1' vary, gear 2 at equilibrium). Each cell is integrated --transient base periods, then
--record periods are classified (periodic with period n, quasi-periodic, chaotic) and the
cells' attractors are matched by their Poincare points (periodic orbits: same period and the
same points within --match-tol of the motion's scale). Harmonic-balance solutions (from the
static start and from each periodic attractor found, period <= 4) are marked, filled if
stable. Writes to --out DIR:
  basins.csv     x0,v0,attractor,motion,period,dx0,row,col,lyapunov,impact per cell (x0, v0:
                 the varied DOF's initial displacement and velocity, dimensionless)
  basins.png     the coloured map;  attractors.json  the attractors and the HB solutions
  basins.nc      everything (netCDF);  config.toml;  run.json;  chunks/ (one per grid row block)
Default ranges: the equilibrium +- 3 half gaps, and 0 +- 3 half gaps times max(W, highest
natural frequency). Rerunning the same command on DIR resumes without recomputing finished rows.
--omega is dimensionless: w1/w0 for a gear pair, the base frequency W of a [system]."""

EPILOG = common.parameter_help()


def _pair(text: str) -> tuple[float, float]:
    parts = text.split(",")
    if len(parts) != 2:
        raise argparse.ArgumentTypeError(f"must be two numbers a,b (got {text!r})")
    a, b = (common.finite_float(p) for p in parts)
    if not a < b:
        raise argparse.ArgumentTypeError(f"must be a,b with a < b (got {text!r})")
    return a, b


def _grid(text: str) -> tuple[int, int]:
    t = text.lower().replace("×", "x")
    parts = t.split("x") if "x" in t else [t, t]
    if len(parts) != 2:
        raise argparse.ArgumentTypeError(f"must be NxM or N (got {text!r})")
    nx, nv = (common.positive_int(p) for p in parts)
    if nx * nv > 4_000_000:
        raise argparse.ArgumentTypeError(f"at most 4e6 cells (got {text!r})")
    return nx, nv


def add_arguments(parser: argparse.ArgumentParser) -> None:
    g = parser.add_argument_group("grid")
    g.add_argument("--omega", metavar="W", type=common.positive_float, required=True,
                   help="frequency, dimensionless: w1/w0 for a gear pair, W for a [system]")
    g.add_argument("--grid", metavar="NxM", type=_grid, default=(41, 41),
                   help="N displacement values by M velocity values (default 41x41)")
    g.add_argument("--x-range", metavar="a,b", type=_pair,
                   help="initial displacement of the varied DOF, absolute (default: "
                   "equilibrium +- 3 half gaps); --x-range=-a,b when a is negative")
    g.add_argument("--v-range", metavar="a,b", type=_pair,
                   help="initial velocity of the varied DOF (default: +- 3 half gaps x max(W, "
                   "highest natural frequency)); write --v-range=-a,b when a is negative")
    g.add_argument("--dof", metavar="I", type=common.positive_int, default=1,
                   help="varied DOF, 1-based (default 1)")
    g.add_argument("--match-tol", metavar="TOL", type=common.positive_float, default=1e-2,
                   help="periodic attractors match if their points agree within TOL of the "
                   "motion's scale (default 1e-2)")
    g.add_argument("--no-hb", action="store_true",
                   help="do not mark harmonic-balance solutions")
    add_record_options(parser)
    add_executor_options(parser)
    common.add_problem_options(parser)
    common.add_output_options(parser)


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from geardyn.studies.attractors import BasinPlan, default_ranges

    problem = common.resolve_problem(args)
    common.warn_risky(problem, harmonic_balance=not args.no_hb)
    omega = float(args.omega)
    W = problem.base_frequency(omega)
    if not (math.isfinite(W) and W > 0):
        raise common.UsageError(f"--omega {args.omega}: gives a base frequency W = {W!r}")
    system = problem.system
    if args.dof > system.n_dof:
        raise common.UsageError(f"--dof: must be between 1 and {system.n_dof} (got {args.dof})")
    dof = args.dof - 1
    xr, vr = default_ranges(system, W, dof)
    x_range = args.x_range or xr
    v_range = args.v_range or vr
    nx, nv = args.grid
    plan = BasinPlan(system, W, tuple(np.linspace(*x_range, nx)),
                     tuple(np.linspace(*v_range, nv)), dof=dof,
                     settings=record_settings(args), classify=classify_options(args),
                     match_tol=args.match_tol, rows_per_chunk=args.chunk_size,
                     integrator=args.integrator)
    identity = {"basins": plan.identity(), "omega": omega, "hb": not args.no_hb,
                "preset": problem.preset, "problem": problem.document}
    ex = executor(args)
    with closing(ex):
        out = common.open_output(args, NAME, identity)
        return _compute(args, problem, plan, omega, ex, out)


def _compute(args: argparse.Namespace, problem: Any, plan: Any, omega: float, ex: Any,
             out: Any) -> int:
    from geardyn.studies.attractors import run_basins
    from geardyn.sweeps.progress import Progress
    from geardyn.sweeps.store import ChunkStore

    store = ChunkStore(out.path, out.fingerprint)
    total = len(plan.tasks())
    ticker = ManifestTicker(out, total)
    with out.guard():
        out.update(executor=ex.describe(), chunks={"dir": "chunks", "done": 0, "total": total})
        with numerical(f"basins at omega={omega:g}"), \
                Progress(total, "basins", enabled=args.progress) as bar:
            result = run_basins(plan, executor=ex, store=store, progress=bar, on_chunk=ticker,
                                hb=not args.no_hb, n_harmonics=problem.n_harmonics,
                                hb_options=problem.hb_options(), problem=problem, omega=omega)
        if not result.success:
            return stopped(out, result)
        result.write(out, attrs={"command_line": common.command_line(args),
                                 "hb": not args.no_hb})
        out.complete(attractors=len(result.attractors), computed_chunks=ticker.computed,
                     wall_time=result.compute_s, timing=common.timing(result.compute_s))
    lines = result.report()
    print(lines[0] + f"; {ticker.computed} of {total} chunks computed")
    for line in lines[1:]:
        print(line)
    print(f"  wrote {out.path}/{{{', '.join(out.outputs)}}}")
    return 0


def replot(directory) -> list:
    """Redraw ``basins.png`` from ``basins.csv`` (the attractor of every cell), the grid and
    figure settings in ``basins.nc`` and the attractors in ``attractors.json``: nothing
    re-integrated."""
    import json
    from pathlib import Path

    import numpy as np

    from geardyn.io.store import read_csv, saved_attr, write_figure
    from geardyn.plots.basins import draw_basins

    d = Path(directory)
    summary = json.loads((d / "attractors.json").read_text(encoding="utf-8"))
    cells = read_csv(d / "basins.csv")
    rows, cols = summary["grid"]
    ids = np.zeros((rows, cols), dtype=np.int64)
    for r, c, a in zip(cells["row"], cells["col"], cells["attractor"], strict=True):
        ids[int(r), int(c)] = int(a)
    from geardyn.io.store import read_netcdf

    ds = read_netcdf(d / "basins.nc")
    figure = saved_attr(d / "basins.nc", "figure")
    dof = int(summary["dof"]) - 1
    fig = draw_basins(
        ids, ds["x0"].values, ds["v0"].values, x_eq=summary["x_equilibrium"][dof], dof=dof,
        attractors=[(a["id"], a["label"], a["cells"], a["poincare_x"], a["poincare_v"])
                    for a in summary["attractors"]],
        hb=[(m["poincare_x"], m["poincare_v"], m["stable"]) for m in summary["hb"]],
        **figure)
    return [write_figure(d / "basins.png", fig)]
