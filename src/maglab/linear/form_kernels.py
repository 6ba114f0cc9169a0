"""The linear forms' sample step in compiled code: one source for every loop of one state.

The equations are :mod:`maglab.linear.forms`' (its docstring): the estimator form
``x_hat+ = Ae x_hat + Be u_prev + Le y + ce``, and the controller form on the signals
``w = [measured; r] - w0`` (nw,): the states set from the first sample (``xc += Fc w``), the
output ``v = u0 + Cc xc + Dc w`` clipped to ``[u_min, u_max]``, and the state update
``xc+ = Ac xc + Bc w`` with conditional integration on the ``windup`` states (an increment
that would push a clipped output further out is dropped) and back-calculation
``+ Bs (u_sat - u0)``. Each row is summed in a register, in the order written here.

The functions are inlined by LLVM where they are called (:data:`OPTIONS`: ``forceinline``; no
call per sample, and LLVM's pass removes the arrays' reference counting; numba's own inlining,
``inline="always"``, left the single run's 10 s loop 0.2 ms slower; the specialised single-run
kernel, whose sizes are constants, calls copies compiled that way). Their callers: the
single run's loop (:func:`maglab.sim.one_lane.run_one`, which applies the actuator between
:func:`controller_output` and :func:`controller_update`) and the rig's runtime step
(:mod:`maglab.rig.stepper`). The batch's loop (:func:`maglab.sim.compiled_loop.run_lanes`)
runs the same operations in the same order on its structure of arrays, one loop over the
lanes per operation; ``tests/test_sim_one_lane.py`` checks the two equal to the last bit, and
``tests/test_rig_stepper.py`` the rig's step against the forms' NumPy steppers.

Shapes: ``n`` states, ``m`` inputs, ``nc`` controller states, ``nw`` controller signals.
"""

from __future__ import annotations

from numba import njit

__all__ = ["estimate", "first_sample", "controller_output", "controller_update",
           "any_nonzero", "OPTIONS"]

#: numba options of every kernel here
OPTIONS = {"error_model": "numpy", "nogil": True, "forceinline": True}


@njit(**OPTIONS)
def estimate(Ae, Be, Le, ce, xh, xhn, u_prev, Y, row, idx):
    """The estimator form's update of ``xh (n,)`` in place (``xhn (n,)`` scratch): the
    measurements are ``Y[row, idx[q]]`` for the form's ``idx.size`` outputs (``Le (n,
    idx.size)``), ``u_prev (m,)`` the input applied over the last sample."""
    n = xh.size
    for i in range(n):
        acc = ce[i]
        for q in range(n):
            acc += Ae[i, q] * xh[q]
        for q in range(u_prev.size):
            acc += Be[i, q] * u_prev[q]
        for q in range(len(idx)):
            acc += Le[i, q] * Y[row, idx[q]]
        xhn[i] = acc
    for i in range(n):
        xh[i] = xhn[i]


@njit(**OPTIONS)
def first_sample(xc, Fc, w):
    """``xc += Fc w`` in place: the states set from the first sample's signals."""
    for i in range(xc.size):
        acc = xc[i]
        for q in range(w.size):
            acc += Fc[i, q] * w[q]
        xc[i] = acc


@njit(**OPTIONS)
def controller_output(xc, w, u0, Cc, Dc, u_min, u_max, v_raw, u_sat):
    """The controller form's output: ``v_raw = u0 + Cc xc + Dc w`` (m,) and ``u_sat`` its
    clip to ``[u_min, u_max]``."""
    for i in range(v_raw.size):  # (the caller's own vectors: sizes it may fix)
        acc = u0[i]
        for q in range(xc.size):
            acc += Cc[i, q] * xc[q]
        for q in range(w.size):
            acc += Dc[i, q] * w[q]
        v_raw[i] = acc
        u_sat[i] = min(max(acc, u_min[i]), u_max[i])


@njit(**OPTIONS)
def controller_update(xc, xcn, w, Ac, Bc, Cc, Bs, u0, windup, has_bs, v_raw, u_sat, u_min,
                      u_max):
    """The controller form's state update of ``xc (nc,)`` in place (``xcn`` scratch) after
    :func:`controller_output` gave ``v_raw`` and ``u_sat``: ``Ac xc + Bc w``, the increment
    ``Bc w`` of a ``windup`` state dropped when it would push an output that is clipped
    further out, ``+ Bs (u_sat - u0)`` when ``has_bs`` (``Bs`` has a nonzero entry)."""
    nc = xc.size
    m = u_sat.size
    for i in range(nc):
        acc = 0.0
        for q in range(nc):
            acc += Ac[i, q] * xc[q]
        if windup[i]:  # conditional integration
            inc = 0.0
            for q in range(w.size):
                inc += Bc[i, q] * w[q]
            for q in range(m):
                push = Cc[q, i] * inc
                if (v_raw[q] > u_max[q] and push > 0) or (v_raw[q] < u_min[q] and push < 0):
                    inc = 0.0
            acc += inc
        else:
            for q in range(w.size):
                acc += Bc[i, q] * w[q]
        if has_bs:
            for q in range(m):
                acc += Bs[i, q] * (u_sat[q] - u0[q])
        xcn[i] = acc
    for i in range(nc):
        xc[i] = xcn[i]


@njit(**OPTIONS)
def any_nonzero(A) -> bool:
    """Whether the array ``A`` has a nonzero entry (no temporary array)."""
    for v in A.flat:
        if v != 0.0:
            return True
    return False
