// The page: the view, the connection, the panel and the input, and what the page knows.
// `start()` makes one App and wires it up; every piece gets the App it works for.
import { Connection } from './connection';
import { $ } from './dom';
import { bindInput } from './input';
import { Panel, showMessage } from './panel';
import type { Control, GravityModeName, Quat, ServerMessage, StateMessage } from './protocol';
import { decodeFrame, FrameError, type Scratch } from './stream';
import { exposeTestHooks } from './testHooks';
import { type RenderMode, View } from './view';

/** One state message, as the page keeps it (for the tests and debugging). */
export interface HistoryEntry {
  time: number;
  step: number;
  generation: number;
  mode: GravityModeName;
  com: number[];
  paused: boolean;
}

/** What the page knows; the browser tests read it through `window.__droplet`. */
export interface PageStats {
  state: StateMessage | null;
  framesReceived: number;
  lastFrame: { count: number; step: number; time: number; quaternion: Quat } | null;
  controlsSent: number;
  /** Attribute kind of the last frame (0 none, 1 speed, 2 density, 3 surface flag). */
  lastAttributeKind: number;
  errors: string[];
  /** Shapes of the obstacles drawn (from the last geometry message). */
  obstacles: string[];
  fps: number;
  connected: boolean;
  /** Recent states (newest last). */
  history: HistoryEntry[];
}

/** The render mode a `?render=` query asks for. */
export function renderModeFromQuery(search: string): RenderMode {
  return new URLSearchParams(search).get('render') === 'surface' ? 'surface' : 'spheres';
}

export class App {
  readonly stats: PageStats = {
    state: null,
    framesReceived: 0,
    lastFrame: null,
    controlsSent: 0,
    lastAttributeKind: 0,
    errors: [],
    obstacles: [],
    fps: 0,
    connected: false,
    history: [],
  };
  readonly panel: Panel;
  readonly connection: Connection;
  /** The gravity mode shown: the server's, or the one the page just asked for. */
  gravityMode: GravityModeName = 'fixed';
  /** Latest box orientation: the server's (frames carry it), or the one just asked for. */
  boxQuat: Quat = [0, 0, 0, 1];
  /** When the page last sent a box rotation (ms, performance.now()). */
  private lastRotationSent = -Infinity;
  /** The latest binary frame not drawn yet (decoded once per animation frame). */
  private pendingFrame: ArrayBuffer | null = null;
  private readonly scratch: Scratch = {};
  private fpsFrames = 0;
  private fpsClock = performance.now();

  constructor(
    readonly view: View,
    /** How the fluid is drawn. */
    public renderMode: RenderMode,
    url: string,
  ) {
    this.panel = new Panel(this);
    this.connection = new Connection(url, {
      status: (ok) => this.onConnection(ok),
      frame: (data) => this.onFrame(data),
      text: (text) => this.onText(text),
    });
  }

  /** Sends a control (dropped while the socket is not open). */
  send(control: Control) {
    if (this.connection.send(control)) this.stats.controlsSent++;
  }

  setGravity(mode: GravityModeName) {
    this.gravityMode = mode;
    this.send({ type: 'gravity', mode });
  }

  togglePause() {
    this.send({ type: this.stats.state?.paused ? 'resume' : 'pause' });
  }

  setRenderMode(mode: RenderMode) {
    this.renderMode = mode;
    this.panel.showRenderMode(mode);
  }

  /** Asks the server to turn the box to `q`. */
  rotateBox(q: Quat) {
    this.boxQuat = q;
    this.lastRotationSent = performance.now();
    this.send({ type: 'box_rotation', quaternion: q });
  }

  private onConnection(ok: boolean) {
    this.panel.showConnection(ok, ok ? 'connected' : 'disconnected, retrying…');
    this.stats.connected = ok;
  }

  private onFrame(data: ArrayBuffer) {
    // Decoded once per animation frame: only the latest one counts.
    this.pendingFrame = data;
    this.stats.framesReceived++;
  }

