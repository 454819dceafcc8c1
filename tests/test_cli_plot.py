"""``geardyn plot DIR`` redraws a run's figures from its saved data alone, identically."""

from __future__ import annotations

import pytest

from geardyn.cli.main import main


@pytest.mark.parametrize("argv,figure", [
    (["solve", "--preset", "table1", "--set", "f0=0", "--omega", "0.3", "--harmonics", "10"],
     "waveform.png"),
    (["frc", "--preset", "table1", "--set", "f0=0", "--from", "0.1", "--to", "0.4",
      "--harmonics", "6", "--family", "e0=0.3,1"], "frc.png"),
])
def test_plot_redraws_the_same_figure(tmp_path, argv, figure):
    out = tmp_path / "run"
    assert main([*argv, "--out", str(out)]) == 0
    original = (out / figure).read_bytes()
    (out / figure).unlink()
    assert main(["plot", str(out)]) == 0
    assert (out / figure).read_bytes() == original


def test_plot_rejects_a_folder_that_is_not_a_run(tmp_path, capsys):
    assert main(["plot", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "run.json" in err[0]
