// trajaird live page: reads the site once from /api/site (field, runways, pattern sides,
// runway frame), then polls /api/snapshot once a second and draws it in the TrajAir runway
// frame (trajairnet.md 2.4). Plain JS and canvas, no library, no network beyond the daemon.
"use strict";

// Assumed pattern geometry (traffic pattern sides come from the site): downwind 0.75 nm
// (1.389 km) abeam the runway, crosswind/base legs 1 km beyond the ends, 1,000 ft above
// the field.
const NM_KM = 1.852;
const DOWNWIND_OFFSET_KM = 0.75 * NM_KM;
const LEG_EXTENSION_KM = 1.0;
const PATTERN_AGL_FT = 1000;
const RUNWAY_WIDTH_KM = 0.03;
// The smallest map text, in CSS px (a phone held at arm's length).
const MIN_FONT_CSS_PX = 11;
const SAMPLE_COLOURS = ["#d7301f", "#1f78b4", "#33a02c", "#ff7f00", "#6a3d9a", "#b15928", "#e7298a", "#1b9e77"];
const PATTERN_COLOURS = ["#8fb3d9", "#d9b38f", "#9cc98c", "#c99cc0", "#8cc9c2", "#c9c38c"];
// Conflict alert levels (the daemon's defaults; a configured level of another name is
// drawn in ALERT_OTHER_COLOUR).
const ALERT_COLOURS = { advisory: "#c9a000", caution: "#f07800", warning: "#d00000" };
const ALERT_OTHER_COLOUR = "#a000a0";

const canvas = document.getElementById("scene");
const ctx = canvas.getContext("2d");

let site = null;     // /api/site as the daemon sent it
let geo = null;      // what the page derives from it (runways, patterns, receiver, north)
let lastSnap = null; // redrawn on resize
let view = { xmin: -5.6, xmax: 5.6, ymin: -4.2, ymax: 4.2 };
let unit = 1;        // backing pixels per CSS pixel of the canvas

function sx(x) { return (x - view.xmin) / (view.xmax - view.xmin) * canvas.width; }
function sy(y) { return canvas.height - (y - view.ymin) / (view.ymax - view.ymin) * canvas.height; }
function kmPx() { return canvas.width / (view.xmax - view.xmin); }

function fmtFt(ft) { return Math.round(ft).toLocaleString("en-US"); }

// ---------------------------------------------------------------------------------------
// The site.

// The runway end opposite `ident`: number + 18 (mod 36), L and R swapped (as site.rs).
function oppositeIdent(ident) {
  const m = /^(\d{1,2})([LRC]?)$/.exec(ident);
  if (!m) return null;
  const n = parseInt(m[1], 10);
  if (n < 1 || n > 36) return null;
  const o = (n + 17) % 36 + 1;
  const suffix = { "": "", L: "R", R: "L", C: "C" }[m[2]];
  return String(o).padStart(2, "0") + suffix;
}

// Runways (pairs of ends, the frame runway first), each end's pattern, the receiver and
// north in the runway frame.
function siteGeometry(s) {
  const ends = s.runways
    .filter(r => typeof r.x_km === "number" && typeof r.y_km === "number")
    .map(r => ({ ident: r.ident, pattern: r.pattern, elevation_ft: r.elevation_ft, x: r.x_km, y: r.y_km }));
  const byIdent = new Map(ends.map(e => [e.ident, e]));
  const used = new Set();
  const runways = [];
  for (const e of ends) {
    if (used.has(e.ident)) continue;
    used.add(e.ident);
    const o = byIdent.get(oppositeIdent(e.ident));
    if (o && !used.has(o.ident)) { used.add(o.ident); runways.push([e, o]); } else runways.push([e]);
  }
  runways.sort((a, b) => (b.some(e => e.ident === s.frame.runway) ? 1 : 0) - (a.some(e => e.ident === s.frame.runway) ? 1 : 0));
  const patterns = [];
  for (const rw of runways) {
    if (rw.length !== 2) continue;
    for (const [e, o] of [[rw[0], rw[1]], [rw[1], rw[0]]]) {
      // Landing on e: flying from e's threshold towards o's. Left traffic is on the
      // pilot's left of that direction (+90 degrees, the frame's +y for runway 08 at KBTP).
      const len = Math.hypot(o.x - e.x, o.y - e.y);
      if (!(len > 0)) continue;
      const u = [(o.x - e.x) / len, (o.y - e.y) / len];
      const n = e.pattern === "right" ? [u[1], -u[0]] : [-u[1], u[0]];
      const at = (along, abeam) => [e.x + u[0] * along + n[0] * abeam, e.y + u[1] * along + n[1] * abeam];
      const far = len + LEG_EXTENSION_KM, near = -LEG_EXTENSION_KM, d = DOWNWIND_OFFSET_KM;
      patterns.push({
        end: e, side: e.pattern, normal: n,
        path: [at(0, 0), at(far, 0), at(far, d), at(near, d), at(near, 0), at(0, 0)],
        downwind_mid: at(len / 2, d),
        colour: PATTERN_COLOURS[patterns.length % PATTERN_COLOURS.length],
      });
    }
  }
  const a = s.frame.affine;
  const centre = [a[0][2], a[1][2]];
  const xb = s.frame.x_bearing_deg * Math.PI / 180;
  return {
    ends, runways, patterns, centre,
    receiver: s.receiver ? centre : null,
    // Due north in the frame: +x is at bearing xb, +y 90 degrees left of it.
    north: [Math.cos(xb), Math.sin(xb)],
    patternAltFt: s.field_elevation_ft + PATTERN_AGL_FT,
    rangeKm: (s.filters && s.filters.max_range_km) || 5,
  };
}

