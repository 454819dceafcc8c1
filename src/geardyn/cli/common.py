"""What every subcommand shares: option groups, argument types and the problem/output helpers.

Kept free of heavy imports (pydantic, matplotlib, xarray, ...): they are imported inside the
functions that need them, so ``geardyn --help`` stays fast.
"""

from __future__ import annotations

import argparse
import contextlib
import math
from collections.abc import Iterator, Mapping
from typing import TYPE_CHECKING, Any

from geardyn.errors import ConfigError

if TYPE_CHECKING:
    from geardyn.io.config import Problem
    from geardyn.io.store import OutputFolder


class UsageError(ConfigError):
    """Bad command-line usage (unknown option, malformed value, contradictory options)."""


# -- argument types (argparse turns ArgumentTypeError into a one-line usage error) ------------


def positive_int(text: str) -> int:
    """An integer >= 1."""
    try:
        value = int(text.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer >= 1 (got {text!r})") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be an integer >= 1 (got {text!r})")
    return value


def finite_float(text: str) -> float:
    """A finite number."""
    try:
        value = float(text.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number (got {text!r})") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be a finite number (got {text!r})")
    return value


def positive_float(text: str) -> float:
    """A finite number > 0."""
    value = finite_float(text)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"must be a finite number > 0 (got {text!r})")
    return value


