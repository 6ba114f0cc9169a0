"""maglab.ident.fit: least squares with standard errors, intervals, residuals and R^2."""

import numpy as np
import pytest
from scipy import optimize, stats

import maglab.ident as ident
from maglab.errors import ParameterError
from maglab.ident.fit import FitResult, fit_curve, fit_linear, fit_model, r_squared


def test_public_api_resolves():
    assert ident.__all__ and len(set(ident.__all__)) == len(ident.__all__)
    for name in ident.__all__:
        assert hasattr(ident, name), name


def test_ident_does_not_import_matplotlib():
    import subprocess
    import sys

    code = "import sys, maglab.ident; sys.exit(1 if 'matplotlib' in sys.modules else 0)"
    assert subprocess.run([sys.executable, "-c", code]).returncode == 0


def test_linear_fit_matches_textbook_covariance():
    rng = np.random.default_rng(0)
    x = np.linspace(0, 1, 40)
    y = 2.0 + 3.0 * x + 0.1 * rng.standard_normal(x.size)
    X = np.column_stack([np.ones_like(x), x])
    fit = fit_linear(X, y, ["a", "b"])
    beta = np.linalg.solve(X.T @ X, X.T @ y)
    s2 = np.sum((y - X @ beta) ** 2) / (x.size - 2)
    cov = s2 * np.linalg.inv(X.T @ X)
    assert np.allclose(fit.values, beta)
    assert np.allclose(fit.covariance, cov)
    t = stats.t.ppf(0.975, x.size - 2)
    assert fit.interval("b") == pytest.approx((beta[1] - t * np.sqrt(cov[1, 1]),
                                               beta[1] + t * np.sqrt(cov[1, 1])))
    assert fit.r2 == pytest.approx(r_squared(y, X @ beta))
    assert np.allclose(fit.residuals, y - X @ beta)
    assert fit.dof == 38 and fit.n_obs == 40


def test_nonlinear_fit_matches_curve_fit():
    rng = np.random.default_rng(1)
    t = np.linspace(0, 0.3, 61)
    y = 1.2 * (1 - np.exp(-t / 0.025)) + 0.01 * rng.standard_normal(t.size)
    fit = fit_curve(lambda p, x: p["A"] * (1 - np.exp(-x / p["tau"])), t, y,
                    {"A": 1.0, "tau": 0.05})
    popt, pcov = optimize.curve_fit(lambda x, A, tau: A * (1 - np.exp(-x / tau)), t, y,
                                    p0=[1.0, 0.05])
    assert np.allclose(fit.values, popt, rtol=1e-6)
    assert np.allclose(fit.covariance, pcov, rtol=1e-3)
    assert fit.covers({"A": 1.2, "tau": 0.025})


def test_fixed_parameters_and_access():
    x = np.linspace(0, 1, 20)
    y = 1.0 + 2.0 * x
    fit = fit_model(lambda p: p["a"] + p["b"] * x, y, {"a": 0.0}, fixed={"b": 2.0})
    assert fit.names == ("a",) and fit["b"] == 2.0 and fit.error("b") == 0.0
    assert fit["a"] == pytest.approx(1.0)
    assert fit.params == pytest.approx({"a": 1.0, "b": 2.0})
    assert "b" in fit and "c" not in fit
    with pytest.raises(KeyError, match="no free parameter 'c'"):
        fit.interval("c")
    d = fit.as_dict()
    assert set(d) >= {"parameters", "fixed", "r2", "rmse", "n", "dof", "level"}


def test_coverage_of_95_percent_intervals_is_about_95_percent():
    """Repeated synthetic fits: the true slope falls inside the 95 % interval ~95 % of times."""
    rng = np.random.default_rng(2)
    x = np.linspace(0, 1, 15)
    hits = 0
    for _ in range(400):
        y = 0.5 + 1.5 * x + 0.2 * rng.standard_normal(x.size)
        hits += fit_linear(np.column_stack([np.ones_like(x), x]), y, ["a", "b"]).covers(
            {"b": 1.5})
    assert 0.92 <= hits / 400 <= 0.98


def test_bad_inputs_raise_named_errors():
    with pytest.raises(ParameterError, match="cannot fit 3 parameters"):
        fit_model(lambda p: np.zeros(2), [1.0, 2.0], {"a": 1, "b": 1, "c": 1})
    with pytest.raises(ParameterError, match="both free and fixed"):
        fit_model(lambda p: np.zeros(3), [1.0, 2.0, 3.0], {"a": 1}, fixed={"a": 1})
    with pytest.raises(ParameterError, match="confidence level"):
        fit_linear(np.ones((3, 1)), [1, 2, 3], ["a"], level=1.5)
    with pytest.raises(ParameterError, match="observations must be finite"):
        fit_model(lambda p: np.zeros(2), [1.0, np.nan], {"a": 1})


def test_unidentifiable_direction_gives_infinite_error_not_a_crash():
    x = np.linspace(0, 1, 10)
    y = 2 * x + 0.01 * np.random.default_rng(3).standard_normal(x.size)
    fit = fit_model(lambda p: (p["a"] + p["b"]) * x, y, {"a": 0.5, "b": 0.5})
    assert isinstance(fit, FitResult)
    assert fit["a"] + fit["b"] == pytest.approx(2.0, abs=0.02)
    assert np.all(fit.stderr > 1e3)  # infinite, or huge from the finite-difference Jacobian
