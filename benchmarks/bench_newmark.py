"""Newmark throughput on the seed gear pair, against the cost of the arithmetic it does.

Usage: ``python benchmarks/bench_newmark.py [--periods P] [--repeats R] [--quick] [--json]``

Cases: ``GearPair()`` (torque fluctuation on: base = rotation, mesh at harmonic 20, 800 steps
per fastest period, 19 956 steps per base period at ``omega = 0.3``) and ``GearPair(f0=0)``
(base = mesh frequency), each with the ``auto`` (scalar 2-DOF) and the ``generic`` kernel. Each
is run once to compile (the kernels are cached on disk), then ``repeats`` times with only the
Poincare samples stored; the median wall time of the compiled call gives steps/s and ns/step.
BLAS is pinned to one thread (the kernels use none, the set-up does). The kernels run as the
library runs them (compiled ahead of time by the install where present, :mod:`geardyn.aot`);
the scalar kernel also runs JIT-compiled in this process, side by side (``(JIT)`` rows).

Arithmetic of one step of the scalar 2-DOF kernel, counted from its source
(``kernel_2dof`` in ``geardyn.integrate._kernels``): the forcing and offset read from the
excitation table (no flops: the phase rotation runs once per period of the table, in
``prepare``); the right side (24); the element deflection (4); per contact-state trial about
18 (two 2x2 products 6, the gap term 6, the new deflection 4, the test 2); the Newmark update
(14). ``60 + 18 (trials - 1)`` flops: 60 for the seed pair (1.005 trials per step). Kernels
before the table also rotated the phases in the step: ``18 nh`` more (``nh = 2`` with torque
fluctuation: harmonics 1 and 20).

Machine references, measured in the same run (numba, ``fastmath={"contract"}`` like the
kernel):

* ``FMA latency``: a loop of dependent fused multiply-adds ``x = x a + b`` (ns per FMA): the
  floor of any strictly sequential recurrence;
* ``linear recurrence``: the same step with the contact logic removed (:func:`linear_steps`,
  the element in contact all the time, every quantity in a register, no branch, no store):
  94 flops with the same dependency chain ``x, v, a -> r -> dx -> x``, so its ns/step is what
  the arithmetic of a step costs on this core. The kernel's ``fraction of reference`` is
  that time over the kernel's (1 = no overhead beyond the arithmetic). The reference keeps
  the phase rotation in its step (36 of its 94 flops), as the kernels did before the
  excitation table, so the fraction stays comparable with earlier results and can exceed 1.

Each repeat of a kernel is followed by the reference over the same number of steps, and the
fraction is the median of the per-repeat ratios, so a change of the machine's load hits both
alike; wall and CPU (``time.thread_time``) times are both reported (they differ when other
processes take the core). Prints a Markdown table and the references; ``--json`` adds
``{"bench": "newmark", ...}``.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import statistics
import sys
import time

import numpy as np
from numba import njit

from geardyn import GearPair
from geardyn.integrate import NewmarkOptions, static_equilibrium
from geardyn.integrate._kernel_parts import entries2 as _entries2
from geardyn.integrate._kernel_parts import newmark_coefficients as _newmark_coefficients
from geardyn.integrate.newmark import prepare, run_newmark
from geardyn.integrate.response import RecordPlan

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from _common import emit_json, header, load_average, pinned_blas  # noqa: E402

_FMA = {"contract"}


@njit(fastmath=_FMA)
def fma_chain(n: int, a: float, b: float) -> float:
    """``n`` dependent FMAs."""
    x = 1.0
    for _ in range(n):
        x = x * a + b
    return x


@njit(fastmath=_FMA)
def linear_steps(n, dt, P2, M, K, Ainv, g, load, rot_c, rot_s, F0, Fc, Fs, E0, Ec, Es, b,
                 x1, x2, v1, v2, acc1, acc2):
    """``n`` Newmark steps of the 2-DOF pair with its element always in contact (state +1):
    the kernel's arithmetic for 2 harmonics without contact logic, stores or branches."""
    a1, a4, a5 = _newmark_coefficients(dt)
    p11, p12, p21, p22 = _entries2(P2)
    m11, m12, m21, m22 = _entries2(M)
    k11, k12, k21, k22 = _entries2(K)
    i11, i12, i21, i22 = _entries2(Ainv)
    g1, g2 = g[0], g[1]
    w1, w2 = load[0], load[1]
    c1, s1, c2, s2 = rot_c[0], rot_s[0], rot_c[1], rot_s[1]
    zr1, zi1, zr2, zi2 = 1.0, 0.0, 1.0, 0.0
    u_sum = 0.0
    for _ in range(n):
        t = zr1 * c1 - zi1 * s1
        zi1 = zr1 * s1 + zi1 * c1
        zr1 = t
        t = zr2 * c2 - zi2 * s2
        zi2 = zr2 * s2 + zi2 * c2
        zr2 = t
        F1 = F0[0] + (Fc[0, 0] * zr1 + Fs[0, 0] * zi1) + (Fc[0, 1] * zr2 + Fs[0, 1] * zi2)
        F2 = F0[1] + (Fc[1, 0] * zr1 + Fs[1, 0] * zi1) + (Fc[1, 1] * zr2 + Fs[1, 1] * zi2)
        E = E0[0] + (Ec[0, 0] * zr1 + Es[0, 0] * zi1) + (Ec[0, 1] * zr2 + Es[0, 1] * zi2)
        r1 = (F1 + (p11 * v1 + p12 * v2)) + ((m11 * acc1 + m12 * acc2) - (k11 * x1 + k12 * x2))
        r2 = (F2 + (p21 * v1 + p22 * v2)) + ((m21 * acc1 + m22 * acc2) - (k21 * x1 + k22 * x2))
        un = w1 * x1 + w2 * x2 - E
        c = un - b
        d1 = (i11 * r1 + i12 * r2) - c * g1
        d2 = (i21 * r1 + i22 * r2) - c * g2
        u_sum += un + (w1 * d1 + w2 * d2)
        nv1 = a1 * d1 - v1
        nv2 = a1 * d2 - v2
        acc1 = a4 * d1 - (a5 * v1 + acc1)
        acc2 = a4 * d2 - (a5 * v2 + acc2)
        v1, v2 = nv1, nv2
        x1 += d1
        x2 += d2
    return x1 + x2 + v1 + v2 + u_sum


