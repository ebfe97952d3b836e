//! Slab decomposition: the cuts along one axis, who owns a position, and who needs it as a
//! ghost. Pure functions of plain data (no MPI), shared by every rank.

use droplet::Real;
use glam::Vec3A;

/// `ranks` slabs along `axis`: rank `r` owns the positions whose coordinate `c` along the
/// axis has `cuts[r - 1] <= c < cuts[r]` (the first slab starts at minus infinity, the last
/// ends at plus infinity).
#[derive(Clone, Debug, PartialEq)]
pub struct Slabs {
    /// 0, 1 or 2 for x, y, z.
    pub axis: usize,
    /// `ranks - 1` non-decreasing cut coordinates (m).
    pub cuts: Vec<Real>,
}

impl Slabs {
    /// Cuts at the particle-count quantiles of `coordinates` (the positions' coordinates
    /// along `axis`, in any order): rank `r` gets the particles ranked `r n / ranks` to
    /// `(r + 1) n / ranks - 1` by coordinate, except that particles with equal coordinates
    /// stay together (a lattice layer is not split: it goes to the lower rank), so a share
    /// can differ from `n / ranks` by a layer. A cut lies halfway between the coordinates
    /// on either side of it, away from both.
    pub fn at_quantiles(axis: usize, mut coordinates: Vec<Real>, ranks: usize) -> Self {
        assert!(ranks >= 1 && axis < 3);
        coordinates.sort_unstable_by(Real::total_cmp);
        let n = coordinates.len();
        let cuts = (1..ranks)
            .map(|r| cut_below(&coordinates, r * n / ranks))
            .collect();
        Self { axis, cuts }
    }

    /// Number of slabs.
    pub fn ranks(&self) -> usize {
        self.cuts.len() + 1
    }

    /// The rank that owns position `x`.
    pub fn owner(&self, x: Vec3A) -> usize {
        let c = x[self.axis];
        self.cuts.partition_point(|&cut| cut <= c)
    }

    /// The extent `[lo, hi)` of rank `r`'s slab along the axis.
    pub fn extent(&self, r: usize) -> (Real, Real) {
        let lo = if r == 0 {
            Real::NEG_INFINITY
        } else {
            self.cuts[r - 1]
        };
        let hi = self.cuts.get(r).copied().unwrap_or(Real::INFINITY);
        (lo, hi)
    }

    /// Calls `f(r)` for every rank `r` other than `owner` whose slab lies within `halo` (m)
    /// of position `x` along the axis: the ranks that need `x` as a ghost. Slabs are
    /// ordered, so the search walks out from the owner in both directions and stops at the
    /// first slab beyond the halo.
    pub fn for_ghost_ranks(&self, x: Vec3A, owner: usize, halo: Real, mut f: impl FnMut(usize)) {
        let c = x[self.axis];
        for r in (0..owner).rev() {
            if c > self.extent(r).1 + halo {
                break;
            }
            f(r);
        }
        for r in owner + 1..self.ranks() {
            if c < self.extent(r).0 - halo {
                break;
            }
            f(r);
        }
    }
}

/// The cut that leaves the first `i` of the `sorted` coordinates below it, or, when that
/// would split equal coordinates (a lattice layer), all those equal to the `i`-th too: the
/// midpoint between the last coordinate below and the next one above, minus infinity for
/// `i == 0` (nothing below) and plus infinity when nothing is left above. A position goes
/// below the cut when its coordinate is smaller than it ([`Slabs`] and [`crate::Rcb`]).
pub fn cut_below(sorted: &[Real], i: usize) -> Real {
    if i == 0 {
        return Real::NEG_INFINITY;
    }
    let below = sorted[i - 1];
    let next = sorted.partition_point(|&x| x <= below);
    match sorted.get(next) {
        Some(&above) => 0.5 * (below + above),
        None => Real::INFINITY,
    }
}

/// The axis along which `lo..hi` (a bounding box) is longest (the first of equal ones).
pub fn longest_axis(lo: Vec3A, hi: Vec3A) -> usize {
    let extent = hi - lo;
    let mut axis = 0;
    for k in 1..3 {
        if extent[k] > extent[axis] {
            axis = k;
        }
    }
    axis
}

