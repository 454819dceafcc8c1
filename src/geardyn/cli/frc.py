"""``geardyn frc``: amplitude-frequency curves by pseudo-arclength continuation, with the
Floquet stability of every point, folds, jumps, period doubling, grazing (seed Figs. 4-7b)."""

from __future__ import annotations

import argparse
import contextlib
import math
import time

from geardyn.cli import common

NAME = "frc"
HELP = "amplitude-frequency curve by continuation, with stability, folds, jumps, impacts"
DESCRIPTION = """\
Trace the periodic steady states from --from to --to by pseudo-arclength continuation of the
harmonic balance solution (through every turning point), with the Floquet multipliers of every
point (exact monodromy of the piecewise-linear flow), and write to --out DIR:
  frc.csv      one row per point: omega,omega_mesh,amplitude,q_max,q_min,q_mean,rms_dte_m,
               stable,impact,max_multiplier,branch (with --param NAME a leading NAME column;
               with --family a column for the family value; with --compare-linear a 'curve'
               column, nonlinear or linear)
  points.json  special points (fold, period_doubling, neimark_sacker, branch_point, grazing:
               kind, omega, located or only bracketed, multipliers), jump frequencies of up-
               and down-sweeps, and why each branch stopped
  frc.png      the curves: stable solid, unstable dashed, colour = impact regime, special
               points marked;  frc.nc  the dataset;  config.toml, run.json
Units: omega = w1/w0 (dimensionless rotational frequency of gear 1) for a gear pair, W for a
generic [system]; omega_mesh = z1 omega; amplitude, q_* are the dimensionless q = x1 - x2
(first element); rms_dte_m is the RMS of the fluctuating dynamic transmission error bc q in
metres; max_multiplier is the largest Floquet multiplier modulus (stable when < 1).
Every point is saved as it is found (DIR/frc.journal.jsonl, removed when the run completes):
a run stopped by Ctrl-C or SIGTERM writes frc.csv with its finished points and exits with
128 + the signal number; a stopped or killed run (even kill -9) resumes from its last saved
point when the same command is run again, and writes the same files as an uninterrupted run.
Period-2 branches are drawn in their own colour in frc.png."""

EPILOG = common.parameter_help()

CHECKPOINT = "frc.checkpoint.json"
#: every continuation point as it is found (append-only JSON lines; removed when complete)
JOURNAL = "frc.journal.jsonl"


def _family(text: str) -> tuple[str, list[float]]:
    if "=" not in text:
        raise argparse.ArgumentTypeError(f"must be NAME=v1,v2,... (got {text!r})")
    name, _, values = text.partition("=")
    name = name.strip()
    try:
        vals = [float(v) for v in values.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"values must be numbers (got {values!r})") from None
    if not name or not vals or not all(math.isfinite(v) for v in vals):
        raise argparse.ArgumentTypeError(f"must be NAME=v1,v2,... of finite numbers "
                                         f"(got {text!r})")
    return name, vals


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--from", dest="start", metavar="W1", type=common.finite_float,
                        required=True, help="start of the range (omega, dimensionless; or the "
                        "parameter's value in its unit with --param NAME)")
    parser.add_argument("--to", dest="stop", metavar="W2", type=common.finite_float,
                        required=True, help="end of the range (same unit as --from)")
    parser.add_argument("--param", default="omega", metavar="omega|NAME",
                        help="continuation parameter: omega (default) or a gear parameter "
                        "(c0, e0, f0, Tdm, km, b, ..., SI units) at fixed --omega")
    parser.add_argument("--omega", metavar="W", type=common.positive_float,
                        help="fixed frequency (dimensionless) for --param NAME")
    parser.add_argument("--family", metavar="NAME=v1,v2,...", type=_family,
                        help="one curve per value of a gear parameter (SI units), e.g. "
                        "c0=0.5,1,2")
    parser.add_argument("--compare-linear", action="store_true",
                        help="overlay the curve without backlash (b = 0, seed Fig. 4)")
    parser.add_argument("--max-points", metavar="N", type=common.positive_int, default=1000,
                        help="bound on the points per curve (count; default 1000)")
    parser.add_argument("--step", metavar="DS", type=common.positive_float,
                        help="initial arclength step (dimensionless; default range/100)")
    parser.add_argument("--max-step", metavar="DS", type=common.positive_float,
                        help="largest arclength step (dimensionless; default range/60)")
    parser.add_argument("--period-doubling", action="store_true",
                        help="at every located period-doubling point, switch to the period-2 "
                        "branch (base frequency W/2) and continue it (rows with period = 2)")
    parser.add_argument("--no-stability", action="store_true",
                        help="skip the Floquet multipliers (faster; stable column empty)")
    common.add_problem_options(parser)
    common.add_output_options(parser)


