//! `droplet.view()`: the live viewer (droplet-view's server, with the page built into the
//! module) started from Python, and `Viewer`, the handle that stops it.

use pyo3::exceptions::PyRuntimeError;
use pyo3::prelude::*;
use std::path::PathBuf;
use std::sync::Mutex;

/// A running viewer server (`droplet.view()`): its `url`, and `stop()`. The server and its
/// simulation run on threads of their own; the GIL is not held by them. Stops when
/// garbage-collected.
#[pyclass(module = "droplet._droplet")]
pub struct Viewer {
    url: String,
    server: Mutex<Option<droplet_view::RunningServer>>,
}

#[pymethods]
impl Viewer {
    /// The page's address, `http://127.0.0.1:PORT/`.
    #[getter]
    fn url(&self) -> &str {
        &self.url
    }

    /// Whether the server is still running (false after `stop()`).
    #[getter]
    fn running(&self) -> bool {
        self.server.lock().map(|s| s.is_some()).unwrap_or(false)
    }

    /// Stops the server and its simulation (no-op when already stopped).
    fn stop(&self, py: Python<'_>) {
        let server = self.server.lock().ok().and_then(|mut s| s.take());
        if let Some(server) = server {
            py.detach(|| server.shutdown());
        }
    }

    /// Blocks until Ctrl-C (KeyboardInterrupt), then stops the server.
    fn wait(&self, py: Python<'_>) -> PyResult<()> {
        while self.running() {
            py.detach(|| std::thread::sleep(std::time::Duration::from_millis(100)));
            if let Err(e) = py.check_signals() {
                self.stop(py);
                return Err(e);
            }
        }
        Ok(())
    }

    fn __repr__(&self) -> String {
        let state = if self.running() { "running" } else { "stopped" };
        format!("Viewer(url={:?}, {state})", self.url)
    }
}

/// Starts the live viewer on `scene` (a scene file; `None` runs the built-in default
/// scene) at `http://127.0.0.1:port/` (0 picks a free port) and returns a `Viewer` at once.
/// `threads` are the simulation's worker threads (0: one per core), `speed` the pace in
/// simulated seconds per wall second (`None`: as fast as the machine allows), `open`
/// opens the page in the default browser (no browser is not an error). The page is the
/// one built into the module when it was compiled.
#[pyfunction]
#[pyo3(signature = (scene=None, port=0, threads=0, speed=None, open=true))]
pub fn view(
    py: Python<'_>,
    scene: Option<PathBuf>,
    port: u16,
    threads: usize,
    speed: Option<f64>,
    open: bool,
) -> PyResult<Viewer> {
    if let Some(s) = speed
        && !(s.is_finite() && s > 0.0)
    {
        return Err(pyo3::exceptions::PyValueError::new_err(format!(
            "speed must be a positive number of simulated seconds per second, got {s}"
        )));
    }
    let opts = droplet_view::ViewOptions {
        scene,
        port,
        threads,
        assets: None,
        speed,
        open: false,
        ..Default::default()
    };
    let server = py
        .detach(|| droplet_view::start(opts))
        .map_err(|e| PyRuntimeError::new_err(format!("{e:#}")))?;
    let url = server.url();
    if open {
        droplet_view::open_browser(&url);
    }
    Ok(Viewer {
        url,
        server: Mutex::new(Some(server)),
    })
}
