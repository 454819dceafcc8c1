"""Compilation notices. The install compiles the kernels the library calls ahead of time
(:mod:`geardyn.aot`); a kernel it does not cover (an installation without a C compiler, an
edited kernel source, ``GEARDYN_AOT=0``) compiles on its first call on a machine (an empty
``NUMBA_CACHE_DIR``: 2 to 30 s for a command) and loads from numba's on-disk cache
afterwards. A program that wants to say so (the console commands do, on a terminal)
registers a callback with :func:`on_compilation`. The modules that compile kernels call
:func:`watch` after they import numba, so nothing here imports numba: a command that never
loads it pays nothing.

Built on numba's event API (``numba.core.event``, the ``"numba:compile"`` event, broadcast
only for a real compilation, never for a load from the cache).
"""

from __future__ import annotations

import time
from collections.abc import Callable

#: callbacks ``f(name, seconds)``: ``seconds`` is ``None`` when a compilation starts and the
#: wall time of it (its callees included) when it ends; only the outermost compilations
_callbacks: list[Callable[[str, float | None], None]] = []
_listener = None
#: wall seconds of the outermost compilations of this process so far
_compiled = {"seconds": 0.0}


def on_compilation(callback: Callable[[str, float | None], None]) -> Callable[[], None]:
    """Call ``callback(name, None)`` when a kernel starts to compile (no other compiling)
    and ``callback(name, seconds)`` when it is done; returns the function that removes it.
    A callback that raises is dropped, never the compilation."""
    _callbacks.append(callback)

    def remove() -> None:
        if callback in _callbacks:
            _callbacks.remove(callback)

    return remove


def compiled_seconds() -> float:
    """Wall seconds this process spent compiling kernels (outermost compilations)."""
    return float(_compiled["seconds"])


def _tell(name: str, seconds: float | None) -> None:
    for cb in list(_callbacks):
        try:
            cb(name, seconds)
        except Exception:
            _callbacks.remove(cb)


def watch() -> None:
    """Listen to numba's compilations (once per process; call after importing numba)."""
    global _listener
    if _listener is not None:
        return
    from numba.core import event

    class _Outermost(event.Listener):
        def __init__(self) -> None:
            self.depth = 0
            self.start = 0.0
            self.name = ""

        def on_start(self, ev) -> None:
            if self.depth == 0:
                self.start = time.perf_counter()
                dispatcher = (ev.data or {}).get("dispatcher")
                func = getattr(dispatcher, "py_func", None)
                self.name = getattr(func, "__qualname__", "kernel")
                _tell(self.name, None)
            self.depth += 1

        def on_end(self, ev) -> None:
            self.depth -= 1
            if self.depth == 0:
                seconds = time.perf_counter() - self.start
                _compiled["seconds"] += seconds
                _tell(self.name, seconds)

    _listener = _Outermost()
    event.register("numba:compile", _listener)


__all__ = ["compiled_seconds", "on_compilation", "watch"]
