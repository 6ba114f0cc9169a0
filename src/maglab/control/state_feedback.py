"""Static state feedback with a reference feed-forward: the runtime of ``place``, ``lqr`` and
``lqr_tracking``.

Sign convention (used throughout maglab)::

    u = u_op + Nu (r - r_op) - K (x - x_op - Nx (r - r_op))
      = u_op - K (x - x_op) + N (r - r_op),          N = Nu + K Nx

``(Nx, Nu)`` from :func:`~maglab.control.base.steady_state_targets` make the position settle
at the reference with zero steady-state error on the linear model; a pure regulator
(``lqr``: seed 001 section 7.2.1 "LQR does not inherently provide steady-state error
correction") has ``Nx = 0``, ``Nu = 0`` and ignores the reference.
"""

from __future__ import annotations

import numpy as np

from maglab.control.base import ControllerBase
from maglab.linear import LinearModel

__all__ = ["StateFeedback"]


class StateFeedback(ControllerBase):
    """``u = u_op - K (x - x_op) + N (r - r_op)``, clipped; ``needs == "state"``.

    Attributes
    ----------
    K : np.ndarray
        Gain ``(m, n)`` (SI: input units per state unit).
    Nx, Nu : np.ndarray
        Steady-state targets per metre of reference, ``(n,)`` and ``(m,)`` (zeros: no tracking).
    N : np.ndarray
        Reference gain ``Nu + K Nx``, ``(m,)``.
    design : dict
        The design options (weights, poles) for the record.
    """

    needs = "state"
    linear_runtime = True

    def __init__(self, *, model: LinearModel, K, Ts: float | None, method: str,
                 Nx=None, Nu=None, u_min=None, u_max=None, design: dict | None = None,
                 closed_loop_poles=None) -> None:
        self.method = method
        super().__init__(model=model, Ts=Ts, u_min=u_min, u_max=u_max)
        n, m = model.n_states, model.n_inputs
        self.K = np.array(K, dtype=float).reshape(m, n)
        self.Nx = np.zeros(n) if Nx is None else np.asarray(Nx, dtype=float).reshape(n)
        self.Nu = np.zeros(m) if Nu is None else np.asarray(Nu, dtype=float).reshape(m)
        self.N = self.Nu + self.K @ self.Nx
        self.tracking = bool(np.any(self.Nx) or np.any(self.Nu))
        self.design = dict(design or {})
        if closed_loop_poles is None:
            closed_loop_poles = np.linalg.eigvals(model.A - model.B @ self.K)
        self.closed_loop_poles = np.asarray(closed_loop_poles, dtype=complex)
        # u = c0 - K x + N r with the constant folded once (fast step)
        self._c0 = self.u_op + self.K @ self.x_op - self.N * self.r_op

    def reset(self) -> None:
        """Nothing to forget (memoryless)."""
        self.last_info = {}

    def step(self, measurement, reference: float) -> np.ndarray:
        x = self._measurement(measurement)
        u = self._c0 - self.K @ x + self.N * float(reference)
        return self._saturate(u)

    def _realization_matrices(self, *, discrete: bool):
        return self._static(np.hstack([-self.K, self.N[:, None]]))
