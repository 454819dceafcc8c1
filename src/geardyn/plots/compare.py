"""Seed Fig. 3 (``compare.png`` of ``geardyn compare``): harmonic balance over time integration."""

from __future__ import annotations

from typing import Any

import numpy as np

from geardyn.io.config import Problem
from geardyn.plots import import_matplotlib
from geardyn.plots.titles import wrap_title


def comparison_figure(problem: Problem, hb: dict[str, np.ndarray], tm: dict[str, np.ndarray],
                      *, title: str, circles: int = 96) -> Any:
    """Seed Fig. 3: the HB waveform (circles) over the time integration (line), one panel per
    DOF, and a last panel with their difference relative to the peak-to-peak.

    ``hb`` and ``tm`` are tables on the same ``tau`` grid (:func:`state_columns`); about
    ``circles`` HB samples are marked.
    """

    import_matplotlib()
    from matplotlib.figure import Figure

    n = problem.system.n_dof
    fig = Figure(figsize=(8.0, 2.3 * (n + 1) + 0.6), layout="constrained")
    axes = fig.subplots(n + 1, 1, sharex=True)
    tau = tm["tau"]
    step = max(1, tau.size // circles)
    gear = problem.gear is not None
    for i, ax in enumerate(axes[:n]):
        name = f"x{i + 1}"
        ax.plot(tau, tm[name], "-", color="tab:blue", lw=1.2, label="Newmark (from rest)")
        ax.plot(hb["tau"][::step], hb[name][::step], "o", mfc="none", color="tab:red", ms=5,
                label="IHBM")
        ax.set_ylabel(f"{name} = rb{i + 1} th{i + 1} / bc [-]" if gear
                      else f"{name} [dimensionless]")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize="small")
    ax = axes[n]
    for i in range(n):
        name = f"x{i + 1}"
        ptp = float(np.ptp(hb[name])) or 1.0
        ax.plot(tau, (tm[name] - hb[name]) / ptp, lw=1.0, label=name)
    ax.set_ylabel("(Newmark - IHBM) / peak-to-peak [-]")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper right", fontsize="small")
    ax.set_xlabel("tau = w0 t [dimensionless], one steady-state period from tau = k T" if gear
                  else "tau [dimensionless], one steady-state period from tau = k T")
    fig.suptitle(wrap_title(title), fontsize="medium")
    return fig


def replot(directory) -> list:
    """Redraw ``compare.png`` from the folder's ``config.toml``, ``compare.csv`` and the
    figure settings in ``compare.json``: nothing re-solved or re-integrated."""
    import json
    from pathlib import Path

    from geardyn.io.config import saved_problem
    from geardyn.io.store import float_columns, read_csv, write_figure

    d = Path(directory)
    problem = saved_problem(d)
    cols = float_columns(read_csv(d / "compare.csv"))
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
