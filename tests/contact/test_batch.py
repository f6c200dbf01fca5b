"""The batched, vectorised plain contact kernel (contact/batch.hpp) against the scalar loop:
the same forces, moments and shear springs to round-off, on a dense, sliding, mixed bed; and
with parallel bonds (bonded contacts, bonded gaps, breaks) the same bond states and breaks.
And what contacts() reports against the step, for both loops and the general kernel: the
reported contact forces and moments add up to the balls' own."""
import numpy as np
import pytest

import seepdem
from seepdem import (EPSD, ContactBond, ContactModel, Hertz, Linear, LinearSpring, Mindlin, ParallelBond,
                     RRLinear, Tsuji, Viscous)


# the ball-ball models' dashpots (beta_n, beta_s): given springs, modulus springs.  The batched
# kernel has a loop per kind of stiffness and dashpots (none, normal, normal + shear): the three
# sets meet all six
DASHPOTS = {"mixed": ((0.3, 0.2), (0.1, 0.0)), "swapped": ((0.3, 0.0), (0.1, 0.2)), "none": ((0.0, 0.0), (0.0, 0.0))}


def dense_bed(batch: int, rolling: bool, seed: int = 3, bond: ParallelBond | None = None, threads: int = 1,
              dashpots: str = "mixed"):
    """Two groups of different sizes, each pair of groups its own plain model (one from the
    modulus, one with given springs; shear damping, no-tension on one), loose enough to slide;
    with `rolling`, rrlinear on all but the walls' model; with `bond`, that parallel bond on the
    modulus model (pairs with a big ball), bonded where the gap is at most 0.4 mm; `dashpots`
    picks the ball-ball models' dashpots (DASHPOTS)."""
    rng = np.random.default_rng(seed)
    m = seepdem.Model(threads=threads, skin=0.001)   # fixed: some bonds stretch beyond the cutoff
    m.sort_interval = 0
    m._engine.contact_batch = batch
    n = 600
    r = np.where(rng.random(n) < 0.5, 0.002, 0.0035)
    grid = np.stack(np.meshgrid(np.arange(10), np.arange(10), np.arange(6), indexing="ij"), -1).reshape(-1, 3)
    pos = (grid + 0.5) * 0.005 + rng.normal(0, 3e-4, (n, 3))
    vel = rng.normal(0, 0.05, (n, 3))
    small = r < 0.003
    ids = np.concatenate([m.add_balls(pos[small], r[small], group="small", velocity=vel[small]),
                          m.add_balls(pos[~small], r[~small], group="big", velocity=vel[~small])])
    m.balls.angular_velocity = rng.normal(0, 20.0, (n, 3))
    m.add_box_walls([-0.004, -0.004, -0.004], [0.054, 0.054, 0.04])
    roll = {"rolling": RRLinear(0.2)} if rolling else {}
    wall = ContactModel(normal=Linear(kn=30.0, ks=15.0), damping=Viscous(0.3, 0.2), tangential=LinearSpring(0.3))
    given, modulus = DASHPOTS[dashpots]
    soft = ContactModel(normal=Linear(kn=30.0, ks=15.0), damping=Viscous(*given), tangential=LinearSpring(0.3), **roll)
    stiff = ContactModel(normal=Linear(emod=5e3, kratio=2.0), damping=Viscous(*modulus),
                         tangential=LinearSpring(0.6), no_tension=True, bond=bond, **roll)
    m.set_contact(soft, between=("small", "small"))
    m.set_contact(stiff, between=("small", "big"))
    m.set_contact(stiff, between=("big", "big"))
    m.set_contact(wall, between=("small", "wall"))
    m.set_contact(wall, between=("big", "wall"))
    m.gravity = (0, 0, -9.81)
    if bond is not None:
        assert m.bond(gap=4e-4) > 1000
    m.dt = 0.2 * m.critical_timestep()
    return m, ids


def state(m, ids):
    k = m.index_of(ids)
    c = m.contacts()
    return (m.balls.position[k], m.balls.velocity[k], m.balls.force[k], m.balls.torque[k], c)


@pytest.mark.parametrize("rolling", [False, True], ids=["linear", "rrlinear"])
@pytest.mark.parametrize("dashpots", list(DASHPOTS))
def test_batched_plain_contacts_match_the_scalar_loop(rolling, dashpots):
    a, ids = dense_bed(0, rolling, dashpots=dashpots)
    b, _ = dense_bed(1, rolling, dashpots=dashpots)
    # the same state after one step: forces and moments to round-off
    a.cycle(1)
    b.cycle(1)
    fa, fb = a.balls.force[a.index_of(ids)], b.balls.force[b.index_of(ids)]
    ta, tb = a.balls.torque[a.index_of(ids)], b.balls.torque[b.index_of(ids)]
    assert np.abs(fa).max() > 0 and np.abs(ta).max() > 0
    np.testing.assert_allclose(fb, fa, rtol=0, atol=1e-12 * np.abs(fa).max())
    np.testing.assert_allclose(tb, ta, rtol=0, atol=1e-12 * np.abs(ta).max())
    # a run with touches, separations and slip: the same motion and shear springs
    a.cycle(400)
    b.cycle(400)
    pa, va, _, _, ca = state(a, ids)
    pb, vb, _, _, cb = state(b, ids)
    assert len(ca["id1"]) > 500                       # a dense bed: many contacts
    np.testing.assert_allclose(pb, pa, rtol=0, atol=1e-11)
    np.testing.assert_allclose(vb, va, rtol=0, atol=1e-8 * np.abs(va).max())
    key = lambda c: {(int(i), int(j)): tuple(fs) for i, j, fs in zip(c["id1"], c["id2"], c["fs"])}
    sa, sb = key(ca), key(cb)
    assert sa.keys() == sb.keys()
    scale = max(np.abs(np.asarray(list(sa.values()))).max(), 1e-30)
    assert max(np.abs(np.subtract(sa[k], sb[k])).max() for k in sa) <= 1e-9 * scale


