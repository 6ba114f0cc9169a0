"""Benchmark: one 10 s closed-loop run, maglab's simulator against python-control and
``solve_ivp`` per sample, on the same loop, in the same run.

    .venv/bin/python benchmarks/bench_sim.py [--repeats 5] [--duration 10] [--seed 1]
                                             [--cpu-pairs 60]

The loop (issue 4, "Speed"): the ``inteco-rig`` preset at 10 mm, the rig's LQI and Kalman
filter (:mod:`maglab.experiments.designs`), Ts = 1 ms, the rig's sensor noise (seed 001
Table 2; the position reading saturates at 0 and 20 mm), the multistep "stairs" reference
(seed 001 section 8.1.1) for ``--duration`` seconds. Every method gets the same noise
sequence (drawn as maglab draws it: ``rng.standard_normal((steps, 2)) * std``), the same
controller and estimator matrices (their ``linear_form()``), the same input clipping, so the
trajectories must agree to the accuracy of each integrator:

(a) maglab ``simulate`` with its defaults (RK4, its steps per sample chosen from the plant's
    eigenvalues: 1 here, the compiled loop);
(b) python-control: it cannot mix a continuous plant with a discrete controller (its issue
    933), so the whole loop is one discrete-time ``control.nlsys`` whose update function reads
    the sensors, runs the KF and the LQI and integrates the plant over one sample with the same
    RK4 (``SUBSTEPS``), run by ``control.input_output_response``. Three updates: small NumPy
    operations with ``plant.f`` (maglab's vectorised model, what a user would pass) or with a
    hand-written scalar right-hand side, and its fastest form, a plain scalar update (floats
    only: the KF, LQI and RK4 unrolled, ``math.exp``/``atan``); the ratio is taken against the
    fastest;
(c) ``scipy.integrate.solve_ivp`` called once per sample for the plant (the scalar right-hand
    side), the same KF/LQI in Python around it, with the settings of ``IVP_SETTINGS``:
    scipy's defaults, RK45 at rtol 1e-6 / atol 1e-9, and DOP853 at rtol 1e-10 / atol 1e-13;
    the ratio is taken against the fastest setting whose error is within the 0.01 um of (a)
    (over one 1 ms sample the plant is so smooth that even the defaults meet it).
(d) the limit: a minimal hand-written numba loop of the same sampled-data loop for this plant
    and loop only (``_limit_kernel``: scalars in registers, the same noise drawn from the same
    generator, the same sensors, KF, LQI, clip, one RK4 step per sample with maglab's
    ``vecmath`` exp/atan, contact), end to end (its outputs allocated, its noise drawn); its
    states, readings, estimates and inputs are checked equal to ``simulate``'s, and maglab's
    ratio to it is printed (issue 12: at most 1.2x), with the Python time of ``simulate``
    around its kernel (``Trajectory.info["kernel_time"]``); and the same pairs in the thread's
    own CPU time (``--cpu-pairs``, best of them: on a loaded machine wall time includes the
    waits for a core);
(e) maglab ``simulate(engine="specialised")``: the same kernel compiled with this loop's
    sizes and options as constants, as the limit is written for them (checked equal to (a)
    to the last bit; its compile, or its load from numba's cache, before the timing), with
    its ratio to the limit in the same pairs.
Also printed: python-control's own cost per sample (an update that returns its state), the
floor under any update function run by ``input_output_response``; maglab's error with one
RK4 sub-step; and the same run through the kernel prototyped in ``bench_sim_batch.py`` (the
right-hand side specialised at compile time), checked against ``simulate`` to the last bit.

Accuracy is measured against a reference run of the same loop: maglab's RK4 with 64
sub-steps per sample (its error is 64^4 ~ 1.7e7 times below that of 1 sub-step); with
``--adaptive`` also against maglab's ``method="adaptive"`` (``solve_ivp`` DOP853, rtol 1e-11).
The methods are timed round-robin (``--rounds`` rounds; in each, maglab ``--repeats`` times
and every peer once, so that a change of machine load hits all alike); a peer's ratio is the
median over rounds of its time over maglab's median time in the same round. The compiled loop
is compiled, or loaded from numba's cache, before timing. Targets (issue 4): >= 50x faster
than python-control and >= 40x faster than ``solve_ivp`` per sample.
"""

from __future__ import annotations

