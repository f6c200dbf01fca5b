"""`seepdem run` results besides the time series: VTK frames with their .pvd, PNG plots, the
progress line on stderr and --quiet, on a tiny case (a few seconds)."""
import json
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from seepdem.cli import main

TINY = """
[case]
name = "tiny"
seed = 3

[specimen]
lo = [0.0, 0.0, 0.0]
hi = [0.012, 0.012, 0.02]
porosity = 0.65
method = "insertion"

[groups.small]
radius = 0.001
fraction = 0.4

[groups.big]
radius = 0.0015
fraction = 0.6

[[contacts]]
normal = { model = "linear", kn = 1e4 }
tangential = { model = "linear", friction = 0.5 }

[[servos]]
wall = "zmax"
stress = 10.0

[[outlets]]                  # the bottom 3 mm: the balls there are removed and counted
lo = [0.0, 0.0, -0.01]
hi = [0.012, 0.012, 0.003]

[[measurements]]
name = "disp"
kind = "displacement"

[[measurements]]
name = "mass"
kind = "mass"

[[measurements]]
name = "porosity"
kind = "porosity"
lo = [0.0, 0.0, 0.0]
hi = [0.012, 0.012, 0.02]
shape = [1, 1, 2]
region = "box"

[[measurements]]
name = "roof_z"
kind = "wall"
wall = "zmax"
quantity = "position_z"

[recorder]
interval = 100

[run]
steps = 500

[output]
timeseries = "tiny.csv"
vtk_interval = 200
"""


def run(*args):
    return subprocess.run([sys.executable, "-m", "seepdem.cli", *map(str, args)], capture_output=True,
                          text=True, timeout=120)


@pytest.fixture
def tiny(tmp_path):
    p = tmp_path / "tiny.toml"
    p.write_text(TINY)
    return p


def test_run_writes_vtk_plots_and_progress(tiny, tmp_path):
    out = tmp_path / "out"
    r = run("run", tiny, "--out", out, "--threads", "1")
    assert r.returncode == 0, r.stderr
    assert "VTK frames" in r.stdout and "plots:" in r.stdout
    progress = [line for line in r.stderr.splitlines() if "step" in line]
    assert progress and progress[-1].startswith("[####################] 100%  step 500/500  done")
    assert "\r" not in r.stderr                          # not a terminal: whole lines
    for fig in ("steps/s", "t ", "v_max", "zmax stress", "lost"):
        assert fig in progress[-1]
    side = json.loads((out / "tiny.json").read_text())
    for kind in ("balls", "walls"):
        ds = ET.parse(out / "vtk" / f"{kind}.pvd").getroot().findall("./Collection/DataSet")
        # steps 0, 200, 400 and the last state (500)
        assert [d.get("file") for d in ds] == [f"{kind}_{k:06d}.vtp" for k in range(4)]
        assert float(ds[-1].get("timestep")) == pytest.approx(side["time"], rel=1e-12)
    vtk_io = pytest.importorskip("vtkmodules.vtkIOXML")
    reader = vtk_io.vtkXMLPolyDataReader()
    reader.SetFileName(str(out / "vtk" / "balls_000003.vtp"))
    reader.Update()
    data = reader.GetOutput()
    assert data.GetPointData().GetArray("displacement") is not None
    rows = (out / "tiny.csv").read_text().splitlines()
    header = rows[0].split(",")
    lost = sum(float(rows[-1].split(",")[i]) for i, h in enumerate(header) if h.startswith("mass.lost."))
    assert lost > 0
    assert data.GetNumberOfPoints() < side["balls"]      # the outlet took some
    plots = sorted(p.name for p in (out / "plots").iterdir())
    assert plots == ["displacement.png", "mass_loss.png", "porosity_layers.png", "roof.png"]
    for p in plots:
        assert (out / "plots" / p).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_quiet_and_switched_off(tiny, tmp_path):
    out = tmp_path / "q"
    r = run("run", tiny, "--out", out, "--threads", "1", "--quiet", "--set", "output.vtk_interval=0",
            "--set", "output.plots=false")
    assert r.returncode == 0, r.stderr
    assert r.stdout == "" and r.stderr == ""
    assert sorted(p.name for p in out.iterdir()) == ["tiny.csv", "tiny.json"]


def test_bad_output_keys_one_line(tiny):
    for item, text in (("output.vtk_interval=-5", "output.vtk_interval = -5: must be >= 0"),
                       ("output.plots=3", "output.plots = 3: expected true or false"),
                       ("output.vtk_intervall=5",
                        "output.vtk_intervall: unknown key; did you mean 'vtk_interval'?")):
        r = run("check", tiny, "--set", item)
        assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1
        assert text in r.stderr


def test_interrupted_run_keeps_complete_frames(tiny, tmp_path, monkeypatch):
    """Ctrl-C in the middle: the time series is marked incomplete, the .pvd lists only the frames
    written, and each of them reads back."""
    from seepdem.io import case as C
    from seepdem.model import Model
    case, _ = C.load_case(tiny, overrides=["output.plots=false", "run.steps=2000", "output.vtk_interval=100"])
    real, calls = Model.cycle, []

    def cycle(self, n):
        calls.append(n)
        if self.step >= 300:
            raise KeyboardInterrupt
        real(self, n)
    monkeypatch.setattr(Model, "cycle", cycle)
    with pytest.raises(KeyboardInterrupt):
        C.run_case(case, tmp_path, threads=1, quiet=True)
    side = json.loads((tmp_path / "tiny.json").read_text())
    assert side["complete"] is False and side["steps"] == 300
    ds = ET.parse(tmp_path / "vtk" / "balls.pvd").getroot().findall("./Collection/DataSet")
    assert [d.get("file") for d in ds] == [f"balls_{k:06d}.vtp" for k in range(4)]     # steps 0 ... 300
    vtk_io = pytest.importorskip("vtkmodules.vtkIOXML")
    for d in ds:
        reader = vtk_io.vtkXMLPolyDataReader()
        reader.SetFileName(str(tmp_path / "vtk" / d.get("file")))
        reader.Update()
        assert reader.GetErrorCode() == 0 and reader.GetOutput().GetNumberOfPoints() > 0
    assert not [f for f in (tmp_path / "vtk").iterdir() if f.name.endswith(".part")]


def test_goaf_reservoir_case_runs_a_few_steps(tmp_path, capsys):
    """The study G case: the full specimen, 10 x 9 monitoring points following the roof, the
    coupled flow on 0.05 m cells (2 x 2 x 4), a few hundred steps."""
    case = Path(__file__).resolve().parents[2] / "cases" / "goaf" / "goaf_reservoir.toml"
    out = tmp_path / "gr"
    assert main(["run", str(case), "--out", str(out), "--quiet", "--set", "run.until=", "--set", "run.steps=300",
                 "--set", "output.plots=false", "--set", "output.vtk_interval=0"]) == 0
    header = (out / "goaf_reservoir.csv").read_text().splitlines()[0].split(",")
    assert sum(h.startswith('"porosity[') for h in header) == 90
    assert "fluid.pressure_drop" in header and "disp.small.mean" in header
    side = json.loads((out / "goaf_reservoir.json").read_text())
    assert side["balls"] == 21584 and side["fluid"]["cells"] == [2, 2, 4] and side["steps"] == 300
