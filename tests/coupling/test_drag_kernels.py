"""The C++ drag-law kernels (cpp/seepdem/coupling/fluid_force.hpp) against fluid/drag.py at
Reynolds numbers from 1e-3 to 1e4 and porosities on both sides of every branch, and the
selection of the law through the Coupling."""

import numpy as np
import pytest

import seepdem
from seepdem import LinearContact, _core
from seepdem.coupling import DRAGS, Coupling, fluid_forces
from seepdem.fluid import DRAG_LAWS, Pressure, Velocity, make_grid, particle_forces
from seepdem.fluid.drag import buoyancy_force, pressure_gradient_force

pytestmark = pytest.mark.filterwarnings("ignore::seepdem.fluid.FlowRegimeWarning")

CODES = {"di_felice": _core.DRAG_DI_FELICE, "gidaspow": _core.DRAG_GIDASPOW, "koch_hill": _core.DRAG_KOCH_HILL,
         "beetstra": _core.DRAG_BEETSTRA}
POROSITIES = np.array([0.05, 0.3, 0.45, 0.6, 0.79, 0.8, 0.81, 0.9, 0.99, 1.0])   # 0.6 is Koch-Hill's switch
RHO, MU = 1000.0, 1e-3


def ball_set(seed=0):
    """Balls spread over a row of cells (one porosity each) with radii and velocities such that the
    slip Reynolds number runs from about 1e-3 to 1e4 in every cell."""
    rng = np.random.default_rng(seed)
    nc = POROSITIES.size
    per = 24
    cell = np.repeat(np.arange(nc), per)
    n = cell.size
    x = np.stack([(cell + 0.5) * 0.1, np.full(n, 0.05), np.zeros(n)], axis=1)
    x[:, 2] = (np.arange(n) % per + 0.5) * (0.1 / per)       # balls 4 mm apart in z: no contacts
    r = rng.uniform(0.0005, 0.0015, n)
    speed = 10.0 ** rng.uniform(-6.0, 1.5, n)                 # |w|: Re = rho d |w| / mu ~ 1e-3 ... 1e4
    direction = rng.normal(size=(n, 3))
    direction /= np.linalg.norm(direction, axis=1)[:, None]
    return x, r, speed[:, None] * direction, cell


@pytest.mark.parametrize("law", DRAGS)
@pytest.mark.parametrize("interstitial", [False, True])
def test_kernel_matches_python_law(law, interstitial):
    x, r, slip, cell = ball_set(seed=CODES[law])
    nc = POROSITIES.size
    rng = np.random.default_rng(42)
    q = rng.normal(0.0, 0.01, (nc, 3))
    grad = rng.normal(0.0, 1e3, (nc, 3))
    rho_g = np.array([0.0, 0.0, -RHO * 9.81])
    u_cell = q / POROSITIES[:, None] if interstitial else q
    m = seepdem.Model(threads=2)
    m.add_balls(x, r, 2600.0, velocity=u_cell[cell] - slip)       # slip u - v as drawn
    m.set_contact(LinearContact(kn=1e5, ks=5e4, friction=0.5))
    e = m._engine
    _core.set_fluid_grid(e, [0.0, 0.0, 0.0], [0.1, 0.1, 0.1], [nc, 1, 1], RHO, MU, rho_g.tolist(),
                         _core.CLOSURE_DRAG, interstitial, CODES[law])
    _core.set_fluid_fields(e, np.ascontiguousarray(q), POROSITIES.copy(), np.ascontiguousarray(grad))
    got = fluid_forces(m)
    # the reference, in the engine's ball order
    b = m.balls
    c = np.floor(b.position[:, 0] / 0.1).astype(int)
    phi = POROSITIES[c]
    u = q[c] / phi[:, None] if interstitial else q[c]
    w = u - b.velocity
    ref = (DRAG_LAWS[law](b.radius, w, phi, RHO, MU) + pressure_gradient_force(b.radius, grad[c])
           + buoyancy_force(b.radius, RHO, rho_g / RHO))
    re = RHO * 2 * b.radius * np.linalg.norm(w, axis=1) / MU
    assert re.min() < 1e-2 and re.max() > 1e3            # the range the test claims
    scale = np.abs(ref).max(axis=1, keepdims=True)
    assert np.all(np.abs(got - ref) <= 1e-10 * scale), law
    # the drag part alone (pressure and buoyancy removed) is also held to 1e-10 of itself
    drag_ref = DRAG_LAWS[law](b.radius, w, phi, RHO, MU)
    drag_got = got - (ref - drag_ref)
    np.testing.assert_allclose(drag_got, drag_ref, rtol=1e-9,
                               atol=1e-10 * np.abs(ref).max(axis=1, keepdims=True).min())


@pytest.mark.parametrize("law", DRAGS)
def test_zero_slip_gives_pressure_and_buoyancy_only(law):
    m = seepdem.Model(threads=1)
    m.add_balls([[0.05, 0.05, 0.05]], 0.001, 2600.0, velocity=[[0.01, -0.02, 0.03]])
    m.set_contact(LinearContact(kn=1e5, ks=5e4, friction=0.5))
    e = m._engine
    _core.set_fluid_grid(e, [0.0, 0.0, 0.0], [0.1, 0.1, 0.1], [1, 1, 1], RHO, MU, [0.0, 0.0, -9810.0],
                         _core.CLOSURE_DRAG, False, CODES[law])
    grad = np.array([[100.0, 0.0, -50.0]])
    _core.set_fluid_fields(e, np.array([[0.01, -0.02, 0.03]]), np.array([0.4]), grad)
    vp = 4.0 / 3.0 * np.pi * 0.001**3
    np.testing.assert_allclose(fluid_forces(m)[0], -vp * (grad[0] + [0.0, 0.0, -9810.0]), rtol=1e-14)


