"""Benchmark: which part of the live page moves the loop's deadline figures (issue 17, "the
loop never waits for the page").

    PYTHONPATH=src .venv/bin/python benchmarks/bench_ui_loop.py [--duration 10] [--rounds 3]

The same LQI + KF run of ``benchmarks/bench_rig.py`` (the virtual ``inteco-rig`` process, 1
kHz, recorded) under four conditions, in rounds (each round runs all four back to back, so a
change in the machine's load hits every condition alike):

* ``closed``: no control endpoint (``bench_rig.py``'s page-closed run),
* ``endpoint``: the control endpoint listening, no client,
* ``subscriber``: a bare client process reading the page's block stream (``subscribe`` with
  ``format: block``, every 20 ms): what the stream costs the loop's process,
* ``page``: the page's server (``python -m maglab.ui --attach``) and a headless Chromium
  showing the page (``bench_rig.py``'s page-open run).

Printed per run: the wake-up p99 over the run and the median of its one-second p99s (a
burst of another process's load moves the first, rarely the second), the compute p99 and
the misses; then per condition the median over the rounds and its ratio to ``closed``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bench_rig  # noqa: E402  (the run, the browser script)
from maglab.plants import get_plant  # noqa: E402

TESTS = str(Path(__file__).resolve().parent.parent / "tests")
CONDITIONS = ("closed", "endpoint", "subscriber", "page")

SUBSCRIBER = """
import json, socket, sys
host, port = sys.argv[1].rsplit(":", 1)
f = socket.create_connection((host, int(port))).makefile("rwb")
f.write(b'{"op": "subscribe", "id": 1, "decimation": 10, "format": "block", "every": 0.02}\\n')
f.flush()
print("ready", flush=True)
while f.readline():
    pass
"""


def one_run(plant, condition: str, duration: float) -> dict:
    procs: list[subprocess.Popen] = []
    folder = tempfile.mkdtemp(prefix="bench-ui-loop-")

    def on_ready(state, server):
        if condition == "subscriber":
            p = subprocess.Popen([sys.executable, "-c", SUBSCRIBER, server.address],
                                 stdout=subprocess.PIPE, text=True)
            procs.append(p)
            p.stdout.readline()
        elif condition == "page":
            ui = subprocess.Popen([sys.executable, "-m", "maglab.ui", "--attach",
                                   server.address, "--folder", folder],
                                  stdout=subprocess.PIPE, text=True)
            procs.append(ui)
            url = ui.stdout.readline().strip()
            browser = subprocess.Popen([sys.executable, "-c", bench_rig.BROWSE, url,
                                        str(duration + 120), TESTS],
                                       stdout=subprocess.PIPE, text=True)
            procs.append(browser)
            if browser.stdout.readline().strip() != "ready":
                raise RuntimeError("the page did not load")

    options = {} if condition == "closed" else {"control": "127.0.0.1:0"}
    if condition in ("subscriber", "page"):
        options["on_ready"] = on_ready
    try:
        r = bench_rig.ours(plant, "lqi", duration, out=folder, **options)
    finally:
        for proc in reversed(procs):
            proc.terminate()
            proc.wait(20)
    data = np.load(next(Path(folder).glob("*.npz")))
    t, wake = data["t"], data["wake_latency"] * 1e6
    per_second = [np.percentile(wake[m], 99) for a in range(1, int(t.max()))
                  if (m := (t >= a) & (t < a + 1) & np.isfinite(wake)).sum() > 500]
    return {"status": r["status"], "wake_p99": r["wake"]["p99"],
            "wake_p99_1s": float(np.median(per_second)) if per_second else float("nan"),
            "compute_p99": r["compute"]["p99"], "miss_pct": r["miss_pct"]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args()
    plant = get_plant("inteco-rig")
    print(f"load average {os.getloadavg()[0]:.1f}; stall probe {bench_rig.stall_probe()}",
          flush=True)
    results: dict[str, list[dict]] = {c: [] for c in CONDITIONS}
    for i in range(args.rounds):
        for condition in CONDITIONS:
            r = one_run(plant, condition, args.duration)
            results[condition].append(r)
            print(f"round {i + 1} {condition:10s} status {r['status']:8s} wake-up p99 "
                  f"{r['wake_p99']:6.1f} us (median of 1-s p99s {r['wake_p99_1s']:6.1f}), "
                  f"compute p99 {r['compute_p99']:5.1f} us, misses {r['miss_pct']:.1f} % "
                  f"(load {os.getloadavg()[0]:.1f})", flush=True)
    base = {k: float(np.median([r[k] for r in results["closed"]]))
            for k in ("wake_p99", "wake_p99_1s", "compute_p99")}
    for condition in CONDITIONS:
        med = {k: float(np.median([r[k] for r in results[condition]])) for k in base}
        print(f"{condition:10s} median over {args.rounds} rounds: wake-up p99 "
              f"{med['wake_p99']:6.1f} us (/closed {med['wake_p99'] / base['wake_p99']:.2f}), "
              f"1-s p99s {med['wake_p99_1s']:6.1f} us (/closed "
              f"{med['wake_p99_1s'] / base['wake_p99_1s']:.2f}), compute p99 "
              f"{med['compute_p99']:5.1f} us (/closed "
              f"{med['compute_p99'] / base['compute_p99']:.2f})", flush=True)
    print(json.dumps({c: results[c] for c in CONDITIONS}))


if __name__ == "__main__":
    main()
