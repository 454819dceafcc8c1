"""Figures. Matplotlib is imported lazily (Agg backend) so the CLI starts fast; these
functions draw from saved data (columns and metadata) and hold no numerics. Importing this
module imports neither matplotlib nor numpy."""

from __future__ import annotations

import sys
from pathlib import Path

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
        from geardyn.plots.titles import wrap_title

        fig_or_ax.set_title(wrap_title(title, 100), fontsize=9)


def schedule(out, figures, name: str, builder, *args, **kwargs):
    """Draw the figure ``name`` of the output folder ``out`` (``builder(*args, **kwargs)``):
    by the figure worker ``figures`` when there is one (:mod:`geardyn.plots.worker`; it
    draws while the caller writes its other files), else here. Returns the call that waits
    for it and gives the written paths (the same bytes either way)."""
    if figures is None:
        return lambda: [out.write_figure(name, builder(*args, **kwargs))]
    figures.submit(out.reserve(name), builder, *args, **kwargs)
    return figures.finish
