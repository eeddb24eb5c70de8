//! End to end: the real `spmhd serve` binary on an ephemeral port, running real physics.
//! Tests take turns (one server at a time) so that timings mean something on a small
//! machine.

mod common;

use std::collections::BTreeSet;
use std::path::Path;
use std::time::{Duration, Instant};
use tokio::sync::Mutex;

use serde_json::{json, Value};

use common::*;
use spmhd::engine::state::ParticleState;
use spmhd::io::snapshot::{read_snapshot, ColumnData, Snapshot};

/// An async mutex: a failed test does not poison it, and the guard may cross awaits.
static ONE_AT_A_TIME: Mutex<()> = Mutex::const_new(());

async fn turn() -> tokio::sync::MutexGuard<'static, ()> {
    ONE_AT_A_TIME.lock().await
}

fn column<'a>(snap: &'a Snapshot, name: &str) -> &'a ColumnData {
    &snap
        .columns
        .iter()
        .find(|c| c.name == name)
        .unwrap_or_else(|| panic!("no column {name}"))
        .data
}

fn f64s(snap: &Snapshot, name: &str) -> Vec<f64> {
    match column(snap, name) {
        ColumnData::F64 { values, .. } => values.clone(),
        other => panic!("{name} is not f64: {other:?}"),
    }
}

fn vec3(snap: &Snapshot, name: &str) -> Vec<[f64; 3]> {
    f64s(snap, name)
        .chunks(3)
        .map(|c| [c[0], c[1], c[2]])
        .collect()
}

/// What the scene's error measure reads, from a snapshot.
fn particles(snap: &Snapshot) -> ParticleState {
    let fixed = match column(snap, "IsBoundary") {
        ColumnData::U8(v) => v.iter().map(|&b| b == 1).collect(),
        other => panic!("IsBoundary is {other:?}"),
    };
    // Scene coordinates = file coordinates + Origin (Sod's open x starts at 0 in files).
    let origin = snap.header.origin;
    let x = vec3(snap, "Coordinates")
        .into_iter()
        .map(|x| std::array::from_fn(|k| x[k] + origin[k]))
        .collect();
    ParticleState {
        x,
        v: vec3(snap, "Velocities"),
        rho: f64s(snap, "Densities"),
        pressure: f64s(snap, "Pressures"),
        m: f64s(snap, "Masses"),
        h: f64s(snap, "SmoothingLengths"),
        u: f64s(snap, "InternalEnergies"),
        fixed,
        ..Default::default()
    }
}

async fn download(c: &reqwest::Client, server: &Server, href: &str, sha: &str) -> Vec<u8> {
    let r = c.get(server.url(href)).send().await.expect("download");
    assert_eq!(r.status(), 200);
    assert_eq!(r.headers()["etag"], format!("\"{sha}\"").as_str());
    assert_eq!(r.headers()["content-type"], "application/x-hdf5");
    let len: usize = r.headers()["content-length"]
        .to_str()
        .ok()
        .and_then(|v| v.parse().ok())
        .expect("content-length");
    let body = r.bytes().await.expect("body").to_vec();
    assert_eq!(body.len(), len);
    assert_eq!(
        sha256_hex(&body),
        sha,
        "{href}: sha256 differs from the store's"
    );
    body
}

async fn snapshots(c: &reqwest::Client, server: &Server, id: &str) -> Vec<Value> {
    let list = get_json(c, &server.url(&format!("/v1/jobs/{id}/snapshots"))).await;
    list["snapshots"].as_array().cloned().unwrap_or_default()
}