// The view: centred on the receiver (or the frame origin), at least TrajAir's 5 km around
// it, and wide enough for every runway and pattern; the canvas' aspect.
function fitView(g, aspect) {
  const [cx, cy] = g.centre;
  let hw = 5.6, hh = 4.2;
  const pts = g.ends.map(e => [e.x, e.y]);
  for (const p of g.patterns) pts.push(...p.path);
  for (const [x, y] of pts) { hw = Math.max(hw, Math.abs(x - cx) + 0.8); hh = Math.max(hh, Math.abs(y - cy) + 0.8); }
  if (hw / hh > aspect) hh = hw / aspect; else hw = hh * aspect;
  return { xmin: cx - hw, xmax: cx + hw, ymin: cy - hh, ymax: cy + hh };
}

function runwayName(rw) { return rw.map(e => e.ident).join("/"); }

// Title, header, the runway table and the legend, all from the site.
function showSite(s, g) {
  const names = g.runways.map(runwayName);
  const field = s.airport + (names.length === 1 ? " runway " : " runways ") + names.join(", ");
  document.title = "trajaird: " + field + " traffic and predictions";
  document.getElementById("title").textContent = field + ": traffic and 120 s predictions";
  document.body.dataset.airport = s.airport;
  document.body.dataset.runways = g.ends.map(e => e.ident).join(",");
  const body = document.querySelector("#runways tbody");
  body.replaceChildren();
  for (const e of g.ends) {
    const tr = document.createElement("tr");
    for (const v of [e.ident + (e.ident === s.frame.runway ? " (frame origin)" : ""), e.pattern + "-hand", fmtFt(e.elevation_ft)]) {
      const td = document.createElement("td"); td.textContent = v; tr.appendChild(td);
    }
    body.appendChild(tr);
  }
  const sides = g.ends.map(e => e.ident + " " + e.pattern).join(", ");
  const mixed = new Set(g.ends.map(e => e.pattern)).size > 1;
  const frameEnds = [s.frame.runway, s.frame.towards];
  const parts = [
    "Runway frame (km): origin at the runway " + s.frame.runway + " threshold, +x along the runway to the " +
      s.frame.towards + " threshold, +y 90\u00b0 left; north as the arrow shows. Grid 1 km; dashed circle: " +
      g.rangeKm + " km from the " + (g.receiver ? "receiver" : "frame origin (no receiver position configured)") + ".",
    "Traffic patterns as configured (" + sides + ") at " + fmtFt(PATTERN_AGL_FT) + " ft above the field (about " +
      fmtFt(g.patternAltFt) + " ft MSL), downwind 0.75 nm from the centreline, legs 1 km beyond the ends.",
    "The model was trained at " + (s.model_trained_at || "KBTP, left traffic on both runway ends") + ".",
  ];
  const mv = s.model_view || { mirror: false, z_shift_km: 0 };
  if (mv.mirror) {
    parts.push("Here runway " + frameEnds.join("/") + " has right-hand traffic both ways, so the model sees the frame mirrored (y and the wind's y) and its predictions are mirrored back.");
  } else if (mixed) {
    parts.push("Here the pattern sides are mixed, so the model predicts them as they are: a right-hand pattern is not what it learned.");
  }
  if (mv.z_shift_km && Math.abs(mv.z_shift_km) > 1e-9) {
    parts.push("Altitudes are shifted by " + fmtFt(mv.z_shift_km / 0.0003048) + " ft for the model (this field's elevation " + fmtFt(s.field_elevation_ft) + " ft against KBTP's 1,248 ft).");
  }
  parts.push("Lines: grey = observed track, coloured = predicted samples (+10 \u2026 +120 s). Faded = stale.");
  document.getElementById("legend").textContent = parts.join(" ");
}

