"""The Starlette app of the live scope and tuning page, and :func:`serve` on uvicorn.

Routes (every one behind the access token when the server listens beyond loopback):

========================  =========================================================
``GET /``                 the page (``static/index.html``)
``GET /assets/{name}``    the page's scripts (``app.js``; ``strips.js``, its own strip
                          charts on ``<canvas>``) and style (no CDN: the page works offline)
``GET /api/state``        the run being shown, its ``hello``, the runs, the defaults
``GET /runs/{id}/{file}`` a recorded file of a run (``.mat``, ``.csv``, ``.npz``, ``.json``)
``GET /runs/{id}/report`` the run's HTML report (written on first request)
``WS  /ws``               telemetry batches to the page; the page's requests to the loop
========================  =========================================================

The hub (:class:`Hub`) holds two :class:`~maglab.ui.control_client.ControlClient`
connections to the running loop: one for the telemetry, and one that carries only the
page's requests, their replies and the loop's events, so that an emergency stop and its trip
never queue behind telemetry. The telemetry: the loop's ring of samples is in shared memory
(``subscribe`` with ``format: shared``, :mod:`maglab.rig.shared_ring`); this process maps it
read-only and ``FRAME_RATE`` times a second cuts the new samples at ``decimation`` (about one
per 10 ms by default, some 1000 points in the default 10 s window, the chart's width in
pixels) into one block of float64 in base64 for the pages, so the loop's process does no
work at all for the page (``stream``: ``shared``). Where the memory cannot be mapped (another
user, another PID namespace, a loop process that is not dumpable) the endpoint cuts the same
blocks itself (``format: block``; ``stream``: ``socket``). Each block goes to every page as
it is (the page decodes it into its ring buffers); a page that has not taken
``PageOutbox.BACKLOG`` blocks loses the oldest (counted in ``dropped``), so neither the loop
nor the server ever waits for a browser (:class:`PageOutbox`; events, replies and the end
are never dropped).

Each page's requests are carried out concurrently (a redesign that takes seconds does
not hold up the next request); an ``estop`` is forwarded at once, as it is read. Its reply and
the trip event carry wall-clock stamps (CLOCK_REALTIME seconds, ``time.time()``):
``server_rx`` (this server read it), ``request_wall`` (the endpoint read it), ``wall`` (the
loop commanded the safe value) and, on the trip event, ``page_server_wall`` (it reached this
server), for the page to time each hop.

Requests from the page (JSON objects with ``op``): ``start`` (``maglab ui`` only; the run's
settings), ``stop`` (safe stop, status ``interrupted``), ``estop`` (the emergency stop: the
loop trips with reason ``operator``), ``set_reference`` (``value`` [m] or ``name`` of a
reference signal), ``set_gains`` (``gains``: name -> number), ``redesign`` (``overrides``:
design weights, poles, horizon), ``load_controller`` (``name`` or ``path``). Numbers must be
finite; the loop validates the rest and its one-line refusal is shown on the page.
"""

from __future__ import annotations

import asyncio
import base64
import contextlib
import functools
import hmac
import ipaddress
import json
import math
import os
import secrets
import socket
import time
from collections import deque
from importlib import resources

from maglab.errors import MaglabError, ParameterError
from maglab.ui.control_client import ControlClient, ControlError
from maglab.ui.runs import RunManager

__all__ = ["FRAME_RATE", "Hub", "create_app", "is_loopback", "serve"]

#: Telemetry blocks per second from the loop to each page (the page draws one frame per block).
FRAME_RATE = 50.0
#: The stream's time between two samples [s] when ``decimation`` is not given: ~1000 points
#: in the page's default 10 s window, about its charts' width in pixels.
SAMPLE_SPACING = 0.01
#: Requests a page may send (anything else is refused with the list).
PAGE_OPS = ("start", "stop", "estop", "set_reference", "set_gains", "redesign",
            "load_controller")


def is_loopback(host: str) -> bool:
    """Whether ``host`` is a loopback address or ``localhost``."""
    if host in ("localhost", ""):
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


