//! `droplet view`: a live 3D viewer for droplet simulations.
//!
//! [`serve`] runs a scene in a simulation thread and serves, on `127.0.0.1`, the page
//! (`viewer/dist`, built into the binary when the crate was compiled) plus a WebSocket at
//! `/ws`. The WebSocket carries binary frames
//! (positions, the box, an optional colouring attribute; see [`format`]) from the server
//! and JSON controls (gravity, box rotation, parameters, pause/step/reset, scene picker,
//! colouring; see [`protocol`]) from the page. Both are documented in
//! `docs/stream-format.md`; usage and keys in `docs/viewer.md`.
//!
//! ```no_run
//! droplet_view::serve(droplet_view::ViewOptions::default()).unwrap();
//! ```
#![warn(missing_docs)]

pub mod format;
mod page;
pub mod protocol;
mod scenes;
mod server;
mod sim;
#[cfg(test)]
mod typescript;

pub use sim::MAX_VIEW_PARTICLES;

use std::io::Write;
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::AtomicU64;
use tokio::sync::{broadcast, oneshot, watch};

/// Options of [`serve`].
#[derive(Clone, Debug, Default)]
pub struct ViewOptions {
    /// Scene file; `None` runs the built-in default scene.
    pub scene: Option<PathBuf>,
    /// TCP port on 127.0.0.1; 0 picks a free port.
    pub port: u16,
    /// The backend's worker threads; 0 uses one per core.
    pub threads: usize,
    /// Which backend steps the scene (the CPU by default; every rebuild uses it too).
    pub backend: droplet::BackendKind,
    /// Directory of a built page to serve instead of the one built into the binary
    /// (for work on the page: rebuild it and reload); `None` serves the built-in page.
    pub assets: Option<PathBuf>,
    /// Pace: simulated seconds per wall-clock second (`Some(1.0)` is real time); `None`
    /// steps as fast as the machine allows (the page's speed menu changes it live).
    pub speed: Option<f64>,
    /// [`serve`] opens the page in the default browser; when none can be started it says
    /// so and the URL it printed is the way in.
    pub open: bool,
}

/// Writes a log line to stderr.
pub(crate) fn log(message: &str) {
    eprintln!("droplet view: {message}");
}

/// The repository's `viewer/dist`, where `npm --prefix viewer run build` puts the page
/// (what the binary embeds when it is compiled; pass it as [`ViewOptions::assets`] to
/// serve a page rebuilt since).
pub fn default_assets_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../viewer/dist")
}

/// A server started by [`start`]; stops when dropped or on [`RunningServer::shutdown`].
pub struct RunningServer {
    addr: SocketAddr,
    runtime: Option<tokio::runtime::Runtime>,
    stop: Option<oneshot::Sender<()>>,
    server_task: Option<tokio::task::JoinHandle<()>>,
    commands: std::sync::mpsc::SyncSender<sim::Command>,
    sim_thread: Option<std::thread::JoinHandle<()>>,
}

impl RunningServer {
    /// The bound address.
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// The page's URL, `http://127.0.0.1:PORT/`.
    pub fn url(&self) -> String {
        format!("http://{}/", self.addr)
    }

    /// Blocks until Ctrl-C, then shuts down.
    pub fn wait_for_ctrl_c(mut self) -> anyhow::Result<()> {
        if let Some(rt) = &self.runtime {
            rt.block_on(tokio::signal::ctrl_c())?;
            log("Ctrl-C: shutting down");
        }
        self.stop_all();
        Ok(())
    }

    /// Stops the server and the simulation thread.
    pub fn shutdown(mut self) {
        self.stop_all();
    }

    fn stop_all(&mut self) {
        let _ = self.commands.try_send(sim::Command::Shutdown);
        if let Some(stop) = self.stop.take() {
            let _ = stop.send(());
        }
        if let (Some(rt), Some(task)) = (&self.runtime, self.server_task.take()) {
            let _ = rt.block_on(async {
                tokio::time::timeout(std::time::Duration::from_secs(2), task).await
            });
        }
        if let Some(rt) = self.runtime.take() {
            rt.shutdown_timeout(std::time::Duration::from_secs(1));
        }
        if let Some(t) = self.sim_thread.take() {
            // The command queue may be full; the thread also stops once every sender
            // (clients included) is gone.
            let _ = self.commands.send(sim::Command::Shutdown);
            let _ = t.join();
        }
    }
}

