//! The HTTP API of the contract (`/v1/...`, `/healthz`, `/openapi.json`) and the web
//! page at `/` (`page`).
//!
//! **API Boundary**: routes and shapes are fixed by `shared/contract.md` and documented in
//! `openapi/openapi.json`. [Agreement is tested: [`routes`] is the one list
//! that both [`router`] and `tests/api.rs` read.
//!
//! **Architecture Invariant**: handlers parse, call the store or the worker handle, and
//! map the result. No SQL and no particles here; every error leaves as [`ApiError`].

pub mod auth;
pub mod conditional;
pub mod error;
pub mod events;
pub mod extract;
pub mod guard;
pub mod health;
pub mod jobs;
pub mod limits;
pub mod openapi;
pub mod page;
pub mod render;
pub mod scenes;
pub mod snapshots;
pub mod uploads;

use axum::extract::DefaultBodyLimit;
use axum::extract::{MatchedPath, Request};
use axum::handler::Handler;
use axum::http::{Method, StatusCode, Uri};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use axum::routing::{delete, get, post, MethodRouter};
use axum::Router;
use tower_http::trace::{DefaultMakeSpan, DefaultOnResponse, TraceLayer};
use tracing::Level;

pub use error::ApiError;

use crate::driver::Budget;
use crate::spec::Limits;
use crate::store::Store;
use crate::worker::{EventHub, WorkerHandle};

/// Largest request body accepted (a run specification is a few hundred bytes).
pub const BODY_LIMIT: usize = 64 * 1024;

/// What one token (or, on a server without tokens, everyone together) may hold.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Quota {
    pub jobs_queued: u32,
    pub jobs_running: u32,
    /// Bytes of snapshots of its jobs on disk.
    pub bytes: u64,
}

/// The limits a server enforces, as `GET /v1/limits` states them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ServiceLimits {
    /// What a specification may ask for.
    pub spec: Limits,
    /// What one job may spend (enforced by the workers, stated here).
    pub budget: Budget,
    pub quota: Quota,
    /// Jobs queued at once, all callers together.
    pub max_queued: u32,
    /// Finished jobs older than this are deleted; `None` keeps them.
    pub retention: Option<std::time::Duration>,
    /// Bytes of one uploaded initial-conditions file.
    pub max_upload_bytes: u64,
}

impl Default for ServiceLimits {
    fn default() -> Self {
        ServiceLimits {
            spec: Limits::default(),
            budget: Budget::UNLIMITED,
            quota: Quota {
                jobs_queued: 100,
                jobs_running: u32::MAX,
                bytes: u64::MAX,
            },
            max_queued: 1_000,
            retention: None,
            max_upload_bytes: uploads::DEFAULT_MAX_UPLOAD_BYTES,
        }
    }
}

/// What handlers share. Cheap to clone.
#[derive(Clone)]
pub struct AppState {
    pub store: Store,
    pub worker: WorkerHandle,
    pub events: EventHub,
    pub limits: Limits,
    pub service: ServiceLimits,
    /// Open SSE streams, against their caps.
    pub streams: events::Streams,
    /// Phantom exports being converted, at most `snapshots::MAX_EXPORTS` at once: each
    /// holds its snapshot and its dump in memory.
    pub exports: std::sync::Arc<tokio::sync::Semaphore>,
    /// Pictures being made, at most `render::MAX_RENDERS` at once.
    pub renders: std::sync::Arc<tokio::sync::Semaphore>,
}

impl AppState {
    /// A state with the default quotas and no budgets, admitting specifications within
    /// `limits`.
    pub fn new(worker: WorkerHandle, limits: Limits) -> Self {
        AppState::with_service(
            worker,
            ServiceLimits {
                spec: limits,
                ..ServiceLimits::default()
            },
        )
    }

    pub fn with_service(worker: WorkerHandle, service: ServiceLimits) -> Self {
        AppState {
            store: worker.store().clone(),
            events: worker.events().clone(),
            worker,
            limits: service.spec,
            service,
            streams: events::Streams::default(),
            exports: std::sync::Arc::new(tokio::sync::Semaphore::new(snapshots::MAX_EXPORTS)),
            renders: std::sync::Arc::new(tokio::sync::Semaphore::new(render::MAX_RENDERS)),
        }
    }

    /// The same state with other caps on open event streams.
    pub fn with_stream_caps(mut self, caps: events::StreamCaps) -> Self {
        self.streams = events::Streams::new(caps);
        self
    }
}