def _finite(value, where: str):
    """Refuse non-finite numbers (and booleans posing as numbers) anywhere in ``value``."""
    if isinstance(value, bool):
        raise ParameterError(f"{where}: expected a number, got {value!r}")
    if isinstance(value, int | float):
        if not math.isfinite(value):
            raise ParameterError(f"{where}: {value!r} is not a finite number")
        return value
    if isinstance(value, list):
        return [_finite(v, f"{where}[{i}]") for i, v in enumerate(value)]
    if isinstance(value, dict):
        return {str(k): _finite(v, f"{where}.{k}") for k, v in value.items()}
    if isinstance(value, str):
        return value
    if value is None:
        return None
    raise ParameterError(f"{where}: unsupported value {value!r}")


def check_page_request(msg) -> dict:
    """The page's request, checked: an object with a known ``op`` and finite numbers."""
    if not isinstance(msg, dict):
        raise ParameterError("a request must be a JSON object with an 'op'")
    op = msg.get("op")
    if op not in PAGE_OPS:
        raise ParameterError(f"unknown request {op!r}; allowed: {', '.join(PAGE_OPS)}")
    fields = {k: _finite(v, k) for k, v in msg.items() if k not in ("op", "id")}
    if op == "set_gains":
        gains = fields.get("gains")
        if not isinstance(gains, dict) or not gains:
            raise ParameterError("set_gains: needs 'gains', an object of name -> number")
        for k, v in gains.items():
            if not isinstance(v, int | float | list):
                raise ParameterError(f"set_gains: gain {k!r} must be a number, got {v!r}")
    if op == "set_reference" and not (isinstance(fields.get("value"), int | float | str)
                                      or isinstance(fields.get("name"), str)):
        raise ParameterError("set_reference: needs 'value' (a position, m or '12mm') or "
                             "'name' (a reference signal)")
    if op == "redesign" and not isinstance(fields.get("overrides"), dict):
        raise ParameterError("redesign: needs 'overrides', an object of design options")
    return {"op": op, **fields}


