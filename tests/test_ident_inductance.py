"""Procedure 4: inductance from current steps (seed 001 section 4.4, eqs 32 and 7, Table 4)
and the first-order current loop (seed 000 section 4.3, eqs 4.5-4.8).

Recorded against the report:

* Table 4's ``az``, ``Lz`` and R^2 = 0.961 are reproduced to 0.2 %. ``L0``, ``aI``, ``bI``, ``LI``
  are not (differences 10-46 %) but Table 4's values lie inside their 95 % intervals: the
  current terms are nearly unidentifiable (|correlation| of L0, bI, LI above 0.98).
* Table 4's "210 points" is the size of the authors' 21 x 10 result array; the 21 files hold
  165 rising steps (files 1.01-1.09 have 5, the others 10).
* Table 5's L0, aI, bI, LI (re-fit with az, Lz of the levitation test held) are reproduced to
  1 %.
* eq. (32) assumes dL/dI = 0; on steps simulated with the full L(z, I) the two-stage method
  biases the current terms (aI comes out about 3 times too small), as the report suspects.
  The grey-box transient fit recovers them.
"""

from dataclasses import replace

import numpy as np
import pytest

from maglab.errors import ParameterError
from maglab.ident import (
    INDUCTANCE_NAMES,
    fit_current_steps,
    fit_first_order,
    fit_inductance_model,
    fit_inductance_transients,
    load_directory,
)
from maglab.ident.synthetic import agh_current_response, current_steps
from maglab.plants import AghParams, IntecoParams
from maglab.plants.registry import INTECO_RIG, INTECO_TABLE4
from shared_paths import DATA

TABLE4 = {k: getattr(INTECO_TABLE4, k) for k in INDUCTANCE_NAMES}
TABLE5 = {k: getattr(IntecoParams(), k) for k in INDUCTANCE_NAMES}


@pytest.fixture(scope="module")
def records():
    if DATA is None:
        pytest.skip("shared/data/inteco-mls not found beside the repository")
    return load_directory(DATA / "identification" / "inductance")


@pytest.fixture(scope="module")
def steps(records):
    return fit_current_steps(records)


@pytest.fixture(scope="module")
def table4(steps):
    return fit_inductance_model(steps)


def test_eq32_steps_found(records, steps):
    assert len(records) == 21
    assert len(steps) == 165  # Table 4's "210" is the 21 x 10 array, 45 cells empty
    # the smallest steps (U = 0.1, 0.15 A against 6.5 mA of noise, and where eq. 32's final
    # current V/R is least accurate) fit worst; from U = 0.3 up every step has R^2 > 0.95
    assert all(s.fit.r2 > 0.95 for s in steps if s.U1 >= 0.3)
    assert min(s.fit.r2 for s in steps) > 0.3
    L = np.array([s.L for s in steps])
    assert 0.05 < L.min() and L.max() < 0.16  # 50-160 mH


def test_table4_position_terms_and_r2(table4):
    """Table 4: az = 183.7302 1/m, Lz = 3.438228e-2 H, R^2 = 0.961."""
    assert table4.fit["az"] == pytest.approx(TABLE4["az"], rel=2e-3)
    assert table4.fit["Lz"] == pytest.approx(TABLE4["Lz"], rel=2e-3)
    assert table4.r2 == pytest.approx(0.961, abs=5e-4)


def test_table4_current_terms_within_their_intervals(table4):
    """Table 4's L0, aI, bI, LI differ from this fit by 10-46 % but lie inside its 95 %
    intervals: these terms are strongly correlated."""
    assert table4.fit.covers(TABLE4)
    measured = {"L0": 0.06710, "aI": 5.216, "bI": 0.980, "LI": 0.03403}
    for name, value in measured.items():
        assert table4.fit[name] == pytest.approx(value, rel=2e-3)
    corr = table4.fit.correlation()
    i = {n: k for k, n in enumerate(table4.fit.names)}
    assert abs(corr[i["L0"], i["LI"]]) > 0.98 and abs(corr[i["bI"], i["LI"]]) > 0.98


