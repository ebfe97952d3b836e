//! Droplet: a fast, validated SPH fluid simulator.
//!
//! The library runs the method of Müller, Charypar & Gross (2003) in a rotating cube box
//! (see `docs/method.md` for the equations as implemented). Start from a scene file:
//!
//! ```
//! let scene = droplet::scene::Scene::from_toml_str(
//!     "version = 1\n[[fluid]]\nshape = \"box\"\nmin = [-0.1, -0.5, -0.1]\nmax = [0.1, -0.3, 0.1]\n",
//!     "inline.toml",
//! ).unwrap();
//! let setup = scene.resolve().unwrap();
//! let mut sim = droplet::backend::build(setup, droplet::BackendKind::Cpu, droplet::Threads::PerCore)
//!     .unwrap();
//! let report = sim.step().unwrap();
//! // The sampled lattice starts at rest density: its worst compression is small.
//! assert!(report.max_density_error < 0.05, "{report:?}");
//! ```
#![warn(missing_docs)]

pub mod analysis;
pub mod backend;
pub mod block;
pub mod boundary;
pub mod container;
pub mod coupling;
pub mod datasets;
pub mod grid;
pub mod io;
pub mod kernel;
pub mod neighbours;
pub mod params;
pub mod report;
pub mod scene;
pub mod setup;
pub mod simulation;
pub mod solver;
pub mod surface;
#[cfg(test)]
mod test_support;
pub mod validation;
pub mod viscosity;

/// The floating-point type of the simulation state.
pub type Real = f32;

pub use backend::{Backend, BackendKind, BuildError, Control, CpuBackend, Threads};
pub use container::CubeBox;
pub use scene::Scene;
pub use setup::Setup;
pub use simulation::{BlowUp, Frame, GravityMode, Params, Simulation, StepReport};
