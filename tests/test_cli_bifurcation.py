"""``geardyn bifurcation`` and ``geardyn basins``: the output contract, bad input (exit 2),
numerical failure (exit 3), and a run killed with SIGKILL part-way that, rerun, skips its
finished chunks and produces the same files as an uninterrupted run."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from geardyn.cli.main import main
from geardyn.io.store import read_netcdf
from oscillators import OSC_TOML

FINAL = ("poincare.csv", "motion.csv", "regimes.json", "regimes.txt", "bifurcation.nc",
         "bifurcation.png", "config.toml")


@pytest.fixture()
def config(tmp_path: Path) -> str:
    p = tmp_path / "osc.toml"
    p.write_text(OSC_TOML)
    return str(p)


def read_csv(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def test_bifurcation_writes_the_contract(config, tmp_path, capsys):
    out = tmp_path / "up"
    rc = main(["bifurcation", "--config", config, "--param", "omega", "--from", "0.45",
               "--to", "0.52", "--steps", "8", "--mode", "up", "--jobs", "1", "--out",
               str(out)])
    assert rc == 0
    poincare = read_csv(out / "poincare.csv")
    assert list(poincare[0]) == ["param", "run", "q", "dq"] and len(poincare) == 8 * 100
    motion = read_csv(out / "motion.csv")
    assert list(motion[0])[:6] == ["param", "run", "motion", "period", "lyapunov", "impact"]
    by = {round(float(r["param"]), 3): r for r in motion}
    assert by[0.45]["motion"] == "periodic" and by[0.45]["period"] == "1"
    assert by[0.52]["period"] == "2" and float(by[0.52]["lyapunov"]) < 0
    assert all(r["motion"] in ("periodic", "quasi-periodic", "chaotic") for r in motion)
    assert all(r["period"] == "" for r in motion if r["motion"] != "periodic")
    regimes = json.loads((out / "regimes.json").read_text())
    assert regimes["parameter"] == "omega"
    assert any(r["label"] == "period-2" for r in regimes["motion"])
    assert "period-2 for 0.51 <= omega <= 0.52" in (out / "regimes.txt").read_text()
    ds = read_netcdf(out / "bifurcation.nc")
    assert ds["q"].shape == (8, 1, 100) and ds["motion"].attrs["flag_meanings"].startswith(
        "periodic")
    assert np.array_equal(ds["q"].values[:, 0, :].ravel(),
                          np.array([float(r["q"]) for r in poincare]))
    assert json.loads(ds.attrs["sweep"])["mode"] == "up"
    assert (out / "bifurcation.png").read_bytes()[:4] == b"\x89PNG"
    manifest = json.loads((out / "run.json").read_text())
    assert manifest["status"] == "complete" and manifest["chunks"]["total"] == 8
    assert "period-2" in capsys.readouterr().out


def test_gear_pair_sweep_of_a_named_parameter(tmp_path):
    out = tmp_path / "c0"
    rc = main(["bifurcation", "--preset", "table1", "--set", "f0=0", "--param", "c0", "--from",
               "0.5", "--to", "2", "--steps", "2", "--omega", "0.3", "--transient", "40",
               "--record", "8", "--jobs", "1", "--runs", "2", "--out", str(out)])
    assert rc == 0
    motion = read_csv(out / "motion.csv")
    assert [(r["param"], r["run"]) for r in motion] == [("0.5", "0"), ("0.5", "1"),
                                                        ("2.0", "0"), ("2.0", "1")]
    ds = read_netcdf(out / "bifurcation.nc")
    assert ds["param"].attrs["long_name"] == "c0"
    assert json.loads(ds.attrs["parameters"])["gear"]["c0"] == 1.0  # the base; c0 is swept


@pytest.mark.parametrize("argv, message", [
    (["--param", "foo", "--from", "0", "--to", "1", "--steps", "3", "--omega", "1"],
     "not omega or a key path"),
    (["--param", "omega", "--from", "-1", "--to", "1", "--steps", "3"], "omega"),
    (["--param", "omega", "--from", "0.4", "--to", "0.5", "--steps", "1"], "--steps 1"),
    (["--param", "omega", "--from", "0.4", "--to", "0.5", "--steps", "2", "--omega", "1"],
     "not used with --param omega"),
    (["--param", "system.damping[1][1]", "--from", "0", "--to", "1", "--steps", "2"],
     "--omega: required"),
    (["--param", "omega", "--from", "0.4", "--to", "0.5", "--steps", "2", "--jobs", "2",
      "--scheduler", "tcp://127.0.0.1:9"], "exclude each other"),
    (["--param", "omega", "--from", "0.4", "--to", "0.5", "--steps", "2", "--record", "2"],
     "--record"),
    (["--param", "omega", "--from", "0.4", "--to", "0.5", "--steps", "x"], "integer"),
    (["--param", "omega", "--from", "0.4", "--to", "0.5", "--steps", "2", "--settle-tol",
      "1e-3"], "--settle-tol: must be a number in [0, 1e-6]"),
])
def test_bad_input_exits_2_with_one_line(config, tmp_path, capsys, argv, message):
    out = tmp_path / "bad"
    assert main(["bifurcation", "--config", config, *argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and err.startswith("geardyn: error:") and message in err
    assert not out.exists()


def test_bad_gear_values_exit_2(tmp_path, capsys):
    out = tmp_path / "bad"
    for argv, message in ((["--param", "c0", "--from", "-1", "--to", "1"], "c0"),
                          (["--param", "z1", "--from", "10", "--to", "11"], "integer"),
                          (["--param", "c0", "--from", "0", "--to", "1"], "--omega")):
        extra = ["--omega", "0.3"] if argv[1] != "c0" or argv[3] != "0" else []
        rc = main(["bifurcation", "--preset", "table1", *argv, "--steps", "3", *extra,
                   "--out", str(out)])
        err = capsys.readouterr().err.strip()
        assert rc == 2 and "\n" not in err and message in err
    assert not out.exists()


def test_numerical_failure_exits_3_and_keeps_finished_chunks(config, tmp_path, capsys):
    out = tmp_path / "blowup"
    rc = main(["bifurcation", "--config", config, "--param", "system.damping[1][1]", "--from",
               "0.1", "--to", "-1", "--steps", "2", "--omega", "1", "--chunk-size", "1",
               "--jobs", "1", "--transient", "200", "--record", "10", "--out", str(out)])
    err = capsys.readouterr().err.strip()
    assert rc == 3 and err.startswith("geardyn: numerical failure:") and "\n" not in err
    assert len(list((out / "chunks").glob("*.npz"))) == 1
    assert json.loads((out / "run.json").read_text())["status"] == "failed"


def sweep_args(config: str, out: Path, jobs: int = 2) -> list[str]:
    # 12 values at a fine step, one value per chunk: a second or two on 2 workers
    return ["bifurcation", "--config", config, "--param", "omega", "--from", "0.44", "--to",
            "0.55", "--steps", "12", "--runs", "2", "--steps-per-period", "6400",
            "--transient", "200", "--record", "40", "--chunk-size", "1", "--jobs", str(jobs),
            "--out", str(out)]


def test_killed_run_resumes_without_recomputing_finished_chunks(config, tmp_path):
    killed = tmp_path / "killed"
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen([sys.executable, "-m", "geardyn.cli.main",
                             *sweep_args(config, killed)], env=env, start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    chunks = killed / "chunks"
    deadline = time.monotonic() + 120
    try:
        while time.monotonic() < deadline and proc.poll() is None:
            if chunks.is_dir() and len(list(chunks.glob("*.npz"))) >= 3:
                break
            time.sleep(0.02)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)  # the CLI, its forkserver and its workers
        proc.wait()
    assert proc.returncode == -signal.SIGKILL, proc.stderr.read().decode()
    done = {p.name: (p.stat().st_mtime_ns, p.stat().st_ino) for p in chunks.glob("*.npz")}
    assert 3 <= len(done) < 12 and not (killed / "motion.csv").exists()
    assert json.loads((killed / "run.json").read_text())["status"] == "running"

    assert main(sweep_args(config, killed)) == 0  # the same command again
    after = {p.name: (p.stat().st_mtime_ns, p.stat().st_ino) for p in chunks.glob("*.npz")}
    assert len(after) == 12 and all(after[k] == v for k, v in done.items())
    manifest = json.loads((killed / "run.json").read_text())
    assert manifest["resumed"] and manifest["status"] == "complete"
    assert manifest["computed_chunks"] == 12 - len(done)

    fresh = tmp_path / "fresh"  # uninterrupted, and in this process instead of 2 workers
    assert main(sweep_args(config, fresh, jobs=1)) == 0
    same_outputs(killed, fresh)
    # and once more on a finished folder: nothing computed, identical files
    assert main(sweep_args(config, fresh, jobs=1)) == 0
    assert json.loads((fresh / "run.json").read_text())["computed_chunks"] == 0
    same_outputs(killed, fresh)


def same_outputs(a: Path, b: Path, names=FINAL) -> None:
    """Every final file byte for byte; a netCDF dataset too, except the command line it
    records (``--jobs 2`` vs ``--jobs 1``), which must be the run's own."""
    for name in names:
        if not name.endswith(".nc"):
            assert (a / name).read_bytes() == (b / name).read_bytes(), name
            continue
        da, db = read_netcdf(a / name), read_netcdf(b / name)
        for d, folder in ((da, a), (db, b)):
            manifest = json.loads((folder / "run.json").read_text())
            assert d.attrs.pop("command_line") == manifest["command_line"]
        assert da.identical(db), name


