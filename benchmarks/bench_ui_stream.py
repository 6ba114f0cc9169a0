"""Benchmark: what the page's stream costs the loop's interpreter (issue 17, "the loop never
waits for the page").

    PYTHONPATH=src .venv/bin/python benchmarks/bench_ui_stream.py [--seconds 20]

The control endpoint's thread shares the loop's interpreter (and core): while it encodes
telemetry it holds the interpreter lock, and a loop waking then waits for it. Measured here
on the endpoint's own code (:meth:`maglab.rig.control.ControlServer._telemetry`, a real
:class:`~maglab.rig.loop.LoopState` over a ring of the rig's columns, 1 kHz, the page's
decimation 10): per second of stream, the interpreter time spent (from the passes' medians:
a loaded machine's stalls left out), and the median and p99 of
one pass that encodes (a pass every 5 ms, as the endpoint's thread runs; the block stream
encodes in every fourth), for

* ours: the block stream the page takes (``subscribe`` with ``format: block``, a line of
  base64 float64 rows every 20 ms, cut from the ring with numpy),
* the peer: the one-JSON-line-per-sample stream (``format: lines``; what the page took before),
* the limit: the ring's copy of the new rows alone (``SampleRing.copy_range``), no encoding.

Single-threaded timings (``time.perf_counter_ns``) on this machine; a loaded machine inflates
both alike, the ratio is the figure.
"""

from __future__ import annotations

import argparse
import socket
import time
from types import SimpleNamespace

import numpy as np

from maglab.rig.control import BLOCK_EVERY, TELEMETRY_EVERY_NS, ControlServer, _Client
from maglab.rig.loop import LoopState
from maglab.rig.recorder import SampleRing, columns_for

RATE = 1000  # samples/s (the rig's 1 kHz)
DECIMATION = 10


def loop_state(seconds: float) -> LoopState:
    """A LoopState of the Inteco rig's signals over a ring of ``seconds`` of samples."""
    meas, cmds, states = ["z", "I1"], ["U1"], ["z", "v", "I1"]
    info = SimpleNamespace(measurements=[SimpleNamespace(name=n) for n in meas],
                           commands=[SimpleNamespace(name=n) for n in cmds])
    stepper = SimpleNamespace(plant=SimpleNamespace(states=[SimpleNamespace(name=n)
                                                            for n in states]))
    columns = columns_for(meas, cmds, states)
    ring = SampleRing(int(seconds * RATE) + 64, len(columns))
    rng = np.random.default_rng(0)
    ring.data[:] = rng.standard_normal(ring.data.shape)
    ring.data[:, 0] = np.arange(ring.capacity)
    ring.data[:, 1] = ring.data[:, 0] / RATE
    return LoopState(ring=ring, columns=columns, info=info, stepper=stepper,
                     design={"controller": "lqi"}, build_controller=None, period=1.0 / RATE)


def stream(kind: str, seconds: float) -> tuple[float, float, float]:
    """(interpreter us per second of stream, median and p99 of the passes that encode [us])
    of ``kind``."""
    state = loop_state(seconds)
    server = ControlServer.__new__(ControlServer)  # only the encoding (no thread, no socket)
    server.state, server._block_pick = state, None
    a, b = socket.socketpair()
    c = _Client(a)
    c.decimation = DECIMATION
    c.block_every_ns = int(BLOCK_EVERY * 1e9) if kind == "block" else 0
    server.clients = {0: c}
    ring = state.ring
    per_pass = int(TELEMETRY_EVERY_NS * 1e-9 * RATE)  # rows the loop writes between passes
    passes_per_block = int(BLOCK_EVERY * 1e9) // TELEMETRY_EVERY_NS
    times = []
    ring.count = 0
    for i in range(int(seconds * RATE) // per_pass):
        ring.count += per_pass
        if kind == "block" and i % passes_per_block == passes_per_block - 1:
            c.next_block = 0  # this pass is the block's (every 20 ms)
        encodes = kind != "block" or c.next_block == 0
        t0 = time.perf_counter_ns()
        if kind == "limit":
            ring.copy_range(c.cursor, ring.count)
            c.cursor = ring.count
        else:
            server._telemetry(time.monotonic_ns() + 10**9)
        times.append((time.perf_counter_ns() - t0, encodes))
        c.out.clear()
    a.close()
    b.close()
    kept = times[len(times) // 10:]
    enc = np.array([x for x, e in kept if e]) * 1e-3
    idle = np.array([x for x, e in kept if not e] or [0]) * 1e-3
    span = seconds * 0.9
    # per second from the medians (a loaded machine's stalls left out of the sum)
    per_s = (np.median(enc) * enc.size + np.median(idle) * (len(kept) - enc.size)) / span
    return float(per_s), float(np.median(enc)), float(np.percentile(enc, 99))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=20.0)
    args = ap.parse_args()
    stream("block", 1.0)  # warm
    stream("lines", 1.0)
    res = {k: stream(k, args.seconds) for k in ("block", "lines", "limit")}
    for kind, label in (("block", "ours: block stream (the page's)"),
                        ("lines", "peer: one JSON line per sample"),
                        ("limit", "limit: the ring's copy alone")):
        per_s, p50, p99 = res[kind]
        print(f"{label:34s} {per_s:8.0f} us of interpreter per second of stream "
              f"({per_s / 1e4:.3f} %), a pass that encodes p50/p99 {p50:6.1f}/{p99:6.1f} us")
    print(f"interpreter per second: lines/block {res['lines'][0] / res['block'][0]:.1f}; "
          f"block/limit {res['block'][0] / res['limit'][0]:.1f}; encoding pass p99 "
          f"lines/block {res['lines'][2] / res['block'][2]:.1f}")


if __name__ == "__main__":
    main()
