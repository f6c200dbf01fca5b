"""VTK output (seepdem.io.vtk): every file read back with the vtk package and compared with the
model's own arrays; planes clipped to a box against exact polygon areas; the .pvd series and
its atomic rewrite."""
import xml.etree.ElementTree as ET

import numpy as np
import pytest

import seepdem
from seepdem import measure
from seepdem.fluid import make_grid as fluid_grid
from seepdem import LinearContact
from seepdem.io import atomic as A
from seepdem.io import vtk as V

vtk_io = pytest.importorskip("vtkmodules.vtkIOXML")
from vtkmodules.util.numpy_support import vtk_to_numpy  # noqa: E402


def read(path):
    reader = vtk_io.vtkXMLImageDataReader() if str(path).endswith(".vti") else vtk_io.vtkXMLPolyDataReader()
    reader.SetFileName(str(path))
    reader.Update()
    out = reader.GetOutput()
    assert out is not None and reader.GetErrorCode() == 0
    return out


def arrays(data):
    return {data.GetArrayName(i): vtk_to_numpy(data.GetArray(i)) for i in range(data.GetNumberOfArrays())}


def small_model(n=40, seed=3):
    rng = np.random.default_rng(seed)
    m = seepdem.Model(threads=1)
    pos = np.stack([rng.uniform(0.01, 0.09, n), rng.uniform(0.01, 0.09, n), np.linspace(0.01, 0.19, n)],
                   axis=1)
    half = n // 2
    m.add_balls(pos[:half], rng.uniform(0.002, 0.004, half), group="small")
    m.add_balls(pos[half:], 0.0045, group="big", velocity=rng.normal(0, 0.1, (n - half, 3)))
    m.add_box_walls([0, 0, 0], [0.1, 0.1, 0.2])
    m.add_wall("shelf", [0.05, 0.05, 0.1], [0, 0, 1], size=(0.04, 0.02), axis=[1, 0, 0])
    m.set_contact(LinearContact(kn=1e4, friction=0.5))
    m.gravity = [0, 0, -9.81]
    m.dt = 0.2 * m.critical_timestep()
    return m


def polygon_area(p):
    c = p.mean(axis=0)
    return 0.5 * np.linalg.norm(sum(np.cross(p[i] - c, p[(i + 1) % len(p)] - c) for i in range(len(p))))


def test_balls_read_back_exactly(tmp_path):
    m = small_model()
    ref = measure.Displacements(m)
    x0 = dict(zip(m.balls.id.tolist(), m.balls.position.copy()))
    m.cycle(200)                                          # moves and (Morton-)reorders the balls
    m.delete_balls(m.balls.id[:3])
    new = m.add_balls([[0.05, 0.05, 0.195]], 0.003, group="small")
    files = V.write_vtk(m, tmp_path / "state")
    assert set(files) == {"balls", "walls"}
    out = read(files["balls"])
    b = m.balls
    assert out.GetNumberOfPoints() == len(b) and out.GetNumberOfVerts() == len(b)
    np.testing.assert_array_equal(vtk_to_numpy(out.GetPoints().GetData()), b.position)
    a = arrays(out.GetPointData())
    assert a["id"].dtype == np.int64 and a["group"].dtype == np.int32
    np.testing.assert_array_equal(a["id"], b.id)
    np.testing.assert_array_equal(a["group"], b.group)
    for name in ("radius", "velocity", "angular_velocity", "force"):
        np.testing.assert_array_equal(a[name], getattr(b, name))
    assert np.abs(a["velocity"]).max() > 0
    assert "displacement" not in a                        # no reference given
    out = read(V.write_balls_vtp(tmp_path / "d.vtp", m, reference=ref))
    a = arrays(out.GetPointData())
    for i, bid in enumerate(b.id.tolist()):
        if bid == new[0]:
            assert np.all(np.isnan(a["displacement"][i]))  # added after the reference
        else:
            np.testing.assert_array_equal(a["displacement"][i], b.position[i] - x0[bid])
    fd = arrays(out.GetFieldData())
    assert fd["time"][0] == m.time and fd["step"][0] == m.step


