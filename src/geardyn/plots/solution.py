"""The waveform of one periodic steady state (``waveform.png`` of ``geardyn solve``): the DOFs
(top) and the element coordinates with the gap boundaries (bottom)."""

from __future__ import annotations

from typing import Any

import numpy as np

from geardyn.io.config import Problem
from geardyn.io.results import element_names
from geardyn.plots import import_matplotlib
from geardyn.plots.titles import wrap_title


def waveform_figure(problem: Problem, sol: Any, omega: float,
                    columns: dict[str, np.ndarray]) -> Any:
    """Figure of the waveform: the DOFs (top) and the element coordinate(s) (bottom)."""

    import_matplotlib()
    from matplotlib.figure import Figure  # no pyplot: no global state, no GUI backend

    fig = Figure(figsize=(8.0, 6.0), layout="constrained")
    ax_x, ax_q = fig.subplots(2, 1, sharex=True)
    tau = columns["tau"]
    for i in range(problem.system.n_dof):
        ax_x.plot(tau, columns[f"x{i + 1}"], label=f"x{i + 1}", lw=1.0)
    ax_x.set_ylabel("x_i = rb_i theta_i / bc [-]" if problem.is_gear_pair
                    else "x_i [dimensionless]")
    ax_x.legend(loc="best", fontsize="small")
    ax_x.grid(True, alpha=0.3)
    elements = problem.system.backlash
    if "dte_m" in columns:
        b_m = problem.gear.dte_scale * elements[0].half_gap  # type: ignore[union-attr]
        ax_q.plot(tau, columns["dte_m"], lw=1.0, label="dte")
        # the gap is on u = q - E; plotting E +- b shows where contact is made
        e_m = problem.gear.dte_scale * (columns["q"] - columns["u"])  # type: ignore[union-attr]
        ax_q.plot(tau, e_m + b_m, "k--", lw=0.7, label="E +- b")
        ax_q.plot(tau, e_m - b_m, "k--", lw=0.7)
        ax_q.set_ylabel("dte = bc q [m]")
    else:
        for e, name in enumerate(element_names(problem)):
            line = ax_q.plot(tau, columns[name], lw=1.0, label=name)[0]
            off = columns[name] - columns["u" + name[1:]]
            b = elements[e].half_gap
            ax_q.plot(tau, off + b, "--", lw=0.7, color=line.get_color())
            ax_q.plot(tau, off - b, "--", lw=0.7, color=line.get_color())
        ax_q.set_ylabel("q_e = w_e . x [dimensionless]")
    if ax_q.lines:
        ax_q.legend(loc="best", fontsize="small")
    ax_q.grid(True, alpha=0.3)
    ax_q.set_xlabel("tau = w0 t [dimensionless]" if problem.is_gear_pair
                    else "tau [dimensionless]")
    fig.suptitle(wrap_title(figure_title(problem, sol, omega)), fontsize="medium")
    return fig


def figure_title(problem: Problem, sol: Any, omega: float) -> str:
    """Two-line title naming the frequencies, the key parameters and the solver."""
    status = "converged" if sol.converged else "NOT converged"
    if sol.method == "shooting":  # the exact orbit: no harmonic truncation
        solver = f"shooting on the exact Poincare map, {status}, residual {sol.residual:.2e}"
    else:
        solver = (f"N = {sol.basis.n_harmonics} harmonics ({sol.method}), {status}, "
                  f"residual {sol.residual:.2e}")
    if problem.gear is not None:
        p = problem.gear.pair
        name = f"preset {problem.preset}" if problem.preset else "gear pair"
        return (f"{name}: omega = w1/w0 = {omega:.6g}, W = {sol.omega:.6g}, "
                f"we/w0 = {problem.omega_mesh(omega):.6g}\n"
                f"c0 = {p.c0:g}, e0 = {p.e0:g}, f0 = {p.f0:g}, b/bc = {p.b / p.bc:g}, "
                f"bc = {p.bc:g} m; {solver}")
    s = problem.system
    return (f"system: {s.n_dof} DOF, {s.n_elements} element(s), W = {sol.omega:.6g}\n"
            f"half gaps {[e.half_gap for e in s.backlash]}; {solver}")


def replot(directory) -> list:
    """Redraw ``waveform.png`` from the folder's ``config.toml``, ``solution.json`` (the
    coefficients) and ``waveform.csv``: the same figure as the run drew, nothing re-solved."""
    import csv
    import dataclasses
    import json
    from pathlib import Path

    import numpy as np

    from geardyn.harmonic.basis import HarmonicBasis
    from geardyn.harmonic.solution import PeriodicSolution
    from geardyn.io.config import resolve
    from geardyn.io.store import write_figure

    d = Path(directory)
    record = json.loads((d / "solution.json").read_text())
    problem = dataclasses.replace(resolve(config=str(d / "config.toml")),
                                  preset=record.get("parameters", {}).get("preset"))
    coefficients = np.array([record["coefficients"][name] for name in problem.system.labels])
    sol = PeriodicSolution(problem.system, float(record["omega_base"]),
                           HarmonicBasis(int(record["n_harmonics"]), int(record["subharmonic"])),
                           coefficients, bool(record["converged"]), int(record["iterations"]),
                           float(record["residual"]), str(record["method"]))
    with open(d / "waveform.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    columns = {k: np.array([float(r[k]) for r in rows]) for k in rows[0]}
    fig = waveform_figure(problem, sol, float(record["omega"]), columns)
    return [write_figure(d / "waveform.png", fig)]
