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
