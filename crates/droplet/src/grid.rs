//! Uniform-grid neighbour search, rebuilt every step (the seed's `particle_id2grid_cell`
//! and `grid_cell2particle_ids`, as a counting sort).
//!
//! Layout: the grid covers the bounding box of the particles with cubic cells of edge
//! `cell_size >= support_radius` (a hair more, for the rounding of the cell coordinates),
//! indexed linearly as `cx + nx * (cy + ny * cz)`.
//! [`Grid::build`] computes each particle's cell and a permutation that sorts particles by
//! cell; the caller gathers every per-particle array through [`Grid::permutation`] so that
//! the particles of one cell are contiguous in memory, after which `cell_start[c]..
//! cell_start[c + 1]` is the slot range of cell `c`.
//!
//! Because x is the fastest index, the three cells `(cx-1..=cx+1, cy, cz)` are one
//! contiguous slot range: the 27-cell neighbourhood is visited as 9 ranges.
//!
//! Within a cell, particles are sorted by the half of the cell they are in along x (a
//! *bin* is a cell and a half: `2 * cell + half`). A particle in the lower half of its
//! cell is farther than one cell edge from every particle in the upper half of the cell
//! at `cx + 1`, and the same the other way round, so [`Grid::bin_neighbour_ranges`] can
//! leave those half cells out and each of the 9 ranges stays contiguous: 2.5 cells per
//! row instead of 3, a sixth fewer candidates (see docs/performance.md).
//!
//! If the bounding box is so large that a grid of `support_radius` cells would need more
//! than [`Grid::max_cells`] cells (particles flung far apart), the cell edge is enlarged
//! until it fits. A cell edge at least the support radius keeps the 27-cell search
//! exact, so results stay correct; only the cost grows.

use crate::Real;
use glam::Vec3A;
use std::ops::Range;

/// Smallest piece of the parallel loops of [`Grid::build`] and [`gather`].
const PAR_MIN: usize = 4096;

/// Uniform grid over the particles' bounding box; see the module docs.
#[derive(Clone, Debug, Default)]
pub struct Grid {
    support_radius: Real,
    cell_size: Real,
    inv_cell_size: Real,
    origin: Vec3A,
    dims: [u32; 3],
    /// `bin_start[b]..bin_start[b + 1]`: slots of bin `b` (`2 * cell + half`) after
    /// reordering; cell `c` is `bin_start[2 c]..bin_start[2 c + 2]`.
    bin_start: Vec<u32>,
    /// Bin of each particle, in the order of the positions given to `build`.
    bin_of: Vec<u32>,
    /// `permutation[new_slot] = old_index`.
    permutation: Vec<u32>,
    /// Bin of each slot after reordering (sorted ascending).
    bin_of_slot: Vec<u32>,
}

impl Grid {
    /// Upper bound on the number of cells for `n` particles.
    pub fn max_cells(n: usize) -> usize {
        16 * n + 4096
    }

