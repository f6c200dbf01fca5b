"""Fluid properties."""

from __future__ import annotations

from dataclasses import dataclass

from .._validate import positive


@dataclass(frozen=True)
class Fluid:
    """A Newtonian, incompressible fluid.

    Attributes:
        density: [kg/m³].
        viscosity: dynamic viscosity [Pa·s].
    """

    density: float = 1000.0
    viscosity: float = 1.0e-3

    def __post_init__(self):
        positive("density", self.density)
        positive("viscosity", self.viscosity)


WATER = Fluid(density=1000.0, viscosity=1.0e-3)
"""Water as in the goaf study (METHOD.md): 1000 kg/m³, 1e-3 Pa·s."""
