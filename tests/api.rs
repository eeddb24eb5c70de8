//! The router on a temporary SQLite store, through `oneshot` (no socket, no workers):
//! validation, pagination, 404s, downloads, and agreement with `openapi/openapi.json`.

use std::collections::BTreeSet;
use std::sync::Arc;

use axum::body::Body;
use axum::http::{header, HeaderMap, Request, StatusCode};
use axum::Router;
use http_body_util::BodyExt;
use serde_json::{json, Value};
use tower::ServiceExt;

use spmhd::api::{self, AppState};
use spmhd::spec::Limits;
use spmhd::store::Store;
use spmhd::worker::{DriverRunner, EventHub, WorkerConfig, WorkerHandle};

struct App {
    router: Router,
    store: Store,
    worker: WorkerHandle,
    _dir: tempfile::TempDir,
}

async fn app_with(limits: Limits) -> App {
    let dir = tempfile::tempdir().expect("tempdir");
    let store = Store::open(&dir.path().join("spmhd.sqlite"))
        .await
        .expect("store");
    // Workers are never started: submitted jobs stay queued.
    let config = WorkerConfig::new(dir.path().join("jobs"), 1, 1);
    let worker = WorkerHandle::new(
        store.clone(),
        EventHub::default(),
        Arc::new(DriverRunner),
        config,
    );
    let router = api::router(AppState::new(worker.clone(), limits));
    App {
        router,
        store,
        worker,
        _dir: dir,
    }
}

async fn app() -> App {
    app_with(Limits::default()).await
}

async fn send(app: &App, req: Request<Body>) -> (StatusCode, Value) {
    let (status, _, value) = send_for_headers(app, req).await;
    (status, value)
}

