//! Recursive coordinate bisection: each rank owns an axis-aligned box of a binary tree of
//! cuts, who owns a position, and who needs it as a ghost. Pure functions of plain data
//! (no MPI), shared by every rank.
//!
//! The tree of ranks `[a, b)` with `b - a >= 2` splits them into `[a, m)` and `[m, b)`,
//! `m = a + (b - a) / 2`, and its points along the longest axis of their bounding box at the
//! count quantile `(m - a) / (b - a)` (the rule of [`Slabs::at_quantiles`]: a lattice layer
//! of equal coordinates is not split, it goes below), then recurses on each side with the
//! points there. The root box is unbounded: the cuts are planes, the outer faces at plus
//! and minus infinity. The tree is a function of the set of points alone (not of their
//! order), so every rank that builds it from the same coordinates gets the same one.
//!
//! [`Slabs::at_quantiles`]: crate::Slabs::at_quantiles

use crate::slabs::{cut_below, longest_axis};
use droplet::Real;
use glam::Vec3A;

/// A node of the tree: ranks `first..last` split at `cut` along `axis` into those below
/// (`first..mid`) and those above (`mid..last`).
#[derive(Clone, Debug, PartialEq)]
struct Node {
    axis: usize,
    cut: Real,
    /// The child below and above: a node index, or a rank (leaf).
    below: Child,
    above: Child,
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Child {
    Node(usize),
    Rank(usize),
}

/// Recursive coordinate bisection over `ranks` ranks. Rank `r` owns the positions in its box
/// `[lo, hi)` per axis ([`Rcb::extent`]).
#[derive(Clone, Debug, PartialEq)]
pub struct Rcb {
    /// Nodes, the root first (empty for one rank).
    nodes: Vec<Node>,
    /// Per rank, its box (infinite where it reaches an outer face).
    boxes: Vec<(Vec3A, Vec3A)>,
    /// The bounding box of the points the tree was built from.
    bounds: (Vec3A, Vec3A),
}

impl Rcb {
    /// The tree of `ranks` ranks over `points` (in any order).
    pub fn at_quantiles(points: &[Vec3A], ranks: usize) -> Self {
        assert!(ranks >= 1);
        let (lo, hi) = bounding_box(points);
        let mut rcb = Self {
            nodes: Vec::new(),
            boxes: vec![
                (
                    Vec3A::splat(Real::NEG_INFINITY),
                    Vec3A::splat(Real::INFINITY)
                );
                ranks
            ],
            bounds: (lo, hi),
        };
        let root_box = rcb.boxes[0];
        rcb.split(points.to_vec(), 0, ranks, root_box);
        rcb
    }

    /// Builds the subtree of ranks `first..last` over `points`, whose box is `bounds`.
    fn split(
        &mut self,
        mut points: Vec<Vec3A>,
        first: usize,
        last: usize,
        bounds: (Vec3A, Vec3A),
    ) -> Child {
        if last - first == 1 {
            self.boxes[first] = bounds;
            return Child::Rank(first);
        }
        let mid = first + (last - first) / 2;
        let (lo, hi) = bounding_box(&points);
        // An empty group has an inverted box (every extent minus infinity): axis 0.
        let axis = longest_axis(lo, hi);
        let mut sorted: Vec<Real> = points.iter().map(|x| x[axis]).collect();
        sorted.sort_unstable_by(Real::total_cmp);
        let below_count = sorted.len() * (mid - first) / (last - first);
        let cut = cut_below(&sorted, below_count);
        let above: Vec<Vec3A> = {
            let mut above = Vec::new();
            points.retain(|x| {
                let keep = x[axis] < cut;
                if !keep {
                    above.push(*x);
                }
                keep
            });
            above
        };
        let index = self.nodes.len();
        self.nodes.push(Node {
            axis,
            cut,
            below: Child::Rank(first),
            above: Child::Rank(mid),
        });
        let (mut below_box, mut above_box) = (bounds, bounds);
        below_box.1[axis] = cut;
        above_box.0[axis] = cut;
        let below = self.split(points, first, mid, below_box);
        let above = self.split(above, mid, last, above_box);
        self.nodes[index].below = below;
        self.nodes[index].above = above;
        Child::Node(index)
    }

