"""Contact history is held only by touching pairs (records in neighbour-entry order, given on
first touch and dropped on separation): a pair that separates and touches again starts from a
fresh spring, the records are exactly the touching pairs, and the bookkeeping is
deterministic and independent of the thread count."""
import numpy as np
import pytest

import seepdem
from seepdem import LinearContact

R = 0.002
KS = 5e5
VT = 1e-3          # tangential speed of the moving ball [m/s]
DT = 1e-6


def two_balls(threads=1):
    """Ball 0 fixed at the origin, ball 1 just touching it from above; both with held
    velocities (set through `move`)."""
    m = seepdem.Model(threads=threads, skin=2e-4)
    ids = m.add_balls([[0.0, 0.0, 0.0], [0.0, 0.0, 2 * R - 1e-5]], R)
    m.set_contact(LinearContact(kn=1e6, ks=KS, friction=0.5))
    m.fix(ids)
    m.dt = DT
    m.allow_large_timestep = True
    return m, ids


def move(m, ids, vz):
    v = np.zeros((2, 3))
    v[m.index_of(ids[1])] = [VT, 0.0, vz]
    m.balls.velocity = v


def shear(m):
    c = m.contacts()
    sel = c["i2"] >= 0
    return c["fs"][sel], c["overlap"][sel]


def test_retouch_starts_from_a_fresh_spring():
    m, ids = two_balls()
    move(m, ids, 0.0)
    m.cycle(200)
    fs, ov = shear(m)
    assert len(fs) == 1 and m._engine.num_history_records == 1
    np.testing.assert_allclose(abs(fs[0, 0]), KS * VT * 200 * DT, rtol=1e-3)
    # separate: the record goes with the contact
    move(m, ids, 0.05)
    m.cycle(400)
    assert len(shear(m)[0]) == 0
    assert m._engine.num_history_records == 0
    # come back: count the steps in contact; the spring knows only those
    move(m, ids, -0.05)
    touching = 0
    for _ in range(600):
        m.cycle(1)
        touching += len(shear(m)[0])
    assert touching > 100
    move(m, ids, 0.0)
    m.cycle(50)
    touching += 50
    fs, _ = shear(m)
    assert len(fs) == 1 and m._engine.num_history_records == 1
    # the spring grows by ks vt dt per step in contact (the step that touches first
    # evaluates it once already), and holds nothing of the first contact
    np.testing.assert_allclose(abs(fs[0, 0]), KS * VT * touching * DT, rtol=2e-2)


def gas(threads, seed=5, n=400):
    """Balls of two sizes bouncing in a box under gravity: contacts start and end all the
    time, across rebuilds, sorts and thread blocks."""
    rng = np.random.default_rng(seed)
    m = seepdem.Model(threads=threads, skin=2e-4)
    m.sort_interval = 3
    r = np.where(rng.random(n) < 0.3, 0.002, 0.001)
    m.add_balls(rng.uniform([0.003] * 3, [0.037, 0.037, 0.037], (n, 3)), r)
    m.add_box_walls((0, 0, 0), (0.04, 0.04, 0.04))
    m.set_contact(LinearContact(kn=1e5, ks=5e4, friction=0.3, damping_normal=0.1))
    m.gravity = (0.0, 0.0, -9.81)
    m.balls.velocity = rng.normal(0.0, 0.3, (n, 3))
    m.dt = 2e-6
    m.allow_large_timestep = True
    return m


def by_id(m, name):
    return np.array(getattr(m.balls, name)[m.index_of(np.arange(len(m.balls)))])


def test_records_are_the_touching_pairs_and_deterministic():
    runs = {}
    for key, threads in (("a", 2), ("b", 2), ("one", 1), ("three", 3)):
        m = gas(threads)
        counts = []
        for _ in range(12):
            m.cycle(250)
            c = m.contacts()
            bb = c["i2"] >= 0
            # every touching pair with a spring has a record, and nothing else has one
            held = int(np.sum(bb & (np.linalg.norm(c["fs"], axis=1) > 0)))
            assert m._engine.num_history_records == held
            counts.append(held)
        assert m._engine.builds > 5 and max(counts) > 20
        runs[key] = (by_id(m, "position"), by_id(m, "velocity"), counts)
    # the same thread count gives the same numbers, bit for bit
    assert np.array_equal(runs["a"][0], runs["b"][0]) and np.array_equal(runs["a"][1], runs["b"][1])
    assert runs["a"][2] == runs["b"][2]


