"""Procedure 1: the position sensor's static characteristic and its inverse.

Seed 000 section 4.2 (AGH thesis): the sensor voltage ``ux = g(x)`` is measured at known
positions and approximated by a polynomial (Table 4.1 prints four powers of x in mm, the text
says "fifth order"; the degree is an option here). Its inverse ``x = h(ux)`` is wanted so that
the position can be read directly. The thesis's own inverse family, eq. (4.3), is unreadable in
the extraction and its printed coefficients do not invert the forward polynomial (see
``maglab.plants.agh``), so maglab offers the two inverses that can be checked: a least-squares
polynomial in the voltage (the family the thesis found wanting) and the exact numerical
inverse of the forward polynomial on the fitted range.

Seed 001 section 4.2.1 (Inteco report): the same measurement with a caliper,
``sensor/sensor_data.mat``, and the manufacturer's calibration ``mls2em_usb2_sensor.mat``. The
infrared sensor saturates beyond about 20 mm; the flat tail is detected and left out of the
fit (``flat`` option).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.polynomial import polynomial as P

from maglab.errors import DataFormatError, ParameterError
from maglab.ident.data import SensorCalibration
from maglab.ident.fit import FitResult, fit_linear

__all__ = ["SensorFit", "fit_sensor", "saturated_tail", "calibration_offset"]


def saturated_tail(distance, voltage, *, flat: float = 0.25) -> int:
    """Number of trailing calibration points in the sensor's saturation.

    A point is in the saturated tail when the slope ``|dV/dz|`` from it to every later point
    is below ``flat`` times the median slope of the whole characteristic.
    """
    d = np.asarray(distance, dtype=float)
    v = np.asarray(voltage, dtype=float)
    slope = np.abs(np.diff(v) / np.diff(d))
    ref = float(np.median(slope))
    n = 0
    for s in slope[::-1]:
        if s < flat * ref:
            n += 1
        else:
            break
    return n


@dataclass(frozen=True)
class SensorFit:
    """Fitted sensor characteristic and inverse.

    Attributes
    ----------
    forward : FitResult
        ``V = sum_k c_k (z / unit)^k``; parameters ``c0 .. cK`` [V per unit^k].
    inverse : FitResult
        ``z / unit = sum_k b_k V^k``; parameters ``b0 .. bM`` [unit per V^k].
    unit : float
        Position unit of the polynomials [m] (1e-3: millimetres, as in Table 4.1).
    z_range : tuple[float, float]
        Positions covered by the fit [m].
    excluded : int
        Calibration points left out as saturated.
    source : str
        Calibration file.
    """

    forward: FitResult
    inverse: FitResult
    unit: float
    z_range: tuple[float, float]
    excluded: int
    source: str
    distance: np.ndarray
    voltage: np.ndarray

    @property
    def coefficients(self) -> tuple[float, ...]:
        """Forward polynomial coefficients, ascending powers of ``z / unit``."""
        return tuple(float(c) for c in self.forward.values)

    @property
    def inverse_coefficients(self) -> tuple[float, ...]:
        return tuple(float(c) for c in self.inverse.values)

    def voltage_at(self, z) -> np.ndarray:
        """Forward characteristic: sensor voltage [V] at position ``z`` [m]."""
        return P.polyval(np.asarray(z, dtype=float) / self.unit, self.forward.values)

    def position(self, v) -> np.ndarray:
        """Polynomial inverse: position [m] at voltage ``v`` [V]."""
        return P.polyval(np.asarray(v, dtype=float), self.inverse.values) * self.unit

    def position_exact(self, v) -> np.ndarray:
        """Numerical inverse of the forward polynomial on :attr:`z_range` [m] (clipped)."""
        lo, hi = self.z_range
        grid = np.linspace(lo, hi, 4097)
        vg = self.voltage_at(grid)
        dv = np.diff(vg)
        if not (np.all(dv > 0) or np.all(dv < 0)):
            raise ParameterError(
                "the fitted forward polynomial is not monotone on "
                f"[{lo * 1e3:.3g}, {hi * 1e3:.3g}] mm; lower the degree"
            )
        order = np.argsort(vg)
        x = np.interp(np.asarray(v, dtype=float), vg[order], grid[order])
        deriv = P.polyder(self.forward.values)
        for _ in range(3):  # Newton refinement on the polynomial itself
            s = x / self.unit
            slope = P.polyval(s, deriv) / self.unit
            x = np.clip(x - (P.polyval(s, self.forward.values) - v) / slope, lo, hi)
        return x

    @property
    def inverse_error(self) -> float:
        """Largest position error [m] of the polynomial inverse on the calibration points."""
        return float(np.max(np.abs(self.position(self.voltage) - self.distance)))

    def as_dict(self) -> dict:
        return {
            "source": self.source,
            "unit_m": self.unit,
            "z_range_m": list(self.z_range),
            "excluded_saturated_points": self.excluded,
            "forward": self.forward.as_dict(),
            "inverse": self.inverse.as_dict(),
            "inverse_max_error_m": self.inverse_error,
        }


def fit_sensor(
    calibration: SensorCalibration,
    *,
    degree: int = 5,
    inverse_degree: int = 7,
    unit: float = 1e-3,
    z_max: float | None = None,
    flat: float = 0.25,
    level: float = 0.95,
) -> SensorFit:
    """Fit the sensor characteristic ``V(z)`` and a polynomial inverse ``z(V)``.

    Parameters
    ----------
    calibration : SensorCalibration
        Known positions and the voltages read there.
    degree, inverse_degree : int
        Polynomial degrees of the forward and inverse maps. The thesis's text says "fifth
        order" (its Table 4.1 prints degree 4); on the Inteco calibration degree 5 leaves
        0.05 V rms and a degree-7 inverse is within 0.15 mm.
    unit : float
        Position unit of the polynomial argument [m]; 1e-3 gives Table 4.1's mm form.
    z_max : float, optional
        Largest position used [m]. By default the saturated tail is found with
        :func:`saturated_tail` and dropped.
    """
    for name, deg in (("degree", degree), ("inverse_degree", inverse_degree)):
        if not (isinstance(deg, int) and 1 <= deg <= 9):
            raise ParameterError(f"{name} must be an integer in 1..9, got {deg!r}")
    d, v = calibration.distance, calibration.voltage
    if z_max is None:
        excluded = saturated_tail(d, v, flat=flat)
        keep = np.arange(d.size) < d.size - excluded
    else:
        keep = d <= z_max
        excluded = int(d.size - keep.sum())
    d, v = d[keep], v[keep]
    need = max(degree, inverse_degree) + 2
    if d.size < need:
        raise DataFormatError(
            f"{calibration.source}: {d.size} usable calibration points; degree "
            f"{max(degree, inverse_degree)} needs at least {need}"
        )
    s = d / unit
    forward = fit_linear(np.vander(s, degree + 1, increasing=True), v,
                         [f"c{k}" for k in range(degree + 1)], level=level)
    inverse = fit_linear(np.vander(v, inverse_degree + 1, increasing=True), s,
                         [f"b{k}" for k in range(inverse_degree + 1)], level=level)
    return SensorFit(forward=forward, inverse=inverse, unit=unit,
                     z_range=(float(d.min()), float(d.max())), excluded=excluded,
                     source=calibration.source, distance=d, voltage=v)


def calibration_offset(fit: SensorFit, other: SensorCalibration) -> np.ndarray:
    """Position error [m] of another calibration against ``fit``: ``fit.position_exact(V) - z``
    at each of the other calibration's points whose voltage lies inside the fitted range."""
    vr = fit.voltage_at(np.array(fit.z_range))
    inside = (other.voltage >= vr.min()) & (other.voltage <= vr.max())
    return fit.position_exact(other.voltage[inside]) - other.distance[inside]
