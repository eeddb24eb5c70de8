//! The HTTP listener: accepts TCP connections and serves each with hyper's HTTP/1.1,
//! within bounds that no client can push the server past ([`NetLimits`]):
//!
//! - A request head must arrive within `header_read_timeout` of the moment the
//!   connection starts waiting for one: when it opens, and after each response. So a
//!   client that trickles its headers, and an idle keep-alive connection, are both cut
//!   in bounded time (hyper's `header_read_timeout`, whose clock starts there).
//! - A request body must arrive in full within `body_read_timeout` of its head; a
//!   handler that reads it past that gets an error that the API answers with 408.
//! - At most `max_connections` connections are open, and `max_connections_per_ip`
//!   from one address. A connection over a cap closes the oldest *idle* connection of
//!   that class (one with no request in flight: opened and silent, trickling its head,
//!   or kept alive between requests), so that a flood of idle connections cannot lock
//!   out a client that sends a request. When every connection is busy, the newcomer is
//!   answered 503 at once and closed. Each connection holds one file descriptor, so
//!   the cap also keeps the descriptors that jobs and the store need.
//!
//! Each request gets the peer's address as axum's `ConnectInfo<SocketAddr>`.
//!
//! Depends on hyper, tokio and axum's `Router` only; knows nothing of the routes.

use std::collections::{BTreeMap, HashMap};
use std::convert::Infallible;
use std::future::Future;
use std::net::{IpAddr, SocketAddr};
use std::pin::Pin;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::task::{Context, Poll};
use std::time::Duration;

use axum::body::{Body, Bytes};
use axum::extract::ConnectInfo;
use axum::http::Request;
use axum::Router;
use http_body::{Body as HttpBody, Frame, SizeHint};
use hyper::body::Incoming;
use hyper_util::rt::{TokioIo, TokioTimer};
use tokio::net::{TcpListener, TcpStream};
use tokio_util::sync::CancellationToken;
use tower::ServiceExt;

/// Connection bounds; [`NetLimits::default`] gives the service's defaults.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct NetLimits {
    /// Open connections in total.
    pub max_connections: usize,
    /// Open connections from one IP address.
    pub max_connections_per_ip: usize,
    /// Time to send a request head, from the connection opening or the previous
    /// response (so also the keep-alive idle time).
    pub header_read_timeout: Duration,
    /// Time to send a request body in full, from its head.
    pub body_read_timeout: Duration,
}

/// Connections in total when the descriptor limit cannot be read.
pub const DEFAULT_MAX_CONNECTIONS: usize = 1024;
/// The total cap is at most this share of the process's descriptor limit: the rest is
/// for the store, the jobs' files and the listener.
const CONNECTION_SHARE_OF_FDS: usize = 2;
/// A floor under the total cap on a machine with very few descriptors.
const MIN_CONNECTIONS: usize = 16;
pub const DEFAULT_MAX_CONNECTIONS_PER_IP: usize = 128;
pub const DEFAULT_HEADER_READ_TIMEOUT: Duration = Duration::from_secs(10);
pub const DEFAULT_BODY_READ_TIMEOUT: Duration = Duration::from_secs(30);
/// Pause after an accept error (e.g. EMFILE) before accepting again, so that a full
/// descriptor table is not spun on.
const ACCEPT_BACKOFF: Duration = Duration::from_millis(100);
/// How long open requests get to finish at a shutdown.
const DRAIN_GRACE: Duration = Duration::from_secs(10);

impl Default for NetLimits {
    fn default() -> Self {
        let max_connections = descriptor_limit()
            .map(|n| (n / CONNECTION_SHARE_OF_FDS).clamp(MIN_CONNECTIONS, DEFAULT_MAX_CONNECTIONS))
            .unwrap_or(DEFAULT_MAX_CONNECTIONS);
        NetLimits {
            max_connections,
            max_connections_per_ip: DEFAULT_MAX_CONNECTIONS_PER_IP.min(max_connections),
            header_read_timeout: DEFAULT_HEADER_READ_TIMEOUT,
            body_read_timeout: DEFAULT_BODY_READ_TIMEOUT,
        }
    }
}

