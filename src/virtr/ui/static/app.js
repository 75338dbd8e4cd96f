// virtr interactive teach: render the reconstruction, pilot the server-side Warthog.
// Map frame = site ENU, z up, metres. No network beyond this server: three.js is vendored.
import * as THREE from './vendor/three/three.module.min.js';

const $ = (id) => document.getElementById(id);
const token = new URLSearchParams(location.search).get('token');
const q = token ? `?token=${encodeURIComponent(token)}` : '';

// Test and debugging hook: read-only figures of the page.
const stats = {
  ready: false, connected: false, fps: 0, stateHz: 0, frames: 0, states: 0,
  meshTriangles: 0, last: null, saved: null, errors: [], events: [],
};
window.__virtr = stats;

function log(text, cls = '') {
  const div = document.createElement('div');
  div.textContent = `${new Date().toLocaleTimeString()}  ${text}`;
  if (cls) div.className = cls;
  $('log').prepend(div);
  while ($('log').childNodes.length > 30) $('log').lastChild.remove();
}

// ------------------------------------------------------------------------------- 3D scene
const renderer = new THREE.WebGLRenderer({ antialias: false, preserveDrawingBuffer: true });
// Adaptive resolution: the pixel ratio drops (to 0.5) while the frame rate is below 24 fps and
// climbs back above 50 fps, so a big mesh on a weak GPU stays drivable.
const maxRatio = Math.min(window.devicePixelRatio || 1, 1.5);
let pixelRatio = maxRatio;
renderer.setPixelRatio(pixelRatio);
$('view').appendChild(renderer.domElement);
const scene = new THREE.Scene();
scene.background = new THREE.Color(0x9cc3e6);
const camera = new THREE.PerspectiveCamera(60, 1, 0.1, 2000);
camera.up.set(0, 0, 1);
let chaseDist = 8.0;

function resize() {
  renderer.setSize(window.innerWidth, window.innerHeight);
  camera.aspect = window.innerWidth / window.innerHeight;
  camera.updateProjectionMatrix();
}
window.addEventListener('resize', resize);
resize();
renderer.domElement.addEventListener('wheel', (e) => {
  chaseDist = Math.min(60, Math.max(3, chaseDist * (e.deltaY > 0 ? 1.1 : 0.9)));
  e.preventDefault();
}, { passive: false });

function robotModel() {
  // Warthog: 1.52 x 1.38 x 0.83 m; base_link at the wheel axles (0.30 m above ground).
  const g = new THREE.Group();
  const body = new THREE.Mesh(new THREE.BoxGeometry(1.52, 0.87, 0.42),
    new THREE.MeshBasicMaterial({ color: 0xf2c200 }));
  body.position.z = 0.2;
  g.add(body);
  const top = new THREE.Mesh(new THREE.BoxGeometry(0.6, 0.6, 0.35),
    new THREE.MeshBasicMaterial({ color: 0x333333 }));
  top.position.set(-0.2, 0, 0.55);
  g.add(top);
  const nose = new THREE.Mesh(new THREE.BoxGeometry(0.12, 0.5, 0.1),
    new THREE.MeshBasicMaterial({ color: 0xff3030 }));
  nose.position.set(0.76, 0, 0.35);
  g.add(nose);
  const tyre = new THREE.CylinderGeometry(0.3, 0.3, 0.25, 20);
  for (const [x, y, name] of [[0.46, 0.56, 'FL'], [0.46, -0.56, 'FR'], [-0.46, 0.56, 'RL'],
    [-0.46, -0.56, 'RR']]) {
    const m = new THREE.Mesh(tyre, new THREE.MeshBasicMaterial(
      { color: name === 'RR' ? 0x00d0ff : 0x181818 })); // the ruler's tyre in cyan
    m.position.set(x, y, 0);
    g.add(m);
  }
  return g;
}
const robot = robotModel();
scene.add(robot);

// The recorded route as a line a little above the ground.
const MAXPTS = 200000;
const pathPos = new Float32Array(MAXPTS * 3);
const pathGeom = new THREE.BufferGeometry();
pathGeom.setAttribute('position', new THREE.BufferAttribute(pathPos, 3));
pathGeom.setDrawRange(0, 0);
const pathLine = new THREE.Line(pathGeom, new THREE.LineBasicMaterial({ color: 0xff2050 }));
pathLine.frustumCulled = false;
scene.add(pathLine);
let path = []; // [[x, y, z], ...] for the minimap and the line
const warnings = []; // [[x, y], ...] where a warning showed while recording

