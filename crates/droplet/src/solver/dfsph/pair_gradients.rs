//! The kernel gradients of DFSPH's neighbour pairs, computed once per step in SIMD lanes
//! and read by every pass of the solves.

use crate::Real;
use crate::block::{LANES, difference_lanes, gather_lanes, gather_scalars, splat_lanes};
use crate::kernel::CubicSpline;
use crate::neighbours::{CHUNK as LIST_CHUNK, ChunkNeighbours};
use glam::{Vec3, Vec3A};

/// The kernel gradients of the step's neighbour pairs, aligned with the density pass's
/// lists (one vector per list chunk): $\nabla W_{ij}$ for fluid pairs and
/// $g_b = \rho_0 V_b \nabla W_{ib}$ for boundary particles. [`super::compute_alpha`] fills them;
/// the solves' two neighbour passes per iteration read them instead of evaluating the
/// kernel (a square root and a branch per pair).
///
/// The fluid pairs' gradients are stored one array per component ([`Components`]), so that
/// the solves' passes load four pairs' components at once ([`scaled_sum`], [`dot_sum`]).
#[derive(Clone, Debug, Default)]
pub struct PairGradients {
    pub(super) fluid: Vec<Components>,
    pub(super) boundary: Vec<Vec<Vec3>>,
}

/// Gradients of one list chunk's fluid pairs, one array per component.
#[derive(Clone, Debug, Default)]
pub struct Components {
    x: Vec<Real>,
    y: Vec<Real>,
    z: Vec<Real>,
}

/// One particle's fluid pairs: neighbour slots and the gradients' components.
#[derive(Clone, Copy)]
pub(super) struct Pairs<'g> {
    pub slots: &'g [u32],
    x: &'g [Real],
    y: &'g [Real],
    z: &'g [Real],
}

impl Pairs<'_> {
    /// Pair `k`'s gradient.
    #[inline(always)]
    pub fn gradient(&self, k: usize) -> Vec3A {
        Vec3A::new(self.x[k], self.y[k], self.z[k])
    }

    #[inline(always)]
    fn lanes(&self, k: usize) -> [wide::f32x4; 3] {
        let load = |c: &[Real]| {
            let four: [Real; LANES] = c[k..k + LANES].try_into().expect("four lanes");
            wide::f32x4::from(four)
        };
        [load(self.x), load(self.y), load(self.z)]
    }
}

/// $\sum_j s_j \nabla W_{ij}$ over `pairs`, four pairs at a time in SIMD lanes.
#[inline(always)]
pub(super) fn scaled_sum(pairs: &Pairs, s: &[Real]) -> Vec3A {
    use wide::f32x4;
    let n = pairs.slots.len();
    let whole = n - n % LANES;
    let (mut sx, mut sy, mut sz) = (f32x4::ZERO, f32x4::ZERO, f32x4::ZERO);
    for (c, four) in pairs.slots.chunks_exact(LANES).enumerate() {
        let j: [usize; LANES] = std::array::from_fn(|l| four[l] as usize);
        let w = gather_scalars(s, &j);
        let [gx, gy, gz] = pairs.lanes(c * LANES);
        sx += gx * w;
        sy += gy * w;
        sz += gz * w;
    }
    let mut sum = Vec3A::new(sx.reduce_add(), sy.reduce_add(), sz.reduce_add());
    for k in whole..n {
        sum += pairs.gradient(k) * s[pairs.slots[k] as usize];
    }
    sum
}

/// $\sum_j (v_i - v_j) \cdot \nabla W_{ij}$ over `pairs`, four pairs at a time in SIMD lanes.
#[inline(always)]
pub(super) fn difference_dot_sum(pairs: &Pairs, v: &[Vec3A], v_i: Vec3A) -> Real {
    use wide::f32x4;
    let n = pairs.slots.len();
    let whole = n - n % LANES;
    let (xi, yi, zi) = (
        f32x4::splat(v_i.x),
        f32x4::splat(v_i.y),
        f32x4::splat(v_i.z),
    );
    let mut acc = f32x4::ZERO;
    for (c, four) in pairs.slots.chunks_exact(LANES).enumerate() {
        let j: [usize; LANES] = std::array::from_fn(|l| four[l] as usize);
        let [vx, vy, vz] = gather_lanes(v, &j);
        let [gx, gy, gz] = pairs.lanes(c * LANES);
        acc += (xi - vx) * gx + (yi - vy) * gy + (zi - vz) * gz;
    }
    let mut sum = acc.reduce_add();
    for k in whole..n {
        sum += (v_i - v[pairs.slots[k] as usize]).dot(pairs.gradient(k));
    }
    sum
}

