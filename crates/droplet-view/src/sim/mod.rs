//! The simulation thread: owns the [`Simulation`], applies controls between steps and
//! publishes frames (at most 60 per second) and state messages (about 15 per second).

use crate::format::{AttributeKind, Encoding, FrameInfo, encode_frame};
use crate::protocol::{
    AckMessage, AckType, BoxState, ColorBy, Control, EventKind, EventMessage, EventType,
    GeometryType, GravityModeName, GravityState, ParamsState, SolverState, StateMessage, StateType,
    error_json,
};
use crate::scenes::SceneList;
use axum::body::Bytes;
use axum::extract::ws::Utf8Bytes;
use droplet::{GravityMode, Scene, Simulation};
use glam::{Quat, Vec3A};
use std::sync::mpsc::{Receiver, RecvTimeoutError, TryRecvError};
use std::time::{Duration, Instant};
use tokio::sync::{broadcast, mpsc, watch};

/// Shortest interval between two published frames.
pub(crate) const FRAME_INTERVAL: Duration = Duration::from_micros(16_667);
/// Shortest interval between two periodic state messages.
const STATE_INTERVAL: Duration = Duration::from_millis(66);
/// Largest particle count the viewer builds (a spacing change beyond it is refused).
pub const MAX_VIEW_PARTICLES: usize = 2_000_000;

/// A request to the simulation thread.
pub(crate) enum Command {
    /// A parsed control and where to send the acknowledgement or error.
    Control {
        /// Client id (for logs).
        client: u64,
        /// The control.
        control: Control,
        /// Replies to this client only; full queues drop the reply.
        reply: mpsc::Sender<Utf8Bytes>,
    },
    /// Stop the thread.
    Shutdown,
}

/// Channels the thread publishes on.
pub(crate) struct Outputs {
    /// Latest encoded frame.
    pub frames: watch::Sender<Option<Bytes>>,
    /// Latest state message.
    pub states: watch::Sender<Utf8Bytes>,
    /// Events for every client.
    pub events: broadcast::Sender<Utf8Bytes>,
    /// The solids of the current build.
    pub geometry: watch::Sender<Utf8Bytes>,
}

/// The state the thread keeps besides the simulation.
pub(crate) struct Runner {
    scenes: SceneList,
    scene_name: String,
    scene: Scene,
    sim: Simulation,
    gravity_name: GravityModeName,
    /// |g| used when switching to camera mode.
    gravity_magnitude: f32,
    /// Fixed vector to restore when switching back to fixed mode.
    fixed_vector: Vec3A,
    paused: bool,
    color: ColorBy,
    compact: bool,
    generation: u64,
    controls_applied: u64,
    last_error: Option<String>,
    // Rates.
    rate_clock: Instant,
    rate_steps: u64,
    rate_time: f64,
    steps_per_second: f64,
    sim_rate: f64,
    // Pacing: simulated seconds per wall-clock second (`None`: as fast as possible), and
    // the wall-clock instant and simulated time it is measured from.
    speed: Option<f64>,
    pace_anchor: Option<(Instant, f64)>,
    // Scratch.
    attribute: Vec<f32>,
}

fn finite3(v: [f32; 3]) -> Option<Vec3A> {
    let v = Vec3A::from(v);
    v.is_finite().then_some(v)
}

impl Runner {
    /// Builds the first scene.
    pub fn new(
        scenes: SceneList,
        scene_name: String,
        scene: Scene,
        speed: Option<f64>,
    ) -> anyhow::Result<Self> {
        if let Some(s) = speed {
            check_speed(s).map_err(|e| anyhow::anyhow!("--speed: {e}"))?;
        }
        let sim = scene
            .build()
            .map_err(|e| anyhow::anyhow!("cannot build the scene: {e}"))?;
        let mut runner = Self {
            scenes,
            scene_name,
            sim,
            scene,
            gravity_name: GravityModeName::Fixed,
            gravity_magnitude: 9.81,
            fixed_vector: Vec3A::new(0.0, -9.81, 0.0),
            paused: false,
            color: ColorBy::None,
            compact: false,
            generation: 0,
            controls_applied: 0,
            last_error: None,
            rate_clock: Instant::now(),
            rate_steps: 0,
            rate_time: 0.0,
            steps_per_second: 0.0,
            sim_rate: 0.0,
            speed,
            pace_anchor: None,
            attribute: Vec::new(),
        };
        runner.after_build();
        Ok(runner)
    }

