"""Two-parameter maps (studies/maps.py, studies/chart.py, cli/map.py): the regime chart
against ``geardyn bifurcation`` runs along lines of the map, the boundary curves against
the chart read as a person reads it (the chains disagree between the fold curves, contact
starts at the grazing curve), the command's files and bad input."""

from __future__ import annotations

import json

import numpy as np
import pytest

import geardyn as g
from geardyn.analysis.poincare import RecordSettings
from geardyn.cli.main import main
from geardyn.continuation.twoparameter import crossings
from geardyn.io.config import loads_config
from geardyn.io.store import read_csv
from geardyn.studies.maps import _hb_family
from oscillators import PRELOAD, SPRING

FORCE = "system.forcing[1].cos"
SETTINGS = RecordSettings(transient=200, record=40)


@pytest.fixture(scope="module")
def spring_map():
    problem = loads_config(SPRING)
    result = g.studies.map(problem, FORCE, 0.05, 0.4, 0.8, 1.5, grid=(15, 4),
                           curves=["fold", "grazing"], settings=SETTINGS)
    return problem, result


def _crossings(problem, result, kind, p):
    fam = _hb_family(problem, FORCE)
    out = []
    for t in result.curves:
        if t.curve.kind == kind:
            out += [float(q.A[-1]) for q in crossings(fam, t.curve, p)]
    return sorted(out)


def test_chains_disagree_exactly_between_the_fold_curves(spring_map):
    """Read the map: where the fold curves give two stable branches (between the folds at
    that forcing), the up chain (following the resonance up) and the down chain (coming
    from above) sit on different attractors; everywhere else they agree."""
    problem, result = spring_map
    assert result.success
    chart = result.chart
    omegas = np.array(chart.plan.omegas)
    up, down = chart.grid("up", "amplitude"), chart.grid("down", "amplitude")
    margin = 0.02
    inside_seen = 0
    for j, p in enumerate(chart.plan.values):
        folds = _crossings(problem, result, "fold", p)
        lo, hi = (folds[0], folds[-1]) if len(folds) == 2 else (np.inf, -np.inf)
        for i, w in enumerate(omegas):
            scale = max(up[j, i], down[j, i])
            if lo + margin < w < hi - margin:
                inside_seen += 1
                assert abs(up[j, i] - down[j, i]) > 0.3 * scale, (p, w)
            elif w < lo - margin or w > hi + margin:
                assert abs(up[j, i] - down[j, i]) <= 1e-3 * scale, (p, w)
    assert inside_seen >= 4
    # below the cusp there are no folds and no hysteresis
    cusp = next(c for c in result.codim2 if c["kind"] == "cusp")
    assert chart.plan.values[0] < cusp[FORCE]
    np.testing.assert_allclose(up[0], down[0], rtol=1e-3)


def test_contact_begins_at_the_grazing_curve(spring_map):
    """Up chain: in contact from the lower grazing frequency to the upper fold (where it
    jumps off the resonance); down chain: from the lower grazing frequency to the grazing
    at the lower fold; no contact anywhere below the grazing curve's lowest forcing."""
    problem, result = spring_map
    chart = result.chart
    omegas = np.array(chart.plan.omegas)
    turning = [c for c in result.codim2 if c["kind"] == "grazing_turning"]
    assert turning
    margin = 0.02
    for j, p in enumerate(chart.plan.values):
        graze = _crossings(problem, result, "grazing", p)
        folds = _crossings(problem, result, "fold", p)
        up, down = chart.grid("up", "impact")[j], chart.grid("down", "impact")[j]
        if p < turning[0][FORCE]:
            assert not graze and set(up) == set(down) == {"no_contact"}
            continue
        g_lo, g_hi = graze[0], graze[-1]
        f_hi = folds[-1] if folds else g_hi
        for i, w in enumerate(omegas):
            near = min(abs(w - x) for x in (g_lo, g_hi, f_hi)) < margin
            if near:
                continue
            assert (up[i] != "no_contact") == (g_lo < w < f_hi), (p, w, up[i])
            assert (down[i] != "no_contact") == (g_lo < w < g_hi), (p, w, down[i])