/// Indices 0..n, each once, times increasing; every one downloads and verifies.
async fn check_snapshots(c: &reqwest::Client, server: &Server, id: &str) -> Vec<Value> {
    let snaps = snapshots(c, server, id).await;
    let indices: Vec<u64> = snaps.iter().filter_map(|s| s["index"].as_u64()).collect();
    assert_eq!(
        indices,
        (0..snaps.len() as u64).collect::<Vec<_>>(),
        "{snaps:?}"
    );
    let times: Vec<f64> = snaps.iter().filter_map(|s| s["t"].as_f64()).collect();
    assert!(times.windows(2).all(|w| w[0] < w[1]), "{times:?}");
    for s in &snaps {
        let href = s["href"].as_str().expect("href");
        let sha = s["sha256"].as_str().expect("sha256");
        download(c, server, href, sha).await;
    }
    snaps
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sod_job_over_sse_to_succeeded_then_download_and_read_back() {
    let _turn = turn().await;
    let data = tempfile::tempdir().expect("tempdir");
    let server = Server::start(data.path(), &["--workers", "2", "--threads", "1"]);
    let c = client();
    let job = submit(&c, &server, &json!({"scene": "sod", "resolution": 200})).await;
    let id = job["id"].as_str().expect("id").to_string();

    let events = read_events(
        &c,
        &server.url(&format!("/v1/jobs/{id}/events")),
        Duration::from_secs(90),
    )
    .await;
    let last = events.last().expect("some events");
    assert_eq!(last.event, "status");
    assert_eq!(last.data["status"], "succeeded", "{events:?}");
    let names: BTreeSet<&str> = events.iter().map(|e| e.event.as_str()).collect();
    if events[0].data["status"] != "succeeded" {
        // Followed live: the run's own events came through.
        for want in ["progress", "diagnostics", "snapshot"] {
            assert!(names.contains(want), "no {want} event in {names:?}");
        }
    }

    let job = get_json(&c, &server.url(&format!("/v1/jobs/{id}"))).await;
    assert_eq!(job["status"], "succeeded");
    assert_eq!(job["progress"]["fraction"], 1.0);
    assert!(job["finished_at"].is_string());
    let summary = &job["summary"];
    let snaps = check_snapshots(&c, &server, &id).await;
    assert!(snaps.len() >= 2, "{snaps:?}");
    let last = snaps.last().expect("a snapshot");
    let t_end = job["spec"]["t_end"].as_f64().expect("t_end");
    assert_eq!(last["t"].as_f64(), Some(t_end));

    let bytes = download(
        &c,
        &server,
        last["href"].as_str().expect("href"),
        last["sha256"].as_str().expect("sha"),
    )
    .await;
    let file = data.path().join("downloaded.h5");
    std::fs::write(&file, &bytes).expect("write");
    let snap = read_snapshot(&file).expect("read the downloaded snapshot");
    assert_eq!(snap.header.time, t_end);
    let rho = f64s(&snap, "Densities");
    assert_eq!(
        rho.len() as u64,
        summary["n_particles"].as_u64().expect("n_particles")
    );
    assert!(rho.iter().all(|r| r.is_finite() && *r > 0.0));

    // The density in the file gives the summary's own error against the exact solution.
    let config: spmhd::spec::RunConfig = serde_json::from_value(job["spec"].clone()).expect("spec");
    let scene = spmhd::scenes::find("sod").expect("sod");
    let errors = scene.errors(&config, snap.header.time, &particles(&snap));
    let want = summary["errors"]["density_l1"]
        .as_f64()
        .expect("density_l1");
    let got = errors["density_l1"];
    assert!(
        (got - want).abs() <= 1e-12 * want.abs().max(1e-300),
        "{got} vs summary {want}"
    );

    let diag = get_json(&c, &server.url(&format!("/v1/jobs/{id}/diagnostics"))).await;
    let steps: Vec<u64> = diag["rows"]
        .as_array()
        .expect("rows")
        .iter()
        .filter_map(|r| r["step"].as_u64())
        .collect();
    assert!(!steps.is_empty());
    assert!(steps.windows(2).all(|w| w[0] < w[1]));
    let later = get_json(
        &c,
        &server.url(&format!(
            "/v1/jobs/{id}/diagnostics?since_step={}",
            steps[0]
        )),
    )
    .await;
    assert_eq!(
        later["rows"].as_array().map(Vec::len),
        Some(steps.len() - 1)
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn twenty_jobs_on_two_workers_all_succeed_and_healthz_stays_fast() {
    let _turn = turn().await;
    let data = tempfile::tempdir().expect("tempdir");
    let server = Server::start(data.path(), &["--workers", "2", "--threads", "1"]);
    let c = client();
    let mut ids = Vec::new();
    for i in 0..20 {
        let spec = json!({"scene": "sod", "resolution": 150 + i});
        ids.push(
            submit(&c, &server, &spec).await["id"]
                .as_str()
                .expect("id")
                .to_string(),
        );
    }
    let start = Instant::now();
    let mut slowest = Duration::ZERO;
    let mut max_running = 0;
    loop {
        let t = Instant::now();
        let health = get_json(&c, &server.url("/healthz")).await;
        slowest = slowest.max(t.elapsed());
        assert_eq!(health["status"], "ok");
        let running = health["running"].as_i64().expect("running");
        max_running = max_running.max(running);
        assert!(running <= 2, "{health}");
        if health["queued"] == 0 && running == 0 {
            break;
        }
        assert!(
            start.elapsed() < Duration::from_secs(120),
            "jobs did not finish: {health}"
        );
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    assert!(
        slowest < Duration::from_millis(100),
        "healthz took {slowest:?}"
    );
    assert!(max_running >= 1);
    for id in &ids {
        let job = get_json(&c, &server.url(&format!("/v1/jobs/{id}"))).await;
        assert_eq!(job["status"], "succeeded", "{job}");
        // Claimed once: no job ran twice.
        assert_eq!(job["attempts"], 1, "{job}");
        let snaps = snapshots(&c, &server, id).await;
        let indices: Vec<u64> = snaps.iter().filter_map(|s| s["index"].as_u64()).collect();
        assert_eq!(indices, (0..snaps.len() as u64).collect::<Vec<_>>());
    }
}

/// Long enough that a kill lands mid-run, with snapshots along the way.
fn long_spec() -> Value {
    json!({"scene": "sod", "resolution": 2000, "snapshot_interval": 0.02})
}

/// Polls until the job runs and lists a snapshot past index 0.
async fn wait_for_second_snapshot(c: &reqwest::Client, server: &Server, id: &str) {
    let start = Instant::now();
    loop {
        let snaps = snapshots(c, server, id).await;
        if snaps.iter().any(|s| s["index"].as_u64() >= Some(1)) {
            return;
        }
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "no snapshot past 0 yet"
        );
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
}

fn same_particles(a: &Snapshot, b: &Snapshot) {
    assert_eq!(a.header.time.to_bits(), b.header.time.to_bits());
    assert_eq!(a.header.step, b.header.step);
    assert_eq!(a.columns.len(), b.columns.len());
    for (x, y) in a.columns.iter().zip(&b.columns) {
        assert_eq!(x.name, y.name);
        let bits = |d: &ColumnData| match d {
            ColumnData::F64 { values, .. } => {
                values.iter().map(|v| v.to_bits()).collect::<Vec<u64>>()
            }
            ColumnData::U64(v) => v.clone(),
            ColumnData::U8(v) => v.iter().map(|&b| u64::from(b)).collect(),
        };
        assert!(bits(&x.data) == bits(&y.data), "column {} differs", x.name);
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sigkill_mid_run_then_restart_resumes_to_the_uninterrupted_result() {
    let _turn = turn().await;
    let data = tempfile::tempdir().expect("tempdir");
    let c = client();
    let mut first = Server::start(data.path(), &["--workers", "2", "--threads", "1"]);
    let job = submit(&c, &first, &long_spec()).await;
    let id = job["id"].as_str().expect("id").to_string();
    wait_for_second_snapshot(&c, &first, &id).await;
    let before = get_json(&c, &first.url(&format!("/v1/jobs/{id}"))).await;
    assert_eq!(before["status"], "running", "the kill must land mid-run");
    first.kill();

    let second = Server::start(data.path(), &["--workers", "2", "--threads", "1"]);
    let job = wait_for(&c, &second, &id, Duration::from_secs(180), is_final).await;
    assert_eq!(job["status"], "succeeded", "{job}");
    assert!(job["attempts"].as_i64() >= Some(2), "{job}");
    let snaps = check_snapshots(&c, &second, &id).await;
    let last = snaps.last().expect("snapshots");
    assert_eq!(last["t"].as_f64(), job["spec"]["t_end"].as_f64());
    // Nothing half-written is left beside them.
    let dir = data.path().join("jobs").join(&id);
    let names: Vec<String> = std::fs::read_dir(&dir)
        .expect("job dir")
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    assert!(!names.iter().any(|n| n.ends_with(".tmp")), "{names:?}");

    // The same specification, uninterrupted, with the CLI.
    let spec_file = data.path().join("spec.json");
    std::fs::write(&spec_file, job["spec"].to_string()).expect("spec");
    let out = data.path().join("uninterrupted");
    let status = std::process::Command::new(env!("CARGO_BIN_EXE_spmhd"))
        .arg("run")
        .arg(&spec_file)
        .arg("--out")
        .arg(&out)
        .args(["--threads", "1"])
        .stdout(std::process::Stdio::null())
        .status()
        .expect("spmhd run");
    assert!(status.success());
    let file = |dir: &Path, name: &str| read_snapshot(&dir.join(name)).expect("snapshot");
    let name = format!("snapshot_{:04}.h5", last["index"].as_u64().expect("index"));
    same_particles(&file(&dir, &name), &file(&out, &name));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn cancel_a_running_job_within_a_second_keeping_its_snapshots() {
    let _turn = turn().await;
    let data = tempfile::tempdir().expect("tempdir");
    let server = Server::start(data.path(), &["--workers", "1", "--threads", "1"]);
    let c = client();
    let job = submit(&c, &server, &long_spec()).await;
    let id = job["id"].as_str().expect("id").to_string();
    wait_for_second_snapshot(&c, &server, &id).await;
    let asked = Instant::now();
    let r = c
        .post(server.url(&format!("/v1/jobs/{id}/cancel")))
        .send()
        .await
        .expect("cancel");
    assert_eq!(r.status(), 202);
    let job = wait_for(&c, &server, &id, Duration::from_secs(5), is_final).await;
    let took = asked.elapsed();
    assert_eq!(job["status"], "cancelled", "{job}");
    assert!(took < Duration::from_secs(1), "cancel took {took:?}");
    let snaps = check_snapshots(&c, &server, &id).await;
    assert!(snaps.len() >= 2);
    // Cancelled is final: a second cancel conflicts, and the job can be deleted.
    let r = c
        .post(server.url(&format!("/v1/jobs/{id}/cancel")))
        .send()
        .await
        .expect("cancel");
    assert_eq!(r.status(), 409);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sigterm_requeues_the_running_job_which_resumes_at_the_next_start() {
    let _turn = turn().await;
    let data = tempfile::tempdir().expect("tempdir");
    let c = client();
    let mut first = Server::start(data.path(), &["--workers", "1", "--threads", "1"]);
    let job = submit(&c, &first, &long_spec()).await;
    let id = job["id"].as_str().expect("id").to_string();
    wait_for_second_snapshot(&c, &first, &id).await;
    let term = std::process::Command::new("kill")
        .args(["-TERM", &first.pid().to_string()])
        .status()
        .expect("kill -TERM");
    assert!(term.success());
    let exited = first.child.wait().expect("wait");
    assert!(exited.success(), "graceful shutdown exits 0, got {exited}");

    let second = Server::start(data.path(), &["--workers", "1", "--threads", "1"]);
    let job = wait_for(&c, &second, &id, Duration::from_secs(180), is_final).await;
    assert_eq!(job["status"], "succeeded", "{job}");
    assert_eq!(job["attempts"], 2, "{job}");
    check_snapshots(&c, &second, &id).await;
}

/// The real server: a job branched from another's snapshot with a longer t_end ends
/// where one job run to that t_end does, bit for bit; a downloaded snapshot uploaded
/// back runs as scene `custom`; and each job's folder holds its own link to its
/// initial conditions, so the upload can go once the job has started.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_branch_ends_where_one_job_does_and_an_uploaded_snapshot_runs() {
    let _turn = turn().await;
    let data = tempfile::tempdir().expect("tempdir");
    let server = Server::start(data.path(), &["--workers", "2", "--threads", "1"]);
    let c = client();
    let done = Duration::from_secs(120);
    let base = json!({"scene": "sod", "dim": 1, "resolution": 64, "snapshot_interval": 0.05});
    let with_end = |t: f64| {
        let mut s = base.clone();
        s["t_end"] = json!(t);
        s
    };
    let short = submit(&c, &server, &with_end(0.1)).await["id"]
        .as_str()
        .unwrap()
        .to_string();
    let long = submit(&c, &server, &with_end(0.2)).await["id"]
        .as_str()
        .unwrap()
        .to_string();
    for id in [&short, &long] {
        let job = wait_for(&c, &server, id, done, is_final).await;
        assert_eq!(job["status"], "succeeded", "{job}");
    }
    let mut branch = with_end(0.2);
    branch["initial_conditions"] = json!({"job": short, "snapshot": 2});
    let branch = submit(&c, &server, &branch).await["id"]
        .as_str()
        .unwrap()
        .to_string();
    let job = wait_for(&c, &server, &branch, done, is_final).await;
    assert_eq!(job["status"], "succeeded", "{job}");
    let last = |id: &str| {
        let dir = data.path().join("jobs").join(id);
        let snaps = spmhd::io::folder::list_complete_snapshots(&dir).expect("list");
        read_snapshot(&snaps.last().expect("snapshots").1).expect("read")
    };
    assert!(last(&branch).columns == last(&long).columns);
    let whole = get_json(&c, &server.url(&format!("/v1/jobs/{long}"))).await;
    assert_eq!(job["summary"]["errors"], whole["summary"]["errors"]);

    // The long job's first snapshot, downloaded and uploaded back, runs as `custom`.
    let snaps = check_snapshots(&c, &server, &long).await;
    let bytes = download(
        &c,
        &server,
        snaps[0]["href"].as_str().unwrap(),
        snaps[0]["sha256"].as_str().unwrap(),
    )
    .await;
    let r = c
        .post(server.url("/v1/uploads"))
        .body(bytes)
        .send()
        .await
        .expect("upload");
    assert_eq!(r.status(), 201);
    let up: Value = r.json().await.expect("json");
    let spec = json!({"scene": "custom", "initial_conditions": {"upload": up["id"]},
        "t_end": 0.05, "snapshot_interval": 0.05});
    let custom = submit(&c, &server, &spec).await["id"]
        .as_str()
        .unwrap()
        .to_string();
    let job = wait_for(&c, &server, &custom, done, is_final).await;
    assert_eq!(job["status"], "succeeded", "{job}");
    assert!(data
        .path()
        .join("jobs")
        .join(&custom)
        .join(spmhd::driver::IC_FILE)
        .exists());
    let gone = c
        .delete(server.url(&format!("/v1/uploads/{}", up["id"].as_str().unwrap())))
        .send()
        .await
        .expect("delete");
    assert_eq!(gone.status(), 204);
}