// ---------------------------------------------------------------------------------------
// Labels: greedy placement, so that no two labels overlap.

function boxesIntersect(a, b) {
  const e = 0.01;
  return a.x < b.x + b.w - e && b.x < a.x + a.w - e && a.y < b.y + b.h - e && b.y < a.y + a.h - e;
}

function overlapArea(a, b) {
  const w = Math.min(a.x + a.w, b.x + b.w) - Math.max(a.x, b.x);
  const h = Math.min(a.y + a.h, b.y + b.h) - Math.max(a.y, b.y);
  return w > 0 && h > 0 ? w * h : 0;
}

// Screen directions tried around an anchor (degrees, 0 = right, 90 = up).
const DIRECTIONS = [0, 45, 90, 135, 180, 225, 270, 315];
const RINGS = 10;

class LabelLayout {
  constructor(width, height, u) {
    this.width = width; this.height = height; this.u = u;
    this.specs = []; this.obstacles = []; this.placed = []; this.dropped = 0;
  }

  // Something drawn that labels should not cover (a marker, the wind rose).
  obstacle(x, y, w, h, owner) { this.obstacles.push({ x, y, w, h, owner }); }

  // A label at anchor (backing px): `gap` px clear of it, preferably towards `prefer`
  // degrees; optional ones are left out when there is no free place.
  add(spec) {
    const size = Math.max(spec.sizeCss || 12, MIN_FONT_CSS_PX);
    const fontPx = size * this.u;
    const font = (spec.bold ? "bold " : "") + fontPx.toFixed(2) + "px sans-serif";
    ctx.font = font;
    const pad = 2 * this.u;
    const w = ctx.measureText(spec.text).width + 2 * pad;
    const h = fontPx * 1.25;
    this.specs.push(Object.assign({ prefer: 30, gap: 6 * this.u, optional: false, colour: "#111", alpha: 1 }, spec, { font, fontPx, pad, w, h }));
  }

  *candidates(s) {
    const order = DIRECTIONS.slice().sort((a, b) => angleDistance(a, s.prefer) - angleDistance(b, s.prefer));
    const step = Math.max(s.h * 0.8, 6 * this.u);
    for (let ring = 0; ring < RINGS; ring++) {
      const d = s.gap + ring * step;
      for (const deg of order) {
        const t = deg * Math.PI / 180;
        const c = Math.cos(t), sn = Math.sin(t);
        const px = s.anchor[0] + d * c, py = s.anchor[1] - d * sn;
        // The box's side or corner facing the anchor sits at (px, py).
        const hx = Math.round(c), hy = Math.round(sn);
        const box = { x: px + (hx - 1) * s.w / 2, y: py - (hy + 1) * s.h / 2, w: s.w, h: s.h };
        box.x = Math.round(box.x * 100) / 100; box.y = Math.round(box.y * 100) / 100;
        yield { box, ring };
      }
    }
  }

  inside(b) { return b.x >= 0 && b.y >= 0 && b.x + b.w <= this.width && b.y + b.h <= this.height; }

  // Places every label in the order added (earlier = more important).
  layout() {
    for (const s of this.specs) {
      let chosen = null, fallback = null, least = null;
      for (const c of this.candidates(s)) {
        if (!this.inside(c.box)) continue;
        if (this.placed.some(p => boxesIntersect(p.box, c.box))) {
          const area = this.placed.reduce((sum, p) => sum + overlapArea(p.box, c.box), 0);
          if (!least || area < least.area) least = Object.assign({ area }, c);
          continue;
        }
        if (this.obstacles.some(o => o.owner !== s.owner && boxesIntersect(o, c.box))) {
          if (!fallback) fallback = c;
          continue;
        }
        chosen = c;
        break;
      }
      chosen = chosen || fallback || (s.optional ? null : least);
      if (!chosen) { this.dropped++; continue; }
      this.placed.push(Object.assign({}, s, { box: chosen.box, ring: chosen.ring }));
    }
    return this.placed;
  }

  // Pairwise intersecting placed labels, counted after placement.
  overlaps() {
    let n = 0;
    for (let i = 0; i < this.placed.length; i++) {
      for (let j = i + 1; j < this.placed.length; j++) if (boxesIntersect(this.placed[i].box, this.placed[j].box)) n++;
    }
    return n;
  }

