"""Exact sphere volumes (seepdem.geometry) against independent oracles: the cap formula,
symmetry, numerical quadrature, Monte Carlo, and conservation on grids of any cell size."""

import numpy as np
import pytest
from scipy import integrate

from seepdem import geometry as geo

V1 = 4.0 * np.pi / 3.0


def _corner_by_quadrature(x, y, z):
    """|B ∩ {X<x, Y<y, Z<z}| for the unit ball by 2-D adaptive quadrature of the chord length."""
    def chord(t, s):
        h2 = 1.0 - s * s - t * t
        if h2 <= 0.0:
            return 0.0
        h = np.sqrt(h2)
        return max(0.0, min(z, h) + h)

    def inner(s):
        top = min(y, np.sqrt(max(1.0 - s * s, 0.0)))
        lo = -np.sqrt(max(1.0 - s * s, 0.0))
        if top <= lo:
            return 0.0
        # kink where the chord is cut by z: t² = 1 − s² − z²
        pts = []
        k2 = 1.0 - s * s - z * z
        if k2 > 0:
            pts = [p for p in (-np.sqrt(k2), np.sqrt(k2)) if lo < p < top]
        return integrate.quad(chord, lo, top, args=(s,), points=pts or None, epsabs=1e-13,
                              epsrel=1e-12, limit=200)[0]

    return integrate.quad(inner, -1.0, min(x, 1.0), epsabs=1e-12, epsrel=1e-11, limit=200)[0]


@pytest.mark.parametrize("xyz", [(0.0, 0.0, 0.0), (0.3, 0.2, 0.1), (-0.3, 0.5, -0.2), (0.9, -0.1, 0.2),
                                 (-0.5, -0.5, -0.4), (0.6, 0.6, 0.4), (-0.1, 0.95, 0.7)])
def test_corner_function_matches_quadrature(xyz):
    assert geo.corner_volume(*xyz, 1.0) == pytest.approx(_corner_by_quadrature(*xyz), abs=1e-9)


def test_corner_function_reduces_to_caps_and_symmetry():
    r = 0.37
    for h in (-0.9, -0.3, 0.0, 0.25, 0.8):
        cap_below = geo.sphere_volume(r) - geo.cap_volume(h * r, r)
        assert geo.corner_volume(h * r, 5 * r, 5 * r, r) == pytest.approx(cap_below, rel=1e-13)
        # half and quarter of the cap by symmetry
        assert geo.corner_volume(h * r, 0.0, 5 * r, r) == pytest.approx(cap_below / 2, rel=1e-13)
        assert geo.corner_volume(h * r, 0.0, 0.0, r) == pytest.approx(cap_below / 4, rel=1e-13)
    assert geo.corner_volume(0.0, 0.0, 0.0, r) == pytest.approx(geo.sphere_volume(r) / 8, rel=1e-14)
    assert geo.corner_volume(-r, 0.3 * r, 2 * r, r) == 0.0
    assert geo.corner_volume(2 * r, 3 * r, r, r) == pytest.approx(geo.sphere_volume(r), rel=1e-15)
    # G(x,y,z) + G(-x,y,z) = G(inf, y, z)
    for x, y, z in [(0.2, 0.3, -0.4), (0.7, -0.1, 0.1)]:
        s = geo.corner_volume(x, y, z, 1.0) + geo.corner_volume(-x, y, z, 1.0)
        assert s == pytest.approx(geo.corner_volume(1.0, y, z, 1.0), rel=1e-13)


def test_sphere_box_volume_against_monte_carlo():
    rng = np.random.default_rng(7)
    n_mc = 2_000_000
    p = rng.uniform(-1, 1, (int(n_mc * 2.0), 3))
    p = p[(p * p).sum(axis=1) < 1.0][:n_mc]
    centres = rng.uniform(-1, 1, (6, 3))
    radii = rng.uniform(0.3, 1.0, 6)
    lo, hi = np.array([-0.5, -0.2, -0.7]), np.array([0.4, 0.9, 0.3])
    exact = geo.sphere_box_volume(centres, radii, lo, hi)
    for c, r, v in zip(centres, radii, exact):
        q = c + r * p
        frac = np.mean(np.all((q > lo) & (q < hi), axis=1))
        sigma = np.sqrt(frac * (1 - frac) / n_mc) * V1 * r**3
        assert abs(v - frac * V1 * r**3) < 5 * sigma + 1e-15


