"""Compiled right-hand side and Jacobian of the permanent-magnet levitator (MagnetoShield).

Scalar transcriptions of ``MagnetoShieldPlant.f`` / ``jacobians`` (the model of
:mod:`maglab.plants.magnetoshield`: the dipole force ``Km i / y^4``, the induced voltage
``Ke v / y^4``) for numba, reading the named parameter vector
:data:`maglab.plants.magnetoshield.MAGNETOSHIELD_THETA`; checked against the numpy methods in
``tests/test_plant_kernels.py``. ``y = 0`` gives ``inf`` (numpy's error model) and the
simulator ends the run as "diverged".
"""

from __future__ import annotations

from collections import namedtuple

from numba import njit
from numba.extending import overload

import maglab._numba_cache  # noqa: F401  (the cache folder, before any cached function)
from maglab.plants import kernel_api
from maglab.plants.magnetoshield import MAGNETOSHIELD_THETA

__all__ = ["MagnetoShieldKind", "kernel_spec"]

#: The MagnetoShield kind (one model; ``variant`` is unused).
MagnetoShieldKind = namedtuple("MagnetoShieldKind", ["variant"])

_M, _R, _L, _KM, _KE, _C, _G = MAGNETOSHIELD_THETA.index("m", "R", "L", "Km", "Ke", "C", "g")


def kernel_spec(plant):
    """``(MagnetoShieldKind, theta)`` of a
    :class:`~maglab.plants.magnetoshield.MagnetoShieldPlant`."""
    return MagnetoShieldKind(0), MAGNETOSHIELD_THETA.values(plant.params)


@njit(inline="always", error_model="numpy")
def _f(th, x, u):
    """The derivative of ``x`` under ``u`` (tuples of floats)."""
    m, R, L, Km, Ke, C, g = th[_M], th[_R], th[_L], th[_KM], th[_KE], th[_C], th[_G]
    y, v, i = x[0], x[1], x[2]
    y4 = y * y * y * y
    return (v,
            g - Km * i / (m * y4) - C * v,  # the dipole force, linear in the current
            (u[0] - R * i + Ke * v / y4) / L)  # the voltage the magnet's motion induces


kernel_api.register_rhs(MagnetoShieldKind, _f, theta_size=MAGNETOSHIELD_THETA.size, states=3,
                        inputs=1)


@overload(kernel_api.lane_jacobian, jit_options={"error_model": "numpy"})
def _lane_jacobian(kind, th, x, u, A):
    if not kernel_api.is_kind(kind, MagnetoShieldKind):
        return None

    def impl(kind, th, x, u, A):
        m, R, L, Km, Ke, C = th[_M], th[_R], th[_L], th[_KM], th[_KE], th[_C]
        y, v, i = x[0], x[1], x[2]
        y4 = y * y * y * y
        y5 = y4 * y
        A[:, :] = 0.0  # Linearization_Alternative.m at any state
        A[0, 1] = 1.0
        A[1, 0] = 4.0 * Km * i / (m * y5)
        A[1, 1] = -C
        A[1, 2] = -Km / (m * y4)
        A[2, 0] = -4.0 * Ke * v / (L * y5)
        A[2, 1] = Ke / (L * y4)
        A[2, 2] = -R / L

    return impl