/// The soft limit on open file descriptors.
#[cfg(unix)]
fn descriptor_limit() -> Option<usize> {
    let mut limit = libc::rlimit {
        rlim_cur: 0,
        rlim_max: 0,
    };
    // SAFETY: getrlimit writes one rlimit into the struct it is given.
    let ok = unsafe { libc::getrlimit(libc::RLIMIT_NOFILE, &mut limit) } == 0;
    (ok && limit.rlim_cur != libc::RLIM_INFINITY).then_some(limit.rlim_cur as usize)
}

#[cfg(not(unix))]
fn descriptor_limit() -> Option<usize> {
    None
}

/// Serves `app` on `listener` until `stop` resolves, then lets open requests finish
/// (up to a grace period) and returns.
pub async fn serve(
    listener: TcpListener,
    app: Router,
    limits: NetLimits,
    stop: impl Future<Output = ()> + Send,
) {
    let registry = Registry::new(limits);
    let shutdown = CancellationToken::new();
    let tasks = tokio_util::task::TaskTracker::new();
    tokio::pin!(stop);
    loop {
        let accepted = tokio::select! {
            () = &mut stop => break,
            accepted = listener.accept() => accepted,
        };
        let (stream, peer) = match accepted {
            Ok(pair) => pair,
            Err(e) => {
                tracing::warn!(error = %e, "accept failed");
                tokio::time::sleep(ACCEPT_BACKOFF).await;
                continue;
            }
        };
        let Some(slot) = registry.admit(peer.ip()) else {
            refuse(stream);
            continue;
        };
        let _ = stream.set_nodelay(true);
        let conn = Connection {
            app: app.clone(),
            peer,
            limits,
            slot,
            shutdown: shutdown.clone(),
        };
        tasks.spawn(conn.run(stream));
    }
    drop(listener);
    shutdown.cancel();
    tasks.close();
    if tokio::time::timeout(DRAIN_GRACE, tasks.wait())
        .await
        .is_err()
    {
        tracing::warn!("connections still open after {DRAIN_GRACE:?}; closing them");
    }
}

/// The answer to a connection over the caps when none can make room: written if the
/// socket takes it at once, then closed. Same error shape as the API's.
const OVERLOADED: &[u8] = b"HTTP/1.1 503 Service Unavailable\r\n\
content-type: application/json\r\nretry-after: 1\r\nconnection: close\r\ncontent-length: 88\r\n\r\n\
{\"error\": {\"code\": \"overloaded\", \"message\": \"too many open connections\", \"field\": null}}";

fn refuse(stream: TcpStream) {
    tracing::debug!("connection refused: over the connection caps");
    let _ = stream.try_write(OVERLOADED);
}

/// One accepted connection and what it needs.
struct Connection {
    app: Router,
    peer: SocketAddr,
    limits: NetLimits,
    slot: Slot,
    shutdown: CancellationToken,
}

impl Connection {
    async fn run(self, stream: TcpStream) {
        let Connection {
            app,
            peer,
            limits,
            slot,
            shutdown,
        } = self;
        let busy = slot.busy.clone();
        let body_timeout = limits.body_read_timeout;
        let service = hyper::service::service_fn(move |req: Request<Incoming>| {
            let guard = BusyGuard::new(busy.clone());
            let app = app.clone();
            async move {
                let mut req = req.map(|b| Body::new(DeadlineBody::new(b, body_timeout)));
                req.extensions_mut().insert(ConnectInfo(peer));
                let response = match app.oneshot(req).await {
                    Ok(response) => response,
                    Err(never) => match never {},
                };
                Ok::<_, Infallible>(response.map(|b| Body::new(TrackedBody { inner: b, guard })))
            }
        });
        let conn = hyper::server::conn::http1::Builder::new()
            .timer(TokioTimer::new())
            .header_read_timeout(limits.header_read_timeout)
            .serve_connection(TokioIo::new(stream), service);
        tokio::pin!(conn);
        tokio::select! {
            result = conn.as_mut() => {
                if let Err(e) = result {
                    tracing::debug!(%peer, error = %e, "connection ended with an error");
                }
                return;
            }
            () = slot.evicted.cancelled() => {
                // Idle (nothing in flight): close now. A request that came in since the
                // choice is answered first.
                if slot.busy.load(Ordering::SeqCst) == 0 {
                    return;
                }
            }
            () = shutdown.cancelled() => {}
        }
        conn.as_mut().graceful_shutdown();
        let _ = conn.await;
    }
}

