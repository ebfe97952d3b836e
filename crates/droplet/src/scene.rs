//! Scene files: TOML, SI units, with a `version` key. The full reference of every key,
//! with unit and default, is `docs/scene-format.md`.
//!
//! Parsing is two-phase: serde turns the text into [`SceneFile`] (unknown keys and wrong
//! types are rejected there), then [`Scene::validate`] checks values (positive where they
//! must be, fluid inside the box, particle count). Every error is a [`SceneError`] that
//! names the file, the line, the key and what would be valid; a span-aware pass over the
//! TOML document maps a key path back to its line.

use crate::Real;
use crate::container::CubeBox;
use crate::setup::{BoundarySetup, Setup};
use crate::simulation::{GravityMode, Params, Simulation, ViscosityKernel};
use glam::{Quat, Vec3A};
use serde::Deserialize;
use std::path::Path;

/// The scene-file format version this build reads.
pub const SCENE_VERSION: u32 = 1;

/// The built-in default scene (`scenes/default.toml`): the seed's water in a cube box.
pub const DEFAULT_SCENE_TOML: &str = include_str!("../../../scenes/default.toml");

/// Largest particle count a scene may ask for unless it raises `simulation.max_particles`.
pub const DEFAULT_MAX_PARTICLES: u64 = 20_000_000;

/// Largest support radius, in particle spacings, a scene may ask for (about 4,000
/// neighbours; SPH uses 2 to 2.5).
pub const MAX_SUPPORT_RATIO: Real = 10.0;

/// A scene file error: file, line, key and what would be valid.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("{file}:{line}: {key}: {message}")]
pub struct SceneError {
    /// The file (or label) the text came from.
    pub file: String,
    /// 1-based line of the offending key (0 if the file could not be read).
    pub line: usize,
    /// Dotted key path, such as `material.stiffness` or `fluid[1].radius`.
    pub key: String,
    /// What is wrong and what would be valid.
    pub message: String,
}

/// `simulation` table.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct SimulationSection {
    /// Distance between particles when fluid blocks are sampled (m). Default 0.02.
    pub particle_spacing: Real,
    /// Kernel support radius (m). Default 2 x particle_spacing (about 33 neighbours).
    pub support_radius: Option<Real>,
    /// Mass per particle (kg). Default: chosen so that the sampled lattice is at rest
    /// density (see docs/method.md).
    pub particle_mass: Option<Real>,
    /// Time step (s). Default 5e-4.
    pub time_step: Real,
    /// Simulated duration for `droplet run` (s). Default 2.
    pub duration: f64,
    /// Refuse scenes with more fluid particles than this, or more boundary particles
    /// (particle walls and obstacles, counted apart). Default 20 000 000.
    pub max_particles: u64,
}

impl Default for SimulationSection {
    fn default() -> Self {
        Self {
            particle_spacing: 0.02,
            support_radius: None,
            particle_mass: None,
            time_step: 5e-4,
            duration: 2.0,
            max_particles: DEFAULT_MAX_PARTICLES,
        }
    }
}

/// `material` table.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct MaterialSection {
    /// Rest density (kg/m^3). Default 1000.
    pub rest_density: Real,
    /// Stiffness k of P = k (rho - rho_0) (m^2/s^2). Default 1000.
    pub stiffness: Real,
    /// Dynamic viscosity (Pa s). Default 0.5.
    pub viscosity: Real,
    /// `muller2003` (default) or `poly6`.
    pub viscosity_kernel: ViscosityKernel,
    /// Surface tension coefficient (N/m). Default 0.
    pub surface_tension: Real,
    /// Colour-field normal length above which surface tension acts (1/m).
    /// Default `simulation::default_surface_threshold(support_radius)`.
    pub surface_threshold: Option<Real>,
    /// Clamp negative pressures to zero. Default true (see docs/method.md).
    pub clamp_negative_pressure: bool,
    /// `akinci2013` (default), `color_field` (the seed's, as the paper writes it) or
    /// `zorilla2020`.
    pub surface_tension_method: crate::surface::SurfaceTensionMethod,
    /// Adhesion to boundary particles of `akinci2013`, a multiple of its cohesion
    /// coefficient. Default 0.
    pub adhesion: Real,
}

impl Default for MaterialSection {
    fn default() -> Self {
        Self {
            rest_density: 1000.0,
            stiffness: 1000.0,
            viscosity: 0.5,
            viscosity_kernel: ViscosityKernel::Muller2003,
            surface_tension: 0.0,
            surface_threshold: None,
            clamp_negative_pressure: true,
            surface_tension_method: crate::surface::SurfaceTensionMethod::Akinci2013,
            adhesion: 0.0,
        }
    }
}

/// `container` table: the cube box.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct ContainerSection {
    /// Centre (m). Default [0, 0, 0].
    pub center: [Real; 3],
    /// Edge length (m). Default 1.
    pub size: Real,
    /// Restitution of the walls, 0..=1. Default 0.5.
    pub restitution: Real,
    /// Axis of the initial rotation. Default [0, 0, 1].
    pub rotation_axis: [Real; 3],
    /// Initial rotation angle about `rotation_axis` (degrees). Default 0.
    pub rotation_degrees: Real,
    /// Angular velocity (rad/s, world frame). Default [0, 0, 0].
    pub angular_velocity: [Real; 3],
}

impl Default for ContainerSection {
    fn default() -> Self {
        Self {
            center: [0.0; 3],
            size: 1.0,
            restitution: 0.5,
            rotation_axis: [0.0, 0.0, 1.0],
            rotation_degrees: 0.0,
            angular_velocity: [0.0; 3],
        }
    }
}

