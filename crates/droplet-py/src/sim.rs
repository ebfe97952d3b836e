//! `Simulation`: a running simulation on the CPU or the GPU backend (`engine.rs`).
//!
//! Stepping releases the GIL (`py.detach`) in chunks of at most [`CHUNK_SECONDS`] of wall
//! time; between chunks the GIL is taken back to check for signals (Ctrl-C raises
//! `KeyboardInterrupt` after the step in progress, and the simulation stays usable), to
//! update the progress bar and to call the callback of `run`.
//!
//! The backend sits in a mutex so that the class is `Sync` as pyo3 requires. It is only
//! ever taken with `try_lock`: a second Python thread that touches the simulation while
//! it steps gets a `RuntimeError` rather than waiting (waiting with the GIL held would
//! deadlock with the stepping thread, which needs the GIL between chunks).

use crate::arrays;
use crate::engine::Engine;
use crate::errors::{blow_up, build_error};
use crate::report::StepReport;
use crate::stepping::{checked, name_of, slot_order, step_chunk};
use droplet::backend::{Backend, Control};
use droplet::surface::SurfaceTensionMethod;
use droplet::{GravityMode, Params};
use glam::{Quat, Vec3A};
use pyo3::exceptions::{PyRuntimeError, PyRuntimeWarning, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::path::PathBuf;
use std::sync::{Mutex, MutexGuard, TryLockError};

pub use crate::stepping::CHUNK_SECONDS;

/// The error of a method the GPU backend does not offer (the `Backend` interface has no
/// way to write its state).
fn gpu_lacks(method: &str) -> PyErr {
    pyo3::exceptions::PyNotImplementedError::new_err(format!(
        "{method} is not available on the gpu backend (its state lives on the device); \
         build the simulation with backend=\"cpu\" to set the state"
    ))
}

/// The slot-order arrays handed out since the state last changed: each is copied out of
/// the engine on first read and the same array is returned until the next change
/// (`arrays` explains why the engine's memory is not viewed directly).
#[derive(Default)]
struct StateCache {
    positions: Option<Py<PyAny>>,
    velocities: Option<Py<PyAny>>,
    densities: Option<Py<PyAny>>,
    pressures: Option<Py<PyAny>>,
    ids: Option<Py<PyAny>>,
}

/// What the mutex guards.
struct Inner {
    backend: Engine,
    cache: StateCache,
    /// The vector of the `fixed` gravity mode, kept while another mode is on.
    fixed_gravity: Vec3A,
    /// |g| of the `camera` mode (m/s^2).
    camera_gravity: f32,
    /// The camera's up vector last set (normalised), for the `camera` mode.
    camera_up: Vec3A,
}

impl Inner {
    /// Drops the handed-out arrays after the state changed (arrays already handed out
    /// keep the values they had).
    fn state_changed(&mut self) {
        self.cache = StateCache::default();
    }

    fn report(&self) -> StepReport {
        let b = &self.backend;
        StepReport::new(&b.last_report(), b.step_count(), b.time())
    }

    fn set_params(&mut self, py: Python<'_>, params: Params) -> PyResult<()> {
        self.backend
            .apply(Control::Params(params))
            .map_err(|e| build_error(&e))?;
        let cfl = params.cfl_time_step(self.backend.last_report().max_speed);
        if params.adaptive_time_step.is_none() && params.time_step > cfl {
            PyErr::warn(
                py,
                &py.get_type::<PyRuntimeWarning>(),
                &std::ffi::CString::new(format!(
                    "time_step {:.3e} s is above the CFL bound {cfl:.3e} s of the current \
                     speeds; the simulation may blow up",
                    params.time_step
                ))
                .unwrap_or_default(),
                1,
            )?;
        }
        Ok(())
    }
}

/// A running simulation, made by `Scene.build`. Arrays are in the engine's current
/// (slot) order, which changes every step; `frame()` is in particle-id order.
#[pyclass(module = "droplet", frozen)]
pub struct Simulation {
    inner: Mutex<Inner>,
    label: String,
}

impl Simulation {
    /// A simulation of `backend`; `label` names it in progress bars.
    pub fn new(backend: Engine, label: String) -> Self {
        let (fixed_gravity, camera_gravity) = match backend.gravity_mode() {
            GravityMode::Fixed(g) => (g, g.length()),
            GravityMode::FollowCamera { magnitude } => {
                (Vec3A::new(0.0, -magnitude, 0.0), magnitude)
            }
            GravityMode::Off => (Vec3A::new(0.0, -9.81, 0.0), 9.81),
        };
        Self {
            inner: Mutex::new(Inner {
                backend,
                cache: StateCache::default(),
                fixed_gravity,
                camera_gravity,
                camera_up: Vec3A::Y,
            }),
            label,
        }
    }

    /// The state, or an error if another thread is using it (see the module docs).
    fn lock(&self) -> PyResult<MutexGuard<'_, Inner>> {
        self.inner.try_lock().map_err(|e| match e {
            TryLockError::WouldBlock => PyRuntimeError::new_err(
                "the simulation is in use by another thread (stepping); use one \
                 simulation from one thread at a time",
            ),
            TryLockError::Poisoned(_) => PyRuntimeError::new_err(
                "the simulation panicked in an earlier call and its state is not \
                 trustworthy; build a new one",
            ),
        })
    }

    /// One cached slot-order array: `get` picks the cache entry, `make` makes the array.
    fn cached(
        &self,
        py: Python<'_>,
        get: fn(&mut StateCache) -> &mut Option<Py<PyAny>>,
        make: for<'a> fn(Python<'a>, &Engine) -> PyResult<Bound<'a, PyAny>>,
    ) -> PyResult<Py<PyAny>> {
        let mut inner = self.lock()?;
        let inner = &mut *inner;
        if let Some(array) = get(&mut inner.cache) {
            return Ok(array.clone_ref(py));
        }
        let array = make(py, &inner.backend)?.unbind();
        *get(&mut inner.cache) = Some(array.clone_ref(py));
        Ok(array)
    }

    /// Changes the parameters with `change`, through the backend (which checks them).
    fn change_params(&self, py: Python<'_>, change: impl FnOnce(&mut Params)) -> PyResult<()> {
        let mut inner = self.lock()?;
        let mut params = *inner.backend.params();
        change(&mut params);
        inner.set_params(py, params)
    }
}

