// searchtrack mission viewer: plays back one recorded mission on a canvas.
//
// Plain ES2020 with no dependencies. Everything comes from the JSON element
// #searchtrack-data that searchtrack.viz.html.write_html fills: the mission's arrays
// (zlib-compressed, base64, inflated here with the browser's DecompressionStream), its
// metrics, and the shared look of searchtrack.viz.style (colours, belief scale, legend).
//
// World → canvas. The canvas shows exactly the map's extent [x0, x0 + W] × [y0, y0 + H]
// (x0, y0: map origin [m]; W, H: map width and height [m]) at one scale s [CSS px per m] on
// both axes, x to the right and y up. The world point (x, y) is drawn at
//     px = (x − x0) · s,    py = (y0 + H − y) · s
// CSS pixels from the top-left corner of the canvas's bounding box (the canvas has no border
// or padding), and s = box.width / W = box.height / H. searchtrack.worldToCanvas(x, y) gives
// [px, py]; add box.left, box.top for page coordinates.
//
// Time. The view at time t shows the last recorded step at or before t (as Replay.step_at),
// and the last belief frame at or before t.
//
// API (window.searchtrack):
//     ready            Promise, resolved once the data is decoded and the first frame drawn
//     seek(t)          show time t [s] (clipped to the mission); returns the time shown
//     time()           the time shown [s]
//     worldToCanvas(x, y), canvasToWorld(px, py)   the transform above
//     play(), pause(), playing(), setSpeed(x)      x: simulated seconds per second
//     setLayer(name, on)                           belief, footprints, paths, tracks, ...
//     stepAt(t), footprint(agent, t)               step index; sensor footprint outline [m]
//     data                                         the decoded mission (typed arrays)
"use strict";

