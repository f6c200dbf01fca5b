"""The threaded sum of the fluid force over the balls (the momentum-balance record of each
solve) against the per-ball forces summed by numpy, for both closures and several thread counts."""

import numpy as np
import pytest

import seepdem
from seepdem import LinearContact, _core
from seepdem.coupling import Coupling, fluid_forces
from seepdem.fluid import Pressure, Velocity, make_grid

pytestmark = pytest.mark.filterwarnings("ignore::seepdem.fluid.FlowRegimeWarning")


def bed(threads, seed=7, n=500):
    rng = np.random.default_rng(seed)
    pos = rng.uniform([0.0, 0.0, -0.02], [0.1, 0.1, 0.22], (n, 3))      # some balls outside the grid
    m = seepdem.Model(threads=threads)
    m.add_balls(pos, rng.uniform(0.001, 0.003, n), 2600.0, velocity=rng.normal(0.0, 0.02, (n, 3)))
    m.set_contact(LinearContact(kn=1e5, ks=5e4, friction=0.5))
    m.gravity = [0.0, 0.0, -9.81]
    return m


@pytest.mark.parametrize("closure", ["drag", "momentum"])
@pytest.mark.parametrize("threads", [1, 3])
def test_force_sum_matches_per_ball_forces(closure, threads):
    m = bed(threads)
    grid = make_grid([0, 0, 0], [0.1, 0.1, 0.2], shape=(2, 2, 4))
    c = Coupling(m, grid, {"zmin": Velocity(0.01), "zmax": Pressure(0.0)}, closure=closure, warn=False)
    c.solve()
    total, vol = _core.fluid_force_sum(m._engine)
    f = fluid_forces(m)
    inside = grid.contains(m.balls.position)
    assert (~inside).any()
    np.testing.assert_allclose(total, f[inside].sum(axis=0), rtol=1e-12, atol=1e-12 * np.abs(f).sum())
    assert vol == pytest.approx((4 / 3 * np.pi * m.balls.radius[inside] ** 3).sum(), rel=1e-13)
    again = _core.fluid_force_sum(m._engine)
    assert again[0] == total and again[1] == vol          # deterministic
    rec = c.solves[-1]
    g = np.array([0.0, 0.0, -9.81])
    np.testing.assert_allclose(rec.fluid_on_solid, np.asarray(total) + vol * 1000.0 * g, rtol=1e-12)
