"""Basins of attraction (``basins.png``): the attractor of every initial state as a coloured
map, the attractors and the harmonic-balance solutions on top. Drawn from plain data (what
``basins.csv``, ``basins.nc`` and ``attractors.json`` hold)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from geardyn.plots import import_matplotlib


def draw_basins(ids: np.ndarray, x_values: Sequence[float], v_values: Sequence[float], *,
                x_eq: float, dof: int, attractors: Sequence[tuple], hb: Sequence[tuple],
                x_label: str | None = None, v_label: str | None = None,
                title: str | None = None) -> Any:
    """The basins figure from plain data (what ``basins.csv``,
    ``basins.nc`` and ``attractors.json`` hold): the id grid, the grid values, the varied
    DOF's equilibrium ``x_eq``, the attractors ``(id, label, cells, x, v)`` and the HB
    markers ``(x, v, stable)``."""
    import_matplotlib()
    from matplotlib.colors import BoundaryNorm, ListedColormap
    from matplotlib.figure import Figure
    from matplotlib.patches import Patch

    fig = Figure(figsize=(7.5, 6.0), layout="constrained")
    ax = fig.subplots()
    ids = np.asarray(ids)
    n = max(1, len(attractors))
    base = ["tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown",
            "tab:pink", "tab:gray", "tab:olive", "tab:cyan"]
    colors = [base[k % len(base)] for k in range(n)]
    cmap = ListedColormap(colors)
    norm = BoundaryNorm(np.arange(0.5, n + 1.5), n)
    xs, vs = np.array(x_values, dtype=float), np.array(v_values, dtype=float)

    def edges(a: np.ndarray) -> tuple[float, float]:
        h = (a[-1] - a[0]) / (2 * max(1, a.size - 1)) if a.size > 1 else 0.5
        return float(a[0] - h), float(a[-1] + h)

    ax.imshow(ids, origin="lower", cmap=cmap, norm=norm, aspect="auto",
              extent=(*edges(xs), *edges(vs)), interpolation="nearest")
    handles = [Patch(color=colors[aid - 1], label=f"A{aid}: {label} "
                     f"({100 * cells / ids.size:.0f}%)")
               for aid, label, cells, _, _ in attractors]
    for aid, _, _, x, v in attractors:  # the attractors themselves, in the same coordinates
        ax.plot(np.asarray(x, dtype=float), np.asarray(v, dtype=float), "o", ms=3,
                mfc=colors[aid - 1], mec="k", mew=0.4)
    for x, v, stable in hb:
        style = dict(marker="*", ms=11, ls="none", mec="k", mew=0.8)
        ax.plot(np.asarray(x, dtype=float), np.asarray(v, dtype=float),
                mfc="w" if not stable else "k", **style)
    from matplotlib.lines import Line2D

    for stable, face, text in ((True, "k", "HB, stable"), (False, "w", "HB, unstable")):
        if any(bool(m[2]) == stable for m in hb):
            handles.append(Line2D([], [], marker="*", ls="none", mfc=face, mec="k", ms=10,
                                  label=text))
    ax.plot([float(x_eq)], [0.0], "+", color="k", ms=10, mew=1.5)
    handles.append(Line2D([], [], marker="+", ls="none", color="k", ms=10, mew=1.5,
                          label="static equilibrium, at rest"))
    ax.set_xlabel(x_label or f"x{dof + 1}(0) [dimensionless]")
    ax.set_ylabel(v_label or f"x{dof + 1}'(0) [dimensionless]")
    ax.legend(handles=handles, loc="upper right", fontsize="small", framealpha=0.85)
    if title:
        ax.set_title(title, fontsize="medium")
    return fig
