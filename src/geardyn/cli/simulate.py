"""``geardyn simulate``: time integration (compiled Newmark or the reference integrator)."""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass, field
from typing import Any

from geardyn.cli import common

NAME = "simulate"
HELP = "time response over P periods (Newmark or reference integration)"
DESCRIPTION = """\
Integrate the equations of motion over --periods P base periods T = 2 pi / W (after
--transient P0 discarded periods) from tau = 0 and write to --out DIR:
  timeseries.csv  the recorded states: tau,x1,x2,q,dte_m,u,v1,v2 (gear pair) or
                  tau,x1..xn,q1..qm,u1..um,v1..vn (generic system), the columns of
                  'geardyn solve' (waveform.csv); every --record-every-th step of the
                  recorded periods, from tau = P0 T to (P0 + P) T inclusive
  poincare.csv    one row per base period: period,tau,x1..xn,v1..vn,q (gear pair) or
                  q1..qm: the state at tau = k T (phase 0 of every excitation) for
                  k = P0 .. P0 + P (P + 1 rows: the start of the first recorded period
                  to the end of the last); 'period' is k
  timeseries.png  the DOFs, dte (or q_e) with the gap boundaries E +- b, and the Poincare
                  section (q, dq/dtau) at tau = k T
  timeseries.nc   all of it as a netCDF dataset (xarray reads it), with the settings and counters
  config.toml     the resolved input (rerun with --config);  run.json  the run manifest
--omega is dimensionless: for a gear pair the rotational frequency omega = w1/w0 of gear 1
(w0 = sqrt(kt1/J1)/4 rad/s), mapped to the base frequency W (W = z1 omega with f0 = 0, the
mesh; W = z1 omega / lcm(z1, z2) with torque fluctuation); for a generic [system] --omega is
W itself. tau = w0 t; x, q, u, v = dx/dtau are dimensionless, dte_m = bc q is in metres.
The start (default) is the static equilibrium under the mean loads, at rest.
A blow-up (|x| > 1e12 or non-finite) ends with exit status 3 and the tau where it failed;
the periods integrated before it are kept in poincare.csv, timeseries.csv and
timeseries.nc (status 'failed', with the error)."""

EPILOG = common.parameter_help()

#: most rows timeseries.csv may hold (about 25 bytes per number: ~200 MB for a gear pair)
MAX_RECORDED = 1_000_000
#: most integration steps one run may take (Newmark: ~25 min at 70 M steps/s)
MAX_STEPS = 10**11
#: Newmark steps per integration chunk (a blow-up keeps the chunks before it)
CHUNK_STEPS = 1 << 22
METHODS = ("newmark", "reference")


def float_list(text: str) -> tuple[float, ...]:
    """Comma-separated finite numbers (``0.1,-2,3e-3``)."""
    parts = [p for p in text.replace(" ", "").split(",")]
    try:
        values = tuple(float(p) for p in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"must be comma-separated numbers, one per DOF (got {text!r})") from None
    if not values or not all(math.isfinite(v) for v in values):
        raise argparse.ArgumentTypeError(f"must be finite numbers, one per DOF (got {text!r})")
    return values


def nonneg_int(text: str) -> int:
    """An integer >= 0."""
    try:
        value = int(text.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer >= 0 (got {text!r})") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be an integer >= 0 (got {text!r})")
    return value


def steps_int(text: str) -> int:
    """An integer >= 2 (steps per period)."""
    value = common.positive_int(text)
    if value < 2:
        raise argparse.ArgumentTypeError(f"must be an integer >= 2 (got {text!r})")
    return value


