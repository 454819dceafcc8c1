"""Where the independent tasks of a sweep run: in this process, a local process pool or Dask.

An :class:`Executor` has two operations, :meth:`~Executor.submit` (``fn(task)`` somewhere,
returns a future) and :meth:`~Executor.wait_first` (block until at least one of the given
futures is done); the sweep driver (:mod:`geardyn.sweeps.runner`) needs nothing else.

* :class:`SerialExecutor`: runs each task at submission, in this process (``jobs = 1``);
* :class:`ProcessExecutor`: a :class:`concurrent.futures.ProcessPoolExecutor` over ``jobs``
  processes (default: every core), started with ``forkserver`` (``spawn`` where that is not
  available): no fork of a process that may hold threads (rich's progress refresher, BLAS);
* :class:`DaskExecutor`: a :class:`dask.distributed.Client`, given or connected to a scheduler
  address (``tcp://HOST:PORT``).

Determinism: a task carries everything it needs (no shared random state; seeds are part of the
task), runs the same compiled code wherever it runs and pins BLAS to one thread
(:func:`run_pinned`), so its result does not depend on the executor or the number of workers.
Identical floating-point results on *different* machines additionally need the same numpy and
numba builds and CPU features (numba compiles without fast-math, so no fused multiply-adds).
"""

from __future__ import annotations

import asyncio
import concurrent.futures as cf
import contextlib
import multiprocessing as mp
import os
from collections.abc import Callable, Iterable
from typing import Any, Protocol

from geardyn.errors import ConfigError, ExecutorLost

#: what a lost scheduler (or an unreachable one) raises in a client's calls: cancelled
#: futures (distributed's FuturesCancelledError is a CancelledError), closed comms (OSError
#: subclasses), timeouts
_LOST_ERRORS: tuple[type[BaseException], ...] = (cf.CancelledError, asyncio.CancelledError,
                                                 OSError, TimeoutError)

#: BLAS/OpenMP thread variables set in every worker before numpy starts its pools
THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
                    "NUMEXPR_NUM_THREADS", "VECLIB_MAXIMUM_THREADS")


class Executor(Protocol):
    """The interface the sweep driver uses."""

    #: number of tasks that run at once (for chunking advice and progress only)
    workers: int

    def submit(self, fn: Callable[[Any], Any], task: Any, key: str | None = None) -> Any: ...

    def wait_first(self, futures: Iterable[Any]) -> set[Any]: ...

    def result(self, future: Any) -> Any: ...

    def cancel(self, futures: Iterable[Any]) -> None: ...

    def close(self) -> None: ...

    def abort(self) -> None: ...

    def describe(self) -> str: ...


_CONTROLLER: Any = None


def _blas_controller() -> Any:
    """The process's threadpoolctl controller, built once: building one scans every loaded
    library (about 2 ms here), which a chart would otherwise pay at every chunk."""
    global _CONTROLLER
    if _CONTROLLER is None:
        import scipy.linalg  # noqa: F401 - SciPy loads its own BLAS lazily: load it first
        from threadpoolctl import ThreadpoolController

        _CONTROLLER = ThreadpoolController()
    return _CONTROLLER


def run_pinned(fn: Callable[[Any], Any], task: Any) -> Any:
    """``fn(task)`` with BLAS and OpenMP limited to one thread (small dense matrices only
    lose from threading; parallelism comes from independent tasks)."""
    with _blas_controller().limit(limits=1):
        try:
            return fn(task)
        except Exception as exc:
            portable = portable_error(exc)
            if portable is exc:
                raise
            raise portable from None


def portable_error(exc: Exception) -> Exception:
    """``exc`` if it survives pickling (a worker sends it back that way), else the nearest
    picklable stand-in with the same message: a :class:`~geardyn.errors.NumericalError`
    stays a ``NumericalError`` (exit status 3), a ``ConfigError`` a ``ConfigError``.

    (Errors with keyword-only constructor arguments, such as ``IntegrationError``, do not
    unpickle; an unpicklable error would break the whole process pool.)
    """
    import pickle

    from geardyn.errors import GeardynError, NumericalError

    try:
        pickle.loads(pickle.dumps(exc))
        return exc
    except Exception:  # noqa: BLE001 - any failure means: not portable
        pass
    for cls in (NumericalError, ConfigError, GeardynError):
        if isinstance(exc, cls):
            return cls(str(exc))
    return RuntimeError(f"{type(exc).__name__}: {exc}")