def median(fn, repeats: int) -> float:
    fn()
    ts = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return statistics.median(ts)


class Reference:
    """The machine references of the module docstring, on the seed pair's coefficients."""

    def __init__(self) -> None:
        gs = GearPair().to_system()
        W = gs.base_frequency(0.3)
        pr = prepare(gs.system, W, NewmarkOptions())
        ex = pr.ex
        k = 2  # state +1
        g = ex.k0[0] * (pr.Ainv[k] @ ex.load[0])
        x0 = static_equilibrium(gs.system, W)
        self.args = (pr.dt, pr.P2, pr.M, pr.K, pr.Ainv[k], g, ex.coord[0], pr.rot_c, pr.rot_s,
                     ex.F0, ex.Fc, ex.Fs, ex.E0, ex.Ec, ex.Es, float(ex.gap[0]),
                     x0[0], x0[1], 0.0, 0.0, 0.0, 0.0)
        self.linear(10)  # compile
        fma_chain(10, 0.999999, 1e-7)

    def linear(self, n: int) -> tuple[float, float]:
        """(wall, CPU) seconds of ``n`` reference steps."""
        t, c = time.perf_counter(), time.thread_time()
        linear_steps(n, *self.args)
        return time.perf_counter() - t, time.thread_time() - c

    def fma(self, n: int) -> tuple[float, float]:
        t, c = time.perf_counter(), time.thread_time()
        fma_chain(n, 0.999999, 1e-7)
        return time.perf_counter() - t, time.thread_time() - c


@contextlib.contextmanager
def _build(build: str):
    """Run the Newmark kernels as ``build``: ``aot`` (the extension the install compiled,
    where present: what the library runs) or ``jit`` (the JIT module, as numba compiles it
    in the process)."""
    import importlib

    from geardyn.integrate import newmark

    saved = newmark._NK
    if build == "jit":
        newmark._NK = importlib.import_module("geardyn.integrate._kernels")
    try:
        yield
    finally:
        newmark._NK = saved


def bench(label: str, system, omega: float, periods: int, repeats: int, kernel: str,
          ref: Reference, build: str = "aot") -> dict:
    """Median over ``repeats`` of the kernel's time, each repeat followed by the reference
    over the same number of steps (so a load change hits both alike)."""
    with _build(build):
        return _bench(label, system, omega, periods, repeats, kernel, ref, build)


def _bench(label, system, omega, periods, repeats, kernel, ref, build) -> dict:
    opts = NewmarkOptions(kernel=kernel)
    pr = prepare(system, omega, opts)
    x0 = static_equilibrium(system)
    v0 = np.zeros(system.n_dof)
    plan = RecordPlan(0, 1, 0)
    t = time.perf_counter()
    run_newmark(system, omega, 1, x0, v0, plan, opts, pr)  # compile (or load from cache)
    first = time.perf_counter() - t
    walls, cpus, fracs = [], [], []
    for _ in range(repeats):
        c = time.thread_time()
        raw = run_newmark(system, omega, periods, x0, v0, plan, opts, pr)
        cpu = time.thread_time() - c
        walls.append(raw.wall_time)
        cpus.append(cpu)
        ref_wall, _ = ref.linear(raw.steps)
        fracs.append(ref_wall / raw.wall_time)
    med = statistics.median(walls)
    steps = raw.steps
    rate = steps / med
    trials = raw.stats["state_iterations"] / steps
    nh = int(pr.ex.harmonics.size)
    flops = 60 + 18 * (trials - 1.0)
    from geardyn import aot

    compiled = "ahead of time" if build == "aot" and aot.available("newmark") else "JIT"
    return {"label": label, "kernel": f"{pr.kernel} ({compiled})", "build": compiled,
            "steps_per_period": pr.nsp, "harmonics": nh,
            "steps": int(steps), "median_s": med, "steps_per_s": rate, "ns_per_step": 1e9 / rate,
            "cpu_ns_per_step": statistics.median(cpus) / steps * 1e9,
            "trials_per_step": trials, "flops_per_step": flops,
            "gflops": flops * rate / 1e9, "first_call_s": first,
            "fraction_of_reference": statistics.median(fracs)}


