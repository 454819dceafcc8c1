"""``geardyn frc`` end to end, in process: files, columns, special points, families, resume."""

from __future__ import annotations

import csv
import json

import pytest

from geardyn.cli.main import main
from geardyn.io.config import as_problem

HARDENING = """
[system]
mass = [[1.0]]
damping = [[0.1]]
stiffness = [[1.0]]
[[system.backlash]]
coordinate = [1.0]
load = [1.0]
stiffness = 1.0
half_gap = 1.0
[[system.forcing]]
dof = 1
harmonic = 1
cos = 0.3
"""

COLUMNS = ["omega", "omega_mesh", "amplitude", "q_max", "q_min", "q_mean", "rms_dte_m",
           "stable", "impact", "max_multiplier", "branch"]


def read_csv(path):
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    return rows


@pytest.fixture()
def config(tmp_path):
    p = tmp_path / "hardening.toml"
    p.write_text(HARDENING)
    return p


def test_frc_generic_system_finds_folds_and_jumps(tmp_path, config, capsys):
    out = tmp_path / "frc"
    code = main(["frc", "--config", str(config), "--from", "0.5", "--to", "2.0",
                 "--harmonics", "12", "--out", str(out)])
    assert code == 0
    rows = read_csv(out / "frc.csv")
    assert list(rows[0].keys())[: len(COLUMNS)] == COLUMNS
    assert rows[0]["omega_mesh"] == "" and rows[0]["rms_dte_m"] == ""
    omega = [float(r["omega"]) for r in rows]
    assert omega[0] == pytest.approx(0.5) and omega[-1] == pytest.approx(2.0)
    assert {r["stable"] for r in rows} == {"1", "0"}
    assert {"no_contact", "double_sided"} <= {r["impact"] for r in rows}
    points = json.loads((out / "points.json").read_text())
    folds = [s for s in points["special_points"] if s["kind"] == "fold"]
    assert len(folds) == 2 and all(f["located"] for f in folds)
    kinds = {j["kind"] for j in points["jumps"]}
    assert kinds == {"up_sweep_jump", "down_sweep_jump"}
    up = next(j for j in points["jumps"] if j["kind"] == "up_sweep_jump")
    down = next(j for j in points["jumps"] if j["kind"] == "down_sweep_jump")
    assert down["at"] < up["at"]  # the hysteresis range of a hardening resonance
    assert any(s["kind"] == "grazing" for s in points["special_points"])
    assert (out / "frc.png").stat().st_size > 10_000
    assert (out / "frc.nc").exists()
    # the stop is said in the user's frequency (the driver's parameter is W; here W = omega)
    assert "stopped: branch 0: reached the end of the range, W = 2 (omega = 2)" in \
        capsys.readouterr().out


def test_frc_gear_pair_family_and_linear_overlay(tmp_path):
    out = tmp_path / "fam"
    code = main(["frc", "--preset", "table1", "--set", "f0=0", "--from", "0.1", "--to", "0.5",
                 "--family", "e0=0.3,1", "--compare-linear", "--harmonics", "8",
                 "--no-stability", "--out", str(out)])
    assert code == 0
    rows = read_csv(out / "frc.csv")
    assert list(rows[0].keys())[:3] == ["e0", "curve", "omega"]
    assert {(r["e0"], r["curve"]) for r in rows} == {
        ("0.3", "nonlinear"), ("0.3", "linear"), ("1.0", "nonlinear"), ("1.0", "linear")}
    # omega_mesh = z1 omega and rms_dte_m in metres are present for a gear pair
    r = rows[0]
    assert float(r["omega_mesh"]) == pytest.approx(20 * float(r["omega"]))
    assert 0 < float(r["rms_dte_m"]) < 1e-3
    assert r["stable"] == ""


def test_frc_family_stop_in_each_curves_frequency(tmp_path, capsys):
    # f0 > 0 moves a gear pair's base frequency from the mesh (W = 20 omega) to the
    # rotation (W = omega): each curve's stop is said by its own map
    code = main(["frc", "--preset", "paper", "--family", "f0=0,0.5", "--from", "0.3", "--to",
                 "0.31", "--harmonics", "8", "--no-stability", "--out", str(tmp_path / "f")])
    assert code == 0
    out = capsys.readouterr().out
    assert "branch 0: reached the end of the range, W = 6.2 (omega = 0.31)" in out
    assert "branch 1: reached the end of the range, W = 0.31 (omega = 0.31)" in out


