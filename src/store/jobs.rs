//! The SQL of the job store: every query the service runs is in this file.

use std::time::Duration;

use crate::records::{DiagnosticsRow, Progress, SnapshotRecord};
use crate::spec::RunConfig;

use super::models::{DiagnosticsDbRow, JobRow, SnapshotRow};
use super::{
    now_ms, CancelState, Counts, Created, Cursor, Deleted, Dialect, Ending, Job, JobError, JobPage,
    JobStatus, Lease, ListQuery, Orphans, Recovered, Snapshot, Store, StoreError, Usage,
};

const JOB_COLUMNS: &str = "id, seq, status, spec, progress, created_at, started_at, \
     finished_at, error, summary, cancel_requested, attempts, lease_owner, lease_expires_at, \
     owner, crashes";

/// A job that has been running when its process died this many times is failed with
/// code `crashed` instead of being requeued again: a job that kills the process cannot
/// put the service in a crash loop.
pub const MAX_CRASHES: i64 = 2;

fn to_json<T: serde::Serialize>(value: &T) -> Result<String, StoreError> {
    serde_json::to_string(value).map_err(|e| StoreError::Encode(e.to_string()))
}

/// What a lease-renewing UPDATE ... RETURNING cancel_requested found: no row means
/// another worker holds the job now (or it is no longer running).
fn lease_from(row: Option<(bool,)>) -> Lease {
    match row {
        Some((cancel_requested,)) => Lease::Held { cancel_requested },
        None => Lease::Lost,
    }
}

fn lease_until(lease: Duration) -> i64 {
    now_ms() + lease.as_millis() as i64
}

/// A specification's initial conditions still exist: the upload or job it names (it
/// binds the specification's JSON four times). Checked in the insert itself, so that a
/// source deleted after the API checked it is not queued for a worker to miss.
fn source_exists(d: Dialect) -> String {
    let upload = d.json_field("?", "initial_conditions", "upload");
    let job = d.json_field("?", "initial_conditions", "job");
    format!(
        "({upload} IS NULL OR EXISTS (SELECT 1 FROM uploads WHERE uploads.id = {upload})) \
         AND ({job} IS NULL OR EXISTS (SELECT 1 FROM jobs AS source WHERE source.id = {job}))"
    )
}

impl Store {
    /// Queues a new job running `config`, owned by the token named `owner` (`None`: a
    /// server without tokens).
    pub async fn create_job(
        &self,
        config: &RunConfig,
        owner: Option<&str>,
    ) -> Result<Job, StoreError> {
        match self
            .create_job_within(config, owner, u32::MAX, u32::MAX)
            .await?
        {
            Created::Job(job) => Ok(*job),
            // Only with 2^32 jobs queued: an error rather than a panic.
            Created::QueueFull | Created::OwnerQueueFull => {
                Err(StoreError::Encode("the queue is full".into()))
            }
            Created::SourceGone => Err(StoreError::Encode(
                "the initial conditions named no longer exist".into(),
            )),
        }
    }

