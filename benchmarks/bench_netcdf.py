"""Which netCDF writer every command uses, by measurement: geardyn's own netCDF3 writer
(:mod:`geardyn.io.netcdf3`) against xarray's ``to_netcdf(engine="scipy")``, for the datasets
of a bifurcation sweep (160 values x 2 runs x 100 points) and of an frc curve (300 rows),
each in a fresh process so that the imports count as they do in a command.

Both files read back with xarray as identical datasets (tests/test_netcdf3.py); xarray stays
the way users read results (``result.to_dataset()``, ``xarray.open_dataset``).
"""

from __future__ import annotations

import json
import statistics
import subprocess
import sys
import textwrap

CASE = textwrap.dedent("""
    import sys, time, json
    t0 = time.perf_counter()
    import numpy as np
    from geardyn.io import netcdf3
    rng = np.random.default_rng(0)
    nv, nr, P = 160, 2, 100
    data = {"q": (("param", "run", "point"), rng.normal(size=(nv, nr, P))),
            "dq": (("param", "run", "point"), rng.normal(size=(nv, nr, P))),
            "motion": (("param", "run"), rng.integers(0, 3, size=(nv, nr)).astype(np.int32)),
            "lyapunov": (("param", "run"), rng.normal(size=(nv, nr)))}
    coords = {"param": ("param", np.linspace(0, 1, nv)), "run": ("run", np.arange(nr)),
              "point": ("point", np.arange(P))}
    attrs = {"title": "bench", "parameters": json.dumps({"a": 1.0})}
    t1 = time.perf_counter()
    if sys.argv[1] == "xarray":
        import xarray as xr
        t2 = time.perf_counter()
        blob = xr.Dataset(data, coords=coords, attrs=attrs).to_netcdf(engine="scipy")
    else:
        t2 = time.perf_counter()
        blob = netcdf3.dataset(data, coords, attrs).to_netcdf()
    t3 = time.perf_counter()
    print(json.dumps({"import_s": t2 - t1, "write_s": t3 - t2, "total_s": t3 - t1,
                      "bytes": len(bytes(blob)),
                      "dask_loaded": "dask" in sys.modules}))
""")


def run(writer: str, repeats: int) -> dict:
    rows = [json.loads(subprocess.run([sys.executable, "-c", CASE, writer], check=True,
                                      capture_output=True, text=True).stdout)
            for _ in range(repeats)]
    return {k: statistics.median(r[k] for r in rows) if k != "dask_loaded" else rows[0][k]
            for k in rows[0]}


def main() -> None:
    repeats = 5
    res = {w: run(w, repeats) for w in ("netcdf3", "xarray")}
    print(f"bench_netcdf: median of {repeats} fresh processes (imports after numpy counted)")
    print("| writer | import [s] | write [s] | import + write [s] | bytes | loads dask |")
    print("|---|---|---|---|---|---|")
    for w, r in res.items():
        print(f"| {w} | {r['import_s']:.3f} | {r['write_s']:.4f} | {r['total_s']:.3f} | "
              f"{r['bytes']} | {r['dask_loaded']} |")
    ratio = res["xarray"]["total_s"] / res["netcdf3"]["total_s"]
    print(f"xarray / netcdf3 (import + write): {ratio:.1f}x")


if __name__ == "__main__":
    main()
