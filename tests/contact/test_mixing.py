"""Materials per group and the mixing rules that make a pair's contact model from two."""
import math

import numpy as np
import pytest

import seepdem
from seepdem import ContactModel, Linear, LinearContact, LinearSpring, Material, mix
from test_models import contact_time_and_restitution   # the same impact loop as the Hertz tests

RHO = 2600.0


def mass(r):
    return RHO * 4.0 / 3.0 * math.pi * r**3


def two_group_pair(mat_a, mat_b, r=0.005, overlap=1e-5):
    """A ball of group a pressed on a ball of group b (both held), with materials a and b."""
    m = seepdem.Model(threads=1)
    ia = m.add_balls([[0, 0, 0]], r, group="a")
    ib = m.add_balls([[2 * r - overlap, 0, 0]], r, group="b")
    m.set_material("a", mat_a)
    m.set_material("b", mat_b)
    m.fix(np.concatenate([ia, ib]))
    m.dt = 1e-7
    return m, ia, ib


def test_linear_springs_mix_in_series():
    ka, kb, ov = 2e5, 6e5, 1e-5
    m, ia, ib = two_group_pair(Material(kn=ka, ks=ka / 2), Material(kn=kb, ks=kb / 2), overlap=ov)
    c = m.contacts()
    series = ka * kb / (ka + kb)
    assert c["kn"].tolist() == pytest.approx([series], rel=1e-12)
    assert c["ks"].tolist() == pytest.approx([series / 2], rel=1e-12)
    # the force on ball a is the series spring times the overlap, pointing away from b
    fa = m.balls.force[m.index_of(ia)[0]]
    assert fa[0] == pytest.approx(-series * ov, rel=1e-9)
    # two bodies of one material: half its stiffness
    assert m.pair_model("a", "a").normal.kn == pytest.approx(ka / 2)


def test_hertz_between_two_materials_contact_duration():
    """Head-on impact of a stiff and a soft sphere: duration 2.87 (m*^2/(R* E*^2 v))^(1/5)
    with 1/E* = (1 - nu1^2)/E1 + (1 - nu2^2)/E2 (Johnson 1985)."""
    r, v = 0.005, 0.5
    e1, n1, e2, n2 = 2e9, 0.25, 5e7, 0.45
    m = seepdem.Model(threads=1)
    m.add_balls([[-r - 1e-5, 0, 0]], r, RHO, group="stiff", velocity=[[v, 0, 0]])
    m.add_balls([[r + 1e-5, 0, 0]], r, RHO, group="soft", velocity=[[-v, 0, 0]])
    m.set_material("stiff", Material(young=e1, poisson=n1, friction=0.5))
    m.set_material("soft", Material(young=e2, poisson=n2, friction=0.3))
    es = 1.0 / ((1 - n1**2) / e1 + (1 - n2**2) / e2)
    t_c = 2.87 * ((mass(r) / 2) ** 2 / ((r / 2) * es**2 * 2 * v)) ** 0.2
    duration, _ = contact_time_and_restitution(m, v, t_c / 2000)
    assert duration == pytest.approx(t_c, rel=0.02)
    model = m.pair_model("stiff", "soft")
    assert model.normal.effective_moduli[0] == pytest.approx(es, rel=1e-12)
    assert model.tangential.friction == 0.3


def test_wall_material_and_smaller_friction_on_an_incline():
    """A sliding ball (rotation held) of friction 0.6 on a wall of friction 0.2, inclined by
    30 degrees: the pair slides with a = g (sin - 0.2 cos), the smaller coefficient."""
    th, g, r = math.radians(30.0), 9.81, 0.005
    m = seepdem.Model(threads=1)
    nrm = np.array([-math.sin(th), 0.0, math.cos(th)])
    m.add_wall("slope", [0, 0, 0], nrm)
    m.set_material("default", Material(kn=2e5, friction=0.6, restitution=0.5))
    m.set_material("wall", Material(kn=2e5, friction=0.2, restitution=0.5))
    kn = 1e5   # the ball and the wall in series
    ids = m.add_balls([(r - mass(r) * g * math.cos(th) / kn) * nrm], r, RHO)
    m.fix(ids, ["rx", "ry", "rz"])
    m.gravity = [0, 0, -g]
    m.dt = 2e-6
    m.cycle(5000)
    x0, v0 = m.balls.position[0].copy(), m.balls.velocity[0].copy()
    steps = 20000
    m.cycle(steps)
    t = steps * m.dt
    down = -np.array([math.cos(th), 0, math.sin(th)])
    s = float(np.dot(m.balls.position[0] - x0, down))
    a = g * (math.sin(th) - 0.2 * math.cos(th))
    assert s == pytest.approx(float(np.dot(v0, down)) * t + 0.5 * a * t**2, rel=0.01)


def test_restitution_mixes_as_geometric_mean():
    mm = mix(Material(kn=1e5, restitution=0.9), Material(kn=1e5, restitution=0.4))
    assert mm.damping.normal == pytest.approx(seepdem.damping_ratio(math.sqrt(0.9 * 0.4)), rel=1e-12)


def test_pairs_without_a_mixing_rule_are_refused_naming_both():
    m = seepdem.Model(threads=1)
    m.add_balls([[0, 0, 0]], 0.005, group="rock")
    m.add_balls([[0.02, 0, 0]], 0.005, group="clay")
    m.set_material("rock", Material(kn=1e5, rolling_friction=0.1))
    with pytest.raises(ValueError, match=r"'rock'.*'clay'|'clay'.*'rock'"):
        m.set_material("clay", Material(young=1e8, poisson=0.3))
    with pytest.raises(ValueError, match="rolling_friction.*'rock'.*'clay'"):
        m.set_material("clay", Material(kn=1e5))
    # an explicit model for the pair takes precedence, so the material is then accepted
    explicit = LinearContact(kn=3e4, friction=0.1)
    m.set_contact(explicit, between=("rock", "clay"))
    m.set_material("clay", Material(kn=1e5))
    assert m.pair_model("rock", "clay") is explicit
    assert m.pair_model("clay", "clay").normal.kn == pytest.approx(5e4)


@pytest.mark.parametrize("kw, key", [
    (dict(), "either kn"),
    (dict(kn=1e5, young=1e8), "either kn"),
    (dict(kn=-1.0), "Material.kn"),
    (dict(young=1e8), "Material.poisson"),
    (dict(young=1e8, poisson=0.6), "Material.poisson"),
    (dict(kn=1e5, friction=-0.1), "Material.friction"),
    (dict(kn=1e5, restitution=1.5), "Material.restitution"),
])
def test_material_rejects_bad_input(kw, key):
    with pytest.raises(ValueError, match=key):
        Material(**kw)


def test_explicit_default_model_still_applies_where_materials_are_missing():
    m = seepdem.Model(threads=1)
    m.add_balls([[0, 0, 0]], 0.005, group="a")
    m.add_balls([[0.02, 0, 0]], 0.005, group="b")
    default = ContactModel(normal=Linear(kn=1e5), tangential=LinearSpring(0.4))
    m.set_contact(default)
    m.set_material("a", Material(kn=4e5))
    assert m.pair_model("a", "b") is default          # b has no material
    assert m.pair_model("a", "a").normal.kn == pytest.approx(2e5)
