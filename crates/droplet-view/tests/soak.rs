//! Soak test of the viewer server (issue #16): for a while, 50 misbehaving WebSocket
//! clients connect, misbehave and drop, in waves, while one well-behaved client keeps
//! receiving frames. The server must stay up, keep the good client's frame rate within
//! [`RATE_FACTOR`] of its rate alone, never let a malformed message change the
//! simulation, let go of every soak connection, and end within [`RSS_BOUND_MIB`] of the
//! resident memory it had before the soak.
//!
//! `cargo test --release -p droplet-view --test soak` runs the short form (a 15 s soak);
//! `DROPLET_SOAK_SECONDS=60 cargo test --release -p droplet-view --test soak -- --nocapture`
//! runs the long form and shows the figures (clients soaked, frame rates, server RSS).
//!
//! # The server runs in its own process
//!
//! The memory bound is about the server, so the server runs in a separate process whose
//! `VmRSS` (`/proc/PID/status`) holds nothing of the clients. That process is this test
//! binary itself, re-executed with `--exact soak_server_process` and the scene in
//! [`SERVE_ENV`]: the [`soak_server_process`] "test" starts the server, prints its
//! address on stdout and serves until its stdin closes (so it also ends when the test
//! process dies). This needs no extra binary target (`CARGO_BIN_EXE_*` exists only for
//! `[[bin]]` targets, and examples are not built for integration tests), and the server
//! code is exactly the library's [`droplet_view::start`]. The child runs with
//! `--nocapture`, otherwise libtest would keep the server's log lines in memory (and count
//! them in its RSS); the log goes to a file, which the test also reads: the server's
//! `(N open)` count must come back to the good client alone, and no panic may be logged.
//! Without the variable, [`soak_server_process`] does nothing.
//!
//! # The soak
//!
//! Phase 1: the good client alone measures frames per second (the scene is paced at real
//! time, so the rate is the server's frame pace, 60 per second at most). Phase 2: five
//! waves of one client of each [`Kind`] (10 kinds, 50 clients); each misbehaves until its
//! wave's end, then vanishes. The JSON it sends is chosen to be refused, so the
//! simulation must never change: the good client sees the step advance in every frame and
//! one build generation throughout, and no misbehaving client ever gets an `ack`.
//! Afterwards the good client still receives frames, a new client gets the scene list,
//! the server is alive and, asked to stop, exits cleanly.
//!
//! # What it found
//!
//! `{"type":"pause","extra":1}` paused the simulation (and `reset`, `step`, `resume` and
//! `list_scenes` with extra keys were applied too): serde ignores `deny_unknown_fields`
//! for the unit variants of an internally tagged enum (serde-rs/serde#2123), so
//! `protocol::parse_control` let them through although `docs/stream-format.md` says
//! unknown keys are refused. The good client saw the same frame over and over (the step
//! no longer advanced). `parse_control` now refuses them; [`unknown_controls`] sends them
//! in every wave, and `protocol`'s unit test lists them.
//!
//! Linux only (the RSS comes from `/proc`).
#![cfg(target_os = "linux")]

use droplet_view::format::decode_frame;
use droplet_view::{ViewOptions, start};
use futures_util::{SinkExt, StreamExt};
use serde_json::Value;
use std::collections::BTreeSet;
use std::io::{BufRead, BufReader, Read, Write};
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpStream;
use tokio_tungstenite::tungstenite::Message;

mod common;
use common::SCENE;

/// The scene file for the server process; set only in that process.
const SERVE_ENV: &str = "DROPLET_SOAK_SERVE";
/// The soak's length in seconds (default [`DEFAULT_SOAK_SECONDS`]).
const SECONDS_ENV: &str = "DROPLET_SOAK_SECONDS";
const DEFAULT_SOAK_SECONDS: f64 = 15.0;
/// The line of the server process that gives its address.
const ADDR_PREFIX: &str = "soak server listening on ";

/// Waves of soak clients; each wave has one client of each [`Kind`].
const WAVES: usize = 5;
/// The good client's frame rate under soak must be at least this times its rate alone.
/// Measured on a 2-core machine: ~1.0 (the pace sets the rate, and the server has CPU to
/// spare); 0.5 leaves room for a loaded CI machine.
const RATE_FACTOR: f64 = 0.5;
/// Longest gap between two frames of the good client during the soak (a starved client
/// shows here before it shows in the average).
const MAX_FRAME_GAP: Duration = Duration::from_secs(1);
/// The server's RSS after the soak (its clients gone) may exceed its RSS before by at
/// most this. Measured on a 2-core machine: +3.8 to +4.2 MiB after 15 s soaks, +3.3 to
/// +4.0 MiB after 60 s (allocator arenas and buffers kept for reuse: it does not grow
/// with the soak's length).
const RSS_BOUND_MIB: f64 = 16.0;

/// Not a test: the server process of [`soak`] (see the module documentation). Does
/// nothing unless [`SERVE_ENV`] is set.
#[test]
fn soak_server_process() {
    let Some(scene) = std::env::var_os(SERVE_ENV) else {
        return;
    };
    let server = start(ViewOptions {
        scene: Some(PathBuf::from(scene)),
        threads: 1,
        assets: Some(std::env::temp_dir().join("droplet-view-no-assets")),
        speed: Some(1.0),
        ..Default::default()
    })
    .expect("cannot start the server");
    let mut out = std::io::stdout().lock();
    // On a line of its own: libtest has written "test soak_server_process ... " already.
    writeln!(out, "\n{ADDR_PREFIX}{}", server.addr()).unwrap();
    out.flush().unwrap();
    drop(out);
    // Serve until the test closes our stdin (or dies).
    let _ = std::io::stdin().read_to_end(&mut Vec::new());
    server.shutdown();
}

