//! Neighbour blocks: the candidate neighbours of one grid bin (a cell's half along x, see
//! `grid`), copied into contiguous structure-of-arrays buffers so that the neighbour loops
//! of all particles of that bin run over plain `f32` slices the compiler can vectorise.
//!
//! Why (measured, see docs/performance.md): iterating the 27 cells per particle with a
//! branch per candidate spent most of its time on mispredicted `r < h` tests (only ~12 % of
//! the candidates are neighbours). A block is built once per bin and shared by the ~4-5
//! particles of that bin. The density pass runs branch-free in `LANES`-wide SIMD over the
//! block and records each particle's true neighbours, which the force pass reuses (cached
//! neighbour lists). Blocks per bin instead of per cell hold 2.5 cells per row instead of
//! 3 (the far half of one side cell cannot be in range), which costs a second block copy
//! per cell and saves a sixth of the SIMD tests. Dropping candidates farther than `h`
//! from the cell's box when the block is built shortened the SIMD loop by a quarter but
//! cost as many instructions as it saved (callgrind: 1.101e9 vs 1.092e9 for the same run).

use crate::Real;
use crate::grid::Grid;
use glam::Vec3A;

/// Width of the SIMD lanes of both neighbour passes: 4 f32, one SSE register (the
/// baseline x86-64 target). With 8 lanes (two SSE registers per value) the loops ran out
/// of the 16 vector registers and spilled (accumulators, splatted coordinates) to the
/// stack in every iteration; see docs/performance.md.
pub const LANES: usize = 4;

/// Largest block the fast compaction handles (its offsets are u16; `2 * OFFSETS` is also
/// the byte mask of its stores, so `OFFSETS + 1` is a power of two). Blocks hold ~200-300
/// candidates at 30-40 neighbours; larger ones (particles packed into a few cells) take
/// the per-lane loop. 4096 keeps the scratch at 8 KiB (a block is made per rayon task;
/// 65,536 measured the same).
const OFFSETS: usize = 4095;

/// Length of the compaction scratch: every offset and `LANES` more.
const SCRATCH: usize = OFFSETS + 1 + LANES;

/// Coordinate used to pad blocks to a multiple of `LANES`: far from any particle, and its
/// square stays finite in f32.
const FAR: Real = 1.0e15;

/// Candidate neighbours of one grid bin; see the module docs.
#[derive(Clone, Debug)]
pub struct CellBlock {
    bin: u32,
    /// Slot of each candidate (padding entries repeat slot 0 and are never neighbours).
    pub slots: Vec<u32>,
    /// Candidate x coordinates, padded to a multiple of `LANES`.
    pub x: Vec<Real>,
    /// Candidate y coordinates.
    pub y: Vec<Real>,
    /// Candidate z coordinates.
    pub z: Vec<Real>,
    /// Compaction scratch of the density pass (offsets into the block): room for every
    /// offset and `LANES` more, so each chunk may write all its lanes past those found.
    /// Allocated on first use.
    scratch: Vec<u16>,
}

impl Default for CellBlock {
    fn default() -> Self {
        Self {
            bin: u32::MAX,
            slots: Vec::new(),
            x: Vec::new(),
            y: Vec::new(),
            z: Vec::new(),
            scratch: Vec::new(),
        }
    }
}

/// A few [`CellBlock`]s of one grid, kept by bin and reused least recently used first: for
/// the boundary particles' grid, whose bins do not line up with the fluid's. The fluid's
/// particles come bin by bin (a half cell), and the up to 8 boundary bins under one fluid
/// bin alternate from particle to particle in slot order, so a single block reloaded for
/// most particles near a wall.
#[derive(Clone, Debug, Default)]
pub struct BlockCache {
    blocks: [CellBlock; BlockCache::WAYS],
    /// When each block was last used (a counter of [`Self::get`] calls).
    used: [u64; BlockCache::WAYS],
    clock: u64,
}

impl BlockCache {
    /// Blocks kept: the bins of a 2 x 2 x 2 neighbourhood.
    pub const WAYS: usize = 8;

