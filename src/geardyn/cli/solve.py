"""``geardyn solve``: one periodic steady state by harmonic balance, written to ``--out``."""

from __future__ import annotations

import argparse
import math

from geardyn.cli import common

NAME = "solve"
HELP = "one periodic steady state at a frequency (harmonic balance)"
DESCRIPTION = """\
Solve for the periodic steady state at one frequency by the incremental harmonic balance
method and write to --out DIR:
  solution.json  frequencies, harmonic numbers, Fourier coefficients per DOF, converged,
                 iterations, residual, impact regime per element, every parameter used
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

#: bound on W * harmonics (dimensionless frequencies are O(1..100) in practice)
MAX_FREQUENCY = 1e50

OUTPUTS = ("solution.json", "waveform.csv", "config.toml", "solution.nc", "waveform.png")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--omega", metavar="W", type=common.positive_float, required=True,
                        help="frequency, dimensionless: w1/w0 for a gear pair, the base "
                        "frequency W for a generic [system]")
    common.add_problem_options(parser)
    parser.add_argument("--samples", metavar="N", type=common.positive_int,
                        help="waveform samples per period (count; default: solver.samples, "
                        "else 1024 or 8 per period of the highest harmonic if more)")
    common.add_output_options(parser)


def checked_frequency(args: argparse.Namespace, problem) -> tuple[float, float, object]:
    """``(omega, W, basis)`` of ``--omega``, or a usage error when the base frequency is not
    a finite positive number or its highest harmonic overflows the HB matrices."""
    omega = float(args.omega)
    W = problem.base_frequency(omega)
    if not (math.isfinite(W) and W > 0):
        raise common.UsageError(f"--omega {args.omega}: gives a base frequency W = {W!r}, "
                                f"which is not a finite number > 0")
    basis = problem.basis()
    if W * basis.n_harmonics > MAX_FREQUENCY:
        # the harmonic-balance matrices hold (n W)**2: keep them far from float overflow
        raise common.UsageError(f"--omega {args.omega}: the highest harmonic frequency "
                                f"{W * basis.n_harmonics:.3g} exceeds {MAX_FREQUENCY:.0e}")
    return omega, W, basis


def run(args: argparse.Namespace) -> int:
    # waveform.png is drawn on the other core, by a worker that imports matplotlib meanwhile
    with common.figure_worker() as figures:
        return _run(args, figures)


def _run(args: argparse.Namespace, figures) -> int:
    # every input is validated before the output folder is touched
    problem = common.resolve_problem(args, solver={"samples": args.samples})
    common.warn_risky(problem)
    omega, W, basis = checked_frequency(args, problem)
    options = problem.hb_options()
    samples = problem.samples
    identity = {"omega": omega, "preset": problem.preset, "problem": problem.document}
    out = common.open_output(args, NAME, identity)

    from geardyn.errors import ConvergenceError, NumericalError
    from geardyn.harmonic.newton import solve_periodic
    from geardyn.io.results import (
        solution_dataset,
        solution_record,
        waveform_columns,
        waveform_figure,
    )
    from geardyn.io.store import command_line

    with out.guard():
        try:
            sol = solve_periodic(problem.system, W, basis, options=options,
                                 raise_on_failure=False)
        except ArithmeticError as exc:  # overflow etc. inside the numerics: a numerical failure
            raise NumericalError(f"harmonic balance failed at omega={omega:.6g} (W={W:.6g}, "
                                 f"{basis.n_harmonics} harmonics): {type(exc).__name__}: "
                                 f"{exc}") from exc
        if not sol.converged:
            raise ConvergenceError(
                f"harmonic balance did not converge ({sol.meta.get('message', 'failed')})",
                residual=sol.residual, iterations=sol.iterations,
                where=f"omega={omega:.6g} (W={W:.6g}, {basis.n_harmonics} harmonics)",
            )
        provenance = {"command_line": command_line(args.argv), "samples": samples}
        record = solution_record(problem, sol, omega, **provenance)
        out.write_json("solution.json", record)
        columns = waveform_columns(problem, sol, samples)
        waveform_png = common.start_figure(out, figures, "waveform.png", waveform_figure,
                                           problem, sol, omega, columns)
        out.write_csv("waveform.csv", columns)
        out.write_text("config.toml", problem.to_toml())
        out.write_netcdf("solution.nc", solution_dataset(problem, sol, omega, columns,
                                                         record=record, attrs=provenance))
        waveform_png()
        out.complete(converged=True, iterations=sol.iterations, residual=sol.residual)

    mesh = problem.omega_mesh(omega)
    print(f"solve: omega = {omega:.6g}, W = {W:.6g}"
          + (f", we/w0 = {mesh:.6g}" if mesh is not None else "")
          + f": converged in {sol.iterations} iterations, residual {sol.residual:.2e}, "
          f"{basis.n_harmonics} harmonics ({options.method})")
    for item in record["elements"]:
        dte = (f", dte amplitude {item['dte_amplitude_m']:.4g} m"
               if "dte_amplitude_m" in item else "")
        print(f"  element {item['element']} ({item['name']}): {item['regime']} "
              f"(flank {item['flank']}), contact {100 * item['contact_fraction']:.1f}% of the "
              f"period, {item['name']} amplitude {item['q_amplitude']:.4g}{dte}")
    print(f"  wrote {out.path}/{{{', '.join(out.outputs)}}}")
    return 0



def replot(directory) -> list:
    """Redraw ``waveform.png`` from the folder's ``config.toml``, ``solution.json`` (the
    coefficients) and ``waveform.csv``: the same figure as the run drew, nothing re-solved."""
    import csv
    import dataclasses
    import json
    from pathlib import Path

    import numpy as np

    from geardyn.harmonic.basis import HarmonicBasis
    from geardyn.harmonic.solution import PeriodicSolution
    from geardyn.io.config import resolve
    from geardyn.io.results import waveform_figure
    from geardyn.io.store import write_figure

    d = Path(directory)
    record = json.loads((d / "solution.json").read_text())
    problem = dataclasses.replace(resolve(config=str(d / "config.toml")),
                                  preset=record.get("parameters", {}).get("preset"))
    coefficients = np.array([record["coefficients"][name] for name in problem.system.labels])
    sol = PeriodicSolution(problem.system, float(record["omega_base"]),
                           HarmonicBasis(int(record["n_harmonics"]), int(record["subharmonic"])),
                           coefficients, bool(record["converged"]), int(record["iterations"]),
                           float(record["residual"]), str(record["method"]))
    with open(d / "waveform.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    columns = {k: np.array([float(r[k]) for r in rows]) for k in rows[0]}
    fig = waveform_figure(problem, sol, float(record["omega"]), columns)
    return [write_figure(d / "waveform.png", fig)]