    /// Queues a job running `config` for `owner`, unless the queue already holds
    /// `max_queued` jobs, or `owner` already has `max_queued_per_owner` queued: checked
    /// and inserted in one statement, so that concurrent submissions cannot overshoot
    /// (on PostgreSQL, whose statements see the rows committed when they began, under a
    /// lock that submissions take in turn: [`Dialect::queue_lock`]).
    pub async fn create_job_within(
        &self,
        config: &RunConfig,
        owner: Option<&str>,
        max_queued: u32,
        max_queued_per_owner: u32,
    ) -> Result<Created, StoreError> {
        let id = uuid::Uuid::new_v4().to_string();
        let sql = format!(
            "INSERT INTO jobs (id, status, spec, created_at, owner) \
             SELECT ?, 'queued', ?, ?, ? \
             WHERE (SELECT COUNT(*) FROM jobs WHERE status = 'queued') < ? \
               AND (SELECT COUNT(*) FROM jobs \
                    WHERE status = 'queued' AND owner IS NOT DISTINCT FROM ?) < ? \
               AND {} \
             RETURNING {JOB_COLUMNS}",
            source_exists(self.dialect())
        );
        let spec = to_json(config)?;
        let sql = self.sql(&sql);
        let row: Option<JobRow> = on_pool!(self, |pool| {
            let mut tx = pool.begin().await?;
            if let Some(lock) = self.dialect().queue_lock() {
                sqlx::query(lock).execute(&mut *tx).await?;
            }
            let row = sqlx::query_as(&sql)
                .bind(&id)
                .bind(&spec)
                .bind(now_ms())
                .bind(owner)
                .bind(i64::from(max_queued))
                .bind(owner)
                .bind(i64::from(max_queued_per_owner))
                .bind(&spec)
                .bind(&spec)
                .bind(&spec)
                .bind(&spec)
                .fetch_optional(&mut *tx)
                .await?;
            tx.commit().await?;
            row
        });
        if let Some(row) = row {
            return Ok(Created::Job(Box::new(row.try_into()?)));
        }
        let source_exists: Option<(bool,)> = on_pool!(self, |pool| sqlx::query_as(&self.sql(
            &format!("SELECT TRUE WHERE {}", source_exists(self.dialect()))
        ))
        .bind(&spec)
        .bind(&spec)
        .bind(&spec)
        .bind(&spec)
        .fetch_optional(pool)
        .await?);
        if source_exists.is_none() {
            return Ok(Created::SourceGone);
        }
        let usage = self.usage(owner).await?;
        Ok(if usage.jobs_queued >= i64::from(max_queued_per_owner) {
            Created::OwnerQueueFull
        } else {
            Created::QueueFull
        })
    }

    /// Whether job `id` exists, and if so the token that owns it.
    pub async fn job_owner(&self, id: &str) -> Result<Option<Option<String>>, StoreError> {
        let row: Option<(Option<String>,)> = on_pool!(self, |pool| sqlx::query_as(
            &self.sql("SELECT owner FROM jobs WHERE id = ?")
        )
        .bind(id)
        .fetch_optional(pool)
        .await?);
        Ok(row.map(|(owner,)| owner))
    }

    /// What `owner` (`None`: jobs without an owner) holds now: jobs queued and running,
    /// and the bytes of its jobs' snapshots.
    pub async fn usage(&self, owner: Option<&str>) -> Result<Usage, StoreError> {
        let (queued, running): (i64, i64) = on_pool!(self, |pool| sqlx::query_as(&self.sql(
            "SELECT COUNT(*) FILTER (WHERE status = 'queued'), \
                    COUNT(*) FILTER (WHERE status = 'running') \
             FROM jobs WHERE owner IS NOT DISTINCT FROM ? AND status IN ('queued', 'running')"
        ),)
        .bind(owner)
        .fetch_one(pool)
        .await?);
        // Snapshots of its jobs and its uploads: both are its files on the server's disk.
        let (bytes,): (i64,) = on_pool!(self, |pool| sqlx::query_as(&self.sql(
            "SELECT CAST((SELECT COALESCE(SUM(s.bytes), 0) FROM snapshots s \
                     JOIN jobs j ON j.id = s.job_id WHERE j.owner IS NOT DISTINCT FROM ?) \
                  + (SELECT COALESCE(SUM(bytes), 0) FROM uploads \
                     WHERE owner IS NOT DISTINCT FROM ?) AS BIGINT)"
        ),)
        .bind(owner)
        .bind(owner)
        .fetch_one(pool)
        .await?);
        Ok(Usage {
            jobs_queued: queued,
            jobs_running: running,
            bytes,
        })
    }

    /// Finished jobs that ended before `before_ms`, oldest first, at most `limit`.
    pub async fn finished_before(
        &self,
        before_ms: i64,
        limit: u32,
    ) -> Result<Vec<String>, StoreError> {
        let rows: Vec<(String,)> = on_pool!(self, |pool| sqlx::query_as(&self.sql(
            "SELECT id FROM jobs WHERE status IN ('succeeded', 'failed', 'cancelled') \
               AND finished_at < ? ORDER BY finished_at LIMIT ?"
        ),)
        .bind(before_ms)
        .bind(i64::from(limit))
        .fetch_all(pool)
        .await?);
        Ok(rows.into_iter().map(|(id,)| id).collect())
    }

    pub async fn get_job(&self, id: &str) -> Result<Option<Job>, StoreError> {
        let sql = format!("SELECT {JOB_COLUMNS} FROM jobs WHERE id = ?");
        let row: Option<JobRow> = on_pool!(self, |pool| sqlx::query_as(&self.sql(&sql))
            .bind(id)
            .fetch_optional(pool)
            .await?);
        row.map(Job::try_from).transpose()
    }