/// One route: method, path (axum's and OpenAPI's `{param}` syntax) and handler.
pub struct Route {
    pub method: Method,
    pub path: &'static str,
    handler: MethodRouter<AppState>,
}

fn route<H, T>(method: Method, path: &'static str, handler: H) -> Route
where
    H: Handler<T, AppState>,
    T: 'static,
{
    // Through the per-method constructors, which also record the method for the Allow
    // header of a 405 (`on` with a filter leaves it empty). Only these three are used.
    let handler = match method {
        Method::POST => post(handler),
        Method::DELETE => delete(handler),
        _ => get(handler),
    };
    Route {
        method,
        path,
        handler,
    }
}

/// Every route of the API: the router is built from this list, and the OpenAPI test
/// compares it with the document.
pub fn routes() -> Vec<Route> {
    vec![
        route(Method::POST, "/v1/jobs", jobs::create),
        route(Method::GET, "/v1/jobs", jobs::list),
        route(Method::GET, "/v1/jobs/{id}", jobs::get),
        route(Method::DELETE, "/v1/jobs/{id}", jobs::delete),
        route(Method::POST, "/v1/jobs/{id}/cancel", jobs::cancel),
        route(Method::GET, "/v1/jobs/{id}/diagnostics", jobs::diagnostics),
        route(Method::GET, "/v1/jobs/{id}/events", events::events),
        route(Method::GET, "/v1/jobs/{id}/snapshots", snapshots::list),
        route(
            Method::GET,
            "/v1/jobs/{id}/snapshots/{index}",
            snapshots::download,
        ),
        route(
            Method::GET,
            "/v1/jobs/{id}/snapshots/{index}/render.png",
            render::render,
        ),
        route(Method::POST, "/v1/uploads", uploads::create),
        route(Method::GET, "/v1/uploads/{id}", uploads::get),
        route(Method::DELETE, "/v1/uploads/{id}", uploads::delete),
        route(Method::GET, "/v1/scenes", scenes::catalogue),
        route(Method::GET, "/v1/limits", limits::limits),
        route(Method::GET, "/healthz", health::healthz),
        route(Method::GET, "/openapi.json", openapi::document),
        route(Method::GET, "/", page::index),
        route(Method::GET, "/app.js", page::script),
    ]
}

/// The app: every route, a body limit, a tracing span per request, JSON 404s. The
/// checks that need the listening address (`Host`, `Origin`) are added by [`app`].
pub fn router(state: AppState) -> Router {
    let mut router = Router::new();
    for r in routes() {
        // Routes of one path with different methods merge into one method router.
        router = router.route(r.path, r.handler);
    }
    router
        .fallback(not_found)
        .layer(axum::middleware::from_fn(method_not_allowed))
        .layer(axum::middleware::from_fn_with_state(
            state.clone(),
            auth::authenticate,
        ))
        .layer(DefaultBodyLimit::max(BODY_LIMIT))
        .layer(axum::middleware::from_fn(guard::refuse_large_bodies))
        .layer(
            TraceLayer::new_for_http()
                .make_span_with(DefaultMakeSpan::new().level(Level::INFO))
                .on_response(DefaultOnResponse::new().level(Level::INFO)),
        )
        .with_state(state)
}

/// The app as a listener on `policy`'s address serves it: [`router`] behind
/// [`guard::check_host_and_origin`].
pub fn app(state: AppState, policy: guard::HostPolicy) -> Router {
    router(state).layer(axum::middleware::from_fn_with_state(
        std::sync::Arc::new(policy),
        guard::check_host_and_origin,
    ))
}

async fn not_found(uri: Uri) -> ApiError {
    ApiError::NotFound(format!("route '{}'", uri.path()))
}

/// A known path asked with another method: the router's own answer is an empty 405;
/// this one has the JSON error body every other error has, and names the methods the
/// path serves (from the route table; the router adds its `Allow` header only outside
/// the layers).
async fn method_not_allowed(path: Option<MatchedPath>, request: Request, next: Next) -> Response {
    let response = next.run(request).await;
    if response.status() != StatusCode::METHOD_NOT_ALLOWED {
        return response;
    }
    let allow: Vec<String> = routes()
        .into_iter()
        .filter(|r| path.as_ref().is_some_and(|p| p.as_str() == r.path))
        .map(|r| r.method.to_string())
        .collect();
    ApiError::MethodNotAllowed {
        allow: allow.join(", "),
    }
    .into_response()
}