def reported_force_error(m, c):
    """The largest difference between a ball's force less gravity and the sum of its reported
    contact forces (contacts() `c`; ball 2 of a pair gets minus ball 1's), relative to the
    largest ball force; and likewise of the moment, on the balls that are ball 1 of all their
    contacts (the report gives ball 1's moment only)."""
    n = len(m.balls)
    total, moment = np.zeros((n, 3)), np.zeros((n, 3))
    f = c["fn"] + c["fs"]
    np.add.at(total, c["i1"], f)
    np.add.at(moment, c["i1"], c["torque1"])
    pair = c["id2"] >= 0
    np.add.at(total, c["i2"][pair], -f[pair])
    force = m.balls.force - m.balls.mass[:, None] * np.asarray(m.gravity)   # (the current order)
    first = np.ones(n, bool)
    first[c["i2"][pair]] = False
    torque = m.balls.torque
    return max(float(np.abs(total - force).max() / np.abs(force).max()),
               float(np.abs(moment - torque)[first].max() / np.abs(torque).max()))


# (Hertz-Mindlin and contact bonds run the general kernel, never batched)
@pytest.mark.parametrize("batch,kind", [(0, "linear"), (1, "linear"), (0, "rrlinear"), (1, "rrlinear"),
                                        (0, "hertz"), (0, "cbond")],
                         ids=["scalar-linear", "batched-linear", "scalar-rrlinear", "batched-rrlinear",
                              "hertz", "contact-bonds"])
def test_reported_contact_forces_add_up_to_the_balls_forces(batch, kind):
    """contacts() re-evaluates each contact and must find the step's slip state: a spring that
    slipped sits at its limit, whose round-off grows as the overlap shrinks (a first touch), and
    only a spring that did not slip gets its shear dashpot.  Then the reported forces of every
    ball's contacts add up to its force less gravity, also right after many first touches."""
    m, ids = dense_bed(batch, kind == "rrlinear", dashpots="swapped")
    if kind == "hertz":
        hm = ContactModel(normal=Hertz(young=1e5, poisson=0.3), damping=Tsuji(0.5), tangential=Mindlin(0.5),
                          rolling=EPSD(0.1, damping=0.3))
        for pair in (("small", "small"), ("small", "big"), ("big", "big")):
            m.set_contact(hm, between=pair)
        m.dt = 0.2 * m.critical_timestep()
    if kind == "cbond":
        # bonds that break in tension, and in shear both across their gaps and touching (where
        # no_tension holds from then on, against the normal dashpot's pull)
        cb = ContactModel(normal=Linear(emod=5e3, kratio=2.0), damping=Viscous(0.5, 0.2),
                          tangential=LinearSpring(0.6), no_tension=True,
                          bond=ContactBond(tensile_strength=2e-3, shear_strength=2e-3))
        for pair in (("small", "big"), ("big", "big")):
            m.set_contact(cb, between=pair)
        assert m.bond(gap=2e-4) > 1000
        m.dt = 0.2 * m.critical_timestep()
    worst, first = 0.0, 0
    for _ in range(200):   # every step (a bond's break shows in its own step only)
        m.cycle(1)
        c = m.contacts()
        worst = max(worst, reported_force_error(m, c))
        first += int(np.sum(np.abs(c["overlap"]) < 1e-3 * m.balls.radius.min()))   # a step or so old
    assert first > 50
    assert worst < 1e-12
    if kind == "cbond":
        modes = set(m.bond_breaks()["mode"].tolist())
        assert {1, 2} <= modes


