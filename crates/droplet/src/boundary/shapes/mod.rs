//! Geometry of static solid obstacles for boundary particles (Akinci et al. 2012).
//!
//! A [`Solid`] is a box, sphere, closed cylinder or closed triangle mesh, given in the box's
//! local frame in metres. For each solid this module provides
//!
//! * [`Solid::sample_surface`]: deterministic points on the surface about `spacing` apart,
//!   the positions of the boundary particles;
//! * [`Solid::signed_distance`]: the signed distance to the surface (negative inside) and the
//!   outward unit normal, used to keep fluid particles out of the solid;
//! * [`Solid::contains`] and [`Solid::bounds`].
//!
//! [`sample_cube_walls`] samples the six walls of the simulation cube itself.
//!
//! Triangle meshes ([`MeshSolid`]) are loaded from OBJ or PLY files and checked to be closed
//! (watertight) and consistently oriented; point queries on them use a bounding-volume
//! hierarchy of the triangles (the `parry3d` crate) with the angle-weighted pseudo-normal
//! inside test of Bærentzen & Aanæs (2005), which is exact for closed, consistently oriented
//! meshes.
//!
//! Files: this one holds [`Solid`] and what it answers for every shape; `cuboid.rs`,
//! `sphere.rs` and `cylinder.rs` sample each primitive and give its signed distance (the
//! cube walls with the boxes); `mesh.rs` checks a triangle mesh and answers point queries
//! on it; `mesh_file.rs` reads OBJ and PLY files.

mod cuboid;
mod cylinder;
mod mesh;
mod mesh_file;
mod sphere;
#[cfg(test)]
mod testing;

pub use cuboid::sample_cube_walls;
pub use mesh::MeshSolid;

use crate::Real;
use glam::Vec3A;
use std::f64::consts::{PI, TAU};

/// A static solid obstacle (box frame, m).
#[derive(Clone, Debug)]
pub enum Solid {
    /// Axis-aligned box: `center ± half_extents` (m).
    Box {
        /// Centre (m).
        center: Vec3A,
        /// Half the edge lengths along x, y, z (m, each >= 0).
        half_extents: Vec3A,
    },
    /// Ball of radius `radius` (m) around `center` (m).
    Sphere {
        /// Centre (m).
        center: Vec3A,
        /// Radius (m, > 0).
        radius: Real,
    },
    /// Closed cylinder (with both caps); `axis` is a unit vector.
    ///
    /// The points `center + t * axis + w` with `|t| <= half_height` and `w ⟂ axis`,
    /// `|w| <= radius`.
    Cylinder {
        /// Centre of the axis segment (m).
        center: Vec3A,
        /// Direction of the axis (unit vector; it is normalised again when used).
        axis: Vec3A,
        /// Radius (m, > 0).
        radius: Real,
        /// Half the length of the axis segment (m, > 0).
        half_height: Real,
    },
    /// A closed, consistently oriented triangle mesh.
    Mesh(MeshSolid),
}

impl Solid {
    /// Points on the surface about `spacing` apart (every part of the surface within
    /// about `spacing` of a sample; nearest-neighbour distances roughly `spacing`),
    /// deterministic (same input, same points, same order).
    ///
    /// `spacing` is in metres. Boxes: a regular lattice on each face with the largest
    /// spacing <= `spacing` that divides the edge, shared edges and corners once. Spheres:
    /// `ceil(4 π r² / spacing²)` golden-angle (Fibonacci) points. Cylinders: rings along the
    /// side at height steps <= `spacing` with `ceil(2 π r / spacing)` points each (alternate
    /// rings rotated by half a step), caps as concentric rings `<= spacing` apart. Meshes:
    /// every vertex once, every edge's interior once (steps <= `spacing`), and each
    /// triangle's interior points of a barycentric grid with `ceil(longest edge / spacing)`
    /// subdivisions; so no point is emitted twice, but points near short or thin triangles
    /// can be closer than `spacing` (the boundary-particle volumes of Akinci et al. correct
    /// for such local over-sampling).
    ///
    /// Nearest-neighbour distances are at least `spacing / 2` for boxes, spheres and
    /// cylinders whose dimensions (edge lengths, radius, height) are at least `spacing`.
    ///
    /// # Panics
    ///
    /// If `spacing` is not positive and finite.
    pub fn sample_surface(&self, spacing: Real) -> Vec<Vec3A> {
        assert!(
            spacing.is_finite() && spacing > 0.0,
            "sample spacing must be positive and finite, got {spacing}"
        );
        match self {
            Solid::Box {
                center,
                half_extents,
            } => cuboid::sample_box(*center, *half_extents, spacing),
            Solid::Sphere { center, radius } => sphere::sample_sphere(*center, *radius, spacing),
            Solid::Cylinder {
                center,
                axis,
                radius,
                half_height,
            } => cylinder::sample_cylinder(*center, *axis, *radius, *half_height, spacing),
            Solid::Mesh(mesh) => mesh.sample_surface(spacing),
        }
    }

