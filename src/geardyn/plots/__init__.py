"""Figures. Matplotlib is imported lazily (Agg backend) so the CLI starts fast; these
functions draw from saved data (columns and metadata) and hold no numerics. Importing this
module imports neither matplotlib nor numpy."""

from __future__ import annotations

import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import numpy as np

#: Set by the ``geardyn`` console script (:func:`geardyn.cli.main.entry`), whose process only
#: writes PNG files: :func:`import_matplotlib` then skips the property tables matplotlib
#: generates for the docstrings of its artists' ``set()`` methods while importing (about 60 ms
#: of the 250 ms of ``import matplotlib.figure``; docstrings only, the figures are the same).
#: Library use (``import geardyn``) leaves matplotlib as it is.
LEAN_IMPORT = False


def import_matplotlib() -> None:
    """Import ``matplotlib.figure`` and the Agg canvas: what every geardyn figure needs (no
    pyplot: no global state, no GUI backend). See :data:`LEAN_IMPORT`."""
    if "matplotlib.figure" in sys.modules and "matplotlib.backends.backend_agg" in sys.modules:
        return
    if not LEAN_IMPORT or "matplotlib.figure" in sys.modules:
        import matplotlib.backends.backend_agg  # noqa: F401
        import matplotlib.figure  # noqa: F401
        return
    import matplotlib.artist as artist

    kwdoc = getattr(artist, "kwdoc", None)
    if kwdoc is None:  # another matplotlib: nothing to skip
        import matplotlib.backends.backend_agg  # noqa: F401
        import matplotlib.figure  # noqa: F401
        return
    artist.kwdoc = _short_kwdoc
    try:
        import matplotlib.backends.backend_agg  # noqa: F401
        import matplotlib.figure  # noqa: F401
    finally:
        artist.kwdoc = kwdoc


def _short_kwdoc(artist) -> str:  # noqa: ANN001
    return "Properties: see the matplotlib documentation."

REGIME_STYLE = {
    "no_impact": ("tab:blue", "no impact"),
    "single_sided": ("tab:orange", "single-sided impact"),
    "double_sided": ("tab:red", "double-sided impact"),
    "no_contact": ("tab:gray", "no contact"),
}
SPECIAL_MARKERS = {
    "fold": ("v", "fold"),
    "period_doubling": ("s", "period doubling"),
    "neimark_sacker": ("D", "Neimark-Sacker"),
    "branch_point": ("P", "branch point"),
    "grazing": ("x", "grazing"),
}


def _figure(figsize):
    """A figure without pyplot: no global state, no GUI backend, nothing to close."""
    import_matplotlib()
    from matplotlib.figure import Figure

    return Figure(figsize=figsize, layout="constrained")


def save(fig, path: str | Path) -> Path:
    """Save atomically (temporary file, then rename)."""
    from geardyn.io.store import write_figure

    return write_figure(path, fig)


def _title(fig_or_ax, title: str | None) -> None:
    if title:
        fig_or_ax.set_title(title, fontsize=9)


def waveform_figure(columns: Mapping[str, np.ndarray], *, title: str | None = None,
                    dte_unit: str | None = None):
    """Displacements and mesh coordinate over one period."""
    import numpy as np

    fig = _figure((7, 5.5))
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    tau = np.asarray(columns["tau"])
    for name in columns:
        if name.startswith("x") and name[1:].isdigit():
            ax1.plot(tau, columns[name], label=name)
    ax1.set_ylabel("displacement x_i (dimensionless)")
    ax1.legend(fontsize=8)
    ax1.grid(alpha=0.3)
    for name in columns:
        if name.startswith("q") and (name == "q" or name[1:].isdigit()):
            ax2.plot(tau, columns[name], label=f"{name} = w.x")
        if name.startswith("u") and (name == "u" or name[1:].isdigit()):
            ax2.plot(tau, columns[name], "--", label=f"{name} = q - E (mesh deflection)")
    ax2.set_xlabel("tau = w0 t (dimensionless time)")
    ax2.set_ylabel("relative coordinate (dimensionless)")
    ax2.legend(fontsize=8)
    ax2.grid(alpha=0.3)
    _title(ax1, title)
    return fig


def compare_figure(hb: Mapping[str, np.ndarray], tm: Mapping[str, np.ndarray], *,
                   title: str | None = None, labels=("IHBM", "Newmark")):
    """Seed Fig. 3: HB steady-state waveform (circles) over the time integration (line)."""
    names = [n for n in hb if n.startswith("x") and n[1:].isdigit()]
    fig = _figure((7, 2.6 * len(names)))
    axes = fig.subplots(len(names), 1, sharex=True, squeeze=False)
    step = max(1, len(hb["tau"]) // 48)
    for ax, name in zip(axes[:, 0], names, strict=True):
        ax.plot(tm["tau"], tm[name], "-", color="tab:blue", lw=1.2, label=labels[1])
        ax.plot(hb["tau"][::step], hb[name][::step], "o", mfc="none", color="tab:red",
                ms=5, label=labels[0])
        ax.set_ylabel(f"{name} (dimensionless)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="upper right")
    axes[-1, 0].set_xlabel("tau = w0 t (dimensionless time), one steady-state period")
    _title(axes[0, 0], title)
    return fig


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
        if label is not None:
            j = int(np.argmax(amp))
            ax.annotate(label, (xs[j], amp[j]), textcoords="offset points", xytext=(4, 4),
                        fontsize=8)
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


def timeseries_figure(columns: Mapping[str, np.ndarray], *, title: str | None = None):
    """Time history of the DOFs and of the relative coordinates."""
    return waveform_figure(columns, title=title)
