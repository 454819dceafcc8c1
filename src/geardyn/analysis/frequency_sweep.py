"""Brute-force frequency sweeps by time integration, the way a test rig (or the seed) traces
a response curve: at each frequency integrate past the transient from the state left by the
previous frequency, then measure. An up-sweep and a down-sweep expose the jumps and the
hysteresis range; they are the independent check of the continuation's folds."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from geardyn.harmonic.solution import classify_impact
from geardyn.model.system import System


@dataclass(frozen=True)
class SweepResult:
    """Measured steady response along a sweep (arrays in sweep order).

    ``amplitude`` is half the peak-to-peak of ``q`` of the first element over the last
    ``measure_periods`` periods; ``impact`` the regime of ``u`` there.
    """

    omega: np.ndarray
    amplitude: np.ndarray
    q_max: np.ndarray
    q_min: np.ndarray
    impact: tuple[str, ...]
    periods: int
    measure_periods: int
    steps: int

    def jumps(self, threshold: float = 0.2) -> list[dict]:
        """Frequencies where the amplitude changes by more than ``threshold`` times the
        largest amplitude of the sweep between neighbouring frequencies: the jumps."""
        out = []
        a = self.amplitude
        big = max(float(np.max(np.abs(a), initial=0.0)), 1e-300)
        for i in range(a.size - 1):
            if abs(a[i + 1] - a[i]) > threshold * big:
                out.append({"from": float(self.omega[i]), "to": float(self.omega[i + 1]),
                            "amplitude_before": float(a[i]), "amplitude_after": float(a[i + 1])})
        return out


def frequency_sweep(
    system: System,
    omegas: np.ndarray,
    *,
    periods: int = 150,
    measure_periods: int = 10,
    method: str = "newmark",
    steps_per_period: int | None = None,
    x0: np.ndarray | None = None,
    v0: np.ndarray | None = None,
) -> SweepResult:
    """Integrate ``periods`` base periods at each ``W`` in ``omegas`` (in the given order),
    carrying the state over, and measure the last ``measure_periods`` on the default
    recording grid (:func:`~geardyn.integrate.default_record_every`: about 200 samples per
    fastest period; every step would cost ten times the integration in memory traffic and
    move the extremes by less than 1e-4 of the amplitude)."""
    from geardyn.integrate import default_record_every, default_steps_per_period, simulate

    omegas = np.asarray(omegas, dtype=float)
    x, v = x0, v0
    amp, qmax, qmin, impact = [], [], [], []
    steps = 0
    e = system.backlash[0] if system.backlash else None
    for W in omegas:
        nsp = steps_per_period or default_steps_per_period(system, float(W))
        r = simulate(system, float(W), periods, method=method, x0=x, v0=v, record="all",
                     transient_periods=periods - measure_periods, steps_per_period=nsp,
                     record_every=default_record_every(system, float(W), nsp))
        steps += int(r.steps)
        q = r.q[0] if e is not None else r.x[0]
        qmax.append(float(q.max()))
        qmin.append(float(q.min()))
        amp.append(0.5 * (qmax[-1] - qmin[-1]))
        if e is not None:
            u = r.u[0]
            impact.append(classify_impact(float(u.min()), float(u.max()), e.half_gap)[0])
        else:
            impact.append("")
        x, v = r.final_state
    return SweepResult(omegas, np.array(amp), np.array(qmax), np.array(qmin), tuple(impact),
                       periods, measure_periods, steps)
