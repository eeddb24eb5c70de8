//! Tokens, per-token isolation and quotas, through the router on a temporary store
//! (`oneshot`, no socket, no workers: submitted jobs stay queued).

use std::sync::Arc;

use axum::body::Body;
use axum::http::{header, HeaderMap, Method, Request, StatusCode};
use axum::Router;
use http_body_util::BodyExt;
use serde_json::{json, Value};
use tower::ServiceExt;

use spmhd::api::{self, AppState, Quota, ServiceLimits};
use spmhd::driver::SnapshotRecord;
use spmhd::store::Store;
use spmhd::worker::{DriverRunner, EventHub, WorkerConfig, WorkerHandle};

struct App {
    router: Router,
    store: Store,
    _dir: tempfile::TempDir,
}

async fn app(service: ServiceLimits) -> App {
    let dir = tempfile::tempdir().expect("tempdir");
    let store = Store::open(&dir.path().join("spmhd.sqlite"))
        .await
        .expect("store");
    let config = WorkerConfig::new(dir.path().join("jobs"), 1, 1);
    let worker = WorkerHandle::new(
        store.clone(),
        EventHub::default(),
        Arc::new(DriverRunner),
        config,
    );
    let router = api::router(AppState::with_service(worker, service));
    App {
        router,
        store,
        _dir: dir,
    }
}

/// Sends `method path` with `token` (if any) and a JSON `body` (if any).
async fn call(
    app: &App,
    method: Method,
    path: &str,
    token: Option<&str>,
    body: Option<Value>,
) -> (StatusCode, HeaderMap, Value) {
    let mut req = Request::builder().method(method).uri(path);
    if let Some(t) = token {
        req = req.header(header::AUTHORIZATION, format!("Bearer {t}"));
    }
    let req = match body {
        Some(b) => req
            .header(header::CONTENT_TYPE, "application/json")
            .body(Body::from(b.to_string())),
        None => req.body(Body::empty()),
    }
    .expect("request");
    let response = app.router.clone().oneshot(req).await.expect("response");
    let (status, headers) = (response.status(), response.headers().clone());
    let bytes = response
        .into_body()
        .collect()
        .await
        .expect("body")
        .to_bytes();
    let value = serde_json::from_slice(&bytes).unwrap_or(Value::Null);
    (status, headers, value)
}

async fn submit(app: &App, token: Option<&str>) -> (StatusCode, HeaderMap, Value) {
    let spec = json!({"scene": "sod", "resolution": 50});
    call(app, Method::POST, "/v1/jobs", token, Some(spec)).await
}

async fn token(app: &App, name: &str, admin: bool) -> String {
    let t = app.store.create_token(name, admin).await.expect("store");
    t.expect("a new name").secret
}

/// Every route under a job, with the method it serves.
fn job_routes(id: &str) -> Vec<(Method, String)> {
    vec![
        (Method::GET, format!("/v1/jobs/{id}")),
        (Method::DELETE, format!("/v1/jobs/{id}")),
        (Method::POST, format!("/v1/jobs/{id}/cancel")),
        (Method::GET, format!("/v1/jobs/{id}/diagnostics")),
        (Method::GET, format!("/v1/jobs/{id}/events")),
        (Method::GET, format!("/v1/jobs/{id}/snapshots")),
        (Method::GET, format!("/v1/jobs/{id}/snapshots/0")),
    ]
}

