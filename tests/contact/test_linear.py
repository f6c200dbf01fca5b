"""The linear contact law against its formula and analytic solutions (METHOD.md)."""
import math

import numpy as np
import pytest

import seepdem
from seepdem import LinearContact


def two_balls(r=0.01, rho=2600.0, v=0.5, gap=1e-4, threads=1, **contact):
    m = seepdem.Model(threads=threads)
    ids = m.add_balls([[-r - gap, 0, 0], [r + gap, 0, 0]], r, rho, velocity=[[v, 0, 0], [-v, 0, 0]])
    m.set_contact(LinearContact(**contact))
    return m, ids


@pytest.mark.parametrize("beta", [0.0, 0.2155, 0.5])
def test_head_on_duration_and_restitution(beta):
    r, rho, kn, v = 0.01, 2600.0, 1e5, 0.5
    m, ids = two_balls(r, rho, v, kn=kn, ks=kn / 2, damping_normal=beta)
    mass = rho * 4 / 3 * math.pi * r**3
    mc = mass / 2
    w0 = math.sqrt(kn / mc)
    t_c = math.pi / (w0 * math.sqrt(1 - beta**2))
    e = math.exp(-beta * math.pi / math.sqrt(1 - beta**2))
    m.dt = t_c / 2000
    steps_in_contact = 0
    touched = False
    while True:
        m.cycle(1)
        c = m.contacts()
        if len(c["overlap"]):
            touched = True
            steps_in_contact += 1
        elif touched:
            break
        assert m.step < 10**6
    duration = steps_in_contact * m.dt
    v_after = m.balls.velocity[m.index_of(ids)][:, 0]
    assert duration == pytest.approx(t_c, rel=0.01)
    assert -v_after[0] / v == pytest.approx(e, rel=0.01)
    assert v_after[1] / v == pytest.approx(e, rel=0.01)


def test_stiffness_from_deformability():
    emod, kratio = 25e9, 2.0
    lc = LinearContact(emod=emod, kratio=kratio, friction=0.5)
    kn, ks = lc.stiffness(0.003, 0.001)
    assert kn == pytest.approx(math.pi * 0.001**2 * emod / 0.004, rel=1e-14)
    assert ks == pytest.approx(kn / kratio, rel=1e-14)
    knw, _ = lc.stiffness(0.005)
    assert knw == pytest.approx(math.pi * 0.005**2 * emod / 0.005, rel=1e-14)
    # and the engine uses it: overlap of a compressed pair gives kn * overlap
    m = seepdem.Model(threads=1)
    m.add_balls([[0, 0, 0], [0.0039, 0, 0]], [0.003, 0.001])
    m.set_contact(lc)
    c = m.contacts()
    assert c["kn"][0] == pytest.approx(kn, rel=1e-12)
    assert np.linalg.norm(c["fn"][0]) == pytest.approx(kn * 1e-4, rel=1e-9)


def test_normal_force_never_tensile_without_dashpot():
    m, _ = two_balls(kn=1e5, ks=5e4)
    m.dt = 1e-6
    m.cycle(1)
    for _ in range(3000):
        m.cycle(1)
        c = m.contacts()
        if len(c["overlap"]):
            # force on ball 1 points from ball 2 to ball 1 (repulsive)
            assert np.dot(c["fn"][0], c["normal"][0]) >= 0.0


def test_no_tension_option_clamps_dashpot():
    kw = dict(kn=1e5, ks=5e4, damping_normal=0.7)
    m_full, _ = two_balls(**kw)
    m_clamp, _ = two_balls(no_tension=True, **kw)
    tension = []
    for m in (m_full, m_clamp):
        m.dt = 2e-6
        lowest = 0.0
        for _ in range(4000):
            m.cycle(1)
            c = m.contacts()
            if len(c["overlap"]):
                lowest = min(lowest, float(np.dot(c["fn"][0], c["normal"][0])))
        tension.append(lowest)
    assert tension[0] < 0.0          # full dashpot pulls at the end of the impact
    assert tension[1] == 0.0


