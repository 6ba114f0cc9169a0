"""Seed 002, eqs 3 and 9-35: Carter coefficient, stator field, slot permeance, thrust, normal
force. The closed forms are checked against direct quadrature of the integrals they come from."""

import math
from dataclasses import replace

import numpy as np
import pytest
from scipy.integrate import quad

from maglab.errors import ParameterError
from maglab.plants.platen import MotorModel, PlatenParams
from maglab.plants.platen.forces import slot_constants
from maglab.plants.platen.stator import (
    carter_coefficient,
    carter_coefficient_derivative,
    carter_gamma,
    effective_gap,
    h_function,
    permeance_coefficients,
    relative_permeance,
    slot_airgap,
    stator_flux_density,
)

P = PlatenParams()
MOTOR = MotorModel(P)
# a slot pitch that does not divide the pole pitch, so that no sine term of eqs 33-35 vanishes
ODD = replace(P, t1=P.tau / 2.7, b0=0.6 * P.tau / 2.7)
ODD_MOTOR = MotorModel(ODD)
PERM = {"h_m": P.h_m, "mu_rec": P.mu_rec}


def panels(fun, a, b, *, n_panels=400, order=16):
    """Composite Gauss-Legendre quadrature of a vectorised ``fun`` (for the oscillatory
    200-harmonic permeance series, where adaptive quad meets roundoff)."""
    t, w = np.polynomial.legendre.leggauss(order)
    edges = np.linspace(a, b, n_panels + 1)
    half = np.diff(edges)[:, None] / 2
    x = (edges[:-1, None] + half * (t + 1)).ravel()
    return float(np.sum(fun(x) * (half * w).ravel()))


# ---------------------------------------------------------------------------- eq. (3)
def test_eq3_carter_gamma_closed_value_and_limits():
    t1, b0 = 0.02, 0.01
    g = b0 / 2  # u = b0 / (2 g) = 1: gamma_1 = 1 - (2/pi) ln 2
    assert carter_gamma(g, b0) == pytest.approx(1 - 2 / math.pi * math.log(2))
    assert carter_coefficient(g, t1, b0) == pytest.approx(t1 / (t1 - g * (1 - 2 / math.pi
                                                                         * math.log(2))))
    gs = np.geomspace(1e-9, 10.0, 200)
    Kc = carter_coefficient(gs, t1, b0)
    assert np.all(np.diff(Kc) < 0) and np.all(Kc >= 1)  # falls with the gap
    assert Kc[0] == pytest.approx(t1 / (t1 - b0), rel=1e-3)  # g gamma_1 -> b0
    assert Kc[-1] - 1 == pytest.approx(b0**2 / (2 * math.pi * 10.0 * t1), rel=1e-3)  # ~u^2


def test_carter_and_effective_gap_derivatives():
    t1, b0 = P.t1, P.b0
    g, h = np.array([0.01, 0.035, 0.06, 0.105]), 1e-7
    fd = (carter_coefficient(g + h, t1, b0) - carter_coefficient(g - h, t1, b0)) / (2 * h)
    np.testing.assert_allclose(carter_coefficient_derivative(g, t1, b0), fd, rtol=1e-6)
    ge, dge = effective_gap(g, t1, b0)
    np.testing.assert_allclose(ge, carter_coefficient(g, t1, b0) * g)
    fd = (effective_gap(g + h, t1, b0)[0] - effective_gap(g - h, t1, b0)[0]) / (2 * h)
    np.testing.assert_allclose(dge, fd, rtol=1e-6)


# ---------------------------------------------------------------------------- eqs (9)-(11)
def test_eq11_stator_field_is_a_potential_field_with_the_sign_corrected():
    # B = -mu0 grad Psi, Psi = F sinh(q (L - y)) / sinh(q L) sin(q (x - d)): divergence- and
    # curl-free, B_x = 0 on the mover iron. The printed minus of B_s1y would violate div B = 0.
    g, Kc = 0.04, 1.01
    kw = {"d": 0.007, "W_kw": P.W_kw, "p": P.p, "tau": P.tau, "h_m": P.h_m, "Kc": Kc}
    x, y, h = 0.013, 0.017, 1e-6

    def B(xx, yy):
        return stator_flux_density(xx, yy, g, 1.3, **kw)

    dBx_dx = (B(x + h, y)[0] - B(x - h, y)[0]) / (2 * h)
    dBy_dy = (B(x, y + h)[1] - B(x, y - h)[1]) / (2 * h)
    dBx_dy = (B(x, y + h)[0] - B(x, y - h)[0]) / (2 * h)
    dBy_dx = (B(x + h, y)[1] - B(x - h, y)[1]) / (2 * h)
    scale = abs(dBx_dx) + abs(dBy_dy)
    assert abs(dBx_dx + dBy_dy) < 1e-7 * scale
    assert abs(dBy_dx - dBx_dy) < 1e-7 * scale
    assert B(x, P.h_m + g)[0] == pytest.approx(0.0, abs=1e-15)