import argparse
import gc
import math
import os
import time
import warnings

import numpy as np
from numba import njit

from maglab import vecmath
from maglab.experiments.designs import design_controller, design_estimator
from maglab.plants import get_plant
from maglab.sim import ClosedLoop, default_sensors, reference_by_name, simulate

TS = 1e-3
#: RK4 steps per sample of every RK4 here: maglab's default for this plant and Ts
#: (``maglab.sim.integrate.auto_substeps``, h |lambda|max <= 0.1), checked in ``main``
SUBSTEPS = 1
#: solve_ivp settings tried per sample: (method, rtol, atol); None = scipy's defaults
IVP_SETTINGS = (("RK45", None, None), ("RK45", 1e-6, 1e-9), ("DOP853", 1e-10, 1e-13))


class Problem:
    """Everything the three implementations share (SI, absolute signals)."""

    def __init__(self, duration: float, seed: int):
        self.plant = plant = get_plant("inteco-rig")
        self.ctrl = design_controller("lqi", plant, Ts=TS)
        self.est = design_estimator("kf", plant, Ts=TS)
        self.sensors = default_sensors(plant, noise=True)
        self.loop = ClosedLoop(controller=self.ctrl, estimator=self.est, sensors=self.sensors)
        self.reference = reference_by_name("stairs")
        self.duration = duration
        self.seed = seed
        self.steps = int(round(duration / TS))
        self.times = np.arange(self.steps) * TS
        self.refs = np.array([float(self.reference(t)) for t in self.times])
        stds = np.array([s.noise_std for s in self.sensors.outputs])
        # the same draws as maglab's compiled loop: rng.standard_normal((steps, p)) * std
        self.noise = np.random.default_rng(seed).standard_normal((self.steps, 2)) * stds
        self.y_low = np.array([-np.inf if s.low is None else s.low for s in self.sensors.outputs])
        self.y_high = np.array([np.inf if s.high is None else s.high
                                for s in self.sensors.outputs])
        from maglab.linear import equilibrium

        self.op = equilibrium(plant, position=float(self.refs[0]))
        self.x0 = self.op.x.copy()
        c, e = self.ctrl.linear_form(), self.est.linear_form()
        self.c, self.e = c, e
        self.u_lo, self.u_hi = plant.input_bounds
        self.theta = _theta(plant)

    def simulate(self, substeps: int = SUBSTEPS, method: str = "rk4", engine: str = "auto"):
        return simulate(self.plant, self.loop, self.reference, duration=self.duration,
                        rng=np.random.default_rng(self.seed), substeps=substeps, method=method,
                        engine=engine)

    def simulate_specialised(self):
        """``simulate(engine="specialised")``: the kernel compiled for this loop's shape."""
        return self.simulate(engine="specialised")


class PyLoop:
    """Sensors, Kalman filter and LQI of the loop in plain NumPy (their linear forms):
    ``step(k, x)`` returns the input applied over sample ``k`` given the true state ``x``."""

    def __init__(self, pb: Problem):
        self.pb = pb
        c, e = pb.c, pb.e
        self.Ae, self.Be, self.Le, self.ce = e.Ae, e.Be, e.Le, e.ce
        self.Cc, self.Dc, self.Ac, self.Bc = c.Cc, c.Dc, c.Ac, c.Bc
        self.w0, self.u0 = c.w0, c.u0
        self.lo = np.maximum(c.u_min, pb.u_lo)
        self.hi = np.minimum(c.u_max, pb.u_hi)
        self.reset()

    def reset(self):
        self.xh = self.pb.op.x.copy()
        self.xc = self.pb.c.xc0.copy()
        self.u_prev = self.pb.op.u.copy()

    def step(self, k: int, x: np.ndarray) -> np.ndarray:
        pb = self.pb
        y = np.clip(x[[0, 2]] + pb.noise[k], pb.y_low, pb.y_high)  # z, I1 readings
        self.xh = self.Ae @ self.xh + self.Be @ self.u_prev + self.Le @ y + self.ce
        w = np.append(self.xh, pb.refs[k]) - self.w0
        u = np.clip(self.u0 + self.Cc @ self.xc + self.Dc @ w, self.lo, self.hi)
        self.xc = self.Ac @ self.xc + self.Bc @ w
        self.u_prev = u
        return u


