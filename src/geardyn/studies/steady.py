"""One periodic steady state at one frequency (``geardyn solve``), as one library call.

:func:`solve` resolves ``omega`` to the base frequency and solves the periodic steady state
by harmonic balance (``solver="hb"``: the cold start of
:func:`geardyn.continuation.start.solve_periodic`) or by shooting on the exact Poincare map
(``solver="shooting"``: :func:`geardyn.shoot`, for time-invariant element stiffness), adds its
Floquet multipliers, and returns a :class:`SteadyState` that writes ``solution.json``,
``waveform.csv``, ``solution.nc`` and ``waveform.png``. A shooting orbit's outputs hold its
exact waveform and its Fourier coefficients (to the problem's harmonic count).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from geardyn.errors import ConfigError, NumericalError
from geardyn.status import Outcome, Status

#: bound on W * harmonics (dimensionless frequencies are O(1..100) in practice)
MAX_FREQUENCY = 1e50


@dataclass
class SteadyState(Outcome):
    """A periodic steady state of a problem at ``omega`` (``W = omega_base``).

    ``solution`` is the :class:`~geardyn.harmonic.solution.PeriodicSolution` (its ``status``
    and ``message`` are the result's); ``stability`` its Floquet result (``multipliers``,
    ``max_modulus``, ``stable``) or ``None``; ``samples`` the waveform samples per period.
    """

    problem: Any
    omega: float
    omega_base: float
    solution: Any
    stability: Any
    samples: int
    compute_s: float = 0.0

    @property
    def status(self) -> Status:
        return self.solution.status

    @property
    def message(self) -> str:
        return self.solution.message

    @property
    def multipliers(self) -> np.ndarray:
        """Floquet multipliers, decreasing modulus (empty without stability)."""
        if self.stability is None:
            return np.zeros(0, dtype=complex)
        mu = np.asarray(self.stability.multipliers, dtype=complex)
        return mu[np.argsort(-np.abs(mu), kind="stable")]

    @property
    def solver(self) -> str:
        """``hb`` or ``shooting``: what found :attr:`solution`."""
        return "shooting" if self.solution.method == "shooting" else "hb"

    def fourier_solution(self) -> Any:
        """The solution as Fourier coefficients (a :class:`~geardyn.harmonic.solution.
        PeriodicSolution`): the HB solution itself, or the exact orbit's coefficients to the
        problem's harmonic count (their tables and datasets)."""
        if self.solver == "hb":
            return self.solution
        from geardyn.harmonic.basis import HarmonicBasis
        from geardyn.harmonic.solution import PeriodicSolution

        orbit = self.solution
        N = self.problem.n_harmonics
        return PeriodicSolution(orbit.system, orbit.omega, HarmonicBasis(N, orbit.periods),
                                orbit.fourier(N), orbit.converged, orbit.iterations,
                                orbit.residual, "shooting", tuple(orbit.history),
                                meta={"message": orbit.message})

    def waveform(self) -> dict[str, np.ndarray]:
        """``waveform.csv``: one period sampled at :attr:`samples` instants."""
        from geardyn.io.results import waveform_columns

        return waveform_columns(self.problem, self.solution, self.samples)

    def record(self, **extra: Any) -> dict[str, Any]:
        """``solution.json``: frequencies, coefficients, convergence, impact regimes, the
        Floquet multipliers and every parameter."""
        from geardyn.io.results import solution_record

        rec = solution_record(self.problem, self.solution, self.omega, samples=self.samples,
                              **extra)
        if self.solver == "shooting":  # the exact orbit's Fourier coefficients, HB's layout
            f = self.fourier_solution()
            rec.update(n_harmonics=f.basis.n_harmonics, subharmonic=f.basis.subharmonic,
                       harmonic_numbers=f.harmonic_numbers.tolist(),
                       coefficients={name: f.coefficients[i].tolist()
                                     for i, name in enumerate(self.problem.system.labels)},
                       coefficients_meaning="Fourier coefficients of the exact orbit (FFT "
                       "of exact samples; aliasing below 1e-12)",
                       residual_history=list(self.solution.history))
        rec["solver_used"] = self.solver
        rec["status"] = self.status.value
        rec["message"] = self.message
        rec["floquet"] = _floquet_record(self.stability)
        return rec

    def figure(self) -> Any:
        """``waveform.png`` as a matplotlib figure."""
        from geardyn.plots.solution import waveform_figure

        return waveform_figure(self.problem, self.solution, self.omega, self.waveform())

    def write(self, out: Any, *, figures: Any = None, attrs: dict | None = None
              ) -> list[Path]:
        """Write ``solution.json``, ``waveform.csv``, ``config.toml``, ``solution.nc`` and
        ``waveform.png`` into ``out`` (a path or an :class:`~geardyn.io.store.OutputFolder`);
        ``figures``: a figure worker; ``attrs``: provenance (the command line)."""
        from geardyn.io.results import solution_dataset
        from geardyn.io.store import as_output
        from geardyn.plots import schedule
        from geardyn.plots.solution import waveform_figure

        out = as_output(out, "solve", self.identity())
        record = self.record(**(attrs or {}))
        written = [out.write_json("solution.json", record)]
        columns = self.waveform()
        wait = schedule(out, figures, "waveform.png", waveform_figure, self.problem,
                        self.solution, self.omega, columns)
        written.append(out.write_csv("waveform.csv", columns))
        written.append(out.write_text("config.toml", self.problem.to_toml()))
        nc_attrs = {**(attrs or {}), "samples": self.samples,
                    "floquet": record["floquet"], "status": self.status.value}
        written.append(out.write_netcdf("solution.nc", solution_dataset(
            self.problem, self.fourier_solution(), self.omega, columns, record=record,
            attrs=nc_attrs)))
        return written + wait()

    def identity(self) -> dict[str, Any]:
        return {"omega": self.omega, "preset": self.problem.preset,
                "problem": self.problem.document}

    def summary(self) -> list[str]:
        """The lines ``geardyn solve`` prints."""
        sol, mesh = self.solution, self.problem.omega_mesh(self.omega)
        how = (f"{sol.basis.n_harmonics} harmonics ({sol.method})" if self.solver == "hb"
               else f"shooting on the exact Poincare map, {len(sol.events)} contact changes "
               f"per orbit")
        lines = [f"solve: omega = {self.omega:.6g}, W = {self.omega_base:.6g}"
                 + (f", we/w0 = {mesh:.6g}" if mesh is not None else "")
                 + f": converged in {sol.iterations} iterations, residual {sol.residual:.2e}, "
                 + how]
        for item in self.record()["elements"]:
            dte = (f", dte amplitude {item['dte_amplitude_m']:.4g} m"
                   if "dte_amplitude_m" in item else "")
            lines.append(f"  element {item['element']} ({item['name']}): {item['regime']} "
                         f"(flank {item['flank']}), contact "
                         f"{100 * item['contact_fraction']:.1f}% of the period, {item['name']} "
                         f"amplitude {item['q_amplitude']:.4g}{dte}")
        if self.stability is not None:
            lines.append(f"  Floquet: largest multiplier modulus "
                         f"{float(self.stability.max_modulus):.6g} ("
                         f"{'stable' if self.stability.stable else 'unstable'})")
        return lines


