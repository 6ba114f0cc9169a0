"""A compiled kernel's read-only records in four arrays: one call touches four, not fifty.

A call into a numba kernel unboxes every array it is given, and a namedtuple's type is
found field by field: the single run's kernel took 26 us a call for its ~60 arrays on a
warm heap and 80-100 us after a collection (``benchmarks/bench_sim.py`` times every route
from a collected heap). :func:`pack` copies a tree of (named) tuples of arrays and scalars
into three buffers by kind (float64, int64, bool) and a ``meta`` int64 array of where each
leaf is; :func:`unpacker` compiles, per tree :func:`layout`, the function that rebuilds the
tree from them inside compiled code: views of the buffers (reshaped to the leaves' shapes)
and their scalars, the same types but for the arrays' read-only flag.

The leaves: C-contiguous float64, int64 and bool arrays of any dimension, and Python or
NumPy ints, floats and bools.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from maglab.errors import ParameterError

__all__ = ["Packed", "pack", "layout", "unpacker"]

_KINDS = {np.dtype(np.float64): "f", np.dtype(np.int64): "i", np.dtype(np.bool_): "b"}


class Packed(NamedTuple):
    """:func:`pack`'s buffers: ``floats``, ``ints``, ``flags`` (every leaf's entries in
    order) and ``meta`` (per array leaf: its start, its stop, its shape; per scalar leaf: its
    index in its buffer), and the tree's :func:`layout`."""

    floats: np.ndarray
    ints: np.ndarray
    flags: np.ndarray
    meta: np.ndarray
    layout: tuple


def _leaf_kind(value) -> tuple[str, int]:
    """``(kind, ndim)`` of a leaf: ``f``/``i``/``b`` with the array's ndim, or 0 for a
    scalar."""
    if isinstance(value, np.ndarray):
        kind = _KINDS.get(value.dtype)
        if kind is None or not value.flags.c_contiguous:
            raise ParameterError(f"pack: arrays must be C-contiguous float64, int64 or bool, "
                                 f"got {value.dtype} (contiguous: {value.flags.c_contiguous})")
        return kind, value.ndim
    if isinstance(value, bool | np.bool_):
        return "b", 0
    if isinstance(value, int | np.integer):
        return "i", 0
    if isinstance(value, float | np.floating):
        return "f", 0
    raise ParameterError(f"pack: a leaf must be an array or a number, got "
                         f"{type(value).__name__}")


def layout(tree) -> tuple:
    """The structure of ``tree`` that :func:`unpacker` compiles for: per tuple its class
    (``tuple`` or the namedtuple's) and its entries, per leaf its ``(kind, ndim)``."""
    if isinstance(tree, tuple):
        return (type(tree), tuple(layout(v) for v in tree))
    return _leaf_kind(tree)


def pack(tree) -> Packed:
    """The buffers of ``tree`` (a tuple or namedtuple of them, arrays and numbers): copies,
    so that the caller's arrays stay its own."""
    parts = {"f": [], "i": [], "b": []}
    sizes = {"f": 0, "i": 0, "b": 0}
    meta: list[int] = []

    def walk(node):
        if isinstance(node, tuple):
            for v in node:
                walk(v)
            return
        kind, ndim = _leaf_kind(node)
        flat = np.ravel(np.asarray(node))
        start = sizes[kind]
        parts[kind].append(flat)
        sizes[kind] += flat.size
        meta.append(start)
        if ndim:
            meta.append(start + flat.size)
            meta.extend(int(d) for d in node.shape)

    walk(tree)
    dtypes = {"f": np.float64, "i": np.int64, "b": np.bool_}
    floats, ints, flags = (np.concatenate(parts[k]).astype(dtypes[k]) if parts[k]
                           else np.zeros(1, dtype=dtypes[k]) for k in "fib")
    return Packed(floats, ints, flags, np.array(meta or [0], dtype=np.int64), layout(tree))


_UNPACKERS: dict = {}


def unpacker(tree_layout: tuple):
    """The compiled ``unpack(floats, ints, flags, meta)`` that rebuilds a tree of
    ``tree_layout`` from :func:`pack`'s buffers (views; compiled once per layout and
    process, inlined into its caller)."""
    found = _UNPACKERS.get(tree_layout)
    if found is not None:
        return found
    namespace: dict = {}
    at = [0]

    def expression(node) -> str:
        if isinstance(node[0], type):
            cls, entries = node
            inner = ", ".join(expression(e) for e in entries)
            if cls is tuple:
                return f"({inner}{',' if len(entries) == 1 else ''})"
            name = f"C{len(namespace)}"
            namespace[name] = cls
            return f"{name}({inner})"
        kind, ndim = node
        buffer = {"f": "floats", "i": "ints", "b": "flags"}[kind]
        m = at[0]
        if ndim == 0:
            at[0] += 1
            return f"{buffer}[meta[{m}]]"
        at[0] += 2 + ndim
        view = f"{buffer}[meta[{m}]:meta[{m + 1}]]"
        if ndim == 1:
            return view
        shape = ", ".join(f"meta[{m + 2 + d}]" for d in range(ndim))
        return f"{view}.reshape(({shape}))"

    body = expression(tree_layout)
    source = f"def unpack(floats, ints, flags, meta):\n    return {body}\n"
    exec(compile(source, "<maglab.sim.packed_records>", "exec"), namespace)  # noqa: S102
    compiled = njit(inline="always", error_model="numpy")(namespace["unpack"])
    if len(_UNPACKERS) >= 64:
        _UNPACKERS.clear()
    _UNPACKERS[tree_layout] = compiled
    return compiled
