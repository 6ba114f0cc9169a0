"""Procedure 5: the magnetic force law from levitation onset (seed 001 section 4.5).

The ball rests on a platform at ``z*``; the duty cycle ramps up, the current rises, and when the
magnetic force equals the weight the ball leaves the platform and flies to the coil. At that
instant eq. (36) holds, ``0 = 1/2 dL/dz I^2 + m g``, hence eq. (37)

    dL/dz (z*) = -2 m g / I_onset^2,

and ``dL/dz = -az Lz exp(-az z)`` gives ``Lz`` and ``az``. Equivalently (and with the noise where
it is, in the current) the onset current follows ``I_onset(z) = sqrt(2 m g / (az Lz e^{-az z}))``,
which is what is fitted here. ``factor`` is the 2 of eq. (37); the authors' script used 1
(``dL/dz = -m g / I^2``). :func:`check_force_law` settles which one the model needs, with the
levitated operating points of the closed-loop runs (procedure 6).

Onset detection. The ball is taken to leave the platform when its position first falls
``threshold`` (0.5 mm) below its resting level and keeps falling. That instant lags the true
onset: near the balance the gap obeys ``d'' = w^2 d + alpha tau`` (``w^2 = az g`` for the
exponential force law, ``alpha = 2 g I'/I`` from the current ramp), so
``d(tau) = alpha / w^3 (sinh(w tau) - w tau)``; ``method="model"`` (default) steps back by the
``tau`` at which this reaches the threshold. ``method="threshold"`` takes the crossing itself,
``method="authors"`` the authors' rule (the first 0.5 mm drop in one sample, minus 60 samples).
The current at the onset is read from a local straight-line fit of the current ramp.

Records whose resting position sits at the sensor's saturation (``force/01.mat`` reads exactly
20 mm) are excluded: their height is unknown.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np
from scipy import optimize, stats

from maglab.errors import DataFormatError, ParameterError
from maglab.ident.data import ExperimentData
from maglab.ident.fit import FitResult, fit_linear, fit_model

__all__ = [
    "LevitationOnset",
    "ForceFit",
    "ForceLawCheck",
    "detect_onset",
    "fit_force",
    "onset_current_model",
    "check_force_law",
]

_METHODS = ("model", "threshold", "authors")


@dataclass(frozen=True)
class LevitationOnset:
    """The levitation onset found in one ramp record.

    Attributes
    ----------
    source : str
        File of the record.
    z, z_std : float
        Resting position of the ball [m] and the sensor noise there (robust std).
    I, I_stderr : float
        Current at the onset [A] and its standard error (from the local ramp fit).
    time : float
        Onset time [s].
    crossing : int
        Sample at which the position first fell ``threshold`` below rest.
    lead : float
        Time from the onset to the crossing [s].
    method : str
        Detection method.
    saturated : bool
        Resting position at the sensor's saturation (excluded from fits).
    """

    source: str
    z: float
    z_std: float
    I: float
    I_stderr: float
    time: float
    crossing: int
    lead: float
    method: str
    saturated: bool

    def sensitivity(self, *, m: float, g: float = 9.81, factor: float = 2.0) -> float:
        """``dL/dz`` at :attr:`z` from eq. (37): ``-factor m g / I^2`` [H/m]."""
        return -factor * m * g / self.I**2

    def as_dict(self) -> dict:
        return {"source": self.source, "z": self.z, "z_std": self.z_std, "I": self.I,
                "I_stderr": self.I_stderr, "time": self.time, "crossing": self.crossing,
                "lead": self.lead, "method": self.method, "saturated": self.saturated}


def _ramp_fit(t, I, t_end: float, length: float, *, at: float | None = None):
    """Straight line through the current samples in ``[t_end - length, t_end]``; returns its
    value at ``at`` (default ``t_end``), the standard error of that value and the slope.

    Only samples before the ball moves are used: once it flies, the motional EMF bends the
    current down.
    """
    at = t_end if at is None else at
    idx = np.flatnonzero((t >= t_end - length) & (t <= t_end))
    if idx.size < 4:
        idx = np.sort(np.argsort(np.abs(t - t_end))[:4])
    X = np.column_stack([np.ones(idx.size), t[idx] - at])
    fit = fit_linear(X, I[idx], ["I0", "slope"])
    return fit["I0"], fit.error("I0"), fit["slope"]


def detect_onset(
    data: ExperimentData,
    *,
    method: str = "model",
    threshold: float = 0.5e-3,
    az: float = 160.0,
    g: float = 9.81,
    ramp_window: float = 0.3,
    coil: int = 1,
) -> LevitationOnset:
    """Find the levitation onset in a current-ramp record (see the module docstring).

    Parameters
    ----------
    method : {"model", "threshold", "authors"}
        How the onset is placed relative to the position's departure.
    threshold : float
        Departure below the resting level that marks lift-off [m].
    az : float
        Decay rate of the force law [1/m], for the ``"model"`` correction (the fit iterates).
    ramp_window : float
        Length of the current-ramp fit that ends at the onset [s].
    """
    if method not in _METHODS:
        raise ParameterError(f"method must be one of {', '.join(_METHODS)}, got {method!r}")
    if not threshold > 0:
        raise ParameterError(f"threshold must be > 0 m, got {threshold!r}")
    Iname = f"I{coil}"
    data.require("z", Iname)
    t, z, I = data.time, data["z"], data[Iname]
    # first sample where z is threshold below the level of the first 10 % and keeps falling
    head = z[: max(10, z.size // 10)]
    rest0 = float(np.median(head))
    below = z < rest0 - threshold
    run = np.convolve(below.astype(int), np.ones(3, dtype=int), mode="full")[2:]
    cand = np.flatnonzero((run == 3) & below)
    if cand.size == 0:
        raise DataFormatError(
            f"{data.source}: field 'z': the ball never leaves its rest position (no drop of "
            f"{threshold * 1e3:g} mm below {rest0 * 1e3:.3g} mm)"
        )
    k = int(cand[0])
    rest = z[: max(3, int(0.8 * k))]
    z_rest = float(np.median(rest))
    sig = float(1.4826 * np.median(np.abs(rest - z_rest)))
    saturated = bool(np.mean(rest == z.max()) > 0.2 or sig == 0.0)
    # exact crossing time by linear interpolation between samples k-1 and k
    level = z_rest - threshold
    if k > 0 and z[k - 1] != z[k]:
        frac = float(np.clip((z[k - 1] - level) / (z[k - 1] - z[k]), 0.0, 1.0))
        t_cross = float(t[k - 1] + frac * (t[k] - t[k - 1]))
    else:
        t_cross = float(t[k])
    if method == "authors":
        jumps = np.flatnonzero(np.diff(z) < -0.5e-3)
        j = int(jumps[0]) if jumps.size else k
        t_on = float(t[max(j - 60, 0)])
    elif method == "threshold":
        t_on = t_cross
    else:
        I_c, _, slope = _ramp_fit(t, I, t_cross - 0.1, 0.4, at=t_cross)
        alpha = 2.0 * g * max(slope, 1e-9) / max(I_c, 1e-9)  # d(F/m)/dt at the onset
        w = math.sqrt(az * g)
        target = threshold * w**3 / alpha
        x = optimize.brentq(lambda s: math.sinh(s) - s - target, 0.0, 50.0)
        t_on = t_cross - x / w
    t_on = float(max(t_on, t[0]))
    I_on, I_se, _ = _ramp_fit(t, I, t_on, ramp_window)
    return LevitationOnset(source=data.source, z=z_rest, z_std=sig, I=float(I_on),
                           I_stderr=float(I_se), time=t_on, crossing=k, lead=t_cross - t_on,
                           method=method, saturated=saturated)


def onset_current_model(p, z, *, m: float, g: float = 9.81, factor: float = 2.0):
    """``I(z) = sqrt(factor m g / (az Lz exp(-az z)))`` [A]: eq. (37) solved for the current."""
    z = np.asarray(z, dtype=float)
    return np.sqrt(factor * m * g / (p["az"] * p["Lz"] * np.exp(-p["az"] * z)))


@dataclass(frozen=True)
class ForceFit:
    """``Lz`` and ``az`` from levitation onsets.

    Attributes
    ----------
    fit : FitResult
        Parameters ``Lz`` [H] and ``az`` [1/m] of ``dL/dz = -az Lz exp(-az z)``.
    onsets : tuple[LevitationOnset, ...]
        Every detected onset, including the excluded ones.
    used : tuple[LevitationOnset, ...]
        The onsets fitted (not saturated).
    m, g, factor : float
        Mass, gravity and the factor of eq. (37) used.
    """

    fit: FitResult
    onsets: tuple[LevitationOnset, ...]
    used: tuple[LevitationOnset, ...]
    m: float
    g: float
    factor: float
    method: str

    @property
    def Lz(self) -> float:
        return self.fit["Lz"]

    @property
    def az(self) -> float:
        return self.fit["az"]

    def sensitivity(self, z) -> np.ndarray:
        """Fitted ``dL/dz`` [H/m]."""
        z = np.asarray(z, dtype=float)
        return -self.az * self.Lz * np.exp(-self.az * z)

    def onset_current(self, z) -> np.ndarray:
        """Fitted onset current [A] (independent of ``factor``)."""
        return onset_current_model(self.fit.params, z, m=self.m, g=self.g, factor=self.factor)

    def onset_current_stderr(self, z) -> np.ndarray:
        """Standard error of :meth:`onset_current` from the fit's covariance (delta method)."""
        z = np.atleast_1d(np.asarray(z, dtype=float))
        I = self.onset_current(z)
        # ln I = 1/2 (ln(f m g) - ln az - ln Lz + az z)
        g_Lz = -0.5 / self.Lz * I
        g_az = 0.5 * (z - 1.0 / self.az) * I
        G = np.column_stack([g_Lz, g_az])
        order = [self.fit.names.index("Lz"), self.fit.names.index("az")]
        C = np.asarray(self.fit.covariance)[np.ix_(order, order)]
        return np.sqrt(np.einsum("ij,jk,ik->i", G, C, G))

    @property
    def z_range(self) -> tuple[float, float]:
        zs = [o.z for o in self.used]
        return min(zs), max(zs)

    def as_dict(self) -> dict:
        return {"m": self.m, "g": self.g, "factor": self.factor, "method": self.method,
                "Lz": self.Lz, "az": self.az, "fit": self.fit.as_dict(),
                "onsets": [o.as_dict() for o in self.onsets],
                "excluded": [o.source for o in self.onsets if o not in self.used]}


