"""The runtime-controller protocol and the pieces every controller shares.

A runtime controller (see ``ARCHITECTURE.md`` and the runtime contract) works in **absolute**
plant signals, SI:

- ``Ts`` [s]: the sampling period it runs at (``None`` only for a static state feedback
  designed in continuous time without a period: it has no memory, so any rate works);
- ``needs``: ``"state"`` (``step`` gets the state estimate ``x_hat``, shape ``(n,)``) or
  ``"output"`` (``step`` gets the measured outputs ``y``, shape ``(p,)``, position first);
- ``n_inputs``: the number of plant inputs it returns;
- ``reset()``; ``step(measurement, reference) -> u`` with ``reference`` the position
  reference [m] and ``u`` the absolute input ``(m,)``, clipped to ``[u_min, u_max]``.

Inside, every controller subtracts the operating point of its design model: ``x_op``,
``u_op`` and the output offset ``y_op = C x_op + D u_op``; the position reference is taken
relative to ``r_op = y_op[0]``. A controller also offers :meth:`ControllerBase.realization`,
its linear map (without saturation) from ``[measurement, reference]`` deviations to the input
deviation, which :mod:`maglab.control.loop` closes with a plant model to get closed-loop poles
and stability margins.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from maglab.errors import DesignError, ParameterError
from maglab.linear import LinearModel

__all__ = [
    "NEEDS",
    "Controller",
    "ControllerBase",
    "as_weight",
    "check_design_model",
    "input_limits",
    "operating_offsets",
    "runtime_period",
    "steady_state_targets",
]

#: Values of ``Controller.needs``.
NEEDS = ("state", "output")


@runtime_checkable
class Controller(Protocol):
    """What the simulator and the rig loop call (the runtime contract)."""

    Ts: float | None
    needs: str
    n_inputs: int

    def reset(self) -> None:
        """Forget the internal state (integrators, filters, past samples)."""
        ...

    def step(self, measurement, reference: float) -> np.ndarray:
        """One sample: the absolute input ``u`` (shape ``(m,)``) for this measurement."""
        ...


def check_design_model(model, *, who: str) -> LinearModel:
    """Raise :class:`DesignError` unless ``model`` is a :class:`LinearModel`."""
    if not isinstance(model, LinearModel):
        raise DesignError(
            f"{who}: needs a maglab.linear.LinearModel (from linearize()), got "
            f"{type(model).__name__}"
        )
    return model


def runtime_period(model: LinearModel, Ts, *, who: str, required: bool) -> float | None:
    """The runtime sampling period of a design on ``model``.

    A discrete model fixes it (``Ts`` must be ``None`` or equal ``model.dt``); a continuous
    model takes ``Ts`` (the period the continuous design is emulated at), which dynamic
    controllers (``required=True``) must have.
    """
    if Ts is not None:
        if not (isinstance(Ts, int | float | np.floating) and np.isfinite(Ts) and Ts > 0):
            raise ParameterError(f"{who}: Ts must be a positive period in seconds, got {Ts!r}")
        Ts = float(Ts)
    if model.is_discrete:
        if Ts is not None and not np.isclose(Ts, model.dt, rtol=1e-9, atol=0.0):
            raise ParameterError(
                f"{who}: Ts = {Ts:g} s differs from the discrete model's dt = {model.dt:g} s; "
                "omit Ts for a discrete design"
            )
        return float(model.dt)
    if Ts is None and required:
        raise DesignError(
            f"{who}: a continuous design model needs Ts= (the period the controller runs at), "
            "or pass a discretized model for a discrete design"
        )
    return Ts


def operating_offsets(model: LinearModel) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(x_op, u_op, y_op)`` of the model's operating point; zeros when ``model.op`` is None.

    ``y_op = C x_op + D u_op`` is the output at the operating point (the output offset).
    """
    n, m = model.n_states, model.n_inputs
    if model.op is None:
        x_op, u_op = np.zeros(n), np.zeros(m)
    else:
        x_op = np.asarray(model.op.x, dtype=float).copy()
        u_op = np.asarray(model.op.u, dtype=float).copy()
        if x_op.shape != (n,) or u_op.shape != (m,):
            raise DesignError(
                f"the model's operating point has x {x_op.shape}, u {u_op.shape}; the model has "
                f"{n} states and {m} inputs"
            )
    y_op = model.C @ x_op + model.D @ u_op
    return x_op, u_op, y_op


