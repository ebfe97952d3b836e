//! The simulation: particle state, parameters, user controls and `step()`.
//!
//! Method: Müller, Charypar & Gross, "Particle-Based Fluid Simulation for Interactive
//! Applications", SCA 2003 — density by summation (poly6), pressure from
//! `P = k (rho - rho_0)` with the symmetric spiky-gradient force, viscosity with the
//! viscosity-kernel Laplacian, colour-field surface tension, gravity, symplectic Euler —
//! in the 3D rotating box of the seed.
//!
//! Data layout: structure of arrays, one `Vec` per quantity, all in *slot* order. Every
//! step the particles are re-sorted by grid cell (counting sort, [`crate::grid`]), so
//! neighbours are close in memory. `ids[slot]` is the particle's stable id (its index at
//! creation), used when writing frames in a fixed order.
//!
//! Parallelism: every stage is a gather over particles (slot `i` writes only slot `i`),
//! run with rayon in fixed-size chunks. Neighbour sums run in slot order, so the result is
//! bit-identical whatever the number of threads.

use crate::Real;
use crate::block::{CellBlock, LANES, gather_lanes, gather_scalars};
use crate::boundary::BoundaryParticles;
use crate::container::{BoxFrame, CubeBox};
use crate::grid::{Grid, gather};
use crate::kernel::{CubicSpline, DensityKernel, Poly6, Spiky, Viscosity};
use crate::solver::dfsph::{self, DfsphInput, DfsphScratch};
use crate::solver::{
    AdaptiveTimeStep, IterativeParams, PressureSolver, SolveReport, tait_pressure,
};
use crate::surface::akinci2013::{self, Akinci2013Params};
use crate::surface::conserve;
pub use crate::surface::surface_tension_force;
use crate::surface::zorilla2020::{self, Zorilla2020Params};
use crate::surface::{SurfaceInput, SurfaceTensionMethod};
use glam::Vec3A;
use rayon::prelude::*;
use std::time::Instant;

pub use crate::neighbours::NeighbourLists;
use crate::neighbours::{CHUNK, ChunkNeighbours};

/// Laplacian used for the viscosity term.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ViscosityKernel {
    /// Müller 2003's viscosity kernel, $\nabla^2 W = \frac{45}{\pi h^6}(h - r)$ (default).
    Muller2003,
    /// The seed's choice: the poly6 Laplacian (can be negative near the centre).
    Poly6,
}

/// How gravity is set each step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum GravityMode {
    /// A fixed vector (m/s^2).
    Fixed(Vec3A),
    /// No gravity (the blob-to-sphere test).
    Off,
    /// `gravity = -magnitude * camera_up`, where the caller sets the camera's up vector
    /// with [`Simulation::set_camera_up`] before each frame (the seed's `scene_up_vector`).
    FollowCamera {
        /// |g| (m/s^2).
        magnitude: Real,
    },
}

/// Physical and numerical parameters of the seed's method. Units are SI.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Params {
    /// Kernel support radius `h` (m). Default 0.04.
    pub support_radius: Real,
    /// Particle spacing `s` (m), the particle diameter of DFSPH's time step rule.
    /// Default 0.02.
    pub particle_spacing: Real,
    /// Time step (s). Default 5e-4.
    pub time_step: Real,
    /// Mass of every particle (kg). Default: the rest density times the spacing cubed.
    pub particle_mass: Real,
    /// Rest density `rho_0` (kg/m^3). Default 1000.
    pub rest_density: Real,
    /// Stiffness `k` of `P = k (rho - rho_0)` (Pa per kg/m^3 = m^2/s^2); the speed of
    /// sound is `sqrt(k)`. Default 1000.
    pub stiffness: Real,
    /// Dynamic viscosity `mu` (Pa s). Default 0.5.
    pub viscosity: Real,
    /// Laplacian used for viscosity. Default Müller 2003.
    pub viscosity_kernel: ViscosityKernel,
    /// Surface tension coefficient `sigma` (N/m). Default 0 (off).
    pub surface_tension: Real,
    /// Colour-field normal length `|n|` (1/m) above which the surface force is applied.
    /// Default [`default_surface_threshold`].
    pub surface_threshold: Real,
    /// Clamp negative pressures to zero (default true). Müller 2003 keeps the sign; with
    /// a free surface, the density deficit of surface particles then turns into a strong
    /// artificial cohesion (tensile instability) that clumps particles, so we clamp, as
    /// most weakly compressible codes do.
    pub clamp_negative_pressure: bool,
    /// Pressure solver. Default the seed's (Müller 2003).
    pub pressure_solver: PressureSolver,
    /// Speed of sound `c` of the Tait equation (m/s), for [`PressureSolver::Wcsph`].
    pub sound_speed: Real,
    /// Adaptive time step (None: `time_step` is fixed).
    pub adaptive_time_step: Option<AdaptiveTimeStep>,
    /// Tolerances and iteration limits of iterative solvers.
    pub iterative: IterativeParams,
    /// Surface tension method. Default Akinci et al. 2013 (momentum-conserving).
    pub surface_tension_method: SurfaceTensionMethod,
    /// Parameters of [`SurfaceTensionMethod::Zorilla2020`].
    pub zorilla2020: Zorilla2020Params,
    /// Adhesion of [`SurfaceTensionMethod::Akinci2013`] to boundary particles, as a
    /// multiple of its cohesion coefficient. Default 0 (off).
    pub adhesion: Real,
    /// Viscosity `mu_b` (Pa s) of the friction between fluid and boundary particles
    /// (`crate::boundary`); 0 is a free-slip boundary. Default 0.5 (the fluid default).
    pub boundary_viscosity: Real,
    /// Kernel of the density summation (poly6 for the seed's solver and WCSPH, the cubic
    /// spline for DFSPH, whose solves use its gradient).
    pub density_kernel: DensityKernel,
}

impl Default for Params {
    fn default() -> Self {
        let support_radius = 0.04;
        Self {
            support_radius,
            particle_spacing: 0.5 * support_radius,
            time_step: 5e-4,
            particle_mass: 1000.0 * 0.02f32.powi(3),
            rest_density: 1000.0,
            stiffness: 1000.0,
            viscosity: 0.5,
            viscosity_kernel: ViscosityKernel::Muller2003,
            surface_tension: 0.0,
            surface_threshold: default_surface_threshold(support_radius),
            clamp_negative_pressure: true,
            pressure_solver: PressureSolver::Muller2003,
            sound_speed: 20.0,
            adaptive_time_step: None,
            iterative: IterativeParams::default(),
            surface_tension_method: SurfaceTensionMethod::Akinci2013,
            zorilla2020: Zorilla2020Params::default(),
            adhesion: 0.0,
            boundary_viscosity: 0.5,
            density_kernel: DensityKernel::Poly6,
        }
    }
}

impl Params {
    /// Speed of sound of the pressure model (m/s): $\sqrt{k}$ for the seed's equation of
    /// state, `sound_speed` for WCSPH, 0 for the incompressible DFSPH.
    pub fn effective_sound_speed(&self) -> Real {
        match self.pressure_solver {
            PressureSolver::Muller2003 => self.stiffness.sqrt(),
            PressureSolver::Wcsph => self.sound_speed,
            PressureSolver::Dfsph => 0.0,
        }
    }

    /// Largest stable time step for the current maximum speed, with $\lambda$ = 0.4 or the
    /// adaptive step's Courant number: the CFL bound $\Delta t \le \lambda\,h / (c + v_{max})$
    /// (Monaghan's) for the compressible solvers; for DFSPH, which has no speed of sound,
    /// BK17's $\Delta t \le \lambda\,d / v_{max}$ with the particle diameter $d$ = the
    /// spacing, so that no particle moves more than $\lambda$ spacings in a step (infinite
    /// at rest). The second is half the first at $h = 2s$: with $h$ in its place DFSPH's
    /// linear density prediction let particles hitting a wall 25 % into compression
    /// (docs/method.md, "Time step").
    pub fn cfl_time_step(&self, max_speed: Real) -> Real {
        let lambda = self.adaptive_time_step.map_or(0.4, |a| a.cfl_number);
        match self.pressure_solver {
            PressureSolver::Dfsph => lambda * self.particle_spacing / max_speed,
            _ => lambda * self.support_radius / (self.effective_sound_speed() + max_speed),
        }
    }

