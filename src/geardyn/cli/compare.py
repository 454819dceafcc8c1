"""``geardyn compare``: seed Fig. 3, the IHBM steady state against Newmark from rest."""

from __future__ import annotations

import argparse
import math
import time
import warnings

from geardyn.cli import common
from geardyn.cli.simulate import steps_int

NAME = "compare"
HELP = "IHBM steady state vs Newmark integration from rest (seed Fig. 3)"
DESCRIPTION = """\
Solve the periodic steady state at one frequency twice: by harmonic balance (IHBM, from
the static equilibrium, with --harmonics) and by compiled Newmark integration from the
static equilibrium at rest until the Poincare map settles (|P_k - P_k-m| <= --tol |P_k|,
P = [x, v] at tau = k T, m = solver.subharmonic), then overlay both over one steady-state
period and write to --out DIR:
  compare.png   per DOF the IHBM waveform (circles) over the Newmark one (line), and their
                difference relative to the peak-to-peak
  compare.json  largest difference relative to the peak-to-peak (per DOF, per element
                coordinate, overall), both wall times (the IHBM solve; the Newmark
                integration to the steady state), the Newmark periods needed to settle,
                steps per period, harmonics, impact regimes, every parameter
  compare.csv   both waveforms on the Newmark grid: tau, then each column of
                waveform.csv as NAME_ihbm and NAME_newmark
  compare.nc    all of it as a netCDF dataset (xarray reads it): the waveforms, every parameter,
                option and result of compare.json, the geardyn version and the command line
  config.toml   the resolved input;  run.json  the run manifest
Both timings run with BLAS pinned to one thread, after a warm-up that compiles the kernels
(compile time excluded). --omega is dimensionless: w1/w0 for a gear pair (W = z1 omega with
f0 = 0, W = z1 omega / lcm(z1, z2) with torque fluctuation), the base frequency W for a
generic [system]; tau = w0 t, x dimensionless."""

EPILOG = common.parameter_help()

#: most samples of the compared period (steps per period x subharmonic)
MAX_SAMPLES = 2_000_000


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--omega", metavar="W", type=common.positive_float, required=True,
                        help="frequency, dimensionless: w1/w0 for a gear pair, the base "
                        "frequency W for a generic [system]")
    common.add_problem_options(parser)
    g = parser.add_argument_group("time integration (Newmark, from the static equilibrium)")
    g.add_argument("--tol", metavar="TOL", type=_unit_interval, default=1e-8,
                   help="steady state when the Poincare map moves less than TOL relative "
                   "to |P| in one (sub)period (default 1e-8)")
    g.add_argument("--steps-per-period", metavar="N", type=steps_int,
                   help="Newmark steps per base period (default ceil(800 max(1, H, "
                   "w_max/W)))")
    g.add_argument("--max-periods", metavar="P", type=common.positive_int, default=20000,
                   help="give up after P base periods (count, default 20000)")
    common.add_output_options(parser)


def _unit_interval(text: str) -> float:
    value = common.finite_float(text)
    if not 0.0 < value < 1.0:
        raise argparse.ArgumentTypeError(f"must be a number in (0, 1) (got {text!r})")
    return value


def _rel_diff(a, b) -> float:
    import numpy as np

    ptp = float(np.ptp(b))
    diff = float(np.max(np.abs(a - b)))
    return diff / ptp if ptp > 0 else (0.0 if diff == 0.0 else math.inf)


def run(args: argparse.Namespace) -> int:
    with common.figure_worker() as figures:  # imports matplotlib on the other core
        return _run(args, figures)


