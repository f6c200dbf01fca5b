"""Steady Darcy and Forchheimer flow against analytic answers (issue 5, "How it is checked")."""

import warnings

import numpy as np
import pytest

from seepdem.fluid import (
    ConvergenceError,
    FlowRate,
    FlowRegimeWarning,
    Impermeable,
    Pressure,
    Velocity,
    make_grid,
    make_medium,
    porosity_rate_source,
    solve_flow,
    uniform_medium,
)
from seepdem.fluid.properties import Fluid

MU = 1.0e-3
WATER = Fluid(1000.0, MU)
AXES = {"x": ("xmin", "xmax", 0), "y": ("ymin", "ymax", 1), "z": ("zmin", "zmax", 2)}


def block(axis, n_along=20, n_across=3, length=0.2, width=0.1):
    shape = [n_across] * 3
    hi = [width] * 3
    shape[axis] = n_along
    hi[axis] = length
    return make_grid([0, 0, 0], hi, shape=tuple(shape))


@pytest.mark.parametrize("axis", ["x", "y", "z"])
@pytest.mark.parametrize("reverse", [False, True])
def test_uniform_block_pressure_inlet(axis, reverse):
    """Flux = K Δp / (μ L) (issue: within 0.5 %; finite volumes are exact here)."""
    lo_face, hi_face, a = AXES[axis]
    inlet, outlet = (hi_face, lo_face) if reverse else (lo_face, hi_face)
    g = block(a)
    K, dp, L = 1.0e-9, 500.0, 0.2
    med = uniform_medium(g.shape, porosity=0.4, diameter=0.002, permeability=K)
    f = solve_flow(g, med, {inlet: Pressure(dp), outlet: Pressure(0.0)}, fluid=WATER)
    q = K * dp / (MU * L)
    sign = -1.0 if reverse else 1.0
    np.testing.assert_allclose(f.flux[..., a], sign * q, rtol=1e-9)
    np.testing.assert_allclose(np.delete(f.flux, a, axis=-1), 0.0, atol=1e-12 * q)
    assert f.boundary_inflow[inlet] == pytest.approx(q * 0.01, rel=1e-9)
    assert f.boundary_inflow[outlet] == pytest.approx(-q * 0.01, rel=1e-9)
    np.testing.assert_allclose(f.velocity, f.flux / 0.4)
    np.testing.assert_allclose(f.reynolds, 1000 * q * 0.002 / MU, rtol=1e-9)
    np.testing.assert_allclose(f.grad_p[..., a], -sign * dp / L, rtol=1e-9)


@pytest.mark.parametrize("inlet", ["xmax", "ymin", "zmin"])
def test_uniform_block_velocity_and_flow_rate_inlet(inlet):
    """Pressure drop = μ q L / K for a velocity inlet, and for the same flow given as a rate."""
    a = {"x": 0, "y": 1, "z": 2}[inlet[0]]
    outlet = inlet[0] + ("min" if inlet.endswith("max") else "max")
    g = block(a)
    K, q, L = 5.0e-10, 2.0e-4, 0.2
    med = uniform_medium(g.shape, porosity=0.35, diameter=0.002, permeability=K)
    for bc in (Velocity(q), FlowRate(q * 0.1 * 0.1)):
        f = solve_flow(g, med, {inlet: bc, outlet: Pressure(100.0)}, fluid=WATER)
        dp = MU * q * L / K
        # pressure extrapolated to the inlet face from the first cell centre
        first = [slice(None)] * 3
        first[a] = 0 if inlet.endswith("min") else -1
        p_inlet = f.pressure[tuple(first)] + MU * q / K * (0.5 * g.spacing[a])
        np.testing.assert_allclose(p_inlet - 100.0, dp, rtol=1e-9)
        assert f.boundary_inflow[inlet] == pytest.approx(q * 0.01, rel=1e-12)


