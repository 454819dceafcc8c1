"""The ``geardyn`` command line.

``main(argv) -> int`` parses the arguments, runs one subcommand and maps every outcome to an
exit status with at most one line on stderr:

* 0: success;
* 2: bad input (unknown option, malformed number, missing file, unwritable output folder,
  contradictory options, invalid parameter): ``geardyn: error: ...``;
* 3: numerical failure (:class:`~geardyn.errors.NumericalError`, e.g. no convergence):
  ``geardyn: numerical failure: ...`` with where and the residual; finished results are kept;
* 4: a sweep lost its cluster (the Dask scheduler went away): ``geardyn: error: ...`` naming
  the address and how many chunks are saved; rerunning the command resumes;
* 130 / 143: interrupted by SIGINT (Ctrl-C) / SIGTERM: ``geardyn: error: interrupted ...``
  with what was kept; a sweep (bifurcation, basins) resumes when rerun;
* 1: anything unexpected: ``geardyn: internal error: ...`` (``--debug`` shows the traceback).

Subcommands live in one module each, listed in :data:`COMMANDS`. A subcommand module defines

* ``NAME`` (the subcommand), ``HELP`` (one line for ``geardyn --help``), ``DESCRIPTION``
  (for its own ``--help``; state the units) and optionally ``EPILOG``;
* ``add_arguments(parser)``: its options, usually via
  :func:`geardyn.cli.common.add_problem_options` / :func:`~geardyn.cli.common.add_output_options`;
* ``run(args) -> int``: the work (``args.argv`` holds the raw argument list).

Module-level imports of a subcommand must stay light (numpy at most): ``geardyn --help``
imports every subcommand module.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import os
import signal
import sys
import threading
import traceback
import warnings
from collections.abc import Sequence
from types import ModuleType

from geardyn import interrupts
from geardyn.cli.common import UsageError, add_debug_option
from geardyn.errors import (
    ConfigError,
    ExecutorLost,
    Interrupted,
    NumericalError,
    interrupt_cause,
)

#: subcommand modules, in ``--help`` order; adding a subcommand = adding its module here
COMMANDS: tuple[str, ...] = (
    "geardyn.cli.check",
    "geardyn.cli.solve",
    "geardyn.cli.simulate",
    "geardyn.cli.compare",
    "geardyn.cli.frc",
    "geardyn.cli.plot",
    "geardyn.cli.bifurcation",
    "geardyn.cli.basins",
    "geardyn.cli.map",
    "geardyn.cli.paper",
)

EXIT_OK = 0
EXIT_INTERNAL = 1
EXIT_USAGE = 2
EXIT_NUMERICAL = 3
#: a sweep lost its execution resources (the Dask scheduler): finished chunks are kept
EXIT_LOST = 4
EXIT_INTERRUPTED = 130

DESCRIPTION = """\
Nonlinear dynamics of gear pairs with backlash: periodic steady states by the incremental
harmonic balance method or by shooting on the exact piecewise-linear flow, time responses,
bifurcation diagrams and two-parameter maps. Gear parameters are SI; the solver works in
dimensionless form (tau = w0 t, frequencies in units of w0). Run 'geardyn COMMAND --help' for
the units of each command."""


class ArgumentParser(argparse.ArgumentParser):
    """argparse without the usage dump: every parse error becomes one :class:`UsageError`."""

    def error(self, message: str) -> None:  # type: ignore[override]
        command = self.prog.removeprefix("geardyn").strip()
        raise UsageError(f"{command}: {message}" if command else message)


def load_commands(names: Sequence[str] | None = None) -> list[ModuleType]:
    """Import the subcommand modules of :data:`COMMANDS` (or ``names``) and check their
    interface."""
    modules = []
    for name in COMMANDS if names is None else names:
        module = importlib.import_module(name)
        for attr in ("NAME", "HELP", "DESCRIPTION", "add_arguments", "run"):
            if not hasattr(module, attr):
                raise TypeError(f"subcommand module {name} lacks {attr}")
        if module.NAME != name.rsplit(".", 1)[-1]:  # main() finds a command by module name
            raise TypeError(f"subcommand module {name} has NAME {module.NAME!r}")
        modules.append(module)
    return modules


def build_parser(only: str | None = None) -> ArgumentParser:
    """The full parser: global options and one sub-parser per registered subcommand.

    ``only`` (a subcommand name) registers just that subcommand: what :func:`main` uses when
    the command line names one, so that running a command does not import (and, with
    ``PYTHONDONTWRITEBYTECODE``, compile) the other eight modules. Parsing and the messages of
    that subcommand are the same as with the full parser.
    """
    from geardyn import __version__

    parser = ArgumentParser(prog="geardyn", description=DESCRIPTION, allow_abbrev=False,
                            formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--version", action="version", version=f"geardyn {__version__}")
    add_debug_option(parser)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", title="commands")
    names = [f"geardyn.cli.{only}"] if only is not None else None
    for module in load_commands(names):
        p = sub.add_parser(module.NAME, help=module.HELP, description=module.DESCRIPTION,
                           epilog=getattr(module, "EPILOG", None), allow_abbrev=False,
                           formatter_class=argparse.RawDescriptionHelpFormatter)
        module.add_arguments(p)
        p.set_defaults(run=module.run)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``geardyn`` with ``argv`` (default ``sys.argv[1:]``); return the exit status."""
    import time

    from geardyn.cli import common

    common.COMMAND_START.append(time.perf_counter())
    if sys.stderr.isatty():
        common.notice_compilation()
    args_list = [str(a) for a in (sys.argv[1:] if argv is None else argv)]
    debug = "--debug" in args_list  # known even when parsing fails
    with warnings.catch_warnings(), _signals_interrupt():
        warnings.showwarning = _show_warning
        try:
            parser = build_parser(_named_command(args_list))
            args = parser.parse_args(args_list)
            if args.command is None:
                names = ", ".join(m.rsplit(".", 1)[-1] for m in COMMANDS)
                raise UsageError(f"missing command (choose from {names}; see geardyn --help)")
            args.argv = args_list
            from geardyn import aot
            from geardyn.harmonic import kernels

            aot.check_environment()
            with kernels.command_defaults():  # never numba's start-up for a short command
                return int(args.run(args) or EXIT_OK)
        except SystemExit as exc:  # --help and --version exit through argparse
            code = exc.code
            return code if isinstance(code, int) else (EXIT_OK if code is None else EXIT_USAGE)
        except ConfigError as exc:
            return _fail(EXIT_USAGE, "error", str(exc), debug)
        except NumericalError as exc:
            return _fail(EXIT_NUMERICAL, "numerical failure", str(exc), debug)
        except ExecutorLost as exc:
            return _fail(EXIT_LOST, "error", str(exc), debug)
        except KeyboardInterrupt as exc:  # Ctrl-C or SIGTERM (Interrupted): 128 + signum
            signum = int(getattr(exc, "signum", signal.SIGINT))
            message = str(exc) or "interrupted"
            if not isinstance(exc, Interrupted):
                message = f"interrupted ({signal.Signals(signum).name})"
            return _fail(128 + signum, "error", message, debug)
        except BrokenPipeError:
            # stdout closed by the reader (e.g. piped into head): results are on disk already
            try:
                sys.stdout = open(os.devnull, "w")  # noqa: SIM115 - silence the final flush
            except OSError:
                pass
            return EXIT_OK
        except Exception as exc:
            cause = interrupt_cause(exc)  # an interrupt raised inside a compiled kernel
            if cause is not None:
                signum = int(getattr(cause, "signum", signal.SIGINT))
                return _fail(128 + signum, "error", str(cause) or "interrupted", debug)
            hint = "" if debug else " (run with --debug for the traceback)"
            return _fail(EXIT_INTERNAL, "internal error",
                         f"{type(exc).__name__}: {exc}{hint}", debug)


