"""LinearModel: discretization, python-control interop, immutability, validation."""

import control
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from maglab.errors import ParameterError
from maglab.linear import LinearModel, equilibrium, linearize
from maglab.plants import get_plant


@pytest.fixture(scope="module")
def inteco():
    plant = get_plant("inteco-rig")
    return linearize(plant, equilibrium(plant, z=0.010))


@pytest.mark.parametrize("method, control_method", [("zoh", "zoh"), ("tustin", "tustin"),
                                                    ("euler", "euler")])
def test_discretize_matches_python_control(inteco, method, control_method):
    ours = inteco.discretize(1e-3, method=method)
    theirs = control.c2d(inteco.to_control(), 1e-3, method=control_method)
    # compare similarity invariants: poles and the frequency response
    np.testing.assert_allclose(np.sort_complex(ours.poles()), np.sort_complex(theirs.poles()),
                               rtol=1e-9)
    w = np.array([1.0, 10.0, 100.0, 1000.0])
    ours_fr = control.frequency_response(ours.to_control(), w).complex
    theirs_fr = control.frequency_response(theirs, w).complex
    np.testing.assert_allclose(ours_fr, theirs_fr, rtol=1e-8)
    assert ours.dt == 1e-3 and ours.op is inteco.op


def test_zoh_is_exact_on_a_step(inteco):
    # exact ZOH: the discrete step response equals the continuous one at the samples
    d = inteco.discretize(1e-3)
    x = np.zeros(3)
    for _ in range(5):
        x = d.A @ x + d.B[:, 0]
    t, y = control.step_response(inteco.to_control(), T=np.linspace(0, 5e-3, 6))
    assert (d.C @ x)[0] == pytest.approx(y[-1], rel=1e-9)


def test_euler_form(inteco):
    d = inteco.discretize(2e-3, method="euler")
    np.testing.assert_allclose(d.A, np.eye(3) + inteco.A * 2e-3)
    np.testing.assert_allclose(d.B, inteco.B * 2e-3)


def test_control_roundtrip(inteco):
    back = LinearModel.from_control(inteco.to_control())
    np.testing.assert_allclose(back.A, inteco.A)
    assert back.state_names == inteco.state_names and back.output_names == ("z",)
    d = LinearModel.from_control(control.c2d(inteco.to_control(), 1e-3))
    assert d.dt == 1e-3


def test_matrices_are_read_only(inteco):
    with pytest.raises(ValueError):
        inteco.A[0, 0] = 1.0


def test_numerical_and_analytic_linearization_agree():
    for name in ("manna", "agh", "inteco", "inteco-rig"):
        plant = get_plant(name)
        lo, hi = plant.position_bounds
        op = equilibrium(plant, position=lo + 0.4 * (hi - lo) if name == "manna" else
                         {"agh": 0.015}.get(name, 0.010))
        a, n = linearize(plant, op), linearize(plant, op, method="numerical")
        np.testing.assert_allclose(a.A, n.A, rtol=1e-6, atol=1e-6 * np.abs(a.A).max())
        np.testing.assert_allclose(a.B, n.B, rtol=1e-6)
        np.testing.assert_allclose(a.C, n.C, atol=1e-9)


def test_errors(inteco):
    with pytest.raises(ParameterError, match="unknown method 'foh'"):
        inteco.discretize(1e-3, method="foh")
    with pytest.raises(ParameterError, match="positive"):
        inteco.discretize(-1e-3)
    with pytest.raises(ParameterError, match="already discrete"):
        inteco.discretize(1e-3).discretize(1e-3)
    with pytest.raises(ParameterError, match="unknown output 'q'"):
        inteco.with_outputs(["q"])
    with pytest.raises(ParameterError, match="shape"):
        LinearModel(A=np.eye(2), B=np.ones((3, 1)), C=np.ones((1, 2)), D=np.zeros((1, 1)))
    with pytest.raises(ParameterError, match="non-finite"):
        LinearModel(A=[[np.nan]], B=[[1.0]], C=[[1.0]], D=[[0.0]])
    with pytest.raises(ParameterError, match="linearize: unknown method"):
        linearize(get_plant("inteco"), inteco.op, method="magic")


@given(st.floats(min_value=1e-4, max_value=2e-2))
def test_zoh_poles_are_exponentials(Ts):
    plant = get_plant("agh")
    m = linearize(plant, equilibrium(plant, x1=0.012))
    d = m.discretize(Ts)
    np.testing.assert_allclose(np.sort(d.poles().real), np.sort(np.exp(m.poles().real * Ts)),
                               rtol=1e-8)


def test_scaled_roundtrip(inteco):
    s = inteco.scaled(state_scale=[1e3, 1, 1], input_scale=[1], output_scale=[1e3],
                      time_scale=1e-3)
    back = s.scaled(state_scale=[1e-3, 1, 1], input_scale=[1], output_scale=[1e-3],
                    time_scale=1e3)
    np.testing.assert_allclose(back.A, inteco.A, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(np.sort(s.poles().real), np.sort(inteco.poles().real) * 1e-3)