def _theta(plant):
    p = plant.params
    return (p.m, p.g, p.R, p.L0, p.az, p.Lz, p.aI, p.bI, p.LI, p.k, p.c, p.V_min, p.gap,
            p.U_min)


def scalar_rhs(theta):
    """Hand-written scalar right-hand side of the reduced single-coil Inteco model (seed 001
    eqs. 13, 14, 25; the lower coil at its idle current ``V_min / R``), ``math`` only."""
    m, g, R, L0, az, Lz, aI, bI, LI, k, c, V_min, gap, U_min = theta
    I2 = V_min / R
    lower = 0.5 * az * Lz * I2 * I2

    def f(x, u):
        z, v, I1 = x[0], x[1], x[2]
        e_up = math.exp(-az * z)
        force = -0.5 * az * Lz * e_up * I1 * I1 + lower * math.exp(-az * (gap - z)) + m * g
        V = k * u + c if u >= U_min else V_min
        L = L0 + Lz * e_up + LI * math.atan(aI * I1 - bI)
        return np.array([v, force / m, (V - R * I1) / L])

    return f


def rk4(f, x, u, h, substeps):
    for _ in range(substeps):
        k1 = f(x, u)
        k2 = f(x + 0.5 * h * k1, u)
        k3 = f(x + 0.5 * h * k2, u)
        k4 = f(x + h * k3, u)
        x = x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return x


def run_python_control(pb: Problem, rhs) -> np.ndarray:
    """The loop as one discrete-time ``control.nlsys`` (state: plant x, estimate, LQI
    integrator, previous input); returns the position at the samples. ``rhs=None`` measures
    python-control's own cost per sample: an update that returns its state unchanged."""
    import control

    c, e = pb.c, pb.e
    lo, hi = np.maximum(c.u_min, pb.u_lo), np.minimum(c.u_max, pb.u_hi)
    h = TS / SUBSTEPS

    def update(t, s, inp, params):
        x, xh, xc, u_prev = s[0:3], s[3:6], s[6:7], s[7:8]
        r, nz, ni = inp
        y = np.clip(np.array([x[0] + nz, x[2] + ni]), pb.y_low, pb.y_high)
        xh = e.Ae @ xh + e.Be @ u_prev + e.Le @ y + e.ce
        w = np.append(xh, r) - c.w0
        u = np.clip(c.u0 + c.Cc @ xc + c.Dc @ w, lo, hi)
        xc = c.Ac @ xc + c.Bc @ w
        x = rk4(rhs, x, u[0], h, SUBSTEPS)
        return np.concatenate([x, xh, xc, u])

    def unchanged(t, s, inp, params):
        return s

    sys = control.nlsys(update if rhs is not None else unchanged,
                        lambda t, s, inp, params: s[0:1], dt=TS, states=8, inputs=3,
                        outputs=1, name="loop")
    U = np.vstack([pb.refs, pb.noise[:, 0], pb.noise[:, 1]])
    s0 = np.concatenate([pb.x0, pb.op.x, c.xc0, pb.op.u])
    resp = control.input_output_response(sys, pb.times, U, s0)
    return np.asarray(resp.outputs).ravel()[: pb.steps]