  // The smallest label font as rendered, in CSS px.
  minFontCssPx() {
    const cssPerBacking = canvas.clientWidth > 0 ? canvas.clientWidth / canvas.width : 1;
    return this.placed.reduce((m, p) => Math.min(m, p.fontPx * cssPerBacking), Infinity);
  }

  draw() {
    for (const p of this.placed) {
      const b = p.box;
      ctx.globalAlpha = p.alpha;
      if (p.ring > 0) {
        // Displaced: a thin leader from the anchor to the nearest point of the box.
        const nx = Math.max(b.x, Math.min(p.anchor[0], b.x + b.w));
        const ny = Math.max(b.y, Math.min(p.anchor[1], b.y + b.h));
        ctx.strokeStyle = "#666"; ctx.lineWidth = Math.max(1, 0.8 * this.u);
        ctx.beginPath(); ctx.moveTo(p.anchor[0], p.anchor[1]); ctx.lineTo(nx, ny); ctx.stroke();
      }
      ctx.fillStyle = "rgba(255,255,255,0.8)";
      ctx.fillRect(b.x, b.y, b.w, b.h);
      ctx.font = p.font; ctx.textBaseline = "middle"; ctx.textAlign = "left";
      ctx.fillStyle = p.colour;
      ctx.fillText(p.text, b.x + p.pad, b.y + b.h / 2);
      ctx.globalAlpha = 1;
    }
    ctx.textBaseline = "alphabetic";
  }
}

function angleDistance(a, b) {
  const d = Math.abs(((a - b) % 360 + 360) % 360);
  return Math.min(d, 360 - d);
}

// ---------------------------------------------------------------------------------------
// Drawing.

// Backing store = displayed size x devicePixelRatio (capped); the aspect is the style's
// (4:3, square on a phone).
function fitCanvas() {
  const cssW = canvas.clientWidth || 960, cssH = canvas.clientHeight || cssW * 0.75;
  const dpr = Math.min(Math.max(window.devicePixelRatio || 1, 1), 3);
  const w = Math.round(cssW * dpr), h = Math.round(cssH * dpr);
  if (canvas.width !== w || canvas.height !== h) { canvas.width = w; canvas.height = h; }
  unit = canvas.clientWidth > 0 ? canvas.width / canvas.clientWidth : 1;
  if (geo) view = fitView(geo, canvas.width / canvas.height);
}

function drawGrid(labels) {
  const u = unit;
  ctx.strokeStyle = "#eee";
  ctx.lineWidth = Math.max(1, u);
  for (let x = Math.ceil(view.xmin); x <= view.xmax; x++) { ctx.beginPath(); ctx.moveTo(sx(x), 0); ctx.lineTo(sx(x), canvas.height); ctx.stroke(); }
  for (let y = Math.ceil(view.ymin); y <= view.ymax; y++) { ctx.beginPath(); ctx.moveTo(0, sy(y)); ctx.lineTo(canvas.width, sy(y)); ctx.stroke(); }
  const [cx, cy] = geo.centre;
  ctx.strokeStyle = "#ccd";
  ctx.setLineDash([4 * u, 4 * u]);
  ctx.beginPath(); ctx.arc(sx(cx), sy(cy), geo.rangeKm * kmPx(), 0, 2 * Math.PI); ctx.stroke();
  ctx.setLineDash([]);
  // North arrow, top right.
  const len = 28 * u, ax = canvas.width - 34 * u, ay = 40 * u;
  const [nx, ny] = geo.north;
  const tip = [ax + nx * len / 2, ay - ny * len / 2], tail = [ax - nx * len / 2, ay + ny * len / 2];
  ctx.strokeStyle = "#333"; ctx.fillStyle = "#333"; ctx.lineWidth = 1.5 * u;
  ctx.beginPath(); ctx.moveTo(tail[0], tail[1]); ctx.lineTo(tip[0], tip[1]); ctx.stroke();
  arrowHead(tip, Math.atan2(tip[1] - tail[1], tip[0] - tail[0]), 8 * u);
  labels.obstacle(ax - len / 2 - 2 * u, ay - len / 2 - 2 * u, len + 4 * u, len + 4 * u, "north");
  labels.add({ text: "N", bold: true, sizeCss: 13, anchor: tip, prefer: Math.atan2(ny, nx) * 180 / Math.PI, gap: 4 * u, owner: "north" });
  // Scale bar, bottom left.
  const bx = 14 * u, by = canvas.height - 14 * u;
  ctx.fillStyle = "#555";
  ctx.fillRect(bx, by, kmPx(), 3 * u);
  labels.obstacle(bx, by - u, kmPx(), 5 * u, "scale");
  labels.add({ text: "1 km", sizeCss: 11, colour: "#444", anchor: [bx + kmPx() / 2, by], prefer: 90, gap: 3 * u, owner: "scale" });
}

