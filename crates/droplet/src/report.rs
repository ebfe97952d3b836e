//! What a step reports, how a step fails, stage timings, and frames.

use crate::Real;
use crate::solver::SolveReport;

/// Time spent in each stage, accumulated over steps (seconds).
#[derive(Clone, Copy, Debug, Default, serde::Serialize)]
pub struct StageTimings {
    /// Grid build, counting sort and reordering of the particle arrays.
    pub grid_and_sort: f64,
    /// Density summation and equation of state.
    pub density: f64,
    /// Pressure, viscosity, surface tension and gravity (for DFSPH without pressure).
    pub forces: f64,
    /// DFSPH's factors, divergence solve and constant-density solve (zero for the
    /// equation-of-state solvers, whose pressure is in `density` and `forces`).
    pub pressure_solve: f64,
    /// A separate surface tension stage (zero for the colour field, which is fused
    /// into `forces`).
    pub surface_tension: f64,
    /// The adaptive time step, symplectic Euler, box collisions and health checks.
    pub integration: f64,
}

impl StageTimings {
    /// Sum of all stages (s).
    pub fn total(&self) -> f64 {
        self.grid_and_sort
            + self.density
            + self.forces
            + self.pressure_solve
            + self.surface_tension
            + self.integration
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

impl BlowUp {
    /// Particle `particle`'s new position `x` or velocity `v` is not finite (every
    /// backend's wording).
    pub fn non_finite(
        (step, time): (u64, f64),
        particle: u32,
        x: glam::Vec3A,
        v: glam::Vec3A,
        cause: String,
    ) -> Self {
        Self {
            step,
            time,
            particle,
            what: format!("non-finite position {x} or velocity {v}"),
            cause,
        }
    }

    /// Particle `particle` moved at `speed` (m/s) farther in one step `dt` than the support
    /// radius `h`: the neighbour search and the kernels can no longer follow it.
    pub fn runaway(
        (step, time): (u64, f64),
        particle: u32,
        speed: Real,
        (dt, h): (Real, Real),
        cause: String,
    ) -> Self {
        Self {
            step,
            time,
            particle,
            what: format!(
                "speed {speed:.3} m/s, moving {:.3e} m per step, more than the support radius \
                 {h:.3e} m",
                speed * dt
            ),
            cause,
        }
    }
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

impl Frame {
    /// A frame of `ids.len()` particles in id order from a backend's slot order: `slot(k)`
    /// gives slot `k`'s position, velocity, density and pressure, and `ids[k]` its id. Ids
    /// outside `0..ids.len()` are skipped (their entries stay zero). Every backend's
    /// `frame()` uses it.
    pub fn in_id_order(
        step: u64,
        time: f64,
        ids: &[u32],
        slot: impl Fn(usize) -> ([f32; 3], [f32; 3], f32, f32),
    ) -> Self {
        let n = ids.len();
        let mut frame = Frame {
            step,
            time,
            positions: vec![[0.0; 3]; n],
            velocities: vec![[0.0; 3]; n],
            densities: vec![0.0; n],
            pressures: vec![0.0; n],
        };
        for (k, &id) in ids.iter().enumerate() {
            let id = id as usize;
            if id < n {
                let (x, v, rho, p) = slot(k);
                frame.positions[id] = x;
                frame.velocities[id] = v;
                frame.densities[id] = rho;
                frame.pressures[id] = p;
            }
        }
        frame
    }
}
