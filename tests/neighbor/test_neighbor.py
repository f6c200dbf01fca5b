"""Neighbour search against O(N^2) brute force on polydisperse sets (radius ratio 10)."""
import numpy as np
import pytest

import seepdem
from conftest import brute_pairs


def engine_pairs(model):
    """Neighbour pairs as a set of (id, id) with the smaller id first."""
    i, j = model._engine.neighbor_pairs()
    ids = model.balls.id
    a, b = ids[i], ids[j]
    return set(zip(np.minimum(a, b).tolist(), np.maximum(a, b).tolist()))


def ordered_by_id(model, arr):
    order = np.argsort(model.balls.id)
    return np.asarray(arr)[order]


def build(rng, n=1500, threads=2):
    """Uniform random centres (overlaps allowed: the search must not care), radii log-uniform
    over a factor 10; contacts so soft that the motion is ballistic."""
    rad = np.exp(rng.uniform(np.log(0.0008), np.log(0.008), n))
    pos = rng.uniform([0, 0, 0], [0.12, 0.08, 0.1], (n, 3))
    m = seepdem.Model(threads=threads, skin=0.0007)
    m.add_balls(pos, rad)
    m.set_contact(seepdem.LinearContact(kn=1e-9, ks=5e-10, friction=0.3))
    return m


def test_radius_ratio_is_ten(rng):
    m = build(rng)
    r = m.balls.radius
    assert r.max() / r.min() > 8.0


@pytest.mark.parametrize("threads", [1, 2])
def test_pairs_equal_brute_force(rng, threads):
    m = build(rng, threads=threads)
    m._engine.ensure_forces()
    expect = brute_pairs(ordered_by_id(m, m.balls.position), ordered_by_id(m, m.balls.radius), m.skin)
    got = engine_pairs(m)
    assert len(expect) > 500
    assert got == expect


@pytest.mark.parametrize("skin", [1e-6, 0.0007, 0.01])
@pytest.mark.parametrize("length", [0.12, 40.0])
def test_pairs_equal_brute_force_for_any_skin_and_cell_size(rng, skin, length):
    """Each ball looks only into the cells of a level within its reach (its radius + the level's
    largest + the skin): from a sliver of the skin to more than the largest diameter, and in a
    long sparse domain whose cells the per-level cap widens far beyond 2 r_max + skin."""
    n = 1500
    rad = np.exp(rng.uniform(np.log(0.0008), np.log(0.008), n))
    pos = rng.uniform([0, 0, 0], [length, 0.08, 0.1], (n, 3))
    if length > 1.0:   # clusters along the length, so that the sparse domain still has pairs
        pos[:, 0] = rng.integers(0, 40, n) * (length / 40) + rng.uniform(0, 0.03, n)
        pos[:, 1:] *= 0.5
    m = seepdem.Model(threads=2, skin=skin)
    m.add_balls(pos, rad)
    m.set_contact(seepdem.LinearContact(kn=1e-9, ks=5e-10, friction=0.3))
    m._engine.ensure_forces()
    expect = brute_pairs(ordered_by_id(m, m.balls.position), ordered_by_id(m, m.balls.radius), m.skin)
    got = engine_pairs(m)
    assert len(expect) > 300
    assert got == expect


def test_no_duplicate_pairs(rng):
    m = build(rng)
    i, j = m._engine.neighbor_pairs()
    keys = np.minimum(i, j) * 10**7 + np.maximum(i, j)
    assert len(np.unique(keys)) == len(keys)
    assert np.all(i != j)


def test_after_motion_across_cells(rng):
    m = build(rng)
    m.dt = 1e-5
    # random velocities: every ball travels several of its own diameters
    m.balls.velocity = rng.normal(0.0, 1.0, (len(m.balls), 3))
    m.allow_large_timestep = True
    builds0 = m._engine.builds
    for _ in range(20):
        m.cycle(50)
        # every pair in contact now must be in the list
        pos, rad = ordered_by_id(m, m.balls.position), ordered_by_id(m, m.balls.radius)
        touching = brute_pairs(pos, rad, 0.0)
        assert touching <= engine_pairs(m)
    assert m._engine.builds > builds0 + 5
    # a fresh build equals brute force exactly
    m.invalidate()
    m._engine.ensure_forces()
    pos, rad = ordered_by_id(m, m.balls.position), ordered_by_id(m, m.balls.radius)
    assert engine_pairs(m) == brute_pairs(pos, rad, m.skin)


def test_after_sort_and_delete(rng):
    m = build(rng)
    m._engine.sort_now()
    pos, rad = ordered_by_id(m, m.balls.position), ordered_by_id(m, m.balls.radius)
    assert engine_pairs(m) == brute_pairs(pos, rad, m.skin)
    # the sort changed the order
    assert not np.all(np.diff(m.balls.id) > 0)
    gone = rng.choice(m.balls.id, size=150, replace=False)
    m.delete_balls(gone)
    assert len(m.balls) == 1350
    assert not set(gone.tolist()) & set(m.balls.id.tolist())
    ids = np.sort(m.balls.id)
    pos, rad = ordered_by_id(m, m.balls.position), ordered_by_id(m, m.balls.radius)
    expect = {(ids[a], ids[b]) for a, b in brute_pairs(pos, rad, m.skin)}
    assert engine_pairs(m) == expect


@pytest.mark.parametrize("threads", [2, 3])
def test_sort_puts_a_slab_per_thread(rng, threads):
    """With several threads the spatial sort orders the balls by slab first: `threads` slabs of
    equal counts across the longest extent (x here), each a contiguous run of the order, so the
    threads' blocks meet at planes; within a slab, the cells' Morton order (not the coordinate)."""
    m = build(rng, threads=threads)
    m._engine.sort_now()
    x = m.balls.position[:, 0]
    n = len(x)
    rank = np.argsort(np.argsort(x, kind="stable"), kind="stable")   # (no ties: uniform random)
    for q in range(threads):
        run = slice(n * q // threads, n * (q + 1) // threads)
        assert sorted(rank[run]) == list(range(run.start, run.stop))   # the q-th slab, whole
        assert not np.all(np.diff(x[run]) >= 0)                          # not sorted by x inside
    # one thread: the plain Morton order, whose first half is not the lower half in x
    m1 = build(rng, threads=1)
    m1._engine.sort_now()
    x1 = m1.balls.position[:, 0]
    assert x1[: n // 2].max() > np.sort(x1)[n // 2]


def test_wall_candidates(rng):
    m = build(rng, n=400)
    m.add_box_walls([0, 0, 0], [0.12, 0.08, 0.1])
    m._engine.ensure_forces()
    pos, rad = m.balls.position, m.balls.radius
    lo, hi = np.array([0, 0, 0]), np.array([0.12, 0.08, 0.1])
    gap = np.minimum(pos - lo, hi - pos) - rad[:, None]
    expect = int(np.sum(gap < m.skin))
    assert m._engine.num_wall_candidates == expect
