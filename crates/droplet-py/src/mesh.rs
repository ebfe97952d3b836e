//! `mesh()`: a triangle surface around particle positions (droplet-mesh: marching cubes
//! on the SPH level set, as `droplet run --mesh` and `droplet mesh` do), and `Mesh`.

use crate::arrays;
use droplet_mesh::{MeshError, MeshFormat, MeshParams};
use pyo3::exceptions::{PyOSError, PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use std::path::PathBuf;

/// A closed triangle mesh: `vertices` (m) and outward unit `normals`, `(m, 3)` float32;
/// `triangles`, `(k, 3)` uint32 vertex indices, counter-clockwise seen from outside.
/// Unpacks as `vertices, triangles = mesh`.
#[pyclass(module = "droplet", frozen)]
pub struct Mesh {
    mesh: droplet_mesh::Mesh,
    vertices: Py<PyAny>,
    triangles: Py<PyAny>,
    normals: Py<PyAny>,
}

#[pymethods]
impl Mesh {
    /// Vertex positions (m), `(m, 3)` float32, read-only.
    #[getter]
    fn vertices(&self, py: Python<'_>) -> Py<PyAny> {
        self.vertices.clone_ref(py)
    }

    /// Vertex indices of each triangle, `(k, 3)` uint32, read-only.
    #[getter]
    fn triangles(&self, py: Python<'_>) -> Py<PyAny> {
        self.triangles.clone_ref(py)
    }

    /// Unit outward vertex normals, `(m, 3)` float32, read-only.
    #[getter]
    fn normals(&self, py: Python<'_>) -> Py<PyAny> {
        self.normals.clone_ref(py)
    }

    /// Writes the mesh to `path`, the format chosen by the extension: `.ply` (binary,
    /// with normals), `.obj`, `.vtp` (VTK PolyData). Written atomically.
    fn write(&self, py: Python<'_>, path: PathBuf) -> PyResult<()> {
        let formats = [MeshFormat::Ply, MeshFormat::Obj, MeshFormat::Vtk];
        let extension = path.extension().and_then(|e| e.to_str()).unwrap_or("");
        let format = formats
            .into_iter()
            .find(|f| f.extension().eq_ignore_ascii_case(extension))
            .ok_or_else(|| {
                let valid: Vec<String> = formats
                    .iter()
                    .map(|f| format!(".{}", f.extension()))
                    .collect();
                PyValueError::new_err(format!(
                    "{}: not a mesh format (valid: {})",
                    path.display(),
                    valid.join(", ")
                ))
            })?;
        let mesh = &self.mesh;
        py.detach(|| droplet_mesh::save(mesh, &path, format))
            .map_err(|e| PyOSError::new_err(format!("writing {}: {e}", path.display())))
    }

    fn __iter__(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        let pair = (self.vertices.clone_ref(py), self.triangles.clone_ref(py));
        Ok(pair.into_pyobject(py)?.try_iter()?.into_any().unbind())
    }

    fn __repr__(&self) -> String {
        format!(
            "Mesh(vertices={}, triangles={})",
            self.mesh.vertices.len(),
            self.mesh.triangles.len()
        )
    }
}

/// Reconstructs the surface around `positions` (`(n, 3)`, m): the particles' SPH density
/// field is sampled on a grid and its level set at `iso_level` x the rest density is
/// extracted by marching cubes. `particle_radius` (m) is half the particle spacing (None:
/// estimated from the positions); `smoothing_length` (kernel support = 2 x this) and
/// `cube_size` (marching-cubes cell) are relative to it. `decimate` merges the slivers of
/// marching cubes; `smoothing_iterations` Laplacian smoothing passes of strength
/// `smoothing_beta`. Returns a `Mesh` (empty for too few particles). Releases the GIL.
#[pyfunction]
#[pyo3(signature = (
    positions,
    particle_radius = None,
    *,
    smoothing_length = 2.0,
    cube_size = 0.5,
    iso_level = 0.6,
    decimate = false,
    smoothing_iterations = 0,
    smoothing_beta = 0.5,
))]
#[allow(clippy::too_many_arguments)]
pub fn mesh(
    py: Python<'_>,
    positions: &Bound<'_, PyAny>,
    particle_radius: Option<f32>,
    smoothing_length: f32,
    cube_size: f32,
    iso_level: f32,
    decimate: bool,
    smoothing_iterations: usize,
    smoothing_beta: f32,
) -> PyResult<Mesh> {
    let points: Vec<[f32; 3]> = arrays::vectors_from(positions, "positions", None)?
        .into_iter()
        .map(|v| v.to_array())
        .collect();
    let params = MeshParams {
        particle_radius,
        smoothing_length,
        cube_size,
        iso_level,
        decimate,
        smoothing_iterations,
        smoothing_beta,
    };
    let mesh = py
        .detach(|| droplet_mesh::reconstruct(&points, &params))
        .map_err(|e| match e {
            MeshError::InvalidParams(_) | MeshError::NonFinitePosition { .. } => {
                PyValueError::new_err(e.to_string())
            }
            _ => PyRuntimeError::new_err(e.to_string()),
        })?;
    Ok(Mesh {
        vertices: arrays::rows(py, mesh.vertices.clone())?.unbind(),
        triangles: arrays::rows(py, mesh.triangles.clone())?.unbind(),
        normals: arrays::rows(py, mesh.normals.clone())?.unbind(),
        mesh,
    })
}