@pytest.mark.parametrize("law", ["gidaspow", "koch_hill", "beetstra"])
def test_coupling_selects_the_law(law):
    """Through the Coupling: the C++ forces equal fluid.forces.particle_forces with that law."""
    rng = np.random.default_rng(11)
    n = 150
    pos = np.stack([rng.uniform(0.005, 0.095, n), rng.uniform(0.005, 0.095, n),
                    np.linspace(0.005, 0.195, n)], axis=1)
    m = seepdem.Model(threads=2)
    m.add_balls(pos, 0.0006, 2600.0, velocity=rng.normal(0.0, 0.01, (n, 3)))
    m.set_contact(LinearContact(kn=1e5, ks=5e4, friction=0.5))
    m.gravity = [0.0, 0.0, -9.81]
    grid = make_grid([0, 0, 0], [0.1, 0.1, 0.2], shape=(2, 2, 3))
    c = Coupling(m, grid, {"zmin": Velocity(0.01), "zmax": Pressure(0.0)}, drag=law, velocity="interstitial",
                 warn=False)
    c.solve()
    b = m.balls
    ref = particle_forces(grid, c.flow, c.medium, b.position, b.radius, b.velocity, velocity="interstitial", drag=law)
    got = fluid_forces(m)
    np.testing.assert_allclose(got, ref.total, rtol=1e-10, atol=1e-10 * np.abs(ref.total).max())
    # and the laws differ from Di Felice here (the selection is not a no-op)
    other = particle_forces(grid, c.flow, c.medium, b.position, b.radius, b.velocity, velocity="interstitial")
    assert np.abs(other.drag - ref.drag).max() > 1e-3 * np.abs(ref.drag).max()


def test_bad_drag_code_is_refused():
    m = seepdem.Model(threads=1)
    m.add_balls([[0.05, 0.05, 0.05]], 0.001, 2600.0)
    with pytest.raises(ValueError, match="drag = 7"):
        _core.set_fluid_grid(m._engine, [0.0] * 3, [0.1] * 3, [1, 1, 1], RHO, MU, [0.0] * 3, _core.CLOSURE_DRAG,
                             False, 7)
    grid = make_grid([0, 0, 0], [0.1, 0.1, 0.1], shape=1)
    with pytest.raises(ValueError, match="drag = 'stokes'"):
        Coupling(m, grid, {}, drag="stokes")


@pytest.mark.parametrize("law", ["di_felice", "beetstra"])
def test_interpolated_fields_are_exact_for_linear_fields(law):
    """With interpolation on, a flux and a pressure gradient that vary linearly between the cell
    centres reach each ball as their value at its centre (trilinear is exact there), and the
    drag law takes the porosity of the ball's own cell."""
    n = (4, 3, 5)
    h = np.array([0.02, 0.03, 0.025])
    centres = np.stack(np.meshgrid(*[(np.arange(k) + 0.5) * hh for k, hh in zip(n, h)], indexing="ij"),
                       axis=-1).reshape(-1, 3)
    a, B = np.array([0.01, -0.02, 0.03]), np.array([[0.1, 0.2, -0.1], [0.0, 0.3, 0.1], [-0.2, 0.1, 0.4]])
    g0, G = np.array([100.0, -50.0, 9810.0]), np.array([[1e3, 0, 2e3], [0, -1e3, 0], [5e2, 0, 1e3]])
    q = a + centres @ B.T
    grad = g0 + centres @ G.T
    rng = np.random.default_rng(3)
    phi = rng.uniform(0.35, 0.7, centres.shape[0])
    lo_in, hi_in = 0.5 * h, (np.array(n) - 0.5) * h          # between the outermost centres
    x = rng.uniform(lo_in, hi_in, (60, 3))
    m = seepdem.Model(threads=2)
    m.add_balls(x, 1e-4, 2600.0, velocity=rng.normal(0, 1e-3, (60, 3)))
    m.set_contact(LinearContact(kn=1e5, ks=5e4, friction=0.5))
    e = m._engine
    _core.set_fluid_grid(e, [0.0, 0.0, 0.0], h.tolist(), list(n), RHO, MU, [0.0, 0.0, -RHO * 9.81],
                         _core.CLOSURE_DRAG, False, CODES[law])
    _core.set_fluid_fields(e, np.ascontiguousarray(q), phi.copy(), np.ascontiguousarray(grad))
    plain = fluid_forces(m).copy()
    _core.set_fluid_interpolation(e, True)
    got = fluid_forces(m)
    b = m.balls
    cell = np.floor(b.position / h).astype(int)
    c = (cell[:, 0] * n[1] + cell[:, 1]) * n[2] + cell[:, 2]
    u = a + b.position @ B.T
    gp = g0 + b.position @ G.T
    ref = (DRAG_LAWS[law](b.radius, u - b.velocity, phi[c], RHO, MU) + pressure_gradient_force(b.radius, gp)
           + buoyancy_force(b.radius, RHO, np.array([0.0, 0.0, -9.81])))
    scale = np.abs(ref).max(axis=1, keepdims=True)
    assert np.all(np.abs(got - ref) <= 1e-9 * scale)
    assert np.abs(plain - ref).max() > 1e-3 * np.abs(ref).max()    # the cell values alone differ
    with pytest.raises(ValueError, match="interpolate = True: only with closure 'drag'"):
        Coupling(m, make_grid([0, 0, 0], [0.08, 0.09, 0.125], shape=n), {"zmin": Pressure(1.0)},
                 closure="momentum", interpolate=True)