    /// Stability bound of the explicit viscosity (infinite without viscosity). Forward
    /// Euler on $\dot v_i = \nu \sum_j V_j (v_j - v_i) \nabla^2 W_{ij}$ is stable while
    /// $\Delta t\,\nu\,\lambda_{max} \le 2$, and Gershgorin bounds $\lambda_{max}$ by
    /// $2 D$ with $D = \sum_j V_j |\nabla^2 W_{ij}|$, in the continuum $\int |\nabla^2 W|\,dV$
    /// ($15/h^2$ for Müller's kernel): $\Delta t \le 1 / (\nu D)$, with
    /// $\nu = \mu / \rho_0$. Measured on the zero-gravity blob (10 Pa s, h = 0.02 m, DFSPH):
    /// quiet at 4 ms ($1.5/(\nu D)$), every particle jittering at 5 ms.
    pub fn viscous_time_step(&self) -> Real {
        let nu = self.viscosity / self.rest_density;
        if nu <= 0.0 || nu.is_nan() {
            return Real::INFINITY;
        }
        let h = self.support_radius;
        let (poly6, visc) = (Poly6::new(h), Viscosity::new(h));
        let n = 256;
        let dr = h / n as Real;
        let d: Real = (0..n)
            .map(|k| {
                let r = (k as Real + 0.5) * dr;
                let lap = match self.viscosity_kernel {
                    ViscosityKernel::Muller2003 => visc.laplacian(r),
                    ViscosityKernel::Poly6 => poly6.laplacian_r2(r * r),
                };
                lap.abs() * 4.0 * std::f32::consts::PI * r * r * dr
            })
            .sum();
        1.0 / (nu * d)
    }

    /// The CFL bound as a formula, for messages.
    pub fn cfl_rule(&self) -> &'static str {
        match self.pressure_solver {
            PressureSolver::Dfsph => "cfl_number d / v_max (d = particle spacing)",
            _ => "cfl_number h / (c + v_max)",
        }
    }
}

/// Time spent in each stage, accumulated over steps (seconds).
#[derive(Clone, Copy, Debug, Default, serde::Serialize)]
pub struct StageTimings {
    /// Grid build, counting sort and reordering of the particle arrays.
    pub grid_and_sort: f64,
    /// Density summation and equation of state.
    pub density: f64,
    /// Pressure, viscosity, surface tension and gravity.
    pub forces: f64,
    /// A separate surface tension stage (zero for the colour field, which is fused
    /// into `forces`).
    pub surface_tension: f64,
    /// Symplectic Euler, box collisions and health checks.
    pub integration: f64,
}

impl StageTimings {
    /// Sum of all stages (s).
    pub fn total(&self) -> f64 {
        self.grid_and_sort + self.density + self.forces + self.surface_tension + self.integration
    }
}

/// What one step measured.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StepReport {
    /// Largest particle speed after the step (m/s).
    pub max_speed: Real,
    /// Largest relative compression `(rho - rho_0) / rho_0` of any particle at the start
    /// of the step (expansion is not counted: free-surface particles are legitimately
    /// below rest density).
    pub max_density_error: Real,
    /// Average relative compression over all particles at the start of the step.
    pub average_density_error: Real,
    /// The time step used (s).
    pub time_step: Real,
    /// The density solve of an iterative solver (DFSPH).
    pub density_solve: Option<SolveReport>,
    /// The divergence solve of DFSPH.
    pub divergence_solve: Option<SolveReport>,
    /// True if the time step exceeded the CFL bound for this step's speeds.
    pub cfl_exceeded: bool,
    /// The CFL bound for this step (s).
    pub cfl_time_step: Real,
    /// Fluid particles found inside an obstacle after the position update and put back
    /// by the safety net (`crate::boundary`); zero when the boundary particles hold.
    pub boundary_corrections: usize,
    /// Fluid particles found outside the box after the position update and clamped back
    /// onto its walls. With `walls = "planes"` the clamp is the wall model, and this counts
    /// wall contacts; with boundary-particle walls it is a safety net, and zero when the
    /// boundary particles hold.
    pub wall_clamps: usize,
}

/// A step that could not be completed because the state blew up.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error(
    "simulation blew up at step {step} (t = {time:.6} s): particle {particle} has {what}; \
     likely cause: {cause}"
)]
pub struct BlowUp {
    /// The step at which it was detected (1-based: the step that produced it).
    pub step: u64,
    /// Simulated time (s).
    pub time: f64,
    /// Stable id of the first bad particle found.
    pub particle: u32,
    /// What is wrong with it.
    pub what: String,
    /// The likely cause.
    pub cause: String,
}

/// Per-particle state in slot order, plus reorder scratch. See the module docs.
#[derive(Clone, Debug, Default)]
struct Particles {
    ids: Vec<u32>,
    x: Vec<Vec3A>,
    v: Vec<Vec3A>,
    density: Vec<Real>,
    pressure: Vec<Real>,
    /// `m / rho` per particle, the SPH volume used in every neighbour sum.
    volume: Vec<Real>,
    /// Accelerations of the force pass. Between steps it doubles as the scratch buffer of
    /// the reorder (its largest magnitude is kept in `Simulation::max_acceleration` for the
    /// adaptive time step), which saves 16 bytes per particle.
    acceleration: Vec<Vec3A>,
    /// Surface force density of a separate surface stage (N/m^3); empty for the colour
    /// field, which is fused into the force pass.
    surface_force: Vec<Vec3A>,
    /// 1 where the particle received a surface force in the last step.
    surface_flag: Vec<u8>,
    /// Neighbour lists recorded by the density pass, one per chunk of `CHUNK` slots.
    neighbours: Vec<ChunkNeighbours>,
    scratch_u32: Vec<u32>,
}

/// A snapshot of the particles, in id order, ready for writers and viewers.
#[derive(Clone, Debug, Default)]
pub struct Frame {
    /// Step number of the snapshot.
    pub step: u64,
    /// Simulated time (s).
    pub time: f64,
    /// Positions (m).
    pub positions: Vec<[f32; 3]>,
    /// Velocities (m/s).
    pub velocities: Vec<[f32; 3]>,
    /// Densities (kg/m^3).
    pub densities: Vec<f32>,
    /// Pressures (Pa).
    pub pressures: Vec<f32>,
}

/// A running simulation. Build one with [`crate::scene::Scene::build`] or
/// [`Simulation::new`].
#[derive(Clone, Debug)]
pub struct Simulation {
    /// Parameters; may be changed between steps.
    pub params: Params,
    /// The container; orientation and angular velocity may be changed between steps.
    pub container: CubeBox,
    gravity_mode: GravityMode,
    camera_up: Vec3A,
    particles: Particles,
    grid: Grid,
    step: u64,
    time: f64,
    timings: StageTimings,
    last_report: StepReport,
    dfsph: DfsphScratch,
    /// Colour-field normals of the pairwise surface methods (scratch of one step).
    surface_normals: Vec<Vec3A>,
    boundary: Option<Box<BoundaryParticles>>,
    /// Largest |a| of the last step (for the adaptive time step).
    max_acceleration: Real,
}

impl Simulation {
    /// A simulation of the given particles (positions and velocities).
    pub fn new(
        params: Params,
        container: CubeBox,
        gravity_mode: GravityMode,
        positions: Vec<Vec3A>,
        velocities: Vec<Vec3A>,
    ) -> Self {
        assert_eq!(positions.len(), velocities.len());
        let n = positions.len();
        let particles = Particles {
            ids: (0..n as u32).collect(),
            x: positions,
            v: velocities,
            density: vec![params.rest_density; n],
            pressure: vec![0.0; n],
            volume: vec![params.particle_mass / params.rest_density; n],
            acceleration: vec![Vec3A::ZERO; n],
            ..Default::default()
        };
        let mut sim = Self {
            params,
            container,
            gravity_mode,
            camera_up: Vec3A::Y,
            particles,
            grid: Grid::default(),
            step: 0,
            time: 0.0,
            timings: StageTimings::default(),
            last_report: StepReport::default(),
            dfsph: DfsphScratch::default(),
            surface_normals: Vec::new(),
            boundary: None,
            max_acceleration: 0.0,
        };
        // Densities and pressures of the initial state, so frame 0 carries real values.
        sim.sort_particles();
        sim.compute_densities();
        sim
    }

