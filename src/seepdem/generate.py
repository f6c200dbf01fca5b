"""Specimen generation: containers, size groups, random packings at a target porosity.

A specimen is a set of spheres in a container, split into named size groups whose
solid-volume fractions are prescribed.  The target porosity fixes the total solid volume,

    V_s = (1 - n) V_container,     V_k = f_k V_s     (f_k: fraction of group k, sum f_k = 1),

and the radii of every group are drawn until its solid volume V_k is reached (for a single
radius r_k that is round(V_k / (4/3 pi r_k^3)) balls: the goaf specimen of METHOD.md, 0.2 x 0.1
x 0.1 m at n = 0.6 with radii 1/3/5 mm in 10/20/70 %, gives 19,099 + 1,415 + 1,070 = 21,584 balls,
the study's 21,581 to rounding).

The balls are then placed by one of two methods (``method=``):

- ``"insertion"``: random sequential insertion (RSI; Widom, J. Chem. Phys. 44 (1966) 3888,
  doi:10.1063/1.1726548), largest first.  Each ball draws positions uniformly inside the
  container (shrunk by its radius) until one overlaps no ball already placed.  The overlap
  test uses a dense cell grid per radius band (bands a factor sqrt 2 wide, cells
  2 r_max(band) wide: a ball looks at 27 cells of each band).  Balls go in vectorised
  batches of nearly equal radii (within 10 % of the largest left), m trial positions each,
  m ~ 1/p from the estimated success rate p; of two accepted trials that overlap, the later
  is retried.  The result has no overlap at all.  RSI jams: monosized spheres stop at a solid
  fraction of 0.384 in bulk (Torquato, Uche & Stillinger, Phys. Rev. E 74 (2006) 061308),
  lower next to walls, graded mixtures higher, so insertion serves loose specimens such as
  the goaf's n = 0.6.  It stalls when the trials exceed ``max_trials_per_ball`` per ball on
  average, or at once when a ball would need 50 times that.
- ``"expansion"``: PFC-style radius expansion (as PFC's ``ball distribute`` followed by
  cycling): the balls are inserted with radii scaled by s = ((1 - n_0) / (1 - n))^(1/3), a
  loose packing at n_0 = 0.7, grown back to their radii (in ``relax_stages`` geometric steps,
  default one, as PFC) and relaxed with :class:`seepdem.Model`: frictionless linear springs,
  local damping 0.7, no gravity, the container as walls, every ball given the same mass
  (quasi-static relaxation does not depend on the masses, and equal masses give every size
  the same time scale), until the largest overlap is below ``max_overlap`` x the smaller
  radius of the pair.  This reaches random close packing; a porosity the grading cannot
  reach at random leaves larger overlaps and is refused.
- ``"auto"`` (default): insertion, falling back to expansion when insertion stalls; straight
  to expansion below porosity 0.45.

Deposition under gravity (:func:`deposit`) settles a generated specimen with a Model.

Containers: :class:`Box` and the vertical :class:`Cylinder` of the inrush sample.  A
cylinder's positions are generated exactly inside it, and its walls (relaxation, deposition,
``add_specimen(walls=True)``) are the engine's true cylinder wall (``Model.add_cylinder_wall``)
plus a floor and a top plane.  ``Cylinder(sides=k)`` asks for the old stand-in instead: an
inscribed polygon of k planes (its corners on the circle, so every ball stays inside the
cylinder; its area is (k / pi) sin(pi/k) cos(pi/k) of the circle's, 0.9984 for 64 sides).

Everything is seeded (``seed=`` an int or a ``numpy.random.Generator``) and reproducible.
Units are SI; lengths in [m].
"""
from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from ._validate import finite_array, in_range, positive, vector3, whole_number

__all__ = [
    "Box", "Cylinder", "GenerationReport", "GroupReport", "SizeGroup", "Specimen",
    "add_specimen", "deposit", "generate", "grading_curve", "max_overlap",
]

#: The densest porosity any random packing method here is allowed to aim at (the densest
#: packing of equal spheres, FCC/HCP, has porosity 1 - pi/sqrt(18) = 0.2595).
MIN_POROSITY = 0.26
#: Below this porosity, insertion alone is refused upfront (RSI jams well above it).
MIN_INSERTION_POROSITY = 0.45
#: Porosity at which the expansion method inserts the shrunken balls.
EXPANSION_START_POROSITY = 0.7
_RESERVED_GROUPS = ("wall",)


