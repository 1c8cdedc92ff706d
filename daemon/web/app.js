// trajaird live page: polls /api/snapshot once a second and draws it in the TrajAir runway
// frame (trajairnet.md 2.4). Plain JS and canvas, no library, no network beyond the daemon.
"use strict";

// Runway frame constants: origin = runway 08 threshold, runway 26 threshold at +1.4595 km.
const RUNWAY_LENGTH_KM = 1.4595;
const RUNWAY_WIDTH_KM = 0.03;
const RECEIVER_KM = [0.867, 0.107];
// Assumed pattern geometry (not published for KBTP here): left-hand traffic for both
// runways, downwind 0.75 nm (1.389 km) abeam, crosswind/base legs 1 km beyond the ends.
const NM_KM = 1.852;
const DOWNWIND_OFFSET_KM = 0.75 * NM_KM;
const LEG_EXTENSION_KM = 1.0;
const PATTERN_ALT_FT = 1248 + 1000;
// View: 5 km around the receiver (the TrajAir data's range), +x right, +y up.
const VIEW = { xmin: RECEIVER_KM[0] - 5.6, xmax: RECEIVER_KM[0] + 5.6, ymin: RECEIVER_KM[1] - 4.2, ymax: RECEIVER_KM[1] + 4.2 };
const SAMPLE_COLOURS = ["#d7301f", "#1f78b4", "#33a02c", "#ff7f00", "#6a3d9a", "#b15928", "#e7298a", "#1b9e77"];

const canvas = document.getElementById("scene");
const ctx = canvas.getContext("2d");

function sx(x) { return (x - VIEW.xmin) / (VIEW.xmax - VIEW.xmin) * canvas.width; }
function sy(y) { return canvas.height - (y - VIEW.ymin) / (VIEW.ymax - VIEW.ymin) * canvas.height; }
function kmPx() { return canvas.width / (VIEW.xmax - VIEW.xmin); }

function drawGrid() {
  ctx.strokeStyle = "#eee";
  ctx.lineWidth = 1;
  for (let x = Math.ceil(VIEW.xmin); x <= VIEW.xmax; x++) { ctx.beginPath(); ctx.moveTo(sx(x), 0); ctx.lineTo(sx(x), canvas.height); ctx.stroke(); }
  for (let y = Math.ceil(VIEW.ymin); y <= VIEW.ymax; y++) { ctx.beginPath(); ctx.moveTo(0, sy(y)); ctx.lineTo(canvas.width, sy(y)); ctx.stroke(); }
  // 5 km receiver range ring.
  ctx.strokeStyle = "#ccd";
  ctx.setLineDash([4, 4]);
  ctx.beginPath(); ctx.arc(sx(RECEIVER_KM[0]), sy(RECEIVER_KM[1]), 5 * kmPx(), 0, 2 * Math.PI); ctx.stroke();
  ctx.setLineDash([]);
  ctx.fillStyle = "#555";
  ctx.fillRect(sx(RECEIVER_KM[0]) - 3, sy(RECEIVER_KM[1]) - 3, 6, 6);
  ctx.font = "11px sans-serif";
  ctx.fillText("receiver", sx(RECEIVER_KM[0]) - 20, sy(RECEIVER_KM[1]) - 8);
  // North: 1 km due north maps to (0.311, 0.951) in the runway frame.
  const nx = canvas.width - 40, ny = 60;
  ctx.strokeStyle = "#333"; ctx.beginPath(); ctx.moveTo(nx, ny); ctx.lineTo(nx + 0.311 * 30, ny - 0.951 * 30); ctx.stroke();
  ctx.fillText("N", nx + 0.311 * 36 - 4, ny - 0.951 * 36);
  // Scale bar.
  ctx.fillRect(20, canvas.height - 20, kmPx(), 3);
  ctx.fillText("1 km", 20, canvas.height - 26);
}

function patternPath(side) {
  // side = +1: runway 08 left traffic (flying +x, pattern on +y); -1: runway 26 (on -y).
  const y = side * DOWNWIND_OFFSET_KM;
  const upwindEnd = side > 0 ? RUNWAY_LENGTH_KM + LEG_EXTENSION_KM : -LEG_EXTENSION_KM;
  const approachEnd = side > 0 ? -LEG_EXTENSION_KM : RUNWAY_LENGTH_KM + LEG_EXTENSION_KM;
  return [[side > 0 ? 0 : RUNWAY_LENGTH_KM, 0], [upwindEnd, 0], [upwindEnd, y], [approachEnd, y], [approachEnd, 0], [side > 0 ? 0 : RUNWAY_LENGTH_KM, 0]];
}

