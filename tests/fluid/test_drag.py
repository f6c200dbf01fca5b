"""Drag laws against their published formulas, written out here independently, one particle
at a time (issue 5: several Reynolds numbers and porosities)."""

import math

import numpy as np
import pytest

from seepdem.fluid import drag

RHO, MU = 1000.0, 1.0e-3
CASES = [(r, re, phi) for r in (0.001, 0.005) for re in (0.01, 1.0, 30.0, 800.0, 5000.0)
         for phi in (0.35, 0.6, 0.85, 0.99)]


def _speed(r, re):
    """|w| giving the Reynolds number 2 ρ r |w| / μ."""
    return re * MU / (2 * RHO * r)


def _force(law, r, w, phi):
    direction = np.array([0.6, -0.8, 0.0])
    f = drag.DRAG_LAWS[law](np.array([r]), (w * direction)[None, :], np.array([phi]), RHO, MU)[0]
    # the force is along the slip
    np.testing.assert_allclose(np.cross(f, direction), 0.0, atol=1e-12 * np.linalg.norm(f))
    assert np.dot(f, direction) > 0
    return float(np.linalg.norm(f))


@pytest.mark.parametrize("r,re,phi", CASES)
def test_di_felice(r, re, phi):
    w = _speed(r, re)
    cd = (0.63 + 4.8 / math.sqrt(re)) ** 2
    chi = 3.7 - 0.65 * math.exp(-((1.5 - math.log10(re)) ** 2) / 2)
    expected = 0.5 * cd * RHO * math.pi * r * r * w * w * phi ** (-chi)
    assert _force("di_felice", r, w, phi) == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize("r,re,phi", CASES)
def test_gidaspow(r, re, phi):
    w = _speed(r, re)
    d = 2 * r
    vp = math.pi * d**3 / 6
    if phi <= 0.8:
        beta = 150 * (1 - phi) ** 2 * MU / (phi * d * d) + 1.75 * (1 - phi) * RHO * w / d
    else:
        re_p = phi * RHO * d * w / MU
        cd = 24 / re_p * (1 + 0.15 * re_p**0.687) if re_p < 1000 else 0.44
        beta = 0.75 * cd * phi * (1 - phi) * RHO * w * phi ** (-2.65) / d
    assert _force("gidaspow", r, w, phi) == pytest.approx(beta * vp / (1 - phi) * w, rel=1e-12)


@pytest.mark.parametrize("r,re,phi", CASES)
def test_koch_hill(r, re, phi):
    w = _speed(r, re)
    d = 2 * r
    s = 1 - phi
    re_p = phi * RHO * d * w / MU
    if s < 0.4:
        f0 = (1 + 3 * math.sqrt(s / 2) + 135 / 64 * s * math.log(s) + 16.14 * s) / (
            1 + 0.681 * s - 8.48 * s * s + 8.16 * s**3)
    else:
        f0 = 10 * s / phi**3
    f3 = 0.0673 + 0.212 * s + 0.0232 / phi**5
    beta = 18 * MU * phi * phi * s / (d * d) * (f0 + 0.5 * f3 * re_p)
    vp = math.pi * d**3 / 6
    assert _force("koch_hill", r, w, phi) == pytest.approx(beta * vp / s * w, rel=1e-12)


@pytest.mark.parametrize("r,re,phi", CASES)
def test_beetstra(r, re, phi):
    w = _speed(r, re)
    d = 2 * r
    s = 1 - phi
    re_p = phi * RHO * d * w / MU
    fb = 10 * s / phi**2 + phi**2 * (1 + 1.5 * math.sqrt(s)) + 0.413 * re_p / (24 * phi**2) * (
        1 / phi + 3 * phi * s + 8.4 * re_p ** (-0.343)) / (1 + 10 ** (3 * s) * re_p ** (-(1 + 4 * s) / 2))
    assert _force("beetstra", r, w, phi) == pytest.approx(3 * math.pi * MU * d * phi * fb * w, rel=1e-12)


def test_limits():
    r = np.array([0.001])
    zero = np.zeros((1, 3))
    for law in drag.DRAG_LAWS.values():
        np.testing.assert_array_equal(law(r, zero, 0.4, RHO, MU), 0.0)
    # dilute, creeping flow: Beetstra and Koch–Hill tend to Stokes 3 π μ d w; Di Felice to 5.76 π μ r w
    w = 1e-9
    stokes = 3 * math.pi * MU * 0.002 * w
    assert _force("beetstra", 0.001, w, 1.0 - 1e-12) == pytest.approx(stokes, rel=1e-5)
    assert _force("koch_hill", 0.001, w, 1.0 - 1e-12) == pytest.approx(stokes, rel=1e-5)
    assert _force("di_felice", 0.001, w, 1.0) == pytest.approx(5.76 * math.pi * MU * 0.001 * w, rel=1e-3)
    # many particles at once, porosity per particle
    rr = np.array([0.001, 0.002, 0.003])
    ww = np.array([[0, 0, 0.1], [0.2, 0, 0], [0, -0.05, 0.05]])
    ph = np.array([0.4, 0.5, 0.6])
    for law in drag.DRAG_LAWS.values():
        out = law(rr, ww, ph, RHO, MU)
        for i in range(3):
            np.testing.assert_allclose(out[i], law(rr[i:i + 1], ww[i:i + 1], ph[i], RHO, MU)[0], rtol=1e-14)


def test_pressure_gradient_and_buoyancy():
    r = np.array([0.002, 0.004])
    gp = np.array([[0, 0, -1e4], [100.0, 0, 0]])
    f = drag.pressure_gradient_force(r, gp)
    np.testing.assert_allclose(f, -(4 / 3) * np.pi * (r**3)[:, None] * gp)
    b = drag.buoyancy_force(r, 1000.0, [0, 0, -9.81])
    np.testing.assert_allclose(b[:, 2], (4 / 3) * np.pi * r**3 * 1000 * 9.81)


def test_terminal_velocity_balances_weight_and_tends_to_stokes():
    r, rho_p = 0.003, 2600.0
    for law in drag.DRAG_LAWS:
        v = drag.terminal_velocity(r, rho_p, RHO, MU, law=law)
        f = drag.DRAG_LAWS[law]([r], [[0, 0, v]], 1.0, RHO, MU)[0, 2]
        assert f == pytest.approx(4 / 3 * math.pi * r**3 * (rho_p - RHO) * 9.81, rel=1e-9)
    tiny = 5e-6  # Re ~ 1e-3
    v = drag.terminal_velocity(tiny, rho_p, RHO, MU, law="beetstra", porosity=1 - 1e-12)
    assert v == pytest.approx(2 * (rho_p - RHO) * 9.81 * tiny**2 / (9 * MU), rel=1e-3)
