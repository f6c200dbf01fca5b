"""Specimens in a Cylinder with the true cylinder wall: expansion and deposition confined by
it (porosity, fractions, every ball inside the circle), the walls and their names, the polygon
stand-in on request, a floor opening, refusals."""
import math

import numpy as np
import pytest

import seepdem
from seepdem import generate as G


def inside_margin(spec):
    """Largest distance by which a ball sticks out of the cylinder's circle [m]."""
    c = spec.container
    rho = np.hypot(spec.positions[:, 0] - c.center[0], spec.positions[:, 1] - c.center[1])
    return float(np.max(rho + spec.radii - c.radius))


def test_expansion_in_a_cylinder_hits_targets_inside_the_true_wall():
    """Radius expansion relaxed against the cylinder wall: porosity and group fractions on
    target, overlaps (with the walls too) below the tolerance, every ball inside the circle
    within that tolerance."""
    cyl = G.Cylinder((0.0, 0.0), 0.012, 0.0, 0.02)
    groups = [G.SizeGroup.uniform("fine", 0.8e-3, 1.0e-3, 0.3), G.SizeGroup.fixed("coarse", 1.6e-3, 0.7)]
    spec = G.generate(cyl, groups, 0.42, seed=2, method="expansion", threads=2)
    rep = spec.report
    assert rep.method == "expansion"
    assert abs(rep.porosity - 0.42) <= 0.01
    vol = 4 / 3 * np.pi * spec.radii**3
    assert rep.porosity == pytest.approx(1 - vol.sum() / (math.pi * 0.012**2 * 0.02), abs=1e-12)
    for g in groups:
        assert abs(vol[spec.select(g.name)].sum() / vol.sum() - g.fraction) <= 0.01
    assert rep.max_overlap_ratio <= 0.01 + 1e-12
    # the overlap check counts the cylinder: nothing sticks out by more than 1 % of a radius
    assert inside_margin(spec) <= 0.01 * spec.radii.max()
    # the dense packing presses balls against the curved wall all round (each 30-degree
    # sector has one within 1 % of a radius of the circle)
    rho = np.hypot(spec.positions[:, 0], spec.positions[:, 1]) + spec.radii
    phi = np.arctan2(spec.positions[:, 1], spec.positions[:, 0]) + np.pi
    sector = np.floor(phi / (np.pi / 6)).astype(int)
    for k in range(12):
        assert rho[sector == k].max() >= 0.012 - 0.01 * 1.6e-3


def test_cylinder_walls_are_floor_side_piston():
    cyl = G.Cylinder((0.01, -0.02), 0.05, 0.1, 0.3)
    m = seepdem.Model(threads=1)
    walls = cyl.add_walls(m, prefix="c_")
    assert list(walls) == cyl.wall_names("c_") == ["c_floor", "c_side", "c_piston"]
    assert walls["c_side"].kind == "cylinder" and walls["c_side"].radius == 0.05
    assert walls["c_side"].position.tolist() == [0.01, -0.02, 0.1]
    assert walls["c_floor"].kind == "plane" and walls["c_floor"].normal.tolist() == [0, 0, 1]
    assert walls["c_piston"].normal.tolist() == [0, 0, -1] and walls["c_piston"].position[2] == 0.3
    # the polygon stand-in on request keeps its old names
    poly = G.Cylinder((0, 0), 0.05, 0.0, 0.1, sides=16)
    m2 = seepdem.Model(threads=1)
    w2 = poly.add_walls(m2)
    assert list(w2) == poly.wall_names() == ["zmin", "zmax"] + [f"side{k}" for k in range(16)]
    assert all(w.kind == "plane" for w in w2.values())
    with pytest.raises(ValueError, match=r"Cylinder.sides = 4: must be None \(a true cylinder wall\)"):
        G.Cylinder((0, 0), 0.05, 0.0, 0.1, sides=4)


def test_floor_opening_lets_small_balls_out():
    """A hole of radius a in the floor: a ball of radius r < a on the axis falls through, one
    of radius r > a rests on the rim at height sqrt(r^2 - a^2) (the geometric answer)."""
    a = 0.003
    cyl = G.Cylinder((0.0, 0.0), 0.01, 0.0, 0.03)

    def drop(r, z0):
        m = seepdem.Model(threads=1)
        walls = cyl.add_walls(m, hole_radius=a)
        m.add_balls([[0.0, 0.0, z0]], r)
        m.set_contact(seepdem.LinearContact(kn=1e6, ks=5e5, damping_normal=0.5))
        m.gravity = [0, 0, -9.81]
        m.dt = 1e-6
        m.local_damping = 0.7
        m.cycle(40000)
        return float(m.balls.position[0, 2]), walls["floor"].num_contacts

    z, n = drop(0.002, 0.001)     # straddles the floor: a plane without the opening would push it up
    assert z < 0.0 and n == 0                           # fell through the opening, untouched
    z, n = drop(0.004, 0.003)
    assert z == pytest.approx(math.sqrt(0.004**2 - a**2), abs=2e-5) and n == 1
    with pytest.raises(ValueError, match=r"hole_radius = 0.02: must be smaller than the cylinder radius"):
        cyl.add_walls(seepdem.Model(threads=1), hole_radius=0.02)
    with pytest.raises(ValueError, match=r"hole_center = \[0.009, 0.0\]: the opening of radius 0.003 m"):
        cyl.add_walls(seepdem.Model(threads=1), hole_radius=a, hole_center=(0.009, 0.0))


def test_deposit_in_a_cylinder_stays_inside_the_circle():
    cyl = G.Cylinder((0.0, 0.0), 0.008, 0.0, 0.03)
    groups = [G.SizeGroup.fixed("a", 1.2e-3, 0.5), G.SizeGroup.fixed("b", 1.6e-3, 0.5)]
    spec = G.generate(cyl, groups, 0.7, seed=3, method="insertion")
    dep = G.deposit(spec, threads=2, ratio=5e-2, check_interval=2000)
    assert dep.report.method == "insertion+deposition"
    # the walls are the cylinder's: nothing sticks out by more than the soft contacts' overlap
    assert inside_margin(dep) <= 0.005 * dep.radii.min()
    assert dep.positions[:, 2].max() < spec.positions[:, 2].max()
    # bed porosity from its height: the weight settles it below the generation's 0.7
    assert dep.report.extra["bed_porosity"] < 0.7
