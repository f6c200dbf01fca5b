"""Two-way coupling: the C++ fluid force against fluid/forces.py, the momentum-consistent closure
on a fixed bed, a single ball in an upward flow, determinism, and solve failures."""

import numpy as np
import pytest

import seepdem
from seepdem import LinearContact
from seepdem.coupling import Coupling, CouplingError, couple, fluid_forces, push_fields
from seepdem.fluid import (
    Fluid,
    Impermeable,
    Pressure,
    Velocity,
    compute_porosity,
    make_grid,
    make_medium,
    particle_forces,
    solve_flow,
)
from seepdem.fluid.drag import terminal_velocity

# these are force and balance checks on small beds under large pressure drops: the Darcy regime
# warning that the coupling passes on (warn=True) is expected there
pytestmark = pytest.mark.filterwarnings("ignore::seepdem.fluid.FlowRegimeWarning")


def random_bed(seed=5, n=300, threads=1):
    """Non-overlapping random spheres in a 0.1 x 0.1 x 0.2 m box, with random velocities."""
    rng = np.random.default_rng(seed)
    pos, rad = [], []
    while len(pos) < n:
        r = rng.uniform(0.002, 0.006)
        x = rng.uniform(r, np.array([0.1, 0.1, 0.2]) - r)
        if not pos or np.all(np.linalg.norm(np.asarray(pos) - x, axis=1) >= np.asarray(rad) + r):
            pos.append(x)
            rad.append(r)
    m = seepdem.Model(threads=threads)
    m.add_balls(np.asarray(pos), np.asarray(rad), 2600.0, velocity=rng.normal(0.0, 0.05, (n, 3)))
    m.set_contact(LinearContact(kn=1e5, ks=5e4, friction=0.5))
    return m


@pytest.mark.parametrize("closure", ["drag", "momentum"])
@pytest.mark.parametrize("velocity", ["superficial", "interstitial"])
def test_cpp_force_matches_python(closure, velocity):
    m = random_bed()
    m.gravity = [0.0, 0.0, -9.81]
    grid = make_grid([0, 0, 0], [0.1, 0.1, 0.2], shape=(2, 3, 5))
    b = m.balls
    por = compute_porosity(grid, b.position, b.radius, warn=False)
    med = make_medium(por)
    flow = solve_flow(grid, med, {"zmin": Velocity(0.02), "zmax": Pressure(0.0), "xmin": Pressure(50.0)},
                      gravity=m.gravity, regime="forchheimer", warn=False)
    push_fields(m, grid, flow, med, velocity=velocity, closure=closure)
    got = fluid_forces(m)
    ref = particle_forces(grid, flow, med, b.position, b.radius, b.velocity, velocity=velocity, closure=closure)
    scale = np.abs(ref.total).max()
    assert scale > 0
    np.testing.assert_allclose(got, ref.total, rtol=1e-10, atol=1e-10 * scale)
    # the force evaluation of the cycle adds exactly that (no contacts: balls apart, no walls)
    m.gravity = [0.0, 0.0, 0.0]
    m.invalidate()
    contact_free = m.balls.force.copy()     # (the engine may have re-sorted the balls)
    np.testing.assert_allclose(contact_free, fluid_forces(m), rtol=1e-12, atol=1e-12 * scale)
    np.testing.assert_allclose(np.sort(contact_free[:, 2]), np.sort(got[:, 2]), rtol=1e-12, atol=1e-12 * scale)


def test_balls_outside_the_grid_get_no_force():
    m = random_bed(n=60)
    grid = make_grid([0, 0, 0], [0.1, 0.1, 0.1], shape=(1, 1, 2))
    b = m.balls
    med = make_medium(compute_porosity(grid, b.position, b.radius, warn=False))
    flow = solve_flow(grid, med, {"zmin": Pressure(100.0), "zmax": Pressure(0.0)}, warn=False)
    push_fields(m, grid, flow, med, velocity="superficial", closure="drag")
    f = fluid_forces(m)
    out = ~grid.contains(b.position)
    assert out.any() and (~out).any()
    assert np.all(f[out] == 0.0)
    assert np.all(np.abs(f[~out]).sum(axis=1) > 0)