/// The server process; killed if still running when dropped.
struct ServerProcess {
    child: Child,
    addr: SocketAddr,
    log: PathBuf,
}

impl ServerProcess {
    fn spawn(scene: &Path, log: &Path) -> Self {
        let mut child = Command::new(std::env::current_exe().unwrap())
            .args([
                "--exact",
                "soak_server_process",
                "--nocapture",
                "--test-threads=1",
            ])
            .env(SERVE_ENV, scene)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(std::fs::File::create(log).unwrap())
            .spawn()
            .expect("cannot start the server process");
        let stdout = child.stdout.take().unwrap();
        let (tx, rx) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            // Forward the address line, then keep draining (libtest's summary).
            for line in BufReader::new(stdout).lines().map_while(Result::ok) {
                if let Some((_, addr)) = line.split_once(ADDR_PREFIX) {
                    let _ = tx.send(addr.parse::<SocketAddr>().unwrap());
                }
            }
        });
        let addr = rx
            .recv_timeout(Duration::from_secs(60))
            .expect("the server process printed no address");
        Self {
            child,
            addr,
            log: log.to_path_buf(),
        }
    }

    fn alive(&mut self) -> bool {
        self.child.try_wait().unwrap().is_none()
    }

    /// `(VmRSS, VmHWM)` in MiB.
    fn memory(&self) -> (f64, f64) {
        let status = std::fs::read_to_string(format!("/proc/{}/status", self.child.id()))
            .expect("cannot read the server's /proc status");
        let field = |name: &str| {
            let line = status
                .lines()
                .find(|l| l.starts_with(name))
                .unwrap_or_else(|| panic!("no {name} in /proc status"));
            let kib: f64 = line[name.len()..]
                .trim()
                .trim_end_matches("kB")
                .trim()
                .parse()
                .unwrap();
            kib / 1024.0
        };
        (field("VmRSS:"), field("VmHWM:"))
    }

    fn log_text(&self) -> String {
        std::fs::read_to_string(&self.log).unwrap_or_default()
    }

    /// The server's count of open WebSocket connections, from its last log line that
    /// gives it, and the number of connections it logged.
    fn open_connections(&self) -> (Option<usize>, usize) {
        let log = self.log_text();
        let open = log.lines().rev().find_map(|l| {
            let head = l.strip_suffix(" open)")?;
            head.rsplit('(').next()?.parse().ok()
        });
        let total = log.lines().filter(|l| l.contains(" connected (")).count();
        (open, total)
    }

    /// The ids of the clients the log shows connected and not gone (for a failure's
    /// message: which connection stayed open).
    fn still_open(&self) -> Vec<u64> {
        let log = self.log_text();
        let id = |l: &str, tail: &str| -> Option<u64> {
            let rest = l.split("client ").nth(1)?;
            let (n, after) = rest.split_once(' ')?;
            after.starts_with(tail).then(|| n.parse().ok()).flatten()
        };
        let gone: std::collections::HashSet<u64> =
            log.lines().filter_map(|l| id(l, "gone:")).collect();
        log.lines()
            .filter_map(|l| id(l, "connected ("))
            .filter(|i| !gone.contains(i))
            .collect()
    }

    /// Closes the server's stdin and waits for it to exit.
    fn stop(mut self) -> std::process::ExitStatus {
        drop(self.child.stdin.take());
        let deadline = Instant::now() + Duration::from_secs(15);
        loop {
            if let Some(status) = self.child.try_wait().unwrap() {
                return status;
            }
            assert!(
                Instant::now() < deadline,
                "the server did not stop within 15 s of being asked"
            );
            std::thread::sleep(Duration::from_millis(50));
        }
    }
}

impl Drop for ServerProcess {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// What the good client saw.
#[derive(Default)]
struct GoodLog {
    /// Arrival of each frame.
    arrivals: Vec<Instant>,
    last_step: Option<u64>,
    last_time: f64,
    particles: Option<usize>,
    generations: BTreeSet<u64>,
    /// The first thing that went wrong (the client stops there).
    failure: Option<String>,
}

impl GoodLog {
    fn frames_in(&self, from: Instant, to: Instant) -> usize {
        self.arrivals
            .iter()
            .filter(|&&t| t >= from && t < to)
            .count()
    }

    fn rate(&self, from: Instant, to: Instant) -> f64 {
        self.frames_in(from, to) as f64 / (to - from).as_secs_f64()
    }

    /// Longest gap between frames in the window (its ends count as frames).
    fn max_gap(&self, from: Instant, to: Instant) -> Duration {
        let mut last = from;
        let mut gap = Duration::ZERO;
        for &t in self.arrivals.iter().filter(|&&t| t >= from && t < to) {
            gap = gap.max(t - last);
            last = t;
        }
        gap.max(to - last)
    }

