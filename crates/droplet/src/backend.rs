//! The backend interface: what every front end (CLI, viewer, validation, benches, the
//! Python module) uses to run a simulation, and what every backend implements (today the
//! CPU engine, [`CpuBackend`]). A backend is built from a [`Setup`] with an explicit
//! thread count, steps, hands out frames in id order, applies controls, and says what it
//! supports ([`Capabilities`]) so that an unsupported method is refused at build time.

use crate::Real;
use crate::boundary::WallModel;
use crate::container::CubeBox;
use crate::params::{GravityMode, Params};
use crate::report::{BlowUp, Frame, StageTimings, StepReport};
pub use crate::setup::BuildError;
use crate::setup::Setup;
use crate::simulation::Simulation;
use crate::solver::PressureSolver;
use crate::surface::SurfaceTensionMethod;
use glam::{Quat, Vec3A, Vec4};

/// Which backend to build (with the `clap` feature a `clap::ValueEnum`, whose help the
/// variants' docs are).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
#[non_exhaustive]
pub enum BackendKind {
    /// The CPU engine: every method, multi-threaded.
    #[default]
    Cpu,
    /// The wgpu compute backend (crate `droplet-gpu`): the seed's method, WCSPH and DFSPH
    /// with plane box walls; this crate cannot build it (the GPU crate depends on this
    /// one): front ends call `droplet_gpu::build`.
    Gpu,
}

impl BackendKind {
    /// The backend's name as the command line spells it.
    pub fn name(self) -> &'static str {
        match self {
            Self::Cpu => "cpu",
            Self::Gpu => "gpu",
        }
    }
}

/// How many worker threads a backend may use.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Threads {
    /// One per core.
    #[default]
    PerCore,
    /// Exactly this many (at least 1).
    Count(usize),
}

impl Threads {
    /// `0` means one per core (the command line's convention).
    pub fn from_count(n: usize) -> Self {
        if n == 0 {
            Self::PerCore
        } else {
            Self::Count(n)
        }
    }
}

/// What a backend implements.
#[derive(Clone, Debug, PartialEq)]
#[non_exhaustive]
pub struct Capabilities {
    /// Pressure solvers.
    pub pressure_solvers: Vec<PressureSolver>,
    /// Surface-tension methods.
    pub surface_tension_methods: Vec<SurfaceTensionMethod>,
    /// Wall models.
    pub wall_models: Vec<WallModel>,
    /// Whether obstacles (solids sampled with boundary particles) are supported.
    pub obstacles: bool,
}

impl Capabilities {
    /// What a backend outside this crate implements (the struct is `non_exhaustive`).
    pub fn new(
        pressure_solvers: Vec<PressureSolver>,
        surface_tension_methods: Vec<SurfaceTensionMethod>,
        wall_models: Vec<WallModel>,
        obstacles: bool,
    ) -> Self {
        Self {
            pressure_solvers,
            surface_tension_methods,
            wall_models,
            obstacles,
        }
    }

    /// Refuses `params` (and the walls and obstacles of a setup) with an error naming what
    /// is not supported.
    pub fn check(
        &self,
        backend: &'static str,
        params: &Params,
        walls: WallModel,
        obstacles: bool,
    ) -> Result<(), BuildError> {
        fn list<T: serde::Serialize>(items: &[T]) -> String {
            items
                .iter()
                .map(|i| serde_json::to_string(i).unwrap_or_default())
                .collect::<Vec<_>>()
                .join(", ")
        }
        fn name<T: serde::Serialize>(item: &T) -> String {
            serde_json::to_string(item).unwrap_or_default()
        }
        let unsupported = |what: String, supported: String| BuildError::Unsupported {
            backend,
            what,
            supported,
        };
        if !self.pressure_solvers.contains(&params.pressure_solver) {
            return Err(unsupported(
                format!("pressure solver {}", name(&params.pressure_solver)),
                list(&self.pressure_solvers),
            ));
        }
        if !self
            .surface_tension_methods
            .contains(&params.surface_tension_method)
        {
            return Err(unsupported(
                format!(
                    "surface tension method {}",
                    name(&params.surface_tension_method)
                ),
                list(&self.surface_tension_methods),
            ));
        }
        if !self.wall_models.contains(&walls) {
            return Err(unsupported(
                format!("walls {}", name(&walls)),
                list(&self.wall_models),
            ));
        }
        if obstacles && !self.obstacles {
            return Err(unsupported("obstacles".into(), "no obstacles".into()));
        }
        Ok(())
    }
}

