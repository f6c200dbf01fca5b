"""Integration, energy, body forces, fixing and determinism."""
import math

import numpy as np
import pytest

import seepdem
from seepdem import LinearContact


def dense_elastic(threads=2, seed=11):
    """A compressed random packing in a box, frictionless and undamped."""
    rng = np.random.default_rng(seed)
    n_side = 8
    r0 = 0.002
    g = (np.arange(n_side) + 0.5) * 2 * r0
    pos = np.array([[x, y, z] for x in g for y in g for z in g]) + rng.uniform(-2e-4, 2e-4, (n_side**3, 3))
    rad = r0 * rng.uniform(0.99, 1.03, len(pos))     # overlapping: the assembly is pre-stressed
    m = seepdem.Model(threads=threads)
    m.add_balls(pos, rad, 2600.0, velocity=rng.normal(0, 0.05, (len(pos), 3)))
    L = n_side * 2 * r0
    m.add_box_walls([0, 0, 0], [L, L, L])
    m.set_contact(LinearContact(kn=1e5, ks=5e4, friction=0.0))
    return m


def energy_now(m):
    """Total energy at the positions' time t.  After a cycle the velocities are v(t - dt/2)
    (leapfrog); one more cycle gives v(t + dt/2), and their mean is v(t)."""
    strain = m.strain_energy()
    v_prev = m.balls.velocity.copy()
    sort = m.sort_interval
    m.sort_interval = 0                    # keep the order for the average
    m.cycle(1)
    m.sort_interval = sort
    v = 0.5 * (v_prev + m.balls.velocity)
    return 0.5 * float(np.sum(m.balls.mass[:, None] * v**2)) + strain


def test_energy_drift_undamped_dense_assembly():
    m = dense_elastic()
    m.dt = 0.1 * m.critical_timestep()
    energies = []
    for k in range(100):
        m.cycle(999)
        energies.append(energy_now(m))
    e = np.array(energies)
    assert m.step == 100000
    assert len(m.contacts()["overlap"]) > 500        # it is dense
    # drift: the linear trend over the run (the leapfrog's bounded O(dt^2) oscillation of
    # the measured energy, about 1e-4 here, is not drift)
    k = np.arange(len(e))
    slope = np.polyfit(k, e / e[0], 1)[0]
    assert abs(slope * (len(e) - 1)) < 1e-3
    assert np.max(np.abs(e / e[0] - 1.0)) < 1e-3


def test_free_fall_with_body_force():
    m = seepdem.Model(threads=1)
    m.set_contact(LinearContact(kn=1e5, ks=5e4))
    a = m.add_balls([[0, 0, 0]], 0.01, group="small")
    b = m.add_balls([[1, 0, 0]], 0.01, group="big")
    m.gravity = [0, 0, -9.81]
    m.set_body_force("small", [2.0, 0, 0])
    m.dt = 1e-4
    m.cycle(1000)
    t = m.time
    x = m.balls.position[m.index_of([a[0], b[0]])]
    # leapfrog is exact for constant acceleration up to the half-step offset: x = a t^2/2 + a dt t/2
    assert x[0, 0] == pytest.approx(0.5 * 2.0 * t * (t + m.dt), rel=1e-9)
    assert x[0, 2] == pytest.approx(-0.5 * 9.81 * t * (t + m.dt), rel=1e-9)
    assert x[1, 0] == pytest.approx(1.0, abs=1e-15)


def test_applied_force():
    m = seepdem.Model(threads=1)
    m.set_contact(LinearContact(kn=1e5, ks=5e4))
    ids = m.add_balls([[0, 0, 0], [1, 0, 0]], 0.01)
    f = np.zeros((2, 3))
    f[m.index_of(ids[1]), 1] = 0.5
    m.balls.applied_force = f
    m.dt = 1e-4
    m.cycle(100)
    mass = m.balls.mass[0]
    v = m.balls.velocity[m.index_of(ids)]
    assert v[1, 1] == pytest.approx(0.5 / mass * m.time, rel=1e-12)
    assert v[0, 1] == 0.0


def test_fixed_ball_keeps_velocity_and_free_releases():
    m = seepdem.Model(threads=1)
    m.set_contact(LinearContact(kn=1e5, ks=5e4))
    ids = m.add_balls([[0, 0, 0]], 0.01, velocity=[[0.1, 0, 0]])
    m.gravity = [0, 0, -9.81]
    m.fix(ids, ["z"])
    m.dt = 1e-4
    m.cycle(100)
    assert m.balls.velocity[0].tolist() == [0.1, 0.0, 0.0]
    assert m.balls.position[0, 0] == pytest.approx(0.1 * 100 * 1e-4, rel=1e-12)
    m.free(ids, ["z"])
    m.cycle(10)
    assert m.balls.velocity[0, 2] == pytest.approx(-9.81 * 10 * 1e-4, rel=1e-12)


