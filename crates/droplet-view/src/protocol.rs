//! The JSON messages of the viewer WebSocket (`docs/stream-format.md`): controls sent by
//! the page, and status messages sent by the server.
//!
//! These types are the one definition of the messages: the page's TypeScript types
//! (`viewer/src/generated/protocol.ts`) are rendered from them by ts-rs (`typescript.rs`;
//! a test fails while the checked-in file differs).

pub use droplet::boundary::WallModel;
pub use droplet::scene::GravityModeName;
pub use droplet::solver::PressureSolver;
pub use droplet::surface::SurfaceTensionMethod;
use serde::{Deserialize, Serialize};
use ts_rs::TS;

/// Largest accepted control message (bytes).
pub const MAX_CONTROL_BYTES: usize = 64 * 1024;

/// Per-particle colouring.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, Serialize, TS)]
#[serde(rename_all = "snake_case")]
pub enum ColorBy {
    /// Speed (m/s).
    Speed,
    /// Density (kg/m^3).
    Density,
    /// Surface flag (1 for particles that got a surface force in the last step).
    Surface,
    /// Plain colour, no attribute in the stream.
    None,
}

/// A control message from a client (a JSON text frame with a `type` key). An optional
/// field may be left out or be `null`.
#[derive(Clone, Debug, PartialEq, Deserialize, TS)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum Control {
    /// Selects the gravity mode; `vector` (m/s^2) sets the fixed vector, or the magnitude
    /// in camera mode.
    Gravity {
        /// The mode.
        mode: GravityModeName,
        /// Optional vector.
        #[serde(default)]
        #[ts(optional = nullable)]
        vector: Option<[f32; 3]>,
    },
    /// The camera's up vector in world space (camera gravity mode).
    CameraUp {
        /// Up vector; need not be normalised.
        up: [f32; 3],
    },
    /// Sets the box orientation.
    BoxRotation {
        /// Quaternion `[x, y, z, w]`; normalised by the server.
        quaternion: [f32; 4],
    },
    /// Sets the box's angular velocity (rad/s, world frame).
    BoxAngularVelocity {
        /// Angular velocity.
        omega: [f32; 3],
    },
    /// Changes material or numerical parameters; absent keys are left as they are.
    Params {
        /// Surface tension coefficient (N/m), >= 0.
        #[serde(default)]
        #[ts(optional = nullable)]
        surface_tension: Option<f32>,
        /// Dynamic viscosity (Pa s), >= 0.
        #[serde(default)]
        #[ts(optional = nullable)]
        viscosity: Option<f32>,
        /// Stiffness (m^2/s^2), > 0.
        #[serde(default)]
        #[ts(optional = nullable)]
        stiffness: Option<f32>,
        /// Time step (s), > 0.
        #[serde(default)]
        #[ts(optional = nullable)]
        time_step: Option<f32>,
        /// Surface tension method: `"akinci2013"` (pairwise cohesion and curvature),
        /// `"color_field"` (the seed's), `"zorilla2020"` (classified surface particles,
        /// Monte Carlo curvature), or `"color_field_conserving"` /
        /// `"zorilla2020_conserving"` (each body's net surface force removed).
        #[serde(default)]
        #[ts(optional = nullable)]
        surface_tension_method: Option<SurfaceTensionMethod>,
    },
    /// Rebuilds the scene with a new particle spacing (m).
    Spacing {
        /// New spacing (m), > 0.
        particle_spacing: f32,
    },
    /// Stops stepping.
    Pause,
    /// Resumes stepping.
    Resume,
    /// One step (while paused).
    Step,
    /// Rebuilds the current scene from its initial state.
    Reset,
    /// Loads a scene of the scene list by name (file stem).
    Scene {
        /// Scene name, such as `dam_break`.
        name: String,
    },
    /// Asks for the scene list.
    ListScenes,
    /// Selects the per-particle attribute of the stream.
    Color {
        /// What to colour by.
        by: ColorBy,
    },
    /// Selects the stream encoding: compact = `u16` positions and `u8` attribute.
    Encoding {
        /// Compact encoding on or off.
        compact: bool,
    },
    /// Paces the simulation: `speed` simulated seconds per wall-clock second (1 = real
    /// time), or `null` (or no `speed`) to step as fast as the machine allows.
    Speed {
        /// Simulated seconds per wall-clock second, in [`MIN_SPEED`, `MAX_SPEED`];
        /// `null`: unpaced.
        #[serde(default)]
        #[ts(optional = nullable)]
        speed: Option<f64>,
    },
}

