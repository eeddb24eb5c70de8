//! `GET /v1/jobs/{id}/snapshots/{index}/render.png`: a picture of a snapshot
//! (`crate::render`), made on a blocking thread (reading HDF5 and interpolating are CPU
//! work), at most [`MAX_RENDERS`] at once; a request beyond them is a 429 to retry in
//! `RENDER_RETRY_S`. A bad query value is a 400 naming its parameter; a snapshot that
//! has no picture (1D), or a picture over the work cap, a 422 `not_renderable`.

use axum::extract::{Path, State};
use axum::http::{header, HeaderValue};
use axum::response::{IntoResponse, Response};

use super::error::ApiError;
use super::extract::ApiQuery;
use super::AppState;
use crate::io::IoError;
use crate::render::{self, Query, QueryText, RenderError};

/// Pictures made at once: each holds a snapshot and its grids in memory.
pub const MAX_RENDERS: usize = 2;
const RENDER_RETRY_S: u64 = 2;

pub async fn render(
    State(s): State<AppState>,
    Path((id, index)): Path<(String, String)>,
    ApiQuery(text): ApiQuery<QueryText>,
) -> Result<Response, ApiError> {
    let query = Query::parse(&text).map_err(|e| api_error(e, None))?;
    let not_found = || ApiError::NotFound(format!("snapshot {index} of job '{id}'"));
    let n = super::snapshots::canonical_u32(&index).ok_or_else(not_found)?;
    let snap = s.store.get_snapshot(&id, n).await?.ok_or_else(not_found)?;
    let path = s.worker.job_dir(&id).join(&snap.path);
    let Ok(_rendering) = s.renders.clone().try_acquire_owned() else {
        return Err(ApiError::TooManyRequests {
            code: "busy",
            message: format!("{MAX_RENDERS} pictures are being made; retry"),
            retry_after_s: RENDER_RETRY_S,
        });
    };
    let made = tokio::task::spawn_blocking(move || render::render_file(&path, &query))
        .await
        .map_err(|e| ApiError::Io(std::io::Error::other(e)))?;
    let (_, png) = made.map_err(|e| api_error(e, Some(not_found())))?;
    let mut response = png.into_response();
    let h = response.headers_mut();
    h.insert(header::CONTENT_TYPE, HeaderValue::from_static("image/png"));
    // Made on request from a file that never changes; the page asks again when it wants.
    h.insert(header::CACHE_CONTROL, HeaderValue::from_static("no-cache"));
    Ok(response)
}

/// The API's answer to a render error; `not_found` for a file gone since its row was
/// read (a job deleted meanwhile).
fn api_error(e: RenderError, not_found: Option<ApiError>) -> ApiError {
    match e {
        RenderError::BadQuery { param, message } => ApiError::bad_query(param, message),
        RenderError::Unrenderable(message) => ApiError::Unprocessable {
            code: "not_renderable",
            message,
        },
        RenderError::Io(IoError::Fs { source, .. })
            if source.kind() == std::io::ErrorKind::NotFound && not_found.is_some() =>
        {
            not_found.unwrap_or_else(|| ApiError::NotFound("snapshot".into()))
        }
        // A snapshot this server wrote that does not read back is its own fault.
        other => ApiError::Io(std::io::Error::other(other.to_string())),
    }
}
