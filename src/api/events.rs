//! `GET /v1/jobs/{id}/events`: server-sent events `progress`, `diagnostics`, `snapshot`
//! and `status`. A subscriber first gets the job's current status (and progress), so a
//! late one never waits for nothing; the stream ends after the final status, or when
//! the server shuts down.
//!
//! Bounded per subscriber: `progress` and `diagnostics` events are coalesced to at most
//! one of each per [`PROGRESS_INTERVAL`] / [`DIAGNOSTICS_INTERVAL`] (the latest wins; every
//! row stays readable from `GET .../diagnostics`), `snapshot` and `status` events are
//! never dropped, and a subscriber that reads too slowly skips ahead in the job's
//! bounded broadcast ring instead of holding a queue of its own. Open streams are
//! capped in total and per caller ([`StreamCaps`]); over a cap the answer is 429.

use std::collections::{HashMap, VecDeque};
use std::convert::Infallible;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use axum::extract::{Path, State};
use axum::response::sse::{Event, KeepAlive, Sse};
use futures::stream::{self, Stream, StreamExt};
use tokio::sync::broadcast::{error::RecvError, Receiver};
use tokio::time::Instant;

use super::error::ApiError;
use super::guard::Caller;
use super::AppState;
use crate::store::{Job, Store};
use crate::worker::{JobEvent, StatusEvent};

/// At most one `progress` event per interval to each subscriber (4 a second).
pub const PROGRESS_INTERVAL: Duration = Duration::from_millis(250);
/// At most one `diagnostics` event per interval to each subscriber (4 a second).
pub const DIAGNOSTICS_INTERVAL: Duration = Duration::from_millis(250);
pub const DEFAULT_MAX_STREAMS: usize = 256;
pub const DEFAULT_MAX_STREAMS_PER_CALLER: usize = 16;
/// `Retry-After` of a 429 over the stream caps.
const RETRY_AFTER_S: u64 = 5;

/// Caps on open event streams.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StreamCaps {
    pub total: usize,
    pub per_caller: usize,
}

impl Default for StreamCaps {
    fn default() -> Self {
        StreamCaps {
            total: DEFAULT_MAX_STREAMS,
            per_caller: DEFAULT_MAX_STREAMS_PER_CALLER,
        }
    }
}

/// The open event streams, counted against [`StreamCaps`]. Cheap to clone.
#[derive(Debug, Clone, Default)]
pub struct Streams {
    caps: StreamCaps,
    open: Arc<Mutex<OpenStreams>>,
}

#[derive(Debug, Default)]
struct OpenStreams {
    total: usize,
    by_caller: HashMap<String, usize>,
}

/// One open stream's place; dropping it (the stream ends or its client goes) frees it.
pub struct StreamPermit {
    open: Arc<Mutex<OpenStreams>>,
    caller: String,
}

impl Streams {
    pub fn new(caps: StreamCaps) -> Self {
        Streams {
            caps,
            open: Arc::default(),
        }
    }

    /// A place for one more stream of `caller`, or a 429 naming the cap that is full.
    pub fn try_open(&self, caller: &str) -> Result<StreamPermit, ApiError> {
        let mut open = self.open.lock().unwrap_or_else(|e| e.into_inner());
        let mine = open.by_caller.get(caller).copied().unwrap_or(0);
        let full = if open.total >= self.caps.total {
            Some(format!("the server has {} event streams open", open.total))
        } else if mine >= self.caps.per_caller {
            Some(format!(
                "at most {} event streams per caller are open at once",
                self.caps.per_caller
            ))
        } else {
            None
        };
        if let Some(message) = full {
            return Err(ApiError::TooManyRequests {
                code: "too_many_streams",
                message,
                retry_after_s: RETRY_AFTER_S,
            });
        }
        open.total += 1;
        *open.by_caller.entry(caller.to_string()).or_insert(0) += 1;
        Ok(StreamPermit {
            open: self.open.clone(),
            caller: caller.to_string(),
        })
    }

