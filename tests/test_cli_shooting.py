"""The shooting solver through the studies and the command line: ``solve --solver shooting``,
``frc --solver shooting`` (with ``--at`` and the journal), and the HB cold start from a
shooting orbit. Checked against harmonic balance (to HB's accuracy) and against the exact
orbit's own properties."""

from __future__ import annotations

import json

import numpy as np
import pytest

import geardyn as g
from geardyn.cli.main import main
from geardyn.io.store import read_csv


def test_solve_shooting_writes_the_exact_orbit_and_its_multipliers(tmp_path, capsys):
    out = tmp_path / "s"
    assert main(["solve", "--preset", "paper", "--omega", "0.3", "--solver", "shooting",
                 "--out", str(out)]) == 0
    rec = json.loads((out / "solution.json").read_text())
    assert rec["solver_used"] == "shooting" and rec["converged"] and rec["status"] == "success"
    mu = rec["floquet"]["moduli"]
    assert len(mu) == 4 and mu == sorted(mu, reverse=True)
    assert rec["floquet"]["max_modulus"] == pytest.approx(mu[0])
    # harmonic balance with many harmonics converges to the exact orbit
    hb = g.studies.solve(g.problem("paper", harmonics=120), 0.3)
    el = rec["elements"][0]
    lo, hi = hb.solution.extremes(0, "q")
    assert el["q_min"] == pytest.approx(lo, abs=1e-6 * (hi - lo))
    assert el["q_max"] == pytest.approx(hi, abs=1e-6 * (hi - lo))
    assert mu[0] == pytest.approx(float(hb.stability.max_modulus), rel=1e-5)
    # the Fourier coefficients are those of the exact orbit (HB's to its truncation error)
    c = np.array(rec["coefficients"]["x1"])
    assert c.size == 2 * rec["n_harmonics"] + 1
    assert np.max(np.abs(c - hb.solution.coefficients[0, : c.size])) < 1e-6 * np.ptp(
        hb.solution.displacement(np.linspace(0, hb.solution.period, 257))[0])
    wave = read_csv(out / "waveform.csv")
    tau = np.array([float(t) for t in wave["tau"]])
    orbit = g.shoot(g.preset("paper").to_system().system, 6.0)
    assert np.allclose([float(v) for v in wave["q"]], orbit.q(tau, 0), rtol=0, atol=1e-12)


def test_shooting_on_a_time_varying_stiffness_is_a_one_line_error(tmp_path, capsys):
    cfg = tmp_path / "kvar.toml"
    cfg.write_text("[system]\nmass = [[1.0]]\ndamping = [[0.1]]\nstiffness = [[0.0]]\n"
                   "[[system.backlash]]\ncoordinate = [1.0]\nload = [1.0]\nhalf_gap = 0.5\n"
                   "stiffness_variation = [{harmonic = 1, cos = 0.2}]\n"
                   "[[system.forcing]]\ndof = 1\nharmonic = 1\ncos = 0.3\n")
    out = tmp_path / "x"
    assert main(["solve", "--config", str(cfg), "--omega", "1.0", "--solver", "shooting",
                 "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--solver shooting: needs time-invariant element stiffness" in err[0]
    assert "--solver hb" in err[0] and not out.exists()


def test_frc_shooting_finds_the_hb_folds_and_the_same_coexisting_solutions(tmp_path, capsys):
    a, b = tmp_path / "hb", tmp_path / "sh"
    base = ["frc", "--preset", "paper", "--from", "0.2", "--to", "0.45", "--at", "0.3"]
    assert main([*base, "--out", str(a)]) == 0
    assert main([*base, "--solver", "shooting", "--out", str(b)]) == 0
    # both runs say what they found there (the rows of at.csv, checked below)
    assert capsys.readouterr().out.count(
        "at omega = 0.3: 3 solution(s) on the traced curves, 2 stable") == 2
    fold = {}
    titles = {d: json.loads((d / "points.json").read_text())["plot"]["title"] for d in (a, b)}
    assert titles[a].endswith("15 harmonics")  # shooting has no harmonic basis to name
    assert titles[b].endswith("shooting (exact orbits)")
    for d in (a, b):
        pts = json.loads((d / "points.json").read_text())["special_points"]
        fold[d] = sorted(s["omega"] for s in pts if s["kind"] == "fold")
    assert len(fold[a]) == 2
    assert fold[b] == pytest.approx(fold[a], abs=2e-5)  # HB at 15 harmonics: ~1e-5
    at_hb, at_sh = read_csv(a / "at.csv"), read_csv(b / "at.csv")
    assert len(at_sh["omega"]) == len(at_hb["omega"]) == 3
    assert list(at_sh["stable"]) == list(at_hb["stable"])
    assert [float(v) for v in at_sh["amplitude"]] == pytest.approx(
        [float(v) for v in at_hb["amplitude"]], rel=1e-5)
    # each row is an exact orbit: the crossing points are converged shooting solutions
    res = g.studies.frc(g.problem("paper"), 0.2, 0.45, at=[0.3], solver="shooting")
    points = res.curves[0].branches[0][2].at(6.0)  # W = 20 omega
    assert len(points) == 3
    assert all(p.solution.converged and p.solution.residual < 1e-9 for p in points)
    mids = [r for r in res.curves[0].at_rows if r["stable"] is False]
    assert len(mids) == 1 and mids[0]["mu1_abs"] > 1


def test_journaled_shooting_curve_resumes_with_the_same_rows(tmp_path):
    from geardyn.continuation.journal import Journal

    journal = tmp_path / "j.jsonl"
    problem = g.problem("paper")
    full = g.studies.frc(problem, 0.25, 0.36, solver="shooting", journal=journal)
    assert full.success and len(full.special_points) >= 2
    records = Journal(journal).load()
    k = next(i for i, r in enumerate(records) if r.get("state", {}).get("special")) + 2
    journal.write_text("".join(json.dumps(r) + "\n" for r in records[:k]))
    again = g.studies.frc(problem, 0.25, 0.36, solver="shooting", journal=journal)
    assert again.restored_points == k - 1 and again.computed_points > 0
    assert again.rows == full.rows
    assert [s["omega"] for s in again.special_points] == [s["omega"] for s in full.special_points]


def test_hb_cold_start_from_the_shooting_orbit_where_the_static_guess_fails():
    """Table 1 with ct = 20 N m s/rad at 300 harmonics: Newton from the static state fails;
    the exact orbit gives the HB start (one Newton step), and the solution is the one the
    excitation homotopy reaches."""
    gs = g.preset("table1").replace(ct1=20.0, ct2=20.0).to_system()
    W = gs.base_frequency(0.3)
    fast = g.solve_periodic(gs.system, W, 300)
    assert fast.success and "shooting orbit" in fast.message and fast.iterations <= 3
    cold = g.solve_periodic(gs.system, W, 300, g.HBOptions(homotopy=False, shooting_start=False),
                            raise_on_failure=False)
    assert not cold.success  # the static guess alone does not converge here
    assert "try" in cold.message
