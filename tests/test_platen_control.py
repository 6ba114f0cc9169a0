"""Seed 002, section 4: the LQR of eq. (40) and the closed-loop scenarios of Figs 10-13."""

import math
from dataclasses import replace

import numpy as np
import pytest

from maglab.errors import LevitationLost
from maglab.experiments.platen_scenarios import (
    SCENARIOS,
    SEED_Q,
    SEED_R,
    lqr_gain,
    plot_field_figures,
    plot_run,
    simulate_scenario,
)
from maglab.linear import equilibrium, linearize
from maglab.plants import get_plant
from maglab.plants.platen import SEED_K, PlatenPlant

PLANT = get_plant("platen")
#: the seed prints K with the rows in the order [i_d1, i_q1, i_d2, i_q2]; ours follow
#: u = [i_q1, i_q2, i_d1, i_d2] of eq. (39)
SEED_ROWS = {"iq1": 1, "iq2": 3, "id1": 0, "id2": 2}
OURS = {"iq1": 0, "iq2": 1, "id1": 2, "id2": 3}


def gain_at(gap, plant=PLANT, branch="+"):
    op = equilibrium(plant, gap=gap, branch=branch)
    return lqr_gain(linearize(plant, op), Q=SEED_Q, R=SEED_R)


def test_weights_of_section_4():
    np.testing.assert_array_equal(np.diag(SEED_Q), [100, 1, 1, 1, 1, 1])
    np.testing.assert_array_equal(SEED_R, np.eye(4))


def test_eq40_structure_decoupled_blocks_and_zero_cross_gains():
    K = gain_at(0.06)
    blocks = {"iq1": [4, 5], "iq2": [2, 3], "id1": [0, 1], "id2": [0, 1]}
    for name, cols in blocks.items():
        row = K[OURS[name]]
        others = np.delete(row, cols)
        assert np.all(np.abs(others) < 1e-9 * np.abs(row).max()), name
        seed_row = SEED_K[SEED_ROWS[name]]
        assert np.all(np.delete(seed_row, cols) == 0), name  # the same pattern in eq. (40)


def test_eq40_values_the_model_fixes():
    K = gain_at(0.06)
    # position gains of the double integrators x and z: sqrt(q / r) = 1 (eq. 40: 1.0000)
    assert K[OURS["iq2"], 2] == pytest.approx(1.0, abs=1e-9)
    assert K[OURS["iq1"], 4] == pytest.approx(1.0, abs=1e-9)
    assert SEED_K[SEED_ROWS["iq2"], 2] == SEED_K[SEED_ROWS["iq1"], 4] == 1.0
    # velocity gains sqrt(1 + 2 / b) with b = gamma (x) and 2 gamma (z): (k_x^2 - 1) is twice
    # (k_z^2 - 1) whatever gamma is; the seed's pair has that ratio to 1e-4
    kx, kz = K[OURS["iq2"], 3], K[OURS["iq1"], 5]
    assert (kx**2 - 1) / (kz**2 - 1) == pytest.approx(2.0, rel=1e-9)
    skx, skz = SEED_K[SEED_ROWS["iq2"], 3], SEED_K[SEED_ROWS["iq1"], 5]
    assert (skx**2 - 1) / (skz**2 - 1) == pytest.approx(2.0, rel=2e-4)
    # and gamma follows from them
    gamma = float(PLANT.coefficients(0.06).gamma)
    assert kx == pytest.approx(math.sqrt(1 + 2 / gamma), rel=1e-9)
    # the two gap rows are proportional (both are B_gap^T P): position / velocity ratio equal
    r3, r4 = K[OURS["id1"], :2], K[OURS["id2"], :2]
    assert r3[0] / r3[1] == pytest.approx(r4[0] / r4[1], rel=1e-9)
    s3, s4 = SEED_K[SEED_ROWS["id1"], :2], SEED_K[SEED_ROWS["id2"], :2]
    assert s3[0] / s3[1] == pytest.approx(s4[0] / s4[1], rel=1e-4)  # 12.037 both