def test_reported_forces_add_up_also_against_tilted_and_cylinder_walls():
    """The same sums, with the walls' share: balls sliding in an off-origin cylinder onto a
    tilted floor (a wall's overlap is a difference of the ball's offset from the wall's point,
    here metres, and of the cylinder's radius)."""
    rng = np.random.default_rng(0)
    m = seepdem.Model(threads=1)
    n = 700
    c0 = np.array([3.1, -2.7, 5.3])
    ang, rad = rng.uniform(0, 2 * np.pi, n), 0.016 * np.sqrt(rng.random(n))
    pos = c0 + np.stack([rad * np.cos(ang), rad * np.sin(ang), rng.uniform(0.002, 0.06, n)], -1)
    m.add_balls(pos, rng.uniform(0.0015, 0.0025, n), velocity=rng.normal(0, 0.05, (n, 3)))
    m.balls.angular_velocity = rng.normal(0, 20.0, (n, 3))
    m.add_cylinder_wall("cylinder", c0, 0.02)
    m.add_wall("floor", c0 - [0.3, 0.2, 0.0], [0.05, 0.03, 1.0])
    m.set_contact(ContactModel(normal=Linear(kn=30.0, ks=15.0), damping=Viscous(0.3, 0.2),
                               tangential=LinearSpring(0.3), rolling=RRLinear(0.2)))
    m.gravity = (0, 0, -9.81)
    m.dt = 0.2 * m.critical_timestep()
    worst, walls = 0.0, set()
    for _ in range(40):
        m.cycle(20)
        c = m.contacts()
        worst = max(worst, reported_force_error(m, c))
        walls |= set(int(w) for w in c["id2"][c["id2"] < 0])
    assert walls == {-1, -2}   # both walls carried balls
    assert worst < 1e-12


def test_batched_kernel_slips_at_the_coulomb_limit():
    """A ball dragged over a fixed one at constant relative speed: the shear spring grows by
    ks v dt a step until it reaches mu fn, then stays there (the batched kernel's select)."""
    for batch in (0, 1):
        m = seepdem.Model(threads=1)
        m._engine.contact_batch = batch
        r, kn, mu, ov = 0.005, 1e5, 0.4, 1e-5
        ids = m.add_balls([[0, 0, 0], [0, 0, 2 * r - ov]], r)
        m.set_contact(ContactModel(normal=Linear(kn=kn, ks=kn / 2), tangential=LinearSpring(mu)))
        m.fix(ids)
        m.balls.velocity = [[0, 0, 0], [1e-3, 0, 0]]
        m.dt = 1e-6
        m.cycle(5)
        fs = m.contacts()["fs"][0]
        assert np.linalg.norm(fs) == pytest.approx(kn / 2 * 1e-3 * 1e-6 * 5, rel=1e-6)
        m.cycle(10000)                    # past mu fn / (ks v dt) = 8,000 steps
        c = m.contacts()
        fn = np.linalg.norm(c["fn"][0])
        assert np.linalg.norm(c["fs"][0]) == pytest.approx(mu * fn, rel=1e-9)


@pytest.mark.parametrize("threads", [1, 2])
@pytest.mark.parametrize("rolling", [False, True], ids=["linear", "rrlinear"])
def test_batched_parallel_bonds_match_the_scalar_loop(rolling, threads):
    """The bonded kernel against the scalar loop on the mixed bed with parallel bonds on the
    pairs with a big ball: contacts with and without a bond in one batch, bonded gaps, bonds
    beyond the cutoff, and breaks in tension and shear.  The same forces after a step, and
    after 400 steps the same bonds, bond states, breaks and motion."""
    bond = ParallelBond(kn=3e6, ks=1.5e6, tensile_strength=5e3, cohesion=3e3, friction_angle=20.0,
                        radius_multiplier=0.6)
    a, ids = dense_bed(0, rolling, bond=bond, threads=threads)
    b, _ = dense_bed(1, rolling, bond=bond, threads=threads)
    n0 = a.bonds_intact
    a.cycle(1)
    b.cycle(1)
    fa, fb = a.balls.force[a.index_of(ids)], b.balls.force[b.index_of(ids)]
    ta, tb = a.balls.torque[a.index_of(ids)], b.balls.torque[b.index_of(ids)]
    np.testing.assert_allclose(fb, fa, rtol=0, atol=1e-12 * np.abs(fa).max())
    np.testing.assert_allclose(tb, ta, rtol=0, atol=1e-12 * np.abs(ta).max())
    a.cycle(400)
    b.cycle(400)
    ca = a.contacts()
    gaps = int(((ca["overlap"] <= 0) & (ca["bonded"] == 1)).sum())
    assert gaps > 100                                  # bonded pairs apart: the bond alone
    assert a._engine.bonds_attached < a.bonds_intact   # and some beyond the cutoff
    ka, kb = a.bond_breaks(), b.bond_breaks()
    assert 10 < len(ka["mode"]) < n0 // 4
    assert set(ka["mode"].tolist()) == {1, 2}          # both modes happen
    for k in ka:
        np.testing.assert_allclose(np.asarray(kb[k], float), np.asarray(ka[k], float), rtol=0, atol=1e-12)
    pa, pb = a.parallel_bonds(), b.parallel_bonds()
    assert pa["id1"].tolist() == pb["id1"].tolist() and pa["id2"].tolist() == pb["id2"].tolist()
    for k in ("fn", "fs", "mt", "mb"):
        scale = np.abs(pa[k]).max()
        assert scale > 0
        np.testing.assert_allclose(pb[k], pa[k], rtol=0, atol=1e-9 * scale)
    xa, xb = a.balls.position[a.index_of(ids)], b.balls.position[b.index_of(ids)]
    np.testing.assert_allclose(xb, xa, rtol=0, atol=1e-11)


