"""Dimensional (SI) parameters of the spur-gear pair (seed Sec. 2, Table 1).

:class:`GearPair` holds every dimensional parameter, validates it when built and
nondimensionalises to a generic :class:`~geardyn.model.system.System`
(:meth:`GearPair.to_system`, seed Eq. 7-8 as corrected in ``docs/theory.md``).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, fields
from typing import Any

from geardyn.errors import ConfigError, require

# name -> (unit, description, rule) ; rule in {"pos", "nonneg", "finite", "int>=1"}
PARAMETERS: dict[str, tuple[str, str, str]] = {
    "J1": ("kg m^2", "polar moment of inertia of the driving gear", "pos"),
    "J2": ("kg m^2", "polar moment of inertia of the driven gear", "pos"),
    "rb1": ("m", "base radius of the driving gear", "pos"),
    "rb2": ("m", "base radius of the driven gear", "pos"),
    "kt1": ("N m/rad", "torsional (shaft/bearing) stiffness of the driving gear", "pos"),
    "kt2": ("N m/rad", "torsional (shaft/bearing) stiffness of the driven gear", "pos"),
    "ct1": ("N m s/rad", "torsional (shaft/bearing) damping of the driving gear", "nonneg"),
    "ct2": ("N m s/rad", "torsional (shaft/bearing) damping of the driven gear", "nonneg"),
    "km": ("N/m", "mesh stiffness", "pos"),
    "cm": ("N s/m", "mesh damping (scaled by c0)", "nonneg"),
    "em": ("m", "mean static transmission error", "finite"),
    "er": ("m", "static transmission error fluctuation (scaled by e0)", "finite"),
    "Tdm": ("N m", "mean driving torque", "finite"),
    "Tlm": ("N m", "mean load torque", "finite"),
    "Tdr": ("N m", "driving torque fluctuation (scaled by f0)", "finite"),
    "Tlr": ("N m", "load torque fluctuation (scaled by f0)", "finite"),
    "z1": ("-", "number of teeth of the driving gear", "int>=1"),
    "z2": ("-", "number of teeth of the driven gear", "int>=1"),
    "module": ("m", "module (informational; does not enter the model)", "pos"),
    "b": ("m", "half backlash (dead-zone half-width)", "nonneg"),
    "bc": ("m", "characteristic length of the nondimensionalisation", "pos"),
    "c0": ("dimensionless", "system damping coefficient (multiplies cm)", "nonneg"),
    "e0": ("dimensionless", "transmission error fluctuation coefficient (multiplies er)",
           "nonneg"),
    "f0": ("dimensionless", "excitation fluctuation coefficient (multiplies Tdr, Tlr)",
           "nonneg"),
    "phd": ("rad", "phase of the driving torque fluctuation", "finite"),
    "phl": ("rad", "phase of the load torque fluctuation", "finite"),
    "phe": ("rad", "phase of the transmission error fluctuation", "finite"),
}

RULE_TEXT = {
    "pos": "a finite number > 0",
    "nonneg": "a finite number >= 0",
    "finite": "a finite number",
    "int>=1": "an integer >= 1",
}


@dataclass(frozen=True)
class GearPair:
    """Two-DOF torsional spur-gear pair with backlash (seed Eq. 3-6), SI units.

    Defaults are seed Table 1 as printed (the torque unit printed as N/m is N m), with the
    choices the seed leaves open: ``b = bc = 1e-5 m``, ``c0 = e0 = f0 = 1`` and zero phases.
    """

    J1: float = 0.05
    J2: float = 0.05
    rb1: float = 0.1
    rb2: float = 0.1
    kt1: float = 4.0e6
    kt2: float = 4.0e6
    ct1: float = 5.0e2
    ct2: float = 5.0e2
    km: float = 5.0e8
    cm: float = 8.0e2
    em: float = 2.0e-5
    er: float = 3.0e-5
    Tdm: float = 100.0
    Tlm: float = 100.0
    Tdr: float = 300.0
    Tlr: float = 300.0
    z1: int = 20
    z2: int = 20
    module: float = 0.01
    b: float = 1.0e-5
    bc: float = 1.0e-5
    c0: float = 1.0
    e0: float = 1.0
    f0: float = 1.0
    phd: float = 0.0
    phl: float = 0.0
    phe: float = 0.0

    def __post_init__(self) -> None:
        for f in fields(self):
            object.__setattr__(self, f.name, _check(f.name, getattr(self, f.name)))

    # -- construction helpers -----------------------------------------------------------------
    def replace(self, **changes: Any) -> GearPair:
        unknown = sorted(set(changes) - set(PARAMETERS))
        if unknown:
            raise ConfigError(
                f"{unknown[0]}: unknown gear parameter (known: {', '.join(PARAMETERS)})"
            )
        return dataclasses.replace(self, **changes)

    def as_dict(self) -> dict[str, float | int]:
        return {f.name: getattr(self, f.name) for f in fields(self)}

    # -- derived scales -------------------------------------------------------------------------
    @property
    def w0(self) -> float:
        """Reference frequency ``w0 = sqrt(kt1/J1)/4`` in rad/s (seed, after Eq. 6)."""
        return math.sqrt(self.kt1 / self.J1) / 4.0

    @property
    def has_torque_fluctuation(self) -> bool:
        return self.f0 != 0.0 and (self.Tdr != 0.0 or self.Tlr != 0.0)

    @property
    def teeth_lcm(self) -> int:
        return math.lcm(self.z1, self.z2)

    def base_per_omega(self) -> float:
        """``W / omega``: the base frequency ``W`` of the system per rotational ``omega = w1/w0``.

        With torque fluctuation the base is the common fundamental of ``w1`` and ``w2``,
        ``W = z1 omega / lcm(z1, z2)`` (``= omega`` for ``z1 = z2``) and the mesh is its
        ``lcm(z1, z2)``-th harmonic; without it the mesh frequency ``z1 omega`` itself is the
        base.
        """
        return self.z1 / self.teeth_lcm if self.has_torque_fluctuation else float(self.z1)

    def mesh_harmonic(self) -> int:
        """Harmonic of the base frequency ``W`` at which the mesh (transmission error) acts."""
        return self.teeth_lcm if self.has_torque_fluctuation else 1

    def dimensionless(self) -> dict[str, float]:
        """The coefficients of seed Eq. 8 (corrected), see ``docs/theory.md``."""
        w0 = self.w0
        cmt = self.c0 * self.cm
        return {
            "w0": w0,
            "c11": (self.ct1 + self.rb1**2 * cmt) / (self.J1 * w0),
            "c12": -(self.rb1**2) * cmt / (self.J1 * w0),
            "c21": -(self.rb2**2) * cmt / (self.J2 * w0),
            "c22": (self.ct2 + self.rb2**2 * cmt) / (self.J2 * w0),
            "k11": self.kt1 / (self.J1 * w0**2),
            "k22": self.kt2 / (self.J2 * w0**2),
            "a1": self.rb1**2 * self.km / (self.J1 * w0**2),
            "a2": self.rb2**2 * self.km / (self.J2 * w0**2),
            "torque1": self.rb1 / (self.J1 * self.bc * w0**2),
            "torque2": self.rb2 / (self.J2 * self.bc * w0**2),
            "edamp1": self.rb1**2 * cmt / (self.J1 * w0),
            "edamp2": self.rb2**2 * cmt / (self.J2 * w0),
            "half_gap": self.b / self.bc,
            "E_mean": self.em / self.bc,
            "E_amp": self.e0 * self.er / self.bc,
        }

    def to_system(self) -> GearSystem:
        """Nondimensionalise (seed Eq. 7-8, corrected) to a generic :class:`System`.

        ``x_i = rb_i theta_i / bc``, ``tau = w0 t``; element ``q = x1 - x2`` with offset
        ``E = (em + e0 er sin(z1 omega tau + phe))/bc``; the mesh damping acts on
        ``q' - E'`` so its ``E'`` part is a forcing term with ``omega_power = 1``.
        """
        from geardyn.model.system import Backlash, Forcing, System, TrigTerm

        d = self.dimensionless()
        m = self.mesh_harmonic()
        lcm = self.teeth_lcm
        rotating = self.has_torque_fluctuation
        offset = [TrigTerm(0, cos=d["E_mean"])]
        if d["E_amp"] != 0.0:
            # sin(m W tau + phe) = sin(phe) cos(.) + cos(phe) sin(.)
            offset.append(
                TrigTerm(m, cos=d["E_amp"] * math.sin(self.phe),
                         sin=d["E_amp"] * math.cos(self.phe))
            )
        forcing = [
            Forcing(0, cos=d["torque1"] * self.Tdm, dof=1),
            Forcing(0, cos=-d["torque2"] * self.Tlm, dof=2),
        ]
        if rotating:
            h1, h2 = lcm // self.z1, lcm // self.z2
            a1 = d["torque1"] * self.f0 * self.Tdr
            a2 = -d["torque2"] * self.f0 * self.Tlr
            forcing.append(
                Forcing(h1, cos=a1 * math.sin(self.phd), sin=a1 * math.cos(self.phd), dof=1)
            )
            forcing.append(
                Forcing(h2, cos=a2 * math.sin(self.phl), sin=a2 * math.cos(self.phl), dof=2)
            )
        if d["E_amp"] != 0.0 and (d["edamp1"] != 0.0 or d["edamp2"] != 0.0):
            # dE/dtau = E_amp m W cos(m W tau + phe): mesh damping times it, moved to the right
            rate = d["E_amp"] * m
            cph, sph = math.cos(self.phe), math.sin(self.phe)
            for dof, coef in ((1, d["edamp1"]), (2, -d["edamp2"])):
                forcing.append(
                    Forcing(m, cos=coef * rate * cph, sin=-coef * rate * sph, dof=dof,
                            omega_power=1)
                )
        system = System(
            mass=[[1.0, 0.0], [0.0, 1.0]],
            damping=[[d["c11"], d["c12"]], [d["c21"], d["c22"]]],
            stiffness=[[d["k11"], 0.0], [0.0, d["k22"]]],
            backlash=(
                Backlash(
                    coordinate=[1.0, -1.0],
                    load=[d["a1"], -d["a2"]],
                    stiffness=1.0,
                    half_gap=d["half_gap"],
                    offset=tuple(offset),
                ),
            ),
            forcing=tuple(forcing),
            labels=("x1", "x2"),
            meta={"model": "gear_pair", "gear": self.as_dict(), "scales": d,
                  "mesh_harmonic": m},
        )
        return GearSystem(pair=self, system=system, base_per_omega=self.base_per_omega(),
                          mesh_harmonic=m)


@dataclass(frozen=True)
class GearSystem:
    """A gear pair with its dimensionless system and the map from ``omega`` to ``W``."""

    pair: GearPair
    system: Any  # System (kept Any to avoid an import cycle in annotations)
    base_per_omega: float
    mesh_harmonic: int

    @property
    def frequency(self):
        """The :class:`~geardyn.model.frequency.FrequencyMap` ``omega <-> W`` of this pair."""
        from geardyn.model.frequency import FrequencyMap

        return FrequencyMap(self.base_per_omega, float(self.pair.z1), self.mesh_harmonic)

    def base_frequency(self, omega: float) -> float:
        """``W`` for the rotational frequency ``omega = w1/w0``."""
        return self.frequency.base(omega)

    def omega_from_base(self, W: float) -> float:
        return self.frequency.omega(W)

    def omega_mesh(self, omega: float) -> float:
        """Dimensionless mesh frequency ``we/w0 = z1 omega``."""
        return self.frequency.mesh(omega)

    @property
    def dte_scale(self) -> float:
        """Metres per unit of ``q = x1 - x2`` (``dte_m = bc q``)."""
        return self.pair.bc


def _check(name: str, value: Any) -> float | int:
    unit, _, rule = PARAMETERS[name]
    label = f"GearPair.{name}"
    if rule == "int>=1":
        if isinstance(value, bool):
            raise ConfigError(f"{label}: must be {RULE_TEXT[rule]} (got {value!r})")
        if isinstance(value, float) and value.is_integer():
            value = int(value)
        require(isinstance(value, int), label, RULE_TEXT[rule], value)
        require(value >= 1, label, RULE_TEXT[rule], value)
        return int(value)
    if isinstance(value, bool):
        raise ConfigError(f"{label}: must be {RULE_TEXT[rule]} in {unit} (got {value!r})")
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ConfigError(
            f"{label}: must be {RULE_TEXT[rule]} in {unit} (got {value!r})"
        ) from None
    ok = math.isfinite(v) and (
        (rule == "pos" and v > 0) or (rule == "nonneg" and v >= 0) or rule == "finite"
    )
    require(ok, label, f"{RULE_TEXT[rule]} in {unit}", value)
    return v


PRESETS: dict[str, dict[str, float | int]] = {
    # seed Table 1 exactly as printed, with the defaults of GearPair for what it leaves open
    "table1": {},
    # Table 1 with the choices under which the seed's qualitative phenomena appear
    # (docs/reproduction.md): a half backlash of 2 bc puts the static state inside the gap
    # (the shaft springs carry the mean torques), so contact stiffens the response (hardening,
    # jumps, no contact -> single-sided -> double-sided impacts); shaft damping 25x smaller
    # than printed, so that the mesh damping scaled by c0 matters; e0 = 0.3 and no torque
    # fluctuation (the mesh frequency is the base).
    "paper": {"b": 2.0e-5, "ct1": 20.0, "ct2": 20.0, "e0": 0.3, "f0": 0.0},
}


def preset(name: str) -> GearPair:
    """A named parameter set (``table1``: seed Table 1 as printed; ``paper``: Table 1 with
    ``b = 2e-5 m``, ``ct1 = ct2 = 20 N m s/rad``, ``e0 = 0.3``, ``f0 = 0``)."""
    if name not in PRESETS:
        raise ConfigError(f"preset: must be one of {', '.join(PRESETS)} (got {name!r})")
    return GearPair(**PRESETS[name])
