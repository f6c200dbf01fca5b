"""The C++ porosity deposition (cpp/seepdem/coupling/porosity.hpp) against the numpy reference
(backend="python", seepdem.geometry), its determinism, and its argument checks. The analytic
checks of test_porosity.py (volume conservation, simple cubic packings) run on the default
backend, which is the C++ one."""

import warnings

import numpy as np
import pytest

from seepdem import geometry
from seepdem.fluid import FluidAccuracyWarning, compute_porosity, make_grid


def random_spheres(seed, n, lo, hi, rmin, rmax):
    """Random (possibly overlapping) spheres with centres in [lo, hi], some poking out."""
    rng = np.random.default_rng(seed)
    r = rng.uniform(rmin, rmax, n)
    c = rng.uniform(lo, hi, (n, 3))
    return c, r


def both(grid, c, r, threads=2, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FluidAccuracyWarning)
        return (compute_porosity(grid, c, r, backend="python", **kw),
                compute_porosity(grid, c, r, backend="cpp", threads=threads, **kw))


def assert_same(ref, got, grid):
    total = ref.total_volume
    np.testing.assert_allclose(got.solid_volume, ref.solid_volume, rtol=0, atol=1e-12 * grid.cell_volume)
    np.testing.assert_allclose(got.porosity, ref.porosity, rtol=0, atol=1e-12)
    # d32 is a ratio of small sums in cells that a sphere only grazes: relative 1e-9 there
    np.testing.assert_allclose(got.sauter_diameter, ref.sauter_diameter, rtol=1e-9)
    assert got.outside_volume == pytest.approx(ref.outside_volume, rel=1e-9, abs=1e-13 * total)
    assert got.overlap_volume == pytest.approx(ref.overlap_volume, rel=1e-12, abs=1e-300)
    assert got.total_volume == ref.total_volume


@pytest.mark.parametrize("ratio", [0.4, 0.9, 2.0, 5.0, 25.0])
@pytest.mark.parametrize("method", ["exact", "centre"])
def test_cpp_matches_python(ratio, method):
    """Polydisperse spheres, cell size / largest diameter from 0.4 to 25, some outside the grid,
    uneven cell sizes per axis."""
    dmax = 0.008
    h = ratio * dmax
    shape = (max(1, round(0.06 / h)), max(1, round(0.05 / h)), max(1, round(0.04 / h)))
    grid = make_grid([0.0, -0.01, 0.02], [0.06, 0.04, 0.06], shape=shape)
    c, r = random_spheres(int(10 * ratio), 400, [-0.003, -0.013, 0.017], [0.063, 0.043, 0.063], 0.0008, dmax / 2)
    ref, got = both(grid, c, r, threads=3, method=method)
    assert_same(ref, got, grid)
    assert ref.overlap_volume > 0 and ref.outside_volume > 0      # both paths exercised


def test_cpp_exact_sphere_cut_by_many_planes():
    """One big sphere over 6³ cells (lattice path only) and one per cell corner: exact volumes."""
    grid = make_grid([0, 0, 0], [0.06, 0.06, 0.06], shape=6)
    c = np.array([[0.031, 0.029, 0.0305], [0.01, 0.02, 0.03]])
    r = np.array([0.026, 0.004])
    ref, got = both(grid, c, r, floor=0.0)
    assert_same(ref, got, grid)
    assert got.solid_volume.sum() == pytest.approx(geometry.sphere_volume(r).sum(), rel=1e-13)
    # the sphere at a corner of 8 cells: an octant in each (to round-off)
    g2 = make_grid([0, 0, 0], [0.02, 0.02, 0.02], shape=2)
    one = compute_porosity(g2, [[0.01, 0.01, 0.01]], [0.004], floor=0.0, warn=False)
    np.testing.assert_allclose(one.solid_volume, geometry.sphere_volume(0.004) / 8, rtol=1e-13)


@pytest.mark.parametrize("overlap", ["report", "subtract"])
def test_cpp_overlaps_match_python(overlap):
    grid = make_grid([0, 0, 0], [0.04, 0.04, 0.04], shape=(3, 2, 4))
    c, r = random_spheres(3, 600, [0, 0, 0], [0.04, 0.04, 0.04], 0.001, 0.003)
    ref, got = both(grid, c, r, overlap=overlap)
    assert_same(ref, got, grid)
    # the same with candidate pairs given (all pairs: a superset), any order of i and j
    i, j = np.triu_indices(c.shape[0], 1)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FluidAccuracyWarning)
        given = compute_porosity(grid, c, r, overlap=overlap, pairs=(j, i), threads=2)
    assert given.overlap_volume == pytest.approx(ref.overlap_volume, rel=1e-12)
    np.testing.assert_allclose(given.solid_volume, ref.solid_volume, rtol=0, atol=1e-12 * grid.cell_volume)
    if overlap == "subtract":
        assert given.solid_volume.sum() == pytest.approx(ref.total_volume - ref.overlap_volume
                                                         - ref.outside_volume, rel=1e-12)


def test_cpp_is_deterministic_per_thread_count():
    grid = make_grid([0, 0, 0], [0.05, 0.05, 0.05], shape=(5, 4, 3))
    c, r = random_spheres(8, 3000, [0, 0, 0], [0.05, 0.05, 0.05], 0.0005, 0.004)
    runs = {t: [compute_porosity(grid, c, r, threads=t, overlap="subtract", warn=False) for _ in range(2)]
            for t in (1, 2, 4)}
    for t, (a, b) in runs.items():
        assert np.array_equal(a.solid_volume, b.solid_volume) and np.array_equal(a.sauter_diameter, b.sauter_diameter)
        assert a.overlap_volume == b.overlap_volume
    np.testing.assert_allclose(runs[4][0].solid_volume, runs[1][0].solid_volume, rtol=1e-13)


def test_cpp_arguments_are_checked():
    grid = make_grid([0, 0, 0], [1, 1, 1], shape=2)
    with pytest.raises(ValueError, match="backend = 'fortran'"):
        compute_porosity(grid, [[0.5, 0.5, 0.5]], [0.1], backend="fortran")
    with pytest.raises(ValueError, match="threads = 0"):
        compute_porosity(grid, [[0.5, 0.5, 0.5]], [0.1], threads=0)
    with pytest.raises(ValueError, match="pairs: index 2 out of range"):
        compute_porosity(grid, [[0.5, 0.5, 0.5], [0.6, 0.5, 0.5]], [0.1, 0.1], pairs=([0], [2]))
