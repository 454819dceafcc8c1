"""Compilation notices (:mod:`geardyn.jit`) and the timing every ``run.json`` carries."""

from __future__ import annotations

import json

import numpy as np
from numba import njit

from geardyn import jit
from geardyn.cli import common
from geardyn.cli.main import main


def _fresh_kernel():
    """A kernel numba has never compiled (no cache: a new function object each call)."""

    @njit
    def twice_plus(x, y):
        return 2.0 * x + y

    return twice_plus


def test_a_compilation_is_told_at_its_start_and_end():
    jit.watch()
    seen: list = []
    remove = jit.on_compilation(lambda name, s: seen.append((name, s)))
    before = jit.compiled_seconds()
    try:
        kernel = _fresh_kernel()
        assert kernel(1.0, 2.0) == 4.0
        assert kernel(3.0, 1.0) == 7.0  # compiled once
    finally:
        remove()
    assert [s is None for _, s in seen] == [True, False]
    assert seen[0][0].endswith("twice_plus") and seen[1][1] > 0.0
    assert jit.compiled_seconds() >= before + seen[1][1] - 1e-9
    kernel = _fresh_kernel()
    kernel(np.ones(2), np.ones(2))  # removed: nothing more
    assert len(seen) == 2


def test_a_failing_callback_is_dropped_and_the_kernel_still_compiles():
    jit.watch()

    def broken(name, seconds):
        raise RuntimeError("a callback's bug")

    remove = jit.on_compilation(broken)
    try:
        assert _fresh_kernel()(1.0, 1.0) == 3.0
        assert broken not in jit._callbacks
    finally:
        remove()


def test_the_console_notice_is_said_once(capsys, monkeypatch):
    jit.watch()
    monkeypatch.setattr(common, "_NOTICE", [])
    common.notice_compilation()
    common.notice_compilation()  # a second command in the same process: still one notice
    _fresh_kernel()(1.0, 0.0)
    _fresh_kernel()(2.0, 0.0)
    err = capsys.readouterr().err
    assert err.count(common.COMPILE_NOTICE) == 1
    assert "numba's cache" in common.COMPILE_NOTICE


def test_run_json_carries_the_command_compute_and_compile_times(tmp_path):
    out = tmp_path / "solve"
    assert main(["solve", "--preset", "paper", "--omega", "0.3", "--out", str(out)]) == 0
    timing = json.loads((out / "run.json").read_text())["timing"]
    assert timing["command_s"] >= timing["compute_s"] > 0.0
    assert timing["compile_s"] >= 0.0
    assert timing["kernels"] in ("auto", "numba", "numpy")
    assert timing["machine"]["cores"] >= 1 and timing["machine"]["cpu"]
