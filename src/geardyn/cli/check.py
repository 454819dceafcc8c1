"""``geardyn check``: validate a config and print the resolved, nondimensionalised system.

This module is also the smallest template of a subcommand (see :mod:`geardyn.cli.main`).
"""

from __future__ import annotations

import argparse

from geardyn.cli import common

NAME = "check"
HELP = "validate a config and print the resolved, nondimensionalised system"
DESCRIPTION = """\
Validate a config (and/or --preset/--set) and print the resolved problem: for a gear pair
every SI parameter with its unit, the dimensionless coefficients (seed Eq. 8, corrected),
w0 [rad/s], the map from omega = w1/w0 to the base frequency W and the mesh harmonic; then
the dimensionless system M x'' + C x' + K x + sum_e load_e k_e g(w_e.x - E_e) = F and the
solver settings. Nothing is written. Exit status 0 if valid, 2 (one line on stderr) if not."""


def epilog() -> str:
    return common.parameter_help()


EPILOG = epilog()


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("config_file", nargs="?", metavar="CONFIG.toml",
                        help="config to check (same as --config)")
    common.add_problem_options(parser)


def run(args: argparse.Namespace) -> int:
    problem = common.resolve_problem(args, config=args.config_file)
    common.warn_risky(problem)
    print(problem.describe())
    print(f"OK: valid {'gear pair' if problem.is_gear_pair else 'system'}")
    return 0
