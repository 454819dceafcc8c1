"""``geardyn simulate``: time integration (compiled Newmark or the reference integrator)."""

from __future__ import annotations

import argparse
import math

from geardyn.cli import common

NAME = "simulate"
HELP = "time response over P periods (Newmark, exact or reference integration)"
DESCRIPTION = """\
Integrate the equations of motion over --periods P base periods T = 2 pi / W (after
--transient P0 discarded periods) from tau = 0 and write to --out DIR:
  timeseries.csv  the recorded states: tau,x1,x2,q,dte_m,u,v1,v2 (gear pair) or
                  tau,x1..xn,q1..qm,u1..um,v1..vn (generic system), the columns of
                  'geardyn solve' (waveform.csv); every --record-every-th step of the
                  recorded periods, from tau = P0 T to (P0 + P) T inclusive
  poincare.csv    one row per base period: period,tau,x1..xn,v1..vn,q (gear pair) or
                  q1..qm: the state at tau = k T (phase 0 of every excitation) for
                  k = P0 .. P0 + P (P + 1 rows: the start of the first recorded period
                  to the end of the last); 'period' is k
  timeseries.png  the DOFs, dte (or q_e) with the gap boundaries E +- b, and the Poincare
                  section (q, dq/dtau) at tau = k T
  timeseries.nc   all of it as a netCDF dataset (xarray reads it), with the settings and counters
  config.toml     the resolved input (rerun with --config);  run.json  the run manifest
--omega is dimensionless: for a gear pair the rotational frequency omega = w1/w0 of gear 1
(w0 = sqrt(kt1/J1)/4 rad/s), mapped to the base frequency W (W = z1 omega with f0 = 0, the
mesh; W = z1 omega / lcm(z1, z2) with torque fluctuation); for a generic [system] --omega is
W itself. tau = w0 t; x, q, u, v = dx/dtau are dimensionless, dte_m = bc q is in metres.
The start (default) is the static equilibrium under the mean loads, at rest.
A blow-up (|x| > 1e12 or non-finite) ends with exit status 3 and the tau where it failed;
the periods integrated before it are kept in poincare.csv, timeseries.csv and
timeseries.nc (status 'failed', with the error)."""

EPILOG = common.parameter_help()

METHODS = ("newmark", "reference", "exact")


def float_list(text: str) -> tuple[float, ...]:
    """Comma-separated finite numbers (``0.1,-2,3e-3``)."""
    parts = [p for p in text.replace(" ", "").split(",")]
    try:
        values = tuple(float(p) for p in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"must be comma-separated numbers, one per DOF (got {text!r})") from None
    if not values or not all(math.isfinite(v) for v in values):
        raise argparse.ArgumentTypeError(f"must be finite numbers, one per DOF (got {text!r})")
    return values


def nonneg_int(text: str) -> int:
    """An integer >= 0."""
    try:
        value = int(text.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer >= 0 (got {text!r})") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be an integer >= 0 (got {text!r})")
    return value


def steps_int(text: str) -> int:
    """An integer >= 2 (steps per period)."""
    value = common.positive_int(text)
    if value < 2:
        raise argparse.ArgumentTypeError(f"must be an integer >= 2 (got {text!r})")
    return value


