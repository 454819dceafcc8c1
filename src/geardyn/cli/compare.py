"""``geardyn compare``: seed Fig. 3, the IHBM steady state against Newmark from rest."""

from __future__ import annotations

import argparse

from geardyn.cli import common
from geardyn.cli.simulate import steps_int

NAME = "compare"
HELP = "IHBM steady state vs Newmark integration from rest (seed Fig. 3)"
DESCRIPTION = """\
Solve the periodic steady state at one frequency twice: by harmonic balance (IHBM, from
the static equilibrium, with --harmonics) and by compiled Newmark integration from the
static equilibrium at rest until the Poincare map settles (|P_k - P_k-m| <= --tol |P_k|,
P = [x, v] at tau = k T, m = solver.subharmonic), then overlay both over one steady-state
period and write to --out DIR:
  compare.png   per DOF the IHBM waveform (circles) over the Newmark one (line), and their
                difference relative to the peak-to-peak
  compare.json  largest difference relative to the peak-to-peak (per DOF, per element
                coordinate, overall), both wall times (the IHBM solve; the Newmark
                integration to the steady state), the Newmark periods needed to settle,
                steps per period, harmonics, impact regimes, every parameter
  compare.csv   both waveforms on the Newmark grid: tau, then each column of
                waveform.csv as NAME_ihbm and NAME_newmark
  compare.nc    all of it as a netCDF dataset (xarray reads it): the waveforms, every parameter,
                option and result of compare.json, the geardyn version and the command line
  config.toml   the resolved input;  run.json  the run manifest
Both timings run with BLAS pinned to one thread, after a warm-up that compiles the kernels
(compile time excluded). --omega is dimensionless: w1/w0 for a gear pair (W = z1 omega with
f0 = 0, W = z1 omega / lcm(z1, z2) with torque fluctuation), the base frequency W for a
generic [system]; tau = w0 t, x dimensionless."""

EPILOG = common.parameter_help()

def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--omega", metavar="W", type=common.positive_float, required=True,
                        help="frequency, dimensionless: w1/w0 for a gear pair, the base "
                        "frequency W for a generic [system]")
    common.add_problem_options(parser)
    g = parser.add_argument_group("time integration (Newmark, from the static equilibrium)")
    g.add_argument("--tol", metavar="TOL", type=_unit_interval, default=1e-8,
                   help="steady state when the Poincare map moves less than TOL relative "
                   "to |P| in one (sub)period (default 1e-8)")
    g.add_argument("--steps-per-period", metavar="N", type=steps_int,
                   help="Newmark steps per base period (default ceil(800 max(1, H, "
                   "w_max/W)))")
    g.add_argument("--max-periods", metavar="P", type=common.positive_int, default=20000,
                   help="give up after P base periods (count, default 20000)")
    common.add_output_options(parser)


def _unit_interval(text: str) -> float:
    value = common.finite_float(text)
    if not 0.0 < value < 1.0:
        raise argparse.ArgumentTypeError(f"must be a number in (0, 1) (got {text!r})")
    return value


def run(args: argparse.Namespace) -> int:
    with common.figure_worker() as figures:  # imports matplotlib on the other core
        return _run(args, figures)


def _run(args: argparse.Namespace, figures) -> int:
    from geardyn.cli.solve import checked_frequency
    from geardyn.errors import NumericalError
    from geardyn.integrate import default_steps_per_period as steps_per_period
    from geardyn.studies.crosscheck import MAX_SAMPLES, comparison

    problem = common.resolve_problem(args)
    common.warn_risky(problem)
    omega, W, basis = checked_frequency(args, problem)
    nsp = args.steps_per_period or steps_per_period(problem.system, W)
    if nsp * basis.subharmonic > MAX_SAMPLES:
        raise common.UsageError(f"--steps-per-period {nsp}: one steady-state period would "
                                f"hold {nsp * basis.subharmonic} samples (limit {MAX_SAMPLES})")
    settings = {"tol": args.tol, "steps_per_period": nsp, "max_periods": args.max_periods}
    out = common.open_output(args, NAME, {"omega": omega, "preset": problem.preset,
                                          "problem": problem.document, **settings})
    with out.guard(), common.live_status("compare") as status:
        result = comparison(problem, omega, tol=args.tol, steps_per_period=nsp,
                            max_periods=args.max_periods, progress=status.update,
                            names={"omega": "--omega"})
        result.write(out, figures=figures, attrs={"command_line": common.command_line(args)})
        if not result.success:
            raise NumericalError(result.message)
        out.complete(max_relative_difference=result.max_relative_difference,
                     hb_wall_time_s=result.record["hb_wall_time_s"],
                     newmark_wall_time_s=result.record["newmark_wall_time_s"],
                     timing=common.timing(result.compute_s))
    for line in result.summary():
        print(line)
    print(f"  wrote {out.path}/{{{', '.join(out.outputs)}}}")
    return 0


def replot(directory) -> list:
    """Redraw ``compare.png`` from the folder's saved data (nothing re-solved)."""
    from geardyn.plots.compare import replot as redraw

    return redraw(directory)
