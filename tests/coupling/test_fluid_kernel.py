"""The engine's fluid force pass (cpp/seepdem/coupling/fluid_kernel.cpp): the batched, vectorised
drag-closure path of every law (portable SSE2 build and, where the CPU has it, AVX2) against the scalar path bit
for bit and against fluid/drag.py to 1e-10, for balls in every lane position of a batch (block
sizes that are not multiples of the vector width or of the batch, balls outside the grid
between them), and at the lanes that leave the fast exp / log range (zero and tiny slip, tiny
porosity, Re at Wen-Yu's and Beetstra's switches)."""

import numpy as np
import pytest

import seepdem
from seepdem import LinearContact, _core
from seepdem.fluid import DRAG_LAWS
from seepdem.fluid.drag import buoyancy_force, pressure_gradient_force

pytestmark = pytest.mark.filterwarnings("ignore::seepdem.fluid.FlowRegimeWarning")

RHO, MU = 1000.0, 1e-3
POROSITIES = np.array([0.05, 0.3, 0.45, 0.6, 0.8, 0.99, 1.0])
H = 0.1
LAWS = {"di_felice": _core.DRAG_DI_FELICE, "gidaspow": _core.DRAG_GIDASPOW, "koch_hill": _core.DRAG_KOCH_HILL,
        "beetstra": _core.DRAG_BEETSTRA}
BATCH_PATHS = [_core.FLUID_PATH_BATCH, _core.FLUID_PATH_BATCH_AVX2, _core.FLUID_PATH_AUTO]


def model(n, seed, n_out=0, porosities=POROSITIES, speeds=None, interstitial=False, law=_core.DRAG_DI_FELICE,
          q_sigma=0.01, cells=None):
    """n balls in a row of cells (one porosity each), slip Re ~ 1e-3 ... 1e4, and n_out balls
    outside the grid spread among them; fields set directly."""
    rng = np.random.default_rng(seed)
    nc = porosities.size
    cell = rng.integers(0, nc, n) if cells is None else np.resize(cells, n)
    x = np.stack([(cell + rng.uniform(0.05, 0.95, n)) * H, rng.uniform(0.01, 0.09, n), rng.uniform(0.01, 0.09, n)],
                 axis=1)
    if n_out:
        out = np.stack([rng.uniform(-0.5, -0.1, n_out), rng.uniform(0.0, 0.1, n_out), rng.uniform(0.0, 0.1, n_out)],
                       axis=1)
        at = rng.integers(0, n + 1, n_out)
        x = np.insert(x, at, out, axis=0)
    nt = len(x)
    r = rng.uniform(0.0005, 0.0015, nt)
    speed = 10.0 ** rng.uniform(-6.0, 1.5, nt) if speeds is None else np.resize(speeds, nt)
    direction = rng.normal(size=(nt, 3))
    direction /= np.linalg.norm(direction, axis=1)[:, None]
    q = rng.normal(0.0, q_sigma, (nc, 3))
    grad = rng.normal(0.0, 1e3, (nc, 3))
    m = seepdem.Model(threads=1)
    m.add_balls(x, r, 2600.0, velocity=speed[:, None] * direction)
    m.set_contact(LinearContact(kn=1e5, ks=5e4, friction=0.5))
    rho_g = [0.0, 0.0, -RHO * 9.81]
    _core.set_fluid_grid(m._engine, [0.0, 0.0, 0.0], [H, H, H], [nc, 1, 1], RHO, MU, rho_g, _core.CLOSURE_DRAG,
                         interstitial, law)
    _core.set_fluid_fields(m._engine, np.ascontiguousarray(q), porosities.copy(), np.ascontiguousarray(grad))
    return m, q, grad, np.array(rho_g), porosities


def reference(m, q, grad, rho_g, porosities, interstitial=False, law="di_felice"):
    b = m.balls
    c = np.floor(b.position[:, 0] / H).astype(int)
    inside = (c >= 0) & (c < porosities.size)
    cc = np.where(inside, c, 0)
    phi = porosities[cc]
    u = q[cc] / phi[:, None] if interstitial else q[cc]
    w = u - b.velocity
    ref = (DRAG_LAWS[law](b.radius, w, phi, RHO, MU) + pressure_gradient_force(b.radius, grad[cc])
           + buoyancy_force(b.radius, RHO, rho_g / RHO))
    ref[~inside] = 0.0
    return ref, inside