class Hub:
    """The link between the pages and the loop being shown."""

    def __init__(self, manager: RunManager, *, decimation: int | None = None,
                 launch: bool = True) -> None:
        self.manager = manager
        self.decimation = None if decimation is None else int(decimation)
        self.stream_decimation: int | None = None  # the run's (decimation, or from its period)
        self.launch = launch  # pages may start runs (maglab ui) or not (rig run --ui)
        self.client: ControlClient | None = None  # telemetry
        self.commands: ControlClient | None = None  # requests, replies, events
        self.run_id: str | None = None
        self.hello: dict | None = None
        self.last_status: dict = {}
        self.pages: dict[int, PageOutbox] = {}
        self.events: list[dict] = []
        self._tasks: set = set()  # the design refreshes running (held until done)
        self.samples_seen = 0
        self.stream = ""  # "shared" (the ring mapped here) or "socket (why)": see the module
        self._ring: tuple | None = None  # (RingReader, pick, scale, decimation)
        self._pump: asyncio.Task | None = None
        self._connect_lock = asyncio.Lock()

    # ------------------------------------------------------------------ loop side
    async def attach(self, run_id: str, *, timeout: float = 30.0) -> dict:
        """Connect to a run's control endpoint, subscribe, and tell the pages."""
        async with self._connect_lock:
            await self._close_clients()
            info = self.manager.get(run_id)
            commands = ControlClient(  # its run's id: an end before attach() returns counts
                info.control, on_message=functools.partial(self._on_loop_event, run_id))
            client = ControlClient(info.control, on_message=self._on_telemetry)
            try:
                hello = await commands.connect(timeout=timeout)
                await client.connect(timeout=timeout)
                period = float(hello.get("period") or SAMPLE_SPACING)
                decimation = self.decimation or max(1, round(SAMPLE_SPACING / period))
                await self._subscribe(client, decimation)
            except ControlError:
                await client.close()
                await commands.close()
                raise
            self.client, self.commands, self.run_id, self.hello = client, commands, run_id, hello
            self.stream_decimation = decimation
            self.events = []
            if commands.closed.is_set():  # the run ended meanwhile: its last samples now
                await self._stop_pump(last=True)
            elif self._ring is not None:
                self._pump = asyncio.create_task(self._pump_ring())
            await self.broadcast({"type": "hello", "run": info.as_dict(), "hello": hello,
                                  "decimation": decimation, "stream": self.stream})
            return hello

    async def _subscribe(self, client: ControlClient, decimation: int) -> None:
        """The loop's shared ring when this process may map it, else blocks cut by the
        endpoint (module docstring)."""
        from maglab.rig.shared_ring import RingReader  # the rig package: imported when used

        try:
            reply = await client.request("subscribe", decimation=decimation, format="shared")
            reader = RingReader.open(reply["ring"])
        except (ControlError, OSError, ValueError, KeyError, TypeError) as exc:
            self.stream = f"socket ({' '.join(str(exc).split())})"
            await client.request("subscribe", decimation=decimation, format="block",
                                 every=1.0 / FRAME_RATE)
            return
        ring = reply["ring"]
        self._ring = (reader, ring["pick"], ring["scale"], decimation)
        self.stream = "shared"

    async def _pump_ring(self) -> None:
        """``FRAME_RATE`` times a second: the ring's new samples to the pages (one block)."""
        while True:
            await asyncio.sleep(1.0 / FRAME_RATE)
            await self._read_ring()

    async def _read_ring(self) -> None:
        from maglab.rig.shared_ring import telemetry_rows

        if self._ring is None:
            return
        reader, pick, scale, decimation = self._ring
        data = telemetry_rows(reader.poll(), pick, scale, decimation)
        if len(data):
            self.samples_seen += len(data)
            await self.broadcast({"type": "telemetry", "run": self.run_id, "n": len(data),
                                  "width": len(pick), "dropped": reader.dropped,
                                  "f64": base64.b64encode(data.tobytes()).decode()})

    async def _stop_pump(self, *, last: bool) -> None:
        """Stop reading the ring (``last``: after its newest samples, at the run's end)."""
        if self._pump is not None:
            self._pump.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._pump
            self._pump = None
        if self._ring is not None:
            if last:
                await self._read_ring()
            self._ring[0].close()
            self._ring = None

    async def _attach_started(self, info, *, timeout: float = 600.0) -> None:
        """Attach to a run the page started once its endpoint answers; tell the pages when
        its process ends before that."""
        loop = asyncio.get_running_loop()
        deadline = loop.time() + timeout
        while loop.time() < deadline:
            if info.process is not None and info.process.poll() is not None:
                await asyncio.sleep(0.5)  # let the waiting thread collect its result
                await self.broadcast({"type": "event", "kind": "run-failed",
                                      "run": info.run_id, "status": info.status,
                                      "detail": info.log[-500:]})
                await self.broadcast({"type": "runs", "runs": self.runs()})
                return
            try:
                await self.attach(info.run_id, timeout=1.0)
                return
            except ControlError:
                await asyncio.sleep(0.2)

    async def _close_clients(self) -> None:
        await self._stop_pump(last=False)
        for c in (self.client, self.commands):
            if c is not None:
                await c.close()

    async def _on_telemetry(self, msg: dict) -> None:
        """The telemetry connection: blocks only (its copies of the events are ignored),
        passed on to the pages as they come (``n`` rows of ``width`` telemetry columns,
        row-major float64, base64 in ``f64``)."""
        if msg.get("op") == "telemetry-block":
            self.samples_seen += int(msg["n"])
            await self.broadcast({"type": "telemetry", "run": self.run_id, "n": msg["n"],
                                  "width": msg["width"], "dropped": msg.get("dropped", 0),
                                  "f64": msg["f64"]})

    async def _on_loop_event(self, run_id: str, msg: dict) -> None:
        """The command connection: the loop's events and its end, to every page at once."""
        kind = msg.get("op")
        if kind in ("event", "end"):
            if kind == "event" and msg.get("kind") == "trip":
                msg = {**msg, "page_server_wall": time.time()}
            self.events.append(msg)
            if kind == "end":  # the run's last samples first
                await self._stop_pump(last=True)
                self.manager.mark_ended(run_id, str(msg.get("status", "ended")))
            await self.broadcast({"type": kind, **{k: v for k, v in msg.items() if k != "op"}})
            if msg.get("kind") == "tuning" and "controller" in (msg.get("detail") or {}):
                # another design runs (a load_controller from any client): its own request,
                # not this reader's (the reader delivers the answer)
                self._tasks.add(task := asyncio.create_task(self._refresh_design(run_id)))
                task.add_done_callback(self._tasks.discard)

    async def _refresh_design(self, run_id: str) -> None:
        """After a change of controller: the running design's name and the gains it takes
        (the loop's ``hello`` again) to every page, as a ``design`` frame: the page rebuilds
        its gains panel from it (the first ``hello`` was the run's first design's)."""
        commands = self.commands
        if commands is None or run_id != self.run_id:
            return
        try:
            hello = await commands.request("hello")
        except ControlError:  # the run ended meanwhile
            return
        design = {"controller": hello.get("controller"), "tunable": hello.get("tunable", [])}
        if self.hello is not None:
            self.hello = {**self.hello, **design}
        await self.broadcast({"type": "design", "run": run_id, **design})

    # ------------------------------------------------------------------ page side
    async def broadcast(self, frame: dict) -> None:
        """Send ``frame`` to every page: telemetry is dropped oldest first beyond the page's
        backlog, every other message (events, the end, hello, runs) is kept."""
        text = json.dumps(frame, allow_nan=False, default=str)
        for page in list(self.pages.values()):
            page.put(text, droppable=frame.get("type") == "telemetry")

    async def handle(self, msg: dict) -> dict:
        """Carry out one page request; returns the reply fields (``ok`` and more)."""
        req = check_page_request(msg)
        op = req.pop("op")
        if op == "start":
            if not self.launch:
                raise ParameterError("this page shows a run started by 'maglab rig run'; "
                                     "start another run there")
            settings = {k: req[k] for k in RunManager.SETTINGS if k in req}
            info = self.manager.start(**settings)
            await self.broadcast({"type": "runs", "runs": self.runs()})
            # the run's process may take a while to start (compiling its kernels): attach in
            # the background, for as long as the process lives
            asyncio.create_task(self._attach_started(info))
            return {"ok": True, "run": info.as_dict()}
        if self.commands is None or self.commands.closed.is_set():
            raise ParameterError("no run is going; start one first")
        if op == "estop":
            reply = await self.commands.request("estop", timeout=2.0)
        else:
            reply = await self.commands.request(op, timeout=30.0, **req)  # a redesign builds
        return {"ok": True, **{k: v for k, v in reply.items() if k not in ("id", "op", "ok")}}

    def runs(self) -> list[dict]:
        return [r.as_dict() for r in self.manager.runs.values()]

    def state(self) -> dict:
        return {"run": self.run_id, "hello": self.hello, "runs": self.runs(),
                "defaults": self.manager.defaults, "launch": self.launch,
                "events": self.events[-50:], "frame_rate": FRAME_RATE,
                "decimation": self.stream_decimation, "stream": self.stream}


