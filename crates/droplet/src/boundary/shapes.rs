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

use crate::Real;
use glam::Vec3A;
use parry3d::query::PointQueryWithLocation;
use parry3d::shape::{TriMesh, TriMeshFlags, TrianglePointLocation};
use std::collections::{HashMap, HashSet};
use std::f64::consts::{PI, TAU};
use std::path::Path;
use std::sync::Arc;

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

/// A closed (watertight), consistently and outward oriented triangle mesh (box frame, m).
///
/// Build one with [`MeshSolid::load`] or [`MeshSolid::from_triangles`]; both check the mesh.
/// Vertices with bit-identical positions are merged, unreferenced vertices are dropped, and
/// triangles that repeat a vertex (after merging) are dropped; so [`MeshSolid::vertices`] and
/// [`MeshSolid::triangles`] can differ from the input. Self-intersections are not detected.
#[derive(Clone)]
pub struct MeshSolid {
    /// Name used in messages (the file path, for loaded meshes).
    name: String,
    /// Merged vertex positions (m).
    vertices: Vec<Vec3A>,
    /// Outward-oriented triangles (counter-clockwise seen from outside), indices into `vertices`.
    triangles: Vec<[u32; 3]>,
    /// Axis-aligned bounds of the vertices (m).
    bounds: (Vec3A, Vec3A),
    /// Enclosed volume (m³, > 0).
    volume: Real,
    /// Below this distance to the surface (m) the normal is the pseudo-normal of the closest
    /// feature rather than the direction to the closest point (which is then round-off).
    normal_tolerance: Real,
    /// Bounding-volume hierarchy and pseudo-normals for point queries (shared by clones;
    /// behind a pointer so that `Solid` stays small).
    trimesh: Arc<TriMesh>,
}

impl std::fmt::Debug for MeshSolid {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("MeshSolid")
            .field("name", &self.name)
            .field("vertices", &self.vertices.len())
            .field("triangles", &self.triangles.len())
            .field("bounds", &self.bounds)
            .field("volume", &self.volume)
            .finish_non_exhaustive()
    }
}

/// Mesh file formats [`MeshSolid::load`] reads.
#[derive(Clone, Copy)]
enum MeshFormat {
    Obj,
    Ply,
}

impl MeshSolid {
    /// Loads an OBJ or PLY (ASCII or binary) triangle mesh (polygons are fan-triangulated),
    /// applies `x' = scale * x + translate`, and checks it is closed (every edge shared by
    /// exactly two triangles) and consistently oriented (flip the whole mesh if it is
    /// inside-out, i.e. negative signed volume). Errors are `String`s naming the file and
    /// the problem, e.g. "obstacle mesh scenes/x.obj: not closed: 12 edges belong to only
    /// one triangle; obstacles must be watertight", "…: cannot read: No such file…",
    /// "…: no triangles", "…: unsupported extension .stl (use .obj or .ply)".
    ///
    /// `scale` is dimensionless (file units to metres), `translate` is in metres. A negative
    /// `scale` mirrors the mesh (its orientation is then fixed by the flip). OBJ materials,
    /// normals and texture coordinates are ignored; in PLY files the `vertex` element's
    /// `x`, `y`, `z` and the `face` element's `vertex_indices` (or `vertex_index`) are read.
    pub fn load(path: &Path, scale: Real, translate: Vec3A) -> Result<Self, String> {
        let name = path.display().to_string();
        let fail = |problem: String| format!("obstacle mesh {name}: {problem}");
        if !scale.is_finite() || scale == 0.0 || !translate.is_finite() {
            return Err(fail(format!(
                "scale {scale} must be finite and non-zero and translate {translate} finite"
            )));
        }
        let format = match path.extension().and_then(|e| e.to_str()) {
            Some(e) if e.eq_ignore_ascii_case("obj") => MeshFormat::Obj,
            Some(e) if e.eq_ignore_ascii_case("ply") => MeshFormat::Ply,
            Some(e) => {
                return Err(fail(format!(
                    "unsupported extension .{e} (use .obj or .ply)"
                )));
            }
            None => return Err(fail("no file extension (use .obj or .ply)".to_string())),
        };
        let bytes = std::fs::read(path).map_err(|e| fail(format!("cannot read: {e}")))?;
        let (vertices, triangles) = match format {
            MeshFormat::Obj => parse_obj(&bytes),
            MeshFormat::Ply => parse_ply(&bytes),
        }
        .map_err(fail)?;
        let vertices = vertices
            .into_iter()
            .map(|v| scale * v + translate)
            .collect();
        Self::from_triangles(&name, vertices, triangles)
    }

