"""The force kernels' inline exp and ln (cpp/seepdem/coupling/fast_math.hpp) against numpy's
(the C library's, correctly rounded to within an ulp): within 2 ulp everywhere, exact on the
special values and the fall-back ranges."""

import numpy as np

from seepdem import _core


def ulps(got, ref):
    return np.abs(got - ref) / np.spacing(np.abs(ref))


def test_exp_within_two_ulp():
    rng = np.random.default_rng(1)
    x = np.concatenate([rng.uniform(-708.0, 709.0, 200_000), rng.uniform(-40.0, 5.0, 200_000),
                        rng.normal(0.0, 1e-3, 50_000), np.arange(-700, 700) * np.log(2.0),   # at the k boundaries
                        [0.0, -0.0, 1e-300, -1e-300, 0.5 * np.log(2.0), -0.5 * np.log(2.0)]])
    got, ref = _core._fast_exp(x), np.exp(x)
    assert ulps(got, ref).max() <= 2.0
    assert _core._fast_exp(np.array([0.0]))[0] == 1.0


def test_exp_fall_back_ranges_match_exactly():
    x = np.array([-745.2, -720.0, -708.5, 709.5, 710.0, -np.inf, np.inf])
    with np.errstate(over="ignore"):
        np.testing.assert_array_equal(_core._fast_exp(x), np.exp(x))
    assert np.isnan(_core._fast_exp(np.array([np.nan]))[0])


def test_log_within_two_ulp():
    rng = np.random.default_rng(2)
    x = np.concatenate([np.exp(rng.uniform(-700.0, 700.0, 200_000)), rng.uniform(0.5, 2.0, 200_000),
                        1.0 + rng.normal(0.0, 1e-6, 50_000), [np.sqrt(2.0), np.sqrt(0.5), 2.0, 0.5, 1e308,
                                                              2.2250738585072014e-308]])
    got, ref = _core._fast_log(x), np.log(x)
    # relative to |ln x| where that is not small, absolute 2 ulp of 1 near x = 1
    err = np.abs(got - ref) / np.maximum(np.spacing(np.abs(ref)), np.spacing(1.0))
    assert err.max() <= 2.0
    assert _core._fast_log(np.array([1.0]))[0] == 0.0


def test_log_fall_back_ranges_match_exactly():
    x = np.array([5e-324, 1e-310, 0.0, np.inf])
    with np.errstate(divide="ignore"):
        np.testing.assert_array_equal(_core._fast_log(x), np.log(x))
    with np.errstate(invalid="ignore"):
        assert np.isnan(_core._fast_log(np.array([-1.0, np.nan]))).all()