/// `solver` table: the pressure solver and the time step control.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct SolverSection {
    /// `muller2003` (default), `wcsph` or `dfsph`.
    pub pressure: crate::solver::PressureSolver,
    /// Speed of sound of the Tait equation (m/s), WCSPH only. Default sqrt(stiffness).
    pub sound_speed: Option<Real>,
    /// CFL-bounded adaptive time step. Default: on for wcsph and dfsph, off for muller2003.
    pub adaptive_time_step: Option<bool>,
    /// Courant number of the adaptive step. Default 0.4.
    pub cfl_number: Real,
    /// Smallest adaptive step (s). Default 1e-6.
    pub min_time_step: Real,
    /// Largest adaptive step (s). Default 5e-3.
    pub max_time_step: Real,
    /// DFSPH: average compression to reach (fraction of rest density). Default 1e-3.
    pub density_tolerance: Real,
    /// DFSPH: average compression rate times dt to reach. Default 1e-3.
    pub divergence_tolerance: Real,
    /// DFSPH: iterations at most. Default 100.
    pub max_iterations: u32,
}

impl Default for SolverSection {
    fn default() -> Self {
        let it = crate::solver::IterativeParams::default();
        let ad = crate::solver::AdaptiveTimeStep::default();
        Self {
            pressure: crate::solver::PressureSolver::Muller2003,
            sound_speed: None,
            adaptive_time_step: None,
            cfl_number: ad.cfl_number,
            min_time_step: ad.min_time_step,
            max_time_step: ad.max_time_step,
            density_tolerance: it.density_tolerance,
            divergence_tolerance: it.divergence_tolerance,
            max_iterations: it.max_iterations,
        }
    }
}

/// Gravity mode names, in scene files and in the viewer's messages (droplet-view).
#[derive(Clone, Copy, Debug, Deserialize, serde::Serialize, PartialEq, Eq, ts_rs::TS)]
#[serde(rename_all = "snake_case")]
pub enum GravityModeName {
    /// `vector` is used as is.
    Fixed,
    /// No gravity.
    Off,
    /// `-magnitude * camera_up`, camera up set by the viewer each frame.
    Camera,
}

impl GravityMode {
    /// The mode's name (the inverse of [`Scene::gravity_mode`], less the vector).
    pub fn name(&self) -> GravityModeName {
        match self {
            GravityMode::Fixed(_) => GravityModeName::Fixed,
            GravityMode::Off => GravityModeName::Off,
            GravityMode::FollowCamera { .. } => GravityModeName::Camera,
        }
    }
}

/// `gravity` table.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct GravitySection {
    /// `fixed` (default), `off` or `camera`.
    pub mode: GravityModeName,
    /// Gravity vector for `fixed` (m/s^2). Default [0, -9.81, 0].
    pub vector: [Real; 3],
}

impl Default for GravitySection {
    fn default() -> Self {
        Self {
            mode: GravityModeName::Fixed,
            vector: [0.0, -9.81, 0.0],
        }
    }
}

/// Output formats of `droplet run`.
#[derive(Clone, Copy, Debug, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum OutputFormat {
    /// Binary little-endian PLY.
    Ply,
    /// VTK XML PolyData (`.vtp`) plus a `.pvd` collection.
    Vtk,
}

/// `output` table.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct OutputSection {
    /// `ply` (default) or `vtk`.
    pub format: OutputFormat,
    /// Frames per simulated second. Default 30.
    pub frames_per_second: Real,
    /// Output directory, relative to the working directory. Default `out`.
    pub directory: String,
}

impl Default for OutputSection {
    fn default() -> Self {
        Self {
            format: OutputFormat::Ply,
            frames_per_second: 30.0,
            directory: "out".into(),
        }
    }
}

/// `boundary` table: how solids act on the fluid (`crate::boundary`).
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct BoundarySection {
    /// `planes` (default: the seed's reflecting walls) or `particles` (Akinci et al. 2012
    /// boundary particles in layers from half a spacing outside each wall).
    pub walls: crate::boundary::WallModel,
    /// Spacing of the boundary particles (m). Default: `simulation.particle_spacing`.
    pub spacing: Option<Real>,
    /// Friction viscosity between fluid and solids (Pa s); 0 is free slip. Default:
    /// `material.viscosity`.
    pub viscosity: Option<Real>,
}

impl Default for BoundarySection {
    fn default() -> Self {
        Self {
            walls: crate::boundary::WallModel::Planes,
            spacing: None,
            viscosity: None,
        }
    }
}

/// Shapes of obstacles.
#[derive(Clone, Copy, Debug, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum ObstacleShape {
    /// Axis-aligned box from `min` to `max`.
    Box,
    /// Ball of `radius` around `center`.
    Sphere,
    /// Closed cylinder: `center`, `radius`, `height`, `axis` (default [0, 1, 0]).
    Cylinder,
    /// Closed triangle mesh from `path` (OBJ or PLY), scaled by `scale` and moved by
    /// `translate`.
    Mesh,
}

/// One `[[obstacle]]`: a static solid in the box's frame (it turns with the box), sampled
/// with boundary particles. Fluid is not placed inside it.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ObstacleBlock {
    /// `box`, `sphere`, `cylinder` or `mesh`.
    pub shape: ObstacleShape,
    /// Box: lower corner (m).
    pub min: Option<[Real; 3]>,
    /// Box: upper corner (m).
    pub max: Option<[Real; 3]>,
    /// Sphere, cylinder: centre (m).
    pub center: Option<[Real; 3]>,
    /// Sphere, cylinder: radius (m).
    pub radius: Option<Real>,
    /// Cylinder: length along the axis (m).
    pub height: Option<Real>,
    /// Cylinder: axis direction. Default [0, 1, 0].
    pub axis: Option<[Real; 3]>,
    /// Mesh: file path, relative to the scene file's directory.
    pub path: Option<String>,
    /// Mesh: scale factor. Default 1.
    pub scale: Option<Real>,
    /// Mesh: translation after scaling (m). Default [0, 0, 0].
    pub translate: Option<[Real; 3]>,
}

/// Shapes of fluid blocks.
#[derive(Clone, Copy, Debug, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum Shape {
    /// Axis-aligned box from `min` to `max`.
    Box,
    /// Ball of `radius` around `center`.
    Sphere,
}

