"""The time-response figure (``timeseries.png`` of ``geardyn simulate``)."""

from __future__ import annotations

from typing import Any

import numpy as np

from geardyn.io.config import Problem
from geardyn.io.results import element_names
from geardyn.plots import import_matplotlib
from geardyn.plots.titles import wrap_title


def _thin(n: int, limit: int) -> slice:
    return slice(None, None, max(1, -(-n // limit)))


def timeseries_figure(problem: Problem, columns: dict[str, np.ndarray],
                      poincare: dict[str, np.ndarray], *, title: str,
                      max_points: int = 200_000) -> Any:
    """Figure of a time response: the DOFs, the element coordinate(s) with the gap
    boundaries ``E +- b``, and the Poincare section ``(q, dq/dtau)`` at ``tau = k T``.

    Lines are thinned to at most ``max_points`` points (plain striding; the CSV has all).
    """

    import_matplotlib()
    from matplotlib.figure import Figure

    fig = Figure(figsize=(8.0, 8.5), layout="constrained")
    ax_x, ax_q, ax_p = fig.subplots(3, 1, height_ratios=(1.0, 1.0, 1.1))
    tau = columns["tau"]
    sl = _thin(tau.size, max_points)
    gear = problem.gear is not None and "dte_m" in columns
    for i in range(problem.system.n_dof):
        ax_x.plot(tau[sl], columns[f"x{i + 1}"][sl], lw=0.8, label=f"x{i + 1}")
    ax_x.set_ylabel("x_i = rb_i theta_i / bc [-]" if gear else "x_i [dimensionless]")
    ax_x.set_xlabel("tau = w0 t [dimensionless]" if gear else "tau [dimensionless]")
    ax_x.grid(True, alpha=0.3)
    elements = problem.system.backlash
    names = element_names(problem)
    if gear:
        scale = problem.gear.dte_scale  # type: ignore[union-attr]
        b_m = scale * elements[0].half_gap
        ax_q.plot(tau[sl], columns["dte_m"][sl], lw=0.8, label="dte")
        e_m = scale * (columns["q"] - columns["u"])
        ax_q.plot(tau[sl], (e_m + b_m)[sl], "k--", lw=0.6, label="E +- b (contact beyond)")
        ax_q.plot(tau[sl], (e_m - b_m)[sl], "k--", lw=0.6)
        ax_q.set_ylabel("dte = bc q [m]")
    else:
        for e, name in enumerate(names):
            line = ax_q.plot(tau[sl], columns[name][sl], lw=0.8, label=name)[0]
            off = (columns[name] - columns["u" + name[1:]])[sl]
            b = elements[e].half_gap
            ax_q.plot(tau[sl], off + b, "--", lw=0.6, color=line.get_color())
            ax_q.plot(tau[sl], off - b, "--", lw=0.6, color=line.get_color())
        ax_q.set_ylabel("q_e = w_e . x [dimensionless]")
    ax_q.set_xlabel(ax_x.get_xlabel())
    ax_q.grid(True, alpha=0.3)
    for ax in (ax_x, ax_q):
        if ax.lines:
            ax.legend(loc="upper right", fontsize="small")
    # Poincare section of each element: q and dq/dtau = w . v at tau = k T
    v = np.stack([poincare[f"v{i + 1}"] for i in range(problem.system.n_dof)])
    for e, name in enumerate(names):
        dq = elements[e].coordinate @ v
        k = poincare["tau"].size
        ax_p.scatter(poincare[name], dq, s=6 if k > 50 else 14, c=np.arange(k), cmap="viridis",
                     label=f"{name} (colour: period)")
    ax_p.set_xlabel("q = x1 - x2 at tau = k T [dimensionless]" if gear
                    else "q_e at tau = k T [dimensionless]")
    ax_p.set_ylabel("dq/dtau at tau = k T [dimensionless]")
    ax_p.set_title("Poincare section (one point per base period)", fontsize="small")
    ax_p.grid(True, alpha=0.3)
    if names:
        ax_p.legend(loc="best", fontsize="small")
    fig.suptitle(wrap_title(title), fontsize="medium")
    return fig


def replot(directory) -> list:
    """Redraw ``timeseries.png`` from the folder's ``config.toml``, ``timeseries.csv``,
    ``poincare.csv`` and the title saved in ``timeseries.nc``: nothing re-integrated."""
    from pathlib import Path

    from geardyn.io.config import saved_problem
    from geardyn.io.store import float_columns, read_csv, saved_attr, write_figure

    d = Path(directory)
    problem = saved_problem(d)
    columns = float_columns(read_csv(d / "timeseries.csv"))
    raw = read_csv(d / "poincare.csv")
    poincare = float_columns(raw, [k for k in raw if k != "period"])
    poincare = {"period": np.array([int(c) for c in raw["period"]], dtype=np.int64), **poincare}
    title = saved_attr(d / "timeseries.nc", "figure")["title"]
    fig = timeseries_figure(problem, columns, poincare, title=title)
    return [write_figure(d / "timeseries.png", fig)]
