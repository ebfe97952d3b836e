// The side panel: the controls that send messages, and the readouts of the state.
import type { App } from './app';
import { $ } from './dom';
import type { ColorBy, GravityModeName, SceneListEntry, StateMessage, SurfaceTensionMethod } from './protocol';
import type { RenderMode } from './view';

/** The numeric parameters with a field and a slider each. */
const paramKeys = Object.freeze(['surface_tension', 'viscosity', 'stiffness', 'time_step'] as const);
type ParamKey = (typeof paramKeys)[number];

/** Log-scale ranges of the sliders. */
const ranges: Readonly<Record<ParamKey, readonly [number, number]>> = Object.freeze({
  surface_tension: Object.freeze([0.001, 100] as const),
  viscosity: Object.freeze([0.001, 20] as const),
  stiffness: Object.freeze([10, 100000] as const),
  time_step: Object.freeze([1e-5, 2e-3] as const),
});

function toSlider(key: ParamKey, v: number) {
  const [lo, hi] = ranges[key];
  const t = (Math.log(Math.max(v, lo)) - Math.log(lo)) / (Math.log(hi) - Math.log(lo));
  return String(Math.round(1000 * Math.min(Math.max(t, 0), 1)));
}

function fromSlider(key: ParamKey, s: string) {
  const [lo, hi] = ranges[key];
  const t = Number(s) / 1000;
  if (t <= 0 && key !== 'stiffness' && key !== 'time_step') return 0;
  return Number(Math.exp(Math.log(lo) + t * (Math.log(hi) - Math.log(lo))).toPrecision(3));
}

function setParamField(key: ParamKey, v: number) {
  const field = $<HTMLInputElement>(key);
  const slider = $<HTMLInputElement>(`${key}-range`);
  if (document.activeElement !== field) field.value = String(Number(v.toPrecision(4)));
  if (document.activeElement !== slider) slider.value = toSlider(key, v);
}

/** A line in the panel's message area. */
export function showMessage(text: string) {
  $('message').textContent = text;
}

export class Panel {
  /** Generation of the last state shown: a new one (a rebuild) refreshes the fields. */
  private lastGeneration = -1;

  constructor(private readonly app: App) {}

  /** Adds the listeners of the panel's controls. */
  bind() {
    const app = this.app;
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
        app.send({ type: 'params', [key]: v });
      });
      slider.addEventListener('input', () => {
        field.value = String(fromSlider(key, slider.value));
      });
      slider.addEventListener('change', () => {
        app.send({ type: 'params', [key]: fromSlider(key, slider.value) });
      });
    }

    $<HTMLInputElement>('particle_spacing').addEventListener('change', (e) => {
      const v = Number((e.target as HTMLInputElement).value);
      if (Number.isFinite(v) && v > 0) app.send({ type: 'spacing', particle_spacing: v });
      else showMessage('particle spacing must be a positive number');
    });

    for (const b of document.querySelectorAll<HTMLButtonElement>('[data-mode]')) {
      b.addEventListener('click', () => app.setGravity(b.dataset.mode as GravityModeName));
    }

    $('pause').addEventListener('click', () => app.togglePause());
    $('step').addEventListener('click', () => app.send({ type: 'step' }));
    $('reset').addEventListener('click', () => app.send({ type: 'reset' }));
    $<HTMLSelectElement>('scene').addEventListener('change', (e) =>
      app.send({ type: 'scene', name: (e.target as HTMLSelectElement).value }),
    );
    $<HTMLSelectElement>('surface_tension_method').addEventListener('change', (e) =>
      app.send({
        type: 'params',
        surface_tension_method: (e.target as HTMLSelectElement).value as SurfaceTensionMethod,
      }),
    );
    $<HTMLSelectElement>('speed').addEventListener('change', (e) => {
      const value = (e.target as HTMLSelectElement).value;
      app.send({ type: 'speed', speed: value === 'max' ? null : Number(value) });
    });
    $<HTMLSelectElement>('color').addEventListener('change', (e) =>
      app.send({ type: 'color', by: (e.target as HTMLSelectElement).value as ColorBy }),
    );
    this.showRenderMode(app.renderMode);
    $<HTMLSelectElement>('render-mode').addEventListener('change', (e) =>
      app.setRenderMode((e.target as HTMLSelectElement).value as RenderMode),
    );
    $<HTMLInputElement>('compact').addEventListener('change', (e) =>
      app.send({ type: 'encoding', compact: (e.target as HTMLInputElement).checked }),
    );
  }

  showRenderMode(mode: RenderMode) {
    $<HTMLSelectElement>('render-mode').value = mode;
  }

  showConnection(ok: boolean, text: string) {
    const el = $('connection');
    el.textContent = text;
    el.className = ok ? 'good' : 'bad';
  }

  showFps(fps: number) {
    $('fps').textContent = fps.toFixed(0);
  }

  /** Fills the scene menu from the server's scene list. */
  showScenes(scenes: SceneListEntry[]) {
    const select = $<HTMLSelectElement>('scene');
    select.replaceChildren(
      ...scenes.map((s) => {
        const o = document.createElement('option');
        o.value = s.name;
        o.textContent = s.title === s.name ? s.name : `${s.title} (${s.name})`;
        return o;
      }),
    );
    const state = this.app.stats.state;
    if (state) select.value = state.scene;
  }

  /** The readouts and the fields of a state message. */
  showState(s: StateMessage) {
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
    this.showGravityMode(this.app.gravityMode);
    // After a (re)build, show the scene's values in the panel.
    if (s.generation !== this.lastGeneration) {
      this.lastGeneration = s.generation;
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

  private showGravityMode(mode: GravityModeName) {
    for (const b of document.querySelectorAll<HTMLButtonElement>('[data-mode]')) {
      b.classList.toggle('active', b.dataset.mode === mode);
    }
  }
}
