//! Closed triangle meshes: the checks (closed, manifold, consistently oriented), point
//! queries (signed distance with the pseudo-normal inside test) and surface samples.

use super::intervals_at_most;
use crate::Real;
use glam::Vec3A;
use parry3d::query::PointQueryWithLocation;
use parry3d::shape::{TriMesh, TriMeshFlags, TrianglePointLocation};
use std::collections::{HashMap, HashSet};
use std::sync::Arc;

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

impl MeshSolid {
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

    /// Axis-aligned bounds of the vertices (min, max), m.
    pub(super) fn bounds(&self) -> (Vec3A, Vec3A) {
        self.bounds
    }

    /// An upper estimate of `sample_surface(spacing).len()`: every vertex and every
    /// triangle's subdivision; see [`super::Solid::sample_count_bound`].
    pub(super) fn sample_count_bound(&self, spacing: Real) -> f64 {
        let s = f64::from(spacing);
        let per_triangle: f64 = self
            .triangles
            .iter()
            .map(|tri| {
                let [a, b, c] = tri.map(|k| self.vertices[k as usize]);
                let longest = a.distance(b).max(b.distance(c)).max(c.distance(a));
                let n = (f64::from(longest) / s).ceil() + 1.0;
                // Interior grid points plus the triangle's three edges.
                0.5 * n * n + 3.0 * n
            })
            .sum();
        self.vertices.len() as f64 + per_triangle
    }

    /// Signed distance (m) and outward unit normal; see [`Solid::signed_distance`].
    pub(super) fn signed_distance(&self, x: Vec3A) -> (Real, Vec3A) {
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
    pub(super) fn sample_surface(&self, spacing: Real) -> Vec<Vec3A> {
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

/// The three directed edges of a triangle.
fn triangle_edges(tri: &[u32; 3]) -> [(u32, u32); 3] {
    [(tri[0], tri[1]), (tri[1], tri[2]), (tri[2], tri[0])]
}

/// glam 0.34 vector to the vector type of `parry3d`.
fn to_parry(v: Vec3A) -> parry3d::math::Vector {
    parry3d::math::Vector::new(v.x, v.y, v.z)
}

/// The vector type of `parry3d` to glam 0.34.
fn from_parry(v: parry3d::math::Vector) -> Vec3A {
    Vec3A::new(v.x, v.y, v.z)
}

#[cfg(test)]
mod tests {
    use super::super::Solid;
    use super::super::testing::*;
    use super::*;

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
    fn mesh_errors_name_the_problem() {
        let (vertices, quads) = voxel_quads(&[[0, 0, 0]], 2.0, Vec3A::splat(-1.0));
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
    }
}
