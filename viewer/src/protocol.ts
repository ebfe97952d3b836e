// JSON messages of the viewer WebSocket (docs/stream-format.md).

export type Vec3 = [number, number, number];
export type Quat = [number, number, number, number];
export type GravityMode = 'camera' | 'fixed' | 'off';
export type ColorBy = 'none' | 'speed' | 'density' | 'surface';
export type SurfaceTensionMethod =
  | 'akinci2013'
  | 'color_field'
  | 'color_field_conserving'
  | 'zorilla2020'
  | 'zorilla2020_conserving';

export interface Params {
  surface_tension: number;
  viscosity: number;
  stiffness: number;
  time_step: number;
  surface_tension_method: SurfaceTensionMethod;
  particle_spacing: number;
  support_radius: number;
}

export interface State {
  type: 'state';
  scene: string;
  title: string;
  particles: number;
  step: number;
  time: number;
  steps_per_second: number;
  sim_rate: number;
  /** Pace asked for (simulated s per wall-clock s); null: as fast as possible. */
  speed: number | null;
  density_error: number;
  pressure_solver: 'muller2003' | 'wcsph' | 'dfsph';
  /** The iterative solver's last step (DFSPH), null for the others. */
  solver: {
    divergence_iterations: number;
    density_iterations: number;
    density_solve_error: number;
  } | null;
  max_speed: number;
  cfl_time_step: number;
  paused: boolean;
  gravity: { mode: GravityMode; vector: Vec3 };
  box: { center: Vec3; half_size: number; quaternion: Quat; angular_velocity: Vec3 };
  params: Params;
  color: ColorBy;
  compact: boolean;
  center_of_mass: Vec3;
  generation: number;
  controls_applied: number;
  last_error: string | null;
}

/** A solid obstacle in the box's frame (m). */
export type SolidShape =
  | { shape: 'box'; center: Vec3; half_extents: Vec3 }
  | { shape: 'sphere'; center: Vec3; radius: number }
  | { shape: 'cylinder'; center: Vec3; axis: Vec3; radius: number; half_height: number }
  | { shape: 'mesh'; vertices: Vec3[]; triangles: [number, number, number][] };

export interface Geometry {
  type: 'geometry';
  generation: number;
  walls: 'planes' | 'particles';
  solids: SolidShape[];
}

export type ServerMessage =
  | State
  | Geometry
  | { type: 'scenes'; scenes: { name: string; title: string }[] }
  | { type: 'ack'; control: string; note?: string; state: State }
  | { type: 'error'; control?: string; message: string }
  | { type: 'event'; event: 'blow_up' | 'rebuilt'; message: string };

export type Control =
  | { type: 'gravity'; mode: GravityMode; vector?: Vec3 }
  | { type: 'camera_up'; up: Vec3 }
  | { type: 'box_rotation'; quaternion: Quat }
  | { type: 'box_angular_velocity'; omega: Vec3 }
  | {
      type: 'params';
      surface_tension?: number;
      viscosity?: number;
      stiffness?: number;
      time_step?: number;
      surface_tension_method?: SurfaceTensionMethod;
    }
  | { type: 'spacing'; particle_spacing: number }
  | { type: 'pause' }
  | { type: 'resume' }
  | { type: 'speed'; speed: number | null }
  | { type: 'step' }
  | { type: 'reset' }
  | { type: 'scene'; name: string }
  | { type: 'list_scenes' }
  | { type: 'color'; by: ColorBy }
  | { type: 'encoding'; compact: boolean };
