"""Assemble ``report.md`` and ``report.html`` from the stage outputs of a ``geardyn paper``
folder: the choices, the claims table with verdicts, the timing, every figure."""

from __future__ import annotations

import json
import math
import os
import platform
from pathlib import Path
from typing import Any

from geardyn.paper import (
    BIF_F0,
    BIF_OMEGA,
    BIF_RANGES,
    F0_FOLD_MAP,
    F0_FOLD_OMEGA,
    F0_FOLD_START,
    FAMILIES,
    FIG3_OMEGA,
    FOLD_MAPS,
    FRC_FROM,
    FRC_TO,
    MAP_OMEGA,
    REGIME_MAPS,
    PaperSettings,
    stages,
)
from geardyn.paper import claims as C
from geardyn.paper.report import Block, Code, Figure, Heading, Para, Table, to_html, to_markdown

#: the regimes the seed quotes for its bifurcation diagrams (Sec. 4.2-4.4)
SEED_REGIMES = {
    "c0": ("chaotic for c0 < 0.96, quasi-periodic for 0.95 < c0 < 2, tending to 1T-periodic "
           "for c0 > 2", [(0.0, 0.96, "chaotic"), (0.95, 2.0, "quasi-periodic"),
                          (2.0, math.inf, "period-1")]),
    "e0": ("1T-periodic for e0 < 0.48, quasi-periodic for 0.48 < e0 < 0.79, then "
           "non-periodic", [(0.0, 0.48, "period-1"), (0.48, 0.79, "quasi-periodic"),
                            (0.79, math.inf, "non-periodic")]),
    "f0": ("quasi-periodic for f0 < 0.5, chaotic for 0.5 < f0 < 2.68, 1T-periodic for "
           "f0 > 2.68", [(0.0, 0.5, "quasi-periodic"), (0.5, 2.68, "chaotic"),
                         (2.68, math.inf, "period-1")]),
}


