//! Closed cylinders: rings on the side and the caps, the exact signed distance and the
//! axis-aligned bounds.

use super::intervals_at_most;
use crate::Real;
use glam::Vec3A;
use std::f64::consts::{PI, TAU};

/// Rings on the side and concentric rings on the caps of a closed cylinder.
pub(super) fn sample_cylinder(
    center: Vec3A,
    axis: Vec3A,
    radius: Real,
    half_height: Real,
    spacing: Real,
) -> Vec<Vec3A> {
    let a = axis.normalize_or(Vec3A::Z);
    let (u, v) = a.any_orthonormal_pair();
    let (r, hh, s) = (
        f64::from(radius.abs()),
        f64::from(half_height.abs()),
        f64::from(spacing),
    );
    let point = |height: f64, rho: f64, phi: f64| {
        let (sin, cos) = phi.sin_cos();
        center + a * height as Real + u * (rho * cos) as Real + v * (rho * sin) as Real
    };
    let ring_count = |rho: f64| (TAU * rho / s - 1e-6).ceil().max(3.0) as usize;
    let mut out = Vec::new();
    // Side, including the rims of both caps.
    let rings = intervals_at_most((2.0 * hh) as Real, spacing);
    let m = ring_count(r);
    for k in 0..=rings {
        let height = if k == rings {
            hh
        } else {
            -hh + 2.0 * hh * k as f64 / rings as f64
        };
        let phase = if k % 2 == 1 { PI / m as f64 } else { 0.0 };
        out.extend((0..m).map(|l| point(height, r, phase + TAU * l as f64 / m as f64)));
    }
    // Caps: centre point and the rings strictly inside the rim.
    let cap_rings = intervals_at_most(r as Real, spacing);
    for height in [-hh, hh] {
        out.push(point(height, 0.0, 0.0));
        for j in 1..cap_rings {
            let rho = r * j as f64 / cap_rings as f64;
            let mj = ring_count(rho);
            out.extend((0..mj).map(|l| point(height, rho, TAU * l as f64 / mj as f64)));
        }
    }
    out
}

/// Exact signed distance and outward normal of a closed cylinder.
pub(super) fn cylinder_signed_distance(
    center: Vec3A,
    axis: Vec3A,
    radius: Real,
    half_height: Real,
    x: Vec3A,
) -> (Real, Vec3A) {
    let a = axis.normalize_or(Vec3A::Z);
    let p = x - center;
    let height = p.dot(a);
    let radial = p - a * height;
    let rho = radial.length();
    let radial_dir = if rho > 0.0 {
        radial / rho
    } else {
        a.any_orthonormal_vector()
    };
    let axial_dir = if height >= 0.0 { a } else { -a };
    // Signed distance of the rectangle (rho, |height|) in [0, r] x [0, half_height].
    let q_radial = rho - radius.abs();
    let q_axial = height.abs() - half_height.abs();
    let (o_radial, o_axial) = (q_radial.max(0.0), q_axial.max(0.0));
    let distance = o_radial.hypot(o_axial);
    if distance > 0.0 {
        (
            distance,
            (radial_dir * o_radial + axial_dir * o_axial) / distance,
        )
    } else if q_radial > q_axial {
        (q_radial, radial_dir)
    } else {
        (q_axial, axial_dir)
    }
}

/// Axis-aligned bounds (min, max) of a closed cylinder, m: per world axis, the axis
/// segment's extent plus the cap disc's extent.
pub(super) fn cylinder_bounds(
    center: Vec3A,
    axis: Vec3A,
    radius: Real,
    half_height: Real,
) -> (Vec3A, Vec3A) {
    let a = axis.normalize_or(Vec3A::Z);
    let disc = (Vec3A::ONE - a * a).max(Vec3A::ZERO).powf(0.5) * radius;
    let extent = a.abs() * half_height + disc;
    (center - extent, center + extent)
}
