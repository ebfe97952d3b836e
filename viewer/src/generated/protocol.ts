// Generated from the Rust types of the viewer protocol (crates/droplet-view/src/protocol.rs
// and the droplet enums it uses) by ts-rs: do not edit. After changing the Rust types, run
//   DROPLET_UPDATE_TS=1 cargo test -p droplet-view --lib typescript
// (`cargo test -p droplet-view` fails while this file is not what the types give).

/**
 * A message from the server (a JSON text frame).
 */
export type ServerMessage = StateMessage | GeometryMessage | ScenesMessage | AckMessage | ErrorMessage | EventMessage;

/**
 * The periodic `{"type":"state"}` message.
 */
export type StateMessage = {
/**
 * Always `"state"`.
 */
type: "state",
/**
 * Scene name (file stem), as used by the `scene` control.
 */
scene: string,
/**
 * Human-readable scene title.
 */
title: string,
/**
 * Particle count.
 */
particles: number,
/**
 * Steps taken since the last (re)build.
 */
step: number,
/**
 * Simulated time (s).
 */
time: number,
/**
 * Simulation steps per wall-clock second (recent average).
 */
steps_per_second: number,
/**
 * Simulated seconds per wall-clock second (measured).
 */
sim_rate: number,
/**
 * The pace asked for: simulated seconds per wall-clock second, `null` for unpaced
 * (see the `speed` control). `sim_rate` stays below it when the machine cannot keep up.
 */
speed: number | null,
/**
 * Largest relative compression of the last step.
 */
density_error: number,
/**
 * Pressure solver.
 */
pressure_solver: PressureSolver,
/**
 * The iterative solver's last step (DFSPH), `null` for the others.
 */
solver: SolverState | null,
/**
 * Largest speed of the last step (m/s).
 */
max_speed: number,
/**
 * CFL bound of the last step (s).
 */
cfl_time_step: number,
/**
 * Whether stepping is paused.
 */
paused: boolean,
/**
 * Gravity.
 */
gravity: GravityState,
/**
 * The box.
 */
box: BoxState,
/**
 * Parameters.
 */
params: ParamsState,
/**
 * Colouring of the stream.
 */
color: ColorBy,
/**
 * Compact encoding of the stream.
 */
compact: boolean,
/**
 * Centre of mass (m).
 */
center_of_mass: [number, number, number],
/**
 * Number of (re)builds so far: changes on reset, scene change, spacing, blow-up.
 */
generation: number,
/**
 * Controls applied so far (all clients).
 */
controls_applied: number,
/**
 * The last simulation error (a blow-up), if any.
 */
last_error: string | null, };

/**
 * `{"type":"geometry"}`: the solids of the current scene, sent on connecting and after
 * every rebuild.
 */
export type GeometryMessage = {
/**
 * Always `"geometry"`.
 */
type: "geometry",
/**
 * The build it belongs to (as `generation` in the state).
 */
generation: number,
/**
 * Box walls.
 */
walls: WallModel,
/**
 * Obstacles.
 */
solids: Array<SolidShape>, };

/**
 * `{"type":"scenes"}`: the scene list, sent on connect and on `list_scenes`.
 */
export type ScenesMessage = {
/**
 * Always `"scenes"`.
 */
type: "scenes",
/**
 * The scenes.
 */
scenes: Array<SceneListEntry>, };

/**
 * `{"type":"ack"}`: a control was applied; carries the state right after it.
 */
export type AckMessage = {
/**
 * Always `"ack"`.
 */
type: "ack",
/**
 * The control's `type`.
 */
control: string,
/**
 * A note (such as a CFL warning), if any.
 */
note?: string,
/**
 * The state after the control.
 */
state: StateMessage, };

/**
 * `{"type":"error"}`: a control was rejected, or the simulation failed.
 */
export type ErrorMessage = {
/**
 * Always `"error"`.
 */
type: "error",
/**
 * The control's `type`, if known.
 */
control?: string,
/**
 * What went wrong.
 */
message: string, };

/**
 * `{"type":"event"}`: something every client should know (sent to all).
 */
export type EventMessage = {
/**
 * Always `"event"`.
 */
type: "event",
/**
 * What happened.
 */
event: EventKind,
/**
 * Details.
 */
message: string, };

/**
 * A control message from a client (a JSON text frame with a `type` key). An optional
 * field may be left out or be `null`.
 */