/// A change a front end makes between steps.
#[derive(Clone, Copy, Debug, PartialEq)]
#[non_exhaustive]
pub enum Control {
    /// How gravity is set.
    Gravity(GravityMode),
    /// The camera's up vector, for [`GravityMode::FollowCamera`] (ignored if zero or not
    /// finite).
    CameraUp(Vec3A),
    /// The box's orientation and angular velocity (rad/s).
    BoxPose {
        /// Orientation; need not be normalised (the backend normalises it, also when its
        /// components are near the limits of `f32`). One that is zero or not finite
        /// leaves the orientation as it is.
        orientation: Quat,
        /// Angular velocity (rad/s).
        angular_velocity: Vec3A,
    },
    /// New parameters (live ones: viscosity, surface tension and its method, stiffness,
    /// time step, ...). A method the backend does not support is refused.
    Params(Params),
}

/// Measures of the current state that front ends report.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
#[non_exhaustive]
pub struct Diagnostics {
    /// Total momentum (kg m/s).
    pub momentum: [f64; 3],
    /// Centre of mass (m).
    pub center_of_mass: [f64; 3],
    /// Fluid particles outside the container's walls.
    pub particles_outside: usize,
    /// Average neighbours per particle in the last density pass.
    pub average_neighbours: f64,
    /// Memory held by the backend (bytes).
    pub memory_bytes: usize,
}

/// A running simulation on some backend. Front ends use only this.
pub trait Backend: Send + std::fmt::Debug {
    /// The backend's name (`cpu`, ...).
    fn name(&self) -> &'static str;
    /// What it supports.
    fn capabilities(&self) -> Capabilities;
    /// Advances one time step.
    fn step(&mut self) -> Result<StepReport, BlowUp>;
    /// The particles in id order.
    fn frame(&self) -> Frame;
    /// A hint that [`Backend::frame`] (or `surface_flags`, `diagnostics`) will be called
    /// after the next step: a backend whose state lives on a device starts copying that
    /// state back with the step, so that the step does not wait for the copy and the frame
    /// is ready (or nearly) when asked for. Frames are the same with or without it. The
    /// CPU backend has nothing to do.
    fn prefetch_frame(&mut self) {}
    /// Applies a control (between steps).
    fn apply(&mut self, control: Control) -> Result<(), BuildError>;
    /// The current parameters (the adaptive step changes `time_step`).
    fn params(&self) -> &Params;
    /// The container and its current pose.
    fn container(&self) -> &CubeBox;
    /// The gravity mode.
    fn gravity_mode(&self) -> GravityMode;
    /// The gravity vector of the next step (m/s^2).
    fn gravity(&self) -> Vec3A;
    /// Number of fluid particles.
    fn len(&self) -> usize;
    /// Whether there are no fluid particles.
    fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// Steps taken.
    fn step_count(&self) -> u64;
    /// Simulated time (s).
    fn time(&self) -> f64;
    /// The last step's report.
    fn last_report(&self) -> StepReport;
    /// Time spent per stage since the last [`Backend::reset_timings`] (s).
    fn timings(&self) -> StageTimings;
    /// Clears the stage timings.
    fn reset_timings(&mut self);
    /// Measures of the current state.
    fn diagnostics(&self) -> Diagnostics;
    /// The obstacles and walls as boundary particles, if any, for front ends that draw
    /// them: world positions (m).
    fn boundary_positions(&self) -> Vec<[Real; 3]>;
    /// Worker threads the backend steps with.
    fn threads(&self) -> usize;
    /// Per fluid particle, in id order (as [`Backend::frame`]): 1 if it received a
    /// surface-tension force in the last step, else 0 (all 0 without surface tension);
    /// for front ends that colour the surface.
    fn surface_flags(&self) -> Vec<u8>;
}

