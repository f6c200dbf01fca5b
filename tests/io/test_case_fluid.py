"""The [fluid] section of case files: validation (one-line errors naming the key, warnings for
the centre method at small R), the Coupling it builds through the public constructor, and a
coupled run's fluid columns, VTK grid and pressure-profile plot."""
import json
import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from seepdem.cli import main
from seepdem.coupling import Coupling
from seepdem.fluid import FlowRate, Impermeable, Pressure, Velocity
from seepdem.io import case as C
from seepdem.io.plots import read_columns

CASES_DIR = Path(__file__).resolve().parents[2] / "cases"

pytestmark = [pytest.mark.filterwarnings("ignore::seepdem.fluid.FlowRegimeWarning"),
              pytest.mark.filterwarnings("ignore::seepdem.fluid.FluidAccuracyWarning")]

BASE = """
[case]
name = "seep"
seed = 4

[specimen]
lo = [0.0, 0.0, 0.0]
hi = [0.012, 0.012, 0.024]
porosity = 0.65
method = "insertion"

[groups.small]
radius = 0.001
fraction = 0.5

[groups.big]
radius = 0.0015
fraction = 0.5

[[contacts]]
normal = { model = "linear", kn = 1e4 }
tangential = { model = "linear", friction = 0.5 }

[recorder]
interval = 50

[run]
steps = 200

[output]
timeseries = "seep.csv"
vtk_interval = 100
plots = true

[fluid]
cells = [1, 1, 3]
solve_interval = 50
porosity_interval = 25

[fluid.boundary]
zmin = { velocity = 0.002 }
zmax = { pressure = 0.0 }
"""


def resolve(text=BASE, *sets):
    raw = C.tomllib.loads(text)
    for item in sets:
        C.apply_override(raw, item)
    return C.resolve(raw)


def test_no_fluid_section_means_no_coupling():
    case, _ = resolve(BASE[:BASE.index("[fluid]")])
    assert case["fluid"] is None
    assert C.build_case(case, threads=1).coupling is None


def test_builds_the_coupling():
    case, warnings = resolve(BASE, "fluid.boundary.xmin.impermeable=true",
                             "fluid.boundary.ymax.flow_rate=0.0", "fluid.closure='momentum'",
                             "fluid.velocity='interstitial'", "fluid.regime='auto'",
                             "fluid.permeability='constant'", "fluid.permeability_value=1e-8",
                             "fluid.density=998.0")
    assert warnings == []
    c = C.build_case(case, threads=1).coupling
    assert isinstance(c, Coupling)
    assert c.grid.shape == (1, 1, 3)
    np.testing.assert_array_equal(c.grid.lo, [0, 0, 0])
    np.testing.assert_array_equal(c.grid.hi, [0.012, 0.012, 0.024])
    assert c.boundary == {"zmin": Velocity(0.002), "zmax": Pressure(0.0), "xmin": Impermeable(),
                          "ymax": FlowRate(0.0)}
    assert (c.closure, c.velocity, c.drag) == ("momentum", "interstitial", "di_felice")
    assert (c.solve_every, c.porosity_every) == (50, 25)
    assert c.fluid.density == 998.0 and c.fluid.viscosity == 1e-3
    assert c.porosity_method == "exact" and c.porosity_options == {"overlap": "report"}
    assert c.medium_options == {"model": "constant", "cap": 0.7, "permeability": 1e-8}
    assert c.flow_options == {"regime": "auto"} and c.gravity == "model"
    other = ('cell_size = 0.006\nlo = [0, 0, 0.006]\nhi = [0.012, 0.012, 0.024]\ngravity = false\n'
             'porosity_method = "centre"\ncorrection = true')
    case, _ = resolve(BASE.replace("cells = [1, 1, 3]", other))
    c = C.build_case(case, threads=1).coupling
    assert c.grid.shape == (2, 2, 3) and c.gravity is None
    assert c.porosity_method == "centre" and c.porosity_options["correction"] is True


