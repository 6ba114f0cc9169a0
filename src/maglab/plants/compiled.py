"""Compiled (numba) right-hand sides, Jacobians and the two compiled RK4 steps of the plant
families.

The plants' ``f`` and ``jacobians`` are vectorised numpy code whose per-call overhead (checks,
broadcasting, ``np.stack``) is tens of microseconds; the simulator's loop and the EKF call them
thousands of times per second. Each family with a compiled kernel (its
:class:`~maglab.plants.family.PlantFamily` record names the module) transcribes them as scalar
numba code and registers it for the generic entry points of :mod:`maglab.plants.kernel_api`;
:func:`kernel_spec` gives a plant's ``(kind, theta)``: the family's kind object (its model
variant) and its named parameter vector. The tests compare every family's kernels with the
plant's own methods at random states, inputs and parameter samples.

Here are the callers' entry points: :func:`rhs_lanes` (every lane of structure-of-arrays
state), :func:`rhs`, :func:`jacobian`, :func:`evaluate`, :func:`f`, :func:`jac` (one state), and
the classical Runge-Kutta step in its two forms, the same operations in the same order (so
the same bits; ``tests/test_plants_compiled_lanes.py``): :func:`rk4_lanes` over the lanes of
structure-of-arrays state (the batch's loop) and :func:`rk4_state` on one state held in a
tuple of floats (registers: the single run's loop, the simulator's one-sample step,
:func:`rk4`). The lanes loop takes its lane *mode*, :data:`LANES` (``L`` lanes, the
right-hand side one called SIMD loop).

This module imports numba; ``maglab.plants`` does not import it, so the physics stays light.
The kernels use numpy's error model: a division by zero (the ball at ``y = 0`` of the Manna
model) gives ``inf`` and the simulator ends the run as "diverged" instead of raising.
"""

from __future__ import annotations

import importlib
from collections import namedtuple

import numpy as np
from numba import njit
from numba.extending import overload

import maglab._numba_cache  # noqa: F401  (before any @njit(cache=True): the cache folder)
from maglab.plants.kernel_api import (
    input_tuple,
    is_kind,
    lane_jacobian,
    lanes_rhs,
    state_rhs,
    state_tuple,
    theta_tuple,
)
from maglab.plants.registry import find_family
from maglab.plants.state_tuples import add_at, axpy, rk4_combine, store

__all__ = ["kernel_spec", "kernel_module", "rhs", "rhs_lanes", "jacobian", "evaluate", "f", "jac",
           "rk4", "rk4_lanes", "rk4_state", "lane_count", "LANES", "Lanes"]


def kernel_module(plant):
    """The compiled-kernel module of ``plant``'s family, or ``None`` (no family, no kernel)."""
    family = find_family(plant)
    if family is None or family.kernel is None:
        return None
    return importlib.import_module(family.kernel)


def kernel_spec(plant):
    """``(kind, theta)`` of the compiled kernel of ``plant``, or ``None`` when its family has
    none or it belongs to no registered family (an unregistered subclass included: it may
    change the physics). ``theta`` is a new array."""
    held = _SPEC_IDS.get(id(plant))  # by identity first: a frozen plant hashes every field
    if held is not None and held[0] is plant:
        spec = held[1]
        return None if spec is False else (spec[0], spec[1].copy())
    try:
        spec = _SPECS.get(plant)
    except TypeError:  # an unhashable plant: no memo
        spec = None
        hashable = False
    else:
        hashable = True
    if spec is None:
        module = kernel_module(plant)
        spec = False if module is None else (module.kernel_spec(plant) or False)
        if hashable:
            if len(_SPECS) >= 64:
                _SPECS.clear()
            _SPECS[plant] = spec
    if hashable:
        if len(_SPEC_IDS) >= 64:
            _SPEC_IDS.clear()
        _SPEC_IDS[id(plant)] = (plant, spec)  # holds the plant: its id stays its own
    return None if spec is False else (spec[0], spec[1].copy())


_SPECS: dict = {}  # per frozen plant: its kind and parameter vector
_SPEC_IDS: dict = {}  # the same, by the plant's identity


# ---------------------------------------------------------------------- lane modes
#: ``L`` lanes: loops over ``X.shape[1]``, the right-hand side one SIMD loop called per stage.
Lanes = namedtuple("Lanes", ["lanes"])
LANES = Lanes(0)


def lane_count(mode, L):  # pragma: no cover - compiled code only
    """Lanes to loop over: ``L`` (:data:`LANES`)."""
    raise NotImplementedError


@overload(lane_count, inline="always")
def _lane_count(mode, L):
    if is_kind(mode, Lanes):
        return lambda mode, L: L
    return None


# ---------------------------------------------------------------------- entry points
@njit(cache=True, nogil=True, error_model="numpy")
def rhs_lanes(kind, TH, X, U, K):
    """``K[:, j] = f(X[:, j], U[:, j])`` with ``TH[:, j]`` for every lane ``j`` of ``X (n, L)``:
    the family's variant chosen once, then one loop over the lanes, which LLVM vectorises.
    Called, not inlined, by the lane loops' RK4 stages: inlined four times, six variants'
    SIMD loops took LLVM 90 s to compile (15 s as a call) for ~4 ns per run-sample."""
    lanes_rhs(kind, TH, X, U, K)