    /// The block of `bin` of `grid` over `positions`: a kept one, or the least recently
    /// used one reloaded.
    #[inline]
    pub fn get(&mut self, grid: &Grid, positions: &[Vec3A], bin: u32) -> &mut CellBlock {
        self.clock += 1;
        let k = match self.blocks.iter().position(|b| b.bin == bin) {
            Some(k) => k,
            None => {
                let k = (0..Self::WAYS).min_by_key(|&k| self.used[k]).unwrap_or(0);
                self.blocks[k].load(grid, positions, bin);
                k
            }
        };
        self.used[k] = self.clock;
        &mut self.blocks[k]
    }
}

impl CellBlock {
    /// Makes this block hold the candidates of grid bin `bin` (no-op if it already does).
    pub fn load(&mut self, grid: &Grid, positions: &[Vec3A], bin: u32) {
        if bin == self.bin {
            return;
        }
        self.bin = bin;
        let ranges = grid.bin_neighbour_ranges(bin);
        let total: usize = ranges.iter().map(|r| r.len()).sum();
        let padded = total.next_multiple_of(LANES);
        // Whole chunks of `LANES` are copied, past each range's end where the positions
        // allow (the next range, or the padding, overwrites the extra entries), so the
        // buffers have one chunk of room beyond the padded length until the end.
        let room = padded + LANES;
        for buf in [&mut self.x, &mut self.y, &mut self.z] {
            buf.resize(room, FAR);
        }
        self.slots.resize(room, 0);
        let mut k = 0;
        for range in ranges {
            let n = range.len();
            let rounded_up = n.next_multiple_of(LANES);
            let whole = if range.start + rounded_up <= positions.len() {
                rounded_up
            } else {
                n - n % LANES
            };
            self.copy_chunks(&positions[range.start..range.start + whole], k, range.start);
            // What the whole chunks left (nothing when they ran past the end).
            let tail = (range.start + whole).min(range.end)..range.end;
            for (j, p) in tail.clone().zip(&positions[tail]) {
                let at = k + j - range.start;
                (self.x[at], self.y[at], self.z[at], self.slots[at]) = (p.x, p.y, p.z, j as u32);
            }
            k += n;
        }
        for buf in [&mut self.x, &mut self.y, &mut self.z] {
            buf[total..padded].fill(FAR);
            buf.truncate(padded);
        }
        self.slots[total..padded].fill(0);
        self.slots.truncate(padded);
        if self.slots.len() <= OFFSETS && self.scratch.len() != SCRATCH {
            self.scratch = vec![0; SCRATCH];
        }
    }

    /// Copies `source` (a whole number of chunks, whose first slot is `first_slot`) into the
    /// buffers from entry `at` on: each chunk of 4 positions is one 4 x 4 transpose and
    /// four vector stores (the scalar copy cost ~10 instructions per candidate, and a
    /// scalar remainder of up to 4 per range).
    #[inline(always)]
    fn copy_chunks(&mut self, source: &[Vec3A], at: usize, first_slot: usize) {
        use wide::{f32x4, u32x4};
        let m = source.len();
        let iota = u32x4::from([0, 1, 2, 3]);
        let xs = self.x[at..at + m].chunks_exact_mut(LANES);
        let ys = self.y[at..at + m].chunks_exact_mut(LANES);
        let zs = self.z[at..at + m].chunks_exact_mut(LANES);
        let slots = self.slots[at..at + m].chunks_exact_mut(LANES);
        let rows = source.chunks_exact(LANES);
        for (c, ((((p, x), y), z), s)) in rows.zip(xs).zip(ys).zip(zs).zip(slots).enumerate() {
            let row = |k: usize| f32x4::from(p[k].extend(0.0).to_array());
            let [px, py, pz, _] = f32x4::transpose([row(0), row(1), row(2), row(3)]);
            x.copy_from_slice(&px.to_array());
            y.copy_from_slice(&py.to_array());
            z.copy_from_slice(&pz.to_array());
            let slot = u32x4::splat((first_slot + c * LANES) as u32) + iota;
            s.copy_from_slice(&slot.to_array());
        }
    }

