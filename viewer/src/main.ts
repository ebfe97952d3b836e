// The droplet viewer page: connects to /ws, draws the streamed particles and the box,
// and sends the controls of the panel, the mouse and the keyboard.
import * as THREE from 'three';
import { OrbitControls } from 'three/examples/jsm/controls/OrbitControls.js';
import { FluidRenderer } from './fluid';
import { Particles } from './particles';
import type { ColorBy, Control, Geometry, GravityMode, Quat, ServerMessage, State, SurfaceTensionMethod } from './protocol';
import { dragRotation, keyRotation } from './rotation';
import { decodeFrame, FrameError, type Scratch } from './stream';

const $ = <T extends HTMLElement>(id: string) => {
  const el = document.getElementById(id);
  if (!el) throw new Error(`missing #${id}`);
  return el as T;
};

// ---------------------------------------------------------------- scene and renderer

const container = $<HTMLDivElement>('view');
const renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
renderer.setPixelRatio(Math.min(window.devicePixelRatio, 2));
renderer.setClearColor(0x1b1c1f);
container.appendChild(renderer.domElement);
renderer.domElement.tabIndex = 0;

const scene = new THREE.Scene();
const camera = new THREE.PerspectiveCamera(45, 1, 0.01, 100);
camera.position.set(0.9, 0.7, 2.4);
const controls = new OrbitControls(camera, renderer.domElement);
controls.enableDamping = true;
controls.dampingFactor = 0.15;

const particles = new Particles();
scene.add(particles.points);

const fluid = new FluidRenderer(renderer);
type RenderMode = 'spheres' | 'surface';
let renderMode: RenderMode = new URLSearchParams(location.search).get('render') === 'surface' ? 'surface' : 'spheres';

const boxLines = new THREE.LineSegments(
  new THREE.EdgesGeometry(new THREE.BoxGeometry(1, 1, 1)),
  new THREE.LineBasicMaterial({ color: 0xb8bcc6 }),
);
scene.add(boxLines);
const axes = new THREE.AxesHelper(0.15);
boxLines.add(axes);

// Obstacles, in the box's frame: the group follows the box's position and orientation.
const obstacles = new THREE.Group();
scene.add(obstacles);
scene.add(new THREE.HemisphereLight(0xdde6f0, 0x303238, 1.6));
const sun = new THREE.DirectionalLight(0xffffff, 1.4);
sun.position.set(1, 2, 1.5);
scene.add(sun);
const obstacleMaterial = new THREE.MeshStandardMaterial({ color: 0x9a8f80, roughness: 0.85, metalness: 0 });

function setGeometry(g: Geometry) {
  for (const child of [...obstacles.children]) {
    obstacles.remove(child);
    (child as THREE.Mesh).geometry.dispose();
  }
  for (const s of g.solids) {
    let geometry: THREE.BufferGeometry;
    const mesh = new THREE.Mesh();
    switch (s.shape) {
      case 'box':
        geometry = new THREE.BoxGeometry(2 * s.half_extents[0], 2 * s.half_extents[1], 2 * s.half_extents[2]);
        mesh.position.set(...s.center);
        break;
      case 'sphere':
        geometry = new THREE.SphereGeometry(s.radius, 48, 24);
        mesh.position.set(...s.center);
        break;
      case 'cylinder':
        geometry = new THREE.CylinderGeometry(s.radius, s.radius, 2 * s.half_height, 48);
        mesh.position.set(...s.center);
        // three.js cylinders stand along y.
        mesh.quaternion.setFromUnitVectors(new THREE.Vector3(0, 1, 0), new THREE.Vector3(...s.axis).normalize());
        break;
      case 'mesh': {
        geometry = new THREE.BufferGeometry();
        geometry.setAttribute('position', new THREE.Float32BufferAttribute(s.vertices.flat(), 3));
        geometry.setIndex(s.triangles.flat());
        geometry.computeVertexNormals();
        break;
      }
    }
    mesh.geometry = geometry;
    mesh.material = obstacleMaterial;
    obstacles.add(mesh);
  }
  page.obstacles = g.solids.map((s) => s.shape);
}

function resize() {
  const w = container.clientWidth || window.innerWidth;
  const h = container.clientHeight || window.innerHeight;
  renderer.setSize(w, h, false);
  renderer.domElement.style.width = `${w}px`;
  renderer.domElement.style.height = `${h}px`;
  camera.aspect = w / h;
  camera.updateProjectionMatrix();
  particles.setViewport(h * renderer.getPixelRatio(), camera.fov);
}
window.addEventListener('resize', resize);
resize();