#[pymethods]
impl Simulation {
    /// Advances `n` steps (releasing the GIL; Ctrl-C stops between steps) and returns the
    /// last step's report. Raises `BlowUp` if the state blew up.
    #[pyo3(signature = (n = 1))]
    fn step(&self, py: Python<'_>, n: u64) -> PyResult<StepReport> {
        if n == 0 {
            return Err(PyValueError::new_err("n must be at least 1"));
        }
        let mut inner = self.lock()?;
        let mut done = 0;
        while done < n {
            let backend: &mut dyn Backend = &mut *inner.backend;
            let (taken, result) = py.detach(|| step_chunk(backend, n - done, f64::INFINITY));
            done += taken;
            inner.state_changed();
            if let Err(b) = result {
                return Err(blow_up(py, &b));
            }
            py.check_signals()?;
        }
        Ok(inner.report())
    }

    /// Simulates `duration` more seconds (the last step may end past it by less than one
    /// time step) and returns the last step's report.
    ///
    /// `callback(sim)` is called after each `every` seconds of simulated time (once per
    /// step at most), or after every step if `every` is None; if it returns `False` the
    /// run stops there. `progress` shows a bar on stderr: tqdm's (`tqdm.auto`, which
    /// also draws in notebooks) if tqdm is installed, else a plain text bar in
    /// terminals and notebooks, nothing otherwise. The GIL is released while stepping;
    /// Ctrl-C raises `KeyboardInterrupt` after the step in progress and leaves the
    /// simulation usable.
    #[pyo3(signature = (duration, every = None, callback = None, progress = true))]
    fn run(
        slf: &Bound<'_, Self>,
        duration: f64,
        every: Option<f64>,
        callback: Option<Bound<'_, PyAny>>,
        progress: bool,
    ) -> PyResult<StepReport> {
        let py = slf.py();
        if !(duration.is_finite() && duration > 0.0) {
            return Err(PyValueError::new_err(format!(
                "duration must be a positive number of seconds, got {duration}"
            )));
        }
        if let Some(e) = every {
            if !(e.is_finite() && e > 0.0) {
                return Err(PyValueError::new_err(format!(
                    "every must be a positive number of seconds, got {e}"
                )));
            }
            if callback.is_none() {
                return Err(PyValueError::new_err(
                    "every is the interval of the callback: give a callback too",
                ));
            }
        }
        if let Some(c) = &callback
            && !c.is_callable()
        {
            return Err(PyValueError::new_err("callback must be callable"));
        }
        let this = slf.get();
        let start = this.lock()?.backend.time();
        let end = start + duration;
        let bar = if progress {
            Some(
                py.import("droplet._progress")?
                    .call_method1("progress_bar", (duration, this.label.as_str()))?,
            )
        } else {
            None
        };
        let result = (|| -> PyResult<StepReport> {
            let mut next_call = every.map(|e| start + e);
            loop {
                let (time, status) = {
                    let mut inner = this.lock()?;
                    if inner.backend.time() >= end - 1e-12 {
                        return Ok(inner.report());
                    }
                    let until = next_call.map_or(end, |t| t.min(end));
                    let max_steps = if callback.is_some() && every.is_none() {
                        1
                    } else {
                        u64::MAX
                    };
                    let backend: &mut dyn Backend = &mut *inner.backend;
                    let (_, result) = py.detach(|| step_chunk(backend, max_steps, until));
                    inner.state_changed();
                    if let Err(b) = result {
                        return Err(blow_up(py, &b));
                    }
                    let b = &inner.backend;
                    (
                        b.time(),
                        format!("t={:.3}s dt={:.2e}s", b.time(), b.last_report().time_step),
                    )
                };
                if let Some(bar) = &bar {
                    bar.call_method1("update", ((time - start).min(duration), status))?;
                }
                py.check_signals()?;
                if let Some(callback) = &callback {
                    let due = match (every, next_call) {
                        (Some(e), Some(t)) if time >= t - 1e-12 => {
                            let mut t = t;
                            while t <= time + 1e-12 {
                                t += e;
                            }
                            next_call = Some(t);
                            true
                        }
                        (Some(_), _) => false,
                        (None, _) => true,
                    };
                    if due {
                        let answer = callback.call1((slf,))?;
                        if let Ok(false) = answer.extract::<bool>() {
                            return Ok(this.lock()?.report());
                        }
                    }
                }
            }
        })();
        if let Some(bar) = bar {
            bar.call_method0("close")?;
        }
        result
    }

