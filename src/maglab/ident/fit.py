"""Least-squares fits with uncertainty: :class:`FitResult` and the fitting functions.

Every identification procedure of :mod:`maglab.ident` ends in one of these fits. A fit returns
the estimated values with their standard errors, confidence intervals, covariance, residuals
and the coefficient of determination R^2, so that a result can be judged, compared with a
published table and written to a preset file with its uncertainty.

Nonlinear fits use :func:`scipy.optimize.least_squares` (trust-region reflective, bounds
allowed). The covariance is the usual Gauss-Newton approximation at the solution,

    cov = s^2 (J^T J)^-1,    s^2 = sum(r_i^2) / (n - p),

with ``J`` the Jacobian of the weighted residuals ``r = (f(p) - y) / sigma`` (``s^2 = 1`` when the
``sigma`` given are absolute standard deviations). ``(J^T J)^-1`` is computed from the SVD of
``J`` with small singular values dropped, as :func:`scipy.optimize.curve_fit` does, so that a
nearly unidentifiable direction gives a huge (honest) standard error instead of a crash.
Confidence intervals are ``value +- t_{(1+level)/2, n-p} * stderr`` (Student t).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy import optimize, stats

from maglab.errors import ParameterError

__all__ = ["FitResult", "fit_model", "fit_curve", "fit_linear", "r_squared"]


def r_squared(observed, fitted) -> float:
    """Coefficient of determination ``1 - SSR / SST`` (unweighted), ``nan`` if ``SST = 0``."""
    y = np.asarray(observed, dtype=float).ravel()
    f = np.asarray(fitted, dtype=float).ravel()
    sst = float(np.sum((y - y.mean()) ** 2))
    if sst == 0.0:
        return math.nan
    return 1.0 - float(np.sum((y - f) ** 2)) / sst


def _frozen(a) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class FitResult:
    """The outcome of a least-squares fit.

    Attributes
    ----------
    names : tuple[str, ...]
        Names of the estimated (free) parameters, in the order of ``values``.
    values, stderr : np.ndarray
        Estimates and their standard errors, shape ``(p,)``, in the parameters' units.
    covariance : np.ndarray
        Covariance of the estimates, shape ``(p, p)``.
    ci_low, ci_high : np.ndarray
        Two-sided confidence interval at ``level``, shape ``(p,)``.
    level : float
        Confidence level of the intervals (0.95 by default).
    observed, fitted : np.ndarray
        The data and the model's prediction at the estimate, shape ``(n,)``.
    residuals : np.ndarray
        ``observed - fitted``, shape ``(n,)``.
    r2 : float
        Coefficient of determination of the fit, unweighted.
    rmse : float
        Residual standard error ``sqrt(SSR / (n - p))`` of the unweighted residuals.
    dof : int
        Degrees of freedom ``n - p``.
    fixed : Mapping[str, float]
        Parameters held fixed during the fit (not in ``names``).
    success : bool
        Whether the optimizer reports convergence.
    message : str
        The optimizer's message.
    """

    names: tuple[str, ...]
    values: np.ndarray
    stderr: np.ndarray
    covariance: np.ndarray
    ci_low: np.ndarray
    ci_high: np.ndarray
    level: float
    observed: np.ndarray
    fitted: np.ndarray
    residuals: np.ndarray
    r2: float
    rmse: float
    dof: int
    fixed: Mapping[str, float] = field(default_factory=dict)
    success: bool = True
    message: str = ""

    # ------------------------------------------------------------------ access
    @property
    def n_obs(self) -> int:
        return int(self.observed.size)

    def _index(self, name: str) -> int:
        try:
            return self.names.index(name)
        except ValueError:
            raise KeyError(
                f"fit has no free parameter {name!r}; parameters: {', '.join(self.names)}"
                + (f" (fixed: {', '.join(self.fixed)})" if self.fixed else "")
            ) from None

    def __getitem__(self, name: str) -> float:
        """The estimate of ``name`` (fixed parameters are returned too)."""
        if name in self.fixed:
            return float(self.fixed[name])
        return float(self.values[self._index(name)])

    def __contains__(self, name: str) -> bool:
        return name in self.names or name in self.fixed

    def error(self, name: str) -> float:
        """Standard error of ``name`` (0 for a fixed parameter)."""
        if name in self.fixed:
            return 0.0
        return float(self.stderr[self._index(name)])

    def interval(self, name: str) -> tuple[float, float]:
        """Confidence interval ``(low, high)`` of ``name`` at :attr:`level`."""
        if name in self.fixed:
            v = float(self.fixed[name])
            return v, v
        i = self._index(name)
        return float(self.ci_low[i]), float(self.ci_high[i])

    @property
    def params(self) -> dict[str, float]:
        """All parameters, free and fixed, as ``{name: value}``."""
        out = {n: float(v) for n, v in zip(self.names, self.values, strict=True)}
        out.update({k: float(v) for k, v in self.fixed.items()})
        return out

    def covers(self, truth: Mapping[str, float], *, widen: float = 1.0) -> bool:
        """Whether every given true value lies in its confidence interval (``widen`` scales
        the half-widths)."""
        for name, value in truth.items():
            if name in self.fixed:
                continue
            i = self._index(name)
            half = widen * (self.ci_high[i] - self.ci_low[i]) / 2.0
            if not abs(float(value) - float(self.values[i])) <= half:
                return False
        return True

    def correlation(self) -> np.ndarray:
        """Correlation matrix of the estimates, shape ``(p, p)``."""
        s = np.sqrt(np.diag(self.covariance))
        with np.errstate(invalid="ignore", divide="ignore"):
            return self.covariance / np.outer(s, s)

    def as_dict(self) -> dict:
        """JSON-ready summary: values, standard errors, intervals and fit quality."""
        return {
            "parameters": {
                n: {
                    "value": float(v),
                    "stderr": float(e),
                    "ci": [float(lo), float(hi)],
                }
                for n, v, e, lo, hi in zip(
                    self.names, self.values, self.stderr, self.ci_low, self.ci_high, strict=True
                )
            },
            "fixed": {k: float(v) for k, v in self.fixed.items()},
            "level": self.level,
            "r2": self.r2,
            "rmse": self.rmse,
            "n": self.n_obs,
            "dof": self.dof,
            "success": self.success,
        }

    def summary(self) -> str:
        """One line per parameter: ``name = value +- stderr [low, high]``."""
        lines = [
            f"{n} = {v:.6g} +- {e:.3g}  [{lo:.6g}, {hi:.6g}]"
            for n, v, e, lo, hi in zip(
                self.names, self.values, self.stderr, self.ci_low, self.ci_high, strict=True
            )
        ]
        lines.append(f"R^2 = {self.r2:.4f}, rmse = {self.rmse:.3g}, n = {self.n_obs}")
        return "\n".join(lines)


def _covariance(J: np.ndarray) -> np.ndarray:
    """``(J^T J)^-1`` by SVD with tiny singular values dropped (as ``curve_fit`` does).

    A parameter with a component along a dropped (unidentifiable) direction gets an infinite
    variance.
    """
    _, s, VT = np.linalg.svd(J, full_matrices=False)
    if s.size == 0:
        return np.zeros((J.shape[1], J.shape[1]))
    threshold = np.finfo(float).eps * max(J.shape) * s[0]
    keep = s > threshold
    cov = (VT[keep].T / s[keep] ** 2) @ VT[keep]
    null = VT[~keep]
    if null.size:
        bad = np.any(np.abs(null) > 1e-8, axis=0)
        cov[bad, bad] = np.inf
    return cov


def _result(names, values, J, observed, fitted, sigma, absolute_sigma, level, fixed,
            success=True, message="") -> FitResult:
    observed = np.asarray(observed, dtype=float).ravel()
    fitted = np.asarray(fitted, dtype=float).ravel()
    n, p = observed.size, len(names)
    dof = n - p
    resid = observed - fitted
    w = resid / sigma if sigma is not None else resid
    if dof > 0:
        s2 = 1.0 if absolute_sigma else float(np.sum(w**2)) / dof
        cov = _covariance(J) * s2 if p else np.zeros((0, 0))
        rmse = math.sqrt(float(np.sum(resid**2)) / dof)
        tq = float(stats.t.ppf(0.5 + level / 2.0, dof))
    else:
        cov = np.full((p, p), np.inf)
        rmse = math.nan
        tq = math.inf
    stderr = np.sqrt(np.abs(np.diag(cov))) if p else np.zeros(0)
    return FitResult(
        names=tuple(names),
        values=_frozen(values),
        stderr=_frozen(stderr),
        covariance=_frozen(cov),
        ci_low=_frozen(np.asarray(values) - tq * stderr),
        ci_high=_frozen(np.asarray(values) + tq * stderr),
        level=float(level),
        observed=_frozen(observed),
        fitted=_frozen(fitted),
        residuals=_frozen(resid),
        r2=r_squared(observed, fitted),
        rmse=rmse,
        dof=int(dof),
        fixed=dict(fixed or {}),
        success=bool(success),
        message=str(message),
    )


def _check_level(level: float) -> None:
    if not 0.0 < level < 1.0:
        raise ParameterError(f"confidence level must be in (0, 1), got {level!r}")


def fit_model(
    predict: Callable[[dict[str, float]], np.ndarray],
    observed,
    p0: Mapping[str, float],
    *,
    fixed: Mapping[str, float] | None = None,
    sigma=None,
    absolute_sigma: bool = False,
    bounds: Mapping[str, tuple[float, float]] | None = None,
    level: float = 0.95,
    loss: str = "linear",
    x_scale="jac",
    diff_step=None,
    max_nfev: int | None = None,
) -> FitResult:
    """Nonlinear least squares of a prediction against observations.

    Parameters
    ----------
    predict : callable
        ``predict(p) -> y_hat`` with ``p`` a ``{name: value}`` dict of all parameters (free and
        fixed), returning an array of the shape of ``observed``.
    observed : array_like
        The data, any shape (flattened).
    p0 : Mapping[str, float]
        Initial values of the free parameters, by name.
    fixed : Mapping[str, float], optional
        Parameters held at the given values.
    sigma : array_like, optional
        Standard deviations of the observations (weights ``1 / sigma``), broadcast to
        ``observed``.
    absolute_sigma : bool
        ``sigma`` are absolute (covariance not rescaled by the residual variance).
    bounds : Mapping[str, (low, high)], optional
        Bounds of free parameters.
    level : float
        Confidence level of the intervals.
    loss : str
        Loss of :func:`scipy.optimize.least_squares`; the covariance assumes ``"linear"``.

    Returns
    -------
    FitResult
    """
    _check_level(level)
    fixed = dict(fixed or {})
    free = list(p0)
    overlap = set(free) & set(fixed)
    if overlap:
        raise ParameterError(f"parameters {sorted(overlap)} are both free and fixed")
    y = np.asarray(observed, dtype=float).ravel()
    if not np.all(np.isfinite(y)):
        raise ParameterError("observations must be finite")
    if len(free) > y.size:
        raise ParameterError(
            f"cannot fit {len(free)} parameters ({', '.join(free)}) to {y.size} observations"
        )
    sig = None
    if sigma is not None:
        sig = np.broadcast_to(np.asarray(sigma, dtype=float), np.shape(observed)).ravel()
        if not np.all(sig > 0):
            raise ParameterError("sigma must be positive")
    fixed_values = {k: float(v) for k, v in fixed.items()}

    def full(q):
        p = dict(zip(free, (float(v) for v in q), strict=True))
        p.update(fixed_values)
        return p

    def residual(q):
        r = np.asarray(predict(full(q)), dtype=float).ravel() - y
        r = r / sig if sig is not None else r
        return np.where(np.isfinite(r), r, 1e150)

    lo = np.full(len(free), -np.inf)
    hi = np.full(len(free), np.inf)
    for name, (a, b) in (bounds or {}).items():
        if name in free:
            i = free.index(name)
            lo[i], hi[i] = a, b
    x0 = np.array([float(p0[k]) for k in free])
    x0 = np.clip(x0, np.nextafter(lo, np.inf), np.nextafter(hi, -np.inf))
    if not free:
        pred = np.asarray(predict(full(x0)), dtype=float).ravel()
        return _result([], x0, np.zeros((y.size, 0)), y, pred, sig, absolute_sigma, level, fixed)
    sol = optimize.least_squares(
        residual, x0, bounds=(lo, hi), method="trf", loss=loss, x_scale=x_scale,
        diff_step=diff_step, max_nfev=max_nfev, xtol=1e-12, ftol=1e-12, gtol=1e-12,
    )
    pred = np.asarray(predict(full(sol.x)), dtype=float).ravel()
    return _result(free, sol.x, sol.jac, y, pred, sig, absolute_sigma, level, fixed,
                   success=sol.success, message=sol.message)


def fit_curve(
    model: Callable[[dict[str, float], np.ndarray], np.ndarray],
    x,
    y,
    p0: Mapping[str, float],
    **options,
) -> FitResult:
    """Fit ``y ~ model(p, x)``; ``p`` is the ``{name: value}`` dict of all parameters (see
    :func:`fit_model` for the options)."""
    x = np.asarray(x, dtype=float)
    return fit_model(lambda p: model(p, x), y, p0, **options)


def fit_linear(
    X,
    y,
    names: Sequence[str],
    *,
    sigma=None,
    absolute_sigma: bool = False,
    level: float = 0.95,
) -> FitResult:
    """Linear least squares ``y ~ X @ beta`` with the exact covariance ``s^2 (X^T X)^-1``.

    ``X`` has shape ``(n, p)``, ``names`` the ``p`` coefficient names.
    """
    _check_level(level)
    X = np.atleast_2d(np.asarray(X, dtype=float))
    y = np.asarray(y, dtype=float).ravel()
    if X.shape[0] != y.size or X.shape[1] != len(names):
        raise ParameterError(
            f"design matrix must be (n, p) = ({y.size}, {len(names)}), got {X.shape}"
        )
    if y.size < len(names):
        raise ParameterError(f"cannot fit {len(names)} coefficients to {y.size} observations")
    sig = None if sigma is None else np.broadcast_to(np.asarray(sigma, dtype=float), y.shape)
    Xw = X / sig[:, None] if sig is not None else X
    yw = y / sig if sig is not None else y
    beta, *_ = np.linalg.lstsq(Xw, yw, rcond=None)
    return _result(names, beta, Xw, y, X @ beta, sig, absolute_sigma, level, {})
