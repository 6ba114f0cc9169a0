"""Batches of closed-loop runs: initial conditions and parameter samples, in parallel.

Every run of a batch shares the controller, the estimator and the reference; each has its own
initial state, its own plant parameters (a Monte Carlo over a preset's uncertainty, say) and its
own noise stream (``rng.spawn``: run ``i`` equals ``simulate(..., rng=children[i])``). The runs
are spread over the machine's cores by numba (``prange``), each running the compiled loop of
:mod:`maglab.sim.compiled_loop`; the batch therefore needs the linear forms the compiled engine
needs.
"""

from __future__ import annotations

import dataclasses
import time as _time
from dataclasses import dataclass

import numpy as np
from numba import njit, prange

from maglab.errors import ParameterError
from maglab.linear import equilibrium
from maglab.sim.actuators import default_actuator
from maglab.sim.compiled_loop import run_loop
from maglab.sim.engine import ClosedLoop, _compiled_ready, _sampled_signals
from maglab.sim.kernels import mechanics, plant_kind, plant_theta
from maglab.sim.metrics import tracking_metrics

__all__ = ["BatchResult", "simulate_batch"]

_STATUS = {0: "ok", 1: "diverged"}


@dataclass(frozen=True, eq=False)
class BatchResult:
    """The runs of a batch.

    Attributes
    ----------
    time : (steps,) sample times [s]
    reference : (steps,) [m]
    positions : (N, steps) ball position of each run [m]; after a run stopped early its last
        value is repeated
    inputs : (N, steps, m)
    states : (N, steps, n) | None (only with ``record_states=True``)
    lengths : (N,) number of samples each run lasted
    status : tuple[str, ...] one of ``ok``, ``levitation-lost``, ``stuck-to-coil``, ``diverged``
    wall_time : float [s]
    """

    time: np.ndarray
    reference: np.ndarray
    positions: np.ndarray
    inputs: np.ndarray
    states: np.ndarray | None
    lengths: np.ndarray
    status: tuple[str, ...]
    wall_time: float
    u_min: np.ndarray
    u_max: np.ndarray

    @property
    def size(self) -> int:
        return self.positions.shape[0]

    @property
    def trajectory_seconds(self) -> float:
        """Simulated time summed over the runs [s]."""
        dt = self.time[1] - self.time[0] if self.time.size > 1 else 0.0
        return float(np.sum(self.lengths) * dt)

    def metrics(self, i: int) -> dict:
        """Tracking metrics of run ``i`` (over the samples it lasted)."""
        k = int(self.lengths[i])
        return tracking_metrics(self.time[:k], self.positions[i, :k], self.reference[:k],
                                self.inputs[i, :k], u_min=self.u_min, u_max=self.u_max)

    def success_fraction(self) -> float:
        return float(np.mean([s == "ok" for s in self.status]))


@njit(parallel=True, cache=True, error_model="numpy")
def _run_batch(kind, thetas, x0s, out_idx, noises, s_quant, s_low, s_high, meas_delay, has_est,
               xh0s, Ae, Be, Le, ce, meas_src, meas_idx, Ac, Bc, Cc, Dc, w0, u0c, xc0, cu_min,
               cu_max,
               a_min, a_max, a_quant, ctrl_delay, u_inits, ref, dv, du, Ts, substeps, ip, iv,
               lo, hi, stop_on_loss, loss_steps, T, X, Y, XH, U, R, lengths, status, contacts):
    N = x0s.shape[0]
    for i in prange(N):
        ev_t = np.zeros(64)
        ev_code = np.zeros(64, dtype=np.int64)
        k_end, st, contact, n_ev = run_loop(
            kind, thetas[i], x0s[i], out_idx, noises[i], s_quant, s_low, s_high, meas_delay,
            has_est, xh0s[i], Ae, Be, Le, ce, meas_src, meas_idx, Ac, Bc, Cc, Dc, w0, u0c, xc0,
            cu_min, cu_max, a_min, a_max, a_quant, ctrl_delay, u_inits[i], ref, dv, du, Ts,
            substeps, ip, iv, lo, hi, stop_on_loss, loss_steps, T[i], X[i], Y[i], XH[i],
            U[i], R[i], ev_t, ev_code)
        lengths[i] = k_end
        status[i] = st
        contacts[i] = contact