impl Drop for RunningServer {
    fn drop(&mut self) {
        self.stop_all();
    }
}

/// Loads the scene, starts the simulation thread and the HTTP server, and returns once
/// the port is bound. Nothing is printed on stdout.
pub fn start(opts: ViewOptions) -> anyhow::Result<RunningServer> {
    let mut scene_list = scenes::SceneList::scan(&scenes::default_scenes_dir());
    let (name, scene) = match &opts.scene {
        Some(path) => {
            let scene = droplet::Scene::load(path).map_err(|e| anyhow::anyhow!("{e}"))?;
            scene_list.push(path, &scene);
            (scenes::scene_name(path), scene)
        }
        None => ("default".to_string(), droplet::Scene::default_scene()),
    };
    let n = scene.sample_particles().0.len();
    if n > MAX_VIEW_PARTICLES {
        anyhow::bail!(
            "the scene has {n} particles, more than the viewer's limit of {MAX_VIEW_PARTICLES}; \
             use a larger simulation.particle_spacing"
        );
    }
    let scenes_json: String = serde_json::to_string(&scene_list.message())?;
    let threads = droplet::Threads::from_count(opts.threads);
    let runner = sim::Runner::new(scene_list, name, scene, opts.speed, (threads, opts.backend))?;

    let (command_tx, command_rx) = std::sync::mpsc::sync_channel(256);
    let (frame_tx, frame_rx) = watch::channel(None);
    let (state_tx, state_rx) = watch::channel(axum::extract::ws::Utf8Bytes::from_static("{}"));
    let (event_tx, _) = broadcast::channel(64);
    let (geometry_tx, geometry_rx) =
        watch::channel(axum::extract::ws::Utf8Bytes::from_static("{}"));
    let outputs = sim::Outputs {
        frames: frame_tx,
        states: state_tx,
        events: event_tx.clone(),
        geometry: geometry_tx,
    };
    let sim_thread = std::thread::Builder::new()
        .name("droplet-sim".into())
        .spawn(move || sim::run(runner, command_rx, outputs))?;

    let shared = Arc::new(server::Shared {
        commands: command_tx.clone(),
        frames: frame_rx,
        states: state_rx,
        geometry: geometry_rx,
        events: event_tx,
        scenes: scenes_json.into(),
        next_client: AtomicU64::new(0),
        clients: std::sync::Mutex::new(0),
    });
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .thread_name("droplet-view-io")
        .enable_all()
        .build()?;
    let listener = runtime
        .block_on(tokio::net::TcpListener::bind(("127.0.0.1", opts.port)))
        .map_err(|e| anyhow::anyhow!("cannot listen on 127.0.0.1:{}: {e}", opts.port))?;
    let addr = listener.local_addr()?;
    let app = server::router(shared, opts.assets.as_deref());
    let (stop_tx, stop_rx) = oneshot::channel::<()>();
    let server_task = runtime.spawn(async move {
        let result = axum::serve(listener, app)
            .with_graceful_shutdown(async {
                let _ = stop_rx.await;
            })
            .await;
        if let Err(e) = result {
            log(&format!("server error: {e}"));
        }
    });
    Ok(RunningServer {
        addr,
        runtime: Some(runtime),
        stop: Some(stop_tx),
        server_task: Some(server_task),
        commands: command_tx,
        sim_thread: Some(sim_thread),
    })
}

/// Runs the viewer until Ctrl-C: prints `droplet view: http://127.0.0.1:PORT/` on stdout
/// once the port is bound (and opens it in the browser with [`ViewOptions::open`]), logs
/// to stderr.
pub fn serve(opts: ViewOptions) -> anyhow::Result<()> {
    let open = opts.open;
    let server = start(opts)?;
    let mut out = std::io::stdout().lock();
    writeln!(out, "droplet view: {}", server.url())?;
    out.flush()?;
    drop(out);
    if open {
        open_browser(&server.url());
    }
    server.wait_for_ctrl_c()
}

/// Asks the desktop to open `url` in the default browser; a machine without one (or
/// without a desktop) is no error: the log says so, and the printed URL remains.
pub fn open_browser(url: &str) {
    match open::that_detached(url) {
        Ok(()) => log(&format!("opening {url} in the browser")),
        Err(e) => log(&format!(
            "could not open a browser ({e}); open {url} yourself"
        )),
    }
}
