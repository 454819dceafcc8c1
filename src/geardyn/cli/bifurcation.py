"""``geardyn bifurcation``: Poincare bifurcation diagram against a parameter, resumable."""

from __future__ import annotations

import argparse
import math
import time
from typing import Any

from geardyn.cli import common

NAME = "bifurcation"
HELP = "Poincare bifurcation diagram against a parameter (parallel, resumable)"
DESCRIPTION = """\
Poincare bifurcation diagram (seed Figs. 5a, 6a, 7a): for each of --steps values of --param
from --from to --to, integrate --transient base periods (--integrator: exact where it applies,
else Newmark), then record --record periods and sample q = x1 - x2 (gear pair; the first
element's q = w . x of a [system]) and dq = dq/dtau once per base period T = 2 pi / W at
tau = k T. Every (value, run) is classified as periodic (period n: the points form n
clusters), quasi-periodic (largest Lyapunov exponent ~ 0) or chaotic (positive exponent;
from the tangent dynamics), with its impact regime and spectrum. Writes to --out DIR:
  poincare.csv    param,run,q,dq: one row per Poincare point
  motion.csv      param,run,motion,period,lyapunov,impact,... per (value, run); lyapunov per
                  unit tau (lyapunov_per_period: per base period)
  regimes.json    parameter ranges of each motion and impact regime (and regimes.txt)
  bifurcation.png q vs the parameter coloured by motion;  bifurcation.nc  everything (netCDF)
  config.toml     the resolved input;  run.json  the manifest;  chunks/  finished chunks
Rerunning the same command on DIR resumes: finished chunks are not recomputed (also after
kill -9) and the final files come out identical.

--param: any gear parameter by name in SI units (c0, e0, f0, Tdm, km, b, ...), omega (the
dimensionless rotational frequency w1/w0 of a gear pair; the base frequency W of a generic
[system]), or a key path of a generic [system] (system.damping[1][1]). --omega fixes the
frequency when another parameter is swept. Modes: fresh (default: every value from the static
equilibrium, runs 1..K-1 from a seeded spread around it, to expose coexisting attractors;
parallel over values), up / down (the final state of each value starts the next, from the
smallest to the largest value or back; each run is a sequential chain, checkpointed after
every value). Tasks run on --jobs local processes (default: every core) or a Dask cluster
(--scheduler tcp://HOST:PORT); results do not depend on either."""

EPILOG = common.parameter_help()


# -- option groups shared with geardyn basins ---------------------------------------------------


def add_record_options(parser: argparse.ArgumentParser) -> None:
    g = parser.add_argument_group("integration and classification")
    g.add_argument("--transient", metavar="P", type=common.positive_int, default=300,
                   help="base periods integrated and discarded per point (default 300; ends "
                   "early once the motion is periodic to --settle-tol)")
    g.add_argument("--settle-tol", metavar="TOL", type=float, default=1e-12,
                   help="end a transient early once its Poincare points repeat with a period "
                   "n <= 16 to TOL of their size on 3 returns in a row: periodic to "
                   "round-off, the periods left change nothing (default 1e-12; 0: every "
                   "transient period)")
    g.add_argument("--record", metavar="P", type=common.positive_int, default=100,
                   help="base periods recorded per point: one Poincare point each "
                   "(default 100, at least 4)")
    g.add_argument("--steps-per-period", metavar="N", type=common.positive_int,
                   help="Newmark steps per base period (default: 400 per fastest period, "
                   "rounded up to a multiple of the samples; converged to ~1e-5 of the "
                   "motion's range, see analysis/poincare.py)")
    g.add_argument("--samples-per-period", metavar="M", type=common.positive_int,
                   help="waveform samples per base period for the spectrum (default: power "
                   "of two >= 4 (H + 1), at least 32; H the highest excitation harmonic)")
    g.add_argument("--integrator", choices=("exact", "newmark"),
                   help="time integrator of each attractor's recording: exact (event-driven "
                   "matrix exponentials, no step error; the default whenever every element "
                   "stiffness is time-invariant) or newmark (compiled, any stiffness)")
    g.add_argument("--no-lyapunov", action="store_true",
                   help="skip the tangent dynamics (about 20%% faster; without the exponent "
                   "non-periodic motion is reported as quasi-periodic)")
    g.add_argument("--period-tol", metavar="TOL", type=common.positive_float, default=1e-3,
                   help="periodic if points return within TOL of the motion's scale "
                   "(peak-to-peak of q and dq; default 1e-3)")
    g.add_argument("--max-period", metavar="N", type=common.positive_int, default=32,
                   help="largest period tested, in base periods (default 32)")
    g.add_argument("--lyapunov-tol", metavar="TOL", type=common.positive_float, default=0.02,
                   help="|largest Lyapunov exponent x T| counted as zero (per base period; "
                   "default 0.02)")


