"""``geardyn frc``: amplitude-frequency curves by pseudo-arclength continuation, with the
Floquet stability of every point, folds, jumps, period doubling, grazing (seed Figs. 4-7b)."""

from __future__ import annotations

import argparse
import math

from geardyn.cli import common

NAME = "frc"
HELP = "amplitude-frequency curve by continuation, with stability, folds, jumps, impacts"
DESCRIPTION = """\
Trace the periodic steady states from --from to --to by pseudo-arclength continuation of the
harmonic balance solution (--solver hb, default) or of the exact periodic orbit found by
shooting on the exact Poincare map (--solver shooting: time-invariant element stiffness),
through every turning point, with the Floquet multipliers of every point (exact monodromy of
the piecewise-linear flow), and write to --out DIR:
  frc.csv      one row per point: omega,omega_mesh,amplitude,q_max,q_min,q_mean,rms_dte_m,
               stable,impact,max_multiplier,branch,period,omega_base,iterations,step
               (with --param NAME a leading NAME column;
               with --family a column for the family value; with --compare-linear a 'curve'
               column, nonlinear or linear)
  points.json  special points (fold, period_doubling, neimark_sacker, branch_point, grazing:
               kind, omega, located or only bracketed, multipliers), jump frequencies of up-
               and down-sweeps, and why each branch stopped
  at.csv       (with --at V1,V2,...) one row per crossing of the traced curves with each
               value: every coexisting solution found there, solved exactly, the frc.csv
               columns plus the Floquet moduli mu1_abs, mu2_abs, ... (decreasing)
  frc.png      the curves: stable solid, unstable dashed, colour = impact regime, special
               points marked;  frc.nc  the dataset;  config.toml, run.json
Units: omega = w1/w0 (dimensionless rotational frequency of gear 1) for a gear pair, W for a
generic [system]; omega_mesh = z1 omega; amplitude, q_* are the dimensionless q = x1 - x2
(first element); rms_dte_m is the RMS of the fluctuating dynamic transmission error bc q in
metres; max_multiplier is the largest Floquet multiplier modulus (stable when < 1).
Every point is saved as it is found (DIR/frc.journal.jsonl, removed when the run completes):
a run stopped by Ctrl-C or SIGTERM writes frc.csv with its finished points and exits with
128 + the signal number; a stopped or killed run (even kill -9) resumes from its last saved
point when the same command is run again, and writes the same files as an uninterrupted run.
Period-2 branches are drawn in their own colour in frc.png."""

EPILOG = common.parameter_help()

def _family(text: str) -> tuple[str, list[float]]:
    if "=" not in text:
        raise argparse.ArgumentTypeError(f"must be NAME=v1,v2,... (got {text!r})")
    name, _, values = text.partition("=")
    name = name.strip()
    try:
        vals = [float(v) for v in values.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"values must be numbers (got {values!r})") from None
    if not name or not vals or not all(math.isfinite(v) for v in vals):
        raise argparse.ArgumentTypeError(f"must be NAME=v1,v2,... of finite numbers "
                                         f"(got {text!r})")
    return name, vals


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--from", dest="start", metavar="W1", type=common.finite_float,
                        required=True, help="start of the range (omega, dimensionless; or the "
                        "parameter's value in its unit with --param NAME)")
    parser.add_argument("--to", dest="stop", metavar="W2", type=common.finite_float,
                        required=True, help="end of the range (same unit as --from)")
    parser.add_argument("--param", default="omega", metavar="omega|NAME",
                        help="continuation parameter: omega (default), a gear parameter "
                        "(c0, e0, f0, Tdm, km, b, ..., SI units) or, for a generic [system], "
                        "a config key path as --set takes it (system.forcing[2].cos), at "
                        "fixed --omega")
    parser.add_argument("--omega", metavar="W", type=common.positive_float,
                        help="fixed frequency (dimensionless) for --param NAME")
    parser.add_argument("--family", metavar="NAME=v1,v2,...", type=_family,
                        help="one curve per value of a gear parameter (SI units), e.g. "
                        "c0=0.5,1,2, or of a [system] key path, e.g. "
                        "system.forcing[2].cos=0.1,0.2")
    parser.add_argument("--compare-linear", action="store_true",
                        help="overlay the curve without backlash (b = 0, seed Fig. 4)")
    parser.add_argument("--max-points", metavar="N", type=common.positive_int, default=1000,
                        help="bound on the points per curve (count; default 1000)")
    parser.add_argument("--step", metavar="DS", type=common.positive_float,
                        help="initial arclength step (dimensionless; default range/100)")
    parser.add_argument("--max-step", metavar="DS", type=common.positive_float,
                        help="largest arclength step (dimensionless; default range/60)")
    parser.add_argument("--period-doubling", action="store_true",
                        help="at every located period-doubling point, switch to the period-2 "
                        "branch (base frequency W/2) and continue it (rows with period = 2)")
    parser.add_argument("--at", metavar="V1,V2,...", type=common.float_list,
                        help="solve every crossing of the traced curves with these values of "
                        "the continuation parameter (omega, or --param's unit): all coexisting "
                        "solutions found there, with the Floquet moduli, in at.csv")
    parser.add_argument("--no-stability", action="store_true",
                        help="skip the Floquet multipliers (faster; stable column empty)")
    common.add_problem_options(parser)
    common.add_solver_option(parser)
    common.add_output_options(parser)


