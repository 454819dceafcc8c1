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


def run_stage(stage: Stage, root: Path, settings: PaperSettings, force: bool,
              executor: Any = None) -> dict[str, Any]:
    """Run one stage (a study call, its summary lines captured into ``DIR/logs/KEY.log``);
    never raises for a failed stage: the failure is recorded (exit status 2 for bad input,
    3 for a numerical failure, like the equivalent command). ``executor``: the worker pool of
    the parallel stages (default: each makes its own for ``settings.jobs``)."""
    from geardyn.errors import ConfigError, GeardynError, Interrupted, NumericalError
    from geardyn.io.store import write_text

    sub = root / stage.key
    t0 = time.perf_counter()
    if stage.kind in ("timing", "sweep"):
        argv = [f"paper-{stage.kind}", *(["--quick"] if settings.quick else [])]
    else:
        argv = [*stage.argv, "--out", str(sub)] + (["--force"] if force else [])
    if _stage_done(sub, argv) and not force:
        return {"status": "skipped (finished earlier)", "seconds": 0.0, "exit": 0}
    buf = io.StringIO()
    fn = STAGE_RUNNERS[stage.kind]
    try:
        with contextlib.redirect_stdout(buf):
            fn(stage, sub, settings, argv, force, executor=executor)
        code, err = 0, ""
    except Interrupted:
        raise
    except KeyboardInterrupt as exc:  # Ctrl-C / SIGTERM inside the stage: stop the pipeline
        signum = int(getattr(exc, "signum", 2))
        raise Interrupted(f"interrupted in stage {stage.key} (its finished work is kept; run "
                          f"the same command again to resume)", signum=signum) from None
    except ConfigError as exc:  # recorded, the other stages still run
        code, err = 2, f"{type(exc).__name__}: {exc}"
    except (NumericalError, GeardynError, ArithmeticError) as exc:
        code, err = 3, f"{type(exc).__name__}: {exc}"
    (root / "logs").mkdir(exist_ok=True)
    if err:
        buf.write(f"\n{err}\n")
    write_text(root / "logs" / f"{stage.key}.log", buf.getvalue())
    status = "complete" if code == 0 else f"failed (exit {code})"
    return {"status": status, "seconds": time.perf_counter() - t0, "exit": code,
            "error": err.splitlines()[-1] if code and err else None}


def _problem(call: dict[str, Any]) -> Any:
    from geardyn.io.config import as_problem

    return as_problem(call["preset"], sets=dict(call.get("sets") or {}),
                      solver=call.get("solver"))


def _output(sub: Path, command: str, argv: list[str], identity: dict, force: bool) -> Any:
    """The stage's run folder, as the equivalent command would open it."""
    from geardyn.io.store import OutputFolder

    return OutputFolder(sub, command=command, arguments=argv, parameters=identity,
                        force=force).prepare()


def _finish(out: Any, result: Any, **fields: Any) -> None:
    from geardyn.status import failure

    if not result.success:
        raise failure(result)
    out.complete(**fields)


def compare_stage(stage: Stage, sub: Path, settings: PaperSettings, argv: list[str],
                  force: bool, executor: Any = None) -> None:
    """Seed Fig. 3: :func:`geardyn.studies.crosscheck` into ``sub``."""
    from geardyn.integrate import default_steps_per_period
    from geardyn.studies.crosscheck import comparison

    problem = _problem(stage.call)
    omega = float(stage.call["omega"])
    nsp = default_steps_per_period(problem.system, problem.base_frequency(omega))
    settings_ = {"tol": 1e-8, "steps_per_period": nsp, "max_periods": 20000}
    out = _output(sub, "compare", argv, {"omega": omega, "preset": problem.preset,
                                         "problem": problem.document, **settings_}, force)
    with out.guard():
        result = comparison(problem, omega, **settings_)
        result.write(out, attrs={"command_line": command_line_of(argv)})
        _finish(out, result, max_relative_difference=result.max_relative_difference)
    print("\n".join(result.summary()))


