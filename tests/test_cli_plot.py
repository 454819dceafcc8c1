"""``geardyn plot DIR`` redraws a run's figures from its saved data alone, identically; and the
netCDF dataset every run writes is self-describing and reads back what was computed."""

from __future__ import annotations

import json
import shlex

import numpy as np
import pytest

from geardyn.cli.main import main
from geardyn.io.store import read_csv, read_netcdf
from oscillators import OSC_TOML

GEAR = ["--preset", "table1", "--set", "f0=0"]
SWEEP = ["--transient", "100", "--record", "20", "--steps-per-period", "1600", "--jobs", "1"]

RUNS = {
    "solve": ([*GEAR, "--omega", "0.3", "--harmonics", "10"], "waveform.png", "solution.nc"),
    "frc": ([*GEAR, "--from", "0.1", "--to", "0.4", "--harmonics", "6", "--family", "e0=0.3,1"],
            "frc.png", "frc.nc"),
    "simulate": ([*GEAR, "--omega", "0.3", "--periods", "6", "--transient", "2",
                  "--steps-per-period", "400", "--record-every", "3"],
                 "timeseries.png", "timeseries.nc"),
    "simulate-system": (["--config", "{config}", "--omega", "0.52", "--periods", "8",
                         "--steps-per-period", "200"], "timeseries.png", "timeseries.nc"),
    "compare": ([*GEAR, "--omega", "0.3", "--harmonics", "10", "--steps-per-period", "400"],
                "compare.png", "compare.nc"),
    "bifurcation": (["--config", "{config}", "--param", "omega", "--from", "0.45", "--to",
                     "0.53", "--steps", "5", "--runs", "2", *SWEEP],
                    "bifurcation.png", "bifurcation.nc"),
    "basins": (["--config", "{config}", "--omega", "0.52", "--grid", "3x3", "--x-range",
                "1.2,2.8", "--v-range=-0.2,0.2", *SWEEP], "basins.png", "basins.nc"),
}


@pytest.fixture()
def config(tmp_path):
    p = tmp_path / "osc.toml"
    p.write_text(OSC_TOML)
    return str(p)


@pytest.mark.parametrize("name", list(RUNS))
def test_plot_redraws_the_same_figure_and_the_dataset_describes_the_run(tmp_path, config,
                                                                        name, capsys):
    args, figure, dataset = RUNS[name]
    command = name.split("-")[0]
    out = tmp_path / "run"
    argv = [command, *(a.replace("{config}", config) for a in args), "--out", str(out)]
    assert main(argv) == 0
    original = (out / figure).read_bytes()
    (out / figure).unlink()
    capsys.readouterr()
    assert main(["plot", str(out)]) == 0
    assert f"plot: wrote {out / figure}" in capsys.readouterr().out
    assert (out / figure).read_bytes() == original  # byte for byte

    if command == "frc":  # its dataset belongs to the frc work (not checked here)
        return
    # the dataset names the version, the command line and every parameter and option
    from geardyn import __version__

    ds = read_netcdf(out / dataset)
    manifest = json.loads((out / "run.json").read_text())
    assert ds.attrs["geardyn_version"] == __version__
    assert ds.attrs["command_line"] == manifest["command_line"] == shlex.join(["geardyn", *argv])
    assert "config_toml" in ds.attrs and (out / "config.toml").read_text() == \
        ds.attrs["config_toml"]
    parameters = json.loads(ds.attrs["parameters"])
    assert parameters["model"] == ("gear_pair" if "--preset" in args else "system")
    if command in ("solve", "compare", "bifurcation", "basins"):
        assert "tol" in json.loads(ds.attrs["solver"])
    check_round_trip(command, out, ds)


def column(table, name):
    return np.array([float(c) for c in table[name]])


