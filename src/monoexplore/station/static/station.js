// monoexplore ground station: vanilla JS, no build step, no external assets.
"use strict";
const $ = (id) => document.getElementById(id);
const token = new URLSearchParams(location.search).get("token") || "";
const S = { role: "viewer", mode: "live", tel: null, map: null, cloud: null,
            orbit: { yaw: -0.6, pitch: 0.85, zoom: 1, drag: null }, fit: null };
let ws = null;

function connect() {
  const proto = location.protocol === "https:" ? "wss" : "ws";
  ws = new WebSocket(`${proto}://${location.host}/ws` + (token ? `?token=${encodeURIComponent(token)}` : ""));
  ws.onmessage = (ev) => { const m = JSON.parse(ev.data); (HANDLERS[m.type] || (() => {}))(m); };
  ws.onclose = () => { setText("phase", "disconnected"); setTimeout(connect, 1000); };
}

function setText(id, text) { const e = $(id); if (e && e.textContent !== String(text)) e.textContent = text; }
function fmt(v, unit = "", nd = 2) {
  if (v === null || v === undefined) return "–";
  if (typeof v === "number") return v.toFixed(nd) + (unit ? " " + unit : "");
  return String(v) + (unit ? " " + unit : "");
}
function table(id, rows) {
  $(id).innerHTML = rows.map(([k, v]) => `<tr><td>${k}</td><td>${v}</td></tr>`).join("");
}
function message(text, ok) { const e = $("message"); e.textContent = text; e.className = "message" + (ok ? " ok" : ""); }

const HANDLERS = {
  hello(m) { S.role = m.role; S.mode = m.mode;
    setText("role", m.role === "operator" ? "operator (commands enabled)" : "read-only viewer (no token)");
    setText("mode", m.mode); $("replay-bar").hidden = m.mode !== "replay"; },
  reply(m) { message(m.text, m.ok); },
  telemetry(m) { S.tel = m; renderTelemetry(m); },
  log(m) { renderLog(m.entries); },
  camera(m) { renderCamera(m); },
  map(m) { S.map = m; renderMap(); },
  cloud(m) { S.cloud = m; S.fit = fitView(m.points, m.trajectory); render3d(); },
};

function renderTelemetry(t) {
  const d = t.drone || {}, s = t.slam || {}, p = t.probe || {}, l = t.link || {};
  const badge = $("phase"); setText("phase", t.phase.replace("_", " ")); badge.className = "badge " + t.phase;
  badge.dataset.phase = t.phase; setText("state", t.state);
  table("drone-table", [
    ["flight state", fmt(d.flight_state)], ["battery", fmt(d.battery_pct, "%", 1)],
    ["altitude (EKF)", fmt(d.altitude_ekf_m, "m")], ["altimeter", fmt(d.altimeter_m, "m")],
    ["roll / pitch", `${fmt(d.roll_deg, "", 1)} / ${fmt(d.pitch_deg, "°", 1)}`],
    ["yaw", fmt(d.yaw_deg, "°", 1)], ["speed", fmt(d.speed_mps, "m/s")],
    ["flight time", fmt(p.flight_time_s, "s", 1)],
  ]);
  table("slam-table", [
    ["quality", fmt(s.quality)], ["state", fmt(s.state)], ["tracked features", fmt(s.tracked, "", 0)],
    ["keyframes", fmt(p.keyframes, "", 0)], ["map points", fmt(s.map_points, "", 0)],
    ["scale", fmt(p.scale, "m/unit", 3)], ["scale accuracy", fmt(p.scale_accuracy, "", 3)],
    ["scale σ (rel.)", fmt(p.scale_std, "", 4)], ["losses / recoveries",
      p.tracking_losses === undefined ? "–" : `${p.tracking_losses} / ${p.recoveries}`],
  ]);
  const r = l.rates_hz || {};
  table("link-table", [
    ["navdata age", fmt(l.navdata_age_s, "s", 3)], ["image latency", fmt(l.image_latency_s, "s", 3)],
    ["navdata / image", `${fmt(r["/drone/navdata"], "", 0)} / ${fmt(r["/drone/image"], "Hz", 0)}`],
    ["EKF pose / cmd_vel", `${fmt(r["/ekf/pose"], "", 0)} / ${fmt(r["/cmd_vel"], "Hz", 0)}`],
    ["loop tick p50 / max", `${fmt(p.tick_ms_p50, "", 1)} / ${fmt(p.tick_ms_max, "ms", 1)}`],
  ]);
  if (t.failure) message("mission thread failed: " + t.failure, false);
  const live = t.mode === "live", ph = t.phase;
  $("btn-takeoff").disabled = !live || ph !== "on_ground";
  $("btn-start").disabled = !live || t.started || !["ready", "initialising"].includes(ph);
  $("btn-land").disabled = !live || !t.took_off || ph === "landed";
  $("btn-emergency").disabled = false;  // always reachable
  if (t.replay) { const rp = t.replay, sl = $("slider"); sl.max = rp.duration_s;
    if (!sl.matches(":active")) sl.value = rp.t_s;
    setText("replay-time", `${rp.t_s.toFixed(1)} / ${rp.duration_s.toFixed(1)} s`);
    setText("btn-play", rp.playing ? "Pause" : "Play"); S.playing = rp.playing; }
}