def run(quick: bool = False, periods: int | None = None, repeats: int | None = None) -> dict:
    periods = periods or (100 if quick else 400)
    repeats = repeats or (3 if quick else 7)
    out: dict = {"bench": "newmark", "quick": quick, "repeats": repeats,
                 "load_before": load_average()}
    with pinned_blas():
        ref = Reference()
        rot = GearPair().to_system()
        mesh = GearPair(f0=0.0).to_system()
        cases = [
            ("GearPair() omega=0.3 (mesh h=20)", rot.system, rot.base_frequency(0.3),
             periods // 10 or 1),
            ("GearPair(f0=0) omega=0.35 (W=7)", mesh.system, mesh.base_frequency(0.35),
             periods * 5),
        ]
        rows = [bench(label, s, W, p, repeats, kernel, ref) for label, s, W, p in cases
                for kernel in ("auto", "generic")]
        # the scalar kernels JIT-compiled in this process, side by side with the extension's
        rows += [bench(label, s, W, p, repeats, "auto", ref, "jit") for label, s, W, p in cases]
        n_lin = rows[0]["steps"]
        lin = [ref.linear(n_lin) for _ in range(repeats)]
        n_fma = 50_000_000
        fma = [ref.fma(n_fma) for _ in range(repeats)]
    reference = {
        "fma_latency_ns": statistics.median(w for w, _ in fma) / n_fma * 1e9,
        "fma_latency_cpu_ns": statistics.median(c for _, c in fma) / n_fma * 1e9,
        "linear_ns_per_step": statistics.median(w for w, _ in lin) / n_lin * 1e9,
        "linear_cpu_ns_per_step": statistics.median(c for _, c in lin) / n_lin * 1e9,
        "linear_flops_per_step": 94, "linear_steps": n_lin}
    for r in rows:
        r["fma_latencies_per_step"] = r["ns_per_step"] / reference["fma_latency_ns"]
    out.update(rows=rows, reference=reference, load_after=load_average())
    return out


def report(res: dict) -> None:
    ref = res["reference"]
    print(f"median of {res['repeats']} repeats; load average {res['load_before']:.2f} before, "
          f"{res['load_after']:.2f} after\n")
    print("| case | kernel | N/period | harmonics | steps | M steps/s | ns/step | CPU ns/step "
          "| trials/step | flops/step | GFLOP/s | FMA latencies/step | fraction of reference |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in res["rows"]:
        print(f"| {r['label']} | {r['kernel']} | {r['steps_per_period']} | {r['harmonics']} | "
              f"{r['steps']} | {r['steps_per_s'] / 1e6:.1f} | {r['ns_per_step']:.2f} | "
              f"{r['cpu_ns_per_step']:.2f} | "
              f"{r['trials_per_step']:.3f} | {r['flops_per_step']:.0f} | {r['gflops']:.2f} | "
              f"{r['fma_latencies_per_step']:.1f} | {r['fraction_of_reference']:.2f} |")
    print(f"\nreferences (wall; CPU time {ref['fma_latency_cpu_ns']:.3f} ns and "
          f"{ref['linear_cpu_ns_per_step']:.2f} ns/step): dependent FMA latency "
          f"{ref['fma_latency_ns']:.3f} ns; linear "
          f"recurrence (the scalar step without contact logic, {ref['linear_flops_per_step']} "
          f"flops) {ref['linear_ns_per_step']:.2f} ns/step = "
          f"{ref['linear_ns_per_step'] / ref['fma_latency_ns']:.1f} FMA latencies, "
          f"{ref['linear_flops_per_step'] / ref['linear_ns_per_step']:.2f} GFLOP/s")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--periods", type=int, default=None)
    ap.add_argument("--repeats", type=int, default=None)
    ap.add_argument("--quick", action="store_true", help="fewer periods and repeats")
    ap.add_argument("--json", action="store_true", help="also print one JSON line")
    args = ap.parse_args()
    print(header("bench_newmark"))
    res = run(args.quick, args.periods, args.repeats)
    report(res)
    if args.json:
        emit_json(res)


if __name__ == "__main__":
    main()
