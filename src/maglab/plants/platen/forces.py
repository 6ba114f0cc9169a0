"""Thrust and normal force of one motor (seed 002, eqs 19-35), with their gap derivatives.

Per motor, in the ``d-q`` frame the seed uses in eq. (38) (``I_a sin(pi d / tau) -> i_q``,
``I_a cos(pi d / tau) -> i_d``)::

    F_x = rho s(g) i_q,   s(g) = [eta - zeta / (g + kappa)] / (K_c sinh(q (g + h_m)))   (20)
    F_y = Upsilon Gamma(g) [(phi c)^2 (i_d^2 + i_q^2) + B^2 + 2 phi c B i_d]               (27)

with ``q = pi / tau``, ``c(g) = coth(q (g + h_m)) / K_c(g)``, ``B = d_axis B_pmy1(K_c g)``
(eqs 4-8, signed by the d-axis convention ``PlatenParams.d_axis``),
``rho`` (21), ``Upsilon = p_m L_A / (2 mu0)`` (28, the extraction's ``rho_m`` is ``p_m``),
``phi = 6 sqrt(2) W k_w1 mu0 / (p tau)`` (29). ``F_y >= 0`` is the attraction towards the
stator; with ``i_q = 0`` it is the perfect square ``Upsilon Gamma (phi c i_d + B)^2``.

``W`` (turns per phase), lost from eqs (21) and (29) but present in eq. (9), is restored: the
winding enters only as the product ``W k_w1`` (``PlatenParams.W_kw``). The slots are centred on
the pole axis (eq. 13 with ``k = 0`` at ``x = 0``, the centre of the integral of eq. 19).

What we derived rather than copied (each checked against direct quadrature in the tests):

* eq. (23) reads ``eta = sin(pi tau_p / (2 tau))`` (``int cos(pi x/tau)`` over the pole arc).
* eq. (22): integrating eq. (19) with the permeance series (18) gives
  ``zeta = b0^2 eta / (4 t1) - (t1 / (2 pi tau)) sum_n (cos(n pi b0/t1) - 1) Lambda_n / n^2``;
  the seed prints ``+ Lambda_bar`` and no ``1/n^2`` (see :mod:`.stator`).
* eq. (31): ``vartheta = tau b0^2/(4 t1) - (xi - beta) t1 (cos(pi b0/t1) - 1) / pi^2``; the
  printed ``+`` contradicts the seed's own eq. (32), whose middle term has the sign that
  expanding ``int (lambda_0 + lambda_1 cos)^2 sin^2`` gives.
* eq. (32): the last term is ``2 varpi t1^2 (cos(pi b0/t1) - 1)^2 / pi^4`` (square lost).
* eq. (35): the brace carries ``1/8``, not ``1/4`` (a product-to-sum factor 1/2 dropped).
  When ``4 tau / t1`` is an integer both read the same.

The ``sin(k x) / k`` terms of eqs (25), (33)-(35) are written with ``np.sinc`` so that the
removable singularities (``t1 = tau``, ``t1 = 2 tau``) are exact.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from maglab.plants.platen.magnets import MU0, PMFieldTable, pm_field_table
from maglab.plants.platen.params import PlatenParams
from maglab.plants.platen.stator import carter_coefficient, carter_coefficient_derivative

__all__ = ["GapTerms", "MotorModel", "slot_constants"]


class GapTerms(NamedTuple):
    """Gap-dependent factors of one motor and their derivatives ``d/dg``, shapes of ``g``."""

    Kc: np.ndarray
    dKc: np.ndarray
    B: np.ndarray  # d_axis * B_pmy1(K_c g) [T], signed in the d-axis convention
    dB: np.ndarray
    c: np.ndarray  # coth(q (g + h_m)) / K_c
    dc: np.ndarray
    Gamma: np.ndarray  # eq. (30) [m]
    dGamma: np.ndarray
    s: np.ndarray  # thrust factor of eq. (20) [1]
    ds: np.ndarray


def _lambda_n(n, p: PlatenParams) -> np.ndarray:
    """Eq. (25), ``sin(w tau_p / 2) / w`` written as ``(tau_p / 2) sinc(w tau_p / (2 pi))``."""
    n = np.asarray(n, dtype=float)
    half = p.tau_p / 2
    w_plus = 2 * math.pi * n / p.t1 + math.pi / p.tau
    w_minus = math.pi / p.tau - 2 * math.pi * n / p.t1
    return half * (np.sinc(w_plus * half / math.pi) + np.sinc(w_minus * half / math.pi))


def slot_constants(p: PlatenParams) -> dict[str, float]:
    """The gap-independent constants of eqs (22)-(25) and (31)-(35) (derived forms, see above).

    Returns ``eta, zeta, xi, beta, varpi, vartheta, varsigma`` (SI). With
    ``p.slot_effect = False``, ``zeta = vartheta = varsigma = 0``.
    """
    tau, t1, b0 = p.tau, p.t1, p.b0
    eta = math.sin(math.pi * p.tau_p / (2 * tau))  # (23)
    n = np.arange(1, int(p.n_slot_harmonics) + 1)
    cn = np.cos(n * math.pi * b0 / t1) - 1
    lam_bar = t1 / (2 * math.pi * tau) * float(np.sum(cn * _lambda_n(n, p) / n**2))  # (24)
    zeta = b0**2 * eta / (4 * t1) - lam_bar  # (22)
    xi = tau * float(np.sinc(2 * tau / t1))  # (33): (t1 / 2 pi) sin(2 pi tau / t1)
    beta = tau / 2 * float(np.sinc(2 * (tau + t1) / t1) + np.sinc(2 * (tau - t1) / t1))  # (34)
    varpi = (tau / 4 + tau / 4 * float(np.sinc(4 * tau / t1))  # (35), brace with 1/8
             - tau / 8 * float(np.sinc(2 * (2 * tau + t1) / t1)
                               + np.sinc(2 * (2 * tau - t1) / t1)))
    c1 = math.cos(math.pi * b0 / t1) - 1
    vartheta = tau * b0**2 / (4 * t1) - (xi - beta) * t1 * c1 / math.pi**2  # (31)
    varsigma = (tau * b0**4 / (16 * t1**2) - b0**2 * (xi - beta) * c1 / (2 * math.pi**2)
                + 2 * varpi * t1**2 * c1**2 / math.pi**4)  # (32)
    if not p.slot_effect:
        zeta = vartheta = varsigma = 0.0
    return {"eta": eta, "zeta": zeta, "xi": xi, "beta": beta, "varpi": varpi,
            "vartheta": vartheta, "varsigma": varsigma}


@dataclass(frozen=True, eq=False)
class MotorModel:
    """One PMLSM of the platen: constants of eqs (21)-(35) and the gap functions.

    Attributes
    ----------
    params : PlatenParams
    field_table : PMFieldTable
        ``B_pmy1(g_e)`` of the magnet array (tabulated once, :func:`pm_field_table`).
    rho, Upsilon, phi : float
        Eqs (21) [N/A], (28) [A^2 m/N], (29) [T/A].
    constants : dict
        :func:`slot_constants`.
    """

    params: PlatenParams
    field_table: PMFieldTable = field(default=None, repr=False)
    rho: float = field(init=False)
    Upsilon: float = field(init=False)
    phi: float = field(init=False)
    constants: dict = field(init=False, repr=False)

    def __post_init__(self) -> None:
        p = self.params
        if self.field_table is None:
            object.__setattr__(self, "field_table", pm_field_table(p.magnets))
        q = math.pi / p.tau
        rho = (12 * math.sqrt(2) * p.W_kw * p.p_m * p.L_A * p.sigma_m * MU0
               * math.sinh(q * p.h_m) / (math.pi * p.p))  # (21), with W restored
        object.__setattr__(self, "rho", rho)
        object.__setattr__(self, "Upsilon", p.p_m * p.L_A / (2 * MU0))  # (28)
        object.__setattr__(self, "phi", 6 * math.sqrt(2) * p.W_kw * MU0 / (p.p * p.tau))  # (29)
        object.__setattr__(self, "constants", slot_constants(p))

    def gap_terms(self, g) -> GapTerms:
        """All gap functions of eqs (20), (27), (30) and their derivatives at ``g`` [m]."""
        p = self.params
        g = np.asarray(g, dtype=float)
        q = math.pi / p.tau
        Kc = carter_coefficient(g, p.t1, p.b0)
        dKc = carter_coefficient_derivative(g, p.t1, p.b0)
        Bv, dBe = self.field_table.value_and_derivative(Kc * g)
        Bv = p.d_axis * Bv
        dB = p.d_axis * dBe * (Kc + g * dKc)
        sh, ch = np.sinh(q * (g + p.h_m)), np.cosh(q * (g + p.h_m))
        ct, dct = ch / sh, -q / sh**2
        c = ct / Kc
        dc = dct / Kc - ct * dKc / Kc**2
        k = self.constants
        D = g + p.kappa
        Gamma = p.tau / 2 - k["vartheta"] / D + k["varsigma"] / (2 * D**2)  # (30)
        dGamma = k["vartheta"] / D**2 - k["varsigma"] / D**3
        bracket = k["eta"] - k["zeta"] / D
        den = Kc * sh
        s = bracket / den
        ds = (k["zeta"] / D**2) / den - bracket * (dKc * sh + Kc * q * ch) / den**2
        return GapTerms(Kc, dKc, Bv, dB, c, dc, Gamma, dGamma, s, ds)

    def thrust(self, g, i_q) -> np.ndarray:
        """Eq. (20): ``F_x = rho s(g) i_q`` [N] (broadcast)."""
        return self.rho * self.gap_terms(g).s * np.asarray(i_q, dtype=float)

    def normal_force(self, g, i_d, i_q) -> np.ndarray:
        """Eq. (27): the attraction towards the stator [N], ``>= 0`` (broadcast)."""
        t = self.gap_terms(g)
        i_d, i_q = np.asarray(i_d, dtype=float), np.asarray(i_q, dtype=float)
        a = self.phi * t.c
        return self.Upsilon * t.Gamma * (a**2 * (i_d**2 + i_q**2) + t.B**2 + 2 * a * t.B * i_d)
