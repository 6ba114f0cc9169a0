"""Benchmark: the loop's deadline figures without and with the live page (issue 17, "the loop
never waits for the page"); ``benchmarks/bench_rig.py --page`` runs it.

    PYTHONPATH=src .venv/bin/python benchmarks/bench_ui_loop.py [--duration 10] [--rounds 6]
        [--conditions closed,page] [--designs lqi] [--engines runtime,c] [--lock FILE]

The LQI + KF run of ``benchmarks/bench_rig.py`` (the virtual ``inteco-rig`` process, 1 kHz,
recorded) under each condition, in interleaved rounds (A B A B ...: each round runs every
condition once, back to back, so a drift of the machine's load hits them alike):

* ``closed``: no control endpoint, no page (``bench_rig.py``'s plain run),
* ``endpoint``: the control endpoint listening, no client,
* ``subscriber``: a bare client process taking the endpoint's block stream (``subscribe``
  with ``format: block`` every 20 ms: the endpoint cuts and sends the rows, in the loop's
  process), the route the page took before the shared ring,
* ``page``: the page open and streaming: its server (``python -m maglab.ui --attach``, a
  process of its own, reading the loop's ring from shared memory) and a real headless
  Chromium (Debian's, Playwright) showing the page at its frame rate; the page's server
  leaves the loop's core by itself, the browser runs wherever the OS puts it (a user's),
* ``page-off-core``: the same with the browser kept off the loop's core too (where the
  virtual rig process runs at the ordinary policy: a browser there takes its time, not the
  loop's).

Printed per run: misses, the wake-up p99 over the run and the median of its one-second p99s,
the compute p99, and for ``page`` what the page drew (frames/s, samples) and its stream route
(``shared`` or ``socket``). Then per condition against the first (the reference) and per
figure: the median over the rounds, the round-to-round spread (min..max), the difference of
the medians and the verdict.

The verdict (stated in the output): ``d`` = median over the rounds of the condition minus
median of the reference. Null (the condition changes nothing): the round labels are
exchangeable, so ``d`` is compared with the differences of medians of every relabelling of
the pooled rounds into two groups of the same sizes (an exact permutation test: the spread
between two groups of rounds of the same kind, A against A). ``p`` = the share of
relabellings with ``|d'| >= |d|``; "unchanged within noise" when ``p >= 0.05``, "worse" or
"better" otherwise, with the size a change must have to be seen (the 95th percentile of
``|d'|``), a bootstrap 95 % interval of ``d`` (10 000 resamplings of the rounds, seed 0) and
the A-vs-A spread: ``|d|`` between the two halves of the reference's rounds, every split.

``--lock FILE``: take ``flock`` on FILE for each round (the machine's benchmarks share it)
and release it between rounds, so a long series never holds it for minutes (not inside a
``flock FILE`` command on the same file: that would wait for itself).
"""

from __future__ import annotations

import argparse
import contextlib
import fcntl
import itertools
import json
import os
import shutil
import subprocess
import sys
import tempfile
import urllib.request
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bench_rig  # noqa: E402  (the run, the browser script)
from maglab.plants import get_plant  # noqa: E402

TESTS = str(Path(__file__).resolve().parent.parent / "tests")
CONDITIONS = ("closed", "endpoint", "subscriber", "page", "page-off-core")
#: The figures compared (key, label, unit); lower is better for each.
FIGURES = (("miss_pct", "misses", "%"), ("wake_p99", "wake-up p99", "us"),
           ("wake_p99_1s", "wake-up p99 of 1 s (median)", "us"),
           ("compute_p99", "compute p99", "us"))
ALPHA = 0.05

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


