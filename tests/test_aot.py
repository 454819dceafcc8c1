"""The ahead-of-time compiled kernels (geardyn.aot): built by the install, used by the library
without numba, the same numbers as the JIT kernels they are compiled from, and never called
with arguments of another type than the ones compiled."""

from __future__ import annotations

import ast
import importlib
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import geardyn as g
from geardyn import _aot_signatures as table
from geardyn import aot

PACKAGE = Path(aot.__file__).resolve().parent


@pytest.mark.parametrize("unit", list(aot.UNITS))
def test_every_unit_is_built_from_the_current_sources(unit):
    # pip install -e . builds them; an edited kernel needs a rebuild (and the table a
    # re-recording, scripts/gen_aot_signatures.py), or the JIT kernels run again
    assert table.STAMPS[unit] == aot.stamp(unit), "re-run scripts/gen_aot_signatures.py"
    assert aot.available(unit), f"{aot.UNITS[unit][1]} missing or stale: pip install -e ."


@pytest.mark.parametrize("unit", list(aot.UNITS))
def test_a_units_stamp_covers_every_geardyn_module_its_kernels_import(unit):
    listed = set(aot.UNITS[unit][2])
    todo = [aot.UNITS[unit][0]]
    seen = set()
    while todo:
        name = todo.pop()
        rel = name.removeprefix("geardyn.").replace(".", "/") + ".py"
        if rel in seen:
            continue
        seen.add(rel)
        assert rel in listed, f"{unit}: {rel} is compiled in but not in the stamp"
        tree = ast.parse((PACKAGE / rel).read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("geardyn"):
                mod = node.module
                if (PACKAGE / (mod.removeprefix("geardyn.").replace(".", "/") + ".py")).exists():
                    todo.append(mod)
                else:  # from geardyn import jit
                    todo += [f"{mod}.{a.name}" for a in node.names]


def test_the_argument_checks_reject_what_numba_would_type_otherwise():
    check = aot._checker(tuple(aot.parse_spec(s) for s in ("f8[2C]", "i8", "b1", "f8")))
    a = np.zeros((3, 4))
    assert check((a, 3, True, 0.5))
    assert check((a, np.int64(3), np.bool_(True), np.float64(0.5)))
    assert not check((a.astype(np.int64), 3, True, 0.5))  # dtype
    assert not check((a.astype(np.float32), 3, True, 0.5))
    assert not check((a.astype(">f8"), 3, True, 0.5))  # byte order
    assert not check((a[0], 3, True, 0.5))  # rank
    assert not check((a[:, ::2], 3, True, 0.5))  # layout (a C kernel would read it wrong)
    ro = a.copy()
    ro.flags.writeable = False
    assert not check((ro, 3, True, 0.5))  # writability
    assert not check((a, True, True, 0.5))  # numba types a bool as boolean, not int64
    assert not check((a, 3.0, True, 0.5))
    assert not check((a, 3, True))  # arity
    tup = aot._checker((aot.parse_spec("(f8[1C], (i8, f8[1Ar]))"),))
    ro1 = np.zeros(2)
    ro1.flags.writeable = False
    assert tup(((np.zeros(2), (1, ro1)),))
    assert tup(((np.zeros(2), (1, ro1[::2])),))  # "A": any layout
    assert not tup(((np.zeros(2), (1, np.zeros(2))),))
    assert not tup(((np.zeros(2), (1,)),))


def test_a_call_that_matches_no_compiled_signature_runs_the_jit_kernel():
    compiled = aot.kernels("hb")
    if compiled is None:
        pytest.skip("no compiled extension in this installation")
    from geardyn.harmonic import _kernels

    before = aot.FALLBACKS.get(("hb", "to_complex"), 0)
    c = np.array([1.0, 2.0, 3.0])
    assert np.array_equal(compiled.to_complex(c), _kernels.to_complex(c))
    assert aot.FALLBACKS.get(("hb", "to_complex"), 0) == before
    # an array a compiled kernel returned carries a dtype object of its own: it still passes
    # (and passes on: the spectrum of to_complex's result runs compiled too)
    out = compiled.to_complex(c)
    spectrum = compiled.spectrum(out, 8)
    assert np.array_equal(spectrum, _kernels.spectrum(_kernels.to_complex(c), 8))
    assert aot.FALLBACKS.get(("hb", "spectrum"), 0) == 0
    strided = np.array([1.0, 9.0, 2.0, 9.0, 3.0])[::2]  # not C-contiguous: not compiled
    assert np.array_equal(compiled.to_complex(strided), _kernels.to_complex(c))
    assert aot.FALLBACKS[("hb", "to_complex")] == before + 1


def _library_workload() -> dict[str, np.ndarray]:
    """What the main commands compute, through the library (HB with Floquet, an HB curve, an
    exact and a Newmark run, shooting): the numbers to compare between kernel builds."""
    gs = g.GearPair().to_system()
    pair = g.GearPair(f0=0.0, ct1=50.0, ct2=50.0, e0=0.1, J2=0.1).to_system()
    out = {}
    sol = g.solve_periodic(pair.system, pair.base_frequency(0.3), 15)
    out["hb"] = np.asarray(sol.coefficients)
    out["floquet"] = np.sort_complex(g.floquet(sol).multipliers)
    curve = g.frequency_response(pair.system, pair.base_frequency(0.2), pair.base_frequency(0.3),
                                 15)
    out["curve"] = np.column_stack([curve.lam, curve.amplitude()])
    W = gs.base_frequency(0.3)
    exact = g.simulate(gs.system, W, 3, method="exact")
    out["exact"] = np.asarray(exact.x)
    newmark = g.simulate(gs.system, W, 3, method="newmark")
    out["newmark"] = np.asarray(newmark.x)
    orbit = g.shoot(gs.system, W)
    out["shooting"] = np.asarray(orbit.state)
    return out


WORKLOAD = """
import json, sys, numpy as np
sys.path.insert(0, {tests!r})
from test_aot import _library_workload
from geardyn import aot
res = _library_workload()
np.savez({out!r}, **res)
print(json.dumps({{"numba": "numba" in sys.modules, "fallbacks": len(aot.FALLBACKS),
                  "compiled": [u for u in aot.UNITS if aot.available(u)]}}))
"""


def _run_workload(tmp_path: Path, env: dict) -> tuple[dict, dict]:
    import json

    out = tmp_path / f"w{len(list(tmp_path.iterdir()))}.npz"
    code = WORKLOAD.format(tests=str(Path(__file__).parent), out=str(out))
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       env={**os.environ, **env}, check=True)
    info = json.loads(r.stdout.strip().splitlines()[-1])
    with np.load(out) as data:
        return info, {k: data[k] for k in data.files}


