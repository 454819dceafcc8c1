"""Shared test problems: small backlash oscillators given as TOML configs."""

#: a forced 1-DOF oscillator with a dead zone (half gap 1), no spring, mean and harmonic
#: forcing (the sweep, plot, interrupt and resume tests)
OSC_TOML = """
[system]
mass = [[1.0]]
damping = [[0.1]]
stiffness = [[0.0]]
[[system.backlash]]
coordinate = [1.0]
load = [1.0]
stiffness = 1.0
half_gap = 1.0
[[system.forcing]]
dof = 1
harmonic = 0
cos = 0.2
[[system.forcing]]
dof = 1
harmonic = 1
cos = 0.2
"""

#: a linear spring stiffened by contact: x'' + 0.08 x' + x + g(x) = f cos(W tau) (hardening
#: resonance, hysteresis between two folds, a cusp in f; the map tests)
SPRING = """
[system]
mass = [[1.0]]
damping = [[0.08]]
stiffness = [[1.0]]
[[system.backlash]]
coordinate = [1.0]
load = [1.0]
stiffness = 1.0
half_gap = 1.0
[[system.forcing]]
dof = 1
harmonic = 1
cos = 0.25
"""

#: a preloaded impact oscillator (no spring; period doubling and chaos; the map tests)
PRELOAD = """
[system]
mass = [[1.0]]
damping = [[0.12]]
stiffness = [[0.0]]
[[system.backlash]]
coordinate = [1.0]
load = [1.0]
stiffness = 1.0
half_gap = 1.0
[[system.forcing]]
dof = 1
harmonic = 0
cos = 0.2
[[system.forcing]]
dof = 1
harmonic = 1
cos = 0.15
"""
