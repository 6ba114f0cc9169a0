"""Procedure 6: re-identification from active levitation (seed 001 section 4.6, Table 5).

With the ball held by a controller at several heights, each steady state satisfies eq. (38),

    I_op = sqrt(-(2 m g + dL2/dz I2^2) / dL1/dz),   dL1/dz = -az Lz exp(-az z),
                                                     dL2/dz = +az Lz exp(-az (H - 2r - z)),

and the measured ``(z_op, I_op)`` pairs give ``Lz`` and ``az``. The authors read 12 operating
points by hand off two closed-loop runs (:data:`REPORT_OPERATING_POINTS`, from their script)
and fitted the simplified form without the lower coil; that reproduces Table 5 to 7 digits
(``m = 60.54 g``). :func:`extract_operating_points` finds the operating points automatically in
any closed-loop log: every plateau of constant reference longer than ``min_duration``, with the
first ``settle`` fraction dropped and only plateaus whose position is steady (standard
deviation below ``max_z_std``) kept. Over all the step and multi-step runs of the shared data
this gives 60-odd operating points and ``Lz``, ``az`` within 1 % of Table 5.

The lower-coil term is kept by default (``include_lower=True``; the lower coil sits at its idle
current, about 0.022 A, so it changes the result by less than 0.1 %).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from maglab.errors import DataFormatError
from maglab.ident.data import ExperimentData
from maglab.ident.fit import FitResult, fit_linear, fit_model
from maglab.plants.inteco import IntecoParams

__all__ = [
    "REPORT_OPERATING_POINTS",
    "OperatingPointSample",
    "LevitationFit",
    "extract_operating_points",
    "fit_levitation",
    "holding_current_model",
]

#: The operating points the authors read off the closed-loop runs ("PID_gain_scheduling - KF"
#: and "LQR_tracking - low_pass", multisteps_stairs) in their operating_point_analysis.m:
#: ``(z [m], I1 [A])``. Fitted with m = 60.54 g they give Table 5's ``az`` and ``Lz``.
REPORT_OPERATING_POINTS = (
    (9e-3, 8e-3, 9e-3, 10e-3, 10.98e-3, 12e-3, 9.8e-3, 8.97e-3, 9.77e-3, 10.61e-3, 11.46e-3,
     12.34e-3),
    (0.88, 0.805, 0.88, 0.96, 1.039, 1.12, 0.94, 0.87, 0.93, 0.998, 1.06, 1.135),
)


@dataclass(frozen=True)
class OperatingPointSample:
    """A steady operating point read from a closed-loop log.

    Attributes
    ----------
    source : str
        Log file.
    t0, t1 : float
        Time span averaged [s].
    reference : float
        Reference position during the plateau [m].
    z, z_std : float
        Mean and standard deviation of the measured position [m].
    I1, I1_std, I2 : float
        Mean and standard deviation of the upper-coil current, mean lower-coil current [A].
    n : int
        Samples averaged.
    """

    source: str
    t0: float
    t1: float
    reference: float
    z: float
    z_std: float
    I1: float
    I1_std: float
    I2: float
    n: int

    def as_dict(self) -> dict:
        return {k: getattr(self, k) for k in ("source", "t0", "t1", "reference", "z", "z_std",
                                              "I1", "I1_std", "I2", "n")}


def extract_operating_points(
    records: Iterable[ExperimentData],
    *,
    min_duration: float = 1.0,
    settle: float = 0.4,
    max_z_std: float = 0.1e-3,
) -> tuple[OperatingPointSample, ...]:
    """Steady operating points of closed-loop logs (signals ``r``, ``z``, ``I1``; ``I2`` if any).

    A plateau is a run of constant reference at least ``min_duration`` long; its first
    ``settle`` fraction is dropped and the rest averaged. Plateaus whose position standard
    deviation exceeds ``max_z_std`` [m] are not steady and are skipped.
    """
    out = []
    for rec in records:
        rec.require("r", "z", "I1")
        r, z, I1 = rec["r"], rec["z"], rec["I1"]
        I2 = rec["I2"] if "I2" in rec else np.zeros_like(I1)
        edges = np.concatenate([[0], np.flatnonzero(np.diff(r) != 0) + 1, [r.size]])
        for a, b in zip(edges[:-1], edges[1:], strict=True):
            if rec.time[b - 1] - rec.time[a] < min_duration:
                continue
            s = a + int(settle * (b - a))
            zz = z[s:b]
            if zz.std() > max_z_std:
                continue
            out.append(OperatingPointSample(
                source=rec.source, t0=float(rec.time[s]), t1=float(rec.time[b - 1]),
                reference=float(r[a]), z=float(zz.mean()), z_std=float(zz.std()),
                I1=float(I1[s:b].mean()), I1_std=float(I1[s:b].std()),
                I2=float(I2[s:b].mean()), n=int(b - s),
            ))
    return tuple(out)


def holding_current_model(p, z, I2, *, params: IntecoParams, include_lower: bool = True):
    """Eq. (38): steady upper-coil current [A] at ``z`` with the lower coil at ``I2``."""
    z = np.asarray(z, dtype=float)
    down = 2.0 * params.m * params.g
    if include_lower:
        down = down + p["az"] * p["Lz"] * np.exp(-p["az"] * (params.gap - z)) * np.asarray(I2) ** 2
    return np.sqrt(down / (p["az"] * p["Lz"] * np.exp(-p["az"] * z)))


@dataclass(frozen=True)
class LevitationFit:
    """``Lz`` and ``az`` from levitated operating points (Table 5).

    Attributes
    ----------
    fit : FitResult
        Parameters ``Lz`` [H] and ``az`` [1/m].
    z, I1, I2 : np.ndarray
        The operating points fitted.
    params : IntecoParams
        Mass, gravity and geometry used.
    """

    fit: FitResult
    z: np.ndarray
    I1: np.ndarray
    I2: np.ndarray
    params: IntecoParams
    include_lower: bool
    sources: tuple[str, ...] = ()

    @property
    def Lz(self) -> float:
        return self.fit["Lz"]

    @property
    def az(self) -> float:
        return self.fit["az"]

    def holding_current(self, z, I2=None) -> np.ndarray:
        I2 = self.params.idle_current if I2 is None else I2
        return holding_current_model(self.fit.params, z, I2, params=self.params,
                                     include_lower=self.include_lower)

    def as_dict(self) -> dict:
        return {"m": self.params.m, "include_lower": self.include_lower, "Lz": self.Lz,
                "az": self.az, "n_points": int(self.z.size), "files": sorted(set(self.sources)),
                "fit": self.fit.as_dict()}


def fit_levitation(
    points: Sequence[OperatingPointSample] | tuple,
    *,
    params: IntecoParams | None = None,
    include_lower: bool = True,
    level: float = 0.95,
) -> LevitationFit:
    """Fit eq. (38) to operating points (samples, or arrays ``(z, I1)`` / ``(z, I1, I2)``)."""
    p = params or IntecoParams()
    if isinstance(points, tuple) and points and not isinstance(points[0], OperatingPointSample):
        arrays = [np.asarray(a, dtype=float).ravel() for a in points]
        z, I1 = arrays[0], arrays[1]
        I2 = arrays[2] if len(arrays) > 2 else np.full_like(z, p.idle_current)
        sources: tuple[str, ...] = ()
    else:
        pts = list(points)
        if not pts:
            raise DataFormatError("no operating points to fit")
        z = np.array([q.z for q in pts])
        I1 = np.array([q.I1 for q in pts])
        I2 = np.array([q.I2 for q in pts])
        sources = tuple(q.source for q in pts)
    if z.size < 3:
        raise DataFormatError(f"need at least 3 operating points, got {z.size}")
    # start: ln(2 m g / I^2) = ln(az Lz) - az z
    lin = fit_linear(np.column_stack([np.ones_like(z), -z]), np.log(2 * p.m * p.g / I1**2),
                     ["ln_azLz", "az"])
    az0 = max(lin["az"], 1.0)
    p0 = {"Lz": math.exp(lin["ln_azLz"]) / az0, "az": az0}
    fit = fit_model(
        lambda q: holding_current_model(q, z, I2, params=p, include_lower=include_lower), I1, p0,
        bounds={"Lz": (0, np.inf), "az": (0, np.inf)}, level=level,
    )
    return LevitationFit(fit=fit, z=z, I1=I1, I2=I2, params=p, include_lower=include_lower,
                         sources=sources)
