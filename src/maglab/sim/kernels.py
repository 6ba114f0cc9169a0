"""Compiled right-hand sides of the plants for the simulator's fixed-step integrator.

For each plant kind a numba-compiled ``rhs(x, u, dv, out)`` is built once per parameter set:
it writes ``f(x, u)`` into ``out`` with ``dv`` added to the velocity derivative (a disturbance
acceleration). The formulas are those of ``maglab.plants`` (the tests compare both on random
states); plants without a kernel fall back to their Python ``f``.
"""

from __future__ import annotations

import math
from functools import lru_cache

__all__ = ["compiled_rhs", "python_rhs", "mechanics"]


def mechanics(plant) -> tuple[int, int, float]:
    """``(position index, velocity index, mass [kg])`` of a single-axis levitator."""
    p = plant.position_index
    mass = getattr(plant.params, "m", None) or plant.params.M
    return p, p + 1, float(mass)


def python_rhs(plant):
    """A kernel-compatible wrapper around ``plant.f`` (slow path)."""
    _, iv, _ = mechanics(plant)

    def rhs(x, u, dv, out):
        out[:] = plant.f(x, u)
        out[iv] += dv

    return rhs


def compiled_rhs(plant):
    """The compiled kernel of ``plant``, or ``None`` when none exists (or numba is missing)."""
    try:
        import numba  # noqa: F401
    except ImportError:  # pragma: no cover - numba is a dependency
        return None
    kind = type(plant).__name__
    p = plant.params
    if kind == "IntecoPlant":
        key = (p.m, p.g, p.R, p.L0, p.az, p.Lz, p.aI, p.bI, p.LI, p.k, p.c, p.V_min, p.gap,
               p.drag_area, plant.model == "full", plant.coils == "double")
        return _inteco_kernel(*key)
    if kind == "AghPlant":
        return _agh_kernel(p.m, p.g, p.T, p.k, p.uc, p.Lc, p.a, p.b)
    if kind == "MannaPlant":
        return _manna_kernel(p.R, p.L, p.M, p.g)
    return None


@lru_cache(maxsize=64)
def _inteco_kernel(m, g, R, L0, az, Lz, aI, bI, LI, k, c, V_min, gap, drag, full, double):
    from numba import njit

    U_min = (V_min - c) / k
    I_idle = V_min / R

    @njit(cache=False, fastmath=False)
    def coil_rate(d, sign, v, I, U):
        lpos = Lz * math.exp(-az * d)
        s = aI * I - bI
        L = L0 + lpos + LI * math.atan(s)
        V = k * U + c if U >= U_min else V_min
        drive = -R * I + V
        if not full:
            return drive / L
        q = 1.0 + s * s
        d1 = LI * aI / q
        d2 = -2.0 * LI * aI * aI * s / (q * q)
        Lzd = sign * az * lpos
        return (drive - Lzd * v * I) / (0.5 * d2 * I * I + 2.0 * d1 * I + L)

    @njit(cache=False, fastmath=False)
    def rhs(x, u, dv, out):
        z = x[0]
        v = x[1]
        I1 = x[2]
        I2 = x[3] if double else I_idle
        f_up = -0.5 * az * Lz * math.exp(-az * z) * I1 * I1
        f_low = 0.5 * az * Lz * math.exp(-az * (gap - z)) * I2 * I2
        force = f_up + f_low + m * g
        if full:
            force -= 0.5 * drag * v * abs(v)
        out[0] = v
        out[1] = force / m + dv
        out[2] = coil_rate(z, -1.0, v, I1, u[0])
        if double:
            out[3] = coil_rate(gap - z, 1.0, v, I2, u[1])

    return rhs


@lru_cache(maxsize=16)
def _agh_kernel(m, g, T, k, uc, Lc, a, b):
    from numba import njit

    @njit(cache=False)
    def rhs(x, u, dv, out):
        den = a * x[0] + b
        out[0] = x[1]
        out[1] = g - Lc * a / (den * den) * x[2] * x[2] / (2.0 * m) + dv
        out[2] = (-x[2] + k * (u[0] + uc)) / T

    return rhs


@lru_cache(maxsize=16)
def _manna_kernel(R, L, M, g):
    from numba import njit

    @njit(cache=False)
    def rhs(x, u, dv, out):
        out[0] = (u[0] - R * x[0]) / L
        out[1] = x[2]
        out[2] = g - x[0] * x[0] / (M * x[1]) + dv

    return rhs
