"""Faults of a real Dask cluster over TCP (a ``dask scheduler`` and ``dask worker``
processes on loopback), driven through the command line as a user would: a killed worker
is survived with identical results; a killed scheduler ends the run with one line naming
the address and exit status 4, and a rerun on a new cluster resumes from the saved chunks
and writes the same results as an uninterrupted run."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytest.importorskip("distributed")

#: an up-sweep with two chains: sequential enough (200 values one after the other) that the
#: cluster can be hit in the middle of it
SWEEP = ["bifurcation", "--preset", "paper", "--param", "omega", "--from", "0.2", "--to",
         "0.5", "--steps", "120", "--transient", "300", "--record", "40", "--mode", "up",
         "--runs", "2", "--no-progress"]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class Cluster:
    """A scheduler and ``n`` single-threaded worker processes on loopback."""

    def __init__(self, workdir: Path, n: int = 2) -> None:
        self.address = f"tcp://127.0.0.1:{free_port()}"
        port = self.address.rsplit(":", 1)[1]
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        dask = [sys.executable, "-m", "distributed.cli.dask_scheduler"]
        self.scheduler = subprocess.Popen(
            [*dask, "--host", "127.0.0.1", "--port", port, "--no-dashboard"], env=env,
            cwd=workdir, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        self.workers = [subprocess.Popen(
            [sys.executable, "-m", "distributed.cli.dask_worker", self.address,
             "--nthreads", "1", "--no-dashboard", "--memory-limit", "0", "--no-nanny"],
            env=env, cwd=workdir, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            for _ in range(n)]
        self._wait_for_workers(n)

    def _wait_for_workers(self, n: int, timeout: float = 60.0) -> None:
        from distributed import Client

        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            try:
                with Client(self.address, timeout="5s", set_as_default=False) as c:
                    if len(c.scheduler_info()["workers"]) >= n:
                        return
            except (OSError, TimeoutError):
                pass
            time.sleep(0.5)
        self.close()
        pytest.fail("the Dask cluster did not come up")

    def close(self) -> None:
        for p in [*self.workers, self.scheduler]:
            if p.poll() is None:
                p.kill()
            p.wait()


def start(argv: list[str]) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "geardyn.cli.main", *argv],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            env=dict(os.environ, PYTHONUNBUFFERED="1"))


def wait_for_chunks(proc: subprocess.Popen, folder: Path, n: int, timeout: float = 120) -> int:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        done = len(list((folder / "chunks").glob("*.npz"))) if (folder / "chunks").is_dir() \
            else 0
        if done >= n:
            return done
        if proc.poll() is not None:
            pytest.fail(f"the sweep ended before it was disturbed: {proc.stderr.read()!r}")
        time.sleep(0.05)
    pytest.fail("timed out waiting for chunks")


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> Path:
    """The same sweep in this process (the results do not depend on the executor)."""
    from geardyn.cli.main import main

    out = tmp_path_factory.mktemp("dask") / "serial"
    assert main([*SWEEP, "--jobs", "1", "--out", str(out)]) == 0
    return out


def same_results(a: Path, b: Path) -> None:
    for name in ("poincare.csv", "motion.csv", "regimes.json"):
        assert (a / name).read_bytes() == (b / name).read_bytes(), name


def test_a_killed_worker_is_survived_with_the_same_results(tmp_path, reference):
    cluster = Cluster(tmp_path, n=2)
    out = tmp_path / "out"
    try:
        proc = start([*SWEEP, "--scheduler", cluster.address, "--out", str(out)])
        wait_for_chunks(proc, out, 30)
        cluster.workers[0].send_signal(signal.SIGKILL)
        _, err = proc.communicate(timeout=300)
    finally:
        cluster.close()
    assert proc.returncode == 0, err
    assert b"Traceback" not in err
    same_results(out, reference)


def test_a_lost_scheduler_gives_one_line_and_a_rerun_resumes(tmp_path, reference):
    out = tmp_path / "out"
    cluster = Cluster(tmp_path, n=2)
    try:
        proc = start([*SWEEP, "--scheduler", cluster.address, "--out", str(out)])
        saved = wait_for_chunks(proc, out, 30)
        cluster.scheduler.send_signal(signal.SIGKILL)
        _, err = proc.communicate(timeout=120)
    finally:
        cluster.close()
    text = err.decode()
    assert proc.returncode == 4, text
    lines = text.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in text, text
    assert lines[0].startswith("geardyn: error: lost the Dask scheduler at " + cluster.address)
    assert "chunks saved" in lines[0] and "rerun" in lines[0] and "resume" in lines[0]
    kept = len(list((out / "chunks").glob("*.npz")))
    assert kept >= saved
    import json

    assert json.loads((out / "run.json").read_text())["status"] == "lost"

    again = Cluster(tmp_path, n=2)  # a new cluster: the rerun resumes from the saved chunks
    try:
        proc = start([*SWEEP, "--scheduler", again.address, "--out", str(out)])
        _, err = proc.communicate(timeout=300)
    finally:
        again.close()
    assert proc.returncode == 0, err
    manifest = json.loads((out / "run.json").read_text())
    assert manifest["status"] == "complete"
    assert manifest["resumed_chunks"] >= kept
    same_results(out, reference)


def test_without_the_dask_extra_scheduler_is_a_one_line_error(tmp_path, capsys, monkeypatch):
    from geardyn.cli.main import main

    monkeypatch.setitem(sys.modules, "distributed", None)  # as if not installed
    out = tmp_path / "nodask"
    code = main([*SWEEP, "--scheduler", "tcp://127.0.0.1:9", "--out", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1
    assert "--scheduler" in err[0] and "geardyn[dask]" in err[0] and ".[dask]" in err[0]
    assert not out.exists()
