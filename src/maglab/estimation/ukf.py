"""Unscented Kalman filter on the nonlinear plant, Merwe's scaled sigma points.

The nonlinear alternative to the EKF that needs no linearization of the state update: the
mean and covariance are carried through the RK4 step of ``plant.f`` by ``2 n + 1`` sigma
points (R. van der Merwe, *Sigma-point Kalman filters*, PhD thesis, OGI 2004, section 3.2):

    lambda = alpha^2 (n + kappa) - n
    X_0 = x,  X_i = x + S_i,  X_(n+i) = x - S_i,   S S' = (n + lambda) P (Cholesky columns)
    Wm_0 = lambda / (n + lambda),  Wc_0 = Wm_0 + 1 - alpha^2 + beta,
    Wm_i = Wc_i = 1 / (2 (n + lambda)).

Prediction: propagate the points, ``x = sum Wm X_f``, ``P = sum Wc (X_f - x)(X_f - x)' + Qd``;
update with points redrawn from the predicted ``(x, P)`` (as filterpy's
``UnscentedKalmanFilter``; the propagated points do not carry the additive ``Qd``, and with
them ``Pxy`` would miss it): ``Y = h(X)``, ``S = sum Wc (Y - y)(Y - y)' + Rd``,
``Pxy = sum Wc (X - x)(Y - y)'``, ``K = Pxy S^-1``, ``x += K (y_meas - y)``, ``P -= K S K'``.

Process noise: additive, ``Qd`` as in the EKF (for ``noise="continuous"`` the per-step Van
Loan integral of :func:`~maglab.estimation._util.step_noise` with the plant's Jacobian at the
mean: it carries the position-velocity correlation that the plain ``Qc Ts`` misses).
"""

from __future__ import annotations

import math

import numpy as np

from maglab.errors import DesignError, ParameterError
from maglab.estimation._util import step_noise
from maglab.estimation.ekf import _NonlinearFilter

__all__ = ["UnscentedKalmanFilter", "merwe_weights", "sigma_points", "ukf"]


def merwe_weights(n: int, *, alpha: float, beta: float, kappa: float):
    """``(lambda, Wm, Wc)`` of Merwe's scaled sigma points for dimension ``n``;
    ``Wm``, ``Wc`` have shape ``(2 n + 1,)``."""
    lam = alpha**2 * (n + kappa) - n
    if not n + lam > 0:
        raise DesignError(f"ukf: n + lambda = {n + lam:g} must be > 0 (check alpha, kappa)")
    Wm = np.full(2 * n + 1, 0.5 / (n + lam))
    Wc = Wm.copy()
    Wm[0] = lam / (n + lam)
    Wc[0] = Wm[0] + 1.0 - alpha**2 + beta
    return lam, Wm, Wc


def sigma_points(x: np.ndarray, P: np.ndarray, lam: float) -> np.ndarray:
    """The ``(2 n + 1, n)`` sigma points of ``(x, P)``: ``x``, ``x +- columns of
    chol((n + lambda) P)``. A ``P`` that lost definiteness to rounding is repaired through its
    eigen-decomposition (negative eigenvalues set to zero)."""
    n = x.size
    M = (n + lam) * P
    try:
        S = np.linalg.cholesky(M)
    except np.linalg.LinAlgError:
        w, V = np.linalg.eigh(0.5 * (M + M.T))
        S = V * np.sqrt(np.clip(w, 0.0, None))
    X = np.empty((2 * n + 1, n))
    X[0] = x
    X[1:n + 1] = x + S.T
    X[n + 1:] = x - S.T
    return X


class UnscentedKalmanFilter(_NonlinearFilter):
    """UKF runtime (see the module docstring); same attributes as the EKF plus ``alpha``,
    ``beta``, ``kappa``, ``Wm``, ``Wc``."""

    def _init_points(self, *, alpha, beta, kappa) -> None:
        for name, value in (("alpha", alpha), ("beta", beta), ("kappa", kappa)):
            if not (isinstance(value, int | float) and math.isfinite(value)):
                raise ParameterError(f"ukf: {name} must be a finite number, got {value!r}")
        if not alpha > 0:
            raise ParameterError(f"ukf: alpha must be > 0, got {alpha!r}")
        self.alpha, self.beta, self.kappa = float(alpha), float(beta), float(kappa)
        self._lam, self.Wm, self.Wc = merwe_weights(
            self.n_states, alpha=self.alpha, beta=self.beta, kappa=self.kappa
        )
        self.Wm.setflags(write=False)
        self.Wc.setflags(write=False)

    def update(self, y, u_prev) -> np.ndarray:
        """Absolute state estimate ``(n,)`` after measurement ``y (p,)``, with ``u_prev (m,)``
        held over the previous sample."""
        y, u = self._args(y, u_prev)
        pm = self.model
        Wm, Wc = self.Wm, self.Wc
        X = sigma_points(self._x, self._P, self._lam)
        if self._continuous:  # the per-sample Van Loan integral at the mean
            Q = np.zeros_like(self._P)
            xs, h = self._x, pm.h
            for _ in range(self.substeps):
                Ah = pm.jacobian(xs, u) * h
                Ah2 = Ah @ Ah
                F = self._I + Ah + 0.5 * Ah2
                Q = F @ Q @ F.T + step_noise(Ah, Ah2, self._hQ)
                xs = pm.propagate(xs, u, steps=1)
        else:
            Q = self._hQ * self.substeps
        Xf = pm.propagate_batch(X, u)
        x = Wm @ Xf
        dX = Xf - x
        P = (dX.T * Wc) @ dX + Q
        X = sigma_points(x, P, self._lam)
        dX = X - x
        Y = pm.measure_batch(X, u)
        yp = Wm @ Y
        dY = Y - yp
        S = (dY.T * Wc) @ dY + self._Rd
        Pxy = (dX.T * Wc) @ dY
        K = np.linalg.solve(S.T, Pxy.T).T
        x = x + K @ (y - yp)
        P = P - K @ S @ K.T
        self._P = 0.5 * (P + P.T)
        self._x = x
        return x.copy()

    def __repr__(self) -> str:
        return (
            f"UnscentedKalmanFilter({self.plant.name}, Ts={self.Ts:g} s, outputs="
            f"{list(self.output_names)}, alpha={self.alpha:g}, beta={self.beta:g}, "
            f"kappa={self.kappa:g})"
        )


def ukf(plant, *, Ts, Qn, Rn, G=None, outputs=None, substeps: int = 1,
        noise: str = "continuous", P0=None, alpha: float = 0.1, beta: float = 2.0,
        kappa: float = 0.0, fast: bool = True) -> UnscentedKalmanFilter:
    """Unscented Kalman filter on the nonlinear ``plant``.

    Same parameters as :func:`~maglab.estimation.ekf`, plus Merwe's sigma-point parameters
    ``alpha`` (spread, default 0.1), ``beta`` (2: optimal for Gaussian priors) and ``kappa``
    (secondary scaling, 0).
    """
    obj = UnscentedKalmanFilter()
    obj._init_filter(plant, Ts=Ts, Qn=Qn, Rn=Rn, G=G, outputs=outputs, substeps=substeps,
                     noise=noise, P0=P0, fast=fast, owner="ukf")
    obj._init_points(alpha=alpha, beta=beta, kappa=kappa)
    return obj
