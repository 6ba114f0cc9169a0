"""Procedures 5 and 6: force law from levitation onset (seed 001 4.5, eq. 37) and the
active-levitation re-identification (seed 001 4.6, eq. 38, Table 5); the force-law factor.

Recorded:

* Table 5's az = 158.5423 1/m, Lz = 4.044743e-2 H are reproduced to 7 digits from the 12
  operating points the authors read by hand (their script, m = 60.54 g); the automatic
  extraction from all step and multi-step logs (65 plateaus) gives az = 157.4 +- 2.0 1/m,
  Lz = 40.17 +- 0.35 mH, within 1 % and with Table 5 inside the 95 % intervals.
* Force test (19 ramps; 01 and 02 excluded, their resting height is the sensor's 20 mm
  saturation): Lz = 53.7 mH, az = 164 1/m with the report's factor 2.
* The factor-2 question (data README): the levitated operating points carry 14 % more current
  than the onset curve at the same height (kappa = 2 / 1.14^2 = 1.54 [1.44, 1.65]). Neither
  candidate is inside the interval, but the report's eq. (37), dL/dz = -2 m g / I^2, predicts
  the holding currents with 12 % rms error, the authors' script's -m g / I^2 with 24 %: the
  factor is 2. With the script's factor (and its onset rule) the force fit comes near Table 4's
  az, Lz (the electrical identification: 7 % and 13 % off), far from the levitated rig. The
  remaining 14 % equals a 1.6 mm position offset between the two experiments (the lab's and the
  manufacturer's sensor calibrations differ by 1.2 mm).
"""

import glob
from pathlib import Path

import numpy as np
import pytest

from maglab.errors import DataFormatError
from maglab.ident import (
    REPORT_OPERATING_POINTS,
    check_force_law,
    detect_onset,
    extract_operating_points,
    fit_force,
    fit_levitation,
    load_directory,
    load_logouts,
)
from maglab.ident.synthetic import force_ramp, levitation_log
from maglab.plants import IntecoParams
from maglab.plants.registry import INTECO_RIG, INTECO_TABLE4
from shared_paths import DATA

TABLE5 = IntecoParams()
M_RIG = 0.06054


@pytest.fixture(scope="module")
def force_records():
    if DATA is None:
        pytest.skip("shared/data/inteco-mls not found beside the repository")
    return load_directory(DATA / "identification" / "force")


@pytest.fixture(scope="module")
def force2(force_records):
    return fit_force(force_records, m=M_RIG)


@pytest.fixture(scope="module")
def points():
    if DATA is None:
        pytest.skip("shared/data/inteco-mls not found beside the repository")
    files = sorted(glob.glob(str(DATA / "closed-loop" / "*" / "*.mat")))
    return extract_operating_points([load_logouts(f) for f in files])


# ------------------------------------------------------------------ procedure 6
def test_table5_from_the_authors_operating_points():
    """Table 5: az = 1.585423e2 1/m, Lz = 4.044743e-2 H (eq. 38 without the lower coil)."""
    fit = fit_levitation(REPORT_OPERATING_POINTS, params=INTECO_RIG, include_lower=False)
    assert fit.az == pytest.approx(TABLE5.az, rel=1e-6)
    assert fit.Lz == pytest.approx(TABLE5.Lz, rel=1e-6)
    with_lower = fit_levitation(REPORT_OPERATING_POINTS, params=INTECO_RIG)
    assert with_lower.az == pytest.approx(TABLE5.az, rel=1e-4)  # the idle lower coil: < 0.01 %


def test_table5_from_all_closed_loop_logs(points):
    assert len(points) == 65
    assert all(p.z_std < 0.1e-3 for p in points)
    fit = fit_levitation(points, params=INTECO_RIG)
    assert fit.az == pytest.approx(157.38, rel=1e-3)
    assert fit.Lz == pytest.approx(40.17e-3, rel=1e-3)
    assert fit.az == pytest.approx(TABLE5.az, rel=0.01)
    assert fit.Lz == pytest.approx(TABLE5.Lz, rel=0.01)
    assert fit.fit.covers({"az": TABLE5.az, "Lz": TABLE5.Lz})
    assert fit.fit.r2 > 0.98
    # the holding current at the design point, eq. (39): about 0.95 A at 10 mm
    assert float(fit.holding_current(0.010)) == pytest.approx(0.95, abs=0.01)


def test_mass_scales_lz():
    """Only Lz / m is seen by a levitation test: Table 1's 61.57 g gives Lz 1.7 % larger."""
    a = fit_levitation(REPORT_OPERATING_POINTS, params=INTECO_RIG)
    b = fit_levitation(REPORT_OPERATING_POINTS, params=IntecoParams())
    assert b.Lz / a.Lz == pytest.approx(0.06157 / 0.06054, rel=1e-4)
    assert b.az == pytest.approx(a.az, rel=1e-6)


