"""VTK output for ParaView, written by seepdem itself (XML VTK files, no vtk package needed).

Files (all XML VTK 1.0, little-endian, raw binary appended data with UInt64 block headers):

- balls ``.vtp`` (PolyData, one vertex per ball): points are the centres; point arrays
  ``radius`` [m], ``velocity`` [m/s], ``angular_velocity`` [rad/s], ``force`` [N] (the
  unbalanced force: contacts, gravity, body and applied forces), ``fluid_force`` [N] (when a
  coupling is given), ``displacement`` [m] since a reference (NaN for balls without one),
  ``group`` (int32 index into ``group_names``), ``id`` (int64);
- walls ``.vtp`` (PolyData, one cell per wall): a rectangle is its four corners, an infinite
  plane is clipped to a box (a convex polygon of 3 to 6 corners; openings are not drawn), a
  cylinder is a closed triangle strip (after the polygons, as VTK orders cells); cell
  arrays ``wall_index``, ``normal``, ``velocity`` [m/s], ``force`` [N], ``normal_force`` [N]
  (compression +), ``stress`` [Pa] (NaN for a plane without an area), ``servo`` (0/1);
- fluid grid ``.vti`` (ImageData): cell arrays of whatever the coupling holds: ``porosity``,
  ``solid_volume`` [m³], ``sauter_diameter`` [m], ``permeability`` [m²], ``beta`` [1/m],
  ``pressure`` (total) and ``dynamic_pressure`` [Pa], ``grad_p`` [Pa/m], ``flux`` (superficial
  velocity q) and ``velocity`` (interstitial q/φ) [m/s], ``reynolds`` [-];
- ``.pvd`` collections (one per kind) listing the frames with their times.

Every file is written to a temporary name in the same folder and renamed into place, so a crash
never leaves a truncated file under the final name (a ``.pvd`` lists only complete frames).

    write_vtk(model, "out/state")                 # out/state_balls.vtp, out/state_walls.vtp
    series = VTKSeries("out/vtk", coupling=c)     # frames balls_000000.vtp ... + balls.pvd ...
    series.write(model)
"""
from __future__ import annotations

from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np

from .atomic import atomic_write

__all__ = ["VTKSeries", "clip_plane_to_box", "scene_box", "write_balls_vtp", "write_fluid_vti", "write_pvd",
           "write_vtk", "write_walls_vtp"]

_VTK_TYPES = {np.dtype("<f8"): "Float64", np.dtype("<f4"): "Float32", np.dtype("<i8"): "Int64",
              np.dtype("<i4"): "Int32", np.dtype("<u1"): "UInt8"}


# ---------------------------------------------------------------------------- XML writer
class _Appended:
    """Collects arrays for the appended-data block and writes their DataArray elements."""

    def __init__(self):
        self.blocks: list[bytes] = []
        self.offset = 0

    def array(self, name: str | None, a, components: int | None = None) -> str:
        a = np.asarray(a)
        if a.dtype.kind == "f":
            a = a.astype("<f8")
        elif a.dtype.kind == "b":
            a = a.astype("<u1")
        elif a.dtype.kind in "iu":
            a = a.astype("<i8" if a.dtype.itemsize > 4 else "<i4")
        else:
            raise TypeError(f"array {name!r}: unsupported dtype {a.dtype}")
        if components is None:
            components = 1 if a.ndim == 1 else int(a.shape[-1])
        data = np.ascontiguousarray(a).tobytes()
        block = np.uint64(len(data)).astype("<u8").tobytes() + data
        attr = f' Name={quoteattr(name)}' if name else ""
        xml = (f'<DataArray type="{_VTK_TYPES[a.dtype]}"{attr} NumberOfComponents="{components}" '
               f'format="appended" offset="{self.offset}"/>')
        self.blocks.append(block)
        self.offset += len(block)
        return xml

    def field_data(self, values: dict) -> str:
        """FieldData of scalars (ascii: tiny)."""
        if not values:
            return ""
        items = []
        for k, v in values.items():
            items.append(f'<DataArray type="Float64" Name={quoteattr(k)} NumberOfTuples="1" format="ascii">'
                         f'{float(v)!r}</DataArray>')
        return "<FieldData>" + "".join(items) + "</FieldData>"


def _document(kind: str, body: str, app: _Appended) -> bytes:
    head = (f'<?xml version="1.0"?>\n<VTKFile type="{kind}" version="1.0" byte_order="LittleEndian" '
            f'header_type="UInt64">\n{body}\n<AppendedData encoding="raw">\n_').encode()
    return head + b"".join(app.blocks) + b"\n</AppendedData>\n</VTKFile>\n"