def _curves(problem, args):
    """(label dict, System builder of the continuation parameter) per requested curve."""
    from geardyn.errors import ConfigError

    pair = problem.pair
    specs = []
    family_name, family_values = args.family if args.family else (None, [None])
    if family_name is not None and pair is None:
        raise ConfigError("--family: needs a gear pair (a generic [system] has no named "
                          "parameters)")
    for value in family_values:
        base_pair = pair.replace(**{family_name: value}) if family_name else pair
        label = {family_name: value} if family_name else {}
        specs.append((label | ({"curve": "nonlinear"} if args.compare_linear else {}),
                      base_pair, problem.system if base_pair is None else None, False))
        if args.compare_linear:
            specs.append((label | {"curve": "linear"}, base_pair,
                          problem.system if base_pair is None else None, True))
    return family_name, specs


def run(args: argparse.Namespace) -> int:
    # frc.png is drawn on the other core, by a worker that imports matplotlib meanwhile
    with common.figure_worker() as figures:
        return _run(args, figures)


def _run(args: argparse.Namespace, figures) -> int:
    problem = common.resolve_problem(args)
    common.warn_risky(problem, harmonic_balance=True)
    from geardyn.errors import ConfigError

    param = args.param
    if param != "omega":
        if problem.pair is None:
            raise ConfigError(f"--param {param}: a generic [system] supports --param omega only")
        from geardyn.model.params import PARAMETERS

        if param not in PARAMETERS:
            raise ConfigError(f"--param {param}: unknown gear parameter (known: omega, "
                              f"{', '.join(PARAMETERS)})")
        if args.omega is None:
            raise ConfigError(f"--param {param}: needs --omega (the fixed frequency)")
        for v in (args.start, args.stop):
            problem.pair.replace(**{param: v})  # validates the range ends
    elif args.start <= 0 or args.stop <= 0:
        raise ConfigError(f"--from/--to: frequencies must be > 0 (got {args.start}, "
                          f"{args.stop})")
    if args.start == args.stop:
        raise ConfigError(f"--to: must differ from --from (both {args.start})")
    family_name, specs = _curves(problem, args)
    if family_name is not None:
        for v in args.family[1]:
            problem.pair.replace(**{family_name: v})
        if family_name == param:
            raise ConfigError(f"--family {family_name}: is also the continuation parameter")
    identity = {"param": param, "from": args.start, "to": args.stop, "omega": args.omega,
                "family": list(args.family) if args.family else None,
                "compare_linear": args.compare_linear, "max_points": args.max_points,
                "period_doubling": args.period_doubling,
                "step": args.step, "max_step": args.max_step,
                "stability": not args.no_stability, "preset": problem.preset,
                "problem": problem.document}
    out = common.open_output(args, NAME, identity)
    progress: dict = {"curves": [], "current": {}, "restored": 0, "computed": 0}
    with out.guard(), _interrupts() as caught:
        try:
            result = _compute(problem, args, specs, out, progress)
            _write(problem, args, out, result, family_name, figures=figures)
        except KeyboardInterrupt:
            return _interrupted(problem, args, out, progress, family_name, caught)
        except SystemError as exc:  # an interrupt raised inside a compiled kernel
            from geardyn.errors import interrupt_cause

            if interrupt_cause(exc) is None:
                raise
            return _interrupted(problem, args, out, progress, family_name, caught)
        out.complete(points=len(result["rows"]), stop_reasons=result["stop_reasons"],
                     restored_points=progress["restored"],
                     computed_points=progress["computed"])
        _journal(out).remove()
    n_sp = len(result["special"])
    print(f"frc: {len(specs)} curve(s), {len(result['rows'])} points, {n_sp} special points "
          f"in {result['seconds']:.2f} s of computation"
          + (f" (resumed: {progress['restored']} saved points reused, "
             f"{progress['computed']} computed)" if progress["restored"] else ""))
    for reason in result["stop_reasons"]:
        print(f"  stopped: {reason}")
    for j in result["jumps"]:
        print(f"  {j['kind']} at {param} = {j['at']:.6g}"
              + ("" if j["located"] else " (bracketed)"))
    print(f"  wrote {out.path}/{{{', '.join(out.outputs)}}}")
    return 0


