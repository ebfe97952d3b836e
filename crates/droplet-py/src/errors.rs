//! The package's exceptions and the conversion of engine errors into Python ones.
//!
//! - `SceneError(ValueError)`: a scene that does not parse or validate; attributes `file`,
//!   `line` (1-based, 0 if the file could not be read), `key` (dotted path such as
//!   `material.stiffness`) and `message`, as in the engine's `SceneError`.
//! - `BlowUp(RuntimeError)`: a step found the state broken; attributes `step`, `time`,
//!   `particle` (stable id), `what` and `cause`, as in the engine's `BlowUp`.
//! - A backend that cannot be built (`BuildError`): `ValueError` for an invalid or
//!   unsupported setup, `RuntimeError` when the worker threads cannot start.

use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;

pyo3::create_exception!(
    droplet,
    SceneError,
    PyValueError,
    "A scene that does not parse or validate. Attributes: file, line (1-based; 0 if the \
     file could not be read), key (dotted path such as material.stiffness) and message."
);

pyo3::create_exception!(
    droplet,
    BlowUp,
    PyRuntimeError,
    "A step found the state broken (a non-finite or runaway particle). Attributes: step, \
     time (s), particle (stable id), what, cause. The simulation keeps the broken state."
);

/// Sets `attributes` on the exception instance of `err`; a failure to set one replaces
/// `err` with that failure.
fn with_attributes<'py>(
    py: Python<'py>,
    err: PyErr,
    attributes: &[(&str, Bound<'py, PyAny>)],
) -> PyErr {
    let value = err.value(py);
    for (name, v) in attributes {
        if let Err(e) = value.setattr(*name, v) {
            return e;
        }
    }
    err
}

/// The Python `SceneError` of an engine scene error.
pub fn scene_error(py: Python<'_>, e: &droplet::scene::SceneError) -> PyErr {
    let build = || -> PyResult<Vec<(&'static str, Bound<'_, PyAny>)>> {
        Ok(vec![
            ("file", e.file.clone().into_pyobject(py)?.into_any()),
            ("line", e.line.into_pyobject(py)?.into_any()),
            ("key", e.key.clone().into_pyobject(py)?.into_any()),
            ("message", e.message.clone().into_pyobject(py)?.into_any()),
        ])
    };
    match build() {
        Ok(values) => with_attributes(py, SceneError::new_err(e.to_string()), &values),
        Err(err) => err,
    }
}

/// The Python `BlowUp` of an engine blow-up report.
pub fn blow_up(py: Python<'_>, b: &droplet::BlowUp) -> PyErr {
    let build = || -> PyResult<Vec<(&'static str, Bound<'_, PyAny>)>> {
        Ok(vec![
            ("step", b.step.into_pyobject(py)?.into_any()),
            ("time", b.time.into_pyobject(py)?.into_any()),
            ("particle", b.particle.into_pyobject(py)?.into_any()),
            ("what", b.what.clone().into_pyobject(py)?.into_any()),
            ("cause", b.cause.clone().into_pyobject(py)?.into_any()),
        ])
    };
    match build() {
        Ok(values) => with_attributes(py, BlowUp::new_err(b.to_string()), &values),
        Err(e) => e,
    }
}

/// The Python error of a backend that could not be built or a control it refused.
pub fn build_error(e: &droplet::BuildError) -> PyErr {
    match e {
        // What the machine lacks (threads, a GPU adapter, device memory), not the input.
        droplet::BuildError::Threads { .. } | droplet::BuildError::Backend { .. } => {
            PyRuntimeError::new_err(e.to_string())
        }
        _ => PyValueError::new_err(e.to_string()),
    }
}
