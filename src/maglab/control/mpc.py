"""Linear model predictive control on an exact QP solver (seed 001 section 7.3).

At every sample the controller solves (seed 001 eqs 84-87, in deviations from the
steady-state target of the reference)::

    min  sum_{k=0}^{N-1} (dx_k' Q dx_k + du_k' R du_k) + dx_N' P dx_N
         + rho sum_{k=1}^{N} (s_k + s_k^2)
    s.t. dx_{k+1} = A dx_k + B du_k,   dx_0 = x_hat - x_s,
         u_min <= u_k <= u_max                                (hard),
         x_min - s_k <= x_k <= x_max + s_k, s_k >= 0, k = 1..N  (soft),
         u_k = u_{Nc-1} for k >= Nc                           (control horizon: moves held)

and applies the first move. Differences from the report's eq. (85), on purpose: the input is
weighted around its target ``u_s`` (the report weights ``u_k`` itself, which leaves an offset
whenever the reference moves the holding input away from the operating point), and the
terminal state is weighted by the discrete Riccati matrix ``P`` (``terminal="riccati"``), so
that with inactive constraints and ``Nc = N`` the MPC is exactly the infinite-horizon LQ law.
``terminal="none"`` weights it by ``Q``, the report's cost.

Soft state bounds: a slack per bounded state and step with the exact-penalty cost
``rho (s + s^2)``, ``s`` in the state's SI unit and ``rho = soft_state_weight``. The QP is
then feasible from any state; the linear term keeps the bounds exact while their multipliers
stay below ``rho``.

Tracking and offset-free action (``offset_free="disturbance"``): the steady-state target
``(x_s, u_s)`` solves ``x_s = A x_s + B u_s + d``, ``C_z x_s + D_z u_s = r`` for the position
reference ``r``, where ``d`` is a constant *state disturbance* (``n`` entries, ``B_d = I``)
estimated from the one-step prediction error of the model,
``e_k = x_k - A x_{k-1} - B u_{k-1}``, by the first-order filter ``d <- d + gain (e_k - d)``.
It covers a constant input disturbance (``d = B w``) and any constant model mismatch at
steady state: with ``n`` disturbances and ``n`` measured states the prediction error vanishes
at a closed-loop steady state, and then ``x - x_s`` obeys the nominal loop ``A - B K`` and must
be zero, hence no offset (Muske & Badgwell 2002, Pannocchia & Rawlings 2003). The input
applied over the previous sample is taken to be the one this controller returned.
``offset_free="none"`` keeps ``d = 0`` (no offset only on a perfect model).

Numerics: the QP (:mod:`maglab.control.mpc_qp`) is set up once in internally scaled
variables, ``x = S_x xi``, ``u = S_u nu`` with ``S_x = diag(P)^-1/2`` and
``S_u = diag(R + B' P B)^-1/2``, so that every variable costs O(1) per unit and a solver's
absolute tolerances mean the same for a position in metres and a current in amperes. Each
step only evaluates ``q = q0 + Gq v``, ``l = l0 + G v``, ``u = u0 + G v`` (dense matrix-vector
products) and hands the vectors to the solver; the matrices never change after setup.

Solvers (``solver=``, :mod:`maglab.control.qp_solvers`): DAQP's dual active-set method by
default, on the condensed QP with the slacks as DAQP soft constraints, so the rig's design
(N = 100, Nc = 10) is a 10-variable QP; an active-set method ends at the exact solution of its
final active set, which is then polished (the active bounds set exactly), so the first move
matches an exact (KKT-certified) solution to 1e-12 and never leaves the input bounds, from a
cold start as in closed loop (``tests/test_mpc_solvers.py``). OSQP (ADMM, tuned: eps_abs 1e-6,
polishing, adaptive rho, warm start) and ProxQP (dense) remain selectable; they are exact to
1e-7..1e-10 with polishing or tight tolerances, but need hundreds of iterations from a cold
start on the rig's design (``benchmarks/bench_mpc.py`` measures all three side by side).

Condensed by default, sparse on request (``formulation=``, OSQP or ProxQP): with the states
eliminated, the default design has 40 variables (moves and slacks; DAQP's form 20) and 80
constraint rows instead of 103 and 143. The dense prediction blocks grow like
``|lambda_max(A)|^N`` (1.04^100 = 50 for the rig at 1 ms), harmless at these horizons; the
condensed Hessian's conditioning is checked at design time, and the sparse form, whose KKT
system stays banded and linear in ``N``, is the one for long horizons.

Fallback: a failed or unfinished solve applies the clipped LQ law; every fallback is counted
(:meth:`MpcController.diagnostics`, in ``simulate``'s ``Trajectory.info`` and ``maglab
simulate --json`` as ``controller_diagnostics``).
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping

import numpy as np
import scipy.linalg

from maglab.control.base import ControllerBase
from maglab.control.mpc_qp import (
    QP_FORMULATIONS,
    MpcQp,
    build_condensed_qp,
    build_sparse_qp,
    prediction_matrices,
)
from maglab.control.mpc_step import mpc_finish_packed, mpc_prepare_packed, pack
from maglab.control.qp_solvers import (
    DEFAULT_SOLVER,
    DEFAULT_SOLVER_SETTINGS,
    QP_SOLVERS,
    DaqpBackend,
    make_backend,
)
from maglab.errors import DesignError, ParameterError
from maglab.linear.checks import (
    as_weight,
    check_period,
    operating_offsets,
    runtime_period,
    sort_poles,
)
from maglab.linear.riccati import solve_riccati

__all__ = [
    "MpcController",
    "design_mpc",
    "table7_constraints",
    "TABLE7",
    "OFFSET_FREE_METHODS",
    "TERMINAL_COSTS",
    "QP_SOLVERS",
    "DEFAULT_SOLVER",
    "DEFAULT_SOLVER_SETTINGS",
]

#: Accepted ``offset_free`` values of :func:`design_mpc`.
OFFSET_FREE_METHODS = ("disturbance", "none")
#: Accepted ``terminal`` values of :func:`design_mpc`.
TERMINAL_COSTS = ("riccati", "none")

#: Seed 001 Table 7, "Constraints for the MPC controller": position [m] and control (PWM
#: duty cycle) ranges ``(min, max)``.
TABLE7 = {"position": (0.0, 0.020), "control": (0.0, 1.0)}

def table7_constraints(model) -> dict:
    """The bounds of seed 001 Table 7 as :func:`design_mpc` keywords for ``model``.

    Position ``0 <= z <= 20 mm`` on the model's first state named ``z`` (else the state the
    position output reads) and every input (duty cycle) in ``[0, 1]``.

    Returns
    -------
    dict
        ``u_min``, ``u_max`` (shape ``(m,)``), ``x_min``, ``x_max`` (mappings by state name).
    """
    name = "z" if "z" in model.state_names else model.state_names[_position_state(model)]
    lo, hi = TABLE7["position"]
    ulo, uhi = TABLE7["control"]
    m = model.n_inputs
    return {
        "u_min": np.full(m, ulo),
        "u_max": np.full(m, uhi),
        "x_min": {name: lo},
        "x_max": {name: hi},
    }


def _position_state(model) -> int:
    row = np.abs(np.asarray(model.C)[0])
    return int(np.argmax(row))


# ----------------------------------------------------------------------------- validation
def _bound_vector(name: str, value, names, default: float) -> np.ndarray:
    size = len(names)
    out = np.full(size, default)
    if value is None:
        return out
    if isinstance(value, Mapping):
        for key, v in value.items():
            if key not in names:
                raise ParameterError(
                    f"design_mpc: {name} names unknown signal {key!r}; allowed: {', '.join(names)}"
                )
            out[names.index(key)] = default if v is None else float(v)
        return out
    arr = np.asarray(value, dtype=object)
    if arr.ndim == 0:
        arr = np.full(size, arr.item(), dtype=object)
    if arr.shape != (size,):
        raise ParameterError(f"design_mpc: {name} needs {size} entries, got shape {arr.shape}")
    return np.array([default if v is None else float(v) for v in arr], dtype=float)


def _target_map(A, B, Cz, Dz, R) -> np.ndarray:
    """The matrix ``M`` with ``[x_s; u_s] = M [-d; r]`` (deviations from the operating point).

    Solves ``(A - I) x_s + B u_s = -d``, ``C_z x_s + D_z u_s = r``; with one input and one
    tracked output the system is square and solved directly; with more inputs the smallest
    ``u_s' R u_s`` solution is taken (KKT system).
    """
    n, m = B.shape
    E = np.block([[A - np.eye(n), B], [Cz[None, :], Dz[None, :]]])
    if E.shape[0] == E.shape[1]:
        if np.linalg.cond(E) > 1e12:
            raise DesignError(
                "design_mpc: no steady state for a position reference (the model has a zero at "
                "z = 1 or is not controllable in position)"
            )
        return np.linalg.inv(E)
    H = np.zeros((n + m, n + m))
    H[n:, n:] = R
    H[:n, :n] = 1e-12 * np.eye(n)
    K = np.block([[H, E.T], [E, np.zeros((E.shape[0], E.shape[0]))]])
    if np.linalg.cond(K) > 1e14 or np.linalg.matrix_rank(E) < E.shape[0]:
        raise DesignError("design_mpc: no steady state for a position reference")
    rhs = np.vstack([np.zeros((n + m, E.shape[0])), np.eye(E.shape[0])])
    return np.linalg.solve(K, rhs)[: n + m]


# ----------------------------------------------------------------------------- runtime
class MpcController(ControllerBase):
    """Runtime linear MPC (build it with :func:`design_mpc`).

    Controller contract: ``Ts`` [s], ``needs == "state"``, ``n_inputs``; :meth:`reset`;
    :meth:`step` ``(x_hat, reference) -> u`` with the absolute state estimate ``x_hat``
    ``(n,)`` and the absolute position reference [m]; returns the absolute input ``(m,)``
    clipped to ``[u_min, u_max]``.

    Attributes
    ----------
    model : LinearModel
        The discrete design model (``dt == Ts``).
    horizon, control_horizon : int
        Prediction steps ``N`` and control moves ``Nc``.
    Q, R, P_terminal : np.ndarray
        Stage weights and terminal weight.
    K_terminal : np.ndarray
        LQ gain ``(m, n)`` of the discrete Riccati equation (``u = u_s - K (x - x_s)``): the
        unconstrained law the terminal cost stands for and the fallback law.
    poles : np.ndarray
        Eigenvalues of ``A - B K_terminal`` (z-plane), slowest first: the closed-loop poles
        while no constraint is active (with ``terminal="riccati"`` and ``Nc == N``).
    K_unconstrained : np.ndarray
        The first move of the MPC itself when no constraint is active, ``(m, n)``; equal to
        ``K_terminal`` for ``terminal="riccati"`` and ``Nc == N``.
    u_min, u_max, x_min, x_max : np.ndarray
        Absolute bounds (``+-inf`` for none).
    x_scale, u_scale : np.ndarray
        The internal QP scaling ``S_x`` ``(n,)`` and ``S_u`` ``(m,)`` (module docstring).
    formulation : str
        ``"condensed"`` or ``"sparse"``.
    solver : str
        The QP solver, one of :data:`QP_SOLVERS` (:mod:`maglab.control.qp_solvers`).
    solver_settings : dict
        The solver's settings in use (its library's keywords).
    solve_times : list[float]
        Wall time of every :meth:`step` [s] since the last :meth:`reset`.
    last_info : dict
        Of the last step: ``status`` (the solver's status text, or the reason of a fallback),
        ``iterations``, ``fallback`` (bool), ``solve_time`` (the solver's own [s]),
        ``max_violation`` (largest soft-constraint slack in the predictions, SI),
        ``u_unclipped`` (the first move before the final clip to the bounds), and the
        solver's extras: OSQP's ``status_val``, ``objective`` (scaled units, up to a
        constant) and ``rho_updates`` (adaptive step-size changes, each a re-factorization;
        ``solver_settings={"adaptive_rho": False}`` turns them off); DAQP's ``exitflag`` and
        ``polished`` (the moves re-solved on the final active set, bounds exact).
    """

    needs = "state"

    def __init__(self, *, model, qp: MpcQp, backend, Q, R, P, K, K_mpc,
                 x_op, u_op, y_op, target_map, x_scale, u_scale, u_min, u_max, x_min, x_max,
                 offset_free: str, disturbance_gain: float):
        self.method = "mpc"
        super().__init__(model=model, Ts=float(model.dt), u_min=u_min, u_max=u_max)
        self.n_states = model.n_states
        self.horizon, self.control_horizon = qp.N, qp.Nc
        self.Q, self.R, self.P_terminal, self.K_terminal = Q, R, P, K
        self.K_unconstrained = K_mpc
        A, B = np.asarray(model.A), np.asarray(model.B)
        self.poles = np.linalg.eigvals(A - B @ K)
        self.unconstrained_closed_loop_poles = sort_poles(np.linalg.eigvals(A - B @ K_mpc),
                                                          discrete=True)
        self.u_min, self.u_max, self.x_min, self.x_max = u_min, u_max, x_min, x_max
        self.offset_free = offset_free
        self.formulation = qp.formulation
        self.x_scale, self.u_scale = x_scale.copy(), u_scale.copy()
        self.disturbance_gain = float(disturbance_gain)
        self.solver = backend.name
        self.solver_settings = dict(backend.settings)
        self._qp = qp
        self._A, self._B = A, B
        self._x_op, self._u_op, self._y_op = x_op, u_op, y_op
        n = self.n_states
        self._M = target_map  # [x_s; u_s] = M [-d; r - y_op]
        self._Md = np.ascontiguousarray(target_map[:, :n])
        self._Mr = np.ascontiguousarray(target_map[:, n])
        self._Su = u_scale
        # Bounds are affine in v = [(dx - x_s)/S_x, x_s/S_x, u_s/S_u]; with t = [x_s; u_s] =
        # M [-d; r]: off = G v = Wx dx + Wd d + wr r (all precomputed, dense and small).
        self._Wx, self._Wd, self._wr = _affine_in_measurement(qp.G, target_map, x_scale, u_scale)
        self._update_q = qp.needs_q_update
        self._Wqx, self._Wqd, self._wqr = _affine_in_measurement(qp.Gq, target_map, x_scale,
                                                                  u_scale)
        self._q0 = qp.q0
        self._iu = qp.u_start
        self._s_slice = qp.s_slice
        self._s_scale = np.tile(x_scale[qp.soft_index], qp.N)  # QP slack -> SI
        self._has_soft = qp.ns > 0
        # the solvers treat |bound| >= 1e30 as infinite (OSQP_INFTY, DAQP_INF); keep the
        # templates finite so that l0 + off never meets inf arithmetic
        big = 1e30
        self._l0 = np.maximum(qp.l0, -big)
        self._u0 = np.minimum(qp.u0, big)
        self._backend = backend
        self._fast = _DaqpStep(self, backend) if isinstance(backend, DaqpBackend) else None
        self.solve_times: list[float] = []
        self.last_info: dict = {}
        self.reset()

    # -------------------------------------------------------------- state
    def reset(self) -> None:
        """Forget the disturbance estimate, the previous input, the warm start, the times
        and the counts of :meth:`diagnostics`.

        The solver is put back to its initial state (OSQP: its step size ``rho``), so that
        runs after a reset are identical.
        """
        self._d = np.zeros(self.n_states)
        self._dx_prev = None
        self._du_prev = np.zeros(self.n_inputs)
        self._backend.reset()
        self.solve_times = []
        self.last_info = {}
        self._last = None
        self._counts = {"steps": 0, "fallbacks": 0, "max_iterations": 0}
        self._fallback_reasons: dict[str, int] = {}

    def diagnostics(self) -> dict:
        """Counts since the last :meth:`reset` (plain data, JSON-ready).

        ``solver``; ``steps``; ``fallbacks`` (steps that applied the clipped LQ law instead
        of a QP solution) with ``fallback_reasons`` ``{status: count}``; ``max_iterations``
        (of one solve); ``max_step_time`` [s] (the longest :meth:`step`, wall time).
        """
        out = {"solver": self.solver, **self._counts,
               "fallback_reasons": dict(self._fallback_reasons),
               "max_step_time": max(self.solve_times, default=0.0)}
        return out

    def predicted_inputs(self) -> np.ndarray:
        """The absolute input sequence ``(N, m)`` of the last successful QP solve (moves held
        after the control horizon); raises ``LookupError`` before the first one."""
        if self._last is None:
            raise LookupError("MpcController.predicted_inputs: no successful solve yet")
        sol, xs_us, _ = self._last
        m, Nc = self.n_inputs, self.control_horizon
        moves = np.asarray(sol[self._iu:self._iu + Nc * m]).reshape(Nc, m) * self._Su
        moves = np.vstack([moves, np.repeat(moves[-1:], self.horizon - Nc, axis=0)])
        return self._u_op + xs_us[self.n_states:] + moves

    def predicted_states(self) -> np.ndarray:
        """The absolute state predictions ``(N + 1, n)`` of the last successful solve: the
        design model with the disturbance estimate of that step, driven by
        :meth:`predicted_inputs` from the measured state."""
        u = self.predicted_inputs()
        _, xs_us, dx = self._last
        n = self.n_states
        xs, us = xs_us[:n], xs_us[n:]
        d = xs - self._A @ xs - self._B @ us  # the target satisfies x_s = A x_s + B u_s + d
        x = np.empty((self.horizon + 1, n))
        x[0] = dx
        for k in range(self.horizon):
            x[k + 1] = self._A @ x[k] + self._B @ (u[k] - self._u_op) + d
        return x + self._x_op

    @property
    def disturbance(self) -> np.ndarray:
        """The current state-disturbance estimate ``d``, shape ``(n,)`` (a copy)."""
        return self._d.copy()

    def target(self, reference: float) -> tuple[np.ndarray, np.ndarray]:
        """Absolute steady-state target ``(x_s, u_s)`` for ``reference`` [m] and the current
        disturbance estimate."""
        t = self._M @ np.concatenate([-self._d, [float(reference) - self._y_op]])
        return self._x_op + t[: self.n_states], self._u_op + t[self.n_states:]

    def qp_problem(self, x_hat, reference) -> dict:
        """The QP that :meth:`step` solves for ``x_hat`` ``(n,)`` and ``reference`` [m] with
        the current disturbance estimate (which this call does not update; after a step it is
        the one that step used).

        Returns
        -------
        dict
            ``H`` ``(nw, nw)``, ``q`` ``(nw,)``, ``A`` ``(nc, nw)``, ``l``, ``u`` ``(nc,)``
            (dense; ``min 1/2 w'Hw + q'w, l <= A w <= u`` in the scaled QP variables),
            ``first_move`` (the slice of ``w`` that holds ``du_0``, ``m`` entries) and
            ``u_scale`` ``(m,)`` (``du_0 = w[first_move] * u_scale``, input units).
        """
        x = np.asarray(x_hat, dtype=float)
        if x.shape != (self.n_states,):
            raise ParameterError(
                f"MpcController.qp_problem: x_hat must have shape ({self.n_states},), "
                f"got {x.shape}")
        dx = x - self._x_op
        r = float(reference) - self._y_op
        d = self._d
        off = self._Wx @ dx + self._Wd @ d + self._wr * r
        q = (self._q0 + self._Wqx @ dx + self._Wqd @ d + self._wqr * r if self._update_q
             else np.array(self._q0))
        return {"H": self._qp.H.toarray(), "q": q, "A": self._qp.Acon.toarray(),
                "l": self._l0 + off, "u": self._u0 + off,
                "first_move": slice(self._iu, self._iu + self.n_inputs),
                "u_scale": self._Su.copy()}

    @property
    def last_qp_solution(self) -> np.ndarray | None:
        """The solver's solution ``w`` of the last successful QP solve (scaled QP variables,
        the layout of :meth:`qp_problem`; a copy), ``None`` before the first one."""
        return None if self._last is None else np.array(self._last[0])

    # -------------------------------------------------------------- step
    def step(self, x_hat, reference) -> np.ndarray:
        """One control step: the absolute input ``(m,)`` for the absolute state estimate
        ``x_hat`` ``(n,)`` and the position reference [m].

        Never raises on numerical trouble: a failed or unfinished QP solve (or a non-finite
        estimate) gives the LQ law ``u_s - K_terminal (x - x_s)`` clipped to the bounds
        (``last_info["fallback"]``). A wrongly shaped ``x_hat`` is a programming error and
        raises :class:`~maglab.errors.ParameterError`.
        """
        t0 = time.perf_counter()
        n, m = self.n_states, self.n_inputs
        x = np.asarray(x_hat, dtype=float)
        if x.shape != (n,):
            raise ParameterError(f"MpcController.step: x_hat must have shape ({n},), got {x.shape}")
        if self._fast is not None:  # DAQP: the compiled step (maglab.control.mpc_step)
            u = self._fast.step(x, float(reference))
            if u is not None:
                self.solve_times.append(time.perf_counter() - t0)
                return u
        dx = x - self._x_op
        r = float(reference) - self._y_op
        d = self._d
        ok = math.isfinite(float(dx.sum()) + r)
        if ok and self._dx_prev is not None and self.offset_free == "disturbance":
            # one-step prediction error of the model -> constant state disturbance
            e = dx - self._A @ self._dx_prev - self._B @ self._du_prev
            d += self.disturbance_gain * (e - d)
        du = None
        if ok:
            xs_us = self._Mr * r - self._Md @ d  # target (x_s, u_s), deviations
            try:
                off = self._Wx @ dx + self._Wd @ d + self._wr * r
                q = (self._q0 + self._Wqx @ dx + self._Wqd @ d + self._wqr * r
                     if self._update_q else None)
                solved, status, iters, solve_time, sol, extra = self._backend.solve(
                    q, self._l0 + off, self._u0 + off
                )
                info = {"fallback": False, "status": status, "iterations": iters,
                        "solve_time": solve_time, "max_violation": 0.0, **extra}
                if solved:
                    self._last = (sol, xs_us, dx)
                    du = sol[self._iu:self._iu + m] * self._Su
                    if self._has_soft:
                        info["max_violation"] = max(
                            0.0, float(np.max(sol[self._s_slice] * self._s_scale))
                        )
                    if not math.isfinite(float(du.sum())):
                        du = None
            except Exception as exc:  # never let the solver stop the loop
                self._backend.cold_start()
                info = {"fallback": True, "status": f"solver error: {exc}", "iterations": 0}
            counts = self._counts
            counts["max_iterations"] = max(counts["max_iterations"], info["iterations"])
            if du is None:
                # fallback: the unconstrained LQ law around the target, clipped below
                info["fallback"] = True
                du = self.K_terminal @ (xs_us[:n] - dx)
            u_raw = self._u_op + xs_us[n:] + du
            info["u_unclipped"] = u_raw
            u = np.clip(u_raw, self.u_min, self.u_max)
            self._dx_prev = dx
            self._du_prev = u - self._u_op
        else:
            info = {"fallback": True, "status": "non-finite measurement or reference",
                    "iterations": 0}
            r0 = 0.0 if not math.isfinite(r) else r
            xs_us = self._Mr * r0 - self._Md @ d
            u = np.clip(self._u_op + xs_us[n:], self.u_min, self.u_max)  # hold the target
            self._dx_prev = None
        self._count(info)
        self.solve_times.append(time.perf_counter() - t0)
        return u

    def _count(self, info: dict) -> None:
        """``info`` becomes :attr:`last_info`; the step and a fallback are counted."""
        self.last_info = info
        self._counts["steps"] += 1
        if info["fallback"]:
            self._counts["fallbacks"] += 1
            reasons = self._fallback_reasons
            reasons[info["status"]] = reasons.get(info["status"], 0) + 1

    def realization(self):
        """Not defined: the constrained MPC is not linear up to the clip (``linear_form()``
        is ``None``); its unconstrained first move is ``K_unconstrained``."""
        raise DesignError(
            "mpc: a constrained MPC has no linear realization; use K_unconstrained (the first "
            "move with no constraint active) or K_terminal for a linear analysis"
        )

    def __repr__(self) -> str:
        return (
            f"MpcController(Ts={self.Ts:g} s, N={self.horizon}, Nc={self.control_horizon}, "
            f"offset_free={self.offset_free!r}, states {list(self.model.state_names)})"
        )


class _DaqpStep:
    """:meth:`MpcController.step` on DAQP through the compiled kernels of
    :mod:`maglab.control.mpc_step` on two packed buffers (the same equations as the numpy
    path of ``step``, which it replaces for DAQP; ``tests/test_mpc_step.py``). The state
    (``d``, ``dx_prev``, ``du_prev``) stays the controller's; a pickled copy packs its buffers
    again at its first step (views of a buffer do not survive pickling, and the controller is
    not yet restored when this object is)."""

    def __init__(self, ctrl: MpcController, backend: DaqpBackend) -> None:
        self.ctrl, self.backend = ctrl, backend
        self._pack()  # with the design (a builder thread's), not at a loop's first sample

    def __getstate__(self) -> dict:
        return {"ctrl": self.ctrl, "backend": self.backend}

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state, _ws=None)

    def _pack(self) -> None:
        ctrl, backend = self.ctrl, self.backend
        qp = ctrl._qp
        n, m, nu = ctrl.n_states, ctrl.n_inputs, backend._nu
        lower, upper = backend.bound_rows()
        self._ws, self._iw, v = pack({
            "x_op": ctrl._x_op, "A": ctrl._A, "B": ctrl._B, "Mr": ctrl._Mr, "Md": ctrl._Md,
            "xs_us": np.zeros(n + m), "Wx_l": ctrl._Wx[lower], "Wd_l": ctrl._Wd[lower],
            "wr_l": ctrl._wr[lower], "l0_l": ctrl._l0[lower], "Wx_u": ctrl._Wx[upper],
            "Wd_u": ctrl._Wd[upper], "wr_u": ctrl._wr[upper], "u0_u": ctrl._u0[upper],
            "Wqx": ctrl._Wqx[:nu], "Wqd": ctrl._Wqd[:nu], "wqr": ctrl._wqr[:nu],
            "q0": ctrl._q0[:nu], "f": backend._f, "bl": np.zeros(lower.size),
            "bu": np.zeros(upper.size), "dx": np.zeros(n), "H": backend._H, "As": backend._As,
            "c_lin": backend._c_lin, "c_quad": backend._c_quad,
            "w": np.zeros(nu + backend._nsl), "Su": ctrl._Su, "s_scale": ctrl._s_scale,
            "K": ctrl.K_terminal, "u_op": ctrl._u_op, "u_min": ctrl.u_min,
            "u_max": ctrl.u_max, "u_raw": np.zeros(m), "u": np.zeros(m),
            "du_prev": np.zeros(m), "dx_prev": np.zeros(n), "out": np.zeros(3)})
        self.v = v  # DAQP keeps pointers to f, bl, bu (views of the buffer) between calls
        s_slice = qp.s_slice if qp.ns else slice(0, 0)
        self.soft = (ctrl._iu, int(s_slice.start), int(s_slice.stop))
        self.gain = ctrl.disturbance_gain if ctrl.offset_free == "disturbance" else 0.0
        self.update_q = bool(ctrl._update_q)
        self.last = (np.zeros(v["w"].size), np.zeros(n + m), np.zeros(n))

    def step(self, x, r: float):
        """The command (a new array ``(m,)``), or ``None`` for a non-finite ``x`` or ``r``
        (the numpy path's fallback handles it)."""
        if self._ws is None:
            self._pack()
        ctrl, v, ws, iw = self.ctrl, self.v, self._ws, self._iw
        prev = ctrl._dx_prev
        has_prev = prev is not None
        if not mpc_prepare_packed(x, r - ctrl._y_op, ctrl._d,
                                  prev if has_prev else v["dx_prev"], ctrl._du_prev,
                                  has_prev, self.gain, self.update_q, ws, iw):
            return None
        backend = self.backend
        try:
            flag, info = backend.solve_bounds(v["f"], v["bl"], v["bu"])
            solved = flag in (1, 2)
            x_qp, lam = info["x"], info["lam"]
            status = "solved" if solved else f"daqp exitflag {flag}"
        except Exception as exc:  # never let the solver stop the loop
            backend.cold_start()
            flag, info, solved, x_qp, lam = None, None, False, v["w"], v["w"]
            status = f"solver error: {exc}"
        mpc_finish_packed(solved, x_qp, lam, *self.soft, ws, iw)
        ctrl._dx_prev, ctrl._du_prev = v["dx_prev"], v["du_prev"]
        out = v["out"]
        if info is None:
            result = {"fallback": True, "status": status, "iterations": 0}
        else:
            result = {"fallback": out[2] == 0.0, "status": status,
                      "iterations": int(info["iterations"]),
                      "solve_time": float(info["solve_time"]), "max_violation": 0.0,
                      "exitflag": int(flag)}
            if solved:
                w, xs_us, dx = self.last
                w[:], xs_us[:], dx[:] = v["w"], v["xs_us"], v["dx"]
                ctrl._last = self.last
                result["polished"] = out[0] == 1.0
                result["max_violation"] = max(0.0, float(out[1]))
        counts = ctrl._counts
        counts["max_iterations"] = max(counts["max_iterations"], result["iterations"])
        result["u_unclipped"] = v["u_raw"].copy()
        ctrl._count(result)
        return v["u"].copy()


def _affine_in_measurement(G, target_map, x_scale, u_scale):
    """Fold the scaling and the target into a QP vector map ``off = G v``.

    ``v = [(dx - x_s)/S_x, x_s/S_x, u_s/S_u]`` (scaled QP units) with ``[x_s; u_s] =
    M [-d; r]``, so ``off = Wx dx + Wd d + wr r``; returns ``(Wx, Wd, wr)``.
    """
    n = x_scale.size
    Gx = G[:, :n] / x_scale
    Gt = np.hstack([G[:, n:2 * n] / x_scale - Gx, G[:, 2 * n:] / u_scale])
    return (np.ascontiguousarray(Gx), np.ascontiguousarray(-(Gt @ target_map[:, :n])),
            np.ascontiguousarray(Gt @ target_map[:, n]))


def _unconstrained_gain(A, B, Q, R, P, N, Nc) -> np.ndarray:
    """First move of the unconstrained finite-horizon problem with blocked moves, ``(m, n)``.

    Condensed: ``X = Phi dx0 + Gamma U`` with ``U = [du_0..du_{Nc-1}]``; minimizing
    ``X' Qbar X + U' Rbar U`` gives ``U = -(Gamma' Qbar Gamma + Rbar)^-1 Gamma' Qbar Phi dx0``.
    """
    m = B.shape[1]
    Phi, Gam = prediction_matrices(A, B, N, Nc)
    Qbar = scipy.linalg.block_diag(*([Q] * N + [P]))
    w = np.ones(Nc)
    w[-1] = N - Nc + 1
    Rbar = np.kron(np.diag(w), R)
    F = np.linalg.solve(Gam.T @ Qbar @ Gam + Rbar, Gam.T @ Qbar @ Phi)
    return F[:m]


# ----------------------------------------------------------------------------- design
def design_mpc(model, *, Ts: float, horizon: int = 20, control_horizon: int | None = None,
               Q, R, u_min, u_max, x_min=None, x_max=None, terminal: str = "riccati",
               offset_free: str = "disturbance", disturbance_gain: float = 0.1,
               soft_state_weight: float = 1e6, formulation: str = "condensed",
               solver: str = DEFAULT_SOLVER, warm_start: bool = True,
               solver_settings: dict | None = None) -> MpcController:
    """Design a linear MPC for ``model`` (seed 001 section 7.3).

    Parameters
    ----------
    model : LinearModel
        Continuous (discretized here with ZOH at ``Ts``) or discrete with ``dt == Ts``; in
        deviations from ``model.op`` (``None``: zero offsets). The first output is the
        tracked position.
    Ts : float
        Sampling period [s].
    horizon : int
        Prediction steps ``N`` (the rig: 100, i.e. 0.1 s at 1 ms, eq. 88).
    control_horizon : int, optional
        Control moves ``Nc <= N`` (the rig: 10); the input is held after it. Default ``N``.
    Q, R : array_like
        Stage weights on the state ``(n, n)`` or its diagonal ``(n,)``, PSD, and on the input
        ``(m, m)``/``(m,)``/scalar, positive definite (SI).
    u_min, u_max : array_like
        Absolute input bounds, shape ``(m,)`` or scalar (hard constraints).
    x_min, x_max : array_like or mapping, optional
        Absolute state bounds, shape ``(n,)`` with ``None``/``+-inf`` for none, or a mapping
        ``{state name: value}`` (e.g. ``{"z": 0.02}``); soft constraints on ``x_1..x_N``.
        :func:`table7_constraints` gives the report's Table 7.
    terminal : {"riccati", "none"}
        Terminal weight: the discrete Riccati solution ``P`` or ``Q`` (the report's eq. 85).
    offset_free : {"disturbance", "none"}
        Constant state-disturbance estimate for offset-free tracking (module docstring) or
        none.
    disturbance_gain : float
        Gain of the disturbance filter, in ``(0, 1]`` (time constant about
        ``Ts / disturbance_gain``).
    soft_state_weight : float
        ``rho`` of the slack cost ``rho sum (s + s^2)`` (``s`` in SI units of the state).
    formulation : {"condensed", "sparse"}
        QP form (:mod:`maglab.control.mpc_qp`): states eliminated (default, faster at the
        rig's sizes) or kept as variables (for long horizons).
    solver : {"daqp", "osqp", "proxsuite"}
        The QP solver (:mod:`maglab.control.qp_solvers`): DAQP's dual active-set method
        (default: exact, the fastest that met the accuracy in ``benchmarks/bench_mpc.py``;
        condensed form only), OSQP (ADMM, polished) or ProxQP (dense).
    warm_start : bool
        Start each solve from the previous one (DAQP: its working set; OSQP, ProxQP: its
        primal and dual solution).
    solver_settings : dict, optional
        Overrides of :data:`DEFAULT_SOLVER_SETTINGS` ``[solver]``, in the solver library's
        own keywords (e.g. ``{"max_iter": 100}`` for OSQP, ``{"iter_limit": 100}`` for
        DAQP).

    Raises
    ------
    ParameterError
        For bad options or shapes.
    DesignError
        When the Riccati equation has no stabilizing solution or the position cannot be
        held at a steady state.
    """
    Ts = runtime_period(model, check_period("design_mpc", Ts), who="design_mpc",
                        required=True)
    if model.dt is None:
        model = model.discretize(Ts, method="zoh")
    if isinstance(horizon, bool) or not isinstance(horizon, int | np.integer) or horizon < 1:
        raise ParameterError(f"design_mpc: horizon must be an integer >= 1, got {horizon!r}")
    N = int(horizon)
    Nc = N if control_horizon is None else control_horizon
    if isinstance(Nc, bool) or not isinstance(Nc, int | np.integer) or not 1 <= Nc <= N:
        raise ParameterError(
            f"design_mpc: control_horizon must be an integer in [1, horizon = {N}], "
            f"got {control_horizon!r}"
        )
    Nc = int(Nc)
    if terminal not in TERMINAL_COSTS:
        raise ParameterError(
            f"design_mpc: unknown terminal {terminal!r}; allowed: {', '.join(TERMINAL_COSTS)}"
        )
    if offset_free not in OFFSET_FREE_METHODS:
        raise ParameterError(
            f"design_mpc: unknown offset_free {offset_free!r}; allowed: "
            f"{', '.join(OFFSET_FREE_METHODS)}"
        )
    if formulation not in QP_FORMULATIONS:
        raise ParameterError(
            f"design_mpc: unknown formulation {formulation!r}; allowed: "
            f"{', '.join(QP_FORMULATIONS)}"
        )
    if solver not in QP_SOLVERS:
        raise ParameterError(
            f"design_mpc: unknown solver {solver!r}; allowed: {', '.join(QP_SOLVERS)}"
        )
    if solver_settings is not None and not isinstance(solver_settings, Mapping):
        raise ParameterError("design_mpc: solver_settings must be a mapping of the solver's "
                             f"settings, got {type(solver_settings).__name__}")
    if not (np.isfinite(disturbance_gain) and 0 < disturbance_gain <= 1):
        raise ParameterError(
            f"design_mpc: disturbance_gain must lie in (0, 1], got {disturbance_gain!r}"
        )
    if not (np.isfinite(soft_state_weight) and soft_state_weight > 0):
        raise ParameterError(
            f"design_mpc: soft_state_weight must be positive, got {soft_state_weight!r}"
        )
    if model.n_outputs < 1:
        raise ParameterError("design_mpc: the model needs an output (the position, first)")

    A, B = np.asarray(model.A), np.asarray(model.B)
    n, m = B.shape
    Qm = as_weight(Q, n, name="Q", who="design_mpc", definite=False)
    Rm = as_weight(R, m, name="R", who="design_mpc", definite=True)

    x_op, u_op, y_ops = operating_offsets(model)
    Cz, Dz = np.asarray(model.C)[0], np.asarray(model.D)[0]
    y_op = float(y_ops[0])

    names_u, names_x = tuple(model.input_names), tuple(model.state_names)
    umin = _bound_vector("u_min", u_min, names_u, -np.inf)
    umax = _bound_vector("u_max", u_max, names_u, np.inf)
    xmin = _bound_vector("x_min", x_min, names_x, -np.inf)
    xmax = _bound_vector("x_max", x_max, names_x, np.inf)
    for lo, hi, what in ((umin, umax, "u"), (xmin, xmax, "x")):
        bad = np.flatnonzero(~(lo < hi))
        if bad.size:
            i = int(bad[0])
            names = names_u if what == "u" else names_x
            raise ParameterError(
                f"design_mpc: {what}_min must be below {what}_max, got {lo[i]!r} >= {hi[i]!r} "
                f"for {names[i]!r}"
            )
    if np.any(np.isnan(umin)) or np.any(np.isnan(umax)):
        raise ParameterError("design_mpc: u_min/u_max must not be NaN")

    # ---- LQ law and terminal cost: the discrete Riccati equation, balanced
    lq = solve_riccati(A, B, Qm, Rm, discrete=True, who="design_mpc")
    P_are, K = lq.P, lq.K
    P = P_are if terminal == "riccati" else Qm
    K_mpc = _unconstrained_gain(A, B, Qm, Rm, P, N, Nc)

    # ---- target map and scaling
    target_map = _target_map(A, B, Cz, Dz, Rm)
    x_scale = 1.0 / np.sqrt(np.where(np.diag(P_are) > 1e-12, np.diag(P_are), 1.0))
    Hu = np.diag(Rm + B.T @ P_are @ B)
    u_scale = 1.0 / np.sqrt(Hu)

    Sx = np.diag(x_scale)
    Su = np.diag(u_scale)
    soft = np.isfinite(xmin - x_op) | np.isfinite(xmax - x_op)
    sx_soft = x_scale[soft]
    builder = build_sparse_qp if formulation == "sparse" else build_condensed_qp
    qp = builder(
        np.diag(1.0 / x_scale) @ A @ Sx,
        np.diag(1.0 / x_scale) @ B @ Su,
        Sx @ Qm @ Sx,
        Su @ Rm @ Su,
        Sx @ P @ Sx,
        N=N,
        Nc=Nc,
        x_lo=(xmin - x_op) / x_scale,
        x_hi=(xmax - x_op) / x_scale,
        u_lo=(umin - u_op) / u_scale,
        u_hi=(umax - u_op) / u_scale,
        # rho (s + s^2) with s = S_x sigma in SI units
        soft_linear=soft_state_weight * sx_soft,
        soft_quadratic=soft_state_weight * sx_soft**2,
    )
    if formulation == "condensed":
        cond = np.linalg.cond(qp.H.toarray()[: Nc * m, : Nc * m])
        if cond > 1e12:
            raise DesignError(
                f"design_mpc: the condensed QP is ill-conditioned (cond {cond:.2g}"
                f" for horizon {N}); use formulation='sparse'"
            )
    try:
        backend = make_backend(solver, qp, dict(solver_settings or {}),
                               warm_start=warm_start)
    except ParameterError as exc:
        raise ParameterError(f"design_mpc: {exc}") from None
    return MpcController(
        model=model, qp=qp, backend=backend, Q=Qm, R=Rm, P=P, K=K, K_mpc=K_mpc,
        x_op=x_op, u_op=u_op, y_op=y_op, target_map=target_map, x_scale=x_scale,
        u_scale=u_scale, u_min=umin, u_max=umax, x_min=xmin, x_max=xmax,
        offset_free=offset_free, disturbance_gain=disturbance_gain,
    )
