"""Speed limits and sampling: seed 000 eqs (3.20)-(3.21) and the bandwidth rule of section 6.1.

Minimum transient time. A ball displaced by ``dx`` below its set point can return no faster
than free fall, ``t = sqrt(2 dx / g)``. A closed loop whose slowest time constant is ``T``
settles in about ``3 T``, so the linear design is consistent with the nonlinear plant only if
``3 T >= sqrt(2 dx / g)`` (3.20), i.e. for a discrete loop with period ``Ts`` its slowest pole
``lambda = exp(-Ts / T)`` satisfies ``lambda >= exp(-3 Ts / sqrt(2 dx / g))`` (3.21). The thesis:
``dx = 5 mm``, ``Ts = 2 ms`` give ``T >= 10 ms`` and ``lambda >= 0.83``.

Sampling period from bandwidth. With ``omega_b`` the -3 dB bandwidth of the continuous closed
loop, ``|H(j omega_b)| = |H(0)| / sqrt(2)``, the thesis samples ``a`` times faster than Nyquist
for that band: ``Ts = pi / (a omega_b)``, ``a = 10`` with broadband noise (``a = 5`` without).
Its example: ``omega_b = 95 rad/s``, ``a = 10`` -> ``Ts = 3.3 ms``.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import brentq

from maglab.errors import ParameterError
from maglab.linear.analysis import unstable_poles
from maglab.linear.model import LinearModel

__all__ = [
    "free_fall_time",
    "minimum_time_constant",
    "minimum_discrete_pole",
    "closed_loop_bandwidth",
    "sampling_period_from_bandwidth",
]


def _positive(name: str, value: float) -> float:
    if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
        raise ParameterError(f"{name} must be a positive finite number, got {value!r}")
    return float(value)


def free_fall_time(offset: float, *, g: float = 9.81) -> float:
    """Time to fall ``offset`` [m] from rest, ``sqrt(2 offset / g)`` [s]."""
    return math.sqrt(2.0 * _positive("offset", offset) / _positive("g", g))


def minimum_time_constant(offset: float, *, g: float = 9.81) -> float:
    """Eq. (3.20): the slowest closed-loop time constant must be at least
    ``sqrt(2 offset / g) / 3`` [s] for a downward move of ``offset`` [m]."""
    return free_fall_time(offset, g=g) / 3.0


def minimum_discrete_pole(offset: float, Ts: float, *, g: float = 9.81) -> float:
    """Eq. (3.21): lower bound ``exp(-3 Ts / sqrt(2 offset / g))`` on the slowest discrete
    closed-loop pole for sampling period ``Ts`` [s]."""
    return math.exp(-3.0 * _positive("Ts", Ts) / free_fall_time(offset, g=g))


def _gain(model: LinearModel, w: float) -> float:
    n = model.n_states
    s = 1j * w if model.dt is None else np.exp(1j * w * model.dt)
    H = model.C @ np.linalg.solve(s * np.eye(n) - model.A, model.B) + model.D
    return float(abs(H[0, 0]))


def closed_loop_bandwidth(model: LinearModel, *, w_max: float = 1e6) -> float:
    """-3 dB bandwidth [rad/s] of a stable SISO model: the first ``omega`` where
    ``|H(j omega)| = |H(0)| / sqrt(2)``."""
    if not model.is_siso:
        raise ParameterError("closed_loop_bandwidth: needs a SISO model")
    if unstable_poles(model).size:
        raise ParameterError("closed_loop_bandwidth: the model is unstable; close the loop first")
    if model.dt is not None:
        w_max = min(w_max, math.pi / model.dt)
    h0 = _gain(model, 0.0)
    if h0 == 0:
        raise ParameterError("closed_loop_bandwidth: the model has zero static gain")
    target = h0 / math.sqrt(2.0)
    grid = np.geomspace(1e-6, w_max, 2000)
    gains = np.array([_gain(model, w) for w in grid])
    below = np.flatnonzero(gains < target)
    if below.size == 0:
        raise ParameterError(f"closed_loop_bandwidth: gain stays above -3 dB up to {w_max:g} rad/s")
    k = below[0]
    if k == 0:
        return float(grid[0])
    return float(brentq(lambda w: _gain(model, w) - target, grid[k - 1], grid[k], xtol=1e-10))


def sampling_period_from_bandwidth(bandwidth: float, *, factor: float = 10.0) -> float:
    """Seed 000 section 6.1: ``Ts = pi / (factor * bandwidth)`` [s] for a bandwidth in rad/s."""
    return math.pi / (_positive("factor", factor) * _positive("bandwidth", bandwidth))