def run_python_control_scalar(pb: Problem) -> np.ndarray:
    """python-control's fastest route we could write: the same ``nlsys`` whose update is plain
    Python scalars (the KF, the LQI and the RK4 of the scalar right-hand side unrolled on
    floats, no NumPy call but the state vector python-control hands over and takes back)."""
    import control

    c, e = pb.c, pb.e
    lo = float(max(c.u_min[0], pb.u_lo[0]))
    hi = float(min(c.u_max[0], pb.u_hi[0]))
    Ae, Be, Le, ce = e.Ae.tolist(), e.Be[:, 0].tolist(), e.Le.tolist(), e.ce.tolist()
    Cc, Dc, Ac, Bc = float(c.Cc[0, 0]), c.Dc[0].tolist(), float(c.Ac[0, 0]), c.Bc[0].tolist()
    w0, u0 = c.w0.tolist(), float(c.u0[0])
    zlo, zhi = float(pb.y_low[0]), float(pb.y_high[0])
    m, g, R, L0, az, Lz, aI, bI, LI, k, cc, V_min, gap, U_min = pb.theta
    lower = 0.5 * az * Lz * (V_min / R) ** 2
    exp, atan = math.exp, math.atan
    h = TS / SUBSTEPS

    def f(z, v, I1, u):
        e_up = exp(-az * z)
        force = -0.5 * az * Lz * e_up * I1 * I1 + lower * exp(-az * (gap - z)) + m * g
        V = k * u + cc if u >= U_min else V_min
        return v, force / m, (V - R * I1) / (L0 + Lz * e_up + LI * atan(aI * I1 - bI))

    def update(t, s, inp, params):
        z, v, I1, x0, x1, x2, xc, up = s.tolist()
        r, nz, ni = inp.tolist()
        y0 = min(max(z + nz, zlo), zhi)
        y1 = I1 + ni
        n = [ce[i] + Ae[i][0] * x0 + Ae[i][1] * x1 + Ae[i][2] * x2 + Be[i] * up
             + Le[i][0] * y0 + Le[i][1] * y1 for i in range(3)]
        w = (n[0] - w0[0], n[1] - w0[1], n[2] - w0[2], r - w0[3])
        u = u0 + Cc * xc + Dc[0] * w[0] + Dc[1] * w[1] + Dc[2] * w[2] + Dc[3] * w[3]
        u = min(max(u, lo), hi)
        xc = Ac * xc + Bc[0] * w[0] + Bc[1] * w[1] + Bc[2] * w[2] + Bc[3] * w[3]
        for _ in range(SUBSTEPS):
            a1, b1, c1 = f(z, v, I1, u)
            a2, b2, c2 = f(z + 0.5 * h * a1, v + 0.5 * h * b1, I1 + 0.5 * h * c1, u)
            a3, b3, c3 = f(z + 0.5 * h * a2, v + 0.5 * h * b2, I1 + 0.5 * h * c2, u)
            a4, b4, c4 = f(z + h * a3, v + h * b3, I1 + h * c3, u)
            z += (h / 6.0) * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
            v += (h / 6.0) * (b1 + 2.0 * b2 + 2.0 * b3 + b4)
            I1 += (h / 6.0) * (c1 + 2.0 * c2 + 2.0 * c3 + c4)
        return [z, v, I1, n[0], n[1], n[2], xc, u]

    sys = control.nlsys(update, lambda t, s, inp, params: s[0:1], dt=TS, states=8, inputs=3,
                        outputs=1, name="loop")
    U = np.vstack([pb.refs, pb.noise[:, 0], pb.noise[:, 1]])
    s0 = np.concatenate([pb.x0, pb.op.x, c.xc0, pb.op.u])
    resp = control.input_output_response(sys, pb.times, U, s0)
    return np.asarray(resp.outputs).ravel()[: pb.steps]


def run_solve_ivp(pb: Problem, rhs, *, rtol: float | None, atol: float | None,
                  method: str = "RK45") -> np.ndarray:
    """``solve_ivp`` over each sample with the input held; the KF/LQI of :class:`PyLoop`."""
    from scipy.integrate import solve_ivp

    loop = PyLoop(pb)
    x = pb.x0.copy()
    z = np.empty(pb.steps)
    tol = {} if rtol is None else {"rtol": rtol, "atol": atol}
    for k in range(pb.steps):
        z[k] = x[0]
        u = loop.step(k, x)[0]
        sol = solve_ivp(lambda _t, s, u=u: rhs(s, u), (0.0, TS), x, method=method, **tol)
        x = sol.y[:, -1]
    return z


def run_prototype(pb: Problem, substeps: int = SUBSTEPS) -> np.ndarray:
    """The same run through the lane kernel prototyped in ``bench_sim_batch.py`` (one lane):
    the plant's right-hand side specialised at compile time instead of ``maglab.plants.
    compiled.evaluate``'s run-time dispatch with Jacobian partials. Positions at the samples."""
    from bench_sim_batch import lanes_batch

    p, c, e = pb.plant.params, pb.c, pb.e
    theta = np.array([[p.m, p.g, p.az, p.Lz, p.gap, p.idle_current, p.L0, p.LI, p.aI, p.bI,
                       p.R, p.k, p.c, p.V_min, p.U_min]])
    Z, U = np.empty((1, pb.steps)), np.empty((1, pb.steps))
    lanes_batch(theta, pb.x0[None, :], pb.op.x[None, :], pb.op.u.copy(), pb.noise[None],
                pb.refs, np.array([0, 2]), pb.y_low, pb.y_high, e.Ae, e.Be, e.Le, e.ce, c.Ac,
                c.Bc, c.Cc, c.Dc, c.w0, c.u0, c.xc0, float(max(c.u_min[0], pb.u_lo[0])),
                float(min(c.u_max[0], pb.u_hi[0])), TS, substeps,
                *map(float, pb.plant.position_bounds), 1, Z, U)
    return Z[0]