#[tokio::test]
async fn once_a_token_exists_every_v1_route_needs_one_and_the_rest_stay_open() {
    let app = app(ServiceLimits::default()).await;
    let (s, _, _) = call(&app, Method::GET, "/v1/jobs", None, None).await;
    assert_eq!(s, StatusCode::OK, "no tokens: open");
    let alice = token(&app, "alice", false).await;

    let mut routes = job_routes("0000");
    routes.extend([
        (Method::GET, "/v1/jobs".to_string()),
        (Method::POST, "/v1/jobs".to_string()),
        (Method::GET, "/v1/scenes".to_string()),
        (Method::GET, "/v1/limits".to_string()),
    ]);
    for (method, path) in routes {
        for bad in [None, Some("spmhd_not_a_token")] {
            let (s, h, body) = call(&app, method.clone(), &path, bad, None).await;
            assert_eq!(
                s,
                StatusCode::UNAUTHORIZED,
                "{method} {path} {bad:?}: {body}"
            );
            assert_eq!(body["error"]["code"], "unauthorized");
            let challenge = h[header::WWW_AUTHENTICATE].to_str().expect("ascii");
            assert!(
                challenge.starts_with("Bearer realm=\"spmhd\""),
                "{challenge}"
            );
            assert_eq!(
                challenge.contains("invalid_token"),
                bad.is_some(),
                "{challenge}"
            );
        }
    }
    for open in ["/healthz", "/openapi.json"] {
        let (s, _, _) = call(&app, Method::GET, open, None, None).await;
        assert_eq!(s, StatusCode::OK, "{open}");
    }
    let (s, _, _) = call(&app, Method::GET, "/v1/scenes", Some(&alice), None).await;
    assert_eq!(s, StatusCode::OK);
    // A revoked token is refused at once.
    assert!(app.store.revoke_token("alice").await.expect("revoke"));
    app.store.create_token("other", false).await.expect("store");
    let (s, _, _) = call(&app, Method::GET, "/v1/scenes", Some(&alice), None).await;
    assert_eq!(s, StatusCode::UNAUTHORIZED);
}

#[tokio::test]
async fn another_tokens_job_answers_404_on_every_route_exactly_as_a_missing_one() {
    let app = app(ServiceLimits::default()).await;
    let alice = token(&app, "alice", false).await;
    let bob = token(&app, "bob", false).await;
    let root = token(&app, "root", true).await;
    let (s, _, job) = submit(&app, Some(&alice)).await;
    assert_eq!(s, StatusCode::CREATED, "{job}");
    let id = job["id"].as_str().expect("id").to_string();

    for (method, path) in job_routes(&id) {
        let (s, _, theirs) = call(&app, method.clone(), &path, Some(&bob), None).await;
        assert_eq!(s, StatusCode::NOT_FOUND, "{method} {path}: {theirs}");
        let missing = path.replace(&id, "00000000-0000-4000-8000-000000000000");
        let (s2, _, none) = call(&app, method.clone(), &missing, Some(&bob), None).await;
        assert_eq!(s2, StatusCode::NOT_FOUND, "{method} {missing}");
        let scrub = |v: &Value, id: &str| v.to_string().replace(id, "ID");
        assert_eq!(
            scrub(&theirs, &id),
            scrub(&none, "00000000-0000-4000-8000-000000000000"),
            "{method} {path}: the answers must not tell the two apart"
        );
    }
    // Bob's list does not show it; alice's and the admin's do.
    let listed = |v: &Value| -> Vec<String> {
        v["jobs"]
            .as_array()
            .expect("jobs")
            .iter()
            .map(|j| j["id"].as_str().expect("id").to_string())
            .collect()
    };
    let (_, _, b) = call(&app, Method::GET, "/v1/jobs", Some(&bob), None).await;
    assert!(listed(&b).is_empty(), "{b}");
    for who in [&alice, &root] {
        let (_, _, l) = call(&app, Method::GET, "/v1/jobs", Some(who), None).await;
        assert_eq!(listed(&l), vec![id.clone()]);
        let (s, _, _) = call(
            &app,
            Method::GET,
            &format!("/v1/jobs/{id}"),
            Some(who),
            None,
        )
        .await;
        assert_eq!(s, StatusCode::OK);
    }
    // The owner cancels it (queued: cancelled at once) and deletes it.
    let (s, _, _) = call(
        &app,
        Method::POST,
        &format!("/v1/jobs/{id}/cancel"),
        Some(&alice),
        None,
    )
    .await;
    assert_eq!(s, StatusCode::ACCEPTED);
    let (s, _, _) = call(
        &app,
        Method::DELETE,
        &format!("/v1/jobs/{id}"),
        Some(&bob),
        None,
    )
    .await;
    assert_eq!(s, StatusCode::NOT_FOUND, "not bob's to delete");
    let (s, _, _) = call(
        &app,
        Method::DELETE,
        &format!("/v1/jobs/{id}"),
        Some(&alice),
        None,
    )
    .await;
    assert_eq!(s, StatusCode::NO_CONTENT);
}

