"""How the harmonic-balance error falls with the harmonic count, against the exact orbit.

The dead zone's force is continuous with a kink, so the periodic orbit ``x(tau)`` is ``C^2``
with jumps in ``x'''`` at the contact changes: its Fourier coefficients fall like ``n^-4`` and
a truncation at ``N`` harmonics leaves an error of order ``N^-3`` in the waveform (the HB
solution is not the truncated series of the exact orbit, but its error has the same order).
This script measures it: the largest difference between the HB waveform and the exact orbit
(shooting, :func:`geardyn.shoot`) over one period, relative to the peak-to-peak, and the
error of the largest Floquet multiplier modulus, for a ladder of harmonic counts, and fits the
algebraic rate ``p`` in ``error ~ N^-p``.

    python scripts/hb_convergence.py [--json]
"""

from __future__ import annotations

import argparse
import json

import numpy as np

import geardyn as g

CASES = {"paper preset, omega 0.3 (double-sided impacts)": ("paper", {}, 0.3),
         "paper preset, omega 0.25 (single-sided)": ("paper", {}, 0.25)}
LADDER = (10, 14, 20, 28, 40, 56, 80, 113, 160)


def _sorted(mu) -> np.ndarray:
    """Multipliers in a fixed order (modulus, then argument) to compare two sets."""
    mu = np.asarray(mu, dtype=complex)
    return mu[np.lexsort((np.angle(mu), -np.round(np.abs(mu), 12)))]


def measure(preset: str, sets: dict, omega: float) -> dict:
    gs = g.preset(preset).replace(**sets).to_system()
    W = gs.base_frequency(omega)
    orbit = g.shoot(gs.system, W, options=g.ShootingOptions(tol=1e-13))
    tau = np.linspace(0.0, orbit.period, 4001)
    x_ref = orbit.displacement(tau)
    mu_ref = _sorted(orbit.multipliers)
    ptp = np.ptp(x_ref, axis=1)
    rows = []
    prev = None
    for N in LADDER:
        sol = g.solve_periodic(gs.system, W, N, initial=prev if prev is not None else orbit)
        err = float(np.max(np.max(np.abs(sol.displacement(tau) - x_ref), axis=1) / ptp))
        mu = _sorted(g.floquet(sol).multipliers)
        rows.append({"N": N, "waveform_error": err,
                     "multiplier_error": float(np.max(np.abs(mu - mu_ref)))})
        prev = sol
    Ns = np.array([r["N"] for r in rows], dtype=float)
    fits = {}
    for key in ("waveform_error", "multiplier_error"):
        e = np.array([r[key] for r in rows])
        keep = e > 1e-13
        slope = np.polyfit(np.log(Ns[keep]), np.log(e[keep]), 1)[0] if keep.sum() > 2 else np.nan
        fits[key] = float(-slope)
    return {"rows": rows, "rate": fits, "events_per_period": orbit.meta["events_per_period"]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    out = {name: measure(*case) for name, case in CASES.items()}
    if args.json:
        print(json.dumps(out, indent=1))
        return
    for name, res in out.items():
        print(f"### {name} ({res['events_per_period']:.0f} contact changes per period)\n")
        print("| N | waveform error (of peak-to-peak) | Floquet multipliers, max abs error |")
        print("|---|---|---|")
        for r in res["rows"]:
            print(f"| {r['N']} | {r['waveform_error']:.2e} | {r['multiplier_error']:.2e} |")
        rate = res["rate"]
        print(f"\nfitted rates: waveform N^-{rate['waveform_error']:.2f}, "
              f"multiplier N^-{rate['multiplier_error']:.2f}\n")


if __name__ == "__main__":
    main()
