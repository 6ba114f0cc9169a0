"""The plant protocol: what every rig model provides.

A plant is pure physics: a frozen object with no state and no randomness. Its vector field
``f(x, u)`` and output map ``h(x, u)`` are vectorised over a leading batch axis: a state is
``(n,)`` and a batch of states ``(N, n)``; inputs likewise ``(m,)`` or ``(N, m)``. All values
are SI.

Single-axis levitators (a ball under a coil) also implement :class:`Levitator`: the position
state, the current that holds the ball at a given position and the current the actuator can
deliver. The linear layer builds operating points and the levitation region from those.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Protocol, runtime_checkable

import numpy as np

from maglab.errors import ParameterError

__all__ = [
    "Signal",
    "Plant",
    "Levitator",
    "as_state_input",
    "check_positive",
    "check_finite",
    "check_params",
    "position_target",
]


@dataclass(frozen=True)
class Signal:
    """A named signal (state, input or output) with its SI unit and a one-line meaning."""

    name: str
    unit: str
    description: str


@runtime_checkable
class Plant(Protocol):
    """What every plant provides (see ``ARCHITECTURE.md``, layer ``plants``).

    Attributes
    ----------
    name : str
        Short identifier, e.g. ``"inteco"``.
    states, inputs, outputs : tuple[Signal, ...]
        Documented signals, in vector order. ``outputs`` lists everything the rig measures.
    default_outputs : tuple[str, ...]
        The outputs used by default for analysis and design (the controlled position).
    input_bounds : tuple[np.ndarray, np.ndarray]
        Lower and upper bounds of each input, shape ``(m,)`` each.
    """

    name: str
    states: tuple[Signal, ...]
    inputs: tuple[Signal, ...]
    outputs: tuple[Signal, ...]
    default_outputs: tuple[str, ...]

    @property
    def input_bounds(self) -> tuple[np.ndarray, np.ndarray]: ...

    def f(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """State derivative, shape of ``x``."""
        ...

    def h(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Measured outputs, shape ``(..., p)``."""
        ...

    def jacobians(self, x: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Analytic ``(df/dx, df/du)``, shapes ``(..., n, n)`` and ``(..., n, m)``."""
        ...

    def output_jacobians(self, x: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Analytic ``(dh/dx, dh/du)``, shapes ``(..., p, n)`` and ``(..., p, m)``."""
        ...

    def equilibrium(self, **targets: float) -> tuple[np.ndarray, np.ndarray]:
        """State and input ``(x, u)`` of the equilibrium defined by ``targets``."""
        ...


@runtime_checkable
class Levitator(Protocol):
    """A single-axis levitator: a body held at a position by one coil current.

    Attributes
    ----------
    position_index : int
        Index of the position in the state vector.
    current_index : int
        Index of the holding coil current in the state vector.
    position_bounds : tuple[float, float]
        Physical travel of the position [m] (coil face to floor or platform).
    """

    position_index: int
    current_index: int

    @property
    def position_bounds(self) -> tuple[float, float]: ...

    @property
    def current_limits(self) -> tuple[float, float]:
        """Smallest and largest steady current the actuator can hold [A]."""
        ...

    def holding_current(self, position: np.ndarray | float) -> np.ndarray:
        """Steady current that balances gravity at ``position`` [A], vectorised."""
        ...


def as_state_input(plant, x, u) -> tuple[np.ndarray, np.ndarray]:
    """Check and broadcast a state and an input to float arrays of matching batch shape.

    Returns ``(x, u)`` with shapes ``(..., n)`` and ``(..., m)``. Raises ``ValueError`` naming
    the plant and the expected sizes when the trailing dimensions are wrong.
    """
    x = np.asarray(x, dtype=float)
    u = np.asarray(u, dtype=float)
    n, m = len(plant.states), len(plant.inputs)
    if x.ndim == 0 or x.shape[-1] != n:
        raise ValueError(
            f"{plant.name}: state must have trailing size {n} "
            f"({', '.join(s.name for s in plant.states)}), got shape {x.shape}"
        )
    if u.ndim == 0 and m == 1:
        u = u.reshape(1)
    if u.ndim == 0 or u.shape[-1] != m:
        raise ValueError(
            f"{plant.name}: input must have trailing size {m} "
            f"({', '.join(s.name for s in plant.inputs)}), got shape {u.shape}"
        )
    batch = np.broadcast_shapes(x.shape[:-1], u.shape[:-1])
    return np.broadcast_to(x, batch + (n,)), np.broadcast_to(u, batch + (m,))


def check_finite(owner: str, name: str, value: float) -> None:
    """Raise :class:`ParameterError` unless ``value`` is a finite real number."""
    if not isinstance(value, int | float | np.floating | np.integer) or not math.isfinite(value):
        raise ParameterError(f"{owner}.{name} must be a finite number, got {value!r}")


def check_positive(owner: str, name: str, value: float, *, allow_zero: bool = False) -> None:
    """Raise :class:`ParameterError` unless ``value`` is finite and > 0 (or >= 0)."""
    check_finite(owner, name, value)
    if value < 0 or (value == 0 and not allow_zero):
        bound = ">= 0" if allow_zero else "> 0"
        raise ParameterError(f"{owner}.{name} must be {bound}, got {value!r}")


def check_params(obj, *, positive=(), nonnegative=(), finite=()) -> None:
    """Validate the named fields of a parameter dataclass (all fields must be finite)."""
    owner = type(obj).__name__
    for fld in fields(obj):
        value = getattr(obj, fld.name)
        if value is None or isinstance(value, tuple | str | bool):
            continue  # optional or non-numeric fields are checked by their owner
        if fld.name in positive:
            check_positive(owner, fld.name, value)
        elif fld.name in nonnegative:
            check_positive(owner, fld.name, value, allow_zero=True)
        else:
            check_finite(owner, fld.name, value)


def position_target(name: str, value, position) -> float:
    """Accept an equilibrium target under its state name or under the generic ``position``."""
    if value is None and position is None:
        raise TypeError(f"equilibrium needs the position target {name!r} (or 'position')")
    if value is not None and position is not None and value != position:
        raise TypeError(f"give either {name!r} or 'position', not both")
    return float(value if value is not None else position)