def test_basins_cli(config, tmp_path, capsys):
    out = tmp_path / "basins"
    rc = main(["basins", "--config", config, "--omega", "0.52", "--grid", "5x3", "--x-range",
               "1.2,2.8", "--v-range=-0.2,0.2", "--transient", "200", "--record", "40",
               "--jobs", "1", "--out", str(out)])
    assert rc == 0
    rows = read_csv(out / "basins.csv")
    assert list(rows[0])[:5] == ["x0", "v0", "attractor", "motion", "period"] and len(rows) == 15
    assert {r["motion"] for r in rows} == {"periodic"}
    assert float(rows[0]["x0"]) == 1.2 and float(rows[0]["v0"]) == -0.2
    summary = json.loads((out / "attractors.json").read_text())
    assert {a["label"] for a in summary["attractors"]} <= {"period-1", "period-2"}
    assert any(not m["stable"] for m in summary["hb"])
    assert (out / "basins.png").read_bytes()[:4] == b"\x89PNG"
    assert read_netcdf(out / "basins.nc")["attractor"].shape == (3, 5)
    assert "HB (static)" in capsys.readouterr().out
    capsys.readouterr()
    assert main(["basins", "--config", config, "--omega", "0.52", "--x-range", "2,1",
                 "--out", str(tmp_path / "b2")]) == 2
    assert "--x-range" in capsys.readouterr().err
    assert main(["basins", "--config", config, "--omega", "0.52", "--dof", "2",
                 "--out", str(tmp_path / "b3")]) == 2
    assert "--dof: must be between 1 and 1 (got 2)" in capsys.readouterr().err


