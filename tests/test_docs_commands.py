"""The user guide's commands are commands the tool takes: every ``geardyn ...`` line of its
``bash`` blocks parses with the command line's own parser (options renamed or removed fail)."""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import pytest

from geardyn.cli.main import build_parser

GUIDE = Path(__file__).resolve().parents[1] / "docs" / "guide.md"


def _commands() -> list[str]:
    out = []
    for block in re.findall(r"```bash\n(.*?)```", GUIDE.read_text(encoding="utf-8"), re.S):
        for line in block.replace("\\\n", " ").splitlines():
            line = line.split("#")[0].strip()
            if line.startswith("geardyn "):
                out.append(line)
    return out


def test_the_guide_has_commands():
    assert len(_commands()) >= 10


@pytest.mark.parametrize("line", _commands())
def test_guide_command_parses(line):
    argv = shlex.split(line)[1:]
    args = build_parser(argv[0]).parse_args(argv)
    assert args.command == argv[0]
