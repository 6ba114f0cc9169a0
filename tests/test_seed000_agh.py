"""Seed 000 (P. Bania, AGH thesis): the current-controlled levitator of Table 4.1.

The thesis works in mm and ms; maglab in SI. Tests convert at the boundary with
``to_thesis_units`` to compare with the printed numbers.
"""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from maglab.errors import InfeasibleOperatingPoint, ParameterError
from maglab.linear import (
    analyze,
    equilibrium,
    free_fall_time,
    linearize,
    minimum_discrete_pole,
    minimum_time_constant,
    sampling_period_from_bandwidth,
    sweep_operating_points,
    to_thesis_units,
)
from maglab.plants import AGH_SENSOR, AghParams, get_plant
from maglab.plants.agh import AGH_SENSOR_FORWARD_MM, AGH_SENSOR_INVERSE_PUBLISHED


@pytest.fixture(scope="module")
def plant():
    return get_plant("agh")


def test_table41_inductance_law_in_thesis_units():
    # L(x1) = 39.56 / (0.0273 x1 + 0.0908) + 460.2 mH with x1 in mm; L'(x1) = 1.08 / (...)^2 H/m
    p = AghParams()
    for x_mm in (0.0, 5.0, 15.0, 25.0):
        den = 0.0273 * x_mm + 0.0908
        assert p.inductance(x_mm * 1e-3) * 1e3 == pytest.approx(39.56 / den + 460.2)
        assert -p.dinductance(x_mm * 1e-3) == pytest.approx(1.08 / den**2, rel=1e-3)


def test_eq415_steady_state_current_at_17mm(plant):
    # thesis: x0 = [17 0 0.5549] (sections 6.3); eq. (4.15): the current is linear in x1
    assert equilibrium(plant, x1=0.017).x[2] == pytest.approx(0.5549, rel=1e-3)


def test_eq415_steady_state_current_at_15mm(plant):
    """The thesis prints 0.503 A at 15 mm (section 6.3); the law gives 0.0273*15 + 0.0908 =
    0.5003 A (with sqrt(2 m g / 1.08) = 0.99958), within 1 %: the printed value is likely
    0.5003 with a digit dropped. Section 6.1 rounds it to 0.5 and section 3.3 prints 0.5225."""
    i15 = equilibrium(plant, x1=0.015).x[2]
    assert i15 == pytest.approx(0.503, rel=1e-2)
    assert i15 == pytest.approx(0.5003, rel=1e-3)
    assert i15 != pytest.approx(0.5225, rel=1e-2)  # section 3.3's x0: inconsistent, recorded


def test_eq316_control_at_equilibrium(plant):
    """u0 = x30 / k - uc reproduces section 6.1's x0 = [15 0 0.5], u0 = 1.9. The thesis's other
    printed u0 (2.106 at 15 mm, 2.23 at 17 mm) fit neither sign of uc: 2.106 = x30 / k without
    uc, and 2.23 matches no combination (x30 / k - uc = 2.128). Recorded."""
    p = plant.params
    u15 = equilibrium(plant, x1=0.015).u[0]
    assert 0.5 / p.k - p.uc == pytest.approx(1.9, abs=0.005)
    assert u15 == pytest.approx(1.9, abs=0.01)
    x30_17 = equilibrium(plant, x1=0.017).x[2]
    assert x30_17 / p.k == pytest.approx(2.336, abs=0.001)  # not 2.23
    assert x30_17 / p.k - p.uc == pytest.approx(2.128, abs=0.001)  # not 2.23
    assert equilibrium(plant, x1=0.015).x[2] / p.k == pytest.approx(2.106, abs=0.001)


def test_eq313_current_bounds(plant):
    p = plant.params
    assert plant.current_limits == pytest.approx((p.k * p.uc, p.k * (p.u_max + p.uc)))


def test_eq51_structure_in_thesis_units(plant):
    m = to_thesis_units(linearize(plant, equilibrium(plant, x1=0.015)))
    p = plant.params
    # per ms: a21 = L''(x0) x30^2 / (2 m) (mm, ms), a23 = L'(x0) x30 / m, a33 = -1/T, b = k/T
    assert m.A[1, 0] == pytest.approx(2 * 27.3 * 9.81 / (0.0273 * 15 + 0.0908) * 1e-6, rel=1e-9)
    assert m.A[1, 2] == pytest.approx(-2 * 9.81 / 0.50009 * 1e-3, rel=1e-4)
    assert m.A[2, 2] == pytest.approx(-1 / 6.83)
    assert m.B[2, 0] == pytest.approx(p.k / 6.83)
    assert m.A[0, 1] == 1.0  # x1 [mm]' = x2 [m/s] when time is in ms
    assert m.state_units[0] == "mm"


def test_section52_controllable_observable(plant):
    report = analyze(linearize(plant, equilibrium(plant, x1=0.015)))
    assert report.controllable and report.observable
    # (5.11): negative gain: positive control pulls the ball towards the magnet
    num, _ = report.transfer_function
    assert num[-1] < 0


def test_fig51_time_constant_near_coil_is_a_third_of_far(plant):
    # "at a distance of 25 mm it is almost three times greater than near zero"
    sweep = sweep_operating_points(plant, [0.0, 0.025])
    near, far = sweep.unstable_time_constant
    assert near / far == pytest.approx(1 / 3, abs=0.03)
    assert far / near == pytest.approx(2.92, abs=0.02)


