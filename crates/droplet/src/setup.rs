//! The backend-neutral description of one simulation: what a scene resolves to
//! ([`crate::Scene::resolve`]) and what every backend is built from
//! ([`crate::backend::build`]). Plain data: no threads, no grids, no engine state.

use crate::boundary::shapes::Solid;
use crate::boundary::{Sampling, WallModel};
use crate::container::CubeBox;
use crate::params::{GravityMode, Params};
use glam::Vec3A;

/// One simulation, resolved: parameters (material, numerics, the methods and their
/// parameters), the container and its pose, gravity, the fluid particles and the solids.
#[derive(Clone, Debug)]
#[non_exhaustive]
pub struct Setup {
    /// Material, numerics and the chosen methods.
    pub params: Params,
    /// The cube box, its pose and angular velocity.
    pub container: CubeBox,
    /// How gravity is set.
    pub gravity: GravityMode,
    /// Fluid particle positions (m); a particle's index here is its stable id.
    pub positions: Vec<Vec3A>,
    /// Fluid particle velocities (m/s), one per position.
    pub velocities: Vec<Vec3A>,
    /// Boundary particles (particle walls and obstacles), if any.
    pub boundary: Option<BoundarySetup>,
}

/// Where boundary particles go and how they are sampled (Akinci et al. 2012,
/// [`crate::boundary`]).
#[derive(Clone, Debug)]
#[non_exhaustive]
pub struct BoundarySetup {
    /// Whether the box walls are boundary particles or reflecting planes.
    pub walls: WallModel,
    /// Obstacles, in the box's frame.
    pub solids: Vec<Solid>,
    /// Sampling spacing and the kernel that weights the samples.
    pub sampling: Sampling,
}

impl Setup {
    /// A setup of fluid particles in a box, without boundary particles.
    pub fn new(
        params: Params,
        container: CubeBox,
        gravity: GravityMode,
        positions: Vec<Vec3A>,
        velocities: Vec<Vec3A>,
    ) -> Self {
        Self {
            params,
            container,
            gravity,
            positions,
            velocities,
            boundary: None,
        }
    }

    /// Adds boundary particles.
    pub fn with_boundary(mut self, boundary: BoundarySetup) -> Self {
        self.boundary = Some(boundary);
        self
    }

    /// How the box walls are modelled (reflecting planes without a boundary setup).
    pub fn wall_model(&self) -> WallModel {
        self.boundary
            .as_ref()
            .map_or(WallModel::Planes, |b| b.walls)
    }

    /// Whether the setup has obstacles (solids inside the box).
    pub fn has_obstacles(&self) -> bool {
        self.boundary.as_ref().is_some_and(|b| !b.solids.is_empty())
    }

    /// Number of fluid particles.
    pub fn len(&self) -> usize {
        self.positions.len()
    }

    /// Whether there are no fluid particles.
    pub fn is_empty(&self) -> bool {
        self.positions.is_empty()
    }
}

impl BoundarySetup {
    /// Boundary particles with the given walls, obstacles and sampling.
    pub fn new(walls: WallModel, solids: Vec<Solid>, sampling: Sampling) -> Self {
        Self {
            walls,
            solids,
            sampling,
        }
    }
}

/// Why a backend could not be built.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum BuildError {
    /// The setup asks for something the backend does not implement.
    #[error("the {backend} backend does not support {what} (it supports {supported})")]
    Unsupported {
        /// Backend name.
        backend: &'static str,
        /// What was asked for, e.g. `pressure solver "dfsph"`.
        what: String,
        /// What it supports instead.
        supported: String,
    },
    /// The setup is inconsistent (e.g. a different number of positions and velocities).
    #[error("invalid setup: {0}")]
    InvalidSetup(String),
    /// The backend could not start (no GPU adapter, device limits, ...).
    #[error("the {backend} backend could not be built: {message}")]
    Backend {
        /// Backend name.
        backend: &'static str,
        /// What went wrong.
        message: String,
    },
    /// The worker threads could not be started.
    #[error("could not start {threads} worker threads: {message}")]
    Threads {
        /// Threads asked for.
        threads: usize,
        /// The system's message.
        message: String,
    },
}
