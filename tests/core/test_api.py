"""Bad arguments are refused with messages that name the argument and what is allowed."""
import numpy as np
import pytest

import seepdem
from seepdem import LinearContact


@pytest.fixture
def m():
    model = seepdem.Model(threads=1)
    model.set_contact(LinearContact(kn=1e5, ks=5e4))
    return model


def test_negative_radius(m):
    with pytest.raises(ValueError, match=r"radius = -0\.001: every radius must be > 0"):
        m.add_balls([[0, 0, 0]], -0.001)


def test_nan_position(m):
    with pytest.raises(ValueError, match="position: every value must be finite, got nan"):
        m.add_balls([[0, np.nan, 0]], 0.001)


def test_bad_shape(m):
    with pytest.raises(ValueError, match=r"position: expected shape \(N, 3\)"):
        m.add_balls([[0, 0]], 0.001)


def test_zero_normal(m):
    with pytest.raises(ValueError, match="normal = .*must be a non-zero vector"):
        m.add_wall("w", [0, 0, 0], [0, 0, 0])


def test_duplicate_wall(m):
    m.add_wall("w", [0, 0, 0], [0, 0, 1])
    with pytest.raises(ValueError, match="a wall of that name exists"):
        m.add_wall("w", [0, 0, 1], [0, 0, 1])


def test_unknown_group(m):
    m.add_balls([[0, 0, 0]], 0.001, group="sand")
    with pytest.raises(KeyError, match=r"group 'clay' is unknown; groups are \['wall', 'sand'\]"):
        m.set_body_force("clay", [0, 0, 1])


def test_contact_parameter_errors():
    with pytest.raises(ValueError, match="exactly one of kn"):
        LinearContact()
    with pytest.raises(ValueError, match=r"LinearSpring.friction = -0.1: must be a finite number >= 0"):
        LinearContact(kn=1, friction=-0.1)
    with pytest.raises(ValueError, match=r"Viscous.normal = 1.5: must lie in \[0.0, 1.0\)"):
        LinearContact(kn=1, damping_normal=1.5)
    with pytest.raises(ValueError, match="ks is derived from emod"):
        LinearContact(emod=1e9, ks=3)


def test_dt_and_threads(m):
    with pytest.raises(ValueError, match=r"dt = 0: must be a finite number > 0"):
        m.dt = 0
    with pytest.raises(ValueError, match="threads = 0"):
        m.threads = 0
    m.add_balls([[0, 0, 0]], 0.001)
    with pytest.raises(ValueError, match="dt is not set"):
        m.cycle(1)


def test_missing_contact_model_is_reported():
    m = seepdem.Model(threads=1)
    m.add_balls([[0, 0, 0], [0.0019, 0, 0]], 0.001)
    m.dt = 1e-7
    m.allow_large_timestep = True
    with pytest.raises(RuntimeError, match="no contact model between them"):
        m.cycle(1)


def test_group_pair_models(m):
    """A model set for one pair of groups overrides the default for that pair only."""
    a = m.add_balls([[0, 0, 0]], 0.001, group="a")
    b = m.add_balls([[0.0019, 0, 0]], 0.001, group="b")
    c = m.add_balls([[0.0, 0.0019, 0]], 0.001, group="a")
    m.set_contact(LinearContact(kn=3e5, ks=1e5), between=("a", "b"))
    con = m.contacts()
    kn = {(min(p), max(p)): k for p, k in zip(zip(con["id1"], con["id2"]), con["kn"])}
    assert kn[(a[0], b[0])] == 3e5
    assert kn[(a[0], c[0])] == 1e5


def test_wall_group_model(m):
    m.set_contact(LinearContact(kn=7e5, ks=1e5), between=("default", "wall"))
    m.add_wall("floor", [0, 0, 0], [0, 0, 1])
    m.add_balls([[0, 0, 0.0009]], 0.001)
    assert m.contacts()["kn"][0] == 7e5
    assert m.contacts()["id2"][0] == -1


def test_threads_env(monkeypatch):
    monkeypatch.setenv("SEEPDEM_NUM_THREADS", "1")
    assert seepdem.Model().threads == 1
    monkeypatch.setenv("SEEPDEM_NUM_THREADS", "zero")
    with pytest.raises(ValueError, match="SEEPDEM_NUM_THREADS = 'zero'"):
        seepdem.Model()


def test_views_are_zero_copy(m):
    m.add_balls([[0, 0, 0]], 0.001)
    v = m.balls.velocity
    v[0, 1] = 2.5
    assert m.balls.velocity[0, 1] == 2.5
    assert np.shares_memory(m.balls.position, m.balls.position)
