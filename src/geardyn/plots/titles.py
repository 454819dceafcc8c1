"""Titles shared by the figures."""

from __future__ import annotations

import re

#: where a title line may break: after the separators of its ``name = value`` items
_BREAKS = re.compile(r"(?<=[,;]) ")


def wrap_title(title: str, width: int = 96) -> str:
    """``title`` with every line wrapped at ``width`` characters (figure titles), broken
    after a ``,`` or ``;`` so that an item such as ``bc = 1e-05 m`` stays on one line (an
    item longer than ``width`` is broken at its spaces)."""
    import textwrap

    out: list[str] = []
    for line in title.splitlines() or [""]:
        current = ""
        for item in _BREAKS.split(line):
            trial = f"{current} {item}" if current else item
            if len(trial) <= width or not current:
                current = trial
            else:
                out.append(current)
                current = item
        out.extend(textwrap.wrap(current, width) or [current])
    return "\n".join(out)