export type Control = { "type": "gravity",
/**
 * The mode.
 */
mode: GravityModeName,
/**
 * Optional vector.
 */
vector?: [number, number, number] | null, } | { "type": "camera_up",
/**
 * Up vector; need not be normalised.
 */
up: [number, number, number], } | { "type": "box_rotation",
/**
 * Quaternion `[x, y, z, w]`; normalised by the server.
 */
quaternion: [number, number, number, number], } | { "type": "box_angular_velocity",
/**
 * Angular velocity.
 */
omega: [number, number, number], } | { "type": "params",
/**
 * Surface tension coefficient (N/m), >= 0.
 */
surface_tension?: number | null,
/**
 * Dynamic viscosity (Pa s), >= 0.
 */
viscosity?: number | null,
/**
 * Stiffness (m^2/s^2), > 0.
 */
stiffness?: number | null,
/**
 * Time step (s), > 0.
 */
time_step?: number | null,
/**
 * Surface tension method: `"akinci2013"` (pairwise cohesion and curvature),
 * `"color_field"` (the seed's), `"zorilla2020"` (classified surface particles,
 * Monte Carlo curvature), or `"color_field_conserving"` /
 * `"zorilla2020_conserving"` (each body's net surface force removed).
 */
surface_tension_method?: SurfaceTensionMethod | null, } | { "type": "spacing",
/**
 * New spacing (m), > 0.
 */
particle_spacing: number, } | { "type": "pause" } | { "type": "resume" } | { "type": "step" } | { "type": "reset" } | { "type": "scene",
/**
 * Scene name, such as `dam_break`.
 */
name: string, } | { "type": "list_scenes" } | { "type": "color",
/**
 * What to colour by.
 */
by: ColorBy, } | { "type": "encoding",
/**
 * Compact encoding on or off.
 */
compact: boolean, } | { "type": "speed",
/**
 * Simulated seconds per wall-clock second, in [`MIN_SPEED`, `MAX_SPEED`];
 * `null`: unpaced.
 */
speed?: number | null, };

/**
 * Gravity in a state message.
 */
export type GravityState = {
/**
 * Mode.
 */
mode: GravityModeName,
/**
 * The vector the next step uses (m/s^2).
 */
vector: [number, number, number], };

/**
 * The box in a state message.
 */
export type BoxState = {
/**
 * Centre (m).
 */
center: [number, number, number],
/**
 * Half edge length (m).
 */
half_size: number,
/**
 * Orientation `[x, y, z, w]`.
 */
quaternion: [number, number, number, number],
/**
 * Angular velocity (rad/s).
 */
angular_velocity: [number, number, number], };

/**
 * Parameters in a state message.
 */
export type ParamsState = {
/**
 * N/m.
 */
surface_tension: number,
/**
 * Pa s.
 */
viscosity: number,
/**
 * m^2/s^2.
 */
stiffness: number,
/**
 * s.
 */
time_step: number,
/**
 * The surface tension method in use.
 */
surface_tension_method: SurfaceTensionMethod,
/**
 * m.
 */
particle_spacing: number,
/**
 * m.
 */
support_radius: number, };

/**
 * What an iterative pressure solver did in the last step.
 */
export type SolverState = {
/**
 * Iterations of the divergence solve.
 */
divergence_iterations: number,
/**
 * Iterations of the density solve.
 */
density_iterations: number,
/**
 * Average compression the density solve reached (fraction of rest density).
 */
density_solve_error: number, };

/**
 * One entry of the scene list.
 */
export type SceneListEntry = {
/**
 * Name for the `scene` control (file stem).
 */
name: string,
/**
 * Title from the file's `name` key.
 */
title: string, };

/**
 * A solid obstacle for drawing, in the box's frame (m); it turns with the box.
 */
export type SolidShape = { "shape": "box",
/**
 * Centre.
 */
center: [number, number, number],
/**
 * Half edge lengths.
 */
half_extents: [number, number, number], } | { "shape": "sphere",
/**
 * Centre.
 */
center: [number, number, number],
/**
 * Radius.
 */
radius: number, } | { "shape": "cylinder",
/**
 * Centre.
 */
center: [number, number, number],
/**
 * Unit axis.
 */
axis: [number, number, number],
/**
 * Radius.
 */
radius: number,
/**
 * Half the length along the axis.
 */
half_height: number, } | { "shape": "mesh",
/**
 * Vertex positions.
 */
vertices: Array<[number, number, number]>,
/**
 * Vertex indices, counter-clockwise seen from outside.
 */
triangles: Array<[number, number, number]>, };

/**
 * Gravity mode names, in scene files and in the viewer's messages (droplet-view).
 */
export type GravityModeName = "fixed" | "off" | "camera";

/**
 * Per-particle colouring.
 */
export type ColorBy = "speed" | "density" | "surface" | "none";

/**
 * Which surface tension method a simulation uses.
 */
export type SurfaceTensionMethod = "color_field" | "zorilla2020" | "color_field_conserving" | "zorilla2020_conserving" | "akinci2013";

/**
 * Which pressure solver a simulation uses.
 */
export type PressureSolver = "muller2003" | "wcsph" | "dfsph";

/**
 * How the box walls act on the fluid.
 */
export type WallModel = "planes" | "particles";

/**
 * What an [`EventMessage`] tells.
 */
export type EventKind = "blow_up" | "rebuilt";

/**
 * The gravity modes, in the order of the Rust enum.
 */
export const GRAVITY_MODES = Object.freeze(["fixed", "off", "camera"] as const) satisfies readonly GravityModeName[];
