"""Cell porosity: exact-volume and centre methods (METHOD.md, issue 5)."""

import warnings

import numpy as np
import pytest

from seepdem import geometry
from seepdem.fluid import FluidAccuracyWarning, compute_porosity, make_grid


def non_overlapping(rng, n, L, rmin, rmax):
    """n random spheres in [0, L]³ that do not overlap each other (sequential rejection)."""
    pos, rad = np.zeros((0, 3)), np.zeros(0)
    while rad.size < n:
        r = rng.uniform(rmin, rmax)
        x = rng.uniform(r, L - r, 3)
        if np.all(np.linalg.norm(pos - x, axis=1) >= rad + r):
            pos, rad = np.vstack([pos, x]), np.append(rad, r)
    return pos, rad


def simple_cubic(n, r, origin=(0.0, 0.0, 0.0)):
    """n³ touching spheres of radius r on a cubic lattice of spacing 2r, filling [origin, origin + 2rn]."""
    k = (np.arange(n) + 0.5) * 2 * r
    x, y, z = np.meshgrid(k, k, k, indexing="ij")
    return np.stack([x.ravel(), y.ravel(), z.ravel()], axis=1) + np.asarray(origin), np.full(n**3, r)


@pytest.mark.parametrize("ratio", [0.5, 0.8, 1.0, 2.0, 3.7, 5.0, 10.0, 20.0])
def test_exact_method_conserves_solid_volume(ratio):
    """Σ (1 − φ) V_cell = Σ (4/3) π r³ to 1e-12 for R = cell size / diameter from 0.5 to 20."""
    rng = np.random.default_rng(int(10 * ratio))
    d = 0.004
    h = ratio * d
    n = max(2, int(np.ceil(0.06 / h)))
    L = n * h
    grid = make_grid([0, 0, 0], [L, L, L], shape=n)
    centres, radii = non_overlapping(rng, 300, L, 0.15 * d, 0.5 * d)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FluidAccuracyWarning)
        por = compute_porosity(grid, centres, radii, floor=0.0)
    total = geometry.sphere_volume(radii).sum()
    assert abs(por.solid_volume.sum() - total) <= 1e-12 * total
    assert abs(((1.0 - por.porosity) * grid.cell_volume).sum() - total) <= 1e-12 * total
    assert por.outside_volume == pytest.approx(0.0, abs=1e-12 * total)


@pytest.mark.parametrize("m", [1, 2, 3, 6])
def test_simple_cubic_packing_whole_unit_cells(m):
    """Cells holding m³ whole unit cells of a simple cubic packing: φ = 1 − π/6 in every cell."""
    r = 0.01
    n = 6
    centres, radii = simple_cubic(n, r)
    L = 2 * r * n
    grid = make_grid([0, 0, 0], [L, L, L], shape=n // m)
    por = compute_porosity(grid, centres, radii)
    np.testing.assert_allclose(por.porosity, 1.0 - np.pi / 6.0, rtol=0, atol=1e-12)
    # the centre method is right too when every sphere sits whole in its cell
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FluidAccuracyWarning)
        cen = compute_porosity(grid, centres, radii, method="centre")
    np.testing.assert_allclose(cen.porosity, 1.0 - np.pi / 6.0, atol=1e-12)


