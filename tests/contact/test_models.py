"""Contact sub-models against analytic answers: rolling resistance, Hertz, Mindlin, cohesion, bonds."""
import math

import numpy as np
import pytest

import seepdem
from seepdem import (SJKR, ContactBond, ContactModel, Hertz, Linear, LinearContact, LinearSpring, Mindlin,
                     ParallelBond, RRLinear, Tsuji, Viscous)

RHO = 2600.0


def mass(r):
    return RHO * 4.0 / 3.0 * math.pi * r**3


# ------------------------------------------------------------------------------ rrlinear


def rolling_ball(mu_r, v0, r=0.005, kn=1e5, g=9.81):
    m = seepdem.Model(threads=1)
    m.add_wall("floor", [0, 0, 0], [0, 0, 1])
    m.set_contact(ContactModel(normal=Linear(kn=kn, ks=kn / 2), damping=Viscous(0.5, 0.0),
                               tangential=LinearSpring(0.8), rolling=RRLinear(mu_r)))
    ov = mass(r) * g / kn
    ids = m.add_balls([[0, 0, r - ov]], r, RHO, velocity=[[v0, 0, 0]])
    m.balls.angular_velocity = [[0, v0 / r, 0]]       # rolling without slip
    m.gravity = [0, 0, -g]
    m.dt = 2e-6
    return m, ids


@pytest.mark.parametrize("mu_r,v0", [(0.1, 0.05), (0.3, 0.08)])
def test_rrlinear_stopping_distance(mu_r, v0):
    """Rolling under the constant limiting moment mu_r R m g: deceleration mu_r g / 1.4 (a solid
    sphere, I = 2/5 m R^2, rolling without slip), so it stops after s = 0.7 v0^2 / (mu_r g)."""
    m, _ = rolling_ball(mu_r, v0)
    x0 = m.balls.position[0, 0]
    while m.balls.velocity[0, 0] > 0.0:
        m.cycle(50)
        assert m.time < 1.0
    s = m.balls.position[0, 0] - x0
    assert s == pytest.approx(0.7 * v0**2 / (mu_r * 9.81), rel=0.02)


def test_rrlinear_elastic_below_limit_and_reverses():
    """Under the limit the rolling moment is elastic, Mr = -kr theta with kr = ks R^2, and it
    retraces its path when the rotation reverses."""
    r, kn = 0.005, 1e5
    ks = kn / 2
    m = seepdem.Model(threads=1)
    m.add_wall("floor", [0, 0, 0], [0, 0, 1])
    m.set_contact(ContactModel(normal=Linear(kn=kn, ks=ks), tangential=LinearSpring(10.0), rolling=RRLinear(0.5)))
    ov = 1e-5
    ids = m.add_balls([[0, 0, r - ov]], r)
    m.fix(ids)
    w = 0.1
    m.dt = 1e-6
    kr = ks * r**2

    def rolling_moment():
        c = m.contacts()
        shear_part = -(r - 0.5 * ov) * np.cross(c["normal"][0], c["fs"][0])
        return (c["torque1"][0] - shear_part)[1]

    m.balls.angular_velocity = [[0, w, 0]]
    m.cycle(1000)
    theta = w * 1000 * m.dt
    assert rolling_moment() == pytest.approx(-kr * theta, rel=1e-9)
    assert kr * theta < 0.5 * r * kn * ov          # well below the limit
    m.balls.angular_velocity = [[0, -w, 0]]
    m.cycle(1000)
    assert abs(rolling_moment()) < 1e-9 * kr * theta
    m.cycle(500)
    assert rolling_moment() == pytest.approx(+kr * 0.5 * theta, rel=1e-9)


def test_rrlinear_limit():
    r, kn = 0.005, 1e5
    m = seepdem.Model(threads=1)
    m.add_wall("floor", [0, 0, 0], [0, 0, 1])
    mu_r = 0.05
    m.set_contact(ContactModel(normal=Linear(kn=kn, ks=kn / 2), tangential=LinearSpring(10.0), rolling=RRLinear(mu_r)))
    ov = 1e-5
    ids = m.add_balls([[0, 0, r - ov]], r)
    m.fix(ids)
    m.balls.angular_velocity = [[0, 5.0, 0]]
    m.dt = 1e-6
    m.cycle(2000)
    c = m.contacts()
    shear_part = -(r - 0.5 * ov) * np.cross(c["normal"][0], c["fs"][0])
    mr = c["torque1"][0] - shear_part
    assert np.linalg.norm(mr) == pytest.approx(mu_r * r * kn * ov, rel=1e-9)


