//! Spheres: golden-angle (Fibonacci) samples and the exact signed distance.

use crate::Real;
use glam::Vec3A;
use std::f64::consts::{PI, TAU};

/// Golden-angle (Fibonacci) points on a sphere, `ceil(4 π r² / spacing²)` of them.
pub(super) fn sample_sphere(center: Vec3A, radius: Real, spacing: Real) -> Vec<Vec3A> {
    let r = f64::from(radius.abs());
    let s = f64::from(spacing);
    let count = (4.0 * PI * r * r / (s * s) - 1e-6).ceil().max(1.0) as usize;
    let golden_angle = PI * (3.0 - 5f64.sqrt());
    (0..count)
        .map(|i| {
            let z = 1.0 - (2 * i + 1) as f64 / count as f64;
            let rho = (1.0 - z * z).max(0.0).sqrt();
            let (sin, cos) = (golden_angle * i as f64).rem_euclid(TAU).sin_cos();
            center
                + Vec3A::new(
                    (r * rho * cos) as Real,
                    (r * rho * sin) as Real,
                    (r * z) as Real,
                )
        })
        .collect()
}

/// Exact signed distance and outward normal of the ball of `radius` around `center` (the
/// normal is +z at the centre).
pub(super) fn sphere_signed_distance(center: Vec3A, radius: Real, x: Vec3A) -> (Real, Vec3A) {
    let p = x - center;
    let r = p.length();
    let normal = if r > 0.0 { p / r } else { Vec3A::Z };
    (r - radius, normal)
}

#[cfg(test)]
mod tests {
    use super::super::testing::*;
    use super::*;

    #[test]
    fn sphere_sample_count_is_area_over_spacing_squared() {
        let spacing: Real = 0.05;
        let samples = test_sphere().sample_surface(spacing);
        let expected = (4.0 * std::f64::consts::PI * 0.4f64.powi(2) / f64::from(spacing).powi(2))
            .ceil() as usize;
        // f32 round-off in radius and spacing may move the count by one.
        assert!(
            samples.len().abs_diff(expected) <= 1,
            "{} vs {expected}",
            samples.len()
        );
    }
}
