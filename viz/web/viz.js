// tensorhap-viz's page: one WebSocket to the gateway (docs/viz.md, "Wire format"), a three.js view of the deforming
// organ, the tools, the force arrow and the contact nodes, a force plot and the real-time and safety panels.
// Everything is redrawn at most once per animation frame, from the newest state; window.tensorhapViz exposes what
// was last rendered (for the browser test and for latency measurements).
import * as THREE from 'three';
import { OrbitControls } from 'three/addons/controls/OrbitControls.js';
import { ForcePlot } from './plot.js';

const $ = (id) => document.getElementById(id);

// What a test or a latency probe reads. Times are wall-clock microseconds since the epoch (performance.timeOrigin +
// performance.now()), comparable with draw_t.utime on the same machine.
const probe = {
  connected: false,
  hello: null,
  load: null,
  patches: 0,
  draws_received: 0,
  frames_rendered: 0,
  render_ms: 0,   // running mean of renderer.render()'s duration
  plot_ms: 0,     // and of the force plot's
  last: null,     // {tick, utime, gw_utime, received_us, rendered_us, f_out_N, text: {mag, x, y, z}}
  latency: [],    // the last 2000 rendered draws: {tick, t_ns, utime, gw_utime, received_us, rendered_us}
  colours: null,  // the vertices' share in the map's cool (< 0.25 of the scale) and warm (> 0.75) ends: {cool, warm, n, scale_m}
};
window.tensorhapViz = probe;
const nowUs = () => (performance.timeOrigin + performance.now()) * 1000;

// ---------------------------------------------------------------------------------------------------- 3D view
const view = $('view');
// ?aa=0 turns antialiasing off: on a software renderer (headless Chromium's SwiftShader) it costs most of a frame.
const params = new URLSearchParams(location.search);
const renderer = new THREE.WebGLRenderer({ antialias: params.get('aa') !== '0', preserveDrawingBuffer: true });
renderer.setPixelRatio(window.devicePixelRatio || 1);
renderer.setClearColor(0x0d1117, 1);
view.appendChild(renderer.domElement);
const scene = new THREE.Scene();
const camera = new THREE.PerspectiveCamera(40, 1, 1e-4, 100);
camera.up.set(0, 0, 1);  // scene frame: +z up (docs/config.md)
camera.position.set(0.25, -0.25, 0.2);
const controls = new OrbitControls(camera, renderer.domElement);
controls.addEventListener('change', () => { dirty = true; });
// Moderate light: brighter washes the colour map out towards white.
scene.add(new THREE.HemisphereLight(0xffffff, 0x404050, 1.3));
const sun = new THREE.DirectionalLight(0xffffff, 0.9);
scene.add(sun);
scene.add(camera);
sun.position.set(0.3, 0.5, 1);
camera.add(sun);  // the key light follows the camera so the organ never turns its dark side to the viewer

const organ = new THREE.Group();
const tools = new THREE.Group();
scene.add(organ, tools);
const organMaterial = new THREE.MeshLambertMaterial({ vertexColors: true, side: THREE.DoubleSide });
// see-through, so the indentation under the tool stays visible
const toolMaterial = new THREE.MeshLambertMaterial({ color: 0xb8c4d6, transparent: true, opacity: 0.45,
  depthWrite: false });
const arrow = new THREE.ArrowHelper(new THREE.Vector3(0, 0, 1), new THREE.Vector3(), 0.01, 0xffd33d);
arrow.visible = false;
scene.add(arrow);
const contactGeometry = new THREE.BufferGeometry();
const contactPoints = new THREE.Points(contactGeometry, new THREE.PointsMaterial({ color: 0xffffff, size: 6,
  sizeAttenuation: false }));
contactPoints.frustumCulled = false;
scene.add(contactPoints);

let patches = new Map();  // patch -> {rest, disp, maxDisp, mesh}
let toolMeshes = [];
let loadKey = null;
let colorScale_m = 1e-3;
let dirty = true;
let pendingDraw = null;
let pendingDisp = false;
let sceneSize_m = 0.1;

function resize() {
  const w = view.clientWidth, h = view.clientHeight;
  renderer.setSize(w, h, false);
  renderer.domElement.style.width = '100%';
  renderer.domElement.style.height = '100%';
  camera.aspect = w / Math.max(1, h);
  camera.updateProjectionMatrix();
  dirty = true;
}
new ResizeObserver(resize).observe(view);