def check_round_trip(command, out, ds):
    """What the dataset holds equals what the CSV files (the computed numbers) hold."""
    if command == "simulate":
        ts, pc = read_csv(out / "timeseries.csv"), read_csv(out / "poincare.csv")
        assert np.array_equal(ds["tau"].values, column(ts, "tau"))
        assert np.array_equal(ds["x"].values[0], column(ts, "x1"))
        assert np.array_equal(ds["v"].values[-1], column(ts, f"v{ds.sizes['dof']}"))
        assert np.array_equal(ds["u"].values[0], column(ts, "u" if "u" in ts else "u1"))
        assert np.array_equal(ds["poincare_x"].values[0], column(pc, "x1"))
        assert ds["period"].values.tolist() == [int(k) for k in pc["period"]]
        settings = {k: ds.attrs[k] for k in ("periods", "transient_periods", "steps_per_period",
                                             "record_every", "method")}
        assert settings["method"] == "newmark" and settings["steps_per_period"] > 0
    elif command == "compare":
        cmp_ = read_csv(out / "compare.csv")
        for key in cmp_:
            values = ds["tau"].values if key == "tau" else ds[key].values
            assert np.array_equal(values, column(cmp_, key)), key
        record = json.loads((out / "compare.json").read_text())
        assert json.loads(ds.attrs["max_relative_difference"]) == \
            record["max_relative_difference"]
    elif command == "bifurcation":
        pc, motion = read_csv(out / "poincare.csv"), read_csv(out / "motion.csv")
        assert np.array_equal(ds["q"].values.ravel(), column(pc, "q"))
        assert np.array_equal(ds["dq"].values.ravel(), column(pc, "dq"))
        assert np.array_equal(ds["lyapunov"].values.ravel(), column(motion, "lyapunov"))
        codes = ds["motion"].attrs["flag_meanings"].split()
        assert [codes[c].replace("_", "-") for c in ds["motion"].values.ravel()] == \
            motion["motion"]
    elif command == "basins":
        cells = read_csv(out / "basins.csv")
        ids = ds["attractor"].values
        assert [int(ids[int(r), int(c)]) for r, c in zip(cells["row"], cells["col"],
                                                        strict=True)] == \
            [int(a) for a in cells["attractor"]]
        assert np.array_equal(ds["x0"].values, np.unique(column(cells, "x0")))
        summary = json.loads((out / "attractors.json").read_text())
        assert json.loads(ds.attrs["attractors"]) == summary["attractors"]
    elif command == "solve":
        wf = read_csv(out / "waveform.csv")
        assert np.array_equal(ds["x"].values[0], column(wf, "x1"))


def test_plot_of_an_unfinished_run_is_a_usage_error(tmp_path, config, capsys):
    out = tmp_path / "run"
    assert main(["simulate", "--config", config, "--omega", "0.52", "--periods", "4",
                 "--steps-per-period", "100", "--out", str(out)]) == 0
    (out / "timeseries.csv").unlink()  # as if the run had stopped before writing it
    capsys.readouterr()
    assert main(["plot", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("geardyn: error:") and "timeseries.csv" in err[0]


def test_plot_rejects_a_folder_that_is_not_a_run(tmp_path, capsys):
    assert main(["plot", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "run.json" in err[0]


def test_family_labels_at_close_peaks_do_not_overprint():
    """Three curves peaking at nearly one point (a family): their labels are stacked, none
    overlaps another, and all lie inside the axes."""
    from geardyn.plots.frc import frc_figure

    w = np.linspace(0.2, 0.42, 200)
    curves = [{"omega": w, "amplitude": a / (1 + 400 * (w - 0.348) ** 2),
               "stable": np.ones(w.size), "impact": np.array(["double_sided"] * w.size)}
              for a in (13.3, 13.5, 13.7)]
    fig = frc_figure(curves, labels=["f0 = 0.5", "f0 = 1.0", "f0 = 2.0"])
    ax = fig.axes[0]
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    renderer = FigureCanvasAgg(fig).get_renderer()
    fig.draw(renderer)
    texts = [t for t in ax.texts if t.get_text().startswith("f0 = ")]
    from matplotlib.text import Text

    boxes = [Text.get_window_extent(t, renderer) for t in texts]  # the text, not its leader
    assert len(boxes) == 3
    assert not any(a.overlaps(b) for i, a in enumerate(boxes) for b in boxes[i + 1:])
    frame = ax.get_window_extent(renderer)
    assert all(frame.y0 <= b.y0 and b.y1 <= frame.y1 for b in boxes)


def test_a_long_waveform_title_is_wrapped_inside_the_figure():
    """The solution figure's title (frequencies, parameters, solver and residual) is wrapped
    to the figure's width, not clipped at both ends."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    import geardyn as g

    fig = g.studies.solve(g.problem("table1"), 0.3, solver="shooting").figure()
    renderer = FigureCanvasAgg(fig).get_renderer()
    fig.draw(renderer)
    from matplotlib.text import Text

    title = next(t for t in fig.findobj(Text) if t.get_text() == fig.get_suptitle())
    assert all(len(line) <= 96 for line in title.get_text().splitlines())
    box, frame = title.get_window_extent(renderer), fig.bbox
    assert frame.x0 <= box.x0 and box.x1 <= frame.x1