def test_levitation_round_trip():
    log = levitation_log(INTECO_RIG, [8e-3, 9e-3, 10e-3, 11e-3, 12e-3, 10e-3],
                         rng=np.random.default_rng(30))
    pts = extract_operating_points([log])
    assert len(pts) == 6
    fit = fit_levitation(pts, params=INTECO_RIG)
    assert fit.fit.covers({"az": INTECO_RIG.az, "Lz": INTECO_RIG.Lz})


# ------------------------------------------------------------------ procedure 5
def test_force_onsets(force2):
    excluded = sorted(Path(o.source).name for o in force2.onsets if o not in force2.used)
    assert excluded == ["01.mat", "02.mat"]  # resting at the 20 mm saturation
    assert len(force2.used) == 17
    for o in force2.used:  # onset 60-85 ms before the 0.5 mm departure, as in simulation
        assert 0.05 < o.lead < 0.09
    assert force2.Lz == pytest.approx(53.67e-3, rel=2e-3)
    assert force2.az == pytest.approx(164.0, rel=2e-3)
    assert force2.fit.r2 > 0.98


def test_force_with_the_scripts_factor_matches_table4_not_table5(force_records):
    """The authors' -m g / I^2 (and their onset 60 samples before the jump) gives az, Lz
    near Table 4's electrical identification (183.7 1/m, 34.4 mH): 170 1/m, 30.0 mH."""
    fit = fit_force(force_records, m=M_RIG, factor=1.0, method="authors")
    assert fit.az == pytest.approx(INTECO_TABLE4.az, rel=0.08)
    assert fit.Lz == pytest.approx(INTECO_TABLE4.Lz, rel=0.15)
    assert abs(fit.Lz - TABLE5.Lz) / TABLE5.Lz > 0.2


def test_factor_2_question_settled_by_levitated_operating_points(force2, points):
    check = check_force_law(force2, [p.z for p in points], [p.I1 for p in points])
    assert check.z.size == 65
    assert check.ratio == pytest.approx(1.140, abs=0.005)
    assert check.kappa == pytest.approx(1.54, abs=0.01)
    lo, hi = check.kappa_ci
    assert 1.40 < lo < check.kappa < hi < 1.70  # neither 1 nor 2 is inside ...
    assert check.rms_error[2.0] == pytest.approx(0.123, abs=0.003)
    assert check.rms_error[1.0] == pytest.approx(0.241, abs=0.003)
    assert check.verdict == 2.0  # ... but the report's factor 2 is twice as close
    assert check.z_offset == pytest.approx(1.6e-3, abs=0.1e-3)


@pytest.mark.parametrize("method", ["threshold", "authors"])
def test_factor_verdict_does_not_depend_on_the_onset_rule(force_records, points, method):
    fit = fit_force(force_records, m=M_RIG, method=method)
    check = check_force_law(fit, [p.z for p in points], [p.I1 for p in points])
    assert check.verdict == 2.0
    assert check.rms_error[2.0] < check.rms_error[1.0]


@pytest.fixture(scope="module")
def synthetic_ramps():
    rng = np.random.default_rng(31)
    return [force_ramp(INTECO_RIG, z0=z, rng=rng) for z in np.linspace(3e-3, 18e-3, 10)]


def test_force_round_trip(synthetic_ramps):
    """Simulated ramps: the model-corrected onset is within one sample (5 ms) and 0.5 % of the
    true one, and Lz, az come back within their 95 % intervals (factor 2 is exact for the
    model)."""
    for rec in synthetic_ramps:
        o = detect_onset(rec, az=INTECO_RIG.az)
        assert o.time == pytest.approx(rec.meta["onset"]["time"], abs=5e-3)
        assert o.I == pytest.approx(rec.meta["onset"]["I"], rel=5e-3)
    fit = fit_force(synthetic_ramps, m=INTECO_RIG.m)
    assert fit.fit.covers({"Lz": INTECO_RIG.Lz, "az": INTECO_RIG.az})


def test_force_onset_rules_on_synthetic_ramps(synthetic_ramps):
    """The uncorrected threshold crossing is late (current too high), the authors' rule early:
    both bias Lz by several percent."""
    late = fit_force(synthetic_ramps, m=INTECO_RIG.m, method="threshold")
    early = fit_force(synthetic_ramps, m=INTECO_RIG.m, method="authors")
    assert late.Lz < 0.97 * INTECO_RIG.Lz
    assert early.Lz > 1.1 * INTECO_RIG.Lz
    assert not late.fit.covers({"Lz": INTECO_RIG.Lz})


def test_force_law_check_needs_points_in_range(force2):
    with pytest.raises(DataFormatError, match="within the onset heights"):
        check_force_law(force2, [0.030, 0.031], [2.0, 2.1])