    /// Sets (or removes) the boundary particles of walls and obstacles
    /// ([`crate::boundary`]); recomputes the densities of the current state.
    pub fn set_boundary(&mut self, boundary: Option<BoundaryParticles>) {
        self.boundary = boundary.filter(|b| !b.is_empty()).map(Box::new);
        self.sort_particles();
        self.compute_densities();
    }

    /// The boundary particles, if any.
    pub fn boundary(&self) -> Option<&BoundaryParticles> {
        self.boundary.as_deref()
    }

    /// Whether DFSPH treats the box walls as half spaces of fluid: yes unless the walls
    /// are sampled with boundary particles.
    fn wall_half_spaces(&self) -> bool {
        self.boundary
            .as_ref()
            .is_none_or(|b| b.wall_particles() == 0)
    }

    /// Number of particles.
    pub fn len(&self) -> usize {
        self.particles.x.len()
    }

    /// Whether there are no particles.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Steps taken so far.
    pub fn step_count(&self) -> u64 {
        self.step
    }

    /// Simulated time (s).
    pub fn time(&self) -> f64 {
        self.time
    }

    /// Accumulated stage timings.
    pub fn timings(&self) -> StageTimings {
        self.timings
    }

    /// Clears the accumulated stage timings (for benchmarks after a warm-up).
    pub fn reset_timings(&mut self) {
        self.timings = StageTimings::default();
    }

    /// The report of the last step.
    pub fn last_report(&self) -> StepReport {
        self.last_report
    }

    /// Positions in slot order (changes every step).
    pub fn positions(&self) -> &[Vec3A] {
        &self.particles.x
    }

    /// Velocities in slot order.
    pub fn velocities(&self) -> &[Vec3A] {
        &self.particles.v
    }

    /// Densities in slot order (kg/m^3).
    pub fn densities(&self) -> &[Real] {
        &self.particles.density
    }

    /// Pressures in slot order (Pa).
    pub fn pressures(&self) -> &[Real] {
        &self.particles.pressure
    }

    /// 1 for the particles that received a surface force in the last step, slot order
    /// (colour field: `|n| > surface_threshold` and `surface_tension > 0`).
    pub fn surface_flags(&self) -> &[u8] {
        &self.particles.surface_flag
    }

