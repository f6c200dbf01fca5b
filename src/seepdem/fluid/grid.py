"""Structured fluid grid over an axis-aligned box.

Cells are uniform along each axis (the spacing may differ between axes). Cell-centred arrays
have shape ``grid.shape = (nx, ny, nz)``; a flat cell index is the C-order index
``(i * ny + j) * nz + k``. Faces are named ``xmin, xmax, ymin, ymax, zmin, zmax``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._validate import finite_array, one_of, positive

FACES = ("xmin", "xmax", "ymin", "ymax", "zmin", "zmax")


def face_axis(face: str) -> tuple[int, int]:
    """(axis, side) of a face name: side 0 for the min face, 1 for the max face."""
    one_of("face", face, FACES)
    i = FACES.index(face)
    return i // 2, i % 2


@dataclass(frozen=True, eq=False)
class Grid:
    """A structured grid of ``shape`` cells over the box [lo, hi].

    Attributes:
        lo, hi: (3,) box corners [m].
        shape: cell counts (nx, ny, nz).
    """

    lo: np.ndarray
    hi: np.ndarray
    shape: tuple[int, int, int]

    @property
    def spacing(self) -> np.ndarray:
        """(3,) cell sizes [m]."""
        return (self.hi - self.lo) / np.asarray(self.shape, dtype=float)

    @property
    def n_cells(self) -> int:
        return int(np.prod(self.shape))

    @property
    def cell_volume(self) -> float:
        """Volume of one cell [m³]."""
        return float(np.prod(self.spacing))

    @property
    def volume(self) -> float:
        """Volume of the box [m³]."""
        return float(np.prod(self.hi - self.lo))

    @property
    def face_areas(self) -> np.ndarray:
        """(3,) area [m²] of one cell face normal to x, y, z."""
        h = self.spacing
        return np.array([h[1] * h[2], h[0] * h[2], h[0] * h[1]])

    def edges(self, axis: int) -> np.ndarray:
        """Cell-face coordinates [m] along ``axis`` (n + 1 values)."""
        return np.linspace(self.lo[axis], self.hi[axis], self.shape[axis] + 1)

    def centers_1d(self, axis: int) -> np.ndarray:
        """Cell-centre coordinates [m] along ``axis``."""
        e = self.edges(axis)
        return 0.5 * (e[:-1] + e[1:])

    def centers(self) -> np.ndarray:
        """(nx, ny, nz, 3) cell-centre coordinates [m]."""
        cx, cy, cz = (self.centers_1d(a) for a in range(3))
        return np.stack(np.meshgrid(cx, cy, cz, indexing="ij"), axis=-1)

    def face_area(self, face: str) -> float:
        """Total area [m²] of a boundary face of the box."""
        axis, _ = face_axis(face)
        ext = self.hi - self.lo
        return float(np.prod(np.delete(ext, axis)))

    def face_shape(self, face: str) -> tuple[int, int]:
        """Shape of the cell layer touching a boundary face (the two other axes)."""
        axis, _ = face_axis(face)
        return tuple(s for a, s in enumerate(self.shape) if a != axis)

    def opening_fraction(self, face: str, center, radius: float, samples: int = 1024) -> np.ndarray:
        """Open share of each cell of a boundary face's layer (``face_shape``) for a round
        opening of ``radius`` [m] centred at ``center`` (a point [m]; its coordinate along the
        face's axis is ignored): the area of the disc inside each face cell over the cell's face
        area, integrated over ``samples`` strips per cell (relative error ~1 / samples²).
        For ``Pressure(open_fraction=...)``."""
        axis, _ = face_axis(face)
        c = finite_array("center", center).reshape(-1)
        if c.shape != (3,):
            raise ValueError(f"center: expected 3 numbers, got shape {c.shape}")
        r = float(positive("radius", radius))
        a, b = (d for d in range(3) if d != axis)
        ea, eb = self.edges(a), self.edges(b)
        ha = float(self.spacing[a])
        # midpoints of the strips across axis a, cell by cell: (na, samples)
        u = ea[:-1, None] + (np.arange(samples) + 0.5)[None, :] * (ha / samples)
        half = np.sqrt(np.maximum(r * r - (u - c[a]) ** 2, 0.0))      # half chord along b
        lo, hi = c[b] - half, c[b] + half
        # chord length inside each cell row j: (na, samples, nb)
        inside = np.clip(np.minimum(hi[..., None], eb[None, None, 1:]) -
                         np.maximum(lo[..., None], eb[None, None, :-1]), 0.0, None)
        area = inside.sum(axis=1) * (ha / samples)
        return np.clip(area / (ha * float(self.spacing[b])), 0.0, 1.0)

    def cell_index(self, points) -> np.ndarray:
        """(N, 3) integer cell indices of points [m], clamped to the grid (a point on or beyond
        the boundary belongs to the boundary cell)."""
        p = np.asarray(points, dtype=float).reshape(-1, 3)
        idx = np.floor((p - self.lo) / self.spacing).astype(np.int64)
        return np.clip(idx, 0, np.asarray(self.shape) - 1)

    def flat_index(self, points) -> np.ndarray:
        """(N,) flat C-order cell index of points [m] (clamped like ``cell_index``)."""
        ijk = self.cell_index(points)
        return np.ravel_multi_index(ijk.T, self.shape)

    def contains(self, points) -> np.ndarray:
        """(N,) True where a point lies inside [lo, hi)."""
        p = np.asarray(points, dtype=float).reshape(-1, 3)
        return np.all((p >= self.lo) & (p < self.hi), axis=1)


def make_grid(lo, hi, shape=None, cell_size=None) -> Grid:
    """Structured grid over the box [lo, hi] by cell counts or by (approximate) cell sizes.

    Args:
        lo, hi: (3,) box corners [m], hi > lo on every axis.
        shape: cell counts per axis (an int for all three, or three ints).
        cell_size: target cell size [m] (a number or three); the count per axis is
            round(extent / size), at least 1, so the cells tile the box exactly.

    Exactly one of ``shape`` and ``cell_size`` must be given.
    """
    lo = finite_array("lo", lo).reshape(-1)
    hi = finite_array("hi", hi).reshape(-1)
    if lo.shape != (3,) or hi.shape != (3,):
        raise ValueError(f"lo, hi: expected 3 numbers each, got shapes {lo.shape}, {hi.shape}")
    if np.any(hi <= lo):
        raise ValueError(f"hi = {hi.tolist()} must exceed lo = {lo.tolist()} on every axis")
    if (shape is None) == (cell_size is None):
        raise ValueError("give exactly one of shape (cell counts) and cell_size [m]")
    if shape is not None:
        s = np.broadcast_to(np.asarray(shape), (3,))
        if not np.all(np.equal(np.mod(s, 1), 0)) or np.any(s < 1):
            raise ValueError(f"shape = {shape!r}: cell counts must be integers >= 1")
        s = tuple(int(v) for v in s)
    else:
        h = np.broadcast_to(finite_array("cell_size", cell_size), (3,))
        if np.any(h <= 0):
            raise ValueError(f"cell_size = {cell_size!r}: must be > 0")
        s = tuple(int(max(1, round(float(e / d)))) for e, d in zip(hi - lo, h))
    return Grid(lo=lo.copy(), hi=hi.copy(), shape=s)