// ---------------------------------------------------------------- page state

/** What the page knows; exposed as `window.__droplet` for the browser tests. */
const page = {
  state: null as State | null,
  framesReceived: 0,
  lastFrame: null as { count: number; step: number; time: number; quaternion: Quat } | null,
  controlsSent: 0,
  /** Attribute kind of the last frame (0 none, 1 speed, 2 density, 3 surface flag). */
  lastAttributeKind: 0,
  errors: [] as string[],
  /** Shapes of the obstacles drawn (from the last geometry message). */
  obstacles: [] as string[],
  fps: 0,
  connected: false,
  /** Recent states (newest last): for tests and debugging. */
  history: [] as { time: number; step: number; generation: number; mode: GravityMode; com: number[]; paused: boolean }[],
  /** Resolution of the water surface's depth targets (1 or 0.5, lowered when slow). */
  fluidResolution(): number {
    return fluid.resolution;
  },
  /** How the fluid is drawn: 'spheres' or 'surface' (screen-space water surface). */
  renderMode(): RenderMode {
    return renderMode;
  },
  setRenderMode(mode: RenderMode) {
    setRenderMode(mode);
  },
  /** Projected particles of the last frame in CSS pixels: [x, y] pairs (for tests). */
  particlesOnScreen(): number[][] {
    const rect = renderer.domElement.getBoundingClientRect();
    const out: number[][] = [];
    const p = new THREE.Vector3();
    const a = particles.positions;
    for (let i = 0; i < particles.count; i++) {
      p.set(a[3 * i], a[3 * i + 1], a[3 * i + 2]).project(camera);
      out.push([rect.left + ((p.x + 1) / 2) * rect.width, rect.top + ((1 - p.y) / 2) * rect.height]);
    }
    return out;
  },
  /** Points the camera at `center` from `distance` along its current direction. */
  frameCamera(center: [number, number, number], distance: number) {
    const direction = camera.position.clone().sub(controls.target).normalize();
    controls.target.set(...center);
    camera.position.copy(controls.target).addScaledVector(direction, distance);
    controls.update();
  },
  /** The camera's up vector in world space (what camera mode sends). */
  cameraUp(): number[] {
    return new THREE.Vector3(0, 1, 0).applyQuaternion(camera.quaternion).toArray();
  },
  /** The box's projected bounding rectangle in CSS pixels: [x0, y0, x1, y1]. */
  boxRect(): [number, number, number, number] {
    const rect = renderer.domElement.getBoundingClientRect();
    let x0 = Infinity, y0 = Infinity, x1 = -Infinity, y1 = -Infinity;
    for (let i = 0; i < 8; i++) {
      const p = new THREE.Vector3(i & 1 ? 0.5 : -0.5, i & 2 ? 0.5 : -0.5, i & 4 ? 0.5 : -0.5);
      p.applyMatrix4(boxLines.matrixWorld).project(camera);
      const x = rect.left + ((p.x + 1) / 2) * rect.width;
      const y = rect.top + ((1 - p.y) / 2) * rect.height;
      x0 = Math.min(x0, x); x1 = Math.max(x1, x); y0 = Math.min(y0, y); y1 = Math.max(y1, y);
    }
    return [x0, y0, x1, y1];
  },
};
(window as unknown as { __droplet: typeof page }).__droplet = page;

let gravityMode: GravityMode = 'fixed';
/** Latest box orientation from the server (frames carry it). */
let boxQuat: Quat = [0, 0, 0, 1];
let lastGeneration = -1;
/** When the page last sent a box rotation (ms, performance.now()). */
let lastRotationSent = -Infinity;
let cameraFittedFor = '';

// ---------------------------------------------------------------- connection

let ws: WebSocket | null = null;
const scratch: Scratch = {};

function send(control: Control) {
  if (ws && ws.readyState === WebSocket.OPEN) {
    ws.send(JSON.stringify(control));
    page.controlsSent++;
  }
}

function setConnection(ok: boolean, text: string) {
  const el = $('connection');
  el.textContent = text;
  el.className = ok ? 'good' : 'bad';
  page.connected = ok;
}

function showMessage(text: string) {
  $('message').textContent = text;
}

function connect() {
  const url = `${location.protocol === 'https:' ? 'wss' : 'ws'}://${location.host}/ws`;
  const socket = new WebSocket(url);
  socket.binaryType = 'arraybuffer';
  ws = socket;
  socket.onopen = () => setConnection(true, 'connected');
  socket.onclose = () => {
    setConnection(false, 'disconnected, retrying…');
    setTimeout(connect, 1000);
  };
  socket.onmessage = (event) => {
    if (event.data instanceof ArrayBuffer) onFrame(event.data);
    else onText(String(event.data));
  };
}

