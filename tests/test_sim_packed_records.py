"""``sim.packed_records``: a tree of records packed into four arrays and rebuilt in compiled
code gives back every leaf, with its shape, dtype and value; bad leaves are refused by name."""

from collections import namedtuple

import numpy as np
import pytest
from numba import njit

from maglab.errors import ParameterError
from maglab.sim.packed_records import layout, pack, unpacker

Inner = namedtuple("Inner", ["matrix", "index", "on", "count"])
Outer = namedtuple("Outer", ["inner", "cube", "flags", "rate", "empty"])


def _tree(seed: int):
    rng = np.random.default_rng(seed)
    return (Outer(Inner(rng.standard_normal((3, 2)), np.arange(4, dtype=np.int64) * 3,
                        True, 7),
                  rng.standard_normal((1, 2, 3)), rng.random(5) > 0.5, 0.25,
                  np.zeros((1, 0, 2))),
            rng.standard_normal(6))


@njit
def _through(unpack, floats, ints, flags, meta):
    (outer, vector) = unpack(floats, ints, flags, meta)
    return (outer.inner.matrix.copy(), outer.inner.index.copy(), outer.inner.on,
            outer.inner.count, outer.cube.copy(), outer.flags.copy(), outer.rate,
            outer.empty.shape, vector.copy())


def test_every_leaf_comes_back_from_compiled_code():
    tree = _tree(1)
    packed = pack(tree)
    assert packed.layout == layout(tree)
    got = _through(unpacker(packed.layout), packed.floats, packed.ints, packed.flags,
                   packed.meta)
    (outer, vector) = tree
    want = (outer.inner.matrix, outer.inner.index, True, 7, outer.cube, outer.flags, 0.25,
            (1, 0, 2), vector)
    for g, w in zip(got, want, strict=True):
        if isinstance(w, np.ndarray):
            assert g.dtype == w.dtype and g.shape == w.shape
            np.testing.assert_array_equal(g, w)
        else:
            assert g == w
    # a copy: the caller's arrays stay its own
    outer.inner.matrix[0, 0] = 99.0
    assert packed.floats[0] != 99.0
    # the same layout, other values: the same compiled unpacker
    assert unpacker(pack(_tree(2)).layout) is unpacker(packed.layout)


def test_bad_leaves_are_refused_by_name():
    with pytest.raises(ParameterError, match="C-contiguous float64, int64 or bool"):
        pack((np.zeros((3, 3))[:, 0],))
    with pytest.raises(ParameterError, match="C-contiguous float64, int64 or bool"):
        pack((np.zeros(3, dtype=np.float32),))
    with pytest.raises(ParameterError, match="a leaf must be an array or a number, got str"):
        pack(("x",))
