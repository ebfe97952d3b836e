//! Test helpers shared by the shape files' tests: a deterministic generator, the test
//! primitives, analytic surface points, and voxel meshes.

use super::{MeshSolid, Solid};
use crate::Real;
use glam::Vec3A;
use std::collections::{HashMap, HashSet};

/// SplitMix64: a small deterministic generator for test points.
pub(super) struct Rng(pub(super) u64);

impl Rng {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    pub(super) fn unit(&mut self) -> Real {
        (self.next_u64() >> 40) as Real / (1u64 << 24) as Real
    }

    /// Uniform in [lo, hi).
    pub(super) fn range(&mut self, lo: Real, hi: Real) -> Real {
        lo + (hi - lo) * self.unit()
    }

    /// Uniform in the box [lo, hi).
    pub(super) fn in_box(&mut self, lo: Vec3A, hi: Vec3A) -> Vec3A {
        Vec3A::new(
            self.range(lo.x, hi.x),
            self.range(lo.y, hi.y),
            self.range(lo.z, hi.z),
        )
    }

    /// Uniform on the unit sphere.
    pub(super) fn direction(&mut self) -> Vec3A {
        let z = self.range(-1.0, 1.0);
        let phi = self.range(0.0, std::f32::consts::TAU);
        let rho = (1.0 - z * z).max(0.0).sqrt();
        Vec3A::new(rho * phi.cos(), rho * phi.sin(), z)
    }
}

pub(super) fn test_box() -> Solid {
    Solid::Box {
        center: Vec3A::new(0.1, -0.2, 0.05),
        half_extents: Vec3A::new(0.5, 0.3, 0.4),
    }
}

pub(super) fn test_sphere() -> Solid {
    Solid::Sphere {
        center: Vec3A::new(-0.1, 0.2, 0.3),
        radius: 0.4,
    }
}

pub(super) fn test_cylinder() -> Solid {
    Solid::Cylinder {
        center: Vec3A::new(0.05, 0.1, -0.15),
        axis: Vec3A::new(1.0, 2.0, 2.0) / 3.0,
        radius: 0.3,
        half_height: 0.5,
    }
}

pub(super) fn primitives() -> Vec<(&'static str, Solid)> {
    vec![
        ("box", test_box()),
        ("sphere", test_sphere()),
        ("cylinder", test_cylinder()),
    ]
}

/// Uniform random points on a box's faces (analytic).
pub(super) fn random_on_box(rng: &mut Rng, center: Vec3A, h: Vec3A, count: usize) -> Vec<Vec3A> {
    let areas = [h.y * h.z, h.x * h.z, h.x * h.y];
    let total: Real = areas.iter().sum();
    (0..count)
        .map(|_| {
            let pick = rng.unit() * total;
            let axis = if pick < areas[0] {
                0
            } else if pick < areas[0] + areas[1] {
                1
            } else {
                2
            };
            let mut p = rng.in_box(-h, h);
            p[axis] = if rng.unit() < 0.5 { -h[axis] } else { h[axis] };
            center + p
        })
        .collect()
}

/// Uniform random points on the surface of a primitive (analytic).
pub(super) fn random_on_surface(solid: &Solid, rng: &mut Rng, count: usize) -> Vec<Vec3A> {
    match solid {
        Solid::Box {
            center,
            half_extents,
        } => random_on_box(rng, *center, *half_extents, count),
        Solid::Sphere { center, radius } => (0..count)
            .map(|_| *center + rng.direction() * *radius)
            .collect(),
        Solid::Cylinder {
            center,
            axis,
            radius,
            half_height,
        } => {
            let (u, v) = axis.any_orthonormal_pair();
            let side = 2.0 * radius * 2.0 * half_height;
            let caps = 2.0 * radius * radius;
            (0..count)
                .map(|_| {
                    let phi = rng.range(0.0, std::f32::consts::TAU);
                    let (t, rho) = if rng.unit() * (side + caps) < side {
                        (rng.range(-*half_height, *half_height), *radius)
                    } else {
                        let t = if rng.unit() < 0.5 { -1.0 } else { 1.0 };
                        (t * half_height, radius * rng.unit().sqrt())
                    };
                    *center + *axis * t + (u * phi.cos() + v * phi.sin()) * rho
                })
                .collect()
        }
        Solid::Mesh(mesh) => {
            let areas: Vec<Real> = mesh
                .triangles()
                .iter()
                .map(|t| {
                    let [a, b, c] = t.map(|k| mesh.vertices()[k as usize]);
                    0.5 * (b - a).cross(c - a).length()
                })
                .collect();
            let total: Real = areas.iter().sum();
            (0..count)
                .map(|_| {
                    let mut pick = rng.unit() * total;
                    let mut index = areas.len() - 1;
                    for (i, &area) in areas.iter().enumerate() {
                        if pick < area {
                            index = i;
                            break;
                        }
                        pick -= area;
                    }
                    let [a, b, c] = mesh.triangles()[index].map(|k| mesh.vertices()[k as usize]);
                    let (mut s, mut t) = (rng.unit(), rng.unit());
                    if s + t > 1.0 {
                        (s, t) = (1.0 - s, 1.0 - t);
                    }
                    a + (b - a) * s + (c - a) * t
                })
                .collect()
        }
    }
}