/// Builds a backend of `kind` from `setup`, which it consumes (the particle arrays move
/// into the engine rather than being copied; clone the setup to build two backends).
pub fn build(
    setup: Setup,
    kind: BackendKind,
    threads: Threads,
) -> Result<Box<dyn Backend>, BuildError> {
    match kind {
        BackendKind::Cpu => Ok(Box::new(CpuBackend::new(setup, threads)?)),
        BackendKind::Gpu => Err(BuildError::Backend {
            backend: "gpu",
            message: "the GPU backend lives in the droplet-gpu crate: build it with \
                      droplet_gpu::build"
                .into(),
        }),
    }
}

/// The CPU engine ([`Simulation`]) as a backend, with its own worker threads.
#[derive(Debug)]
pub struct CpuBackend {
    sim: Simulation,
    pool: rayon::ThreadPool,
}

impl CpuBackend {
    /// What the CPU engine supports: every method.
    pub fn capabilities() -> Capabilities {
        use PressureSolver as P;
        use SurfaceTensionMethod as S;
        Capabilities {
            pressure_solvers: vec![P::Muller2003, P::Wcsph, P::Dfsph],
            surface_tension_methods: S::ALL.to_vec(),
            wall_models: vec![WallModel::Planes, WallModel::Particles],
            obstacles: true,
        }
    }

    /// Builds the engine from `setup` with `threads` worker threads (its own pool; the
    /// results do not depend on the count).
    pub fn new(setup: Setup, threads: Threads) -> Result<Self, BuildError> {
        let count = match threads {
            Threads::PerCore => std::thread::available_parallelism().map_or(1, |n| n.get()),
            Threads::Count(n) => n.max(1),
        };
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(count)
            .build()
            .map_err(|e| BuildError::Threads {
                threads: count,
                message: e.to_string(),
            })?;
        let sim = pool.install(|| Simulation::from_setup(setup))?;
        Ok(Self { sim, pool })
    }

    /// The engine, for CPU-specific tools (tests, examples, dataset writers).
    pub fn simulation(&self) -> &Simulation {
        &self.sim
    }

    /// The engine, mutably (CPU-specific tools).
    pub fn simulation_mut(&mut self) -> &mut Simulation {
        &mut self.sim
    }

    /// Runs `f` on the backend's worker threads.
    pub fn install<R: Send>(&mut self, f: impl FnOnce(&mut Simulation) -> R + Send) -> R {
        let sim = &mut self.sim;
        self.pool.install(|| f(sim))
    }
}

