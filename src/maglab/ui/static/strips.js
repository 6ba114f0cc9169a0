// maglab strip charts: the live page's own drawing module (no library, maglab's licence).
//
// A Scope keeps the telemetry stream in typed-array ring buffers (one Float64Array per column
// of the stream, `capacity` samples, the newest overwriting the oldest) and draws a stack of
// strips on one <canvas>, on a shared time axis. A draw costs the charts' width, not the
// samples in view: per strip and series one pass over the samples in the view fills four
// numbers per pixel column (first, min, max, last: "M4" decimation, every peak is kept) and
// the line is drawn through at most four vertices per column. Plotly (the compare report's
// and the run report's interactive charts) redraws its whole figure, 90-250 ms in headless
// Chromium's software rendering; a Scope draw is a few ms, so the page draws every block.
//
//   const scope = new Scope(container, { capacity: 16384, strips: [
//     { title: "position [mm]", height: 0.4,
//       series: [{ name: "reference", column: "r", scale: 1e3, color: "#000", dash: [6, 4] }] },
//   ] });
//   scope.setColumns(["k", "t", "r", ...]);  // the stream's columns (the loop's hello)
//   scope.push(rows, n, width);              // n rows, row-major Float64Array
//   scope.draw(t0, t1);                      // the time range [s]; returns the stats below
//   scope.zoom                               // null (live) or [t0, t1] chosen by a drag
//   scope.onchange = () => ...;              // a drag, double-click or hover wants a redraw
//
// Interaction: drag across any strip to zoom the time axis (every strip follows; the y axes
// fit the samples in view), double-click to go back to the live window; the mouse over a strip
// shows a cursor and every series' value at the nearest sample.
(function (global) {
  "use strict";

  const MARGIN = { left: 64, right: 14, top: 18, bottom: 16 };
  const AXIS_BOTTOM = 32;  // the last strip carries the time axis' labels

  // A "nice" tick step (1, 2 or 5 times a power of ten) for about `count` ticks over `span`.
  function niceStep(span, count) {
    const raw = span / Math.max(count, 1);
    const mag = Math.pow(10, Math.floor(Math.log10(raw)));
    const f = raw / mag;
    return (f < 1.5 ? 1 : f < 3.5 ? 2 : f < 7.5 ? 5 : 10) * mag;
  }

  function tickLabel(v, step) {
    const digits = Math.max(0, -Math.floor(Math.log10(step) + 1e-9));
    return (Math.abs(v) < step * 1e-6 ? 0 : v).toFixed(Math.min(digits, 6));
  }

  class Scope {
    constructor(container, options) {
      this.capacity = options.capacity || 16384;
      this.container = container;
      this.columns = [];
      this.data = {};  // column name -> Float64Array(capacity)
      this.count = 0;  // samples pushed, all time (the ring holds the last `capacity`)
      this.zoom = null;
      this.hoverX = null;
      this.drag = null;
      this.onchange = null;
      this.last = null;  // the last draw's stats (see draw)
      this.width = 0; this.height = 0;
      container.innerHTML = "";
      // one canvas for every strip (one layer to raster and composite)
      this.canvas = document.createElement("canvas");
      this.canvas.className = "strips";
      container.appendChild(this.canvas);
      this.ctx = this.canvas.getContext("2d", { alpha: false });
      const total = options.strips.reduce((a, s) => a + (s.height || 0.2), 0);
      this.strips = options.strips.map((spec, i) => ({ spec: spec, share: (spec.height || 0.2) / total,
        last: i === options.strips.length - 1, plot: null, buffers: null }));
      const c = this.canvas;
      c.addEventListener("mousedown", (ev) => {
        if (ev.button !== 0 || this._plotX(ev) === null) return;
        this.drag = { from: ev.offsetX, to: ev.offsetX };
        ev.preventDefault();
      });
      c.addEventListener("mousemove", (ev) => {
        this.hoverX = this._plotX(ev);
        if (this.drag) this.drag.to = ev.offsetX;
        this._changed();
      });
      c.addEventListener("mouseleave", () => { this.hoverX = null; this.drag = null; this._changed(); });
      c.addEventListener("mouseup", (ev) => {
        const d = this.drag;
        this.drag = null;
        const p = this.strips[0].plot, v = this.view;
        if (d && p && v && Math.abs(ev.offsetX - d.from) >= 5) {
          const at = (x) => v[0] + (Math.min(Math.max(x - p.x, 0), p.w) / p.w) * (v[1] - v[0]);
          const a = at(d.from), b = at(ev.offsetX);
          this.zoom = [Math.min(a, b), Math.max(a, b)];
        }
        this._changed();
      });
      c.addEventListener("dblclick", () => { this.zoom = null; this._changed(); });
    }

    _changed() { if (this.onchange) this.onchange(); }

    // The mouse's x [css px] when it is over a strip's plot, else null.
    _plotX(ev) {
      for (const strip of this.strips) {
        const p = strip.plot;
        if (p && ev.offsetY >= p.y && ev.offsetY <= p.y + p.h && ev.offsetX >= p.x && ev.offsetX <= p.x + p.w) return ev.offsetX;
      }
      return null;
    }

    // The stream's column names; resets the rings.
    setColumns(names) {
      this.columns = names.slice();
      this.data = {};
      for (const name of names) this.data[name] = new Float64Array(this.capacity);
      this.count = 0;
      this.zoom = null;
    }

    clear() { this.count = 0; this.zoom = null; }

    // `n` rows of `width` columns (row-major, the order of setColumns) into the rings.
    push(rows, n, width) {
      const cols = this.columns.map((name) => this.data[name]);
      const w = Math.min(width, cols.length), cap = this.capacity;
      for (let i = 0; i < n; i++) {
        const at = (this.count + i) % cap, base = i * width;
        for (let j = 0; j < w; j++) cols[j][at] = rows[base + j];
      }
      this.count += n;
    }

    size() { return Math.min(this.count, this.capacity); }

    // Time [s] of the newest sample, null before the first.
    lastTime() {
      if (!this.count || !this.data.t) return null;
      return this.data.t[(this.count - 1) % this.capacity];
    }

    // The first logical index (count - size .. count) whose time is >= t (times increase).
    _lowerBound(t) {
      const tt = this.data.t, cap = this.capacity;
      let lo = this.count - this.size(), hi = this.count;
      while (lo < hi) {
        const mid = (lo + hi) >>> 1;
        if (tt[mid % cap] < t) lo = mid + 1; else hi = mid;
      }
      return lo;
    }

    _resize() {
      const c = this.canvas, dpr = global.devicePixelRatio || 1;
      const w = this.container.clientWidth, h = this.container.clientHeight;
      if (w !== this.width || h !== this.height) {
        this.width = w; this.height = h;
        c.style.width = w + "px"; c.style.height = h + "px";
        c.width = Math.max(1, Math.round(w * dpr)); c.height = Math.max(1, Math.round(h * dpr));
        let top = 0;
        for (const strip of this.strips) {
          const sh = strip.share * h, bottom = strip.last ? AXIS_BOTTOM : MARGIN.bottom;
          strip.plot = { x: MARGIN.left, y: top + MARGIN.top, w: Math.max(10, w - MARGIN.left - MARGIN.right),
            h: Math.max(10, sh - MARGIN.top - bottom), top: top };
          top += sh;
          const cols = Math.ceil(strip.plot.w) + 1;
          strip.buffers = strip.spec.series.map(() => ({ first: new Float64Array(cols),
            min: new Float64Array(cols), max: new Float64Array(cols), last: new Float64Array(cols),
            used: new Uint8Array(cols) }));
        }
      }
      this.ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    }

    // Draw every strip over the time range [t0, t1] [s]; returns { ms, samples, vertices }
    // (samples in view, line vertices drawn per series name), also kept in `last`.
    draw(t0, t1) {
      const start = performance.now();
      if (!(t1 > t0)) t1 = t0 + 1;
      this.view = [t0, t1];
      const i0 = this.data.t ? this._lowerBound(t0) : 0;
      const i1 = this.data.t ? this._lowerBound(t1 + 1e-12) : 0;
      const vertices = {};
      this._resize();
      this.ctx.fillStyle = "#fff";
      this.ctx.fillRect(0, 0, this.width, this.height);
      for (const strip of this.strips) this._drawStrip(strip, i0, i1, t0, t1, vertices);
      const stats = { ms: performance.now() - start, samples: i1 - i0, vertices: vertices,
        t0: t0, t1: t1 };
      this.last = stats;
      return stats;
    }

    _drawStrip(strip, i0, i1, t0, t1, vertices) {
      const ctx = this.ctx, p = strip.plot, cap = this.capacity, spec = strip.spec;
      const tt = this.data.t, span = t1 - t0, cols = Math.ceil(p.w) + 1;
      // one pass per series: first/min/max/last per pixel column, and the y range
      let ymin = Infinity, ymax = -Infinity;
      spec.series.forEach((s, si) => {
        const b = strip.buffers[si];
        b.used.fill(0);
        const col = this.data[s.column];
        if (!col) return;
        const scale = s.scale || 1;
        for (let i = i0; i < i1; i++) {
          const at = i % cap, v = col[at] * scale;
          if (!Number.isFinite(v)) continue;
          const x = Math.min(cols - 1, Math.max(0, Math.floor(((tt[at] - t0) / span) * p.w)));
          if (!b.used[x]) { b.used[x] = 1; b.first[x] = b.min[x] = b.max[x] = v; }
          else { if (v < b.min[x]) b.min[x] = v; else if (v > b.max[x]) b.max[x] = v; }
          b.last[x] = v;
          if (v < ymin) ymin = v;
          if (v > ymax) ymax = v;
        }
      });
      if (!(ymax >= ymin)) { ymin = -1; ymax = 1; }
      if (ymax - ymin < 1e-12 * Math.max(1, Math.abs(ymax))) { ymin -= 0.5 * (Math.abs(ymin) || 1); ymax += 0.5 * (Math.abs(ymax) || 1); }
      const pad = 0.06 * (ymax - ymin);
      ymin -= pad; ymax += pad;
      const Y = (v) => p.y + p.h - ((v - ymin) / (ymax - ymin)) * p.h;

      // grid and ticks
      ctx.font = "11px sans-serif";
      ctx.lineWidth = 1;
      ctx.strokeStyle = "#e4e4e4";
      ctx.fillStyle = "#444";
      ctx.textAlign = "right"; ctx.textBaseline = "middle";
      const ys = niceStep(ymax - ymin, Math.max(2, Math.floor(p.h / 28)));
      ctx.beginPath();
      for (let v = Math.ceil(ymin / ys) * ys; v <= ymax; v += ys) {
        const y = Math.round(Y(v)) + 0.5;
        ctx.moveTo(p.x, y); ctx.lineTo(p.x + p.w, y);
        ctx.fillText(tickLabel(v, ys), p.x - 5, y);
      }
      const xs = niceStep(span, Math.max(2, Math.floor(p.w / 90)));
      ctx.textAlign = "center"; ctx.textBaseline = "top";
      for (let v = Math.ceil(t0 / xs) * xs; v <= t1; v += xs) {
        const x = Math.round(p.x + ((v - t0) / span) * p.w) + 0.5;
        ctx.moveTo(x, p.y); ctx.lineTo(x, p.y + p.h);
        if (strip.last) ctx.fillText(tickLabel(v, xs), x, p.y + p.h + 4);
      }
      ctx.stroke();
      if (strip.last) ctx.fillText("time [s]", p.x + p.w / 2, p.y + p.h + 17);
      ctx.strokeStyle = "#999";
      ctx.strokeRect(p.x + 0.5, p.y + 0.5, p.w, p.h);
      // the series (clipped to the plot)
      ctx.save();
      ctx.beginPath(); ctx.rect(p.x, p.y, p.w, p.h); ctx.clip();
      ctx.lineWidth = 1;  // a hairline: Skia's fast path in software (1.4 px: 3x slower)
      spec.series.forEach((s, si) => {
        const b = strip.buffers[si];
        ctx.strokeStyle = s.color;
        ctx.setLineDash(s.dash || []);
        ctx.beginPath();
        let n = 0, open = false;
        for (let x = 0; x < cols; x++) {
          if (!b.used[x]) continue;
          const px = p.x + x + 0.5;
          if (!open) { ctx.moveTo(px, Y(b.first[x])); open = true; } else ctx.lineTo(px, Y(b.first[x]));
          n++;
          if (b.min[x] !== b.max[x]) { ctx.lineTo(px, Y(b.min[x])); ctx.lineTo(px, Y(b.max[x])); n += 2; }
          if (b.last[x] !== b.first[x]) { ctx.lineTo(px, Y(b.last[x])); n++; }
        }
        ctx.stroke();
        vertices[s.name] = n;
      });
      ctx.setLineDash([]);
      // the zoom's selection, the hover cursor
      const d = this.drag;
      if (d && d.from !== d.to) {
        ctx.fillStyle = "rgba(30, 100, 200, 0.15)";
        ctx.fillRect(Math.min(d.from, d.to), p.y, Math.abs(d.to - d.from), p.h);
      }
      let hoverAt = null;
      if (this.hoverX !== null && i1 > i0) {
        const th = t0 + ((this.hoverX - p.x) / p.w) * span;
        let i = Math.min(Math.max(this._lowerBound(th), i0), i1 - 1);
        if (i > i0 && Math.abs(tt[(i - 1) % cap] - th) < Math.abs(tt[i % cap] - th)) i--;
        hoverAt = i % cap;
        const x = Math.round(p.x + ((tt[hoverAt] - t0) / span) * p.w) + 0.5;
        ctx.strokeStyle = "#555"; ctx.lineWidth = 1;
        ctx.beginPath(); ctx.moveTo(x, p.y); ctx.lineTo(x, p.y + p.h); ctx.stroke();
      }
      ctx.restore();
      // title and legend (with the values at the cursor)
      ctx.textAlign = "left"; ctx.textBaseline = "middle";
      ctx.font = "bold 11px sans-serif"; ctx.fillStyle = "#222";
      let lx = p.x;
      const title = spec.title + (hoverAt !== null ? "  t = " + tt[hoverAt].toFixed(3) + " s" : "");
      const ly = p.y - MARGIN.top / 2;
      ctx.fillText(title, lx, ly);
      lx += ctx.measureText(title).width + 14;
      ctx.font = "11px sans-serif";
      for (const s of spec.series) {
        const col = this.data[s.column];
        let label = s.name;
        if (hoverAt !== null && col) label += " " + (col[hoverAt] * (s.scale || 1)).toPrecision(5);
        ctx.strokeStyle = s.color; ctx.lineWidth = 2; ctx.setLineDash(s.dash || []);
        ctx.beginPath(); ctx.moveTo(lx, ly); ctx.lineTo(lx + 16, ly); ctx.stroke();
        ctx.setLineDash([]);
        ctx.fillStyle = "#333";
        ctx.fillText(label, lx + 20, ly);
        lx += 20 + ctx.measureText(label).width + 14;
      }
    }
  }

  global.Scope = Scope;
})(window);