@contextlib.contextmanager
def _interrupts():
    """SIGTERM raises KeyboardInterrupt like Ctrl-C (the run stops cleanly, keeping its
    results); yields a dict that records which signal came (``signal``)."""
    import signal

    caught: dict = {"signal": None, "defer": 0, "pending": False}
    _DEFERRAL.append(caught)

    def on_signal(signum, frame):  # noqa: ARG001
        caught["signal"] = signum
        if caught["defer"]:  # inside a critical section: raise when it ends
            caught["pending"] = True
            return
        raise KeyboardInterrupt

    previous = {}
    for sig in (signal.SIGINT, signal.SIGTERM):
        try:
            previous[sig] = signal.signal(sig, on_signal)
        except (ValueError, OSError):  # not the main thread: keep the defaults
            pass
    try:
        yield caught
    finally:
        _DEFERRAL.remove(caught)
        for sig, handler in previous.items():
            signal.signal(sig, handler)


#: the signal state of the running ``_interrupts`` blocks (innermost last)
_DEFERRAL: list[dict] = []


@contextlib.contextmanager
def _signals_deferred():
    """Hold an interrupt back for the duration (it is raised right after), so that it never
    falls between saving a point to the journal and recording its row."""
    state = _DEFERRAL[-1] if _DEFERRAL else None
    if state is None:
        yield
        return
    state["defer"] += 1
    try:
        yield
    finally:
        state["defer"] -= 1
    if not state["defer"] and state["pending"]:
        state["pending"] = False
        raise KeyboardInterrupt


def _interrupted(problem, args, out, progress, family_name, caught) -> int:
    """Write the finished points of an interrupted run and say how to resume."""
    import signal
    import sys

    for sig in (signal.SIGINT, signal.SIGTERM):  # finish writing what we have
        with contextlib.suppress(ValueError, OSError):
            signal.signal(sig, signal.SIG_IGN)
    rows = [r for c in progress["curves"] for r in c["rows"]]
    rows += [r for branch_rows in progress["current"].values() for r in branch_rows]
    curves = progress["curves"]
    partial = {"rows": rows, "special": [x for c in curves for x in c["special"]],
               "jumps": [j for c in curves for j in c["jumps"]],
               "stop_reasons": [c["stop_reason"] for c in curves] + ["interrupted"]}
    _journal(out).close()
    _write(problem, args, out, partial, family_name, partial=True)
    name = signal.Signals(caught["signal"]).name if caught["signal"] else "SIGINT"
    out.update(status="interrupted", signal=name, points=len(rows),
               restored_points=progress["restored"], computed_points=progress["computed"])
    print(f"geardyn: error: interrupted ({name}): {len(rows)} finished points saved in "
          f"{out.path} "
          f"(frc.csv holds them); run the same command again to resume", file=sys.stderr)
    return 128 + int(caught["signal"] or signal.SIGINT)


def _build_system(problem, pair, system, linear, param, value):
    if pair is not None:
        if param != "omega":
            pair = pair.replace(**{param: value})
        if linear:
            pair = pair.replace(b=0.0)
        return pair.to_system()
    return system.with_half_gaps(0.0) if linear else system


def _journal(out):
    from geardyn.continuation.journal import Journal

    return Journal(out.file(JOURNAL))


