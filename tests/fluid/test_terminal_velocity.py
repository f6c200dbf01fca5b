"""A single sphere settling in still water through the public DEM API reaches the terminal
velocity its drag law predicts (issue 5: within 2 %). The fluid force is applied from Python
every step through ``balls.applied_force``."""

import numpy as np
import pytest

import seepdem
from seepdem.fluid import drag

RHO, MU, G = 1000.0, 1.0e-3, 9.81


@pytest.mark.parametrize("law,radius", [("di_felice", 0.003), ("di_felice", 0.0005), ("beetstra", 0.001)])
def test_single_sphere_reaches_terminal_velocity(law, radius):
    rho_p = 2600.0
    v_t = drag.terminal_velocity(radius, rho_p, RHO, MU, gravity=G, law=law, porosity=1.0)
    tau = v_t / G  # time scale of the approach to v_t
    m = seepdem.Model(threads=1)
    m.add_balls([[0.0, 0.0, 0.0]], radius, density=rho_p)
    m.gravity = (0.0, 0.0, -G)
    m.local_damping = 0.0
    m.allow_large_timestep = True  # no contacts: nothing limits the step but the drag
    m.dt = tau / 200.0
    f_law = drag.DRAG_LAWS[law]
    buoy = drag.buoyancy_force([radius], RHO, [0.0, 0.0, -G])
    for _ in range(int(12 * tau / m.dt)):
        v = m.balls.velocity  # still water: the slip is −v
        m.balls.applied_force = f_law([radius], -v, 1.0, RHO, MU) + buoy
        m.cycle(1)
    vz = -float(m.balls.velocity[0, 2])
    assert vz == pytest.approx(v_t, rel=0.02)
    np.testing.assert_allclose(m.balls.velocity[0, :2], 0.0, atol=1e-12)
