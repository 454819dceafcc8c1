"""Amplitude-frequency figures (``frc.png``): curves coloured by impact regime, stable solid,
unstable dashed, special points marked, period-2 branches in their own colour. Drawn from the
``frc.csv`` columns and ``points.json`` alone, so that ``geardyn plot`` redraws the same PNG."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from geardyn.plots import REGIME_STYLE, SPECIAL_MARKERS, _figure, _title

if TYPE_CHECKING:
    import numpy as np


def frc_figure(
    curves: Sequence[Mapping[str, np.ndarray]],
    *,
    x: str = "omega",
    xlabel: str = "omega (dimensionless)",
    ylabel: str = "amplitude of q = (q_max - q_min)/2 (dimensionless)",
    special: Sequence[Mapping] = (),
    labels: Sequence[str] | None = None,
    title: str | None = None,
):
    """Amplitude-frequency curves: stable solid, unstable dashed, colour = impact regime,
    special points marked. Each curve is a mapping with ``x``, ``amplitude``, ``stable``,
    ``impact`` arrays (and optionally ``branch``)."""
    import numpy as np

    fig = _figure((7.5, 5))
    ax = fig.subplots()
    seen = set()
    peaks: list[tuple[float, float, str]] = []  # each labelled curve's peak: (x, y, label)
    linestyles = ["-", "-", "-", "-"]
    for k, c in enumerate(curves):
        xs = np.asarray(c[x], dtype=float)
        amp = np.asarray(c["amplitude"], dtype=float)
        stable = np.asarray(c["stable"]).astype(bool)
        impact = np.asarray(c["impact"]).astype(str)
        branch = np.asarray(c.get("branch", np.zeros(xs.size)))
        label = labels[k] if labels else None
        # one segment per run of equal (stable, impact, branch)
        start = 0
        for i in range(1, xs.size + 1):
            if i == xs.size or stable[i] != stable[start] or impact[i] != impact[start] \
                    or branch[i] != branch[start]:
                # a run joins the next one (no gap in the curve) unless a new branch starts
                joined = i < xs.size and branch[i] == branch[start]
                seg = slice(start, i + 1 if joined else i)
                color, rlabel = REGIME_STYLE.get(impact[start], ("black", impact[start]))
                key = (impact[start], bool(stable[start]))
                lab = None
                if key not in seen:
                    lab = f"{rlabel}, {'stable' if stable[start] else 'unstable'}"
                    seen.add(key)
                ax.plot(xs[seg], amp[seg], linestyles[k % 4] if stable[start] else "--",
                        color=color, lw=1.8 if stable[start] else 1.2, label=lab)
                start = i
        if label is not None and xs.size:
            j = int(np.nanargmax(amp))
            peaks.append((float(xs[j]), float(amp[j]), label))
    _label_peaks(ax, peaks)
    marked = set()
    for sp in special:
        marker, name = SPECIAL_MARKERS.get(sp["kind"], ("o", sp["kind"]))
        lab = None if sp["kind"] in marked else name
        marked.add(sp["kind"])
        ax.plot([sp[x] if x in sp else sp["omega"]], [sp["amplitude"]], marker, color="k",
                ms=7, mfc="none" if not sp.get("located", True) else "k", label=lab,
                linestyle="none")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="best")
    _title(ax, title)
    return fig



def _label_peaks(ax, peaks: Sequence[tuple[float, float, str]]) -> None:
    """Each curve's label at its peak. Labels whose peaks lie close together (a family's
    curves often peak at nearly one point) are stacked upward, each tied to its peak by a
    thin leader, instead of overprinted; the axes grow to hold the stack."""
    if not peaks:
        return
    (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
    sx, sy = max(x1 - x0, 1e-300), max(y1 - y0, 1e-300)
    step = 0.045  # one label line, in axes fractions
    spots: list[tuple[float, float, str, int, float, float]] = []  # x, y, label, rank, fx, fy
    for x, y, label in sorted(peaks, key=lambda p: p[1]):
        fx, fy = (x - x0) / sx, (y - y0) / sy + 0.015
        rank = 0
        while any(abs(fx - s[4]) < 0.12 and abs(fy + step * rank - s[5]) < 0.8 * step
                  for s in spots):
            rank += 1
        spots.append((x, y, label, rank, fx, fy + step * rank))
    top = max(s[5] for s in spots) + step
    if top > 1.0:
        ax.set_ylim(y0, y0 + top * sy)
    for x, y, label, rank, _, fy in spots:
        leader = dict(arrowstyle="-", lw=0.5, color="0.4") if rank else None
        ax.annotate(label, (x, y), xytext=(x + 0.006 * sx, y0 + fy * sy), textcoords="data",
                    fontsize=8, arrowprops=leader)


def figure(cols: dict[str, list], points: dict):
    """``frc.png`` from the ``frc.csv`` columns and ``points.json`` alone (also for
    ``geardyn plot``)."""
    plot = points["plot"]
    x = plot["x"]
    keys = list(zip(*(cols[g] for g in plot["group_by"]), strict=True)) if plot["group_by"] \
        else [()] * len(cols[x])
    groups: dict[tuple, list[int]] = {}
    for i, k in enumerate(keys):
        groups.setdefault(tuple(str(v) for v in k), []).append(i)

    def flag(v):
        return True if v in (None, "") else bool(int(float(v))) if not isinstance(v, bool) else v

    period = cols.get("period") or [None] * len(cols[x])
    doubled = [i for i in range(len(cols[x])) if str(period[i]) not in ("", "None", "1")]
    skip = set(doubled)
    curves, labels = [], []
    for k, idx in groups.items():
        idx = [i for i in idx if i not in skip]
        if not idx:
            continue
        curves.append({x: [float(cols[x][i]) for i in idx],
                       "amplitude": [float(cols["amplitude"][i]) for i in idx],
                       "stable": [flag(cols["stable"][i]) for i in idx],
                       "impact": [str(cols["impact"][i]) for i in idx],
                       "branch": [str(cols["branch"][i]) for i in idx]})
        labels.append(", ".join(f"{g} = {v}" for g, v in zip(plot["group_by"], k,
                                                               strict=True)) or None)
    special = [{**sp, x: sp.get(x, sp["omega"])} for sp in points["special_points"]]
    fig = frc_figure(curves, x=x, xlabel=plot["xlabel"], ylabel=plot["ylabel"],
                     special=special, labels=labels if any(labels) else None,
                     title=plot["title"])
    if doubled:
        _draw_period_doubled(fig.axes[0], cols, x, doubled, flag)
    return fig


#: style of the period-2 branches (traced in the basis of W/2): one colour whatever the
#: impact regime, stable solid, unstable dashed
PERIOD2_COLOR = "tab:purple"
PERIOD2_LABEL = "period-2 (base omega/2)"


def _draw_period_doubled(ax, cols, x, rows, flag) -> None:
    """Overlay the period-2 rows (indices ``rows``) on ``ax``, one line per run of equal
    stability within a branch, and redo the legend."""
    by_branch: dict[str, list[int]] = {}
    for i in rows:
        by_branch.setdefault(str(cols["branch"][i]), []).append(i)
    seen = set()
    for idx in by_branch.values():
        xs = [float(cols[x][i]) for i in idx]
        amp = [float(cols["amplitude"][i]) for i in idx]
        stable = [flag(cols["stable"][i]) for i in idx]
        start = 0
        for j in range(1, len(idx) + 1):
            if j == len(idx) or stable[j] != stable[start]:
                seg = slice(start, min(j + 1, len(idx)))  # runs join: no gap in the curve
                label = None
                if stable[start] not in seen:
                    seen.add(stable[start])
                    label = f"{PERIOD2_LABEL}, {'stable' if stable[start] else 'unstable'}"
                ax.plot(xs[seg], amp[seg], "-" if stable[start] else "--",
                        color=PERIOD2_COLOR, lw=1.8 if stable[start] else 1.2, label=label)
                start = j
    ax.legend(fontsize=7, loc="best")


def replot(directory) -> list:
    """Redraw ``frc.png`` in ``directory`` from its ``frc.csv`` and ``points.json``."""
    import json

    from geardyn.io.store import read_csv, write_figure

    d = Path(directory)
    cols = read_csv(d / "frc.csv")
    points = json.loads((d / "points.json").read_text())
    return [write_figure(d / "frc.png", figure(cols, points))]
