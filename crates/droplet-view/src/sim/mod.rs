//! The simulation thread: owns the backend (`Box<dyn Backend>`, built from the scene's
//! [`droplet::Setup`]), applies controls between steps and publishes frames (at most 60
//! per second) and state messages (about 15 per second). It uses only the backend
//! interface ([`droplet::backend`]).
//!
//! The thread's parts, one job a file: [`pacing`] (real-time speed control and the
//! measured rates), [`controls`] (validation of the page's controls and their bounds),
//! [`spacing`] (the scene at a new particle spacing), [`wire`] (the backend's state as
//! protocol messages) and [`frame`] (frame encoding).

mod controls;
mod frame;
#[cfg(test)]
mod fuzz;
mod pacing;
mod spacing;
mod wire;

pub use spacing::MAX_VIEW_PARTICLES;

use crate::protocol::{
    AckMessage, AckType, ColorBy, Control, EventKind, EventMessage, EventType, GravityModeName,
    error_json,
};
use crate::scenes::SceneList;
use axum::body::Bytes;
use axum::extract::ws::Utf8Bytes;
use controls::ParamChanges;
use droplet::backend::{self, Backend, BackendKind, Threads};
use droplet::setup::BoundarySetup;
use droplet::{GravityMode, Scene};
use frame::FrameEncoder;
use glam::Vec3A;
use pacing::{Pace, Rates};
use std::sync::mpsc::{Receiver, RecvTimeoutError, TryRecvError};
use std::time::{Duration, Instant};
use tokio::sync::{broadcast, mpsc, watch};

/// Shortest interval between two published frames.
pub(crate) const FRAME_INTERVAL: Duration = Duration::from_micros(16_667);
/// Shortest interval between two periodic state messages.
const STATE_INTERVAL: Duration = Duration::from_millis(66);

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

/// The backend and the state the thread keeps besides it.
pub(crate) struct Runner {
    scenes: SceneList,
    scene_name: String,
    scene: Scene,
    /// Worker threads and backend of every build.
    threads: (Threads, BackendKind),
    backend: Box<dyn Backend>,
    /// The walls and obstacles the backend was built with (drawn by the page).
    boundary: Option<BoundarySetup>,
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
    rates: Rates,
    pace: Pace,
    encoder: FrameEncoder,
}

/// A backend for `scene`, and the boundary it was built with.
fn build(
    scene: &Scene,
    (threads, kind): (Threads, BackendKind),
) -> Result<(Box<dyn Backend>, Option<BoundarySetup>), String> {
    let setup = scene.resolve().map_err(|e| e.to_string())?;
    let boundary = setup.boundary.clone();
    let backend = droplet_gpu::build(setup, kind, threads).map_err(|e| e.to_string())?;
    Ok((backend, boundary))
}

impl Runner {
    /// Builds the first scene, with `threads` worker threads on a backend of that kind
    /// (for this and every rebuild).
    pub fn new(
        scenes: SceneList,
        scene_name: String,
        scene: Scene,
        speed: Option<f64>,
        threads: (Threads, BackendKind),
    ) -> anyhow::Result<Self> {
        if let Some(s) = speed {
            controls::check_speed(s).map_err(|e| anyhow::anyhow!("--speed: {e}"))?;
        }
        let (backend, boundary) =
            build(&scene, threads).map_err(|e| anyhow::anyhow!("cannot build the scene: {e}"))?;
        let mut runner = Self {
            scenes,
            scene_name,
            scene,
            threads,
            rates: Rates::new(backend.step_count(), backend.time()),
            backend,
            boundary,
            gravity_name: GravityModeName::Fixed,
            gravity_magnitude: 9.81,
            fixed_vector: Vec3A::new(0.0, -9.81, 0.0),
            paused: false,
            color: ColorBy::None,
            compact: false,
            generation: 0,
            controls_applied: 0,
            last_error: None,
            pace: Pace::new(speed),
            encoder: FrameEncoder::default(),
        };
        runner.after_build();
        Ok(runner)
    }

    /// Resets the bookkeeping after the backend was (re)built from `scene`.
    fn after_build(&mut self) {
        self.gravity_name = self.backend.gravity_mode().name();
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
        self.pace.restart();
        self.rates
            .restart(self.backend.step_count(), self.backend.time());
    }

