"""The automatic skin (``Model.skin = "auto"``): the skin of each build against its formula,
no contact ever missed while the skin shrinks and grows, and the same numbers every time."""
import pickle

import numpy as np
import pytest

import seepdem
from conftest import brute_pairs
from test_neighbor import engine_pairs, ordered_by_id


def loose(rng, n=1200, threads=2, skin="auto"):
    """Random centres (overlaps allowed), radii over a factor 10, contacts so soft that the
    motion is ballistic: the drift is whatever velocities the test gives."""
    rad = np.exp(rng.uniform(np.log(0.0008), np.log(0.008), n))
    pos = rng.uniform([0, 0, 0], [0.12, 0.08, 0.1], (n, 3))
    m = seepdem.Model(threads=threads, skin=skin)
    m.add_balls(pos, rad)
    m.set_contact(seepdem.LinearContact(kn=1e-9, ks=5e-10, friction=0.3))
    m.dt = 1e-5
    m.allow_large_timestep = True
    return m


def expected_skin(e, used, since):
    """Engine::optimal_skin spelt out: s* = sqrt(C q / e1), q = used / since the skin used per
    step, e1 the list's entries per ball beyond half its skin over half its skin, clamped."""
    n = e.size
    q = used / since
    e1 = max((e.num_pairs - e.pairs_near) / n, 1e-9) / (0.5 * e.skin)
    s = np.sqrt(e.skin_build_cost * q / e1)
    return min(max(s, e.skin_lo), e.skin_hi)


def test_start_and_bounds_follow_the_smallest_ball(rng):
    assert seepdem.Model().auto_skin               # the default
    assert not seepdem.Model(skin=1e-3).auto_skin
    m = loose(rng)
    rmin = float(m.balls.radius.min())
    assert m.auto_skin
    assert m.skin == pytest.approx(0.5 * rmin, rel=1e-15)
    assert m.skin_nominal == m.skin
    assert m.skin_bounds == pytest.approx((0.01 * rmin, rmin), rel=1e-15)
    # smaller balls added later lower both
    m.add_balls([[0.06, 0.04, 0.05]], 0.0002)
    assert m.skin_bounds == pytest.approx((0.002e-3, 0.2e-3), rel=1e-12)
    assert m.skin_nominal == pytest.approx(1e-4, rel=1e-12)
    # bounds given by hand stay
    m.skin_bounds = (1e-6, 5e-4)
    m.add_balls([[0.06, 0.04, 0.07]], 0.0001)
    assert m.skin_bounds == (1e-6, 5e-4)
    # a number makes the skin fixed again
    m.skin = 3e-4
    assert not m.auto_skin and m.skin == 3e-4


def test_build_counts_the_pairs_within_half_the_skin(rng):
    m = loose(rng)
    e = m._engine
    e.ensure_forces()
    pos, rad = ordered_by_id(m, m.balls.position), ordered_by_id(m, m.balls.radius)
    assert e.num_pairs == len(brute_pairs(pos, rad, m.skin))
    near = len(brute_pairs(pos, rad, 0.5 * m.skin))
    assert 100 < near < e.num_pairs
    assert e.pairs_near == near


def test_skin_of_a_list_against_the_formula(rng):
    m = loose(rng)
    e = m._engine
    e.ensure_forces()
    lo, hi = m.skin_bounds
    seen = set()
    for used, since in [(1e-9, 1000), (2e-7, 64), (1e-5, 10), (3e-4, 5), (1.0, 1)]:
        s = e.optimal_skin(used, since)
        assert s == pytest.approx(expected_skin(e, used, since), rel=1e-12)
        seen.add("lo" if s == lo else "hi" if s == hi else "between")
    assert seen == {"lo", "between", "hi"}


def test_skin_follows_the_drift_and_no_contact_is_missed(rng):
    """Slow balls: the skin shrinks below its start; fast ones: it grows to the largest; slow
    again: it shrinks back.  At every check the list holds every touching pair."""
    m = loose(rng)
    e = m._engine
    start = m.skin
    lo, hi = m.skin_bounds
    skins = []
    for speed in [1e-4, 1e-3, 0.3, 3.0, 1e-3]:
        m.balls.velocity = rng.normal(0.0, speed, (len(m.balls), 3))
        for _ in range(10):
            m.cycle(40)
            pos, rad = ordered_by_id(m, m.balls.position), ordered_by_id(m, m.balls.radius)
            assert brute_pairs(pos, rad, 0.0) <= engine_pairs(m)
            skins.append(m.skin)
            assert lo <= m.skin <= hi
    skins = np.array(skins)
    assert skins[:20].min() < 0.5 * start          # slow: smaller than the fixed default
    assert skins[30:40].max() == hi                # fast: the largest allowed
    assert skins[-1] < skins[39]                   # slow again: it shrinks back
    # a fresh build at the current skin equals brute force exactly
    m.invalidate()
    e.ensure_forces()
    pos, rad = ordered_by_id(m, m.balls.position), ordered_by_id(m, m.balls.radius)
    assert engine_pairs(m) == brute_pairs(pos, rad, m.skin)