// Displacement magnitude -> colour: blue (0) through yellow to red (the scale's top), RdYlBu reversed.
const STOPS = [[0.17, 0.48, 0.71], [0.67, 0.85, 0.91], [1.0, 1.0, 0.75], [0.99, 0.68, 0.38], [0.84, 0.1, 0.11]];
function colormap(v, out, o) {
  const x = Math.min(1, Math.max(0, v)) * (STOPS.length - 1);
  const i = Math.min(STOPS.length - 2, Math.floor(x)), f = x - i;
  for (let k = 0; k < 3; k++) out[o + k] = STOPS[i][k] * (1 - f) + STOPS[i + 1][k] * f;
}
(function drawLegend() {
  const c = $('legend-bar'), g = c.getContext('2d'), rgb = [0, 0, 0];
  for (let yy = 0; yy < c.height; yy++) {
    colormap(1 - yy / (c.height - 1), rgb, 0);
    g.fillStyle = `rgb(${rgb.map((v) => Math.round(v * 255)).join(',')})`;
    g.fillRect(0, yy, c.width, 1);
  }
})();

function onLoad(m) {
  const key = `${m.generation}/${m.load_seq}`;
  probe.load = m;
  $('scene').textContent = `${m.scene} · ${m.num_surface_nodes} nodes · ${m.num_triangles} triangles · ` +
    `${(1 / m.period_s).toFixed(0)} Hz loop`;
  if (key === loadKey) return;
  loadKey = key;
  for (const p of patches.values()) { organ.remove(p.mesh); p.mesh.geometry.dispose(); }
  patches = new Map();
  for (const t of toolMeshes) { tools.remove(t); t.geometry.dispose(); }
  toolMeshes = m.tools.map((t) => {
    // A capsule from its tip (the lower sphere centre) up its axis (scene frame, load_t.tools[].axis).
    const g = t.shape === 'capsule'
      ? new THREE.CapsuleGeometry(t.radius_m, t.length_m, 6, 16).translate(0, t.length_m / 2, 0)
      : new THREE.SphereGeometry(t.radius_m, 24, 16);
    const mesh = new THREE.Mesh(g, toolMaterial);
    if (t.shape === 'capsule' && t.axis)
      mesh.quaternion.setFromUnitVectors(new THREE.Vector3(0, 1, 0), new THREE.Vector3(...t.axis).normalize());
    mesh.visible = false;
    tools.add(mesh);
    return mesh;
  });
  const lo = new THREE.Vector3(...m.bbox_min), hi = new THREE.Vector3(...m.bbox_max);
  const center = lo.clone().add(hi).multiplyScalar(0.5);
  sceneSize_m = Math.max(1e-3, hi.distanceTo(lo));
  controls.target.copy(center);
  // from the front, above: the scene's +z is up and tools come from above
  camera.position.copy(center).add(new THREE.Vector3(0.35, -0.8, 0.9).multiplyScalar(sceneSize_m * 0.95));
  camera.near = sceneSize_m / 100;
  camera.far = sceneSize_m * 20;
  camera.updateProjectionMatrix();
  controls.update();
  dirty = true;
}

function parseBinary(buf) {
  const dv = new DataView(buf);
  const tag = String.fromCharCode(dv.getUint8(0), dv.getUint8(1), dv.getUint8(2), dv.getUint8(3));
  const n = dv.getUint32(4, true);
  const head = JSON.parse(new TextDecoder().decode(new Uint8Array(buf, 8, n)));
  return { tag, head, offset: 8 + n };
}

function onRest(buf, head, off) {
  if (`${head.generation}/${head.load_seq}` !== loadKey) return;
  const nv = head.num_vertices, nt = head.num_triangles;
  const node = new Int32Array(buf, off, nv); off += 4 * nv;
  const rest = new Float32Array(buf, off, 3 * nv); off += 12 * nv;
  const tri = new Uint32Array(buf, off, 3 * nt);
  const old = patches.get(head.patch);
  if (old) { organ.remove(old.mesh); old.mesh.geometry.dispose(); }
  const g = new THREE.BufferGeometry();
  g.setAttribute('position', new THREE.BufferAttribute(new Float32Array(rest), 3));
  g.setAttribute('color', new THREE.BufferAttribute(new Float32Array(3 * nv), 3));
  g.setIndex(new THREE.BufferAttribute(new Uint32Array(tri), 1));
  const mesh = new THREE.Mesh(g, organMaterial);
  mesh.frustumCulled = false;
  organ.add(mesh);
  // A repeated rest patch keeps the displacement it had: the next DISP comes only when it changes.
  const keep = old && old.rest.length === rest.length;
  patches.set(head.patch, { node, rest: new Float32Array(rest), disp: keep ? old.disp : null,
    maxDisp: keep ? old.maxDisp : 0, mesh });
  probe.patches = patches.size;
  pendingDisp = true;
}

function onDisp(buf, head, off) {
  const p = patches.get(head.patch);
  if (!p || `${head.generation}/${head.load_seq}` !== loadKey || head.num_vertices * 3 !== p.rest.length) return;
  p.disp = new Float32Array(buf.slice(off, off + 12 * head.num_vertices));
  p.maxDisp = head.max_displacement_m;
  pendingDisp = true;
}