def test_sphere_box_volume_limits():
    c = np.array([[0.5, 0.5, 0.5], [0.5, 0.5, 1.0], [0.5, 0.5, 3.0], [1.0, 1.0, 1.0]])
    r = np.array([0.2, 0.2, 0.2, 0.3])
    v = geo.sphere_box_volume(c, r, [0, 0, 0], [1, 1, 1])
    vs = geo.sphere_volume(r)
    np.testing.assert_allclose(v, [vs[0], vs[1] / 2, 0.0, vs[3] / 8], rtol=1e-13, atol=1e-18)


def test_lens_volume():
    r1, r2 = 1.0, 0.6
    # limits
    assert geo.sphere_lens_volume(2.0, r1, r2) == 0.0
    assert geo.sphere_lens_volume(0.3, r1, r2) == pytest.approx(V1 * r2**3)
    # equal spheres: π (4r + d)(2r − d)² / 12
    r, d = 0.5, 0.4
    assert geo.sphere_lens_volume(d, r, r) == pytest.approx(np.pi * (4 * r + d) * (2 * r - d) ** 2 / 12)
    # against a Monte Carlo estimate
    rng = np.random.default_rng(3)
    n = 2_000_000
    d = 1.1
    p = rng.uniform(-1, 1, (2 * n, 3))
    p = p[(p * p).sum(axis=1) < 1.0][:n] * r2 + np.array([d, 0, 0])
    frac = np.mean((p * p).sum(axis=1) < r1 * r1)
    mc = frac * V1 * r2**3
    sigma = np.sqrt(frac * (1 - frac) / n) * V1 * r2**3
    assert abs(geo.sphere_lens_volume(d, r1, r2) - mc) < 5 * sigma
    # vectorised
    out = geo.sphere_lens_volume(np.array([0.1, 1.1, 3.0]), r1, r2)
    assert out.shape == (3,) and out[2] == 0.0


@pytest.mark.parametrize("ratio", [0.5, 0.73, 1.0, 2.0, 3.3, 5.0, 8.3, 20.0])
def test_deposit_conserves_total_volume(ratio):
    """R = cell size / diameter; random polydisperse spheres well inside a grid whose origin is
    not aligned with anything."""
    rng = np.random.default_rng(int(ratio * 100))
    d_mean = 0.01
    h = ratio * d_mean
    n = max(3, int(np.ceil(0.1 / h)) + 2)
    origin = np.array([-0.0123, 0.0031, -0.0457])
    edges = [origin[k] + np.arange(n + 1) * h for k in range(3)]
    span_lo, span_hi = origin + h + 0.01, origin + n * h - h - 0.01
    radii = rng.uniform(0.25, 1.0, 300) * d_mean
    centres = rng.uniform(span_lo, np.maximum(span_hi, span_lo + 1e-9), (300, 3))
    res = geo.deposit_sphere_volumes(edges, centres, radii)
    total = geo.sphere_volume(radii).sum()
    assert abs(res.volume.sum() - total) <= 1e-12 * total
    assert abs(res.outside) <= 1e-12 * total
    assert res.volume.min() >= -1e-15 * total


def test_deposit_matches_box_volumes_and_reports_outside():
    rng = np.random.default_rng(11)
    edges = [np.linspace(0, 1, 5), np.linspace(0, 1, 4), np.linspace(0, 0.5, 3)]
    centres = rng.uniform(0, [1, 1, 0.5], (40, 3))
    radii = rng.uniform(0.05, 0.3, 40)
    res = geo.deposit_sphere_volumes(edges, centres, radii, weights=np.ones(40))
    expected = np.zeros(res.volume.shape)
    for i in range(4):
        for j in range(3):
            for k in range(2):
                lo = [edges[0][i], edges[1][j], edges[2][k]]
                hi = [edges[0][i + 1], edges[1][j + 1], edges[2][k + 1]]
                expected[i, j, k] = geo.sphere_box_volume(centres, radii, lo, hi).sum()
    np.testing.assert_allclose(res.volume, expected, rtol=1e-12, atol=1e-16)
    inside = geo.sphere_box_volume(centres, radii, [0, 0, 0], [1, 1, 0.5]).sum()
    assert res.outside == pytest.approx(geo.sphere_volume(radii).sum() - inside, rel=1e-12)
    # weight 1 deposits the volume fraction: sums to the fraction of each sphere inside
    assert res.weights[..., 0].sum() == pytest.approx(
        (geo.sphere_box_volume(centres, radii, [0, 0, 0], [1, 1, 0.5]) / geo.sphere_volume(radii)).sum(),
        rel=1e-12)