    /// Jobs newest first, `limit` at a time (the caller bounds it).
    pub async fn list_jobs(&self, q: &ListQuery) -> Result<JobPage, StoreError> {
        let before = q.cursor.map_or(i64::MAX, |c| c.before_seq);
        // One more than asked tells whether another page follows.
        let fetch = i64::from(q.limit) + 1;
        let sql = format!(
            "SELECT {JOB_COLUMNS} FROM jobs WHERE seq < ? AND (? IS NULL OR status = ?) \
               AND (NOT ? OR owner IS NOT DISTINCT FROM ?) ORDER BY seq DESC LIMIT ?"
        );
        let status = q.status.map(|s| s.as_str());
        let (scoped, owner) = match &q.owner {
            Some(owner) => (true, owner.as_deref()),
            None => (false, None),
        };
        let rows: Vec<JobRow> = on_pool!(self, |pool| sqlx::query_as(&self.sql(&sql))
            .bind(before)
            .bind(status)
            .bind(status)
            .bind(scoped)
            .bind(owner)
            .bind(fetch)
            .fetch_all(pool)
            .await?);
        let mut jobs = rows
            .into_iter()
            .map(Job::try_from)
            .collect::<Result<Vec<_>, _>>()?;
        let next_cursor = if jobs.len() as i64 > i64::from(q.limit) {
            jobs.truncate(q.limit as usize);
            jobs.last().map(|j| Cursor { before_seq: j.seq }.encode())
        } else {
            None
        };
        Ok(JobPage { jobs, next_cursor })
    }

    /// All jobs, of any status.
    pub async fn count_jobs(&self) -> Result<i64, StoreError> {
        let (n,): (i64,) = on_pool!(self, |pool| sqlx::query_as(
            &self.sql("SELECT COUNT(*) FROM jobs")
        )
        .fetch_one(pool)
        .await?);
        Ok(n)
    }

    pub async fn counts(&self) -> Result<Counts, StoreError> {
        let (queued, running): (i64, i64) = on_pool!(self, |pool| sqlx::query_as(&self.sql(
            "SELECT COUNT(*) FILTER (WHERE status = 'queued'), \
                    COUNT(*) FILTER (WHERE status = 'running') \
             FROM jobs WHERE status IN ('queued', 'running')"
        ),)
        .fetch_one(pool)
        .await?);
        Ok(Counts { queued, running })
    }

    /// Atomically takes the oldest queued job for `owner` (a worker instance) whose
    /// token runs fewer than `max_running_per_owner` jobs. One statement, so two workers,
    /// or two hosts, never get the same job. Running jobs whose lease expired are put
    /// back in the queue (or failed) by [`Store::recover_running`] first.
    pub async fn claim_next(
        &self,
        owner: &str,
        lease: Duration,
        max_running_per_owner: u32,
    ) -> Result<Option<Job>, StoreError> {
        let now = now_ms();
        // PostgreSQL: the subquery locks the row it picks and skips rows that another
        // worker's claim has locked, so that concurrent claims take different jobs
        // instead of queueing behind one another.
        let sql = format!(
            "UPDATE jobs SET status = 'running', lease_owner = ?, lease_expires_at = ?, \
                 started_at = COALESCE(started_at, ?), attempts = attempts + 1 \
             WHERE seq = (SELECT q.seq FROM jobs q \
                          WHERE q.status = 'queued' \
                            AND (SELECT COUNT(*) FROM jobs r WHERE r.status = 'running' \
                                 AND r.owner IS NOT DISTINCT FROM q.owner) < ? \
                          ORDER BY q.seq LIMIT 1{}) \
               AND status = 'queued' \
             RETURNING {JOB_COLUMNS}",
            self.dialect().skip_locked("q")
        );
        let row: Option<JobRow> = on_pool!(self, |pool| sqlx::query_as(&self.sql(&sql))
            .bind(owner)
            .bind(now + lease.as_millis() as i64)
            .bind(now)
            .bind(i64::from(max_running_per_owner))
            .fetch_optional(pool)
            .await?);
        row.map(Job::try_from).transpose()
    }