/// Smallest pace of the `speed` control (simulated seconds per wall-clock second).
pub const MIN_SPEED: f64 = 1e-3;

/// Largest pace of the `speed` control (simulated seconds per wall-clock second).
pub const MAX_SPEED: f64 = 100.0;

impl Control {
    /// Whether the control is a bare `{"type": ...}` (a unit variant). Exhaustive on
    /// purpose: a new control must say.
    fn takes_no_fields(&self) -> bool {
        match self {
            Control::Pause
            | Control::Resume
            | Control::Step
            | Control::Reset
            | Control::ListScenes => true,
            Control::Gravity { .. }
            | Control::CameraUp { .. }
            | Control::BoxRotation { .. }
            | Control::BoxAngularVelocity { .. }
            | Control::Params { .. }
            | Control::Spacing { .. }
            | Control::Scene { .. }
            | Control::Color { .. }
            | Control::Encoding { .. }
            | Control::Speed { .. } => false,
        }
    }

    /// The `type` string of the message (for acknowledgements and logs).
    pub fn name(&self) -> &'static str {
        match self {
            Control::Gravity { .. } => "gravity",
            Control::CameraUp { .. } => "camera_up",
            Control::BoxRotation { .. } => "box_rotation",
            Control::BoxAngularVelocity { .. } => "box_angular_velocity",
            Control::Params { .. } => "params",
            Control::Spacing { .. } => "spacing",
            Control::Pause => "pause",
            Control::Resume => "resume",
            Control::Step => "step",
            Control::Reset => "reset",
            Control::Scene { .. } => "scene",
            Control::ListScenes => "list_scenes",
            Control::Color { .. } => "color",
            Control::Encoding { .. } => "encoding",
            Control::Speed { .. } => "speed",
        }
    }
}

/// Parses a control message; the error is a message for the client.
pub fn parse_control(text: &str) -> Result<Control, String> {
    if text.len() > MAX_CONTROL_BYTES {
        return Err(format!(
            "control message of {} bytes is larger than the limit of {MAX_CONTROL_BYTES} bytes",
            text.len()
        ));
    }
    let invalid = |e: serde_json::Error| format!("invalid control message: {e}");
    let control: Control = serde_json::from_str(text).map_err(invalid)?;
    // serde does not apply `deny_unknown_fields` to the unit variants of an internally
    // tagged enum (serde-rs/serde#2123, #2294): `{"type":"pause","extra":1}` parses as a
    // pause. Those controls take nothing but their `type`; check it here.
    if control.takes_no_fields() {
        let keys: std::collections::BTreeMap<String, serde::de::IgnoredAny> =
            serde_json::from_str(text).map_err(invalid)?;
        if let Some(key) = keys.keys().find(|k| k.as_str() != "type") {
            return Err(format!(
                "invalid control message: unknown field `{key}`: `{}` takes no fields",
                control.name()
            ));
        }
    }
    Ok(control)
}

/// Gravity in a state message.
#[derive(Clone, Debug, Serialize, PartialEq, TS)]
pub struct GravityState {
    /// Mode.
    pub mode: GravityModeName,
    /// The vector the next step uses (m/s^2).
    pub vector: [f32; 3],
}

/// The box in a state message.
#[derive(Clone, Debug, Serialize, PartialEq, TS)]
pub struct BoxState {
    /// Centre (m).
    pub center: [f32; 3],
    /// Half edge length (m).
    pub half_size: f32,
    /// Orientation `[x, y, z, w]`.
    pub quaternion: [f32; 4],
    /// Angular velocity (rad/s).
    pub angular_velocity: [f32; 3],
}

/// Parameters in a state message.
#[derive(Clone, Debug, Serialize, PartialEq, TS)]
pub struct ParamsState {
    /// N/m.
    pub surface_tension: f32,
    /// Pa s.
    pub viscosity: f32,
    /// m^2/s^2.
    pub stiffness: f32,
    /// s.
    pub time_step: f32,
    /// The surface tension method in use.
    pub surface_tension_method: SurfaceTensionMethod,
    /// m.
    pub particle_spacing: f32,
    /// m.
    pub support_radius: f32,
}

