"""Walls: resting overlap, column weight, finite rectangles, resultant force and stiffness."""
import math

import numpy as np
import pytest

import seepdem
from seepdem import LinearContact


def test_sphere_resting_on_wall_overlap():
    kn, r, rho, g = 2e5, 0.004, 2600.0, 9.81
    m = seepdem.Model(threads=1)
    m.add_wall("floor", [0, 0, 0], [0, 0, 1])
    m.set_contact(LinearContact(kn=kn, ks=kn / 2, friction=0.5, damping_normal=0.5))
    m.add_balls([[0, 0, r + 1e-4]], r, rho)
    m.gravity = [0, 0, -g]
    m.dt = 1e-6
    m.local_damping = 0.7
    m.cycle(60000)
    mass = rho * 4 / 3 * math.pi * r**3
    c = m.contacts()
    assert len(c["overlap"]) == 1
    assert c["overlap"][0] == pytest.approx(mass * g / kn, rel=1e-3)
    assert m.walls["floor"].force[2] == pytest.approx(-mass * g, rel=1e-3)
    assert m.walls["floor"].stiffness == pytest.approx(kn, rel=1e-12)
    assert m.walls["floor"].num_contacts == 1


def settled_column(threads=2, n_side=5, layers=8):
    """A loose stack of polydisperse balls settled in a box under gravity."""
    rng = np.random.default_rng(7)
    r0 = 0.002
    xs = (np.arange(n_side) + 0.5) * 2.2 * r0
    pos = np.array([[x, y, r0 * 1.05 + k * 2.05 * r0] for k in range(layers) for x in xs for y in xs])
    pos[:, :2] += rng.uniform(-0.1 * r0, 0.1 * r0, (len(pos), 2))
    rad = r0 * rng.uniform(0.8, 1.0, len(pos))
    m = seepdem.Model(threads=threads)
    ids = m.add_balls(pos, rad, 2600.0)
    # without rolling resistance (a later contact model) free rolling is undamped; hold the
    # spins so the column comes to rest within a short test
    m.fix(ids, ["rx", "ry", "rz"])
    L = n_side * 2.2 * r0
    m.add_box_walls([0, 0, 0], [L, L, 0.1])
    m.set_contact(LinearContact(kn=1e5, ks=5e4, friction=0.4, damping_normal=0.3))
    # frictionless walls: the side walls then carry no share of the weight (no Janssen arching)
    m.set_contact(LinearContact(kn=1e5, ks=5e4, friction=0.0, damping_normal=0.3), between=("default", "wall"))
    m.gravity = [0, 0, -9.81]
    m.dt = 2e-6
    m.local_damping = 0.7
    return m


def test_settled_column_bottom_force_equals_weight():
    m = settled_column()
    m.cycle(60000)
    weight = float(np.sum(m.balls.mass)) * 9.81
    # equilibrium reached
    assert np.abs(m.balls.velocity).max() < 1e-3
    fz = -m.walls["zmin"].force[2]
    assert fz == pytest.approx(weight, rel=0.005)
    # side walls carry no vertical load on average beyond friction; total vertical wall load = weight
    total = -sum(w.force[2] for w in m.walls.values())
    assert total == pytest.approx(weight, rel=0.005)


def test_rectangle_wall_edges():
    """A ball dropped just inside a finite rectangle lands on it; just outside, it falls past."""
    m = seepdem.Model(threads=1)
    m.add_wall("plate", [0, 0, 0], [0, 0, 1], size=(0.02, 0.01), axis=[1, 0, 0])
    m.set_contact(LinearContact(kn=1e5, ks=5e4, friction=0.3, damping_normal=0.5))
    r = 0.002
    inside, outside = m.add_balls([[0.0095, 0.0, 0.005], [0.0125, -0.004, 0.005]], r)[[0, 1]]
    m.gravity = [0, 0, -9.81]
    m.dt = 2e-6
    m.local_damping = 0.5
    m.cycle(60000)
    z = m.balls.position[m.index_of([inside, outside]), 2]
    assert z[0] > 0.0          # held by the plate
    assert z[1] < -0.01        # missed it
    # the held ball rests on the edge region or the face: its weight is on the plate
    mass = 2600 * 4 / 3 * math.pi * r**3
    assert -m.walls["plate"].force[2] == pytest.approx(mass * 9.81, rel=1e-3)


def test_rectangle_edge_contact_normal():
    """A ball touching a rectangle's edge from the side is pushed away from the edge."""
    m = seepdem.Model(threads=1)
    m.add_wall("plate", [0, 0, 0], [0, 0, 1], size=(0.02, 0.02), axis=[1, 0, 0])
    m.set_contact(LinearContact(kn=1e5, ks=5e4))
    r = 0.002
    m.add_balls([[0.01 + r - 1e-5, 0.0, 0.0]], r)   # level with the plate, beyond its edge
    c = m.contacts()
    assert np.allclose(c["normal"][0], [1, 0, 0])
    assert c["overlap"][0] == pytest.approx(1e-5, rel=1e-9)


def test_wall_moves_with_its_velocity():
    m = seepdem.Model(threads=1)
    m.add_wall("piston", [0, 0, 0], [0, 0, 1])
    m.set_contact(LinearContact(kn=1e5, ks=5e4))
    m.add_balls([[0, 0, 1.0]], 0.01)
    m.dt = 1e-5
    m.walls["piston"].velocity = [0, 0, 0.2]
    m.cycle(1000)
    assert m.walls["piston"].position[2] == pytest.approx(0.2 * 1000 * 1e-5, rel=1e-12)


def test_wall_moment_about_its_position():
    """A ball resting off-centre on a plate gives the moment r x F about the plate centre."""
    m = seepdem.Model(threads=1)
    m.add_wall("plate", [0, 0, 0], [0, 0, 1], size=(0.1, 0.1))
    m.set_contact(LinearContact(kn=1e5, ks=5e4))
    r, ov = 0.005, 1e-5
    m.add_balls([[0.03, -0.02, r - ov]], r)
    f = m.walls["plate"].force
    mo = m.walls["plate"].moment
    assert f[2] == pytest.approx(-1e5 * ov, rel=1e-9)
    cp = np.array([0.03, -0.02, -ov / 2])
    assert np.allclose(mo, np.cross(cp, f), rtol=1e-9, atol=1e-15)
