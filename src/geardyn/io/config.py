"""TOML configuration files, ``--set`` overrides and their resolution to a :class:`Problem`.

A config describes *either* a gear pair (``preset`` and/or a ``[gear]`` table of
:class:`~geardyn.model.params.GearPair` fields in SI units) *or* a generic dimensionless
``[system]`` (:class:`~geardyn.model.system.System`), plus ``[solver]`` settings::

    preset = "table1"             # optional: the [gear] table starts from this parameter set
    [gear]                        # any GearPair field, SI units (see geardyn.model.params)
    f0 = 0.0
    [solver]
    harmonics = 15                # default: default_harmonics()
    method = "exact"              # or "aft"

    [system]                      # dimensionless:
    # M x'' + C x' + K x + sum_e load_e k_e(tau) g(w_e.x - E_e(tau)) = F(tau)
    mass = [[1.0]]                # n x n
    damping = [[0.1]]
    stiffness = [[0.0]]
    [[system.backlash]]           # one table per dead-zone element
    coordinate = [1.0]            # w: q = w . x
    load = [1.0]                  # the element's force acts on the DOFs along this vector
    stiffness = 1.0               # k0
    half_gap = 1.0                # b
    stiffness_variation = [{harmonic = 1, cos = 0.2, sin = 0.0}]
    offset = [{harmonic = 0, cos = 0.0}]
    [[system.forcing]]            # F_dof(tau) += W**omega_power (cos cos(hW tau) + sin sin(hW tau))
    dof = 1                       # 1-based
    harmonic = 0
    cos = 0.1
    sin = 0.0
    omega_power = 0

Validation is two-staged: pydantic (strict types, ranges, unknown keys rejected) and then
the cross-field rules (matrix shapes, symmetric positive-definite mass, DOF indices); the
gear pair is finally validated by :class:`GearPair` itself. Every failure is one
:class:`~geardyn.errors.ConfigError` line naming the origin (the file, or the ``--set`` /
command-line option that introduced the value), the key path with 1-based list indices
(``system.backlash[1].half_gap``), the rule and the value.

Precedence: ``--set`` (and the solver options of the command line) over the config file
over the preset.
"""

from __future__ import annotations

import copy
import difflib
import math
import re
import tomllib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, NoReturn, get_args

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, create_model

from geardyn.errors import ConfigError
from geardyn.harmonic.basis import HARMONICS_PER_EXCITATION
from geardyn.model.params import PARAMETERS, PRESETS, RULE_TEXT, GearPair, GearSystem
from geardyn.model.params import preset as gear_preset
from geardyn.model.system import Backlash, Forcing, System, TrigTerm

#: sanity limit on the harmonic count: the Newton Jacobian has ``(n (2N+1))**2`` entries
MAX_HARMONICS = 2048
#: minimum default waveform samples per period
DEFAULT_SAMPLES = 1024
#: sanity limit on sample counts (waveform and AFT samples)
MAX_SAMPLES = 2**20
#: highest harmonic a forcing/offset/stiffness term may name
MAX_TERM_HARMONIC = MAX_HARMONICS


# -- schema -------------------------------------------------------------------------------------


class _Section(BaseModel):
    # strict: TOML is typed, so "3" is not 3 and 2.0 is not a tooth count; ints are still
    # accepted where floats are expected. allow_inf_nan=False makes every float finite.
    model_config = ConfigDict(extra="forbid", strict=True, allow_inf_nan=False, frozen=True)


def _gear_field(name: str) -> tuple[Any, Any]:
    unit, description, rule = PARAMETERS[name]
    doc = f"{description} [{unit}]; {RULE_TEXT[rule]}"
    if rule == "int>=1":
        return (int | None, Field(None, ge=1, description=doc))
    bounds = {"pos": {"gt": 0.0}, "nonneg": {"ge": 0.0}, "finite": {}}[rule]
    return (float | None, Field(None, description=doc, **bounds))


#: ``[gear]``: every :class:`GearPair` field, generated from ``PARAMETERS`` (one source of truth
#: for names, units and rules); unset fields keep the preset's value.
GearSection = create_model(
    "GearSection",
    __base__=_Section,
    __doc__="Dimensional gear-pair parameters (SI units); unset fields come from the preset.",
    **{name: _gear_field(name) for name in PARAMETERS},
)


