"""Result records of a periodic solution: JSON summary, waveform table, dataset and figure.

These turn a :class:`~geardyn.harmonic.solution.PeriodicSolution` of a
:class:`~geardyn.io.config.Problem` into the files of ``geardyn solve`` (and are meant to be
reused by later subcommands): :func:`solution_record` (``solution.json``),
:func:`waveform_columns` (``waveform.csv``) and :func:`solution_dataset` (``solution.nc``);
the figures are drawn in :mod:`geardyn.plots`.

Conventions: ``tau = w0 t``; columns ``x1..xn`` are the DOFs, ``q`` (gear pair) or
``q1..qm`` (generic system) the element coordinates ``q = w . x``, ``u`` the dead-zone
argument ``q - E(tau)``, ``v1..vn`` the velocities ``dx/dtau``; for a gear pair
``dte_m = bc q`` is the dynamic transmission error in metres.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from geardyn.io.config import Problem

UNITS_GEAR = {
    "tau": "dimensionless (tau = w0 t)",
    "x": "dimensionless (x_i = rb_i theta_i / bc)",
    "v": "dimensionless (dx/dtau)",
    "q": "dimensionless (q = x1 - x2)",
    "u": "dimensionless (u = q - E(tau))",
    "dte_m": "m (dte = bc q)",
    "omega": "dimensionless (w1/w0)",
    "omega_base": "dimensionless (W, base frequency in units of w0)",
    "omega_mesh": "dimensionless (we/w0 = z1 omega)",
}
UNITS_SYSTEM = {
    "tau": "dimensionless",
    "x": "dimensionless",
    "v": "dimensionless (dx/dtau)",
    "q": "dimensionless (q_e = w_e . x)",
    "u": "dimensionless (u_e = q_e - E_e(tau))",
    "omega": "dimensionless (W)",
    "omega_base": "dimensionless (W)",
}


def units(problem: Problem) -> dict[str, str]:
    return dict(UNITS_GEAR if problem.is_gear_pair else UNITS_SYSTEM)


def element_names(problem: Problem) -> list[str]:
    """``q`` for the gear pair's mesh; ``q1..qm`` for the elements of a generic system."""
    m = problem.system.n_elements
    return ["q"] if problem.is_gear_pair and m == 1 else [f"q{e + 1}" for e in range(m)]


def sample_times(sol: Any, n_samples: int) -> np.ndarray:
    """``n_samples`` uniform instants over one solution period (end point excluded)."""
    return np.arange(n_samples) * (sol.period / n_samples)


def waveform_columns(problem: Problem, sol: Any, n_samples: int) -> dict[str, np.ndarray]:
    """The waveform table over one period, in the column order of ``waveform.csv``.

    Gear pair: ``tau, x1, x2, q, dte_m, u, v1, v2``; generic system:
    ``tau, x1..xn, q1..qm, u1..um, v1..vn``. Evaluated exactly from the Fourier
    coefficients at every sample (no FFT, so any ``n_samples`` works).
    """
    tau = sample_times(sol, n_samples)
    x = np.atleast_2d(sol.displacement(tau))
    v = np.atleast_2d(sol.velocity(tau))
    n = problem.system.n_dof
    q_names = element_names(problem)
    cols: dict[str, np.ndarray] = {"tau": tau}
    for i in range(n):
        cols[f"x{i + 1}"] = x[i]
    qs = {name: sol.q(tau, e) for e, name in enumerate(q_names)}
    us = {"u" + name[1:]: sol.u(tau, e) for e, name in enumerate(q_names)}
    cols.update(qs)
    if problem.gear is not None and q_names == ["q"]:
        cols["dte_m"] = problem.gear.dte_scale * qs["q"]
    cols.update(us)
    for i in range(n):
        cols[f"v{i + 1}"] = v[i]
    return cols


