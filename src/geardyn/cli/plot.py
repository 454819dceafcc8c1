"""``geardyn plot DIR``: redraw the figures of a finished (or partial) run from its saved data.

The run's ``run.json`` names the command that made it; that command's module provides
``replot(directory) -> list[Path]``, which reads only the files in ``DIR`` (CSV, JSON, the
figure settings saved in the netCDF dataset) and never recomputes; the redrawn PNG is
byte-identical to the original.
"""

from __future__ import annotations

import argparse
import importlib
import json
from pathlib import Path

from geardyn.cli import common

NAME = "plot"
HELP = "redraw the figures of a run folder from its saved data alone"
DESCRIPTION = """\
Redraw every figure of the output folder DIR of a geardyn run (solve, frc, simulate,
compare, bifurcation, basins) from the data files it holds (CSV/JSON/netCDF), without
recomputing anything: the same PNG, byte for byte. The figures are overwritten atomically;
their axes keep the units of the run. A folder without the data (an unfinished run) is a
usage error (exit status 2)."""

EPILOG = common.parameter_help()


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("directory", metavar="DIR", help="output folder of a geardyn run")
    common.add_debug_option(parser)


def run(args: argparse.Namespace) -> int:
    from geardyn.errors import ConfigError

    d = Path(args.directory)
    manifest = d / "run.json"
    if not manifest.is_file():
        raise ConfigError(f"{d}: not a geardyn output folder (no run.json)")
    try:
        command = json.loads(manifest.read_text())["command"]
    except (OSError, ValueError, KeyError, TypeError):
        raise ConfigError(f"{manifest}: unreadable run manifest") from None
    try:
        module = importlib.import_module(f"geardyn.cli.{command}")
    except ImportError:
        raise ConfigError(f"{manifest}: unknown command {command!r}") from None
    replot = getattr(module, "replot", None)
    if replot is None:
        raise ConfigError(f"{d}: '{command}' runs have no figures to redraw")
    try:
        paths = replot(d)
    except (OSError, KeyError, ValueError) as exc:
        raise ConfigError(f"{d}: cannot redraw from the saved data ({type(exc).__name__}: "
                          f"{exc})") from None
    for p in paths:
        print(f"plot: wrote {p}")
    return 0