    /// Positions (m), `(n, 3)` float32, read-only, in the engine's current order (see
    /// `ids`). Copied once per state: repeated reads between steps return the same
    /// array; a step leaves arrays already read as they were.
    #[getter]
    fn positions(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        self.cached(
            py,
            |c| &mut c.positions,
            |py, e| arrays::rows(py, e.positions()),
        )
    }

    /// Velocities (m/s), `(n, 3)` float32, read-only, current order (as `positions`).
    #[getter]
    fn velocities(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        self.cached(
            py,
            |c| &mut c.velocities,
            |py, e| arrays::rows(py, e.velocities()),
        )
    }

    /// Densities (kg/m^3) of the last density pass, `(n,)` float32, read-only, current
    /// order (as `positions`).
    #[getter]
    fn densities(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        self.cached(
            py,
            |c| &mut c.densities,
            |py, e| arrays::column(py, e.densities()),
        )
    }

    /// Pressures (Pa) of the last step, `(n,)` float32, read-only, current order.
    #[getter]
    fn pressures(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        self.cached(
            py,
            |c| &mut c.pressures,
            |py, e| arrays::column(py, e.pressures()),
        )
    }

    /// Stable particle ids, `(n,)` uint32, read-only: `ids[k]` is the id of the
    /// particle in row `k` of `positions`, `velocities`, `densities` and `pressures`.
    #[getter]
    fn ids(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        self.cached(py, |c| &mut c.ids, |py, e| arrays::column(py, e.ids()))
    }