    fn frame(&mut self, bytes: &[u8]) -> Result<(), String> {
        let frame = decode_frame(bytes).map_err(|e| format!("undecodable frame: {e:?}"))?;
        if let Some(last) = self.last_step
            && (frame.info.step <= last || frame.info.time <= self.last_time)
        {
            return Err(format!(
                "the simulation did not advance: step {last} (t = {}) then step {} (t = {})",
                self.last_time, frame.info.step, frame.info.time
            ));
        }
        let n = frame.positions.len();
        if *self.particles.get_or_insert(n) != n {
            return Err(format!("particle count changed to {n}"));
        }
        self.last_step = Some(frame.info.step);
        self.last_time = frame.info.time;
        self.arrivals.push(Instant::now());
        Ok(())
    }
}

/// Starts the good client on its own thread and runtime (so that the soak clients of
/// this process do not delay its reads); it reads until `stop`.
fn good_client(
    url: String,
    stop: Arc<AtomicBool>,
    log: Arc<Mutex<GoodLog>>,
) -> std::thread::JoinHandle<()> {
    std::thread::spawn(move || {
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .unwrap();
        rt.block_on(async {
            let fail = |why: String| {
                log.lock().unwrap().failure.get_or_insert(why);
            };
            let (mut ws, _) = match tokio_tungstenite::connect_async(url.as_str()).await {
                Ok(c) => c,
                Err(e) => {
                    fail(format!("cannot connect: {e}"));
                    return;
                }
            };
            while !stop.load(Ordering::Relaxed) {
                let msg = match tokio::time::timeout(Duration::from_millis(200), ws.next()).await {
                    Err(_) => continue,
                    Ok(None) => {
                        fail("the server closed the stream".into());
                        return;
                    }
                    Ok(Some(Err(e))) => {
                        fail(format!("receive error: {e}"));
                        return;
                    }
                    Ok(Some(Ok(m))) => m,
                };
                match msg {
                    Message::Binary(b) => {
                        let result = log.lock().unwrap().frame(&b);
                        if let Err(why) = result {
                            fail(why);
                            return;
                        }
                    }
                    Message::Text(t) => {
                        let v: Value = serde_json::from_str(&t).unwrap_or_default();
                        if v["type"] == "state"
                            && let Some(g) = v["generation"].as_u64()
                        {
                            log.lock().unwrap().generations.insert(g);
                        }
                    }
                    _ => {}
                }
            }
            let _ = ws.close(None).await;
        });
    })
}

/// How a soak client misbehaves.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
enum Kind {
    /// Reads one message per 500 ms, then vanishes.
    SlowReader,
    /// Random bytes (made valid UTF-8) as text messages.
    RandomText,
    /// Random bytes as binary messages.
    RandomBinary,
    /// Text that is not JSON, or not a JSON object, or nested too deep.
    InvalidJson,
    /// JSON objects that are not known controls.
    UnknownControl,
    /// Known controls with absurd values (NaN as a string, huge numbers, out of range).
    AbsurdValues,
    /// A 100 kB control (refused), then a 2 MB message (text or binary by wave) that
    /// the transport refuses by closing the connection.
    Oversized,
    /// Raw TCP: the handshake, part of a frame, a stall, then a reset (`SO_LINGER` 0).
    RawResetMidFrame,
    /// Raw TCP: the handshake, part of a frame, then half a frame of its own and a close.
    RawCloseMidFrame,
    /// Raw TCP: a frame the protocol forbids (by wave: invalid UTF-8 text, a 2 MB message
    /// in 64 kB fragments, an unmasked frame, a reserved opcode, a 200-byte ping).
    RawProtocolAbuse,
}

const KINDS: [Kind; 10] = [
    Kind::SlowReader,
    Kind::RandomText,
    Kind::RandomBinary,
    Kind::InvalidJson,
    Kind::UnknownControl,
    Kind::AbsurdValues,
    Kind::Oversized,
    Kind::RawResetMidFrame,
    Kind::RawCloseMidFrame,
    Kind::RawProtocolAbuse,
];

/// What one soak client did and saw.
#[derive(Debug, Default)]
struct Outcome {
    /// The WebSocket handshake succeeded.
    connected: bool,
    /// Messages sent.
    sent: usize,
    /// Error replies received.
    errors: usize,
    /// Acknowledgements received (a malformed message was applied: must stay 0).
    acks: usize,
    /// Messages read (slow reader) or frames started (raw clients).
    read: usize,
    /// The server closed the connection (expected of oversized and abusive clients).
    closed_by_server: bool,
    /// A raw client stopped in the middle of a frame.
    mid_frame: bool,
    /// Something unexpected.
    problem: Option<String>,
}

/// xorshift64*: deterministic noise for the random messages.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
    }

    fn below(&mut self, n: usize) -> usize {
        (self.next() % n as u64) as usize
    }

    fn bytes(&mut self, n: usize) -> Vec<u8> {
        (0..n).map(|_| self.next() as u8).collect()
    }
}

fn invalid_json() -> Vec<String> {
    vec![
        "not json".into(),
        "{".into(),
        r#"{"type":"pause""#.into(),
        r#"{"type":"pause"}}"#.into(),
        r#"{"type":"pause"} trailing"#.into(),
        "null".into(),
        "[]".into(),
        "42".into(),
        r#""\ud800""#.into(),
        r#"{"type":"params","stiffness":1e999}"#.into(),
        "[".repeat(60_000),
        format!("{}1{}", "[".repeat(30_000), "]".repeat(30_000)),
        r#"{"type":"pause",}"#.into(),
        "\u{0}\u{1}\u{2}".into(),
    ]
}

