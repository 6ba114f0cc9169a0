"""Procedure 4b: the first-order current loop of seed 000 section 4.3 (eqs 3.9, 4.4-4.8).

The coil current obeys ``T x3' = -x3 + K (u + u0)`` (eq. 3.9 with ``K = k``, ``u0 = uc``; for the
Inteco coil driven by a voltage ``V``: ``K = 1/R``, ``T = L/R``, ``u0 = 0``). Sampled with a zero-
order hold of period ``Ts`` it is the difference equation of eqs (4.5)-(4.7),

    x3(i+1) = ad x3(i) + bd (u(i) + u0),    ad = exp(-Ts / T),    bd = K (1 - ad),

whose parameters the thesis finds by least squares (index 4.8, "Gaussian normal equations").
The extraction garbled (4.5)-(4.8); the form above is the exact ZOH discretization of (3.9),
consistent with "T is determined from equality (4.6) or (4.7)".

Two estimates are returned: the equation-error (ARX) least squares on the measured samples,
which is what the normal equations solve and is linear, and the output-error fit that the index
(4.8) describes, "x3(i) is the solution of equation (4.5)": the recursion is simulated from the
input and compared with the measured current. The output-error fit starts from the ARX values
and gives the reported ``T``, ``K``, ``u0`` with their confidence intervals; it is unbiased under
measurement noise, where the ARX estimate of ``ad`` is biased towards zero.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import signal

from maglab.errors import DataFormatError, ParameterError
from maglab.ident.fit import FitResult, fit_linear, fit_model

__all__ = ["FirstOrderFit", "fit_first_order", "simulate_first_order"]


def simulate_first_order(u, *, T: float, K: float, u0: float, x0: float, Ts: float) -> np.ndarray:
    """Response of eq. (4.5) to the input samples ``u`` from ``x3(0) = x0``, shape of ``u``."""
    u = np.asarray(u, dtype=float)
    ad = math.exp(-Ts / T)
    bd = K * (1.0 - ad)
    # x(i) = ad x(i-1) + bd (u(i-1) + u0): a one-sample-delayed first-order filter
    drive = np.concatenate([[0.0], u[:-1] + u0])
    x, _ = signal.lfilter([bd], [1.0, -ad], drive, zi=[x0])  # x(0) = zi = x0
    return x


@dataclass(frozen=True)
class FirstOrderFit:
    """First-order current-loop fit.

    Attributes
    ----------
    fit : FitResult
        Output-error fit, parameters ``T`` [s], ``K`` [A per input unit], ``u0`` [input unit]
        and the nuisance initial current ``x0`` [A].
    arx : FitResult
        Equation-error least squares, parameters ``ad``, ``bd``, ``cd``
        (``x3(i+1) = ad x3(i) + bd u(i) + cd``).
    Ts : float
        Sampling period [s].
    """

    fit: FitResult
    arx: FitResult
    Ts: float
    time: np.ndarray
    u: np.ndarray
    current: np.ndarray
    source: str = "<memory>"

    @property
    def T(self) -> float:
        return self.fit["T"]

    @property
    def K(self) -> float:
        return self.fit["K"]

    @property
    def u0(self) -> float:
        return self.fit["u0"]

    @property
    def arx_T(self) -> float:
        """Time constant from the ARX ``ad`` (eq. 4.6): ``-Ts / ln(ad)``."""
        ad = self.arx["ad"]
        return -self.Ts / math.log(ad) if 0 < ad < 1 else math.nan

    def predict(self) -> np.ndarray:
        return simulate_first_order(self.u, T=self.T, K=self.K, u0=self.u0, x0=self.fit["x0"],
                                    Ts=self.Ts)

    def as_dict(self) -> dict:
        return {"source": self.source, "Ts": self.Ts, "T": self.T, "K": self.K, "u0": self.u0,
                "arx_T": self.arx_T, "fit": self.fit.as_dict(), "arx": self.arx.as_dict()}


def fit_first_order(
    time,
    u,
    current,
    *,
    fix_u0: float | None = None,
    level: float = 0.95,
    source: str = "<memory>",
) -> FirstOrderFit:
    """Fit the first-order current loop (eqs 4.5-4.8) to sampled input and current.

    Parameters
    ----------
    time, u, current : array_like
        Sample times [s] (uniform), the input applied over each sample (control voltage, or
        the coil voltage) and the measured current [A], shape ``(N,)`` each.
    fix_u0 : float, optional
        Hold the input offset at this value (e.g. 0 for a voltage-driven coil).
    """
    t = np.asarray(time, dtype=float).ravel()
    u = np.asarray(u, dtype=float).ravel()
    i = np.asarray(current, dtype=float).ravel()
    if not (t.shape == u.shape == i.shape) or t.size < 10:
        raise DataFormatError(f"{source}: time, input and current must have the same length "
                              f">= 10, got {t.size}, {u.size}, {i.size}")
    dt = np.diff(t)
    Ts = float(np.median(dt))
    if not np.allclose(dt, Ts, rtol=1e-3, atol=1e-9):
        raise DataFormatError(f"{source}: field 'time': expected uniform sampling")
    if np.ptp(u) == 0:
        raise ParameterError(f"{source}: the input is constant; the loop is not identifiable")
    # eq. (4.8) by the normal equations: x(i+1) = ad x(i) + bd u(i) + cd
    X = np.column_stack([i[:-1], u[:-1], np.ones(i.size - 1)])
    arx = fit_linear(X, i[1:], ["ad", "bd", "cd"], level=level)
    ad, bd, cd = arx["ad"], arx["bd"], arx["cd"]
    if not 0.0 < ad < 1.0:
        ad = 0.5
    T0 = -Ts / math.log(ad)
    K0 = bd / (1.0 - ad)
    u00 = cd / bd if bd != 0 else 0.0

    def predict(p):
        return simulate_first_order(u, T=p["T"], K=p["K"], u0=p["u0"], x0=p["x0"], Ts=Ts)

    p0 = {"T": T0, "K": K0, "u0": u00, "x0": float(i[0])}
    fixed = None
    if fix_u0 is not None:
        p0.pop("u0")
        fixed = {"u0": float(fix_u0)}
    fit = fit_model(predict, i, p0, fixed=fixed, level=level,
                    bounds={"T": (Ts * 1e-3, Ts * 1e6)})
    return FirstOrderFit(fit=fit, arx=arx, Ts=Ts, time=t, u=u, current=i, source=source)
