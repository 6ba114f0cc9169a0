"""Procedures 1-3: sensor characteristic, sensor noise (Table 2), PWM map (Table 3).

Seed 001 gives no numbers for the sensor characteristic (only Figure 5 and the ~20 mm
saturation); recorded here: a degree-5 polynomial leaves 0.05 V rms on the lab calibration,
the manufacturer's calibration reads ~1.2 mm farther at the same voltage, and the degree-4
polynomial family of seed 000 (Table 4.1) is recovered from synthetic calibrations of the AGH
sensor.
"""


import numpy as np
import pytest

from maglab.errors import DataFormatError, ParameterError
from maglab.ident import (
    INTECO_PWM_POINTS,
    calibration_offset,
    fit_pwm_map,
    fit_sensor,
    load_measurements,
    load_sensor_calibration,
    noise_statistics,
)
from maglab.ident.synthetic import noise_record, pwm_points, sensor_calibration
from maglab.plants import AGH_SENSOR, IntecoParams
from shared_paths import DATA, needs_data

SENSOR = None if DATA is None else DATA / "identification" / "sensor"


# ------------------------------------------------------------------ procedure 1: sensor
@needs_data
def test_sensor_4_2_1_characteristic_and_saturation():
    cal = load_sensor_calibration(SENSOR / "sensor_data.mat")
    fit = fit_sensor(cal)
    # the flat tail beyond ~20 mm (section 4.2.1: saturation at about 20 mm) is left out
    assert fit.excluded == 6 and fit.z_range[1] == pytest.approx(0.0203)
    assert fit.forward.r2 > 0.9995 and fit.forward.rmse < 0.06
    assert fit.inverse_error < 0.2e-3  # degree-7 inverse within 0.2 mm
    v = fit.voltage_at(np.array([0.005, 0.010, 0.015]))
    assert np.allclose(fit.position_exact(v), [0.005, 0.010, 0.015], atol=1e-9)
    off = calibration_offset(fit, load_sensor_calibration(SENSOR / "mls2em_usb2_sensor.mat"))
    assert 0.8e-3 < np.median(off) < 1.5e-3  # manufacturer calibration reads ~1.2 mm farther


def test_sensor_round_trip_table_4_1_polynomial():
    """Seed 000 Table 4.1: ux = -0.0236 + 0.1461 x - 0.0419 x^2 + 0.0045 x^3 - 0.0001 x^4."""
    cal = sensor_calibration(AGH_SENSOR, np.linspace(0, 0.025, 51), noise=5e-3,
                             rng=np.random.default_rng(10))
    fit = fit_sensor(cal, degree=4, z_max=0.025)
    truth = {f"c{k}": c for k, c in enumerate(AGH_SENSOR.coefficients)}
    assert fit.forward.covers(truth)
    assert fit.position(AGH_SENSOR.voltage(0.015)) == pytest.approx(0.015, abs=0.3e-3)


def test_sensor_rejects_bad_options():
    cal = sensor_calibration(AGH_SENSOR, np.linspace(0, 0.025, 6), noise=1e-3,
                             rng=np.random.default_rng(0))
    with pytest.raises(DataFormatError, match="usable calibration points"):
        fit_sensor(cal, degree=5)
    with pytest.raises(ParameterError, match="degree must be an integer"):
        fit_sensor(cal, degree=0)


# ------------------------------------------------------------------ procedure 2: noise
@pytest.fixture(scope="module")
def table2():
    if DATA is None:
        pytest.skip("shared/data/inteco-mls not found beside the repository")
    return noise_statistics(load_measurements(SENSOR / "_last.mat"), ("z", "I1"))


def test_table2_infrared_sensor(table2):
    """Table 2: std 2.684386e-5 m, covariance 7.209085e-10 m^2 (10 windows of _last.mat)."""
    z = table2["z"]
    assert z.std == pytest.approx(2.684386e-5, rel=1e-6)
    assert z.variance == pytest.approx(7.209085e-10, rel=1e-6)
    # the Kalman filter that ran on the rig used the whole-record variance (data README)
    assert z.record_variance == pytest.approx(7.254756e-10, rel=1e-6)
    assert z.std_ci[0] < z.record_std < z.std_ci[1] and z.valid and z.r2 > 0.99


def test_table2_current_sensor(table2):
    """Table 2: std 6.482599e-3 A, covariance 4.207942e-5 A^2 (also the rig's KF R)."""
    i = table2["I1"]
    assert i.std == pytest.approx(6.482599e-3, rel=1e-6)
    assert i.variance == pytest.approx(4.207942e-5, rel=1e-6)
    # Table 2's "covariance" is not its "std" squared: mean of variances vs mean of stds
    assert i.variance != pytest.approx(i.std**2, rel=1e-4)


@needs_data
def test_noises_mat_position_is_clipped_not_noise():
    """sensor/noises.mat: the position sits at the 20 mm saturation for 3/4 of the record, so
    its spread is not sensor noise; the currents agree with Table 2 within 3 %. Its mean
    currents are the I1min, I2min of the rig's scripts (2.383e-2, 2.591e-2 A)."""
    res = noise_statistics(load_measurements(SENSOR / "noises.mat"), ("z", "I1", "I2"))
    assert not res["z"].valid and res["z"].saturated > 0.5
    assert res["I1"].valid and res["I1"].std == pytest.approx(6.4826e-3, rel=0.03)
    assert res["I1"].mean == pytest.approx(2.383122e-2, rel=1e-5)
    assert res["I2"].mean == pytest.approx(2.591441e-2, rel=1e-5)


def test_noise_round_trip():
    rec = noise_record({"z": (0.01, 2.7e-5), "I1": (0.02, 6.5e-3)},
                       rng=np.random.default_rng(11))
    res = noise_statistics(rec)
    for name, truth in rec.meta["truth"].items():
        lo, hi = res[name].std_ci
        assert lo < truth < hi


# ------------------------------------------------------------------ procedure 3: PWM map
def test_table3_control_to_voltage():
    """Table 3: V_min = 0.043 V, U_min = 5.179276 %, k = 11.658, c = -0.5608 V (eq. 13)."""
    fit = fit_pwm_map(*INTECO_PWM_POINTS)
    assert fit.n_dead == 1
    assert fit.V_min == pytest.approx(0.043)
    assert fit.U_min * 100 == pytest.approx(5.179276, rel=1e-6)
    assert fit.k == pytest.approx(11.658, rel=1e-5)
    assert fit.c == pytest.approx(-0.5608, rel=1e-4)
    assert fit.U_min_ci[0] < fit.U_min < fit.U_min_ci[1]
    assert fit.r2 > 0.9999
    # k's unit: with U in [0, 1], volts per unit duty cycle (Table 3 prints "V/%")
    assert fit.voltage(1.0) == pytest.approx(11.097, abs=1e-3)
    p = IntecoParams()
    assert (fit.k, fit.c, fit.V_min) == pytest.approx((p.k, p.c, p.V_min), rel=1e-4)


def test_pwm_round_trip():
    p = IntecoParams()
    U, V = pwm_points(p, np.linspace(0, 1, 21), noise=0.02, rng=np.random.default_rng(12))
    fit = fit_pwm_map(U, V)
    assert fit.n_dead == 2  # U = 0 and 0.05 are below U_min = 5.18 %
    assert fit.line.covers({"k": p.k, "c": p.c})
    assert fit.U_min_ci[0] < p.U_min < fit.U_min_ci[1]
    with pytest.raises(DataFormatError, match="at least 4"):
        fit_pwm_map([0, 1], [0, 1])