def assert_is_fluid_forces(f, e):
    """f equals Engine::fluid_forces (the inline kernel compiled in engine.cpp): bit for bit in the
    portable build; to round-off where that file may contract to FMA (SEEPDEM_NATIVE)."""
    ref = _core.fluid_forces(e)
    np.testing.assert_allclose(f, ref, rtol=1e-12, atol=1e-12 * max(np.abs(ref[np.isfinite(ref)]).max(initial=0.0),
                                                                 1e-300))


def paths(e):
    return {p: _core._fluid_forces_path(e, p) for p in [_core.FLUID_PATH_SCALAR] + BATCH_PATHS
            if _core._fluid_path_available(p)}


@pytest.mark.parametrize("law", list(LAWS))
@pytest.mark.parametrize("n", [1, 2, 3, 4, 5, 7, 8, 9, 15, 16, 17, 63, 64, 65, 127, 128, 129, 200])
@pytest.mark.parametrize("n_out", [0, 3])
def test_batch_paths_agree_with_scalar_and_drag_py(law, n, n_out):
    m, q, grad, rho_g, por = model(n, seed=n + 1000 * n_out, n_out=n_out, law=LAWS[law])
    e = m._engine
    assert _core._fluid_batch_applies(e)
    got = paths(e)
    scalar = got[_core.FLUID_PATH_SCALAR]
    for p, f in got.items():
        assert np.array_equal(f, scalar), f"path {p} differs from the scalar path"
    # the scalar path is the inline kernel of Engine::fluid_forces
    assert_is_fluid_forces(scalar, e)
    ref, inside = reference(m, q, grad, rho_g, por, law=law)
    assert inside.sum() == n
    scale = np.abs(ref).max(axis=1, keepdims=True)
    assert np.all(np.abs(got[_core.FLUID_PATH_AUTO] - ref) <= 1e-10 * scale)
    assert np.all(got[_core.FLUID_PATH_AUTO][~inside] == 0.0)


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
@pytest.mark.parametrize("law", list(LAWS))
@pytest.mark.parametrize("interstitial", [False, True])
def test_lanes_outside_the_fast_range_take_the_scalar_formula(law, interstitial):
    # zero slip (Re = 0), slips so small that exp(-(1.5 - log10 Re)^2 / 2) underflows, Re subnormal,
    # and a porosity so small that phi^-chi overflows, mixed with ordinary lanes; q = 0, so the slip
    # is -v exactly
    speeds = np.array([0.0, 1e-30, 1e-300, 1e-320, 1e-3, 0.1, 3.0, 0.0, 1e-200, 0.5, 0.2, 0.0])
    por = np.array([1e-200, 0.3, 0.6, 1.0, 1e-80])
    every = np.repeat(np.arange(por.size), speeds.size)       # from 60 balls on: every speed in every cell
    for n in [1, 5, 9, 23, 70, 131]:
        m, q, grad, rho_g, por_ = model(n, seed=7 + n, porosities=por, speeds=speeds, interstitial=interstitial,
                                        q_sigma=0.0, law=LAWS[law], cells=every if n > 23 else None)
        b = m.balls
        got = paths(m._engine)
        scalar = got[_core.FLUID_PATH_SCALAR]
        for p, f in got.items():
            np.testing.assert_array_equal(f, scalar, err_msg=f"path {p}, n = {n}")
        finite = np.all(np.isfinite(scalar), axis=1)
        ref, inside = reference(m, q, grad, rho_g, por_, interstitial, law)
        ok = finite & np.all(np.isfinite(ref), axis=1)
        scale = np.abs(ref[ok]).max(axis=1, keepdims=True)
        assert np.all(np.abs(scalar[ok] - ref[ok]) <= 1e-10 * scale)
        assert len(b.radius) == n


