//! The scene file model: what serde reads from the TOML text (unknown keys and wrong types
//! are refused there; `validate.rs` checks the values).

use super::DEFAULT_MAX_PARTICLES;
use crate::Real;
use crate::simulation::ViscosityKernel;
use serde::Deserialize;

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
    /// The viscosity model: `muller2003`, `poly6` or `ihmsen2014`. Default: `ihmsen2014`
    /// with DFSPH (SPlisHSPlasH's model, so that a viscosity means the same in both codes),
    /// `muller2003` with the other solvers (the seed's paper).
    pub viscosity_kernel: Option<ViscosityKernel>,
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
            viscosity_kernel: None,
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

impl crate::simulation::GravityMode {
    /// The mode's name (the inverse of [`Scene::gravity_mode`](super::Scene::gravity_mode),
    /// less the vector).
    pub fn name(&self) -> GravityModeName {
        use crate::simulation::GravityMode;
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

/// Frame file formats of `droplet run` (`output.format`, and its `--format`: with the
/// `clap` feature this is a `clap::ValueEnum`, whose help the variants' docs are).
/// [`OutputFormat::from_path`] picks one from a file name, for writers of single frames
/// (`droplet::io::save_frame`).
#[derive(Clone, Copy, Debug, Deserialize, PartialEq, Eq)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
#[serde(rename_all = "snake_case")]
pub enum OutputFormat {
    /// Binary little-endian PLY (`frame_000000.ply`), properties x y z vx vy vz density pressure.
    Ply,
    /// VTK XML PolyData (`frame_000000.vtp`) plus `frames.pvd` for ParaView.
    Vtk,
    /// USD text layers (`frame.000000.usda`, one per frame) plus the stage `frames.usda`
    /// that plays them as value clips: UsdGeomPoints with velocities, widths and density
    /// and pressure primvars (usdview, Blender, Houdini Solaris, Omniverse).
    Usd,
    /// Houdini's classic binary geometry, gzip-compressed (`frame_000000.bgeo.gz`, the
    /// layout partio writes): point attributes v, density, pressure, id.
    Bgeo,
}

impl OutputFormat {
    /// Every format, in the order their extensions are listed.
    pub const ALL: [OutputFormat; 4] = [
        OutputFormat::Ply,
        OutputFormat::Vtk,
        OutputFormat::Usd,
        OutputFormat::Bgeo,
    ];

    /// The file name extension of one frame, without the leading dot: `ply`, `vtp`,
    /// `usda`, `bgeo.gz`.
    pub fn extension(self) -> &'static str {
        match self {
            OutputFormat::Ply => "ply",
            OutputFormat::Vtk => "vtp",
            OutputFormat::Usd => "usda",
            OutputFormat::Bgeo => "bgeo.gz",
        }
    }

    /// The format a frame file name asks for, by its extension (case-insensitive):
    /// `.ply`, `.vtp`, `.usda` or `.bgeo.gz`. Anything else is an error that lists them.
    pub fn from_path(path: &std::path::Path) -> Result<Self, UnknownFormat> {
        let name = path
            .file_name()
            .map(|n| n.to_string_lossy().to_ascii_lowercase())
            .unwrap_or_default();
        Self::ALL
            .into_iter()
            .find(|f| {
                name.strip_suffix(f.extension())
                    .is_some_and(|stem| stem.len() > 1 && stem.ends_with('.'))
            })
            .ok_or_else(|| UnknownFormat {
                path: path.display().to_string(),
            })
    }
}

/// A frame file name whose extension names no [`OutputFormat`].
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error(
    "cannot tell the frame format of {path}: the file name must end in .ply, .vtp (VTK), \
     .usda (USD) or .bgeo.gz (Houdini)"
)]
pub struct UnknownFormat {
    /// The path as given.
    pub path: String,
}

/// `output` table.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct OutputSection {
    /// `ply` (default), `vtk`, `usd` or `bgeo`.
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

/// One `[[obstacle]]`: a static solid in the box's frame (it turns with the box), sampled
/// with boundary particles. Fluid is not placed inside it.
///
/// Tagged by `shape`; each shape takes the keys of its variant's struct and no others.
/// [`Scene::solids`](super::Scene::solids) resolves it into the one description of a solid,
/// [`crate::boundary::Solid`].
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(tag = "shape", rename_all = "snake_case")]
pub enum ObstacleBlock {
    /// `shape = "box"`: an axis-aligned box.
    Box(ObstacleBox),
    /// `shape = "sphere"`: a ball.
    Sphere(ObstacleSphere),
    /// `shape = "cylinder"`: a closed cylinder (with both caps).
    Cylinder(ObstacleCylinder),
    /// `shape = "mesh"`: a closed triangle mesh from an OBJ or PLY file.
    Mesh(ObstacleMesh),
}