#[tokio::test]
async fn quotas_answer_429_with_retry_after_and_limits_state_them() {
    let service = ServiceLimits {
        quota: Quota {
            jobs_queued: 2,
            jobs_running: 1,
            bytes: 1_000,
        },
        max_queued: 3,
        ..ServiceLimits::default()
    };
    let app = app(service).await;
    let alice = token(&app, "alice", false).await;
    let bob = token(&app, "bob", false).await;
    for _ in 0..2 {
        assert_eq!(submit(&app, Some(&alice)).await.0, StatusCode::CREATED);
    }
    let (s, h, body) = submit(&app, Some(&alice)).await;
    assert_eq!(s, StatusCode::TOO_MANY_REQUESTS, "{body}");
    assert_eq!(body["error"]["code"], "quota_exceeded");
    assert!(h[header::RETRY_AFTER]
        .to_str()
        .expect("ascii")
        .parse::<u64>()
        .is_ok());
    // Bob has his own quota, but the queue as a whole holds three.
    assert_eq!(submit(&app, Some(&bob)).await.0, StatusCode::CREATED);
    let (s, h, body) = submit(&app, Some(&bob)).await;
    assert_eq!(s, StatusCode::TOO_MANY_REQUESTS, "{body}");
    assert_eq!(body["error"]["code"], "queue_full");
    assert!(h.contains_key(header::RETRY_AFTER));

    let (s, _, limits) = call(&app, Method::GET, "/v1/limits", Some(&alice), None).await;
    assert_eq!(s, StatusCode::OK);
    assert_eq!(
        limits["quota"],
        json!({"jobs_queued": 2, "jobs_running": 1, "bytes": 1000})
    );
    assert_eq!(
        limits["usage"],
        json!({"jobs_queued": 2, "jobs_running": 0, "bytes": 0})
    );
    assert_eq!(limits["max_snapshots"], 1000);
    assert_eq!(limits["max_queued"], 3);

    // Bytes on disk: bob's job lists 1,000 bytes of snapshots, so bob is full.
    let (_, _, page) = call(&app, Method::GET, "/v1/jobs", Some(&bob), None).await;
    let bobs = page["jobs"][0]["id"].as_str().expect("id").to_string();
    let record = SnapshotRecord {
        index: 0,
        t_bits: 0,
        file: "snapshot_0000.h5".into(),
        bytes: 1_000,
        sha256: "0".repeat(64),
    };
    app.store.add_snapshot(&bobs, &record).await.expect("add");
    let (_, _, cancel) = call(
        &app,
        Method::POST,
        &format!("/v1/jobs/{bobs}/cancel"),
        Some(&bob),
        None,
    )
    .await;
    assert_eq!(cancel["status"], "cancelled");
    let (s, _, body) = submit(&app, Some(&bob)).await;
    assert_eq!(s, StatusCode::TOO_MANY_REQUESTS, "{body}");
    assert!(
        body["error"]["message"]
            .as_str()
            .expect("msg")
            .contains("bytes"),
        "{body}"
    );
    let (_, _, limits) = call(&app, Method::GET, "/v1/limits", Some(&bob), None).await;
    assert_eq!(limits["usage"]["bytes"], 1000);
}

#[tokio::test]
async fn the_abuses_of_the_issue_are_refused_with_422_and_nothing_is_queued() {
    let app = app(ServiceLimits::default()).await;
    let cases = [
        (
            json!({"scene": "sedov", "dim": 3, "resolution": 4194304}),
            "resolution",
        ),
        (
            json!({"scene": "random_box", "dim": 3, "resolution": 4194304}),
            "resolution",
        ),
        (
            json!({"scene": "sod", "snapshot_interval": 1e-12}),
            "snapshot_interval",
        ),
        (json!({"scene": "sod", "t_end": 1e308}), "snapshot_interval"),
        (json!({"scene": "sod", "courant": 1e-300}), "courant"),
        (
            json!({"scene": "sod", "force_factor": 1e-300}),
            "force_factor",
        ),
    ];
    for (spec, field) in cases {
        let (s, _, body) = call(&app, Method::POST, "/v1/jobs", None, Some(spec.clone())).await;
        assert_eq!(s, StatusCode::UNPROCESSABLE_ENTITY, "{spec}: {body}");
        assert_eq!(body["error"]["field"], field, "{spec}: {body}");
    }
    let text = r#"{"scene": "sod", "scene": "sedov"}"#;
    let req = Request::post("/v1/jobs")
        .header(header::CONTENT_TYPE, "application/json")
        .body(Body::from(text))
        .expect("request");
    let response = app.router.clone().oneshot(req).await.expect("response");
    assert_eq!(response.status(), StatusCode::BAD_REQUEST, "duplicate keys");
    assert_eq!(app.store.count_jobs().await.expect("count"), 0);
}