# ------------------------------------------------------------------------------ Hertz


def hertz_pair(v, young=1e8, poisson=0.3, r=0.005, damping=None):
    m = seepdem.Model(threads=1)
    ids = m.add_balls([[-r - 1e-5, 0, 0], [r + 1e-5, 0, 0]], r, RHO, velocity=[[v, 0, 0], [-v, 0, 0]])
    m.set_contact(ContactModel(normal=Hertz(young, poisson), damping=damping, tangential=Mindlin(0.5)))
    return m, ids


def contact_time_and_restitution(m, v, dt):
    m.dt = dt
    touched, n = False, 0
    while True:
        m.cycle(1)
        if len(m.contacts()["overlap"]):
            touched, n = True, n + 1
        elif touched:
            break
        assert m.step < 10**6, "no impact"
    vel = m.balls.velocity[:, 0]
    return n * dt, (vel.max() - vel.min()) / (2 * v)


@pytest.mark.parametrize("v", [0.1, 1.0])
def test_hertz_contact_duration(v):
    young, nu, r = 1e8, 0.3, 0.005
    m, _ = hertz_pair(v, young, nu, r)
    es = young / (2 * (1 - nu**2))
    ms, rs = mass(r) / 2, r / 2
    vrel = 2 * v
    # t = 2.87 (m*^2 / (R* E*^2 v))^(1/5) (Johnson 1985).  Issue 3 writes R*^2, which is not
    # a time dimensionally; R* is the textbook form.
    t_c = 2.87 * (ms**2 / (rs * es**2 * vrel)) ** 0.2
    duration, e = contact_time_and_restitution(m, v, t_c / 2000)
    assert duration == pytest.approx(t_c, rel=0.02)
    assert e == pytest.approx(1.0, abs=2e-3)          # elastic


def test_hertz_force_law():
    young, nu, r = 1e8, 0.3, 0.005
    es = young / (2 * (1 - nu**2))
    forces = []
    for ov in (1e-5, 4e-5):
        m = seepdem.Model(threads=1)
        m.add_balls([[0, 0, 0], [2 * r - ov, 0, 0]], r)
        m.set_contact(ContactModel(normal=Hertz(young, nu), tangential=Mindlin(0.5)))
        f = np.linalg.norm(m.contacts()["fn"][0])
        assert f == pytest.approx(4 / 3 * es * math.sqrt(r / 2) * ov**1.5, rel=1e-12)
        forces.append(f)
    assert forces[1] / forces[0] == pytest.approx(4.0**1.5, rel=1e-12)


def test_tsuji_restitution_independent_of_velocity():
    es = []
    for v in (0.05, 0.5):
        m, _ = hertz_pair(v, damping=Tsuji(0.6))
        young, nu, r = 1e8, 0.3, 0.005
        t_c = 2.87 * ((mass(r) / 2) ** 2 / ((r / 2) * (young / (2 * (1 - nu**2))) ** 2 * 2 * v)) ** 0.2
        es.append(contact_time_and_restitution(m, v, t_c / 2000)[1])
    assert es[0] == pytest.approx(es[1], rel=0.01)
    assert es[0] == pytest.approx(0.6, abs=0.06)


# ------------------------------------------------------------------------------ Mindlin


def test_mindlin_force_displacement_loop():
    """Constant normal load; drive the ball sideways and back: Fs = kt u with kt = 8 G* a up to
    mu Fn, then sliding, and on reversal the same slope down to -mu Fn."""
    young, nu, mu, r, ov = 1e8, 0.3, 0.3, 0.005, 2e-5
    m = seepdem.Model(threads=1)
    m.add_wall("floor", [0, 0, 0], [0, 0, 1])
    m.set_contact(ContactModel(normal=Hertz(young, nu), tangential=Mindlin(mu)))
    ids = m.add_balls([[0, 0, r - ov]], r)
    m.fix(ids)
    es = young / (2 * (1 - nu**2))
    gs = young / (2 * (1 + nu)) / (2 * (2 - nu))
    a = math.sqrt(r * ov)
    kt = 8 * gs * a
    fn = 4 / 3 * es * math.sqrt(r) * ov**1.5
    u_slip = mu * fn / kt
    vx, dt, every = 1e-3, 1e-6, 10
    m.dt = dt
    m.balls.velocity = [[vx, 0, 0]]
    nstep = int(2 * u_slip / (vx * dt * every))
    u, path = 0.0, []
    for k in range(nstep):
        m.cycle(every)
        u += vx * dt * every
        path.append((u, -m.contacts()["fs"][0, 0]))
    u_top = u
    m.balls.velocity = [[-vx, 0, 0]]
    for k in range(2 * nstep):
        m.cycle(every)
        u -= vx * dt * every
        path.append((u, -m.contacts()["fs"][0, 0]))
    assert nstep > 500
    for u, f in path[: nstep]:
        assert f == pytest.approx(min(kt * u, mu * fn), rel=1e-6, abs=1e-12 * fn)
    for u, f in path[nstep:]:
        assert f == pytest.approx(max(mu * fn - kt * (u_top - u), -mu * fn), rel=1e-6, abs=1e-9 * fn)


