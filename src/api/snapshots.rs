//! A job's snapshots: the list, and downloads with `Content-Length`, `ETag` (the
//! SHA-256 the store holds), conditional requests and single-range `Range` requests
//! (RFC 9110, see [`super::conditional`]). `?format=phantom` answers the snapshot as a
//! Phantom dump (`crate::export`), made on request, with the same validators and ranges.

use std::io::SeekFrom;

use axum::body::Body;
use axum::body::Bytes;
use axum::extract::{Path, State};
use axum::http::{header, HeaderMap, HeaderValue, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::Json;
use serde_json::{json, Value};
use tokio::io::{AsyncReadExt, AsyncSeekExt};

use super::conditional::{self, Decision};
use super::error::ApiError;
use super::extract::{canonical_u64, ApiQuery};
use super::AppState;
use crate::export::{self, ExportError};
use crate::io::IoError;
use crate::store::Snapshot;

/// What `?format=` of a download takes: the snapshot as stored, or converted.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum DownloadFormat {
    Hdf5,
    Phantom,
}

/// The values of `?format=`, as the 400 for another one lists them.
/// Phantom exports converted at once; a request beyond them is a 429 to retry in
/// `EXPORT_RETRY_S`.
pub const MAX_EXPORTS: usize = 2;
const EXPORT_RETRY_S: u64 = 2;

const FORMAT_VALUES: &str = "hdf5 (the default) or phantom";

/// Bumped whenever the Phantom writer's bytes for one snapshot change, so that the
/// export's entity tag (the snapshot's SHA-256 and this) names one representation.
const PHANTOM_EXPORT_REVISION: u32 = 1;

/// Query of a download; parsed by hand so that the error names the parameter.
#[derive(Debug, serde::Deserialize)]
pub struct DownloadParams {
    format: Option<String>,
}

fn download_format(p: &DownloadParams) -> Result<DownloadFormat, ApiError> {
    match p.format.as_deref() {
        None | Some("hdf5") => Ok(DownloadFormat::Hdf5),
        Some(text) => match text.parse::<export::Format>() {
            Ok(export::Format::Phantom) => Ok(DownloadFormat::Phantom),
            Err(_) => Err(ApiError::bad_query(
                "format",
                format!("unknown format '{text}': use {FORMAT_VALUES}"),
            )),
        },
    }
}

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
    ApiQuery(params): ApiQuery<DownloadParams>,
    headers: HeaderMap,
) -> Result<Response, ApiError> {
    let format = download_format(&params)?;
    let not_found = || ApiError::NotFound(format!("snapshot {index} of job '{id}'"));
    let n = canonical_u32(&index).ok_or_else(not_found)?;
    let snap = s.store.get_snapshot(&id, n).await?.ok_or_else(not_found)?;
    let path = s.worker.job_dir(&id).join(&snap.path);
    if format == DownloadFormat::Phantom {
        let Ok(_converting) = s.exports.clone().try_acquire_owned() else {
            return Err(ApiError::TooManyRequests {
                code: "busy",
                message: format!("{MAX_EXPORTS} Phantom exports are being converted; retry"),
                retry_after_s: EXPORT_RETRY_S,
            });
        };
        return download_phantom(path, n, &snap, &headers, not_found()).await;
    }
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

/// The Phantom dump of the snapshot at `path`, converted on a blocking thread (reading
/// HDF5 and encoding are CPU work). It is a function of the snapshot's bytes, so its tag
/// is the snapshot's SHA-256 with the writer's revision, and ranges apply to it as to the
/// file.
async fn download_phantom(
    path: std::path::PathBuf,
    index: u32,
    snap: &Snapshot,
    headers: &HeaderMap,
    not_found: ApiError,
) -> Result<Response, ApiError> {
    let etag = format!("\"{}-phantom{PHANTOM_EXPORT_REVISION}\"", snap.sha256);
    let converted = tokio::task::spawn_blocking(move || export::phantom_bytes(&path))
        .await
        .map_err(|e| ApiError::Io(std::io::Error::other(e)))?;
    let bytes = match converted {
        Ok(bytes) => bytes,
        // A job deleted since its row was read leaves no file: a 404, as for the HDF5.
        Err(ExportError::Io(IoError::Fs { source, .. }))
            if source.kind() == std::io::ErrorKind::NotFound =>
        {
            return Err(not_found)
        }
        Err(e) if e.is_unexportable() => {
            return Err(ApiError::Unprocessable {
                code: "not_exportable",
                message: e.to_string(),
            })
        }
        // A snapshot this server wrote that does not read back is its own fault.
        Err(e) => return Err(ApiError::Io(std::io::Error::other(e.to_string()))),
    };
    let bytes = Bytes::from(bytes);
    let len = bytes.len() as u64;
    // Phantom's own naming: a prefix and a five-digit dump number.
    let name = format!("snapshot_{index:05}");
    match conditional::decide(headers, &etag, len) {
        Decision::Send(range) => {
            let (start, end) = match range {
                Some((start, end)) => (start, end),
                None => (0, len.saturating_sub(1)),
            };
            let body = match (usize::try_from(start), usize::try_from(end)) {
                (Ok(a), Ok(b)) if len > 0 => bytes.slice(a..=b),
                _ => Bytes::new(),
            };
            Ok(respond(
                Body::from(body),
                range,
                len,
                etag,
                &name,
                PHANTOM_CONTENT_TYPE,
            ))
        }
        Decision::NotModified => {
            Ok((StatusCode::NOT_MODIFIED, [(header::ETAG, etag)]).into_response())
        }
        Decision::PreconditionFailed => Err(ApiError::PreconditionFailed { etag }),
        Decision::Unsatisfiable => Err(ApiError::RangeNotSatisfiable { len }),
    }
}

/// A Phantom dump has no registered media type: plain bytes.
const PHANTOM_CONTENT_TYPE: &str = "application/octet-stream";
const HDF5_CONTENT_TYPE: &str = "application/x-hdf5";

/// A snapshot index in canonical decimal (`0`, `17`; not `+1`, `01` or ` 1`) that fits
/// a `u32`: one spelling per snapshot, so that caches and ETags see one resource.
pub(super) fn canonical_u32(text: &str) -> Option<u32> {
    canonical_u64(text, u64::from(u32::MAX)).and_then(|n| u32::try_from(n).ok())
}

async fn send(
    mut file: tokio::fs::File,
    len: u64,
    range: Option<(u64, u64)>,
    etag: String,
    name: &str,
) -> Result<Response, ApiError> {
    let (start, end) = range.unwrap_or((0, len.saturating_sub(1)));
    let count = if len == 0 { 0 } else { end - start + 1 };
    file.seek(SeekFrom::Start(start)).await?;
    let body = Body::from_stream(tokio_util::io::ReaderStream::new(file.take(count)));
    Ok(respond(body, range, len, etag, name, HDF5_CONTENT_TYPE))
}

/// A 200 of the whole `len` bytes, or a 206 of `range`, with the download headers.
fn respond(
    body: Body,
    range: Option<(u64, u64)>,
    len: u64,
    etag: String,
    name: &str,
    content_type: &'static str,
) -> Response {
    let (status, start, end) = match range {
        Some((start, end)) => (StatusCode::PARTIAL_CONTENT, start, end),
        None => (StatusCode::OK, 0, len.saturating_sub(1)),
    };
    let count = if len == 0 { 0 } else { end - start + 1 };
    let mut response = Response::new(body);
    *response.status_mut() = status;
    let h = response.headers_mut();
    h.insert(header::CONTENT_TYPE, HeaderValue::from_static(content_type));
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
    response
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