    /// Bins `positions` into cells of edge (at least) `support_radius` and computes the
    /// permutation that sorts them by cell (stable: equal cells keep their order).
    ///
    /// After this call, reorder every per-particle array with [`Grid::permutation`]
    /// (see [`gather`]) before using the neighbour queries.
    pub fn build(&mut self, positions: &[Vec3A], support_radius: Real) {
        assert!(support_radius > 0.0, "support radius must be positive");
        let n = positions.len();
        self.support_radius = support_radius;
        use rayon::prelude::*;
        // Bounds and cells in parallel (pure per particle, so the result does not depend
        // on the thread count); the counting sort itself stays serial.
        let empty = || {
            (
                Vec3A::splat(Real::INFINITY),
                Vec3A::splat(Real::NEG_INFINITY),
            )
        };
        let (mut lo, mut hi) = positions
            .par_iter()
            .with_min_len(PAR_MIN)
            .fold(empty, |(lo, hi), &p| (lo.min(p), hi.max(p)))
            .reduce(empty, |(a, b), (c, d)| (a.min(c), b.max(d)));
        if n == 0 || !lo.is_finite() || !hi.is_finite() {
            lo = Vec3A::ZERO;
            hi = Vec3A::ZERO;
        }
        let extent = hi - lo;
        // Cells a hair wider than h: a point's cell and half cell come from
        // `(p - origin) / cell_size` in f32, whose rounding error grows with the distance
        // from the origin in cells. Pruning a cell or half cell is exact only if the points
        // on its far side are farther than h *after* that rounding, so the cell edge gets a
        // margin of 8 units in the last place of the largest cell coordinate (7e-5 of a cell
        // for 70 cells: the candidate count grows by ~2e-4). Without it, a pair at
        // r = 0.99999960 h straddling a half-cell plane was missed (review of 25c2a4b).
        let margin = 8.0 * Real::EPSILON * (extent.max_element() / support_radius + 2.0);
        let mut cell_size = support_radius * (1.0 + margin);
        let cells_for = |cs: Real| -> f64 {
            (0..3)
                .map(|k| (extent[k] / cs).floor() as f64 + 1.0)
                .product()
        };
        while cells_for(cell_size) > Self::max_cells(n) as f64 {
            cell_size *= 2.0;
        }
        self.cell_size = cell_size;
        self.inv_cell_size = 1.0 / cell_size;
        self.origin = lo;
        self.dims = [0, 1, 2].map(|k| (extent[k] * self.inv_cell_size).floor() as u32 + 1);
        let n_cells = self.dims.iter().map(|&d| d as usize).product::<usize>();

        // Counting sort by bin: histogram, exclusive prefix sum, stable scatter.
        let n_bins = 2 * n_cells;
        let mut bin_of = std::mem::take(&mut self.bin_of);
        bin_of.clear();
        let grid = &*self;
        bin_of.par_extend(
            positions
                .par_iter()
                .with_min_len(PAR_MIN)
                .map(|&p| grid.bin_index(p)),
        );
        self.bin_of = bin_of;
        self.bin_start.clear();
        self.bin_start.resize(n_bins + 1, 0);
        for &b in &self.bin_of {
            self.bin_start[b as usize + 1] += 1;
        }
        for b in 0..n_bins {
            self.bin_start[b + 1] += self.bin_start[b];
        }
        self.permutation.resize(n, 0);
        self.bin_of_slot.resize(n, 0);
        // Scatter with a running cursor per bin; `bin_start` is restored afterwards by
        // shifting, which saves a second array.
        for (old, &b) in self.bin_of.iter().enumerate() {
            let slot = &mut self.bin_start[b as usize];
            self.permutation[*slot as usize] = old as u32;
            self.bin_of_slot[*slot as usize] = b;
            *slot += 1;
        }
        for b in (1..=n_bins).rev() {
            self.bin_start[b] = self.bin_start[b - 1];
        }
        self.bin_start[0] = 0;
    }

    /// `permutation()[new_slot]` is the index, in the positions given to `build`, of the
    /// particle that goes to `new_slot`.
    pub fn permutation(&self) -> &[u32] {
        &self.permutation
    }

    /// Cell edge actually used (m): the support radius unless the grid had to be coarsened.
    pub fn cell_size(&self) -> Real {
        self.cell_size
    }

    /// Number of cells along x, y, z.
    pub fn dims(&self) -> [u32; 3] {
        self.dims
    }

    /// Integer cell coordinates of a point, clamped to the grid (non-finite -> 0).
    #[inline(always)]
    fn cell_coords(&self, p: Vec3A) -> [u32; 3] {
        self.clamped_cell(self.cell_units(p))
    }

    /// A point in cell units from the grid's origin.
    #[inline(always)]
    fn cell_units(&self, p: Vec3A) -> Vec3A {
        (p - self.origin) * self.inv_cell_size
    }

    /// The cell of a point in cell units, clamped to the grid.
    #[inline(always)]
    fn clamped_cell(&self, q: Vec3A) -> [u32; 3] {
        // `as u32` saturates: negative and NaN give 0. Written out: `[0, 1, 2].map(..)` was
        // a call per particle (not inlined).
        let [nx, ny, nz] = self.dims;
        [
            (q.x as u32).min(nx - 1),
            (q.y as u32).min(ny - 1),
            (q.z as u32).min(nz - 1),
        ]
    }

