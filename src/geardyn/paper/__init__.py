"""Reproduce the seed paper end to end (``geardyn paper``): Figs. 3-7, the timing claim, and a
report with the choices made and a claim-by-claim verdict.

The pipeline is a list of :class:`Stage` calls of the library's studies
(:mod:`geardyn.studies`: ``comparison``, ``frc``, ``bifurcation``), each writing into its own
sub-folder of the output the files of the equivalent subcommand (``stage.argv``), so every
figure has its dataset, manifest and ``config.toml`` beside it and can be rerun or redrawn on
its own (``geardyn plot DIR/fig5a_c0``). A rerun on the same folder resumes: finished stages are
skipped, interrupted ``frc`` and ``bifurcation`` stages resume from their checkpoints. The
timing stage (:mod:`geardyn.analysis.timing`) and the report (:mod:`geardyn.paper.report`,
verdicts from :mod:`geardyn.paper.claims`) are computed from those outputs only.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

#: the operating point of the bifurcation diagrams (the seed does not give one): torque
#: fluctuation on, at the rotational frequency where the paper preset's subharmonic
#: (period-2) resonance region begins; found by the scan in docs/reproduction.md
BIF_OMEGA = 0.45
BIF_F0 = 0.4
#: the frequency range of the amplitude-frequency curves (omega = w1/w0; mesh W = 20 omega):
#: both linear natural frequencies (4 and 7.48, omega 0.2 and 0.374) and the jumps
FRC_FROM, FRC_TO = 0.1, 0.6
FIG3_OMEGA = 0.3
FAMILIES = {"c0": (0.5, 1.0, 2.0), "e0": (0.1, 0.3, 0.5), "f0": (0.5, 1.0, 2.0)}
BIF_RANGES = {"c0": (0.05, 3.0), "e0": (0.02, 1.5), "f0": (0.0, 4.0)}
#: the fold maps behind Figs. 5(b), 6(b): preset paper at f0 = 0 (the families' setting),
#: omega over the curves' range, the parameter past the families on the side where the seed
#: says the jumps go away (c0 up, e0 down)
FOLD_MAPS = {"c0": (0.2, 5.0), "e0": (0.05, 1.0)}
#: the regime charts behind Figs. 5(a)-7(a): the diagrams' setting (torque fluctuation f0 =
#: BIF_F0 for c0 and e0) over a band of omega around BIF_OMEGA; f0 from 0.1 (at f0 = 0 the
#: base period changes, so a chart cannot cross it)
REGIME_MAPS = {"c0": (0.05, 3.0), "e0": (0.02, 1.5), "f0": (0.1, 4.0)}
#: the fold curves over (omega, f0): f0 range (the regime chart's), the start branch's
#: omega window (from the upper branch below the resonance to past its jump) and its f0
F0_FOLD_MAP = (0.1, 4.0)
F0_FOLD_OMEGA = (0.28, 0.36)
F0_FOLD_START = 1.0
MAP_OMEGA = (0.3, 0.6)


@dataclass(frozen=True)
class Stage:
    """One study run into ``DIR/key``: ``kind`` names the study (compare | frc | bifurcation
    | map | timing | sweep), ``call`` its inputs (``preset``, ``sets`` and the study's keywords) and
    ``argv`` the equivalent ``geardyn`` command line (what the report shows and ``run.json``
    records; a test checks that the two agree)."""

    key: str
    figure: str
    caption: str
    argv: tuple[str, ...]
    png: str
    kind: str  # compare | frc | bifurcation | map | timing | sweep
    extra: dict[str, Any] = field(default_factory=dict)
    call: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class PaperSettings:
    """What ``--quick`` changes: resolution only, never the model or the operating points."""

    quick: bool = False
    jobs: int | None = None

    @property
    def bif_steps(self) -> int:
        return 24 if self.quick else 160

    @property
    def bif_periods(self) -> tuple[int, int]:
        return (100, 40) if self.quick else (300, 100)

    @property
    def frc_max_points(self) -> int:
        """Whole curves in both modes: with f0 = 0 a curve is about 300 points, 0.5 s."""
        return 1500

    @property
    def f0_range(self) -> tuple[float, float]:
        """Fig. 7(b): the primary resonance, its jumps and the superharmonic wiggles below it
        (with torque fluctuation the curves take ~2000 points over 0.2..0.42)."""
        return (0.26, 0.38) if self.quick else (0.2, 0.42)

    @property
    def f0_max_step(self) -> float:
        """Largest arclength step of the Fig. 7(b) shooting curves (state and W share the
        arclength; the default range/60 crawls through the wiggles)."""
        return 0.05

    @property
    def f0_map_curves(self) -> int:
        """Fold curves over (omega, f0): the up-sweep jump's (quick), and the down-sweep's."""
        return 1 if self.quick else 2

    @property
    def fold_map_grid(self) -> tuple[int, int]:
        """Omegas x values of the regime chart under the fold curves (f0 = 0: cheap cells)."""
        return (8, 4) if self.quick else (20, 10)

    @property
    def regime_map_grid(self) -> tuple[int, int]:
        """Omegas x values of the charts of Figs. 5(a)-7(a) (f0 > 0: a base period is 20
        mesh periods)."""
        return (5, 4) if self.quick else (13, 12)

    @property
    def map_curves(self) -> str:
        return "fold" if self.quick else "fold,grazing"

    @property
    def timing_target(self) -> float:
        return 1e-4 if self.quick else 1e-6

    @property
    def timing_repeats(self) -> int:
        return 1 if self.quick else 5

    @property
    def sweep_points(self) -> int:
        return 13 if self.quick else 41

    @property
    def sweep_periods(self) -> tuple[int, int]:
        """Base periods per frequency and how many of them are measured."""
        return (40, 10) if self.quick else (100, 20)

    def identity(self) -> dict[str, Any]:
        return {"quick": self.quick}


def stages(settings: PaperSettings) -> list[Stage]:
    """The runs behind Figs. 3-7, in order."""
    jobs = [] if settings.jobs is None else ["--jobs", str(settings.jobs)]
    def frc_range(max_points: int, lo: float = FRC_FROM, hi: float = FRC_TO
                  ) -> tuple[str, ...]:
        return ("--from", str(lo), "--to", str(hi), "--max-points", str(max_points))

    frc_common = frc_range(settings.frc_max_points)
    frc_call = {"start": FRC_FROM, "stop": FRC_TO, "max_points": settings.frc_max_points}
    transient, record = settings.bif_periods
    bif_call = {"steps": settings.bif_steps, "mode": "up", "runs": 2, "transient": transient,
                "record": record, "jobs": settings.jobs}
    out: list[Stage] = [
        Stage("fig3_waveform", "Fig. 3", "Time-domain waveforms: IHBM (circles) vs Newmark "
              f"from rest (line), preset paper at omega = {FIG3_OMEGA}",
              ("compare", "--preset", "paper", "--omega", str(FIG3_OMEGA)), "compare.png",
              "compare", call={"preset": "paper", "omega": FIG3_OMEGA}),
        Stage("fig3_table1", "Fig. 3 (Table 1)", "The same comparison with Table 1 as "
              f"printed (torque fluctuation f0 = 1: the base is the rotation) at omega = "
              f"{FIG3_OMEGA}", ("compare", "--preset", "table1", "--omega", str(FIG3_OMEGA)),
              "compare.png", "compare", call={"preset": "table1", "omega": FIG3_OMEGA}),
        Stage("timing", "Sec. 4 timing", "IHBM vs Newmark time to the steady state at equal "
              "accuracy", (), "timing.png", "timing"),
        Stage("fig4_backlash", "Fig. 4", "Amplitude-frequency curve with backlash (preset "
              "paper) and without (b = 0)",
              ("frc", "--preset", "paper", "--compare-linear", *frc_common), "frc.png", "frc",
              call={"preset": "paper", "compare_linear": True, **frc_call}),
        Stage("fig4_table1", "Fig. 4 (Table 1)", "The same with Table 1 as printed, without "
              "torque fluctuation (f0 = 0)",
              ("frc", "--preset", "table1", "--set", "f0=0", "--compare-linear", *frc_common),
              "frc.png", "frc", call={"preset": "table1", "sets": {"f0": 0.0},
                                      "compare_linear": True, **frc_call}),
    ]
    out.append(Stage(
        "fig4_poincare", "Fig. 4 (cross-check)", "Poincare points of up-sweeps of time "
        "integration against omega, with the period-1 HB branch and its stability overlaid "
        "(preset paper)",
        ("bifurcation", "--preset", "paper", "--param", "omega", "--from", "0.2", "--to",
         "0.5", "--steps", str(settings.bif_steps), "--mode", "up", "--runs", "2",
         "--transient", str(transient), "--record", str(record), "--hb", "--no-progress",
         *jobs), "bifurcation.png", "bifurcation", {"param": "omega"},
        {"preset": "paper", "param": "omega", "start": 0.2, "stop": 0.5, "hb": True,
         **bif_call}))
    number = {"c0": 5, "e0": 6, "f0": 7}
    for name in ("c0", "e0", "f0"):
        lo, hi = BIF_RANGES[name]
        sets = [] if name == "f0" else ["--set", f"f0={BIF_F0}"]
        out.append(Stage(
            f"fig{number[name]}a_{name}", f"Fig. {number[name]}(a)",
            f"Poincare bifurcation diagram against {name} (preset paper"
            + ("" if name == "f0" else f", f0 = {BIF_F0}") + f", omega = {BIF_OMEGA}, "
            "up-sweep, two chains)",
            ("bifurcation", "--preset", "paper", *sets, "--param", name, "--from", str(lo),
             "--to", str(hi), "--steps", str(settings.bif_steps), "--omega", str(BIF_OMEGA),
             "--mode", "up", "--runs", "2", "--transient", str(transient), "--record",
             str(record), "--no-progress", *jobs),
            "bifurcation.png", "bifurcation", {"param": name},
            {"preset": "paper", "sets": {} if name == "f0" else {"f0": BIF_F0}, "param": name,
             "start": lo, "stop": hi, "omega": BIF_OMEGA, **bif_call}))
        out.append(_regime_map_stage(name, number[name], settings, jobs))
        values = ",".join(f"{v:g}" for v in FAMILIES[name])
        if name == "f0":
            lo, hi = settings.f0_range
            span = ("--from", f"{lo:g}", "--to", f"{hi:g}", "--max-points", "4000",
                    "--max-step", f"{settings.f0_max_step:g}")
            out.append(Stage(
                "fig7b_f0", "Fig. 7(b)", f"Amplitude-frequency curves for f0 = "
                f"{values.replace(',', ', ')} by shooting continuation of the exact orbits "
                f"(preset paper, omega {lo:g} to {hi:g}; every fold, unstable branch and "
                "superharmonic wiggle)",
                ("frc", "--preset", "paper", "--family", f"f0={values}", *span, "--solver",
                 "shooting"), "frc.png", "frc", {"param": name},
                {"preset": "paper", "family": (name, FAMILIES[name]), "start": lo,
                 "stop": hi, "max_points": 4000, "max_step": settings.f0_max_step,
                 "solver": "shooting"}))
            out.append(_fold_map_f0_stage(settings, jobs))
            out.append(Stage(
                "fig7b_sweep", "Fig. 7(b) (cross-check)", f"Up- and down-sweeps of Newmark "
                f"time integration for f0 = {values.replace(',', ', ')} (preset paper, omega "
                f"{lo:g} to {hi:g}): the jumps a slow sweep shows", (), "sweep.png", "sweep",
                {"param": name}))
            continue
        out.append(Stage(
            f"fig{number[name]}b_{name}", f"Fig. {number[name]}(b)",
            f"Amplitude-frequency curves for {name} = {values.replace(',', ', ')} "
            "(preset paper)",
            ("frc", "--preset", "paper", "--family", f"{name}={values}", *frc_common),
            "frc.png", "frc", {"param": name},
            {"preset": "paper", "family": (name, FAMILIES[name]), **frc_call}))
        out.append(_fold_map_stage(name, number[name], settings, jobs))
    return out


def _map_stage(key: str, figure: str, caption: str, name: str, span: tuple[float, float],
               omegas: tuple[float, float], grid: tuple[int, int], curves: str,
               sets: dict[str, float], settings: PaperSettings, jobs: list[str]) -> Stage:
    transient, record = settings.bif_periods
    set_args = [a for k, v in sets.items() for a in ("--set", f"{k}={v:g}")]
    argv = ("map", "--preset", "paper", *set_args, "--param", name, "--from", f"{span[0]:g}",
            "--to", f"{span[1]:g}", "--omega-from", f"{omegas[0]:g}", "--omega-to",
            f"{omegas[1]:g}", "--grid", f"{grid[0]}x{grid[1]}", "--curves", curves,
            "--transient", str(transient), "--record", str(record), "--no-progress", *jobs)
    return Stage(key, figure, caption, argv, "map.png", "map", {"param": name},
                 {"preset": "paper", "sets": dict(sets), "param": name, "start": span[0],
                  "stop": span[1], "omega_from": omegas[0], "omega_to": omegas[1],
                  "grid": grid, "curves": curves, "transient": transient, "record": record,
                  "jobs": settings.jobs})


def _regime_map_stage(name: str, number: int, settings: PaperSettings, jobs: list[str]
                      ) -> Stage:
    """The regime chart over (omega, ``name``) in the diagram's setting: where in the plane
    does each regime of Fig. ``number``(a) exist?"""
    sets = {} if name == "f0" else {"f0": BIF_F0}
    lo, hi = REGIME_MAPS[name]
    where = "" if name == "f0" else f", f0 = {BIF_F0:g}"
    return _map_stage(
        f"fig{number}a_map_{name}", f"Fig. {number}(a) (map)",
        f"Regime chart over (omega, {name}) (preset paper{where}; three chains: from the "
        f"static state, up and down in omega): the diagram of Fig. {number}(a) is its line "
        f"omega = {BIF_OMEGA:g}", name, (lo, hi), MAP_OMEGA, settings.regime_map_grid, "none",
        sets, settings, jobs)


def _fold_map_stage(name: str, number: int, settings: PaperSettings, jobs: list[str]) -> Stage:
    """Fold (and grazing) curves over (omega, ``name``) at the families' setting, with a
    coarse chart: where the jumps of Fig. ``number``(b) begin and end."""
    return _map_stage(
        f"fig{number}b_map_{name}", f"Fig. {number}(b) (map)",
        f"Fold curves over (omega, {name}) by two-parameter continuation (preset paper, "
        f"f0 = 0), with cusps, over a regime chart: the curves of Fig. {number}(b) are its "
        f"lines of constant {name}", name, FOLD_MAPS[name], (FRC_FROM, FRC_TO),
        settings.fold_map_grid, settings.map_curves, {}, settings, jobs)


def _fold_map_f0_stage(settings: PaperSettings, jobs: list[str]) -> Stage:
    """Fold curves over (omega, f0) by shooting from the jumps of the Fig. 7(b) curve at
    f0 = 1 (the folds where a full up- and down-sweep jump): does a jump end as f0 grows?
    The superharmonic wiggles' folds (dozens, short curves between cusps and grazing
    corners) are not followed (``--max-curves``); the curves only (the chart of the plane is
    Fig. 7(a)'s map)."""
    lo, hi = F0_FOLD_MAP
    w_lo, w_hi = F0_FOLD_OMEGA
    n = settings.f0_map_curves
    argv = ("map", "--preset", "paper", "--param", "f0", "--from", f"{lo:g}", "--to",
            f"{hi:g}", "--omega-from", f"{w_lo:g}", "--omega-to", f"{w_hi:g}", "--no-grid",
            "--curves", "fold", "--solver", "shooting", "--start-values", f"{F0_FOLD_START:g}",
            "--start-max-step", f"{settings.f0_max_step:g}", "--max-curves", str(n),
            "--transient", str(settings.bif_periods[0]), "--record",
            str(settings.bif_periods[1]), *jobs)
    return Stage(
        "fig7b_map_f0", "Fig. 7(b) (map)",
        f"Fold curves over (omega, f0) by shooting continuation of the exact orbits (preset "
        f"paper, f0 {lo:g} to {hi:g}), from the {'jump' if n == 1 else f'{n} jumps'} of the "
        f"f0 = {F0_FOLD_START:g} curve: the jumps of the Fig. 7(b) curves are their crossings "
        f"with the lines of constant f0", argv, "map.png", "map", {"param": "f0"},
        {"preset": "paper", "sets": {}, "param": "f0", "start": lo, "stop": hi,
         "omega_from": w_lo, "omega_to": w_hi, "grid": None, "curves": "fold",
         "solver": "shooting", "start_at": [F0_FOLD_START],
         "start_max_step": settings.f0_max_step, "max_curves": n,
         "transient": settings.bif_periods[0], "record": settings.bif_periods[1],
         "jobs": settings.jobs})


__all__ = ["BIF_F0", "BIF_OMEGA", "F0_FOLD_MAP", "F0_FOLD_OMEGA", "F0_FOLD_START", "FAMILIES",
           "FOLD_MAPS", "MAP_OMEGA", "REGIME_MAPS",
           "PaperSettings", "Stage", "stages"]
