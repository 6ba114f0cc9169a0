"""The sampled-data closed loop: sensors -> estimator -> controller -> actuator -> plant.

At each sampling instant ``t_k = k Ts`` (``Ts`` is the controller's) the loop reads the
sensors, updates the estimator with the input applied over the previous sample, asks the
controller for the input, passes it through the actuator, and holds it while the plant is
integrated to ``t_{k+1}`` (RK4 with sub-steps by default, compiled with numba for the built-in
plants; ``method="adaptive"`` integrates each sample with ``solve_ivp`` as a reference).
Dead time is a whole number of samples on the measurement and/or the command.

Loss of levitation is a status of the run, never an exception: the ball stops at the coil face
or the floor (events), and the run ends early when it stays there (``stop_on_loss``).
Non-finite states stop the run with status ``"diverged"``.
"""

from __future__ import annotations

import time as _time
from collections import deque
from dataclasses import dataclass

import numpy as np

from maglab.errors import ParameterError
from maglab.linear import equilibrium
from maglab.sim.actuators import Actuator, Disturbance, default_actuator
from maglab.sim.integrate import adaptive_sample, rk4_sample, rk4_sample_compiled
from maglab.sim.kernels import compiled_rhs, mechanics, python_rhs
from maglab.sim.sensors import SensorModel
from maglab.sim.trajectory import Event, Trajectory

__all__ = ["ClosedLoop", "simulate", "SIM_METHODS"]

SIM_METHODS = ("rk4", "adaptive")


@dataclass(frozen=True)
class ClosedLoop:
    """What surrounds the plant in a run.

    Attributes
    ----------
    controller : runtime controller (``Ts``, ``needs``, ``reset()``, ``step(measurement, r)``)
    estimator : runtime estimator or None. Without one a ``needs="state"`` controller gets the
        true state (ideal state feedback) and a ``needs="output"`` controller the measurements.
    sensors : SensorModel or None (ideal measurements)
    actuator : Actuator or None (saturation to the plant's input bounds)
    disturbances : tuple of :class:`~maglab.sim.actuators.Disturbance`
    measurement_delay, control_delay : int
        Dead time in whole samples (python-control only offers Pade approximations).
    """

    controller: object
    estimator: object | None = None
    sensors: SensorModel | None = None
    actuator: Actuator | None = None
    disturbances: tuple[Disturbance, ...] = ()
    measurement_delay: int = 0
    control_delay: int = 0

    def __post_init__(self) -> None:
        for name in ("measurement_delay", "control_delay"):
            value = getattr(self, name)
            if not (isinstance(value, int) and value >= 0):
                raise ParameterError(f"ClosedLoop.{name} must be a whole number of samples >= 0")
        if getattr(self.controller, "needs", None) not in ("state", "output"):
            raise ParameterError("ClosedLoop.controller must have needs = 'state' or 'output'")


