"""The inrush case (cases/inrush/inrush_small.toml) and the cylinder specimen's case keys:
the walls floor / side / piston, the floor opening, the piston servo, refusals; `seepdem check`
and a short `seepdem run` of the shipped case through the installed command."""
import csv
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from seepdem.io import case as C

ROOT = Path(__file__).resolve().parents[2]
INRUSH = ROOT / "cases" / "inrush" / "inrush_small.toml"


def cli(*args, timeout=300):
    return subprocess.run([sys.executable, "-m", "seepdem.cli", *map(str, args)], capture_output=True,
                          text=True, timeout=timeout)


def tiny_cylinder_case(tmp_path, extra="", specimen_extra="", servo_wall="piston"):
    """A small cylinder case (a few dozen balls) with the specimen's walls and a piston servo."""
    text = f"""
[case]
name = "tiny_cyl"
seed = 1
[specimen]
container = "cylinder"
center = [0.0, 0.0]
radius = 0.01
zmin = 0.0
zmax = 0.02
porosity = 0.8
method = "insertion"
{specimen_extra}
[groups.fine]
radius = 0.001
fraction = 0.3
[groups.coarse]
radius = 0.0025
fraction = 0.7
[[contacts]]
normal = {{ model = "linear", kn = 1e4, kratio = 2.0 }}
damping = {{ model = "viscous", normal = 0.3 }}
[[servos]]
wall = "{servo_wall}"
stress = 1000.0
[run]
steps = 100
{extra}
"""
    p = tmp_path / "tiny.toml"
    p.write_text(text)
    return p


def test_inrush_case_is_valid_and_small():
    case, warnings = C.load_case(INRUSH)
    assert warnings == []
    s = C.check_case(case)
    assert s["total_balls"] <= 3000
    assert set(s["balls"]) == {"fine", "small", "medium", "coarse"}
    assert case["specimen"]["container"] == "cylinder" and case["specimen"]["hole_radius"] is not None
    assert any(c["cohesion"] and c["cohesion"]["model"] == "sjkr" for c in case["contacts"])
    assert [sv["wall"] for sv in case["servos"]] == ["piston"]
    assert any(m["kind"] == "mass" for m in case["measurements"])
    # the fine class passes the floor opening, every other is held back
    hole = case["specimen"]["hole_radius"]
    g = case["groups"]
    assert g["fine"]["rmax"] < hole and all(g[k]["rmin"] > hole for k in ("small", "medium", "coarse"))


def test_cylinder_specimen_walls_hole_and_piston_servo(tmp_path):
    p = tiny_cylinder_case(tmp_path, specimen_extra="hole_radius = 0.0015\nhole_center = [0.002, 0.0]")
    case, _ = C.load_case(p)
    built = C.build_case(case, threads=1)
    m = built.model
    assert sorted(m.walls) == ["floor", "piston", "side"]
    side, floor, piston = m.walls["side"], m.walls["floor"], m.walls["piston"]
    assert side.kind == "cylinder" and side.radius == 0.01
    assert floor.kind == "plane" and floor.normal.tolist() == [0, 0, 1] and floor.position[2] == 0.0
    assert piston.normal.tolist() == [0, 0, -1] and piston.position[2] == 0.02
    assert piston.servo_active and piston.area == pytest.approx(math.pi * 0.01**2, rel=1e-12)
    d = floor._data()
    assert d.hole == 1 and d.hole_a == 0.0015
    assert (d.hole_u ** 2 + d.hole_v ** 2) == pytest.approx(0.002**2, rel=1e-12)
    # every ball of the specimen lies inside the cylinder
    x, r = m.balls.position, m.balls.radius
    assert np.all(np.hypot(x[:, 0], x[:, 1]) + r <= 0.01 + 1e-12)


@pytest.mark.parametrize("edit, match", [
    ({"servo_wall": "side"}, r"servos\[0\].wall = 'side': a servo on the cylinder wall is not supported"),
    ({"servo_wall": "zmax"}, r"servos\[0\].wall = 'zmax': no such wall"),
    ({"specimen_extra": "hole_radius = 0.01"},
     r"specimen.hole_radius = 0.01: the floor opening must lie inside the cylinder"),
    ({"specimen_extra": "hole_radius = 0.002\nhole_center = [0.009, 0.0]"},
     r"specimen.hole_center = \[0.009, 0.0\]: the floor opening must lie inside the cylinder"),
    ({"specimen_extra": "hole_center = [0.0, 0.0]"}, r"specimen.hole_center: give hole_radius too"),
    ({"specimen_extra": "walls = false\nhole_radius = 0.002", "servo_wall": "piston"},
     r"specimen.hole_radius: only for container 'cylinder' with walls = true"),
])
def test_cylinder_case_refusals(tmp_path, edit, match):
    p = tiny_cylinder_case(tmp_path, **edit)
    with pytest.raises(C.CaseError, match=match):
        C.load_case(p)


def test_stress_of_the_cylinder_wall_is_refused(tmp_path):
    p = tiny_cylinder_case(tmp_path, extra='[[measurements]]\nname = "s"\nkind = "wall"\nwall = "side"\n'
                                          'quantity = "stress"')
    with pytest.raises(C.CaseError, match=r"measurements\[0\].quantity = 'stress': the cylinder wall 'side'"):
        C.load_case(p)


