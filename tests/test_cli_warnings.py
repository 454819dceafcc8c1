"""Risky settings run but say so: one ``geardyn: warning:`` line on stderr each (too few
harmonics for the mesh, too few AFT samples for the harmonics, an undamped system); settings
that cannot work are usage errors (exit status 2) before anything is written."""

from __future__ import annotations

import pytest

from geardyn.cli.main import main

UNDAMPED = ["--set", "ct1=0", "--set", "ct2=0", "--set", "cm=0"]


def warnings_of(capsys):
    err = capsys.readouterr().err
    assert "Traceback" not in err
    lines = err.splitlines()
    assert all(line.startswith("geardyn: warning: ") for line in lines), err
    return [line.removeprefix("geardyn: warning: ") for line in lines]


@pytest.mark.parametrize("extra,expected", [
    ([], []),  # the defaults are not risky
    (["--harmonics", "30"], ["harmonics: 30 harmonics hold only 1.5 harmonic(s) of the mesh"]),
    (UNDAMPED, ["damping: the system is undamped (ct1 = ct2 = cm = 0)"]),
    (["--set", "f0=0", "--harmonics", "12", "--method", "aft", "--set",
      "solver.aft_samples=64"], ["solver.aft_samples: 64 AFT samples per period are too few "
                                 "for 12 harmonics"]),
    ([*UNDAMPED, "--harmonics", "20"], ["damping:", "harmonics: 20 harmonics"]),
])
def test_check_warns_once_per_risky_setting(capsys, extra, expected):
    assert main(["check", "--preset", "table1", *extra]) == 0
    found = warnings_of(capsys)
    assert len(found) == len(expected), found
    for line, start in zip(found, expected, strict=True):
        assert line.startswith(start), found


def test_generic_system_with_too_few_harmonics_warns(tmp_path, capsys):
    cfg = tmp_path / "s.toml"
    cfg.write_text("[system]\nmass = [[1.0]]\ndamping = [[0.1]]\nstiffness = [[1.0]]\n"
                   "[[system.forcing]]\ndof = 1\nharmonic = 3\ncos = 0.5\n")
    assert main(["check", str(cfg), "--harmonics", "2"]) == 0
    assert warnings_of(capsys) == ["harmonics: 2 harmonics cannot represent excitation "
                                   "harmonic 3 of W; use --harmonics 3 or more"]


def test_aft_samples_below_nyquist_is_a_usage_error_and_writes_nothing(tmp_path, capsys):
    out = tmp_path / "out"
    rc = main(["solve", "--preset", "table1", "--set", "f0=0", "--omega", "0.3", "--harmonics",
               "10", "--method", "aft", "--set", "solver.aft_samples=12", "--out", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "aft_samples: must be >= 2*harmonics+1 = 21" in err[0]
    assert not out.exists()


def test_undamped_time_integration_warns_and_still_runs(tmp_path, capsys):
    out = tmp_path / "sim"
    assert main(["simulate", "--preset", "table1", "--set", "f0=0", *UNDAMPED, "--omega", "0.3",
                 "--periods", "2", "--steps-per-period", "100", "--out", str(out)]) == 0
    found = warnings_of(capsys)
    assert len(found) == 1 and found[0].startswith("damping: the system is undamped")
    assert (out / "timeseries.csv").is_file()


@pytest.mark.parametrize("solver,expected", [
    ("shooting", ["--method aft: selects the harmonic-balance dead-zone projection; "
                  "--solver shooting integrates the exact flow and does not use it"]),
    ("hb", []),
])
def test_method_with_shooting_warns_that_it_is_unused(tmp_path, capsys, solver, expected):
    assert main(["solve", "--preset", "paper", "--omega", "0.3", "--solver", solver,
                 "--method", "aft", "--out", str(tmp_path / "s")]) == 0
    assert warnings_of(capsys) == expected
