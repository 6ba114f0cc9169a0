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
from maglab.linear.checks import check_plant
from maglab.linear.forms import EstimatorForm
from maglab.plants.compiled import kernel_spec
from maglab.plants.registry import find_family
from maglab.sim.actuators import Actuator, Disturbance, default_actuator
from maglab.sim.integrate import (
    adaptive_sample,
    auto_substeps,
    check_substeps,
    rk4_inplace,
    rk4_sample,
)
from maglab.sim.kernel_inputs import characteristic_code
from maglab.sim.kernels import has_kernel, mechanics, python_rhs
from maglab.sim.run_cache import is_pure_reference, memo, plant_facts, reference_samples
from maglab.sim.run_numbers import COLUMNS, bound_tolerances, window_arrays
from maglab.sim.sensors import SensorModel
from maglab.sim.setpoints import setpoint_warnings
from maglab.sim.trajectory import Event, Trajectory
from maglab.sim.verdict import DEFAULT_LIMITS, VerdictLimits, judge, judged_window, verdict_of
from maglab.validation import real, real_array

__all__ = ["ClosedLoop", "simulate", "compiled_plan", "SIM_METHODS", "ENGINES"]

SIM_METHODS = ("rk4", "adaptive")
#: ``simulate(engine=...)``: the compiled loop when it can run the loop ("auto"), always
#: (an error naming why it cannot), the compiled loop specialised to the loop's sizes and
#: options (the same, compiled per loop), or the Python loop over ``step``/``update``.
ENGINES = ("auto", "python", "compiled", "specialised")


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
            if isinstance(value, bool) or not (isinstance(value, int) and value >= 0):
                raise ParameterError(f"ClosedLoop.{name} must be a whole number of samples >= 0")
        if getattr(self.controller, "needs", None) not in ("state", "output"):
            raise ParameterError("ClosedLoop.controller must have needs = 'state' or 'output'")