@contextlib.contextmanager
def _signals_interrupt():
    """SIGINT and SIGTERM raise :class:`~geardyn.errors.Interrupted` (once: a second signal
    during the clean-up is ignored), so that both end a run cleanly: finished results stay,
    the manifest says ``interrupted``, the exit status is ``128 + signum``. Only in the main
    thread (elsewhere Python cannot install handlers); the previous handlers are restored."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    fired = []

    def handler(signum, frame):  # noqa: ANN001
        if fired:
            return
        fired.append(signum)
        exc = Interrupted(f"interrupted ({signal.Signals(signum).name})", signum=signum)
        if not interrupts.hold(exc):  # inside a critical section it is raised at its end
            raise exc

    previous = {}
    try:
        for sig in (signal.SIGINT, signal.SIGTERM):
            previous[sig] = signal.signal(sig, handler)
        yield
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old if old is not None else signal.SIG_DFL)


def _named_command(args: Sequence[str]) -> str | None:
    """The subcommand ``args`` run, if it is certain before parsing: the first argument after
    any ``--debug`` is a registered subcommand name. Anything else (``--help``, ``--version``,
    a typo, no command) gets the full parser and its messages."""
    names = {m.rsplit(".", 1)[-1] for m in COMMANDS}
    for a in args:
        if a == "--debug":
            continue
        return a if a in names else None
    return None


def entry() -> None:
    """Console-script entry point."""
    import geardyn.plots  # light: neither matplotlib nor numpy

    geardyn.plots.LEAN_IMPORT = True  # this process only writes figures
    sys.exit(main())


def _fail(status: int, kind: str, message: str, debug: bool) -> int:
    if debug:
        traceback.print_exc(file=sys.stderr)
    print(f"geardyn: {kind}: {_one_line(message)}", file=sys.stderr)
    return status


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:  # noqa: ANN001
    """Warnings as one line each (``geardyn: warning: ...``), not the default two."""
    print(f"geardyn: warning: {_one_line(str(message))}", file=sys.stderr)


def _one_line(text: str) -> str:
    return " ".join(str(text).split()) or "(no message)"


if __name__ == "__main__":  # pragma: no cover
    entry()
