//! Neighbour blocks: the candidate neighbours of one grid cell, copied into contiguous
//! structure-of-arrays buffers so that the neighbour loops of all particles of that cell
//! run over plain `f32` slices the compiler can vectorise.
//!
//! Why (measured, see docs/performance.md): iterating the 27 cells per particle with a
//! branch per candidate spent most of its time on mispredicted `r < h` tests (only ~12 % of
//! the candidates are neighbours). A block is built once per cell and shared by the ~8-10
//! particles of that cell. The density pass runs branch-free in `LANES`-wide SIMD over the
//! block and records each particle's true neighbours, which the force pass reuses (cached
//! neighbour lists). Dropping candidates farther than `h` from the cell's box when the
//! block is built shortens the SIMD loop by a quarter but cost as many instructions as it
//! saved (callgrind: 1.101e9 vs 1.092e9 for the same run), so blocks hold all 27 cells.

use crate::Real;
use crate::grid::Grid;
use glam::Vec3A;

/// Width of the lane-wise accumulators (f32 lanes of one AVX register; two SSE registers).
pub const LANES: usize = 8;

/// Coordinate used to pad blocks to a multiple of `LANES`: far from any particle, and its
/// square stays finite in f32.
const FAR: Real = 1.0e15;

/// Candidate neighbours of one cell; see the module docs.
#[derive(Clone, Debug)]
pub struct CellBlock {
    cell: u32,
    /// Slot of each candidate (padding entries repeat slot 0 and are never neighbours).
    pub slots: Vec<u32>,
    /// Candidate x coordinates, padded to a multiple of `LANES`.
    pub x: Vec<Real>,
    /// Candidate y coordinates.
    pub y: Vec<Real>,
    /// Candidate z coordinates.
    pub z: Vec<Real>,
    /// Compaction scratch of the density pass: one entry longer than the block, so the
    /// branch-free compaction may always write one slot past the neighbours found.
    scratch: Vec<u32>,
}

impl Default for CellBlock {
    fn default() -> Self {
        Self {
            cell: u32::MAX,
            slots: Vec::new(),
            x: Vec::new(),
            y: Vec::new(),
            z: Vec::new(),
            scratch: Vec::new(),
        }
    }
}

impl CellBlock {
    /// Makes this block hold the candidates of `cell` (no-op if it already does).
    pub fn load(&mut self, grid: &Grid, positions: &[Vec3A], cell: u32) {
        if cell == self.cell {
            return;
        }
        self.cell = cell;
        self.slots.clear();
        self.x.clear();
        self.y.clear();
        self.z.clear();
        for range in grid.cell_neighbour_ranges(cell) {
            let candidates = &positions[range.clone()];
            self.slots.extend(range.map(|j| j as u32));
            self.x.extend(candidates.iter().map(|p| p.x));
            self.y.extend(candidates.iter().map(|p| p.y));
            self.z.extend(candidates.iter().map(|p| p.z));
        }
        while !self.x.len().is_multiple_of(LANES) {
            self.slots.push(0);
            self.x.push(FAR);
            self.y.push(FAR);
            self.z.push(FAR);
        }
        self.scratch.resize(self.slots.len() + 1, 0);
    }

    /// Forgets the loaded cell (call when positions change).
    pub fn invalidate(&mut self) {
        self.cell = u32::MAX;
    }

