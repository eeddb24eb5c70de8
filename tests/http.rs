//! The listener (`spmhd::net`) and the request guards on a real socket, in process:
//! slow and idle clients are cut, the connection caps hold under an idle flood while
//! `/healthz` still answers, oversized bodies are refused before they are read, and
//! `Host`/`Origin` are checked. No workers run: submitted jobs stay queued.

use std::net::SocketAddr;
use std::sync::Arc;
use std::time::{Duration, Instant};

use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpSocket, TcpStream};

use spmhd::api::guard::HostPolicy;
use spmhd::api::{self, AppState};
use spmhd::net::{self, NetLimits};
use spmhd::spec::Limits;
use spmhd::store::Store;
use spmhd::worker::{DriverRunner, EventHub, WorkerConfig, WorkerHandle};

/// Headroom on top of a configured timeout before a test calls the server late: the
/// scheduler of a loaded two-core machine, not the server's bound.
const SLACK: Duration = Duration::from_secs(5);

struct Live {
    addr: SocketAddr,
    stop: Option<tokio::sync::oneshot::Sender<()>>,
    task: Option<tokio::task::JoinHandle<()>>,
    _dir: tempfile::TempDir,
}

impl Live {
    async fn start(limits: NetLimits) -> Live {
        let dir = tempfile::tempdir().expect("tempdir");
        let store = Store::open(&dir.path().join("spmhd.sqlite"))
            .await
            .expect("store");
        let config = WorkerConfig::new(dir.path().join("jobs"), 1, 1);
        let worker = WorkerHandle::new(store, EventHub::default(), Arc::new(DriverRunner), config);
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0")
            .await
            .expect("bind");
        let addr = listener.local_addr().expect("addr");
        let policy = HostPolicy::new(addr, &[]).expect("policy");
        let app = api::app(AppState::new(worker, Limits::default()), policy);
        let (tx, rx) = tokio::sync::oneshot::channel::<()>();
        let task = tokio::spawn(net::serve(listener, app, limits, async {
            let _ = rx.await;
        }));
        Live {
            addr,
            stop: Some(tx),
            task: Some(task),
            _dir: dir,
        }
    }

    fn url(&self, path: &str) -> String {
        format!("http://{}{path}", self.addr)
    }

    async fn stop(mut self) {
        if let Some(tx) = self.stop.take() {
            let _ = tx.send(());
        }
        if let Some(task) = self.task.take() {
            tokio::time::timeout(Duration::from_secs(20), task)
                .await
                .expect("the listener stops")
                .expect("listener task");
        }
    }
}

fn limits(header_s: u64, body_s: u64, total: usize, per_ip: usize) -> NetLimits {
    NetLimits {
        max_connections: total,
        max_connections_per_ip: per_ip,
        header_read_timeout: Duration::from_secs(header_s),
        body_read_timeout: Duration::from_secs(body_s),
    }
}

/// Reads until the server closes the connection (or `within` passes); returns what
/// was read and whether it closed.
async fn read_to_close(stream: &mut TcpStream, within: Duration) -> (String, bool) {
    let mut got = Vec::new();
    let mut buf = [0u8; 4096];
    let deadline = Instant::now() + within;
    loop {
        let left = deadline.saturating_duration_since(Instant::now());
        match tokio::time::timeout(left, stream.read(&mut buf)).await {
            Ok(Ok(0)) | Ok(Err(_)) => return (String::from_utf8_lossy(&got).into(), true),
            Ok(Ok(n)) => got.extend_from_slice(&buf[..n]),
            Err(_) => return (String::from_utf8_lossy(&got).into(), false),
        }
    }
}