    /// Same checks, from memory (name is used in messages).
    ///
    /// `vertices` are in metres; `triangles` index into `vertices`. The mesh must be closed,
    /// manifold (every edge shared by exactly two triangles), consistently oriented, free of
    /// zero-area triangles and enclose a non-zero volume; an inside-out mesh (negative signed
    /// volume) is flipped. Inner shells with inward-facing triangles (cavities) are allowed.
    pub fn from_triangles(
        name: &str,
        vertices: Vec<Vec3A>,
        triangles: Vec<[u32; 3]>,
    ) -> Result<Self, String> {
        let fail = |problem: String| format!("obstacle mesh {name}: {problem}");
        if let Some(i) = vertices.iter().position(|v| !v.is_finite()) {
            return Err(fail(format!("vertex {i} is not finite")));
        }
        if let Some((t, k)) = triangles.iter().enumerate().find_map(|(t, tri)| {
            tri.iter()
                .find(|&&k| k as usize >= vertices.len())
                .map(|&k| (t, k))
        }) {
            return Err(fail(format!(
                "triangle {t} refers to vertex {k}, but there are only {} vertices",
                vertices.len()
            )));
        }

        // Merge bit-identical positions (-0.0 counts as 0.0), in order of first use.
        let mut merged: Vec<Vec3A> = Vec::new();
        let mut by_position: HashMap<[u32; 3], u32> = HashMap::new();
        let mut remap = vec![u32::MAX; vertices.len()];
        let mut tris: Vec<[u32; 3]> = Vec::with_capacity(triangles.len());
        let mut input_index: Vec<usize> = Vec::with_capacity(triangles.len());
        for (t, tri) in triangles.iter().enumerate() {
            let mut out = [0u32; 3];
            for (o, &k) in out.iter_mut().zip(tri) {
                let k = k as usize;
                if remap[k] == u32::MAX {
                    let v = vertices[k] + Vec3A::ZERO;
                    let key = [v.x.to_bits(), v.y.to_bits(), v.z.to_bits()];
                    remap[k] = *by_position.entry(key).or_insert_with(|| {
                        merged.push(v);
                        (merged.len() - 1) as u32
                    });
                }
                *o = remap[k];
            }
            if out[0] != out[1] && out[1] != out[2] && out[0] != out[2] {
                tris.push(out);
                input_index.push(t);
            }
        }
        if tris.is_empty() {
            return Err(fail("no triangles".to_string()));
        }
        let vertices = merged;
        let bounds = vertices.iter().fold(
            (
                Vec3A::splat(Real::INFINITY),
                Vec3A::splat(Real::NEG_INFINITY),
            ),
            |(lo, hi), &v| (lo.min(v), hi.max(v)),
        );
        let diagonal = f64::from((bounds.1 - bounds.0).length());
        let to_f64 = |v: Vec3A| glam::DVec3::new(v.x.into(), v.y.into(), v.z.into());

        // Zero-area triangles have no normal and break the inside test.
        for (tri, &t) in tris.iter().zip(&input_index) {
            let [a, b, c] = tri.map(|k| to_f64(vertices[k as usize]));
            if (b - a).cross(c - a).length() <= 1e-12 * diagonal * diagonal {
                return Err(fail(format!(
                    "triangle {t} has zero area (its vertices are collinear); \
                     remove degenerate triangles"
                )));
            }
        }

        // Closed and manifold: every undirected edge in exactly two triangles; consistently
        // oriented: those two traverse it in opposite directions.
        let mut edges: HashMap<(u32, u32), (u32, i32)> = HashMap::new();
        for tri in &tris {
            for (a, b) in triangle_edges(tri) {
                let entry = edges.entry((a.min(b), a.max(b))).or_insert((0, 0));
                entry.0 += 1;
                entry.1 += if a < b { 1 } else { -1 };
            }
        }
        let open = edges.values().filter(|e| e.0 == 1).count();
        let non_manifold = edges.values().filter(|e| e.0 > 2).count();
        let misoriented = edges.values().filter(|e| e.0 == 2 && e.1 != 0).count();
        let count = |n: usize| {
            if n == 1 {
                "1 edge".to_string()
            } else {
                format!("{n} edges")
            }
        };
        if open > 0 {
            let verb = if open == 1 { "belongs" } else { "belong" };
            return Err(fail(format!(
                "not closed: {} {verb} to only one triangle; obstacles must be watertight",
                count(open)
            )));
        }
        if non_manifold > 0 {
            let verb = if non_manifold == 1 { "is" } else { "are" };
            return Err(fail(format!(
                "not manifold: {} {verb} shared by more than two triangles",
                count(non_manifold)
            )));
        }
        if misoriented > 0 {
            let verb = if misoriented == 1 { "is" } else { "are" };
            return Err(fail(format!(
                "not consistently oriented: {} {verb} traversed in the same direction by both \
                 of its triangles; make all faces wind the same way",
                count(misoriented)
            )));
        }

        // Signed volume (divergence theorem), about the bounds' centre against cancellation.
        let origin = to_f64(0.5 * (bounds.0 + bounds.1));
        let mut volume: f64 = tris
            .iter()
            .map(|tri| {
                let [a, b, c] = tri.map(|k| to_f64(vertices[k as usize]) - origin);
                a.dot(b.cross(c)) / 6.0
            })
            .sum();
        if volume.abs() <= 1e-9 * diagonal.powi(3) {
            return Err(fail("encloses no volume".to_string()));
        }
        if volume < 0.0 {
            // Inside-out: flip every triangle.
            for tri in &mut tris {
                tri.swap(1, 2);
            }
            volume = -volume;
        }

        let parry_vertices = vertices.iter().map(|&v| to_parry(v)).collect();
        let trimesh = TriMesh::with_flags(parry_vertices, tris.clone(), TriMeshFlags::ORIENTED)
            .map_err(|e| fail(format!("cannot build the point-query structure: {e}")))?;
        Ok(Self {
            name: name.to_string(),
            vertices,
            triangles: tris,
            bounds,
            volume: volume as Real,
            normal_tolerance: (1e-5 * diagonal) as Real,
            trimesh: Arc::new(trimesh),
        })
    }

    /// The merged vertex positions (m).
    pub fn vertices(&self) -> &[Vec3A] {
        &self.vertices
    }

    /// The triangles, oriented counter-clockwise seen from outside (indices into
    /// [`MeshSolid::vertices`]).
    pub fn triangles(&self) -> &[[u32; 3]] {
        &self.triangles
    }

    /// The name used in messages (the file path for loaded meshes).
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The enclosed volume (m³, > 0).
    pub fn volume(&self) -> Real {
        self.volume
    }

    /// Signed distance (m) and outward unit normal; see [`Solid::signed_distance`].
    fn signed_distance(&self, x: Vec3A) -> (Real, Vec3A) {
        let (projection, (triangle, location)) = self
            .trimesh
            .project_local_point_and_get_location(to_parry(x), false);
        let closest = from_parry(projection.point);
        let sign: Real = if projection.is_inside { -1.0 } else { 1.0 };
        let delta = x - closest;
        let distance = delta.length();
        let normal = if distance > self.normal_tolerance {
            delta * (sign / distance)
        } else {
            self.feature_normal(triangle, location)
        };
        (sign * distance, normal)
    }

