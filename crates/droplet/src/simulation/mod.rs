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
use crate::boundary::{BoundaryParticles, WallModel};
use crate::container::CubeBox;
use crate::grid::{Grid, gather};
use crate::setup::{BuildError, Setup};
pub use crate::surface::surface_tension_force;
use crate::surface::{ChosenSurfaceMethod, SurfaceInput, SurfaceModel, SurfaceSettings};
use glam::Vec3A;
use std::time::Instant;

use crate::neighbours::ChunkNeighbours;
pub use crate::neighbours::NeighbourLists;

mod density;
mod forces;
mod step;
mod substep;

use substep::ChosenSolver;
pub use substep::MAX_CARRIED_WIDTH;

pub use crate::params::{GravityMode, Params, ViscosityKernel, default_surface_threshold};
pub use crate::report::{BlowUp, Frame, StageTimings, StepReport};
pub use forces::equation_of_state;

/// The id bit that marks a *ghost*: a copy of a particle another process owns, stepped with
/// the others so that the owned particles near a cut see all their neighbours
/// ([`Simulation::replace_particles`]). A step leaves ghosts out of its report (speeds,
/// compression, wall clamps, corrections), of the health checks and of the largest
/// acceleration that the next adaptive step reads ([`Simulation::max_acceleration`]), and
/// [`Simulation::frame`] skips them (their ids are out of range); their results are
/// discarded by whoever sent them. `average_density_error` still averages over every slot.
/// No particle of one process has it: ids stay below `2^31`.
pub const GHOST_ID_FLAG: u32 = 1 << 31;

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
    /// The pressure solver's sub-step, chosen from `params.pressure_solver` (chosen again
    /// at the start of a step after the parameter changed).
    solver: ChosenSolver,
    /// The surface-tension method, chosen from `params.surface_tension_method` (chosen
    /// again at the start of a step after the parameter changed).
    surface: ChosenSurfaceMethod,
    boundary: Option<Box<BoundaryParticles>>,
    /// Largest |a| of the last step (for the adaptive time step).
    max_acceleration: Real,
}

impl Simulation {
    /// The CPU engine for `setup` (front ends build it through [`crate::backend`]).
    pub fn from_setup(setup: Setup) -> Result<Self, BuildError> {
        let mut sim = Self::new(
            setup.params,
            setup.container,
            setup.gravity,
            setup.positions,
            setup.velocities,
        )?;
        if let Some(b) = setup.boundary {
            sim.set_boundary(Some(BoundaryParticles::new(
                &setup.container,
                b.walls,
                b.solids,
                b.sampling,
            )));
        }
        Ok(sim)
    }