/// `"state"`: the `type` of a [`StateMessage`]. The `type` of each message is a
/// one-variant enum, so that its JSON and its TypeScript literal come from one name.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, TS)]
#[serde(rename_all = "snake_case")]
pub enum StateType {
    /// `"state"`.
    State,
}

/// `"scenes"`: the `type` of a [`ScenesMessage`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, TS)]
#[serde(rename_all = "snake_case")]
pub enum ScenesType {
    /// `"scenes"`.
    Scenes,
}

/// `"ack"`: the `type` of an [`AckMessage`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, TS)]
#[serde(rename_all = "snake_case")]
pub enum AckType {
    /// `"ack"`.
    Ack,
}

/// `"error"`: the `type` of an [`ErrorMessage`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, TS)]
#[serde(rename_all = "snake_case")]
pub enum ErrorType {
    /// `"error"`.
    Error,
}

/// `"geometry"`: the `type` of a [`GeometryMessage`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, TS)]
#[serde(rename_all = "snake_case")]
pub enum GeometryType {
    /// `"geometry"`.
    Geometry,
}

/// `"event"`: the `type` of an [`EventMessage`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, TS)]
#[serde(rename_all = "snake_case")]
pub enum EventType {
    /// `"event"`.
    Event,
}

/// The periodic `{"type":"state"}` message.
#[derive(Clone, Debug, Serialize, PartialEq, TS)]
pub struct StateMessage {
    /// Always `"state"`.
    #[serde(rename = "type")]
    #[ts(inline)]
    pub kind: StateType,
    /// Scene name (file stem), as used by the `scene` control.
    pub scene: String,
    /// Human-readable scene title.
    pub title: String,
    /// Particle count.
    pub particles: usize,
    /// Steps taken since the last (re)build.
    pub step: u64,
    /// Simulated time (s).
    pub time: f64,
    /// Simulation steps per wall-clock second (recent average).
    pub steps_per_second: f64,
    /// Simulated seconds per wall-clock second (measured).
    pub sim_rate: f64,
    /// The pace asked for: simulated seconds per wall-clock second, `null` for unpaced
    /// (see the `speed` control). `sim_rate` stays below it when the machine cannot keep up.
    pub speed: Option<f64>,
    /// Largest relative compression of the last step.
    pub density_error: f32,
    /// Pressure solver.
    pub pressure_solver: PressureSolver,
    /// The iterative solver's last step (DFSPH), `null` for the others.
    pub solver: Option<SolverState>,
    /// Largest speed of the last step (m/s).
    pub max_speed: f32,
    /// CFL bound of the last step (s).
    pub cfl_time_step: f32,
    /// Whether stepping is paused.
    pub paused: bool,
    /// Gravity.
    pub gravity: GravityState,
    /// The box.
    #[serde(rename = "box")]
    pub container: BoxState,
    /// Parameters.
    pub params: ParamsState,
    /// Colouring of the stream.
    pub color: ColorBy,
    /// Compact encoding of the stream.
    pub compact: bool,
    /// Centre of mass (m).
    pub center_of_mass: [f64; 3],
    /// Number of (re)builds so far: changes on reset, scene change, spacing, blow-up.
    pub generation: u64,
    /// Controls applied so far (all clients).
    pub controls_applied: u64,
    /// The last simulation error (a blow-up), if any.
    pub last_error: Option<String>,
}

/// What an iterative pressure solver did in the last step.
#[derive(Clone, Copy, Debug, Serialize, PartialEq, TS)]
pub struct SolverState {
    /// Iterations of the divergence solve.
    pub divergence_iterations: u32,
    /// Iterations of the density solve.
    pub density_iterations: u32,
    /// Average compression the density solve reached (fraction of rest density).
    pub density_solve_error: f32,
}

/// One entry of the scene list.
#[derive(Clone, Debug, Serialize, PartialEq, TS)]
pub struct SceneListEntry {
    /// Name for the `scene` control (file stem).
    pub name: String,
    /// Title from the file's `name` key.
    pub title: String,
}