# ------------------------------------------------------------------------------ cohesion


def sjkr_threshold(r, kn, weight):
    """Smallest cohesion energy density k_c with which a ball can hang under a ceiling
    (linear normal spring): the net pull k_c pi (2 R d - d^2) - kn d peaks at k_c pi (R - u)^2,
    u = kn / (2 pi k_c); the threshold solves k_c pi (R - u)^2 = weight."""
    f = lambda kc: kc * math.pi * (r - kn / (2 * math.pi * kc)) ** 2 - weight
    lo, hi = kn / (2 * math.pi * r) * 1.000001, 1e9
    for _ in range(200):
        mid = math.sqrt(lo * hi)
        lo, hi = (mid, hi) if f(mid) < 0 else (lo, mid)
    return hi


def hang(kc, r, kn, start_overlap):
    m = seepdem.Model(threads=1)
    m.add_wall("ceiling", [0, 0, 0], [0, 0, -1])
    m.set_contact(ContactModel(normal=Linear(kn=kn, ks=kn / 2), damping=Viscous(0.7, 0.0),
                               tangential=LinearSpring(0.5), cohesion=SJKR(kc)))
    m.add_balls([[0, 0, -(r - start_overlap)]], r)
    m.gravity = [0, 0, -9.81]
    m.dt = 2e-5
    m.cycle(30000)
    return m.balls.position[0, 2] + r      # > 0 while it overlaps the ceiling


@pytest.mark.parametrize("factor,stays", [(1.02, True), (0.98, False)])
def test_sjkr_ball_under_ceiling(factor, stays):
    r, kn = 0.005, 1e3
    w = mass(r) * 9.81
    kc_th = sjkr_threshold(r, kn, w)
    kc = factor * kc_th
    u = kn / (2 * math.pi * kc)
    if stays:
        # start on the stable branch: the larger root of kc pi (2 R d - d^2) - kn d = W
        a, b, c = kc * math.pi, -(2 * r * kc * math.pi - kn), w
        start = (-b + math.sqrt(b * b - 4 * a * c)) / (2 * a)
    else:
        start = r - u      # where the pull would be largest
    top = hang(kc, r, kn, start)
    assert (top > 0) == stays


# ------------------------------------------------------------------------------ bonds


def bonded_pair(bond, v=1e-3, r=0.005, kn=1e5, direction=(1, 0, 0)):
    m = seepdem.Model(threads=1)
    d = np.asarray(direction, float)
    ids = m.add_balls([[0, 0, 0], [2 * r, 0, 0]], r)
    m.set_contact(ContactModel(normal=Linear(kn=kn, ks=kn / 2), tangential=LinearSpring(0.5), bond=bond))
    assert m.bond(gap=1e-12) == 1
    m.fix(ids)
    m.balls.velocity = [[0, 0, 0], v * d]
    m.dt = 1e-6
    return m, ids


def test_contact_bond_breaks_in_tension():
    ft = 0.2
    m, ids = bonded_pair(ContactBond(tensile_strength=ft, shear_strength=10.0))
    peak = 0.0
    while m.bonds_intact:
        m.cycle(1)
        peak = max(peak, float(m.balls.force[m.index_of(ids[0])[0], 0]))
        assert m.step < 10**5
    # tension kn * gap grows by kn v dt = 1e-4 N a step
    assert peak == pytest.approx(ft, rel=1e-3)
    b = m.bond_breaks()
    assert b["mode"].tolist() == [1]
    m.cycle(10)
    assert np.allclose(m.balls.force, 0.0)


