"""Products of the small dense matrices of the compiled estimators (EKF, UKF: 3 x 3 to 6 x 6),
for numba kernels.

A loop beats a BLAS call at these sizes (the call and its checks cost more than the 27
multiply-adds of a 3 x 3 product); inlined, LLVM unrolls it. Shapes are the caller's to check.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["matmul", "matmul_t", "matvec"]


@njit(inline="always", error_model="numpy")
def matmul(A, B):
    """``A @ B``: ``A (n, k)``, ``B (k, m)`` -> ``(n, m)``."""
    n, k = A.shape
    m = B.shape[1]
    out = np.zeros((n, m))
    for i in range(n):
        for j in range(m):
            acc = 0.0
            for r in range(k):
                acc += A[i, r] * B[r, j]
            out[i, j] = acc
    return out


@njit(inline="always", error_model="numpy")
def matmul_t(A, B):
    """``A @ B.T``: ``A (n, k)``, ``B (m, k)`` -> ``(n, m)``."""
    n, k = A.shape
    m = B.shape[0]
    out = np.zeros((n, m))
    for i in range(n):
        for j in range(m):
            acc = 0.0
            for r in range(k):
                acc += A[i, r] * B[j, r]
            out[i, j] = acc
    return out


@njit(inline="always", error_model="numpy")
def matvec(A, v):
    """``A @ v``: ``A (n, k)``, ``v (k,)`` -> ``(n,)``."""
    n, k = A.shape
    out = np.zeros(n)
    for i in range(n):
        acc = 0.0
        for r in range(k):
            acc += A[i, r] * v[r]
        out[i] = acc
    return out
