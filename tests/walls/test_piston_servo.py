"""The inrush sample's axial load: a piston (the cylinder's top plane) under a stress servo
compacts a loose sample in a true cylinder to the target stress; with frictionless side
walls and no gravity the floor carries exactly the piston's force (statics)."""
import math

import numpy as np
import pytest

import seepdem
from seepdem import LinearContact
from seepdem import generate as G


def loose_cylinder_sample(threads=2):
    cyl = G.Cylinder((0.0, 0.0), 0.01, 0.0, 0.02)
    spec = G.generate(cyl, [G.SizeGroup.uniform("grain", 1.0e-3, 1.3e-3, 1.0)], 0.65, seed=9,
                      method="insertion")
    m = seepdem.Model(threads=threads)
    spec.add_to(m, walls=True)
    # soft contacts (a quick test); grains rub each other, the walls are frictionless
    m.set_contact(LinearContact(kn=2e4, ks=1e4, friction=0.3, damping_normal=0.3))
    m.set_contact(LinearContact(kn=2e4, ks=1e4, friction=0.0, damping_normal=0.3), between=("grain", "wall"))
    m.local_damping = 0.7
    m.dt = 0.5 * m.critical_timestep()
    return m, cyl


def test_piston_brings_a_loose_sample_to_the_target_stress():
    m, cyl = loose_cylinder_sample()
    area = math.pi * cyl.radius**2
    sigma = 5e3                        # [Pa]: 1.6 N on the piston, overlaps ~2e-3 of a radius
    piston = m.walls["piston"]
    piston.servo(sigma, area=area, gain=0.5, max_velocity=0.2)
    z0 = piston.position[2]
    steps, ok = 0, 0
    while steps < 40000 and ok < 2:     # two checks in a row within 0.3 %
        m.cycle(2000)
        steps += 2000
        ok = ok + 1 if abs(piston.stress / sigma - 1) < 0.003 else 0
    assert ok == 2
    # the piston travelled into the loose fill and holds the stress
    assert z0 - piston.position[2] > 1e-3
    seen = []
    for _ in range(10):
        m.cycle(200)
        seen.append(piston.stress)
    assert np.all(np.abs(np.array(seen) / sigma - 1.0) < 0.01)
    # statics: no gravity, frictionless side -> the floor pushes back with the piston's force
    # (the side's pushes are radial and carry nothing along the axis)
    assert m.walls["floor"].normal_force == pytest.approx(sigma * area, rel=0.01)
    assert abs(m.walls["side"].normal_force) < 1e-9 * sigma * area
    assert m.walls["side"].num_contacts > 0
