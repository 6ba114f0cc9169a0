"""The generic entry points of the compiled plant kernels, implemented by each family.

A family's kernel module (named in its :class:`~maglab.plants.family.PlantFamily` record)
defines a *kind*: a small namedtuple class whose instances select the family (and its model
variant, as runtime fields) in compiled code, and registers, with ``numba.extending.overload``
keyed on that class, the functions below. numba then picks the family's code from the type of
``kind`` when it compiles a caller: a caller is specialised per family (its disk cache entry is
keyed by the kind's class), and a kind that no family registered is a typing error, never
another family's physics.

A family writes its right-hand side once, in scalar form: a compiled (``inline="always"``)
function of tuples of floats, ``f(th, x, u) -> dx``; both entry points below are built on it.

* ``state_rhs(kind, th, x, u) -> dx``: one state, as tuples (``th`` the parameter vector, ``x``
  the state, ``u`` the input, padded with zeros to the kind's sizes; ``dx`` has the state's
  size): registers and no memory, what the one-state RK4
  (:func:`maglab.plants.compiled.rk4_state`) and the single run's loop call.
* ``theta_tuple(kind, theta, j=0)``, ``state_tuple(kind, x, j=0)``, ``input_tuple(kind, u,
  j=0)``: those tuples from 1-D arrays, or from column ``j`` of 2-D ones (entries past an
  array's end are 0).
* ``lanes_rhs(kind, TH, X, U, K)``: ``K[:, j] = f(X[:, j], U[:, j])`` with parameters
  ``TH[:, j]`` for every lane ``j`` (structure of arrays ``(n, L)``, ``(m, L)``, ``(q, L)``),
  one loop over the lanes that LLVM vectorises; compiled as a function of its own (called).
* ``lane_jacobian(kind, th, x, u, A)``: ``df/dx`` into ``A (n, n)`` for one state.

:func:`is_kind` is the test every overload uses. :func:`register_rhs` registers the first
three and ``lanes_rhs`` from a family's ``f``; a family with model variants (Inteco) registers
``state_rhs`` and ``lanes_rhs`` itself (its lanes loop chosen per variant, on an array
transcription of the same equations: built on the tuples, its four SIMD loops doubled the
compile) and the tuples with :func:`register_tuples`.
"""

from __future__ import annotations

from numba import types
from numba.extending import overload

from maglab.plants.state_tuples import generated, load

__all__ = ["STATE_RHS_OPTIONS", "state_rhs", "theta_tuple", "state_tuple", "input_tuple",
           "lanes_rhs", "lane_jacobian", "is_kind", "register_rhs", "register_tuples", "column",
           "store_column"]


#: numba options of every family's ``state_rhs``: LLVM inlines it into its callers
#: (``forceinline``; by its own size it would stay a call, four per RK4 step, each passing
#: the tuples through memory: the single run's loop took 1.3x longer) without numba's own
#: inlining (which re-types the caller).
STATE_RHS_OPTIONS = {"error_model": "numpy", "nogil": True, "forceinline": True}


def state_rhs(kind, th, x, u):  # pragma: no cover - compiled code only
    """See the module docstring (implemented per family by ``overload``)."""
    raise NotImplementedError("maglab.plants.kernel_api.state_rhs runs in compiled code only")


def theta_tuple(kind, theta, j=0):  # pragma: no cover - compiled code only
    """See the module docstring (registered per family by :func:`register_tuples`)."""
    raise NotImplementedError("maglab.plants.kernel_api.theta_tuple runs in compiled code only")


def state_tuple(kind, x, j=0):  # pragma: no cover - compiled code only
    """See the module docstring (registered per family by :func:`register_tuples`)."""
    raise NotImplementedError("maglab.plants.kernel_api.state_tuple runs in compiled code only")


def input_tuple(kind, u, j=0):  # pragma: no cover - compiled code only
    """See the module docstring (registered per family by :func:`register_tuples`)."""
    raise NotImplementedError("maglab.plants.kernel_api.input_tuple runs in compiled code only")


def lanes_rhs(kind, TH, X, U, K):  # pragma: no cover - compiled code only
    """See the module docstring (implemented per family by ``overload``)."""
    raise NotImplementedError("maglab.plants.kernel_api.lanes_rhs runs in compiled code only")


def lane_jacobian(kind, th, x, u, A):  # pragma: no cover - compiled code only
    """See the module docstring (implemented per family by ``overload``)."""
    raise NotImplementedError("maglab.plants.kernel_api.lane_jacobian runs in compiled code only")


def is_kind(kind, cls) -> bool:
    """Whether the numba type ``kind`` is the namedtuple class ``cls`` (inside ``overload``)."""
    return isinstance(kind, types.BaseNamedTuple) and kind.instance_class is cls


def column(count: int):
    """Compiled ``A, j -> (A[0, j], .., A[count - 1, j])`` (``A`` has at least ``count`` rows)."""
    return generated("A, j", "A[{k}, j]", count)


def store_column(count: int):
    """Compiled ``r, K, j``: ``K[k, j] = r[k]`` for ``k < count``."""
    return generated("r, K, j", "K[{k}, j] = r[{k}]", count, statements=True)


def register_tuples(kind_class, *, theta_size: int, states: int, inputs: int) -> None:
    """Register ``theta_tuple``, ``state_tuple`` and ``input_tuple`` for ``kind_class``: the
    tuples of ``theta_size``, ``states`` and ``inputs`` floats (zero-padded) of arrays."""
    for entry, count in ((theta_tuple, theta_size), (state_tuple, states), (input_tuple, inputs)):
        _register_loader(entry, kind_class, count)


def _register_loader(entry, kind_class, count: int) -> None:
    """``entry(kind, a, j=0) -> load(a, count, j)`` for ``kind_class`` (``count`` written into
    the implementation's source: ``load`` needs it as a literal)."""
    namespace = {"load": load}
    exec(f"def impl(kind, a, j=0):\n    return load(a, {int(count)}, j)\n",  # noqa: S102
         namespace)
    impl = namespace["impl"]

    @overload(entry, jit_options={"error_model": "numpy", "nogil": True})
    def _typer(kind, a, j=0):
        return impl if is_kind(kind, kind_class) else None


def register_rhs(kind_class, f, *, theta_size: int, states: int, inputs: int) -> None:
    """Register ``state_rhs``, ``lanes_rhs`` and the tuples for ``kind_class`` from
    ``f(th, x, u)``, a compiled (``inline="always"``) function of float tuples of sizes
    ``theta_size``, ``states``, ``inputs`` returning ``states`` derivatives."""
    register_tuples(kind_class, theta_size=theta_size, states=states, inputs=inputs)
    th_col, x_col, u_col = column(theta_size), column(states), column(inputs)
    store = store_column(states)

    @overload(state_rhs, jit_options=STATE_RHS_OPTIONS)
    def _state(kind, th, x, u):
        if not is_kind(kind, kind_class):
            return None
        return lambda kind, th, x, u: f(th, x, u)

    @overload(lanes_rhs, jit_options={"error_model": "numpy", "nogil": True})
    def _lanes(kind, TH, X, U, K):
        if not is_kind(kind, kind_class):
            return None

        def impl(kind, TH, X, U, K):
            for j in range(X.shape[1]):
                store(f(th_col(TH, j), x_col(X, j), u_col(U, j)), K, j)

        return impl
