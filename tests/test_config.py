"""Config files: schema, round trips, precedence, --set parsing, malformed input."""

from __future__ import annotations

import tomllib

import numpy as np
import pytest
from tomli_w import dumps

from geardyn.errors import ConfigError
from geardyn.io.config import (
    MAX_HARMONICS,
    Problem,
    default_harmonics,
    default_samples,
    format_path,
    load_config,
    loads_config,
    parse_set,
    resolve,
)
from geardyn.model.params import GearPair, preset

# the [system] schema exactly as the contract states it
SPEC_SYSTEM = """
[system]
mass = [[1.0]]
damping = [[0.1]]
stiffness = [[0.0]]
[[system.backlash]]
coordinate = [1.0]
load = [1.0]
stiffness = 1.0
half_gap = 1.0
stiffness_variation = [{harmonic = 1, cos = 0.2, sin = 0.0}]
offset = [{harmonic = 0, cos = 0.0}]
[[system.forcing]]
dof = 1
harmonic = 0
cos = 0.1
sin = 0.0
omega_power = 0
"""

TWO_DOF = """
[system]
mass = [[2.0, 0.5], [0.5, 1.0]]
damping = [[0.1, 0.0], [0.0, 0.1]]
stiffness = [[1.0, 0.0], [0.0, 2.0]]
[[system.backlash]]
coordinate = [1.0, -1.0]
load = [1.0, -1.0]
half_gap = 0.5
offset = [{harmonic = 0, cos = 0.1}, {harmonic = 3, sin = 0.2}]
[[system.forcing]]
dof = 2
harmonic = 1
cos = 0.3
[solver]
method = "aft"
harmonics = 9
"""