let pendingFrame: ArrayBuffer | null = null;

function onFrame(data: ArrayBuffer) {
  // Decoded once per animation frame: only the latest one counts.
  pendingFrame = data;
  page.framesReceived++;
}

function applyPendingFrame() {
  if (!pendingFrame) return;
  const data = pendingFrame;
  pendingFrame = null;
  try {
    const f = decodeFrame(data, scratch);
    particles.update(f);
    // Keys rotate from the latest orientation the page asked for until the server has
    // had time to apply it; afterwards the server's orientation wins (angular velocity).
    if (performance.now() - lastRotationSent > 300) boxQuat = f.boxQuaternion;
    boxLines.position.set(...f.boxCenter);
    boxLines.quaternion.set(...f.boxQuaternion);
    boxLines.scale.setScalar(2 * f.boxHalfSize);
    obstacles.position.set(...f.boxCenter);
    obstacles.quaternion.set(...f.boxQuaternion);
    page.lastAttributeKind = f.attributeKind;
    page.lastFrame = { count: f.count, step: f.step, time: f.time, quaternion: f.boxQuaternion };
    fitCamera(f.boxCenter, f.boxHalfSize);
  } catch (e) {
    const message = e instanceof FrameError ? e.message : String(e);
    page.errors.push(message);
    showMessage(`bad frame: ${message}`);
  }
}

function fitCamera(center: [number, number, number], halfSize: number) {
  const key = `${page.state?.scene}:${center}:${halfSize}`;
  if (key === cameraFittedFor) return;
  cameraFittedFor = key;
  const target = new THREE.Vector3(...center);
  const direction = camera.position.clone().sub(controls.target).normalize();
  controls.target.copy(target);
  camera.position.copy(target).addScaledVector(direction, halfSize * 5.2);
  camera.near = halfSize * 0.02;
  camera.far = halfSize * 50;
  camera.updateProjectionMatrix();
}

function onText(text: string) {
  let msg: ServerMessage;
  try {
    msg = JSON.parse(text) as ServerMessage;
  } catch {
    showMessage('bad message from the server');
    return;
  }
  switch (msg.type) {
    case 'state':
      onState(msg);
      break;
    case 'geometry':
      setGeometry(msg);
      break;
    case 'ack':
      onState(msg.state);
      if (msg.note) showMessage(msg.note);
      break;
    case 'scenes': {
      const select = $<HTMLSelectElement>('scene');
      select.replaceChildren(
        ...msg.scenes.map((s) => {
          const o = document.createElement('option');
          o.value = s.name;
          o.textContent = s.title === s.name ? s.name : `${s.title} (${s.name})`;
          return o;
        }),
      );
      if (page.state) select.value = page.state.scene;
      break;
    }
    case 'error':
      page.errors.push(msg.message);
      showMessage(`${msg.control ? msg.control + ': ' : ''}${msg.message}`);
      break;
    case 'event':
      if (msg.event === 'blow_up') showMessage(msg.message);
      break;
  }
}

const paramKeys = ['surface_tension', 'viscosity', 'stiffness', 'time_step'] as const;

