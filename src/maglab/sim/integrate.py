"""Fixed-step integration of the plant over one sample with the input held, and contact.

Between samples the input is constant (zero-order hold). The plant is integrated by classical
RK4 with ``substeps`` equal steps; after each step the ball's position is checked against the
travel: at the coil face or the floor it stops (inelastic contact: position clamped, velocity
zero) and stays there while the force balance presses it on; it leaves by itself once the
integration moves it back inside. The accuracy of this scheme at the samples is checked in the
tests against an adaptive reference (``solve_ivp``, tight tolerances).
"""

from __future__ import annotations

import math
import numbers

import numpy as np
from numba import njit
from scipy.integrate import solve_ivp

from maglab.errors import ParameterError
from maglab.plants.compiled import rk4_state
from maglab.plants.kernel_api import input_tuple, state_tuple, theta_tuple
from maglab.plants.state_tuples import get_at, set_at, store

__all__ = ["rk4_sample", "rk4_inplace", "adaptive_sample", "auto_substeps", "check_substeps",
           "RK4_STEP_BOUND"]

#: ``substeps=None`` takes the fewest RK4 steps per sample with ``h |lambda|max <= 0.075``,
#: lambda the eigenvalues of ``df/dx`` at the operating point. RK4's error at the samples falls
#: as h^4. Measured against the ``solve_ivp`` reference (state feedback and LQI, smooth runs):
#: at Ts = 1 ms one step for inteco-rig, the full model and manna (h |lambda| = 0.04-0.05),
#: two for agh (0.15) and the reduced double-coil model (0.10): at most 3e-3 um for offsets up
#: to 50 %; at Ts = 2 ms with a 30-50 % offset one step would give 0.011-0.054 um on the Inteco
#: plants (h |lambda| = 0.08), hence the bound below 0.08. ``tests/test_sim_engine.py`` checks
#: the 0.01 um of issue 4 for Ts from 1 to 5 ms. Not covered: runs with contact (the ball at the
#: coil face or the floor), where a fixed step locates the contact within one step (errors of
#: 0.1-100 um against the adaptive reference; more ``substeps`` reduce them).
RK4_STEP_BOUND = 0.075


def auto_substeps(plant, op, Ts: float) -> int:
    """RK4 steps per sample for ``plant`` near the operating point ``op`` (see
    :data:`RK4_STEP_BOUND`)."""
    A = np.asarray(plant.jacobians(np.asarray(op.x, float), np.asarray(op.u, float))[0])
    lam = float(np.abs(np.linalg.eigvals(A)).max()) if A.size else 0.0
    if not math.isfinite(lam):
        raise ParameterError(f"{plant.name}: the Jacobian at the operating point is not finite; "
                             "give substeps explicitly")
    return max(1, math.ceil(Ts * lam / RK4_STEP_BOUND - 1e-9))


def check_substeps(substeps, plant, op, Ts: float, *, who: str) -> int:
    """``substeps`` as given (an integer >= 1), or :func:`auto_substeps` for ``None``."""
    if substeps is None:
        return auto_substeps(plant, op, Ts)
    if isinstance(substeps, bool) or not (isinstance(substeps, numbers.Integral)
                                          and substeps >= 1):
        raise ParameterError(f"{who}: substeps must be an integer >= 1 or None (chosen from the "
                             f"plant's eigenvalues), got {substeps!r}")
    return int(substeps)


def rk4_sample(f, x, u, dv, Ts, substeps, ip, iv, lo, hi):
    """Python RK4 over one sample with ``f(x, u, dv, out)`` (plants without a compiled kernel,
    through their own ``f``); returns ``(x_next, contact)``, contact -1 (coil), 0 (free) or +1
    (floor) after the last sub-step. The same step as the compiled :func:`rk4_inplace`
    (``tests/test_sim_engine.py`` checks that they agree)."""
    h = Ts / substeps
    n = x.size
    k1, k2, k3, k4 = (np.empty(n) for _ in range(4))
    x = np.array(x, dtype=float)
    contact = 0
    for _ in range(substeps):
        f(x, u, dv, k1)
        f(x + 0.5 * h * k1, u, dv, k2)
        f(x + 0.5 * h * k2, u, dv, k3)
        f(x + h * k3, u, dv, k4)
        x = x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        contact = 0
        if x[ip] < lo:
            x[ip], x[iv], contact = lo, 0.0, -1
        elif x[ip] > hi:
            x[ip], x[iv], contact = hi, 0.0, 1
    return x, contact


