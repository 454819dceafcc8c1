"""Constants shared by the compiled integration kernels and the Python that calls them.

Kept apart from the kernel modules (which import numba) so that a caller running the
ahead-of-time compiled kernels (:mod:`geardyn.aot`) reads them without loading numba; the
kernels compile them in as constants.
"""

#: kernel outcomes (the Newmark kernels return the first two)
STATUS_OK, STATUS_BLOWUP, STATUS_CHATTER, STATUS_EVENT_CAPACITY = 0, 1, 2, 3

# ---- the exact integrator (:mod:`geardyn.integrate._exact_kernels`) -------------------------
#: highest Taylor degree (a step has |L~ h|_F <= 1, which needs 19; the cap only guards)
PMAX = 40
#: deepest Bernstein subdivision (an interval of 2^-50 of a step is below round-off in time)
MAX_DEPTH = 52
EPS = 2.220446049250313e-16
#: Taylor remainder target relative to |y~| (below the rounding of one matrix-vector product)
TAYLOR_TOL = 1e-17

#: the exact integrator's counters
C_STEPS, C_FLAGGED, C_EVENTS, C_SEGMENTS, C_ZERO, C_BUILDS, C_TAYLOR, C_SPLITS = range(8)
N_COUNTERS = 8
