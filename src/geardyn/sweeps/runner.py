"""Run the chunks of a sweep on an :class:`~geardyn.sweeps.executor.Executor`, saving each one
as it finishes and skipping the ones already saved.

A sweep is a set of :class:`Task` s (a key and a picklable payload for a module-level
function) plus, for sequential sweeps, a ``successors(task, result)`` rule that yields the
tasks that depend on a finished one (a carried-over parameter sweep: value ``i + 1`` of a run
starts from the final state of value ``i``). :func:`run_tasks` keeps up to ``2 x workers``
tasks in flight, writes every result to the :class:`~geardyn.sweeps.store.ChunkStore` the
moment it arrives and returns all results by key. A task whose chunk is already in the store is
not run: its saved result is loaded and its successors are released, so rerunning an
interrupted sweep continues exactly where it stopped.

Results always go through the store's encoding (``encode`` then ``decode``) before they are
used, whether just computed or loaded, so a resumed sweep and an uninterrupted one produce the
same objects bit for bit.

A task that raises stops the sweep: nothing new is submitted, the tasks in flight are allowed
to finish and are saved, then the first error is raised. ``KeyboardInterrupt`` cancels what
is in flight and propagates at once.
"""

from __future__ import annotations

import contextlib
from collections import deque
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from geardyn.status import Outcome, Status
from geardyn.sweeps.executor import Executor
from geardyn.sweeps.progress import Progress


@dataclass(frozen=True)
class Task:
    """One chunk of work: ``key`` names its file; ``payload`` is passed to the task function."""

    key: str
    payload: Any


Encoded = tuple[dict[str, np.ndarray], dict[str, Any]]


class MemoryStore:
    """A :class:`~geardyn.sweeps.store.ChunkStore` look-alike that keeps chunks in memory
    (a sweep without an output folder); same encoding, so the results are the same."""

    def __init__(self) -> None:
        self._data: dict[str, Encoded] = {}

    def has(self, key: str) -> bool:
        return key in self._data

    def save(self, key: str, arrays: dict[str, np.ndarray], meta: dict[str, Any]) -> None:
        import json

        from geardyn.io.store import dumps_json

        # the same JSON round trip as on disk
        self._data[key] = ({k: np.array(v) for k, v in arrays.items()},
                           json.loads(dumps_json(meta)))

    def load(self, key: str) -> Encoded:
        if key not in self._data:
            raise KeyError(key)
        arrays, meta = self._data[key]
        return {k: v.copy() for k, v in arrays.items()}, dict(meta)

    def keys(self) -> list[str]:
        return sorted(self._data)


def run_tasks(
    tasks: Iterable[Task],
    fn: Callable[[Any], Any],
    *,
    executor: Executor,
    store: Any,
    encode: Callable[[Any], Encoded],
    decode: Callable[[Mapping[str, np.ndarray], Mapping[str, Any]], Any],
    successors: Callable[[Task, Any], Iterable[Task]] | None = None,
    total: int | None = None,
    progress: Progress | None = None,
    on_chunk: Callable[[str, bool], None] | None = None,
) -> dict[str, Any]:
    """Run ``fn(task.payload)`` for every task (and its successors); see the module docstring.

    ``on_chunk(key, computed)`` is called after each chunk is saved (``computed=False`` for
    one found in the store). Returns ``{key: decoded result}``.
    """
    pending: deque[Task] = deque(tasks)
    in_flight: dict[Any, Task] = {}
    results: dict[str, Any] = {}
    limit = max(1, 2 * int(getattr(executor, "workers", 1)))
    error: BaseException | None = None

    def finish(task: Task, value: Any, computed: bool) -> None:
        results[task.key] = value
        if progress is not None:
            progress.advance(skipped=not computed)
        if on_chunk is not None:
            on_chunk(task.key, computed)
        if successors is not None and error is None:
            pending.extend(successors(task, value))

    try:
        while pending or in_flight:
            while pending and len(in_flight) < limit and error is None:
                task = pending.popleft()
                if task.key in results:
                    continue
                cached = _try_load(store, task.key, decode)
                if cached is not None:
                    finish(task, cached, computed=False)
                    continue
                in_flight[executor.submit(fn, task.payload, key=task.key)] = task
            if not in_flight:
                if error is not None:
                    break
                continue
            for fut in sorted(executor.wait_first(in_flight), key=lambda f: in_flight[f].key):
                task = in_flight.pop(fut)
                try:
                    value = executor.result(fut)
                except Exception as exc:  # noqa: BLE001 - re-raised below, after clean-up
                    if error is None:
                        error = exc
                    continue
                arrays, meta = encode(value)
                store.save(task.key, arrays, meta)
                finish(task, decode(*store.load(task.key)), computed=True)
            if error is not None:
                pending.clear()
    except BaseException:
        executor.cancel(list(in_flight))
        raise
    if error is not None:
        raise error
    return results


