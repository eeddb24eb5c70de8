//! A job's snapshots: the list, and downloads with `Content-Length`, `ETag` (the
//! SHA-256 the store holds), conditional requests and single-range `Range` requests
//! (RFC 9110, see [`super::conditional`]).

use std::io::SeekFrom;

use axum::body::Body;
use axum::extract::{Path, State};
use axum::http::{header, HeaderMap, HeaderValue, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::Json;
use serde_json::{json, Value};
use tokio::io::{AsyncReadExt, AsyncSeekExt};

use super::conditional::{self, Decision};
use super::error::ApiError;
use super::extract::canonical_u64;
use super::AppState;
use crate::store::Snapshot;

pub async fn list(
    State(s): State<AppState>,
    Path(id): Path<String>,
) -> Result<Json<Value>, ApiError> {
    s.store
        .get_job(&id)
        .await?
        .ok_or_else(|| ApiError::job_not_found(&id))?;
    let snaps = s.store.list_snapshots(&id).await?;
    let snaps: Vec<Value> = snaps.iter().map(|snap| view(&id, snap)).collect();
    Ok(Json(json!({"job_id": id, "snapshots": snaps})))
}

pub fn view(id: &str, snap: &Snapshot) -> Value {
    json!({
        "index": snap.index,
        "t": snap.t(),
        "bytes": snap.bytes,
        "sha256": snap.sha256,
        "href": format!("/v1/jobs/{id}/snapshots/{}", snap.index),
    })
}

pub async fn download(
    State(s): State<AppState>,
    Path((id, index)): Path<(String, String)>,
    headers: HeaderMap,
) -> Result<Response, ApiError> {
    let not_found = || ApiError::NotFound(format!("snapshot {index} of job '{id}'"));
    let n = canonical_u32(&index).ok_or_else(not_found)?;
    let snap = s.store.get_snapshot(&id, n).await?.ok_or_else(not_found)?;
    let path = s.worker.job_dir(&id).join(&snap.path);
    // A job deleted between the row and the open leaves no file: that is a 404, as a
    // request a moment later would get. Once open, the download survives the unlink.
    let file = match tokio::fs::File::open(&path).await {
        Ok(file) => file,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Err(not_found()),
        Err(e) => return Err(e.into()),
    };
    let len = file.metadata().await?.len();
    let etag = format!("\"{}\"", snap.sha256);
    match conditional::decide(&headers, &etag, len) {
        Decision::Send(range) => send(file, len, range, etag, &snap.path).await,
        Decision::NotModified => {
            Ok((StatusCode::NOT_MODIFIED, [(header::ETAG, etag)]).into_response())
        }
        Decision::PreconditionFailed => Err(ApiError::PreconditionFailed { etag }),
        Decision::Unsatisfiable => Err(ApiError::RangeNotSatisfiable { len }),
    }
}

/// A snapshot index in canonical decimal (`0`, `17`; not `+1`, `01` or ` 1`) that fits
/// a `u32`: one spelling per snapshot, so that caches and ETags see one resource.
fn canonical_u32(text: &str) -> Option<u32> {
    canonical_u64(text, u64::from(u32::MAX)).and_then(|n| u32::try_from(n).ok())
}

async fn send(
    mut file: tokio::fs::File,
    len: u64,
    range: Option<(u64, u64)>,
    etag: String,
    name: &str,
) -> Result<Response, ApiError> {
    let (status, start, end) = match range {
        Some((start, end)) => (StatusCode::PARTIAL_CONTENT, start, end),
        None => (StatusCode::OK, 0, len.saturating_sub(1)),
    };
    let count = if len == 0 { 0 } else { end - start + 1 };
    file.seek(SeekFrom::Start(start)).await?;
    let body = Body::from_stream(tokio_util::io::ReaderStream::new(file.take(count)));
    let mut response = Response::new(body);
    *response.status_mut() = status;
    let h = response.headers_mut();
    h.insert(
        header::CONTENT_TYPE,
        HeaderValue::from_static("application/x-hdf5"),
    );
    h.insert(header::CONTENT_LENGTH, HeaderValue::from(count));
    h.insert(header::ACCEPT_RANGES, HeaderValue::from_static("bytes"));
    if let Ok(v) = HeaderValue::from_str(&etag) {
        h.insert(header::ETAG, v);
    }
    if let Ok(v) = HeaderValue::from_str(&format!("attachment; filename=\"{name}\"")) {
        h.insert(header::CONTENT_DISPOSITION, v);
    }
    if range.is_some() {
        if let Ok(v) = HeaderValue::from_str(&format!("bytes {start}-{end}/{len}")) {
            h.insert(header::CONTENT_RANGE, v);
        }
    }
    Ok(response)
}

#[cfg(test)]
mod tests {
    use super::canonical_u32;

    #[test]
    fn snapshot_indexes_are_canonical_decimal() {
        assert_eq!(canonical_u32("0"), Some(0));
        assert_eq!(canonical_u32("17"), Some(17));
        assert_eq!(canonical_u32("4294967295"), Some(u32::MAX));
        for bad in [
            "",
            "+1",
            "01",
            "00",
            "-1",
            " 1",
            "1 ",
            "1e3",
            "4294967296",
            "x",
        ] {
            assert_eq!(canonical_u32(bad), None, "{bad}");
        }
    }
}
