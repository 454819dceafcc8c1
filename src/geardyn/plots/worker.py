"""A helper process that draws a command's figure on the second core while it computes
(``solve``, ``simulate``, ``compare``, ``frc``: :func:`geardyn.cli.common.figure_worker`).

Importing matplotlib costs a console command about 0.2 s and drawing a figure about 0.1 s;
for a short command (``geardyn frc`` on a 2-DOF pair computes in about 0.25 s) that is a
large share of its wall time, and it runs on one core while the other idles. A
:class:`FigureWorker` is forked when the command starts: it imports matplotlib while the
parent reads its configuration and computes, then draws the figure the parent sends it
(a builder function named by module and name, and its arguments) and writes it
atomically, while the parent writes its other files.

The worker is only an optimisation with the same result: the same builder, the same
matplotlib, the same bytes. :func:`start` returns ``None`` (and figures are drawn in the
process) where forking is not safe or not possible: outside the console script, with
other threads running, when matplotlib is already imported, without ``os.fork``, or with
``GEARDYN_FIGURE_WORKER=0``. When the worker fails, the parent draws the figure itself.

The worker writes nothing but the figures it is asked for; it ends when the parent closes
its pipe (also when the parent is killed), and on SIGINT/SIGTERM at once.
"""

from __future__ import annotations

import contextlib
import os
import pickle
import struct
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

ENV = "GEARDYN_FIGURE_WORKER"
_HEADER = struct.Struct("<Q")
#: longest wait for one figure (a worker that takes longer is killed and the figure is drawn
#: in the parent); drawing takes about 0.1 s, importing matplotlib about 0.3 s
REPLY_TIMEOUT = 120.0


def _send(fd: int, obj: Any) -> None:
    data = pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL)
    view = memoryview(_HEADER.pack(len(data)) + data)
    while view:
        view = view[os.write(fd, view):]


def _read_exact(fd: int, n: int) -> bytes | None:
    chunks = []
    while n:
        chunk = os.read(fd, n)
        if not chunk:
            return None
        chunks.append(chunk)
        n -= len(chunk)
    return b"".join(chunks)


def _recv(fd: int, timeout: float | None = None) -> Any:
    """The next message, ``None`` at end of file (or when nothing came within ``timeout``
    seconds)."""
    if timeout is not None:
        import select

        ready, _, _ = select.select([fd], [], [], timeout)
        if not ready:
            return None
    head = _read_exact(fd, _HEADER.size)
    if head is None:
        return None
    body = _read_exact(fd, _HEADER.unpack(head)[0])
    return None if body is None else pickle.loads(body)


def _safe_to_fork() -> bool:
    import threading

    import geardyn.plots

    return (hasattr(os, "fork") and geardyn.plots.LEAN_IMPORT
            and os.environ.get(ENV, "1").strip() != "0"
            and "matplotlib" not in sys.modules and threading.active_count() == 1)


class FigureWorker:
    """The parent's handle on a forked figure worker (see the module text)."""

    def __init__(self, pid: int, to_child: int, from_child: int) -> None:
        self.pid = pid
        self._to = to_child
        self._from = from_child
        self._pending: list[tuple[Path, Callable, tuple, dict, int]] = []
        self.alive = True

    def submit(self, path: str | Path, builder: Callable[..., Any], *args: Any,
               dpi: int = 120, **kwargs: Any) -> None:
        """Ask the worker to draw ``builder(*args, **kwargs)`` into ``path`` (PNG)."""
        self._pending.append((Path(path), builder, args, kwargs, dpi))
        if not self.alive:
            return
        try:
            _send(self._to, (builder.__module__, builder.__qualname__, args, kwargs,
                             str(path), dpi))
        except (OSError, pickle.PicklingError, AttributeError, TypeError):
            self.alive = False

    def finish(self) -> list[Path]:
        """Wait for every submitted figure; draw in this process the ones the worker did not
        deliver. Returns the paths written. The worker is then ended."""
        done: list[Path] = []
        for path, builder, args, kwargs, dpi in self._pending:
            reply = _recv(self._from, REPLY_TIMEOUT) if self.alive else None
            if reply is None or reply[0] != "ok":
                self.alive = False
                from geardyn.io.store import write_figure

                write_figure(path, builder(*args, **kwargs), dpi=dpi)
            done.append(path)
        self._pending.clear()
        self.close()
        return done

    def close(self) -> None:
        """End the worker and reap it; idempotent. An idle worker (nothing submitted, or
        everything delivered) is terminated at once: it writes nothing then. One still
        drawing (the parent failed after submitting) ends when its pipe closes after the
        figure, or is killed after :data:`REPLY_TIMEOUT`."""
        import signal
        import time

        for fd in (self._to, self._from):
            try:
                os.close(fd)
            except OSError:
                pass
        self._to = self._from = -1
        if self.pid:
            if not self._pending:
                with contextlib.suppress(ProcessLookupError):
                    os.kill(self.pid, signal.SIGTERM)
            deadline = time.monotonic() + REPLY_TIMEOUT
            try:
                while os.waitpid(self.pid, os.WNOHANG) == (0, 0):
                    if time.monotonic() > deadline:
                        os.kill(self.pid, signal.SIGKILL)
                        os.waitpid(self.pid, 0)
                        break
                    time.sleep(0.005)
            except ChildProcessError:
                pass
            self.pid = 0
        self._pending.clear()
        self.alive = False


def start() -> FigureWorker | None:
    """Fork a figure worker, or ``None`` where that is not safe (see the module text)."""
    if not _safe_to_fork():
        return None
    to_r, to_w = os.pipe()
    from_r, from_w = os.pipe()
    try:
        pid = os.fork()
    except OSError:
        for fd in (to_r, to_w, from_r, from_w):
            os.close(fd)
        return None
    if pid == 0:  # the worker
        code = 1
        try:
            os.close(to_w)
            os.close(from_r)
            _serve(to_r, from_w)
            code = 0
        finally:
            os._exit(code)
    os.close(to_r)
    os.close(from_w)
    return FigureWorker(pid, to_w, from_r)


def _serve(inbox: int, outbox: int) -> None:
    """The worker's loop: import matplotlib, then draw and write each requested figure."""
    import importlib
    import signal

    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, signal.SIG_DFL)
    devnull = os.open(os.devnull, os.O_RDWR)  # never hold the parent's terminal or pipes
    for fd in (0, 1, 2):
        os.dup2(devnull, fd)
    from geardyn.plots import import_matplotlib

    import_matplotlib()
    from geardyn.io.store import write_figure

    while True:
        msg = _recv(inbox)
        if msg is None:
            return
        module, name, args, kwargs, path, dpi = msg
        try:
            builder: Any = importlib.import_module(module)
            for part in name.split("."):
                builder = getattr(builder, part)
            write_figure(path, builder(*args, **kwargs), dpi=dpi)
            _send(outbox, ("ok", path))
        except Exception as exc:  # reported; the parent draws it instead
            _send(outbox, ("error", f"{type(exc).__name__}: {exc}"))
