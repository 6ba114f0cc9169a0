"""The estimator protocol (``ARCHITECTURE.md``, layer ``estimation``).

A runtime estimator has a sampling period ``Ts`` [s], ``reset(x0, P0=None)`` with ``x0`` the
absolute initial state, and ``update(y, u_prev) -> x_hat``: the absolute state estimate
``(n,)`` after using the measurement ``y (p,)`` (position first) and the input ``u_prev (m,)``
applied over the previous sample. Signals are SI and absolute; linear estimators subtract
their design model's operating point internally.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

__all__ = ["Estimator"]


@runtime_checkable
class Estimator(Protocol):
    """What every estimator provides (see the module docstring)."""

    Ts: float
    n_states: int
    n_outputs: int
    state_names: tuple[str, ...]
    output_names: tuple[str, ...]

    def reset(self, x0, P0=None) -> None: ...

    def update(self, y, u_prev) -> np.ndarray: ...