def frc_stage(stage: Stage, sub: Path, settings: PaperSettings, argv: list[str],
              force: bool, executor: Any = None) -> None:
    """Figs. 4-6(b): :func:`geardyn.studies.curves` into ``sub`` (journaled: an interrupted
    stage resumes)."""
    from geardyn.studies.curves import JOURNAL, FRCOptions, frc, study_identity

    problem = _problem(stage.call)
    c = {k: v for k, v in stage.call.items() if k not in ("preset", "sets")}
    fam = c.get("family")
    options = FRCOptions(c["start"], c["stop"], family=(fam[0], tuple(fam[1])) if fam else None,
                         compare_linear=bool(c.get("compare_linear")),
                         max_points=int(c["max_points"]), max_step=c.get("max_step"),
                         solver=c.get("solver", "hb"))
    out = _output(sub, "frc", argv, study_identity(problem, options), force)
    with out.guard():
        result = frc(problem, c["start"], c["stop"], family=options.family,
                     compare_linear=options.compare_linear, max_points=options.max_points,
                     max_step=options.max_step, solver=options.solver,
                     journal=out.file(JOURNAL))
        if result.status.value == "interrupted":
            result.write(out)
            from geardyn.errors import Interrupted

            raise Interrupted(result.message)
        result.write(out, attrs={"command_line": command_line_of(argv)})
        _finish(out, result, points=len(result.rows), stop_reasons=result.stop_reasons)
    out.file(JOURNAL).unlink(missing_ok=True)
    print("\n".join(result.summary()))


def bifurcation_stage(stage: Stage, sub: Path, settings: PaperSettings, argv: list[str],
                      force: bool, executor: Any = None) -> None:
    """Figs. 4 (cross-check) and 5-7(a): :func:`geardyn.studies.diagram.run_sweep` into
    ``sub`` (every chunk saved as it finishes: an interrupted stage resumes)."""
    import numpy as np

    from geardyn.analysis.classify import ClassifyOptions
    from geardyn.analysis.poincare import RecordSettings
    from geardyn.studies.diagram import SweepPlan, parameter, run_sweep
    from geardyn.sweeps.executor import make_executor
    from geardyn.sweeps.store import ChunkStore

    problem = _problem(stage.call)
    c = stage.call
    spec = parameter(problem, c["param"], c.get("omega"))
    values = tuple(float(v) for v in np.linspace(c["start"], c["stop"], c["steps"]))
    plan = SweepPlan(spec, values, mode=c["mode"], runs=c["runs"],
                     settings=RecordSettings(transient=c["transient"], record=c["record"]),
                     classify=ClassifyOptions())
    out = _output(sub, "bifurcation", argv, {"sweep": plan.identity(),
                                             "preset": problem.preset,
                                             "problem": problem.document}, force)
    ex = executor or make_executor(jobs=c.get("jobs"))
    try:
        with out.guard():
            result = run_sweep(plan, executor=ex, store=ChunkStore(out.path, out.fingerprint),
                               problem=problem, hb=bool(c.get("hb")))
            if result.status.value == "interrupted":
                from geardyn.errors import Interrupted

                raise Interrupted(result.message)
            result.write(out, attrs={"command_line": command_line_of(argv)})
            _finish(out, result, points=len(result.points), counts=result.counts())
    finally:
        if ex is not executor:
            ex.close()
    print("\n".join(result.report()))