    /// Bin of a point: `2 * cell + half`, with half 1 where the point lies in the upper
    /// half of its cell along x (points clamped into an edge cell count as in its upper
    /// half when beyond it, lower half when before it, which keeps the pruning exact).
    #[inline(always)]
    fn bin_index(&self, p: Vec3A) -> u32 {
        let q = self.cell_units(p);
        let c = self.clamped_cell(q);
        let upper = u32::from(q.x - c[0] as Real >= 0.5);
        2 * (c[0] + self.dims[0] * (c[1] + self.dims[1] * c[2])) + upper
    }

    /// Bin (`2 * cell + half`) of any point, clamped to the grid as for the particles
    /// (a point outside the grid gets the edge bin whose pruned neighbourhood still holds
    /// every particle within the support radius of it): for [`crate::block::CellBlock::load`]
    /// with a point that is not one of this grid's particles.
    #[inline(always)]
    pub fn bin_at(&self, p: Vec3A) -> u32 {
        self.bin_index(p)
    }

    /// The (up to) 9 slot ranges covering the 27 cells around the cell of `x`.
    /// Ranges may be empty. Valid after the arrays were reordered with the permutation.
    #[inline(always)]
    pub fn neighbour_ranges(&self, x: Vec3A) -> [Range<usize>; 9] {
        self.ranges_around(self.cell_coords(x))
    }

    /// The 9 slot ranges holding every particle within one cell edge of any point of bin
    /// `bin` (`2 * cell + half`): the 27 cells around the cell, less the far half of the
    /// cells at `cx - 1` (for the upper half) or `cx + 1` (for the lower half). See the
    /// module docs. Ranges may be empty.
    #[inline]
    pub fn bin_neighbour_ranges(&self, bin: u32) -> [Range<usize>; 9] {
        let [cx, cy, cz] = self.coords_of_cell(bin / 2);
        let half = bin % 2;
        let nx = self.dims[0];
        // First bin of each row: the cell at cx - 1 from the given half on (whole for the
        // lower half); one past its last bin: the cell at cx + 1 up to the given half.
        let first = if cx > 0 { 2 * (cx - 1) + half } else { 2 * cx };
        let end = if cx + 1 < nx {
            2 * (cx + 1) + 1 + half
        } else {
            2 * cx + 2
        };
        self.rows_around(cy, cz, first, end)
    }

    #[inline(always)]
    fn ranges_around(&self, [cx, cy, cz]: [u32; 3]) -> [Range<usize>; 9] {
        let x0 = cx.saturating_sub(1);
        let x1 = (cx + 1).min(self.dims[0] - 1);
        self.rows_around(cy, cz, 2 * x0, 2 * (x1 + 1))
    }

    /// Slot ranges `bins first..end` of the 9 rows `(cy +- 1, cz +- 1)` (bins counted from
    /// the start of each row).
    #[inline(always)]
    fn rows_around(&self, cy: u32, cz: u32, first: u32, end: u32) -> [Range<usize>; 9] {
        let mut out: [Range<usize>; 9] = Default::default();
        let mut k = 0;
        for z in cz.saturating_sub(1)..=(cz + 1).min(self.dims[2] - 1) {
            for y in cy.saturating_sub(1)..=(cy + 1).min(self.dims[1] - 1) {
                let row = 2 * self.dims[0] * (y + self.dims[1] * z);
                out[k] = self.bin_start[(row + first) as usize] as usize
                    ..self.bin_start[(row + end) as usize] as usize;
                k += 1;
            }
        }
        out
    }