    /// For a particle at `x_i`: returns $\sum_k (h^2 - r_k^2)_+^3$ over the block (the poly6
    /// sum without its constant) and appends the slots of the candidates with
    /// $r_k < h$ (itself included) to `out`, in block order. One branch-free SIMD pass
    /// over the candidates (`wide::f32x4`) and a table-driven compaction of each mask.
    #[inline]
    pub fn poly6_sum_and_neighbours(&mut self, x_i: Vec3A, h2: Real, out: &mut Vec<u32>) -> Real {
        let h2v = wide::f32x4::splat(h2);
        self.sum_and_neighbours(x_i, h2, out, |r2| {
            let d = (h2v - r2).fast_max(wide::f32x4::ZERO);
            d * d * d
        })
    }

    /// As [`CellBlock::poly6_sum_and_neighbours`] for the cubic spline: returns
    /// $\sum_k f(r_k / h)$, the sum without its constant $8/(\pi h^3)$
    /// ([`crate::kernel::CubicSpline`]). The spline needs $r$, a square root per pair, so
    /// it is summed over the neighbours found, not over every candidate of the block (a
    /// sixth of them are neighbours at h = 2 spacings).
    #[inline]
    pub fn cubic_sum_and_neighbours(&mut self, x_i: Vec3A, h: Real, out: &mut Vec<u32>) -> Real {
        use wide::f32x4;
        let kernel = crate::kernel::CubicSpline::new(h);
        let spline = |r2: f32x4| kernel.shape_lanes(r2.sqrt());
        if self.slots.len() > OFFSETS {
            return self.sum_and_neighbours(x_i, h * h, out, spline);
        }
        let before = out.len();
        self.sum_and_neighbours(x_i, h * h, out, |_| f32x4::ZERO);
        let found = &self.scratch[..out.len() - before];
        let (xi, yi, zi) = (
            f32x4::splat(x_i.x),
            f32x4::splat(x_i.y),
            f32x4::splat(x_i.z),
        );
        let (x, y, z) = (&self.x, &self.y, &self.z);
        let lanes = |o: &[u16; LANES], c: &[Real]| {
            f32x4::from(std::array::from_fn::<Real, LANES, _>(|l| {
                c[usize::from(o[l])]
            }))
        };
        let mut acc = f32x4::ZERO;
        let whole = found.chunks_exact(LANES);
        let rest = whole.remainder();
        for o in whole {
            let o: &[u16; LANES] = o.try_into().expect("chunks of LANES");
            let (dx, dy, dz) = (xi - lanes(o, x), yi - lanes(o, y), zi - lanes(o, z));
            acc += spline(dx * dx + dy * dy + dz * dz);
        }
        let mut sum = acc.reduce_add();
        if !rest.is_empty() {
            let r2: [Real; LANES] = std::array::from_fn(|l| {
                rest.get(l).map_or(FAR, |&o| {
                    let o = usize::from(o);
                    let (dx, dy, dz) = (x_i.x - x[o], x_i.y - y[o], x_i.z - z[o]);
                    dx * dx + dy * dy + dz * dz
                })
            });
            sum += spline(f32x4::from(r2)).reduce_add();
        }
        sum
    }

