//! The job store: jobs, their diagnostics rows and their snapshots, in SQLite.
//!
//! **Architecture Invariant**: all SQL of the service lives in this module (the queries in
//! `jobs.rs`); callers see [`Store`]'s methods and the types of [`models`]. A PostgreSQL
//! store shared by many worker hosts would implement the same methods; the lease columns
//! (`lease_owner`, `lease_expires_at`) are there so that one host can take over another's
//! expired job.
//!
//! Depends on `driver` (for its record types) and `spec`; never on the API or the engine.

mod jobs;
pub mod models;
mod tokens;
mod uploads;

use std::path::Path;
use std::str::FromStr;
use std::time::Duration;

use sqlx::sqlite::{SqliteConnectOptions, SqliteJournalMode, SqlitePoolOptions, SqliteSynchronous};
use sqlx::SqlitePool;

pub use jobs::MAX_CRASHES;
pub use models::{
    CancelState, Counts, Created, Cursor, Deleted, Ending, Job, JobError, JobPage, JobStatus,
    Lease, ListQuery, Orphans, Recovered, Snapshot, Usage,
};
pub use tokens::{Token, TokenRecord};
pub use uploads::{Upload, UploadDeleted};

#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    /// The database failed or could not be reached.
    #[error("database: {0}")]
    Db(#[from] sqlx::Error),
    #[error("database migration: {0}")]
    Migrate(#[from] sqlx::migrate::MigrateError),
    /// A stored value could not be read back (a JSON column that does not parse).
    #[error("corrupt row: {0}")]
    Corrupt(String),
    #[error("{0}")]
    Encode(String),
}

/// The SQLite job store. Cheap to clone (a pool handle).
#[derive(Debug, Clone)]
pub struct Store {
    pool: SqlitePool,
}

/// Unix milliseconds now.
pub fn now_ms() -> i64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_millis() as i64)
}

impl Store {
    /// Opens (creating if missing) the database file at `path` in WAL mode and runs the
    /// migrations of `migrations/`.
    pub async fn open(path: &Path) -> Result<Store, StoreError> {
        let options = SqliteConnectOptions::from_str("sqlite:")?
            .filename(path)
            .create_if_missing(true)
            .journal_mode(SqliteJournalMode::Wal)
            // WAL + NORMAL survives a killed process (only power loss can drop the
            // last commits), and keeps the many small progress writes cheap.
            .synchronous(SqliteSynchronous::Normal)
            .busy_timeout(Duration::from_secs(10))
            .foreign_keys(true);
        let pool = SqlitePoolOptions::new()
            .max_connections(8)
            .connect_with(options)
            .await?;
        sqlx::migrate!("./migrations").run(&pool).await?;
        Ok(Store { pool })
    }

    /// Closes the pool, waiting for connections to be returned.
    pub async fn close(&self) {
        self.pool.close().await;
    }
}