/// The open connections, oldest first, and how many each address holds.
struct Registry {
    limits: NetLimits,
    state: Mutex<RegistryState>,
}

#[derive(Default)]
struct RegistryState {
    next_id: u64,
    open: BTreeMap<u64, Entry>,
    per_ip: HashMap<IpAddr, usize>,
}

struct Entry {
    ip: IpAddr,
    busy: Arc<AtomicUsize>,
    evicted: CancellationToken,
}

/// A connection's place in the registry; dropping it frees the place.
struct Slot {
    registry: Arc<Registry>,
    id: u64,
    busy: Arc<AtomicUsize>,
    evicted: CancellationToken,
}

impl Registry {
    fn new(limits: NetLimits) -> Arc<Self> {
        Arc::new(Registry {
            limits,
            state: Mutex::new(RegistryState::default()),
        })
    }

    /// A place for a new connection from `ip`, making room by evicting the oldest idle
    /// connection where a cap is reached; `None` if no room can be made.
    fn admit(self: &Arc<Self>, ip: IpAddr) -> Option<Slot> {
        let mut state = self.state.lock().unwrap_or_else(|e| e.into_inner());
        if state.per_ip.get(&ip).copied().unwrap_or(0) >= self.limits.max_connections_per_ip {
            state.evict_oldest_idle(Some(ip))?;
        }
        if state.open.len() >= self.limits.max_connections {
            state.evict_oldest_idle(None)?;
        }
        let id = state.next_id;
        state.next_id += 1;
        let busy = Arc::new(AtomicUsize::new(0));
        let evicted = CancellationToken::new();
        state.open.insert(
            id,
            Entry {
                ip,
                busy: busy.clone(),
                evicted: evicted.clone(),
            },
        );
        *state.per_ip.entry(ip).or_insert(0) += 1;
        Some(Slot {
            registry: self.clone(),
            id,
            busy,
            evicted,
        })
    }
}

impl RegistryState {
    /// Removes the oldest connection without a request in flight (from `ip` only, if
    /// given) and tells it to close; `None` if every such connection is busy.
    fn evict_oldest_idle(&mut self, ip: Option<IpAddr>) -> Option<()> {
        let id = self
            .open
            .iter()
            .find(|(_, e)| ip.is_none_or(|ip| e.ip == ip) && e.busy.load(Ordering::SeqCst) == 0)
            .map(|(id, _)| *id)?;
        let entry = self.remove(id)?;
        entry.evicted.cancel();
        Some(())
    }

    fn remove(&mut self, id: u64) -> Option<Entry> {
        let entry = self.open.remove(&id)?;
        if let Some(n) = self.per_ip.get_mut(&entry.ip) {
            *n -= 1;
            if *n == 0 {
                self.per_ip.remove(&entry.ip);
            }
        }
        Some(entry)
    }
}

impl Drop for Slot {
    fn drop(&mut self) {
        let mut state = self
            .registry
            .state
            .lock()
            .unwrap_or_else(|e| e.into_inner());
        // Absent if it was evicted: its place went to the connection that evicted it.
        state.remove(self.id);
    }
}

/// Counts a request in flight on its connection, from its head until its response
/// body is done with (or the request is dropped).
struct BusyGuard(Arc<AtomicUsize>);

impl BusyGuard {
    fn new(busy: Arc<AtomicUsize>) -> Self {
        busy.fetch_add(1, Ordering::SeqCst);
        BusyGuard(busy)
    }
}

impl Drop for BusyGuard {
    fn drop(&mut self) {
        self.0.fetch_sub(1, Ordering::SeqCst);
    }
}

/// A response body that keeps its connection counted busy while it is sent.
struct TrackedBody {
    inner: Body,
    guard: BusyGuard,
}

impl HttpBody for TrackedBody {
    type Data = Bytes;
    type Error = axum::Error;

    fn poll_frame(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
    ) -> Poll<Option<Result<Frame<Bytes>, axum::Error>>> {
        let _ = &self.guard;
        Pin::new(&mut self.inner).poll_frame(cx)
    }

    fn is_end_stream(&self) -> bool {
        self.inner.is_end_stream()
    }

    fn size_hint(&self) -> SizeHint {
        self.inner.size_hint()
    }
}