    /// For a point `x_i` and a block of weighted particles (boundary particles with their
    /// volumes): returns $\sum_k w_k\,$`shape`$(r_k^2)$ over the candidates with
    /// $r_k < h$ and appends their slots to `out`, in block order. The neighbours are found
    /// by the same SIMD pass as [`CellBlock::poly6_sum_and_neighbours`]; the weighted sum then
    /// runs over those found, four at a time (`positions` and `weights` by slot).
    /// `shape` must vanish at $r^2 \ge h^2$ only where no candidate lies, since it is
    /// evaluated on the neighbours found and on padding lanes of weight zero.
    #[inline]
    pub fn weighted_sum_and_neighbours(
        &mut self,
        x_i: Vec3A,
        h2: Real,
        (positions, weights): (&[Vec3A], &[Real]),
        out: &mut Vec<u32>,
        shape: impl Fn(wide::f32x4) -> wide::f32x4,
    ) -> Real {
        use wide::f32x4;
        let before = out.len();
        self.sum_and_neighbours(x_i, h2, out, |_| f32x4::ZERO);
        let found = &out[before..];
        let xi = splat_lanes(x_i);
        let mut acc = f32x4::ZERO;
        let whole = found.chunks_exact(LANES);
        let rest = whole.remainder();
        for four in whole {
            let j: [usize; LANES] = std::array::from_fn(|l| four[l] as usize);
            let [dx, dy, dz] = difference_lanes(&xi, positions, &j);
            acc += gather_scalars(weights, &j) * shape(dx * dx + dy * dy + dz * dz);
        }
        let mut sum = acc.reduce_add();
        if !rest.is_empty() {
            let (r2, w): ([Real; LANES], [Real; LANES]) = (
                std::array::from_fn(|l| {
                    rest.get(l)
                        .map_or(0.0, |&k| (x_i - positions[k as usize]).length_squared())
                }),
                std::array::from_fn(|l| rest.get(l).map_or(0.0, |&k| weights[k as usize])),
            );
            sum += (f32x4::from(w) * shape(f32x4::from(r2))).reduce_add();
        }
        sum
    }