def choices(settings: PaperSettings) -> Table:
    """What the seed leaves open, our choice, and why."""
    fam = {k: ", ".join(f"{v:g}" for v in vs) for k, vs in FAMILIES.items()}
    rows = [
        ("half backlash b", "2e-5 m (preset paper; Table 1 as printed: b = bc = 1e-5 m)",
         "not in Table 1; with b = 2 bc the gap is comparable to the static transmission "
         "error em = 2e-5 m, so contact is lost and the curves bend (Fig. 4)"),
        ("characteristic length bc", "1e-5 m", "not given; it only scales the dimensionless "
         "coordinates (x = r theta / bc); every result is also given in metres (rms_dte_m)"),
        ("shaft damping ct1 = ct2", "20 N m s/rad in preset paper (Table 1: 500)",
         "with 500 the modes are damped at 56 % and 31 % of critical and c0 (which scales only "
         "cm) barely acts: no jump, no c0 effect can appear (Table 1 rows below show it)"),
        ("e0, f0 of the base case", "e0 = 0.3, f0 = 0 (preset paper)", "not given; e0 = 0.3 "
         "excites the jumps of Fig. 4, f0 = 0 makes the mesh the base frequency (15 "
         "harmonics suffice)"),
        ("frequency on the x-axis", f"omega = w1/w0 (rotational), range {FRC_FROM:g} to "
         f"{FRC_TO:g}; the mesh frequency is 20 omega",
         "the seed does not say; the range holds both linear natural frequencies "
         "(omega 0.2 and 0.374) and every jump"),
        ("amplitude measure", "half the peak-to-peak of q = x1 - x2 (dimensionless)",
         "the relative mesh displacement is what the backlash acts on; rms_dte_m in frc.csv "
         "gives the RMS dynamic transmission error in metres"),
        ("harmonic count", "15 per mesh harmonic (the CLI default): 15 with f0 = 0, 300 with "
         "torque fluctuation (the base is then the rotation, the mesh its 20th harmonic)",
         "15 mesh harmonics put the HB waveform within 5e-5 of the peak-to-peak of Newmark "
         "(Fig. 3 rows); the timing rows use as many as equal accuracy needs"),
        ("Fig. 7(b) method", "shooting continuation of the exact periodic orbits (frc "
         "--solver shooting), from both ends of the range where a curve turns back; up- and "
         f"down-sweeps of Newmark ({settings.sweep_points} frequencies, "
         f"{settings.sweep_periods[0]} base periods each) as a cross-check",
         "with f0 > 0 the base is the rotation and the mesh its 20th harmonic: HB needs "
         ">= 100 harmonics and crawls through the superharmonic wiggles, while every "
         "shooting point is an exact orbit with its exact multipliers, so the curves show "
         "the folds and the unstable branches; the sweeps show what a slow sweep sees"),
        ("values per curve", f"c0 = {fam['c0']}; e0 = {fam['e0']}; f0 = {fam['f0']}",
         "three values as the seed, spanning its bifurcation ranges"),
        ("bifurcation operating point", f"omega = {BIF_OMEGA:g}, f0 = {BIF_F0:g} for the c0 "
         f"and e0 diagrams, preset paper otherwise; ranges c0 {BIF_RANGES['c0']}, e0 "
         f"{BIF_RANGES['e0']}, f0 {BIF_RANGES['f0']}",
         "the seed gives none. With f0 = 0 every scan we ran (omega 0.1-0.85, c0 0.02-3, "
         "e0 0.05-2) found only periodic motion (period 1-6); torque fluctuation near the "
         "period-2 region (omega about 0.45) gives chaos (docs/reproduction.md)"),
        ("bifurcation sweep", f"up-sweep (state carried over), two chains (static "
         f"equilibrium and a seeded perturbation), {settings.bif_periods[0]} transient + "
         f"{settings.bif_periods[1]} recorded base periods, {settings.bif_steps} values; a "
         "transient ends early once periodic to 1e-12 (--settle-tol), and with the exact "
         "integrator a settled window is its one cycle, its exponent the exact Floquet one",
         "as a slowly varied experiment; two chains expose coexisting attractors"),
        ("maps", f"regime charts over (omega, c0), (omega, e0) at f0 = {BIF_F0:g} and over "
         f"(omega, f0) with f0 from {REGIME_MAPS['f0'][0]:g}, omega {MAP_OMEGA[0]:g} to "
         f"{MAP_OMEGA[1]:g} ({settings.regime_map_grid[0]} x {settings.regime_map_grid[1]}, "
         f"three chains, exact integrator); fold curves over (omega, c0) and (omega, e0) at "
         f"f0 = 0 (c0 {FOLD_MAPS['c0'][0]:g} to {FOLD_MAPS['c0'][1]:g}, e0 "
         f"{FOLD_MAPS['e0'][0]:g} to {FOLD_MAPS['e0'][1]:g}) over a "
         f"{settings.fold_map_grid[0]} x {settings.fold_map_grid[1]} chart; fold curves "
         f"over (omega, f0), f0 {F0_FOLD_MAP[0]:g} to {F0_FOLD_MAP[1]:g}, by shooting from "
         f"the {settings.f0_map_curves} sweep jump(s) of the f0 = {F0_FOLD_START:g} curve "
         f"(omega {F0_FOLD_OMEGA[0]:g} to {F0_FOLD_OMEGA[1]:g}), no chart",
         "the charts hold the bifurcation diagrams as their line omega = "
         f"{BIF_OMEGA:g} and ask whether the seed's regime sequence occurs on any line; the "
         "fold curves hold the families' folds and show where their jumps end (cusps). Over "
         "(omega, f0) the HB base is the rotation (300 harmonics), too slow, so the fold "
         "curves are exact-orbit shooting curves; the curves there have dozens of "
         "superharmonic-wiggle folds that end within about 0.1 in f0 at cusps and grazing "
         "corners, so only the folds where a full up- and down-sweep jump are followed "
         "(map --max-curves): the verdict asks whether those jumps end"),
        ("Poincare section", "once per base period at phase 0 of every excitation",
         "with f0 > 0 the base is the rotation (20 mesh periods): sampling per mesh period "
         "would show 20 points of a periodic orbit and look quasi-periodic"),
        ("motion classes", "period-n: points return within 1e-3 of the scale; chaotic: "
         "largest Lyapunov exponent > 0.02 per base period; quasi-periodic: non-periodic "
         "with exponent within 0.02 of 0",
         "the exponent comes from the tangent dynamics of the piecewise-linear flow, not "
         "from the look of the diagram"),
    ]
    return Table(("item", "our choice", "reason"), tuple(rows))


def _machine() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{cpu}, {os.cpu_count()} cores, Python {platform.python_version()}"


