"""Measurement grids that follow a moving roof (the goaf study's layers under a servo)."""
import math
from pathlib import Path

import numpy as np
import pytest

import seepdem
from seepdem import measure
from seepdem.io import case as C

CASES = Path(__file__).resolve().parents[2] / "cases"


def lattice(n=4, a=0.01):
    """A simple cubic lattice of n^3 touching spheres (diameter a) in [0, n a]^3, a floor and
    a roof wall."""
    m = seepdem.Model(threads=1)
    g = (np.arange(n) + 0.5) * a
    pos = np.array([[x, y, z] for x in g for y in g for z in g])
    m.add_balls(pos, a / 2)
    m.add_wall("floor", [0, 0, 0], [0, 0, 1])
    m.add_wall("roof", [0, 0, n * a], [0, 0, -1])
    return m, n, a


@pytest.mark.parametrize("kind", ["box", "sphere"])
def test_layers_follow_the_roof_and_keep_their_share(kind):
    m, n, a = lattice()
    L = n * a
    shape = (1, 1, n) if kind == "box" else (n, n, n)       # sphere regions: one on every ball
    follow = measure.FollowingGrid(m, [0, 0, 0], [L, L, L], shape, hi_wall="roof", lo_wall="floor", kind=kind,
                                   radius=a / 2)
    fixed = measure.region_grid([0, 0, 0], [L, L, L], shape, kind=kind, radius=a / 2)
    phi0 = 1 - math.pi / 6 if kind == "box" else 0.0      # a sphere region of the ball's own size: all solid
    assert np.allclose(follow.porosity(m), phi0, atol=1e-12)
    # the roof lifts by 20 % and the lattice with it (each plane of balls at the centre of its layer)
    s = 1.2
    m.balls.position = m.balls.position * np.array([1, 1, s])
    m.walls["roof"].position = [0, 0, s * L]
    centres = follow.centers[0, 0, :, 2]
    assert np.allclose(centres, (np.arange(n) + 0.5) * a * s, rtol=1e-12)
    if kind == "box":
        # each layer now holds one plane of balls in s times the volume
        assert np.allclose(follow.porosity(m), 1 - math.pi / 6 / s, rtol=1e-12)
        # the fixed grid cuts the moved balls and misses the top layer's
        assert not np.allclose(fixed.porosity(m), 1 - math.pi / 6 / s, rtol=1e-3)
    else:
        assert np.allclose(follow.porosity(m), 0.0, atol=1e-12)     # spheres still centred on the balls
        assert fixed.porosity(m).max() > 0.1


def test_following_grid_rejects_bad_walls():
    m, n, a = lattice()
    with pytest.raises(ValueError, match="hi_wall = 'lid': no such wall; walls: floor, roof"):
        measure.FollowingGrid(m, [0, 0, 0], [1, 1, 1], (1, 1, 2), hi_wall="lid")
    with pytest.raises(ValueError, match="give hi_wall and/or lo_wall"):
        measure.FollowingGrid(m, [0, 0, 0], [1, 1, 1], (1, 1, 2))
    g = measure.FollowingGrid(m, [0, 0, 0], [n * a] * 3, (1, 1, 2), hi_wall="roof")
    m.walls["roof"].position = [0, 0, -1.0]
    with pytest.raises(RuntimeError, match="walls crossed"):
        g.porosity(m)


def test_case_measurement_follows_a_wall(tmp_path):
    text = (CASES / "validation" / "settle_column.toml").read_text()
    text = text.replace('shape = [1, 1, 2]\nregion = "box"', 'shape = [1, 1, 2]\nregion = "box"\nfollow = ["zmax"]')
    p = tmp_path / "c.toml"
    p.write_text(text)
    case, _ = C.load_case(p)
    assert case["measurements"][4]["follow"] == ["zmax"]
    built = C.build_case(case, threads=1)
    assert "porosity[0,0,0]" in built.recorder.names or built.recorder.sample() is None
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace('follow = ["zmax"]', 'follow = ["zmaks"]'))
    with pytest.raises(C.CaseError, match=r"measurements\[4\].follow: wall 'zmaks' is unknown; did you mean"):
        C.load_case(bad)


def test_mass_tracker_is_exact_through_sorts_and_removals():
    """No loss reads exactly 0.0 however often the balls are re-sorted; with an outlet,
    remaining + lost = initial exactly per group (less than half lost)."""
    rng = np.random.default_rng(5)
    m = seepdem.Model(threads=2)
    n = 600
    m.add_balls(rng.uniform([0.002] * 3, [0.058, 0.058, 0.1], (n, 3)), rng.uniform(0.0008, 0.0012, n),
                group="fine", velocity=rng.normal(0, 0.3, (n, 3)))
    m.add_balls(rng.uniform([0.002] * 3, [0.058, 0.058, 0.03], (20, 3)), 0.002, group="coarse")
    m.add_box_walls([0, 0, -0.01], [0.06, 0.06, 0.11])
    m.add_outlet([0.0, 0.0, 0.09], [0.06, 0.06, 0.11])           # the top slab: balls that fly up leave
    m.set_contact(seepdem.LinearContact(kn=1e3, friction=0.3, damping_normal=0.2))
    m.sort_interval = 1
    m.dt = 2e-5
    m.allow_large_timestep = True
    tr = measure.MassTracker(m)
    m.cycle(400)
    rem, lost = tr.remaining(), tr.lost()
    assert m.stats()["builds"] > 5
    assert len(m.removed()["id"]) > 0 and lost["fine"] > 0
    for g in ("fine", "coarse"):
        assert rem[g] + lost[g] == tr.initial[g]
    assert not np.any(m.removed()["group"] == m.group_index("coarse"))   # heavy and low: none left
    assert lost["coarse"] == 0.0                                           # exactly, through 5+ sorts
