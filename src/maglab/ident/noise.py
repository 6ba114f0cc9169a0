"""Procedure 2: sensor noise statistics (seed 001 section 4.2.2, Table 2).

The ball rests at a fixed position with zero control and the sensors are recorded; the noise
is taken as zero-mean white Gaussian. The report's Table 2 is reproduced exactly by the
authors' method: split the record ``sensor/_last.mat`` into 10 equal windows, compute each
window's standard deviation and variance (``ddof = 1``), and average them over the windows.
That is why the table's "covariance" is not the square of its "standard deviation" (the mean
of the variances is not the square of the mean of the standard deviations).

Besides the table's statistics this returns the whole-record variance (what the rig's Kalman
filter used for the position, ``R = 7.254756e-10 m^2``), a chi-square confidence interval of the
standard deviation (white-noise assumption), and the R^2 of the normal probability plot as a
measure of how Gaussian the noise is. Signals that sit at a saturation limit (e.g. the
position in ``sensor/noises.mat``, clipped at 20 mm) are flagged: their spread is not noise.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
from scipy import stats

from maglab.errors import DataFormatError, ParameterError
from maglab.ident.data import ExperimentData

__all__ = ["NoiseStats", "NoiseResult", "noise_statistics", "saturated_fraction"]


def saturated_fraction(x) -> float:
    """Fraction of samples equal to the record's extreme value (a clipped sensor)."""
    x = np.asarray(x, dtype=float)
    return float(max(np.mean(x == x.max()), np.mean(x == x.min())))


@dataclass(frozen=True)
class NoiseStats:
    """Noise statistics of one signal.

    Attributes
    ----------
    signal, unit : str
        Signal name and unit.
    mean : float
        Mean value over the record.
    std, variance : float
        Mean over the windows of the window standard deviations and variances (Table 2).
    record_std, record_variance : float
        Over the whole record (``ddof = 1``).
    std_ci : tuple[float, float]
        Chi-square confidence interval of ``record_std`` at ``level``.
    window_std : np.ndarray
        Standard deviation of each window, shape ``(windows,)``.
    residuals : np.ndarray
        Samples minus their window mean, shape ``(windows * window_length,)``.
    r2 : float
        R^2 of the normal probability plot of the residuals (1 for perfectly Gaussian noise).
    saturated : float
        Fraction of samples at the record's extreme value; above 0.2 the signal is clipped and
        its statistics are not sensor noise.
    n : int
        Samples used.
    """

    signal: str
    unit: str
    mean: float
    std: float
    variance: float
    record_std: float
    record_variance: float
    std_ci: tuple[float, float]
    window_std: np.ndarray
    residuals: np.ndarray
    r2: float
    saturated: float
    n: int
    level: float

    @property
    def valid(self) -> bool:
        """Noise statistics are meaningful (not clipped, not constant)."""
        return self.saturated < 0.2 and self.record_std > 0

    def as_dict(self) -> dict:
        return {
            "signal": self.signal, "unit": self.unit, "mean": self.mean, "std": self.std,
            "variance": self.variance, "record_std": self.record_std,
            "record_variance": self.record_variance, "std_ci": list(self.std_ci),
            "level": self.level, "r2_normal": self.r2, "saturated_fraction": self.saturated,
            "valid": self.valid, "n": self.n, "windows": int(self.window_std.size),
        }


@dataclass(frozen=True)
class NoiseResult:
    """Noise statistics of several signals of one record."""

    stats: dict[str, NoiseStats]
    source: str
    windows: int

    def __getitem__(self, name: str) -> NoiseStats:
        try:
            return self.stats[name]
        except KeyError:
            raise KeyError(f"no noise statistics for {name!r}; have {', '.join(self.stats)}") \
                from None

    def as_dict(self) -> dict:
        return {"source": self.source, "windows": self.windows,
                "signals": {k: v.as_dict() for k, v in self.stats.items()}}


def _one(name: str, unit: str, x: np.ndarray, windows: int, level: float) -> NoiseStats:
    n_win = x.size // windows
    if n_win < 3:
        raise DataFormatError(
            f"signal {name!r}: {x.size} samples cannot be split into {windows} windows of at "
            "least 3"
        )
    w = x[: windows * n_win].reshape(windows, n_win)
    wstd = w.std(axis=1, ddof=1)
    wvar = w.var(axis=1, ddof=1)
    resid = (w - w.mean(axis=1, keepdims=True)).ravel()
    n = x.size
    s2 = float(x.var(ddof=1))
    a = (1.0 - level) / 2.0
    lo = math.sqrt((n - 1) * s2 / stats.chi2.ppf(1.0 - a, n - 1))
    hi = math.sqrt((n - 1) * s2 / stats.chi2.ppf(a, n - 1))
    if np.ptp(resid) > 0:
        (_, _), (_, _, r) = stats.probplot(resid, dist="norm")
        r2 = float(r**2)
    else:
        r2 = math.nan
    return NoiseStats(
        signal=name, unit=unit, mean=float(x.mean()), std=float(wstd.mean()),
        variance=float(wvar.mean()), record_std=math.sqrt(s2), record_variance=s2,
        std_ci=(lo, hi), window_std=wstd, residuals=resid, r2=r2,
        saturated=saturated_fraction(x), n=int(n), level=level,
    )


def noise_statistics(
    data: ExperimentData,
    signals: Iterable[str] = ("z", "I1"),
    *,
    windows: int = 10,
    level: float = 0.95,
) -> NoiseResult:
    """Noise statistics of ``signals`` of a rest record (Table 2 of seed 001).

    Parameters
    ----------
    data : ExperimentData
        A record with the ball at rest and constant control.
    signals : names
        Signals to analyse (position ``z`` and upper-coil current ``I1`` by default).
    windows : int
        Number of equal windows the record is split into (the authors used 10).
    """
    if not (isinstance(windows, int) and windows >= 1):
        raise ParameterError(f"windows must be a positive integer, got {windows!r}")
    signals = tuple(signals)
    data.require(*signals)
    out = {s: _one(s, data.units[s], np.asarray(data[s]), windows, level) for s in signals}
    return NoiseResult(stats=out, source=data.source, windows=windows)