def evaluate(root: Path) -> list[C.Claim]:
    """Every claim row that the finished stages support (missing stages give no rows)."""
    rows: list[C.Claim] = []

    def guarded(fn, *a):
        try:
            out = fn(*a)
            rows.extend(out if isinstance(out, list) else [out])
        except (OSError, KeyError, ValueError) as exc:
            rows.append(C.Claim(a[0] if isinstance(a[0], str) else "?", "(stage output)",
                                f"unreadable: {type(exc).__name__}: {exc}", C.MISSING, ""))

    guarded(C.waveform_claim, "Fig. 3", root / "fig3_waveform", "preset paper")
    guarded(C.waveform_claim, "Fig. 3", root / "fig3_table1", "Table 1")
    if (root / "timing" / "timing.json").is_file():
        rows.extend(C.timing_claims(root / "timing"))
    guarded(C.backlash_claims, "Fig. 4", root / "fig4_backlash", "preset paper")
    guarded(C.backlash_claims, "Fig. 4", root / "fig4_table1", "Table 1 (f0 = 0)")
    if (root / "fig4_poincare" / "poincare.csv").is_file():
        guarded(C.sweep_jump_claim, "Fig. 4", root / "fig4_poincare",
                root / "fig4_backlash")
    number = {"c0": 5, "e0": 6, "f0": 7}
    for name in ("c0", "e0", "f0"):
        d = root / f"fig{number[name]}a_{name}"
        if (d / "motion.csv").is_file():
            values, motions = C.motion_table(d)
            seed, pieces = SEED_REGIMES[name]
            rows.append(C.regime_claim(f"Fig. {number[name]}(a)", name, seed, pieces,
                                       values, motions))
        d = root / f"fig{number[name]}a_map_{name}"
        if (d / "map.csv").is_file():
            seed, pieces = SEED_REGIMES[name]
            guarded(lambda d=d, name=name, seed=seed, pieces=pieces: C.regime_map_claim(
                f"Fig. {number[name]}(a)", name, seed, pieces, d, BIF_OMEGA))
        d = root / f"fig{number[name]}b_map_{name}"
        if (d / "curves.csv").is_file():
            guarded(lambda d=d, name=name: C.fold_map_claim(
                f"Fig. {number[name]}(b)", name, d, FAMILIES[name]))
        d = root / f"fig{number[name]}b_{name}"
        if (d / "sweep.csv").is_file():
            guarded(lambda d=d, name=name: C.family_claims(
                f"Fig. {number[name]}(b)", name, C.sweep_curves(d)))
        elif (d / "frc.csv").is_file():
            guarded(lambda d=d, name=name: C.family_claims(
                f"Fig. {number[name]}(b)", name, C.frc_curves(d, name)))
    if (root / "fig7b_sweep" / "sweep.csv").is_file() and (root / "fig7b_f0" / "frc.csv").is_file():
        guarded(C.sweep_fold_claim, "Fig. 7(b)", root / "fig7b_sweep", root / "fig7b_f0")
    return rows


def _regime_lines(d: Path) -> str:
    p = d / "regimes.txt"
    return p.read_text().strip() if p.is_file() else ""


