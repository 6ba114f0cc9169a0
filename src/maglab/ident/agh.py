"""Procedure 7: the identification procedures of the AGH thesis (seed 000 chapter 4).

The thesis's inductance law, eq. (4.10), is garbled in the extraction; read with eqs (4.11),
(4.12), (4.14), (4.15) and Table 4.1 it is

    L(x) = L0 + 2 m g / (a (a x + b)),     L'(x) = -2 m g / (a x + b)^2,

parametrized so that the steady-state current of eq. (3.16), ``x30 = sqrt(2 m g / |L'(x)|)``,
is the straight line ``x30 = a x + b`` (eq. 4.15; Table 4.1: 0.0273 A/mm and 0.0908 A, so
15 mm needs 0.500 A, the thesis's operating point). Table 4.1's ``L = 39.56 mH / (0.0273 x +
0.0908) + 460.2 mH`` is this law with ``2 m g / a = 39.5 mH`` (with m = 55 g the printed 39.56
is 0.08 % off; ``maglab.plants.AghParams`` keeps ``Lc`` as printed). Three parameters are
identifiable, ``L0``, ``a``, ``b``; :func:`thesis_parameters` converts a preset's
``(L0, Lc, a, b)`` to them.

* :func:`fit_ac_inductance`: the open-circuit AC measurement, eq. (4.13): the coil is fed an AC
  voltage (omega = 314 rad/s) and ``L = sqrt((U/I)^2 - R^2) / omega`` at each position; then
  ``L(x)`` above by least squares (the thesis linearizes via (4.11)-(4.12); that is the start).
* :func:`fit_steady_current_line`: eq. (4.15), the steady-state current against position in
  closed loop, a straight line ``I = a x + b`` by least squares.
* :func:`fit_current_gain`: eq. (4.4), the steady current against control voltage,
  ``I = k (u + uc)`` (section 4.3).
* The time constant ``T`` of the current loop: :func:`maglab.ident.current_loop.fit_first_order`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from maglab.errors import DataFormatError, ParameterError
from maglab.ident.fit import FitResult, fit_curve, fit_linear
from maglab.plants.agh import AghParams

__all__ = [
    "ac_inductance",
    "agh_inductance",
    "thesis_parameters",
    "AcInductanceFit",
    "SteadyLineFit",
    "CurrentGainFit",
    "fit_ac_inductance",
    "fit_steady_current_line",
    "fit_current_gain",
]


def ac_inductance(U_rms, I_rms, *, R: float, omega: float = 314.0) -> np.ndarray:
    """Eq. (4.13): ``L = sqrt((U / I)^2 - R^2) / omega`` [H] from RMS voltage and current."""
    U = np.asarray(U_rms, dtype=float)
    I = np.asarray(I_rms, dtype=float)
    Z2 = (U / I) ** 2 - R**2
    if np.any(Z2 <= 0):
        raise ParameterError(
            f"|Z| = U/I must exceed the resistance R = {R} ohm at every point; got min |Z| = "
            f"{float(np.min(U / I)):.4g} ohm"
        )
    return np.sqrt(Z2) / omega


def agh_inductance(p, x, *, m: float, g: float = 9.81) -> np.ndarray:
    """Eq. (4.10) as read here: ``L0 + 2 m g / (a (a x + b))`` [H]."""
    x = np.asarray(x, dtype=float)
    return p["L0"] + 2.0 * m * g / (p["a"] * (p["a"] * x + p["b"]))


def thesis_parameters(params: AghParams) -> dict[str, float]:
    """The ``(L0, a, b)`` of eq. (4.10) that give exactly the preset's ``L(x)``.

    ``Lc / (a x + b) = 2 m g / (a' (a' x + b'))`` with ``a' = sqrt(2 m g a / Lc)``,
    ``b' = b a' / a``.
    """
    two_mg = 2.0 * params.m * params.g
    a2 = math.sqrt(two_mg * params.a / params.Lc)
    return {"L0": params.L0, "a": a2, "b": params.b * a2 / params.a}


def _to_params(base: AghParams, a: float, b: float, L0: float | None) -> AghParams:
    Lc = 2.0 * base.m * base.g / a
    out = replace(base, a=a, b=b, Lc=Lc)
    return replace(out, L0=L0) if L0 is not None else out


@dataclass(frozen=True)
class AcInductanceFit:
    """Eq. (4.10) fitted to AC inductance measurements (eq. 4.13).

    Attributes
    ----------
    fit : FitResult
        Parameters ``L0`` [H], ``a`` [A/m], ``b`` [A].
    x, L : np.ndarray
        Positions [m] and measured inductances [H].
    m, g : float
        Mass and gravity of the parametrization.
    """

    fit: FitResult
    x: np.ndarray
    L: np.ndarray
    m: float
    g: float

    @property
    def Lc(self) -> float:
        """``2 m g / a`` [H], the numerator of Table 4.1's form."""
        return 2.0 * self.m * self.g / self.fit["a"]

    def inductance(self, x) -> np.ndarray:
        return agh_inductance(self.fit.params, x, m=self.m, g=self.g)

    def dinductance(self, x) -> np.ndarray:
        """``L'(x) = -2 m g / (a x + b)^2`` [H/m] (eq. 4.14)."""
        return -2.0 * self.m * self.g / (self.fit["a"] * np.asarray(x) + self.fit["b"]) ** 2

    def to_params(self, base: AghParams | None = None) -> AghParams:
        return _to_params(base or AghParams(), self.fit["a"], self.fit["b"], self.fit["L0"])

    def as_dict(self) -> dict:
        return {"Lc": self.Lc, "m": self.m, **self.fit.as_dict()}


def fit_ac_inductance(
    x, U_rms, I_rms, *, R: float, omega: float = 314.0, m: float = 0.055, g: float = 9.81,
    level: float = 0.95,
) -> AcInductanceFit:
    """Inductance per position from AC measurements (eq. 4.13), then ``L(x)`` (eq. 4.10)."""
    x = np.asarray(x, dtype=float).ravel()
    L = ac_inductance(U_rms, I_rms, R=R, omega=omega).ravel()
    if x.shape != L.shape or x.size < 4:
        raise DataFormatError(f"need at least 4 (x, U, I) points of equal length, got {x.size}")
    two_mg = 2.0 * m * g
    # start, eqs (4.11)-(4.12): with L0 known, 2 m g / (L - L0) = a^2 x + a b is a line.
    best = None
    span = float(np.ptp(L))
    for frac in (0.02, 0.1, 0.3, 0.6, 1.0):
        L0 = float(L.min()) - frac * span
        line = fit_linear(np.column_stack([x, np.ones_like(x)]), two_mg / (L - L0),
                          ["a2", "ab"])
        if line["a2"] <= 0:
            continue
        a = math.sqrt(line["a2"])
        p0 = {"L0": L0, "a": a, "b": line["ab"] / a}
        fit = fit_curve(lambda p, xx: agh_inductance(p, xx, m=m, g=g), x, L, p0,
                        bounds={"a": (0, np.inf)}, level=level)
        cost = float(np.sum(fit.residuals**2))
        if best is None or cost < best[0]:
            best = (cost, fit)
    if best is None:
        raise DataFormatError("the AC inductances do not decrease with the distance as "
                              "eq. (4.10) requires")
    return AcInductanceFit(fit=best[1], x=x, L=L, m=m, g=g)


@dataclass(frozen=True)
class SteadyLineFit:
    """Eq. (4.15): steady current ``I = a x + b`` against position.

    Attributes
    ----------
    fit : FitResult
        Parameters ``a`` [A/m] and ``b`` [A].
    """

    fit: FitResult
    x: np.ndarray
    I: np.ndarray
    m: float
    g: float

    @property
    def Lc(self) -> float:
        return 2.0 * self.m * self.g / self.fit["a"]

    def dinductance(self, x) -> np.ndarray:
        """``L'(x) = -2 m g / (a x + b)^2`` [H/m] (eqs 3.16, 4.14)."""
        return -2.0 * self.m * self.g / (self.fit["a"] * np.asarray(x) + self.fit["b"]) ** 2

    def to_params(self, base: AghParams | None = None) -> AghParams:
        """``a``, ``b`` and ``Lc = 2 m g / a`` into a parameter set (``L0`` is not seen by a
        steady-state experiment and is kept from ``base``)."""
        return _to_params(base or AghParams(), self.fit["a"], self.fit["b"], None)

    def as_dict(self) -> dict:
        return {"Lc": self.Lc, "m": self.m, **self.fit.as_dict()}


def fit_steady_current_line(x, I, *, m: float = 0.055, g: float = 9.81,
                            level: float = 0.95) -> SteadyLineFit:
    """Least-squares line through steady-state ``(position, current)`` points (eq. 4.15)."""
    x = np.asarray(x, dtype=float).ravel()
    I = np.asarray(I, dtype=float).ravel()
    if x.shape != I.shape or x.size < 3:
        raise DataFormatError(f"need at least 3 (x, I) points of equal length, got {x.size}")
    fit = fit_linear(np.column_stack([x, np.ones_like(x)]), I, ["a", "b"], level=level)
    return SteadyLineFit(fit=fit, x=x, I=I, m=m, g=g)


@dataclass(frozen=True)
class CurrentGainFit:
    """Eq. (4.4): steady current ``I = k (u + uc)`` against control voltage.

    Attributes
    ----------
    fit : FitResult
        Parameters ``k`` [A/V] and ``uc`` [V].
    """

    fit: FitResult
    u: np.ndarray
    I: np.ndarray

    def as_dict(self) -> dict:
        return self.fit.as_dict()


def fit_current_gain(u, I, *, level: float = 0.95) -> CurrentGainFit:
    """Fit ``I = k (u + uc)`` to steady ``(u, I)`` points (linear start, then ``k``, ``uc``
    directly so that both get their own confidence intervals)."""
    u = np.asarray(u, dtype=float).ravel()
    I = np.asarray(I, dtype=float).ravel()
    if u.shape != I.shape or u.size < 3:
        raise DataFormatError(f"need at least 3 (u, I) points of equal length, got {u.size}")
    line = fit_linear(np.column_stack([u, np.ones_like(u)]), I, ["k", "kuc"])
    p0 = {"k": line["k"], "uc": line["kuc"] / line["k"] if line["k"] else 0.0}
    fit = fit_curve(lambda p, uu: p["k"] * (uu + p["uc"]), u, I, p0, level=level)
    return CurrentGainFit(fit=fit, u=u, I=I)