/// Exact analytic containment margin of a primitive: > 0 inside, < 0 outside (not a
/// distance, but its zero set is the surface).
pub(super) fn analytic_inside_margin(solid: &Solid, x: Vec3A) -> Real {
    match solid {
        Solid::Box {
            center,
            half_extents,
        } => (*half_extents - (x - *center).abs()).min_element(),
        Solid::Sphere { center, radius } => radius - (x - *center).length(),
        Solid::Cylinder {
            center,
            axis,
            radius,
            half_height,
        } => {
            let p = x - *center;
            let t = p.dot(*axis);
            (half_height - t.abs()).min(radius - (p - *axis * t).length())
        }
        Solid::Mesh(_) => unreachable!("primitives only"),
    }
}

pub(super) fn nearest(points: &[Vec3A], x: Vec3A) -> Real {
    points
        .iter()
        .map(|p| p.distance(x))
        .fold(Real::INFINITY, Real::min)
}

/// Smallest distance between two different points of the set.
pub(super) fn min_pair_distance(points: &[Vec3A]) -> Real {
    let mut best = Real::INFINITY;
    for (i, p) in points.iter().enumerate() {
        for q in &points[i + 1..] {
            best = best.min(p.distance(*q));
        }
    }
    best
}

/// Largest distance from a random surface point to its nearest sample.
pub(super) fn max_gap(samples: &[Vec3A], surface: &[Vec3A]) -> Real {
    surface
        .iter()
        .map(|&x| nearest(samples, x))
        .fold(0.0, Real::max)
}

pub(super) fn assert_no_exact_duplicates(points: &[Vec3A], what: &str) {
    let mut keys: Vec<[u32; 3]> = points
        .iter()
        .map(|p| [p.x.to_bits(), p.y.to_bits(), p.z.to_bits()])
        .collect();
    keys.sort_unstable();
    let before = keys.len();
    keys.dedup();
    assert_eq!(keys.len(), before, "{what}: duplicate samples");
}

/// Normals are unit vectors and point outward. Off the surface the normal is the
/// distance gradient: `x - d n` is a closest surface point, and inside a step `eps` along
/// `n` raises the signed distance by at least `eps`. On the surface a step along `n`
/// leaves the solid and a step against it does not.
pub(super) fn check_normals(solid: &Solid, points: &[Vec3A], what: &str) {
    let eps = 1e-3;
    for &x in points {
        let (d, n) = solid.signed_distance(x);
        assert!(
            (n.length() - 1.0).abs() < 1e-5,
            "{what}: |n| = {} at {x}",
            n.length()
        );
        if d.abs() > 2.0 * eps {
            let closest = x - n * d;
            let (d_closest, _) = solid.signed_distance(closest);
            assert!(
                d_closest.abs() < 1e-4,
                "{what}: x - d n = {closest} is {d_closest} off the surface (x {x}, d {d})"
            );
            if d < 0.0 {
                let (d_out, _) = solid.signed_distance(x + n * eps);
                assert!(
                    d_out >= d + 0.9 * eps,
                    "{what}: not outward at {x}: {d} -> {d_out}"
                );
            }
        } else if d.abs() < 1e-5 {
            let (d_out, _) = solid.signed_distance(x + n * eps);
            assert!(
                d_out > 0.5 * eps,
                "{what}: normal not outward at surface point {x}"
            );
            let (d_in, _) = solid.signed_distance(x - n * eps);
            assert!(
                d_in < 1e-5,
                "{what}: step against the normal leaves the solid at {x}"
            );
        }
    }
}

