"""Fluid forces on the particles from a solved flow field, and their momentum balance.

Per particle of radius r in a cell (METHOD.md), applied at the centroid, no torque:

    F = F_drag(u − v) − (4/3) π r³ ∇P − (4/3) π r³ ρ_f g

with P the pressure less its hydrostatic part. ``hydrostatics="in_pressure"`` reports the same
force as −(4/3) π r³ ∇p (total p) and no separate buoyancy: the hydrostatic part is counted once
either way. The fluid velocity u fed to the drag law is ``velocity="superficial"`` (q, as PFC
passes it) or ``"interstitial"`` (q/φ); the choice is explicit, with no default.

Two closures:

* ``closure="drag"``: a drag law from ``drag.DRAG_LAWS`` on top of the pressure-gradient force —
  the goaf study's combination when the law is Di Felice.
* ``closure="momentum"``: momentum-consistent. In steady Darcy (or Forchheimer) flow the fluid's
  momentum balance over a cell is 0 = −V_cell ∇P − (force on the solids), so the whole pressure
  drop is momentum given to the solid: the particles whose centres lie in a cell share
  −V_cell ∇P in proportion to their volumes (plus buoyancy).

Why the study's combination is not momentum-consistent: the Darcy field fixes the pressure drop
by Kozeny–Carman, i.e. a total interaction force −V_cell ∇P = V_cell (μ/K) q per cell. Di Felice's
law is an independent single-sphere correlation corrected by φ^(−χ); nothing ties its sum over
a cell's particles to (μ/K) q, and adding −V_p ∇P on top counts a part of the interaction
again. For the goaf reference case (d32 ≈ 6.5 mm, φ = 0.5) the two differ by orders of
magnitude (METHOD.md: ≈ 34 kPa Darcy against ≈ 20 MPa of Di Felice drag at 20 m/s). Every
``ParticleForces`` reports the imbalance Σ F_fluid,dynamic − (−Σ_cells V_cell ∇P).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._validate import finite_array, one_of
from .darcy import FlowField
from .drag import DRAG_LAWS, buoyancy_force, pressure_gradient_force
from .grid import Grid
from .permeability import Medium

VELOCITIES = ("superficial", "interstitial")
CLOSURES = ("drag", "momentum")
HYDROSTATICS = ("buoyancy", "in_pressure")


@dataclass
class ParticleForces:
    """Fluid forces on N particles [N] and their balance against the pressure drop.

    Attributes:
        total: (N, 3) total fluid force.
        drag: (N, 3) drag part (for closure="momentum": the share less the pressure-gradient part).
        pressure_gradient: (N, 3) −V_p ∇P (or −V_p ∇p with hydrostatics="in_pressure").
        buoyancy: (N, 3) −V_p ρ_f g (zero with hydrostatics="in_pressure" or without gravity).
        cell: (N,) flat index of each particle's cell.
        fluid_on_solid: (3,) Σ over particles of drag − V_p ∇P (the non-hydrostatic part).
        pressure_drop_force: (3,) −Σ over all cells of V_cell ∇P (what the fluid loses).
        imbalance: fluid_on_solid − pressure_drop_force.
        relative_imbalance: |imbalance| / |pressure_drop_force| (0 when there is no flow).
        closure, velocity, hydrostatics, drag_law: the options used.
    """

    total: np.ndarray
    drag: np.ndarray
    pressure_gradient: np.ndarray
    buoyancy: np.ndarray
    cell: np.ndarray
    fluid_on_solid: np.ndarray
    pressure_drop_force: np.ndarray
    imbalance: np.ndarray
    relative_imbalance: float
    closure: str
    velocity: str
    hydrostatics: str
    drag_law: str


def sample_cells(grid: Grid, values, positions, *, interpolate: bool = False):
    """Cell-centred ``values`` (grid.shape + tail) at ``positions`` (N, 3) [m]: the value of the
    cell holding each point, or with ``interpolate`` the trilinear interpolation between cell
    centres (constant extrapolation beyond the outermost centres)."""
    v = np.asarray(values)
    p = np.asarray(positions, dtype=float).reshape(-1, 3)
    if not interpolate:
        ijk = grid.cell_index(p)
        return v[ijk[:, 0], ijk[:, 1], ijk[:, 2]]
    s = (p - grid.lo) / grid.spacing - 0.5
    shape = np.asarray(grid.shape)
    s = np.clip(s, 0.0, shape - 1.0)
    i0 = np.minimum(np.floor(s).astype(np.int64), np.maximum(shape - 2, 0))
    f = s - i0
    i1 = np.minimum(i0 + 1, shape - 1)
    out = 0.0
    tail = (slice(None),) + (None,) * (v.ndim - 3)
    for cx in (0, 1):
        wx = f[:, 0] if cx else 1.0 - f[:, 0]
        ix = i1[:, 0] if cx else i0[:, 0]
        for cy in (0, 1):
            wy = f[:, 1] if cy else 1.0 - f[:, 1]
            iy = i1[:, 1] if cy else i0[:, 1]
            for cz in (0, 1):
                wz = f[:, 2] if cz else 1.0 - f[:, 2]
                iz = i1[:, 2] if cz else i0[:, 2]
                out = out + (wx * wy * wz)[tail] * v[ix, iy, iz]
    return out


def particle_forces(grid: Grid, flow: FlowField, medium: Medium, positions, radii, velocities=None, *,
                    velocity: str, closure: str = "drag", drag: str = "di_felice",
                    hydrostatics: str = "buoyancy", interpolate: bool = False) -> ParticleForces:
    """Fluid force on every particle from a solved flow (see the module notes).

    Args:
        grid, flow, medium: the grid, its solved ``FlowField`` and the ``Medium`` it was solved on.
        positions: (N, 3) particle centres [m].
        radii: (N,) [m].
        velocities: (N, 3) particle velocities [m/s] (None: at rest).
        velocity: "superficial" or "interstitial" — the fluid velocity fed to the drag law.
        closure: "drag" (drag law + pressure-gradient force) or "momentum" (−V_cell ∇P shared by
            particle volume).
        drag: a key of ``drag.DRAG_LAWS`` (closure="drag").
        hydrostatics: "buoyancy" (−V_p ∇P plus buoyancy) or "in_pressure" (−V_p ∇p, no buoyancy).
        interpolate: trilinear interpolation of the cell fields at the particle centres instead of
            the particle's own cell (closure="drag" only).
    """
    one_of("velocity", velocity, VELOCITIES)
    one_of("closure", closure, CLOSURES)
    one_of("hydrostatics", hydrostatics, HYDROSTATICS)
    if closure == "drag" and drag not in DRAG_LAWS:
        raise ValueError(f"drag = {drag!r}: must be one of {', '.join(DRAG_LAWS)}")
    x = finite_array("positions", positions, (3,)).reshape(-1, 3)
    r = finite_array("radii", radii).reshape(-1)
    if r.shape[0] != x.shape[0]:
        raise ValueError(f"radii: expected {x.shape[0]} values, got {r.shape[0]}")
    if velocities is None:
        v = np.zeros_like(x)
    else:
        v = finite_array("velocities", velocities, (3,)).reshape(-1, 3)
    fluid = flow.fluid
    vp = 4.0 / 3.0 * np.pi * r**3
    cell = grid.flat_index(x)
    g = np.asarray(flow.gravity, float)

    grad_dyn_cells = flow.grad_p_dynamic
    if closure == "drag":
        interp = interpolate
        grad_dyn = sample_cells(grid, grad_dyn_cells, x, interpolate=interp)
        q = sample_cells(grid, flow.flux, x, interpolate=interp)
        phi = sample_cells(grid, medium.porosity, x, interpolate=interp)
        u = q if velocity == "superficial" else q / phi[:, None]
        f_drag = DRAG_LAWS[drag](r, u - v, phi, fluid.density, fluid.viscosity)
    else:
        grad_dyn = grad_dyn_cells.reshape(-1, 3)[cell]
        vsum = np.bincount(cell, weights=vp, minlength=grid.n_cells)
        share = vp / vsum[cell]
        f_cell = -grid.cell_volume * grad_dyn_cells.reshape(-1, 3)
        f_total_dyn = share[:, None] * f_cell[cell]
        f_drag = f_total_dyn - pressure_gradient_force(r, grad_dyn)
    f_pg_dyn = pressure_gradient_force(r, grad_dyn)
    f_buoy = buoyancy_force(r, fluid.density, g)
    if hydrostatics == "buoyancy":
        f_pg, f_b = f_pg_dyn, f_buoy
    else:
        f_pg, f_b = f_pg_dyn + f_buoy, np.zeros_like(f_buoy)
    total = f_drag + f_pg + f_b

    on_solid = (f_drag + f_pg_dyn).sum(axis=0)
    expected = -grid.cell_volume * grad_dyn_cells.reshape(-1, 3).sum(axis=0)
    imb = on_solid - expected
    norm = float(np.linalg.norm(expected))
    rel = float(np.linalg.norm(imb)) / norm if norm > 0 else 0.0
    return ParticleForces(total=total, drag=f_drag, pressure_gradient=f_pg, buoyancy=f_b, cell=cell,
                          fluid_on_solid=on_solid, pressure_drop_force=expected, imbalance=imb,
                          relative_imbalance=rel, closure=closure, velocity=velocity,
                          hydrostatics=hydrostatics, drag_law=drag if closure == "drag" else "momentum")
