"""Critical sections that a signal may not split.

The command line turns SIGINT and SIGTERM into :class:`~geardyn.errors.Interrupted`
(:func:`geardyn.cli.main.main`). Some pairs of actions must happen together or not at all:
saving a continuation point to the journal and adding its row to the result, say. Inside
:func:`deferred` a signal handler that calls :func:`hold` keeps the interrupt back; it is
raised when the outermost block ends. Outside any block :func:`hold` returns ``False`` and the
handler raises at once. (In a plain Python session, where no such handler is installed,
Ctrl-C raises where it lands; a journaled study then simply recomputes one point.)
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

_state: dict = {"depth": 0, "held": None}


@contextmanager
def deferred() -> Iterator[None]:
    """Run the block with interrupts held back (see the module text)."""
    _state["depth"] += 1
    try:
        yield
    finally:
        _state["depth"] -= 1
    if _state["depth"] == 0 and _state["held"] is not None:
        exc, _state["held"] = _state["held"], None
        raise exc


def hold(exc: BaseException) -> bool:
    """Keep ``exc`` for the end of the current :func:`deferred` block; ``False`` when no block
    runs (the caller raises it now)."""
    if _state["depth"] == 0:
        return False
    if _state["held"] is None:
        _state["held"] = exc
    return True


__all__ = ["deferred", "hold"]