@dataclass
class SweepOutcome(Outcome):
    """What :func:`run_sweep` finished: the decoded chunks by key and why it ended
    (:mod:`geardyn.status`: ``success``, ``interrupted`` by a signal, or ``lost`` executor
    resources); ``computed`` chunks ran in this call, the rest came from the store."""

    results: dict[str, Any]
    status: Status
    message: str
    computed: int
    total: int
    signal: str | None = None


def run_sweep(tasks: Iterable[Task], fn: Callable[[Any], Any], *, executor: Executor,
              store: Any, encode: Callable[[Any], Encoded],
              decode: Callable[[Mapping[str, np.ndarray], Mapping[str, Any]], Any],
              successors: Callable[[Task, Any], Iterable[Task]] | None = None,
              total: int | None = None, progress: Progress | None = None,
              on_chunk: Callable[[str, bool], None] | None = None) -> SweepOutcome:
    """:func:`run_tasks`, with an interruption (Ctrl-C, SIGTERM) or a lost cluster returned
    as a status instead of raised: the chunks finished so far are loaded from the store and
    the message says how many are kept and that a rerun resumes. A task that raises still
    raises (a numerical failure is not the executor's)."""
    import signal

    from geardyn.errors import ExecutorLost

    computed = [0]

    def counted(key: str, was_computed: bool) -> None:
        computed[0] += int(was_computed)
        if on_chunk is not None:
            on_chunk(key, was_computed)

    n = total if total is not None else "?"
    where = getattr(store, "folder", None)
    kept = f" in {where}" if where is not None else " (in memory)"
    try:
        results = run_tasks(tasks, fn, executor=executor, store=store, encode=encode,
                            decode=decode, successors=successors, total=total,
                            progress=progress, on_chunk=counted)
        return SweepOutcome(results, Status.SUCCESS,
                            f"{len(results)} chunks ({computed[0]} computed)", computed[0],
                            len(results))
    except KeyboardInterrupt as exc:
        with contextlib.suppress(Exception):
            executor.abort()
        signum = int(getattr(exc, "signum", signal.SIGINT))
        name = signal.Signals(signum).name
        status, message = Status.INTERRUPTED, f"interrupted ({name})"
        lost_signal = name
    except ExecutorLost as exc:
        with contextlib.suppress(Exception):
            executor.abort()
        status, message, lost_signal = Status.LOST, str(exc), None
    results = {}
    for key in store.keys():
        value = _try_load(store, key, decode)
        if value is not None:
            results[key] = value
    message = (f"{message}: {len(results)} of {n} chunks saved{kept}; rerun the same command "
               f"to resume" + (" (on a running cluster)" if status is Status.LOST else ""))
    return SweepOutcome(results, status, message, computed[0], len(results), lost_signal)


def _try_load(store: Any, key: str, decode: Callable[..., Any]) -> Any:
    if not store.has(key):
        return None
    try:
        return decode(*store.load(key))
    except (KeyError, ValueError, TypeError):
        return None  # unreadable or foreign: compute it again


__all__ = ["MemoryStore", "SweepOutcome", "Task", "run_sweep", "run_tasks"]
