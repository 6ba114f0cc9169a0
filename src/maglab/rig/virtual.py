"""The virtual rig: a plant integrated in wall-clock time behind the wire protocol.

:class:`VirtualRig` is the model: the plant's compiled RK4 (``maglab.sim.integrate``) over the
wall-clock time between events, with the input held, the contact with the coil face and the
platform (or floor), maglab's sensor chain (noise, saturation, quantization;
``maglab.sim.default_sensors``), the PWM's duty-cycle quantization (``maglab.sim.Actuator``),
a hand holding the ball at ``x0`` until the regulator is on and the coil carries it (seed 000
section 2.3: the ball is placed at the equilibrium before the regulator is switched on), the
rig's own watchdog and injected faults (:mod:`maglab.rig.faults`).

:func:`serve` answers the protocol on a transport (UDP or a pty): ``maglab rig virtual`` runs
it as a separate process. Fault times count from the first enabled command.
"""

from __future__ import annotations

import math
import random
import time

import numpy as np

from maglab.errors import ParameterError
from maglab.linear import equilibrium
from maglab.rig import protocol as P
from maglab.rig.faults import Faults
from maglab.sim import default_sensors
from maglab.sim.actuators import Actuator, default_actuator
from maglab.sim.integrate import auto_substeps, rk4_inplace
from maglab.sim.kernels import mechanics, plant_kind, plant_theta

__all__ = ["VirtualRig", "serve", "PWM_RESOLUTION", "KICK_DURATION"]

#: Duty-cycle step of the virtual rig's PWM (a 12-bit timer), for the Inteco presets.
PWM_RESOLUTION = 1.0 / 4096
#: The hand holding the ball lets go at the latest this long after the first command [s].
HAND_RELEASE = 0.3
#: How long a ``force-kick`` pushes [s].
KICK_DURATION = 0.010


class _FastSensors:
    """The sensor chain of :class:`maglab.sim.sensors.SensorModel` for outputs that are state
    entries and sensors without a characteristic (noise, quantization, saturation), with the
    same draws in the same order (``tests/test_rig_virtual.py`` checks equality)."""

    def __init__(self, idx, sensors) -> None:
        self.idx = [int(i) for i in idx]
        self.std = [s.noise_std for s in sensors.outputs]
        self.q = [s.quantum for s in sensors.outputs]
        self.lo = [s.low for s in sensors.outputs]
        self.hi = [s.high for s in sensors.outputs]
        self.noisy = any(v > 0 for v in self.std)
        self.y = np.zeros(len(self.idx))

    @classmethod
    def of(cls, plant, sensors):
        from maglab.sim.compiled_loop import output_selection

        idx = output_selection(plant)
        if idx is None or any(s.characteristic is not None for s in sensors.outputs):
            return None
        return cls(idx, sensors)

    def measure(self, x, rng) -> np.ndarray:
        draws = rng.standard_normal(len(self.idx)) if self.noisy else None
        y = np.empty(len(self.idx))
        for i, j in enumerate(self.idx):
            v = x[j] + (self.std[i] * draws[i] if draws is not None else 0.0)
            q = self.q[i]
            if q is not None:
                v = round(v / q) * q
            if self.lo[i] is not None:
                v = max(v, self.lo[i])
            if self.hi[i] is not None:
                v = min(v, self.hi[i])
            y[i] = v
        return y


