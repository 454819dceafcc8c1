"""Run the reproduction pipeline into one folder and write the report."""

from __future__ import annotations

import contextlib
import io
import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from geardyn.paper import PaperSettings, Stage, stages

STATE = "paper.json"


def _stage_done(sub: Path, argv: list[str]) -> bool:
    """A stage is finished when its manifest says so for exactly these arguments."""
    try:
        m = json.loads((sub / "run.json").read_text())
    except (OSError, ValueError):
        return False
    return m.get("status") == "complete" and m.get("arguments") == argv


def run_stage(stage: Stage, root: Path, settings: PaperSettings, force: bool) -> dict[str, Any]:
    """Run one stage (a ``geardyn`` subcommand in-process, its output captured into
    ``DIR/logs/KEY.log``); never raises for a failed stage: the failure is recorded."""
    from geardyn.cli.main import main
    from geardyn.io.store import write_text

    sub = root / stage.key
    t0 = time.perf_counter()
    if stage.kind in ("timing", "sweep"):
        argv = [f"paper-{stage.kind}", *(["--quick"] if settings.quick else [])]
        if _stage_done(sub, argv) and not force:
            return {"status": "skipped (finished earlier)", "seconds": 0.0, "exit": 0}
        buf = io.StringIO()
        fn = timing_stage if stage.kind == "timing" else sweep_stage
        try:
            with contextlib.redirect_stdout(buf):
                fn(sub, settings, argv, force)
            code, err = 0, ""
        except Exception as exc:  # recorded, the other stages still run
            code, err = 3, f"{type(exc).__name__}: {exc}"
    else:
        argv = [*stage.argv, "--out", str(sub)] + (["--force"] if force else [])
        if _stage_done(sub, argv) and not force:
            return {"status": "skipped (finished earlier)", "seconds": 0.0, "exit": 0}
        buf, ebuf = io.StringIO(), io.StringIO()
        with contextlib.redirect_stdout(buf), contextlib.redirect_stderr(ebuf):
            code = main(argv)
        err = ebuf.getvalue().strip()
        buf.write(ebuf.getvalue())
        if code > 128:  # Ctrl-C / SIGTERM inside the stage: stop the whole pipeline
            from geardyn.errors import Interrupted

            raise Interrupted(f"interrupted in stage {stage.key} (its finished work is kept; "
                              f"run the same command again to resume)", signum=code - 128)
    (root / "logs").mkdir(exist_ok=True)
    if stage.kind in ("timing", "sweep") and err:
        buf.write(f"\n{err}\n")
    write_text(root / "logs" / f"{stage.key}.log", buf.getvalue())
    status = "complete" if code == 0 else f"failed (exit {code})"
    return {"status": status, "seconds": time.perf_counter() - t0, "exit": code,
            "error": err.splitlines()[-1] if code and err else None}


def timing_stage(sub: Path, settings: PaperSettings, argv: list[str], force: bool) -> None:
    """The seed's timing claim: IHBM vs Newmark to the steady state at equal accuracy, on the
    Fig. 3 case (preset paper) and on Table 1 as printed."""
    from geardyn import __version__
    from geardyn.analysis.timing import SEED_TIMING, steady_state_timing
    from geardyn.io.netcdf3 import table_dataset
    from geardyn.io.store import OutputFolder, nc_attrs
    from geardyn.model.params import preset
    from geardyn.paper import FIG3_OMEGA

    cases = [("paper", "preset paper (Fig. 3 case)"), ("table1", "Table 1 as printed (f0 = 1)")]
    out = OutputFolder(sub, command="paper-timing", arguments=argv,
                       parameters={"settings": settings.identity(), "omega": FIG3_OMEGA,
                                   "cases": [c for c, _ in cases]}, force=force).prepare()
    with out.guard():
        records = []
        for name, label in cases:
            pair = preset(name)
            gs = pair.to_system()
            t = steady_state_timing(gs.system, gs.base_frequency(FIG3_OMEGA),
                                    mesh_harmonic=gs.mesh_harmonic,
                                    target=settings.timing_target,
                                    repeats=settings.timing_repeats,
                                    max_harmonics=1200 if not settings.quick else 400)
            records.append({"preset": name, "label": label, "omega": FIG3_OMEGA,
                            "parameters": pair.as_dict(), "timing": t.as_dict()})
            print(f"{label}: ratio {t.ratio:.3g}")
        data = {"geardyn_version": __version__, "seed": SEED_TIMING, "cases": records,
                "method": "geardyn.analysis.timing.steady_state_timing (see its docstring)",
                "quick": settings.quick}
        out.write_json("timing.json", data)
        cols = {k: [] for k in ("preset", "target", "hb_harmonics", "hb_error", "hb_seconds",
                                "newmark_steps_per_period", "newmark_periods",
                                "newmark_error", "newmark_seconds", "ratio_newmark_over_hb")}
        for r in records:
            for k in cols:
                cols[k].append(r["preset"] if k == "preset" else r["timing"][k])
        out.write_csv("timing.csv", cols)
        out.write_netcdf("timing.nc", table_dataset(
            cols, nc_attrs({**data, "command_line": " ".join(argv)})))
        out.write_figure("timing.png", timing_figure(data))
        out.complete(ratios=[r["timing"]["ratio_newmark_over_hb"] for r in records])


