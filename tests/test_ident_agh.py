"""Procedure 7: the AGH thesis's identification (seed 000 chapter 4) on synthetic data.

Eq. (4.10) is garbled in the extraction; read with (4.11), (4.12), (4.15) and Table 4.1 it is
L(x) = L0 + 2 m g / (a (a x + b)), so that the steady current is the line x30 = a x + b
(0.0273 A/mm, 0.0908 A: 0.500 A at 15 mm, the thesis's operating point). Table 4.1's
39.56 mH numerator is 2 m g / a to 0.08 %; the preset keeps it, so the exact thesis-form
parameters of the preset are a = 27.289 A/m, b = 0.090763 A.
"""

import numpy as np
import pytest

from maglab.errors import DataFormatError, ParameterError
from maglab.ident import (
    ac_inductance,
    fit_ac_inductance,
    fit_current_gain,
    fit_steady_current_line,
    identify_agh,
    thesis_parameters,
)
from maglab.ident.synthetic import (
    agh_ac_measurements,
    agh_current_gain_points,
    agh_steady_currents,
)
from maglab.plants import AghParams, AghPlant

P = AghParams()
TRUE = thesis_parameters(P)


def test_thesis_parametrization_of_table_4_1():
    assert TRUE["a"] == pytest.approx(27.289, abs=1e-3)
    assert TRUE["b"] == pytest.approx(0.090763, abs=1e-6)
    # 2 m g / a reproduces Table 4.1's numerator to 0.08 %
    assert 2 * P.m * P.g / P.a == pytest.approx(P.Lc, rel=1e-3)
    # the steady current line of eq. (4.15) is the holding current of eq. (3.16)
    x = np.linspace(5e-3, 20e-3, 4)
    assert np.allclose(AghPlant(P).holding_current(x), TRUE["a"] * x + TRUE["b"], rtol=1e-12)
    assert TRUE["a"] * 0.015 + TRUE["b"] == pytest.approx(0.50, abs=0.002)  # x0 = 15 mm


def test_eq_4_13_ac_inductance_formula():
    L = 0.5
    I = 10.0 / np.hypot(3.2, 314.0 * L)
    assert ac_inductance(10.0, I, R=3.2) == pytest.approx(L)
    with pytest.raises(ParameterError, match="must exceed the resistance"):
        ac_inductance(1.0, 1.0, R=3.2)


def test_ac_inductance_round_trip():
    x, U, I = agh_ac_measurements(P, np.linspace(0, 0.025, 26), rng=np.random.default_rng(40))
    fit = fit_ac_inductance(x, U, I, R=3.2, m=P.m)
    assert fit.fit.covers(TRUE)
    assert fit.Lc == pytest.approx(2 * P.m * P.g / fit.fit["a"], rel=1e-12)
    assert fit.Lc == pytest.approx(P.Lc, rel=0.01)  # Table 4.1: 39.56 mH
    assert np.allclose(fit.dinductance(0.015), P.dinductance(0.015), rtol=0.03)
    params = fit.to_params()
    assert params.L0 == pytest.approx(fit.fit["L0"])


def test_steady_current_line_round_trip():
    x, I = agh_steady_currents(P, np.linspace(5e-3, 20e-3, 16), rng=np.random.default_rng(41))
    fit = fit_steady_current_line(x, I, m=P.m)
    assert fit.fit.covers({"a": TRUE["a"], "b": TRUE["b"]})
    assert fit.fit.r2 > 0.999
    assert fit.to_params().L0 == P.L0  # a steady-state test does not see L0


def test_current_gain_round_trip():
    """Eq. (4.4): k = 0.2375 A/V, uc = 0.2077 V (Table 4.1)."""
    u, I = agh_current_gain_points(P, np.linspace(0.5, 9.0, 12), rng=np.random.default_rng(42))
    fit = fit_current_gain(u, I)
    assert fit.fit.covers({"k": P.k, "uc": P.uc})


def test_identify_agh_all_procedures(tmp_path):
    rep = identify_agh(rng=np.random.default_rng(43), plots=tmp_path)
    assert rep.ac.fit.covers(TRUE)
    assert rep.line.fit.covers({"a": TRUE["a"], "b": TRUE["b"]})
    assert rep.gain.fit.covers({"k": P.k, "uc": P.uc})
    assert rep.loop.fit.covers({"T": P.T, "K": P.k, "u0": P.uc})
    assert len(rep.plots) == 3 and all((tmp_path / f).stat().st_size > 10_000
                                       for f in rep.plots)
    d = rep.as_dict()
    assert d["current_loop"]["T"] == pytest.approx(6.83e-3, rel=0.01)


def test_agh_input_checks():
    with pytest.raises(DataFormatError, match="at least 3"):
        fit_steady_current_line([0.01, 0.02], [0.3, 0.6])
    with pytest.raises(DataFormatError, match="at least 4"):
        fit_ac_inductance([0.0], [10.0], [0.05], R=3.2)
