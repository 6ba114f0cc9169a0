"""The page's server without a browser: request checks, the access token, the runs' files.

The server runs for real (uvicorn on 127.0.0.1, a free port, in a thread) and is spoken to
with urllib and the websockets client; no run is started here (see test_ui_browser.py)."""

import asyncio
import json
import threading
import time
import urllib.error
import urllib.request

import pytest

from maglab.errors import ParameterError
from maglab.ui.runs import RunManager
from maglab.ui.server import bind_socket, check_page_request, create_app, is_loopback


@pytest.mark.parametrize("msg, match", [
    ({"op": "launch"}, "unknown request 'launch'"),
    ("stop", "JSON object"),
    ({"op": "set_gains", "gains": {"kp": None}}, "gain 'kp' must be a number"),
    ({"op": "set_gains", "gains": {}}, "needs 'gains'"),
    ({"op": "set_gains", "gains": {"kp": True}}, "expected a number"),
    ({"op": "set_reference"}, "needs 'value'"),
    ({"op": "redesign", "overrides": 3}, "overrides"),
    ({"op": "set_reference", "value": float("inf")}, "not a finite number"),
])
def test_page_requests_are_checked(msg, match):
    with pytest.raises(ParameterError, match=match):
        check_page_request(msg)


def test_good_requests_pass():
    assert check_page_request({"op": "set_gains", "id": 3, "gains": {"kp": -150.0}}) == \
        {"op": "set_gains", "gains": {"kp": -150.0}}
    assert check_page_request({"op": "set_reference", "name": "stairs"})["name"] == "stairs"
    assert check_page_request({"op": "estop"}) == {"op": "estop"}


def test_loopback_detection():
    assert is_loopback("127.0.0.1") and is_loopback("::1") and is_loopback("localhost")
    assert is_loopback("127.0.0.2") and not is_loopback("0.0.0.0")
    assert not is_loopback("192.168.1.4")


def test_run_settings_are_checked(tmp_path):
    with pytest.raises(ParameterError, match="unknown colour"):
        RunManager(tmp_path, defaults={"colour": "red"})
    with pytest.raises(ParameterError, match="duration"):
        RunManager(tmp_path, defaults={"duration": -1})
    with pytest.raises(ParameterError, match="controller must be a name"):
        RunManager(tmp_path, defaults={"controller": "--rig=udp://1.2.3.4:5"})


@pytest.fixture
def served(tmp_path):
    """The app with a token, served on loopback in a thread; yields (base URL, token)."""
    import uvicorn

    manager = RunManager(tmp_path)
    run = manager.attach("127.0.0.1:9", tmp_path / "run")
    (tmp_path / "run").mkdir()
    (tmp_path / "run" / "x.csv").write_text("t,z\n0,0.01\n")
    token = "s3cret-token"
    app = create_app(manager, token=token, launch=False)
    sock = bind_socket("127.0.0.1", 0)
    port = sock.getsockname()[1]
    server = uvicorn.Server(uvicorn.Config(app, log_level="warning", ws="websockets-sansio"))
    thread = threading.Thread(target=lambda: asyncio.run(server.serve(sockets=[sock])),
                              daemon=True)
    thread.start()
    deadline = time.monotonic() + 20
    while not server.started and time.monotonic() < deadline:
        time.sleep(0.02)
    yield f"http://127.0.0.1:{port}", token, run.run_id
    server.should_exit = True
    thread.join(10)
    sock.close()


def _get(url):
    with urllib.request.urlopen(url, timeout=10) as res:
        return res.status, res.read()


def test_token_is_required_everywhere(served):
    base, token, run_id = served
    for path in ("/", "/assets/app.js", "/api/state", f"/runs/{run_id}/x.csv"):
        with pytest.raises(urllib.error.HTTPError) as info:
            _get(base + path)
        assert info.value.code == 403
        status, body = _get(f"{base}{path}?token={token}")
        assert status == 200 and body
    status, body = _get(f"{base}/runs/{run_id}/x.csv?token={token}")
    assert body.startswith(b"t,z")
    # nothing outside the run's folder, whatever the name
    with pytest.raises(urllib.error.HTTPError) as info:
        _get(f"{base}/runs/{run_id}/..%2F..%2Fetc%2Fpasswd?token={token}")
    assert info.value.code == 404
    state = json.loads(_get(f"{base}/api/state?token={token}")[1])
    assert state["launch"] is False and state["runs"][0]["files"] == ["x.csv"]