/// `{"type":"scenes"}`: the scene list, sent on connect and on `list_scenes`.
#[derive(Clone, Debug, Serialize, PartialEq, TS)]
pub struct ScenesMessage {
    /// Always `"scenes"`.
    #[serde(rename = "type")]
    #[ts(inline)]
    pub kind: ScenesType,
    /// The scenes.
    pub scenes: Vec<SceneListEntry>,
}

/// `{"type":"ack"}`: a control was applied; carries the state right after it.
#[derive(Clone, Debug, Serialize, TS)]
pub struct AckMessage<'a> {
    /// Always `"ack"`.
    #[serde(rename = "type")]
    #[ts(inline)]
    pub kind: AckType,
    /// The control's `type`.
    pub control: &'static str,
    /// A note (such as a CFL warning), if any.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[ts(optional)]
    pub note: Option<String>,
    /// The state after the control.
    pub state: &'a StateMessage,
}

/// `{"type":"error"}`: a control was rejected, or the simulation failed.
#[derive(Clone, Debug, Serialize, TS)]
pub struct ErrorMessage {
    /// Always `"error"`.
    #[serde(rename = "type")]
    #[ts(inline)]
    pub kind: ErrorType,
    /// The control's `type`, if known.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[ts(optional)]
    pub control: Option<String>,
    /// What went wrong.
    pub message: String,
}

/// A solid obstacle for drawing, in the box's frame (m); it turns with the box.
#[derive(Clone, Debug, Serialize, PartialEq, TS)]
#[serde(tag = "shape", rename_all = "snake_case")]
pub enum SolidShape {
    /// Axis-aligned box (in the box frame).
    Box {
        /// Centre.
        center: [f32; 3],
        /// Half edge lengths.
        half_extents: [f32; 3],
    },
    /// Ball.
    Sphere {
        /// Centre.
        center: [f32; 3],
        /// Radius.
        radius: f32,
    },
    /// Closed cylinder.
    Cylinder {
        /// Centre.
        center: [f32; 3],
        /// Unit axis.
        axis: [f32; 3],
        /// Radius.
        radius: f32,
        /// Half the length along the axis.
        half_height: f32,
    },
    /// Closed triangle mesh.
    Mesh {
        /// Vertex positions.
        vertices: Vec<[f32; 3]>,
        /// Vertex indices, counter-clockwise seen from outside.
        triangles: Vec<[u32; 3]>,
    },
}

/// `{"type":"geometry"}`: the solids of the current scene, sent on connecting and after
/// every rebuild.
#[derive(Clone, Debug, Serialize, PartialEq, TS)]
pub struct GeometryMessage {
    /// Always `"geometry"`.
    #[serde(rename = "type")]
    #[ts(inline)]
    pub kind: GeometryType,
    /// The build it belongs to (as `generation` in the state).
    pub generation: u64,
    /// Box walls.
    pub walls: WallModel,
    /// Obstacles.
    pub solids: Vec<SolidShape>,
}

/// What an [`EventMessage`] tells.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, TS)]
#[serde(rename_all = "snake_case")]
pub enum EventKind {
    /// The simulation blew up and was rebuilt from the scene.
    BlowUp,
    /// A client rebuilt the scene (reset, scene change, spacing).
    Rebuilt,
}

/// `{"type":"event"}`: something every client should know (sent to all).
#[derive(Clone, Debug, Serialize, TS)]
pub struct EventMessage {
    /// Always `"event"`.
    #[serde(rename = "type")]
    #[ts(inline)]
    pub kind: EventType,
    /// What happened.
    pub event: EventKind,
    /// Details.
    pub message: String,
}

