"""``geardyn paper``: the quick pipeline end to end, its report, resume, and the verdict rules."""

from __future__ import annotations

import json
import re
import time

import pytest

from geardyn.cli.main import main
from geardyn.paper import PaperSettings, stages
from geardyn.paper import claims as C

VERDICTS = {C.REPRODUCED, C.QUALITATIVE, C.NOT}


@pytest.fixture(scope="module")
def paper_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("paper") / "run"
    t0 = time.perf_counter()
    code = main(["paper", "--quick", "--out", str(out)])
    assert code == 0
    return out, time.perf_counter() - t0


def test_every_stage_writes_its_figure_and_data(paper_dir):
    out, _ = paper_dir
    state = json.loads((out / "paper.json").read_text())
    for stage in stages(PaperSettings(quick=True)):
        assert state["stages"][stage.key]["status"] == "complete", stage.key
        assert (out / stage.key / stage.png).stat().st_size > 10_000, stage.key
        manifest = json.loads((out / stage.key / "run.json").read_text())
        assert manifest["status"] == "complete"
        data = {"compare": "compare.csv", "frc": "frc.csv", "bifurcation": "motion.csv",
                "map": "map.csv" if stage.call.get("grid") else "curves.csv",
                "timing": "timing.csv", "sweep": "sweep.csv"}[stage.kind]
        assert (out / stage.key / data).is_file()
        nc = list((out / stage.key).glob("*.nc"))  # every stage has its dataset
        assert nc, stage.key


def test_report_has_a_verdict_per_claim_and_is_self_contained(paper_dir):
    out, _ = paper_dir
    md = (out / "report.md").read_text()
    html = (out / "report.html").read_text()
    for fig in ("Fig. 3", "Sec. 4", "Fig. 4", "Fig. 5(a)", "Fig. 5(b)", "Fig. 6(a)",
                "Fig. 6(b)", "Fig. 7(a)", "Fig. 7(b)"):
        rows = [ln for ln in md.splitlines() if ln.startswith(f"| {fig} |")]
        assert rows, fig
        for ln in rows:
            assert ln.split(" | ")[3] in VERDICTS, ln
    assert "13.51" in md and "78.84" in md  # the seed's timing claim is confronted
    # self-contained: every image inline, no external resource at all
    srcs = re.findall(r'src="([^"]*)"', html)
    assert len(srcs) >= len(stages(PaperSettings(quick=True)))
    assert all(s.startswith("data:image/png;base64,") for s in srcs)
    assert not re.search(r'(href|src)="(https?:)?//', html)


def test_rerun_skips_finished_stages_and_plot_redraws(paper_dir):
    out, first = paper_dir
    before = (out / "report.md").read_text()
    t0 = time.perf_counter()
    assert main(["paper", "--quick", "--out", str(out)]) == 0
    state = json.loads((out / "paper.json").read_text())
    assert all(r["status"].startswith("skipped") for r in state["stages"].values())
    assert time.perf_counter() - t0 < first  # nothing recomputed
    claims_table = [ln for ln in before.splitlines() if ln.startswith("| Fig.")]
    after = (out / "report.md").read_text()
    assert claims_table == [ln for ln in after.splitlines() if ln.startswith("| Fig.")]
    assert main(["plot", str(out)]) == 0
    assert (out / "report.html").stat().st_size > 0