def test_two_layers_in_series_and_in_parallel():
    K1, K2, dp, L, W = 1e-9, 4e-10, 300.0, 0.2, 0.1
    # series: layers across the flow (z < L/2: K1, above: K2)
    g = make_grid([0, 0, 0], [W, W, L], shape=(2, 2, 20))
    k = np.where(g.centers()[..., 2] < L / 2, K1, K2)
    med = make_medium(np.full(g.shape, 0.4), 0.002, model="constant", permeability=k)
    f = solve_flow(g, med, {"zmin": Pressure(dp), "zmax": Pressure(0.0)}, fluid=WATER)
    q = dp / (MU * (L / 2 / K1 + L / 2 / K2))
    np.testing.assert_allclose(f.flux[..., 2], q, rtol=1e-9)
    # pressure at the interface: p = dp - μ q (L/2) / K1
    np.testing.assert_allclose(f.grad_p[..., 2], np.where(k == K1, -MU * q / K1, -MU * q / K2), rtol=1e-9)
    # velocity inlet through the series: Δp = μ q (L1/K1 + L2/K2)
    fv = solve_flow(g, med, {"zmin": Velocity(q), "zmax": Pressure(0.0)}, fluid=WATER)
    p_in = fv.pressure[:, :, 0] + MU * q / K1 * 0.5 * g.spacing[2]
    np.testing.assert_allclose(p_in, dp, rtol=1e-9)
    # parallel: layers along the flow (x < W/2: K1, beyond: K2), unequal widths
    g = make_grid([0, 0, 0], [W, W, L], shape=(10, 2, 8))
    xc = g.centers()[..., 0]
    k = np.where(xc < 0.03, K1, K2)
    med = make_medium(np.full(g.shape, 0.4), 0.002, model="constant", permeability=k)
    f = solve_flow(g, med, {"zmin": Pressure(dp), "zmax": Pressure(0.0)}, fluid=WATER)
    Q = (0.03 * W * K1 + 0.07 * W * K2) * dp / (MU * L)
    assert f.boundary_inflow["zmin"] == pytest.approx(Q, rel=1e-9)
    np.testing.assert_allclose(f.flux[..., 0], 0.0, atol=1e-12)


def test_gravity_hydrostatic_no_flow_and_consistent_pressure():
    g = make_grid([0, 0, 0], [0.1, 0.1, 0.5], shape=(2, 2, 10))
    med = uniform_medium(g.shape, porosity=0.4, diameter=0.003)
    rho, grav = 1000.0, 9.81
    f = solve_flow(g, med, {"zmin": Pressure(rho * grav * 0.5), "zmax": Pressure(0.0)}, fluid=WATER,
                   gravity=[0, 0, -grav])
    np.testing.assert_allclose(f.flux, 0.0, atol=1e-12)
    np.testing.assert_allclose(f.pressure, rho * grav * (0.5 - g.centers()[..., 2]), rtol=1e-9)
    np.testing.assert_allclose(f.grad_p[..., 2], -rho * grav, rtol=1e-9)
    np.testing.assert_allclose(f.grad_p_dynamic, 0.0, atol=1e-6)
    # with an extra 100 Pa the flow is the Darcy flow of the 100 Pa only
    f2 = solve_flow(g, med, {"zmin": Pressure(rho * grav * 0.5 + 100.0), "zmax": Pressure(0.0)},
                    fluid=WATER, gravity=[0, 0, -grav])
    K = med.permeability.flat[0]
    np.testing.assert_allclose(f2.flux[..., 2], K * 100.0 / (MU * 0.5), rtol=1e-9)


def test_pressure_given_per_face_cell_and_still_fluid():
    """Pressure arrays on the faces reproduce a linear field p = c x exactly; equal pressures on
    every face give a still fluid (which must converge, not divide by a zero flow)."""
    g = make_grid([0, 0, 0], [0.3, 0.1, 0.2], shape=(6, 2, 4))
    med = uniform_medium(g.shape, porosity=0.4, diameter=0.003, permeability=1e-9)
    c = 1000.0
    xs = g.centers()[:, :, 0, 0]  # (nx, ny) over the zmin/zmax faces
    bc = {"xmin": Pressure(0.0), "xmax": Pressure(c * 0.3), "zmin": Pressure(c * xs), "zmax": Pressure(c * xs)}
    f = solve_flow(g, med, bc, fluid=WATER)
    np.testing.assert_allclose(f.pressure, c * g.centers()[..., 0], rtol=1e-9)
    np.testing.assert_allclose(f.flux[..., 0], -1e-9 * c / MU, rtol=1e-9)
    still = solve_flow(g, med, {face: Pressure(250.0) for face in ("xmin", "xmax", "zmin")}, fluid=WATER)
    np.testing.assert_allclose(still.pressure, 250.0)
    assert np.all(still.flux == 0.0)