function applyDisplacements() {
  let maxDisp = 0;
  for (const p of patches.values()) maxDisp = Math.max(maxDisp, p.maxDisp);
  // A scale that steps through round values (at most a third apart), so colours do not flicker with every small
  // change and the deepest point always lies in the warm quarter of the map (above 3/4 of the scale).
  colorScale_m = colourScaleCeil(Math.max(maxDisp, 0.5e-3));
  $('legend-max').textContent = `${Number((colorScale_m * 1e3).toPrecision(3))} mm`;
  let cool = 0, warm = 0, n = 0;
  for (const p of patches.values()) {
    const pos = p.mesh.geometry.attributes.position, col = p.mesh.geometry.attributes.color;
    const d = p.disp;
    for (let i = 0; i < p.rest.length; i += 3) {
      const dx = d ? d[i] : 0, dy = d ? d[i + 1] : 0, dz = d ? d[i + 2] : 0;
      pos.array[i] = p.rest[i] + dx; pos.array[i + 1] = p.rest[i + 1] + dy; pos.array[i + 2] = p.rest[i + 2] + dz;
      const v = Math.hypot(dx, dy, dz) / colorScale_m;
      colormap(v, col.array, i);
      n++;
      if (v < 0.25) cool++;
      else if (v > 0.75) warm++;
    }
    pos.needsUpdate = true;
    col.needsUpdate = true;
    p.mesh.geometry.computeVertexNormals();
  }
  probe.colours = { cool: cool / Math.max(1, n), warm: warm / Math.max(1, n), n, scale_m: colorScale_m };
}

// The smallest of 1, 1.25, 1.5, 2, 2.5, 3, 4, 5, 6, 7.5, 10 (× a power of ten) that is at least v. Neighbours are at
// most 4/3 apart, so v / scale > 3/4.
function colourScaleCeil(v) {
  const e = Math.pow(10, Math.floor(Math.log10(v)));
  for (const m of [1, 1.25, 1.5, 2, 2.5, 3, 4, 5, 6, 7.5, 10]) if (v <= m * e * (1 + 1e-9)) return m * e;
  return 10 * e;
}

// ------------------------------------------------------------------------------------------------ the panels
const plot = new ForcePlot($('plot'));
// Forces to 0.1 mN: the soft liver pushes back with a few hundredths of a newton.
const fmt = (v, d = 4) => (Number.isFinite(v) ? v.toFixed(d) : '–');
const setFlag = (el, on) => { el.classList.toggle('on', !!on); el.classList.toggle('off', !on); };
let rateWindow = [];

function applyDraw(d) {
  const f = d.f_out_N;
  const mag = Math.hypot(f[0], f[1], f[2]);
  $('force-mag').textContent = fmt(mag);
  $('force-x').textContent = fmt(f[0]);
  $('force-y').textContent = fmt(f[1]);
  $('force-z').textContent = fmt(f[2]);
  $('force-model').textContent = fmt(Math.hypot(...d.f_model_N));
  $('indentation').textContent = d.tools.length ? `${fmt(d.tools[0].indentation_m * 1e3, 2)} mm` : '–';
  $('contacts').textContent = String(d.contact_node.length);
  $('tick').textContent = String(d.tick);
  const rt = d.rt;
  $('rt-rate').textContent = `${fmt(rt.rate_hz, 0)} Hz`;
  $('rt-p50').textContent = `${fmt(rt.step_p50_us, 1)} µs`;
  $('rt-p99').textContent = `${fmt(rt.step_p99_us, 1)} µs`;
  $('rt-p999').textContent = `${fmt(rt.step_p999_us, 1)} µs`;
  $('rt-max').textContent = `${fmt(rt.step_max_us, 1)} µs`;
  $('rt-overruns').textContent = String(rt.overruns);
  $('rt-missed').textContent = String(rt.ticks_missed);
  const s = d.safety;
  setFlag($('s-enabled'), s.enabled);
  setFlag($('s-live'), s.live);
  setFlag($('s-rig'), s.rig_ok);
  $('s-faults').textContent = s.faults ? `0x${(s.faults >>> 0).toString(16)}` : 'none';
  $('s-contact').textContent = String(s.contact_status);
  const fault = $('fault');
  const faultText = s.faults_text || (s.faults ? `fault bits 0x${(s.faults >>> 0).toString(16)}` : '');
  fault.hidden = !faultText;
  fault.textContent = faultText ? `FAULT: ${faultText}` : '';

  // tools at their tips (a capsule along its axis from the load)
  d.tools.forEach((t, i) => {
    const m = toolMeshes[i];
    if (!m) return;
    m.position.set(...t.tip_m);
    m.visible = true;
  });
  // The arrow: the force rendered on the hand (after safety), in the scene frame (draw_t.f_out_scene_N).
  const r = new THREE.Vector3(...(d.f_out_scene_N ?? [0, 0, 0]));
  if (d.tools.length && mag > 1e-4 && r.lengthSq() > 0) {
    // log scale: 1 mN is 4% of the organ's size, 10 N 36%
    const len = sceneSize_m * Math.min(0.36, Math.max(0.04, 0.04 + 0.08 * Math.log10(mag / 1e-3)));
    arrow.position.set(...d.tools[0].tip_m);
    arrow.setDirection(r.normalize());
    arrow.setLength(len, Math.min(len * 0.3, sceneSize_m * 0.05), Math.min(len * 0.15, sceneSize_m * 0.025));
    arrow.visible = true;
  } else {
    arrow.visible = false;
  }
  contactGeometry.setAttribute('position', new THREE.BufferAttribute(new Float32Array(d.contact_position_m), 3));

  plot.push(Number(d.t_ns) / 1e9, f);
  return mag;
}

