"""The real-time loop: read -> estimate/control -> write at absolute deadlines, supervised,
recorded, tunable online (ros2_control's read-update-write loop is the model).

Each sample ``k`` the loop sleeps to ``t0 + k Ts`` (:func:`maglab.rig.realtime.sleep_until`),
applies a pending change from the control endpoint, polls the rig, checks the measurement
(:class:`maglab.rig.safety.Supervisor`), computes the command with the run's
:class:`~maglab.rig.stepper.Stepper`, checks and sends it, and writes one row into the
recorder's ring buffer: host time, rig time, sequence number, the wake-up latency, the compute
time, the I/O round trip. Overrun policy: a sample that ends after the next deadline is a miss;
the deadlines already passed are skipped (the rig holds the last command) and counted as
misses; ``max_misses`` in a row trip the run. A sample without a measurement holds the last
command (re-sent, so the rig's watchdog stays fed) and counts towards the host watchdog.

On a trip the safe value is commanded at once; the run then ends like any other: the rig is
stopped, the files finalized. SIGINT/SIGTERM end it the same way (status ``interrupted``).
"""

from __future__ import annotations

import math
import signal
import threading
import time
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from maglab.errors import ParameterError
from maglab.rig.realtime import enter_realtime, leave_realtime, sleep_until
from maglab.rig.recorder import Recorder, SampleRing, columns_for, finalize
from maglab.rig.safety import Supervisor, limits_for

__all__ = ["RigRun", "LoopState", "run_loop", "STATUSES", "EXIT_CODES", "LIFTOFF_RAMP",
           "TRACE_POINTS"]

STATUSES = ("ok", "tripped", "interrupted", "rig-lost")
EXIT_CODES = {"ok": 0, "tripped": 1, "rig-lost": 1, "interrupted": 130}
#: ``run_loop(trace=)``: the instants of a sample it records (monotonic ns; perf_counter_ns
#: is the same clock on Linux): the deadline, the wake-up, the read's start and end, the
#: step's start and end, the end of the sample's I/O (the command written), the row committed.
TRACE_POINTS = ("deadline", "wake", "read", "read_end", "step", "step_end", "end", "recorded")
#: --liftoff: the reference ramps from the resting position to its start over this time [s].
LIFTOFF_RAMP = 0.5


@dataclass
class RigRun:
    """What a run gave (``as_dict()`` is the ``maglab rig run --json`` payload). ``trip`` is
    ``None`` unless a safety rule (or the operator's emergency stop) ended the run, else
    ``{"reason", "t", "k", "wall", "detail"}`` (``wall``: CLOCK_REALTIME [s] when the safe value
    was commanded; an emergency stop adds ``request_wall``, when the endpoint read it); an
    interrupted run says by what in ``stop`` (``{"reason": "SIGINT" | "SIGTERM" | "stop
    requested over the control endpoint", "t", "k"}``)."""

    status: str
    trip: dict | None
    timing: dict
    metrics: dict
    files: list[str]
    tuning: list[dict] = field(default_factory=list)
    stop: dict | None = None
    realtime: dict = field(default_factory=dict)
    rig: dict = field(default_factory=dict)
    counters: dict = field(default_factory=dict)
    directory: str | None = None
    #: the step engine that ran (``runtime`` or ``c``: :mod:`maglab.rig.stepper`)
    engine: str = "runtime"

    @property
    def exit_code(self) -> int:
        return EXIT_CODES[self.status]

    def as_dict(self) -> dict:
        return {"status": self.status, "trip": self.trip, "timing": self.timing,
                "metrics": self.metrics, "files": self.files, "tuning": self.tuning,
                "stop": self.stop, "realtime": self.realtime, "rig": self.rig,
                "counters": self.counters, "engine": self.engine}


def _stats(values_s: np.ndarray) -> dict:
    """p50/p99/p999/max in microseconds."""
    if values_s.size == 0:
        return {"p50": None, "p99": None, "p999": None, "max": None}
    us = values_s * 1e6
    p50, p99, p999 = np.percentile(us, [50, 99, 99.9])
    return {"p50": float(p50), "p99": float(p99), "p999": float(p999), "max": float(us.max())}


