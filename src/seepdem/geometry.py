"""Exact volumes of spheres cut by axis-aligned planes, boxes and other spheres.

Everything here is closed form and vectorised over numpy arrays. The building block is the
*corner function* of a ball of radius r centred at the origin,

    G(x, y, z) = |B_r ∩ {X < x, Y < y, Z < z}|,

from which the volume of the ball in an axis-aligned box [lo, hi] follows by inclusion–exclusion
over the box's 8 corners:

    |B ∩ box| = Σ_{corners c} (−1)^{#lo-coordinates in c} G(c − centre).

Summed over the cells of a grid, the corner terms of neighbouring cells cancel (the sum
telescopes), so the volume deposited onto a grid equals the sphere volume to round-off for
ANY cell size; only G at coordinates ≥ r (= the full marginal volume) survives.

G is reduced, by the reflection symmetry of the ball, to the volume beyond one, two or three
planes at non-negative distances a, b, c from the centre (unit ball):

    V1(a)       = π (1 − a)² (2 + a) / 3                       (cap)
    V2(a, b)    = |B ∩ {X > a, Y > b}|                         (wedge)
    V3(a, b, c) = |B ∩ {X > a, Y > b, Z > c}|                  (corner)

V2 and V3 follow from the divergence theorem, V = (1/3) ∮ x·n dS: the spherical part of the
boundary contributes 1/3 of its area (x·n = 1), a planar face at X = a contributes −a/3 times
its area. The area S of the spherical patch (a polygon of small-circle arcs) is given by
Gauss–Bonnet, S = 2π − Σ (π − γ_k) − Σ ∫ κ_g ds, with κ_g = a/√(1 − a²) on the circle X = a,
so that ∫ κ_g ds = a Δφ (Δφ the arc's angle about the X axis), and γ_k the interior angle at a
vertex where X = a and Y = b meet, γ = atan2(√(1 − a² − b²), a b). This is the construction of
Strobl, Formella & Pöschel, "Exact calculation of the overlap volume of spheres and mesh
elements", J. Comput. Phys. 311 (2016) 158–172, doi:10.1016/j.jcp.2016.02.003, specialised to
axis-aligned planes (closed forms written out here, not taken from their code).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    "DepositResult",
    "cap_volume",
    "corner_volume",
    "deposit_sphere_volumes",
    "sphere_box_volume",
    "sphere_lens_volume",
    "sphere_volume",
]

_FOUR_THIRDS_PI = 4.0 * np.pi / 3.0


def sphere_volume(radii):
    """Volume (4/3) π r³ [m³] of spheres of radius ``radii`` [m]."""
    r = np.asarray(radii, dtype=float)
    return _FOUR_THIRDS_PI * r**3


def cap_volume(h, radii):
    """Volume [m³] of the part of a sphere of radius ``radii`` [m] beyond a plane at signed
    distance ``h`` [m] from its centre: π (r − h)² (2r + h) / 3 for |h| ≤ r, the whole sphere
    for h ≤ −r, 0 for h ≥ r."""
    r = np.asarray(radii, dtype=float)
    a = np.clip(np.asarray(h, dtype=float) / r, -1.0, 1.0)
    return r**3 * np.pi * (1.0 - a) ** 2 * (2.0 + a) / 3.0


# ----------------------------------------------------------------------------------------
# Unit-ball building blocks (arguments are distances from the centre, radius 1, a, b, c >= 0)
# ----------------------------------------------------------------------------------------
def _v1(a):
    """|B ∩ {X > a}|, a in [0, 1]."""
    return np.pi * (1.0 - a) ** 2 * (2.0 + a) / 3.0


def _v2(a, b):
    """|B ∩ {X > a, Y > b}|, a, b >= 0 (0 when a² + b² >= 1)."""
    zab2 = 1.0 - a * a - b * b
    inside = zab2 > 0.0
    zab = np.sqrt(np.where(inside, zab2, 0.0))
    phi_a = np.arctan2(zab, b)          # half arc angle on the circle X = a (about the X axis)
    phi_b = np.arctan2(zab, a)          # half arc angle on the circle Y = b
    gamma = np.arctan2(zab, a * b)      # interior angle at the two vertices (a, b, ±zab)
    # Gauss–Bonnet: two vertices, two arcs
    s = 2.0 * gamma - 2.0 * a * phi_a - 2.0 * b * phi_b
    # planar faces: circular segments {Y > b} of the disc X = a (radius² 1 − a²) and vice versa
    area_x = (1.0 - a * a) * phi_a - b * zab
    area_y = (1.0 - b * b) * phi_b - a * zab
    v = (s - a * area_x - b * area_y) / 3.0
    return np.where(inside, v, 0.0)


def _v3(a, b, c):
    """|B ∩ {X > a, Y > b, Z > c}|, a, b, c >= 0 (0 when a² + b² + c² >= 1)."""
    inside = a * a + b * b + c * c < 1.0
    zab = np.sqrt(np.maximum(1.0 - a * a - b * b, 0.0))     # Z of the vertex X = a, Y = b
    yac = np.sqrt(np.maximum(1.0 - a * a - c * c, 0.0))     # Y of the vertex X = a, Z = c
    xbc = np.sqrt(np.maximum(1.0 - b * b - c * c, 0.0))     # X of the vertex Y = b, Z = c
    g_ab = np.arctan2(zab, a * b)
    g_ac = np.arctan2(yac, a * c)
    g_bc = np.arctan2(xbc, b * c)
    # arc angles: on X = a from (Y, Z) = (yac, c) to (b, zab); on Y = b from (Z, X) = (zab, a)
    # to (c, xbc); on Z = c from (X, Y) = (xbc, b) to (a, yac)
    d_a = np.arctan2(zab, b) - np.arctan2(c, yac)
    d_b = np.arctan2(xbc, c) - np.arctan2(a, zab)
    d_c = np.arctan2(yac, a) - np.arctan2(b, xbc)
    s = g_ab + g_ac + g_bc - np.pi - a * d_a - b * d_b - c * d_c
    # planar faces: disc sector minus the two triangles plus the rectangle
    area_a = 0.5 * ((1.0 - a * a) * d_a - c * yac - b * zab) + b * c
    area_b = 0.5 * ((1.0 - b * b) * d_b - a * zab - c * xbc) + c * a
    area_c = 0.5 * ((1.0 - c * c) * d_c - b * xbc - a * yac) + a * b
    v = (s - a * area_a - b * area_b - c * area_c) / 3.0
    return np.where(inside, np.maximum(v, 0.0), 0.0)


def _unit_corner(x, y, z):
    """G for the unit ball: |B ∩ {X < x, Y < y, Z < z}|, arguments clipped to [−1, 1].

    [X < x] = H(x) − s(x) [X > |x|] with s = +1 for x >= 0 (H = 1) and s = −1 for x < 0
    (H = 0), by reflection. Expanding the product over the three axes gives a sum of the
    ball, caps, wedges and the corner, each with a sign. Broadcasting keeps the caps on
    1-D and the wedges on 2-D sub-lattices when x, y, z are open grids.
    """
    x = np.clip(x, -1.0, 1.0)
    y = np.clip(y, -1.0, 1.0)
    z = np.clip(z, -1.0, 1.0)
    sx, sy, sz = np.where(x >= 0, 1.0, -1.0), np.where(y >= 0, 1.0, -1.0), np.where(z >= 0, 1.0, -1.0)
    hx, hy, hz = (sx + 1.0) * 0.5, (sy + 1.0) * 0.5, (sz + 1.0) * 0.5
    ax, ay, az = np.abs(x), np.abs(y), np.abs(z)
    g = _FOUR_THIRDS_PI * hx * hy * hz
    g = g - sx * _v1(ax) * hy * hz - sy * _v1(ay) * hx * hz - sz * _v1(az) * hx * hy
    g = g + sx * sy * _v2(ax, ay) * hz + sx * sz * _v2(ax, az) * hy + sy * sz * _v2(ay, az) * hx
    g = g - sx * sy * sz * _v3(ax, ay, az)
    return g


def corner_volume(x, y, z, radii):
    """The corner function G [m³]: volume of a ball of radius ``radii`` [m] centred at the
    origin that lies in {X < x, Y < y, Z < z} (x, y, z [m], broadcast together)."""
    r = np.asarray(radii, dtype=float)
    return r**3 * _unit_corner(np.asarray(x, float) / r, np.asarray(y, float) / r,
                               np.asarray(z, float) / r)


def sphere_box_volume(centers, radii, lo, hi):
    """Exact volume [m³] of each sphere inside the axis-aligned box [lo, hi].

    Args:
        centers: (N, 3) sphere centres [m].
        radii: (N,) sphere radii [m] (> 0).
        lo, hi: (3,) box corners [m] (also broadcastable to (N, 3): one box per sphere).

    Returns:
        (N,) volumes, by 8-term inclusion–exclusion of the corner function G.
    """
    c = np.atleast_2d(np.asarray(centers, dtype=float))
    r = np.asarray(radii, dtype=float).reshape(-1)
    lo = np.broadcast_to(np.asarray(lo, dtype=float), c.shape)
    hi = np.broadcast_to(np.asarray(hi, dtype=float), c.shape)
    rr = r[:, None]
    u0 = (lo - c) / rr
    u1 = (hi - c) / rr
    u1 = np.maximum(u1, u0)  # an empty box gives 0
    total = np.zeros(c.shape[0])
    for ix, sx in ((u1[:, 0], 1.0), (u0[:, 0], -1.0)):
        for iy, sy in ((u1[:, 1], 1.0), (u0[:, 1], -1.0)):
            for iz, sz in ((u1[:, 2], 1.0), (u0[:, 2], -1.0)):
                total += sx * sy * sz * _unit_corner(ix, iy, iz)
    return np.maximum(total, 0.0) * r**3


def sphere_lens_volume(d, r1, r2):
    """Volume [m³] of the intersection of two spheres of radii ``r1``, ``r2`` [m] whose centres
    are ``d`` [m] apart (vectorised, broadcast):

        V = π (r1 + r2 − d)² (d² + 2 d (r1 + r2) − 3 (r1 − r2)²) / (12 d)

    for |r1 − r2| < d < r1 + r2; the smaller sphere's volume when one contains the other
    (d <= |r1 − r2|); 0 when they do not touch. (Two spherical caps; e.g. Weisstein,
    "Sphere-Sphere Intersection", MathWorld.)
    """
    d = np.asarray(d, dtype=float)
    r1 = np.asarray(r1, dtype=float)
    r2 = np.asarray(r2, dtype=float)
    d, r1, r2 = np.broadcast_arrays(d, r1, r2)
    s = r1 + r2
    contained = d <= np.abs(r1 - r2)
    touching = (d < s) & ~contained
    dd = np.where(touching, d, 1.0)
    lens = np.pi * (s - dd) ** 2 * (dd * dd + 2.0 * dd * s - 3.0 * (r1 - r2) ** 2) / (12.0 * dd)
    small = _FOUR_THIRDS_PI * np.minimum(r1, r2) ** 3
    out = np.where(touching, lens, np.where(contained, small, 0.0))
    return out if out.ndim else float(out)


# ----------------------------------------------------------------------------------------
# Deposition onto a structured grid
# ----------------------------------------------------------------------------------------
@dataclass
class DepositResult:
    """Per-cell solid volume and the bookkeeping of a deposition (see deposit_sphere_volumes).

    Attributes:
        volume: (nx, ny, nz) solid volume per cell [m³].
        weights: (nx, ny, nz, k) per-cell sums of ``volume fraction × weight_k`` for the extra
            per-sphere weights passed in (None when none were given).
        outside: total sphere volume that lies outside the grid [m³].
        total: total sphere volume Σ (4/3) π r³ [m³].
    """

    volume: np.ndarray
    weights: np.ndarray | None
    outside: float
    total: float


def _plane_index(edges, x):
    """Index of the cell holding x along one axis, clamped to [0, n − 1]."""
    n = edges.size - 1
    return np.clip(np.searchsorted(edges, x, side="right") - 1, 0, n - 1)


def deposit_sphere_volumes(edges, centers, radii, weights=None, chunk=200_000):
    """Split each sphere's volume exactly among the cells of a structured grid.

    For every sphere only the few grid planes within its extent are visited: the corner
    function G is evaluated on the lattice of those planes (clipped to the sphere, so planes
    past the sphere give its full marginal volume) and differenced along the three axes. The
    deposited total therefore telescopes to the sphere volume to round-off for any ratio of
    cell size to diameter; the part of a sphere outside the grid is reported as ``outside``.

    Args:
        edges: three 1-D increasing arrays of cell-face coordinates [m] (n_axis + 1 each).
        centers: (N, 3) sphere centres [m].
        radii: (N,) radii [m].
        weights: optional (N,) or (N, k) per-sphere quantities to deposit in proportion to the
            volume fraction of the sphere in each cell (e.g. r² and r³ for a Sauter mean).
        chunk: spheres processed per batch, to bound memory.

    Returns:
        DepositResult.
    """
    edges = [np.asarray(e, dtype=float) for e in edges]
    shape = tuple(e.size - 1 for e in edges)
    c = np.asarray(centers, dtype=float).reshape(-1, 3)
    r = np.asarray(radii, dtype=float).reshape(-1)
    if weights is not None:
        w = np.asarray(weights, dtype=float)
        w = w.reshape(w.shape[0], -1)
        nw = w.shape[1]
    else:
        w, nw = None, 0
    ncell = int(np.prod(shape))
    vol = np.zeros(ncell)
    wsum = np.zeros((ncell, nw)) if nw else None
    total = float(np.sum(sphere_volume(r)))
    if c.shape[0] == 0:
        return DepositResult(vol.reshape(shape), None if wsum is None else wsum.reshape(shape + (nw,)),
                             0.0, 0.0)

    first = np.stack([_plane_index(edges[d], c[:, d] - r[:] ) for d in range(3)], axis=1)
    last = np.stack([_plane_index(edges[d], c[:, d] + r[:]) for d in range(3)], axis=1)
    span = (last - first + 1).max(axis=1)  # cells per axis to visit (padded to the widest axis)
    strides = np.array([shape[1] * shape[2], shape[2], 1])
    # a sphere wholly inside one cell puts its whole volume there: no corner function needed
    # (on coarse fluid grids that is most spheres)
    whole = span == 1
    for d in range(3):
        whole &= (c[:, d] - r >= edges[d][first[:, d]]) & (c[:, d] + r <= edges[d][first[:, d] + 1])
    if np.any(whole):
        flat1 = first[whole] @ strides
        v1 = sphere_volume(r[whole])
        vol += np.bincount(flat1, weights=v1, minlength=ncell)
        if nw:
            for k in range(nw):
                wsum[:, k] += np.bincount(flat1, weights=w[whole, k], minlength=ncell)
        span = np.where(whole, 0, span)
    # group spheres by span so that each batch is a dense (n, m+1, m+1, m+1) lattice
    for m in np.unique(span[span > 0]):
        sel_all = np.nonzero(span == m)[0]
        per = max(1, chunk // int((m + 1) ** 3))
        for s0 in range(0, sel_all.size, per):
            sel = sel_all[s0:s0 + per]
            off = np.arange(m + 1)
            coords = []
            idx = []
            for d in range(3):
                n = shape[d]
                p = first[sel, d][:, None] + off[None, :]           # plane indices (n_s, m+1)
                # planes past the end of the grid repeat the last face: zero-width cells
                x = edges[d][np.minimum(p, n)]
                coords.append((x - c[sel, d][:, None]) / r[sel][:, None])
                idx.append(p[:, :-1])                                 # cell indices (n_s, m)
            ux = coords[0][:, :, None, None]
            uy = coords[1][:, None, :, None]
            uz = coords[2][:, None, None, :]
            g = _unit_corner(ux, uy, uz)                               # (n_s, m+1, m+1, m+1)
            cell = np.diff(np.diff(np.diff(g, axis=1), axis=2), axis=3)
            cell = cell * (r[sel] ** 3)[:, None, None, None]
            valid = ((idx[0] < shape[0])[:, :, None, None] & (idx[1] < shape[1])[:, None, :, None]
                     & (idx[2] < shape[2])[:, None, None, :])
            flat = (np.minimum(idx[0], shape[0] - 1)[:, :, None, None] * strides[0]
                    + np.minimum(idx[1], shape[1] - 1)[:, None, :, None] * strides[1]
                    + np.minimum(idx[2], shape[2] - 1)[:, None, None, :] * strides[2])
            cell = np.where(valid, cell, 0.0)
            vol += np.bincount(flat.ravel(), weights=cell.ravel(), minlength=ncell)
            if nw:
                frac = cell / sphere_volume(r[sel])[:, None, None, None]
                for k in range(nw):
                    wk = (frac * w[sel, k][:, None, None, None]).ravel()
                    wsum[:, k] += np.bincount(flat.ravel(), weights=wk, minlength=ncell)
    outside = total - float(vol.sum())
    return DepositResult(vol.reshape(shape), None if wsum is None else wsum.reshape(shape + (nw,)),
                         outside, total)
