"""Which implementation of the harmonic-balance kernels a problem runs on.

Two implementations with the same functions and results equal to round-off:

* :mod:`geardyn.harmonic._kernels`, compiled by numba (cached on disk): the fastest per
  call, but the first call in a process pays numba's start-up (its import and one-time
  set-up, about 0.6 s here);
* :mod:`geardyn.harmonic._kernels_np`, NumPy on whole arrays: no start-up, about ten
  times slower per evaluation (170 against 13-20 microseconds at 15 harmonics), two and a
  half times on a whole curve, where the rest of the work is shared.

Policies (:data:`CHOICES`): ``numba`` and ``numpy`` pin one; ``auto`` picks by the number
of harmonics ``N`` of the basis, NumPy up to :data:`NUMPY_MAX_HARMONICS` and numba above.
The library runs ``numba``; a console command runs ``auto``
(:func:`command_defaults`, entered by :func:`geardyn.cli.main.main`).

``numba`` means the compiled kernels: the ahead-of-time compiled extension that ``pip
install`` builds from :mod:`geardyn.harmonic._kernels` (:mod:`geardyn.aot`; no numba
start-up, no compilation), or, where the installation has none or an outdated one, the JIT
module itself. With the extension, ``auto`` is ``numba`` at every size, since there is no
start-up left to spare; without it ``auto`` keeps a short command such as ``geardyn frc`` on a
2-DOF pair off numba. Either way the choice depends on the policy, the problem and the
installation, never on what the process has loaded, so a command and its resumption in
another process, or a serial and a parallel run, compute the same bytes.

:func:`using` (a context manager) and, below it, the environment variable
``GEARDYN_KERNELS`` (``auto``, ``numba`` or ``numpy``) override both defaults; pin one to
get bit-for-bit equal results between a command and a library call.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager
from types import ModuleType

from geardyn import aot

#: largest harmonic count that runs on the NumPy kernels under ``auto``
NUMPY_MAX_HARMONICS = 31
ENV = "GEARDYN_KERNELS"
CHOICES = ("auto", "numba", "numpy")
#: the library's policy when nothing overrides it (console commands run ``auto``)
LIBRARY_DEFAULT = "numba"
_override: list[str] = []


def _check(value: str, name: str) -> str:
    if value not in CHOICES:
        from geardyn.errors import ConfigError

        raise ConfigError(f"{name}: must be one of {', '.join(CHOICES)} (got {value!r})")
    return value


def _env() -> str:
    return os.environ.get(ENV, "").strip().lower()


def policy() -> str:
    """The innermost :func:`using`, else ``GEARDYN_KERNELS``, else :data:`LIBRARY_DEFAULT`."""
    if _override:
        return _override[-1]
    env = _env()
    return _check(env, ENV) if env else LIBRARY_DEFAULT


@contextmanager
def using(choice: str) -> Iterator[None]:
    """Run the enclosed code with the kernels ``choice`` (``auto``, ``numba``, ``numpy``).
    Problems built inside keep the kernels they chose when built."""
    _override.append(_check(choice, "kernels"))
    try:
        yield
    finally:
        _override.pop()


@contextmanager
def command_defaults() -> Iterator[None]:
    """The policy of a console command: ``auto``, unless :func:`using` or
    ``GEARDYN_KERNELS`` already set one (a command run by another, as the paper pipeline
    runs its stages, keeps the caller's)."""
    env = _env()
    if _override or env:
        if env:
            _check(env, ENV)
        yield
        return
    with using("auto"):
        yield


def uses_numpy(n_harmonics: int) -> bool:
    """Whether a basis of ``n_harmonics`` harmonics runs on the NumPy kernels."""
    choice = policy()
    if choice == "auto":
        return n_harmonics <= NUMPY_MAX_HARMONICS and not aot.available("hb")
    return choice == "numpy"


def select(n_harmonics: int) -> ModuleType:
    """The kernel module for a basis of ``n_harmonics`` harmonics (see the module text)."""
    if uses_numpy(n_harmonics):
        from geardyn.harmonic import _kernels_np

        return _kernels_np
    return aot.module("hb")