def lattice_bed(threads=1, side=8, r=0.005, s=0.0105):
    """A fixed simple-cubic bed, side^3 balls not touching, cells of 4 x 4 x 4 balls."""
    g = (np.arange(side) + 0.5) * s
    pos = np.array([[x, y, z] for x in g for y in g for z in g])
    m = seepdem.Model(threads=threads)
    ids = m.add_balls(pos, r, 2600.0)
    m.set_contact(LinearContact(kn=1e5, ks=5e4, friction=0.5))
    m.fix(ids)
    m.dt = 1e-5
    L = side * s
    return m, make_grid([0, 0, 0], [L, L, L], shape=(2, 2, 2)), L


def test_momentum_closure_fixed_bed_sums_to_pressure_drop():
    m, grid, L = lattice_bed()
    dp = 500.0
    c = couple(m, grid, {"zmin": Pressure(dp), "zmax": Pressure(0.0)}, closure="momentum", steps=250,
               solve_every=100, porosity_every=50)
    assert [s.step for s in c.solves] == [0, 100, 200]
    total = m.balls.force.sum(axis=0)
    expected = dp * L * L
    assert abs(total[2] - expected) <= 5e-3 * expected
    assert np.all(np.abs(total[:2]) <= 1e-9 * expected)
    for s in c.solves:
        assert s.relative_imbalance < 1e-9
    assert c.timers["dem"] > 0 and c.timers["solve"] > 0


def test_momentum_closure_random_bed():
    m = random_bed(seed=2, n=400)
    m.fix(m.balls.id)
    m.dt = 1e-5
    grid = make_grid([0, 0, 0], [0.1, 0.1, 0.2], shape=(2, 2, 4))
    dp = 500.0
    c = couple(m, grid, {"zmin": Pressure(dp), "zmax": Pressure(0.0)}, closure="momentum", steps=5)
    total = m.balls.force.sum(axis=0)
    assert c.solves[0].relative_imbalance < 1e-9
    assert abs(total[2] - dp * 0.01) <= 5e-3 * dp * 0.01


def test_drag_closure_reports_its_imbalance():
    m, grid, L = lattice_bed()
    c = couple(m, grid, {"zmin": Pressure(500.0), "zmax": Pressure(0.0)}, closure="drag", steps=10)
    rec = c.solves[0]
    assert rec.relative_imbalance > 1e-3   # Di Felice + pressure gradient is not momentum-consistent
    np.testing.assert_allclose(rec.pressure_drop_force[2], 500.0 * L * L, rtol=1e-9)


@pytest.mark.parametrize("velocity", ["superficial", "interstitial"])
def test_single_ball_in_upward_flow_reaches_drag_law_velocity(velocity):
    r, rho_p, U = 0.001, 2600.0, 0.3
    water = Fluid()
    m = seepdem.Model(threads=1)
    m.add_balls([[0.01, 0.01, 0.05]], r, rho_p)
    m.gravity = [0.0, 0.0, -9.81]
    m.dt = 1e-4
    grid = make_grid([0, 0, 0], [0.02, 0.02, 0.2], shape=(1, 1, 1))
    c = couple(m, grid, {"zmin": Velocity(U), "zmax": Pressure(0.0)}, velocity=velocity, steps=3000,
               solve_every=100, medium_options={"model": "constant", "permeability": 1.0})
    phi = float(c.medium.porosity.ravel()[0])
    u = U if velocity == "superficial" else U / phi
    w_t = terminal_velocity(r, rho_p, water.density, water.viscosity, 9.81, porosity=phi)
    vz = m.balls.velocity[0, 2]
    assert grid.contains(m.balls.position).all()
    assert abs((u - vz) - w_t) <= 2e-3 * w_t


def run_dropping_bed(threads, closure="drag"):
    m = random_bed(seed=9, n=250, threads=threads)
    m.gravity = [0.0, 0.0, -9.81]
    m.add_box_walls([0, 0, 0], [0.1, 0.1, 0.2])
    m.dt = 2e-5
    grid = make_grid([0, 0, 0], [0.1, 0.1, 0.2], shape=(2, 2, 4))
    c = couple(m, grid, {"zmin": Velocity(0.05), "zmax": Pressure(0.0)}, steps=600, solve_every=100,
               porosity_every=20, closure=closure)
    order = np.argsort(m.balls.id)
    return m.balls.position[order].copy(), m.balls.velocity[order].copy(), [s.imbalance for s in c.solves]


@pytest.mark.parametrize("closure", ["drag", "momentum"])
def test_coupled_runs_are_deterministic(closure):
    a = run_dropping_bed(2, closure)
    b = run_dropping_bed(2, closure)
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
    assert all(np.array_equal(x, y) for x, y in zip(a[2], b[2]))


