//! Triangle surfaces from droplet particle frames.
//!
//! [`reconstruct`] turns particle positions into a closed triangle mesh: the particles'
//! SPH-smoothed density field (cubic spline kernel, normalised by the rest density of a
//! lattice of cubes of edge `2 × radius`) is sampled on a regular grid, and its level set
//! at [`MeshParams::iso_level`] is extracted by marching cubes. The heavy lifting is
//! `splashsurf_lib` 0.14 (spatially decomposed, multi-threaded with rayon); this crate
//! chooses the parameters, post-processes (optional decimation and Laplacian smoothing),
//! computes area-weighted vertex normals, puts the mesh in a canonical order (so the same
//! input always gives the same bytes, whatever the thread count) and writes it as binary
//! PLY, OBJ or VTK XML PolyData (`.vtp`), atomically.
//!
//! ```no_run
//! use droplet_mesh::{reconstruct, MeshParams, MeshFormat};
//! let positions = droplet::io::ply::read_positions("out/frame_000012.ply".as_ref())?;
//! let mesh = reconstruct(&positions, &MeshParams::default())?;
//! droplet_mesh::save(&mesh, "out/mesh_000012.ply".as_ref(), MeshFormat::Ply)?;
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
#![warn(missing_docs)]

mod quality;
mod radius;
pub mod write;

pub use quality::{MeshQuality, quality};
pub use radius::estimate_particle_radius;
pub use write::{MeshFormat, save, save_usd_sample, write_obj, write_ply, write_usd, write_vtk};

use rayon::prelude::*;
use splashsurf_lib::nalgebra::Vector3;
use splashsurf_lib::{GridDecompositionParameters, Parameters, SpatialDecomposition};

/// Options of the surface reconstruction. [`MeshParams::default`] gives the values in the
/// field docs; they follow splashsurf's recommended settings for SPH fluids.
#[derive(Clone, Debug, PartialEq)]
pub struct MeshParams {
    /// Particle radius in metres: half the particle spacing at rest (each particle stands
    /// for a cube of edge `2 × radius` of fluid). `None` (the default) estimates it from the
    /// frame as half the median nearest-neighbour distance (see
    /// [`estimate_particle_radius`]).
    pub particle_radius: Option<f32>,
    /// SPH smoothing length relative to the particle radius; the kernel's compact support
    /// radius is `2 × smoothing_length × radius`. Default 2.0 (support = 4 radii = 2
    /// spacings). Larger values give a smoother, blobbier surface.
    pub smoothing_length: f32,
    /// Marching-cubes cell edge relative to the particle radius. Default 0.5 (a quarter
    /// of the spacing). Halving it roughly quadruples the triangle count and the time.
    pub cube_size: f32,
    /// Iso level: the surface is where the smoothed density is this fraction of the rest
    /// density. Default 0.6. Lower values make the surface sit further out.
    pub iso_level: f32,
    /// Decimation: snap marching-cubes vertices to nearby grid points and merge the
    /// slivers this makes (splashsurf's "mesh cleanup" after Moore and Warren), then merge
    /// "barnacle" configurations. Removes most of the tiny triangles of marching cubes
    /// (typically 40-60 % fewer triangles) and keeps the mesh closed. Default false.
    pub decimate: bool,
    /// Laplacian smoothing iterations applied to the vertex positions. Default 0.
    pub smoothing_iterations: usize,
    /// Laplacian smoothing strength per iteration in (0, 1] (each vertex moves this
    /// fraction of the way to the mean of its neighbours). Default 0.5. Smoothing
    /// shrinks the surface slightly: about 0.1 % of the volume per iteration at the
    /// default settings for a 25-spacing-wide ball.
    pub smoothing_beta: f32,
}

impl Default for MeshParams {
    fn default() -> Self {
        Self {
            particle_radius: None,
            smoothing_length: 2.0,
            cube_size: 0.5,
            iso_level: 0.6,
            decimate: false,
            smoothing_iterations: 0,
            smoothing_beta: 0.5,
        }
    }
}