def test_groups_with_the_same_model_share_it():
    """The contact table keeps one index per distinct model (ContactTable::set), so that the
    force pass batches the pairs of several groups together: a three-group bed with one model
    runs the same numbers as the same bed in one group, and a model that differs in one bit of
    one coefficient stays a model of its own."""
    rng = np.random.default_rng(7)
    n = 400
    grid = np.stack(np.meshgrid(np.arange(10), np.arange(10), np.arange(4), indexing="ij"), -1).reshape(-1, 3)
    pos = (grid + 0.5) * 0.005 + rng.normal(0, 3e-4, (n, 3))
    r = rng.choice([0.0022, 0.0026, 0.003], n)
    vel = rng.normal(0, 0.05, (n, 3))
    # the balls in group order, in both beds: the same indices, so the same sums
    kind = np.searchsorted([0.0024, 0.0028], r)
    order = np.argsort(kind, kind="stable")
    pos, r, vel, kind = pos[order], r[order], vel[order], kind[order]
    def rrlinear(kn):
        return ContactModel(normal=Linear(kn=kn, ks=25.0), damping=Viscous(0.3, 0.0), tangential=LinearSpring(0.4),
                            rolling=RRLinear(0.2))

    model = rrlinear(50.0)

    def bed(groups: bool, model_ab=None):
        m = seepdem.Model(threads=1)
        m.sort_interval = 0   # (the sorts count builds, and every add_balls builds)
        names = np.array(["a", "b", "c"])[kind] if groups else np.full(n, "a")
        ids = np.empty(n, dtype=np.int64)
        for g in dict.fromkeys(names):
            s = names == g
            ids[s] = m.add_balls(pos[s], r[s], group=str(g), velocity=vel[s])
        m.add_box_walls([-0.004, -0.004, -0.004], [0.054, 0.054, 0.03])
        m.set_contact(model)
        if model_ab is not None:
            m.set_contact(model_ab, between=("a", "b"))
        m.gravity = (0, 0, -9.81)
        m.dt = 0.2 * m.critical_timestep()
        return m, ids

    one, ids1 = bed(False)
    three, ids3 = bed(True)
    assert one._engine.num_contact_models == 1
    assert three._engine.num_contact_models == 1   # walls and all six pairs of groups
    one.cycle(300)
    three.cycle(300)
    assert one.stats()["pairs"] > 300
    np.testing.assert_array_equal(three.balls.position[three.index_of(ids3)], one.balls.position[one.index_of(ids1)])
    np.testing.assert_array_equal(three.balls.angular_velocity[three.index_of(ids3)],
                                  one.balls.angular_velocity[one.index_of(ids1)])
    # one bit of one coefficient apart: two models, and the a-b pairs follow their own
    mixed, _ = bed(True, rrlinear(np.nextafter(50.0, 100.0)))
    assert mixed._engine.num_contact_models == 2
    mixed.cycle(1)
    three1, _ = bed(True)
    three1.cycle(1)
    c, c3 = mixed.contacts(), three1.contacts()
    np.testing.assert_array_equal(c["i1"], c3["i1"])
    np.testing.assert_array_equal(c["i2"], c3["i2"])
    g = mixed.balls.group
    a, b = mixed.group_index("a"), mixed.group_index("b")
    balls = c["i2"] >= 0
    gi, gj = g[c["i1"]], np.where(balls, g[np.maximum(c["i2"], 0)], -1)
    ab = balls & (((gi == a) & (gj == b)) | ((gi == b) & (gj == a)))
    assert ab.sum() > 20
    fn, fn3 = np.linalg.norm(c["fn"], axis=1), np.linalg.norm(c3["fn"], axis=1)
    np.testing.assert_array_equal(fn[~ab], fn3[~ab])
    # the a-b contacts felt the other kn (one ulp of kn changes kn * overlap in about half of them)
    assert np.mean(fn[ab] != fn3[ab]) > 0.2
    np.testing.assert_allclose(fn[ab], fn3[ab], rtol=1e-12)


@pytest.mark.parametrize("batch", [0, 1], ids=["scalar", "batched"])
def test_prefetching_the_neighbours_changes_no_value(batch):
    """The force pass of a large bed prefetches its neighbours' state (Engine::prefetch_from,
    100,000 balls by default): switched on for this small bed, a run with touches, separations
    and slip, two model groups and two threads must give the same bits as without it."""
    runs = []
    for start in (10**9, 0):
        m, ids = dense_bed(batch, rolling=True, threads=2)
        m._engine.prefetch_from = start
        m.cycle(300)
        p, v, f, t, c = state(m, ids)
        runs.append((p, v, f, t, c["fs"]))
        assert len(c["id1"]) > 500
    for a, b in zip(*runs):
        assert np.array_equal(a, b)


