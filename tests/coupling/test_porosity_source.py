"""The optional porosity-change mass source of the coupled flow solve (Coupling(porosity_source=
True), METHOD.md ∇·q = −∂φ/∂t): the fluid the solids displace between two solves leaves
through the open faces, exactly the solid-volume change per unit time."""

import numpy as np
import pytest

import seepdem
from seepdem import LinearContact
from seepdem.coupling import Coupling
from seepdem.fluid import Impermeable, Pressure, make_grid

pytestmark = pytest.mark.filterwarnings("ignore::seepdem.fluid.FlowRegimeWarning")


def falling_column(seed=3, n=120):
    """Balls falling freely (no walls) through a column of cells and into it from above, so the
    cells' porosity changes and the grid gains solid."""
    rng = np.random.default_rng(seed)
    pos = np.stack([rng.uniform(0.01, 0.09, n), rng.uniform(0.01, 0.09, n), np.linspace(0.2, 0.6, n)], axis=1)
    m = seepdem.Model(threads=2)
    m.add_balls(pos, 0.003, 2600.0, velocity=np.tile([0.0, 0.0, -10.0], (n, 1)))
    m.set_contact(LinearContact(kn=1e5, ks=5e4, friction=0.5))
    m.dt = 4e-5
    return m, make_grid([0, 0, 0], [0.1, 0.1, 0.4], shape=(1, 1, 8))


@pytest.mark.parametrize("on", [True, False])
def test_displaced_fluid_leaves_through_the_open_faces(on):
    m, grid = falling_column()
    c = Coupling(m, grid, {"zmin": Impermeable(), "zmax": Pressure(0.0)}, gravity=None, porosity_source=on,
                 solve_every=50, warn=False)
    c.run(1)
    phi0, t0 = c.porosity.porosity.copy(), m.time - m.dt       # deposited and solved at step 0
    c.run(50)                                    # the solve at step 50 sees the change since step 0
    phi1, t1 = c.porosity.porosity, m.time - m.dt
    rec = c.solves[-1]
    assert rec.step == 50 and len(c.solves) == 2
    dvol = float(((phi1 - phi0) * grid.cell_volume).sum())   # fluid volume gained by the cells (< 0)
    assert dvol < -0.5 * float((np.abs(phi1 - phi0) * grid.cell_volume).sum())   # mostly solid coming in
    inflow = sum(rec.inflow.values())
    if on:
        expected = dvol / (t1 - t0)
        assert rec.source_rate == pytest.approx(-expected, rel=1e-12)
        assert inflow == pytest.approx(expected, rel=1e-8)
        assert rec.inflow["zmax"] < 0                         # displaced water leaves at the top
    else:
        assert rec.source_rate == 0.0
        assert abs(inflow) <= 1e-12


def test_porosity_source_arguments():
    m, grid = falling_column(n=5)
    with pytest.raises(ValueError, match="porosity_source = 'yes'"):
        Coupling(m, grid, {}, porosity_source="yes")
    with pytest.raises(ValueError, match="flow_options"):
        Coupling(m, grid, {}, porosity_source=True, flow_options={"source": 1.0})