function setPath(xyz) {
  path = xyz.slice(0, MAXPTS);
  for (let i = 0; i < path.length; i++) {
    pathPos.set([path[i][0], path[i][1], path[i][2] - 0.2], 3 * i);
  }
  pathGeom.attributes.position.needsUpdate = true;
  pathGeom.setDrawRange(0, path.length);
}
function appendPath(p) {
  const last = path[path.length - 1];
  if (last && Math.hypot(p[0] - last[0], p[1] - last[1]) < 0.1) return;
  if (path.length >= MAXPTS) return;
  path.push(p);
  pathPos.set([p[0], p[1], p[2] - 0.2], 3 * (path.length - 1));
  pathGeom.attributes.position.needsUpdate = true;
  pathGeom.setDrawRange(0, path.length);
}

async function loadMesh() {
  const buf = await (await fetch(`api/mesh.bin${q}`)).arrayBuffer();
  const head = new DataView(buf, 0, 16);
  const magic = String.fromCharCode(...new Uint8Array(buf, 0, 4));
  if (magic !== 'VTRM') throw new Error('bad mesh blob');
  const nv = head.getUint32(8, true);
  const nf = head.getUint32(12, true);
  let o = 16;
  const pos = new Float32Array(buf, o, nv * 3); o += nv * 12;
  const col = new Uint8Array(buf, o, nv * 3); o += nv * 3 + ((4 - ((nv * 3) % 4)) % 4);
  const idx = new Uint32Array(buf, o, nf * 3);
  const geom = new THREE.BufferGeometry();
  geom.setAttribute('position', new THREE.BufferAttribute(pos, 3));
  geom.setAttribute('color', new THREE.BufferAttribute(col, 3, true));
  geom.setIndex(new THREE.BufferAttribute(idx, 1));
  const mesh = new THREE.Mesh(geom, new THREE.MeshBasicMaterial(
    { vertexColors: true, side: THREE.DoubleSide }));
  scene.add(mesh);
  stats.meshTriangles = nf;
}

// ------------------------------------------------------------------------------- minimap
const mini = $('minimap');
const mctx = mini.getContext('2d');
const orthoImg = new Image();
let site = null;
let toMini = null; // (x, y) map metres -> canvas px

function setupMinimap() {
  const [x0, y0, x1, y1] = site.extent_xy_m;
  const s = Math.min(mini.width / (x1 - x0), mini.height / (y1 - y0));
  const ox = (mini.width - s * (x1 - x0)) / 2;
  const oy = (mini.height - s * (y1 - y0)) / 2;
  toMini = (x, y) => [ox + s * (x - x0), mini.height - oy - s * (y - y0)];
  if (site.ortho) orthoImg.src = `api/orthophoto.png${q}`;
}

function drawMinimap() {
  if (!toMini) return;
  mctx.fillStyle = '#222';
  mctx.fillRect(0, 0, mini.width, mini.height);
  const o = site.ortho;
  if (o && orthoImg.complete && orthoImg.naturalWidth) {
    const [ax, ay] = toMini(o.x0_m - o.res_m / 2, o.y_top_m + o.res_m / 2);
    const [bx, by] = toMini(o.x0_m + (o.width - 0.5) * o.res_m,
      o.y_top_m - (o.height - 0.5) * o.res_m);
    mctx.drawImage(orthoImg, ax, ay, bx - ax, by - ay);
  }
  mctx.fillStyle = '#ffe000';
  for (const [, x, y] of site.marks) {
    const [u, v] = toMini(x, y);
    mctx.fillRect(u - 2, v - 2, 4, 4);
  }
  mctx.strokeStyle = 'rgba(215, 48, 39, 0.85)'; // forecast weak stretches, under the path
  mctx.lineWidth = 5;
  for (const w of forecastWeak) {
    mctx.beginPath();
    w.xy_m.forEach(([x, y], i) => { const [u, v] = toMini(x, y); if (i) mctx.lineTo(u, v); else mctx.moveTo(u, v); });
    mctx.stroke();
  }
  if (path.length > 1) {
    mctx.strokeStyle = '#ff2050';
    mctx.lineWidth = 2;
    mctx.beginPath();
    path.forEach(([x, y], i) => { const [u, v] = toMini(x, y); if (i) mctx.lineTo(u, v); else mctx.moveTo(u, v); });
    mctx.stroke();
  }
  mctx.fillStyle = '#ff9a00';
  for (const [x, y] of warnings) {
    const [u, v] = toMini(x, y);
    mctx.beginPath(); mctx.arc(u, v, 2.5, 0, 2 * Math.PI); mctx.fill();
  }
  const st = stats.last;
  if (st) {
    const [u, v] = toMini(st.xyz[0], st.xyz[1]);
    const a = -st.yaw_rad;
    mctx.fillStyle = '#00e0ff';
    mctx.beginPath();
    mctx.moveTo(u + 8 * Math.cos(a), v + 8 * Math.sin(a));
    mctx.lineTo(u + 5 * Math.cos(a + 2.4), v + 5 * Math.sin(a + 2.4));
    mctx.lineTo(u + 5 * Math.cos(a - 2.4), v + 5 * Math.sin(a - 2.4));
    mctx.fill();
  }
}