class SolverSection(_Section):
    """``[solver]``: harmonic-balance and output settings."""

    harmonics: int | None = Field(
        None, ge=1, le=MAX_HARMONICS,
        description="number N of harmonics of the basis frequency W/subharmonic kept per DOF "
        "(default: default_harmonics(): 15 per mesh harmonic for a gear pair, 15 times the "
        "highest excitation harmonic for a generic system)",
    )
    method: Literal["exact", "aft"] = Field(
        "exact",
        description="dead-zone force projection: 'exact' (piecewise-exact integration) or "
        "'aft' (alternating frequency-time, FFT)",
    )
    tol: float = Field(
        1e-10, gt=0.0, lt=1.0,
        description="Newton convergence: max|R| <= tol * (largest forcing/linear force)",
    )
    max_iterations: int = Field(60, ge=1, le=100_000, description="Newton iterations")
    max_halvings: int = Field(30, ge=1, le=200,
                              description="step halvings of the Newton line search")
    aft_samples: int | None = Field(
        None, ge=3, le=MAX_SAMPLES,
        description="time samples per period for method 'aft' (default: from the harmonics)",
    )
    samples: int | None = Field(
        None, ge=8, le=MAX_SAMPLES,
        description="waveform samples per solution period in the output (default: "
        "default_samples(): 1024, more when many harmonics need resolving)",
    )
    subharmonic: int = Field(
        1, ge=1, le=16,
        description="period of the sought solution in base periods (2: period-2 orbit)",
    )
    solver: Literal["hb", "shooting"] = Field(
        "hb",
        description="periodic solver of solve and frc: 'hb' (incremental harmonic balance with "
        "the dead-zone projection 'method') or 'shooting' (Newton on the exact Poincare map of "
        "the event-driven exact integrator; needs time-invariant element stiffness)",
    )


class TermSection(_Section):
    """One harmonic ``cos*cos(h W tau) + sin*sin(h W tau)`` (dimensionless)."""

    harmonic: int = Field(ge=0, le=MAX_TERM_HARMONIC, description="harmonic h of W")
    cos: float = Field(0.0, description="cosine amplitude")
    sin: float = Field(0.0, description="sine amplitude")


class VariationSection(TermSection):
    """A stiffness-variation harmonic (relative to k0); the mean belongs in ``stiffness``."""

    harmonic: int = Field(ge=1, le=MAX_TERM_HARMONIC,
                          description="harmonic h >= 1 of W (put the mean into stiffness)")


class BacklashSection(_Section):
    """``[[system.backlash]]``: one dead-zone element ``load k(tau) g(w.x - E(tau))``."""

    coordinate: list[float] = Field(min_length=1,
                                    description="w (length n): element coordinate q = w . x")
    load: list[float] = Field(min_length=1,
                              description="length-n vector along which the force acts")
    stiffness: float = Field(1.0, ge=0.0, description="mean element stiffness k0 >= 0")
    half_gap: float = Field(0.0, ge=0.0,
                            description="dead-zone half-width b >= 0 (0: linear element)")
    stiffness_variation: list[VariationSection] = Field(
        default_factory=list,
        description="k(tau) = k0 (1 + sum cos cos(hW tau) + sin sin(hW tau))",
    )
    offset: list[TermSection] = Field(default_factory=list,
                                      description="E(tau): the dead zone acts on q - E(tau)")


class ForcingSection(_Section):
    """``[[system.forcing]]``: ``F_dof += W**omega_power (cos cos(hW tau) + sin sin(hW tau))``."""

    dof: int = Field(ge=1, description="DOF index, 1-based")
    harmonic: int = Field(0, ge=0, le=MAX_TERM_HARMONIC, description="harmonic h of W")
    cos: float = Field(0.0, description="cosine amplitude")
    sin: float = Field(0.0, description="sine amplitude")
    omega_power: int = Field(0, ge=0, le=8, description="amplitude scales with W**omega_power")


class SystemSection(_Section):
    """``[system]``: the generic dimensionless system (see the module docstring)."""

    mass: list[list[float]] = Field(description="n x n mass matrix M, symmetric positive "
                                    "definite")
    damping: list[list[float]] | None = Field(None, description="n x n damping C (default 0)")
    stiffness: list[list[float]] | None = Field(None,
                                                description="n x n stiffness K (default 0)")
    backlash: list[BacklashSection] = Field(default_factory=list,
                                            description="dead-zone elements")
    forcing: list[ForcingSection] = Field(default_factory=list, description="forcing terms")


class ConfigFile(_Section):
    """The whole config document."""

    preset: str | None = Field(
        None, description=f"gear parameter set the [gear] table starts from "
        f"({', '.join(PRESETS)}; default: the GearPair defaults, i.e. table1)",
    )
    gear: GearSection | None = Field(None, description="gear-pair parameters, SI units")
    solver: SolverSection = Field(default_factory=SolverSection, description="solver settings")
    system: SystemSection | None = Field(None, description="generic dimensionless system")


# -- the resolved problem -------------------------------------------------------------------------