/// One `[[fluid]]` block: particles on a cubic lattice of `particle_spacing`.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct FluidBlock {
    /// `box` or `sphere`.
    pub shape: Shape,
    /// Box: lower corner (m).
    pub min: Option<[Real; 3]>,
    /// Box: upper corner (m).
    pub max: Option<[Real; 3]>,
    /// Sphere: centre (m).
    pub center: Option<[Real; 3]>,
    /// Sphere: radius (m).
    pub radius: Option<Real>,
    /// Initial velocity (m/s). Default [0, 0, 0].
    #[serde(default)]
    pub velocity: [Real; 3],
}

/// The deserialised scene file.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SceneFile {
    /// Format version; must be 1.
    pub version: u32,
    /// Human-readable name.
    #[serde(default)]
    pub name: Option<String>,
    /// Numerics.
    #[serde(default)]
    pub simulation: SimulationSection,
    /// Fluid material.
    #[serde(default)]
    pub material: MaterialSection,
    /// Pressure solver and time step control.
    #[serde(default)]
    pub solver: SolverSection,
    /// Parameters of `material.surface_tension_method = "zorilla2020"`.
    #[serde(default)]
    pub zorilla2020: crate::surface::zorilla2020::Zorilla2020Section,
    /// The box.
    #[serde(default)]
    pub container: ContainerSection,
    /// Gravity.
    #[serde(default)]
    pub gravity: GravitySection,
    /// Output of `droplet run`.
    #[serde(default)]
    pub output: OutputSection,
    /// How solids act on the fluid.
    #[serde(default)]
    pub boundary: BoundarySection,
    /// Static obstacles.
    #[serde(default)]
    pub obstacle: Vec<ObstacleBlock>,
    /// Fluid blocks (at least one).
    pub fluid: Vec<FluidBlock>,
}

/// A parsed and validated scene, ready to [`Scene::build`].
#[derive(Clone, Debug)]
pub struct Scene {
    /// The file's content.
    pub file: SceneFile,
    /// Where it came from (for messages).
    pub origin: String,
    text: String,
    /// Directory that relative paths in the file (obstacle meshes) are resolved against.
    base_dir: std::path::PathBuf,
}