// ------------------------------------------------------------------------------- forecast
let forecastWeak = []; // weak stretches of the shown route's forecast: [{start_m, end_m, reasons, xy_m}]

async function loadForecast() {
  const fc = (await (await fetch(`api/forecast${q}`)).json()).routes || {};
  const names = Object.keys(fc);
  stats.forecastRoutes = names;
  if (!names.length) return;
  // the route being taught if it has a forecast, else every forecast route over the site
  const shown = fc[site.route] ? [site.route] : names;
  forecastWeak = shown.flatMap((n) => fc[n].weak);
  const list = $('fc-list');
  list.replaceChildren();
  for (const n of shown) {
    const f = fc[n];
    const li = document.createElement('li');
    li.textContent = `${n}: ${f.weak.length} of ${f.stretches} stretches weak ` +
      `(${(100 * f.weak_share).toFixed(0)} %)${f.stale ? ', stale: re-run virtr forecast' : ''}`;
    list.append(li);
    for (const w of f.weak) {
      const wl = document.createElement('li');
      wl.className = 'weak';
      wl.textContent = `${w.start_m.toFixed(0)}–${w.end_m.toFixed(0)} m: ${w.reasons.join(', ').replaceAll('_', ' ')}`;
      list.append(wl);
    }
  }
  $('fc-route').textContent = shown.length === 1 ? `· ${shown[0]}` : '';
  $('forecast').hidden = false;
  stats.forecastWeak = forecastWeak.length;
}

// ------------------------------------------------------------------------------- HUD
function fmt(x, d = 2) { return x === null || x === undefined ? '–' : Number(x).toFixed(d); }
function flag(el, warn) { el.className = warn ? 'warn' : ''; }

function updateHud(st) {
  $('rec').textContent = `${st.rec}${st.rec !== 'idle' ? ` · ${st.segments} seg` : ''}`;
  $('rec').className = st.rec;
  $('speed').textContent = `${fmt(st.v_mps)} m/s (${fmt(st.v_mps * 3.6, 1)} km/h)`;
  $('omega').textContent = `${fmt(st.w_radps)} rad/s`;
  $('dist').textContent = `${fmt(st.distance_m, 1)} m · ${st.route}`;
  $('samples').textContent = `${st.samples}`;
  $('slope').textContent = `${fmt(st.slope_deg, 1)}°${st.slope_warning ? ' STEEP' : ''}`;
  flag($('slope'), st.slope_warning);
  $('clear').textContent = st.clearance_m === null ? 'free' :
    `${fmt(st.clearance_m)} m${st.clearance_warning ? ' CLOSE' : ''}`;
  flag($('clear'), st.clearance_warning);
  $('cover').textContent = st.coverage_warning ? `${fmt(100 * st.uncovered, 0)} % not reconstructed` : 'ok';
  flag($('cover'), st.coverage_warning);
  $('ruler').textContent = st.ruler ?
    `${fmt(100 * st.ruler.offset_m, 1)} cm to mark ${st.ruler.marker_id}` : 'no mark near';
  const r = st.rec;
  $('b-start').disabled = r !== 'idle';
  $('b-pause').disabled = r !== 'recording';
  $('b-resume').disabled = r !== 'paused';
  $('b-undo').disabled = r === 'idle';
  $('b-save').disabled = r === 'idle';
  $('b-discard').disabled = r === 'idle';
  $('b-reset').disabled = r !== 'idle';
}