def test_restart_with_records_in_flight():
    m = gas(2)
    m.cycle(700)
    blob = m._engine.save_state()
    m.cycle(300)
    ref = by_id(m, "position")
    m2 = gas(2)
    m2._engine.load_state(blob)
    m2.cycle(300)
    assert np.array_equal(by_id(m2, "position"), ref)


def jammed_lattice(threads, normal, tangential, rolling=None, seed=2):
    """A cubic lattice of overlapping balls (about six contacts each, every one a first touch at
    the first step), half of them moving and half held at rest: between two resting balls
    the shear spring stays at zero."""
    rng = np.random.default_rng(seed)
    k = 12
    g = np.stack(np.meshgrid(*[np.arange(k)] * 3, indexing="ij"), -1).reshape(-1, 3).astype(float)
    pos = 0.004 + 0.0039 * g + rng.uniform(-1e-5, 1e-5, g.shape)
    m = seepdem.Model(threads=threads, skin=2e-4)
    ids = m.add_balls(pos, 0.002)
    m.set_contact(seepdem.ContactModel(normal=normal, tangential=tangential, rolling=rolling))
    rest = rng.random(len(pos)) < 0.5
    v = rng.normal(0.0, 0.01, (len(pos), 3))
    v[rest] = 0.0
    m.balls.velocity = v
    m.fix(ids[rest])
    m.dt = 1e-7
    m.allow_large_timestep = True
    return m


def history_blob(m):
    """The engine state without its profiling timers (wall-clock seconds)."""
    blob = bytearray(m._engine.save_state())
    s = m.stats()
    timers = np.array([s["build"], s["force"], s["integrate"]]).tobytes()
    at = blob.find(timers)
    assert at >= 0
    blob[at:at + len(timers)] = bytes(len(timers))
    return bytes(blob)


def test_records_made_in_place_before_a_first_step_change_nothing():
    """After add_balls every contact is a first touch; from Engine.premake_from of them the
    first step makes their records in place beforehand (for the peak memory) and drops those it
    leaves at zero: the forces, the records and the whole state are those of the usual path."""
    models = [(seepdem.Linear(kn=1e6, ks=5e5), seepdem.LinearSpring(0.5), None),
              (seepdem.Linear(kn=1e6, ks=5e5), seepdem.LinearSpring(0.5), seepdem.RRLinear(0.3)),
              (seepdem.Hertz(young=1e8, poisson=0.25), seepdem.Mindlin(0.5), None)]
    for normal, tangential, rolling in models:
        for threads in (1, 2):
            runs = []
            for premake_from in (1, 10**12):
                m = jammed_lattice(threads, normal, tangential, rolling)
                m._engine.premake_from = premake_from
                m.cycle(1)
                first = (m._engine.num_history_records, history_blob(m), m.balls.force.copy())
                m.cycle(30)
                runs.append((m._engine.records_premade, first, history_blob(m), m.balls.torque.copy()))
            (made, first_a, blob_a, torque_a), (none, first_b, blob_b, torque_b) = runs
            n_contacts = int(np.sum(m.contacts()["i2"] >= 0))
            assert made > 0.9 * n_contacts and none == 0
            # a quarter of the contacts are between resting balls: their records went again
            assert 0.6 * made < first_a[0] < 0.9 * made
            assert first_a[0] == first_b[0] and np.array_equal(first_a[2], first_b[2])
            assert first_a[1] == first_b[1]
            assert blob_a == blob_b and np.array_equal(torque_a, torque_b)