def test_chart_agrees_with_bifurcation_runs_along_lines_of_the_map(tmp_path):
    """Each chain of a row of the chart is the bifurcation diagram in omega at that
    parameter value: ``geardyn bifurcation --mode fresh|up|down`` gives the same classes,
    periods and Lyapunov exponents, cell by cell."""
    problem = loads_config(PRELOAD)
    omegas = (0.35, 0.45, 0.55, 0.62, 0.7, 0.85)
    result = g.studies.map(problem, FORCE, 0.15, 0.25, omegas[0], omegas[-1],
                           grid=(len(omegas), 2), curves=["fold"], starts=1,
                           settings=SETTINGS)
    chart = result.chart
    assert np.allclose(chart.plan.omegas, np.linspace(omegas[0], omegas[-1], len(omegas)))
    config = tmp_path / "preload.toml"
    config.write_text(PRELOAD)
    for j, value in enumerate(chart.plan.values):
        for mode, chain in (("fresh", "static"), ("up", "up"), ("down", "down")):
            out = tmp_path / f"bif-{j}-{mode}"
            argv = ["bifurcation", "--config", str(config), "--set", f"{FORCE}={value!r}",
                    "--param", "omega", "--from", repr(chart.plan.omegas[0]), "--to",
                    repr(chart.plan.omegas[-1]), "--steps", str(len(omegas)), "--mode", mode,
                    "--transient", "200", "--record", "40", "--jobs", "1", "--out", str(out)]
            assert main(argv) == 0
            rows = read_csv(out / "motion.csv")
            labels = chart.grid(chain)[j]
            periods = chart.grid(chain, "period")[j]
            lyap = chart.grid(chain, "lyapunov")[j]
            for i, w in enumerate(chart.plan.omegas):
                k = [float(v) for v in rows["param"]].index(w)
                motion, period = rows["motion"][k], rows["period"][k]
                expect = f"period-{period}" if motion == "periodic" else motion
                assert labels[i] == expect, (value, chain, w)
                assert periods[i] == (int(period) if period else 0)
                assert lyap[i] == pytest.approx(float(rows["lyapunov"][k]), rel=1e-12)
                assert chart.grid(chain, "impact")[j][i] == rows["impact"][k]
    assert {c.motion.label for c in chart.cells} - {"period-1"}  # not a trivial chart


# -- the command ------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def map_run(tmp_path_factory):
    d = tmp_path_factory.mktemp("map")
    config = d / "spring.toml"
    config.write_text(SPRING)
    argv = ["map", "--config", str(config), "--param", FORCE, "--from", "0.05", "--to", "0.4",
            "--omega-from", "0.8", "--omega-to", "1.5", "--grid", "6x3", "--curves",
            "fold,grazing", "--transient", "100", "--record", "20", "--jobs", "1",
            "--out", str(d / "out")]
    assert main(argv) == 0
    return d, argv


def test_map_writes_the_contract_files(map_run):
    d, _ = map_run
    out = d / "out"
    for name in ("curves.csv", "points.json", "map.csv", "map.png", "map.nc", "config.toml",
                 "run.json"):
        assert (out / name).is_file(), name
    curves = read_csv(out / "curves.csv")
    assert list(curves)[:5] == ["curve", "kind", "omega", FORCE, "amplitude"]
    assert set(curves["kind"]) == {"fold", "grazing"}
    cells = read_csv(out / "map.csv")
    assert list(cells)[:7] == ["omega", FORCE, "chain", "motion", "period", "lyapunov",
                               "impact"]
    assert len(cells["omega"]) == 6 * 3 * 3
    assert {(c, float(w), float(p)) for c, w, p in zip(cells["chain"], cells["omega"],
                                                        cells[FORCE], strict=True)} == {
        (c, w, p) for c in ("static", "up", "down") for w in np.linspace(0.8, 1.5, 6)
        for p in np.linspace(0.05, 0.4, 3)}
    points = json.loads((out / "points.json").read_text())
    assert points["points"]
    for p in points["points"]:
        assert {"kind", "omega", FORCE, "located", "status", "curve"} <= set(p)
        assert p["status"] == ("located" if p["located"] else "bracketed")
    assert any(p["kind"] == "cusp" for p in points["points"])
    manifest = json.loads((out / "run.json").read_text())
    assert manifest["status"] == "complete" and manifest["command"] == "map"
    import xarray as xr

    with xr.open_dataset(out / "map.nc", engine="scipy") as ds:
        assert ds["motion"].shape == (3, 3, 6)
        assert json.loads(ds.attrs["parameters"])["system"]["damping"] == [[0.08]]
        assert ds.attrs["command_line"].startswith("geardyn map")


def test_map_resumes_from_its_chunks_and_replots_the_same_png(map_run, capsys):
    d, argv = map_run
    out = d / "out"
    before = {n: (out / n).read_bytes() for n in ("map.csv", "curves.csv", "map.png",
                                                  "points.json")}
    assert main(argv) == 0
    manifest = json.loads((out / "run.json").read_text())
    assert manifest["computed_chunks"] == 0 and manifest["resumed_chunks"] > 0
    for name, data in before.items():
        assert (out / name).read_bytes() == data, name
    assert main(["plot", str(out)]) == 0
    assert (out / "map.png").read_bytes() == before["map.png"]


