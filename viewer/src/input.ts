// Mouse and keyboard: shift/alt-drag and the arrow keys turn the box; keys for pause,
// step, reset, the water surface and the gravity mode.
import type { App } from './app';
import { GRAVITY_MODES, type Quat } from './protocol';
import { dragRotation, keyRotation } from './rotation';

/** Adds the pointer listeners of the view's container and the page's key listener. */
export function bindInput(app: App) {
  const { container, controls, camera, renderer } = app.view;
  /** The drag in progress: where it started and the box orientation then. */
  let dragging: { x: number; y: number; q: Quat } | null = null;

  // Capture phase on the container: runs before OrbitControls' own pointerdown handler.
  container.addEventListener(
    'pointerdown',
    (e) => {
      if (!(e.shiftKey || e.altKey) || e.button !== 0) return;
      controls.enabled = false;
      dragging = { x: e.clientX, y: e.clientY, q: app.boxQuat };
      renderer.domElement.setPointerCapture(e.pointerId);
      e.preventDefault();
    },
    { capture: true },
  );
  container.addEventListener('pointermove', (e) => {
    if (!dragging) return;
    app.rotateBox(dragRotation(dragging.q, camera, e.clientX - dragging.x, e.clientY - dragging.y));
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
    const q = keyRotation(app.boxQuat, camera, e.key, e.shiftKey);
    if (q) {
      app.rotateBox(q);
      e.preventDefault();
      return;
    }
    switch (e.key) {
      case ' ':
        app.togglePause();
        e.preventDefault();
        break;
      case 'n':
      case 'N':
        app.send({ type: 'step' });
        break;
      case 'r':
      case 'R':
        app.send({ type: 'reset' });
        break;
      case 'w':
      case 'W':
        app.setRenderMode(app.renderMode === 'surface' ? 'spheres' : 'surface');
        break;
      case 'g':
      case 'G': {
        // The next mode, in the order of the Rust enum: fixed, off, camera, fixed, …
        const modes = GRAVITY_MODES;
        app.setGravity(modes[(modes.indexOf(app.gravityMode) + 1) % modes.length]);
        break;
      }
    }
  });
}
