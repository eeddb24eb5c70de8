//! Who is asking: bearer tokens, and which jobs a caller may see.
//!
//! A server whose store holds no token is open (every caller sees every job, as a
//! single-user tool on loopback). Once any token exists, every `/v1` route asks for
//! `Authorization: Bearer TOKEN` (401 otherwise); `/healthz`, `/openapi.json` and the
//! page at `/` stay open. A token sees only its own jobs: another token's job answers
//! 404 exactly as a missing one does, so ids do not leak; an admin token sees all.

use axum::extract::{Request, State};
use axum::http::{header, HeaderMap};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};

use super::error::ApiError;
use super::AppState;

/// The caller of a `/v1` route, put in the request's extensions by [`authenticate`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Caller {
    /// A server without tokens.
    Open,
    Token {
        name: String,
        admin: bool,
    },
}

impl Caller {
    /// Whether this caller may see a job owned by `owner`.
    pub fn sees(&self, owner: Option<&str>) -> bool {
        match self {
            Caller::Open | Caller::Token { admin: true, .. } => true,
            Caller::Token { name, .. } => owner == Some(name.as_str()),
        }
    }

    /// The owner recorded on what this caller creates, and counted by its quotas.
    pub fn owner(&self) -> Option<&str> {
        match self {
            Caller::Open => None,
            Caller::Token { name, .. } => Some(name),
        }
    }

    /// The jobs a list shows this caller: `None` for all of them.
    pub fn list_scope(&self) -> Option<Option<String>> {
        match self {
            Caller::Open | Caller::Token { admin: true, .. } => None,
            Caller::Token { name, .. } => Some(Some(name.clone())),
        }
    }
}

/// Middleware on every route: authenticates `/v1` requests, and answers 404 for a job
/// (`/v1/jobs/{id}` and everything under it) that the caller may not see.
pub async fn authenticate(State(s): State<AppState>, mut req: Request, next: Next) -> Response {
    let path = req.uri().path();
    if path != "/v1" && !path.starts_with("/v1/") {
        return next.run(req).await;
    }
    let caller = match caller(&s, req.headers()).await {
        Ok(c) => c,
        Err(e) => return e.into_response(),
    };
    if let Some(id) = job_in_path(path) {
        match s.store.job_owner(id).await {
            Ok(Some(owner)) if caller.sees(owner.as_deref()) => {}
            Ok(_) => return ApiError::job_not_found(id).into_response(),
            Err(e) => return ApiError::from(e).into_response(),
        }
    }
    if let Some(id) = upload_in_path(path) {
        match s.store.upload_owner(id).await {
            Ok(Some(owner)) if caller.sees(owner.as_deref()) => {}
            Ok(_) => return super::uploads::upload_not_found(id).into_response(),
            Err(e) => return ApiError::from(e).into_response(),
        }
    }
    req.extensions_mut().insert(caller);
    next.run(req).await
}

async fn caller(s: &AppState, headers: &HeaderMap) -> Result<Caller, ApiError> {
    if !s.store.has_tokens().await? {
        return Ok(Caller::Open);
    }
    let secret = bearer(headers)?;
    match s.store.find_token(secret).await? {
        Some(t) => Ok(Caller::Token {
            name: t.name,
            admin: t.admin,
        }),
        None => Err(ApiError::Unauthorized {
            message: "the token is not valid (revoked, or never issued)",
            invalid_token: true,
        }),
    }
}

/// The token of an `Authorization: Bearer TOKEN` header (RFC 6750; the scheme is
/// case-insensitive).
fn bearer(headers: &HeaderMap) -> Result<&str, ApiError> {
    let missing = ApiError::Unauthorized {
        message: "this server needs a bearer token: Authorization: Bearer TOKEN",
        invalid_token: false,
    };
    let value = headers.get(header::AUTHORIZATION).ok_or(missing)?;
    let text = value.to_str().map_err(|_| ApiError::Unauthorized {
        message: "the Authorization header is not ASCII",
        invalid_token: true,
    })?;
    match text.split_once(' ') {
        Some((scheme, token))
            if scheme.eq_ignore_ascii_case("bearer") && !token.trim().is_empty() =>
        {
            Ok(token.trim())
        }
        _ => Err(ApiError::Unauthorized {
            message: "the Authorization header must be 'Bearer TOKEN'",
            invalid_token: true,
        }),
    }
}

/// The job id of a path `/v1/jobs/{id}` or `/v1/jobs/{id}/...`.
fn upload_in_path(path: &str) -> Option<&str> {
    let id = path.strip_prefix("/v1/uploads/")?;
    (!id.is_empty() && !id.contains('/')).then_some(id)
}

fn job_in_path(path: &str) -> Option<&str> {
    let rest = path.strip_prefix("/v1/jobs/")?;
    let id = rest.split('/').next()?;
    (!id.is_empty()).then_some(id)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn job_ids_are_found_in_every_job_route() {
        assert_eq!(job_in_path("/v1/jobs/abc"), Some("abc"));
        assert_eq!(job_in_path("/v1/jobs/abc/snapshots/3"), Some("abc"));
        assert_eq!(job_in_path("/v1/jobs"), None);
        assert_eq!(job_in_path("/v1/jobs/"), None);
        assert_eq!(job_in_path("/v1/scenes"), None);
    }

    #[test]
    fn a_token_sees_its_own_jobs_an_admin_all() {
        let alice = Caller::Token {
            name: "alice".into(),
            admin: false,
        };
        let root = Caller::Token {
            name: "root".into(),
            admin: true,
        };
        assert!(alice.sees(Some("alice")));
        assert!(!alice.sees(Some("bob")));
        assert!(!alice.sees(None));
        assert!(root.sees(Some("bob")) && root.sees(None));
        assert!(Caller::Open.sees(Some("bob")));
        assert_eq!(alice.list_scope(), Some(Some("alice".into())));
        assert_eq!(root.list_scope(), None);
    }

    #[test]
    fn the_bearer_scheme_is_parsed_case_insensitively() {
        let mut h = HeaderMap::new();
        assert!(bearer(&h).is_err());
        h.insert(header::AUTHORIZATION, "bearer  abc ".parse().unwrap());
        assert_eq!(bearer(&h).ok(), Some("abc"));
        h.insert(header::AUTHORIZATION, "Basic abc".parse().unwrap());
        assert!(bearer(&h).is_err());
        h.insert(header::AUTHORIZATION, "Bearer ".parse().unwrap());
        assert!(bearer(&h).is_err());
    }
}