def fit_force(
    records: Iterable[ExperimentData] | Sequence[LevitationOnset],
    *,
    m: float,
    g: float = 9.81,
    factor: float = 2.0,
    method: str = "model",
    threshold: float = 0.5e-3,
    iterations: int = 3,
    level: float = 0.95,
) -> ForceFit:
    """Fit ``Lz`` and ``az`` to the levitation onsets of ramp records (eq. 37).

    With ``method="model"`` the onset correction needs ``az``; detection and fit alternate
    ``iterations`` times starting from ``az = 160 1/m``.
    """
    if not (m > 0 and g > 0 and factor > 0):
        raise ParameterError(f"m, g and factor must be > 0, got {m!r}, {g!r}, {factor!r}")
    items = list(records)
    if not items:
        raise DataFormatError("no force records to fit")
    given = isinstance(items[0], LevitationOnset)
    az = 160.0
    fit = None
    for _ in range(1 if given or method != "model" else max(1, iterations)):
        onsets = tuple(items) if given else tuple(
            detect_onset(r, method=method, threshold=threshold, az=az, g=g) for r in items
        )
        used = tuple(o for o in onsets if not o.saturated)
        if len(used) < 3:
            raise DataFormatError(f"only {len(used)} usable onsets (need 3); excluded as "
                                  "saturated: " + ", ".join(o.source for o in onsets
                                                            if o.saturated))
        z = np.array([o.z for o in used])
        I = np.array([o.I for o in used])
        # start: ln(f m g / I^2) = ln(az Lz) - az z is linear in z
        lin = fit_linear(np.column_stack([np.ones_like(z), -z]), np.log(factor * m * g / I**2),
                         ["ln_azLz", "az"])
        az0 = max(lin["az"], 1.0)
        p0 = {"Lz": math.exp(lin["ln_azLz"]) / az0, "az": az0}
        fit = fit_model(lambda p, z=z: onset_current_model(p, z, m=m, g=g, factor=factor), I,
                        p0, bounds={"Lz": (0, np.inf), "az": (0, np.inf)}, level=level)
        az = fit["az"]
    return ForceFit(fit=fit, onsets=onsets, used=used, m=m, g=g, factor=factor, method=method)