def add_model_options(parser: argparse.ArgumentParser) -> None:
    """``--preset``, ``--config``, ``--set`` (as :func:`common.add_problem_options`, without the
    harmonic-balance options: here ``--method`` chooses the integrator)."""
    g = parser.add_argument_group("problem (precedence: --set over --config over --preset)")
    g.add_argument("--preset", metavar="NAME",
                   help="gear parameter set to start from (table1: seed Table 1, SI units)")
    g.add_argument("--config", metavar="FILE.toml",
                   help="TOML config: preset/[gear] (SI units) or a generic dimensionless "
                   "[system]")
    g.add_argument("--set", metavar="NAME=VALUE", action="append", default=[], dest="sets",
                   help="override a gear parameter in SI units (e.g. ct1=100 [N m s/rad]) or "
                   "a config key path (system.damping=[[0.05]]); repeatable")
    common.add_debug_option(parser)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--omega", metavar="W", type=common.positive_float, required=True,
                        help="frequency, dimensionless: w1/w0 for a gear pair, the base "
                        "frequency W for a generic [system]")
    parser.add_argument("--periods", metavar="P", type=common.positive_int, required=True,
                        help="base periods T = 2 pi / W to record (count)")
    add_model_options(parser)
    g = parser.add_argument_group("integration")
    g.add_argument("--method", choices=METHODS, default="newmark",
                   help="newmark: compiled average-acceleration Newmark (default); reference: "
                   "solve_ivp (DOP853, rtol 1e-11) restarted at every contact change (slow, "
                   "accurate)")
    g.add_argument("--steps-per-period", metavar="N", type=steps_int,
                   help="Newmark steps per base period (count >= 2; default 800 per period of "
                   "the fastest time scale: ceil(800 max(1, H, w_max/W))); for the reference "
                   "method the grid of recorded instants")
    g.add_argument("--transient", metavar="P0", type=nonneg_int, default=0,
                   help="base periods integrated and discarded before recording (count, "
                   "default 0)")
    g.add_argument("--record-every", metavar="K", type=common.positive_int, default=1,
                   help="keep every K-th step in timeseries.csv (count, default 1)")
    g.add_argument("--x0", metavar="X1,X2,...", type=float_list,
                   help="initial displacements at tau = 0, one per DOF, dimensionless "
                   "(default: the static equilibrium; write --x0=-1,2 if the first is "
                   "negative)")
    g.add_argument("--v0", metavar="V1,V2,...", type=float_list,
                   help="initial velocities dx/dtau, one per DOF (default: 0, at rest)")
    common.add_output_options(parser)


@dataclass
class Integration:
    """What :func:`integrate` finished (possibly only part of the run)."""

    nsp: int
    period: float
    tau: list = field(default_factory=list)  # per chunk: recorded instants
    x: list = field(default_factory=list)
    v: list = field(default_factory=list)
    poincare_k: list = field(default_factory=list)
    poincare_x: list = field(default_factory=list)
    poincare_v: list = field(default_factory=list)
    periods_done: int = 0  # base periods integrated from tau = 0 (transient included)
    steps: int = 0
    wall_time: float = 0.0
    stats: dict = field(default_factory=dict)
    error: Any = None  # the IntegrationError that ended the run early


