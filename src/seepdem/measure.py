"""Measurements: regions (porosity, coordination, stress), group statistics, equilibrium
criteria and a time-series recorder.

Regions
    :class:`SphereRegion` and :class:`BoxRegion`, singly or as a :class:`RegionGrid`
    (:func:`region_grid`; the goaf study's 10 layers x 9 points is
    ``region_grid(lo, hi, (3, 3, 10))``).  Porosity comes from the exact volume of every
    sphere inside the region (:func:`seepdem.geometry.sphere_box_volume`,
    :func:`seepdem.geometry.sphere_lens_volume`), not from counting centres:

        n = 1 - sum_p |B_p ∩ Ω| / |Ω|.

    Overlapping balls are not corrected for (their lens is counted twice, as in PFC).

Coordination number
    Z = 2 C / N over the N balls whose centres lie in the region (C: ball-ball contacts;
    a contact with one end outside counts for the inside ball), optionally with wall
    contacts and without rattlers (PFC's "mechanical" coordination number drops balls with
    fewer than two contacts).

Stress (Love 1927; Weber 1966; Christoffersen, Mehrabadi & Nemat-Nasser 1981)
    The average stress of the balls P of a region, compression positive (geomechanics),

        sigma_ij = -(1/V) sum_{p in P} sum_{c in p} (x^c - x^p)_i f^{c,p}_j,

    f^{c,p} the contact force on ball p at contact point x^c.  For a contact between two
    balls of P this is f_i l_j, the branch vector l from one centre to the other (the
    textbook form sigma_ij = (1/V) sum_c f_i^c l_j^c); a contact with one ball outside
    contributes its inside half.  V is the region's volume corrected for the balls cut by its
    boundary, V = sum_{p in P} V_p / (1 - n) (PFC's measurement sphere); for the whole
    assembly give ``volume=`` (e.g. the box between the walls), and then, at static
    equilibrium without body forces, the result equals the mean traction of the walls
    exactly.  Per group: the partial stress of the balls of one group (same V; the partial
    stresses add up to the total).

Group statistics
    :class:`Displacements` follows balls by id from a reference time (mean and maximum
    displacement per group); :class:`MassTracker` keeps mass remaining / lost per group.

Equilibrium
    :class:`DisplacementCriterion` (the goaf study: the mean displacement of a group grows
    by less than 1e-5 m over 10,000 steps) and :class:`ForceRatioCriterion` (PFC's mean
    unbalanced-force ratio, :func:`unbalanced_force_ratio`); :func:`cycle_until` runs a model
    until one holds.

Recorder
    :class:`Recorder` samples named quantities (callables of the model) every ``interval``
    steps into columns and writes CSV.

Units are SI: lengths [m], forces [N], stresses [Pa], masses [kg].
"""
from __future__ import annotations

import csv
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ._validate import finite_array, positive, vector3, whole_number
from .geometry import deposit_sphere_volumes, sphere_box_volume, sphere_lens_volume

__all__ = [
    "BoxRegion", "DisplacementCriterion", "Displacements", "FollowingGrid", "ForceRatioCriterion", "MassTracker",
    "Recorder",
    "RegionGrid", "RunResult", "SphereRegion", "contact_counts", "coordination_number", "cycle_until",
    "group_mass", "porosity", "region_grid", "solid_fraction", "stress", "unbalanced_force_ratio",
]


# ---------------------------------------------------------------------------- sources
def _balls(source, group=None):
    """(positions, radii, group mask or None) from a Model, a Specimen or (positions, radii)."""
    if hasattr(source, "balls") and hasattr(source, "group_index"):          # a Model
        b = source.balls
        x, r = np.asarray(b.position), np.asarray(b.radius)
        mask = None
        if group is not None:
            mask = np.asarray(b.group) == source.group_index(group)
        return x, r, mask
    if hasattr(source, "positions") and hasattr(source, "radii"):            # a Specimen
        x, r = np.asarray(source.positions), np.asarray(source.radii)
        mask = source.select(group) if group is not None else None
        return x, r, mask
    if isinstance(source, tuple) and len(source) == 2:
        if group is not None:
            raise ValueError(f"group = {group!r}: positions and radii alone carry no groups")
        x = finite_array("positions", source[0]).reshape(-1, 3)
        r = finite_array("radii", source[1]).reshape(-1)
        if len(x) != len(r):
            raise ValueError(f"positions, radii: {len(x)} positions but {len(r)} radii")
        return x, r, None
    raise TypeError(f"source: expected a Model, a Specimen or (positions, radii), "
                    f"got {type(source).__name__}")


def _as_model(model, what: str):
    if not (hasattr(model, "contacts") and hasattr(model, "balls")):
        raise TypeError(f"{what}: needs a seepdem.Model (contact forces), got {type(model).__name__}")
    return model