def solution_record(problem: Problem, sol: Any, omega: float, **extra: Any) -> dict[str, Any]:
    """The JSON summary of a periodic solution (``solution.json``).

    Frequencies (``omega`` as given, base ``W``, mesh), the solution (harmonic numbers,
    coefficients per DOF, convergence), impact regime and amplitude per element, every
    parameter and solver setting used, and ``extra`` (e.g. the command line).
    """
    from geardyn import __version__

    base = sol.as_dict()
    impacts = []
    for e, (name, info) in enumerate(zip(element_names(problem), base.pop("impact"),
                                         strict=True)):
        lo, hi = sol.extremes(e, "q")
        item = {"element": e + 1, "name": name, **info, "q_min": lo, "q_max": hi,
                "q_amplitude": 0.5 * (hi - lo)}
        if problem.gear is not None:
            item["dte_amplitude_m"] = problem.gear.dte_scale * item["q_amplitude"]
        impacts.append(item)
    record: dict[str, Any] = {
        "geardyn_version": __version__,
        "model": problem.model,
        "omega": float(omega),
        "omega_base": float(sol.omega),
        "omega_mesh": problem.omega_mesh(omega),
        "mesh_harmonic": problem.gear.mesh_harmonic if problem.gear is not None else None,
        "omega_meaning": problem.omega_meaning(),
        **base,
        "elements": impacts,
        "parameters": problem.parameters(),
        "solver": problem.solver_settings(),
        "units": units(problem),
    }
    if problem.gear is not None:
        record["dimensionless"] = problem.gear.pair.dimensionless()
    record.update(extra)
    return record


def solution_dataset(problem: Problem, sol: Any, omega: float, columns: dict[str, np.ndarray],
                     *, record: dict[str, Any] | None = None,
                     attrs: dict[str, Any] | None = None) -> Any:
    """Self-describing netCDF dataset of the solution (``solution.nc``; see
    :func:`geardyn.io.netcdf3.dataset`).

    Variables: ``coefficients(dof, coefficient)`` with ``harmonic_number`` and
    ``component`` (mean/cos/sin) per coefficient, the waveform ``x, v (dof, tau)``,
    ``q, u (element, tau)``, ``dte_m(tau)`` for a gear pair and ``residual_history``.
    Attributes carry every parameter and option (JSON strings), the frequencies, the
    convergence data, the geardyn version and whatever ``attrs`` adds (the command line).
    ``record`` is :func:`solution_record`'s result if already at hand (saves recomputing it).
    """
    from geardyn.io import netcdf3
    from geardyn.io.store import nc_attrs

    u = units(problem)
    n = problem.system.n_dof
    dofs = [f"x{i + 1}" for i in range(n)]
    q_names = element_names(problem)
    orders = np.asarray(sol.harmonic_numbers)
    component = np.array(["mean"] + ["cos", "sin"] * int(sol.basis.n_harmonics))
    tau = columns["tau"]
    data_vars: dict[str, Any] = {
        "coefficients": (("dof", "coefficient"), np.asarray(sol.coefficients),
                         {"long_name": "real Fourier coefficients [a0, a1, b1, ...] of x in the "
                          "phase W tau / subharmonic", "units": u["x"]}),
        "x": (("dof", "tau"), np.stack([columns[d] for d in dofs]),
              {"long_name": "displacement", "units": u["x"]}),
        "v": (("dof", "tau"), np.stack([columns[f"v{i + 1}"] for i in range(n)]),
              {"long_name": "velocity dx/dtau", "units": u["v"]}),
        "residual_history": (("iteration",), np.asarray(sol.history, dtype=float),
                             {"long_name": "relative residual max-norm per Newton iteration"}),
    }
    if q_names:
        data_vars["q"] = (("element", "tau"), np.stack([columns[k] for k in q_names]),
                          {"long_name": "element coordinate q = w . x", "units": u["q"]})
        data_vars["u"] = (("element", "tau"), np.stack([columns["u" + k[1:]] for k in q_names]),
                          {"long_name": "dead-zone argument u = q - E", "units": u["u"]})
    if "dte_m" in columns:
        data_vars["dte_m"] = (("tau",), columns["dte_m"],
                              {"long_name": "dynamic transmission error bc q", "units": "m"})
    coords = {
        "tau": ("tau", tau, {"long_name": "dimensionless time", "units": u["tau"]}),
        "dof": ("dof", np.array(dofs)),
        "coefficient": ("coefficient", np.arange(orders.size)),
        "harmonic_number": ("coefficient", orders,
                            {"long_name": "harmonic of the basis frequency W/subharmonic"}),
        "component": ("coefficient", component),
        "element": ("element", np.arange(1, len(q_names) + 1)),
        "iteration": ("iteration", np.arange(len(sol.history))),
    }
    record = record if record is not None else solution_record(problem, sol, omega)
    meta = {
        "title": "geardyn periodic solution (harmonic balance)",
        "geardyn_version": record["geardyn_version"],
        "model": problem.model,
        "omega": float(omega),
        "omega_base": float(sol.omega),
        "omega_mesh": record["omega_mesh"],
        "omega_meaning": record["omega_meaning"],
        "converged": bool(sol.converged),
        "iterations": int(sol.iterations),
        "residual": float(sol.residual),
        "method": sol.method,
        "n_harmonics": int(sol.basis.n_harmonics),
        "subharmonic": int(sol.basis.subharmonic),
        "parameters": record["parameters"],
        "solver": record["solver"],
        "elements": record["elements"],
        "units": u,
        "config_toml": problem.to_toml(),
        **(attrs or {}),
    }
    if problem.gear is not None:
        meta["dimensionless"] = record["dimensionless"]
    return netcdf3.dataset(data_vars, coords, nc_attrs(meta))