@njit(cache=True, error_model="numpy")
def _limit_kernel(rng, th, x0, xh0, u_init, refs, stds, y_lo, y_hi, Ae, Be, Le, ce, Ac, Bc, Cc,
                  Dc, w0, u0c, xc0, u_lo, u_hi, Ts, z_lo, z_hi, X, Y, XH, U):
    """The loop of this benchmark written by hand for this plant and loop only: the noise
    drawn from ``rng`` in maglab's order, the two sensors (position saturated), the Kalman
    filter (3 states), the LQI (one integrator), the clip, one RK4 step per sample of the
    reduced single-coil Inteco model (seed 001 eqs 13, 14, 25) with maglab's ``vecmath``
    exp/atan, contact at the coil and the floor; every state, reading, estimate and input
    recorded (what ``simulate`` returns). Scalars in registers, no options."""
    steps = refs.size
    m, g, az, Lz, L0, LI, aI, bI, R, k, c, Vmin, Umin, I2, e1e2 = th
    nz = np.empty((steps, 2))
    flat = nz.reshape(-1)
    for i in range(flat.size):
        flat[i] = rng.standard_normal()
    z, v, I = x0[0], x0[1], x0[2]
    h0, h1, h2 = xh0[0], xh0[1], xh0[2]
    xc = xc0[0]
    u_prev = u_init[0]
    h = Ts
    for kk in range(steps):
        X[kk, 0], X[kk, 1], X[kk, 2] = z, v, I
        y0 = min(max(z + nz[kk, 0] * stds[0], y_lo[0]), y_hi[0])
        y1 = min(max(I + nz[kk, 1] * stds[1], y_lo[1]), y_hi[1])
        Y[kk, 0], Y[kk, 1] = y0, y1
        n0 = ce[0] + Ae[0, 0] * h0 + Ae[0, 1] * h1 + Ae[0, 2] * h2 + Be[0, 0] * u_prev \
            + Le[0, 0] * y0 + Le[0, 1] * y1
        n1 = ce[1] + Ae[1, 0] * h0 + Ae[1, 1] * h1 + Ae[1, 2] * h2 + Be[1, 0] * u_prev \
            + Le[1, 0] * y0 + Le[1, 1] * y1
        n2 = ce[2] + Ae[2, 0] * h0 + Ae[2, 1] * h1 + Ae[2, 2] * h2 + Be[2, 0] * u_prev \
            + Le[2, 0] * y0 + Le[2, 1] * y1
        h0, h1, h2 = n0, n1, n2
        XH[kk, 0], XH[kk, 1], XH[kk, 2] = h0, h1, h2
        w0_, w1_, w2_, w3_ = h0 - w0[0], h1 - w0[1], h2 - w0[2], refs[kk] - w0[3]
        u = u0c[0] + Cc[0, 0] * xc + Dc[0, 0] * w0_ + Dc[0, 1] * w1_ + Dc[0, 2] * w2_ \
            + Dc[0, 3] * w3_
        u = min(max(u, u_lo), u_hi)
        xc = Ac[0, 0] * xc + Bc[0, 0] * w0_ + Bc[0, 1] * w1_ + Bc[0, 2] * w2_ + Bc[0, 3] * w3_
        U[kk, 0] = u
        u_prev = u
        V = k * u + c if u >= Umin else Vmin
        # RK4, one step per sample
        k1z, k1v, k1i = _limit_f(z, v, I, V, m, g, az, Lz, L0, LI, aI, bI, R, I2, e1e2)
        k2z, k2v, k2i = _limit_f(z + 0.5 * h * k1z, v + 0.5 * h * k1v, I + 0.5 * h * k1i, V, m,
                                 g, az, Lz, L0, LI, aI, bI, R, I2, e1e2)
        k3z, k3v, k3i = _limit_f(z + 0.5 * h * k2z, v + 0.5 * h * k2v, I + 0.5 * h * k2i, V, m,
                                 g, az, Lz, L0, LI, aI, bI, R, I2, e1e2)
        k4z, k4v, k4i = _limit_f(z + h * k3z, v + h * k3v, I + h * k3i, V, m, g, az, Lz, L0, LI,
                                 aI, bI, R, I2, e1e2)
        z += (h / 6.0) * (k1z + 2.0 * k2z + 2.0 * k3z + k4z)
        v += (h / 6.0) * (k1v + 2.0 * k2v + 2.0 * k3v + k4v)
        I += (h / 6.0) * (k1i + 2.0 * k2i + 2.0 * k3i + k4i)
        if z < z_lo:
            z, v = z_lo, 0.0
        elif z > z_hi:
            z, v = z_hi, 0.0


