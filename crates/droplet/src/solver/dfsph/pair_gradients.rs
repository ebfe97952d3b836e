//! The kernel gradients of DFSPH's neighbour pairs, computed once per step in SIMD lanes
//! and read by every pass of the solves.

use crate::Real;
use crate::block::{LANES, gather_lanes};
use crate::kernel::CubicSpline;
use crate::neighbours::{CHUNK as LIST_CHUNK, ChunkNeighbours};
use glam::{Vec3, Vec3A};

/// The kernel gradients of the step's neighbour pairs, aligned with the density pass's
/// lists (one vector per list chunk): $\nabla W_{ij}$ for fluid pairs and
/// $g_b = \rho_0 V_b \nabla W_{ib}$ for boundary particles. [`super::compute_alpha`] fills them;
/// the solves' two neighbour passes per iteration read them instead of evaluating the
/// kernel (a square root and a branch per pair).
#[derive(Clone, Debug, Default)]
pub struct PairGradients {
    pub(super) fluid: Vec<Vec<Vec3>>,
    pub(super) boundary: Vec<Vec<Vec3>>,
}

impl PairGradients {
    /// Fluid neighbours of `slot` with their gradients.
    #[inline(always)]
    pub(super) fn fluid<'g>(
        &'g self,
        lists: &'g [ChunkNeighbours],
        slot: usize,
    ) -> (&'g [u32], &'g [Vec3]) {
        let (c, k) = (slot / LIST_CHUNK, slot % LIST_CHUNK);
        let l = &lists[c];
        let r = l.starts[k] as usize..l.starts[k + 1] as usize;
        (&l.slots[r.clone()], &self.fluid[c][r])
    }

    /// Boundary particles near `slot` with their $g_b$ (empty without boundary particles).
    #[inline(always)]
    pub(super) fn boundary<'g>(
        &'g self,
        lists: &'g [ChunkNeighbours],
        slot: usize,
    ) -> (&'g [u32], &'g [Vec3]) {
        let (c, k) = (slot / LIST_CHUNK, slot % LIST_CHUNK);
        let l = &lists[c];
        if l.boundary_starts.is_empty() {
            return (&[], &[]);
        }
        let r = l.boundary_starts[k] as usize..l.boundary_starts[k + 1] as usize;
        (&l.boundary_slots[r.clone()], &self.boundary[c][r])
    }

    /// Heap bytes held.
    pub(super) fn heap_bytes(&self) -> usize {
        std::mem::size_of::<Vec3>()
            * self
                .fluid
                .iter()
                .chain(&self.boundary)
                .map(Vec::capacity)
                .sum::<usize>()
    }
}

/// Appends $w(j) \nabla W(x_i - x_j)$ for each `j` of `slots` to `out`, four pairs at a
/// time in SIMD lanes (the square root and the spline's branch per pair cost 9 ns each
/// when scalar, the largest part of the solver's set-up).
#[inline]
pub(super) fn push_gradients(
    kernel: &CubicSpline,
    x_i: Vec3A,
    x: &[Vec3A],
    slots: &[u32],
    weight: impl Fn(usize) -> Real,
    out: &mut Vec<Vec3>,
) {
    use wide::f32x4;
    let (xi, yi, zi) = (
        f32x4::splat(x_i.x),
        f32x4::splat(x_i.y),
        f32x4::splat(x_i.z),
    );
    let whole = slots.chunks_exact(LANES);
    let rest = whole.remainder();
    for chunk in whole {
        let j: [usize; LANES] = std::array::from_fn(|l| chunk[l] as usize);
        let [xj, yj, zj] = gather_lanes(x, &j);
        let (dx, dy, dz) = (xi - xj, yi - yj, zi - zj);
        let f = kernel.gradient_factor_lanes((dx * dx + dy * dy + dz * dz).sqrt())
            * f32x4::from(j.map(&weight));
        let rows = f32x4::transpose([dx * f, dy * f, dz * f, f32x4::ZERO]);
        out.extend(rows.map(|r| Vec3::from_slice(&r.to_array()[..3])));
    }
    for &j in rest {
        let x_ij = x_i - x[j as usize];
        out.push((kernel.gradient(x_ij, x_ij.length()) * weight(j as usize)).into());
    }
}
