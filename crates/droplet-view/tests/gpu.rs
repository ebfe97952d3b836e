//! `droplet view --backend gpu` end to end with a Rust WebSocket client. A test binary of
//! its own: lavapipe (the CPU Vulkan driver of the tests) takes a core while it runs, and
//! in server.rs's binary it ran beside the pacing test, which then measured half its pace.

use droplet_view::format::decode_frame;
use droplet_view::{ViewOptions, start};
use futures_util::StreamExt;
use serde_json::Value;
use std::time::{Duration, Instant};
use tokio_tungstenite::tungstenite::Message;

mod common;
use common::SCENE;

type Ws =
    tokio_tungstenite::WebSocketStream<tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>>;

/// The next JSON message that `pred` accepts, or (`binary`) the next binary frame.
async fn next(
    ws: &mut Ws,
    what: &str,
    binary: bool,
    mut pred: impl FnMut(&Value) -> bool,
) -> Message {
    let deadline = Instant::now() + Duration::from_secs(60);
    loop {
        let left = deadline.saturating_duration_since(Instant::now());
        let msg = tokio::time::timeout(left, ws.next())
            .await
            .unwrap_or_else(|_| panic!("timed out waiting for {what}"))
            .expect("stream ended")
            .expect("receive error");
        match &msg {
            Message::Text(t) if !binary && pred(&serde_json::from_str(t).unwrap()) => return msg,
            Message::Binary(_) if binary => return msg,
            _ => {}
        }
    }
}

async fn wait_json(ws: &mut Ws, what: &str, pred: impl FnMut(&Value) -> bool) -> Value {
    match next(ws, what, false, pred).await {
        Message::Text(t) => serde_json::from_str(&t).unwrap(),
        _ => unreachable!(),
    }
}

async fn wait_binary(ws: &mut Ws) -> Vec<u8> {
    match next(ws, "a frame", true, |_| false).await {
        Message::Binary(b) => b.to_vec(),
        _ => unreachable!(),
    }
}

/// `droplet view --backend gpu`: frames of the GPU backend reach the client, one position
/// per particle, moving (it skips without a GPU adapter unless
/// DROPLET_REQUIRE_GPU_ADAPTER=1, as scripts/test.sh sets).
#[test]
fn the_gpu_backend_streams_frames() {
    let dir = std::env::temp_dir().join(format!("droplet-view-test-{}-gpu", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("ball.toml");
    // The test ball without its obstacle (the GPU backend has none yet).
    let scene = SCENE.split("[[obstacle]]").next().unwrap().to_string()
        + "[[fluid]]\nshape = \"sphere\"\ncenter = [0.0, 0.2, 0.0]\nradius = 0.1\n";
    std::fs::write(&path, scene).unwrap();
    let server = match start(ViewOptions {
        scene: Some(path),
        threads: 1,
        backend: droplet::BackendKind::Gpu,
        assets: Some(std::env::temp_dir().join("droplet-view-no-assets")),
        speed: None,
        ..Default::default()
    }) {
        Ok(s) => s,
        Err(e) if format!("{e:#}").contains("no GPU adapter") => {
            assert_ne!(
                std::env::var("DROPLET_REQUIRE_GPU_ADAPTER").as_deref(),
                Ok("1"),
                "DROPLET_REQUIRE_GPU_ADAPTER=1 but: {e:#}"
            );
            eprintln!("skipped: {e:#}");
            return;
        }
        Err(e) => panic!("{e:#}"),
    };
    let url = format!("ws://{}/ws", server.addr());
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    rt.block_on(async {
        let (mut tcp, _) = tokio_tungstenite::connect_async(url.as_str())
            .await
            .unwrap();
        let state = wait_json(&mut tcp, "state", |v| v["type"] == "state").await;
        let n = state["particles"].as_u64().unwrap() as usize;
        assert!(n > 100, "{state}");
        let first = decode_frame(&wait_binary(&mut tcp).await).unwrap();
        assert_eq!(first.positions.len(), n);
        // The ball falls: a later frame has a lower lowest point.
        let lowest = |p: &[[f32; 3]]| p.iter().map(|x| x[1]).fold(f32::INFINITY, f32::min);
        let deadline = Instant::now() + Duration::from_secs(60);
        loop {
            let f = decode_frame(&wait_binary(&mut tcp).await).unwrap();
            assert_eq!(f.positions.len(), n);
            if lowest(&f.positions) < lowest(&first.positions) - 1e-3 {
                break;
            }
            assert!(
                Instant::now() < deadline,
                "the ball did not fall on the GPU"
            );
        }
    });
    drop(server);
}