function arrowHead(tip, angle, size) {
  ctx.beginPath(); ctx.moveTo(tip[0], tip[1]);
  ctx.lineTo(tip[0] - size * Math.cos(angle - 0.4), tip[1] - size * Math.sin(angle - 0.4));
  ctx.lineTo(tip[0] - size * Math.cos(angle + 0.4), tip[1] - size * Math.sin(angle + 0.4));
  ctx.closePath(); ctx.fill();
}

// Each runway end's traffic pattern.
function drawPatterns(labels) {
  const u = unit, narrow = canvas.clientWidth < 600;
  for (const p of geo.patterns) {
    ctx.strokeStyle = p.colour; ctx.lineWidth = 2 * u; ctx.setLineDash([8 * u, 5 * u]);
    ctx.beginPath(); ctx.moveTo(sx(p.path[0][0]), sy(p.path[0][1]));
    for (const q of p.path.slice(1)) ctx.lineTo(sx(q[0]), sy(q[1]));
    ctx.stroke(); ctx.setLineDash([]);
    const text = narrow ? p.end.ident + " " + p.side + " " + fmtFt(geo.patternAltFt) + " ft"
      : "RWY " + p.end.ident + " " + p.side + " traffic (" + fmtFt(geo.patternAltFt) + " ft)";
    // Pattern names are the least important text: left out where there is no room.
    labels.add({ text, sizeCss: 11, colour: shade(p.colour), anchor: [sx(p.downwind_mid[0]), sy(p.downwind_mid[1])],
      prefer: Math.atan2(p.normal[1], p.normal[0]) * 180 / Math.PI, gap: 3 * u, optional: true, order: 3 });
  }
}

// The runways (over the tracks, under the aircraft), their end idents and the receiver.
function drawRunways(labels) {
  const u = unit;
  const w = Math.max(RUNWAY_WIDTH_KM * kmPx(), 4 * u);
  ctx.strokeStyle = "#333"; ctx.fillStyle = "#333"; ctx.lineCap = "butt";
  for (const rw of geo.runways) {
    if (rw.length === 2) {
      ctx.lineWidth = w;
      ctx.beginPath(); ctx.moveTo(sx(rw[0].x), sy(rw[0].y)); ctx.lineTo(sx(rw[1].x), sy(rw[1].y)); ctx.stroke();
    }
    for (const e of rw) {
      const o = rw.find(q => q !== e);
      // The ident beyond its end of the runway, on the approach side.
      const prefer = o ? Math.atan2(e.y - o.y, e.x - o.x) * 180 / Math.PI : 90;
      if (!o) { ctx.beginPath(); ctx.arc(sx(e.x), sy(e.y), 3 * u, 0, 2 * Math.PI); ctx.fill(); }
      labels.add({ text: e.ident, bold: true, sizeCss: 13, colour: "#222", anchor: [sx(e.x), sy(e.y)], prefer, gap: w / 2 + 3 * u, order: 1 });
    }
  }
  if (geo.receiver) {
    const [x, y] = [sx(geo.receiver[0]), sy(geo.receiver[1])];
    ctx.fillStyle = "#555";
    ctx.fillRect(x - 3 * u, y - 3 * u, 6 * u, 6 * u);
    labels.obstacle(x - 4 * u, y - 4 * u, 8 * u, 8 * u, "receiver");
    labels.add({ text: "receiver", sizeCss: 11, colour: "#333", anchor: [x, y], prefer: 90, gap: 6 * u, owner: "receiver", order: 1 });
  }
}

// A darker tone of a pattern colour for its text.
function shade(hex) {
  const v = parseInt(hex.slice(1), 16);
  const f = c => Math.round(c * 0.55).toString(16).padStart(2, "0");
  return "#" + f(v >> 16) + f((v >> 8) & 255) + f(v & 255);
}

