"""Result types of the time integrators."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from geardyn.model.system import System
from geardyn.status import Outcome, Status


@dataclass(frozen=True)
class RecordPlan:
    """Which states of a run to store: ``count`` step indices ``start + k stride``.

    Step index ``i`` is the state at ``tau_i = (i // N) T + (i % N) T / N`` (``N`` steps per
    period; written this way so that every period start is exactly ``k T``).
    """

    start: int
    stride: int
    count: int

    def indices(self) -> np.ndarray:
        return self.start + self.stride * np.arange(self.count, dtype=np.int64)

    def times(self, steps_per_period: int, period: float) -> np.ndarray:
        i = self.indices()
        return (i // steps_per_period) * period + (i % steps_per_period) * (
            period / steps_per_period)


@dataclass(frozen=True)
class RawRun:
    """What an integrator returns before it is wrapped into a :class:`TimeResponse`."""

    tau: np.ndarray
    x: np.ndarray
    v: np.ndarray
    x_poincare: np.ndarray
    v_poincare: np.ndarray
    steps: int
    wall_time: float
    stats: dict


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class TimeResponse(Outcome):
    """A time response of a :class:`~geardyn.model.system.System` at base frequency ``W``.

    ``tau`` (``nt``,) are the recorded instants and ``x``, ``v`` (``n_dof x nt``) displacement
    and velocity there; ``q`` and ``u`` (``n_el x nt``) the element coordinates ``q = w . x``
    and deflections ``u = q - E(tau)`` (the dead-zone argument). ``poincare_tau``,
    ``poincare_x``, ``poincare_v`` hold the state once per base period at ``tau = k T``
    (phase 0), for every recorded period including the start of the first and the end of
    the last. ``steps``: work done, transient included (Newmark: time steps; reference:
    right-hand-side evaluations). ``options``: the settings used (e.g.
    ``steps_per_period``); ``stats``: counters (contact-state iterations, events, ...).
    """

    system: System = field(repr=False)
    omega: float
    method: str
    tau: np.ndarray = field(repr=False)
    x: np.ndarray = field(repr=False)
    v: np.ndarray = field(repr=False)
    q: np.ndarray = field(repr=False)
    u: np.ndarray = field(repr=False)
    poincare_tau: np.ndarray = field(repr=False)
    poincare_x: np.ndarray = field(repr=False)
    poincare_v: np.ndarray = field(repr=False)
    steps: int
    wall_time: float
    options: dict = field(default_factory=dict)
    stats: dict = field(default_factory=dict)
    #: :mod:`geardyn.status`: ``success``, or ``blowup`` with the periods before it kept
    status: Status = Status.SUCCESS
    message: str = ""
    #: base periods integrated from ``tau = 0``, transient included (all of them on success)
    periods_done: int | None = None
    #: the :class:`~geardyn.errors.IntegrationError` that ended the run early, if any
    error: Exception | None = field(default=None, repr=False, compare=False)

    def __post_init__(self) -> None:
        for name in ("tau", "x", "v", "q", "u", "poincare_tau", "poincare_x", "poincare_v"):
            object.__setattr__(self, name, _frozen(getattr(self, name)))

    @property
    def period(self) -> float:
        """Base period ``T = 2 pi / W``."""
        return 2.0 * np.pi / self.omega

    @property
    def n_periods(self) -> int:
        """Number of recorded periods."""
        return int(self.poincare_tau.size - 1)

    @property
    def final_state(self) -> tuple[np.ndarray, np.ndarray]:
        """``(x, v)`` at the end of the run (a period start: continue from here)."""
        return self.poincare_x[:, -1].copy(), self.poincare_v[:, -1].copy()

    def poincare(self) -> np.ndarray:
        """The Poincare samples as rows ``[x_1..x_n, v_1..v_n]``, one per period start."""
        return np.vstack([self.poincare_x, self.poincare_v]).T

    def impact(self, index: int = 0) -> tuple[str, str]:
        """Impact regime and flank of element ``index`` over the recorded samples (MODEL.md)."""
        from geardyn.harmonic.solution import classify_impact

        u = self.u[index]
        return classify_impact(float(u.min()), float(u.max()),
                               self.system.backlash[index].half_gap)
