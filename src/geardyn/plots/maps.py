"""The two-parameter map (``map.png``): the regime chart's classes as colours, one panel per
chain (motion on top, impact regime below), the boundary curves on top and the
codimension-2 points marked. Drawn from the ``map.csv`` and ``curves.csv`` columns and the
``points.json`` points alone, so ``geardyn plot`` redraws the same PNG."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from geardyn.plots import REGIME_STYLE, _figure
from geardyn.plots.titles import wrap_title

#: colour of each motion class of the chart
CLASS_COLORS = {
    "period-1": "#f0f0f0", "period-2": "#bcbddc", "period-3": "#fdd49e",
    "period-4": "#807dba", "period-5+": "#3f007d", "quasi-periodic": "#74c476",
    "chaotic": "#e7298a", "unbounded": "#000000",
}
#: line style of each boundary kind
CURVE_STYLE = {
    "fold": dict(color="black", ls="-", lw=1.6, label="fold"),
    "period_doubling": dict(color="#c51b7d", ls="--", lw=1.5, label="period doubling"),
    "neimark_sacker": dict(color="#00a6a6", ls="-.", lw=1.5, label="Neimark-Sacker"),
    "grazing": dict(color="#ff7f00", ls=":", lw=1.8, label="grazing"),
}
#: marker of each codimension-2 kind (others: a small cross)
POINT_MARKERS = {"cusp": ("*", 13, "cusp"), "isola": ("o", 8, "isola birth/death"),
                 "isola_merge": ("D", 7, "isola joins a branch"),
                 "fold_grazing": ("X", 7, "fold-grazing"),
                 "flip_grazing": ("P", 7, "flip-grazing"),
                 "ns_grazing": ("h", 7, "Neimark-Sacker-grazing"),
                 "double_grazing": ("H", 7, "double grazing"),
                 "fold_flip": ("s", 6, "fold-flip"),
                 "fold_neimark_sacker": ("p", 7, "fold-Neimark-Sacker"),
                 "flip_neimark_sacker": ("d", 7, "flip-Neimark-Sacker"),
                 "resonance_1_1": ("^", 7, "1:1 resonance"),
                 "resonance_1_2": ("v", 7, "1:2 resonance"),
                 "resonance_1_3": ("<", 7, "1:3 resonance"),
                 "resonance_1_4": (">", 7, "1:4 resonance")}


def class_of(motion: str, period: Any) -> str:
    """The colour class of a cell: ``period-1`` ... ``period-5+``, ``quasi-periodic``,
    ``chaotic``, ``unbounded``."""
    if motion != "periodic":
        return motion
    n = int(float(period)) if period not in (None, "") else 0
    return f"period-{n}" if 1 <= n <= 4 else "period-5+"


def draw_map(cells: Mapping[str, Sequence] | None, curves: Mapping[str, Sequence],
             points: Sequence[Mapping[str, Any]], *, param: str, x_label: str, y_label: str,
             title: str = "", chains: Sequence[str] = ("static", "up", "down"),
             omega_range: Sequence[float] | None = None,
             param_range: Sequence[float] | None = None) -> Any:
    """The map figure from plain data: ``cells`` the ``map.csv`` columns (``omega``,
    ``param``, ``chain``, ``motion``, ``period``, ``impact``; ``None`` without a grid),
    ``curves`` the ``curves.csv`` columns (``curve``, ``kind``, ``omega``, ``param``) and
    ``points`` the codimension-2 points (``kind``, ``omega``, ``param``, ``located``)."""
    import numpy as np
    from matplotlib.colors import BoundaryNorm, ListedColormap
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    grid = cells is not None and len(cells.get("omega", ())) > 0
    chains = [c for c in chains if not grid or c in set(cells["chain"])]
    ncol = len(chains) if grid else 1
    fig = _figure((4.2 * ncol + 1.6, 7.6 if grid else 5.0))
    axes = np.atleast_2d(fig.subplots(2 if grid else 1, ncol, squeeze=False,
                                      sharex=True, sharey=True))
    classes = list(CLASS_COLORS)
    regimes = list(REGIME_STYLE)
    seen_classes: set[str] = set()
    seen_regimes: set[str] = set()
    if grid:
        om = np.asarray(cells["omega"], dtype=float)
        pv = np.asarray(cells["param"], dtype=float)
        ox, py = np.unique(om), np.unique(pv)
        ix, jy = np.searchsorted(ox, om), np.searchsorted(py, pv)
        cls = [class_of(m, p) for m, p in zip(cells["motion"], cells["period"], strict=True)]
        chain_of = np.asarray(cells["chain"])
        ex, ey = _edges(ox), _edges(py)
        cmap_c = ListedColormap([CLASS_COLORS[c] for c in classes])
        cmap_r = ListedColormap([REGIME_STYLE[r][0] for r in regimes] + ["white"])
        for k, chain in enumerate(chains):
            sel = chain_of == chain
            zc = np.full((py.size, ox.size), np.nan)
            zr = np.full((py.size, ox.size), np.nan)
            for n in np.nonzero(sel)[0]:
                zc[jy[n], ix[n]] = classes.index(cls[n])
                seen_classes.add(cls[n])
                imp = cells["impact"][n]
                zr[jy[n], ix[n]] = regimes.index(imp) if imp in regimes else len(regimes)
                if imp in regimes:
                    seen_regimes.add(imp)
            axes[0, k].pcolormesh(ex, ey, zc, cmap=cmap_c, shading="flat", rasterized=True,
                                  norm=BoundaryNorm(np.arange(len(classes) + 1) - 0.5,
                                                    len(classes)))
            axes[1, k].pcolormesh(ex, ey, zr, cmap=cmap_r, shading="flat", rasterized=True,
                                  norm=BoundaryNorm(np.arange(len(regimes) + 2) - 0.5,
                                                    len(regimes) + 1))
            axes[0, k].set_title(f"{chain} chain: motion", fontsize=9)
            axes[1, k].set_title(f"{chain} chain: impact regime", fontsize=9)
    kinds_seen = _draw_curves(axes, curves)
    marks_seen = _draw_points(axes, points)
    for ax in axes[-1]:
        ax.set_xlabel(x_label)
    for ax in axes[:, 0]:
        ax.set_ylabel(y_label)
    if omega_range is not None:
        axes[0, 0].set_xlim(*omega_range)
    if param_range is not None:
        axes[0, 0].set_ylim(*param_range)
    motion = [Patch(color=CLASS_COLORS[c], label=c) for c in classes if c in seen_classes]
    impact = [Patch(color=REGIME_STYLE[r][0], label=REGIME_STYLE[r][1]) for r in regimes
              if r in seen_regimes]
    lines = [Line2D([], [], **{**CURVE_STYLE[k], "label": CURVE_STYLE[k]["label"]})
             for k in CURVE_STYLE if k in kinds_seen]
    lines += [Line2D([], [], ls="", marker=POINT_MARKERS.get(k, ("x", 6, k))[0], color="black",
                     markerfacecolor="gold",
                     label=POINT_MARKERS.get(k, ("x", 6, k.replace("_", " ")))[2])
              for k in marks_seen]
    # one legend per row (the two rows' colours mean different things), the boundaries below
    for row, handles in ((0, motion), (1, impact)):
        if grid and handles:
            axes[row, -1].legend(handles=handles, loc="upper left", bbox_to_anchor=(1.02, 1.0),
                                 fontsize="small", title=("motion" if row == 0 else "impacts"),
                                 title_fontsize="small")
    if lines:
        fig.legend(handles=lines, loc="outside lower center", ncol=min(6, len(lines)),
                   fontsize="small")
    if title:
        fig.suptitle(wrap_title(title), fontsize=10)
    return fig


def _edges(centres: Any) -> Any:
    """Cell edges around sorted centres (half-way between neighbours)."""
    import numpy as np

    c = np.asarray(centres, dtype=float)
    if c.size == 1:
        d = 0.5 * max(abs(c[0]) * 1e-3, 1e-9)
        return np.array([c[0] - d, c[0] + d])
    mid = 0.5 * (c[1:] + c[:-1])
    return np.concatenate([[c[0] - (mid[0] - c[0])], mid, [c[-1] + (c[-1] - mid[-1])]])


def _draw_curves(axes: Any, curves: Mapping[str, Sequence]) -> set[str]:
    import numpy as np

    seen: set[str] = set()
    ids = list(curves.get("curve", ()))
    if not ids:
        return seen
    om = np.asarray(curves["omega"], dtype=float)
    pv = np.asarray(curves["param"], dtype=float)
    kind = np.asarray(curves["kind"])
    cid = np.asarray(ids)
    for c in dict.fromkeys(ids):
        sel = cid == c
        style = CURVE_STYLE.get(str(kind[sel][0]), CURVE_STYLE["fold"])
        seen.add(str(kind[sel][0]))
        for ax in axes.ravel():
            ax.plot(om[sel], pv[sel], color=style["color"], ls=style["ls"], lw=style["lw"])
    return seen


def _draw_points(axes: Any, points: Sequence[Mapping[str, Any]]) -> list[str]:
    seen: list[str] = []
    for pt in points:
        k = str(pt["kind"])
        marker, size, _ = POINT_MARKERS.get(k, ("x", 6, k))
        face = "gold" if pt.get("located", True) else "white"
        for ax in axes.ravel():
            ax.plot([pt["omega"]], [pt["param"]], ls="", marker=marker, ms=size,
                    markerfacecolor=face, markeredgecolor="black", color="black", zorder=5)
        if k not in seen:
            seen.append(k)
    return seen


__all__ = ["CLASS_COLORS", "CURVE_STYLE", "class_of", "draw_map"]