    /// Neighbour lists of the last density pass.
    pub fn neighbour_lists(&self) -> NeighbourLists<'_> {
        NeighbourLists::new(&self.particles.neighbours)
    }

    /// Stable ids in slot order.
    pub fn ids(&self) -> &[u32] {
        &self.particles.ids
    }

    /// Current gravity mode.
    pub fn gravity_mode(&self) -> GravityMode {
        self.gravity_mode
    }

    /// Changes the gravity mode (takes effect at the next step).
    pub fn set_gravity_mode(&mut self, mode: GravityMode) {
        self.gravity_mode = mode;
    }

    /// Sets the camera's up vector, used by [`GravityMode::FollowCamera`]; call it before
    /// each frame. A zero or non-finite vector is ignored.
    pub fn set_camera_up(&mut self, up: Vec3A) {
        // Scaled by its largest component first: the squared length of a vector with
        // components near 1e20 (or 1e-20) overflows (underflows) in f32.
        let largest = up.abs().max_element();
        if up.is_finite() && largest > 0.0 {
            self.camera_up = (up / largest).normalize();
        }
    }

    /// The gravity vector the next step will use (m/s^2).
    pub fn gravity(&self) -> Vec3A {
        match self.gravity_mode {
            GravityMode::Fixed(g) => g,
            GravityMode::Off => Vec3A::ZERO,
            GravityMode::FollowCamera { magnitude } => -magnitude * self.camera_up,
        }
    }

    /// Total momentum (kg m/s), summed in f64 in slot order.
    pub fn momentum(&self) -> [f64; 3] {
        let m = self.params.particle_mass as f64;
        let mut p = [0.0f64; 3];
        for v in &self.particles.v {
            for k in 0..3 {
                p[k] += m * v[k] as f64;
            }
        }
        p
    }

    /// Centre of mass (m), in f64.
    pub fn center_of_mass(&self) -> [f64; 3] {
        let mut c = [0.0f64; 3];
        for x in &self.particles.x {
            for k in 0..3 {
                c[k] += x[k] as f64;
            }
        }
        let n = self.len().max(1) as f64;
        c.map(|v| v / n)
    }

    /// Number of particles outside the container's walls (the box planes, or the first layer
    /// of wall particles with particle walls); 0 unless something broke.
    pub fn particles_outside(&self) -> usize {
        let mut walls = self.container;
        walls.half_size += self.wall_offset();
        self.particles
            .x
            .iter()
            .filter(|&&x| !walls.contains(x))
            .count()
    }

    /// Where the walls are, outside the box planes (m): the first layer of wall particles
    /// with boundary-particle walls, else the planes themselves (0).
    fn wall_offset(&self) -> Real {
        self.boundary.as_ref().map_or(0.0, |b| b.wall_offset())
    }

    /// Average number of neighbours per particle (including itself) in the last density
    /// pass.
    pub fn average_neighbours(&self) -> f64 {
        let total: usize = self
            .particles
            .neighbours
            .iter()
            .map(|c| c.slots.len())
            .sum();
        total as f64 / self.len().max(1) as f64
    }

    /// Bytes of heap memory held by the particle arrays and the grid.
    pub fn heap_bytes(&self) -> usize {
        let p = &self.particles;
        4 * (p.ids.capacity()
            + p.density.capacity()
            + p.pressure.capacity()
            + p.volume.capacity()
            + p.scratch_u32.capacity())
            + p.surface_flag.capacity()
            + 16 * (p.surface_force.capacity()
                + p.x.capacity()
                + p.v.capacity()
                + p.acceleration.capacity())
            + self.grid.heap_bytes()
            + self.dfsph.heap_bytes()
            + self.boundary.as_ref().map_or(0, |b| b.heap_bytes())
            + 4 * p
                .neighbours
                .iter()
                .map(|c| {
                    c.slots.capacity()
                        + c.starts.capacity()
                        + c.boundary_slots.capacity()
                        + c.boundary_starts.capacity()
                })
                .sum::<usize>()
    }

    /// A snapshot in id order.
    pub fn frame(&self) -> Frame {
        let n = self.len();
        let p = &self.particles;
        let mut frame = Frame {
            step: self.step,
            time: self.time,
            positions: vec![[0.0; 3]; n],
            velocities: vec![[0.0; 3]; n],
            densities: vec![0.0; n],
            pressures: vec![0.0; n],
        };
        for slot in 0..n {
            let id = p.ids[slot] as usize;
            frame.positions[id] = p.x[slot].into();
            frame.velocities[id] = p.v[slot].into();
            frame.densities[id] = p.density[slot];
            frame.pressures[id] = p.pressure[slot];
        }
        frame
    }

    /// Advances the simulation by one time step — the algorithm box of Müller 2003:
    ///
    /// 1. neighbourhood: bin into the grid, counting sort, reorder;
    /// 2. density by summation and pressure from the equation of state;
    /// 3. forces: pressure, viscosity, colour-field surface tension, gravity;
    /// 4. symplectic Euler (v, then x), box walls, health checks.
    pub fn step(&mut self) -> Result<StepReport, BlowUp> {
        let t0 = Instant::now();
        self.sort_particles();
        let t1 = Instant::now();
        self.compute_densities();
        let divergence_solve =
            (self.params.pressure_solver == PressureSolver::Dfsph).then(|| self.solve_divergence());
        self.adapt_time_step();
        let t2 = Instant::now();
        self.compute_surface_forces();
        let t2s = Instant::now();
        self.compute_accelerations();
        let density_solve =
            (self.params.pressure_solver == PressureSolver::Dfsph).then(|| self.solve_density());
        let t3 = Instant::now();
        let result = self.integrate(density_solve, divergence_solve);
        let t4 = Instant::now();
        self.timings.grid_and_sort += (t1 - t0).as_secs_f64();
        self.timings.density += (t2 - t1).as_secs_f64();
        self.timings.surface_tension += (t2s - t2).as_secs_f64();
        self.timings.forces += (t3 - t2s).as_secs_f64();
        self.timings.integration += (t4 - t3).as_secs_f64();
        result
    }

    /// The adaptive time step, if enabled: the CFL bound ([`Params::cfl_time_step`]), the
    /// force bound $0.25\sqrt{h / a_{max}}$ (Monaghan 1992) with the current speeds and
    /// the last step's accelerations, and the viscous bound
    /// ([`Params::viscous_time_step`]), clamped to the configured range. DFSPH bounds the
    /// speed the step will reach, $|v + \Delta t\,a|$ with the last step's $a$ and
    /// $\Delta t$ (as BK17's implementation in SPlisHSPlasH does): a falling or impacting
    /// particle's speed grows within the step.
    fn adapt_time_step(&mut self) {
        if let Some(a) = self.params.adaptive_time_step {
            let p = &self.particles;
            let dt = match self.params.pressure_solver {
                PressureSolver::Dfsph => self.params.time_step,
                _ => 0.0,
            };
            let v_max = (&p.v, &p.acceleration)
                .into_par_iter()
                .with_min_len(4 * CHUNK)
                .map(|(v, a)| (*v + dt * *a).length())
                .reduce(|| 0.0, Real::max);
            let a_max = self.max_acceleration;
            let h = self.params.support_radius;
            let force_bound = if a_max > 0.0 {
                0.25 * (h / a_max).sqrt()
            } else {
                Real::INFINITY
            };
            let bound = self
                .params
                .cfl_time_step(v_max)
                .min(force_bound)
                .min(self.params.viscous_time_step());
            self.params.time_step = bound.clamp(a.min_time_step, a.max_time_step);
        }
    }

    fn dfsph_input(&self) -> DfsphInput<'_> {
        DfsphInput {
            x: &self.particles.x,
            density: &self.particles.density,
            neighbours: NeighbourLists::new(&self.particles.neighbours),
            mass: self.params.particle_mass,
            rest_density: self.params.rest_density,
            kernel: CubicSpline::new(self.params.support_radius),
            walls: self.container.frame(),
            wall_half_spaces: self.wall_half_spaces(),
            boundary: self.boundary.as_deref(),
        }
    }

    /// DFSPH: the factors $\alpha_i$ and the divergence solve on the current velocities.
    fn solve_divergence(&mut self) -> SolveReport {
        let mut scratch = std::mem::take(&mut self.dfsph);
        let mut v = std::mem::take(&mut self.particles.v);
        let input = self.dfsph_input();
        dfsph::compute_alpha(&input, &mut scratch);
        let dt = self.params.time_step;
        let report =
            dfsph::divergence_solve(&input, &self.params.iterative, dt, &mut v, &mut scratch);
        self.particles.v = v;
        self.dfsph = scratch;
        report
    }

    /// DFSPH: constant-density solve on $v^* = v + \Delta t\,a_{non-pressure}$; adds the
    /// resulting pressure acceleration to `acceleration` and sets $p_i = \rho_i \sum\kappa_i$.
    fn solve_density(&mut self) -> SolveReport {
        let dt = self.params.time_step;
        let mut scratch = std::mem::take(&mut self.dfsph);
        {
            let p = &self.particles;
            scratch.v_star.clear();
            scratch
                .v_star
                .extend(p.v.iter().zip(&p.acceleration).map(|(v, a)| *v + dt * *a));
        }
        let report = dfsph::density_solve(
            &self.dfsph_input(),
            &self.params.iterative,
            dt,
            &mut scratch,
        );
        let p = &mut self.particles;
        (&mut p.acceleration, &mut p.pressure, &p.v, &p.density)
            .into_par_iter()
            .zip(
                scratch
                    .v_star
                    .par_iter()
                    .zip(scratch.pressure_rho2.par_iter()),
            )
            .with_min_len(CHUNK)
            .for_each(|((a, pressure, v, rho), (v_star, q))| {
                *a = (*v_star - *v) / dt;
                *pressure = rho * rho * q;
            });
        self.dfsph = scratch;
        report
    }

    /// Stage 1 of [`Simulation::step`] (public for benchmarks): build the grid and gather
    /// every per-particle array into cell order.
    pub fn sort_particles(&mut self) {
        if let Some(b) = &mut self.boundary {
            b.update(&self.container);
        }
        self.grid
            .build(&self.particles.x, self.params.support_radius);
        let perm = self.grid.permutation();
        let p = &mut self.particles;
        // The accelerations are recomputed before they are read again.
        gather(&mut p.x, &mut p.acceleration, perm);
        gather(&mut p.v, &mut p.acceleration, perm);
        gather(&mut p.ids, &mut p.scratch_u32, perm);
        // The volumes are recomputed by the density pass; here they are scratch memory.
        self.dfsph.reorder(perm, &mut p.volume);
    }

    /// Stage 2 of [`Simulation::step`] (public for benchmarks; needs stage 1 first):
    /// $\rho_i = \sum_j m_j W_{poly6}(x_{ij})$ (eq. 3 with poly6), then
    /// $p_i = k(\rho_i - \rho_0)$ (eq. 12), and the volume $m / \rho_i$ for the sums below.
    pub fn compute_densities(&mut self) {
        let n = self.len();
        let wall_half_spaces = self.wall_half_spaces();
        let p = &mut self.particles;
        p.density.resize(n, 0.0);
        p.pressure.resize(n, 0.0);
        p.volume.resize(n, 0.0);
        let poly6 = Poly6::new(self.params.support_radius);
        let grid = &self.grid;
        let x = &p.x;
        let Params {
            particle_mass: m,
            rest_density: rho_0,
            stiffness: k,
            clamp_negative_pressure: clamp,
            ..
        } = self.params;
        let h = self.params.support_radius;
        let h2 = h * h;
        let norm = poly6.normalisation();
        let kernel = self.params.density_kernel;
        let cubic = CubicSpline::new(h);
        let (solver, c) = (self.params.pressure_solver, self.params.sound_speed);
        // DFSPH treats the walls as half spaces of fluid (see solver::dfsph).
        let walls = self.container.frame();
        let wall_range = if solver == PressureSolver::Dfsph && wall_half_spaces {
            self.params.support_radius
        } else {
            0.0
        };
        p.neighbours
            .resize_with(n.div_ceil(CHUNK), ChunkNeighbours::default);
        let boundary = self.boundary.as_deref();
        p.density
            .par_chunks_mut(CHUNK)
            .zip(p.neighbours.par_iter_mut())
            .enumerate()
            .for_each_init(CellBlock::default, |block, (c, (rho, lists))| {
                lists.starts.clear();
                // Keep the list storage close to what the last step needed: a Vec grown by
                // doubling would hold up to twice the neighbours (measured 352 B/particle of
                // heap at 100k particles instead of ~250). The first step reserves 40 per
                // particle (was 48: heap 280 -> 259 B/particle at 98k). A tighter shrink
                // (above 1.125 x the need instead of 1.5 x) cut the heap to 235 B but raised
                // the *peak* RSS from ~290 to ~302 B/particle: each shrink allocates the new
                // storage while the old is still held, and the allocator keeps both mapped.
                let previous = lists.slots.len();
                lists.slots.clear();
                let target = if previous > 0 {
                    previous + previous / 16 + 64
                } else {
                    rho.len() * 40
                };
                if lists.slots.capacity() > target + target / 2 {
                    lists.slots.shrink_to(target);
                }
                lists.slots.reserve_exact(target);
                lists.boundary_starts.clear();
                lists.boundary_slots.clear();
                for (k, rho_i) in rho.iter_mut().enumerate() {
                    let i = c * CHUNK + k;
                    lists.starts.push(lists.slots.len() as u32);
                    block.load(grid, x, grid.slot_bin(i));
                    // (m * norm) * sum as before the cubic spline came: the poly6 scenes stay
                    // bit-identical (m * (norm * sum) rounds differently, and the turning
                    // pour of tests/boundary.rs then needed one safety-net correction).
                    *rho_i = match kernel {
                        DensityKernel::Poly6 => {
                            m * norm * block.poly6_sum_and_neighbours(x[i], h2, &mut lists.slots)
                        }
                        DensityKernel::CubicSpline => {
                            m * cubic.normalisation()
                                * block.cubic_sum_and_neighbours(x[i], h, &mut lists.slots)
                        }
                    };
                    if let Some(b) = boundary {
                        // Akinci et al. 2012 eq. 6: rho_i += sum_k Psi_k W_ik.
                        lists
                            .boundary_starts
                            .push(lists.boundary_slots.len() as u32);
                        let volumes = b.volumes();
                        let mut sum = 0.0;
                        b.for_each_near(x[i], |kb, _, r2| {
                            sum += volumes[kb]
                                * match kernel {
                                    DensityKernel::Poly6 => poly6.value_r2(r2),
                                    DensityKernel::CubicSpline => cubic.value(r2.sqrt()),
                                };
                            lists.boundary_slots.push(kb as u32);
                        });
                        *rho_i += rho_0 * sum;
                    }
                    if wall_range > 0.0 {
                        // Overlapping half spaces at edges and corners by inclusion-exclusion
                        // with the product rule: fraction = 1 - prod(1 - Phi(d_k)).
                        let mut outside = 1.0;
                        walls.for_each_near_wall(x[i], wall_range, |d, _, _| {
                            outside *= 1.0 - kernel.half_space_integral(h, d)
                        });
                        *rho_i += rho_0 * (1.0 - outside);
                    }
                }
                lists.starts.push(lists.slots.len() as u32);
                if boundary.is_some() {
                    lists
                        .boundary_starts
                        .push(lists.boundary_slots.len() as u32);
                }
            });
        (&p.density, &mut p.pressure, &mut p.volume)
            .into_par_iter()
            .with_min_len(4 * CHUNK)
            .for_each(|(&rho_i, pressure, volume)| {
                let p_i = match solver {
                    PressureSolver::Muller2003 => equation_of_state(rho_i, rho_0, k),
                    PressureSolver::Wcsph => tait_pressure(rho_i, rho_0, c),
                    // Pressure comes from the density solve, after the other forces.
                    PressureSolver::Dfsph => 0.0,
                };
                *pressure = if clamp { p_i.max(0.0) } else { p_i };
                *volume = m / rho_i;
            });
    }

    /// Stage 3 of [`Simulation::step`] (public for benchmarks; needs stages 1-2 first):
    /// accelerations from pressure, viscosity, surface tension and gravity, in
    /// one pass over the neighbours.
    pub fn compute_accelerations(&mut self) {
        let n = self.len();
        let gravity = self.gravity();
        let p = &mut self.particles;
        p.acceleration.resize(n, Vec3A::ZERO);
        let ctx = ForceContext {
            poly6: Poly6::new(self.params.support_radius),
            spiky: Spiky::new(self.params.support_radius),
            viscosity_kernel: Viscosity::new(self.params.support_radius),
            params: self.params,
            gravity,
        };
        p.surface_flag.resize(n, 0);
        let separate_surface =
            self.params.surface_tension_method != SurfaceTensionMethod::ColorField;
        let (x, v, pressure, volume, density) = (&p.x, &p.v, &p.pressure, &p.volume, &p.density);
        let surface_force = &p.surface_force;
        let boundary = self.boundary.as_deref();
        p.acceleration
            .par_chunks_mut(CHUNK)
            .zip(p.surface_flag.par_chunks_mut(CHUNK))
            .zip(p.neighbours.par_iter())
            .enumerate()
            .for_each(|(c, ((acc, flags), lists))| {
                for (k, (a, flag)) in acc.iter_mut().zip(flags.iter_mut()).enumerate() {
                    let i = c * CHUNK + k;
                    let list = &lists.slots[lists.starts[k] as usize..lists.starts[k + 1] as usize];
                    if separate_surface {
                        *a = ctx.acceleration(i, list, x, v, pressure, volume, density, None)
                            + surface_force[i] / density[i];
                    } else {
                        *a = ctx.acceleration(i, list, x, v, pressure, volume, density, Some(flag));
                    }
                    if let Some(b) = boundary {
                        let near = &lists.boundary_slots[lists.boundary_starts[k] as usize
                            ..lists.boundary_starts[k + 1] as usize];
                        if !near.is_empty() {
                            *a += ctx.boundary_acceleration(
                                b,
                                near,
                                x[i],
                                v[i],
                                pressure[i],
                                density[i],
                            );
                        }
                    }
                }
            });
    }

    /// Stage 2b of [`Simulation::step`] (public for benchmarks): a separate surface
    /// tension method, if one is selected, fills the surface force density of every slot.
    pub fn compute_surface_forces(&mut self) {
        let n = self.len();
        let p = &mut self.particles;
        p.surface_flag.resize(n, 0);
        let method = self.params.surface_tension_method;
        if method == SurfaceTensionMethod::ColorField {
            p.surface_force = Vec::new();
            return;
        }
        p.surface_force.resize(n, Vec3A::ZERO);
        let input = SurfaceInput {
            positions: &p.x,
            densities: &p.density,
            volumes: &p.volume,
            neighbours: NeighbourLists::new(&p.neighbours),
            support_radius: self.params.support_radius,
            particle_mass: self.params.particle_mass,
            surface_tension: self.params.surface_tension,
            step: self.step,
            boundary: self.boundary.as_deref(),
        };
        let threshold = self.params.surface_threshold;
        let (force, flag) = (&mut p.surface_force, &mut p.surface_flag);
        match method {
            SurfaceTensionMethod::ColorField => unreachable!("fused into the force pass"),
            _ if self.params.surface_tension <= 0.0 => {
                force.fill(Vec3A::ZERO);
                flag.fill(0);
            }
            SurfaceTensionMethod::Zorilla2020 => {
                zorilla2020::compute_surface_forces(&input, &self.params.zorilla2020, force, flag)
            }
            SurfaceTensionMethod::Zorilla2020Conserving => {
                zorilla2020::compute_surface_forces(&input, &self.params.zorilla2020, force, flag);
                conserve::remove_net_force_per_body(input.neighbours, input.volumes, flag, force);
            }
            SurfaceTensionMethod::ColorFieldConserving => {
                conserve::color_field_forces(&input, threshold, force, flag);
                conserve::remove_net_force_per_body(input.neighbours, input.volumes, flag, force);
            }
            SurfaceTensionMethod::Akinci2013 => akinci2013::akinci2013(
                &input,
                &Akinci2013Params {
                    adhesion: self.params.adhesion,
                },
                self.params.rest_density,
                threshold,
                &mut self.surface_normals,
                force,
                flag,
            ),
        }
    }

    /// Stage 4: symplectic Euler $v \mathrel{+}= \Delta t\,a$, $x \mathrel{+}= \Delta t\,v$,
    /// then the box walls; also the health checks and diagnostics of the step.
    fn integrate(
        &mut self,
        density_solve: Option<SolveReport>,
        divergence_solve: Option<SolveReport>,
    ) -> Result<StepReport, BlowUp> {
        let dt = self.params.time_step;
        self.container.advance(dt);
        let frame: BoxFrame = self.container.frame().widened(self.wall_offset());
        let rho_0 = self.params.rest_density;
        let container = self.container;
        let boundary = self.boundary.as_deref().filter(|b| !b.solids().is_empty());
        // The safety net puts a leaked particle a tenth of a support radius outside.
        let margin = 0.1 * self.params.support_radius;
        let p = &mut self.particles;
        // Per particle: (speed, compression, first non-finite slot, safety-net corrections,
        // |a|, wall clamps).
        let (max_speed, max_density_error, bad, corrections, max_acceleration, clamped) =
            (&mut p.x, &mut p.v, &p.acceleration, &p.density)
                .into_par_iter()
                .enumerate()
                .with_min_len(CHUNK)
                .map(|(i, (x, v, a, rho))| {
                    let a_len = a.length();
                    *v += dt * *a;
                    *x += dt * *v;
                    let clamped = frame.collide(x, v);
                    let corrected = boundary.is_some_and(|b| b.push_out(&container, margin, x, v));
                    let finite = x.is_finite() && v.is_finite();
                    (
                        v.length(),
                        (*rho - rho_0).max(0.0) / rho_0,
                        if finite { usize::MAX } else { i },
                        corrected as usize,
                        a_len,
                        clamped as usize,
                    )
                })
                .reduce(
                    || (0.0, 0.0, usize::MAX, 0, 0.0, 0),
                    |a, b| {
                        (
                            a.0.max(b.0),
                            a.1.max(b.1),
                            a.2.min(b.2),
                            a.3 + b.3,
                            a.4.max(b.4),
                            a.5 + b.5,
                        )
                    },
                );
        self.max_acceleration = max_acceleration;
        self.step += 1;
        self.time += dt as f64;
        let cfl = self.params.cfl_time_step(max_speed);
        let density = &self.particles.density;
        let average_density_error = dfsph::deterministic_mean(density.len(), |i| {
            ((density[i] - rho_0).max(0.0) / rho_0) as f64
        }) as Real;
        let report = StepReport {
            max_speed,
            max_density_error,
            average_density_error,
            time_step: dt,
            density_solve,
            divergence_solve,
            cfl_exceeded: dt > cfl,
            cfl_time_step: cfl,
            boundary_corrections: corrections,
            wall_clamps: clamped,
        };
        self.last_report = report;
        self.check_health(bad, &report)?;
        Ok(report)
    }

    /// Stops on non-finite state or a particle that crosses more than a support radius in
    /// one step (the neighbour search and the kernels can no longer follow it).
    fn check_health(&self, bad: usize, report: &StepReport) -> Result<(), BlowUp> {
        let dt = self.params.time_step;
        let h = self.params.support_radius;
        let cause = |runaway: bool| {
            if report.cfl_exceeded || !report.max_speed.is_finite() {
                format!(
                    "the time step {dt:.3e} s is above the CFL bound {} = \
                     {:.3e} s (speed of sound c = {:.3} m/s); lower time_step, stiffness or sound_speed",
                    self.params.cfl_rule(),
                    self.params.cfl_time_step(if report.max_speed.is_finite() {
                        report.max_speed
                    } else {
                        0.0
                    }),
                    self.params.effective_sound_speed()
                )
            } else if runaway {
                "forces too strong for the time step (stiffness, surface_tension or a very \
                 small particle spacing); lower time_step"
                    .to_string()
            } else {
                "non-finite input or parameters".to_string()
            }
        };
        let p = &self.particles;
        if bad != usize::MAX {
            return Err(BlowUp {
                step: self.step,
                time: self.time,
                particle: p.ids[bad],
                what: format!("non-finite position {} or velocity {}", p.x[bad], p.v[bad]),
                cause: cause(false),
            });
        }
        if report.max_speed * dt > h {
            let slot = p.v.iter().position(|v| v.length() * dt > h).unwrap_or(0);
            return Err(BlowUp {
                step: self.step,
                time: self.time,
                particle: p.ids[slot],
                what: format!(
                    "speed {:.3} m/s, moving {:.3e} m per step, more than the support radius {h:.3e} m",
                    p.v[slot].length(),
                    p.v[slot].length() * dt
                ),
                cause: cause(true),
            });
        }
        Ok(())
    }
}