def test_eq40_comparison_recorded():
    # calibrated model at 60 mm against eq. (40) (not fitted): the x and z blocks within 7 %,
    # the i_d1 gap row's position gain within 5 %, the i_d2 gap row not reproduced
    K = gain_at(0.06)
    assert K[OURS["iq2"], 3] == pytest.approx(1.5520, abs=1e-3)  # seed 1.6617
    assert K[OURS["iq1"], 5] == pytest.approx(1.3055, abs=1e-3)  # seed 1.3714
    assert K[OURS["iq2"], 3] == pytest.approx(SEED_K[3, 3], rel=0.07)
    assert K[OURS["iq1"], 5] == pytest.approx(SEED_K[1, 5], rel=0.05)
    assert K[OURS["id1"], :2] == pytest.approx([9.3635, 1.1815], abs=1e-3)  # seed 8.92, 0.74
    assert K[OURS["id1"], 0] == pytest.approx(SEED_K[0, 0], rel=0.06)
    assert K[OURS["id2"], :2] == pytest.approx([-5.2383, -0.6610], abs=1e-3)  # -27.92, -2.32
    assert abs(K[OURS["id2"], 0] / SEED_K[2, 0]) < 0.2
    # same signs as the seed in every gap gain
    assert np.all(np.sign(K[2:, :2]) == np.sign(SEED_K[[0, 2], :2]))


def test_published_k_does_not_linearize_eq39_at_the_published_equilibrium():
    # invert the 2-state LQR of the gap block: k1 = a/b + sqrt((a/b)^2 + 100), k2^2 = 1 + 2 k1/b
    s3, s4 = SEED_K[0, :2], SEED_K[2, :2]
    k1, k2 = math.hypot(s3[0], s4[0]), math.hypot(s3[1], s4[1])
    b = 2 * k1 / (k2**2 - 1)
    B3, B4 = b * s3[0] / k1, b * s4[0] / k1  # dg''/d(i_d1), dg''/d(i_d2)
    # eq. (39) at u = [0, 0, -0.5, 1.1803]: B3 = -(4 phi u3 + 2 psi), B4 = -(2 phi u4 + psi)
    u3, u4 = -0.5, 1.1803
    M = np.array([[-4 * u3, -2.0], [-2 * u4, -1.0]])
    phi, psi = np.linalg.solve(M, [B3, B4])
    chi = 9.81 - phi * (2 * u3**2 + u4**2) - psi * (2 * u3 + u4)
    assert phi > 0 and chi > 0
    assert psi**2 / (phi * chi) == pytest.approx(0.555, abs=0.01)  # eq. (39) forces 4/3


@pytest.mark.parametrize("name", list(SCENARIOS))
def test_published_scenarios_converge_on_the_nonlinear_model(name):
    run = simulate_scenario(name, n_samples=501)
    sc = run.scenario
    assert run.x_ref[0] == sc.set_point[0]
    assert abs(run.final_error[0]) < 1e-6
    assert np.all(np.abs(run.final_error[[2, 4]]) < 2e-3)
    lo, hi = PLANT.input_bounds
    assert np.all(run.u >= lo) and np.all(run.u <= hi)
    assert run.settling_time(0) < 1.0  # the gap settles within a second
    assert run.x[:, 0].min() > 0.04
    if sc.published_u is not None:  # the root whose sign the seed prints
        assert np.sign(run.u_ref[3]) == np.sign(sc.published_u[3])
        assert run.u_ref[:3] == pytest.approx(sc.published_u[:3])
    assert np.all(np.asarray(run.info["poles"]).real < 0)


def test_physical_d_axis_fit_loses_levitation_in_the_text_scenario():
    physical = PlatenPlant(replace(PLANT.params, d_axis=1, W_kw=175.8772, M=0.04728937))
    with pytest.raises(LevitationLost, match="fig10-11"):
        simulate_scenario("fig10-11", plant=physical, n_samples=101)
    run = simulate_scenario("fig10-11-caption", plant=physical, n_samples=101)
    assert abs(run.final_error[0]) < 1e-6


def test_plots_are_written(tmp_path):
    run = simulate_scenario("fig12-13", n_samples=201)
    files = plot_run(run, tmp_path)
    files += plot_field_figures(tmp_path)
    assert len(files) == 7
    for f in files:
        assert f.exists() and f.stat().st_size > 5000