def test_contact_bond_breaks_in_shear():
    fs = 0.05
    m, ids = bonded_pair(ContactBond(tensile_strength=10.0, shear_strength=fs), direction=(0, 1, 0))
    peak = 0.0
    while m.bonds_intact:
        m.cycle(1)
        peak = max(peak, abs(float(m.balls.force[m.index_of(ids[0])[0], 1])))
        assert m.step < 10**5
    assert peak == pytest.approx(fs, rel=1e-3)
    assert m.bond_breaks()["mode"].tolist() == [2]


def test_contact_bond_breaking_in_shear_across_a_gap_lets_go():
    """Pulled apart obliquely, the bond carries tension kn gap and a shear force ks u until the
    shear reaches its strength (the tension stays below its own).  Broken across a gap, the
    pair has no contact left: no force at the step of the break either (the bond's tension goes
    with it, as when it breaks in tension), and contacts() reports none."""
    fs = 0.05
    m, ids = bonded_pair(ContactBond(tensile_strength=10.0, shear_strength=fs), direction=(1, 1, 0))
    tension = 0.0
    while m.bonds_intact:
        tension = float(m.balls.force[m.index_of(ids[0])[0], 0])   # the bond pulls ball 1 towards +x
        m.cycle(1)
        assert m.step < 10**5
    assert m.bond_breaks()["mode"].tolist() == [2]
    assert tension > 0.5 * fs                                        # it broke while in tension
    assert np.abs(m.balls.force).max() == 0.0
    assert len(m.contacts()["id1"]) == 0


def test_parallel_bond_tensile_strength_times_area():
    r, lam, sigma = 0.005, 0.8, 2e4
    bond = ParallelBond(kn=1e9, ks=1e9, tensile_strength=sigma, cohesion=1e9, radius_multiplier=lam)
    m, ids = bonded_pair(bond, v=1e-3)
    area = math.pi * (lam * r) ** 2
    peak = 0.0
    while m.bonds_intact:
        m.cycle(1)
        peak = max(peak, float(m.balls.force[m.index_of(ids[0])[0], 0]))
        assert m.step < 10**6
    assert peak == pytest.approx(sigma * area, rel=0.01)
    assert m.bond_breaks()["mode"].tolist() == [1]


def test_parallel_bond_shear_strength_times_area():
    """Sheared (no normal force, no moment): the bond breaks in shear when |Fs| / A reaches the
    cohesion, so at |Fs| = c A (within 1 %)."""
    r, lam, coh = 0.005, 0.8, 1e4
    bond = ParallelBond(kn=1e9, ks=1e9, tensile_strength=1e9, cohesion=coh, radius_multiplier=lam)
    m, ids = bonded_pair(bond, v=1e-3, direction=(0, 1, 0))
    area = math.pi * (lam * r) ** 2
    peak = 0.0
    while m.bonds_intact:
        m.cycle(1)
        peak = max(peak, abs(float(m.balls.force[m.index_of(ids[0])[0], 1])))
        assert m.step < 10**6
    assert peak == pytest.approx(coh * area, rel=0.01)
    assert m.bond_breaks()["mode"].tolist() == [2]


def test_parallel_bond_cantilever_bends_like_a_beam():
    """A row of N + 1 bonded balls, the first held, a small load P on the last: the tip
    deflection of a cantilever P L^3 / (3 E I) with the bonds' E I = kn_b I_b l (l = 2 R the
    ball spacing, L = N l), plus the shear part N P / (ks_b A_b)."""
    r, n = 0.005, 10
    kb, sb = 1e10, 1e12
    m = seepdem.Model(threads=1)
    ids = m.add_balls([[2 * r * k, 0, 0] for k in range(n + 1)], r)
    m.set_contact(ContactModel(normal=Linear(kn=1e-3, ks=1e-3), tangential=LinearSpring(0.0),
                               bond=ParallelBond(kn=kb, ks=sb, tensile_strength=1e12, cohesion=1e12)))
    assert m.bond(gap=1e-12) == n
    m.fix(ids[:1])
    p = 2e-3
    f = np.zeros((n + 1, 3))
    f[m.index_of(ids[-1]), 2] = -p
    m.balls.applied_force = f
    m.local_damping = 0.7
    m.dt = 0.5 * m.critical_timestep()
    m.cycle(240000)
    ib = math.pi * r**4 / 4
    ab = math.pi * r**2
    ei = kb * ib * 2 * r
    big_l = n * 2 * r
    expect = p * big_l**3 / (3 * ei) + n * p / (sb * ab)
    tip = -m.balls.position[m.index_of(ids[-1])[0], 2]
    assert tip == pytest.approx(expect, rel=0.05)
    assert m.bonds_intact == n


