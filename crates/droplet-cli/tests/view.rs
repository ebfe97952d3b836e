//! `droplet view` as a user runs it: a copy of the binary, alone in an empty directory,
//! serves the page built into it and streams the simulation; `--open` without a browser
//! only says so.
//!
//! The page is embedded when droplet is compiled after `npm --prefix viewer run build`
//! (scripts/test.sh builds it first and sets DROPLET_REQUIRE_PAGE=1). A droplet built on a
//! fresh checkout holds no page; these tests then check the page that says how to build
//! it, unless DROPLET_REQUIRE_PAGE=1 makes that a failure.

use std::io::{BufRead, BufReader, Read, Write};
use std::net::SocketAddr;
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

const SCENE: &str = "version = 1\n[simulation]\nparticle_spacing = 0.05\ntime_step = 5e-4\n\
[[fluid]]\nshape = \"box\"\nmin = [-0.3, -0.3, -0.3]\nmax = [0.0, 0.0, 0.0]\n";

/// Held while a test copies the binary or starts a process: a child forked while another
/// test still has its copy open for writing would make that copy's exec fail ("text file
/// busy").
static SPAWN: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// A `droplet view` process, killed when dropped.
struct Viewer {
    child: Child,
    addr: SocketAddr,
    stderr: std::sync::mpsc::Receiver<String>,
}

impl Drop for Viewer {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

impl Viewer {
    /// Starts `binary view SCENE --port 0 --threads 1 EXTRA` in `cwd` with `path` as PATH,
    /// and waits for the URL it prints.
    fn start(binary: &Path, cwd: &Path, scene: &Path, extra: &[&str], path: &str) -> Viewer {
        let guard = SPAWN.lock().unwrap_or_else(|e| e.into_inner());
        let mut child = Command::new(binary)
            .args([
                "view",
                scene.to_str().unwrap(),
                "--port",
                "0",
                "--threads",
                "1",
            ])
            .args(extra)
            .current_dir(cwd)
            .env("PATH", path)
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        drop(guard);
        let stdout = child.stdout.take().unwrap();
        let stderr = child.stderr.take().unwrap();
        let (tx, rx) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stderr).lines().map_while(Result::ok) {
                let _ = tx.send(line);
            }
        });
        let mut line = String::new();
        BufReader::new(stdout).read_line(&mut line).unwrap();
        let url = line
            .trim()
            .strip_prefix("droplet view: http://")
            .unwrap_or_else(|| panic!("no URL on stdout: {line:?}"))
            .trim_end_matches('/');
        Viewer {
            addr: url.parse().unwrap(),
            child,
            stderr: rx,
        }
    }

    /// Waits for a log line containing `text`.
    fn wait_log(&self, text: &str) -> String {
        let deadline = Instant::now() + Duration::from_secs(20);
        while let Some(left) = deadline.checked_duration_since(Instant::now()) {
            match self.stderr.recv_timeout(left) {
                Ok(line) if line.contains(text) => return line,
                Ok(_) => {}
                Err(_) => break,
            }
        }
        panic!("no log line with {text:?}");
    }
}

/// `GET path`: the status code, the headers (lower case) and the body.
fn get(addr: SocketAddr, path: &str) -> (u16, String, Vec<u8>) {
    let mut tcp = std::net::TcpStream::connect(addr).unwrap();
    write!(
        tcp,
        "GET {path} HTTP/1.1\r\nHost: localhost\r\nConnection: close\r\n\r\n"
    )
    .unwrap();
    let mut response = Vec::new();
    tcp.read_to_end(&mut response).unwrap();
    let split = response
        .windows(4)
        .position(|w| w == b"\r\n\r\n")
        .expect("a header");
    let head = String::from_utf8_lossy(&response[..split]).to_lowercase();
    let status = head.split_whitespace().nth(1).unwrap().parse().unwrap();
    (status, head, response[split + 4..].to_vec())
}

/// The body as text, undoing chunked transfer encoding if the server used it.
fn text(head: &str, body: &[u8]) -> String {
    if !head.contains("transfer-encoding: chunked") {
        return String::from_utf8_lossy(body).into_owned();
    }
    let (mut out, mut rest) = (Vec::new(), body);
    loop {
        let end = rest.windows(2).position(|w| w == b"\r\n").unwrap();
        let size = usize::from_str_radix(std::str::from_utf8(&rest[..end]).unwrap().trim(), 16);
        let size = size.unwrap();
        if size == 0 {
            return String::from_utf8_lossy(&out).into_owned();
        }
        out.extend_from_slice(&rest[end + 2..end + 2 + size]);
        rest = &rest[end + 4 + size..];
    }
}

