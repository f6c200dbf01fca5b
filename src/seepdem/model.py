"""The model: balls, walls, contact models and the cycle loop, over the C++ engine.

Units are SI throughout.  The engine keeps PFC's cycle order and its leapfrog integration:
``balls.velocity`` holds v(t - dt/2) relative to the positions and forces at time t.
"""
from __future__ import annotations

import math
import math
import os
from collections.abc import Iterable, Mapping

import numpy as np

from . import _core
from ._validate import finite_array, in_range, positive, vector3, whole_number
from .contact import ContactModel, Material, mix

WALL_GROUP = "wall"
_DOF_BITS = {"x": 1, "y": 2, "z": 4, "rx": 8, "ry": 16, "rz": 32}


def default_threads() -> int:
    """Threads from SEEPDEM_NUM_THREADS, else OMP_NUM_THREADS, else all cores."""
    for var in ("SEEPDEM_NUM_THREADS", "OMP_NUM_THREADS"):
        v = os.environ.get(var)
        if v:
            try:
                n = int(v)
            except ValueError as exc:
                raise ValueError(f"{var} = {v!r}: must be a whole number >= 1") from exc
            if n < 1:
                raise ValueError(f"{var} = {v!r}: must be a whole number >= 1")
            return n
    return max(1, int(_core.num_procs()))


class Balls:
    """Zero-copy numpy views of the ball arrays, in the engine's current order.

    The order changes when balls are added or deleted and when the engine re-sorts them
    for cache locality: take a fresh view after ``cycle`` and use ``id`` to follow a ball.
    Assigning a whole array (``balls.position = x``) copies into the engine and makes it
    rebuild its contacts; writing into a view in place is allowed too, then call
    ``model.invalidate()``.
    """

    def __init__(self, model: "Model"):
        self._m = model
        self._e = model._engine

    def __len__(self) -> int:
        return int(self._e.size)

    def _set(self, name: str, attr: str, value, tail):
        view = getattr(self._e, attr)
        a = finite_array(name, value)
        try:
            view[...] = np.broadcast_to(a, view.shape)
        except ValueError as exc:
            raise ValueError(f"{name}: expected shape {view.shape}, got {a.shape}") from exc
        self._e.invalidate()

    @property
    def position(self) -> np.ndarray:
        """(N, 3) centres [m]."""
        return self._e.pos

    @position.setter
    def position(self, v):
        self._set("position", "pos", v, (3,))

    @property
    def velocity(self) -> np.ndarray:
        """(N, 3) velocities [m/s] (half a step behind the positions, as PFC)."""
        return self._e.vel

    @velocity.setter
    def velocity(self, v):
        self._set("velocity", "vel", v, (3,))

    @property
    def angular_velocity(self) -> np.ndarray:
        """(N, 3) angular velocities [rad/s]."""
        return self._e.omega

    @angular_velocity.setter
    def angular_velocity(self, v):
        self._set("angular_velocity", "omega", v, (3,))

    @property
    def force(self) -> np.ndarray:
        """(N, 3) unbalanced force at the current positions [N]: contacts + applied +
        gravity + body force (local damping not included)."""
        self._e.ensure_forces()
        return self._e.force

    @property
    def torque(self) -> np.ndarray:
        """(N, 3) moment about the centre [N m]."""
        self._e.ensure_forces()
        return self._e.torque

    @property
    def applied_force(self) -> np.ndarray:
        """(N, 3) extra force applied every step [N] (user loads, fluid forces)."""
        return self._e.applied_force

    @applied_force.setter
    def applied_force(self, v):
        self._set("applied_force", "applied_force", v, (3,))

    @property
    def radius(self) -> np.ndarray:
        """(N,) radii [m] (read only: the mass follows the radius)."""
        r = self._e.radius
        r.flags.writeable = False
        return r

    @property
    def mass(self) -> np.ndarray:
        """(N,) masses [kg]."""
        m = self._e.mass
        m.flags.writeable = False
        return m

    @property
    def density(self) -> np.ndarray:
        """(N,) densities [kg/m^3]."""
        r = self._e.radius
        return self._e.mass / (4.0 / 3.0 * np.pi * r**3)

    @property
    def inertia(self) -> np.ndarray:
        """(N,) moments of inertia 2/5 m r^2 [kg m^2]."""
        return 0.4 * self._e.mass * self._e.radius**2

    @property
    def id(self) -> np.ndarray:
        """(N,) ids, stable across reordering and deletion."""
        a = self._e.id
        a.flags.writeable = False
        return a

    @property
    def group(self) -> np.ndarray:
        """(N,) group index (``model.group_names[index]`` is its name)."""
        a = self._e.group
        a.flags.writeable = False
        return a

    @property
    def fixed(self) -> np.ndarray:
        """(N,) bit mask of fixed velocity components (x, y, z, rx, ry, rz = 1, 2, 4, 8, 16, 32)."""
        return self._e.fixed


