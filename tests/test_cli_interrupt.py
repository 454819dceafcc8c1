"""Interrupted sweeps (``bifurcation``, ``basins``) leave valid partial results and resume.

Each test launches the CLI in a subprocess with two local workers, waits until some chunks
exist in ``DIR/chunks``, stops it (SIGKILL, SIGTERM to the CLI alone, or SIGINT to the whole
process group as Ctrl-C does), checks what is left, reruns the same command on the same
folder and asserts that (a) the final CSV files equal, byte for byte, those of an
uninterrupted run in this process (``--jobs 1``) and (b) the finished chunks were not
recomputed (same mtime and inode, and the manifest's ``computed_chunks``).

The same module checks that the results do not depend on the executor: ``--jobs 1``,
``--jobs 2`` and a Dask cluster (``--scheduler``) give identical CSV files.
"""

from __future__ import annotations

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
from geardyn.sweeps.store import ChunkStore
from oscillators import OSC_TOML

#: per command: the final CSV files and the arguments (a second or two on 2 workers, one
#: value or grid row per chunk so that a signal lands between chunks)
SWEEPS = {
    "bifurcation": (("poincare.csv", "motion.csv"),
                    ["--param", "omega", "--from", "0.44", "--to", "0.55", "--steps", "12",
                     "--runs", "2"]),
    "basins": (("basins.csv",),
               ["--omega", "0.52", "--grid", "2x12", "--x-range", "1.2,2.8",
                "--v-range=-0.2,0.2", "--no-hb"]),
}
TOTAL_CHUNKS = 12
COMMON = ["--steps-per-period", "6400", "--transient", "200", "--record", "40",
          "--chunk-size", "1"]