def map_options(c: dict[str, Any]) -> Any:
    """The :class:`~geardyn.studies.maps.MapOptions` of a map stage's call."""
    from geardyn.analysis.poincare import RecordSettings
    from geardyn.studies.maps import MapOptions, parse_curves

    return MapOptions(
        c["param"], float(c["start"]), float(c["stop"]), float(c["omega_from"]),
        float(c["omega_to"]), tuple(c["grid"]) if c.get("grid") else None,
        parse_curves(c["curves"]), solver=c.get("solver", "hb"),
        settings=RecordSettings(transient=c["transient"], record=c["record"]),
        start_at=tuple(c["start_at"]) if c.get("start_at") else None,
        start_max_step=c.get("start_max_step"), max_curves=c.get("max_curves"))


def map_stage(stage: Stage, sub: Path, settings: PaperSettings, argv: list[str],
              force: bool, executor: Any = None) -> None:
    """The maps behind Figs. 5-7: :func:`geardyn.studies.maps.map` into ``sub`` (the chart's
    chunks saved as they finish: an interrupted stage resumes)."""
    from geardyn.studies.maps import CURVES_JOURNAL, check_options, resolve_options
    from geardyn.studies.maps import map as regime_map
    from geardyn.sweeps.store import ChunkStore

    problem = _problem(stage.call)
    c = stage.call
    o = resolve_options(problem, map_options(c))
    check_options(problem, o)
    out = _output(sub, "map", argv, {"map": o.identity(), "preset": problem.preset,
                                     "problem": problem.document}, force)
    with out.guard():
        result = regime_map(problem, o.param, o.start, o.stop, o.omega_from, o.omega_to,
                            grid=o.grid, curves=o.curves, solver=o.solver,
                            integrator=o.integrator, settings=o.settings,
                            start_at=o.start_at, start_max_step=o.start_max_step,
                            max_curves=o.max_curves, jobs=c.get("jobs"),
                            executor=executor,
                            store=ChunkStore(out.path, out.fingerprint),
                            journal=out.file(CURVES_JOURNAL))
        if result.status.value == "interrupted":
            from geardyn.errors import Interrupted

            raise Interrupted(result.message)
        result.write(out, attrs={"command_line": command_line_of(argv)})
        _finish(out, result, curves=len(result.curves), codim2_points=len(result.codim2),
                cells=len(result.chart.cells) if result.chart is not None else 0,
                notes=result.notes,
                timing={"compute_s": result.compute_s, "curves_s": result.curves_s,
                        "chart_s": result.chart_s,
                        "per_curve_s": {t.id: t.seconds for t in result.curves}})
    out.file(CURVES_JOURNAL).unlink(missing_ok=True)
    print("\n".join(result.summary()))


def command_line_of(argv: list[str]) -> str:
    from geardyn.io.store import command_line

    return command_line(argv)


def timing_stage(stage: Stage, sub: Path, settings: PaperSettings, argv: list[str],
                 force: bool, executor: Any = None) -> None:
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
                                "newmark_error", "newmark_seconds", "ratio_newmark_over_hb",
                                "shooting_target", "shooting_error", "shooting_seconds")}
        for r in records:
            for k in cols:
                cols[k].append(r["preset"] if k == "preset" else r["timing"].get(k))
        out.write_csv("timing.csv", cols)
        out.write_netcdf("timing.nc", table_dataset(
            cols, nc_attrs({**data, "command_line": " ".join(argv)})))
        from geardyn.plots.paper import timing_figure

        out.write_figure("timing.png", timing_figure(data))
        out.complete(ratios=[r["timing"]["ratio_newmark_over_hb"] for r in records])


#: the stage kinds that run on worker processes
PARALLEL = ("bifurcation", "map", "sweep")


class _SharedPool:
    """One worker pool for every parallel stage: a pool's start (its workers' imports and
    numba's start-up) costs about a second, and eleven stages would pay it eleven times."""

    def __init__(self, jobs: int | None) -> None:
        self.jobs = jobs
        self.executor: Any = None

    def get(self) -> Any:
        if self.executor is None:
            from geardyn.sweeps.executor import make_executor

            self.executor = make_executor(jobs=self.jobs)
        return self.executor

    def drop(self) -> None:
        if self.executor is not None:
            with contextlib.suppress(Exception):
                self.executor.close()
            self.executor = None