// ------------------------------------------------------------------------------------------------ the socket
let socket = null;
let retryMs = 250;
let lastDrawAt = 0;
let connectedText = 'connected';

function setConnection(text, ok) {
  const el = $('connection');
  el.textContent = text;
  el.className = `conn ${ok ? 'ok' : 'bad'}`;
}

function connect() {
  socket = new WebSocket(`ws://${location.host}/ws`, 'tensorhap-viz');
  socket.binaryType = 'arraybuffer';
  socket.onopen = () => { probe.connected = true; retryMs = 250; setConnection('connected', true); };
  socket.onclose = () => {
    probe.connected = false;
    setConnection(`disconnected; retrying in ${(retryMs / 1000).toFixed(1)} s`, false);
    setTimeout(connect, retryMs);
    retryMs = Math.min(5000, retryMs * 2);
  };
  socket.onmessage = (ev) => {
    if (typeof ev.data === 'string') {
      const m = JSON.parse(ev.data);
      if (m.type === 'draw') {
        m.received_us = nowUs();
        probe.draws_received++;
        pendingDraw = m;  // only the newest is drawn
        lastDrawAt = performance.now();
      } else if (m.type === 'load') {
        onLoad(m);
      } else if (m.type === 'hello') {
        probe.hello = m;
        connectedText = `connected · ${m.source === 'log' ? `log ${m.name.split('/').pop()} ×${m.speed}` : m.name}`;
        setConnection(connectedText, true);
      }
      return;
    }
    const { tag, head, offset } = parseBinary(ev.data);
    if (tag === 'REST') onRest(ev.data, head, offset);
    else if (tag === 'DISP') onDisp(ev.data, head, offset);
  };
}

// ------------------------------------------------------------------------------------------------ the frame
function frame() {
  requestAnimationFrame(frame);
  const draw = pendingDraw;
  pendingDraw = null;
  if (pendingDisp) { applyDisplacements(); pendingDisp = false; dirty = true; }
  let mag = null;
  if (draw) { mag = applyDraw(draw); dirty = true; }
  if (dirty) {
    const t0 = performance.now();
    renderer.render(scene, camera);
    const t1 = performance.now();
    plot.draw();
    dirty = false;
    probe.frames_rendered++;
    // what a frame costs here (the browser test prints it: software WebGL is slow)
    probe.render_ms = 0.9 * probe.render_ms + 0.1 * (t1 - t0);
    probe.plot_ms = 0.9 * probe.plot_ms + 0.1 * (performance.now() - t1);
  }
  if (draw) {
    const rendered_us = nowUs();
    probe.last = {
      tick: draw.tick, utime: draw.utime, gw_utime: draw.gw_utime, received_us: draw.received_us, rendered_us,
      replay: draw.replay, f_out_N: draw.f_out_N, magnitude_N: mag,
      text: { mag: $('force-mag').textContent, x: $('force-x').textContent, y: $('force-y').textContent,
        z: $('force-z').textContent },
    };
    probe.latency.push({ tick: draw.tick, t_ns: draw.t_ns, utime: draw.utime, gw_utime: draw.gw_utime,
      received_us: draw.received_us, rendered_us });
    if (probe.latency.length > 2000) probe.latency.splice(0, probe.latency.length - 2000);
    rateWindow.push(performance.now());
  }
  const t = performance.now();
  while (rateWindow.length && rateWindow[0] < t - 1000) rateWindow.shift();
  $('fps').textContent = String(rateWindow.length);
  if (probe.connected && lastDrawAt && t - lastDrawAt > 2000)
    setConnection(`connected · no data for ${((t - lastDrawAt) / 1000).toFixed(0)} s`, false);
  else if (probe.connected && lastDrawAt && $('connection').classList.contains('bad'))
    setConnection(connectedText, true);
}

resize();
connect();
requestAnimationFrame(frame);