// ------------------------------------------------------------------------------- socket
let ws = null;
let takenOver = false;
function send(obj) { if (ws && ws.readyState === 1) ws.send(JSON.stringify(obj)); }

function connect() {
  const proto = location.protocol === 'https:' ? 'wss' : 'ws';
  ws = new WebSocket(`${proto}://${location.host}/ws${q}`);
  ws.onopen = () => { stats.connected = true; };
  ws.onclose = (e) => {
    stats.connected = false;
    if (e.code === 4000) { takenOver = true; log('another page took over the pilot seat', 'error'); return; }
    log('disconnected; retrying…', 'error');
    if (!takenOver) setTimeout(connect, 1000);
  };
  ws.onmessage = (e) => {
    const m = JSON.parse(e.data);
    if (m.type === 'state') onState(m);
    else if (m.type === 'path') setPath(m.xyz);
    else if (m.type === 'saved') {
      stats.saved = m;
      log(`saved route '${m.route}': ${m.figures.length_m.toFixed(1)} m, ${m.figures.num_poses} poses`, 'ok');
      for (const w of m.warnings) log(`warning: ${w}`);
    } else if (m.type === 'error') { stats.errors.push(m); log(m.message, 'error'); }
    else if (m.type === 'event') { stats.events.push(m.message); log(m.message); }
    else if (m.type === 'pong') $('perf').dataset.rtt = (performance.now() - m.t).toFixed(0);
  };
}

let hudDue = 0;
function onState(st) {
  stats.last = st;
  stats.states += 1;
  robot.position.set(st.xyz[0], st.xyz[1], st.xyz[2]);
  const [w, x, y, z] = st.quat_wxyz;
  robot.quaternion.set(x, y, z, w);
  if (st.rec === 'recording') {
    appendPath(st.xyz);
    if (st.slope_warning || st.clearance_warning || st.coverage_warning) {
      const l = warnings[warnings.length - 1];
      if (!l || Math.hypot(l[0] - st.xyz[0], l[1] - st.xyz[1]) > 0.5) warnings.push([st.xyz[0], st.xyz[1]]);
    }
  }
  const now = performance.now();
  if (now > hudDue) { updateHud(st); hudDue = now + 66; }
}

// ------------------------------------------------------------------------------- input
const held = new Set();
const KEYS = { KeyW: 'up', ArrowUp: 'up', KeyS: 'down', ArrowDown: 'down', KeyA: 'left',
  ArrowLeft: 'left', KeyD: 'right', ArrowRight: 'right' };
const LETTERS = { w: 'up', s: 'down', a: 'left', d: 'right' };
function keyName(e) { return KEYS[e.code] || LETTERS[(e.key || '').toLowerCase()]; }
window.addEventListener('keydown', (e) => {
  if (e.target && e.target.tagName === 'INPUT' && e.target.type !== 'checkbox') return;
  const k = keyName(e);
  if (k) { held.add(k); e.preventDefault(); }
});
window.addEventListener('keyup', (e) => { const k = keyName(e); if (k) held.delete(k); });
window.addEventListener('blur', () => held.clear());
for (const b of document.querySelectorAll('button.hold')) {
  const k = b.dataset.key;
  const on = (e) => { held.add(k); b.classList.add('active'); e.preventDefault(); };
  const off = () => { held.delete(k); b.classList.remove('active'); };
  b.addEventListener('pointerdown', on);
  for (const ev of ['pointerup', 'pointerleave', 'pointercancel']) b.addEventListener(ev, off);
}

let padButtons = [];
function readGamepad() {
  const pads = navigator.getGamepads ? Array.from(navigator.getGamepads()).filter(Boolean) : [];
  $('pad').textContent = pads.length ? `gamepad: ${pads[0].id.slice(0, 24)}` : 'no gamepad';
  if (!pads.length) return [0, 0];
  const p = pads[0];
  const dz = (a) => (Math.abs(a) < 0.12 ? 0 : a);
  const pressed = p.buttons.map((b) => b.pressed);
  const edge = (i) => pressed[i] && !padButtons[i];
  const rec = stats.last ? stats.last.rec : 'idle';
  if (edge(0)) record(rec === 'idle' ? 'start' : rec === 'recording' ? 'pause' : 'resume');
  if (edge(2) && rec !== 'idle') record('undo');
  padButtons = pressed;
  return [-dz(p.axes[1] || 0), -dz(p.axes[0] || 0)];
}

