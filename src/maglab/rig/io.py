"""``RigIO``: the one interface of the real-time loop to a rig, and its backends by URL.

* ``udp://HOST:PORT`` and ``serial:///dev/tty...?baud=N``: :class:`WireRig`, the wire protocol
  v1 (``docs/rig-protocol.md``) over :mod:`maglab.rig.transport`.
* ``virtual:PRESET``: :class:`InProcessRig`, the virtual rig's model called directly (no
  process, no protocol; for quick use and notebooks).

Contract: ``open(timeout) -> RigInfo`` (handshake: identity, signal table, period),
``read(timeout) -> bool`` (poll, then the measurement into ``reading``: values, sequence
number, rig time, status, round trip; ``False`` when none came in time), ``write(u)``
(``u`` (m,) in SI units), ``safe_stop()`` (safe values at once, end the session), ``close()``.
"""

from __future__ import annotations

import time
from abc import ABC, abstractmethod
from dataclasses import asdict, dataclass

import numpy as np

from maglab.errors import ParameterError, RigError
from maglab.rig import protocol as P

__all__ = ["SignalInfo", "RigInfo", "Reading", "RigIO", "WireRig", "InProcessRig", "open_rig",
           "RIG_SCHEMES"]

RIG_SCHEMES = ("udp://", "serial://", "virtual:")


@dataclass(frozen=True)
class SignalInfo:
    """One row of the rig's signal table (SI units)."""

    name: str
    unit: str
    direction: str  # "measurement" | "command"
    low: float
    high: float
    resolution: float
    safe: float

    def as_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class RigInfo:
    """What the handshake told: identity, period [s], watchdog [periods], signal table."""

    name: str
    serial: int
    period: float
    watchdog_periods: int
    signals: tuple[SignalInfo, ...]
    url: str = ""
    version: int = P.VERSION

    @property
    def measurements(self) -> tuple[SignalInfo, ...]:
        return tuple(s for s in self.signals if s.direction == "measurement")

    @property
    def commands(self) -> tuple[SignalInfo, ...]:
        return tuple(s for s in self.signals if s.direction == "command")

    @property
    def safe_command(self) -> np.ndarray:
        return np.array([s.safe for s in self.commands])

    def as_dict(self) -> dict:
        return {"name": self.name, "serial": self.serial, "period": self.period,
                "watchdog_periods": self.watchdog_periods, "url": self.url,
                "protocol_version": self.version,
                "signals": [s.as_dict() for s in self.signals]}


class Reading:
    """The last measurement, updated in place by ``RigIO.read`` (no allocation per sample).

    Attributes: ``y`` (p,) values [SI]; ``seq`` the rig's frame number; ``rig_time`` [s];
    ``status`` the rig's status bits; ``rtt`` poll-to-measurement [s]; ``gap`` rig frames lost
    before this one; counters ``stale``, ``bad``, ``timeouts``, ``gaps``.
    """

    __slots__ = ("y", "seq", "rig_time", "status", "rtt", "gap", "stale", "bad", "timeouts",
                 "gaps")

    def __init__(self, p: int) -> None:
        self.y = np.zeros(p)
        self.seq = -1
        self.rig_time = 0.0
        self.status = 0
        self.rtt = 0.0
        self.gap = 0
        self.stale = self.bad = self.timeouts = self.gaps = 0


class RigIO(ABC):
    """A rig as the loop sees it (see the module docstring)."""

    info: RigInfo
    reading: Reading

    @abstractmethod
    def open(self, timeout: float = 2.0) -> RigInfo: ...

    @abstractmethod
    def read(self, timeout: float) -> bool: ...

    @abstractmethod
    def write(self, u, *, enable: bool = True) -> None: ...

    @abstractmethod
    def safe_stop(self) -> None: ...

    @abstractmethod
    def close(self) -> None: ...

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