def one_run(plant, condition: str, duration: float, *, design: str = "lqi",
            engine: str = "runtime") -> dict:
    """One run of ``design`` + KF on ``engine`` under ``condition``: its figures."""
    procs: list[subprocess.Popen] = []
    folder = tempfile.mkdtemp(prefix="bench-ui-loop-")
    page: dict = {}

    def on_ready(state, server):
        if condition == "subscriber":
            p = subprocess.Popen([sys.executable, "-c", SUBSCRIBER, server.address],
                                 stdout=subprocess.PIPE, text=True)
            procs.append(p)
            p.stdout.readline()
        elif condition in ("page", "page-off-core"):
            ui = subprocess.Popen([sys.executable, "-m", "maglab.ui", "--attach",
                                   server.address, "--folder", folder],
                                  stdout=subprocess.PIPE, text=True)
            procs.append(ui)
            page["url"] = ui.stdout.readline().strip()
            browser = subprocess.Popen([sys.executable, "-c", bench_rig.BROWSE, page["url"],
                                        str(duration + 120), TESTS],
                                       stdout=subprocess.PIPE, text=True)
            cpus = os.sched_getaffinity(0)
            if condition == "page-off-core" and len(cpus) > 1:  # Chromium inherits it
                os.sched_setaffinity(browser.pid, cpus - {bench_rig._loop_cpu()})
            procs.append(browser)
            if browser.stdout.readline().strip() != "ready":
                raise RuntimeError("the page did not load")

    options = {} if condition == "closed" else {"control": "127.0.0.1:0"}
    if condition != "closed" and condition != "endpoint":
        options["on_ready"] = on_ready
    try:
        r = bench_rig.ours(plant, design, duration, out=folder, engine=engine, **options)
        if condition.startswith("page"):  # what the page drew, how its server read the ring
            page.update(json.loads(procs[1].stdout.readline() or "{}"))
            with urllib.request.urlopen(page["url"] + "api/state", timeout=10) as res:
                page["stream"] = json.loads(res.read()).get("stream")
    finally:
        for proc in reversed(procs):
            proc.terminate()
            proc.wait(20)
    with np.load(next(Path(folder).glob("*.npz"))) as npz:
        data = {k: npz[k] for k in ("t", "k", "wake_latency")}
    shutil.rmtree(folder, ignore_errors=True)
    t, wake = data["t"], data["wake_latency"] * 1e6
    k = data["k"].astype(np.int64)
    per_second = [np.percentile(wake[m], 99) for a in range(1, int(t.max()))
                  if (m := (t >= a) & (t < a + 1) & np.isfinite(wake)).sum() > 500]
    out = {"status": r["status"], "misses": r["misses"], "miss_pct": r["miss_pct"],
           "wake_p99": r["wake"]["p99"],
           "wake_p99_1s": float(np.median(per_second)) if per_second else float("nan"),
           "compute_p99": r["compute"]["p99"], "trip": r["trip"],
           # the longest run of deadlines skipped [ms at 1 kHz]: a stall of the machine
           "longest_skip": int(np.diff(k).max() - 1) if len(k) > 1 else 0}
    if condition.startswith("page"):
        ran = max((r["samples"] + r["misses"]) * 1e-3, 1e-3)
        out["page"] = {"stream": page.get("stream"), "samples": page.get("samples", 0),
                       "frames_per_s": page.get("frames", 0) / ran}
    return out


def verdict(reference: list[float], other: list[float], *, seed: int = 0) -> dict:
    """The difference of medians ``d`` (``other`` minus ``reference``), its exact
    permutation p-value and noise band, a bootstrap 95 % interval and the verdict (module
    docstring)."""
    a, b = np.asarray(reference, float), np.asarray(other, float)
    a, b = a[np.isfinite(a)], b[np.isfinite(b)]  # a run that tripped within 1 s has no 1-s p99
    if len(a) < 2 or len(b) < 2:
        return {"d": float("nan"), "p": float("nan"), "band95": float("nan"),
                "ci95": (float("nan"), float("nan")), "relabellings": 0,
                "verdict": "too few rounds with this figure"}
    d = float(np.median(b) - np.median(a))
    pooled = np.concatenate([a, b])
    n = len(pooled)
    diffs = []
    for pick in itertools.combinations(range(n), len(b)):
        mask = np.zeros(n, bool)
        mask[list(pick)] = True
        diffs.append(np.median(pooled[mask]) - np.median(pooled[~mask]))
    diffs = np.abs(np.array(diffs))
    p = float(np.mean(diffs >= abs(d) - 1e-12))
    rng = np.random.default_rng(seed)
    boot = (np.median(rng.choice(b, (10_000, len(b))), axis=1)
            - np.median(rng.choice(a, (10_000, len(a))), axis=1))
    lo, hi = np.percentile(boot, [2.5, 97.5])
    word = ("unchanged within noise" if p >= ALPHA else "worse" if d > 0 else "better")
    # A against A: the reference's rounds split into two halves every way
    half = len(a) // 2
    aa = [abs(np.median(a[list(pick)]) - np.median(np.delete(a, list(pick))))
          for pick in itertools.combinations(range(len(a)), half)] if half else [np.nan]
    return {"d": d, "p": p, "band95": float(np.percentile(diffs, 95)), "ci95": (float(lo),
            float(hi)), "verdict": word, "relabellings": len(diffs),
            "aa95": float(np.percentile(aa, 95)), "aa_max": float(np.max(aa))}