#: the serial stage kinds: with two or more jobs they run in a side worker, one after
#: another, keeping one core busy while the parallel stages leave it idle (a pool's start, a
#: chain longer than the others). The timing stage is not among them: it measures, alone.
BESIDE = ("compare", "frc")


def runs_beside(stage: Stage) -> bool:
    """Whether ``stage`` runs in the side worker: the serial kinds (:data:`BESIDE`) and the
    maps that trace curves (two-parameter continuation is serial; their charts are small),
    run with the side worker's one process."""
    if stage.kind in BESIDE:
        return True
    return stage.kind == "map" and stage.call.get("curves", "none") != "none"


def _beside_task(task: tuple[Stage, Path, PaperSettings, bool]) -> dict[str, Any]:
    """One stage in the side worker (picklable); a map's chart runs in this process."""
    from geardyn.harmonic import kernels
    from geardyn.sweeps.executor import SerialExecutor

    stage, root, settings, force = task
    with kernels.using("numba"):
        return run_stage(stage, root, settings, force,
                         executor=SerialExecutor() if stage.kind == "map" else None)


def execution_order(plan: list[Stage]) -> list[int]:
    """The order the stages start in (indices into ``plan``): the timing stage first, while
    nothing else runs; then the stages of the side worker (:func:`runs_beside`: queued at
    once, run one after another); then the parallel ones, each as planned."""
    def rank(i: int) -> int:
        return 0 if plan[i].kind == "timing" else 1 if runs_beside(plan[i]) else 2

    return sorted(range(len(plan)), key=rank)


def _warm_kernels(pool: Any, echo: Callable[[str], None]) -> dict[str, Any]:
    """The kernels of every stage compiled (or loaded) before the first one, on both cores
    (:mod:`geardyn.paper.warm`). A part that fails is reported and left to its stages, which
    meet the same error and say it in their own records."""
    from geardyn.paper.warm import PARTS, warm

    t = time.perf_counter()
    futures = {pool.submit(warm, part): part for part in PARTS}
    parts: dict[str, Any] = {}
    try:
        for f, part in futures.items():
            try:
                parts[part] = pool.result(f)
            except Exception as exc:  # noqa: BLE001 - reported; the stages will say more
                parts[part] = {"error": f"{type(exc).__name__}: {exc}"}
    except BaseException:  # Ctrl-C or SIGTERM: stop the workers now, not after the parts
        pool.abort()
        raise
    compiled = sum(p.get("compile_s", 0.0) for p in parts.values())
    rec = {"seconds": time.perf_counter() - t, "compile_s": compiled, "parts": parts}
    what = (f"compiled on {len(PARTS)} cores ({compiled:.1f} s of compilation)" if compiled
            else "loaded from numba's cache")
    failed = [p for p, r in parts.items() if "error" in r]
    echo(f"kernels: {what} in {rec['seconds']:.1f} s"
         + (f"; failed: {', '.join(failed)} (left to the stages)" if failed else ""))
    return rec


