//! Extractors whose rejections come out in the API's one error shape.

use axum::body::Bytes;
use axum::extract::{FromRequest, FromRequestParts, Request};
use axum::http::{header, request::Parts};
use serde::de::DeserializeOwned;
use serde_json::Value;

use super::error::ApiError;
use super::BODY_LIMIT;
use crate::spec::{RunSpec, SpecError};

/// A run specification from a JSON body: 415 without a JSON content type, 413 over the
/// body limit, and 400 naming the field for anything `RunSpec` will not parse.
pub struct SpecBody(pub RunSpec);

impl<S: Send + Sync> FromRequest<S> for SpecBody {
    type Rejection = ApiError;

    async fn from_request(req: Request, state: &S) -> Result<Self, ApiError> {
        let json = req
            .headers()
            .get(header::CONTENT_TYPE)
            .and_then(|v| v.to_str().ok())
            .and_then(|v| v.split(';').next())
            .is_some_and(|mime| {
                let mime = mime.trim().to_ascii_lowercase();
                mime == "application/json" || mime.ends_with("+json")
            });
        if !json {
            return Err(ApiError::UnsupportedMediaType);
        }
        let bytes = Bytes::from_request(req, state).await.map_err(|e| {
            if let Some(timeout) = crate::net::is_body_timeout(&e) {
                ApiError::RequestTimeout {
                    seconds: timeout.0.as_secs(),
                }
            } else if e.status() == axum::http::StatusCode::PAYLOAD_TOO_LARGE {
                ApiError::BodyTooLarge { limit: BODY_LIMIT }
            } else {
                ApiError::BadRequest {
                    code: "invalid_body",
                    field: String::new(),
                    message: e.body_text(),
                }
            }
        })?;
        let text = std::str::from_utf8(&bytes).map_err(|_| {
            ApiError::Spec(SpecError::new("invalid_json", "", "the body is not UTF-8"))
        })?;
        let spec = RunSpec::from_json(text)?;
        refuse_arrays(text)?;
        Ok(SpecBody(spec))
    }
}

/// The fields of a specification that are arrays (vectors of 3 numbers).
const ARRAY_FIELDS: [&str; 2] = ["external.uniform", "external.point_mass.position"];

/// No other field of a specification is an array, but serde reads a struct from one
/// (its fields in order, so `"mhd": [true]` would set `cleaning`): the body is checked
/// for arrays, so that what the OpenAPI document says an object must be is one.
fn refuse_arrays(text: &str) -> Result<(), SpecError> {
    fn walk(value: &Value, path: &str) -> Result<(), SpecError> {
        match value {
            Value::Array(_) if ARRAY_FIELDS.contains(&path) => Ok(()),
            Value::Array(_) => Err(SpecError::new(
                "invalid_type",
                path,
                "an array where the specification has an object or a value",
            )),
            Value::Object(map) => map.iter().try_for_each(|(key, v)| {
                let field = if path.is_empty() {
                    key.clone()
                } else {
                    format!("{path}.{key}")
                };
                walk(v, &field)
            }),
            _ => Ok(()),
        }
    }
    let value: Value = serde_json::from_str(text)
        .map_err(|e| SpecError::new("invalid_json", "", format!("not valid JSON: {e}")))?;
    walk(&value, "")
}

/// Query parameters; a malformed query string is a 400 in the API's shape.
pub struct ApiQuery<T>(pub T);

impl<T: DeserializeOwned, S: Send + Sync> FromRequestParts<S> for ApiQuery<T> {
    type Rejection = ApiError;

    async fn from_request_parts(parts: &mut Parts, state: &S) -> Result<Self, ApiError> {
        axum::extract::Query::<T>::from_request_parts(parts, state)
            .await
            .map(|q| ApiQuery(q.0))
            .map_err(|e| ApiError::bad_query("", e.body_text()))
    }
}

/// A non-negative integer in canonical decimal (`0`, `42`; not `+1`, `01`, ` 1` or
/// `1.0`), at most `max`: one spelling per value, as the OpenAPI document's integer
/// parameters are serialised.
pub fn canonical_u64(text: &str, max: u64) -> Option<u64> {
    let canonical = text == "0"
        || (text.starts_with(|c: char| ('1'..='9').contains(&c))
            && text.bytes().all(|b| b.is_ascii_digit()));
    if !canonical {
        return None;
    }
    text.parse::<u64>().ok().filter(|&n| n <= max)
}

#[cfg(test)]
mod tests {
    use super::canonical_u64;

    #[test]
    fn canonical_integers_only() {
        assert_eq!(canonical_u64("0", 10), Some(0));
        assert_eq!(canonical_u64("10", 10), Some(10));
        assert_eq!(canonical_u64("11", 10), None);
        assert_eq!(
            canonical_u64("18446744073709551615", u64::MAX),
            Some(u64::MAX)
        );
        for bad in [
            "",
            "+1",
            "01",
            "-1",
            " 1",
            "1.0",
            "1e2",
            "18446744073709551616",
        ] {
            assert_eq!(canonical_u64(bad, u64::MAX), None, "{bad}");
        }
    }
}