    /// A simulation of the given particles (positions and velocities), without boundary
    /// particles (see [`Simulation::set_boundary`]).
    pub fn new(
        params: Params,
        container: CubeBox,
        gravity_mode: GravityMode,
        positions: Vec<Vec3A>,
        velocities: Vec<Vec3A>,
    ) -> Result<Self, BuildError> {
        if positions.len() != velocities.len() {
            return Err(BuildError::InvalidSetup(format!(
                "{} positions but {} velocities",
                positions.len(),
                velocities.len()
            )));
        }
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
            solver: ChosenSolver::new(params.pressure_solver),
            surface: ChosenSurfaceMethod::new(params.surface_tension_method),
            boundary: None,
            max_acceleration: 0.0,
        };
        // Densities and pressures of the initial state, so frame 0 carries real values.
        sim.sort_particles();
        sim.compute_densities();
        Ok(sim)
    }

    /// Sets (or removes) the boundary particles of walls and obstacles
    /// ([`crate::boundary`]); recomputes the densities of the current state.
    pub fn set_boundary(&mut self, boundary: Option<BoundaryParticles>) {
        self.boundary = boundary.filter(|b| !b.is_empty()).map(Box::new);
        self.sort_particles();
        self.compute_densities();
    }

    /// How the box walls are modelled.
    pub fn wall_model(&self) -> WallModel {
        if self.wall_half_spaces() {
            WallModel::Planes
        } else {
            WallModel::Particles
        }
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

    /// Accelerations of the last force pass (m/s^2), slot order (tests only: between
    /// steps the array is the reorder's scratch).
    #[cfg(test)]
    pub(crate) fn accelerations(&self) -> &[Vec3A] {
        &self.particles.acceleration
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

    /// The grid of the last step's neighbour search (its slot ranges match the slot order
    /// of [`Simulation::positions`] until the next step).
    pub fn grid(&self) -> &Grid {
        &self.grid
    }

    /// Stable ids in slot order.
    pub fn ids(&self) -> &[u32] {
        &self.particles.ids
    }

    /// Replaces the fluid positions (m), given in slot order (the order of
    /// [`Simulation::positions`]), for front ends that drive or seed the state. The
    /// densities and pressures are recomputed for the new positions, as at construction,
    /// which re-sorts the particles: read [`Simulation::positions`] and
    /// [`Simulation::ids`] again afterwards. Refused without a change if the count is not
    /// [`Simulation::len`] or a position is not finite.
    pub fn set_positions(&mut self, positions: &[Vec3A]) -> Result<(), BuildError> {
        self.check_replacement("positions", positions)?;
        self.particles.x.copy_from_slice(positions);
        self.sort_particles();
        self.compute_densities();
        Ok(())
    }

    /// Replaces the fluid velocities (m/s), given in slot order (the order of
    /// [`Simulation::velocities`]). Refused without a change if the count is not
    /// [`Simulation::len`] or a velocity is not finite.
    pub fn set_velocities(&mut self, velocities: &[Vec3A]) -> Result<(), BuildError> {
        self.check_replacement("velocities", velocities)?;
        self.particles.v.copy_from_slice(velocities);
        Ok(())
    }

    /// Replaces the whole fluid particle set with `ids`, `positions` (m) and `velocities`
    /// (m/s), one entry each per particle; for a process that steps its share of a
    /// decomposed domain plus copies of its neighbours' particles (ids with
    /// [`GHOST_ID_FLAG`]). Ids must be distinct; those without the flag are what
    /// [`Simulation::frame`] writes, when they are below the new count. Densities and
    /// pressures are the rest state until the next step or
    /// [`Simulation::recompute_densities`]. `carried` is what the pressure solver carries
    /// from one step to the next ([`Simulation::carried_state`]: DFSPH's warm-start
    /// pressures), [`Simulation::carried_width`] values per particle in the order of `ids`
    /// (empty for the state-equation solvers). Refused without a change for arrays of
    /// different lengths and for non-finite values.
    pub fn replace_particles(
        &mut self,
        ids: Vec<u32>,
        positions: Vec<Vec3A>,
        velocities: Vec<Vec3A>,
        carried: Vec<Real>,
    ) -> Result<(), BuildError> {
        if ids.len() != positions.len() || ids.len() != velocities.len() {
            return Err(BuildError::InvalidSetup(format!(
                "{} ids, {} positions and {} velocities",
                ids.len(),
                positions.len(),
                velocities.len()
            )));
        }
        let width = self.carried_width();
        if carried.len() != width * ids.len() {
            return Err(BuildError::InvalidSetup(format!(
                "the {} solver carries {width} values per particle between steps: {} given \
                 for {} particles",
                format!("{:?}", self.params.pressure_solver).to_lowercase(),
                carried.len(),
                ids.len()
            )));
        }
        let bad = |values: &[Vec3A]| values.iter().position(|v| !v.is_finite());
        for (what, values) in [("positions", &positions), ("velocities", &velocities)] {
            if let Some(k) = bad(values) {
                return Err(BuildError::InvalidSetup(format!(
                    "{what}: entry {k} (particle id {}) is not finite: {}",
                    ids[k], values[k]
                )));
            }
        }
        if self.solver.solver != self.params.pressure_solver {
            self.solver = ChosenSolver::new(self.params.pressure_solver);
        }
        self.solver.step.set_carried(&carried);
        let n = ids.len();
        let (rho_0, m) = (self.params.rest_density, self.params.particle_mass);
        let p = &mut self.particles;
        p.ids = ids;
        p.x = positions;
        p.v = velocities;
        p.density.clear();
        p.density.resize(n, rho_0);
        p.pressure.clear();
        p.pressure.resize(n, 0.0);
        p.volume.clear();
        p.volume.resize(n, m / rho_0);
        p.acceleration.clear();
        p.acceleration.resize(n, Vec3A::ZERO);
        p.surface_flag.clear();
        p.surface_flag.resize(n, 0);
        Ok(())
    }

    /// Sorts the particles and computes the densities and pressures of the current state,
    /// as at construction (after [`Simulation::replace_particles`], for frames of the
    /// initial state).
    pub fn recompute_densities(&mut self) {
        self.sort_particles();
        self.compute_densities();
    }

    /// Values per particle that the pressure solver carries from one step to the next
    /// (DFSPH: its two warm-start pressures; the state-equation solvers: none).
    pub fn carried_width(&self) -> usize {
        ChosenSolver::carried_width(self.params.pressure_solver)
    }

    /// What the pressure solver carries from one step to the next, slot order,
    /// [`Simulation::carried_width`] values per slot (for [`Simulation::replace_particles`]);
    /// zeros (a cold start) for a solver chosen since the last step.
    pub fn carried_state(&self) -> Vec<Real> {
        let mut out = Vec::new();
        if self.solver.solver == self.params.pressure_solver {
            self.solver.step.carried(self.len(), &mut out);
        } else {
            out.resize(self.carried_width() * self.len(), 0.0);
        }
        out
    }

    /// Largest acceleration |a| of the last step over the particles that are not ghosts
    /// (m/s^2): the force bound of the next adaptive step reads it.
    pub fn max_acceleration(&self) -> Real {
        self.max_acceleration
    }

    /// The checks of [`Simulation::set_positions`] and [`Simulation::set_velocities`].
    fn check_replacement(&self, what: &str, values: &[Vec3A]) -> Result<(), BuildError> {
        if values.len() != self.len() {
            return Err(BuildError::InvalidSetup(format!(
                "{} {what} given for {} particles",
                values.len(),
                self.len()
            )));
        }
        if let Some(slot) = values.iter().position(|v| !v.is_finite()) {
            return Err(BuildError::InvalidSetup(format!(
                "{what}: slot {slot} (particle id {}) is not finite: {}",
                self.particles.ids[slot], values[slot]
            )));
        }
        Ok(())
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
            + self.solver.step.heap_bytes()
            + match &self.surface.model {
                SurfaceModel::Stage(stage) => stage.heap_bytes(),
                SurfaceModel::FusedPairwise(pass) => pass.heap_bytes(),
                SurfaceModel::Fused => 0,
            }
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
        let p = &self.particles;
        Frame::in_id_order(self.step, self.time, &p.ids[..self.len()], |k| {
            (p.x[k].into(), p.v[k].into(), p.density[k], p.pressure[k])
        })
    }

    /// Advances the simulation by one time step. The neighbourhood (bin into the grid,
    /// counting sort, reorder) is shared; the pressure solver's sub-step does the rest
    /// (`simulation/substep/`). For the seed's method that is the algorithm box of
    /// Müller 2003: density by summation and pressure from the equation of state; forces
    /// (pressure, viscosity, surface tension, gravity); symplectic Euler (v, then x), box
    /// walls, health checks.
    pub fn step(&mut self) -> Result<StepReport, BlowUp> {
        self.step_coupled(&mut crate::coupling::Alone)
    }

    /// [`Simulation::step`] as one process of a decomposed run: `coupling` supplies the
    /// ghosts' values within the step and the global reductions ([`crate::coupling`]).
    /// With [`crate::coupling::Alone`] it is [`Simulation::step`].
    pub fn step_coupled(
        &mut self,
        coupling: &mut dyn crate::coupling::Coupling,
    ) -> Result<StepReport, BlowUp> {
        if self.solver.solver != self.params.pressure_solver {
            self.solver = ChosenSolver::new(self.params.pressure_solver);
        }
        let t0 = Instant::now();
        self.sort_particles();
        self.timings.grid_and_sort += t0.elapsed().as_secs_f64();
        coupling.begin(&self.particles.ids);
        // The sub-step borrows the simulation, so it is moved out while it runs (a
        // state-equation step, which holds nothing and allocates nothing, stands in).
        let mut solver = std::mem::replace(&mut self.solver.step, substep::placeholder());
        let result = solver.advance(self, coupling);
        self.solver.step = solver;
        result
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
        self.solver.step.reorder(perm, &mut p.volume);
    }

    /// Stage 2b of [`Simulation::step`] (public for benchmarks): a surface-tension method
    /// that runs as a stage of its own fills the surface force density of every slot.
    pub fn compute_surface_forces(&mut self) {
        if self.surface.method != self.params.surface_tension_method {
            self.surface = ChosenSurfaceMethod::new(self.params.surface_tension_method);
        }
        let n = self.len();
        // Out of `self` while the input borrows it, then back.
        let mut model = std::mem::replace(&mut self.surface.model, SurfaceModel::Fused);
        let mut force = std::mem::take(&mut self.particles.surface_force);
        let mut flag = std::mem::take(&mut self.particles.surface_flag);
        flag.resize(n, 0);
        let sigma = self.params.surface_tension;
        let input = self.surface_input();
        match &mut model {
            SurfaceModel::Stage(stage) => {
                force.resize(n, Vec3A::ZERO);
                if sigma <= 0.0 {
                    force.fill(Vec3A::ZERO);
                    flag.fill(0);
                } else {
                    let settings = SurfaceSettings {
                        threshold: self.params.surface_threshold,
                        rest_density: self.params.rest_density,
                        adhesion: self.params.adhesion,
                        zorilla2020: &self.params.zorilla2020,
                    };
                    stage.compute(&input, &settings, &mut force, &mut flag);
                }
            }
            // The normals (and the adhesion, into the surface force) for the force pass.
            SurfaceModel::FusedPairwise(pass) if sigma > 0.0 => pass.prepare(
                &input,
                &crate::surface::akinci2013::Akinci2013Params {
                    adhesion: self.params.adhesion,
                },
                self.params.rest_density,
                &mut force,
            ),
            // Fused into the force pass, or off.
            SurfaceModel::FusedPairwise(_) | SurfaceModel::Fused => force.clear(),
        }
        self.surface.model = model;
        self.particles.surface_force = force;
        self.particles.surface_flag = flag;
    }

    /// What a surface-tension method reads of the current state ([`SurfaceInput`]): valid
    /// after the density pass (positions, densities, volumes and neighbour lists of the
    /// same slots), as [`Simulation::compute_surface_forces`] and the tools that re-run a
    /// method on a state use it.
    pub fn surface_input(&self) -> SurfaceInput<'_> {
        let p = &self.particles;
        SurfaceInput {
            positions: &p.x,
            densities: &p.density,
            volumes: &p.volume,
            neighbours: NeighbourLists::new(&p.neighbours),
            support_radius: self.params.support_radius,
            particle_mass: self.params.particle_mass,
            surface_tension: self.params.surface_tension,
            step: self.step,
            ids: &p.ids[..p.x.len()],
            boundary: self.boundary.as_deref(),
            grid: Some(&self.grid),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 6 x 6 x 6 block of resting particles in the middle of a 1 m box.
    fn block() -> Simulation {
        let s = 0.02;
        let x: Vec<Vec3A> = (0..216)
            .map(|k| Vec3A::new((k % 6) as f32, (k / 6 % 6) as f32, (k / 36) as f32) * s)
            .collect();
        let v = vec![Vec3A::ZERO; x.len()];
        Simulation::new(
            Params::default(),
            CubeBox::new(Vec3A::ZERO, 0.5),
            GravityMode::Off,
            x,
            v,
        )
        .unwrap()
    }

    /// Positions set in slot order land on the right particles (frames are by id), and
    /// the densities are those of the new state: a translated block has the same ones.
    #[test]
    fn set_positions_takes_slot_order_and_recomputes_densities() {
        let mut sim = block();
        let before = sim.frame();
        let shift = Vec3A::new(0.1, -0.2, 0.05);
        let moved: Vec<Vec3A> = sim.positions().iter().map(|&x| x + shift).collect();
        sim.set_positions(&moved).unwrap();
        let after = sim.frame();
        for id in 0..sim.len() {
            let expected = Vec3A::from(before.positions[id]) + shift;
            assert!((Vec3A::from(after.positions[id]) - expected).length() < 1e-6);
            let (a, b) = (after.densities[id], before.densities[id]);
            assert!((a - b).abs() < 1e-3 * b, "id {id}: {a} vs {b}");
        }
        // Squeezed to half the spacing, the block is denser than before.
        let squeezed: Vec<Vec3A> = sim.positions().iter().map(|&x| 0.5 * x).collect();
        sim.set_positions(&squeezed).unwrap();
        let max = |f: &Frame| f.densities.iter().copied().fold(0.0, Real::max);
        assert!(max(&sim.frame()) > 2.0 * max(&before));
    }

    #[test]
    fn set_velocities_takes_slot_order() {
        let mut sim = block();
        let v: Vec<Vec3A> = sim
            .ids()
            .iter()
            .map(|&id| Vec3A::new(id as f32, 0.0, -1.0))
            .collect();
        sim.set_velocities(&v).unwrap();
        let frame = sim.frame();
        for (id, v) in frame.velocities.iter().enumerate() {
            assert_eq!(*v, [id as f32, 0.0, -1.0]);
        }
    }

    /// The block of [`block`] plus a second, compressed block moving at 5 m/s 0.3 m away,
    /// its ids flagged as ghosts if `flag`.
    fn with_far_block(sim: &mut Simulation, flag: bool) {
        let (ids, x, v) = (
            sim.ids().to_vec(),
            sim.positions().to_vec(),
            sim.velocities(),
        );
        let mut all_ids = ids.clone();
        let mut all_x = x.clone();
        let mut all_v = v.to_vec();
        let n = ids.len() as u32;
        for k in 0..ids.len() {
            let id = n + ids[k];
            all_ids.push(if flag { id | GHOST_ID_FLAG } else { id });
            all_x.push(0.7 * x[k] + Vec3A::new(0.3, 0.0, 0.0));
            all_v.push(Vec3A::new(5.0, 0.0, 0.0));
        }
        sim.replace_particles(all_ids, all_x, all_v, Vec::new())
            .unwrap();
    }

    /// Ghosts are stepped but left out of the report and of the next adaptive step's
    /// largest acceleration; the same particles unflagged dominate both.
    #[test]
    fn ghosts_are_left_out_of_the_step_report() {
        let mut alone = block();
        let report = alone.step().unwrap();
        let mut ghosted = block();
        with_far_block(&mut ghosted, true);
        let with_ghosts = ghosted.step().unwrap();
        assert_eq!(ghosted.len(), 2 * alone.len());
        let close = |a: Real, b: Real| (a - b).abs() <= 1e-5 * a.abs().max(1.0);
        assert!(
            close(with_ghosts.max_speed, report.max_speed),
            "{with_ghosts:?}"
        );
        assert!(close(
            with_ghosts.max_density_error,
            report.max_density_error
        ));
        assert!(close(ghosted.max_acceleration(), alone.max_acceleration()));
        let mut unflagged = block();
        with_far_block(&mut unflagged, false);
        let counted = unflagged.step().unwrap();
        assert!(counted.max_speed > 4.9, "{counted:?}");
        assert!(counted.max_density_error > report.max_density_error + 0.5);
        assert!(unflagged.max_acceleration() > 10.0 * alone.max_acceleration().max(1e-3));
    }

    /// The adaptive step bounds the speeds and accelerations that the coupling reports for
    /// all processes, not only this one's.
    #[test]
    fn the_couplings_maxima_set_the_adaptive_time_step() {
        struct FastElsewhere;
        impl crate::coupling::Coupling for FastElsewhere {
            fn max(&mut self, [v, a]: [Real; 2]) -> [Real; 2] {
                [v.max(8.0), a]
            }
        }
        let mut alone = block();
        alone.params.adaptive_time_step = Some(Default::default());
        let mut coupled = alone.clone();
        let dt_alone = alone.step().unwrap().time_step;
        let dt_coupled = coupled.step_coupled(&mut FastElsewhere).unwrap().time_step;
        let cfl = coupled.params.cfl_time_step(8.0);
        assert!(
            dt_coupled <= cfl && dt_coupled < dt_alone,
            "{dt_coupled} {dt_alone} {cfl}"
        );
    }

    /// Replacing a DFSPH simulation's particles by themselves, with the solver's carried
    /// state, steps on to the same bits; without that state (a cold start) the solves take
    /// other iterations. Mismatched arrays are refused.
    #[test]
    fn replaced_particles_carry_the_solvers_state() {
        let mut a = crate::test_support::prepared(
            "version = 1\n[simulation]\nparticle_spacing = 0.02\ntime_step = 5e-4\n\
             [solver]\npressure = \"dfsph\"\n[[fluid]]\nshape = \"box\"\n\
             min = [-0.1, -0.25, -0.1]\nmax = [0.1, -0.05, 0.1]\n",
        );
        for _ in 0..5 {
            a.step().unwrap();
        }
        assert_eq!(a.carried_width(), 2);
        let replaced = |sim: &Simulation, carried: Vec<Real>| {
            let mut b = sim.clone();
            let (ids, x, v) = (
                sim.ids().to_vec(),
                sim.positions().to_vec(),
                sim.velocities(),
            );
            b.replace_particles(ids, x, v.to_vec(), carried).unwrap();
            b
        };
        let state = a.carried_state();
        assert!(state.iter().any(|&q| q > 0.0));
        let mut b = replaced(&a, state.clone());
        let mut cold = replaced(&a, vec![0.0; state.len()]);
        let (ra, rb, rc) = (a.step().unwrap(), b.step().unwrap(), cold.step().unwrap());
        assert_eq!(ra, rb);
        assert_eq!(a.positions(), b.positions());
        assert_ne!(ra.density_solve, rc.density_solve);
        assert_ne!(a.pressures(), cold.pressures());
        let (ids, x) = (a.ids().to_vec(), a.positions().to_vec());
        let v = vec![Vec3A::ZERO; x.len()];
        let e = a
            .replace_particles(ids.clone(), x.clone(), vec![Vec3A::ZERO; 3], state.clone())
            .unwrap_err();
        assert!(e.to_string().contains("velocities"), "{e}");
        let e = a.replace_particles(ids, x, v, Vec::new()).unwrap_err();
        assert!(
            e.to_string().contains("dfsph solver carries 2 values"),
            "{e}"
        );
    }

    /// A wrong count or a non-finite value is refused, and nothing changes.
    #[test]
    fn bad_replacements_are_refused_without_a_change() {
        let mut sim = block();
        let before = sim.frame();
        let short = vec![Vec3A::ZERO; sim.len() - 1];
        let e = sim.set_positions(&short).unwrap_err();
        assert_eq!(
            e.to_string(),
            "invalid setup: 215 positions given for 216 particles"
        );
        let mut nan = sim.velocities().to_vec();
        nan[7].y = f32::NAN;
        let e = sim.set_velocities(&nan).unwrap_err();
        let id = sim.ids()[7];
        assert!(
            e.to_string()
                .contains(&format!("slot 7 (particle id {id}) is not finite")),
            "{e}"
        );
        let mut inf = sim.positions().to_vec();
        inf[0].x = f32::INFINITY;
        assert!(sim.set_positions(&inf).is_err());
        let after = sim.frame();
        assert_eq!(after.positions, before.positions);
        assert_eq!(after.velocities, before.velocities);
    }
}