def timing_figure(data: dict[str, Any]):
    """Bars of the wall times (log scale): the seed's and ours, per case."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(8.0, 4.5), layout="constrained")
    ax = fig.subplots()
    labels = ["seed (its machine)"] + [c["label"] for c in data["cases"]]
    hb = [data["seed"]["ihbm_s"]] + [c["timing"]["hb_seconds"] for c in data["cases"]]
    nm = [data["seed"]["newmark_s"]] + [c["timing"]["newmark_seconds"] for c in data["cases"]]
    x = range(len(labels))
    ax.bar([i - 0.2 for i in x], hb, width=0.4, label="IHBM (one cold-start solve)")
    ax.bar([i + 0.2 for i in x], nm, width=0.4, label="Newmark from rest to steady state")
    ax.set_yscale("log")
    ax.set_xticks(list(x), labels, fontsize="small")
    ax.set_ylabel("wall time [s]")
    ax.set_xlabel("case (ours: equal accuracy, error "
                  f"{data['cases'][0]['timing']['target']:g} of the peak-to-peak)")
    ax.legend(fontsize="small")
    ax.grid(True, axis="y", alpha=0.3)
    ax.set_title("Time to the periodic steady state", fontsize="medium")
    return fig


def run_paper(root: Path, settings: PaperSettings, *, force: bool = False,
              echo: Callable[[str], None] = print,
              command_line: str = "geardyn paper") -> dict[str, Any]:
    """Every stage into ``root`` (resuming finished ones), then the report.

    The stages run on the compiled kernels throughout: the time integrations load numba
    anyway, and then its kernels are the faster ones at any harmonic count."""
    from geardyn.harmonic import kernels
    from geardyn.io.store import write_json
    from geardyn.paper.build import write_report

    plan = stages(settings)
    state_path = root / STATE
    state: dict[str, Any] = {"settings": settings.identity(), "stages": {},
                             "command_line": command_line}
    t_all = time.perf_counter()
    for i, stage in enumerate(plan, 1):
        echo(f"[{i}/{len(plan)}] {stage.figure}: {stage.key} ...")
        with kernels.using("numba"):
            rec = run_stage(stage, root, settings, force)
        state["stages"][stage.key] = rec
        write_json(state_path, state)  # progress survives an interruption
        tail = f" ({rec['error']})" if rec.get("error") else ""
        echo(f"      {rec['status']} in {rec['seconds']:.1f} s{tail}")
    state["seconds"] = time.perf_counter() - t_all
    write_json(state_path, state)
    echo("writing the report ...")
    paths = write_report(root, settings, state)
    state["report"] = [str(p) for p in paths]
    return state


__all__ = ["run_paper", "run_stage", "timing_figure", "timing_stage"]


# ---- Fig. 7(b): up/down time-integration sweeps ------------------------------------------------


def _sweep_task(task: tuple[float, str, tuple[float, ...], int, int]) -> dict[str, Any]:
    """One sweep (one f0, one direction): picklable for the worker processes."""
    import numpy as np

    from geardyn.analysis.frequency_sweep import frequency_sweep
    from geardyn.model.params import preset

    f0, direction, omegas, periods, measure = task
    gs = preset("paper").replace(f0=f0).to_system()
    om = np.array(omegas if direction == "up" else omegas[::-1])
    r = frequency_sweep(gs.system, np.array([gs.base_frequency(o) for o in om]),
                        periods=periods, measure_periods=measure)
    return {"f0": f0, "direction": direction, "omega": om.tolist(),
            "amplitude": r.amplitude.tolist(), "q_max": r.q_max.tolist(),
            "q_min": r.q_min.tolist(), "impact": list(r.impact), "steps": r.steps}


def sweep_stage(sub: Path, settings: PaperSettings, argv: list[str], force: bool) -> None:
    """Fig. 7(b) by up- and down-sweeps of time integration (state carried over), one pair per
    f0: with torque fluctuation the HB base is the rotation (>= 100 harmonics) and the
    continuation crawls through the superharmonic wiggles (thousands of points at ~50 ms),
    while the sweeps show the same jumps, hysteresis and impacts in seconds."""
    import numpy as np

    from geardyn import __version__
    from geardyn.io.netcdf3 import table_dataset
    from geardyn.io.store import OutputFolder, nc_attrs
    from geardyn.model.params import preset
    from geardyn.paper import FAMILIES
    from geardyn.sweeps.executor import make_executor

    lo, hi = settings.f0_range
    omegas = tuple(float(w) for w in np.linspace(lo, hi, settings.sweep_points))
    periods, measure = settings.sweep_periods
    ident = {"settings": settings.identity(), "f0": FAMILIES["f0"], "omega": omegas,
             "periods": periods, "measure_periods": measure, "preset": "paper"}
    out = OutputFolder(sub, command="paper-sweep", arguments=argv, parameters=ident,
                       force=force).prepare()
    with out.guard():
        tasks = [(f0, d, omegas, periods, measure) for f0 in FAMILIES["f0"]
                 for d in ("up", "down")]
        ex = make_executor(jobs=settings.jobs)
        try:
            futures = [ex.submit(_sweep_task, t) for t in tasks]
            results = [ex.result(f) for f in futures]
        finally:
            ex.close()
        cols: dict[str, list] = {k: [] for k in ("f0", "direction", "omega", "amplitude",
                                                 "q_max", "q_min", "impact")}
        for r in results:
            for i in range(len(r["omega"])):
                for k in cols:
                    cols[k].append(r[k] if k in ("f0", "direction") else r[k][i])
        out.write_csv("sweep.csv", cols)
        meta = {"geardyn_version": __version__, "parameters": {
            f"f0={f0:g}": preset("paper").replace(f0=f0).as_dict() for f0 in FAMILIES["f0"]},
            "method": "analysis.frequency_sweep (Newmark, state carried over; amplitude = "
            "half the peak-to-peak of q over the last measure_periods base periods)",
            "command_line": " ".join(argv), **ident,
            "steps": sum(r["steps"] for r in results)}
        out.write_json("sweep.json", meta)
        out.write_netcdf("sweep.nc", table_dataset(cols, nc_attrs(meta)))
        out.write_figure("sweep.png", sweep_figure(cols, meta))
        out.complete()


def sweep_figure(cols: dict[str, list], meta: dict[str, Any]):
    """Up-sweeps solid with dots, down-sweeps dashed with crosses, one colour per f0."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(8.5, 5.2), layout="constrained")
    ax = fig.subplots()
    colours = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple")
    f0s = list(dict.fromkeys(float(v) for v in cols["f0"]))
    for j, f0 in enumerate(f0s):
        for d, style, marker in (("up", "-", "o"), ("down", "--", "x")):
            idx = [i for i in range(len(cols["f0"]))
                   if float(cols["f0"][i]) == f0 and cols["direction"][i] == d]
            ax.plot([float(cols["omega"][i]) for i in idx],
                    [float(cols["amplitude"][i]) for i in idx], style, marker=marker, ms=3,
                    color=colours[j % len(colours)], label=f"f0 = {f0:g}, {d}-sweep")
    ax.set_xlabel("omega = w1/w0 (dimensionless rotational frequency)")
    ax.set_ylabel("amplitude of q = x1 - x2, (q_max - q_min)/2 (dimensionless)")
    ax.set_title(f"preset paper: up/down time-integration sweeps, {meta['periods']} base "
                 f"periods per frequency ({meta['measure_periods']} measured)",
                 fontsize="medium")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize="small", ncol=2)
    return fig