/// Default colour-field threshold: 5 / support_radius... expressed as a fraction of the
/// normal length at a flat free surface, which is about 1.6 / h for poly6 at 2 x spacing.
pub fn default_surface_threshold(support_radius: Real) -> Real {
    0.3 * 1.0 / support_radius
}

/// The equation of state of Müller 2003, eq. (12): $p = k(\rho - \rho_0)$.
#[inline(always)]
pub fn equation_of_state(rho: Real, rest_density: Real, stiffness: Real) -> Real {
    stiffness * (rho - rest_density)
}

/// The neighbourhood of one particle for the force sums.
struct Neighbourhood<'a> {
    x_i: Vec3A,
    v_i: Vec3A,
    p_i: Real,
    neighbours: &'a [u32],
    x: &'a [Vec3A],
    v: &'a [Vec3A],
    pressure: &'a [Real],
    volume: &'a [Real],
    rho_i: Real,
    density: &'a [Real],
}

/// Everything the per-particle force formula needs, built once per step.
struct ForceContext {
    poly6: Poly6,
    spiky: Spiky,
    viscosity_kernel: Viscosity,
    params: Params,
    gravity: Vec3A,
}

impl ForceContext {
    /// Acceleration of particle `i`:
    ///
    /// - pressure, eq. (10): $f^p_i = -\sum_j m_j \frac{p_i + p_j}{2\rho_j}\nabla W_{spiky}$;
    /// - viscosity, eq. (14): $f^v_i = \mu \sum_j m_j \frac{v_j - v_i}{\rho_j}\nabla^2 W_{visc}$;
    /// - colour field, eqs. (15)-(19): $n_i = \sum_j \frac{m_j}{\rho_j}\nabla W_{poly6}$,
    ///   $\kappa_i = -\nabla^2 C_i / |n_i|$, $f^s_i = \sigma \kappa_i n_i$ where
    ///   $|n_i| >$ threshold;
    /// - $a_i = (f^p_i + f^v_i + f^s_i)/\rho_i + g$.
    ///
    /// All terms use $m_j / \rho_j$ (the `volume` array), so one pass over the neighbours
    /// serves all three sums. The neighbour list recorded by the density pass is read
    /// `LANES` at a time, gathered into SIMD lanes and summed lane-wise.
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn acceleration(
        &self,
        i: usize,
        neighbours: &[u32],
        x: &[Vec3A],
        v: &[Vec3A],
        pressure: &[Real],
        volume: &[Real],
        density: &[Real],
        surface_flag: Option<&mut u8>,
    ) -> Vec3A {
        let x_i = x[i];
        let v_i = v[i];
        let p_i = pressure[i];
        let n = Neighbourhood {
            x_i,
            v_i,
            p_i,
            neighbours,
            x,
            v,
            pressure,
            volume,
            rho_i: density[i],
            density,
        };
        let with_tension = self.params.surface_tension > 0.0 && surface_flag.is_some();
        let tait = self.params.pressure_solver == PressureSolver::Wcsph;
        let poly6_viscosity = self.params.viscosity_kernel == ViscosityKernel::Poly6;
        let sums = match (with_tension, poly6_viscosity, tait) {
            (false, false, false) => self.lane_sums::<false, false, false>(&n),
            (true, false, false) => self.lane_sums::<true, false, false>(&n),
            (false, true, false) => self.lane_sums::<false, true, false>(&n),
            (true, true, false) => self.lane_sums::<true, true, false>(&n),
            (false, false, true) => self.lane_sums::<false, false, true>(&n),
            (true, false, true) => self.lane_sums::<true, false, true>(&n),
            (false, true, true) => self.lane_sums::<false, true, true>(&n),
            (true, true, true) => self.lane_sums::<true, true, true>(&n),
        };
        let f_pressure = Vec3A::new(sums[0], sums[1], sums[2]);
        let f_viscosity = Vec3A::new(sums[3], sums[4], sums[5]);
        let mut force = f_pressure + self.params.viscosity * f_viscosity;
        if let Some(flag) = surface_flag {
            *flag = 0;
            if with_tension {
                let normal = Vec3A::new(sums[6], sums[7], sums[8]);
                let f = surface_tension_force(
                    normal,
                    sums[9],
                    self.params.surface_tension,
                    self.params.surface_threshold,
                );
                *flag = (f != Vec3A::ZERO) as u8;
                force += f;
            }
        }
        force / density[i] + self.gravity
    }

