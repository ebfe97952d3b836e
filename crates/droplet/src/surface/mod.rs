//! Surface tension methods other than the seed's colour field (which is fused into the
//! force pass of [`crate::simulation`]).
//!
//! A method here runs as its own stage after the density pass: it reads the particle
//! state and the neighbour lists through [`SurfaceInput`] and writes a surface force
//! *density* (N/m^3, divided by the density in the force pass) and a surface flag per
//! slot.

pub mod akinci2013;
pub mod classifier;
pub mod conserve;
pub mod ground_truth;
pub mod halton;
pub mod zorilla2020;

use crate::Real;
use glam::Vec3A;

/// Which surface tension method a simulation uses.
#[derive(
    Clone, Copy, Debug, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize, ts_rs::TS,
)]
#[serde(rename_all = "snake_case")]
pub enum SurfaceTensionMethod {
    /// The seed's colour field (Müller et al. 2003) as the paper writes it: $\sigma\kappa n$
    /// on every particle whose colour-field normal is longer than `surface_threshold`. It
    /// does not conserve momentum: a free blob drifts (docs/surface-tension.md).
    ColorField,
    /// Zorilla et al. 2020: linear classification of surface particles, Monte Carlo
    /// curvature on the classified surface particles only.
    Zorilla2020,
    /// The seed's colour field, each body's net surface force removed
    /// ([`conserve::remove_net_force_per_body`]): conserves momentum.
    ColorFieldConserving,
    /// Zorilla et al. 2020 with each body's net surface force removed: conserves momentum.
    Zorilla2020Conserving,
    /// Akinci et al. 2013: pairwise cohesion and curvature, with optional adhesion to
    /// boundary particles; conserves momentum ([`akinci2013`]). Default.
    #[default]
    Akinci2013,
}

/// Read-only view of the state a surface method needs, all in slot order.
pub struct SurfaceInput<'a> {
    /// Positions (m).
    pub positions: &'a [Vec3A],
    /// Densities (kg/m^3).
    pub densities: &'a [Real],
    /// `m / rho` per particle (m^3).
    pub volumes: &'a [Real],
    /// Neighbour lists of the last density pass.
    pub neighbours: crate::neighbours::NeighbourLists<'a>,
    /// Kernel support radius (m).
    pub support_radius: Real,
    /// Particle mass (kg).
    pub particle_mass: Real,
    /// Surface tension coefficient (N/m).
    pub surface_tension: Real,
    /// Step number (seeds the deterministic sampling).
    pub step: u64,
    /// Boundary particles (for adhesion), their lists per fluid particle in `neighbours`.
    pub boundary: Option<&'a crate::boundary::BoundaryParticles>,
}

/// Offsets `x_j - x_i` of the neighbours of slot `i` (itself excluded) closer than `reach`,
/// in list order: what the coverage tests of the ground truth and of the Monte Carlo
/// method sample against.
pub fn neighbour_offsets<'a>(
    lists: crate::neighbours::NeighbourLists<'a>,
    positions: &'a [Vec3A],
    i: usize,
    reach: Real,
) -> impl Iterator<Item = Vec3A> + 'a {
    let x_i = positions[i];
    let reach2 = reach * reach;
    lists
        .others(i)
        .map(move |j| positions[j] - x_i)
        .filter(move |o| o.length_squared() < reach2)
}

/// Colour-field surface force density, Müller 2003 eq. (19):
/// $f^s = -\sigma \nabla^2 C \frac{n}{|n|}$, i.e. $\sigma \kappa n$ with
/// $\kappa = -\nabla^2 C / |n|$, applied only where $|n| >$ `threshold`.
#[inline(always)]
pub fn surface_tension_force(
    normal: Vec3A,
    lap_color: Real,
    sigma: Real,
    threshold: Real,
) -> Vec3A {
    let len = normal.length();
    if len > threshold && len > 0.0 {
        normal * (-sigma * lap_color / len)
    } else {
        Vec3A::ZERO
    }
}