def test_the_library_runs_every_unit_compiled_without_numba_and_as_the_jit_kernels(tmp_path):
    if not all(aot.available(u) for u in aot.UNITS):
        pytest.fail("the compiled extensions are missing or stale: pip install -e .")
    info, compiled = _run_workload(tmp_path, {})
    assert info["compiled"] == list(aot.UNITS)
    assert not info["numba"], "a library run loaded numba although every unit is compiled"
    assert info["fallbacks"] == 0, "a kernel was called with a signature the build lacks"
    info_jit, jit = _run_workload(tmp_path, {"GEARDYN_AOT": "0"})
    assert info_jit["numba"] and info_jit["compiled"] == []
    for key, value in compiled.items():
        assert value.shape == jit[key].shape, key
        scale = max(1.0, float(np.max(np.abs(jit[key]))))
        assert np.max(np.abs(value - jit[key])) <= 1e-12 * scale, key


def test_kernel_modules_resolve_lazily():
    # importing the integrators resolves no kernels: a command that never integrates in
    # time pays for neither numba nor the extension
    code = ("import sys; import geardyn.integrate.exact, geardyn.integrate.newmark, "
            "geardyn.shooting.orbit; print('numba' in sys.modules, "
            "any(m.startswith('geardyn._aot_') for m in sys.modules))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert r.stdout.split() == ["False", "False"]


def test_the_build_table_names_real_kernels_with_their_arity():
    import inspect

    for unit, names in table.SIGNATURES.items():
        module = importlib.import_module(aot.UNITS[unit][0])
        for name, signatures in names.items():
            n_args = len(inspect.signature(getattr(module, name).py_func).parameters)
            assert all(len(s) == n_args for s in signatures), (unit, name)


def test_the_build_sets_its_code_model_on_pycc_s_code_generator():
    """``use_code_model`` reaches the target-machine options of pycc's code generator (the
    large model: see ``_aot_build.CODE_MODEL``); applied twice it wraps once."""
    code = """
from geardyn import _aot_build as B
from numba.core import codegen
assert B.use_code_model("large") and B.use_code_model("large")
opts = {}
codegen.AOTCPUCodegen._customize_tm_options(codegen.AOTCPUCodegen("m"), opts)
print(opts["codemodel"], opts["reloc"])
"""
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert r.stdout.split() == ["large", "pic"]


def test_a_numba_without_the_code_model_hook_builds_with_its_default(monkeypatch):
    from numba.core import codegen

    from geardyn import _aot_build

    class Bare:  # a later pycc code generator without the method the build wraps
        pass

    monkeypatch.setattr(codegen, "AOTCPUCodegen", Bare)
    assert _aot_build.use_code_model("large") is False
    assert not hasattr(Bare, "_customize_tm_options")
    assert _aot_build.use_code_model("default") is False


def test_setup_builds_every_unit_of_the_library():
    tree = ast.parse((PACKAGE.parent.parent / "setup.py").read_text())
    units = next(ast.literal_eval(node.value) for node in ast.walk(tree)
                 if isinstance(node, ast.Assign) and getattr(node.targets[0], "id", "") == "UNITS")
    assert units == {u: v[1] for u, v in aot.UNITS.items()}


def test_the_environment_variable_picks_the_units(monkeypatch):
    from geardyn.errors import ConfigError

    monkeypatch.delenv(aot.ENV, raising=False)
    assert all(aot.enabled(u) for u in aot.UNITS)
    monkeypatch.setenv(aot.ENV, "0")
    assert not any(aot.enabled(u) for u in aot.UNITS)
    monkeypatch.setenv(aot.ENV, "hb, exact")
    assert [u for u in aot.UNITS if aot.enabled(u)] == ["hb", "exact"]
    monkeypatch.setenv(aot.ENV, "hb,fortran")
    with pytest.raises(ConfigError, match="GEARDYN_AOT: must be 0, 1 or a comma list of hb, "
                                          "exact, newmark, analysis .got 'fortran'."):
        aot.enabled("hb")


def test_a_malformed_variable_stops_a_command_before_it_writes(tmp_path, monkeypatch, capsys):
    from geardyn.cli.main import main

    monkeypatch.setenv(aot.ENV, "hb,gpu")
    out = tmp_path / "o"
    assert main(["solve", "--preset", "paper", "--omega", "0.3", "--out", str(out)]) == 2
    assert capsys.readouterr().err.strip().splitlines() == [
        "geardyn: error: GEARDYN_AOT: must be 0, 1 or a comma list of hb, exact, newmark, "
        "analysis (got 'gpu')"]
    assert not out.exists()