@njit(inline="always", error_model="numpy")
def _limit_f(z, v, I1, V, m, g, az, Lz, L0, LI, aI, bI, R, I2, e1e2):
    e1 = Lz * vecmath.exp(-az * z)
    e2 = e1e2 / e1
    force = 0.5 * az * (e2 * I2 * I2 - e1 * I1 * I1) + m * g
    L = L0 + e1 + LI * vecmath.atan(aI * I1 - bI)
    return v, force / m, (V - R * I1) / L


def run_limit(pb: Problem):
    """The hand-written loop end to end (its outputs allocated, its noise drawn): the states,
    readings, estimates and inputs at the samples."""
    p, c, e = pb.plant.params, pb.c, pb.e
    th = (p.m, p.g, p.az, p.Lz, p.L0, p.LI, p.aI, p.bI, p.R, p.k, p.c, p.V_min, p.U_min,
          p.idle_current, p.Lz * p.Lz * math.exp(-p.az * p.gap))
    steps = pb.steps
    X, Y, XH, U = np.empty((steps, 3)), np.empty((steps, 2)), np.empty((steps, 3)), np.empty(
        (steps, 1))
    stds = np.array([s.noise_std for s in pb.sensors.outputs])
    _limit_kernel(np.random.default_rng(pb.seed), th, pb.x0, pb.op.x, pb.op.u, pb.refs, stds,
                  pb.y_low, pb.y_high, e.Ae, e.Be, e.Le, e.ce, c.Ac, c.Bc, c.Cc, c.Dc, c.w0,
                  c.u0, c.xc0, float(max(c.u_min[0], pb.u_lo[0])),
                  float(min(c.u_max[0], pb.u_hi[0])), TS, *map(float, pb.plant.position_bounds),
                  X, Y, XH, U)
    return X, Y, XH, U