/// The page must be there when the test suite asks for it.
fn page_required() -> bool {
    std::env::var("DROPLET_REQUIRE_PAGE").is_ok_and(|v| v == "1")
}

/// A copy of droplet alone in an empty directory, and a scene file elsewhere.
fn copied_binary() -> (tempfile::TempDir, std::path::PathBuf, std::path::PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    let alone = dir.path().join("empty");
    std::fs::create_dir(&alone).unwrap();
    let binary = alone.join("droplet");
    let guard = SPAWN.lock().unwrap_or_else(|e| e.into_inner());
    std::fs::copy(env!("CARGO_BIN_EXE_droplet"), &binary).unwrap();
    drop(guard);
    let scene = dir.path().join("small.toml");
    std::fs::write(&scene, SCENE).unwrap();
    (dir, binary, scene)
}

#[test]
fn a_copied_binary_serves_the_page_and_the_stream_from_an_empty_directory() {
    let (dir, binary, scene) = copied_binary();
    let cwd = binary.parent().unwrap();
    let viewer = Viewer::start(&binary, cwd, &scene, &[], &std::env::var("PATH").unwrap());

    let (status, head, body) = get(viewer.addr, "/");
    let page = text(&head, &body);
    if status == 503 && !page_required() {
        // Built before the page: the explanation, and the stream below still works.
        assert!(page.contains("built before the viewer page"), "{page}");
        assert!(page.contains("npm --prefix viewer ci &amp;&amp; npm --prefix viewer run build"));
        eprintln!("note: this droplet holds no viewer page (built before viewer/dist)");
    } else {
        assert_eq!(status, 200, "{head}\n{page}");
        assert!(head.contains("content-type: text/html"), "{head}");
        assert!(page.contains("<title>droplet view</title>"), "{page}");
        // The script Vite wrote into the page, by its hashed name.
        let script = page
            .split("src=\"")
            .skip(1)
            .map(|s| &s[..s.find('"').unwrap()])
            .find(|s| s.ends_with(".js"))
            .unwrap_or_else(|| panic!("no script in {page}"));
        let (status, head, js) = get(
            viewer.addr,
            &format!("/{}", script.trim_start_matches("./")),
        );
        assert_eq!(status, 200, "{script}: {head}");
        assert!(head.contains("javascript"), "{head}");
        assert!(js.len() > 10_000, "{} bytes of script", js.len());
        let (status, _, _) = get(viewer.addr, "/assets/no-such-file.js");
        assert_eq!(status, 404);
    }

    // The stream: the scene list, then binary frames of the scene's particles.
    let tcp = std::net::TcpStream::connect(viewer.addr).unwrap();
    tcp.set_read_timeout(Some(Duration::from_secs(20))).unwrap();
    let url = format!("ws://{}/ws", viewer.addr);
    let (mut ws, _) = tungstenite::client(url.as_str(), tcp).unwrap();
    let first = ws.read().unwrap();
    assert!(
        first.is_text() && first.to_text().unwrap().contains("\"scenes\""),
        "{first:?}"
    );
    let frame = loop {
        match ws.read().unwrap() {
            tungstenite::Message::Binary(bytes) => break bytes,
            _ => continue,
        }
    };
    let frame = droplet_view::format::decode_frame(&frame).unwrap();
    assert_eq!(frame.positions.len(), 216, "a 0.3 m cube at 5 cm spacing");
    let names: Vec<_> = std::fs::read_dir(cwd).unwrap().collect();
    assert_eq!(names.len(), 1, "the binary wrote nothing beside itself");
    drop(viewer);
    drop(dir);
}

#[test]
fn view_open_without_a_browser_prints_the_url_and_serves() {
    let (_dir, binary, scene) = copied_binary();
    let cwd = binary.parent().unwrap();
    // An empty PATH: no xdg-open (or any other opener) to start.
    let nothing = cwd.join("no-programs");
    std::fs::create_dir(&nothing).unwrap();
    let viewer = Viewer::start(&binary, cwd, &scene, &["--open"], nothing.to_str().unwrap());
    let line = viewer.wait_log("browser");
    assert!(line.contains("could not open a browser"), "{line}");
    assert!(line.contains(&format!("http://{}/", viewer.addr)), "{line}");
    let (status, _, _) = get(viewer.addr, "/");
    assert!(
        status == 200 || (status == 503 && !page_required()),
        "{status}"
    );
    assert!(viewer_is_running(viewer));
}

fn viewer_is_running(mut viewer: Viewer) -> bool {
    viewer.child.try_wait().unwrap().is_none()
}