class PageOutbox:
    """What one page has still to receive: every control message in order, and at most the
    newest ``BACKLOG`` telemetry blocks (older ones are dropped, counted in ``dropped``: the
    page never slows anything)."""

    #: Telemetry blocks a page may have pending (a second of them at ``FRAME_RATE``).
    BACKLOG = int(FRAME_RATE)

    def __init__(self) -> None:
        self.messages: list[str] = []
        self.telemetry: deque[str] = deque()
        self.dropped = 0
        self.wake = asyncio.Event()

    def put(self, text: str, *, droppable: bool) -> None:
        if droppable:
            if len(self.telemetry) >= self.BACKLOG:
                self.telemetry.popleft()
                self.dropped += 1
            self.telemetry.append(text)
        else:
            self.messages.append(text)
        self.wake.set()

    async def take(self) -> list[str]:
        """The messages to send now (control messages first), waiting until there is one."""
        await self.wake.wait()
        self.wake.clear()
        out, self.messages = self.messages, []
        out.extend(self.telemetry)
        self.telemetry.clear()
        return out


def _asset(name: str) -> bytes:
    return (resources.files("maglab.ui") / "static" / name).read_bytes()


def create_app(manager: RunManager, *, token: str | None = None, decimation: int | None = None,
               launch: bool = True, attach_run: str | None = None):
    """The Starlette app. ``token``: required on every request and websocket when given
    (query ``?token=`` or header ``X-Maglab-Token``); ``attach_run``: a run id of
    ``manager`` to show at once (``rig run --ui``); ``decimation``: the stream keeps every
    this many samples (default: one per ``SAMPLE_SPACING`` of the run's period)."""
    from starlette.applications import Starlette
    from starlette.responses import FileResponse, HTMLResponse, JSONResponse, Response
    from starlette.routing import Route, WebSocketRoute
    from starlette.websockets import WebSocket, WebSocketDisconnect

    hub = Hub(manager, decimation=decimation, launch=launch)
    assets = {"app.js": ("application/javascript", _asset("app.js")),
              "strips.js": ("application/javascript", _asset("strips.js")),
              "app.css": ("text/css", _asset("app.css"))}

    def allowed(conn) -> bool:
        if token is None:
            return True
        given = (conn.query_params.get("token") or conn.headers.get("x-maglab-token")
                 or conn.cookies.get("maglab_token") or "")
        return hmac.compare_digest(given.encode(), token.encode())

    def refuse() -> Response:
        return JSONResponse({"ok": False, "error": "missing or wrong access token"},
                            status_code=403)

    async def page(request):
        if not allowed(request):
            return refuse()
        response = HTMLResponse(_asset("index.html").decode("utf-8"))
        if token is not None:  # the page's own assets and websocket carry it as a cookie
            response.set_cookie("maglab_token", token, httponly=True, samesite="strict")
        return response

    async def asset(request):
        if not allowed(request):
            return refuse()
        name = request.path_params["name"]
        if name not in assets:
            return JSONResponse({"ok": False, "error": f"no asset {name}"}, status_code=404)
        media, body = assets[name]
        return Response(body, media_type=media, headers={"Cache-Control": "max-age=3600"})

    async def state(request):
        if not allowed(request):
            return refuse()
        return JSONResponse(json.loads(json.dumps(hub.state(), default=str)))

    async def run_file(request):
        if not allowed(request):
            return refuse()
        try:
            path = manager.file(request.path_params["run_id"], request.path_params["name"])
        except MaglabError as exc:
            return JSONResponse({"ok": False, "error": str(exc)}, status_code=404)
        return FileResponse(path, filename=path.name)

    async def run_report(request):
        if not allowed(request):
            return refuse()
        from maglab.ui.run_report import write_run_report

        try:
            info = manager.get(request.path_params["run_id"])
            path = await asyncio.to_thread(write_run_report, info.folder)
        except (MaglabError, OSError) as exc:
            return JSONResponse({"ok": False, "error": str(exc)}, status_code=404)
        return FileResponse(path, media_type="text/html")

    async def ws_endpoint(ws: WebSocket):
        if not allowed(ws):
            await ws.close(code=4403)
            return
        await ws.accept()
        outbox = PageOutbox()
        key = id(ws)
        hub.pages[key] = outbox
        await ws.send_text(json.dumps({"type": "state", **hub.state()}, default=str))

        async def sender():
            while True:
                for text in await outbox.take():
                    await ws.send_text(text)

        async def carry_out(msg, rid, received):
            try:
                reply = await hub.handle(msg)
            except (MaglabError, ValueError) as exc:
                reply = {"ok": False, "error": " ".join(str(exc).split())}
            if isinstance(msg, dict) and msg.get("op") == "estop":
                reply["server_rx"] = received
            outbox.put(json.dumps({"type": "reply", "id": rid, **reply}, default=str),
                       droppable=False)

        send_task = asyncio.create_task(sender())
        tasks: set[asyncio.Task] = set()
        try:
            while True:
                raw = await ws.receive_text()
                received = time.time()
                try:
                    msg = json.loads(raw)
                except ValueError as exc:
                    msg = exc
                rid = msg.get("id") if isinstance(msg, dict) else None
                if isinstance(msg, Exception):
                    outbox.put(json.dumps({"type": "reply", "id": None, "ok": False,
                                           "error": f"not JSON: {msg}"}), droppable=False)
                    continue
                # each request on its own: the next one (an estop) is read at once
                task = asyncio.create_task(carry_out(msg, rid, received))
                tasks.add(task)
                task.add_done_callback(tasks.discard)
        except WebSocketDisconnect:
            pass
        finally:
            hub.pages.pop(key, None)
            send_task.cancel()

    @contextlib.asynccontextmanager
    async def lifespan(_app):
        if attach_run is not None:
            asyncio.create_task(_attach_quietly())
        yield
        await hub._close_clients()

    async def _attach_quietly():
        with contextlib.suppress(ControlError):
            await hub.attach(attach_run)

    app = Starlette(routes=[
        Route("/", page), Route("/assets/{name}", asset), Route("/api/state", state),
        Route("/runs/{run_id}/report", run_report),
        Route("/runs/{run_id}/{name}", run_file),
        WebSocketRoute("/ws", ws_endpoint),
    ], lifespan=lifespan)
    app.state.hub = hub
    return app