class LoopState:
    """What the control endpoint may see of a running loop (read from its own thread)."""

    def __init__(self, *, ring, columns, info, stepper, design: dict, build_controller,
                 period: float) -> None:
        self.ring = ring
        self.columns = columns
        self.col = {c: i for i, c in enumerate(columns)}
        self.info = info
        self.stepper = stepper
        self.design = design
        self.controller_name = design.get("controller", "")
        self.period = period
        self._build = build_controller
        self.mailbox: deque = deque()
        self.notify = _nothing  # the endpoint's wake-up: called after a change or a trip
        self.t0_ns: int | None = None  # the loop's first deadline [monotonic ns], its period
        self.period_ns = 0
        self.status = "running"
        self.finished = False
        self.trip = None
        self.misses = 0
        self.k = 0
        self.meas = [s.name for s in info.measurements]
        self.cmds = [s.name for s in info.commands]
        self.states = [s.name for s in stepper.plant.states]

    def tunable(self) -> tuple[str, ...]:
        from maglab.control.pid import PID

        ctrl = self.stepper.controller
        if type(ctrl) is PID:
            return ("kp", "ki", "kd")
        return ()

    #: samples of the run and the safety envelope of the position [m] (set by run_loop)
    steps: int = 0
    envelope: tuple[float, float] = (-math.inf, math.inf)

    def prepare(self, controller):
        """``controller`` made ready for :meth:`~maglab.rig.stepper.Stepper.swap` by the run's
        engine (called on a builder thread, never the loop's)."""
        return self.stepper.prepare(controller)

    def build_controller(self, *, path=None, name=None, overrides=None):
        if self._build is None:
            raise ParameterError("this run cannot load or redesign controllers")
        if overrides:
            return self._build(path=path, name=name, overrides=overrides)
        return self._build(path=path, name=name)

    def sampled_signal(self, name: str) -> np.ndarray:
        """The reference signal ``name`` sampled from its start, for the run's samples [m],
        refused when it leaves the safety envelope of the position."""
        from maglab.sim import reference_by_name

        r = _sampled_reference(reference_by_name(name), self.steps, self.period)
        lo, hi = self.envelope
        if r.min() < lo or r.max() > hi:
            raise ParameterError(f"set_reference: {name} spans {r.min() * 1e3:.4g}.."
                                 f"{r.max() * 1e3:.4g} mm, outside the safety envelope "
                                 f"{lo * 1e3:.4g}..{hi * 1e3:.4g} mm")
        return r

    def hello(self) -> dict:
        return {"rig": self.info.as_dict(), "signals": [s.as_dict() for s in self.info.signals],
                "period": self.period, "controller": self.controller_name,
                "estimator": self.design.get("estimator"), "engine": self.design.get("engine"),
                "tunable": list(self.tunable()),
                "columns": self.telemetry_columns()}

    def telemetry_columns(self) -> list[str]:
        return ["k", "t", "r", *(f"y.{n}" for n in self.meas), *(f"u.{n}" for n in self.cmds),
                *(f"x_hat.{n}" for n in self.states), "wake_us", "compute_us", "rtt_us"]

    def telemetry(self, row) -> dict:
        c = self.col
        p, m, n = len(self.meas), len(self.cmds), len(self.states)
        y0 = c[f"y_{self.meas[0]}"]
        u0 = c[f"u_{self.cmds[0]}"]
        x0 = c[f"xhat_{self.states[0]}"]
        return {"k": int(row[0]), "t": float(row[1]), "r": float(row[2]),
                "y": row[y0:y0 + p].tolist(), "u": row[u0:u0 + m].tolist(),
                "x_hat": row[x0:x0 + n].tolist(), "wake_us": float(row[c["wake_latency"]] * 1e6),
                "compute_us": float(row[c["compute"]] * 1e6),
                "rtt_us": float(row[c["rtt"]] * 1e6)}

    def status_dict(self) -> dict:
        head = self.ring.count
        last = self.telemetry(self.ring.data[(head - 1) % self.ring.capacity]) if head else None
        return {"status": self.status, "k": self.k, "samples": head, "misses": self.misses,
                "trip": self.trip, "last": last, "controller": self.controller_name}


def _nothing() -> None:
    pass


def _sampled_reference(reference, steps: int, Ts: float) -> np.ndarray:
    times = np.arange(steps) * Ts
    try:
        r = np.asarray(reference(times), dtype=float)
        if r.shape != times.shape:
            raise TypeError
    except (TypeError, ValueError):
        r = np.array([float(reference(float(t))) for t in times])
    if not np.all(np.isfinite(r)):
        raise ParameterError("rig run: the reference has non-finite values")
    return r