_WALL_KIND_NAMES = {_core.WallKind.Plane: "plane", _core.WallKind.Rectangle: "rectangle",
                    _core.WallKind.Cylinder: "cylinder"}


class Wall:
    """A named wall of the model (a handle: it always shows the engine's current state)."""

    def __init__(self, model: "Model", name: str, index: int):
        self._m, self.name, self.index = model, name, index

    def _data(self):
        return self._m._engine.get_wall(self.index)

    @property
    def kind(self) -> str:
        """"plane", "rectangle" or "cylinder"."""
        return _WALL_KIND_NAMES[self._data().kind]

    @property
    def position(self) -> np.ndarray:
        """Reference point (plane), centre (rectangle) or axis point (cylinder) [m]."""
        return np.array(self._data().pos)

    @position.setter
    def position(self, p):
        self._m._engine.set_wall_pos(self.index, vector3(f"walls[{self.name!r}].position", p))

    @property
    def normal(self) -> np.ndarray:
        """Unit normal (for a plane: towards the balls; for a cylinder: its axis)."""
        return np.array(self._data().normal)

    @property
    def radius(self) -> float | None:
        """Radius of a cylinder [m] (None for the other kinds)."""
        d = self._data()
        return float(d.radius) if d.kind == _core.WallKind.Cylinder else None

    @property
    def axial_range(self) -> tuple[float, float] | None:
        """(zmin, zmax) of a cylinder along its axis from ``position`` [m] (+-inf: open-ended;
        None for the other kinds)."""
        d = self._data()
        return (float(d.axial_min), float(d.axial_max)) if d.kind == _core.WallKind.Cylinder else None

    @property
    def screen(self) -> float:
        """Screen opening [m]: balls of radius below it pass through the wall (0: solid)."""
        return float(self._data().screen)

    @property
    def velocity(self) -> np.ndarray:
        """Translational velocity [m/s]; set it to move the wall (or let a servo do it)."""
        return np.array(self._data().vel)

    @velocity.setter
    def velocity(self, v):
        self._m._engine.set_wall_vel(self.index, vector3(f"walls[{self.name!r}].velocity", v))

    @property
    def force(self) -> np.ndarray:
        """Resultant force of the balls on the wall [N]."""
        self._m._engine.ensure_forces()
        return np.array(self._data().force)

    @property
    def moment(self) -> np.ndarray:
        """Resultant moment about ``position`` [N m]."""
        self._m._engine.ensure_forces()
        return np.array(self._data().moment)

    @property
    def stiffness(self) -> float:
        """Sum of the normal stiffnesses of the wall's contacts [N/m] (servo gain)."""
        self._m._engine.ensure_forces()
        return float(self._data().kn_sum)

    @property
    def num_contacts(self) -> int:
        self._m._engine.ensure_forces()
        return int(self._data().contacts)

    @property
    def area(self) -> float | None:
        """Area of a rectangle [m^2]; for a plane, the area given to ``servo`` (else None)."""
        d = self._data()
        if d.kind == _core.WallKind.Rectangle:
            return 4.0 * d.half_u * d.half_v
        return d.servo_area if d.servo_area > 0 else None

    @property
    def normal_force(self) -> float:
        """Force with which the balls push the wall against its normal [N] (compression +).
        For a cylinder the radial pushes cancel: this is the axial force along -axis, the
        share of the load that wall friction carries."""
        return float(-np.dot(self.force, self.normal))

    @property
    def stress(self) -> float:
        """Normal stress on the wall [Pa]: normal_force / area (needs an area)."""
        a = self.area
        if a is None:
            raise ValueError(f"walls[{self.name!r}].stress: a plane has no area; give one to servo(area=...)")
        return self.normal_force / a

    def servo(self, stress: float, area: float | None = None, gain: float = 0.8, max_velocity: float = 0.1) -> None:
        """Hold a normal stress on this wall with PFC's servo (METHOD.md): every step its
        velocity along the normal becomes v = G (sigma A - F), G = gain / (K_c dt), K_c the
        sum of its contact stiffnesses, |v| <= max_velocity.

        Args:
            stress (float): target normal stress sigma [Pa], >= 0.
            area (float): loaded area A [m^2] (required for a plane; a rectangle knows its own).
            gain (float): alpha in (0, 1] [-].
            max_velocity (float): cap on |v| [m/s], > 0.
        """
        stress = positive(f"walls[{self.name!r}].servo stress", stress, allow_zero=True)
        gain = in_range(f"walls[{self.name!r}].servo gain", gain, 0.0, 1.0, lo_open=True)
        vmax = positive(f"walls[{self.name!r}].servo max_velocity", max_velocity)
        d = self._data()
        if d.kind == _core.WallKind.Cylinder:
            raise ValueError(f"walls[{self.name!r}].servo: a servo on a cylinder wall is not supported; "
                             f"servo a plane (a piston) instead")
        if area is None:
            if d.kind != _core.WallKind.Rectangle:
                raise ValueError(f"walls[{self.name!r}].servo: area is required for an infinite plane")
            area = 4.0 * d.half_u * d.half_v
        area = positive(f"walls[{self.name!r}].servo area", area)
        self._m._engine.set_wall_servo(self.index, 1, stress, area, gain, vmax)

    def servo_off(self) -> None:
        """Stop the servo and the wall."""
        d = self._data()
        self._m._engine.set_wall_servo(self.index, 0, d.servo_stress, d.servo_area, d.servo_alpha, d.servo_vmax)

    @property
    def servo_active(self) -> bool:
        return bool(self._data().servo)

    def __repr__(self) -> str:
        return f"Wall({self.name!r}, {self.kind}, position={self.position.tolist()}, normal={self.normal.tolist()})"