    /// Calls `f(range)` for the slot ranges of the cells within `cells` cells of the cell
    /// of `x` along each axis (`(2 cells + 1)^2` rows of up to `2 cells + 1` cells each,
    /// clamped to the grid), in slot order: every particle within `cells * cell_size()` of
    /// `x` lies in one of them. Valid after the arrays were reordered with the permutation.
    pub fn for_each_range_within(&self, x: Vec3A, cells: u32, mut f: impl FnMut(Range<usize>)) {
        let [cx, cy, cz] = self.cell_coords(x);
        let x0 = cx.saturating_sub(cells);
        let x1 = (cx + cells).min(self.dims[0] - 1);
        for z in cz.saturating_sub(cells)..=(cz + cells).min(self.dims[2] - 1) {
            for y in cy.saturating_sub(cells)..=(cy + cells).min(self.dims[1] - 1) {
                let row = 2 * self.dims[0] * (y + self.dims[1] * z);
                let range = self.bin_start[(row + 2 * x0) as usize] as usize
                    ..self.bin_start[(row + 2 * (x1 + 1)) as usize] as usize;
                if !range.is_empty() {
                    f(range);
                }
            }
        }
    }

    /// Calls `f(range)` for slot ranges that hold every particle within `radius` of `x`
    /// (and some a little farther: the caller tests the distance), in ascending slot
    /// order: the rows of cells that the ball reaches, each cut to the half cells along x
    /// that the ball's slice through the row spans. A ball of radius `2.25 h` has a
    /// seventh of the volume of the `7^3` cells that [`Grid::for_each_range_within`]
    /// visits for it. Valid after the arrays were reordered with the permutation.
    pub fn for_each_range_in_ball(&self, x: Vec3A, radius: Real, mut f: impl FnMut(Range<usize>)) {
        let q = self.cell_units(x);
        // In cell units, with a margin for the rounding of the particles' cell units.
        let r = radius * self.inv_cell_size * (1.0 + 1e-4) + 1e-4;
        let [nx, ny, nz] = self.dims;
        // Cell index of a coordinate, clamped as for the particles (`as` saturates).
        let cell = |v: Real, n: u32| (v as u32).min(n - 1);
        // Distance from `v` to row `k` of `n` along one axis; the edge rows reach to
        // infinity, as the particles clamped into them do.
        let gap = |v: Real, k: u32, n: u32| {
            if k > 0 && v < k as Real {
                k as Real - v
            } else if k + 1 < n && v > (k + 1) as Real {
                v - (k + 1) as Real
            } else {
                0.0
            }
        };
        // Bin along x (`2 cell + half`), monotonic in `v` like the particles' bins.
        let bin_x = |v: Real| {
            let c = cell(v, nx);
            2 * c + u32::from(v - c as Real >= 0.5)
        };
        for z in cell(q.z - r, nz)..=cell(q.z + r, nz) {
            let dz = gap(q.z, z, nz);
            for y in cell(q.y - r, ny)..=cell(q.y + r, ny) {
                let dy = gap(q.y, y, ny);
                let rest = r * r - dy * dy - dz * dz;
                if rest <= 0.0 {
                    continue;
                }
                let w = rest.sqrt();
                let row = 2 * nx * (y + ny * z);
                let range = self.bin_start[(row + bin_x(q.x - w)) as usize] as usize
                    ..self.bin_start[(row + bin_x(q.x + w) + 1) as usize] as usize;
                if !range.is_empty() {
                    f(range);
                }
            }
        }
    }

    fn coords_of_cell(&self, cell: u32) -> [u32; 3] {
        let [nx, ny, _] = self.dims;
        [cell % nx, (cell / nx) % ny, cell / (nx * ny)]
    }

    /// Lower and upper corner of cell `cell` (m).
    pub fn cell_bounds(&self, cell: u32) -> (Vec3A, Vec3A) {
        let [cx, cy, cz] = self.coords_of_cell(cell);
        let lo = self.origin + Vec3A::new(cx as Real, cy as Real, cz as Real) * self.cell_size;
        (lo, lo + Vec3A::splat(self.cell_size))
    }

    /// Bin (`2 * cell + half`, see the module docs) of a slot after reordering.
    #[inline(always)]
    pub fn slot_bin(&self, slot: usize) -> u32 {
        self.bin_of_slot[slot]
    }