def _floquet_record(stability: Any) -> dict[str, Any] | None:
    if stability is None:
        return None
    mu = np.asarray(stability.multipliers, dtype=complex)
    mu = mu[np.argsort(-np.abs(mu), kind="stable")]
    return {"multipliers": [[float(m.real), float(m.imag)] for m in mu],
            "moduli": [float(abs(m)) for m in mu],
            "max_modulus": float(stability.max_modulus), "stable": bool(stability.stable)}


def check_frequency(problem: Any, omega: float, name: str = "omega") -> float:
    """The base frequency ``W`` of ``omega``, or a :class:`ConfigError` when it is not a
    finite positive number or its highest harmonic overflows the HB matrices."""
    W = problem.base_frequency(omega)
    if not (math.isfinite(W) and W > 0):
        raise ConfigError(f"{name} {omega}: gives a base frequency W = {W!r}, which is not a "
                          f"finite number > 0")
    if W * problem.n_harmonics > MAX_FREQUENCY:
        # the harmonic-balance matrices hold (n W)**2: keep them far from float overflow
        raise ConfigError(f"{name} {omega}: the highest harmonic frequency "
                          f"{W * problem.n_harmonics:.3g} exceeds {MAX_FREQUENCY:.0e}")
    return W


def solve(problem: Any, omega: float, *, samples: int | None = None, stability: bool = True,
          solver: str | None = None, raise_on_failure: bool = True,
          names: dict[str, str] | None = None) -> SteadyState:
    """The periodic steady state of ``problem`` at ``omega`` (``w1/w0`` of a gear pair, ``W``
    of a generic system), from the static equilibrium.

    ``problem``: anything :func:`geardyn.io.config.as_problem` takes; its ``[solver]``
    settings give the harmonics, the dead-zone method, the tolerance and the solver.
    ``solver``: ``hb`` (harmonic balance) or ``shooting`` (the exact orbit; time-invariant
    element stiffness only); default the problem's ``solver.solver``. ``samples``: waveform
    samples per period (default the problem's). ``stability``: add the Floquet multipliers
    (HB: exact monodromy of the HB orbit; shooting: of the exact orbit). A solve that does
    not converge raises :class:`~geardyn.errors.ConvergenceError` with its residual, or with
    ``raise_on_failure=False`` returns a result with ``success`` false.
    """
    from geardyn.io.config import as_problem

    problem = as_problem(problem)
    n = names or {}
    W = check_frequency(problem, float(omega), n.get("omega", "omega"))
    if samples is not None and (int(samples) != samples or samples < 8):
        raise ConfigError(f"{n.get('samples', 'samples')}: must be an integer >= 8 (got "
                          f"{samples!r})")
    solver = solver or problem.solver.solver
    if solver not in SOLVERS:
        raise ConfigError(f"{n.get('solver', 'solver')}: must be one of {', '.join(SOLVERS)} "
                          f"(got {solver!r})")
    t0 = time.perf_counter()
    if solver == "shooting":
        sol, where = _shoot(problem, W, omega, n)
    else:
        sol, where = _harmonic_balance(problem, W, omega)
    stab = None
    if sol.converged and stability:
        if solver == "shooting":
            stab = sol.floquet
        else:
            from geardyn.stability.floquet import floquet

            stab = floquet(sol)
    result = SteadyState(problem, float(omega), W, sol, stab,
                         int(samples or problem.samples), time.perf_counter() - t0)
    if not sol.converged and raise_on_failure:
        from geardyn.errors import ConvergenceError

        what = "harmonic balance" if solver == "hb" else "shooting"
        raise ConvergenceError(f"{what} did not converge ({sol.message})",
                               residual=sol.residual, iterations=sol.iterations, where=where)
    return result