# ---------------------------------------------------------------------------- containers
@dataclass(frozen=True)
class Box:
    """An axis-aligned box [lo, hi].

    Args:
        lo: (3,) lower corner [m].
        hi: (3,) upper corner [m], hi > lo on every axis.
    """

    lo: tuple[float, float, float]
    hi: tuple[float, float, float]

    def __post_init__(self):
        lo, hi = vector3("Box.lo", self.lo), vector3("Box.hi", self.hi)
        if np.any(hi <= lo):
            raise ValueError(f"Box: hi = {hi.tolist()} must exceed lo = {lo.tolist()} on every axis")
        object.__setattr__(self, "lo", tuple(float(v) for v in lo))
        object.__setattr__(self, "hi", tuple(float(v) for v in hi))

    @property
    def volume(self) -> float:
        """[m^3]"""
        return float(np.prod(np.subtract(self.hi, self.lo)))

    @property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Bounding box (lo, hi) [m]."""
        return np.array(self.lo), np.array(self.hi)

    @property
    def base_area(self) -> float:
        """Horizontal (x-y) cross-section [m^2]."""
        return float((self.hi[0] - self.lo[0]) * (self.hi[1] - self.lo[1]))

    def fits(self, r: float) -> bool:
        """True when a sphere of radius r [m] fits inside."""
        return bool(np.all(np.subtract(self.hi, self.lo) >= 2.0 * r))

    def size_text(self) -> str:
        return f"a box of sides {np.round(np.subtract(self.hi, self.lo), 9).tolist()} m"

    def sample(self, rng: np.random.Generator, r: np.ndarray) -> np.ndarray:
        """Uniform centres of spheres of radii r that lie wholly inside [m]."""
        lo, hi = self.bounds
        u = rng.random((len(r), 3))
        return lo + r[:, None] + u * ((hi - lo)[None, :] - 2.0 * r[:, None])

    def penetration(self, x: np.ndarray, r: np.ndarray) -> np.ndarray:
        """How far each sphere sticks out of the box [m] (0 when inside)."""
        lo, hi = self.bounds
        out = np.maximum(lo - (x - r[:, None]), (x + r[:, None]) - hi)
        return np.maximum(out.max(axis=1), 0.0)

    def add_walls(self, model, prefix: str = "") -> dict:
        """Add the six inward planes of the box to a Model (``Model.add_box_walls``)."""
        return model.add_box_walls(self.lo, self.hi, prefix=prefix)


@dataclass(frozen=True)
class Cylinder:
    """A vertical (z-axis) cylinder: the inrush sample.

    Args:
        center: (x, y) of the axis [m].
        radius: [m].
        zmin, zmax: bottom and top [m], zmax > zmin.
        sides: None (default): the walls are a true cylinder (``Model.add_cylinder_wall``);
            a whole number >= 8: an inscribed polygon of that many planes instead (the
            stand-in used before the core had a cylinder wall).
    """

    center: tuple[float, float]
    radius: float
    zmin: float
    zmax: float
    sides: int | None = None

    def __post_init__(self):
        c = finite_array("Cylinder.center", self.center)
        if c.shape != (2,):
            raise ValueError(f"Cylinder.center: expected (x, y), got shape {c.shape}")
        object.__setattr__(self, "center", (float(c[0]), float(c[1])))
        object.__setattr__(self, "radius", positive("Cylinder.radius", self.radius))
        if not float(self.zmax) > float(self.zmin):
            raise ValueError(f"Cylinder: zmax = {self.zmax!r} must exceed zmin = {self.zmin!r}")
        whole = isinstance(self.sides, (int, np.integer)) and not isinstance(self.sides, bool)
        if self.sides is not None and not (whole and self.sides >= 8):
            raise ValueError(f"Cylinder.sides = {self.sides!r}: must be None (a true cylinder wall) or a "
                             f"whole number >= 8 (a polygon of planes)")

    @property
    def height(self) -> float:
        return float(self.zmax - self.zmin)

    @property
    def volume(self) -> float:
        """pi R^2 h [m^3] (the true cylinder)."""
        return math.pi * self.radius**2 * self.height

    @property
    def base_area(self) -> float:
        return math.pi * self.radius**2

    @property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        cx, cy = self.center
        R = self.radius
        return np.array([cx - R, cy - R, self.zmin]), np.array([cx + R, cy + R, self.zmax])

    def fits(self, r: float) -> bool:
        return bool(2.0 * r <= 2.0 * self.radius and 2.0 * r <= self.height)

    def size_text(self) -> str:
        return f"a cylinder of diameter {2 * self.radius:.6g} m and height {self.height:.6g} m"

    def sample(self, rng: np.random.Generator, r: np.ndarray) -> np.ndarray:
        """Uniform centres of spheres of radii r wholly inside the cylinder [m]:
        rho = sqrt(u) (R - r) gives a uniform density over the disc."""
        u = rng.random((len(r), 3))
        rho = np.sqrt(u[:, 0]) * (self.radius - r)
        phi = 2.0 * np.pi * u[:, 1]
        z = self.zmin + r + u[:, 2] * (self.height - 2.0 * r)
        return np.column_stack([self.center[0] + rho * np.cos(phi), self.center[1] + rho * np.sin(phi), z])

    def penetration(self, x: np.ndarray, r: np.ndarray) -> np.ndarray:
        rho = np.hypot(x[:, 0] - self.center[0], x[:, 1] - self.center[1])
        out = np.maximum.reduce([rho + r - self.radius, self.zmin - (x[:, 2] - r), x[:, 2] + r - self.zmax])
        return np.maximum(out, 0.0)

    def wall_names(self, prefix: str = "") -> list[str]:
        """Names of the walls :meth:`add_walls` adds, in order."""
        if self.sides is None:
            return [prefix + "floor", prefix + "side", prefix + "piston"]
        return [prefix + "zmin", prefix + "zmax"] + [f"{prefix}side{k}" for k in range(self.sides)]

    def add_walls(self, model, prefix: str = "", hole_radius: float | None = None, hole_center=None) -> dict:
        """Add the container's walls to a Model; returns name -> Wall.

        With ``sides=None``: ``floor`` (the plane z = zmin, normal +z), ``side`` (the
        cylinder wall of the radius, open-ended so that a lid lifted above zmax still holds
        the balls) and ``piston`` (the plane z = zmax, normal -z: the lid a stress servo
        loads).  With ``sides=k``: ``zmin``, ``zmax`` and the inscribed polygon ``side0`` ...
        (normals inward, distance R cos(pi / k) from the axis).

        Args:
            prefix: prepended to every name.
            hole_radius: a circular opening in the floor [m] (balls smaller than it pass;
                an outlet region below removes them, ``Model.add_outlet``).
            hole_center: (x, y) of the opening [m] (default: the axis).
        """
        cx, cy = self.center
        names = self.wall_names(prefix)
        floor, top = (names[0], names[2]) if self.sides is None else (names[0], names[1])
        hole = {}
        if hole_radius is not None:
            hr = positive("hole_radius", hole_radius)
            if hr >= self.radius:
                raise ValueError(f"hole_radius = {hole_radius!r}: must be smaller than the cylinder radius "
                                 f"{self.radius:g} m")
            hc = (cx, cy) if hole_center is None else finite_array("hole_center", hole_center)
            if np.shape(hc) != (2,):
                raise ValueError(f"hole_center = {hole_center!r}: expected (x, y)")
            if math.hypot(hc[0] - cx, hc[1] - cy) + hr > self.radius:
                raise ValueError(f"hole_center = {list(map(float, hc))}: the opening of radius {hr:g} m "
                                 f"must lie inside the cylinder (radius {self.radius:g} m about "
                                 f"{list(self.center)})")
            hole = {"hole_radius": hr, "hole_center": (float(hc[0]), float(hc[1]), self.zmin)}
        out = {floor: model.add_wall(floor, (cx, cy, self.zmin), (0, 0, 1), **hole)}
        if self.sides is None:
            out[names[1]] = model.add_cylinder_wall(names[1], (cx, cy, self.zmin), self.radius)
            out[top] = model.add_wall(top, (cx, cy, self.zmax), (0, 0, -1))
            return out
        out[top] = model.add_wall(top, (cx, cy, self.zmax), (0, 0, -1))
        a = self.radius * math.cos(math.pi / self.sides)
        for k in range(self.sides):
            t = 2.0 * math.pi * (k + 0.5) / self.sides
            n = np.array([math.cos(t), math.sin(t), 0.0])
            p = np.array([self.center[0], self.center[1], 0.5 * (self.zmin + self.zmax)]) + a * n
            name = f"{prefix}side{k}"
            out[name] = model.add_wall(name, p, -n)
        return out


Container = Box | Cylinder


# ---------------------------------------------------------------------------- size groups
@dataclass(frozen=True)
class SizeGroup:
    """A named size group and its share of the solid volume.

    Build one with :meth:`fixed`, :meth:`uniform` or :meth:`normal`, or a list of them from a
    grading curve with :func:`grading_curve`.

    Attributes:
        name: group name (a Model group).
        fraction: solid-volume fraction f in (0, 1] [-].
        kind: "fixed", "uniform" (number density uniform in radius on [rmin, rmax]) or
            "normal" (mean, std, truncated to [rmin, rmax]).
        rmin, rmax: radius range [m] (equal for "fixed").
        mean, std: parameters of the normal distribution [m].
    """

    name: str
    fraction: float
    kind: str
    rmin: float
    rmax: float
    mean: float = 0.0
    std: float = 0.0

    @classmethod
    def fixed(cls, name: str, radius: float, fraction: float) -> SizeGroup:
        """One radius [m]."""
        r = positive(f"groups[{name!r}].radius", radius)
        return cls(name, fraction, "fixed", r, r, r, 0.0)

    @classmethod
    def uniform(cls, name: str, rmin: float, rmax: float, fraction: float) -> SizeGroup:
        """Radius uniform on [rmin, rmax] [m] (by number, as PFC's ball distribute)."""
        a, b = positive(f"groups[{name!r}].rmin", rmin), positive(f"groups[{name!r}].rmax", rmax)
        if b < a:
            raise ValueError(f"groups[{name!r}]: rmax = {rmax!r} must be >= rmin = {rmin!r}")
        return cls(name, fraction, "uniform", a, b, 0.5 * (a + b), (b - a) / math.sqrt(12.0))

    @classmethod
    def normal(cls, name: str, mean: float, std: float, fraction: float,
               rmin: float | None = None, rmax: float | None = None) -> SizeGroup:
        """Normal radius distribution [m], truncated to [rmin, rmax] (default mean -+ 3 std,
        never below mean / 10)."""
        mu = positive(f"groups[{name!r}].mean", mean)
        sd = positive(f"groups[{name!r}].std", std)
        a = max(mu - 3 * sd, 0.1 * mu) if rmin is None else positive(f"groups[{name!r}].rmin", rmin)
        b = mu + 3 * sd if rmax is None else positive(f"groups[{name!r}].rmax", rmax)
        if not a < b:
            raise ValueError(f"groups[{name!r}]: rmin = {a!r} must be < rmax = {b!r}")
        if not a <= mu <= b:
            raise ValueError(f"groups[{name!r}]: mean = {mu!r} must lie in [rmin, rmax] = [{a!r}, {b!r}]")
        return cls(name, fraction, "normal", a, b, mu, sd)

    def __post_init__(self):
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"SizeGroup.name = {self.name!r}: must be a non-empty string")
        if self.name in _RESERVED_GROUPS:
            raise ValueError(f"SizeGroup.name = {self.name!r}: the name is reserved for walls")
        if self.kind not in ("fixed", "uniform", "normal"):
            raise ValueError(f"SizeGroup.kind = {self.kind!r}: must be 'fixed', 'uniform' or 'normal'")
        in_range(f"groups[{self.name!r}].fraction", self.fraction, 0.0, 1.0, lo_open=True)

    def mean_volume(self) -> float:
        """Expected ball volume E[4/3 pi r^3] [m^3] (numerically for the normal)."""
        if self.kind == "fixed":
            return 4.0 / 3.0 * math.pi * self.rmin**3
        if self.kind == "uniform":
            a, b = self.rmin, self.rmax
            if b == a:
                return 4.0 / 3.0 * math.pi * a**3
            return 4.0 / 3.0 * math.pi * (b**4 - a**4) / (4.0 * (b - a))
        r = np.linspace(self.rmin, self.rmax, 2001)
        w = np.exp(-0.5 * ((r - self.mean) / self.std) ** 2)
        return float(4.0 / 3.0 * math.pi * np.sum(w * r**3) / np.sum(w))

    def draw(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """n radii [m]."""
        if self.kind == "fixed" or self.rmax == self.rmin:
            return np.full(n, self.rmin)
        if self.kind == "uniform":
            return rng.uniform(self.rmin, self.rmax, n)
        out = np.empty(0)
        while len(out) < n:
            x = rng.normal(self.mean, self.std, 2 * (n - len(out)) + 16)
            out = np.concatenate([out, x[(x >= self.rmin) & (x <= self.rmax)]])
        return out[:n]


def grading_curve(sizes, passing, *, prefix: str = "d", unit: float = 1e-3) -> list[SizeGroup]:
    """Size groups from a grading (sieve) curve, the way gob and crushed rock are reported.

    Every sieve interval [d_i, d_i+1] with percent passing P_i < P_i+1 becomes a group with
    solid-volume fraction (P_i+1 - P_i) / 100 and radius uniform on [d_i / 2, d_i+1 / 2]
    (percent passing by mass equals by solid volume for one density).  The curve is honoured
    exactly at the sieve sizes; within an interval the spread is uniform by number.

    Args:
        sizes: increasing sieve apertures, i.e. particle diameters [m].
        passing: percent passing [%] at each size, non-decreasing, from 0 at the first
            size (the smallest particle) to 100 at the last (the largest).
        prefix, unit: group names are ``f"{prefix}{d_i/unit:g}-{d_i+1/unit:g}"``
            (default: diameters in mm, e.g. ``"d2.5-5"``).
    """
    d = finite_array("sizes", sizes)
    p = finite_array("passing", passing)
    if d.ndim != 1 or d.shape != p.shape or len(d) < 2:
        raise ValueError(f"sizes, passing: expected two 1-D arrays of the same length >= 2, "
                         f"got shapes {d.shape} and {p.shape}")
    if np.any(d <= 0) or np.any(np.diff(d) <= 0):
        raise ValueError(f"sizes = {d.tolist()}: must be positive and strictly increasing [m]")
    if np.any(np.diff(p) < 0):
        raise ValueError(f"passing = {p.tolist()}: must be non-decreasing [%]")
    if abs(p[0]) > 1e-9:
        raise ValueError(f"passing[0] = {float(p[0])!r}: the curve must start at 0 % "
                         f"(give the size below which nothing passes)")
    if abs(p[-1] - 100.0) > 1e-9:
        raise ValueError(f"passing[-1] = {float(p[-1])!r}: the curve must end at 100 % "
                         f"(give the size that everything passes)")
    groups = []
    for i in range(len(d) - 1):
        f = (p[i + 1] - p[i]) / 100.0
        if f <= 0:
            continue
        name = f"{prefix}{d[i] / unit:g}-{d[i + 1] / unit:g}"
        groups.append(SizeGroup.uniform(name, d[i] / 2.0, d[i + 1] / 2.0, f))
    return groups


# ---------------------------------------------------------------------------- results
@dataclass(frozen=True)
class GroupReport:
    """Count [-], achieved and target solid-volume fraction [-], radius range [m]."""

    count: int
    volume_fraction: float
    target_fraction: float
    rmin: float
    rmax: float


@dataclass(frozen=True)
class GenerationReport:
    """What the generator achieved.

    Attributes:
        method: "insertion", "expansion" (plus "+deposition" after :func:`deposit`).
        porosity: 1 - sum(4/3 pi r^3) / V_container [-] (overlaps, at most ``max_overlap``,
            are not subtracted, as in PFC).
        target_porosity: the request [-].
        groups: name -> :class:`GroupReport`.
        max_overlap: largest ball-ball overlap or container penetration [m].
        max_overlap_ratio: the same divided by the smaller radius involved [-].
        trials: insertion attempts.  relax_steps: Model cycles of relaxation/deposition.
        seconds: wall time [s].
        extra: method-specific values (for deposition: bed_height [m], bed_porosity [-]).
    """

    method: str
    porosity: float
    target_porosity: float
    groups: dict[str, GroupReport]
    max_overlap: float
    max_overlap_ratio: float
    trials: int
    relax_steps: int
    seconds: float
    extra: dict = field(default_factory=dict)

    def __str__(self) -> str:
        head = (f"{self.method}: porosity {self.porosity:.4f} (target {self.target_porosity:.4f}), "
                f"{sum(g.count for g in self.groups.values())} balls, largest overlap "
                f"{self.max_overlap:.3g} m ({100 * self.max_overlap_ratio:.3g} % of a radius), "
                f"{self.seconds:.2f} s")
        lines = [head]
        for name, g in self.groups.items():
            lines.append(f"  {name:>12s}: {g.count:8d} balls  {100 * g.volume_fraction:7.3f} % of solid "
                         f"(target {100 * g.target_fraction:.3f} %)  r = {g.rmin:.4g} .. {g.rmax:.4g} m")
        for k, v in self.extra.items():
            lines.append(f"  {k}: {v:.6g}" if isinstance(v, float) else f"  {k}: {v}")
        return "\n".join(lines)


@dataclass
class Specimen:
    """A generated specimen.

    Attributes:
        positions: (N, 3) centres [m].
        radii: (N,) radii [m].
        group: (N,) index into ``group_names``.
        group_names: names of the size groups, in the order given.
        container: the :class:`Box` or :class:`Cylinder`.
        report: :class:`GenerationReport`.
    """

    positions: np.ndarray
    radii: np.ndarray
    group: np.ndarray
    group_names: tuple[str, ...]
    container: Container
    report: GenerationReport

    def __len__(self) -> int:
        return len(self.radii)

    @property
    def names(self) -> np.ndarray:
        """(N,) group name of every ball."""
        return np.asarray(self.group_names, dtype=object)[self.group]

    def select(self, name: str) -> np.ndarray:
        """Boolean mask of the balls of one group."""
        if name not in self.group_names:
            raise KeyError(f"group {name!r} is not in the specimen; groups are {list(self.group_names)}")
        return self.group == self.group_names.index(name)

    def add_to(self, model, density=2600.0, walls: bool = False) -> dict[str, np.ndarray]:
        """Add the balls to a Model, one Model group per size group; see :func:`add_specimen`."""
        return add_specimen(model, self, density=density, walls=walls)


def add_specimen(model, specimen: Specimen, density=2600.0, walls: bool = False) -> dict[str, np.ndarray]:
    """Add a specimen's balls to ``model`` under their group names; returns name -> ids.

    Args:
        model: a :class:`seepdem.Model`.
        specimen: from :func:`generate` or :func:`deposit`.
        density: [kg/m^3], one value or a mapping group name -> density.
        walls: also add the container's walls (box: ``add_box_walls``; cylinder:
            :meth:`Cylinder.add_walls`, the floor, the cylinder wall and the top plane).
    """
    out = {}
    for k, name in enumerate(specimen.group_names):
        sel = specimen.group == k
        if isinstance(density, Mapping):
            if name not in density:
                raise ValueError(f"density: no value for group {name!r}; "
                                 f"groups are {list(specimen.group_names)}")
            rho = density[name]
        else:
            rho = density
        out[name] = model.add_balls(specimen.positions[sel], specimen.radii[sel], rho, group=name)
    if walls:
        specimen.container.add_walls(model)
    return out


# ---------------------------------------------------------------------------- cell grid
_FAR = 1e30      # coordinate of an empty slot: no sphere is ever within reach of it


class _Grid:
    """Dense cell grid of spheres over a bounding box (cells at least ``cell`` wide).

    Cell c holds ``count[c]`` spheres in ``data[c, :count[c]] = (x, y, z, r)`` and their
    indices in ``idx``; empty slots sit at ``_FAR`` so that a query needs no validity mask
    (a stencil cell clipped to the grid's edge only repeats a real cell, which is harmless for
    an "any overlap" test).  The slot capacity grows on demand; the number of cells is capped
    (``max_cells``) by widening the cells for huge domains.
    """

    def __init__(self, lo, hi, cell: float, max_cells: int = 1 << 22, cap: int = 2):
        lo, hi = np.asarray(lo, float), np.asarray(hi, float)
        ext = np.maximum(hi - lo, 1e-300)
        c = max(float(cell), float(np.prod(ext) / max_cells) ** (1.0 / 3.0))
        dims = np.maximum(1, np.floor(ext / c).astype(np.int64))   # cells at least c wide
        self.lo, self.dims = lo, dims
        self.w = ext / dims
        self.cmin = float(self.w.min())
        ncell = int(np.prod(dims))
        self.data = np.zeros((ncell, cap, 4))
        self.data[..., :3] = _FAR
        self.idx = np.full((ncell, cap), -1, dtype=np.int32)
        self.count = np.zeros(ncell, dtype=np.int32)
        self.size = 0

    def _ijk(self, x):
        ijk = np.floor((x - self.lo) / self.w).astype(np.int64)
        return np.clip(ijk, 0, self.dims - 1)

    def _flat(self, ijk):
        return (ijk[..., 0] * self.dims[1] + ijk[..., 1]) * self.dims[2] + ijk[..., 2]

    def insert(self, idx: np.ndarray, x: np.ndarray, r: np.ndarray) -> None:
        if len(idx) == 0:
            return
        cid = self._flat(self._ijk(x))
        order = np.argsort(cid, kind="stable")
        cs = cid[order]
        k = np.arange(len(cs))
        start = np.r_[True, cs[1:] != cs[:-1]]
        rank = k - np.maximum.accumulate(np.where(start, k, 0))
        slot = self.count[cs] + rank
        need = int(slot.max()) + 1
        cap = self.data.shape[1]
        if need > cap:
            grow = max(need, 2 * cap) - cap
            pad = np.zeros((len(self.count), grow, 4))
            pad[..., :3] = _FAR
            self.data = np.concatenate([self.data, pad], axis=1)
            self.idx = np.concatenate([self.idx, np.full((len(self.count), grow), -1, dtype=np.int32)],
                                      axis=1)
        self.data[cs, slot, :3] = x[order]
        self.data[cs, slot, 3] = r[order]
        self.idx[cs, slot] = idx[order]
        self.count += np.bincount(cs, minlength=len(self.count)).astype(np.int32)
        self.size += len(idx)

    def stencil(self, x: np.ndarray, reach: float) -> np.ndarray:
        """(K, S) cell ids around the points x that cover every sphere centre within
        ``reach`` [m] of them (clipped to the grid, so some repeat)."""
        k = math.ceil(reach / self.cmin - 1e-12)
        rng_ = np.arange(-k, k + 1)
        off = np.stack(np.meshgrid(rng_, rng_, rng_, indexing="ij"), -1).reshape(-1, 3)
        ijk = self._ijk(x)[:, None, :] + off[None, :, :]
        return self._flat(np.clip(ijk, 0, self.dims - 1))

    def any_overlap(self, x: np.ndarray, r: np.ndarray, reach: float) -> np.ndarray:
        """True for each sphere (x, r) that overlaps a stored one (d < r + r_j)."""
        ncap = int(self.count.max())
        d = self.data[self.stencil(x, reach), :ncap]             # (K, S, cap, 4)
        dx = d[..., 0] - x[:, 0, None, None]
        d2 = dx * dx
        dx = d[..., 1] - x[:, 1, None, None]
        d2 += dx * dx
        dx = d[..., 2] - x[:, 2, None, None]
        d2 += dx * dx
        rs = d[..., 3] + r[:, None, None]
        return np.any((d2 < rs * rs).reshape(len(x), -1), axis=1)


class _Bands:
    """Placed spheres, binned into radius bands a factor sqrt(2) wide, one grid per band
    (cells 2 r_max(band) wide: a query of radius r <= r_max looks at 27 cells per band)."""

    def __init__(self, lo, hi, radii: np.ndarray, max_cells: int):
        self.lo, self.hi, self.max_cells = lo, hi, max_cells
        rmax = float(radii.max())
        self.band_of = np.floor(2.0 * np.log2(rmax / radii) + 1e-9).astype(np.int64)
        bands, counts = np.unique(self.band_of, return_counts=True)
        self.rmax_band = {int(b): float(radii[self.band_of == b].max()) for b in bands}
        # at most 8 cells per ball of the band: a sparse band gets wider cells, not more memory
        self.cells_band = {int(b): int(min(max_cells, 8 * c + 4096)) for b, c in zip(bands, counts)}
        self.grids: dict[int, _Grid] = {}

    def insert(self, idx, x, r):
        bo = self.band_of[idx]
        for b in np.unique(bo):
            sel = bo == b
            b = int(b)
            if b not in self.grids:
                self.grids[b] = _Grid(self.lo, self.hi, 2.0 * self.rmax_band[b], self.cells_band[b])
            self.grids[b].insert(idx[sel], x[sel], r[sel])

    def overlaps(self, x, r, near_band: int = 0, chunk: int = 4096) -> np.ndarray:
        """True for each sphere (x, r) that overlaps a placed sphere; bands nearest to
        ``near_band`` are tried first (they reject most)."""
        hit = np.zeros(len(x), dtype=bool)
        for b in sorted(self.grids, key=lambda b: (abs(b - near_band), b)):
            g = self.grids[b]
            todo = np.nonzero(~hit)[0]
            if len(todo) == 0:
                break
            reach = float(r[todo].max()) + self.rmax_band[b]
            for s in range(0, len(todo), chunk):
                t = todo[s:s + chunk]
                hit[t] = g.any_overlap(x[t], r[t], reach)
        return hit


def _earlier_conflicts(x: np.ndarray, r: np.ndarray, lo, hi, max_cells: int) -> np.ndarray:
    """True for each sphere that overlaps an earlier sphere of the same list."""
    n = len(x)
    if n < 2:
        return np.zeros(n, dtype=bool)
    if n <= 600:
        d2 = np.sum((x[:, None, :] - x[None, :, :]) ** 2, axis=2)
        rs = r[:, None] + r[None, :]
        tri = np.tri(n, k=-1, dtype=bool)          # j < i
        return np.any(tri & (d2 < rs * rs), axis=1)
    pairs = _overlap_pairs(x, r, lo, hi, max_cells)
    bad = np.zeros(n, dtype=bool)
    bad[np.maximum(pairs[:, 0], pairs[:, 1])] = True
    return bad


def _overlap_pairs(x: np.ndarray, r: np.ndarray, lo, hi, max_cells: int = 1 << 22) -> np.ndarray:
    """(P, 2) index pairs (i < j) of overlapping spheres, d_ij < r_i + r_j (band grids, O(N))."""
    n = len(r)
    bands = _Bands(lo, hi, r, max_cells)
    idx = np.arange(n, dtype=np.int32)
    bands.insert(idx, x, r)
    out = []
    for b, g in bands.grids.items():
        ncap = int(g.count.max())
        for s in range(0, n, 4096):
            t = idx[s:s + 4096]
            cid = g.stencil(x[t], float(r[t].max()) + bands.rmax_band[b])
            cid = np.sort(cid, axis=1)                                # drop repeated (clipped) cells
            dup = np.zeros(cid.shape, dtype=bool)
            dup[:, 1:] = cid[:, 1:] == cid[:, :-1]
            d = g.data[cid, :ncap]
            j = np.where(dup[:, :, None], -1, g.idx[cid, :ncap])
            d2 = np.sum((d[..., :3] - x[t, None, None, :]) ** 2, axis=-1)
            rs = d[..., 3] + r[t, None, None]
            hit = (d2 < rs * rs) & (j > t[:, None, None])
            ii, ss, cc = np.nonzero(hit)
            out.append(np.column_stack([t[ii], j[ii, ss, cc]]))
    return np.concatenate(out) if out else np.zeros((0, 2), dtype=np.int64)


def _touching_overlaps(x: np.ndarray, r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The overlap r_i + r_j - d_ij of every touching pair (d_ij < r_i + r_j) and the smaller
    radius of each, found by the engine's neighbour search (a Model of the balls alone, with a
    contact model whose constants do not matter: only the geometry is read).  The band grids of
    ``_overlap_pairs`` take the same pairs, but their numpy temporaries grow with the cells a
    coarse ball's reach spans in a fine band: a 247,000-ball goaf slab took 25 s and 850 MB
    there, against about half a second here."""
    from .contact import LinearContact
    from .model import Model
    m = Model()
    m.add_balls(x, r, density=1000.0)
    m.set_contact(LinearContact(kn=1.0, friction=0.0))
    c = m.contacts()
    rr = np.asarray(m.balls.radius)
    i1, i2 = np.asarray(c["i1"]), np.asarray(c["i2"])
    ball = i2 >= 0          # (no walls: every contact is between two balls)
    return np.asarray(c["overlap"])[ball], np.minimum(rr[i1[ball]], rr[i2[ball]])


def max_overlap(positions, radii, container: Container | None = None) -> tuple[float, float]:
    """Largest ball-ball overlap r_i + r_j - d_ij, or penetration of the container [m], and
    the largest overlap divided by the smaller radius involved [-]; (0, 0) when nothing
    overlaps."""
    x = np.asarray(positions, float).reshape(-1, 3)
    r = np.asarray(radii, float).reshape(-1)
    if len(r) == 0:
        return 0.0, 0.0
    worst, ratio = 0.0, 0.0
    ov, rmin = _touching_overlaps(x, r)
    if len(ov):
        worst = float(ov.max())
        ratio = float((ov / rmin).max())
    if container is not None:
        pen = container.penetration(x, r)
        worst = max(worst, float(pen.max()))
        ratio = max(ratio, float((pen / r).max()))
    return worst, ratio


# ---------------------------------------------------------------------------- generation
def _rng(seed) -> np.random.Generator:
    if isinstance(seed, np.random.Generator):
        return seed
    if seed is None or (isinstance(seed, (int, np.integer)) and not isinstance(seed, bool) and seed >= 0):
        return np.random.default_rng(seed)
    raise ValueError(f"seed = {seed!r}: must be a whole number >= 0, None or a numpy Generator")


def _check_request(container, groups, porosity, method, max_balls):
    if not isinstance(container, (Box, Cylinder)):
        raise TypeError(f"container: expected a Box or a Cylinder, got {type(container).__name__}")
    if isinstance(groups, SizeGroup):
        groups = [groups]
    groups = list(groups) if isinstance(groups, Sequence) else None
    if not groups:
        raise ValueError("groups: give at least one SizeGroup (or a list from grading_curve)")
    for i, g in enumerate(groups):
        if not isinstance(g, SizeGroup):
            raise TypeError(f"groups[{i}]: expected a SizeGroup, got {type(g).__name__}")
    names = [g.name for g in groups]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise ValueError(f"groups: names must be unique, {dup} repeat")
    total = sum(g.fraction for g in groups)
    if abs(total - 1.0) > 1e-6:
        raise ValueError(f"groups: fractions {[g.fraction for g in groups]} sum to {total:.6g}; "
                         f"the solid-volume fractions must sum to 1 (within 1e-6)")
    if method not in ("auto", "insertion", "expansion"):
        raise ValueError(f"method = {method!r}: must be 'auto', 'insertion' or 'expansion'")
    lo_allowed = MIN_INSERTION_POROSITY if method == "insertion" else MIN_POROSITY
    try:
        n = float(porosity)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"porosity: expected a number, got {porosity!r}") from exc
    if not (math.isfinite(n) and lo_allowed <= n < 1.0):
        why = (" (random insertion jams above this; use method='expansion' or 'auto')"
               if method == "insertion" else " (random packings of spheres cannot be denser)")
        raise ValueError(f"porosity = {porosity!r}: must lie in [{lo_allowed}, 1) for method={method!r}{why}")
    rmax = max(g.rmax for g in groups)
    if not container.fits(rmax):
        raise ValueError(f"container: the largest radius {rmax:.6g} m (group "
                         f"{max(groups, key=lambda g: g.rmax).name!r}) needs a container at least "
                         f"{2 * rmax:.6g} m across, got {container.size_text()}")
    whole_number("max_balls", max_balls, 1)
    return groups, n


def _draw_radii(groups, solid_volume, rng, max_balls):
    """Radii of every group until its solid volume f_k V_s is reached (the count that lands
    closest to it)."""
    radii, gidx = [], []
    for k, g in enumerate(groups):
        target = g.fraction * solid_volume
        mean_v = g.mean_volume()
        expect = target / mean_v
        if expect > max_balls:
            raise ValueError(f"groups[{g.name!r}]: fraction {g.fraction:g} of the solid needs about "
                             f"{expect:.3g} balls; max_balls = {max_balls} (raise it, or coarsen the group)")
        if g.kind == "fixed" or g.rmin == g.rmax:
            n = round(target / mean_v)
            r = np.full(n, g.rmin)
        else:
            r = np.empty(0)
            while 4.0 / 3.0 * np.pi * np.sum(r**3) < target:
                r = np.concatenate([r, g.draw(rng, int(0.1 * expect) + 16)])
            cv = np.cumsum(4.0 / 3.0 * np.pi * r**3)
            n = int(np.argmin(np.abs(cv - target))) + 1
            if abs(cv[n - 1] - target) > target:          # even one ball overshoots
                n = 0
            r = r[:n]
        if len(r) == 0:
            raise ValueError(f"groups[{g.name!r}]: its fraction {g.fraction:g} of the solid is "
                             f"{target:.3g} m^3, less than half a ball of mean volume {mean_v:.3g} m^3; "
                             f"raise the fraction or the container, or drop the group")
        radii.append(r)
        gidx.append(np.full(len(r), k, dtype=np.int32))
    radii = np.concatenate(radii)
    if len(radii) > max_balls:
        raise ValueError(f"the request needs {len(radii)} balls; max_balls = {max_balls}")
    return radii, np.concatenate(gidx)


class _Stalled(Exception):
    def __init__(self, placed: int, total: int, solid_fraction: float, trials: int = 0):
        self.placed, self.total, self.solid_fraction, self.trials = placed, total, solid_fraction, trials


def _insert(container, radii, rng, *, max_trials_per_ball: int, max_cells: int, batch_trials: int = 1 << 16):
    """Random sequential insertion, largest first.  Returns positions (N, 3) and trials.

    Balls are tried in batches of nearly equal radii (within 10 % of the largest left, so
    that smaller balls never take the room of larger ones), each with m trial positions;
    a ball takes its first trial that overlaps no placed ball, and the later of two
    accepted trials that overlap each other is retried.  m follows the estimated success
    probability p per trial (m ~ 1/p, the maximum-likelihood estimate from the index of the
    first success).  Raises _Stalled once the trials exceed ``max_trials_per_ball`` per ball
    on average, or as soon as a round of at least 150 x ``max_trials_per_ball`` trials shows a
    success rate below 1 / (50 x ``max_trials_per_ball``) (jammed: no use going on).
    """
    n = len(radii)
    lo, hi = container.bounds
    pos = np.zeros((n, 3))
    bands = _Bands(lo, hi, radii, max_cells)
    todo = np.argsort(-radii, kind="stable")
    trials = 0
    m = 1
    budget = max_trials_per_ball * n + 100_000
    p_min = 1.0 / (50.0 * max_trials_per_ball)     # a ball this hard to place: the packing has jammed
    vol = 4.0 / 3.0 * np.pi * radii**3
    while len(todo):
        same = int(np.searchsorted(-radii[todo], -0.9 * radii[todo[0]], side="right"))
        k = max(1, min(same, batch_trials // m))
        batch = todo[:k]
        rb = np.repeat(radii[batch], m)
        x = container.sample(rng, rb)
        ok = ~bands.overlaps(x, rb, near_band=int(bands.band_of[batch[0]]))
        ok = ok.reshape(k, m)
        has = ok.any(axis=1)
        first = np.argmax(ok, axis=1)
        sel = np.nonzero(has)[0]
        xs = x.reshape(k, m, 3)[sel, first[sel]]
        if len(sel):
            bad = _earlier_conflicts(xs, radii[batch[sel]], lo, hi, max_cells)
            sel, xs = sel[~bad], xs[~bad]
        acc = np.zeros(k, dtype=bool)
        acc[sel] = True
        pos[batch[sel]] = xs
        bands.insert(batch[sel].astype(np.int32), xs, radii[batch[sel]])
        todo = np.concatenate([batch[~acc], todo[k:]])
        trials += k * m
        used = float(np.sum(np.where(has, first + 1, m)))
        p = max(float(has.sum()), 0.5) / used
        m = int(min(max(round(1.0 / p), 1), 4096))
        hopeless = used >= 3.0 / p_min and has.sum() / used < p_min
        if (trials > budget or hopeless) and len(todo):
            mask = np.ones(n, dtype=bool)
            mask[todo] = False
            raise _Stalled(n - len(todo), n, float(vol[mask].sum() / container.volume), trials)
    return pos, trials


def _relax_model(container, pos, radii, *, threads):
    """A Model for relaxing overlaps: frictionless linear springs of one stiffness, every
    ball of one mass (density ~ r^-3: quasi-static relaxation does not depend on the masses,
    and equal masses give every ball the same time scale), local damping 0.7, no gravity,
    the container as walls, dt = 0.8 x the critical time step."""
    from .contact import LinearContact
    from .model import Model
    m = Model(threads=threads, skin=0.2 * float(radii.min()))
    rmed = float(np.median(radii))
    m.add_balls(pos, radii, 1000.0 * (rmed / radii) ** 3, group="relax")
    container.add_walls(m)
    m.set_contact(LinearContact(kn=1e3, friction=0.0))
    m.local_damping = 0.7
    m.dt = 0.8 * m.critical_timestep()
    return m


def _overlap_ratio_model(m) -> float:
    """Largest contact overlap divided by the smaller radius (a wall counts as infinite)."""
    c = m.contacts()
    if len(c["overlap"]) == 0:
        return 0.0
    r = m.balls.radius
    r1 = r[c["i1"]]
    i2 = c["i2"]
    r2 = np.where(i2 >= 0, r[np.maximum(i2, 0)], np.inf)
    return float(np.max(c["overlap"] / np.minimum(r1, r2)))


def _expand(container, radii, rng, *, max_overlap_ratio, stages, stage_steps, max_steps, threads,
            max_trials_per_ball, max_cells, porosity, check_every: int = 100):
    """PFC-style radius expansion: insert the balls shrunk by s0 (porosity
    EXPANSION_START_POROSITY), grow them to full size in ``stages`` geometric steps and relax
    each with a Model (intermediate stages until the overlaps are below 5 x the tolerance or
    ``stage_steps``; the last until ``max_overlap_ratio`` or ``max_steps`` in all)."""
    solid = float(np.sum(4.0 / 3.0 * np.pi * radii**3)) / container.volume
    s0 = min(1.0, ((1.0 - EXPANSION_START_POROSITY) / solid) ** (1.0 / 3.0))
    pos, trials = _insert(container, radii * s0, rng, max_trials_per_ball=max_trials_per_ball,
                          max_cells=max_cells)
    steps = 0
    scales = s0 ** (1.0 - np.arange(1, stages + 1) / stages) if s0 < 1.0 else np.array([1.0])
    ratio = 0.0
    for si, s in enumerate(scales):
        m = _relax_model(container, pos, radii * s, threads=threads)
        last = si == len(scales) - 1
        limit = max_steps - steps if last else min(stage_steps, max_steps - steps)
        tol = max_overlap_ratio if last else 5.0 * max_overlap_ratio
        done = 0
        ratio = _overlap_ratio_model(m)
        while done < limit and ratio > tol:
            n = min(check_every, limit - done)
            m.cycle(n)
            done += n
            ratio = _overlap_ratio_model(m)
        steps += done
        # back in the original order (the engine re-sorts balls): ids are 0..N-1 in input order
        pos = np.array(m.balls.position[m.index_of(np.arange(len(radii)))])
        m = None            # (before the next stage's model: not two engines at once)
    if ratio > max_overlap_ratio:
        raise ValueError(
            f"porosity = {porosity!r}: after radius expansion and {steps} relaxation steps the largest "
            f"overlap is still {100 * ratio:.3g} % of a radius (allowed: max_overlap = "
            f"{100 * max_overlap_ratio:.3g} %); "
            f"this grading cannot be packed so densely at random in this container - raise the porosity, "
            f"or max_overlap, or relax_steps")
    return pos, trials, steps


def _report(method, container, pos, radii, gidx, targets, porosity, trials, steps, t0, extra=None,
            seconds0=0.0):
    """targets: (name, target fraction) per group, in group-index order; the time is counted
    from perf_counter() = t0 to the end of the report (plus seconds0)."""
    vol = 4.0 / 3.0 * np.pi * radii**3
    total = float(vol.sum())
    reps = {}
    for k, (name, frac) in enumerate(targets):
        sel = gidx == k
        reps[name] = GroupReport(int(sel.sum()), float(vol[sel].sum() / total), float(frac),
                                 float(radii[sel].min()), float(radii[sel].max()))
    ov, ratio = max_overlap(pos, radii, container)
    return GenerationReport(method, 1.0 - total / container.volume, float(porosity), reps, ov, ratio,
                            int(trials), int(steps), seconds0 + time.perf_counter() - t0, dict(extra or {}))


def generate(container: Container, groups, porosity: float, *, seed=None, method: str = "auto",
             max_overlap: float = 0.01, relax_stages: int = 1, stage_steps: int = 5000,
             relax_steps: int = 50_000, threads: int | None = None, max_trials_per_ball: int | None = None,
             max_balls: int = 5_000_000, max_cells: int = 1 << 22) -> Specimen:
    """Fill a container with size groups at a target porosity.

    Args:
        container: :class:`Box` or :class:`Cylinder`.
        groups: a list of :class:`SizeGroup` (fractions summing to 1), e.g. from
            :func:`grading_curve`.
        porosity: target porosity n = 1 - V_solid / V_container [-]; >= 0.45 for
            ``method="insertion"``, >= 0.26 otherwise.
        seed: int, None or a ``numpy.random.Generator`` (radii are drawn first, then the
            positions, from the same generator).
        method: "auto" (insertion, then expansion if insertion stalls; expansion at once
            below porosity 0.45), "insertion" or "expansion" (see the module docstring).
        max_overlap: expansion stops relaxing when the largest overlap is below this
            fraction of the smaller radius of the pair [-].
        relax_stages: radius-growth stages of the expansion; ``stage_steps`` Model cycles
            each, then up to ``relax_steps`` cycles in all.
        threads: Model threads for the relaxation (default: ``seepdem.default_threads()``).
        max_trials_per_ball: insertion gives up (stalls) after this many attempts per ball
            on average, or at once when one ball would need 50 times that (jammed); default
            200 with "auto" (expansion then takes over), 2000 with "insertion".  The goaf
            specimen needs about 20 per ball, at 1/8 of its volume about 80, a box only 13 big
            balls wide about 250.
        max_balls: refuse requests that need more balls.
        max_cells: cap on the cells of one overlap grid (each grid also has at most 8 cells
            per ball of its band; memory: 36 bytes per slot, 2 or more slots per cell).

    Returns:
        :class:`Specimen` with positions, radii, groups and a :class:`GenerationReport`.

    Raises:
        ValueError: impossible requests (fractions not summing to 1, a porosity out of
            reach, a container narrower than the largest ball, a group too small for one
            ball), naming the argument, its value and what is allowed.
    """
    t0 = time.perf_counter()
    groups, n_target = _check_request(container, groups, porosity, method, max_balls)
    in_range("max_overlap", max_overlap, 0.0, 0.5, lo_open=True)
    if max_trials_per_ball is None:
        max_trials_per_ball = 2000 if method == "insertion" else 200
    for name, v in (("relax_stages", relax_stages), ("stage_steps", stage_steps),
                    ("relax_steps", relax_steps), ("max_trials_per_ball", max_trials_per_ball),
                    ("max_cells", max_cells)):
        whole_number(name, v, 1)
    rng = _rng(seed)
    radii, gidx = _draw_radii(groups, (1.0 - n_target) * container.volume, rng, max_balls)
    kw = {"max_trials_per_ball": max_trials_per_ball, "max_cells": max_cells}
    used = method
    steps = 0
    try:
        if method == "expansion" or n_target < MIN_INSERTION_POROSITY:
            raise _Stalled(0, len(radii), 0.0)
        pos, trials = _insert(container, radii, rng, **kw)
        used = "insertion"
    except _Stalled as st:
        if method == "insertion":
            raise ValueError(
                f"porosity = {porosity!r}: random insertion stalled at {st.placed} of {st.total} balls "
                f"(porosity {1 - st.solid_fraction:.4f}); use method='expansion' or 'auto', or a higher "
                f"porosity") from None
        pos, trials, steps = _expand(container, radii, rng, max_overlap_ratio=float(max_overlap),
                                     stages=relax_stages, stage_steps=stage_steps, max_steps=relax_steps,
                                     threads=threads, porosity=porosity, **kw)
        trials += st.trials
        used = "expansion"
    rep = _report(used, container, pos, radii, gidx, [(g.name, g.fraction) for g in groups], n_target, trials,
                  steps, t0)
    return Specimen(pos, radii, gidx, tuple(g.name for g in groups), container, rep)


def deposit(specimen: Specimen, *, contact=None, density=2600.0, gravity: float = 9.81,
            local_damping: float = 0.7, ratio: float = 1e-2, check_interval: int = 1000,
            max_steps: int = 200_000, dt: float | None = None, threads: int | None = None) -> Specimen:
    """Let a specimen settle under gravity (-z) in its container, with a :class:`seepdem.Model`.

    Two phases: the balls first fall without local damping (which would slow a free fall to
    (1 - alpha) g) for the free-fall time of the container's height, sqrt(2 h / g), plus 20 %;
    then local damping is switched on and the model cycles until PFC's mean unbalanced-force
    ratio (:func:`seepdem.measure.unbalanced_force_ratio`) is below ``ratio``, checked every
    ``check_interval`` steps.

    Args:
        specimen: from :func:`generate`.
        contact: a contact model for every pair (default ``LinearContact(emod=1e8, kratio=2,
            friction=0.5, damping_normal=0.3, no_tension=True)``: soft enough for a quick
            settle; the weight of a 0.1 m column of rock strains it by about 1e-5).
        density: [kg/m^3], a value or a mapping group -> value.
        gravity: [m/s^2] along -z.
        local_damping: PFC local damping of the settling phase [-].
        ratio: the unbalanced-force ratio to stop at [-] (a small settled bed keeps a few
            rattlers on its surface; 1e-2 is a settled bed, 1e-5 PFC's default for a loaded one).
        max_steps: give up (RuntimeError) after this many cycles.
        dt: time step [s] (default 0.5 x the critical time step).

    Returns:
        A new :class:`Specimen` (method "...+deposition"); ``report.extra`` holds
        ``bed_height`` (highest ball top above the floor [m]), ``bed_porosity`` (1 - V_s /
        (A bed_height), A the container's base area: an estimate, the rough surface makes it
        high) and the final ``unbalanced_force_ratio``.
    """
    from .contact import LinearContact
    from .measure import unbalanced_force_ratio
    from .model import Model
    t0 = time.perf_counter()
    positive("gravity", gravity)
    in_range("ratio", ratio, 0.0, 1.0, lo_open=True)
    in_range("local_damping", local_damping, 0.0, 1.0, hi_open=True)
    for name, v in (("check_interval", check_interval), ("max_steps", max_steps)):
        whole_number(name, v, 1)
    if contact is None:
        contact = LinearContact(emod=1e8, kratio=2.0, friction=0.5, damping_normal=0.3, no_tension=True)
    m = Model(threads=threads, skin=0.2 * float(specimen.radii.min()))
    ids = add_specimen(m, specimen, density=density, walls=True)
    m.set_contact(contact)
    m.gravity = (0.0, 0.0, -float(gravity))
    m.dt = 0.5 * m.critical_timestep() if dt is None else positive("dt", dt)
    lo, hi = specimen.container.bounds
    fall = math.ceil(1.2 * math.sqrt(2.0 * float(hi[2] - lo[2]) / float(gravity)) / m.dt)
    m.local_damping = 0.0
    m.cycle(min(fall, max_steps))
    steps = min(fall, max_steps)
    m.local_damping = local_damping
    while True:
        m.cycle(check_interval)
        steps += check_interval
        value = unbalanced_force_ratio(m)
        if value < ratio:
            break
        if steps >= max_steps:
            raise RuntimeError(f"deposit: the unbalanced-force ratio is {value:.3g} after {steps} steps "
                               f"(wanted < {ratio:g}); raise max_steps or ratio")
    # add_specimen added the balls group by group; map back to the specimen's order
    back = np.empty(len(specimen), dtype=np.int64)
    back[np.concatenate([np.nonzero(specimen.group == k)[0] for k in range(len(specimen.group_names))])] = \
        np.concatenate([ids[name] for name in specimen.group_names])
    pos = np.array(m.balls.position[m.index_of(back)])
    r = specimen.radii
    top = float(np.max(pos[:, 2] + r)) - float(lo[2])
    vs = float(np.sum(4.0 / 3.0 * np.pi * r**3))
    old = specimen.report
    targets = [(name, g.target_fraction) for name, g in old.groups.items()]
    rep = _report(old.method + "+deposition", specimen.container, pos, r, specimen.group, targets,
                  old.target_porosity, old.trials, old.relax_steps + steps, t0,
                  {"bed_height": top, "bed_porosity": 1.0 - vs / (specimen.container.base_area * top),
                   "unbalanced_force_ratio": value}, seconds0=old.seconds)
    return Specimen(pos, r.copy(), specimen.group.copy(), specimen.group_names, specimen.container, rep)
