"""Coarse-grid fluid: grid, porosity, permeability, Darcy–Forchheimer flow, drag and forces.

Plain functions over numpy arrays, state in dataclasses (METHOD.md gives the equations):

    grid = make_grid(lo, hi, cell_size=0.05)
    por = compute_porosity(grid, centres, radii)                 # exact volumes by default
    med = make_medium(por)                                       # Kozeny–Carman K, Ergun β
    flow = solve_flow(grid, med, {"zmin": Velocity(0.01), "zmax": Pressure(0.0)})
    f = particle_forces(grid, flow, med, centres, radii, velocities, velocity="superficial")
"""

from .darcy import FlowField, FlowRate, Impermeable, Pressure, Velocity, porosity_rate_source, solve_flow
from .drag import DRAG_LAWS, beetstra, buoyancy_force, di_felice, gidaspow, koch_hill, pressure_gradient_force
from .errors import ConvergenceError, FlowRegimeWarning, FluidAccuracyWarning
from .forces import ParticleForces, particle_forces, sample_cells
from .grid import FACES, Grid, make_grid
from .permeability import Medium, ergun, kozeny_carman, make_medium, uniform_medium
from .porosity import PorosityField, compute_porosity, pair_overlaps
from .properties import WATER, Fluid

__all__ = [
    "DRAG_LAWS",
    "FACES",
    "WATER",
    "ConvergenceError",
    "FlowField",
    "FlowRate",
    "FlowRegimeWarning",
    "Fluid",
    "FluidAccuracyWarning",
    "Grid",
    "Impermeable",
    "Medium",
    "ParticleForces",
    "PorosityField",
    "Pressure",
    "Velocity",
    "beetstra",
    "buoyancy_force",
    "compute_porosity",
    "di_felice",
    "ergun",
    "gidaspow",
    "koch_hill",
    "kozeny_carman",
    "make_grid",
    "make_medium",
    "pair_overlaps",
    "particle_forces",
    "porosity_rate_source",
    "pressure_gradient_force",
    "sample_cells",
    "solve_flow",
    "uniform_medium",
]
