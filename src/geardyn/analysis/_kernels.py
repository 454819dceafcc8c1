"""Compiled kernel of the attractor classification (:mod:`geardyn.analysis.classify`):
the return distances of a Poincare sequence (numba, cached on disk; compiled ahead of time by
the install, :mod:`geardyn.aot`)."""

from __future__ import annotations

import numpy as np
from numba import njit

from geardyn import jit

jit.watch()  # a first run on a machine compiles; the CLI says so on a terminal


@njit(cache=True)
def return_distances(z: np.ndarray, max_period: int) -> np.ndarray:
    # one pass per shift (a NumPy slice per shift costs more than its arithmetic here: a
    # chart classifies tens of thousands of records)
    P, c = z.shape
    start = P // 2
    out = np.full(max_period, np.inf)
    for n in range(1, max_period + 1):
        if start + n >= P:
            break
        d = 0.0
        nan = False
        for k in range(start, P - n):
            for j in range(c):
                v = abs(z[k + n, j] - z[k, j])
                if v > d:
                    d = v
                elif not v == v:
                    nan = True
        out[n - 1] = np.nan if nan else d
    return out
