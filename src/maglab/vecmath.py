"""``exp`` and ``atan`` for numba kernels, written so that LLVM can vectorise them.

numba compiles ``math.exp`` / ``math.atan`` to calls into the C library, one value at a time;
it vectorises them only through Intel's SVML, which the llvmlite wheels on PyPI are not built
with (``numba -s``: "LLVM SVML Patched: False"). The simulator's lanes kernel evaluates the
Inteco right-hand side (one exp, one atan) for many independent runs in one loop, and those
calls were its largest cost. The two functions here are straight-line arithmetic: selects, no
branches, no calls (numba's ``min``/``max`` of floats and nested conditional expressions
become branches, so the clamps and reductions are written as single selects and 0/1 flags).
In a loop over lanes compiled with ``error_model="numpy"`` they become SIMD code (4 doubles
per AVX2 instruction): 2.2 ns (exp) and 1.4 ns (atan) per value against 4.8 ns for each of the
C library's on this machine; one Inteco right-hand side over 16 lanes 11.4 -> 6.1 ns per lane.

Accuracy (tested against numpy, ``tests/test_vecmath.py``): at most 1 ulp from numpy's value,
for atan over the double range, for exp wherever its result is a normal number.

- :func:`exp`: Cody-Waite reduction ``x = n ln2 + r``, ``|r| <= ln2 / 2``, with ``ln2`` split
  in two parts, then the Taylor polynomial of degree 13 of ``exp(r)`` (truncation below 5e-18
  relative) by Horner's rule, scaled by ``2^n`` built from its bits (as two factors).
  ``exp(x) = 0`` below ``ln(DBL_MIN) = -708.396...`` (where the result would be subnormal),
  ``inf`` above ``ln(DBL_MAX) = 709.782...``; NaN stays NaN.
- :func:`atan`: the Cephes ``atan`` (S. Moshier): reduction to ``|x| <= tan(pi/8)`` through
  ``pi/2 - atan(1/x)`` or ``pi/4 + atan((x - 1)/(x + 1))``, then a rational approximation of
  degree 4/5 in ``x^2``; the reductions are chosen by selects, so both divisions always run.
  Odd; ``atan(+-inf) = +-pi/2``; NaN stays NaN.
"""

from __future__ import annotations

import math

from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic

__all__ = ["exp", "atan"]


@intrinsic
def _float_from_bits(typingctx, bits):
    """The float64 whose IEEE-754 bits are the int64 ``bits`` (a bit cast, no conversion)."""
    sig = types.float64(types.int64)

    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.DoubleType())

    return sig, codegen


_LOG2E = 1.4426950408889634
_LN2_HI = 6.93147180369123816490e-01  # ln 2 = _LN2_HI + _LN2_LO, _LN2_HI exact in 32 bits
_LN2_LO = 1.90821492927058770002e-10
_EXP_MIN = -708.3964185322641  # ln(DBL_MIN): exp below is subnormal, returned as 0
_EXP_MAX = 709.782712893384  # ln(DBL_MAX): exp above overflows, returned as inf
_C = [1.0 / math.factorial(i) for i in range(14)]
_C2, _C3, _C4, _C5, _C6, _C7, _C8, _C9, _C10, _C11, _C12, _C13 = _C[2:]


@njit(inline="always", error_model="numpy")
def exp(x):
    """``e^x`` of a float64, within 1 ulp; branch-free so that loops over it vectorise."""
    # the clamp as selects: numba's min/max of floats are branches that stop vectorisation
    xc = x if x > _EXP_MIN else _EXP_MIN
    xc = xc if xc < _EXP_MAX else _EXP_MAX
    n = math.floor(xc * _LOG2E + 0.5)
    r = (xc - n * _LN2_HI) - n * _LN2_LO
    p = _C13 * r + _C12
    p = p * r + _C11
    p = p * r + _C10
    p = p * r + _C9
    p = p * r + _C8
    p = p * r + _C7
    p = p * r + _C6
    p = p * r + _C5
    p = p * r + _C4
    p = p * r + _C3
    p = p * r + _C2
    p = p * r + 1.0
    p = p * r + 1.0
    # 2^n as two factors, so that n = 1024 (x near the top) and n = -1022 stay normal numbers
    n1 = types.int64(n) >> 1
    n2 = types.int64(n) - n1
    y = (p * _float_from_bits((n1 + 1023) << 52)) * _float_from_bits((n2 + 1023) << 52)
    y = 0.0 if x < _EXP_MIN else y
    y = math.inf if x > _EXP_MAX else y
    return x if x != x else y


_T3P8 = 2.41421356237309504880  # tan(3 pi / 8)
_MOREBITS = 6.123233995736765886130e-17  # pi/2 - float(pi/2)
_P0, _P1, _P2, _P3, _P4 = (-8.750608600031904122785e-1, -1.615753718733365076637e1,
                           -7.500855792314704667340e1, -1.228866684490136173410e2,
                           -6.485021904942025371773e1)
_Q0, _Q1, _Q2, _Q3, _Q4 = (2.485846490142306297962e1, 1.650270098316988542046e2,
                           4.328810604912902668951e2, 4.853903996359136964868e2,
                           1.945506571482613964425e2)
_PIO2 = math.pi / 2
_PIO4 = math.pi / 4


@njit(inline="always", error_model="numpy")
def atan(x):
    """``arctan x`` of a float64 in radians, within 1 ulp; branch-free (Cephes ``atan``)."""
    a = abs(x)
    # the reductions as arithmetic on 0/1 flags and selects of a value and a constant, which
    # LLVM keeps as selects in any context (nested conditional expressions became branches)
    mid = 1.0 if a > 0.66 else 0.0  # tan(pi/8) < 0.66 < tan(3 pi/8): as Cephes
    big = a > _T3P8
    num = -1.0 if big else a - mid  # a, a - 1, -1
    den = a if big else 1.0 + mid * a  # 1, a + 1, a
    t = num / den
    steps = mid + (1.0 if big else 0.0)  # 0, 1, 2 quarter-turns of pi/4
    z = t * t
    pz = (((_P0 * z + _P1) * z + _P2) * z + _P3) * z + _P4
    qz = ((((z + _Q0) * z + _Q1) * z + _Q2) * z + _Q3) * z + _Q4
    y = steps * _PIO4 + ((t * (z * pz / qz) + t) + steps * (0.5 * _MOREBITS))
    return math.copysign(y, x)  # odd; +-0 and NaN come back as they are