def test_source_term_mass_balance_and_profile():
    """∇·q = s in a column open at both ends: outflow = s V, and p = s μ z (L − z) / (2K)."""
    L, n = 1.0, 200
    g = make_grid([0, 0, 0], [0.1, 0.1, L], shape=(1, 1, n))
    K, s = 1e-9, 1e-4
    med = uniform_medium(g.shape, porosity=0.4, diameter=0.003, permeability=K)
    f = solve_flow(g, med, {"zmin": Pressure(0.0), "zmax": Pressure(0.0)}, fluid=WATER, source=s)
    out = -(f.boundary_inflow["zmin"] + f.boundary_inflow["zmax"])
    assert out == pytest.approx(s * g.volume, rel=1e-9)
    z = g.centers()[0, 0, :, 2]
    np.testing.assert_allclose(f.pressure[0, 0], s * MU * z * (L - z) / (2 * K), rtol=2e-3,
                               atol=1e-3 * s * MU * L * L / (8 * K))
    np.testing.assert_allclose(porosity_rate_source(np.full(3, 0.4), np.full(3, 0.5), 2.0), 0.05)


def test_all_flux_boundaries_need_balance():
    g = make_grid([0, 0, 0], [0.1, 0.1, 0.2], shape=(2, 2, 6))
    med = uniform_medium(g.shape, porosity=0.4, diameter=0.003, permeability=1e-9)
    f = solve_flow(g, med, {"zmin": Velocity(1e-4), "zmax": Velocity(-1e-4)}, fluid=WATER)
    np.testing.assert_allclose(f.flux[..., 2], 1e-4, rtol=1e-9)
    dp = f.pressure[:, :, 0].mean() - f.pressure[:, :, -1].mean()
    assert dp == pytest.approx(MU * 1e-4 * (0.2 - g.spacing[2]) / 1e-9, rel=1e-9)
    with pytest.raises(ValueError, match="inflow = outflow"):
        solve_flow(g, med, {"zmin": Velocity(1e-4), "zmax": Impermeable()})
    with pytest.raises(ValueError, match="unknown face"):
        solve_flow(g, med, {"top": Pressure(0.0)})


def _forchheimer_q(dp, L, K, beta, rho=1000.0):
    a, b = MU / K, rho * beta
    return (-a + np.sqrt(a * a + 4 * b * dp / L)) / (2 * b)


@pytest.mark.parametrize("method", ["newton", "picard"])
@pytest.mark.parametrize("dp", [50.0, 5.0e4])
def test_forchheimer_1d_quadratic(method, dp):
    """−dp/dx = (μ/K) q + ρ β q²: the flux of the 1-D quadratic law within 0.5 % (exact here)."""
    g = make_grid([0, 0, 0], [0.1, 0.1, 0.2], shape=(2, 2, 16))
    med = uniform_medium(g.shape, porosity=0.45, diameter=0.004)
    K, beta = med.permeability.flat[0], med.beta.flat[0]
    f = solve_flow(g, med, {"zmin": Pressure(dp), "zmax": Pressure(0.0)}, fluid=WATER,
                   regime="forchheimer", method=method)
    np.testing.assert_allclose(f.flux[..., 2], _forchheimer_q(dp, 0.2, K, beta), rtol=1e-7)
    assert f.regime == "forchheimer"
    # velocity inlet: Δp = (μ/K) q L + ρ β q² L
    q = 0.05
    fv = solve_flow(g, med, {"zmin": Velocity(q), "zmax": Pressure(0.0)}, fluid=WATER, regime="forchheimer",
                    method=method)
    grad = MU / K * q + 1000 * beta * q * q
    p_in = fv.pressure[:, :, 0] + grad * 0.5 * g.spacing[2]
    np.testing.assert_allclose(p_in, grad * 0.2, rtol=1e-7)


