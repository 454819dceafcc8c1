"""geardyn: nonlinear dynamics of geared systems with backlash."""

from geardyn.errors import ConfigError, ConvergenceError, GeardynError, NumericalError
from geardyn.harmonic.basis import HarmonicBasis
from geardyn.harmonic.newton import HBOptions, solve_periodic
from geardyn.harmonic.solution import PeriodicSolution
from geardyn.model.params import GearPair, GearSystem, preset
from geardyn.model.system import Backlash, Forcing, System, TrigTerm

__version__ = "0.1.0"

__all__ = [
    "Backlash",
    "ConfigError",
    "ConvergenceError",
    "Forcing",
    "GearPair",
    "GearSystem",
    "GeardynError",
    "HBOptions",
    "HarmonicBasis",
    "NumericalError",
    "PeriodicSolution",
    "System",
    "TrigTerm",
    "__version__",
    "preset",
    "solve_periodic",
]
