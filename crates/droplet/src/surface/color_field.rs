//! The seed's colour-field surface tension (Müller, Charypar & Gross 2003, eqs. 15-19),
//! fused into the force pass: its sums share the pass's loop over the neighbours and its
//! `q = h^2 - r^2`, so it costs four accumulators, not a pass of its own.

use super::SurfaceInput;
use crate::Real;
use crate::block::{LANES, LanePair, PairTerm, gather_lanes, gather_scalars};
use crate::kernel::Poly6;
use glam::Vec3A;
use rayon::prelude::*;
use wide::f32x4;

/// Minimum particles per rayon task.
const MIN_LEN: usize = 512;

/// Colour-field surface force density, Müller 2003 eq. (19):
/// $f^s = -\sigma \nabla^2 C \frac{n}{|n|}$, i.e. $\sigma \kappa n$ with
/// $\kappa = -\nabla^2 C / |n|$, applied only where $|n| >$ `threshold`.
#[inline(always)]
pub fn surface_tension_force(
    normal: Vec3A,
    lap_color: Real,
    sigma: Real,
    threshold: Real,
) -> Vec3A {
    let len = normal.length();
    if len > threshold && len > 0.0 {
        normal * (-sigma * lap_color / len)
    } else {
        Vec3A::ZERO
    }
}

/// The colour field as a [`PairTerm`] of the force pass: $n_i = \sum_j V_j \nabla W$ and
/// $\nabla^2 C_i = \sum_j V_j \nabla^2 W$ (poly6), then [`surface_tension_force`].
#[derive(Clone, Copy, Debug)]
pub struct ColorFieldTerm {
    three_h2: f32x4,
    seven: f32x4,
    gradient_norm: Real,
    sigma: Real,
    threshold: Real,
}

impl ColorFieldTerm {
    /// The term for support radius `h`, coefficient `sigma` (N/m) and normal threshold (1/m).
    pub fn new(h: Real, sigma: Real, threshold: Real) -> Self {
        Self {
            three_h2: f32x4::splat(3.0 * h * h),
            seven: f32x4::splat(7.0),
            gradient_norm: Poly6::new(h).gradient_norm(),
            sigma,
            threshold,
        }
    }
}

impl PairTerm for ColorFieldTerm {
    /// `[n (3), lap C]` lane-wise.
    type Acc = [f32x4; 4];
    /// `[n (3), lap C]`.
    type Sums = [Real; 4];

    #[inline(always)]
    fn zero(&self, _: usize, _: Real) -> Self::Acc {
        [f32x4::ZERO; 4]
    }

    #[inline(always)]
    fn add(&self, acc: &mut Self::Acc, p: &LanePair) {
        // poly6 gradient -(6 * 315 / (64 pi h^9)) q^2 x_ij and Laplacian
        // (945 / (32 pi h^9)) q (3 h^2 - 7 r^2), their constant factors applied in `sums`.
        let gq = p.volume * p.q;
        let w_n = gq * p.q;
        acc[0] += w_n * p.dx;
        acc[1] += w_n * p.dy;
        acc[2] += w_n * p.dz;
        acc[3] += gq * (self.three_h2 - self.seven * p.r2);
    }

    #[inline(always)]
    fn sums(&self, acc: Self::Acc) -> Self::Sums {
        acc.map(|lanes| self.gradient_norm * lanes.reduce_add())
    }

    #[inline(always)]
    fn force(&self, _: usize, sums: Self::Sums, flag: &mut u8) -> Vec3A {
        let normal = Vec3A::new(sums[0], sums[1], sums[2]);
        let f = surface_tension_force(normal, sums[3], self.sigma, self.threshold);
        *flag = (f != Vec3A::ZERO) as u8;
        f
    }
}

/// The colour field's gradient $s \sum_j V_j \nabla W_{poly6}(x_i - x_j)$ (pointing into the
/// fluid) of every slot, times `scale` (akinci2013's normals take $s = h$, zorilla2020's
/// surface search 1), summed in SIMD lanes over the density pass's lists (in list order;
/// lanes reduced in a fixed order, so the result does not depend on the thread count).
pub fn color_gradients(input: &SurfaceInput, scale: Real, normals: &mut Vec<Vec3A>) {
    let at = ColorGradient::new(input, scale);
    normals.resize(input.positions.len(), Vec3A::ZERO);
    normals
        .par_iter_mut()
        .enumerate()
        .with_min_len(MIN_LEN)
        .for_each(|(i, n)| *n = at.of(input, i));
}

/// The sum of [`color_gradients`] for one slot at a time (for a pass that reads the same
/// neighbours for something else too, as zorilla2020's classification).
pub struct ColorGradient {
    h2: f32x4,
    factor: Real,
    lane: f32x4,
}

impl ColorGradient {
    /// The gradient times `scale`, for `input`'s support radius.
    pub fn new(input: &SurfaceInput, scale: Real) -> Self {
        let h = input.support_radius;
        Self {
            h2: f32x4::splat(h * h),
            // poly6's gradient is gradient_norm q^2 x_ij, q = h^2 - r^2.
            factor: scale * Poly6::new(h).gradient_norm(),
            lane: f32x4::from(std::array::from_fn::<Real, LANES, _>(|l| l as Real)),
        }
    }

    /// The gradient of slot `i`.
    #[inline(always)]
    pub fn of(&self, input: &SurfaceInput, i: usize) -> Vec3A {
        let (x, volume) = (input.positions, input.volumes);
        let x_i = x[i];
        let (xi, yi, zi) = (
            f32x4::splat(x_i.x),
            f32x4::splat(x_i.y),
            f32x4::splat(x_i.z),
        );
        let mut acc = [f32x4::ZERO; 3];
        for chunk in input.neighbours.of(i).chunks(LANES) {
            let j: [usize; LANES] =
                std::array::from_fn(|l| chunk.get(l).copied().unwrap_or(chunk[0]) as usize);
            let live = self.lane.simd_lt(f32x4::splat(chunk.len() as Real));
            let [xj, yj, zj] = gather_lanes(x, &j);
            let (dx, dy, dz) = (xi - xj, yi - yj, zi - zj);
            let q = (self.h2 - (dx * dx + dy * dy + dz * dz)).fast_max(f32x4::ZERO);
            let w = (gather_scalars(volume, &j) * q * q) & live;
            acc[0] += w * dx;
            acc[1] += w * dy;
            acc[2] += w * dz;
        }
        Vec3A::new(
            acc[0].reduce_add(),
            acc[1].reduce_add(),
            acc[2].reduce_add(),
        ) * self.factor
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn surface_force_follows_the_normal_and_the_threshold() {
        // n = (0, 30, 0) (1/m), lap C = -2000 (1/m^2), sigma = 0.5:
        // kappa = 2000 / 30, f = 0.5 * kappa * n = (0, 1000, 0).
        let f = surface_tension_force(Vec3A::new(0.0, 30.0, 0.0), -2000.0, 0.5, 10.0);
        assert!((f - Vec3A::new(0.0, 1000.0, 0.0)).length() < 1e-3, "{f}");
        assert_eq!(
            surface_tension_force(Vec3A::new(0.0, 5.0, 0.0), -2000.0, 0.5, 10.0),
            Vec3A::ZERO
        );
    }
}