    /// Resets the bookkeeping after `sim` was (re)built from `scene`.
    fn after_build(&mut self) {
        let mode = self.sim.gravity_mode();
        self.gravity_name = mode.name();
        let v = Vec3A::from(self.scene.file.gravity.vector);
        // The vector to use when the user selects "fixed" (the scene's, or standard
        // gravity when the scene's is zero).
        self.fixed_vector = if v.length() > 0.0 {
            v
        } else {
            Vec3A::new(0.0, -9.81, 0.0)
        };
        let magnitude = v.length();
        self.gravity_magnitude = if magnitude > 0.0 { magnitude } else { 9.81 };
        self.generation += 1;
        self.pace_anchor = None;
        self.rate_clock = Instant::now();
        self.rate_steps = self.sim.step_count();
        self.rate_time = self.sim.time();
    }

    /// Rebuilds the simulation from `scene` (which becomes the current scene).
    fn rebuild(&mut self, name: String, scene: Scene) -> Result<(), String> {
        let sim = scene.build().map_err(|e| e.to_string())?;
        self.sim = sim;
        self.scene = scene;
        self.scene_name = name;
        self.after_build();
        Ok(())
    }

    /// The solids of the current build.
    pub fn geometry(&self) -> crate::protocol::GeometryMessage {
        use crate::protocol::SolidShape;
        use droplet::boundary::Solid;
        let solids = self
            .sim
            .boundary()
            .map(|b| {
                b.solids()
                    .iter()
                    .map(|s| match s {
                        Solid::Box {
                            center,
                            half_extents,
                        } => SolidShape::Box {
                            center: (*center).into(),
                            half_extents: (*half_extents).into(),
                        },
                        Solid::Sphere { center, radius } => SolidShape::Sphere {
                            center: (*center).into(),
                            radius: *radius,
                        },
                        Solid::Cylinder {
                            center,
                            axis,
                            radius,
                            half_height,
                        } => SolidShape::Cylinder {
                            center: (*center).into(),
                            axis: (*axis).into(),
                            radius: *radius,
                            half_height: *half_height,
                        },
                        Solid::Mesh(m) => SolidShape::Mesh {
                            vertices: m.vertices().iter().map(|&v| v.into()).collect(),
                            triangles: m.triangles().to_vec(),
                        },
                    })
                    .collect()
            })
            .unwrap_or_default();
        crate::protocol::GeometryMessage {
            kind: GeometryType::Geometry,
            generation: self.generation,
            walls: self.scene.file.boundary.walls,
            solids,
        }
    }

    /// The current state message.
    pub fn state(&self) -> StateMessage {
        let sim = &self.sim;
        let report = sim.last_report();
        let b = &sim.container;
        StateMessage {
            kind: StateType::State,
            scene: self.scene_name.clone(),
            title: self
                .scene
                .file
                .name
                .clone()
                .unwrap_or_else(|| self.scene_name.clone()),
            particles: sim.len(),
            step: sim.step_count(),
            time: sim.time(),
            steps_per_second: self.steps_per_second,
            sim_rate: self.sim_rate,
            speed: self.speed,
            density_error: report.max_density_error,
            pressure_solver: sim.params.pressure_solver,
            solver: report.density_solve.map(|d| SolverState {
                divergence_iterations: report.divergence_solve.map_or(0, |v| v.iterations),
                density_iterations: d.iterations,
                density_solve_error: d.error,
            }),
            max_speed: report.max_speed,
            cfl_time_step: report.cfl_time_step,
            paused: self.paused,
            gravity: GravityState {
                mode: self.gravity_name,
                vector: sim.gravity().into(),
            },
            container: BoxState {
                center: b.center.into(),
                half_size: b.half_size,
                quaternion: b.orientation.to_array(),
                angular_velocity: b.angular_velocity.into(),
            },
            params: ParamsState {
                surface_tension: sim.params.surface_tension,
                viscosity: sim.params.viscosity,
                stiffness: sim.params.stiffness,
                time_step: sim.params.time_step,
                surface_tension_method: sim.params.surface_tension_method,
                particle_spacing: self.scene.file.simulation.particle_spacing,
                support_radius: sim.params.support_radius,
            },
            color: self.color,
            compact: self.compact,
            center_of_mass: sim.center_of_mass(),
            generation: self.generation,
            controls_applied: self.controls_applied,
            last_error: self.last_error.clone(),
        }
    }