# ---------------------------------------------------------------------------- regions
class _Region:
    volume: float

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        raise NotImplementedError

    def contains(self, x: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def _overlap(self, x, r) -> np.ndarray:
        raise NotImplementedError

    def overlap_volume(self, x, r) -> np.ndarray:
        """(N,) volume of each sphere (centres x [m], radii r [m]) inside the region [m^3]."""
        x = np.asarray(x, float).reshape(-1, 3)
        r = np.asarray(r, float).reshape(-1)
        lo, hi = self.bounds()
        near = np.all((x + r[:, None] > lo) & (x - r[:, None] < hi), axis=1)
        out = np.zeros(len(r))
        if np.any(near):
            out[near] = self._overlap(x[near], r[near])
        return out

    def solid_fraction(self, source, group: str | None = None) -> float:
        """sum_p |B_p ∩ Ω| / |Ω| over all balls, or those of one group [-]."""
        x, r, mask = _balls(source, group)
        if mask is not None:
            x, r = x[mask], r[mask]
        return float(self.overlap_volume(x, r).sum() / self.volume)

    def porosity(self, source) -> float:
        """1 - solid fraction [-] (exact sphere-region overlap volumes)."""
        return 1.0 - self.solid_fraction(source)

    def inside(self, source, group: str | None = None) -> np.ndarray:
        """Indices of the balls whose centres lie in the region."""
        x, _, mask = _balls(source, group)
        sel = self.contains(x)
        if mask is not None:
            sel &= mask
        return np.nonzero(sel)[0]

    def coordination_number(self, model, group: str | None = None, walls: bool = False,
                            mechanical: bool = False) -> float:
        """See :func:`coordination_number`."""
        return coordination_number(model, self, group=group, walls=walls, mechanical=mechanical)

    def stress(self, model, group: str | None = None) -> np.ndarray:
        """(3, 3) Love-Weber average stress [Pa], compression positive (see :func:`stress`)."""
        return stress(model, self, group=group)


@dataclass(frozen=True)
class SphereRegion(_Region):
    """A measurement sphere (PFC's measure).

    Args:
        center: (3,) [m].
        radius: [m].
    """

    center: tuple[float, float, float]
    radius: float

    def __post_init__(self):
        c = vector3("SphereRegion.center", self.center)
        object.__setattr__(self, "center", tuple(float(v) for v in c))
        object.__setattr__(self, "radius", positive("SphereRegion.radius", self.radius))

    @property
    def volume(self) -> float:
        """4/3 pi R^3 [m^3]."""
        return 4.0 / 3.0 * math.pi * self.radius**3

    def bounds(self):
        c = np.array(self.center)
        return c - self.radius, c + self.radius

    def contains(self, x):
        d2 = np.sum((np.asarray(x, float).reshape(-1, 3) - np.array(self.center)) ** 2, axis=1)
        return d2 < self.radius**2

    def _overlap(self, x, r):
        d = np.linalg.norm(x - np.array(self.center), axis=1)
        return np.asarray(sphere_lens_volume(d, self.radius, r), dtype=float).reshape(-1)


@dataclass(frozen=True)
class BoxRegion(_Region):
    """An axis-aligned measurement box [lo, hi) (a centre on ``hi`` belongs to the next box).

    Args:
        lo, hi: (3,) corners [m], hi > lo.
    """

    lo: tuple[float, float, float]
    hi: tuple[float, float, float]

    def __post_init__(self):
        lo, hi = vector3("BoxRegion.lo", self.lo), vector3("BoxRegion.hi", self.hi)
        if np.any(hi <= lo):
            raise ValueError(f"BoxRegion: hi = {hi.tolist()} must exceed lo = {lo.tolist()} on every axis")
        object.__setattr__(self, "lo", tuple(float(v) for v in lo))
        object.__setattr__(self, "hi", tuple(float(v) for v in hi))

    @property
    def volume(self) -> float:
        return float(np.prod(np.subtract(self.hi, self.lo)))

    def bounds(self):
        return np.array(self.lo), np.array(self.hi)

    def contains(self, x):
        x = np.asarray(x, float).reshape(-1, 3)
        return np.all((x >= np.array(self.lo)) & (x < np.array(self.hi)), axis=1)

    def _overlap(self, x, r):
        return sphere_box_volume(x, r, np.array(self.lo), np.array(self.hi))


@dataclass(frozen=True)
class RegionGrid:
    """Regions on a regular grid, ``shape = (nx, ny, nz)``; results come back with that shape.

    Attributes:
        regions: the regions in C order (x slowest).
        shape: (nx, ny, nz).
        edges: the cell faces along x, y, z [m] (the boxes tile [lo, hi]; spheres sit at the
            cell centres).
        kind: "sphere" or "box".
    """

    regions: tuple
    shape: tuple[int, int, int]
    edges: tuple[np.ndarray, np.ndarray, np.ndarray]
    kind: str

    def __len__(self) -> int:
        return len(self.regions)

    def __getitem__(self, ijk) -> _Region:
        return self.regions[int(np.ravel_multi_index(ijk, self.shape))]

    @property
    def centers(self) -> np.ndarray:
        """(nx, ny, nz, 3) region centres [m]."""
        c = [0.5 * (e[1:] + e[:-1]) for e in self.edges]
        return np.stack(np.meshgrid(*c, indexing="ij"), axis=-1)

    def solid_fraction(self, source, group: str | None = None) -> np.ndarray:
        """(nx, ny, nz) solid fractions [-]."""
        x, r, mask = _balls(source, group)
        if mask is not None:
            x, r = x[mask], r[mask]
        if self.kind == "box":                      # the cells tile the grid: one exact pass
            res = deposit_sphere_volumes(self.edges, x, r)
            vol = np.einsum("i,j,k->ijk", *[np.diff(e) for e in self.edges])
            return np.asarray(res.volume) / vol
        return self._sphere_solid(x, r)

    def _sphere_solid(self, x, r, chunk: int = 65536) -> np.ndarray:
        """Solid fraction of every sphere region in one pass: each ball is paired only with
        the regions whose centres lie within R + r of it along every axis (a few per ball),
        and the lens volumes are summed per region."""
        R = self.regions[0].radius
        lo = np.array([e[0] for e in self.edges])
        cell = np.array([e[1] - e[0] for e in self.edges])
        n = np.array(self.shape)
        vol = np.zeros(len(self.regions))
        for s in range(0, len(r), chunk):
            xs, rs = x[s:s + chunk], r[s:s + chunk]
            reach = (R + rs)[:, None]
            i0 = np.maximum(np.ceil((xs - reach - lo) / cell - 0.5).astype(np.int64), 0)
            i1 = np.minimum(np.floor((xs + reach - lo) / cell - 0.5).astype(np.int64), n - 1)
            span = np.maximum(i1 - i0 + 1, 0).max(axis=0)
            if np.any(span == 0):
                continue
            ii = [i0[:, d, None] + np.arange(span[d]) for d in range(3)]       # (k, span_d)
            ok = [ii[d] <= i1[:, d, None] for d in range(3)]
            both = ok[0][:, :, None, None] & ok[1][:, None, :, None] & ok[2][:, None, None, :]
            b, a, c, e = np.nonzero(both)
            if len(b) == 0:
                continue
            I, J, K = ii[0][b, a], ii[1][b, c], ii[2][b, e]
            dx = xs[b, 0] - (lo[0] + (I + 0.5) * cell[0])
            dy = xs[b, 1] - (lo[1] + (J + 0.5) * cell[1])
            dz = xs[b, 2] - (lo[2] + (K + 0.5) * cell[2])
            v = np.asarray(sphere_lens_volume(np.sqrt(dx * dx + dy * dy + dz * dz), R, rs[b]), dtype=float)
            vol += np.bincount((I * n[1] + J) * n[2] + K, weights=v.reshape(-1), minlength=len(vol))
        return (vol / self.regions[0].volume).reshape(self.shape)

    def porosity(self, source) -> np.ndarray:
        """(nx, ny, nz) porosities [-]."""
        return 1.0 - self.solid_fraction(source)

    def coordination_number(self, model, group: str | None = None, walls: bool = False,
                            mechanical: bool = False) -> np.ndarray:
        counts = contact_counts(model, walls=walls)
        return np.array([coordination_number(model, reg, group=group, walls=walls, mechanical=mechanical,
                                             counts=counts) for reg in self.regions]).reshape(self.shape)

    def stress(self, model, group: str | None = None) -> np.ndarray:
        """(nx, ny, nz, 3, 3) Love-Weber stresses [Pa], compression positive."""
        c = model.contacts()
        return np.array([stress(model, reg, group=group, contacts=c) for reg in self.regions]).reshape(
            self.shape + (3, 3))


def region_grid(lo, hi, shape, kind: str = "sphere", radius: float | None = None) -> RegionGrid:
    """A grid of measurement regions over the box [lo, hi].

    The box is cut into nx x ny x nz equal cells; ``kind="box"`` measures the cells
    themselves (they tile the box), ``kind="sphere"`` a sphere at each cell centre of radius
    ``radius`` [m] (default: half the smallest cell side, the largest that keeps the spheres
    apart).  The goaf study's 10 layers along the flow (z) with 9 points each:
    ``region_grid(lo, hi, (3, 3, 10))``; layer k is ``result[:, :, k]``.

    Args:
        lo, hi: (3,) corners [m].
        shape: (nx, ny, nz) whole numbers >= 1.
        kind: "sphere" or "box".
        radius: sphere radius [m].
    """
    lo, hi = vector3("lo", lo), vector3("hi", hi)
    if np.any(hi <= lo):
        raise ValueError(f"region_grid: hi = {hi.tolist()} must exceed lo = {lo.tolist()} on every axis")
    try:
        shp = tuple(int(v) for v in shape)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"shape = {shape!r}: expected three whole numbers >= 1") from exc
    if len(shp) != 3 or min(shp) < 1 or any(float(a) != float(b) for a, b in zip(shp, shape)):
        raise ValueError(f"shape = {shape!r}: expected three whole numbers >= 1")
    if kind not in ("sphere", "box"):
        raise ValueError(f"kind = {kind!r}: must be 'sphere' or 'box'")
    edges = tuple(np.linspace(lo[d], hi[d], shp[d] + 1) for d in range(3))
    regs = []
    if kind == "box":
        for i in range(shp[0]):
            for j in range(shp[1]):
                for k in range(shp[2]):
                    regs.append(BoxRegion((edges[0][i], edges[1][j], edges[2][k]),
                                          (edges[0][i + 1], edges[1][j + 1], edges[2][k + 1])))
    else:
        cell = (hi - lo) / np.array(shp)
        R = 0.5 * float(cell.min()) if radius is None else positive("radius", radius)
        for i in range(shp[0]):
            for j in range(shp[1]):
                for k in range(shp[2]):
                    c = lo + (np.array([i, j, k]) + 0.5) * cell
                    regs.append(SphereRegion(tuple(c), R))
    return RegionGrid(tuple(regs), shp, edges, kind)