class Model:
    """A DEM model of spheres and walls.

    Args:
        threads (int): OpenMP threads (default: ``default_threads()``).
        skin (float or "auto"): neighbour-list skin [m], fixed; or ``"auto"`` (the default): the
            engine picks the skin at every build from the measured drift of the balls and walls,
            starting from half the smallest radius (see ``Model.skin``).
    """

    def __init__(self, threads: int | None = None, skin: float | str | None = None):
        self._engine = _core.Engine()
        self._groups: dict[str, int] = {WALL_GROUP: 0}
        self._pair_models: dict[tuple[int, int], ContactModel] = {}
        self._default_model: ContactModel | None = None
        self._materials: dict[int, Material] = {}
        self._walls: dict[str, Wall] = {}
        self._dt_checked = False
        self.allow_large_timestep = False
        self.threads = default_threads() if threads is None else threads
        self._skin_bounds_set = False
        self.skin = "auto" if skin is None else skin

    # ------------------------------------------------------------------ settings
    @property
    def threads(self) -> int:
        return int(self._engine.nthreads)

    @threads.setter
    def threads(self, n):
        whole_number("threads", n, 1)
        self._engine.nthreads = int(n)

    @property
    def skin(self) -> float:
        """Neighbour-list skin [m]: pairs closer than r1 + r2 + skin are tracked.

        Set a number for a fixed skin, or ``"auto"`` (the default): then every neighbour build
        takes the skin that makes the step cheapest for the drift measured since the last build
        (a list of skin s lasts until a ball has moved s/2; a smaller skin means fewer pairs to
        test each step but more builds), between ``skin_bounds`` (default: 1 % of the smallest
        radius and the smallest radius); a list whose best skin fell below half its own is
        rebuilt at the next check (every 64 steps).  While the model holds bonds (or a contact
        model with a contact bond) the skin stays at least ``skin_nominal``, so that bonded
        pairs that stretch stay in the list as with the fixed default.  The choice depends only
        on the state, so a run stays deterministic, and the forces do not depend on the skin
        beyond the order of their sums (round-off).  Reading gives the skin of the current list.
        """
        return float(self._engine.skin)

    @skin.setter
    def skin(self, s):
        if isinstance(s, str):
            if s != "auto":
                raise ValueError(f"skin = {s!r}: must be a finite number > 0 [m] or 'auto'")
            self._engine.auto_skin = True
            self._skin_bounds_set = False   # the starting skin and the bounds follow the balls
            self._engine.skin_bonded = 0.0   # (no start yet: the balls give it)
            r = self._engine.radius
            if len(r):
                self._auto_skin_from(float(np.min(r)))
            return
        self._engine.skin = positive("skin", s)
        self._engine.auto_skin = False

    @property
    def auto_skin(self) -> bool:
        """True when the skin is chosen automatically (``skin = "auto"``)."""
        return bool(self._engine.auto_skin)

    @property
    def skin_bounds(self) -> tuple[float, float]:
        """(lowest, highest) skin [m] the automatic skin may take."""
        return float(self._engine.skin_lo), float(self._engine.skin_hi)

    @skin_bounds.setter
    def skin_bounds(self, b):
        try:
            lo, hi = b
        except (TypeError, ValueError) as exc:
            raise TypeError(f"skin_bounds: expected (lowest, highest) [m], got {b!r}") from exc
        lo, hi = positive("skin_bounds[0]", lo), positive("skin_bounds[1]", hi)
        if lo > hi:
            raise ValueError(f"skin_bounds = ({lo!r}, {hi!r}): the lowest must not exceed the highest")
        self._engine.skin_lo, self._engine.skin_hi = lo, hi
        self._skin_bounds_set = True

    @property
    def skin_nominal(self) -> float:
        """The skin's length scale [m]: the fixed skin, or for the automatic skin its starting
        value (half the smallest radius).  Criteria that compare a motion with the skin use it,
        so they do not move with the automatic skin."""
        if self._engine.auto_skin and self._engine.skin_bonded > 0.0:
            return float(self._engine.skin_bonded)   # (the start, kept as the bonded floor)
        return float(self._engine.skin)

    def _auto_skin_from(self, rmin: float) -> None:
        """The automatic skin's start and bounds from the smallest radius."""
        start = self._engine.skin_bonded   # the start so far (0: none)
        if start == 0.0 or 0.5 * rmin < start:
            self._engine.skin = 0.5 * rmin
            self._engine.skin_bonded = 0.5 * rmin
        if not self._skin_bounds_set:
            lo, hi = self.skin_bounds
            if hi == 0.0 or rmin < hi:
                self._engine.skin_lo, self._engine.skin_hi = 0.01 * rmin, rmin

    @property
    def dt(self) -> float:
        """Time step [s]."""
        return float(self._engine.dt)

    @dt.setter
    def dt(self, value):
        self._engine.dt = positive("dt", value)
        self._dt_checked = False

    @property
    def gravity(self) -> np.ndarray:
        """Gravitational acceleration [m/s^2]."""
        return np.array(self._engine.gravity)

    @gravity.setter
    def gravity(self, g):
        self._engine.gravity = vector3("gravity", g)
        self._engine.invalidate()

    @property
    def local_damping(self) -> float:
        """PFC local damping coefficient alpha in [0, 1): F_d = -alpha |F| sign(v)."""
        return float(self._engine.local_damping)

    @local_damping.setter
    def local_damping(self, a):
        self._engine.local_damping = in_range("local_damping", a, 0.0, 1.0, hi_open=True)

    @property
    def sort_interval(self) -> int:
        """Neighbour rebuilds between spatial sorts of the balls (0: never sort)."""
        return int(self._engine.sort_interval)

    @sort_interval.setter
    def sort_interval(self, n):
        whole_number("sort_interval", n, 0)
        self._engine.sort_interval = int(n)

    @property
    def time(self) -> float:
        """Simulated time [s]."""
        return float(self._engine.time)

    @property
    def step(self) -> int:
        """Cycles done."""
        return int(self._engine.step)

    # ------------------------------------------------------------------ groups
    @property
    def group_names(self) -> list[str]:
        """Group names by index (index 0 is the walls)."""
        return sorted(self._groups, key=self._groups.get)

    def group_index(self, name: str) -> int:
        if name not in self._groups:
            raise KeyError(f"group {name!r} is unknown; groups are {self.group_names}")
        return self._groups[name]

    def _ensure_group(self, name: str) -> int:
        if not isinstance(name, str) or not name:
            raise ValueError(f"group = {name!r}: must be a non-empty string")
        if name not in self._groups:
            self._groups[name] = len(self._groups)
            self._engine.set_groups(len(self._groups))
            self._sync_contacts()
        return self._groups[name]

    # ------------------------------------------------------------------ balls
    @property
    def balls(self) -> Balls:
        return Balls(self)

    def add_balls(self, position, radius, density=2600.0, group: str = "default", velocity=None) -> np.ndarray:
        """Add spheres; returns their ids.

        Args:
            position: (N, 3) centres [m].
            radius: (N,) or scalar radius [m], > 0.
            density: (N,) or scalar density [kg/m^3], > 0.
            group (str): group name (``"wall"`` is reserved).
            velocity: optional (N, 3) initial velocities [m/s].
        """
        pos = finite_array("position", position)
        if pos.ndim == 1:
            pos = pos.reshape(1, -1)
        if pos.ndim != 2 or pos.shape[1] != 3:
            raise ValueError(f"position: expected shape (N, 3), got {np.shape(position)}")
        n = pos.shape[0]
        r = np.broadcast_to(finite_array("radius", radius), (n,)).astype(float)
        rho = np.broadcast_to(finite_array("density", density), (n,)).astype(float)
        if n and r.min() <= 0:
            raise ValueError(f"radius = {float(r.min())!r}: every radius must be > 0")
        if n and rho.min() <= 0:
            raise ValueError(f"density = {float(rho.min())!r}: every density must be > 0")
        if group == WALL_GROUP:
            raise ValueError(f"group = {group!r}: the name is reserved for walls")
        g = self._ensure_group(group)
        if self._engine.auto_skin and n:
            self._auto_skin_from(float(r.min()))
        # the engine takes the mass as 4/3 pi rho r^3 (stored per ball only when a group holds
        # more than one density)
        first = self._engine.add_balls(np.ascontiguousarray(pos), np.ascontiguousarray(r),
                                       np.ascontiguousarray(rho), np.full(n, g, dtype=np.int32))
        ids = np.arange(first, first + n, dtype=np.int64)
        if velocity is not None:
            vel = finite_array("velocity", velocity)
            idx = self.index_of(ids)
            self._engine.vel[idx] = np.broadcast_to(vel, (n, 3))
        self._dt_checked = False
        return ids

    def index_of(self, ids) -> np.ndarray:
        """Current indices of the balls with these ids (KeyError for an unknown id)."""
        ids = np.atleast_1d(np.asarray(ids, dtype=np.int64))
        all_ids = self._engine.id
        order = np.argsort(all_ids, kind="stable")
        pos = np.searchsorted(all_ids, ids, sorter=order)
        pos = np.clip(pos, 0, max(len(all_ids) - 1, 0))
        if len(all_ids) == 0 or np.any(all_ids[order[pos]] != ids):
            missing = ids[(len(all_ids) == 0) | (all_ids[order[pos]] != ids)] if len(all_ids) else ids
            raise KeyError(f"ids not in the model: {missing[:5].tolist()}")
        return order[pos]

    def delete_balls(self, ids) -> None:
        """Delete balls by id (their contacts go with them; other contacts are kept)."""
        idx = self.index_of(ids)
        self._engine.remove_indices(np.ascontiguousarray(idx, dtype=np.int64))

    def fix(self, ids, dofs: Iterable[str] = ("x", "y", "z", "rx", "ry", "rz")) -> None:
        """Hold velocity components of balls at their current values.

        ``dofs`` names the components: "x", "y", "z" (translation), "rx", "ry", "rz"."""
        mask = self._dof_mask(dofs)
        idx = self.index_of(ids)
        self._engine.fixed[idx] |= mask

    def free(self, ids, dofs: Iterable[str] = ("x", "y", "z", "rx", "ry", "rz")) -> None:
        mask = self._dof_mask(dofs)
        idx = self.index_of(ids)
        self._engine.fixed[idx] &= np.uint8(~mask & 0xFF)

    @staticmethod
    def _dof_mask(dofs) -> np.uint8:
        if isinstance(dofs, str):
            dofs = [dofs]
        mask = 0
        for d in dofs:
            if d not in _DOF_BITS:
                raise ValueError(f"dofs: {d!r} is not one of {list(_DOF_BITS)}")
            mask |= _DOF_BITS[d]
        return np.uint8(mask)

    def set_body_force(self, group: str, accel) -> None:
        """Body force per unit mass [N/kg] on every ball of a group, on top of gravity
        (study I's axial load 'St')."""
        g = self.group_index(group)
        if g == 0:
            raise ValueError("set_body_force: group 'wall' has no balls")
        self._engine.set_body_accel(g, vector3("accel", accel))

    # ------------------------------------------------------------------ walls
    @property
    def walls(self) -> Mapping[str, Wall]:
        return dict(self._walls)

    def _check_new_wall_name(self, name) -> None:
        if not isinstance(name, str) or not name:
            raise ValueError(f"name = {name!r}: must be a non-empty string")
        if name in self._walls:
            raise ValueError(f"name = {name!r}: a wall of that name exists")

    def add_wall(self, name: str, point, normal, *, size=None, axis=None, hole_radius=None, hole_size=None,
                 hole_center=None, screen=None) -> Wall:
        """Add a wall.

        Without ``size``: an infinite plane through ``point`` [m] whose ``normal`` points
        towards the balls.  With ``size=(a, b)`` [m]: a finite rectangle centred on
        ``point``, sides a along ``axis`` (a unit vector in the plane; default chosen) and b
        along normal x axis; rectangles are two-sided.

        An opening: ``hole_radius`` [m] (a circle) or ``hole_size=(a, b)`` [m] (a rectangle,
        a along ``axis``), centred at ``hole_center`` (a point of the plane, default
        ``point``).  Balls pass through it and touch only its rim; with ``add_outlet`` behind
        it, those that pass are removed and counted.

        A screen (a sieve, e.g. the outlet mesh of a permeameter): ``screen`` [m], a radius;
        balls smaller than it pass through the wall anywhere, larger ones touch it as a solid
        wall.  The fluid's boundary condition on the face is set separately (``Coupling``).
        """
        self._check_new_wall_name(name)
        w = _core.WallData()
        w.pos = vector3("point", point)
        n = vector3("normal", normal, unit=True)
        w.normal = n
        if size is not None:
            a, b = (positive("size[0]", size[0]), positive("size[1]", size[1]))
            if axis is None:
                t = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
            else:
                t = vector3("axis", axis, unit=True)
            u = t - np.dot(t, n) * n
            if np.linalg.norm(u) < 1e-9:
                raise ValueError(f"axis = {axis!r}: must not be parallel to the normal")
            u /= np.linalg.norm(u)
            w.kind = _core.WallKind.Rectangle
            w.u, w.v = u, np.cross(n, u)
            w.half_u, w.half_v = 0.5 * a, 0.5 * b
        if hole_radius is not None and hole_size is not None:
            raise ValueError("add_wall: give hole_radius (a circle) or hole_size (a rectangle), not both")
        if screen is not None:
            w.screen = positive("screen", screen)
        hole = None
        if hole_radius is not None or hole_size is not None:
            t = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
            if axis is not None:
                t = vector3("axis", axis, unit=True)
            u = t - np.dot(t, n) * n
            u /= np.linalg.norm(u)
            v = np.cross(n, u)
            c = vector3("hole_center", hole_center) if hole_center is not None else np.asarray(w.pos)
            off = c - np.asarray(w.pos)
            if abs(np.dot(off, n)) > 1e-9 * max(1.0, np.linalg.norm(off)):
                raise ValueError(f"hole_center = {c.tolist()}: must lie in the wall's plane")
            if hole_radius is not None:
                hole = (1, positive("hole_radius", hole_radius), 0.0)
            else:
                hole = (2, 0.5 * positive("hole_size[0]", hole_size[0]), 0.5 * positive("hole_size[1]", hole_size[1]))
        idx = self._engine.add_wall(w)
        if hole is not None:
            if size is not None:
                u, v = np.asarray(w.u), np.asarray(w.v)
            self._engine.set_wall_hole(idx, hole[0], float(np.dot(off, u)), float(np.dot(off, v)), hole[1], hole[2], u, v)
        wall = Wall(self, name, idx)
        self._walls[name] = wall
        return wall

    def add_cylinder_wall(self, name: str, center, radius: float, axis=(0.0, 0.0, 1.0), zmin=None,
                          zmax=None) -> Wall:
        """Add a cylinder wall that holds balls inside it.

        A ball of radius r whose centre lies at distance rho from the axis overlaps the wall
        by r - (R - rho) when that is positive (and rho < R + r), pushed towards the axis;
        balls outside the cylinder are not touched (it is one-sided, as a plane).

        Args:
            name (str): wall name.
            center: (3,) a point of the axis [m]; ``position`` of the wall.
            radius (float): R [m], > 0.
            axis: (3,) axis direction (normalised here) [-].
            zmin, zmax (float): extent along the axis, measured from ``center`` [m] (default:
                infinite).  Beyond an end only the rim circle touches.
        """
        self._check_new_wall_name(name)
        c = vector3("center", center)
        a = vector3("axis", axis, unit=True)
        R = positive("radius", radius)
        lo = -math.inf if zmin is None else float(finite_array("zmin", zmin))
        hi = math.inf if zmax is None else float(finite_array("zmax", zmax))
        if not hi > lo:
            raise ValueError(f"zmax = {zmax!r}: must exceed zmin = {zmin!r}")
        t = np.array([1.0, 0.0, 0.0]) if abs(a[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        u = t - np.dot(t, a) * a
        u /= np.linalg.norm(u)
        w = _core.WallData()
        w.kind = _core.WallKind.Cylinder
        w.pos, w.normal, w.u, w.v = c, a, u, np.cross(a, u)
        w.radius, w.axial_min, w.axial_max = R, lo, hi
        wall = Wall(self, name, self._engine.add_wall(w))
        self._walls[name] = wall
        return wall

    def add_outlet(self, lo, hi) -> int:
        """An outlet region, the box [lo, hi] [m]: a ball whose centre enters it is removed
        (checked every ``outlet_interval`` cycles) and recorded in ``removed()``."""
        lo, hi = vector3("lo", lo), vector3("hi", hi)
        if np.any(hi <= lo):
            raise ValueError(f"add_outlet: hi {hi.tolist()} must exceed lo {lo.tolist()} on every axis")
        if not hasattr(self, "_initial_mass"):
            self._initial_mass = self.mass_by_group()
        return int(self._engine.add_outlet(lo, hi))

    @property
    def outlet_interval(self) -> int:
        """Cycles between outlet checks (default 10)."""
        return int(self._engine.outlet_interval)

    @outlet_interval.setter
    def outlet_interval(self, n):
        whole_number("outlet_interval", n, 1)
        self._engine.outlet_interval = int(n)

    def removed(self) -> dict[str, np.ndarray]:
        """Balls removed through outlets: time [s], id, group (index), mass [kg], outlet."""
        return self._engine.removed()

    def mass_by_group(self) -> dict[str, float]:
        """Mass of the balls in the model now, per group name [kg].  Summed exactly rounded
        (math.fsum), so the figure does not depend on the balls' order: without a removal it
        stays the same number, bit for bit, through every spatial sort."""
        g = self._engine.group
        m = self._engine.mass
        return {name: math.fsum(m[g == idx]) for name, idx in self._groups.items() if idx > 0}

    def mass_lost_by_group(self) -> dict[str, float]:
        """Mass removed through outlets so far, per group name [kg] (exactly rounded sums)."""
        r = self.removed()
        return {name: math.fsum(r["mass"][r["group"] == idx]) for name, idx in self._groups.items() if idx > 0}

    def add_box_walls(self, lo, hi, prefix: str = "") -> dict[str, Wall]:
        """Six inward-facing planes on the faces of the box [lo, hi]: xmin, xmax, ymin,
        ymax, zmin, zmax.  (A servo on one of them needs the face area:
        ``walls["zmax"].servo(1e6, area=dx * dy)``.)"""
        lo, hi = vector3("lo", lo), vector3("hi", hi)
        if np.any(hi <= lo):
            raise ValueError(f"add_box_walls: hi {hi.tolist()} must exceed lo {lo.tolist()} on every axis")
        out = {}
        for ax, a in enumerate("xyz"):
            e = np.zeros(3)
            e[ax] = 1.0
            p_lo, p_hi = lo.copy(), lo.copy()
            p_hi[ax] = hi[ax]
            out[a + "min"] = self.add_wall(prefix + a + "min", p_lo, e)
            out[a + "max"] = self.add_wall(prefix + a + "max", p_hi, -e)
        return out

    # ------------------------------------------------------------------ contacts
    def set_contact(self, model: ContactModel, between: tuple[str, str] | None = None) -> None:
        """Use ``model`` for every pair of groups (``between=None``, also for groups added
        later) or for one pair of group names (``"wall"`` for the walls)."""
        if not isinstance(model, ContactModel):
            raise TypeError(f"set_contact: model must be a ContactModel (e.g. LinearContact(...)), "
                            f"got {type(model).__name__}")
        if between is None:
            self._default_model = model
            self._pair_models.clear()
        else:
            if len(between) != 2:
                raise ValueError(f"between = {between!r}: expected two group names")
            ga, gb = (self._ensure_group(g) if g != WALL_GROUP else 0 for g in between)
            self._pair_models[(min(ga, gb), max(ga, gb))] = model
        self._sync_contacts()

    def set_material(self, group: str, material: Material) -> None:
        """Give a group (``"wall"``: the walls) a :class:`~seepdem.contact.Material`.  Every pair
        of groups that both have one gets the model mixed from the two (``seepdem.mix``:
        springs in series, E*/G* of Hertz-Mindlin, the smaller friction); a model set with
        ``set_contact(..., between=...)`` takes precedence, and pairs with a material on one
        side only keep the default model.  A pair without a mixing rule is refused here."""
        if not isinstance(material, Material):
            raise TypeError(f"set_material: material must be a seepdem.Material, got {type(material).__name__}")
        g = self._ensure_group(group) if group != WALL_GROUP else 0
        for other, mo in self._materials.items():
            if other != g and (min(g, other), max(g, other)) not in self._pair_models:
                mix(material, mo, (self.group_names[g], self.group_names[other]))   # refuse now, naming both
        self._materials[g] = material
        self._sync_contacts()

    def pair_model(self, a: str, b: str) -> ContactModel | None:
        """The contact model in force between groups ``a`` and ``b`` (``"wall"``: the walls)."""
        ga, gb = (self.group_index(x) if x != WALL_GROUP else 0 for x in (a, b))
        return self._resolve_pair(ga, gb)

    def _resolve_pair(self, a: int, b: int) -> ContactModel | None:
        a, b = min(a, b), max(a, b)
        if (a, b) in self._pair_models:
            return self._pair_models[(a, b)]
        if a in self._materials and b in self._materials:
            return mix(self._materials[a], self._materials[b], (self.group_names[a], self.group_names[b]))
        return self._default_model

    def _sync_contacts(self) -> None:
        e = self._engine
        e.clear_contacts()
        ng = len(self._groups)
        for a in range(ng):
            for b in range(a, ng):
                m = self._resolve_pair(a, b)
                if m is not None:
                    e.set_contact(a, b, m._params())
        self._dt_checked = False

    def contacts(self) -> dict[str, np.ndarray]:
        """Active contacts (touching or bonded): id1, id2 (a wall is -1 - its index), i1, i2
        (indices now), fn and fs (normal and shear contact force on ball 1, (M, 3)) [N],
        normal (unit, 2 -> 1), point [m], overlap [m] (negative: a bonded gap), kn, ks [N/m],
        bonded (1 if a bond holds the pair)."""
        return self._engine.contacts()

    def bond(self, ids=None, group: str | None = None, gap: float = 0.0) -> int:
        """Bond every ball-ball pair of the selected balls (``ids``, a ``group``, or all) whose
        surface gap is at most ``gap`` [m] and whose contact model has a bond slot
        (ContactBond, ParallelBond).  This is how a rock block is made from a cluster of
        spheres.  Returns the number of new bonds."""
        n = len(self.balls)
        if ids is None and group is None:
            mask = np.ones(n, dtype=np.uint8)
        else:
            mask = np.zeros(n, dtype=np.uint8)
            if ids is not None:
                mask[self.index_of(ids)] = 1
            if group is not None:
                mask[self._engine.group == self.group_index(group)] = 1
        gap = positive("gap", gap, allow_zero=True)
        ng = len(self._groups)
        if not any(m is not None and m.has_bond for m in (self._resolve_pair(a, b) for a in range(ng)
                                                           for b in range(a, ng))):
            raise ValueError("bond: no contact model with a bond slot is set (use ContactBond or ParallelBond)")
        return int(self._engine.bond_pairs(mask, gap))

    @property
    def bonds_intact(self) -> int:
        """Number of intact ball-ball bonds."""
        return int(self._engine.bonds_intact)

    def parallel_bonds(self) -> dict[str, np.ndarray]:
        """Intact parallel bonds, ordered by (id1, id2) with id1 < id2: fn (normal force,
        tension positive) [N], fs (shear force on ball id1, (K, 3)) [N], mt (twisting moment)
        [N m], mb (bending moment on ball id1, (K, 3)) [N m].  A bond holds until it breaks,
        however far its balls move."""
        return self._engine.parallel_bonds()

    def bond_breaks(self) -> dict[str, np.ndarray]:
        """Every bond break so far: time [s], id1, id2, mode (1 tension, 2 shear, 3 a contact
        bond whose pair drifted beyond the neighbour cutoff), point [m]."""
        return self._engine.breaks()

    def critical_timestep(self) -> float:
        """PFC's estimate: min over balls of sqrt(m / sum k) and sqrt(I / sum k_rot), with the
        dashpot correction k / (sqrt(1 + beta^2) - beta)^2 [s].  A ball without contacts is
        rated with one contact of its own kind."""
        return float(self._engine.critical_timestep())

    def invalidate(self) -> None:
        """Tell the engine its state was edited in place (rebuild contacts before the next use)."""
        self._engine.invalidate()

    # ------------------------------------------------------------------ running
    def cycle(self, n: int) -> None:
        """Run n cycles of dt."""
        whole_number("cycle: n", n, 0)
        if self._engine.dt <= 0:
            raise ValueError("dt is not set: give model.dt a positive time step [s] "
                             "(model.critical_timestep() estimates the largest stable one)")
        if not self._dt_checked and len(self.balls) and not self.allow_large_timestep:
            crit = self.critical_timestep()
            if self._engine.dt > crit:
                raise ValueError(f"dt = {self._engine.dt:.4g} s exceeds the critical time step "
                                 f"{crit:.4g} s; lower dt or set model.allow_large_timestep = True")
            self._dt_checked = True
        try:
            self._engine.cycle(int(n))
        except RuntimeError as exc:
            raise RuntimeError(f"cycle stopped at step {self.step}: {exc}") from exc

    # ------------------------------------------------------------------ diagnostics
    def kinetic_energy(self) -> float:
        """Translational + rotational kinetic energy [J] (from the stored velocities)."""
        e = self._engine
        m, r = e.mass, e.radius
        return float(0.5 * np.sum(m[:, None] * e.vel**2) + 0.5 * np.sum((0.4 * m * r**2)[:, None] * e.omega**2))

    def strain_energy(self) -> float:
        """Elastic energy stored in the contact springs [J]: 1/2 kn overlap^2 + 1/2 |Fs|^2/ks."""
        c = self.contacts()
        en = 0.5 * np.sum(c["kn"] * c["overlap"] ** 2)
        ks = np.where(c["ks"] > 0, c["ks"], np.inf)
        es = 0.5 * np.sum(np.sum(c["fs"] ** 2, axis=1) / ks)
        return float(en + es)

    # ------------------------------------------------------------------ checkpoints
    def __getstate__(self) -> dict:
        """Pickle support: everything, the engine as its full state (``Engine.save_state``).
        A model restored from it and cycled gives the same numbers, bit for bit, as this
        one (with the same thread count)."""
        state = {k: v for k, v in self.__dict__.items() if k != "_engine"}
        state["_threads"] = self.threads
        state["_engine_state"] = self._engine.save_state()
        return state

    def __setstate__(self, state: dict) -> None:
        state = dict(state)
        blob = state.pop("_engine_state")
        threads = state.pop("_threads")
        self.__dict__.update(state)
        self._engine = _core.Engine()
        self._engine.nthreads = threads
        self._engine.load_state(blob)

    def save(self, path) -> None:
        """Write the model to ``path`` (a pickle; atomically: a temporary file renamed into
        place, so a crash never leaves a truncated checkpoint)."""
        from .io.atomic import write_pickle
        write_pickle(path, self)

    @staticmethod
    def load(path) -> "Model":
        """A model written by :meth:`save`."""
        from .io.atomic import read_pickle
        m = read_pickle(path)
        if not isinstance(m, Model):
            raise ValueError(f"{path}: holds a {type(m).__name__}, not a seepdem Model")
        return m

    def memory_bytes(self) -> int:
        """Bytes held by the engine (state, neighbour list, history, buffers)."""
        return int(self._engine.bytes)

    def stats(self) -> dict:
        e = self._engine
        return {"balls": len(self.balls), "pairs": int(e.num_pairs), "builds": int(e.builds),
                "wall_candidates": int(e.num_wall_candidates), **e.timers}