    /// Encodes the current particles.
    pub fn encode(&mut self, out: &mut Vec<u8>) {
        let sim = &self.sim;
        let b = &sim.container;
        let info = FrameInfo {
            step: sim.step_count(),
            time: sim.time(),
            box_center: b.center.into(),
            box_half_size: b.half_size,
            box_orientation: b.orientation.to_array(),
        };
        let kind = match self.color {
            ColorBy::Speed => {
                self.attribute.clear();
                self.attribute
                    .extend(sim.velocities().iter().map(|v| v.length()));
                AttributeKind::Speed
            }
            ColorBy::Density => {
                self.attribute.clear();
                self.attribute.extend_from_slice(sim.densities());
                AttributeKind::Density
            }
            ColorBy::Surface => {
                self.attribute.clear();
                self.attribute
                    .extend(sim.surface_flags().iter().map(|&f| f32::from(f)));
                AttributeKind::Surface
            }
            ColorBy::None => AttributeKind::None,
        };
        let attribute = (kind != AttributeKind::None).then_some((kind, &self.attribute[..]));
        let encoding = if self.compact {
            Encoding::COMPACT
        } else {
            Encoding::FULL
        };
        encode_frame(&info, sim.positions(), attribute, encoding, out);
    }

    /// One step; a blow-up is reported to every client and the scene is rebuilt.
    /// A panic inside the step (a bug: the library does not panic on input) is reported and
    /// handled like a blow-up, so the simulation thread and the server stay up.
    fn step(&mut self, outputs: &Outputs) {
        let message = match guarded(|| self.sim.step()) {
            Ok(Ok(_)) => return,
            Ok(Err(blow_up)) => format!("{blow_up}; the scene was reset"),
            Err(panic) => format!(
                "internal error in the simulation step ({panic}); the scene was reset \
                 (please report it, with the scene file)"
            ),
        };
        crate::log(&message);
        self.last_error = Some(message.clone());
        let scene = self.scene.clone();
        let name = self.scene_name.clone();
        if let Err(e) = self.rebuild(name, scene) {
            crate::log(&format!("cannot rebuild the scene after a blow-up: {e}"));
        }
        send_event(outputs, EventKind::BlowUp, message);
    }

    /// Whether the next step is due under the pace (always, unpaced). Returns the time to
    /// wait otherwise. A simulation that falls more than 0.1 s (wall clock) behind its
    /// pace starts again from now instead of catching up in a burst.
    fn due(&mut self, now: Instant) -> Result<(), Duration> {
        let Some(speed) = self.speed else {
            return Ok(());
        };
        let t = self.sim.time();
        let (wall, sim) = *self.pace_anchor.get_or_insert((now, t));
        let target = sim + (now - wall).as_secs_f64() * speed;
        if t > target {
            // (Capped by the caller; `try_` so that no pace can make it panic.)
            let wait = Duration::try_from_secs_f64((t - target) / speed);
            return Err(wait.unwrap_or(Duration::MAX));
        }
        if (target - t) / speed > 0.1 {
            self.pace_anchor = Some((now, t));
        }
        Ok(())
    }

    /// Updates the steps/s figures about twice a second.
    fn update_rates(&mut self) {
        let elapsed = self.rate_clock.elapsed().as_secs_f64();
        if elapsed >= 0.5 {
            let steps = self.sim.step_count().saturating_sub(self.rate_steps);
            self.steps_per_second = steps as f64 / elapsed;
            self.sim_rate = (self.sim.time() - self.rate_time).max(0.0) / elapsed;
            self.rate_clock = Instant::now();
            self.rate_steps = self.sim.step_count();
            self.rate_time = self.sim.time();
        }
    }

