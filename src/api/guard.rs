//! Checks on a request before any route reads it:
//!
//! - [`check_host_and_origin`]: the `Host` (or the authority of an absolute URI) must
//!   name this server, or the answer is 421 `misdirected_request`; a state-changing
//!   method (anything but GET, HEAD, OPTIONS and TRACE) from a page of another origin
//!   (an `Origin` that does not name this server, `Origin: null`, or no `Origin` but
//!   `Sec-Fetch-Site` other than `same-origin`/`none`) is 403 `cross_origin`.
//!   A web page that a user of the service opens can therefore neither reach the API
//!   through a DNS name it controls (DNS rebinding: the name is not this server's) nor
//!   submit a form or a `fetch` to it (CSRF: the browser names the page's origin).
//!   Without a `Host` at all the answer is 400, as RFC 9112 §3.2 asks.
//! - [`refuse_large_bodies`]: a `Content-Length` over [`BODY_LIMIT`] is 413 at once,
//!   before a byte of the body is read (uploads have a limit of their own).
//!
//! This server's names: the address it listens on; `localhost` and the loopback
//! addresses when it listens on loopback; any IP literal when it listens on all
//! addresses (an IP literal cannot be rebound); and the names an operator allows
//! (`name`, any port, or `name:port`), e.g. the public name of a reverse proxy.

use std::net::{IpAddr, SocketAddr};
use std::sync::Arc;

use axum::extract::{ConnectInfo, FromRequestParts, Request, State};
use axum::http::{header, request::Parts, Method};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};

use super::error::ApiError;
use super::BODY_LIMIT;

/// The names and addresses this server answers for.
#[derive(Debug, Clone)]
pub struct HostPolicy {
    local: SocketAddr,
    allowed: Vec<(String, Option<u16>)>,
}

/// A `--allowed-host` value that is not `name` or `name:port`.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("'{0}' is not a host name or host:port")]
pub struct BadAllowedHost(pub String);

impl HostPolicy {
    /// The policy of a server listening on `local`, also answering for `allowed_hosts`.
    pub fn new(local: SocketAddr, allowed_hosts: &[String]) -> Result<Self, BadAllowedHost> {
        let allowed = allowed_hosts
            .iter()
            .map(|h| split_authority(h).ok_or_else(|| BadAllowedHost(h.clone())))
            .collect::<Result<_, _>>()?;
        Ok(HostPolicy { local, allowed })
    }

    /// Whether `host` (lower case, no brackets) at `port` names this server.
    fn names_this_server(&self, host: &str, port: u16) -> bool {
        if self
            .allowed
            .iter()
            .any(|(name, p)| name == host && p.is_none_or(|p| p == port))
        {
            return true;
        }
        if port != self.local.port() {
            return false;
        }
        let local = self.local.ip();
        match host.parse::<IpAddr>() {
            Ok(ip) => {
                local.is_unspecified() || ip == local || (ip.is_loopback() && local.is_loopback())
            }
            Err(_) => host == "localhost" && (local.is_loopback() || local.is_unspecified()),
        }
    }

    /// Whether an authority (`host[:port]`, port 80 if absent) names this server.
    pub fn allows_authority(&self, authority: &str, default_port: u16) -> bool {
        split_authority(authority)
            .is_some_and(|(host, port)| self.names_this_server(&host, port.unwrap_or(default_port)))
    }

    /// Whether an `Origin` value (`scheme://host[:port]`) is a page of this server.
    pub fn allows_origin(&self, origin: &str) -> bool {
        let (authority, default_port) = if let Some(a) = origin.strip_prefix("http://") {
            (a, 80)
        } else if let Some(a) = origin.strip_prefix("https://") {
            (a, 443)
        } else {
            return false;
        };
        self.allows_authority(authority, default_port)
    }
}

/// `host[:port]` (IPv6 in brackets) as a lower-case host without brackets or a final
/// dot, and the port if given; `None` if it is neither.
fn split_authority(authority: &str) -> Option<(String, Option<u16>)> {
    let (host, port) = if let Some(rest) = authority.strip_prefix('[') {
        let (host, after) = rest.split_once(']')?;
        host.parse::<std::net::Ipv6Addr>().ok()?;
        (host, after)
    } else {
        match authority.find(':') {
            Some(i) => (&authority[..i], &authority[i..]),
            None => (authority, ""),
        }
    };
    let port = match port {
        "" => None,
        p => {
            let digits = p.strip_prefix(':')?;
            if digits.is_empty() || !digits.bytes().all(|b| b.is_ascii_digit()) {
                return None;
            }
            Some(digits.parse::<u16>().ok()?)
        }
    };
    let host = host.strip_suffix('.').unwrap_or(host).to_ascii_lowercase();
    let valid = !host.is_empty()
        && host
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || matches!(b, b'-' | b'.' | b'_' | b':'));
    valid.then_some((host, port))
}

/// Middleware: 400 without a `Host`, 421 for a `Host` that is not this server, 403 for
/// a state-changing request from a page of another origin.
pub async fn check_host_and_origin(
    State(policy): State<Arc<HostPolicy>>,
    request: Request,
    next: Next,
) -> Response {
    match verdict(&policy, &request) {
        Ok(()) => next.run(request).await,
        Err(e) => e.into_response(),
    }
}