@dataclass(frozen=True)
class ForceLawCheck:
    """Which factor of eq. (37) makes the onset data agree with levitated operating points.

    Both experiments are the force balance ``F(z, I) = m g``. With the model's force
    ``1/2 dL/dz I^2`` and the onset conversion ``dL/dz = -kappa m g / I_onset^2`` the model
    predicts the holding current ``I_onset(z) sqrt(2 / kappa)``: kappa = 2 (the report's
    eq. 37) predicts the onset current itself, kappa = 1 (the authors' script) 41 % more. The
    measured ratio ``rho = I_op / I_onset(z_op)`` estimates ``kappa = 2 / rho^2``; the verdict is
    the candidate whose predicted holding currents have the smaller RMS relative error against
    the measured ones.

    Attributes
    ----------
    ratio, ratio_ci : float, tuple
        Mean of ``I_op / I_onset(z_op)`` over the operating points and its confidence interval
        (spread of the points and uncertainty of the onset curve).
    kappa, kappa_ci : float, tuple
        The factor the data support, ``2 / rho^2``.
    rms_error : dict[float, float]
        For each candidate, RMS of ``(I_predicted - I_op) / I_op``.
    verdict : float
        The candidate with the smallest ``rms_error``.
    z_offset : float
        Position offset [m] between the two experiments that would explain ``rho`` alone,
        ``2 ln(rho) / az``.
    z, I_op, I_onset : np.ndarray
        The operating points compared and the onset curve there.
    """

    ratio: float
    ratio_ci: tuple[float, float]
    kappa: float
    kappa_ci: tuple[float, float]
    rms_error: dict
    verdict: float
    z_offset: float
    z: np.ndarray
    I_op: np.ndarray
    I_onset: np.ndarray
    level: float

    @staticmethod
    def predicted_ratio(kappa: float) -> float:
        """Ratio ``I_op / I_onset`` that a factor ``kappa`` predicts: ``sqrt(2 / kappa)``."""
        return math.sqrt(2.0 / kappa)

    def as_dict(self) -> dict:
        return {"ratio": self.ratio, "ratio_ci": list(self.ratio_ci), "kappa": self.kappa,
                "kappa_ci": list(self.kappa_ci), "verdict": self.verdict,
                "rms_relative_error": {str(k): v for k, v in self.rms_error.items()},
                "z_offset": self.z_offset, "level": self.level, "n_points": int(self.z.size),
                "predicted_ratio": {str(c): self.predicted_ratio(c) for c in self.rms_error}}


