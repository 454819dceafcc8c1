"""``geardyn frc`` end to end, in process: files, columns, special points, families, resume."""

from __future__ import annotations

import csv
import json

import pytest

from geardyn.cli.main import main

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
    (["--from", "0.5", "--to", "0.5"], "--to"),
    (["--from", "-1", "--to", "0.5"], "--from"),
    (["--param", "c0", "--from", "0.5", "--to", "1"], "--omega"),
    (["--param", "nonsense", "--omega", "1", "--from", "0.5", "--to", "1"], "nonsense"),
    (["--family", "c0=a,b", "--from", "0.5", "--to", "1"], "family"),
])
def test_frc_bad_input_exits_2_and_writes_nothing(tmp_path, capsys, argv, needle):
    out = tmp_path / "bad"
    code = main(["frc", "--preset", "table1", *argv, "--out", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert len(err) == 1 and needle in err[0]
    assert not out.exists()


def test_frc_resume_skips_finished_curves(tmp_path, capsys):
    out = tmp_path / "res"
    argv = ["frc", "--preset", "table1", "--set", "f0=0", "--from", "0.1", "--to", "0.4",
            "--family", "e0=0.3,1", "--harmonics", "6", "--no-stability", "--out", str(out)]
    assert main(argv) == 0
    first = (out / "frc.csv").read_text()
    ck = json.loads((out / "frc.checkpoint.json").read_text())
    assert len(ck["curves"]) == 2
    # simulate an interruption after the first curve: drop the second from the checkpoint
    ck["curves"] = ck["curves"][:1]
    marker = ck["curves"][0]["rows"][0]
    marker["amplitude"] = 12345.0  # a finished curve is reused, not recomputed
    (out / "frc.checkpoint.json").write_text(json.dumps(ck))
    (out / "frc.csv").unlink()
    assert main(argv) == 0
    again = read_csv(out / "frc.csv")
    assert float(again[0]["amplitude"]) == 12345.0
    assert len(again) == len(first.strip().splitlines()) - 1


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