def add_executor_options(parser: argparse.ArgumentParser) -> None:
    g = parser.add_argument_group("execution (does not change the results)")
    g.add_argument("--jobs", metavar="J", type=common.positive_int,
                   help="local worker processes (default: every core; 1: this process)")
    g.add_argument("--scheduler", metavar="ADDR",
                   help="run on a Dask cluster, e.g. tcp://HOST:8786 (instead of --jobs)")
    g.add_argument("--chunk-size", metavar="C", type=common.positive_int,
                   help="values (bifurcation, fresh mode), grid rows (basins) or omegas (map) "
                   "per task "
                   "(default: about 0.3 s of work, at least 16 tasks)")
    g.add_argument("--progress", action=argparse.BooleanOptionalAction, default=None,
                   help="progress bar on stderr (default: when stderr is a terminal)")


def record_settings(args: argparse.Namespace) -> Any:
    from geardyn.analysis.poincare import RecordSettings
    from geardyn.errors import ConfigError

    if args.record < 4:
        raise common.UsageError(f"--record: must be an integer >= 4 (got {args.record})")
    try:
        return RecordSettings(transient=args.transient, record=args.record,
                              steps_per_period=args.steps_per_period,
                              samples_per_period=args.samples_per_period,
                              lyapunov=not args.no_lyapunov, settle_tol=args.settle_tol)
    except ConfigError as exc:  # the library's rule, under the option's name
        field, _, rule = str(exc).partition(":")
        raise common.UsageError(f"--{field.replace('_', '-')}:{rule}") from None


def classify_options(args: argparse.Namespace) -> Any:
    from geardyn.analysis.classify import ClassifyOptions

    return ClassifyOptions(period_tol=args.period_tol, max_period=args.max_period,
                           lyapunov_tol=args.lyapunov_tol)


def executor(args: argparse.Namespace) -> Any:
    from geardyn.sweeps.executor import make_executor

    if args.scheduler is not None and args.jobs is not None:
        raise common.UsageError("--jobs and --scheduler exclude each other")
    return make_executor(jobs=args.jobs, scheduler=args.scheduler)


class ManifestTicker:
    """Records the chunk count in ``run.json`` as chunks finish (at most every 2 s)."""

    def __init__(self, out: Any, total: int) -> None:
        self.out, self.total = out, total
        self.done = self.computed = 0
        self.last = 0.0

    def __call__(self, key: str, computed: bool) -> None:
        self.done += 1
        self.computed += int(computed)
        now = time.monotonic()
        if now - self.last > 2.0 or self.done == self.total:
            self.last = now
            self.out.update(chunks={"dir": "chunks", "done": self.done, "total": self.total,
                                    "computed_this_run": self.computed})


def numerical(where: str):  # noqa: ANN201 - a context manager
    """Map arithmetic failures inside the numerics to :class:`NumericalError` (exit 3)."""
    import contextlib

    from geardyn.errors import NumericalError

    @contextlib.contextmanager
    def guard():
        try:
            yield
        except (ArithmeticError, FloatingPointError) as exc:
            raise NumericalError(f"{where}: {type(exc).__name__}: {exc}") from exc

    return guard()


def closing(ex: Any):  # noqa: ANN201 - a context manager
    """Close the executor ``ex`` after the block; abort it (terminate its workers at once) if
    the block was interrupted (Ctrl-C, SIGTERM)."""
    import contextlib

    @contextlib.contextmanager
    def guard():
        try:
            yield ex
        except KeyboardInterrupt:
            getattr(ex, "abort", ex.close)()
            raise
        finally:
            ex.close()

    return guard()


def stopped(out: Any, result: Any) -> int:
    """The exit of a sweep that did not finish (interrupted, or its cluster lost): record it
    in ``run.json`` and print one line; the saved chunks are kept and a rerun resumes.
    Exit status ``128 + signum`` for a signal, :data:`~geardyn.cli.main.EXIT_LOST` for a lost
    cluster."""
    import signal
    import sys

    from geardyn.cli.main import EXIT_LOST

    out.update(status=result.status.value, error=result.message)
    print(f"geardyn: error: {' '.join(result.message.split())}", file=sys.stderr)
    if result.status.value == "interrupted":
        return 128 + int(signal.Signals[result.signal or "SIGINT"])
    return EXIT_LOST


# -- the subcommand ------------------------------------------------------------------------------


def add_arguments(parser: argparse.ArgumentParser) -> None:
    s = parser.add_argument_group("sweep")
    s.add_argument("--param", metavar="NAME", required=True,
                   help="swept parameter: a gear parameter (SI units), omega, or a [system] "
                   "key path")
    s.add_argument("--from", dest="start", metavar="A", type=common.finite_float, required=True,
                   help="first value (units of --param)")
    s.add_argument("--to", dest="stop", metavar="B", type=common.finite_float, required=True,
                   help="last value (units of --param)")
    s.add_argument("--steps", metavar="N", type=common.positive_int, required=True,
                   help="number of values, evenly spaced from A to B inclusive")
    s.add_argument("--omega", metavar="W", type=common.positive_float,
                   help="fixed frequency, dimensionless: w1/w0 for a gear pair, W for a "
                   "[system] (required unless --param omega)")
    s.add_argument("--mode", choices=("fresh", "up", "down"), default="fresh",
                   help="fresh: every value anew (default); up/down: carry the state over "
                   "from smaller to larger values / back")
    s.add_argument("--runs", metavar="K", type=common.positive_int, default=1,
                   help="initial conditions per value (fresh) or chains (up/down); run 0 "
                   "starts at the static equilibrium (default 1)")
    s.add_argument("--seed", metavar="S", type=int, default=0,
                   help="seed of the initial spread of runs >= 1 (default 0)")
    s.add_argument("--spread", metavar="X", type=common.finite_float, default=2.0,
                   help="initial spread of runs >= 1, in half gaps (velocities: times the "
                   "highest natural frequency); default 2")
    s.add_argument("--hb", action="store_true",
                   help="overlay the period-1 harmonic balance branch over the same range "
                   "(continuation with Floquet stability; its q at tau = k T, the Poincare "
                   "section: stable solid, unstable dashed); written to hb.csv")
    add_record_options(parser)
    add_executor_options(parser)
    common.add_problem_options(parser)
    common.add_output_options(parser)