/// $\sum_j v_j \cdot \nabla W_{ij}$ over `pairs`, four pairs at a time in SIMD lanes.
#[inline(always)]
pub(super) fn dot_sum(pairs: &Pairs, v: &[Vec3A]) -> Real {
    use wide::f32x4;
    let n = pairs.slots.len();
    let whole = n - n % LANES;
    let mut acc = f32x4::ZERO;
    for (c, four) in pairs.slots.chunks_exact(LANES).enumerate() {
        let j: [usize; LANES] = std::array::from_fn(|l| four[l] as usize);
        let [vx, vy, vz] = gather_lanes(v, &j);
        let [gx, gy, gz] = pairs.lanes(c * LANES);
        acc += vx * gx + vy * gy + vz * gz;
    }
    let mut sum = acc.reduce_add();
    for k in whole..n {
        sum += v[pairs.slots[k] as usize].dot(pairs.gradient(k));
    }
    sum
}

impl Components {
    /// Pairs stored so far.
    #[inline(always)]
    pub(super) fn len(&self) -> usize {
        self.x.len()
    }

    /// The pairs from pair `from` on, with their neighbours' `slots` (as many).
    #[inline(always)]
    pub(super) fn pairs_from<'g>(&'g self, slots: &'g [u32], from: usize) -> Pairs<'g> {
        Pairs {
            slots,
            x: &self.x[from..],
            y: &self.y[from..],
            z: &self.z[from..],
        }
    }

    /// The gradients from pair `from` on, in order.
    #[inline(always)]
    pub(super) fn gradients_from(&self, from: usize) -> impl Iterator<Item = Vec3A> + '_ {
        (from..self.x.len()).map(|k| Vec3A::new(self.x[k], self.y[k], self.z[k]))
    }

    pub(super) fn clear(&mut self) {
        self.x.clear();
        self.y.clear();
        self.z.clear();
    }

    fn capacity(&self) -> usize {
        self.x.capacity() + self.y.capacity() + self.z.capacity()
    }
}

/// Where [`push_gradients`] writes.
pub(super) trait GradientSink {
    /// Four pairs' gradients, one lane each.
    fn push_lanes(&mut self, x: wide::f32x4, y: wide::f32x4, z: wide::f32x4);
    /// One pair's gradient.
    fn push_one(&mut self, g: Vec3A);
}

impl GradientSink for Components {
    #[inline(always)]
    fn push_lanes(&mut self, x: wide::f32x4, y: wide::f32x4, z: wide::f32x4) {
        self.x.extend_from_slice(&x.to_array());
        self.y.extend_from_slice(&y.to_array());
        self.z.extend_from_slice(&z.to_array());
    }

    #[inline(always)]
    fn push_one(&mut self, g: Vec3A) {
        self.x.push(g.x);
        self.y.push(g.y);
        self.z.push(g.z);
    }
}

impl GradientSink for Vec<Vec3> {
    #[inline(always)]
    fn push_lanes(&mut self, x: wide::f32x4, y: wide::f32x4, z: wide::f32x4) {
        let rows = wide::f32x4::transpose([x, y, z, wide::f32x4::ZERO]);
        self.extend(rows.map(|r| Vec3::from_slice(&r.to_array()[..3])));
    }

    #[inline(always)]
    fn push_one(&mut self, g: Vec3A) {
        self.push(g.into());
    }
}

impl PairGradients {
    /// Fluid neighbours of `slot` with their gradients.
    #[inline(always)]
    pub(super) fn fluid<'g>(&'g self, lists: &'g [ChunkNeighbours], slot: usize) -> Pairs<'g> {
        let (c, k) = (slot / LIST_CHUNK, slot % LIST_CHUNK);
        let l = &lists[c];
        let r = l.starts[k] as usize..l.starts[k + 1] as usize;
        let g = &self.fluid[c];
        Pairs {
            slots: &l.slots[r.clone()],
            x: &g.x[r.clone()],
            y: &g.y[r.clone()],
            z: &g.z[r],
        }
    }

    /// Boundary particles near `slot` with their $g_b$ (empty without boundary particles).
    #[cfg(test)]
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
        std::mem::size_of::<Real>() * self.fluid.iter().map(Components::capacity).sum::<usize>()
            + std::mem::size_of::<Vec3>() * self.boundary.iter().map(Vec::capacity).sum::<usize>()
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
    out: &mut impl GradientSink,
) {
    use wide::f32x4;
    let xi = splat_lanes(x_i);
    let whole = slots.chunks_exact(LANES);
    let rest = whole.remainder();
    for chunk in whole {
        let j: [usize; LANES] = std::array::from_fn(|l| chunk[l] as usize);
        let [dx, dy, dz] = difference_lanes(&xi, x, &j);
        let f = kernel.gradient_factor_lanes((dx * dx + dy * dy + dz * dz).sqrt())
            * f32x4::from(j.map(&weight));
        out.push_lanes(dx * f, dy * f, dz * f);
    }
    for &j in rest {
        let x_ij = x_i - x[j as usize];
        out.push_one(kernel.gradient(x_ij, x_ij.length()) * weight(j as usize));
    }
}