function drawAirport() {
  for (const [side, name, colour] of [[1, "RWY 08 left traffic", "#8fb3d9"], [-1, "RWY 26 left traffic", "#d9b38f"]]) {
    const p = patternPath(side);
    ctx.strokeStyle = colour; ctx.lineWidth = 2; ctx.setLineDash([8, 5]);
    ctx.beginPath(); ctx.moveTo(sx(p[0][0]), sy(p[0][1]));
    for (const q of p.slice(1)) ctx.lineTo(sx(q[0]), sy(q[1]));
    ctx.stroke(); ctx.setLineDash([]);
    ctx.fillStyle = colour; ctx.font = "12px sans-serif";
    ctx.fillText(name + " (" + PATTERN_ALT_FT + " ft)", sx(p[3][0]) + (side > 0 ? 4 : -170), sy(p[3][1]) + (side > 0 ? -6 : 16));
  }
  const w = Math.max(RUNWAY_WIDTH_KM * kmPx(), 4);
  ctx.fillStyle = "#333";
  ctx.fillRect(sx(0), sy(0) - w / 2, sx(RUNWAY_LENGTH_KM) - sx(0), w);
  ctx.font = "bold 12px sans-serif";
  ctx.fillText("08", sx(0) - 22, sy(0) + 4);
  ctx.fillText("26", sx(RUNWAY_LENGTH_KM) + 5, sy(0) + 4);
}

function drawWind(wind) {
  const cx = 70, cy = 70, r = 40;
  ctx.strokeStyle = "#999"; ctx.lineWidth = 1;
  ctx.beginPath(); ctx.arc(cx, cy, r, 0, 2 * Math.PI); ctx.stroke();
  ctx.fillStyle = "#333"; ctx.font = "11px sans-serif";
  ctx.fillText("wind (" + wind.status + ")", cx - 34, cy + r + 14);
  const speed = Math.hypot(wind.x_mps, wind.y_mps);
  if (speed < 0.01) { ctx.fillText("calm", cx - 12, cy + 4); return; }
  // Air-mass velocity: the arrow points where the air goes.
  const scale = Math.min(1, speed / 10) * r / speed;
  const ex = cx + wind.x_mps * scale, ey = cy - wind.y_mps * scale;
  ctx.strokeStyle = wind.status === "fresh" ? "#0a6" : "#c60"; ctx.lineWidth = 3;
  ctx.beginPath(); ctx.moveTo(cx, cy); ctx.lineTo(ex, ey); ctx.stroke();
  const a = Math.atan2(ey - cy, ex - cx);
  ctx.beginPath(); ctx.moveTo(ex, ey);
  ctx.lineTo(ex - 9 * Math.cos(a - 0.4), ey - 9 * Math.sin(a - 0.4));
  ctx.lineTo(ex - 9 * Math.cos(a + 0.4), ey - 9 * Math.sin(a + 0.4));
  ctx.closePath(); ctx.fillStyle = ctx.strokeStyle; ctx.fill();
}

function altColour(zKm) {
  const ft = zKm / 0.0003048;
  const t = Math.max(0, Math.min(1, (ft - 1000) / 3000));
  return "hsl(" + Math.round(240 - 200 * t) + ",70%,40%)";
}

function fmtAge(s) {
  if (s === null || s === undefined) return "?";
  if (s < 120) return s.toFixed(0) + " s";
  if (s < 7200) return (s / 60).toFixed(0) + " min";
  return (s / 3600).toFixed(1) + " h";
}

function draw(snap) {
  ctx.clearRect(0, 0, canvas.width, canvas.height);
  drawGrid();
  drawAirport();
  drawWind(snap.wind);
  const tracks = new Map(snap.tracks.map(t => [t.hex, t.points]));
  let aircraftDrawn = 0, predictionsDrawn = 0, samplesDrawn = 0;
  for (const p of snap.predictions) {
    const hist = tracks.get(p.hex) || [];
    const last = hist.length ? hist[hist.length - 1] : null;
    let drew = false;
    p.samples.forEach((sample, i) => {
      if (!sample.length) return;
      ctx.strokeStyle = SAMPLE_COLOURS[i % SAMPLE_COLOURS.length];
      ctx.globalAlpha = 0.75; ctx.lineWidth = 1.5;
      ctx.beginPath();
      if (last) ctx.moveTo(sx(last.x_km), sy(last.y_km)); else ctx.moveTo(sx(sample[0].x_km), sy(sample[0].y_km));
      for (const q of sample) ctx.lineTo(sx(q.x_km), sy(q.y_km));
      ctx.stroke();
      for (const q of sample) { ctx.fillStyle = ctx.strokeStyle; ctx.fillRect(sx(q.x_km) - 1.5, sy(q.y_km) - 1.5, 3, 3); }
      ctx.globalAlpha = 1;
      samplesDrawn++; drew = true;
    });
    if (drew) predictionsDrawn++;
  }
  for (const a of snap.aircraft) {
    if (!a.runway_km) continue;
    const seen = snap.now - a.last_seen_unix;
    const stale = seen > snap.stale_after_s;
    const hex = (a.non_icao ? "~" : "") + a.address.toString(16).padStart(6, "0");
    const hist = tracks.get(hex) || [];
    ctx.globalAlpha = stale ? 0.35 : 1;
    if (hist.length > 1) {
      ctx.strokeStyle = "#777"; ctx.lineWidth = 2;
      ctx.beginPath(); ctx.moveTo(sx(hist[0].x_km), sy(hist[0].y_km));
      for (const q of hist.slice(1)) ctx.lineTo(sx(q.x_km), sy(q.y_km));
      ctx.stroke();
    }
    const [x, y, z] = a.runway_km;
    ctx.fillStyle = altColour(z);
    ctx.beginPath(); ctx.arc(sx(x), sy(y), 5, 0, 2 * Math.PI); ctx.fill();
    ctx.fillStyle = "#111"; ctx.font = "12px sans-serif";
    const alt = a.alt_baro === "ground" ? "gnd" : (a.alt_baro !== null && a.alt_baro !== undefined ? a.alt_baro + " ft" : "");
    ctx.fillText((a.flight || hex).trim() + " " + alt + (stale ? " (stale " + fmtAge(seen) + ")" : ""), sx(x) + 7, sy(y) - 6);
    ctx.globalAlpha = 1;
    aircraftDrawn++;
  }
  document.body.dataset.aircraftDrawn = aircraftDrawn;
  document.body.dataset.predictionsDrawn = predictionsDrawn;
  document.body.dataset.predictedTracksDrawn = samplesDrawn;
  document.body.dataset.updated = snap.seq;
  return { aircraftDrawn, predictionsDrawn };
}