def input_limits(model: LinearModel, u_min, u_max, *, who: str) -> tuple[np.ndarray, np.ndarray]:
    """Absolute input bounds as arrays ``(m,)``; ``None`` means unbounded (``-inf``/``inf``)."""
    m = model.n_inputs

    def one(value, default, name):
        if value is None:
            return np.full(m, default)
        a = np.broadcast_to(np.asarray(value, dtype=float), (m,)).copy()
        if np.any(np.isnan(a)):
            raise ParameterError(f"{who}: {name} has NaN entries: {value!r}")
        return a

    lo, hi = one(u_min, -np.inf, "u_min"), one(u_max, np.inf, "u_max")
    if np.any(lo >= hi):
        raise ParameterError(f"{who}: needs u_min < u_max, got u_min={lo}, u_max={hi}")
    return lo, hi


def as_weight(value, size: int, *, name: str, who: str, definite: bool) -> np.ndarray:
    """A symmetric weight matrix ``(size, size)`` from a matrix, a diagonal or a scalar.

    ``definite=True`` requires it positive definite (``R``), otherwise semidefinite (``Q``).
    """
    a = np.asarray(value, dtype=float)
    if a.ndim == 0:
        a = np.full(size, float(a))
    if a.ndim == 1:
        if a.size != size:
            raise ParameterError(f"{who}: {name} diagonal needs {size} entries, got {a.size}")
        a = np.diag(a)
    if a.shape != (size, size):
        raise ParameterError(
            f"{who}: {name} must be {size}x{size} (or its diagonal), got {a.shape}"
        )
    if not np.all(np.isfinite(a)):
        raise ParameterError(f"{who}: {name} has non-finite entries")
    if not np.allclose(a, a.T, rtol=1e-10, atol=1e-12 * max(1.0, np.abs(a).max())):
        raise ParameterError(f"{who}: {name} must be symmetric")
    a = 0.5 * (a + a.T)
    ev = np.linalg.eigvalsh(a)
    scale = max(1.0, float(np.abs(ev).max()))
    if definite and ev.min() <= 0:
        raise ParameterError(f"{who}: {name} must be positive definite, eigenvalues {ev}")
    if not definite and ev.min() < -1e-12 * scale:
        raise ParameterError(f"{who}: {name} must be positive semidefinite, eigenvalues {ev}")
    return a


def steady_state_targets(model: LinearModel) -> tuple[np.ndarray, np.ndarray]:
    """``(Nx, Nu)``: the state and input deviations that hold the position output at +1.

    Solves ``[A - I*, B; C1, D1] [Nx; Nu] = [0; 1]`` (``A`` for continuous, ``A - I`` for
    discrete models; ``C1, D1`` the first, position, output row), the steady-state target
    behind the reference gain of pole placement and LQR tracking (``N = Nu + K Nx``). With more
    inputs than one the system is underdetermined and the minimum-norm solution is used.
    Raises :class:`DesignError` when the position cannot be held (a zero at ``s = 0``).
    """
    n, m = model.n_states, model.n_inputs
    A = model.A - np.eye(n) if model.is_discrete else model.A
    M = np.block([[A, model.B], [model.C[:1], model.D[:1]]])
    rhs = np.zeros(n + 1)
    rhs[n] = 1.0
    sol, *_ = np.linalg.lstsq(M, rhs, rcond=None)
    if not np.allclose(M @ sol, rhs, atol=1e-9 * max(1.0, np.abs(M).max())):
        raise DesignError(
            "steady_state_targets: the position output cannot be held at a new reference "
            "(the plant has a zero at steady state)"
        )
    return sol[:n], sol[n:n + m]


