"""``frc --param`` and ``frc --family`` with config key paths of a generic system, against
independent fixed-point solves; the fast key-path builder against the config resolution."""

from __future__ import annotations

import numpy as np
import pytest

import geardyn as g
from geardyn.cli.main import main
from geardyn.io.config import loads_config
from geardyn.io.store import read_csv
from geardyn.studies.parameters import builder, variant

PRELOAD = """
[system]
mass = [[1.0]]
damping = [[0.12]]
stiffness = [[0.3]]
[[system.backlash]]
coordinate = [1.0]
load = [1.0]
stiffness = 2.0
half_gap = 1.0
offset = [{harmonic = 0, cos = 0.1}]
[[system.forcing]]
dof = 1
harmonic = 0
cos = 0.2
[[system.forcing]]
dof = 1
harmonic = 1
cos = 0.15
"""
KEY = "system.forcing[2].cos"


def _solve(value: float, W: float) -> float:
    system = variant(loads_config(PRELOAD), {KEY: value})[0]
    return g.solve_periodic(system, W, 15).amplitude()


def test_frc_param_key_path_matches_fixed_point_solves(tmp_path):
    config = tmp_path / "p.toml"
    config.write_text(PRELOAD)
    out = tmp_path / "frc"
    assert main(["frc", "--config", str(config), "--param", KEY, "--from", "0.1", "--to",
                 "0.25", "--omega", "0.5", "--harmonics", "15", "--out", str(out)]) == 0
    rows = read_csv(out / "frc.csv")
    assert list(rows)[0] == KEY
    values = np.array(rows[KEY], dtype=float)
    amp = np.array(rows["amplitude"], dtype=float)
    assert values[0] == 0.1 and values[-1] == pytest.approx(0.25)
    for k in (0, len(values) // 2, len(values) - 1):
        assert amp[k] == pytest.approx(_solve(values[k], 0.5), rel=1e-8)


def test_frc_family_key_path_matches_fixed_point_solves(tmp_path):
    config = tmp_path / "p.toml"
    config.write_text(PRELOAD)
    out = tmp_path / "fam"
    assert main(["frc", "--config", str(config), "--family", f"{KEY}=0.1,0.2", "--from",
                 "0.4", "--to", "0.9", "--harmonics", "15", "--out", str(out)]) == 0
    rows = read_csv(out / "frc.csv")
    fam = np.array(rows[KEY], dtype=float)
    assert set(fam) == {0.1, 0.2}
    omega, amp = (np.array(rows[k], dtype=float) for k in ("omega", "amplitude"))
    for v in (0.1, 0.2):
        first = np.nonzero(fam == v)[0][0]
        assert omega[first] == 0.4
        assert amp[first] == pytest.approx(_solve(v, 0.4), rel=1e-8)


@pytest.mark.parametrize("extra, needle", [
    (["--param", "c0", "--from", "0.1", "--to", "0.2", "--omega", "0.5"],
     "--param c0: a generic [system] takes omega or a config key path"),
    (["--family", "c0=1,2", "--from", "0.4", "--to", "0.9"], "c0: a generic [system]"),
    (["--param", "system.forcing[7].cos", "--from", "0.1", "--to", "0.2", "--omega", "0.5"],
     "no such element"),
])
def test_frc_key_path_errors(tmp_path, capsys, extra, needle):
    config = tmp_path / "p.toml"
    config.write_text(PRELOAD)
    out = tmp_path / "bad"
    assert main(["frc", "--config", str(config), *extra, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and needle in err[0]
    assert not out.exists()


@pytest.mark.parametrize("name", [
    "system.forcing[1].cos", "system.forcing[2].sin", "system.damping[1][1]",
    "system.stiffness[1][1]", "system.mass[1][1]", "system.backlash[1].half_gap",
    "system.backlash[1].stiffness", "system.backlash[1].offset[1].cos",
    "system.backlash[1].load[1]", "system.backlash[1].coordinate[1]"])
def test_key_path_builder_is_the_config_resolution(name):
    problem = loads_config(PRELOAD)
    build = builder(problem, name)
    for value in (0.3, 1.7):
        fast, ref = build(value), variant(problem, {name: value})[0]
        for k in ("mass", "damping", "stiffness"):
            assert np.array_equal(getattr(fast, k), getattr(ref, k))
        assert fast.backlash == ref.backlash and fast.forcing == ref.forcing
        assert fast.labels == ref.labels and fast.meta == ref.meta
    with pytest.raises(g.ConfigError):
        builder(problem, "system.backlash[1].half_gap")(-1.0)
