//! Droplet across processes: domain decomposition of the CPU engine over MPI (rsmpi),
//! issue 18. Every rank steps a [`CpuBackend`](droplet::backend::CpuBackend) on the particles it owns plus *ghosts*,
//! copies of other ranks' particles within a halo of its region, and keeps only its owned
//! results. docs/mpi.md has the design and how to run it; docs/performance.md the costs.
//!
//! The regions ([`Decomposition`], chosen with [`DecompositionKind`]):
//!
//! - [`Slabs`]: cuts across the fluid's longest axis at the particle-count quantiles. A
//!   slab's ghost layers span its whole cross-section, however many ranks there are.
//! - [`Rcb`]: recursive coordinate bisection, an axis-aligned box per rank; the rank range
//!   is halved and the particles cut across the longest axis of their bounding box at the
//!   matching count quantile, recursively. Ghosts go to every box within the halo in
//!   Euclidean distance. Boxes shrink in all directions as ranks are added, and so do their
//!   ghosts (dam break, 15,000 particles, after 200 steps: 13,872 ghosts over 8 ranks
//!   against 18,340 for slabs; at 3 and 4 ranks its elongated column is cut much as slabs
//!   cut it, docs/mpi.md has the table).
//! - `auto` (the default): slabs when each would be at least [`AUTO_SLAB_HALOS`] halos
//!   thick along the longest axis, RCB otherwise, decided once from the initial particles.
//!
//! Both are pure functions of the set of positions (no MPI in them), so every rank computes
//! the same regions, and both keep a lattice layer of equal coordinates on one side of a
//! cut.
//!
//! One step of [`MpiBackend`]:
//!
//! 1. **Migration**: owned particles whose position left the rank's region in the last step
//!    go to the rank that owns it now, with everything a step carries to the next (stable
//!    id, position, velocity, DFSPH's warm-start pressures, and the density, pressure and
//!    surface flag that frames show).
//! 2. **Balance**: when the owned counts drift apart by more than the tolerance, the cuts
//!    move to the particle-count quantiles of the current positions (slabs: along the
//!    fluid's longest axis, from the gathered coordinates along it; RCB: the tree rebuilt
//!    from all gathered positions), and the particles migrate to them.
//! 3. **Ghosts**: one exchange of the ids, positions and velocities within the halo
//!    ([`halo_width`]: one support radius per chained neighbour pass). Ghost ids carry
//!    [`GHOST_ID_FLAG`](droplet::simulation::GHOST_ID_FLAG), so the engine leaves them out of its report.
//! 4. **Step** of owned + ghosts on the rank's [`CpuBackend`](droplet::backend::CpuBackend) with an `MpiCoupling`
//!    ([`droplet::coupling`]): the adaptive step's inputs (largest speed, largest
//!    acceleration), each a maximum over owned particles, are reduced over all ranks, so
//!    every rank steps the same `dt`, the one a single process would choose; DFSPH's
//!    solves refresh the ghosts' pressures before every pass that reads them and their
//!    predicted velocities before the density solve, and average their errors over all
//!    ranks. The owned results are kept.
//! 5. **Report**: maxima, sums and the blow-up (the lowest failing rank's) are global.

pub mod decomposition;
pub mod rcb;
pub mod slabs;

pub use decomposition::{AUTO_SLAB_HALOS, Decomposition, DecompositionKind};
pub use rcb::Rcb;
pub use slabs::Slabs;

#[cfg(feature = "mpi")]
mod backend;

#[cfg(feature = "mpi")]
pub use backend::*;

/// The rsmpi crate this one is built on (front ends start MPI with it).
#[cfg(feature = "mpi")]
pub use mpi;