def test_stator_field_at_the_stator_is_the_phi_of_eq29():
    # B_s1y(y = 0) amplitude = phi I coth(q (g + h_m)) / K_c, the term of eq. (27)
    g, current = 0.06, 0.8
    t = MOTOR.gap_terms(g)
    _, By = stator_flux_density(P.tau / 2, 0.0, g, current, W_kw=P.W_kw, p=P.p, tau=P.tau,
                                h_m=P.h_m, Kc=t.Kc)
    assert By == pytest.approx(MOTOR.phi * t.c * current, rel=1e-12)


# ---------------------------------------------------------------------------- eqs (12)-(18)
def test_eq13_flux_path_and_eq15_chord():
    t1, b0, g = P.t1, P.b0, 0.01
    assert slot_airgap(0.0, g, t1=t1, b0=b0) == pytest.approx(g + b0 / 2)
    assert slot_airgap(b0 / 2, g, t1=t1, b0=b0) == pytest.approx(g)
    assert slot_airgap(t1 / 2, g, t1=t1, b0=b0) == pytest.approx(g)
    assert slot_airgap(3 * t1 + 0.001, g, t1=t1, b0=b0) == pytest.approx(g + b0 / 2 - 0.001)
    E = g + P.h_m / P.mu_rec
    # eq. (15) is exact at the slot centre and edges (a chord of 1 / (g(x) + h_m/mu_rec))
    for x in (0.0, b0 / 2, t1 / 2):
        assert h_function(x, g, t1=t1, b0=b0, **PERM) == pytest.approx(
            1 / (slot_airgap(x, g, t1=t1, b0=b0) + P.h_m / P.mu_rec))
    assert relative_permeance(t1 / 2, g, t1=t1, b0=b0, **PERM) == pytest.approx(1.0)
    assert relative_permeance(0.0, g, t1=t1, b0=b0, **PERM) == pytest.approx(E / (E + b0 / 2))


def test_eq17_fourier_coefficients_need_one_over_n_squared():
    t1, b0, g = ODD.t1, ODD.b0, 0.02  # b0 / t1 = 0.6: no coefficient n <= 4 vanishes
    E = g + P.h_m / P.mu_rec
    lam0, lam = permeance_coefficients(g, t1=t1, b0=b0, n_harmonics=4, **PERM)

    def hx(x):
        return float(h_function(x, g, t1=t1, b0=b0, **PERM))

    pts = [-b0 / 2, 0.0, b0 / 2]
    a0 = quad(hx, -t1 / 2, t1 / 2, points=pts, epsabs=1e-13)[0] / t1
    assert lam0 / E == pytest.approx(a0, rel=1e-10)
    D = E + b0 / 2
    for n in range(1, 5):
        an = 2 / t1 * quad(lambda x, n=n: hx(x) * math.cos(2 * math.pi * n * x / t1),
                           -t1 / 2, t1 / 2, points=pts, epsabs=1e-13)[0]
        assert lam[n - 1] / E == pytest.approx(an, rel=1e-8)
        printed = t1 * (math.cos(n * math.pi * b0 / t1) - 1) / (math.pi**2 * E * D)
        if n > 1:  # the printed series (no 1/n^2) is wrong beyond the first harmonic
            assert abs(printed / an - 1) > 1.0
        else:
            assert printed == pytest.approx(an, rel=1e-8)


def test_eq18_series_converges_to_eq16():
    t1, b0, g = P.t1, P.b0, 0.01
    x = np.linspace(-t1, t1, 37)
    exact = relative_permeance(x, g, t1=t1, b0=b0, **PERM)
    series = relative_permeance(x, g, t1=t1, b0=b0, n_harmonics=400, **PERM)
    np.testing.assert_allclose(series, exact, atol=5e-4)  # 1/N at the cusp of the slot centre
    smooth = np.abs(x) % t1 > 0.1 * t1
    np.testing.assert_allclose(series[smooth], exact[smooth], atol=2e-5)


