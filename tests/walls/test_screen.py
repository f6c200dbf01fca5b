"""A screen wall (a sieve): balls smaller than its opening radius pass through it anywhere, larger
ones rest on it as on a solid wall; with an outlet behind it the ones that pass are removed and
counted."""
import numpy as np
import pytest

import seepdem
from seepdem import LinearContact
from seepdem.io import case as C

KN = 1e5


def sieve(screen, threads=1):
    m = seepdem.Model(threads=threads)
    L = 0.04
    m.add_wall("floor", [L / 2, L / 2, 0.0], [0, 0, 1], screen=screen)
    for name, p, n in [("xmin", [0, 0, 0], [1, 0, 0]), ("xmax", [L, 0, 0], [-1, 0, 0]),
                       ("ymin", [0, 0, 0], [0, 1, 0]), ("ymax", [0, L, 0], [0, -1, 0])]:
        m.add_wall(name, p, n)
    m.add_outlet([-1, -1, -1], [1, 1, -0.01])
    m.set_contact(LinearContact(kn=KN, ks=5e4, friction=0.3, damping_normal=0.5))
    # small balls (r 1 mm) spread over the whole floor, big ones (r 3 mm) in between
    small = [[x, y, 0.004] for x in (0.006, 0.02, 0.034) for y in (0.006, 0.02, 0.034)]
    m.add_balls(small, 0.001, group="small")
    m.add_balls([[0.013, 0.013, 0.008], [0.027, 0.027, 0.008]], 0.003, group="big")
    m.gravity = [0, 0, -9.81]
    m.dt = 2e-6
    return m


def test_screen_passes_the_small_balls_everywhere_and_holds_the_big_ones():
    m = sieve(screen=0.002)
    assert m.walls["floor"].screen == 0.002
    m0 = m.mass_by_group()
    m.cycle(60000)
    lost = m.mass_lost_by_group()
    # every small ball fell through the screen (wherever it stood) into the outlet
    assert lost["small"] == pytest.approx(m0["small"], rel=1e-12)
    assert lost["big"] == 0.0
    # the big ones rest on it as on a solid plane: height r - m g / kn
    big = m.balls.group == m.group_index("big")
    mass = m.balls.mass[big]
    np.testing.assert_allclose(m.balls.position[big, 2], 0.003 - mass * 9.81 / KN, rtol=1e-6)


def test_a_screen_finer_than_every_ball_is_a_solid_wall():
    m = sieve(screen=0.0005)
    m.cycle(60000)
    assert sum(m.mass_lost_by_group().values()) == 0.0
    small = m.balls.group == m.group_index("small")
    np.testing.assert_allclose(m.balls.position[small, 2], 0.001 - m.balls.mass[small] * 9.81 / KN, rtol=1e-6)


def test_screen_refused():
    m = seepdem.Model()
    with pytest.raises(ValueError, match="screen = -0.001: must be a finite number > 0"):
        m.add_wall("floor", [0, 0, 0], [0, 0, 1], screen=-0.001)


@pytest.mark.parametrize("wall,match", [
    ('kind = "box"\nlo = [0, 0, 0]\nhi = [0.01, 0.01, 0.01]\nscreen = 0.001', "walls[0].screen: not a key of kind 'box'"),
    ('kind = "cylinder"\nname = "c"\npoint = [0, 0, 0]\nradius = 0.01\nscreen = 0.001',
     "walls[0].screen: not a key of kind 'cylinder'"),
    ('kind = "plane"\nname = "f"\npoint = [0, 0, 0]\nnormal = [0, 0, 1]\nscreen = 0.0', "walls[0].screen = 0.0"),
])
def test_screen_case_key_refused(wall, match):
    text = f"""
[case]
name = "s"
[specimen]
lo = [0.0, 0.0, 0.0]
hi = [0.01, 0.01, 0.01]
porosity = 0.9
walls = false
[groups.a]
radius = 0.001
fraction = 1.0
[[contacts]]
normal = {{ model = "linear", kn = 1e4 }}
[[walls]]
{wall}
[run]
steps = 10
"""
    with pytest.raises(C.CaseError, match=match.replace("[", r"\[").replace("]", r"\]")):
        C.resolve(C.tomllib.loads(text))