def test_forchheimer_2d_newton_and_picard_agree():
    """A heterogeneous 2-D flow with tangential velocities: both iterations reach one solution
    and conserve mass."""
    rng = np.random.default_rng(5)
    g = make_grid([0, 0, 0], [0.2, 0.01, 0.2], shape=(12, 1, 12))
    med = make_medium(rng.uniform(0.3, 0.6, g.shape), 0.004)
    bc = {"xmin": Pressure(2e4), "zmax": Pressure(0.0)}
    fn = solve_flow(g, med, bc, fluid=WATER, regime="forchheimer", method="newton", rtol=1e-10)
    fp = solve_flow(g, med, bc, fluid=WATER, regime="forchheimer", method="picard", rtol=1e-10, max_iter=200)
    np.testing.assert_allclose(fn.pressure, fp.pressure, rtol=1e-6, atol=1e-6 * 2e4)
    assert abs(fn.boundary_inflow["xmin"] + fn.boundary_inflow["zmax"]) < 1e-9 * fn.boundary_inflow["xmin"]
    assert np.abs(fn.flux[..., 0]).max() > 0 and np.abs(fn.flux[..., 2]).max() > 0
    fd = solve_flow(g, med, bc, fluid=WATER, warn=False)
    assert fn.boundary_inflow["xmin"] < 0.9 * fd.boundary_inflow["xmin"]  # inertia resists


def test_auto_regime_and_reynolds_warning():
    g = make_grid([0, 0, 0], [0.1, 0.1, 0.2], shape=(1, 1, 10))
    med = uniform_medium(g.shape, porosity=0.45, diameter=0.004)
    slow = solve_flow(g, med, {"zmin": Velocity(1e-5), "zmax": Pressure(0.0)}, regime="auto")
    assert slow.regime == "darcy" and slow.max_reynolds < 1
    fast = solve_flow(g, med, {"zmin": Velocity(0.05), "zmax": Pressure(0.0)}, regime="auto")
    assert fast.regime == "forchheimer" and fast.max_reynolds == pytest.approx(1000 * 0.05 * 0.004 / MU)
    with pytest.warns(FlowRegimeWarning, match="Reynolds number up to 200"):
        solve_flow(g, med, {"zmin": Velocity(0.05), "zmax": Pressure(0.0)})
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        solve_flow(g, med, {"zmin": Velocity(0.05), "zmax": Pressure(0.0)}, warn=False)


def test_non_converging_solve_raises():
    g = make_grid([0, 0, 0], [0.1, 0.1, 0.2], shape=(2, 2, 10))
    med = uniform_medium(g.shape, porosity=0.45, diameter=0.004)
    with pytest.raises(ConvergenceError, match="did not converge.*relative residual"):
        solve_flow(g, med, {"zmin": Pressure(5e5), "zmax": Pressure(0.0)}, regime="forchheimer", max_iter=2)
    with pytest.raises(ConvergenceError):
        solve_flow(g, med, {"zmin": Pressure(5e5), "zmax": Pressure(0.0)}, regime="forchheimer",
                   method="picard", max_iter=3)


@pytest.mark.parametrize("shape", [(20, 16, 12), (64, 1, 48)])
def test_multigrid_matches_direct_on_heterogeneous_medium(shape):
    """The multigrid-preconditioned CG path against a direct solve, with 10 % of the cells at the
    porosity floor (K five orders of magnitude lower) and a velocity inlet."""
    rng = np.random.default_rng(1)
    g = make_grid([0, 0, 0], [0.3, 0.2, 0.25], shape=shape)
    phi = rng.uniform(0.3, 0.6, g.shape)
    phi[rng.random(g.shape) < 0.1] = 0.0
    med = make_medium(phi, 0.004)
    bc = {"zmin": Velocity(1e-4), "zmax": Pressure(0.0), "xmin": Pressure(50.0)}
    fa = solve_flow(g, med, bc, fluid=WATER, linear_solver="amg", warn=False)
    fd = solve_flow(g, med, bc, fluid=WATER, linear_solver="direct", warn=False)
    scale = np.abs(fd.pressure).max()
    np.testing.assert_allclose(fa.pressure, fd.pressure, atol=1e-6 * scale)
    assert fa.linear_iterations < 60
    fc = solve_flow(g, med, bc, fluid=WATER, linear_solver="cg", warn=False)
    np.testing.assert_allclose(fc.pressure, fd.pressure, atol=1e-6 * scale)