# ---------------------------------------------------------------------------- eqs (19)-(25)
def test_eq23_eta_and_the_slot_free_limits():
    assert slot_constants(P)["eta"] == pytest.approx(math.sin(math.pi * 0.0286 / (2 * 0.0571)))
    flat = MotorModel(replace(P, slot_effect=False))
    t = flat.gap_terms(np.array([0.03, 0.08]))
    np.testing.assert_allclose(t.Gamma, P.tau / 2)  # "Gamma = tau / 2" without slots
    np.testing.assert_allclose(t.dGamma, 0.0)
    np.testing.assert_allclose(t.s * t.Kc * np.sinh(math.pi / P.tau * (np.array([0.03, 0.08])
                                                                       + P.h_m)),
                               slot_constants(P)["eta"])


@pytest.mark.parametrize("params", [P, ODD], ids=["table1", "odd-slot-pitch"])
def test_eq22_zeta_against_quadrature_of_eq19(params):
    # int_{-tau_p/2}^{tau_p/2} lambda(x) cos(pi x / tau) dx = (2 tau / pi) (eta - zeta / D)
    g = 0.05
    kw = {"t1": params.t1, "b0": params.b0, **PERM}
    k = slot_constants(params)
    D = g + params.kappa
    closed = 2 * params.tau / math.pi * (k["eta"] - k["zeta"] / D)
    series = panels(lambda x: relative_permeance(x, g, n_harmonics=params.n_slot_harmonics, **kw)
                    * np.cos(math.pi * x / params.tau), -params.tau_p / 2, params.tau_p / 2)
    assert closed == pytest.approx(series, rel=1e-9)
    exact = quad(lambda x: float(relative_permeance(x, g, **kw)) * math.cos(math.pi * x
                                                                             / params.tau),
                 -params.tau_p / 2, params.tau_p / 2, limit=400, epsabs=1e-11, epsrel=1e-10)[0]
    assert closed == pytest.approx(exact, rel=1e-5)


@pytest.mark.parametrize("params", [P, ODD], ids=["table1", "odd-slot-pitch"])
def test_eq30_gamma_against_quadrature_of_eq27(params):
    # Gamma(g) = int_0^tau (lambda_0 + lambda_1 cos(2 pi x / t1))^2 sin^2(pi x / tau) dx
    motor = MotorModel(params)
    for g in (0.02, 0.06, 0.1):
        lam0, lam = permeance_coefficients(g, t1=params.t1, b0=params.b0, n_harmonics=1,
                                           **PERM)
        val = quad(lambda x, a=float(lam0), b=float(lam[0]): (
            (a + b * math.cos(2 * math.pi * x / params.t1)) * math.sin(math.pi * x
                                                                       / params.tau)) ** 2,
            0, params.tau, limit=200, epsabs=1e-14)[0]
        assert float(motor.gap_terms(g).Gamma) == pytest.approx(val, rel=1e-10)


def test_eqs31_35_as_printed_disagree_with_the_integral():
    # printed: vartheta with + (xi - beta) ..., varsigma's last term with c (not c^2) and
    # varpi's brace with 1/4: these do not give the integral of eq. (27) for a general t1
    p, g = ODD, 0.04
    k = slot_constants(p)
    tau, t1, b0 = p.tau, p.t1, p.b0
    c1 = math.cos(math.pi * b0 / t1) - 1
    xi, beta = k["xi"], k["beta"]
    brace = (math.sin(2 * math.pi * (2 * tau + t1) / t1) * tau * t1 / (2 * math.pi * (2 * tau + t1))
             + math.sin(2 * math.pi * (2 * tau - t1) / t1) * tau * t1
             / (2 * math.pi * (2 * tau - t1)))
    varpi_printed = tau / 4 + t1 / (16 * math.pi) * math.sin(4 * math.pi * tau / t1) - brace / 4
    assert k["varpi"] == pytest.approx(varpi_printed + brace / 8)  # ours: the brace with 1/8
    vartheta_printed = tau * b0**2 / (4 * t1) + (xi - beta) / math.pi**2 * c1 * t1
    varsigma_printed = (tau * b0**4 / (16 * t1**2) - b0**2 * (xi - beta) / (2 * math.pi**2) * c1
                        + 2 * varpi_printed * t1**2 / math.pi**4 * c1)
    D = g + p.kappa
    gamma_printed = tau / 2 - vartheta_printed / D + varsigma_printed / (2 * D**2)
    gamma_ours = float(MotorModel(p).gap_terms(g).Gamma)
    assert abs(gamma_printed - gamma_ours) > 1e-4 * tau
    # the closed forms of xi and beta (eqs 33-34) are the printed ones
    assert xi == pytest.approx(t1 / (2 * math.pi) * math.sin(2 * math.pi * tau / t1))
    assert beta == pytest.approx(
        math.sin(2 * math.pi * (tau + t1) / t1) * tau * t1 / (4 * math.pi * (tau + t1))
        + math.sin(2 * math.pi * (tau - t1) / t1) * tau * t1 / (4 * math.pi * (tau - t1)))


