"""The one map between the user's frequency ``omega`` and the solvers' base frequency ``W``.

Every solver works with the base frequency ``W`` of the dimensionless system (every time
dependence is a whole harmonic of it). Users give ``omega``: for a gear pair the rotational
frequency ``w1/w0`` of gear 1 (``W = base_per_omega * omega``: ``z1 omega`` without torque
fluctuation, where the mesh is the base; ``z1 omega / lcm(z1, z2)`` with it, where the base is
the common rotation) and the mesh frequency is ``z1 omega``; for a generic system ``omega`` is
``W`` itself. Studies, tables and the command line all convert through :class:`FrequencyMap`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class FrequencyMap:
    """``W = base_per_omega * omega``; ``omega_mesh = mesh_per_omega * omega`` (gear pair).

    ``mesh_per_omega`` is ``None`` for a generic system (no mesh); ``mesh_harmonic`` is the
    harmonic of ``W`` at which the mesh acts (``None`` for a generic system).
    """

    base_per_omega: float = 1.0
    mesh_per_omega: float | None = None
    mesh_harmonic: int | None = None

    @property
    def is_identity(self) -> bool:
        return self.base_per_omega == 1.0 and self.mesh_per_omega is None

    def base(self, omega):
        """Base frequency ``W`` of ``omega`` (scalars or arrays)."""
        return self.base_per_omega * (np.asarray(omega, dtype=float) if np.ndim(omega)
                                      else float(omega))

    def omega(self, W):
        """``omega`` of the base frequency ``W`` (scalars or arrays)."""
        return (np.asarray(W, dtype=float) if np.ndim(W) else float(W)) / self.base_per_omega

    def mesh(self, omega):
        """Dimensionless mesh frequency ``z1 omega`` (``None`` for a generic system)."""
        if self.mesh_per_omega is None:
            return None
        return self.mesh_per_omega * (np.asarray(omega, dtype=float) if np.ndim(omega)
                                      else float(omega))

    def meaning(self) -> str:
        """One line: what ``omega`` is and how it maps to ``W`` (and the mesh)."""
        if self.mesh_per_omega is None:
            return "omega = W, the base frequency of the dimensionless system"
        return (f"omega = w1/w0 (rotational frequency of gear 1); base frequency "
                f"W = {self.base_per_omega:.6g} * omega; mesh frequency we/w0 = "
                f"z1 * omega = harmonic {self.mesh_harmonic} of W")

    def label(self) -> str:
        """Axis label of ``omega``."""
        if self.mesh_per_omega is None:
            return "W (dimensionless base frequency)"
        return "omega = w1/w0 (dimensionless rotational frequency)"


#: the map of a generic system: omega is W
IDENTITY = FrequencyMap()

__all__ = ["IDENTITY", "FrequencyMap"]