impl MeshParams {
    /// Checks that every value is finite and in range.
    pub fn validate(&self) -> Result<(), MeshError> {
        let bad = |what: &str| Err(MeshError::InvalidParams(what.to_string()));
        if let Some(r) = self.particle_radius
            && !(r.is_finite() && r > 0.0)
        {
            return bad("particle_radius must be a positive number");
        }
        if !(self.smoothing_length.is_finite() && self.smoothing_length >= 0.5) {
            return bad("smoothing_length must be at least 0.5 (relative to the particle radius)");
        }
        if !(self.cube_size.is_finite() && self.cube_size >= 0.05) {
            return bad("cube_size must be at least 0.05 (relative to the particle radius)");
        }
        if !(self.iso_level.is_finite() && self.iso_level > 0.0) {
            return bad("iso_level must be a positive number");
        }
        if !(self.smoothing_beta.is_finite()
            && self.smoothing_beta > 0.0
            && self.smoothing_beta <= 1.0)
        {
            return bad("smoothing_beta must be in (0, 1]");
        }
        Ok(())
    }
}

/// A triangle mesh. Triangles are counter-clockwise seen from outside the fluid (their
/// right-hand normals point out); `normals` are unit vertex normals pointing out.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Mesh {
    /// Vertex positions (m).
    pub vertices: Vec<[f32; 3]>,
    /// Unit outward vertex normals, one per vertex.
    pub normals: Vec<[f32; 3]>,
    /// Vertex indices of each triangle.
    pub triangles: Vec<[u32; 3]>,
}

impl Mesh {
    /// True when the mesh has no triangles.
    pub fn is_empty(&self) -> bool {
        self.triangles.is_empty()
    }
}

/// Why a mesh could not be made or written.
#[derive(Debug, thiserror::Error)]
pub enum MeshError {
    /// A [`MeshParams`] value is out of range.
    #[error("invalid mesh parameter: {0}")]
    InvalidParams(String),
    /// A particle position is NaN or infinite.
    #[error("particle {index} has a non-finite position {position:?}")]
    NonFinitePosition {
        /// Index of the particle in the input.
        index: usize,
        /// Its position.
        position: [f32; 3],
    },
    /// The reconstruction failed (for example the grid would be too large for the
    /// particles' extent at this cube size).
    #[error("surface reconstruction failed: {0}")]
    Reconstruction(String),
    /// The mesh has more vertices than a 32-bit index can address.
    #[error("mesh has {0} vertices, more than 32-bit indices can address")]
    TooLarge(usize),
    /// Reading or writing a file failed.
    #[error(transparent)]
    Io(#[from] std::io::Error),
}

/// Reconstructs the fluid surface around `positions` (see the crate docs). An empty
/// input, or one too sparse for any point to reach the iso level, gives an empty mesh.
///
/// Runs on one thread: splashsurf_lib's parallel reconstruction and cleanup gave meshes
/// that differed from run to run on 2 busy cores (vertex positions in the last bits, and
/// different slivers merged), and the same frame must give the same mesh. Frames are
/// meshed in parallel instead by the caller when throughput matters.
pub fn reconstruct(positions: &[[f32; 3]], params: &MeshParams) -> Result<Mesh, MeshError> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .map_err(|e| MeshError::Reconstruction(e.to_string()))?;
    pool.install(|| reconstruct_serial(positions, params))
}