def check_force_law(force: ForceFit, z_op, I_op, *, level: float = 0.95,
                    candidates: tuple[float, ...] = (2.0, 1.0)) -> ForceLawCheck:
    """Compare levitated operating points ``(z_op, I_op)`` with the onset currents of ``force``.

    Only operating points inside the height range of the onsets are used (the onset curve is
    interpolated, not extrapolated).
    """
    z_op = np.asarray(z_op, dtype=float).ravel()
    I_op = np.asarray(I_op, dtype=float).ravel()
    lo, hi = force.z_range
    inside = (z_op >= lo) & (z_op <= hi)
    if inside.sum() < 2:
        raise DataFormatError(
            f"need at least 2 operating points within the onset heights "
            f"[{lo * 1e3:.3g}, {hi * 1e3:.3g}] mm, got {int(inside.sum())}"
        )
    z, Iop = z_op[inside], I_op[inside]
    Ion = force.onset_current(z)
    rho = Iop / Ion
    n = rho.size
    mean = float(rho.mean())
    var_points = float(rho.var(ddof=1)) / n
    # uncertainty of the onset curve at the mean height, relative, carried into the ratio
    zc = float(z.mean())
    rel = float(force.onset_current_stderr(zc)[0] / force.onset_current(zc)[()])
    var = var_points + (mean * rel) ** 2
    tq = float(stats.t.ppf(0.5 + level / 2.0, max(n - 1, 1)))
    half = tq * math.sqrt(var)
    r_lo, r_hi = mean - half, mean + half
    kappa = 2.0 / mean**2
    k_ci = (2.0 / r_hi**2, 2.0 / max(r_lo, 1e-12) ** 2)
    rms = {float(c): float(np.sqrt(np.mean((Ion * math.sqrt(2.0 / c) / Iop - 1.0) ** 2)))
           for c in candidates}
    verdict = min(rms, key=rms.get)
    return ForceLawCheck(ratio=mean, ratio_ci=(r_lo, r_hi), kappa=kappa, kappa_ci=k_ci,
                         rms_error=rms, verdict=float(verdict),
                         z_offset=2.0 * math.log(mean) / force.az, z=z, I_op=Iop, I_onset=Ion,
                         level=level)