def _run(args: argparse.Namespace, figures) -> int:
    from geardyn.cli.solve import checked_frequency

    problem = common.resolve_problem(args)
    common.warn_risky(problem)
    omega, W, basis = checked_frequency(args, problem)
    options = problem.hb_options()
    system = problem.system
    m = basis.subharmonic
    from geardyn.integrate import default_steps_per_period

    nsp = args.steps_per_period or default_steps_per_period(system, W)
    if nsp * m > MAX_SAMPLES:
        raise common.UsageError(f"--steps-per-period {nsp}: one steady-state period would "
                                f"hold {nsp * m} samples (limit {MAX_SAMPLES})")
    settings = {"tol": args.tol, "steps_per_period": nsp, "max_periods": args.max_periods}
    identity = {"omega": omega, "preset": problem.preset, "problem": problem.document,
                **settings}
    out = common.open_output(args, NAME, identity)

    import numpy as np
    from threadpoolctl import threadpool_limits

    from geardyn import __version__
    from geardyn.errors import ConvergenceError, NumericalError
    from geardyn.harmonic.basis import HarmonicBasis
    from geardyn.harmonic.newton import solve_periodic
    from geardyn.harmonic.solution import classify_impact
    from geardyn.integrate import simulate, steady_state
    from geardyn.io.results import (
        comparison_figure,
        element_names,
        frequency_line,
        parameter_line,
        state_columns,
        units,
    )
    from geardyn.io.store import command_line

    where = f"omega={omega:.6g} (W={W:.6g}, {basis.n_harmonics} harmonics)"
    with out.guard():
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
            t0 = time.perf_counter()
            try:
                sol = solve_periodic(system, W, basis, options=options, raise_on_failure=False)
            except ArithmeticError as exc:
                raise NumericalError(f"harmonic balance failed at {where}: "
                                     f"{type(exc).__name__}: {exc}") from exc
            t_hb = time.perf_counter() - t0
            if not sol.converged:
                raise ConvergenceError(
                    f"harmonic balance did not converge ({sol.meta.get('message', 'failed')})",
                    residual=sol.residual, iterations=sol.iterations, where=where)
            t0 = time.perf_counter()
            ss = steady_state(system, W, method="newmark", tol=args.tol,
                              max_periods=args.max_periods, period_multiple=m,
                              steps_per_period=nsp, record_orbit=False)
            t_nm = time.perf_counter() - t0
        orbit = simulate(system, W, m, x0=ss.x, v0=ss.v, steps_per_period=nsp)
        sl = slice(0, m * nsp)  # one steady-state period, end point excluded
        tau = orbit.tau[sl]
        T = 2.0 * math.pi / W
        n = system.n_dof
        names = element_names(problem)

        def hb_table(shift: int) -> dict:
            t = tau + shift * T  # a period-m orbit may lag the HB one by whole base periods
            q = np.array([sol.q(t, e) for e in range(system.n_elements)]).reshape(-1, t.size)
            u = np.array([sol.u(t, e) for e in range(system.n_elements)]).reshape(-1, t.size)
            return state_columns(problem, tau, sol.displacement(t), sol.velocity(t), q, u)

        nm = state_columns(problem, tau, orbit.x[:, sl], orbit.v[:, sl], orbit.q[:, sl],
                           orbit.u[:, sl])
        tables = [hb_table(j) for j in range(m)]
        errs = [max(_rel_diff(nm[f"x{i + 1}"], t[f"x{i + 1}"]) for i in range(n))
                for t in tables]
        shift = int(np.argmin(errs))
        hb = tables[shift]
        dof_diff = {f"x{i + 1}": _rel_diff(nm[f"x{i + 1}"], hb[f"x{i + 1}"]) for i in range(n)}
        overall = max(dof_diff.values())
        el_diff = {k: _rel_diff(nm[k], hb[k]) for k in names}
        vel_diff = {f"v{i + 1}": _rel_diff(nm[f"v{i + 1}"], hb[f"v{i + 1}"]) for i in range(n)}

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
        record = {
            "geardyn_version": __version__,
            "model": problem.model,
            "omega": omega,
            "omega_base": W,
            "omega_mesh": problem.omega_mesh(omega),
            "omega_meaning": problem.omega_meaning(),
            "period_tau": m * T,
            "subharmonic": m,
            "max_relative_difference": {**dof_diff, "overall": overall},
            "max_relative_difference_elements": el_diff,
            "max_relative_difference_velocity": {**vel_diff,
                                                 "overall": max(vel_diff.values())},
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
            "hb": {"wall_time_s": t_hb, "harmonics": basis.n_harmonics,
                   "method": options.method, "tol": options.tol,
                   "iterations": sol.iterations, "residual": sol.residual,
                   "converged": sol.converged, "message": sol.meta.get("message"),
                   "start": "static equilibrium (cold start)",
                   "timed": "one solve_periodic call"},
            "newmark": {"wall_time_s": t_nm, "periods_to_settle": ss.periods,
                        "cycles_to_settle": ss.periods * (problem.gear.mesh_harmonic
                                                          if problem.gear else 1),
                        "cycles_meaning": "mesh cycles" if problem.gear else "base periods",
                        "steps_per_period": nsp, "steps": ss.periods * nsp,
                        "tol": args.tol, "converged": ss.converged,
                        "max_periods": args.max_periods,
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
            "command_line": command_line(args.argv),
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
        out.write_json("compare.json", record)
        both = {"tau": tau}
        for key in hb:
            if key != "tau":
                both[f"{key}_ihbm"] = hb[key]
                both[f"{key}_newmark"] = nm[key]
        out.write_csv("compare.csv", both)
        out.write_text("config.toml", problem.to_toml())
        out.write_netcdf("compare.nc", comparison_dataset(
            problem, both, record))
        common.write_figure(out, figures, "compare.png", comparison_figure, problem, hb, nm,
                            title=title, circles=circles)
        if not ss.converged:
            raise NumericalError(
                f"Newmark did not settle within {args.max_periods} periods at {where}: last "
                f"Poincare distance {ss.distance[-1]:.2e} > tol {args.tol:g} (not periodic "
                f"here, or raise --max-periods); the comparison was written with that state")
        out.complete(max_relative_difference=overall, hb_wall_time_s=t_hb,
                     newmark_wall_time_s=t_nm)

    mesh = problem.omega_mesh(omega)
    print(f"compare: omega = {omega:.6g}, W = {W:.6g}"
          + (f", we/w0 = {mesh:.6g}" if mesh is not None else ""))
    print(f"  IHBM: {basis.n_harmonics} harmonics, {sol.iterations} iterations, residual "
          f"{sol.residual:.1e}, {t_hb * 1e3:.3g} ms")
    print(f"  Newmark from rest: {nsp} steps/period, settled to {args.tol:g} in {ss.periods} "
          f"periods, {t_nm * 1e3:.3g} ms (compile excluded)")
    print("  max |Newmark - IHBM| / peak-to-peak: "
          + ", ".join(f"{k} {v:.2e}" for k, v in dof_diff.items()))
    for item in impact:
        print(f"  element {item['element']}: IHBM {item['ihbm']}, Newmark {item['newmark']}")
    print(f"  wrote {out.path}/{{{', '.join(out.outputs)}}}")
    return 0


def comparison_dataset(problem, both: dict, record: dict):  # noqa: ANN001, ANN201
    """Self-describing netCDF dataset (:func:`geardyn.io.netcdf3.dataset`) of a comparison
    (``compare.nc``): every column of ``compare.csv`` over ``tau``, and ``compare.json``
    (parameters, options, differences, timings, version, command line) plus the figure
    settings as attributes."""
    from geardyn.io import netcdf3
    from geardyn.io.results import units
    from geardyn.io.store import nc_attrs

    u = units(problem)

    def unit(key: str) -> str:
        base = key.rsplit("_", 1)[0]
        if base == "dte_m":
            return "m"
        return u.get(base.rstrip("0123456789"), "dimensionless")

    data = {key: (("tau",), values, {"units": unit(key),
                                     "long_name": key.replace("_ihbm", " (IHBM)")
                                     .replace("_newmark", " (Newmark from rest)")})
            for key, values in both.items() if key != "tau"}
    coords = {"tau": ("tau", both["tau"], {"long_name": "dimensionless time",
                                           "units": u["tau"]})}
    attrs = {"title": "geardyn comparison: IHBM steady state vs Newmark from rest",
             **record, "config_toml": problem.to_toml()}
    return netcdf3.dataset(data, coords, nc_attrs(attrs))


def replot(directory) -> list:
    """Redraw ``compare.png`` from the folder's ``config.toml``, ``compare.csv`` and the
    figure settings in ``compare.json``: nothing re-solved or re-integrated."""
    import json
    from pathlib import Path

    from geardyn.io.results import comparison_figure
    from geardyn.io.store import read_csv, write_figure

    d = Path(directory)
    problem = common.saved_problem(d)
    cols = common.float_columns(read_csv(d / "compare.csv"))
    figure = json.loads((d / "compare.json").read_text(encoding="utf-8"))["figure"]
    hb, nm = {"tau": cols["tau"]}, {"tau": cols["tau"]}
    for key, values in cols.items():
        if key.endswith("_ihbm"):
            hb[key.removesuffix("_ihbm")] = values
        elif key.endswith("_newmark"):
            nm[key.removesuffix("_newmark")] = values
    fig = comparison_figure(problem, hb, nm, title=figure["title"],
                            circles=int(figure["circles"]))
    return [write_figure(d / "compare.png", fig)]
