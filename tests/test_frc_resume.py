"""Within-curve checkpointing of ``geardyn frc``: every continuation point is journaled as
it is found; a run killed (SIGKILL) in the middle of a curve resumes from its last saved point
without recomputing the finished ones and writes the same ``frc.csv`` (byte for byte) as an
uninterrupted run; Ctrl-C / SIGTERM stop cleanly with the finished points in ``frc.csv``."""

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
from geardyn.continuation.frc import frequency_response
from geardyn.continuation.journal import Journal, state_record
from oscillators import OSC_TOML as PD_SYSTEM

PAPER = ["frc", "--preset", "paper", "--from", "0.1", "--to", "0.6"]



def read_rows(path: Path) -> list[dict]:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def journal_points(path: Path) -> list[dict]:
    return [r for r in Journal(path).load() if "state" in r]


def start(argv: list[str]) -> subprocess.Popen:
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    return subprocess.Popen([sys.executable, "-m", "geardyn.cli.main", *argv], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)


def wait_for(proc: subprocess.Popen, journal: Path, ready, timeout: float = 120) -> None:
    """Poll the journal until ``ready(bytes)``; fail if the run ends first."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            pytest.fail(f"the run ended (status {proc.returncode}) before it was stopped: "
                        f"{proc.stderr.read().decode()}")
        try:
            data = journal.read_bytes()
        except FileNotFoundError:
            data = b""
        if ready(data):
            return
        time.sleep(0.002)
    pytest.fail("timed out waiting for the journal")


def points_json_without_provenance(path: Path) -> dict:
    d = json.loads(path.read_text())
    d.pop("command_line")
    return d


@pytest.mark.parametrize("case", ["period1", "period2"])
def test_sigkill_mid_curve_resumes_from_the_last_saved_point(tmp_path, case):
    if case == "period1":
        argv = PAPER

        def ready(data):  # well into the curve (236 points)
            return data.count(b"\n") >= 60
    else:  # killed while the period-2 branch is traced, after the period-1 branch ended
        cfg = tmp_path / "pd.toml"
        cfg.write_text(PD_SYSTEM)
        argv = ["frc", "--config", str(cfg), "--from", "0.45", "--to", "0.7",
                "--harmonics", "16", "--period-doubling"]

        def ready(data):
            return data.count(b'"b":"0:pd0","state"') >= 3
    killed = tmp_path / "killed"
    journal = killed / "frc.journal.jsonl"
    proc = start([*argv, "--out", str(killed)])
    try:
        wait_for(proc, journal, ready)
    finally:
        proc.kill()
        proc.wait()
    assert proc.returncode == -signal.SIGKILL
    assert not (killed / "frc.csv").exists()
    saved = journal_points(journal)
    assert len(saved) >= 3

    assert main([*argv, "--out", str(killed)]) == 0  # the same command again
    manifest = json.loads((killed / "run.json").read_text())
    assert manifest["status"] == "complete" and manifest["resumed"]
    rows = read_rows(killed / "frc.csv")
    # finished points are reused, not recomputed
    assert manifest["restored_points"] == len(saved)
    assert manifest["computed_points"] == len(rows) - len(saved) > 0
    assert not journal.exists()  # removed once complete

    fresh = tmp_path / "fresh"
    assert main([*argv, "--out", str(fresh)]) == 0
    assert (killed / "frc.csv").read_bytes() == (fresh / "frc.csv").read_bytes()
    assert (points_json_without_provenance(killed / "points.json")
            == points_json_without_provenance(fresh / "points.json"))
    if case == "period2":
        assert {r["period"] for r in rows} == {"1", "2"}
    # the saved rows are exactly the first rows of the final curve
    assert len(rows) > len(saved)
    for rec, row in zip(saved, rows, strict=False):
        assert float(row["omega"]) == rec["row"]["omega"]
        assert float(row["amplitude"]) == rec["row"]["amplitude"]


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_sigterm_and_ctrl_c_stop_cleanly_with_the_finished_points(tmp_path, sig):
    out = tmp_path / "stopped"
    journal = out / "frc.journal.jsonl"
    proc = start([*PAPER, "--out", str(out)])
    try:
        wait_for(proc, journal, lambda data: data.count(b"\n") >= 41)  # header + 40
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    err = err.decode()
    assert proc.returncode == 128 + sig, err
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "interrupted" in lines[0] and "resume" in lines[0], err
    rows = read_rows(out / "frc.csv")
    saved = journal_points(journal)
    assert len(rows) == len(saved) >= 40
    assert [float(r["omega"]) for r in rows] == [s["row"]["omega"] for s in saved]
    points = json.loads((out / "points.json").read_text())
    assert points["interrupted"] is True
    manifest = json.loads((out / "run.json").read_text())
    assert manifest["status"] == "interrupted" and manifest["points"] == len(rows)

    assert main([*PAPER, "--out", str(out)]) == 0  # resumes
    fresh = tmp_path / "fresh"
    assert main([*PAPER, "--out", str(fresh)]) == 0
    assert (out / "frc.csv").read_bytes() == (fresh / "frc.csv").read_bytes()
    # the rows written at the interruption are unchanged in the final file
    final = read_rows(out / "frc.csv")
    assert final[: len(rows)] == rows


def test_library_resume_takes_the_same_steps():
    import geardyn as g

    gs = g.preset("paper").to_system()
    Wa, Wb = gs.base_frequency(0.2), gs.base_frequency(0.45)
    records: list[dict] = []
    n_special = [0]

    def save(cont, p):
        records.append(json.loads(json.dumps(state_record(cont, p, n_special[0]))))
        n_special[0] = len(cont.special_points)

    full = frequency_response(gs.system, Wa, Wb, 12, on_state=save)
    assert len(full.special_points) >= 2 and len(records) == len(full.points)
    k = next(i for i, r in enumerate(records) if r["special"]) + 3  # past a special point
    resume = {"points": [r["point"] for r in records[:k]],
              "special_points": [s for r in records[:k] for s in r["special"]],
              "next_ds": records[k - 1]["next_ds"], "stop_reason": None}
    new: list = []
    again = frequency_response(gs.system, Wa, Wb, 12, resume=resume,
                               on_point=new.append)
    assert len(new) == len(full.points) - k  # only the points after the saved ones
    assert len(again.points) == len(full.points)
    for a, b in zip(full.points, again.points, strict=True):
        assert a.lam == b.lam and np.array_equal(a.A, b.A)
        assert np.array_equal(a.tangent, b.tangent)
        assert a.stability.max_modulus == b.stability.max_modulus
    assert [s.as_dict() for s in full.special_points] == \
        [s.as_dict() for s in again.special_points]
    assert again.stop_reason == full.stop_reason


def test_journal_drops_a_torn_last_line(tmp_path):
    j = Journal(tmp_path / "j.jsonl")
    j.append({"a": 1})
    j.append({"b": [0.1, 1e-300]})
    j.close()
    with open(j.path, "ab") as fh:
        fh.write(b'{"c": [1, 2')  # killed in the middle of a write
    assert Journal(j.path).load() == [{"a": 1}, {"b": [0.1, 1e-300]}]
    assert j.path.read_bytes().endswith(b"]}\n")  # the torn tail is cut off
    j2 = Journal(j.path)
    j2.append({"d": 2})
    j2.close()
    assert [list(r)[0] for r in Journal(j.path).load()] == ["a", "b", "d"]
