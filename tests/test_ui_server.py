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