def test_walls_polygons_and_forces(tmp_path):
    m = small_model()
    m.walls["zmax"].servo(1e3, area=0.01)
    m.cycle(300)
    m.add_balls([[0.05, 0.05, 0.0039], [0.05, 0.05, 0.1038]], 0.004, group="big")  # on the floor, the shelf
    out = read(V.write_walls_vtp(tmp_path / "w.vtp", m, box=([0, 0, 0], [0.1, 0.1, 0.2])))
    walls = list(m.walls.values())
    assert out.GetNumberOfCells() == len(walls) == 7
    pts = vtk_to_numpy(out.GetPoints().GetData())
    polys = vtk_to_numpy(out.GetPolys().GetConnectivityArray())
    offs = vtk_to_numpy(out.GetPolys().GetOffsetsArray())
    areas = [polygon_area(pts[polys[offs[i]:offs[i + 1]]]) for i in range(len(walls))]
    face = {"x": 0.1 * 0.2, "y": 0.1 * 0.2, "z": 0.1 * 0.1}
    for w, area in zip(walls[:6], areas[:6]):
        assert area == pytest.approx(face[w.name[0]], rel=1e-12)
    assert areas[6] == pytest.approx(0.04 * 0.02, rel=1e-12)         # the rectangle, as given
    corners = pts[polys[offs[6]:offs[7]]]
    np.testing.assert_allclose(np.sort(corners[:, 0]), [0.03, 0.03, 0.07, 0.07], atol=1e-15)
    a = arrays(out.GetCellData())
    np.testing.assert_array_equal(a["wall_index"], [w.index for w in walls])
    np.testing.assert_array_equal(a["force"], [w.force for w in walls])
    np.testing.assert_array_equal(a["normal"], [w.normal for w in walls])
    np.testing.assert_array_equal(a["servo"], [int(w.name == "zmax") for w in walls])
    i = [w.name for w in walls].index("zmax")
    assert a["stress"][i] == m.walls["zmax"].stress and np.isnan(a["stress"][0])
    assert a["stress"][6] == m.walls["shelf"].stress
    np.testing.assert_array_equal(a["normal_force"], [w.normal_force for w in walls])
    assert a["normal_force"][[w.name for w in walls].index("zmin")] > 0 and a["normal_force"][6] > 0


def test_clip_plane_to_box_exact():
    lo, hi = np.zeros(3), np.ones(3)
    hexagon = V.clip_plane_to_box([0.5, 0.5, 0.5], [1, 1, 1], lo, hi)
    assert len(hexagon) == 6
    assert polygon_area(hexagon) == pytest.approx(3 * np.sqrt(3) / 4, rel=1e-12)
    tri = V.clip_plane_to_box([1, 0, 0], [1, 1, 1], lo, hi)          # cuts one corner off
    assert len(tri) == 3 and polygon_area(tri) == pytest.approx(np.sqrt(3) / 2, rel=1e-12)
    square = V.clip_plane_to_box([0.3, 0.3, 0.25], [0, 0, -1], lo, hi)
    assert len(square) == 4 and polygon_area(square) == pytest.approx(1.0) and np.all(square[:, 2] == 0.25)
    assert len(V.clip_plane_to_box([0, 0, 2], [0, 0, 1], lo, hi)) == 0


def test_fluid_grid_cell_order(tmp_path):
    grid = fluid_grid([0.0, -1.0, 2.0], [0.4, 0.5, 3.0], shape=(2, 3, 4))
    c = grid.centers()
    out = read(V.write_fluid_vti(tmp_path / "f.vti", grid, {"x": c[..., 0], "centre": c, "one": 1.0}))
    assert out.GetDimensions() == (3, 4, 5)
    np.testing.assert_allclose(out.GetOrigin(), grid.lo)
    np.testing.assert_allclose(out.GetSpacing(), grid.spacing)
    a = arrays(out.GetCellData())
    assert a["centre"].shape == (24, 3) and np.all(a["one"] == 1.0)
    for cid in range(out.GetNumberOfCells()):          # each cell's own centre comes back in it
        b = out.GetCell(cid).GetBounds()
        mid = [0.5 * (b[0] + b[1]), 0.5 * (b[2] + b[3]), 0.5 * (b[4] + b[5])]
        np.testing.assert_allclose(a["centre"][cid], mid, atol=1e-12)
        assert a["x"][cid] == a["centre"][cid][0]