function drawWind(wind, labels) {
  const u = unit;
  const r = Math.min(40, Math.max(20, canvas.clientWidth * 0.045)) * u;
  const cx = r + 12 * u, cy = r + 12 * u;
  ctx.strokeStyle = "#999"; ctx.lineWidth = Math.max(1, u);
  ctx.beginPath(); ctx.arc(cx, cy, r, 0, 2 * Math.PI); ctx.stroke();
  labels.obstacle(cx - r, cy - r, 2 * r, 2 * r, "wind");
  labels.add({ text: "wind (" + wind.status + ")", sizeCss: 11, colour: "#333", anchor: [cx, cy + r], prefer: 270, gap: 2 * u, owner: "wind" });
  const speed = Math.hypot(wind.x_mps, wind.y_mps);
  if (speed < 0.01) {
    labels.add({ text: "calm", sizeCss: 11, colour: "#333", anchor: [cx, cy], prefer: 270, gap: 0, owner: "wind" });
    return;
  }
  // Air-mass velocity: the arrow points where the air goes.
  const scale = Math.min(1, speed / 10) * r / speed;
  const ex = cx + wind.x_mps * scale, ey = cy - wind.y_mps * scale;
  ctx.strokeStyle = wind.status === "fresh" ? "#0a6" : "#c60"; ctx.lineWidth = 3 * u;
  ctx.beginPath(); ctx.moveTo(cx, cy); ctx.lineTo(ex, ey); ctx.stroke();
  ctx.fillStyle = ctx.strokeStyle;
  arrowHead([ex, ey], Math.atan2(ey - cy, ex - cx), 9 * u);
}

function altColour(zKm) {
  const ft = zKm / 0.0003048 - (site ? site.field_elevation_ft - 1248 : 0);
  const t = Math.max(0, Math.min(1, (ft - 1000) / 3000));
  return "hsl(" + Math.round(240 - 200 * t) + ",70%,40%)";
}

function fmtAge(s) {
  if (s === null || s === undefined) return "?";
  if (s < 120) return s.toFixed(0) + " s";
  if (s < 7200) return (s / 60).toFixed(0) + " min";
  return (s / 3600).toFixed(1) + " h";
}

function hexOf(a) { return (a.non_icao ? "~" : "") + a.address.toString(16).padStart(6, "0"); }

function draw(snap) {
  fitCanvas();
  const u = unit;
  ctx.clearRect(0, 0, canvas.width, canvas.height);
  ctx.lineCap = "butt";
  const labels = new LabelLayout(canvas.width, canvas.height, u);
  drawGrid(labels);
  drawWind(snap.wind, labels);
  drawPatterns(labels);
  const tracks = new Map(snap.tracks.map(t => [t.hex, t.points]));
  let aircraftDrawn = 0, predictionsDrawn = 0, samplesDrawn = 0;
  for (const p of snap.predictions) {
    const hist = tracks.get(p.hex) || [];
    const last = hist.length ? hist[hist.length - 1] : null;
    let drew = false;
    p.samples.forEach((sample, i) => {
      if (!sample.length) return;
      ctx.strokeStyle = SAMPLE_COLOURS[i % SAMPLE_COLOURS.length];
      ctx.globalAlpha = 0.75; ctx.lineWidth = 1.5 * u;
      ctx.beginPath();
      if (last) ctx.moveTo(sx(last.x_km), sy(last.y_km)); else ctx.moveTo(sx(sample[0].x_km), sy(sample[0].y_km));
      for (const q of sample) ctx.lineTo(sx(q.x_km), sy(q.y_km));
      ctx.stroke();
      for (const q of sample) { ctx.fillStyle = ctx.strokeStyle; ctx.fillRect(sx(q.x_km) - 1.5 * u, sy(q.y_km) - 1.5 * u, 3 * u, 3 * u); }
      ctx.globalAlpha = 1;
      samplesDrawn++; drew = true;
    });
    if (drew) predictionsDrawn++;
  }
  // Fresh aircraft get the better label places.
  const shown = snap.aircraft.filter(a => a.runway_km).map(a => {
    const seen = snap.now - a.last_seen_unix;
    return { a, seen, stale: seen > snap.stale_after_s };
  });
  shown.sort((p, q) => (p.stale - q.stale) || (p.seen - q.seen));
  for (const { a, stale } of shown) {
    const hist = tracks.get(hexOf(a)) || [];
    if (hist.length < 2) continue;
    ctx.globalAlpha = stale ? 0.35 : 1;
    ctx.strokeStyle = "#777"; ctx.lineWidth = 2 * u;
    ctx.beginPath(); ctx.moveTo(sx(hist[0].x_km), sy(hist[0].y_km));
    for (const q of hist.slice(1)) ctx.lineTo(sx(q.x_km), sy(q.y_km));
    ctx.stroke();
    ctx.globalAlpha = 1;
  }
  drawRunways(labels);
  const alertsDrawn = drawAlerts(snap, shown, labels);
  for (const { a, seen, stale } of shown) {
    const hex = hexOf(a);
    ctx.globalAlpha = stale ? 0.35 : 1;
    const [x, y, z] = a.runway_km;
    const r = 5 * u;
    ctx.fillStyle = altColour(z);
    ctx.beginPath(); ctx.arc(sx(x), sy(y), r, 0, 2 * Math.PI); ctx.fill();
    ctx.globalAlpha = 1;
    labels.obstacle(sx(x) - r, sy(y) - r, 2 * r, 2 * r, hex);
    const alt = a.alt_baro === "ground" ? "gnd" : (a.alt_baro !== null && a.alt_baro !== undefined ? a.alt_baro + " ft" : "");
    labels.add({ text: ((a.flight || hex).trim() + " " + alt).trim() + (stale ? " (stale " + fmtAge(seen) + ")" : ""),
      sizeCss: 12, colour: "#111", alpha: stale ? 0.6 : 1, anchor: [sx(x), sy(y)], prefer: 30, gap: r + 3 * u, owner: hex, order: 2 });
    aircraftDrawn++;
  }
  // Importance: map furniture, runway idents and the receiver, aircraft, pattern names.
  labels.specs = labels.specs.map((s, i) => [s, i]).sort((p, q) => ((p[0].order || 0) - (q[0].order || 0)) || (p[1] - q[1])).map(p => p[0]);
  labels.layout();
  labels.draw();
  const d = document.body.dataset;
  d.aircraftDrawn = aircraftDrawn;
  d.alertsDrawn = alertsDrawn.length;
  d.alertLevels = alertsDrawn.join(" ");
  d.predictionsDrawn = predictionsDrawn;
  d.predictedTracksDrawn = samplesDrawn;
  d.labelsDrawn = labels.placed.length;
  d.labelsDropped = labels.dropped;
  d.labelOverlaps = labels.overlaps();
  d.minFontPx = (Math.floor(labels.minFontCssPx() * 10) / 10).toFixed(1);
  d.canvasCssPx = canvas.clientWidth;
  d.canvasCssHeightPx = canvas.clientHeight;
  d.canvasBackingPx = canvas.width;
  listLabels(labels.placed);
  d.updated = snap.seq;
  return { aircraftDrawn, predictionsDrawn };
}