# (set, the key the error names, text it must contain)
BAD = [
    ("fluid.cell_sise=0.01", "fluid.cell_sise: unknown key", "did you mean 'cell_size'"),
    ("fluid.viscosity=-1.0", "fluid.viscosity = -1.0", "must be > 0 [Pa s]"),
    ("fluid.porosity_cap=1.0", "fluid.porosity_cap = 1.0", "must lie in (0, 1)"),
    ("fluid.solve_interval=0", "fluid.solve_interval = 0", "must be >= 1"),
    ("fluid.closure='momentun'", "fluid.closure = 'momentun'", "did you mean 'momentum'"),
    ("fluid.porosity_method='center'", "fluid.porosity_method = 'center'", "did you mean 'centre'"),
    ("fluid.cells=[2, 0, 1]", "fluid.cells = [2, 0, 1]", "every entry must be >= 1"),
    ("fluid.cell_size=0.01", "fluid", "exactly one of cells"),
    ("fluid.boundary.zmid.pressure=0.0", "fluid.boundary.zmid: unknown face", "did you mean 'zmin'"),
    ("fluid.boundary.zmin.velocty=0.1", "fluid.boundary.zmin.velocty: unknown condition",
     "did you mean 'velocity'"),
    ("fluid.boundary.zmax.velocity=0.1", "fluid.boundary.zmax", "exactly one of"),
    ("fluid.boundary.xmin.impermeable=false", "fluid.boundary.xmin.impermeable = False", "must be true"),
    ("fluid.boundary.xmin.pressure='high'", "fluid.boundary.xmin.pressure = 'high'", "finite number [Pa]"),
    ("fluid.permeability='constant'", "fluid.permeability_value: missing", "constant"),
    ("fluid.permeability_value=1e-9", "fluid.permeability_value = 1e-09", "only used with"),
    ("fluid.correction=true", "fluid.correction = true", "porosity_method = 'centre'"),
    ("fluid.hi=[0.1, 0.1, 0.1]", "fluid.lo: missing", "together"),
    ("fluid.boundary.zmax.opening={ center = [0.006, 0.006, 0.024], radius = 0.002, size = 1.0 }",
     "fluid.boundary.zmax.opening.size: unknown key", "allowed: center, radius"),
    ("fluid.boundary.zmax.opening={ center = [0.006, 0.006, 0.024] }", "fluid.boundary.zmax.opening.radius: "
     "missing", "center = [x, y, z]"),
    ("fluid.boundary.zmax.opening={ center = [0.006, 0.006], radius = 0.002 }",
     "fluid.boundary.zmax.opening.center = [0.006, 0.006]", "3 finite numbers [m]"),
    ("fluid.boundary.zmax.opening={ center = [0.006, 0.006, 0.024], radius = -0.002 }",
     "fluid.boundary.zmax.opening.radius = -0.002", "> 0 [m]"),
    ("fluid.boundary.zmin.opening={ center = [0.006, 0.006, 0.0], radius = 0.002 }",
     "fluid.boundary.zmin.opening", "only a pressure face can be partly open (got 'velocity')"),
    ("fluid.boundary.zmax.opening={ center = [0.5, 0.006, 0.024], radius = 0.002 }",
     "fluid.boundary.zmax.opening", "misses the face"),
    ("fluid.boundary.zmax.opening=0.002", "fluid.boundary.zmax.opening = 0.002", "expected a table"),
]


