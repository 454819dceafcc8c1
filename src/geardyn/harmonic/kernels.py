"""Which implementation of the harmonic-balance kernels a problem runs on.

Two implementations with the same functions and results equal to round-off:

* :mod:`geardyn.harmonic._kernels`, compiled by numba (cached on disk): the fastest per
  call, but the first call in a process pays numba's start-up (its import and one-time
  set-up, about 0.6 s here);
* :mod:`geardyn.harmonic._kernels_np`, NumPy on whole arrays: no start-up, 2-10 times
  slower per call, which for few harmonics is tens of microseconds.

:func:`select` (``auto``) picks by the number of harmonics ``N`` of the basis: NumPy up to
:data:`NUMPY_MAX_HARMONICS`, numba above. A short command such as ``geardyn frc`` on a
2-DOF pair then never loads numba. The choice depends on the problem alone, never on what
the process has loaded, so a run and its resumption in another process, or a serial run
and a parallel one, compute the same bytes.

:func:`using` (a context manager) and, below it, the environment variable
``GEARDYN_KERNELS`` (``auto``, ``numba`` or ``numpy``) override the rule: work that loads
numba anyway (time integration) or repeats small solves many times (timing studies, the
paper pipeline, a long session of curves) runs faster on the compiled kernels throughout.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager
from types import ModuleType

#: largest harmonic count that runs on the NumPy kernels under ``auto``
NUMPY_MAX_HARMONICS = 31
ENV = "GEARDYN_KERNELS"
CHOICES = ("auto", "numba", "numpy")
_override: list[str] = []


def _check(value: str, name: str) -> str:
    if value not in CHOICES:
        from geardyn.errors import ConfigError

        raise ConfigError(f"{name}: must be one of {', '.join(CHOICES)} (got {value!r})")
    return value


def policy() -> str:
    """The innermost :func:`using`, else ``GEARDYN_KERNELS``, else ``auto``."""
    if _override:
        return _override[-1]
    return _check(os.environ.get(ENV, "auto").strip().lower() or "auto", ENV)


@contextmanager
def using(choice: str) -> Iterator[None]:
    """Run the enclosed code with the kernels ``choice`` (``auto``, ``numba``, ``numpy``).
    Problems built inside keep the kernels they chose when built."""
    _override.append(_check(choice, "kernels"))
    try:
        yield
    finally:
        _override.pop()


def uses_numpy(n_harmonics: int) -> bool:
    """Whether a basis of ``n_harmonics`` harmonics runs on the NumPy kernels."""
    choice = policy()
    if choice == "auto":
        return n_harmonics <= NUMPY_MAX_HARMONICS
    return choice == "numpy"


def select(n_harmonics: int) -> ModuleType:
    """The kernel module for a basis of ``n_harmonics`` harmonics (see the module text)."""
    if uses_numpy(n_harmonics):
        from geardyn.harmonic import _kernels_np

        return _kernels_np
    from geardyn.harmonic import _kernels

    return _kernels