def test_multigrid_without_pyamg_falls_back_to_jacobi_smoothing(monkeypatch):
    import sys

    rng = np.random.default_rng(2)
    g = make_grid([0, 0, 0], [0.3, 0.2, 0.25], shape=(24, 16, 20))
    med = make_medium(rng.uniform(0.3, 0.6, g.shape), 0.004)
    bc = {"zmin": Velocity(1e-4), "zmax": Pressure(0.0)}
    with_gs = solve_flow(g, med, bc, fluid=WATER, linear_solver="amg")
    monkeypatch.setitem(sys.modules, "pyamg.relaxation.relaxation", None)
    jac = solve_flow(g, med, bc, fluid=WATER, linear_solver="amg")
    np.testing.assert_allclose(jac.pressure, with_gs.pressure, rtol=1e-7)
    assert jac.linear_iterations < 60


@pytest.mark.slow
def test_million_cell_darcy_solve_converges():
    """Correctness only; its time is printed by benchmarks/bench_lab.py (no timed tests)."""
    g = make_grid([0, 0, 0], [1.0, 1.0, 1.0], shape=(100, 100, 100))
    rng = np.random.default_rng(0)
    med = make_medium(rng.uniform(0.3, 0.6, g.shape), 0.005)
    f = solve_flow(g, med, {"zmin": Velocity(1e-4), "zmax": Pressure(0.0)}, fluid=WATER)
    assert f.residual <= 1e-8
    assert abs(f.boundary_inflow["zmin"] + f.boundary_inflow["zmax"]) <= 1e-8 * f.boundary_inflow["zmin"]


# --- a pressure face open only in part (an outlet channel in an impermeable floor) --------
@pytest.mark.parametrize("regime,method", [("darcy", "newton"), ("forchheimer", "newton"),
                                           ("forchheimer", "picard")])
def test_partly_open_outlet_face_1d(regime, method):
    """A column whose outlet face is open over a share w of its area: the water crosses the
    outlet half cell at q / w, so the outlet cell's pressure is (h/2)(a q/w + b (q/w)²) and the
    rest of the column adds the plain law (1-D, exact for finite volumes)."""
    g = make_grid([0, 0, 0], [0.05, 0.05, 0.2], shape=(1, 1, 10))
    med = uniform_medium(g.shape, porosity=0.45, diameter=0.004)
    K, beta = med.permeability.flat[0], med.beta.flat[0]
    a, b = MU / K, (1000.0 * beta if regime == "forchheimer" else 0.0)
    q, w, h = 0.02, 0.3, g.spacing[2]
    f = solve_flow(g, med, {"zmax": Velocity(q), "zmin": Pressure(0.0, open_fraction=w)}, fluid=WATER,
                   regime=regime, method=method, rtol=1e-11, max_iter=200, warn=False)
    p0 = 0.5 * h * (a * q / w + b * (q / w) ** 2)
    expected = p0 + (a * q + b * q * q) * h * np.arange(10)
    np.testing.assert_allclose(f.dynamic_pressure[0, 0, :], expected, rtol=1e-8)
    assert f.boundary_inflow["zmin"] == pytest.approx(-q * 0.05 * 0.05, rel=1e-9)
    # the fully open face is the same solve without the extra resistance
    f1 = solve_flow(g, med, {"zmax": Velocity(q), "zmin": Pressure(0.0, open_fraction=1.0)}, fluid=WATER,
                    regime=regime, method=method, rtol=1e-11, max_iter=200, warn=False)
    f2 = solve_flow(g, med, {"zmax": Velocity(q), "zmin": Pressure(0.0)}, fluid=WATER,
                    regime=regime, method=method, rtol=1e-11, max_iter=200, warn=False)
    np.testing.assert_allclose(f1.dynamic_pressure, f2.dynamic_pressure, rtol=1e-12)