    /// Number of ranks.
    pub fn ranks(&self) -> usize {
        self.boxes.len()
    }

    /// The rank that owns position `x`: down the tree, below a cut when the coordinate is
    /// smaller than it, above otherwise (as [`crate::Slabs::owner`]).
    pub fn owner(&self, x: Vec3A) -> usize {
        if self.nodes.is_empty() {
            return 0;
        }
        let mut node = &self.nodes[0];
        loop {
            let child = if x[node.axis] < node.cut {
                node.below
            } else {
                node.above
            };
            match child {
                Child::Node(k) => node = &self.nodes[k],
                Child::Rank(r) => return r,
            }
        }
    }

    /// Rank `r`'s box `[lo, hi)` (infinite where it reaches an outer face; empty, with
    /// `lo > hi` on an axis, when its group got no points).
    pub fn extent(&self, r: usize) -> (Vec3A, Vec3A) {
        self.boxes[r]
    }

    /// Rank `r`'s box clipped to the bounding box of the points the tree was built from
    /// (finite when there were points).
    pub fn clipped_extent(&self, r: usize) -> (Vec3A, Vec3A) {
        let (lo, hi) = self.boxes[r];
        let (blo, bhi) = self.bounds;
        (lo.max(blo), hi.min(bhi))
    }