def test_table5_current_terms_refit(steps):
    """Table 5: with az, Lz of the active-levitation test held, L0 = 6.539244e-2 H,
    aI = 5.296552, bI = 1.042271 A, LI = 3.288792e-2 H."""
    fit = fit_inductance_model(steps, fixed={"az": TABLE5["az"], "Lz": TABLE5["Lz"]})
    for name in ("L0", "aI", "bI", "LI"):
        assert fit.fit[name] == pytest.approx(TABLE5[name], rel=0.01), name
    assert fit.fit.fixed == {"az": TABLE5["az"], "Lz": TABLE5["Lz"]}


def test_eq32_round_trip_constant_inductance():
    """Steps simulated with L independent of I (LI = 0): eq. (32) is exact, each step gives
    back L(z) within its errors and eq. (7) recovers L0, az, Lz within the 95 % intervals."""
    p = replace(INTECO_RIG, LI=0.0)
    rng = np.random.default_rng(20)
    recs = [current_steps(p, z=z, rng=rng, levels=(0.2, 0.4, 0.6, 0.8, 1.0))
            for z in np.linspace(1e-3, 18e-3, 6)]
    steps = fit_current_steps(recs, params=p)
    err = np.array([(s.L - p.inductance_upper(s.z, s.I)) / s.L_stderr for s in steps])
    assert np.mean(np.abs(err)) < 1.5 and np.max(np.abs(err)) < 4
    fit = fit_inductance_model(steps, fixed={"aI": 1.0, "bI": 0.0, "LI": 0.0})
    assert fit.fit.covers({"L0": p.L0, "az": p.az, "Lz": p.Lz})


@pytest.fixture(scope="module")
def full_synthetic():
    rng = np.random.default_rng(21)
    return [current_steps(INTECO_RIG, z=z, rng=rng) for z in np.linspace(1e-3, 18e-3, 8)]


def test_eq32_bias_with_current_dependent_inductance(full_synthetic):
    """The report's caveat, quantified: with dL/dI != 0 the two-stage fit keeps the position
    terms (az within 10 %) but misplaces the current terms (aI far outside)."""
    fit = fit_inductance_model(fit_current_steps(full_synthetic, params=INTECO_RIG))
    assert fit.fit["az"] == pytest.approx(INTECO_RIG.az, rel=0.1)
    assert fit.fit["Lz"] == pytest.approx(INTECO_RIG.Lz, rel=0.05)
    assert fit.fit["aI"] < 0.5 * INTECO_RIG.aI


def test_transient_fit_round_trip(full_synthetic):
    """Grey-box fit of eq. (7) to the transients recovers every coefficient; six parameters
    are checked jointly at the Bonferroni level 1 - 0.05/6."""
    fit = fit_inductance_transients(full_synthetic, params=INTECO_RIG, level=1 - 0.05 / 6)
    truth = {k: getattr(INTECO_RIG, k) for k in INDUCTANCE_NAMES}
    assert fit.fit.covers(truth)
    assert fit.r2 > 0.999
    with pytest.raises(ParameterError, match="current_model"):
        fit_inductance_transients(full_synthetic, current_model="magic")


def test_first_order_current_loop_round_trip():
    """Seed 000 4.3: T = 6.83 ms, k = 0.2375, uc = 0.2077 V from a 20 Hz square wave (Fig. 4.5)
    by the output-error fit of eqs (4.5)-(4.8)."""
    p = AghParams()
    rec = agh_current_response(p, rng=np.random.default_rng(22))
    fit = fit_first_order(rec.time, rec["u"], rec["x3"])
    assert fit.fit.covers({"T": p.T, "K": p.k, "u0": p.uc})
    assert fit.arx_T == pytest.approx(p.T, rel=0.02)  # equation error: close, slightly biased


def test_first_order_on_rig_steps(records):
    """The Inteco coil as a first-order loop (V = V(U) of eq. 13): R = 1/K about 4.1-4.2 ohm
    (Table 1: 4.17) and L = T R about 100-125 mH, one value per file."""
    p = IntecoParams()
    for rec in records[::5]:
        fit = fit_first_order(rec.time, p.voltage(rec["U1"]), rec["I1"], fix_u0=0.0)
        assert 4.0 < 1.0 / fit.K < 4.3
        assert 0.09 < fit.T / fit.K < 0.13
        assert fit.fit.r2 > 0.99