@pytest.mark.filterwarnings("ignore::seepdem.fluid.FlowRegimeWarning")
@pytest.mark.filterwarnings("ignore::seepdem.fluid.FluidAccuracyWarning")
def test_coupled_frame_holds_the_flow(tmp_path):
    from seepdem.coupling import Coupling, fluid_forces
    from seepdem.fluid import Pressure, Velocity, make_grid
    m = small_model()
    grid = make_grid([0, 0, 0], [0.1, 0.1, 0.2], shape=(1, 2, 4))
    c = Coupling(m, grid, {"zmin": Velocity(0.01), "zmax": Pressure(0.0)}, solve_every=10).run(20)
    files = V.write_vtk(m, tmp_path / "s", coupling=c)
    out = read(files["fluid"])
    a = arrays(out.GetCellData())
    for name, ref in (("porosity", c.porosity.porosity), ("pressure", c.flow.pressure),
                      ("reynolds", c.flow.reynolds), ("permeability", c.medium.permeability)):
        np.testing.assert_array_equal(a[name], ref.transpose(2, 1, 0).ravel())
    for name, ref in (("flux", c.flow.flux), ("velocity", c.flow.velocity), ("grad_p", c.flow.grad_p)):
        np.testing.assert_array_equal(a[name], ref.transpose(2, 1, 0, 3).reshape(-1, 3))
    assert a["flux"][:, 2].min() > 0                                # upward flow everywhere
    np.testing.assert_array_equal(arrays(read(files["balls"]).GetPointData())["fluid_force"], fluid_forces(m))


def test_series_pvd_lists_complete_frames(tmp_path, monkeypatch):
    m = small_model()
    s = V.VTKSeries(tmp_path / "vtk", m)
    for _ in range(3):
        s.write()
        m.cycle(50)
    times = []
    for kind in ("balls", "walls"):
        root = ET.parse(s.pvd(kind)).getroot()
        ds = root.findall("./Collection/DataSet")
        assert root.get("type") == "Collection" and len(ds) == 3
        assert [d.get("file") for d in ds] == [f"{kind}_{k:06d}.vtp" for k in range(3)]
        assert all((tmp_path / "vtk" / d.get("file")).is_file() for d in ds)
        times.append([float(d.get("timestep")) for d in ds])
    assert times[0] == times[1] and times[0][0] == 0.0 and times[0][2] == pytest.approx(100 * m.dt)
    last = read(tmp_path / "vtk" / "balls_000002.vtp")
    disp = arrays(last.GetPointData())["displacement"]
    assert np.isfinite(disp).all() and np.abs(disp).max() > 0      # measured from the series start
    before = s.pvd("balls").read_bytes()

    def crash(src, dst):
        raise OSError("disk full")
    monkeypatch.setattr(A.os, "replace", crash)
    with pytest.raises(OSError, match="disk full"):
        s.write()
    assert s.pvd("balls").read_bytes() == before                    # the old collection is intact
    assert not [f for f in (tmp_path / "vtk").iterdir() if f.name.endswith(".part")]


def test_cylinder_wall_is_a_closed_strip_of_its_radius(tmp_path):
    m = seepdem.Model(threads=1)
    m.add_balls([[0.0, 0.0, 0.01]], 0.002)
    m.add_wall("floor", [0, 0, 0], [0, 0, 1])
    m.add_cylinder_wall("side", [0.0, 0.0, 0.0], 0.03, zmin=0.0, zmax=0.05)
    m.add_wall("lid", [0, 0, 0.05], [0, 0, -1])
    path = V.write_walls_vtp(tmp_path / "w.vtp", m, box=([-0.04, -0.04, 0.0], [0.04, 0.04, 0.05]))
    data = read(path)
    assert data.GetNumberOfPolys() == 2 and data.GetNumberOfStrips() == 1
    cd = arrays(data.GetCellData())
    assert cd["wall_index"].tolist() == [m.walls["floor"].index, m.walls["lid"].index, m.walls["side"].index]
    strip = data.GetCell(2)
    pts = np.array([strip.GetPoints().GetPoint(k) for k in range(strip.GetNumberOfPoints())])
    assert np.allclose(np.hypot(pts[:, 0], pts[:, 1]), 0.03)
    assert np.allclose(sorted(set(np.round(pts[:, 2], 12))), [0.0, 0.05])
    assert np.allclose(pts[:2], pts[-2:])                      # closed around