def test_momentum_closure_forces_agree_across_thread_counts():
    one, two = lattice_bed(threads=1)[0], lattice_bed(threads=3)[0]
    for m in (one, two):
        grid = make_grid([0, 0, 0], [0.084] * 3, shape=(3, 2, 5))
        c = Coupling(m, grid, {"zmin": Pressure(500.0), "zmax": Pressure(0.0)}, closure="momentum")
        c.solve()
    f1 = one.balls.force[np.argsort(one.balls.id)]
    f2 = two.balls.force[np.argsort(two.balls.id)]
    np.testing.assert_allclose(f1, f2, rtol=1e-12, atol=1e-12 * np.abs(f1).max())
    np.testing.assert_allclose(f1, fluid_forces(one)[np.argsort(one.balls.id)], rtol=1e-12,
                               atol=1e-12 * np.abs(f1).max())


def test_failed_solve_names_the_step():
    m, grid, _ = lattice_bed()
    c = Coupling(m, grid, {"zmin": Velocity(0.01), "zmax": Impermeable()})   # net inflow, no outlet
    with pytest.raises(CouplingError, match="step 0") as err:
        c.run(10)
    assert err.value.step == 0


def test_arguments_are_checked():
    m, grid, _ = lattice_bed()
    with pytest.raises(ValueError, match="velocity"):
        Coupling(m, grid, {}, velocity="bulk")
    with pytest.raises(ValueError, match="closure"):
        Coupling(m, grid, {}, closure="magic")
    with pytest.raises(ValueError, match="solve_every"):
        Coupling(m, grid, {}, solve_every=0)
    with pytest.raises(ValueError, match="drag"):
        Coupling(m, grid, {}, drag="stokes")


def test_grid_follows_a_moving_roof():
    """Coupling(follow="zmax"): at the next solve the grid's top is the roof's new height (cell
    counts kept), the porosity is deposited on the moved cells (exact volumes: the mean is
    1 − V_solid / V_grid of the smaller grid), and the engine's force uses the moved grid (the
    C++ force equals the Python closure on it); without follow the grid stays and empties."""
    def bed():
        m = random_bed(n=200)
        m.add_wall("zmax", [0, 0, 0.2], [0, 0, -1])
        for b in m.balls.position:
            assert b[2] < 0.2
        return m

    vs = None
    out = {}
    for follow in ("zmax", None):
        m = bed()
        b = m.balls
        top = float((b.position[:, 2] + b.radius).max())
        vs = float(np.sum(4.0 / 3.0 * np.pi * b.radius**3))
        grid = make_grid([0, 0, 0], [0.1, 0.1, 0.2], shape=(2, 2, 4))
        c = Coupling(m, grid, {"zmin": Velocity(0.01), "zmax": Pressure(0.0)}, solve_every=5, follow=follow)
        m.balls.velocity = np.zeros((len(b), 3))
        m.dt = 1e-6
        c.run(5)
        roof = top + 0.25 * (0.2 - top)
        m.walls["zmax"].position = [0, 0, roof]           # the roof drops (above every ball)
        c.run(1)                                            # the solve at step 5 moves the grid
        out[follow] = c
    c = out["zmax"]
    assert c.grid.shape == (2, 2, 4)
    np.testing.assert_allclose(c.grid.hi, [0.1, 0.1, roof], rtol=0, atol=1e-15)
    np.testing.assert_allclose(c.grid.lo, 0.0, atol=0)
    mean = 1.0 - vs / c.grid.volume
    np.testing.assert_allclose(np.mean(c.porosity.porosity), mean, rtol=1e-12)
    ref = particle_forces(c.grid, c.flow, c.medium, c.model.balls.position, c.model.balls.radius,
                          c.model.balls.velocity, velocity="superficial", closure="drag")
    scale = np.abs(ref.total).max()
    np.testing.assert_allclose(fluid_forces(c.model), ref.total, rtol=1e-10, atol=1e-10 * scale)
    still = out[None]
    np.testing.assert_allclose(still.grid.hi, [0.1, 0.1, 0.2])
    assert np.mean(still.porosity.porosity) == pytest.approx(1.0 - vs / 0.002, rel=1e-12)
    with pytest.raises(ValueError, match="follow: no wall named 'roof'"):
        Coupling(c.model, grid, {}, follow="roof")
