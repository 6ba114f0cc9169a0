"""Seed 002, eqs 36-39 and section 4: the platen's dynamics, equilibria, linearization and the
calibration of the parameters the seed does not give (with its residuals)."""

from dataclasses import replace

import numpy as np
import pytest

from maglab.errors import InfeasibleOperatingPoint, ParameterError
from maglab.linear import analyze, equilibrium, linearize, numerical_jacobians
from maglab.plants import get_plant
from maglab.plants.platen import (
    SEED_EQUILIBRIA,
    SEED_WELL_POSED,
    PlatenParams,
    PlatenPlant,
    calibrate,
    calibration_residuals,
)
from maglab.plants.platen.calibration import FREE_PARAMETERS

PLANT = get_plant("platen")
P = PLANT.params
#: the same fit in the physical d-axis orientation (calibration module notes)
PHYSICAL = PlatenPlant(replace(P, d_axis=1, W_kw=175.8772, M=0.04728937))


def test_preset_is_the_calibrated_default():
    assert isinstance(PLANT, PlatenPlant)
    assert PLANT.params == PlatenParams()
    assert (P.tau, P.tau_p, P.h_m, P.L_A, P.p_m, P.p) == (0.0571, 0.0286, 0.002, 0.05, 4, 2)
    assert (P.Br, P.Hc, P.mu_rec) == (1.0505, 836000.0, 1.1)  # Table 1
    assert get_plant("platen", slot_effect=False).params.slot_effect is False


@pytest.mark.parametrize("plant", [PLANT, PHYSICAL, get_plant("platen", slot_effect=False)],
                         ids=["default", "physical-d-axis", "no-slots"])
def test_eq39_identity_psi_squared_is_four_thirds_phi_chi(plant):
    g = np.linspace(0.01, 0.12, 45)
    k = plant.coefficients(g)
    np.testing.assert_allclose(k.psi**2, 4 / 3 * k.phi * k.chi, rtol=1e-12)


def test_eq39_equals_newton_with_the_forces_of_eq36():
    rng = np.random.default_rng(36)
    X = np.column_stack([rng.uniform(0.02, 0.12, 50), rng.normal(size=(50, 5))])
    U = rng.uniform(-3, 3, (50, 4))
    F = PLANT.forces(X, U)
    dx = PLANT.f(X, U)
    np.testing.assert_allclose(dx[:, 1], P.G - (2 * F["Fy1"] + F["Fy2"]) / P.M, rtol=1e-10,
                               atol=1e-10)
    np.testing.assert_allclose(dx[:, 3], F["Fx"] / P.M, rtol=1e-12)
    np.testing.assert_allclose(dx[:, 5], 2 * F["Fz"] / P.M, rtol=1e-12)
    np.testing.assert_allclose(dx[:, [0, 2, 4]], X[:, [1, 3, 5]])


def test_analytic_jacobians_over_the_gap_range():
    rng = np.random.default_rng(1)
    for plant in (PLANT, PHYSICAL):
        for g in np.linspace(0.02, 0.115, 9):
            x = np.array([g, 0.1, 0.02, -0.3, 0.01, 0.2])
            u = rng.uniform(-2, 2, 4)
            A, B = plant.jacobians(x, u)
            An, Bn = numerical_jacobians(plant.f, x, u)
            np.testing.assert_allclose(A, An, rtol=1e-6, atol=1e-8 * np.abs(An).max())
            np.testing.assert_allclose(B, Bn, rtol=1e-6, atol=1e-9)


def test_set_points_of_55_and_60_mm_are_feasible():
    for gap in (0.055, 0.06):
        op = equilibrium(PLANT, gap=gap)
        assert op.residual < 1e-12
        assert op.u[:3] == pytest.approx([0.0, 0.0, -0.5])
    # the calibrated model's equilibrium inputs (seed, section 4: 1.1803 A at 60 mm and
    # -0.7178 A at 105 mm with the smaller root; the residuals are in the calibration tests)
    assert equilibrium(PLANT, gap=0.06).u[3] == pytest.approx(0.6370, abs=1e-4)
    assert equilibrium(PLANT, gap=0.055).u[3] == pytest.approx(0.6271, abs=1e-4)
    assert equilibrium(PLANT, gap=0.105, branch="-").u[3] == pytest.approx(-0.6416, abs=1e-4)