def test_fig52_eigenvalue_pattern(plant):
    sweep = sweep_operating_points(plant, np.linspace(0.001, 0.025, 25))
    s1, s2, s3 = sweep.poles[:, 0].real, sweep.poles[:, 1].real, sweep.poles[:, 2].real
    np.testing.assert_allclose(s1, -s3 if np.all(s2 < s3) else -s2, rtol=1e-9)  # +-sqrt(a21)
    assert np.all(np.diff(s1) < 0)  # slower away from the coil
    np.testing.assert_allclose(np.sort(sweep.poles.real, axis=1)[:, 0], -1 / 6.83e-3)


def test_fig53_discrete_poles_at_2ms(plant):
    # section 5.4: "real positive and single ... one of the eigenvalues always lies outside"
    sweep = sweep_operating_points(plant, np.linspace(0.0, 0.025, 26), Ts=2e-3)
    z = sweep.discrete_poles
    assert np.all(np.abs(z.imag) < 1e-12) and np.all(z.real > 0)
    assert np.all((np.abs(z) > 1).sum(axis=1) == 1)
    m = linearize(plant, equilibrium(plant, x1=0.015)).discretize(2e-3)
    np.testing.assert_allclose(np.sort(m.poles().real), np.sort(np.exp(2e-3 * np.array(
        [-1 / 6.83e-3, -32.72, 32.72]))), rtol=1e-3)
    # z1, z2 lie "symmetrically relative to (1, 0)" only to first order: z1 z2 = 1 exactly
    zs = np.sort(m.poles().real)
    assert zs[1] * zs[2] == pytest.approx(1.0, rel=1e-12)


def test_eq320_eq321_minimum_transient_bounds():
    # "for x = 5mm, Ts = 2ms we have T >= 10ms and lambda >= 0.83"
    assert free_fall_time(0.005) == pytest.approx(0.03193, rel=1e-3)
    assert minimum_time_constant(0.005) == pytest.approx(10.6e-3, rel=1e-2)
    assert minimum_discrete_pole(0.005, 2e-3) == pytest.approx(0.83, abs=0.005)


def test_section61_sampling_period_rule():
    # "Assuming a = 10, b = 95 rad/s, we have Ts = 3.3 ms"
    assert sampling_period_from_bandwidth(95.0, factor=10) == pytest.approx(3.3e-3, rel=1e-2)


def test_table41_sensor_polynomial_and_numerical_inverse():
    volts = AGH_SENSOR.voltage(np.array([0.0, 0.010, 0.025]))
    np.testing.assert_allclose(volts, np.polynomial.polynomial.polyval(
        [0.0, 10.0, 25.0], AGH_SENSOR_FORWARD_MM))
    assert AGH_SENSOR.voltage_range[0] < AGH_SENSOR.voltage_range[1]


@given(st.floats(min_value=0.0, max_value=0.025))
def test_sensor_inverse_roundtrip(x):
    assert AGH_SENSOR.position(AGH_SENSOR.voltage(x)) == pytest.approx(x, abs=1e-9)


def test_sensor_saturates_outside_its_range():
    assert AGH_SENSOR.voltage(0.03) == pytest.approx(AGH_SENSOR.voltage(0.025))
    assert AGH_SENSOR.position(100.0) == pytest.approx(0.025)


def test_table41_published_inverse_does_not_invert_the_polynomial():
    """Recorded discrepancy: the printed inverse (eq. 4.3 garbled; coefficients a1..a8) does not
    invert the printed forward polynomial for either sign of ux, by tens of mm or more."""
    x_mm = np.linspace(8.0, 20.0, 7)
    ux = np.polynomial.polynomial.polyval(x_mm, AGH_SENSOR_FORWARD_MM)
    for sign in (1.0, -1.0):
        back = np.polynomial.polynomial.polyval(sign * ux, AGH_SENSOR_INVERSE_PUBLISHED)
        assert np.max(np.abs(back - x_mm)) > 10.0


def test_outside_current_range_is_infeasible():
    # with u_max = 0.5 V the coil cannot hold the ball at 25 mm
    import dataclasses

    from maglab.plants import AghPlant

    weak = AghPlant(dataclasses.replace(AghParams(), u_max=0.5))
    with pytest.raises(InfeasibleOperatingPoint, match=r"feasible x1 in \[0, "):
        equilibrium(weak, x1=0.025)


def test_figs33_34_slower_current_decay_option():
    """Seed 000 Figs 3.3-3.4: the current rises with a shorter time constant than it falls;
    ``T_fall`` models it (default None: the thesis's single T of eq. 3.9)."""
    import dataclasses

    from maglab.plants import AghPlant
    from maglab.plants.compiled import f as compiled_f
    from maglab.plants.compiled import jac as compiled_jac
    from maglab.plants.compiled import kernel_spec

    slow = AghPlant(dataclasses.replace(AghParams(), T_fall=12e-3))
    x = np.array([0.015, 0.0, 0.5])
    rising, falling = slow.f(x, [3.0])[2], slow.f(x, [0.5])[2]
    assert rising == pytest.approx((-0.5 + 0.2375 * 3.2077) / 6.83e-3)
    assert falling == pytest.approx((-0.5 + 0.2375 * 0.7077) / 12e-3)
    kind, theta = kernel_spec(slow)
    for u in (0.5, 3.0):
        np.testing.assert_allclose(compiled_f(kind, theta, x, np.array([u])), slow.f(x, [u]))
        np.testing.assert_allclose(compiled_jac(kind, theta, x, np.array([u])),
                                   slow.jacobians(x, [u])[0])
    with pytest.raises(ParameterError, match="T_fall"):
        dataclasses.replace(AghParams(), T_fall=-1.0)
