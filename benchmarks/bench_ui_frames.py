"""Benchmark: the live page's strip charts, frames drawn per second (issue 17: "strip charts
... at 30 frames per second or more from a decimated stream").

    PYTHONPATH=src .venv/bin/python benchmarks/bench_ui_frames.py [--seconds 10]

``maglab ui`` (its own process) starts a PID + KF run on the in-process virtual ``inteco-rig``
(``maglab rig run``, another process) from a real headless Chromium (Debian's, Playwright,
software rendering: ``--disable-gpu``); after the stream has filled the 10 s window the
script counts, in the page, the chart frames actually drawn (``window.maglab.frames``, one
per animation frame in which a telemetry block arrived) over ``--seconds``, with the draw
time per frame (``window.maglab.draw``) and the samples received.

Peers on the same work, same browser, same run (a tab of its own, after the live page, the
live tab paused while the run streams on, then stopped with its emergency stop): the
samples the live page had in view (the same columns and strips, 8 series on 4 strips), each
frame shifted on by one block as the stream does, drawn by

(a) Plotly.react of the 4-strip figure (what the page did before; ``plotly.min.js`` from the
    installed ``plotly`` package), (b) Plotly's fastest route for a stream of this kind,
    ``Plotly.extendTraces`` with ``maxPoints`` (the window), ``scatter``; ``scattergl`` when the
    browser offers WebGL, and (c) the limit: a minimal hand-written canvas loop, the same lines
    with nothing else (no axes, labels, legend, per-pixel decimation).

Each drawn in a ``requestAnimationFrame`` loop as fast as it goes (the browser's frame rate,
60/s, is the ceiling) for ``--seconds``; printed: frames/s and ms per draw, and the ratios.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
from browserhelpers import browser_page  # noqa: E402  (Debian's Chromium, Playwright)

#: The live page's figures over the last `seconds` (read from the page).
LIVE = """(seconds) => { const S = window.maglab;
  return {frames: S.frames, samples: S.samples, blocks: S.blocks, now: performance.now(),
          draw: S.draw, fps: S.framesPerSecond(seconds)}; }"""

#: The samples the live page has in its 10 s window, per column (for the peers).
WINDOW = """() => { const sc = window.maglab.scope, d = sc.last;
  const i0 = sc._lowerBound(d.t0), i1 = sc._lowerBound(d.t1 + 1e-12), out = {};
  const strips = sc.strips.map(s => s.spec.series.map(x => [x.column, x.scale || 1]));
  for (const name of sc.columns) {
    const col = sc.data[name], a = [];
    for (let i = i0; i < i1; i++) a.push(col[i % sc.capacity]);
    out[name] = a;
  }
  return {columns: out, strips: strips, block: Math.round((i1 - i0) / 10 / 50)}; }"""

#: The peers, in a tab of their own: window.run(kind, seconds) -> {frames, ms: [...]}.
PEERS = """
window.setup = function (data) {
  window.DATA = data;
  const root = document.getElementById("root");
  root.innerHTML = "";
};
function frameData(shift) {  // the window moved on by `shift` samples (cyclically)
  const D = window.DATA, t = D.columns.t, n = t.length, out = {};
  for (const name in D.columns) {
    const c = D.columns[name];
    out[name] = c.slice(shift % n).concat(c.slice(0, shift % n));
  }
  out.t = t.map((v) => v + shift * (t[1] - t[0]));
  return out;
}
function traces(d) {
  const tr = [];
  window.DATA.strips.forEach((series, si) => series.forEach(([col, scale]) => tr.push({
    x: d.t, y: d[col].map((v) => v * scale), type: "scatter", mode: "lines",
    yaxis: si ? "y" + (si + 1) : "y" })));
  return tr;
}
function layout() {
  const L = { margin: { l: 70, r: 20, t: 20, b: 40 }, showlegend: true, uirevision: "s",
              xaxis: { anchor: "y4", ticklabeloverflow: "allow" } };
  const doms = [[0.55, 1], [0.37, 0.52], [0.19, 0.34], [0, 0.16]];
  doms.forEach((d, i) => {
    L[i ? "yaxis" + (i + 1) : "yaxis"] = { domain: d, ticklabeloverflow: "allow" };
  });
  return L;
}
window.run = function (kind, seconds) {
  return new Promise((resolve) => {
    const root = document.getElementById("root");
    root.innerHTML = '<div id="plot" style="width:1380px;height:760px"></div>' +
      '<canvas id="cv" width="1380" height="760"></canvas>';
    const D = window.DATA, block = Math.max(1, D.block);
    let shift = 0, frames = 0; const ms = [];
    const end = performance.now() + seconds * 1000;
    let gl = null;
    if (kind === "extend" || kind === "extend-gl") {
      const type = kind === "extend-gl" ? "scattergl" : "scatter";
      const tr = traces(frameData(0)); tr.forEach((t) => { t.type = type; });
      Plotly.newPlot("plot", tr, layout());
    }
    if (kind === "limit") gl = document.getElementById("cv").getContext("2d");
    function step() {
      if (performance.now() > end) { resolve({ frames: frames / seconds, ms: ms }); return; }
      shift += block;
      const t0 = performance.now();
      if (kind === "react") Plotly.react("plot", traces(frameData(shift)), layout());
      else if (kind === "extend" || kind === "extend-gl") {
        const n = D.columns.t.length, d = frameData(shift), xs = [], ys = [], idx = [];
        let k = 0;
        D.strips.forEach((series) => series.forEach(([col, scale]) => {
          xs.push(d.t.slice(n - block)); ys.push(d[col].slice(n - block).map((v) => v * scale));
          idx.push(k++);
        }));
        Plotly.extendTraces("plot", { x: xs, y: ys }, idx, n);
      } else {
        const d = frameData(shift), W = 1380, H = 760, t = d.t, n = t.length;
        gl.clearRect(0, 0, W, H);
        const h = H / D.strips.length;
        D.strips.forEach((series, si) => series.forEach(([col, scale]) => {
          const c = d[col]; let lo = Infinity, hi = -Infinity;
          for (let i = 0; i < n; i++) {
            const v = c[i] * scale; if (v < lo) lo = v; if (v > hi) hi = v;
          }
          gl.beginPath();
          for (let i = 0; i < n; i++) {
            const x = ((t[i] - t[0]) / (t[n - 1] - t[0])) * W;
            const y = si * h + h - ((c[i] * scale - lo) / (hi - lo || 1)) * h;
            if (i) gl.lineTo(x, y); else gl.moveTo(x, y);
          }
          gl.stroke();
        }));
      }
      ms.push(performance.now() - t0);
      frames++;
      requestAnimationFrame(step);
    }
    requestAnimationFrame(step);
  });
};
"""


def median(xs):
    s = sorted(xs)
    return s[len(s) // 2] if s else float("nan")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=10.0)
    args = ap.parse_args()
    from maglab.experiments.charts import plotly_js

    out = Path(tempfile.mkdtemp(prefix="bench-ui-frames-"))
    ui = subprocess.Popen([sys.executable, "-m", "maglab", "ui", "--port", "0", "--out",
                           str(out), "--controller", "pid-antiwindup", "--estimator", "kf",
                           "--reference", "stairs", "--duration", "300s"],
                          stdout=subprocess.PIPE, text=True)
    try:
        url = ui.stdout.readline().strip()
        with browser_page() as page:
            page.goto(url)
            page.wait_for_function("window.maglab && window.maglab.connected", timeout=60_000)
            page.click("#start")
            page.wait_for_function("window.maglab.samples > 1000 && window.maglab.lastT > 11",
                                   timeout=240_000, polling=500)
            a = page.evaluate(LIVE, args.seconds)
            time.sleep(args.seconds)
            b = page.evaluate(LIVE, args.seconds)
            wall = (b["now"] - a["now"]) * 1e-3
            fps = (b["frames"] - a["frames"]) / wall
            draws = b["draw"]["n"] - a["draw"]["n"]
            draw_ms = (b["draw"]["totalMs"] - a["draw"]["totalMs"]) / max(draws, 1)
            rate = (b["samples"] - a["samples"]) / wall
            blocks = (b["blocks"] - a["blocks"]) / wall
            window = page.evaluate(WINDOW)
            n_points = len(window["columns"]["t"])
            n_series = sum(len(s) for s in window["strips"])
            print(f"live page (its own strip charts, strips.js), {wall:.1f} s: {fps:.1f} chart "
                  f"frames/s drawn (the page's own count over its last {args.seconds:g} s: "
                  f"{b['fps']:.1f}), draw {draw_ms:.2f} ms mean, max {b['draw']['maxMs']:.1f} ms; "
                  f"{rate:.0f} samples/s received in {blocks:.1f} blocks/s; {n_points} samples "
                  f"x {n_series} series on "
                  f"{len(window['strips'])} strips in the 10 s window", flush=True)
            page.click("#pause")  # the live tab stops drawing; the run streams on (same load)
            peers = page.context.browser.new_page()
            peers.set_content('<html><body><div id="root"></div></body></html>')
            peers.add_script_tag(content=plotly_js())
            peers.add_script_tag(content=PEERS)
            peers.evaluate("(d) => window.setup(d)", window)
            webgl = peers.evaluate("!!document.createElement('canvas').getContext('webgl')")
            kinds = [("react", "(a) Plotly.react, the whole figure"),
                     ("extend", "(b) Plotly.extendTraces, scatter")]
            if webgl:
                kinds.append(("extend-gl", "(b) Plotly.extendTraces, scattergl"))
            kinds.append(("limit", "(c) limit: a bare canvas loop of the same lines"))
            results = {}
            for kind, label in kinds:
                r = peers.evaluate("([k, s]) => window.run(k, s)", [kind, args.seconds])
                results[kind] = r
                print(f"  {label}: {r['frames']:.1f} frames/s, draw {median(r['ms']):.2f} ms "
                      f"median, max {max(r['ms'] or [0]):.1f} ms", flush=True)
            if not webgl:
                print("  (b) scattergl: no WebGL in this headless Chromium (--disable-gpu)")
            page.bring_to_front()
            page.click("#estop")
    finally:
        ui.send_signal(2)
        try:
            ui.wait(30)
        except subprocess.TimeoutExpired:
            ui.kill()
        shutil.rmtree(out, ignore_errors=True)
    plotly = max((results[k]["frames"], k) for k in results if k != "limit")
    limit_ms = median(results["limit"]["ms"])
    print(f"frames/s: ours {fps:.1f}, Plotly's best route ({plotly[1]}) {plotly[0]:.1f} (ratio "
          f"{fps / max(plotly[0], 1e-9):.1f}), limit {results['limit']['frames']:.1f}; draw "
          f"(script) ms: ours {draw_ms:.2f}, limit {limit_ms:.2f} (ratio "
          f"{draw_ms / max(limit_ms, 1e-9):.1f}); the browser's frame rate (60/s) and the "
          f"stream's blocks ({blocks:.1f}/s) are the ceiling of the live page")
    print(json.dumps({"fps": fps, "draw_ms": draw_ms, "samples_per_s": rate}))


if __name__ == "__main__":
    main()