def run_loop(rig, plant, stepper, reference, *, duration: float, out_dir=None,
             control: str | None = None, liftoff: bool = False, design: dict | None = None,
             build_controller=None, limits=None, read_timeout: float = 0.6,
             realtime: bool = True, stem: str = "run", on_ready=None,
             console_line=None, safety: dict | None = None, trace=None) -> RigRun:
    """Run ``stepper`` on the opened ``rig`` for ``duration`` [s] following ``reference``.

    ``out_dir``: the run directory (recording); ``control``: ``HOST:PORT`` of the control
    endpoint; ``read_timeout``: the share of the period the loop waits for a measurement;
    ``limits``: :class:`~maglab.rig.safety.SafetyLimits` (default :func:`limits_for` with the
    ``safety`` overrides);
    ``on_ready(state)`` is called once the endpoint listens, before the first sample;
    ``console_line(state, row)`` every 0.2 s from a helper thread (live numbers);
    ``trace``: an int64 array ``(rows, len(TRACE_POINTS))`` the loop fills, one row per
    recorded sample, with the ``time.monotonic_ns()`` of each of :data:`TRACE_POINTS` (the
    benchmark's per-sample breakdown of the missed samples).
    """
    info = rig.info
    Ts = float(info.period)
    design = dict(design or {})
    design.setdefault("engine", getattr(stepper, "engine", "runtime"))
    ctrl_Ts = getattr(stepper.controller, "Ts", None)
    if ctrl_Ts is not None and abs(ctrl_Ts - Ts) > 1e-9:
        raise ParameterError(f"rig run: the controller runs at Ts = {ctrl_Ts * 1e3:g} ms, the "
                             f"rig at {Ts * 1e3:g} ms; design for the rig's period")
    meas_names = [s.name for s in info.measurements]
    plant_out = [s.name for s in plant.outputs]
    if meas_names != plant_out:
        raise ParameterError(f"rig run: the rig measures {', '.join(meas_names)}, the plant "
                             f"model has outputs {', '.join(plant_out)}")
    if len(info.commands) != len(plant.inputs):
        raise ParameterError(f"rig run: the rig takes {len(info.commands)} commands, the plant "
                             f"{len(plant.inputs)}")
    steps = int(round(duration / Ts))
    if steps < 2:
        raise ParameterError(f"rig run: duration {duration} s is shorter than two periods")
    lim = limits or limits_for(plant, info, **(safety or {}))
    sup = Supervisor(lim, info, Ts)
    ramp = int(round(LIFTOFF_RAMP / Ts)) if liftoff else 0
    refs = _sampled_reference(reference, steps, Ts)
    columns = columns_for(meas_names, [s.name for s in info.commands],
                          [s.name for s in plant.states])
    col = {c: i for i, c in enumerate(columns)}
    ring = SampleRing(min(steps + 64, 1_200_000), len(columns))  # whole run: exact timing stats
    state = LoopState(ring=ring, columns=columns, info=info, stepper=stepper, design=design,
                      build_controller=build_controller, period=Ts)
    state.steps, state.envelope = steps, (lim.z_min, lim.z_max)
    header = {"format": "maglab-rig-run/1", "stem": stem, "columns": columns, "period": Ts,
              "rig": info.as_dict(), "design": design, "duration": duration,
              "liftoff": liftoff, "safety": lim.as_dict(), "plant": plant.name,
              "started": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}
    recorder = Recorder(ring, out_dir, header) if out_dir is not None else None
    server = None
    if control is not None:
        from maglab.rig.control import ControlServer, parse_address

        host, port = parse_address(control)
        server = ControlServer(host, port, state)
    # threads first: they must not inherit the loop's real-time policy
    if recorder is not None:
        recorder.start()
    if server is not None:
        server.start()
    stop_flag = {"signal": None}

    def on_signal(signum, _frame):
        stop_flag["signal"] = signum

    old_handlers = {}
    if threading.current_thread() is threading.main_thread():
        for s in (signal.SIGINT, signal.SIGTERM):
            old_handlers[s] = signal.signal(s, on_signal)
    live = None
    if console_line is not None:
        live_stop = threading.Event()

        def live_loop():
            from maglab.rig.realtime import helper_thread_priority

            helper_thread_priority()
            while not live_stop.wait(0.2):
                head = ring.count
                if head:
                    console_line(state, ring.data[(head - 1) % ring.capacity])

        live = threading.Thread(target=live_loop, daemon=True)
        live.start()
    if on_ready is not None:
        on_ready(state, server)
    rt = enter_realtime() if realtime else None
    try:  # a fresh session right before the first sample (setup may outlast the rig's link timeout)
        again = rig.open(2.0)
    except BaseException:
        if rt is not None:
            leave_realtime(rt)
        raise
    if (again.signals, again.period) != (info.signals, info.period):
        raise ParameterError("rig run: the rig's signal table or period changed on re-opening")
    # a few polls before the run (no command: the actuator stays off) settle the link (a pty's
    # first round trips take milliseconds) and fill the caches of the hot path
    t_w = time.monotonic_ns()
    for i in range(20):
        sleep_until(t_w + i * int(Ts * 1e9))
        rig.read(0.8 * Ts)
    safe = info.safe_command
    u_hold = np.array(stepper.u, dtype=float)
    status, trip, stop_info = "ok", None, None
    tuning: list[dict] = []
    r_override = None
    misses = 0
    n_io_miss = 0
    reading = rig.reading
    m = len(info.commands)
    p = len(meas_names)
    yi = col[f"y_{meas_names[0]}"]
    ui = col[f"u_{info.commands[0].name}"]
    xi = col[f"xhat_{plant.states[0].name}"]
    nx = len(plant.states)
    ci = [col[c] for c in ("rig_time", "seq", "status", "wake_latency", "compute", "rtt",
                           "missed", "valid")]
    Ts_ns = int(round(Ts * 1e9))
    budget = read_timeout * Ts
    first_z = None
    try:
        t0 = time.monotonic_ns() + 2 * Ts_ns
        state.period_ns, state.t0_ns = Ts_ns, t0  # the endpoint works between the samples
        k = 0
        while k < steps:
            deadline = t0 + k * Ts_ns
            wake = sleep_until(deadline)
            state.k = k
            if stop_flag["signal"] is not None:
                status = "interrupted"
                stop_info = {"reason": signal.Signals(stop_flag["signal"]).name, "t": k * Ts,
                             "k": k}
                break
            if state.mailbox:
                change = state.mailbox.popleft()
                if change.kind == "stop":
                    change.result.update(k=k, t=k * Ts)
                    change.done.set()
                    state.notify()
                    status = "interrupted"
                    stop_info = {"reason": "stop requested over the control endpoint",
                                 "t": k * Ts, "k": k}
                    break
                if change.kind == "estop":  # the operator's emergency stop: a trip
                    rig.write(safe, enable=False)  # the safe value at once
                    wall = time.time()  # CLOCK_REALTIME: comparable with the requester's
                    u_hold[:] = safe
                    status = "tripped"
                    trip = {"reason": "operator", "t": k * Ts, "k": k, "wall": wall,
                            "request_wall": change.detail.get("request_wall"),
                            "detail": "emergency stop over the control endpoint"}
                    change.result.update(k=k, t=k * Ts, wall=wall,
                                         request_wall=trip["request_wall"])
                    change.done.set()
                    break
                u_before = float(stepper.u[0])
                if change.kind == "reference":
                    r_override = change.value
                elif change.kind == "reference-signal":  # a signal restarted at this sample
                    r_override = None
                    refs = np.concatenate([refs[:k], change.value[:steps - k]])
                else:
                    stepper.swap(change.value)
                    state.controller_name = change.detail.get("controller",
                                                              state.controller_name)
                ev = {"k": k, "t": k * Ts, "kind": change.kind, **change.detail,
                      "u_before": u_before}
                tuning.append(ev)
                change.result.update(k=k, t=k * Ts)
                change.done.set()
                if server is not None:
                    server.post_event({"op": "event", "kind": "tuning", "k": k, "t": k * Ts,
                                       "detail": change.detail})
                state.notify()
            r = refs[k] if r_override is None else r_override
            if trace is not None:
                tr = trace[ring.count]
                tr[0], tr[1], tr[2] = deadline, wake, time.monotonic_ns()
            ok = rig.read(max(deadline + int(budget * 1e9) - time.monotonic_ns(), 0) * 1e-9)
            row = ring.row()
            if trace is not None:
                tr[3] = time.monotonic_ns()
            c0 = c1 = time.perf_counter_ns()
            reason = None
            if ok:
                y = reading.y
                if liftoff and first_z is None:
                    first_z = float(y[lim.position_index])
                if ramp and k < ramp and first_z is not None:
                    r = first_z + (refs[0] - first_z) * (k / ramp)
                reason = sup.check_measurement(y, reading.status, reading.gap)
                if reason is None:
                    c0 = time.perf_counter_ns()
                    u = stepper.step(y, r)
                    c1 = time.perf_counter_ns()
                    reason = sup.check_command(u)
                    if reason is None:
                        rig.write(u)
                        u_hold[:] = u
                row[yi:yi + p] = y
            else:
                n_io_miss += 1
                reason = sup.check_no_measurement()
                rig.write(u_hold)  # hold the last command; keeps the rig's watchdog fed
                row[yi:yi + p] = math.nan
            end = time.monotonic_ns()
            if trace is not None:
                tr[4], tr[5], tr[6] = c0, c1, end
            missed = end > deadline + Ts_ns
            if reason is None:
                reason = sup.check_timing(missed)
            if reason is not None:
                rig.write(safe, enable=False)  # the safe value at once
                wall = time.time()
                u_hold[:] = safe
            row[0] = k
            row[1] = (wake - t0) * 1e-9
            row[2] = r
            row[ui:ui + m] = u_hold
            row[xi:xi + nx] = stepper.x_hat
            row[ci[0]] = reading.rig_time
            row[ci[1]] = reading.seq
            row[ci[2]] = reading.status
            row[ci[3]] = (wake - deadline) * 1e-9
            row[ci[4]] = (c1 - c0) * 1e-9
            row[ci[5]] = reading.rtt if ok else math.nan
            row[ci[6]] = 1.0 if missed else 0.0
            row[ci[7]] = 1.0 if ok else 0.0
            ring.commit()
            if trace is not None:
                tr[7] = time.monotonic_ns()
            if reason is not None:
                status = "rig-lost" if reason == "host-watchdog" else "tripped"
                trip = {"reason": reason, "t": k * Ts, "k": k, "wall": wall,
                        "detail": sup.detail}
                break
            if missed:  # skip the deadlines already passed: the rig holds the command
                nxt = (end - t0) // Ts_ns + 1
                misses += int(nxt - k - 1)
                k = int(nxt)
            else:
                k += 1
            state.misses = misses
    finally:
        if server is not None and trip is not None:  # told at once, before the rig's stop
            server.post_event({"op": "event", "kind": "trip", **trip}, wait=0.1)
        if rt is not None:
            leave_realtime(rt)
        try:
            rig.write(safe, enable=False)
            rig.safe_stop()
        except OSError:
            pass
        for s, h in old_handlers.items():
            signal.signal(s, h)
        if live is not None:
            live_stop.set()
        state.status = status
        state.trip = trip
        state.finished = True
        for change in list(state.mailbox):
            change.result["error"] = "the run has ended"
            change.done.set()
    rows_n = ring.count
    data = ring.copy_range(max(0, rows_n - ring.capacity), rows_n)
    timing = _timing(data, col, Ts, misses, rows_n, steps)
    metrics = _metrics(data, col, plant, info, meas_names)
    counters = {"timeouts": reading.timeouts, "stale": reading.stale, "bad_frames": reading.bad,
                "seq_gaps": reading.gaps, "samples_without_measurement": n_io_miss,
                "i2t_max": sup.heat_max}
    run = RigRun(status=status, trip=trip, timing=timing, metrics=metrics, files=[],
                 tuning=tuning, stop=stop_info, realtime=rt.as_dict() if rt else {},
                 rig=info.as_dict(),
                 counters=counters, directory=str(out_dir) if out_dir is not None else None,
                 engine=getattr(stepper, "engine", "runtime"))
    if rt is not None:
        run.realtime["line"] = rt.line()
    if recorder is not None:
        recorder.close()
        summary = {k2: v for k2, v in run.as_dict().items() if k2 not in ("files", "rig")}
        summary["recorder"] = {"max_flush_gap": recorder.max_gap, "overflow": recorder.overflow}
        run.files = finalize(out_dir, summary=summary, stem=stem)
    if server is not None:
        server.close()
    return run