def test_each_build_takes_the_skin_of_the_formula(rng):
    """Step by step: whenever a build happens in a cycle, the new skin equals optimal_skin of
    the old list for the skin it had used (2 x the largest displacement since its build) over
    its life."""
    m = loose(rng, n=600)
    e = m._engine
    m.balls.velocity = rng.normal(0.0, 0.01, (len(m.balls), 3))
    e.ensure_forces()
    checked = between = 0
    for _ in range(3000):
        ref = m.balls.position.copy()
        ids = m.balls.id.copy()
        at_build, old_skin = e.step_at_build, e.skin
        old = (e.num_pairs, e.pairs_near, e.size, e.skin_build_cost, e.skin_lo, e.skin_hi)
        if e.step == at_build:
            ref_build = (ids, ref)
        m.cycle(1)
        if e.step_at_build == e.step and e.step - 1 >= at_build:
            since = e.step - at_build
            bid, bpos = ref_build
            now = ordered_by_id(m, m.balls.position)
            moved = np.linalg.norm(now - bpos[np.argsort(bid)], axis=1).max()
            used_exact = 2.0 * moved
            # the engine adds the rounding bound of its float reference positions; the walls
            # are none here
            n, near, size, cost, slo, shi = old
            q_lo = used_exact / since
            e1 = max((n - near) / size, 1e-9) / (0.5 * old_skin)
            want = min(max(np.sqrt(cost * q_lo / e1), slo), shi)
            assert e.skin == pytest.approx(want, rel=1e-4)
            checked += 1
            between += slo < e.skin < shi
        if e.step_at_build == e.step:
            ref_build = (m.balls.id.copy(), m.balls.position.copy())
    assert checked >= 5 and between >= 3


def test_auto_skin_runs_are_the_same_every_time_and_after_a_restart(rng):
    pos = rng.uniform([0.004, 0.004, 0.004], [0.056, 0.056, 0.1], (300, 3))

    def make():
        m = seepdem.Model(threads=2, skin="auto")
        m.add_balls(pos, 0.0025, velocity=np.tile([0.0, 0.0, -0.5], (300, 1)))
        m.add_box_walls([0, 0, 0], [0.06, 0.06, 0.12])
        m.set_contact(seepdem.LinearContact(kn=2e4, ks=1e4, friction=0.5))
        m.gravity = [0, 0, -9.81]
        m.dt = 2e-5
        m.allow_large_timestep = True
        return m

    a, b = make(), make()
    a.cycle(1500)
    saved = pickle.dumps(a)
    a.cycle(1500)
    b.cycle(3000)
    assert a.stats()["builds"] > 10
    assert np.array_equal(a.balls.position, b.balls.position)
    assert np.array_equal(a.balls.force, b.balls.force)
    assert a.skin == b.skin
    r = pickle.loads(saved)
    assert r.auto_skin
    r.cycle(1500)
    assert np.array_equal(r.balls.position, a.balls.position)
    assert np.array_equal(r.balls.velocity, a.balls.velocity)
    assert r.skin == a.skin


def test_auto_and_fixed_skins_give_the_same_motion(rng):
    """The skin only decides which pairs are tested: a dense bed settles the same with the
    automatic skin as with a fixed one, to round-off (the order of the force sums)."""
    pos = rng.uniform([0.004, 0.004, 0.004], [0.056, 0.056, 0.05], (250, 3))

    def run(skin):
        m = seepdem.Model(threads=1, skin=skin)
        m.add_balls(pos, 0.002)
        m.add_box_walls([0, 0, 0], [0.06, 0.06, 0.12])
        m.set_contact(seepdem.LinearContact(kn=1e4, ks=5e3, friction=0.5))
        m.gravity = [0, 0, -9.81]
        m.dt = 2e-5
        m.allow_large_timestep = True
        m.cycle(400)
        return m

    a, f = run("auto"), run(1e-3)
    assert a.skin != f.skin
    pa, pf = ordered_by_id(a, a.balls.position), ordered_by_id(f, f.balls.position)
    va, vf = ordered_by_id(a, a.balls.velocity), ordered_by_id(f, f.balls.velocity)
    assert np.abs(pa - pf).max() < 1e-12
    assert np.abs(va - vf).max() < 1e-9


def test_bad_skins_are_refused(rng):
    with pytest.raises(ValueError, match=r"skin = 'fast'.*'auto'"):
        seepdem.Model(skin="fast")
    m = seepdem.Model(skin="auto")
    with pytest.raises(ValueError, match=r"skin_bounds = \(0.001, 0.0001\)"):
        m.skin_bounds = (1e-3, 1e-4)
    with pytest.raises(ValueError, match=r"skin_bounds\[0\] = -1"):
        m.skin_bounds = (-1, 1e-4)
    with pytest.raises(TypeError, match="skin_bounds"):
        m.skin_bounds = 1e-4
