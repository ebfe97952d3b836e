//! Pressure solvers. The neighbourhood, density and non-pressure force stages are shared
//! (see [`crate::simulation`]); a solver decides how pressure is obtained:
//!
//! - [`PressureSolver::Muller2003`]: the seed's equation of state `p = k (rho - rho_0)`
//!   with the symmetric-average force of Müller, Charypar & Gross 2003 (default);
//! - [`PressureSolver::Wcsph`]: Becker & Teschner, "Weakly compressible SPH for free
//!   surface flows", SCA 2007: Tait equation `p = B ((rho / rho_0)^7 - 1)`,
//!   `B = rho_0 c^2 / 7`, and the momentum-conserving force
//!   `a_i = -sum_j m (p_i / rho_i^2 + p_j / rho_j^2) grad W_ij`;
//! - [`PressureSolver::Dfsph`]: Bender & Koschier, "Divergence-Free Smoothed Particle
//!   Hydrodynamics", SCA 2015, and "Divergence-Free SPH for Incompressible and Viscous
//!   Fluids", IEEE TVCG 2017: a divergence solve and a constant-density solve per step
//!   ([`dfsph`]).

pub mod dfsph;

use crate::Real;

/// Which pressure solver a simulation uses.
#[derive(
    Clone, Copy, Debug, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize, ts_rs::TS,
)]
#[serde(rename_all = "snake_case")]
pub enum PressureSolver {
    /// The seed's linear equation of state (Müller et al. 2003).
    #[default]
    Muller2003,
    /// Weakly compressible SPH with the Tait equation (Becker & Teschner 2007).
    Wcsph,
    /// Divergence-free SPH (Bender & Koschier 2015/2017).
    Dfsph,
}

/// How a solver gets its pressure from the density pass.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum StateEquation {
    /// The seed's $p = k(\rho - \rho_0)$ with stiffness `k`.
    Linear,
    /// Tait's equation ([`tait_pressure`]).
    Tait,
    /// None: the pressure comes from a solve after the other forces (DFSPH).
    Solved,
}

/// The pressure force's discretisation in the force pass.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum PressureForce {
    /// Müller 2003's symmetric average with the spiky gradient.
    SymmetricSpiky,
    /// Becker & Teschner's $p_i/\rho_i^2 + p_j/\rho_j^2$ with the poly6 gradient.
    TaitPoly6,
    /// None: the solver applies the pressure itself (DFSPH's density solve), and the force
    /// pass skips the pressure sums.
    InSolver,
}

/// What the shared passes need to know about a pressure solver
/// ([`PressureSolver::model`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PressureModel {
    /// Where the density pass's pressure comes from.
    pub state_equation: StateEquation,
    /// The pressure force of the force pass (and of the boundary particles).
    pub force: PressureForce,
    /// Whether the solver runs DFSPH's divergence and density solves, with the box walls
    /// as half spaces of fluid unless they are boundary particles.
    pub divergence_free: bool,
}

impl PressureSolver {
    /// The one place each solver's choices for the shared passes are made.
    pub fn model(self) -> PressureModel {
        match self {
            Self::Muller2003 => PressureModel {
                state_equation: StateEquation::Linear,
                force: PressureForce::SymmetricSpiky,
                divergence_free: false,
            },
            Self::Wcsph => PressureModel {
                state_equation: StateEquation::Tait,
                force: PressureForce::TaitPoly6,
                divergence_free: false,
            },
            // The pressure acceleration comes from the density solve.
            Self::Dfsph => PressureModel {
                state_equation: StateEquation::Solved,
                force: PressureForce::InSolver,
                divergence_free: true,
            },
        }
    }
}

/// Tait equation of state, Becker & Teschner 2007 eq. (7) with gamma = 7:
/// $p = B((\rho/\rho_0)^7 - 1)$, $B = \rho_0 c^2 / 7$.
#[inline(always)]
pub fn tait_pressure(rho: Real, rest_density: Real, sound_speed: Real) -> Real {
    let b = rest_density * sound_speed * sound_speed / 7.0;
    let q = rho / rest_density;
    let q2 = q * q;
    let q4 = q2 * q2;
    b * (q4 * q2 * q - 1.0)
}

/// Parameters of the iterative solver (DFSPH).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IterativeParams {
    /// Stop the density solve when the average compression is below this fraction of the
    /// rest density. Default 1e-3 (0.1 %).
    pub density_tolerance: Real,
    /// Stop the divergence solve when the average compression rate times the time step is
    /// below this fraction of the rest density. Default 1e-3 (0.1 % per step).
    pub divergence_tolerance: Real,
    /// Iterations at least. Default 2.
    pub min_iterations: u32,
    /// Iterations at most (non-convergence is reported, not an error). Default 100.
    pub max_iterations: u32,
}

impl Default for IterativeParams {
    fn default() -> Self {
        Self {
            density_tolerance: 1e-3,
            divergence_tolerance: 1e-3,
            min_iterations: 2,
            max_iterations: 100,
        }
    }
}

/// Adaptive time step: `dt = cfl_number * h / (c + v_max)` clamped to `[min, max]`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AdaptiveTimeStep {
    /// Courant number. Default 0.4.
    pub cfl_number: Real,
    /// Smallest time step (s). Default 1e-6.
    pub min_time_step: Real,
    /// Largest time step (s). Default 5e-3.
    pub max_time_step: Real,
}

impl Default for AdaptiveTimeStep {
    fn default() -> Self {
        Self {
            cfl_number: 0.4,
            min_time_step: 1e-6,
            max_time_step: 5e-3,
        }
    }
}

/// What an iterative solve reached in one step.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SolveReport {
    /// Iterations run.
    pub iterations: u32,
    /// Average relative density error (or divergence error) at the end.
    pub error: Real,
    /// Whether the tolerance was reached within `max_iterations`.
    pub converged: bool,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tait_is_zero_at_rest_and_matches_the_sound_speed() {
        assert_eq!(tait_pressure(1000.0, 1000.0, 20.0), 0.0);
        // dp/drho at rest = B * 7 / rho_0 = c^2.
        let c = 20.0;
        let d = 1e-2;
        let slope = (tait_pressure(1000.0 + d, 1000.0, c) - tait_pressure(1000.0 - d, 1000.0, c))
            / (2.0 * d);
        assert!((slope - c * c).abs() < 1e-2 * c * c, "{slope}");
    }
}