function renderLog(entries) {
  const ul = $("log");
  ul.innerHTML = entries.slice().reverse().map((e) =>
    `<li class="${e.kind === "state" ? "state" : (e.ok === false ? "bad" : "")}">` +
    `${(e.t_ns / 1e9).toFixed(1)} s · ${e.text}</li>`).join("");
}

const camImg = new Image();
function renderCamera(m) {
  camImg.onload = () => {
    const c = $("camera"), g = c.getContext("2d");
    g.drawImage(camImg, 0, 0, c.width, c.height);
    const sx = c.width / m.w, sy = c.height / m.h;
    g.strokeStyle = "#39ff88"; g.lineWidth = 1.5;
    for (const [u, v] of m.features) { g.beginPath(); g.arc(u * sx, v * sy, 3, 0, 2 * Math.PI); g.stroke(); }
    c.dataset.stamp = m.stamp_ns;
    setText("camera-info", `${m.features.length} map points in view${m.features_at ? " (at the " + m.features_at + ")" : ""} · t = ${(m.stamp_ns / 1e9).toFixed(2)} s`);
  };
  camImg.src = "data:image/jpeg;base64," + m.jpeg;
}

const gridImg = new Image(); let gridKey = null;
function renderMap() {
  const m = S.map; if (!m) return;
  if (m.grid && m.grid.png !== gridKey) { gridKey = m.grid.png; gridImg.onload = drawMap; gridImg.src = "data:image/png;base64," + m.grid.png; }
  else drawMap();
}
function drawMap() {
  const m = S.map, c = $("map"), g = c.getContext("2d");
  g.fillStyle = "#0e1014"; g.fillRect(0, 0, c.width, c.height);
  let x0 = -3, y0 = -3, x1 = 3, y1 = 3;
  if (m.grid) { x0 = m.grid.origin[0]; y0 = m.grid.origin[1]; x1 = x0 + m.grid.w * m.grid.res; y1 = y0 + m.grid.h * m.grid.res; }
  const pts = m.path.concat(m.pose ? [m.pose] : []);
  let bx0 = x0, by0 = y0, bx1 = x1, by1 = y1;                    // view: the known part
  if (m.grid && m.grid.known) [bx0, by0, bx1, by1] = m.grid.known; else if (pts.length) [bx0, by0, bx1, by1] = [1e9, 1e9, -1e9, -1e9];
  for (const p of pts) { bx0 = Math.min(bx0, p[0] - 1); bx1 = Math.max(bx1, p[0] + 1); by0 = Math.min(by0, p[1] - 1); by1 = Math.max(by1, p[1] + 1); }
  const gx0 = x0, gy0 = y0, gx1 = x1, gy1 = y1;
  [x0, y0, x1, y1] = [Math.max(bx0, gx0 - 1), Math.max(by0, gy0 - 1), Math.min(bx1, gx1 + 1), Math.min(by1, gy1 + 1)];
  if (!m.grid && pts.length) for (const p of pts) { x0 = Math.min(x0, p[0] - 1); x1 = Math.max(x1, p[0] + 1); y0 = Math.min(y0, p[1] - 1); y1 = Math.max(y1, p[1] + 1); }
  const sc = Math.min(c.width / (x1 - x0), c.height / (y1 - y0));
  const ox = (c.width - sc * (x1 - x0)) / 2, oy = (c.height - sc * (y1 - y0)) / 2;
  const X = (x) => ox + (x - x0) * sc, Y = (y) => oy + (y1 - y) * sc;
  if (m.grid && gridImg.complete) { g.imageSmoothingEnabled = false; g.drawImage(gridImg, X(gx0), Y(gy1), (gx1 - gx0) * sc, (gy1 - gy0) * sc); }
  g.strokeStyle = "rgba(255,255,255,0.07)"; g.lineWidth = 1;           // 1 m grid lines
  for (let x = Math.ceil(x0); x <= x1; x++) { g.beginPath(); g.moveTo(X(x), Y(y0)); g.lineTo(X(x), Y(y1)); g.stroke(); }
  for (let y = Math.ceil(y0); y <= y1; y++) { g.beginPath(); g.moveTo(X(x0), Y(y)); g.lineTo(X(x1), Y(y)); g.stroke(); }
  if (m.path.length > 1) { g.strokeStyle = "#ffb300"; g.lineWidth = 2; g.beginPath();
    m.path.forEach((p, i) => (i ? g.lineTo(X(p[0]), Y(p[1])) : g.moveTo(X(p[0]), Y(p[1])))); g.stroke(); }
  g.strokeStyle = "#e53935"; g.lineWidth = 2;
  for (const [x, y] of m.not_explorable) { const u = X(x), v = Y(y); g.beginPath();
    g.moveTo(u - 5, v - 5); g.lineTo(u + 5, v + 5); g.moveTo(u + 5, v - 5); g.lineTo(u - 5, v + 5); g.stroke(); }
  if (m.target) arrow(g, X(m.target[0]), Y(m.target[1]), m.target[2], "#ff4fa3", 7, 0.5 * sc);
  if (m.pose) drone(g, X(m.pose[0]), Y(m.pose[1]), m.pose[2], Math.max(6, 0.26 * sc));
  setText("map-free", m.grid ? `free ${m.grid.free_m2.toFixed(2)} m² · visited ${m.grid.visited} cells` : "no map yet");
  $("map-free").dataset.free = m.grid ? m.grid.free_m2 : 0;
}
function arrow(g, u, v, yaw, col, r, len) {
  g.strokeStyle = col; g.fillStyle = col; g.lineWidth = 2;
  g.beginPath(); g.arc(u, v, r, 0, 2 * Math.PI); g.stroke();
  g.beginPath(); g.moveTo(u, v); g.lineTo(u + Math.cos(yaw) * len, v - Math.sin(yaw) * len); g.stroke();
}
function drone(g, u, v, yaw, r) {
  g.save(); g.translate(u, v); g.rotate(-yaw); g.fillStyle = "#29b6f6"; g.strokeStyle = "#fff"; g.lineWidth = 1.5;
  g.beginPath(); g.moveTo(r * 1.6, 0); g.lineTo(-r, r); g.lineTo(-r * 0.5, 0); g.lineTo(-r, -r); g.closePath();
  g.fill(); g.stroke(); g.restore();
}