def _atomic_write_bytes(path: Path, data: bytes) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    return atomic_write(path, lambda fh: fh.write(data))


def _polydata(app: _Appended, points, point_data: dict, cell_data: dict, verts=None, polys=None,
              field: dict | None = None, strips=None) -> str:
    """One PolyData piece; verts/polys/strips are (connectivity, offsets).  VTK numbers the
    cells verts first, then polys, then strips: cell data follows that order."""
    n_verts = 0 if verts is None else len(verts[1])
    n_polys = 0 if polys is None else len(polys[1])
    n_strips = 0 if strips is None else len(strips[1])
    parts = [f'<PolyData>{app.field_data(field or {})}<Piece NumberOfPoints="{len(points)}" '
             f'NumberOfVerts="{n_verts}" NumberOfLines="0" NumberOfStrips="{n_strips}" '
             f'NumberOfPolys="{n_polys}">']
    parts.append("<PointData>" + "".join(app.array(k, v) for k, v in point_data.items()) + "</PointData>")
    parts.append("<CellData>" + "".join(app.array(k, v) for k, v in cell_data.items()) + "</CellData>")
    parts.append("<Points>" + app.array(None, np.asarray(points, float).reshape(-1, 3), 3) + "</Points>")
    for tag, cells in (("Verts", verts), ("Polys", polys), ("Strips", strips)):
        if cells is not None:
            parts.append(f"<{tag}>" + app.array("connectivity", np.asarray(cells[0], np.int64)) +
                         app.array("offsets", np.asarray(cells[1], np.int64)) + f"</{tag}>")
    parts.append("</Piece></PolyData>")
    return "".join(parts)


# ---------------------------------------------------------------------------- balls
def _displacement(model, reference) -> np.ndarray | None:
    """(N, 3) displacement since ``reference`` (a measure.Displacements), NaN where unknown."""
    if reference is None:
        return None
    ids, u = reference.vectors()
    out = np.full((len(model.balls), 3), np.nan)
    out[np.isin(np.asarray(model.balls.id), ids)] = u       # vectors() keeps the current order
    return out


def write_balls_vtp(path, model, *, reference=None, coupling=None, field: dict | None = None) -> Path:
    """Write the balls of ``model`` as a ``.vtp`` point set (see the module notes).

    Args:
        path: the file.
        model: the ``Model``.
        reference: a ``measure.Displacements`` whose reference gives the ``displacement`` array
            (None: no such array).
        coupling: a ``coupling.Coupling`` whose fields are in the engine (adds ``fluid_force``).
        field: extra scalars stored as FieldData (``time``, ``step`` are always there).
    """
    b = model.balls
    force = np.array(b.force)             # first: evaluating the forces may re-sort the balls
    n = len(b)
    pd = {"radius": np.asarray(b.radius), "velocity": np.asarray(b.velocity),
          "angular_velocity": np.asarray(b.angular_velocity), "force": force}
    if coupling is not None:
        from ..coupling import fluid_forces
        pd["fluid_force"] = np.asarray(fluid_forces(model))
    disp = _displacement(model, reference)
    if disp is not None:
        pd["displacement"] = disp
    pd["group"] = np.asarray(b.group, np.int32)
    pd["id"] = np.asarray(b.id, np.int64)
    app = _Appended()
    body = _polydata(app, np.asarray(b.position), pd, {}, verts=(np.arange(n), np.arange(1, n + 1)),
                     field={"time": model.time, "step": model.step, **(field or {})})
    return _atomic_write_bytes(Path(path), _document("PolyData", body, app))


# ---------------------------------------------------------------------------- walls
def clip_plane_to_box(point, normal, lo, hi) -> np.ndarray:
    """Corners (k, 3) of the convex polygon where the plane through ``point`` with ``normal``
    cuts the box [lo, hi], ordered around it (k = 0 when they do not meet)."""
    p, n = np.asarray(point, float), np.asarray(normal, float)
    n = n / np.linalg.norm(n)
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    corners = np.array([[(lo, hi)[(c >> a) & 1][a] for a in range(3)] for c in range(8)])
    d = (corners - p) @ n
    tol = 1e-12 * max(1.0, float(np.max(np.abs(hi - lo))))
    pts = [corners[i] for i in range(8) if abs(d[i]) <= tol]
    for i in range(8):
        for a in range(3):
            j = i | (1 << a)
            if j != i and d[i] * d[j] < 0 and abs(d[i]) > tol and abs(d[j]) > tol:
                t = d[i] / (d[i] - d[j])
                pts.append(corners[i] + t * (corners[j] - corners[i]))
    if len(pts) < 3:
        return np.zeros((0, 3))
    pts = np.unique(np.round(np.asarray(pts), 12), axis=0)
    c = pts.mean(axis=0)
    u = np.cross(n, [1.0, 0.0, 0.0] if abs(n[0]) < 0.9 else [0.0, 1.0, 0.0])
    u /= np.linalg.norm(u)
    v = np.cross(n, u)
    ang = np.arctan2((pts - c) @ v, (pts - c) @ u)
    return pts[np.argsort(ang)]