    /// Signed distance to the surface (negative inside) and the outward unit normal at
    /// (or towards) the closest surface point. Exact for Box, Sphere, Cylinder; for Mesh,
    /// exact distance to the triangles with the sign from a robust inside test.
    ///
    /// `x` and the distance are in metres. Off the surface the normal is the gradient of the
    /// signed distance: `(x - closest) / |x - closest|` outside, the opposite inside. On (or
    /// within round-off of) the surface it is the face normal, or at edges and corners a
    /// normal of an adjacent face (primitives) or the angle-weighted pseudo-normal (meshes).
    /// The mesh inside test compares `x - closest` with the pseudo-normal of the closest
    /// feature (face, edge or vertex), which is exact for closed, consistently oriented
    /// meshes.
    pub fn signed_distance(&self, x: Vec3A) -> (Real, Vec3A) {
        match self {
            Solid::Box {
                center,
                half_extents,
            } => cuboid::box_signed_distance(*center, half_extents.abs(), x),
            Solid::Sphere { center, radius } => sphere::sphere_signed_distance(*center, *radius, x),
            Solid::Cylinder {
                center,
                axis,
                radius,
                half_height,
            } => cylinder::cylinder_signed_distance(*center, *axis, *radius, *half_height, x),
            Solid::Mesh(mesh) => mesh.signed_distance(x),
        }
    }

    /// `signed_distance(x).0 < 0`.
    pub fn contains(&self, x: Vec3A) -> bool {
        self.signed_distance(x).0 < 0.0
    }

    /// An upper estimate of `sample_surface(spacing).len()`, computed without sampling
    /// (scene validation refuses solids that would need more boundary particles than the
    /// particle budget before it allocates them): the surface area over `spacing²`, twice,
    /// plus the bounding box's extents over `spacing` (thin cylinders and boxes place a
    /// ring or a row of points per step along their length), plus, for meshes, every
    /// vertex and every triangle's subdivision.
    pub fn sample_count_bound(&self, spacing: Real) -> f64 {
        let s = f64::from(spacing);
        let area = match self {
            Solid::Box { half_extents, .. } => {
                let h = half_extents.abs().as_dvec3();
                8.0 * (h.x * h.y + h.y * h.z + h.z * h.x)
            }
            Solid::Sphere { radius, .. } => 4.0 * PI * f64::from(*radius).powi(2),
            Solid::Cylinder {
                radius,
                half_height,
                ..
            } => {
                let (r, l) = (f64::from(*radius), 2.0 * f64::from(*half_height));
                TAU * r * l + TAU * r * r
            }
            Solid::Mesh(mesh) => return mesh.sample_count_bound(spacing),
        };
        let (lo, hi) = self.bounds();
        let extent = (hi - lo).as_dvec3();
        let count = 2.0 * area / (s * s) + 4.0 * (extent.x + extent.y + extent.z) / s + 8.0;
        if count.is_finite() {
            count
        } else {
            f64::INFINITY
        }
    }

    /// Axis-aligned bounds (min, max), m.
    pub fn bounds(&self) -> (Vec3A, Vec3A) {
        match self {
            Solid::Box {
                center,
                half_extents,
            } => (*center - half_extents.abs(), *center + half_extents.abs()),
            Solid::Sphere { center, radius } => (
                *center - Vec3A::splat(*radius),
                *center + Vec3A::splat(*radius),
            ),
            Solid::Cylinder {
                center,
                axis,
                radius,
                half_height,
            } => cylinder::cylinder_bounds(*center, *axis, *radius, *half_height),
            Solid::Mesh(mesh) => mesh.bounds(),
        }
    }
}

