"""The paper's kernels compiled before its stages, on both cores at once.

On a fresh machine the first ``geardyn paper`` compiles about 50 numba kernels. Left to the
stages, the timing stage (which runs first and alone, so that it measures on a quiet
machine) compiled most of them in one process while the other core idled, and the side
worker and the pool compiled the rest again as their stages met them: 61 s of a 142 s first
run (2026-12-24, AMD EPYC, 2 cores). Here the smallest instance of each numerical path the
stages take runs once in each of two worker processes, split so that the two take about
equally long: numba compiles the kernels there and writes them to its on-disk cache, where
every later process finds them. With a warm cache the two parts only load the kernels (about
a second, spent on workers the parallel stages reuse).

Only the kernels' signatures matter here, not the results: every part runs the library's
public studies on the paper's presets, with a few points or periods.
"""

from __future__ import annotations

import time


def _exact() -> None:
    from geardyn.analysis.poincare import RecordSettings
    from geardyn.model.params import preset
    from geardyn.studies.curves import frc
    from geardyn.studies.diagram import bifurcation

    # shooting continuation: exact monodromy, frequency derivative, knots, extremes, moments
    frc("paper", 0.3, 0.301, solver="shooting", max_points=3)
    # the exact integrator's runs with records, Poincare points and the Lyapunov tangent,
    # and the classification of the recorded attractor
    bifurcation(preset("paper"), "omega", [0.3], settings=RecordSettings(transient=8, record=8))


def _harmonic() -> None:
    from geardyn.harmonic.linsolve import PRECONDITION_MIN_HARMONICS
    from geardyn.io.config import problem
    from geardyn.studies.crosscheck import comparison
    from geardyn.studies.curves import frc
    from geardyn.studies.steady import solve

    # harmonic balance with Floquet stability on the compiled kernels, and continuation
    frc("paper", 0.3, 0.301, max_points=3)
    # the preconditioned solves of many harmonics (Table 1 at 300-1000 harmonics)
    solve(problem("paper", harmonics=PRECONDITION_MIN_HARMONICS), 0.3)
    # HB against Newmark from rest (the Newmark kernels of the comparisons and sweeps)
    comparison("paper", 0.3)


#: the two halves of the compilation (exact integrator and shooting; harmonic balance, Floquet
#: and Newmark), each for one worker process
PARTS = {"exact": _exact, "harmonic": _harmonic}


def warm(part: str) -> dict[str, float]:
    """Run ``part`` (one of :data:`PARTS`) on the compiled kernels: its wall seconds and the
    seconds numba spent compiling in it (0 when every kernel loaded from the cache)."""
    from geardyn import jit
    from geardyn.harmonic import kernels

    t = time.perf_counter()
    c0 = jit.compiled_seconds()
    with kernels.using("numba"):
        PARTS[part]()
    return {"seconds": time.perf_counter() - t, "compile_s": jit.compiled_seconds() - c0}


__all__ = ["PARTS", "warm"]
