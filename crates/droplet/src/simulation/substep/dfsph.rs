//! DFSPH's sub-step (Bender & Koschier 2017, Algorithm 1 in the order of SPlisHSPlasH's
//! implementation): densities and the factors $\alpha_i$, the divergence solve on the
//! current velocities, the non-pressure forces, the time step, the constant-density solve
//! on $v^* = v + \Delta t\,a_{non-pressure}$, symplectic Euler. The solves themselves are
//! in [`crate::solver::dfsph`]; this file feeds them the engine's arrays.

use super::{Stage, SubStep};
use crate::Real;
use crate::coupling::Coupling;
use crate::kernel::CubicSpline;
use crate::neighbours::{CHUNK, NeighbourLists};
use crate::simulation::{BlowUp, Simulation, StepReport};
use crate::solver::SolveReport;
use crate::solver::dfsph::{self, DfsphInput, DfsphScratch};
use rayon::prelude::*;

/// See the module docs. Keeps the solves' warm-start pressures between steps.
#[derive(Clone, Debug, Default)]
pub(in crate::simulation) struct Dfsph {
    scratch: DfsphScratch,
}

/// Values per particle carried between steps: the warm-start pressures of the density and
/// the divergence solve.
pub(super) const CARRIED_WIDTH: usize = 2;

impl SubStep for Dfsph {
    fn advance(
        &mut self,
        sim: &mut Simulation,
        coupling: &mut dyn Coupling,
    ) -> Result<StepReport, BlowUp> {
        sim.timed(Stage::Density, Simulation::compute_densities);
        // The divergence solve runs on the last step's time step.
        let divergence_dt = sim.params.time_step;
        let divergence = sim.timed(Stage::PressureSolve, |s| {
            solve_divergence(s, &mut self.scratch, coupling)
        });
        sim.timed(Stage::SurfaceTension, Simulation::compute_surface_forces);
        sim.timed(Stage::Forces, Simulation::compute_accelerations);
        // BK17 bound the speed the step reaches, |v + dt a| with this step's non-pressure
        // acceleration (as SPlisHSPlasH orders it). Before, this ran ahead of the force
        // pass, where the acceleration array held the counting sort's scratch (the last
        // step's velocities in the old order), so the bound read |v + dt v_old|.
        sim.timed(Stage::Integration, |s| s.adapt_time_step(true, coupling));
        let density = sim.timed(Stage::PressureSolve, |s| {
            solve_density(s, &mut self.scratch, divergence_dt, coupling)
        });
        sim.timed(Stage::Integration, |s| {
            s.integrate(Some(density), Some(divergence))
        })
    }

    fn reorder(&mut self, perm: &[u32], scratch: &mut Vec<Real>) {
        self.scratch.reorder(perm, scratch);
    }

    fn carried(&self, n: usize, out: &mut Vec<Real>) {
        let (q, q_v) = (&self.scratch.pressure_rho2, &self.scratch.pressure_rho2_v);
        for i in 0..n {
            out.push(q.get(i).copied().unwrap_or(0.0));
            out.push(q_v.get(i).copied().unwrap_or(0.0));
        }
    }

    fn set_carried(&mut self, values: &[Real]) {
        let s = &mut self.scratch;
        s.pressure_rho2.clear();
        s.pressure_rho2_v.clear();
        for pair in values.chunks_exact(CARRIED_WIDTH) {
            s.pressure_rho2.push(pair[0]);
            s.pressure_rho2_v.push(pair[1]);
        }
    }

    fn heap_bytes(&self) -> usize {
        self.scratch.heap_bytes()
    }

    fn clone_box(&self) -> Box<dyn SubStep> {
        Box::new(self.clone())
    }
}

fn input(sim: &Simulation) -> DfsphInput<'_> {
    DfsphInput {
        x: &sim.particles.x,
        density: &sim.particles.density,
        neighbours: NeighbourLists::new(&sim.particles.neighbours),
        mass: sim.params.particle_mass,
        rest_density: sim.params.rest_density,
        kernel: CubicSpline::new(sim.params.support_radius),
        walls: sim.container.frame(),
        wall_half_spaces: sim.wall_half_spaces(),
        boundary: sim.boundary.as_deref(),
    }
}

/// The factors $\alpha_i$ and the divergence solve on the current velocities.
fn solve_divergence(
    sim: &mut Simulation,
    scratch: &mut DfsphScratch,
    coupling: &mut dyn Coupling,
) -> SolveReport {
    let mut v = std::mem::take(&mut sim.particles.v);
    let input = input(sim);
    dfsph::compute_alpha_and_rate(&input, Some(&v), scratch);
    let dt = sim.params.time_step;
    let params = &sim.params.iterative;
    let report = dfsph::divergence_solve(&input, params, dt, &mut v, scratch, coupling);
    sim.particles.v = v;
    report
}

/// The constant-density solve on $v^* = v + \Delta t\,a_{non-pressure}$; replaces
/// `acceleration` by the total one and sets the step's pressure
/// $p_i = \rho_i^2 (q_i + q^v_i\,\Delta t_v / \Delta t)$: both solves' pressures, the
/// divergence solve's ($q^v$, applied over its time step $\Delta t_v$, the last step's)
/// as the pressure that gives the same impulse over this step. Their accelerations are
/// linear in $q$, so this is the one pressure whose acceleration is the step's whole
/// pressure acceleration. (In a resting column the divergence solve's share is small: the
/// fitted interior slope of one frame moved from 0.9721 to 0.9720 $\rho_0 g$ with it; it
/// counts where that solve carries load, at impacts.) A ghost's $v^*$ is its owner's
/// (`coupling`): its own force pass misses the neighbours beyond the halo.
fn solve_density(
    sim: &mut Simulation,
    scratch: &mut DfsphScratch,
    divergence_dt: Real,
    coupling: &mut dyn Coupling,
) -> SolveReport {
    let dt = sim.params.time_step;
    let divergence_share = divergence_dt / dt;
    {
        let p = &sim.particles;
        scratch.v_star.clear();
        scratch
            .v_star
            .extend(p.v.iter().zip(&p.acceleration).map(|(v, a)| *v + dt * *a));
    }
    coupling.refresh_vectors(&mut scratch.v_star);
    let params = &sim.params.iterative;
    let report = dfsph::density_solve(&input(sim), params, dt, scratch, coupling);
    let p = &mut sim.particles;
    (&mut p.acceleration, &mut p.pressure, &p.v, &p.density)
        .into_par_iter()
        .zip(
            scratch.v_star.par_iter().zip(
                scratch
                    .pressure_rho2
                    .par_iter()
                    .zip(scratch.pressure_rho2_v.par_iter()),
            ),
        )
        .with_min_len(CHUNK)
        .for_each(|((a, pressure, v, rho), (v_star, (q, q_v)))| {
            *a = (*v_star - *v) / dt;
            *pressure = rho * rho * (q + divergence_share * q_v);
        });
    report
}