@pytest.mark.parametrize("item,key,text", BAD, ids=[b[0] for b in BAD])
def test_bad_fluid_key_one_line(tmp_path, capsys, item, key, text):
    p = tmp_path / "seep.toml"
    p.write_text(BASE)
    assert main(["check", str(p), "--set", item]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and key in lines[0] and text in lines[0], lines


def test_outlet_opening_in_a_pressure_face():
    """`opening` makes a pressure face open only over a disc: the coupling gets the face cells'
    open shares (adding up to the disc's area), and a run lets the water out through it only."""
    case, _ = resolve(BASE.replace("cells = [1, 1, 3]", "cells = [3, 3, 3]"),
                      "fluid.boundary.zmax.opening={ center = [0.006, 0.006, 0.024], radius = 0.003 }")
    assert case["fluid"]["boundary"]["zmax"] == {"pressure": 0.0, "opening": {"center": [0.006, 0.006, 0.024],
                                                                             "radius": 0.003}}
    c = C.build_case(case, threads=1).coupling
    w = c.boundary["zmax"].open_fraction
    assert w.shape == (3, 3) and w.sum() * 0.004 ** 2 == pytest.approx(math.pi * 0.003 ** 2, rel=1e-4)
    assert w[1, 1] == pytest.approx(1.0) and 0 < w[0, 1] < 1 and 0 < w[0, 0] < w[0, 1]
    c.run(60)   # one solve
    top = c.flow.face_velocity[2][:, :, -1]
    assert np.all(top[w == 0] == 0) and np.all(top[w > 0] > 0)
    assert c.flow.boundary_inflow["zmax"] == pytest.approx(-0.002 * 0.012 ** 2, rel=1e-6)
    # across the axis the grid follows, the opening's cells would move: refused
    with pytest.raises(C.CaseError, match=r"fluid.boundary.zmax.opening: the grid follows walls along x"):
        resolve(BASE.replace("[specimen]", "[[walls]]\nkind = \"box\"\nlo = [0, 0, 0]\nhi = [0.012, 0.012, 0.024]"
                             "\n\n[specimen]").replace("method = \"insertion\"", "method = \"insertion\"\nwalls = false"),
                "fluid.boundary.zmax.opening={ center = [0.006, 0.006, 0.024], radius = 0.003 }",
                "fluid.follow=['xmax']", "fluid.follow_axis='x'")


def test_unbalanced_flux_without_pressure_face():
    text = BASE.replace("zmax = { pressure = 0.0 }", "zmax = { velocity = -0.001 }")
    with pytest.raises(C.CaseError, match=r"fluid.boundary: no pressure face and a net inflow of 1.44e-07"):
        resolve(text)
    case, _ = resolve(text.replace("-0.001", "-0.002"))              # balanced: fine
    assert case["fluid"]["boundary"]["zmax"] == {"velocity": -0.002}


def test_warnings_centre_method_and_coverage():
    _, w = resolve(BASE, "fluid.porosity_method='centre'")      # cells 12 x 12 x 8 mm, d = 3 mm: R = 2.67
    assert len(w) == 1 and "fluid.porosity_method = 'centre'" in w[0]
    assert "R = cell size / largest diameter = 2.67 < 3" in w[0]
    _, w = resolve(BASE, "fluid.porosity_method='centre'", "fluid.cells=[1, 1, 2]")   # R = 4: no warning
    assert w == []
    _, w = resolve(BASE, "fluid.cells=[1, 1, 12]")                    # cells 2 mm < 3 mm balls
    assert len(w) == 1 and "smaller than the largest ball" in w[0]
    _, w = resolve(BASE, "fluid.lo=[0, 0, 0.01]", "fluid.hi=[0.012, 0.012, 0.024]")
    assert len(w) == 1 and "does not cover the specimen" in w[0]


def test_check_summary_names_the_grid(tmp_path, capsys):
    p = tmp_path / "seep.toml"
    p.write_text(BASE)
    assert main(["check", str(p), "--threads", "1"]) == 0
    out = capsys.readouterr().out
    assert "fluid grid          1 x 1 x 3 cells of 0.012 x 0.012 x 0.008 m " \
           "(R = cell / largest diameter 2.67), flow along z" in out
    assert "flow solved every 50 steps (4 solves), porosity every 25" in out


def test_coupled_run_columns_vtk_and_plot(tmp_path, capsys):
    case, _ = resolve()
    s = C.run_case(case, tmp_path, threads=1, quiet=True, progress=True)
    assert s["fluid_solves"] == 4 and s["steps"] == 200
    last = capsys.readouterr().err.strip().splitlines()[-1]
    assert last.startswith("[####################] 100%  step 200/200  done") and "fluid dp range" in last
    col = read_columns(tmp_path / "seep.csv")
    # rows at steps 0, 50, ..., 200; no flow before the first solve (which runs in the first cycle)
    np.testing.assert_array_equal(col["step"], [0, 50, 100, 150, 200])
    assert math.isnan(col["fluid.pressure_drop"][0])
    np.testing.assert_allclose(col["fluid.flow_rate"][1:], 0.002 * 0.012 * 0.012, rtol=1e-12)
    assert np.all(col["fluid.pressure_drop"][1:] > 0)            # upward flow: high pressure at the inlet
    prof = np.stack([col[f"fluid.pressure_profile[{k}]"] for k in range(3)], axis=1)
    assert np.all(np.diff(prof[1:], axis=1) < 0)
    assert np.all(col["fluid.mean_porosity"][1:] > 0.3) and np.all(col["fluid.relative_imbalance"][1:] >= 0)
    side = json.loads((tmp_path / "seep.json").read_text())
    assert side["fluid"]["axis"] == 2 and side["fluid"]["cells"] == [1, 1, 3] and side["fluid"]["solves"] == 4
    np.testing.assert_allclose(side["fluid"]["profile_positions"], [0.004, 0.012, 0.020])
    ds = ET.parse(tmp_path / "vtk" / "fluid.pvd").getroot().findall("./Collection/DataSet")
    assert [d.get("file") for d in ds] == ["fluid_000001.vti", "fluid_000002.vti"]      # steps 100 and 200
    vtk_io = pytest.importorskip("vtkmodules.vtkIOXML")
    from vtkmodules.util.numpy_support import vtk_to_numpy
    reader = vtk_io.vtkXMLImageDataReader()
    reader.SetFileName(str(tmp_path / "vtk" / "fluid_000002.vti"))
    reader.Update()
    p = vtk_to_numpy(reader.GetOutput().GetCellData().GetArray("pressure"))
    np.testing.assert_allclose(p, prof[-1], rtol=1e-12)              # one cell per layer: the layer mean
    assert "pressure_profile" in {f.rsplit("/", 1)[-1][:-4] for f in s["plots"]}


def test_interpolate_and_source_keys():
    case, _ = C.load_case(CASES_DIR / "goaf" / "goaf_quick.toml",
                          overrides=["fluid.interpolate=true", "fluid.porosity_source=true"])
    c = C.build_case(case, threads=1).coupling
    assert c.interpolate is True and c.porosity_source is True
    with pytest.raises(C.CaseError, match="fluid.interpolate = true: only with closure 'drag'"):
        C.load_case(CASES_DIR / "goaf" / "goaf_quick.toml",
                    overrides=["fluid.interpolate=true", "fluid.closure=momentum"])


def test_fluid_start_time_runs_dry_first(tmp_path):
    """fluid.start_time: no porosity, no solve and no fluid column before it; the first solve at
    the first step at or after it; a run until equilibrium settles only a window after it."""
    case, _ = resolve()
    dt = C.build_case(case, threads=1).model.dt
    case, _ = resolve(BASE, f"fluid.start_time={101.5 * dt!r}")        # water from step 102 on
    s = C.run_case(case, tmp_path / "a", threads=1, quiet=True)
    assert s["fluid_solves"] == 2 and s["steps"] == 200                   # solves at steps 102 and 152
    col = read_columns(tmp_path / "a" / "seep.csv")
    np.testing.assert_array_equal(col["step"], [0, 50, 100, 150, 200])
    assert np.all(np.isnan(col["fluid.flow_rate"][:3]))
    np.testing.assert_allclose(col["fluid.flow_rate"][3:], 0.002 * 0.012 * 0.012, rtol=1e-12)
    # until equilibrium with a criterion met at once: not before start + window
    case, _ = resolve(BASE, f"fluid.start_time={201.5 * dt!r}", "run.until='equilibrium'",
                      "run.criterion='displacement'", "run.group='small'", "run.tol=1.0", "run.window=50",
                      "run.check_interval=50", "run.max_steps=1000")
    s = C.run_case(case, tmp_path / "b", threads=1, quiet=True)
    assert s["converged"] is True and s["steps"] == 300                   # start 202, window 50: the check at 300


def test_follow_key_builds_a_following_grid():
    case, _ = C.load_case(CASES_DIR / "goaf" / "goaf_quick.toml", overrides=['fluid.follow=["zmax"]'])
    c = C.build_case(case, threads=1).coupling
    assert c.follow == ["zmax"] and c.follow_axis == 2
    with pytest.raises(C.CaseError, match="fluid.follow: wall 'roof' is unknown"):
        C.load_case(CASES_DIR / "goaf" / "goaf_quick.toml", overrides=['fluid.follow=["roof"]'])
    with pytest.raises(C.CaseError, match=r"fluid.follow = \[\]: give \[top\] or \[top, bottom\]"):
        C.load_case(CASES_DIR / "goaf" / "goaf_quick.toml", overrides=['fluid.follow=[]'])
