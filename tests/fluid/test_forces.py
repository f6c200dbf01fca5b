"""Fluid forces on particles: the momentum-consistent closure, the drag-law closure and its
reported imbalance, hydrostatics counted once, and the velocity option."""

import numpy as np
import pytest

from seepdem import geometry
from seepdem.fluid import (
    Pressure,
    Velocity,
    compute_porosity,
    make_grid,
    make_medium,
    particle_forces,
    sample_cells,
    solve_flow,
    uniform_medium,
)
from seepdem.fluid.drag import di_felice


def packed_column(seed=3, n_extra=400):
    """A 0.1 × 0.1 × 0.2 m column with a sphere at every cell centre plus random ones."""
    rng = np.random.default_rng(seed)
    grid = make_grid([0, 0, 0], [0.1, 0.1, 0.2], shape=(2, 2, 8))
    pos = list(grid.centers().reshape(-1, 3))
    rad = [0.006] * len(pos)
    while len(pos) < grid.n_cells + n_extra:
        r = rng.uniform(0.002, 0.005)
        x = rng.uniform(r, np.array([0.1, 0.1, 0.2]) - r)
        if np.all(np.linalg.norm(np.asarray(pos) - x, axis=1) >= np.asarray(rad) + r):
            pos.append(x)
            rad.append(r)
    return grid, np.asarray(pos), np.asarray(rad)


def test_momentum_consistent_closure_sums_to_pressure_drop():
    grid, pos, rad = packed_column()
    por = compute_porosity(grid, pos, rad)
    med = make_medium(por)
    dp = 1000.0 * 9.81 * 0.2 + 200.0
    flow = solve_flow(grid, med, {"zmin": Pressure(dp), "zmax": Pressure(0.0)}, gravity=[0, 0, -9.81],
                      regime="auto")
    assert flow.regime == "forchheimer"
    f = particle_forces(grid, flow, med, pos, rad, velocity="superficial", closure="momentum")
    area = 0.1 * 0.1
    hydro = 1000.0 * 9.81 * 0.2  # the hydrostatic part of the inlet pressure is not flow
    # Σ non-hydrostatic fluid force on the particles = pressure drop × cross-section (0.5 %)
    drop = (dp - hydro) * area
    assert f.fluid_on_solid[2] == pytest.approx(drop, rel=5e-3)
    assert f.relative_imbalance < 1e-12
    # distributed by particle volume within each cell
    vp = geometry.sphere_volume(rad)
    dyn = f.drag + f.pressure_gradient
    for c in np.unique(f.cell)[:5]:
        sel = f.cell == c
        per_volume = dyn[sel] / vp[sel, None]
        np.testing.assert_allclose(per_volume, np.tile(per_volume[0], (sel.sum(), 1)), rtol=1e-12)
        np.testing.assert_allclose(dyn[sel].sum(axis=0),
                                   -grid.cell_volume * flow.grad_p_dynamic.reshape(-1, 3)[c], rtol=1e-12)
    # buoyancy is added once, on every particle
    np.testing.assert_allclose(f.buoyancy[:, 2], 1000.0 * 9.81 * vp, rtol=1e-12)
    np.testing.assert_allclose(f.total, dyn + f.buoyancy, rtol=1e-12)


def test_drag_closure_reports_imbalance_and_hydrostatics_once():
    grid, pos, rad = packed_column()
    por = compute_porosity(grid, pos, rad)
    med = make_medium(por)
    flow = solve_flow(grid, med, {"zmin": Velocity(0.01), "zmax": Pressure(0.0)}, gravity=[0, 0, -9.81],
                      regime="auto")
    a = particle_forces(grid, flow, med, pos, rad, velocity="superficial", drag="di_felice")
    b = particle_forces(grid, flow, med, pos, rad, velocity="superficial", drag="di_felice",
                        hydrostatics="in_pressure")
    np.testing.assert_allclose(a.total, b.total, rtol=1e-12, atol=1e-15)
    assert np.all(b.buoyancy == 0) and np.all(a.buoyancy[:, 2] > 0)
    # drag exactly Di Felice on the superficial velocity of the particle's cell
    q = sample_cells(grid, flow.flux, pos)
    phi = sample_cells(grid, med.porosity, pos)
    np.testing.assert_allclose(a.drag, di_felice(rad, q, phi, 1000.0, 1e-3), rtol=1e-12)
    # the study's combination is not momentum-consistent, and says by how much
    expected = -grid.cell_volume * flow.grad_p_dynamic.reshape(-1, 3).sum(axis=0)
    np.testing.assert_allclose(a.pressure_drop_force, expected)
    np.testing.assert_allclose(a.imbalance, a.fluid_on_solid - expected)
    assert a.relative_imbalance > 0.05
    # interstitial velocity: larger slip, larger drag
    c = particle_forces(grid, flow, med, pos, rad, velocity="interstitial", drag="di_felice")
    assert np.all(np.linalg.norm(c.drag, axis=1) > np.linalg.norm(a.drag, axis=1))
    with pytest.raises(TypeError):
        particle_forces(grid, flow, med, pos, rad)  # the velocity choice is explicit
    with pytest.raises(ValueError, match="drag"):
        particle_forces(grid, flow, med, pos, rad, velocity="superficial", drag="stokes")


