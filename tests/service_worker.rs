//! The worker pool over a fake runner (no physics): failures, at-most-once claims,
//! shutdown and resume, and a live SSE stream through the router.

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use axum::body::Body;
use axum::http::Request;
use http_body_util::BodyExt;
use tower::ServiceExt;

use spmhd::api::{self, AppState};
use spmhd::driver::{
    Budget, DiagnosticsRow, Event, Flow, Observer, Outcome, Progress, RunError, SnapshotRecord,
    Start, Summary,
};
use spmhd::engine::EngineError;
use spmhd::spec::{Limits, RunConfig, RunSpec};
use spmhd::store::{JobStatus, Store};
use spmhd::worker::{EventHub, JobRunner, WorkerConfig, WorkerHandle};

/// Runs `config.resolution` fake steps of `step` each, a snapshot every 5 steps.
#[derive(Default)]
struct FakeRunner {
    step: Duration,
    /// Fail with an engine error at this step.
    fail_at: Option<u64>,
    /// Jobs (by folder) running now, and the most at once.
    active: Mutex<Vec<PathBuf>>,
    max_active: Mutex<usize>,
    /// Every run: folder and start.
    runs: Mutex<Vec<(PathBuf, Start)>>,
    overlapping: Mutex<bool>,
}

impl FakeRunner {
    fn snapshot(dir: &Path, index: u32, t: f64) -> SnapshotRecord {
        let file = format!("snapshot_{index:04}.h5");
        let bytes = format!("fake snapshot {index} at {t}").into_bytes();
        let tmp = dir.join(format!(".{file}.tmp"));
        std::fs::write(&tmp, &bytes).expect("write");
        std::fs::rename(&tmp, dir.join(&file)).expect("rename");
        use sha2::Digest;
        SnapshotRecord {
            index,
            t_bits: t.to_bits(),
            file,
            bytes: bytes.len() as u64,
            sha256: hex::encode(sha2::Sha256::digest(&bytes)),
        }
    }

    fn steps(
        &self,
        config: &RunConfig,
        dir: &Path,
        observer: &mut dyn Observer,
    ) -> Result<Outcome, RunError> {
        let n = u64::from(config.resolution);
        let t_of = |step: u64| config.t_end * step as f64 / n as f64;
        observer.event(Event::Snapshot(Self::snapshot(dir, 0, 0.0)));
        for step in 1..=n {
            std::thread::sleep(self.step);
            if self.fail_at == Some(step) {
                return Err(RunError::Engine(EngineError {
                    step,
                    particle: Some(42),
                    message: "non-finite density".into(),
                }));
            }
            let t = t_of(step);
            let row = DiagnosticsRow {
                step,
                t,
                dt: t_of(1),
                n_active: 10,
                e_kin: 1.0,
                e_int: 1.0,
                e_mag: 0.0,
                e_pot: None,
                e_tot: 2.0,
                momentum: [0.0; 3],
                angular_momentum: [0.0; 3],
                divb_mean: None,
                divb_max: None,
                wall_s: 0.0,
            };
            let mut flow = observer.event(Event::Diagnostics(row));
            if step % 5 == 0 {
                flow = observer.event(Event::Snapshot(Self::snapshot(dir, (step / 5) as u32, t)));
            }
            let progress = Progress {
                t,
                t_end: config.t_end,
                step,
                fraction: step as f64 / n as f64,
                eta_s: None,
            };
            if observer.event(Event::Progress(progress)) == Flow::Stop || flow == Flow::Stop {
                return Ok(Outcome::Stopped { step, t });
            }
        }
        Ok(Outcome::Finished(Summary {
            scene: config.scene.clone(),
            dim: config.dim,
            n_particles: 10,
            steps: n,
            particle_steps: 10 * n,
            wall_s: 0.0,
            t_end: config.t_end,
            errors: BTreeMap::from([("density_l1".to_string(), 0.01)]),
            conservation: BTreeMap::new(),
            not_conserved: BTreeMap::new(),
            initial_conditions: None,
        }))
    }
}

