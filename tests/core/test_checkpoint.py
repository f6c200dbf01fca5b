"""Checkpoints: a model saved at step k and continued equals the run that never stopped, bit
for bit (same thread count), with servos, bonds, outlets, sorts and rebuilds in between."""
import pickle

import numpy as np
import pytest

import seepdem
from seepdem import ContactModel, Linear, LinearSpring, ParallelBond, RRLinear, Viscous


def busy_model(threads=2, seed=3):
    """Balls falling into a box with a servo lid, a hole in the floor over an outlet, rolling
    resistance everywhere and a bonded cluster in the middle."""
    rng = np.random.default_rng(seed)
    m = seepdem.Model(threads=threads)
    n = 400
    pos = rng.uniform([0.004, 0.004, 0.004], [0.056, 0.056, 0.1], (n, 3))
    rad = rng.uniform(0.0015, 0.003, n)
    keep = np.ones(n, bool)
    for i in range(n):   # drop overlapping starts
        if keep[i]:
            d = np.linalg.norm(pos[i + 1:] - pos[i], axis=1) < rad[i + 1:] + rad[i]
            keep[i + 1:][d] = False
    m.add_balls(pos[keep], rad[keep], velocity=rng.normal([0, 0, -0.8], 0.05, (keep.sum(), 3)))
    m.add_balls([[0.03, 0.03, 0.05], [0.0345, 0.03, 0.05], [0.03, 0.0345, 0.05]], 0.00225, group="block")
    for name, p, nrm in [("xmin", [0, 0, 0], [1, 0, 0]), ("xmax", [0.06, 0, 0], [-1, 0, 0]),
                         ("ymin", [0, 0, 0], [0, 1, 0]), ("ymax", [0, 0.06, 0], [0, -1, 0])]:
        m.add_wall(name, p, nrm)
    m.add_wall("floor", [0.03, 0.03, 0.0], [0, 0, 1], size=(0.06, 0.06), hole_radius=0.008)
    roof = m.add_wall("roof", [0, 0, 0.12], [0, 0, -1])
    m.add_outlet([0.0, 0.0, -0.05], [0.06, 0.06, -0.001])
    base = dict(normal=Linear(kn=2e4, ks=1e4), damping=Viscous(0.3, 0.0), tangential=LinearSpring(0.5),
                rolling=RRLinear(0.2))
    m.set_contact(ContactModel(**base))
    m.set_contact(ContactModel(**base, bond=ParallelBond(kn=5e8, ks=2e8, tensile_strength=2e4, cohesion=2e4)),
                  between=("block", "block"))
    assert m.bond(group="block", gap=1e-4) >= 2
    roof.servo(2e3, area=0.06 * 0.06, max_velocity=0.5)
    m.gravity = [0, 0, -9.81]
    m.local_damping = 0.1
    m.dt = 2e-5
    m.allow_large_timestep = True
    return m


def state(m):
    return {
        "id": m.balls.id.copy(), "pos": m.balls.position.copy(), "vel": m.balls.velocity.copy(),
        "omega": m.balls.angular_velocity.copy(), "force": m.balls.force.copy(), "torque": m.balls.torque.copy(),
        "walls": np.array([w.position for w in m.walls.values()]),
        "removed": m.removed()["id"].copy(), "breaks": m.bond_breaks()["id1"].copy(),
        "time": m.time, "step": m.step,
    }


def assert_identical(a, b):
    for k in a:
        assert np.array_equal(a[k], b[k]), k


def test_restart_is_bit_identical():
    m = busy_model()
    m.cycle(1500)
    saved = pickle.dumps(m)
    m.cycle(3000)
    ref = state(m)
    s = m.stats()
    assert s["builds"] > 10                      # rebuilds and sorts happened after the save
    r = pickle.loads(saved)
    assert r.step == 1500
    r.cycle(3000)
    assert_identical(ref, state(r))
    assert r.walls["roof"].servo_active
    assert len(ref["removed"]) > 0 and len(ref["breaks"]) > 0


def test_restart_through_a_file_and_the_api(tmp_path):
    m = busy_model(threads=1)
    m.cycle(200)
    path = tmp_path / "ck.pkl"
    m.save(path)
    assert not list(tmp_path.glob(".*part"))     # written atomically, no leftovers
    m.cycle(400)
    r = seepdem.Model.load(path)
    r.cycle(400)
    assert_identical(state(m), state(r))
    # the restored model keeps its Python-side set-up: groups, walls, contact models
    assert r.group_names == m.group_names
    assert r.pair_model("block", "block").bond is not None
    assert r.walls["floor"].kind == "rectangle"


def test_damaged_checkpoints_are_refused(tmp_path):
    m = busy_model(threads=1)
    blob = m._engine.save_state()
    e = seepdem._core.Engine()
    with pytest.raises(RuntimeError, match="truncated"):
        e.load_state(blob[: len(blob) // 2])
    with pytest.raises(RuntimeError, match="not a seepdem engine state"):
        e.load_state(b"x" * 64)
    assert e.size == 0                           # a failed load leaves the engine as it was
    bad = tmp_path / "bad.pkl"
    bad.write_bytes(b"not a pickle")
    with pytest.raises(ValueError, match="not a readable seepdem checkpoint"):
        seepdem.Model.load(bad)
    with pytest.raises(FileNotFoundError, match="no such checkpoint"):
        seepdem.Model.load(tmp_path / "missing.pkl")