@pytest.mark.parametrize("regime", ["darcy", "forchheimer"])
def test_outlet_channel_concentrates_the_flow(regime):
    """Water entering over the whole top leaves only through the open floor cell: every other floor
    cell passes nothing, the outflow equals the inflow, the flow is symmetric about the channel's
    axis and converges on it (the floor cell above the channel carries the whole flow)."""
    g = make_grid([0, 0, 0], [0.1, 0.1, 0.1], shape=5)
    med = uniform_medium(g.shape, porosity=0.4, diameter=0.003)
    w = g.opening_fraction("zmin", [0.05, 0.05, 0.0], 0.006)
    q = 0.05
    f = solve_flow(g, med, {"zmax": Velocity(q), "zmin": Pressure(0.0, open_fraction=w)}, fluid=WATER,
                   regime=regime, rtol=1e-10, warn=False)
    floor = f.face_velocity[2][:, :, 0]
    assert np.count_nonzero(floor) == 1 and floor[2, 2] < 0
    assert f.boundary_inflow["zmin"] == pytest.approx(-q * 0.01, rel=1e-9)
    assert abs(floor[2, 2]) * 0.02 ** 2 == pytest.approx(q * 0.01, rel=1e-9)
    p = f.dynamic_pressure
    np.testing.assert_allclose(p, p[::-1, :, :], rtol=1e-9)
    np.testing.assert_allclose(p, p[:, ::-1, :], rtol=1e-9)
    np.testing.assert_allclose(p, np.swapaxes(p, 0, 1), rtol=1e-9)
    # the pressure falls towards the channel within the bottom layer
    assert p[2, 2, 0] < p[1, 2, 0] < p[0, 2, 0]
    # the lateral flux in the bottom layer points at the channel
    assert f.flux[1, 2, 0, 0] > 0 and f.flux[3, 2, 0, 0] < 0


def test_opening_fraction_of_a_round_outlet():
    g = make_grid([0, 0, 0], [0.1, 0.1, 0.1], shape=(5, 4, 3))
    r = 0.013
    area = np.pi * r * r
    for face, ca in (("zmin", 0.02 * 0.025), ("xmax", 0.025 * 0.1 / 3), ("ymin", 0.02 * 0.1 / 3)):
        # a disc across cell boundaries: the shares add up to its area
        w = g.opening_fraction(face, [0.047, 0.051, 0.049], r)
        assert w.shape == g.face_shape(face)
        assert w.sum() * ca == pytest.approx(area, rel=1e-4)
        assert np.all((w >= 0) & (w <= 1))
    # a disc inside one cell opens that cell only, by its area share
    w = g.opening_fraction("zmin", [0.05, 0.0375, 0.0], 0.004)
    assert np.count_nonzero(w) == 1 and w[2, 1] == pytest.approx(np.pi * 0.004 ** 2 / (0.02 * 0.025), rel=1e-4)
    # a disc centred on the face's edge is half inside; one off the face opens nothing
    w = g.opening_fraction("zmin", [0.0, 0.05, 0.0], 0.006)
    assert w.sum() * 0.02 * 0.025 == pytest.approx(0.5 * np.pi * 0.006 ** 2, rel=1e-4)
    assert not g.opening_fraction("zmin", [0.3, 0.05, 0.0], 0.006).any()
    # a disc larger than the face opens all of it
    np.testing.assert_allclose(g.opening_fraction("zmin", [0.05, 0.05, 0.0], 1.0), 1.0)
    with pytest.raises(ValueError, match="radius"):
        g.opening_fraction("zmin", [0.05, 0.05, 0.0], -1.0)


@pytest.mark.parametrize("w,match", [(1.5, r"\[0, 1\]"), (-0.1, r"\[0, 1\]"), (0.0, "no face cell is open"),
                                     (np.ones((3, 3)), "does not fit"), (np.nan, "open_fraction")])
def test_open_fraction_refused(w, match):
    g = make_grid([0, 0, 0], [0.1, 0.1, 0.1], shape=(2, 2, 4))
    med = uniform_medium(g.shape, porosity=0.4, diameter=0.003)
    with pytest.raises(ValueError, match=match):
        solve_flow(g, med, {"zmax": Velocity(0.01), "zmin": Pressure(0.0, open_fraction=w)}, fluid=WATER)