def test_gidaspow_with_pressure_gradient_is_momentum_consistent_for_ergun_flow():
    """Ergun's fixed bed: drag (Gidaspow, φ ≤ 0.8) + pressure-gradient force on the particles of
    a uniform simple cubic packing equals the Ergun pressure drop × area."""
    r = 0.0025
    n = 8
    k = (np.arange(n) + 0.5) * 2 * r
    x, y, z = np.meshgrid(k, k, k, indexing="ij")
    pos = np.stack([x.ravel(), y.ravel(), z.ravel()], axis=1)
    rad = np.full(pos.shape[0], r)
    L = 2 * r * n
    grid = make_grid([0, 0, 0], [L, L, L], shape=(2, 2, 4))
    por = compute_porosity(grid, pos, rad)
    phi = 1 - np.pi / 6
    np.testing.assert_allclose(por.porosity, phi, atol=1e-12)
    med = make_medium(por, model="ergun")
    q = 0.002
    flow = solve_flow(grid, med, {"zmin": Velocity(q), "zmax": Pressure(0.0)}, regime="forchheimer")
    f = particle_forces(grid, flow, med, pos, rad, velocity="interstitial", drag="gidaspow")
    assert f.relative_imbalance < 5e-3
    d = 2 * r
    ergun_drop = (150 * 1e-3 * (1 - phi) ** 2 / (phi**3 * d * d) * q
                  + 1.75 * 1000 * (1 - phi) / (phi**3 * d) * q * q) * L
    assert f.fluid_on_solid[2] == pytest.approx(ergun_drop * L * L, rel=5e-3)


def test_sample_cells_nearest_and_trilinear():
    grid = make_grid([0, 0, 0], [1, 2, 3], shape=(4, 5, 6))
    c = grid.centers()
    field = 2 * c[..., 0] - c[..., 1] + 0.5 * c[..., 2]  # linear: trilinear interpolation is exact
    pts = np.array([[0.3, 0.9, 1.7], [0.2, 0.3, 0.4], [0.7, 1.6, 2.5]])
    np.testing.assert_allclose(sample_cells(grid, field, pts, interpolate=True),
                               2 * pts[:, 0] - pts[:, 1] + 0.5 * pts[:, 2], rtol=1e-12)
    ijk = grid.cell_index(pts)
    np.testing.assert_allclose(sample_cells(grid, field, pts), field[ijk[:, 0], ijk[:, 1], ijk[:, 2]])
    vec = np.stack([field, -field, field], axis=-1)
    assert sample_cells(grid, vec, pts, interpolate=True).shape == (3, 3)
    # uniform flow: interpolated forces equal the cell ones
    med = uniform_medium(grid.shape, porosity=0.4, diameter=0.01)
    flow = solve_flow(grid, med, {"zmin": Velocity(1e-4), "zmax": Pressure(0.0)})
    a = particle_forces(grid, flow, med, pts, [0.01] * 3, velocity="superficial")
    b = particle_forces(grid, flow, med, pts, [0.01] * 3, velocity="superficial", interpolate=True)
    np.testing.assert_allclose(a.total, b.total, rtol=1e-9, atol=1e-9 * np.abs(a.total).max())


def test_goaf_orders_of_magnitude_from_method_md():
    """METHOD.md's hand check of the goaf inlet (d32 ≈ 6.5 mm, φ = 0.5, 0.2 m, 20 m/s
    superficial): Darcy ≈ 34 kPa, Ergun's inertial term tens of MPa, Di Felice drag summed over
    the particles ≈ 20 MPa with the superficial velocity (≈ 80 MPa with the interstitial one)."""
    d, phi, L, q = 0.0065, 0.5, 0.2, 20.0
    g = make_grid([0, 0, 0], [0.1, 0.1, L], shape=(1, 1, 8))
    med = make_medium(np.full(g.shape, phi), d)
    darcy = solve_flow(g, med, {"zmin": Velocity(q), "zmax": Pressure(0.0)}, warn=False)
    dp_darcy = -darcy.grad_p[..., 2].mean() * L
    assert dp_darcy == pytest.approx(34e3, rel=0.05)
    forch = solve_flow(g, med, {"zmin": Velocity(q), "zmax": Pressure(0.0)}, regime="forchheimer")
    dp_forch = -forch.grad_p[..., 2].mean() * L
    assert 10e6 < dp_forch - dp_darcy < 100e6
    n_per_volume = (1 - phi) / (np.pi * d**3 / 6)
    for u, expected in ((q, 20e6), (q / phi, 80e6)):
        f = di_felice([d / 2], [[0, 0, u]], phi, 1000.0, 1e-3)[0, 2]
        assert f * n_per_volume * L == pytest.approx(expected, rel=0.3)