def write_report(root: Path, settings: PaperSettings, state: dict[str, Any]) -> list[Path]:
    from geardyn import __version__
    from geardyn.io.store import write_text

    plan = stages(settings)
    claims = evaluate(root)
    counts = {v: sum(1 for c in claims if c.verdict == v)
              for v in (C.REPRODUCED, C.QUALITATIVE, C.NOT, C.MISSING)}
    mode = "quick (coarse resolution)" if settings.quick else "full"
    blocks: list[Block] = [
        Heading("geardyn: reproduction of the seed paper", 1),
        Para(f"Two-DOF torsional spur gear pair with backlash (seed Secs. 2-4, Figs. 3-7), "
             f"computed by geardyn {__version__} in {mode} mode on {_machine()}; "
             f"{state.get('seconds', math.nan):.0f} s in all. Command: "
             f"`{state.get('command_line', 'geardyn paper')}`."),
        Para("Verdicts: " + ", ".join(f"{n} {v}" for v, n in counts.items() if n) + ". "
             "Each verdict follows from the stated rule applied to our runs; the rule is in "
             "the last column. Every figure's data, configuration and manifest is in the "
             "folder named under it; `geardyn plot DIR` redraws this report."),
        Heading("Claims, evidence and verdicts"),
        Table(("figure", "the seed reports", "we find", "verdict", "rule"),
              tuple((c.figure, c.seed, c.found, c.verdict, c.rule) for c in claims)),
        Heading("Choices for what the seed leaves open"),
        choices(settings),
        Para("The preset `paper` differs from Table 1 in b (2e-5 m instead of unspecified; "
             "table1 uses b = bc), ct1 = ct2 (20 instead of 500 N m s/rad), e0 = 0.3 and "
             "f0 = 0. Table 1 as printed is the preset `table1`; the rows marked Table 1 "
             "show what it gives."),
    ]
    tpath = root / "timing" / "timing.json"
    if tpath.is_file():
        t = json.loads(tpath.read_text())
        blocks += [Heading("The timing claim"),
                   Para("The seed: IHBM 13.51 s against Newmark 78.84 s (300 cycles), ratio "
                        "5.8, accuracy not stated. Ours, measured in this run at equal "
                        "accuracy against an independent reference (kink-restarted DOP853 at "
                        "rtol 1e-11), each method at its cheapest setting that meets the "
                        "target error (see geardyn.analysis.timing):"),
                   Table(("case", "target error", "IHBM harmonics", "IHBM error", "IHBM time",
                          "Newmark steps/period", "Newmark periods", "Newmark error",
                          "Newmark time", "Newmark / IHBM"),
                         tuple((c["label"], f"{c['timing']['target']:g}",
                                str(c["timing"]["hb_harmonics"]),
                                f"{c['timing']['hb_error']:.2g}",
                                f"{c['timing']['hb_seconds'] * 1e3:.3g} ms",
                                str(c["timing"]["newmark_steps_per_period"]),
                                str(c["timing"]["newmark_periods"]),
                                f"{c['timing']['newmark_error']:.2g}",
                                f"{c['timing']['newmark_seconds'] * 1e3:.3g} ms",
                                f"{c['timing']['ratio_newmark_over_hb']:.3g}")
                               for c in t["cases"])),
                   Para("What sets each cost: the IHBM cost is a few Newton iterations on "
                        "2 (2H + 1) unknowns (with torque fluctuation H is 20 times larger, "
                        "since the base is the rotation); the Newmark cost is steps per "
                        "period times the periods the transient needs, set by the weakest "
                        "modal damping. Table 1 as printed is so damped that Newmark settles "
                        "within a few periods; the paper preset's light shaft damping "
                        "lengthens the transient and the IHBM wins."),
                   Figure("timing/timing.png", "Wall time to the periodic steady state, "
                          "seed and ours (log scale).")]
    blocks.append(Heading("Figures"))
    for stage in plan:
        rec = state.get("stages", {}).get(stage.key, {})
        blocks.append(Heading(f"{stage.figure}: {stage.caption}", 3))
        if stage.argv:
            how = f"command `geardyn {' '.join(stage.argv)} --out DIR/{stage.key}`"
        else:
            fn = "timing_stage" if stage.kind == "timing" else "sweep_stage"
            how = f"computed in-process by `geardyn.paper.run.{fn}`"
        blocks.append(Para(f"Folder `{stage.key}/`; {how}; status {rec.get('status', 'not run')}"
                           + (f" in {rec['seconds']:.1f} s" if rec.get("seconds") else "")
                           + "."))
        if (root / stage.key / stage.png).is_file() and stage.kind != "timing":
            blocks.append(Figure(f"{stage.key}/{stage.png}", f"{stage.figure}: "
                                 f"{stage.caption}."))
        regimes = _regime_lines(root / stage.key)
        if regimes:
            blocks.append(Code(regimes))
    blocks += [Heading("Reproduce"),
               Para(f"`geardyn paper --out DIR` (full) or `geardyn paper --quick --out DIR` "
                    f"(coarse); this {mode} run took "
                    f"{state.get('seconds', math.nan):.0f} s on {_machine()}. Rerunning on "
                    "the same DIR skips finished stages and resumes interrupted ones. Each "
                    "stage can be rerun alone with the command shown under its figure."),
               Para(f"Fig. 3 case: omega = {FIG3_OMEGA:g}.")]
    md = to_markdown(blocks)
    html_text = to_html(blocks, root, "geardyn: reproduction of the seed paper")
    return [write_text(root / "report.md", md), write_text(root / "report.html", html_text)]


__all__ = ["SEED_REGIMES", "choices", "evaluate", "write_report"]