def incline(theta_deg, mu, steps=20000):
    """A ball with fixed rotation (a sliding block) on a plane inclined by theta."""
    th = math.radians(theta_deg)
    m = seepdem.Model(threads=1)
    r, g = 0.005, 9.81
    n = np.array([-math.sin(th), 0.0, math.cos(th)])
    m.add_wall("slope", [0, 0, 0], n)
    m.set_contact(LinearContact(kn=1e5, ks=1e5, friction=mu, damping_normal=0.3))
    mass = 2600 * 4 / 3 * math.pi * r**3
    overlap = mass * g * math.cos(th) / 1e5
    ids = m.add_balls([(r - overlap) * n], r, 2600)
    m.fix(ids, ["rx", "ry", "rz"])
    m.gravity = [0, 0, -g]
    m.dt = 2e-6
    m.local_damping = 0.0
    m.cycle(5000)   # let the normal contact settle
    x0 = m.balls.position[0].copy()
    v0 = m.balls.velocity[0].copy()
    m.cycle(steps)
    t = steps * m.dt
    tdir = np.array([math.cos(th), 0, math.sin(th)])   # up the slope
    s = float(np.dot(m.balls.position[0] - x0, tdir))
    return s, t, float(np.dot(v0, tdir)), g * (math.sin(th) - mu * math.cos(th))


@pytest.mark.parametrize("theta", [20.0, 25.0])
def test_incline_sticks_below_friction_angle(theta):
    mu = 0.5   # friction angle 26.57 degrees
    s, _, _, _ = incline(theta, mu)
    assert abs(s) < 1e-7      # only the elastic shear spring deflection


@pytest.mark.parametrize("theta", [28.0, 40.0])
def test_incline_slips_above_friction_angle(theta):
    mu = 0.5
    s, t, v0, a = incline(theta, mu)
    # down the slope with acceleration g (sin - mu cos)
    assert -s == pytest.approx(-v0 * t + 0.5 * a * t**2, rel=0.01)


def test_shear_spring_then_slip():
    """A ball pressed on a wall and dragged sideways: Fs = ks * displacement, capped at mu Fn."""
    kn, ks, mu = 1e5, 4e4, 0.4
    m = seepdem.Model(threads=1)
    m.add_wall("floor", [0, 0, 0], [0, 0, 1])
    m.set_contact(LinearContact(kn=kn, ks=ks, friction=mu))
    r, ov = 0.005, 1e-5
    ids = m.add_balls([[0, 0, r - ov]], r)
    m.fix(ids)                                 # velocity held: the ball is driven
    vx = 1e-3
    m.balls.velocity = [[vx, 0, 0]]
    m.dt = 1e-6
    limit = mu * kn * ov
    for k in range(1, 200):
        m.cycle(1)
        c = m.contacts()
        fs = -c["fs"][0, 0]
        expect = min(ks * vx * m.dt * k, limit)
        assert fs == pytest.approx(expect, rel=1e-9, abs=1e-15)
        assert np.linalg.norm(c["fn"][0]) == pytest.approx(kn * ov, rel=1e-9)


def test_shear_spring_rotates_with_the_contact():
    """A rigid rotation of a sheared pair adds no shear: the spring turns with the contact
    plane and keeps its magnitude."""
    m = seepdem.Model(threads=1)
    m.sort_interval = 0
    m.set_contact(LinearContact(kn=1e6, ks=1e6, friction=10.0))
    r = 0.005
    ids = m.add_balls([[0, 0, 0], [2 * r - 1e-5, 0, 0]], r)
    m.fix(ids)
    m.dt = 1e-6
    m.balls.velocity = [[0, 0, 0], [0, 1e-2, 0]]   # shear the pair
    m.cycle(10)
    f0 = np.linalg.norm(m.contacts()["fs"][0])
    assert f0 == pytest.approx(1e6 * 1e-2 * 1e-6 * 10, rel=1e-9)
    fs0 = m.contacts()["fs"][0].copy()
    w = 100.0
    angle = 0.0
    c_, s_ = np.cos(w * m.dt), np.sin(w * m.dt)
    for _ in range(8000):        # 0.8 rad in 8000 steps
        p = m.balls.position[1] - m.balls.position[0]
        p_next = np.array([c_ * p[0] - s_ * p[1], s_ * p[0] + c_ * p[1], 0.0])
        m.balls.velocity = np.array([[0, 0, 0], (p_next - p) / m.dt])   # the exact chord
        m.balls.angular_velocity = [[0, 0, w], [0, 0, w]]
        m.cycle(1)
        angle += w * m.dt
    c = m.contacts()
    fs = c["fs"][0]
    assert angle > 0.79
    # magnitude kept (the residual is the O((w dt)^2) chord error of the driven motion)
    assert np.linalg.norm(fs) == pytest.approx(f0, rel=1e-3)
    assert abs(np.dot(fs, c["normal"][0])) < 1e-9 * f0
    # and turned with the pair
    turned = np.arctan2(np.cross(fs0, fs)[2], np.dot(fs0, fs))
    assert turned == pytest.approx(angle, abs=1e-3)
