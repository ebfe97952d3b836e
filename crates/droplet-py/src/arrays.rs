//! numpy arrays out of and into the engine's vectors.
//!
//! Outgoing arrays own their memory: a `Vec` built (or already built, as a `Frame`'s)
//! here is moved into numpy without a further copy, and the array is marked read-only.
//! The engine's own slot-order storage is never exposed to Python: it changes under a
//! reader during a step (which runs with the GIL released, so another Python thread
//! could read it mid-step) and its buffers are reused as scratch space when the
//! particles are re-sorted (after a step the old positions buffer holds velocities). The
//! state properties of `Simulation` therefore copy each array once per state, on first
//! read, and hand out that one copy until the next step (see `sim::StateCache`).
//!
//! Positions and velocities are glam `Vec3A` (16 bytes, the fourth lane padding): the
//! copy packs them into C-contiguous `(n, 3)` `float32`, which every consumer (matplotlib,
//! scipy, `np.savez`, other extensions) takes as is, rather than a `(16, 4)`-strided view.

use glam::Vec3A;
use numpy::ndarray::Array2;
use numpy::{Element, PyArray1, PyArray2, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

/// `array` marked read-only (`array.flags.writeable = False`).
fn read_only<'py>(array: Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
    array.getattr("flags")?.setattr("writeable", false)?;
    Ok(array)
}

/// An `(n, 3)` read-only array that takes over `rows` (no copy).
pub fn rows<'py, T: Element>(py: Python<'py>, rows: Vec<[T; 3]>) -> PyResult<Bound<'py, PyAny>> {
    let n = rows.len();
    let flat = Array2::from_shape_vec((n, 3), rows.into_flattened())
        .map_err(|e| PyValueError::new_err(e.to_string()))?;
    read_only(PyArray2::from_owned_array(py, flat).into_any())
}

/// An `(n, 3)` read-only `float32` array of `vectors`, packed (one copy).
pub fn vectors<'py>(py: Python<'py>, vectors: &[Vec3A]) -> PyResult<Bound<'py, PyAny>> {
    rows(py, vectors.iter().map(|v| v.to_array()).collect())
}

/// A one-dimensional read-only array that takes over `values` (no copy).
pub fn column<'py, T: Element>(py: Python<'py>, values: Vec<T>) -> PyResult<Bound<'py, PyAny>> {
    read_only(PyArray1::from_vec(py, values).into_any())
}

/// A one-dimensional read-only copy of `values`.
pub fn column_copied<'py, T: Element>(
    py: Python<'py>,
    values: &[T],
) -> PyResult<Bound<'py, PyAny>> {
    read_only(PyArray1::from_slice(py, values).into_any())
}

/// The rows of an `(n, 3)` array-like (any numeric dtype, any memory layout; converted to
/// `float32`), checked for shape, and for `n` rows when `len` is given. `what` names the
/// argument in errors.
pub fn vectors_from(
    value: &Bound<'_, PyAny>,
    what: &str,
    len: Option<usize>,
) -> PyResult<Vec<Vec3A>> {
    let py = value.py();
    let numpy = py.import("numpy")?;
    let converted = numpy
        .call_method1("ascontiguousarray", (value, numpy.getattr("float32")?))
        .map_err(|e| {
            PyValueError::new_err(format!(
                "{what} must be an (n, 3) array of numbers: {}",
                e.value(py)
            ))
        })?;
    let shape_error = |shape: &[usize]| {
        PyValueError::new_err(format!(
            "{what} must be an (n, 3) array, got shape {shape:?}"
        ))
    };
    let array = converted.cast::<PyArray2<f32>>().map_err(|_| {
        let shape: Vec<usize> = converted
            .getattr("shape")
            .and_then(|s| s.extract())
            .unwrap_or_default();
        shape_error(&shape)
    })?;
    if array.shape()[1] != 3 {
        return Err(shape_error(array.shape()));
    }
    if let Some(n) = len
        && array.shape()[0] != n
    {
        return Err(PyValueError::new_err(format!(
            "{what} must have one row per particle: got {} rows for {n} particles",
            array.shape()[0]
        )));
    }
    let readonly = array.readonly();
    let flat = readonly
        .as_slice()
        .map_err(|e| PyValueError::new_err(format!("{what}: {e}")))?;
    Ok(flat
        .chunks_exact(3)
        .map(|c| Vec3A::new(c[0], c[1], c[2]))
        .collect())
}

/// Three finite numbers from a sequence (a tuple, list or array of length 3).
pub fn vector3(value: &Bound<'_, PyAny>, what: &str) -> PyResult<Vec3A> {
    let v: [f32; 3] = value.extract().map_err(|_| {
        PyValueError::new_err(format!("{what} must be a sequence of three numbers"))
    })?;
    let v = Vec3A::from(v);
    if !v.is_finite() {
        return Err(PyValueError::new_err(format!(
            "{what} must be finite, got {v}"
        )));
    }
    Ok(v)
}

/// `v` as the double with the same shortest decimal form (`0.1f32` is `0.1`, not
/// `0.10000000149011612`): how single-precision scalars reach Python.
pub fn decimal(v: f32) -> f64 {
    if v.is_finite() {
        v.to_string().parse().unwrap_or(v as f64)
    } else {
        v as f64
    }
}

/// A vector's components as [`decimal`]s.
pub fn decimals<const N: usize>(v: [f32; N]) -> [f64; N] {
    v.map(decimal)
}