    /// Extends `owner`'s lease on a running job and tells whether a cancel was asked for.
    pub async fn renew_lease(
        &self,
        id: &str,
        owner: &str,
        lease: Duration,
    ) -> Result<Lease, StoreError> {
        let row: Option<(bool,)> = on_pool!(self, |pool| sqlx::query_as(&self.sql(
            "UPDATE jobs SET lease_expires_at = ? \
             WHERE id = ? AND status = 'running' AND lease_owner = ? \
             RETURNING cancel_requested"
        ),)
        .bind(lease_until(lease))
        .bind(id)
        .bind(owner)
        .fetch_optional(pool)
        .await?);
        Ok(lease_from(row))
    }

    /// Records progress; it renews the lease too, since progress proves the run is alive.
    pub async fn update_progress(
        &self,
        id: &str,
        owner: &str,
        progress: &Progress,
        lease: Duration,
    ) -> Result<Lease, StoreError> {
        let row: Option<(bool,)> = on_pool!(self, |pool| sqlx::query_as(&self.sql(
            "UPDATE jobs SET progress = ?, lease_expires_at = ? \
             WHERE id = ? AND status = 'running' AND lease_owner = ? \
             RETURNING cancel_requested"
        ),)
        .bind(to_json(progress)?)
        .bind(lease_until(lease))
        .bind(id)
        .bind(owner)
        .fetch_optional(pool)
        .await?);
        Ok(lease_from(row))
    }

    /// Stores diagnostics rows. A resumed run reports the rows after its restart point
    /// again, bitwise the same, so a row of a step already stored replaces it.
    pub async fn add_diagnostics(
        &self,
        id: &str,
        rows: &[DiagnosticsRow],
    ) -> Result<(), StoreError> {
        if rows.is_empty() {
            return Ok(());
        }
        let sql = self.sql(
            "INSERT INTO diagnostics (job_id, step, t, \"row\") VALUES (?, ?, ?, ?) \
             ON CONFLICT (job_id, step) DO UPDATE SET t = excluded.t, \"row\" = excluded.\"row\"",
        );
        let encoded = rows
            .iter()
            .map(|row| Ok((row.step as i64, row.t, to_json(row)?)))
            .collect::<Result<Vec<_>, StoreError>>()?;
        on_pool!(self, |pool| {
            let mut tx = pool.begin().await?;
            for (step, t, text) in &encoded {
                sqlx::query(&sql)
                    .bind(id)
                    .bind(step)
                    .bind(t)
                    .bind(text)
                    .execute(&mut *tx)
                    .await?;
            }
            tx.commit().await?;
        });
        Ok(())
    }

    /// Diagnostics rows with `step > since_step` (all when `None`), in step order, the
    /// first `limit` of them.
    pub async fn list_diagnostics(
        &self,
        id: &str,
        since_step: Option<u64>,
        limit: u32,
    ) -> Result<Vec<DiagnosticsRow>, StoreError> {
        let since = since_step.map_or(-1, |s| s.min(i64::MAX as u64) as i64);
        let rows: Vec<DiagnosticsDbRow> = on_pool!(self, |pool| {
            sqlx::query_as(&self.sql(
            "SELECT \"row\" FROM diagnostics WHERE job_id = ? AND step > ? ORDER BY step LIMIT ?"
        ),)
        .bind(id)
        .bind(since)
        .bind(i64::from(limit))
        .fetch_all(pool)
        .await?
        });
        rows.into_iter().map(DiagnosticsRow::try_from).collect()
    }

    /// Drops diagnostics rows later than `t` (all if `None`): what a resumed run discards.
    pub async fn truncate_diagnostics(
        &self,
        id: &str,
        after_t: Option<f64>,
    ) -> Result<(), StoreError> {
        on_pool!(self, |pool| sqlx::query(&self.sql(
            "DELETE FROM diagnostics WHERE job_id = ? AND (? IS NULL OR t > ?)"
        ))
        .bind(id)
        .bind(after_t)
        .bind(after_t)
        .execute(pool)
        .await?
        .rows_affected());
        Ok(())
    }

