"""Titles shared by the figures."""

from __future__ import annotations


def wrap_title(title: str, width: int = 96) -> str:
    """``title`` with every line wrapped at ``width`` characters (figure titles)."""
    import textwrap

    return "\n".join("\n".join(textwrap.wrap(line, width)) or line
                     for line in title.splitlines())
