//! The HTTP side: the built page (embedded, or from a directory), the missing-page page
//! and the `/ws` WebSocket.

use crate::protocol::{Control, MAX_CONTROL_BYTES, error_json, parse_control};
use crate::sim::Command;
use axum::Router;
use axum::body::Bytes;
use axum::extract::State;
use axum::extract::ws::{Message, Utf8Bytes, WebSocket, WebSocketUpgrade};
use axum::http::StatusCode;
use axum::response::{Html, IntoResponse, Response};
use axum::routing::get;
use futures_util::stream::{SplitSink, SplitStream};
use futures_util::{SinkExt, StreamExt};
use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{SyncSender, TrySendError};
use std::time::Duration;
use tokio::sync::{broadcast, mpsc, watch};

/// Largest WebSocket message the transport accepts; bigger ones close the connection.
/// Messages between [`MAX_CONTROL_BYTES`] and this are answered with an error.
const TRANSPORT_LIMIT: usize = 1 << 20;
/// A client that cannot take a message within this time is disconnected.
const SEND_TIMEOUT: Duration = Duration::from_secs(10);

/// What every connection shares.
pub(crate) struct Shared {
    pub commands: SyncSender<Command>,
    pub frames: watch::Receiver<Option<Bytes>>,
    pub states: watch::Receiver<Utf8Bytes>,
    pub geometry: watch::Receiver<Utf8Bytes>,
    pub events: broadcast::Sender<Utf8Bytes>,
    pub scenes: Utf8Bytes,
    pub next_client: AtomicU64,
    /// Open connections. A mutex, not an atomic: the count changes and its log line is
    /// written under one lock, so the log's last "(n open)" is the current count (with an
    /// atomic, two clients leaving at once could log their counts out of order).
    pub clients: std::sync::Mutex<usize>,
}

impl Shared {
    /// Changes the open-connection count and logs the line `change` returns, both under
    /// the count's lock.
    fn count_clients(&self, change: impl FnOnce(&mut usize) -> String) {
        let mut n = self.clients.lock().unwrap_or_else(|e| e.into_inner());
        crate::log(&change(&mut n));
    }
}

/// The router: `/ws` plus the page, from `assets` when given, else the one built into
/// the binary (or an explanation when there is none).
pub(crate) fn router(shared: Arc<Shared>, assets: Option<&Path>) -> Router {
    let app = Router::new()
        .route("/ws", get(ws_handler))
        .with_state(shared);
    match assets {
        Some(dir) if dir.join("index.html").is_file() => {
            app.fallback_service(tower_http::services::ServeDir::new(dir))
        }
        Some(dir) => {
            crate::log(&format!(
                "the viewer page is not built ({} has no index.html); run \
                 `npm --prefix viewer ci && npm --prefix viewer run build`",
                dir.display()
            ));
            let why = format!(
                "No <code>index.html</code> in <code>{}</code>. From the repository root, run:",
                html_escape(&dir.display().to_string())
            );
            app.fallback(move || missing_page(why.clone(), "then reload this page."))
        }
        None if crate::page::is_embedded() => app.fallback(crate::page::serve),
        None => {
            crate::log(
                "this droplet was built before the viewer page: run `npm --prefix viewer ci && \
                 npm --prefix viewer run build`, then build droplet again (./scripts/view.sh does both)",
            );
            let why = "This <code>droplet</code> was built before the viewer page, so it holds \
                       none. From the repository root, build the page:"
                .to_string();
            let then = "then build droplet again (<code>cargo build --release</code>, or \
                        <code>./scripts/view.sh</code>, which does both) and restart it.";
            app.fallback(move || missing_page(why.clone(), then))
        }
    }
}

/// The page served when there is none to serve: `why`, the command that builds it, `then`.
async fn missing_page(why: String, then: &'static str) -> Response {
    let body = format!(
        "<!doctype html><meta charset=\"utf-8\"><title>droplet view: page not built</title>\
         <body style=\"font-family: sans-serif; max-width: 40em; margin: 3em auto\">\
         <h1>The viewer page is not built</h1>\
         <p>{why}</p>\
         <pre>npm --prefix viewer ci &amp;&amp; npm --prefix viewer run build</pre>\
         <p>{then} The WebSocket at <code>/ws</code> is running.</p></body>"
    );
    (StatusCode::SERVICE_UNAVAILABLE, Html(body)).into_response()
}

fn html_escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

async fn ws_handler(ws: WebSocketUpgrade, State(shared): State<Arc<Shared>>) -> Response {
    ws.max_message_size(TRANSPORT_LIMIT)
        .max_frame_size(TRANSPORT_LIMIT)
        .on_failed_upgrade(|e| crate::log(&format!("WebSocket upgrade failed: {e}")))
        .on_upgrade(move |socket| async move {
            let id = shared.next_client.fetch_add(1, Ordering::Relaxed) + 1;
            shared.count_clients(|n| {
                *n += 1;
                format!("client {id} connected ({n} open)")
            });
            let reason = client(socket, &shared, id).await;
            shared.count_clients(|n| {
                *n -= 1;
                format!("client {id} gone: {reason} ({n} open)")
            });
        })
}

