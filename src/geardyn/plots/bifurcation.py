"""The Poincare bifurcation diagram (``bifurcation.png``, seed Figs. 5a-7a): Poincare ``q``
against the parameter, coloured by motion class, with an optional harmonic-balance overlay.
Drawn from plain data (what ``poincare.csv`` and ``motion.csv`` hold)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from geardyn.analysis.classify import MOTIONS
from geardyn.plots import import_matplotlib

#: the colour of each motion class
MOTION_COLORS = {"periodic": "tab:blue", "quasi-periodic": "tab:green", "chaotic": "tab:red"}


def draw_bifurcation(param: Sequence[float], q: Sequence[float], motions: Sequence[str], *,
                     x_label: str, q_label: str | None = None, dte_scale: float | None = None,
                     title: str | None = None,
                     hb: Mapping[str, Sequence[float]] | None = None) -> Any:
    """The bifurcation figure from plain data (what ``poincare.csv`` and
    ``motion.csv`` hold): ``param``, ``q`` per Poincare point and ``motions`` per
    (value, run), each with ``len(q) / len(motions)`` consecutive points."""
    import_matplotlib()
    from matplotlib.figure import Figure

    fig = Figure(figsize=(8.0, 5.0), layout="constrained")
    ax = fig.subplots()
    param, q = np.asarray(param, dtype=float), np.asarray(q, dtype=float)
    P = q.size // max(1, len(motions))
    per_point = np.array(list(motions), dtype=object)
    motion_of = np.repeat(per_point, P)
    for motion in MOTIONS:
        sel = motion_of == motion
        n = int(np.sum(per_point == motion))
        if np.any(sel):
            ax.scatter(param[sel], q[sel], s=1.5, lw=0, c=MOTION_COLORS[motion],
                       label=f"{motion} ({n})", rasterized=True)
    if hb is not None and len(hb["param"]):
        hx, hq = np.asarray(hb["param"], float), np.asarray(hb["q"], float)
        st = np.asarray(hb["stable"], float) > 0.5
        for flag, style, label in ((True, "-", "HB period-1, stable"),
                                   (False, "--", "HB period-1, unstable")):
            y = np.where(st == flag, hq, np.nan)  # gaps where the other class holds
            if np.any(np.isfinite(y)):
                ax.plot(hx, y, style, color="black", lw=1.0, label=label)
    ax.set_xlabel(x_label)
    ax.set_ylabel(q_label or "q at tau = k T (Poincare section) [dimensionless]")
    ax.grid(True, alpha=0.3)
    if ax.collections or ax.lines:
        ax.legend(loc="best", fontsize="small", markerscale=5)
    if dte_scale is not None:
        sec = ax.secondary_yaxis("right", functions=(lambda q: q * dte_scale,
                                                     lambda d: d / dte_scale))
        sec.set_ylabel("dte = bc q [m]")
    if title:
        ax.set_title(title, fontsize="medium")
    return fig
