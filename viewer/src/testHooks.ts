// `window.__droplet`: what the page knows, and a few handles on the view, for the browser
// tests (test/browser/viewer.test.mjs) and for debugging from the console.
import type { App } from './app';
import type { Vec3 } from './protocol';
import type { RenderMode } from './view';

/** Exposes `app` as `target.__droplet`; the getters read the live values. */
export function exposeTestHooks(app: App, target: Window) {
  const stats = app.stats;
  const hooks = {
    get state() {
      return stats.state;
    },
    get framesReceived() {
      return stats.framesReceived;
    },
    get lastFrame() {
      return stats.lastFrame;
    },
    get controlsSent() {
      return stats.controlsSent;
    },
    /** Attribute kind of the last frame (0 none, 1 speed, 2 density, 3 surface flag). */
    get lastAttributeKind() {
      return stats.lastAttributeKind;
    },
    get errors() {
      return stats.errors;
    },
    /** Shapes of the obstacles drawn (from the last geometry message). */
    get obstacles() {
      return stats.obstacles;
    },
    get fps() {
      return stats.fps;
    },
    get connected() {
      return stats.connected;
    },
    /** Recent states (newest last). */
    get history() {
      return stats.history;
    },
    /** Resolution of the water surface's depth targets (1 or 0.5, lowered when slow). */
    fluidResolution(): number {
      return app.view.fluid.resolution;
    },
    /** How the fluid is drawn: 'spheres' or 'surface' (screen-space water surface). */
    renderMode(): RenderMode {
      return app.renderMode;
    },
    setRenderMode(mode: RenderMode) {
      app.setRenderMode(mode);
    },
    /** Projected particles of the last frame in CSS pixels: [x, y] pairs. */
    particlesOnScreen(): number[][] {
      return app.view.particlesOnScreen();
    },
    /** Points the camera at `center` from `distance` along its current direction. */
    frameCamera(center: Vec3, distance: number) {
      app.view.frameCamera(center, distance);
    },
    /** The camera's up vector in world space (what camera mode sends). */
    cameraUp(): number[] {
      return app.view.cameraUp();
    },
    /** The box's projected bounding rectangle in CSS pixels: [x0, y0, x1, y1]. */
    boxRect(): [number, number, number, number] {
      return app.view.boxRect();
    },
  };
  (target as unknown as { __droplet: typeof hooks }).__droplet = hooks;
}
