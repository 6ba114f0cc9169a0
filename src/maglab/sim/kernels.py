"""The simulator's view of the compiled plant kernels (:mod:`maglab.plants.compiled`).

``plant_kind``/``plant_theta`` select the compiled right-hand side of a built-in plant and its
parameter vector; plants without one run through :func:`python_rhs` (their own ``f``).
"""

from __future__ import annotations

import numpy as np

from maglab.plants.compiled import kernel_spec

__all__ = ["plant_kind", "plant_theta", "python_rhs", "mechanics", "has_kernel"]


def mechanics(plant) -> tuple[int, int, float]:
    """``(position index, velocity index, mass [kg])`` of a single-axis levitator."""
    p = plant.position_index
    mass = getattr(plant.params, "m", None) or plant.params.M
    return p, p + 1, float(mass)


def plant_kind(plant) -> int | None:
    """The compiled kernel code of ``plant``, or None when it has none."""
    spec = kernel_spec(plant)
    return None if spec is None else spec[0]


def plant_theta(plant) -> np.ndarray | None:
    """The parameter vector of the compiled kernel of ``plant``, or None."""
    spec = kernel_spec(plant)
    return None if spec is None else spec[1]


def has_kernel(plant) -> bool:
    return kernel_spec(plant) is not None


def python_rhs(plant):
    """A kernel-compatible wrapper around ``plant.f`` (slow path): ``rhs(x, u, dv, out)``."""
    _, iv, _ = mechanics(plant)

    def f(x, u, dv, out):
        out[:] = plant.f(x, u)
        out[iv] += dv

    return f
