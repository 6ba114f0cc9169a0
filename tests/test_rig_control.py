"""The control endpoint's writer: replies and events overtake queued telemetry, never inside
a line, over a real socket pair whose small buffer takes lines in pieces."""

import json
import socket

from maglab.rig.control import ControlServer, _Client


def test_events_overtake_telemetry_without_splitting_a_line():
    a, b = socket.socketpair()
    a.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 4096)
    a.setblocking(False)
    b.setblocking(False)
    c = _Client(a)
    telemetry = [{"op": "telemetry", "k": k, "pad": "x" * 90} for k in range(400)]
    for line in telemetry:
        c.out.extend((json.dumps(line) + "\n").encode())
    received = bytearray()
    event_sent = False
    while c.out or c.urgent:
        try:
            ControlServer._write(c)
        except BlockingIOError:
            pass
        if not event_sent and len(received) > 2000:  # mid-stream, likely mid-line
            c.urgent.extend(b'{"op": "event", "kind": "trip"}\n')
            event_sent = True
        try:
            received.extend(b.recv(1500))  # the reader takes less than a line at times
        except BlockingIOError:
            pass
    while True:
        try:
            chunk = b.recv(65536)
        except BlockingIOError:
            break
        received.extend(chunk)
    a.close()
    b.close()
    lines = [json.loads(x) for x in received.decode().splitlines()]  # every line whole
    ks = [m["k"] for m in lines if m["op"] == "telemetry"]
    assert ks == list(range(400))  # all telemetry, in order
    trip = next(i for i, m in enumerate(lines) if m["op"] == "event")
    assert trip < 390  # the event did not wait for the queued telemetry


def test_telemetry_is_encoded_only_while_the_loop_sleeps():
    """The window after each deadline (TELEMETRY_WINDOW of the period) at or after any time;
    any time before the loop has started."""
    from types import SimpleNamespace

    from maglab.rig.control import TELEMETRY_WINDOW

    server = ControlServer.__new__(ControlServer)  # only the window's arithmetic
    Ts, t0 = 1_000_000, 123_456_789
    server.state = SimpleNamespace(t0_ns=None, period_ns=Ts, finished=False)
    assert server._window(5)[0] == 5
    server.state.t0_ns = t0
    lo, hi = (int(f * Ts) for f in TELEMETRY_WINDOW)
    for t in range(t0 - 3 * Ts, t0 + 5 * Ts, 37_111):
        start, end = server._window(t)
        assert t <= start < end and start - t < Ts
        assert lo <= (start - t0) % Ts < hi and (end - t0) % Ts == hi
        assert (end - start) <= hi - lo
