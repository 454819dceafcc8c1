"""Every command writes what the library computes: the values in the files of ``geardyn
solve``, ``frc``, ``simulate`` and ``compare`` against the same calls made through the
public API (with the kernel policy of a command, ``auto``)."""

from __future__ import annotations

import json

import numpy as np
import pytest

import geardyn as g
from geardyn.cli.main import main
from geardyn.harmonic import kernels
from geardyn.io.store import read_csv


def floats(col):
    return np.array([np.nan if c == "" else float(c) for c in col])


def test_solve_files_hold_the_library_solution(tmp_path):
    out = tmp_path / "s"
    assert main(["solve", "--preset", "paper", "--omega", "0.31", "--out", str(out)]) == 0
    rec = json.loads((out / "solution.json").read_text())
    with kernels.using("auto"):
        res = g.studies.solve(g.problem("paper"), 0.31)
    sol = res.solution
    for i, name in enumerate(sol.system.labels):
        assert np.allclose(rec["coefficients"][name], sol.coefficients[i], rtol=0, atol=1e-12)
    assert rec["floquet"]["max_modulus"] == pytest.approx(float(res.stability.max_modulus),
                                                          rel=1e-9)
    wave = read_csv(out / "waveform.csv")
    tau = floats(wave["tau"])
    assert np.allclose(floats(wave["q"]), sol.q(tau, 0), rtol=0, atol=1e-12)


def test_frc_csv_holds_the_library_branch(tmp_path):
    out = tmp_path / "f"
    argv = ["frc", "--preset", "paper", "--from", "0.25", "--to", "0.4", "--family",
            "c0=0.5,2", "--out", str(out)]
    assert main(argv) == 0
    cols = read_csv(out / "frc.csv")
    with kernels.using("auto"):
        res = g.studies.frc(g.problem("paper"), 0.25, 0.4, family=("c0", [0.5, 2.0]))
    assert len(cols["omega"]) == len(res.rows)
    for name in ("omega", "amplitude", "q_max", "q_min", "max_multiplier", "omega_base"):
        assert np.array_equal(floats(cols[name]), res.column(name)), name
    assert list(cols["impact"]) == list(res.impact)
    assert [int(v) for v in cols["stable"]] == [int(v) for v in res.stable]
    points = json.loads((out / "points.json").read_text())
    assert [s["omega"] for s in points["special_points"]] == \
        [s["omega"] for s in res.special_points]
    # and the library's own continuation, without the study layer, gives the same branch
    gs = g.preset("paper").replace(c0=0.5).to_system()
    with kernels.using("auto"):
        branch = g.frequency_response(gs.system, gs.base_frequency(0.25),
                                      gs.base_frequency(0.4), 15)
    first = res.column("c0") == 0.5
    assert np.array_equal(res.omega_base[first], branch.lam)


def test_simulate_files_hold_the_library_time_response(tmp_path):
    out = tmp_path / "t"
    assert main(["simulate", "--preset", "paper", "--omega", "0.3", "--periods", "4",
                 "--transient", "2", "--out", str(out)]) == 0
    ts, poi = read_csv(out / "timeseries.csv"), read_csv(out / "poincare.csv")
    gs = g.preset("paper").to_system()
    W = gs.base_frequency(0.3)
    nsp = g.integrate.default_steps_per_period(gs.system, W) \
        if hasattr(g, "integrate") else None
    from geardyn.integrate import default_record_every, default_steps_per_period, simulate

    nsp = default_steps_per_period(gs.system, W)
    r = simulate(gs.system, W, 4, transient_periods=2,
                 record_every=default_record_every(gs.system, W, nsp))
    assert np.array_equal(floats(ts["tau"]), r.tau)
    assert np.array_equal(floats(ts["x1"]), r.x[0]) and np.array_equal(floats(ts["q"]), r.q[0])
    assert np.array_equal(floats(poi["x2"]), r.poincare_x[1])


def test_compare_json_holds_the_library_comparison(tmp_path):
    out = tmp_path / "c"
    assert main(["compare", "--preset", "paper", "--omega", "0.3", "--out", str(out)]) == 0
    rec = json.loads((out / "compare.json").read_text())
    with kernels.using("auto"):
        res = g.studies.comparison(g.problem("paper"), 0.3)
    assert rec["max_relative_difference"]["overall"] == pytest.approx(
        res.max_relative_difference, rel=1e-6)
    assert rec["newmark_periods_to_settle"] == res.steady.periods
    assert res.max_relative_difference < 1e-3