class WireRig(RigIO):
    """The wire protocol v1 over a transport (UDP or serial)."""

    def __init__(self, transport, *, url: str = "", watchdog_periods: int = 0) -> None:
        self.t = transport
        self.url = url
        self._req_watchdog = int(watchdog_periods)
        self._seq = 0
        self._poll = bytearray(P.FRAME_SIZE[P.POLL])
        self._cmd = bytearray(P.FRAME_SIZE[P.COMMAND])
        self.info = None
        self.reading = None

    def _next(self) -> int:
        s = self._seq
        self._seq = (s + 1) & 0xFFFFFFFF
        return s

    def open(self, timeout: float = 2.0) -> RigInfo:
        deadline = time.monotonic() + timeout
        self._seq = 0
        while time.monotonic() < deadline:
            hello = self._next()  # a new seq per attempt: late answers to old ones are ignored
            self.t.send(P.encode(P.HELLO, hello, max_version=P.VERSION,
                                 watchdog_periods=self._req_watchdog))
            ident, rows = None, {}
            until = min(deadline, time.monotonic() + 0.2)
            while time.monotonic() < until:
                raw = self.t.recv(max(until - time.monotonic(), 0.0))
                if raw is None:
                    break
                try:
                    f = P.decode(raw)
                except Exception:
                    continue
                if f.kind == P.ACK and f.ack == hello and f.code == P.ACK_BAD_VERSION:
                    raise RigError(f"{self.url}: the rig does not speak protocol version 1")
                if f.kind == P.IDENT and f.ack == hello:
                    ident, rows = f, {}
                elif f.kind == P.SIGNAL and ident is not None:
                    rows[f.index] = f
                if ident is not None and len(rows) == ident.n_meas + ident.n_cmd:
                    return self._opened(ident, rows)
        raise RigError(f"{self.url}: no answer to HELLO within {timeout:g} s (is the rig "
                       "running and listening there?)")

    def _opened(self, ident, rows) -> RigInfo:
        signals = tuple(
            SignalInfo(name=r.name, unit=r.unit,
                       direction="measurement" if r.direction == 0 else "command",
                       low=r.low, high=r.high, resolution=r.resolution, safe=r.safe)
            for _, r in sorted(rows.items()))
        if not (1 <= ident.n_meas <= P.MAX_MEAS and 1 <= ident.n_cmd <= P.MAX_CMD):
            raise RigError(f"{self.url}: the rig announces {ident.n_meas} measurements and "
                           f"{ident.n_cmd} commands; allowed 1..8 and 1..4")
        self.info = RigInfo(name=ident.name, serial=ident.serial, period=ident.period_ns * 1e-9,
                            watchdog_periods=ident.watchdog_periods, signals=signals,
                            url=self.url)
        self.reading = Reading(ident.n_meas)
        self._n = ident.n_meas
        self._last_rig_seq = None
        self._stale_since = 0
        return self.info

    def read(self, timeout: float) -> bool:
        seq = self._next()
        P.pack_poll_into(self._poll, seq)
        r = self.reading
        t0 = time.perf_counter()
        self.t.send(self._poll)
        deadline = t0 + timeout
        while True:
            raw = self.t.recv(max(deadline - time.perf_counter(), 0.0))
            if raw is None:
                r.timeouts += 1
                return False
            m = P.unpack_measurement(raw)
            if m is None:
                r.bad += 1
                continue
            if m[1] != seq:
                r.stale += 1
                self._stale_since += 1
                continue
            r.rtt = time.perf_counter() - t0
            last = self._last_rig_seq
            # rig frames neither received in order nor seen as stale answers: lost
            raw_gap = 0 if last is None else ((m[0] - last - 1) & 0xFFFFFFFF)
            r.gap = max(0, raw_gap - self._stale_since)
            self._stale_since = 0
            if r.gap:
                r.gaps += 1
            self._last_rig_seq = m[0]
            r.seq = m[0]
            r.rig_time = m[3] * 1e-9
            r.status = m[4]
            y = r.y
            for i in range(self._n):
                y[i] = m[6 + i]
            return True

    def write(self, u, *, enable: bool = True) -> None:
        m = len(u)
        ack = self.reading.seq & 0xFFFFFFFF
        flags = P.CMD_ENABLE if enable else 0
        if m == 1:
            P.pack_command_into(self._cmd, self._next(), ack, flags, u[0])
        else:
            P.pack_command_into(self._cmd, self._next(), ack, flags, *[float(v) for v in u])
        self.t.send(self._cmd)

    def safe_stop(self) -> None:
        if self.info is None:
            return
        self.write(self.info.safe_command, enable=False)
        deadline = time.monotonic() + 0.5
        while time.monotonic() < deadline:
            seq = self._next()
            self.t.send(P.encode(P.STOP, seq))
            until = time.monotonic() + 0.05
            while time.monotonic() < until:
                raw = self.t.recv(max(until - time.monotonic(), 0.0))
                if raw is None:
                    break
                try:
                    f = P.decode(raw)
                except Exception:
                    continue
                if f.kind == P.ACK and f.ack == seq:
                    return

    def heartbeat(self, timeout: float = 0.1) -> int | None:
        """One heartbeat round trip; the rig's status bits, or None without an answer."""
        seq = self._next()
        self.t.send(P.encode(P.HEARTBEAT, seq, time_ns=time.monotonic_ns()))
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            raw = self.t.recv(max(deadline - time.monotonic(), 0.0))
            if raw is None:
                return None
            try:
                f = P.decode(raw)
            except Exception:
                continue
            if f.kind == P.HEARTBEAT and f.ack == seq:
                return f.status
        return None

    def close(self) -> None:
        self.t.close()


