//! What `Simulation`'s methods share: stepping in chunks of wall time between which the
//! GIL is taken back ([`step_chunk`]), and the checks and conversions of their arguments.

use droplet::backend::Backend;
use glam::Vec3A;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use std::time::{Duration, Instant};

/// Longest stretch of stepping without the GIL (s): the latency of Ctrl-C, progress
/// updates and other Python threads' access to the simulation.
pub const CHUNK_SECONDS: f64 = 0.05;

/// How a run of steps ended.
pub(crate) enum Stop {
    /// `max_steps` taken, or the time reached.
    Done,
    /// A chunk's wall time is up: the caller checks signals and comes back.
    Chunk,
}

/// Steps `backend` until `max_steps` are taken, its time reaches `until` (s), or a chunk's
/// wall time is up; returns the steps taken and how it ended, or the blow-up.
pub(crate) fn step_chunk(
    backend: &mut dyn Backend,
    max_steps: u64,
    until: f64,
) -> (u64, Result<Stop, droplet::BlowUp>) {
    let start = Instant::now();
    let chunk = Duration::from_secs_f64(CHUNK_SECONDS);
    let mut taken = 0;
    loop {
        if taken >= max_steps || backend.time() >= until - 1e-12 {
            return (taken, Ok(Stop::Done));
        }
        if let Err(e) = backend.step() {
            return (taken + 1, Err(e));
        }
        taken += 1;
        if start.elapsed() >= chunk {
            return (taken, Ok(Stop::Chunk));
        }
    }
}

/// `value` if finite and `>= 0` (`> 0` if `positive`), else a `ValueError` naming `what`.
pub(crate) fn checked(value: f32, what: &str, unit: &str, positive: bool) -> PyResult<f32> {
    let ok = value.is_finite() && if positive { value > 0.0 } else { value >= 0.0 };
    if ok {
        Ok(value)
    } else {
        let bound = if positive { "> 0" } else { ">= 0" };
        Err(PyValueError::new_err(format!(
            "{what} = {value} is not valid: must be finite and {bound} ({unit})"
        )))
    }
}

/// The name of a method or mode as the scene files spell it.
pub(crate) fn name_of<T: serde::Serialize>(value: &T) -> String {
    serde_json::to_value(value)
        .ok()
        .and_then(|v| v.as_str().map(str::to_string))
        .unwrap_or_default()
}

/// `values` in slot order: as given, or permuted from id order with `ids` (slot -> id).
pub(crate) fn slot_order(values: Vec<Vec3A>, by_id: bool, ids: &[u32]) -> Vec<Vec3A> {
    if by_id {
        ids.iter().map(|&id| values[id as usize]).collect()
    } else {
        values
    }
}