impl Backend for CpuBackend {
    fn name(&self) -> &'static str {
        BackendKind::Cpu.name()
    }

    fn capabilities(&self) -> Capabilities {
        Self::capabilities()
    }

    fn step(&mut self) -> Result<StepReport, BlowUp> {
        let sim = &mut self.sim;
        self.pool.install(|| sim.step())
    }

    fn frame(&self) -> Frame {
        self.sim.frame()
    }

    fn apply(&mut self, control: Control) -> Result<(), BuildError> {
        match control {
            Control::Gravity(mode) => self.sim.set_gravity_mode(mode),
            Control::CameraUp(up) => self.sim.set_camera_up(up),
            Control::BoxPose {
                orientation,
                angular_velocity,
            } => {
                // Scaled by its largest component first: the squared length of components
                // near 1e20 overflows in f32 (a fuzzed viewer control turned the box into NaN).
                let largest = Vec4::from(orientation).abs().max_element();
                if orientation.is_finite() && largest > 0.0 {
                    self.sim.container.orientation = (orientation / largest).normalize();
                }
                self.sim.container.angular_velocity = angular_velocity;
            }
            Control::Params(params) => {
                let walls = self.sim.wall_model();
                let obstacles = self.sim.boundary().is_some_and(|b| !b.solids().is_empty());
                Self::capabilities().check(self.name(), &params, walls, obstacles)?;
                self.sim.params = params;
            }
        }
        Ok(())
    }

    fn params(&self) -> &Params {
        &self.sim.params
    }

    fn container(&self) -> &CubeBox {
        &self.sim.container
    }

    fn gravity_mode(&self) -> GravityMode {
        self.sim.gravity_mode()
    }

    fn gravity(&self) -> Vec3A {
        self.sim.gravity()
    }

    fn len(&self) -> usize {
        self.sim.len()
    }

    fn step_count(&self) -> u64 {
        self.sim.step_count()
    }

    fn time(&self) -> f64 {
        self.sim.time()
    }

    fn last_report(&self) -> StepReport {
        self.sim.last_report()
    }

    fn timings(&self) -> StageTimings {
        self.sim.timings()
    }

    fn reset_timings(&mut self) {
        self.sim.reset_timings();
    }

    fn diagnostics(&self) -> Diagnostics {
        Diagnostics {
            momentum: self.sim.momentum(),
            center_of_mass: self.sim.center_of_mass(),
            particles_outside: self.sim.particles_outside(),
            average_neighbours: self.sim.average_neighbours(),
            memory_bytes: self.sim.heap_bytes(),
        }
    }

    fn threads(&self) -> usize {
        self.pool.current_num_threads()
    }

    fn boundary_positions(&self) -> Vec<[Real; 3]> {
        self.sim
            .boundary()
            .map(|b| b.positions().iter().map(|&p| p.into()).collect())
            .unwrap_or_default()
    }

    fn surface_flags(&self) -> Vec<u8> {
        let mut flags = vec![0; self.sim.len()];
        for (&id, &f) in self.sim.ids().iter().zip(self.sim.surface_flags()) {
            flags[id as usize] = f;
        }
        flags
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn setup() -> Setup {
        let s = 0.02;
        let x: Vec<Vec3A> = (0..600)
            .map(|k| Vec3A::new((k % 10) as f32, (k / 10 % 6) as f32, (k / 60) as f32) * s)
            .map(|p| p - Vec3A::new(0.09, 0.2, 0.09))
            .collect();
        let v = vec![Vec3A::ZERO; x.len()];
        Setup::new(
            Params::default(),
            CubeBox::new(Vec3A::ZERO, 0.5),
            GravityMode::Fixed(Vec3A::new(0.0, -9.81, 0.0)),
            x,
            v,
        )
    }

    /// The same frames with one and with two worker threads: each backend owns its pool,
    /// and the engine's sums do not depend on the count.
    #[test]
    fn the_thread_count_is_explicit_and_does_not_change_results() {
        let mut one = build(setup(), BackendKind::Cpu, Threads::Count(1)).unwrap();
        let mut two = build(setup(), BackendKind::Cpu, Threads::Count(2)).unwrap();
        for _ in 0..50 {
            one.step().unwrap();
            two.step().unwrap();
        }
        assert_eq!(one.frame().positions, two.frame().positions);
        assert!(one.time() > 0.0 && one.step_count() == 50);
    }

    /// A backend that lacks a method refuses it by name, and lists what it has.
    #[test]
    fn an_unsupported_method_is_refused_by_name() {
        let caps = Capabilities {
            pressure_solvers: vec![PressureSolver::Muller2003],
            surface_tension_methods: vec![SurfaceTensionMethod::ColorField],
            wall_models: vec![WallModel::Planes],
            obstacles: false,
        };
        let dfsph = Params {
            pressure_solver: PressureSolver::Dfsph,
            surface_tension_method: SurfaceTensionMethod::ColorField,
            ..Params::default()
        };
        let e = caps
            .check("test", &dfsph, WallModel::Planes, false)
            .unwrap_err();
        assert_eq!(
            e.to_string(),
            "the test backend does not support pressure solver \"dfsph\" (it supports \"muller2003\")"
        );
        let akinci = Params {
            surface_tension_method: SurfaceTensionMethod::Akinci2013,
            ..Params::default()
        };
        let e = caps
            .check("test", &akinci, WallModel::Planes, false)
            .unwrap_err();
        assert!(
            e.to_string()
                .contains("surface tension method \"akinci2013\""),
            "{e}"
        );
        let e = caps
            .check(
                "test",
                &Params {
                    surface_tension_method: SurfaceTensionMethod::ColorField,
                    ..Params::default()
                },
                WallModel::Particles,
                false,
            )
            .unwrap_err();
        assert!(e.to_string().contains("walls \"particles\""), "{e}");
        assert!(
            CpuBackend::capabilities()
                .check("cpu", &dfsph, WallModel::Particles, true)
                .is_ok()
        );
    }

    /// Controls reach the engine: gravity off stops the fall; a box pose is normalised.
    #[test]
    fn controls_reach_the_engine() {
        let mut b = build(setup(), BackendKind::Cpu, Threads::Count(1)).unwrap();
        b.apply(Control::Gravity(GravityMode::Off)).unwrap();
        assert_eq!(b.gravity(), Vec3A::ZERO);
        b.apply(Control::BoxPose {
            orientation: Quat::from_xyzw(0.0, 0.0, 2.0, 2.0),
            angular_velocity: Vec3A::new(0.0, 0.0, 1.0),
        })
        .unwrap();
        assert!((b.container().orientation.length() - 1.0).abs() < 1e-6);
        let mut p = *b.params();
        p.viscosity = 3.0;
        b.apply(Control::Params(p)).unwrap();
        assert_eq!(b.params().viscosity, 3.0);
    }

    /// A box pose with components near the limits of f32 is normalised, not turned into
    /// NaN; a zero or non-finite one leaves the orientation as it was.
    #[test]
    fn box_poses_are_normalised_robustly() {
        let mut b = build(setup(), BackendKind::Cpu, Threads::Count(1)).unwrap();
        let pose = |orientation| Control::BoxPose {
            orientation,
            angular_velocity: Vec3A::ZERO,
        };
        b.apply(pose(Quat::from_xyzw(1e30, -1.0, 1.0, 1e-30)))
            .unwrap();
        let o = b.container().orientation;
        assert!((o.x - 1.0).abs() < 1e-6 && o.is_normalized(), "{o}");
        for bad in [
            Quat::from_xyzw(0.0, 0.0, 0.0, 0.0),
            Quat::from_xyzw(f32::NAN, 0.0, 0.0, 1.0),
        ] {
            b.apply(pose(bad)).unwrap();
            assert_eq!(b.container().orientation, o);
        }
    }

    /// Surface flags come in id order, one per particle, like the frame.
    #[test]
    fn surface_flags_are_one_per_particle_in_id_order() {
        let mut s = setup();
        s.params.surface_tension = 0.5;
        let mut b = CpuBackend::new(s.clone(), Threads::Count(1)).unwrap();
        for _ in 0..5 {
            b.step().unwrap();
        }
        let flags = b.surface_flags();
        assert_eq!(flags.len(), b.len());
        let sim = b.simulation();
        for (slot, &id) in sim.ids().iter().enumerate() {
            assert_eq!(flags[id as usize], sim.surface_flags()[slot]);
        }
        assert!(
            flags.contains(&1) && flags.contains(&0),
            "a block has a surface"
        );
    }

    #[test]
    fn mismatched_positions_and_velocities_are_an_error() {
        let mut s = setup();
        s.velocities.pop();
        let e = build(s, BackendKind::Cpu, Threads::Count(1)).unwrap_err();
        assert!(matches!(e, BuildError::InvalidSetup(_)), "{e}");
    }
}
