"""Saving and restoring the state of a continuation, point by point.

A branch is resumed from its saved points exactly where it stopped: the driver's state after
a point is that point (coefficients, parameter, tangent), the special points found so far
and the next step (:attr:`Continuation.next_ds`). Floats are kept as JSON numbers, which
Python writes and reads back exactly (shortest round-trip ``repr``), so a resumed branch
takes the very same steps as an uninterrupted one.

:class:`Journal` is an append-only JSON-lines file: one record per line, written with a
single ``write`` and flushed, so a process killed at any instant leaves every finished line
intact (a torn last line is dropped when the file is read back).
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np

from geardyn.continuation.driver import BranchPoint, SpecialPoint


def _floats(a) -> list[float]:
    return np.asarray(a, dtype=float).ravel().tolist()  # Python floats, the same values


def _complex(values) -> list[list[float]]:
    return [[float(np.real(m)), float(np.imag(m))] for m in values]


def _uncomplex(pairs) -> np.ndarray:
    return np.array([complex(re, im) for re, im in pairs], dtype=complex)


# -- stability ------------------------------------------------------------------------------------
def stability_record(st) -> dict | None:
    """JSON-ready fields of a Floquet result (or any object with ``multipliers``,
    ``max_modulus`` and ``stable``)."""
    if st is None:
        return None
    from geardyn.stability.floquet import FloquetResult

    if isinstance(st, FloquetResult):
        return {"type": "floquet", "multipliers": _complex(st.multipliers),
                "max_modulus": float(st.max_modulus), "stable": bool(st.stable),
                "monodromy": _floats(st.monodromy), "n": int(st.monodromy.shape[0]),
                "det": float(st.det), "det_liouville": float(st.det_liouville),
                "period": float(st.period), "method": st.method, "tol": float(st.tol)}
    return {"type": "generic", "multipliers": _complex(st.multipliers),
            "max_modulus": float(st.max_modulus), "stable": bool(st.stable)}


class StoredStability:
    """Multipliers and verdict of a stability result restored from a journal."""

    def __init__(self, multipliers, max_modulus: float, stable: bool) -> None:
        self.multipliers = multipliers
        self.max_modulus = max_modulus
        self.stable = stable


def restore_stability(rec: dict | None):
    if rec is None:
        return None
    mu = _uncomplex(rec["multipliers"])
    if rec["type"] == "floquet":
        from geardyn.stability.floquet import FloquetResult

        n = rec["n"]
        return FloquetResult(multipliers=mu, max_modulus=rec["max_modulus"],
                             stable=rec["stable"],
                             monodromy=np.array(rec["monodromy"], dtype=float).reshape(n, n),
                             det=rec["det"], det_liouville=rec["det_liouville"],
                             period=rec["period"], method=rec["method"], tol=rec["tol"])
    return StoredStability(mu, rec["max_modulus"], rec["stable"])


# -- points ---------------------------------------------------------------------------------------
def point_record(p: BranchPoint) -> dict:
    """Everything needed to rebuild ``p`` without solving anything."""
    sol = p.solution
    return {"index": p.index, "lam": float(p.lam), "A": _floats(p.A),
            "tangent": _floats(p.tangent), "iterations": int(p.iterations),
            "ds": float(p.ds), "residual": float(sol.residual),
            "stability": stability_record(p.stability)}


def restore_point(problem, rec: dict) -> BranchPoint:
    A = np.array(rec["A"], dtype=float)
    sol = problem.solution(A, rec["lam"], converged=True, iterations=rec["iterations"],
                           residual=rec["residual"])
    return BranchPoint(rec["index"], rec["lam"], A, np.array(rec["tangent"], dtype=float),
                       rec["iterations"], rec["ds"], sol, restore_stability(rec["stability"]))


def special_record(sp: SpecialPoint) -> dict:
    sol = sp.solution
    out = {"kind": sp.kind, "lam": float(sp.lam), "omega": float(sp.omega),
           "located": bool(sp.located), "index": int(sp.index),
           "amplitude": float(sp.amplitude), "multipliers": _complex(sp.multipliers),
           "detail": sp.detail, "source": None}
    if sol is not None and sp.source_lam is not None:
        unknowns = sp.source_A if sp.source_A is not None else sol.coefficients
        out["source"] = {"lam": float(sp.source_lam), "A": _floats(unknowns),
                         "iterations": int(sol.iterations), "residual": float(sol.residual),
                         "converged": bool(sol.converged)}
    return out


def restore_special(problem, rec: dict) -> SpecialPoint:
    src = rec.get("source")
    sol = None
    if src is not None:
        sol = problem.solution(np.array(src["A"], dtype=float), src["lam"],
                               converged=src["converged"], iterations=src["iterations"],
                               residual=src["residual"])
    return SpecialPoint(kind=rec["kind"], lam=rec["lam"], omega=rec["omega"],
                        located=rec["located"], index=rec["index"],
                        amplitude=rec["amplitude"],
                        multipliers=list(_uncomplex(rec["multipliers"])), detail=rec["detail"],
                        solution=sol, source_lam=None if src is None else src["lam"],
                        source_A=None if src is None else np.array(src["A"], dtype=float))


def restore(cont, state: dict) -> None:
    """Put ``cont`` (a fresh :class:`Continuation`) in the saved ``state``: ``points`` and
    ``special_points`` (records), ``next_ds``, ``stop_reason`` (``None`` while running) and
    ``reference_index`` (the preconditioner's point; absent: the next step's start)."""
    problem = cont.problem
    cont.restore([restore_point(problem, r) for r in state["points"]],
                 [restore_special(problem, r) for r in state["special_points"]],
                 state["next_ds"], state.get("stop_reason"), state.get("reference_index"))


def state_record(cont, p: BranchPoint, n_special: int) -> dict:
    """Record of the state after point ``p``: the point and the special points found since
    the first ``n_special``."""
    ref = getattr(cont, "reference_index", None)
    return {"point": point_record(p), "next_ds": float(cont.next_ds),
            "special": [special_record(s) for s in cont.special_points[n_special:]],
            "reference_index": None if ref is None else int(ref)}


# -- the file ---------------------------------------------------------------------------------
class Journal:
    """Append-only JSON-lines file of records (dicts).

    :meth:`load` reads the complete lines (and cuts a torn last line off the file);
    :meth:`append` writes one line with a single ``write`` and flushes it to the operating
    system (which keeps it when the process is killed; ``sync=True`` also fsyncs).
    """

    def __init__(self, path: str | Path, *, sync: bool = False) -> None:
        self.path = Path(path)
        self.sync = sync
        self._fh = None

    def load(self) -> list[dict]:
        try:
            data = self.path.read_bytes()
        except FileNotFoundError:
            return []
        records, good = [], 0
        for line in data.splitlines(keepends=True):
            if not line.endswith(b"\n"):
                break  # torn by a kill in the middle of a write
            try:
                rec = json.loads(line)
            except ValueError:
                break
            if not isinstance(rec, dict):
                break
            records.append(rec)
            good += len(line)
        if good != len(data):
            with open(self.path, "r+b") as fh:
                fh.truncate(good)
        return records

    def append(self, record: dict[str, Any], part: str | None = None) -> Any:
        """Write ``record``; return it as read back (JSON round trip), or only its item
        ``part`` as read back (the same value, without parsing the rest)."""
        line = json.dumps(record, separators=(",", ":"))  # NaN round-trips in Python
        if self._fh is None:
            self._fh = open(self.path, "ab")  # noqa: SIM115 - kept open for the run
        self._fh.write(line.encode() + b"\n")
        self._fh.flush()
        if self.sync:
            os.fsync(self._fh.fileno())
        if part is not None:
            return json.loads(json.dumps(record[part], separators=(",", ":")))
        return json.loads(line)

    def clear(self) -> None:
        self.close()
        with open(self.path, "wb"):
            pass

    def close(self) -> None:
        if self._fh is not None:
            self._fh.close()
            self._fh = None

    def remove(self) -> None:
        self.close()
        try:
            self.path.unlink()
        except FileNotFoundError:
            pass