  private applyPendingFrame() {
    if (!this.pendingFrame) return;
    const data = this.pendingFrame;
    this.pendingFrame = null;
    try {
      const f = decodeFrame(data, this.scratch);
      this.view.showFrame(f);
      // Keys rotate from the latest orientation the page asked for until the server has
      // had time to apply it; afterwards the server's orientation wins (angular velocity).
      if (performance.now() - this.lastRotationSent > 300) this.boxQuat = f.boxQuaternion;
      this.stats.lastAttributeKind = f.attributeKind;
      this.stats.lastFrame = { count: f.count, step: f.step, time: f.time, quaternion: f.boxQuaternion };
      this.view.fitCamera(this.stats.state?.scene, f.boxCenter, f.boxHalfSize);
    } catch (e) {
      const message = e instanceof FrameError ? e.message : String(e);
      this.stats.errors.push(message);
      showMessage(`bad frame: ${message}`);
    }
  }

  private onText(text: string) {
    let msg: ServerMessage;
    try {
      msg = JSON.parse(text) as ServerMessage;
    } catch {
      showMessage('bad message from the server');
      return;
    }
    switch (msg.type) {
      case 'state':
        this.onState(msg);
        break;
      case 'geometry':
        this.view.setGeometry(msg);
        this.stats.obstacles = msg.solids.map((s) => s.shape);
        break;
      case 'ack':
        this.onState(msg.state);
        if (msg.note) showMessage(msg.note);
        break;
      case 'scenes':
        this.panel.showScenes(msg.scenes);
        break;
      case 'error':
        this.stats.errors.push(msg.message);
        showMessage(`${msg.control ? msg.control + ': ' : ''}${msg.message}`);
        break;
      case 'event':
        if (msg.event === 'blow_up') showMessage(msg.message);
        break;
    }
  }

  private onState(s: StateMessage) {
    const stats = this.stats;
    stats.state = s;
    stats.history.push({
      time: s.time,
      step: s.step,
      generation: s.generation,
      mode: s.gravity.mode,
      com: s.center_of_mass,
      paused: s.paused,
    });
    if (stats.history.length > 500) stats.history.splice(0, 100);
    this.view.particles.setRadius(0.5 * s.params.particle_spacing);
    this.gravityMode = s.gravity.mode;
    this.panel.showState(s);
  }

  /** Draws a frame and schedules the next. */
  animate() {
    requestAnimationFrame(() => this.animate());
    this.applyPendingFrame();
    this.view.controls.update();
    if (this.gravityMode === 'camera') {
      // The camera's up vector in world space: gravity pulls the fluid down the screen.
      this.send({ type: 'camera_up', up: this.view.cameraUp() });
    }
    this.view.render(this.renderMode);
    this.fpsFrames++;
    const now = performance.now();
    if (now - this.fpsClock >= 500) {
      const fps = (1000 * this.fpsFrames) / (now - this.fpsClock);
      this.stats.fps = fps;
      // Dynamic resolution of the water surface: half-size depth targets when slow.
      const fluid = this.view.fluid;
      if (this.renderMode === 'surface') {
        if (fps < 15 && fluid.resolution > 0.5) fluid.resolution = 0.5;
        else if (fps > 45 && fluid.resolution < 1) fluid.resolution = 1;
      }
      this.panel.showFps(fps);
      this.fpsFrames = 0;
      this.fpsClock = now;
    }
  }
}

/** Builds the page in the document: view, panel, input, test hooks, connection, render loop. */
export function start(): App {
  const view = new View($<HTMLDivElement>('view'));
  window.addEventListener('resize', () => view.resize());
  view.resize();
  const app = new App(view, renderModeFromQuery(location.search), Connection.urlFor(location));
  exposeTestHooks(app, window);
  app.panel.bind();
  bindInput(app);
  app.connection.connect();
  app.animate();
  return app;
}
