//! End-to-end tests of the server with a Rust WebSocket client (no browser).

use droplet_view::format::decode_frame;
use droplet_view::{ViewOptions, start};
use futures_util::{SinkExt, StreamExt};
use serde_json::Value;
use std::time::{Duration, Instant};
use tokio_tungstenite::tungstenite::Message;

mod common;
use common::SCENE;

fn scene_file(tag: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("droplet-view-test-{}-{tag}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("ball.toml");
    std::fs::write(&path, SCENE).unwrap();
    path
}

/// A server on the test scene (one thread, no page assets, the given pace), its
/// WebSocket URL and a runtime for the client.
fn test_server(
    tag: &str,
    speed: Option<f64>,
) -> (droplet_view::RunningServer, String, tokio::runtime::Runtime) {
    let server = start(ViewOptions {
        scene: Some(scene_file(tag)),
        threads: 1,
        assets: Some(std::env::temp_dir().join("droplet-view-no-assets")),
        speed,
        ..Default::default()
    })
    .unwrap();
    let url = format!("ws://{}/ws", server.addr());
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    (server, url, rt)
}

type Ws =
    tokio_tungstenite::WebSocketStream<tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>>;

/// Reads messages until `pred` accepts a JSON one (binary frames are skipped).
async fn wait_json(ws: &mut Ws, what: &str, pred: impl FnMut(&Value) -> bool) -> Value {
    wait_json_keeping_frames(ws, what, pred, &mut Vec::new()).await
}

/// Like [`wait_json`], but binary frames that arrive meanwhile are pushed onto `frames`:
/// the server may send a frame before the reply that caused it, and a paused simulation
/// publishes that frame only once.
async fn wait_json_keeping_frames(
    ws: &mut Ws,
    what: &str,
    mut pred: impl FnMut(&Value) -> bool,
    frames: &mut Vec<Vec<u8>>,
) -> Value {
    let deadline = Instant::now() + Duration::from_secs(20);
    loop {
        let left = deadline.saturating_duration_since(Instant::now());
        let msg = tokio::time::timeout(left, ws.next())
            .await
            .unwrap_or_else(|_| panic!("timed out waiting for {what}"))
            .expect("stream ended")
            .expect("receive error");
        match msg {
            Message::Text(t) => {
                let v: Value = serde_json::from_str(&t).unwrap();
                if pred(&v) {
                    return v;
                }
            }
            Message::Binary(b) => frames.push(b.to_vec()),
            _ => {}
        }
    }
}

async fn wait_binary(ws: &mut Ws) -> Vec<u8> {
    let deadline = Instant::now() + Duration::from_secs(20);
    loop {
        let left = deadline.saturating_duration_since(Instant::now());
        let msg = tokio::time::timeout(left, ws.next())
            .await
            .expect("timed out waiting for a frame")
            .unwrap()
            .unwrap();
        if let Message::Binary(b) = msg {
            return b.to_vec();
        }
    }
}

fn http_get(addr: std::net::SocketAddr, path: &str) -> String {
    use std::io::{Read, Write};
    let mut tcp = std::net::TcpStream::connect(addr).unwrap();
    write!(
        tcp,
        "GET {path} HTTP/1.1\r\nHost: localhost\r\nConnection: close\r\n\r\n"
    )
    .unwrap();
    let mut body = String::new();
    tcp.read_to_string(&mut body).unwrap();
    body
}

async fn send(ws: &mut Ws, text: &str) {
    ws.send(Message::Text(text.into())).await.unwrap();
}

/// Switches the surface tension method and checks the acknowledged state reports it.
async fn set_method(ws: &mut Ws, method: &str) {
    let control = format!(r#"{{"type":"params","surface_tension_method":"{method}"}}"#);
    send(ws, &control).await;
    let ack = wait_json(ws, "method ack", |v| {
        v["type"] == "ack" && v["control"] == "params"
    })
    .await;
    assert_eq!(
        ack["state"]["params"]["surface_tension_method"], method,
        "{ack}"
    );
}

#[test]
fn streams_frames_and_applies_controls() {
    let (server, url, rt) = test_server("a", None);
    rt.block_on(async {
        let (mut tcp, _) = tokio_tungstenite::connect_async(url.as_str())
            .await
            .unwrap();
        let scenes = wait_json(&mut tcp, "scene list", |v| v["type"] == "scenes").await;
        assert!(
            scenes["scenes"]
                .as_array()
                .unwrap()
                .iter()
                .any(|s| s["name"] == "ball"),
            "{scenes}"
        );
        let geometry = wait_json(&mut tcp, "geometry", |v| v["type"] == "geometry").await;
        assert_eq!(geometry["walls"], "planes", "{geometry}");
        let solids = geometry["solids"].as_array().unwrap();
        assert_eq!(solids.len(), 1, "{geometry}");
        assert_eq!(solids[0]["shape"], "sphere");
        assert!((solids[0]["radius"].as_f64().unwrap() - 0.05).abs() < 1e-6);
        let state = wait_json(&mut tcp, "state", |v| v["type"] == "state").await;
        let n = state["particles"].as_u64().unwrap() as usize;
        assert!(n > 100, "{state}");
        let frame = decode_frame(&wait_binary(&mut tcp).await).unwrap();
        assert_eq!(frame.positions.len(), n);

        // Bad input: errors come back, the connection and the stream survive.
        for bad in [
            "not json".to_string(),
            r#"{"type":"explode"}"#.to_string(),
            r#"{"type":"params","stiffness":-1}"#.to_string(),
            format!(r#"{{"type":"pause","pad":"{}"}}"#, "x".repeat(70_000)),
        ] {
            send(&mut tcp, &bad).await;
            let e = wait_json(&mut tcp, "error", |v| v["type"] == "error").await;
            assert!(e["message"].as_str().unwrap().len() > 5, "{e}");
        }
        tcp.send(Message::Binary(vec![1, 2, 3].into()))
            .await
            .unwrap();
        wait_json(&mut tcp, "binary rejected", |v| v["type"] == "error").await;
        wait_binary(&mut tcp).await;

        // Gravity off, seen in the acknowledgement and the state.
        send(&mut tcp, r#"{"type":"gravity","mode":"off"}"#).await;
        let ack = wait_json(&mut tcp, "gravity ack", |v| v["type"] == "ack").await;
        assert_eq!(ack["state"]["gravity"]["mode"], "off", "{ack}");
        assert_eq!(
            ack["state"]["gravity"]["vector"],
            serde_json::json!([0.0, 0.0, 0.0])
        );

        // Pause, step, colour, compact encoding.
        send(&mut tcp, r#"{"type":"pause"}"#).await;
        let ack = wait_json(&mut tcp, "pause ack", |v| v["type"] == "ack").await;
        let step = ack["state"]["step"].as_u64().unwrap();
        send(&mut tcp, r#"{"type":"color","by":"speed"}"#).await;
        send(&mut tcp, r#"{"type":"encoding","compact":true}"#).await;
        send(&mut tcp, r#"{"type":"step"}"#).await;
        let mut early = Vec::new();
        let ack = wait_json_keeping_frames(
            &mut tcp,
            "step ack",
            |v| v["type"] == "ack" && v["control"] == "step",
            &mut early,
        )
        .await;
        assert_eq!(ack["state"]["step"].as_u64().unwrap(), step + 1, "{ack}");
        let wanted = |f: &droplet_view::format::DecodedFrame| {
            f.info.step == step + 1 && f.attribute.is_some() && f.flags != 0
        };
        let mut frame = early
            .iter()
            .map(|b| decode_frame(b).unwrap())
            .find(|f| wanted(f));
        while frame.is_none() {
            let f = decode_frame(&wait_binary(&mut tcp).await).unwrap();
            frame = wanted(&f).then_some(f);
        }
        let frame = frame.unwrap();
        assert_eq!(frame.positions.len(), n);

        // Surface tension method switched live: acknowledged, in the state, and the
        // simulation keeps stepping with it (surface flags now from the classifier).
        set_method(&mut tcp, "zorilla2020").await;
        send(&mut tcp, r#"{"type":"step"}"#).await;
        let ack = wait_json(&mut tcp, "step ack", |v| {
            v["type"] == "ack" && v["control"] == "step"
        })
        .await;
        assert_eq!(ack["state"]["step"].as_u64().unwrap(), step + 2, "{ack}");
        set_method(&mut tcp, "color_field").await;

        // Box rotation.
        send(
            &mut tcp,
            r#"{"type":"box_rotation","quaternion":[0,0,0.3826834,0.9238795]}"#,
        )
        .await;
        let ack = wait_json(&mut tcp, "rotation ack", |v| v["type"] == "ack").await;
        let q = ack["state"]["box"]["quaternion"].as_array().unwrap();
        assert!((q[2].as_f64().unwrap() - 0.3826834).abs() < 1e-5, "{ack}");

        // Spacing rebuild and reset.
        send(&mut tcp, r#"{"type":"spacing","particle_spacing":0.03}"#).await;
        let ack = wait_json(&mut tcp, "spacing ack", |v| v["type"] == "ack").await;
        let fewer = ack["state"]["particles"].as_u64().unwrap() as usize;
        assert!(fewer < n / 2, "{ack}");
        send(&mut tcp, r#"{"type":"spacing","particle_spacing":0.0001}"#).await;
        let e = wait_json(&mut tcp, "spacing error", |v| v["type"] == "error").await;
        assert!(e["message"].as_str().unwrap().contains("limit"), "{e}");
        send(&mut tcp, r#"{"type":"resume"}"#).await;
        send(&mut tcp, r#"{"type":"reset"}"#).await;
        let ack = wait_json(&mut tcp, "reset ack", |v| {
            v["type"] == "ack" && v["control"] == "reset"
        })
        .await;
        assert!(ack["state"]["step"].as_u64().unwrap() <= 1, "{ack}");
        assert_eq!(ack["state"]["gravity"]["mode"], "fixed");

        // A blow-up is reported to every client and the scene restarts.
        let generation = ack["state"]["generation"].as_u64().unwrap();
        send(
            &mut tcp,
            r#"{"type":"params","stiffness":1e8,"time_step":0.01}"#,
        )
        .await;
        let ev = wait_json(&mut tcp, "blow-up event", |v| {
            v["type"] == "event" && v["event"] == "blow_up"
        })
        .await;
        assert!(ev["message"].as_str().unwrap().contains("blew up"), "{ev}");
        let st = wait_json(&mut tcp, "state after the blow-up", |v| {
            v["type"] == "state" && v["generation"].as_u64() > Some(generation)
        })
        .await;
        assert_eq!(
            st["params"]["stiffness"], 1000.0,
            "the scene's parameters are back: {st}"
        );
        assert!(st["last_error"].as_str().is_some(), "{st}");

        // Unknown scene.
        send(&mut tcp, r#"{"type":"scene","name":"../../etc/passwd"}"#).await;
        wait_json(&mut tcp, "scene error", |v| v["type"] == "error").await;

        // A second client while the first one is connected; then the first one drops.
        let (mut second, _) = tokio_tungstenite::connect_async(url.as_str())
            .await
            .unwrap();
        wait_binary(&mut second).await;
        drop(tcp);
        let s1 = wait_json(&mut second, "state", |v| v["type"] == "state").await;
        let s2 = wait_json(&mut second, "later state", |v| {
            v["type"] == "state" && v["step"].as_u64() > s1["step"].as_u64()
        })
        .await;
        assert!(s2["steps_per_second"].as_f64().unwrap() >= 0.0);
    });
    let body = http_get(server.addr(), "/");
    assert!(body.starts_with("HTTP/1.1 503"), "{body}");
    assert!(
        body.contains("npm --prefix viewer ci &amp;&amp; npm --prefix viewer run build"),
        "{body}"
    );
    server.shutdown();
}

/// Simulated seconds per wall-clock second between the first state and the first one
/// received `wall` later (states are read as they arrive, so they are not stale).
async fn measured_rate(ws: &mut Ws, wall: Duration) -> f64 {
    let first = wait_json(ws, "state", |v| v["type"] == "state").await;
    let t0 = Instant::now();
    let last = wait_json(ws, "later state", |v| {
        v["type"] == "state" && t0.elapsed() >= wall
    })
    .await;
    (last["time"].as_f64().unwrap() - first["time"].as_f64().unwrap()) / t0.elapsed().as_secs_f64()
}

#[test]
fn the_speed_control_paces_the_simulation() {
    let (server, url, rt) = test_server("speed", Some(0.25));
    rt.block_on(async {
        let (mut ws, _) = tokio_tungstenite::connect_async(url.as_str())
            .await
            .unwrap();
        let state = wait_json(&mut ws, "state", |v| v["type"] == "state").await;
        assert_eq!(state["speed"], 0.25, "{state}");
        // ~500 particles step far faster than these paces need, so the measured rate is
        // the pace: never above it (10 % for the states' timing), and not far below.
        let rate = measured_rate(&mut ws, Duration::from_millis(1500)).await;
        assert!((0.15..=0.275).contains(&rate), "rate {rate} at speed 0.25");
        send(&mut ws, r#"{"type":"speed","speed":0.5}"#).await;
        let ack = wait_json(&mut ws, "speed ack", |v| {
            v["type"] == "ack" && v["control"] == "speed"
        })
        .await;
        assert_eq!(ack["state"]["speed"], 0.5, "{ack}");
        let rate = measured_rate(&mut ws, Duration::from_millis(1500)).await;
        assert!((0.3..=0.55).contains(&rate), "rate {rate} at speed 0.5");
        // Bad paces are refused with a message that says what is valid; a wrong type
        // is refused by the parser.
        for (bad, says) in [
            (r#"{"type":"speed","speed":-1}"#, "[0.001, 100]"),
            (r#"{"type":"speed","speed":0}"#, "[0.001, 100]"),
            (r#"{"type":"speed","speed":1e-300}"#, "[0.001, 100]"),
            (r#"{"type":"speed","speed":1000}"#, "[0.001, 100]"),
            (
                r#"{"type":"speed","speed":"fast"}"#,
                "invalid control message",
            ),
        ] {
            send(&mut ws, bad).await;
            let error = wait_json(&mut ws, "speed error", |v| v["type"] == "error").await;
            assert!(
                error["message"].as_str().unwrap().contains(says),
                "{bad}: {error}"
            );
        }
        send(&mut ws, r#"{"type":"speed","speed":null}"#).await;
        let ack = wait_json(&mut ws, "unpaced ack", |v| {
            v["type"] == "ack" && v["control"] == "speed"
        })
        .await;
        assert!(ack["state"]["speed"].is_null(), "{ack}");
    });
    server.shutdown();
}