/// The error a request body gives once its deadline has passed.
#[derive(Debug, thiserror::Error)]
#[error("the request body did not arrive within {} s", .0.as_secs())]
pub struct BodyTimeout(pub Duration);

/// Whether `error` or one of its sources is a [`BodyTimeout`].
pub fn is_body_timeout<'a>(
    error: &'a (dyn std::error::Error + 'static),
) -> Option<&'a BodyTimeout> {
    let mut current = Some(error);
    while let Some(e) = current {
        if let Some(timeout) = e.downcast_ref::<BodyTimeout>() {
            return Some(timeout);
        }
        current = e.source();
    }
    None
}

/// A request body that must be complete by a deadline set when its head arrived.
struct DeadlineBody {
    inner: Incoming,
    timeout: Duration,
    deadline: Pin<Box<tokio::time::Sleep>>,
}

impl DeadlineBody {
    fn new(inner: Incoming, timeout: Duration) -> Self {
        DeadlineBody {
            inner,
            timeout,
            deadline: Box::pin(tokio::time::sleep(timeout)),
        }
    }
}

impl HttpBody for DeadlineBody {
    type Data = Bytes;
    type Error = axum::BoxError;

    fn poll_frame(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
    ) -> Poll<Option<Result<Frame<Bytes>, axum::BoxError>>> {
        // What has arrived is delivered even late; only waiting past the deadline fails.
        match Pin::new(&mut self.inner).poll_frame(cx) {
            Poll::Pending => {}
            ready => return ready.map(|frame| frame.map(|f| f.map_err(Into::into))),
        }
        match self.deadline.as_mut().poll(cx) {
            Poll::Ready(()) => Poll::Ready(Some(Err(Box::new(BodyTimeout(self.timeout))))),
            Poll::Pending => Poll::Pending,
        }
    }

    fn is_end_stream(&self) -> bool {
        self.inner.is_end_stream()
    }

    fn size_hint(&self) -> SizeHint {
        self.inner.size_hint()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn limits(total: usize, per_ip: usize) -> NetLimits {
        NetLimits {
            max_connections: total,
            max_connections_per_ip: per_ip,
            ..NetLimits::default()
        }
    }

    const A: IpAddr = IpAddr::V4(std::net::Ipv4Addr::new(10, 0, 0, 1));
    const B: IpAddr = IpAddr::V4(std::net::Ipv4Addr::new(10, 0, 0, 2));

    #[test]
    fn a_full_address_evicts_its_own_oldest_idle_connection() {
        let registry = Registry::new(limits(10, 2));
        let first = registry.admit(A).expect("room");
        let second = registry.admit(A).expect("room");
        let other = registry.admit(B).expect("room");
        second.busy.fetch_add(1, Ordering::SeqCst);
        let third = registry.admit(A).expect("room made");
        assert!(first.evicted.is_cancelled(), "the oldest idle one goes");
        assert!(!second.evicted.is_cancelled() && !other.evicted.is_cancelled());
        // Both of A's places are now busy: a fourth is refused.
        third.busy.fetch_add(1, Ordering::SeqCst);
        assert!(registry.admit(A).is_none());
        drop(first);
        assert!(
            registry.admit(A).is_none(),
            "an evicted slot's drop frees nothing twice"
        );
        drop(third);
        assert!(registry.admit(A).is_some());
    }

    #[test]
    fn the_total_cap_evicts_the_oldest_idle_connection_of_any_address() {
        let registry = Registry::new(limits(2, 2));
        let a = registry.admit(A).expect("room");
        let b = registry.admit(B).expect("room");
        a.busy.fetch_add(1, Ordering::SeqCst);
        let _c = registry.admit(A).expect("room made");
        assert!(b.evicted.is_cancelled() && !a.evicted.is_cancelled());
    }

    #[test]
    fn body_timeouts_are_found_through_error_sources() {
        #[derive(Debug, thiserror::Error)]
        #[error("outer")]
        struct Outer(#[source] BodyTimeout);
        let e = Outer(BodyTimeout(Duration::from_secs(3)));
        assert_eq!(
            is_body_timeout(&e).map(|t| t.0),
            Some(Duration::from_secs(3))
        );
        assert!(is_body_timeout(&std::io::Error::other("x")).is_none());
    }
}