@pytest.mark.parametrize("h_over_d", [0.37, 1.0, 1.5, 2.5])
def test_simple_cubic_packing_any_cell_size(h_over_d):
    """Cells of any size and offset: the exact method gives each cell the analytic solid volume
    (the sum over the lattice of sphere–box volumes, computed independently cell by cell), and
    the mean over a whole number of unit cells is 1 − π/6. The centre method, with cells cut
    through the spheres, is off."""
    r = 0.01
    n = 6
    centres, radii = simple_cubic(n, r)
    L = 2 * r * n
    ncell = max(1, round(L / (h_over_d * 2 * r)))
    grid = make_grid([0, 0, 0], [L, L, L], shape=ncell)
    por = compute_porosity(grid, centres, radii, floor=0.0, warn=False)
    e = [grid.edges(a) for a in range(3)]
    for (i, j, k) in [(0, 0, 0), (ncell - 1, ncell // 2, 0), (ncell // 2, ncell - 1, ncell - 1)]:
        lo = [e[0][i], e[1][j], e[2][k]]
        hi = [e[0][i + 1], e[1][j + 1], e[2][k + 1]]
        solid = geometry.sphere_box_volume(centres, radii, lo, hi).sum()
        assert por.porosity[i, j, k] == pytest.approx(1.0 - solid / grid.cell_volume, abs=1e-12)
    assert np.average(por.porosity) == pytest.approx(1.0 - np.pi / 6.0, abs=1e-12)


def test_centre_method_warnings_floor_and_correction():
    r = 0.01
    centres, radii = simple_cubic(4, r)
    L = 8 * r
    # R = cell / diameter = 1 < 3, and cells cut through sphere centres at offset r
    grid = make_grid([-r, -r, -r], [L + r, L + r, L + r], shape=5)
    with pytest.warns(FluidAccuracyWarning, match="centre-method"):
        por = compute_porosity(grid, centres, radii, method="centre")
    assert por.porosity.min() >= 0.005
    # the study's correction factor: model porosity / mean computed porosity
    with pytest.warns(FluidAccuracyWarning):
        cor = compute_porosity(grid, centres, radii, method="centre", correction=True)
    phi_model = 1.0 - geometry.sphere_volume(radii).sum() / grid.volume
    assert cor.correction == pytest.approx(phi_model / por.porosity.mean())
    assert cor.porosity.mean() == pytest.approx(phi_model, rel=1e-12)
    with pytest.warns(FluidAccuracyWarning):
        cor2 = compute_porosity(grid, centres, radii, method="centre", correction=0.5)
    assert cor2.correction == pytest.approx(0.5 / por.porosity.mean())
    with pytest.raises(ValueError, match="centre method"):
        compute_porosity(grid, centres, radii, correction=True)
    # low porosity warns too, with R = 5: a dense (here overlapping) heap of small spheres
    g1 = make_grid([0, 0, 0], [1, 1, 1], shape=(1, 1, 1))
    heap = np.random.default_rng(0).uniform(0.1, 0.9, (200, 3))
    with pytest.warns(FluidAccuracyWarning) as rec:
        low = compute_porosity(g1, heap, np.full(200, 0.1), method="centre")
    assert any("diameter = 5 and mean porosity 0.162" in str(w.message) for w in rec)
    assert low.porosity[0, 0, 0] == pytest.approx(1 - 200 * geometry.sphere_volume(0.1))
    # and no warning where the method is fine (R >= 3, porosity >= 0.25)
    g2 = make_grid([0, 0, 0], [0.3, 0.3, 0.3], shape=(2, 2, 2))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        compute_porosity(g2, [[0.05, 0.05, 0.05]], [0.01], method="centre")


def test_exact_method_warns_for_cells_smaller_than_particles():
    g = make_grid([0, 0, 0], [0.1, 0.1, 0.1], shape=10)
    with pytest.warns(FluidAccuracyWarning, match="smaller than the particles"):
        compute_porosity(g, [[0.05, 0.05, 0.05]], [0.02])


def test_overlap_volume_reported_and_subtracted():
    g = make_grid([0, 0, 0], [1, 1, 1], shape=(2, 2, 2))
    c = np.array([[0.3, 0.3, 0.3], [0.3, 0.3, 0.45], [0.7, 0.7, 0.7]])
    r = np.array([0.1, 0.1, 0.05])
    lens = geometry.sphere_lens_volume(0.15, 0.1, 0.1)
    with pytest.warns(FluidAccuracyWarning, match="overlapping"):
        rep = compute_porosity(g, c, r)
    assert rep.overlap_volume == pytest.approx(lens, rel=1e-12)
    assert rep.solid_volume.sum() == pytest.approx(geometry.sphere_volume(r).sum(), rel=1e-12)
    with pytest.warns(FluidAccuracyWarning):
        sub = compute_porosity(g, c, r, overlap="subtract")
    assert sub.solid_volume.sum() == pytest.approx(geometry.sphere_volume(r).sum() - lens, rel=1e-12)
    assert sub.solid_volume[0, 0, 0] == pytest.approx(rep.solid_volume[0, 0, 0] - lens, rel=1e-12)


def test_sauter_diameter_and_outside_volume():
    g = make_grid([0, 0, 0], [1, 1, 1], shape=(2, 1, 1))
    c = np.array([[0.25, 0.5, 0.5], [0.25, 0.2, 0.2], [0.25, 0.8, 0.8]])
    r = np.array([0.1, 0.05, 0.05])
    por = compute_porosity(g, c, r)
    assert por.sauter_diameter[0, 0, 0] == pytest.approx(2 * np.sum(r**3) / np.sum(r**2))
    assert por.sauter_diameter[1, 0, 0] == pytest.approx(2 * np.sum(r**3) / np.sum(r**2))  # empty: global
    # a sphere half outside the grid: half its volume is reported outside
    out = compute_porosity(g, [[1.0, 0.5, 0.5]], [0.1])
    assert out.outside_volume == pytest.approx(geometry.sphere_volume(0.1) / 2, rel=1e-12)
    with pytest.raises(ValueError, match="method"):
        compute_porosity(g, c, r, method="voronoi")


def test_given_candidate_pairs_give_the_same_overlaps():
    """Overlaps from a neighbour list (a superset of the touching pairs) equal the k-d tree's."""
    import seepdem
    from seepdem.fluid.porosity import pair_overlaps

    rng = np.random.default_rng(4)
    c = rng.uniform(0, 0.05, (400, 3))
    r = rng.uniform(0.002, 0.004, 400)
    m = seepdem.Model(threads=1, skin=1e-3)
    m.add_balls(c, r)
    m.set_contact(seepdem.LinearContact(kn=1.0, ks=1.0))
    i, j = m._engine.neighbor_pairs()
    ids = m.balls.id                      # the engine may have re-sorted: map back to input order
    ref = pair_overlaps(c, r)
    got = pair_overlaps(c, r, pairs=(ids[i], ids[j]))
    key = lambda a, b: sorted(zip(a.tolist(), b.tolist()))
    assert key(got[0], got[1]) == key(ref[0], ref[1])
    assert np.isclose(got[2].sum(), ref[2].sum(), rtol=1e-14)
