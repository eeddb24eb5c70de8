//! The web page at `/`: the jobs with their status and progress, live; a form that
//! submits a job from the catalogue's defaults; and a page per job with its diagnostics
//! plotted live, its errors, and its snapshots with pictures and downloads. Static HTML
//! and vanilla JavaScript embedded in the binary (no build step), which talk to `/v1`
//! as any client does: with the token the user gives (kept in the browser's
//! localStorage) in an `Authorization: Bearer` header, events read from a `fetch`
//! stream (an `EventSource` cannot send the header, and a token in a URL gets logged).
//!
//! Both routes stay open, as `/healthz` does: they hold no data, only the page.

use axum::http::header;
use axum::response::IntoResponse;

const INDEX_HTML: &str = include_str!("page/index.html");
const APP_JS: &str = include_str!("page/app.js");

/// Scripts from this server only, pictures from it or the page's own blobs, no
/// framing: the page runs nothing it did not ship.
const CONTENT_SECURITY_POLICY: &str = "default-src 'self'; img-src 'self' blob:; \
     style-src 'self' 'unsafe-inline'; script-src 'self'; frame-ancestors 'none'";

pub async fn index() -> impl IntoResponse {
    (
        [
            (header::CONTENT_TYPE, "text/html; charset=utf-8"),
            (header::CONTENT_SECURITY_POLICY, CONTENT_SECURITY_POLICY),
            (header::CACHE_CONTROL, "no-cache"),
        ],
        INDEX_HTML,
    )
}

pub async fn script() -> impl IntoResponse {
    (
        [
            (header::CONTENT_TYPE, "text/javascript; charset=utf-8"),
            (header::CACHE_CONTROL, "no-cache"),
        ],
        APP_JS,
    )
}