def add_model_options(parser: argparse.ArgumentParser) -> None:
    """``--preset``, ``--config``, ``--set`` (as :func:`common.add_problem_options`, without the
    harmonic-balance options: here ``--method`` chooses the integrator)."""
    g = parser.add_argument_group("problem (precedence: --set over --config over --preset)")
    g.add_argument("--preset", metavar="NAME",
                   help="gear parameter set to start from (table1: seed Table 1, SI units)")
    g.add_argument("--config", metavar="FILE.toml",
                   help="TOML config: preset/[gear] (SI units) or a generic dimensionless "
                   "[system]")
    g.add_argument("--set", metavar="NAME=VALUE", action="append", default=[], dest="sets",
                   help="override a gear parameter in SI units (e.g. ct1=100 [N m s/rad]) or "
                   "a config key path (system.damping=[[0.05]]); repeatable")
    common.add_debug_option(parser)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--omega", metavar="W", type=common.positive_float, required=True,
                        help="frequency, dimensionless: w1/w0 for a gear pair, the base "
                        "frequency W for a generic [system]")
    parser.add_argument("--periods", metavar="P", type=common.positive_int, required=True,
                        help="base periods T = 2 pi / W to record (count)")
    add_model_options(parser)
    g = parser.add_argument_group("integration")
    g.add_argument("--method", choices=METHODS, default="newmark",
                   help="newmark: compiled average-acceleration Newmark (default); reference: "
                   "solve_ivp (DOP853, rtol 1e-11) restarted at every contact change (slow, "
                   "accurate); exact: event-driven matrix exponentials of each contact state, "
                   "exact at every sample (time-invariant element stiffness)")
    g.add_argument("--steps-per-period", metavar="N", type=steps_int,
                   help="Newmark steps per base period (count >= 2; default 800 per period of "
                   "the fastest time scale: ceil(800 max(1, H, w_max/W))); for the reference "
                   "and exact methods the grid the recorded instants are taken from")
    g.add_argument("--transient", metavar="P0", type=nonneg_int, default=0,
                   help="base periods integrated and discarded before recording (count, "
                   "default 0)")
    g.add_argument("--record-every", metavar="K", type=common.positive_int,
                   help="keep every K-th step in timeseries.csv (count; default: about 200 "
                   "samples per period of the fastest time scale, the same grid for every "
                   "method)")
    g.add_argument("--full-resolution", action="store_true",
                   help="record every integration step (--record-every 1)")
    g.add_argument("--x0", metavar="X1,X2,...", type=float_list,
                   help="initial displacements at tau = 0, one per DOF, dimensionless "
                   "(default: the static equilibrium; write --x0=-1,2 if the first is "
                   "negative)")
    g.add_argument("--v0", metavar="V1,V2,...", type=float_list,
                   help="initial velocities dx/dtau, one per DOF (default: 0, at rest)")
    common.add_output_options(parser)


#: the option names of the study's inputs, for its error messages
OPTION_NAMES = {"omega": "--omega", "periods": "--periods", "x0": "--x0", "v0": "--v0",
                "record_every": "--record-every", "steps_per_period": "--steps-per-period",
                "method": "--method"}


def run(args: argparse.Namespace) -> int:
    with common.figure_worker() as figures:  # imports matplotlib on the other core
        return _run(args, figures)


def _run(args: argparse.Namespace, figures) -> int:
    from geardyn.io.config import resolve
    from geardyn.studies.timeresponse import settings_of, simulation

    # every input is validated before the output folder is touched
    problem = resolve(preset=args.preset, config=args.config, sets=args.sets)
    common.warn_risky(problem, harmonic_balance=False)
    record_every = 1 if args.full_resolution else args.record_every
    kw = dict(method=args.method, transient=args.transient,
              steps_per_period=args.steps_per_period, record_every=record_every,
              x0=args.x0, v0=args.v0, names=OPTION_NAMES)
    try:
        settings = settings_of(problem, args.omega, args.periods, **kw)
    except common.ConfigError as exc:
        raise common.UsageError(str(exc)) from None
    out = common.open_output(args, NAME, {"omega": float(args.omega), "preset": problem.preset,
                                          "problem": problem.document, **settings})
    with out.guard(), common.progress_bar(args.transient + args.periods,
                                          "simulate (base periods)") as bar:
        result = simulation(problem, args.omega, args.periods, progress=bar.to, **kw)
        result.write(out, figures=figures, attrs={"command_line": common.command_line(args)})
        if not result.success:  # what finished is written; exit status 3 with the error
            for line in result.summary():
                print(f"{line} in {out.path}")
            raise result.response.error
        r = result.response
        out.complete(steps=r.steps, wall_time_s=r.wall_time,
                     timing=common.timing(result.compute_s))
    for line in result.summary():
        print(line)
    print(f"  wrote {out.path}/{{{', '.join(out.outputs)}}}")
    return 0


def replot(directory) -> list:
    """Redraw ``timeseries.png`` from the folder's saved data (nothing re-integrated)."""
    from geardyn.plots.timeseries import replot as redraw

    return redraw(directory)