function onState(s: State) {
  page.state = s;
  page.history.push({
    time: s.time,
    step: s.step,
    generation: s.generation,
    mode: s.gravity.mode,
    com: s.center_of_mass,
    paused: s.paused,
  });
  if (page.history.length > 500) page.history.splice(0, 100);
  $('sps').textContent = s.steps_per_second.toFixed(0);
  $('particles').textContent = s.particles.toLocaleString('en');
  $('density-error').textContent = `${(100 * s.density_error).toFixed(2)} %`;
  $('pressure-solver').textContent = s.pressure_solver;
  $('solver-iterations').textContent = s.solver
    ? `${s.solver.divergence_iterations} + ${s.solver.density_iterations} (avg ${(100 * s.solver.density_solve_error).toFixed(2)} %)`
    : '–';
  $('sim-step').textContent = String(s.step);
  $('sim-time').textContent = `${s.time.toFixed(3)} s`;
  $('sim-rate').textContent =
    s.speed === null ? `${s.sim_rate.toFixed(2)}×` : `${s.sim_rate.toFixed(2)}× of ${s.speed}×`;
  const speed = $<HTMLSelectElement>('speed');
  const speedValue = s.speed === null ? 'max' : String(s.speed);
  if (document.activeElement !== speed) {
    // A pace set elsewhere (--speed) that the menu lacks gets its own entry.
    if (![...speed.options].some((o) => o.value === speedValue)) {
      speed.add(new Option(`${speedValue}×`, speedValue));
    }
    speed.value = speedValue;
  }
  $('max-speed').textContent = `${s.max_speed.toFixed(2)} m/s`;
  $('pause').textContent = s.paused ? 'resume' : 'pause';
  particles.setRadius(0.5 * s.params.particle_spacing);
  if (s.gravity.mode !== gravityMode) {
    gravityMode = s.gravity.mode;
  }
  for (const b of document.querySelectorAll<HTMLButtonElement>('[data-mode]')) {
    b.classList.toggle('active', b.dataset.mode === gravityMode);
  }
  // After a (re)build, show the scene's values in the panel.
  if (s.generation !== lastGeneration) {
    lastGeneration = s.generation;
    for (const key of paramKeys) setParamField(key, s.params[key]);
    const spacing = $<HTMLInputElement>('particle_spacing');
    if (document.activeElement !== spacing) spacing.value = String(s.params.particle_spacing);
    $<HTMLSelectElement>('scene').value = s.scene;
    if (s.last_error) showMessage(s.last_error);
  }
  $<HTMLSelectElement>('color').value = s.color;
  const method = $<HTMLSelectElement>('surface_tension_method');
  if (document.activeElement !== method) method.value = s.params.surface_tension_method;
  $<HTMLInputElement>('compact').checked = s.compact;
}

// ---------------------------------------------------------------- panel

/** Log-scale ranges of the sliders. */
const ranges: Record<(typeof paramKeys)[number], [number, number]> = {
  surface_tension: [0.001, 10],
  viscosity: [0.001, 20],
  stiffness: [10, 100000],
  time_step: [1e-5, 2e-3],
};

function toSlider(key: (typeof paramKeys)[number], v: number) {
  const [lo, hi] = ranges[key];
  const t = (Math.log(Math.max(v, lo)) - Math.log(lo)) / (Math.log(hi) - Math.log(lo));
  return String(Math.round(1000 * Math.min(Math.max(t, 0), 1)));
}

function fromSlider(key: (typeof paramKeys)[number], s: string) {
  const [lo, hi] = ranges[key];
  const t = Number(s) / 1000;
  if (t <= 0 && key !== 'stiffness' && key !== 'time_step') return 0;
  return Number(Math.exp(Math.log(lo) + t * (Math.log(hi) - Math.log(lo))).toPrecision(3));
}

function setParamField(key: (typeof paramKeys)[number], v: number) {
  const field = $<HTMLInputElement>(key);
  const slider = $<HTMLInputElement>(`${key}-range`);
  if (document.activeElement !== field) field.value = String(Number(v.toPrecision(4)));
  if (document.activeElement !== slider) slider.value = toSlider(key, v);
}

for (const key of paramKeys) {
  const field = $<HTMLInputElement>(key);
  const slider = $<HTMLInputElement>(`${key}-range`);
  field.addEventListener('change', () => {
    const v = Number(field.value);
    if (field.value.trim() === '' || !Number.isFinite(v)) {
      showMessage(`${key}: not a number`);
      return;
    }
    slider.value = toSlider(key, v);
    send({ type: 'params', [key]: v });
  });
  slider.addEventListener('input', () => {
    field.value = String(fromSlider(key, slider.value));
  });
  slider.addEventListener('change', () => {
    send({ type: 'params', [key]: fromSlider(key, slider.value) });
  });
}

$<HTMLInputElement>('particle_spacing').addEventListener('change', (e) => {
  const v = Number((e.target as HTMLInputElement).value);
  if (Number.isFinite(v) && v > 0) send({ type: 'spacing', particle_spacing: v });
  else showMessage('particle spacing must be a positive number');
});

function setGravity(mode: GravityMode) {
  gravityMode = mode;
  send({ type: 'gravity', mode });
}
for (const b of document.querySelectorAll<HTMLButtonElement>('[data-mode]')) {
  b.addEventListener('click', () => setGravity(b.dataset.mode as GravityMode));
}