impl Scene {
    /// Reads and validates a scene file.
    pub fn load(path: &Path) -> Result<Self, SceneError> {
        let origin = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| SceneError {
            file: origin.clone(),
            line: 0,
            key: "(file)".into(),
            message: format!("cannot read the scene file: {e}"),
        })?;
        let base_dir = path.parent().map(Path::to_path_buf).unwrap_or_default();
        Self::parse_in(&text, &origin, &base_dir)
    }

    /// The built-in default scene.
    pub fn default_scene() -> Self {
        Self::from_toml_str(DEFAULT_SCENE_TOML, "(built-in default scene)")
            .expect("the default scene is valid")
    }

    /// Parses and validates scene text; `origin` names it in error messages.
    /// Relative paths in it are resolved against the working directory.
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Self, SceneError> {
        Self::parse_in(text, origin, Path::new(""))
    }

    /// Parses and validates scene text whose relative paths (obstacle meshes) are resolved
    /// against `base_dir`; `origin` names it in error messages.
    pub fn parse_in(text: &str, origin: &str, base_dir: &Path) -> Result<Self, SceneError> {
        let file: SceneFile = toml::from_str(text).map_err(|e| {
            let offset = e.span().map(|s| s.start).unwrap_or(0);
            SceneError {
                file: origin.into(),
                line: line_of_offset(text, offset),
                key: if e.message().contains("missing field") {
                    key_of_table_at(text, offset, e.message())
                } else {
                    key_at_offset(text, offset)
                        .unwrap_or_else(|| key_of_table_at(text, offset, e.message()))
                },
                message: e.message().trim().to_string() + &hint_for(e.message()),
            }
        })?;
        let scene = Self {
            file,
            origin: origin.into(),
            text: text.into(),
            base_dir: base_dir.to_path_buf(),
        };
        scene.validate()?;
        Ok(scene)
    }

    fn error(&self, key: &str, message: impl Into<String>) -> SceneError {
        SceneError {
            file: self.origin.clone(),
            line: line_of_key(&self.text, key),
            key: key.into(),
            message: message.into(),
        }
    }

    /// The support radius in effect (m).
    pub fn support_radius(&self) -> Real {
        let s = &self.file.simulation;
        s.support_radius.unwrap_or(2.0 * s.particle_spacing)
    }

    /// Value checks that serde cannot express.
    pub fn validate(&self) -> Result<(), SceneError> {
        let f = &self.file;
        if f.version != SCENE_VERSION {
            return Err(self.error(
                "version",
                format!(
                    "version {} is not supported; this build reads version {SCENE_VERSION}",
                    f.version
                ),
            ));
        }
        let positive: [(&str, f64); 9] = [
            (
                "simulation.particle_spacing",
                f.simulation.particle_spacing as f64,
            ),
            ("simulation.time_step", f.simulation.time_step as f64),
            ("simulation.duration", f.simulation.duration),
            ("material.rest_density", f.material.rest_density as f64),
            ("material.stiffness", f.material.stiffness as f64),
            ("container.size", f.container.size as f64),
            (
                "output.frames_per_second",
                f.output.frames_per_second as f64,
            ),
            (
                "simulation.support_radius",
                f.simulation.support_radius.unwrap_or(1.0) as f64,
            ),
            (
                "simulation.particle_mass",
                f.simulation.particle_mass.unwrap_or(1.0) as f64,
            ),
        ];
        for (key, value) in positive {
            if !(value.is_finite() && value > 0.0) {
                return Err(self.error(
                    key,
                    format!("{value} is not valid: must be a positive, finite number"),
                ));
            }
        }
        let solver_positive: [(&str, f64); 6] = [
            ("solver.cfl_number", f.solver.cfl_number as f64),
            ("solver.min_time_step", f.solver.min_time_step as f64),
            ("solver.max_time_step", f.solver.max_time_step as f64),
            (
                "solver.density_tolerance",
                f.solver.density_tolerance as f64,
            ),
            (
                "solver.divergence_tolerance",
                f.solver.divergence_tolerance as f64,
            ),
            (
                "solver.sound_speed",
                f.solver.sound_speed.unwrap_or(1.0) as f64,
            ),
        ];
        for (key, value) in solver_positive {
            if !(value.is_finite() && value > 0.0) {
                return Err(self.error(
                    key,
                    format!("{value} is not valid: must be a positive, finite number"),
                ));
            }
        }
        if f.solver.min_time_step > f.solver.max_time_step {
            return Err(self.error(
                "solver.min_time_step",
                "must not exceed solver.max_time_step",
            ));
        }
        if f.solver.cfl_number > 1.0 {
            return Err(self.error(
                "solver.cfl_number",
                format!(
                    "{} is not valid: use a Courant number in (0, 1]",
                    f.solver.cfl_number
                ),
            ));
        }
        if f.solver.max_iterations == 0 {
            return Err(self.error("solver.max_iterations", "must be at least 1"));
        }
        let non_negative = [
            ("material.viscosity", f.material.viscosity),
            ("material.surface_tension", f.material.surface_tension),
            ("material.adhesion", f.material.adhesion),
            (
                "material.surface_threshold",
                f.material.surface_threshold.unwrap_or(0.0),
            ),
        ];
        for (key, value) in non_negative {
            if !(value.is_finite() && value >= 0.0) {
                return Err(self.error(
                    key,
                    format!("{value} is not valid: must be zero or positive"),
                ));
            }
        }
        if let Err((key, message)) = f.zorilla2020.params() {
            return Err(self.error(key, message));
        }
        let r = f.container.restitution;
        if !(0.0..=1.0).contains(&r) {
            return Err(self.error(
                "container.restitution",
                format!("{r} is not valid: must lie in [0, 1]"),
            ));
        }
        let finite3 = [
            ("container.center", f.container.center),
            ("container.angular_velocity", f.container.angular_velocity),
            ("gravity.vector", f.gravity.vector),
        ];
        for (key, v) in finite3 {
            if v.iter().any(|c| !c.is_finite()) {
                return Err(self.error(key, "all three components must be finite numbers"));
            }
        }
        if f.container.rotation_degrees != 0.0
            && Vec3A::from(f.container.rotation_axis).length() == 0.0
        {
            return Err(self.error(
                "container.rotation_axis",
                "must be a non-zero vector when rotation_degrees is set",
            ));
        }
        let spacing = f.simulation.particle_spacing;
        if self.support_radius() < spacing {
            return Err(self.error(
                "simulation.support_radius",
                format!(
                    "{} m is smaller than particle_spacing {spacing} m: particles would have no \
                     neighbours; use 2 to 2.5 x the spacing",
                    self.support_radius()
                ),
            ));
        }
        if self.support_radius() > MAX_SUPPORT_RATIO * spacing {
            return Err(self.error(
                "simulation.support_radius",
                format!(
                    "{} m is more than {MAX_SUPPORT_RATIO} x particle_spacing {spacing} m: every \
                     particle would have thousands of neighbours; use 2 to 2.5 x the spacing",
                    self.support_radius()
                ),
            ));
        }
        if f.fluid.is_empty() {
            return Err(self.error("fluid", "at least one [[fluid]] block is needed"));
        }
        let container = self.container();
        let solids = self.solids()?;
        let b = &f.boundary;
        for (key, value) in [
            ("boundary.spacing", b.spacing),
            ("boundary.viscosity", b.viscosity),
        ] {
            if let Some(v) = value {
                let ok = v.is_finite()
                    && if key == "boundary.spacing" {
                        v > 0.0
                    } else {
                        v >= 0.0
                    };
                if !ok {
                    return Err(self.error(
                        key,
                        format!(
                            "{v} is not valid: must be a finite number, {}",
                            if key == "boundary.spacing" {
                                "> 0 (m)"
                            } else {
                                ">= 0 (Pa s)"
                            }
                        ),
                    ));
                }
            }
        }
        self.check_boundary_budget(&solids)?;
        let mut total: f64 = 0.0;
        for (b, block) in f.fluid.iter().enumerate() {
            let key = |k: &str| format!("fluid[{b}].{k}");
            let (lo, hi, volume) = match block.shape {
                Shape::Box => {
                    let (Some(lo), Some(hi)) = (block.min, block.max) else {
                        return Err(
                            self.error(&key("shape"), "shape = \"box\" needs `min` and `max` (m)")
                        );
                    };
                    if (0..3).any(|k| hi[k] <= lo[k] || hi[k].is_nan() || lo[k].is_nan()) {
                        return Err(self.error(
                            &key("max"),
                            format!("{hi:?} must be greater than min {lo:?} in every component"),
                        ));
                    }
                    let v = (0..3).map(|k| (hi[k] - lo[k]) as f64).product::<f64>();
                    (Vec3A::from(lo), Vec3A::from(hi), v)
                }
                Shape::Sphere => {
                    let (Some(c), Some(radius)) = (block.center, block.radius) else {
                        return Err(self.error(
                            &key("shape"),
                            "shape = \"sphere\" needs `center` (m) and `radius` (m)",
                        ));
                    };
                    if !(radius.is_finite() && radius > 0.0) {
                        return Err(self.error(
                            &key("radius"),
                            format!("{radius} is not valid: must be positive"),
                        ));
                    }
                    let c = Vec3A::from(c);
                    (
                        c - radius,
                        c + radius,
                        4.0 / 3.0 * std::f64::consts::PI * (radius as f64).powi(3),
                    )
                }
            };
            if !lo.is_finite() || !hi.is_finite() {
                return Err(self.error(&key("shape"), "coordinates must be finite"));
            }
            // Corners of the block's bounding box (for spheres, a conservative test).
            for corner in 0..8 {
                let p = Vec3A::new(
                    if corner & 1 == 0 { lo.x } else { hi.x },
                    if corner & 2 == 0 { lo.y } else { hi.y },
                    if corner & 4 == 0 { lo.z } else { hi.z },
                );
                if block.shape == Shape::Box && !container.contains(p) {
                    return Err(self.error(
                        &key("max"),
                        format!(
                            "the block reaches {p}, outside the container (centre {:?}, edge {} m); \
                             keep fluid inside the box",
                            f.container.center, f.container.size
                        ),
                    ));
                }
            }
            if block.shape == Shape::Sphere {
                let c = 0.5 * (lo + hi);
                let radius = 0.5 * (hi.x - lo.x);
                let y = container.orientation.inverse() * (c - container.center);
                if y.abs().max_element() + radius > container.half_size * (1.0 + 1e-5) {
                    return Err(self.error(
                        &key("radius"),
                        "the sphere reaches outside the container; keep fluid inside the box",
                    ));
                }
            }
            let count = volume / (spacing as f64).powi(3);
            if count < 1.0 {
                return Err(self.error(
                    &key("shape"),
                    format!("the block holds no particle at particle_spacing {spacing} m"),
                ));
            }
            total += count;
        }
        if total > f.simulation.max_particles as f64 {
            return Err(self.error(
                "simulation.particle_spacing",
                format!(
                    "{spacing} m gives about {total:.3e} particles, more than max_particles = {}; \
                     use a larger spacing or raise simulation.max_particles",
                    f.simulation.max_particles
                ),
            ));
        }
        Ok(())
    }

    /// Refuses boundary samplings (particle walls, obstacles) that would need more
    /// boundary particles than `simulation.max_particles`, before any is allocated.
    fn check_boundary_budget(&self, solids: &[crate::boundary::Solid]) -> Result<(), SceneError> {
        let f = &self.file;
        let spacing = f.boundary.spacing.unwrap_or(f.simulation.particle_spacing);
        let limit = f.simulation.max_particles as f64;
        let mut parts: Vec<(String, f64)> = Vec::new();
        if f.boundary.walls == crate::boundary::WallModel::Particles || !solids.is_empty() {
            if f.boundary.walls == crate::boundary::WallModel::Particles {
                let layers = crate::boundary::wall_layers(self.support_radius(), spacing) as f64;
                let n = (f.container.size / spacing) as f64 + 2.0 * layers + 2.0;
                parts.push(("boundary.walls".into(), 6.0 * n * n * layers));
            }
            for (k, s) in solids.iter().enumerate() {
                parts.push((format!("obstacle[{k}]"), s.sample_count_bound(spacing)));
            }
        }
        let total: f64 = parts.iter().map(|p| p.1).sum();
        if total > limit {
            let (key, largest) = parts
                .iter()
                .max_by(|a, b| a.1.total_cmp(&b.1))
                .expect("a total above the limit has parts");
            return Err(self.error(
                key,
                format!(
                    "the boundary would need about {total:.3e} boundary particles at spacing \
                     {spacing} m ({largest:.3e} for this one), more than max_particles = {}; \
                     use a larger boundary.spacing, a smaller solid, or raise \
                     simulation.max_particles",
                    f.simulation.max_particles
                ),
            ));
        }
        Ok(())
    }

    /// The container as described by the scene.
    pub fn container(&self) -> CubeBox {
        let c = &self.file.container;
        let mut b = CubeBox::new(Vec3A::from(c.center), c.size);
        b.restitution = c.restitution;
        b.angular_velocity = Vec3A::from(c.angular_velocity);
        if c.rotation_degrees != 0.0 {
            b.orientation = Quat::from_axis_angle(
                Vec3A::from(c.rotation_axis).normalize().into(),
                c.rotation_degrees.to_radians(),
            );
        }
        b
    }

    /// The obstacles as solids (box frame); loads meshes. Errors name the obstacle's key.
    pub fn solids(&self) -> Result<Vec<crate::boundary::Solid>, SceneError> {
        use crate::boundary::Solid;
        let mut out = Vec::new();
        for (n, o) in self.file.obstacle.iter().enumerate() {
            let key = |k: &str| format!("obstacle[{n}].{k}");
            let finite3 = |v: [Real; 3]| v.iter().all(|c| c.is_finite());
            let positive = |name: &str, v: Option<Real>| -> Result<Real, SceneError> {
                match v {
                    Some(v) if v.is_finite() && v > 0.0 => Ok(v),
                    Some(v) => Err(self.error(
                        &key(name),
                        format!("{v} is not valid: must be positive (m)"),
                    )),
                    None => Err(self.error(&key("shape"), format!("this shape needs `{name}`"))),
                }
            };
            let center = |o: &ObstacleBlock| -> Result<Vec3A, SceneError> {
                match o.center {
                    Some(c) if finite3(c) => Ok(Vec3A::from(c)),
                    Some(c) => Err(self.error(&key("center"), format!("{c:?} must be finite (m)"))),
                    None => Err(self.error(&key("shape"), "this shape needs `center` (m)")),
                }
            };
            let solid = match o.shape {
                ObstacleShape::Box => {
                    let (Some(lo), Some(hi)) = (o.min, o.max) else {
                        return Err(
                            self.error(&key("shape"), "shape = \"box\" needs `min` and `max` (m)")
                        );
                    };
                    if !finite3(lo) || !finite3(hi) || (0..3).any(|k| hi[k] <= lo[k]) {
                        return Err(self.error(
                            &key("max"),
                            format!("{hi:?} must be finite and greater than min {lo:?} in every component"),
                        ));
                    }
                    let (lo, hi) = (Vec3A::from(lo), Vec3A::from(hi));
                    Solid::Box {
                        center: 0.5 * (lo + hi),
                        half_extents: 0.5 * (hi - lo),
                    }
                }
                ObstacleShape::Sphere => Solid::Sphere {
                    center: center(o)?,
                    radius: positive("radius", o.radius)?,
                },
                ObstacleShape::Cylinder => {
                    let axis = Vec3A::from(o.axis.unwrap_or([0.0, 1.0, 0.0]));
                    if !axis.is_finite() || axis.length() < 1e-6 {
                        return Err(self.error(
                            &key("axis"),
                            format!("{axis} must be a finite, non-zero direction"),
                        ));
                    }
                    Solid::Cylinder {
                        center: center(o)?,
                        axis: axis.normalize(),
                        radius: positive("radius", o.radius)?,
                        half_height: 0.5 * positive("height", o.height)?,
                    }
                }
                ObstacleShape::Mesh => {
                    let Some(path) = &o.path else {
                        return Err(self.error(
                            &key("shape"),
                            "shape = \"mesh\" needs `path` (an OBJ or PLY file)",
                        ));
                    };
                    let scale = o.scale.unwrap_or(1.0);
                    if !(scale.is_finite() && scale > 0.0) {
                        return Err(self.error(
                            &key("scale"),
                            format!("{scale} is not valid: must be positive"),
                        ));
                    }
                    let translate = o.translate.unwrap_or([0.0; 3]);
                    if !finite3(translate) {
                        return Err(self.error(
                            &key("translate"),
                            format!("{translate:?} must be finite (m)"),
                        ));
                    }
                    let full = self.base_dir.join(path);
                    let mesh = crate::boundary::shapes::MeshSolid::load(
                        &full,
                        scale,
                        Vec3A::from(translate),
                    )
                    .map_err(|e| self.error(&key("path"), e))?;
                    Solid::Mesh(mesh)
                }
            };
            out.push(solid);
        }
        Ok(out)
    }

    /// The gravity mode as described by the scene (the inverse of [`GravityMode::name`]).
    pub fn gravity_mode(&self) -> GravityMode {
        let g = &self.file.gravity;
        match g.mode {
            GravityModeName::Fixed => GravityMode::Fixed(Vec3A::from(g.vector)),
            GravityModeName::Off => GravityMode::Off,
            GravityModeName::Camera => GravityMode::FollowCamera {
                magnitude: Vec3A::from(g.vector).length(),
            },
        }
    }

    /// Particle positions and velocities of all fluid blocks, on a cubic lattice of
    /// `particle_spacing` whose nodes sit half a spacing inside the block's faces.
    pub fn sample_particles(&self) -> (Vec<Vec3A>, Vec<Vec3A>) {
        let s = self.file.simulation.particle_spacing;
        let mut x = Vec::new();
        let mut v = Vec::new();
        for block in &self.file.fluid {
            let (lo, hi) = match block.shape {
                Shape::Box => (
                    Vec3A::from(block.min.unwrap()),
                    Vec3A::from(block.max.unwrap()),
                ),
                Shape::Sphere => {
                    let c = Vec3A::from(block.center.unwrap());
                    let r = block.radius.unwrap();
                    (c - r, c + r)
                }
            };
            let counts = ((hi - lo) / s).floor().max(Vec3A::ONE);
            let start = lo + 0.5 * ((hi - lo) - (counts - 1.0) * s);
            let (nx, ny, nz) = (counts.x as usize, counts.y as usize, counts.z as usize);
            for k in 0..nz {
                for j in 0..ny {
                    for i in 0..nx {
                        let p = start + Vec3A::new(i as Real, j as Real, k as Real) * s;
                        let inside = match block.shape {
                            Shape::Box => true,
                            Shape::Sphere => {
                                (p - Vec3A::from(block.center.unwrap())).length()
                                    <= block.radius.unwrap()
                            }
                        };
                        if inside {
                            x.push(p);
                            v.push(Vec3A::from(block.velocity));
                        }
                    }
                }
            }
        }
        (x, v)
    }

    /// Simulation parameters, with the defaults that depend on other keys filled in.
    pub fn params(&self) -> Params {
        let f = &self.file;
        let h = self.support_radius();
        let spacing = f.simulation.particle_spacing;
        let rho_0 = f.material.rest_density;
        let density_kernel = match f.solver.pressure {
            crate::solver::PressureSolver::Dfsph => crate::kernel::DensityKernel::CubicSpline,
            _ => crate::kernel::DensityKernel::Poly6,
        };
        let mass = f
            .simulation
            .particle_mass
            .unwrap_or_else(|| crate::kernel::lattice_mass_for(density_kernel, rho_0, spacing, h));
        Params {
            support_radius: h,
            particle_spacing: spacing,
            time_step: f.simulation.time_step,
            particle_mass: mass,
            rest_density: rho_0,
            stiffness: f.material.stiffness,
            viscosity: f.material.viscosity,
            viscosity_kernel: f.material.viscosity_kernel,
            surface_tension: f.material.surface_tension,
            surface_threshold: f
                .material
                .surface_threshold
                .unwrap_or(crate::simulation::default_surface_threshold(h)),
            clamp_negative_pressure: f.material.clamp_negative_pressure,
            pressure_solver: f.solver.pressure,
            sound_speed: f.solver.sound_speed.unwrap_or(f.material.stiffness.sqrt()),
            adaptive_time_step: self.adaptive().then_some(crate::solver::AdaptiveTimeStep {
                cfl_number: f.solver.cfl_number,
                min_time_step: f.solver.min_time_step,
                max_time_step: f.solver.max_time_step,
            }),
            iterative: crate::solver::IterativeParams {
                density_tolerance: f.solver.density_tolerance,
                divergence_tolerance: f.solver.divergence_tolerance,
                max_iterations: f.solver.max_iterations,
                ..Default::default()
            },
            surface_tension_method: f.material.surface_tension_method,
            // Validated in `validate`.
            zorilla2020: f.zorilla2020.params().unwrap_or_default(),
            adhesion: f.material.adhesion,
            boundary_viscosity: f.boundary.viscosity.unwrap_or(f.material.viscosity),
            density_kernel,
        }
    }

    /// Whether the time step adapts (explicit key, else on for WCSPH and DFSPH).
    pub fn adaptive(&self) -> bool {
        let s = &self.file.solver;
        s.adaptive_time_step
            .unwrap_or(s.pressure != crate::solver::PressureSolver::Muller2003)
    }

    /// Resolves the scene into the backend-neutral [`Setup`]: samples the fluid blocks
    /// (dropping particles inside obstacles) and describes the boundary particles.
    pub fn resolve(&self) -> Result<Setup, SceneError> {
        let (mut x, mut v) = self.sample_particles();
        let container = self.container();
        let solids = self.solids()?;
        let spacing = self.file.simulation.particle_spacing;
        if !solids.is_empty() {
            // No fluid inside obstacles or closer than half a spacing to their surface.
            let keep: Vec<bool> = x
                .iter()
                .map(|&p| {
                    let y = container.orientation.inverse() * (p - container.center);
                    solids
                        .iter()
                        .all(|s| s.signed_distance(y).0 >= 0.5 * spacing)
                })
                .collect();
            let mut k = keep.iter();
            x.retain(|_| *k.next().unwrap());
            let mut k = keep.iter();
            v.retain(|_| *k.next().unwrap());
            if x.is_empty() {
                return Err(self.error("obstacle", "the obstacles cover all the fluid"));
            }
        }
        if let Some(i) = x.iter().position(|&p| !container.contains(p)) {
            return Err(self.error(
                "fluid",
                format!("particle {i} at {} lies outside the container", x[i]),
            ));
        }
        let params = self.params();
        let mut setup = Setup::new(params, container, self.gravity_mode(), x, v);
        let b = &self.file.boundary;
        if b.walls == crate::boundary::WallModel::Particles || !solids.is_empty() {
            setup = setup.with_boundary(BoundarySetup::new(
                b.walls,
                solids,
                crate::boundary::Sampling {
                    spacing: b.spacing.unwrap_or(spacing),
                    support_radius: params.support_radius,
                    fluid_spacing: spacing,
                    fluid_volume: params.particle_mass / params.rest_density,
                    kernel: params.density_kernel,
                },
            ));
        }
        Ok(setup)
    }

    /// Builds the CPU engine directly (front ends use [`Scene::resolve`] and
    /// [`crate::backend::build`]).
    pub fn build(&self) -> Result<Simulation, SceneError> {
        Simulation::from_setup(&self.resolve()?)
            .map_err(|e| self.error("simulation", e.to_string()))
    }

    /// Number of steps between frames for `output.frames_per_second` (at least 1).
    pub fn steps_per_frame(&self) -> u64 {
        let f = &self.file;
        ((1.0 / (f.output.frames_per_second * f.simulation.time_step)).round() as u64).max(1)
    }
}