def default_harmonics(system: System, gear: GearSystem | None = None,
                      subharmonic: int = 1) -> int:
    """The default harmonic count: :func:`geardyn.harmonic.basis.default_harmonics` (15 per
    harmonic of the fastest excitation: the mesh of a gear pair), the rule the library uses
    too. ``gear`` is accepted for compatibility; its mesh harmonic is in ``system.meta``."""
    from geardyn.harmonic.basis import default_harmonics as rule

    return rule(system, subharmonic)


def default_samples(n_harmonics: int) -> int:
    """Default waveform samples per period: 1024, or the power of two >= 8 per top harmonic.

    At least 1024 (the output contract); with many harmonics (a gear pair with torque
    fluctuation: the mesh at the 20th harmonic) about 8 samples per period of the highest
    harmonic keep the plotted waveform smooth.
    """
    return max(DEFAULT_SAMPLES, 1 << (8 * n_harmonics - 1).bit_length())


@dataclass(frozen=True)
class Problem:
    """What to solve: a gear pair (``gear`` set) or a generic ``system``, and the solver settings.

    ``document`` is the fully resolved config (every gear parameter, or the complete
    ``[system]``, and ``[solver]`` with the harmonic and sample counts filled in): as TOML
    (:meth:`to_toml`) it reproduces this problem. ``sources`` lists where the input came
    from, lowest precedence first.
    """

    system: System
    solver: SolverSection
    document: dict[str, Any]
    gear: GearSystem | None = None
    preset: str | None = None
    sources: tuple[str, ...] = ()
    n_harmonics: int = field(default=0)
    samples: int = field(default=DEFAULT_SAMPLES)  # waveform samples per period

    @property
    def is_gear_pair(self) -> bool:
        return self.gear is not None

    @property
    def model(self) -> str:
        return "gear_pair" if self.is_gear_pair else "system"

    @property
    def pair(self) -> GearPair | None:
        return self.gear.pair if self.gear is not None else None

    @property
    def frequency(self) -> Any:
        """The :class:`~geardyn.model.frequency.FrequencyMap` ``omega <-> W``."""
        from geardyn.model.frequency import IDENTITY

        return self.gear.frequency if self.gear is not None else IDENTITY

    def base_frequency(self, omega: float) -> float:
        """``W`` for the command-line ``--omega``: ``w1/w0`` of a gear pair, ``W`` itself else."""
        return self.frequency.base(omega)

    def omega_mesh(self, omega: float) -> float | None:
        """Dimensionless mesh frequency ``z1 omega`` of a gear pair; ``None`` for a system."""
        return self.frequency.mesh(omega)

    def hb_options(self) -> Any:
        """:class:`~geardyn.harmonic.newton.HBOptions` from the solver settings."""
        from geardyn.harmonic.newton import HBOptions

        s = self.solver
        return HBOptions(tol=s.tol, max_iterations=s.max_iterations, method=s.method,
                         aft_samples=s.aft_samples, max_halvings=s.max_halvings)

    def basis(self) -> Any:
        """:class:`~geardyn.harmonic.basis.HarmonicBasis` of ``n_harmonics`` and the subharmonic."""
        from geardyn.harmonic.basis import HarmonicBasis

        return HarmonicBasis(self.n_harmonics, self.solver.subharmonic)

    def parameters(self) -> dict[str, Any]:
        """Every model parameter, JSON-ready (gear: SI values; system: the ``[system]`` table)."""
        if self.gear is not None:
            return {"model": self.model, "preset": self.preset, "gear": self.gear.pair.as_dict()}
        return {"model": self.model, "system": copy.deepcopy(self.document["system"])}

    def solver_settings(self) -> dict[str, Any]:
        return copy.deepcopy(self.document["solver"])

    def to_toml(self) -> str:
        """The resolved config as TOML (loads back to an equal problem)."""
        import tomli_w

        return tomli_w.dumps(self.document)

    def omega_meaning(self) -> str:
        return self.frequency.meaning()

    def with_preset(self, preset: str | None) -> Problem:
        """This problem, naming ``preset`` as its origin (titles and provenance)."""
        import dataclasses

        return dataclasses.replace(self, preset=preset)

    def describe(self) -> str:
        """Multi-line summary: parameters, scales, frequency mapping, solver and the System."""
        lines = [f"source: {' + '.join(self.sources) if self.sources else 'defaults'}"]
        if self.gear is not None:
            pair = self.gear.pair
            origin = self.preset or "none: GearPair defaults"
            lines.append(f"gear pair (SI units; preset {origin}):")
            for name, (unit, description, _) in PARAMETERS.items():
                lines.append(f"  {name:<7}= {getattr(pair, name)!r:<12} {unit:<14}{description}")
            lines.append("dimensionless coefficients (seed Eq. 8, corrected):")
            for name, value in pair.dimensionless().items():
                lines.append(f"  {name:<9}= {value:.6g}")
            lines += [
                f"reference frequency w0 = sqrt(kt1/J1)/4 = {pair.w0:.6g} rad/s; tau = w0 t",
                f"frequencies: {self.omega_meaning()}",
                f"torque fluctuation: {'yes' if pair.has_torque_fluctuation else 'no'}; "
                f"lcm(z1, z2) = {pair.teeth_lcm}; mesh harmonic of W = {self.gear.mesh_harmonic}",
                f"DTE scale: dte = bc q = {self.gear.dte_scale:.6g} m per unit q",
            ]
        else:
            lines.append(f"frequencies: {self.omega_meaning()}")
        s = self.solver
        lines.append(
            f"solver: {self.n_harmonics} harmonics (default "
            f"{default_harmonics(self.system, self.gear, s.subharmonic)}), method {s.method}, "
            f"tol {s.tol:g}, max_iterations {s.max_iterations}, subharmonic {s.subharmonic}, "
            f"waveform samples {self.samples}"
        )
        lines.append(self.system.describe())
        return "\n".join(lines)