    /// Applies one control. `Ok(note)` is acknowledged, `Err` is sent back as an error.
    /// The boolean tells whether all clients must be told (a rebuild).
    pub fn apply(&mut self, control: &Control) -> Result<(Option<String>, bool), String> {
        let sim = &mut self.sim;
        match *control {
            Control::Gravity { mode, vector } => {
                let vector = match vector {
                    Some(v) => Some(
                        finite3(v)
                            .filter(|v| v.length() <= 1000.0)
                            .ok_or("gravity vector must be three finite numbers, |g| <= 1000")?,
                    ),
                    None => None,
                };
                match mode {
                    GravityModeName::Off => sim.set_gravity_mode(GravityMode::Off),
                    GravityModeName::Fixed => {
                        if let Some(v) = vector {
                            self.fixed_vector = v;
                        }
                        sim.set_gravity_mode(GravityMode::Fixed(self.fixed_vector));
                    }
                    GravityModeName::Camera => {
                        if let Some(v) = vector.filter(|v| v.length() > 0.0) {
                            self.gravity_magnitude = v.length();
                        }
                        sim.set_gravity_mode(GravityMode::FollowCamera {
                            magnitude: self.gravity_magnitude,
                        });
                    }
                }
                self.gravity_name = mode;
            }
            Control::CameraUp { up } => {
                let up = finite3(up)
                    .filter(|v| v.length_squared() > 0.0)
                    .ok_or("camera_up must be a non-zero vector of finite numbers")?;
                sim.set_camera_up(up);
            }
            Control::BoxRotation { quaternion } => {
                let q = Quat::from_array(quaternion);
                // Scaled by its largest component before normalising: the squared length
                // of components near 1e20 overflows in f32 (a fuzzed control turned the box
                // into NaN).
                let largest = quaternion.iter().fold(0.0f32, |m, c| m.max(c.abs()));
                if !q.is_finite() || largest == 0.0 {
                    return Err("quaternion must be four finite numbers, not all zero".into());
                }
                sim.container.orientation = (q / largest).normalize();
            }
            Control::BoxAngularVelocity { omega } => {
                let w = finite3(omega)
                    .filter(|w| w.length() <= 100.0)
                    .ok_or("omega must be three finite numbers, |omega| <= 100 rad/s")?;
                sim.container.angular_velocity = w;
            }
            Control::Params {
                surface_tension,
                viscosity,
                stiffness,
                time_step,
                surface_tension_method,
            } => {
                // Validate everything before changing anything.
                let check = |name: &str, v: Option<f32>, min_exclusive: bool, max: f32| {
                    if let Some(v) = v {
                        let ok = v.is_finite()
                            && v <= max
                            && if min_exclusive { v > 0.0 } else { v >= 0.0 };
                        if !ok {
                            let bound = if min_exclusive { "> 0" } else { ">= 0" };
                            return Err(format!(
                                "{name} = {v} is not valid: must be finite, {bound} and <= {max}"
                            ));
                        }
                    }
                    Ok(())
                };
                check("surface_tension", surface_tension, false, 1000.0)?;
                check("viscosity", viscosity, false, 1000.0)?;
                check("stiffness", stiffness, true, 1.0e8)?;
                check("time_step", time_step, true, 0.01)?;
                let max_speed = sim.last_report().max_speed;
                let p = &mut sim.params;
                if let Some(v) = surface_tension {
                    p.surface_tension = v;
                }
                if let Some(v) = viscosity {
                    p.viscosity = v;
                }
                if let Some(v) = stiffness {
                    p.stiffness = v;
                }
                if let Some(v) = time_step {
                    p.time_step = v;
                }
                if let Some(m) = surface_tension_method {
                    p.surface_tension_method = m;
                }
                let cfl = p.cfl_time_step(max_speed);
                if p.time_step > cfl {
                    return Ok((
                        Some(format!(
                            "time_step {:.3e} s is above the CFL bound {cfl:.3e} s; the \
                             simulation may blow up",
                            p.time_step
                        )),
                        false,
                    ));
                }
            }
            Control::Spacing { particle_spacing } => {
                let s = particle_spacing;
                if !(s.is_finite() && s > 0.0) {
                    return Err(format!(
                        "particle_spacing = {s} is not valid: must be a positive number (m)"
                    ));
                }
                let mut scene = self.scene.clone();
                let old = scene.file.simulation.particle_spacing;
                let f = &mut scene.file.simulation;
                f.particle_spacing = s;
                if let Some(h) = f.support_radius.as_mut() {
                    *h *= s / old;
                }
                if let Some(m) = f.particle_mass.as_mut() {
                    *m *= (s / old).powi(3);
                }
                let estimate = estimate_particles(&scene);
                if estimate > MAX_VIEW_PARTICLES as f64 {
                    return Err(format!(
                        "particle_spacing = {s} m gives about {estimate:.0} particles, more \
                         than the viewer's limit of {MAX_VIEW_PARTICLES}"
                    ));
                }
                scene.validate().map_err(|e| e.to_string())?;
                let name = self.scene_name.clone();
                self.rebuild(name, scene)?;
                return Ok((None, true));
            }
            Control::Pause => self.paused = true,
            Control::Resume => {
                self.paused = false;
                self.pace_anchor = None;
            }
            Control::Speed { speed } => {
                if let Some(s) = speed {
                    check_speed(s)?;
                }
                self.speed = speed;
                self.pace_anchor = None;
            }
            Control::Step => {
                if !self.paused {
                    return Ok((Some("not paused: step ignored".into()), false));
                }
            }
            Control::Reset => {
                let scene = self.scene.clone();
                let name = self.scene_name.clone();
                self.rebuild(name, scene)?;
                self.last_error = None;
                return Ok((None, true));
            }
            Control::Scene { ref name } => {
                let scene = self.scenes.load(name)?;
                self.rebuild(name.clone(), scene)?;
                self.last_error = None;
                return Ok((None, true));
            }
            Control::ListScenes => {}
            Control::Color { by } => self.color = by,
            Control::Encoding { compact } => self.compact = compact,
        }
        Ok((None, false))
    }
}