def test_local_damping_formula():
    """One step of a ball under gravity: the force is reduced by alpha |F| against v."""
    m = seepdem.Model(threads=1)
    m.set_contact(LinearContact(kn=1e5, ks=5e4))
    m.add_balls([[0, 0, 0]], 0.01, velocity=[[0, 0, -1.0]])
    m.gravity = [0, 0, -9.81]
    m.local_damping = 0.7
    m.dt = 1e-4
    m.cycle(1)
    # F = -m g, v < 0 (same sign): F_d = +0.7 m g, net acceleration -0.3 g
    assert m.balls.velocity[0, 2] == pytest.approx(-1.0 - 0.3 * 9.81 * 1e-4, rel=1e-12)


@pytest.mark.parametrize("fixed", [False, True])
def test_forces_after_cycles_are_those_of_the_state_reached(fixed):
    """The law of motion zeroes the force arrays it has used, and the step's force pass adds onto
    them: after cycles (with a spatial sort and neighbour rebuilds among them) the forces must be
    those of a fresh evaluation of the state, not sums over steps; with a fixed ball the update
    takes the per-ball path."""
    m = dense_elastic(threads=2)
    m.set_contact(LinearContact(kn=1e5, ks=5e4, friction=0.5))    # shear forces: moments
    m.dt = 0.2 * m.critical_timestep()
    m.gravity = [0, 0, -9.81]
    m.local_damping = 0.3
    m.sort_interval = 2
    if fixed:
        m.fix(m.balls.id[:5], ["x", "z"])
    builds = m.stats()["builds"]
    for _ in range(4):
        m.cycle(200)
        f, t = m.balls.force.copy(), m.balls.torque.copy()
        m.invalidate()                      # rebuild and re-evaluate the same state
        np.testing.assert_allclose(m.balls.force, f, rtol=1e-9, atol=1e-9 * np.abs(f).max())
        np.testing.assert_allclose(m.balls.torque, t, rtol=1e-9, atol=1e-9 * np.abs(t).max())
        assert np.abs(f).max() > 10 * 9.81 * m.balls.mass.max()    # contact forces, not just weight
        assert np.count_nonzero(t) > len(t)
    assert m.stats()["builds"] > builds


@pytest.mark.parametrize("alpha", [0.0, 0.7])
@pytest.mark.parametrize("threads", [1, 2])
def test_law_of_motion_of_every_ball_against_the_formula(threads, alpha):
    """The blocked (vectorised) update of the balls, one step from a known state, against
    v' = v + (F - alpha |F| sign v) / m dt, w' = w + (T - alpha |T| sign w) / I dt, x' = x + v' dt,
    component by component: balls in several blocks of the update and a part block, velocities
    of both signs, torques from contacts, two groups, one of them with two densities (masses
    stored per ball)."""
    rng = np.random.default_rng(5)
    m = seepdem.Model(threads=threads)
    m.set_contact(LinearContact(kn=1e5, ks=5e4, friction=0.5))
    n = 203
    pos = rng.uniform(0, 0.03, (n, 3))
    rad = rng.uniform(0.001, 0.002, n)
    m.add_balls(pos[:120], rad[:120], density=np.where(np.arange(120) % 2 == 0, 2600.0, 1800.0), group="a",
                velocity=rng.normal(0, 0.05, (120, 3)))
    m.add_balls(pos[120:], rad[120:], density=3000.0, group="b", velocity=rng.normal(0, 0.05, (n - 120, 3)))
    m.balls.angular_velocity = rng.normal(0, 20.0, (n, 3))
    m.gravity = [0, 0, -9.81]
    m.local_damping = alpha
    m.dt = 1e-6
    m.sort_interval = 0          # keep the order between the two reads
    for _ in range(3):
        m.cycle(1)
        x, v, w = m.balls.position.copy(), m.balls.velocity.copy(), m.balls.angular_velocity.copy()
        f, t = m.balls.force.copy(), m.balls.torque.copy()
        mass, inertia = m.balls.mass, m.balls.inertia
        assert np.count_nonzero(t) > 30 and (v > 0).any() and (v < 0).any()
        m.cycle(1)
        v1 = v + (f - alpha * np.abs(f) * np.sign(v)) / mass[:, None] * m.dt
        w1 = w + (t - alpha * np.abs(t) * np.sign(w)) / inertia[:, None] * m.dt
        np.testing.assert_allclose(m.balls.velocity, v1, rtol=1e-13, atol=1e-18)
        np.testing.assert_allclose(m.balls.angular_velocity, w1, rtol=1e-13, atol=1e-15)
        np.testing.assert_allclose(m.balls.position, x + m.balls.velocity * m.dt, rtol=1e-14, atol=1e-19)