    /// Acceleration from the boundary particles `near` of a fluid particle (Akinci et al.
    /// 2012): pressure $-\sum_k \Psi_k \frac{p_i}{\rho_i^2}\nabla W_{ik}$ (the gradient of
    /// the fluid's pressure force: spiky for the seed, poly6 for WCSPH) and friction
    /// $\frac{\mu_b}{\rho_i}\sum_k \frac{\Psi_k}{\rho_0}(v_k - v_i)\nabla^2 W_{ik}$. Sums in
    /// slot order of the boundary grid (deterministic).
    #[inline]
    fn boundary_acceleration(
        &self,
        b: &BoundaryParticles,
        near: &[u32],
        x_i: Vec3A,
        v_i: Vec3A,
        p_i: Real,
        rho_i: Real,
    ) -> Vec3A {
        let (xb, vb, volume) = (b.positions(), b.velocities(), b.volumes());
        let rho_0 = self.params.rest_density;
        let pressure_factor = -rho_0 * p_i / (rho_i * rho_i);
        let friction = self.params.boundary_viscosity / rho_i;
        let tait_form = self.params.pressure_solver == PressureSolver::Wcsph;
        let mut a = Vec3A::ZERO;
        for &k in near {
            let k = k as usize;
            let x_ik = x_i - xb[k];
            let r = x_ik.length();
            let vol = volume[k];
            let grad = if tait_form {
                self.poly6.gradient(x_ik, r * r)
            } else {
                self.spiky.gradient(x_ik, r)
            };
            a += (pressure_factor * vol) * grad;
            a += (friction * vol * self.viscosity_kernel.laplacian(r)) * (vb[k] - v_i);
        }
        a
    }

