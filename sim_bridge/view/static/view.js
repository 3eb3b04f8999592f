// The swarm on the East-North plane: a canvas drawn from the server's scene and frames
// (schema in sim_bridge/view/frames.py; docs/view.md). No libraries, no network but the page's own.
"use strict";

(function () {
  const PALETTE = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#17becf", "#8c564b", "#e377c2",
                   "#7f7f00", "#0000aa", "#aa0055", "#008866"];
  const TRAIL_S = 30;          // simulated seconds of trail behind each aircraft
  const AIRCRAFT_PX = 9;       // half length of an aircraft's triangle
  const MARGIN = 0.08;         // share of the view kept free around what is drawn

  const canvas = document.getElementById("plane");
  const ctx = canvas.getContext("2d");
  const $ = (id) => document.getElementById(id);

  let scene = null;
  let frame = null;           // the newest frame received
  let drawn = null;           // the frame on the canvas now
  let held = false;
  let playback = null;
  let trails = new Map();     // id -> [[t_s, x_m, y_m], ...]
  let bounds = null;          // world rectangle kept in view: [xmin, ymin, xmax, ymax] (m)
  let transform = { scale_px_per_m: 1, origin_x_px: 0, origin_y_px: 0 };
  let framesReceived = 0;
  let socket = null;
  let dirty = true;

  const colour = (id) => PALETTE[scene ? Math.max(0, scene.ids.indexOf(id)) % PALETTE.length : 0];
  const px = (x, y) => [transform.origin_x_px + transform.scale_px_per_m * x,
                        transform.origin_y_px - transform.scale_px_per_m * y];

  function extend(b, x, y) {
    if (x === null || y === null || !isFinite(x) || !isFinite(y)) return b;
    if (!b) return [x, y, x, y];
    return [Math.min(b[0], x), Math.min(b[1], y), Math.max(b[2], x), Math.max(b[3], y)];
  }

  function fit() {
    const w = canvas.clientWidth, h = canvas.clientHeight;
    if (!bounds) bounds = [-100, -100, 100, 100];
    const spanX = Math.max(bounds[2] - bounds[0], 1), spanY = Math.max(bounds[3] - bounds[1], 1);
    const scale = Math.min(w * (1 - 2 * MARGIN) / spanX, h * (1 - 2 * MARGIN) / spanY);
    const cx = (bounds[0] + bounds[2]) / 2, cy = (bounds[1] + bounds[3]) / 2;
    transform = { scale_px_per_m: scale, origin_x_px: w / 2 - scale * cx, origin_y_px: h / 2 + scale * cy };
  }

  function resize() {
    const ratio = window.devicePixelRatio || 1;
    canvas.width = Math.round(canvas.clientWidth * ratio);
    canvas.height = Math.round(canvas.clientHeight * ratio);
    ctx.setTransform(ratio, 0, 0, ratio, 0, 0);
    fit();
    dirty = true;
  }

  // Keep every aircraft in view: widen the bounds (never narrow them, so the picture holds still).
  function keepInView(f) {
    let b = bounds;
    for (const a of f.aircraft) {
      b = extend(b, a.x_m, a.y_m);
      b = extend(b, a.aux_x_m, a.aux_y_m);
    }
    if (!bounds || b[0] < bounds[0] || b[1] < bounds[1] || b[2] > bounds[2] || b[3] > bounds[3]) {
      bounds = b;
      fit();
    }
  }

  function onScene(s) {
    scene = s;
    bounds = null;
    for (const track of s.tracks_m) for (const [x, y] of track) bounds = extend(bounds, x, y);
    trails = new Map();
    $("name").textContent = `${s.name} (${s.source})`;
    $("controls").hidden = s.source !== "replay";
    fit();
    dirty = true;
  }

  function onFrame(f) {
    framesReceived += 1;
    if (frame && f.t_s < frame.t_s) trails = new Map();  // a seek backwards
    frame = f;
    for (const a of f.aircraft) {
      const trail = trails.get(a.id) || [];
      trail.push([f.t_s, a.x_m, a.y_m]);
      while (trail.length && trail[0][0] < f.t_s - TRAIL_S) trail.shift();
      trails.set(a.id, trail);
    }
    if (!held) {
      keepInView(f);
      dirty = true;
    }
  }

  function onPlayback(p) {
    playback = p;
    $("play").textContent = p.playing ? "pause" : "play";
    const slider = $("slider");
    slider.min = p.start_s;
    slider.max = p.end_s;
    if (document.activeElement !== slider) slider.value = p.t_s;
    const rate = $("rate");
    if (![...rate.options].some((o) => Number(o.value) === p.rate)) rate.add(new Option(`×${p.rate}`, String(p.rate)));
    rate.value = [...rate.options].find((o) => Number(o.value) === p.rate).value;
  }

  function scaleBar() {
    const targetPx = 120;
    const metres = targetPx / transform.scale_px_per_m;
    const step = Math.pow(10, Math.floor(Math.log10(metres)));
    const length = [5, 2, 1].map((k) => k * step).find((m) => m <= metres) || step;
    const w = length * transform.scale_px_per_m, x0 = 16, y0 = canvas.clientHeight - 18;
    ctx.strokeStyle = "#222"; ctx.lineWidth = 2;
    ctx.beginPath(); ctx.moveTo(x0, y0); ctx.lineTo(x0 + w, y0);
    ctx.moveTo(x0, y0 - 5); ctx.lineTo(x0, y0 + 5); ctx.moveTo(x0 + w, y0 - 5); ctx.lineTo(x0 + w, y0 + 5);
    ctx.stroke();
    ctx.fillStyle = "#222"; ctx.font = "12px system-ui, sans-serif";
    ctx.fillText(length >= 1000 ? `${length / 1000} km` : `${length} m`, x0, y0 - 8);
    ctx.fillText("N ↑  E →", canvas.clientWidth - 70, 20);
  }

  function draw() {
    const w = canvas.clientWidth, h = canvas.clientHeight;
    ctx.clearRect(0, 0, w, h);
    if (!scene) return;
    ctx.lineWidth = 1;
    scene.tracks_m.forEach((track, k) => {  // desired tracks
      if (!track.length) return;
      ctx.strokeStyle = PALETTE[k % PALETTE.length]; ctx.globalAlpha = 0.25;
      ctx.beginPath();
      track.forEach(([x, y], i) => { const [u, v] = px(x, y); i ? ctx.lineTo(u, v) : ctx.moveTo(u, v); });
      ctx.stroke();
    });
    ctx.globalAlpha = 1;
    scaleBar();
    const f = drawn;
    if (!f) return;
    const byId = new Map(f.aircraft.map((a) => [a.id, a]));
    ctx.strokeStyle = "#999"; ctx.lineWidth = 1; ctx.setLineDash([]);
    for (const [i, j] of f.links) {  // links within R
      const a = byId.get(i), b = byId.get(j);
      const [u1, v1] = px(a.x_m, a.y_m), [u2, v2] = px(b.x_m, b.y_m);
      ctx.beginPath(); ctx.moveTo(u1, v1); ctx.lineTo(u2, v2); ctx.stroke();
    }
    for (const a of f.aircraft) {
      const c = colour(a.id);
      const trail = trails.get(a.id) || [];
      ctx.strokeStyle = c; ctx.globalAlpha = 0.6; ctx.lineWidth = 1.5;
      ctx.beginPath();
      trail.filter((p) => p[0] <= f.t_s).forEach(([, x, y], i) => { const [u, v] = px(x, y); i ? ctx.lineTo(u, v) : ctx.moveTo(u, v); });
      ctx.stroke();
      ctx.globalAlpha = 1;
      if (a.desired_x_m !== null) {  // desired point
        const [u, v] = px(a.desired_x_m, a.desired_y_m);
        ctx.lineWidth = 2;
        ctx.beginPath(); ctx.moveTo(u - 6, v); ctx.lineTo(u + 6, v); ctx.moveTo(u, v - 6); ctx.lineTo(u, v + 6); ctx.stroke();
      }
      if (a.aux_x_m !== null) {  // auxiliary point and its r^alpha/2 circle
        const [u, v] = px(a.aux_x_m, a.aux_y_m);
        ctx.lineWidth = 1;
        ctx.beginPath(); ctx.arc(u, v, 3, 0, 2 * Math.PI); ctx.stroke();
        ctx.setLineDash([4, 3]);
        ctx.beginPath(); ctx.arc(u, v, scene.r_alpha_m / 2 * transform.scale_px_per_m, 0, 2 * Math.PI); ctx.stroke();
        ctx.setLineDash([]);
      }
    }
    for (const a of f.aircraft) {  // aircraft last, on top of everything
      const [u, v] = px(a.x_m, a.y_m);
      const phi = a.heading_rad;
      ctx.save();
      ctx.translate(u, v);
      ctx.rotate(-phi);  // canvas y points down: counter-clockwise in the world is clockwise here
      ctx.beginPath();
      ctx.moveTo(AIRCRAFT_PX * 1.4, 0); ctx.lineTo(-AIRCRAFT_PX, AIRCRAFT_PX); ctx.lineTo(-AIRCRAFT_PX * 0.4, 0);
      ctx.lineTo(-AIRCRAFT_PX, -AIRCRAFT_PX); ctx.closePath();
      ctx.fillStyle = colour(a.id); ctx.fill();
      if (a.ghost || a.stale || a.avoiding) {
        ctx.setLineDash(a.ghost ? [3, 3] : []);
        ctx.strokeStyle = a.ghost ? "#000" : "#c60"; ctx.lineWidth = 1.5;
        ctx.beginPath(); ctx.arc(0, 0, AIRCRAFT_PX * 1.9, 0, 2 * Math.PI); ctx.stroke();
        ctx.setLineDash([]);
      }
      ctx.restore();
      ctx.fillStyle = "#222"; ctx.font = "11px system-ui, sans-serif";
      ctx.fillText(String(a.id), u + AIRCRAFT_PX * 1.6, v - AIRCRAFT_PX * 1.2);
    }
  }

  function distanceText(s) {
    if (s.distance_m === null) return "–";
    return `${s.distance_m.toFixed(2)} m (${s.pair.join("–")}) vs ${s.limit_m.toFixed(2)} m`;
  }

  function panel(f) {
    $("time").textContent = `${f.t_s.toFixed(1)} s` + (scene ? ` / ${scene.duration_s.toFixed(0)} s` : "");
    $("speedup").textContent = f.speedup === null ? "–" : `×${f.speedup.toFixed(1)}`;
    for (const [id, s] of [["minvehicle", f.min_vehicle_distance], ["minaux", f.min_aux_distance]]) {
      $(id).textContent = distanceText(s);
      $(id).className = s.violated ? "violated" : "";
    }
    $("links").textContent = String(f.links.length);
    const rows = f.aircraft.map((a) => {
      const flags = ["avoiding", "not_commanding", "stale", "ghost"].filter((k) => a[k]).map((k) => k.replace("_", " "));
      return `<tr><td><span class="swatch" style="background:${colour(a.id)}"></span></td><td>${a.id}</td>` +
             `<td>${flags.join(", ") || "ok"}</td></tr>`;
    });
    document.querySelector("#aircraft tbody").innerHTML = rows.join("");
  }

  function render() {
    if (dirty && !held) {
      if (frame) {
        drawn = frame;
        panel(frame);
      }
      draw();
      dirty = false;
    }
    window.requestAnimationFrame(render);
  }

  function send(message) {
    if (socket && socket.readyState === WebSocket.OPEN) socket.send(JSON.stringify(message));
  }

  function connect() {
    socket = new WebSocket(`ws://${window.location.host}/ws`);
    socket.onopen = () => { $("connection").textContent = "connected"; };
    socket.onclose = () => { $("connection").textContent = "disconnected: retrying"; setTimeout(connect, 1000); };
    socket.onmessage = (event) => {
      const m = JSON.parse(event.data);
      if (m.type === "scene") onScene(m);
      else if (m.type === "frame") onFrame(m);
      else if (m.type === "replay") onPlayback(m);
      else if (m.type === "error") $("connection").textContent = m.error;
    };
  }

  $("play").onclick = () => send({ command: playback && playback.playing ? "pause" : "play" });
  $("rate").onchange = (e) => send({ command: "rate", rate: Number(e.target.value) });
  $("slider").oninput = (e) => send({ command: "seek", t_s: Number(e.target.value) });
  $("hold").onclick = () => { held ? api.release() : api.hold(); };

  // What the page shows, for whoever looks at it from outside (the browser tests, a console).
  const api = {
    transform: () => Object.assign({}, transform),
    drawn: () => drawn && { t_s: drawn.t_s, aircraft: drawn.aircraft.map((a) => ({
      id: a.id, x_m: a.x_m, y_m: a.y_m, sample_t_s: a.sample_t_s, colour: colour(a.id) })) },
    framesReceived: () => framesReceived,
    playback: () => playback,
    hold: () => { held = true; $("hold").textContent = "release"; return api.drawn(); },
    release: () => { held = false; dirty = true; $("hold").textContent = "hold"; },
    send,
  };
  window.swarmView = api;

  window.addEventListener("resize", resize);
  resize();
  connect();
  window.requestAnimationFrame(render);
})();
