"""``geardyn simulate`` and ``geardyn compare`` in process: files, columns, row counts,
agreement with each other and with harmonic balance, exit codes."""

from __future__ import annotations

import json
import math
import textwrap

import numpy as np
import pytest

import geardyn as g
from geardyn.cli.main import main
from geardyn.io.store import read_netcdf

GEAR = ["--preset", "table1", "--set", "f0=0"]  # base = mesh: W = 20 omega = 6 at omega 0.3

GENERIC = textwrap.dedent("""
    [system]
    mass = [[1.0]]
    damping = [[0.1]]
    stiffness = [[0.0]]
    [[system.backlash]]
    coordinate = [1.0]
    load = [1.0]
    stiffness = 1.0
    half_gap = 1.0
    offset = [{harmonic = 0, cos = 0.0}]
    [[system.forcing]]
    dof = 1
    harmonic = 0
    cos = 0.1
    [[system.forcing]]
    dof = 1
    harmonic = 1
    cos = 0.3
""")

#: negative damping: |x| grows like exp(0.2 tau) and passes the 1e12 blow-up bound
UNSTABLE = textwrap.dedent("""
    [system]
    mass = [[1.0]]
    damping = [[-0.4]]
    stiffness = [[1.0]]
    [[system.forcing]]
    dof = 1
    harmonic = 1
    cos = 1.0
""")

GEAR_COLUMNS = ["tau", "x1", "x2", "q", "dte_m", "u", "v1", "v2"]


def run(argv, capsys):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def read_csv(path):
    lines = path.read_text().splitlines()
    header = lines[0].split(",")
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return header, {name: data[:, i] for i, name in enumerate(header)}


@pytest.fixture(autouse=True)
def _scratch_cwd(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)


def test_simulate_gear_pair_newmark(tmp_path, capsys):
    out = tmp_path / "nm"
    code, stdout, err = run(["simulate", *GEAR, "--omega", "0.3", "--periods", "3",
                             "--transient", "2", "--steps-per-period", "400",
                             "--record-every", "4", "--out", out], capsys)
    assert code == 0, err
    assert {"timeseries.csv", "poincare.csv", "timeseries.png", "timeseries.nc",
            "config.toml", "run.json"} <= {p.name for p in out.iterdir()}
    header, col = read_csv(out / "timeseries.csv")
    assert header == GEAR_COLUMNS
    # the solve waveform.csv columns: the same names in the same order
    assert col["tau"].size == 3 * 400 // 4 + 1
    T = 2 * math.pi / 6.0
    assert col["tau"][0] == pytest.approx(2 * T) and col["tau"][-1] == pytest.approx(5 * T)
    np.testing.assert_allclose(np.diff(col["tau"]), 4 * T / 400, rtol=1e-9)
    np.testing.assert_allclose(col["q"], col["x1"] - col["x2"], atol=1e-12)
    np.testing.assert_allclose(col["dte_m"], 1e-5 * col["q"], rtol=1e-12)
    E = 2.0 + 3.0 * np.sin(6.0 * col["tau"])  # em/bc + e0 er/bc sin(we t)
    np.testing.assert_allclose(col["u"], col["q"] - E, atol=1e-9)

    pheader, poi = read_csv(out / "poincare.csv")
    assert pheader == ["period", "tau", "x1", "x2", "v1", "v2", "q"]
    assert list(poi["period"]) == [2, 3, 4, 5]
    np.testing.assert_allclose(poi["tau"], poi["period"] * T, rtol=1e-12)
    # the Poincare samples are recorded states (steps 0, 100, 200, 300 of the record)
    np.testing.assert_allclose(poi["x1"], col["x1"][::100], rtol=0, atol=1e-12)
    np.testing.assert_allclose(poi["v2"], col["v2"][::100], rtol=0, atol=1e-12)

    ds = read_netcdf(out / "timeseries.nc")
    assert ds["x"].shape == (2, col["tau"].size) and ds["poincare_x"].shape == (2, 4)
    assert ds["dte_m"].attrs["units"] == "m"
    assert ds.attrs["method"] == "newmark" and ds.attrs["steps_per_period"] == 400
    assert json.loads(ds.attrs["parameters"])["gear"]["f0"] == 0.0
    manifest = json.loads((out / "run.json").read_text())
    assert manifest["status"] == "complete" and manifest["command"] == "simulate"
    assert "double_sided" in stdout and "wrote" in stdout


