"""Seed 002, eqs 1-8: the magnets' field by the method of images, its first harmonic, the table."""

import math

import numpy as np
import pytest
from scipy.integrate import quad

from maglab.errors import ParameterError
from maglab.plants.platen.magnets import (
    MU0,
    MagnetArray,
    image_indices,
    image_positions,
    pm_average_along_z,
    pm_field_table,
    pm_first_harmonic,
    pm_first_harmonic_2d,
    pm_flux_density_y,
)

MAG = MagnetArray()  # Table 1
TAU = MAG.tau


def test_table1_charge_density_is_br_over_mu0_close_to_hc():
    # Table 1: Br = 1.0505 T, Hc = 836000 A/m; sigma_m = Br / mu0 = 835 956 A/m
    assert MAG.sigma_m == pytest.approx(1.0505 / (4e-7 * math.pi))
    assert MAG.sigma_m == pytest.approx(836000, rel=1e-4)
    assert MAG.alpha == pytest.approx(0.0286 / 0.0571)


def test_eq4_image_positions_and_mirror_pairs():
    ge, hm = 0.03, MAG.h_m
    k = image_indices(5)
    assert k[0] == -5 and k[-1] == 4 and k.size == 10
    h = image_positions(ge, hm, k)
    # eq. (4): k = 0 -> g_e, k = 1 -> 2 h_m + g_e, k = 2 -> 2 h_m + 3 g_e, k = -1 -> -g_e
    assert image_positions(ge, hm, 0) == pytest.approx(ge)
    assert image_positions(ge, hm, 1) == pytest.approx(2 * hm + ge)
    assert image_positions(ge, hm, 2) == pytest.approx(2 * hm + 3 * ge)
    assert image_positions(ge, hm, -1) == pytest.approx(-ge)
    assert image_positions(ge, hm, -2) == pytest.approx(-2 * hm - ge)
    # images k >= 0 above the stator plane, k <= -1 below; k and -k-1 are mirror images
    assert np.all(h[k >= 0] > 0) and np.all(h[k < 0] < 0)
    for kk in range(5):
        assert image_positions(ge, hm, -kk - 1) == pytest.approx(-image_positions(ge, hm, kk))
        assert (-1) ** kk == -((-1) ** (-kk - 1))  # opposite charges
    # the images of a charge at g_e between planes 0 and L = g_e + h_m: 2nL +- g_e
    L = ge + hm
    assert image_positions(ge, hm, 4) == pytest.approx(2 * 2 * L + ge)
    assert image_positions(ge, hm, 3) == pytest.approx(2 * 2 * L - ge)


def test_stator_plane_shortcut_equals_the_full_image_sum():
    x = np.linspace(0.0, MAG.p_m * TAU, 13)
    z = np.linspace(-MAG.L_A, MAG.L_A, 7)[:, None]
    at_plane = pm_flux_density_y(x, 0.0, z, 0.04, MAG)
    just_above = pm_flux_density_y(x, 1e-12, z, 0.04, MAG)  # the full sum over k
    np.testing.assert_allclose(at_plane, just_above, rtol=1e-9, atol=1e-15)


def test_field_symmetry_in_z_and_antisymmetry_about_the_array_centre():
    ge = 0.02
    s = np.array([0.003, 0.011, 0.04])
    z = np.array([0.0, 0.01, 0.03])
    centre = MAG.p_m / 2 * TAU
    Bp = pm_flux_density_y(centre + s[:, None], 0.0, z[None, :], ge, MAG)
    Bm = pm_flux_density_y(centre - s[:, None], 0.0, z[None, :], ge, MAG)
    np.testing.assert_allclose(Bp, -Bm, rtol=1e-10, atol=1e-14)
    Bz = pm_flux_density_y(centre + s[:, None], 0.0, -z[None, :], ge, MAG)
    np.testing.assert_allclose(Bp, Bz, rtol=1e-12)


def test_field_sign_alternates_pole_by_pole_and_first_harmonic_is_positive():
    ge = 0.01
    centres = (np.arange(1, MAG.p_m + 1) - 0.5) * TAU
    B = pm_flux_density_y(centres, 0.0, 0.0, ge, MAG)
    # pole i carries (-1)^(k+i) sigma_m: the face of pole 3 (where eq. 7 integrates) is
    # negatively charged, so B_y > 0 below it (pointing from the stator towards the mover)
    assert np.all(np.sign(B) == [1, -1, 1, -1])
    assert pm_first_harmonic(ge, MAG) > 0


def test_field_near_the_magnets_matches_the_magnetic_circuit_and_br():
    # 1-D circuit between two iron planes: B = Br h_m / (h_m + g) at the centre of a wide pole
    for ge in (2e-4, 5e-4, 1e-3):
        B = pm_flux_density_y(2.5 * TAU, 0.0, 0.0, ge, MAG)
        assert B == pytest.approx(MAG.Br * MAG.h_m / (MAG.h_m + ge), rel=0.01)
    x = np.linspace(0, MAG.p_m * TAU, 201)
    assert np.max(np.abs(pm_flux_density_y(x, 0.0, 0.0, 2e-4, MAG))) < MAG.Br


