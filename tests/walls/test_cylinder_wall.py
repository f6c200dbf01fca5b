"""Cylinder walls (Model.add_cylinder_wall): contact from the inside against the analytic
overlap and force, finite ends (rim contact), moment, wall candidates against brute force,
critical time step, a frictionless pyramid against statics (floor = weight), a moving
cylinder, refusals, checkpoints."""
import math

import numpy as np
import pytest

import seepdem
from seepdem import LinearContact


def unit(v):
    v = np.asarray(v, float)
    return v / np.linalg.norm(v)


def perpendicular(a):
    t = np.array([1.0, 0.0, 0.0]) if abs(a[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = t - np.dot(t, a) * a
    return u / np.linalg.norm(u)


@pytest.mark.parametrize("axis", [(0, 0, 1), (1, 2, -0.5)])
@pytest.mark.parametrize("d", [1e-6, 3e-4])
def test_ball_pressed_against_the_inside(axis, d):
    """A ball at distance rho = R - (r - d) from the axis overlaps the wall by d and feels
    kn d towards the axis; the wall gets the opposite force."""
    kn, R, r = 2e5, 0.05, 0.004
    a = unit(axis)
    c = np.array([0.01, -0.02, 0.03])
    e = perpendicular(a)                      # outward radial direction of the ball
    e = unit(e + 0.3 * np.cross(a, e))
    x = c + 0.7 * a + (R - (r - d)) * e
    m = seepdem.Model(threads=1)
    m.add_cylinder_wall("side", c, R, axis=axis)
    m.set_contact(LinearContact(kn=kn, ks=kn / 2))
    m.add_balls([x], r)
    con = m.contacts()
    assert len(con["overlap"]) == 1
    assert con["i2"][0] == -1                 # the wall of index 0
    assert con["overlap"][0] == pytest.approx(d, rel=1e-9)
    assert np.allclose(con["normal"][0], -e, atol=1e-12)
    f = m.balls.force[0]
    assert np.allclose(f, -kn * d * e, rtol=1e-9, atol=1e-12 * kn * d)
    w = m.walls["side"]
    assert np.allclose(w.force, -f, rtol=1e-9, atol=1e-12 * kn * d)
    assert w.num_contacts == 1
    assert w.stiffness == pytest.approx(kn, rel=1e-12)
    # moment about the axis point: contact point x - (r - d/2) n, n = -e
    cp = x + (r - 0.5 * d) * e
    assert np.allclose(w.moment, np.cross(cp - c, w.force), rtol=1e-9, atol=1e-15)


def test_ball_clear_of_the_wall_and_outside_it():
    m = seepdem.Model(threads=1)
    m.add_cylinder_wall("side", (0, 0, 0), 0.05)
    m.set_contact(LinearContact(kn=1e5, ks=5e4))
    r = 0.004
    # inside with a gap of 1e-6; and far outside (a one-sided wall does not see it)
    m.add_balls([[0.05 - r - 1e-6, 0, 0], [0.0, 0.06, 0.0]], r)
    assert len(m.contacts()["overlap"]) == 0
    assert np.allclose(m.balls.force, 0.0)


def test_overlap_beyond_the_radius_keeps_pushing_inwards():
    """As a plane: a centre that crossed the wall (R < rho < R + r) is still pushed back in,
    by kn (r - (R - rho)) > kn r."""
    kn, R, r = 1e5, 0.05, 0.004
    m = seepdem.Model(threads=1)
    m.add_cylinder_wall("side", (0, 0, 0), R)
    m.set_contact(LinearContact(kn=kn, ks=kn))
    m.add_balls([[0.0, R + 0.001, 0.0]], r)
    assert m.balls.force[0] == pytest.approx([0.0, -kn * (r + 0.001), 0.0], rel=1e-9)


def test_finite_ends_touch_only_through_the_rim():
    """Beyond zmax a ball touches the rim circle: normal from the rim point to the centre,
    overlap r - distance; one further from the rim does not touch."""
    R, r, kn = 0.05, 0.004, 1e5
    m = seepdem.Model(threads=1)
    m.add_cylinder_wall("side", (0, 0, 0), R, zmin=-0.1, zmax=0.1)
    m.set_contact(LinearContact(kn=kn, ks=kn))
    off = np.array([-0.002, 0.0, 0.003])      # from the rim point (R, 0, 0.1), inwards and up
    m.add_balls([np.array([R, 0.0, 0.1]) + off, [0.0, 0.0, 0.1 + 0.5 * r]], r)
    con = m.contacts()
    assert len(con["overlap"]) == 1
    assert con["overlap"][0] == pytest.approx(r - np.linalg.norm(off), rel=1e-9)
    assert np.allclose(con["normal"][0], unit(off), atol=1e-12)
    assert m.walls["side"].axial_range == (-0.1, 0.1)
    # inside the span the side is touched as usual; at an end the two agree
    m2 = seepdem.Model(threads=1)
    m2.add_cylinder_wall("side", (0, 0, 0), R, zmin=-0.1, zmax=0.1)
    m2.set_contact(LinearContact(kn=kn, ks=kn))
    m2.add_balls([[R - r + 1e-4, 0.0, 0.1 - 1e-12], [R - r + 1e-4, 0.0, -0.1 - 1e-12]], r)
    con = m2.contacts()
    assert np.sort(con["overlap"]) == pytest.approx([1e-4, 1e-4], rel=1e-6)


def test_wall_candidates_against_brute_force():
    """Every ball within the skin of a tilted, finite cylinder is a candidate, no other is;
    the contacts are exactly the overlapping balls."""
    rng = np.random.default_rng(11)
    R, skin = 0.04, 0.0015
    a = unit([0.3, -0.2, 1.0])
    c = np.array([0.01, 0.02, -0.01])
    lo, hi = -0.03, 0.05
    n = 1500
    t = rng.uniform(lo - 0.01, hi + 0.01, n)
    rho = R + rng.uniform(-0.012, 0.008, n)
    phi = rng.uniform(0, 2 * np.pi, n)
    u = perpendicular(a)
    v = np.cross(a, u)
    e = np.cos(phi)[:, None] * u + np.sin(phi)[:, None] * v
    x = c + t[:, None] * a + rho[:, None] * e
    r = rng.uniform(0.0005, 0.003, n)
    m = seepdem.Model(threads=2, skin=skin)
    m.add_cylinder_wall("side", c, R, axis=a, zmin=lo, zmax=hi)
    m.set_contact(LinearContact(kn=1e3, ks=1e3))
    # far apart along a line so that the balls do not touch each other: positions only are
    # what the wall test needs; keep them as drawn (ball-ball contacts do not matter here)
    ids = m.add_balls(x, r)
    m._engine.ensure_forces()
    inside = (t >= lo) & (t <= hi)
    s = R - rho
    d_rim = np.hypot(rho - R, t - np.clip(t, lo, hi))
    cand = np.where(inside, (s < r + skin) & (s > -r), d_rim < r + skin)
    touch = np.where(inside, (s < r) & (s > -r), d_rim < r)
    assert 100 < cand.sum() < n and touch.sum() < cand.sum()
    assert m._engine.num_wall_candidates == int(cand.sum())
    con = m.contacts()
    wall = con["i2"] < 0
    assert set(con["id1"][wall].tolist()) == set(ids[touch].tolist())


def test_critical_timestep_counts_cylinder_contacts():
    """A ball touching the cylinder and the floor has two wall springs: dt = sqrt(m / 2 kn)
    against the rotational sqrt(I / sum ks arm^2) (PFC's per-body estimate)."""
    kn, ks, R, r, rho_b, d = 1e5, 1e5, 0.05, 0.004, 2600.0, 1e-5
    m = seepdem.Model(threads=1)
    m.add_cylinder_wall("side", (0, 0, 0), R)
    m.add_wall("floor", (0, 0, 0), (0, 0, 1))
    m.set_contact(LinearContact(kn=kn, ks=ks))
    m.add_balls([[R - r + d, 0.0, r - d]], r, rho_b)
    mass = rho_b * 4 / 3 * math.pi * r**3
    inertia = 0.4 * mass * r**2
    arm = r - 0.5 * d
    expect = min(math.sqrt(mass / (2 * kn)), math.sqrt(inertia / (2 * ks * arm**2)))
    assert m.critical_timestep() == pytest.approx(expect, rel=1e-12)
    assert m.walls["side"].num_contacts == 1 and m.walls["floor"].num_contacts == 1


def test_frictionless_pyramid_in_a_cylinder():
    """Three balls on a frictionless floor against a frictionless cylinder (not touching
    each other) carry a fourth on the axis.  Statics: each lower ball gets W/3 down and
    (W/3) tan(theta) outwards from the top ball, sin(theta) = rho / 2r, which the side wall
    takes radially; the side carries no vertical load and the floor the whole weight 4W."""
    r = 0.01
    R = 2.5 * r
    rho = R - r                                # lower balls touch the wall; rho sqrt(3) > 2r
    h = math.sqrt((2 * r) ** 2 - rho**2)
    pos = [[rho * math.cos(a), rho * math.sin(a), r] for a in 0.3 + 2 * math.pi / 3 * np.arange(3)]
    pos.append([0.0, 0.0, r + h])
    m = seepdem.Model(threads=1)
    m.add_balls(np.array(pos), r, 2600.0)
    m.add_cylinder_wall("side", (0, 0, 0), R)
    m.add_wall("floor", (0, 0, 0), (0, 0, 1))
    m.set_contact(LinearContact(kn=1e7, ks=5e6, friction=0.0, damping_normal=0.3))
    m.gravity = [0, 0, -9.81]
    m.dt = 1e-5
    m.local_damping = 0.7
    m.cycle(4000)
    W = float(m.balls.mass[0]) * 9.81
    assert np.abs(m.balls.velocity).max() < 1e-9
    c = m.contacts()
    side = c["i2"] == -1
    assert side.sum() == 3 and m.walls["side"].num_contacts == 3
    # the elastic overlaps (~1e-8 m) change the angle by ~1e-6: tolerance 1e-4
    assert np.linalg.norm(c["fn"][side], axis=1) == pytest.approx(np.full(3, W / 3 * rho / h), rel=1e-4)
    radial = np.array(pos)[:3, :2] / rho
    assert np.allclose(c["normal"][side][:, :2], -radial[c["id1"][side]], atol=1e-6)
    assert abs(m.walls["side"].force[2]) < 1e-12 * W
    assert -m.walls["floor"].force[2] == pytest.approx(4 * W, rel=1e-9)
    assert np.linalg.norm(m.walls["side"].force) < 1e-6 * W      # the three radial pushes cancel


def test_moving_cylinder_pushes_balls():
    """A cylinder translated sideways carries its contact force along: after moving by D
    into a fixed ball the overlap grows by D."""
    kn, R, r = 1e5, 0.05, 0.004
    m = seepdem.Model(threads=1)
    w = m.add_cylinder_wall("side", (0, 0, 0), R)
    m.set_contact(LinearContact(kn=kn, ks=kn))
    ids = m.add_balls([[-(R - r + 1e-5), 0, 0]], r)   # touching at -x with overlap 1e-5
    m.fix(ids)
    m.dt = 1e-5
    w.velocity = [0.01, 0, 0]                           # the wall at -x moves towards the ball
    m.cycle(100)
    assert w.position[0] == pytest.approx(0.01 * 100 * 1e-5, rel=1e-12)
    assert m.contacts()["overlap"][0] == pytest.approx(1e-5 + 1e-5, rel=1e-9)
    assert m.balls.force[0, 0] == pytest.approx(kn * 2e-5, rel=1e-9)


def test_cylinder_refusals():
    m = seepdem.Model(threads=1)
    with pytest.raises(ValueError, match=r"radius = -1.0: must be a finite number > 0"):
        m.add_cylinder_wall("side", (0, 0, 0), -1.0)
    with pytest.raises(ValueError, match=r"axis = \(0, 0, 0\): must be a non-zero vector"):
        m.add_cylinder_wall("side", (0, 0, 0), 0.05, axis=(0, 0, 0))
    with pytest.raises(ValueError, match=r"zmax = 0.0: must exceed zmin = 0.1"):
        m.add_cylinder_wall("side", (0, 0, 0), 0.05, zmin=0.1, zmax=0.0)
    w = m.add_cylinder_wall("side", (0, 0, 0), 0.05)
    with pytest.raises(ValueError, match=r"name = 'side': a wall of that name exists"):
        m.add_cylinder_wall("side", (0, 0, 0), 0.05)
    with pytest.raises(ValueError, match=r"walls\['side'\].servo: a servo on a cylinder wall is not"):
        w.servo(1e5, area=1.0)
    assert w.kind == "cylinder" and w.radius == 0.05 and w.area is None
    assert np.allclose(w.normal, [0, 0, 1])


def test_cylinder_wall_survives_a_checkpoint(tmp_path):
    """save/load keeps the cylinder's geometry: the restored model continues identically."""
    m = seepdem.Model(threads=1)
    m.add_cylinder_wall("side", (0, 0, 0), 0.01, zmin=0.0, zmax=0.05)
    m.add_wall("floor", (0, 0, 0), (0, 0, 1))
    m.set_contact(LinearContact(kn=1e4, ks=5e3, friction=0.3, damping_normal=0.2))
    m.add_balls([[0.006, 0.0, 0.003], [-0.004, 0.003, 0.008]], 0.0025)
    m.gravity = [0, 0, -9.81]
    m.dt = 1e-5
    m.cycle(300)
    m.save(tmp_path / "c.pkl")
    m2 = seepdem.Model.load(tmp_path / "c.pkl")
    assert m2.walls["side"].kind == "cylinder" and m2.walls["side"].axial_range == (0.0, 0.05)
    m.cycle(500)
    m2.cycle(500)
    assert np.array_equal(m.balls.position, m2.balls.position)
