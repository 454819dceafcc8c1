"""``geardyn solve``: one periodic steady state by harmonic balance, written to ``--out``."""

from __future__ import annotations

import argparse

from geardyn.cli import common

NAME = "solve"
HELP = "one periodic steady state at a frequency (harmonic balance or shooting)"
DESCRIPTION = """\
Solve for the periodic steady state at one frequency by the incremental harmonic balance
method (--solver hb, default) or by shooting on the exact Poincare map of the event-driven
exact integrator (--solver shooting: the exact orbit and its exact Floquet multipliers, for
time-invariant element stiffness) and write to --out DIR:
  solution.json  frequencies, harmonic numbers, Fourier coefficients per DOF (of the exact
                 orbit with --solver shooting), converged, iterations, residual, extremes and
                 impact regime per element, the Floquet multipliers (floquet: multipliers,
                 moduli, max_modulus, stable), every parameter used
  waveform.csv   one period: tau,x1,x2,q,dte_m,u,v1,v2 (gear pair) or
                 tau,x1..xn,q1..qm,u1..um,v1..vn (generic system)
  waveform.png   the waveform;  solution.nc  all of it as a netCDF dataset (xarray reads it)
  config.toml    the resolved input (rerun with --config);  run.json  the run manifest
--omega is dimensionless: for a gear pair the rotational frequency omega = w1/w0 of gear 1
(w0 = sqrt(kt1/J1)/4 rad/s), mapped to the base frequency W (W = z1 omega without torque
fluctuation, f0 = 0; W = z1 omega / lcm(z1, z2) with it) and the mesh frequency
we/w0 = z1 omega; for a generic [system] --omega is W itself. tau = w0 t; x, q, u are
dimensionless, dte_m = bc q is in metres."""

EPILOG = common.parameter_help()

def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--omega", metavar="W", type=common.positive_float, required=True,
                        help="frequency, dimensionless: w1/w0 for a gear pair, the base "
                        "frequency W for a generic [system]")
    common.add_problem_options(parser)
    common.add_solver_option(parser)
    parser.add_argument("--samples", metavar="N", type=common.positive_int,
                        help="waveform samples per period (count; default: solver.samples, "
                        "else 1024 or 8 per period of the highest harmonic if more)")
    common.add_output_options(parser)


def checked_frequency(args: argparse.Namespace, problem) -> tuple[float, float, object]:
    """``(omega, W, basis)`` of ``--omega`` (a usage error when ``W`` is not a finite positive
    number or its highest harmonic overflows the HB matrices)."""
    from geardyn.studies.steady import check_frequency

    omega = float(args.omega)
    return omega, check_frequency(problem, omega, "--omega"), problem.basis()


def run(args: argparse.Namespace) -> int:
    # waveform.png is drawn on the other core, by a worker that imports matplotlib meanwhile
    with common.figure_worker() as figures:
        return _run(args, figures)


def _run(args: argparse.Namespace, figures) -> int:
    from geardyn.studies.steady import solve

    # every input is validated before the output folder is touched
    problem = common.resolve_problem(args, solver={"samples": args.samples,
                                                   "solver": args.solver})
    common.warn_risky(problem, harmonic_balance=problem.solver.solver == "hb")
    common.warn_unused_by_shooting(args, problem.solver.solver == "shooting")
    omega, _, _ = checked_frequency(args, problem)
    if problem.solver.solver == "shooting":  # bad input fails before the folder is made
        from geardyn.integrate.exact import require_time_invariant

        require_time_invariant(problem.system, "--solver shooting", "--solver hb")
    out = common.open_output(args, NAME, {"omega": omega, "preset": problem.preset,
                                          "problem": problem.document})
    with out.guard():
        result = solve(problem, omega, names={"omega": "--omega", "solver": "--solver"})
        result.write(out, figures=figures, attrs={"command_line": common.command_line(args)})
        sol = result.solution
        out.complete(converged=True, iterations=sol.iterations, residual=sol.residual,
                     timing=common.timing(result.compute_s))
    for line in result.summary():
        print(line)
    print(f"  wrote {out.path}/{{{', '.join(out.outputs)}}}")
    return 0


def replot(directory) -> list:
    """Redraw ``waveform.png`` from the folder's saved data (nothing re-solved)."""
    from geardyn.plots.solution import replot as redraw

    return redraw(directory)
