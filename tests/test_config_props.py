"""Property tests of the config parser: valid configs never crash and round-trip; invalid
input of any shape gives :class:`ConfigError` and never another exception."""

from __future__ import annotations

import copy
import tomllib

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from tomli_w import dumps

from geardyn.errors import ConfigError
from geardyn.io.config import Problem, loads_config, parse_set, resolve
from geardyn.model.params import PARAMETERS

SETTINGS = settings(max_examples=120, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow])

small = st.floats(-10.0, 10.0, allow_nan=False, width=64)
nonneg = st.floats(0.0, 10.0, allow_nan=False)


@st.composite
def system_docs(draw) -> dict:
    """A valid ``[system]`` config document (n = 1..3 DOFs)."""
    n = draw(st.integers(1, 3))
    a = np.array(draw(st.lists(small, min_size=n * n, max_size=n * n))).reshape(n, n)
    mass = a @ a.T + n * np.eye(n)
    mass = 0.5 * (mass + mass.T)  # exactly symmetric

    def matrix():
        return [draw(st.lists(small, min_size=n, max_size=n)) for _ in range(n)]

    def vector():
        return draw(st.lists(small, min_size=n, max_size=n))

    def terms(lo):
        return draw(st.lists(st.fixed_dictionaries(
            {"harmonic": st.integers(lo, 4)}, optional={"cos": small, "sin": small}),
            max_size=2))

    elements = [
        {"coordinate": vector(), "load": vector(), "stiffness": draw(nonneg),
         "half_gap": draw(nonneg), "stiffness_variation": terms(1), "offset": terms(0)}
        for _ in range(draw(st.integers(0, 2)))
    ]
    forcing = [
        {"dof": draw(st.integers(1, n)), "harmonic": draw(st.integers(0, 4)),
         "cos": draw(small), "sin": draw(small), "omega_power": draw(st.integers(0, 2))}
        for _ in range(draw(st.integers(0, 3)))
    ]
    doc = {"system": {"mass": mass.tolist(), "damping": matrix(), "stiffness": matrix(),
                      "backlash": elements, "forcing": forcing}}
    if draw(st.booleans()):
        doc["solver"] = {"harmonics": draw(st.integers(1, 40)),
                         "method": draw(st.sampled_from(["exact", "aft"]))}
    return doc


gear_values = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True), st.integers(-5, 100),
    st.floats(1e-12, 1e12), st.booleans(), st.text(max_size=3),
)


@SETTINGS
@given(system_docs())
def test_valid_system_configs_resolve_and_round_trip(doc):
    text = dumps(doc)
    assert tomllib.loads(text) == doc
    p = loads_config(text)
    assert isinstance(p, Problem) and p.system.n_dof == len(doc["system"]["mass"])
    assert p.system.n_elements == len(doc["system"]["backlash"])
    again = loads_config(p.to_toml())
    assert again.document == p.document


FLOAT_PARAMETERS = [k for k, (_, _, rule) in PARAMETERS.items() if rule != "int>=1"]


@SETTINGS
@given(st.dictionaries(st.sampled_from(FLOAT_PARAMETERS), st.floats(1e-3, 1e3), max_size=6),
       st.integers(1, 60))
def test_valid_gear_configs_resolve(values, z1):
    p = loads_config(dumps({"preset": "table1", "gear": {**values, "z1": z1},
                            "solver": {"harmonics": 5}}))
    assert p.pair.z1 == z1
    for name, value in values.items():
        assert getattr(p.pair, name) == value


@SETTINGS
@given(st.dictionaries(st.sampled_from(list(PARAMETERS)), gear_values, max_size=4))
def test_any_gear_values_give_problem_or_config_error(values):
    try:
        resolve(document={"gear": values, "solver": {"harmonics": 3}})
    except ConfigError as exc:
        assert "\n" not in str(exc)


def _leaves(node, path=()):
    """Every (path, value) of a nested document, tables and lists included."""
    yield path, node
    if isinstance(node, dict):
        for k, v in node.items():
            yield from _leaves(v, (*path, k))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield from _leaves(v, (*path, i))


junk = st.one_of(
    st.none(), st.booleans(), st.integers(-10**20, 10**20), st.floats(),
    st.text(max_size=5), st.lists(st.floats(), max_size=3),
    st.lists(st.lists(st.integers(-3, 3), max_size=3), max_size=3),
    st.dictionaries(st.text(max_size=4), st.integers(), max_size=2),
)


@SETTINGS
@given(system_docs(), st.data())
def test_mutated_configs_give_problem_or_config_error(doc, data):
    doc = copy.deepcopy(doc)
    paths = [p for p, _ in _leaves(doc) if p]
    path = data.draw(st.sampled_from(paths))
    kind = data.draw(st.sampled_from(["replace", "delete", "unknown"]))
    parent = doc
    for seg in path[:-1]:
        parent = parent[seg]
    if kind == "replace":
        parent[path[-1]] = data.draw(junk)
    elif kind == "delete":
        del parent[path[-1]]
    else:
        target = parent[path[-1]] if isinstance(parent[path[-1]], dict) else doc
        target["zz_unknown"] = 1
    try:
        resolve(document=doc, source="fuzz.toml")
    except ConfigError as exc:
        message = str(exc)
        assert "\n" not in message and message.startswith("fuzz.toml: ")
        if kind == "unknown":
            assert "zz_unknown" in message
    else:
        assert kind != "unknown"


@SETTINGS
@given(st.text(max_size=200))
def test_arbitrary_text_gives_problem_or_config_error(text):
    try:
        loads_config(text, source="t.toml")
    except ConfigError as exc:
        assert "\n" not in str(exc)


toml_fragments = st.lists(st.sampled_from([
    "[system]", "[gear]", "[solver]", "[[system.backlash]]", "[[system.forcing]]",
    "mass = [[1.0]]", "mass = [[1, 0], [0, 1]]", "damping = [[0.1]]", "coordinate = [1.0]",
    "load = [1.0]", "half_gap = 1.0", "half_gap = -1", "dof = 1", "dof = 3", "harmonics = 3",
    "harmonics = 0", "km = 6e8", "z1 = 25", "z1 = 2.5", 'preset = "table1"', "cos = 0.1",
    "harmonic = 2", "stiffness = nan", 'method = "aft"', "b = 0", "bc = 0",
]), max_size=12)


@SETTINGS
@given(toml_fragments)
def test_fragment_soup_gives_problem_or_config_error(lines):
    try:
        loads_config("\n".join(lines), source="soup.toml")
    except ConfigError as exc:
        assert "\n" not in str(exc)


@SETTINGS
@given(st.lists(st.one_of(
    st.text(max_size=12),
    st.builds(lambda k, v: f"{k}={v}", st.sampled_from([*PARAMETERS, "solver.tol",
                                                         "system.mass", "gear.km", "x.y[1]"]),
              st.one_of(st.text(max_size=6), st.floats().map(repr), st.integers().map(str))),
), max_size=4))
def test_parse_set_gives_dict_or_config_error(items):
    try:
        out = parse_set(items)
    except ConfigError as exc:
        assert "\n" not in str(exc)
    else:
        assert isinstance(out, dict)
        try:
            resolve(sets=items, solver={"harmonics": 3})
        except ConfigError:
            pass
