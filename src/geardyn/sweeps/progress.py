"""Progress on a terminal: a bar for sweeps with a known total, a live status line for runs
without one (continuation); rich, on stderr, only when stderr is a terminal."""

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




class LiveStatus:
    """One live status line on stderr (rich), for runs without a known total (a
    continuation): ``with LiveStatus("frc") as s: s.update("57 points, omega = 0.31")``.
    Silent when stderr is not a terminal (pipes, logs, tests), unless ``enabled``."""

    def __init__(self, description: str, *, enabled: bool | None = None,
                 min_interval: float = 0.1) -> None:
        self.description = description
        self.enabled = sys.stderr.isatty() if enabled is None else bool(enabled)
        self.min_interval = float(min_interval)
        self._live: Any = None
        self._last = 0.0
        self.text = ""

    def __enter__(self) -> LiveStatus:
        if self.enabled:
            from rich.console import Console
            from rich.live import Live

            self._live = Live("", console=Console(stderr=True), transient=False,
                              refresh_per_second=8)
            self._live.__enter__()
        return self

    def update(self, text: str, *, force: bool = False) -> None:
        import time

        self.text = text
        if self._live is None:
            return
        now = time.monotonic()
        if force or now - self._last >= self.min_interval:
            self._last = now
            self._live.update(f"{self.description}: {text}")

    def __exit__(self, *exc: object) -> None:
        if self._live is not None:
            self._live.update(f"{self.description}: {self.text}")
            self._live.__exit__(*exc)
            self._live = None


__all__ = ["LiveStatus", "Progress"]