def test_equilibrium_targets_and_positions():
    x, u = PLANT.equilibrium(position=0.06, x=0.01, z=-0.02)
    assert x.tolist() == [0.06, 0.0, 0.01, 0.0, -0.02, 0.0]
    assert PLANT.equilibrium(g=0.06)[1] == pytest.approx(u)
    assert PLANT.equilibrium(gap=0.06, position=0.06)[1] == pytest.approx(u)
    with pytest.raises(TypeError, match="once"):
        PLANT.equilibrium(gap=0.06, position=0.07)
    with pytest.raises(TypeError, match="gap"):
        PLANT.equilibrium()
    with pytest.raises(ParameterError, match="branch"):
        PLANT.equilibrium(gap=0.06, branch="up")
    lo, hi = PLANT.holding_currents(0.06, branch="-"), PLANT.holding_currents(0.06)
    assert lo < hi  # "+" is the larger root


def test_well_posed_range_and_infeasible_gaps():
    lo, hi = PLANT.feasible_positions()
    assert lo == pytest.approx(SEED_WELL_POSED[0], abs=1e-6)  # fitted
    assert hi == PLANT.position_bounds[1]  # the seed's 105 mm end is not reproduced
    with pytest.raises(InfeasibleOperatingPoint, match="feasible gaps") as info:
        PLANT.equilibrium(gap=0.03)
    assert info.value.reason == "no real root"
    assert info.value.feasible_range == pytest.approx((lo, hi))
    with pytest.raises(InfeasibleOperatingPoint, match="outside the travel"):
        PLANT.equilibrium(gap=0.2)
    weak = PlatenPlant(replace(P, i_max=0.55))
    with pytest.raises(InfeasibleOperatingPoint, match="outside \\[-0.55, 0.55\\] A") as info:
        weak.equilibrium(gap=0.06)
    assert info.value.reason == "current limit"
    assert info.value.feasible_range[1] < 0.06


def test_feasibility_criterion_with_u3_fixed():
    # planning notes: with u3 fixed a gap is feasible iff 2 alpha (f u3 + b)^2 <= G, i.e. motors
    # 1 and 3 alone must not out-pull gravity: 2 (Upsilon Gamma / M)(phi c u3 + B)^2 <= G
    m = PLANT.motor
    for g in np.linspace(0.02, 0.12, 41):
        t = m.gap_terms(g)
        alone = 2 * m.Upsilon * t.Gamma / P.M * (m.phi * t.c * -0.5 + t.B) ** 2
        assert (PLANT.discriminant(g) >= 0) == (alone <= P.G)


def test_linearization_is_controllable_with_one_unstable_gap_mode():
    for gap in (0.055, 0.06, 0.105):
        op = equilibrium(PLANT, gap=gap, branch="-" if gap > 0.1 else "+")
        model = linearize(PLANT, op)
        assert model.output_names == ("g", "x", "z")
        report = analyze(model)
        assert report.controllable and report.observable
        poles = np.sort(model.poles().real)
        assert poles[-1] == pytest.approx(np.sqrt(model.A[1, 0]))  # +-sqrt(dg''/dg), 4 zeros
        # decoupled: x and z do not act on the gap, iq do not act on the gap at iq = 0
        assert np.all(model.A[1, 2:] == 0) and np.all(model.B[1, :2] == 0)
        assert np.all(model.B[3, [0, 2, 3]] == 0) and np.all(model.B[5, 1:] == 0)
        np.testing.assert_allclose(linearize(PLANT, op, method="numerical").A, model.A,
                                   rtol=1e-6, atol=1e-8)
    op = equilibrium(PLANT, gap=0.06, x=0.03, z=-0.01)
    np.testing.assert_allclose(linearize(PLANT, op).A, linearize(
        PLANT, equilibrium(PLANT, gap=0.06)).A)


# ---------------------------------------------------------------------------- calibration
#: documented in maglab.plants.platen.calibration (residuals in A)
DOCUMENTED = {"u4@60mm": -0.543, "u4@105mm": 0.076, "edge@35mm": 0.0, "edge@105mm": 0.643}


def test_calibration_residuals_of_the_default_preset():
    res = calibration_residuals(P)
    assert set(res) == set(DOCUMENTED)
    for name, value in DOCUMENTED.items():
        assert res[name] == pytest.approx(value, abs=1e-3), name
    # published: u = [0, 0, -0.5, 1.1803] at 60 mm and [0, 0, -0.5, -0.7178] at 105 mm
    (g1, u1, _), (g2, u2, _) = SEED_EQUILIBRIA
    assert PLANT.holding_currents(g1) == pytest.approx(u1[3] + DOCUMENTED["u4@60mm"], abs=1e-3)
    assert PLANT.holding_currents(g2, branch="-") == pytest.approx(
        u2[3] + DOCUMENTED["u4@105mm"], abs=1e-3)