    /// Records a snapshot that is complete on disk. A resumed run writes the snapshots
    /// after its restart point again (bitwise the same), so an index is stored once.
    pub async fn add_snapshot(&self, id: &str, rec: &SnapshotRecord) -> Result<(), StoreError> {
        on_pool!(self, |pool| sqlx::query(&self.sql(
            "INSERT INTO snapshots (job_id, idx, t_bits, path, bytes, sha256) \
             VALUES (?, ?, ?, ?, ?, ?) \
             ON CONFLICT (job_id, idx) DO UPDATE SET t_bits = excluded.t_bits, \
               path = excluded.path, bytes = excluded.bytes, sha256 = excluded.sha256"
        ),)
        .bind(id)
        .bind(i64::from(rec.index))
        .bind(rec.t_bits as i64)
        .bind(&rec.file)
        .bind(rec.bytes as i64)
        .bind(&rec.sha256)
        .execute(pool)
        .await?
        .rows_affected());
        Ok(())
    }

    pub async fn list_snapshots(&self, id: &str) -> Result<Vec<Snapshot>, StoreError> {
        let rows: Vec<SnapshotRow> = on_pool!(self, |pool| {
            sqlx::query_as(&self.sql(
            "SELECT idx, t_bits, path, bytes, sha256 FROM snapshots WHERE job_id = ? ORDER BY idx"
        ),)
        .bind(id)
        .fetch_all(pool)
        .await?
        });
        Ok(rows.into_iter().map(Snapshot::from).collect())
    }

    pub async fn get_snapshot(&self, id: &str, index: u32) -> Result<Option<Snapshot>, StoreError> {
        let row: Option<SnapshotRow> = on_pool!(self, |pool| {
            sqlx::query_as(&self.sql(
            "SELECT idx, t_bits, path, bytes, sha256 FROM snapshots WHERE job_id = ? AND idx = ?"
        ),)
        .bind(id)
        .bind(i64::from(index))
        .fetch_optional(pool)
        .await?
        });
        Ok(row.map(Snapshot::from))
    }

    pub async fn delete_snapshot(&self, id: &str, index: u32) -> Result<(), StoreError> {
        on_pool!(self, |pool| sqlx::query(
            &self.sql("DELETE FROM snapshots WHERE job_id = ? AND idx = ?")
        )
        .bind(id)
        .bind(i64::from(index))
        .execute(pool)
        .await?
        .rows_affected());
        Ok(())
    }

    /// Ends `owner`'s running job. `false` if the job is no longer `owner`'s to end.
    pub async fn finish(&self, id: &str, owner: &str, ending: &Ending) -> Result<bool, StoreError> {
        let (status, error, summary) = match ending {
            Ending::Succeeded { summary } => (JobStatus::Succeeded, None, Some(to_json(summary)?)),
            Ending::Failed { error } => (JobStatus::Failed, Some(to_json(error)?), None),
            Ending::Cancelled => (JobStatus::Cancelled, None, None),
        };
        let done = on_pool!(self, |pool| sqlx::query(&self.sql(
            "UPDATE jobs SET status = ?, error = ?, summary = ?, finished_at = ?, \
                 lease_owner = NULL, lease_expires_at = NULL \
             WHERE id = ? AND status = 'running' AND lease_owner = ?"
        ),)
        .bind(status.as_str())
        .bind(error)
        .bind(summary)
        .bind(now_ms())
        .bind(id)
        .bind(owner)
        .execute(pool)
        .await?
        .rows_affected());
        Ok(done == 1)
    }

    /// Puts `owner`'s running job back in the queue (a shutdown): it resumes later.
    pub async fn requeue(&self, id: &str, owner: &str) -> Result<bool, StoreError> {
        let done = on_pool!(self, |pool| sqlx::query(&self.sql(
            "UPDATE jobs SET status = 'queued', lease_owner = NULL, lease_expires_at = NULL \
             WHERE id = ? AND status = 'running' AND lease_owner = ?"
        ),)
        .bind(id)
        .bind(owner)
        .execute(pool)
        .await?
        .rows_affected());
        Ok(done == 1)
    }