/// Sends with a timeout; `Err` is the reason to drop the client.
async fn send(socket: &mut SplitSink<WebSocket, Message>, message: Message) -> Result<(), String> {
    match tokio::time::timeout(SEND_TIMEOUT, socket.send(message)).await {
        Ok(Ok(())) => Ok(()),
        Ok(Err(e)) => Err(format!("send failed: {e}")),
        Err(_) => Err(format!("send timed out after {SEND_TIMEOUT:?}")),
    }
}

/// One connection: forwards the latest frame and state (dropping the ones a slow client
/// missed), events and replies; passes controls to the simulation thread. Reading and
/// writing run side by side, so a control is applied while a large frame is still on its
/// way to a slow client (they used to wait behind it: ~7 s at 3 page frames/s). Returns
/// why it ended.
async fn client(socket: WebSocket, shared: &Shared, id: u64) -> String {
    let (mut sink, stream) = socket.split();
    let (reply_tx, reply_rx) = mpsc::channel::<Utf8Bytes>(32);
    if let Err(e) = send(&mut sink, Message::Text(shared.scenes.clone())).await {
        return e;
    }
    tokio::select! {
        reason = read_controls(stream, shared, id, &reply_tx) => reason,
        reason = write_updates(sink, shared, id, reply_rx) => reason,
    }
}

/// The reading half: controls to the simulation thread, immediate replies to the writer.
async fn read_controls(
    mut stream: SplitStream<WebSocket>,
    shared: &Shared,
    id: u64,
    reply_tx: &mpsc::Sender<Utf8Bytes>,
) -> String {
    loop {
        let reply = match stream.next().await {
            None => return "closed".into(),
            Some(Err(e)) => return format!("receive error: {e}"),
            Some(Ok(Message::Close(frame))) => {
                return match frame {
                    Some(f) => format!("closed ({} {})", f.code, f.reason),
                    None => "closed".into(),
                };
            }
            Some(Ok(Message::Text(text))) => match handle_text(shared, id, text.as_str(), reply_tx)
            {
                Some(reply) => reply,
                None => continue,
            },
            Some(Ok(Message::Binary(data))) => {
                crate::log(&format!(
                    "client {id}: binary message of {} bytes rejected",
                    data.len()
                ));
                error_json(None, "binary messages are not accepted; send JSON text").into()
            }
            Some(Ok(_)) => continue, // ping/pong: answered by the transport
        };
        if reply_tx.send(reply).await.is_err() {
            return "closed".into();
        }
    }
}

/// The writing half: the latest frame, state and geometry, events and replies.
async fn write_updates(
    mut sink: SplitSink<WebSocket, Message>,
    shared: &Shared,
    id: u64,
    mut reply_rx: mpsc::Receiver<Utf8Bytes>,
) -> String {
    let mut frames = shared.frames.clone();
    let mut states = shared.states.clone();
    let mut geometry = shared.geometry.clone();
    frames.mark_changed();
    states.mark_changed();
    geometry.mark_changed();
    let mut events = shared.events.subscribe();
    loop {
        let outgoing = tokio::select! {
            changed = frames.changed() => {
                if changed.is_err() {
                    return "server shutting down".into();
                }
                let frame = frames.borrow_and_update().clone();
                match frame {
                    Some(bytes) => Message::Binary(bytes),
                    None => continue,
                }
            }
            changed = states.changed() => {
                if changed.is_err() {
                    return "server shutting down".into();
                }
                Message::Text(states.borrow_and_update().clone())
            }
            changed = geometry.changed() => {
                if changed.is_err() {
                    return "server shutting down".into();
                }
                Message::Text(geometry.borrow_and_update().clone())
            }
            event = events.recv() => match event {
                Ok(text) => Message::Text(text),
                Err(broadcast::error::RecvError::Lagged(n)) => {
                    crate::log(&format!("client {id}: {n} events dropped (slow client)"));
                    continue;
                }
                Err(broadcast::error::RecvError::Closed) => return "server shutting down".into(),
            },
            Some(reply) = reply_rx.recv() => Message::Text(reply),
        };
        if let Err(e) = send(&mut sink, outgoing).await {
            return e;
        }
    }
}

/// Parses and forwards one control; returns an immediate reply, if any.
fn handle_text(
    shared: &Shared,
    id: u64,
    text: &str,
    reply: &mpsc::Sender<Utf8Bytes>,
) -> Option<Utf8Bytes> {
    if text.len() > MAX_CONTROL_BYTES {
        crate::log(&format!(
            "client {id}: oversized control message ({} bytes) rejected",
            text.len()
        ));
    }
    let control = match parse_control(text) {
        Ok(c) => c,
        Err(message) => {
            if text.len() <= MAX_CONTROL_BYTES {
                let shown: String = text.chars().take(120).collect();
                crate::log(&format!("client {id}: {message} (message: {shown:?})"));
            }
            return Some(error_json(None, message).into());
        }
    };
    if control == Control::ListScenes {
        return Some(shared.scenes.clone());
    }
    let name = control.name();
    match shared.commands.try_send(Command::Control {
        client: id,
        control,
        reply: reply.clone(),
    }) {
        Ok(()) => None,
        Err(TrySendError::Full(_)) => {
            crate::log(&format!("client {id}: {name} dropped, control queue full"));
            Some(error_json(Some(name), "the simulation is busy; control dropped").into())
        }
        Err(TrySendError::Disconnected(_)) => {
            Some(error_json(Some(name), "the simulation thread has stopped").into())
        }
    }
}