    /// Calls `f(r)` for every rank `r` other than `owner` whose box lies within Euclidean
    /// distance `halo` (m) of position `x`: the ranks that need `x` as a ghost. Every
    /// neighbour chain of a step stays within a sphere of radius `halo` around the particle
    /// that reads it, so a rank whose box is farther than that (at a corner, farther than
    /// the per-axis distances show) never needs `x`. The search descends the tree into the
    /// sides of a cut within `halo` of `x` along its axis; ranks come in increasing order.
    pub fn for_ghost_ranks(&self, x: Vec3A, owner: usize, halo: Real, mut f: impl FnMut(usize)) {
        if self.nodes.is_empty() {
            return;
        }
        let mut stack = vec![Child::Node(0)];
        while let Some(child) = stack.pop() {
            match child {
                Child::Rank(r) => {
                    if r != owner && box_distance(x, self.boxes[r]) <= halo {
                        f(r);
                    }
                }
                Child::Node(k) => {
                    let node = &self.nodes[k];
                    let c = x[node.axis];
                    // Pushed above first so that below (the lower ranks) is visited first.
                    if c + halo >= node.cut {
                        stack.push(node.above);
                    }
                    if c - halo <= node.cut {
                        stack.push(node.below);
                    }
                }
            }
        }
    }
}

/// The bounding box of `points` (inverted, `lo` at plus infinity, when there are none).
fn bounding_box(points: &[Vec3A]) -> (Vec3A, Vec3A) {
    let (mut lo, mut hi) = (
        Vec3A::splat(Real::INFINITY),
        Vec3A::splat(Real::NEG_INFINITY),
    );
    for &x in points {
        lo = lo.min(x);
        hi = hi.max(x);
    }
    (lo, hi)
}

/// The Euclidean distance from `x` to the box `[lo, hi]` (0 inside; infinite for an empty
/// box).
pub fn box_distance(x: Vec3A, (lo, hi): (Vec3A, Vec3A)) -> Real {
    let mut d2 = 0.0 as Real;
    for k in 0..3 {
        let d = (lo[k] - x[k]).max(x[k] - hi[k]).max(0.0);
        d2 += d * d;
    }
    d2.sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Slabs;

    /// A small deterministic generator (xorshift), uniform in [0, 1).
    struct Random(u64);

    impl Random {
        fn next(&mut self) -> Real {
            self.0 ^= self.0 << 13;
            self.0 ^= self.0 >> 7;
            self.0 ^= self.0 << 17;
            (self.0 >> 40) as Real / (1u64 << 24) as Real
        }

        fn point(&mut self, size: Vec3A) -> Vec3A {
            Vec3A::new(self.next(), self.next(), self.next()) * size
        }
    }

    /// `nx * ny * nz` points at unit spacing.
    fn lattice(nx: usize, ny: usize, nz: usize) -> Vec<Vec3A> {
        let mut points = Vec::new();
        for i in 0..nx {
            for j in 0..ny {
                for k in 0..nz {
                    points.push(Vec3A::new(i as Real, j as Real, k as Real));
                }
            }
        }
        points
    }

    fn counts(rcb: &Rcb, points: &[Vec3A]) -> Vec<usize> {
        let mut counts = vec![0; rcb.ranks()];
        for &x in points {
            counts[rcb.owner(x)] += 1;
        }
        counts
    }

    /// The levels of the tree of `ranks` ranks.
    fn depth(ranks: usize) -> usize {
        (ranks as f64).log2().ceil() as usize
    }

    /// Every point has exactly one owner, the rank whose box holds it; distinct coordinates
    /// give every rank its share to within one point per level.
    #[test]
    fn every_point_has_one_owner_and_its_share() {
        let mut random = Random(0x9e37_79b9_7f4a_7c15);
        let points: Vec<Vec3A> = (0..2000)
            .map(|_| random.point(Vec3A::new(1.0, 3.0, 2.0)))
            .collect();
        for ranks in 1..=9 {
            let rcb = Rcb::at_quantiles(&points, ranks);
            assert_eq!(rcb.ranks(), ranks);
            for &x in &points {
                let inside: Vec<usize> = (0..ranks)
                    .filter(|&r| {
                        let (lo, hi) = rcb.extent(r);
                        x.cmpge(lo).all() && x.cmplt(hi).all()
                    })
                    .collect();
                assert_eq!(inside, vec![rcb.owner(x)], "{ranks} ranks, {x}");
            }
            let counts = counts(&rcb, &points);
            assert_eq!(counts.iter().sum::<usize>(), points.len());
            for &n in &counts {
                let target = points.len() as f64 / ranks as f64;
                assert!(
                    (n as f64 - target).abs() <= depth(ranks) as f64 + 1.0,
                    "{ranks} ranks: {counts:?}"
                );
            }
        }
    }

    /// On a lattice, no layer of equal coordinates is split (every finite cut lies halfway
    /// between two layers), and the counts are within a layer per level of the quantile
    /// target.
    #[test]
    fn lattice_layers_stay_together() {
        let (nx, ny, nz) = (12, 20, 16);
        let points = lattice(nx, ny, nz);
        let layer = (nx * nz).max(ny * nz).max(nx * ny);
        for ranks in 1..=8 {
            let rcb = Rcb::at_quantiles(&points, ranks);
            for node in &rcb.nodes {
                assert!(
                    !node.cut.is_finite() || node.cut.fract() == 0.5,
                    "{ranks} ranks: cut {}",
                    node.cut
                );
            }
            let counts = counts(&rcb, &points);
            let target = points.len() as f64 / ranks as f64;
            for &n in &counts {
                assert!(
                    (n as f64 - target).abs() <= (depth(ranks) * layer) as f64,
                    "{ranks} ranks: {counts:?}"
                );
            }
        }
        // The tall lattice is cut across y first, then its halves across z, the longer
        // axis of each half.
        let rcb = Rcb::at_quantiles(&points, 4);
        assert_eq!(rcb.nodes[0].axis, 1);
        assert_eq!(rcb.nodes[0].cut, 9.5);
        assert!(rcb.nodes[1..].iter().all(|n| n.axis == 2 && n.cut == 7.5));
        assert_eq!(counts(&rcb, &points), vec![960; 4]);
    }

    /// The ghost ranks of a position are exactly the other ranks whose box is within the
    /// halo (checked against the distance to every box).
    #[test]
    fn ghost_ranks_are_the_boxes_within_the_halo() {
        let mut random = Random(12345);
        let size = Vec3A::new(1.0, 2.0, 1.5);
        let points: Vec<Vec3A> = (0..3000).map(|_| random.point(size)).collect();
        for ranks in [2, 3, 5, 8] {
            let rcb = Rcb::at_quantiles(&points, ranks);
            for halo in [0.05, 0.2, 0.6] {
                // Points in and a little around the set.
                for _ in 0..2000 {
                    let x = random.point(size * 1.2) - 0.1 * size;
                    let owner = rcb.owner(x);
                    let mut found = Vec::new();
                    rcb.for_ghost_ranks(x, owner, halo, |r| found.push(r));
                    let expected: Vec<usize> = (0..ranks)
                        .filter(|&r| r != owner && box_distance(x, rcb.extent(r)) <= halo)
                        .collect();
                    assert_eq!(found, expected, "{ranks} ranks, halo {halo}, {x}");
                }
            }
        }
    }

    /// The Euclidean test leaves out a box that is within the halo along each axis but not
    /// in distance (at a corner).
    #[test]
    fn box_distance_is_euclidean() {
        let unit = (Vec3A::ZERO, Vec3A::ONE);
        assert_eq!(box_distance(Vec3A::splat(0.5), unit), 0.0);
        assert_eq!(box_distance(Vec3A::new(2.0, 0.5, 0.5), unit), 1.0);
        let corner = Vec3A::new(1.6, 1.6, 0.5);
        assert!((box_distance(corner, unit) - 0.6 * Real::sqrt(2.0)).abs() < 1e-6);
        let empty = (
            Vec3A::new(0.0, 0.0, 0.0),
            Vec3A::new(Real::NEG_INFINITY, 1.0, 1.0),
        );
        assert_eq!(box_distance(Vec3A::ZERO, empty), Real::INFINITY);
    }

    /// Two ranks: the same cut as two slabs along the longest axis, the same owners.
    #[test]
    fn two_ranks_cut_as_slabs() {
        let mut random = Random(777);
        let mut points: Vec<Vec3A> = (0..1001)
            .map(|_| random.point(Vec3A::new(1.0, 0.5, 2.0)))
            .collect();
        points.extend(lattice(4, 5, 6));
        let rcb = Rcb::at_quantiles(&points, 2);
        let (lo, hi) = bounding_box(&points);
        let axis = longest_axis(lo, hi);
        let slabs = Slabs::at_quantiles(axis, points.iter().map(|x| x[axis]).collect(), 2);
        assert_eq!(rcb.nodes[0].axis, slabs.axis);
        assert_eq!(rcb.nodes[0].cut, slabs.cuts[0]);
        for &x in &points {
            assert_eq!(rcb.owner(x), slabs.owner(x));
        }
    }

    /// The tree depends on the set of points, not their order; few or no points work.
    #[test]
    fn order_independent_and_degenerate_sets() {
        let mut random = Random(4242);
        let mut points: Vec<Vec3A> = (0..500).map(|_| random.point(Vec3A::ONE)).collect();
        let rcb = Rcb::at_quantiles(&points, 6);
        points.reverse();
        points.rotate_left(123);
        assert_eq!(Rcb::at_quantiles(&points, 6), rcb);
        let empty = Rcb::at_quantiles(&[], 5);
        assert_eq!(empty.ranks(), 5);
        assert!(empty.owner(Vec3A::ZERO) < 5);
        let few = [Vec3A::ZERO, Vec3A::X];
        let rcb = Rcb::at_quantiles(&few, 4);
        let owners: Vec<usize> = few.iter().map(|&x| rcb.owner(x)).collect();
        assert_ne!(owners[0], owners[1]);
        let one = Rcb::at_quantiles(&few, 1);
        assert_eq!(one.owner(Vec3A::X), 0);
        let mut found = 0;
        one.for_ghost_ranks(Vec3A::X, 0, 1.0, |_| found += 1);
        assert_eq!(found, 0);
    }
}