// An alert's probability as shown: the calibrated one (an observed frequency) when the
// level has a calibration for the model, else the share of futures, marked as such.
function alertChance(al) {
  if (al.calibrated_probability !== null && al.calibrated_probability !== undefined) {
    return Math.round(al.calibrated_probability * 100) + "%";
  }
  return Math.round(al.probability * 100) + "% of futures";
}

// Each alerted pair: a line between the two aircraft in the level's colour, labelled with
// the level, the probability and the predicted seconds to loss. Returns the levels drawn.
function drawAlerts(snap, shown, labels) {
  const u = unit;
  const at = new Map(shown.map(({ a }) => [hexOf(a), a.runway_km]));
  const drawn = [];
  for (const al of snap.alerts || []) {
    const pa = at.get(al.hex_a), pb = at.get(al.hex_b);
    if (!pa || !pb) continue;
    const colour = ALERT_COLOURS[al.level] || ALERT_OTHER_COLOUR;
    ctx.strokeStyle = colour; ctx.lineWidth = 3 * u; ctx.setLineDash([8 * u, 4 * u]);
    ctx.beginPath(); ctx.moveTo(sx(pa[0]), sy(pa[1])); ctx.lineTo(sx(pb[0]), sy(pb[1])); ctx.stroke();
    ctx.setLineDash([]);
    const mid = [(sx(pa[0]) + sx(pb[0])) / 2, (sy(pa[1]) + sy(pb[1])) / 2];
    const loss = al.time_to_loss_s === null || al.time_to_loss_s === undefined ? "" : ", loss in " + al.time_to_loss_s + " s";
    labels.add({ text: al.level + " " + alertChance(al) + loss, sizeCss: 13, colour, alpha: 1,
      anchor: mid, prefer: 330, gap: 6 * u, owner: "alert-" + al.hex_a + "-" + al.hex_b, order: 1 });
    drawn.push(al.level);
  }
  return drawn;
}

