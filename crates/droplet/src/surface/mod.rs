//! Surface tension methods. [`SurfaceTensionMethod::model`] chooses, with one exhaustive
//! match, how the engine runs a method ([`SurfaceModel`]):
//!
//! - as a [`SurfaceStage`], its own stage after the density pass: it reads the particle
//!   state and the neighbour lists through [`SurfaceInput`] and writes a surface force
//!   *density* (N/m^3, divided by the density in the force pass) and a surface flag per
//!   slot (akinci2013, zorilla2020, the conserving variants);
//! - fused into the force pass as a [`crate::block::PairTerm`]: the seed's colour field
//!   ([`color_field`]), whose sums share the force pass's loop over the neighbours;
//! - a pass of its own before the force pass for what the pair sums read of the
//!   neighbours, then a [`crate::block::PairTerm`] of the force pass: akinci2013 (its
//!   normals, then cohesion and curvature).
//!
//! Adding a method: docs/adding-a-method.md.

pub mod akinci2013;
pub mod classifier;
pub mod color_field;
pub mod conserve;
#[cfg(test)]
mod example_method;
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
    /// A test-only method (`example_method.rs`): shows, and tests, what adding a method
    /// takes (docs/adding-a-method.md).
    #[cfg(test)]
    ExamplePairwise,
}

impl SurfaceTensionMethod {
    /// Every method a user can choose.
    pub const ALL: [Self; 5] = [
        Self::Akinci2013,
        Self::ColorField,
        Self::ColorFieldConserving,
        Self::Zorilla2020,
        Self::Zorilla2020Conserving,
    ];
}

impl SurfaceTensionMethod {
    /// How the engine runs this method: the one place a method is chosen.
    pub fn model(self) -> SurfaceModel {
        match self {
            Self::ColorField => SurfaceModel::Fused,
            Self::ColorFieldConserving => {
                SurfaceModel::Stage(Box::new(conserve::ConservingColorField))
            }
            Self::Zorilla2020 => SurfaceModel::Stage(Box::new(zorilla2020::Zorilla2020Stage {
                conserving: false,
                ..Default::default()
            })),
            Self::Zorilla2020Conserving => {
                SurfaceModel::Stage(Box::new(zorilla2020::Zorilla2020Stage {
                    conserving: true,
                    ..Default::default()
                }))
            }
            Self::Akinci2013 => SurfaceModel::FusedPairwise(akinci2013::Akinci2013Pass::default()),
            #[cfg(test)]
            Self::ExamplePairwise => SurfaceModel::Stage(Box::new(example_method::ExamplePairwise)),
        }
    }
}

/// How the engine runs a surface-tension method ([`SurfaceTensionMethod::model`]).
#[derive(Debug)]
pub enum SurfaceModel {
    /// The seed's colour field, summed inside the force pass
    /// ([`color_field::ColorFieldTerm`]).
    Fused,
    /// akinci2013: its normals in a pass of their own, its pair terms summed inside the
    /// force pass ([`akinci2013::AkinciTerm`]).
    FusedPairwise(akinci2013::Akinci2013Pass),
    /// A stage of its own before the force pass.
    Stage(Box<dyn SurfaceStage>),
}

/// The surface-tension method a simulation runs, chosen from its
/// [`SurfaceTensionMethod`].
#[derive(Debug)]
pub struct ChosenSurfaceMethod {
    /// The method.
    pub method: SurfaceTensionMethod,
    /// How it runs.
    pub model: SurfaceModel,
}

impl ChosenSurfaceMethod {
    /// Chooses `method` ([`SurfaceTensionMethod::model`]).
    pub fn new(method: SurfaceTensionMethod) -> Self {
        Self {
            method,
            model: method.model(),
        }
    }
}

impl Clone for ChosenSurfaceMethod {
    /// A stage is cloned with what it keeps between steps (zorilla2020's estimates), so
    /// that a clone steps to the same bits; the fused methods are chosen afresh.
    fn clone(&self) -> Self {
        match &self.model {
            SurfaceModel::Stage(stage) => Self {
                method: self.method,
                model: SurfaceModel::Stage(stage.boxed_clone()),
            },
            _ => Self::new(self.method),
        }
    }
}

/// A surface-tension method that runs as its own stage: fills a surface force density
/// (N/m^3) and a flag (1 where the force acts) for every slot. Implementations keep their
/// scratch memory between steps, and may keep results keyed by particle id.
pub trait SurfaceStage: Send + Sync + std::fmt::Debug {
    /// A copy with everything the stage keeps between steps.
    fn boxed_clone(&self) -> Box<dyn SurfaceStage>;

    /// Computes `force` and `flag` (both of the input's length) for the current state.
    fn compute(
        &mut self,
        input: &SurfaceInput,
        settings: &SurfaceSettings,
        force: &mut [Vec3A],
        flag: &mut [u8],
    );

    /// Heap memory held between steps (bytes).
    fn heap_bytes(&self) -> usize {
        0
    }
}

/// The surface-tension parameters a stage reads each step (from the simulation's `Params`,
/// which the user may change between steps).
#[derive(Clone, Copy, Debug)]
pub struct SurfaceSettings<'a> {
    /// Colour-field normal length (1/m) above which a particle counts as surface.
    pub threshold: Real,
    /// Rest density (kg/m^3).
    pub rest_density: Real,
    /// Adhesion of akinci2013 to boundary particles, a multiple of its cohesion.
    pub adhesion: Real,
    /// Parameters of zorilla2020.
    pub zorilla2020: &'a zorilla2020::Zorilla2020Params,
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
    /// Stable particle ids (what a stage keeps from step to step is keyed by them).
    pub ids: &'a [u32],
    /// Boundary particles (for adhesion), their lists per fluid particle in `neighbours`.
    pub boundary: Option<&'a crate::boundary::BoundaryParticles>,
    /// The grid of the neighbour search, its ranges in the same slot order, for methods
    /// that look farther than the support radius (zorilla2020's coverage); `None` limits
    /// them to the neighbour lists.
    pub grid: Option<&'a crate::grid::Grid>,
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

pub use color_field::surface_tension_force;