def _jittered_bed(seed, ny):
    """A 10 x ny x 5 lattice of balls 5 mm apart, jittered, of radii 2.1 and 2.8 mm, moving at
    random: the generator, the count, positions, radii and velocities."""
    rng = np.random.default_rng(seed)
    grid = np.stack(np.meshgrid(np.arange(10), np.arange(ny), np.arange(5), indexing="ij"), -1).reshape(-1, 3)
    n = len(grid)
    pos = (grid + 0.5) * 0.005 + rng.normal(0, 3e-4, (n, 3))
    r = np.where(rng.random(n) < 0.5, 0.0021, 0.0028)
    vel = rng.normal(0, 0.05, (n, 3))
    return rng, n, pos, r, vel


def _settle_and_state(m, ids, steps, min_contacts):
    """Cycle a bed under gravity at a fifth of its critical step; its state (by ball id) and shear
    forces, with more than min_contacts contacts."""
    m.gravity = (0, 0, -9.81)
    m.dt = 0.2 * m.critical_timestep()
    m.cycle(steps)
    k = m.index_of(ids)
    c = m.contacts()
    assert len(c["id1"]) > min_contacts
    return [m.balls.position[k], m.balls.velocity[k], m.balls.force[k], m.balls.torque[k], c["fs"]]


@pytest.mark.parametrize("rolling", [False, True], ids=["linear", "rrlinear"])
def test_the_single_model_gather_gives_the_general_gathers_numbers(rolling):
    """A bed whose pairs of ball groups all have one contact model, and whose balls one density,
    is gathered by the batched pass's Uniform instance (no per-pair lookup of group, model and
    mass: Engine::uniform_gather; its walls' candidates likewise, gather_walls); the general
    instance must give the same bits, over a run
    with touches, separations and slip, on two threads.  With a second density the pass takes
    the general instance (the masses differ per group) whether or not the Uniform one is
    allowed: the same bits again."""
    rng, n, pos, r, vel = _jittered_bed(11, 10)
    roll = {"rolling": RRLinear(0.2)} if rolling else {}
    model = ContactModel(normal=Linear(kn=40.0, ks=20.0), damping=Viscous(0.3, 0.1), tangential=LinearSpring(0.4),
                         **roll)

    def run(uniform: bool, big_density: float = 2600.0):
        m = seepdem.Model(threads=2)
        m._engine.uniform_gather = uniform
        small = r < 0.0025
        ids = np.empty(n, dtype=np.int64)
        ids[small] = m.add_balls(pos[small], r[small], group="small", velocity=vel[small])
        ids[~small] = m.add_balls(pos[~small], r[~small], group="big", velocity=vel[~small], density=big_density)
        m.balls.angular_velocity = rng.normal(0, 20.0, (n, 3))
        m.add_box_walls([-0.004, -0.004, -0.004], [0.054, 0.054, 0.035])
        m.set_contact(model)
        return _settle_and_state(m, ids, 300, 400)

    state = rng.bit_generator.state
    fast = run(True)
    rng.bit_generator.state = state
    general = run(False)
    for a, b in zip(fast, general):
        np.testing.assert_array_equal(a, b)
    rng.bit_generator.state = state
    heavy = run(True, big_density=5200.0)
    rng.bit_generator.state = state
    heavy_general = run(False, big_density=5200.0)
    for a, b in zip(heavy, heavy_general):
        np.testing.assert_array_equal(a, b)
    assert not np.array_equal(heavy[0], fast[0])


def test_the_single_model_gather_with_a_group_named_after_the_balls():
    """A group named after the last add_balls (here by a contact between an existing group and
    a new one, the same model) has no density yet: the Uniform instance's test of the groups'
    mass coefficients covers only the groups that have one (a bed of one density still takes it),
    and its numbers are those of the general instance."""
    _, n, pos, r, vel = _jittered_bed(5, 6)
    model = ContactModel(normal=Linear(kn=40.0, ks=20.0), damping=Viscous(0.3, 0.1), tangential=LinearSpring(0.4))

    def run(uniform: bool):
        m = seepdem.Model(threads=2)
        m._engine.uniform_gather = uniform
        ids = m.add_balls(pos, r, group="sand", velocity=vel)
        m.add_box_walls([-0.004, -0.004, -0.004], [0.054, 0.034, 0.035])
        m.set_contact(model)
        m.set_contact(model, between=("sand", "fines"))   # a third group (walls, sand, fines), no balls
        return _settle_and_state(m, ids, 200, 100)

    fast, general = run(True), run(False)
    for a, b in zip(fast, general):
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("threads", [2, 3])
@pytest.mark.parametrize("rolling", [False, True], ids=["linear", "rrlinear"])
def test_ghost_copies_change_no_value(threads, rolling):
    """With several threads a block reads the other blocks' balls from copies their owners
    pack at the start of each pass: through touches, separations, slip, sorts and rebuilds
    the run has the same bits as one that reads them where the owners write them."""
    runs = []
    for ghosts in (True, False):
        m, ids = dense_bed(1, rolling, threads=threads)
        m.sort_interval = 2
        m._engine.ghost_copies = ghosts
        m.cycle(300)
        runs.append((state(m, ids), m._engine.num_ghosts, m._engine.builds))
    (a, na, ba), (b, nb, _) = runs
    # copies made (and rebuilt), and none without (a slab a thread: the blocks meet at a plane)
    assert na > 20 and nb == 0 and ba > 3
    for x, y in zip(a[:4], b[:4]):
        assert np.array_equal(x, y)
    for k in ("id1", "id2", "fs", "fn"):
        assert np.array_equal(a[4][k], b[4][k])