def scene_box(model, coupling=None, pad: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """A box around everything drawn: the balls (with their radii), the wall reference points,
    the rectangle corners and the fluid grid; ``pad`` [m] added on every side."""
    lo, hi = np.full(3, np.inf), np.full(3, -np.inf)

    def grow(pts):
        nonlocal lo, hi
        pts = np.asarray(pts, float).reshape(-1, 3)
        if len(pts):
            lo, hi = np.minimum(lo, pts.min(axis=0)), np.maximum(hi, pts.max(axis=0))

    b = model.balls
    if len(b):
        x, r = np.asarray(b.position), np.asarray(b.radius)[:, None]
        grow(x - r)
        grow(x + r)
    for w in model.walls.values():
        grow(_wall_corners(w) if w.kind == "rectangle" else w.position)
    if coupling is not None:
        grow([coupling.grid.lo, coupling.grid.hi])
    if not np.all(np.isfinite(lo)):
        lo, hi = np.zeros(3), np.ones(3)
    flat = hi - lo <= 0
    size = float(np.max(hi - lo)) if np.any(~flat) else 1.0
    lo, hi = lo - flat * 0.5 * size, hi + flat * 0.5 * size      # planes only: give the flat axes some size
    return lo - pad, hi + pad


def _wall_corners(wall) -> np.ndarray:
    d = wall._data()
    c, u, v = np.asarray(d.pos), np.asarray(d.u) * d.half_u, np.asarray(d.v) * d.half_v
    return np.array([c - u - v, c + u - v, c + u + v, c - u + v])


def _wall_polygon(wall, lo, hi) -> np.ndarray:
    if wall.kind == "rectangle":
        return _wall_corners(wall)
    poly = clip_plane_to_box(wall.position, wall.normal, lo, hi)
    if len(poly):
        return poly
    # the plane misses the box: a square as wide as the box, centred at the box centre's projection
    n = wall.normal
    c = 0.5 * (lo + hi)
    c = c - np.dot(c - wall.position, n) * n
    u = np.cross(n, [1.0, 0.0, 0.0] if abs(n[0]) < 0.9 else [0.0, 1.0, 0.0])
    u /= np.linalg.norm(u)
    v = np.cross(n, u)
    h = 0.5 * float(np.max(hi - lo))
    return np.array([c - h * u - h * v, c + h * u - h * v, c + h * u + h * v, c - h * u + h * v])


def _cylinder_strip(wall, lo, hi, segments: int = 48) -> np.ndarray:
    """Points of a triangle strip around a cylinder wall: pairs (bottom, top) at ``segments``
    angles, closed; an open end is cut where the axis leaves the box ``lo``, ``hi``."""
    a = np.asarray(wall.normal, float)
    p = np.asarray(wall.position, float)
    zmin, zmax = wall.axial_range
    if not (np.isfinite(zmin) and np.isfinite(zmax)):
        # the extent of the box along the axis, measured from the axis point
        corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
        t = (corners - p) @ a
        zmin = zmin if np.isfinite(zmin) else float(t.min())
        zmax = zmax if np.isfinite(zmax) else float(t.max())
    u = np.cross(a, [1.0, 0.0, 0.0] if abs(a[0]) < 0.9 else [0.0, 1.0, 0.0])
    u /= np.linalg.norm(u)
    v = np.cross(a, u)
    out = []
    for ang in np.linspace(0.0, 2.0 * np.pi, segments + 1):
        rim = p + wall.radius * (np.cos(ang) * u + np.sin(ang) * v)
        out += [rim + zmin * a, rim + zmax * a]
    return np.array(out)


def write_walls_vtp(path, model, *, box=None, field: dict | None = None) -> Path:
    """Write the walls of ``model`` as ``.vtp`` cells, one per wall: planes and rectangles as
    polygons (infinite planes clipped to ``box`` = (lo, hi) [m], default ``scene_box(model)``)
    in ``model.walls`` order, then cylinders as closed triangle strips (VTK puts strips after
    polygons); the ``wall_index`` cell array says which wall a cell is."""
    lo, hi = (np.asarray(box[0], float), np.asarray(box[1], float)) if box is not None else scene_box(model)
    pts, conn, offs, sconn, soffs = [], [], [], [], []
    allw = list(model.walls.values())
    walls = [w for w in allw if w.kind != "cylinder"] + [w for w in allw if w.kind == "cylinder"]
    for w in walls:
        cyl = w.kind == "cylinder"
        poly = _cylinder_strip(w, lo, hi) if cyl else _wall_polygon(w, lo, hi)
        (sconn if cyl else conn).extend(range(len(pts), len(pts) + len(poly)))
        pts.extend(poly)
        (soffs if cyl else offs).append(len(sconn if cyl else conn))
    k = len(walls)
    cd = {"wall_index": np.array([w.index for w in walls], np.int32),
          "normal": np.array([w.normal for w in walls], float).reshape(k, 3),
          "velocity": np.array([w.velocity for w in walls], float).reshape(k, 3),
          "force": np.array([w.force for w in walls], float).reshape(k, 3),
          "normal_force": np.array([w.normal_force for w in walls], float),
          "stress": np.array([w.stress if w.area is not None else np.nan for w in walls], float),
          "servo": np.array([w.servo_active for w in walls], np.int32)}
    app = _Appended()
    body = _polydata(app, np.asarray(pts, float).reshape(-1, 3), {}, cd, polys=(conn, offs) if offs else None,
                     field={"time": model.time, "step": model.step, **(field or {})},
                     strips=(sconn, soffs) if soffs else None)
    return _atomic_write_bytes(Path(path), _document("PolyData", body, app))


# ---------------------------------------------------------------------------- fluid grid
def _cell_order(a: np.ndarray, shape) -> np.ndarray:
    """C-order (nx, ny, nz[, 3]) cell array -> VTK order (x fastest)."""
    a = np.asarray(a, float)
    if a.size == int(np.prod(shape)):
        return np.broadcast_to(a.reshape(shape), shape).transpose(2, 1, 0).ravel()
    return a.reshape(*shape, 3).transpose(2, 1, 0, 3).reshape(-1, 3)


def fluid_arrays(porosity=None, medium=None, flow=None) -> dict[str, np.ndarray]:
    """Cell arrays (C order) of a porosity field, a medium and a flow field (any may be None)."""
    out = {}
    if porosity is not None:
        out.update(porosity=porosity.porosity, solid_volume=porosity.solid_volume,
                   sauter_diameter=porosity.sauter_diameter)
    if medium is not None:
        out.setdefault("porosity", medium.porosity)
        out.update(permeability=medium.permeability, beta=medium.beta)
    if flow is not None:
        out.update(pressure=flow.pressure, dynamic_pressure=flow.dynamic_pressure, grad_p=flow.grad_p,
                   flux=flow.flux, velocity=flow.velocity, reynolds=flow.reynolds)
    return out


def write_fluid_vti(path, grid, arrays: dict | None = None, *, coupling=None,
                    field: dict | None = None) -> Path:
    """Write the fluid grid as ``.vti`` image data with cell arrays.

    Args:
        path: the file.
        grid: the ``fluid.Grid``.
        arrays: name -> (nx, ny, nz) or (nx, ny, nz, 3) array in the grid's C order (or a scalar
            broadcast to every cell).
        coupling: take the arrays of a ``Coupling``'s latest porosity, medium and flow instead
            (``fluid_arrays``).
    """
    shape = tuple(int(s) for s in grid.shape)
    if coupling is not None:
        arrays = {**fluid_arrays(coupling.porosity, coupling.medium, coupling.flow), **(arrays or {})}
    app = _Appended()
    cells = []
    for k, v in (arrays or {}).items():
        v = np.broadcast_to(np.asarray(v, float), shape) if np.ndim(v) == 0 else v
        cells.append(app.array(k, _cell_order(v, shape)))
    cells = "".join(cells)
    ext = f"0 {shape[0]} 0 {shape[1]} 0 {shape[2]}"
    origin = " ".join(repr(float(x)) for x in grid.lo)
    spacing = " ".join(repr(float(x)) for x in grid.spacing)
    body = (f'<ImageData WholeExtent="{ext}" Origin="{origin}" Spacing="{spacing}">'
            f'{app.field_data(field or {})}<Piece Extent="{ext}">'
            f'<PointData></PointData><CellData>{cells}</CellData></Piece></ImageData>')
    return _atomic_write_bytes(Path(path), _document("ImageData", body, app))


# ---------------------------------------------------------------------------- model level
def write_vtk(model, path, *, reference=None, coupling=None, box=None) -> dict[str, Path]:
    """Write the state of ``model``: ``<path>_balls.vtp``, ``<path>_walls.vtp`` (when there are
    walls) and ``<path>_fluid.vti`` (with a ``coupling`` that holds a porosity or a flow).
    Returns kind -> file.

    Args:
        model: the ``Model``.
        path: the common prefix of the files (a ``.vtp`` suffix is dropped).
        reference: a ``measure.Displacements`` for the ``displacement`` array.
        coupling: a ``coupling.Coupling`` (fluid grid and fluid force).
        box: (lo, hi) [m] that infinite planes are clipped to (default: ``scene_box``).
    """
    path = Path(path)
    if path.suffix in (".vtp", ".vti", ".vtk"):
        path = path.with_suffix("")
    out = {"balls": write_balls_vtp(path.with_name(path.name + "_balls.vtp"), model, reference=reference,
                                    coupling=coupling)}
    if model.walls:
        out["walls"] = write_walls_vtp(path.with_name(path.name + "_walls.vtp"), model,
                                       box=box if box is not None else scene_box(model, coupling))
    if coupling is not None and (coupling.porosity is not None or coupling.flow is not None):
        out["fluid"] = write_fluid_vti(path.with_name(path.name + "_fluid.vti"), coupling.grid,
                                       coupling=coupling, field={"time": model.time, "step": model.step})
    return out


def write_pvd(path, entries) -> Path:
    """Write a ``.pvd`` collection of (time [s], file) entries (file names relative to the
    ``.pvd``'s folder), atomically."""
    rows = "".join(f'  <DataSet timestep="{float(t)!r}" group="" part="0" file={quoteattr(str(f))}/>\n'
                   for t, f in entries)
    text = ('<?xml version="1.0"?>\n<VTKFile type="Collection" version="1.0" byte_order="LittleEndian">\n'
            f"<Collection>\n{rows}</Collection>\n</VTKFile>\n")
    return _atomic_write_bytes(Path(path), text.encode())


class VTKSeries:
    """Frames of a run in ``directory``: ``balls_000000.vtp``, ``walls_...``, ``fluid_...vti``,
    and ``balls.pvd`` / ``walls.pvd`` / ``fluid.pvd`` rewritten (atomically) after every frame.

    Args:
        directory: the folder (created).
        model: the ``Model``; displacements are measured from its state now.
        coupling: a ``coupling.Coupling`` (fluid grid and fluid force), optional.
        box: (lo, hi) [m] that infinite planes are clipped to (default: ``scene_box`` at the
            first frame, kept for the whole series so the planes do not jump).
        prefix: put before every file name (``"run1_"``).
    """

    def __init__(self, directory, model, *, coupling=None, box=None, prefix: str = ""):
        from ..measure import Displacements
        self.directory = Path(directory)
        self.directory.mkdir(parents=True, exist_ok=True)
        self.model, self.coupling, self.prefix = model, coupling, str(prefix)
        self.box = None if box is None else (np.asarray(box[0], float), np.asarray(box[1], float))
        self.reference = Displacements(model)
        self.frames: dict[str, list[tuple[float, str]]] = {}
        self.count = 0

    def write(self) -> dict[str, Path]:
        """Write one frame of the current state; returns kind -> file."""
        m, c = self.model, self.coupling
        if self.box is None:
            self.box = scene_box(m, c)
        files = {"balls": write_balls_vtp(self._name("balls", ".vtp"), m, reference=self.reference,
                                          coupling=c)}
        if m.walls:
            files["walls"] = write_walls_vtp(self._name("walls", ".vtp"), m, box=self.box)
        if c is not None and (c.porosity is not None or c.flow is not None):
            files["fluid"] = write_fluid_vti(self._name("fluid", ".vti"), c.grid, coupling=c,
                                             field={"time": m.time, "step": m.step})
        for kind, f in files.items():
            self.frames.setdefault(kind, []).append((m.time, f.name))
            write_pvd(self.pvd(kind), self.frames[kind])
        self.count += 1
        return files

    def _name(self, kind: str, ext: str) -> Path:
        return self.directory / f"{self.prefix}{kind}_{self.count:06d}{ext}"

    def pvd(self, kind: str) -> Path:
        """The collection file of ``kind`` ("balls", "walls", "fluid")."""
        return self.directory / f"{self.prefix}{kind}.pvd"
