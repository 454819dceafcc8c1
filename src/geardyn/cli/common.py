"""What every subcommand shares: option groups, argument types and the problem/output helpers.

Kept free of heavy imports (pydantic, matplotlib, xarray, ...): they are imported inside the
functions that need them, so ``geardyn --help`` stays fast.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Mapping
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
