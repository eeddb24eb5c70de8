//! What the store holds, in the types the rest of the service uses. Rows are read with
//! `FromRow` into `*Row` structs (SQLite's own types) and converted here, so that no
//! caller ever sees a JSON column as text.

use serde::{Deserialize, Serialize};

use crate::records::{DiagnosticsRow, Progress, SnapshotRecord};
use crate::spec::RunConfig;

use super::StoreError;

/// A job's life: `queued -> running -> succeeded | failed | cancelled`; a running job
/// whose server stopped goes back to `queued` and resumes from its last snapshot.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum JobStatus {
    Queued,
    Running,
    Succeeded,
    Failed,
    Cancelled,
}

impl JobStatus {
    pub const ALL: [JobStatus; 5] = [
        JobStatus::Queued,
        JobStatus::Running,
        JobStatus::Succeeded,
        JobStatus::Failed,
        JobStatus::Cancelled,
    ];

    pub fn as_str(self) -> &'static str {
        match self {
            JobStatus::Queued => "queued",
            JobStatus::Running => "running",
            JobStatus::Succeeded => "succeeded",
            JobStatus::Failed => "failed",
            JobStatus::Cancelled => "cancelled",
        }
    }

    /// Whether the job will never change again.
    pub fn is_final(self) -> bool {
        matches!(
            self,
            JobStatus::Succeeded | JobStatus::Failed | JobStatus::Cancelled
        )
    }
}

impl std::str::FromStr for JobStatus {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        JobStatus::ALL
            .into_iter()
            .find(|st| st.as_str() == s)
            .ok_or_else(|| {
                let names: Vec<&str> = JobStatus::ALL.iter().map(|s| s.as_str()).collect();
                format!("unknown status '{s}'; one of {}", names.join(", "))
            })
    }
}

impl std::fmt::Display for JobStatus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// Why a job failed. `step` and `particle` are set for engine failures.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JobError {
    pub code: String,
    pub message: String,
    #[serde(default)]
    pub step: Option<u64>,
    #[serde(default)]
    pub particle: Option<u64>,
}

/// A job as the service sees it.
#[derive(Debug, Clone, PartialEq)]
pub struct Job {
    pub id: String,
    pub seq: i64,
    pub status: JobStatus,
    pub spec: RunConfig,
    pub progress: Option<Progress>,
    /// Unix milliseconds.
    pub created_at: i64,
    pub started_at: Option<i64>,
    pub finished_at: Option<i64>,
    pub error: Option<JobError>,
    /// `summary.json`, kept as JSON so that a newer driver's extra fields survive.
    pub summary: Option<serde_json::Value>,
    pub cancel_requested: bool,
    /// Times claimed; above 1 the job resumes from its last snapshot.
    pub attempts: i64,
    pub lease_owner: Option<String>,
    pub lease_expires_at: Option<i64>,
    /// The token that submitted it; `None` on a server without tokens.
    pub owner: Option<String>,
    /// Times its process died while it ran (see `MAX_CRASHES`).
    pub crashes: i64,
}

#[derive(Debug, sqlx::FromRow)]
pub(super) struct JobRow {
    pub id: String,
    pub seq: i64,
    pub status: String,
    pub spec: String,
    pub progress: Option<String>,
    pub created_at: i64,
    pub started_at: Option<i64>,
    pub finished_at: Option<i64>,
    pub error: Option<String>,
    pub summary: Option<String>,
    pub cancel_requested: bool,
    pub attempts: i64,
    pub lease_owner: Option<String>,
    pub lease_expires_at: Option<i64>,
    pub owner: Option<String>,
    pub crashes: i64,
}

fn json<T: serde::de::DeserializeOwned>(column: &str, text: &str) -> Result<T, StoreError> {
    serde_json::from_str(text).map_err(|e| StoreError::Corrupt(format!("{column}: {e}")))
}

impl TryFrom<JobRow> for Job {
    type Error = StoreError;
    fn try_from(r: JobRow) -> Result<Job, StoreError> {
        Ok(Job {
            status: r.status.parse().map_err(StoreError::Corrupt)?,
            spec: json("spec", &r.spec)?,
            progress: r
                .progress
                .as_deref()
                .map(|p| json("progress", p))
                .transpose()?,
            error: r.error.as_deref().map(|e| json("error", e)).transpose()?,
            summary: r
                .summary
                .as_deref()
                .map(|s| json("summary", s))
                .transpose()?,
            id: r.id,
            seq: r.seq,
            created_at: r.created_at,
            started_at: r.started_at,
            finished_at: r.finished_at,
            cancel_requested: r.cancel_requested,
            attempts: r.attempts,
            lease_owner: r.lease_owner,
            lease_expires_at: r.lease_expires_at,
            owner: r.owner,
            crashes: r.crashes,
        })
    }
}

