"""Procedure 3: the PWM duty cycle to coil voltage map with its dead zone (seed 001 4.3).

Eq. (13): ``V = k U + c`` for ``U >= U_min`` and ``V = V_min`` below, ``U_min = (V_min - c)/k``.
The points are measured with a multimeter at several duty cycles. The dead-zone points are
found by trying every split (the first ``j`` points constant, the rest on a line) and keeping
the one with the least squared error; the line is an ordinary least-squares fit, ``V_min`` the
mean of the dead-zone points and ``U_min`` follows with a delta-method confidence interval.

The report's Table 3 (``V_min = 0.043 V``, ``U_min = 5.179276 %``, ``k = 11.658``,
``c = -0.5608 V``) is reproduced exactly from the points the authors measured
(:data:`INTECO_PWM_POINTS`). Table 3 prints the unit of ``k`` as "V/%"; with ``U`` in [0, 1] it
is volts per unit duty cycle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import stats

from maglab.errors import DataFormatError
from maglab.ident.fit import FitResult, fit_linear

__all__ = ["INTECO_PWM_POINTS", "PwmFit", "fit_pwm_map"]

#: Duty cycles and coil voltages measured on the Inteco rig (the authors' control_to_voltage.m,
#: quoted in the shared data README): ``(U, V)``.
INTECO_PWM_POINTS = (
    (0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0),
    (0.043, 0.613, 1.768, 2.93, 4.10, 5.26, 6.43, 7.59, 8.80, 9.96, 11.06),
)


@dataclass(frozen=True)
class PwmFit:
    """Eq. (13) fitted to measured points.

    Attributes
    ----------
    line : FitResult
        ``V = k U + c`` over the points outside the dead zone (parameters ``k`` [V], ``c`` [V]).
    V_min, V_min_stderr : float
        Dead-zone voltage [V] and its standard error (the line's residual standard error when
        there is a single dead-zone point).
    U_min : float
        End of the dead zone, ``(V_min - c) / k``.
    U_min_ci : tuple[float, float]
        Its confidence interval (delta method).
    n_dead : int
        Points in the dead zone.
    U, V : np.ndarray
        All measured points.
    """

    line: FitResult
    V_min: float
    V_min_stderr: float
    U_min: float
    U_min_stderr: float
    U_min_ci: tuple[float, float]
    n_dead: int
    U: np.ndarray
    V: np.ndarray
    source: str = "<memory>"

    @property
    def k(self) -> float:
        return self.line["k"]

    @property
    def c(self) -> float:
        return self.line["c"]

    def voltage(self, U) -> np.ndarray:
        """Eq. (13) with the fitted values."""
        U = np.asarray(U, dtype=float)
        return np.where(U >= self.U_min, self.k * U + self.c, self.V_min)

    @property
    def residuals(self) -> np.ndarray:
        return self.V - self.voltage(self.U)

    @property
    def r2(self) -> float:
        return self.line.r2

    def as_dict(self) -> dict:
        return {
            "source": self.source,
            "k": self.k, "c": self.c, "V_min": self.V_min, "V_min_stderr": self.V_min_stderr,
            "U_min": self.U_min, "U_min_stderr": self.U_min_stderr,
            "U_min_ci": list(self.U_min_ci), "n_dead": self.n_dead, "line": self.line.as_dict(),
        }


def fit_pwm_map(U, V, *, n_dead: int | None = None, level: float = 0.95,
                source: str = "<memory>") -> PwmFit:
    """Fit eq. (13) to measured ``(U, V)`` points (``U`` duty cycle in [0, 1], ``V`` volts).

    ``n_dead`` fixes the number of dead-zone points (the lowest duty cycles); by default it is
    chosen by least squares among 1 .. n - 3.
    """
    U = np.asarray(U, dtype=float).ravel()
    V = np.asarray(V, dtype=float).ravel()
    if U.shape != V.shape or U.size < 4:
        raise DataFormatError(
            f"{source}: expected at least 4 (U, V) points of equal length, got {U.size} and "
            f"{V.size}"
        )
    if not (np.all(np.isfinite(U)) and np.all(np.isfinite(V))):
        raise DataFormatError(f"{source}: duty cycles and voltages must be finite")
    order = np.argsort(U, kind="stable")
    U, V = U[order], V[order]

    def split_cost(j: int) -> float:
        X = np.column_stack([U[j:], np.ones(U.size - j)])
        beta, *_ = np.linalg.lstsq(X, V[j:], rcond=None)
        return float(np.sum((V[j:] - X @ beta) ** 2) + np.sum((V[:j] - V[:j].mean()) ** 2))

    if n_dead is None:
        n_dead = min(range(1, U.size - 2), key=split_cost)
    elif not 1 <= n_dead <= U.size - 3:
        raise DataFormatError(f"{source}: n_dead must be in 1..{U.size - 3}, got {n_dead}")
    line = fit_linear(np.column_stack([U[n_dead:], np.ones(U.size - n_dead)]), V[n_dead:],
                      ["k", "c"], level=level)
    dead = V[:n_dead]
    V_min = float(dead.mean())
    V_min_se = float(dead.std(ddof=1) / math.sqrt(n_dead)) if n_dead > 1 else line.rmse
    k, c = line["k"], line["c"]
    U_min = (V_min - c) / k
    # delta method: U_min = (V_min - c) / k
    g = np.array([-(V_min - c) / k**2, -1.0 / k])
    var = float(g @ np.asarray(line.covariance) @ g) + (V_min_se / k) ** 2
    se = math.sqrt(var)
    tq = float(stats.t.ppf(0.5 + level / 2.0, max(line.dof, 1)))
    return PwmFit(line=line, V_min=V_min, V_min_stderr=V_min_se, U_min=float(U_min),
                  U_min_stderr=se, U_min_ci=(U_min - tq * se, U_min + tq * se), n_dead=n_dead,
                  U=U, V=V, source=source)