    /// Streams open now.
    pub fn open_count(&self) -> usize {
        self.open.lock().unwrap_or_else(|e| e.into_inner()).total
    }
}

impl Drop for StreamPermit {
    fn drop(&mut self) {
        let mut open = self.open.lock().unwrap_or_else(|e| e.into_inner());
        open.total = open.total.saturating_sub(1);
        if let Some(n) = open.by_caller.get_mut(&self.caller) {
            *n = n.saturating_sub(1);
            if *n == 0 {
                open.by_caller.remove(&self.caller);
            }
        }
    }
}

pub async fn events(
    State(s): State<AppState>,
    Path(id): Path<String>,
    Caller(caller): Caller,
) -> Result<Sse<impl Stream<Item = Result<Event, Infallible>>>, ApiError> {
    s.store
        .get_job(&id)
        .await?
        .ok_or_else(|| ApiError::job_not_found(&id))?;
    let permit = s.streams.try_open(&caller)?;
    // Subscribe, then read: an event published in between is both in the store and in
    // the channel, never in neither.
    let rx = s.events.subscribe(&id);
    let job = s
        .store
        .get_job(&id)
        .await?
        .ok_or_else(|| ApiError::job_not_found(&id))?;
    let done = job.status.is_final();
    let rx = if done {
        drop(rx);
        s.events.drop_idle(&id);
        None
    } else {
        Some(rx)
    };
    let head = stream::iter(current(&job));
    let tail = follow(rx, s.store.clone(), id);
    let shutdown = s.worker.shutdown_token().cancelled_owned();
    let events = head
        .chain(tail)
        .map(move |event| {
            // The permit lives as long as the stream.
            let _ = &permit;
            Ok(event)
        })
        .take_until(shutdown);
    Ok(Sse::new(events).keep_alive(KeepAlive::default()))
}

/// The job's state now, as events.
fn current(job: &Job) -> Vec<Event> {
    let mut events = vec![sse(&job.id, &JobEvent::Status(status_of(job)))];
    if let Some(p) = job.progress {
        events.push(sse(&job.id, &JobEvent::Progress(p)));
    }
    events
}

fn status_of(job: &Job) -> StatusEvent {
    StatusEvent {
        id: job.id.clone(),
        status: job.status,
        error: job.error.clone(),
    }
}

/// Holds back events of one kind so that at most one leaves per interval; the latest
/// one held is the one that leaves.
struct Throttle {
    every: Duration,
    next: Instant,
    held: Option<JobEvent>,
}

impl Throttle {
    fn new(every: Duration) -> Self {
        Throttle {
            every,
            next: Instant::now(),
            held: None,
        }
    }

    /// `event` if one may leave now, else holds it (replacing an older one).
    fn offer(&mut self, event: JobEvent, now: Instant) -> Option<JobEvent> {
        if now >= self.next && self.held.is_none() {
            self.next = now + self.every;
            Some(event)
        } else {
            self.held = Some(event);
            None
        }
    }

    /// The held event once its time has come.
    fn due(&mut self, now: Instant) -> Option<JobEvent> {
        if now < self.next {
            return None;
        }
        let event = self.held.take()?;
        self.next = now + self.every;
        Some(event)
    }

    /// When the held event is due, if one is held.
    fn wake(&self) -> Option<Instant> {
        self.held.as_ref().map(|_| self.next)
    }
}

/// A subscriber's live events after the head, coalesced and in order.
struct Follow {
    rx: Receiver<JobEvent>,
    store: Store,
    id: String,
    progress: Throttle,
    diagnostics: Throttle,
    out: VecDeque<Event>,
    ended: bool,
}