/// The keys of `shape = "box"` obstacles.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ObstacleBox {
    /// Lower corner (m).
    pub min: [Real; 3],
    /// Upper corner (m).
    pub max: [Real; 3],
}

/// The keys of `shape = "sphere"` obstacles.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ObstacleSphere {
    /// Centre (m).
    pub center: [Real; 3],
    /// Radius (m).
    pub radius: Real,
}

/// The keys of `shape = "cylinder"` obstacles.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ObstacleCylinder {
    /// Centre of the axis segment (m).
    pub center: [Real; 3],
    /// Radius (m).
    pub radius: Real,
    /// Length along the axis (m).
    pub height: Real,
    /// Axis direction (need not be normalised). Default [0, 1, 0].
    #[serde(default = "default_cylinder_axis")]
    pub axis: [Real; 3],
}

fn default_cylinder_axis() -> [Real; 3] {
    [0.0, 1.0, 0.0]
}

/// The keys of `shape = "mesh"` obstacles.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ObstacleMesh {
    /// File path (OBJ or PLY), relative to the scene file's directory.
    pub path: String,
    /// Scale factor of the vertices. Default 1.
    #[serde(default = "default_mesh_scale")]
    pub scale: Real,
    /// Translation after scaling (m). Default [0, 0, 0].
    #[serde(default)]
    pub translate: [Real; 3],
}

fn default_mesh_scale() -> Real {
    1.0
}

/// One `[[fluid]]` block: particles on a cubic lattice of `particle_spacing`, filling the
/// shape that `shape` names. Tagged by `shape`; each shape takes the keys of its variant's
/// struct and no others.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(tag = "shape", rename_all = "snake_case")]
pub enum FluidBlock {
    /// `shape = "box"`: an axis-aligned box.
    Box(FluidBox),
    /// `shape = "sphere"`: a ball.
    Sphere(FluidSphere),
}

impl FluidBlock {
    /// Initial velocity of the block's particles (m/s).
    pub fn velocity(&self) -> [Real; 3] {
        match self {
            FluidBlock::Box(b) => b.velocity,
            FluidBlock::Sphere(b) => b.velocity,
        }
    }

    /// Volume of the block (m^3): the box's edge lengths multiplied, or the ball's
    /// volume (for a box whose `max` exceeds `min` in every component, as validated).
    pub fn volume(&self) -> f64 {
        match self {
            FluidBlock::Box(b) => (0..3).map(|k| (b.max[k] - b.min[k]) as f64).product(),
            FluidBlock::Sphere(b) => 4.0 / 3.0 * std::f64::consts::PI * (b.radius as f64).powi(3),
        }
    }
}

/// The keys of `shape = "box"` fluid blocks.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct FluidBox {
    /// Lower corner (m).
    pub min: [Real; 3],
    /// Upper corner (m).
    pub max: [Real; 3],
    /// Initial velocity (m/s). Default [0, 0, 0].
    #[serde(default)]
    pub velocity: [Real; 3],
}

/// The keys of `shape = "sphere"` fluid blocks.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct FluidSphere {
    /// Centre (m).
    pub center: [Real; 3],
    /// Radius (m).
    pub radius: Real,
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

#[cfg(test)]
mod tests {
    use super::{OutputFormat, UnknownFormat};
    use std::path::Path;

    #[test]
    fn output_format_from_path_reads_the_extension() {
        for (name, format) in [
            ("frame_000001.ply", OutputFormat::Ply),
            ("out/FRAME.PLY", OutputFormat::Ply),
            ("a.vtp", OutputFormat::Vtk),
            ("/tmp/x/frame.000003.usda", OutputFormat::Usd),
            ("splash.bgeo.gz", OutputFormat::Bgeo),
            ("splash.BGEO.GZ", OutputFormat::Bgeo),
        ] {
            assert_eq!(
                OutputFormat::from_path(Path::new(name)),
                Ok(format),
                "{name}"
            );
        }
        for f in OutputFormat::ALL {
            let name = format!("frame.{}", f.extension());
            assert_eq!(OutputFormat::from_path(Path::new(&name)), Ok(f));
        }
    }

    #[test]
    fn output_format_from_path_lists_the_valid_extensions() {
        for name in [
            "frame.txt",
            "frame.gz",
            "frame.usd",
            "frame",
            ".ply",
            "ply",
            "a.bgeo",
        ] {
            let err = OutputFormat::from_path(Path::new(name)).unwrap_err();
            assert_eq!(err, UnknownFormat { path: name.into() });
            let message = err.to_string();
            assert!(message.contains(name), "{message}");
            for f in OutputFormat::ALL {
                assert!(
                    message.contains(&format!(".{}", f.extension())),
                    "{message}"
                );
            }
        }
    }
}