/// Runs `f`, turning a panic into its message (the panic hook has already printed it,
/// with its location, to stderr).
fn guarded<T>(f: impl FnOnce() -> T) -> Result<T, String> {
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(f)).map_err(|payload| {
        payload
            .downcast_ref::<&str>()
            .map(|s| s.to_string())
            .or_else(|| payload.downcast_ref::<String>().cloned())
            .unwrap_or_else(|| "a panic without a message".into())
    })
}

/// Checks a pace for the `speed` control and `--speed`.
fn check_speed(speed: f64) -> Result<(), String> {
    use crate::protocol::{MAX_SPEED, MIN_SPEED};
    if (MIN_SPEED..=MAX_SPEED).contains(&speed) {
        Ok(())
    } else {
        Err(format!(
            "speed {speed} is not valid: give simulated seconds per wall-clock second in \
             [{MIN_SPEED}, {MAX_SPEED}] (1 = real time), or null to run as fast as possible"
        ))
    }
}

/// Rough particle count of a scene: fluid volume over spacing cubed.
fn estimate_particles(scene: &Scene) -> f64 {
    let s = scene.file.simulation.particle_spacing as f64;
    scene
        .file
        .fluid
        .iter()
        .map(|b| {
            let volume = match (b.min, b.max, b.radius) {
                (Some(lo), Some(hi), _) => (0..3).map(|k| (hi[k] - lo[k]).abs() as f64).product(),
                (_, _, Some(r)) => 4.0 / 3.0 * std::f64::consts::PI * (r as f64).powi(3),
                _ => 0.0,
            };
            volume / s.powi(3)
        })
        .sum()
}

fn send_event(outputs: &Outputs, event: EventKind, message: String) {
    let json = serde_json::to_string(&EventMessage {
        kind: EventType::Event,
        event,
        message,
    })
    .unwrap_or_default();
    // No receivers is not an error.
    let _ = outputs.events.send(json.into());
}

fn to_json<T: serde::Serialize>(value: &T) -> Utf8Bytes {
    serde_json::to_string(value).unwrap_or_default().into()
}