/// Extra advice for common serde messages.
fn hint_for(message: &str) -> String {
    if message.contains("unknown field") {
        " (see docs/scene-format.md for every key)".into()
    } else if message.contains("missing field `version`") {
        " (add `version = 1` at the top of the file)".into()
    } else {
        String::new()
    }
}

/// 1-based line of a byte offset.
fn line_of_offset(text: &str, offset: usize) -> usize {
    text[..offset.min(text.len())]
        .bytes()
        .filter(|&b| b == b'\n')
        .count()
        + 1
}

/// Line of a dotted key path such as `material.stiffness` or `fluid[1].radius`; falls
/// back to the deepest existing parent, then to line 1.
fn line_of_key(text: &str, path: &str) -> usize {
    use toml::de::{DeTable, DeValue};
    let Ok(root) = DeTable::parse(text) else {
        return 1;
    };
    let mut best = 1;
    let mut table: Option<&DeTable> = Some(root.get_ref());
    for part in path.split('.') {
        let (name, index) = match part.split_once('[') {
            Some((n, rest)) => (n, rest.trim_end_matches(']').parse::<usize>().ok()),
            None => (part, None),
        };
        let Some(t) = table else { break };
        let Some((k, v)) = t.iter().find(|(k, _)| k.get_ref().as_ref() == name) else {
            break;
        };
        best = line_of_offset(text, k.span().start);
        let mut value = v;
        if let (Some(idx), DeValue::Array(items)) = (index, v.get_ref()) {
            match items.get(idx) {
                Some(item) => {
                    value = item;
                    best = line_of_offset(text, item.span().start);
                }
                None => break,
            }
        }
        table = match value.get_ref() {
            DeValue::Table(t) => Some(t),
            _ => None,
        };
    }
    best
}

