//! The viewer page built into the binary: `viewer/dist` (the output of
//! `npm --prefix viewer run build`) as it was when the crate was compiled, so that a
//! copied `droplet` binary, `cargo install` and the Python package serve the page from
//! any directory. `build.rs` rebuilds the crate when the page is rebuilt; a crate built
//! before the page existed embeds nothing and serves a page that says how to build it.

use axum::http::{StatusCode, Uri, header};
use axum::response::{IntoResponse, Response};

/// The files of `viewer/dist` (none when it was not built).
#[derive(rust_embed::RustEmbed)]
#[folder = "../../viewer/dist"]
#[allow_missing = true]
struct BuiltPage;

/// True when the binary holds a built page (its `index.html`).
pub(crate) fn is_embedded() -> bool {
    BuiltPage::get("index.html").is_some()
}

/// The embedded file at the request's path (`/` and `DIR/` give their `index.html`),
/// or 404.
pub(crate) async fn serve(uri: Uri) -> Response {
    let path = uri.path().trim_start_matches('/');
    let path = if path.is_empty() || path.ends_with('/') {
        format!("{path}index.html")
    } else {
        path.to_string()
    };
    match BuiltPage::get(&path) {
        Some(file) => {
            // Vite names assets by content hash: they never change under one name.
            let cache = if path.starts_with("assets/") {
                "public, max-age=31536000, immutable"
            } else {
                "no-cache"
            };
            (
                [
                    (header::CONTENT_TYPE, file.metadata.mimetype().to_string()),
                    (header::CACHE_CONTROL, cache.to_string()),
                ],
                file.data,
            )
                .into_response()
        }
        None => (
            StatusCode::NOT_FOUND,
            format!("no {path} in the viewer page"),
        )
            .into_response(),
    }
}