def test_command_files_are_the_library_results(map_run, tmp_path):
    """The command is one library call: the same curves, points and cells (the command runs
    the NumPy kernels for small bases, the library the compiled ones: the same numbers to
    round-off)."""
    d, _ = map_run
    result = g.studies.map(loads_config(SPRING), FORCE, 0.05, 0.4, 0.8, 1.5, grid=(6, 3),
                           curves=["fold", "grazing"],
                           settings=RecordSettings(transient=100, record=20))
    result.write(tmp_path / "lib")
    for name, text in (("curves.csv", ("curve", "kind", "detail", "point")),
                       ("map.csv", ("chain", "motion", "period", "impact", "flank"))):
        lib, cli = read_csv(tmp_path / "lib" / name), read_csv(d / "out" / name)
        assert list(lib) == list(cli) and len(lib["omega"]) == len(cli["omega"])
        for col in lib:
            if col in text:
                assert lib[col] == cli[col], (name, col)
            elif col != "error":
                np.testing.assert_allclose(np.array(lib[col], dtype=float),
                                           np.array(cli[col], dtype=float), rtol=1e-7,
                                           atol=1e-10, err_msg=f"{name} {col}")
    lib = json.loads((tmp_path / "lib" / "points.json").read_text())["points"]
    cli = json.loads((d / "out" / "points.json").read_text())["points"]
    assert [(p["kind"], p["status"], p["curve"]) for p in lib] == \
        [(p["kind"], p["status"], p["curve"]) for p in cli]
    for a, b in zip(lib, cli, strict=True):
        assert a["omega"] == pytest.approx(b["omega"], rel=1e-7)
        assert a[FORCE] == pytest.approx(b[FORCE], rel=1e-7)


def test_curves_none_is_the_chart_alone(map_run):
    """``curves=()`` (``--curves none``): no start branch, no curve, the same cells as the
    full map's chart on the same grid."""
    d, _ = map_run
    result = g.studies.map(loads_config(SPRING), FORCE, 0.05, 0.4, 0.8, 1.5, grid=(6, 3),
                           curves=(), settings=RecordSettings(transient=100, record=20))
    assert result.success and result.curves == [] and result.codim2 == []
    cli = read_csv(d / "out" / "map.csv")
    table = result.map_table()
    assert table["motion"] == cli["motion"] and table["chain"] == cli["chain"]
    np.testing.assert_allclose(np.array(table["amplitude"], dtype=float),
                               np.array(cli["amplitude"], dtype=float), rtol=1e-7, atol=1e-10)


@pytest.mark.parametrize("extra, needle", [
    (["--grid", "0x3"], "--grid"),
    (["--grid", "4"], "--grid"),
    (["--curves", "fold,cusp"], "--curves"),
    (["--solver", "shoot"], "--solver: one of hb, shooting (got 'shoot')"),
    (["--solver", "collocation"], "--solver"),
    (["--integrator", "rk4"], "--integrator"),
    (["--curves", "none", "--no-grid"], "--curves none: nothing to compute"),
    (["--omega-to", "0.8"], "--omega-to"),
    (["--to", "0.05"], "--to"),
    (["--start-values", "0.2,0.5"], "--start-values: each value within [0.05, 0.4] (got 0.5)"),
    (["--start-values", "a"], "--start-values"),
    (["--start-max-step", "0"], "--start-max-step"),
    (["--max-curves", "0"], "--max-curves"),
])
def test_bad_input_is_one_line_exit_2_and_nothing_written(tmp_path, capsys, extra, needle):
    config = tmp_path / "spring.toml"
    config.write_text(SPRING)
    out = tmp_path / "never"
    argv = ["map", "--config", str(config), "--param", FORCE, "--from", "0.05", "--to", "0.4",
            "--omega-from", "0.8", "--omega-to", "1.5", "--out", str(out)]
    # later options win: replace the defaults above by the extra ones
    for k in range(0, len(extra), 2):
        if extra[k] in argv:
            i = argv.index(extra[k])
            del argv[i:i + 2]
    assert main(argv + extra) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and needle in err[0]
    assert not out.exists()