// --- 3-D view: a small perspective projection with orbit (drag) and zoom (wheel) ----------
// The view centres on, and zooms to fit, the map points AND the trajectory (points: their 2-98 %
// range per axis, so that a few far outliers do not shrink the map); the wheel scales that fit.
function quantile(sorted, q) { return sorted[Math.min(sorted.length - 1, Math.max(0, Math.round(q * (sorted.length - 1))))]; }
function fitView(pts, tr) {
  const lo = [Infinity, Infinity, Infinity], hi = [-Infinity, -Infinity, -Infinity];
  const grow = (p) => { for (let k = 0; k < 3; k++) { if (p[k] === null) return; } for (let k = 0; k < 3; k++) { lo[k] = Math.min(lo[k], p[k]); hi[k] = Math.max(hi[k], p[k]); } };
  if (pts.length) for (let k = 0; k < 3; k++) {
    const v = pts.map((p) => p[k]).filter((x) => x !== null).sort((a, b) => a - b);
    if (v.length) { lo[k] = quantile(v, pts.length > 50 ? 0.02 : 0); hi[k] = quantile(v, pts.length > 50 ? 0.98 : 1); }
  }
  for (const p of tr) grow(p);
  if (!(lo[0] <= hi[0])) return { c: [0, 0, 1], r: 3 };
  const c = [0, 1, 2].map((k) => (lo[k] + hi[k]) / 2);
  const r = Math.max(1.0, 0.5 * Math.hypot(hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]));
  return { c, r };
}
function projector(w, h, o, fit) { // world (map frame, z up) -> pixels, camera orbiting fit.c
  const f = 1.1 * w, tanHalf = Math.min(w / 2, h / 2) / f;
  const dist = o.zoom * 1.15 * fit.r / Math.sin(Math.atan(tanHalf));  // the sphere fits the canvas
  const cyw = Math.cos(o.yaw), syw = Math.sin(o.yaw), cp = Math.cos(o.pitch), sp = Math.sin(o.pitch);
  const [cx, cy, cz] = fit.c;
  const P = (p) => {
    const x = p[0] - cx, y = p[1] - cy, z = p[2] - cz;
    const xr = cyw * x + syw * y, yr = -syw * x + cyw * y;  // yaw about z
    const depth = dist + (cp * yr + sp * z), up = -sp * yr + cp * z;
    return depth > 0.1 ? [w / 2 + f * xr / depth, h / 2 - f * up / depth, depth] : null;
  };
  return { P, dist };
}
function render3d() {
  const c = $("view3d"), g = c.getContext("2d"), m = S.cloud;
  g.fillStyle = "#0e1014"; g.fillRect(0, 0, c.width, c.height);
  if (!m) return;
  const o = S.orbit, pts = m.points, tr = m.trajectory;
  const fit = S.fit || fitView(pts, tr), { P, dist } = projector(c.width, c.height, o, fit);
  const [cx, cy] = fit.c, n = Math.ceil(fit.r) + 1;
  g.strokeStyle = "rgba(255,255,255,0.08)"; g.lineWidth = 1;  // 1 m floor grid at z = 0
  const gx = Math.round(cx), gy = Math.round(cy);
  for (let k = -n; k <= n; k++) { line3(g, P, [gx + k, gy - n, 0], [gx + k, gy + n, 0]); line3(g, P, [gx - n, gy + k, 0], [gx + n, gy + k, 0]); }
  for (const p of pts) { const q = P(p); if (!q) continue;
    const h = Math.max(0, Math.min(1, p[2] / 2.5)); g.fillStyle = `hsl(${200 - 160 * h},80%,60%)`;
    const s = Math.max(1, Math.min(4, 2.5 * dist / q[2])); g.fillRect(q[0] - s / 2, q[1] - s / 2, s, s); }
  if (tr.length > 1) { g.strokeStyle = "#ffb300"; g.lineWidth = 2; g.beginPath(); let pen = false;
    for (const p of tr) { const q = P(p); if (!q) { pen = false; continue; } pen ? g.lineTo(q[0], q[1]) : g.moveTo(q[0], q[1]); pen = true; } g.stroke(); }
  if (tr.length) { const q = P(tr[tr.length - 1]); if (q) { g.fillStyle = "#29b6f6"; g.beginPath(); g.arc(q[0], q[1], 5, 0, 2 * Math.PI); g.fill(); } }
  setText("cloud-info", `${pts.length} map points (metric map frame) · ${tr.length} trajectory points`);
}
function line3(g, P, a, b) { const p = P(a), q = P(b); if (!p || !q) return; g.beginPath(); g.moveTo(p[0], p[1]); g.lineTo(q[0], q[1]); g.stroke(); }
(function orbitControls() {
  const c = $("view3d"), o = S.orbit;
  c.addEventListener("mousedown", (e) => { o.drag = [e.clientX, e.clientY]; });
  window.addEventListener("mouseup", () => { o.drag = null; });
  window.addEventListener("mousemove", (e) => { if (!o.drag) return;
    o.yaw += (e.clientX - o.drag[0]) * 0.01; o.pitch = Math.max(-0.2, Math.min(1.5, o.pitch + (e.clientY - o.drag[1]) * 0.01));
    o.drag = [e.clientX, e.clientY]; render3d(); });
  c.addEventListener("wheel", (e) => { e.preventDefault(); o.zoom = Math.max(0.15, Math.min(6, o.zoom * Math.exp(e.deltaY * 0.001))); render3d(); }, { passive: false });
})();
window.stationView = { fitView, projector };  // for the browser tests

// --- commands and replay controls -------------------------------------------------------
for (const b of document.querySelectorAll("button[data-cmd]")) {
  b.addEventListener("click", () => {
    if (!ws || ws.readyState !== 1) { message("not connected", false); return; }
    ws.send(JSON.stringify({ type: "command", command: b.dataset.cmd, token }));
  });
}
$("slider").addEventListener("change", (e) => ws.send(JSON.stringify({ type: "seek", t_s: parseFloat(e.target.value) })));
$("btn-play").addEventListener("click", () => ws.send(JSON.stringify({ type: "play", playing: !S.playing })));
connect();