@njit(cache=True, error_model="numpy")
def rhs(kind, th, x, u, out):
    """``f(x, u)`` of the plant ``kind`` into ``out`` (1-D arrays, any strides)."""
    store(state_rhs(kind, theta_tuple(kind, th), state_tuple(kind, x), input_tuple(kind, u)),
          out)


@njit(cache=True, error_model="numpy")
def jacobian(kind, th, x, u, A):
    """``df/dx`` of the plant ``kind`` into ``A (n, n)``."""
    lane_jacobian(kind, th, x, u, A)


@njit(cache=True, error_model="numpy")
def evaluate(kind, th, x, u, out, A):
    """``f`` into ``out`` and ``df/dx`` into ``A`` (either may be empty to skip it)."""
    if out.size > 0:
        rhs(kind, th, x, u, out)
    if A.size > 0:
        jacobian(kind, th, x, u, A)


@njit(cache=True, error_model="numpy")
def f(kind, th, x, u):
    """``f(x, u)`` of the plant ``kind``, a new ``(n,)`` array."""
    out = np.empty(x.size)
    rhs(kind, th, x, u, out)
    return out


@njit(cache=True, error_model="numpy")
def jac(kind, th, x, u):
    """``df/dx (n, n)`` of the plant ``kind``."""
    A = np.empty((x.size, x.size))
    jacobian(kind, th, x, u, A)
    return A


# ---------------------------------------------------------------------- RK4, in two forms
@njit(inline="always", error_model="numpy")
def rk4_lanes(kind, TH, X, U, iv, dv, k, h, k1, k2, k3, k4, tmp):
    """One classical RK4 step of length ``h`` of every lane of ``X (n, L)``, in place, with
    the input ``U (m, L)`` held; ``dv[0 or j, k]`` is added to the derivative of state ``iv``
    of lane ``j`` (a force disturbance; ``iv < 0``: none); ``k1..k4``, ``tmp`` ``(n, L)``
    scratch. The same operations as :func:`rk4_state` on each lane."""
    n, L = X.shape
    shared = dv.shape[0] == 1
    rhs_lanes(kind, TH, X, U, k1)
    if iv >= 0:
        for j in range(L):
            k1[iv, j] += dv[0 if shared else j, k]
    for i in range(n):
        for j in range(L):
            tmp[i, j] = X[i, j] + 0.5 * h * k1[i, j]
    rhs_lanes(kind, TH, tmp, U, k2)
    if iv >= 0:
        for j in range(L):
            k2[iv, j] += dv[0 if shared else j, k]
    for i in range(n):
        for j in range(L):
            tmp[i, j] = X[i, j] + 0.5 * h * k2[i, j]
    rhs_lanes(kind, TH, tmp, U, k3)
    if iv >= 0:
        for j in range(L):
            k3[iv, j] += dv[0 if shared else j, k]
    for i in range(n):
        for j in range(L):
            tmp[i, j] = X[i, j] + h * k3[i, j]
    rhs_lanes(kind, TH, tmp, U, k4)
    if iv >= 0:
        for j in range(L):
            k4[iv, j] += dv[0 if shared else j, k]
    for i in range(n):
        for j in range(L):
            X[i, j] += (h / 6.0) * (k1[i, j] + 2.0 * k2[i, j] + 2.0 * k3[i, j] + k4[i, j])


@njit(nogil=True, error_model="numpy", forceinline=True)  # LLVM inlines it (its callers' loops)
def rk4_state(kind, th, x, u, iv, dv, h):
    """One classical RK4 step of length ``h`` of the state tuple ``x`` (the kind's
    :func:`~maglab.plants.kernel_api.state_tuple`) with the input tuple ``u`` held and
    parameters ``th`` (:func:`~maglab.plants.kernel_api.theta_tuple`); ``dv`` is added to the
    derivative of state ``iv`` (a force disturbance; ``iv < 0``: none). Returns the new tuple:
    no memory is touched, the state stays in registers."""
    k1 = add_at(state_rhs(kind, th, x, u), iv, dv)
    k2 = add_at(state_rhs(kind, th, axpy(x, 0.5 * h, k1), u), iv, dv)
    k3 = add_at(state_rhs(kind, th, axpy(x, 0.5 * h, k2), u), iv, dv)
    k4 = add_at(state_rhs(kind, th, axpy(x, h, k3), u), iv, dv)
    return rk4_combine(x, h / 6.0, k1, k2, k3, k4)


@njit(cache=True, error_model="numpy")
def rk4(kind, th, x, u, h, steps):
    """``steps`` RK4 steps of length ``h`` from ``x (n,)`` with ``u (m,)`` held (a new array)."""
    xt = state_tuple(kind, x)
    tht, ut = theta_tuple(kind, th), input_tuple(kind, u)
    for _ in range(steps):
        xt = rk4_state(kind, tht, xt, ut, -1, 0.0, h)
    out = np.empty(x.size)
    store(xt, out)
    return out
