"""Actuator and disturbance models applied between the controller and the plant.

The PWM dead zone of the Inteco rig and the current loop of the AGH rig are part of the plant
physics (``maglab.plants``); here are what sits around them: saturation, quantization of the
command (a 12-bit D/A converter, say) and disturbances as signals.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from maglab.errors import ParameterError
from maglab.plants.registry import find_family
from maglab.sim.run_cache import memo

__all__ = ["Actuator", "Disturbance", "default_actuator"]


@dataclass(frozen=True)
class Actuator:
    """Saturation to ``[u_min, u_max]`` and optional quantization of each input.

    Attributes
    ----------
    u_min, u_max : np.ndarray
        Bounds ``(m,)``, SI input units.
    quantum : float | None
        Command resolution (e.g. 10 V / 4096 for a 12-bit D/A), ``None`` for none.
    """

    u_min: np.ndarray
    u_max: np.ndarray
    quantum: float | None = None

    def __post_init__(self) -> None:
        lo = np.asarray(self.u_min, dtype=float).ravel()
        hi = np.asarray(self.u_max, dtype=float).ravel()
        if lo.shape != hi.shape or np.any(lo > hi):
            raise ParameterError(f"Actuator bounds must satisfy u_min <= u_max, got {lo}, {hi}")
        object.__setattr__(self, "u_min", lo)
        object.__setattr__(self, "u_max", hi)

    def apply(self, u: np.ndarray) -> np.ndarray:
        u = np.asarray(u, dtype=float)
        if self.quantum is not None:
            u = np.round(u / self.quantum) * self.quantum
        return np.clip(u, self.u_min, self.u_max)

    def saturated(self, u: np.ndarray, *, tol: float = 1e-12) -> np.ndarray:
        """Which entries of an applied input sit at a bound."""
        u = np.asarray(u, dtype=float)
        return (u <= self.u_min + tol) | (u >= self.u_max - tol)


def default_actuator(plant) -> Actuator:
    """Saturation to the plant's input bounds and the D/A converter of its family record
    (:attr:`maglab.plants.family.PlantFamily.actuator`; none for a family without one or a
    plant of no registered family)."""
    def compute():
        lo, hi = plant.input_bounds
        family = find_family(plant)
        quantum = None if family is None else family.default_actuator(plant).quantum
        actuator = Actuator(np.array(lo, dtype=float), np.array(hi, dtype=float),
                            quantum=quantum)
        actuator.u_min.setflags(write=False)  # shared by every run of the plant
        actuator.u_max.setflags(write=False)
        return actuator

    return memo(_DEFAULTS, plant, compute, same=(plant,))  # a frozen record of a frozen plant


_DEFAULTS: dict = {}


@dataclass(frozen=True)
class Disturbance:
    """A disturbance signal ``signal(t)`` acting on the plant.

    ``kind="force"``: a force [N] on the ball, positive downwards (seed 000's z1, eq. 3.8);
    ``kind="input"``: added to input ``index`` in its own unit (seed 000's z2, a voltage in the
    current loop, eq. 3.9; for the Inteco rig a duty-cycle offset).
    """

    kind: str
    signal: Callable[[float], float]
    index: int = 0

    def __post_init__(self) -> None:
        if self.kind not in ("force", "input"):
            raise ParameterError(f"Disturbance.kind must be 'force' or 'input', got {self.kind!r}")
