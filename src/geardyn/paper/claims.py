"""The seed's claims, the evidence our runs give for each, and a verdict decided by a stated
rule (never by hand): ``reproduced``, ``reproduced qualitatively`` or ``not reproduced``.

Every function here reads only the files a stage wrote (``frc.csv``/``points.json``,
``motion.csv``, ``compare.json``, ``timing.json``), so the table can be rebuilt from a
finished output folder (``geardyn plot DIR``).
"""

from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

REPRODUCED = "reproduced"
QUALITATIVE = "reproduced qualitatively"
NOT = "not reproduced"
MISSING = "not evaluated"


@dataclass(frozen=True)
class Claim:
    """One row of the report's table."""

    figure: str
    seed: str
    found: str
    verdict: str
    rule: str


# ---- reading the stage outputs ---------------------------------------------------------------


def _rows(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


@dataclass(frozen=True)
class Curve:
    """One amplitude-frequency curve (period-1 branch) of an ``frc`` run."""

    label: str
    omega: list[float]
    amplitude: list[float]
    stable: list[bool]
    impact: list[str]
    folds: list[float]
    jumps: dict[str, float]
    jump_amplitudes: dict[str, float]

    @property
    def peak(self) -> float:
        return max(self.amplitude) if self.amplitude else math.nan

    @property
    def omega_at_peak(self) -> float:
        return self.omega[self.amplitude.index(self.peak)] if self.amplitude else math.nan

    @property
    def regimes(self) -> list[str]:
        return _regimes(self.impact)

    @property
    def hysteresis(self) -> float:
        """Total width of the frequency ranges with coexisting stable solutions (where up-
        and down-sweeps differ); 0 without jumps."""
        return _union_length(self.coexistence())

    @property
    def has_jumps(self) -> bool:
        return len(self.folds) >= 2

    def describe(self, name: str) -> str:
        hyst = f"coexistence over {self.hysteresis:.4f}" if self.hysteresis else "no jumps"
        return (f"{name} = {self.label}: peak {self.peak:.3g} at omega "
                f"{self.omega_at_peak:.4f}, {len(self.folds)} folds, {hyst}, impacts "
                f"{'/'.join(self.regimes) or 'none'}")

    def coexistence(self) -> list[tuple[float, float]]:
        """Frequency intervals covered by two or more stable stretches of the branch."""
        segments: list[tuple[float, float]] = []
        start = None
        for i, s in enumerate(self.stable + [False]):
            if s and start is None:
                start = i
            elif not s and start is not None:
                seg = self.omega[start:i]
                if len(seg) > 1:
                    segments.append((min(seg), max(seg)))
                start = None
        out = []
        for i in range(len(segments)):
            for j in range(i + 1, len(segments)):
                lo = max(segments[i][0], segments[j][0])
                hi = min(segments[i][1], segments[j][1])
                if hi > lo:
                    out.append((lo, hi))
        return out

    @property
    def hardening(self) -> bool | None:
        """The branch bends to higher frequency: an up-sweep leaves the *upper* branch (the
        amplitude drops at the up-sweep jump, rises at the down-sweep one). ``None`` without
        both jumps; ``False`` for softening."""
        a = self.jump_amplitudes
        if "up_sweep_jump" not in a or "down_sweep_jump" not in a:
            return None
        return bool(a["up_sweep_jump"] > a["down_sweep_jump"])


def _regimes(impacts: list[str]) -> list[str]:
    """The impact regimes present, from no contact to double-sided."""
    order = ("no_contact", "no_impact", "single_sided", "double_sided")
    return [r for r in order if r in set(impacts)]


def _union_length(intervals: list[tuple[float, float]]) -> float:
    total, end = 0.0, -math.inf
    for lo, hi in sorted(intervals):
        lo = max(lo, end)
        if hi > lo:
            total += hi - lo
            end = hi
    return total


@dataclass(frozen=True)
class SweepCurve:
    """An up- and a down-sweep of time integration over the same frequencies."""

    label: str
    omega: list[float]
    up: list[float]
    down: list[float]
    impact: list[str]
    tolerance: float = 0.05  # |up - down| above this fraction of the peak: two attractors

    @property
    def peak(self) -> float:
        return max(self.up + self.down)

    @property
    def omega_at_peak(self) -> float:
        both = self.up + self.down
        return (self.omega + self.omega)[both.index(self.peak)]

    @property
    def regimes(self) -> list[str]:
        return _regimes(self.impact)

    def _split(self) -> list[int]:
        return [i for i, (a, b) in enumerate(zip(self.up, self.down, strict=True))
                if abs(a - b) > self.tolerance * self.peak]

    @property
    def hysteresis(self) -> float:
        """Frequency width where the sweeps land on different attractors (grid cells)."""
        step = (self.omega[-1] - self.omega[0]) / max(len(self.omega) - 1, 1)
        return len(self._split()) * step

    @property
    def has_jumps(self) -> bool:
        return bool(self._split())

    @property
    def hardening(self) -> bool | None:
        """Hardening when, where the sweeps differ, the up-sweep holds the larger amplitude
        (it rides the upper branch to higher frequency)."""
        idx = self._split()
        if not idx:
            return None
        return bool(sum(self.up[i] - self.down[i] for i in idx) > 0)

    def describe(self, name: str) -> str:
        hyst = (f"up and down sweeps differ over {self.hysteresis:.4f}" if self.hysteresis
                else "no jumps")
        return (f"{name} = {self.label}: peak {self.peak:.3g} at omega "
                f"{self.omega_at_peak:.4f}, {hyst}, impacts "
                f"{'/'.join(self.regimes) or 'none'}")


def sweep_curves(directory: Path) -> list[SweepCurve]:
    """The f0 sweeps of the paper's Fig. 7(b) stage (``sweep.csv``)."""
    rows = _rows(directory / "sweep.csv")
    out = []
    for f0 in dict.fromkeys(r["f0"] for r in rows):
        up = sorted(((float(r["omega"]), r) for r in rows
                     if r["f0"] == f0 and r["direction"] == "up"), key=lambda t: t[0])
        down = sorted(((float(r["omega"]), r) for r in rows
                       if r["f0"] == f0 and r["direction"] == "down"), key=lambda t: t[0])
        out.append(SweepCurve(label=f0, omega=[w for w, _ in up],
                              up=[float(r["amplitude"]) for _, r in up],
                              down=[float(r["amplitude"]) for _, r in down],
                              impact=[r["impact"] for _, r in up + down]))
    return out


def frc_curves(directory: Path, group: str | None) -> list[Curve]:
    """The period-1 curves of an ``frc`` output folder, one per value of ``group``."""
    rows = [r for r in _rows(directory / "frc.csv") if r.get("period", "1") in ("1", "")]
    points = json.loads((directory / "points.json").read_text())
    keys: dict[str, list[dict[str, str]]] = {}
    for r in rows:
        keys.setdefault(r.get(group, "") if group else "", []).append(r)
    curves = []
    for label, rs in keys.items():
        def mine(d: dict[str, Any], label: str = label) -> bool:
            return not group or str(d.get(group)) == label or _same(d.get(group), label)

        folds = [float(s["omega"]) for s in points["special_points"]
                 if s["kind"] == "fold" and mine(s) and s.get("period", 1) == 1]
        mine_jumps = [j for j in points["jumps"] if mine(j) and j.get("period", 1) == 1]
        jumps = {j["kind"]: float(j["at"]) for j in mine_jumps}
        jump_amp = {j["kind"]: float(j["amplitude"]) for j in mine_jumps}
        curves.append(Curve(label=label, omega=[float(r["omega"]) for r in rs],
                            amplitude=[float(r["amplitude"]) for r in rs],
                            stable=[r["stable"] in ("1", "True", "true") for r in rs],
                            impact=[r["impact"] for r in rs], folds=sorted(folds),
                            jumps=jumps, jump_amplitudes=jump_amp))
    return curves


def _same(a: Any, b: str) -> bool:
    try:
        return a is not None and math.isclose(float(a), float(b))
    except (TypeError, ValueError):
        return False


def motion_table(directory: Path) -> tuple[list[float], list[list[str]]]:
    """Per parameter value: the motions of its runs (``period-n``, ``quasi-periodic``,
    ``chaotic``) from ``motion.csv``."""
    by: dict[float, list[str]] = {}
    for r in _rows(directory / "motion.csv"):
        m = r["motion"]
        label = f"period-{r['period']}" if m == "periodic" else m
        by.setdefault(float(r["param"]), []).append(label)
    values = sorted(by)
    return values, [by[v] for v in values]


def regime_fractions(values: list[float], motions: list[list[str]], lo: float, hi: float
                     ) -> dict[str, float]:
    """Fractions of the (value, run) points in ``lo < value < hi`` per class: ``period-1``,
    ``period-n`` (n > 1), ``quasi-periodic``, ``chaotic``, and ``non-periodic`` (the last
    two together)."""
    pts = [m for v, ms in zip(values, motions, strict=True) if lo < v < hi for m in ms]
    n = len(pts)
    if n == 0:
        return {}
    f = {k: sum(1 for m in pts if m == k) / n for k in ("period-1", "quasi-periodic",
                                                          "chaotic")}
    f["period-n"] = sum(1 for m in pts if m.startswith("period-") and m != "period-1") / n
    f["non-periodic"] = f["quasi-periodic"] + f["chaotic"]
    f["points"] = n
    return f


# ---- verdict rules -------------------------------------------------------------------------

DOMINANT = 0.5  # a regime "holds" on a range when at least half of its points show it

REGIME_RULE = (f"exact regime on >= {DOMINANT:.0%} of the points in the quoted range: "
               f"reproduced; else the same periodic/non-periodic class on >= {DOMINANT:.0%}: "
               "qualitatively; else not")


def regime_claim(figure: str, name: str, seed: str, pieces: list[tuple[float, float, str]],
                 values: list[float], motions: list[list[str]]) -> Claim:
    """A quoted sequence of regimes over ranges of ``name``, e.g. chaotic below 0.96."""
    found, grades = [], []
    for lo, hi, regime in pieces:
        f = regime_fractions(values, motions, lo, hi)
        rng = _range_text(name, lo, hi)
        if not f:
            found.append(f"{rng}: no points")
            grades.append(0)
            continue
        klass = "non-periodic" if regime in ("quasi-periodic", "chaotic", "non-periodic") \
            else "periodic"
        exact = f.get(regime, 0.0) if regime != "periodic" else 1 - f["non-periodic"]
        same_class = f["non-periodic"] if klass == "non-periodic" else 1 - f["non-periodic"]
        grades.append(2 if exact >= DOMINANT else 1 if same_class >= DOMINANT else 0)
        found.append(f"{rng}: " + ", ".join(
            f"{k} {100 * f[k]:.0f}%" for k in ("period-1", "period-n", "quasi-periodic",
                                                "chaotic") if f[k] > 0))
    verdict = REPRODUCED if min(grades) == 2 else QUALITATIVE if min(grades) >= 1 else NOT
    return Claim(figure, seed, "; ".join(found), verdict, REGIME_RULE)


def _range_text(name: str, lo: float, hi: float) -> str:
    if math.isinf(hi):
        return f"{name} > {lo:g}"
    if lo <= 0:
        return f"{name} < {hi:g}"
    return f"{lo:g} < {name} < {hi:g}"


def _monotone(xs: list[float], increasing: bool) -> bool:
    pairs = list(zip(xs, xs[1:], strict=False))
    return all((b > a) if increasing else (b < a) for a, b in pairs)


def family_claims(figure: str, name: str, curves: list[Curve] | list[SweepCurve]
                  ) -> list[Claim]:
    """Claims on the trend of a family (Figs. 5b, 6b, 7b), in increasing ``name``."""
    curves = sorted(curves, key=lambda c: float(c.label))
    if len(curves) < 2:
        return [Claim(figure, f"effect of {name}", "fewer than two curves", MISSING, "")]
    peaks = [c.peak for c in curves]
    widths = [c.hysteresis for c in curves]
    detail = "; ".join(c.describe(name) for c in curves)
    low, high = curves[0], curves[-1]
    seed = {
        "c0": ("small c0: larger amplitude, two jumps with single- and double-sided impact, "
               "hardening; increasing c0 lowers the amplitude and removes the jumps and the "
               "multiple solutions"),
        "e0": ("larger e0: hardening, multiple stable solutions and jumps with the transition "
               "from single- to double-sided impact; decreasing e0 removes jumps, impacts and "
               "coexistence and lowers the amplitude"),
        "f0": ("small f0: transitions no impact / single-sided / double-sided, strongly "
               "hardening, smaller amplitude; increasing f0 removes the impacts and the "
               "jumps (nearly linear) and raises the amplitude"),
    }[name]
    # the seed's direction: amplitude falls with c0, rises with e0 and f0
    amp_up = name in ("e0", "f0")
    jumps_up = name == "e0"  # nonlinearity (jump range) grows with e0, shrinks with c0, f0
    amp_ok = _monotone(peaks, amp_up)
    nonlin = high if jumps_up else low  # the curve the seed calls strongly nonlinear
    lin = low if jumps_up else high
    jump_ok = (nonlin.hysteresis > lin.hysteresis and nonlin.has_jumps
               and widths == sorted(widths, reverse=not jumps_up))
    impact_ok = "double_sided" in nonlin.regimes and (
        len(lin.regimes) < len(nonlin.regimes) or "double_sided" not in lin.regimes)
    hard_ok = nonlin.hardening is True
    checks = {"amplitude trend": amp_ok, "jump range trend": jump_ok,
              "impact regimes": impact_ok, "hardening": hard_ok}
    n_ok = sum(checks.values())
    verdict = REPRODUCED if n_ok == 4 else QUALITATIVE if amp_ok and n_ok >= 2 else NOT
    found = (detail + ". Checks: " + ", ".join(f"{k} {'yes' if v else 'no'}"
                                               for k, v in checks.items()))
    rule = ("four checks on the curves in increasing " + name + ": peak amplitude "
            + ("rises" if amp_up else "falls") + " monotonically; the range of coexisting "
            "solutions " + ("grows" if jumps_up else "shrinks") + " monotonically and is "
            "non-empty on the most nonlinear curve; that curve has double-sided impacts the "
            "other end lacks; it bends to higher frequency (hardening). All four: "
            "reproduced; the amplitude trend and at least one more: qualitatively")
    return [Claim(figure, seed, found, verdict, rule)]


def backlash_claims(figure: str, directory: Path, label: str) -> list[Claim]:
    """Fig. 4: hardening, jumps and coexisting stable solutions with backlash; the b = 0 curve
    nearly linear."""
    curves = {c.label: c for c in frc_curves(directory, "curve")}
    nl, lin = curves.get("nonlinear"), curves.get("linear")
    if nl is None or lin is None:
        return [Claim(figure, "backlash effect", "curves missing", MISSING, "")]
    coex = nl.coexistence()
    coex_text = ", ".join(f"[{a:.4f}, {b:.4f}]" for a, b in coex) or "none"
    found = (f"{label}: with backlash {len(nl.folds)} folds, "
             f"coexisting stable solutions for omega in {coex_text}, peak {nl.peak:.3g} at "
             f"omega {nl.omega_at_peak:.4f}; b = 0: {len(lin.folds)} folds, peak "
             f"{lin.peak:.3g} at omega {lin.omega_at_peak:.4f}; impacts "
             f"{'/'.join(nl.regimes)}")
    hard = nl.hardening is True
    ok = bool(coex) and len(nl.folds) >= 2 and hard and not lin.folds
    verdict = REPRODUCED if ok else QUALITATIVE if (len(nl.folds) >= 2 or hard) else NOT
    rule = ("reproduced when the backlash curve has two folds, coexisting stable stretches, "
            "bends to higher frequency (the amplitude drops at the up-sweep jump) and the "
            "b = 0 curve has no fold; qualitatively with the folds or the bending alone")
    return [Claim(figure, "backlash makes the response strongly nonlinear: hardening, jumps "
                  "and multiple coexisting stable solutions; b = 0 nearly linear",
                  found, verdict, rule)]


def sweep_jump_claim(figure: str, bif_dir: Path, frc_dir: Path) -> Claim:
    """The jump of an up-sweep of time integration (Poincare points of run 0) against the
    up-sweep jump the continuation predicts (the fold of the backlash curve)."""
    import numpy as np

    rows = [r for r in _rows(bif_dir / "poincare.csv") if r["run"] == "0"]
    by: dict[float, list[float]] = {}
    for r in rows:
        by.setdefault(float(r["param"]), []).append(float(r["q"]))
    w = np.array(sorted(by))
    q = np.array([np.mean(by[v]) for v in w])
    i = int(np.argmax(np.abs(np.diff(q))))
    lo, hi = float(w[i]), float(w[i + 1])
    pred = [c.jumps.get("up_sweep_jump") for c in frc_curves(frc_dir, "curve")
            if c.label == "nonlinear"]
    fold = pred[0] if pred and pred[0] is not None else math.nan
    found = (f"largest step of the up-sweep's Poincare q ({abs(q[i + 1] - q[i]):.3g}) between "
             f"omega {lo:.4f} and {hi:.4f}; continuation's up-sweep jump (fold) at "
             f"{fold:.4f}")
    ok = lo - 1e-9 <= fold <= hi + 1e-9
    return Claim(figure, "jump discontinuities appear when the frequency is swept", found,
                 REPRODUCED if ok else NOT,
                 "reproduced when the time-integration up-sweep jumps in the grid interval "
                 "that holds the predicted fold")


def sweep_fold_claim(figure: str, sweep_dir: Path, frc_dir: Path, name: str = "f0"
                     ) -> Claim:
    """Time-integration sweeps against the continued curves: for every family value, the
    up-sweep's drop (its largest amplitude step) lies at or next to an up-sweep jump of the
    continued curve (a fold that is a local maximum of omega), within one sweep grid cell."""
    sweeps = {float(c.label): c for c in sweep_curves(sweep_dir)}
    curves = {float(c.label): c for c in frc_curves(frc_dir, name)}
    parts, ok = [], bool(sweeps) and set(sweeps) == set(curves)
    for v in sorted(sweeps):
        sw, cu = sweeps[v], curves.get(v)
        step = (sw.omega[-1] - sw.omega[0]) / max(len(sw.omega) - 1, 1)
        drops = [sw.up[i] - sw.up[i + 1] for i in range(len(sw.up) - 1)]
        i = max(range(len(drops)), key=drops.__getitem__)
        lo, hi = sw.omega[i], sw.omega[i + 1]
        jump = cu.jumps.get("up_sweep_jump") if cu is not None else None
        folds = cu.folds if cu is not None else []
        near = [f for f in folds if lo - step - 1e-9 <= f <= hi + step + 1e-9]
        hit = bool(near)
        ok &= hit
        parts.append(f"{name} = {v:g}: sweep drops between omega {lo:.4f} and {hi:.4f}; "
                     f"continued folds there: "
                     f"{', '.join(f'{f:.4f}' for f in near) if near else 'none'}"
                     + (f" (up-sweep jump of the curve {jump:.4f})" if jump else ""))
    return Claim(figure, "the jumps of a frequency sweep are where the continued curves "
                 "fold", "; ".join(parts) or "no sweeps", REPRODUCED if ok else NOT,
                 "reproduced when, for every value, the up-sweep's largest drop lies within "
                 "one sweep grid cell of a fold of the continued curve")


# ---- the maps (Figs. 5-7, maps stages) --------------------------------------------------------


def map_lines(directory: Path, name: str) -> dict[float, tuple[list[float], list[list[str]]]]:
    """The regime chart of a ``map`` folder (``map.csv``) as lines of constant omega: per
    omega, the parameter values and per value the motions of its chains (``period-n``,
    ``quasi-periodic``, ``chaotic``)."""
    by: dict[float, dict[float, list[str]]] = {}
    for r in _rows(directory / "map.csv"):
        label = f"period-{r['period']}" if r["motion"] == "periodic" else r["motion"]
        by.setdefault(float(r["omega"]), {}).setdefault(float(r[name]), []).append(label)
    return {w: (sorted(d), [d[v] for v in sorted(d)]) for w, d in sorted(by.items())}


_GRADE = {REPRODUCED: 2, QUALITATIVE: 1, NOT: 0}


def regime_map_claim(figure: str, name: str, seed: str, pieces: list[tuple[float, float, str]],
                     directory: Path, omega_line: float) -> Claim:
    """Does the seed's regime sequence occur along some line of constant omega of the chart?
    The diagram row's rule (:func:`regime_claim`) on every line (the chains as its runs);
    the verdict is the best line's, and the lines that reach it are named. Where it holds
    nowhere, the whole chart's classes per quoted range say why."""
    lines = map_lines(directory, name)
    if not lines:
        return Claim(figure, seed, "empty chart", MISSING, "")
    graded = {w: regime_claim(figure, name, seed, pieces, v, m) for w, (v, m) in lines.items()}
    best = max(_GRADE[c.verdict] for c in graded.values())
    verdict = {2: REPRODUCED, 1: QUALITATIVE, 0: NOT}[best]
    at = [w for w, c in graded.items() if _GRADE[c.verdict] == best]
    ws = sorted(lines)
    values = sorted({v for vs, _ in lines.values() for v in vs})
    head = (f"{len(ws)} lines of constant omega in [{ws[0]:g}, {ws[-1]:g}] x {len(values)} "
            f"values of {name} in [{values[0]:g}, {values[-1]:g}], "
            f"{max(len(m) for _, ms in lines.values() for m in ms)} chains per cell. ")
    if best == 2:
        head += f"The sequence holds along omega = {_list(at)}. "
    elif best == 1:
        head += f"Its periodic/non-periodic classes hold along omega = {_list(at)}; the exact " \
                f"sequence on no line. "
    else:
        head += "The sequence holds on no line. "
    near = min(lines, key=lambda w: abs(w - omega_line))
    head += f"On the diagram's line omega = {near:g}: {graded[near].found}. "
    flat_v = [v for vs, _ in lines.values() for v in vs]
    flat_m = [m for _, ms in lines.values() for m in ms]
    census = []
    for lo, hi, _ in pieces:
        f = regime_fractions(flat_v, flat_m, lo, hi)
        census.append(f"{_range_text(name, lo, hi)}: " + (", ".join(
            f"{k} {100 * f[k]:.0f}%" for k in ("period-1", "period-n", "quasi-periodic",
                                                "chaotic") if f[k] > 0) if f else "no cells"))
    head += "The whole chart per quoted range: " + "; ".join(census)
    rule = ("the diagram row's rule on every line of constant omega of the chart (its chains "
            "as runs): reproduced if it holds on some line, qualitatively if some line is "
            "qualitative, else not; the lines are named")
    return Claim(figure, seed + " (anywhere in the plane?)", head, verdict, rule)


def _list(ws: list[float]) -> str:
    return ", ".join(f"{w:.4g}" for w in ws)


def fold_polylines(directory: Path, name: str) -> dict[str, list[tuple[float, float]]]:
    """The fold curves of a ``map`` folder (``curves.csv``): per curve id its points
    ``(omega, value)`` in curve order."""
    out: dict[str, list[tuple[int, float, float]]] = {}
    for r in _rows(directory / "curves.csv"):
        if r["kind"] == "fold":
            out.setdefault(r["curve"], []).append((int(r["point"]), float(r["omega"]),
                                                   float(r[name])))
    return {k: [(w, p) for _, w, p in sorted(v)] for k, v in out.items()}


def fold_crossings(curves: dict[str, list[tuple[float, float]]], p: float,
                   window: tuple[float, float]) -> list[float]:
    """The omegas (inside ``window``) where the fold curves cross the line of constant value
    ``p``: the folds of the frequency curve at ``p``, so its jumps."""
    out = []
    for pts in curves.values():
        for (w0, p0), (w1, p1) in zip(pts, pts[1:], strict=False):
            # half-open, so that a curve passing through a point exactly at p (its start
            # point, at a family value) counts once
            if min(p0, p1) <= p < max(p0, p1):
                w = w0 + (p - p0) / (p1 - p0) * (w1 - w0)
                if window[0] <= w <= window[1]:
                    out.append(w)
    return sorted(out)


#: the side on which the seed says the jumps go away (c0 up, e0 down)
VANISH = {"c0": +1, "e0": -1, "f0": +1}


def fold_map_claim(figure: str, name: str, directory: Path, family: tuple[float, ...]
                   ) -> Claim:
    """Where the jumps of the family end: the folds of the frequency curves at each value,
    read off the continued fold curves (every line of constant ``name`` crosses them at its
    folds), and the cusps where two folds merge and a jump vanishes."""
    rec = json.loads((directory / "points.json").read_text())
    curves = fold_polylines(directory, name)
    opts = rec.get("options", {})
    window = (float(opts.get("omega_from", -math.inf)), float(opts.get("omega_to", math.inf)))
    lo, hi = sorted((float(opts.get("from", min(family))), float(opts.get("to", max(family)))))
    side = VANISH[name]
    start = min(family) if side > 0 else max(family)  # the most nonlinear family value
    end = hi if side > 0 else lo
    n_at = {v: len(fold_crossings(curves, v, window)) for v in family}
    # the scan stops short of the map's edge, where the curves stop by construction
    scan = [start + (end - start) * 0.995 * k / 400 for k in range(401)]
    counts = [len(fold_crossings(curves, p, window)) for p in scan]
    # where folds end: cusps (two folds merge) and isola births/deaths (a closed branch
    # shrinks to a point); one row per point (a cusp shared by two curves once)
    ends: dict[tuple[float, float], dict] = {}
    for c in rec.get("points", []):
        if c.get("kind") in ("cusp", "isola"):
            ends.setdefault((round(c[name], 6), round(c["omega"], 6)), c)
    cusps = sorted(ends.values(), key=lambda c: c[name])
    cusp_text = "; ".join(f"{c['kind']} at {name} = {c[name]:.4g}, omega {c['omega']:.4f} "
                          f"({c['status']}, {c['curve']})" for c in cusps) or "none"
    gone = next((i for i in range(len(scan) - 1) if all(n == 0 for n in counts[i:])), None)
    # a map whose curves were bounded (map --max-curves) counts the traced folds only
    skipped = [n for n in rec.get("notes", []) if "max_curves" in n]
    found = (f"{len(curves)} fold curve(s) over {name} in [{lo:g}, {hi:g}], omega in "
             f"[{window[0]:g}, {window[1]:g}]"
             + (f" ({'; '.join(skipped)})" if skipped else "")
             + "; folds of the frequency curve at "
             + ", ".join(f"{name} = {v:g}: {n_at[v]}" for v in family)
             + (" (on the traced curves)" if skipped else "")
             + f"; where folds end (cusps, isola births/deaths): {cusp_text}. ")
    # the curves that cross both the start line and the last scanned line: their jumps persist
    through = {k: [w for w, q in pts if min(start, scan[-1]) <= q <= max(start, scan[-1])]
               for k, pts in curves.items()
               if fold_crossings({k: pts}, start, window)
               and fold_crossings({k: pts}, scan[-1], window)}
    persist = "; ".join(f"{k} crosses every line from {name} = {start:g} to {end:g} (omega "
                        f"{min(ws):.4f} to {max(ws):.4f})" for k, ws in through.items() if ws)
    if counts[0] == 0:
        verdict = NOT
        found += f"No fold at {name} = {start:g}: no jump to vanish."
    elif gone is not None and gone > 0:
        p_gone = scan[gone]
        near = min(cusps, key=lambda c: abs(c[name] - p_gone)) if cusps else None
        found += (f"The last jump vanishes at {name} = {p_gone:.4g}"
                  + (f" (the {near['kind']} at {near[name]:.4g}, {near['status']})"
                     if near else "")
                  + f"; no fold beyond it up to {name} = {end:g}.")
        # with curves left untraced, a fold of theirs may still persist
        verdict = QUALITATIVE if skipped else REPRODUCED
        if skipped:
            found += " Folds not traced may persist."
    else:
        shrink = counts[-1] < counts[0]
        found += (f"Jumps persist to the map's end ({name} = {end:g}: {counts[-1]} folds, "
                  f"{counts[0]} at {name} = {start:g})"
                  + (f": {persist}" if persist else "") + ".")
        # fewer folds at the end says something only when every fold was traced
        verdict = QUALITATIVE if shrink and not skipped else NOT
    seed = {"c0": "increasing c0 removes the jumps and the multiple solutions",
            "e0": "decreasing e0 removes the jumps and the coexistence",
            "f0": "increasing f0 removes the jumps (nearly linear)"}[name]
    rule = (f"folds of the frequency curve at each {name} = crossings of the continued fold "
            f"curves; reproduced when every fold is gone from some {name} on toward the "
            f"seed's side ({'up' if side > 0 else 'down'} from {start:g}) inside the map; "
            "qualitatively when there are fewer folds at the map's end than at the start; "
            "else not. A map with untraced special points (--max-curves) counts its traced "
            "folds only: at most qualitatively when they all end, not when one persists")
    return Claim(figure, seed + " (the fold curves)", found, verdict, rule)


def waveform_claim(figure: str, directory: Path, label: str) -> Claim:
    rec = json.loads((directory / "compare.json").read_text())
    diff = rec["max_relative_difference"]["overall"]
    imp = rec["impact"][0]
    found = (f"{label}: max |Newmark - IHBM| = {diff:.2e} of the peak-to-peak "
             f"({rec['harmonics']} harmonics, {rec['steps_per_period']} Newmark steps per "
             f"period); impact regime IHBM {imp['ihbm']}, Newmark {imp['newmark']}")
    ok = diff < 1e-3 and imp["agree"]
    return Claim(figure, "the IHBM steady state agrees with the Newmark one", found,
                 REPRODUCED if ok else NOT,
                 "reproduced when the waveforms differ by < 1e-3 of the peak-to-peak and the "
                 "impact regimes agree")


def timing_claims(directory: Path) -> list[Claim]:
    data = json.loads((directory / "timing.json").read_text())
    from geardyn.analysis.timing import SEED_TIMING

    out = []
    for case in data["cases"]:
        t = case["timing"]
        found = (f"{case['label']}: at error {t['target']:g} (met: {t['met_target']}) IHBM "
                 f"{t['hb_harmonics']} harmonics {t['hb_seconds'] * 1e3:.3g} ms, Newmark "
                 f"{t['newmark_steps_per_period']} steps/period, {t['newmark_periods']} "
                 f"periods ({t['newmark_periods'] * t['mesh_harmonic']} mesh cycles) "
                 f"{t['newmark_seconds'] * 1e3:.3g} ms: ratio Newmark/IHBM "
                 f"{t['ratio_newmark_over_hb']:.3g} (seed {SEED_TIMING['ratio']:.2f})"
                 + (f"; shooting (exact orbit) from the static state to "
                    f"{t['shooting_target']:g}: {t['shooting_seconds'] * 1e3:.3g} ms, error "
                    f"{t['shooting_error']:.1e} against the reference"
                    if t.get("shooting_seconds") is not None else ""))
        r = t["ratio_newmark_over_hb"]
        verdict = (REPRODUCED if t["met_target"] and 0.5 * SEED_TIMING["ratio"] <= r
                   <= 2 * SEED_TIMING["ratio"] else QUALITATIVE if t["met_target"] and r > 1
                   else NOT)
        out.append(Claim("Sec. 4", "IHBM 13.51 s vs Newmark 78.84 s (300 cycles) to the "
                         "steady state: the IHBM is 5.8 times faster", found, verdict,
                         "at equal accuracy: ratio within a factor 2 of 5.8: reproduced; "
                         "IHBM faster (ratio > 1): qualitatively; else not"))
    return out


__all__ = ["Claim", "Curve", "SweepCurve", "backlash_claims", "family_claims", "fold_crossings",
           "fold_map_claim", "fold_polylines", "frc_curves", "map_lines", "motion_table",
           "regime_claim", "regime_fractions", "regime_map_claim", "sweep_curves",
           "sweep_fold_claim", "sweep_jump_claim", "timing_claims", "waveform_claim"]