def test_simulate_reference_agrees_with_newmark(tmp_path, capsys):
    args = ["simulate", *GEAR, "--omega", "0.3", "--periods", "2", "--steps-per-period", "800",
            "--record-every", "8"]
    assert run([*args, "--out", tmp_path / "nm"], capsys)[0] == 0
    code, _, err = run([*args, "--method", "reference", "--out", tmp_path / "ref"], capsys)
    assert code == 0, err
    hn, nm = read_csv(tmp_path / "nm" / "timeseries.csv")
    hr, ref = read_csv(tmp_path / "ref" / "timeseries.csv")
    assert hn == hr == GEAR_COLUMNS and ref["tau"].size == 2 * 100 + 1
    np.testing.assert_array_equal(nm["tau"], ref["tau"])
    for name in ("x1", "x2"):  # measured 6.5e-6 of peak-to-peak at 800 steps per period
        assert np.max(np.abs(nm[name] - ref[name])) / np.ptp(ref[name]) < 3e-5
    assert len((tmp_path / "ref" / "poincare.csv").read_text().splitlines()) == 1 + 3


def test_simulate_generic_system(tmp_path, capsys):
    cfg = tmp_path / "one_dof.toml"
    cfg.write_text(GENERIC)
    out = tmp_path / "generic"
    code, _, err = run(["simulate", "--config", cfg, "--omega", "0.8", "--periods", "4",
                        "--x0", "0.5", "--v0=-0.2", "--out", out], capsys)
    assert code == 0, err
    header, col = read_csv(out / "timeseries.csv")
    assert header == ["tau", "x1", "q1", "u1", "v1"]
    ds = read_netcdf(out / "timeseries.nc")
    nsp = int(ds.attrs["steps_per_period"])
    stride = int(ds.attrs["record_every"])
    # the default grid: about 200 samples per period of the fastest time scale, not every
    # step (Newmark takes 800 there)
    assert stride > 1 and nsp / stride >= 200
    assert col["tau"].size == 4 * nsp // stride + 1
    assert col["x1"][0] == 0.5 and col["v1"][0] == -0.2
    assert col["tau"][-1] == pytest.approx(4 * 2 * math.pi / 0.8)
    pheader, poi = read_csv(out / "poincare.csv")
    assert pheader == ["period", "tau", "x1", "v1", "q1"] and poi["period"].size == 5


@pytest.mark.parametrize("argv, needle", [
    (["--periods", "0"], "--periods: must be an integer >= 1"),
    (["--periods", "2", "--method", "rk4"], "--method: invalid choice: 'rk4'"),
    (["--periods", "2", "--x0", "1,2,3"], "--x0: must have 2 numbers, one per DOF"),
    (["--periods", "2", "--x0", "1,nan"], "--x0: must be finite numbers"),
    (["--periods", "2", "--steps-per-period", "1"],
     "--steps-per-period: must be an integer >= 2"),
    (["--periods", "2", "--transient", "-1"], "--transient: must be an integer >= 0"),
    (["--periods", "100000", "--steps-per-period", "1000"],
     "rows (limit 1000000); use --record-every"),
    (["--periods", "2", "--set", "ct1=-5"], "gear.ct1: must be a finite number >= 0"),
])
def test_simulate_bad_input_is_exit_2_and_writes_nothing(tmp_path, capsys, argv, needle):
    out = tmp_path / "bad"
    code, _, err = run(["simulate", *GEAR, "--omega", "0.3", *argv, "--out", out], capsys)
    assert code == 2
    assert err.startswith("geardyn: error: ") and len(err.splitlines()) == 1
    assert needle in err
    assert not out.exists()


@pytest.mark.parametrize("method", ["newmark", "reference"])
def test_simulate_blow_up_is_exit_3_and_keeps_the_finished_periods(tmp_path, capsys, method):
    cfg = tmp_path / "unstable.toml"
    cfg.write_text(UNSTABLE)
    out = tmp_path / "boom"
    code, stdout, err = run(["simulate", "--config", cfg, "--omega", "1", "--periods", "100",
                             "--x0", "1", "--method", method, "--steps-per-period", "200",
                             "--full-resolution", "--out", out], capsys)
    assert code == 3
    assert err.startswith("geardyn: numerical failure: ") and "blew up" in err
    tau = float(err.split("tau=")[1].split()[0])
    # |x| ~ exp(0.2 tau) reaches 1e12 near tau = ln(1e12) / 0.2 ~ 138 (period 2 pi)
    assert 110 < tau < 160
    header, poi = read_csv(out / "poincare.csv")
    assert header == ["period", "tau", "x1", "v1"]
    done = poi["period"].size - 1  # every completed period is kept, from tau = 0
    assert list(poi["period"]) == list(range(done + 1)) and done >= 15
    assert poi["tau"][-1] <= tau <= poi["tau"][-1] + 2 * math.pi * (1 + 1e-9)
    _, col = read_csv(out / "timeseries.csv")
    assert col["tau"].size == done * 200 + 1
    manifest = json.loads((out / "run.json").read_text())
    assert manifest["status"] == "failed" and "blew up" in manifest["error"]
    assert not list(out.glob(".*.tmp"))  # no half-written file
    assert "kept" in stdout
    ds = read_netcdf(out / "timeseries.nc")  # the finished part as a dataset too
    assert ds.attrs["status"] == "failed" and "blew up" in ds.attrs["error"]
    assert np.array_equal(ds["poincare_x"].values[0], poi["x1"])
    assert np.array_equal(ds["tau"].values, col["tau"])


