"""Openings and outlets: a hole passes smaller spheres and retains larger ones; mass is conserved."""
import numpy as np
import pytest

import seepdem
from seepdem import LinearContact


def funnel(hole, big, threads=2):
    m = seepdem.Model(threads=threads)
    L = 0.04
    m.add_wall("floor", [L / 2, L / 2, 0.0], [0, 0, 1], **hole)
    for name, p, n in [("xmin", [0, 0, 0], [1, 0, 0]), ("xmax", [L, 0, 0], [-1, 0, 0]),
                       ("ymin", [0, 0, 0], [0, 1, 0]), ("ymax", [0, L, 0], [0, -1, 0])]:
        m.add_wall(name, p, n)
    m.add_outlet([-1, -1, -1], [1, 1, -0.01])
    m.set_contact(LinearContact(kn=1e5, ks=5e4, friction=0.3, damping_normal=0.4))
    rng = np.random.default_rng(1)
    # small spheres (r 1 mm) pass a 6 mm-wide opening, big ones (r 4 mm) cannot
    small = np.column_stack([rng.uniform(0.002, L - 0.002, 40), rng.uniform(0.002, L - 0.002, 40),
                             np.linspace(0.01, 0.05, 40)])
    m.add_balls(small, 0.001, group="small")
    # a big ball dropped onto the opening must stay (and then plugs it)
    m.add_balls([[L / 2, L / 2, 0.006]] if big else np.zeros((0, 3)), 0.004, group="big")
    m.gravity = [0, 0, -9.81]
    m.local_damping = 0.0
    m.dt = 2e-6
    return m


@pytest.mark.parametrize("hole", [dict(hole_radius=0.003), dict(hole_size=(0.006, 0.006))])
@pytest.mark.parametrize("big", [False, True])
def test_opening_passes_small_retains_big(hole, big):
    m = funnel(hole, big)
    m0 = m.mass_by_group()
    for _ in range(15):
        m.cycle(10000)
        now, lost = m.mass_by_group(), m.mass_lost_by_group()
        for g in m0:          # conserved exactly, at every check
            assert now[g] + lost[g] == pytest.approx(m0[g], rel=1e-14)
    r = m.removed()
    names = m.group_names
    if big:
        assert np.sum(m.balls.group == m.group_index("big")) == 1
        assert m.balls.position[m.balls.group == m.group_index("big"), 2][0] > 0.0
        assert "big" not in {names[g] for g in r["group"]}
    else:
        assert {names[g] for g in r["group"]} == {"small"}
        assert len(r["id"]) >= 1
        assert np.all(m.balls.position[:, 2] > -0.01)
    assert np.all(np.diff(r["time"]) >= 0)


def test_ball_on_circular_rim_rests_at_the_geometric_height():
    """A ball of radius r on a circular hole of radius a sits at height sqrt(r^2 - a^2)."""
    m = seepdem.Model(threads=1)
    a, r = 0.003, 0.004
    m.add_wall("plate", [0, 0, 0], [0, 0, 1], hole_radius=a)
    m.set_contact(LinearContact(kn=1e6, ks=5e5, friction=0.3, damping_normal=0.5))
    m.add_balls([[0, 0, 0.0035]], r)
    m.gravity = [0, 0, -9.81]
    m.local_damping = 0.5
    m.dt = 2e-6
    m.cycle(50000)
    z = m.balls.position[0, 2]
    weight = m.balls.mass[0] * 9.81
    # the rim takes the weight; the elastic overlap is tiny
    assert z == pytest.approx(np.sqrt(r**2 - a**2), abs=2e-6)
    assert -m.walls["plate"].force[2] == pytest.approx(weight, rel=1e-3)