# -- loading -------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Override:
    """A value put into the config document at ``path`` by the command line."""

    path: tuple[str | int, ...]  # 0-based list indices, like pydantic's error locations
    value: Any
    origin: str  # e.g. "--set km=6e8"


def load_document(path: str | Path) -> dict[str, Any]:
    """Parse a TOML file to a dict; unreadable or malformed files raise :class:`ConfigError`."""
    p = Path(path)
    name = _printable(str(p))
    try:
        data = p.read_bytes()
    except ValueError:  # e.g. an embedded NUL byte
        raise ConfigError(f"{name}: not a valid file name") from None
    except FileNotFoundError:
        raise ConfigError(f"{name}: config file not found") from None
    except IsADirectoryError:
        raise ConfigError(f"{name}: config path is a directory, not a TOML file") from None
    except OSError as exc:
        raise ConfigError(f"{name}: cannot read config file ({exc.strerror or exc})") from None
    try:
        return tomllib.loads(data.decode("utf-8"))
    except UnicodeDecodeError:
        raise ConfigError(f"{name}: not a UTF-8 text file") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{name}: invalid TOML: {_one_line(str(exc))}") from None


def load_config(path: str | Path, **kwargs: Any) -> Problem:
    """Resolve the config file ``path`` alone (see :func:`resolve` for the keywords)."""
    return resolve(config=path, **kwargs)


def loads_config(text: str, *, source: str = "<string>", **kwargs: Any) -> Problem:
    """Resolve config TOML ``text`` (tests, notebooks); errors name ``source``."""
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{source}: invalid TOML: {_one_line(str(exc))}") from None
    return resolve(document=doc, source=source, **kwargs)


_PATH_SEGMENT = re.compile(r"([A-Za-z_][A-Za-z0-9_]*)((?:\[\d+\])*)$")


def parse_set(items: Sequence[str]) -> dict[str, Any]:
    """Parse ``--set NAME=VALUE`` items to ``{NAME: value}`` (later items win).

    ``NAME`` is a :class:`GearPair` field (``km``, ``z1``; value a number in SI units) or a
    dotted key path into the config (``solver.tol``, ``system.backlash[1].half_gap``; value a
    TOML literal, bare words taken as strings). Unknown names and malformed numbers raise
    :class:`ConfigError`; ranges are checked when the problem is resolved.
    """
    return {o.origin_name: o.value for o in _parse_sets(items)}


@dataclass(frozen=True)
class _SetItem(Override):
    origin_name: str = ""


def _parse_sets(items: Sequence[str]) -> list[_SetItem]:
    out = []
    for item in items:
        origin = f"--set {_printable(item)}"
        name, sep, text = item.partition("=")
        name = name.strip()
        if not sep or not name:
            raise ConfigError(f"{origin}: must be NAME=VALUE (e.g. --set km=6e8)")
        path = _set_path(name, origin)
        value = _parse_number(name, text, origin) if path[0] == "gear" and len(path) == 2 \
            and "." not in name else _parse_literal(text)
        out.append(_SetItem(path=path, value=value, origin=origin, origin_name=name))
    return out


def _set_path(name: str, origin: str) -> tuple[str | int, ...]:
    """Key path of a ``--set`` name: a bare gear field, or a dotted path into the config."""
    if "." in name or "[" in name:
        return _parse_path(name, origin)
    return ("gear", _gear_name(name, origin))


def _gear_name(name: str, origin: str) -> str:
    if name in PARAMETERS:
        return name
    folded = {k.lower(): k for k in PARAMETERS}
    guess = folded.get(name.lower()) or next(
        iter(difflib.get_close_matches(name, list(PARAMETERS), n=1)), None)
    hint = f"did you mean {guess}? " if guess else ""
    raise ConfigError(
        f"{origin}: {name!r} is not a gear parameter ({hint}known: {', '.join(PARAMETERS)}; "
        f"use a dotted path such as solver.tol for other keys)"
    )