def test_history_carried_in_place_equals_a_second_array():
    """Rebuilds that keep the balls' order lay the records out anew inside the old history
    array; sorts, deletions and rows that change owner are among the rebuilds here: the whole
    state equals that of rebuilds that always fill a second array."""
    blobs = []
    for in_place in (True, False):
        m = gas(2)
        m.sort_interval = 4
        m._engine.carry_in_place = in_place
        builds, records = [], []
        for k in range(6):
            m.cycle(200)
            builds.append(m._engine.builds)
            records.append(m._engine.num_history_records)
            if k == 2:
                m.delete_balls(m.balls.id[::9].copy())
            if k == 3:   # new balls (smaller than any: the size levels move, rows change owner)
                m.add_balls([[0.02, 0.02, 0.035], [0.025, 0.02, 0.035]], 0.0006)
        assert builds[-1] > 20 and max(records) > 20 and records[-1] > 0
        blobs.append(history_blob(m))
    assert blobs[0] == blobs[1]


@pytest.mark.parametrize("threads", [2, 3])
def test_records_merged_by_block_are_those_of_one_merge(threads):
    """With several threads each merges the separations and first touches of its own block
    (the blocks' ends through a stage): the records, their order and the run are those of the
    one merge of all the threads' lists."""
    runs = []
    for by_block in (True, False):
        m = gas(threads)
        m._engine.block_merge = by_block
        blobs = []
        for _ in range(6):
            m.cycle(150)
            blobs.append((m._engine.num_history_records, history_blob(m)))
        runs.append((blobs, by_id(m, "position"), by_id(m, "velocity")))
    (a, pa, va), (b, pb, vb) = runs
    assert max(n for n, _ in a) > 20
    assert [n for n, _ in a] == [n for n, _ in b]
    assert all(x == y for (_, x), (_, y) in zip(a, b))
    assert np.array_equal(pa, pb) and np.array_equal(va, vb)


def test_history_gives_back_the_room_of_parted_records():
    """The history's room follows its records down (NeighborList::resize_records, in place):
    a jammed lattice let go flies apart, most of its contacts part, and at every step the room
    stays within the growth margin of the records left (a 32nd and 64 records, then an eighth
    before it shrinks), rebuilds and sorts included."""
    m = jammed_lattice(1, seepdem.Linear(kn=1e6, ks=5e5), seepdem.LinearSpring(0.5))
    m.sort_interval = 2
    m.cycle(1)
    e = m._engine
    S = e.history_stride

    def room():   # bytes, and the most the records now held allow
        need = e.num_history_records * S
        return e.memory["contact_history"], 8 * 1.125 * (need + need / 32 + 64 * S) + 8

    start = e.num_history_records
    assert start > 3000 and room()[0] <= room()[1]
    m.free(m.balls.id)
    c = m.balls.position.mean(axis=0)
    m.balls.velocity = 300.0 * (m.balls.position - c)   # apart, 1.2 m/s between neighbours
    builds = e.builds
    for _ in range(40):
        m.cycle(25)
        have, allowed = room()
        assert have <= allowed
    assert e.builds > builds + 4
    assert e.num_history_records < 0.2 * start and room()[0] < 0.3 * 8 * S * start


def test_sorted_carry_permuted_in_place_equals_a_second_array():
    """A sort's carry permutes thousands of records in place (chains and cycles, ends swapped
    where a pair changes row): with a sort at every build of a jammed lattice flying apart, the
    whole state equals that of rebuilds that fill a second array."""
    blobs = []
    for in_place in (True, False):
        m = jammed_lattice(2, seepdem.Linear(kn=1e6, ks=5e5), seepdem.LinearSpring(0.5))
        m.sort_interval = 1
        m._engine.carry_in_place = in_place
        m.cycle(1)
        m.free(m.balls.id)
        rng = np.random.default_rng(4)
        m.balls.velocity = rng.normal(0.0, 3.0, (len(m.balls), 3))
        records = []
        for _ in range(24):
            m.cycle(25)
            records.append(m._engine.num_history_records)
        assert m._engine.builds > 12 and max(records) > 3000 and min(records) > 1000
        blobs.append(history_blob(m))
    assert blobs[0] == blobs[1]