fn status_of(response: &str) -> Option<u16> {
    response
        .strip_prefix("HTTP/1.1 ")
        .or_else(|| response.strip_prefix("HTTP/1.0 "))
        .and_then(|r| r.get(..3))
        .and_then(|c| c.parse().ok())
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_client_trickling_its_headers_is_cut_by_the_header_timeout() {
    let live = Live::start(limits(1, 30, 64, 64)).await;
    let mut stream = TcpStream::connect(live.addr).await.expect("connect");
    let request = format!("GET /healthz HTTP/1.1\r\nHost: {}\r\nX-Slow: ", live.addr);
    let started = Instant::now();
    let mut cut = false;
    // One byte every 100 ms: the head would take far longer than the 1 s allowed.
    for byte in request.bytes().chain(std::iter::repeat(b'a')) {
        if stream.write_all(&[byte]).await.is_err() {
            cut = true;
            break;
        }
        let mut probe = [0u8; 256];
        match tokio::time::timeout(Duration::from_millis(100), stream.read(&mut probe)).await {
            Ok(Ok(0)) | Ok(Err(_)) => {
                cut = true;
                break;
            }
            Ok(Ok(n)) => {
                let text = String::from_utf8_lossy(&probe[..n]).to_string();
                // Hyper may answer 408 before closing; nothing else is acceptable.
                assert!(text.starts_with("HTTP/1.1 408"), "{text}");
            }
            Err(_) => {}
        }
        if started.elapsed() > Duration::from_secs(1) + SLACK {
            break;
        }
    }
    assert!(cut, "still connected after {:?}", started.elapsed());
    live.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn idle_connections_and_idle_keep_alives_are_closed() {
    let live = Live::start(limits(1, 30, 64, 64)).await;
    // Silent from the start.
    let mut silent = TcpStream::connect(live.addr).await.expect("connect");
    let (text, closed) = read_to_close(&mut silent, Duration::from_secs(1) + SLACK).await;
    assert!(closed, "a silent connection stayed open");
    assert!(
        text.is_empty() || text.starts_with("HTTP/1.1 408"),
        "{text}"
    );

    // Kept alive after an answer, then silent.
    let mut kept = TcpStream::connect(live.addr).await.expect("connect");
    let request = format!("GET /healthz HTTP/1.1\r\nHost: {}\r\n\r\n", live.addr);
    kept.write_all(request.as_bytes()).await.expect("write");
    let (text, closed) = read_to_close(&mut kept, Duration::from_secs(1) + SLACK).await;
    assert_eq!(status_of(&text), Some(200), "{text}");
    assert!(closed, "an idle keep-alive connection stayed open: {text}");
    live.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_body_that_does_not_arrive_in_time_is_a_408() {
    let live = Live::start(limits(30, 1, 64, 64)).await;
    let mut stream = TcpStream::connect(live.addr).await.expect("connect");
    let head = format!(
        "POST /v1/jobs HTTP/1.1\r\nHost: {}\r\nContent-Type: application/json\r\n\
         Content-Length: 100\r\n\r\n{{\"scene\"",
        live.addr
    );
    stream.write_all(head.as_bytes()).await.expect("write");
    let (text, closed) = read_to_close(&mut stream, Duration::from_secs(1) + SLACK).await;
    assert_eq!(status_of(&text), Some(408), "{text}");
    assert!(text.contains("\"request_timeout\""), "{text}");
    assert!(closed, "the connection of a timed-out body stays open");
    live.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_declared_length_over_the_limit_is_a_413_before_any_body_is_sent() {
    // With a 30 s body timeout, an answer within the slack shows that no body was awaited.
    let live = Live::start(limits(30, 30, 64, 64)).await;
    let mut stream = TcpStream::connect(live.addr).await.expect("connect");
    let head = format!(
        "POST /v1/jobs HTTP/1.1\r\nHost: {}\r\nContent-Type: application/json\r\n\
         Content-Length: 1000000000\r\n\r\n",
        live.addr
    );
    stream.write_all(head.as_bytes()).await.expect("write");
    let (text, closed) = read_to_close(&mut stream, SLACK).await;
    assert_eq!(status_of(&text), Some(413), "{text}");
    assert!(text.contains("\"body_too_large\""), "{text}");
    assert!(
        closed,
        "the unread body would be taken for the next request"
    );
    live.stop().await;
}

/// Opens `n` connections from `local` (an address of the loopback network) that send
/// nothing.
async fn flood(server: SocketAddr, local: [u8; 4], n: usize) -> Vec<TcpStream> {
    let mut streams = Vec::with_capacity(n);
    for _ in 0..n {
        let socket = TcpSocket::new_v4().expect("socket");
        socket
            .bind(SocketAddr::from((local, 0)))
            .expect("bind a loopback address");
        if let Ok(s) = socket.connect(server).await {
            streams.push(s);
        }
    }
    streams
}

/// How many of `streams` the server still holds open: the others read as closed (or
/// carry its 503).
async fn still_open(streams: &mut [TcpStream]) -> usize {
    // Evicted connections close on their own tasks: let them run.
    tokio::time::sleep(Duration::from_millis(300)).await;
    let mut open = 0;
    for s in streams.iter_mut() {
        let mut buf = [0u8; 512];
        match tokio::time::timeout(Duration::from_millis(2), s.read(&mut buf)).await {
            Err(_) => open += 1,
            Ok(Ok(n)) if n > 0 => {
                let text = String::from_utf8_lossy(&buf[..n]);
                assert_eq!(status_of(&text), Some(503), "{text}");
            }
            Ok(_) => {}
        }
    }
    open
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_idle_flood_is_held_to_the_caps_and_healthz_still_answers() {
    const TOTAL: usize = 48;
    const PER_IP: usize = 32;
    const FLOOD: usize = 3000;
    let live = Live::start(limits(60, 30, TOTAL, PER_IP)).await;
    let client = reqwest::Client::builder()
        .timeout(SLACK)
        .build()
        .expect("client");

    // From another address: that address is held to its own cap.
    let mut other = flood(live.addr, [127, 0, 0, 2], FLOOD).await;
    let r = client
        .get(live.url("/healthz"))
        .send()
        .await
        .expect("healthz");
    assert_eq!(r.status(), 200);
    assert!(still_open(&mut other).await <= PER_IP);

    // From the prober's own address: the oldest idle connections make room.
    let mut same = flood(live.addr, [127, 0, 0, 1], FLOOD).await;
    for _ in 0..3 {
        let r = client
            .get(live.url("/healthz"))
            .header("connection", "close")
            .send()
            .await
            .expect("healthz under an idle flood from the same address");
        assert_eq!(r.status(), 200);
    }
    let open = still_open(&mut same).await + still_open(&mut other).await;
    assert!(open <= TOTAL, "{open} idle connections held, cap {TOTAL}");
    drop((same, other));
    live.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn when_every_connection_is_busy_a_newcomer_gets_a_503() {
    const PER_IP: usize = 3;
    let live = Live::start(limits(30, 30, 64, PER_IP)).await;
    // Requests in flight: heads sent, bodies still to come.
    let mut busy = Vec::new();
    for _ in 0..PER_IP {
        let mut s = TcpStream::connect(live.addr).await.expect("connect");
        let head = format!(
            "POST /v1/jobs HTTP/1.1\r\nHost: {}\r\nContent-Type: application/json\r\n\
             Content-Length: 20\r\n\r\n{{",
            live.addr
        );
        s.write_all(head.as_bytes()).await.expect("write");
        busy.push(s);
    }
    tokio::time::sleep(Duration::from_millis(200)).await;
    let mut late = TcpStream::connect(live.addr).await.expect("connect");
    let (text, closed) = read_to_close(&mut late, SLACK).await;
    assert_eq!(status_of(&text), Some(503), "{text}");
    assert!(
        text.contains("\"overloaded\"") && text.contains("retry-after"),
        "{text}"
    );
    assert!(closed);
    // The busy ones were not touched: one finishes its body and is answered.
    let s = &mut busy[0];
    s.write_all(b"\"scene\": \"sod\"}    ")
        .await
        .expect("write");
    let mut buf = [0u8; 1024];
    let n = tokio::time::timeout(SLACK, s.read(&mut buf))
        .await
        .expect("answered")
        .expect("read");
    assert_eq!(status_of(&String::from_utf8_lossy(&buf[..n])), Some(201));
    live.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn host_and_origin_are_checked_on_the_socket() {
    let live = Live::start(limits(10, 10, 64, 64)).await;
    let raw = |head: String| async move {
        let mut s = TcpStream::connect(live.addr).await.expect("connect");
        s.write_all(head.as_bytes()).await.expect("write");
        let (text, _) = read_to_close(&mut s, SLACK).await;
        text
    };
    let port = live.addr.port();
    let cases = [
        (
            format!("GET /healthz HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nConnection: close\r\n\r\n"),
            200,
        ),
        (
            format!("GET /healthz HTTP/1.1\r\nHost: localhost:{port}\r\nConnection: close\r\n\r\n"),
            200,
        ),
        (
            format!(
                "GET /healthz HTTP/1.1\r\nHost: rebind.example:{port}\r\nConnection: close\r\n\r\n"
            ),
            421,
        ),
        ("GET /healthz HTTP/1.0\r\n\r\n".to_string(), 400),
        (
            format!(
                "POST /v1/jobs/x/cancel HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\n\
                 Origin: http://evil.example\r\nContent-Length: 0\r\nConnection: close\r\n\r\n"
            ),
            403,
        ),
        (
            format!(
                "POST /v1/jobs/x/cancel HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\n\
                 Origin: http://127.0.0.1:{port}\r\nContent-Length: 0\r\nConnection: close\r\n\r\n"
            ),
            404,
        ),
    ];
    for (head, want) in cases {
        let text = raw(head.clone()).await;
        assert_eq!(status_of(&text), Some(want), "{head:?} -> {text}");
    }
    live.stop().await;
}
