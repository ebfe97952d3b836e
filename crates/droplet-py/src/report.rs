//! `StepReport`: what one step measured, with the simulated time after it.

use crate::arrays::decimal;
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// What one step measured (the engine's `StepReport`, with the step number and the
/// simulated time after the step).
#[pyclass(module = "droplet", frozen, get_all)]
#[derive(Clone, Debug)]
pub struct StepReport {
    /// Steps taken so far, this one included.
    pub step: u64,
    /// Simulated time after the step (s).
    pub time: f64,
    /// The time step used (s).
    pub dt: f64,
    /// Largest relative compression `(rho - rho_0) / rho_0` at the start of the step.
    pub max_density_error: f64,
    /// Average relative compression at the start of the step.
    pub average_density_error: f64,
    /// Largest particle speed after the step (m/s).
    pub max_speed: f64,
    /// Whether the time step exceeded the CFL bound of this step's speeds.
    pub cfl_exceeded: bool,
    /// The CFL bound of this step (s).
    pub cfl_time_step: f64,
    /// Iterations of the density solve of an iterative solver (DFSPH); None otherwise.
    pub density_iterations: Option<u32>,
    /// Average density error at the end of that solve; None without one.
    pub density_solve_error: Option<f64>,
    /// Iterations of DFSPH's divergence solve; None for the other solvers.
    pub divergence_iterations: Option<u32>,
    /// Average divergence error at the end of that solve; None without one.
    pub divergence_solve_error: Option<f64>,
    /// Whether every solve of the step reached its tolerance (True without solves).
    pub converged: bool,
    /// Fluid particles put back out of obstacles by the safety net.
    pub boundary_corrections: usize,
    /// Fluid particles clamped back into the box.
    pub wall_clamps: usize,
}

impl StepReport {
    /// The report of the engine's `report`, taken at `step` and `time`.
    pub fn new(report: &droplet::StepReport, step: u64, time: f64) -> Self {
        let solves = [report.density_solve, report.divergence_solve];
        Self {
            step,
            time,
            dt: decimal(report.time_step),
            max_density_error: decimal(report.max_density_error),
            average_density_error: decimal(report.average_density_error),
            max_speed: decimal(report.max_speed),
            cfl_exceeded: report.cfl_exceeded,
            cfl_time_step: decimal(report.cfl_time_step),
            density_iterations: report.density_solve.map(|s| s.iterations),
            density_solve_error: report.density_solve.map(|s| decimal(s.error)),
            divergence_iterations: report.divergence_solve.map(|s| s.iterations),
            divergence_solve_error: report.divergence_solve.map(|s| decimal(s.error)),
            converged: solves.iter().flatten().all(|s| s.converged),
            boundary_corrections: report.boundary_corrections,
            wall_clamps: report.wall_clamps,
        }
    }
}

#[pymethods]
impl StepReport {
    /// The fields as a dict.
    fn as_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        d.set_item("step", self.step)?;
        d.set_item("time", self.time)?;
        d.set_item("dt", self.dt)?;
        d.set_item("max_density_error", self.max_density_error)?;
        d.set_item("average_density_error", self.average_density_error)?;
        d.set_item("max_speed", self.max_speed)?;
        d.set_item("cfl_exceeded", self.cfl_exceeded)?;
        d.set_item("cfl_time_step", self.cfl_time_step)?;
        d.set_item("density_iterations", self.density_iterations)?;
        d.set_item("density_solve_error", self.density_solve_error)?;
        d.set_item("divergence_iterations", self.divergence_iterations)?;
        d.set_item("divergence_solve_error", self.divergence_solve_error)?;
        d.set_item("converged", self.converged)?;
        d.set_item("boundary_corrections", self.boundary_corrections)?;
        d.set_item("wall_clamps", self.wall_clamps)?;
        Ok(d)
    }

    fn __repr__(&self) -> String {
        let solves = match (self.density_iterations, self.divergence_iterations) {
            (None, None) => String::new(),
            (d, v) => format!(
                ", density_iterations={}, divergence_iterations={}",
                d.map_or("None".into(), |i| i.to_string()),
                v.map_or("None".into(), |i| i.to_string())
            ),
        };
        format!(
            "StepReport(step={}, time={:.6}, dt={:.3e}, max_density_error={:.4}, max_speed={:.3}{solves})",
            self.step, self.time, self.dt, self.max_density_error, self.max_speed
        )
    }
}