    /// For a particle at `x_i`: returns $\sum_k (h^2 - r_k^2)_+^3$ over the block (the poly6
    /// sum without its constant) and appends the slots of the candidates with
    /// $r_k < h$ (itself included) to `out`, in block order. One branch-free SIMD pass
    /// over the candidates (`wide::f32x8`); only the compaction of the mask is scalar.
    #[inline]
    pub fn poly6_sum_and_neighbours(&mut self, x_i: Vec3A, h2: Real, out: &mut Vec<u32>) -> Real {
        use wide::f32x8;
        let (xi, yi, zi, h2v) = (
            f32x8::splat(x_i.x),
            f32x8::splat(x_i.y),
            f32x8::splat(x_i.z),
            f32x8::splat(h2),
        );
        let mut acc = f32x8::ZERO;
        // Compaction without a branch per lane and without a call in the loop (a `Vec::push`
        // may reallocate, which made the compiler spill every SIMD register around it): each
        // lane's slot is written at the next free place and the count advances by its bit.
        let buf = &mut self.scratch[..];
        let mut found = 0usize;
        let chunks = self
            .x
            .chunks_exact(LANES)
            .zip(self.y.chunks_exact(LANES))
            .zip(self.z.chunks_exact(LANES))
            .zip(self.slots.chunks_exact(LANES));
        for (((xs, ys), zs), slots) in chunks {
            let dx = xi - f32x8::from(<[Real; LANES]>::try_from(xs).unwrap());
            let dy = yi - f32x8::from(<[Real; LANES]>::try_from(ys).unwrap());
            let dz = zi - f32x8::from(<[Real; LANES]>::try_from(zs).unwrap());
            let r2 = dx * dx + dy * dy + dz * dz;
            let d = (h2v - r2).fast_max(f32x8::ZERO);
            acc += d * d * d;
            let mask = r2.simd_lt(h2v).to_bitmask();
            for (l, &slot) in slots.iter().enumerate() {
                buf[found] = slot;
                found += ((mask >> l) & 1) as usize;
            }
        }
        out.extend_from_slice(&buf[..found]);
        acc.reduce_add()
    }
}

/// Gathers `LANES` vectors `v[j]` into lane-wise x, y and z (`LANES` = 8): the vectors
/// are loaded whole (a `Vec3A` is one 16-byte register) and turned into lanes by two 4 x 4
/// transposes, instead of 24 scalar loads into a buffer that the vector loads then read
/// back (store forwarding cannot serve a wide load from narrow stores: measured in
/// docs/performance.md).
#[inline(always)]
pub fn gather_lanes(v: &[Vec3A], j: &[usize; LANES]) -> [wide::f32x8; 3] {
    use wide::{f32x4, f32x8};
    let row = |k: usize| f32x4::from(v[j[k]].extend(0.0).to_array());
    let [x0, y0, z0, _] = f32x4::transpose([row(0), row(1), row(2), row(3)]);
    let [x1, y1, z1, _] = f32x4::transpose([row(4), row(5), row(6), row(7)]);
    let join = |a: f32x4, b: f32x4| bytemuck::cast::<[f32x4; 2], f32x8>([a, b]);
    [join(x0, x1), join(y0, y1), join(z0, z1)]
}

/// Gathers `LANES` scalars `s[j]` into one vector.
#[inline(always)]
pub fn gather_scalars(s: &[Real], j: &[usize; LANES]) -> wide::f32x8 {
    // Written out: `j.map(..)` was not inlined (a call in the loop spills every register).
    wide::f32x8::from([
        s[j[0]], s[j[1]], s[j[2]], s[j[3]], s[j[4]], s[j[5]], s[j[6]], s[j[7]],
    ])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn blocks_hold_every_neighbour_of_every_particle_of_the_cell() {
        let mut s = 99u64;
        let mut next = move || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (s >> 40) as Real / (1u64 << 24) as Real
        };
        let pts: Vec<Vec3A> = (0..3000)
            .map(|_| Vec3A::new(next(), next(), next()))
            .collect();
        let h = 0.08;
        let mut grid = Grid::default();
        grid.build(&pts, h);
        let mut sorted = pts.clone();
        crate::grid::gather(&mut sorted, &mut Vec::new(), grid.permutation());
        let mut block = CellBlock::default();
        let mut list = Vec::new();
        for (i, &x) in sorted.iter().enumerate() {
            block.load(&grid, &sorted, grid.slot_cell(i));
            list.clear();
            let lanes = block.poly6_sum_and_neighbours(x, h * h, &mut list) as f64;
            let mut from_block = list.clone();
            from_block.sort_unstable();
            let mut reference = Vec::new();
            grid.for_each_neighbour(&sorted, x, |j, _, _| reference.push(j as u32));
            reference.sort_unstable();
            assert_eq!(from_block, reference, "particle {i}");
            let sum: f64 = reference
                .iter()
                .map(|&j| ((h * h - (x - sorted[j as usize]).length_squared()) as f64).powi(3))
                .sum();
            assert!((lanes - sum).abs() <= 1e-5 * sum, "{lanes} vs {sum}");
        }
    }
}