class VirtualRig:
    """A plant as a rig (see the module docstring).

    Parameters
    ----------
    plant : a built-in plant (compiled kernel required)
    Ts : float, optional
        The rig's period [s]; default the plant family's standard one.
    seed : int
        Sensor noise and fault randomness.
    x0 : float | str | None
        Where the hand holds the ball until the first enabled command [m]; ``"platform"``
        leaves it on the platform; default the family's operating position.
    platform : float, optional
        The support the ball rests on when it drops [m]; default the plant's floor.
    watchdog_periods : int
        No command for this many periods -> actuator off (latched).
    faults : Faults
    noise : bool
    """

    def __init__(self, plant, *, Ts: float | None = None, seed: int = 1, x0=None,
                 platform: float | None = None, watchdog_periods: int = 20,
                 faults: Faults | None = None, noise: bool = True) -> None:
        from maglab.experiments.designs import recipe_for

        kind = plant_kind(plant)
        if kind is None:
            raise ParameterError(f"virtual rig: {plant.name} has no compiled kernel; use a "
                                 "built-in preset")
        self.plant = plant
        self.name = f"virtual:{plant.name}"[:24]
        rec = recipe_for(plant)
        self.Ts = float(rec.Ts if Ts is None else Ts)
        self.kind, self.theta = kind, plant_theta(plant)
        self.ip, self.iv, self.mass = mechanics(plant)
        lo, hi = plant.position_bounds
        if platform is not None and not (lo < platform <= hi):
            raise ParameterError(f"virtual rig: platform = {platform} m must lie in ({lo}, {hi}]")
        self.lo, self.hi = float(lo), float(hi if platform is None else platform)
        op = equilibrium(plant, position=rec.position)
        self.h_max = self.Ts / auto_substeps(plant, op, self.Ts)
        self.sensors = default_sensors(plant, noise=noise)
        self._fast_sensors = _FastSensors.of(plant, self.sensors)
        u_lo, u_hi = plant.input_bounds
        # the Inteco PWM's resolution, else the family's D/A converter (its ActuatorSpec)
        quantum = (PWM_RESOLUTION if type(plant).__name__ == "IntecoPlant"
                   else default_actuator(plant).quantum)
        self.actuator = Actuator(u_lo, u_hi, quantum=quantum)
        self.safe = np.clip(np.zeros(len(plant.inputs)), self.actuator.u_min,
                            self.actuator.u_max)
        self.rng = np.random.default_rng(seed)
        self.frng = random.Random(seed + 1)
        self.faults = faults or Faults()
        self.watchdog_periods = int(watchdog_periods)
        if self.watchdog_periods < 1:
            raise ParameterError("virtual rig: watchdog_periods must be >= 1")
        x = np.zeros(len(plant.states))
        if isinstance(x0, str):
            if x0 != "platform":
                raise ParameterError(f"virtual rig: x0 must be a position or 'platform', "
                                     f"got {x0!r}")
            x[self.ip] = self.hi
            self.hold = None
        else:
            hold = rec.position if x0 is None else float(x0)
            if not (self.lo <= hold <= self.hi):
                raise ParameterError(f"virtual rig: x0 = {hold} m outside ({self.lo}, {self.hi})")
            x[self.ip] = hold
            self.hold = hold
            # the hand lets go once the coil carries the ball (its holding current there),
            # or HAND_RELEASE after the regulator came on
            self.release_current = float(equilibrium(plant, position=hold).x[plant.current_index]
                                         ) if hasattr(plant, "current_index") else 0.0
        self.x0 = x.copy()
        self.work = np.empty((5, x.size))
        # the integrator compiled (or loaded from numba's cache) now, before any run: compiled
        # at the first sample it stalled the rig, and the in-process rig's loop, for a second
        rk4_inplace(self.kind, self.theta, x.copy(), self.safe.copy(), 0.0, self.h_max, 1,
                    self.ip, self.iv, self.lo, self.hi, self.work)
        self._reset_state()

    # ------------------------------------------------------------------ state
    def _reset_state(self) -> None:
        self.x = self.x0.copy()
        self.held = self.hold is not None
        self.u = self.safe.copy()
        self.t = 0.0
        self.enabled = False
        self.watchdog = False
        self.stopped = False
        self.t_cmd = None
        self.t_run = None  # first enabled command: fault times count from here
        self.seq = 0
        self.cmd_ack = 0
        self.stuck_value = None
        self.contact = 0

    def signal_table(self) -> list[dict]:
        """Rows of the signal table (``SignalInfo`` fields)."""
        rows = []
        for s, sensor in zip(self.plant.outputs, self.sensors.outputs, strict=True):
            low = sensor.low if sensor.low is not None else -math.inf
            high = sensor.high if sensor.high is not None else math.inf
            if s.name.startswith("I") and hasattr(self.plant, "current_limits"):
                low, high = -0.1, 1.2 * float(self.plant.current_limits[1])
            rows.append({"name": s.name, "unit": s.unit, "direction": "measurement",
                         "low": float(low), "high": float(high),
                         "resolution": float(sensor.quantum or 0.0), "safe": 0.0})
        for j, s in enumerate(self.plant.inputs):
            rows.append({"name": s.name, "unit": s.unit, "direction": "command",
                         "low": float(self.actuator.u_min[j]),
                         "high": float(self.actuator.u_max[j]),
                         "resolution": float(self.actuator.quantum or 0.0),
                         "safe": float(self.safe[j])})
        return rows

    @property
    def status(self) -> int:
        s = P.ST_ACTUATOR_ON if (self.enabled and not self.watchdog and not self.stopped) else 0
        if self.watchdog:
            s |= P.ST_WATCHDOG
        if self.stopped:
            s |= P.ST_STOPPED
        return s

    def run_time(self, now: float) -> float | None:
        return None if self.t_run is None else now - self.t_run

    # ---------------------------------------------------------------- physics
    def advance(self, now: float) -> None:
        """Integrate the plant from the last event to ``now`` [s] with the input held."""
        dt = now - self.t
        if dt <= 0:
            return
        rt = self.run_time(now)
        dv = 0.0
        kick = self.faults.force_kick
        if kick is not None and rt is not None and kick[1] <= rt < kick[1] + KICK_DURATION:
            dv = kick[0] / self.mass
        u = self.u if (self.enabled and not self.watchdog and not self.stopped) else self.safe
        tc = self.t
        while dt > 0:
            chunk = min(dt, 0.01 if self.held else 0.05)
            n = max(1, math.ceil(chunk / self.h_max - 1e-9))
            self.contact = rk4_inplace(self.kind, self.theta, self.x, u, dv, chunk, n, self.ip,
                                       self.iv, self.lo, self.hi, self.work)
            if self.held:  # the hand: position held, velocity zero
                self.x[self.ip], self.x[self.iv] = self.hold, 0.0
                if self.t_run is not None and (
                        self.x[self.plant.current_index] >= self.release_current
                        or tc + chunk - self.t_run >= HAND_RELEASE):
                    self.held = False
            dt -= chunk
            tc += chunk
        self.t = now

    def check_watchdog(self, now: float) -> None:
        if (self.enabled and not self.watchdog and self.t_cmd is not None
                and now - self.t_cmd > self.watchdog_periods * self.Ts):
            self.advance(self.t_cmd + self.watchdog_periods * self.Ts)
            self.watchdog = True  # actuator off from here: the ball drops

    def warm_up(self) -> None:
        """Compile (or load) the integrator now, not at the first HELLO; state unchanged."""
        x, t = self.x.copy(), self.t
        self.advance(t + self.Ts)
        self.sensors.measure(self.plant.h(self.x, self.u), np.random.default_rng(0))
        self.x, self.t = x, t

    # ------------------------------------------------------------ rig actions
    def hello(self, now: float, watchdog_periods: int = 0) -> None:
        """A new session: the user puts the ball back (held at ``x0``, or on the platform),
        the actuator is safe, the watchdog re-armed."""
        self._reset_state()
        self.t = now
        if watchdog_periods:
            self.watchdog_periods = int(watchdog_periods)

    def sample(self, now: float) -> tuple[np.ndarray, int, int]:
        """``(y, status, seq)``: the sensors now (faults applied)."""
        self.advance(now)
        if self._fast_sensors is not None:
            y = self._fast_sensors.measure(self.x, self.rng)
        else:
            y = self.sensors.measure(self.plant.h(self.x, self.u), self.rng)
        rt = self.run_time(now)
        f = self.faults
        if rt is not None:
            if f.sensor_stuck is not None and rt >= f.sensor_stuck:
                if self.stuck_value is None:
                    self.stuck_value = float(y[0])
                y[0] = self.stuck_value
            if f.sensor_nan is not None and rt >= f.sensor_nan:
                y[0] = math.nan
        seq = self.seq
        self.seq += 1
        return y, self.status, seq

    def command(self, now: float, u, *, enable: bool, clear_watchdog: bool = False,
                seq: int = 0) -> None:
        self.check_watchdog(now)  # a late command finds the watchdog already fired
        self.advance(now)
        self._apply(now, u, enable, clear_watchdog, seq)

    def _apply(self, now, u, enable, clear_watchdog, seq) -> None:
        if clear_watchdog:
            self.watchdog = False
        self.t_cmd = now
        self.cmd_ack = seq
        self.stopped = False if enable else self.stopped
        self.enabled = bool(enable)
        if enable:
            if self.t_run is None:
                self.t_run = now
            q = self.actuator.quantum
            for j in range(self.u.size):  # the actuator's quantization and saturation
                v = float(u[j])
                if q is not None:
                    v = round(v / q) * q
                self.u[j] = min(max(v, self.actuator.u_min[j]), self.actuator.u_max[j])
        else:
            self.u[:] = self.safe

    def stop(self, now: float) -> None:
        self.advance(now)
        self.enabled = False
        self.stopped = True
        self.u = self.safe.copy()