fn verdict(policy: &HostPolicy, request: &Request) -> Result<(), ApiError> {
    let host = match request.uri().authority() {
        Some(a) => Some(a.as_str().to_string()),
        None => request
            .headers()
            .get(header::HOST)
            .map(|v| String::from_utf8_lossy(v.as_bytes()).into_owned()),
    };
    let Some(host) = host else {
        return Err(ApiError::BadRequest {
            code: "missing_host",
            field: "Host".into(),
            message: "a request must name this server in a Host header".into(),
        });
    };
    if !policy.allows_authority(&host, 80) {
        return Err(ApiError::MisdirectedRequest { host });
    }
    if is_safe(request.method()) {
        return Ok(());
    }
    let headers = request.headers();
    let foreign = match headers.get(header::ORIGIN) {
        Some(origin) => !origin.to_str().is_ok_and(|o| policy.allows_origin(o)),
        None => headers
            .get("sec-fetch-site")
            .is_some_and(|v| !matches!(v.as_bytes(), b"same-origin" | b"none")),
    };
    if foreign {
        return Err(ApiError::Forbidden {
            code: "cross_origin",
            message: "requests that change state are not taken from pages of another origin".into(),
        });
    }
    Ok(())
}

/// RFC 9110 §9.2.1: methods that change nothing.
fn is_safe(method: &Method) -> bool {
    matches!(
        *method,
        Method::GET | Method::HEAD | Method::OPTIONS | Method::TRACE
    )
}

/// Middleware: 413 for a declared `Content-Length` over the body limit, before the
/// body is read (a chunked body is cut at the limit by the extractors instead).
pub async fn refuse_large_bodies(request: Request, next: Next) -> Response {
    // Uploads stream to disk under their own limit (`uploads::create`).
    if request.method() == Method::POST && request.uri().path() == "/v1/uploads" {
        return next.run(request).await;
    }
    let declared = request
        .headers()
        .get(header::CONTENT_LENGTH)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.trim().parse::<u64>().ok());
    if declared.is_some_and(|n| n > BODY_LIMIT as u64) {
        return ApiError::BodyTooLarge { limit: BODY_LIMIT }.into_response();
    }
    next.run(request).await
}

/// A key for per-caller caps (SSE streams) set by a front-end other than token
/// authentication, e.g. a test or a proxy's identity; a token's name wins over it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CallerKey(pub String);

/// The caller key of a request: `token:NAME` for a token's caller (see
/// [`super::auth::Caller`]), else its [`CallerKey`] extension, else `ip:ADDR` from the
/// connection, else `local` (a request that did not come over a socket, as in tests).
pub fn caller_key(parts: &Parts) -> String {
    if let Some(super::auth::Caller::Token { name, .. }) =
        parts.extensions.get::<super::auth::Caller>()
    {
        return format!("token:{name}");
    }
    if let Some(CallerKey(key)) = parts.extensions.get::<CallerKey>() {
        return key.clone();
    }
    match parts.extensions.get::<ConnectInfo<SocketAddr>>() {
        Some(ConnectInfo(peer)) => format!("ip:{}", peer.ip()),
        None => "local".to_string(),
    }
}

/// Extractor: the request's [`caller_key`].
pub struct Caller(pub String);

impl<S: Send + Sync> FromRequestParts<S> for Caller {
    type Rejection = std::convert::Infallible;

    async fn from_request_parts(parts: &mut Parts, _: &S) -> Result<Self, Self::Rejection> {
        Ok(Caller(caller_key(parts)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn policy(local: &str, allowed: &[&str]) -> HostPolicy {
        let allowed: Vec<String> = allowed.iter().map(|s| s.to_string()).collect();
        HostPolicy::new(local.parse().expect("addr"), &allowed).expect("policy")
    }

    #[test]
    fn loopback_servers_answer_for_their_loopback_names_only() {
        let p = policy("127.0.0.1:8080", &[]);
        for ok in [
            "127.0.0.1:8080",
            "localhost:8080",
            "LOCALHOST:8080",
            "[::1]:8080",
            "localhost.:8080",
        ] {
            assert!(p.allows_authority(ok, 80), "{ok}");
        }
        for bad in [
            "evil.example:8080",
            "127.0.0.1:8081",
            "127.0.0.1",
            "10.0.0.1:8080",
            "localhost:8080:1",
            "localhost:+8080",
            "localhost:",
            "",
            "[::1:8080",
            "a b:8080",
        ] {
            assert!(!p.allows_authority(bad, 80), "{bad}");
        }
    }

    #[test]
    fn allowed_names_and_wildcard_addresses() {
        let p = policy("0.0.0.0:8080", &["api.example.org", "proxy.lan:9000"]);
        assert!(p.allows_authority("10.1.2.3:8080", 80));
        assert!(p.allows_authority("api.example.org", 80));
        assert!(p.allows_authority("API.example.org:443", 80));
        assert!(p.allows_authority("proxy.lan:9000", 80));
        assert!(!p.allows_authority("proxy.lan:9001", 80));
        assert!(!p.allows_authority("rebind.attacker.example:8080", 80));
        assert!(p.allows_origin("https://api.example.org"));
        assert!(p.allows_origin("http://10.1.2.3:8080"));
        assert!(!p.allows_origin("http://attacker.example"));
        assert!(!p.allows_origin("null"));
        assert!(!p.allows_origin("ftp://api.example.org"));
        assert!(
            HostPolicy::new("127.0.0.1:1".parse().expect("addr"), &["bad host".into()]).is_err()
        );
    }
}
