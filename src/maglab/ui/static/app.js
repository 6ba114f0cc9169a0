// maglab live scope: telemetry blocks from the server's websocket (float64 rows, base64) kept
// in the strip charts' ring buffers (strips.js, the page's own <canvas> charts) and drawn on
// the next animation frame after each block; requests to the loop (start, stop, emergency
// stop, reference, gains, redesign). State is on window.maglab so that tests (and curious
// users) can read what the page received and drew.
(function () {
  "use strict";
  const params = new URLSearchParams(location.search);
  const token = params.get("token");
  const q = token ? "?token=" + encodeURIComponent(token) : "";
  const MAX_SECONDS = 60;  // kept for the zoom and the longest window
  const S = {
    hello: null, run: null, launch: true, paused: false, windowS: 10, decimation: 10,
    scope: null, lastT: null, blocks: 0, view: null, interacted: false, frameTimes: [],
    estop: null, draw: { n: 0, totalMs: 0, maxMs: 0 }, dirty: false, frames: 0, samples: 0, status: "idle", trip: null, ended: null,
    replies: [], events: [], runs: [], reqId: 0, connected: false,
  };
  window.maglab = S;
  const $ = (id) => document.getElementById(id);
  let ws = null;

  function message(text, kind) {
    const el = $("message");
    el.textContent = text;
    el.className = "message " + (kind || "info");
  }

  function send(op, fields) {
    if (!ws || ws.readyState !== 1) { message("not connected to the server", "error"); return; }
    const id = ++S.reqId;
    ws.send(JSON.stringify(Object.assign({ op: op, id: id }, fields || {})));
    return id;
  }

  function signalNames(direction) {
    const sig = (S.hello && S.hello.signals) || [];
    return sig.filter((s) => s.direction === direction || s.direction === (direction === "measurement" ? 0 : 1))
      .map((s) => s.name + (s.unit ? " [" + s.unit + "]" : ""));
  }

  // The strips of a run, from its hello (the stream's columns, the signal table): position
  // (reference, measured, estimated) [mm], the other measurements (coil current), the
  // commands, the other estimates.
  const COLORS = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b", "#17becf", "#e377c2"];
  function buildScope(hello, decimation) {
    const columns = hello.columns || [];
    const units = {};
    for (const s of hello.signals || []) units[s.name] = s.unit || "";
    const pick = (prefix) => columns.filter((c) => c.startsWith(prefix));
    const meas = pick("y."), cmds = pick("u."), est = pick("x_hat.");
    const label = (c) => c.slice(c.indexOf(".") + 1);
    const unit = (cs) => { const u = [...new Set(cs.map((c) => units[label(c)]).filter(Boolean))]; return u.length ? " [" + u.join(", ") + "]" : ""; };
    const position = [{ name: "reference", column: "r", scale: 1e3, color: "#000", dash: [6, 4] }];
    if (meas.length) position.push({ name: "measured " + label(meas[0]), column: meas[0], scale: 1e3, color: COLORS[0] });
    if (est.length) position.push({ name: "estimated " + label(est[0]), column: est[0], scale: 1e3, color: COLORS[1] });
    const strips = [{ title: "position [mm]", height: 0.37, series: position }];
    const series = (cs, at) => cs.map((c, i) => ({ name: label(c), column: c, scale: 1, color: COLORS[(at + i) % COLORS.length] }));
    if (meas.length > 1) strips.push({ title: "measured" + unit(meas.slice(1)), height: 0.2, series: series(meas.slice(1), 2) });
    if (cmds.length) strips.push({ title: "command" + unit(cmds), height: 0.2, series: series(cmds, 4) });
    if (est.length > 1) strips.push({ title: "estimates", height: 0.23, series: series(est.slice(1), 5).map((s) => Object.assign(s, { name: "x_hat " + s.name })) });
    const period = hello.period || 1e-3;
    const capacity = Math.ceil(MAX_SECONDS / (period * Math.max(1, decimation || 1))) + 2048;
    const scope = new Scope($("scope"), { capacity: capacity, strips: strips });
    scope.setColumns(columns);
    scope.onchange = () => { S.dirty = true; S.interacted = true; schedule(); };
    return scope;
  }

  function resetData() {
    S.samples = 0; S.lastT = null;
    S.trip = null; S.ended = null; S.dirty = true;
    schedule();
    S.scope = S.hello ? buildScope(S.hello, S.decimation) : null;
  }

  function buildGains(tunable) {
    const box = $("gains");
    box.innerHTML = "";
    let names = [], values = {};
    if (Array.isArray(tunable)) names = tunable;
    else if (tunable && typeof tunable === "object") { names = Object.keys(tunable); values = tunable; }
    for (const name of names) {
      const label = document.createElement("label");
      label.textContent = name + " ";
      const input = document.createElement("input");
      input.id = "gain-" + name; input.dataset.gain = name; input.size = 9;
      const v = values[name];
      if (typeof v === "number") input.value = String(v);
      else if (Array.isArray(v)) input.value = JSON.stringify(v);
      label.appendChild(input);
      box.appendChild(label);
    }
    if (!names.length) box.textContent = "(the design has no named parameters)";
  }

  function setStatus() {
    const el = $("status");
    const last = S.lastT;
    let text = (S.run ? S.run + ": " : "") + S.status;
    if (last !== null) text += "  t = " + last.toFixed(3) + " s";
    if (S.trip) text += "  trip: " + (S.trip.reason || JSON.stringify(S.trip));
    if (S.hello && S.hello.rig && S.hello.rig.name) text += "  rig " + S.hello.rig.name;
    el.textContent = text;
    el.className = "status " + S.status;
  }

  // A block: n rows of `width` telemetry columns (the hello's), float64 little-endian,
  // row-major, base64.
  function decodeRows(b64) {
    const text = atob(b64), bytes = new Uint8Array(text.length);
    for (let i = 0; i < text.length; i++) bytes[i] = text.charCodeAt(i);
    return new Float64Array(bytes.buffer);
  }

  function onTelemetry(f) {
    if (!S.scope) return;
    const rows = decodeRows(f.f64);
    S.scope.push(rows, f.n, f.width);
    S.samples += f.n; S.blocks++;
    S.lastT = S.scope.lastTime();
    S.dirty = true;
    if (S.status === "idle" || S.status === "connected") S.status = "running";
    // the status line's time: with the chart's frame, or four times a second while paused
    if (!S.paused) { S.statusDirty = true; schedule(); }
    else if (!statusTimer) statusTimer = setTimeout(() => { statusTimer = null; setStatus(); }, 250);
  }

  function renderRuns(runs) {
    S.runs = runs || [];
    const body = $("runs").querySelector("tbody");
    body.innerHTML = "";
    for (const r of S.runs) {
      const tr = document.createElement("tr");
      tr.dataset.run = r.id;
      const files = (r.files || []).map((name) =>
        '<a href="runs/' + encodeURIComponent(r.id) + "/" + encodeURIComponent(name) + q + '" download>' + name + "</a>").join(" ");
      const report = '<a href="runs/' + encodeURIComponent(r.id) + "/report" + q + '" target="_blank">report</a>';
      const settings = Object.entries(r.settings || {}).map((e) => e[0] + "=" + e[1]).join(", ");
      tr.innerHTML = "<td>" + r.id + "</td><td class=\"run-status\">" + r.status + "</td><td>" + settings +
        "</td><td>" + files + (r.status !== "running" ? " " + report : "") + "</td>";
      body.appendChild(tr);
    }
  }

  async function refreshRuns() {
    try {
      const res = await fetch("api/state" + q);
      const st = await res.json();
      renderRuns(st.runs);
    } catch (e) { /* the server went away: the websocket reconnects */ }
  }

  // Each hop of the last emergency stop [ms]: from the page's stamps, the reply's (server_rx:
  // the page server read it, request_wall: the endpoint did, wall: the loop commanded the
  // safe value) and the trip event's page_server_wall; across processes on the wall clock
  // (Date.now() here, time.time() there: CLOCK_REALTIME), inside the page on its own clock.
  S.estopHops = function () {
    const e = S.estop, t = S.trip;
    if (!e || !e.reply || !e.reply.ok || !t || e.shownPerf === null) return null;
    const r = e.reply, queued = e.handlerPerf - e.eventPerf;
    const clickWall = e.handlerWall - queued;
    return {
      "click -> handler": queued,
      "handler -> page server": r.server_rx * 1e3 - e.handlerWall,
      "page server -> endpoint": (r.request_wall - r.server_rx) * 1e3,
      "endpoint -> loop's safe value": (r.wall - r.request_wall) * 1e3,
      "click -> safe value": r.wall * 1e3 - clickWall,
      "safe value -> trip at page server": (t.page_server_wall - r.wall) * 1e3,
      "page server -> page": e.tripWall - t.page_server_wall * 1e3,
      "page -> shown": e.shownPerf - e.tripPerf,
      "click -> shown": e.shownPerf - e.eventPerf,
    };
  };

  function stampTrip() {
    const e = S.estop;
    if (!e || e.tripPerf !== null) return;
    e.tripPerf = performance.now(); e.tripWall = Date.now();
    // the status line is set in this task; the next frame paints it
    requestAnimationFrame(() => setTimeout(() => { e.shownPerf = performance.now(); }, 0));
  }

  function onMessage(ev) {
    const f = JSON.parse(ev.data);
    switch (f.type) {
      case "state":
        S.launch = f.launch;
        $("run-controls").querySelector("#start").disabled = !f.launch;
        if (f.defaults) {
          $("controller").value = f.defaults.controller || "";
          $("estimator").value = f.defaults.estimator || "";
          $("duration").value = f.defaults.duration || "";
        }
        renderRuns(f.runs);
        if (f.decimation) S.decimation = f.decimation;
        if (f.hello) { S.hello = f.hello; S.run = f.run; S.status = "running"; buildGains(f.hello.tunable); resetData(); }
        else S.status = "connected";
        break;
      case "hello":
        S.hello = f.hello; S.run = f.run.id; S.status = "running";
        if (f.decimation) S.decimation = f.decimation;
        resetData();
        buildGains(f.hello.tunable);
        message("showing " + f.run.id, "info");
        break;
      case "telemetry":
        if (f.run === S.run) onTelemetry(f);
        break;
      case "event":
        S.events.push(f);
        if (f.kind === "trip") {
          S.trip = f; S.status = "tripped"; message("tripped: " + (f.reason || ""), "error");
          stampTrip();
        }
        else if (f.kind === "tuning") message("applied at sample " + f.k + ": " + JSON.stringify(f.detail || {}), "info");
        else if (f.kind === "run-failed") { S.status = f.status || "failed"; message("the run ended before its loop answered: " + (f.detail || f.status), "error"); }
        break;
      case "end":
        S.ended = f.status; S.status = f.status;
        if (f.trip && !S.trip) { S.trip = f.trip; stampTrip(); }
        refreshRuns();
        break;
      case "design":  // another controller runs: its gains panel (a load_controller)
        if (f.run === S.run && S.hello) {
          S.hello.controller = f.controller; S.hello.tunable = f.tunable;
          buildGains(f.tunable);
          message("the loop runs " + f.controller, "info");
        }
        break;
      case "runs":
        renderRuns(f.runs);
        break;
      case "reply":
        S.replies.push(f);
        if (S.estop && f.id === S.estop.id) { S.estop.reply = f; S.estop.replyPerf = performance.now(); }
        if (!f.ok) message("refused: " + f.error, "error");
        else if (f.k !== undefined) message("applied from sample " + f.k, "info");
        break;
    }
    if (f.type !== "telemetry") setStatus();
  }

  function connect() {
    const proto = location.protocol === "https:" ? "wss://" : "ws://";
    ws = new WebSocket(proto + location.host + "/ws" + q);
    ws.onopen = () => { S.connected = true; };
    ws.onmessage = onMessage;
    ws.onclose = () => { S.connected = false; setTimeout(connect, 500); };
  }

  // One chart frame per animation frame in which something changed (a block arrived, the
  // window, a zoom, the mouse over a strip), none while paused (except for the zoom and the
  // mouse: a paused chart can still be explored). A draw is a few ms (strips.js); none starts
  // while an input is pending (the emergency stop's press goes first).
  // An animation frame is asked for only when there is something to draw: an idle or paused
  // page asks for none (a perpetual requestAnimationFrame loop cost headless Chromium a fifth
  // of a core with nothing drawn: 33 % of a core paused, 11 % without it).
  const scheduling = navigator.scheduling;
  let framePending = false;
  let statusTimer = null;
  function schedule() {
    if (framePending) return;
    framePending = true;
    requestAnimationFrame(draw);
  }
  function draw() {
    framePending = false;
    if (S.statusDirty) { S.statusDirty = false; setStatus(); }
    if (!S.scope || !S.dirty || (S.paused && !S.interacted)) return;
    if (scheduling && scheduling.isInputPending && scheduling.isInputPending()) { schedule(); return; }
    S.dirty = false; S.interacted = false;
    if (!S.paused || !S.view) {
      const tl = S.lastT === null ? 0 : S.lastT;
      S.view = S.scope.zoom ? S.scope.zoom.slice() : [tl - S.windowS, tl];
    } else if (S.scope.zoom) S.view = S.scope.zoom.slice();
    const stats = S.scope.draw(S.view[0], S.view[1]);
    S.draw.n++; S.draw.totalMs += stats.ms; S.draw.maxMs = Math.max(S.draw.maxMs, stats.ms);
    S.frames++;
    S.frameTimes.push(performance.now());
    if (S.frameTimes.length > 4000) S.frameTimes.splice(0, 2000);
  }

  // Chart frames drawn per second over the last `seconds` (read by the tests and benchmarks).
  S.framesPerSecond = function (seconds) {
    const now = performance.now(), from = now - seconds * 1000;
    return S.frameTimes.filter((t) => t >= from).length / seconds;
  };

  $("start").onclick = () => send("start", {
    controller: $("controller").value || undefined,
    estimator: $("estimator").value || undefined,
    duration: $("duration").value ? Number($("duration").value) : undefined,
    reference: $("reference-kind").value === "constant" ? ($("reference-value").value + "mm") : $("reference-kind").value,
  });
  $("stop").onclick = () => send("stop");
  // The emergency stop acts on the press (pointerdown), not on the release, and on click for
  // the keyboard (Enter, Space); one request per press. S.estop keeps the page's stamps:
  // eventPerf (the input event's time), handlerPerf/handlerWall (its handler ran: the page's
  // clock and Date.now(), the wall clock the servers' time.time() stamps compare with),
  // tripPerf/tripWall (the trip arrived), shownPerf (the frame that painted it).
  function emergencyStop(ev) {
    const now = performance.now();
    if (S.estop && now - S.estop.handlerPerf < 500) return;
    S.estop = { eventPerf: ev.timeStamp, handlerPerf: now, handlerWall: Date.now(), id: null,
      reply: null, replyPerf: null, tripPerf: null, tripWall: null, shownPerf: null };
    S.estop.id = send("estop");
  }
  $("estop").addEventListener("pointerdown", emergencyStop);
  $("estop").addEventListener("click", emergencyStop);
  $("apply-reference").onclick = () => {
    const kind = $("reference-kind").value;
    if (kind === "constant") {
      const mm = Number($("reference-value").value);
      if (!Number.isFinite(mm)) { message("refused: the reference must be a number of mm", "error"); return; }
      send("set_reference", { value: mm * 1e-3 });
    } else send("set_reference", { name: kind });
  };
  $("apply-gains").onclick = () => {
    const gains = {};
    for (const input of document.querySelectorAll("#gains input")) {
      if (input.value === "") continue;
      let v;
      try { v = JSON.parse(input.value); } catch (e) { v = input.value; }
      gains[input.dataset.gain] = v;  // the server refuses what is not a finite number
    }
    send("set_gains", { gains: gains });
  };
  $("apply-redesign").onclick = () => {
    let overrides;
    try { overrides = JSON.parse($("overrides").value || "{}"); }
    catch (e) { message("refused: the redesign options must be a JSON object", "error"); return; }
    send("redesign", { overrides: overrides });
  };
  $("pause").onclick = () => {
    S.paused = !S.paused;
    $("pause").textContent = S.paused ? "Resume" : "Pause";
    S.dirty = true;
    schedule();
  };
  $("window").onchange = () => { S.windowS = Number($("window").value); S.dirty = true; S.interacted = true; S.view = null; schedule(); };
  connect();
  setInterval(refreshRuns, 2000);  // files appear once a run is finalized
})();