def integrate(system: Any, W: float, method: str, total: int, first: int, nsp: int,
              stride: int, x0: Any, v0: Any) -> Integration:
    """Integrate ``total`` periods in chunks; record from period ``first`` on.

    Records the steps ``first N + k stride`` (``N = nsp``) of the recorded periods and every
    Poincare sample ``k T`` for ``k >= first``. Newmark runs in chunks of about
    :data:`CHUNK_STEPS` steps (the state at a chunk's end starts the next; the phases are 0
    there), the reference integrator period by period; a blow-up ends the run with what the
    earlier chunks (periods) finished and the error in ``error`` (a failing Newmark chunk is
    retried period by period so that every completed period is kept).
    """
    import numpy as np

    from geardyn.errors import IntegrationError
    from geardyn.integrate.newmark import NewmarkOptions, prepare, run_newmark
    from geardyn.integrate.reference import ReferenceOptions, run_reference
    from geardyn.integrate.response import RecordPlan

    T = 2.0 * math.pi / W
    res = Integration(nsp=nsp, period=T)
    count = ((total - first) * nsp) // stride + 1
    rec0 = first * nsp  # global step index of the first recorded state
    k_next = 0  # next recorded sample
    if method == "newmark":
        opts = NewmarkOptions(steps_per_period=nsp)
        prepared = prepare(system, W, opts)
        chunk = max(1, CHUNK_STEPS // nsp)
    else:
        ropts = ReferenceOptions()
        chunk = 1
    x = np.asarray(x0, dtype=float)
    v = np.asarray(v0, dtype=float)
    if first == 0:
        res.poincare_k.append(0)
        res.poincare_x.append(x.copy())
        res.poincare_v.append(v.copy())
    p = 0
    retried = False
    while p < total:
        n = min(chunk, total - p)
        lo, hi = p * nsp, (p + n) * nsp
        g = rec0 + k_next * stride
        if k_next < count and g <= hi:
            start = max(g, lo)
            local = RecordPlan(start - lo, stride, min(count - k_next, (hi - start) // stride + 1))
        else:
            local = RecordPlan(0, 1, 0)
        try:
            if method == "newmark":
                raw = run_newmark(system, W, n, x, v, local, opts, prepared, period_offset=p)
            else:
                raw = run_reference(system, W, n, x, v, local, nsp, ropts, period_offset=p)
        except IntegrationError as exc:
            if n > 1 and not retried:  # keep every period before the failure
                chunk, retried = 1, True
                continue
            res.error = exc
            break
        if local.count:
            i = lo + local.indices()
            res.tau.append((i // nsp) * T + (i % nsp) * (T / nsp))
            res.x.append(raw.x)
            res.v.append(raw.v)
            k_next += local.count
        for j in range(1, n + 1):
            if p + j >= first:
                res.poincare_k.append(p + j)
                res.poincare_x.append(raw.x_poincare[:, j].copy())
                res.poincare_v.append(raw.v_poincare[:, j].copy())
        res.steps += raw.steps
        res.wall_time += raw.wall_time
        for key, val in raw.stats.items():
            if isinstance(val, int) and not isinstance(val, bool) and key != "steps_per_period":
                res.stats[key] = res.stats.get(key, 0) + val
            else:
                res.stats[key] = val
        x, v = raw.x_poincare[:, -1].copy(), raw.v_poincare[:, -1].copy()
        p += n
        res.periods_done = p
    return res


def run(args: argparse.Namespace) -> int:
    with common.figure_worker() as figures:  # imports matplotlib on the other core
        return _run(args, figures)


def _run(args: argparse.Namespace, figures) -> int:
    from geardyn.io.config import resolve

    # every input is validated before the output folder is touched
    problem = resolve(preset=args.preset, config=args.config, sets=args.sets)
    common.warn_risky(problem, harmonic_balance=False)
    omega = float(args.omega)
    W = problem.base_frequency(omega)
    if not (math.isfinite(W) and W > 0):
        raise common.UsageError(f"--omega {args.omega}: gives a base frequency W = {W!r}, "
                                f"which is not a finite number > 0")
    system = problem.system
    n = system.n_dof
    for name in ("x0", "v0"):
        value = getattr(args, name)
        if value is not None and len(value) != n:
            raise common.UsageError(f"--{name}: must have {n} numbers, one per DOF "
                                    f"({', '.join(system.labels)}; got {len(value)})")
    from geardyn.integrate import default_steps_per_period

    nsp = args.steps_per_period or default_steps_per_period(system, W)
    periods, transient, stride = args.periods, args.transient, args.record_every
    rows = (periods * nsp) // stride + 1
    if rows > MAX_RECORDED:
        need = -(-(periods * nsp) // (MAX_RECORDED - 1))
        raise common.UsageError(
            f"--periods {periods} at {nsp} steps per period would record {rows} rows "
            f"(limit {MAX_RECORDED}); use --record-every {need} or more, or fewer periods")
    if (periods + transient) * nsp > MAX_STEPS:
        raise common.UsageError(
            f"--periods {periods} + --transient {transient} at {nsp} steps per period is "
            f"{(periods + transient) * nsp:.3g} steps (limit {MAX_STEPS:.0e}); use fewer "
            f"periods or --steps-per-period")

    import numpy as np

    from geardyn.integrate import static_equilibrium

    x0 = np.array(args.x0) if args.x0 is not None else static_equilibrium(system, W)
    v0 = np.array(args.v0) if args.v0 is not None else np.zeros(n)
    settings = {"method": args.method, "periods": periods, "transient_periods": transient,
                "steps_per_period": nsp, "record_every": stride,
                "x0": x0.tolist(), "v0": v0.tolist(),
                "start": "given" if args.x0 is not None else "static equilibrium"}
    identity = {"omega": omega, "preset": problem.preset, "problem": problem.document,
                **settings}
    out = common.open_output(args, NAME, identity)

    from geardyn.harmonic.solution import classify_impact
    from geardyn.integrate._excitation import Excitation
    from geardyn.io.results import (
        frequency_line,
        parameter_line,
        poincare_columns,
        state_columns,
        timeseries_dataset,
        timeseries_figure,
    )
    from geardyn.io.store import command_line

    with out.guard():
        res = integrate(system, W, args.method, transient + periods, transient, nsp, stride,
                        x0, v0)
        ex = Excitation.from_system(system, W)
        tau = np.concatenate(res.tau) if res.tau else np.zeros(0)
        xs = np.concatenate(res.x, axis=1) if res.x else np.zeros((n, 0))
        vs = np.concatenate(res.v, axis=1) if res.v else np.zeros((n, 0))
        q = ex.coord @ xs
        u = q - ex.offset(tau).reshape(q.shape)
        columns = state_columns(problem, tau, xs, vs, q, u)
        pk = np.array(res.poincare_k, dtype=np.int64)
        poincare = poincare_columns(problem, pk, pk * res.period,
                                    np.array(res.poincare_x).T.reshape(n, -1),
                                    np.array(res.poincare_v).T.reshape(n, -1))
        # what finished is written first: a blow-up keeps it (complete files, atomically)
        out.write_csv("poincare.csv", poincare)
        out.write_csv("timeseries.csv", columns)
        out.write_text("config.toml", problem.to_toml())
        provenance = {"command_line": command_line(args.argv), "omega": omega,
                      "omega_base": W, "omega_mesh": problem.omega_mesh(omega),
                      "omega_meaning": problem.omega_meaning(), **settings}
        if res.error is not None:
            kept = max(0, res.periods_done - transient)
            out.write_netcdf("timeseries.nc", timeseries_dataset(
                problem, columns, poincare,
                attrs={**provenance, "status": "failed", "error": str(res.error),
                       "periods_done": res.periods_done}))
            print(f"simulate: integration failed after {res.periods_done} of "
                  f"{transient + periods} base periods; kept {kept} recorded period(s): "
                  f"{len(pk)} Poincare rows, {tau.size} time samples in {out.path}")
            raise res.error
        regimes = []
        for e in range(system.n_elements):
            regime, flank = classify_impact(float(u[e].min()), float(u[e].max()),
                                            system.backlash[e].half_gap)
            regimes.append({"element": e + 1, "regime": regime, "flank": flank,
                            "u_min": float(u[e].min()), "u_max": float(u[e].max())})
        P = np.vstack([poincare[f"x{i + 1}"] for i in range(n)]
                      + [poincare[f"v{i + 1}"] for i in range(n)])
        settle = (float(np.max(np.abs(P[:, -1] - P[:, -2])) / max(np.max(np.abs(P[:, -1])),
                                                                     1e-300))
                  if P.shape[1] >= 2 else None)
        stats = {"wall_time_s": res.wall_time, "work": res.steps,
                 "work_unit": "time steps" if args.method == "newmark"
                 else "right-hand-side evaluations",
                 "last_poincare_distance": settle, **res.stats}
        provenance.update(status="complete", elements=regimes, statistics=stats)
        title = (f"{frequency_line(problem, omega)}; {parameter_line(problem)}\n"
                 f"{args.method}, {nsp} steps/period, periods {transient}..{transient + periods}"
                 f" (T = {res.period:.4g}), "
                 + ("every step recorded" if stride == 1 else f"every {stride}th step recorded"))
        out.write_netcdf("timeseries.nc", timeseries_dataset(
            problem, columns, poincare, attrs={**provenance, "figure": {"title": title}}))
        common.write_figure(out, figures, "timeseries.png", timeseries_figure, problem,
                            columns, poincare, title=title)
        out.complete(steps=res.steps, wall_time_s=res.wall_time)

    mesh = problem.omega_mesh(omega)
    print(f"simulate: omega = {omega:.6g}, W = {W:.6g}"
          + (f", we/w0 = {mesh:.6g}" if mesh is not None else "")
          + f": {args.method}, {nsp} steps per period, {transient} + {periods} periods "
          f"in {res.wall_time:.3g} s")
    for item in regimes:
        print(f"  element {item['element']}: {item['regime']} (flank {item['flank']}) over "
              f"the recorded periods, u in [{item['u_min']:.4g}, {item['u_max']:.4g}]")
    if settle is not None:
        print(f"  last Poincare step |P_k - P_k-1| / |P_k| = {settle:.2e}"
              + (" (1T-periodic to this level)" if settle < 1e-6 else ""))
    print(f"  wrote {out.path}/{{{', '.join(out.outputs)}}}")
    return 0


def replot(directory) -> list:
    """Redraw ``timeseries.png`` from the folder's ``config.toml``, ``timeseries.csv``,
    ``poincare.csv`` and the title saved in ``timeseries.nc``: nothing re-integrated."""
    from pathlib import Path

    import numpy as np

    from geardyn.io.results import timeseries_figure
    from geardyn.io.store import read_csv, write_figure

    d = Path(directory)
    problem = common.saved_problem(d)
    columns = common.float_columns(read_csv(d / "timeseries.csv"))
    raw = read_csv(d / "poincare.csv")
    poincare = common.float_columns(raw, [k for k in raw if k != "period"])
    poincare = {"period": np.array([int(c) for c in raw["period"]], dtype=np.int64), **poincare}
    title = common.saved_attr(d / "timeseries.nc", "figure")["title"]
    fig = timeseries_figure(problem, columns, poincare, title=title)
    return [write_figure(d / "timeseries.png", fig)]
