//! The SQL of uploads: initial-conditions files kept for jobs to start from.

use super::{now_ms, Store, StoreError};
use crate::ic::IcSummary;

/// One upload as stored.
#[derive(Debug, Clone, PartialEq)]
pub struct Upload {
    pub id: String,
    pub owner: Option<String>,
    pub bytes: u64,
    pub sha256: String,
    pub summary: IcSummary,
    pub created_at: i64,
}

/// What deleting an upload found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum UploadDeleted {
    Deleted,
    NotFound,
    /// A queued or running job starts from it.
    InUse,
}

type UploadRow = (String, Option<String>, i64, String, String, i64);

fn from_row(r: UploadRow) -> Result<Upload, StoreError> {
    let summary = serde_json::from_str(&r.4)
        .map_err(|e| StoreError::Corrupt(format!("upload {}: summary: {e}", r.0)))?;
    Ok(Upload {
        id: r.0,
        owner: r.1,
        bytes: u64::try_from(r.2).unwrap_or(0),
        sha256: r.3,
        summary,
        created_at: r.5,
    })
}

/// Jobs that still need their initial conditions: they have not started (the worker
/// links the file into the job's folder when it does) or are running.
fn in_use(d: super::Dialect) -> String {
    format!(
        "SELECT 1 FROM jobs WHERE status IN ('queued', 'running') AND {} = ?",
        d.json_field("spec", "initial_conditions", "upload")
    )
}

impl Store {
    /// Records upload `id` (its file already in place).
    pub async fn create_upload(
        &self,
        id: &str,
        owner: Option<&str>,
        bytes: u64,
        sha256: &str,
        summary: &IcSummary,
    ) -> Result<Upload, StoreError> {
        let text = serde_json::to_string(summary).map_err(|e| StoreError::Encode(e.to_string()))?;
        let now = now_ms();
        on_pool!(self, |pool| sqlx::query(&self.sql(
            "INSERT INTO uploads (id, owner, bytes, sha256, summary, created_at) \
             VALUES (?, ?, ?, ?, ?, ?)"
        ),)
        .bind(id)
        .bind(owner)
        .bind(i64::try_from(bytes).unwrap_or(i64::MAX))
        .bind(sha256)
        .bind(&text)
        .bind(now)
        .execute(pool)
        .await?
        .rows_affected());
        Ok(Upload {
            id: id.to_string(),
            owner: owner.map(str::to_string),
            bytes,
            sha256: sha256.to_string(),
            summary: summary.clone(),
            created_at: now,
        })
    }

    pub async fn get_upload(&self, id: &str) -> Result<Option<Upload>, StoreError> {
        let row: Option<UploadRow> = on_pool!(self, |pool| sqlx::query_as(&self.sql(
            "SELECT id, owner, bytes, sha256, summary, created_at FROM uploads WHERE id = ?"
        ),)
        .bind(id)
        .fetch_optional(pool)
        .await?);
        row.map(from_row).transpose()
    }

    /// Whether upload `id` exists, and if so the token that owns it.
    pub async fn upload_owner(&self, id: &str) -> Result<Option<Option<String>>, StoreError> {
        let row: Option<(Option<String>,)> = on_pool!(self, |pool| sqlx::query_as(
            &self.sql("SELECT owner FROM uploads WHERE id = ?")
        )
        .bind(id)
        .fetch_optional(pool)
        .await?);
        Ok(row.map(|r| r.0))
    }

    /// Deletes upload `id` unless a queued or running job starts from it (one statement,
    /// so that no job can be found unused and then claimed between check and delete).
    pub async fn delete_upload(&self, id: &str) -> Result<UploadDeleted, StoreError> {
        let sql = format!(
            "DELETE FROM uploads WHERE id = ? AND NOT EXISTS ({})",
            in_use(self.dialect())
        );
        let done = on_pool!(self, |pool| sqlx::query(&self.sql(&sql))
            .bind(id)
            .bind(id)
            .execute(pool)
            .await?
            .rows_affected());
        if done == 1 {
            return Ok(UploadDeleted::Deleted);
        }
        Ok(match self.upload_owner(id).await? {
            Some(_) => UploadDeleted::InUse,
            None => UploadDeleted::NotFound,
        })
    }
}