def followed_extent(model, walls: dict, lo, hi, axis: int) -> tuple[np.ndarray, np.ndarray]:
    """The box [lo, hi] with its faces along ``axis`` shifted by the displacement of the walls it
    follows: ``walls`` maps "hi" / "lo" to (wall name, the wall's position along ``axis`` when
    [lo, hi] was taken).  Returns new (lo, hi); the caller checks that they did not cross.
    Shared by :class:`FollowingGrid` and ``coupling.Coupling(follow=...)``."""
    lo, hi = np.array(lo, dtype=float), np.array(hi, dtype=float)
    for side, (name, x0) in walls.items():
        shift = float(model.walls[name].position[axis]) - x0
        (hi if side == "hi" else lo)[axis] += shift
    return lo, hi


class FollowingGrid:
    """A :class:`RegionGrid` whose extent along one axis follows walls: the measurement layers
    of a specimen under a moving roof (the goaf study's 10 layers keep spanning the specimen as
    the servo compacts it).  At every measurement the grid's ``lo`` and ``hi`` along ``axis``
    are shifted by the displacement of ``lo_wall`` and ``hi_wall`` since the grid was made
    (a wall not given stays put), so each layer keeps its share of the specimen's height; the
    other axes and the sphere radius stay fixed.

    Args:
        model: the Model whose walls are followed.
        lo, hi: (3,) corners at creation [m].
        shape: (nx, ny, nz).
        axis: 0, 1 or 2 (default z).
        hi_wall, lo_wall: names of the walls followed by the grid's upper and lower faces.
        kind, radius: as :func:`region_grid` (radius fixed at its initial value).
    """

    def __init__(self, model, lo, hi, shape, axis: int = 2, hi_wall: str | None = None,
                 lo_wall: str | None = None, kind: str = "sphere", radius: float | None = None):
        if axis not in (0, 1, 2):
            raise ValueError(f"axis = {axis!r}: must be 0, 1 or 2")
        self._walls = {}
        for side, name in (("hi", hi_wall), ("lo", lo_wall)):
            if name is None:
                continue
            if name not in model.walls:
                raise ValueError(f"{side}_wall = {name!r}: no such wall; walls: {', '.join(model.walls)}")
            self._walls[side] = (name, float(model.walls[name].position[axis]))
        if not self._walls:
            raise ValueError("FollowingGrid: give hi_wall and/or lo_wall (else use region_grid)")
        self.model, self.axis = model, axis
        self.lo0, self.hi0 = vector3("lo", lo), vector3("hi", hi)
        base = region_grid(self.lo0, self.hi0, shape, kind=kind, radius=radius)
        self.shape, self.kind = base.shape, base.kind
        self.radius = base.regions[0].radius if kind == "sphere" else None

    def grid(self) -> RegionGrid:
        """The grid at the walls' current positions."""
        lo, hi = followed_extent(self.model, self._walls, self.lo0, self.hi0, self.axis)
        if hi[self.axis] <= lo[self.axis]:
            raise RuntimeError(f"FollowingGrid: the followed walls crossed (extent {lo[self.axis]:.6g} .. "
                               f"{hi[self.axis]:.6g} m along axis {self.axis})")
        return region_grid(lo, hi, self.shape, kind=self.kind, radius=self.radius)

    @property
    def centers(self) -> np.ndarray:
        return self.grid().centers

    def solid_fraction(self, source, group: str | None = None) -> np.ndarray:
        return self.grid().solid_fraction(source, group)

    def porosity(self, source) -> np.ndarray:
        return self.grid().porosity(source)

    def coordination_number(self, model, group: str | None = None, walls: bool = False,
                            mechanical: bool = False) -> np.ndarray:
        return self.grid().coordination_number(model, group=group, walls=walls, mechanical=mechanical)

    def stress(self, model, group: str | None = None) -> np.ndarray:
        return self.grid().stress(model, group=group)