function togglePause() {
  send({ type: page.state?.paused ? 'resume' : 'pause' });
}
$('pause').addEventListener('click', togglePause);
$('step').addEventListener('click', () => send({ type: 'step' }));
$('reset').addEventListener('click', () => send({ type: 'reset' }));
$<HTMLSelectElement>('scene').addEventListener('change', (e) =>
  send({ type: 'scene', name: (e.target as HTMLSelectElement).value }),
);
$<HTMLSelectElement>('surface_tension_method').addEventListener('change', (e) =>
  send({
    type: 'params',
    surface_tension_method: (e.target as HTMLSelectElement).value as SurfaceTensionMethod,
  }),
);
$<HTMLSelectElement>('speed').addEventListener('change', (e) => {
  const value = (e.target as HTMLSelectElement).value;
  send({ type: 'speed', speed: value === 'max' ? null : Number(value) });
});
$<HTMLSelectElement>('color').addEventListener('change', (e) =>
  send({ type: 'color', by: (e.target as HTMLSelectElement).value as ColorBy }),
);
function setRenderMode(mode: RenderMode) {
  renderMode = mode;
  $<HTMLSelectElement>('render-mode').value = mode;
}
setRenderMode(renderMode);
$<HTMLSelectElement>('render-mode').addEventListener('change', (e) =>
  setRenderMode((e.target as HTMLSelectElement).value as RenderMode),
);
$<HTMLInputElement>('compact').addEventListener('change', (e) =>
  send({ type: 'encoding', compact: (e.target as HTMLInputElement).checked }),
);

// ---------------------------------------------------------------- box rotation input

let dragging: { x: number; y: number; q: Quat } | null = null;

// Capture phase on the container: runs before OrbitControls' own pointerdown handler.
container.addEventListener(
  'pointerdown',
  (e) => {
    if (!(e.shiftKey || e.altKey) || e.button !== 0) return;
    controls.enabled = false;
    dragging = { x: e.clientX, y: e.clientY, q: boxQuat };
    renderer.domElement.setPointerCapture(e.pointerId);
    e.preventDefault();
  },
  { capture: true },
);
container.addEventListener('pointermove', (e) => {
  if (!dragging) return;
  const q = dragRotation(dragging.q, camera, e.clientX - dragging.x, e.clientY - dragging.y);
  boxQuat = q;
  lastRotationSent = performance.now();
  send({ type: 'box_rotation', quaternion: q });
});
const endDrag = () => {
  if (dragging) {
    dragging = null;
    controls.enabled = true;
  }
};
container.addEventListener('pointerup', endDrag);
container.addEventListener('pointercancel', endDrag);

window.addEventListener('keydown', (e) => {
  const target = e.target as HTMLElement | null;
  if (target && (target.tagName === 'INPUT' || target.tagName === 'SELECT' || target.tagName === 'TEXTAREA')) {
    return;
  }
  const q = keyRotation(boxQuat, camera, e.key, e.shiftKey);
  if (q) {
    boxQuat = q;
    lastRotationSent = performance.now();
    send({ type: 'box_rotation', quaternion: q });
    e.preventDefault();
    return;
  }
  switch (e.key) {
    case ' ':
      togglePause();
      e.preventDefault();
      break;
    case 'n':
    case 'N':
      send({ type: 'step' });
      break;
    case 'r':
    case 'R':
      send({ type: 'reset' });
      break;
    case 'w':
    case 'W':
      setRenderMode(renderMode === 'surface' ? 'spheres' : 'surface');
      break;
    case 'g':
    case 'G': {
      const modes: GravityMode[] = ['camera', 'fixed', 'off'];
      setGravity(modes[(modes.indexOf(gravityMode) + 1) % modes.length]);
      break;
    }
  }
});

// ---------------------------------------------------------------- render loop

const up = new THREE.Vector3();
let fpsFrames = 0;
let fpsClock = performance.now();

function animate() {
  requestAnimationFrame(animate);
  applyPendingFrame();
  controls.update();
  if (gravityMode === 'camera') {
    // The camera's up vector in world space: gravity pulls the fluid down the screen.
    up.set(0, 1, 0).applyQuaternion(camera.quaternion);
    send({ type: 'camera_up', up: [up.x, up.y, up.z] });
  }
  if (renderMode === 'surface') {
    fluid.render(scene, particles.points, camera, { radius: particles.radius, scale: particles.scale }, particles.bounds);
  } else {
    renderer.render(scene, camera);
  }
  fpsFrames++;
  const now = performance.now();
  if (now - fpsClock >= 500) {
    page.fps = (1000 * fpsFrames) / (now - fpsClock);
    // Dynamic resolution of the water surface: half-size depth targets when slow.
    if (renderMode === 'surface') {
      if (page.fps < 15 && fluid.resolution > 0.5) fluid.resolution = 0.5;
      else if (page.fps > 45 && fluid.resolution < 1) fluid.resolution = 1;
    }
    $('fps').textContent = page.fps.toFixed(0);
    fpsFrames = 0;
    fpsClock = now;
  }
}

connect();
animate();