def test_hb_overlay_passes_through_the_period_one_poincare_points(tmp_path):
    """--hb: the continued HB branch, sampled at the Poincare phase, goes through the
    points the time integration settles on (paper preset, a range past the jump where the
    period-1 branch is single-valued and stable)."""
    out = tmp_path / "hb"
    assert main(["bifurcation", "--preset", "paper", "--param", "omega", "--from", "0.36",
                 "--to", "0.40", "--steps", "5", "--transient", "200", "--record", "8",
                 "--jobs", "1", "--hb", "--out", str(out)]) == 0
    hb = list(csv.DictReader(open(out / "hb.csv", newline="")))
    assert hb and all(r["stable"] == "1" for r in hb)
    hx = np.array([float(r["param"]) for r in hb])
    hq = np.array([float(r["q"]) for r in hb])
    order = np.argsort(hx)
    assert np.all(np.diff(hx[order]) > 0)  # single-valued here: no fold in the range
    pts = list(csv.DictReader(open(out / "poincare.csv", newline="")))
    motion = list(csv.DictReader(open(out / "motion.csv", newline="")))
    assert all(m["motion"] == "periodic" and m["period"] == "1" for m in motion)
    for p in pts:
        w, q = float(p["param"]), float(p["q"])
        # q = x1 - x2 swings by about +-0.5 over a period: a wrong phase would be far off;
        # 15 harmonics and linear interpolation between continuation points give ~4e-6
        assert abs(np.interp(w, hx[order], hq[order]) - q) < 1e-4, (w, q)
    assert main(["plot", str(out)]) == 0  # the overlay is redrawn from hb.csv
