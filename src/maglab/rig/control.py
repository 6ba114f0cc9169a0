"""The control endpoint of a running loop: JSON lines over TCP on loopback
(``docs/rig-protocol.md`` section 2), for online tuning and a live telemetry stream.

The server is one thread with non-blocking sockets (:mod:`selectors`). It never blocks the
loop: changes go to the loop through a mailbox (a ``deque``, appended here, popped by the
loop between samples) and come back acknowledged; a new controller (gains, a design, a
redesign) is built and prepared by the run's engine (the C engine compiles it: seconds for an
MPC) on a builder thread of its own, so that the server keeps answering (a ``stop`` or
``estop`` meanwhile is not delayed) and the loop only swaps the ready step in; telemetry is
read from the recorder's ring buffer at the server's pace, decimated per subscriber; a
subscriber that reads too slowly skips ahead (``dropped``) and its backlog is capped. A
subscriber may take the stream as blocks (``"format": "block"``: every ``every`` seconds one
line with the new rows as base64 float64, cut from the ring with numpy) instead of one JSON
line per sample. Both are work in the loop's process, holding the interpreter (measured with
``benchmarks/bench_ui_gil.py``: a deadline that falls in a block's pass wakes the loop some
7 us late at the median, 130 us at p99). A client on the same machine takes the stream
with none of that (``"format": "shared"``, the live page's route): the ring's rows are in
shared memory from the start (:mod:`maglab.rig.shared_ring`), the reply says where, and the
client reads them in its own process at its own pace; this thread does nothing for it.

The emergency stop has the shortest path: it is put at the head of the mailbox as soon as
its line is read (ahead of any change waiting there), the loop commands the safe value at its
next sample and wakes this thread (a socket pair in the selector, no polling interval) to
send the reply and the trip event at once; replies and events are queued ahead of telemetry,
and the sockets have ``TCP_NODELAY``. A named reference signal is sampled on a builder thread
too, so the selector always reads the next request (an emergency stop behind a redesign is
not kept waiting).
"""

from __future__ import annotations

import base64
import copy
import json
import math
import queue
import selectors
import socket
import threading
import time
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from maglab.errors import MaglabError, ParameterError
from maglab.rig.recorder import json_clean
from maglab.rig.shared_ring import telemetry_rows
from maglab.rig.transport import LOOPBACK

__all__ = ["Change", "ControlServer", "parse_address", "PROTOCOL"]

PROTOCOL = "maglab-control/1"
_MAX_BACKLOG = 1 << 20  # bytes queued to one client before its telemetry is dropped
#: The share of the loop's period, after each deadline, in which the server encodes telemetry
#: (the loop has done its sample and sleeps): the server's Python never holds the interpreter
#: when the loop wakes (its wake-up would wait for the interpreter's switch interval).
TELEMETRY_WINDOW = (0.55, 0.9)
TELEMETRY_EVERY_NS = 5_000_000  # one telemetry pass per 5 ms
#: Block stream (``subscribe`` with ``"format": "block"``): the default and allowed seconds
#: between two blocks.
BLOCK_EVERY = 0.02
BLOCK_EVERY_RANGE = (0.005, 1.0)


def parse_address(text: str, *, who: str = "--control") -> tuple[str, int]:
    """``HOST:PORT`` (loopback only) -> ``(host, port)``."""
    host, sep, port = text.rpartition(":")
    host = host.strip("[]") or "127.0.0.1"
    if not sep or not port.isdigit():
        raise ParameterError(f"{who}: expected HOST:PORT like 127.0.0.1:7700, got {text!r}")
    if host not in LOOPBACK:
        raise ParameterError(f"{who}: the control endpoint binds to loopback only "
                             f"(127.0.0.1 or ::1), got {host!r}")
    return host, int(port)


@dataclass
class Change:
    """A change for the loop: ``kind`` in ``reference``, ``controller``, ``stop``."""

    kind: str
    value: object = None
    detail: dict = field(default_factory=dict)
    done: threading.Event = field(default_factory=threading.Event)
    result: dict = field(default_factory=dict)


class _Client:
    def __init__(self, sock) -> None:
        self.sock = sock
        self.inbuf = b""
        self.out = bytearray()  # telemetry lines
        self.urgent = bytearray()  # replies and events: sent ahead of the telemetry
        self.cut = 0  # bytes left of a telemetry line the socket took only part of
        self.decimation = 0
        self.cursor = 0
        self.dropped = 0
        self.block_every_ns = 0  # > 0: the block format, one line per this many ns
        self.next_block = 0