    /// A snapshot in particle-id order (row `i` is particle `i`): a dict with
    /// `positions` (m) and `velocities` (m/s), `(n, 3)` float32, `densities` (kg/m^3)
    /// and `pressures` (Pa), `(n,)` float32, and `step` and `time` (s). A new copy each
    /// call.
    fn frame<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let frame = self.lock()?.backend.frame();
        let d = PyDict::new(py);
        d.set_item("positions", arrays::rows(py, frame.positions)?)?;
        d.set_item("velocities", arrays::rows(py, frame.velocities)?)?;
        d.set_item("densities", arrays::column(py, frame.densities)?)?;
        d.set_item("pressures", arrays::column(py, frame.pressures)?)?;
        d.set_item("step", frame.step)?;
        d.set_item("time", frame.time)?;
        Ok(d)
    }

    /// Replaces the positions (m) with an `(n, 3)` array: in the current order of
    /// `positions` (row `k` is particle `ids[k]`), or in id order with `by_id=True`.
    /// Densities and pressures are recomputed, which re-sorts the particles (read the
    /// arrays again afterwards).
    #[pyo3(signature = (positions, *, by_id = false))]
    fn set_positions(&self, positions: &Bound<'_, PyAny>, by_id: bool) -> PyResult<()> {
        let mut inner = self.lock()?;
        let n = inner.backend.len();
        let Engine::Cpu(backend) = &mut inner.backend else {
            return Err(gpu_lacks("set_positions"));
        };
        let x = slot_order(
            arrays::vectors_from(positions, "positions", Some(n))?,
            by_id,
            backend.simulation().ids(),
        );
        let py = positions.py();
        py.detach(|| backend.install(|sim| sim.set_positions(&x)))
            .map_err(|e| build_error(&e))?;
        inner.state_changed();
        Ok(())
    }

    /// Replaces the velocities (m/s) with an `(n, 3)` array, ordered as in
    /// `set_positions`.
    #[pyo3(signature = (velocities, *, by_id = false))]
    fn set_velocities(&self, velocities: &Bound<'_, PyAny>, by_id: bool) -> PyResult<()> {
        let mut inner = self.lock()?;
        let n = inner.backend.len();
        let Engine::Cpu(backend) = &mut inner.backend else {
            return Err(gpu_lacks("set_velocities"));
        };
        let v = slot_order(
            arrays::vectors_from(velocities, "velocities", Some(n))?,
            by_id,
            backend.simulation().ids(),
        );
        backend
            .simulation_mut()
            .set_velocities(&v)
            .map_err(|e| build_error(&e))?;
        inner.state_changed();
        Ok(())
    }

    /// Writes the current frame (id order) to `path`, the format chosen by the
    /// extension (`FRAME_EXTENSIONS`: `.ply` binary PLY, `.vtp` VTK PolyData, `.usda`
    /// USD Points, `.bgeo.gz` Houdini BGEO); an unknown extension raises `ValueError`
    /// listing the valid ones. Written atomically.
    fn write(&self, py: Python<'_>, path: PathBuf) -> PyResult<()> {
        let (frame, meta) = {
            let inner = self.lock()?;
            (
                inner.backend.frame(),
                droplet::io::FrameMeta::of(inner.backend.params()),
            )
        };
        py.detach(|| droplet::io::save_frame(&path, &frame, &meta))
            .map(|_| ())
            .map_err(|e| match e {
                droplet::io::SaveError::UnknownFormat(e) => PyValueError::new_err(e.to_string()),
                e @ droplet::io::SaveError::Io { .. } => {
                    pyo3::exceptions::PyOSError::new_err(e.to_string())
                }
            })
    }

    /// The last step's report (all zeros before the first step).
    #[getter]
    fn last_report(&self) -> PyResult<StepReport> {
        Ok(self.lock()?.report())
    }

    /// Simulated time (s).
    #[getter]
    fn time(&self) -> PyResult<f64> {
        Ok(self.lock()?.backend.time())
    }

    /// Steps taken.
    #[getter]
    fn step_count(&self) -> PyResult<u64> {
        Ok(self.lock()?.backend.step_count())
    }

    /// Worker threads the simulation steps with.
    #[getter]
    fn threads(&self) -> PyResult<usize> {
        Ok(self.lock()?.backend.threads())
    }

    /// Number of fluid particles.
    fn __len__(&self) -> PyResult<usize> {
        Ok(self.lock()?.backend.len())
    }

    /// Total momentum (kg m/s), summed in double precision.
    #[getter]
    fn momentum(&self) -> PyResult<(f64, f64, f64)> {
        let [x, y, z] = self.lock()?.backend.diagnostics().momentum;
        Ok((x, y, z))
    }

    /// Centre of mass (m).
    #[getter]
    fn center_of_mass(&self) -> PyResult<(f64, f64, f64)> {
        let [x, y, z] = self.lock()?.backend.diagnostics().center_of_mass;
        Ok((x, y, z))
    }

    /// Fluid particles outside the container's walls (0 unless something broke).
    #[getter]
    fn particles_outside(&self) -> PyResult<usize> {
        Ok(self.lock()?.backend.diagnostics().particles_outside)
    }

    /// Mass of each particle (kg).
    #[getter]
    fn particle_mass(&self) -> PyResult<f64> {
        Ok(arrays::decimal(self.lock()?.backend.params().particle_mass))
    }

    /// The parameters in effect, as a dict (read-only: change the live ones through
    /// their properties). Units: SI, as in docs/scene-format.md.
    #[getter]
    fn params<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let p = *self.lock()?.backend.params();
        let d = PyDict::new(py);
        d.set_item("support_radius", arrays::decimal(p.support_radius))?;
        d.set_item("particle_spacing", arrays::decimal(p.particle_spacing))?;
        d.set_item("particle_mass", arrays::decimal(p.particle_mass))?;
        d.set_item("rest_density", arrays::decimal(p.rest_density))?;
        d.set_item("time_step", arrays::decimal(p.time_step))?;
        d.set_item("adaptive_time_step", p.adaptive_time_step.is_some())?;
        d.set_item("stiffness", arrays::decimal(p.stiffness))?;
        d.set_item("sound_speed", arrays::decimal(p.sound_speed))?;
        d.set_item("viscosity", arrays::decimal(p.viscosity))?;
        d.set_item("viscosity_kernel", name_of(&p.viscosity_kernel))?;
        d.set_item("surface_tension", arrays::decimal(p.surface_tension))?;
        d.set_item("surface_tension_method", name_of(&p.surface_tension_method))?;
        d.set_item("adhesion", arrays::decimal(p.adhesion))?;
        d.set_item("boundary_viscosity", arrays::decimal(p.boundary_viscosity))?;
        d.set_item("pressure_solver", name_of(&p.pressure_solver))?;
        Ok(d)
    }

    // ---- Controls: the viewer's set (droplet-view/src/sim/controls.rs) ----

    /// The gravity vector of the next step (m/s^2).
    #[getter]
    fn gravity(&self) -> PyResult<[f64; 3]> {
        Ok(arrays::decimals(self.lock()?.backend.gravity().to_array()))
    }

    /// The gravity mode: `"fixed"`, `"off"` or `"camera"` (`-magnitude * camera_up`).
    #[getter]
    fn gravity_mode(&self) -> PyResult<String> {
        Ok(name_of(&self.lock()?.backend.gravity_mode().name()))
    }

    /// Sets gravity. `set_gravity((0, -9.81, 0))` is a fixed vector (m/s^2);
    /// `mode="fixed"` alone goes back to the last fixed vector; `mode="off"` turns it
    /// off; `mode="camera"` makes it `-magnitude * camera_up` (magnitude in m/s^2,
    /// default: the last one, |g| of the scene).
    #[pyo3(signature = (vector = None, *, mode = None, magnitude = None))]
    fn set_gravity(
        &self,
        vector: Option<Bound<'_, PyAny>>,
        mode: Option<&str>,
        magnitude: Option<f32>,
    ) -> PyResult<()> {
        let vector = vector
            .map(|v| arrays::vector3(&v, "gravity vector"))
            .transpose()?;
        let mode = mode.unwrap_or(if vector.is_some() { "fixed" } else { "" });
        let mut inner = self.lock()?;
        let gravity = match mode {
            "fixed" => {
                if magnitude.is_some() {
                    return Err(PyValueError::new_err(
                        "magnitude is for mode=\"camera\"; a fixed gravity takes a vector",
                    ));
                }
                if let Some(v) = vector {
                    inner.fixed_gravity = v;
                }
                GravityMode::Fixed(inner.fixed_gravity)
            }
            "off" | "camera" if vector.is_some() => {
                return Err(PyValueError::new_err(format!(
                    "a vector is for a fixed gravity, not mode={mode:?}"
                )));
            }
            "off" => GravityMode::Off,
            "camera" => {
                if let Some(m) = magnitude {
                    inner.camera_gravity = checked(m, "magnitude", "m/s^2", false)?;
                }
                GravityMode::FollowCamera {
                    magnitude: inner.camera_gravity,
                }
            }
            "" => {
                return Err(PyValueError::new_err(
                    "give a gravity vector, or mode=\"fixed\", \"off\" or \"camera\"",
                ));
            }
            other => {
                return Err(PyValueError::new_err(format!(
                    "unknown gravity mode {other:?}: use \"fixed\", \"off\" or \"camera\""
                )));
            }
        };
        inner
            .backend
            .apply(Control::Gravity(gravity))
            .map_err(|e| build_error(&e))
    }

    /// The camera's up vector (normalised), which the `camera` gravity mode follows;
    /// set it to any non-zero vector.
    #[getter]
    fn camera_up(&self) -> PyResult<[f64; 3]> {
        Ok(arrays::decimals(self.lock()?.camera_up.to_array()))
    }

    #[setter]
    fn set_camera_up(&self, up: &Bound<'_, PyAny>) -> PyResult<()> {
        let up = arrays::vector3(up, "camera_up")?;
        if up.abs().max_element() == 0.0 {
            return Err(PyValueError::new_err("camera_up must not be zero"));
        }
        let mut inner = self.lock()?;
        inner
            .backend
            .apply(Control::CameraUp(up))
            .map_err(|e| build_error(&e))?;
        inner.camera_up = (up / up.abs().max_element()).normalize();
        Ok(())
    }

    /// The box's orientation, a unit quaternion `(x, y, z, w)` (box frame to world);
    /// set it to any non-zero quaternion (it is normalised).
    #[getter]
    fn box_rotation(&self) -> PyResult<[f64; 4]> {
        Ok(arrays::decimals(
            self.lock()?.backend.container().orientation.to_array(),
        ))
    }

    #[setter]
    fn set_box_rotation(&self, quaternion: [f32; 4]) -> PyResult<()> {
        let q = Quat::from_array(quaternion);
        if !q.is_finite() || quaternion.iter().all(|&c| c == 0.0) {
            return Err(PyValueError::new_err(
                "box_rotation must be four finite numbers (x, y, z, w), not all zero",
            ));
        }
        let mut inner = self.lock()?;
        let angular_velocity = inner.backend.container().angular_velocity;
        inner
            .backend
            .apply(Control::BoxPose {
                orientation: q,
                angular_velocity,
            })
            .map_err(|e| build_error(&e))
    }

    /// The box's angular velocity (rad/s, world frame); the box turns about its centre.
    #[getter]
    fn box_angular_velocity(&self) -> PyResult<[f64; 3]> {
        Ok(arrays::decimals(
            self.lock()?.backend.container().angular_velocity.to_array(),
        ))
    }

    #[setter]
    fn set_box_angular_velocity(&self, omega: &Bound<'_, PyAny>) -> PyResult<()> {
        let omega = arrays::vector3(omega, "box_angular_velocity")?;
        let mut inner = self.lock()?;
        let orientation = inner.backend.container().orientation;
        inner
            .backend
            .apply(Control::BoxPose {
                orientation,
                angular_velocity: omega,
            })
            .map_err(|e| build_error(&e))
    }

    /// The box's centre (m).
    #[getter]
    fn box_center(&self) -> PyResult<[f64; 3]> {
        Ok(arrays::decimals(
            self.lock()?.backend.container().center.to_array(),
        ))
    }

    /// The box's edge length (m).
    #[getter]
    fn box_size(&self) -> PyResult<f64> {
        Ok(arrays::decimal(
            2.0 * self.lock()?.backend.container().half_size,
        ))
    }

    /// Surface tension coefficient (N/m), >= 0.
    #[getter]
    fn surface_tension(&self) -> PyResult<f64> {
        Ok(arrays::decimal(
            self.lock()?.backend.params().surface_tension,
        ))
    }

    #[setter]
    fn set_surface_tension(&self, py: Python<'_>, value: f32) -> PyResult<()> {
        let v = checked(value, "surface_tension", "N/m", false)?;
        self.change_params(py, |p| p.surface_tension = v)
    }

    /// The surface tension method, as scene files name it (`akinci2013`, `color_field`,
    /// `color_field_conserving`, `zorilla2020`, `zorilla2020_conserving`).
    #[getter]
    fn surface_tension_method(&self) -> PyResult<String> {
        Ok(name_of(
            &self.lock()?.backend.params().surface_tension_method,
        ))
    }

    #[setter]
    fn set_surface_tension_method(&self, py: Python<'_>, name: &str) -> PyResult<()> {
        let method: SurfaceTensionMethod =
            serde_json::from_value(serde_json::Value::String(name.into())).map_err(|_| {
                let names: Vec<String> = SurfaceTensionMethod::ALL.iter().map(name_of).collect();
                PyValueError::new_err(format!(
                    "unknown surface tension method {name:?}: use one of {}",
                    names.join(", ")
                ))
            })?;
        self.change_params(py, |p| p.surface_tension_method = method)
    }

    /// Dynamic viscosity (Pa s), >= 0.
    #[getter]
    fn viscosity(&self) -> PyResult<f64> {
        Ok(arrays::decimal(self.lock()?.backend.params().viscosity))
    }

    #[setter]
    fn set_viscosity(&self, py: Python<'_>, value: f32) -> PyResult<()> {
        let v = checked(value, "viscosity", "Pa s", false)?;
        self.change_params(py, |p| p.viscosity = v)
    }

    /// Stiffness `k` of the equation of state (Pa per kg/m^3 = m^2/s^2), > 0.
    #[getter]
    fn stiffness(&self) -> PyResult<f64> {
        Ok(arrays::decimal(self.lock()?.backend.params().stiffness))
    }

    #[setter]
    fn set_stiffness(&self, py: Python<'_>, value: f32) -> PyResult<()> {
        let v = checked(value, "stiffness", "m^2/s^2", true)?;
        self.change_params(py, |p| p.stiffness = v)
    }

    /// The time step (s), > 0 (with an adaptive time step, the one of the last step;
    /// setting it then only sets the next step's start). A step above the CFL bound of
    /// the current speeds warns (`RuntimeWarning`).
    #[getter]
    fn time_step(&self) -> PyResult<f64> {
        Ok(arrays::decimal(self.lock()?.backend.params().time_step))
    }

    #[setter]
    fn set_time_step(&self, py: Python<'_>, value: f32) -> PyResult<()> {
        let v = checked(value, "time_step", "s", true)?;
        self.change_params(py, |p| p.time_step = v)
    }

    fn __repr__(&self) -> String {
        match self.lock() {
            Ok(inner) => format!(
                "Simulation({:?}, particles={}, t={:.4} s, steps={})",
                self.label,
                inner.backend.len(),
                inner.backend.time(),
                inner.backend.step_count()
            ),
            Err(_) => format!("Simulation({:?}, busy)", self.label),
        }
    }
}