fn reconstruct_serial(positions: &[[f32; 3]], params: &MeshParams) -> Result<Mesh, MeshError> {
    params.validate()?;
    if let Some(index) = positions
        .iter()
        .position(|p| !p.iter().all(|c| c.is_finite()))
    {
        return Err(MeshError::NonFinitePosition {
            index,
            position: positions[index],
        });
    }
    if positions.is_empty() {
        return Ok(Mesh::default());
    }
    let radius = match params.particle_radius {
        Some(r) => r,
        None => match estimate_particle_radius(positions) {
            Some(r) => r,
            // A single particle: nothing to measure a spacing from, and one particle
            // never reaches a density fraction above ~0.5 of the rest density anyway.
            None => return Ok(Mesh::default()),
        },
    };
    let points: Vec<Vector3<f32>> = positions
        .iter()
        .map(|p| Vector3::new(p[0], p[1], p[2]))
        .collect();
    let mut sp = Parameters::new(
        radius,
        2.0 * params.smoothing_length * radius,
        params.cube_size * radius,
    );
    sp.iso_surface_threshold = params.iso_level;
    sp.enable_multi_threading = true;
    sp.enable_simd = true;
    sp.spatial_decomposition = SpatialDecomposition::UniformGrid(GridDecompositionParameters {
        subdomain_num_cubes_per_dim: 64,
        auto_disable: true,
    });
    let reconstruction = splashsurf_lib::reconstruct_surface::<i64, f32>(&points, &sp)
        .map_err(|e| MeshError::Reconstruction(error_chain(&e)))?;
    let grid = reconstruction.grid.clone();
    let mut tri = reconstruction.mesh;
    if tri.triangles.is_empty() {
        return Ok(Mesh::default());
    }
    if params.decimate {
        splashsurf_lib::postprocessing::marching_cubes_cleanup(&mut tri, &grid, None, 5, false);
        splashsurf_lib::postprocessing::decimation(&mut tri, false);
    }
    if params.smoothing_iterations > 0 {
        use splashsurf_lib::mesh::Mesh3d;
        let connectivity = tri.vertex_vertex_connectivity();
        let weights = vec![1.0f32; tri.vertices.len()];
        splashsurf_lib::postprocessing::par_laplacian_smoothing_inplace(
            &mut tri,
            &connectivity,
            params.smoothing_iterations,
            params.smoothing_beta,
            &weights,
        );
    }
    let vertices: Vec<[f32; 3]> = tri.vertices.iter().map(|v| [v.x, v.y, v.z]).collect();
    if vertices.len() > u32::MAX as usize {
        return Err(MeshError::TooLarge(vertices.len()));
    }
    let triangles: Vec<[u32; 3]> = tri
        .triangles
        .iter()
        .map(|t| [t[0] as u32, t[1] as u32, t[2] as u32])
        .collect();
    let (vertices, triangles) =
        collapse_short_edges(vertices, triangles, 1e-3 * params.cube_size * radius);
    let mut mesh = canonical(vertices, triangles);
    // splashsurf orients its triangles with the normals pointing out of the fluid; make
    // sure (a reversed convention upstream would flip every normal we write).
    if quality::signed_volume(&mesh) < 0.0 {
        for t in &mut mesh.triangles {
            t.swap(1, 2);
        }
    }
    mesh.normals = vertex_normals(&mesh.vertices, &mesh.triangles);
    Ok(mesh)
}

/// Collapses every edge shorter than `eps` (marching cubes makes slivers with edges of
/// a millionth of the cube size where the surface passes next to a grid point): the
/// vertices joined by short edges merge into their mean, the triangles left with a
/// repeated vertex are dropped, and so are pairs of triangles that became the same
/// triangle with opposite orientations (a zero-volume flap). This is an edge collapse,
/// which keeps a closed manifold closed and manifold.
fn collapse_short_edges(
    mut vertices: Vec<[f32; 3]>,
    triangles: Vec<[u32; 3]>,
    eps: f32,
) -> (Vec<[f32; 3]>, Vec<[u32; 3]>) {
    let eps2 = f64::from(eps) * f64::from(eps);
    let dist2 =
        |a: [f32; 3], b: [f32; 3]| -> f64 { (0..3).map(|k| f64::from(a[k] - b[k]).powi(2)).sum() };
    let mut parent: Vec<u32> = (0..vertices.len() as u32).collect();
    let mut any = false;
    for t in &triangles {
        for (a, b) in [(t[0], t[1]), (t[1], t[2]), (t[2], t[0])] {
            if dist2(vertices[a as usize], vertices[b as usize]) < eps2 {
                let (ra, rb) = (find(&mut parent, a), find(&mut parent, b));
                if ra != rb {
                    parent[ra.max(rb) as usize] = ra.min(rb);
                    any = true;
                }
            }
        }
    }
    if any {
        merge_vertices(&mut vertices, &mut parent);
    }
    let mut kept: Vec<[u32; 3]> = triangles
        .into_iter()
        .map(|t| t.map(|i| find(&mut parent, i)))
        .filter(|t| t[0] != t[1] && t[1] != t[2] && t[0] != t[2])
        .collect();
    remove_flaps(&mut kept);
    (vertices, kept)
}

fn find(parent: &mut [u32], mut i: u32) -> u32 {
    while parent[i as usize] != i {
        let p = parent[parent[i as usize] as usize];
        parent[i as usize] = p;
        i = p;
    }
    i
}

/// Moves each union-find root to the mean of its set.
fn merge_vertices(vertices: &mut [[f32; 3]], parent: &mut [u32]) {
    let mut sum = vec![[0.0f64; 4]; vertices.len()];
    for i in 0..vertices.len() as u32 {
        let r = find(parent, i) as usize;
        for k in 0..3 {
            sum[r][k] += f64::from(vertices[i as usize][k]);
        }
        sum[r][3] += 1.0;
    }
    for (i, s) in sum.iter().enumerate() {
        if s[3] > 1.0 {
            vertices[i] = [0, 1, 2].map(|k| (s[k] / s[3]) as f32);
        }
    }
}