@pytest.mark.parametrize("regime", ["auto", "forchheimer"])
def test_warm_start_same_solution_fewer_iterations(regime):
    """A solve started from the previous solution of a slightly changed medium (as Coupling does
    between solves) reaches the same answer as a cold one, in fewer Forchheimer iterations."""
    rng = np.random.default_rng(11)
    g = make_grid([0, 0, 0], [0.1, 0.1, 0.1], shape=5)
    phi = rng.uniform(0.3, 0.5, g.shape)
    w = g.opening_fraction("zmin", [0.05, 0.05, 0.0], 0.006)
    bc = {"zmax": Velocity(0.05), "zmin": Pressure(0.0, open_fraction=w)}
    prev = solve_flow(g, make_medium(phi, 0.004), bc, fluid=WATER, regime=regime, rtol=1e-10, warn=False)
    med = make_medium(np.clip(phi + rng.normal(0.0, 0.005, g.shape), 0.25, 0.6), 0.004)
    cold = solve_flow(g, med, bc, fluid=WATER, regime=regime, rtol=1e-10, warn=False)
    warm = solve_flow(g, med, bc, fluid=WATER, regime=regime, rtol=1e-10, warn=False,
                      initial_pressure=prev.dynamic_pressure)
    assert cold.regime == warm.regime == "forchheimer"
    np.testing.assert_allclose(warm.dynamic_pressure, cold.dynamic_pressure, rtol=1e-8)
    assert warm.iterations < cold.iterations


def test_face_law_root_and_face_sets_solved_together_as_alone():
    """The face law's q solves a q + b √(q² + t²) q = G, and dq/dG is the inverse of its
    derivative; several face sets solved in one call give each set's numbers exactly as a call of
    its own (a set iterates until all its faces converge), sets without Newton steps included."""
    from seepdem.fluid.darcy import _face_law
    rng = np.random.default_rng(5)
    sets = []
    for k, n in enumerate([7, 1, 12, 5, 3]):
        g = rng.normal(0, 1e4, n)
        a = rng.uniform(1e3, 1e5, n)
        b = rng.uniform(1e4, 1e7, n) * (k != 1)        # set 1: Darcy (b = 0), closed form only
        t = rng.uniform(0, 0.05, n) * (k != 3)         # set 3: no tangential speed, closed form
        sets.append((g, a, b, t))
    alone = [_face_law(*s) for s in sets]
    cat = [np.concatenate([s[i] for s in sets]) for i in range(4)]
    starts = np.cumsum([0] + [len(s[0]) for s in sets[:-1]])
    q, dq = _face_law(*cat, starts=starts)
    assert np.array_equal(q, np.concatenate([r[0] for r in alone]))
    assert np.array_equal(dq, np.concatenate([r[1] for r in alone]))
    # a set given as grids (and scalars), as one flat set
    grid = [v.reshape(4, 7) for v in cat[:3]] + [float(cat[3][0])]
    qg, dqg = _face_law(*grid)
    qf, dqf = _face_law(*cat[:3], np.full(28, cat[3][0]))
    assert qg.shape == (4, 7) and np.array_equal(qg.ravel(), qf) and np.array_equal(dqg.ravel(), dqf)
    g, a, b, t = cat
    rt = np.sqrt(q * q + t * t)
    assert np.allclose(a * q + b * rt * q, g, rtol=1e-12, atol=1e-12 * np.abs(g).max())
    deriv = a + b * (rt + np.divide(q * q, rt, out=np.zeros_like(rt), where=rt > 0))
    assert np.allclose(dq, 1.0 / deriv, rtol=1e-12)