def float_list(text: str) -> tuple[float, ...]:
    """Finite numbers ``V1,V2,...`` (at least one)."""
    try:
        vals = tuple(float(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be numbers V1,V2,... (got {text!r})") from None
    if not vals or not all(math.isfinite(v) for v in vals):
        raise argparse.ArgumentTypeError(f"must be finite numbers V1,V2,... (got {text!r})")
    return vals


# -- help texts --------------------------------------------------------------------------------

UNITS_HELP = """\
units:
  gear parameters (--set NAME=VALUE, [gear]) are SI; everything the solver sees is
  dimensionless: x_i = rb_i theta_i / bc, tau = w0 t with w0 = sqrt(kt1/J1)/4 [rad/s],
  frequencies in units of w0 (omega = w1/w0 for a gear pair; W = base frequency), the
  dynamic transmission error dte = bc q in metres. A generic [system] is dimensionless."""


def parameter_help() -> str:
    """Epilog listing every gear parameter with its unit (for the subcommands' --help)."""
    from geardyn.model.params import PARAMETERS, PRESETS

    width = max(map(len, PARAMETERS))
    uwidth = max(len(u) for u, _, _ in PARAMETERS.values()) + 2
    lines = [UNITS_HELP, "", f"gear parameters (presets: {', '.join(PRESETS)}):"]
    for name, (unit, description, _) in PARAMETERS.items():
        lines.append(f"  {name:<{width}}  {'[' + unit + ']':<{uwidth}}  {description}")
    return "\n".join(lines)


# -- option groups ------------------------------------------------------------------------------


def add_problem_options(parser: argparse.ArgumentParser) -> None:
    """``--preset``, ``--config``, ``--set``; solver options ``--harmonics``, ``--method``."""
    g = parser.add_argument_group("problem (precedence: --set over --config over --preset)")
    g.add_argument("--preset", metavar="NAME",
                   help="gear parameter set to start from (table1: seed Table 1 as printed; paper: "
                   "Table 1 with b = 2e-5 m, ct1 = ct2 = 20 N m s/rad, e0 = 0.3, f0 = 0; SI units)")
    g.add_argument("--config", metavar="FILE.toml",
                   help="TOML config: preset/[gear] (SI units) or a generic dimensionless "
                   "[system], and [solver]")
    g.add_argument("--set", metavar="NAME=VALUE", action="append", default=[], dest="sets",
                   help="override a gear parameter in SI units (e.g. km=6e8 [N/m], z1=25) or "
                   "a config key path (solver.tol=1e-8, system.backlash[1].half_gap=0.5); "
                   "repeatable")
    s = parser.add_argument_group("solver")
    s.add_argument("--harmonics", metavar="H", type=positive_int,
                   help="harmonics kept in the Fourier series (count; default: 15 per mesh "
                   "harmonic for a gear pair, 15 x the highest excitation harmonic for a "
                   "[system])")
    s.add_argument("--method", choices=("exact", "aft"),
                   help="dead-zone projection: exact piecewise integration (default) or "
                   "alternating frequency-time")
    add_debug_option(parser)


def add_solver_option(parser: argparse.ArgumentParser) -> None:
    """``--solver hb|shooting`` (the ``[solver] solver`` key)."""
    parser.add_argument("--solver", choices=("hb", "shooting"),
                        help="periodic solver: hb (harmonic balance, default) or shooting "
                        "(Newton on the exact Poincare map: exact orbits and multipliers; "
                        "time-invariant element stiffness); config key solver.solver")


def add_output_options(parser: argparse.ArgumentParser, *, required: bool = True) -> None:
    """``--out DIR`` and ``--force``."""
    g = parser.add_argument_group("output")
    g.add_argument("--out", metavar="DIR", required=required,
                   help="output folder (created; holds run.json and the results)")
    g.add_argument("--force", action="store_true",
                   help="overwrite an output folder that holds a different run")


def add_debug_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--debug", action="store_true",
                        help="print the Python traceback of any error")


# -- helpers for run() ----------------------------------------------------------------------------


def resolve_problem(args: argparse.Namespace, *, config: str | None = None,
                    solver: Mapping[str, Any] | None = None) -> Problem:
    """The :class:`~geardyn.io.config.Problem` of the common options (and ``solver`` extras).

    ``config`` is a config path given another way (e.g. a positional argument); it may not
    contradict ``--config``.
    """
    from geardyn.io.config import resolve

    path = args.config
    if config is not None:
        if path is not None and path != config:
            raise UsageError(f"config given twice: {config} and --config {path}")
        path = config
    options = {"harmonics": args.harmonics, "method": args.method, **(solver or {})}
    return resolve(preset=args.preset, config=path, sets=args.sets, solver=options)


def open_output(args: argparse.Namespace, command: str,
                parameters: Mapping[str, Any]) -> OutputFolder:
    """Create and guard ``--out`` for this run (see :class:`~geardyn.io.store.OutputFolder`).

    Call it after every input has been validated and before computing: bad input writes
    nothing, an unusable folder fails before any work is done.
    """
    from geardyn.io.store import OutputFolder

    return OutputFolder(args.out, command=command, arguments=getattr(args, "argv", []),
                        parameters=parameters, force=args.force).prepare()


# -- running a study ------------------------------------------------------------------------------

#: ``time.perf_counter()`` when :func:`geardyn.cli.main.main` started (``timing.command_s``)
COMMAND_START: list[float] = []


#: what a terminal reads when the kernels compile (once per process)
COMPILE_NOTICE = ("geardyn: compiling the numerical kernels (the first run on this machine "
                  "takes up to half a minute; later runs load them from numba's cache)")


#: the pending notice's remover (one notice per process, however many commands it runs)
_NOTICE: list = []


def notice_compilation() -> None:
    """Say :data:`COMPILE_NOTICE` on stderr when the first kernel of this process starts
    to compile (nothing when every kernel loads from the cache)."""
    import sys

    from geardyn import jit

    if _NOTICE:
        return

    def tell(name: str, seconds: float | None) -> None:
        if seconds is None:
            print(COMPILE_NOTICE, file=sys.stderr, flush=True)
            _NOTICE[0]()

    _NOTICE.append(jit.on_compilation(tell))


def command_line(args: argparse.Namespace) -> str:
    """The shell-quoted ``geardyn ...`` command line of this run (provenance)."""
    import shlex

    return shlex.join(["geardyn", *getattr(args, "argv", [])])


def timing(compute_s: float | None = None) -> dict[str, Any]:
    """``run.json``'s ``timing``: the wall time of the whole command so far
    (``command_s``, from the start of :func:`geardyn.cli.main.main`) and of its
    computation (``compute_s``), the kernel compilation it paid in this process
    (``compile_s``: 0 when every kernel loaded from numba's cache; a sweep's worker
    processes compile on their own), with the machine and the kernel policy they ran with."""
    import os
    import platform
    import time

    from geardyn import aot, jit
    from geardyn.harmonic import kernels

    out: dict[str, Any] = {"command_s": (time.perf_counter() - COMMAND_START[-1]
                                         if COMMAND_START else None),
                           "compute_s": compute_s,
                           "compile_s": round(jit.compiled_seconds(), 3)}
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as fh:
            for line in fh:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    out["machine"] = {"cpu": cpu, "cores": os.cpu_count(), "python": platform.python_version(),
                      "platform": platform.platform()}
    out["kernels"] = kernels.policy()
    # which kernel units ran compiled ahead of time (the rest, if used, JIT: geardyn.aot)
    out["kernels_ahead_of_time"] = aot.loaded()
    return out


@contextlib.contextmanager
def live_status(description: str) -> Iterator[Any]:
    """A live status line on a terminal for the block (:class:`geardyn.sweeps.progress.
    LiveStatus`); silent in pipes and tests."""
    from geardyn.sweeps.progress import LiveStatus

    with LiveStatus(description) as status:
        yield status


class _Bar:
    def __init__(self, bar: Any) -> None:
        self.bar = bar

    def to(self, done: int, total: int) -> None:  # noqa: ARG002
        """Move the bar to ``done`` (a progress callback ``(done, total)``)."""
        self.bar.advance(done - self.bar.done)


@contextlib.contextmanager
def progress_bar(total: int, description: str) -> Iterator[_Bar]:
    """A progress bar on a terminal for the block (:class:`geardyn.sweeps.progress.
    Progress`; silent in pipes and tests); its ``to(done, total)`` is a progress callback."""
    from geardyn.sweeps.progress import Progress

    with Progress(total, description) as bar:
        yield _Bar(bar)


def interrupted(out: Any, result: Any, **fields: Any) -> int:
    """Record an interrupted run (its finished work already written), print the one line
    and return the exit status ``128 + signum``."""
    import signal
    import sys

    for sig in (signal.SIGINT, signal.SIGTERM):  # the writing is done: stay quiet now
        with contextlib.suppress(ValueError, OSError):
            signal.signal(sig, signal.SIG_IGN)
    name = result.signal or "SIGINT"
    out.update(status="interrupted", signal=name, **fields)
    print(f"geardyn: error: {result.message} in {out.path}; run the same command again to "
          f"resume", file=sys.stderr)
    return 128 + int(signal.Signals[name])


@contextlib.contextmanager
def figure_worker() -> Iterator[Any]:
    """A command's figure worker for the block (``None`` where there is none; see
    :mod:`geardyn.plots.worker`): started first, so that matplotlib is imported on the
    other core while the command reads its inputs and computes; ended on the way out."""
    from geardyn.plots import worker

    figures = worker.start()
    try:
        yield figures
    finally:
        if figures is not None:
            figures.close()


# -- warnings for risky settings -----------------------------------------------------------------

#: harmonics of the mesh frequency below which a gear pair's mesh is poorly resolved
MIN_MESH_HARMONICS = 3


class RiskWarning(UserWarning):
    """A setting that runs but may give a misleading answer (one ``geardyn: warning:`` line)."""


def risk_messages(problem: Problem, *, harmonic_balance: bool = True) -> list[str]:
    """The warnings :func:`warn_risky` issues for ``problem``, as text.

    * an undamped system (``C = 0``): no motion is attracting, a time integration never
      settles and the Floquet stability of a periodic solution is marginal at best;
    * (``harmonic_balance``) too few harmonics for the mesh (gear pair: fewer than
      :data:`MIN_MESH_HARMONICS` harmonics of the mesh frequency ``z1 omega``, which is
      harmonic ``mesh_harmonic`` of ``W``) or for the highest excitation harmonic of a
      generic system;
    * (``harmonic_balance``, method ``aft``) too few AFT samples for the harmonics: fewer than
      ``8 N + 2`` per period (the default rule; the dead zone's kinks alias below it).

    Settings that cannot work at all (``aft_samples < 2 N + 1``) are errors, not warnings:
    see :func:`check_solver`.
    """
    import numpy as np

    messages = []
    system = problem.system
    if not np.any(np.asarray(system.damping) != 0.0):
        what = ("ct1 = ct2 = cm = 0" if problem.is_gear_pair else "damping matrix C = 0")
        messages.append(f"damping: the system is undamped ({what}): no steady state attracts, "
                        f"time integrations do not settle and stability is marginal")
    if harmonic_balance:
        basis = problem.basis()
        N, m = basis.n_harmonics, basis.subharmonic
        if problem.gear is not None:
            h = problem.gear.mesh_harmonic
            if N < MIN_MESH_HARMONICS * h * m:
                messages.append(
                    f"harmonics: {N} harmonics hold only {N / (h * m):.3g} harmonic(s) of the "
                    f"mesh frequency (the mesh is harmonic {h} of W{'/' + str(m) if m > 1 else ''}"
                    f"); use --harmonics {MIN_MESH_HARMONICS * h * m} or more (default "
                    f"{15 * h * m})")
        else:
            top = system.max_harmonic()
            if top and N < top * m:
                messages.append(f"harmonics: {N} harmonics cannot represent excitation "
                                f"harmonic {top} of W; use --harmonics {top * m} or more")
        if problem.solver.method == "aft" and problem.solver.aft_samples is not None:
            need = 8 * N + 2
            if problem.solver.aft_samples < need:
                messages.append(f"solver.aft_samples: {problem.solver.aft_samples} AFT samples "
                                f"per period are too few for {N} harmonics (the dead zone's "
                                f"kinks alias below {need}); leave it unset for the default")
    return messages


def check_solver(problem: Problem) -> None:
    """Reject solver settings that cannot work (before any output is written)."""
    s = problem.solver
    N = problem.n_harmonics
    if s.method == "aft" and s.aft_samples is not None and s.aft_samples < 2 * N + 1:
        raise UsageError(f"solver.aft_samples: must be >= 2*harmonics+1 = {2 * N + 1} for "
                         f"{N} harmonics (got {s.aft_samples})")


def warn_unused_by_shooting(args: argparse.Namespace, shooting: bool) -> None:
    """``--method`` with shooting: one warning line (it selects the harmonic-balance
    dead-zone projection; shooting integrates the exact flow and does not use it)."""
    import warnings

    if shooting and getattr(args, "method", None) is not None:
        warnings.warn(f"--method {args.method}: selects the harmonic-balance dead-zone "
                      f"projection; --solver shooting integrates the exact flow and does not "
                      f"use it", RiskWarning, stacklevel=2)


def warn_risky(problem: Problem, *, harmonic_balance: bool = True) -> None:
    """Issue each of :func:`risk_messages` as a :class:`RiskWarning` (one stderr line each)."""
    import warnings

    if harmonic_balance:
        check_solver(problem)
    for message in risk_messages(problem, harmonic_balance=harmonic_balance):
        warnings.warn(message, RiskWarning, stacklevel=2)