def test_compare_gear_pair(tmp_path, capsys):
    out = tmp_path / "cmp"
    code, stdout, err = run(["compare", *GEAR, "--omega", "0.3", "--out", out], capsys)
    assert code == 0, err
    assert {"compare.png", "compare.json", "compare.csv", "config.toml", "run.json"} <= {
        p.name for p in out.iterdir()}
    rec = json.loads((out / "compare.json").read_text())
    diff = rec["max_relative_difference"]
    assert set(diff) == {"x1", "x2", "overall"}
    assert diff["overall"] == max(diff["x1"], diff["x2"]) < 1e-3  # measured 2.5e-5
    assert rec["hb_wall_time_s"] > 0 and rec["newmark_wall_time_s"] > 0
    assert rec["newmark_compile_excluded"] is True and rec["blas_threads"] == 1
    assert rec["newmark_converged"] is True and 3 <= rec["newmark_periods_to_settle"] < 100
    assert rec["harmonics"] == 15 and rec["hb"]["converged"] is True
    assert rec["steps_per_period"] == rec["newmark"]["steps_per_period"] >= 800
    assert rec["impact"][0]["ihbm"] == rec["impact"][0]["newmark"] == "double_sided"
    assert rec["parameters"]["gear"]["f0"] == 0.0 and rec["omega_base"] == pytest.approx(6.0)
    assert rec["newmark"]["tol"] == 1e-8
    header, col = read_csv(out / "compare.csv")
    assert header[:3] == ["tau", "x1_ihbm", "x1_newmark"]
    assert col["tau"].size == rec["steps_per_period"]
    assert np.max(np.abs(col["x1_ihbm"] - col["x1_newmark"])) / np.ptp(col["x1_ihbm"]) \
        == pytest.approx(diff["x1"])
    assert "max |Newmark - IHBM|" in stdout


def test_compare_bad_tolerance_is_exit_2(tmp_path, capsys):
    code, _, err = run(["compare", *GEAR, "--omega", "0.3", "--tol", "0", "--out",
                        tmp_path / "c"], capsys)
    assert code == 2 and "--tol" in err and not (tmp_path / "c").exists()


def test_simulate_exact_records_the_newmark_grid_exactly(tmp_path, capsys):
    """--method exact writes the files of the other methods on the same default grid; its
    samples are the exact flow (against the reference integrator at tight tolerance) and
    Newmark differs from them by its step error."""
    from geardyn.integrate import ReferenceOptions, simulate

    out_e, out_n = tmp_path / "e", tmp_path / "n"
    base = ["simulate", *GEAR, "--omega", "0.3", "--periods", "3", "--transient", "2"]
    code, _, err = run([*base, "--method", "exact", "--out", out_e], capsys)
    assert code == 0, err
    assert run([*base, "--out", out_n], capsys)[0] == 0
    he, ce = read_csv(out_e / "timeseries.csv")
    hn, cn = read_csv(out_n / "timeseries.csv")
    assert he == hn == GEAR_COLUMNS and np.array_equal(ce["tau"], cn["tau"])
    gs = g.GearPair(f0=0.0).to_system()
    W = gs.base_frequency(0.3)
    ds = read_netcdf(out_e / "timeseries.nc")
    nsp, stride = int(ds.attrs["steps_per_period"]), int(ds.attrs["record_every"])
    ref = simulate(gs.system, W, 3, method="reference", transient_periods=2,
                   steps_per_period=nsp, record_every=stride,
                   options=ReferenceOptions(rtol=1e-12, atol=1e-13))
    ptp = np.ptp(ref.x[0])
    assert np.max(np.abs(ce["x1"] - ref.x[0])) < 1e-8 * ptp
    assert 1e-8 * ptp < np.max(np.abs(cn["x1"] - ref.x[0])) < 1e-3 * ptp