def porosity(source, region: _Region | RegionGrid):
    """Porosity of a region (float) or a grid of regions (array) [-]; ``source`` is a Model,
    a Specimen or (positions, radii)."""
    return region.porosity(source)


def solid_fraction(source, region: _Region | RegionGrid, group: str | None = None):
    """Solid fraction of a region or grid [-], of all balls or of one group."""
    return region.solid_fraction(source, group=group)


# ---------------------------------------------------------------------------- contacts
def contact_counts(model, walls: bool = False, contacts=None) -> np.ndarray:
    """(N,) contacts of every ball (touching or bonded), in the engine's current order."""
    c = model.contacts() if contacts is None else contacts
    n = len(model.balls)
    i1, i2 = np.asarray(c["i1"]), np.asarray(c["i2"])
    ball = i2 >= 0
    cnt = np.bincount(i1[ball], minlength=n) + np.bincount(i2[ball], minlength=n)
    if walls:
        cnt = cnt + np.bincount(i1[~ball], minlength=n)
    return cnt


def coordination_number(model, region: _Region | None = None, group: str | None = None, walls: bool = False,
                        mechanical: bool = False, counts=None) -> float:
    """Mean number of contacts per ball, Z = sum_p c_p / N_p [-], over the balls whose centres
    lie in ``region`` (all balls when None) and belong to ``group``.

    Args:
        walls: count ball-wall contacts too.
        mechanical: drop rattlers (balls with fewer than 2 contacts) from both sums, as PFC's
            mechanical coordination number (Thornton 2000).
    """
    _as_model(model, "coordination_number")
    cnt = contact_counts(model, walls=walls) if counts is None else counts
    x, _, mask = _balls(model, group)
    sel = np.ones(len(x), dtype=bool) if region is None else region.contains(x)
    if mask is not None:
        sel &= mask
    c = cnt[sel]
    if mechanical:
        c = c[c >= 2]
    return float(c.mean()) if len(c) else 0.0