def test_image_series_converges_with_symmetric_truncation():
    for g in (0.035, 0.06, 0.105):
        ref = pm_first_harmonic(g, MAG, n_images=400)
        assert pm_first_harmonic(g, MAG, n_images=50) == pytest.approx(ref, rel=3e-5)
        assert pm_first_harmonic(g, MAG, n_images=100) == pytest.approx(ref, rel=1e-6)
    ref = pm_first_harmonic(0.06, MAG, n_images=400)
    # very few images are badly wrong (planning notes: 15-150 %): one pair 300 %, three 17 %
    assert abs(pm_first_harmonic(0.06, MAG, n_images=1) / ref - 1) > 1.0
    assert abs(pm_first_harmonic(0.06, MAG, n_images=3) / ref - 1) > 0.1


def test_first_harmonic_against_direct_numerical_integration():
    # eqs (6)-(7) with adaptive quadrature instead of Gauss-Legendre
    g = 0.06
    n = MAG.p_m / 2

    def average(x0):
        val, _ = quad(lambda z0: float(pm_flux_density_y(x0, 0.0, z0, g, MAG)), 0.0,
                      MAG.L_A / 2, epsabs=1e-12, epsrel=1e-10)
        return 2 / MAG.L_A * val

    H1, _ = quad(lambda x0: average(x0) * math.sin(math.pi * x0 / TAU), n * TAU,
                 (n + 0.5) * TAU, epsabs=1e-12, epsrel=1e-10)
    assert pm_first_harmonic(g, MAG) == pytest.approx(4 / TAU * H1, rel=1e-8)
    assert pm_average_along_z(2.3 * TAU, g, MAG, n_quad=16) == pytest.approx(
        average(2.3 * TAU), rel=1e-9)


def test_first_harmonic_tends_to_the_2d_analytic_limit():
    # a long (L_A = 50 m), 40-pole array: (4/pi) Br sin(alpha pi/2) sinh(pi h_m/tau) /
    # sinh(pi (g + h_m)/tau)
    long = MagnetArray(p_m=40, L_A=50.0)
    for g in (0.01, 0.03):
        assert pm_first_harmonic(g, long, n_quad=16) == pytest.approx(
            pm_first_harmonic_2d(g, long), rel=2e-3)
    # the 4-pole, 50 mm deep array of Table 1 is far from it at the seed's gaps
    assert pm_first_harmonic(0.06, MAG) / pm_first_harmonic_2d(0.06, MAG) == pytest.approx(
        0.578, abs=0.005)


def test_table_matches_direct_values_and_derivative():
    table = pm_field_table(MAG)
    assert pm_field_table(MAG) is table  # computed once per session
    g = np.array([0.0105, 0.0337, 0.0555, 0.0607, 0.0851, 0.1049, 0.1183])
    direct = pm_first_harmonic(g, MAG, n_quad=16)
    np.testing.assert_allclose(table(g), direct, rtol=1e-6)
    h = 1e-5
    fd = (pm_first_harmonic(g + h, MAG, n_quad=16) - pm_first_harmonic(g - h, MAG, n_quad=16)) / (
        2 * h)
    np.testing.assert_allclose(table.derivative(g), fd, rtol=1e-5)
    v, d = table.value_and_derivative(g)
    np.testing.assert_allclose(v, table(g))
    np.testing.assert_allclose(d, table.derivative(g))
    # B = E w with the spline w of B / E, inside and outside the grid
    out = np.array([0.001, 0.0041, 0.1, 0.2, 0.25])
    E = np.sinh(math.pi * MAG.h_m / TAU) / np.sinh(math.pi * (out + MAG.h_m) / TAU)
    np.testing.assert_allclose(table(out), E * table._spline(out), rtol=1e-12)
    assert table(0.05).shape == ()


def test_field_spans_four_decades_and_changes_sign_past_the_range():
    table = pm_field_table(MAG)
    assert table(0.01) / table(0.105) > 500
    assert table(0.12) > 0 > table(0.13)  # the images of the short array (Remark 2)


def test_low_order_polynomial_is_a_poor_fit_for_remark_2():
    # Remark 2 fits a polynomial to B_pmy1(g); over 0.01-0.12 m a quartic is wrong by far
    table = pm_field_table(MAG)
    g = np.linspace(0.01, 0.12, 111)
    quartic = np.polynomial.Polynomial.fit(g, table(g), 4)
    rel = np.abs(quartic(g) / table(g) - 1)
    assert rel.max() > 1.0
    assert np.any(quartic(np.linspace(0.085, 0.12, 50)) < 0)  # it even changes sign


def test_bad_geometry_is_rejected():
    with pytest.raises(ParameterError, match="tau_p"):
        MagnetArray(tau_p=0.06)
    with pytest.raises(ParameterError, match="p_m"):
        MagnetArray(p_m=3)
    with pytest.raises(ParameterError, match="effective gap"):
        pm_flux_density_y(0.0, 0.0, 0.0, -0.01, MAG)
    with pytest.raises(ParameterError, match="n_images"):
        image_indices(0)


def test_mu0_of_table1():
    assert MU0 == pytest.approx(4 * math.pi * 1e-7)