def _parse_number(name: str, text: str, origin: str) -> float | int:
    unit, _, rule = PARAMETERS[name]
    t = text.strip()
    try:
        value: float | int = int(t) if re.fullmatch(r"[+-]?\d+", t) else float(t)
    except ValueError:
        raise ConfigError(f"{origin}: gear.{name}: must be a number{_in_unit(unit)} "
                          f"(got {_show(text)})") from None
    if not math.isfinite(value):
        raise ConfigError(f"{origin}: gear.{name}: must be a finite number{_in_unit(unit)} "
                          f"(got {_show(text)})")
    if rule == "int>=1" and isinstance(value, float):
        if not value.is_integer():
            raise ConfigError(f"{origin}: gear.{name}: must be {RULE_TEXT[rule]} "
                              f"(got {_show(text)})")
        value = int(value)
    if rule != "int>=1" and isinstance(value, int):
        value = float(value)
    return value


def _parse_path(name: str, origin: str) -> tuple[str | int, ...]:
    path: list[str | int] = []
    for segment in name.split("."):
        m = _PATH_SEGMENT.match(segment)
        if m is None:
            raise ConfigError(f"{origin}: {_show(name)} is not a key path "
                              f"(e.g. system.backlash[1].half_gap)")
        path.append(m.group(1))
        for index in re.findall(r"\[(\d+)\]", m.group(2)):
            if int(index) < 1:
                raise ConfigError(f"{origin}: list indices are 1-based (got [{index}])")
            path.append(int(index) - 1)
    return tuple(path)


