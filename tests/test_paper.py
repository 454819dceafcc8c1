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
        else:
            assert (args.param, args.start, args.stop, args.steps) == (
                c["param"], c["start"], c["stop"], c["steps"])
            assert (args.mode, args.runs, args.transient, args.record) == (
                c["mode"], c["runs"], c["transient"], c["record"])
            assert args.hb == bool(c.get("hb")) and args.omega == c.get("omega")
            assert args.jobs == c.get("jobs")