def test_inrush_study_case_is_gap_graded_with_a_channel_outlet():
    """cases/inrush/inrush.toml: the fines are free to move through the skeleton (Kenney-Lau: the
    skeleton's smallest grains at least 4x the largest fine), pass the floor channel, and the water
    leaves through that channel only (a pressure opening matching the wall's hole)."""
    case, _ = C.load_case(ROOT / "cases" / "inrush" / "inrush.toml")
    g = case["groups"]
    skeleton = [k for k in g if k != "fine"]
    assert len(skeleton) == 3
    assert min(g[k]["rmin"] for k in skeleton) >= 4.0 * g["fine"]["rmax"]
    floor = next(w for w in case["walls"] if w["name"] == "floor")
    assert g["fine"]["rmax"] < floor["hole_radius"] < min(g[k]["rmax"] for k in skeleton)
    zmin = case["fluid"]["boundary"]["zmin"]
    assert zmin["pressure"] == 0.0 and zmin["opening"]["radius"] == floor["hole_radius"]
    assert zmin["opening"]["center"][:2] == floor["point"][:2]
    assert "velocity" in case["fluid"]["boundary"]["zmax"]
    assert any(c["cohesion"] and c["cohesion"]["model"] == "sjkr" for c in case["contacts"])
    grid = C.fluid_grid(case)
    w = grid.opening_fraction("zmin", zmin["opening"]["center"], zmin["opening"]["radius"])
    assert np.count_nonzero(w) == 1   # one floor cell over the channel
    assert w.sum() * float(np.prod(grid.spacing[:2])) == pytest.approx(math.pi * floor["hole_radius"] ** 2,
                                                                          rel=1e-4)


def test_inrush_check_and_short_run_through_the_cli(tmp_path):
    r = cli("check", INRUSH, "--threads", "1")
    assert r.returncode == 0, r.stderr
    assert "case 'inrush_small': valid" in r.stdout
    r = cli("run", INRUSH, "--out", tmp_path, "--threads", "2", "--quiet", "--set", "run.steps=2000",
            "--set", "output.plots=false", timeout=120)
    assert r.returncode == 0, r.stderr
    rows = list(csv.DictReader((tmp_path / "timeseries.csv").open()))
    assert [float(x["step"]) for x in rows] == [0.0, 2000.0]
    side = json.loads((tmp_path / "timeseries.json").read_text())
    assert side["complete"] and side["steps"] == 2000
    for g in ("fine", "small", "medium", "coarse"):
        remaining = [float(x[f"mass.remaining.{g}"]) for x in rows]
        lost = [float(x[f"mass.lost.{g}"]) for x in rows]
        # mass is conserved: what remains plus what left is the initial mass
        assert remaining[-1] + lost[-1] == pytest.approx(remaining[0], rel=1e-12)
        assert remaining[0] > 0.0
    # the piston came down onto the loose fill under its servo
    z = [float(x["roof_z"]) for x in rows]
    assert z[0] == 0.06 and z[-1] < z[0]


CYL_WALLS = """
[[walls]]
kind = "cylinder"
name = "tube"
point = [0.0, 0.0, -0.01]
axis = [0.0, 0.0, 2.0]
radius = 0.0105
zmin = 0.0
zmax = 0.05
[[walls]]
kind = "plane"
name = "base"
point = [0.0, 0.0, 0.0]
normal = [0.0, 0.0, 1.0]
"""


def test_walls_kind_cylinder(tmp_path):
    p = tiny_cylinder_case(tmp_path, extra=CYL_WALLS, specimen_extra="walls = false", servo_wall="base")
    text = p.read_text().replace('stress = 1000.0', 'stress = 1000.0\narea = 3.4e-4')
    p.write_text(text)
    case, _ = C.load_case(p)
    m = C.build_case(case, threads=1).model
    tube = m.walls["tube"]
    assert tube.kind == "cylinder" and tube.radius == 0.0105
    assert tube.normal.tolist() == [0.0, 0.0, 1.0] and tube.axial_range == (0.0, 0.05)
    assert tube.position.tolist() == [0.0, 0.0, -0.01]


@pytest.mark.parametrize("old, new, match", [
    ("radius = 0.0105\n", "", r"walls\[0\].radius: missing \(required for kind 'cylinder'\)"),
    ("radius = 0.0105\n", "radius = 0.0105\nnormal = [0.0, 0.0, 1.0]\n",
     r"walls\[0\].normal: not a key of kind 'cylinder'"),
    ("zmax = 0.05", "zmax = -0.05", r"walls\[0\].zmax = -0.05: must exceed walls\[0\].zmin = 0.0"),
    ("normal = [0.0, 0.0, 1.0]\n", "normal = [0.0, 0.0, 1.0]\nradius = 0.01\n",
     r"walls\[1\].radius: only for kind 'cylinder'"),
])
def test_walls_kind_cylinder_refusals(tmp_path, old, new, match):
    p = tiny_cylinder_case(tmp_path, extra=CYL_WALLS.replace(old, new, 1), specimen_extra="walls = false",
                           servo_wall="base")
    p.write_text(p.read_text().replace('stress = 1000.0', 'stress = 1000.0\narea = 3.4e-4'))
    with pytest.raises(C.CaseError, match=match):
        C.load_case(p)


def test_servo_on_a_cylinder_of_walls_is_refused(tmp_path):
    p = tiny_cylinder_case(tmp_path, extra=CYL_WALLS, specimen_extra="walls = false", servo_wall="tube")
    with pytest.raises(C.CaseError, match=r"servos\[0\].wall = 'tube': a servo on the cylinder wall"):
        C.load_case(p)