    /// The outward unit normal at a point of triangle `triangle` given by `location`: the
    /// face normal inside the face, the angle-weighted pseudo-normal on edges and vertices.
    /// Barycentric weights below 1e-5 count as zero, so that points on an edge (such as
    /// surface samples) get the edge's normal even when the projection reports the face.
    fn feature_normal(&self, triangle: u32, location: TrianglePointLocation) -> Vec3A {
        const SNAP: Real = 1e-5;
        let tri = self.triangles[triangle as usize];
        let [a, b, c] = tri.map(|k| self.vertices[k as usize]);
        let face = (b - a).cross(c - a).normalize_or(Vec3A::Z);
        // Barycentric weights of the triangle's vertices A, B, C. parry numbers the edges
        // 0: AB, 1: BC, 2: AC, with the weights of their endpoints in that order.
        let weights: [Real; 3] = match location {
            TrianglePointLocation::OnFace(_, w) => w,
            TrianglePointLocation::OnEdge(0, [wa, wb]) => [wa, wb, 0.0],
            TrianglePointLocation::OnEdge(1, [wb, wc]) => [0.0, wb, wc],
            TrianglePointLocation::OnEdge(_, [wa, wc]) => [wa, 0.0, wc],
            TrianglePointLocation::OnVertex(i) => {
                let mut w = [0.0; 3];
                w[(i as usize).min(2)] = 1.0;
                w
            }
            TrianglePointLocation::OnSolid => return face,
        };
        let Some(pseudo) = self.trimesh.pseudo_normals_if_oriented() else {
            return face;
        };
        let zero = weights.map(|w| w < SNAP);
        let feature = match zero {
            // On an edge: edge 0 (AB) has C's weight zero, edge 1 (BC) A's, edge 2 (AC) B's.
            [false, false, true] | [true, false, false] | [false, true, false] => {
                let edge = if zero[2] {
                    0
                } else if zero[0] {
                    1
                } else {
                    2
                };
                pseudo
                    .edges_pseudo_normal
                    .get(triangle as usize)
                    .map(|e| e[edge])
            }
            // On a vertex: the one weight that is not zero.
            [false, true, true] | [true, false, true] | [true, true, false] => {
                let vertex = zero.iter().position(|z| !z).unwrap_or(0);
                pseudo
                    .vertices_pseudo_normal
                    .get(tri[vertex] as usize)
                    .copied()
            }
            _ => None,
        };
        feature.map_or(face, |n| from_parry(n).normalize_or(face))
    }

    /// Surface samples; see [`Solid::sample_surface`].
    fn sample_surface(&self, spacing: Real) -> Vec<Vec3A> {
        // Vertices once, then each edge's interior once, then each triangle's interior.
        let mut out = self.vertices.clone();
        let mut seen: HashSet<(u32, u32)> = HashSet::new();
        for tri in &self.triangles {
            for (a, b) in triangle_edges(tri) {
                let key = (a.min(b), a.max(b));
                if seen.insert(key) {
                    let p = self.vertices[key.0 as usize];
                    let q = self.vertices[key.1 as usize];
                    let n = intervals_at_most(p.distance(q), spacing);
                    out.extend((1..n).map(|k| p.lerp(q, k as Real / n as Real)));
                }
            }
        }
        for tri in &self.triangles {
            let [a, b, c] = tri.map(|k| self.vertices[k as usize]);
            let longest = a.distance(b).max(b.distance(c)).max(c.distance(a));
            let n = intervals_at_most(longest, spacing);
            let (ab, ac) = ((b - a) / n as Real, (c - a) / n as Real);
            // Barycentric grid points with all three coordinates >= 1/n.
            for i in 1..n {
                for j in 1..n - i {
                    out.push(a + ab * i as Real + ac * j as Real);
                }
            }
        }
        out
    }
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
            } => {
                let h = half_extents.abs();
                let n = [0, 1, 2].map(|axis| {
                    if h[axis] == 0.0 {
                        0
                    } else {
                        intervals_at_most(2.0 * h[axis], spacing)
                    }
                });
                lattice_box_surface(*center - h, *center + h, n)
            }
            Solid::Sphere { center, radius } => sample_sphere(*center, *radius, spacing),
            Solid::Cylinder {
                center,
                axis,
                radius,
                half_height,
            } => sample_cylinder(*center, *axis, *radius, *half_height, spacing),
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
            } => box_signed_distance(*center, half_extents.abs(), x),
            Solid::Sphere { center, radius } => {
                let p = x - *center;
                let r = p.length();
                let normal = if r > 0.0 { p / r } else { Vec3A::Z };
                (r - radius, normal)
            }
            Solid::Cylinder {
                center,
                axis,
                radius,
                half_height,
            } => cylinder_signed_distance(*center, *axis, *radius, *half_height, x),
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
            Solid::Mesh(mesh) => {
                let per_triangle: f64 = mesh
                    .triangles
                    .iter()
                    .map(|tri| {
                        let [a, b, c] = tri.map(|k| mesh.vertices[k as usize]);
                        let longest = a.distance(b).max(b.distance(c)).max(c.distance(a));
                        let n = (f64::from(longest) / s).ceil() + 1.0;
                        // Interior grid points plus the triangle's three edges.
                        0.5 * n * n + 3.0 * n
                    })
                    .sum();
                return mesh.vertices.len() as f64 + per_triangle;
            }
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
            } => {
                // Per world axis: the axis segment's extent plus the cap disc's extent.
                let a = axis.normalize_or(Vec3A::Z);
                let disc = (Vec3A::ONE - a * a).max(Vec3A::ZERO).powf(0.5) * *radius;
                let extent = a.abs() * *half_height + disc;
                (*center - extent, *center + extent)
            }
            Solid::Mesh(mesh) => mesh.bounds,
        }
    }
}