@njit(nogil=True, error_model="numpy", forceinline=True)  # LLVM inlines it (the loops' step)
def rk4_contact(kind, th, x, u, iv, dv, h, substeps, ip, lo, hi):
    """``substeps`` RK4 steps of length ``h`` (:func:`maglab.plants.compiled.rk4_state`) of
    the state tuple ``x`` with the input tuple ``u`` held and ``dv`` added to the derivative
    of state ``iv``, the ball stopped at ``lo`` (coil) or ``hi`` (floor) after each: position
    ``ip`` held there, velocity ``iv`` zeroed. Returns ``(x, contact)`` (-1 coil, 0 free, +1
    floor after the last step). The single run's compiled loop and :func:`rk4_inplace` run
    this; the batch's loop runs the same steps on its lanes."""
    contact = 0
    for _ in range(substeps):
        x = rk4_state(kind, th, x, u, iv, dv, h)
        z = get_at(x, ip)
        contact = 0
        if z < lo:
            x = set_at(set_at(x, ip, lo), iv, 0.0)
            contact = -1
        elif z > hi:
            x = set_at(set_at(x, ip, hi), iv, 0.0)
            contact = 1
    return x, contact


@njit(cache=True, error_model="numpy")
def rk4_inplace(kind, theta, x, u, dv, Ts, substeps, ip, iv, lo, hi, work):
    """Compiled RK4 over one sample: ``x`` (1-D) is advanced in place by
    :func:`rk4_contact` (``dv`` added to the velocity derivative, row ``iv``); returns the
    contact flag. ``work`` is not used (the state is advanced in registers; kept for the
    callers). :func:`rk4_sample` is the Python engine's (tested equal)."""
    xt, contact = rk4_contact(kind, theta_tuple(kind, theta), state_tuple(kind, x),
                              input_tuple(kind, u), iv, dv, Ts / substeps, substeps, ip, lo, hi)
    store(xt, x)
    return contact


def adaptive_sample(plant, x, u, dv, Ts, ip, iv, lo, hi, *, rtol=1e-11, atol=1e-14):
    """Reference integration of one sample with ``solve_ivp`` (DOP853, tight tolerances).

    Contact is resolved with a terminal event at the travel limits; after it the ball is held
    there for the rest of the sample when the force presses it on.
    """
    def fun(_t, s):
        d = plant.f(s, u)
        d[iv] += dv
        return d

    def hit_low(_t, s):
        return s[ip] - lo

    def hit_high(_t, s):
        return s[ip] - hi

    hit_low.terminal = hit_high.terminal = True
    hit_low.direction, hit_high.direction = -1, 1
    t0, state, contact = 0.0, np.asarray(x, dtype=float).copy(), 0
    while t0 < Ts * (1 - 1e-12):
        if contact == 0:
            sol = solve_ivp(fun, (t0, Ts), state, method="DOP853", rtol=rtol, atol=atol,
                            events=(hit_low, hit_high))
            state = sol.y[:, -1].copy()
            if sol.status == 1:  # an event: clamp and continue
                contact = -1 if sol.t_events[0].size else 1
                state[ip] = lo if contact < 0 else hi
                state[iv] = 0.0
                t0 = float(sol.t[-1])
                continue
            break
        acc = fun(t0, state)[iv]
        if (contact < 0 and acc > 0) or (contact > 0 and acc < 0):
            contact = 0
            continue

        def frozen(_t, s):  # in contact: position and velocity held
            d = fun(_t, s)
            d[ip] = 0.0
            d[iv] = 0.0
            return d

        sol = solve_ivp(frozen, (t0, Ts), state, method="DOP853", rtol=rtol, atol=atol)
        state = sol.y[:, -1].copy()
        break
    return state, contact