#: the option names of the study's inputs, for its error messages
OPTION_NAMES = {"start": "--from", "stop": "--to", "param": "--param", "omega": "--omega",
                "family": "--family", "max_points": "--max-points", "step": "--step",
                "max_step": "--max-step", "solver": "--solver", "at": "--at"}


def run(args: argparse.Namespace) -> int:
    # frc.png is drawn on the other core, by a worker that imports matplotlib meanwhile
    with common.figure_worker() as figures:
        return _run(args, figures)


def _run(args: argparse.Namespace, figures) -> int:
    from geardyn.studies.curves import JOURNAL, FRCOptions, check_options, frc, study_identity

    problem = common.resolve_problem(args, solver={"solver": args.solver})
    common.warn_risky(problem, harmonic_balance=problem.solver.solver == "hb")
    common.warn_unused_by_shooting(args, problem.solver.solver == "shooting")
    options = FRCOptions(args.start, args.stop, args.param, args.omega,
                         (args.family[0], tuple(args.family[1])) if args.family else None,
                         args.compare_linear, args.period_doubling, args.max_points,
                         args.step, args.max_step, not args.no_stability, args.at or (),
                         problem.solver.solver)
    check_options(problem, options, OPTION_NAMES)  # before the output folder is touched
    out = common.open_output(args, NAME, study_identity(problem, options))
    attrs = {"command_line": common.command_line(args)}
    with out.guard(), common.live_status("frc") as status:
        result = frc(problem, args.start, args.stop, param=args.param, omega=args.omega,
                     family=options.family, compare_linear=args.compare_linear,
                     period_doubling=args.period_doubling, max_points=args.max_points,
                     step=args.step, max_step=args.max_step,
                     stability=not args.no_stability, at=args.at or (),
                     solver=problem.solver.solver,
                     journal=out.file(JOURNAL),
                     progress=lambda e: status.update(_describe(e)), names=OPTION_NAMES)
        result.write(out, figures=figures, attrs=attrs)
        if result.status.value == "interrupted":
            return common.interrupted(out, result, points=len(result.rows),
                                      restored_points=result.restored_points,
                                      computed_points=result.computed_points)
        out.complete(points=len(result.rows), stop_reasons=result.stop_reasons,
                     restored_points=result.restored_points,
                     computed_points=result.computed_points, status_detail=result.message,
                     timing=common.timing(result.compute_s))
    out.file(JOURNAL).unlink(missing_ok=True)
    for line in result.summary():
        print(line)
    print(f"  wrote {out.path}/{{{', '.join(out.outputs)}}}")
    return 0


def replot(directory) -> list:
    """Redraw ``frc.png`` from the folder's ``frc.csv`` and ``points.json``."""
    from geardyn.plots.frc import replot as redraw

    return redraw(directory)


def _describe(event: dict) -> str:
    """The live status line of a running study."""
    label = ", ".join(f"{k} = {v}" for k, v in event["label"].items())
    return (f"curve {event['curve']}/{event['curves']}{' (' + label + ')' if label else ''}, "
            f"branch {event['branch']}: {event['points']} points, at {event['value']:.6g}, "
            f"{event['special']} special points")
