//! Python bindings of the droplet engine: the extension module `droplet._droplet`, which
//! the pure-Python package `droplet` (python/droplet/) re-exports.
//!
//! - [`scene`] -- `Scene` (load / from_toml / from_dict, build) and dicts to TOML.
//! - [`sim`] -- `Simulation`: stepping with the GIL released and Ctrl-C between chunks of
//!   steps, arrays, controls, frames and files.
//! - [`engine`] -- the backend behind a `Simulation` (CPU or GPU) and its state arrays.
//! - [`stepping`] -- what `Simulation`'s methods share: stepping in chunks, argument checks.
//! - [`report`] -- `StepReport`.
//! - [`mesh`] -- `mesh()` and `Mesh` (surface reconstruction by droplet-mesh).
//! - [`arrays`] -- numpy arrays out of and into the engine's vectors (what is copied, and
//!   why, is in its docs and in docs/python.md).
//! - [`errors`] -- `SceneError` and `BlowUp` with their fields as attributes.
//! - [`view`] -- `view()` and `Viewer`: the live viewer's server, page built in.
//!
//! The engine is used through its public API only: `Scene`, `Setup`, `CpuBackend` (the
//! CPU backend, for its slot-order arrays), `GpuBackend` and the `Backend` trait for
//! controls.

pub mod arrays;
pub mod engine;
pub mod errors;
pub mod mesh;
pub mod report;
pub mod scene;
pub mod sim;
pub mod stepping;
pub mod view;

use pyo3::prelude::*;

/// The extension module. Its classes and functions are documented in
/// python/droplet/_droplet.pyi and docs/python.md.
#[pymodule]
#[pyo3(name = "_droplet")]
fn droplet_module(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("SceneError", py.get_type::<errors::SceneError>())?;
    m.add("BlowUp", py.get_type::<errors::BlowUp>())?;
    m.add_class::<scene::Scene>()?;
    m.add_class::<sim::Simulation>()?;
    m.add_class::<report::StepReport>()?;
    m.add_class::<mesh::Mesh>()?;
    m.add_function(wrap_pyfunction!(mesh::mesh, m)?)?;
    m.add_class::<view::Viewer>()?;
    m.add_function(wrap_pyfunction!(view::view, m)?)?;
    m.add(
        "FRAME_EXTENSIONS",
        droplet::scene::OutputFormat::ALL
            .iter()
            .map(|f| format!(".{}", f.extension()))
            .collect::<Vec<_>>(),
    )?;
    m.add(
        "MARTIN_MOYCE_FRONT",
        droplet::validation::MARTIN_MOYCE_FRONT.to_vec(),
    )?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