def _saved_states(out, journal) -> dict:
    """``(curve key, branch id) -> saved state`` from the journal of a resumed run (the
    journal of another run, or of none, is discarded)."""
    records = journal.load() if out.resumed else []
    if not records or records[0].get("journal") != out.fingerprint:
        journal.remove()
        journal.append({"journal": out.fingerprint})
        return {}
    states: dict = {}
    for rec in records[1:]:
        st = states.setdefault((rec["k"], rec["b"]), {"points": [], "special_points": [],
                                                      "rows": [], "next_ds": None,
                                                      "stop_reason": None, "direction": None,
                                                      "reference_index": None})
        if "end" in rec:
            st["stop_reason"] = rec["end"]
            continue
        state = rec["state"]
        st["points"].append(state["point"])
        st["special_points"] += state["special"]
        st["next_ds"] = state["next_ds"]
        st["reference_index"] = state.get("reference_index")
        st["rows"].append(rec["row"])
        st["direction"] = rec.get("dir")
    return {k: v for k, v in states.items() if v["points"]}


def _compute(problem, args, specs, out, progress) -> dict:
    """All curves; every point goes to the journal as it is found, every finished curve to
    the checkpoint. ``progress`` holds the finished curves and the rows of the current one
    (what an interruption keeps).

    Runs with one BLAS thread: the factorisations here are at most a few hundred unknowns,
    too small to gain from threads, and on a busy machine a threaded BLAS spins and waits
    (the 300-harmonic Table 1 curve took 31 s with two threads, 8.6 s with one)."""
    from threadpoolctl import threadpool_limits

    from geardyn.harmonic.newton import STRUCTURED_MIN_HARMONICS

    if problem.basis().n_harmonics >= STRUCTURED_MIN_HARMONICS:
        # the structured solves factorise with scipy's own BLAS: load it now, so that the
        # limit covers it (a library loaded later keeps its default thread count)
        import scipy.linalg  # noqa: F401
    with threadpool_limits(limits=1):
        return _compute_curves(problem, args, specs, out, progress)


