"""Benchmark: what the control endpoint's telemetry passes cost the loop's process (issue 17,
"the loop never waits for the page").

    PYTHONPATH=src .venv/bin/python benchmarks/bench_ui_gil.py [--duration 10] [--route block]

The LQI + KF run of ``benchmarks/bench_rig.py`` (the virtual ``inteco-rig`` process, 1 kHz,
recorded, control endpoint on) with one client process taking the page's stream: ``--route
block`` (``subscribe`` with ``format: block`` every 20 ms: the endpoint thread cuts the rows
from the ring with numpy, encodes and sends them, holding the interpreter meanwhile) or
``--route shared`` (``format: shared``: the client maps the ring and reads it itself; the
endpoint does nothing per pass). Each telemetry pass of the endpoint thread is timed
(``ControlServer._telemetry`` and the sends after it: wall clock and the thread's CPU time;
the thread holds the interpreter for all of its CPU time but the ``send`` system calls).
Printed: the passes that cut a block, their duration p50/p99/max, and the loop's wake-up
latency p50/p99/max of the samples whose deadline fell inside a pass (the loop wakes and
must wait for the interpreter), within one period after one, and the others.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bench_rig  # noqa: E402
from maglab.plants import get_plant  # noqa: E402
from maglab.rig.control import ControlServer  # noqa: E402

CLIENT = """
import json, socket, sys, time
sys.path.insert(0, sys.argv[3])
host, port = sys.argv[1].rsplit(":", 1)
f = socket.create_connection((host, int(port))).makefile("rwb")
route = sys.argv[2]
req = {"op": "subscribe", "id": 1, "decimation": 10, "format": route, "every": 0.02}
f.write((json.dumps(req) + "\\n").encode())
f.flush()
reply = json.loads(f.readline())
print("ready", flush=True)
if route == "shared":
    from maglab.rig.shared_ring import RingReader
    reader = RingReader.open(reply["ring"])
    n = 0
    while True:
        n += len(reader.poll())
        time.sleep(0.02)
while f.readline():
    pass
"""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--route", default="block", choices=("block", "shared", "none"))
    args = ap.parse_args()
    spans: list[tuple[int, int, int]] = []
    original = ControlServer._telemetry

    def timed(self, until):
        t, cpu0 = time.monotonic_ns(), time.thread_time_ns()
        sent = sum(len(cl.out) for cl in self.clients.values())
        original(self, until)
        if sum(len(cl.out) for cl in self.clients.values()) != sent:  # it cut a block
            self._write_all()
            spans.append((t, time.monotonic_ns(), time.thread_time_ns() - cpu0))

    ControlServer._telemetry = timed
    procs: list[subprocess.Popen] = []
    seen = {}

    def on_ready(state, server):
        seen["state"] = state
        if args.route == "none":
            return
        p = subprocess.Popen([sys.executable, "-c", CLIENT, server.address, args.route,
                              str(Path(__file__).resolve().parent.parent / "src")],
                             stdout=subprocess.PIPE, text=True)
        procs.append(p)
        p.stdout.readline()

    folder = tempfile.mkdtemp(prefix="bench-ui-gil-")
    print(f"load average {os.getloadavg()[0]:.2f}", flush=True)
    try:
        r = bench_rig.ours(get_plant("inteco-rig"), "lqi", args.duration, out=folder,
                           control="127.0.0.1:0", on_ready=on_ready)
    finally:
        for p in procs:
            p.terminate()
            p.wait(10)
    state = seen["state"]
    data = np.load(next(Path(folder).glob("*.npz")))
    k = data["k"].astype(np.int64)
    wake = data["wake_latency"] * 1e6
    deadline = state.t0_ns + k * state.period_ns
    s = np.array([a for a, _, _ in spans], dtype=np.int64)
    e = np.array([b for _, b, _ in spans], dtype=np.int64)
    cpu = np.array([c for _, _, c in spans]) * 1e-3
    print(f"route {args.route}: run {r['status']}, wake-up us p50/p99/max "
          f"{r['wake']['p50']:.1f}/{r['wake']['p99']:.1f}/{r['wake']['max']:.1f}, compute p99 "
          f"{r['compute']['p99']:.1f} us, misses {r['misses']}")
    if not len(s):
        print("no telemetry pass did work (the endpoint thread cut nothing)")
        return
    dur = (e - s) * 1e-3
    print(f"{len(s)} passes that cut a block ({len(s) / args.duration:.0f}/s): wall us "
          f"p50/p99/max {np.percentile(dur, 50):.1f}/{np.percentile(dur, 99):.1f}/"
          f"{dur.max():.1f} (the loop preempts it: its samples count in), the thread's CPU us "
          f"p50/p99/max {np.percentile(cpu, 50):.1f}/{np.percentile(cpu, 99):.1f}/"
          f"{cpu.max():.1f}; {cpu.sum() / args.duration / 1e4:.3f} % of a core")
    i = np.searchsorted(s, deadline, side="right") - 1  # the last pass begun before it
    ok = i >= 0
    inside = ok & (e[np.clip(i, 0, None)] > deadline - 60_000)  # the spin starts 60 us early
    after = ok & ~inside & (deadline - e[np.clip(i, 0, None)] < state.period_ns)
    rest = ~inside & ~after
    for name, m in (("inside a pass", inside), ("within 1 period after", after),
                    ("others", rest)):
        if m.sum():
            w = wake[m]
            print(f"  deadlines {name:22s}: {m.sum():6d} samples, wake-up us p50/p99/max "
                  f"{np.percentile(w, 50):6.1f}/{np.percentile(w, 99):6.1f}/{w.max():6.1f}")


if __name__ == "__main__":
    main()