impl JobRunner for FakeRunner {
    fn run(
        &self,
        config: &RunConfig,
        dir: &Path,
        start: Start,
        observer: &mut dyn Observer,
        _budget: &Budget,
    ) -> Result<Outcome, RunError> {
        assert!(
            rayon::current_thread_index().is_some(),
            "runs inside the worker's rayon pool"
        );
        self.runs
            .lock()
            .expect("runs")
            .push((dir.to_path_buf(), start));
        {
            let mut active = self.active.lock().expect("active");
            if active.iter().any(|d| d == dir) {
                *self.overlapping.lock().expect("overlap") = true;
            }
            active.push(dir.to_path_buf());
            let mut max = self.max_active.lock().expect("max");
            *max = (*max).max(active.len());
        }
        let result = self.steps(config, dir, observer);
        self.active.lock().expect("active").retain(|d| d != dir);
        result
    }
}

struct Rig {
    dir: tempfile::TempDir,
    store: Store,
}

impl Rig {
    async fn new() -> Rig {
        let dir = tempfile::tempdir().expect("tempdir");
        let store = Store::open(&dir.path().join("spmhd.sqlite"))
            .await
            .expect("store");
        Rig { dir, store }
    }

    fn worker(&self, runner: Arc<FakeRunner>, workers: usize) -> WorkerHandle {
        let config = WorkerConfig::new(self.dir.path().join("jobs"), workers, 1);
        let w = WorkerHandle::new(self.store.clone(), EventHub::default(), runner, config);
        w.start().expect("start");
        w
    }
}

fn config(steps: u32) -> RunConfig {
    let spec = RunSpec {
        scene: "sod".into(),
        resolution: Some(steps),
        ..Default::default()
    };
    spec.resolve(&Limits::default()).expect("config")
}

