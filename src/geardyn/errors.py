"""Exception hierarchy.

Every error a user can provoke is a :class:`GeardynError`; the CLI turns a
:class:`ConfigError` into exit status 2 and a :class:`NumericalError` into exit status 3,
each as one line on stderr.
"""

from __future__ import annotations


class GeardynError(Exception):
    """Base class of all geardyn errors."""


class ConfigError(GeardynError, ValueError):
    """Invalid input: a parameter, option or file that breaks a stated rule.

    The message names the parameter, the rule and the offending value.
    """


class NumericalError(GeardynError, RuntimeError):
    """A numerical procedure failed (no convergence, blow-up, non-finite values)."""


class ConvergenceError(NumericalError):
    """Newton (or a corrector) did not converge.

    Attributes
    ----------
    residual:
        Norm of the last residual.
    iterations:
        Number of iterations taken.
    where:
        A short description of the point that failed (e.g. ``"omega=1.234"``).
    """

    def __init__(self, message: str, *, residual: float, iterations: int, where: str = ""):
        self.residual = float(residual)
        self.iterations = int(iterations)
        self.where = where
        loc = f" at {where}" if where else ""
        super().__init__(
            f"{message}{loc}: residual {self.residual:.3e} after {self.iterations} iterations"
        )


class IntegrationError(NumericalError):
    """A time integration blew up or produced non-finite values."""

    def __init__(self, message: str, *, time: float, where: str = ""):
        self.time = float(time)
        self.where = where
        loc = f" ({where})" if where else ""
        super().__init__(f"{message} at tau={self.time:.6g}{loc}")


class ExecutorLost(GeardynError):
    """The execution resources of a sweep failed: the Dask scheduler was lost (or a worker
    pool died). The finished chunks are kept; a rerun resumes. The CLI exits with status 4."""

    def __init__(self, message: str, *, address: str = "") -> None:
        self.address = address
        super().__init__(message)


def require(condition: bool, name: str, rule: str, value: object) -> None:
    """Raise :class:`ConfigError` naming ``name``, ``rule`` and ``value`` unless ``condition``."""
    if not condition:
        raise ConfigError(f"{name}: must be {rule} (got {value!r})")


class Interrupted(KeyboardInterrupt):
    """The run was stopped by a signal (SIGINT, i.e. Ctrl-C, or SIGTERM).

    A :class:`KeyboardInterrupt`, so everything that cleans up on Ctrl-C also does on SIGTERM;
    the CLI exits with status ``128 + signum`` (130 for SIGINT, 143 for SIGTERM) and one line
    on stderr. ``message`` says what was kept (e.g. the finished chunks of a sweep).
    """

    def __init__(self, message: str = "interrupted", *, signum: int = 2) -> None:
        self.signum = int(signum)
        super().__init__(message)


def interrupt_cause(exc: BaseException) -> KeyboardInterrupt | None:
    """The interrupt hidden in ``exc``, if any.

    A signal handler that raises while a compiled (numba) function is running makes CPython
    report ``SystemError: ... returned a result with an exception set`` with the interrupt as
    its cause; callers that stop cleanly on Ctrl-C/SIGTERM unwrap it with this.
    """
    seen: set[int] = set()
    e: BaseException | None = exc
    while e is not None and id(e) not in seen:
        if isinstance(e, KeyboardInterrupt):
            return e
        seen.add(id(e))
        e = e.__cause__ or e.__context__
    return None