class ControlServer(threading.Thread):
    """Serve ``host:port`` for the loop ``run`` (a :class:`maglab.rig.loop.LoopState`)."""

    def __init__(self, host: str, port: int, state) -> None:
        super().__init__(name="maglab-rig-control", daemon=True)
        self.state = state
        family = socket.AF_INET6 if ":" in host else socket.AF_INET
        self.lsock = socket.socket(family, socket.SOCK_STREAM)
        self.lsock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            self.lsock.bind((host, port))
        except OSError as exc:
            raise ParameterError(f"--control {host}:{port}: cannot listen ({exc.strerror})")\
                from None
        self.lsock.listen(8)
        self.lsock.setblocking(False)
        host_, port_ = self.lsock.getsockname()[:2]
        self.address = f"{host_}:{port_}"
        # the ring's rows in shared memory before the loop's first row (subscribe "shared")
        self.shared: dict | None = None
        self.shared_error = ""
        try:
            self.shared = state.ring.share()
        except (OSError, RuntimeError, AttributeError) as exc:
            self.shared_error = " ".join(str(exc).split()) or type(exc).__name__
        self.sel = selectors.DefaultSelector()
        self.sel.register(self.lsock, selectors.EVENT_READ)
        # the loop (and the builder) wake the selector through this pair: no polling delay
        self._wake_r, self._wake_w = socket.socketpair()
        self._wake_r.setblocking(False)
        self._wake_w.setblocking(False)
        self.sel.register(self._wake_r, selectors.EVENT_READ)
        self.clients: dict[int, _Client] = {}
        self._halt = threading.Event()
        self.events: deque = deque()  # appended by the loop: broadcast to every client
        self._posted = 0  # events the loop posted / the server has written (post_event)
        self._written = 0
        self._written_cv = threading.Condition()
        self.pending: list = []  # (client, request, Change) waiting for the loop
        self.built: deque = deque()  # (client, request, Change | None, error) from builders
        self._block_pick: tuple | None = None  # the block stream's columns (_block_columns)
        self._jobs: queue.SimpleQueue = queue.SimpleQueue()  # (client, base, op, request)
        self._builder = threading.Thread(target=self._builder_loop, daemon=True,
                                         name="maglab-rig-build")
        state.notify = self.wake

    def start(self) -> None:
        """Start the server and its builder thread (before the loop locks its memory: a
        thread started later would have its whole stack faulted in and locked by the kernel
        on the loop's core, ~10 ms measured with ``benchmarks/bench_rig.py --rebuilds``)."""
        self._builder.start()
        super().start()

    def post_event(self, event: dict, *, wait: float = 0.0) -> None:
        """Broadcast ``event`` (called by the loop) and wake the server; with ``wait`` [s],
        block until the server has handed it to the sockets (the trip, at the loop's end: a
        loop thread that goes on holding the interpreter would otherwise delay it)."""
        with self._written_cv:
            self._posted += 1
            n = self._posted
        self.events.append(event)
        self.wake()
        if wait > 0:
            with self._written_cv:
                self._written_cv.wait_for(lambda: self._written >= n, timeout=wait)

    def wake(self) -> None:
        """Wake the server thread now (called by the loop after a change or a trip)."""
        try:
            self._wake_w.send(b"\0")
        except (BlockingIOError, OSError):
            pass  # already awake (the pair is full) or closing

    # ------------------------------------------------------------------ loop
    def run(self) -> None:
        from maglab.rig.realtime import helper_thread_priority, join_the_loops_cpu

        helper_thread_priority()
        join_the_loops_cpu()
        pass_at = 0
        while not self._halt.is_set():
            now = time.monotonic_ns()
            start, _ = self._window(max(now, pass_at))
            for key, _ in self.sel.select(timeout=min(max(start - now, 0), 5_000_000) * 1e-9):
                if key.fileobj is self.lsock:
                    self._accept()
                elif key.fileobj is self._wake_r:
                    self._drain_wake()
                else:
                    self._read(key.fileobj)
            self._take_built()  # requests, replies and events at once, whatever the phase
            self._answer_pending()
            self._broadcast_events()
            now = time.monotonic_ns()
            start, end = self._window(max(now, pass_at))
            if start <= now:
                self._telemetry(end)
                pass_at = now + TELEMETRY_EVERY_NS
            self._write_all()
        self._broadcast_events()
        for c in self.clients.values():  # the block stream's last rows, before the end
            c.next_block = 0
        self._telemetry(time.monotonic_ns() + TELEMETRY_EVERY_NS)
        end = {"op": "end", "status": self.state.status, "trip": self.state.trip}
        for c in list(self.clients.values()):
            self._send(c, end, urgent=False)  # the last line, after the telemetry
        self._write_all()
        for c in list(self.clients.values()):
            self._drop(c)
        self.lsock.close()
        self._wake_r.close()
        shared = getattr(self.state.ring, "shared", None)
        if shared is not None:  # a reader that has it keeps it; the rows stay for the run
            shared.close()

    def close(self) -> None:
        self._halt.set()
        self._jobs.put(None)
        self.wake()
        self.join(timeout=2.0)
        self._wake_w.close()

    def _drain_wake(self) -> None:
        try:
            while self._wake_r.recv(4096):
                pass
        except (BlockingIOError, InterruptedError, OSError):
            pass

    # --------------------------------------------------------------- sockets
    def _accept(self) -> None:
        try:
            sock, _ = self.lsock.accept()
        except BlockingIOError:
            return
        sock.setblocking(False)
        if sock.family in (socket.AF_INET, socket.AF_INET6):  # small lines go out at once
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self.clients[sock.fileno()] = _Client(sock)
        self.sel.register(sock, selectors.EVENT_READ)

    def _drop(self, c: _Client) -> None:
        try:
            self.sel.unregister(c.sock)
        except (KeyError, ValueError):
            pass
        self.clients.pop(c.sock.fileno(), None)
        c.sock.close()

    def _read(self, sock) -> None:
        c = self.clients.get(sock.fileno())
        if c is None:
            return
        try:
            data = sock.recv(65536)
        except (BlockingIOError, InterruptedError):
            return
        except OSError:
            data = b""
        if not data:
            self._drop(c)
            return
        c.inbuf += data
        while b"\n" in c.inbuf:
            line, c.inbuf = c.inbuf.split(b"\n", 1)
            if line.strip():
                self._request(c, line)

    def _send(self, c: _Client, obj, *, urgent: bool = True) -> None:
        line = (json.dumps(_finite(obj), allow_nan=False) + "\n").encode()
        (c.urgent if urgent else c.out).extend(line)

    def _write_all(self) -> None:
        for c in list(self.clients.values()):
            try:
                self._write(c)
            except (BlockingIOError, InterruptedError):
                pass
            except OSError:
                self._drop(c)

    @staticmethod
    def _write(c: _Client) -> None:
        """Replies and events first, then telemetry; never two lines interleaved (a line the
        socket took only part of is finished before anything else)."""
        if c.cut:  # the rest of a telemetry line the last send cut
            n = c.sock.send(c.out[:c.cut])
            del c.out[:n]
            c.cut -= n
            if c.cut:
                return
        while c.urgent:
            n = c.sock.send(c.urgent)
            del c.urgent[:n]
            if c.urgent:
                return  # continued first next time
        if c.out:
            n = c.sock.send(c.out)
            ends_line = n > 0 and c.out[n - 1] == 10
            del c.out[:n]
            if c.out and not ends_line:
                c.cut = c.out.find(b"\n") + 1

    # -------------------------------------------------------------- requests
    def _request(self, c: _Client, line: bytes) -> None:
        try:
            req = json.loads(line)
            if not isinstance(req, dict):
                raise ValueError("a request is a JSON object")
        except ValueError as exc:
            self._send(c, {"ok": False, "error": f"not a JSON object line: {exc}"})
            return
        op = req.get("op")
        base = {"id": req.get("id"), "op": op}
        try:
            if op == "hello":
                self._send(c, {**base, "ok": True, "protocol": PROTOCOL, **self.state.hello()})
            elif op == "status":
                self._send(c, {**base, "ok": True, **self.state.status_dict()})
            elif op == "subscribe":
                dec = int(req.get("decimation", 10))
                if dec < 1:
                    raise ParameterError("subscribe: decimation must be >= 1")
                fmt = req.get("format", "lines")
                if fmt not in ("lines", "block", "shared"):
                    raise ParameterError(f"subscribe: format {fmt!r}; allowed: lines, block, "
                                         "shared")
                if fmt == "shared":  # the client reads the ring itself: nothing to do here
                    reply = self._shared_reply(dec)
                    c.decimation, c.block_every_ns = 0, 0  # it replaces a stream it had
                    self._send(c, {**base, **reply})
                    return
                every = req.get("every", BLOCK_EVERY)
                lo, hi = BLOCK_EVERY_RANGE
                if (isinstance(every, bool) or not isinstance(every, int | float)
                        or not lo <= every <= hi):
                    raise ParameterError(f"subscribe: every must be {lo:g}..{hi:g} s, got "
                                         f"{every!r}")
                c.decimation, c.cursor, c.dropped = dec, self.state.ring.count, 0
                c.block_every_ns = int(every * 1e9) if fmt == "block" else 0
                c.next_block = 0
                self._send(c, {**base, "ok": True, "decimation": dec, "format": fmt,
                               **({"every": every} if fmt == "block" else {}),
                               "columns": self.state.telemetry_columns()})
            elif op == "unsubscribe":
                c.decimation = 0
                self._send(c, {**base, "ok": True})
            elif op in ("set_gains", "load_controller", "redesign") or (
                    op == "set_reference" and req.get("name") is not None):
                # built (and prepared) on a builder thread; this thread goes on reading (an
                # emergency stop is never queued behind a redesign or a compile)
                self._jobs.put((c, base, op, req))
            elif op in ("set_reference", "stop", "estop"):
                change = self._change(op, req)
                if op == "estop":  # ahead of every change waiting in the mailbox
                    self.state.mailbox.appendleft(change)
                else:
                    self.state.mailbox.append(change)
                self.pending.append((c, base, change))
            else:
                raise ParameterError(f"unknown op {op!r}; allowed: hello, status, "
                                     "set_reference, set_gains, load_controller, redesign, "
                                     "subscribe, unsubscribe, stop, estop")
        except (MaglabError, ValueError, TypeError, KeyError, OSError) as exc:
            self._send(c, {**base, "ok": False, "error": " ".join(str(exc).split())})

    def _builder_loop(self) -> None:
        """The builder thread: the changes that take work, one at a time (:meth:`_build`),
        until :meth:`close`."""
        from maglab.rig.realtime import join_the_loops_cpu

        join_the_loops_cpu()
        while True:
            job = self._jobs.get()
            if job is None:
                return
            self._build(*job)

    def _build(self, c: _Client, base: dict, op: str, req: dict) -> None:
        """One change on the builder thread, which runs on the loop's core
        (:func:`maglab.rig.realtime.join_the_loops_cpu`: a stall of another core cannot stop
        the loop on the interpreter lock). A gain change (a copy of the controller with new
        gains: milliseconds) runs at :func:`~maglab.rig.realtime.loading_priority`, so that no
        ordinary process preempts it while it holds the lock (the loop would wait: priority
        inversion); a design (``load_controller``, ``redesign``: up to seconds of work) is
        computed in the run's design worker (:class:`maglab.rig.designer.DesignWorker`, a
        process of its own: this thread pickles the request and unpickles the controller at
        ``loading_priority``), the rest at the ordinary policy
        (:func:`~maglab.rig.realtime.ordinary_priority`; a long real-time job would spend the
        core's real-time budget). The engine's ``prepare`` then does the slow
        part out of this process (the C engine in its build worker, :mod:`maglab.rig.worker`)
        at ``loading_priority`` too: the thread sleeps on the worker's pipe, and what it does
        in the interpreter (pickling the job, unpickling and loading the library) is short;
        at the ordinary policy, two busy processes on the loop's core preempted it while it
        held the lock and the loop woke 10-15 ms late (``benchmarks/bench_rig.py --rebuilds
        6 --hogs 2``: the ball lost at the second or third change)."""
        from maglab.rig.realtime import loading_priority, ordinary_priority

        short = op in ("set_gains", "set_reference")
        try:
            with loading_priority() if short else ordinary_priority():
                change = self._change(op, req)
            if change.kind == "controller":  # the engine's slow part runs out of process
                with loading_priority():
                    change.value = self.state.prepare(change.value)
            self.built.append((c, base, change, None))
        except (MaglabError, ValueError, TypeError, KeyError, OSError) as exc:
            self.built.append((c, base, None, " ".join(str(exc).split())))
        except Exception as exc:  # noqa: BLE001 - a builder's bug is the request's error
            self.built.append((c, base, None, f"{type(exc).__name__}: {exc}"))
        self.wake()

    def _take_built(self) -> None:
        while self.built:
            c, base, change, error = self.built.popleft()
            if error is not None:
                self._send(c, {**base, "ok": False, "error": error})
            elif self.state.finished:
                self._send(c, {**base, "ok": False, "error": "the run has ended"})
            else:
                self.state.mailbox.append(change)
                self.pending.append((c, base, change))

    def _change(self, op: str, req: dict) -> Change:
        st = self.state
        if op == "stop":
            return Change("stop", detail={"by": "control endpoint"})
        if op == "estop":  # request_wall: CLOCK_REALTIME [s] when its line was read
            return Change("estop", detail={"by": "operator", "request_wall": time.time()})
        if op == "set_reference" and req.get("name") is not None:
            name = req.get("name")
            if not isinstance(name, str):
                raise ParameterError("set_reference: name must be a reference signal's name")
            return Change("reference-signal", st.sampled_signal(name),
                          detail={"reference": name})
        if op == "redesign":
            overrides = req.get("overrides")
            if not isinstance(overrides, dict) or not overrides:
                raise ParameterError("redesign: overrides must be an object of design options "
                                     "like {\"R\": 0.5}")
            for key, value in overrides.items():
                _check_finite(value, f"redesign: {key}")
            # the running design (a load_controller may have replaced the run's first)
            ctrl, name = st.build_controller(name=st.controller_name, overrides=overrides)
            return Change("controller", ctrl, detail={"controller": name,
                                                      "overrides": overrides})
        if op == "set_reference":
            value = req.get("value")
            if isinstance(value, str):
                from maglab.units import parse_quantity

                value = parse_quantity(value, "length", name="set_reference")
            if not isinstance(value, int | float) or not math.isfinite(value):
                raise ParameterError("set_reference: value must be a position in m or a string "
                                     "like '12mm'")
            lo, hi = st.envelope
            if not lo <= float(value) <= hi:
                raise ParameterError(f"set_reference: {float(value) * 1e3:.4g} mm is outside "
                                     f"the safety envelope {lo * 1e3:.4g}..{hi * 1e3:.4g} mm")
            return Change("reference", float(value), detail={"reference": float(value)})
        if op == "set_gains":
            gains = req.get("gains")
            if not isinstance(gains, dict) or not gains:
                raise ParameterError("set_gains: gains must be an object like {\"kp\": -160}")
            ctrl = copy.deepcopy(st.stepper.controller)
            allowed = st.tunable()
            bad = sorted(set(gains) - set(allowed))
            if bad:
                raise ParameterError(f"set_gains: {st.controller_name} has no tunable "
                                     f"{bad[0]!r}; allowed: {', '.join(allowed) or 'none'}")
            values = {k: float(getattr(ctrl, k)) for k in allowed}
            values.update({k: float(v) for k, v in gains.items()})
            ctrl.set_gains(values["kp"], values["ki"], values["kd"])
            return Change("controller", ctrl, detail={"gains": values})
        # load_controller: built here, on the worker; the loop only swaps it in
        ctrl, name = st.build_controller(path=req.get("path"), name=req.get("name"))
        return Change("controller", ctrl, detail={"controller": name})

    def _answer_pending(self) -> None:
        keep = []
        for c, base, change in self.pending:
            if change.done.is_set():
                res = change.result
                if res.get("error"):
                    self._send(c, {**base, "ok": False, "error": res["error"]})
                else:
                    self._send(c, {**base, "ok": True, **res})
            elif self.state.finished:
                self._send(c, {**base, "ok": False, "error": "the run has ended"})
            else:
                keep.append((c, base, change))
        self.pending = keep

    def _broadcast_events(self) -> None:
        n = 0
        while self.events:
            ev = self.events.popleft()
            n += 1
            for c in list(self.clients.values()):
                self._send(c, ev)
        if n:
            self._write_all()
            with self._written_cv:
                self._written += n
                self._written_cv.notify_all()

    def _window(self, t: int) -> tuple[int, int]:
        """The telemetry window at or after ``t`` [monotonic ns]: ``(start, end)``; any time
        before the loop has started (``state.t0_ns``) or once it has finished."""
        t0, Ts = getattr(self.state, "t0_ns", None), getattr(self.state, "period_ns", 0)
        if t0 is None or not Ts or self.state.finished:
            return t, t + TELEMETRY_EVERY_NS
        lo, hi = int(TELEMETRY_WINDOW[0] * Ts), int(TELEMETRY_WINDOW[1] * Ts)
        base = t - (t - t0) % Ts
        if (t - t0) % Ts >= hi:
            base += Ts
        return max(t, base + lo), base + hi

    def _telemetry(self, until: int) -> None:
        """Encode the subscribers' new samples, stopping at ``until`` [monotonic ns] (the rest
        waits for the next window)."""
        ring = self.state.ring
        head = ring.count
        for c in list(self.clients.values()):
            if not c.decimation:
                continue
            if head - c.cursor > ring.capacity // 2 or len(c.out) > _MAX_BACKLOG:
                c.dropped += head - c.cursor
                c.cursor = head
                continue
            if head <= c.cursor:
                continue
            if c.block_every_ns:
                now = time.monotonic_ns()
                if now >= c.next_block:  # on a fixed beat (the passes come every 5 ms)
                    c.next_block = max(c.next_block + c.block_every_ns, now)
                    self._send_block(c, ring.copy_range(c.cursor, head))
                    c.cursor = head
                continue
            rows = ring.copy_range(c.cursor, head)
            for i, row in enumerate(rows):
                if int(row[0]) % c.decimation == 0:
                    self._send(c, {"op": "telemetry", **self.state.telemetry(row),
                                   "dropped": c.dropped}, urgent=False)
                    if time.monotonic_ns() >= until:
                        c.cursor += i + 1
                        return
            c.cursor = head

    def _send_block(self, c: _Client, rows: np.ndarray) -> None:
        """One ``telemetry-block`` line: the decimated ``rows`` (ring rows) as the telemetry
        columns (``hello``'s ``columns``), float64 little-endian, row-major, base64."""
        if self._block_pick is None:
            self._block_pick = _block_columns(self.state)
        pick, scale = self._block_pick
        data = telemetry_rows(rows, pick, scale, c.decimation)
        if not len(data):
            return
        c.out.extend(b'{"op": "telemetry-block", "n": %d, "width": %d, "dropped": %d, '
                     b'"f64": "%s"}\n' % (len(data), len(pick), c.dropped,
                                          base64.b64encode(data.tobytes())))


    def _shared_reply(self, decimation: int) -> dict:
        """``subscribe`` with ``"format": "shared"``: where the ring's rows are and how the
        telemetry columns are cut from them (``pick``, ``scale``: ``row[pick] * scale``)."""
        if self.shared is None:
            raise ParameterError(f"subscribe: format shared is not available here "
                                 f"({self.shared_error}); use block or lines")
        if self._block_pick is None:
            self._block_pick = _block_columns(self.state)
        pick, scale = self._block_pick
        return {"ok": True, "format": "shared", "decimation": decimation,
                "columns": self.state.telemetry_columns(),
                "ring": {**self.shared, "count": self.state.ring.count,
                         "pick": pick.tolist(), "scale": scale.tolist()}}

def _block_columns(state) -> tuple[np.ndarray, np.ndarray]:
    """Ring columns and scales of the telemetry columns (``state.telemetry_columns()``):
    names ``y.z`` <- ``y_z`` and so on, the timing in microseconds."""
    ring = {"wake_us": ("wake_latency", 1e6), "compute_us": ("compute", 1e6),
            "rtt_us": ("rtt", 1e6)}
    pick, scale = [], []
    for name in state.telemetry_columns():
        source, factor = ring.get(name, (name.replace("x_hat.", "xhat_").replace(".", "_"), 1.0))
        pick.append(state.col[source])
        scale.append(factor)
    return np.array(pick), np.array(scale)


def _finite(obj):
    return json_clean(obj)


def _check_finite(value, where: str) -> None:
    """Refuse non-numbers (booleans included) and non-finite numbers, nested lists too."""
    if isinstance(value, list):
        for i, v in enumerate(value):
            _check_finite(v, f"{where}[{i}]")
        return
    if isinstance(value, str):
        return
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ParameterError(f"{where}: expected a finite number, got {value!r}")