@contextlib.contextmanager
def _locked(path: str | None):
    if path is None:
        yield
        return
    with open(path, "a") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def rounds(plant, *, conditions, duration: float, n_rounds: int, design: str = "lqi",
           engine: str = "runtime", lock: str | None = None) -> dict:
    """``n_rounds`` interleaved rounds of ``conditions``; prints each run, then the summary
    with the verdicts against ``conditions[0]``; returns the runs by condition."""
    label = f"{design}+kf --engine {engine}"
    results: dict[str, list[dict]] = {c: [] for c in conditions}
    for i in range(n_rounds):
        with _locked(lock):
            for condition in conditions:
                r = one_run(plant, condition, duration, design=design, engine=engine)
                results[condition].append(r)
                extra = ""
                if "page" in r:
                    pg = r["page"]
                    extra = (f"; page: stream {pg['stream']}, {pg['frames_per_s']:.0f} "
                             f"frames/s, {pg['samples']} samples")
                status = r["status"] + (f" ({r['trip']})" if r["trip"] else "")
                print(f"[{label}] round {i + 1} {condition:10s} {status:8s} misses "
                      f"{r['misses']:4d} ({r['miss_pct']:.3f} %), wake-up p99 "
                      f"{r['wake_p99']:6.1f} us (1-s median {r['wake_p99_1s']:6.1f}), compute "
                      f"p99 {r['compute_p99']:5.1f} us, longest skip {r['longest_skip']} "
                      f"periods (load {os.getloadavg()[0]:.2f}){extra}",
                      flush=True)
    summarize(results, label=label)
    return results


def summarize(results: dict[str, list[dict]], *, label: str) -> None:
    conditions = list(results)
    ref = conditions[0]
    n = len(results[ref])
    print(f"[{label}] verdict criterion: d = median over the {n} rounds of the condition minus "
          f"that of {ref!r}; exact permutation test of the round labels (the spread between "
          f"two groups of rounds of the same kind); 'unchanged within noise' when p >= "
          f"{ALPHA:g}; band95: the |d| a change must exceed to be seen; ci95: bootstrap; "
          f"A-vs-A: |d| between two halves of the {ref!r} rounds, every split",
          flush=True)
    for condition in conditions:
        tripped = [i + 1 for i, r in enumerate(results[condition]) if r["status"] != "ok"]
        print(f"[{label}] {condition}: {n - len(tripped)} of {n} rounds ok"
              + (f", rounds {tripped} ended early (a trip: their figures cover the samples "
                 "they ran)" if tripped else ""), flush=True)
    for key, name, unit in FIGURES:
        base = [r[key] for r in results[ref]]
        print(f"[{label}] {name}: {ref} median {np.nanmedian(base):.3f} {unit} (rounds "
              f"{np.nanmin(base):.3f}..{np.nanmax(base):.3f})", flush=True)
        for condition in conditions[1:]:
            vals = [r[key] for r in results[condition]]
            v = verdict(base, vals)
            print(f"[{label}]   {condition:10s} median {np.nanmedian(vals):.3f} {unit} (rounds "
                  f"{np.nanmin(vals):.3f}..{np.nanmax(vals):.3f}); d {v['d']:+.3f} {unit}, ci95 "
                  f"{v['ci95'][0]:+.3f}..{v['ci95'][1]:+.3f}, band95 {v['band95']:.3f}, "
                  f"A-vs-A |d| 95 % {v['aa95']:.3f} (max {v['aa_max']:.3f}), p "
                  f"{v['p']:.3f} ({v['relabellings']} relabellings): {v['verdict']}",
                  flush=True)
    print(json.dumps({"label": label, "runs": results}), flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--rounds", type=int, default=6)
    ap.add_argument("--conditions", default="closed,page",
                    help=f"the first is the reference; of {', '.join(CONDITIONS)}")
    ap.add_argument("--designs", default="lqi")
    ap.add_argument("--engines", default="runtime", help="runtime, c or runtime,c")
    ap.add_argument("--lock", default=None,
                    help="flock this file for each round (e.g. /work/notes/bench.lock)")
    args = ap.parse_args()
    conditions = args.conditions.split(",")
    bad = sorted(set(conditions) - set(CONDITIONS))
    if bad or len(conditions) < 2:
        ap.error(f"--conditions: two or more of {', '.join(CONDITIONS)}, got "
                 f"{args.conditions!r}")
    run_all(get_plant("inteco-rig"), conditions=conditions, duration=args.duration,
            n_rounds=args.rounds, designs=args.designs.split(","),
            engines=args.engines.split(","), lock=args.lock)


def run_all(plant, *, conditions, duration, n_rounds, designs, engines, lock) -> None:
    with _locked(lock):
        print(f"load average {os.getloadavg()[0]:.2f}; stall probe {bench_rig.stall_probe()}",
              flush=True)
    for design in designs:
        for engine in engines:
            rounds(plant, conditions=conditions, duration=duration, n_rounds=n_rounds,
                   design=design, engine=engine, lock=lock)


if __name__ == "__main__":
    main()