/// Unit voxels of a tripod: three arms from a corner cube (concave edges and corner).
pub(super) const TRIPOD: [[i32; 3]; 4] = [[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]];

/// The boundary of a union of unit voxels as outward counter-clockwise quads, scaled by
/// `size` and moved by `origin`: (vertices, quads).
pub(super) fn voxel_quads(
    voxels: &[[i32; 3]],
    size: Real,
    origin: Vec3A,
) -> (Vec<Vec3A>, Vec<[u32; 4]>) {
    let filled: HashSet<[i32; 3]> = voxels.iter().copied().collect();
    let mut index: HashMap<[i32; 3], u32> = HashMap::new();
    let mut vertices = Vec::new();
    let mut quads = Vec::new();
    for v in voxels {
        for axis in 0..3 {
            let (t1, t2) = ((axis + 1) % 3, (axis + 2) % 3);
            for side in [0, 1] {
                let mut neighbour = *v;
                neighbour[axis] += if side == 1 { 1 } else { -1 };
                if filled.contains(&neighbour) {
                    continue;
                }
                let offsets: [(i32, i32); 4] = if side == 1 {
                    [(0, 0), (1, 0), (1, 1), (0, 1)]
                } else {
                    [(0, 0), (0, 1), (1, 1), (1, 0)]
                };
                let quad = offsets.map(|(a, b)| {
                    let mut c = *v;
                    c[axis] += side;
                    c[t1] += a;
                    c[t2] += b;
                    *index.entry(c).or_insert_with(|| {
                        vertices.push(
                            origin + Vec3A::new(c[0] as Real, c[1] as Real, c[2] as Real) * size,
                        );
                        (vertices.len() - 1) as u32
                    })
                });
                quads.push(quad);
            }
        }
    }
    (vertices, quads)
}

pub(super) fn fan(quads: &[[u32; 4]]) -> Vec<[u32; 3]> {
    quads
        .iter()
        .flat_map(|q| [[q[0], q[1], q[2]], [q[0], q[2], q[3]]])
        .collect()
}

pub(super) fn voxel_solid(voxels: &[[i32; 3]], size: Real, origin: Vec3A) -> MeshSolid {
    let (vertices, quads) = voxel_quads(voxels, size, origin);
    MeshSolid::from_triangles("voxels", vertices, fan(&quads)).unwrap()
}

/// Checks a loaded cube mesh against the equivalent box.
pub(super) fn assert_matches_box(mesh: &MeshSolid, center: Vec3A, half: Real, what: &str) {
    let solid = Solid::Mesh(mesh.clone());
    let reference = Solid::Box {
        center,
        half_extents: Vec3A::splat(half),
    };
    let (lo, hi) = solid.bounds();
    assert!(
        (lo - (center - half)).abs().max_element() < 1e-6,
        "{what}: bounds"
    );
    assert!(
        (hi - (center + half)).abs().max_element() < 1e-6,
        "{what}: bounds"
    );
    assert!(
        (mesh.volume() - (2.0 * half).powi(3)).abs() < 1e-5,
        "{what}: volume"
    );
    let mut rng = Rng(4);
    let pad = Vec3A::splat(0.2);
    let mut inside = 0;
    let queries: Vec<Vec3A> = (0..2000).map(|_| rng.in_box(lo - pad, hi + pad)).collect();
    for &x in &queries {
        let (d, _) = solid.signed_distance(x);
        let (d_ref, _) = reference.signed_distance(x);
        assert!(
            (d - d_ref).abs() < 1e-4,
            "{what}: d {d} vs box {d_ref} at {x}"
        );
        if d_ref.abs() > 1e-4 {
            assert_eq!(
                solid.contains(x),
                reference.contains(x),
                "{what}: contains at {x}"
            );
            inside += usize::from(reference.contains(x));
        }
    }
    // The cube fills (2 half / (2 half + 0.4))^3 of the query box.
    let expected = 2000.0 * (2.0 * half / (2.0 * half + 0.4)).powi(3);
    assert!(
        inside as Real > 0.8 * expected,
        "{what}: only {inside} points inside"
    );
    check_normals(&solid, &queries, what);
}
