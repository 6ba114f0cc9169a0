"""Small fixed-size float tuples for the one-state compiled kernels: RK4 arithmetic in registers.

A single state advanced by RK4 in numba is fastest as a tuple of floats (SSA values, no memory,
no reference counting): the plant kernels' scalar right-hand sides take and return such tuples
(:mod:`maglab.plants.kernel_api`). numba has no element-wise arithmetic on tuples, so the few
operations RK4 needs are generated here once per tuple size (straight-line code, inlined):

* :func:`axpy` ``x + a y``; :func:`rk4_combine` ``x + c (((k1 + 2 k2) + 2 k3) + k4)`` (the
  same operation order as :func:`maglab.plants.compiled.rk4_lanes`, so both give the same bits);
* :func:`add_at` ``t`` with ``v`` added to entry ``i`` (``i`` outside the tuple: unchanged),
  :func:`set_at` ``t`` with entry ``i`` replaced, :func:`get_at` ``t[i]`` (intrinsics: a
  select per entry, so that an index known only at run time costs no branch);
* :func:`load` the tuple of an array's first entries (zero-padded), :func:`store` back;
* :func:`generated` the maker of the per-size code (the families' column loaders use it).
"""

from __future__ import annotations

from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic, overload

__all__ = ["axpy", "rk4_combine", "add_at", "get_at", "set_at", "load", "store", "generated"]

_MADE: dict = {}
#: Compiled as functions of their own, not inlined by numba (its inlining of an overload
#: re-types the caller, which tripled the loop kernel's compile); LLVM inlines them.
_OPTIONS = {"error_model": "numpy", "nogil": True}


def generated(args: str, item: str, count: int, *, statements: bool = False, jit: bool = True):
    """A function of ``args`` built from the template ``item`` repeated for ``{k} = 0 ..
    count - 1``: the tuple of those expressions, or (``statements``) those statements in turn;
    compiled (``inline="always"``) unless ``jit=False`` (an ``overload``'s implementation).
    Made once per set of arguments."""
    key = (args, item, count, statements, jit)
    if key not in _MADE:
        parts = [item.format(k=k) for k in range(count)]
        if statements:
            body = "\n".join(f"    {p}" for p in parts) or "    pass"
        else:
            body = "    return (" + "".join(f"{p}, " for p in parts) + ")"
        namespace: dict = {}
        exec(f"def made({args}):\n{body}\n", namespace)  # noqa: S102 (our own templates)
        made = namespace["made"]
        _MADE[key] = njit(inline="always", error_model="numpy")(made) if jit else made
    return _MADE[key]


def _float_tuple(t) -> bool:
    return isinstance(t, types.UniTuple) and isinstance(t.dtype, types.Float)


def axpy(x, a, y):  # pragma: no cover - compiled code only
    """``x + a y`` element-wise (tuples of one size, ``a`` a float)."""
    raise NotImplementedError


def rk4_combine(x, c, k1, k2, k3, k4):  # pragma: no cover - compiled code only
    """``x + c (((k1 + 2 k2) + 2 k3) + k4)`` element-wise: RK4's update with ``c = h / 6``."""
    raise NotImplementedError


@overload(axpy, jit_options=_OPTIONS)
def _axpy(x, a, y):
    if _float_tuple(x) and _float_tuple(y) and x.count == y.count:
        return generated("x, a, y", "x[{k}] + a * y[{k}]", x.count, jit=False)
    return None


@overload(rk4_combine, jit_options=_OPTIONS)
def _rk4_combine(x, c, k1, k2, k3, k4):
    if _float_tuple(x) and all(_float_tuple(k) and k.count == x.count for k in (k1, k2, k3, k4)):
        return generated("x, c, k1, k2, k3, k4",
                         "x[{k}] + c * (k1[{k}] + 2.0 * k2[{k}] + 2.0 * k3[{k}] + k4[{k}])",
                         x.count, jit=False)
    return None


def _at(t, i, v, combine):
    """The ``(signature, codegen)`` of an intrinsic that replaces entry ``i`` of the float
    tuple ``t`` by ``combine(builder, t[i], v)``: one select per entry, no branch, no memory."""
    if not (_float_tuple(t) and isinstance(i, types.Integer) and isinstance(v, types.Number)):
        return None
    sig = t(t, i, v)

    def codegen(context, builder, signature, args):
        tup, idx, val = args
        idx = context.cast(builder, idx, signature.args[1], types.intp)
        val = context.cast(builder, val, signature.args[2], t.dtype)
        out = tup
        for k in range(t.count):
            item = builder.extract_value(tup, k)
            hit = builder.icmp_signed("==", idx, ir.Constant(idx.type, k))
            out = builder.insert_value(out, builder.select(hit, combine(builder, item, val),
                                                           item), k)
        return out

    return sig, codegen


@intrinsic
def add_at(typingctx, t, i, v):
    """``t`` with ``t[i] + v`` at ``i`` (an ``i`` outside the tuple changes nothing)."""
    return _at(t, i, v, lambda builder, item, val: builder.fadd(item, val))


@intrinsic
def get_at(typingctx, t, i):
    """``t[i]`` for an ``i`` known only at run time, as a chain of selects (numba's own
    ``t[i]`` is a switch: branches); an ``i`` outside the tuple gives ``t[0]``."""
    if not (_float_tuple(t) and isinstance(i, types.Integer)):
        return None
    sig = t.dtype(t, i)

    def codegen(context, builder, signature, args):
        tup, idx = args
        idx = context.cast(builder, idx, signature.args[1], types.intp)
        out = builder.extract_value(tup, 0)
        for k in range(1, t.count):
            hit = builder.icmp_signed("==", idx, ir.Constant(idx.type, k))
            out = builder.select(hit, builder.extract_value(tup, k), out)
        return out

    return sig, codegen


@intrinsic
def set_at(typingctx, t, i, v):
    """``t`` with ``v`` at ``i`` (an ``i`` outside the tuple changes nothing)."""
    return _at(t, i, v, lambda builder, item, val: val)


def load(a, count, j=0):  # pragma: no cover - compiled code only
    """The tuple of ``count`` (a literal int) floats ``a[k]`` (1-D ``a``) or ``a[k, j]`` (2-D),
    0 past the array's end."""
    raise NotImplementedError


def store(t, a, j=0):  # pragma: no cover - compiled code only
    """``a[k] = t[k]`` (1-D ``a``) or ``a[k, j] = t[k]`` (2-D) for every ``k`` in both."""
    raise NotImplementedError


@overload(load, jit_options=_OPTIONS)
def _load(a, count, j=0):
    if not (isinstance(a, types.Array) and isinstance(count, types.IntegerLiteral)):
        return None
    item = {1: "(a[{k}] if {k} < a.size else 0.0)",
            2: "(a[{k}, j] if {k} < a.shape[0] else 0.0)"}.get(a.ndim)
    return None if item is None else generated("a, count, j=0", item, count.literal_value,
                                               jit=False)


@overload(store, jit_options=_OPTIONS)
def _store(t, a, j=0):
    if not (_float_tuple(t) and isinstance(a, types.Array)):
        return None
    item = {1: "if {k} < a.size: a[{k}] = t[{k}]",
            2: "if {k} < a.shape[0]: a[{k}, j] = t[{k}]"}.get(a.ndim)
    return None if item is None else generated("t, a, j=0", item, t.count, statements=True,
                                               jit=False)