def _values(args: argparse.Namespace) -> tuple[float, ...]:
    import numpy as np

    if args.steps == 1 and args.start != args.stop:
        raise common.UsageError("--steps 1: needs --from equal to --to")
    return tuple(float(v) for v in np.linspace(args.start, args.stop, args.steps))


def run(args: argparse.Namespace) -> int:
    from geardyn.studies.diagram import SweepPlan, parameter

    problem = common.resolve_problem(args)
    common.warn_risky(problem, harmonic_balance=False)
    if args.seed < 0:
        raise common.UsageError(f"--seed: must be an integer >= 0 (got {args.seed})")
    if args.spread < 0:
        raise common.UsageError(f"--spread: must be >= 0 (got {args.spread})")
    name = args.param.strip()
    if name == "omega" and args.omega is not None:
        raise common.UsageError("--omega: not used with --param omega (give --from/--to)")
    spec = parameter(problem, name, args.omega)
    values = _values(args)
    for v in values:  # every value must give a valid system: bad input fails before any work
        _, W = spec.build(v)
        if not (math.isfinite(W) and W > 0):
            raise common.UsageError(f"--param {name}={v:g}: gives a base frequency W = {W!r}")
    plan = SweepPlan(spec, values, mode=args.mode, runs=args.runs, seed=args.seed,
                     spread=args.spread, settings=record_settings(args),
                     classify=classify_options(args), values_per_chunk=args.chunk_size,
                     integrator=args.integrator)
    identity = {"sweep": plan.identity(), "preset": problem.preset, "problem": problem.document}
    ex = executor(args)
    with closing(ex):
        out = common.open_output(args, NAME, identity)
        return _compute(args, problem, plan, ex, out)


def _compute(args: argparse.Namespace, problem: Any, plan: Any, ex: Any, out: Any) -> int:
    from geardyn.studies.diagram import run_sweep
    from geardyn.sweeps.progress import Progress
    from geardyn.sweeps.store import ChunkStore

    store = ChunkStore(out.path, out.fingerprint)
    total = plan.n_chunks()
    ticker = ManifestTicker(out, total)
    with out.guard():
        out.update(executor=ex.describe(), chunks={"dir": "chunks", "done": 0, "total": total})
        with numerical(f"bifurcation in {plan.name}"), \
                Progress(total, f"bifurcation {plan.name}", enabled=args.progress) as bar:
            result = run_sweep(plan, executor=ex, store=store, progress=bar, on_chunk=ticker,
                               problem=problem, hb=args.hb)
        if not result.success:
            return stopped(out, result)
        result.write(out, attrs={"command_line": common.command_line(args)})
        out.complete(points=len(result.points), counts=result.counts(),
                     computed_chunks=ticker.computed, resumed_chunks=total - ticker.computed,
                     wall_time=result.compute_s, timing=common.timing(result.compute_s))
    lines = result.report()
    print(lines[0] + f"; {ticker.computed} of {total} chunks computed ({ex.describe()})")
    print(lines[1])
    print(f"  wrote {out.path}/{{{', '.join(out.outputs)}}}")
    return 0


def replot(directory) -> list:
    """Redraw ``bifurcation.png`` from ``poincare.csv``, ``motion.csv`` and the figure
    settings saved in ``bifurcation.nc``: nothing re-integrated."""
    from pathlib import Path

    from geardyn.io.store import float_columns, read_csv, saved_attr, write_figure
    from geardyn.plots.bifurcation import draw_bifurcation

    d = Path(directory)
    points = float_columns(read_csv(d / "poincare.csv"), ["param", "q"])
    motions = read_csv(d / "motion.csv")["motion"]
    figure = saved_attr(d / "bifurcation.nc", "figure")
    hb = None
    if (d / "hb.csv").is_file():
        hb = float_columns(read_csv(d / "hb.csv"), ["param", "q", "stable"])
    fig = draw_bifurcation(points["param"], points["q"], motions, x_label=figure["x_label"],
                           q_label=figure["q_label"], dte_scale=figure["dte_scale"],
                           title=figure["title"], hb=hb)
    return [write_figure(d / "bifurcation.png", fig)]