def test_calibrate_reproduces_the_defaults():
    fit = calibrate()
    assert fit.success
    assert fit.values["W_kw"] == pytest.approx(P.W_kw, rel=1e-5)
    assert fit.values["M"] == pytest.approx(P.M, rel=1e-5)
    assert fit.cost == pytest.approx(0.3574, abs=1e-4)
    assert min(fit.singular_values) > 1.0  # W_kw and M are determined
    for name, value in DOCUMENTED.items():
        assert fit.residuals[name] == pytest.approx(value, abs=1e-3)


def test_slot_geometry_is_barely_identifiable():
    fit = calibrate(free=FREE_PARAMETERS)
    base = calibrate()
    assert fit.cost < base.cost and fit.cost > 0.95 * base.cost  # 5 % better at most
    assert sorted(fit.singular_values)[:2] == pytest.approx([1e-4, 0.04], abs=0.05)
    assert fit.values["t1"] == pytest.approx(P.tau / 3, rel=1e-4)  # on its bound


def test_physical_d_axis_fit_is_as_documented():
    fit = calibrate(replace(P, d_axis=1))
    assert fit.values["W_kw"] == pytest.approx(175.88, rel=1e-4)
    assert fit.values["M"] == pytest.approx(0.04729, rel=1e-3)
    assert fit.cost == pytest.approx(0.3458, abs=1e-4)
    # the control direction of i_d1 reverses between 47 and 60 mm (phi c u3 + B changes sign)
    m = PHYSICAL.motor
    sign = [np.sign(m.phi * m.gap_terms(g).c * -0.5 + m.gap_terms(g).B) for g in (0.047, 0.06)]
    assert sign[0] != sign[1]
    m = PLANT.motor
    assert all(m.phi * m.gap_terms(g).c * -0.5 + m.gap_terms(g).B < 0 for g in (0.047, 0.06))


def test_published_equilibria_are_inconsistent_under_eq39():
    # per motor the normal force is a perfect square: with beta = B / (phi c) and
    # K = G M / (Upsilon Gamma (phi c)^2), the 60 mm point needs K = (1.1803 + beta)^2 +
    # 2 (beta - 1/2)^2 >= 1.82 but the 105 mm point K = (0.7178 - beta')^2 + 2 (beta' - 1/2)^2
    # <= 1.09 for |beta'| <= 0.02 (the field there is 1/20 of that at 60 mm), and K hardly
    # changes with the gap
    beta = np.linspace(-3, 3, 6001)
    assert ((1.1803 + beta) ** 2 + 2 * (beta - 0.5) ** 2).min() > 1.81
    small = np.linspace(-0.02, 0.02, 41)
    assert ((0.7178 - small) ** 2 + 2 * (small - 0.5) ** 2).max() < 1.09
    for plant in (PLANT, PHYSICAL):
        m = plant.motor
        K = [P.G / (m.Upsilon * m.gap_terms(g).Gamma * (m.phi * m.gap_terms(g).c) ** 2)
             for g in (0.06, 0.105)]
        assert K[1] / K[0] == pytest.approx(1.0, abs=0.05)
        assert abs(m.gap_terms(0.105).B / m.gap_terms(0.06).B) < 0.05
    # and no winding product, with the mass that makes 60 mm exact, gets 105 mm right too
    for d_axis in (-1, 1):
        for W in np.geomspace(20, 2e4, 25):
            trial = PlatenPlant(replace(P, d_axis=d_axis, W_kw=float(W)))
            t, m = trial.motor.gap_terms(0.06), trial.motor
            a = m.phi * float(t.c)
            beta = float(t.B) / a
            M = ((1.1803 + beta) ** 2 + 2 * (beta - 0.5) ** 2) * m.Upsilon * float(t.Gamma) \
                * a**2 / P.G
            trial = PlatenPlant(replace(trial.params, M=M))
            roots60 = [float(trial.holding_currents(0.06, branch=b)) for b in "+-"]
            assert min(abs(r - 1.1803) for r in roots60) < 1e-9
            roots105 = [float(trial.holding_currents(0.105, branch=b)) for b in "+-"]
            assert min(abs(r + 0.7178) for r in roots105) > 0.2


def test_calibrate_rejects_unknown_parameters():
    with pytest.raises(ParameterError, match="free"):
        calibrate(free=("W_kw", "tau"))
    with pytest.raises(ParameterError, match="free"):
        calibrate(free=())
