//! Droplet across processes: slab domain decomposition of the CPU engine over MPI (rsmpi),
//! issue 18. Every rank steps a [`CpuBackend`] on the particles it owns plus *ghosts*,
//! copies of its neighbour ranks' particles within a halo of its slab, and keeps only its
//! owned results. docs/mpi.md has the design and how to run it; docs/performance.md the
//! costs.
//!
//! One step of [`MpiBackend`]:
//!
//! 1. **Migration**: owned particles whose position crossed a cut in the last step go to
//!    the rank that owns it now, with everything a step carries to the next (stable id,
//!    position, velocity, DFSPH's warm-start pressures, and the density, pressure and
//!    surface flag that frames show).
//! 2. **Balance**: when the owned counts drift apart by more than the tolerance, the cuts
//!    move to the particle-count quantiles along the fluid's longest axis, and the
//!    particles migrate to them.
//! 3. **Ghosts**: one exchange of the ids, positions and velocities within the halo
//!    ([`halo_width`]: one support radius per chained neighbour pass). Ghost ids carry
//!    [`GHOST_ID_FLAG`], so the engine leaves them out of its report.
//! 4. **Step** of owned + ghosts on the rank's [`CpuBackend`] with an `MpiCoupling`
//!    ([`droplet::coupling`]): the adaptive step's inputs (largest speed, largest
//!    acceleration), each a maximum over owned particles, are reduced over all ranks, so
//!    every rank steps the same `dt`, the one a single process would choose; DFSPH's
//!    solves refresh the ghosts' pressures before every pass that reads them and their
//!    predicted velocities before the density solve, and average their errors over all
//!    ranks. The owned results are kept.
//! 5. **Report**: maxima, sums and the blow-up (the lowest failing rank's) are global.

pub mod slabs;

pub use slabs::Slabs;

#[cfg(feature = "mpi")]
mod backend;

#[cfg(feature = "mpi")]
pub use backend::*;

/// The rsmpi crate this one is built on (front ends start MPI with it).
#[cfg(feature = "mpi")]
pub use mpi;
