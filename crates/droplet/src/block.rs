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

/// Width of the SIMD lanes of both neighbour passes: 4 f32, one SSE register (the
/// baseline x86-64 target). With 8 lanes (two SSE registers per value) the loops ran out
/// of the 16 vector registers and spilled (accumulators, splatted coordinates) to the
/// stack in every iteration; see docs/performance.md.
pub const LANES: usize = 4;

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
    /// Compaction scratch of the density pass (offsets into the block): `LANES` entries
    /// longer than the block, so each chunk may write all its lanes past those found.
    scratch: Vec<u16>,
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
        let ranges = grid.cell_neighbour_ranges(cell);
        let total: usize = ranges.iter().map(|r| r.len()).sum();
        let padded = total.next_multiple_of(LANES);
        for buf in [&mut self.x, &mut self.y, &mut self.z] {
            buf.resize(padded, FAR);
            buf[total..].fill(FAR);
        }
        self.slots.resize(padded, 0);
        self.slots[total..].fill(0);
        // One pass per range over slices cut to its length (no capacity checks or bounds
        // checks in the copy: the `extend` version cost ~22 instructions per candidate).
        let mut k = 0;
        for range in ranges {
            let n = range.len();
            let source = &positions[range.clone()];
            let xs = self.x[k..k + n].iter_mut();
            let ys = self.y[k..k + n].iter_mut();
            let zs = self.z[k..k + n].iter_mut();
            let slots = self.slots[k..k + n].iter_mut().zip(range.clone());
            for ((((p, x), y), z), (slot, j)) in source.iter().zip(xs).zip(ys).zip(zs).zip(slots) {
                (*x, *y, *z, *slot) = (p.x, p.y, p.z, j as u32);
            }
            k += n;
        }
        self.scratch.resize(self.slots.len() + LANES, 0);
    }

    /// Forgets the loaded cell (call when positions change).
    pub fn invalidate(&mut self) {
        self.cell = u32::MAX;
    }

    /// For a particle at `x_i`: returns $\sum_k (h^2 - r_k^2)_+^3$ over the block (the poly6
    /// sum without its constant) and appends the slots of the candidates with
    /// $r_k < h$ (itself included) to `out`, in block order. One branch-free SIMD pass
    /// over the candidates (`wide::f32x4`) and a table-driven compaction of each mask.
    #[inline]
    pub fn poly6_sum_and_neighbours(&mut self, x_i: Vec3A, h2: Real, out: &mut Vec<u32>) -> Real {
        // Compaction ("left packing") of the lanes inside h: `PACK[mask]` holds the lane
        // numbers of the set bits of `mask` as four u16 in one u64, so one chunk's offsets
        // within the block go out as one 8-byte store, whatever the mask, and the count
        // advances by `PACK_COUNT[mask]`. Per-lane compaction (a store and a bit test per
        // candidate) cost more than the SIMD distance test itself. Blocks too long for u16
        // offsets (degenerate, everything in a few cells) take a per-lane loop; the two
        // loops are separate so that the fast one contains no call (a possible `Vec::push`
        // reallocation in the same loop kept the coordinates and pointers on the stack).
        let (x, y, z, slots) = (&self.x, &self.y, &self.z, &self.slots);
        if slots.len() > usize::from(u16::MAX) {
            return scan_block(x, y, z, x_i, h2, |c, mut mask| {
                while mask != 0 {
                    out.push(slots[c * LANES + mask.trailing_zeros() as usize]);
                    mask &= mask - 1;
                }
            });
        }
        let bytes: &mut [u8] = bytemuck::cast_slice_mut(&mut self.scratch[..]);
        let mut found = 0usize;
        let mut base = 0u64;
        const STEP: u64 = LANES as u64 * 0x0001_0001_0001_0001;
        let sum = scan_block(x, y, z, x_i, h2, |_, mask| {
            bytes[2 * found..2 * found + 8].copy_from_slice(&(PACK[mask] + base).to_le_bytes());
            found += usize::from(PACK_COUNT[mask]);
            base += STEP;
        });
        out.extend(
            self.scratch[..found]
                .iter()
                .map(|&offset| slots[usize::from(offset)]),
        );
        sum
    }
}