def _compute_curves(problem, args, specs, out, progress) -> dict:
    from geardyn.continuation.frc import default_options, frequency_response, parameter_response
    from geardyn.errors import ConfigError, ConvergenceError, NumericalError

    param = args.param
    checkpoint = _read_checkpoint(out.file(CHECKPOINT)) if out.resumed else None
    done = {c["key"] for c in (checkpoint or {}).get("curves", [])}
    curves = progress["curves"]
    curves += list((checkpoint or {}).get("curves", []))
    journal = _journal(out)
    saved = _saved_states(out, journal)
    hb_options = problem.hb_options()
    basis = problem.basis()
    for index, (label, pair, system, linear) in enumerate(specs):
        key = f"{index}:" + ",".join(f"{k}={v}" for k, v in sorted(label.items()))
        if key in done:
            continue
        start = time.perf_counter()
        if param == "omega":
            gs = _build_system(problem, pair, system, linear, param, None)
            sysm = gs.system if pair is not None else gs
            to_w = gs.base_frequency if pair is not None else float
            lam_from, lam_to = to_w(args.start), to_w(args.stop)
            mesh = gs.omega_mesh if pair is not None else None
            omega_of = (lambda W, gs=gs: gs.omega_from_base(W)) if pair is not None else float
            dte = gs.dte_scale if pair is not None else None
        else:
            gs0 = _build_system(problem, pair, None, linear, param, args.start)
            gs1 = _build_system(problem, pair, None, linear, param, args.stop)
            if gs0.base_per_omega != gs1.base_per_omega:
                raise ConfigError(f"--param {param}: the range switches the torque fluctuation "
                                  f"on or off (it changes the base frequency); keep both ends "
                                  f"on one side of 0")
            lam_from, lam_to = args.start, args.stop
            W = gs0.base_frequency(args.omega)
            mesh = gs0.omega_mesh
            dte = gs0.dte_scale
            omega_of = None
        span = abs(lam_to - lam_from)
        copt = default_options(lam_from, lam_to, tol=max(hb_options.tol, 1e-10),
                               max_points=args.max_points,
                               **({"ds": min(args.step, args.max_step or span)}
                                  if args.step else {}),
                               **({"ds_max": max(args.max_step, args.step or 0)}
                                  if args.max_step else {}))
        stability = not args.no_stability
        rows_of: dict = {}  # branch id -> rows (saved and new), in order
        progress["current"] = rows_of

        def recorder(branch_id, period, journal_id=None, key=key, label=label, mesh=mesh,
                     dte=dte, omega_of=omega_of, rows_of=rows_of):
            """``(resume state or None, on_state, finish)`` of one branch of this curve
            (``journal_id``: its key in the journal when not ``branch_id``)."""
            jid = branch_id if journal_id is None else journal_id
            st = saved.get((key, jid))
            rows = rows_of[branch_id] = []
            resume = None
            if st is not None:
                rows += st["rows"]
                progress["restored"] += len(st["rows"])
                resume = {k: st[k] for k in ("points", "special_points", "next_ds",
                                             "stop_reason", "direction", "reference_index")}
            n_special = [len(st["special_points"]) if st else 0]

            def record_point(cont, p):
                from geardyn.analysis.measures import solution_row
                from geardyn.continuation.journal import state_record

                omega = omega_of(p.lam) if param == "omega" else args.omega
                row = {param: p.lam} if param != "omega" else {}
                row.update(label)
                row.update(solution_row(p.solution, omega=omega,
                                        omega_mesh=mesh(omega) if mesh else None,
                                        dte_scale=dte, stability=p.stability,
                                        branch=branch_id))
                row["period"] = period
                rec = {"k": key, "b": jid, "state": state_record(cont, p, n_special[0]),
                       "row": row}
                if period != 1:
                    rec["dir"] = int(cont.options.direction)
                with _signals_deferred():  # the journal and the rows stay in step
                    rec = journal.append(rec)
                    n_special[0] = len(cont.special_points)
                    rows.append(rec["row"])
                    progress["computed"] += 1

            def record_end(finished):
                if st is None or st["stop_reason"] is None:
                    journal.append({"k": key, "b": jid, "end": finished.stop_reason})

            return resume, record_point, record_end

        try:
            resume, on_state, finish = recorder(index, 1)
            if param == "omega":
                branch = frequency_response(sysm, lam_from, lam_to, basis,
                                            hb_options=hb_options, options=copt,
                                            stability=stability, resume=resume,
                                            on_state=on_state)
            else:
                def build(v, pair=pair, linear=linear):
                    return _build_system(problem, pair, None, linear, param, v).system

                branch = parameter_response(build, param, W, lam_from, lam_to, basis,
                                            hb_options=hb_options, options=copt,
                                            stability=stability, resume=resume,
                                            on_state=on_state)
            finish(branch)
        except ConvergenceError as exc:
            raise ConvergenceError(f"continuation could not start ({exc})",
                                   residual=exc.residual, iterations=exc.iterations,
                                   where=f"{param} = {args.start:.6g}") from None
        except ArithmeticError as exc:
            raise NumericalError(f"continuation failed: {type(exc).__name__}: {exc}") from exc
        branches = [(branch, index, 1)]
        if args.period_doubling and param == "omega":
            branches += _period_doubled(branch, copt, hb_options, stability, index, recorder)
        rows: list[dict] = []
        special, jumps = [], []
        for br, branch_id, period in branches:
            rows += rows_of[branch_id]
            for sp in br.special_points:
                d = sp.as_dict()
                d["omega"] = omega_of(sp.lam) if param == "omega" else args.omega
                if param != "omega":
                    d[param] = sp.lam
                d.pop("lam")
                if mesh:
                    d["omega_mesh"] = mesh(d["omega"])
                d.update(label)
                d["branch"] = branch_id
                d["period"] = period
                special.append(d)
            for j in br.jumps():
                at = omega_of(j["lam"]) if param == "omega" else j["lam"]
                jumps.append({"kind": j["kind"], "at": at, "parameter": param,
                              "amplitude": j["amplitude_before"], "located": j["located"],
                              "branch": branch_id, "period": period, **label})
        curves.append({"key": key, "rows": rows, "special": special, "jumps": jumps,
                       "stop_reason": "; ".join(f"branch {b_id}: {br.stop_reason}"
                                                for br, b_id, _ in branches),
                       "seconds": time.perf_counter() - start,
                       "n": len(rows), "label": label})
        progress["current"] = {}
        # finished curves survive an interruption: the next run skips them
        out.write_json(CHECKPOINT, {"curves": curves})
    journal.close()
    rows = [r for c in curves for r in c["rows"]]
    return {"rows": rows, "special": [s for c in curves for s in c["special"]],
            "jumps": [j for c in curves for j in c["jumps"]],
            "stop_reasons": [c["stop_reason"] for c in curves],
            "curves": curves, "seconds": sum(c["seconds"] for c in curves)}


