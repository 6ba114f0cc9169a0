"""Compiled right-hand side and Jacobian of the textbook levitator (seed 003 eqs 3, 8).

Scalar transcriptions of ``MannaPlant.f`` / ``jacobians`` for numba, reading the named
parameter vector :data:`maglab.plants.manna.MANNA_THETA`; checked against the numpy methods in
``tests/test_plant_kernels.py``. A division by zero (the ball at ``y = 0``) gives ``inf``
(numpy's error model) and the simulator ends the run as "diverged".
"""

from __future__ import annotations

from collections import namedtuple

from numba import njit
from numba.extending import overload

import maglab._numba_cache  # noqa: F401  (the cache folder, before any cached function)
from maglab.plants import kernel_api
from maglab.plants.manna import MANNA_THETA

__all__ = ["MannaKind", "kernel_spec"]

#: The Manna kind (one model; ``variant`` is unused).
MannaKind = namedtuple("MannaKind", ["variant"])

_R, _L, _M, _G, _K = MANNA_THETA.index("R", "L", "M", "g", "K")


def kernel_spec(plant):
    """``(MannaKind, theta)`` of a :class:`~maglab.plants.manna.MannaPlant`."""
    return MannaKind(0), MANNA_THETA.values(plant.params)


@njit(inline="always", error_model="numpy")
def _f(th, x, u):
    """Seed 003 eq. (3), force constant kf (1 in the seed): the derivative (float tuples)."""
    R, L, M, g, kf = th[_R], th[_L], th[_M], th[_G], th[_K]
    i, y = x[0], x[1]
    return (u[0] - R * i) / L, x[2], g - kf * i * i / (M * y)


kernel_api.register_rhs(MannaKind, _f, theta_size=MANNA_THETA.size, states=3, inputs=1)


@overload(kernel_api.lane_jacobian, jit_options={"error_model": "numpy"})
def _lane_jacobian(kind, th, x, u, A):
    if not kernel_api.is_kind(kind, MannaKind):
        return None

    def impl(kind, th, x, u, A):
        R, L, M, kf = th[_R], th[_L], th[_M], th[_K]
        i, y = x[0], x[1]
        A[:, :] = 0.0  # seed 003 eq. (8) at any state
        A[0, 0] = -R / L
        A[1, 2] = 1.0
        A[2, 0] = -2.0 * kf * i / (M * y)
        A[2, 1] = kf * i * i / (M * y * y)

    return impl
