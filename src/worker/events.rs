//! Fan-out of a job's live events to its SSE subscribers: one `tokio::sync::broadcast`
//! channel per job that someone is watching or that is running.

use std::collections::{HashMap, HashSet};
use std::sync::{Arc, Mutex};

use serde::Serialize;
use tokio::sync::broadcast;

use crate::driver::{DiagnosticsRow, Progress};
use crate::store::{JobError, JobStatus, Snapshot};

/// Room for bursts of diagnostics rows; a subscriber that falls further behind skips
/// ahead (and re-reads the job's status from the store).
const CAPACITY: usize = 1024;

/// What SSE subscribers receive, named as the SSE event (`progress`, `diagnostics`,
/// `snapshot`, `status`).
#[derive(Debug, Clone, PartialEq)]
pub enum JobEvent {
    Progress(Progress),
    Diagnostics(DiagnosticsRow),
    Snapshot(Snapshot),
    Status(StatusEvent),
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StatusEvent {
    pub id: String,
    pub status: JobStatus,
    pub error: Option<JobError>,
}

impl JobEvent {
    /// Whether nothing follows this event.
    pub fn is_final(&self) -> bool {
        matches!(self, JobEvent::Status(s) if s.status.is_final())
    }
}

/// The broadcast channels, by job id. Cheap to clone.
#[derive(Debug, Clone, Default)]
pub struct EventHub {
    channels: Arc<Mutex<HashMap<String, broadcast::Sender<JobEvent>>>>,
}

impl EventHub {
    fn sender(&self, id: &str) -> broadcast::Sender<JobEvent> {
        let mut map = self.channels.lock().unwrap_or_else(|e| e.into_inner());
        map.entry(id.to_string())
            .or_insert_with(|| broadcast::channel(CAPACITY).0)
            .clone()
    }

    /// Subscribe before reading the job's current state, so nothing falls in between.
    pub fn subscribe(&self, id: &str) -> broadcast::Receiver<JobEvent> {
        self.sender(id).subscribe()
    }

    pub fn publish(&self, id: &str, event: JobEvent) {
        let final_event = event.is_final();
        // An error only means no one is listening.
        let _ = self.sender(id).send(event);
        if final_event {
            // Dropping the sender ends the subscribers' streams once they have read
            // everything up to and including the final status.
            let mut map = self.channels.lock().unwrap_or_else(|e| e.into_inner());
            map.remove(id);
        }
    }

    /// Forgets the channel of `id` if no one listens (after a late subscriber of a
    /// finished job has read its state from the store).
    pub fn drop_idle(&self, id: &str) {
        let mut map = self.channels.lock().unwrap_or_else(|e| e.into_inner());
        if map.get(id).is_some_and(|tx| tx.receiver_count() == 0) {
            map.remove(id);
        }
    }

    /// The jobs that someone subscribes to now.
    pub fn watched(&self) -> HashSet<String> {
        let map = self.channels.lock().unwrap_or_else(|e| e.into_inner());
        map.iter()
            .filter(|(_, tx)| tx.receiver_count() > 0)
            .map(|(id, _)| id.clone())
            .collect()
    }

    /// Channels open now (for tests of the hub's bookkeeping).
    pub fn open_channels(&self) -> usize {
        self.channels
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .len()
    }
}
