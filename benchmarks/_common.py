"""Shared pieces of the benchmarks: BLAS pinning, machine description, load average, JSON line.

BLAS pinning. ``threadpoolctl.threadpool_limits(1)`` limits only the BLAS libraries loaded
when it is entered. NumPy's OpenBLAS is loaded by ``import numpy``, but SciPy ships its own,
loaded by the first ``import scipy.linalg``, which geardyn does lazily (inside the linear
solves of the harmonic balance): a benchmark that entered the limit before that import ran
SciPy's LU with two threads. On this 2-core machine, with the other core busy, that measured
0.43 s instead of 2 ms per HB solve at H = 80 (two spinning BLAS threads fighting for one free
core). :func:`pinned_blas` imports ``scipy.linalg`` first and checks that every BLAS library
it then sees is at one thread; ``benchmarks/run_all.py`` also sets ``OPENBLAS_NUM_THREADS=1``
(and the MKL/OMP equivalents) for every benchmark it starts.
"""

from __future__ import annotations

import contextlib
import json
import os
import platform
from collections.abc import Iterator

JSON_PREFIX = '{"bench": '


@contextlib.contextmanager
def pinned_blas() -> Iterator[None]:
    """Every BLAS library (NumPy's and SciPy's) limited to one thread inside the block."""
    import scipy.linalg  # noqa: F401  (loads SciPy's own OpenBLAS before the limit)
    from threadpoolctl import threadpool_info, threadpool_limits

    with threadpool_limits(limits=1, user_api="blas"):
        wide = [i["filepath"] for i in threadpool_info()
                if i.get("user_api") == "blas" and i.get("num_threads", 1) != 1]
        if wide:
            raise RuntimeError(f"BLAS not pinned to one thread: {wide}")
        yield


def load_average() -> float:
    """1-minute load average (other processes on the cores slow every figure)."""
    return float(os.getloadavg()[0])


def cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def header(what: str) -> str:
    """One line: Python, machine, cores, load average."""
    return (f"{what}: python {platform.python_version()} on {cpu_model()} "
            f"({os.cpu_count()} cores), load average {load_average():.2f}")


def emit_json(result: dict) -> None:
    """Print ``result`` as the one JSON line ``run_all.py`` collects (``{"bench": ...}``)."""
    assert "bench" in result
    print(json.dumps({"bench": result["bench"], **{k: v for k, v in result.items()
                                                  if k != "bench"}}), flush=True)


@contextlib.contextmanager
def hb_kernels(choice: str) -> Iterator[bool]:
    """Run the enclosed harmonic balance on one kernel build: ``aot`` (compiled ahead of time
    by the install: what the library and commands run), ``jit`` (the same kernels JIT-compiled
    in this process) or ``numpy``. Yields ``False`` (and runs nothing new) for ``aot`` when the
    installation has no extension."""
    from geardyn import aot
    from geardyn.harmonic import kernels

    if choice == "aot" and not aot.available("hb"):
        yield False
        return
    jit = aot.jit_only("hb") if choice == "jit" else contextlib.nullcontext()
    with kernels.using("numpy" if choice == "numpy" else "numba"), jit:
        yield True