def _period_doubled(branch, copt, hb_options, stability, index, recorder) -> list:
    """Period-2 branches born at the located period-doubling points of ``branch``
    (``recorder(branch_id, period)``: resume state and journal callbacks of a branch)."""
    from geardyn.continuation.switching import period_doubled_branch
    from geardyn.errors import NumericalError

    out = []
    ends: list[float] = []
    pds = [s for s in branch.special_points if s.kind == "period_doubling" and s.located]
    for attempt, sp in enumerate(pds):
        # the end of a traced branch is detected to within a step, not located
        if any(abs(sp.lam - e) <= copt.ds_max for e in ends):
            continue  # the other end of a period-2 branch already traced
        branch_id = f"{index}.{len(out) + 1}"
        resume, on_state, finish = recorder(branch_id, 2, f"{index}:pd{attempt}")
        try:
            b2 = period_doubled_branch(sp.solution, copt, hb_options=hb_options,
                                       stability=stability, resume=resume,
                                       on_state=on_state)
        except NumericalError as exc:
            print(f"  period doubling at W = {sp.lam:.6g}: {exc}")
            continue
        finish(b2)
        ends.append(b2.points[-1].lam)
        out.append((b2, branch_id, 2))
    return out


def _read_checkpoint(path) -> dict | None:
    """The finished curves of an interrupted run (``None`` if absent or unreadable)."""
    import json

    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) and isinstance(data.get("curves"), list) else None


def _columns(rows: list[dict], lead: list[str]) -> dict[str, list]:
    from geardyn.analysis.measures import FRC_COLUMNS

    names = list(dict.fromkeys(lead + list(FRC_COLUMNS)))
    for r in rows:
        for k in r:
            if k not in names:
                names.append(k)
    return {n: [r.get(n) for r in rows] for n in names}


def _write(problem, args, out, result, family_name, partial: bool = False,
           figures=None) -> None:
    """``frc.csv``, ``points.json`` and (unless ``partial``: an interrupted run's finished
    points) ``config.toml``, ``frc.nc``, ``frc.png`` (by the figure worker ``figures`` when
    there is one, while the other files are written)."""
    from geardyn.io.store import command_line, nc_attrs

    lead = ([args.param] if args.param != "omega" else []) + (
        [family_name] if family_name else []) + (["curve"] if args.compare_linear else [])
    cols = _columns(result["rows"], lead)
    out.write_csv("frc.csv", cols)
    x = args.param
    if x == "omega":
        xlabel = ("omega = w1/w0 (dimensionless rotational frequency)" if problem.is_gear_pair
                  else "W (dimensionless base frequency)")
    else:
        from geardyn.model.params import PARAMETERS

        xlabel = f"{x} [{PARAMETERS[x][0]}] at omega = {args.omega:g}"
    ylabel = ("amplitude of q = x1 - x2, (q_max - q_min)/2 (dimensionless)"
              if problem.is_gear_pair else "amplitude of q1, (q_max - q_min)/2 (dimensionless)")
    plot = {"x": x, "xlabel": xlabel, "ylabel": ylabel, "title": _title(problem, args),
            "group_by": [c for c in lead if c != x]}
    meta = {"command_line": command_line(args.argv), "parameters": problem.parameters(),
            "solver": problem.solver_settings(), "param": args.param,
            "stop_reasons": result["stop_reasons"]}
    points = {"special_points": result["special"], "jumps": result["jumps"],
              "stop_reasons": result["stop_reasons"], "plot": plot, **meta}
    if partial:
        points["interrupted"] = True
    out.write_json("points.json", points)
    if partial:
        return
    frc_png = common.start_figure(out, figures, "frc.png", figure, cols, points)
    out.write_text("config.toml", problem.to_toml())
    from geardyn import __version__
    from geardyn.io.netcdf3 import table_dataset

    nc_meta = {"geardyn_version": __version__, **meta, "config_toml": problem.to_toml(),
               "title": "geardyn amplitude-frequency curve (frc)"}
    out.write_netcdf("frc.nc", table_dataset(cols, nc_attrs(nc_meta)))
    frc_png()