@pytest.mark.parametrize("law", list(LAWS))
def test_zero_slip_lane(law):
    # slip exactly zero (the ball moves with the cell's fluid): Re = 0, chi = 3.7, drag zero
    m, q, grad, rho_g, por = model(11, seed=3)
    b = m.balls
    c = np.floor(b.position[:, 0] / H).astype(int)
    vel = b.velocity.copy()
    vel[::2] = q[c[::2]]
    m2 = seepdem.Model(threads=1)
    m2.add_balls(b.position, b.radius, 2600.0, velocity=vel)
    m2.set_contact(LinearContact(kn=1e5, ks=5e4, friction=0.5))
    _core.set_fluid_grid(m2._engine, [0.0, 0.0, 0.0], [H, H, H], [por.size, 1, 1], RHO, MU, rho_g.tolist(),
                         _core.CLOSURE_DRAG, False, LAWS[law])
    _core.set_fluid_fields(m2._engine, np.ascontiguousarray(q), por.copy(), np.ascontiguousarray(grad))
    got = paths(m2._engine)
    scalar = got[_core.FLUID_PATH_SCALAR]
    for f in got.values():
        assert np.array_equal(f, scalar)
    ref, _ = reference(m2, q, grad, rho_g, por, law=law)
    np.testing.assert_allclose(scalar, ref, rtol=1e-10, atol=1e-10 * np.abs(ref).max())


@pytest.mark.parametrize("law", list(LAWS))
def test_interpolation_and_momentum_take_the_scalar_path(law):
    m, q, grad, rho_g, por = model(20, seed=5, law=LAWS[law])
    e = m._engine
    assert _core._fluid_batch_applies(e)
    _core.set_fluid_interpolation(e, True)
    assert not _core._fluid_batch_applies(e)
    got = paths(e)
    for f in got.values():
        assert np.array_equal(f, got[_core.FLUID_PATH_SCALAR])
    assert_is_fluid_forces(got[_core.FLUID_PATH_SCALAR], e)
    _core.set_fluid_grid(e, [0.0, 0.0, 0.0], [H, H, H], [por.size, 1, 1], RHO, MU, rho_g.tolist(),
                         _core.CLOSURE_MOMENTUM, False, LAWS[law])
    _core.set_fluid_fields(e, np.ascontiguousarray(q), por.copy(), np.ascontiguousarray(grad))
    assert not _core._fluid_batch_applies(e)
    got = paths(e)
    for f in got.values():
        assert np.array_equal(f, got[_core.FLUID_PATH_SCALAR])
    assert_is_fluid_forces(got[_core.FLUID_PATH_SCALAR], e)


@pytest.mark.parametrize("law", list(LAWS))
def test_engine_force_pass_is_the_kernel(law):
    # balls apart, no walls, no gravity: the force of the cycle is the fluid force pass's, bit for bit
    n = 150
    rng = np.random.default_rng(11)
    ijk = np.stack(np.unravel_index(rng.choice(7 * 8 * 8, n, replace=False), (7, 8, 8)), axis=1)
    x = (ijk + 0.5) * np.array([0.1, 0.0125, 0.0125])
    r = rng.uniform(0.0005, 0.0015, n)
    v = rng.normal(0.0, 0.05, (n, 3))
    for threads in (1, 2):
        m = seepdem.Model(threads=threads)
        m.add_balls(x, r, 2600.0, velocity=v)
        m.set_contact(LinearContact(kn=1e5, ks=5e4, friction=0.5))
        m.gravity = [0.0, 0.0, 0.0]
        q = rng.normal(0.0, 0.01, (POROSITIES.size, 3))
        grad = rng.normal(0.0, 1e3, (POROSITIES.size, 3))
        _core.set_fluid_grid(m._engine, [0.0, 0.0, 0.0], [H, H, H], [POROSITIES.size, 1, 1], RHO, MU,
                             [0.0, 0.0, -RHO * 9.81], _core.CLOSURE_DRAG, False, LAWS[law])
        _core.set_fluid_fields(m._engine, np.ascontiguousarray(q), POROSITIES.copy(), np.ascontiguousarray(grad))
        m.invalidate()
        f = m.balls.force.copy()
        assert np.array_equal(f, _core._fluid_forces_path(m._engine, _core.FLUID_PATH_SCALAR))
        assert_is_fluid_forces(f, m._engine)