def _parse_literal(text: str) -> Any:
    """A TOML value (``1e-8``, ``[[1.0]]``, ``"aft"``); a bare word is taken as a string."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text.strip()


# -- resolution ----------------------------------------------------------------------------------


def resolve(
    *,
    preset: str | None = None,
    config: str | Path | None = None,
    sets: Sequence[str] | Mapping[str, Any] = (),
    solver: Mapping[str, Any] | None = None,
    document: Mapping[str, Any] | None = None,
    source: str | None = None,
) -> Problem:
    """Resolve (preset, config file, ``--set`` list) to a validated :class:`Problem`.

    ``preset``: the command-line ``--preset`` (must agree with a ``preset`` key of the
    file and cannot be combined with ``[system]``). ``config``: a TOML file, or pass an
    already parsed ``document`` (named ``source`` in errors). ``sets``: ``--set`` items
    (strings, or a mapping as returned by :func:`parse_set`). ``solver``: command-line solver
    options (``{"harmonics": 15, "method": "aft", "samples": 4096}``; ``None`` values are
    ignored), taking precedence over ``[solver]``. Any invalid input raises
    :class:`ConfigError`.
    """
    if config is not None and document is not None:
        raise ConfigError("config: give a config file or a parsed document, not both")
    if config is not None:
        doc = load_document(config)
        source = str(config)
    else:
        doc = copy.deepcopy(dict(document or {}))
    label = _printable(source) if source else "command line"
    sources: list[str] = []

    overrides: list[Override] = []
    if preset is not None:
        file_preset = doc.get("preset")
        if file_preset is not None and file_preset != preset:
            raise ConfigError(f"--preset {_printable(preset)}: contradicts preset = "
                              f"{file_preset!r} in {label}")
        if "system" in doc:
            raise ConfigError(f"--preset {_printable(preset)}: cannot be combined with the generic "
                              f"[system] of {label}")
        overrides.append(Override(("preset",), preset, f"--preset {_printable(preset)}"))
    if isinstance(sets, Mapping):
        set_items = []
        for k, v in sets.items():
            origin = f"--set {_printable(f'{k}={v}')}"
            set_items.append(_SetItem(path=_set_path(k, origin), value=v, origin=origin,
                                      origin_name=k))
    else:
        set_items = _parse_sets(list(sets))
    for item in set_items:
        if item.path[0] == "gear" and "system" in doc:
            raise ConfigError(f"{item.origin}: gear parameters do not apply to the generic "
                              f"[system] of {label} (set its keys as system.<key path>)")
    overrides += set_items
    for key, value in (solver or {}).items():
        if value is not None:
            option = f"--{key.replace('_', '-')} {value}"
            overrides.append(Override(("solver", key), value, _printable(option)))

    if "preset" in doc or preset is not None:
        sources.append(f"preset {doc.get('preset', preset)}")
    if source is not None:
        sources.append(label)
    origins: dict[tuple[str | int, ...], str] = {}
    for o in overrides:
        _apply(doc, o)
        origins[o.path] = o.origin
        if o.origin not in sources and not o.origin.startswith("--preset"):
            sources.append(o.origin)

    def fail(path: tuple[str | int, ...], message: str) -> NoReturn:
        raise ConfigError(f"{_origin(path, origins, label)}: {format_path(path)}: {message}")

    try:
        cfg = ConfigFile.model_validate(doc)
    except ValidationError as exc:
        raise ConfigError(_validation_message(exc, origins, label)) from None

    if cfg.system is not None:
        if cfg.preset is not None or cfg.gear is not None:
            fail(("system",), "a config describes either a gear pair (preset/[gear]) or a "
                 "generic [system], not both")
        system, system_doc = _build_system(cfg.system, fail, label)
        gear = None
        resolved: dict[str, Any] = {"system": system_doc}
    else:
        if cfg.preset is not None and cfg.preset not in PRESETS:
            fail(("preset",), f"must be one of {', '.join(PRESETS)} (got {_show(cfg.preset)})")
        gear = _build_gear(cfg, origins, label)
        system = gear.system
        resolved = {"gear": gear.pair.as_dict()}

    settings = cfg.solver
    n_harmonics = settings.harmonics or default_harmonics(system, gear, settings.subharmonic)
    if n_harmonics > MAX_HARMONICS:
        fail(("solver", "harmonics"),
             f"the default {n_harmonics} ({HARMONICS_PER_EXCITATION} per excitation harmonic"
             f"{', mesh harmonic lcm(z1, z2)' if gear is not None else ''}) exceeds the limit "
             f"{MAX_HARMONICS}; set the harmonic count explicitly"
             f"{' or use --set f0=0 (mesh-only excitation)' if gear is not None else ''}")
    solver_doc = settings.model_dump(exclude_none=True)
    samples = settings.samples or default_samples(n_harmonics)
    solver_doc["harmonics"] = n_harmonics
    solver_doc["samples"] = samples
    resolved["solver"] = solver_doc
    return Problem(system=system, solver=settings, document=resolved, gear=gear,
                   preset=cfg.preset, sources=tuple(sources), n_harmonics=n_harmonics,
                   samples=samples)


def _apply(doc: dict[str, Any], o: Override) -> None:
    """Put ``o.value`` at ``o.path`` in ``doc``, creating tables on the way."""
    node: Any = doc
    for depth, (seg, nxt) in enumerate(zip(o.path, (*o.path[1:], None), strict=True)):
        where = format_path(o.path[: depth + 1])
        last = nxt is None
        if isinstance(seg, int):
            if not isinstance(node, list):
                raise ConfigError(f"{o.origin}: {format_path(o.path[:depth])} is not a list")
            if seg >= len(node):
                raise ConfigError(f"{o.origin}: {where}: no such element (the list has "
                                  f"{len(node)})")
        elif not isinstance(node, dict):
            raise ConfigError(f"{o.origin}: {format_path(o.path[:depth])} is not a table")
        if last:
            node[seg] = o.value
        else:
            if isinstance(seg, str) and seg not in node:
                node[seg] = [] if isinstance(nxt, int) else {}
            node = node[seg]


def _build_gear(cfg: ConfigFile, origins: Mapping[tuple, str], label: str) -> GearSystem:
    base = gear_preset(cfg.preset) if cfg.preset is not None else GearPair()
    values = cfg.gear.model_dump(exclude_none=True) if cfg.gear is not None else {}
    try:
        pair = base.replace(**values)
    except ConfigError as exc:
        # GearPair's own rules (kept as the last word); name the origin and the key path
        text = str(exc)
        name = text.split(":", 1)[0].removeprefix("GearPair.")
        path = ("gear", name)
        raise ConfigError(f"{_origin(path, origins, label)}: gear.{text.removeprefix('GearPair.')}"
                          ) from None
    try:
        return pair.to_system()
    except (ConfigError, ArithmeticError, ValueError) as exc:
        # extreme but individually valid values can overflow the dimensionless coefficients
        raise ConfigError(f"{label}: gear: the parameters give an invalid dimensionless "
                          f"system ({type(exc).__name__}: {_one_line(str(exc))})") from None


def _build_system(sec: SystemSection, fail: Callable[..., NoReturn], label: str
                  ) -> tuple[System, dict[str, Any]]:
    n = len(sec.mass)
    if n == 0:
        fail(("system", "mass"), "must be a non-empty n x n matrix (got [])")
    zeros = [[0.0] * n for _ in range(n)]
    matrices = {"mass": sec.mass, "damping": sec.damping or zeros,
                "stiffness": sec.stiffness or zeros}
    for name, m in matrices.items():
        if len(m) != n:
            fail(("system", name), f"must be {n} x {n} like mass (got {len(m)} rows)")
        for i, row in enumerate(m):
            if len(row) != n:
                fail(("system", name, i), f"must be a row of {n} numbers ({n} x {n} matrix; "
                     f"got {_show(row)})")
    mass = np.array(sec.mass, dtype=float)
    if not np.allclose(mass, mass.T, rtol=1e-12, atol=0.0):
        fail(("system", "mass"), f"must be symmetric (got {_show(sec.mass)})")
    try:
        np.linalg.cholesky(mass)
    except np.linalg.LinAlgError:
        fail(("system", "mass"), f"must be positive definite (got {_show(sec.mass)})")
    for i, e in enumerate(sec.backlash):
        for key in ("coordinate", "load"):
            v = getattr(e, key)
            if len(v) != n:
                fail(("system", "backlash", i, key),
                     f"must have length {n} (the number of DOFs; got {_show(v)})")
    for i, f in enumerate(sec.forcing):
        if f.dof > n:
            fail(("system", "forcing", i, "dof"), f"must be between 1 and {n} (got {f.dof})")
    try:
        system = System(
            mass=mass,
            damping=np.array(matrices["damping"], dtype=float),
            stiffness=np.array(matrices["stiffness"], dtype=float),
            backlash=tuple(
                Backlash(
                    coordinate=e.coordinate, load=e.load, stiffness=e.stiffness,
                    half_gap=e.half_gap,
                    stiffness_variation=tuple(TrigTerm(t.harmonic, t.cos, t.sin)
                                              for t in e.stiffness_variation),
                    offset=tuple(TrigTerm(t.harmonic, t.cos, t.sin) for t in e.offset),
                )
                for e in sec.backlash
            ),
            forcing=tuple(Forcing(f.harmonic, f.cos, f.sin, dof=f.dof,
                                  omega_power=f.omega_power) for f in sec.forcing),
            meta={"model": "system"},
        )
    except ConfigError as exc:  # System's own rules, as the last word
        raise ConfigError(f"{label}: system: {exc}") from None
    doc = sec.model_dump()
    doc["damping"], doc["stiffness"] = matrices["damping"], matrices["stiffness"]
    return system, doc


# -- error text ------------------------------------------------------------------------------------


def format_path(loc: Sequence[str | int]) -> str:
    """``('system', 'backlash', 0, 'half_gap')`` -> ``system.backlash[1].half_gap``."""
    out = ""
    for seg in loc:
        if isinstance(seg, int):
            out += f"[{seg + 1}]"
        else:
            out += ("." if out else "") + str(seg)
    return out or "(document)"


def _origin(path: Sequence[str | int], origins: Mapping[tuple, str], label: str) -> str:
    """Which input put the value at ``path`` there: the longest overridden prefix, or the file."""
    p = tuple(path)
    for k in range(len(p), 0, -1):
        if p[:k] in origins:
            return origins[p[:k]]
    return label


def _validation_message(exc: ValidationError, origins: Mapping[tuple, str], label: str) -> str:
    # an unknown key is usually the root cause (a typo) of the other errors at that place
    errors = sorted(exc.errors(include_url=False), key=lambda e: e["type"] != "extra_forbidden")
    err = errors[0]
    loc = tuple(err["loc"])
    more = f" (and {len(errors) - 1} more problem(s))" if len(errors) > 1 else ""
    return f"{_origin(loc, origins, label)}: {format_path(loc)}: {_rule(err, loc)}{more}"


def _rule(err: Mapping[str, Any], loc: tuple) -> str:
    kind = err["type"]
    if kind == "extra_forbidden":
        allowed = _allowed_keys(loc[:-1])
        guess = difflib.get_close_matches(str(loc[-1]), allowed, n=1)
        hint = f"did you mean {guess[0]}? " if guess else ""
        return f"unknown key ({hint}allowed: {', '.join(allowed)})"
    if kind == "missing":
        return "required key missing"
    value = _show(err.get("input"))
    if kind in ("model_type", "dict_type", "model_attributes_type"):
        return f"must be a table (got {value})"
    if kind == "list_type":
        return f"must be an array (got {value})"
    if len(loc) == 2 and loc[0] == "gear" and loc[1] in PARAMETERS:
        unit, _, rule = PARAMETERS[loc[1]]
        return f"must be {RULE_TEXT[rule]}{_in_unit(unit)} (got {value})"
    msg = str(err["msg"])
    for lead in ("Input should be ", "Value should be ", "List should ", "Input should "):
        if msg.startswith(lead):
            verb = "must be " if lead.endswith("be ") else "must "
            msg = verb + msg[len(lead):]
            break
    else:
        msg = "is invalid: " + msg
    for words, symbol in _COMPARISONS:
        msg = msg.replace(words, symbol)
    return f"{_one_line(msg)} (got {value})"


_COMPARISONS = (("greater than or equal to", ">="), ("less than or equal to", "<="),
                ("greater than", ">"), ("less than", "<"))


def _allowed_keys(loc: Sequence[str | int]) -> list[str]:
    model: type[BaseModel] | None = ConfigFile
    for seg in loc:
        if isinstance(seg, int) or model is None:
            continue
        info = model.model_fields.get(seg)
        model = _inner_model(info.annotation) if info is not None else None
    return list(model.model_fields) if model is not None else []


def _inner_model(annotation: Any) -> type[BaseModel] | None:
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return annotation
    for arg in get_args(annotation):
        found = _inner_model(arg)
        if found is not None:
            return found
    return None


def _printable(text: str) -> str:
    """User text as given, or its repr if it holds newlines/control characters (one line)."""
    return text if text.isprintable() else repr(text)


def _in_unit(unit: str) -> str:
    return "" if unit in ("-", "dimensionless") else f" in {unit}"


def _show(value: Any, limit: int = 80) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _one_line(text: str) -> str:
    return " ".join(text.split())


# -- problems from objects (the library's entry points) ------------------------------------------


def system_document(system: System) -> dict[str, Any]:
    """The ``[system]`` table of a :class:`System`: :func:`resolve` of it gives the system
    back (every matrix, element and forcing term; labels and meta are not part of it)."""

    def terms(ts) -> list[dict[str, Any]]:
        return [{"harmonic": t.harmonic, "cos": t.cos, "sin": t.sin} for t in ts]

    return {
        "mass": np.asarray(system.mass, dtype=float).tolist(),
        "damping": np.asarray(system.damping, dtype=float).tolist(),
        "stiffness": np.asarray(system.stiffness, dtype=float).tolist(),
        "backlash": [{"coordinate": e.coordinate.tolist(), "load": e.load.tolist(),
                      "stiffness": e.stiffness, "half_gap": e.half_gap,
                      "stiffness_variation": terms(e.stiffness_variation),
                      "offset": terms(e.offset)} for e in system.backlash],
        "forcing": [{"dof": f.dof, "harmonic": f.harmonic, "cos": f.cos, "sin": f.sin,
                     "omega_power": f.omega_power} for f in system.forcing],
    }


def problem(target: Any = None, *, preset: str | None = None, sets: Any = (),
            **solver: Any) -> Problem:
    """The resolved :class:`Problem` of a preset, config file, :class:`GearPair`,
    :class:`GearSystem` or :class:`System` (``geardyn.problem``; see :func:`as_problem`)."""
    return as_problem(target, preset=preset, sets=sets, **solver)


def as_problem(target: Any = None, *, preset: str | None = None, sets: Any = (),
               **solver: Any) -> Problem:
    """A :class:`Problem` from whatever a library user holds.

    ``target``: a :class:`Problem` (returned as it is unless solver settings are given), a
    :class:`GearPair` or :class:`GearSystem` (SI parameters), a generic :class:`System`, a
    config file path, a preset name, or ``None`` with ``preset``. ``sets`` are ``--set``
    style overrides (``{"c0": 0.5}`` or ``["c0=0.5"]``); ``solver`` keywords are the
    ``[solver]`` settings (``harmonics=30, method="aft", tol=1e-9, subharmonic=2``).
    Invalid input raises :class:`ConfigError` naming the parameter and the rule.
    """
    solver = {k: v for k, v in solver.items() if v is not None}
    if isinstance(target, Problem):
        if not solver and not sets:
            return target
        return resolve(document=target.document, sets=sets, solver=solver,
                       source="problem").with_preset(target.preset)
    if isinstance(target, GearSystem):
        target = target.pair
    if isinstance(target, GearPair):
        return resolve(document={"gear": target.as_dict()}, sets=sets, solver=solver,
                       source="GearPair")
    if isinstance(target, System):
        return resolve(document={"system": system_document(target)}, sets=sets,
                       solver=solver, source="System")
    if isinstance(target, str | Path) and (isinstance(target, Path) or target not in PRESETS):
        return resolve(config=target, sets=sets, solver=solver)
    if isinstance(target, str):
        preset = target
    if target is None or isinstance(target, str):
        return resolve(preset=preset, sets=sets, solver=solver)
    raise ConfigError(f"problem: must be a Problem, GearPair, GearSystem, System, a config "
                      f"path or a preset name (got {type(target).__name__})")


def saved_problem(directory: Any) -> Problem:
    """The :class:`~geardyn.io.config.Problem` of a run folder: its ``config.toml`` with the
    preset named in ``run.json`` (titles name it)."""
    import json

    d = Path(directory)
    manifest = json.loads((d / "run.json").read_text(encoding="utf-8"))
    preset = (manifest.get("parameters") or {}).get("preset")
    return resolve(config=str(d / "config.toml")).with_preset(preset)