def test_websocket_needs_the_token_and_refuses_bad_requests(served):
    import websockets

    base, token, _ = served
    ws_url = base.replace("http", "ws") + "/ws"

    async def talk():
        refused = (websockets.exceptions.InvalidStatus, websockets.exceptions.ConnectionClosed)
        with pytest.raises(refused):  # refused without the token
            async with websockets.connect(ws_url, open_timeout=5) as ws:
                await asyncio.wait_for(ws.recv(), 5)
        async with websockets.connect(f"{ws_url}?token={token}", open_timeout=5) as ws:
            first = json.loads(await asyncio.wait_for(ws.recv(), 5))
            assert first["type"] == "state"
            await ws.send(json.dumps({"op": "start", "id": 1}))
            reply = json.loads(await asyncio.wait_for(ws.recv(), 5))
            assert reply == {"type": "reply", "id": 1, "ok": False, "error": reply["error"]}
            assert "started by 'maglab rig run'" in reply["error"]
            await ws.send(json.dumps({"op": "set_gains", "id": 2, "gains": {"kp": None}}))
            reply = json.loads(await asyncio.wait_for(ws.recv(), 5))
            assert not reply["ok"] and "must be a number" in reply["error"]

    asyncio.run(talk())


@pytest.mark.realtime
def test_rig_run_ui_keeps_serving_the_ended_run_until_ctrl_c(tmp_path):
    """``maglab rig run --ui``: after the run the page still serves it (its files, its
    report) until Ctrl-C, which closes it; the exit status stays the run's."""
    import signal
    import subprocess
    import sys

    proc = subprocess.Popen(
        [sys.executable, "-m", "maglab", "rig", "run", "--rig", "virtual:inteco-rig",
         "--duration", "1s", "--reference", "10mm", "--ui", "--json", "--out",
         str(tmp_path / "run")], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        url = proc.stdout.readline().strip()
        assert url.startswith("http://127.0.0.1:"), url
        deadline = time.monotonic() + 120
        while True:
            runs = json.loads(_get(url + "api/state")[1])["runs"]
            if runs and runs[0]["status"] != "running" and "lqi-kf.mat" in runs[0]["files"]:
                break
            assert time.monotonic() < deadline and proc.poll() is None, runs
            time.sleep(0.3)
        assert runs[0]["status"] == "ok"
        assert _get(url + "runs/run-1/lqi-kf.mat")[1][:6] == b"MATLAB"
        status, report = _get(url + "runs/run-1/report")
        assert status == 200 and b"<html" in report.lower()
        assert proc.poll() is None  # the run is over, the page goes on
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0 and json.loads(out)["status"] == "ok"
    assert "keeps serving this run" in err and "page closed" in err
    with pytest.raises(OSError):
        _get(url)


def _loop_state():
    """A real LoopState over an empty ring (no loop): what the control endpoint reads."""
    from types import SimpleNamespace

    from maglab.rig.loop import LoopState
    from maglab.rig.recorder import SampleRing, columns_for

    named = [SimpleNamespace(name=n) for n in ("z", "I1")]
    info = SimpleNamespace(measurements=named, commands=[SimpleNamespace(name="U1")])
    stepper = SimpleNamespace(plant=SimpleNamespace(states=[SimpleNamespace(name=n)
                                                            for n in ("z", "v", "I1")]))
    columns = columns_for(["z", "I1"], ["U1"], ["z", "v", "I1"])
    ring = SampleRing(4096, len(columns))
    state = LoopState(ring=ring, columns=columns, info=info, stepper=stepper,
                      design={"controller": "lqi"}, build_controller=None, period=1e-3)
    return state


def _served_loop(tmp_path, *, shared: bool = True):
    """A control endpoint over :func:`_loop_state` (started; ``shared=False``: as where the
    loop's process has no shared memory) and a run manager attached to it: ``(state, server,
    manager, info)``."""
    from maglab.rig.control import ControlServer

    state = _loop_state()
    state.info.as_dict, state.info.signals = (lambda: {"name": "no rig"}), []  # for hello
    state.stepper.controller = None
    server = ControlServer("127.0.0.1", 0, state)
    if not shared:
        server.shared, server.shared_error = None, "no memfd here"
    server.start()
    manager = RunManager(tmp_path)
    return state, server, manager, manager.attach(server.address, tmp_path)


async def _page_of(manager, info):
    """A hub attached to the run ``info`` with one page's outbox: ``(hub, box)``."""
    from maglab.ui.server import Hub, PageOutbox

    hub = Hub(manager, decimation=5, launch=False)
    box = PageOutbox()
    hub.pages[1] = box
    await hub.attach(info.run_id, timeout=10)
    return hub, box


def test_block_stream_carries_the_same_samples_as_the_lines():
    """``subscribe`` with ``format: block``: the decimated rows as the telemetry columns,
    float64 in base64, equal to the one-line-per-sample format's values; with ``format:
    shared`` (the page's stream) the client reads the same rows from the ring itself."""
    import base64
    import socket

    import numpy as np

    from maglab.rig.control import ControlServer
    from maglab.rig.shared_ring import RingReader, telemetry_rows

    state = _loop_state()
    server = ControlServer("127.0.0.1", 0, state)
    server.start()
    try:
        host, port = server.address.rsplit(":", 1)
        socks = [socket.create_connection((host, int(port)), timeout=10) for _ in range(2)]
        files = [s.makefile("rwb") for s in socks]
        for f, extra in zip(files, ({"format": "block", "every": 0.005}, {}), strict=True):
            f.write((json.dumps({"op": "subscribe", "id": 1, "decimation": 7, **extra})
                     + "\n").encode())
            f.flush()
            reply = json.loads(f.readline())
            assert reply["ok"] and reply["columns"] == state.telemetry_columns()
        bad = files[0]
        bad.write(b'{"op": "subscribe", "id": 2, "format": "block", "every": 0}\n')
        bad.flush()
        refused = json.loads(bad.readline())
        assert not refused["ok"] and "every must be" in refused["error"]
        bad.write(b'{"op": "subscribe", "id": 3, "format": "block", "decimation": 7, '
                  b'"every": 0.005}\n')
        bad.flush()
        assert json.loads(bad.readline())["ok"]
        # the page's route: the ring in shared memory, read here (the endpoint does nothing)
        shared_sock = socket.create_connection((host, int(port)), timeout=10)
        shared = shared_sock.makefile("rwb")
        shared.write(b'{"op": "subscribe", "id": 4, "format": "shared", "decimation": 7}\n')
        shared.flush()
        desc = json.loads(shared.readline())
        assert desc["ok"] and desc["format"] == "shared" and desc["ring"]["count"] == 0
        reader = RingReader.open(desc["ring"])
        # the loop writes 300 samples now (the server reads the ring at its own pace)
        ring = state.ring
        for k in range(300):
            row = ring.row()
            row[:] = np.arange(len(state.columns)) + k
            row[0], row[1] = k, k * 1e-3
            ring.commit()
        want = [k for k in range(300) if k % 7 == 0]
        lines = []
        while len(lines) < len(want):
            msg = json.loads(files[1].readline())
            if msg["op"] == "telemetry":
                lines.append(msg)
        blocks = []
        while sum(len(b) for b in blocks) < len(want):
            msg = json.loads(files[0].readline())
            assert msg["op"] == "telemetry-block"
            width = msg["width"]
            data = np.frombuffer(base64.b64decode(msg["f64"]), "<f8")
            blocks.append(data.reshape(msg["n"], width))
        block = np.concatenate(blocks)
        assert block[:, 0].tolist() == want == [m["k"] for m in lines]
        ring_desc = desc["ring"]
        mine = telemetry_rows(reader.poll(), ring_desc["pick"], ring_desc["scale"], 7)
        assert mine.tolist() == block.tolist() and reader.dropped == 0
        reader.close()
        shared.close()
        shared_sock.close()
        names = state.telemetry_columns()
        for m, row in zip(lines, block, strict=True):
            flat = [m["k"], m["t"], m["r"], *m["y"], *m["u"], *m["x_hat"], m["wake_us"],
                    m["compute_us"], m["rtt_us"]]
            assert row.tolist() == pytest.approx(flat, rel=1e-15), names
        for f in files:
            f.close()
        for s in socks:
            s.close()
    finally:
        server.close()


def test_page_outbox_keeps_control_messages_and_drops_the_oldest_blocks():
    from maglab.ui.server import PageOutbox

    async def fill_and_take():
        box = PageOutbox()
        for i in range(PageOutbox.BACKLOG + 5):
            box.put(f"block {i}", droppable=True)
        box.put("trip", droppable=False)
        return box, await box.take()

    box, out = asyncio.run(fill_and_take())
    assert out[0] == "trip"  # control messages first, never dropped
    assert out[1:] == [f"block {i}" for i in range(5, PageOutbox.BACKLOG + 5)]
    assert box.dropped == 5


@pytest.mark.parametrize("route", ["shared", "socket"])
def test_hub_streams_the_ring_to_a_page_shared_or_through_the_endpoint(tmp_path, route):
    """The page's server takes the loop's samples from the shared ring (``stream: shared``)
    or, where it cannot map it, from the endpoint's blocks (``stream: socket (why)``); the
    page gets the same decimated rows either way, then the end."""
    import base64

    import numpy as np

    state, server, manager, info = _served_loop(tmp_path, shared=route == "shared")

    async def watch():
        hub, box = await _page_of(manager, info)
        assert hub.stream.startswith(route)
        for k in range(200):
            row = state.ring.row()
            row[:] = k
            state.ring.commit()
        rows, ended = [], False
        while not ended:
            for text in await asyncio.wait_for(box.take(), 10):
                frame = json.loads(text)
                if frame["type"] == "telemetry":
                    data = np.frombuffer(base64.b64decode(frame["f64"]), "<f8")
                    rows.extend(data.reshape(frame["n"], frame["width"])[:, 0].tolist())
                if frame["type"] == "end":
                    ended = True
            if len(rows) >= 40 and not state.finished:
                state.status, state.finished = "ok", True
                await asyncio.to_thread(server.close)
        await hub._close_clients()
        return rows

    try:
        rows = asyncio.run(watch())
    finally:
        server.close()
    assert rows == list(range(0, 200, 5))
    assert manager.get(info.run_id).status == "ok"


def test_a_controller_change_sends_the_pages_the_running_design(tmp_path):
    """A controller change the loop reports (a tuning event with a ``controller``, from any
    client's ``load_controller``) makes the page's server ask the loop's ``hello`` again and
    send every page a ``design`` frame: the running controller and the gains it takes, from
    which the page rebuilds its gains panel; a reference change sends none."""
    from maglab.control.pid import PID
    state, server, manager, info = _served_loop(tmp_path)

    async def watch():
        hub, box = await _page_of(manager, info)
        assert hub.hello["controller"] == "lqi" and hub.hello["tunable"] == []
        server.post_event({"op": "event", "kind": "tuning", "k": 5, "t": 0.005,
                           "detail": {"reference": 0.011}})
        state.controller_name = "pid-antiwindup"  # what the loop sets at the swap
        state.stepper.controller = PID.__new__(PID)  # a PID runs: its gains are tunable
        server.post_event({"op": "event", "kind": "tuning", "k": 9, "t": 0.009,
                           "detail": {"controller": "pid-antiwindup"}})
        frames = []
        while not any(f["type"] == "design" for f in frames):
            frames += [json.loads(t) for t in await asyncio.wait_for(box.take(), 10)]
        await hub._close_clients()
        return hub, frames

    try:
        hub, frames = asyncio.run(watch())
    finally:
        server.close()
    designs = [f for f in frames if f["type"] == "design"]
    assert designs == [{"type": "design", "run": info.run_id, "controller": "pid-antiwindup",
                        "tunable": ["kp", "ki", "kd"]}]
    assert hub.hello["controller"] == "pid-antiwindup"
    kinds = [f.get("kind") for f in frames if f["type"] == "event"]
    assert kinds == ["tuning", "tuning"]