def simulate(plant, loop: ClosedLoop, reference, *, duration: float | None = None,
             x0=None, rng: np.random.Generator | None = None, method: str = "rk4",
             substeps: int | None = None, stop_on_loss: bool = True, loss_time: float = 0.25,
             estimator_x0=None, engine: str = "auto",
             platform: float | None = None,
             limits: VerdictLimits = DEFAULT_LIMITS) -> Trajectory:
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
    substeps : int, optional
        RK4 steps per sample; default (``None``) the fewest with ``h |lambda|max <= 0.075``
        at the operating point (:data:`maglab.sim.integrate.RK4_STEP_BOUND`; at Ts = 1 ms one
        for inteco-rig, the full Inteco models and manna, two for agh and the reduced
        double-coil model). The count used is in ``Trajectory.info["substeps"]`` (``None``
        with ``method="adaptive"``).
    stop_on_loss : bool
        End the run once the ball has rested on the coil or the floor for ``loss_time`` [s].
    estimator_x0 : (n,), optional
        Initial estimate; default the equilibrium at ``reference(0)``.
    platform : float, optional
        A support under the ball at this position [m] (the rig's adjustable platform, on which
        its logged runs start); default the plant's own floor.
    engine : {"auto", "python", "compiled", "specialised"}
        ``"compiled"`` runs the whole loop in numba (needs ``linear_form()`` on the controller
        and estimator, a built-in plant and sensors whose characteristic, if any, is a
        PolynomialPositionSensor or a HallPositionSensor);
        ``"auto"`` uses it when possible. ``"specialised"`` runs the same compiled loop
        compiled for this loop's sizes and options (:func:`maglab.sim.one_lane.
        specialised_run_one`): ~20% faster a run, for many runs of one loop; a new loop's
        first run compiles it (~10 s, then kept in numba's disk cache). All give the same
        run.
    limits : VerdictLimits
        What an ``ok`` run must meet (:mod:`maglab.sim.verdict`): ``Trajectory.status`` is
        the verdict, ``Trajectory.info["verdict"]`` its numbers and limits.
    """
    if rng is not None and not isinstance(rng, np.random.Generator):
        raise ParameterError(f"simulate: rng must be a numpy.random.Generator "
                             f"(numpy.random.default_rng(seed)) or None, got {rng!r}")
    prep = prepared_run(plant, loop, reference, duration=duration, x0=x0, method=method,
                        substeps=substeps, stop_on_loss=stop_on_loss, loss_time=loss_time,
                        estimator_x0=estimator_x0, engine=engine, platform=platform,
                        limits=limits)
    setup, facts = prep.setup, prep.facts
    wall0 = _time.perf_counter()
    kernel_time = numbers = None
    if prep.kernel is not None:
        rec, kernel_time, numbers = _run_compiled(prep, rng)
        path = "specialised-loop" if engine == "specialised" else "compiled-loop"
    else:
        rec = _run_python(prep, rng, method)
        path = "python-loop"
    T, X, Y, XH, U, R, events, status, contact, solve_times = rec
    if status == "ok" and contact != 0:
        status = "stuck-to-coil" if contact < 0 else "levitation-lost"
    ip, actuator = setup.ip, prep.actuator
    whole = T.size == setup.refs.size
    if numbers is not None and whole:  # the loop's kernel computed them on its records
        verdict = verdict_of(numbers, travel=prep.travel, limits=limits, base_status=status,
                             Ts=setup.Ts)
    else:
        window = prep.window if whole else (
            memo(_WINDOWS, (reference, T.size, setup.Ts, limits.settle_time),
                 lambda: judged_window(T, R, settle_time=limits.settle_time),
                 same=(reference,)) if is_pure_reference(reference) else None)
        verdict = judge(T, X[:, ip], R, U, actuator.u_min, actuator.u_max, travel=prep.travel,
                        base_status=status, limits=limits, window=window)
    status = verdict["status"]
    wall = _time.perf_counter() - wall0
    diagnostics = getattr(loop.controller, "diagnostics", None)  # MPC: fallback counts
    return Trajectory(
        time=T, states=X, measurements=Y, estimates=XH, inputs=U, reference=R,
        events=tuple(events), status=status, plant=plant.name,
        state_names=facts.state_names, input_names=facts.input_names,
        output_names=facts.output_names,
        position_index=ip, Ts=setup.Ts, u_min=actuator.u_min, u_max=actuator.u_max,
        solve_times=np.array(solve_times) if solve_times else None,
        info={"wall_time": wall, "method": method,
              "substeps": setup.substeps if method == "rk4" else None,
              "compiled_plant": prep.compiled_plant, "engine": path,
              "kernel_time": kernel_time, "verdict": verdict,
              "controller_diagnostics": diagnostics() if callable(diagnostics) else None,
              "warnings": list(prep.warnings)},
    )


@dataclass(frozen=True, eq=False)
class PreparedRun:
    """What :func:`simulate` computes from its arguments before the run (all read-only):
    the checked :class:`RunSetup`, the plant's facts, the loop's actuator, the plant's travel
    [m] (the scale of the verdict's limits), the set-point warnings, whether the plant's
    compiled kernel integrates it, the verdict's window over the whole run (or None: a
    user's reference, sampled afresh), and for the compiled loop ``kernel``: ``(kind,
    inputs, noisy, run, packed)``, the plant's kernel kind, the loop's input records
    (:class:`maglab.sim.kernel_inputs.KernelInputs` with no output lanes: each run gives its
    own; the kernel only reads the rest), whether the sensors draw noise, the kernel and
    (the specialised one's) the records and ``judged`` packed (:func:`_kernel_records`);
    ``judged``: the window's arrays and the input bounds and their tolerances, as the
    kernel computes the verdict's numbers with them
    (:func:`maglab.sim.run_numbers.lane_numbers`; empty without a window); ``time``,
    ``reference`` ``(steps,)``: the sample times [s] and the reference [m] of the whole run,
    read-only (every run of these arguments returns them)."""

    setup: RunSetup
    facts: object
    actuator: Actuator
    travel: float
    warnings: tuple[str, ...]
    compiled_plant: bool
    window: object
    kernel: tuple | None
    judged: tuple
    time: np.ndarray
    reference: np.ndarray


_PREPARED: dict = {}


def prepared_run(plant, loop, reference, *, duration, x0, method, substeps, stop_on_loss,
                 loss_time, estimator_x0, engine, platform, limits) -> PreparedRun:
    """The :class:`PreparedRun` of ``simulate``'s arguments (its checks included: bad ones
    raise :class:`ParameterError` here). Remembered when every argument is hashable (a loop
    whose actuator holds arrays is not) and the reference and the disturbances are maglab's
    own (frozen) signals, keyed by the plant, the loop and the reference (by identity first),
    the designs' periods and linear forms (the objects, held by the entry), and
    the other arguments with their types (``1`` is not ``True`` to the checks); a repeated
    run then redoes none of it: ``simulate`` spent ~1 ms of Python on a cold heap here."""
    def compute():
        return _prepare(plant, loop, reference, duration=duration, x0=x0, method=method,
                        substeps=substeps, stop_on_loss=stop_on_loss, loss_time=loss_time,
                        estimator_x0=estimator_x0, engine=engine, platform=platform,
                        limits=limits)

    if not (isinstance(loop, ClosedLoop) and x0 is None and estimator_x0 is None
            and is_pure_reference(reference)
            and all(is_pure_reference(d.signal) for d in loop.disturbances)):
        return compute()  # its checks name what is wrong
    ctrl, est = loop.controller, loop.estimator
    # the forms themselves (read-only, hashed by identity), held by the entry: an id alone
    # could be a later form's once the first is freed (a set_gains makes a new one)
    forms = tuple(o.linear_form() if hasattr(o, "linear_form") else None
                  for o in (ctrl, est) if o is not None)
    typed = tuple((type(v), v) for v in (duration, method, substeps, stop_on_loss, loss_time,
                                         engine, platform))
    key = (plant, loop, reference, limits, getattr(ctrl, "Ts", None),
           getattr(est, "Ts", None), *forms, typed)
    return memo(_PREPARED, key, compute,
                same=(plant, loop, reference, limits, *(f for f in forms if f is not None)))


def _prepare(plant, loop, reference, *, duration, x0, method, substeps, stop_on_loss,
             loss_time, estimator_x0, engine, platform, limits) -> PreparedRun:
    """:func:`prepared_run`'s computation (every check of ``simulate``'s arguments)."""
    if not isinstance(engine, str) or engine not in ENGINES:
        raise ParameterError(f"simulate: engine must be one of {', '.join(ENGINES)}, "
                             f"got {engine!r}")
    if not isinstance(method, str) or method not in SIM_METHODS:
        raise ParameterError(f"simulate: unknown method {method!r}; allowed: {SIM_METHODS}")
    if not isinstance(limits, VerdictLimits):
        raise ParameterError(f"simulate: limits must be a VerdictLimits, got {limits!r}")
    Ts, duration = check_loop(plant, loop, reference, duration, who="simulate")
    steps = int(round(duration / Ts))
    facts = plant_facts(plant)
    n, m = facts.n, facts.m
    ip, iv, mass = mechanics(plant)
    lo, hi = facts.position_bounds
    platform = real(platform, who="simulate:", name="platform", optional=True)
    loss_time = real(loss_time, who="simulate:", name="loss_time", positive=True)
    if not isinstance(stop_on_loss, bool | np.bool_):
        raise ParameterError(f"simulate: stop_on_loss must be true or false, got {stop_on_loss!r}")
    travel = float(hi - lo)
    if platform is not None:
        if not (lo < platform <= hi):
            raise ParameterError(
                f"simulate: platform = {platform!r} m must lie in ({lo}, {hi}] m, the travel"
            )
        hi = float(platform)
    r0 = (memo(_STARTS, reference, lambda: float(reference(0.0)), same=(reference,))
          if is_pure_reference(reference) else float(reference(0.0)))
    op0 = _operating_point(plant, r0)
    substeps = (_default_substeps(plant, r0, Ts) if substeps is None else
                check_substeps(substeps, plant, op0, Ts, who="simulate"))
    x = np.array(op0.x) if x0 is None else real_array(x0, who="simulate:", name="x0",
                                                       shape=(n,))
    actuator = loop.actuator or default_actuator(plant)
    est_x0 = (np.array(op0.x) if estimator_x0 is None else
              real_array(estimator_x0, who="simulate:", name="estimator_x0", shape=(n,)))
    refs, dvs, dus = _sampled_signals(loop, reference, steps, Ts, mass, m)
    warnings = _setpoint_warnings(plant, loop, reference, refs, Ts)
    setup = RunSetup(plant=plant, loop=loop, x0=x, est_x0=est_x0, u_init=np.array(op0.u),
                     refs=refs, dvs=dvs, dus=dus, Ts=Ts, substeps=substeps, ip=ip,
                     iv=iv, lo=float(lo), hi=float(hi), stop_on_loss=bool(stop_on_loss),
                     loss_steps=max(1, int(round(loss_time / Ts))))
    ready, why = (None, "") if engine == "python" else compiled_plan(plant, loop, method=method)
    if engine in ("compiled", "specialised") and ready is None:
        raise ParameterError(f"simulate: the {engine} engine cannot run this loop: {why}")
    time = np.arange(steps) * Ts
    window = (memo(_WINDOWS, (reference, steps, Ts, limits.settle_time),
                   lambda: judged_window(time, refs, settle_time=limits.settle_time),
                   same=(reference,))
              if is_pure_reference(reference) else None)
    reference_copy = refs.copy()
    judged = _judged_records(window, steps, actuator)
    for a in (time, reference_copy):
        a.setflags(write=False)
    return PreparedRun(setup=setup, facts=facts, actuator=actuator, travel=travel,
                       warnings=tuple(warnings),
                       compiled_plant=method == "rk4" and has_kernel(plant), window=window,
                       kernel=None if ready is None else _kernel_records(
                           setup, ready, judged, specialised=engine == "specialised"),
                       judged=judged, time=time,
                       reference=reference_copy)


def _judged_records(window, steps: int, actuator) -> tuple:
    """``PreparedRun.judged``: ``(mask, starts, stops, held, u_min, u_max, lo_tol,
    hi_tol)`` of the judged window over ``steps`` samples and the actuator's bounds (the
    kernel's arrays: private, writable), or empty ones without a window."""
    if window is None:
        none = np.zeros(0)
        return (np.zeros(0, dtype=np.bool_), np.zeros(0, dtype=np.int64),
                np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.bool_), none, none, none,
                none)
    u_min, u_max = (np.array(b, dtype=float) for b in (actuator.u_min, actuator.u_max))
    tol = bound_tolerances(u_min, u_max)  # the same at both bounds (the kernel only reads)
    return (*(a.copy() for a in window_arrays(window, steps)), u_min, u_max, tol, tol)


@dataclass(frozen=True, eq=False)
class RunSetup:
    """What both engines run: the loop, the initial values, the sampled signals
    (``refs``/``dvs`` ``(steps,)``, ``dus (steps, m)``), the integration and contact settings."""

    plant: object
    loop: ClosedLoop
    x0: np.ndarray
    est_x0: np.ndarray
    u_init: np.ndarray
    refs: np.ndarray
    dvs: np.ndarray
    dus: np.ndarray
    Ts: float
    substeps: int
    ip: int
    iv: int
    lo: float
    hi: float
    stop_on_loss: bool
    loss_steps: int


_OPS: dict = {}
_STARTS: dict = {}
_SUBSTEPS: dict = {}
_WINDOWS: dict = {}
_WARNINGS: dict = {}


def _setpoint_warnings(plant, loop, reference, refs, Ts: float) -> list[str]:
    """:func:`setpoint_warnings` of the run's set points (remembered for maglab's own
    references: they depend on the plant, the sensors and the reference alone)."""
    if loop.sensors is None:
        return []

    def compute():
        return setpoint_warnings(plant, refs, sensors=loop.sensors)

    if not is_pure_reference(reference):
        return compute()
    return list(memo(_WARNINGS, (plant, loop.sensors, reference, refs.size, Ts),
                     lambda: tuple(compute()), same=(plant, loop.sensors, reference)))


def _operating_point(plant, position: float):
    """``equilibrium(plant, position=position)``, remembered per (plant, position): the plants
    are frozen and their equilibria pure (the caller only reads it)."""
    return memo(_OPS, (plant, position), lambda: equilibrium(plant, position=position),
                same=(plant,))


def _default_substeps(plant, position: float, Ts: float) -> int:
    """:func:`auto_substeps` at the equilibrium at ``position``, remembered."""
    return memo(_SUBSTEPS, (plant, position, Ts),
                lambda: auto_substeps(plant, _operating_point(plant, position), Ts),
                same=(plant,))


def check_loop(plant, loop: ClosedLoop, reference, duration, *, who: str):
    """``(Ts, duration)`` after the checks every engine needs: the estimator runs at the
    controller's period, the duration is positive (default the reference's), the sensor model
    has one sensor per plant output."""
    check_plant(who, plant)
    if not isinstance(loop, ClosedLoop):
        raise ParameterError(f"{who}: loop must be a maglab.sim.ClosedLoop, got "
                             f"{type(loop).__name__}")
    if not callable(reference):
        raise ParameterError(f"{who}: reference must be a function of time [s] -> set point "
                             f"[m] (maglab.sim.Step, reference_by_name...), got {reference!r}")
    ctrl, est = loop.controller, loop.estimator
    if getattr(ctrl, "Ts", None) is None:
        raise ParameterError(f"{who}: the controller has no sampling period (a continuous "
                             "design: give Ts= to the design function)")
    Ts = real(ctrl.Ts, who=f"{who}:", name="controller Ts", positive=True)
    if est is not None and abs(float(est.Ts) - Ts) > 1e-12:
        raise ParameterError(f"estimator Ts = {est.Ts} s differs from controller Ts = {Ts} s")
    if duration is None:
        duration = float(getattr(reference, "duration", 5.0))
    duration = real(duration, who=f"{who}:", name="duration (seconds)", positive=True)
    if int(round(duration / Ts)) < 1:
        raise ParameterError(f"{who}: duration = {duration:g} s is shorter than one sample "
                             f"(Ts = {Ts:g} s); give at least {Ts:g} s")
    p = plant_facts(plant).p
    if loop.sensors is not None and len(loop.sensors.outputs) != p:
        raise ParameterError(
            f"SensorModel has {len(loop.sensors.outputs)} outputs, the plant gives {p}"
        )
    return Ts, duration


_WHERE = {-1: "coil", 1: "floor"}


def _routing(plant, loop):
    """Which signals feed the estimator and the controller, by name.

    Returns ``(est_idx, src, ctrl_idx)``: the plant outputs the estimator reads (its
    ``output_names``, default all), and for the controller the source (0 true state, 1 the
    estimate, 2 the measurements) and the indices of the entries it reads (its
    ``measurement_names``, default all states or all outputs). With an estimator, an
    output-feedback controller reads the estimated values of its outputs (the rig's PID-with-KF
    runs).
    """
    facts = plant_facts(plant)
    outs, states = list(facts.output_names), list(facts.state_names)
    ctrl, est = loop.controller, loop.estimator

    def indices(names, pool, what):
        missing = [n for n in names if n not in pool]
        if missing:
            raise ParameterError(
                f"simulate: the {what} reads {missing[0]!r}, which {plant.name} does not have "
                f"(it has {', '.join(pool)})"
            )
        return np.array([pool.index(n) for n in names], dtype=np.int64)

    est_idx = None
    if est is not None:
        est_idx = indices(tuple(getattr(est, "output_names", outs)), outs, "estimator")
    if ctrl.needs == "state":
        names = tuple(getattr(ctrl, "measurement_names", states))
        return est_idx, (1 if est is not None else 0), indices(names, states, "controller")
    names = tuple(getattr(ctrl, "measurement_names", outs))
    if est is not None and all(n in states for n in names):
        return est_idx, 1, indices(names, states, "controller")
    return est_idx, 2, indices(names, outs, "controller")


def _sampled_signals(loop, reference, steps: int, Ts: float, mass: float, m: int):
    """``(r, dv, du)`` at every sample: the reference [m], the disturbance acceleration
    [m/s^2] and the input disturbances ``(steps, m)``."""
    refs, forces, dus = sampled_inputs(loop, reference, steps, Ts, m)
    return refs, force_accelerations(forces, mass, steps), dus


def sampled_inputs(loop, reference, steps: int, Ts: float, m: int):
    """``(r, forces, du)``: the reference [m], the force disturbance signals [N] (a list, in
    the loop's order) and the input disturbances ``(steps, m)`` at every sample."""
    times = np.arange(steps) * Ts if loop.disturbances else None
    # maglab's references are frozen: their samples are remembered (and copied, so that the
    # caller owns them)
    refs = reference_samples(reference, steps, Ts,
                             lambda: _sampled(reference, np.arange(steps) * Ts,
                                              "reference")).copy()
    forces, dus = [], np.zeros((steps, m))
    for d in loop.disturbances:
        values = _sampled(d.signal, times, "disturbance")
        if d.kind == "force":
            forces.append(values)
        else:
            dus[:, d.index] += values
    return refs, forces, dus


def force_accelerations(forces, mass: float, steps: int) -> np.ndarray:
    """The velocity-derivative disturbance ``sum F / mass`` [m/s^2] of the force signals."""
    dvs = np.zeros(steps)
    for values in forces:
        dvs += values / mass
    return dvs


def _sampled(fun, times: np.ndarray, what: str) -> np.ndarray:
    """``fun`` at every sample time: vectorised when it accepts an array, else per sample."""
    values = None
    try:
        vec = np.asarray(fun(times), dtype=float)
        values = vec if vec.shape == times.shape else None
    except (TypeError, ValueError):
        pass
    if values is None:
        values = np.array([float(fun(float(t))) for t in times])
    if not np.all(np.isfinite(values)):
        raise ParameterError(f"simulate: the {what} signal has non-finite values")
    return values


def _run_python(prep: PreparedRun, rng, method: str):
    """The loop in Python over the controller's ``step`` and the estimator's ``update``; the
    plant through its compiled kernel when its family has one (RK4), else its own ``f``; the
    sensor noise drawn from ``rng``."""
    setup = prep.setup
    plant, loop = setup.plant, setup.loop
    x, est_x0, refs, dvs, dus = setup.x0, setup.est_x0, setup.refs, setup.dvs, setup.dus
    Ts, substeps, ip, iv, lo, hi = (setup.Ts, setup.substeps, setup.ip, setup.iv, setup.lo,
                                    setup.hi)
    stop_on_loss, loss_steps = setup.stop_on_loss, setup.loss_steps
    spec = kernel_spec(plant) if method == "rk4" else None
    compiled = spec is not None
    ctrl, est, sensors = loop.controller, loop.estimator, loop.sensors
    est_idx, src, ctrl_idx = _routing(plant, loop)
    if compiled:
        kind, theta, work = spec[0], spec[1], np.empty((5, x.size))
    else:
        f = python_rhs(plant)
    actuator = loop.actuator or default_actuator(plant)
    steps, n, m, p = refs.size, x.size, len(plant.inputs), len(plant.outputs)
    ctrl.reset()
    if est is not None:
        est.reset(est_x0.copy())
    meas_buf: deque = deque()
    cmd_buf: deque = deque([setup.u_init.copy()] * loop.control_delay)
    u_prev = setup.u_init.copy()
    n_solves = len(getattr(ctrl, "solve_times", []))
    X, Y, U = np.empty((steps, n)), np.empty((steps, p)), np.empty((steps, m))
    XH = np.empty((steps, n)) if est is not None else None
    events: list[Event] = []
    contact, since, status, k_end = 0, 0, "ok", steps
    for k in range(steps):
        t = k * Ts
        r = refs[k]
        y_true = plant.h(x, u_prev)
        y = sensors.measure(y_true, rng) if sensors is not None else y_true
        meas_buf.append(y)
        y_used = meas_buf.popleft() if len(meas_buf) > loop.measurement_delay else meas_buf[0]
        if est is not None:
            x_hat = est.update(y_used[est_idx], u_prev)
            XH[k] = x_hat
        measurement = (x if src == 0 else x_hat if src == 1 else y_used)[ctrl_idx]
        u_cmd = actuator.apply(ctrl.step(measurement, r))
        cmd_buf.append(u_cmd)
        u_applied = cmd_buf.popleft()
        X[k], Y[k], U[k] = x, y, u_applied
        u_plant = u_applied + dus[k]
        if method == "rk4" and compiled:
            x_next = x.copy()
            c = rk4_inplace(kind, theta, x_next, u_plant, dvs[k], Ts, substeps, ip, iv, lo, hi,
                            work)
        elif method == "rk4":
            x_next, c = rk4_sample(f, x, u_plant, dvs[k], Ts, substeps, ip, iv, lo, hi)
        else:
            x_next, c = adaptive_sample(plant, x, u_plant, dvs[k], Ts, ip, iv, lo, hi)
        u_prev = u_applied
        if not np.all(np.isfinite(x_next)):
            events.append(Event(t + Ts, "diverged", "non-finite state"))
            status, k_end = "diverged", k + 1
            break
        if c != contact:
            if contact != 0:
                events.append(Event(t + Ts, f"release-{_WHERE[contact]}"))
            if c != 0:
                events.append(Event(t + Ts, f"contact-{_WHERE[c]}"))
                since = k + 1
            contact = c
        x = np.asarray(x_next, dtype=float)
        if contact != 0 and stop_on_loss and (k + 1 - since) >= loss_steps:
            k_end = k + 1
            break
    XH = None if XH is None else XH[:k_end]
    # controllers that time their own steps (MPC: the whole step, QP included)
    solve_times = [float(s) for s in getattr(ctrl, "solve_times", [])[n_solves:]]
    return (prep.time[:k_end], X[:k_end], Y[:k_end], XH, U[:k_end], prep.reference[:k_end],
            events, status, contact, solve_times)


def compiled_plan(plant, loop, *, method: str = "rk4"):
    """``(ready, "")`` when the compiled loop can run ``loop`` around ``plant``, else
    ``(None, why)``: ``ready`` is ``(out_idx, cform, eform, source, index)``, the output
    selection, the controller's and estimator's linear forms (the estimator gain on the plant's
    full output vector) and what the controller reads (see :func:`_routing`)."""
    from maglab.sim.compiled_loop import output_selection

    ctrl, est = loop.controller, loop.estimator
    if method != "rk4":
        return None, f"method={method!r} integrates each sample with solve_ivp in Python"
    family = find_family(plant)
    if family is None:
        return None, (f"{plant.name} is a {type(plant).__name__}, no registered plant family "
                      "(maglab.plants.registry), so it has no compiled kernel")
    if family.kernel is None:
        return None, f"the {family.name} family has no compiled kernel (its own f runs)"
    if kernel_spec(plant) is None:  # e.g. an AGH plant with another inductance law
        return None, (f"the {family.name} family's kernel does not cover {plant.name}'s "
                      "parameters (its own f runs)")
    idx = memo(_SELECTIONS, plant, lambda: output_selection(plant), same=(plant,))
    if idx is None:
        return None, f"{plant.name}'s output map h is not a selection of states"
    if loop.sensors is not None:
        names = plant_facts(plant).output_names
        for q, s in enumerate(loop.sensors.outputs):
            if characteristic_code(s.characteristic) is None:
                out = names[q] if q < len(names) else f"output {q}"
                return None, (f"the sensor of {out!r} has a "
                              f"{type(s.characteristic).__name__} characteristic; only a "
                              "PolynomialPositionSensor or a HallPositionSensor runs compiled")
    for role, obj in (("controller", ctrl), ("estimator", est)):
        if obj is not None and not hasattr(obj, "linear_form"):
            return None, f"the {role} {type(obj).__name__} has no linear_form()"
    cform = ctrl.linear_form()
    if cform is None:
        return None, (f"the controller {type(ctrl).__name__} is not linear up to the clip "
                      "(linear_form() is None)")
    eform = est.linear_form() if est is not None else None
    if est is not None and eform is None:
        return None, (f"the estimator {type(est).__name__} is not linear "
                      "(linear_form() is None)")
    # the routing and the forms' checks depend on the plant and the two design objects alone
    # (their forms are read-only): remembered per (plant, controller, estimator, forms), the
    # entry holding the forms so that their ids stay theirs
    key = (plant, ctrl, est, id(cform), id(eform))
    return memo(_PLANS, key, lambda: (_checked_plan(plant, loop, idx, cform, eform),
                                      cform, eform), same=(plant, ctrl, est))[0], ""


def _checked_plan(plant, loop, idx, cform, eform):
    """The ``ready`` tuple of :func:`compiled_plan` from the forms, after their shape checks."""
    est_idx, src, ctrl_idx = _routing(plant, loop)
    facts = plant_facts(plant)
    n, m = facts.n, facts.m
    if cform.Dc.shape != (m, ctrl_idx.size + 1):
        raise ParameterError(
            f"the controller's linear form maps {cform.Dc.shape[1]} signals to "
            f"{cform.Dc.shape[0]} inputs; {plant.name} needs {ctrl_idx.size} measured signals "
            f"and the reference to {m} inputs"
        )
    if eform is not None and (eform.Ae.shape != (n, n) or eform.Be.shape != (n, m)
                              or eform.Le.shape != (n, est_idx.size)):
        raise ParameterError(
            f"the estimator's linear form has Ae {eform.Ae.shape}, Be {eform.Be.shape}, Le "
            f"{eform.Le.shape}; {plant.name} needs ({n}, {n}), ({n}, {m}), ({n}, {est_idx.size})"
        )
    if eform is not None:  # estimator gain on the plant's full output vector
        Le = np.zeros((eform.Le.shape[0], idx.size))
        Le[:, est_idx] = eform.Le
        eform = EstimatorForm(Ae=eform.Ae, Be=eform.Be, Le=Le, ce=eform.ce)
    return (idx, cform, eform, src, ctrl_idx)


_PLANS: dict = {}
_SELECTIONS: dict = {}
#: The generator handed to the compiled loop of a run without noise (never drawn from).
_NO_DRAWS = np.random.default_rng(0)


def _compiled_ready(plant, loop):
    """The ``ready`` tuple of :func:`compiled_plan`, or None when the loop cannot compile."""
    return compiled_plan(plant, loop)[0]


def _kernel_records(setup: RunSetup, ready, judged: tuple, *, specialised: bool) -> tuple:
    """``PreparedRun.kernel`` of a run the compiled loop can run: ``(kind, inputs, noisy,
    run, packed)``, ``run`` the loop's kernel: :func:`maglab.sim.one_lane.run_one`
    (``packed`` None), or with ``specialised`` the one compiled for its
    :func:`~maglab.sim.one_lane.loop_shape`, which takes the records and ``judged`` packed
    (:func:`maglab.sim.packed_records.pack`, ``packed``)."""
    from maglab.sim.kernel_inputs import kernel_inputs
    from maglab.sim.one_lane import loop_shape, run_one, specialised_run_one
    from maglab.sim.packed_records import pack

    plant, loop = setup.plant, setup.loop
    kind, theta = kernel_spec(plant)
    inputs = kernel_inputs(
        plant, loop, ready, runs=1, refs=setup.refs, dv=setup.dvs[None, :], du=setup.dus,
        Ts=setup.Ts, substeps=setup.substeps, stop_on_loss=setup.stop_on_loss,
        loss_steps=setup.loss_steps, x0=setup.x0, est_x0=setup.est_x0, u_init=setup.u_init,
        theta=theta, lo=setup.lo, hi=setup.hi, record_states=True, record_measurements=True,
        record_positions=False,  # the states hold them
        copy_signals=False,  # the setup's own arrays, which the kernel only reads
        events=0, output_runs=0)  # each run allocates its own outputs
    noisy = bool(np.any(inputs.sensors.noise_std > 0))
    if not specialised:
        return kind, inputs, noisy, run_one, None
    # the shape of the records a run gives the kernel (its own outputs: states, readings and
    # the estimates when there is an estimator)
    facts = plant_facts(plant)
    probe = inputs._replace(out=_run_outputs(1, facts, loop.estimator is not None))
    packed = pack((tuple(inputs[:6]), judged))
    run = specialised_run_one(loop_shape(probe, noisy), tuple(inputs.sensors.out_idx),
                              tuple(inputs.controller.index), packed.layout)
    return kind, inputs, noisy, run, packed


def _run_compiled(prep: PreparedRun, rng):
    """One run in the single run's compiled loop (:func:`maglab.sim.one_lane.run_one`, or
    its specialised form: the noise drawn in it from ``rng``); returns the record, the
    kernel's own time [s] (``Trajectory.info["kernel_time"]``) and the verdict's numbers the
    kernel computed (None without a judged window; valid when the run lasted every sample).

    The controller and the estimator objects are not touched: the kernel runs their linear
    forms, from the forms' initial states."""
    from maglab.sim.compiled_loop import EVENT_CODES

    setup, (kind, records, noisy, run, packed) = prep.setup, prep.kernel
    est = setup.loop.estimator
    if noisy and rng is None:
        raise ParameterError("sensor noise needs an rng (numpy.random.default_rng(seed))")
    out = _run_outputs(setup.refs.size, prep.facts, est is not None)
    judged = prep.judged
    numbers = np.empty(len(COLUMNS) if judged[0].size else 0)
    draws = rng if noisy else _NO_DRAWS
    t0 = _time.perf_counter()
    if packed is None:
        run(kind, records._replace(out=out), draws, noisy, (*judged, numbers))
    else:
        run(kind, packed.floats, packed.ints, packed.flags, packed.meta, out, draws, noisy,
            numbers)
    kernel_time = _time.perf_counter() - t0
    k = int(out.k_end[0])
    events = [Event(float(out.ev_t[0, i]), EVENT_CODES[int(out.ev_code[0, i])],
                    "non-finite state" if out.ev_code[0, i] == 9 else "")
              for i in range(out.n_ev[0])]
    status = "diverged" if out.status[0] == 1 else "ok"
    return (prep.time[:k], out.X[0, :k], out.Y[0, :k],
            out.XH[0, :k] if est is not None else None, out.U[0, :k], prep.reference[:k],
            events, status, int(out.contact[0]), []), kernel_time, (numbers if numbers.size
                                                                     else None)


def _run_outputs(steps: int, facts, has_estimator: bool):
    """A single run's output records over ``steps`` samples: the states, readings, inputs
    and (``has_estimator``) estimates, and room for its events."""
    from maglab.sim.kernel_inputs import loop_outputs

    return loop_outputs(1, steps, n=facts.n, m=facts.m, p=facts.p, record_states=True,
                        record_measurements=True, has_estimator=has_estimator,
                        record_positions=False,  # the states hold them
                        events=2 * steps + 1)  # at most two per sample (a release, a contact)
