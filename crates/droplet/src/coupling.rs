//! What ties one process's step to the others' when a scene is split across processes
//! (issue 18's domain decomposition). The engine steps its *owned* particles together with
//! *ghosts*, copies of particles that other processes own
//! ([`crate::simulation::GHOST_ID_FLAG`]). A state-equation step needs the ghosts only at
//! its start; DFSPH's solves need more within the step: every Jacobi iteration reads the
//! neighbours' pressures of that iteration, the constant-density solve reads the
//! neighbours' predicted velocities, and the solves stop on an error averaged over all
//! particles. The engine calls a [`Coupling`] at exactly those points. One process uses
//! [`Alone`], which does nothing and averages as the engine always has; a decomposed run
//! passes its own to [`crate::Simulation::step_coupled`].
//!
//! Every method is collective for a decomposed run: every process reaches the same calls
//! in the same order, because the control flow between them depends only on values that
//! the coupling made global (the time step, the solves' errors).

use crate::Real;
use glam::Vec3A;
use rayon::prelude::*;

/// Chunk of the sums of [`deterministic_mean`].
const MEAN_CHUNK: usize = 1024;

/// Average of `f(i)` over `0..n`, summed in fixed chunks of 1024 and then in chunk order,
/// so that it does not depend on the thread count.
pub fn deterministic_mean(n: usize, f: impl Fn(usize) -> f64 + Sync) -> f64 {
    let sums: Vec<f64> = (0..n.div_ceil(MEAN_CHUNK))
        .into_par_iter()
        .map(|c| {
            (c * MEAN_CHUNK..((c + 1) * MEAN_CHUNK).min(n))
                .map(&f)
                .sum()
        })
        .collect();
    sums.iter().sum::<f64>() / n.max(1) as f64
}

/// See the module docs. The defaults are those of one process.
pub trait Coupling: Send {
    /// The step's slots (after its counting sort), by id: the slot order of every array
    /// passed to the methods below until the next step.
    fn begin(&mut self, ids: &[u32]) {
        let _ = ids;
    }

    /// Overwrites the ghosts' entries of `values` (one per slot) with their owners'.
    fn refresh_scalars(&mut self, values: &mut [Real]) {
        let _ = values;
    }

    /// Overwrites the ghosts' entries of `values` (one per slot) with their owners'.
    fn refresh_vectors(&mut self, values: &mut [Vec3A]) {
        let _ = values;
    }

    /// The element-wise maxima of `values` over all processes (each process passes its
    /// maxima over the particles it owns).
    fn max(&mut self, values: [Real; 2]) -> [Real; 2] {
        values
    }

    /// The mean of `f(slot)` over the particles of all processes, ghosts left out. One
    /// process: [`deterministic_mean`] over `0..n` (independent of the thread count).
    fn mean(&mut self, n: usize, f: &(dyn Fn(usize) -> f64 + Sync)) -> f64 {
        deterministic_mean(n, f)
    }

    /// [`Coupling::mean`] of the values of `values` (one per slot), as f64.
    fn mean_of(&mut self, values: &[Real]) -> f64 {
        self.mean(values.len(), &|i| values[i] as f64)
    }
}

/// One process: nothing to exchange (see [`Coupling`]).
#[derive(Clone, Copy, Debug, Default)]
pub struct Alone;

impl Coupling for Alone {
    /// The same sum as the default, without a call through `dyn Fn` per value (2-3 % of a
    /// DFSPH step went to those calls in the solves' error means).
    fn mean_of(&mut self, values: &[Real]) -> f64 {
        deterministic_mean(values.len(), |i| values[i] as f64)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A coupling that keeps the trait's default `mean_of` (as a decomposed run's does).
    struct Decomposed;
    impl Coupling for Decomposed {}

    #[test]
    fn one_process_averages_a_slice_bit_for_bit_as_the_trait_default() {
        // Values of very different sizes, so that the order of the sum shows in the bits.
        let values: Vec<Real> = (0..5000u32)
            .map(|i| ((i.wrapping_mul(2_654_435_761) >> 8) as Real) * 1e-6 + (i % 7) as Real)
            .collect();
        let alone = Alone.mean_of(&values);
        let default = Decomposed.mean_of(&values);
        assert_eq!(alone.to_bits(), default.to_bits(), "{alone} vs {default}");
        let direct = values.iter().map(|&v| v as f64).sum::<f64>() / values.len() as f64;
        assert!(
            (alone - direct).abs() <= 1e-12 * direct.abs(),
            "{alone} vs {direct}"
        );
    }
}
