//! The sub-step of the solvers whose pressure comes from an equation of state (the seed's
//! linear one and WCSPH's Tait equation): density and pressure in one pass, then every
//! force in one pass (the pressure force of [`crate::solver::PressureModel::force`]), then
//! symplectic Euler.

use super::{Stage, SubStep};
use crate::coupling::Coupling;
use crate::simulation::{BlowUp, Simulation, StepReport};

/// See the module docs.
#[derive(Clone, Copy, Debug)]
pub(in crate::simulation) struct StateEquation;

impl SubStep for StateEquation {
    fn advance(
        &mut self,
        sim: &mut Simulation,
        coupling: &mut dyn Coupling,
    ) -> Result<StepReport, BlowUp> {
        sim.timed(Stage::Density, Simulation::compute_densities);
        sim.timed(Stage::Integration, |s| s.adapt_time_step(false, coupling));
        sim.timed(Stage::SurfaceTension, Simulation::compute_surface_forces);
        sim.timed(Stage::Forces, Simulation::compute_accelerations);
        sim.timed(Stage::Integration, |s| s.integrate(None, None))
    }

    fn clone_box(&self) -> Box<dyn SubStep> {
        Box::new(*self)
    }
}