def bind_socket(host: str, port: int) -> socket.socket:
    """A listening TCP socket on ``host:port`` (``port`` 0: any free port)."""
    family = socket.AF_INET6 if ":" in host.strip("[]") else socket.AF_INET
    sock = socket.socket(family, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        sock.bind((host.strip("[]"), int(port)))
    except OSError as exc:
        sock.close()
        raise ParameterError(f"cannot listen on {host}:{port} ({exc.strerror or exc})") \
            from None
    sock.listen(64)
    sock.set_inheritable(True)
    return sock


def leave_the_loops_core() -> set[int]:
    """Run this process on the cores the loop does not take (the last one allowed, as
    :func:`maglab.rig.realtime.loop_cpu`), when there are others: the page's work (the
    server, the ring's copies, the websockets) never competes there with the loop and the
    rig's I/O. Returns the cores it had before (a run it starts gets them back)."""
    try:
        allowed = os.sched_getaffinity(0)
    except (AttributeError, OSError):
        return set()
    if len(allowed) > 1:  # every thread it has (numpy's, the parent watch), later ones inherit
        try:
            threads = [int(t) for t in os.listdir("/proc/self/task")]
        except OSError:
            threads = [0]
        for tid in threads:
            with contextlib.suppress(OSError):
                os.sched_setaffinity(tid, allowed - {max(allowed)})
    return set(allowed)


def serve(manager: RunManager, *, host: str = "127.0.0.1", port: int = 0,
          launch: bool = True, attach_run: str | None = None, decimation: int | None = None,
          announce=print) -> None:
    """Serve the page until interrupted; ``announce`` gets the page's URL first of all.

    Beyond loopback a random access token is required (printed in the URL). The server
    leaves the loop's core (:func:`leave_the_loops_core`)."""
    import uvicorn

    leave_the_loops_core()  # the runs it starts get every core back (RunManager.start)
    token = None if is_loopback(host) else secrets.token_urlsafe(18)
    sock = bind_socket(host, port)
    actual = sock.getsockname()[1]
    shown = f"[{host}]" if ":" in host else host
    url = f"http://{shown}:{actual}/" + (f"?token={token}" if token else "")
    app = create_app(manager, token=token, decimation=decimation, launch=launch,
                     attach_run=attach_run)
    announce(url)
    config = uvicorn.Config(app, log_level="warning", lifespan="on", ws="websockets-sansio")
    server = uvicorn.Server(config)
    try:
        asyncio.run(server.serve(sockets=[sock]))
    finally:
        manager.stop_all()
        sock.close()
        time.sleep(0)