def timed(fn):
    """``(seconds, fn())``, after a full collection: the peers leave cyclic garbage (10,000
    ``solve_ivp`` calls), which without it made the next routes' runs (maglab's kernel
    included) 2-3x slower until the collector ran; every method is timed from a clean heap."""
    gc.collect()
    t0 = time.perf_counter()
    out = fn()
    return time.perf_counter() - t0, out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=3,
                        help="rounds; each times every peer once and maglab --repeats times")
    parser.add_argument("--repeats", type=int, default=5, help="maglab runs per round")
    parser.add_argument("--duration", type=float, default=10.0, help="simulated time [s]")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--cpu-pairs", type=int, default=60,
                        help="maglab / limit pairs timed in thread CPU time")
    parser.add_argument("--adaptive", action="store_true",
                        help="also check against maglab's adaptive reference (slow)")
    args = parser.parse_args()
    warnings.simplefilter("ignore", category=DeprecationWarning)

    pb = Problem(args.duration, args.seed)
    f_plant = pb.plant.f
    f_scalar = scalar_rhs(pb.theta)
    xs = np.random.default_rng(0).uniform([0.002, -0.3, 0.2], [0.02, 0.3, 2.0], (20, 3))
    us = np.random.default_rng(1).uniform(0.0, 1.0, 20)
    dev = max(np.max(np.abs(f_scalar(x, u) - f_plant(x, np.array([u]))))
              for x, u in zip(xs, us, strict=True))
    assert dev < 1e-9, f"scalar right-hand side differs from plant.f by {dev}"

    first = pb.simulate()  # compile / load the numba cache outside the timing
    assert first.status == "ok" and not first.events, first.status
    assert first.info["engine"] == "compiled-loop"
    z_ref = pb.simulate(substeps=64).position
    assert first.info["substeps"] == SUBSTEPS, first.info["substeps"]  # the peers' RK4
    z_two = pb.simulate(substeps=2).position
    z_proto = run_prototype(pb)
    proto_dev = float(np.max(np.abs(z_proto - first.position)))
    t_special_first = time.perf_counter()
    special = pb.simulate_specialised()  # compile / load its kernel outside the timing
    t_special_first = time.perf_counter() - t_special_first
    assert special.info["engine"] == "specialised-loop"
    special_dev = max(float(np.max(np.abs(getattr(special, f) - getattr(first, f))))
                      for f in ("states", "measurements", "estimates", "inputs"))
    limit = run_limit(pb)  # compile / load it outside the timing
    limit_dev = max(float(np.max(np.abs(a - b))) for a, b in zip(
        limit, (first.states, first.measurements, first.estimates, first.inputs), strict=True))

    peers = [
        (f"python-control nlsys, RK4 x{SUBSTEPS}, plant.f",
         lambda: run_python_control(pb, lambda x, u: f_plant(x, np.array([u])))),
        (f"python-control nlsys, RK4 x{SUBSTEPS}, scalar f",
         lambda: run_python_control(pb, f_scalar)),
        (f"python-control nlsys, RK4 x{SUBSTEPS}, plain scalar update",
         lambda: run_python_control_scalar(pb)),
    ]
    for method, rtol, atol in IVP_SETTINGS:
        tol = "default tolerances" if rtol is None else f"rtol {rtol:g} atol {atol:g}"
        peers.append((f"solve_ivp per sample, {method} {tol}",
                      lambda m=method, r=rtol, a=atol: run_solve_ivp(pb, f_scalar, rtol=r,
                                                                     atol=a, method=m)))
    peers.append(("python-control's own loop (update returns its state)",
                  lambda: run_python_control(pb, None)))
    # round-robin, so that a change of machine load during the run hits every method alike;
    # each ratio is taken against maglab's median of the same round
    ours_t, peer_t, ratios, results = [], {n: [] for n, _ in peers}, {n: [] for n, _ in peers}, {}
    proto_t, limit_t, limit_ratio, setup_t = [], [], [], []
    special_t, special_ratio = [], []
    z_ours = first.position
    for _ in range(args.rounds):
        round_t = []
        for _ in range(args.repeats):
            t, tr = timed(pb.simulate)
            round_t.append(t)
            setup_t.append(t - tr.info["kernel_time"])
            z_ours = tr.position
            t_lim = timed(lambda: run_limit(pb))[0]
            limit_t.append(t_lim)
            limit_ratio.append(t / t_lim)
            t_special = timed(pb.simulate_specialised)[0]
            special_t.append(t_special)
            special_ratio.append(t_special / t_lim)
            proto_t.append(timed(lambda: run_prototype(pb))[0])
        ours_t += round_t
        for name, fn in peers:
            t, z = timed(fn)
            peer_t[name].append(t)
            ratios[name].append(t / float(np.median(round_t)))
            results[name] = z
    t_ours = float(np.median(ours_t))

    load = os.getloadavg()[0]
    print(f"inteco-rig at 10 mm, LQI + KF, Ts = 1 ms, noise on, stairs, {args.duration:g} s "
          f"({pb.steps} samples); {args.rounds} rounds, medians (load average {load:.2f} on "
          f"{os.cpu_count()} cores)")
    print(f"{'method':<54} {'time [ms]':>10} {'x maglab':>9} {'max|dz| vs maglab':>18} "
          f"{'max|dz| vs ref':>15}")

    def line(name, t, ratio, z):
        dz = "" if z is None else (f"{np.max(np.abs(z - z_ours)) * 1e6:15.2e} um "
                                   f"{np.max(np.abs(z - z_ref)) * 1e6:12.2e} um")
        print(f"{name:<54} {t * 1e3:10.1f} {ratio:9.1f} {dz}")

    line(f"maglab simulate (compiled loop, RK4 x{SUBSTEPS})", t_ours, 1.0, z_ours)
    med = {name: float(np.median(ratios[name])) for name, _ in peers}
    for name, _ in peers:
        overhead = name.startswith("python-control's own")
        line(name, float(np.median(peer_t[name])), med[name],
             None if overhead else results[name])
    line("maglab simulate, engine='specialised'", float(np.median(special_t)),
         t_ours / float(np.median(special_t)), special.position)
    t_limit = float(np.median(limit_t))
    line(f"hand-written numba loop (the limit), RK4 x{SUBSTEPS}", t_limit, t_limit / t_ours,
         limit[0][:, 0])
    pc = [n for n, _ in peers[:3]]
    best_pc = min(pc, key=lambda n: med[n])
    print(f"python-control, best route ({best_pc.rsplit(', ', 1)[-1]}): {med[best_pc]:.0f}x "
          f"slower than maglab "
          f"(target >= 50x); with plant.f: {med[pc[0]]:.0f}x")
    print(f"maglab / hand-written limit loop, end to end: {np.median(limit_ratio):.2f}x (median "
          f"of the pairs; target <= 1.2x); limit equals simulate to {limit_dev:.1e} (states, "
          f"readings, estimates, inputs); maglab's Python around its kernel "
          f"{np.median(setup_t) * 1e3:.2f} ms a call")
    print(f"maglab engine='specialised' / limit, end to end: {np.median(special_ratio):.2f}x "
          f"(median of the pairs); equals simulate to {special_dev:.1e}; its kernel compiled "
          f"or loaded from the cache in {t_special_first:.2f} s before the timing")
    # the same pairs in the thread's own CPU time (time.thread_time): on a loaded machine the
    # wall times above include the time the process waited for a core; this does not
    cpu = {"auto": [], "specialised": [], "limit": []}
    for _ in range(args.cpu_pairs):
        for name, fn in (("auto", pb.simulate), ("specialised", pb.simulate_specialised),
                         ("limit", lambda: run_limit(pb))):
            gc.collect()
            c0 = time.thread_time()
            fn()
            cpu[name].append(time.thread_time() - c0)
    cpu_limit = np.array(cpu["limit"])
    for name in ("auto", "specialised"):
        ours = np.array(cpu[name])
        print(f"thread CPU time, best of {args.cpu_pairs} pairs: maglab engine={name!r} "
              f"{ours.min() * 1e3:.2f} ms, hand-written limit {cpu_limit.min() * 1e3:.2f} ms, "
              f"maglab / limit {ours.min() / cpu_limit.min():.2f}x (median of the pairs "
              f"{np.median(ours / cpu_limit):.2f}x; target <= 1.2x)")
    ivp = [n for n, _ in peers if n.startswith("solve_ivp")]
    accurate = [n for n in ivp if np.max(np.abs(results[n] - z_ref)) <= 1e-8]
    if accurate:
        best = min(accurate, key=lambda n: med[n])
        print(f"solve_ivp per sample within 0.01 um, fastest such setting ({best[22:]}): "
              f"{med[best]:.0f}x slower than maglab (target >= 40x)")
    else:
        print("no solve_ivp setting reached 0.01 um; see the table")
    z_max = np.max(np.abs(z_ours - z_ref)) * 1e6
    print(f"maglab's own error (RK4 x{SUBSTEPS} vs RK4 x64): {z_max:.2e} um; with 2 sub-steps "
          f"{np.max(np.abs(z_two - z_ref)) * 1e6:.2e} um (issue 4 bound: 0.01 um)")
    t_proto = float(np.median(proto_t))
    print(f"prototype kernel (bench_sim_batch.lanes_batch, one lane, RK4 x{SUBSTEPS}): "
          f"{t_proto * 1e3:.1f} ms, {t_ours / t_proto:.1f}x faster than simulate; python-control"
          f" best route / prototype: {float(np.median(peer_t[best_pc])) / t_proto:.0f}x; "
          f"max|dz| vs simulate {proto_dev:.1e} m")
    if args.adaptive:
        t, exact = timed(lambda: pb.simulate(method="adaptive"))
        print(f"maglab adaptive reference (DOP853 rtol 1e-11): {t:.1f} s; max|dz| default vs it "
              f"{np.max(np.abs(z_ours - exact.position)) * 1e6:.2e} um, RK4 x64 vs it "
              f"{np.max(np.abs(z_ref - exact.position)) * 1e6:.2e} um")


if __name__ == "__main__":
    main()
