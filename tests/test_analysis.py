"""Analysis functions on constructed systems with known answers."""

import numpy as np
import pytest

from maglab.errors import ParameterError
from maglab.linear import (
    LinearModel,
    analyze,
    closed_loop_bandwidth,
    is_controllable,
    is_detectable,
    is_observable,
    is_stabilizable,
    time_constants,
    transfer_function,
    zeros,
)


def model(A, B, C, D=None, dt=None):
    A, B, C = np.atleast_2d(A), np.atleast_2d(B), np.atleast_2d(C)
    D = np.zeros((C.shape[0], B.shape[1])) if D is None else D
    return LinearModel(A=A, B=B, C=C, D=D, dt=dt)


def test_pbh_stabilizable_but_not_controllable():
    # the uncontrollable mode is stable (-2): stabilizable, not controllable
    m = model(np.diag([1.0, -2.0]), [[1.0], [0.0]], [[1.0, 1.0]])
    assert not is_controllable(m) and is_stabilizable(m)
    # the uncontrollable mode unstable: not stabilizable
    m2 = model(np.diag([-1.0, 2.0]), [[1.0], [0.0]], [[1.0, 1.0]])
    assert not is_stabilizable(m2)


def test_pbh_detectable_but_not_observable():
    m = model(np.diag([1.0, -2.0]), [[1.0], [1.0]], [[1.0, 0.0]])
    assert not is_observable(m) and is_detectable(m)
    m2 = model(np.diag([-1.0, 2.0]), [[1.0], [1.0]], [[1.0, 0.0]])
    assert not is_detectable(m2)


def test_discrete_stability_region():
    # |z| = 0.5 is stable in discrete time; the uncontrollable 0.5 mode keeps stabilizability
    m = model(np.diag([1.5, 0.5]), [[1.0], [0.0]], [[1.0, 1.0]], dt=0.01)
    assert is_stabilizable(m)
    m2 = model(np.diag([0.5, 1.5]), [[1.0], [0.0]], [[1.0, 1.0]], dt=0.01)
    assert not is_stabilizable(m2)
    assert not analyze(m).stable


def test_zeros_and_transfer_function():
    # (s + 3) / ((s + 1)(s + 2)) in controllable canonical form
    m = model([[0, 1], [-2, -3]], [[0], [1]], [[3, 1]])
    np.testing.assert_allclose(zeros(m), [-3.0])
    num, den = transfer_function(m)
    np.testing.assert_allclose(num, [1, 3])
    np.testing.assert_allclose(den, [1, 3, 2])


def test_mimo_transfer_function_is_refused():
    m = model(np.eye(2) * -1, np.eye(2), np.eye(2))
    with pytest.raises(ParameterError, match="not SISO"):
        transfer_function(m)
    assert analyze(m).transfer_function is None


def test_bandwidth_of_first_order_lag():
    m = model([[-5.0]], [[5.0]], [[1.0]])
    assert closed_loop_bandwidth(m) == pytest.approx(5.0, rel=1e-6)
    d = m.discretize(1e-3)
    assert closed_loop_bandwidth(d) == pytest.approx(5.0, rel=1e-2)
    with pytest.raises(ParameterError, match="unstable"):
        closed_loop_bandwidth(model([[1.0]], [[1.0]], [[1.0]]))


def test_time_constants():
    m = model(np.diag([-2.0, -10.0]), [[1.0], [1.0]], [[1.0, 1.0]])
    np.testing.assert_allclose(np.sort(time_constants(m)), [0.1, 0.5])
    np.testing.assert_allclose(np.sort(time_constants(m.discretize(1e-3))), [0.1, 0.5])
