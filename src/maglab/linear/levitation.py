"""Levitation region and maximum levitation distance (seed 001 section 5.3, Fig. 15).

For a single-axis levitator the ball can be held at ``z`` when the steady current that
balances gravity there lies within what the actuator can deliver. The region is the set of
such positions; its far end is the maximum levitation distance (seed 001: 22.97 mm at the
full-duty current 2.66 A).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from maglab.errors import ParameterError
from maglab.plants.base import Levitator

__all__ = ["LevitationRegion", "levitation_region", "max_levitation_distance"]


@dataclass(frozen=True, eq=False)
class LevitationRegion:
    """Holding current over positions and the feasible interval.

    Attributes
    ----------
    positions : np.ndarray
        Grid of positions [m], shape ``(N,)``.
    holding_current : np.ndarray
        Current that balances gravity at each position [A], shape ``(N,)``.
    current_limits : tuple[float, float]
        Steady current range of the actuator [A].
    feasible : np.ndarray
        Boolean mask, shape ``(N,)``.
    z_min, z_max : float
        Ends of the feasible interval [m].
    current_at_z_max : float
        Holding current at ``z_max`` [A] (the actuator's maximum when ``z_max`` is limited by
        current rather than by the travel).
    """

    positions: np.ndarray
    holding_current: np.ndarray
    current_limits: tuple[float, float]
    feasible: np.ndarray
    z_min: float
    z_max: float
    current_at_z_max: float


def _check(plant) -> None:
    if not isinstance(plant, Levitator):
        raise ParameterError(
            f"{plant.name}: the levitation region is defined for single-axis levitators "
            "(plants with holding_current and current_limits)"
        )


def max_levitation_distance(plant) -> tuple[float, float]:
    """``(z_max, I)``: the farthest position the actuator can hold, and the current there."""
    _check(plant)
    z_lo, z_hi = _feasible_interval(plant)
    return z_hi, float(plant.holding_current(z_hi))


def _feasible_interval(plant) -> tuple[float, float]:
    if hasattr(plant, "feasible_positions"):
        return plant.feasible_positions()
    lo, hi = plant.position_bounds
    from scipy.optimize import brentq

    i_lo, i_hi = plant.current_limits
    eps = 1e-9 * (hi - lo)
    lo_eval = lo + eps if not np.isfinite(plant.holding_current(lo)) or lo == 0 else lo

    def excess(z, limit):
        return float(plant.holding_current(z)) - limit

    z_lo = lo if excess(lo_eval, i_lo) >= 0 else brentq(excess, lo_eval, hi, args=(i_lo,))
    z_hi = hi if excess(hi, i_hi) <= 0 else brentq(excess, lo_eval, hi, args=(i_hi,), xtol=1e-13)
    return z_lo, z_hi


def levitation_region(plant, positions=None, *, points: int = 400) -> LevitationRegion:
    """The levitation region of ``plant`` on ``positions`` [m] (default: the whole travel)."""
    _check(plant)
    lo, hi = plant.position_bounds
    z = np.linspace(lo, hi, points) if positions is None else np.asarray(positions, dtype=float)
    current = np.asarray(plant.holding_current(z), dtype=float)
    i_lo, i_hi = plant.current_limits
    feasible = (current >= i_lo) & (current <= i_hi) & (z >= lo) & (z <= hi)
    z_min, z_max = _feasible_interval(plant)
    return LevitationRegion(
        positions=z,
        holding_current=current,
        current_limits=(i_lo, i_hi),
        feasible=feasible,
        z_min=z_min,
        z_max=z_max,
        current_at_z_max=float(plant.holding_current(z_max)),
    )