def test_removable_singularity_t1_equal_tau_is_finite():
    k = slot_constants(replace(P, t1=P.tau, b0=0.5 * P.tau))
    assert all(math.isfinite(v) for v in k.values())


def test_gap_term_derivatives_match_finite_differences():
    for motor in (MOTOR, ODD_MOTOR):
        g, h = np.array([0.02, 0.047, 0.06, 0.09]), 1e-7
        t, tp, tm = motor.gap_terms(g), motor.gap_terms(g + h), motor.gap_terms(g - h)
        for name in ("Kc", "B", "c", "Gamma", "s"):
            fd = (getattr(tp, name) - getattr(tm, name)) / (2 * h)
            np.testing.assert_allclose(getattr(t, "d" + name), fd, rtol=2e-6, err_msg=name)


# ---------------------------------------------------------------------------- forces
def test_eq20_thrust_equals_the_integral_of_eq19():
    # F_x = p_m L_A sigma_m |int lambda B_s1x(x, y = g) dx| over the pole arc (d = 0), which
    # ties eqs (19), (20), (21) together (with W restored in rho)
    g, current = 0.05, 0.9
    t = MOTOR.gap_terms(g)
    kw = {"W_kw": P.W_kw, "p": P.p, "tau": P.tau, "h_m": P.h_m, "Kc": float(t.Kc)}

    def integrand(x):
        lam = relative_permeance(x, g, t1=P.t1, b0=P.b0, n_harmonics=P.n_slot_harmonics, **PERM)
        return lam * stator_flux_density(x, g, g, current, **kw)[0]

    integral = panels(integrand, -P.tau_p / 2, P.tau_p / 2)
    direct = P.p_m * P.L_A * P.sigma_m * abs(integral)
    assert float(MOTOR.thrust(g, current)) == pytest.approx(direct, rel=1e-9)
    assert float(MOTOR.thrust(g, -current)) == pytest.approx(-direct, rel=1e-9)


def test_eq26_27_normal_force_is_attractive_and_composes_in_dq():
    rng = np.random.default_rng(6)
    g = rng.uniform(0.02, 0.12, 200)
    i_d, i_q = rng.uniform(-5, 5, (2, 200))
    for motor in (MOTOR, MotorModel(replace(P, d_axis=1))):
        F = motor.normal_force(g, i_d, i_q)
        assert np.all(F >= 0)
        # eq. (26): B_g^2 = B_s^2 + B_pm^2 + 2 B_s B_pm cos(theta), i_d = I cos, i_q = I sin
        t = motor.gap_terms(g)
        amp, theta = np.hypot(i_d, i_q), np.arctan2(i_q, i_d)
        Bs = motor.phi * t.c * amp
        eq26 = Bs**2 + t.B**2 + 2 * Bs * t.B * np.cos(theta)
        np.testing.assert_allclose(F, motor.Upsilon * t.Gamma * eq26, rtol=1e-12)
    # with i_q = 0 it is the perfect square Upsilon Gamma (phi c i_d + B)^2, zero at -B / (phi c)
    t = MOTOR.gap_terms(0.06)
    assert float(MOTOR.normal_force(0.06, -t.B / (MOTOR.phi * t.c), 0.0)) == pytest.approx(
        0.0, abs=1e-15)


def test_d_axis_convention_is_a_sign_of_i_d():
    flipped = MotorModel(replace(P, d_axis=1))
    g, i_d, i_q = np.array([0.04, 0.07]), np.array([0.3, -1.2]), np.array([0.5, 0.1])
    np.testing.assert_allclose(MOTOR.normal_force(g, i_d, i_q),
                               flipped.normal_force(g, -i_d, i_q), rtol=1e-14)
    np.testing.assert_allclose(MOTOR.thrust(g, i_q), flipped.thrust(g, i_q))
    assert float(MOTOR.gap_terms(0.06).B) < 0 < float(flipped.gap_terms(0.06).B)


def test_bad_slot_parameters_are_rejected():
    with pytest.raises(ParameterError, match=r"PlatenParams\.b0 must be < t1"):
        replace(P, b0=P.t1)
    with pytest.raises(ParameterError, match=r"PlatenParams\.d_axis"):
        replace(P, d_axis=0)
    with pytest.raises(ParameterError, match=r"PlatenParams\.tau_p"):
        replace(P, tau_p=0.07)
    with pytest.raises(ParameterError, match=r"PlatenParams\.W_kw must be > 0"):
        replace(P, W_kw=-1.0)