fn unknown_controls() -> Vec<String> {
    vec![
        r#"{"type":"explode"}"#.into(),
        r#"{"type":""}"#.into(),
        r#"{"type":42}"#.into(),
        r#"{"type":null}"#.into(),
        r#"{}"#.into(),
        r#"{"kind":"pause"}"#.into(),
        r#"{"type":"PAUSE"}"#.into(),
        // Bare controls with a field: serde alone parsed `{"type":"pause","extra":1}` as
        // a pause (serde-rs/serde#2123), which this soak found: the simulation stopped.
        r#"{"type":"pause","extra":1}"#.into(),
        r#"{"type":"resume","extra":null}"#.into(),
        r#"{"type":"step","n":10}"#.into(),
        r#"{"type":"reset","hard":true}"#.into(),
        r#"{"type":"list_scenes","filter":"x"}"#.into(),
        r#"{"type":"shutdown"}"#.into(),
        format!(r#"{{"type":"{}"}}"#, "x".repeat(10_000)),
    ]
}

/// Controls the server parses but must refuse (none may change the simulation).
fn absurd_controls() -> Vec<String> {
    vec![
        r#"{"type":"speed","speed":"nan"}"#.into(),
        r#"{"type":"speed","speed":1e308}"#.into(),
        r#"{"type":"speed","speed":-0.0}"#.into(),
        r#"{"type":"speed","speed":18446744073709551616000}"#.into(),
        r#"{"type":"params","stiffness":"NaN"}"#.into(),
        r#"{"type":"params","stiffness":1e39}"#.into(),
        r#"{"type":"params","time_step":1e30}"#.into(),
        r#"{"type":"params","viscosity":-1e30}"#.into(),
        r#"{"type":"params","surface_tension":3.4e38,"viscosity":0.001}"#.into(),
        r#"{"type":"params","surface_tension_method":"nan"}"#.into(),
        r#"{"type":"gravity","mode":"fixed","vector":[1e30,0,0]}"#.into(),
        r#"{"type":"gravity","mode":"camera","vector":[1e39,0,0]}"#.into(),
        r#"{"type":"gravity","mode":"sideways"}"#.into(),
        r#"{"type":"gravity","mode":"fixed","vector":["nan",0,0]}"#.into(),
        r#"{"type":"box_angular_velocity","omega":[1e9,0,0]}"#.into(),
        r#"{"type":"box_rotation","quaternion":[0,0,0,0]}"#.into(),
        r#"{"type":"box_rotation","quaternion":[1e39,0,0,1]}"#.into(),
        r#"{"type":"box_rotation","quaternion":[0,0,1]}"#.into(),
        r#"{"type":"camera_up","up":[0,0,0]}"#.into(),
        r#"{"type":"camera_up","up":[1e39,1,0]}"#.into(),
        r#"{"type":"spacing","particle_spacing":1e-30}"#.into(),
        r#"{"type":"spacing","particle_spacing":-1}"#.into(),
        r#"{"type":"spacing","particle_spacing":1e39}"#.into(),
        r#"{"type":"spacing","particle_spacing":"nan"}"#.into(),
        r#"{"type":"scene","name":"../../../../etc/passwd"}"#.into(),
        format!(r#"{{"type":"scene","name":"{}"}}"#, "x".repeat(60_000)),
        r#"{"type":"color","by":"nan"}"#.into(),
        r#"{"type":"encoding","compact":"yes"}"#.into(),
    ]
}

type Ws =
    tokio_tungstenite::WebSocketStream<tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>>;

/// Counts what a soak client receives.
#[derive(Default)]
struct Counts {
    errors: AtomicUsize,
    acks: AtomicUsize,
    ended: AtomicBool,
}

/// Aborts its task when dropped: a soak client's reading half lives in a task, and the
/// connection closes only once both halves are gone.
struct Reader(tokio::task::JoinHandle<()>);

impl Drop for Reader {
    fn drop(&mut self) {
        self.0.abort();
    }
}

/// Reads everything (replies, frames, states) until the stream ends or the returned
/// [`Reader`] is dropped.
#[must_use]
fn drain(mut rx: futures_util::stream::SplitStream<Ws>, counts: Arc<Counts>) -> Reader {
    Reader(tokio::spawn(async move {
        while let Some(Ok(m)) = rx.next().await {
            match m {
                Message::Text(t) => {
                    // Only replies need parsing; states and the scene list are skipped.
                    if t.starts_with(r#"{"type":"error""#) {
                        counts.errors.fetch_add(1, Ordering::Relaxed);
                    } else if t.starts_with(r#"{"type":"ack""#) {
                        counts.acks.fetch_add(1, Ordering::Relaxed);
                    }
                }
                Message::Close(_) => break,
                _ => {}
            }
        }
        counts.ended.store(true, Ordering::Relaxed);
    }))
}

/// Waits up to `within` for `done`.
async fn wait_for(within: Duration, done: impl Fn() -> bool) -> bool {
    let deadline = Instant::now() + within;
    while !done() {
        if Instant::now() >= deadline {
            return false;
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    true
}

async fn connect(url: &str, out: &mut Outcome) -> Option<Ws> {
    match tokio::time::timeout(
        Duration::from_secs(10),
        tokio_tungstenite::connect_async(url),
    )
    .await
    {
        Ok(Ok((ws, _))) => {
            out.connected = true;
            Some(ws)
        }
        Ok(Err(e)) => {
            out.problem = Some(format!("cannot connect: {e}"));
            None
        }
        Err(_) => {
            out.problem = Some("connect timed out".into());
            None
        }
    }
}

async fn slow_reader(url: &str, deadline: Instant) -> Outcome {
    let mut out = Outcome::default();
    let Some(mut ws) = connect(url, &mut out).await else {
        return out;
    };
    while Instant::now() < deadline {
        match tokio::time::timeout(Duration::from_secs(5), ws.next()).await {
            Ok(Some(Ok(_))) => out.read += 1,
            other => {
                out.problem = Some(format!("slow reader cut off: {other:?}"));
                return out;
            }
        }
        tokio::time::sleep(Duration::from_millis(500)).await;
    }
    // Vanish: drop the connection without a closing handshake.
    out
}

/// Sends `next()` every 20 ms until `deadline`, reading everything meanwhile; then waits
/// for an error reply to each message.
async fn sender(url: &str, deadline: Instant, mut next: impl FnMut() -> Message) -> Outcome {
    let mut out = Outcome::default();
    let Some(ws) = connect(url, &mut out).await else {
        return out;
    };
    let (mut tx, rx) = ws.split();
    let counts = Arc::new(Counts::default());
    let _reader = drain(rx, counts.clone());
    while Instant::now() < deadline && !counts.ended.load(Ordering::Relaxed) {
        match tokio::time::timeout(Duration::from_secs(5), tx.send(next())).await {
            Ok(Ok(())) => out.sent += 1,
            other => {
                out.problem = Some(format!("send failed: {other:?}"));
                break;
            }
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    let sent = out.sent;
    wait_for(Duration::from_secs(5), || {
        counts.errors.load(Ordering::Relaxed) >= sent || counts.ended.load(Ordering::Relaxed)
    })
    .await;
    out.errors = counts.errors.load(Ordering::Relaxed);
    out.acks = counts.acks.load(Ordering::Relaxed);
    out.closed_by_server = counts.ended.load(Ordering::Relaxed);
    out
}

async fn oversized(url: &str, binary: bool) -> Outcome {
    let mut out = Outcome::default();
    let Some(ws) = connect(url, &mut out).await else {
        return out;
    };
    let (mut tx, rx) = ws.split();
    let counts = Arc::new(Counts::default());
    let _reader = drain(rx, counts.clone());
    // Above the control limit, below the transport's: refused with an error.
    let big = format!(r#"{{"type":"pause","pad":"{}"}}"#, "x".repeat(100_000));
    if tx.send(Message::Text(big.into())).await.is_ok() {
        out.sent += 1;
    }
    wait_for(Duration::from_secs(5), || {
        counts.errors.load(Ordering::Relaxed) >= 1
    })
    .await;
    // Above the transport's limit: the connection is closed. (If it were taken as a
    // control it would pause the simulation, which the good client would see.)
    let huge = format!(r#"{{"type":"pause","pad":"{}"}}"#, "x".repeat(2 << 20));
    let huge = if binary {
        Message::Binary(huge.into_bytes().into())
    } else {
        Message::Text(huge.into())
    };
    // The send may fail: the server closes while it is being written.
    if let Ok(Ok(())) = tokio::time::timeout(Duration::from_secs(5), tx.send(huge)).await {
        out.sent += 1;
    }
    out.closed_by_server = wait_for(Duration::from_secs(5), || {
        counts.ended.load(Ordering::Relaxed)
    })
    .await;
    out.errors = counts.errors.load(Ordering::Relaxed);
    out.acks = counts.acks.load(Ordering::Relaxed);
    out
}

/// A client frame (masked unless `mask` is `None`).
fn client_frame(fin: bool, opcode: u8, payload: &[u8], mask: Option<[u8; 4]>) -> Vec<u8> {
    let mut f = vec![(u8::from(fin) << 7) | opcode];
    let m = if mask.is_some() { 0x80 } else { 0 };
    match payload.len() {
        n if n < 126 => f.push(m | n as u8),
        n if n <= 0xffff => {
            f.push(m | 126);
            f.extend_from_slice(&(n as u16).to_be_bytes());
        }
        n => {
            f.push(m | 127);
            f.extend_from_slice(&(n as u64).to_be_bytes());
        }
    }
    match mask {
        Some(key) => {
            f.extend_from_slice(&key);
            f.extend(payload.iter().enumerate().map(|(i, b)| b ^ key[i % 4]));
        }
        None => f.extend_from_slice(payload),
    }
    f
}

/// The WebSocket handshake over a plain TCP socket; returns the socket and what came
/// after the response headers.
async fn raw_connect(addr: SocketAddr, out: &mut Outcome) -> Option<(TcpStream, Vec<u8>)> {
    let attempt = async {
        let mut s = TcpStream::connect(addr).await?;
        s.write_all(
            format!(
                "GET /ws HTTP/1.1\r\nHost: {addr}\r\nUpgrade: websocket\r\n\
                 Connection: Upgrade\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n\
                 Sec-WebSocket-Version: 13\r\n\r\n"
            )
            .as_bytes(),
        )
        .await?;
        let mut buf = Vec::new();
        let mut chunk = [0u8; 512];
        loop {
            if let Some(end) = buf.windows(4).position(|w| w == b"\r\n\r\n") {
                let ok = buf.starts_with(b"HTTP/1.1 101");
                let rest = buf.split_off(end + 4);
                return Ok::<_, std::io::Error>(ok.then_some((s, rest)));
            }
            let n = s.read(&mut chunk).await?;
            if n == 0 {
                return Ok(None);
            }
            buf.extend_from_slice(&chunk[..n]);
        }
    };
    match tokio::time::timeout(Duration::from_secs(10), attempt).await {
        Ok(Ok(Some(c))) => {
            out.connected = true;
            Some(c)
        }
        other => {
            out.problem = Some(format!("raw handshake failed: {other:?}"));
            None
        }
    }
}

/// Reads, in small pieces, until it is inside a binary frame (some of its payload read,
/// not all). Returns whether it got there.
async fn read_into_a_frame(s: &mut TcpStream, mut buf: Vec<u8>, out: &mut Outcome) -> bool {
    let mut chunk = [0u8; 200];
    let deadline = Instant::now() + Duration::from_secs(10);
    while Instant::now() < deadline {
        // Skip the complete frames at the front.
        loop {
            if buf.len() < 2 {
                break;
            }
            let (header, len) = match buf[1] & 0x7f {
                126 if buf.len() >= 4 => (4, u16::from_be_bytes([buf[2], buf[3]]) as usize),
                127 if buf.len() >= 10 => (
                    10,
                    u64::from_be_bytes(buf[2..10].try_into().unwrap()) as usize,
                ),
                126 | 127 => break,
                n => (2, n as usize),
            };
            if buf.len() >= header + len {
                buf.drain(..header + len);
                continue;
            }
            if buf[0] & 0x0f == 2 && buf.len() > header {
                out.read += 1;
                return true;
            }
            break;
        }
        match tokio::time::timeout(Duration::from_secs(5), s.read(&mut chunk)).await {
            Ok(Ok(n)) if n > 0 => buf.extend_from_slice(&chunk[..n]),
            other => {
                out.problem = Some(format!("raw read ended before a frame: {other:?}"));
                return false;
            }
        }
    }
    false
}

/// Reads and discards until the server closes the connection; whether it did `within`.
async fn server_closes(s: &mut TcpStream, within: Duration) -> bool {
    let mut chunk = vec![0u8; 64 * 1024];
    let deadline = tokio::time::Instant::now() + within;
    loop {
        match tokio::time::timeout_at(deadline, s.read(&mut chunk)).await {
            Err(_) => return false,
            Ok(Ok(0)) | Ok(Err(_)) => return true,
            Ok(Ok(_)) => {}
        }
    }
}

async fn raw_reset_mid_frame(addr: SocketAddr, deadline: Instant) -> Outcome {
    let mut out = Outcome::default();
    let Some((mut s, rest)) = raw_connect(addr, &mut out).await else {
        return out;
    };
    out.mid_frame = read_into_a_frame(&mut s, rest, &mut out).await;
    // Stall mid-frame (the server's sends back up), then reset: SO_LINGER 0 makes the
    // close an RST. (Deprecated because a non-zero linger blocks on drop; zero does not.)
    tokio::time::sleep_until(deadline.into()).await;
    #[allow(deprecated)]
    if let Err(e) = s.set_linger(Some(Duration::ZERO)) {
        out.problem = Some(format!("set_linger: {e}"));
    }
    drop(s);
    out
}

async fn raw_close_mid_frame(addr: SocketAddr) -> Outcome {
    let mut out = Outcome::default();
    let Some((mut s, rest)) = raw_connect(addr, &mut out).await else {
        return out;
    };
    out.mid_frame = read_into_a_frame(&mut s, rest, &mut out).await;
    // Half of a frame of our own, then a close of our side.
    let frame = client_frame(true, 1, &[b' '; 1000], Some([1, 2, 3, 4]));
    let _ = s.write_all(&frame[..frame.len() / 2]).await;
    let _ = s.shutdown().await;
    out.closed_by_server = server_closes(&mut s, Duration::from_secs(5)).await;
    out
}

async fn raw_protocol_abuse(addr: SocketAddr, wave: usize) -> Outcome {
    let mut out = Outcome::default();
    let Some((mut s, _)) = raw_connect(addr, &mut out).await else {
        return out;
    };
    let key = Some([0x37, 0xfa, 0x21, 0x3d]);
    let frames = match wave % 5 {
        0 => vec![client_frame(true, 1, &[0xff, 0xfe, 0xc0, 0x80, b'{'], key)],
        1 => {
            // 2 MB in 64 kB fragments: over the message limit, no frame over it.
            let piece = vec![b'x'; 64 * 1024];
            (0..32)
                .map(|i| client_frame(i == 31, if i == 0 { 1 } else { 0 }, &piece, key))
                .collect()
        }
        2 => vec![client_frame(true, 1, br#"{"type":"explode"}"#, None)],
        3 => vec![client_frame(true, 3, b"reserved", key)],
        _ => vec![client_frame(true, 9, &[0u8; 200], key)],
    };
    for f in &frames {
        match tokio::time::timeout(Duration::from_secs(5), s.write_all(f)).await {
            Ok(Ok(())) => out.sent += 1,
            _ => break, // closed (or stalled) by the server meanwhile
        }
    }
    out.closed_by_server = server_closes(&mut s, Duration::from_secs(5)).await;
    out
}

async fn soak_client(kind: Kind, wave: usize, addr: SocketAddr, deadline: Instant) -> Outcome {
    let url = format!("ws://{addr}/ws");
    let mut rng = Rng(0x9e37_79b9_7f4a_7c15 ^ ((wave as u64) << 8 | kind as u64));
    match kind {
        Kind::SlowReader => slow_reader(&url, deadline).await,
        Kind::RandomText => {
            sender(&url, deadline, || {
                let n = 1 + rng.below(4096);
                Message::Text(String::from_utf8_lossy(&rng.bytes(n)).into_owned().into())
            })
            .await
        }
        Kind::RandomBinary => {
            sender(&url, deadline, || {
                let n = 1 + rng.below(64 * 1024);
                Message::Binary(rng.bytes(n).into())
            })
            .await
        }
        Kind::InvalidJson | Kind::UnknownControl | Kind::AbsurdValues => {
            let messages = match kind {
                Kind::InvalidJson => invalid_json(),
                Kind::UnknownControl => unknown_controls(),
                _ => absurd_controls(),
            };
            let mut i = wave;
            sender(&url, deadline, || {
                i += 1;
                Message::Text(messages[i % messages.len()].clone().into())
            })
            .await
        }
        Kind::Oversized => oversized(&url, wave % 2 == 1).await,
        Kind::RawResetMidFrame => raw_reset_mid_frame(addr, deadline).await,
        Kind::RawCloseMidFrame => raw_close_mid_frame(addr).await,
        Kind::RawProtocolAbuse => raw_protocol_abuse(addr, wave).await,
    }
}

/// What each kind must have seen; `Err` says what went wrong.
fn check(kind: Kind, o: &Outcome) -> Result<(), String> {
    let fail = |why: &str| Err(format!("{why}: {o:?}"));
    if !o.connected {
        return fail("no handshake");
    }
    if o.acks != 0 {
        return fail("a malformed message was applied (acknowledged)");
    }
    match kind {
        Kind::SlowReader if o.read == 0 || o.problem.is_some() => fail("slow reader starved"),
        Kind::RandomText
        | Kind::RandomBinary
        | Kind::InvalidJson
        | Kind::UnknownControl
        | Kind::AbsurdValues => {
            if o.problem.is_some() || o.closed_by_server {
                fail("connection lost")
            } else if o.sent == 0 || o.errors != o.sent {
                fail("not one error reply per message")
            } else {
                Ok(())
            }
        }
        Kind::Oversized if o.errors != 1 || !o.closed_by_server => {
            fail("100 kB not refused with an error, or 2 MB not refused by closing")
        }
        Kind::RawResetMidFrame if !o.mid_frame => fail("never inside a frame"),
        Kind::RawCloseMidFrame if !o.mid_frame || !o.closed_by_server => {
            fail("never inside a frame, or the server kept the half-closed connection")
        }
        Kind::RawProtocolAbuse if !o.closed_by_server => fail("protocol violation tolerated"),
        _ => Ok(()),
    }
}

fn soak_seconds() -> f64 {
    match std::env::var(SECONDS_ENV) {
        Ok(s) => s
            .parse()
            .ok()
            .filter(|&s: &f64| s.is_finite() && s > 0.0)
            .unwrap_or_else(|| panic!("{SECONDS_ENV}={s:?}: give a number of seconds")),
        Err(_) => DEFAULT_SOAK_SECONDS,
    }
}

#[test]
fn soak() {
    let soak = Duration::from_secs_f64(soak_seconds());
    let alone = Duration::from_secs_f64((soak.as_secs_f64() / 4.0).clamp(3.0, 10.0));
    let dir = std::env::temp_dir().join(format!("droplet-view-soak-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let scene = dir.join("ball.toml");
    std::fs::write(&scene, SCENE).unwrap();
    let mut server = ServerProcess::spawn(&scene, &dir.join("server.log"));
    eprintln!(
        "soak: {:.0} s; the server's log is {} (kept if the test fails)",
        soak.as_secs_f64(),
        server.log.display()
    );
    let addr = server.addr;
    let url = format!("ws://{addr}/ws");

    // Phase 1: the good client alone.
    let stop = Arc::new(AtomicBool::new(false));
    let good = Arc::new(Mutex::new(GoodLog::default()));
    let good_thread = good_client(url.clone(), stop.clone(), good.clone());
    let warm = Instant::now() + Duration::from_secs(30);
    while good.lock().unwrap().arrivals.len() < 30 {
        let g = good.lock().unwrap();
        assert!(g.failure.is_none(), "good client: {:?}", g.failure);
        drop(g);
        assert!(Instant::now() < warm, "the good client gets no frames");
        std::thread::sleep(Duration::from_millis(20));
    }
    let alone_start = Instant::now();
    std::thread::sleep(alone);
    let alone_end = Instant::now();
    let (rss_start, _) = server.memory();

    // Phase 2: the soak, in waves; the server's memory is sampled meanwhile.
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    let peak_sampled = Arc::new(Mutex::new(rss_start));
    let sampling = Arc::new(AtomicBool::new(true));
    let sampler = {
        let (peak, sampling) = (peak_sampled.clone(), sampling.clone());
        let status = format!("/proc/{}/status", server.child.id());
        std::thread::spawn(move || {
            while sampling.load(Ordering::Relaxed) {
                if let Some(kib) = std::fs::read_to_string(&status).ok().and_then(|s| {
                    s.lines()
                        .find_map(|l| l.strip_prefix("VmRSS:"))
                        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<f64>().ok())
                }) {
                    let mut p = peak.lock().unwrap();
                    *p = p.max(kib / 1024.0);
                }
                std::thread::sleep(Duration::from_millis(100));
            }
        })
    };
    let soak_start = Instant::now();
    let wave_length = soak / WAVES as u32;
    let mut outcomes: Vec<(Kind, usize, Outcome)> = Vec::new();
    rt.block_on(async {
        for wave in 0..WAVES {
            // From the wave's own start: a wave that overran (its clients wait for their
            // replies after the deadline) must not shorten the next.
            let deadline = Instant::now() + wave_length;
            let clients: Vec<_> = KINDS
                .iter()
                .map(|&kind| {
                    tokio::spawn(
                        async move { (kind, soak_client(kind, wave, addr, deadline).await) },
                    )
                })
                .collect();
            for c in clients {
                let (kind, outcome) =
                    tokio::time::timeout(wave_length + Duration::from_secs(30), c)
                        .await
                        .expect("a soak client hung")
                        .expect("a soak client panicked");
                outcomes.push((kind, wave, outcome));
            }
        }
    });
    let soak_end = Instant::now();
    sampling.store(false, Ordering::Relaxed);
    sampler.join().unwrap();
    assert!(server.alive(), "the server process died during the soak");

    // The soak clients are gone: the server's count must come back to the good client
    // alone (a connection that stays open after its peer is gone is a leak).
    let settle = Instant::now();
    loop {
        if let Some(why) = &good.lock().unwrap().failure {
            panic!("good client: {why}");
        }
        let (open, _) = server.open_connections();
        if open == Some(1) && settle.elapsed() >= Duration::from_secs(2) {
            break;
        }
        assert!(
            settle.elapsed() < Duration::from_secs(20),
            "20 s after the soak the server still counts {open:?} open connections, \
             not 1 (the good client); connected and not gone: clients {:?}",
            server.still_open()
        );
        std::thread::sleep(Duration::from_millis(100));
    }
    let settled_after = settle.elapsed();
    let (rss_end, rss_hwm) = server.memory();
    let (_, connections) = server.open_connections();

    // The good client after the soak.
    let after_start = Instant::now();
    std::thread::sleep(Duration::from_secs(2));
    let after_end = Instant::now();

    // A new client gets the scene list first.
    rt.block_on(async {
        let (mut ws, _) = tokio::time::timeout(
            Duration::from_secs(10),
            tokio_tungstenite::connect_async(url.as_str()),
        )
        .await
        .expect("a new client cannot connect after the soak (timeout)")
        .expect("a new client cannot connect after the soak");
        let first = tokio::time::timeout(Duration::from_secs(10), ws.next())
            .await
            .expect("no message for the new client")
            .expect("stream ended")
            .expect("receive error");
        let Message::Text(t) = first else {
            panic!("the first message is not the scene list: {first:?}")
        };
        let v: Value = serde_json::from_str(&t).unwrap();
        assert_eq!(v["type"], "scenes", "{v}");
        assert!(
            v["scenes"]
                .as_array()
                .unwrap()
                .iter()
                .any(|s| s["name"] == "ball"),
            "{v}"
        );
        let _ = ws.close(None).await;
    });
    stop.store(true, Ordering::Relaxed);
    good_thread.join().unwrap();
    assert!(server.alive(), "the server process died after the soak");
    let log = server.log_text();
    let status = server.stop();

    // The figures.
    let g = good.lock().unwrap();
    let rate_alone = g.rate(alone_start, alone_end);
    let rate_soak = g.rate(soak_start, soak_end);
    let rate_after = g.rate(after_start, after_end);
    let gap = g.max_gap(soak_start, soak_end);
    let peak = peak_sampled.lock().unwrap().max(rss_end);
    let soaked = outcomes.iter().filter(|(_, _, o)| o.connected).count();
    eprintln!(
        "soak: {soaked}/{} misbehaving clients connected and dropped over {:.1} s ({WAVES} \
         waves of {}); the server logged {connections} WebSocket connections",
        outcomes.len(),
        (soak_end - soak_start).as_secs_f64(),
        KINDS.len(),
    );
    for kind in KINDS {
        let of_kind: Vec<_> = outcomes.iter().filter(|(k, _, _)| *k == kind).collect();
        let sum = |f: fn(&Outcome) -> usize| of_kind.iter().map(|(_, _, o)| f(o)).sum::<usize>();
        eprintln!(
            "soak:   {kind:?}: {} clients, {} sent, {} errors back, {} read, {} closed by \
             the server, {} stopped mid-frame",
            of_kind.len(),
            sum(|o| o.sent),
            sum(|o| o.errors),
            sum(|o| o.read),
            sum(|o| usize::from(o.closed_by_server)),
            sum(|o| usize::from(o.mid_frame)),
        );
    }
    eprintln!(
        "soak: good client: {rate_alone:.1} frames/s alone ({:.1} s), {rate_soak:.1} under \
         soak ({:.2}x; bound {RATE_FACTOR}x), {rate_after:.1} after; longest gap under soak \
         {:.0} ms (bound {} ms); {} frames in all, {} particles, build generations {:?}",
        alone.as_secs_f64(),
        rate_soak / rate_alone,
        gap.as_secs_f64() * 1e3,
        MAX_FRAME_GAP.as_millis(),
        g.arrivals.len(),
        g.particles.unwrap_or(0),
        g.generations,
    );
    eprintln!(
        "soak: server RSS: {rss_start:.1} MiB at the start, {peak:.1} MiB peak sampled \
         ({rss_hwm:.1} MiB VmHWM), {rss_end:.1} MiB at the end ({:+.1} MiB; bound +{RSS_BOUND_MIB} \
         MiB), settled {:.1} s after the soak",
        rss_end - rss_start,
        settled_after.as_secs_f64(),
    );

    // How the server saw the connections end.
    let mut endings = std::collections::BTreeMap::<String, usize>::new();
    for line in log.lines() {
        if let Some((_, why)) = line.split_once(" gone: ") {
            let why = why.rsplit_once(" (").map_or(why, |(w, _)| w);
            *endings.entry(why.chars().take(80).collect()).or_default() += 1;
        }
    }
    for (why, n) in &endings {
        eprintln!("soak:   server: {n} x \"{why}\"");
    }

    // The assertions.
    assert!(g.failure.is_none(), "good client: {:?}", g.failure);
    assert_eq!(
        g.generations.len(),
        1,
        "the simulation was rebuilt during the soak: generations {:?}",
        g.generations
    );
    let problems: Vec<String> = outcomes
        .iter()
        .filter_map(|(kind, wave, o)| {
            check(*kind, o)
                .err()
                .map(|e| format!("wave {wave} {kind:?}: {e}"))
        })
        .collect();
    assert!(
        problems.is_empty(),
        "soak clients:\n{}",
        problems.join("\n")
    );
    assert!(
        rate_soak >= RATE_FACTOR * rate_alone,
        "the good client got {rate_soak:.1} frames/s under soak, below {RATE_FACTOR} x \
         {rate_alone:.1} alone"
    );
    assert!(
        rate_after >= RATE_FACTOR * rate_alone,
        "the good client got {rate_after:.1} frames/s after the soak, below {RATE_FACTOR} x \
         {rate_alone:.1} alone"
    );
    assert!(
        gap <= MAX_FRAME_GAP,
        "the good client waited {gap:?} for a frame during the soak"
    );
    assert!(
        rss_end <= rss_start + RSS_BOUND_MIB,
        "server RSS grew from {rss_start:.1} MiB to {rss_end:.1} MiB, more than \
         {RSS_BOUND_MIB} MiB"
    );
    assert_eq!(
        connections,
        outcomes.len() + 1,
        "WebSocket connections the server logged, for {} soak clients and the good one",
        outcomes.len()
    );
    assert!(
        !log.contains("panicked"),
        "the server logged a panic:\n{}",
        log.lines()
            .filter(|l| l.contains("panicked"))
            .collect::<Vec<_>>()
            .join("\n")
    );
    assert!(status.success(), "the server process exited with {status}");
    let _ = std::fs::remove_dir_all(&dir);
}