/// The SIMD pass of [`CellBlock::poly6_sum_and_neighbours`] over padded SoA candidates:
/// returns $\sum_k (h^2 - r_k^2)_+^3$ and calls `chunk(c, mask)` for each chunk `c` of
/// `LANES` candidates with the bits of the lanes inside $h$ (`wide::f32x4`).
#[inline(always)]
fn scan_block(
    x: &[Real],
    y: &[Real],
    z: &[Real],
    x_i: Vec3A,
    h2: Real,
    mut chunk: impl FnMut(usize, usize),
) -> Real {
    use wide::f32x4;
    let (xi, yi, zi, h2v) = (
        f32x4::splat(x_i.x),
        f32x4::splat(x_i.y),
        f32x4::splat(x_i.z),
        f32x4::splat(h2),
    );
    let mut acc = f32x4::ZERO;
    let chunks = x
        .chunks_exact(LANES)
        .zip(y.chunks_exact(LANES))
        .zip(z.chunks_exact(LANES));
    for (c, ((xs, ys), zs)) in chunks.enumerate() {
        let dx = xi - f32x4::from(<[Real; LANES]>::try_from(xs).unwrap());
        let dy = yi - f32x4::from(<[Real; LANES]>::try_from(ys).unwrap());
        let dz = zi - f32x4::from(<[Real; LANES]>::try_from(zs).unwrap());
        let r2 = dx * dx + dy * dy + dz * dz;
        let d = (h2v - r2).fast_max(f32x4::ZERO);
        acc += d * d * d;
        chunk(c, r2.simd_lt(h2v).to_bitmask() as usize & 0xf);
    }
    acc.reduce_add()
}

/// Left-packing table: for each 4-bit mask, the lane numbers of its set bits in order, as
/// u16 in one little-endian u64 (unused places 0). See `poly6_sum_and_neighbours`.
const PACK: [u64; 16] = {
    let mut t = [0u64; 16];
    let mut m = 0;
    while m < 16 {
        let (mut lane, mut k) = (0, 0);
        while lane < 4 {
            if (m >> lane) & 1 == 1 {
                t[m] |= (lane as u64) << (16 * k);
                k += 1;
            }
            lane += 1;
        }
        m += 1;
    }
    t
};

/// Number of set bits of each 4-bit mask (baseline x86-64 has no `popcnt`).
const PACK_COUNT: [u8; 16] = [0, 1, 1, 2, 1, 2, 2, 3, 1, 2, 2, 3, 2, 3, 3, 4];

/// Gathers 4 vectors `v[j]` into lane-wise x, y and z by one 4 x 4 transpose.
#[inline(always)]
pub fn gather_lanes(v: &[Vec3A], j: &[usize; LANES]) -> [wide::f32x4; 3] {
    use wide::f32x4;
    let row = |k: usize| f32x4::from(v[j[k]].extend(0.0).to_array());
    let [x, y, z, _] = f32x4::transpose([row(0), row(1), row(2), row(3)]);
    [x, y, z]
}

/// Gathers 4 scalars `s[j]` into one vector.
#[inline(always)]
pub fn gather_scalars(s: &[Real], j: &[usize; LANES]) -> wide::f32x4 {
    wide::f32x4::from([s[j[0]], s[j[1]], s[j[2]], s[j[3]]])
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `n` pseudo-random points in the cube `[0, scale)^3` (a fixed LCG), binned and sorted
    /// into cell order: `(grid, sorted points)`.
    fn sorted_points(seed: u64, n: usize, scale: Real, h: Real) -> (Grid, Vec<Vec3A>) {
        let mut s = seed;
        let mut next = move || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (s >> 40) as Real / (1u64 << 24) as Real
        };
        let pts: Vec<Vec3A> = (0..n)
            .map(|_| Vec3A::new(next(), next(), next()) * scale)
            .collect();
        let mut grid = Grid::default();
        grid.build(&pts, h);
        let mut sorted = pts;
        crate::grid::gather(&mut sorted, &mut Vec::new(), grid.permutation());
        (grid, sorted)
    }

    #[test]
    fn blocks_hold_every_neighbour_of_every_particle_of_the_cell() {
        let h = 0.08;
        let (grid, sorted) = sorted_points(99, 3000, 1.0, h);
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

    #[test]
    fn blocks_longer_than_u16_offsets_still_find_every_neighbour() {
        // 70,000 points inside one small cube: one block of more candidates than a u16
        // offset can address (the per-lane fallback of the compaction).
        let h = 0.1;
        let (grid, sorted) = sorted_points(7, 70_000, 0.05, h);
        let mut block = CellBlock::default();
        for i in [0, 12_345, 69_999] {
            block.load(&grid, &sorted, grid.slot_cell(i));
            assert!(block.slots.len() > usize::from(u16::MAX));
            let mut list = Vec::new();
            block.poly6_sum_and_neighbours(sorted[i], h * h, &mut list);
            list.sort_unstable();
            let mut reference = Vec::new();
            grid.for_each_neighbour(&sorted, sorted[i], |j, _, _| reference.push(j as u32));
            reference.sort_unstable();
            assert_eq!(list, reference, "particle {i}");
        }
    }
}