    /// The support radius the grid was built for (m).
    pub fn support_radius(&self) -> Real {
        self.support_radius
    }

    /// Calls `f(j, x_ij, r2)` for every particle `j` (including `x` itself if it is a
    /// particle) with $r^2 = |x - x_j|^2 < h^2$, in slot order (deterministic).
    #[inline(always)]
    pub fn for_each_neighbour(
        &self,
        positions: &[Vec3A],
        x: Vec3A,
        mut f: impl FnMut(usize, Vec3A, Real),
    ) {
        let h2 = self.support_radius * self.support_radius;
        for range in self.neighbour_ranges(x) {
            let start = range.start;
            for (offset, &x_j) in positions[range].iter().enumerate() {
                let x_ij = x - x_j;
                let r2 = x_ij.length_squared();
                if r2 < h2 {
                    f(start + offset, x_ij, r2);
                }
            }
        }
    }

    /// Bytes held by the grid's arrays (for memory reports).
    pub fn heap_bytes(&self) -> usize {
        4 * (self.bin_start.capacity()
            + self.bin_of.capacity()
            + self.permutation.capacity()
            + self.bin_of_slot.capacity())
    }
}

/// Reorders `data` by `permutation` (`out[k] = data[permutation[k]]`) using `scratch`,
/// then swaps so that `data` holds the result. Runs in parallel for large arrays.
pub fn gather<T: Copy + Send + Sync>(data: &mut Vec<T>, scratch: &mut Vec<T>, permutation: &[u32]) {
    use rayon::prelude::*;
    debug_assert_eq!(data.len(), permutation.len());
    scratch.clear();
    scratch.reserve(data.len());
    let src = &data[..];
    scratch.par_extend(
        permutation
            .par_iter()
            .with_min_len(PAR_MIN)
            .map(|&k| src[k as usize]),
    );
    std::mem::swap(data, scratch);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_support::{lattice, random_points};

    /// Brute-force oracle: sorted neighbour list of every particle.
    fn brute_force(points: &[Vec3A], h: Real) -> Vec<Vec<usize>> {
        points
            .iter()
            .map(|&x| {
                (0..points.len())
                    .filter(|&j| (x - points[j]).length_squared() < h * h)
                    .collect()
            })
            .collect()
    }

    /// Neighbour lists through the grid, mapped back to the caller's original indices.
    fn via_grid(points: &[Vec3A], h: Real) -> Vec<Vec<usize>> {
        let mut grid = Grid::default();
        grid.build(points, h);
        let perm = grid.permutation().to_vec();
        let mut sorted = points.to_vec();
        gather(&mut sorted, &mut Vec::new(), &perm);
        let mut out = vec![Vec::new(); points.len()];
        for (slot, &x) in sorted.iter().enumerate() {
            let mut list = Vec::new();
            grid.for_each_neighbour(&sorted, x, |j, _, _| list.push(perm[j] as usize));
            list.sort_unstable();
            out[perm[slot] as usize] = list;
        }
        out
    }

    #[test]
    fn matches_brute_force_on_random_points() {
        for (n, seed, scale, h) in [
            (500, 1, 1.0, 0.1),
            (2000, 2, 1.0, 0.07),
            (300, 3, 0.05, 0.1),
        ] {
            let pts = random_points(n, seed, scale);
            assert_eq!(via_grid(&pts, h), brute_force(&pts, h), "n={n} seed={seed}");
        }
    }

    #[test]
    fn pairs_at_exactly_the_support_radius_are_not_neighbours() {
        // 0.25 and 0.5 are exact in binary, so the distance is exactly h.
        let h = 0.25;
        let pts = vec![
            Vec3A::ZERO,
            Vec3A::new(h, 0.0, 0.0),
            Vec3A::new(0.0, 0.0, 2.0 * h),
        ];
        let lists = via_grid(&pts, h);
        assert_eq!(lists, brute_force(&pts, h));
        assert_eq!(lists[0], vec![0]);
    }

    #[test]
    fn points_on_cell_faces_and_corners() {
        let h = 0.125;
        let pts = lattice([5, 5, 5], h * 0.5);
        assert_eq!(via_grid(&pts, h), brute_force(&pts, h));
    }

    #[test]
    fn everything_in_one_cell_one_particle_and_none() {
        let pts: Vec<Vec3A> = random_points(200, 7, 0.01);
        assert_eq!(via_grid(&pts, 0.5), brute_force(&pts, 0.5));
        let one = vec![Vec3A::new(3.0, -2.0, 1.0)];
        assert_eq!(via_grid(&one, 0.1), vec![vec![0]]);
        assert!(via_grid(&[], 0.1).is_empty());
    }

    #[test]
    fn particles_far_apart_coarsen_the_grid_but_stay_exact() {
        let mut pts = random_points(300, 11, 0.5);
        pts.push(Vec3A::new(1.0e6, -3.0e6, 2.0e5));
        pts.push(Vec3A::new(1.0e6 + 0.01, -3.0e6, 2.0e5));
        let mut grid = Grid::default();
        grid.build(&pts, 0.1);
        assert!(grid.cell_size() > 0.1);
        let cells: usize = grid.dims().iter().map(|&d| d as usize).product();
        assert!(cells <= Grid::max_cells(pts.len()));
        assert_eq!(via_grid(&pts, 0.1), brute_force(&pts, 0.1));
    }

    #[test]
    fn a_ball_query_finds_every_particle_within_its_radius_in_slot_order() {
        let pts = random_points(3000, 7, 1.0);
        let mut grid = Grid::default();
        grid.build(&pts, 0.08);
        let perm = grid.permutation().to_vec();
        let mut sorted = pts.clone();
        gather(&mut sorted, &mut Vec::new(), &perm);
        // Centres inside, on the edge of and outside the grid; radii below, at and above
        // a cell.
        let centres = random_points(40, 8, 1.6)
            .into_iter()
            .map(|c| c - Vec3A::splat(0.3))
            .chain(sorted.iter().step_by(97).copied());
        for (k, c) in centres.enumerate() {
            let radius = [0.05, 0.08, 0.18, 0.3][k % 4];
            let mut found = Vec::new();
            grid.for_each_range_in_ball(c, radius, |r| found.extend(r));
            assert!(found.windows(2).all(|w| w[0] < w[1]), "slot order at {c}");
            let within: Vec<usize> = (0..sorted.len())
                .filter(|&j| (sorted[j] - c).length_squared() < radius * radius)
                .collect();
            let missed: Vec<&usize> = within.iter().filter(|j| !found.contains(j)).collect();
            assert!(
                missed.is_empty(),
                "ball at {c}, r {radius}: missed {missed:?}"
            );
            // The cut rows scan less than the cube of cells around the ball.
            let cells = (radius / grid.cell_size()).ceil() as u32;
            let mut cube = 0;
            grid.for_each_range_within(c, cells, |r| cube += r.len());
            assert!(found.len() <= cube);
        }
    }

    #[test]
    fn permutation_sorts_by_bin_and_is_a_bijection() {
        let pts = random_points(1000, 5, 1.0);
        let mut grid = Grid::default();
        grid.build(&pts, 0.1);
        let mut seen = vec![false; pts.len()];
        for &p in grid.permutation() {
            assert!(!seen[p as usize]);
            seen[p as usize] = true;
        }
        let bins: Vec<u32> = grid
            .permutation()
            .iter()
            .map(|&p| grid.bin_of[p as usize])
            .collect();
        assert!(bins.windows(2).all(|w| w[0] <= w[1]));
        // The bin says which half of its cell along x the point is in.
        for (slot, &p) in grid.permutation().iter().enumerate() {
            let x = pts[p as usize];
            let (lo, hi) = grid.cell_bounds(grid.slot_bin(slot) / 2);
            let upper = x.x >= 0.5 * (lo.x + hi.x);
            assert_eq!(grid.slot_bin(slot) % 2 == 1, upper, "slot {slot} at {x}");
        }
    }
}
