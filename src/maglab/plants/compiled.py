"""Compiled (numba) right-hand sides and Jacobians of the built-in plants.

The plants' ``f`` and ``jacobians`` are vectorised numpy code whose per-call overhead (checks,
broadcasting, ``np.stack``) is tens of microseconds; the simulator's loop and the EKF call them
thousands of times per second. Here ``f`` and ``df/dx`` of the built-in plants are written once
more as scalar code compiled by numba (cached on disk), selected by a plant ``kind`` and reading
a parameter vector ``theta`` (:func:`kernel_spec`), so one compilation serves every preset and
parameter sample. They are transcriptions of ``IntecoPlant.f`` / ``jacobians`` (seed 001 eqs
10, 13, 14, 24, 25), ``MannaPlant`` (seed 003 eqs 3, 8) and ``AghPlant`` (seed 000 eqs
3.7-3.9); the tests compare them with the plants' own methods at random states, inputs and
configurations. Other plant types have no kernel and their callers use the plant's methods.

This module imports numba; ``maglab.plants`` does not import it, so the physics stays light.
The kernels use numpy's error model: a division by zero (the ball at ``y = 0`` of the Manna
model) gives ``inf`` and the simulator ends the run as "diverged" instead of raising.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

import maglab._numba_cache  # noqa: F401  (before any @njit(cache=True, error_model="numpy"): the cache folder)
from maglab.plants.agh import AghPlant
from maglab.plants.inteco import IntecoPlant
from maglab.plants.manna import MannaPlant

__all__ = ["kernel_spec", "evaluate", "f", "jac", "INTECO", "INTECO_DOUBLE", "INTECO_FULL",
           "INTECO_FULL_DOUBLE", "AGH", "MANNA"]

INTECO, INTECO_DOUBLE, INTECO_FULL, INTECO_FULL_DOUBLE, AGH, MANNA = 0, 1, 2, 3, 10, 20


def kernel_spec(plant) -> tuple[int, np.ndarray] | None:
    """``(kind, theta)`` of the compiled kernel of ``plant``, or ``None``."""
    cls = type(plant)
    p = getattr(plant, "params", None)
    if cls is IntecoPlant:
        kind = {("reduced", "single"): INTECO, ("reduced", "double"): INTECO_DOUBLE,
                ("full", "single"): INTECO_FULL, ("full", "double"): INTECO_FULL_DOUBLE}[
            (plant.model, plant.coils)]
        theta = [p.m, p.g, p.az, p.Lz, p.L0, p.LI, p.aI, p.bI, p.R, p.k, p.c, p.V_min, p.gap,
                 p.U_min, p.idle_current, p.drag_area]
        return kind, np.array(theta, dtype=float)
    if cls is MannaPlant:
        return MANNA, np.array([p.R, p.L, p.M, p.g], dtype=float)
    if cls is AghPlant:
        T_fall = p.T if p.T_fall is None else p.T_fall
        return AGH, np.array([p.m, p.T, p.k, p.uc, p.Lc, p.a, p.b, p.g, T_fall], dtype=float)
    return None


# ---------------------------------------------------------------------- Inteco (seed 001)
@njit(cache=True, error_model="numpy")
def _coil(th, Lpos, v, I, U, sign, full, want):
    """Current rate of one coil and (``want``) its partials d/d(z, v, I); eqs (13), (14) or
    (10). ``sign``: +1 lower coil, -1 upper (dL/dz = sign az Lpos)."""
    az, L0, LI, aI, bI, R, k, c, Vmin, Umin = (th[2], th[4], th[5], th[6], th[7], th[8], th[9],
                                               th[10], th[11], th[13])
    s = aI * I - bI
    q = 1.0 + s * s
    L = L0 + Lpos + LI * math.atan(s)
    N = (k * U + c if U >= Umin else Vmin) - R * I
    L_z = sign * az * Lpos
    if not want and not full:  # the right-hand side only (the simulator's RK4)
        return N / L, 0.0, 0.0, 0.0
    d1 = LI * aI / q
    if not full:
        L2 = L * L
        return N / L, -N * L_z / L2, 0.0, -R / L - N * d1 / L2
    d2 = -2.0 * LI * aI * aI * s / (q * q)
    d3 = 2.0 * LI * aI * aI * aI * (3.0 * s * s - 1.0) / (q * q * q)
    Nf = N - L_z * v * I
    Dn = 0.5 * d2 * I * I + 2.0 * d1 * I + L
    D2 = Dn * Dn
    N_z = -az * az * Lpos * v * I
    N_I = -L_z * v - R
    D_I = 0.5 * d3 * I * I + 3.0 * d2 * I + 3.0 * d1
    return (Nf / Dn, (N_z * Dn - Nf * L_z) / D2, -L_z * I / Dn, (N_I * Dn - Nf * D_I) / D2)


@njit(cache=True, error_model="numpy")
def _inteco(th, x, u, out, A, full, double):
    m, g, az, Lz, gap, I_idle, drag = th[0], th[1], th[2], th[3], th[12], th[14], th[15]
    z, v, I1 = x[0], x[1], x[2]
    I2 = x[3] if double else I_idle
    e1 = Lz * math.exp(-az * z)
    e2 = Lz * math.exp(-az * (gap - z))
    want = A.size > 0
    r1, r1z, r1v, r1I = _coil(th, e1, v, I1, u[0], -1.0, full, want)
    if out.size > 0:
        force = 0.5 * az * (e2 * I2 * I2 - e1 * I1 * I1) + m * g
        if full:
            force -= 0.5 * drag * v * abs(v)
        out[0] = v
        out[1] = force / m
        out[2] = r1
    if A.size > 0:
        A[:, :] = 0.0
        A[0, 1] = 1.0
        A[1, 0] = 0.5 * az * az * (e2 * I2 * I2 + e1 * I1 * I1) / m  # eq. (24) a21
        A[1, 1] = -drag * abs(v) / m if full else 0.0
        A[1, 2] = -az * e1 * I1 / m  # eq. (24) a23
        A[2, 0], A[2, 1], A[2, 2] = r1z, r1v, r1I
    if double:
        r2, r2z, r2v, r2I = _coil(th, e2, v, I2, u[1], 1.0, full, want)
        if out.size > 0:
            out[3] = r2
        if A.size > 0:
            A[1, 3] = az * e2 * I2 / m
            A[3, 0], A[3, 1], A[3, 3] = r2z, r2v, r2I


# ---------------------------------------------------------------------- Manna, AGH
@njit(cache=True, error_model="numpy")
def _manna(th, x, u, out, A):
    R, L, M, g = th[0], th[1], th[2], th[3]
    i, y = x[0], x[1]
    if out.size > 0:  # seed 003 eq. (3)
        out[0] = (u[0] - R * i) / L
        out[1] = x[2]
        out[2] = g - i * i / (M * y)
    if A.size > 0:  # eq. (8) at any state
        A[:, :] = 0.0
        A[0, 0] = -R / L
        A[1, 2] = 1.0
        A[2, 0] = -2.0 * i / (M * y)
        A[2, 1] = i * i / (M * y * y)


@njit(cache=True, error_model="numpy")
def _agh(th, x, u, out, A):
    m, T, k, uc, Lc, a, b, g = th[0], th[1], th[2], th[3], th[4], th[5], th[6], th[7]
    if k * (u[0] + uc) < x[2]:  # the current falls: the slower time constant (Figs 3.3-3.4)
        T = th[8]
    den = a * x[0] + b
    dL = -Lc * a / (den * den)
    if out.size > 0:  # seed 000 eqs (3.7)-(3.9)
        out[0] = x[1]
        out[1] = g + dL * x[2] * x[2] / (2.0 * m)
        out[2] = (-x[2] + k * (u[0] + uc)) / T
    if A.size > 0:
        A[:, :] = 0.0
        A[0, 1] = 1.0
        A[1, 0] = Lc * a * a / (den * den * den) * x[2] * x[2] / m
        A[1, 2] = dL * x[2] / m
        A[2, 2] = -1.0 / T


@njit(cache=True, error_model="numpy")
def evaluate(kind, th, x, u, out, A):
    """``f`` into ``out`` and ``df/dx`` into ``A`` (either may be empty to skip it)."""
    if kind == INTECO:
        _inteco(th, x, u, out, A, False, False)
    elif kind == INTECO_DOUBLE:
        _inteco(th, x, u, out, A, False, True)
    elif kind == INTECO_FULL:
        _inteco(th, x, u, out, A, True, False)
    elif kind == INTECO_FULL_DOUBLE:
        _inteco(th, x, u, out, A, True, True)
    elif kind == AGH:
        _agh(th, x, u, out, A)
    else:
        _manna(th, x, u, out, A)


_NONE = np.zeros(0)
_NONE2 = np.zeros((0, 0))


@njit(cache=True, error_model="numpy")
def f(kind, th, x, u):
    """``f(x, u)`` of the plant ``kind``, a new ``(n,)`` array."""
    out = np.empty(x.size)
    evaluate(kind, th, x, u, out, np.zeros((0, 0)))
    return out


@njit(cache=True, error_model="numpy")
def jac(kind, th, x, u):
    """``df/dx (n, n)`` of the plant ``kind``."""
    A = np.empty((x.size, x.size))
    evaluate(kind, th, x, u, np.zeros(0), A)
    return A