@pytest.mark.parametrize("threads", [1, 2, 3])
@pytest.mark.parametrize("rolling", [False, True], ids=["linear", "rrlinear"])
def test_the_flat_gather_changes_no_value(threads, rolling):
    """The batched pass of one contact model and one density gathers its lanes in two flat
    passes over chunks of entries (Engine::flat_gather): the same bits as the gather row by row,
    over a run with touches, separations, slip, sorts and rebuilds, on one thread and on several
    (other blocks' balls from the packed copies), with chunks of the default size and with
    chunks of three entries, which the longer rows outgrow (the chunk grown to the row for the
    rest of the pass), and in the instance that prefetches the neighbours' lines."""
    rng, n, pos, r, vel = _jittered_bed(13, 8)
    w0 = rng.normal(0, 20.0, (n, 3))
    roll = {"rolling": RRLinear(0.2)} if rolling else {}
    model = ContactModel(normal=Linear(kn=40.0, ks=20.0), damping=Viscous(0.3, 0.1), tangential=LinearSpring(0.4),
                         **roll)

    def run(flat: bool, chunk: int = 1024, prefetch: bool = False):
        m = seepdem.Model(threads=threads)
        m.sort_interval = 2
        m._engine.flat_gather = flat
        m._engine.flat_chunk = chunk
        if prefetch:   # (the instance of the beds larger than the caches)
            m._engine.prefetch_from = 0
        ids = m.add_balls(pos, r, group="sand", velocity=vel)
        m.balls.angular_velocity = w0
        m.add_box_walls([-0.004, -0.004, -0.004], [0.054, 0.044, 0.035])
        m.set_contact(model)
        out = _settle_and_state(m, ids, 300, 300)
        assert m._engine.builds > 3
        assert (m._engine.flat_passes >= 300) == flat and (m._engine.flat_passes == 0) != flat
        return out

    rows = run(False)
    for chunk, prefetch in ((1024, False), (3, False), (1024, True)):
        flat = run(True, chunk, prefetch)
        for a, b in zip(flat, rows):
            np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("chunk", [0, -5, 2**20 + 1])
def test_the_flat_chunk_is_bounded(chunk):
    m = seepdem.Model()
    with pytest.raises(ValueError, match=rf"flat_chunk = {chunk}: must be from 1 to 1048576"):
        m._engine.flat_chunk = chunk
    m._engine.flat_chunk = 2**20
    assert m._engine.flat_chunk == 2**20


@pytest.mark.parametrize("rows", [0, -3, 2**30 + 1])
def test_the_wall_rows_are_bounded(rows):
    m = seepdem.Model()
    assert m._engine.wall_rows == 256
    with pytest.raises(ValueError, match=rf"wall_rows = {rows}: must be from 1 to 1073741824"):
        m._engine.wall_rows = rows
    m._engine.wall_rows = 1
    assert m._engine.wall_rows == 1


WIDTHS = [w for w in (1, 8, 16) if w <= seepdem._core.Engine.batch_lanes_max]


@pytest.mark.parametrize("kind", ["linear", "rrlinear", "pbond-linear", "pbond-rrlinear"])
@pytest.mark.parametrize("dashpots", list(DASHPOTS))
def test_every_width_of_the_batched_kernel_gives_the_same_bits(kind, dashpots):
    """The lane arithmetic one pair a call (a loop the compiler vectorises), eight (AVX: two
    vectors of four) and sixteen (AVX-512: two of eight), where the build has them: the same
    IEEE operations lane by lane, so the same motion, forces, springs and bond states, bit for
    bit, through touches, slip, separations and bond breaks (batches of every fill)."""
    if len(WIDTHS) < 2:
        pytest.skip("this build has one width of the batched kernel")
    bond = ParallelBond(kn=3e6, ks=1.5e6, tensile_strength=5e3, cohesion=3e3, friction_angle=20.0,
                        radius_multiplier=0.6) if kind.startswith("pbond") else None
    runs = []
    for width in WIDTHS:
        m, ids = dense_bed(1, kind.endswith("rrlinear"), bond=bond, dashpots=dashpots)
        m._engine.batch_lanes = width
        m.cycle(300)
        k = m.index_of(ids)
        c = m.contacts()
        runs.append([m.balls.position[k], m.balls.velocity[k], m.balls.angular_velocity[k], m.balls.force[k],
                     m.balls.torque[k], c["fs"], c["torque1"]]
                    + ([m.parallel_bonds()[q] for q in ("fn", "fs", "mt", "mb")] if bond is not None else []))
        assert len(c["id1"]) > 500
    for other in runs[1:]:
        for a, b in zip(runs[0], other):
            assert a.shape == b.shape and np.array_equal(a, b)