setInterval(() => { // the pilot's command at 20 Hz (the server stops the robot without it)
  let [v, w] = readGamepad();
  if (held.has('up')) v += 1;
  if (held.has('down')) v -= 1;
  if (held.has('left')) w += 1;
  if (held.has('right')) w -= 1;
  const c = (x) => Math.round(1000 * Math.max(-1, Math.min(1, x))) / 1000;
  send({ type: 'cmd', v: c(v), w: c(w) });
}, 50);
setInterval(() => send({ type: 'ping', t: performance.now() }), 1000);

function record(action) {
  const msg = { type: 'record', action };
  if (action === 'start') msg.route = $('route').value.trim();
  send(msg);
}
$('b-start').onclick = () => record('start');
$('b-pause').onclick = () => record('pause');
$('b-resume').onclick = () => record('resume');
$('b-undo').onclick = () => record('undo');
$('b-discard').onclick = () => { if (confirm('Discard the whole recording?')) record('discard'); };
$('b-reset').onclick = () => send({ type: 'reset' });
$('b-save').onclick = () => send({ type: 'save', route: $('route').value.trim(),
  force: $('force').checked, overwrite: $('overwrite').checked });
for (const b of document.querySelectorAll('#controls button')) b.addEventListener('mouseup', () => b.blur());

// ------------------------------------------------------------------------------- loop
let fpsT = performance.now();
let fpsFrames = 0;
let fpsStates = 0;
let lastT = performance.now();
let frameNo = 0;
function frame(now) {
  requestAnimationFrame(frame);
  const dt = Math.min(0.1, (now - lastT) / 1000);
  lastT = now;
  const st = stats.last;
  if (st) {
    const yaw = st.yaw_rad;
    const p = robot.position;
    const want = new THREE.Vector3(p.x - chaseDist * Math.cos(yaw), p.y - chaseDist * Math.sin(yaw),
      p.z + 0.45 * chaseDist);
    camera.position.lerp(want, 1 - Math.exp(-4 * dt));
    camera.lookAt(p.x + 2 * Math.cos(yaw), p.y + 2 * Math.sin(yaw), p.z + 0.5);
  }
  renderer.render(scene, camera);
  stats.frames += 1;
  fpsFrames += 1;
  if (++frameNo % 6 === 0) drawMinimap();
  if (now - fpsT > 1000) {
    stats.fps = (1000 * fpsFrames) / (now - fpsT);
    stats.stateHz = (1000 * (stats.states - fpsStates)) / (now - fpsT);
    fpsStates = stats.states;
    const pr = stats.fps < 24 ? Math.max(0.5, pixelRatio * 0.8)
      : stats.fps > 50 ? Math.min(maxRatio, pixelRatio * 1.25) : pixelRatio;
    if (Math.abs(pr - pixelRatio) > 1e-3) { pixelRatio = pr; renderer.setPixelRatio(pr); resize(); }
    stats.pixelRatio = pixelRatio;
    fpsFrames = 0;
    fpsT = now;
    $('perf').textContent = `${stats.fps.toFixed(0)} fps · ${stats.stateHz.toFixed(0)} Hz · ` +
      `${$('perf').dataset.rtt || '–'} ms · ${(stats.meshTriangles / 1000).toFixed(0)}k tris · ` +
      `res ${(100 * pixelRatio).toFixed(0)} %`;
  }
}

async function main() {
  site = await (await fetch(`api/site${q}`)).json();
  $('site').textContent = `· ${site.site}`;
  $('route').value = site.route;
  const [x, y, yaw] = site.start_pose;
  camera.position.set(x - 10 * Math.cos(yaw), y - 10 * Math.sin(yaw), 6);
  camera.lookAt(x, y, 0);
  for (const [, mx, my, mz] of site.marks) {
    const m = new THREE.Mesh(new THREE.BoxGeometry(0.3, 0.3, 0.06),
      new THREE.MeshBasicMaterial({ color: 0xffe000 }));
    m.position.set(mx, my, mz + 0.04);
    scene.add(m);
  }
  setupMinimap();
  loadForecast().catch((e) => log(`forecast: ${e}`, 'error'));
  await loadMesh();
  connect();
  requestAnimationFrame(frame);
  stats.ready = true;
  log(`mesh: ${site.mesh.triangles} triangles (${site.mesh.source}, ${site.mesh.source_triangles} in the source)`);
}
main().catch((e) => { stats.errors.push({ message: String(e) }); log(String(e), 'error'); });
