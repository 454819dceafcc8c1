"""A time response at one frequency (``geardyn simulate``), as one library call.

:func:`simulation` integrates ``transient + periods`` base periods of a problem with the
chosen integrator (:func:`geardyn.integrate.simulate`: compiled Newmark, or the reference
integrator), records a grid fit for plotting by default (about 200 samples per period of
the fastest time scale; ``record_every=1`` keeps every step), and returns a
:class:`Simulation` that writes ``timeseries.csv``, ``poincare.csv``, ``timeseries.nc`` and
``timeseries.png``. An integration that blows up returns what finished (every base period
before the failure) with status ``blowup``; it does not raise.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from geardyn.errors import ConfigError
from geardyn.status import Outcome, Status

#: most rows timeseries.csv may hold (about 25 bytes per number: ~200 MB for a gear pair)
MAX_RECORDED = 1_000_000
#: most integration steps one run may take (Newmark: ~25 min at 70 M steps/s)
MAX_STEPS = 10**11
METHODS = ("newmark", "reference", "exact")
NAMES = {"omega": "omega", "periods": "periods", "x0": "x0", "v0": "v0",
         "record_every": "record_every", "steps_per_period": "steps_per_period",
         "method": "method"}


@dataclass
class Simulation(Outcome):
    """A time response of a problem at ``omega``: the
    :class:`~geardyn.integrate.response.TimeResponse` ``response`` (its ``status`` and
    ``message`` are the result's) and the settings that produced it."""

    problem: Any
    omega: float
    omega_base: float
    response: Any
    settings: dict = field(default_factory=dict)

    @property
    def status(self) -> Status:
        return self.response.status

    @property
    def message(self) -> str:
        return self.response.message

    @property
    def compute_s(self) -> float:
        return float(self.response.wall_time)

    def columns(self) -> dict[str, np.ndarray]:
        """``timeseries.csv``: the recorded states (the columns of ``waveform.csv``)."""
        from geardyn.io.results import state_columns

        r = self.response
        return state_columns(self.problem, r.tau, r.x, r.v, r.q, r.u)

    def poincare(self) -> dict[str, np.ndarray]:
        """``poincare.csv``: the state at every ``tau = k T`` of the recorded periods."""
        from geardyn.io.results import poincare_columns

        r = self.response
        k = np.rint(r.poincare_tau / r.period).astype(np.int64)
        return poincare_columns(self.problem, k, r.poincare_tau, r.poincare_x, r.poincare_v)

    def regimes(self) -> list[dict[str, Any]]:
        """Impact regime of every element over the recorded samples."""
        from geardyn.harmonic.solution import classify_impact

        r, out = self.response, []
        if r.u.shape[1] == 0:
            return out
        for e in range(self.problem.system.n_elements):
            lo, hi = float(r.u[e].min()), float(r.u[e].max())
            regime, flank = classify_impact(lo, hi, self.problem.system.backlash[e].half_gap)
            out.append({"element": e + 1, "regime": regime, "flank": flank, "u_min": lo,
                        "u_max": hi})
        return out

    def settling(self) -> float | None:
        """``|P_k - P_k-1| / |P_k|`` of the last two Poincare samples (max-norms)."""
        r = self.response
        P = np.vstack([r.poincare_x, r.poincare_v])
        if P.shape[1] < 2:
            return None
        return float(np.max(np.abs(P[:, -1] - P[:, -2])) / max(np.max(np.abs(P[:, -1])),
                                                               1e-300))

    def title(self) -> str:
        from geardyn.io.results import frequency_line, parameter_line

        s = self.settings
        stride = s["record_every"]
        return (f"{frequency_line(self.problem, self.omega)}; {parameter_line(self.problem)}\n"
                f"{s['method']}, {s['steps_per_period']} steps/period, periods "
                f"{s['transient_periods']}..{s['transient_periods'] + s['periods']} "
                f"(T = {self.response.period:.4g}), "
                + ("every step recorded" if stride == 1
                   else f"every {stride}th step recorded"))

    def attrs(self) -> dict[str, Any]:
        """The dataset's attributes: frequencies, settings, status, statistics."""
        r = self.response
        out = {"omega": self.omega, "omega_base": self.omega_base,
               "omega_mesh": self.problem.omega_mesh(self.omega),
               "omega_meaning": self.problem.omega_meaning(), **self.settings,
               "status": "complete" if self.success else "failed"}
        if not self.success:
            out.update(error=self.message, periods_done=r.periods_done)
            return out
        out["elements"] = self.regimes()
        out["statistics"] = {"wall_time_s": r.wall_time, "work": r.steps,
                             "work_unit": {"newmark": "time steps",
                                           "exact": "grid steps"}.get(
                                 r.method, "right-hand-side evaluations"),
                             "last_poincare_distance": self.settling(), **r.stats}
        out["figure"] = {"title": self.title()}
        return out

    def figure(self) -> Any:
        """``timeseries.png`` as a matplotlib figure."""
        from geardyn.plots.timeseries import timeseries_figure

        return timeseries_figure(self.problem, self.columns(), self.poincare(),
                                 title=self.title())

    def to_dataset(self) -> Any:
        """The time response as an :class:`xarray.Dataset` (what ``timeseries.nc`` holds)."""
        from geardyn.io.results import timeseries_dataset

        return timeseries_dataset(self.problem, self.columns(), self.poincare(),
                                  attrs=self.attrs()).to_xarray()

    def write(self, out: Any, *, figures: Any = None, attrs: dict | None = None
              ) -> list[Path]:
        """Write ``poincare.csv``, ``timeseries.csv``, ``config.toml``, ``timeseries.nc``
        and (when the integration finished) ``timeseries.png`` into ``out``. What finished
        is written first: a blow-up keeps it."""
        from geardyn.io.results import timeseries_dataset
        from geardyn.io.store import as_output
        from geardyn.plots import schedule
        from geardyn.plots.timeseries import timeseries_figure

        out = as_output(out, "simulate", self.identity())
        columns, poincare = self.columns(), self.poincare()
        written = [out.write_csv("poincare.csv", poincare),
                   out.write_csv("timeseries.csv", columns),
                   out.write_text("config.toml", self.problem.to_toml())]
        meta = {**(attrs or {}), **self.attrs()}
        written.append(out.write_netcdf("timeseries.nc", timeseries_dataset(
            self.problem, columns, poincare, attrs=meta)))
        if self.success:
            written += schedule(out, figures, "timeseries.png", timeseries_figure,
                                self.problem, columns, poincare, title=self.title())()
        return written

    def identity(self) -> dict[str, Any]:
        return {"omega": self.omega, "preset": self.problem.preset,
                "problem": self.problem.document, **self.settings}

    def summary(self) -> list[str]:
        """The lines ``geardyn simulate`` prints."""
        r, s = self.response, self.settings
        mesh = self.problem.omega_mesh(self.omega)
        if not self.success:
            kept = max(0, (r.periods_done or 0) - s["transient_periods"])
            return [f"simulate: integration failed after {r.periods_done} of "
                    f"{s['transient_periods'] + s['periods']} base periods; kept {kept} "
                    f"recorded period(s): {r.poincare_tau.size} Poincare rows, {r.tau.size} "
                    f"time samples"]
        lines = [f"simulate: omega = {self.omega:.6g}, W = {self.omega_base:.6g}"
                 + (f", we/w0 = {mesh:.6g}" if mesh is not None else "")
                 + f": {s['method']}, {s['steps_per_period']} steps per period, "
                 f"{s['transient_periods']} + {s['periods']} periods in {r.wall_time:.3g} s, "
                 f"{r.tau.size} samples recorded (every {s['record_every']} step(s))"]
        for item in self.regimes():
            lines.append(f"  element {item['element']}: {item['regime']} (flank "
                         f"{item['flank']}) over the recorded periods, u in "
                         f"[{item['u_min']:.4g}, {item['u_max']:.4g}]")
        settle = self.settling()
        if settle is not None:
            lines.append(f"  last Poincare step |P_k - P_k-1| / |P_k| = {settle:.2e}"
                         + (" (1T-periodic to this level)" if settle < 1e-6 else ""))
        return lines


def settings_of(problem: Any, omega: float, periods: int, *, method: str = "newmark",
                transient: int = 0, steps_per_period: int | None = None,
                record_every: int | None = None, x0: Sequence[float] | None = None,
                v0: Sequence[float] | None = None, names: dict[str, str] | None = None
                ) -> dict[str, Any]:
    """The validated, resolved settings of a :func:`simulation` (what identifies a run):
    bad input raises :class:`~geardyn.errors.ConfigError` naming the input (``names``)."""
    from geardyn.integrate import default_record_every, default_steps_per_period, static_equilibrium
    from geardyn.studies.steady import check_frequency

    n = {**NAMES, **(names or {})}
    system = problem.system
    W = check_frequency(problem, float(omega), n["omega"])
    if method not in METHODS:
        raise ConfigError(f"method: must be one of {', '.join(METHODS)} (got {method!r})")
    if method == "exact":
        from geardyn.integrate.exact import require_time_invariant

        require_time_invariant(system, f"{n.get('method', 'method')} exact",
                               f"{n.get('method', 'method')} newmark")
    for name, value in (("x0", x0), ("v0", v0)):
        if value is not None and len(value) != system.n_dof:
            raise ConfigError(f"{n[name]}: must have {system.n_dof} numbers, one per DOF "
                              f"({', '.join(system.labels)}; got {len(value)})")
        if value is not None and not all(math.isfinite(float(a)) for a in value):
            raise ConfigError(f"{n[name]}: must be finite numbers (got {list(value)!r})")
    nsp = int(steps_per_period or default_steps_per_period(system, W))
    stride = int(record_every or default_record_every(system, W, nsp))
    rows = (periods * nsp) // stride + 1
    if rows > MAX_RECORDED:
        need = -(-(periods * nsp) // (MAX_RECORDED - 1))
        raise ConfigError(
            f"{n['periods']} {periods} at {nsp} steps per period would record {rows} rows "
            f"(limit {MAX_RECORDED}); use {n['record_every']} {need} or more, or fewer periods")
    if (periods + transient) * nsp > MAX_STEPS:
        raise ConfigError(
            f"{n['periods']} {periods} + {transient} transient periods at {nsp} steps per "
            f"period is {(periods + transient) * nsp:.3g} steps (limit {MAX_STEPS:.0e}); use "
            f"fewer periods or {n['steps_per_period']}")
    xs = (np.asarray(x0, dtype=float) if x0 is not None else static_equilibrium(system, W))
    vs = np.asarray(v0, dtype=float) if v0 is not None else np.zeros(system.n_dof)
    return {"method": method, "periods": int(periods), "transient_periods": int(transient),
            "steps_per_period": nsp, "record_every": stride, "x0": xs.tolist(),
            "v0": vs.tolist(), "start": "given" if x0 is not None else "static equilibrium"}


def simulation(problem: Any, omega: float, periods: int, *, method: str = "newmark",
               transient: int = 0, steps_per_period: int | None = None,
               record_every: int | None = None, x0: Sequence[float] | None = None,
               v0: Sequence[float] | None = None,
               progress: Callable[[int, int], None] | None = None,
               names: dict[str, str] | None = None) -> Simulation:
    """Integrate ``transient + periods`` base periods of ``problem`` at ``omega`` (``w1/w0``
    of a gear pair, ``W`` of a generic system) from ``x0, v0`` (default: the static
    equilibrium at rest) and record the last ``periods``.

    ``method``: ``newmark`` (compiled, default), ``reference`` (``solve_ivp`` restarted at
    every contact change) or ``exact`` (event-driven matrix exponentials: exact at every
    sample, time-invariant element stiffness). ``steps_per_period``: Newmark steps per base
    period (default
    :func:`geardyn.integrate.default_steps_per_period`; the recording grid of the other
    methods). ``record_every``: keep every k-th step (default: about 200 samples per period
    of the fastest time scale; ``1`` keeps every step). ``progress(done, total)`` after
    every chunk of periods. Returns a :class:`Simulation`; a blow-up keeps what finished.
    """
    from geardyn.integrate import simulate
    from geardyn.io.config import as_problem

    problem = as_problem(problem)
    s = settings_of(problem, omega, periods, method=method, transient=transient,
                    steps_per_period=steps_per_period, record_every=record_every, x0=x0,
                    v0=v0, names=names)
    W = problem.base_frequency(omega)
    response = simulate(problem.system, W, s["periods"], method=method,
                        x0=np.array(s["x0"]), v0=np.array(s["v0"]),
                        steps_per_period=s["steps_per_period"], record="all",
                        record_every=s["record_every"], transient_periods=s["transient_periods"],
                        raise_on_failure=False, progress=progress)
    return Simulation(problem, float(omega), W, response, s)


__all__ = ["MAX_RECORDED", "MAX_STEPS", "METHODS", "Simulation", "settings_of", "simulation"]