# -- time responses (geardyn simulate, geardyn compare) ----------------------------------------


def state_columns(problem: Problem, tau: np.ndarray, x: np.ndarray, v: np.ndarray,
                  q: np.ndarray, u: np.ndarray) -> dict[str, np.ndarray]:
    """A table of states at the instants ``tau``, in the column order of ``waveform.csv``.

    ``x``, ``v`` are ``(n_dof, nt)``, ``q``, ``u`` are ``(n_el, nt)``. Gear pair:
    ``tau, x1, x2, q, dte_m, u, v1, v2``; generic system: ``tau, x1..xn, q1..qm, u1..um,
    v1..vn`` (the same columns as :func:`waveform_columns`).
    """
    x, v = np.atleast_2d(x), np.atleast_2d(v)
    n = problem.system.n_dof
    q_names = element_names(problem)
    cols: dict[str, np.ndarray] = {"tau": np.asarray(tau, dtype=float)}
    for i in range(n):
        cols[f"x{i + 1}"] = x[i]
    for e, name in enumerate(q_names):
        cols[name] = q[e]
    if problem.gear is not None and q_names == ["q"]:
        cols["dte_m"] = problem.gear.dte_scale * q[0]
    for e, name in enumerate(q_names):
        cols["u" + name[1:]] = u[e]
    for i in range(n):
        cols[f"v{i + 1}"] = v[i]
    return cols


def poincare_columns(problem: Problem, periods: np.ndarray, tau: np.ndarray, x: np.ndarray,
                     v: np.ndarray) -> dict[str, np.ndarray]:
    """The Poincare table: ``period, tau, x1..xn, v1..vn, q`` (gear) or ``q1..qm`` (system).

    Row ``k`` is the state at ``tau = k T`` (``T = 2 pi / W``, phase 0 of every excitation);
    ``q_e = w_e . x`` there.
    """
    x, v = np.atleast_2d(x), np.atleast_2d(v)
    n = problem.system.n_dof
    cols: dict[str, np.ndarray] = {"period": np.asarray(periods, dtype=np.int64),
                                   "tau": np.asarray(tau, dtype=float)}
    for i in range(n):
        cols[f"x{i + 1}"] = x[i]
    for i in range(n):
        cols[f"v{i + 1}"] = v[i]
    for e, name in enumerate(element_names(problem)):
        cols[name] = problem.system.backlash[e].coordinate @ x
    return cols