/// One stored snapshot: complete on disk (it was renamed into place before it was reported).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Snapshot {
    pub index: u32,
    pub t_bits: u64,
    /// File name inside the job's folder.
    pub path: String,
    pub bytes: u64,
    pub sha256: String,
}

impl Snapshot {
    pub fn t(&self) -> f64 {
        f64::from_bits(self.t_bits)
    }
}

impl From<&SnapshotRecord> for Snapshot {
    fn from(r: &SnapshotRecord) -> Snapshot {
        Snapshot {
            index: r.index,
            t_bits: r.t_bits,
            path: r.file.clone(),
            bytes: r.bytes,
            sha256: r.sha256.clone(),
        }
    }
}

#[derive(Debug, sqlx::FromRow)]
pub(super) struct SnapshotRow {
    pub idx: i64,
    pub t_bits: i64,
    pub path: String,
    pub bytes: i64,
    pub sha256: String,
}

impl From<SnapshotRow> for Snapshot {
    fn from(r: SnapshotRow) -> Snapshot {
        Snapshot {
            index: r.idx as u32,
            // Stored bit-for-bit: SQLite integers are signed.
            t_bits: r.t_bits as u64,
            path: r.path,
            bytes: r.bytes as u64,
            sha256: r.sha256,
        }
    }
}

#[derive(Debug, sqlx::FromRow)]
pub(super) struct DiagnosticsDbRow {
    pub row: String,
}

impl TryFrom<DiagnosticsDbRow> for DiagnosticsRow {
    type Error = StoreError;
    fn try_from(r: DiagnosticsDbRow) -> Result<DiagnosticsRow, StoreError> {
        json("diagnostics.row", &r.row)
    }
}

/// A page of a job list, newest first.
#[derive(Debug, Clone)]
pub struct JobPage {
    pub jobs: Vec<Job>,
    /// Pass back as `cursor` for the next page; `None` on the last page.
    pub next_cursor: Option<String>,
}

/// What to list.
#[derive(Debug, Clone, Default)]
pub struct ListQuery {
    pub status: Option<JobStatus>,
    /// Only the jobs of this owner (`Some(None)`: those without one); `None`: all jobs.
    pub owner: Option<Option<String>>,
    pub limit: u32,
    /// An opaque cursor from an earlier page.
    pub cursor: Option<Cursor>,
}

/// Where a page starts: jobs older than `before_seq`. Opaque to clients.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Cursor {
    pub(super) before_seq: i64,
}

impl Cursor {
    pub fn encode(&self) -> String {
        format!("j{:x}", self.before_seq)
    }

    /// `None` for anything not made by [`Cursor::encode`].
    pub fn decode(s: &str) -> Option<Cursor> {
        let hex = s.strip_prefix('j')?;
        let before_seq = i64::from_str_radix(hex, 16).ok().filter(|&n| n > 0)?;
        Some(Cursor { before_seq })
    }
}

/// Queue depth for `/healthz`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct Counts {
    pub queued: i64,
    pub running: i64,
}

/// What `create_job_within` did.
#[derive(Debug, Clone, PartialEq)]
pub enum Created {
    Job(Box<Job>),
    /// The queue as a whole is full.
    QueueFull,
    /// The owner has as many jobs queued as its quota allows.
    OwnerQueueFull,
    /// The upload or job its `initial_conditions` name was deleted after it was checked.
    SourceGone,
}

/// What one owner holds, for quotas and `/v1/limits`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct Usage {
    pub jobs_queued: i64,
    pub jobs_running: i64,
    /// Bytes of the owner's jobs' snapshots.
    pub bytes: i64,
}

/// Which running jobs [`super::Store::recover_running`] takes back.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Orphans {
    /// Every running job: at the start of the one server of a single-host store.
    All,
    /// Those whose lease has expired: their host stopped renewing it.
    LeaseExpired,
}

/// What `recover_running` did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Recovered {
    pub requeued: u64,
    /// Failed with code `crashed`.
    pub failed: u64,
}

/// How a job ends, as the worker reports it.
#[derive(Debug, Clone)]
pub enum Ending {
    Succeeded { summary: serde_json::Value },
    Failed { error: JobError },
    Cancelled,
}

/// What `delete_finished` found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Deleted {
    Deleted,
    NotFound,
    NotFinished(JobStatus),
    /// A queued or running job starts from one of its snapshots.
    InUse,
}

/// What `cancel` found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CancelState {
    /// It was queued and is now cancelled; it never starts.
    Cancelled,
    /// It is running; its worker has been asked to stop.
    Requested,
    /// It had already ended.
    AlreadyFinal(JobStatus),
    NotFound,
}

/// What a lease renewal found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Lease {
    Held {
        cancel_requested: bool,
    },
    /// Another instance took the job, or it ended: stop running it.
    Lost,
}
