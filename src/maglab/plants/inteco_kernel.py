"""Compiled right-hand side and Jacobian of the Inteco models (seed 001 eqs 10, 13, 14, 24, 25).

Scalar transcriptions of ``IntecoPlant.f`` / ``jacobians`` for numba, reading the named
parameter vector :data:`maglab.plants.inteco.INTECO_THETA` (the indices below come from it).
The kind :class:`IntecoKind` carries the model variant as runtime flags, so one compilation
serves the four models. ``tests/test_plant_kernels.py`` checks them against the numpy methods
on random states, inputs and parameter samples. The exp and atan of the right-hand side are
:mod:`maglab.vecmath`'s, so that a loop over lanes is SIMD code.
"""

from __future__ import annotations

import math
from collections import namedtuple

from numba import njit
from numba.extending import overload

import maglab._numba_cache  # noqa: F401  (the cache folder, before any cached function)
from maglab import vecmath
from maglab.plants import kernel_api
from maglab.plants.inteco import INTECO_THETA

__all__ = ["IntecoKind", "kernel_spec"]

#: The Inteco kind: ``full`` the Lagrangian model (eq. 10), ``double`` both coils actuated.
IntecoKind = namedtuple("IntecoKind", ["full", "double"])

(_M, _G, _AZ, _LZ, _L0, _LI, _AI, _BI, _R, _K, _C, _VMIN, _GAP, _UMIN, _IIDLE, _DRAG,
 _E1E2) = INTECO_THETA.index("m", "g", "az", "Lz", "L0", "LI", "aI", "bI", "R", "k", "c", "V_min",
                             "gap", "U_min", "idle_current", "drag_area", "e1e2")


def kernel_spec(plant):
    """``(IntecoKind, theta)`` of an :class:`~maglab.plants.inteco.IntecoPlant`."""
    return (IntecoKind(plant.model == "full", plant.coils == "double"),
            INTECO_THETA.values(plant.params))


@njit(inline="always", error_model="numpy")
def _coil_rate(th, Lpos, v, I, U, sign, full):
    """dI/dt of one coil: eq. (14) with the dead zone (13), or eq. (10) when ``full``.
    ``Lpos = Lz exp(-az d)`` at the coil's distance d; ``sign``: +1 lower coil, -1 upper."""
    az, L0, LI, aI, bI, R = th[_AZ], th[_L0], th[_LI], th[_AI], th[_BI], th[_R]
    k, c, Vmin, Umin = th[_K], th[_C], th[_VMIN], th[_UMIN]
    s = aI * I - bI
    L = L0 + Lpos + LI * vecmath.atan(s)
    N = (k * U + c if U >= Umin else Vmin) - R * I
    if not full:
        return N / L
    q = 1.0 + s * s
    d1 = LI * aI / q
    d2 = -2.0 * LI * aI * aI * s / (q * q)
    L_z = sign * az * Lpos
    return (N - L_z * v * I) / (0.5 * d2 * I * I + 2.0 * d1 * I + L)


@njit(inline="always", error_model="numpy")
def _f(th, x, u, full, double):
    """Eqs (10)/(14) with the force of eq. (25): the derivative of ``x = (z, v, I1, I2)``
    under ``u = (U1, U2)`` (float tuples; ``I2``, ``U2`` and the last derivative are unused,
    the latter 0, unless ``double``)."""
    m, az, Lz = th[_M], th[_AZ], th[_LZ]
    z, v, I1 = x[0], x[1], x[2]
    I2 = x[3] if double else th[_IIDLE]
    e1 = Lz * vecmath.exp(-az * z)
    e2 = th[_E1E2] / e1  # = Lz exp(-az (gap - z)): one division instead of a second exp
    force = 0.5 * az * (e2 * I2 * I2 - e1 * I1 * I1) + m * th[_G]
    if full:
        force -= 0.5 * th[_DRAG] * v * abs(v)
    dI2 = _coil_rate(th, e2, v, I2, u[1], 1.0, full) if double else 0.0
    return v, force / m, _coil_rate(th, e1, v, I1, u[0], -1.0, full), dI2


kernel_api.register_tuples(IntecoKind, theta_size=INTECO_THETA.size, states=4, inputs=2)


# The lanes' transcription of the same equations, on the arrays (``TH[:, j]``, ``X[:, j]``):
# built on ``_f`` through tuples of the lane's columns, the four variants' SIMD loops took
# numba's front end twice as long to compile (12 -> 27 s of CPU); the two are checked equal to
# the last bit by tests/test_plants_compiled_lanes.py and tests/test_sim_one_lane.py.
@njit(inline="always", error_model="numpy")
def _lane_coil_rate(TH, j, Lpos, v, I, U, sign, full):
    """:func:`_coil_rate` of lane ``j`` (the same operations)."""
    az, L0, LI, aI, bI, R = TH[_AZ, j], TH[_L0, j], TH[_LI, j], TH[_AI, j], TH[_BI, j], TH[_R, j]
    k, c, Vmin, Umin = TH[_K, j], TH[_C, j], TH[_VMIN, j], TH[_UMIN, j]
    s = aI * I - bI
    L = L0 + Lpos + LI * vecmath.atan(s)
    N = (k * U + c if U >= Umin else Vmin) - R * I
    if not full:
        return N / L
    q = 1.0 + s * s
    d1 = LI * aI / q
    d2 = -2.0 * LI * aI * aI * s / (q * q)
    L_z = sign * az * Lpos
    return (N - L_z * v * I) / (0.5 * d2 * I * I + 2.0 * d1 * I + L)


