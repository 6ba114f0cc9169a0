// maglab live scope: telemetry from the server's websocket drawn with plotly.js, requests to
// the loop (start, stop, emergency stop, reference, gains, redesign). State is on
// window.maglab so that tests (and curious users) can read what the page received.
(function () {
  "use strict";
  const params = new URLSearchParams(location.search);
  const token = params.get("token");
  const q = token ? "?token=" + encodeURIComponent(token) : "";
  const MAX_SECONDS = 60;
  const S = {
    hello: null, run: null, launch: true, paused: false, windowS: 10,
    k: [], t: [], r: [], y: [], u: [], xhat: [],
    estop: null, draw: { n: 0, totalMs: 0, maxMs: 0 }, dirty: false, frames: 0, samples: 0, status: "idle", trip: null, ended: null,
    replies: [], events: [], runs: [], reqId: 0, connected: false,
  };
  window.maglab = S;
  let nextDraw = 0;  // the earliest time of the next chart draw (see draw)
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

  function resetData() {
    S.k = []; S.t = []; S.r = []; S.y = []; S.u = []; S.xhat = []; S.samples = 0;
    S.trip = null; S.ended = null; S.dirty = true;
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
    const last = S.t.length ? S.t[S.t.length - 1] : null;
    let text = (S.run ? S.run + ": " : "") + S.status;
    if (last !== null) text += "  t = " + last.toFixed(3) + " s";
    if (S.trip) text += "  trip: " + (S.trip.reason || JSON.stringify(S.trip));
    if (S.hello && S.hello.rig && S.hello.rig.name) text += "  rig " + S.hello.rig.name;
    el.textContent = text;
    el.className = "status " + S.status;
  }

  function onTelemetry(f) {
    const n = f.t.length;
    for (let i = 0; i < n; i++) {
      S.k.push(f.k[i]); S.t.push(f.t[i]); S.r.push(f.r[i]);
      S.y.push(f.y[i] || []); S.u.push(f.u[i] || []); S.xhat.push(f.x_hat[i] || []);
    }
    S.samples += n;
    const tl = S.t[S.t.length - 1];
    let cut = 0;
    while (cut < S.t.length && S.t[cut] < tl - MAX_SECONDS) cut++;
    if (cut > 0) for (const key of ["k", "t", "r", "y", "u", "xhat"]) S[key].splice(0, cut);
    S.dirty = true;
    if (S.status === "idle" || S.status === "connected") S.status = "running";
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
    // the status line is set in this task; the next frame paints it, before any draw
    nextDraw = Math.max(nextDraw, e.tripPerf + 100);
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
        if (f.hello) { S.hello = f.hello; S.run = f.run; S.status = "running"; buildGains(f.hello.tunable); }
        else S.status = "connected";
        break;
      case "hello":
        resetData();
        S.hello = f.hello; S.run = f.run.id; S.status = "running";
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
    setStatus();
  }

  function connect() {
    const proto = location.protocol === "https:" ? "wss://" : "ws://";
    ws = new WebSocket(proto + location.host + "/ws" + q);
    ws.onopen = () => { S.connected = true; };
    ws.onmessage = onMessage;
    ws.onclose = () => { S.connected = false; setTimeout(connect, 500); };
  }

  function column(rows, j, scale) {
    return rows.map((row) => (row && row[j] !== undefined && row[j] !== null) ? row[j] * scale : null);
  }

  // At most 30 frames/s, and at most half of the page's main thread: a draw (Plotly.react) is
  // one task the browser cannot interrupt, so an input (the emergency stop's press) or a
  // message (the trip) waits for the one in progress; after a draw of D ms the next one
  // waits at least D ms, and none starts while an input is pending.
  const scheduling = navigator.scheduling;
  function draw(now) {
    requestAnimationFrame(draw);
    if (!S.dirty || S.paused || now < nextDraw) return;
    if (scheduling && scheduling.isInputPending && scheduling.isInputPending()) return;
    S.dirty = false;
    // only the samples of the time window are drawn (the page keeps 60 s for the zoom)
    const tEnd = S.t.length ? S.t[S.t.length - 1] : 0;
    let i0 = S.t.length;
    while (i0 > 0 && S.t[i0 - 1] >= tEnd - S.windowS) i0--;
    const W = { t: S.t.slice(i0), r: S.r.slice(i0), y: S.y.slice(i0), u: S.u.slice(i0), xhat: S.xhat.slice(i0) };
    const meas = signalNames("measurement");
    const cmds = signalNames("command");
    const traces = [
      { x: W.t, y: W.r.map((v) => v * 1e3), name: "reference", yaxis: "y", line: { dash: "dash", color: "black" } },
      { x: W.t, y: column(W.y, 0, 1e3), name: "measured " + (meas[0] || "z"), yaxis: "y" },
    ];
    const nx = S.xhat.length ? S.xhat[S.xhat.length - 1].length : 0;
    if (nx) traces.push({ x: W.t, y: column(W.xhat, 0, 1e3), name: "estimated position", yaxis: "y" });
    const ny = S.y.length ? S.y[S.y.length - 1].length : 0;
    for (let j = 1; j < ny; j++) traces.push({ x: W.t, y: column(W.y, j, 1), name: meas[j] || ("y" + j), yaxis: "y2" });
    const nu = S.u.length ? S.u[S.u.length - 1].length : 0;
    for (let j = 0; j < nu; j++) traces.push({ x: W.t, y: column(W.u, j, 1), name: cmds[j] || ("u" + j), yaxis: "y3" });
    for (let j = 1; j < nx; j++) traces.push({ x: W.t, y: column(W.xhat, j, 1), name: "x_hat[" + j + "]", yaxis: "y4" });
    for (const tr of traces) { tr.type = "scatter"; tr.mode = "lines"; }
    const tl = S.t.length ? S.t[S.t.length - 1] : 0;
    const layout = {
      margin: { l: 70, r: 20, t: 20, b: 40 }, showlegend: true, legend: { orientation: "h" },
      uirevision: "scope",
      xaxis: { title: { text: "time [s]" }, range: [tl - S.windowS, tl], anchor: "y4" },
      yaxis: { domain: [0.55, 1.0], title: { text: "position [mm]" } },
      yaxis2: { domain: [0.37, 0.52], title: { text: "current" } },
      yaxis3: { domain: [0.19, 0.34], title: { text: "command" } },
      yaxis4: { domain: [0.0, 0.16], title: { text: "estimates" } },
    };
    // tick labels are not measured against the plot's edges: that measuring (a layout of the
    // page per label) was 40 % of each draw in a headless Chromium profile
    for (const ax of ["xaxis", "yaxis", "yaxis2", "yaxis3", "yaxis4"]) layout[ax].ticklabeloverflow = "allow";
    const t0 = performance.now();
    Plotly.react("scope", traces, layout, { responsive: true, displaylogo: false });
    const end = performance.now();
    const ms = end - t0;
    nextDraw = t0 + Math.max(1000 / 30, 2 * ms) - 2;  // (rAF's jitter)
    S.draw.n++; S.draw.totalMs += ms; S.draw.maxMs = Math.max(S.draw.maxMs, ms);
    S.frames++;
  }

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
    if (!S.paused) S.dirty = true;
  };
  $("window").onchange = () => { S.windowS = Number($("window").value); S.dirty = true; };

  Plotly.newPlot("scope", [], { margin: { t: 20 } }, { responsive: true, displaylogo: false });
  connect();
  setInterval(refreshRuns, 2000);  // files appear once a run is finalized
  requestAnimationFrame(draw);
})();