/// JSON text of an error message.
pub fn error_json(control: Option<&str>, message: impl Into<String>) -> String {
    serde_json::to_string(&ErrorMessage {
        kind: ErrorType::Error,
        control: control.map(str::to_string),
        message: message.into(),
    })
    .unwrap_or_else(|_| r#"{"type":"error","message":"(unserialisable)"}"#.into())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_documented_control_parses() {
        let cases = [
            r#"{"type":"gravity","mode":"camera"}"#,
            r#"{"type":"gravity","mode":"fixed","vector":[0,-9.81,0]}"#,
            r#"{"type":"gravity","mode":"off"}"#,
            r#"{"type":"camera_up","up":[0,1,0]}"#,
            r#"{"type":"box_rotation","quaternion":[0,0,0,1]}"#,
            r#"{"type":"box_angular_velocity","omega":[0,0,1]}"#,
            r#"{"type":"params","viscosity":0.2,"time_step":4e-4}"#,
            r#"{"type":"params","surface_tension_method":"zorilla2020"}"#,
            r#"{"type":"params","surface_tension_method":"color_field"}"#,
            r#"{"type":"params","surface_tension_method":"akinci2013"}"#,
            r#"{"type":"params","surface_tension_method":"color_field_conserving"}"#,
            r#"{"type":"params","surface_tension_method":"zorilla2020_conserving"}"#,
            r#"{"type":"spacing","particle_spacing":0.03}"#,
            r#"{"type":"pause"}"#,
            r#"{"type":"resume"}"#,
            r#"{"type":"step"}"#,
            r#"{"type":"reset"}"#,
            r#"{"type":"scene","name":"dam_break"}"#,
            r#"{"type":"list_scenes"}"#,
            r#"{"type":"color","by":"density"}"#,
            r#"{"type":"encoding","compact":true}"#,
        ];
        for text in cases {
            let c = parse_control(text).unwrap_or_else(|e| panic!("{text}: {e}"));
            assert!(text.contains(c.name()), "{text} -> {}", c.name());
        }
    }

    /// One of each message the server sends, with every optional part both ways.
    fn sample_messages() -> Vec<(&'static str, String)> {
        let state = StateMessage {
            kind: StateType::State,
            scene: "dam_break".into(),
            title: "Dam break".into(),
            particles: 1234,
            step: 56,
            time: 0.125,
            steps_per_second: 480.5,
            sim_rate: 0.25,
            speed: Some(0.5),
            density_error: 0.0125,
            pressure_solver: PressureSolver::Dfsph,
            solver: Some(SolverState {
                divergence_iterations: 2,
                density_iterations: 3,
                density_solve_error: 0.001,
            }),
            max_speed: 1.5,
            cfl_time_step: 0.0005,
            paused: false,
            gravity: GravityState {
                mode: GravityModeName::Camera,
                vector: [0.0, -9.81, 0.0],
            },
            container: BoxState {
                center: [0.0, 0.5, 0.0],
                half_size: 0.5,
                quaternion: [0.0, 0.0, 0.0, 1.0],
                angular_velocity: [0.0, 0.0, 0.25],
            },
            params: ParamsState {
                surface_tension: 0.0728,
                viscosity: 0.01,
                stiffness: 1000.0,
                time_step: 0.0004,
                surface_tension_method: SurfaceTensionMethod::Zorilla2020Conserving,
                particle_spacing: 0.02,
                support_radius: 0.04,
            },
            color: ColorBy::Density,
            compact: true,
            center_of_mass: [0.1, 0.2, 0.3],
            generation: 7,
            controls_applied: 9,
            last_error: Some("blew up".into()),
        };
        let quiet = StateMessage {
            speed: None,
            pressure_solver: PressureSolver::Muller2003,
            solver: None,
            paused: true,
            gravity: GravityState {
                mode: GravityModeName::Off,
                vector: [0.0; 3],
            },
            color: ColorBy::None,
            last_error: None,
            ..state.clone()
        };
        fn json(message: &impl Serialize) -> String {
            serde_json::to_string(message).unwrap()
        }
        vec![
            ("state", json(&state)),
            ("state, nothing optional", json(&quiet)),
            (
                "geometry",
                json(&GeometryMessage {
                    kind: GeometryType::Geometry,
                    generation: 7,
                    walls: WallModel::Particles,
                    solids: vec![
                        SolidShape::Box {
                            center: [0.0, 0.1, 0.0],
                            half_extents: [0.1, 0.2, 0.3],
                        },
                        SolidShape::Sphere {
                            center: [0.2, 0.0, 0.0],
                            radius: 0.05,
                        },
                        SolidShape::Cylinder {
                            center: [0.0; 3],
                            axis: [0.0, 1.0, 0.0],
                            radius: 0.1,
                            half_height: 0.2,
                        },
                        SolidShape::Mesh {
                            vertices: vec![[0.0; 3], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
                            triangles: vec![[0, 1, 2]],
                        },
                    ],
                }),
            ),
            (
                "geometry, planes",
                json(&GeometryMessage {
                    kind: GeometryType::Geometry,
                    generation: 0,
                    walls: WallModel::Planes,
                    solids: vec![],
                }),
            ),
            (
                "scenes",
                json(&ScenesMessage {
                    kind: ScenesType::Scenes,
                    scenes: vec![SceneListEntry {
                        name: "dam_break".into(),
                        title: "Dam break".into(),
                    }],
                }),
            ),
            (
                "ack",
                json(&AckMessage {
                    kind: AckType::Ack,
                    control: "params",
                    note: Some("time step above the CFL bound".into()),
                    state: &quiet,
                }),
            ),
            (
                "ack, no note",
                json(&AckMessage {
                    kind: AckType::Ack,
                    control: "pause",
                    note: None,
                    state: &quiet,
                }),
            ),
            ("error", error_json(Some("params"), "bad")),
            ("error, no control", error_json(None, "bad")),
            (
                "event, blow-up",
                json(&EventMessage {
                    kind: EventType::Event,
                    event: EventKind::BlowUp,
                    message: "NaN".into(),
                }),
            ),
            (
                "event, rebuilt",
                json(&EventMessage {
                    kind: EventType::Event,
                    event: EventKind::Rebuilt,
                    message: "dam_break: 1234 particles".into(),
                }),
            ),
        ]
    }

    /// The server's messages byte for byte (docs/stream-format.md; the page relies on
    /// them): a change of the Rust types must not change the JSON. The golden lines,
    /// `name<TAB>json`, were written by the types before ts-rs described them.
    #[test]
    fn server_messages_are_unchanged_on_the_wire() {
        let golden = include_str!("../tests/golden/server_messages.tsv");
        let expected: Vec<(&str, &str)> = golden
            .lines()
            .map(|line| line.split_once('\t').expect("name<TAB>json"))
            .collect();
        let got = sample_messages();
        let got: Vec<(&str, &str)> = got.iter().map(|(n, j)| (*n, j.as_str())).collect();
        assert_eq!(got, expected);
    }

    #[test]
    fn bad_controls_give_messages() {
        let e = parse_control(r#"{"type":"params","surface_tension_method":"magic"}"#).unwrap_err();
        assert!(
            e.contains("akinci2013") && e.contains("color_field") && e.contains("zorilla2020"),
            "{e}"
        );
        assert!(parse_control("not json").unwrap_err().contains("invalid"));
        assert!(
            parse_control(r#"{"type":"explode"}"#)
                .unwrap_err()
                .contains("unknown variant")
        );
        assert!(
            parse_control(r#"{"type":"params","viscousity":1}"#)
                .unwrap_err()
                .contains("unknown field")
        );
        assert!(parse_control(r#"{"type":"gravity","mode":"sideways"}"#).is_err());
        assert!(parse_control(r#"{"mode":"off"}"#).is_err());
        // Unknown keys are refused for every control, the bare ones included (serde
        // alone lets those through: serde-rs/serde#2123).
        for text in [
            r#"{"type":"pause","extra":1}"#,
            r#"{"type":"resume","extra":null}"#,
            r#"{"type":"step","n":10}"#,
            r#"{"type":"reset","hard":true}"#,
            r#"{"type":"list_scenes","filter":"x"}"#,
            r#"{"type":"speed","speed":1,"extra":1}"#,
            r#"{"type":"speed","extra":1}"#,
            r#"{"type":"gravity","mode":"off","extra":1}"#,
            r#"{"type":"camera_up","up":[0,1,0],"extra":1}"#,
            r#"{"type":"box_rotation","quaternion":[0,0,0,1],"extra":1}"#,
            r#"{"type":"box_angular_velocity","omega":[0,0,1],"extra":1}"#,
            r#"{"type":"params","extra":1}"#,
            r#"{"type":"spacing","particle_spacing":0.03,"extra":1}"#,
            r#"{"type":"scene","name":"dam_break","extra":1}"#,
            r#"{"type":"color","by":"density","extra":1}"#,
            r#"{"type":"encoding","compact":true,"extra":1}"#,
        ] {
            let e = parse_control(text).expect_err(text);
            assert!(e.contains("unknown field"), "{text}: {e}");
        }
        let big = format!(r#"{{"type":"pause","x":"{}"}}"#, "a".repeat(70_000));
        assert!(parse_control(&big).unwrap_err().contains("limit"));
    }
}