def simulate_batch(plant, loop: ClosedLoop, reference, *, duration: float | None = None,
                   x0=None, params=None, rng: np.random.Generator | None = None,
                   substeps: int = 2, stop_on_loss: bool = True, loss_time: float = 0.25,
                   estimator_x0=None, record_states: bool = False) -> BatchResult:
    """Run a batch of closed loops (see the module docstring).

    Parameters
    ----------
    x0 : (N, n), optional
        Initial states; default the equilibrium at ``reference(0)`` of each run's plant.
    params : sequence of the plant's parameter objects, optional
        One per run (e.g. ``dataclasses.replace(plant.params, m=...)``).
    rng : numpy.random.Generator
        Required with noisy sensors; run ``i`` uses ``rng.spawn(N)[i]``.
    """
    ready = _compiled_ready(plant, loop)
    if ready is None or plant_kind(plant) is None:
        raise ParameterError(
            "simulate_batch needs a built-in plant, linear_form() on the controller and the "
            "estimator, and sensors without a nonlinear characteristic; run simulate() per case"
        )
    idx, cf, ef, meas_src, meas_idx = ready
    if x0 is None and params is None:
        raise ParameterError("simulate_batch: give x0 (N, n) and/or params (N parameter sets)")
    plants = [plant] if params is None else [dataclasses.replace(plant, params=p)
                                             for p in params]
    N = len(plants) if x0 is None else int(np.asarray(x0).shape[0])
    if params is not None and len(plants) != N:
        raise ParameterError(f"simulate_batch: {len(plants)} parameter sets for {N} initial states")
    if len(plants) == 1:
        plants = plants * N
    Ts = float(loop.controller.Ts)
    if duration is None:
        duration = float(getattr(reference, "duration", 5.0))
    steps = int(round(duration / Ts))
    n, m, p = len(plant.states), len(plant.inputs), len(plant.outputs)
    ip, iv, mass = mechanics(plant)
    lo, hi = plant.position_bounds
    r0 = float(reference(0.0))
    thetas = np.array([plant_theta(q) for q in plants])
    ops = [equilibrium(q, position=r0) for q in plants]
    u_inits = np.array([o.u for o in ops])
    if x0 is None:
        x0s = np.array([o.x for o in ops])
    else:
        x0s = np.array(x0, dtype=float)
        if x0s.shape != (N, n):
            raise ParameterError(f"simulate_batch: x0 must have shape (N, {n}), got {x0s.shape}")
    refs, dvs, dus = _sampled_signals(loop, reference, steps, Ts, mass, m)
    times = np.arange(steps) * Ts
    sensors = loop.sensors
    stds = np.array([s.noise_std for s in sensors.outputs]) if sensors is not None else np.zeros(p)
    noises = np.zeros((N, steps, p))
    if np.any(stds > 0):
        if rng is None:
            raise ParameterError("sensor noise needs an rng (numpy.random.default_rng(seed))")
        for i, child in enumerate(rng.spawn(N)):
            noises[i] = child.standard_normal((steps, p)) * stds
    inf = np.inf
    outs = sensors.outputs if sensors is not None else ()
    s_quant = np.array([s.quantum or 0.0 for s in outs]) if outs else np.zeros(p)
    s_low = np.array([-inf if s.low is None else s.low for s in outs]) if outs else np.full(p, -inf)
    s_high = np.array([inf if s.high is None else s.high for s in outs]) if outs else np.full(
        p, inf)
    actuator = loop.actuator or default_actuator(plant)
    est = loop.estimator
    has_est = est is not None
    if has_est:
        Ae, Be, Le, ce = ef.Ae, ef.Be, ef.Le, ef.ce
    else:
        Ae, Be, Le, ce = np.zeros((n, n)), np.zeros((n, m)), np.zeros((n, p)), np.zeros(n)
    xh0s = (np.array([o.x for o in ops]) if estimator_x0 is None
            else np.tile(np.asarray(estimator_x0, dtype=float), (N, 1)))
    T = np.zeros((N, steps))
    X = np.zeros((N, steps, n))
    Y = np.zeros((N, steps, p))
    XH = np.zeros((N, steps, n)) if has_est else np.zeros((N, 1, n))
    U = np.zeros((N, steps, m))
    R = np.zeros((N, steps))
    lengths = np.zeros(N, dtype=np.int64)
    status = np.zeros(N, dtype=np.int64)
    contacts = np.zeros(N, dtype=np.int64)
    loop.controller.reset()
    wall0 = _time.perf_counter()
    _run_batch(
        plant_kind(plant), thetas, x0s, idx, noises, s_quant, s_low, s_high,
        int(loop.measurement_delay), has_est, xh0s, Ae, Be, Le, ce,
        meas_src, meas_idx, cf.Ac, cf.Bc, cf.Cc, cf.Dc, cf.w0, cf.u0, cf.xc0,
        cf.u_min, cf.u_max, actuator.u_min, actuator.u_max, float(actuator.quantum or 0.0),
        int(loop.control_delay), u_inits, refs, dvs, dus, Ts,
        int(substeps), ip, iv, float(lo), float(hi), bool(stop_on_loss),
        max(1, int(round(loss_time / Ts))), T, X, Y, XH, U, R, lengths, status, contacts)
    wall = _time.perf_counter() - wall0
    labels = []
    for st, c in zip(status, contacts, strict=True):
        label = _STATUS[int(st)]
        if label == "ok" and c != 0:
            label = "stuck-to-coil" if c < 0 else "levitation-lost"
        labels.append(label)
    positions = X[:, :, ip].copy()
    for i, k in enumerate(lengths):  # hold the last value after an early stop
        if k < steps:
            positions[i, k:] = positions[i, k - 1] if k > 0 else x0s[i, ip]
            U[i, k:] = U[i, k - 1] if k > 0 else u_inits[i]
    return BatchResult(time=times, reference=refs, positions=positions, inputs=U,
                       states=X if record_states else None, lengths=lengths,
                       status=tuple(labels), wall_time=wall, u_min=actuator.u_min,
                       u_max=actuator.u_max)