def simulate(plant, loop: ClosedLoop, reference, *, duration: float | None = None,
             x0=None, rng: np.random.Generator | None = None, method: str = "rk4",
             substeps: int = 4, stop_on_loss: bool = True, loss_time: float = 0.25,
             estimator_x0=None) -> Trajectory:
    """Run the closed loop ``loop`` around ``plant`` following ``reference`` (a function of t).

    Parameters
    ----------
    duration : float, optional
        Length of the run [s]; default ``reference.duration``.
    x0 : (n,), optional
        Initial plant state; default the equilibrium at ``reference(0)``.
    rng : numpy.random.Generator, optional
        The only source of randomness (sensor noise); required when the sensors are noisy.
    method : {"rk4", "adaptive"}
    substeps : int
        RK4 steps per sample.
    stop_on_loss : bool
        End the run once the ball has rested on the coil or the floor for ``loss_time`` [s].
    estimator_x0 : (n,), optional
        Initial estimate; default the equilibrium at ``reference(0)``.
    """
    if method not in SIM_METHODS:
        raise ParameterError(f"simulate: unknown method {method!r}; allowed: {SIM_METHODS}")
    if not (isinstance(substeps, int) and substeps >= 1):
        raise ParameterError(f"simulate: substeps must be an integer >= 1, got {substeps!r}")
    ctrl, est = loop.controller, loop.estimator
    Ts = float(ctrl.Ts)
    if est is not None and abs(float(est.Ts) - Ts) > 1e-12:
        raise ParameterError(f"estimator Ts = {est.Ts} s differs from controller Ts = {Ts} s")
    if duration is None:
        duration = float(getattr(reference, "duration", 5.0))
    if not (np.isfinite(duration) and duration > 0):
        raise ParameterError(f"simulate: duration must be > 0, got {duration!r}")
    steps = int(round(duration / Ts))
    n, m, p = len(plant.states), len(plant.inputs), len(plant.outputs)
    ip, iv, mass = mechanics(plant)
    lo, hi = plant.position_bounds
    op0 = equilibrium(plant, position=float(reference(0.0)))
    x = np.array(op0.x if x0 is None else x0, dtype=float)
    if x.shape != (n,):
        raise ParameterError(f"simulate: x0 must have shape ({n},), got {x.shape}")
    actuator = loop.actuator or default_actuator(plant)
    sensors = loop.sensors

    use_compiled = method == "rk4" and compiled_rhs(plant) is not None
    if use_compiled:
        rhs, step_fn = compiled_rhs(plant), rk4_sample_compiled()
    else:
        rhs, step_fn = python_rhs(plant), rk4_sample

    ctrl.reset()
    if est is not None:
        est.reset(np.array(op0.x if estimator_x0 is None else estimator_x0, dtype=float))
    meas_buf: deque = deque()
    cmd_buf: deque = deque([op0.u.copy()] * loop.control_delay)
    u_prev = op0.u.copy()

    T = np.empty(steps)
    X = np.empty((steps, n))
    Y = np.empty((steps, p))
    XH = np.empty((steps, n)) if est is not None else None
    U = np.empty((steps, m))
    R = np.empty(steps)
    events: list[Event] = []
    solve_times: list[float] = []
    contact, contact_since, status = 0, None, "ok"
    wall0 = _time.perf_counter()
    k = 0
    for k in range(steps):
        t = k * Ts
        r = float(reference(t))
        y_true = plant.h(x, u_prev)
        y = sensors.measure(y_true, rng) if sensors is not None else y_true
        meas_buf.append(y)
        y_used = meas_buf.popleft() if len(meas_buf) > loop.measurement_delay else meas_buf[0]
        if est is not None:
            x_hat = est.update(y_used, u_prev)
            XH[k] = x_hat
            measurement = x_hat if ctrl.needs == "state" else y_used
        else:
            measurement = x if ctrl.needs == "state" else y_used
        u_cmd = actuator.apply(ctrl.step(measurement, r))
        info = getattr(ctrl, "last_info", None)
        if isinstance(info, dict) and "solve_time" in info:
            solve_times.append(float(info["solve_time"]))
        cmd_buf.append(u_cmd)
        u_applied = cmd_buf.popleft()
        T[k], X[k], Y[k], U[k], R[k] = t, x, y, u_applied, r

        u_plant, dv = u_applied.copy(), 0.0
        for d in loop.disturbances:
            if d.kind == "force":
                dv += float(d.signal(t)) / mass
            else:
                u_plant[d.index] += float(d.signal(t))
        if method == "rk4":
            x_next, c = step_fn(rhs, x, u_plant, dv, Ts, substeps, ip, iv, lo, hi)
        else:
            x_next, c = adaptive_sample(plant, x, u_plant, dv, Ts, ip, iv, lo, hi)
        u_prev = u_applied
        if not np.all(np.isfinite(x_next)):
            events.append(Event(t + Ts, "diverged", "non-finite state"))
            status = "diverged"
            k += 1
            break
        if c != contact:
            where = {-1: "coil", 1: "floor"}
            if contact != 0:
                events.append(Event(t + Ts, f"release-{where[contact]}"))
            if c != 0:
                events.append(Event(t + Ts, f"contact-{where[c]}"))
                contact_since = t + Ts
            contact = c
        x = np.asarray(x_next, dtype=float)
        if contact != 0 and stop_on_loss and (t + Ts - contact_since) >= loss_time:
            k += 1
            break
    else:
        k = steps
    if status == "ok" and contact != 0:
        status = "stuck-to-coil" if contact < 0 else "levitation-lost"
    wall = _time.perf_counter() - wall0
    return Trajectory(
        time=T[:k], states=X[:k], measurements=Y[:k],
        estimates=None if XH is None else XH[:k], inputs=U[:k], reference=R[:k],
        events=tuple(events), status=status, plant=plant.name,
        state_names=tuple(s.name for s in plant.states),
        input_names=tuple(s.name for s in plant.inputs),
        output_names=tuple(s.name for s in plant.outputs),
        position_index=ip, Ts=Ts, u_min=actuator.u_min, u_max=actuator.u_max,
        solve_times=np.array(solve_times) if solve_times else None,
        info={"wall_time": wall, "method": method, "substeps": substeps,
              "compiled_plant": use_compiled},
    )
