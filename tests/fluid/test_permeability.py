"""Kozeny–Carman, Ergun and the porous medium (METHOD.md)."""

import numpy as np
import pytest

from seepdem.fluid import ergun, kozeny_carman, make_medium, uniform_medium


def test_kozeny_carman_formula_cap_and_floor():
    d = 0.0065
    for phi in (0.1, 0.3, 0.5, 0.7):
        assert kozeny_carman(phi, d) == pytest.approx(phi**3 * d * d / (180 * (1 - phi) ** 2), rel=1e-14)
    # METHOD.md's hand check: d32 ≈ 6.5 mm, φ = 0.5 -> K ≈ 1.2e-7 m²
    assert kozeny_carman(0.5, d) == pytest.approx(1.2e-7, rel=0.03)
    assert kozeny_carman(0.95, d) == kozeny_carman(0.7, d)
    assert kozeny_carman(0.95, d, cap=None) > kozeny_carman(0.7, d)
    k0 = kozeny_carman(0.0, d)
    assert k0 > 0 and k0 == pytest.approx(kozeny_carman(0.005, d))
    assert np.isfinite(kozeny_carman(1.0, d, cap=None))


def test_ergun_coefficients():
    d, phi = 0.004, 0.42
    k, beta = ergun(phi, d)
    assert k == pytest.approx(phi**3 * d * d / (150 * (1 - phi) ** 2), rel=1e-14)
    assert beta == pytest.approx(1.75 * (1 - phi) / (phi**3 * d), rel=1e-14)
    k0, b0 = ergun(0.0, d)
    assert k0 > 0 and np.isfinite(b0)


def test_make_medium_from_arrays_and_constant():
    phi = np.array([[[0.2, 0.5, 0.9]]])
    m = make_medium(phi, 0.005)
    np.testing.assert_allclose(m.permeability, kozeny_carman(phi, 0.005))
    np.testing.assert_allclose(m.beta, ergun(phi, 0.005)[1])
    me = make_medium(phi, 0.005, model="ergun")
    np.testing.assert_allclose(me.permeability, ergun(phi, 0.005)[0])
    mc = make_medium(phi, 0.005, model="constant", permeability=3e-9)
    np.testing.assert_allclose(mc.permeability, 3e-9)
    u = uniform_medium((2, 3, 4), porosity=0.4, diameter=0.01, permeability=1e-8, beta=0.0)
    assert u.permeability.shape == (2, 3, 4) and np.all(u.beta == 0)
    with pytest.raises(ValueError, match="permeability"):
        make_medium(phi, 0.005, model="constant")
    with pytest.raises(ValueError, match="model"):
        make_medium(phi, 0.005, model="carman")
    with pytest.raises(ValueError, match="porosity"):
        make_medium(phi + 1, 0.005)
    with pytest.raises(ValueError, match="diameter"):
        make_medium(phi, 0.0)
