"""Atomic writers, the output-folder guard and the netCDF round trip."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from geardyn.errors import ConvergenceError
from geardyn.io import store
from geardyn.io.store import (
    MANIFEST,
    OutputError,
    OutputFolder,
    atomic_write,
    csv_text,
    nc_attrs,
    read_netcdf,
    to_jsonable,
    write_csv,
    write_json,
    write_netcdf,
    write_text,
)


def leftovers(directory):
    return sorted(p.name for p in directory.iterdir() if p.name.endswith(".tmp"))


# -- atomic writes -----------------------------------------------------------------------------


def test_atomic_write_replaces_and_leaves_no_temporary(tmp_path):
    target = tmp_path / "a.txt"
    write_text(target, "old")
    write_text(target, "new")
    assert target.read_text() == "new" and leftovers(tmp_path) == []


def test_failed_write_keeps_the_previous_file(tmp_path):
    target = tmp_path / "a.txt"
    write_text(target, "old")

    def broken(fh):
        fh.write(b"half")
        raise RuntimeError("writer died")

    with pytest.raises(RuntimeError):
        atomic_write(target, broken)
    assert target.read_text() == "old" and leftovers(tmp_path) == []


def test_write_into_a_missing_directory_is_an_output_error(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(OutputError, match="cannot write"):
        write_text(blocker / "a.txt", "x")


def test_json_is_strict_and_numpy_aware(tmp_path):
    obj = {"a": np.float64(1.5), "b": np.arange(3), "c": math.nan, "d": (1, math.inf),
           "e": np.int64(7), 3: True}
    path = write_json(tmp_path / "x.json", obj)
    assert json.loads(path.read_text()) == {"a": 1.5, "b": [0, 1, 2], "c": None,
                                            "d": [1, None], "e": 7, "3": True}
    assert to_jsonable(np.bool_(True)) is True


def test_csv_header_and_repr_precision(tmp_path):
    rng = np.random.default_rng(1)
    cols = {"tau": np.linspace(0, 1, 7), "x1": rng.normal(size=7) * 1e-7, "n": list(range(7))}
    path = write_csv(tmp_path / "w.csv", cols)
    lines = path.read_text().splitlines()
    assert lines[0] == "tau,x1,n" and len(lines) == 8
    back = np.loadtxt(path, delimiter=",", skiprows=1)
    np.testing.assert_array_equal(back[:, 1], cols["x1"])  # exact: repr round-trips


def test_csv_rejects_bad_columns():
    with pytest.raises(ValueError, match="length"):
        csv_text({"a": [1.0], "b": [1.0, 2.0]})
    with pytest.raises(ValueError, match="quoting"):
        csv_text({"a,b": [1.0]})


def test_png_write(tmp_path):
    from matplotlib.figure import Figure

    fig = Figure()
    fig.subplots().plot([0, 1], [1, 0])
    path = store.write_figure(tmp_path / "f.png", fig)
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and leftovers(tmp_path) == []


def test_netcdf_round_trip(tmp_path):
    import xarray as xr

    params = {"km": 5e8, "z1": 20, "nested": {"a": [1, 2]}, "none": None}
    ds = xr.Dataset(
        {"x": (("dof", "tau"), np.arange(6.0).reshape(2, 3), {"units": "dimensionless"}),
         "n": (("tau",), np.array([1, 2, 3]))},
        coords={"tau": [0.0, 0.5, 1.0], "dof": ["x1", "x2"]},
        attrs=nc_attrs({"parameters": params, "converged": True, "omega": 0.3, "iterations": 4,
                        "command_line": "geardyn solve --omega 0.3 \u03c9", "missing": None}),
    )
    path = write_netcdf(tmp_path / "s.nc", ds)
    back = read_netcdf(path)
    np.testing.assert_array_equal(back["x"].values, ds["x"].values)
    assert list(back["dof"].values) == ["x1", "x2"] and back["x"].attrs["units"] == "dimensionless"
    assert json.loads(back.attrs["parameters"]) == params
    assert back.attrs["converged"] == 1 and back.attrs["omega"] == 0.3
    assert back.attrs["missing"] == "null"
    assert "\\u03c9" in back.attrs["command_line"]  # made ASCII for netCDF3
    assert leftovers(tmp_path) == []


# -- the output folder -----------------------------------------------------------------------


def folder(path, **kw):
    kw.setdefault("command", "solve")
    kw.setdefault("parameters", {"omega": 0.3})
    kw.setdefault("arguments", ["solve", "--omega", "0.3"])
    return OutputFolder(path, **kw)


def manifest(path):
    return json.loads((path / MANIFEST).read_text())


def test_new_folder_manifest_and_completion(tmp_path):
    out = tmp_path / "a" / "b"
    f = folder(out).prepare()
    m = manifest(out)
    assert m["status"] == "running" and m["command"] == "solve"
    assert m["parameters"] == {"omega": 0.3} and m["geardyn_version"]
    assert m["command_line"] == "geardyn solve --omega 0.3"
    f.write_json("r.json", {"a": 1})
    f.complete(extra=1)
    m = manifest(out)
    assert m["status"] == "complete" and m["outputs"] == ["r.json"] and m["extra"] == 1


def test_same_run_resumes(tmp_path):
    folder(tmp_path / "o").prepare().complete()
    f = folder(tmp_path / "o").prepare()
    assert f.resumed and f.previous["status"] == "complete"


def test_different_run_is_refused_without_force(tmp_path):
    out = tmp_path / "o"
    first = folder(out).prepare()
    first.write_text("old.txt", "x")
    first.complete()
    with pytest.raises(OutputError, match="different run.*--force"):
        folder(out, parameters={"omega": 0.4}).prepare()
    with pytest.raises(OutputError, match="different run"):
        folder(out, command="frc").prepare()
    assert manifest(out)["parameters"] == {"omega": 0.3}  # untouched
    f = folder(out, parameters={"omega": 0.4}, force=True).prepare()
    assert not f.resumed and not (out / "old.txt").exists()  # the old run's files are gone
    assert manifest(out)["parameters"] == {"omega": 0.4}


def test_foreign_non_empty_folder_is_refused(tmp_path):
    (tmp_path / "notes.txt").write_text("mine")
    with pytest.raises(OutputError, match="no run.json"):
        folder(tmp_path).prepare()
    folder(tmp_path, force=True).prepare()
    assert (tmp_path / "notes.txt").read_text() == "mine"  # --force never deletes foreign files


def test_corrupt_manifest_needs_force(tmp_path):
    (tmp_path / MANIFEST).write_text("{not json")
    with pytest.raises(OutputError, match="unreadable"):
        folder(tmp_path).prepare()
    folder(tmp_path, force=True).prepare()


def test_unusable_folder_fails_up_front_and_leaves_nothing(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(OutputError, match="not a directory"):
        folder(blocker).prepare()
    with pytest.raises(OutputError, match="cannot create|not a directory"):
        folder(blocker / "sub" / "deeper").prepare()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"]


def test_unwritable_folder_rolls_back_created_dirs(tmp_path, monkeypatch):
    # root ignores permission bits, so simulate the failing probe write instead
    def refuse(*args, **kwargs):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(store.tempfile, "mkstemp", refuse)
    with pytest.raises(OutputError, match="not writable"):
        folder(tmp_path / "new" / "out").prepare()
    assert list(tmp_path.iterdir()) == []


def test_guard_marks_failure_and_keeps_outputs(tmp_path):
    f = folder(tmp_path).prepare()
    with pytest.raises(ConvergenceError):
        with f.guard():
            f.write_text("partial.txt", "kept")
            raise ConvergenceError("no convergence", residual=0.5, iterations=9, where="W=1")
    m = manifest(tmp_path)
    assert m["status"] == "failed" and m["residual"] == 0.5 and m["iterations"] == 9
    assert "no convergence" in m["error"] and (tmp_path / "partial.txt").exists()


def test_output_names_stay_inside_the_folder(tmp_path):
    f = folder(tmp_path).prepare()
    with pytest.raises(ValueError):
        f.file("../escape.txt")


def test_fingerprint_is_order_independent():
    assert store.fingerprint({"a": 1, "b": [1.0]}) == store.fingerprint({"b": [1.0], "a": 1})
    assert store.fingerprint({"a": 1}) != store.fingerprint({"a": 2})