def test_other_run_in_the_folder_is_refused(tmp_path, capsys):
    out = tmp_path / "x"
    assert main(["solve", "--preset", "table1", "--set", "f0=0", "--omega", "0.3",
                 "--out", str(out)]) == 0
    capsys.readouterr()
    assert main(["paper", "--quick", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--force" in err[0]


# ---- every verdict against its evidence files -------------------------------------------------


def _claim_rows(out, figure: str) -> list[list[str]]:
    md = (out / "report.md").read_text()
    rows = []
    for ln in md.splitlines():
        if ln.startswith(f"| {figure} |"):
            cells = [c.strip() for c in ln.strip("|").split(" | ")]
            rows.append(cells)
    return rows


def _verdict(rows, needle: str) -> str:
    match = [r for r in rows if needle in r[2]]
    assert len(match) == 1, (needle, rows)
    return match[0][3]


def _csv(path):
    import csv

    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def test_fig3_verdicts_follow_the_waveform_differences_in_compare_csv(paper_dir):
    """Recompute the Fig. 3 difference from the two waveforms of compare.csv (not from
    compare.json) and check each verdict against the stated bound (1e-3, regimes agree)."""
    out, _ = paper_dir
    rows = _claim_rows(out, "Fig. 3")
    for key, needle in (("fig3_waveform", "preset paper"), ("fig3_table1", "Table 1")):
        cols = _csv(out / key / "compare.csv")
        diffs = []
        for dof in ("x1", "x2"):
            hb = [float(r[f"{dof}_ihbm"]) for r in cols]
            nm = [float(r[f"{dof}_newmark"]) for r in cols]
            diffs.append(max(abs(a - b) for a, b in zip(nm, hb, strict=True))
                         / (max(hb) - min(hb)))
        rec = json.loads((out / key / "compare.json").read_text())
        assert max(diffs) == pytest.approx(rec["max_relative_difference"]["overall"])
        agree = rec["impact"][0]["agree"]
        expected = C.REPRODUCED if max(diffs) < 1e-3 and agree else C.NOT
        assert _verdict(rows, needle) == expected, (key, diffs)


def _folds_from_table(path, curve: str) -> int:
    """Turning points of omega along the traced period-1 branch, from frc.csv alone."""
    omega = [float(r["omega"]) for r in _csv(path)
             if r["curve"] == curve and r["period"] == "1"]
    steps = [b - a for a, b in zip(omega, omega[1:], strict=False) if b != a]
    return sum(1 for a, b in zip(steps, steps[1:], strict=False) if a * b < 0)


def test_fig4_verdicts_follow_the_folds_of_frc_csv(paper_dir):
    """Count the folds of the backlash curve from the omega column of frc.csv (turning
    points), check them against points.json and the verdict against the rule (two folds and
    a fold-free b = 0 curve are needed for 'reproduced')."""
    out, _ = paper_dir
    rows = _claim_rows(out, "Fig. 4")
    for key, needle in (("fig4_backlash", "preset paper"), ("fig4_table1", "Table 1")):
        folds = _folds_from_table(out / key / "frc.csv", "nonlinear")
        linear = _folds_from_table(out / key / "frc.csv", "linear")
        points = json.loads((out / key / "points.json").read_text())
        listed = [s for s in points["special_points"]
                  if s["kind"] == "fold" and s.get("curve") == "nonlinear"]
        assert folds == len(listed), key
        assert f"with backlash {folds} folds" in _verdict_row(rows, needle)
        verdict = _verdict(rows, needle)
        if folds < 2 or linear:
            assert verdict != C.REPRODUCED, key
        else:
            assert verdict in (C.REPRODUCED, C.QUALITATIVE), key
    # the seed's case shows its two folds (the paper preset exists for it)
    assert _folds_from_table(out / "fig4_backlash" / "frc.csv", "nonlinear") == 2


def _verdict_row(rows, needle: str) -> str:
    return next(r[2] for r in rows if needle in r[2])


def test_timing_verdicts_follow_timing_csv(paper_dir):
    out, _ = paper_dir
    rows = _claim_rows(out, "Sec. 4")
    for r in _csv(out / "timing" / "timing.csv"):
        ratio = float(r["newmark_seconds"]) / float(r["hb_seconds"])
        assert ratio == pytest.approx(float(r["ratio_newmark_over_hb"]))
        met = float(r["hb_error"]) <= float(r["target"]) and \
            float(r["newmark_error"]) <= float(r["target"])
        needle = "preset paper" if r["preset"] == "paper" else "Table 1"
        seed = 78.84 / 13.51  # the seed: Newmark 78.84 s, IHBM 13.51 s
        expected = (C.REPRODUCED if met and 0.5 * seed <= ratio <= 2 * seed
                    else C.QUALITATIVE if met and ratio > 1 else C.NOT)
        assert _verdict(rows, needle) == expected, r


# ---- the verdict rules on constructed evidence ------------------------------------------------


def _curve(omega, amp, stable, folds=(), jumps=None, jump_amp=None, label="1"):
    return C.Curve(label=label, omega=list(omega), amplitude=list(amp), stable=list(stable),
                   impact=["single_sided"] * len(omega), folds=list(folds),
                   jumps=jumps or {}, jump_amplitudes=jump_amp or {})


def test_coexistence_and_hardening_from_a_folded_branch():
    # a hardening branch: up to omega 3 (upper fold), back to 2 (lower fold), on to 4
    omega = [1.0, 1.5, 2.0, 2.5, 3.0, 2.5, 2.0, 2.5, 3.0, 3.5, 4.0]
    amp = [1.0, 1.5, 2.0, 3.0, 4.0, 2.5, 1.5, 1.2, 1.1, 1.0, 0.9]
    stable = [True] * 5 + [False] * 2 + [True] * 4
    c = _curve(omega, amp, stable, folds=[2.0, 3.0],
               jumps={"up_sweep_jump": 3.0, "down_sweep_jump": 2.0},
               jump_amp={"up_sweep_jump": 4.0, "down_sweep_jump": 1.5})
    assert c.coexistence() == [(2.5, 3.0)]
    assert c.hardening is True and c.hysteresis == pytest.approx(0.5)  # sampled overlap
    soft = _curve(omega, amp, stable, folds=[2.0, 3.0],
                  jumps={"up_sweep_jump": 3.0, "down_sweep_jump": 2.0},
                  jump_amp={"up_sweep_jump": 1.0, "down_sweep_jump": 4.0})
    assert soft.hardening is False
    assert _curve([1, 2, 3], [1, 2, 1], [True] * 3).coexistence() == []


def test_sweep_curve_hysteresis_and_hardening():
    omega = [1.0, 1.1, 1.2, 1.3, 1.4]
    up = [1.0, 2.0, 3.0, 4.0, 0.5]  # rides the upper branch to 1.3, then drops
    down = [1.0, 2.0, 0.6, 0.55, 0.5]  # stays low until 1.1, then jumps up
    c = C.SweepCurve("1", omega, up, down, ["single_sided"] * 10)
    assert c.has_jumps and c.hardening is True
    assert c.hysteresis == pytest.approx(0.2)
    assert C.SweepCurve("1", omega, down, up, ["x"] * 10).hardening is False
    assert not C.SweepCurve("1", omega, up, up, ["x"] * 10).has_jumps


def test_regime_claim_grades():
    values = [0.1, 0.2, 0.3, 1.5, 1.6, 2.5, 2.6]
    chaotic_then_periodic = [["chaotic"]] * 3 + [["quasi-periodic"]] * 2 + [["period-1"]] * 2
    pieces = [(0.0, 1.0, "chaotic"), (1.0, 2.0, "quasi-periodic"), (2.0, 9.0, "period-1")]
    assert C.regime_claim("F", "p", "s", pieces, values,
                          chaotic_then_periodic).verdict == C.REPRODUCED
    # chaos where the seed has quasi-periodic motion: same class, qualitative
    chaos = [["chaotic"]] * 5 + [["period-1"]] * 2
    assert C.regime_claim("F", "p", "s", pieces, values, chaos).verdict == C.QUALITATIVE
    periodic = [["period-2"]] * 7
    assert C.regime_claim("F", "p", "s", pieces, values, periodic).verdict == C.NOT


def _write_csv(path, cols: dict[str, list]) -> None:
    import csv

    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(list(cols))
        w.writerows(zip(*cols.values(), strict=True))


def test_regime_map_claim_finds_the_line_where_the_sequence_holds(tmp_path):
    """A chart whose line omega = 0.5 holds the seed's c0 sequence and whose other lines
    are periodic: reproduced, along 0.5 only; without that line: not reproduced."""
    from geardyn.paper.build import SEED_REGIMES

    seed, pieces = SEED_REGIMES["c0"]
    values = [0.2, 0.6, 1.2, 1.6, 2.4, 2.8]
    seq = ["chaotic", "chaotic", "quasi-periodic", "quasi-periodic", "periodic", "periodic"]
    cols = {k: [] for k in ("omega", "c0", "chain", "motion", "period")}
    for w in (0.4, 0.5, 0.6):
        for v, m in zip(values, seq, strict=True):
            for chain in ("static", "up", "down"):
                motion = m if w == 0.5 else "periodic"
                cols["omega"].append(w)
                cols["c0"].append(v)
                cols["chain"].append(chain)
                cols["motion"].append(motion)
                cols["period"].append(1 if motion == "periodic" else "")
    _write_csv(tmp_path / "map.csv", cols)
    c = C.regime_map_claim("F", "c0", seed, pieces, tmp_path, 0.45)
    assert c.verdict == C.REPRODUCED and "along omega = 0.5." in c.found
    keep = [i for i, w in enumerate(cols["omega"]) if w != 0.5]
    _write_csv(tmp_path / "map.csv", {k: [v[i] for i in keep] for k, v in cols.items()})
    c = C.regime_map_claim("F", "c0", seed, pieces, tmp_path, 0.45)
    assert c.verdict == C.NOT and "on no line" in c.found


def test_fold_map_claim_reads_where_the_jumps_end(tmp_path):
    """A U-shaped fold curve (two folds per line of constant c0) closing in a cusp at
    c0 = 2.5: the jump vanishes there (reproduced); the same curve cut at the map's edge
    (no cusp inside): the folds persist (not reproduced, none fewer at the end)."""
    def write(top: float, name: str = "c0") -> None:
        ps = [0.2 + (top - 0.2) * k / 40 for k in range(41)]
        left = [(0.3 - 0.04 * (p - 0.2) / (top - 0.2), p) for p in ps]
        right = [(0.4 - 0.06 * (p - 0.2) / (top - 0.2), p) for p in ps]
        pts = left + right[::-1] if top < 5 else left
        cols = {"curve": ["fold-1"] * len(pts), "kind": ["fold"] * len(pts),
                "omega": [w for w, _ in pts], name: [p for _, p in pts],
                "point": list(range(len(pts)))}
        if top >= 5:  # two separate fold curves reaching the edge
            cols2 = {"curve": ["fold-2"] * 41, "kind": ["fold"] * 41,
                     "omega": [w for w, _ in right], name: [p for _, p in right],
                     "point": list(range(41))}
            cols = {k: cols[k] + cols2[k] for k in cols}
        _write_csv(tmp_path / "curves.csv", cols)
        cusp = [{"kind": "cusp", "omega": 0.27, name: top, "status": "located",
                 "curve": "fold-1"}] if top < 5 else []
        (tmp_path / "points.json").write_text(json.dumps({"points": cusp, "options": {
            "from": 0.2, "to": 5.0, "omega_from": 0.1, "omega_to": 0.6}}))

    write(2.5)
    c = C.fold_map_claim("F", "c0", tmp_path, (0.5, 1.0, 2.0))
    assert c.verdict == C.REPRODUCED, c.found
    assert "c0 = 0.5: 2, c0 = 1: 2, c0 = 2: 2" in c.found
    assert "vanishes at c0 = 2.5" in c.found and "the cusp at 2.5" in c.found
    write(5.0)
    c = C.fold_map_claim("F", "c0", tmp_path, (0.5, 1.0, 2.0))
    assert c.verdict == C.NOT and "persist" in c.found, c.found
    # read as e0 (the seed: the jumps vanish downward) the cusp is on the wrong side
    write(2.5, "e0")
    c = C.fold_map_claim("F", "e0", tmp_path, (0.5, 1.0, 2.0))
    assert c.verdict == C.NOT and "persist" in c.found, c.found
    def bounded(top: float, k: int) -> None:  # a map of map --max-curves K
        write(top)
        rec = json.loads((tmp_path / "points.json").read_text())
        rec["notes"] = [f"max_curves {k} reached: 3 special point(s) of the start branches "
                        "not followed"]
        (tmp_path / "points.json").write_text(json.dumps(rec))

    # a bounded map: the traced folds ending says at most qualitatively
    bounded(2.5, 1)
    c = C.fold_map_claim("F", "c0", tmp_path, (0.5, 1.0, 2.0))
    assert c.verdict == C.QUALITATIVE and "may persist" in c.found, c.found
    # ... and a traced fold crossing every line to the map's end: not, with the curve named
    bounded(5.0, 2)
    c = C.fold_map_claim("F", "c0", tmp_path, (0.5, 1.0, 2.0))
    assert c.verdict == C.NOT and "fold-1 crosses every line from c0 = 0.5 to 5" in c.found


def test_family_claim_direction_matters():
    def fam(peaks, widths):
        out = []
        for i, (p, w) in enumerate(zip(peaks, widths, strict=True)):
            folds = [1.0, 1.0 + w] if w else []
            jumps = {"up_sweep_jump": 1.0 + w, "down_sweep_jump": 1.0} if w else {}
            ja = {"up_sweep_jump": p, "down_sweep_jump": p / 2} if w else {}
            if w:  # up to 1 + w on the upper branch, back to 1 (unstable), on from 1
                omega = [0.5, 1.0, 1.0 + w, 1.0 + w / 2, 1.0, 1.0 + w / 2, 1.0 + w, 1.5]
                amp = [p / 3, p / 2, p, p / 2, p / 3, p / 4, p / 5, p / 6]
                stable = [1, 1, 1, 0, 1, 1, 1, 1]
            else:
                omega, amp, stable = [0.5, 1.0, 1.5], [p / 3, p, p / 4], [1, 1, 1]
            c = _curve(omega, amp, [bool(s) for s in stable], folds, jumps, ja,
                       label=str(i + 1))
            out.append(C.Curve(**{**c.__dict__, "impact": ["double_sided"] * len(omega)
                                  if w else ["no_impact"] * len(omega)}))
        return out

    # c0: amplitude and jump range fall with c0 -> reproduced
    assert C.family_claims("F", "c0", fam([3, 2, 1], [0.2, 0.1, 0]))[0].verdict == C.REPRODUCED
    # the same curves read as e0 (the seed expects growth) -> not reproduced
    assert C.family_claims("F", "e0", fam([3, 2, 1], [0.2, 0.1, 0]))[0].verdict == C.NOT


@pytest.mark.parametrize("settings", [PaperSettings(), PaperSettings(quick=True, jobs=1)],
                         ids=["full", "quick"])
def test_every_stage_calls_the_study_its_command_line_names(settings):
    """The paper calls the studies directly; each stage's ``argv`` (shown in the report and
    recorded in run.json) must be the command that computes the same thing."""
    from geardyn.cli.main import build_parser
    from geardyn.io.config import parse_set

    for stage in stages(settings):
        if not stage.argv:
            continue
        args = build_parser(stage.argv[0]).parse_args([*stage.argv, "--out", "x"])
        c = stage.call
        assert args.command == stage.kind
        assert args.preset == c["preset"]
        assert parse_set(args.sets) == dict(c.get("sets") or {})
        if stage.kind == "compare":
            assert args.omega == c["omega"]
        elif stage.kind == "frc":
            assert (args.start, args.stop, args.max_points) == (c["start"], c["stop"],
                                                               c["max_points"])
            assert args.compare_linear == bool(c.get("compare_linear"))
            fam = c.get("family")
            assert args.family == ((fam[0], list(fam[1])) if fam else None)
            assert args.max_step == c.get("max_step")
            assert (args.solver or "hb") == c.get("solver", "hb")
        elif stage.kind == "map":
            from geardyn.cli import map as map_cli
            from geardyn.paper.run import map_options

            # the same inputs, field by field (the curves' starts and bounds included)
            assert map_cli.options(args).identity() == map_options(c).identity(), stage.key
            assert args.jobs == c.get("jobs")
        else:
            assert (args.param, args.start, args.stop, args.steps) == (
                c["param"], c["start"], c["stop"], c["steps"])
            assert (args.mode, args.runs, args.transient, args.record) == (
                c["mode"], c["runs"], c["transient"], c["record"])
            assert args.hb == bool(c.get("hb")) and args.omega == c.get("omega")
            assert args.jobs == c.get("jobs")


def test_the_kernels_are_compiled_or_loaded_on_both_cores_before_the_stages(paper_dir):
    """Both parts ran in the pool before the first stage (two lanes on this 2-core machine),
    and each reports its wall time and the compilation it paid (0 when loaded)."""
    from geardyn.paper.warm import PARTS
    from geardyn.sweeps.executor import cpu_count

    out, _ = paper_dir
    state = json.loads((out / "paper.json").read_text())
    if cpu_count() < 2:
        assert "kernels" not in state
        return
    rec = state["kernels"]
    assert set(rec["parts"]) == set(PARTS)
    assert all("error" not in p and p["seconds"] >= p["compile_s"] >= 0.0
               for p in rec["parts"].values())
    assert rec["seconds"] > 0.0
    assert rec["compile_s"] == pytest.approx(sum(p["compile_s"] for p in rec["parts"].values()))


def test_timing_runs_first_and_the_serial_stages_queue_beside_the_parallel_ones(paper_dir):
    from geardyn.paper.run import execution_order, runs_beside

    plan = stages(PaperSettings(quick=True))
    order = [plan[i] for i in execution_order(plan)]
    assert order[0].kind == "timing" and all(s.kind != "timing" for s in order[1:])
    beside = [runs_beside(s) for s in order[1:]]
    assert any(beside) and beside == sorted(beside, reverse=True)
    assert sorted(execution_order(plan)) == list(range(len(plan)))
    # the serial kinds and the curve-tracing maps beside; the diagrams and charts on the pool
    assert {s.kind for s in plan if runs_beside(s)} == {"compare", "frc", "map"}
    assert all(s.call["curves"] != "none" for s in plan if runs_beside(s) and s.kind == "map")
    assert all(not runs_beside(s) for s in plan if s.kind in ("bifurcation", "sweep"))
    out, _ = paper_dir
    state = json.loads((out / "paper.json").read_text())
    assert list(state["stages"]) == [s.key for s in plan]  # recorded in the plan's order
    assert all(r["exit"] == 0 for r in state["stages"].values())
