"""A progress bar for long sweeps: rich, on stderr, only when stderr is a terminal."""

from __future__ import annotations

import sys
from typing import Any


class Progress:
    """``with Progress(total, "bifurcation") as bar: bar.advance()``; silent when disabled.

    ``enabled=None`` shows the bar when stderr is a TTY (never in pipes, logs and tests).
    ``skipped`` chunks (found finished on disk) are counted separately in the description.
    """

    def __init__(self, total: int, description: str, *, enabled: bool | None = None) -> None:
        self.total = int(total)
        self.description = description
        self.enabled = sys.stderr.isatty() if enabled is None else bool(enabled)
        self.done = 0
        self.skipped = 0
        self._bar: Any = None
        self._task: Any = None

    def __enter__(self) -> Progress:
        if self.enabled:
            from rich.console import Console
            from rich.progress import (
                BarColumn,
                MofNCompleteColumn,
                TextColumn,
                TimeElapsedColumn,
                TimeRemainingColumn,
            )
            from rich.progress import Progress as RichProgress

            self._bar = RichProgress(
                TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                TimeElapsedColumn(), TimeRemainingColumn(),
                console=Console(stderr=True), transient=False)
            self._bar.__enter__()
            self._task = self._bar.add_task(self.description, total=self.total)
        return self

    def advance(self, n: int = 1, *, skipped: bool = False) -> None:
        self.done += n
        if skipped:
            self.skipped += n
        if self._bar is not None:
            desc = (f"{self.description} ({self.skipped} resumed)" if self.skipped
                    else self.description)
            self._bar.update(self._task, advance=n, description=desc)

    def __exit__(self, *exc: object) -> None:
        if self._bar is not None:
            self._bar.__exit__(*exc)
            self._bar = None


__all__ = ["Progress"]
