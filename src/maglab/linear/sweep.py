"""Eigenvalues and time constants versus operating point (seed 000 Figs 5.1-5.3)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from maglab.errors import InfeasibleOperatingPoint
from maglab.linear.linearize import linearize
from maglab.linear.operating_point import equilibrium

__all__ = ["OperatingPointSweep", "sweep_operating_points"]


@dataclass(frozen=True, eq=False)
class OperatingPointSweep:
    """Linearizations of a plant over a grid of positions.

    Attributes
    ----------
    positions : np.ndarray
        Positions [m], shape ``(N,)``; only the feasible ones are kept.
    poles : np.ndarray
        Continuous poles, shape ``(N, n)``, sorted by decreasing real part.
    unstable_time_constant : np.ndarray
        ``1 / s1`` of the unstable pole [s], shape ``(N,)`` (seed 000 Fig. 5.1).
    Ts : float | None
        Sampling period of ``discrete_poles`` [s].
    discrete_poles : np.ndarray | None
        ZOH poles ``exp(s Ts)``, shape ``(N, n)`` (seed 000 Fig. 5.3).
    """

    positions: np.ndarray
    poles: np.ndarray
    unstable_time_constant: np.ndarray
    Ts: float | None
    discrete_poles: np.ndarray | None


def sweep_operating_points(plant, positions, *, Ts: float | None = None) -> OperatingPointSweep:
    """Linearize ``plant`` at each feasible position in ``positions`` [m]."""
    kept, rows = [], []
    for z in np.asarray(positions, dtype=float):
        try:
            op = equilibrium(plant, position=float(z))
        except InfeasibleOperatingPoint:
            continue
        p = linearize(plant, op).poles()
        kept.append(z)
        rows.append(p[np.argsort(-p.real)])
    poles = np.array(rows)
    if poles.size == 0:
        raise InfeasibleOperatingPoint(f"{plant.name}: no feasible position in the sweep")
    s1 = poles[:, 0].real
    with np.errstate(divide="ignore"):
        tau = np.where(s1 > 0, 1.0 / s1, np.inf)
    disc = None if Ts is None else np.exp(poles * Ts)
    return OperatingPointSweep(np.array(kept), poles, tau, Ts, disc)
