"""The parameter a study varies: a gear parameter (SI units), ``omega``, or a key path of a
generic system's config (``system.forcing[2].cos``), and the systems it builds.

One abstraction for every study that varies something: bifurcation diagrams sweep it,
amplitude-frequency studies continue in it (``frc --param``) or draw one curve per value
(``frc --family``), two-parameter maps span it. ``build(value)`` gives ``(System, W)``;
:func:`variant` gives the system (and its ``omega <-> W`` map) with several values set.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from geardyn.errors import ConfigError, require
from geardyn.model.system import System


@dataclass(frozen=True)
class GearParameter:
    """A :class:`~geardyn.model.params.GearPair` field (SI units) or ``omega`` (``w1/w0``).

    ``omega`` is the fixed rotational frequency when another field is swept.
    """

    pair: Any  # GearPair
    name: str
    omega: float | None = None

    def __post_init__(self) -> None:
        from geardyn.model.params import PARAMETERS

        name = self.name.removeprefix("gear.")
        object.__setattr__(self, "name", name)
        if name != "omega" and name not in PARAMETERS:
            raise ConfigError(f"--param: {name!r} is not a gear parameter (known: omega, "
                              f"{', '.join(PARAMETERS)})")
        if name != "omega":
            _fixed_omega(self.omega, name)

    def build(self, value: float) -> tuple[System, float]:
        """``(system, W)`` at ``value``."""
        if self.name == "omega":
            require(math.isfinite(value) and value > 0, "omega", "a finite number > 0", value)
            gs = self.pair.to_system()
            return gs.system, gs.base_frequency(float(value))
        gs = self.pair.replace(**{self.name: _typed(self.name, value)}).to_system()
        return gs.system, gs.base_frequency(float(self.omega))

    @property
    def unit(self) -> str:
        from geardyn.model.params import PARAMETERS

        if self.name == "omega":
            return "dimensionless"
        return PARAMETERS[self.name][0].replace("-", "count")

    @property
    def label(self) -> str:
        if self.name == "omega":
            return "omega = w1/w0 [dimensionless]"
        return f"{self.name} [{self.unit}]"

    def identity(self) -> dict[str, Any]:
        return {"kind": "gear", "name": self.name, "omega": self.omega,
                "gear": self.pair.as_dict()}


@dataclass(frozen=True)
class SystemParameter:
    """The base frequency ``W`` (``name = "omega"``) of a generic :class:`System`, or a config
    key path (``system.damping[1][1]``) of the resolved config ``document`` at fixed ``W``."""

    name: str
    system: System | None = None
    document: Mapping[str, Any] | None = None
    omega: float | None = None

    def __post_init__(self) -> None:
        if self.name in ("omega", "W"):
            object.__setattr__(self, "name", "omega")
            require(self.system is not None or self.document is not None, "system",
                    "given to sweep omega", None)
        else:
            if self.document is None:
                raise ConfigError(f"--param {self.name}: a key path needs a config document "
                                  f"(use --config with a [system])")
            if not self.name.startswith("system."):
                raise ConfigError(f"--param: {self.name!r} is not omega or a key path of the "
                                  f"[system] (e.g. system.damping[1][1])")
            _fixed_omega(self.omega, self.name)

    def _system(self, sets: Mapping[str, Any] | None = None) -> System:
        if self.document is None:
            return self.system  # type: ignore[return-value]
        from geardyn.io.config import resolve

        return resolve(document=self.document, sets=dict(sets or {}), source="config").system

    def build(self, value: float) -> tuple[System, float]:
        if self.name == "omega":
            require(math.isfinite(value) and value > 0, "omega", "a finite number > 0", value)
            return self._system(), float(value)
        return self._system({self.name: float(value)}), float(self.omega)  # type: ignore[arg-type]

    @property
    def unit(self) -> str:
        return "dimensionless"

    @property
    def label(self) -> str:
        return "W [dimensionless]" if self.name == "omega" else f"{self.name} [dimensionless]"

    def identity(self) -> dict[str, Any]:
        from geardyn.io.store import to_jsonable

        if self.document is not None:
            body: Any = to_jsonable(dict(self.document))
        else:
            s = self.system
            body = {"mass": s.mass, "damping": s.damping, "stiffness": s.stiffness,
                    "backlash": [e.__dict__ for e in s.backlash],
                    "forcing": [f.__dict__ for f in s.forcing]}
        return {"kind": "system", "name": self.name, "omega": self.omega,
                "system": to_jsonable(body)}


def _fixed_omega(omega: float | None, name: str) -> None:
    if omega is None:
        raise ConfigError(f"--omega: required when sweeping {name} (the fixed frequency)")
    require(math.isfinite(omega) and omega > 0, "--omega", "a finite number > 0", omega)


def _typed(name: str, value: float) -> float | int:
    from geardyn.model.params import PARAMETERS

    if PARAMETERS[name][2] == "int>=1":
        if not float(value).is_integer():
            raise ConfigError(f"{name}: must be an integer (got {value!r}); sweep integer "
                              f"parameters over integer values")
        return int(value)
    return float(value)


def parameter(target: Any, name: str, omega: float | None = None) -> GearParameter | \
        SystemParameter:
    """The swept parameter ``name`` of ``target``: a :class:`GearPair`, a
    :class:`GearSystem`, a :class:`System` or a :class:`~geardyn.io.config.Problem`."""
    from geardyn.model.params import GearPair, GearSystem

    if isinstance(target, GearParameter | SystemParameter):
        return target
    if isinstance(target, GearSystem):
        target = target.pair
    if isinstance(target, GearPair):
        return GearParameter(target, name, omega)
    if isinstance(target, System):
        return SystemParameter(name, system=target, omega=omega)
    gear = getattr(target, "gear", None)
    if gear is not None:  # a resolved Problem of a gear pair
        return GearParameter(gear.pair, name, omega)
    system = getattr(target, "system", None)
    if isinstance(system, System):
        doc = getattr(target, "document", None)
        if name in ("omega", "W"):
            return SystemParameter("omega", system=system)
        return SystemParameter(name, document=doc, omega=omega)
    raise ConfigError(f"bifurcation: cannot sweep a {type(target).__name__} (give a GearPair, "
                      f"System or Problem)")


def is_gear_parameter(name: str) -> bool:
    from geardyn.model.params import PARAMETERS

    return name.removeprefix("gear.") in PARAMETERS


def variant(problem: Any, values: Mapping[str, float], *, linear: bool = False
            ) -> tuple[System, Any]:
    """``(system, frequency map)`` of ``problem`` (a resolved
    :class:`~geardyn.io.config.Problem`) with ``values`` set: gear parameters by name (SI
    units) for a gear pair, config key paths (``system.damping[1][1]``) for a generic system.
    ``linear`` removes the backlash (``b = 0``: every element always in contact)."""
    from geardyn.model.frequency import IDENTITY

    if problem.gear is not None:
        changes = {}
        for name, value in values.items():
            key = name.removeprefix("gear.")
            if not is_gear_parameter(key):
                from geardyn.model.params import PARAMETERS

                raise ConfigError(f"{name}: unknown gear parameter (known: "
                                  f"{', '.join(PARAMETERS)})")
            changes[key] = _typed(key, value)
        if linear:
            changes["b"] = 0.0
        gs = problem.gear.pair.replace(**changes).to_system()
        return gs.system, gs.frequency
    if values:
        for name in values:
            if not name.startswith("system."):
                raise ConfigError(f"{name}: a generic [system] takes config key paths (e.g. "
                                  f"system.forcing[1].cos), not gear parameters")
        from geardyn.io.config import resolve

        system = resolve(document=problem.document,
                         sets={k: float(v) for k, v in values.items()},
                         source="config").system
    else:
        system = problem.system
    return (system.with_half_gaps(0.0) if linear else system), IDENTITY


def builder(problem: Any, name: str, fixed: Mapping[str, float] | None = None, *,
            linear: bool = False):
    """``value -> System``: what ``variant(problem, {**fixed, name: value}, linear=linear)[0]``
    gives, built fast for
    the many values a continuation in ``name`` visits. A gear pair is rebuilt from its
    fields; a key path of a generic system that names a number of the system (an entry of
    ``mass``/``damping``/``stiffness``, of a backlash element's ``coordinate``/``load``, its
    ``stiffness``/``half_gap``, an ``offset``/``stiffness_variation`` or ``forcing`` term's
    ``cos``/``sin``) is written into the resolved system directly (the number the config
    resolution would put there; the system validates it), any other path resolves the
    config (the validated route, 1 ms a value)."""
    fixed = dict(fixed or {})

    def slow(value: float) -> System:
        return variant(problem, {**fixed, name: value}, linear=linear)[0]

    if problem.gear is not None or not name.startswith("system."):
        return slow
    from geardyn.io.config import _parse_path

    path = _parse_path(name, f"--param {name}")[1:]
    patch = _patcher(variant(problem, fixed, linear=linear)[0], path)
    if patch is None or (linear and path[0] == "backlash"):
        return slow  # (b = 0 is imposed after the values: patch nothing it would undo)
    return patch


def _patcher(system: System, path: tuple):
    """``value -> System`` writing ``value`` at ``path`` (0-based indices) of ``system``, or
    ``None`` when the path is not one :func:`builder` knows."""
    import dataclasses

    import numpy as np

    def entry(array, index):
        def put(value):
            a = np.array(array, dtype=float)
            a[index] = float(value)
            a.setflags(write=False)
            return a
        return put

    def with_(**changes):
        # the validated system with fields replaced by values validated on their own (a
        # Forcing or Backlash validates itself; a damping or stiffness entry changes no
        # shape, the only rule System checks for them): System's own checks (symmetric,
        # positive definite mass, ...) need not run again for every value
        new = object.__new__(type(system))
        for f in dataclasses.fields(system):
            object.__setattr__(new, f.name, changes.get(f.name, getattr(system, f.name)))
        return new

    head = path[0] if path else None
    try:
        if head == "mass" and len(path) == 3:
            put = entry(system.mass, (path[1], path[2]))
            return lambda v: dataclasses.replace(system, mass=put(v))
        if head in ("damping", "stiffness") and len(path) == 3:
            put = entry(getattr(system, head), (path[1], path[2]))
            return lambda v: with_(**{head: put(v)})
        if head == "forcing" and len(path) == 3 and path[2] in ("cos", "sin"):
            f = system.forcing[path[1]]

            def forcing(v):
                terms = list(system.forcing)
                terms[path[1]] = dataclasses.replace(f, **{path[2]: float(v)})
                return with_(forcing=tuple(terms))
            return forcing
        if head == "backlash" and len(path) >= 3:
            e = system.backlash[path[1]]
            field_ = path[2]
            if field_ in ("stiffness", "half_gap") and len(path) == 3:
                new = lambda v: dataclasses.replace(e, **{field_: float(v)})  # noqa: E731
            elif field_ in ("coordinate", "load") and len(path) == 4:
                put = entry(getattr(e, field_), path[3])
                new = lambda v: dataclasses.replace(e, **{field_: put(v)})  # noqa: E731
            elif (field_ in ("offset", "stiffness_variation") and len(path) == 5
                  and path[4] in ("cos", "sin")):
                t = getattr(e, field_)[path[3]]

                def new(v):
                    terms = list(getattr(e, field_))
                    terms[path[3]] = dataclasses.replace(t, **{path[4]: float(v)})
                    return dataclasses.replace(e, **{field_: tuple(terms)})
            else:
                return None

            def element(v):
                elements = list(system.backlash)
                elements[path[1]] = new(v)
                return with_(backlash=tuple(elements))
            return element
    except (IndexError, TypeError):
        return None
    return None


def _leaves(system: System) -> tuple[tuple, Any]:
    """``(structure, numbers)`` of a system: what must match, and every number in order."""
    import numpy as np

    nums = [np.ravel(system.damping), np.ravel(system.stiffness)]
    shape: list = [system.mass.tobytes(), system.labels, system.damping.shape]
    for e in system.backlash:
        nums += [e.coordinate, e.load, [e.stiffness, e.half_gap]]
        nums += [[t.cos, t.sin] for t in e.offset + e.stiffness_variation]
        shape.append((e.coordinate.size, tuple(t.harmonic for t in e.offset),
                      tuple(t.harmonic for t in e.stiffness_variation)))
    nums += [[f.cos, f.sin] for f in system.forcing]
    shape.append(tuple((f.harmonic, f.dof, f.omega_power) for f in system.forcing))
    return tuple(shape), np.concatenate([np.ravel(np.asarray(a, dtype=float)) for a in nums])


def _rebuilder(template: System, moving: Any):
    """``numbers -> System``: the system of ``template``'s structure with the numbers of
    :func:`_leaves`. Only the parts whose numbers move with the parameter (``moving``, per
    number) are rebuilt, and those validate themselves (an element's half gap >= 0, ...);
    damping and stiffness keep their shapes (System's only rule for them), the mass and
    every other part are the template's (validated)."""
    import dataclasses

    import numpy as np

    from geardyn.model.system import Backlash, Forcing, TrigTerm

    n = template.n_dof
    parts: list[tuple[str, int, slice]] = []  # (what, index, slice of the numbers)
    k = 0
    for name in ("damping", "stiffness"):
        parts.append((name, 0, slice(k, k + n * n)))
        k += n * n
    for i, e in enumerate(template.backlash):
        m = 2 * n + 2 + 2 * len(e.offset + e.stiffness_variation)
        parts.append(("backlash", i, slice(k, k + m)))
        k += m
    for i, _ in enumerate(template.forcing):
        parts.append(("forcing", i, slice(k, k + 2)))
        k += 2
    live = [(what, i, sl) for what, i, sl in parts if np.any(moving[sl])]
    fields = [f.name for f in dataclasses.fields(template)]

    def element(e, v):
        terms = [TrigTerm(t.harmonic, float(v[2 * n + 2 + 2 * j]), float(v[2 * n + 3 + 2 * j]))
                 for j, t in enumerate(e.offset + e.stiffness_variation)]
        return Backlash(v[:n].copy(), v[n:2 * n].copy(), float(v[2 * n]), float(v[2 * n + 1]),
                        tuple(terms[len(e.offset):]), tuple(terms[:len(e.offset)]))

    def rebuild(x: Any) -> System:
        changes: dict[str, Any] = {}
        elements, forcing = list(template.backlash), list(template.forcing)
        for what, i, sl in live:
            v = x[sl]
            if what in ("damping", "stiffness"):
                a = v.reshape(n, n).copy()
                a.setflags(write=False)
                changes[what] = a
            elif what == "backlash":
                elements[i] = element(template.backlash[i], v)
                changes["backlash"] = elements
            else:
                f = template.forcing[i]
                forcing[i] = Forcing(f.harmonic, float(v[0]), float(v[1]), dof=f.dof,
                                     omega_power=f.omega_power)
                changes["forcing"] = forcing
        new = object.__new__(type(template))
        for name in fields:
            value = changes.get(name, getattr(template, name))
            object.__setattr__(new, name, tuple(value) if isinstance(value, list) else value)
        return new

    return rebuild


def affine_builder(build, p_a: float, p_b: float, check=None):
    """``build`` as a linear interpolation between ``build(p_a)`` and ``build(p_b)``, when
    the system is affine in the parameter: the same structure and, at a third value, every
    number on the line to round-off (``c0``, ``e0``, ``f0``, ``Tdm``, ``b`` of a gear pair; not
    ``km``, ``J1``, ``z1``). One interpolation then replaces a nondimensionalisation and a
    validation per value (a continuation in two parameters builds the system at two new
    values per corrector iteration); the systems differ from ``build``'s by round-off.
    ``check(p)`` validates the value (the parameter's own rule: the interpolation would take
    any); the mass must not depend on the parameter. ``None`` when not affine."""
    import numpy as np

    if p_a == p_b:
        return None
    sa, sb = build(p_a), build(p_b)
    p_c = p_a + 0.371 * (p_b - p_a)
    (ka, xa), (kb, xb), (kc, xc) = _leaves(sa), _leaves(sb), _leaves(build(p_c))
    if not ka == kb == kc:
        return None
    slope = (xb - xa) / (p_b - p_a)
    if np.max(np.abs(xa + (p_c - p_a) * slope - xc) - 1e-12 * (1.0 + np.abs(xc))) > 0:
        return None

    rebuild = _rebuilder(sa, slope != 0.0)

    def interpolated(p: float) -> System:
        if check is not None:
            check(p)
        return rebuild(xa + (float(p) - p_a) * slope)

    return interpolated


def unit_of(problem: Any, name: str) -> str:
    """The unit of parameter ``name`` (``dimensionless`` for omega and key paths)."""
    if problem.gear is not None and is_gear_parameter(name):
        from geardyn.model.params import PARAMETERS

        return PARAMETERS[name.removeprefix("gear.")][0]
    return "dimensionless"


__all__ = ["GearParameter", "SystemParameter", "affine_builder", "builder",
           "is_gear_parameter", "parameter", "unit_of", "variant"]