/// The keys [`SceneFile`] requires (no serde default).
const TOP_LEVEL_REQUIRED: [&str; 2] = ["version", "fluid"];

/// The key of the table whose header is the last one at or before byte `offset`
/// (`fluid[1]`, `material`, or the top level), with the field a "missing field `x`"
/// message names appended: serde reports a missing field at its table, which
/// [`key_at_offset`] cannot place when the table is one of an array of tables.
fn key_of_table_at(text: &str, offset: usize, message: &str) -> String {
    let before = &text[..offset.min(text.len())];
    let line_end = text[before.len()..]
        .find('\n')
        .map_or(text.len(), |n| before.len() + n);
    let mut table = String::new();
    let mut counts = std::collections::HashMap::<String, usize>::new();
    for line in text[..line_end].lines() {
        let line = line.trim();
        if let Some(name) = line.strip_prefix("[[").and_then(|l| l.split("]]").next()) {
            let name = name.trim().to_string();
            let n = counts.entry(name.clone()).or_insert(0);
            table = format!("{name}[{n}]");
            *n += 1;
        } else if let Some(name) = line.strip_prefix('[').and_then(|l| l.split(']').next()) {
            table = name.trim().to_string();
        }
    }
    let field = message
        .split_once("missing field `")
        .and_then(|(_, rest)| rest.split_once('`'))
        .map(|(f, _)| f);
    // The top level's required keys: serde reports them missing at offset 0, which may be
    // the first table's header.
    if let Some(f) = field.filter(|f| TOP_LEVEL_REQUIRED.contains(f)) {
        return f.to_string();
    }
    match (table.is_empty(), field) {
        (true, Some(f)) => f.to_string(),
        (true, None) => "(document)".into(),
        (false, Some(f)) => format!("{table}.{f}"),
        (false, None) => table,
    }
}

