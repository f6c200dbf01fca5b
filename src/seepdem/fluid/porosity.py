"""Porosity of the fluid cells from the particles.

Two methods (METHOD.md, "Coarse-grid fluid"):

* ``"exact"`` (default): each sphere's volume is split among the cells it intersects by the
  analytic sphere–box intersection (``seepdem.geometry``), so the total solid volume on the grid
  equals Σ (4/3) π r³ to round-off for any ratio R = cell size / particle diameter;
* ``"centre"``: the goaf study's centre method, φ = 1 − Σ V_p / V_cell over the particles whose
  centre lies in the cell, floored at 0.005, with the study's optional porosity correction
  factor c = φ_model / mean(φ_cells) applied to every cell. Known to be wrong for small R (a big
  sphere lands whole in one cell) and for low porosity: a ``FluidAccuracyWarning`` is issued when
  R < 3 or the mean porosity < 0.25.

Overlapping spheres (DEM contacts overlap slightly) would count their common lens twice. The
total lens volume is always computed and reported (``PorosityField.overlap_volume``); with
``overlap="subtract"`` the lens volumes are removed from the cells holding the lens centres.

Two implementations of the same arithmetic: ``backend="cpp"`` (default; the core's
``cpp/seepdem/coupling/porosity.hpp``, OpenMP over ``threads`` with per-thread partial grids
added in thread order, so a given thread count is bit-identical) and ``backend="python"`` (the
numpy reference, ``seepdem.geometry``). They agree to round-off (the tests hold them to 1e-12).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from .. import _core, geometry
from .._validate import finite_array, in_range, one_of, whole_number
from .errors import FluidAccuracyWarning
from .grid import Grid

METHODS = ("exact", "centre")
BACKENDS = ("cpp", "python")

CENTRE_MIN_RATIO = 3.0
CENTRE_MIN_POROSITY = 0.25
EXACT_MIN_RATIO = 1.0
EMPTY_CELL = 1e-12          # solid fraction below which a cell's Sauter diameter is the global one


@dataclass
class PorosityField:
    """Porosity and what went into it.

    Attributes:
        porosity: (nx, ny, nz) porosity φ [-] after the floor and any correction.
        solid_volume: (nx, ny, nz) particle volume assigned to each cell [m³] (after the overlap
            subtraction when asked for; before the floor and the correction).
        sauter_diameter: (nx, ny, nz) Sauter-mean diameter d32 = 2 Σ w r³ / Σ w r² of the
            particles in each cell [m] (w: the fraction of a particle's volume in the cell);
            cells without particles (solid fraction <= 1e-12) get the Sauter mean of all particles.
        method: "exact" or "centre".
        correction: the porosity correction factor applied (1.0 when none).
        overlap_volume: total volume of the pairwise lenses of overlapping spheres [m³].
        outside_volume: particle volume outside the grid [m³].
        total_volume: Σ (4/3) π r³ [m³].
        ratio: R = smallest cell size / largest particle diameter.
    """

    porosity: np.ndarray
    solid_volume: np.ndarray
    sauter_diameter: np.ndarray
    method: str
    correction: float
    overlap_volume: float
    outside_volume: float
    total_volume: float
    ratio: float

    @property
    def mean_porosity(self) -> float:
        return float(self.porosity.mean())


def pair_overlaps(centers, radii, pairs=None):
    """Overlapping sphere pairs and their lens volumes.

    Args:
        centers: (N, 3) [m]. radii: (N,) [m].
        pairs: optional (i, j) candidate index arrays (a superset of the overlapping pairs);
            default: every pair closer than twice the largest radius, by k-d tree.

    Returns:
        (i, j, volume, lens_centre): index arrays with i < j, the lens volumes [m³]
        (``geometry.sphere_lens_volume``) and (M, 3) points on the segment between the centres at
        the plane of the intersection circle [m].
    """
    from scipy.spatial import cKDTree

    c = np.asarray(centers, dtype=float).reshape(-1, 3)
    r = np.asarray(radii, dtype=float).reshape(-1)
    if c.shape[0] < 2:
        e = np.zeros(0, dtype=np.int64)
        return e, e, np.zeros(0), np.zeros((0, 3))
    if pairs is None:
        found = cKDTree(c).query_pairs(2.0 * float(r.max()), output_type="ndarray")
        i, j = found[:, 0], found[:, 1]
    else:
        a, b = (np.asarray(x, dtype=np.int64) for x in pairs)
        i, j = np.minimum(a, b), np.maximum(a, b)
    if i.size == 0:
        e = np.zeros(0, dtype=np.int64)
        return e, e, np.zeros(0), np.zeros((0, 3))
    dvec = c[j] - c[i]
    d = np.linalg.norm(dvec, axis=1)
    keep = d < r[i] + r[j]
    i, j, dvec, d = i[keep], j[keep], dvec[keep], d[keep]
    vol = np.asarray(geometry.sphere_lens_volume(d, r[i], r[j]), dtype=float).reshape(-1)
    dsafe = np.where(d > 0, d, 1.0)
    t = np.clip((d * d + r[i] ** 2 - r[j] ** 2) / (2.0 * dsafe), 0.0, d)
    centre = c[i] + (t / dsafe)[:, None] * dvec
    return i, j, vol, centre


def compute_porosity(grid: Grid, centers, radii, *, method: str = "exact", floor: float = 0.005,
                     correction=False, overlap: str = "report", warn: bool = True,
                     pairs=None, backend: str = "cpp", threads: int = 1) -> PorosityField:
    """Porosity of every cell of ``grid`` from spheres.

    Args:
        grid: the fluid grid.
        centers: (N, 3) sphere centres [m].
        radii: (N,) sphere radii [m].
        method: "exact" (analytic sphere–box volumes, default) or "centre" (goaf study).
        floor: lower bound of the porosity [-] (the study's 0.005); keeps cells well posed.
        correction: the centre method's porosity correction factor c = φ_model / mean(φ):
            False (none), True (φ_model = 1 − Σ V_p / V_grid of the particles inside the grid)
            or a number (φ_model given). The corrected porosity is clipped to [floor, 1].
        pairs: optional (i, j) index arrays of candidate pairs (a superset of the overlapping
            ones, e.g. a DEM neighbour list); without them a k-d tree finds the pairs.
        overlap: "report" (compute the total lens volume of overlapping pairs) or "subtract"
            (also remove each lens volume from the cell holding the lens centre).
        warn: issue ``FluidAccuracyWarning`` where the method is known to be inaccurate.
        backend: "cpp" (the C++ core, default) or "python" (the numpy reference).
        threads: OpenMP threads of the C++ backend (results are bit-identical for a given count).

    Returns:
        PorosityField.
    """
    one_of("method", method, METHODS)
    one_of("backend", backend, BACKENDS)
    whole_number("threads", threads, 1)
    if overlap not in ("report", "subtract"):
        raise ValueError(f"overlap = {overlap!r}: must be 'report' or 'subtract'")
    floor = in_range("floor", floor, 0.0, 1.0, hi_open=True)
    c = finite_array("centers", centers, (3,)).reshape(-1, 3)
    r = finite_array("radii", radii).reshape(-1)
    if r.shape[0] != c.shape[0]:
        raise ValueError(f"radii: expected {c.shape[0]} values (one per centre), got {r.shape[0]}")
    if np.any(r <= 0):
        raise ValueError("radii: every radius must be > 0")
    vcell = grid.cell_volume
    shape = grid.shape
    edges = [grid.edges(a) for a in range(3)]
    total = float(geometry.sphere_volume(r).sum())

    if backend == "cpp":
        c = np.ascontiguousarray(c)
        r = np.ascontiguousarray(r)
        vol, w2, w3, _, _ = _core.deposit_spheres(
            *edges, grid.lo.tolist(), grid.hi.tolist(), grid.spacing.tolist(), c, r,
            _core.POROSITY_EXACT if method == "exact" else _core.POROSITY_CENTRE, int(threads))
        solid, w2, w3 = vol.reshape(shape), w2.reshape(shape), w3.reshape(shape)
        outside = total - float(solid.sum())
    elif method == "exact":
        dep = geometry.deposit_sphere_volumes(edges, c, r, weights=np.stack([r**2, r**3], axis=1))
        solid = dep.volume
        w2, w3 = dep.weights[..., 0], dep.weights[..., 1]
        outside = dep.outside
    else:
        inside = grid.contains(c)
        flat = grid.flat_index(c[inside])
        n = grid.n_cells
        vp = geometry.sphere_volume(r[inside])
        solid = np.bincount(flat, weights=vp, minlength=n).reshape(shape)
        w2 = np.bincount(flat, weights=r[inside] ** 2, minlength=n).reshape(shape)
        w3 = np.bincount(flat, weights=r[inside] ** 3, minlength=n).reshape(shape)
        outside = total - float(vp.sum())

    if backend == "cpp":
        overlap_volume, lens_cells = _lens_volumes_cpp(grid, c, r, pairs, overlap == "subtract", int(threads))
        if lens_cells is not None:
            solid = solid - lens_cells.reshape(shape)
    else:
        _, _, lens, lens_centre = pair_overlaps(c, r, pairs=pairs)
        overlap_volume = float(lens.sum())
        if overlap == "subtract" and lens.size:
            at = grid.contains(lens_centre)
            solid = solid - np.bincount(grid.flat_index(lens_centre[at]), weights=lens[at],
                                        minlength=grid.n_cells).reshape(shape)

    d_all = 2.0 * float(np.sum(r**3) / np.sum(r**2)) if r.size else np.nan
    # a cell whose solid volume is round-off (a sphere grazing its face) counts as empty
    holds = (w2 > 0) & (solid > EMPTY_CELL * vcell)
    with np.errstate(invalid="ignore", divide="ignore"):
        d32 = np.where(holds, 2.0 * w3 / np.where(holds, w2, 1.0), d_all)

    phi = np.maximum(1.0 - solid / vcell, floor)
    factor = 1.0
    if correction is not False and correction is not None:
        if method != "centre":
            raise ValueError("correction: the porosity correction factor belongs to the centre method; "
                             "the exact method needs none")
        if correction is True:
            phi_model = 1.0 - (total - outside) / grid.volume
        else:
            phi_model = in_range("correction", correction, 0.0, 1.0)
        factor = phi_model / float(phi.mean())
        phi = np.clip(phi * factor, floor, 1.0)
    phi = np.minimum(phi, 1.0)

    ratio = float(grid.spacing.min() / (2.0 * r.max())) if r.size else np.inf
    field = PorosityField(porosity=phi, solid_volume=solid, sauter_diameter=d32, method=method,
                          correction=factor, overlap_volume=overlap_volume, outside_volume=outside,
                          total_volume=total, ratio=ratio)
    if warn and r.size:
        _warn_accuracy(field)
    return field


def _lens_volumes_cpp(grid, c, r, pairs, per_cell, threads):
    """Total lens volume of the overlapping pairs (candidates ``pairs`` or a k-d tree's) and, with
    ``per_cell``, the lens volume per cell of the lens centres, by the C++ core."""
    if c.shape[0] < 2:
        return 0.0, (np.zeros(grid.n_cells) if per_cell else None)
    if pairs is None:
        from scipy.spatial import cKDTree

        found = cKDTree(c).query_pairs(2.0 * float(r.max()), output_type="ndarray")
        i, j = found[:, 0], found[:, 1]
    else:
        i, j = pairs
    i = np.ascontiguousarray(i, dtype=np.int64).reshape(-1)
    j = np.ascontiguousarray(j, dtype=np.int64).reshape(-1)
    return _core.lens_volumes(grid.lo.tolist(), grid.hi.tolist(), grid.spacing.tolist(), list(grid.shape), c, r,
                              i, j, per_cell, threads)


def _warn_accuracy(field: PorosityField) -> None:
    mean_phi = field.mean_porosity
    if field.method == "centre" and (field.ratio < CENTRE_MIN_RATIO or mean_phi < CENTRE_MIN_POROSITY):
        warnings.warn(
            f"centre-method porosity with R = cell size / particle diameter = {field.ratio:.3g} and mean "
            f"porosity {mean_phi:.3g}: the goaf study found this method inaccurate for R < "
            f"{CENTRE_MIN_RATIO:g} or porosity < {CENTRE_MIN_POROSITY:g} (errors over 100 % below "
            "porosity 0.1); use method='exact'", FluidAccuracyWarning, stacklevel=3)
    if field.method == "exact" and field.ratio < EXACT_MIN_RATIO:
        warnings.warn(
            f"cells are smaller than the particles (R = {field.ratio:.3g} < {EXACT_MIN_RATIO:g}): the "
            "porosity is then a local volume fraction, not the average over many grains that "
            "Kozeny–Carman and the drag laws assume", FluidAccuracyWarning, stacklevel=3)
    if field.total_volume > 0 and field.overlap_volume > 0.01 * field.total_volume:
        warnings.warn(
            f"overlapping spheres share {field.overlap_volume:.3e} m³ "
            f"({100 * field.overlap_volume / field.total_volume:.2g} % of the solid volume), counted "
            "twice in the porosity unless overlap='subtract'", FluidAccuracyWarning, stacklevel=3)