def test_the_batch_width_is_checked():
    m = seepdem.Model()
    top = seepdem._core.Engine.batch_lanes_max
    assert m._engine.batch_lanes == top
    for bad in (0, 4, 32, -8) + ((16,) if top < 16 else ()):
        with pytest.raises(ValueError, match=rf"batch_lanes = {bad}: must be one of 1"):
            m._engine.batch_lanes = bad


# the walls' models: the batched kernel's six loops of a wall (springs given or from the
# modulus; no dashpot, the normal one, both)
WALL_MODELS = {
    "given-none": dict(normal=Linear(kn=30.0, ks=15.0)),
    "given-normal": dict(normal=Linear(kn=30.0, ks=15.0), damping=Viscous(0.3, 0.0)),
    "given-both": dict(normal=Linear(kn=30.0, ks=15.0), damping=Viscous(0.3, 0.2)),
    "modulus-none": dict(normal=Linear(emod=5e3, kratio=2.0)),
    "modulus-normal": dict(normal=Linear(emod=5e3, kratio=2.0), damping=Viscous(0.2, 0.0)),
    "modulus-both": dict(normal=Linear(emod=5e3, kratio=2.0), damping=Viscous(0.2, 0.1)),
}


def walled_bed(wall_batch: bool, rolling: bool, wall: str, threads: int = 1, uniform: bool = False,
               seed: int = 5):
    """Balls spinning and sliding in an off-origin cylinder (ends: rims) onto a tilted floor with
    a round hole, under a servo lid: every kind of wall contact (a plane, a plane's opening rim,
    a cylinder's side and rim), some slipping, with the wall model `wall` (WALL_MODELS; rrlinear
    with `rolling`).  Two groups of two densities, each with its own friction on the walls; or,
    `uniform`, one group of one density (the batched pass's Uniform instances: no group, model
    or mass looked up)."""
    rng = np.random.default_rng(seed)
    m = seepdem.Model(threads=threads)
    m._engine.wall_batch = wall_batch
    n = 700
    c0 = np.array([3.1, -2.7, 5.3])
    ang, rad = rng.uniform(0, 2 * np.pi, n), 0.018 * np.sqrt(rng.random(n))
    pos = c0 + np.stack([rad * np.cos(ang), rad * np.sin(ang), rng.uniform(0.002, 0.05, n)], -1)
    r = rng.uniform(0.0015, 0.0025, n)
    vel = rng.normal(0, 0.05, (n, 3))
    roll = {"rolling": RRLinear(0.2)} if rolling else {}
    m.set_contact(ContactModel(normal=Linear(kn=30.0, ks=15.0), damping=Viscous(0.3, 0.2), tangential=LinearSpring(0.3), **roll))
    if uniform:
        ids = m.add_balls(pos, r, density=2600.0, group="sand", velocity=vel)
        m.set_contact(ContactModel(tangential=LinearSpring(0.3), **WALL_MODELS[wall], **roll), between=("sand", "wall"))
    else:
        heavy = rng.random(n) < 0.5
        ids = np.empty(n, dtype=np.int64)
        ids[heavy] = m.add_balls(pos[heavy], r[heavy], density=2600.0, group="heavy", velocity=vel[heavy])
        ids[~heavy] = m.add_balls(pos[~heavy], r[~heavy], density=1500.0, group="light", velocity=vel[~heavy])
        m.set_contact(ContactModel(tangential=LinearSpring(0.4), **WALL_MODELS[wall], **roll), between=("heavy", "wall"))
        m.set_contact(ContactModel(tangential=LinearSpring(0.2), **WALL_MODELS[wall], **roll), between=("light", "wall"))
    m.balls.angular_velocity = rng.normal(0, 30.0, (n, 3))
    m.add_cylinder_wall("cylinder", c0, 0.02, zmax=0.045)
    m.add_wall("floor", c0, [0.05, 0.03, 1.0], hole_radius=0.004, hole_center=c0 + [0.008, 0.0, -0.0004])
    lid = m.add_wall("lid", c0 + [0, 0, 0.055], [0, 0, -1])
    lid.servo(20.0, area=np.pi * 0.02 ** 2, max_velocity=0.05)
    m.gravity = (0, 0, -9.81)
    m.dt = 0.2 * m.critical_timestep()
    return m, ids