def _worker_init() -> None:
    import signal

    for name in THREAD_VARIABLES:
        os.environ[name] = "1"
    # Ctrl-C reaches the whole process group: the parent handles it (and stops the workers);
    # a worker must not die of it with a traceback of its own on stderr
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def cpu_count() -> int:
    """Cores available to this process (affinity-aware where the platform tells)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


class SerialExecutor:
    """Runs every task when it is submitted, in this process."""

    workers = 1

    def submit(self, fn: Callable[[Any], Any], task: Any, key: str | None = None) -> cf.Future:
        fut: cf.Future = cf.Future()
        try:
            fut.set_result(run_pinned(fn, task))
        except BaseException as exc:  # delivered by result(), like a pool would
            if isinstance(exc, KeyboardInterrupt | SystemExit):
                raise
            fut.set_exception(exc)
        return fut

    def wait_first(self, futures: Iterable[cf.Future]) -> set[cf.Future]:
        return {f for f in futures if f.done()}

    def result(self, future: cf.Future) -> Any:
        return future.result()

    def cancel(self, futures: Iterable[cf.Future]) -> None:
        pass

    def close(self) -> None:
        pass

    def abort(self) -> None:
        pass

    def describe(self) -> str:
        return "serial (this process)"


class ProcessExecutor:
    """A local pool of ``jobs`` worker processes (default: every core)."""

    def __init__(self, jobs: int | None = None) -> None:
        jobs = cpu_count() if jobs is None else jobs
        if not isinstance(jobs, int) or isinstance(jobs, bool) or jobs < 1:
            raise ConfigError(f"jobs: must be an integer >= 1 (got {jobs!r})")
        self.workers = int(jobs)
        method = "forkserver" if "forkserver" in mp.get_all_start_methods() else "spawn"
        self._pool = cf.ProcessPoolExecutor(max_workers=self.workers,
                                            mp_context=mp.get_context(method),
                                            initializer=_worker_init)
        self._method = method

    def submit(self, fn: Callable[[Any], Any], task: Any, key: str | None = None) -> cf.Future:
        return self._pool.submit(run_pinned, fn, task)

    def wait_first(self, futures: Iterable[cf.Future]) -> set[cf.Future]:
        done, _ = cf.wait(list(futures), return_when=cf.FIRST_COMPLETED)
        return set(done)

    def result(self, future: cf.Future) -> Any:
        return future.result()

    def cancel(self, futures: Iterable[cf.Future]) -> None:
        for f in futures:
            f.cancel()

    def close(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)

    def abort(self) -> None:
        """Stop at once (after Ctrl-C or SIGTERM): cancel what is queued and terminate the
        workers, whose unfinished tasks are lost (their chunks were not saved)."""
        import contextlib

        processes = list((getattr(self._pool, "_processes", None) or {}).values())
        self._pool.shutdown(wait=False, cancel_futures=True)
        for proc in processes:
            with contextlib.suppress(Exception):
                proc.terminate()
        for proc in processes:
            with contextlib.suppress(Exception):
                proc.join(5)
        with contextlib.suppress(Exception):
            self._pool.shutdown(wait=True)

    def describe(self) -> str:
        return f"local process pool, {self.workers} worker(s) ({self._method})"


#: how to install what Dask executors need (the optional extra of pyproject.toml)
DASK_EXTRA = "pip install 'geardyn[dask]' (from a checkout: pip install -e '.[dask]')"


def dask_client_class() -> Any:
    """``distributed.Client``, or a one-line :class:`ConfigError` naming the optional extra
    when Dask is not installed (local process pools need nothing)."""
    try:
        from distributed import Client
    except ImportError:
        raise ConfigError(f"--scheduler: Dask clusters need the optional dask extra; "
                          f"install it with {DASK_EXTRA}") from None
    return Client


class DaskExecutor:
    """Tasks on a Dask cluster: a given :class:`distributed.Client`, or one connected to
    ``address`` (closed again by :meth:`close`).

    Faults. A worker that dies is the scheduler's business: it reruns the worker's tasks
    elsewhere, and the sweep's results are the same. A scheduler that goes away (or a client
    that cannot reach it any more) cancels every future: :meth:`wait_first` and
    :meth:`result` then raise :class:`~geardyn.errors.ExecutorLost` naming the address, and
    the sweep keeps its saved chunks (a rerun on a new cluster resumes). While this executor
    runs, distributed's own loggers are held to critical messages: their reconnection
    tracebacks would otherwise fill stderr (the lost scheduler is reported once, by us).
    """

    #: loggers whose warnings and tracebacks a lost scheduler sets off
    QUIET_LOGGERS = ("distributed", "tornado", "asyncio")

    def __init__(self, client: Any = None, address: str | None = None) -> None:
        if (client is None) == (address is None):
            raise ConfigError("scheduler: give either a dask.distributed Client or an address")
        Client = dask_client_class()
        self._quiet()
        self._own = client is None
        if client is None:
            try:
                client = Client(address, timeout="10s", set_as_default=False)
            except (OSError, TimeoutError, ValueError) as exc:
                self._unquiet()
                raise ConfigError(f"--scheduler {address}: cannot connect to a Dask scheduler "
                                  f"({type(exc).__name__}: {exc})") from None
        self.client = client
        self.address = address or getattr(getattr(client, "scheduler", None), "address", "?")
        try:
            n = sum(w.get("nthreads", 1) for w in client.scheduler_info()["workers"].values())
        except Exception:  # noqa: BLE001 - advice only
            n = 1
        self.workers = max(1, int(n))

    def _quiet(self) -> None:
        import logging

        # distributed gives its child loggers levels of their own (distributed.client, ...):
        # each one is held, not just the parents
        names = [n for n in list(logging.root.manager.loggerDict)
                 if n.split(".")[0] in self.QUIET_LOGGERS] + list(self.QUIET_LOGGERS)
        self._levels = {}
        for name in dict.fromkeys(names):
            log = logging.getLogger(name)
            self._levels[name] = log.level
            log.setLevel(logging.CRITICAL + 1)

    def _unquiet(self) -> None:
        import logging

        for name, level in getattr(self, "_levels", {}).items():
            logging.getLogger(name).setLevel(level)
        self._levels = {}

    def _lost(self, exc: BaseException) -> ExecutorLost:
        if isinstance(exc, cf.CancelledError | asyncio.CancelledError):
            reason = "the connection to it closed and the running tasks were cancelled"
        else:  # distributed's messages run over several lines: keep the first
            first = next((ln.strip() for ln in str(exc).splitlines() if ln.strip()), "")
            reason = f"{type(exc).__name__}{': ' + first if first else ''}"
        return ExecutorLost(f"lost the Dask scheduler at {self.address} ({reason})",
                            address=str(self.address))

    def submit(self, fn: Callable[[Any], Any], task: Any, key: str | None = None) -> Any:
        kwargs = {"key": key} if key is not None else {}
        # pure=False: never deduplicate (a rerun must really run); retries are not used, a
        # failing task is a failure of the sweep
        try:
            return self.client.submit(run_pinned, fn, task, pure=False, **kwargs)
        except _LOST_ERRORS as exc:
            raise self._lost(exc) from None

    def wait_first(self, futures: Iterable[Any]) -> set[Any]:
        from distributed import wait

        # wait() looks up the current client: make it ours (it need not be the default one)
        try:
            with self.client.as_current():
                done, _ = wait(list(futures), return_when="FIRST_COMPLETED")
        except _LOST_ERRORS as exc:
            raise self._lost(exc) from None
        return set(done)

    def result(self, future: Any) -> Any:
        if future.status == "error":  # the task's own exception, whatever its type
            return future.result()
        if future.status == "cancelled":  # only a lost scheduler cancels our futures
            raise self._lost(cf.CancelledError("the task was cancelled"))
        try:
            return future.result()
        except _LOST_ERRORS as exc:
            raise self._lost(exc) from None

    def cancel(self, futures: Iterable[Any]) -> None:
        futures = list(futures)
        if futures:
            with contextlib.suppress(Exception):  # nothing to cancel on a lost scheduler
                self.client.cancel(futures)

    def close(self) -> None:
        try:
            if self._own:
                with contextlib.suppress(Exception):
                    self.client.close(timeout=2)
        finally:
            self._unquiet()

    def abort(self) -> None:
        self.close()  # the cancelled futures were released by cancel()

    def describe(self) -> str:
        return f"Dask cluster at {self.address}, {self.workers} thread(s)"


def make_executor(jobs: int | None = None, scheduler: str | None = None, client: Any = None,
                  executor: Executor | None = None) -> Executor:
    """The executor for the usual options: an explicit ``executor``; a Dask ``client`` or
    ``scheduler`` address; else ``jobs`` local processes (``1``: in this process; default:
    every core)."""
    given = [x is not None for x in (scheduler, client, executor)]
    if sum(given) > 1:
        raise ConfigError("executor: give at most one of executor, client and scheduler")
    if executor is not None:
        return executor
    if client is not None:
        return DaskExecutor(client=client)
    if scheduler is not None:
        if not isinstance(scheduler, str) or "://" not in scheduler:
            raise ConfigError(f"--scheduler: must be an address like tcp://HOST:PORT "
                              f"(got {scheduler!r})")
        return DaskExecutor(address=scheduler)
    if jobs is None:
        jobs = cpu_count()
    if not isinstance(jobs, int) or isinstance(jobs, bool) or jobs < 1:
        raise ConfigError(f"jobs: must be an integer >= 1 (got {jobs!r})")
    return SerialExecutor() if jobs == 1 else ProcessExecutor(jobs)


__all__ = ["DaskExecutor", "Executor", "ProcessExecutor", "SerialExecutor", "cpu_count",
           "make_executor", "run_pinned"]