def stress(model, region: _Region | None = None, group: str | None = None, volume: float | None = None,
           contacts=None) -> np.ndarray:
    """(3, 3) Love-Weber average stress of the balls in ``region`` [Pa], compression positive:

        sigma_ij = -(1/V) sum_{p} sum_{c in p} (x^c - x^p)_i f^{c,p}_j

    (Love 1927; Christoffersen et al. 1981, J. Appl. Mech. 48:339, doi:10.1115/1.3157619).

    Args:
        model: a :class:`seepdem.Model` (uses ``Model.contacts()``: normal + shear forces).
        region: the balls whose centres are inside; V = sum V_p / (1 - n), n the region's
            exact porosity (PFC).  None: every ball, with V = ``volume``.
        group: only the balls of this group (a partial stress; same V).
        volume: [m^3], required without a region, ignored with one.
    """
    _as_model(model, "stress")
    c = model.contacts() if contacts is None else contacts
    x, r, mask = _balls(model, group)
    if region is None:
        if volume is None:
            raise ValueError("stress: without a region give volume= [m^3] (e.g. the box between the walls)")
        V = positive("volume", volume)
        sel = np.ones(len(x), dtype=bool)
    else:
        sel = region.contains(x)
        vp = 4.0 / 3.0 * np.pi * r[sel] ** 3
        n = region.porosity((x, r))
        if len(vp) == 0 or n >= 1.0:
            return np.zeros((3, 3))
        V = float(vp.sum()) / (1.0 - n)
    if mask is not None:
        sel = sel & mask
    i1, i2 = np.asarray(c["i1"]), np.asarray(c["i2"])
    f = np.asarray(c["fn"]) + np.asarray(c["fs"])
    pt = np.asarray(c["point"])
    s1 = sel[i1]
    s2 = (i2 >= 0) & sel[np.maximum(i2, 0)]
    tot = np.einsum("ci,cj->ij", pt[s1] - x[i1[s1]], f[s1])
    tot -= np.einsum("ci,cj->ij", pt[s2] - x[i2[s2]], f[s2])
    return -tot / V


# ---------------------------------------------------------------------------- groups
def group_mass(model) -> dict[str, float]:
    """Mass of the balls now in the model, per group name [kg] (every ball group listed;
    ``Model.mass_by_group``: exactly rounded, independent of the balls' order)."""
    return model.mass_by_group()


class MassTracker:
    """Mass remaining per group relative to a reference (by default: when created).

    ``remaining()`` [kg], ``lost()`` [kg] = initial - remaining, ``fraction_remaining()`` [-].
    Mass leaves a model only by deletion (outlets), so remaining + lost = initial for every
    group at every time: the sums are exactly rounded and do not depend on the balls' order
    (a group that lost nothing shows 0.0, not a round-off residue), and the identity is exact
    in floating point while a group keeps at least half its mass (the subtraction is exact,
    Sterbenz), within one rounding otherwise.
    """

    def __init__(self, model):
        self.model = model
        self.reset()

    def reset(self) -> None:
        self.initial = group_mass(self.model)
        self.time0 = self.model.time

    def remaining(self) -> dict[str, float]:
        now = group_mass(self.model)
        out = {k: now.get(k, 0.0) for k in self.initial}
        out.update({k: v for k, v in now.items() if k not in self.initial})
        return out

    def lost(self) -> dict[str, float]:
        now = self.remaining()
        return {k: self.initial.get(k, 0.0) - now[k] for k in now}

    def fraction_remaining(self) -> dict[str, float]:
        now = self.remaining()
        return {k: (now[k] / self.initial[k] if self.initial.get(k, 0.0) > 0 else float("nan")) for k in now}


