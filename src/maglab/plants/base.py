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

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from maglab.errors import ParameterError
from maglab.validation import check_record, real, real_array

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

    Returns ``(x, u)`` with shapes ``(..., n)`` and ``(..., m)``. Raises
    :class:`ParameterError` naming the plant and the expected sizes when the trailing
    dimensions are wrong or the entries are not real numbers.
    """
    n, m = len(plant.states), len(plant.inputs)
    if (type(x) is np.ndarray and type(u) is np.ndarray and x.shape == (n,)
            and u.shape == (m,) and x.dtype == np.float64 and u.dtype == np.float64):
        # one state and one input, as the simulator's Python loop passes them every sample:
        # nothing to check or broadcast; read-only views, as broadcast_to gives (3 us
        # instead of 25 us a call)
        x, u = x.view(), u.view()
        x.flags.writeable = u.flags.writeable = False
        return x, u
    x = real_array(x, who=f"{plant.name}:", name="state", finite=False, copy=False)
    u = real_array(u, who=f"{plant.name}:", name="input", finite=False, copy=False)
    if x.ndim == 0 or x.shape[-1] != n:
        raise ParameterError(
            f"{plant.name}: state must have trailing size {n} "
            f"({', '.join(s.name for s in plant.states)}), got shape {x.shape}"
        )
    if u.ndim == 0 and m == 1:
        u = u.reshape(1)
    if u.ndim == 0 or u.shape[-1] != m:
        raise ParameterError(
            f"{plant.name}: input must have trailing size {m} "
            f"({', '.join(s.name for s in plant.inputs)}), got shape {u.shape}"
        )
    try:
        batch = np.broadcast_shapes(x.shape[:-1], u.shape[:-1])
    except ValueError:
        raise ParameterError(f"{plant.name}: state batch {x.shape[:-1]} and input batch "
                             f"{u.shape[:-1]} do not broadcast") from None
    return np.broadcast_to(x, batch + (n,)), np.broadcast_to(u, batch + (m,))


def check_finite(owner: str, name: str, value: float) -> None:
    """Raise :class:`ParameterError` unless ``value`` is a finite real number (not a bool)."""
    real(value, who=owner, name=name)


def check_positive(owner: str, name: str, value: float, *, allow_zero: bool = False) -> None:
    """Raise :class:`ParameterError` unless ``value`` is finite and > 0 (or >= 0)."""
    real(value, who=owner, name=name, positive=not allow_zero, nonnegative=allow_zero)


def check_params(obj, *, positive=(), nonnegative=(), finite=()) -> None:
    """Validate the fields of a parameter dataclass by their annotations
    (:func:`maglab.validation.check_record`: every ``float`` a finite real number, ``int`` an
    integer, ``bool`` a bool; never a string, ``None`` or a bool where a number belongs)."""
    check_record(obj, positive=positive, nonnegative=nonnegative)


def position_target(name: str, value, position) -> float:
    """Accept an equilibrium target under its state name or under the generic ``position``
    (a finite real number [m])."""
    if value is None and position is None:
        raise ParameterError(f"equilibrium needs the position target {name!r} (or 'position')")
    if value is not None and position is not None and value != position:
        raise ParameterError(f"equilibrium: give either {name!r} or 'position', not both")
    return real(value if value is not None else position, who="equilibrium",
                name=name if value is not None else "position")
