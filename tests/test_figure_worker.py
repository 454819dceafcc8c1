"""The forked figure worker of the console commands: same bytes, and a fallback that never
loses a figure."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

SCRIPT = r'''
import os, signal, sys
from pathlib import Path
import geardyn.plots
geardyn.plots.LEAN_IMPORT = True      # as in the console script
from geardyn.plots import worker

PARENT = os.getpid()

def line_figure(n, fail_in_worker=False):
    if fail_in_worker and os.getpid() != PARENT:
        raise RuntimeError("broken in the worker")
    from geardyn.plots import _figure
    fig = _figure((3, 2))
    ax = fig.subplots()
    ax.plot(range(n), [i * i for i in range(n)])
    ax.set_xlabel("i (dimensionless)")
    ax.set_ylabel("i^2 (dimensionless)")
    return fig

out = Path(sys.argv[1])
report = []
for case in sys.argv[2:]:  # one case per process: a fallback imports matplotlib here
    w = worker.start()
    report.append(f"{case}:started={w is not None}")
    if w is None:
        continue
    if case == "idle":  # a command that fails before its figure: the worker just ends
        import time
        t = time.monotonic()
        pid = w.pid
        w.close()
        gone = True
        try:
            os.kill(pid, 0)
            gone = False
        except ProcessLookupError:
            pass
        report.append(f"idle:closed_in_s<1={time.monotonic() - t < 1.0}:gone={gone}")
        continue
    if case == "killed":
        os.kill(w.pid, signal.SIGKILL)
    w.submit(out / f"{case}.png", line_figure, 7, fail_in_worker=(case == "fails"))
    done = w.finish()
    report.append(f"{case}:written={[p.name for p in done]}:alive={w.alive}:pid={w.pid}")
    if case == "normal":   # matplotlib is still not imported here: the worker drew it
        report.append(f"normal:parent_mpl={'matplotlib' in sys.modules}")
# the same figure drawn here, for the byte comparison
from geardyn.io.store import write_figure
write_figure(out / "here.png", line_figure(7))
print(" ".join(report))
'''


@pytest.mark.skipif(not hasattr(os, "fork"), reason="needs os.fork")
def test_worker_draws_the_same_bytes_and_falls_back(tmp_path):
    env = {k: v for k, v in os.environ.items() if k != "GEARDYN_FIGURE_WORKER"}
    report = []
    for case in ("normal", "killed", "fails", "idle"):
        res = subprocess.run([sys.executable, "-c", SCRIPT, str(tmp_path), case], env=env,
                             capture_output=True, text=True, timeout=120)
        assert res.returncode == 0, res.stderr
        report += res.stdout.split()
    assert "normal:started=True" in report
    assert "normal:written=['normal.png']:alive=False:pid=0" in report
    assert "normal:parent_mpl=False" in report
    # a builder failing in the worker, and a killed worker: drawn in the parent instead
    assert "fails:written=['fails.png']:alive=False:pid=0" in report
    assert "killed:written=['killed.png']:alive=False:pid=0" in report
    assert "idle:closed_in_s<1=True:gone=True" in report
    assert not (tmp_path / "idle.png").exists()
    here = (tmp_path / "here.png").read_bytes()
    for name in ("normal", "fails", "killed"):
        assert (tmp_path / f"{name}.png").read_bytes() == here
    assert not list(tmp_path.glob(".*.tmp"))


def test_worker_is_not_used_where_forking_is_unsafe(monkeypatch):
    import geardyn.plots
    from geardyn.plots import worker

    monkeypatch.setattr(geardyn.plots, "LEAN_IMPORT", False)  # library use
    assert worker.start() is None
    monkeypatch.setattr(geardyn.plots, "LEAN_IMPORT", True)
    monkeypatch.setenv("GEARDYN_FIGURE_WORKER", "0")
    assert worker.start() is None


@pytest.mark.skipif(not hasattr(os, "fork"), reason="needs os.fork")
def test_frc_command_png_is_the_same_with_and_without_the_worker(tmp_path):
    exe = Path(sys.executable).with_name("geardyn")
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "geardyn.cli.main"]
    args = ["frc", "--preset", "paper", "--from", "0.2", "--to", "0.3", "--harmonics", "11"]
    pngs = []
    for flag in ("1", "0"):
        env = dict(os.environ, GEARDYN_FIGURE_WORKER=flag)
        out = tmp_path / f"w{flag}"
        subprocess.run([*cmd, *args, "--out", str(out)], env=env, check=True,
                       capture_output=True, timeout=300)
        pngs.append((out / "frc.png").read_bytes())
        assert "frc.png" in (out / "run.json").read_text()
    assert pngs[0] == pngs[1]


@pytest.mark.skipif(not hasattr(os, "fork"), reason="needs os.fork")
@pytest.mark.parametrize("argv,png", [
    ("solve --preset paper --omega 0.25", "waveform.png"),
    ("simulate --preset paper --omega 0.25 --periods 5", "timeseries.png"),
    ("compare --preset paper --omega 0.25", "compare.png"),
])
def test_commands_hand_their_figure_to_the_worker(tmp_path, argv, png):
    code = ("import sys, geardyn.plots as gp\n"
            "gp.LEAN_IMPORT = True  # as the console script sets it\n"
            "from geardyn.cli.main import main\n"
            "rc = main(sys.argv[1:])\n"
            "print(rc, 'matplotlib' in sys.modules)\n")
    env = {k: v for k, v in os.environ.items() if k != "GEARDYN_FIGURE_WORKER"}
    out = subprocess.run([sys.executable, "-c", code, *argv.split(), "--out", str(tmp_path)],
                         env=env, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split()[-2:] == ["0", "False"]  # drawn by the worker, not here
    assert (tmp_path / png).stat().st_size > 10_000
    assert png in (tmp_path / "run.json").read_text()