class ControllerBase:
    """Shared machinery of maglab's runtime controllers (not for direct use).

    Attributes
    ----------
    method : str
        Name of the design method (``"lqr"``, ``"pid"``, ...).
    Ts : float | None
        Sampling period [s].
    needs : str
        ``"state"`` or ``"output"``.
    n_inputs : int
        Number of plant inputs ``m``.
    model : LinearModel
        The design model (continuous or discrete), deviations from ``model.op``.
    x_op, u_op, y_op : np.ndarray
        Operating point offsets (see :func:`operating_offsets`); ``r_op = y_op[0]``.
    u_min, u_max : np.ndarray
        Input bounds ``(m,)`` (``-inf``/``inf`` when unbounded).
    closed_loop_poles : np.ndarray
        Closed-loop poles of the design in its own domain (s-plane for a continuous design,
        z-plane for a discrete one).
    last_info : dict
        Diagnostics of the last step (``"saturated"``: bool).
    """

    method: str = ""
    needs: str = "state"

    def __init__(self, *, model: LinearModel, Ts: float | None, u_min, u_max) -> None:
        self.model = model
        self.Ts = Ts
        self.n_inputs = model.n_inputs
        self.x_op, self.u_op, self.y_op = operating_offsets(model)
        self.r_op = float(self.y_op[0])
        self.u_min, self.u_max = input_limits(model, u_min, u_max, who=self.method)
        self.closed_loop_poles = np.array([], dtype=complex)
        self.last_info: dict = {}

    # ------------------------------------------------------------------ runtime helpers
    @property
    def measurement_size(self) -> int:
        """Length of the ``measurement`` vector ``step`` expects (``n`` or ``p``)."""
        return self.model.n_states if self.needs == "state" else self.model.n_outputs

    @property
    def measurement_names(self) -> tuple[str, ...]:
        return self.model.state_names if self.needs == "state" else self.model.output_names

    def _measurement(self, value) -> np.ndarray:
        a = np.asarray(value, dtype=float)
        if a.ndim == 0:
            a = a.reshape(1)
        size = self.measurement_size
        if a.shape != (size,):
            what = "state estimate" if self.needs == "state" else "measured outputs"
            raise ParameterError(
                f"{self.method}: step() needs the {what} ({', '.join(self.measurement_names)}) "
                f"of shape ({size},), got shape {a.shape}"
            )
        return a

    def _saturate(self, u: np.ndarray) -> np.ndarray:
        """Clip to the bounds and record whether it saturated (``last_info``)."""
        u_sat = np.minimum(np.maximum(u, self.u_min), self.u_max)
        self.last_info = {"saturated": bool(np.any(u_sat != u)), "u_unclipped": u}
        return u_sat

    def reset(self) -> None:  # pragma: no cover - overridden
        raise NotImplementedError

    def step(self, measurement, reference: float) -> np.ndarray:  # pragma: no cover
        raise NotImplementedError

    # ------------------------------------------------------------------ linear analysis
    def realization(self) -> LinearModel:
        """The controller's linear map, without saturation, in deviations.

        Inputs ``[measurement - offset, reference - r_op]`` (``n`` or ``p`` entries, then one),
        outputs ``u - u_op`` (``m``). Discrete with ``dt = Ts`` when the controller has a
        period; otherwise continuous (designs made in continuous time without ``Ts``).
        """
        A, B, C, D = self._realization_matrices(discrete=self.Ts is not None)
        names = tuple(self.measurement_names) + ("r",)
        return LinearModel(
            A=A, B=B, C=C, D=D, dt=self.Ts,
            input_names=names, output_names=self.model.input_names,
            state_names=tuple(f"c{i}" for i in range(np.asarray(A).shape[0])),
        )

    def _realization_matrices(self, *, discrete: bool):  # pragma: no cover - overridden
        raise NotImplementedError

    #: Whether ``step`` is exactly the discrete realization followed by the output clip (no
    #: anti-windup, scheduling or internal use of the saturated input); subclasses decide.
    linear_runtime: bool = False

    def linear_form(self):
        """The :class:`~maglab.linear.forms.ControllerForm` of the runtime, for the
        simulator's compiled loop; ``None`` when ``step`` is not linear up to the clip."""
        if not self.linear_runtime or self.Ts is None:
            return None
        from maglab.linear.forms import ControllerForm

        A, B, C, D = (np.atleast_2d(np.asarray(a, dtype=float))
                      for a in self._realization_matrices(discrete=True))
        offset = self.x_op if self.needs == "state" else self.y_op
        return ControllerForm(
            Ac=A, Bc=B, Cc=C, Dc=D, w0=np.concatenate([offset, [self.r_op]]), u0=self.u_op,
            xc0=np.zeros(A.shape[0]), u_min=self.u_min,
            u_max=self.u_max,
        )

    def _static(self, D: np.ndarray):
        """Matrices of a memoryless realization ``u = D [measurement; r]``."""
        D = np.atleast_2d(np.asarray(D, dtype=float))
        return np.zeros((0, 0)), np.zeros((0, D.shape[1])), np.zeros((D.shape[0], 0)), D

    def __repr__(self) -> str:
        period = "continuous" if self.Ts is None else f"Ts={self.Ts:g} s"
        return f"{type(self).__name__}(method={self.method!r}, {period}, needs={self.needs!r})"