function fillAlerts(snap) {
  const body = document.querySelector("#alerts tbody");
  body.replaceChildren();
  for (const al of snap.alerts || []) {
    const tr = document.createElement("tr");
    tr.style.color = ALERT_COLOURS[al.level] || ALERT_OTHER_COLOUR;
    const closest = Math.round(al.closest_horizontal_m) + " m / " + Math.round(al.closest_vertical_m / 0.3048) + " ft in " + al.closest_t_s + " s";
    const cal = al.calibrated_probability === null || al.calibrated_probability === undefined ? "" : Math.round(al.calibrated_probability * 100) + "%";
    for (const v of [al.hex_a + " " + al.hex_b, al.level, Math.round(al.probability * 100) + "%", cal, al.time_to_loss_s ?? "", closest]) {
      const td = document.createElement("td"); td.textContent = v; tr.appendChild(td);
    }
    body.appendChild(tr);
  }
  document.getElementById("count-alerts").textContent = (snap.alerts || []).length;
}

// The ACAS RA reports of the last 10 minutes, newest first (at most 10 rows).
function fillAcas(snap) {
  const body = document.querySelector("#acas tbody");
  body.replaceChildren();
  const ras = (snap.acas || []).slice(-10).reverse();
  for (const r of ras) {
    const tr = document.createElement("tr");
    const what = (r.rat ? "terminated " : "") + r.advisory + (r.active ? " (" + r.active + ")" : "") + (r.mte ? ", multiple threats" : "");
    let threat = "";
    if (r.threat_address !== null && r.threat_address !== undefined) threat = r.threat_address.toString(16).padStart(6, "0");
    else if (r.threat_range_nm !== null && r.threat_range_nm !== undefined) threat = r.threat_range_nm + " nm" + (r.threat_bearing_deg !== null ? " at " + r.threat_bearing_deg + "\u00b0" : "") + (r.threat_altitude_ft !== null ? ", " + r.threat_altitude_ft + " ft" : "");
    const time = new Date(r.time * 1000).toISOString().slice(11, 19) + "Z";
    for (const v of [time, r.address.toString(16).padStart(6, "0"), what, threat]) {
      const td = document.createElement("td"); td.textContent = v; tr.appendChild(td);
    }
    body.appendChild(tr);
  }
  document.getElementById("count-acas").textContent = (snap.acas || []).length;
  document.body.dataset.acasShown = ras.length;
}

// The map's labels as text, for a screen reader and for the page test: each with its box
// (x y w h) and font size in CSS px.
function listLabels(placed) {
  const css = canvas.clientWidth > 0 ? canvas.clientWidth / canvas.width : 1;
  const r = v => (v * css).toFixed(1);
  const items = placed.map(p => {
    const li = document.createElement("li");
    li.textContent = p.text;
    li.dataset.box = [p.box.x, p.box.y, p.box.w, p.box.h].map(r).join(" ");
    li.dataset.fontCssPx = r(p.fontPx);
    return li;
  });
  document.getElementById("map-labels").replaceChildren(...items);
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
    for (const v of [hexOf(a), a.flight || "", a.alt_baro ?? "", a.gs !== null && a.gs !== undefined ? a.gs.toFixed(0) : "", seen.toFixed(0)]) {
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

// The site, once; until it has come the page retries on every refresh.
async function loadSite() {
  const r = await fetch("api/site", { cache: "no-store" });
  if (!r.ok) throw new Error("site: HTTP " + r.status);
  const s = await r.json();
  const g = siteGeometry(s);
  site = s; geo = g;
  showSite(s, g);
  document.body.dataset.siteLoaded = "1";
}

let lastOk = 0;
async function refresh() {
  const st = document.getElementById("status");
  try {
    if (!site) await loadSite();
    const r = await fetch("api/snapshot", { cache: "no-store" });
    if (!r.ok) throw new Error("HTTP " + r.status);
    const snap = await r.json();
    lastSnap = snap;
    const drawn = draw(snap);
    fillTables(snap, drawn);
    fillAlerts(snap);
    fillAcas(snap);
    lastOk = Date.now();
    const age = Date.now() / 1000 - snap.now;
    st.textContent = "model " + (snap.model_id || "none") + ", snapshot " + snap.seq + ", " + drawn.aircraftDrawn + " aircraft, " + drawn.predictionsDrawn + " predicted" + (age > 5 ? " (snapshot " + fmtAge(age) + " old)" : "");
    st.className = age > 5 ? "stale" : "";
    showHealth(snap.health);
  } catch (e) {
    st.textContent = "daemon unreachable (" + e.message + ")" + (lastOk ? ", last update " + fmtAge((Date.now() - lastOk) / 1000) + " ago" : "") + (site ? "" : ", retrying");
    st.className = "stale";
  }
}

window.addEventListener("resize", () => { if (lastSnap && geo) draw(lastSnap); });

refresh();
setInterval(refresh, 1000);