async fn wait_status(
    store: &Store,
    id: &str,
    timeout: Duration,
    want: impl Fn(JobStatus) -> bool,
) -> spmhd::store::Job {
    let start = Instant::now();
    loop {
        let job = store.get_job(id).await.expect("get").expect("job");
        if want(job.status) {
            return job;
        }
        assert!(
            start.elapsed() < timeout,
            "job {id} is still {}",
            job.status
        );
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_engine_failure_ends_failed_naming_step_and_particle_and_keeps_snapshots() {
    let rig = Rig::new().await;
    let runner = Arc::new(FakeRunner {
        fail_at: Some(12),
        ..Default::default()
    });
    let worker = rig.worker(runner, 1);
    let job = worker.submit(&config(20), None).await.expect("submit");
    let job = wait_status(
        &rig.store,
        &job.id,
        Duration::from_secs(10),
        JobStatus::is_final,
    )
    .await;
    assert_eq!(job.status, JobStatus::Failed);
    let error = job.error.expect("error");
    assert_eq!(
        (error.code.as_str(), error.step, error.particle),
        ("engine", Some(12), Some(42))
    );
    assert!(error.message.contains("non-finite"));
    let snaps = rig.store.list_snapshots(&job.id).await.expect("snapshots");
    assert_eq!(
        snaps.iter().map(|s| s.index).collect::<Vec<_>>(),
        vec![0, 1, 2]
    );
    let rows = rig
        .store
        .list_diagnostics(&job.id, None, u32::MAX)
        .await
        .expect("rows");
    assert_eq!(rows.len(), 11);
    worker.shutdown(Duration::from_secs(5)).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn many_jobs_are_each_claimed_once_and_run_at_most_n_at_once() {
    let rig = Rig::new().await;
    let runner = Arc::new(FakeRunner {
        step: Duration::from_millis(1),
        ..Default::default()
    });
    let worker = rig.worker(runner.clone(), 3);
    let mut ids = Vec::new();
    for _ in 0..15 {
        ids.push(worker.submit(&config(10), None).await.expect("submit").id);
    }
    for id in &ids {
        let job = wait_status(&rig.store, id, Duration::from_secs(30), JobStatus::is_final).await;
        assert_eq!(job.status, JobStatus::Succeeded);
        assert_eq!(job.attempts, 1);
        assert_eq!(job.progress.map(|p| p.fraction), Some(1.0));
        assert!(job.summary.is_some());
    }
    let runs = runner.runs.lock().expect("runs").clone();
    assert_eq!(runs.len(), 15, "each job runs exactly once");
    let mut per_dir: HashMap<PathBuf, usize> = HashMap::new();
    for (dir, start) in runs {
        assert_eq!(start, Start::Fresh);
        *per_dir.entry(dir).or_default() += 1;
    }
    assert!(per_dir.values().all(|&n| n == 1));
    assert!(!*runner.overlapping.lock().expect("overlap"));
    assert!(*runner.max_active.lock().expect("max") <= 3);
    worker.shutdown(Duration::from_secs(5)).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_shutdown_requeues_a_running_job_and_the_next_instance_resumes_it() {
    let rig = Rig::new().await;
    let slow = Arc::new(FakeRunner {
        step: Duration::from_millis(20),
        ..Default::default()
    });
    let first = rig.worker(slow.clone(), 1);
    let job = first.submit(&config(100), None).await.expect("submit");
    let start = Instant::now();
    while rig
        .store
        .list_snapshots(&job.id)
        .await
        .expect("snaps")
        .len()
        < 2
    {
        assert!(start.elapsed() < Duration::from_secs(10));
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    first.shutdown(Duration::from_secs(5)).await;
    let stopped = rig.store.get_job(&job.id).await.expect("get").expect("job");
    assert_eq!(stopped.status, JobStatus::Queued, "requeued, not cancelled");
    let kept = rig.store.list_snapshots(&job.id).await.expect("snaps");
    assert!(kept.len() >= 2);

    // A complete file the store never recorded (a kill between rename and insert) is
    // removed before resuming, so the run restarts from what the store lists.
    let dir = rig.dir.path().join("jobs").join(&job.id);
    std::fs::write(dir.join("snapshot_0099.h5"), b"unrecorded").expect("write");

    let fast = Arc::new(FakeRunner::default());
    let second = rig.worker(fast.clone(), 1);
    let done = wait_status(
        &rig.store,
        &job.id,
        Duration::from_secs(10),
        JobStatus::is_final,
    )
    .await;
    assert_eq!(done.status, JobStatus::Succeeded);
    assert_eq!(done.attempts, 2);
    assert_eq!(fast.runs.lock().expect("runs")[0].1, Start::Resume);
    assert!(!dir.join("snapshot_0099.h5").exists());
    let snaps = rig.store.list_snapshots(&job.id).await.expect("snaps");
    assert_eq!(
        snaps.iter().map(|s| s.index).collect::<Vec<_>>(),
        (0..=20).collect::<Vec<u32>>()
    );
    second.shutdown(Duration::from_secs(5)).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_live_event_stream_carries_every_kind_and_ends_after_the_final_status() {
    let rig = Rig::new().await;
    let runner = Arc::new(FakeRunner {
        step: Duration::from_millis(5),
        ..Default::default()
    });
    // Not started yet: subscribe while the job is queued, then start the workers.
    let config_w = WorkerConfig::new(rig.dir.path().join("jobs"), 1, 1);
    let worker = WorkerHandle::new(rig.store.clone(), EventHub::default(), runner, config_w);
    let router = api::router(AppState::new(worker.clone(), Limits::default()));
    let job = worker.submit(&config(20), None).await.expect("submit");
    let req = Request::get(format!("/v1/jobs/{}/events", job.id))
        .body(Body::empty())
        .expect("req");
    let response = router.oneshot(req).await.expect("response");
    assert_eq!(response.status(), 200);
    worker.start().expect("start");
    let body = tokio::time::timeout(Duration::from_secs(10), response.into_body().collect())
        .await
        .expect("the stream ends")
        .expect("body")
        .to_bytes();
    let text = String::from_utf8_lossy(&body);
    let events: Vec<&str> = text
        .lines()
        .filter_map(|l| l.strip_prefix("event: "))
        .collect();
    assert_eq!(events.first(), Some(&"status"));
    for kind in ["progress", "diagnostics", "snapshot"] {
        assert!(events.contains(&kind), "no {kind} in {events:?}");
    }
    assert_eq!(events.last(), Some(&"status"));
    let last_data = text
        .lines()
        .filter_map(|l| l.strip_prefix("data: "))
        .next_back()
        .expect("data");
    let last: serde_json::Value = serde_json::from_str(last_data).expect("json");
    assert_eq!(last["status"], "succeeded");
    worker.shutdown(Duration::from_secs(5)).await;
}