function fillTables(snap, drawn) {
  document.getElementById("count-aircraft").textContent = drawn.aircraftDrawn;
  document.getElementById("count-predictions").textContent = drawn.predictionsDrawn;
  document.getElementById("samples").textContent = snap.samples_per_prediction || "N";
  const body = document.querySelector("#aircraft tbody");
  body.replaceChildren();
  for (const a of snap.aircraft) {
    const seen = snap.now - a.last_seen_unix;
    const tr = document.createElement("tr");
    if (seen > snap.stale_after_s) tr.className = "stale";
    const hex = (a.non_icao ? "~" : "") + a.address.toString(16).padStart(6, "0");
    for (const v of [hex, a.flight || "", a.alt_baro ?? "", a.gs !== null && a.gs !== undefined ? a.gs.toFixed(0) : "", seen.toFixed(0)]) {
      const td = document.createElement("td"); td.textContent = v; tr.appendChild(td);
    }
    body.appendChild(tr);
  }
  const acc = document.querySelector("#accuracy tbody");
  acc.replaceChildren();
  const rows = [];
  for (const b of snap.accuracy.hourly.slice(-6)) rows.push(["hour " + new Date(b.start * 1000).toISOString().slice(5, 13).replace("T", " ") + "Z", b]);
  for (const b of snap.accuracy.daily.slice(-3)) rows.push(["day " + new Date(b.start * 1000).toISOString().slice(0, 10), b]);
  for (const [label, b] of rows) {
    const tr = document.createElement("tr");
    for (const v of [label, b.windows, b.ade_km.toFixed(3), b.fde_km.toFixed(3)]) { const td = document.createElement("td"); td.textContent = v; tr.appendChild(td); }
    acc.appendChild(tr);
  }
  document.getElementById("pending").textContent = snap.accuracy.pending + " predictions waiting for their 120 s";
  const w = snap.wind;
  const windEl = document.getElementById("wind");
  if (w.status === "missing") {
    windEl.innerHTML = '<span class="warn">MISSING</span>: no usable METAR, the model assumes calm';
  } else {
    windEl.textContent = "from " + (w.from_deg ?? "VRB") + "\u00b0 at " + (w.speed_kt ?? "?") + " kt, METAR age " + fmtAge(w.age_s) + " ";
    if (w.status === "stale") { const s = document.createElement("span"); s.className = "warn"; s.textContent = "STALE"; windEl.appendChild(s); }
    if (w.raw) { const r = document.createElement("div"); r.textContent = w.raw; r.style.fontSize = "11px"; windEl.appendChild(r); }
  }
}

// The box's own state: a full store or a lost input is something the site must fix.
function showHealth(h) {
  const el = document.getElementById("health");
  const degraded = !!(h && h.degraded);
  el.hidden = !degraded;
  document.body.dataset.degraded = degraded ? "1" : "0";
  el.textContent = degraded ? "Degraded: " + h.reasons.join("; ") : "";
}

let lastOk = 0;
async function refresh() {
  try {
    const r = await fetch("api/snapshot", { cache: "no-store" });
    if (!r.ok) throw new Error("HTTP " + r.status);
    const snap = await r.json();
    const drawn = draw(snap);
    fillTables(snap, drawn);
    lastOk = Date.now();
    const age = Date.now() / 1000 - snap.now;
    const st = document.getElementById("status");
    st.textContent = "model " + (snap.model_id || "none") + ", snapshot " + snap.seq + ", " + drawn.aircraftDrawn + " aircraft, " + drawn.predictionsDrawn + " predicted" + (age > 5 ? " (snapshot " + fmtAge(age) + " old)" : "");
    st.className = age > 5 ? "stale" : "";
    showHealth(snap.health);
  } catch (e) {
    const st = document.getElementById("status");
    st.textContent = "daemon unreachable (" + e.message + ")" + (lastOk ? ", last update " + fmtAge((Date.now() - lastOk) / 1000) + " ago" : "");
    st.className = "stale";
  }
}

refresh();
setInterval(refresh, 1000);