@njit(inline="always", error_model="numpy")
def _lane(TH, j, X, U, K, full, double):
    """:func:`_f` of lane ``j`` into ``K[:, j]`` (the same operations)."""
    m, az, Lz = TH[_M, j], TH[_AZ, j], TH[_LZ, j]
    z, v, I1 = X[0, j], X[1, j], X[2, j]
    I2 = X[3, j] if double else TH[_IIDLE, j]
    e1 = Lz * vecmath.exp(-az * z)
    e2 = TH[_E1E2, j] / e1
    force = 0.5 * az * (e2 * I2 * I2 - e1 * I1 * I1) + m * TH[_G, j]
    if full:
        force -= 0.5 * TH[_DRAG, j] * v * abs(v)
    K[0, j] = v
    K[1, j] = force / m
    K[2, j] = _lane_coil_rate(TH, j, e1, v, I1, U[0, j], -1.0, full)
    if double:
        K[3, j] = _lane_coil_rate(TH, j, e2, v, I2, U[1, j], 1.0, full)


@overload(kernel_api.lanes_rhs, jit_options={"error_model": "numpy", "nogil": True})
def _lanes_rhs(kind, TH, X, U, K):
    if not kernel_api.is_kind(kind, IntecoKind):
        return None

    def impl(kind, TH, X, U, K):
        L = X.shape[1]
        if kind.full:  # the variant chosen once, then one (vectorised) loop over the lanes
            if kind.double:
                for j in range(L):
                    _lane(TH, j, X, U, K, True, True)
            else:
                for j in range(L):
                    _lane(TH, j, X, U, K, True, False)
        elif kind.double:
            for j in range(L):
                _lane(TH, j, X, U, K, False, True)
        else:
            for j in range(L):
                _lane(TH, j, X, U, K, False, False)

    return impl


@overload(kernel_api.state_rhs, jit_options=kernel_api.STATE_RHS_OPTIONS)
def _state_rhs(kind, th, x, u):
    if not kernel_api.is_kind(kind, IntecoKind):
        return None

    def impl(kind, th, x, u):
        return _f(th, x, u, kind.full, kind.double)

    return impl


@njit(inline="always", error_model="numpy")
def _coil_partials(th, Lpos, v, I, U, sign, full):
    """d(dI/dt)/d(z, v, I) of one coil (eqs 13, 14 or 10)."""
    az, L0, LI, aI, bI, R = th[_AZ], th[_L0], th[_LI], th[_AI], th[_BI], th[_R]
    k, c, Vmin, Umin = th[_K], th[_C], th[_VMIN], th[_UMIN]
    s = aI * I - bI
    q = 1.0 + s * s
    L = L0 + Lpos + LI * math.atan(s)
    N = (k * U + c if U >= Umin else Vmin) - R * I
    L_z = sign * az * Lpos
    d1 = LI * aI / q
    if not full:
        L2 = L * L
        return -N * L_z / L2, 0.0, -R / L - N * d1 / L2
    d2 = -2.0 * LI * aI * aI * s / (q * q)
    d3 = 2.0 * LI * aI * aI * aI * (3.0 * s * s - 1.0) / (q * q * q)
    Nf = N - L_z * v * I
    Dn = 0.5 * d2 * I * I + 2.0 * d1 * I + L
    D2 = Dn * Dn
    N_z = -az * az * Lpos * v * I
    N_I = -L_z * v - R
    D_I = 0.5 * d3 * I * I + 3.0 * d2 * I + 3.0 * d1
    return (N_z * Dn - Nf * L_z) / D2, -L_z * I / Dn, (N_I * Dn - Nf * D_I) / D2


@overload(kernel_api.lane_jacobian, jit_options={"error_model": "numpy"})
def _lane_jacobian(kind, th, x, u, A):
    if not kernel_api.is_kind(kind, IntecoKind):
        return None

    def impl(kind, th, x, u, A):
        """``df/dx`` of the Inteco models (eq. 24 at any state)."""
        full, double = kind.full, kind.double
        m, az, Lz, gap, drag = th[_M], th[_AZ], th[_LZ], th[_GAP], th[_DRAG]
        z, v, I1 = x[0], x[1], x[2]
        I2 = x[3] if double else th[_IIDLE]
        e1 = Lz * math.exp(-az * z)
        e2 = Lz * math.exp(-az * (gap - z))
        A[:, :] = 0.0
        A[0, 1] = 1.0
        A[1, 0] = 0.5 * az * az * (e2 * I2 * I2 + e1 * I1 * I1) / m  # eq. (24) a21
        A[1, 1] = -drag * abs(v) / m if full else 0.0
        A[1, 2] = -az * e1 * I1 / m  # eq. (24) a23
        A[2, 0], A[2, 1], A[2, 2] = _coil_partials(th, e1, v, I1, u[0], -1.0, full)
        if double:
            A[1, 3] = az * e2 * I2 / m
            A[3, 0], A[3, 1], A[3, 3] = _coil_partials(th, e2, v, I2, u[1], 1.0, full)

    return impl
