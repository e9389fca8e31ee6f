// The nerf-cli viewer's page: a camera the user drags, rendered by the server (POST /api/render),
// progressively (a quarter-resolution image while the camera moves, smaller where the model
// renders slowly, the full one once it rests); training cameras drawn as frusta; the run's curves;
// validation frames; camera paths in nerfstudio's format. Plain ES module, no library, no network
// beyond this server. `window.viewer` exposes the state for tests (frames shown, the hash of the
// image shown).

const $ = (id) => document.getElementById(id);
// POST bodies are JSON, and say so: the server refuses any other content type (a cross-site
// page cannot send one without a preflight this server never grants).
const JSON_BODY = { "Content-Type": "application/json" };
const sub = (a, b) => [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
const add = (a, b) => [a[0] + b[0], a[1] + b[1], a[2] + b[2]];
const scale = (a, s) => [a[0] * s, a[1] * s, a[2] * s];
const dot = (a, b) => a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
const cross = (a, b) => [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
const norm = (a) => Math.sqrt(dot(a, a));
const normalize = (a) => scale(a, 1 / Math.max(norm(a), 1e-12));

// Rodrigues: `v` rotated by `angle` about the unit `axis`.
function rotate(v, axis, angle) {
  const c = Math.cos(angle), s = Math.sin(angle);
  return add(add(scale(v, c), scale(cross(axis, v), s)), scale(axis, dot(axis, v) * (1 - c)));
}

// The same pose as the server's `look_at`: rows of [right | up | back | eye].
function lookAt(eye, target, up) {
  const back = normalize(sub(eye, target));
  let right = cross(up, back);
  if (dot(right, right) < 1e-10) right = cross([0, 1, 0], back);
  right = normalize(right);
  const u = cross(back, right);
  return [[right[0], u[0], back[0], eye[0]], [right[1], u[1], back[1], eye[1]], [right[2], u[2], back[2], eye[2]]];
}

function fnv1a(bytes) {
  let h = 0x811c9dc5;
  for (let i = 0; i < bytes.length; i++) { h ^= bytes[i]; h = Math.imul(h, 0x01000193) >>> 0; }
  return h.toString(16).padStart(8, "0");
}

const state = {
  info: null, cameras: [], cam: null, mode: "orbit", view: "rgb", maxSide: 256,
  inflight: false, dirty: true, lastMove: 0, shownLevel: null, shownView: null, framesShown: 0, lowFrames: 0,
  hash: "", lastStep: null, metrics: [], keyframes: [], playing: false, frameTimes: [],
  firstFrameMs: null, lastRenderMs: null, staleSince: 0, error: null, pixelsPerMs: null, lowSide: null,
};
window.viewer = { state, lowSide };

const img = $("frame"), overlay = $("overlay");

// How long a frame shown while the camera moves may take to render: its size is a quarter of the
// full frame's, or less where the model renders too slowly for that (measured on every frame).
const MOVING_FRAME_MS = 100;

// The moving frame's long side: the quarter of the full one (at least 8 px), shrunk to what
// renders in MOVING_FRAME_MS at the measured speed.
function lowSide(aspect) {
  const quarter = Math.max(8, Math.round(state.maxSide / 4));
  if (!state.pixelsPerMs) return quarter;
  const fits = Math.sqrt(state.pixelsPerMs * MOVING_FRAME_MS * Math.max(aspect, 1 / aspect));
  return Math.max(8, Math.min(quarter, Math.round(fits)));
}

function imageSize(level) {
  const a = state.info.image.width / state.info.image.height;
  const long = level === "low" ? lowSide(a) : state.maxSide;
  const w = a >= 1 ? long : Math.max(1, Math.round(long * a));
  const h = a >= 1 ? Math.max(1, Math.round(long / a)) : long;
  return [w, h];
}

function moved() { state.dirty = true; state.lastMove = performance.now(); }

async function render(level, camera = state.cam) {
  const [width, height] = imageSize(level);
  const body = { eye: camera.eye, target: camera.target, up: camera.up, fov_y: camera.fov, width, height,
                 view: state.view };
  state.inflight = true;
  const t0 = performance.now();
  try {
    const r = await fetch("/api/render", { method: "POST", headers: JSON_BODY, body: JSON.stringify(body) });
    if (!r.ok) {
      state.error = (await r.json()).error;
      $("status").textContent = `render refused (${r.status}): ${state.error}`;
      setTimeout(() => { state.inflight = false; moved(); }, 1000);
      return;
    }
    const bytes = new Uint8Array(await r.arrayBuffer());
    const url = URL.createObjectURL(new Blob([bytes], { type: "image/png" }));
    await new Promise((ok) => { img.onload = ok; img.onerror = ok; img.src = url; });
    if (img.dataset.url) URL.revokeObjectURL(img.dataset.url);
    img.dataset.url = url;
    const ms = performance.now() - t0;
    if (state.firstFrameMs === null) state.firstFrameMs = ms;
    state.lastRenderMs = ms;
    state.frameTimes.push(performance.now());
    state.frameTimes = state.frameTimes.slice(-10);
    state.framesShown += 1;
    if (level === "low") {
      state.lowFrames += 1;
      state.lowSide = Math.max(width, height);
    }
    const serverMs = Number(r.headers.get("X-Render-Ms"));
    if (serverMs > 0) {
      const rate = (width * height) / serverMs;
      state.pixelsPerMs = state.pixelsPerMs ? 0.5 * state.pixelsPerMs + 0.5 * rate : rate;
    }
    state.hash = fnv1a(bytes);
    state.shownLevel = level;
    state.shownView = body.view;
    state.error = null;
    const step = r.headers.get("X-Step");
    state.shownStep = step === null ? null : Number(step);
    status(width, height, level, serverMs);
  } catch (e) {
    $("status").textContent = `no answer from the server: ${e}`;
    await new Promise((ok) => setTimeout(ok, 1000));
  } finally {
    state.inflight = false;
  }
}

function status(width, height, level, serverMs) {
  const t = state.frameTimes;
  const fps = t.length > 1 ? ((t.length - 1) * 1000) / (t[t.length - 1] - t[0]) : 0;
  const step = state.shownStep === null ? "" : `step ${state.shownStep} · `;
  $("status").textContent = `${step}${width}×${height} ${level} · render ${serverMs.toFixed(0)} ms · ` +
    `round trip ${state.lastRenderMs.toFixed(0)} ms · ${fps.toFixed(1)} frames/s`;
}

function tick() {
  const now = performance.now();
  if (state.cam && !state.inflight && !state.playing) {
    const liveStale = state.info.live && $("live-refresh").checked && state.staleSince &&
      now - state.staleSince > 2000 && state.lastStep !== state.shownStep;
    if (state.dirty || state.view !== state.shownView) {
      state.dirty = false;
      render("low");
    } else if (state.shownLevel === "low" && now - state.lastMove > 250) {
      render("full");
    } else if (liveStale) {
      state.staleSince = now;
      render("full");
    }
  }
  drawOverlay();
  requestAnimationFrame(tick);
}

// Camera controls.
function distance() { return norm(sub(state.cam.eye, state.cam.target)); }

function orbit(dx, dy) {
  const c = state.cam, up = normalize(c.up);
  let offset = sub(c.eye, c.target);
  offset = rotate(offset, up, -dx * 0.008);
  const right = normalize(cross(up, offset));
  const tilted = rotate(offset, right, dy * 0.008);
  // Stop short of the poles (the image would spin about the up axis).
  if (Math.abs(dot(normalize(tilted), up)) < 0.995) offset = tilted;
  c.eye = add(c.target, offset);
}

function look(dx, dy) {
  const c = state.cam, up = normalize(c.up);
  let forward = sub(c.target, c.eye);
  forward = rotate(forward, up, -dx * 0.004);
  const right = normalize(cross(forward, up));
  const tilted = rotate(forward, right, -dy * 0.004);
  if (Math.abs(dot(normalize(tilted), up)) < 0.995) forward = tilted;
  c.target = add(c.eye, forward);
}

function pan(dx, dy) {
  const c = state.cam;
  const pose = lookAt(c.eye, c.target, c.up);
  const right = [pose[0][0], pose[1][0], pose[2][0]], up = [pose[0][1], pose[1][1], pose[2][1]];
  const k = distance() * Math.tan((c.fov * Math.PI) / 360) * 2 / img.clientHeight;
  const move = add(scale(right, -dx * k), scale(up, dy * k));
  c.eye = add(c.eye, move);
  c.target = add(c.target, move);
}

function zoom(amount) {
  const c = state.cam;
  const offset = scale(sub(c.eye, c.target), Math.exp(amount));
  if (norm(offset) > 1e-4) c.eye = add(c.target, offset);
}

function fly(key) {
  const c = state.cam;
  const forward = normalize(sub(c.target, c.eye)), right = normalize(cross(forward, c.up));
  const step = 0.05 * Math.max(distance(), 1e-3);
  const moves = { w: forward, s: scale(forward, -1), d: right, a: scale(right, -1), e: normalize(c.up),
                  q: scale(normalize(c.up), -1) };
  const m = moves[key];
  if (!m) return false;
  c.eye = add(c.eye, scale(m, step));
  c.target = add(c.target, scale(m, step));
  return true;
}

function setupControls() {
  const view = $("view");
  let drag = null;
  view.addEventListener("contextmenu", (e) => e.preventDefault());
  view.addEventListener("pointerdown", (e) => {
    view.focus();
    drag = { x: e.clientX, y: e.clientY, pan: e.shiftKey || e.button === 1 || e.button === 2 };
    view.setPointerCapture?.(e.pointerId);
  });
  view.addEventListener("pointermove", (e) => {
    if (!drag) return;
    const dx = e.clientX - drag.x, dy = e.clientY - drag.y;
    drag.x = e.clientX; drag.y = e.clientY;
    if (drag.pan) pan(dx, dy); else if (state.mode === "fly") look(dx, dy); else orbit(dx, dy);
    moved();
  });
  const end = () => { drag = null; };
  view.addEventListener("pointerup", end);
  view.addEventListener("pointercancel", end);
  view.addEventListener("wheel", (e) => { e.preventDefault(); zoom(e.deltaY * 0.001); moved(); }, { passive: false });
  view.addEventListener("keydown", (e) => {
    const key = e.key.toLowerCase();
    if (key === "r") { resetCamera(); return; }
    if (state.mode === "fly" && fly(key)) { e.preventDefault(); moved(); }
  });
  for (const r of document.querySelectorAll("input[name=mode]")) {
    r.addEventListener("change", () => { state.mode = r.value; });
  }
  for (const r of document.querySelectorAll("input[name=view]")) {
    r.addEventListener("change", () => { state.view = r.value; moved(); });
  }
  $("fov").addEventListener("input", () => { state.cam.fov = Number($("fov").value); fovLabel(); moved(); });
  $("resolution").addEventListener("change", () => { state.maxSide = Number($("resolution").value); moved(); });
  $("reset").addEventListener("click", resetCamera);
  $("train-camera").addEventListener("change", () => {
    const i = $("train-camera").value;
    if (i !== "") { toTrainingCamera(Number(i)); moved(); }
  });
  $("val-index").addEventListener("change", refreshVal);
  $("key-add").addEventListener("click", () => {
    state.keyframes.push(structuredClone(state.cam));
    $("key-count").textContent = `${state.keyframes.length} keyframes`;
  });
  $("key-clear").addEventListener("click", () => { state.keyframes = []; $("key-count").textContent = "0 keyframes"; });
  $("key-play").addEventListener("click", play);
  $("path-save").addEventListener("click", savePath);
}

function fovLabel() { $("fov-value").textContent = state.cam.fov.toFixed(0); }

function resetCamera() {
  const c = state.info.camera;
  state.cam = { eye: c.eye, target: c.target, up: c.up, fov: c.fov_y };
  $("fov").value = state.cam.fov;
  fovLabel();
  moved();
}

function toTrainingCamera(i) {
  const k = state.cameras[i], p = k.c2w;
  const eye = [p[0][3], p[1][3], p[2][3]], forward = [-p[0][2], -p[1][2], -p[2][2]];
  state.cam.eye = eye;
  state.cam.target = add(eye, scale(forward, Math.max(distance(), 1e-3)));
  state.cam.fov = (2 * Math.atan(k.height / 2 / k.fy) * 180) / Math.PI;
  $("fov").value = state.cam.fov;
  fovLabel();
}

// Training cameras as frusta, projected with the viewer's camera onto the overlay.
function drawOverlay() {
  const w = img.clientWidth, h = img.clientHeight;
  if (overlay.width !== w || overlay.height !== h) { overlay.width = w; overlay.height = h; }
  const g = overlay.getContext("2d");
  g.clearRect(0, 0, w, h);
  if (!state.cam || !$("show-cameras").checked || !h) return;
  const pose = lookAt(state.cam.eye, state.cam.target, state.cam.up);
  const f = h / 2 / Math.tan((state.cam.fov * Math.PI) / 360);
  const project = (x) => {
    const d = sub(x, [pose[0][3], pose[1][3], pose[2][3]]);
    const cx = pose[0][0] * d[0] + pose[1][0] * d[1] + pose[2][0] * d[2];
    const cy = pose[0][1] * d[0] + pose[1][1] * d[1] + pose[2][1] * d[2];
    const cz = pose[0][2] * d[0] + pose[1][2] * d[1] + pose[2][2] * d[2];
    return cz < -1e-4 ? [w / 2 + (f * cx) / -cz, h / 2 - (f * cy) / -cz] : null;
  };
  const depth = state.info.frustum_depth;
  g.strokeStyle = "rgba(255, 170, 60, 0.8)";
  g.lineWidth = 1;
  for (const k of state.cameras) {
    const p = k.c2w, centre = [p[0][3], p[1][3], p[2][3]];
    const corners = [[0, 0], [k.width, 0], [k.width, k.height], [0, k.height]].map(([u, v]) => {
      const c = [((u - k.cx) / k.fx) * depth, (-(v - k.cy) / k.fy) * depth, -depth];
      return [0, 1, 2].map((r) => p[r][0] * c[0] + p[r][1] * c[1] + p[r][2] * c[2] + p[r][3]);
    });
    const o = project(centre), q = corners.map(project);
    if (!o || q.some((x) => !x)) continue;
    g.beginPath();
    for (const c of q) { g.moveTo(o[0], o[1]); g.lineTo(c[0], c[1]); }
    g.moveTo(q[3][0], q[3][1]);
    for (const c of q) g.lineTo(c[0], c[1]);
    g.stroke();
  }
}

// A number as an axis label: three significant digits at most, no trailing zeros (`20`, not
// `20.0`; `3.2e-3` for small losses).
function axisLabel(v) {
  if (!Number.isFinite(v)) return "";
  const a = Math.abs(v);
  if (a !== 0 && (a < 1e-2 || a >= 1e5)) return v.toExponential(1).replace(/\.0e/, "e").replace("e+", "e");
  return String(Number(v.toPrecision(3)));
}

// Curves: training loss (log scale) and validation PSNR against the step, each panel with its
// range on the left and the steps below.
function drawCurves() {
  const canvas = $("curves"), g = canvas.getContext("2d"), W = canvas.width, H = canvas.height;
  g.fillStyle = "#111"; g.fillRect(0, 0, W, H);
  const m = state.metrics;
  if (!m.length) return;
  const maxStep = Math.max(...m.map((l) => l.step), 1);
  const left = 40, bottom = 12;
  g.font = "10px sans-serif";
  const panel = (values, top, height, color, label, log) => {
    const pts = values.filter((p) => Number.isFinite(p[1]) && (!log || p[1] > 0));
    g.fillStyle = "#999"; g.font = "11px sans-serif"; g.fillText(label, left, top + 11);
    if (!pts.length) return;
    const ys = pts.map((p) => (log ? Math.log10(p[1]) : p[1]));
    let lo = Math.min(...ys), hi = Math.max(...ys);
    if (hi - lo < 1e-9) { lo -= 0.5; hi += 0.5; }
    const y0 = top + height - 4, span = height - 18;
    g.fillStyle = "#999"; g.font = "10px sans-serif"; g.textAlign = "right";
    g.fillText(axisLabel(log ? 10 ** hi : hi), left - 4, y0 - span + 4);
    g.fillText(axisLabel(log ? 10 ** lo : lo), left - 4, y0);
    g.textAlign = "left";
    g.strokeStyle = "#444"; g.beginPath(); g.moveTo(left, y0 - span); g.lineTo(left, y0); g.stroke();
    g.strokeStyle = color; g.beginPath();
    pts.forEach((p, i) => {
      const x = left + ((W - left - 4) * p[0]) / maxStep, y = y0 - (span * (ys[i] - lo)) / (hi - lo);
      if (i) g.lineTo(x, y); else g.moveTo(x, y);
    });
    g.stroke();
  };
  const half = (H - bottom) / 2;
  panel(m.map((l) => [l.step, l.loss]), 0, half, "#f28b82", "loss (log)", true);
  panel(m.filter((l) => l.val_psnr !== undefined).map((l) => [l.step, l.val_psnr]), half, half, "#81c995",
        "val PSNR (dB)", false);
  g.fillStyle = "#999"; g.font = "10px sans-serif";
  g.fillText("0", left, H - 2);
  g.textAlign = "right"; g.fillText(`step ${axisLabel(maxStep)}`, W - 4, H - 2); g.textAlign = "left";
  const last = m[m.length - 1], val = m.filter((l) => l.val_psnr !== undefined).pop();
  const rate = last.rays_per_s ?? last.samples_per_s;
  $("curve-values").textContent = `step ${last.step} · loss ${last.loss.toExponential(2)}` +
    (val ? ` · val ${val.val_psnr.toFixed(2)} dB` : "") + (rate ? ` · ${rate.toFixed(0)} rays/s` : "");
}

function refreshVal() {
  const i = $("val-index").value;
  if (i === "") return;
  const stamp = Date.now();
  $("val-render").src = `/api/val/${i}.png?t=${stamp}`;
  $("val-target").src = `/api/val/${i}/target.png`;
}

function listen() {
  const events = new EventSource("/api/events");
  events.addEventListener("metrics", (e) => {
    const line = JSON.parse(e.data);
    if (state.metrics.length && line.step <= state.metrics[state.metrics.length - 1].step) {
      state.metrics = state.metrics.filter((l) => l.step < line.step); // a resume rewrote the log
    }
    state.metrics.push(line);
    drawCurves();
    if (line.val_psnr !== undefined) refreshVal();
  });
  events.addEventListener("snapshot", (e) => {
    state.lastStep = JSON.parse(e.data).step;
    if (!state.staleSince) state.staleSince = performance.now();
  });
}

// Camera paths: Catmull-Rom through the keyframes' eyes and targets, the field of view linear.
function pathCameras(frames) {
  const k = state.keyframes, n = k.length - 1, out = [];
  const cr = (p0, p1, p2, p3, t) => [0, 1, 2].map((i) => 0.5 * (2 * p1[i] + (-p0[i] + p2[i]) * t +
    (2 * p0[i] - 5 * p1[i] + 4 * p2[i] - p3[i]) * t * t + (-p0[i] + 3 * p1[i] - 3 * p2[i] + p3[i]) * t * t * t));
  for (let f = 0; f < frames; f++) {
    const u = frames === 1 ? 0 : (f * n) / (frames - 1), s = Math.min(Math.floor(u), n - 1), t = u - s;
    const at = (i) => k[Math.max(0, Math.min(n, i))];
    const [a, b, c, d] = [at(s - 1), at(s), at(s + 1), at(s + 2)];
    out.push({ eye: cr(a.eye, b.eye, c.eye, d.eye, t), target: cr(a.target, b.target, c.target, d.target, t),
               up: b.up, fov: b.fov + (c.fov - b.fov) * t });
  }
  return out;
}

async function play() {
  if (state.keyframes.length < 2) { $("path-status").textContent = "add at least 2 keyframes"; return; }
  state.playing = true;
  const frames = Math.max(2, Math.round(Number($("path-fps").value) * Number($("path-seconds").value)));
  for (const cam of pathCameras(Math.min(frames, 48))) {
    while (state.inflight) await new Promise((ok) => setTimeout(ok, 10));
    await render("low", cam);
  }
  state.playing = false;
  moved();
}

function pathJson() {
  const fps = Number($("path-fps").value), seconds = Number($("path-seconds").value);
  const [w, h] = imageSize("full");
  const matrix = (c) => { const p = lookAt(c.eye, c.target, c.up); return [...p[0], ...p[1], ...p[2], 0, 0, 0, 1]; };
  return {
    camera_type: "perspective", render_width: w, render_height: h, fps, seconds, smoothness_value: 0.5,
    is_cycle: false, crop: null,
    keyframes: state.keyframes.map((c) => ({ matrix: matrix(c), fov: c.fov, aspect: w / h })),
    camera_path: pathCameras(Math.max(2, Math.round(fps * seconds)))
      .map((c) => ({ camera_to_world: matrix(c), fov: c.fov, aspect: w / h })),
  };
}

async function savePath() {
  if (state.keyframes.length < 2) { $("path-status").textContent = "add at least 2 keyframes"; return; }
  const path = pathJson(), name = $("path-name").value;
  const link = $("path-download");
  link.href = URL.createObjectURL(new Blob([JSON.stringify(path, null, 1)], { type: "application/json" }));
  link.download = `${name || "camera_path"}.json`;
  const body = JSON.stringify({ name: name || "camera_path", path });
  const r = await fetch("/api/camera_path", { method: "POST", headers: JSON_BODY, body });
  const answer = await r.json();
  $("path-status").textContent = r.ok
    ? `saved ${answer.file}: nerf-cli render --run RUN_DIR --path ${answer.file}` : `not saved: ${answer.error}`;
}

async function start() {
  state.info = await (await fetch("/api/info")).json();
  state.cameras = await (await fetch("/api/cameras")).json();
  state.metrics = await (await fetch("/api/metrics")).json();
  $("title").textContent = `${state.info.run} · ${state.info.model}${state.info.live ? " · training" : ""}`;
  $("live-refresh-label").hidden = !state.info.live;
  state.cameras.forEach((_, i) => $("train-camera").add(new Option(`train ${i}`, String(i))));
  state.info.val_frames.forEach((name, i) => $("val-index").add(new Option(name, String(i))));
  $("val-panel").hidden = !state.info.val_frames.length;
  const long = Math.max(state.info.image.width, state.info.image.height);
  document.documentElement.style.setProperty("--aspect", String(state.info.image.width / state.info.image.height));
  const choice = [64, 128, 256, 512, 800].find((s) => s >= Math.min(long, 256)) ?? 256;
  $("resolution").value = String(choice);
  state.maxSide = choice;
  setupControls();
  resetCamera();
  drawCurves();
  refreshVal();
  listen();
  requestAnimationFrame(tick);
}

start().catch((e) => { $("status").textContent = `cannot start: ${e}`; });