@pytest.mark.parametrize("seed", range(4))
def test_flow_matrix_is_the_seven_point_laplacian(seed):
    """The flow matrix, built from a cached stencil, is the 7-point Laplacian of the face
    conductances plus the diagonal extra, zero entries left out: entry for entry the matrix
    scipy.sparse.diags gives from the same diagonals."""
    import scipy.sparse as sp

    from seepdem.fluid.darcy import _laplacian, _laplacian_dense
    rng = np.random.default_rng(seed)
    for _ in range(40):
        shape = tuple(int(v) for v in rng.integers(1, 6, 3))
        n = int(np.prod(shape))
        cond, diags, offsets = [], [], []
        diag = rng.uniform(0, 1, shape) * (rng.random(shape) < 0.5)
        de = diag.copy()
        strides = (shape[1] * shape[2], shape[2], 1)
        for d in range(3):
            if shape[d] < 2:
                cond.append(np.zeros(0))
                continue
            s = list(shape)
            s[d] -= 1
            c = rng.uniform(0.1, 2.0, s) * (rng.random(s) < 0.8)     # some impermeable faces
            cond.append(c)
            lo = [slice(None)] * 3
            hi = [slice(None)] * 3
            lo[d], hi[d] = slice(0, -1), slice(1, None)
            diag[tuple(lo)] += c
            diag[tuple(hi)] += c
            full = np.zeros(shape)
            full[tuple(lo)] = c
            off = full.ravel()[: n - strides[d]]
            diags += [-off, -off]
            offsets += [strides[d], -strides[d]]
        ref = sp.diags([diag.ravel()] + diags, [0] + offsets, shape=(n, n), format="csr")
        got = _laplacian(shape, cond, de)
        assert np.array_equal(got.indptr, ref.indptr)
        assert np.array_equal(got.indices, ref.indices)
        assert np.array_equal(got.data, ref.data)
        assert not np.any(got.data == 0.0)
        assert np.allclose(got.toarray(), got.toarray().T)
        assert np.array_equal(_laplacian_dense(shape, cond, de), ref.toarray())   # the small grids' form


@pytest.mark.parametrize("regime", ["darcy", "forchheimer"])
def test_small_grids_dense_solve_matches_the_sparse_one(regime, monkeypatch):
    """A direct solve on a grid of at most DENSE_MAX_CELLS cells is a dense LU (LAPACK): the same
    flow as the sparse LU (SuperLU) to round-off, on a heterogeneous medium with an inlet, two
    pressure faces and fast flow (Forchheimer)."""
    import seepdem.fluid.darcy as darcy
    rng = np.random.default_rng(5)
    g = make_grid([0, 0, 0], [0.1, 0.05, 0.05], shape=(4, 2, 3))
    assert g.n_cells <= darcy.DENSE_MAX_CELLS
    med = make_medium(rng.uniform(0.3, 0.6, g.shape), 0.004)
    bc = {"zmin": Velocity(0.05), "zmax": Pressure(0.0), "xmin": Pressure(20.0)}
    dense_calls = []
    dense_form = darcy._Conductances.dense
    monkeypatch.setattr(darcy._Conductances, "dense", lambda c: dense_calls.append(1) or dense_form(c))
    dense = solve_flow(g, med, bc, fluid=WATER, regime=regime, linear_solver="direct", warn=False)
    used = len(dense_calls)
    monkeypatch.setattr(darcy, "DENSE_MAX_CELLS", 0)
    sparse = solve_flow(g, med, bc, fluid=WATER, regime=regime, linear_solver="direct", warn=False)
    assert used > 0 and len(dense_calls) == used   # the dense LU, then only the sparse one
    assert dense.regime == sparse.regime == regime
    scale = np.abs(sparse.pressure).max()
    assert scale > 0
    np.testing.assert_allclose(dense.pressure, sparse.pressure, rtol=0, atol=1e-9 * scale)
    np.testing.assert_allclose(dense.flux, sparse.flux, rtol=0, atol=1e-9 * np.abs(sparse.flux).max())
    assert dense.residual <= 1e-8 and sparse.residual <= 1e-8


def test_a_singular_small_system_is_a_convergence_error():
    """The dense LU of a small grid meets an exactly singular matrix (no conductance anywhere)
    as the sparse one does: a ConvergenceError that says which solve failed, not a LinAlgError."""
    import seepdem.fluid.darcy as darcy
    from seepdem.fluid.errors import ConvergenceError
    shape = (2, 2, 2)
    cond = darcy._Conductances(shape, [np.zeros((1, 2, 2)), np.zeros((2, 1, 2)), np.zeros((2, 2, 1))], {}, 0.0)
    with pytest.raises(ConvergenceError, match="direct dense solve"):
        darcy._solve_linear(cond, np.ones(8), "direct", 1e-9)