def serve(rig: VirtualRig, transport, *, duration: float | None = None,
          should_stop=lambda: False, link_timeout: float = 1.0,
          stall_periods: int = 5) -> dict:
    """Answer the wire protocol on ``transport`` until ``duration`` [s] of rig time or
    ``should_stop()``. Returns counters. A stall of the serving process itself longer than
    ``stall_periods`` is skipped by the rig's clock (counted in ``stalls``/``stalled_s``); the
    rig's watchdog is checked only when no frame is waiting (``no command arrived``)."""
    clock = {"t0": time.monotonic(), "paused": 0.0}
    faults = rig.faults
    pending: list[tuple[float, bytes]] = []  # (due time, frame) for delay=
    held: list[bytes] = []  # for reorder=
    stats = {"frames_in": 0, "frames_out": 0, "dropped": 0, "bad": 0, "sessions": 0,
             "max_gap_ms": 0.0, "stalls": 0, "stalled_s": 0.0, "measurements": 0}
    stall_limit = stall_periods * rig.Ts
    t_prev = None
    last_rx = None
    session = False
    mbuf = bytearray(P.FRAME_SIZE[P.MEASUREMENT])

    def now() -> float:
        return time.monotonic() - clock["t0"] - clock["paused"]

    def out(frame: bytes, t: float, *, data: bool) -> None:
        rt = rig.run_time(t)
        if data and rt is not None:
            if faults.drop and rig.frng.random() < faults.drop:
                stats["dropped"] += 1
                return
            if faults.reorder and not held and rig.frng.random() < faults.reorder:
                held.append(frame)
                return
        frames = [frame] + held
        held.clear()
        for fr in frames:
            if faults.delay and data and rt is not None:
                pending.append((t + faults.delay, fr))
            else:
                transport.send(fr)
                stats["frames_out"] += 1

    while not should_stop():
        t = now()
        if duration is not None and t >= duration:
            break
        # while the actuator is on, wake every half period (the watchdog, and the stall
        # detection below, need it); an idle rig every 50 ms (several rigs on a core stay cheap)
        timeout = 0.5 * rig.Ts if (session and rig.enabled) else 0.05
        if pending:
            timeout = max(0.0, min(timeout, pending[0][0] - t))
        raw = transport.recv(timeout)
        t = now()
        if t_prev is not None:
            gap = t - t_prev - timeout
            stats["max_gap_ms"] = max(stats["max_gap_ms"], gap * 1e3)
            if gap > stall_limit:
                # The rig process itself was not running (the OS or the hypervisor
                # descheduled it): a hardware rig never stalls, so its clock, physics and
                # watchdog skip the stall instead of blaming the host for it.
                clock["paused"] += gap
                stats["stalls"] += 1
                stats["stalled_s"] += gap
                t = now()
        t_prev = t
        while pending and pending[0][0] <= t:
            transport.send(pending.pop(0)[1])
            stats["frames_out"] += 1
        rt = rig.run_time(t)
        disconnected = faults.disconnect is not None and rt is not None and rt >= faults.disconnect
        if raw is None:
            rig.check_watchdog(t)
            if session and last_rx is not None and t - last_rx > link_timeout:
                rig.stop(t)  # the host went away: actuator safe, wait for a new HELLO
                session = False
            continue
        if disconnected:
            continue
        kind = raw[3] if len(raw) > 3 else 0
        if session and kind == P.POLL:  # hot path: POLL -> MEASUREMENT
            ack = P.decode_poll(raw)
            if ack is not None:
                stats["frames_in"] += 1
                rig.check_watchdog(t)
                y, status, seq = rig.sample(t)
                P.pack_measurement_into(mbuf, seq, ack, rig.cmd_ack, int(t * 1e9), status, y)
                stats["measurements"] += 1
                out(bytes(mbuf), t, data=True)
                last_rx = t
                continue
        if session and kind == P.COMMAND:  # hot path: COMMAND
            c = P.unpack_command(raw)
            if c is not None:
                stats["frames_in"] += 1
                rig.command(t, c[3:], enable=bool(c[2] & P.CMD_ENABLE),
                            clear_watchdog=bool(c[2] & P.CMD_CLEAR_WATCHDOG), seq=c[0])
                last_rx = t
                continue
        try:
            f = P.decode(raw)
        except Exception:
            stats["bad"] += 1
            continue
        stats["frames_in"] += 1
        if f.kind == P.HELLO:
            if f.max_version < 1:
                transport.send(P.encode(P.ACK, 0, ack=f.seq, acked_kind=P.HELLO,
                                        code=P.ACK_BAD_VERSION))
                continue
            rig.hello(t, f.watchdog_periods)
            session = True
            stats["sessions"] += 1
            pending.clear()
            held.clear()
            out(P.encode(P.IDENT, rig.seq, ack=f.seq, period_ns=round(rig.Ts * 1e9),
                         watchdog_periods=rig.watchdog_periods,
                         n_meas=len(rig.plant.outputs), n_cmd=len(rig.plant.inputs), serial=0,
                         name=rig.name[:24]), t, data=False)
            rig.seq += 1
            for i, row in enumerate(rig.signal_table()):
                out(P.encode(P.SIGNAL, rig.seq, index=i,
                             direction=0 if row["direction"] == "measurement" else 1,
                             name=row["name"][:12], unit=row["unit"][:8], low=row["low"],
                             high=row["high"], resolution=row["resolution"], safe=row["safe"]),
                    t, data=False)
                rig.seq += 1
        elif not session:
            transport.send(P.encode(P.ACK, 0, ack=f.seq, acked_kind=f.kind,
                                    code=P.ACK_NO_SESSION))
        elif f.kind == P.POLL:
            y, status, seq = rig.sample(t)
            out(P.encode(P.MEASUREMENT, seq, ack=f.seq, cmd_ack=rig.cmd_ack,
                         time_ns=int(t * 1e9), status=status, n=len(y), y=y), t, data=True)
        elif f.kind == P.COMMAND:
            rig.command(t, f.u, enable=bool(f.flags & P.CMD_ENABLE),
                        clear_watchdog=bool(f.flags & P.CMD_CLEAR_WATCHDOG), seq=f.seq)
        elif f.kind == P.HEARTBEAT:
            if f.ack == 0:
                transport.send(P.encode(P.HEARTBEAT, rig.seq, ack=f.seq, status=rig.status,
                                        time_ns=int(t * 1e9)))
                rig.seq += 1
        elif f.kind == P.STOP:
            rig.stop(t)
            transport.send(P.encode(P.ACK, rig.seq, ack=f.seq, acked_kind=P.STOP, code=P.ACK_OK))
            rig.seq += 1
            session = False
        last_rx = now()
    rig.stop(now())
    return stats