/// The dotted key whose value contains byte `offset` (the deepest one).
fn key_at_offset(text: &str, offset: usize) -> Option<String> {
    use toml::de::{DeTable, DeValue};
    fn walk(t: &DeTable, prefix: &str, offset: usize) -> Option<String> {
        for (k, v) in t.iter() {
            let name = if prefix.is_empty() {
                k.get_ref().to_string()
            } else {
                format!("{prefix}.{}", k.get_ref())
            };
            let in_key = k.span().contains(&offset);
            let in_value = v.span().contains(&offset);
            match v.get_ref() {
                DeValue::Table(inner) => {
                    if let Some(found) = walk(inner, &name, offset) {
                        return Some(found);
                    }
                }
                DeValue::Array(items) => {
                    for (i, item) in items.iter().enumerate() {
                        if let DeValue::Table(inner) = item.get_ref()
                            && let Some(found) = walk(inner, &format!("{name}[{i}]"), offset)
                        {
                            return Some(found);
                        }
                    }
                }
                _ => {}
            }
            if in_key || in_value {
                return Some(name);
            }
        }
        None
    }
    let root = DeTable::parse(text).ok()?;
    walk(root.get_ref(), "", offset)
}

#[cfg(test)]
mod tests {
    use super::*;

    const MINIMAL: &str = "version = 1\n[[fluid]]\nshape = \"box\"\nmin = [-0.1, -0.5, -0.1]\nmax = [0.1, -0.3, 0.1]\n";

