"""Contact history survives neighbour rebuilds, spatial sorting and deletions exactly."""
import numpy as np
import pytest

import seepdem
from seepdem import LinearContact


def sheared_pairs(sort_interval=0, threads=2):
    """Pairs of touching balls sheared at constant rate, plus loose balls that fly around
    (they force neighbour rebuilds and sorts while the pairs keep their springs)."""
    rng = np.random.default_rng(3)
    m = seepdem.Model(threads=threads, skin=2e-4)
    m.sort_interval = sort_interval
    r = 0.002
    pairs = []
    for k in range(20):
        base = np.array([0.01 * k, 0.0, 0.0])
        ids = m.add_balls([base, base + [0, 0, 2 * r - 2e-5]], r)
        pairs.append(ids)
    pairs = np.array(pairs)
    loose = m.add_balls(rng.uniform([0, 0.02, 0], [0.2, 0.1, 0.1], (200, 3)), 0.0005)
    m.set_contact(LinearContact(kn=1e6, ks=5e5, friction=0.5))
    m.fix(pairs.ravel())
    m.dt = 1e-6
    vel = np.zeros((len(m.balls), 3))
    order = np.argsort(m.balls.id)
    idx_top = m.index_of(pairs[:, 1])
    vel[idx_top, 0] = 1e-3                       # shear the top ball of each pair
    vel[m.index_of(loose)] = rng.normal(0, 2.0, (200, 3))
    m.balls.velocity = vel
    m.allow_large_timestep = True
    return m, pairs, loose


def shear_by_pair(m, pairs):
    c = m.contacts()
    out = {}
    for a, b, fs in zip(c["id1"], c["id2"], c["fs"]):
        key = (min(a, b), max(a, b))
        out[key] = fs if a < b else -fs
    return np.array([out[(p[0], p[1])] for p in pairs])


def test_spring_survives_rebuilds_and_sorts():
    ref, pairs, _ = sheared_pairs(sort_interval=0)
    srt, _, _ = sheared_pairs(sort_interval=1)
    for k in range(10):
        ref.cycle(100)
        srt.cycle(100)
    assert ref._engine.builds > 10
    fs_ref = shear_by_pair(ref, pairs)
    fs_srt = shear_by_pair(srt, pairs)
    # the analytic spring: ks * v * t (below the slip limit)
    expect = 5e5 * 1e-3 * ref.time
    assert np.allclose(np.abs(fs_ref[:, 0]), expect, rtol=1e-6)
    assert np.array_equal(fs_ref, fs_srt)


def test_spring_survives_explicit_sort_and_deletion():
    m, pairs, loose = sheared_pairs()
    m.cycle(200)
    before = shear_by_pair(m, pairs)
    m._engine.sort_now()
    assert np.array_equal(shear_by_pair(m, pairs), before)
    m.delete_balls(loose[::2])
    m.delete_balls(pairs[3])                 # one whole pair goes
    keep = np.delete(pairs, 3, axis=0)
    assert np.array_equal(shear_by_pair(m, keep), np.delete(before, 3, axis=0))
    m.cycle(100)
    expect = 5e5 * 1e-3 * m.time
    assert np.allclose(np.abs(shear_by_pair(m, keep)[:, 0]), expect, rtol=1e-6)


def test_adding_balls_keeps_history():
    m, pairs, _ = sheared_pairs()
    m.cycle(150)
    before = shear_by_pair(m, pairs)
    m.add_balls([[0.5, 0.5, 0.5]], 0.001)
    assert np.array_equal(shear_by_pair(m, pairs), before)


def lattice_in_motion(threads):
    """A jittered lattice of touching balls at random velocities: in every step contacts start
    and end in every thread's block."""
    rng = np.random.default_rng(11)
    r = 0.001
    g = np.stack(np.meshgrid(*[np.arange(12)] * 3, indexing="ij"), -1).reshape(-1, 3) * (2 * r - 1e-5)
    m = seepdem.Model(threads=threads, skin=2e-4)
    m.add_balls(g + rng.uniform(-2e-5, 2e-5, g.shape), r)
    m.set_contact(LinearContact(kn=1e5, ks=5e4, friction=0.5))
    m.balls.velocity = rng.normal(0, 0.2, g.shape)
    m.dt = 2e-6
    return m


def springs(m):
    c = m.contacts()
    key = np.minimum(c["id1"], c["id2"]) * 10**6 + np.maximum(c["id1"], c["id2"])
    sign = np.where(c["id1"] < c["id2"], 1.0, -1.0)[:, None]
    order = np.argsort(key)
    return key[order], (sign * c["fs"])[order]


def test_records_of_first_touches_and_separations_merge_in_place_across_threads():
    """The force pass's per-thread lists of new and ended contacts are merged into the history
    in place (no concatenated copy): with three threads every record lands where one thread
    puts it, step after step, while contacts start and end."""
    one, three = lattice_in_motion(1), lattice_in_motion(3)
    changed = 0
    last = None
    for step in range(10):
        one.cycle(1)
        three.cycle(1)
        k1, f1 = springs(one)
        k3, f3 = springs(three)
        assert np.array_equal(k1, k3), step
        assert np.allclose(f3, f1, rtol=1e-9, atol=1e-12 * np.abs(f1).max()), step
        if last is not None:
            changed += len(np.setxor1d(last, k1))
        last = k1
    assert changed > 1000         # contacts did start and end in the steps compared
    assert np.abs(f1).max() > 0   # ... with shear springs to carry