def test_frc_parameter_continuation_has_leading_column(tmp_path):
    out = tmp_path / "par"
    code = main(["frc", "--preset", "table1", "--set", "f0=0", "--param", "c0", "--omega",
                 "0.3", "--from", "0.5", "--to", "3", "--harmonics", "8", "--out", str(out)])
    assert code == 0
    rows = read_csv(out / "frc.csv")
    assert list(rows[0].keys())[0] == "c0"
    assert float(rows[-1]["c0"]) == pytest.approx(3.0)
    assert all(float(r["omega"]) == pytest.approx(0.3) for r in rows)


@pytest.mark.parametrize("argv,needle", [
    (["--from", "0.5", "--to", "0.5"], "--to: must differ from --from (both 0.5)"),
    (["--from", "-1", "--to", "0.5"], "--from/--to: frequencies must be > 0"),
    (["--param", "c0", "--from", "0.5", "--to", "1"], "--param c0: needs --omega"),
    (["--param", "nonsense", "--omega", "1", "--from", "0.5", "--to", "1"],
     "--param nonsense: unknown gear parameter"),
    (["--family", "c0=a,b", "--from", "0.5", "--to", "1"],
     "--family: values must be numbers"),
    (["--from", "0.3", "--to", "0.31", "--at", "0.305,0.5"],
     "--at 0.5: must lie in the traced range --from 0.3 .. --to 0.31"),
])
def test_frc_bad_input_exits_2_and_writes_nothing(tmp_path, capsys, argv, needle):
    out = tmp_path / "bad"
    code = main(["frc", "--preset", "table1", *argv, "--out", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert len(err) == 1 and needle in err[0]
    assert not out.exists()


def test_frc_resume_skips_finished_curves(tmp_path):
    """A journaled study reuses the finished curves of an interrupted run: their points come
    from the journal (a tampered value shows it), only the missing curve is computed."""
    from geardyn.continuation.journal import Journal
    from geardyn.studies.curves import frc

    journal = tmp_path / "frc.journal.jsonl"
    kw = dict(family=("e0", [0.3, 1.0]), stability=False, journal=journal)
    problem = as_problem("table1", sets={"f0": 0.0}, harmonics=6)
    first = frc(problem, 0.1, 0.4, **kw)
    n0 = len(first.curves[0].rows)
    assert first.success and len(first.curves) == 2 and n0 > 10
    records = Journal(journal).load()
    # an interruption after the first curve: only its records (and the header) remain
    kept = [r for r in records if "k" not in r or r["k"].startswith("0:")]
    kept[1]["row"]["amplitude"] = 12345.0  # a finished curve is reused, not recomputed
    journal.write_text("".join(json.dumps(r) + "\n" for r in kept))
    again = frc(problem, 0.1, 0.4, **kw)
    assert again.rows[0]["amplitude"] == 12345.0
    assert again.restored_points == n0
    assert again.computed_points == len(first.rows) - n0
    assert [r["omega"] for r in again.rows] == [r["omega"] for r in first.rows]


def test_frc_period_doubling_switches_to_period_two(tmp_path):
    cfg = tmp_path / "pre.toml"
    cfg.write_text(HARDENING.replace("stiffness = [[1.0]]", "stiffness = [[0.0]]")
                   .replace("harmonic = 1\ncos = 0.3",
                            "harmonic = 0\ncos = 0.2\n[[system.forcing]]\ndof = 1\n"
                            "harmonic = 1\ncos = 0.2"))
    out = tmp_path / "pd"
    code = main(["frc", "--config", str(cfg), "--from", "0.45", "--to", "0.7",
                 "--harmonics", "16", "--period-doubling", "--out", str(out)])
    assert code == 0
    rows = read_csv(out / "frc.csv")
    periods = {r["period"] for r in rows}
    assert periods == {"1", "2"}
    pd_rows = [r for r in rows if r["period"] == "2"]
    assert {r["branch"] for r in pd_rows} == {"0.1"}
    points = json.loads((out / "points.json").read_text())
    assert any(s["kind"] == "period_doubling" and s["period"] == 1
               for s in points["special_points"])


def test_frc_png_draws_period_two_branches_in_their_own_legended_style(tmp_path):
    from matplotlib.colors import to_rgba

    from geardyn.plots import frc

    cfg = tmp_path / "pre.toml"
    cfg.write_text(HARDENING.replace("stiffness = [[1.0]]", "stiffness = [[0.0]]")
                   .replace("harmonic = 1\ncos = 0.3",
                            "harmonic = 0\ncos = 0.2\n[[system.forcing]]\ndof = 1\n"
                            "harmonic = 1\ncos = 0.2"))
    out = tmp_path / "pd"
    assert main(["frc", "--config", str(cfg), "--from", "0.45", "--to", "0.7",
                 "--harmonics", "16", "--period-doubling", "--out", str(out)]) == 0
    rows = read_csv(out / "frc.csv")
    cols = {k: [r[k] for r in rows] for k in rows[0]}
    points = json.loads((out / "points.json").read_text())
    fig = frc.figure(cols, points)
    ax = fig.axes[0]
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    p2 = [lab for lab in labels if lab.startswith("period-2 (base omega/2)")]
    two = [r for r in rows if r["period"] == "2"]
    expected = {"stable" if r["stable"] == "1" else "unstable" for r in two}
    assert {lab.rsplit(", ", 1)[1] for lab in p2} == expected
    purple = to_rgba(frc.PERIOD2_COLOR)
    lines = [ln for ln in ax.get_lines() if to_rgba(ln.get_color()) == purple]
    # exactly the period-2 points are drawn in that colour (runs share their end points)
    drawn = {(x, y) for ln in lines for x, y in zip(ln.get_xdata(), ln.get_ydata(),
                                                    strict=True)}
    assert drawn == {(float(r["omega"]), float(r["amplitude"])) for r in two}
    for ln in lines:  # stable solid, unstable dashed
        xs = set(ln.get_xdata())
        st = {r["stable"] for r in two if float(r["omega"]) in xs}
        assert ln.get_linestyle() == ("-" if st == {"1"} else "--") or len(st) == 2
    # no period-1 line uses the period-2 colour
    one = {(float(r["omega"]), float(r["amplitude"])) for r in rows if r["period"] == "1"}
    assert not (drawn & one)


def test_frc_nc_reads_back_as_the_csv_columns(tmp_path, config):
    import numpy as np
    import xarray as xr

    from geardyn.io.netcdf3 import table_dataset
    from geardyn.io.store import nc_attrs, read_netcdf

    out = tmp_path / "nc"
    assert main(["frc", "--config", str(config), "--from", "0.5", "--to", "2.0",
                 "--harmonics", "8", "--out", str(out)]) == 0
    rows = read_csv(out / "frc.csv")
    ds = read_netcdf(out / "frc.nc")
    assert ds.sizes["point"] == len(rows)
    assert list(ds["point"].values) == list(range(len(rows)))
    assert [str(v) for v in ds["impact"].values] == [r["impact"] for r in rows]
    np.testing.assert_array_equal(ds["amplitude"].values, [float(r["amplitude"]) for r in rows])
    assert np.isnan(ds["omega_mesh"].values).all()  # empty cells: not applicable
    assert "command_line" in ds.attrs and "parameters" in ds.attrs
    # the same dataset xarray itself writes
    cols = {"omega": [0.5, 0.75, None], "impact": ["no_impact", "dé", "x"],
            "curve": ["linear", "", None], "stable": [True, False, None]}
    attrs = nc_attrs({"text": "a\u00e9", "n": 3, "x": 0.25, "d": {"k": [1, None]}})
    mine = tmp_path / "mine.nc"
    mine.write_bytes(table_dataset(cols, attrs).to_netcdf())
    data = {k: ("point", np.array(["" if a is None else a for a in v], dtype=str))
            if k in ("impact", "curve") else
            ("point", np.array([np.nan if a is None else float(a) for a in v]))
            for k, v in cols.items()}
    ref = tmp_path / "ref.nc"
    ref.write_bytes(bytes(xr.Dataset(data, coords={"point": np.arange(3, dtype=np.int32)},
                                     attrs=attrs).to_netcdf(path=None, engine="scipy")))
    xr.testing.assert_identical(read_netcdf(mine), read_netcdf(ref))


TWO_ELEMENTS = """
[system]
mass = [[1.0, 0.0], [0.0, 1.0]]
damping = [[0.1, 0.0], [0.0, 0.1]]
stiffness = [[2.0, -1.0], [-1.0, 2.0]]
[[system.backlash]]
coordinate = [1.0, 0.0]
load = [1.0, 0.0]
stiffness = 1.0
half_gap = 0.2
[[system.backlash]]
coordinate = [1.0, -1.0]
load = [1.0, -1.0]
stiffness = 2.0
half_gap = 0.1
[[system.forcing]]
dof = 1
harmonic = 1
cos = 0.5
"""


def test_frc_generic_system_with_two_elements_adds_their_columns(tmp_path):
    import numpy as np

    import geardyn as g
    from geardyn.io.config import load_config

    cfg = tmp_path / "two.toml"
    cfg.write_text(TWO_ELEMENTS)
    out = tmp_path / "two"
    assert main(["frc", "--config", str(cfg), "--from", "0.8", "--to", "1.2",
                 "--max-points", "12", "--out", str(out)]) == 0
    rows = read_csv(out / "frc.csv")
    head = list(rows[0])
    assert head[:11] == ["omega", "omega_mesh", "amplitude", "q_max", "q_min", "q_mean",
                         "rms_dte_m", "stable", "impact", "max_multiplier", "branch"]
    assert {"q2_max", "q2_min", "q2_mean", "impact2"} <= set(head)
    assert all(r["omega_mesh"] == "" and r["rms_dte_m"] == "" for r in rows)
    # the element-2 columns are q2 = x1 - x2 of an independent solve at the same W
    r = rows[len(rows) // 2]
    system = load_config(cfg).system
    sol = g.solve_periodic(system, float(r["omega"]), 15)
    t = np.linspace(0.0, 2 * np.pi / float(r["omega"]), 4097)
    q2 = sol.q(t, 1)
    assert float(r["q2_max"]) == pytest.approx(q2.max(), abs=1e-6)
    assert float(r["q2_min"]) == pytest.approx(q2.min(), abs=1e-6)
    assert float(r["q_max"]) == pytest.approx(sol.q(t, 0).max(), abs=1e-6)


def test_frc_at_writes_every_coexisting_solution(tmp_path):
    """--at: one row per crossing of the curve with the value: the preset paper has three
    solutions at omega = 0.3 (inside the hysteresis loop: stable, unstable, stable), each
    solved exactly; checked against independent HB solves started from the branch."""
    import numpy as np

    import geardyn as g

    out = tmp_path / "at"
    assert main(["frc", "--preset", "paper", "--from", "0.2", "--to", "0.45", "--at",
                 "0.3,0.22", "--out", str(out)]) == 0
    rows = read_csv(out / "at.csv")
    at3 = [r for r in rows if float(r["omega"]) == 0.3]
    assert len(at3) == 3 and sorted(r["stable"] for r in at3) == ["0", "1", "1"]
    assert len([r for r in rows if float(r["omega"]) == 0.22]) == 1
    header = list(rows[0])
    assert header[:len(read_csv(out / "frc.csv")[0])] == list(read_csv(out / "frc.csv")[0])
    assert header[-4:] == ["mu1_abs", "mu2_abs", "mu3_abs", "mu4_abs"]
    for r in at3:
        mu = [float(r[f"mu{k}_abs"]) for k in range(1, 5)]
        assert mu == sorted(mu, reverse=True) and mu[0] == float(r["max_multiplier"])
        assert (mu[0] < 1) == (r["stable"] == "1")
    gs = g.preset("paper").to_system()
    W = gs.base_frequency(0.3)
    branch = g.frequency_response(gs.system, gs.base_frequency(0.2), gs.base_frequency(0.45),
                                  15)
    lam = branch.lam
    found = []
    for i in np.nonzero((lam[:-1] - W) * (lam[1:] - W) < 0)[0]:
        sol = g.solve_periodic(gs.system, W, 15, initial=branch.points[int(i)].solution)
        found.append(sol.amplitude())
    assert len(found) == 3
    assert sorted(found) == pytest.approx(sorted(float(r["amplitude"]) for r in at3), rel=1e-9)
