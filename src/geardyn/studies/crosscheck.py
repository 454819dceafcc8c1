"""Seed Fig. 3 as one library call: the harmonic-balance steady state against time
integration from rest (``geardyn compare``).

:func:`comparison` solves the periodic steady state at one frequency twice: by harmonic
balance (IHBM, a cold start from the static equilibrium) and by compiled Newmark integration
from the static equilibrium at rest until the Poincare map settles
(``|P_k - P_k-m| <= tol |P_k|``, ``P = [x, v]`` at ``tau = k T``, ``m`` the subharmonic).
It aligns the two over one steady-state period (a period-``m`` orbit may lag the HB one by
whole base periods), measures their largest difference relative to the peak-to-peak per DOF,
element coordinate and velocity, compares the impact regimes, and times both solves (BLAS on
one thread, kernels compiled beforehand). The :class:`Comparison` writes ``compare.json``,
``compare.csv``, ``compare.nc`` and ``compare.png``.
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from geardyn.errors import ConfigError, ConvergenceError, NumericalError
from geardyn.status import Outcome, Status

#: most samples of the compared period (steps per period x subharmonic)
MAX_SAMPLES = 2_000_000


def relative_difference(a: np.ndarray, b: np.ndarray) -> float:
    """``max |a - b|`` over ``max(b) - min(b)`` (the measure of seed Fig. 3's agreement)."""
    ptp = float(np.ptp(b))
    diff = float(np.max(np.abs(a - b)))
    return diff / ptp if ptp > 0 else (0.0 if diff == 0.0 else math.inf)


@dataclass
class Comparison(Outcome):
    """HB against time integration at one frequency.

    ``hb`` and ``newmark`` are tables on the same ``tau`` grid (one steady-state period; the
    columns of ``waveform.csv``); ``record`` is ``compare.json`` (differences, timings,
    impact regimes, every parameter). ``status`` is ``not_settled`` when Newmark did not
    reach the tolerance within ``max_periods`` (the comparison then uses its last state).
    """

    problem: Any
    omega: float
    omega_base: float
    solution: Any
    steady: Any
    hb: dict[str, np.ndarray]
    newmark: dict[str, np.ndarray]
    record: dict[str, Any]
    settings: dict = field(default_factory=dict)
    status: Status = Status.SUCCESS
    message: str = ""

    @property
    def max_relative_difference(self) -> float:
        return float(self.record["max_relative_difference"]["overall"])

    @property
    def compute_s(self) -> float:
        return float(self.record["hb_wall_time_s"] + self.record["newmark_wall_time_s"])

    def table(self) -> dict[str, np.ndarray]:
        """``compare.csv``: ``tau``, then each waveform column as ``NAME_ihbm`` and
        ``NAME_newmark``."""
        both = {"tau": self.newmark["tau"]}
        for key in self.hb:
            if key != "tau":
                both[f"{key}_ihbm"] = self.hb[key]
                both[f"{key}_newmark"] = self.newmark[key]
        return both

    def dataset_spec(self, attrs: dict | None = None) -> Any:
        """``compare.nc``: every column of ``compare.csv`` over ``tau``; ``compare.json``
        (parameters, options, differences, timings) as attributes."""
        from geardyn.io import netcdf3
        from geardyn.io.results import units
        from geardyn.io.store import nc_attrs

        u = units(self.problem)

        def unit(key: str) -> str:
            base = key.rsplit("_", 1)[0]
            if base == "dte_m":
                return "m"
            return u.get(base.rstrip("0123456789"), "dimensionless")

        both = self.table()
        data = {key: (("tau",), values, {"units": unit(key),
                                         "long_name": key.replace("_ihbm", " (IHBM)")
                                         .replace("_newmark", " (Newmark from rest)")})
                for key, values in both.items() if key != "tau"}
        coords = {"tau": ("tau", both["tau"], {"long_name": "dimensionless time",
                                               "units": u["tau"]})}
        meta = {"title": "geardyn comparison: IHBM steady state vs Newmark from rest",
                **self.record, **(attrs or {}), "config_toml": self.problem.to_toml()}
        return netcdf3.dataset(data, coords, nc_attrs(meta))

    def to_dataset(self) -> Any:
        """The comparison as an :class:`xarray.Dataset` (what ``compare.nc`` holds)."""
        return self.dataset_spec().to_xarray()

    def figure(self) -> Any:
        """``compare.png`` (seed Fig. 3) as a matplotlib figure."""
        from geardyn.plots.compare import comparison_figure

        fig = self.record["figure"]
        return comparison_figure(self.problem, self.hb, self.newmark, title=fig["title"],
                                 circles=fig["circles"])

    def write(self, out: Any, *, figures: Any = None, attrs: dict | None = None
              ) -> list[Path]:
        """Write ``compare.json``, ``compare.csv``, ``config.toml``, ``compare.nc`` and
        ``compare.png`` into ``out`` (a path or an :class:`~geardyn.io.store.OutputFolder`)."""
        from geardyn.io.store import as_output
        from geardyn.plots import schedule
        from geardyn.plots.compare import comparison_figure

        out = as_output(out, "compare", self.identity())
        record = {**self.record, **(attrs or {})}
        written = [out.write_json("compare.json", record),
                   out.write_csv("compare.csv", self.table()),
                   out.write_text("config.toml", self.problem.to_toml()),
                   out.write_netcdf("compare.nc", self.dataset_spec(attrs))]
        fig = record["figure"]
        written += schedule(out, figures, "compare.png", comparison_figure, self.problem,
                            self.hb, self.newmark, title=fig["title"],
                            circles=fig["circles"])()
        return written

    def identity(self) -> dict[str, Any]:
        return {"omega": self.omega, "preset": self.problem.preset,
                "problem": self.problem.document, **self.settings}

    def summary(self) -> list[str]:
        """The lines ``geardyn compare`` prints."""
        r, sol, ss = self.record, self.solution, self.steady
        mesh = self.problem.omega_mesh(self.omega)
        lines = [f"compare: omega = {self.omega:.6g}, W = {self.omega_base:.6g}"
                 + (f", we/w0 = {mesh:.6g}" if mesh is not None else ""),
                 f"  IHBM: {r['harmonics']} harmonics, {sol.iterations} iterations, residual "
                 f"{sol.residual:.1e}, {r['hb_wall_time_s'] * 1e3:.3g} ms",
                 f"  Newmark from rest: {r['steps_per_period']} steps/period, settled to "
                 f"{self.settings['tol']:g} in {ss.periods} periods, "
                 f"{r['newmark_wall_time_s'] * 1e3:.3g} ms (compile excluded)",
                 "  max |Newmark - IHBM| / peak-to-peak: "
                 + ", ".join(f"{k} {v:.2e}" for k, v in r["max_relative_difference"].items()
                             if k != "overall")]
        for item in r["impact"]:
            lines.append(f"  element {item['element']}: IHBM {item['ihbm']}, Newmark "
                         f"{item['newmark']}")
        return lines


def comparison(problem: Any, omega: float, *, tol: float = 1e-8,
               steps_per_period: int | None = None, max_periods: int = 20000,
               progress: Any = None, names: dict[str, str] | None = None) -> Comparison:
    """Seed Fig. 3 at ``omega`` (``w1/w0`` of a gear pair, ``W`` of a generic system): the
    IHBM steady state against Newmark from rest (see the module text).

    ``tol``: the settling criterion of the Poincare map; ``steps_per_period``: Newmark steps
    per base period (default :func:`geardyn.integrate.default_steps_per_period`);
    ``max_periods``: give up after that many base periods (the result then has status
    ``not_settled``). ``progress(text)`` is told what runs (the HB solve, the Newmark
    periods so far and the Poincare distance). A harmonic-balance solve that does not
    converge raises :class:`~geardyn.errors.ConvergenceError` with its residual.
    """
    from threadpoolctl import threadpool_limits

    from geardyn.continuation.start import solve_periodic
    from geardyn.harmonic.basis import HarmonicBasis
    from geardyn.integrate import default_steps_per_period, simulate, steady_state
    from geardyn.io.config import as_problem
    from geardyn.studies.steady import check_frequency

    problem = as_problem(problem)
    n = names or {}
    W = check_frequency(problem, float(omega), n.get("omega", "omega"))
    if not 0.0 < tol < 1.0:
        raise ConfigError(f"{n.get('tol', 'tol')}: must be a number in (0, 1) (got {tol!r})")
    basis = problem.basis()
    system, options = problem.system, problem.hb_options()
    m = basis.subharmonic
    nsp = int(steps_per_period or default_steps_per_period(system, W))
    if nsp * m > MAX_SAMPLES:
        raise ConfigError(f"{n.get('steps_per_period', 'steps_per_period')} {nsp}: one "
                          f"steady-state period would hold {nsp * m} samples (limit "
                          f"{MAX_SAMPLES})")
    settings = {"tol": tol, "steps_per_period": nsp, "max_periods": int(max_periods)}
    where = f"omega={omega:.6g} (W={W:.6g}, {basis.n_harmonics} harmonics)"
    with threadpool_limits(limits=1):
        # warm-ups: compile (or load from the on-disk cache) the kernels of both methods
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # 2 harmonics may not hold the forcing
            try:
                solve_periodic(system, W, HarmonicBasis(2, m), options=options,
                               raise_on_failure=False)
            except (ArithmeticError, NumericalError):
                pass
        steady_state(system, W, max_periods=1, steps_per_period=nsp, record_orbit=False)
        tell = progress or (lambda text: None)
        tell(f"harmonic balance, {basis.n_harmonics} harmonics")
        t0 = time.perf_counter()
        try:
            sol = solve_periodic(system, W, basis, options=options, raise_on_failure=False)
        except ArithmeticError as exc:
            raise NumericalError(f"harmonic balance failed at {where}: "
                                 f"{type(exc).__name__}: {exc}") from exc
        t_hb = time.perf_counter() - t0
        if not sol.converged:
            raise ConvergenceError(f"harmonic balance did not converge ({sol.message})",
                                   residual=sol.residual, iterations=sol.iterations,
                                   where=where)
        def periods(k: int, d: float) -> None:
            tell(f"Newmark from rest: {k} base periods, Poincare distance {d:.2e} "
                 f"(tol {tol:g})")

        t0 = time.perf_counter()
        ss = steady_state(system, W, method="newmark", tol=tol, max_periods=int(max_periods),
                          period_multiple=m, steps_per_period=nsp, record_orbit=False,
                          progress=periods if progress is not None else None)
        t_nm = time.perf_counter() - t0
    orbit = simulate(system, W, m, x0=ss.x, v0=ss.v, steps_per_period=nsp)
    hb, nm = _aligned_tables(problem, sol, orbit, m, nsp, W)
    record = _record(problem, omega, W, sol, ss, hb, nm, t_hb, t_nm, settings, basis)
    status, message = Status.SUCCESS, (
        f"max difference {record['max_relative_difference']['overall']:.2e} of the "
        f"peak-to-peak")
    if not ss.converged:
        status = Status.NOT_SETTLED
        message = (f"Newmark did not settle within {max_periods} periods at {where}: last "
                   f"Poincare distance {ss.distance[-1]:.2e} > tol {tol:g} (not periodic here, "
                   f"or raise max_periods); the comparison was made with that state")
    return Comparison(problem, float(omega), W, sol, ss, hb, nm, record, settings, status,
                      message)


def _aligned_tables(problem, sol, orbit, m, nsp, W):
    """The HB and Newmark tables over one steady-state period, the HB one shifted by the
    whole base periods that fit the Newmark orbit best."""
    from geardyn.io.results import state_columns

    system = problem.system
    sl = slice(0, m * nsp)  # one steady-state period, end point excluded
    tau = orbit.tau[sl]
    T = 2.0 * math.pi / W
    n = system.n_dof

    def hb_table(shift: int) -> dict:
        t = tau + shift * T  # a period-m orbit may lag the HB one by whole base periods
        q = np.array([sol.q(t, e) for e in range(system.n_elements)]).reshape(-1, t.size)
        u = np.array([sol.u(t, e) for e in range(system.n_elements)]).reshape(-1, t.size)
        return state_columns(problem, tau, sol.displacement(t), sol.velocity(t), q, u)

    nm = state_columns(problem, tau, orbit.x[:, sl], orbit.v[:, sl], orbit.q[:, sl],
                       orbit.u[:, sl])
    tables = [hb_table(j) for j in range(m)]
    errs = [max(relative_difference(nm[f"x{i + 1}"], t[f"x{i + 1}"]) for i in range(n))
            for t in tables]
    return tables[int(np.argmin(errs))], nm


def _record(problem, omega, W, sol, ss, hb, nm, t_hb, t_nm, settings, basis) -> dict:
    """``compare.json``."""
    from geardyn import __version__
    from geardyn.harmonic.solution import classify_impact
    from geardyn.io.results import element_names, frequency_line, parameter_line, units

    system, m, nsp = problem.system, basis.subharmonic, settings["steps_per_period"]
    n = system.n_dof
    names = element_names(problem)
    dof_diff = {f"x{i + 1}": relative_difference(nm[f"x{i + 1}"], hb[f"x{i + 1}"])
                for i in range(n)}
    overall = max(dof_diff.values())
    el_diff = {k: relative_difference(nm[k], hb[k]) for k in names}
    vel_diff = {f"v{i + 1}": relative_difference(nm[f"v{i + 1}"], hb[f"v{i + 1}"])
                for i in range(n)}
    impact = []
    for e, name in enumerate(names):
        info = sol.impact(e)
        regime, flank = classify_impact(float(nm["u" + name[1:]].min()),
                                        float(nm["u" + name[1:]].max()),
                                        system.backlash[e].half_gap)
        impact.append({"element": e + 1, "name": name, "ihbm": info.regime,
                       "ihbm_flank": info.flank, "newmark": regime, "newmark_flank": flank,
                       "agree": regime == info.regime,
                       "contact_fraction_ihbm": info.contact_fraction})
    T = 2.0 * math.pi / W
    options = problem.hb_options()
    tol = settings["tol"]
    record = {
        "geardyn_version": __version__,
        "model": problem.model,
        "omega": float(omega),
        "omega_base": W,
        "omega_mesh": problem.omega_mesh(omega),
        "omega_meaning": problem.omega_meaning(),
        "period_tau": m * T,
        "subharmonic": m,
        "max_relative_difference": {**dof_diff, "overall": overall},
        "max_relative_difference_elements": el_diff,
        "max_relative_difference_velocity": {**vel_diff, "overall": max(vel_diff.values())},
        "difference_definition": "max over one steady-state period of |Newmark - IHBM| "
        "divided by (max - min) of the IHBM waveform, per DOF; overall = max over DOFs",
        "hb_wall_time_s": t_hb,
        "newmark_wall_time_s": t_nm,
        "wall_time_ratio_newmark_over_hb": t_nm / t_hb if t_hb > 0 else None,
        "newmark_periods_to_settle": ss.periods,
        "newmark_converged": ss.converged,
        "steps_per_period": nsp,
        "harmonics": basis.n_harmonics,
        "impact": impact,
        "newmark_compile_excluded": True,
        "hb_compile_excluded": True,
        "blas_threads": 1,
        "hb": {"wall_time_s": t_hb, "harmonics": basis.n_harmonics, "method": options.method,
               "tol": options.tol, "iterations": sol.iterations, "residual": sol.residual,
               "converged": sol.converged, "message": sol.message,
               "start": "static equilibrium (cold start)", "timed": "one solve_periodic call"},
        "newmark": {"wall_time_s": t_nm, "periods_to_settle": ss.periods,
                    "cycles_to_settle": ss.periods * (problem.gear.mesh_harmonic
                                                      if problem.gear else 1),
                    "cycles_meaning": "mesh cycles" if problem.gear else "base periods",
                    "steps_per_period": nsp, "steps": ss.periods * nsp, "tol": tol,
                    "converged": ss.converged, "max_periods": settings["max_periods"],
                    "last_distance": float(ss.distance[-1]) if ss.distance.size else None,
                    "contraction_per_period": ss.contraction,
                    "error_estimate": ss.error_estimate,
                    "criterion": "|P_k - P_k-m| <= tol |P_k| (max-norms), P = [x, v] at "
                    "tau = k T, m = subharmonic",
                    "start": "static equilibrium under the mean loads, at rest",
                    "timed": "one steady_state call (compiled kernel, orbit recording "
                    "excluded)"},
        "parameters": problem.parameters(),
        "solver": problem.solver_settings(),
        "units": units(problem),
    }
    if problem.gear is not None:
        record["mesh_harmonic"] = problem.gear.mesh_harmonic
        record["dimensionless"] = problem.gear.pair.dimensionless()
    title = (f"{frequency_line(problem, omega)}; {parameter_line(problem)}\n"
             f"IHBM {basis.n_harmonics} harmonics ({t_hb * 1e3:.3g} ms) vs Newmark "
             f"{nsp} steps/period from rest, settled in {ss.periods} periods "
             f"({t_nm * 1e3:.3g} ms); max difference {overall:.2e} of peak-to-peak")
    top = problem.gear.mesh_harmonic if problem.gear else system.max_harmonic()
    circles = min(max(48, 16 * top * m), 480)  # about 16 per fastest excitation cycle
    record["figure"] = {"title": title, "circles": circles}  # what plot needs to redraw
    return record


__all__ = ["MAX_SAMPLES", "Comparison", "comparison", "relative_difference"]