class Displacements:
    """Displacements of balls since a reference time, followed by id (``Model.index_of``
    semantics; balls deleted since are left out).

    Args:
        model: a :class:`seepdem.Model`; the reference is its state now (call ``reset()`` to
            move it).
    """

    def __init__(self, model):
        self.model = model
        self.reset()

    def reset(self) -> None:
        """Take the current positions as the reference."""
        b = self.model.balls
        ids = np.asarray(b.id)
        order = np.argsort(ids, kind="stable")
        self._ids = ids[order].copy()
        self._x0 = np.asarray(b.position)[order].copy()
        self._g0 = np.asarray(b.group)[order].copy()
        self.time0 = self.model.time
        self.step0 = self.model.step
        self._map = None

    def _mapping(self, ids):
        """Reference row of every current ball (and whether it has one); cached while the
        engine's id order stays the same (it changes when balls are sorted, added, deleted)."""
        if self._map is not None and len(self._map[0]) == len(ids) and np.array_equal(self._map[0], ids):
            return self._map[1], self._map[2]
        k = np.clip(np.searchsorted(self._ids, ids), 0, len(self._ids) - 1)
        known = self._ids[k] == ids
        self._map = (ids.copy(), k, known)
        return k, known

    def vectors(self, group: str | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(ids, (n, 3) displacement vectors [m]) of the reference balls still present."""
        b = self.model.balls
        ids = np.asarray(b.id)
        if len(self._ids) == 0:
            return ids[:0], np.zeros((0, 3))
        k, known = self._mapping(ids)
        if group is not None:
            known = known & (self._g0[k] == self.model.group_index(group))
        return ids[known], np.asarray(b.position)[known] - self._x0[k[known]]

    def magnitudes(self, group: str | None = None) -> np.ndarray:
        """(n,) |u| [m]."""
        return np.linalg.norm(self.vectors(group)[1], axis=1)

    def mean(self, group: str | None = None) -> float:
        """Mean |u| [m] (0 for an empty group)."""
        u = self.magnitudes(group)
        return float(u.mean()) if len(u) else 0.0

    def max(self, group: str | None = None) -> float:
        """Largest |u| [m]."""
        u = self.magnitudes(group)
        return float(u.max()) if len(u) else 0.0

    def stats(self) -> dict[str, dict[str, float]]:
        """group -> {"mean": mean |u|, "max": max |u|} [m] for every ball group, in one pass
        (a Recorder quantity that returns it gives columns ``name.group.mean`` ...)."""
        b = self.model.balls
        ids = np.asarray(b.id)
        names = self.model.group_names
        out = {g: {"mean": 0.0, "max": 0.0} for g in names[1:]}
        if len(self._ids) == 0 or len(ids) == 0:
            return out
        k, known = self._mapping(ids)
        u = np.linalg.norm(np.asarray(b.position)[known] - self._x0[k[known]], axis=1)
        g = self._g0[k[known]]
        cnt = np.bincount(g, minlength=len(names))
        tot = np.bincount(g, weights=u, minlength=len(names))
        mx = np.zeros(len(names))
        np.maximum.at(mx, g, u)
        for i, name in enumerate(names[1:], start=1):
            if cnt[i]:
                out[name] = {"mean": float(tot[i] / cnt[i]), "max": float(mx[i])}
        return out


# ---------------------------------------------------------------------------- equilibrium
def unbalanced_force_ratio(model, kind: str = "mean") -> float:
    """PFC's unbalanced-force ratio [-]: mean over balls of |F_unbalanced| divided by mean
    over contacts of |f_contact| (``kind="max"``: max |F_unbalanced| over the mean contact
    force).  F_unbalanced is ``balls.force`` (contacts + gravity + body + applied forces);
    inf when there are no contacts."""
    if kind not in ("mean", "max"):
        raise ValueError(f"kind = {kind!r}: must be 'mean' or 'max'")
    F = np.linalg.norm(np.asarray(model.balls.force), axis=1)
    c = model.contacts()
    if len(F) == 0:
        return 0.0
    fc = np.linalg.norm(np.asarray(c["fn"]) + np.asarray(c["fs"]), axis=1)
    mc = float(fc.mean()) if len(fc) else 0.0
    num = float(F.mean()) if kind == "mean" else float(F.max())
    if mc == 0.0:
        return 0.0 if num == 0.0 else math.inf
    return num / mc


class DisplacementCriterion:
    """Equilibrium when the mean displacement of a group grows by less than ``tol`` over
    ``window`` steps (the goaf study: small group, 1e-5 m, 10,000 steps).

    Call it with the model at any step (``cycle_until`` does, every ``interval``); it keeps
    the history of the mean displacement since the first call (or ``reset``) and is true once
    |D(now) - D(now - window)| < tol, D(now - window) the latest sample at least ``window``
    steps old.

    Args:
        group: group name (None: all balls).
        tol: [m].
        window: steps.
    """

    def __init__(self, group: str | None = "small", tol: float = 1e-5, window: int = 10_000):
        self.group = group
        self.tol = positive("tol", tol)
        if isinstance(window, bool) or not isinstance(window, (int, np.integer)) or window < 1:
            raise ValueError(f"window = {window!r}: must be a whole number of steps >= 1")
        self.window = int(window)
        self._disp: Displacements | None = None
        self.history: list[tuple[int, float]] = []
        self.increment = math.inf

    def reset(self) -> None:
        self._disp, self.history, self.increment = None, [], math.inf

    def __call__(self, model) -> bool:
        if self._disp is None or self._disp.model is not model:
            self._disp = Displacements(model)
            self.history = []
        if self.group is not None:
            model.group_index(self.group)          # KeyError for an unknown group
        d = self._disp.mean(self.group)
        step = model.step
        self.history.append((step, d))
        old = [v for s, v in self.history if s <= step - self.window]
        if not old:
            self.increment = math.inf
            return False
        # keep the history short: samples older than the newest one we needed are not needed again
        k = max(i for i, (s, _) in enumerate(self.history) if s <= step - self.window)
        self.history = self.history[k:]
        self.increment = abs(d - old[-1])
        return self.increment < self.tol

    def __repr__(self) -> str:
        return f"DisplacementCriterion(group={self.group!r}, tol={self.tol:g} m, window={self.window} steps)"


class ForceRatioCriterion:
    """Equilibrium when PFC's mean unbalanced-force ratio falls below ``ratio`` (PFC's
    ``model solve ratio-average`` default 1e-5); ``kind="max"`` uses the largest
    unbalanced force instead of the mean."""

    def __init__(self, ratio: float = 1e-5, kind: str = "mean"):
        self.ratio = positive("ratio", ratio)
        if kind not in ("mean", "max"):
            raise ValueError(f"kind = {kind!r}: must be 'mean' or 'max'")
        self.kind = kind
        self.value = math.inf

    def reset(self) -> None:
        self.value = math.inf

    def __call__(self, model) -> bool:
        self.value = unbalanced_force_ratio(model, self.kind)
        return self.value < self.ratio

    def __repr__(self) -> str:
        return f"ForceRatioCriterion(ratio={self.ratio:g}, kind={self.kind!r})"


class ServoCriterion:
    """Equilibrium under load: every wall with an active servo carries its target stress
    within ``tol`` (relative), and ``inner`` (e.g. the goaf study's displacement criterion)
    holds.  Without it, a loose specimen whose roof has not yet reached the balls looks
    settled: nothing moves while the servo is still closing."""

    def __init__(self, inner, tol: float = 0.02):
        self.inner = inner
        self.tol = positive("tol", tol)
        self.value = math.inf      # largest relative stress error of the servo walls

    def reset(self) -> None:
        self.value = math.inf
        if hasattr(self.inner, "reset"):
            self.inner.reset()

    def __call__(self, model) -> bool:
        ok_inner = self.inner(model)         # always called: it keeps its own window
        errs = []
        for w in model.walls.values():
            if w.servo_active:
                target = w._data().servo_stress
                errs.append(abs(w.stress - target) / max(abs(target), 1e-300))
        self.value = max(errs, default=0.0)
        return ok_inner and self.value <= self.tol

    def __repr__(self) -> str:
        return f"ServoCriterion({self.inner!r}, tol={self.tol:g})"


@dataclass(frozen=True)
class RunResult:
    """converged: a criterion held; steps: cycles run; checks: criterion evaluations."""

    converged: bool
    steps: int
    checks: int


def cycle_until(model, criterion: Callable | Sequence[Callable], *, interval: int = 1000,
                max_steps: int = 10_000_000, recorder: Recorder | None = None) -> RunResult:
    """Cycle ``model`` until ``criterion(model)`` is true (a list: until any is), checked
    every ``interval`` steps, or until ``max_steps``; a ``recorder`` samples on its own
    interval meanwhile."""
    crits = list(criterion) if isinstance(criterion, Sequence) else [criterion]
    for name, v in (("interval", interval), ("max_steps", max_steps)):
        whole_number(name, v, 1)
    done = checks = 0
    next_check = interval
    while done < max_steps:
        n = min(next_check - done, max_steps - done)
        if recorder is not None:
            recorder.cycle(n)
        else:
            model.cycle(n)
        done += n
        if done >= next_check:
            next_check += interval
            checks += 1
            if any(c(model) for c in crits):
                return RunResult(True, done, checks)
    return RunResult(False, done, checks)


# ---------------------------------------------------------------------------- recorder
class Recorder:
    """Samples named quantities every ``interval`` steps into columns (a time series).

    A quantity is a callable ``f(model)`` returning a number, an array (one column per
    entry, ``name[i]`` or ``name[i,j,k]``) or a mapping of those (columns ``name.key``, nested
    mappings ``name.key.sub``).  Columns ``step`` and ``time`` [s]
    are always there.  Run the model through ``recorder.cycle(n)`` (or ``cycle_until(...,
    recorder=rec)``): it cycles in chunks up to the next multiple of ``interval`` of
    ``model.step`` and samples there.  The time spent sampling (``seconds_sampling``) and
    cycling (``seconds_cycling``) are kept: ``overhead`` is their ratio.

    Example (the goaf study's monitoring)::

        grid = measure.region_grid(lo, hi, (3, 3, 10))
        disp = measure.Displacements(model)
        rec = measure.Recorder(model, interval=1000)
        rec.add("porosity", grid.porosity)
        rec.add("disp", lambda m: disp.stats())          # disp.small.mean, disp.small.max, ...
        rec.add("roof_z", lambda m: m.walls["zmax"].position[2])
        rec.cycle(100_000); rec.to_csv("goaf.csv")
    """

    def __init__(self, model, interval: int = 1000, quantities: Mapping[str, Callable] | None = None):
        if isinstance(interval, bool) or not isinstance(interval, (int, np.integer)) or interval < 1:
            raise ValueError(f"interval = {interval!r}: must be a whole number of steps >= 1")
        self.model = model
        self.interval = int(interval)
        self._q: dict[str, Callable] = {}
        self._shape: dict[str, tuple] = {}
        self._rows: list[list[float]] = []
        self._names: list[str] | None = None
        self.seconds_sampling = 0.0
        self.seconds_cycling = 0.0
        for k, f in (quantities or {}).items():
            self.add(k, f)

    def add(self, name: str, quantity: Callable) -> None:
        """Add a quantity (before the first sample)."""
        if not isinstance(name, str) or not name or name in ("step", "time") or name in self._q:
            raise ValueError(f"name = {name!r}: must be a new non-empty name other than 'step' and 'time'")
        if not callable(quantity):
            raise TypeError(f"quantity {name!r}: expected a callable f(model), got {type(quantity).__name__}")
        if self._rows:
            raise RuntimeError(f"add({name!r}): quantities must be added before the first sample")
        self._q[name] = quantity

    def _flatten(self, name: str, value, names: list, row: list) -> None:
        if isinstance(value, Mapping):
            for k, v in value.items():
                self._flatten(f"{name}.{k}", v, names, row)
            return
        v = np.asarray(value, dtype=float)
        if name not in self._shape:
            self._shape[name] = v.shape
        elif v.shape != self._shape[name]:
            raise ValueError(f"quantity {name!r} changed shape from {self._shape[name]} to {v.shape}")
        if v.ndim == 0:
            names.append(name)
            row.append(float(v))
        else:
            names.extend(f"{name}[{','.join(map(str, ix))}]" for ix in np.ndindex(v.shape))
            row.extend(v.ravel().tolist())

    def sample(self) -> None:
        """Record every quantity now."""
        t0 = time.perf_counter()
        row = [float(self.model.step), self.model.time]
        names = ["step", "time"]
        for name, f in self._q.items():
            self._flatten(name, f(self.model), names, row)
        if self._names is None:
            self._names = names
        elif names != self._names:
            raise ValueError(f"the recorded columns changed: {len(self._names)} before, {len(names)} now "
                             f"(a mapping quantity must keep its keys)")
        self._rows.append(row)
        self.seconds_sampling += time.perf_counter() - t0

    def cycle(self, n: int) -> None:
        """Cycle the model n steps, sampling at every multiple of ``interval`` of model.step."""
        whole_number("n", n, 0)
        end = self.model.step + int(n)
        while self.model.step < end:
            nxt = (self.model.step // self.interval + 1) * self.interval
            k = min(nxt, end) - self.model.step
            t0 = time.perf_counter()
            self.model.cycle(k)
            self.seconds_cycling += time.perf_counter() - t0
            if self.model.step % self.interval == 0:
                self.sample()

    @property
    def overhead(self) -> float:
        """seconds_sampling / seconds_cycling [-]."""
        return self.seconds_sampling / self.seconds_cycling if self.seconds_cycling > 0 else 0.0

    @property
    def names(self) -> list[str]:
        return list(self._names or ["step", "time"])

    @property
    def columns(self) -> dict[str, np.ndarray]:
        """Column name -> (samples,) array."""
        if not self._rows:
            return {k: np.zeros(0) for k in self.names}
        a = np.array(self._rows)
        return {k: a[:, i] for i, k in enumerate(self._names)}

    def __getitem__(self, name: str) -> np.ndarray:
        """A quantity's samples: (samples,) for a scalar, (samples, *shape) for an array."""
        cols = self.columns
        if name in cols:
            return cols[name]
        if name not in self._shape:
            raise KeyError(f"{name!r} is not recorded; columns are {self.names[:8]}...")
        keys = [k for k in self._names if k.startswith(name + "[")]
        return np.stack([cols[k] for k in keys], axis=1).reshape((-1,) + self._shape[name])

    def __len__(self) -> int:
        return len(self._rows)

    def to_csv(self, path) -> Path:
        """Write the columns to a CSV file (header row of column names); returns the path.
        Written to a temporary file and renamed, so a reader never sees half a file."""
        path = Path(path)
        tmp = path.with_name(path.name + ".part")
        with tmp.open("w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(self.names)
            for row in self._rows:
                w.writerow([repr(v) for v in row])
        tmp.replace(path)
        return path