@pytest.fixture(scope="module")
def work(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("interrupt")
    (d / "osc.toml").write_text(OSC_TOML)
    return d


def argv(command: str, work: Path, out: Path, *executor: str) -> list[str]:
    return [command, "--config", str(work / "osc.toml"), *SWEEPS[command][1], *COMMON,
            *(executor or ("--jobs", "2")), "--out", str(out)]


_REFERENCE: dict[str, Path] = {}


def reference(command: str, work: Path) -> Path:
    """The uninterrupted run in this process (computed once per module)."""
    if command not in _REFERENCE:
        out = work / f"reference-{command}"
        assert main(argv(command, work, out, "--jobs", "1")) == 0
        _REFERENCE[command] = out
    return _REFERENCE[command]


def chunk_files(out: Path) -> dict[str, tuple[int, int]]:
    return {p.name: (p.stat().st_mtime_ns, p.stat().st_ino)
            for p in (out / "chunks").glob("*.npz")}


def launch_and_stop(args: list[str], out: Path, how: str, at_least: int = 2
                    ) -> subprocess.CompletedProcess:
    """Run the CLI, stop it once ``at_least`` chunks exist, return its outcome."""
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen([sys.executable, "-m", "geardyn.cli.main", *args], env=env,
                            start_new_session=True, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE)
    chunks = out / "chunks"
    deadline = time.monotonic() + 120
    try:
        while time.monotonic() < deadline and proc.poll() is None:
            if chunks.is_dir() and len(list(chunks.glob("*.npz"))) >= at_least:
                break
            time.sleep(0.01)
        if how == "SIGKILL":  # the CLI, its forkserver and its workers at once
            os.killpg(proc.pid, signal.SIGKILL)
        elif how == "SIGINT":  # Ctrl-C: the whole foreground process group
            os.killpg(proc.pid, signal.SIGINT)
        else:  # kill PID: the CLI alone, which must stop its workers itself
            os.kill(proc.pid, signal.SIGTERM)
        stdout, stderr = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    with_children_gone(proc.pid)
    return subprocess.CompletedProcess(args, proc.returncode, stdout.decode(), stderr.decode())


def with_children_gone(pgid: int, timeout: float = 10.0) -> None:
    """The interrupted CLI leaves no worker behind (its process group empties)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            os.killpg(pgid, 0)
        except ProcessLookupError:
            return
        time.sleep(0.05)
    os.killpg(pgid, signal.SIGKILL)
    pytest.fail("worker processes survived the interrupted run")


@pytest.mark.parametrize("command,how", [("basins", "SIGKILL"), ("bifurcation", "SIGTERM"),
                                         ("basins", "SIGINT")])
def test_interrupted_sweep_keeps_valid_chunks_and_resumes(work, command, how):
    out = work / f"{command}-{how}"
    args = argv(command, work, out)
    done = launch_and_stop(args, out, how)
    status = json.loads((out / "run.json").read_text())
    if how == "SIGKILL":
        assert done.returncode == -signal.SIGKILL
        assert status["status"] == "running"
    else:
        signum = signal.SIGTERM if how == "SIGTERM" else signal.SIGINT
        assert done.returncode == 128 + signum, done.stderr
        lines = done.stderr.splitlines()
        # a clean exit: one line, no traceback (neither from the CLI nor from a worker)
        assert len(lines) == 1 and "Traceback" not in done.stderr, done.stderr
        assert lines[0].startswith(f"geardyn: error: interrupted ({how})"), done.stderr
        assert f"of {TOTAL_CHUNKS} chunks saved" in lines[0] and "resume" in lines[0]
        assert status["status"] == "interrupted" and how in status["error"]
    finished = chunk_files(out)
    assert 2 <= len(finished) < TOTAL_CHUNKS, (done.stderr, sorted(finished))
    # every chunk left behind is whole and belongs to this sweep (no temporary files either)
    store = ChunkStore(out, status["fingerprint"])
    for key in store.keys():
        arrays, meta = store.load(key)
        assert meta["key"] == key and all(np.all(np.isfinite(a)) or a.dtype.kind != "f"
                                          for a in arrays.values())
    assert not [p for p in (out / "chunks").iterdir() if p.suffix != ".npz"]
    assert not any((out / name).exists() for name in SWEEPS[command][0])

    assert main(args) == 0  # the same command again, on the same folder
    after = chunk_files(out)
    assert len(after) == TOTAL_CHUNKS
    assert all(after[name] == stamp for name, stamp in finished.items())  # not recomputed
    manifest = json.loads((out / "run.json").read_text())
    assert manifest["status"] == "complete" and manifest["resumed"]
    assert manifest["computed_chunks"] == TOTAL_CHUNKS - len(finished)
    ref = reference(command, work)
    for name in SWEEPS[command][0]:
        assert (out / name).read_bytes() == (ref / name).read_bytes(), name


@pytest.mark.parametrize("command", list(SWEEPS))
def test_results_do_not_depend_on_the_number_of_workers(work, command):
    out = work / f"{command}-jobs2"
    assert main(argv(command, work, out, "--jobs", "2")) == 0
    ref = reference(command, work)
    for name in SWEEPS[command][0]:
        assert (out / name).read_bytes() == (ref / name).read_bytes(), name


def test_results_on_a_dask_cluster_equal_the_local_ones(work, capsys):
    from distributed import LocalCluster

    command = "bifurcation"
    out = work / "bifurcation-dask"
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=False,
                      dashboard_address=None) as cluster:
        assert main(argv(command, work, out, "--scheduler", cluster.scheduler_address)) == 0
    assert "Dask cluster at" in capsys.readouterr().out
    assert json.loads((out / "run.json").read_text())["executor"].startswith("Dask cluster")
    ref = reference(command, work)
    for name in SWEEPS[command][0]:
        assert (out / name).read_bytes() == (ref / name).read_bytes(), name


def test_a_folder_of_another_run_is_not_overwritten_without_force(work, capsys):
    ref = reference("bifurcation", work)
    before = {p.name: p.read_bytes() for p in ref.iterdir() if p.is_file()}
    other = argv("basins", work, ref, "--jobs", "1")
    capsys.readouterr()
    assert main(other) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "holds a different run" in err[0] and "--force" in err[0]
    assert {p.name: p.read_bytes() for p in ref.iterdir() if p.is_file()} == before
    # the same sweep with other settings is another run too
    changed = [a if a != "0.55" else "0.56" for a in argv("bifurcation", work, ref, "--jobs", "1")]
    assert main(changed) == 2 and "holds a different run" in capsys.readouterr().err