/// Points on the six faces of the cube `[-half_size, half_size]^3`, on a regular lattice
/// with `round(2 half_size / spacing)` intervals per edge (at least 1), each point once
/// (edges and corners not duplicated).
///
/// `half_size` and `spacing` are in metres. With `n` intervals there are
/// `(n + 1)³ - (n - 1)³` points.
///
/// # Panics
///
/// If `spacing` is not positive and finite.
pub fn sample_cube_walls(half_size: Real, spacing: Real) -> Vec<Vec3A> {
    assert!(
        spacing.is_finite() && spacing > 0.0,
        "sample spacing must be positive and finite, got {spacing}"
    );
    let n = (f64::from(2.0 * half_size) / f64::from(spacing))
        .round()
        .max(1.0) as usize;
    lattice_box_surface(Vec3A::splat(-half_size), Vec3A::splat(half_size), [n; 3])
}

/// The three directed edges of a triangle.
fn triangle_edges(tri: &[u32; 3]) -> [(u32, u32); 3] {
    [(tri[0], tri[1]), (tri[1], tri[2]), (tri[2], tri[0])]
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

/// The lattice points on the surface of the box `[min, max]` with `n[axis]` intervals along
/// each axis (0: the box is flat along that axis), each point once, ordered by z, y, x.
fn lattice_box_surface(min: Vec3A, max: Vec3A, n: [usize; 3]) -> Vec<Vec3A> {
    let coordinate = |axis: usize, i: usize| -> Real {
        if i == 0 {
            min[axis]
        } else if i == n[axis] {
            max[axis]
        } else {
            let t = i as f64 / n[axis] as f64;
            (f64::from(min[axis]) + t * (f64::from(max[axis]) - f64::from(min[axis]))) as Real
        }
    };
    let [nx, ny, nz] = n;
    let mut out = Vec::new();
    for k in 0..=nz {
        for j in 0..=ny {
            let on_side = j == 0 || j == ny || k == 0 || k == nz;
            let (y, z) = (coordinate(1, j), coordinate(2, k));
            if on_side {
                out.extend((0..=nx).map(|i| Vec3A::new(coordinate(0, i), y, z)));
            } else {
                out.push(Vec3A::new(min.x, y, z));
                if nx > 0 {
                    out.push(Vec3A::new(max.x, y, z));
                }
            }
        }
    }
    out
}

/// Golden-angle (Fibonacci) points on a sphere, `ceil(4 π r² / spacing²)` of them.
fn sample_sphere(center: Vec3A, radius: Real, spacing: Real) -> Vec<Vec3A> {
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

/// Rings on the side and concentric rings on the caps of a closed cylinder.
fn sample_cylinder(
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

/// Exact signed distance and outward normal of the box `center ± h` (`h >= 0`).
fn box_signed_distance(center: Vec3A, h: Vec3A, x: Vec3A) -> (Real, Vec3A) {
    let p = x - center;
    let q = p.abs() - h;
    let outside = q.max(Vec3A::ZERO);
    let distance = outside.length();
    if distance > 0.0 {
        return (distance, p.signum() * outside / distance);
    }
    // Inside or on the surface: the nearest face is the one with the largest q.
    let depth = q.max_element();
    let axis = (0..3).find(|&i| q[i] == depth).unwrap_or(0);
    let mut normal = Vec3A::ZERO;
    normal[axis] = p[axis].signum();
    (depth, normal)
}

/// Exact signed distance and outward normal of a closed cylinder.
fn cylinder_signed_distance(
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

/// glam 0.34 vector to the vector type of `parry3d`.
fn to_parry(v: Vec3A) -> parry3d::math::Vector {
    parry3d::math::Vector::new(v.x, v.y, v.z)
}

/// The vector type of `parry3d` to glam 0.34.
fn from_parry(v: parry3d::math::Vector) -> Vec3A {
    Vec3A::new(v.x, v.y, v.z)
}

/// Vertices and fan-triangulated faces of an OBJ file (all objects and groups together).
fn parse_obj(bytes: &[u8]) -> Result<(Vec<Vec3A>, Vec<[u32; 3]>), String> {
    // Triangulated (fans), points and lines dropped, faces indexing the positions directly
    // (a single index would split vertices by normal or texture coordinate).
    let options = tobj::LoadOptions {
        single_index: false,
        ..tobj::GPU_LOAD_OPTIONS
    };
    // Material libraries are not needed: report them missing.
    let (models, _materials) =
        tobj::load_obj_buf(&mut std::io::Cursor::new(bytes), &options, |_| {
            Err(tobj::LoadError::OpenFileFailed)
        })
        .map_err(|e| format!("cannot parse as OBJ: {e}"))?;
    let mut vertices = Vec::new();
    let mut triangles = Vec::new();
    for model in &models {
        let offset = vertices.len() as u32;
        vertices.extend(
            model
                .mesh
                .positions
                .chunks_exact(3)
                .map(|p| Vec3A::new(p[0], p[1], p[2])),
        );
        triangles.extend(
            model
                .mesh
                .indices
                .chunks_exact(3)
                .map(|t| [t[0] + offset, t[1] + offset, t[2] + offset]),
        );
    }
    Ok((vertices, triangles))
}

/// Vertices and fan-triangulated faces of an ASCII or binary PLY file.
fn parse_ply(bytes: &[u8]) -> Result<(Vec<Vec3A>, Vec<[u32; 3]>), String> {
    use ply_rs_bw::parser::Parser;
    use ply_rs_bw::ply::DefaultElement;
    let ply = Parser::<DefaultElement>::new()
        .read_ply(&mut std::io::Cursor::new(bytes))
        .map_err(|e| format!("cannot parse as PLY: {e}"))?;
    let empty = Vec::new();
    let vertex_elements = ply.payload.get("vertex").unwrap_or(&empty);
    let mut vertices = Vec::with_capacity(vertex_elements.len());
    for (i, element) in vertex_elements.iter().enumerate() {
        let coordinate = |key: &str| {
            element
                .get(key)
                .and_then(|p| p.to_f32_lossy())
                .ok_or_else(|| format!("vertex {i} has no numeric property {key}"))
        };
        vertices.push(Vec3A::new(
            coordinate("x")?,
            coordinate("y")?,
            coordinate("z")?,
        ));
    }
    let mut triangles = Vec::new();
    for (f, element) in ply.payload.get("face").unwrap_or(&empty).iter().enumerate() {
        let indices = element
            .get("vertex_indices")
            .or_else(|| element.get("vertex_index"))
            .and_then(|p| p.to_u32_list())
            .ok_or_else(|| {
                format!("face {f} has no integer list property vertex_indices (or vertex_index)")
            })?;
        if indices.len() < 3 {
            return Err(format!("face {f} has fewer than 3 vertices"));
        }
        triangles.extend(indices.windows(2).skip(1).map(|w| [indices[0], w[0], w[1]]));
    }
    Ok((vertices, triangles))
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Write;

    /// SplitMix64: a small deterministic generator for test points.
    struct Rng(u64);

    impl Rng {
        fn next_u64(&mut self) -> u64 {
            self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = self.0;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            z ^ (z >> 31)
        }

        /// Uniform in [0, 1).
        fn unit(&mut self) -> Real {
            (self.next_u64() >> 40) as Real / (1u64 << 24) as Real
        }

        /// Uniform in [lo, hi).
        fn range(&mut self, lo: Real, hi: Real) -> Real {
            lo + (hi - lo) * self.unit()
        }

        /// Uniform in the box [lo, hi).
        fn in_box(&mut self, lo: Vec3A, hi: Vec3A) -> Vec3A {
            Vec3A::new(
                self.range(lo.x, hi.x),
                self.range(lo.y, hi.y),
                self.range(lo.z, hi.z),
            )
        }

        /// Uniform on the unit sphere.
        fn direction(&mut self) -> Vec3A {
            let z = self.range(-1.0, 1.0);
            let phi = self.range(0.0, std::f32::consts::TAU);
            let rho = (1.0 - z * z).max(0.0).sqrt();
            Vec3A::new(rho * phi.cos(), rho * phi.sin(), z)
        }
    }

    fn test_box() -> Solid {
        Solid::Box {
            center: Vec3A::new(0.1, -0.2, 0.05),
            half_extents: Vec3A::new(0.5, 0.3, 0.4),
        }
    }

    fn test_sphere() -> Solid {
        Solid::Sphere {
            center: Vec3A::new(-0.1, 0.2, 0.3),
            radius: 0.4,
        }
    }

    fn test_cylinder() -> Solid {
        Solid::Cylinder {
            center: Vec3A::new(0.05, 0.1, -0.15),
            axis: Vec3A::new(1.0, 2.0, 2.0) / 3.0,
            radius: 0.3,
            half_height: 0.5,
        }
    }

    fn primitives() -> Vec<(&'static str, Solid)> {
        vec![
            ("box", test_box()),
            ("sphere", test_sphere()),
            ("cylinder", test_cylinder()),
        ]
    }

    /// Uniform random points on a box's faces (analytic).
    fn random_on_box(rng: &mut Rng, center: Vec3A, h: Vec3A, count: usize) -> Vec<Vec3A> {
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
    fn random_on_surface(solid: &Solid, rng: &mut Rng, count: usize) -> Vec<Vec3A> {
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
                        let [a, b, c] =
                            mesh.triangles()[index].map(|k| mesh.vertices()[k as usize]);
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
    fn analytic_inside_margin(solid: &Solid, x: Vec3A) -> Real {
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

    fn nearest(points: &[Vec3A], x: Vec3A) -> Real {
        points
            .iter()
            .map(|p| p.distance(x))
            .fold(Real::INFINITY, Real::min)
    }

    /// Smallest distance between two different points of the set.
    fn min_pair_distance(points: &[Vec3A]) -> Real {
        let mut best = Real::INFINITY;
        for (i, p) in points.iter().enumerate() {
            for q in &points[i + 1..] {
                best = best.min(p.distance(*q));
            }
        }
        best
    }

    /// Largest distance from a random surface point to its nearest sample.
    fn max_gap(samples: &[Vec3A], surface: &[Vec3A]) -> Real {
        surface
            .iter()
            .map(|&x| nearest(samples, x))
            .fold(0.0, Real::max)
    }

    fn assert_no_exact_duplicates(points: &[Vec3A], what: &str) {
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
    fn check_normals(solid: &Solid, points: &[Vec3A], what: &str) {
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

    #[test]
    fn box_lattice_spacing_is_at_most_the_requested_one() {
        // 2 * 0.35 / 0.1 = 7 intervals along x, 2 * 0.26 / 0.1 = 5.2 -> 6 along y, 1 along z.
        let solid = Solid::Box {
            center: Vec3A::ZERO,
            half_extents: Vec3A::new(0.35, 0.26, 0.04),
        };
        let samples = solid.sample_surface(0.1);
        let n = [7usize, 6, 1];
        let expected = (n[0] + 1) * (n[1] + 1) * (n[2] + 1) - (n[0] - 1) * (n[1] - 1) * (n[2] - 1);
        assert_eq!(samples.len(), expected);
        assert_no_exact_duplicates(&samples, "box");
    }

    #[test]
    fn cube_walls_are_a_duplicate_free_lattice_with_the_expected_count() {
        let mut rng = Rng(2);
        for (half_size, spacing) in [(0.5, 0.1), (0.5, 0.14), (1.0, 0.07), (0.01, 0.1)] {
            let n = ((2.0 * half_size / spacing) as f64).round().max(1.0) as usize;
            let walls = sample_cube_walls(half_size, spacing);
            let what = format!("cube walls {half_size}/{spacing}");
            assert_eq!(walls.len(), (n + 1).pow(3) - (n - 1).pow(3), "{what}");
            assert_no_exact_duplicates(&walls, &what);
            for p in &walls {
                assert!(
                    (p.abs().max_element() - half_size).abs() < 1e-6,
                    "{what}: {p}"
                );
            }
            let step = 2.0 * half_size / n as Real;
            let surface = random_on_box(&mut rng, Vec3A::ZERO, Vec3A::splat(half_size), 3000);
            let gap = max_gap(&walls, &surface);
            // The lattice step is round(2 h / s) -> within a factor 1.5 of s; the farthest a
            // face point can be from a lattice point is step / sqrt 2.
            assert!(gap <= step / Real::sqrt(2.0) + 1e-6, "{what}: gap {gap}");
            if step >= spacing {
                assert!(gap <= 1.0 * step, "{what}");
            }
            let closest = min_pair_distance(&walls);
            assert!(
                (closest - step).abs() < 1e-5,
                "{what}: closest {closest}, step {step}"
            );
            if 2.0 * half_size >= spacing {
                assert!(closest >= 0.5 * spacing, "{what}: closest {closest}");
            }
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

    // ---- Meshes -------------------------------------------------------------------------

    /// Unit voxels of a tripod: three arms from a corner cube (concave edges and corner).
    const TRIPOD: [[i32; 3]; 4] = [[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]];

    /// The boundary of a union of unit voxels as outward counter-clockwise quads, scaled by
    /// `size` and moved by `origin`: (vertices, quads).
    fn voxel_quads(voxels: &[[i32; 3]], size: Real, origin: Vec3A) -> (Vec<Vec3A>, Vec<[u32; 4]>) {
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
                                origin
                                    + Vec3A::new(c[0] as Real, c[1] as Real, c[2] as Real) * size,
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

    fn fan(quads: &[[u32; 4]]) -> Vec<[u32; 3]> {
        quads
            .iter()
            .flat_map(|q| [[q[0], q[1], q[2]], [q[0], q[2], q[3]]])
            .collect()
    }

    fn voxel_solid(voxels: &[[i32; 3]], size: Real, origin: Vec3A) -> MeshSolid {
        let (vertices, quads) = voxel_quads(voxels, size, origin);
        MeshSolid::from_triangles("voxels", vertices, fan(&quads)).unwrap()
    }

    fn voxel_contains(voxels: &[[i32; 3]], size: Real, origin: Vec3A, x: Vec3A) -> bool {
        let c = ((x - origin) / size).floor();
        voxels.contains(&[c.x as i32, c.y as i32, c.z as i32])
    }

    /// Closest point of triangle abc to p (Voronoi regions of vertices, edges, face).
    fn closest_on_triangle(p: Vec3A, a: Vec3A, b: Vec3A, c: Vec3A) -> Vec3A {
        let (ab, ac, ap) = (b - a, c - a, p - a);
        let (d1, d2) = (ab.dot(ap), ac.dot(ap));
        if d1 <= 0.0 && d2 <= 0.0 {
            return a;
        }
        let bp = p - b;
        let (d3, d4) = (ab.dot(bp), ac.dot(bp));
        if d3 >= 0.0 && d4 <= d3 {
            return b;
        }
        let vc = d1 * d4 - d3 * d2;
        if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
            return a + ab * (d1 / (d1 - d3));
        }
        let cp = p - c;
        let (d5, d6) = (ab.dot(cp), ac.dot(cp));
        if d6 >= 0.0 && d5 <= d6 {
            return c;
        }
        let vb = d5 * d2 - d1 * d6;
        if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
            return a + ac * (d2 / (d2 - d6));
        }
        let va = d3 * d6 - d5 * d4;
        if va <= 0.0 && d4 - d3 >= 0.0 && d5 - d6 >= 0.0 {
            return b + (c - b) * ((d4 - d3) / ((d4 - d3) + (d5 - d6)));
        }
        let denominator = 1.0 / (va + vb + vc);
        a + ab * (vb * denominator) + ac * (vc * denominator)
    }

    fn brute_force_distance(mesh: &MeshSolid, x: Vec3A) -> Real {
        mesh.triangles()
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|k| mesh.vertices()[k as usize]);
                closest_on_triangle(x, a, b, c).distance(x)
            })
            .fold(Real::INFINITY, Real::min)
    }

    /// Writes `contents` to `dir/name` and returns the path.
    fn write_file(dir: &tempfile::TempDir, name: &str, contents: &[u8]) -> std::path::PathBuf {
        let path = dir.path().join(name);
        std::fs::File::create(&path)
            .unwrap()
            .write_all(contents)
            .unwrap();
        path
    }

    /// OBJ text of quads with per-face normals (`f v//n`), as exporters write them.
    fn obj_text(vertices: &[Vec3A], quads: &[[u32; 4]]) -> String {
        let mut s = String::from("# test cube\nmtllib missing.mtl\no cube\n");
        for v in vertices {
            s += &format!("v {} {} {}\n", v.x, v.y, v.z);
        }
        for q in quads {
            let [a, b, c] = [q[0], q[1], q[2]].map(|k| vertices[k as usize]);
            let n = (b - a).cross(c - a).normalize();
            s += &format!("vn {} {} {}\n", n.x, n.y, n.z);
        }
        for (i, q) in quads.iter().enumerate() {
            let n = i + 1;
            s += &format!(
                "f {}//{n} {}//{n} {}//{n} {}//{n}\n",
                q[0] + 1,
                q[1] + 1,
                q[2] + 1,
                q[3] + 1
            );
        }
        s
    }

    /// ASCII PLY of quads (uchar count, int indices).
    fn ply_ascii(vertices: &[Vec3A], quads: &[[u32; 4]]) -> String {
        let mut s = format!(
            "ply\nformat ascii 1.0\ncomment test cube\nelement vertex {}\nproperty float x\n\
             property float y\nproperty float z\nelement face {}\n\
             property list uchar int vertex_indices\nend_header\n",
            vertices.len(),
            quads.len()
        );
        for v in vertices {
            s += &format!("{} {} {}\n", v.x, v.y, v.z);
        }
        for q in quads {
            s += &format!("4 {} {} {} {}\n", q[0], q[1], q[2], q[3]);
        }
        s
    }

    /// Binary little-endian PLY of triangles (double coordinates, uchar count, uint indices).
    fn ply_binary(vertices: &[Vec3A], triangles: &[[u32; 3]]) -> Vec<u8> {
        let mut bytes = format!(
            "ply\nformat binary_little_endian 1.0\nelement vertex {}\nproperty double x\n\
             property double y\nproperty double z\nelement face {}\n\
             property list uchar uint vertex_indices\nend_header\n",
            vertices.len(),
            triangles.len()
        )
        .into_bytes();
        for v in vertices {
            for c in [v.x, v.y, v.z] {
                bytes.extend_from_slice(&f64::from(c).to_le_bytes());
            }
        }
        for t in triangles {
            bytes.push(3);
            for k in t {
                bytes.extend_from_slice(&k.to_le_bytes());
            }
        }
        bytes
    }

    /// Checks a loaded cube mesh against the equivalent box.
    fn assert_matches_box(mesh: &MeshSolid, center: Vec3A, half: Real, what: &str) {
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

    #[test]
    fn cube_meshes_load_from_obj_and_ply_and_match_the_box() {
        let (unit_vertices, quads) = voxel_quads(&[[0, 0, 0]], 2.0, Vec3A::splat(-1.0));
        assert_eq!((unit_vertices.len(), quads.len()), (8, 6));
        let (scale, translate) = (0.3, Vec3A::new(0.1, -0.05, 0.2));
        let dir = tempfile::tempdir().unwrap();
        let files = [
            write_file(
                &dir,
                "cube.obj",
                obj_text(&unit_vertices, &quads).as_bytes(),
            ),
            write_file(
                &dir,
                "cube.PLY",
                ply_ascii(&unit_vertices, &quads).as_bytes(),
            ),
            write_file(
                &dir,
                "cube_binary.ply",
                &ply_binary(&unit_vertices, &fan(&quads)),
            ),
        ];
        for path in &files {
            let mesh = MeshSolid::load(path, scale, translate)
                .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            assert_eq!(mesh.vertices().len(), 8, "{}", path.display());
            assert_eq!(mesh.triangles().len(), 12, "{}", path.display());
            assert_eq!(mesh.name(), path.display().to_string());
            assert_matches_box(&mesh, translate, scale, &path.display().to_string());
        }
    }

    #[test]
    fn inside_out_mesh_is_flipped_and_split_vertices_are_merged() {
        let (vertices, quads) = voxel_quads(&[[0, 0, 0]], 0.4, Vec3A::splat(-0.2));
        let inverted: Vec<[u32; 3]> = fan(&quads).iter().map(|t| [t[0], t[2], t[1]]).collect();
        let mesh =
            MeshSolid::from_triangles("inverted", vertices.clone(), inverted.clone()).unwrap();
        assert_matches_box(&mesh, Vec3A::ZERO, 0.2, "inverted");
        // Same triangles as the outward cube (vertex indices are renumbered by first use).
        for (t, original) in mesh.triangles().iter().zip(&fan(&quads)) {
            let positions = |tri: &[u32; 3], v: &[Vec3A]| tri.map(|k| v[k as usize]);
            assert_eq!(
                positions(t, mesh.vertices()),
                positions(original, &vertices),
                "flipped back"
            );
        }
        // Every triangle with its own copies of the vertices (as in STL-like exports).
        let split_vertices: Vec<Vec3A> = fan(&quads)
            .iter()
            .flat_map(|t| t.map(|k| vertices[k as usize]))
            .collect();
        let split_triangles: Vec<[u32; 3]> =
            (0..12u32).map(|t| [3 * t, 3 * t + 1, 3 * t + 2]).collect();
        let mesh = MeshSolid::from_triangles("split", split_vertices, split_triangles).unwrap();
        assert_eq!(mesh.vertices().len(), 8);
        assert_matches_box(&mesh, Vec3A::ZERO, 0.2, "split");
    }

    #[test]
    fn concave_mesh_and_mesh_with_a_cavity_agree_with_voxel_containment() {
        // The tripod has concave edges and a concave corner; the hollow cube (3^3 voxels
        // without the centre) has an inner shell facing into the cavity.
        let hollow: Vec<[i32; 3]> = (0..27)
            .map(|i| [i % 3, (i / 3) % 3, i / 9])
            .filter(|v| *v != [1, 1, 1])
            .collect();
        let mut rng = Rng(5);
        for (what, voxels, size) in [("tripod", TRIPOD.to_vec(), 0.2), ("hollow", hollow, 0.15)] {
            let origin = Vec3A::new(-0.13, 0.07, -0.21);
            let mesh = voxel_solid(&voxels, size, origin);
            let expected_volume = voxels.len() as Real * size.powi(3);
            assert!(
                (mesh.volume() - expected_volume).abs() < 1e-5,
                "{what}: volume"
            );
            let solid = Solid::Mesh(mesh.clone());
            let (lo, hi) = solid.bounds();
            let pad = Vec3A::splat(0.1);
            let mut queries: Vec<Vec3A> =
                (0..1500).map(|_| rng.in_box(lo - pad, hi + pad)).collect();
            // Points near the concave corner and inside the cavity.
            let special = origin + Vec3A::splat(size * if what == "tripod" { 1.0 } else { 1.5 });
            queries
                .extend((0..500).map(|_| special + rng.direction() * rng.range(0.0, 1.5 * size)));
            let mut inside = 0;
            for &x in &queries {
                let (d, _) = solid.signed_distance(x);
                let reference = brute_force_distance(&mesh, x);
                assert!(
                    (d.abs() - reference).abs() < 1e-5,
                    "{what}: |d| {d} vs {reference} at {x}"
                );
                if reference > 1e-4 {
                    let expected = voxel_contains(&voxels, size, origin, x);
                    assert_eq!(
                        solid.contains(x),
                        expected,
                        "{what}: contains at {x} (d {d})"
                    );
                    inside += usize::from(expected);
                }
            }
            assert!(inside > 150, "{what}: {inside} inside");
            check_normals(&solid, &queries, what);
        }
    }

    #[test]
    fn mesh_samples_lie_on_the_surface_cover_it_and_are_not_duplicated() {
        let spacing = 0.03;
        let mesh = voxel_solid(&TRIPOD, 0.2, Vec3A::new(0.1, -0.3, 0.0));
        let solid = Solid::Mesh(mesh.clone());
        let samples = solid.sample_surface(spacing);
        for &p in &samples {
            let (d, _) = solid.signed_distance(p);
            assert!(d.abs() < 1e-4, "sample {p} at distance {d}");
        }
        assert_no_exact_duplicates(&samples, "mesh");
        for v in mesh.vertices() {
            assert!(samples.contains(v), "vertex {v} not sampled");
        }
        let mut rng = Rng(6);
        let surface = random_on_surface(&solid, &mut rng, 3000);
        let gap = max_gap(&samples, &surface);
        assert!(gap <= 1.0 * spacing, "surface point {gap} from the samples");
        // A coarse spacing still gives the vertices and edges.
        let coarse = solid.sample_surface(10.0);
        assert_eq!(coarse, mesh.vertices());
        check_normals(&solid, &samples, "mesh samples");
    }

    #[test]
    fn mesh_errors_name_the_file_and_the_problem() {
        let (vertices, quads) = voxel_quads(&[[0, 0, 0]], 2.0, Vec3A::splat(-1.0));
        let dir = tempfile::tempdir().unwrap();
        let open = write_file(
            &dir,
            "open.obj",
            obj_text(&vertices, &quads[1..]).as_bytes(),
        );
        let e = MeshSolid::load(&open, 1.0, Vec3A::ZERO).unwrap_err();
        assert!(e.contains(&open.display().to_string()), "{e}");
        assert!(
            e.contains(
                "not closed: 4 edges belong to only one triangle; obstacles must be watertight"
            ),
            "{e}"
        );

        let missing = dir.path().join("missing.obj");
        let e = MeshSolid::load(&missing, 1.0, Vec3A::ZERO).unwrap_err();
        assert!(
            e.starts_with(&format!(
                "obstacle mesh {}: cannot read: ",
                missing.display()
            )),
            "{e}"
        );

        let stl = write_file(&dir, "x.stl", b"solid x\nendsolid x\n");
        let e = MeshSolid::load(&stl, 1.0, Vec3A::ZERO).unwrap_err();
        assert_eq!(
            e,
            format!(
                "obstacle mesh {}: unsupported extension .stl (use .obj or .ply)",
                stl.display()
            )
        );

        let points = write_file(&dir, "points.obj", b"v 0 0 0\nv 1 0 0\nv 0 1 0\n");
        let e = MeshSolid::load(&points, 1.0, Vec3A::ZERO).unwrap_err();
        assert_eq!(
            e,
            format!("obstacle mesh {}: no triangles", points.display())
        );

        let garbage = write_file(&dir, "garbage.ply", b"not a ply file\n");
        let e = MeshSolid::load(&garbage, 1.0, Vec3A::ZERO).unwrap_err();
        assert!(
            e.contains(&garbage.display().to_string()) && e.contains("PLY"),
            "{e}"
        );

        // In-memory checks: orientation, manifoldness, indices, degenerate triangles.
        let mut tris = fan(&quads);
        tris[0] = [tris[0][0], tris[0][2], tris[0][1]];
        let e = MeshSolid::from_triangles("mixed", vertices.clone(), tris).unwrap_err();
        assert!(
            e.starts_with("obstacle mesh mixed: not consistently oriented: 3 edges"),
            "{e}"
        );

        let mut tris = fan(&quads);
        tris.extend(fan(&quads[..1]).iter().map(|t| [t[0], t[2], t[1]]));
        tris.extend(fan(&quads[..1]));
        let e = MeshSolid::from_triangles("fins", vertices.clone(), tris).unwrap_err();
        assert!(e.contains("not manifold"), "{e}");

        let e = MeshSolid::from_triangles("bad", vertices.clone(), vec![[0, 1, 99]]).unwrap_err();
        assert!(e.contains("triangle 0 refers to vertex 99"), "{e}");

        let mut flat = vertices.clone();
        flat.push((vertices[0] + vertices[1]) * 0.5);
        let mut tris = fan(&quads);
        tris.push([0, 8, 1]);
        tris.push([1, 8, 0]);
        let e = MeshSolid::from_triangles("sliver", flat, tris).unwrap_err();
        assert!(e.contains("zero area"), "{e}");

        let e = MeshSolid::load(&open, 0.0, Vec3A::ZERO).unwrap_err();
        assert!(e.contains("scale"), "{e}");
    }
}
