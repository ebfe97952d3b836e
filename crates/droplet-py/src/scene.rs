//! `Scene`: a parsed and validated scene file (the engine's `Scene`), and the conversion
//! of Python dicts into scene TOML.

use crate::engine::Engine;
use crate::errors::{build_error, scene_error};
use crate::sim::Simulation;
use droplet::backend::{CpuBackend, Threads};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyList, PyString, PyTuple};
use std::path::{Path, PathBuf};

/// A parsed and validated scene (docs/scene-format.md has every key). Make one with
/// `Scene.load`, `Scene.from_toml`, `Scene.from_dict` or `Scene.default`; errors are
/// `SceneError`s naming the file, line and key.
#[pyclass(module = "droplet", frozen)]
pub struct Scene {
    scene: droplet::Scene,
}

impl Scene {
    fn parse(py: Python<'_>, text: String, origin: &str, base_dir: &Path) -> PyResult<Self> {
        let scene =
            droplet::Scene::parse_in(&text, origin, base_dir).map_err(|e| scene_error(py, &e))?;
        Ok(Self { scene })
    }
}

#[pymethods]
impl Scene {
    /// Reads and validates the scene file at `path` (relative paths in it, such as
    /// obstacle meshes, are resolved against the file's folder).
    #[staticmethod]
    fn load(py: Python<'_>, path: PathBuf) -> PyResult<Self> {
        let scene = droplet::Scene::load(&path).map_err(|e| scene_error(py, &e))?;
        Ok(Self { scene })
    }

    /// Parses and validates scene TOML text. `name` labels it in errors (default
    /// `<string>`); relative paths in it are resolved against `base_dir` (default: the
    /// working directory).
    #[staticmethod]
    #[pyo3(signature = (text, *, name = None, base_dir = None))]
    fn from_toml(
        py: Python<'_>,
        text: String,
        name: Option<String>,
        base_dir: Option<PathBuf>,
    ) -> PyResult<Self> {
        let origin = name.unwrap_or_else(|| "<string>".into());
        Self::parse(py, text, &origin, &base_dir.unwrap_or_default())
    }

    /// A scene from a dict shaped like the TOML file: tables are dicts, `[[fluid]]` and
    /// `[[obstacle]]` lists of dicts, e.g. `{"version": 1, "fluid": [{"shape": "box",
    /// "min": [...], "max": [...]}]}`. Keys must be strings; values numbers, booleans,
    /// strings, lists, tuples, numpy arrays or dicts (`None` is refused: leave the key
    /// out). Errors name the key; their line is that of the TOML the dict is turned into
    /// (`Scene.toml`). `base_dir` as in `from_toml`.
    #[staticmethod]
    #[pyo3(signature = (d, *, base_dir = None))]
    fn from_dict(
        py: Python<'_>,
        d: &Bound<'_, PyDict>,
        base_dir: Option<PathBuf>,
    ) -> PyResult<Self> {
        let value = to_toml(d.as_any(), "")?;
        let text = toml::to_string(&value)
            .map_err(|e| PyValueError::new_err(format!("the dict is not a TOML document: {e}")))?;
        Self::parse(py, text, "<dict>", &base_dir.unwrap_or_default())
    }

    /// The built-in default scene (the engine's `scenes/default.toml`).
    #[staticmethod]
    fn default() -> Self {
        Self {
            scene: droplet::Scene::default_scene(),
        }
    }

    /// Builds a simulation on `backend`: `"cpu"` (the default) with `threads` worker
    /// threads (None: one per core; the results do not depend on the count), or `"gpu"`
    /// (wgpu compute on the first Vulkan, Metal or DX12 adapter: the seed's solver, WCSPH
    /// and DFSPH with plane walls, the colour field and Akinci's surface tension; a scene
    /// with anything else raises
    /// ValueError naming it, a machine without an adapter RuntimeError). On the GPU the
    /// state arrays are in id order and `set_positions` / `set_velocities` are not
    /// available.
    #[pyo3(signature = (threads = None, backend = "cpu"))]
    fn build(&self, py: Python<'_>, threads: Option<usize>, backend: &str) -> PyResult<Simulation> {
        if !crate::engine::BACKENDS.contains(&backend) {
            return Err(PyValueError::new_err(format!(
                "backend={backend:?} is not one of {:?}",
                crate::engine::BACKENDS
            )));
        }
        let gpu = backend == "gpu";
        let threads = match threads {
            None => Threads::PerCore,
            Some(0) => {
                return Err(PyValueError::new_err(
                    "threads must be at least 1, or None for one per core",
                ));
            }
            Some(n) => Threads::Count(n),
        };
        let scene = &self.scene;
        let backend = py
            .detach(|| {
                let setup = scene.resolve().map_err(Error::Scene)?;
                if gpu {
                    droplet_gpu::GpuBackend::new(setup)
                        .map(|b| Engine::Gpu(Box::new(b)))
                        .map_err(Error::Build)
                } else {
                    CpuBackend::new(setup, threads)
                        .map(|b| Engine::Cpu(Box::new(b)))
                        .map_err(Error::Build)
                }
            })
            .map_err(|e| match e {
                Error::Scene(e) => scene_error(py, &e),
                Error::Build(e) => build_error(&e),
            })?;
        Ok(Simulation::new(backend, self.label()))
    }