@pytest.mark.parametrize("uniform", [False, True], ids=["groups", "uniform"])
@pytest.mark.parametrize("threads", [1, 2])
@pytest.mark.parametrize("rolling", [False, True], ids=["linear", "rrlinear"])
@pytest.mark.parametrize("wall", list(WALL_MODELS))
def test_batched_wall_contacts_match_the_scalar_loop(rolling, wall, threads, uniform):
    """The touching ball-wall contacts through the batched kernel (wall_batch), taken as the
    pass goes, against the scalar loop after the pass: the balls' forces and moments, the
    walls' force, moment, stiffness and count (the servo's sums) to round-off after a step;
    after a run with touches, slip and a moving servo lid, the same motion, walls and springs.
    Where the scalar loop contracts no FMA (a portable build), the same bits: the lanes do its
    IEEE operations in its order (in this bed of one grid level a ball's additions keep their
    order too)."""
    a, ids = walled_bed(False, rolling, wall, threads, uniform)
    b, _ = walled_bed(True, rolling, wall, threads, uniform)
    exact = not seepdem._core.Engine.scalar_fma

    def walls(m):
        return {k: (w.force, w.moment, w.stiffness, w.num_contacts, w.velocity) for k, w in m.walls.items()}

    def check(tol_f, tol_x):
        if exact:
            tol_f = tol_x = 0.0
        ka, kb = a.index_of(ids), b.index_of(ids)
        for arr in ("force", "torque", "position", "velocity", "angular_velocity"):
            va, vb = getattr(a.balls, arr)[ka], getattr(b.balls, arr)[kb]
            tol = tol_x if arr == "position" else tol_f * np.abs(va).max()
            np.testing.assert_allclose(vb, va, rtol=0, atol=tol, err_msg=arr)
        wa, wb = walls(a), walls(b)
        for k in wa:
            for qa, qb in zip(wa[k], wb[k]):
                np.testing.assert_allclose(qb, qa, rtol=tol_f, atol=tol_f * np.abs(wa[k][0]).max(), err_msg=k)
        return wa

    a.cycle(1)
    b.cycle(1)
    assert a._engine.wall_batch_passes == 0 and b._engine.wall_batch_passes == 1
    assert (b._engine.flat_passes > 0) == uniform   # (the Uniform gathers: one model, one density)
    wa = check(1e-12, 1e-15)
    assert all(wa[k][3] > 0 for k in ("cylinder", "floor"))
    seen, slipped = set(), False
    for _ in range(6):
        a.cycle(100)
        b.cycle(100)
        wa = check(1e-8, 1e-11)
        ca, cb = a.contacts(), b.contacts()
        on = ca["id2"] < 0
        seen |= set(int(w) for w in ca["id2"][on])
        fn = np.linalg.norm(ca["fn"][on], axis=1)
        slipped = slipped or bool(np.any(np.linalg.norm(ca["fs"][on], axis=1) >= 0.2 * fn * (1 - 1e-9)))
        key = lambda c: {(int(i), int(j)): tuple(fs) for i, j, fs in zip(c["id1"], c["id2"], c["fs"]) if j < 0}
        sa, sb = key(ca), key(cb)
        assert sa.keys() == sb.keys()
        scale = max(np.abs(np.asarray(list(sa.values()))).max(), 1e-30)
        assert max(np.abs(np.subtract(sa[k], sb[k])).max() for k in sa) <= (0.0 if exact else 1e-9) * scale
    assert seen == {-1, -2, -3}    # every wall carried balls
    assert slipped                 # some wall contact slid at its Coulomb limit
    assert wa["lid"][4][2] != 0.0  # the servo moved the lid


def test_the_walls_are_taken_at_the_same_rows_in_every_gather():
    """A dense graded bed (radii 0.8 and 2.5 mm: two levels of the grid, so that a later row
    adds to a ball after the pass has taken its walls, a pair of two sizes being found by its
    smaller ball), with the walls taken after every row (wall_rows = 1): the flat gather (chunks
    of the default size and of three entries, the prefetching instance) gives the bits of the
    gather row by row, on one and two threads, since the takes fall at the same rows.  Taken only
    at the end of the pass (wall_rows = 2^30) the bits differ: the test sees where the takes
    fall (takes placed by the flat gather's next touching entry failed it)."""
    def run(threads, flat=True, chunk=1024, prefetch=False, rows=1):
        rng = np.random.default_rng(2)
        m = seepdem.Model(threads=threads)
        m._engine.flat_gather = flat
        m._engine.flat_chunk = chunk
        m._engine.wall_rows = rows
        if prefetch:
            m._engine.prefetch_from = 0
        n = 3000
        ids = m.add_balls(rng.uniform(0.0, 0.03, (n, 3)), np.where(rng.random(n) < 0.7, 0.0008, 0.0025), group="sand")
        m.add_box_walls([-0.001] * 3, [0.031] * 3)
        m.set_contact(ContactModel(normal=Linear(kn=400.0, ks=200.0), damping=Viscous(0.3, 0.1), tangential=LinearSpring(0.4)))
        m.gravity = (0, 0, -9.81)
        m.dt = 0.2 * m.critical_timestep()
        m.cycle(60)
        assert (m._engine.flat_passes > 0) == flat
        k = m.index_of(ids)
        return [m.balls.position[k], m.balls.velocity[k], m.balls.force[k], m.balls.torque[k]]

    for threads in (1, 2):
        rows = run(threads, flat=False)
        for chunk, prefetch in ((1024, False), (3, False), (1024, True)):
            for a, b in zip(run(threads, True, chunk, prefetch), rows):
                np.testing.assert_array_equal(a, b)
        at_end = run(threads, rows=2**30)
        assert any(not np.array_equal(a, b) for a, b in zip(at_end, rows))