/// The number of equal intervals (at least 1) that split `length` into pieces no longer
/// than `spacing` (up to a relative round-off of 1e-6).
fn intervals_at_most(length: Real, spacing: Real) -> usize {
    let n = (f64::from(length) / f64::from(spacing) - 1e-6).ceil();
    if n.is_finite() {
        n.max(1.0) as usize
    } else {
        1
    }
}

#[cfg(test)]
mod tests {
    use super::testing::*;
    use super::*;

    #[test]
    fn primitive_samples_lie_on_the_surface_cover_it_and_are_spread() {
        let spacing = 0.05;
        let mut rng = Rng(1);
        for (what, solid) in primitives() {
            let samples = solid.sample_surface(spacing);
            assert!(samples.len() > 100, "{what}: {} samples", samples.len());
            for &p in &samples {
                let (d, _) = solid.signed_distance(p);
                assert!(d.abs() < 1e-4, "{what}: sample {p} at distance {d}");
            }
            let surface = random_on_surface(&solid, &mut rng, 3000);
            for &x in &surface {
                assert!(
                    analytic_inside_margin(&solid, x).abs() < 1e-5,
                    "{what}: generator"
                );
            }
            let gap = max_gap(&samples, &surface);
            assert!(
                gap <= 1.0 * spacing,
                "{what}: surface point {gap} from the samples"
            );
            let closest = min_pair_distance(&samples);
            assert!(
                closest >= 0.5 * spacing,
                "{what}: two samples {closest} apart"
            );
            assert_no_exact_duplicates(&samples, what);
        }
    }

    #[test]
    fn primitive_signed_distance_matches_a_dense_sampling_reference() {
        let fine = 0.01;
        let mut rng = Rng(3);
        for (what, solid) in primitives() {
            let dense = solid.sample_surface(fine);
            let (lo, hi) = solid.bounds();
            let pad = Vec3A::splat(0.3);
            let queries: Vec<Vec3A> = (0..400).map(|_| rng.in_box(lo - pad, hi + pad)).collect();
            for &x in &queries {
                let (d, _) = solid.signed_distance(x);
                let reference = nearest(&dense, x);
                // Samples are on the surface (1e-4) and cover it to within `fine`.
                assert!(
                    reference >= d.abs() - 1e-4 && reference <= d.abs() + fine,
                    "{what}: |d| {} vs reference {reference} at {x}",
                    d.abs()
                );
                let margin = analytic_inside_margin(&solid, x);
                if margin.abs() > 1e-5 {
                    assert_eq!(d < 0.0, margin > 0.0, "{what}: sign at {x}: d {d}");
                    assert_eq!(solid.contains(x), margin > 0.0, "{what}: contains at {x}");
                }
            }
            check_normals(&solid, &queries, what);
            check_normals(&solid, &solid.sample_surface(0.05), what);
        }
    }

    #[test]
    fn primitive_bounds_enclose_the_surface_tightly() {
        for (what, solid) in primitives() {
            let (lo, hi) = solid.bounds();
            let samples = solid.sample_surface(0.005);
            let (slo, shi) = samples.iter().fold(
                (
                    Vec3A::splat(Real::INFINITY),
                    Vec3A::splat(Real::NEG_INFINITY),
                ),
                |(a, b), &p| (a.min(p), b.max(p)),
            );
            assert!(
                slo.cmpge(lo - 1e-5).all() && shi.cmple(hi + 1e-5).all(),
                "{what}"
            );
            // Tight to within the sampling resolution.
            assert!(
                (slo - lo).max_element() < 0.01 && (hi - shi).max_element() < 0.01,
                "{what}"
            );
        }
    }

    #[test]
    fn sampling_is_deterministic() {
        let mesh = Solid::Mesh(voxel_solid(&TRIPOD, 0.2, Vec3A::new(-0.1, 0.0, 0.1)));
        for (what, solid) in primitives().into_iter().chain([("mesh", mesh)]) {
            let a = solid.sample_surface(0.03);
            let b = solid.sample_surface(0.03);
            let bits = |v: &[Vec3A]| -> Vec<[u32; 3]> {
                v.iter()
                    .map(|p| [p.x.to_bits(), p.y.to_bits(), p.z.to_bits()])
                    .collect()
            };
            assert_eq!(bits(&a), bits(&b), "{what}");
        }
        assert_eq!(sample_cube_walls(0.5, 0.03), sample_cube_walls(0.5, 0.03));
    }
}