    /// Where the scene came from: the file path, `<string>` (or the `name` given to
    /// `from_toml`), `<dict>`.
    #[getter]
    fn origin(&self) -> String {
        self.scene.origin.clone()
    }

    /// The scene's `name` key, if it has one.
    #[getter]
    fn name(&self) -> Option<String> {
        self.scene.file.name.clone()
    }

    /// The scene's TOML text (for `from_dict`, the TOML the dict was turned into).
    #[getter]
    fn toml(&self) -> String {
        self.scene.text().to_string()
    }

    /// `simulation.duration` (s): how long `droplet run` simulates this scene.
    #[getter]
    fn duration(&self) -> f64 {
        self.scene.file.simulation.duration
    }

    /// `simulation.particle_spacing` (m).
    #[getter]
    fn particle_spacing(&self) -> f32 {
        self.scene.file.simulation.particle_spacing
    }

    /// Number of fluid particles the scene samples (before any obstacle removes some).
    #[getter]
    fn sampled_particles(&self) -> usize {
        self.scene.sample_particles().0.len()
    }

    fn __repr__(&self) -> String {
        format!("Scene({:?})", self.label())
    }
}

impl Scene {
    /// The name for messages and progress bars: the scene's `name`, else its origin.
    fn label(&self) -> String {
        self.scene
            .file
            .name
            .clone()
            .unwrap_or_else(|| self.scene.origin.clone())
    }
}

/// Why `build` failed.
enum Error {
    Scene(droplet::scene::SceneError),
    Build(droplet::BuildError),
}

/// A Python value as a TOML value; `key` is its dotted path, for errors.
fn to_toml(value: &Bound<'_, PyAny>, key: &str) -> PyResult<toml::Value> {
    let at = |k: &str| {
        if k.is_empty() {
            "the scene".to_string()
        } else {
            k.to_string()
        }
    };
    // bool before int: Python's True is an int.
    if let Ok(b) = value.cast::<PyBool>() {
        return Ok(toml::Value::Boolean(b.is_true()));
    }
    if value.is_instance_of::<PyInt>() {
        let i: i64 = value
            .extract()
            .map_err(|_| PyValueError::new_err(format!("{}: integer out of range", at(key))))?;
        return Ok(toml::Value::Integer(i));
    }
    if value.is_instance_of::<PyFloat>() {
        return Ok(toml::Value::Float(value.extract()?));
    }
    if let Ok(s) = value.cast::<PyString>() {
        return Ok(toml::Value::String(s.extract()?));
    }
    if let Ok(d) = value.cast::<PyDict>() {
        let mut table = toml::Table::new();
        for (k, v) in d.iter() {
            let name: String = k.extract().map_err(|_| {
                PyTypeError::new_err(format!("{}: keys must be strings, got {k:?}", at(key)))
            })?;
            let path = if key.is_empty() {
                name.clone()
            } else {
                format!("{key}.{name}")
            };
            table.insert(name, to_toml(&v, &path)?);
        }
        return Ok(toml::Value::Table(table));
    }
    if value.is_instance_of::<PyList>() || value.is_instance_of::<PyTuple>() {
        let items = value
            .try_iter()?
            .enumerate()
            .map(|(i, item)| to_toml(&item?, &format!("{key}[{i}]")))
            .collect::<PyResult<Vec<_>>>()?;
        return Ok(toml::Value::Array(items));
    }
    if value.is_none() {
        return Err(PyValueError::new_err(format!(
            "{}: None is not a scene value (leave the key out for its default)",
            at(key)
        )));
    }
    // numpy arrays and scalars: through their Python equivalents.
    if value.hasattr("tolist")? {
        let plain = value.call_method0("tolist")?;
        if !plain.is(value) && !plain.hasattr("tolist")? {
            return to_toml(&plain, key);
        }
    }
    Err(PyTypeError::new_err(format!(
        "{}: {} is not a scene value (give numbers, booleans, strings, lists or dicts)",
        at(key),
        value.get_type().name()?
    )))
}
