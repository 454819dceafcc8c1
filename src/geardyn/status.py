"""One status convention for every solve, branch, time response and sweep.

Every result that can fail carries ``status`` (a :class:`Status`), ``success`` (``status is
Status.SUCCESS``) and ``message``: what happened and, when it failed, what to try (more
harmonics, a smaller step, the other method). A failure is a value, never a silently wrong
answer; raising is the caller's choice (``raise_on_failure`` where a function offers it, or
:func:`check`). Finished work is kept in the result: a branch stopped by a failed corrector
holds its points, an integration that blew up holds the periods before it.
"""

from __future__ import annotations

from enum import StrEnum


class Status(StrEnum):
    """Why a computation ended (a ``str`` enum: JSON-ready, compares equal to its value)."""

    #: converged, completed, or reached the end of the requested range
    SUCCESS = "success"
    #: Newton or a corrector used all its iterations without meeting the tolerance
    MAX_ITERATIONS = "max_iterations"
    #: Newton stopped decreasing the residual (line search failed or stagnation)
    STAGNATED = "stagnated"
    #: a singular Jacobian (a bifurcation point, or a degenerate problem)
    SINGULAR = "singular"
    #: a residual, state or result was not a finite number
    NONFINITE = "nonfinite"
    #: continuation: the arclength step fell below its minimum
    STEP_TOO_SMALL = "step_too_small"
    #: continuation: the bound on the number of points was reached before the range end
    MAX_POINTS = "max_points"
    #: time integration: the state blew up (|x| beyond the bound, or not finite)
    BLOWUP = "blowup"
    #: a steady state was sought and not reached within the allowed periods
    NOT_SETTLED = "not_settled"
    #: stopped by SIGINT (Ctrl-C) or SIGTERM; what finished is kept
    INTERRUPTED = "interrupted"
    #: the execution resources failed (a lost Dask scheduler, a killed pool); what finished
    #: is kept and a rerun resumes
    LOST = "lost"
    #: anything else that failed (the message says what)
    FAILED = "failed"

    @property
    def success(self) -> bool:
        return self is Status.SUCCESS



class Outcome:
    """Mixin of a result with ``status`` and ``message`` attributes: ``success`` and a
    :meth:`check` that raises the matching :class:`~geardyn.errors.NumericalError`."""

    status: Status
    message: str

    @property
    def success(self) -> bool:
        return Status(self.status) is Status.SUCCESS

    def check(self) -> Outcome:
        """``self`` when it succeeded, else raise :func:`failure` of it."""
        if not self.success:
            raise failure(self)
        return self


def failure(result: object) -> Exception:
    """The exception a caller raises for a failed ``result`` (``status``, ``message`` and,
    where present, ``residual``, ``iterations`` and ``where``)."""
    from geardyn.errors import ConvergenceError, NumericalError

    status = Status(getattr(result, "status", Status.FAILED))
    message = str(getattr(result, "message", "") or status.value)
    residual = getattr(result, "residual", None)
    if status in (Status.MAX_ITERATIONS, Status.STAGNATED, Status.SINGULAR,
                  Status.STEP_TOO_SMALL) and residual is not None:
        return ConvergenceError(message, residual=float(residual),
                                iterations=int(getattr(result, "iterations", 0) or 0),
                                where=str(getattr(result, "where", "") or ""))
    if status is Status.INTERRUPTED:
        from geardyn.errors import Interrupted

        return Interrupted(message)
    return NumericalError(message)


def check(result: Outcome) -> Outcome:
    """``result`` if it succeeded, else raise (the caller's choice of failing loudly)."""
    return result.check()


__all__ = ["Outcome", "Status", "check", "failure"]
