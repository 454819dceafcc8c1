"""The figures of the paper pipeline's own stages: the timing claim (``timing.png``) and the
Fig. 7(b) time-integration sweeps (``sweep.png``)."""

from __future__ import annotations

from typing import Any

from geardyn.plots import import_matplotlib


def timing_figure(data: dict[str, Any]):
    """Bars of the wall times (log scale): the seed's and ours, per case."""
    import_matplotlib()
    from matplotlib.figure import Figure

    fig = Figure(figsize=(8.0, 4.5), layout="constrained")
    ax = fig.subplots()
    labels = ["seed (its machine)"] + [c["label"] for c in data["cases"]]
    hb = [data["seed"]["ihbm_s"]] + [c["timing"]["hb_seconds"] for c in data["cases"]]
    nm = [data["seed"]["newmark_s"]] + [c["timing"]["newmark_seconds"] for c in data["cases"]]
    sh = [None] + [c["timing"].get("shooting_seconds") for c in data["cases"]]
    x = range(len(labels))
    ax.bar([i - 0.27 for i in x], hb, width=0.27, label="IHBM (one cold-start solve)")
    ax.bar([i for i in x], nm, width=0.27, label="Newmark from rest to steady state")
    if any(v is not None for v in sh):
        target = next(c["timing"]["shooting_target"] for c in data["cases"]
                      if c["timing"].get("shooting_target"))
        ax.bar([i + 0.27 for i, v in zip(x, sh, strict=True) if v is not None],
               [v for v in sh if v is not None], width=0.27,
               label=f"shooting, exact orbit (error {target:g})")
    ax.set_yscale("log")
    ax.set_xticks(list(x), labels, fontsize="small")
    ax.set_ylabel("wall time [s]")
    ax.set_xlabel("case (ours: equal accuracy, error "
                  f"{data['cases'][0]['timing']['target']:g} of the peak-to-peak)")
    ax.legend(fontsize="small")
    ax.grid(True, axis="y", alpha=0.3)
    ax.set_title("Time to the periodic steady state", fontsize="medium")
    return fig


def sweep_figure(cols: dict[str, list], meta: dict[str, Any]):
    """Up-sweeps solid with dots, down-sweeps dashed with crosses, one colour per f0."""
    import_matplotlib()
    from matplotlib.figure import Figure

    fig = Figure(figsize=(8.5, 5.2), layout="constrained")
    ax = fig.subplots()
    colours = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple")
    f0s = list(dict.fromkeys(float(v) for v in cols["f0"]))
    for j, f0 in enumerate(f0s):
        for d, style, marker in (("up", "-", "o"), ("down", "--", "x")):
            idx = [i for i in range(len(cols["f0"]))
                   if float(cols["f0"][i]) == f0 and cols["direction"][i] == d]
            ax.plot([float(cols["omega"][i]) for i in idx],
                    [float(cols["amplitude"][i]) for i in idx], style, marker=marker, ms=3,
                    color=colours[j % len(colours)], label=f"f0 = {f0:g}, {d}-sweep")
    ax.set_xlabel("omega = w1/w0 (dimensionless rotational frequency)")
    ax.set_ylabel("amplitude of q = x1 - x2, (q_max - q_min)/2 (dimensionless)")
    ax.set_title(f"preset paper: up/down time-integration sweeps, {meta['periods']} base "
                 f"periods per frequency ({meta['measure_periods']} measured)",
                 fontsize="medium")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize="small", ncol=2)
    return fig