/// The thread's main loop; returns on [`Command::Shutdown`] or when every sender is gone.
pub(crate) fn run(mut runner: Runner, commands: Receiver<Command>, outputs: Outputs) {
    let mut last_frame: Option<Instant> = None;
    let mut last_state: Option<Instant> = None;
    let mut frame_dirty = true;
    let mut state_dirty = true;
    let mut buffer = Vec::new();
    let mut geometry_generation = None;
    loop {
        if geometry_generation != Some(runner.generation) {
            outputs.geometry.send_replace(to_json(&runner.geometry()));
            geometry_generation = Some(runner.generation);
        }
        // Controls, applied between steps. While paused, wait for one (briefly).
        loop {
            let command = if runner.paused && !frame_dirty && !state_dirty {
                match commands.recv_timeout(STATE_INTERVAL) {
                    Ok(c) => c,
                    Err(RecvTimeoutError::Timeout) => break,
                    Err(RecvTimeoutError::Disconnected) => return,
                }
            } else {
                match commands.try_recv() {
                    Ok(c) => c,
                    Err(TryRecvError::Empty) => break,
                    Err(TryRecvError::Disconnected) => return,
                }
            };
            let Command::Control {
                client,
                control,
                reply,
            } = command
            else {
                return;
            };
            let name = control.name();
            match runner.apply(&control) {
                Ok((note, rebuilt)) => {
                    runner.controls_applied += 1;
                    if matches!(control, Control::Step) && note.is_none() {
                        runner.step(&outputs);
                    }
                    if rebuilt {
                        let message = format!(
                            "{} ({name}): {} particles",
                            runner.scene_name,
                            runner.sim.len()
                        );
                        send_event(&outputs, EventKind::Rebuilt, message);
                    }
                    state_dirty = true;
                    frame_dirty |= !matches!(control, Control::CameraUp { .. });
                    // camera_up arrives every frame: no acknowledgement for it.
                    if !matches!(control, Control::CameraUp { .. }) {
                        let state = runner.state();
                        let ack = AckMessage {
                            kind: AckType::Ack,
                            control: name,
                            note,
                            state: &state,
                        };
                        let _ = reply.try_send(to_json(&ack));
                    }
                }
                Err(message) => {
                    crate::log(&format!("client {client}: {name} rejected: {message}"));
                    let _ = reply.try_send(error_json(Some(name), message).into());
                }
            }
        }

        if !runner.paused {
            match runner.due(Instant::now()) {
                Ok(()) => {
                    runner.step(&outputs);
                    frame_dirty = true;
                    state_dirty = true;
                }
                // Ahead of the pace: wait, but not so long that controls or the frame
                // publication below are held up.
                Err(wait) => std::thread::sleep(wait.min(Duration::from_millis(2))),
            }
        }
        runner.update_rates();

        let now = Instant::now();
        if frame_dirty && last_frame.is_none_or(|t| now - t >= FRAME_INTERVAL) {
            runner.encode(&mut buffer);
            outputs
                .frames
                .send_replace(Some(Bytes::from(std::mem::take(&mut buffer))));
            last_frame = Some(now);
            frame_dirty = false;
        }
        if state_dirty && last_state.is_none_or(|t| now - t >= STATE_INTERVAL) {
            outputs.states.send_replace(to_json(&runner.state()));
            last_state = Some(now);
            state_dirty = false;
        }
        if runner.paused && (frame_dirty || state_dirty) {
            // Nothing to step: wait for the publish interval instead of spinning.
            std::thread::sleep(Duration::from_millis(5));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_panic_in_a_guarded_call_becomes_its_message() {
        assert_eq!(guarded(|| 6 * 7), Ok(42));
        let n = 3;
        let message = guarded(|| -> u32 { panic!("index {n} out of range") }).unwrap_err();
        assert_eq!(message, "index 3 out of range");
        assert_eq!(
            guarded(|| -> u32 { panic!("static") }).unwrap_err(),
            "static"
        );
    }

    #[test]
    fn the_state_reports_the_solver_and_dfsph_iterations() {
        let dir = std::env::temp_dir().join(format!("droplet-view-solver-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        for (solver, iterative) in [("muller2003", false), ("dfsph", true)] {
            let path = dir.join(format!("{solver}.toml"));
            std::fs::write(
                &path,
                format!(
                    "version = 1\n[simulation]\nparticle_spacing = 0.03\n[solver]\npressure = \"{solver}\"\n\
                     [[fluid]]\nshape = \"box\"\nmin = [-0.5, -0.5, -0.5]\nmax = [-0.2, 0.0, 0.0]\n"
                ),
            )
            .unwrap();
            let mut scenes = SceneList::scan(&dir);
            let scene = Scene::load(&path).unwrap();
            scenes.push(&path, &scene);
            let mut runner = Runner::new(scenes, solver.into(), scene, None).unwrap();
            for _ in 0..3 {
                runner.sim.step().unwrap();
            }
            let state = runner.state();
            assert_eq!(
                droplet::validation::solver_name(state.pressure_solver),
                solver
            );
            match state.solver {
                Some(s) if iterative => {
                    // A falling column compresses: the density solve iterates and converges.
                    assert!(s.density_iterations >= 1, "{s:?}");
                    assert!(s.density_solve_error <= 1e-3, "{s:?}");
                }
                None if !iterative => {}
                other => panic!("{solver}: solver state {other:?}"),
            }
        }
    }

    /// Control messages fuzzed: random bytes and random JSON (every control type and some
    /// unknown ones, with random fields and values of every JSON kind) go through the
    /// server's parser and, when accepted, through [`Runner::apply`] and two steps. No
    /// input may panic, and no accepted control may leave a parameter non-finite or out
    /// of the range the parser documents. `DROPLET_FUZZ_CASES` sets the cases (default 3,000).
    mod fuzz {
        use super::*;
        use crate::protocol::parse_control;
        use proptest::prelude::*;
        use serde_json::{Map, Value};

        const TYPES: &[&str] = &[
            "gravity",
            "camera_up",
            "box_rotation",
            "box_angular_velocity",
            "params",
            "spacing",
            "pause",
            "resume",
            "step",
            "reset",
            "scene",
            "list_scenes",
            "color",
            "encoding",
            "speed",
            "warp",
            "",
        ];
        const FIELDS: &[&str] = &[
            "mode",
            "vector",
            "up",
            "quaternion",
            "omega",
            "surface_tension",
            "viscosity",
            "stiffness",
            "time_step",
            "surface_tension_method",
            "particle_spacing",
            "name",
            "by",
            "compact",
            "speed",
            "type",
            "extra",
        ];

        fn value() -> impl Strategy<Value = Value> {
            let leaf = prop_oneof![
                Just(Value::Null),
                any::<bool>().prop_map(Value::Bool),
                prop::sample::select(vec![
                    0.0f64, -0.0, -1.0, 1.0, 0.5, 1e-3, 0.02, 0.1, 3.0, 1e6, 9.0e15, 1e300, -1e300,
                    1e-300,
                ])
                .prop_map(|x| serde_json::json!(x)),
                prop::sample::select(vec![
                    "",
                    "fixed",
                    "off",
                    "camera",
                    "nan",
                    "inf",
                    "density",
                    "speed",
                    "none",
                    "zorilla2020",
                    "color_field",
                    "akinci2013",
                    "color_field_conserving",
                    "zorilla2020_conserving",
                    "default",
                    "ball",
                    "../ball",
                ])
                .prop_map(|s| Value::String(s.into())),
            ];
            leaf.prop_recursive(3, 24, 5, |inner| {
                prop_oneof![
                    prop::collection::vec(inner.clone(), 0..6).prop_map(Value::Array),
                    prop::collection::vec((prop::sample::select(FIELDS), inner), 0..4).prop_map(
                        |kv| Value::Object(
                            kv.into_iter().map(|(k, v)| (k.to_string(), v)).collect()
                        )
                    ),
                ]
            })
        }

        /// A control-shaped object: a type and up to four fields (vectors of three or four
        /// numbers are likelier than chance would make them).
        fn control() -> impl Strategy<Value = String> {
            let numbers = prop::collection::vec(
                prop::sample::select(vec![0.0f64, 1.0, -1.0, 0.5, 1e30, -1e30, 1e-30]),
                3..5,
            )
            .prop_map(|v| serde_json::json!(v));
            let field_value = prop_oneof![2 => value(), 1 => numbers];
            (
                prop::sample::select(TYPES),
                prop::collection::vec(
                    (
                        any::<bool>(),
                        any::<prop::sample::Index>(),
                        prop::sample::select(FIELDS),
                        field_value,
                    ),
                    0..4,
                ),
            )
                .prop_map(|(kind, fields)| {
                    let mut m = Map::new();
                    m.insert("type".into(), Value::String(kind.into()));
                    for (own, index, any_field, v) in fields {
                        // Half the fields are the type's own, so that many messages parse
                        // and reach `apply`.
                        let mine = own_fields(kind);
                        let k = if own && !mine.is_empty() {
                            *index.get(mine)
                        } else {
                            any_field
                        };
                        m.insert(k.into(), v);
                    }
                    Value::Object(m).to_string()
                })
        }

        fn own_fields(kind: &str) -> &'static [&'static str] {
            match kind {
                "gravity" => &["mode", "vector"],
                "camera_up" => &["up"],
                "box_rotation" => &["quaternion"],
                "box_angular_velocity" => &["omega"],
                "params" => &[
                    "surface_tension",
                    "viscosity",
                    "stiffness",
                    "time_step",
                    "surface_tension_method",
                ],
                "spacing" => &["particle_spacing"],
                "scene" => &["name"],
                "color" => &["by"],
                "encoding" => &["compact"],
                "speed" => &["speed"],
                _ => &[],
            }
        }

        fn runner() -> Runner {
            let dir =
                std::env::temp_dir().join(format!("droplet-view-fuzz-{}", std::process::id()));
            std::fs::create_dir_all(&dir).unwrap();
            let path = dir.join("ball.toml");
            std::fs::write(
                &path,
                "version = 1\n[simulation]\nparticle_spacing = 0.03\n[[fluid]]\nshape = \"sphere\"\n\
                 center = [0.0, 0.2, 0.0]\nradius = 0.1\n",
            )
            .unwrap();
            let mut scenes = SceneList::scan(&dir);
            let scene = Scene::load(&path).unwrap();
            scenes.push(&path, &scene);
            Runner::new(scenes, "ball".into(), scene, None).unwrap()
        }

        /// The properties every state must have, whatever was applied.
        fn check(runner: &Runner, text: &str) {
            let p = &runner.sim.params;
            for (name, v, min) in [
                ("time_step", p.time_step, f32::MIN_POSITIVE),
                ("stiffness", p.stiffness, f32::MIN_POSITIVE),
                ("viscosity", p.viscosity, 0.0),
                ("surface_tension", p.surface_tension, 0.0),
            ] {
                assert!(v.is_finite() && v >= min, "{name} = {v} after {text}");
            }
            let b = &runner.sim.container;
            assert!(
                b.orientation.is_finite() && b.orientation.is_normalized(),
                "{text}"
            );
            assert!(b.angular_velocity.is_finite(), "{text}");
            assert!(runner.sim.gravity().is_finite(), "{text}");
            if let Some(speed) = runner.speed {
                assert!((crate::protocol::MIN_SPEED..=crate::protocol::MAX_SPEED).contains(&speed));
            }
            serde_json::to_string(&runner.state()).expect("the state serialises");
        }

        /// Controls parsed and applied (accepted by `apply`), over all cases.
        static APPLIED: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);

        fn apply_and_step(runner: &mut Runner, text: &str) {
            match parse_control(text) {
                Ok(control) => {
                    if runner.apply(&control).is_ok() {
                        APPLIED.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                    }
                    for _ in 0..2 {
                        if runner.sim.step().is_err() {
                            let (name, scene) = (runner.scene_name.clone(), runner.scene.clone());
                            runner.rebuild(name, scene).unwrap();
                        }
                    }
                }
                Err(message) => assert!(!message.is_empty()),
            }
            check(runner, text);
        }

        fn config() -> ProptestConfig {
            let cases = std::env::var("DROPLET_FUZZ_CASES")
                .ok()
                .and_then(|s| s.parse().ok())
                .unwrap_or(3000);
            ProptestConfig {
                cases,
                fork: false,
                timeout: 0,
                failure_persistence: None,
                ..ProptestConfig::default()
            }
        }

        /// Found by the fuzzer: components near 1e30 overflowed the normalisation.
        #[test]
        fn huge_quaternions_and_camera_ups_are_normalised_not_turned_into_nan() {
            let mut runner = runner();
            let q = r#"{"type":"box_rotation","quaternion":[1e30,-1.0,1.0,1e-30]}"#;
            apply_and_step(&mut runner, q);
            let o = runner.sim.container.orientation;
            assert!((o.x - 1.0).abs() < 1e-6, "{o}");
            apply_and_step(&mut runner, r#"{"type":"gravity","mode":"camera"}"#);
            apply_and_step(&mut runner, r#"{"type":"camera_up","up":[0.0,1e30,0.0]}"#);
            let g = runner.sim.gravity();
            assert!(
                (g.y + 9.81).abs() < 1e-4,
                "gravity {g} after a camera up of 1e30"
            );
        }

        #[test]
        fn random_controls_never_panic_nor_leave_an_invalid_state() {
            let runner = std::cell::RefCell::new(runner());
            let before = APPLIED.load(std::sync::atomic::Ordering::Relaxed);
            proptest!(config(), |(text in control())| {
                apply_and_step(&mut runner.borrow_mut(), &text);
            });
            let applied = APPLIED.load(std::sync::atomic::Ordering::Relaxed) - before;
            eprintln!(
                "fuzzed {} control messages: {applied} accepted and applied",
                config().cases
            );
            // The generator must reach `apply`, not only the parser's refusals.
            assert!(
                applied >= u64::from(config().cases) / 20,
                "only {applied} applied"
            );
        }

        #[test]
        fn random_bytes_and_truncated_json_never_panic() {
            let runner = std::cell::RefCell::new(runner());
            let base = r#"{"type":"params","viscosity":1.0,"time_step":0.0004}"#;
            proptest!(config(), |(bytes in prop::collection::vec(any::<u8>(), 0..300), cut in 0..base.len())| {
                apply_and_step(&mut runner.borrow_mut(), &String::from_utf8_lossy(&bytes));
                apply_and_step(&mut runner.borrow_mut(), &base[..cut]);
            });
        }
    }
}
