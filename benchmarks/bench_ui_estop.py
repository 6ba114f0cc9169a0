"""Benchmark: the live page's emergency stop, hop by hop (issue 17: "the emergency-stop
button stops the run within 50 ms").

    PYTHONPATH=src .venv/bin/python benchmarks/bench_ui_estop.py [--runs 5]

``maglab ui`` (its own process) and a real headless Chromium (Debian's, Playwright); each
rep starts a PID + KF run on the in-process virtual ``inteco-rig`` from the page (``maglab
rig run``, another process), lets the page stream for a while, presses the emergency stop
with the mouse (at a time unrelated to the page's frames) and reads the page's
``window.maglab.estopHops()``: each hop on the wall clock (CLOCK_REALTIME: ``Date.now()`` in
the page, ``time.time()`` in the servers and the loop). The figure the issue asks is
``click -> safe value`` (the press to the loop commanding the safe value, the ``wall`` of the
recording's trip); ``click -> shown`` is until the page has painted the trip.

The limit, same session: the emergency stop sent straight to the loop's control endpoint by a
minimal client (a blocking TCP socket, one JSON line; no browser, no page server), from its
send to the loop's safe value, on a run of its own after the page's.
"""

from __future__ import annotations

import argparse
import json
import shutil
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
from browserhelpers import browser_page  # noqa: E402  (Debian's Chromium, Playwright)


def press(page, selector: str) -> None:
    box = page.locator(selector).bounding_box()
    page.mouse.click(box["x"] + box["width"] / 2, box["y"] + box["height"] / 2)


def start_run(page, number: int) -> None:
    page.click("#start")
    page.wait_for_function(f"window.maglab.run === 'run-{number}' && "
                           "window.maglab.samples > 300", timeout=180_000)


def wait_ended(page) -> None:
    page.wait_for_function("window.maglab.ended !== null", timeout=30_000)
    page.wait_for_function("window.maglab.runs.length && window.maglab.runs.every("
                           "r => r.status !== 'running')", timeout=60_000)


def direct_estop(address: str) -> float:
    """The limit: send -> the loop's safe value [ms], a minimal TCP client."""
    host, port = address.rsplit(":", 1)
    with socket.create_connection((host, int(port)), timeout=10) as s:
        s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        f = s.makefile("rwb")
        sent = time.time()
        f.write(b'{"op": "estop", "id": 1}\n')
        f.flush()
        while True:
            msg = json.loads(f.readline())
            if msg.get("id") == 1:
                return (msg["wall"] - sent) * 1e3


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=5)
    args = ap.parse_args()
    out = Path(tempfile.mkdtemp(prefix="bench-ui-estop-"))
    ui = subprocess.Popen([sys.executable, "-m", "maglab", "ui", "--port", "0", "--out",
                           str(out), "--controller", "pid-antiwindup", "--estimator", "kf",
                           "--reference", "10mm", "--duration", "300s"],
                          stdout=subprocess.PIPE, text=True)
    hops: list[dict] = []
    try:
        url = ui.stdout.readline().strip()
        with browser_page() as page:
            page.goto(url)
            page.wait_for_function("window.maglab && window.maglab.connected", timeout=60_000)
            for i in range(args.runs):
                start_run(page, i + 1)
                time.sleep(1.0 + 0.37 * i)  # streaming; the press lands anywhere in a frame
                press(page, "#estop")
                page.wait_for_function("window.maglab.estopHops() !== null", timeout=30_000)
                h = page.evaluate("window.maglab.estopHops()")
                draw = page.evaluate("window.maglab.draw")
                hops.append(h)
                print(f"rep {i + 1}: " + ", ".join(f"{k} {v:.1f}" for k, v in h.items())
                      + f" ms; draws so far {draw['n']}, mean "
                      f"{draw['totalMs'] / max(draw['n'], 1):.0f} ms", flush=True)
                wait_ended(page)
            # the limit: a run of its own, stopped by the minimal client
            start_run(page, args.runs + 1)
            time.sleep(1.0)
            control = page.evaluate("window.maglab.runs[window.maglab.runs.length - 1]"
                                    ".control")
            limit = direct_estop(control)
            wait_ended(page)
    finally:
        ui.send_signal(2)
        ui.wait(30)
        shutil.rmtree(out, ignore_errors=True)
    print(f"emergency stop over {len(hops)} presses, ms (median / max):")
    for key in hops[0]:
        values = sorted(h[key] for h in hops)
        print(f"  {key:36s} {values[len(values) // 2]:8.1f} / {values[-1]:8.1f}")
    med = sorted(h["click -> safe value"] for h in hops)[len(hops) // 2]
    print(f"limit: a minimal TCP client straight to the control endpoint, send -> safe value "
          f"{limit:.1f} ms; page click -> safe value median {med:.1f} ms "
          f"(ratio {med / max(limit, 1e-3):.1f})")


if __name__ == "__main__":
    main()