class InProcessRig(RigIO):
    """The virtual rig's model (:class:`maglab.rig.virtual.VirtualRig`) called directly, in
    wall-clock time, without a process or the wire protocol (``virtual:PRESET``). The model
    runs inside the loop's process, so a stall of the process (more than 5 periods between
    calls) stalls the rig too: its clock skips it, as :func:`maglab.rig.virtual.serve` does."""

    def __init__(self, rig, *, url: str = "") -> None:
        self.rig = rig
        self.url = url
        self.info = None
        self.reading = None
        self._t0 = time.monotonic()
        self._last = None

    def _now(self) -> float:
        wall = time.monotonic()
        if self._last is not None and wall - self._last > 5 * self.rig.Ts:
            self._t0 += wall - self._last - self.rig.Ts
        self._last = wall
        return wall - self._t0

    def open(self, timeout: float = 2.0) -> RigInfo:
        self.rig.hello(self._now())
        self.info = RigInfo(name=self.rig.name, serial=0, period=self.rig.Ts,
                            watchdog_periods=self.rig.watchdog_periods,
                            signals=tuple(SignalInfo(**s) for s in self.rig.signal_table()),
                            url=self.url)
        self.reading = Reading(len(self.info.measurements))
        return self.info

    def read(self, timeout: float) -> bool:
        t0 = time.perf_counter()
        self.rig.check_watchdog(self._now())
        y, status, seq = self.rig.sample(self._now())
        r = self.reading
        r.y[:] = y
        r.status, r.seq, r.rig_time = status, seq, self._now()
        r.rtt, r.gap = time.perf_counter() - t0, 0
        return True

    def write(self, u, *, enable: bool = True) -> None:
        self.rig.command(self._now(), u, enable=enable)

    def safe_stop(self) -> None:
        self.rig.stop(self._now())

    def close(self) -> None:
        pass


def open_rig(url: str, *, watchdog_periods: int = 0, seed: int = 1,
             plant_options: dict | None = None) -> RigIO:
    """The backend of ``url`` (not yet opened): ``udp://HOST:PORT``,
    ``serial:///dev/ttyX?baud=N`` or ``virtual:PRESET`` (whose plant is the preset built with
    ``plant_options``, the Inteco ``model``/``coils``; ignored by the other backends)."""
    from maglab.rig import transport as T

    if url.startswith("udp://"):
        host, port = T.parse_udp(url, who="--rig")
        return WireRig(T.UdpClient(host, port), url=url, watchdog_periods=watchdog_periods)
    if url.startswith("serial://"):
        path, baud = T.parse_serial(url, who="--rig")
        return WireRig(T.SerialLine(path, baud), url=url, watchdog_periods=watchdog_periods)
    if url.startswith("virtual:"):
        from maglab.plants import get_plant
        from maglab.rig.virtual import VirtualRig

        preset = url[len("virtual:"):] or "inteco-rig"
        try:
            plant = get_plant(preset, **(plant_options or {}))
        except TypeError:
            raise ParameterError(f"preset {preset!r} takes no --model/--coils options (only "
                                 "the inteco presets do)") from None
        rig = VirtualRig(plant, seed=seed,
                         watchdog_periods=watchdog_periods or 20)
        return InProcessRig(rig, url=url)
    raise ParameterError(f"--rig: unknown rig URL {url!r}; allowed: udp://HOST:PORT, "
                         "serial:///dev/PATH?baud=N, virtual:PRESET")
