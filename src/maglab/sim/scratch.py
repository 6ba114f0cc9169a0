"""Small scratch arrays on the stack of a compiled loop, which LLVM can keep in registers.

A loop's per-sample vectors (an estimate, a controller's signals and states, a command) are
few floats. Allocated with ``np.empty`` they live on the heap, and every value passed from
one step of the sample to the next (sensors, estimator, controller, actuator, plant) is a
store and a load on the loop's critical path. :func:`scratch` and :func:`scratch2` return
C-contiguous float64 arrays over a buffer of :data:`CAPACITY` floats on the caller's stack
frame (one per call site, allocated once at the function's entry) when the size fits, else
a heap array; where every index into one is a compile-time constant (a specialised kernel,
its loops unrolled: :func:`maglab.sim.one_lane.specialised_run_one`), LLVM's scalar
replacement keeps its entries in registers. The arrays are valid only while the function
that made them runs (no owner: never return or store one).
"""

from __future__ import annotations

import numpy as np
from llvmlite import ir
from numba import carray, njit, types
from numba.core import cgutils
from numba.extending import intrinsic

__all__ = ["CAPACITY", "scratch", "scratch2"]

#: floats in each stack buffer (larger sizes go to the heap)
CAPACITY = 16


@intrinsic
def _stack_buffer(typingctx):
    """A pointer to :data:`CAPACITY` float64 on the caller's stack (its entry block)."""
    sig = types.CPointer(types.float64)()

    def codegen(context, builder, signature, args):
        buffer = cgutils.alloca_once(builder, ir.ArrayType(ir.DoubleType(), CAPACITY))
        return builder.bitcast(buffer, ir.DoubleType().as_pointer())

    return sig, codegen


@njit(inline="always")
def scratch(n, fixed):
    """An uninitialised float64 array ``(n,)``: on the stack when ``fixed`` (a compile-time
    constant: the caller's sizes are) and ``n <= CAPACITY``, else on the heap (a loop whose
    sizes are read at run time: an array that may be either is a phi, which cost the general
    single-run kernel 10%)."""
    if fixed and n <= CAPACITY:
        return carray(_stack_buffer(), n)
    return np.empty(n)


@njit(inline="always")
def scratch2(rows, cols, fixed):
    """An uninitialised float64 array ``(rows, cols)``, as :func:`scratch`."""
    if fixed and rows * cols <= CAPACITY:
        return carray(_stack_buffer(), (rows, cols))
    return np.empty((rows, cols))