def test_a_gear_map_needs_a_gear_parameter_and_a_system_map_a_key_path(tmp_path, capsys):
    config = tmp_path / "spring.toml"
    config.write_text(SPRING)
    assert main(["map", "--config", str(config), "--param", "c0", "--from", "0.5", "--to",
                 "1", "--omega-from", "0.8", "--omega-to", "1.5", "--out",
                 str(tmp_path / "a")]) == 2
    assert "--param c0: a generic [system] takes a config key path" in capsys.readouterr().err
    assert main(["map", "--preset", "paper", "--param", "system.damping[1][1]", "--from",
                 "0.5", "--to", "1", "--omega-from", "0.2", "--omega-to", "0.4", "--out",
                 str(tmp_path / "b")]) == 2
    assert "must be a gear parameter" in capsys.readouterr().err
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()


def test_gear_map_curves_in_rotational_frequency(tmp_path):
    """Paper preset over (omega, c0): omega is w1/w0 (W = 20 omega); the lower fold of the
    primary resonance goes past c0 = 2.8 where it detaches as an isola."""
    out = tmp_path / "gear"
    assert main(["map", "--preset", "paper", "--param", "c0", "--from", "2.0", "--to", "3.0",
                 "--omega-from", "0.2", "--omega-to", "0.45", "--no-grid", "--curves", "fold",
                 "--starts", "1", "--out", str(out)]) == 0
    assert not (out / "map.csv").exists()
    curves = read_csv(out / "curves.csv")
    omega, W = (np.array(curves[k], dtype=float) for k in ("omega", "W"))
    np.testing.assert_allclose(W, 20.0 * omega, rtol=1e-12)
    points = json.loads((out / "points.json").read_text())
    assert any(p["kind"] == "isola_merge" and 2.7 < p["c0"] < 2.9 for p in points["points"])
    assert "c0 [dimensionless]" == points["plot"]["y_label"]


def test_map_result_traces_the_isola_at_a_parameter_value():
    result = g.studies.map("paper", "c0", 2.0, 3.0, 0.2, 0.45, grid=None, curves=["fold"],
                           starts=1)
    merge = next(p for p in result.codim2 if p["kind"] == "isola_merge")
    branches = result.isolas(merge["curve"], 2.9)
    assert branches and any(b.meta["closed"] for b in branches)
    with pytest.raises(g.ConfigError, match="not a fold curve"):
        result.isolas("grazing-9", 2.9)


def test_period_doubling_curve_separates_period_one_from_period_two():
    """Paper preset over (omega, c0): left of the period-doubling curve every chain settles
    on a period-1 attractor, right of it on a period-2 one."""
    problem = g.problem("paper")
    result = g.studies.map(problem, "c0", 0.5, 2.5, 0.38, 0.46, grid=(9, 2),
                           curves=["pd"], starts=1)
    assert [t.curve.kind for t in result.curves] == ["period_doubling"]
    fam = _hb_family(problem, "c0")
    chart = result.chart
    fmap = problem.frequency
    for j, p in enumerate(chart.plan.values):
        (pd,) = [fmap.omega(q.A[-1]) for q in crossings(fam, result.curves[0].curve, p)]
        for chain in ("static", "up", "down"):
            labels = chart.grid(chain)[j]
            for i, w in enumerate(chart.plan.omegas):
                if w < pd - 0.005:
                    assert labels[i] == "period-1", (p, chain, w)
                elif w > pd + 0.005:
                    assert labels[i] == "period-2", (p, chain, w)


def test_isola_birth_is_a_small_closed_branch_on_its_side_only():
    """The preloaded impact oscillator: a fold curve turns in the forcing where an isola is
    born (definite reduced Hessian). Just past it, the branch through the fold curve's
    point is a small closed curve, growing as the square root of the distance (the
    quadratic normal form), that the frequency continuation from the end of the range does
    not meet; before it the fold curve has no point there. (A little further, at the
    isola_merge point, the isola joins the branch.)"""
    from geardyn.continuation.frc import frequency_response
    from geardyn.continuation.twoparameter import trace_isola

    problem = loads_config(PRELOAD)
    key = "system.forcing[2].cos"
    result = g.studies.map(problem, key, 0.05, 0.4, 0.3, 1.2, grid=None, curves=["fold"])
    birth = [c for c in result.codim2 if c["kind"] == "isola"]
    assert len(birth) == 1 and birth[0]["located"]
    c = birth[0]
    side = 1.0 if "p >" in c["detail"] else -1.0
    curve = next(t.curve for t in result.curves if t.id == c["curve"])
    fam = _hb_family(problem, key)
    extents = []
    for d in (1e-4, 9e-4):
        p = c[key] + side * d
        near = [q for q in crossings(fam, curve, p) if abs(q.A[-1] - c["W"]) < 0.05]
        assert near
        iso = trace_isola(fam, near[0].A[:-1], near[0].A[-1], p, (0.3, 1.2))
        assert iso.meta["closed"]
        extents.append(np.ptp(iso.lam))
        main = frequency_response(fam.system(p), 1.2, 0.3, BASIS_OF(problem), stability=False)
        for q in iso.points[::5]:
            # no point of the branch from the end comes near the isola's points
            dist = min(np.hypot(b.lam - q.lam, b.solution.amplitude() - q.solution.amplitude())
                       for b in main.points)
            assert dist > 1e-3
    assert 2.4 < extents[1] / extents[0] < 3.6  # sqrt(9) = 3
    merge = [m for m in result.codim2 if m["kind"] == "isola_merge" and m["curve"] == c["curve"]]
    assert merge and abs(merge[0][key] - c[key]) > 9e-4  # the isola is still detached
    before = c[key] - side * 3e-4
    assert not [q for q in crossings(fam, curve, before) if abs(q.A[-1] - c["W"]) < 0.02]