#: the periodic solvers of :func:`solve` and the frc study
SOLVERS = ("hb", "shooting")


def _harmonic_balance(problem: Any, W: float, omega: float):
    from geardyn.continuation.start import solve_periodic

    basis = problem.basis()
    where = f"omega={omega:.6g} (W={W:.6g}, {basis.n_harmonics} harmonics)"
    try:
        sol = solve_periodic(problem.system, W, basis, problem.hb_options(),
                             raise_on_failure=False)
    except ArithmeticError as exc:  # overflow etc. inside the numerics: a numerical failure
        raise NumericalError(f"harmonic balance failed at {where}: {type(exc).__name__}: "
                             f"{exc}") from exc
    return sol, where


def shooting_options(problem: Any) -> Any:
    """:class:`~geardyn.shooting.ShootingOptions` from the problem's ``[solver]`` settings
    (its tolerance and Newton iterations)."""
    from geardyn.shooting import ShootingOptions

    s = problem.solver
    return ShootingOptions(tol=s.tol, max_iterations=s.max_iterations)


def _shoot(problem: Any, W: float, omega: float, names: dict[str, str]):
    from geardyn.integrate.exact import require_time_invariant
    from geardyn.shooting import shoot

    require_time_invariant(problem.system, f"{names.get('solver', 'solver')} shooting",
                           f"{names.get('solver', 'solver')} hb")
    where = f"omega={omega:.6g} (W={W:.6g}, shooting)"
    try:
        orbit = shoot(problem.system, W, periods=problem.solver.subharmonic,
                      options=shooting_options(problem), raise_on_failure=False)
    except ArithmeticError as exc:
        raise NumericalError(f"shooting failed at {where}: {type(exc).__name__}: {exc}") from exc
    return orbit, where


__all__ = ["MAX_FREQUENCY", "SOLVERS", "SteadyState", "check_frequency", "shooting_options",
           "solve"]
