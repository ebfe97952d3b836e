//! Each pressure solver's part of a step on the CPU engine. After the neighbourhood
//! ([`Simulation::sort_particles`]) the solver owns the rest of the step: when densities
//! are summed, when the non-pressure forces are added, how pressure acts, and the
//! integration. A solver that predicts positions (PBF) or iterates on pressure (IISPH)
//! adds a file here and a line in [`ChosenSolver::new`]; the shared passes stay as they are.
//!
//! - [`state_equation`]: the seed's equation of state and WCSPH: pressure from the
//!   density pass, one force pass, symplectic Euler;
//! - [`dfsph`]: the divergence solve, the non-pressure forces, the constant-density solve
//!   (Bender & Koschier 2017, the math in [`crate::solver::dfsph`]).

use super::{BlowUp, Simulation, StageTimings, StepReport};
use crate::Real;
use crate::coupling::Coupling;
use crate::solver::PressureSolver;
use std::time::Instant;

mod dfsph;
mod state_equation;

/// A pressure solver's sub-step (see the module docs).
pub(super) trait SubStep: Send + Sync + std::fmt::Debug {
    /// Advances `sim`, whose particles are sorted and whose neighbourhood is built, to the
    /// end of the step; `coupling` ties the step to the other processes of a decomposed
    /// run ([`crate::coupling`]).
    fn advance(
        &mut self,
        sim: &mut Simulation,
        coupling: &mut dyn Coupling,
    ) -> Result<StepReport, BlowUp>;

    /// Reorders per-particle state the solver keeps between steps (`perm[new] = old`);
    /// `scratch` is free memory.
    fn reorder(&mut self, _perm: &[u32], _scratch: &mut Vec<Real>) {}

    /// Appends the per-particle state kept between steps for slots `0..n`,
    /// [`ChosenSolver::carried_width`] values per slot (none by default).
    fn carried(&self, _n: usize, _out: &mut Vec<Real>) {}

    /// Replaces the per-particle state kept between steps (the layout of
    /// [`SubStep::carried`]) for a new particle set.
    fn set_carried(&mut self, _values: &[Real]) {}

    /// Heap memory held between steps (bytes).
    fn heap_bytes(&self) -> usize {
        0
    }

    /// A copy, state included (a cloned simulation steps to the same bits).
    fn clone_box(&self) -> Box<dyn SubStep>;
}

/// What stands in for a sub-step while it runs (it holds and allocates nothing).
pub(super) fn placeholder() -> Box<dyn SubStep> {
    Box::new(state_equation::StateEquation)
}

/// The sub-step of the simulation's pressure solver.
#[derive(Debug)]
pub(super) struct ChosenSolver {
    /// The solver.
    pub solver: PressureSolver,
    /// Its sub-step.
    pub step: Box<dyn SubStep>,
}

impl ChosenSolver {
    /// The one place a solver's sub-step is chosen.
    pub fn new(solver: PressureSolver) -> Self {
        let step: Box<dyn SubStep> = match solver {
            PressureSolver::Muller2003 | PressureSolver::Wcsph => {
                Box::new(state_equation::StateEquation)
            }
            PressureSolver::Dfsph => Box::<dfsph::Dfsph>::default(),
        };
        Self { solver, step }
    }

    /// Values per particle that `solver`'s sub-step carries between steps
    /// ([`SubStep::carried`]); at most [`MAX_CARRIED_WIDTH`].
    pub fn carried_width(solver: PressureSolver) -> usize {
        match solver {
            PressureSolver::Muller2003 | PressureSolver::Wcsph => 0,
            PressureSolver::Dfsph => dfsph::CARRIED_WIDTH,
        }
    }
}

impl Clone for ChosenSolver {
    fn clone(&self) -> Self {
        Self {
            solver: self.solver,
            step: self.step.clone_box(),
        }
    }
}

/// The most values per particle any solver carries between steps (DFSPH's two warm-start
/// pressures), for fixed-size records such as a decomposed run's migrating particles.
pub const MAX_CARRIED_WIDTH: usize = dfsph::CARRIED_WIDTH;

/// The stages that [`StageTimings`] bills.
#[derive(Clone, Copy, Debug)]
pub(super) enum Stage {
    Density,
    PressureSolve,
    SurfaceTension,
    Forces,
    Integration,
}

impl Simulation {
    /// Runs `f` and bills its wall time to `stage`.
    pub(super) fn timed<T>(&mut self, stage: Stage, f: impl FnOnce(&mut Self) -> T) -> T {
        let t0 = Instant::now();
        let out = f(self);
        let dt = t0.elapsed().as_secs_f64();
        let t: &mut StageTimings = &mut self.timings;
        *match stage {
            Stage::Density => &mut t.density,
            Stage::PressureSolve => &mut t.pressure_solve,
            Stage::SurfaceTension => &mut t.surface_tension,
            Stage::Forces => &mut t.forces,
            Stage::Integration => &mut t.integration,
        } += dt;
        out
    }
}

#[cfg(test)]
mod tests {
    use crate::solver::PressureSolver;
    use crate::test_support::prepared;

    const COLUMN: &str = "version = 1\n[simulation]\nparticle_spacing = 0.02\ntime_step = 5e-4\n\
        [solver]\npressure = \"dfsph\"\n[[fluid]]\nshape = \"box\"\n\
        min = [-0.1, -0.25, -0.1]\nmax = [0.1, -0.05, 0.1]\n";

    #[test]
    fn no_solver_carries_more_than_the_maximum() {
        for solver in [
            PressureSolver::Muller2003,
            PressureSolver::Wcsph,
            PressureSolver::Dfsph,
        ] {
            assert!(super::ChosenSolver::carried_width(solver) <= super::MAX_CARRIED_WIDTH);
        }
    }

    #[test]
    fn a_cloned_dfsph_simulation_steps_to_the_same_bits() {
        // The clone carries the solver's warm-start pressures: without them its solves
        // start from zero and take other iterations.
        let mut a = prepared(COLUMN);
        for _ in 0..5 {
            a.step().unwrap();
        }
        let mut b = a.clone();
        for _ in 0..5 {
            let (ra, rb) = (a.step().unwrap(), b.step().unwrap());
            assert_eq!(ra, rb);
        }
        assert_eq!(a.positions(), b.positions());
    }

    #[test]
    fn the_solve_is_billed_to_its_own_stage_and_a_changed_solver_is_chosen_again() {
        let mut sim = prepared(COLUMN);
        sim.step().unwrap();
        assert!(sim.timings().pressure_solve > 0.0);
        assert!(sim.last_report().density_solve.is_some());
        sim.params.pressure_solver = PressureSolver::Muller2003;
        sim.reset_timings();
        let r = sim.step().unwrap();
        assert!(r.density_solve.is_none() && r.divergence_solve.is_none());
        assert_eq!(sim.timings().pressure_solve, 0.0);
        assert!(sim.timings().forces > 0.0);
    }
}