    /// The neighbour sums of [`ForceContext::acceleration`], lane-wise:
    /// `[f_p (3), sum V (v_j - v_i) lap W (3), n (3), lap C]`. Lanes are reduced in a fixed
    /// order, so the result does not depend on the thread count.
    #[inline(always)]
    fn lane_sums<const TENSION: bool, const POLY6_VISCOSITY: bool, const TAIT: bool>(
        &self,
        nb: &Neighbourhood,
    ) -> [Real; 10] {
        use wide::f32x4;
        let h = self.params.support_radius;
        let (hv, h2v) = (f32x4::splat(h), f32x4::splat(h * h));
        let zero = f32x4::ZERO;
        // The kernels' constant factors (spiky gradient, viscosity Laplacian, poly6
        // gradient, the seed's 1/2) multiply the finished sums, not every term: fewer
        // registers and multiplications in the loop (its 10 accumulators, the particle's
        // position and velocity and the constants did not fit in 16 SSE registers).
        let (three_h2, seven) = (f32x4::splat(3.0 * h * h), f32x4::splat(7.0));
        let r_min = f32x4::splat(1e-6 * h);
        let mut acc = [zero; 10];
        let (xi, yi, zi) = (
            f32x4::splat(nb.x_i.x),
            f32x4::splat(nb.x_i.y),
            f32x4::splat(nb.x_i.z),
        );
        let (vxi, vyi, vzi) = (
            f32x4::splat(nb.v_i.x),
            f32x4::splat(nb.v_i.y),
            f32x4::splat(nb.v_i.z),
        );
        let (p_i, rho_i) = (f32x4::splat(nb.p_i), f32x4::splat(nb.rho_i));
        let mass = f32x4::splat(self.params.particle_mass);
        let p_over_rho_i = f32x4::splat(nb.p_i / nb.rho_i);
        let lane = f32x4::from(std::array::from_fn::<Real, LANES, _>(|l| l as Real));
        // All per-particle arrays have the same length; cut to one length so that one bounds
        // check per neighbour index serves all the gathers.
        let len = nb.x.len();
        let (x, v, volume, pressure, density) = (
            &nb.x[..len],
            &nb.v[..len],
            &nb.volume[..len],
            &nb.pressure[..len],
            &nb.density[..len],
        );
        // One chunk of `LANES` neighbours `j`; `mask` zeroes the lanes past the end of a
        // last, partial chunk; it is the identity for whole chunks, whose loop so has no
        // per-lane `get` and no mask (callgrind at 98k particles: 629e6 -> 572e6 force-pass
        // instructions). A macro, not a closure: the closure, used twice, was not inlined
        // and its accumulators went through memory (827e6 instructions).
        macro_rules! chunk_sums {
            ($j:expr, $mask:expr) => {{
                let (j, mask): ([usize; LANES], _) = ($j, $mask);
                let [xj, yj, zj] = gather_lanes(x, &j);
                let [vxj, vyj, vzj] = gather_lanes(v, &j);
                let (dx, dy, dz) = (xi - xj, yi - yj, zi - zj);
                let (dvx, dvy, dvz) = (vxj - vxi, vyj - vyi, vzj - vzi);
                let vol = mask(gather_scalars(volume, &j));
                let p_j = gather_scalars(pressure, &j);
                let pv = if TAIT {
                    // m rho_i (p_i / rho_i^2 + p_j / rho_j^2): Becker & Teschner 2007 eq. (6),
                    // times rho_i because the sum is divided by rho_i afterwards.
                    let rho_j = gather_scalars(density, &j);
                    mask(mass * (p_over_rho_i + rho_i * p_j / (rho_j * rho_j)))
                } else {
                    (p_i + p_j) * vol
                };
                let r2 = dx * dx + dy * dy + dz * dz;
                let r = r2.sqrt();
                let d = (hv - r).fast_max(zero);
                // Seed: -(p_i + p_j)/2 V_j grad W_spiky = -pv * (-45/(pi h^6)) (h - r)^2 / r * x_ij;
                // the self term has x_ij = 0, so r is floored only to keep the product finite.
                // WCSPH: the gradient of poly6, the density kernel, so that the pressure force is
                // the gradient of the energy of the summed density: with the spiky gradient a
                // resting column at mu = 0.5 Pa s boiled at 3.2 m/s r.m.s. (energy pumped in by
                // the mismatch, growing with the sound speed); with poly6, 0.08 m/s.
                let q = (h2v - r2).fast_max(zero);
                let g_p = if TAIT {
                    pv * q * q
                } else {
                    pv * d * d / r.fast_max(r_min)
                };
                acc[0] += g_p * dx;
                acc[1] += g_p * dy;
                acc[2] += g_p * dz;
                let lap_v = if POLY6_VISCOSITY {
                    q * (three_h2 - seven * r2)
                } else {
                    d
                };
                let w_v = vol * lap_v;
                acc[3] += w_v * dvx;
                acc[4] += w_v * dvy;
                acc[5] += w_v * dvz;
                if TENSION {
                    let gq = vol * q;
                    let w_n = gq * q;
                    acc[6] += w_n * dx;
                    acc[7] += w_n * dy;
                    acc[8] += w_n * dz;
                    acc[9] += gq * (three_h2 - seven * r2);
                }
            }};
        }
        let whole = nb.neighbours.chunks_exact(LANES);
        let rest = whole.remainder();
        for chunk in whole {
            chunk_sums!(std::array::from_fn(|l| chunk[l] as usize), |w: f32x4| w);
        }
        if let Some(&first) = rest.first() {
            // Missing lanes repeat the first neighbour with zero weight (their pressure and
            // volume factors are masked to zero).
            let j = std::array::from_fn(|l| rest.get(l).copied().unwrap_or(first) as usize);
            let live = lane.simd_lt(f32x4::splat(rest.len() as Real));
            chunk_sums!(j, |w: f32x4| w & live);
        }
        let poly6_grad = self.poly6.gradient_norm();
        let pressure_factor = if TAIT {
            -poly6_grad
        } else {
            -0.5 * self.spiky.gradient_factor_norm()
        };
        let viscosity_factor = if POLY6_VISCOSITY {
            poly6_grad
        } else {
            self.viscosity_kernel.laplacian_norm()
        };
        let factors = [
            pressure_factor,
            pressure_factor,
            pressure_factor,
            viscosity_factor,
            viscosity_factor,
            viscosity_factor,
            poly6_grad,
            poly6_grad,
            poly6_grad,
            poly6_grad,
        ];
        let mut sums = [0.0; 10];
        for ((sum, lanes), factor) in sums.iter_mut().zip(acc).zip(factors) {
            *sum = factor * lanes.reduce_add();
        }
        sums
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn equation_of_state_is_linear_in_the_density_excess() {
        assert_eq!(equation_of_state(1010.0, 1000.0, 50.0), 500.0);
        assert_eq!(equation_of_state(990.0, 1000.0, 50.0), -500.0);
    }

    #[test]
    fn surface_force_follows_the_normal_and_the_threshold() {
        // n = (0, 30, 0) (1/m), lap C = -2000 (1/m^2), sigma = 0.5:
        // kappa = 2000 / 30, f = 0.5 * kappa * n = (0, 1000, 0).
        let f = surface_tension_force(Vec3A::new(0.0, 30.0, 0.0), -2000.0, 0.5, 10.0);
        assert!((f - Vec3A::new(0.0, 1000.0, 0.0)).length() < 1e-3, "{f}");
        assert_eq!(
            surface_tension_force(Vec3A::new(0.0, 5.0, 0.0), -2000.0, 0.5, 10.0),
            Vec3A::ZERO
        );
    }

    /// The neighbour sums of one particle computed term by term from `kernel.rs`, in f64:
    /// `[f_p (3), sum V (v_j - v_i) lap W (3), n (3), lap C]` as `lane_sums` defines them,
    /// and the sums of the terms' magnitudes (the scale of each sum's rounding).
    fn scalar_sums(
        ctx: &ForceContext,
        nb: &Neighbourhood,
        tait: bool,
        poly6_visc: bool,
    ) -> ([f64; 10], [f64; 10]) {
        let (mut out, mut magnitude) = ([0.0f64; 10], [0.0f64; 10]);
        let m = ctx.params.particle_mass;
        for &j in nb.neighbours {
            let j = j as usize;
            let x_ij = nb.x_i - nb.x[j];
            let r2 = x_ij.length_squared();
            let r = r2.sqrt();
            let vol = nb.volume[j];
            if r == 0.0 {
                // The particle itself: no pressure, viscosity or colour gradient, but its
                // own colour Laplacian (Müller 2003 sums over all j, itself included).
                let lap_c = vol * ctx.poly6.laplacian_r2(0.0);
                out[9] += lap_c as f64;
                magnitude[9] += lap_c.abs() as f64;
                continue;
            }
            let f_p = if tait {
                let (rho_i, rho_j) = (nb.rho_i, nb.density[j]);
                -ctx.poly6.gradient(x_ij, r2)
                    * (m * rho_i * (nb.p_i / (rho_i * rho_i) + nb.pressure[j] / (rho_j * rho_j)))
            } else {
                -0.5 * (nb.p_i + nb.pressure[j]) * vol * ctx.spiky.gradient(x_ij, r)
            };
            let lap_v = if poly6_visc {
                ctx.poly6.laplacian_r2(r2)
            } else {
                ctx.viscosity_kernel.laplacian(r)
            };
            let f_v = vol * lap_v * (nb.v[j] - nb.v_i);
            let n = vol * ctx.poly6.gradient(x_ij, r2);
            let lap_c = vol * ctx.poly6.laplacian_r2(r2);
            let terms = [
                f_p.x, f_p.y, f_p.z, f_v.x, f_v.y, f_v.z, n.x, n.y, n.z, lap_c,
            ];
            for k in 0..10 {
                out[k] += terms[k] as f64;
                magnitude[k] += terms[k].abs() as f64;
            }
        }
        (out, magnitude)
    }

    /// Every SIMD variant of the force pass (surface tension on/off, poly6 or Müller
    /// viscosity Laplacian, seed or Tait pressure) against [`scalar_sums`] on random
    /// neighbourhoods of 1 to 70 neighbours (whole and partial lane chunks, some beyond
    /// the support radius, the particle itself included). Tolerance: 1e-4 of the sum of
    /// the terms' magnitudes per component (f32 sums in another order).
    #[test]
    fn every_simd_force_variant_matches_the_scalar_kernels() {
        let h = 0.04;
        let mut next = crate::test_support::lcg(17);
        for case in 0..300 {
            let n = 1 + case % 70;
            let x: Vec<Vec3A> = (0..n)
                .map(|_| (Vec3A::new(next(), next(), next()) * 2.0 - 1.0) * (1.1 * h))
                .collect();
            let v: Vec<Vec3A> = (0..n)
                .map(|_| Vec3A::new(next(), next(), next()) * 2.0 - 1.0)
                .collect();
            let pressure: Vec<Real> = (0..n).map(|_| 2000.0 * next() - 500.0).collect();
            let density: Vec<Real> = (0..n).map(|_| 900.0 + 200.0 * next()).collect();
            let volume: Vec<Real> = density.iter().map(|rho| 0.008 / rho).collect();
            let neighbours: Vec<u32> = (0..n as u32).collect();
            let i = 0;
            let nb = Neighbourhood {
                x_i: x[i],
                v_i: v[i],
                p_i: pressure[i],
                neighbours: &neighbours,
                x: &x,
                v: &v,
                pressure: &pressure,
                volume: &volume,
                rho_i: density[i],
                density: &density,
            };
            let ctx = ForceContext {
                poly6: Poly6::new(h),
                spiky: Spiky::new(h),
                viscosity_kernel: Viscosity::new(h),
                params: Params {
                    support_radius: h,
                    particle_mass: 0.008,
                    ..Params::default()
                },
                gravity: Vec3A::ZERO,
            };
            for variant in 0..8 {
                let (tension, poly6_visc, tait) =
                    (variant & 1 == 1, variant & 2 == 2, variant & 4 == 4);
                let simd = match variant {
                    0 => ctx.lane_sums::<false, false, false>(&nb),
                    1 => ctx.lane_sums::<true, false, false>(&nb),
                    2 => ctx.lane_sums::<false, true, false>(&nb),
                    3 => ctx.lane_sums::<true, true, false>(&nb),
                    4 => ctx.lane_sums::<false, false, true>(&nb),
                    5 => ctx.lane_sums::<true, false, true>(&nb),
                    6 => ctx.lane_sums::<false, true, true>(&nb),
                    _ => ctx.lane_sums::<true, true, true>(&nb),
                };
                let (reference, magnitude) = scalar_sums(&ctx, &nb, tait, poly6_visc);
                let components = if tension { 10 } else { 6 };
                for k in 0..components {
                    let err = (simd[k] as f64 - reference[k]).abs();
                    assert!(
                        err <= 1e-4 * magnitude[k] + 1e-30,
                        "case {case} ({n} neighbours), variant tension={tension} \
                         poly6_viscosity={poly6_visc} tait={tait}, sum {k}: SIMD {} vs scalar {}",
                        simd[k],
                        reference[k]
                    );
                }
                if !tension {
                    assert_eq!(&simd[6..], &[0.0; 4], "no colour sums without tension");
                }
            }
        }
    }

    #[test]
    fn the_cfl_bound_uses_sound_speed_plus_flow_speed() {
        let p = Params {
            support_radius: 0.1,
            stiffness: 100.0,
            ..Params::default()
        };
        assert!((p.cfl_time_step(10.0) - 0.4 * 0.1 / 20.0).abs() < 1e-9);
    }

    #[test]
    fn the_viscous_bound_is_the_gershgorin_bound_of_the_discrete_laplacian() {
        // On a lattice, 1 / (nu sum_j V_j |lap W_ij|) is what the continuum integral gives,
        // to the lattice's accuracy.
        let (s, h) = (0.01f32, 0.02f32);
        let p = Params {
            support_radius: h,
            viscosity: 10.0,
            ..Params::default()
        };
        let visc = Viscosity::new(h);
        let mut sum = 0.0;
        for (a, b, c) in
            (-3..=3).flat_map(|a| (-3..=3).flat_map(move |b| (-3..=3).map(move |c| (a, b, c))))
        {
            let r = Vec3A::new(a as f32, b as f32, c as f32).length() * s;
            if r > 0.0 && r < h {
                sum += s * s * s * visc.laplacian(r);
            }
        }
        let lattice = 1.0 / (0.01 * sum);
        let bound = p.viscous_time_step();
        assert!((bound / lattice - 1.0).abs() < 0.2, "{bound} vs {lattice}");
        // 15 / h^2 for Müller's kernel.
        assert!((bound - h * h / (15.0 * 0.01)).abs() < 1e-3 * bound);
        let inviscid = Params {
            viscosity: 0.0,
            ..p
        };
        assert!(inviscid.viscous_time_step().is_infinite());
    }

    #[test]
    fn dfsph_bounds_the_step_by_a_share_of_the_particle_spacing() {
        let p = Params {
            support_radius: 0.1,
            particle_spacing: 0.05,
            pressure_solver: PressureSolver::Dfsph,
            ..Params::default()
        };
        // At the bound a particle at the largest speed moves 0.4 spacings.
        assert!((p.cfl_time_step(2.0) * 2.0 - 0.4 * 0.05).abs() < 1e-9);
        assert!(p.cfl_time_step(0.0).is_infinite());
    }
}
