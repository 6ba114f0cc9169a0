"""Compiled right-hand side and Jacobian of the AGH rig (seed 000 eqs 3.7-3.9).

Scalar transcriptions of ``AghPlant.f`` / ``jacobians`` for numba, reading the named parameter
vector :data:`maglab.plants.agh.AGH_THETA`; checked against the numpy methods in
``tests/test_plant_kernels.py``.
"""

from __future__ import annotations

from collections import namedtuple

from numba import njit
from numba.extending import overload

import maglab._numba_cache  # noqa: F401  (the cache folder, before any cached function)
from maglab.plants import kernel_api
from maglab.plants.agh import AGH_THETA

__all__ = ["AghKind", "kernel_spec"]

#: The AGH kind (one model; ``variant`` is unused).
AghKind = namedtuple("AghKind", ["variant"])

_M, _T, _K, _UC, _LC, _A, _B, _G, _TDOWN = AGH_THETA.index("m", "T", "k", "uc", "Lc", "a", "b",
                                                          "g", "T_down")


def kernel_spec(plant):
    """``(AghKind, theta)`` of an :class:`~maglab.plants.agh.AghPlant`; ``None`` for a plant
    with another inductance law than the hyperbolic one (this kernel has only eq. 4.10's
    law; such a plant runs in the Python loop, never on the wrong physics) or another
    sensor characteristic than Table 4.1's."""
    params = plant.params
    if getattr(params, "inductance_law", None) is not None:
        return None
    return AghKind(0), AGH_THETA.values(params)


@njit(inline="always", error_model="numpy")
def _time_constant(T_rise, T_fall, k, uc, x3, u):
    """The coil's time constant: the slower one while the current falls (Figs 3.3-3.4)."""
    return T_fall if k * (u + uc) < x3 else T_rise


@njit(inline="always", error_model="numpy")
def _f(th, x, u):
    """Seed 000 eqs (3.7)-(3.9): the derivative of ``x`` under ``u`` (tuples of floats)."""
    m, k, uc, Lc, a, b = th[_M], th[_K], th[_UC], th[_LC], th[_A], th[_B]
    x1, x2, x3, u0 = x[0], x[1], x[2], u[0]
    T = _time_constant(th[_T], th[_TDOWN], k, uc, x3, u0)
    den = a * x1 + b
    dL = -Lc * a / (den * den)
    return x2, th[_G] + dL * x3 * x3 / (2.0 * m), (-x3 + k * (u0 + uc)) / T


kernel_api.register_rhs(AghKind, _f, theta_size=AGH_THETA.size, states=3, inputs=1)


@overload(kernel_api.lane_jacobian, jit_options={"error_model": "numpy"})
def _lane_jacobian(kind, th, x, u, A):
    if not kernel_api.is_kind(kind, AghKind):
        return None

    def impl(kind, th, x, u, A):
        m, Lc, a, b = th[_M], th[_LC], th[_A], th[_B]
        T = _time_constant(th[_T], th[_TDOWN], th[_K], th[_UC], x[2], u[0])
        den = a * x[0] + b
        A[:, :] = 0.0
        A[0, 1] = 1.0
        A[1, 0] = Lc * a * a / (den * den * den) * x[2] * x[2] / m
        A[1, 2] = -Lc * a / (den * den) * x[2] / m
        A[2, 2] = -1.0 / T

    return impl
