"""A minimal discrete LQR state-feedback controller for simulator tests (contract-conforming),
independent of maglab.control so that the simulator is tested on its own."""

import numpy as np
from scipy.linalg import solve_discrete_are

from maglab.linear import equilibrium, linearize


class StateFeedback:
    needs = "state"

    def __init__(self, plant, position, Ts=1e-3, Q=None, R=None):
        op = equilibrium(plant, position=position)
        model = linearize(plant, op)
        d = model.discretize(Ts)
        n = d.A.shape[0]
        Q = np.diag([25000.0] + [0.0] * (n - 2) + [0.16]) if Q is None else Q
        R = np.array([[0.5]]) if R is None else R
        P = solve_discrete_are(d.A, d.B, Q, R)
        self.K = np.linalg.solve(R + d.B.T @ P @ d.B, d.B.T @ P @ d.A)
        self.Ts, self.plant, self.op = Ts, plant, op
        self.n_inputs = d.B.shape[1]
        self.u_min, self.u_max = plant.input_bounds
        self.calls = 0
        self._targets = {}

    def reset(self):
        self.calls = 0

    def step(self, x, r):
        self.calls += 1
        if r not in self._targets:
            self._targets[r] = equilibrium(self.plant, position=r)
        target = self._targets[r]
        return np.clip(target.u - self.K @ (x - target.x), self.u_min, self.u_max)


class PassThroughEstimator:
    """Returns the measured outputs embedded in the state (for plumbing tests)."""

    def __init__(self, Ts, x0):
        self.Ts = Ts
        self.x = np.array(x0, dtype=float)
        self.seen = []

    def reset(self, x0, P0=None):
        self.x = np.array(x0, dtype=float)
        self.seen = []

    def update(self, y, u_prev):
        self.seen.append((np.array(y), np.array(u_prev)))
        return self.x


class LinearStateFeedback:
    """``u = u_op - K (x - x_op) + N (r - z_op)`` with integral action on the position error
    (a small LQI), exposing ``linear_form()`` for the compiled loop."""

    needs = "state"

    def __init__(self, plant, position, Ts=1e-3, ki=0.0):
        from maglab.linear.forms import ControllerForm

        base = StateFeedback(plant, position, Ts)
        self.K, self.op, self.Ts = base.K, base.op, Ts
        d = linearize(plant, self.op).discretize(Ts)
        n = d.A.shape[0]
        # N from the DC gain of the closed loop: position follows r at steady state
        M = np.linalg.solve(np.eye(n) - (d.A - d.B @ self.K), d.B)
        self.N = 1.0 / (d.C @ M)[0, 0]
        self.ki = ki
        self.u_min, self.u_max = plant.input_bounds
        self.n_inputs = 1
        self.integral = 0.0
        # xc = integral of (r - z) * Ts; u = u_op - K (x - x_op) + N (r - r_op) + ki xc
        w0 = np.concatenate([self.op.x, [self.op.x[plant.position_index]]])
        Dc = np.concatenate([-self.K[0], [self.N]])[None, :]
        Bc = np.zeros((1, n + 1))
        Bc[0, plant.position_index] = -Ts
        Bc[0, n] = Ts
        self._form = ControllerForm(Ac=np.eye(1), Bc=Bc, Cc=np.array([[ki]]), Dc=Dc, w0=w0,
                                    u0=self.op.u, xc0=np.zeros(1), u_min=self.u_min,
                                    u_max=self.u_max)
        self.ip = plant.position_index

    def reset(self):
        self.integral = 0.0

    def step(self, x, r):
        f = self._form
        w = np.concatenate([x, [r]]) - f.w0
        u = f.u0 + f.Cc @ [self.integral] + f.Dc @ w
        self.integral = self.integral + (f.Bc @ w)[0]
        return np.clip(u, self.u_min, self.u_max)

    def linear_form(self):
        return self._form


class SteadyKalman:
    """Steady-state Kalman filter (current form) on the discrete linear model, with
    ``linear_form()``."""

    def __init__(self, plant, position, Ts=1e-3):
        from scipy.linalg import solve_discrete_are

        from maglab.linear.forms import EstimatorForm

        op = equilibrium(plant, position=position)
        d = linearize(plant, op, outputs=[s.name for s in plant.outputs]).discretize(Ts)
        n, p = d.A.shape[0], d.C.shape[0]
        Qn = np.diag([1e-12] + [1e-4] * (n - 1))
        Rn = np.diag([7.2e-10] + [4.2e-5] * (p - 1))
        P = solve_discrete_are(d.A.T, d.C.T, Qn, Rn)
        L = P @ d.C.T @ np.linalg.inv(d.C @ P @ d.C.T + Rn)
        self.Ts, self.op, self.A, self.B, self.C, self.L = Ts, op, d.A, d.B, d.C, L
        self.y0 = d.C @ op.x
        IL = np.eye(n) - L @ d.C
        Ae, Be = IL @ d.A, IL @ d.B
        ce = op.x - Ae @ op.x - Be @ op.u - L @ self.y0
        self._form = EstimatorForm(Ae=Ae, Be=Be, Le=L, ce=ce)
        self.x = op.x.copy()

    def reset(self, x0, P0=None):
        self.x = np.array(x0, dtype=float)

    def update(self, y, u_prev):
        f = self._form
        self.x = f.Ae @ self.x + f.Be @ u_prev + f.Le @ y + f.ce
        return self.x

    def linear_form(self):
        return self._form