def figure(cols: dict[str, list], points: dict):
    """``frc.png`` from the ``frc.csv`` columns and ``points.json`` alone (also for
    ``geardyn plot``)."""
    from geardyn.plots import frc_figure

    plot = points["plot"]
    x = plot["x"]
    keys = list(zip(*(cols[g] for g in plot["group_by"]), strict=True)) if plot["group_by"] \
        else [()] * len(cols[x])
    groups: dict[tuple, list[int]] = {}
    for i, k in enumerate(keys):
        groups.setdefault(tuple(str(v) for v in k), []).append(i)

    def flag(v):
        return True if v in (None, "") else bool(int(float(v))) if not isinstance(v, bool) else v

    period = cols.get("period") or [None] * len(cols[x])
    doubled = [i for i in range(len(cols[x])) if str(period[i]) not in ("", "None", "1")]
    skip = set(doubled)
    curves, labels = [], []
    for k, idx in groups.items():
        idx = [i for i in idx if i not in skip]
        if not idx:
            continue
        curves.append({x: [float(cols[x][i]) for i in idx],
                       "amplitude": [float(cols["amplitude"][i]) for i in idx],
                       "stable": [flag(cols["stable"][i]) for i in idx],
                       "impact": [str(cols["impact"][i]) for i in idx],
                       "branch": [str(cols["branch"][i]) for i in idx]})
        labels.append(", ".join(f"{g} = {v}" for g, v in zip(plot["group_by"], k,
                                                               strict=True)) or None)
    special = [{**sp, x: sp.get(x, sp["omega"])} for sp in points["special_points"]]
    fig = frc_figure(curves, x=x, xlabel=plot["xlabel"], ylabel=plot["ylabel"],
                     special=special, labels=labels if any(labels) else None,
                     title=plot["title"])
    if doubled:
        _draw_period_doubled(fig.axes[0], cols, x, doubled, flag)
    return fig


#: style of the period-2 branches (traced in the basis of W/2): one colour whatever the
#: impact regime, stable solid, unstable dashed
PERIOD2_COLOR = "tab:purple"
PERIOD2_LABEL = "period-2 (base omega/2)"


def _draw_period_doubled(ax, cols, x, rows, flag) -> None:
    """Overlay the period-2 rows (indices ``rows``) on ``ax``, one line per run of equal
    stability within a branch, and redo the legend."""
    by_branch: dict[str, list[int]] = {}
    for i in rows:
        by_branch.setdefault(str(cols["branch"][i]), []).append(i)
    seen = set()
    for idx in by_branch.values():
        xs = [float(cols[x][i]) for i in idx]
        amp = [float(cols["amplitude"][i]) for i in idx]
        stable = [flag(cols["stable"][i]) for i in idx]
        start = 0
        for j in range(1, len(idx) + 1):
            if j == len(idx) or stable[j] != stable[start]:
                seg = slice(start, min(j + 1, len(idx)))  # runs join: no gap in the curve
                label = None
                if stable[start] not in seen:
                    seen.add(stable[start])
                    label = f"{PERIOD2_LABEL}, {'stable' if stable[start] else 'unstable'}"
                ax.plot(xs[seg], amp[seg], "-" if stable[start] else "--",
                        color=PERIOD2_COLOR, lw=1.8 if stable[start] else 1.2, label=label)
                start = j
    ax.legend(fontsize=7, loc="best")


def replot(directory) -> list:
    """Redraw ``frc.png`` in ``directory`` from its ``frc.csv`` and ``points.json``."""
    import csv
    import json
    from pathlib import Path

    from geardyn.io.store import write_figure

    d = Path(directory)
    with open(d / "frc.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    cols = {k: [r[k] for r in rows] for k in (rows[0].keys() if rows else [])}
    points = json.loads((d / "points.json").read_text())
    return [write_figure(d / "frc.png", figure(cols, points))]


def _title(problem, args) -> str:
    if problem.pair is not None:
        p = problem.pair
        varied = {args.family[0] if args.family else None, args.param}
        shown = ", ".join(f"{k} = {getattr(p, k):g}" for k in ("c0", "e0", "f0")
                          if k not in varied)
        return (f"{'preset ' + problem.preset if problem.preset else 'gear pair'}: {shown}, "
                f"b/bc = {p.b / p.bc:g}, {problem.n_harmonics} harmonics")
    return f"generic system, {problem.n_harmonics} harmonics"