    /// The shared body: `weight(r2)` per lane (zero beyond the support).
    #[inline(always)]
    fn sum_and_neighbours(
        &mut self,
        x_i: Vec3A,
        h2: Real,
        out: &mut Vec<u32>,
        weight: impl Fn(wide::f32x4) -> wide::f32x4,
    ) -> Real {
        // Compaction ("left packing") of the lanes inside h: `PACK[mask]` holds the lane
        // numbers of the set bits of `mask` as four u16 in one u64, so one chunk's offsets
        // within the block go out as one 8-byte store, whatever the mask, and the count
        // advances by `PACK_COUNT[mask]`. Per-lane compaction (a store and a bit test per
        // candidate) cost more than the SIMD distance test itself. Blocks too long for u16
        // offsets (degenerate, everything in a few cells) take a per-lane loop; the two
        // loops are separate so that the fast one contains no call (a possible `Vec::push`
        // reallocation in the same loop kept the coordinates and pointers on the stack).
        let (x, y, z, slots) = (&self.x, &self.y, &self.z, &self.slots);
        if slots.len() > OFFSETS {
            return scan_block(x, y, z, x_i, h2, &weight, |c, mut mask| {
                while mask != 0 {
                    out.push(slots[c * LANES + mask.trailing_zeros() as usize]);
                    mask &= mask - 1;
                }
            });
        }
        // A fixed-size array and a masked index (the mask never changes it: `found` counts
        // candidates of a block of at most `OFFSETS`) let the compiler see that every
        // 8-byte store is in bounds: the bounds check was 6 of the loop's 41 instructions.
        let bytes: &mut [u8; 2 * SCRATCH] = bytemuck::cast_slice_mut(&mut self.scratch[..])
            .try_into()
            .expect("scratch allocated by load");
        let mut found = 0usize;
        let mut base = 0u64;
        const STEP: u64 = LANES as u64 * 0x0001_0001_0001_0001;
        let sum = scan_block(x, y, z, x_i, h2, &weight, |_, mask| {
            let at = (2 * found) & (2 * OFFSETS);
            bytes[at..at + 8].copy_from_slice(&(PACK[mask] + base).to_le_bytes());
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
/// returns $\sum_k$ `weight`$(r_k^2)$ over the lanes inside $h$ and calls `chunk(c, mask)`
/// for each chunk `c` of `LANES` candidates with the bits of those lanes (`wide::f32x4`).
#[inline(always)]
fn scan_block(
    x: &[Real],
    y: &[Real],
    z: &[Real],
    x_i: Vec3A,
    h2: Real,
    weight: &impl Fn(wide::f32x4) -> wide::f32x4,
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
        // The weights vanish beyond the support (and on the far padding lanes).
        acc += weight(r2);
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

/// `x_i` splatted into lane-wise x, y and z.
#[inline(always)]
pub fn splat_lanes(x_i: Vec3A) -> [wide::f32x4; 3] {
    use wide::f32x4;
    [
        f32x4::splat(x_i.x),
        f32x4::splat(x_i.y),
        f32x4::splat(x_i.z),
    ]
}

/// The differences $x_i - x_j$ for the 4 slots `j`, lane-wise (`x_i` from [`splat_lanes`]).
#[inline(always)]
pub fn difference_lanes(
    x_i: &[wide::f32x4; 3],
    x: &[Vec3A],
    j: &[usize; LANES],
) -> [wide::f32x4; 3] {
    let [xj, yj, zj] = gather_lanes(x, j);
    [x_i[0] - xj, x_i[1] - yj, x_i[2] - zj]
}

/// Gathers 4 scalars `s[j]` into one vector.
#[inline(always)]
pub fn gather_scalars(s: &[Real], j: &[usize; LANES]) -> wide::f32x4 {
    wide::f32x4::from([s[j[0]], s[j[1]], s[j[2]], s[j[3]]])
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_support::{lattice, lcg, random_points};

    /// `points` binned and sorted into cell order: `(grid, sorted points)`.
    fn sorted(points: Vec<Vec3A>, h: Real) -> (Grid, Vec<Vec3A>) {
        let mut grid = Grid::default();
        grid.build(&points, h);
        let mut sorted = points;
        crate::grid::gather(&mut sorted, &mut Vec::new(), grid.permutation());
        (grid, sorted)
    }

    /// `n` pseudo-random points in the cube `[0, scale)^3` (a fixed LCG), sorted.
    fn sorted_points(seed: u64, n: usize, scale: Real, h: Real) -> (Grid, Vec<Vec3A>) {
        sorted(random_points(n, seed, scale), h)
    }

    /// Every particle's block finds exactly its neighbours of the full 27-cell search, and
    /// the poly6 sum over them. Returns the block sizes and the 27-cell candidate counts,
    /// summed over the particles.
    fn assert_blocks_match(grid: &Grid, sorted: &[Vec3A], h: Real) -> (usize, usize) {
        let mut block = CellBlock::default();
        let mut list = Vec::new();
        let (mut blocks, mut all_27) = (0, 0);
        for (i, &x) in sorted.iter().enumerate() {
            block.load(grid, sorted, grid.slot_bin(i));
            list.clear();
            let lanes = block.poly6_sum_and_neighbours(x, h * h, &mut list) as f64;
            let mut from_block = list.clone();
            from_block.sort_unstable();
            let mut reference = Vec::new();
            grid.for_each_neighbour(sorted, x, |j, _, _| reference.push(j as u32));
            reference.sort_unstable();
            assert_eq!(from_block, reference, "particle {i} at {x}");
            let sum: f64 = reference
                .iter()
                .map(|&j| ((h * h - (x - sorted[j as usize]).length_squared()) as f64).powi(3))
                .sum();
            assert!((lanes - sum).abs() <= 1e-5 * sum, "{lanes} vs {sum}");
            blocks += block.slots.len();
            all_27 += grid
                .neighbour_ranges(x)
                .iter()
                .map(|r| r.len())
                .sum::<usize>();
        }
        (blocks, all_27)
    }

    #[test]
    fn weighted_sums_over_another_grid_match_the_pair_by_pair_sum() {
        // Query points that are not the grid's particles (fluid against boundary
        // particles), some outside the grid's bounds: the block of `bin_at` finds every
        // particle within h in slot order, and the weighted sum over them.
        let h = 0.08;
        let (grid, solids) = sorted_points(7, 2000, 0.6, h);
        let mut next = lcg(12345);
        let weights: Vec<Real> = (0..solids.len()).map(|_| 0.5 + next()).collect();
        let queries = random_points(500, 3, 0.8);
        let mut block = CellBlock::default();
        let shape = |r2: wide::f32x4| {
            let d = (wide::f32x4::splat(h * h) - r2).fast_max(wide::f32x4::ZERO);
            d * d * d
        };
        for x in queries.iter().map(|&q| q - Vec3A::splat(0.1)) {
            block.load(&grid, &solids, grid.bin_at(x));
            let mut list = Vec::new();
            let sum =
                block.weighted_sum_and_neighbours(x, h * h, (&solids, &weights), &mut list, shape)
                    as f64;
            let mut reference = Vec::new();
            grid.for_each_neighbour(&solids, x, |k, _, _| reference.push(k as u32));
            assert_eq!(list, reference, "query at {x}");
            let expected: f64 = reference
                .iter()
                .map(|&k| {
                    let r2 = (x - solids[k as usize]).length_squared() as f64;
                    weights[k as usize] as f64 * ((h * h) as f64 - r2).powi(3)
                })
                .sum();
            assert!(
                (sum - expected).abs() <= 1e-5 * expected.max(1e-12),
                "{sum} vs {expected}"
            );
        }
    }

    #[test]
    fn a_block_cache_hands_out_the_candidates_of_the_bin_asked_for() {
        // Bins that recur out of order (queries jittered around a few centres, as fluid
        // particles near a wall visit the boundary grid's bins): every block the cache hands
        // out holds what a freshly loaded block of that bin holds, reused or reloaded.
        let h = 0.08;
        let (grid, solids) = sorted_points(5, 1500, 0.5, h);
        let mut next = lcg(777);
        let mut cache = BlockCache::default();
        let mut distinct = std::collections::HashSet::new();
        for k in 0..2000 {
            let centre = Vec3A::splat(0.05 * (k / 100) as Real);
            let x = centre + Vec3A::new(next(), next(), next()) * (1.5 * h);
            let bin = grid.bin_at(x);
            distinct.insert(bin);
            let mut fresh = CellBlock::default();
            fresh.load(&grid, &solids, bin);
            let cached = cache.get(&grid, &solids, bin);
            assert_eq!(cached.slots, fresh.slots, "bin {bin}");
            assert_eq!(
                (&cached.x, &cached.y, &cached.z),
                (&fresh.x, &fresh.y, &fresh.z)
            );
        }
        // More bins than the cache keeps, so blocks were evicted and reloaded.
        assert!(
            distinct.len() > 2 * BlockCache::WAYS,
            "{} bins",
            distinct.len()
        );
    }

    #[test]
    fn blocks_hold_every_neighbour_of_every_particle_of_the_bin() {
        let h = 0.08;
        let (grid, sorted) = sorted_points(99, 3000, 1.0, h);
        assert_blocks_match(&grid, &sorted, h);
    }

    #[test]
    fn half_cell_blocks_are_exact_on_the_half_planes_and_smaller() {
        // A lattice at a quarter of the cell edge: points on the cell faces, on the planes
        // that split the cells into halves, and pairs at exactly h along x.
        let h = 0.125;
        let (grid, sorted) = sorted(lattice([16, 8, 8], 0.25 * h), h);
        let (blocks, all_27) = assert_blocks_match(&grid, &sorted, h);
        // Blocks leave out half of one of the three cells of each row (2.5 / 3 of the
        // candidates inside, more at the lattice's faces, plus the padding).
        let ratio = blocks as f64 / all_27 as f64;
        assert!(ratio < 0.9, "blocks hold {ratio} of the 27-cell candidates");
    }

    /// Every brute-force neighbour of every particle is in its block's list, and every
    /// listed one is a neighbour (pairs within 4 units in the last place of h^2 are
    /// skipped: the two sums of squares may round differently there).
    fn assert_blocks_match_brute_force(points: Vec<Vec3A>, h: Real) {
        let (grid, sorted) = sorted(points, h);
        let mut block = CellBlock::default();
        let h2 = h * h;
        for (i, &x) in sorted.iter().enumerate() {
            block.load(&grid, &sorted, grid.slot_bin(i));
            let mut list = Vec::new();
            block.poly6_sum_and_neighbours(x, h2, &mut list);
            for (j, &y) in sorted.iter().enumerate() {
                let r2 = (x - y).length_squared();
                if (r2 - h2).abs() <= 4.0 * Real::EPSILON * h2 {
                    continue;
                }
                let listed = list.contains(&(j as u32));
                assert_eq!(listed, r2 < h2, "pair {x} {y}: r/h = {}", r2.sqrt() / h);
            }
        }
    }

    #[test]
    fn pairs_just_inside_h_across_a_half_cell_plane_are_found() {
        // Review of 25c2a4b: with cells of exactly h, rounding put a on the lower half of
        // its cell and b on the upper half of the next, and each block left the other out
        // (r = 0.99999960 h).
        let h = 0.1;
        let pts = vec![
            Vec3A::new(-1.0, 0.0, 0.0),
            Vec3A::new(4.0, 0.0, 0.0),
            Vec3A::new(-0.450_000_02, 0.0, 0.0),
            Vec3A::new(-0.350_000_05, 0.0, 0.0),
        ];
        assert!((pts[2] - pts[3]).length() < h);
        assert_blocks_match_brute_force(pts, h);
    }

    #[test]
    fn pairs_near_the_half_cell_planes_far_from_the_origin_are_found() {
        // Rounding of the cell coordinates grows with the distance from the grid's origin
        // in cells: 1500 pairs 0.996-1 h apart along x around the half-cell planes 19,000
        // cells from it (the grid spans 2 km along x and one cell across). Without the
        // cells' margin this missed a pair at r = 0.99976 h.
        let h = 0.1;
        let mut pts = vec![Vec3A::new(-1000.0, 0.0, 0.0), Vec3A::new(1000.0, 0.0, 0.0)];
        // The cell edge the grid will choose for these bounds and this many points.
        let mut probe = pts.clone();
        probe.resize(3002, Vec3A::ZERO);
        let mut grid = Grid::default();
        grid.build(&probe, h);
        let cell = grid.cell_size();
        assert!(cell < 1.1 * h, "not coarsened: {cell}");
        let mut next = lcg(12345);
        for _ in 0..1500 {
            // a within 2e-4 m of the plane between the halves of cell c, b just under h
            // further on: with cells of exactly h, b is as near the plane between the
            // halves of cell c + 1, where rounding can put a and b in halves that leave
            // each other out.
            let c = 19_000.0 + (next() * 500.0).floor();
            let a = -1000.0 + cell * (c + 0.5) + 4e-4 * (next() - 0.5);
            let r = h * (1.0 - 4e-3 * next());
            let (y, z) = (next() * 0.05, next() * 0.05);
            pts.push(Vec3A::new(a, y, z));
            pts.push(Vec3A::new(a + r, y, z));
        }
        assert_blocks_match_brute_force(pts, h);
    }

    #[test]
    fn blocks_longer_than_the_fast_compaction_still_find_every_neighbour() {
        // 10,000 points inside one small cube: blocks of more candidates than the fast
        // compaction handles (its per-lane fallback).
        let h = 0.1;
        let (grid, sorted) = sorted_points(7, 10_000, 0.05, h);
        let mut block = CellBlock::default();
        for i in [0, 4_321, 9_999] {
            block.load(&grid, &sorted, grid.slot_bin(i));
            assert!(block.slots.len() > OFFSETS);
            let mut list = Vec::new();
            block.poly6_sum_and_neighbours(sorted[i], h * h, &mut list);
            list.sort_unstable();
            let mut reference = Vec::new();
            grid.for_each_neighbour(&sorted, sorted[i], |j, _, _| reference.push(j as u32));
            reference.sort_unstable();
            assert_eq!(list, reference, "particle {i}");
        }
    }

    #[test]
    fn the_cubic_sum_is_the_spline_summed_over_the_neighbours_found() {
        // Normal blocks (the sum over the compacted neighbours) and one too long for the
        // fast compaction (the sum over every candidate), against the scalar spline.
        for (seed, n, scale, h) in [(5, 3000, 1.0, 0.08), (7, 10_000, 0.05, 0.1)] {
            let (grid, sorted) = sorted_points(seed, n, scale, h);
            let kernel = crate::kernel::CubicSpline::new(h);
            let mut block = CellBlock::default();
            for i in (0..n).step_by(97) {
                block.load(&grid, &sorted, grid.slot_bin(i));
                let mut list = Vec::new();
                let sum = block.cubic_sum_and_neighbours(sorted[i], h, &mut list);
                let mut reference = 0.0f64;
                grid.for_each_neighbour(&sorted, sorted[i], |_, _, r2| {
                    reference += (kernel.value(r2.sqrt()) / kernel.normalisation()) as f64;
                });
                let count = list.len() as f64;
                assert!(count > 0.0);
                assert!(
                    (sum as f64 - reference).abs() <= 1e-5 * count,
                    "particle {i} of {n}: {sum} vs {reference}"
                );
            }
        }
    }
}

/// One chunk of `LANES` pairs (i, j) of the force pass, as an extra term reads it: the
/// neighbours' slots, the neighbour's volume `m_j / rho_j` (zero in unused lanes),
/// `q = max(h^2 - r^2, 0)`, `r^2`, `r`, and `x_i - x_j`.
#[derive(Clone, Copy, Debug)]
pub struct LanePair {
    /// The neighbours' slots (unused lanes repeat a neighbour; their volume is zero).
    pub j: [usize; LANES],
    /// Neighbour volume (m^3), masked.
    pub volume: wide::f32x4,
    /// `max(h^2 - r^2, 0)` (m^2).
    pub q: wide::f32x4,
    /// Squared distance (m^2).
    pub r2: wide::f32x4,
    /// Distance (m).
    pub r: wide::f32x4,
    /// `x_i - x_j` (m).
    pub dx: wide::f32x4,
    /// `y_i - y_j` (m).
    pub dy: wide::f32x4,
    /// `z_i - z_j` (m).
    pub dz: wide::f32x4,
}

/// An extra sum fused into the force pass's loop over the neighbours (the seed's colour
/// field, `crate::surface::color_field`; Akinci et al. 2013's cohesion and curvature,
/// `crate::surface::akinci2013`). `NoTerm` is the pass without one. For particle `i` the
/// pass starts from [`PairTerm::zero`], accumulates [`PairTerm::add`] over every lane
/// chunk, reduces the lanes with [`PairTerm::sums`], then adds [`PairTerm::force`] to the
/// particle's force.
pub trait PairTerm: Sync {
    /// False for [`NoTerm`]: the pass then skips the term's code.
    const ACTIVE: bool = true;
    /// Lane-wise accumulators.
    type Acc: Copy;
    /// Reduced sums.
    type Sums: Copy;
    /// Accumulators at zero for particle `i` of density `rho_i` (a term may keep the
    /// particle's own values in them).
    fn zero(&self, i: usize, rho_i: Real) -> Self::Acc;
    /// Adds one chunk of pairs.
    fn add(&self, acc: &mut Self::Acc, pairs: &LanePair);
    /// Reduces the lanes (in a fixed order) and applies the kernel's constant factors.
    fn sums(&self, acc: Self::Acc) -> Self::Sums;
    /// The force density (N/m^3) on particle `i` from its sums; sets `flag` to 1 where it
    /// acts.
    fn force(&self, i: usize, sums: Self::Sums, flag: &mut u8) -> Vec3A;
}

/// No extra term.
#[derive(Clone, Copy, Debug)]
pub struct NoTerm;

impl PairTerm for NoTerm {
    const ACTIVE: bool = false;
    type Acc = ();
    type Sums = ();
    #[inline(always)]
    fn zero(&self, _: usize, _: Real) {}
    #[inline(always)]
    fn add(&self, _: &mut (), _: &LanePair) {}
    #[inline(always)]
    fn sums(&self, _: ()) {}
    #[inline(always)]
    fn force(&self, _: usize, _: (), _: &mut u8) -> Vec3A {
        Vec3A::ZERO
    }
}