    /// Takes back running jobs whose process is gone: every running job (`Orphans::All`,
    /// a single-host store at start-up, where they belong to a previous instance that
    /// died) or those whose lease has expired. Each counts a crash; a job at
    /// [`MAX_CRASHES`] is failed with code `crashed`, the others are requeued to resume
    /// from their last snapshot.
    pub async fn recover_running(&self, which: Orphans) -> Result<Recovered, StoreError> {
        let now = now_ms();
        let expired_before = match which {
            Orphans::All => i64::MAX,
            Orphans::LeaseExpired => now,
        };
        let error = to_json(&JobError {
            code: "crashed".into(),
            message: format!(
                "the process running this job died {MAX_CRASHES} times while it ran; \
                 it is not retried again"
            ),
            step: None,
            particle: None,
        })?;
        let fail = self.sql(
            "UPDATE jobs SET status = 'failed', crashes = crashes + 1, error = ?, \
                 finished_at = ?, lease_owner = NULL, lease_expires_at = NULL \
             WHERE status = 'running' AND COALESCE(lease_expires_at, 0) < ? \
               AND crashes + 1 >= ?",
        );
        let requeue = self.sql(
            "UPDATE jobs SET status = 'queued', crashes = crashes + 1, \
                 lease_owner = NULL, lease_expires_at = NULL \
             WHERE status = 'running' AND COALESCE(lease_expires_at, 0) < ?",
        );
        let (failed, requeued) = on_pool!(self, |pool| {
            let mut tx = pool.begin().await?;
            let failed = sqlx::query(&fail)
                .bind(&error)
                .bind(now)
                .bind(expired_before)
                .bind(MAX_CRASHES)
                .execute(&mut *tx)
                .await?
                .rows_affected();
            let requeued = sqlx::query(&requeue)
                .bind(expired_before)
                .execute(&mut *tx)
                .await?
                .rows_affected();
            tx.commit().await?;
            (failed, requeued)
        });
        Ok(Recovered { requeued, failed })
    }

    /// Cancels a queued job at once (it never starts), or marks a running one for its
    /// worker to stop. Atomic against `claim_next`: a job is either claimed or cancelled.
    pub async fn cancel(&self, id: &str) -> Result<CancelState, StoreError> {
        let queued = on_pool!(self, |pool| sqlx::query(&self.sql(
            "UPDATE jobs SET status = 'cancelled', finished_at = ?, cancel_requested = TRUE \
             WHERE id = ? AND status = 'queued'"
        ),)
        .bind(now_ms())
        .bind(id)
        .execute(pool)
        .await?
        .rows_affected());
        if queued == 1 {
            return Ok(CancelState::Cancelled);
        }
        let running = on_pool!(self, |pool| sqlx::query(&self.sql(
            "UPDATE jobs SET cancel_requested = TRUE WHERE id = ? AND status = 'running'"
        ))
        .bind(id)
        .execute(pool)
        .await?
        .rows_affected());
        if running == 1 {
            return Ok(CancelState::Requested);
        }
        Ok(match self.get_job(id).await? {
            Some(job) => CancelState::AlreadyFinal(job.status),
            None => CancelState::NotFound,
        })
    }

    pub async fn cancel_requested(&self, id: &str) -> Result<bool, StoreError> {
        let row: Option<(bool,)> = on_pool!(self, |pool| sqlx::query_as(
            &self.sql("SELECT cancel_requested FROM jobs WHERE id = ?")
        )
        .bind(id)
        .fetch_optional(pool)
        .await?);
        Ok(row.is_some_and(|(c,)| c))
    }

    /// Deletes a finished job with its rows (the caller removes its files), unless a
    /// queued or running job starts from one of its snapshots: one statement, as for
    /// uploads, so that no branch can be queued between the check and the delete.
    pub async fn delete_finished(&self, id: &str) -> Result<Deleted, StoreError> {
        let done = on_pool!(self, |pool| sqlx::query(&self.sql(&format!(
            "DELETE FROM jobs WHERE id = ? AND status IN ('succeeded', 'failed', 'cancelled') \
             AND NOT EXISTS (SELECT 1 FROM jobs AS branch \
               WHERE branch.status IN ('queued', 'running') \
               AND {} = ?)",
            self.dialect().json_field("branch.spec", "initial_conditions", "job")
        )),)
        .bind(id)
        .bind(id)
        .execute(pool)
        .await?
        .rows_affected());
        if done == 1 {
            return Ok(Deleted::Deleted);
        }
        Ok(match self.get_job(id).await? {
            Some(job) if job.status.is_final() => Deleted::InUse,
            Some(job) => Deleted::NotFinished(job.status),
            None => Deleted::NotFound,
        })
    }
}