/// Removes pairs of triangles on the same three vertices (a zero-volume flap: two
/// triangles of opposite orientation glued back to back, which marching cubes' cleanup
/// can leave where a thin sheet collapses).
fn remove_flaps(kept: &mut Vec<[u32; 3]>) {
    // Opposite duplicates: same vertex set, reversed orientation.
    let mut by_set: std::collections::HashMap<[u32; 3], Vec<usize>> = Default::default();
    for (n, t) in kept.iter().enumerate() {
        let mut key = *t;
        key.sort_unstable();
        by_set.entry(key).or_default().push(n);
    }
    let mut drop = vec![false; kept.len()];
    for list in by_set.values().filter(|l| l.len() == 2) {
        drop[list[0]] = true;
        drop[list[1]] = true;
    }
    let mut n = 0;
    kept.retain(|_| {
        n += 1;
        !drop[n - 1]
    });
}

fn error_chain(e: &dyn std::error::Error) -> String {
    let mut s = e.to_string();
    let mut source = e.source();
    while let Some(inner) = source {
        s.push_str(": ");
        s.push_str(&inner.to_string());
        source = inner.source();
    }
    s
}

/// Puts a mesh in a canonical order that depends only on its geometry: vertices sorted by
/// position (unused ones dropped), each triangle rotated to start at its smallest index
/// (keeping its orientation), triangles sorted.
fn canonical(vertices: Vec<[f32; 3]>, triangles: Vec<[u32; 3]>) -> Mesh {
    let key = |v: &[f32; 3]| [v[0].to_bits(), v[1].to_bits(), v[2].to_bits()];
    let mut used = vec![false; vertices.len()];
    for t in &triangles {
        for &i in t {
            used[i as usize] = true;
        }
    }
    let mut order: Vec<u32> = (0..vertices.len() as u32)
        .filter(|&i| used[i as usize])
        .collect();
    // Sort by the position's total order (to_bits of finite floats, sign-corrected).
    let total = |v: &[f32; 3]| key(v).map(|b| if b >> 31 == 1 { !b } else { b | 0x8000_0000 });
    order.par_sort_unstable_by_key(|&i| (total(&vertices[i as usize]), i));
    let mut new_index = vec![u32::MAX; vertices.len()];
    for (new, &old) in order.iter().enumerate() {
        new_index[old as usize] = new as u32;
    }
    let new_vertices: Vec<[f32; 3]> = order.iter().map(|&i| vertices[i as usize]).collect();
    let mut new_triangles: Vec<[u32; 3]> = triangles
        .par_iter()
        .map(|t| {
            let t = t.map(|i| new_index[i as usize]);
            let k = (0..3).min_by_key(|&k| t[k]).unwrap_or(0);
            [t[k], t[(k + 1) % 3], t[(k + 2) % 3]]
        })
        .collect();
    new_triangles.par_sort_unstable();
    new_triangles.dedup();
    Mesh {
        vertices: new_vertices,
        normals: Vec::new(),
        triangles: new_triangles,
    }
}

/// Area-weighted vertex normals (unit length; `[0, 0, 0]` for a vertex whose triangles
/// all have zero area).
fn vertex_normals(vertices: &[[f32; 3]], triangles: &[[u32; 3]]) -> Vec<[f32; 3]> {
    let mut sum = vec![[0.0f64; 3]; vertices.len()];
    for t in triangles {
        let [a, b, c] = t.map(|i| vertices[i as usize].map(f64::from));
        let u = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
        let v = [c[0] - a[0], c[1] - a[1], c[2] - a[2]];
        // Cross product = 2 × area × unit normal: area weighting for free.
        let n = [
            u[1] * v[2] - u[2] * v[1],
            u[2] * v[0] - u[0] * v[2],
            u[0] * v[1] - u[1] * v[0],
        ];
        for &i in t {
            for k in 0..3 {
                sum[i as usize][k] += n[k];
            }
        }
    }
    sum.into_iter()
        .map(|n| {
            let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
            if len > 0.0 {
                [
                    (n[0] / len) as f32,
                    (n[1] / len) as f32,
                    (n[2] / len) as f32,
                ]
            } else {
                [0.0; 3]
            }
        })
        .collect()
}