impl Follow {
    /// Waits until at least one event can be sent, or the stream ends.
    async fn fill(&mut self) {
        while self.out.is_empty() && !self.ended {
            let now = Instant::now();
            for throttle in [&mut self.diagnostics, &mut self.progress] {
                if let Some(event) = throttle.due(now) {
                    self.out.push_back(sse(&self.id, &event));
                }
            }
            if !self.out.is_empty() {
                return;
            }
            let wake = [self.diagnostics.wake(), self.progress.wake()]
                .into_iter()
                .flatten()
                .min();
            let received = match wake {
                Some(at) => tokio::select! {
                    r = self.rx.recv() => r,
                    () = tokio::time::sleep_until(at) => continue,
                },
                None => self.rx.recv().await,
            };
            self.take(received, Instant::now()).await;
        }
    }

    async fn take(&mut self, received: Result<JobEvent, RecvError>, now: Instant) {
        match received {
            Ok(event @ JobEvent::Progress(_)) => {
                if let Some(e) = self.progress.offer(event, now) {
                    self.out.push_back(sse(&self.id, &e));
                }
            }
            Ok(event @ JobEvent::Diagnostics(_)) => {
                if let Some(e) = self.diagnostics.offer(event, now) {
                    self.out.push_back(sse(&self.id, &e));
                }
            }
            Ok(event) => {
                // Older held events go first, so the stream stays in order.
                self.flush_held();
                self.ended = event.is_final();
                self.out.push_back(sse(&self.id, &event));
            }
            // Too slow a reader skipped events; it must not miss the end.
            Err(RecvError::Lagged(_)) => {
                if let Ok(Some(job)) = self.store.get_job(&self.id).await {
                    if job.status.is_final() {
                        self.flush_held();
                        self.out
                            .push_back(sse(&self.id, &JobEvent::Status(status_of(&job))));
                        self.ended = true;
                    }
                }
            }
            Err(RecvError::Closed) => {
                self.flush_held();
                self.ended = true;
            }
        }
    }

    fn flush_held(&mut self) {
        for throttle in [&mut self.diagnostics, &mut self.progress] {
            if let Some(event) = throttle.held.take() {
                self.out.push_back(sse(&self.id, &event));
            }
        }
    }
}

/// Live events until the final status (nothing when `rx` is `None`).
fn follow(rx: Option<Receiver<JobEvent>>, store: Store, id: String) -> impl Stream<Item = Event> {
    let follow = rx.map(|rx| Follow {
        rx,
        store,
        id,
        progress: Throttle::new(PROGRESS_INTERVAL),
        diagnostics: Throttle::new(DIAGNOSTICS_INTERVAL),
        out: VecDeque::new(),
        ended: false,
    });
    stream::unfold(follow, |state| async move {
        let mut f = state?;
        f.fill().await;
        let event = f.out.pop_front()?;
        Some((event, Some(f)))
    })
}

fn sse(id: &str, event: &JobEvent) -> Event {
    let (name, data) = match event {
        JobEvent::Progress(p) => ("progress", serde_json::to_value(p)),
        JobEvent::Diagnostics(row) => ("diagnostics", serde_json::to_value(row)),
        JobEvent::Snapshot(snap) => ("snapshot", Ok(super::snapshots::view(id, snap))),
        JobEvent::Status(st) => ("status", serde_json::to_value(st)),
    };
    let data = data.unwrap_or(serde_json::Value::Null);
    Event::default().event(name).data(data.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stream_caps_count_in_total_and_per_caller() {
        let streams = Streams::new(StreamCaps {
            total: 3,
            per_caller: 2,
        });
        let a1 = streams.try_open("a").expect("a1");
        let _a2 = streams.try_open("a").expect("a2");
        assert!(matches!(
            streams.try_open("a"),
            Err(ApiError::TooManyRequests { .. })
        ));
        let _b1 = streams.try_open("b").expect("b1");
        assert!(streams.try_open("c").is_err(), "the total is full");
        drop(a1);
        assert_eq!(streams.open_count(), 2);
        assert!(streams.try_open("c").is_ok());
    }
}
