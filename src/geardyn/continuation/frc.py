"""Amplitude-frequency curves: continuation in ``W`` (or a parameter) with stability,
special points, jumps and impact regimes (seed Figs. 4, 5b, 6b, 7b)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from geardyn.continuation.driver import (
    BranchPoint,
    Continuation,
    ContinuationOptions,
    SpecialPoint,
)
from geardyn.continuation.problem import FrequencyProblem, ParameterProblem
from geardyn.continuation.start import solve_periodic
from geardyn.harmonic.basis import HarmonicBasis
from geardyn.harmonic.newton import HBOptions
from geardyn.model.system import System
from geardyn.status import Outcome, Status


def default_stability():
    """Floquet multipliers from the exact monodromy (piecewise-linear segments)."""
    from geardyn.stability.floquet import floquet

    return floquet


@dataclass(frozen=True)
class Branch(Outcome):
    """A finished (or stopped) branch: its points, special points and why it stopped
    (``status``: :mod:`geardyn.status`; ``message`` is ``stop_reason``)."""

    points: tuple[BranchPoint, ...]
    special_points: tuple[SpecialPoint, ...]
    stop_reason: str
    parameter: str = "omega"
    meta: dict = field(default_factory=dict, compare=False)
    status: Status = Status.SUCCESS
    #: the driver that traced the branch (its problem, options and stability function), for
    #: solving more points on it (:meth:`at`); ``None`` for a branch rebuilt from files
    driver: Any = field(default=None, repr=False, compare=False)

    @property
    def message(self) -> str:
        return self.stop_reason

    def at(self, lam: float) -> list[BranchPoint]:
        """The points of the branch at ``lam`` exactly: one per crossing of the traced curve
        with ``lam`` (every coexisting solution it passes there), each solved by a
        fixed-``lam`` corrector from the interpolated neighbours (located to the solver's
        tolerance) with its stability. A crossing whose corrector fails is left out (the
        curve is still bracketed there by its two points)."""
        cont = self.driver
        if cont is None:
            raise ValueError("at: the branch has no driver (rebuilt from saved files)")
        out: list[BranchPoint] = []
        pts = self.points
        for i, p in enumerate(pts):
            if p.lam == lam:
                out.append(p)
                continue
            if i + 1 < len(pts):
                q = pts[i + 1]
                if (p.lam - lam) * (q.lam - lam) < 0:
                    r = cont._point_on_bound(p, q, float(lam))
                    if r is not None:
                        out.append(r)
        return out

    @property
    def lam(self) -> np.ndarray:
        return np.array([p.lam for p in self.points])

    def amplitude(self, element: int = 0) -> np.ndarray:
        return np.array([p.solution.amplitude(element) for p in self.points])

    def stable(self) -> np.ndarray:
        return np.array([bool(p.stability.stable) if p.stability is not None else True
                         for p in self.points])

    def folds(self) -> list[SpecialPoint]:
        return [s for s in self.special_points if s.kind == "fold"]

    def jumps(self) -> list[dict]:
        """Jump frequencies of quasi-static sweeps, from the folds.

        A sweep in increasing ``lam`` leaves the branch where it turns back (a fold at a
        local maximum of ``lam``) and jumps; a decreasing sweep jumps at the folds that are
        local minima of ``lam``.
        """
        out = []
        for s in self.folds():
            i = min(s.index, len(self.points) - 1)
            before = self.points[max(i - 1, 0)].tangent[-1]
            kind = "up_sweep_jump" if before > 0 else "down_sweep_jump"
            out.append({"kind": kind, "lam": s.lam, "omega": s.omega,
                        "amplitude_before": s.amplitude, "located": s.located})
        return out


def trace(
    problem,
    A0: np.ndarray,
    lam_from: float,
    lam_to: float,
    *,
    options: ContinuationOptions | None = None,
    stability: Callable | None | bool = True,
    n_dof: int = 1,
    on_point: Callable[[BranchPoint], None] | None = None,
    parameter: str = "omega",
    resume: dict | None = None,
    on_state: Callable[[Continuation, BranchPoint], None] | None = None,
) -> Branch:
    """Continue ``problem`` from ``(A0, lam_from)`` towards ``lam_to``; return the branch.

    ``on_point`` is called with every new point (for streaming to disk); ``on_state`` with
    the driver and every new point, when the driver's state (:attr:`Continuation.next_ds`,
    its special points) is that after the point: what :mod:`geardyn.continuation.journal`
    saves. ``resume`` is such a saved state (``points``, ``special_points`` as journal
    records, ``next_ds``, ``stop_reason``): the branch continues from its last point (``A0``
    is then unused) and only new points are passed to the callbacks.
    """
    if stability is True:
        stability = default_stability()
    elif stability is False:
        stability = None
    if options is None:
        options = default_options(lam_from, lam_to)
    cont = Continuation(problem, A0, lam_from, options, stability=stability, n_dof=n_dof)
    if resume is not None:
        from geardyn.continuation.journal import restore

        restore(cont, resume)
    for p in cont:
        if on_state is not None:
            on_state(cont, p)
        if on_point is not None:
            on_point(p)
    return Branch(tuple(cont.points), tuple(cont.special_points), cont.stop_reason, parameter,
                  status=cont.status, driver=cont)


def default_options(lam_from: float, lam_to: float, **overrides) -> ContinuationOptions:
    """Steps scaled to the range: about 100 points on a curve with no resonance."""
    span = abs(lam_to - lam_from)
    kw = dict(
        lam_min=min(lam_from, lam_to),
        lam_max=max(lam_from, lam_to),
        ds=span / 100,
        ds_max=span / 60,
        ds_min=span * 1e-9,
        direction=1 if lam_to >= lam_from else -1,
    )
    kw.update(overrides)
    return ContinuationOptions(**kw)


def frequency_response(
    system: System,
    W_from: float,
    W_to: float,
    basis: HarmonicBasis | int | None = None,
    *,
    hb_options: HBOptions | None = None,
    options: ContinuationOptions | None = None,
    stability: Callable | None | bool = True,
    on_point: Callable[[BranchPoint], None] | None = None,
    resume: dict | None = None,
    on_state: Callable[[Continuation, BranchPoint], None] | None = None,
) -> Branch:
    """Amplitude-frequency curve of ``system`` for base frequencies ``W_from -> W_to``
    (``resume``, ``on_state``: see :func:`trace`)."""
    hb_options = hb_options or HBOptions()
    if resume is None:
        start = solve_periodic(system, W_from, basis, hb_options)
        basis, A0 = start.basis, start.coefficients.ravel()
    else:
        basis, A0 = _resolve_basis(system, basis), None
    problem = FrequencyProblem(system, basis, hb_options.method, hb_options.aft_samples)
    if options is None:
        options = default_options(W_from, W_to, tol=max(hb_options.tol, 1e-10))
    return trace(problem, A0, W_from, W_to, options=options, stability=stability,
                 n_dof=system.n_dof, on_point=on_point, resume=resume, on_state=on_state)


def _resolve_basis(system: System, basis) -> HarmonicBasis:
    from geardyn.harmonic.newton import default_basis

    return basis if isinstance(basis, HarmonicBasis) else default_basis(system, basis)


def parameter_response(
    build: Callable[[float], System],
    name: str,
    W: float,
    p_from: float,
    p_to: float,
    basis: HarmonicBasis | int | None = None,
    *,
    hb_options: HBOptions | None = None,
    options: ContinuationOptions | None = None,
    stability: Callable | None | bool = True,
    on_point: Callable[[BranchPoint], None] | None = None,
    resume: dict | None = None,
    on_state: Callable[[Continuation, BranchPoint], None] | None = None,
) -> Branch:
    """Continuation in a model parameter ``name`` (``build(value)`` gives the system;
    ``resume``, ``on_state``: see :func:`trace`)."""
    hb_options = hb_options or HBOptions()
    system = build(p_from)
    if resume is None:
        start = solve_periodic(system, W, basis, hb_options)
        basis, A0 = start.basis, start.coefficients.ravel()
    else:
        basis, A0 = _resolve_basis(system, basis), None
    problem = ParameterProblem(build, W, basis, hb_options.method, hb_options.aft_samples)
    if options is None:
        options = default_options(p_from, p_to, tol=max(hb_options.tol, 1e-9))
    return trace(problem, A0, p_from, p_to, options=options, stability=stability,
                 n_dof=system.n_dof, on_point=on_point, parameter=name, resume=resume,
                 on_state=on_state)