    fn err(text: &str) -> SceneError {
        Scene::from_toml_str(text, "test.toml").unwrap_err()
    }

    #[test]
    fn a_minimal_scene_parses_with_defaults() {
        let s = Scene::from_toml_str(MINIMAL, "m.toml").unwrap();
        assert_eq!(s.support_radius(), 0.04);
        let (x, _) = s.sample_particles();
        assert_eq!(x.len(), 10 * 10 * 10);
    }

    #[test]
    fn a_misspelt_key_is_rejected_with_file_line_and_key() {
        let e = err(
            "version = 1\n[material]\nstifness = 3.0\n[[fluid]]\nshape = \"box\"\nmin = [0,0,0]\nmax = [0.1,0.1,0.1]\n",
        );
        assert_eq!(e.file, "test.toml");
        assert_eq!(e.line, 3);
        assert!(e.message.contains("unknown field `stifness`"), "{e}");
        assert!(e.message.contains("stiffness"), "lists valid keys: {e}");
    }

    #[test]
    fn a_wrong_type_names_the_key() {
        let e = err(
            "version = 1\n[material]\nviscosity = \"thick\"\n[[fluid]]\nshape = \"box\"\nmin = [0,0,0]\nmax = [0.1,0.1,0.1]\n",
        );
        assert_eq!(e.line, 3);
        assert_eq!(e.key, "material.viscosity");
    }

    #[test]
    fn non_positive_values_are_rejected() {
        let e = err(
            "version = 1\n[simulation]\ntime_step = -0.001\n[[fluid]]\nshape = \"box\"\nmin = [0,0,0]\nmax = [0.1,0.1,0.1]\n",
        );
        assert_eq!(e.key, "simulation.time_step");
        assert_eq!(e.line, 3);
        assert!(e.message.contains("positive"));
    }

    #[test]
    fn fluid_outside_the_box_is_rejected() {
        let e = err(
            "version = 1\n[container]\nsize = 0.5\n[[fluid]]\nshape = \"box\"\nmin = [0,0,0]\nmax = [0.4,0.1,0.1]\n",
        );
        assert_eq!(e.key, "fluid[0].max");
        assert_eq!(e.line, 7);
        assert!(e.message.contains("outside"));
    }

    #[test]
    fn absurd_particle_counts_are_rejected() {
        let e = err(
            "version = 1\n[simulation]\nparticle_spacing = 0.0001\n[[fluid]]\nshape = \"box\"\nmin = [-0.4,-0.4,-0.4]\nmax = [0.4,0.4,0.4]\n",
        );
        assert_eq!(e.key, "simulation.particle_spacing");
        assert_eq!(e.line, 3);
        assert!(e.message.contains("max_particles"));
    }

    #[test]
    fn unsupported_versions_and_missing_fluid_are_rejected() {
        assert_eq!(
            err("version = 7\n[[fluid]]\nshape = \"box\"\nmin = [0,0,0]\nmax = [0.1,0.1,0.1]\n")
                .key,
            "version"
        );
        let e = err("version = 1\n");
        assert!(e.message.contains("fluid"), "{e}");
    }

    #[test]
    fn a_missing_field_in_an_array_of_tables_names_the_block() {
        let e = err(&format!("{MINIMAL}[[obstacle]]\nradius = 0.1\n"));
        assert_eq!(e.key, "obstacle[0].shape", "{e}");
        assert_eq!(e.line, 6, "{e}");
        let e = err("version = 1\n[[fluid]]\nmin = [0,0,0]\nmax = [0.1,0.1,0.1]\n");
        assert_eq!(e.key, "fluid[0].shape", "{e}");
        // A missing top-level key is named as such, not inside the last table.
        let e = err("version = 1\n[material]\nviscosity = 1.0\n");
        assert_eq!(e.key, "fluid", "{e}");
        let e = err("[material]\nviscosity = 1.0\n[[fluid]]\nshape = \"box\"\n");
        assert_eq!(e.key, "version", "{e}");
    }
}