def cluster(drop_speed):
    r = 0.002
    g = np.arange(3) * 2 * r
    pos = np.array([[x, y, z + 0.02] for x in g for y in g for z in g])
    m = seepdem.Model(threads=1)
    m.add_balls(pos, r, velocity=np.tile([0, 0, -drop_speed], (len(pos), 1)))
    m.add_wall("floor", [0, 0, 0.0], [0, 0, 1])
    m.set_contact(ContactModel(normal=Linear(kn=1e5, ks=5e4), damping=Viscous(0.3, 0.0), tangential=LinearSpring(0.5),
                               bond=ParallelBond(kn=2e10, ks=1e10, tensile_strength=1e5, cohesion=1e5,
                                                 friction_angle=30.0)))
    assert m.bond(gap=1e-12) == 54
    m.gravity = [0, 0, -9.81]
    m.dt = 0.4 * m.critical_timestep()
    m.cycle(int(0.04 / m.dt))
    return m


def test_cluster_gentle_drop_stays_whole():
    m = cluster(0.1)
    assert m.bonds_intact == 54
    assert len(m.bond_breaks()["mode"]) == 0


def test_cluster_hard_drop_breaks_and_counts():
    m = cluster(10.0)
    b = m.bond_breaks()
    assert m.bonds_intact < 54
    assert len(b["mode"]) == 54 - m.bonds_intact
    assert set(b["mode"].tolist()) <= {1, 2}


def test_parallel_bond_holds_beyond_the_neighbour_cutoff():
    """Two bonded balls pulled apart at a constant speed to a gap of many skins: the bond
    (kept in the bond list, not in the neighbour list) still carries kn_b A gap, and
    contacts() and parallel_bonds() report it."""
    r, lam, kb = 0.005, 0.5, 1e9
    bond = ParallelBond(kn=kb, ks=kb, tensile_strength=1e12, cohesion=1e12, radius_multiplier=lam)
    m, ids = bonded_pair(bond, v=1.0)
    m.skin = 1e-4
    m.cycle(2000)            # gap 2 mm = 20 skins
    gap = float(np.diff(m.balls.position[m.index_of(ids), 0])[0]) - 2 * r
    assert gap == pytest.approx(2e-3, rel=1e-9)
    assert m.bonds_intact == 1 and len(m.bond_breaks()["mode"]) == 0
    area = math.pi * (lam * r) ** 2
    # ball 2 moves at 1 m/s for 2000 steps of 1e-6 s: the bond tension is kn_b A x gap
    expect = kb * area * gap
    f0 = float(m.balls.force[m.index_of(ids[0])[0], 0])
    assert f0 == pytest.approx(expect, rel=1e-9)
    pb = m.parallel_bonds()
    assert pb["fn"].tolist() == pytest.approx([expect], rel=1e-9)
    c = m.contacts()
    assert len(c["id1"]) == 1 and c["bonded"][0] == 1
    assert c["overlap"][0] == pytest.approx(-gap, rel=1e-9)
    fon1 = c["fn"][0] if c["id1"][0] == ids[0] else -c["fn"][0]
    assert fon1[0] == pytest.approx(expect, rel=1e-9)
    assert m._engine.bonds_attached == 0       # no neighbour entry: evaluated on its own


def test_parallel_bond_rejoins_its_neighbour_entry():
    """Pulled beyond the cutoff and pushed back: while apart the bond has no neighbour entry,
    back together it is evaluated with its pair's contact again, its tension kn_b A gap all the
    way (the closing half compresses the bond below the rest gap, where the contact joins in)."""
    r, lam, kb = 0.005, 0.5, 1e9
    bond = ParallelBond(kn=kb, ks=kb, tensile_strength=1e12, cohesion=1e12, radius_multiplier=lam)
    m, ids = bonded_pair(bond, v=1.0)
    m.skin = 1e-4
    assert m._engine.bonds_attached == 1
    area = math.pi * (lam * r) ** 2
    m.cycle(2000)
    assert m._engine.bonds_attached == 0
    m.balls.velocity = [[0, 0, 0], [-1.0, 0, 0]]
    m.cycle(2500)                               # 0.5 mm closer than at the start
    assert m._engine.bonds_attached == 1
    gap = float(np.diff(m.balls.position[m.index_of(ids), 0])[0]) - 2 * r
    assert gap == pytest.approx(-5e-4, rel=1e-6)
    f0 = float(m.balls.force[m.index_of(ids[0])[0], 0])
    # bond and contact in compression: (kn_b A + kn) x overlap pushes ball 1 away (-x)
    assert f0 == pytest.approx((kb * area + 1e5) * gap, rel=1e-6)
    assert m.parallel_bonds()["fn"].tolist() == pytest.approx([kb * area * gap], rel=1e-6)