def run_paper(root: Path, settings: PaperSettings, *, force: bool = False,
              echo: Callable[[str], None] = print,
              command_line: str = "geardyn paper") -> dict[str, Any]:
    """Every stage into ``root`` (resuming finished ones), then the report.

    The stages run on the compiled kernels throughout: the time integrations load numba
    anyway, and then its kernels are the faster ones at any harmonic count. With two or more
    jobs the serial stages (:func:`runs_beside`) run in a side worker process, one after
    another, while this process runs the parallel stages on the shared pool; the timing stage
    runs first, alone, after the kernels of every stage are compiled (on a first run) or
    loaded on both cores (:mod:`geardyn.paper.warm`). Every stage writes only its own
    folder, so the order changes no result."""
    from geardyn.harmonic import kernels
    from geardyn.io.store import write_json
    from geardyn.paper.build import write_report
    from geardyn.sweeps.executor import ProcessExecutor, cpu_count

    plan = stages(settings)
    state_path = root / STATE
    state: dict[str, Any] = {"settings": settings.identity(), "stages": {},
                             "command_line": command_line}
    t_all = time.perf_counter()
    pool = _SharedPool(settings.jobs)
    side = None
    beside: dict[Any, Stage] = {}
    n = len(plan)
    two_lanes = (settings.jobs or cpu_count()) >= 2

    def record(stage: Stage, rec: dict[str, Any], named: bool) -> None:
        state["stages"][stage.key] = rec
        write_json(state_path, state)  # progress survives an interruption
        tail = f" ({rec['error']})" if rec.get("error") else ""
        name = f"{stage.key}: " if named else ""
        echo(f"      {name}{rec['status']} in {rec['seconds']:.1f} s{tail}")

    def collect(block: bool) -> None:
        while beside:
            done = side.wait_first(beside) if block else {f for f in beside if f.done()}
            if not done:
                return
            for f in done:
                stage = beside.pop(f)
                try:
                    rec = side.result(f)
                except Exception as exc:  # noqa: BLE001 - the worker died: the stage failed
                    rec = {"status": "failed (exit 3)", "seconds": 0.0, "exit": 3,
                           "error": f"the side worker failed: {type(exc).__name__}: {exc}"}
                record(stage, rec, named=True)

    ok = False
    try:
        if two_lanes:
            state["kernels"] = _warm_kernels(pool.get(), echo)
        for i in execution_order(plan):
            stage = plan[i]
            if two_lanes and runs_beside(stage):
                if side is None:
                    side = ProcessExecutor(1)
                echo(f"[{i + 1}/{n}] {stage.figure}: {stage.key} ... (beside the next stages)")
                beside[side.submit(_beside_task, (stage, root, settings, force))] = stage
                continue
            echo(f"[{i + 1}/{n}] {stage.figure}: {stage.key} ...")
            with kernels.using("numba"):
                rec = run_stage(stage, root, settings, force,
                                executor=pool.get() if stage.kind in PARALLEL else None)
            if rec["exit"] != 0:
                pool.drop()  # a failure may have broken it: the next stage starts a new one
            record(stage, rec, named=bool(beside))
            if side is not None:
                collect(block=False)
        if side is not None:
            collect(block=True)
        ok = True
    finally:
        pool.drop()
        if side is not None:
            # after Ctrl-C or SIGTERM the side stage stops at once: its journal keeps its
            # finished points, and a rerun resumes it
            side.close() if ok else side.abort()
    state["stages"] = {s.key: state["stages"][s.key] for s in plan if s.key in state["stages"]}
    state["seconds"] = time.perf_counter() - t_all
    write_json(state_path, state)
    echo("writing the report ...")
    paths = write_report(root, settings, state)
    state["report"] = [str(p) for p in paths]
    return state


__all__ = ["STAGE_RUNNERS", "map_stage", "run_paper", "run_stage", "sweep_stage",
           "timing_stage"]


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


def sweep_stage(stage: Stage, sub: Path, settings: PaperSettings, argv: list[str],
                force: bool, executor: Any = None) -> None:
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
        ex = executor or make_executor(jobs=settings.jobs)
        try:
            futures = [ex.submit(_sweep_task, t) for t in tasks]
            results = [ex.result(f) for f in futures]
        finally:
            if ex is not executor:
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
        from geardyn.plots.paper import sweep_figure

        out.write_figure("sweep.png", sweep_figure(cols, meta))
        out.complete()


#: the study that runs each kind of stage
STAGE_RUNNERS = {"compare": compare_stage, "frc": frc_stage, "bifurcation": bifurcation_stage,
                 "map": map_stage, "timing": timing_stage, "sweep": sweep_stage}
