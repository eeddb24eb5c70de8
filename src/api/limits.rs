//! `GET /v1/limits`: the limits and quotas in force for the caller, and what it uses.

use axum::extract::State;
use axum::{Extension, Json};
use serde_json::{json, Value};

use super::auth::Caller;
use super::error::ApiError;
use super::AppState;

pub async fn limits(
    State(s): State<AppState>,
    Extension(caller): Extension<Caller>,
) -> Result<Json<Value>, ApiError> {
    let l = &s.service;
    let usage = s.store.usage(caller.owner()).await?;
    let budget = &l.budget;
    Ok(Json(json!({
        "max_particles": l.spec.max_particles,
        "max_snapshots": l.spec.max_snapshots,
        "max_particle_steps": budget.max_particle_steps,
        // JSON has no infinity: an unbounded wall time is stated as null.
        "max_wall_s": budget.max_wall_s.is_finite().then_some(budget.max_wall_s),
        "max_job_bytes": budget.max_bytes,
        "max_body_bytes": super::BODY_LIMIT,
        "max_upload_bytes": l.max_upload_bytes,
        "max_queued": l.max_queued,
        "retention_s": l.retention.map(|d| d.as_secs()),
        "quota": {
            "jobs_queued": l.quota.jobs_queued,
            "jobs_running": l.quota.jobs_running,
            "bytes": l.quota.bytes,
        },
        "usage": usage,
    })))
}