def _timing(data, col, Ts, misses, rows_n, steps) -> dict:
    missed_rows = int(data[:, col["missed"]].sum()) if data.size else 0
    total_misses = misses + missed_rows
    return {"period": Ts, "samples": rows_n, "planned": steps, "misses": total_misses,
            "miss_fraction": total_misses / max(rows_n + misses, 1),
            "wake_latency_us": _stats(data[:, col["wake_latency"]]),
            "compute_us": _stats(data[data[:, col["valid"]] > 0, col["compute"]]),
            "rtt_us": _stats(data[np.isfinite(data[:, col["rtt"]]), col["rtt"]])}


def _metrics(data, col, plant, info, meas_names) -> dict:
    from maglab.sim.metrics import tracking_metrics

    pos = plant.states[plant.position_index].name
    valid = data[:, col["valid"]] > 0
    if valid.sum() < 2:
        return {}
    t = data[valid, col["k"]] * info.period
    z = data[valid, col[f"y_{pos}"]]
    r = data[valid, col["r"]]
    U = data[valid][:, [col[f"u_{s.name}"] for s in info.commands]]
    lo = np.array([s.low for s in info.commands])
    hi = np.array([s.high for s in info.commands])
    return tracking_metrics(t, z, r, U, u_min=lo, u_max=hi)