def timeseries_dataset(problem: Problem, columns: dict[str, np.ndarray],
                       poincare: dict[str, np.ndarray], *,
                       attrs: dict[str, Any] | None = None) -> Any:
    """Self-describing netCDF dataset of a time response (``timeseries.nc``; see
    :func:`geardyn.io.netcdf3.dataset`).

    Variables ``x, v (dof, tau)``, ``q, u (element, tau)``, ``dte_m (tau)`` for a gear pair,
    and the Poincare samples ``poincare_x, poincare_v (dof, period)``, ``poincare_q
    (element, period)`` with coordinate ``poincare_tau (period)``. ``attrs`` (parameters,
    integrator settings, statistics) become netCDF3 attributes (JSON strings for tables).
    """
    from geardyn.io import netcdf3
    from geardyn.io.store import nc_attrs

    u = units(problem)
    n = problem.system.n_dof
    dofs = [f"x{i + 1}" for i in range(n)]
    q_names = element_names(problem)
    nt = columns["tau"].size

    def stack(names: list[str], cols: dict[str, np.ndarray], size: int) -> np.ndarray:
        return np.stack([cols[k] for k in names]) if names else np.zeros((0, size))

    data_vars: dict[str, Any] = {
        "x": (("dof", "tau"), stack(dofs, columns, nt),
              {"long_name": "displacement", "units": u["x"]}),
        "v": (("dof", "tau"), stack([f"v{i + 1}" for i in range(n)], columns, nt),
              {"long_name": "velocity dx/dtau", "units": u["v"]}),
        "q": (("element", "tau"), stack(q_names, columns, nt),
              {"long_name": "element coordinate q = w . x", "units": u["q"]}),
        "u": (("element", "tau"), stack(["u" + k[1:] for k in q_names], columns, nt),
              {"long_name": "dead-zone argument u = q - E", "units": u["u"]}),
        "poincare_x": (("dof", "period"), stack(dofs, poincare, poincare["tau"].size),
                       {"long_name": "displacement at tau = k T", "units": u["x"]}),
        "poincare_v": (("dof", "period"),
                       stack([f"v{i + 1}" for i in range(n)], poincare, poincare["tau"].size),
                       {"long_name": "velocity at tau = k T", "units": u["v"]}),
        "poincare_q": (("element", "period"), stack(q_names, poincare, poincare["tau"].size),
                       {"long_name": "element coordinate at tau = k T", "units": u["q"]}),
    }
    if "dte_m" in columns:
        data_vars["dte_m"] = (("tau",), columns["dte_m"],
                              {"long_name": "dynamic transmission error bc q", "units": "m"})
    coords = {
        "tau": ("tau", columns["tau"], {"long_name": "dimensionless time", "units": u["tau"]}),
        "dof": ("dof", np.array(dofs)),
        "element": ("element", np.arange(1, len(q_names) + 1, dtype=np.int32)),
        "period": ("period", np.asarray(poincare["period"], dtype=np.int32),
                   {"long_name": "base periods since tau = 0 (k in tau = k T)"}),
        "poincare_tau": ("period", poincare["tau"],
                         {"long_name": "tau = k T of the Poincare sample", "units": u["tau"]}),
    }
    from geardyn import __version__

    meta = {
        "title": "geardyn time response",
        "geardyn_version": __version__,
        "model": problem.model,
        "parameters": problem.parameters(),
        "units": u,
        "config_toml": problem.to_toml(),
        **(attrs or {}),
    }
    if problem.gear is not None:
        meta["dimensionless"] = problem.gear.pair.dimensionless()
    return netcdf3.dataset(data_vars, coords, nc_attrs(meta))


def parameter_line(problem: Problem) -> str:
    """The key parameters in one line (gear pair: c0, e0, f0, b/bc, bc, ct; system: gaps)."""
    if problem.gear is not None:
        p = problem.gear.pair
        return (f"c0 = {p.c0:g}, e0 = {p.e0:g}, f0 = {p.f0:g}, b/bc = {p.b / p.bc:g}, "
                f"bc = {p.bc:g} m, ct = {p.ct1:g}/{p.ct2:g} N m s/rad")
    s = problem.system
    return (f"system: {s.n_dof} DOF, {s.n_elements} element(s), half gaps "
            f"{[e.half_gap for e in s.backlash]}")


def frequency_line(problem: Problem, omega: float) -> str:
    """``omega = w1/w0 = ..., W = ..., we/w0 = ...`` (gear pair) or ``W = ...`` (system)."""
    W = problem.base_frequency(omega)
    if problem.gear is not None:
        name = f"preset {problem.preset}" if problem.preset else "gear pair"
        return (f"{name}: omega = w1/w0 = {omega:.6g}, W = {W:.6g}, "
                f"we/w0 = {problem.omega_mesh(omega):.6g}")
    return f"system: W = {W:.6g}"
