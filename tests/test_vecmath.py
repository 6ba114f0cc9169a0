"""maglab.vecmath: the vectorisable exp and atan agree with numpy's (the C library's) to 1 ulp."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numba import njit

from maglab import vecmath


@njit(error_model="numpy")
def _exp_all(a, out):
    for i in range(a.size):
        out[i] = vecmath.exp(a[i])


@njit(error_model="numpy")
def _atan_all(a, out):
    for i in range(a.size):
        out[i] = vecmath.atan(a[i])


def _ulps(got, ref):
    return np.abs(got - ref) / np.spacing(np.abs(ref))


def _apply(fn, a):
    out = np.empty_like(a)
    fn(a, out)
    return out


@pytest.mark.parametrize("lo, hi", [(-1e-3, 1e-3), (-1.0, 1.0), (-40.0, 40.0), (-708.3, 709.7),
                                    (709.7, 709.782712893384),
                                    (-708.3964185322641, -708.3)])
def test_exp_within_one_ulp(lo, hi):
    a = np.random.default_rng(3).uniform(lo, hi, 100_000)
    assert _ulps(_apply(_exp_all, a), np.exp(a)).max() <= 1.0


@pytest.mark.parametrize("lo, hi", [(-1e-3, 1e-3), (-1.0, 1.0), (-10.0, 10.0), (-1e8, 1e8)])
def test_atan_within_one_ulp(lo, hi):
    a = np.random.default_rng(4).uniform(lo, hi, 100_000)
    assert _ulps(_apply(_atan_all, a), np.arctan(a)).max() <= 1.0


def test_atan_at_reduction_boundaries_and_special_values():
    t3p8 = math.tan(3 * math.pi / 8)
    a = np.array([0.0, -0.0, 0.66, np.nextafter(0.66, 1), t3p8, np.nextafter(t3p8, 9), 1.0, -1.0,
                  1e300, -1e300, 5e-324])
    assert _ulps(_apply(_atan_all, a), np.arctan(a)).max() <= 1.0
    got = _apply(_atan_all, np.array([np.inf, -np.inf, np.nan]))
    assert got[0] == math.pi / 2 and got[1] == -math.pi / 2 and np.isnan(got[2])
    assert math.copysign(1.0, _apply(_atan_all, np.array([-0.0]))[0]) == -1.0


def test_exp_special_values_and_range_ends():
    ends = [709.782712893384, -708.3964185322641]  # ln(DBL_MAX), ln(DBL_MIN)
    got = _apply(_exp_all, np.array([0.0, -np.inf, np.inf, np.nan, -800.0, 800.0, -708.4,
                                     709.7828, *ends]))
    assert got[0] == 1.0 and got[1] == 0.0 and got[2] == np.inf and np.isnan(got[3])
    assert got[4] == 0.0 and got[5] == np.inf
    assert got[6] == 0.0 and got[7] == np.inf  # documented: no subnormal results
    assert np.all(np.isfinite(got[8:])) and np.all(got[8:] >= np.finfo(float).tiny)
    assert _ulps(got[8:], np.exp(ends)).max() <= 1.0


@settings(max_examples=300, deadline=None)
@given(st.floats(min_value=-700.0, max_value=700.0))
def test_exp_property(x):
    assert _ulps(_apply(_exp_all, np.array([x])), np.exp([x]))[0] <= 1.0


@settings(max_examples=300, deadline=None)
@given(st.floats(allow_nan=False, allow_infinity=False))
def test_atan_property_odd_and_accurate(x):
    got = _apply(_atan_all, np.array([x, -x]))
    assert got[0] == -got[1]
    assert _ulps(got[:1], np.arctan([x]))[0] <= 1.0
