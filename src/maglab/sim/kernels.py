"""Compiled right-hand sides of the plants for the simulator's fixed-step integrator.

Module-level numba functions (cached on disk after the first compilation): ``rhs(kind, x, u,
dv, theta, out)`` writes ``f(x, u)`` into ``out`` with ``dv`` added to the velocity derivative
(a disturbance acceleration). ``kind`` selects the plant model (:func:`plant_kind`) and
``theta`` carries its parameters (:func:`plant_theta`), so one compiled kernel serves every
preset and every parameter sample of a batch. The formulas are those of ``maglab.plants``
(the tests compare both on random states); plants without a kernel fall back to their Python
``f``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["plant_kind", "plant_theta", "rhs", "python_rhs", "mechanics", "has_kernel"]

INTECO, INTECO_DOUBLE, INTECO_FULL, INTECO_FULL_DOUBLE, AGH, MANNA = 0, 1, 2, 3, 10, 20


def mechanics(plant) -> tuple[int, int, float]:
    """``(position index, velocity index, mass [kg])`` of a single-axis levitator."""
    p = plant.position_index
    mass = getattr(plant.params, "m", None) or plant.params.M
    return p, p + 1, float(mass)


def plant_kind(plant) -> int | None:
    """The kernel code of ``plant``, or None when it has no compiled kernel."""
    kind = type(plant).__name__
    if kind == "IntecoPlant":
        return {("reduced", "single"): INTECO, ("reduced", "double"): INTECO_DOUBLE,
                ("full", "single"): INTECO_FULL, ("full", "double"): INTECO_FULL_DOUBLE}[
            (plant.model, plant.coils)]
    if kind == "AghPlant":
        return AGH
    if kind == "MannaPlant":
        return MANNA
    return None


def has_kernel(plant) -> bool:
    return plant_kind(plant) is not None


def plant_theta(plant) -> np.ndarray | None:
    """The parameter vector the compiled kernel of ``plant`` reads, or None without kernel."""
    kind = type(plant).__name__
    p = plant.params
    if kind == "IntecoPlant":
        # derived constants last: the dead-zone end and exp(-az gap)
        return np.array([p.m, p.g, p.R, p.L0, p.az, p.Lz, p.aI, p.bI, p.LI, p.k, p.c, p.V_min,
                         p.gap, p.drag_area, p.U_min, math.exp(-p.az * p.gap)])
    if kind == "AghPlant":
        return np.array([p.m, p.g, p.T, p.k, p.uc, p.Lc, p.a, p.b])
    if kind == "MannaPlant":
        return np.array([p.R, p.L, p.M, p.g])
    return None


def python_rhs(plant):
    """A kernel-compatible wrapper around ``plant.f`` (slow path): ``rhs(x, u, dv, out)``."""
    _, iv, _ = mechanics(plant)

    def f(x, u, dv, out):
        out[:] = plant.f(x, u)
        out[iv] += dv

    return f


@njit(cache=True)
def _coil_rate(e_pos, sign, v, I, U, theta, full):
    """Eq. (14) or eq. (10) current rate of one Inteco coil; ``e_pos = exp(-az d)``."""
    R, L0, az, Lz, aI, bI, LI = theta[2], theta[3], theta[4], theta[5], theta[6], theta[7], \
        theta[8]
    k, c, V_min = theta[9], theta[10], theta[11]
    lpos = Lz * e_pos
    s = aI * I - bI
    L = L0 + lpos + LI * math.atan(s)
    V = k * U + c if U >= theta[14] else V_min  # eq. (13), theta[14] = U_min
    drive = -R * I + V
    if not full:
        return drive / L
    q = 1.0 + s * s
    d1 = LI * aI / q
    d2 = -2.0 * LI * aI * aI * s / (q * q)
    return (drive - sign * az * lpos * v * I) / (0.5 * d2 * I * I + 2.0 * d1 * I + L)


@njit(cache=True)
def _inteco(x, u, dv, theta, out, full, double):
    m, g, R, az, Lz, V_min, drag = (theta[0], theta[1], theta[2], theta[4], theta[5],
                                     theta[11], theta[13])
    z = x[0]
    v = x[1]
    I1 = x[2]
    I2 = x[3] if double else V_min / R
    e_up = math.exp(-az * z)
    e_low = theta[15] / e_up  # exp(-az (gap - z)) = exp(-az gap) / exp(-az z)
    force = -0.5 * az * Lz * e_up * I1 * I1 + 0.5 * az * Lz * e_low * I2 * I2 + m * g
    if full:
        force -= 0.5 * drag * v * abs(v)
    out[0] = v
    out[1] = force / m + dv
    out[2] = _coil_rate(e_up, -1.0, v, I1, u[0], theta, full)
    if double:
        out[3] = _coil_rate(e_low, 1.0, v, I2, u[1], theta, full)


@njit(cache=True)
def _agh(x, u, dv, theta, out):
    m, g, T, k, uc, Lc, a, b = (theta[0], theta[1], theta[2], theta[3], theta[4], theta[5],
                                theta[6], theta[7])
    den = a * x[0] + b
    out[0] = x[1]
    out[1] = g - Lc * a / (den * den) * x[2] * x[2] / (2.0 * m) + dv
    out[2] = (-x[2] + k * (u[0] + uc)) / T


@njit(cache=True)
def _manna(x, u, dv, theta, out):
    R, L, M, g = theta[0], theta[1], theta[2], theta[3]
    out[0] = (u[0] - R * x[0]) / L
    out[1] = x[2]
    out[2] = g - x[0] * x[0] / (M * x[1]) + dv


@njit(cache=True)
def rhs(kind, x, u, dv, theta, out):
    """Dispatch to the plant's right-hand side by ``kind`` (see :func:`plant_kind`)."""
    if kind == 0:
        _inteco(x, u, dv, theta, out, False, False)
    elif kind == 1:
        _inteco(x, u, dv, theta, out, False, True)
    elif kind == 2:
        _inteco(x, u, dv, theta, out, True, False)
    elif kind == 3:
        _inteco(x, u, dv, theta, out, True, True)
    elif kind == 10:
        _agh(x, u, dv, theta, out)
    else:
        _manna(x, u, dv, theta, out)
