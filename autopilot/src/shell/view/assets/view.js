// The Qball browser view (docs/view.md). Read-only: the page sends nothing to
// the vehicle. Frames arrive on the WebSocket /ws: first the scene, then the
// history, then new frames in batches. window.qballView exposes what is drawn.
"use strict";
(function () {
  const PHASES = { 0: "take-off", 1: "transfer", 2: "track", 3: "land", 4: "done", 5: "hold", 6: "off-board" };
  const WINDOW_S = 20; // error plot span
  const S = {
    scene: null, frames: [], finished: false, connected: false,
    cursor: -1, playT: 0, playing: true, speed: 1, lastWall: null,
    az: -2.2, el: 0.42, dist: 4.3, target: [0, 0, 0.75],
    drawn: { count: 0, trail: 0, errorPoints: 0, errorWindow: [0, 0], phaseLines: 0, frame: null },
    received: 0, messages: 0,
  };
  const $ = (id) => document.getElementById(id);

  // ---- data -------------------------------------------------------------------------
  function connect() {
    const ws = new WebSocket((location.protocol === "https:" ? "wss://" : "ws://") + location.host + "/ws");
    ws.onopen = () => { S.connected = true; };
    ws.onmessage = (ev) => {
      let m;
      try { m = JSON.parse(ev.data); } catch (e) { return; }
      S.messages++;
      if (m.type === "scene") {
        S.scene = m.scene; S.frames = []; S.cursor = -1; S.finished = false;
        $("title").textContent = (m.scene.kind === "replay" ? "Replay: " : "Live: ") + m.scene.title;
        $("controls").classList.toggle("on", m.scene.kind === "replay");
      } else if (m.type === "frames") {
        for (const f of m.frames) S.frames.push(f);
        S.received += m.frames.length;
        S.finished = m.finished;
      }
    };
    ws.onclose = () => {
      S.connected = false;
      if (!S.scene || S.scene.kind !== "replay" || S.frames.length === 0) setTimeout(connect, 1000);
    };
  }

  function isReplay() { return S.scene && S.scene.kind === "replay"; }

  // The frame drawn now: live, the newest; replay, the last at or before playT.
  function currentIndex() {
    const n = S.frames.length;
    if (n === 0) return -1;
    if (!isReplay()) return n - 1;
    let lo = 0, hi = n - 1;
    if (S.frames[0].t > S.playT) return 0;
    while (lo < hi) {
      const mid = (lo + hi + 1) >> 1;
      if (S.frames[mid].t <= S.playT) lo = mid; else hi = mid - 1;
    }
    return lo;
  }

  // ---- 3-D projection ---------------------------------------------------------------
  function camera(w, h) {
    const ce = Math.cos(S.el), c = [
      S.target[0] + S.dist * ce * Math.cos(S.az),
      S.target[1] + S.dist * ce * Math.sin(S.az),
      S.target[2] + S.dist * Math.sin(S.el)];
    const f = norm(sub(S.target, c));
    const r = norm(cross(f, [0, 0, 1]));
    const u = cross(r, f);
    const focal = 0.9 * Math.min(w, h);
    return (p) => {
      const d = sub(p, c);
      const z = dot(d, f);
      if (z < 0.05) return null;
      return [w / 2 + focal * dot(d, r) / z, h / 2 - focal * dot(d, u) / z];
    };
  }
  const sub = (a, b) => [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
  const add = (a, b) => [a[0] + b[0], a[1] + b[1], a[2] + b[2]];
  const dot = (a, b) => a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
  const cross = (a, b) => [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
  const norm = (a) => { const n = Math.hypot(a[0], a[1], a[2]) || 1; return [a[0] / n, a[1] / n, a[2] / n]; };
  const rot = (r, v) => [r[0] * v[0] + r[1] * v[1] + r[2] * v[2], r[3] * v[0] + r[4] * v[1] + r[5] * v[2], r[6] * v[0] + r[7] * v[1] + r[8] * v[2]];
  const ok3 = (p) => p && p[0] !== null && p[1] !== null && p[2] !== null;

  function forceColour(fN) {
    const fmax = S.scene ? S.scene.rotor_max_n : 1;
    const x = Math.max(0, Math.min(1, (fN || 0) / fmax));
    return "hsl(" + Math.round(240 * (1 - x)) + ",85%,55%)";
  }

  function fit(cv) {
    const r = cv.getBoundingClientRect();
    const dpr = window.devicePixelRatio || 1;
    const w = Math.max(10, Math.round(r.width * dpr)), h = Math.max(10, Math.round(r.height * dpr));
    if (cv.width !== w || cv.height !== h) { cv.width = w; cv.height = h; }
    return [w, h, dpr];
  }

  function polyline(g, pts, proj) {
    g.beginPath();
    let pen = false;
    for (const p of pts) {
      const q = ok3(p) ? proj(p) : null;
      if (!q) { pen = false; continue; }
      if (pen) g.lineTo(q[0], q[1]); else { g.moveTo(q[0], q[1]); pen = true; }
    }
    g.stroke();
  }

  function draw3d(idx) {
    const cv = $("c3d"), g = cv.getContext("2d");
    const [w, h, dpr] = fit(cv);
    g.clearRect(0, 0, w, h);
    const P = camera(w, h);
    const vol = S.scene ? S.scene.volume_m : [3, 3, 2];
    const hx = vol[0] / 2, hy = vol[1] / 2;
    g.lineWidth = dpr;
    g.strokeStyle = "#2c3540";
    for (let x = -hx; x <= hx + 1e-9; x += 0.25) polyline(g, [[x, -hy, 0], [x, hy, 0]], P);
    for (let y = -hy; y <= hy + 1e-9; y += 0.25) polyline(g, [[-hx, y, 0], [hx, y, 0]], P);
    g.strokeStyle = "#5a6878";
    const z = vol[2];
    const c = [[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy], [-hx, -hy]];
    polyline(g, c.map((p) => [p[0], p[1], 0]), P);
    polyline(g, c.map((p) => [p[0], p[1], z]), P);
    for (const p of c.slice(0, 4)) polyline(g, [[p[0], p[1], 0], [p[0], p[1], z]], P);
    // axes: x red, y green, z blue (0.5 m)
    for (const [v, col] of [[[0.5, 0, 0], "#e05555"], [[0, 0.5, 0], "#55c055"], [[0, 0, 0.5], "#5588ee"]]) {
      g.strokeStyle = col; g.lineWidth = 2 * dpr; polyline(g, [[0, 0, 0], v], P);
    }
    if (!S.scene) return;
    // commanded path
    g.setLineDash([6 * dpr, 4 * dpr]); g.strokeStyle = "#9aa5b1"; g.lineWidth = 1.2 * dpr;
    polyline(g, S.scene.path_m, P);
    g.setLineDash([]);
    if (idx < 0) return;
    // flown trail
    const trail = [];
    for (let i = 0; i <= idx; i++) trail.push(S.frames[i].p);
    g.strokeStyle = "#ff5a4a"; g.lineWidth = 1.6 * dpr;
    polyline(g, trail, P);
    S.drawn.trail = trail.length;
    const f = S.frames[idx];
    if (ok3(f.sp)) {
      const q = P(f.sp);
      if (q) { g.fillStyle = "#ffd75a"; g.fillRect(q[0] - 3 * dpr, q[1] - 3 * dpr, 6 * dpr, 6 * dpr); }
    }
    if (!ok3(f.p) || !f.r || f.r[0] === null) return;
    // the Qball: arms to the rotors, rotor discs coloured by force, a cage ring
    const ring = [];
    for (let k = 0; k <= 32; k++) {
      const a = (k / 32) * 2 * Math.PI;
      ring.push(add(f.p, rot(f.r, [0.3 * Math.cos(a), 0.3 * Math.sin(a), 0])));
    }
    g.strokeStyle = "#7d8da0"; g.lineWidth = dpr; polyline(g, ring, P);
    S.scene.rotors_m.forEach((rp, i) => {
      const tip = add(f.p, rot(f.r, rp));
      g.strokeStyle = "#dfe6ee"; g.lineWidth = 3 * dpr; polyline(g, [f.p, tip], P);
      const disc = [];
      for (let k = 0; k <= 16; k++) {
        const a = (k / 16) * 2 * Math.PI;
        disc.push(add(tip, rot(f.r, [0.09 * Math.cos(a), 0.09 * Math.sin(a), 0.02])));
      }
      const qs = disc.map(P);
      if (qs.every((q) => q)) {
        g.beginPath(); qs.forEach((q, k) => (k ? g.lineTo(q[0], q[1]) : g.moveTo(q[0], q[1])));
        g.fillStyle = forceColour(f.f ? f.f[i] : 0); g.globalAlpha = 0.85; g.fill(); g.globalAlpha = 1;
      }
    });
    // thrust axis
    g.strokeStyle = "#5588ee"; g.lineWidth = 1.5 * dpr;
    polyline(g, [f.p, add(f.p, rot(f.r, [0, 0, 0.25]))], P);
  }

  // ---- orthographic panes -------------------------------------------------------------
  function drawPane(id, a, b, name, idx) {
    const cv = $(id), g = cv.getContext("2d");
    const [w, h, dpr] = fit(cv);
    g.clearRect(0, 0, w, h);
    const vol = S.scene ? S.scene.volume_m : [3, 3, 2];
    const lo = [-vol[0] / 2, -vol[1] / 2, 0], hi = [vol[0] / 2, vol[1] / 2, vol[2]];
    const pad = 22 * dpr;
    const sc = Math.min((w - 2 * pad) / (hi[a] - lo[a]), (h - 2 * pad) / (hi[b] - lo[b]));
    const ox = (w - sc * (hi[a] - lo[a])) / 2, oy = (h + sc * (hi[b] - lo[b])) / 2;
    const P = (p) => [ox + sc * (p[a] - lo[a]), oy - sc * (p[b] - lo[b])];
    g.strokeStyle = "#2c3540"; g.lineWidth = dpr;
    for (let v = Math.ceil(lo[a] * 2) / 2; v <= hi[a] + 1e-9; v += 0.5) { const x = P(Object.assign([0, 0, 0], { [a]: v, [b]: lo[b] }))[0]; g.beginPath(); g.moveTo(x, oy); g.lineTo(x, oy - sc * (hi[b] - lo[b])); g.stroke(); }
    for (let v = Math.ceil(lo[b] * 2) / 2; v <= hi[b] + 1e-9; v += 0.5) { const y = P(Object.assign([0, 0, 0], { [a]: lo[a], [b]: v }))[1]; g.beginPath(); g.moveTo(ox, y); g.lineTo(ox + sc * (hi[a] - lo[a]), y); g.stroke(); }
    g.strokeStyle = "#5a6878"; g.strokeRect(ox, oy - sc * (hi[b] - lo[b]), sc * (hi[a] - lo[a]), sc * (hi[b] - lo[b]));
    g.fillStyle = "#8b98a8"; g.font = 11 * dpr + "px system-ui";
    g.fillText(name, 4 * dpr, 12 * dpr);
    if (!S.scene) return;
    const line = (pts, col, dash) => {
      g.setLineDash(dash ? [5 * dpr, 4 * dpr] : []); g.strokeStyle = col; g.lineWidth = 1.3 * dpr; g.beginPath();
      let pen = false;
      for (const p of pts) { if (!ok3(p)) { pen = false; continue; } const q = P(p); if (pen) g.lineTo(q[0], q[1]); else { g.moveTo(q[0], q[1]); pen = true; } }
      g.stroke(); g.setLineDash([]);
    };
    line(S.scene.path_m, "#9aa5b1", true);
    if (idx < 0) return;
    const trail = [];
    for (let i = 0; i <= idx; i++) trail.push(S.frames[i].p);
    line(trail, "#ff5a4a", false);
    const f = S.frames[idx];
    if (ok3(f.p)) { const q = P(f.p); g.fillStyle = "#fff"; g.beginPath(); g.arc(q[0], q[1], 3.5 * dpr, 0, 7); g.fill(); }
  }

  // ---- error plot -----------------------------------------------------------------------
  function drawErrors(idx) {
    const cv = $("err"), g = cv.getContext("2d");
    const [w, h, dpr] = fit(cv);
    g.clearRect(0, 0, w, h);
    const padL = 46 * dpr, padR = 10 * dpr, padT = 16 * dpr, padB = 18 * dpr;
    g.font = 11 * dpr + "px system-ui"; g.fillStyle = "#8b98a8";
    g.fillText("e = set-point − truth (cm), last " + WINDOW_S + " s; dashed: phase changes", padL, 12 * dpr);
    if (idx < 0) { S.drawn.errorPoints = 0; return; }
    const t1 = S.frames[idx].t, t0 = t1 - WINDOW_S;
    let i0 = idx;
    while (i0 > 0 && S.frames[i0 - 1].t >= t0) i0--;
    let m = 5;
    for (let i = i0; i <= idx; i++) { const e = S.frames[i].e; if (e) for (const v of e) if (v !== null) m = Math.max(m, Math.abs(100 * v)); }
    m = Math.ceil(m / 10) * 10;
    const X = (t) => padL + ((t - t0) / WINDOW_S) * (w - padL - padR);
    const Y = (v) => padT + (1 - (v + m) / (2 * m)) * (h - padT - padB);
    g.strokeStyle = "#2c3540"; g.lineWidth = dpr;
    for (const v of [-m, -m / 2, 0, m / 2, m]) { g.beginPath(); g.moveTo(padL, Y(v)); g.lineTo(w - padR, Y(v)); g.stroke(); g.fillText(v.toFixed(0), 6 * dpr, Y(v) + 4 * dpr); }
    for (let t = Math.ceil(t0); t <= t1; t += 5) if (t >= 0) g.fillText(t.toFixed(0) + " s", X(t) - 8 * dpr, h - 4 * dpr);
    // phase boundaries
    let lines = 0;
    g.setLineDash([4 * dpr, 3 * dpr]); g.strokeStyle = "#b0b8c2";
    for (let i = Math.max(i0, 1); i <= idx; i++) {
      if (S.frames[i].phase !== S.frames[i - 1].phase) {
        const x = X(S.frames[i].t);
        g.beginPath(); g.moveTo(x, padT); g.lineTo(x, h - padB); g.stroke();
        g.fillText(PHASES[S.frames[i].phase] || S.frames[i].phase, x + 3 * dpr, padT + 10 * dpr);
        lines++;
      }
    }
    g.setLineDash([]);
    const cols = ["#4c9be8", "#f0a030", "#5cc05c"];
    for (let k = 0; k < 3; k++) {
      g.strokeStyle = cols[k]; g.lineWidth = 1.4 * dpr; g.beginPath();
      let pen = false;
      for (let i = i0; i <= idx; i++) {
        const e = S.frames[i].e;
        if (!e || e[k] === null) { pen = false; continue; }
        const x = X(S.frames[i].t), y = Y(100 * e[k]);
        if (pen) g.lineTo(x, y); else { g.moveTo(x, y); pen = true; }
      }
      g.stroke();
      g.fillStyle = cols[k]; g.fillText("e" + "xyz"[k], w - padR - (3 - k) * 26 * dpr, 12 * dpr);
    }
    S.drawn.errorPoints = idx - i0 + 1;
    S.drawn.errorWindow = [S.frames[i0].t, t1];
    S.drawn.phaseLines = lines;
  }

  // ---- status and loop ------------------------------------------------------------------
  function fmt(x, d) { return x === null || x === undefined || Number.isNaN(x) ? "–" : Number(x).toFixed(d); }

  function drawStatus(idx) {
    if (!S.scene) { $("status").textContent = "connecting…"; return; }
    if (idx < 0) { $("status").textContent = "waiting for the first frame…"; return; }
    const f = S.frames[idx];
    const armed = f.armed ? '<span class="armed">ARMED</span>' : '<span class="disarmed">disarmed</span>';
    const rtf = isReplay() ? "×" + S.speed + " replay" : "RTF " + fmt(f.rtf, 2);
    $("status").innerHTML =
      "<span>mode <b>" + (f.mode || "(not logged)") + "</b></span><span>phase <b>" + (PHASES[f.phase] || f.phase) + "</b></span>" +
      "<span>" + armed + "</span><span>t = <b>" + fmt(f.t, 2) + " s</b></span><span>" + rtf + "</span>" +
      "<span class='k'>" + (S.connected ? (S.finished ? "flight ended" : "live") : "disconnected") + "</span>";
  }

  function frame(now) {
    if (isReplay() && S.frames.length) {
      const t0 = S.frames[0].t, t1 = S.frames[S.frames.length - 1].t;
      if (S.lastWall !== null && S.playing) S.playT = Math.min(t1, S.playT + ((now - S.lastWall) / 1000) * S.speed);
      if (S.playT < t0) S.playT = t0;
      if (S.playT >= t1) { S.playing = false; $("play").textContent = "play"; }
      if (!S.dragging) $("slider").value = String(Math.round((1000 * (S.playT - t0)) / Math.max(1e-9, t1 - t0)));
    }
    S.lastWall = now;
    const idx = currentIndex();
    S.cursor = idx;
    draw3d(idx);
    drawPane("top", 0, 1, "top (x–y)", idx);
    drawPane("front", 0, 2, "front (x–z)", idx);
    drawPane("sidev", 1, 2, "side (y–z)", idx);
    drawErrors(idx);
    drawStatus(idx);
    S.drawn.count++;
    S.drawn.frame = idx >= 0 ? S.frames[idx] : null;
    requestAnimationFrame(frame);
  }

  // ---- input -------------------------------------------------------------------------
  function wireInput() {
    const cv = $("c3d");
    let drag = null;
    cv.addEventListener("mousedown", (e) => { drag = [e.clientX, e.clientY, S.az, S.el]; cv.style.cursor = "grabbing"; });
    window.addEventListener("mouseup", () => { drag = null; cv.style.cursor = "grab"; });
    window.addEventListener("mousemove", (e) => {
      if (!drag) return;
      S.az = drag[2] - (e.clientX - drag[0]) * 0.008;
      S.el = Math.max(-0.1, Math.min(1.5, drag[3] + (e.clientY - drag[1]) * 0.008));
    });
    cv.addEventListener("wheel", (e) => { e.preventDefault(); S.dist = Math.max(1, Math.min(20, S.dist * Math.exp(e.deltaY * 0.001))); }, { passive: false });
    $("play").addEventListener("click", () => {
      if (!S.playing && S.frames.length && S.playT >= S.frames[S.frames.length - 1].t) S.playT = S.frames[0].t;
      S.playing = !S.playing; $("play").textContent = S.playing ? "pause" : "play";
    });
    $("speed").addEventListener("change", (e) => { S.speed = Number(e.target.value); });
    const sl = $("slider");
    sl.addEventListener("input", () => {
      S.dragging = true;
      if (!S.frames.length) return;
      const t0 = S.frames[0].t, t1 = S.frames[S.frames.length - 1].t;
      S.playT = t0 + (Number(sl.value) / 1000) * (t1 - t0);
    });
    sl.addEventListener("change", () => { S.dragging = false; });
  }

  // ---- what tests read ------------------------------------------------------------------
  window.qballView = {
    // What is drawn now (the frame, the trail and the error plot).
    state() {
      const f = S.drawn.frame;
      return {
        kind: S.scene ? S.scene.kind : null, connected: S.connected, finished: S.finished,
        frames: S.frames.length, received: S.received, draws: S.drawn.count,
        t: f ? f.t : null, t_us: f ? f.t_us : null, position: f ? f.p : null, setpoint: f ? f.sp : null,
        error: f ? f.e : null, rotor_n: f ? f.f : null, mode: f ? f.mode : null, phase: f ? f.phase : null,
        phase_name: f ? PHASES[f.phase] || String(f.phase) : null, armed: f ? f.armed : null, rtf: f ? f.rtf : null,
        trail_points: S.drawn.trail, error_points: S.drawn.errorPoints, error_window_s: S.drawn.errorWindow,
        phase_lines: S.drawn.phaseLines, path_points: S.scene ? S.scene.path_m.length : 0,
        playing: S.playing, speed: S.speed, camera: { az: S.az, el: S.el, dist: S.dist },
      };
    },
    // The whole error series the plot draws from: time (µs) and e (m) per frame.
    series() { return { t_us: S.frames.map((f) => f.t_us), e: S.frames.map((f) => f.e) }; },
    seek(t) { S.playT = t; },
    play() { S.playing = true; $("play").textContent = "pause"; },
    pause() { S.playing = false; $("play").textContent = "play"; },
    setSpeed(x) { if ([0.25, 0.5, 1, 2, 4, 8, 16].includes(x)) { S.speed = x; $("speed").value = String(x); } },
  };

  wireInput();
  connect();
  requestAnimationFrame(frame);
})();