    /// Rebuilds the backend from `scene` (which becomes the current scene).
    fn rebuild(&mut self, name: String, scene: Scene) -> Result<(), String> {
        let (backend, boundary) = build(&scene, self.threads)?;
        self.backend = backend;
        self.boundary = boundary;
        self.scene = scene;
        self.scene_name = name;
        self.after_build();
        Ok(())
    }

    /// Encodes the current particles.
    pub fn encode(&mut self, out: &mut Vec<u8>) {
        self.encoder
            .encode(&*self.backend, self.color, self.compact, out);
    }

    /// One step; a blow-up is reported to every client and the scene is rebuilt.
    /// A panic inside the step (a bug: the library does not panic on input) is reported and
    /// handled like a blow-up, so the simulation thread and the server stay up.
    fn step(&mut self, outputs: &Outputs) {
        let message = match guarded(|| self.backend.step()) {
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

    /// Applies a control to the backend (its refusal is the client's error).
    fn engine(&mut self, control: backend::Control) -> Result<(), String> {
        self.backend.apply(control).map_err(|e| e.to_string())
    }

    /// Applies one control. `Ok(note)` is acknowledged, `Err` is sent back as an error.
    /// The boolean tells whether all clients must be told (a rebuild).
    pub fn apply(&mut self, control: &Control) -> Result<(Option<String>, bool), String> {
        match *control {
            Control::Gravity { mode, vector } => {
                let vector = controls::gravity_vector(vector)?;
                let gravity = match mode {
                    GravityModeName::Off => GravityMode::Off,
                    GravityModeName::Fixed => {
                        if let Some(v) = vector {
                            self.fixed_vector = v;
                        }
                        GravityMode::Fixed(self.fixed_vector)
                    }
                    GravityModeName::Camera => {
                        if let Some(v) = vector.filter(|v| v.length() > 0.0) {
                            self.gravity_magnitude = v.length();
                        }
                        GravityMode::FollowCamera {
                            magnitude: self.gravity_magnitude,
                        }
                    }
                };
                self.engine(backend::Control::Gravity(gravity))?;
                self.gravity_name = mode;
            }
            Control::CameraUp { up } => {
                self.engine(backend::Control::CameraUp(controls::camera_up(up)?))?;
            }
            Control::BoxRotation { quaternion } => {
                let orientation = controls::orientation(quaternion)?;
                let angular_velocity = self.backend.container().angular_velocity;
                self.engine(backend::Control::BoxPose {
                    orientation,
                    angular_velocity,
                })?;
            }
            Control::BoxAngularVelocity { omega } => {
                let angular_velocity = controls::angular_velocity(omega)?;
                let orientation = self.backend.container().orientation;
                self.engine(backend::Control::BoxPose {
                    orientation,
                    angular_velocity,
                })?;
            }
            Control::Params {
                surface_tension,
                viscosity,
                stiffness,
                time_step,
                surface_tension_method,
            } => {
                let p = ParamChanges {
                    surface_tension,
                    viscosity,
                    stiffness,
                    time_step,
                    surface_tension_method,
                }
                .applied_to(self.backend.params())?;
                self.engine(backend::Control::Params(p))?;
                let cfl = p.cfl_time_step(self.backend.last_report().max_speed);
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
                let scene = spacing::respaced(&self.scene, particle_spacing)?;
                let name = self.scene_name.clone();
                self.rebuild(name, scene)?;
                return Ok((None, true));
            }
            Control::Pause => self.paused = true,
            Control::Resume => {
                self.paused = false;
                self.pace.restart();
            }
            Control::Speed { speed } => {
                if let Some(s) = speed {
                    controls::check_speed(s)?;
                }
                self.pace.set_speed(speed);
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
                            runner.backend.len()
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
            match runner.pace.due(Instant::now(), runner.backend.time()) {
                Ok(()) => {
                    // A frame goes out after this step: the GPU backend reads it back
                    // with the step.
                    if last_frame.is_none_or(|t| Instant::now() - t >= FRAME_INTERVAL) {
                        runner.backend.prefetch_frame();
                    }
                    runner.step(&outputs);
                    frame_dirty = true;
                    state_dirty = true;
                }
                // Ahead of the pace: wait, but not so long that controls or the frame
                // publication below are held up.
                Err(wait) => std::thread::sleep(wait.min(Duration::from_millis(2))),
            }
        }
        runner
            .rates
            .update(runner.backend.step_count(), runner.backend.time());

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
}