/// The status, headers and JSON body (null if it is not JSON) of a response.
async fn send_for_headers(app: &App, req: Request<Body>) -> (StatusCode, HeaderMap, Value) {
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

async fn get(app: &App, uri: &str) -> (StatusCode, Value) {
    send(app, Request::get(uri).body(Body::empty()).expect("request")).await
}

async fn post_json(app: &App, uri: &str, body: impl Into<Body>) -> (StatusCode, Value) {
    let req = Request::post(uri)
        .header(header::CONTENT_TYPE, "application/json")
        .body(body.into())
        .expect("request");
    send(app, req).await
}

async fn submit(app: &App, spec: Value) -> (StatusCode, Value) {
    post_json(app, "/v1/jobs", spec.to_string()).await
}

fn assert_error(status: StatusCode, body: &Value, want: StatusCode, field: &str) {
    assert_eq!(status, want, "{body}");
    let e = &body["error"];
    assert!(e["code"].is_string(), "{body}");
    assert!(e["message"].is_string(), "{body}");
    assert_eq!(e["field"], field, "{body}");
}

#[tokio::test]
async fn every_bad_input_is_rejected_with_its_field_and_nothing_is_queued() {
    let app = app().await;
    let unprocessable = StatusCode::UNPROCESSABLE_ENTITY;
    let bad = StatusCode::BAD_REQUEST;
    let cases = [
        (json!({"scene": "no_such_scene"}), unprocessable, "scene"),
        (json!({"scene": "sod", "bogus": 1}), bad, "bogus"),
        (
            json!({"scene": "sod", "viscosity": {"swtich": "none"}}),
            bad,
            "viscosity.swtich",
        ),
        (
            json!({"scene": "sod", "resolution": "many"}),
            bad,
            "resolution",
        ),
        (json!({"scene": "sod", "t_end": "soon"}), bad, "t_end"),
        (json!({"scene": "sod", "resolution": -5}), bad, "resolution"),
        (json!({"scene": "sod", "dim": 4}), unprocessable, "dim"),
        (
            json!({"scene": "sod", "mhd": {"cleaning": true}}),
            unprocessable,
            "mhd",
        ),
        (
            json!({"scene": "sod", "t_end": -1.0}),
            unprocessable,
            "t_end",
        ),
        (
            json!({"scene": "sod", "t_end": 0.0}),
            unprocessable,
            "t_end",
        ),
        (
            json!({"scene": "sod", "resolution": 0}),
            unprocessable,
            "resolution",
        ),
        (
            json!({"scene": "sod", "eos": {"gamma": 1.0}}),
            unprocessable,
            "eos.gamma",
        ),
        (
            json!({"scene": "sod", "eos": {"gamma": 0.5}}),
            unprocessable,
            "eos.gamma",
        ),
        (
            json!({"scene": "sod", "resolution": 4_000_000}),
            unprocessable,
            "resolution",
        ),
        (json!({"dim": 1}), bad, "scene"),
    ];
    for (spec, status, field) in cases {
        let (got, body) = submit(&app, spec.clone()).await;
        assert_error(got, &body, status, field);
        assert_eq!(
            app.store.count_jobs().await.expect("count"),
            0,
            "{spec} queued a job"
        );
    }
}

#[tokio::test]
async fn malformed_bodies_get_the_same_error_shape() {
    let app = app().await;
    let (s, b) = post_json(&app, "/v1/jobs", "{not json").await;
    assert_eq!(s, StatusCode::BAD_REQUEST, "{b}");
    assert_eq!(b["error"]["code"], "invalid_json");

    let (s, b) = post_json(&app, "/v1/jobs", "[1, 2]").await;
    assert_eq!(s, StatusCode::BAD_REQUEST, "{b}");

    // Over the 64 KiB limit: padded with whitespace, so it would parse if it were read.
    let big = format!("{{\"scene\": \"sod\"{}}}", " ".repeat(api::BODY_LIMIT + 10));
    let (s, b) = post_json(&app, "/v1/jobs", big).await;
    assert_eq!(s, StatusCode::PAYLOAD_TOO_LARGE, "{b}");
    assert_eq!(b["error"]["code"], "body_too_large");

    let req = Request::post("/v1/jobs")
        .header(header::CONTENT_TYPE, "text/plain")
        .body(Body::from(r#"{"scene": "sod"}"#))
        .expect("request");
    let (s, b) = send(&app, req).await;
    assert_eq!(s, StatusCode::UNSUPPORTED_MEDIA_TYPE, "{b}");
    assert!(b["error"]["code"].is_string());
    assert_eq!(app.store.count_jobs().await.expect("count"), 0);
}

#[tokio::test]
async fn the_particle_limit_is_the_configured_one() {
    let app = app_with(Limits {
        max_particles: 1000,
        ..Limits::default()
    })
    .await;
    let (s, b) = submit(&app, json!({"scene": "sod", "resolution": 2000})).await;
    assert_error(s, &b, StatusCode::UNPROCESSABLE_ENTITY, "resolution");
    assert_eq!(b["error"]["code"], "too_many_particles");
    let (s, _) = submit(&app, json!({"scene": "sod", "resolution": 100})).await;
    assert_eq!(s, StatusCode::CREATED);
}

#[tokio::test]
async fn a_submitted_job_shows_the_full_specification_that_will_run() {
    let app = app().await;
    let (s, job) = submit(&app, json!({"scene": "sod", "resolution": 100})).await;
    assert_eq!(s, StatusCode::CREATED, "{job}");
    assert_eq!(job["status"], "queued");
    let id = job["id"].as_str().expect("id");
    assert!(uuid::Uuid::parse_str(id).is_ok());
    let spec = &job["spec"];
    assert_eq!(spec["scene"], "sod");
    assert_eq!(spec["resolution"], 100);
    assert_eq!(spec["dim"], 1);
    assert_eq!(spec["kernel"], "m4");
    assert_eq!(spec["eos"]["type"], "adiabatic");
    for key in [
        "t_end",
        "hfact",
        "viscosity",
        "timestepping",
        "courant",
        "snapshot_interval",
        "params",
    ] {
        assert!(!spec[key].is_null(), "{key} missing from {spec}");
    }
    assert_eq!(job["links"]["self"], format!("/v1/jobs/{id}"));
    assert_eq!(job["links"]["events"], format!("/v1/jobs/{id}/events"));
    assert_eq!(job["progress"]["fraction"], 0.0);
    assert!(job["created_at"].as_str().is_some_and(|t| t.ends_with('Z')));

    let (s, again) = get(&app, &format!("/v1/jobs/{id}")).await;
    assert_eq!(s, StatusCode::OK);
    assert_eq!(again["spec"], job["spec"]);
    // The stored specification is itself a valid request.
    let (s, _) = submit(&app, job["spec"].clone()).await;
    assert_eq!(s, StatusCode::CREATED);

    let (s, h) = get(&app, "/healthz").await;
    assert_eq!(s, StatusCode::OK);
    assert_eq!(h, json!({"status": "ok", "queued": 2, "running": 0}));
}

#[tokio::test]
async fn lists_are_newest_first_and_paginate() {
    let app = app().await;
    let mut ids = Vec::new();
    for _ in 0..7 {
        let (_, job) = submit(&app, json!({"scene": "sod", "resolution": 50})).await;
        ids.push(job["id"].as_str().expect("id").to_string());
    }
    ids.reverse();
    let mut seen = Vec::new();
    let mut uri = "/v1/jobs?limit=3".to_string();
    loop {
        let (s, page) = get(&app, &uri).await;
        assert_eq!(s, StatusCode::OK, "{page}");
        let jobs = page["jobs"].as_array().expect("jobs");
        assert!(jobs.len() <= 3);
        seen.extend(
            jobs.iter()
                .map(|j| j["id"].as_str().expect("id").to_string()),
        );
        match page["next_cursor"].as_str() {
            Some(c) => uri = format!("/v1/jobs?limit=3&cursor={c}"),
            None => break,
        }
    }
    assert_eq!(seen, ids);

    let (_, all) = get(&app, "/v1/jobs").await;
    assert_eq!(all["jobs"].as_array().map(Vec::len), Some(7));
    assert!(all["next_cursor"].is_null());

    let (s, _) = send(
        &app,
        Request::post(format!("/v1/jobs/{}/cancel", ids[0]))
            .body(Body::empty())
            .expect("req"),
    )
    .await;
    assert_eq!(s, StatusCode::ACCEPTED);
    let (_, cancelled) = get(&app, "/v1/jobs?status=cancelled").await;
    assert_eq!(cancelled["jobs"].as_array().map(Vec::len), Some(1));
    let (_, queued) = get(&app, "/v1/jobs?status=queued&limit=500").await;
    assert_eq!(queued["jobs"].as_array().map(Vec::len), Some(6));

    for (uri, field) in [
        ("/v1/jobs?status=bogus", "status"),
        ("/v1/jobs?limit=0", "limit"),
        ("/v1/jobs?limit=501", "limit"),
        ("/v1/jobs?limit=ten", "limit"),
        ("/v1/jobs?cursor=zzz", "cursor"),
    ] {
        let (s, b) = get(&app, uri).await;
        assert_error(s, &b, StatusCode::BAD_REQUEST, field);
    }
}

#[tokio::test]
async fn a_known_route_with_another_method_is_a_json_405_naming_the_allowed_ones() {
    let app = app().await;
    let req = Request::delete("/v1/scenes")
        .body(Body::empty())
        .expect("req");
    let (s, headers, b) = send_for_headers(&app, req).await;
    assert_eq!(s, StatusCode::METHOD_NOT_ALLOWED);
    let allow = headers[header::ALLOW].to_str().expect("allow");
    assert!(allow.contains("GET"), "{allow}");
    assert_eq!(b["error"]["code"], "method_not_allowed", "{b}");
    assert!(b["error"]["message"]
        .as_str()
        .expect("message")
        .contains("GET"));
    // A route's own errors are left as they were.
    let (s, b) = post_json(&app, "/v1/jobs", "{").await;
    assert_eq!(s, StatusCode::BAD_REQUEST, "{b}");
    assert_eq!(b["error"]["code"], "invalid_json");
}

#[tokio::test]
async fn unknown_jobs_and_routes_are_json_404s() {
    let app = app().await;
    let id = "00000000-0000-4000-8000-000000000000";
    for uri in [
        format!("/v1/jobs/{id}"),
        format!("/v1/jobs/{id}/snapshots"),
        format!("/v1/jobs/{id}/snapshots/0"),
        format!("/v1/jobs/{id}/events"),
        format!("/v1/jobs/{id}/diagnostics"),
        "/v1/nothing".to_string(),
    ] {
        let (s, b) = get(&app, &uri).await;
        assert_eq!(s, StatusCode::NOT_FOUND, "{uri}: {b}");
        assert_eq!(b["error"]["code"], "not_found", "{uri}");
    }
    let (s, b) = send(
        &app,
        Request::post(format!("/v1/jobs/{id}/cancel"))
            .body(Body::empty())
            .expect("req"),
    )
    .await;
    assert_eq!(s, StatusCode::NOT_FOUND, "{b}");
    let (s, b) = send(
        &app,
        Request::delete(format!("/v1/jobs/{id}"))
            .body(Body::empty())
            .expect("req"),
    )
    .await;
    assert_eq!(s, StatusCode::NOT_FOUND, "{b}");
}

#[tokio::test]
async fn cancel_and_delete_follow_the_job_state() {
    let app = app().await;
    let (_, job) = submit(&app, json!({"scene": "sod", "resolution": 50})).await;
    let id = job["id"].as_str().expect("id");
    let delete = || {
        Request::delete(format!("/v1/jobs/{id}"))
            .body(Body::empty())
            .expect("req")
    };
    let cancel = || {
        Request::post(format!("/v1/jobs/{id}/cancel"))
            .body(Body::empty())
            .expect("req")
    };

    let (s, b) = send(&app, delete()).await;
    assert_eq!(s, StatusCode::CONFLICT, "{b}");
    let (s, b) = send(&app, cancel()).await;
    assert_eq!(s, StatusCode::ACCEPTED, "{b}");
    assert_eq!(b["status"], "cancelled");
    assert!(b["finished_at"].is_string());
    let (s, b) = send(&app, cancel()).await;
    assert_eq!(s, StatusCode::CONFLICT, "{b}");
    // A cancelled queued job's event stream is its final status, then the end.
    let response = app
        .router
        .clone()
        .oneshot(
            Request::get(format!("/v1/jobs/{id}/events"))
                .body(Body::empty())
                .expect("req"),
        )
        .await
        .expect("events");
    assert_eq!(response.status(), StatusCode::OK);
    let text = response
        .into_body()
        .collect()
        .await
        .expect("stream ends")
        .to_bytes();
    let text = String::from_utf8_lossy(&text);
    assert!(text.contains("event: status"), "{text}");
    assert!(text.contains("\"cancelled\""), "{text}");
    assert_eq!(app.worker.events().open_channels(), 0);

    let (s, _) = send(&app, delete()).await;
    assert_eq!(s, StatusCode::NO_CONTENT);
    let (s, _) = get(&app, &format!("/v1/jobs/{id}")).await;
    assert_eq!(s, StatusCode::NOT_FOUND);
}

#[tokio::test]
async fn snapshot_downloads_have_length_etag_and_ranges() {
    let app = app().await;
    let (_, job) = submit(&app, json!({"scene": "sod", "resolution": 50})).await;
    let id = job["id"].as_str().expect("id");
    // A stand-in file: downloads do not care what is in it.
    let content: Vec<u8> = (0..10_000u32).map(|i| (i % 251) as u8).collect();
    let sha = {
        use sha2::Digest;
        hex::encode(sha2::Sha256::digest(&content))
    };
    let dir = app.worker.job_dir(id);
    std::fs::create_dir_all(&dir).expect("dir");
    std::fs::write(dir.join("snapshot_0000.h5"), &content).expect("write");
    let record = spmhd::driver::SnapshotRecord {
        index: 0,
        t_bits: 0.0f64.to_bits(),
        file: "snapshot_0000.h5".into(),
        bytes: content.len() as u64,
        sha256: sha.clone(),
    };
    app.store.add_snapshot(id, &record).await.expect("add");

    let (s, list) = get(&app, &format!("/v1/jobs/{id}/snapshots")).await;
    assert_eq!(s, StatusCode::OK);
    let snap = &list["snapshots"][0];
    assert_eq!(snap["index"], 0);
    assert_eq!(snap["sha256"], sha.as_str());
    assert_eq!(snap["bytes"], content.len());
    let href = snap["href"].as_str().expect("href").to_string();

    let r = app
        .router
        .clone()
        .oneshot(Request::get(&href).body(Body::empty()).expect("req"))
        .await
        .expect("resp");
    assert_eq!(r.status(), StatusCode::OK);
    assert_eq!(
        r.headers()[header::CONTENT_LENGTH],
        content.len().to_string().as_str()
    );
    assert_eq!(r.headers()[header::CONTENT_TYPE], "application/x-hdf5");
    assert_eq!(r.headers()[header::ETAG], format!("\"{sha}\"").as_str());
    let body = r.into_body().collect().await.expect("body").to_bytes();
    assert_eq!(&body[..], &content[..]);

    let ranged = Request::get(&href)
        .header(header::RANGE, "bytes=100-199")
        .body(Body::empty())
        .expect("req");
    let r = app.router.clone().oneshot(ranged).await.expect("resp");
    assert_eq!(r.status(), StatusCode::PARTIAL_CONTENT);
    assert_eq!(r.headers()[header::CONTENT_RANGE], "bytes 100-199/10000");
    assert_eq!(r.headers()[header::CONTENT_LENGTH], "100");
    let body = r.into_body().collect().await.expect("body").to_bytes();
    assert_eq!(&body[..], &content[100..200]);

    let tail = Request::get(&href)
        .header(header::RANGE, "bytes=-10")
        .body(Body::empty())
        .expect("req");
    let r = app.router.clone().oneshot(tail).await.expect("resp");
    assert_eq!(r.status(), StatusCode::PARTIAL_CONTENT);
    let body = r.into_body().collect().await.expect("body").to_bytes();
    assert_eq!(&body[..], &content[9990..]);

    let outside = Request::get(&href)
        .header(header::RANGE, "bytes=20000-")
        .body(Body::empty())
        .expect("req");
    let (s, b) = send(&app, outside).await;
    assert_eq!(s, StatusCode::RANGE_NOT_SATISFIABLE, "{b}");

    let cached = Request::get(&href)
        .header(header::IF_NONE_MATCH, format!("\"{sha}\""))
        .body(Body::empty())
        .expect("req");
    let r = app.router.clone().oneshot(cached).await.expect("resp");
    assert_eq!(r.status(), StatusCode::NOT_MODIFIED);

    for bad in ["1", "x"] {
        let (s, _) = get(&app, &format!("/v1/jobs/{id}/snapshots/{bad}")).await;
        assert_eq!(s, StatusCode::NOT_FOUND);
    }
}

#[tokio::test]
async fn openapi_document_and_router_agree_route_for_route() {
    let doc: Value = serde_json::from_str(api::openapi::DOCUMENT).expect("openapi.json parses");
    assert_eq!(
        doc["openapi"].as_str().map(|v| v.starts_with("3.1")),
        Some(true)
    );
    let methods = [
        "get", "put", "post", "delete", "patch", "head", "options", "trace",
    ];
    let mut documented = BTreeSet::new();
    for (path, item) in doc["paths"].as_object().expect("paths") {
        for (key, _) in item.as_object().expect("path item") {
            if methods.contains(&key.as_str()) {
                documented.insert((key.to_uppercase(), path.clone()));
            }
        }
    }
    let routed: BTreeSet<(String, String)> = api::routes()
        .iter()
        .map(|r| (r.method.to_string(), r.path.to_string()))
        .collect();
    let missing: Vec<_> = routed.difference(&documented).collect();
    let extra: Vec<_> = documented.difference(&routed).collect();
    assert!(
        missing.is_empty(),
        "routes missing from openapi.json: {missing:?}"
    );
    assert!(
        extra.is_empty(),
        "documented routes the router lacks: {extra:?}"
    );

    // Every listed route is really routed (a 405 or a fallback 404 would mean it is not).
    let app = app().await;
    for r in api::routes() {
        let uri = r
            .path
            .replace("{id}", "00000000-0000-4000-8000-000000000000")
            .replace("{index}", "0");
        let req = Request::builder()
            .method(r.method.clone())
            .uri(&uri)
            .body(Body::empty())
            .expect("req");
        let response = app.router.clone().oneshot(req).await.expect("response");
        assert_ne!(
            response.status(),
            StatusCode::METHOD_NOT_ALLOWED,
            "{} {uri}",
            r.method
        );
        let bytes = response
            .into_body()
            .collect()
            .await
            .expect("body")
            .to_bytes();
        let text = String::from_utf8_lossy(&bytes);
        assert!(
            !text.contains("route '"),
            "{} {uri} fell through to the fallback",
            r.method
        );
    }

    let (s, served) = get(&app, "/openapi.json").await;
    assert_eq!(s, StatusCode::OK);
    assert_eq!(served, doc);
}

#[tokio::test]
async fn scenes_are_the_catalogue() {
    let app = app().await;
    let (s, body) = get(&app, "/v1/scenes").await;
    assert_eq!(s, StatusCode::OK);
    assert_eq!(body, spmhd::scenes::catalogue());
}
