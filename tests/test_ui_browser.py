"""The live scope in a real browser against a real run (issue 17).

``maglab ui`` (its own process) starts a run on click: ``maglab rig run`` against the
in-process virtual rig of ``inteco-rig``, another process. Headless Chromium (Debian's
package, Playwright) loads the page; the test reads what the page received, edits a gain,
sends a refused request, takes a screenshot, presses the emergency stop and then checks the
run's own recording (its JSON sidecar) for the tuning change and the trip.
"""

import json
import subprocess
import sys
import time

import pytest

from browserhelpers import browser_page, non_blank

pytestmark = pytest.mark.realtime  # run alone by `make test` (deadlines)

DURATION = 300  # s; the emergency stop ends it long before (a slow machine must not end it)


@pytest.fixture
def ui(tmp_path):
    out = tmp_path / "runs"
    proc = subprocess.Popen(
        [sys.executable, "-m", "maglab", "ui", "--port", "0", "--out", str(out),
         "--controller", "pid-antiwindup", "--estimator", "kf", "--reference", "10mm",
         "--duration", f"{DURATION}s"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        url = proc.stdout.readline().strip()
        assert url.startswith("http://127.0.0.1:"), (url, proc.stderr.read()
                                                     if proc.poll() is not None else "")
        yield url, out
    finally:
        proc.send_signal(2)
        try:
            proc.wait(20)
        except subprocess.TimeoutExpired:
            proc.kill()


#: What the chart drew last (read from the page): its frames, the samples received, the
#: newest time drawn, the samples in view and the measured position's vertices.
DRAWN = """(() => { const S = window.maglab, d = S.scope.last;
  const name = Object.keys(d.vertices).find(k => k.startsWith("measured"));
  return {frames: S.frames, samples: S.samples, t1: d.t1, in_view: d.samples,
          drawn: d.vertices[name], strips: S.scope.strips.length}; })()"""


def _reply(page, rid, timeout=20.0):
    page.wait_for_function(f"window.maglab.replies.some(r => r.id === {rid})",
                           timeout=timeout * 1000)
    return page.evaluate(f"window.maglab.replies.find(r => r.id === {rid})")


def press(page, selector: str) -> None:
    """A press of the mouse on the element's centre, sent at once."""
    box = page.locator(selector).bounding_box()
    page.mouse.click(box["x"] + box["width"] / 2, box["y"] + box["height"] / 2)


def test_scope_tuning_refusal_screenshot_and_emergency_stop(ui, tmp_path):
    url, out = ui
    with browser_page() as page:
        page.goto(url)
        page.wait_for_function("window.maglab && window.maglab.connected", timeout=20000)
        assert page.title() == "maglab live scope"
        page.click("#start")
        # the chart receives samples (compile + start of the run can take a while) and keeps
        # drawing them: the frames drawn go on, the newest sample drawn moves on, and the
        # measured position's line has a vertex per pixel column the samples fill
        page.wait_for_function("window.maglab.samples > 200 && window.maglab.frames > 5",
                               timeout=180_000)
        first = page.evaluate(DRAWN)
        # the page's server reads the run's ring from shared memory (the loop's process
        # cuts nothing for it)
        state = page.evaluate("fetch('/api/state').then((r) => r.json())")
        assert state["stream"] == "shared", state["stream"]
        page.wait_for_function(f"window.maglab.frames > {first['frames'] + 10} && "
                               f"window.maglab.samples > {first['samples'] + 100}",
                               timeout=30_000)
        later = page.evaluate(DRAWN)
        assert later["t1"] > first["t1"] and later["drawn"] >= first["drawn"] - 5
        assert later["in_view"] > 100 and later["drawn"] > 100, later
        assert later["strips"] == 4  # position, coil current, command, estimates
        # pause holds the chart, the zoom (a drag across a strip) narrows the time axis,
        # a double-click goes back to the live window
        page.click("#pause")
        page.wait_for_timeout(150)
        held = page.evaluate(DRAWN)
        page.wait_for_timeout(400)
        assert page.evaluate(DRAWN)["t1"] == held["t1"]
        page.click("#pause")
        box = page.locator("#scope canvas").first.bounding_box()
        y = box["y"] + box["height"] / 2
        page.mouse.move(box["x"] + box["width"] * 0.5, y)
        page.mouse.down()
        page.mouse.move(box["x"] + box["width"] * 0.7, y, steps=4)
        page.mouse.up()
        page.wait_for_function("window.maglab.scope.zoom !== null", timeout=5000)
        zoomed = page.evaluate("window.maglab.scope.zoom")
        assert 0 < zoomed[1] - zoomed[0] < 0.3 * 10  # a fifth of the 10 s window, about
        page.mouse.dblclick(box["x"] + box["width"] * 0.6, y)
        page.wait_for_function("window.maglab.scope.zoom === null", timeout=5000)
        hello = page.evaluate("window.maglab.hello")
        assert hello["tunable"] == ["kp", "ki", "kd"]
        # a gain edited in the page
        kp = page.evaluate("Number(document.getElementById('gain-kp').value)") or None
        new_kp = -1.05 * abs(kp) if kp else -150.0
        page.fill("#gain-kp", str(new_kp))
        rid_before = page.evaluate("window.maglab.reqId")
        page.click("#apply-gains")
        applied = _reply(page, rid_before + 1)
        assert applied["ok"], applied
        k_applied = applied["k"]
        # a refused request shows its reason, the run goes on
        page.fill("#gain-kp", "1e999")  # Infinity: not a finite number
        page.click("#apply-gains")
        refused = _reply(page, rid_before + 2)
        assert not refused["ok"]
        assert "refused" in page.inner_text("#message")
        assert "number" in page.inner_text("#message")
        samples = page.evaluate("window.maglab.samples")
        page.wait_for_function(f"window.maglab.samples > {samples + 50}", timeout=20000)
        shot = tmp_path / "scope.png"
        page.screenshot(path=str(shot))
        assert non_blank(shot)
        # how long a press waits for the page's main thread while it streams (the e-stop's
        # first hop): presses on the status line at times unrelated to the page's frames (the
        # mouse directly, not page.click, which waits for an animation frame), timed from the
        # input event to its handler
        page.evaluate("window.probe = []; document.getElementById('status').addEventListener("
                      "'pointerdown', (e) => window.probe.push(performance.now() - e.timeStamp))")
        for pause in (0.05, 0.13, 0.29, 0.07, 0.41, 0.19, 0.11, 0.23):
            press(page, "#status")
            time.sleep(pause)
        probe = sorted(page.evaluate("window.probe"))
        # the emergency stop: the run trips with reason operator
        press(page, "#estop")
        page.wait_for_function("window.maglab.estop && window.maglab.estop.reply", timeout=20000)
        estop = page.evaluate("window.maglab.estop")
        assert estop["reply"]["ok"], estop["reply"]
        page.wait_for_function("window.maglab.estopHops() !== null", timeout=20000)
        trip = page.evaluate("window.maglab.trip")
        assert trip["reason"] == "operator" and trip["k"] == estop["reply"]["k"]
        page.wait_for_function("window.maglab.ended !== null", timeout=20000)
        assert page.evaluate("window.maglab.ended") == "tripped"
        hops = page.evaluate("window.maglab.estopHops()")
        draw = page.evaluate("window.maglab.draw")
        print("emergency stop, ms (wall clock: time.time() / Date.now()): "
              + ", ".join(f"{k} {v:.1f}" for k, v in hops.items())
              + f"; page draws {draw['n']}, mean {draw['totalMs'] / max(draw['n'], 1):.1f} ms, "
              f"max {draw['maxMs']:.1f} ms; {len(probe)} presses while streaming, input event "
              f"-> handler median {probe[len(probe) // 2]:.1f} ms, max {probe[-1]:.1f} ms")
        page.wait_for_selector("#runs td.run-status:text('tripped')", timeout=20000)
        page.wait_for_selector("#runs a:text-matches('\\.mat$')", timeout=30000)
        links = page.eval_on_selector_all("#runs a", "els => els.map(e => e.textContent)")
    assert any(x.endswith(".mat") for x in links) and "report" in links
    sidecar = next(p for p in (out / "run-1").glob("*.json") if p.name != "run.json")
    side = json.loads(sidecar.read_text())
    assert side["status"] == "tripped" and side["trip"]["reason"] == "operator"
    change = [e for e in side["tuning"] if e.get("kind") == "controller"]
    assert change and change[0]["k"] == k_applied
    assert change[0]["gains"]["kp"] == pytest.approx(new_kp)
    # the recording's trip is the one the page was told of: the sample the loop commanded
    # the safe value at, after the tuning change, at its wall-clock time; the hops in order
    # (1 ms: Date.now()'s resolution) and the whole within a bound no loaded machine reaches
    # unless the stop was lost (the figures are printed above, not asserted)
    rec = side["trip"]
    assert rec["k"] == trip["k"] > k_applied and rec["wall"] == trip["wall"]
    assert all(v >= -1.0 for v in hops.values()), hops
    assert hops["click -> safe value"] < 10_000