(() => {
  const DTYPES = {
    u1: Uint8Array,
    i2: Int16Array,
    i4: Int32Array,
    f4: Float32Array,
    f8: Float64Array,
  };
  const SPEEDS = [1, 5, 10, 30, 100]; // simulated seconds per second
  const DEFAULT_SPEED = 10;
  const EPS_S = 1e-9; // as Replay.step_at: a time equal to a step's shows that step
  const AGENT_R_PX = 6;
  const TARGET_R_PX = 6;
  const STAR_R_PX = 8;
  const CROSS_R_PX = 5;
  const HOVER_PX = 10;
  const FREE_COLOUR = "#39434f"; // free space when the belief layer is off
  const DARK_HALO = "rgba(0, 0, 0, 0.5)";
  const LIGHT_HALO = "rgba(255, 255, 255, 0.6)";
  const LAYERS = [
    ["belief", "belief"],
    ["footprints", "footprints"],
    ["paths", "paths"],
    ["tracks", "tracks"],
    ["reports", "reports"],
    ["assignments", "assignments"],
  ];

  let resolveReady;
  let rejectReady;
  const ready = new Promise((resolve, reject) => {
    resolveReady = resolve;
    rejectReady = reject;
  });
  ready.catch(() => {}); // a failure is shown on the page and logged once, by showError

  const view = {
    t: 0,
    step: 0,
    playing: false,
    speed: DEFAULT_SPEED,
    lastFrameMs: null,
    scale: 1, // CSS px per metre
    dpr: 1,
    mouse: null, // [px, py] over the canvas, or null
    layers: Object.fromEntries(LAYERS.map(([key]) => [key, true])),
  };
  let D = null; // the decoded mission
  let S = null; // the shared style
  const el = {};
  const cache = { beliefFrame: -1, beliefCanvas: null, mapCanvas: null, lut: null };

  // ------------------------------------------------------------------ decoding
  async function inflate(b64) {
    const text = atob(b64);
    const bytes = new Uint8Array(text.length);
    for (let i = 0; i < text.length; i++) bytes[i] = text.charCodeAt(i);
    const stream = new Blob([bytes]).stream().pipeThrough(new DecompressionStream("deflate"));
    return new Response(stream).arrayBuffer();
  }

  async function decodeArray(name, spec) {
    const Type = DTYPES[spec.dtype];
    if (!Type) throw new Error(`array ${name}: unknown dtype ${spec.dtype}`);
    const values = new Type(await inflate(spec.z));
    const size = spec.shape.reduce((a, b) => a * b, 1);
    if (values.length !== size) {
      throw new Error(`array ${name}: ${values.length} values, expected ${size}`);
    }
    return values;
  }

  // A grid's placement as the replay's meta gives it: origin [m], cell size [m], shape.
  function gridOf(g) {
    return {
      x0: g.origin_m[0],
      y0: g.origin_m[1],
      res: g.resolution_m,
      rows: g.shape[0],
      cols: g.shape[1],
    };
  }

  async function decode(payload) {
    if (typeof DecompressionStream === "undefined") {
      throw new Error(
        "This browser lacks DecompressionStream; open the viewer in a current " +
          "Chrome, Edge, Firefox (113+) or Safari (16.4+).",
      );
    }
    const names = Object.keys(payload.arrays);
    const values = await Promise.all(names.map((n) => decodeArray(n, payload.arrays[n])));
    const a = Object.fromEntries(names.map((n, i) => [n, values[i]]));
    const shape = Object.fromEntries(names.map((n) => [n, payload.arrays[n].shape]));
    const m = payload.meta;
    const d = {
      meta: m,
      metrics: payload.metrics,
      a,
      shape,
      nSteps: a.t.length,
      nAgents: m.n_agents,
      nTargets: m.n_targets,
      map: gridOf(m.map),
      belief: gridOf(m.belief),
    };
    d.map.w = d.map.cols * d.map.res;
    d.map.h = d.map.rows * d.map.res;
    // Each agent's assignment rows, in time order (the table is recorded in time order).
    d.assignmentsOf = Array.from({ length: d.nAgents }, () => []);
    a.assign_agent.forEach((agent, i) => d.assignmentsOf[agent]?.push(i));
    return d;
  }

  // ------------------------------------------------------------------ geometry and time
  function worldToCanvas(x, y) {
    return [(x - D.map.x0) * view.scale, (D.map.y0 + D.map.h - y) * view.scale];
  }

  function canvasToWorld(px, py) {
    return [D.map.x0 + px / view.scale, D.map.y0 + D.map.h - py / view.scale];
  }

  /** Index of the last element of the sorted array `times` at or before t (−1: none). */
  function lastAtOrBefore(times, t, lo = 0, hi = times.length) {
    while (lo < hi) {
      const mid = (lo + hi) >> 1;
      if (times[mid] <= t + EPS_S) lo = mid + 1;
      else hi = mid;
    }
    return lo - 1;
  }

  function stepAt(t) {
    return Math.max(0, Math.min(D.nSteps - 1, lastAtOrBefore(D.a.t, t)));
  }

  function agentXY(step, agent) {
    const i = (step * D.nAgents + agent) * 2;
    return [D.a.agent_xy[i], D.a.agent_xy[i + 1]];
  }

  function targetXY(step, target) {
    const i = (step * D.nTargets + target) * 2;
    return [D.a.target_xy[i], D.a.target_xy[i + 1]];
  }

  function agentColour(agent) {
    return S.agent_colours[agent % S.agent_colours.length];
  }

  /**
   * Outline [[x, y], …] of what a sensor at `xy` sees: along each of S.footprint_rays rays, up
   * to `range` or to the first obstacle cell, sampled every half map cell [m]. A port of
   * searchtrack.viz.style.footprint_polygon (same rays, samples and cell rounding).
   */
  function footprintPolygon(xy, range, occlusion) {
    const rays = S.footprint_rays;
    const { x0, y0, res, rows, cols } = D.map;
    const occ = D.a.map_occupied;
    const step = 0.5 * res;
    const nSamples = Math.ceil(range / step);
    const out = new Array(rays);
    for (let k = 0; k < rays; k++) {
      const ang = k * ((2 * Math.PI) / rays);
      const dx = Math.cos(ang);
      const dy = Math.sin(ang);
      let reach = range;
      if (occlusion) {
        for (let j = 1; j <= nSamples; j++) {
          const s = Math.min(j * step, range);
          const col = Math.floor((xy[0] + s * dx - x0) / res);
          const row = Math.floor((xy[1] + s * dy - y0) / res);
          const inside = row >= 0 && row < rows && col >= 0 && col < cols;
          if (!inside || occ[row * cols + col]) {
            reach = j > 1 ? Math.min((j - 1) * step, range) : 0;
            break;
          }
        }
      }
      out[k] = [xy[0] + reach * dx, xy[1] + reach * dy];
    }
    return out;
  }

  function footprintAt(agent, t) {
    const xy = agentXY(stepAt(t), agent);
    return footprintPolygon(xy, D.a.range_m[agent], D.meta.occlusion);
  }

  /** Semi-axes [m] and angle [rad, from +x, counter-clockwise] of the 2σ ellipse. */
  function ellipse2Sigma(pxx, pxy, pyy) {
    const mid = 0.5 * (pxx + pyy);
    const rad = Math.hypot(0.5 * (pxx - pyy), pxy);
    const major = Math.max(mid + rad, 0);
    const minor = Math.max(mid - rad, 0);
    return [2 * Math.sqrt(major), 2 * Math.sqrt(minor), 0.5 * Math.atan2(2 * pxy, pxx - pyy)];
  }

  // ------------------------------------------------------------------ colours
  function hexRGB(colour) {
    const c = colour.replace("#", "");
    return [0, 2, 4].map((i) => parseInt(c.slice(i, i + 2), 16));
  }

  /** 256 × RGB: the colour of each stored belief value v (p = v / 255), as style.belief_rgb. */
  function beliefLUT() {
    const xs = S.belief_stops.map((s) => s[0]);
    const cs = S.belief_stops.map((s) => hexRGB(s[1]));
    const lut = new Uint8Array(256 * 3);
    for (let v = 0; v < 256; v++) {
      const p = Math.min(Math.max(v / 255, xs[0]), xs[xs.length - 1]);
      let j = 0;
      while (j < xs.length - 2 && p > xs[j + 1]) j++;
      const f = xs[j + 1] > xs[j] ? (p - xs[j]) / (xs[j + 1] - xs[j]) : 0;
      for (let c = 0; c < 3; c++) {
        lut[v * 3 + c] = Math.round(cs[j][c] + f * (cs[j + 1][c] - cs[j][c]));
      }
    }
    return lut;
  }

  /** An offscreen canvas of `cols` × `rows` pixels, row 0 of the grid at the bottom. */
  function gridCanvas(rows, cols, fill) {
    const c = document.createElement("canvas");
    c.width = cols;
    c.height = rows;
    const g = c.getContext("2d");
    const img = g.createImageData(cols, rows);
    for (let r = 0; r < rows; r++) {
      for (let q = 0; q < cols; q++) fill(r, q, img.data, ((rows - 1 - r) * cols + q) * 4);
    }
    g.putImageData(img, 0, 0);
    return c;
  }

  function mapCanvas() {
    if (!cache.mapCanvas) {
      const [r, g, b] = hexRGB(S.obstacle);
      const occ = D.a.map_occupied;
      const cols = D.map.cols;
      cache.mapCanvas = gridCanvas(D.map.rows, cols, (row, col, px, o) => {
        if (!occ[row * cols + col]) return;
        px[o] = r;
        px[o + 1] = g;
        px[o + 2] = b;
        px[o + 3] = 255;
      });
    }
    return cache.mapCanvas;
  }

  function beliefCanvas(frame) {
    if (cache.beliefFrame !== frame) {
      const { rows, cols } = D.belief;
      const cells = D.a.belief_cells;
      const p = D.a.belief_p;
      const base = frame * rows * cols;
      const lut = cache.lut;
      cache.beliefCanvas = gridCanvas(rows, cols, (row, col, px, o) => {
        const i = row * cols + col;
        if (!cells[i]) return;
        const v = p[base + i] * 3;
        px[o] = lut[v];
        px[o + 1] = lut[v + 1];
        px[o + 2] = lut[v + 2];
        px[o + 3] = 255;
      });
      cache.beliefFrame = frame;
    }
    return cache.beliefCanvas;
  }

  // ------------------------------------------------------------------ symbols (canvas px)
  /** Relative luminance in [0, 1] of "#rrggbb" (sRGB weights, no gamma: enough to choose
   * a contrasting halo). */
  function luminance(colour) {
    const [r, g, b] = hexRGB(colour);
    return (0.2126 * r + 0.7152 * g + 0.0722 * b) / 255;
  }

  /** Stroke the current path a little wider in a colour that contrasts with `colour`, so that
   * a line stays visible on both the light and the dark parts of the belief. */
  function strokeHalo(ctx, width, colour) {
    ctx.save();
    ctx.setLineDash([]);
    ctx.strokeStyle = luminance(colour) < 0.35 ? LIGHT_HALO : DARK_HALO;
    ctx.lineWidth = width + 1.5;
    ctx.stroke();
    ctx.restore();
  }

  function drawAgent(ctx, px, py, colour, highlight = false) {
    ctx.beginPath();
    ctx.arc(px, py, AGENT_R_PX, 0, 2 * Math.PI);
    ctx.fillStyle = colour;
    ctx.fill();
    ctx.lineWidth = 1.5;
    ctx.strokeStyle = highlight ? "#ffd84a" : "#ffffff";
    ctx.stroke();
  }

  function drawTarget(ctx, px, py) {
    const r = TARGET_R_PX;
    ctx.beginPath();
    ctx.moveTo(px, py - r);
    ctx.lineTo(px + r, py);
    ctx.lineTo(px, py + r);
    ctx.lineTo(px - r, py);
    ctx.closePath();
    ctx.fillStyle = S.target;
    ctx.fill();
    ctx.lineWidth = 1;
    ctx.strokeStyle = "#ffffff";
    ctx.stroke();
  }

  function drawStar(ctx, px, py) {
    ctx.beginPath();
    for (let k = 0; k < 10; k++) {
      const r = k % 2 === 0 ? STAR_R_PX : 0.45 * STAR_R_PX;
      const ang = -Math.PI / 2 + (k * Math.PI) / 5;
      ctx.lineTo(px + r * Math.cos(ang), py + r * Math.sin(ang));
    }
    ctx.closePath();
    ctx.fillStyle = S.cleared;
    ctx.fill();
    ctx.lineWidth = 1;
    ctx.strokeStyle = "#ffffff";
    ctx.stroke();
  }

  function drawCross(ctx, px, py, lost) {
    const r = CROSS_R_PX;
    ctx.save();
    ctx.globalAlpha = lost ? 0.7 : 1;
    ctx.beginPath();
    ctx.moveTo(px - r, py - r);
    ctx.lineTo(px + r, py + r);
    ctx.moveTo(px + r, py - r);
    ctx.lineTo(px - r, py + r);
    if (!lost) strokeHalo(ctx, 2, S.report);
    ctx.lineWidth = lost ? 1.3 : 2;
    ctx.strokeStyle = lost ? S.lost_report : S.report;
    ctx.stroke();
    ctx.restore();
  }

  function drawEllipse(ctx, px, py, rx, ry, rotation, colour, hq) {
    ctx.save();
    ctx.beginPath();
    ctx.ellipse(px, py, Math.max(rx, 1), Math.max(ry, 1), rotation, 0, 2 * Math.PI);
    if (hq) {
      strokeHalo(ctx, 1.5, colour);
      ctx.setLineDash([4, 3]);
    }
    ctx.lineWidth = 1.5;
    ctx.strokeStyle = colour;
    ctx.stroke();
    ctx.setLineDash([]);
    ctx.beginPath();
    ctx.arc(px, py, 2.2, 0, 2 * Math.PI);
    ctx.fillStyle = colour;
    ctx.fill();
    ctx.restore();
  }

  function drawFootprint(ctx, pts, colour) {
    ctx.save();
    ctx.beginPath();
    pts.forEach(([px, py], k) => (k === 0 ? ctx.moveTo(px, py) : ctx.lineTo(px, py)));
    ctx.closePath();
    ctx.fillStyle = colour;
    ctx.globalAlpha = 0.2;
    ctx.fill();
    ctx.globalAlpha = 0.75;
    ctx.lineWidth = 1;
    ctx.strokeStyle = colour;
    ctx.stroke();
    ctx.restore();
  }

  function drawPath(ctx, pts, colour) {
    if (pts.length < 2) return;
    ctx.save();
    ctx.beginPath();
    pts.forEach(([px, py], k) => (k === 0 ? ctx.moveTo(px, py) : ctx.lineTo(px, py)));
    ctx.lineJoin = "round";
    ctx.lineWidth = 1.8;
    ctx.strokeStyle = colour;
    ctx.globalAlpha = 0.85;
    ctx.stroke();
    ctx.restore();
  }

  function drawAssignment(ctx, from, to, colour, delivered) {
    ctx.save();
    ctx.beginPath();
    ctx.moveTo(from[0], from[1]);
    ctx.lineTo(to[0], to[1]);
    ctx.setLineDash(delivered ? [6, 4] : [2, 4]);
    ctx.lineWidth = 1.5;
    ctx.strokeStyle = colour;
    ctx.globalAlpha = delivered ? 1 : 0.55;
    ctx.stroke();
    ctx.setLineDash([]);
    ctx.beginPath();
    ctx.arc(to[0], to[1], 3, 0, 2 * Math.PI);
    ctx.stroke();
    ctx.restore();
  }

  // ------------------------------------------------------------------ the frame at view.t
  function visibleReports(t) {
    const out = [];
    const times = D.a.report_t;
    for (let i = 0; i < times.length; i++) {
      if (times[i] <= t + EPS_S && t < times[i] + S.report_show_s) out.push(i);
    }
    return out;
  }

  function latestAssignment(agent, t) {
    const rows = D.assignmentsOf[agent];
    const times = D.a.assign_t;
    let lo = 0;
    let hi = rows.length;
    while (lo < hi) {
      const mid = (lo + hi) >> 1;
      if (times[rows[mid]] <= t + EPS_S) lo = mid + 1;
      else hi = mid;
    }
    return lo > 0 ? rows[lo - 1] : -1;
  }

  function tracksAt(step) {
    const out = [];
    const a = D.a;
    for (let i = a.track_start[step]; i < a.track_start[step + 1]; i++) {
      out.push({
        owner: a.track_owner[i],
        label: a.track_label[i],
        x: a.track_xy[2 * i],
        y: a.track_xy[2 * i + 1],
        pxx: a.track_cov[3 * i],
        pxy: a.track_cov[3 * i + 1],
        pyy: a.track_cov[3 * i + 2],
      });
    }
    return out;
  }

  function draw() {
    const ctx = el.canvas.getContext("2d");
    const t = view.t;
    const step = view.step;
    const L = view.layers;
    const s = view.scale;
    const w2c = worldToCanvas;
    ctx.setTransform(view.dpr, 0, 0, view.dpr, 0, 0);
    ctx.imageSmoothingEnabled = false;
    ctx.fillStyle = FREE_COLOUR;
    ctx.fillRect(0, 0, D.map.w * s, D.map.h * s);

    if (L.belief && D.a.belief_t.length > 0) {
      const frame = Math.max(0, lastAtOrBefore(D.a.belief_t, t));
      const b = D.belief;
      const [left, top] = w2c(b.x0, b.y0 + b.rows * b.res);
      ctx.drawImage(beliefCanvas(frame), left, top, b.cols * b.res * s, b.rows * b.res * s);
    }
    ctx.drawImage(mapCanvas(), 0, 0, D.map.w * s, D.map.h * s);

    const agents = Array.from({ length: D.nAgents }, (_, a) => agentXY(step, a));
    if (L.footprints) {
      agents.forEach((xy, a) => {
        const poly = footprintPolygon(xy, D.a.range_m[a], D.meta.occlusion);
        drawFootprint(ctx, poly.map(([x, y]) => w2c(x, y)), agentColour(a));
      });
    }
    if (L.paths) {
      const first = stepAt(t - S.path_tail_s);
      for (let a = 0; a < D.nAgents; a++) {
        const pts = [];
        for (let k = first; k <= step; k++) pts.push(w2c(...agentXY(k, a)));
        drawPath(ctx, pts, agentColour(a));
      }
    }
    if (L.assignments) {
      agents.forEach((xy, a) => {
        const i = latestAssignment(a, t);
        if (i < 0) return;
        const to = w2c(D.a.assign_xy[2 * i], D.a.assign_xy[2 * i + 1]);
        drawAssignment(ctx, w2c(...xy), to, agentColour(a), D.a.assign_delivered[i] === 1);
      });
    }
    if (L.reports) {
      for (const i of visibleReports(t)) {
        const [px, py] = w2c(D.a.report_xy[2 * i], D.a.report_xy[2 * i + 1]);
        drawCross(ctx, px, py, D.a.report_lost[i] === 1);
      }
    }
    if (L.tracks) {
      // HQ's fused tracks first, so that the agents' own stay visible on top.
      const rows = tracksAt(step).sort((p, q) => p.owner - q.owner);
      for (const tr of rows) {
        const [rx, ry, ang] = ellipse2Sigma(tr.pxx, tr.pxy, tr.pyy);
        const [px, py] = w2c(tr.x, tr.y);
        const hq = tr.owner < 0;
        const colour = hq ? S.hq_track : agentColour(tr.owner);
        drawEllipse(ctx, px, py, rx * s, ry * s, -ang, colour, hq);
      }
    }
    for (let k = 0; k < D.nTargets; k++) {
      if (D.a.clear_s[k] <= t + EPS_S) {
        const [px, py] = w2c(D.a.cleared_xy[2 * k], D.a.cleared_xy[2 * k + 1]);
        drawStar(ctx, px, py);
      } else {
        const xy = targetXY(step, k);
        if (Number.isFinite(xy[0])) drawTarget(ctx, ...w2c(...xy));
      }
    }
    const hover = hovered();
    agents.forEach((xy, a) => {
      const [px, py] = w2c(...xy);
      drawAgent(ctx, px, py, agentColour(a), hover?.kind === "agent" && hover.index === a);
      ctx.font = "600 11px system-ui, sans-serif";
      ctx.lineWidth = 3;
      ctx.strokeStyle = DARK_HALO;
      ctx.strokeText(String(a), px + AGENT_R_PX + 2, py - AGENT_R_PX);
      ctx.fillStyle = "#ffffff";
      ctx.fillText(String(a), px + AGENT_R_PX + 2, py - AGENT_R_PX);
    });

    el.clock.textContent = `t = ${t.toFixed(1)} s / ${D.meta.duration_s.toFixed(1)} s`;
    el.cleared.textContent = `cleared ${D.a.cleared[step]} / ${D.nTargets}`;
    showTooltip(hover);
  }

  // ------------------------------------------------------------------ hover
  function fmtTime(v) {
    return Number.isFinite(v) ? `${v.toFixed(1)} s` : "never";
  }

  function fmtXY(x, y) {
    return `(${x.toFixed(1)}, ${y.toFixed(1)}) m`;
  }

  function trackName(label) {
    return label >= 0 ? `target ${label}` : `false alarm ${label}`;
  }

  /** What is under the mouse: {kind: "agent" | "target", index} or null (agents first). */
  function hovered() {
    if (!view.mouse || !D) return null;
    const [mx, my] = view.mouse;
    let best = null;
    let bestD = HOVER_PX;
    const consider = (kind, index, xy) => {
      if (!Number.isFinite(xy[0])) return;
      const [px, py] = worldToCanvas(xy[0], xy[1]);
      const d = Math.hypot(px - mx, py - my) - (kind === "agent" ? 0.5 : 0);
      if (d < bestD || (d === bestD && kind === "agent")) {
        best = { kind, index };
        bestD = d;
      }
    };
    for (let k = 0; k < D.nTargets; k++) {
      const cleared = D.a.clear_s[k] <= view.t + EPS_S;
      const xy = cleared
        ? [D.a.cleared_xy[2 * k], D.a.cleared_xy[2 * k + 1]]
        : targetXY(view.step, k);
      consider("target", k, xy);
    }
    for (let a = 0; a < D.nAgents; a++) consider("agent", a, agentXY(view.step, a));
    return best;
  }

  function tooltipLines(hit) {
    const t = view.t;
    if (hit.kind === "agent") {
      const a = hit.index;
      const [x, y] = agentXY(view.step, a);
      const held = tracksAt(view.step).filter((tr) => tr.owner === a);
      const lines = [
        `<b>agent ${a}</b> at ${fmtXY(x, y)}`,
        `sensor range ${D.a.range_m[a].toFixed(1)} m`,
        `tracks: ${held.length ? held.map((tr) => trackName(tr.label)).join(", ") : "none"}`,
      ];
      const i = latestAssignment(a, t);
      if (i >= 0) {
        const what = D.a.assign_track[i] ? `track target ${D.a.assign_label[i]}` : "search";
        const fate = D.a.assign_delivered[i] ? "delivered" : "lost";
        const to = fmtXY(D.a.assign_xy[2 * i], D.a.assign_xy[2 * i + 1]);
        lines.push(`HQ order at ${fmtTime(D.a.assign_t[i])}: ${what} → ${to} (${fate})`);
      }
      return lines;
    }
    const k = hit.index;
    const det = D.a.first_detection_s[k];
    const clr = D.a.clear_s[k];
    const cleared = clr <= t + EPS_S;
    const xy = cleared
      ? [D.a.cleared_xy[2 * k], D.a.cleared_xy[2 * k + 1]]
      : targetXY(view.step, k);
    const later = (v) => (Number.isFinite(v) && v > t + EPS_S ? " (later)" : "");
    return [
      `<b>target ${k}</b>${cleared ? " (cleared)" : ""} at ${fmtXY(xy[0], xy[1])}`,
      `first detected at ${fmtTime(det)}${later(det)}`,
      `cleared at ${fmtTime(clr)}${later(clr)}`,
    ];
  }

  function showTooltip(hit) {
    const tip = el.tooltip;
    if (!hit) {
      tip.hidden = true;
      return;
    }
    tip.innerHTML = tooltipLines(hit).join("<br>");
    tip.hidden = false;
    const [mx, my] = view.mouse;
    const W = el.canvas.clientWidth;
    const left = mx + 14 + tip.offsetWidth > W ? mx - 14 - tip.offsetWidth : mx + 14;
    tip.style.left = `${Math.max(0, left)}px`;
    tip.style.top = `${Math.max(0, my + 14)}px`;
  }

  // ------------------------------------------------------------------ time and playback
  function setTime(t, fromSlider = false) {
    view.t = Math.min(Math.max(Number(t) || 0, 0), D.meta.duration_s);
    view.step = stepAt(view.t);
    if (!fromSlider) el.slider.value = String(view.t);
    draw();
    return view.t;
  }

  function seek(t) {
    return setTime(t);
  }

  function tick(nowMs) {
    if (!view.playing) return;
    const last = view.lastFrameMs ?? nowMs;
    view.lastFrameMs = nowMs;
    const t = view.t + ((nowMs - last) / 1000) * view.speed;
    if (t >= D.meta.duration_s) {
      setTime(D.meta.duration_s);
      pause();
      return;
    }
    setTime(t);
    requestAnimationFrame(tick);
  }

  function play() {
    if (view.playing) return;
    if (view.t >= D.meta.duration_s) setTime(0);
    view.playing = true;
    view.lastFrameMs = null;
    el.play.innerHTML = "&#10074;&#10074; pause";
    requestAnimationFrame(tick);
  }

  function pause() {
    view.playing = false;
    el.play.innerHTML = "&#9654; play";
  }

  function setSpeed(x) {
    view.speed = Number(x);
    el.speed.value = String(view.speed);
  }

  function setLayer(name, on) {
    if (!(name in view.layers)) throw new Error(`no layer ${name}`);
    view.layers[name] = Boolean(on);
    document.getElementById(`layer-${name}`).checked = view.layers[name];
    draw();
  }

  // ------------------------------------------------------------------ layout and panels
  function layout() {
    const main = document.getElementById("main");
    const controls = document.getElementById("controls");
    const top = el.canvas.getBoundingClientRect().top + window.scrollY;
    const availW = Math.max(200, main.clientWidth);
    const availH = Math.max(200, window.innerHeight - top - controls.offsetHeight - 24);
    view.scale = Math.min(availW / D.map.w, availH / D.map.h);
    view.dpr = window.devicePixelRatio || 1;
    const cssW = D.map.w * view.scale;
    const cssH = D.map.h * view.scale;
    el.canvas.style.width = `${cssW}px`;
    el.canvas.style.height = `${cssH}px`;
    el.canvas.width = Math.round(cssW * view.dpr);
    el.canvas.height = Math.round(cssH * view.dpr);
    // Scale the backing store so that drawing in CSS px fills it exactly.
    view.dpr = el.canvas.width / cssW;
    controls.style.maxWidth = `${Math.max(cssW, 320)}px`;
  }

  function symbolCanvas(w, h, paint) {
    const c = document.createElement("canvas");
    const dpr = window.devicePixelRatio || 1;
    c.width = Math.round(w * dpr);
    c.height = Math.round(h * dpr);
    c.style.width = `${w}px`;
    c.style.height = `${h}px`;
    const ctx = c.getContext("2d");
    ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    ctx.fillStyle = FREE_COLOUR;
    ctx.fillRect(0, 0, w, h);
    paint(ctx, w, h);
    return c;
  }

  const SYMBOLS = {
    agent: (ctx, w, h) => drawAgent(ctx, w / 2, h / 2, agentColour(0)),
    footprint: (ctx, w, h) => {
      const pts = [];
      for (let k = 0; k < 24; k++) {
        const ang = (k * 2 * Math.PI) / 24;
        const r = k > 4 && k < 9 ? 4 : 8; // a bite taken out, as by an obstacle
        pts.push([w / 2 + r * Math.cos(ang) * 1.6, h / 2 + r * Math.sin(ang)]);
      }
      drawFootprint(ctx, pts, agentColour(0));
    },
    path: (ctx, w, h) =>
      drawPath(ctx, [[3, h - 4], [w * 0.35, 5], [w * 0.65, h - 5], [w - 3, 4]], agentColour(0)),
    target: (ctx, w, h) => drawTarget(ctx, w / 2, h / 2),
    cleared: (ctx, w, h) => drawStar(ctx, w / 2, h / 2),
    track: (ctx, w, h) => drawEllipse(ctx, w / 2, h / 2, 11, 6, -0.3, agentColour(0), false),
    "hq-track": (ctx, w, h) => drawEllipse(ctx, w / 2, h / 2, 11, 6, -0.3, S.hq_track, true),
    report: (ctx, w, h) => drawCross(ctx, w / 2, h / 2, false),
    "lost-report": (ctx, w, h) => drawCross(ctx, w / 2, h / 2, true),
    assignment: (ctx, w, h) =>
      drawAssignment(ctx, [4, h - 4], [w - 5, 5], agentColour(0), true),
  };

  function buildPanels() {
    // Layers
    const layers = document.getElementById("layers");
    for (const [key, label] of LAYERS) {
      const lab = document.createElement("label");
      const box = document.createElement("input");
      box.type = "checkbox";
      box.id = `layer-${key}`;
      box.checked = view.layers[key];
      box.addEventListener("change", () => setLayer(key, box.checked));
      lab.append(box, label);
      layers.append(lab);
    }
    // Legend, drawn with the functions that draw the map
    const legend = document.getElementById("legend");
    for (const [label, kind] of S.legend) {
      const li = document.createElement("li");
      const paint = SYMBOLS[kind];
      if (paint) li.append(symbolCanvas(34, 20, paint));
      li.append(label);
      legend.append(li);
    }
    const team = document.getElementById("team");
    for (let a = 0; a < D.nAgents; a++) {
      const span = document.createElement("span");
      const disc = (ctx, w, h) => drawAgent(ctx, w / 2, h / 2, agentColour(a));
      span.append(symbolCanvas(16, 16, disc));
      span.append(`agent ${a}`);
      team.append(span);
    }
    // Belief colour bar over p in [0, 1], ticks at 0, the scale's stops and 1
    const bar = document.getElementById("colourbar");
    const barW = 260;
    const barH = 14;
    bar.width = barW;
    bar.height = barH;
    bar.style.width = `${barW}px`;
    bar.style.height = `${barH}px`;
    const bctx = bar.getContext("2d");
    for (let x = 0; x < barW; x++) {
      const v = Math.round((x / (barW - 1)) * 255) * 3;
      bctx.fillStyle = `rgb(${cache.lut[v]}, ${cache.lut[v + 1]}, ${cache.lut[v + 2]})`;
      bctx.fillRect(x, 0, 1, barH);
    }
    const ticks = document.getElementById("colourbar-ticks");
    ticks.style.width = `${barW}px`;
    const tickPs = [0, ...S.belief_stops.map((st) => st[0]), 1];
    for (const p of tickPs) {
      const span = document.createElement("span");
      span.style.left = `${p * barW}px`;
      span.textContent = p === 0 || p === 1 ? String(p) : p.toFixed(1);
      ticks.append(span);
    }
    // Metrics
    const table = document.getElementById("metrics");
    for (const [key, value] of Object.entries(D.metrics)) {
      const tr = table.insertRow();
      tr.insertCell().textContent = key;
      tr.insertCell().textContent = fmtMetric(value);
    }
  }

  function fmtMetric(v) {
    if (v === null || v === undefined) return "—";
    if (typeof v === "boolean") return v ? "yes" : "no";
    if (typeof v !== "number") return String(v);
    if (Number.isInteger(v)) return String(v);
    const m = Math.abs(v);
    if (m >= 100) return v.toFixed(1);
    if (m >= 1) return v.toFixed(2);
    return v.toPrecision(3);
  }

  function buildControls() {
    const sl = el.slider;
    sl.min = "0";
    sl.max = String(D.meta.duration_s);
    sl.step = String(D.meta.dt_s);
    sl.value = "0";
    sl.addEventListener("input", () => {
      pause();
      setTime(Number(sl.value), true);
    });
    for (const x of SPEEDS) {
      const opt = document.createElement("option");
      opt.value = String(x);
      opt.textContent = `${x}×`;
      el.speed.append(opt);
    }
    setSpeed(DEFAULT_SPEED);
    el.speed.addEventListener("change", () => setSpeed(el.speed.value));
    el.play.addEventListener("click", () => (view.playing ? pause() : play()));
    el.canvas.addEventListener("mousemove", (ev) => {
      const box = el.canvas.getBoundingClientRect();
      view.mouse = [ev.clientX - box.left, ev.clientY - box.top];
      draw();
    });
    el.canvas.addEventListener("mouseleave", () => {
      view.mouse = null;
      draw();
    });
    document.addEventListener("keydown", (ev) => {
      const tag = ev.target?.tagName;
      if (tag === "INPUT" || tag === "SELECT" || tag === "BUTTON" || tag === "TEXTAREA") return;
      if (ev.key === " ") {
        ev.preventDefault();
        view.playing ? pause() : play();
      } else if (ev.key === "ArrowRight" || ev.key === "ArrowLeft") {
        ev.preventDefault();
        pause();
        setTime(view.t + (ev.key === "ArrowRight" ? 1 : -1) * D.meta.dt_s);
      }
    });
    window.addEventListener("resize", () => {
      layout();
      draw();
    });
  }

  function showError(err) {
    el.error.textContent = `The mission viewer could not start: ${err?.message ?? err}`;
    el.error.hidden = false;
    console.error(err);
  }

  async function main() {
    const byId = (id) => document.getElementById(id);
    Object.assign(el, {
      canvas: byId("map"),
      slider: byId("time"),
      tooltip: byId("tooltip"),
      error: byId("error"),
      play: byId("play"),
      speed: byId("speed"),
      clock: byId("clock"),
      cleared: byId("cleared"),
    });
    const payload = JSON.parse(document.getElementById("searchtrack-data").textContent);
    S = payload.style;
    D = await decode(payload);
    cache.lut = beliefLUT();
    buildPanels();
    buildControls();
    layout();
    setTime(0);
  }

  window.searchtrack = {
    ready,
    seek,
    time: () => view.t,
    worldToCanvas,
    canvasToWorld,
    play,
    pause,
    playing: () => view.playing,
    setSpeed,
    setLayer,
    stepAt,
    footprint: footprintAt,
    get data() {
      return D;
    },
  };

  const start = () =>
    main().then(
      () => resolveReady(),
      (err) => {
        showError(err);
        rejectReady(err);
      },
    );
  if (document.readyState === "loading") document.addEventListener("DOMContentLoaded", start);
  else start();
})();
