"""Benchmark: the real-time loop against the virtual rig process, 1 kHz, with and without a
CPU hog on the other core (issue 15, "Speed").

    PYTHONPATH=src .venv/bin/python benchmarks/bench_rig.py [--duration 60] [--designs lqi,mpc]
        [--estimator kf] [--engines runtime,c] [--conditions quiet,hog] [--no-peers]
    PYTHONPATH=src .venv/bin/python benchmarks/bench_rig.py --page [--duration 10]
        [--rounds 6] [--engines runtime,c] [--lock /work/notes/bench.lock]
    PYTHONPATH=src .venv/bin/python benchmarks/bench_rig.py --rebuilds 6 [--hogs 2]
        [--change gains|redesign|load] [--engine c|runtime]

For each design (LQI + KF, MPC + KF) and each condition (quiet; a busy-loop process pinned to
the core the loop does not use) the script starts ``maglab rig virtual inteco-rig`` as a
separate process (UDP on loopback, on the loop's core), runs ``maglab.rig.run_on_rig`` for
``--duration`` seconds on the ``10mm`` reference (the safety rules on, the overrun trip
widened so that a slow design still runs to the end and its misses are counted), and prints:
deadline misses (samples that ended after the next deadline plus the deadlines skipped), the
wake-up latency (the loop's start after its deadline) p50/p99/max, the compute per sample
(estimator + controller) p50/p99, the I/O round trip p50/p99, and the status.

Peers on the same work, same run: (b) the usual Python lab loop, ``time.sleep(Ts -
elapsed)`` (relative, GC on, no priority) with the same rig I/O and the same compiled step;
(c) the limit: the I/O and timing alone (absolute deadlines, poll + command, no compute).
Targets (issue 15): misses < 0.1 %, p99 wake-up < 100 us, compute < 20 us (LQI + KF) and
< 200 us (MPC + KF). ``--engines runtime,c`` runs each design on maglab's runtime step (numba
over the linear forms; Python around the QP solver for MPC) and on its exported C (``maglab rig
run --engine c``; MPC through OSQP's generated solver) in the same run, and prints the
compute ratio. On a shared virtual machine the hypervisor's steal (whole-core stalls of
~100 ms, measured with a bare SCHED_FIFO sleep loop, printed first) dominates the misses.

``--page`` (issue 17, "the loop never waits for the page"): for each design and engine,
``--rounds`` interleaved rounds (A B A B ...) of the same run without and with the live page
open: its server (``python -m maglab.ui --attach``, a process of its own, reading the loop's
ring from shared memory) and a real headless Chromium (Debian's, driven by Playwright from
another process) streaming at the page's frame rate; prints each run's misses, wake-up p99
and compute p99 and what the page drew, then per figure the medians, the round-to-round
spread and the verdict of an exact permutation test (``benchmarks/bench_ui_loop.py``).

``--rebuilds N`` (issue 15, the C engine's online changes): ``maglab rig run --engine c`` (PID
+ KF, a process of its own) against the virtual rig process with ``--hogs`` busy processes at
the ordinary policy on the loop's core, and N recompiled gain changes (kp -160 / -150, 0.3 s
apart; ``--change redesign``: an LQI redesigned with R 0.5 / 2, ``--change load``:
``load_controller`` lqi / pid-antiwindup; ``--engine runtime``: the runtime engine); for each
change, from the request to the swap: the loop's late wake-ups (> 1 ms), the
longest one, the missed rows (the most in a row) and the position's range; then the run's end.
Run it with ``PYTHONPATH`` on another checkout to compare two versions on the same machine.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import time

import numpy as np

from maglab.linear import equilibrium
from maglab.plants import get_plant
from maglab.rig.io import open_rig
from maglab.rig.realtime import enter_realtime, leave_realtime, sleep_until
from maglab.rig.runner import VirtualRigProcess, build_designs, run_on_rig
from maglab.rig.stepper import make_step

HOG = "import os, sys; os.sched_setaffinity(0, {int(sys.argv[1])})\nwhile True: pass"


def stall_probe(seconds: float = 5.0) -> dict:
    """Gaps of a bare SCHED_FIFO 0.5 ms sleep loop on the loop's core: the machine's floor."""
    code = ("import os, time, json\n"
            "try:\n os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(40))\n"
            "except OSError: pass\n"
            f"os.sched_setaffinity(0, {{{_loop_cpu()}}})\n"
            f"end = time.monotonic() + {seconds}\nprev = time.monotonic(); g = []\n"
            "while prev < end:\n time.sleep(0.0005); now = time.monotonic(); "
            "g.append(now - prev); prev = now\n"
            "import statistics\n"
            "print(json.dumps({'max_ms': max(g) * 1e3, 'over_5ms': sum(x > 0.005 for x in g),"
            " 'stalled_s': sum(x - 0.0005 for x in g if x > 0.005)}))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    import json

    return json.loads(out.stdout)


def steal_ms(cpu: int) -> float:
    """Time the hypervisor has taken ``cpu`` away so far (``/proc/stat``'s steal) [ms]; the
    difference over a run says how much of its stalls no process caused (0 when unknown)."""
    try:
        with open("/proc/stat") as fh:
            for line in fh:
                if line.startswith(f"cpu{cpu} "):
                    return float(line.split()[8]) * 1e3 / os.sysconf("SC_CLK_TCK")
    except (OSError, IndexError, ValueError):
        pass
    return 0.0


def _loop_cpu() -> int:
    return sorted(os.sched_getaffinity(0))[-1]


def _other_cpu() -> int | None:
    cpus = sorted(os.sched_getaffinity(0))
    return cpus[0] if len(cpus) > 1 else None


def ours(plant, design: str, duration: float, *, estimator: str = "kf",
         engine: str = "runtime", **run_options) -> dict:
    from maglab.export.rig_engine import rig_engine

    steal0 = steal_ms(_loop_cpu())
    with VirtualRigProcess("inteco-rig") as vr:
        run = run_on_rig(vr.url, plant=plant, controller=design, estimator=estimator,
                         reference="10mm", duration=duration, watchdog=500,
                         safety={"max_misses": 10**9}, engine=rig_engine(engine),
                         **run_options)
    t = run.timing
    return {"steal_ms": steal_ms(_loop_cpu()) - steal0,
            "status": run.status, "trip": run.trip and run.trip["reason"],
            "samples": t["samples"], "misses": t["misses"],
            "miss_pct": 100 * t["miss_fraction"], "wake": t["wake_latency_us"],
            "compute": t["compute_us"], "rtt": t["rtt_us"], "rt": run.realtime.get("line")}


def warm_step_us(plant, design: str, estimator: str, engine: str, n: int = 2000) -> float:
    """Median of the same step in a tight loop (caches warm, no I/O): the compute's limit.
    In the loop the virtual rig shares the core and runs between two samples."""
    from maglab.export.rig_engine import rig_engine

    ctrl, est = build_designs(plant, controller=design, estimator=estimator)
    op = equilibrium(plant, position=0.010)
    step = rig_engine(engine).make(plant, ctrl, est, x0=op.x, u_init=op.u)
    rng = np.random.default_rng(0)
    y0 = plant.h(op.x, op.u)
    ys = y0 + np.outer(rng.standard_normal(n), [2.7e-5, 6e-3][:y0.size])
    times = np.empty(n)
    try:
        for k in range(n):
            t0 = time.perf_counter_ns()
            step.step(ys[k], 0.010)
            times[k] = time.perf_counter_ns() - t0
    finally:
        step.close()
    return float(np.median(times[n // 10:]) * 1e-3)


def peer_loop(plant, design: str, duration: float, *, naive: bool, compute: bool) -> dict:
    """(b) relative sleep, GC on, no priority / (c) absolute deadlines, no compute. For (b)
    a miss is a start more than two periods after the previous one, the wake-up lateness the
    gap beyond one period (it has no deadlines); its achieved rate is printed."""
    ctrl, est = build_designs(plant, controller=design, estimator="kf")
    op = equilibrium(plant, position=0.010)
    stepper = make_step(plant, ctrl, est, x0=op.x, u_init=op.u)
    stepper.warm_up(plant.h(op.x, op.u), 0.010)
    with VirtualRigProcess("inteco-rig") as vr:
        rig = open_rig(vr.url, watchdog_periods=500)
        rig.open(5.0)
        Ts = rig.info.period
        steps = int(duration / Ts)
        st = None if naive else enter_realtime()
        rig.open(2.0)
        wake = np.zeros(steps)
        comp = np.zeros(steps)
        misses = 0
        u = np.array(op.u)
        t0 = time.monotonic_ns() + 2_000_000
        Ts_ns = int(Ts * 1e9)
        k = 0
        last_end = t0 - Ts_ns
        prev_start = prev_prev = t0 - Ts_ns
        try:
            while k < steps:
                deadline = t0 + k * Ts_ns
                if naive:
                    left = (Ts_ns - (time.monotonic_ns() - last_end)) * 1e-9
                    if left > 0:
                        time.sleep(left)
                    now = time.monotonic_ns()
                    last_end = now
                else:
                    now = sleep_until(deadline)
                # the naive loop has no deadlines: its lateness is the gap since the last
                # start beyond one period (relative sleeps drift; absolute ones do not)
                wake[k] = (max(0, now - prev_start - Ts_ns) if naive else
                           max(0, now - deadline)) * 1e-9
                prev_start = now
                ok = rig.read(0.6 * Ts)
                c0 = time.perf_counter_ns()
                if ok and compute:
                    u = stepper.step(rig.reading.y, 0.010)
                comp[k] = (time.perf_counter_ns() - c0) * 1e-9
                rig.write(u)
                end = time.monotonic_ns()
                late = (now - prev_prev > 2 * Ts_ns) if naive else (end > deadline + Ts_ns)
                prev_prev = now
                if late:
                    misses += 1
                    if not naive:
                        nxt = (end - t0) // Ts_ns + 1
                        misses += int(nxt - k - 1)
                        k = int(nxt)
                        continue
                k += 1
        finally:
            if st is not None:
                leave_realtime(st)
            rig.safe_stop()
            rig.close()
    n = min(k, steps)
    elapsed = (time.monotonic_ns() - t0) * 1e-9
    return {"rate_hz": n / max(elapsed, 1e-9), "samples": n, "misses": misses,
            "miss_pct": 100 * misses / max(n, 1),
            "wake_p99": float(np.percentile(wake[:n], 99) * 1e6),
            "compute_p50": float(np.percentile(comp[:n], 50) * 1e6)}


BROWSE = """
import json, sys
sys.path.insert(0, sys.argv[3])
from browserhelpers import browser_page
with browser_page() as page:
    page.goto(sys.argv[1])
    page.wait_for_function("window.maglab && window.maglab.connected", timeout=120_000)
    print("ready", flush=True)
    page.wait_for_function("window.maglab.ended !== null", timeout=float(sys.argv[2]) * 1e3,
                           polling=500)
    print(json.dumps(page.evaluate("({frames: maglab.frames, samples: maglab.samples, "
                                   "draw: maglab.draw})")), flush=True)
"""


def page_comparison(plant, designs: list[str], duration: float, *, rounds: int,
                    engines: list[str], lock: str | None) -> None:
    """The loop's figures without and with the live page open and streaming: interleaved
    rounds and a verdict (``benchmarks/bench_ui_loop.py``)."""
    import bench_ui_loop

    if shutil.which("chromium") is None:
        print("--page: Debian's chromium is not installed (apt-get install chromium)")
        return
    bench_ui_loop.run_all(plant, conditions=["closed", "page"], duration=duration,
                          n_rounds=rounds, designs=designs, engines=engines, lock=lock)


#: ``--change``: the run's first controller and the request of change ``i``
CHANGES = {
    "gains": ("pid-antiwindup", lambda i: {"op": "set_gains",
                                           "gains": {"kp": -160 if i % 2 == 0 else -150}}),
    "redesign": ("lqi", lambda i: {"op": "redesign",
                                   "overrides": {"R": 0.5 if i % 2 == 0 else 2.0}}),
    "load": ("pid-antiwindup", lambda i: {"op": "load_controller",
                                          "name": "lqi" if i % 2 == 0 else "pid-antiwindup"}),
}


def rebuilds(n_changes: int, hogs: int, *, change: str = "gains", engine: str = "c") -> None:
    """``--rebuilds`` (module docstring): ``change`` one of :data:`CHANGES`, on ``engine``."""
    import tempfile
    from pathlib import Path

    from maglab.rig.tune import ControlClient

    out = Path(tempfile.mkdtemp(prefix="bench-rebuilds-"))
    cpu = _loop_cpu()
    steal0 = steal_ms(cpu)
    vr = VirtualRigProcess("inteco-rig")
    hog_procs = [subprocess.Popen([sys.executable, "-c", HOG, str(cpu)]) for _ in range(hogs)]
    first, request = CHANGES[change]
    cmd = [sys.executable, "-m", "maglab", "rig", "run", "--rig", vr.url, "--engine", engine,
           "--controller", first, "--reference", "10mm", "--duration", "120s",
           "--watchdog", "500", "--out", str(out), "--control", "127.0.0.1:0"]
    host = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    try:
        address = None
        for line in host.stdout:
            if "control endpoint on" in line:
                address = line.split("control endpoint on", 1)[1].strip()
                break
        if address is None:
            raise SystemExit("the host did not start")
        client = ControlClient(address, timeout=120)
        time.sleep(2.0)
        asked = []
        for i in range(n_changes):
            t = time.monotonic()
            k_req = client.call({"op": "status"})["k"]
            a = client.call(request(i), timeout=120)
            asked.append((k_req, a.get("k"), time.monotonic() - t, a.get("error")))
            if not a.get("ok"):
                break
            time.sleep(0.3)
        else:
            client.call({"op": "stop"})
        client.close()
        host.communicate(timeout=60)
    finally:
        if host.poll() is None:
            host.kill()
        for h in hog_procs:
            h.kill()
            h.wait()
        vr.stop()
    side = json.loads(next(out.glob("*-*.json")).read_text())
    d = np.load(next(out.glob("*.npz")))
    k, late, missed = d["k"].astype(int), d["wake_latency"] * 1e6, d["missed"] > 0
    for k_req, k_swap, dt, err in asked:
        sel = (k >= k_req) & (k <= (k_swap if k_swap is not None else k.max()))
        run = best = 0
        for x in missed[sel]:
            run = run + 1 if x else 0
            best = max(best, run)
        end = f"swapped at k {k_swap}" if k_swap is not None else err
        print(f"change at k {k_req}: {end} after "
              f"{dt:.2f} s; late wake-ups (> 1 ms) {int((late[sel] > 1000).sum())}, longest "
              f"{late[sel].max() / 1e3:.1f} ms; missed rows {int(missed[sel].sum())} (most in "
              f"a row {best}); position {d['y_z'][sel].min() * 1e3:.2f}.."
              f"{d['y_z'][sel].max() * 1e3:.2f} mm", flush=True)
    worst = int(np.argmax(late))
    print(f"run: {side['status']}, trip {side['trip'] and side['trip']['reason']}, "
          f"{side['timing']['misses']} misses in {side['timing']['samples']} samples "
          f"({hogs} busy processes on cpu {cpu}); longest late wake-up of the run "
          f"{late[worst] / 1e3:.1f} ms at k {k[worst]}, late wake-ups > 50 ms "
          f"{int((late > 50e3).sum())}; hypervisor steal on cpu {cpu} during the run "
          f"{steal_ms(cpu) - steal0:.0f} ms")


def _line(r) -> str:
    return (f"status {r['status']} ({r['trip']}), samples {r['samples']}, misses {r['misses']} "
            f"({r['miss_pct']:.3f} %), wake-up us p50/p99/max {_f(r['wake'], 'p50')}/"
            f"{_f(r['wake'], 'p99')}/{_f(r['wake'], 'max')}, compute us p50/p99 "
            f"{_f(r['compute'], 'p50')}/{_f(r['compute'], 'p99')}, rtt us p50/p99 "
            f"{_f(r['rtt'], 'p50')}/{_f(r['rtt'], 'p99')}; hypervisor steal on the loop's cpu "
            f"{r['steal_ms']:.0f} ms; {r['rt']}")


def _f(d, key):
    v = d.get(key)
    return "-" if v is None else f"{v:.1f}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--designs", default="lqi,mpc")
    ap.add_argument("--peer-duration", type=float, default=20.0)
    ap.add_argument("--estimator", default="kf")
    ap.add_argument("--engines", default="runtime", help="runtime, c or runtime,c")
    ap.add_argument("--conditions", default="quiet,hog", help="quiet, hog or quiet,hog")
    ap.add_argument("--no-peers", action="store_true", help="skip the peer loops")
    ap.add_argument("--rebuilds", type=int, default=0,
                    help="N recompiled gain changes of the C engine under --hogs on its core")
    ap.add_argument("--hogs", type=int, default=2)
    ap.add_argument("--change", choices=sorted(CHANGES), default="gains",
                    help="--rebuilds: what each change is (gains: set_gains on a PID; "
                         "redesign: LQI's R; load: load_controller lqi / pid-antiwindup)")
    ap.add_argument("--engine", choices=("c", "runtime"), default="c",
                    help="--rebuilds: the engine of the run")
    ap.add_argument("--page", action="store_true",
                    help="the loop without and with the live page open in headless Chromium")
    ap.add_argument("--rounds", type=int, default=6, help="--page: interleaved rounds")
    ap.add_argument("--lock", default=None, help="--page: flock this file for each round")
    args = ap.parse_args()
    plant = get_plant("inteco-rig")
    s0 = steal_ms(_loop_cpu())
    probe = stall_probe()
    print(f"stall probe (bare SCHED_FIFO loop, 5 s): {probe}; hypervisor steal on cpu "
          f"{_loop_cpu()} {steal_ms(_loop_cpu()) - s0:.0f} ms")
    if args.rebuilds:
        rebuilds(args.rebuilds, args.hogs, change=args.change, engine=args.engine)
        return
    if args.page:
        page_comparison(plant, args.designs.split(","), args.duration, rounds=args.rounds,
                        engines=args.engines.split(","), lock=args.lock)
        print(f"stall probe (bare SCHED_FIFO loop, 5 s): {stall_probe()}")
        return
    for hog in [c == "hog" for c in args.conditions.split(",")]:
        hog_proc = None
        other = _other_cpu()
        if hog and other is not None:
            hog_proc = subprocess.Popen([sys.executable, "-c", HOG, str(other)])
        label = f"CPU hog on cpu {other}" if hog_proc else "quiet"
        try:
            for design in args.designs.split(","):
                runs = {}
                for engine in args.engines.split(","):
                    r = runs[engine] = ours(plant, design, args.duration,
                                            estimator=args.estimator, engine=engine)
                    print(f"[{label}] maglab {design}+{args.estimator} --engine {engine} "
                          f"{args.duration:g} s: {_line(r)}", flush=True)
                    warm = warm_step_us(plant, design, args.estimator, engine)
                    print(f"[{label}]   limit: the same step in a tight loop (warm caches) "
                          f"{warm:.1f} us p50", flush=True)
                if set(runs) >= {"runtime", "c"}:
                    print(f"[{label}]   {design}+{args.estimator} compute p50 runtime/c "
                          f"{runs['runtime']['compute']['p50'] / runs['c']['compute']['p50']:.2f}",
                          flush=True)
                if design == "lqi" and not args.no_peers:
                    for name, naive, compute in (("naive time.sleep loop", True, True),
                                                 ("limit: I/O + timing only", False, False)):
                        p = peer_loop(plant, design, args.peer_duration, naive=naive,
                                      compute=compute)
                        print(f"[{label}]   peer {name} {args.peer_duration:g} s: "
                              f"{p['rate_hz']:.0f} samples/s, misses "
                              f"{p['misses']} ({p['miss_pct']:.3f} %), wake-up p99 "
                              f"{p['wake_p99']:.1f} us, compute p50 {p['compute_p50']:.1f} us; "
                              f"maglab/peer miss ratio "
                              f"{r['miss_pct'] / max(p['miss_pct'], 1e-9):.2f}", flush=True)
        finally:
            if hog_proc is not None:
                hog_proc.kill()
                hog_proc.wait()


if __name__ == "__main__":
    main()