def BASIS_OF(problem):  # noqa: N802 - a helper of the test above
    return problem.basis()


def test_max_curves_keeps_the_sweeps_jumps_first(spring_map):
    """``start_at`` / ``max_curves``: one start branch at a given forcing, one curve. The
    spring's two folds (both sweep jumps: the first and last along the branch) lie on one
    fold curve (they merge in a cusp), so one curve holds both, the same as the unbounded
    map's; the grazing points it leaves are said in the notes."""
    problem, full = spring_map
    one = g.studies.map(problem, FORCE, 0.05, 0.4, 0.8, 1.5, grid=None,
                        curves=["fold", "grazing"], start_at=[0.3], max_curves=1,
                        start_max_step=0.01)
    assert one.success and len(one.curves) == 1
    kept = one.curves[0]
    assert kept.source[FORCE] == 0.3 and kept.curve.kind == "fold"
    folds = _crossings(problem, full, "fold", 0.3)
    W_kept = sorted(float(q.A[-1]) for q in crossings(_hb_family(problem, FORCE), kept.curve,
                                                       0.3))
    assert len(folds) == 2
    np.testing.assert_allclose(W_kept, folds, rtol=0, atol=1e-7)
    assert any(n.startswith("max_curves 1 reached:") for n in one.notes), one.notes
    # unbounded from the same start: the fold curve and the grazing curves, no such note
    every = g.studies.map(problem, FORCE, 0.05, 0.4, 0.8, 1.5, grid=None,
                          curves=["fold", "grazing"], start_at=[0.3])
    assert len(every.curves) > 1 and not any("max_curves" in n for n in every.notes)


def test_finished_curves_survive_an_interruption(tmp_path, monkeypatch):
    """The curves journal: a rerun after a stop restores the finished curves and traces
    only the others, to the same curves (ids, points, codimension-2 points); after a
    finished curve stage nothing is recomputed at all."""
    import geardyn.continuation.twoparameter as tp
    import geardyn.studies.maps as M

    problem = loads_config(SPRING)
    journal = tmp_path / "curves.journal.jsonl"
    kw = dict(grid=None, curves=["fold", "grazing"], start_at=[0.3])
    full = g.studies.map(problem, FORCE, 0.05, 0.4, 0.8, 1.5, journal=journal, **kw)
    assert full.success and len(full.curves) >= 2
    lines = journal.read_text().splitlines()
    assert len(lines) == len(full.curves) + 2  # header, one per curve, done
    # a run stopped after its first curve: the header and that curve's line
    journal.write_text("\n".join(lines[:2]) + "\n")
    calls = []
    real = tp.continue_boundary
    monkeypatch.setattr(tp, "continue_boundary", lambda *a, **k: calls.append(1) or real(*a, **k))
    again = g.studies.map(problem, FORCE, 0.05, 0.4, 0.8, 1.5, journal=journal, **kw)
    assert len(calls) == len(full.curves) - 1
    a, b = full.curves_table(), again.curves_table()
    assert a["curve"] == b["curve"] and a["kind"] == b["kind"]
    for k in ("omega", FORCE, "amplitude"):
        np.testing.assert_allclose(b[k], a[k], rtol=0, atol=1e-12)
    assert [p["kind"] for p in again.codim2] == [p["kind"] for p in full.codim2]
    # finished: no start branch, no curve computed
    monkeypatch.setattr(M, "_start_branch", lambda *a, **k: pytest.fail("recomputed"))
    done = g.studies.map(problem, FORCE, 0.05, 0.4, 0.8, 1.5, journal=journal, **kw)
    assert done.curves_table() == again.curves_table() and done.notes == again.notes
