"""The comparison problem of ``bench_toolbox.py`` in pyHarm (Safran's open-source harmonic
balance code, ``pip install pyHarm-os``). Run by the Python of a separate environment that
has pyHarm; prints one JSON object.

Usage: ``python _pyharm_case.py '{"nh": 15, "nti": 1024, ...}'`` (the problem and the
continuation settings as JSON, from ``bench_toolbox.py``).
"""

from __future__ import annotations

import json
import sys
import time

import numpy as np


def build(case: dict) -> dict:
    """pyHarm's input dictionary for the 2-DOF problem of ``case``."""
    M = np.array(case["mass"], dtype=float)
    return {
        "analysis": {
            "frf": {
                "study": "frf",
                "puls_inf": case["w_from"], "puls_sup": case["w_to"],
                "ds0": case["ds0"], "ds_min": 1e-8, "ds_max": case["ds_max"],
                "sign_ds": 1, "verbose": False,
                "stepsizer": "acceptance", "predictor": "tangent",
                "corrector": "arc_length", "stopper": "bounds",
            },
        },
        "system": {"type": "Base", "nh": case["nh"], "nti": case["nti"],
                   "adim": {"status": False, "lc": 1.0, "wc": 1.0}},
        "substructures": {
            "pair": {"matrix": {"M": M, "C": np.array(case["damping"], dtype=float),
                                "K": np.array(case["stiffness"], dtype=float),
                                "G": 0.0 * M},
                     "ndofs": 1},
        },
        "connectors": {
            "loading": {"type": "CosinusForcing", "connect": {"pair": [0]}, "dirs": [0],
                        "amp": case["force"]},
            "backlash": {"type": "PenaltyBilateralGap",
                         "connect": [("pair", [0]), ("pair", [1])], "dirs": [0],
                         "g": case["half_gap"], "k": case["gap_stiffness"]},
        },
        "export": {"status": False},
    }


def run(case: dict) -> dict:
    from pyHarm.DynamicOperator import compute_DFT
    from pyHarm.Maestro import Maestro

    t0 = time.perf_counter()
    maestro = Maestro(build(case))
    t1 = time.perf_counter()
    maestro.operate()
    t2 = time.perf_counter()
    sols = [s for s in maestro.nls["frf"].SolList if s.flag_accepted]
    i1 = maestro.getIndex("pair", 0, 0)
    i2 = maestro.getIndex("pair", 1, 0)
    dft = compute_DFT(maestro.system.nti, maestro.system.nh)["ft"]
    omega, amp = [], []
    for s in sols:
        u = (s.x[i1] - s.x[i2]) @ dft  # relative displacement on pyHarm's time grid
        omega.append(float(s.x[-1]))
        amp.append(float(0.5 * (u.max() - u.min())))
    return {"build_s": t1 - t0, "operate_s": t2 - t1, "points": len(sols),
            "steps": len(maestro.nls["frf"].SolList), "omega": omega, "amplitude": amp}


def main() -> None:
    case = json.loads(sys.argv[1])
    import pyHarm

    first = run(case)  # includes numba compilation of pyHarm's kernels (cached after)
    warm = [run(case) for _ in range(case.get("repeats", 3))]
    best = min(warm, key=lambda r: r["operate_s"])
    best["first_operate_s"] = first["operate_s"]
    best["warm_operate_s"] = sorted(r["operate_s"] for r in warm)
    best["version"] = getattr(pyHarm, "__version__", "?")
    print(json.dumps(best))


if __name__ == "__main__":
    main()
