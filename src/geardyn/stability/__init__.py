"""Floquet stability of periodic solutions.

:func:`floquet` / :func:`monodromy`: the monodromy matrix of the variational equation along
a harmonic-balance solution, exact (products of matrix exponentials between switching
instants) for constant element stiffness and by sixth-order Magnus steps otherwise.
:func:`hill`: Hill's method on the HB Jacobian, a cross-check.
"""

from geardyn.stability.floquet import (
    ContactSchedule,
    FloquetResult,
    contact_schedule,
    floquet,
    monodromy,
)
from geardyn.stability.hill import HillResult, hill

__all__ = [
    "ContactSchedule",
    "FloquetResult",
    "HillResult",
    "contact_schedule",
    "floquet",
    "hill",
    "monodromy",
]
