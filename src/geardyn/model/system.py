"""The generic dimensionless system every solver works on.

    M x'' + C x' + K x + sum_e load_e k_e(tau) g_e(w_e . x - E_e(tau)) = F(tau, W)

with ``'`` = d/dtau, ``g_e`` the dead zone of half-gap ``b_e`` (seed Eq. 5),
``k_e(tau) = k0_e (1 + sum_j [c_j cos(h_j W tau) + s_j sin(h_j W tau)])`` a periodic element
stiffness, ``E_e(tau)`` a periodic offset (the static transmission error) and
``F_dof(tau) = sum_j W**p_j (c_j cos(h_j W tau) + s_j sin(h_j W tau))``. ``W`` is the base
frequency: every time dependence is a whole harmonic of it. This is seed Eq. 9 with the
nonlinear force written out; the gear pair of seed Eq. 7-8 is one instance
(:meth:`geardyn.model.params.GearPair.to_system`).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np

from geardyn.errors import ConfigError, require


def _finite(x: float, name: str) -> float:
    try:
        v = float(x)
    except (TypeError, ValueError):
        raise ConfigError(f"{name}: must be a number (got {x!r})") from None
    require(math.isfinite(v), name, "finite", x)
    return v


@dataclass(frozen=True)
class TrigTerm:
    """One harmonic ``cos*cos(h W tau) + sin*sin(h W tau)`` of the base frequency ``W``."""

    harmonic: int
    cos: float = 0.0
    sin: float = 0.0

    def __post_init__(self) -> None:
        h = self.harmonic
        require(
            isinstance(h, int | np.integer) and not isinstance(h, bool) and h >= 0,
            "harmonic",
            "an integer >= 0",
            h,
        )
        object.__setattr__(self, "harmonic", int(h))
        object.__setattr__(self, "cos", _finite(self.cos, "cos"))
        object.__setattr__(self, "sin", _finite(self.sin, "sin"))


@dataclass(frozen=True)
class Forcing(TrigTerm):
    """A forcing harmonic on one DOF: ``W**omega_power * (cos*cos(hW tau) + sin*sin(hW tau))``.

    ``dof`` is 1-based, as in the TOML config. ``omega_power = 1`` is the form of an
    offset-rate (transmission-error damping) term, ``2`` of inertial forcing.
    """

    dof: int = 1
    omega_power: int = 0

    def __post_init__(self) -> None:
        super().__post_init__()
        for name in ("dof", "omega_power"):
            v = getattr(self, name)
            require(
                isinstance(v, int | np.integer) and not isinstance(v, bool),
                name,
                "an integer",
                v,
            )
            object.__setattr__(self, name, int(v))
        require(self.dof >= 1, "dof", "an integer >= 1 (1-based)", self.dof)
        require(self.omega_power >= 0, "omega_power", "an integer >= 0", self.omega_power)


def _vector(v: Sequence[float] | np.ndarray, name: str) -> np.ndarray:
    a = np.array(v, dtype=float)
    require(a.ndim == 1 and a.size >= 1, name, "a non-empty vector", v)
    require(bool(np.all(np.isfinite(a))), name, "finite", v)
    a.setflags(write=False)
    return a


def _matrix(m: Sequence[Sequence[float]] | np.ndarray, name: str) -> np.ndarray:
    try:
        a = np.array(m, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(f"{name}: must be a square matrix of numbers (got {m!r})") from None
    require(a.ndim == 2 and a.shape[0] == a.shape[1] and a.size > 0, name, "a square matrix", m)
    require(bool(np.all(np.isfinite(a))), name, "finite", m)
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class Backlash:
    """A dead-zone (backlash) element acting on ``q = coordinate . x``.

    Its force on the DOFs is ``load * k(tau) * g(q - E(tau))`` with
    ``g(u) = u - b (u > b), 0 (|u| <= b), u + b (u < -b)`` (seed Eq. 5); ``half_gap = 0``
    makes it linear.
    """

    coordinate: np.ndarray
    load: np.ndarray
    stiffness: float = 1.0
    half_gap: float = 0.0
    stiffness_variation: tuple[TrigTerm, ...] = ()
    offset: tuple[TrigTerm, ...] = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "coordinate", _vector(self.coordinate, "coordinate"))
        object.__setattr__(self, "load", _vector(self.load, "load"))
        require(
            self.coordinate.shape == self.load.shape,
            "load",
            f"of the same length as coordinate ({self.coordinate.size})",
            list(self.load),
        )
        k0 = _finite(self.stiffness, "stiffness")
        require(k0 >= 0.0, "stiffness", ">= 0", self.stiffness)
        b = _finite(self.half_gap, "half_gap")
        require(b >= 0.0, "half_gap", ">= 0", self.half_gap)
        object.__setattr__(self, "stiffness", k0)
        object.__setattr__(self, "half_gap", b)
        object.__setattr__(self, "stiffness_variation", _terms(self.stiffness_variation))
        object.__setattr__(self, "offset", _terms(self.offset))
        variation_mean = sum(t.cos for t in self.stiffness_variation if t.harmonic == 0)
        require(
            variation_mean == 0.0,
            "stiffness_variation",
            "free of harmonic 0 (put the mean into stiffness)",
            variation_mean,
        )

    @property
    def is_linear(self) -> bool:
        return self.half_gap == 0.0


def _terms(terms: Iterable[TrigTerm | dict]) -> tuple[TrigTerm, ...]:
    out = []
    for t in terms:
        out.append(t if isinstance(t, TrigTerm) else TrigTerm(**t))
    return tuple(out)


@dataclass(frozen=True)
class System:
    """Generic dimensionless MDOF system with backlash elements (see module docstring).

    Parameters are validated on construction; arrays are stored read-only.
    ``labels`` names the DOFs (used in output columns) and ``meta`` carries provenance
    (for a gear pair: every dimensional parameter and the scale factors).
    """

    mass: np.ndarray
    damping: np.ndarray
    stiffness: np.ndarray
    backlash: tuple[Backlash, ...] = ()
    forcing: tuple[Forcing, ...] = ()
    labels: tuple[str, ...] = ()
    meta: dict = field(default_factory=dict, compare=False)

    def __post_init__(self) -> None:
        m = _matrix(self.mass, "mass")
        n = m.shape[0]
        c = _matrix(self.damping, "damping")
        k = _matrix(self.stiffness, "stiffness")
        for name, a in (("damping", c), ("stiffness", k)):
            require(a.shape == (n, n), name, f"{n} x {n} like mass", a.shape)
        require(
            bool(np.allclose(m, m.T, rtol=1e-12, atol=0.0)), "mass", "symmetric", m.tolist()
        )
        try:
            np.linalg.cholesky(m)
        except np.linalg.LinAlgError:
            raise ConfigError(f"mass: must be positive definite (got {m.tolist()!r})") from None
        object.__setattr__(self, "mass", m)
        object.__setattr__(self, "damping", c)
        object.__setattr__(self, "stiffness", k)
        elements = tuple(
            e if isinstance(e, Backlash) else Backlash(**e) for e in self.backlash
        )
        for i, e in enumerate(elements):
            require(e.coordinate.size == n, f"backlash[{i + 1}].coordinate", f"of length {n}",
                    list(e.coordinate))
        object.__setattr__(self, "backlash", elements)
        forcing = tuple(f if isinstance(f, Forcing) else Forcing(**f) for f in self.forcing)
        for i, f in enumerate(forcing):
            require(f.dof <= n, f"forcing[{i + 1}].dof", f"between 1 and {n}", f.dof)
        object.__setattr__(self, "forcing", forcing)
        labels = tuple(self.labels) if self.labels else tuple(f"x{i + 1}" for i in range(n))
        require(len(labels) == n, "labels", f"{n} names", labels)
        object.__setattr__(self, "labels", labels)

    # -- sizes and derived quantities -------------------------------------------------------
    @property
    def n_dof(self) -> int:
        return int(self.mass.shape[0])

    @property
    def n_elements(self) -> int:
        return len(self.backlash)

    def max_harmonic(self) -> int:
        """Highest harmonic of ``W`` present in forcing, offsets and stiffness variation."""
        hs = [f.harmonic for f in self.forcing]
        for e in self.backlash:
            hs += [t.harmonic for t in e.offset] + [t.harmonic for t in e.stiffness_variation]
        return max(hs, default=0)

    def forcing_harmonics(self) -> list[int]:
        """Harmonics of ``W`` excited by forcing, offsets and stiffness variation (sorted)."""
        hs = {f.harmonic for f in self.forcing}
        for e in self.backlash:
            hs |= {t.harmonic for t in e.offset} | {t.harmonic for t in e.stiffness_variation}
        return sorted(hs)

    def forcing_table(self, omega: float) -> np.ndarray:
        """Forcing as ``(n_dof, H+1, 2)``: (cos, sin) amplitude per harmonic at ``W``."""
        table = np.zeros((self.n_dof, self.max_harmonic() + 1, 2))
        for f in self.forcing:
            scale = omega**f.omega_power
            table[f.dof - 1, f.harmonic, 0] += scale * f.cos
            table[f.dof - 1, f.harmonic, 1] += scale * f.sin
        return table

    def forcing_rate_table(self, omega: float) -> np.ndarray:
        """d(forcing_table)/dW, for the frequency derivative of the residual."""
        table = np.zeros((self.n_dof, self.max_harmonic() + 1, 2))
        for f in self.forcing:
            if f.omega_power == 0:
                continue
            scale = f.omega_power * omega ** (f.omega_power - 1)
            table[f.dof - 1, f.harmonic, 0] += scale * f.cos
            table[f.dof - 1, f.harmonic, 1] += scale * f.sin
        return table

    def with_half_gaps(self, half_gap: float) -> System:
        """A copy with every element's half-gap replaced (``0`` gives the linear system)."""
        from dataclasses import replace

        return replace(
            self, backlash=tuple(replace(e, half_gap=half_gap) for e in self.backlash)
        )

    def scaled_excitation(self, factor: float) -> System:
        """A copy with every time-varying excitation (forcing and offset harmonics >= 1)
        multiplied by ``factor``: the homotopy from the static problem (``0``) to this one."""
        from dataclasses import replace

        def scale(t):
            return t if t.harmonic == 0 else replace(t, cos=factor * t.cos, sin=factor * t.sin)

        return replace(
            self,
            forcing=tuple(scale(f) for f in self.forcing),
            backlash=tuple(replace(e, offset=tuple(scale(t) for t in e.offset))
                           for e in self.backlash),
        )

    def linear_stiffness(self) -> np.ndarray:
        """Stiffness with every element in full contact at its mean stiffness."""
        k = np.array(self.stiffness)
        for e in self.backlash:
            k = k + e.stiffness * np.outer(e.load, e.coordinate)
        return k

    def describe(self) -> str:
        """A human-readable summary of the resolved system."""
        np_print = np.array2string
        lines = [
            f"System: {self.n_dof} DOF ({', '.join(self.labels)}), "
            f"{self.n_elements} backlash element(s)",
            f"  mass      = {np_print(self.mass, precision=6)}".replace("\n", "\n" + " " * 14),
            f"  damping   = {np_print(self.damping, precision=6)}".replace("\n", "\n" + " " * 14),
            f"  stiffness = {np_print(self.stiffness, precision=6)}".replace(
                "\n", "\n" + " " * 14
            ),
        ]
        for i, e in enumerate(self.backlash, 1):
            lines.append(
                f"  backlash[{i}]: q = {e.coordinate.tolist()} . x, load {e.load.tolist()}, "
                f"k0 = {e.stiffness:.6g}, half_gap = {e.half_gap:.6g}"
            )
            for t in e.offset:
                lines.append(f"    offset     h={t.harmonic}: cos {t.cos:.6g}, sin {t.sin:.6g}")
            for t in e.stiffness_variation:
                lines.append(f"    k-variation h={t.harmonic}: cos {t.cos:.6g}, sin {t.sin:.6g}")
        for f in self.forcing:
            lines.append(
                f"  forcing dof {f.dof} h={f.harmonic}: cos {f.cos:.6g}, sin {f.sin:.6g}, "
                f"W^{f.omega_power}"
            )
        return "\n".join(lines)