/// Whether per-rank owned counts have drifted apart by more than `tolerance` (a fraction):
/// the largest is above `(1 + tolerance)` times the mean.
pub fn unbalanced(counts: &[usize], tolerance: f64) -> bool {
    let total: usize = counts.iter().sum();
    if counts.is_empty() || total == 0 {
        return false;
    }
    let mean = total as f64 / counts.len() as f64;
    let max = counts.iter().copied().max().unwrap_or(0) as f64;
    max > (1.0 + tolerance) * mean
}

/// How far the largest count is above the mean, as a fraction of the mean (0 when empty).
pub fn imbalance(counts: &[usize]) -> f64 {
    let total: usize = counts.iter().sum();
    if counts.is_empty() || total == 0 {
        return 0.0;
    }
    let mean = total as f64 / counts.len() as f64;
    let max = counts.iter().copied().max().unwrap_or(0) as f64;
    max / mean - 1.0
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(c: Real) -> Vec3A {
        Vec3A::new(0.0, c, 0.0)
    }

    /// Quantile cuts give every rank its share, and every position exactly one owner.
    #[test]
    fn quantile_cuts_split_the_count_evenly() {
        let coordinates: Vec<Real> = (0..1000).map(|k| ((k * 7919) % 1000) as Real).collect();
        for ranks in 1..=5 {
            let slabs = Slabs::at_quantiles(1, coordinates.clone(), ranks);
            assert_eq!(slabs.ranks(), ranks);
            let mut counts = vec![0usize; ranks];
            for &c in &coordinates {
                counts[slabs.owner(at(c))] += 1;
            }
            for &n in &counts {
                assert!(n.abs_diff(1000 / ranks) <= 1, "{ranks} ranks: {counts:?}");
            }
        }
    }

    /// Particles on one lattice layer stay together; an empty set gives empty slabs.
    #[test]
    fn equal_coordinates_are_not_split_and_empty_sets_work() {
        let coordinates = vec![0.0, 0.0, 0.0, 1.0];
        let slabs = Slabs::at_quantiles(1, coordinates, 2);
        assert_eq!(slabs.cuts, vec![0.5]);
        assert_eq!(slabs.owner(at(0.0)), 0);
        assert_eq!(slabs.owner(at(1.0)), 1);
        let empty = Slabs::at_quantiles(0, Vec::new(), 3);
        assert_eq!(empty.ranks(), 3);
        assert!(empty.owner(Vec3A::ZERO) < 3);
    }

    /// The ghost ranks of a position are exactly the other slabs that come within the halo
    /// (checked against every slab's extent).
    #[test]
    fn ghost_ranks_are_the_slabs_within_the_halo() {
        let slabs = Slabs {
            axis: 1,
            cuts: vec![0.0, 0.1, 0.15, 0.5],
        };
        let halo = 0.08;
        for k in -100..=100 {
            let c = k as Real * 0.01;
            let owner = slabs.owner(at(c));
            let mut found = Vec::new();
            slabs.for_ghost_ranks(at(c), owner, halo, |r| found.push(r));
            found.sort();
            let expected: Vec<usize> = (0..slabs.ranks())
                .filter(|&r| r != owner)
                .filter(|&r| {
                    let (lo, hi) = slabs.extent(r);
                    c >= lo - halo && c <= hi + halo
                })
                .collect();
            assert_eq!(found, expected, "c = {c}");
        }
    }

    #[test]
    fn longest_axis_and_balance() {
        assert_eq!(longest_axis(Vec3A::ZERO, Vec3A::new(0.25, 0.5, 1.0)), 2);
        assert_eq!(longest_axis(Vec3A::ZERO, Vec3A::new(0.5, 0.5, 0.25)), 0);
        assert!(!unbalanced(&[100, 105, 95], 0.1));
        assert!(unbalanced(&[100, 130, 70], 0.1));
        assert!(!unbalanced(&[0, 0], 0.1));
        assert!((imbalance(&[100, 130, 70]) - 0.3).abs() < 1e-12);
    }
}
