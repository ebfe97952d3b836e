//! Geometric ground truth for the surface classifier, and the per-particle dataset rows
//! the training tool reads.
//!
//! A particle is a *surface* particle when part of the sphere of radius `R` around it
//! is not covered by the balls of radius `r_c` around its neighbours: the fraction of
//! the sphere left uncovered, sampled densely with a Fibonacci lattice of directions,
//! exceeds `threshold`. With the defaults (`R = r_c = h / 2`, i.e. one particle spacing
//! at `h = 2 x spacing`) the outermost layer of a lattice is uncovered over ~9 % of
//! its sphere and the second layer is fully covered. Slow (every direction against every
//! neighbour) and exact up to the direction sampling: it is meant for labelling
//! datasets and for tests, not for the simulation.

use super::classifier::FEATURES;
use crate::Real;
use crate::neighbours::NeighbourLists;
use glam::Vec3A;
use rayon::prelude::*;

/// Parameters of the ground-truth labelling.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GroundTruthParams {
    /// Radius of the test sphere around the particle, as a fraction of `h`. Default 0.5.
    pub sample_radius: Real,
    /// Radius of the ball each neighbour covers, as a fraction of `h`. Default 0.5.
    pub cover_radius: Real,
    /// Number of Fibonacci directions. Default 2048.
    pub directions: usize,
    /// Uncovered fraction above which the particle is a surface particle. Default 0.01.
    pub threshold: Real,
}

impl Default for GroundTruthParams {
    fn default() -> Self {
        Self {
            sample_radius: 0.5,
            cover_radius: 0.5,
            directions: 2048,
            threshold: 0.01,
        }
    }
}

/// Fraction of the `directions` (unit vectors) for which the point `x_i + radius d` lies
/// outside every ball of radius `cover` centred at the `offsets` (`x_j - x_i`).
pub fn uncovered_fraction(
    offsets: &[Vec3A],
    directions: &[Vec3A],
    radius: Real,
    cover: Real,
) -> Real {
    let c2 = cover * cover;
    let uncovered = directions
        .iter()
        .filter(|&&d| {
            let p = radius * d;
            !offsets.iter().any(|&o| (p - o).length_squared() < c2)
        })
        .count();
    uncovered as Real / directions.len().max(1) as Real
}

/// Uncovered fraction of every particle (slot order), from the neighbour lists of the
/// last density pass. The lists must belong to `positions` (build a fresh
/// [`crate::Simulation`] from a snapshot, as [`crate::datasets::dataset_rows`] does).
pub fn uncovered_fractions(
    positions: &[Vec3A],
    neighbours: NeighbourLists,
    h: Real,
    params: &GroundTruthParams,
) -> Vec<Real> {
    let directions = crate::analysis::fibonacci_directions(params.directions);
    let (radius, cover) = (params.sample_radius * h, params.cover_radius * h);
    (0..positions.len())
        .into_par_iter()
        .with_min_len(256)
        .map_init(Vec::new, |offsets, i| {
            offsets.clear();
            offsets.extend(super::neighbour_offsets(
                neighbours,
                positions,
                i,
                radius + cover,
            ));
            uncovered_fraction(offsets, &directions, radius, cover)
        })
        .collect()
}

/// One labelled particle of a dataset.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Row {
    /// Stable particle id.
    pub id: u32,
    /// The classifier's features ([`super::classifier::FEATURE_NAMES`]).
    pub features: [Real; FEATURES],
    /// Uncovered fraction of the test sphere.
    pub uncovered: Real,
    /// Ground-truth label: `uncovered > threshold`.
    pub surface: bool,
}

/// Accuracy, precision and recall of a prediction against labels.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct Scores {
    /// Particles scored.
    pub n: usize,
    /// True positives (surface predicted and labelled).
    pub tp: usize,
    /// False positives.
    pub fp: usize,
    /// False negatives.
    pub fn_: usize,
    /// True negatives.
    pub tn: usize,
}

impl Scores {
    /// Adds one prediction.
    pub fn add(&mut self, predicted: bool, label: bool) {
        self.n += 1;
        match (predicted, label) {
            (true, true) => self.tp += 1,
            (true, false) => self.fp += 1,
            (false, true) => self.fn_ += 1,
            (false, false) => self.tn += 1,
        }
    }
    /// (tp + tn) / n.
    pub fn accuracy(&self) -> f64 {
        (self.tp + self.tn) as f64 / self.n.max(1) as f64
    }
    /// tp / (tp + fp).
    pub fn precision(&self) -> f64 {
        self.tp as f64 / (self.tp + self.fp).max(1) as f64
    }
    /// tp / (tp + fn).
    pub fn recall(&self) -> f64 {
        self.tp as f64 / (self.tp + self.fn_).max(1) as f64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lattice_offsets(n: i32, s: Real, keep: impl Fn(Vec3A) -> bool) -> Vec<Vec3A> {
        let mut v = Vec::new();
        for i in -n..=n {
            for j in -n..=n {
                for k in -n..=n {
                    let o = Vec3A::new(i as Real, j as Real, k as Real) * s;
                    if o != Vec3A::ZERO && keep(o) {
                        v.push(o);
                    }
                }
            }
        }
        v
    }

    #[test]
    fn interior_is_covered_and_a_face_is_not() {
        let (s, h) = (0.01, 0.02);
        let d = crate::analysis::fibonacci_directions(2048);
        let p = GroundTruthParams::default();
        let (r, c) = (p.sample_radius * h, p.cover_radius * h);
        let interior = lattice_offsets(2, s, |_| true);
        assert_eq!(uncovered_fraction(&interior, &d, r, c), 0.0);
        // Top face: nothing above; second layer: one layer above.
        let top = lattice_offsets(2, s, |o| o.z <= 1e-6);
        let second = lattice_offsets(2, s, |o| o.z <= s + 1e-6);
        let f_top = uncovered_fraction(&top, &d, r, c);
        // Measured 0.087: the cap above the face between the four lateral neighbours.
        assert!(f_top > 0.05 && f_top < 0.2, "top {f_top}");
        assert_eq!(uncovered_fraction(&second, &d, r, c), 0.0);
    }
}