def test_parallel_bonds_turn_with_the_ball_order():
    """A bond is evaluated from its pair's neighbour entry, whose ends swap when the balls are
    renumbered: the bond's vector state flips with them.  The same bonded, moving cluster with
    and without a renumbering gives the same motion and the same bond state (to round-off)."""
    r = 0.002
    g = np.arange(3) * 2 * r
    pos = np.array([[x, y, z] for z in g for y in g for x in g])[::-1]
    vel = np.random.default_rng(7).normal(0, 2e-3, (len(pos), 3))
    omega = np.random.default_rng(8).normal(0, 0.5, (len(pos), 3))

    def run(renumber):
        m = seepdem.Model(threads=1)
        ids = m.add_balls(pos, r, velocity=vel)
        m.balls.angular_velocity = omega
        m.set_contact(ContactModel(normal=Linear(kn=1e5, ks=5e4), tangential=LinearSpring(0.5),
                                   bond=ParallelBond(kn=2e10, ks=1e10, tensile_strength=1e12, cohesion=1e12)))
        m.sort_interval = 0
        assert m.bond(gap=1e-12) == 54
        m.dt = 0.2 * m.critical_timestep()
        m.cycle(100)
        if renumber:
            m._engine.sort_now()
        m.cycle(300)
        assert m._engine.bonds_attached == 54
        order = {int(i): k for k, i in enumerate(m.balls.id)}
        return m, ids, order

    a, ids, oa = run(False)
    b, _, ob = run(True)
    pa, pb = a.parallel_bonds(), b.parallel_bonds()
    swapped = sum((oa[int(u)] < oa[int(w)]) != (ob[int(u)] < ob[int(w)]) for u, w in zip(pa["id1"], pa["id2"]))
    assert swapped > 10                       # the renumbering turned many pairs round
    assert pa["id1"].tolist() == pb["id1"].tolist() and pa["id2"].tolist() == pb["id2"].tolist()
    scale = {k: np.abs(pa[k]).max() for k in ("fn", "fs", "mt", "mb")}
    assert all(s > 0 for s in scale.values())
    for k in ("fn", "fs", "mt", "mb"):
        np.testing.assert_allclose(pb[k], pa[k], rtol=0, atol=1e-9 * scale[k])
    xa = a.balls.position[a.index_of(ids)]
    xb = b.balls.position[b.index_of(ids)]
    np.testing.assert_allclose(xb, xa, rtol=0, atol=1e-12)


def test_parallel_bonds_follow_renumbering_and_deletion():
    """Bonds are stored by ball index: a spatial sort renumbers them without changing their
    state, and deleting a ball deletes its bonds (and nothing else)."""
    r = 0.002
    g = np.arange(3) * 2 * r
    pos = np.array([[x, y, z] for z in g for y in g for x in g])[::-1]
    m = seepdem.Model(threads=1)
    ids = m.add_balls(pos, r, velocity=np.random.default_rng(1).normal(0, 1e-3, (len(pos), 3)))
    m.set_contact(ContactModel(normal=Linear(kn=1e5, ks=5e4), tangential=LinearSpring(0.5),
                               bond=ParallelBond(kn=2e10, ks=1e10, tensile_strength=1e12, cohesion=1e12)))
    assert m.bond(gap=1e-12) == 54
    assert m.bond(gap=1e-12) == 0          # bonding again adds nothing
    m.dt = 0.2 * m.critical_timestep()
    m.cycle(50)

    def table(mm):
        pb = mm.parallel_bonds()
        return {(int(a), int(b)): (fn, tuple(fs), mt, tuple(mb)) for a, b, fn, fs, mt, mb in
                zip(pb["id1"], pb["id2"], pb["fn"], pb["fs"], pb["mt"], pb["mb"])}

    before = table(m)
    assert len(before) == 54 and any(abs(v[0]) > 0 for v in before.values())
    m._engine.sort_now()
    assert not np.array_equal(m.balls.id, np.sort(m.balls.id))   # the sort renumbered them
    assert table(m) == before
    centre = int(ids[13])
    m.delete_balls([centre])
    after = table(m)
    assert len(after) == 54 - 6
    assert after == {k: v for k, v in before.items() if centre not in k}