def write(tmp_path, text, name="case.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


# -- valid configs ----------------------------------------------------------------------------


def test_spec_system_builds_the_system(tmp_path):
    p = load_config(write(tmp_path, SPEC_SYSTEM))
    assert not p.is_gear_pair and p.model == "system"
    s = p.system
    assert s.n_dof == 1 and s.n_elements == 1
    e = s.backlash[0]
    assert e.half_gap == 1.0 and e.stiffness == 1.0
    assert e.stiffness_variation[0].harmonic == 1 and e.stiffness_variation[0].cos == 0.2
    assert s.forcing[0].dof == 1 and s.forcing[0].cos == 0.1
    assert p.base_frequency(0.7) == 0.7 and p.omega_mesh(0.7) is None
    assert p.n_harmonics == 15  # 15 * max(1, max_harmonic = 1)


def test_two_dof_system_and_solver(tmp_path):
    p = load_config(write(tmp_path, TWO_DOF))
    assert p.system.n_dof == 2
    np.testing.assert_array_equal(p.system.mass, [[2.0, 0.5], [0.5, 1.0]])
    assert p.solver.method == "aft" and p.n_harmonics == 9
    assert p.hb_options().method == "aft"
    assert p.basis().n_harmonics == 9


def test_system_round_trip(tmp_path):
    p = load_config(write(tmp_path, TWO_DOF))
    again = loads_config(p.to_toml())
    assert again.document == p.document
    np.testing.assert_array_equal(again.system.stiffness, p.system.stiffness)
    assert again.system.backlash[0].offset == p.system.backlash[0].offset


def test_gear_round_trip():
    p = resolve(preset="table1", sets=["f0=0", "km=6e8", "z1=25"])
    again = loads_config(p.to_toml())
    assert again.pair == p.pair and again.n_harmonics == p.n_harmonics
    assert tomllib.loads(p.to_toml()) == p.document


def test_toml_writer_round_trips_nested_documents():
    doc = {"a": 1, "b": [1.5, -2e-300], "c": {"d": "x\"y\n", "e": [[1, 2], [3, 4]],
                                              "f": [{"g": 1, "h": [{"i": True}]}]},
           "odd key": 0.1, "t": [{"u": 1}, {"u": 2}]}
    assert tomllib.loads(dumps(doc)) == doc


def test_default_problem_is_table1():
    p = resolve()
    assert p.is_gear_pair and p.pair == GearPair() == preset("table1")


def test_precedence_set_over_config_over_preset(tmp_path):
    cfg = write(tmp_path, 'preset = "table1"\n[gear]\nkm = 6e8\nc0 = 2.0\n')
    p = resolve(config=cfg)
    assert p.pair.km == 6e8 and p.pair.c0 == 2.0 and p.pair.kt1 == preset("table1").kt1
    p = resolve(config=cfg, sets=["km=7e8"])
    assert p.pair.km == 7e8 and p.pair.c0 == 2.0
    # the command-line --preset may repeat the file's preset ...
    assert resolve(config=cfg, preset="table1").pair.km == 6e8
    # ... and solver options from the command line override [solver]
    cfg2 = write(tmp_path, "[solver]\nharmonics = 5\n", "s.toml")
    assert resolve(config=cfg2).n_harmonics == 5
    assert resolve(config=cfg2, solver={"harmonics": 7, "method": None}).n_harmonics == 7


def test_gear_frequency_mapping():
    p = resolve(sets=["f0=0"])
    assert p.base_frequency(0.3) == pytest.approx(6.0) and p.omega_mesh(0.3) == pytest.approx(6.0)
    assert p.n_harmonics == 15
    p = resolve()  # torque fluctuation: mesh = 20th harmonic of W = omega
    assert p.base_frequency(0.3) == pytest.approx(0.3) and p.gear.mesh_harmonic == 20
    assert p.n_harmonics == 300


def test_default_harmonics_is_one_function():
    gs = preset("table1").replace(f0=0).to_system()
    assert default_harmonics(gs.system, gs) == 15
    assert default_harmonics(gs.system, gs, subharmonic=2) == 30
    p = loads_config(SPEC_SYSTEM.replace("harmonic = 1, cos = 0.2", "harmonic = 3, cos = 0.2"))
    assert default_harmonics(p.system) == 45 == p.n_harmonics
    p = loads_config(SPEC_SYSTEM.replace("stiffness_variation = [{harmonic = 1, cos = 0.2, "
                                         "sin = 0.0}]", ""))
    assert p.system.max_harmonic() == 0 and default_harmonics(p.system) == 15


def test_default_samples():
    assert default_samples(15) == 1024 and default_samples(300) == 4096
    assert resolve(sets=["f0=0"]).samples == 1024 and resolve().samples == 4096
    assert resolve(solver={"samples": 100}).samples == 100
    assert resolve().document["solver"]["samples"] == 4096


def test_parse_set_values():
    assert parse_set(["km=6e8", "z1=25", "f0=0"]) == {"km": 6e8, "z1": 25, "f0": 0.0}
    assert isinstance(parse_set(["z1=25.0"])["z1"], int)
    assert parse_set(["solver.method=aft", "system.mass=[[2.0]]"]) == {
        "solver.method": "aft", "system.mass": [[2.0]]}
    assert parse_set(["km=1", "km=2"]) == {"km": 2.0}  # the last one wins


def test_set_dotted_paths_into_a_system(tmp_path):
    cfg = write(tmp_path, SPEC_SYSTEM)
    p = resolve(config=cfg, sets=["system.backlash[1].half_gap=0.25", "solver.tol=1e-8"])
    assert p.system.backlash[0].half_gap == 0.25 and p.solver.tol == 1e-8


def test_problem_describe_mentions_the_scales():
    text = resolve(sets=["f0=0"]).describe()
    for needle in ("w0 = sqrt(kt1/J1)/4 = 2236.07 rad/s", "k11", "a1", "mesh harmonic",
                   "System: 2 DOF", "N/m"):
        assert needle in text


def test_format_path():
    assert format_path(("system", "backlash", 0, "half_gap")) == "system.backlash[1].half_gap"
    assert format_path(("system", "mass", 1, 0)) == "system.mass[2][1]"


# -- malformed configs: one ConfigError line naming file, key path, rule and value ------------

MALFORMED = [
    # (TOML text, key path expected in the message, a fragment of the rule)
    ("[gaer]\nkm = 1.0\n", "gaer", "unknown key"),
    ("[solver]\nharmonic = 3\n", "solver.harmonic", "unknown key"),
    ("[solver]\nharmonics = 0\n", "solver.harmonics", ">= 1"),
    ("[solver]\nharmonics = 1.5\n", "solver.harmonics", "integer"),
    ("[solver]\nharmonics = true\n", "solver.harmonics", "integer"),
    ("[solver]\nharmonics = \"3\"\n", "solver.harmonics", "integer"),
    (f"[solver]\nharmonics = {MAX_HARMONICS + 1}\n", "solver.harmonics", f"<= {MAX_HARMONICS}"),
    ("[solver]\nmethod = \"newton\"\n", "solver.method", "'exact' or 'aft'"),
    ("[solver]\ntol = 0.0\n", "solver.tol", "> 0"),
    ("[solver]\ntol = nan\n", "solver.tol", "finite"),
    ("[solver]\nsamples = 4\n", "solver.samples", ">= 8"),
    ("solver = 3\n", "solver", "table"),
    ("[gear]\nJ1 = 0.0\n", "gear.J1", "> 0 in kg m^2"),
    ("[gear]\nbc = 0.0\n", "gear.bc", "> 0 in m"),
    ("[gear]\nb = -1e-5\n", "gear.b", ">= 0 in m"),
    ("[gear]\nkm = inf\n", "gear.km", "finite"),
    ("[gear]\nkm = \"5e8\"\n", "gear.km", "finite number"),
    ("[gear]\nz1 = 2.5\n", "gear.z1", "integer >= 1"),
    ("[gear]\nz1 = 0\n", "gear.z1", "integer >= 1"),
    ("[gear]\nkmm = 1.0\n", "gear.kmm", "did you mean km"),
    ("preset = \"table9\"\n", "preset", "one of table1"),
    ("preset = \"table1\"\n" + SPEC_SYSTEM, "system", "either a gear pair"),
    ("[gear]\nkm = 6e8\n" + SPEC_SYSTEM, "system", "either a gear pair"),
    (SPEC_SYSTEM.replace("half_gap = 1.0", "half_gap = -1.0"), "system.backlash[1].half_gap",
     ">= 0"),
    (SPEC_SYSTEM.replace("stiffness = 1.0", "stiffness = -1.0"), "system.backlash[1].stiffness",
     ">= 0"),
    (SPEC_SYSTEM.replace("half_gap = 1.0", "half_gap = nan"), "system.backlash[1].half_gap",
     "finite"),
    (SPEC_SYSTEM.replace("half_gap = 1.0", "halfgap = 1.0"), "system.backlash[1].halfgap",
     "did you mean half_gap"),
    (SPEC_SYSTEM.replace("coordinate = [1.0]", "coordinate = [1.0, 2.0]"),
     "system.backlash[1].coordinate", "length 1"),
    (SPEC_SYSTEM.replace("load = [1.0]", "load = []"), "system.backlash[1].load", "at least 1"),
    (SPEC_SYSTEM.replace("coordinate = [1.0]", "coordinate = 1.0"),
     "system.backlash[1].coordinate", "array"),
    (SPEC_SYSTEM.replace("mass = [[1.0]]", "mass = [[-1.0]]"), "system.mass",
     "positive definite"),
    (SPEC_SYSTEM.replace("mass = [[1.0]]", "mass = []"), "system.mass", "non-empty"),
    (SPEC_SYSTEM.replace("mass = [[1.0]]", "mass = [[1.0, 0.0]]"), "system.mass[1]",
     "row of 1"),
    (SPEC_SYSTEM.replace("mass = [[1.0]]", "mass = [[1.0, \"a\"]]"), "system.mass[1][2]",
     "number"),
    (SPEC_SYSTEM.replace("mass = [[1.0]]", "").replace("[system]", "[system]\n"),
     "system.mass", "required"),
    (SPEC_SYSTEM.replace("damping = [[0.1]]", "damping = [[0.1, 0], [0, 0.1]]"),
     "system.damping", "1 x 1 like mass"),
    (SPEC_SYSTEM.replace("dof = 1", "dof = 2"), "system.forcing[1].dof", "between 1 and 1"),
    (SPEC_SYSTEM.replace("dof = 1", "dof = 0"), "system.forcing[1].dof", ">= 1"),
    (SPEC_SYSTEM.replace("omega_power = 0", "omega_power = -1"), "system.forcing[1].omega_power",
     ">= 0"),
    (SPEC_SYSTEM.replace("harmonic = 0\ncos = 0.1", "harmonic = -1\ncos = 0.1"),
     "system.forcing[1].harmonic", ">= 0"),
    (SPEC_SYSTEM.replace("harmonic = 1, cos = 0.2", "harmonic = 0, cos = 0.2"),
     "system.backlash[1].stiffness_variation[1].harmonic", ">= 1"),
    (SPEC_SYSTEM.replace("offset = [{harmonic = 0, cos = 0.0}]", "offset = [{h = 0}]"),
     "system.backlash[1].offset[1].h", "unknown key"),
    ("[system]\nmass = [[1.0, 2.0], [0.0, 1.0]]\n", "system.mass", "symmetric"),
    ("[solver\nharmonics = 3\n", "", "invalid TOML"),
]


@pytest.mark.parametrize(("text", "path", "rule"), MALFORMED)
def test_malformed_config_names_file_path_and_rule(tmp_path, text, path, rule):
    cfg = write(tmp_path, text, "bad config.toml")
    with pytest.raises(ConfigError) as info:
        load_config(cfg)
    message = str(info.value)
    assert "\n" not in message
    assert message.startswith(f"{cfg}: "), message
    assert f": {path}: " in message or not path, message
    assert rule in message, message


def test_error_value_is_shown(tmp_path):
    cfg = write(tmp_path, SPEC_SYSTEM.replace("half_gap = 1.0", "half_gap = -2.5"))
    with pytest.raises(ConfigError, match=r"\(got -2\.5\)"):
        load_config(cfg)


def test_missing_and_unreadable_files(tmp_path):
    with pytest.raises(ConfigError, match="not found"):
        load_config(tmp_path / "nope.toml")
    with pytest.raises(ConfigError, match="directory"):
        load_config(tmp_path)
    bad = tmp_path / "bin.toml"
    bad.write_bytes(b"\xff\xfe\x00")
    with pytest.raises(ConfigError, match="UTF-8"):
        load_config(bad)


@pytest.mark.parametrize(("items", "fragment"), [
    (["kmm=1"], "did you mean km"),
    (["KM=1"], "did you mean km"),
    (["km=abc"], "must be a number in N/m"),
    (["km=inf"], "finite"),
    (["km=nan"], "finite"),
    (["z1=2.5"], "integer >= 1"),
    (["km"], "NAME=VALUE"),
    (["=1"], "NAME=VALUE"),
    (["system..mass=1"], "key path"),
    (["system.backlash[0].half_gap=1"], "1-based"),
])
def test_parse_set_errors(items, fragment):
    with pytest.raises(ConfigError, match=None) as info:
        parse_set(items)
    assert fragment in str(info.value) and str(info.value).startswith(f"--set {items[0]}")


@pytest.mark.parametrize(("kwargs", "fragment"), [
    ({"sets": ["km=-1"]}, "--set km=-1: gear.km: must be a finite number > 0 in N/m"),
    ({"sets": ["z1=0"]}, "--set z1=0: gear.z1: must be an integer >= 1"),
    ({"sets": ["solver.harmonics=0"]}, "--set solver.harmonics=0: solver.harmonics"),
    ({"sets": ["solver.bogus=1"]}, "solver.bogus: unknown key"),
    ({"solver": {"harmonics": 0}}, "--harmonics 0: solver.harmonics"),
    ({"preset": "nope"}, "--preset nope: preset: must be one of table1"),
    ({"sets": ["z1=97", "z2=89"]}, "exceeds the limit"),
    ({"sets": ["rb1=1e200"]}, "invalid dimensionless system"),
])
def test_resolve_errors_name_their_origin(kwargs, fragment):
    with pytest.raises(ConfigError) as info:
        resolve(**kwargs)
    assert fragment in str(info.value), str(info.value)


def test_contradictions(tmp_path):
    system = write(tmp_path, SPEC_SYSTEM, "sys.toml")
    with pytest.raises(ConfigError, match="cannot be combined"):
        resolve(config=system, preset="table1")
    with pytest.raises(ConfigError, match="do not apply to the generic"):
        resolve(config=system, sets=["km=6e8"])
    gear = write(tmp_path, 'preset = "table1"\n', "gear.toml")
    with pytest.raises(ConfigError, match="contradicts"):
        resolve(config=gear, preset="other")
    with pytest.raises(ConfigError, match="no such element"):
        resolve(config=system, sets=["system.backlash[2].half_gap=1"])


def test_problem_is_frozen_and_typed():
    p = resolve(sets=["f0=0"])
    assert isinstance(p, Problem)
    with pytest.raises(AttributeError):
        p.n_harmonics = 3  # type: ignore[misc]