@pytest.mark.parametrize("threads", [1, 2])
def test_bit_identical_reruns(threads):
    runs = []
    for _ in range(2):
        m = dense_elastic(threads=threads)
        m.set_contact(LinearContact(kn=1e5, ks=5e4, friction=0.5, damping_normal=0.1))
        m.gravity = [0, 0, -9.81]
        m.dt = 0.2 * m.critical_timestep()
        m.cycle(3000)
        order = np.argsort(m.balls.id)
        runs.append((m.balls.position[order].copy(), m.balls.velocity[order].copy(),
                     m.balls.angular_velocity[order].copy()))
    for a, b in zip(*runs):
        assert np.array_equal(a, b)


def test_thread_counts_agree_to_round_off():
    out = []
    for threads in (1, 2):
        m = dense_elastic(threads=threads)
        m.dt = 0.2 * m.critical_timestep()
        m.cycle(500)
        out.append(m.balls.position[np.argsort(m.balls.id)].copy())
    assert np.allclose(out[0], out[1], rtol=0, atol=1e-9)


@pytest.mark.parametrize("threads", [1, 2])
def test_the_force_pass_wait_timer(threads):
    """stats()["force_wait"]: the threads' time at the force pass's barrier, summed over the
    threads; none with one thread, and with two at most both threads' share of the pass.
    stats()["force_wait_thread"]: the same by thread (a list, empty with one thread)."""
    m = dense_elastic(threads=threads)
    m.dt = 0.2 * m.critical_timestep()
    s0 = m.stats()
    m.cycle(200)
    s1 = m.stats()
    wait, force = s1["force_wait"] - s0["force_wait"], s1["force"] - s0["force"]
    assert force > 0.0
    if threads == 1:
        assert wait == 0.0
        assert s1["force_wait_thread"] == []
    else:
        assert 0.0 <= wait <= threads * force
        # by thread: each at most the pass, and together the whole wait
        by = [b - a for a, b in zip(s0["force_wait_thread"] or [0.0] * threads, s1["force_wait_thread"])]
        assert len(s1["force_wait_thread"]) == threads
        assert all(0.0 <= b <= force for b in by)
        assert sum(by) == pytest.approx(wait, rel=1e-9, abs=1e-12)


@pytest.mark.parametrize("threads", [1, 2])
def test_the_force_pass_walls_timer(threads):
    """stats()["force_walls"]: the threads' time on their ball-wall candidates in the force
    pass, summed over the threads (a part of the pass: with the box's walls more than none, at
    most every thread's share of it); stats()["force_walls_thread"]: the same by thread."""
    m = dense_elastic(threads=threads)
    m.dt = 0.2 * m.critical_timestep()
    s0 = m.stats()
    m.cycle(200)
    s1 = m.stats()
    assert s1["wall_candidates"] > 0
    walls, force = s1["force_walls"] - s0["force_walls"], s1["force"] - s0["force"]
    assert 0.0 < walls <= threads * force
    by = [b - a for a, b in zip(s0["force_walls_thread"] or [0.0] * threads, s1["force_walls_thread"])]
    assert len(s1["force_walls_thread"]) == threads
    assert all(0.0 <= b <= force for b in by)
    assert sum(by) == pytest.approx(walls, rel=1e-9, abs=1e-12)


def test_critical_timestep_single_contact():
    m = seepdem.Model(threads=1)
    m.add_wall("floor", [0, 0, 0], [0, 0, 1])
    m.set_contact(LinearContact(kn=1e5, ks=5e4))
    m.add_balls([[0, 0, 0.00999]], 0.01)
    mass = m.balls.mass[0]
    inertia = 0.4 * mass * 0.01**2
    arm = 0.01 - 0.5e-5
    expect = min(math.sqrt(mass / 1e5), math.sqrt(inertia / (5e4 * arm**2)))
    assert m.critical_timestep() == pytest.approx(expect, rel=1e-12)
    # with a dashpot the stiffness is raised by 1 / (sqrt(1 + b^2) - b)^2
    m.set_contact(LinearContact(kn=1e5, ks=5e4, damping_normal=0.5, damping_shear=0.5))
    f = (math.sqrt(1 + 0.25) - 0.5) ** 2
    assert m.critical_timestep() == pytest.approx(expect * math.sqrt(f), rel=1e-12)


def test_timestep_above_critical_is_refused():
    m = seepdem.Model(threads=1)
    m.set_contact(LinearContact(kn=1e5, ks=5e4))
    m.add_balls([[0, 0, 0], [0.0199, 0, 0]], 0.01)
    m.dt = 2 * m.critical_timestep()
    with pytest.raises(ValueError, match="exceeds the critical time step"):
        m.cycle(1)
    m.allow_large_timestep = True
    m.cycle(1)
