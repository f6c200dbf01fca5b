"""The stress servo: reaches and holds a target, lets a strong upward load lift the roof."""
import numpy as np
import pytest

import seepdem
from seepdem import LinearContact
from seepdem.servo import compact


def test_servo_single_ball_reaches_target_force():
    m = seepdem.Model(threads=1)
    m.add_wall("floor", [0, 0, 0], [0, 0, 1])
    m.add_wall("roof", [0, 0, 0.0102], [0, 0, -1], size=(0.02, 0.02))
    m.set_contact(LinearContact(kn=1e6, ks=5e5, friction=0.3, damping_normal=0.5))
    m.add_balls([[0, 0, 0.005]], 0.005)
    m.dt = 2e-6
    target = 2.0 / 0.02**2               # 2 N on 4 cm^2
    m.walls["roof"].servo(target, max_velocity=0.05)
    m.cycle(30000)
    assert m.walls["roof"].normal_force == pytest.approx(2.0, rel=1e-3)
    assert m.walls["roof"].stress == pytest.approx(target, rel=1e-3)
    # the ball carries it: overlap on both walls = F / kn
    c = m.contacts()
    assert np.allclose(c["overlap"], 2.0 / 1e6, rtol=1e-3)


def packed_box(n_side=6, r0=0.002, threads=2):
    rng = np.random.default_rng(5)
    L = n_side * 2.2 * r0
    g = (np.arange(n_side) + 0.5) * 2.2 * r0
    pos = np.array([[x, y, z] for x in g for y in g for z in g])
    rad = r0 * rng.uniform(0.85, 1.0, len(pos))
    m = seepdem.Model(threads=threads)
    m.add_balls(pos, rad, 2600.0)
    m.add_box_walls([0, 0, 0], [L, L, L])
    m.set_contact(LinearContact(kn=2e5, ks=1e5, friction=0.3, damping_normal=0.3))
    m.local_damping = 0.7
    m.dt = 0.5 * m.critical_timestep()
    return m, L


def test_servo_reaches_and_holds_stress():
    m, L = packed_box()
    sigma = 2e4
    res = compact(m, {"zmax": sigma}, area={"zmax": L * L}, tol=0.01, window=2000, max_steps=200000)
    assert res.converged
    assert res.stress["zmax"] == pytest.approx(sigma, rel=0.01)
    # hold it over 10,000 more steps within +-2 %
    seen = []
    for _ in range(20):
        m.cycle(500)
        seen.append(m.walls["zmax"].stress)
    assert np.all(np.abs(np.array(seen) / sigma - 1.0) < 0.02)
    # equilibrium: the floor carries the roof load plus the weight
    weight = float(np.sum(m.balls.mass)) * 0.0
    assert m.walls["zmin"].normal_force == pytest.approx(sigma * L * L + weight, rel=0.02)


def test_strong_upward_load_lifts_the_roof():
    """A body force pushing the balls up harder than the overburden lifts the servo roof."""
    m, L = packed_box(n_side=4)
    sigma = 1e4
    compact(m, {"zmax": sigma}, area={"zmax": L * L}, tol=0.02, window=2000, max_steps=200000)
    z0 = m.walls["zmax"].position[2]
    total_mass = float(np.sum(m.balls.mass))
    # upward body force whose total is twice the roof load
    m.set_body_force("default", [0, 0, 2.0 * sigma * L * L / total_mass])
    m.cycle(20000)
    assert m.walls["zmax"].position[2] > z0 + 1e-4


def test_equilibrium_waits_for_the_servo():
    """A roof still closing on a loose bed must not count as equilibrium."""
    from seepdem import measure

    m, L = packed_box(n_side=4)
    m.walls["zmax"].position = [0, 0, 1.5 * L]       # far above the balls
    m.walls["zmax"].servo(1e4, area=L * L, max_velocity=0.01)
    crit = measure.ServoCriterion(measure.DisplacementCriterion(None, 1e-5, 2000))
    res = measure.cycle_until(m, crit, interval=1000, max_steps=4000)
    assert not res.converged          # the balls are still, but the roof has not arrived
    assert crit.value == pytest.approx(1.0)
