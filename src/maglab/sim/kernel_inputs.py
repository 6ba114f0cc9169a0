"""The compiled loop's inputs as a few typed records, built in one place.

:func:`maglab.sim.compiled_loop.run_lanes` takes its inputs as the records below (numba types
each as a named tuple of arrays and scalars): the plant lanes, the sensors, the estimator
form, the controller form, the actuator, the run's signals and settings, and the outputs. They
are built only by :func:`kernel_inputs` (``simulate`` builds one lane, ``simulate_batch`` one
lane per run and fills the per-run entries), so the kernel, the single run and the batch
cannot drift apart; :func:`lanes` cuts the runs of a chunk out of them.

Shapes: ``L`` lanes (runs), ``n`` states, ``m`` inputs, ``p`` plant outputs, ``q`` entries of
the plant's parameter vector, ``nc``/``nw`` the controller's states and signals (see
:class:`maglab.linear.forms.ControllerForm`). Entries marked *per lane* have ``L`` first.
All arrays are private, writable, C-contiguous copies: numba types a read-only array apart
(another compilation), and the forms' arrays are read-only.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from maglab.plants.sensors import INVERSE_GRID, HallPositionSensor, PolynomialPositionSensor
from maglab.sim.actuators import default_actuator
from maglab.sim.run_cache import memo, plant_facts

__all__ = ["PlantLanes", "SensorInputs", "EstimatorInputs", "ControllerInputs",
           "ActuatorInputs", "RunInputs", "LoopOutputs", "KernelInputs", "kernel_inputs",
           "lanes", "loop_outputs", "PER_LANE", "CHARACTERISTIC_CODES", "characteristic_code"]

#: ``SensorInputs.char_kind`` codes: the static characteristic an output is read through.
CHARACTERISTIC_CODES = {None: 0, PolynomialPositionSensor: 1, HallPositionSensor: 2}


def characteristic_code(characteristic) -> int | None:
    """The code of ``characteristic`` in :data:`CHARACTERISTIC_CODES` (its exact type), or
    ``None`` when the compiled loop has no transcription of it."""
    return CHARACTERISTIC_CODES.get(None if characteristic is None else type(characteristic))


class PlantLanes(NamedTuple):
    theta: np.ndarray  # (L, q) per lane: the family's named parameter vector
    x0: np.ndarray  # (L, n) per lane: initial state
    lo: np.ndarray  # (L,) per lane: coil face (contact below) [m]
    hi: np.ndarray  # (L,) per lane: floor or platform (contact above) [m]
    ip: int  # position state
    iv: int  # velocity state (the force disturbances act on it)


class SensorInputs(NamedTuple):
    out_idx: np.ndarray  # (p,) int: the state each output reads (``h`` is a selection)
    noise_std: np.ndarray  # (p,) scale of the unit normal draws
    quantum: np.ndarray  # (p,) 0: none
    low: np.ndarray  # (p,) saturation of the reading (-inf: none)
    high: np.ndarray  # (p,) (+inf: none)
    char_kind: np.ndarray  # (p,) int: the characteristic read through (CHARACTERISTIC_CODES)
    coef: np.ndarray  # (p, w) polynomial: its ascending coefficients; Hall: offset [V],
    #                   sensitivity [V/G], p1 [m], p2 (y = p1 (B/G)^p2)
    dcoef: np.ndarray  # (p, w) those of its derivative
    unit: np.ndarray  # (p,) position unit of its argument [m]
    x_min: np.ndarray  # (p,)
    x_max: np.ndarray  # (p,)
    grid: np.ndarray  # (p, g) positions of the inverse table
    table: np.ndarray  # (p, g) voltages there
    delay: int  # measurement dead time [samples]


class EstimatorInputs(NamedTuple):
    on: bool  # an estimator runs
    x0: np.ndarray  # (L, n) per lane: initial estimate
    Ae: np.ndarray  # (n, n)  x_hat = Ae x_hat + Be u_prev + Le y + ce
    Be: np.ndarray  # (n, m)
    Le: np.ndarray  # (n, p) on the plant's full output vector
    ce: np.ndarray  # (n,)


class ControllerInputs(NamedTuple):
    source: int  # what it reads: 0 true state, 1 estimate, 2 measurements
    index: np.ndarray  # (nw - 1,) int: the entries read
    Ac: np.ndarray
    Bc: np.ndarray
    Cc: np.ndarray
    Dc: np.ndarray
    w0: np.ndarray
    u0: np.ndarray
    xc0: np.ndarray
    Bs: np.ndarray
    Fc: np.ndarray
    windup: np.ndarray
    u_min: np.ndarray
    u_max: np.ndarray


class ActuatorInputs(NamedTuple):
    u_min: np.ndarray  # (L, m) per lane
    u_max: np.ndarray  # (L, m) per lane
    quantum: float  # 0: none
    delay: int  # command dead time [samples]
    u_init: np.ndarray  # (L, m) per lane: the input before the first sample


class RunInputs(NamedTuple):
    noise: np.ndarray  # (L, steps, p) per lane unit normal draws, or (L, 0, p): no noise
    ref: np.ndarray  # (steps,) reference [m]
    dv: np.ndarray  # (1 or L, steps): force disturbance acceleration, shared or per lane
    du: np.ndarray  # (steps, m) input disturbances
    Ts: float
    substeps: int  # RK4 steps per sample
    stop_on_loss: bool
    loss_steps: int


class LoopOutputs(NamedTuple):
    P: np.ndarray  # (L, steps) position at every sample
    U: np.ndarray  # (L, steps, m) applied input
    X: np.ndarray  # (L, steps or 0, n) states (0: not recorded)
    Y: np.ndarray  # (L, steps or 0, p) measurements
    XH: np.ndarray  # (L, steps or 0, n) estimates
    ev_t: np.ndarray  # (L, E) event times
    ev_code: np.ndarray  # (L, E) int event codes (compiled_loop.EVENT_CODES)
    k_end: np.ndarray  # (L,) int samples run
    status: np.ndarray  # (L,) int 0 ok, 1 diverged
    contact: np.ndarray  # (L,) int -1 coil, 0 free, +1 floor at the end
    n_ev: np.ndarray  # (L,) int events recorded


class KernelInputs(NamedTuple):
    plant: PlantLanes
    sensors: SensorInputs
    estimator: EstimatorInputs
    controller: ControllerInputs
    actuator: ActuatorInputs
    run: RunInputs
    out: LoopOutputs


#: The per-lane entries of each record (cut by :func:`lanes`).
PER_LANE = {"plant": ("theta", "x0", "lo", "hi"), "estimator": ("x0",),
            "actuator": ("u_min", "u_max", "u_init"), "run": ("noise", "dv"),
            "out": LoopOutputs._fields}


def lanes(inputs: KernelInputs, sl: slice) -> KernelInputs:
    """The records of the runs ``sl`` (views: the kernel writes into the callers' outputs);
    a shared ``dv`` (first axis 1) stays shared."""
    parts = {}
    for name, record in inputs._asdict().items():
        cut = {}
        for field in PER_LANE.get(name, ()):
            value = getattr(record, field)
            if not (name == "run" and field == "dv" and value.shape[0] == 1):
                cut[field] = value[sl]
        parts[name] = record._replace(**cut)
    return KernelInputs(**parts)


def _own(a, dtype=float) -> np.ndarray:
    return np.array(a, dtype=dtype, order="C", copy=True)


def _sensor_inputs(plant, loop, out_idx) -> SensorInputs:
    p = plant_facts(plant).p
    outs = loop.sensors.outputs if loop.sensors is not None else ()
    inf = np.inf
    stds = np.array([s.noise_std for s in outs]) if outs else np.zeros(p)
    quant = np.array([s.quantum or 0.0 for s in outs]) if outs else np.zeros(p)
    low = np.array([-inf if s.low is None else s.low for s in outs]) if outs else np.full(p, -inf)
    high = np.array([inf if s.high is None else s.high for s in outs]) if outs else np.full(p, inf)
    chars = [s.characteristic for s in outs] if outs else [None] * p
    codes = np.array([characteristic_code(c) for c in chars], dtype=np.int64)
    width = max([len(c.coefficients) if k == 1 else 4 for c, k in zip(chars, codes, strict=True)
                 if k], default=1)
    coef, dcoef = np.zeros((p, width)), np.zeros((p, width))
    unit, x_min, x_max = np.ones(p), np.zeros(p), np.zeros(p)
    grids = INVERSE_GRID if np.any(codes == 1) else 1
    grid, table = np.zeros((p, grids)), np.zeros((p, grids))
    for q, c in enumerate(chars):
        if codes[q] == 2:  # HallPositionSensor: its four constants, as it computes them
            coef[q, :4] = c.offset, c.sensitivity, c.p1 * 1e-3, c.p2
            x_min[q], x_max[q] = c.x_min, c.x_max
        if codes[q] != 1:
            continue
        cq = np.asarray(c.coefficients, dtype=float)
        coef[q, :cq.size] = cq
        deriv = np.polynomial.polynomial.polyder(cq)
        dcoef[q, :deriv.size] = deriv
        unit[q], x_min[q], x_max[q] = c.position_unit, c.x_min, c.x_max
        grid[q] = np.linspace(c.x_min, c.x_max, grids)  # as PolynomialPositionSensor.position
        table[q] = c.voltage(grid[q])
    return SensorInputs(_own(out_idx, np.int64), stds, quant, low, high, codes, coef, dcoef,
                        unit, x_min, x_max, grid, table, int(loop.measurement_delay))


def loop_outputs(runs: int, steps: int, *, n: int, m: int, p: int, record_states: bool,
                 record_measurements: bool, has_estimator: bool, events: int,
                 record_positions: bool = True) -> LoopOutputs:
    """The output records of ``runs`` lanes of ``steps`` samples (``simulate_batch`` without
    traces allocates them per chunk: its memory is bounded by the chunk, not the batch);
    ``record_positions=False``: ``P`` has no samples (the single run's loop keeps the
    states, which hold them)."""
    rec_y = steps if record_measurements else 0
    return LoopOutputs(np.empty((runs, steps if record_positions else 0)),
                       np.empty((runs, steps, m)),
                       np.empty((runs, steps if record_states else 0, n)),
                       np.empty((runs, rec_y, p)),
                       np.empty((runs, rec_y if has_estimator else 0, n)),
                       # the kernels write the events they count (n_ev) and nothing else
                       np.empty((runs, events)), np.empty((runs, events), dtype=np.int64),
                       *(np.zeros(runs, dtype=np.int64) for _ in range(4)))


def kernel_inputs(plant, loop, ready, *, runs: int, refs, dv, du, Ts: float, substeps: int,
                  stop_on_loss: bool, loss_steps: int, x0, est_x0, u_init, theta, lo: float,
                  hi: float, record_states: bool, record_measurements: bool,
                  events: int, output_runs: int | None = None,
                  record_positions: bool = True, copy_signals: bool = True) -> KernelInputs:
    """The records of ``runs`` lanes of the loop ``loop`` around ``plant``.

    ``ready`` is :func:`maglab.sim.engine.compiled_ready`'s ``(out_idx, cform, eform, source,
    index)``; ``x0``, ``est_x0``, ``u_init`` ``(n,)``/``(m,)``, ``theta (q,)`` and ``lo``/``hi``
    (the travel) fill every lane (a batch then overwrites its runs' own), as do the bounds of
    the loop's actuator (or the plant's default). ``dv`` is ``(1 or runs, steps)``. The noise
    is left empty (``(runs, 0, p)``): the caller draws it and sets ``run.noise``. Outputs:
    positions and inputs always, the states with ``record_states``, measurements and estimates with
    ``record_measurements`` (the estimates only when there is an estimator); ``events`` slots
    per lane; ``output_runs`` lanes of outputs (default ``runs``; 0: the caller gives each chunk
    its own, :func:`loop_outputs`); ``record_positions=False`` leaves ``P`` without samples;
    ``copy_signals=False`` takes ``refs``, ``dv`` and ``du`` as they are (the caller's own
    C-contiguous float arrays, which the kernel only reads) instead of copies.
    """
    facts = plant_facts(plant)
    n, m, p = facts.n, facts.m, facts.p
    steps = int(refs.size)
    ip = int(plant.position_index)
    actuator = loop.actuator or default_actuator(plant)
    lanes_plant = PlantLanes(np.tile(_own(theta), (runs, 1)), np.tile(_own(x0), (runs, 1)),
                             np.full(runs, float(lo)), np.full(runs, float(hi)), ip, ip + 1)
    # the sensor, estimator and controller records depend on the plant and the design alone,
    # and the kernel only reads them: built once per (plant, plan, sensor model, delay), the
    # entry holding the plan and the sensor model so that their ids stay theirs
    key = (plant, id(ready), id(loop.sensors), int(loop.measurement_delay))
    sensors, est_forms, ctrl = memo(_CONSTANT, key, lambda: (
        *_constant_records(plant, loop, ready, n=n, m=m, p=p), ready, loop.sensors),
        same=(plant,))[:3]
    est = EstimatorInputs(ready[2] is not None, np.tile(_own(est_x0), (runs, 1)), *est_forms)
    act = ActuatorInputs(np.tile(_own(actuator.u_min), (runs, 1)),
                         np.tile(_own(actuator.u_max), (runs, 1)),
                         float(actuator.quantum or 0.0), int(loop.control_delay),
                         np.tile(_own(u_init), (runs, 1)))
    signals = (_own(refs), _own(dv), _own(du)) if copy_signals else (refs, dv, du)
    run = RunInputs(np.zeros((runs, 0, p)), *signals, float(Ts), int(substeps),
                    bool(stop_on_loss), int(loss_steps))
    out = loop_outputs(runs if output_runs is None else output_runs, steps, n=n, m=m, p=p,
                       record_states=record_states, record_measurements=record_measurements,
                       has_estimator=est.on, events=events, record_positions=record_positions)
    return KernelInputs(lanes_plant, sensors, est, ctrl, act, run, out)


_CONSTANT: dict = {}


def _constant_records(plant, loop, ready, *, n: int, m: int, p: int):
    """``(SensorInputs, (Ae, Be, Le, ce), ControllerInputs)`` of the plan ``ready``."""
    out_idx, cf, ef, source, index = ready
    est_forms = ((_own(ef.Ae), _own(ef.Be), _own(ef.Le), _own(ef.ce)) if ef is not None else
                 (np.zeros((n, n)), np.zeros((n, m)), np.zeros((n, p)), np.zeros(n)))
    ctrl = ControllerInputs(int(source), _own(index, np.int64), _own(cf.Ac), _own(cf.Bc),
                            _own(cf.Cc), _own(cf.Dc), _own(cf.w0), _own(cf.u0), _own(cf.xc0),
                            _own(cf.Bs), _own(cf.Fc), _own(cf.windup, np.bool_),
                            _own(cf.u_min), _own(cf.u_max))
    return _sensor_inputs(plant, loop, out_idx), est_forms, ctrl
