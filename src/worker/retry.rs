//! Retries against a store that went away: exponential backoff with a cap, so that a
//! worker whose database is down waits for it instead of failing its jobs, and writes
//! what it finished once the database is back.

use std::future::Future;
use std::time::Duration;

use tokio_util::sync::CancellationToken;

use crate::store::StoreError;

/// The first pause after a failure, doubled at each failure after it up to [`MAX_PAUSE`].
pub const FIRST_PAUSE: Duration = Duration::from_millis(200);
pub const MAX_PAUSE: Duration = Duration::from_secs(10);
/// How long a finished job's record is retried before the worker gives up on it (the
/// job's lease has long expired by then; another worker resumes it from its last
/// snapshot, so its work up to that snapshot is still not lost).
pub const GIVE_UP_AFTER: Duration = Duration::from_secs(600);

/// The pauses between attempts: 0.2 s, 0.4 s, ... up to 10 s.
#[derive(Debug, Clone)]
pub struct Backoff {
    next: Duration,
}

impl Default for Backoff {
    fn default() -> Self {
        Backoff { next: FIRST_PAUSE }
    }
}

impl Backoff {
    /// The pause to take now; the next one is twice as long (up to the cap).
    pub fn next(&mut self) -> Duration {
        let pause = self.next;
        self.next = (self.next * 2).min(MAX_PAUSE);
        pause
    }

    pub fn reset(&mut self) {
        self.next = FIRST_PAUSE;
    }
}

/// Runs `op` until it succeeds, pausing by [`Backoff`] between failures, for at most
/// [`GIVE_UP_AFTER`] (then the last error). A shutdown does not cut it short: what is
/// retried here is a finished result that would otherwise be lost.
pub async fn until_stored<T, F, Fut>(what: &str, mut op: F) -> Result<T, StoreError>
where
    F: FnMut() -> Fut,
    Fut: Future<Output = Result<T, StoreError>>,
{
    let started = std::time::Instant::now();
    let mut backoff = Backoff::default();
    loop {
        match op().await {
            Ok(v) => return Ok(v),
            Err(e) if started.elapsed() >= GIVE_UP_AFTER => return Err(e),
            Err(e) => {
                let pause = backoff.next();
                tracing::warn!(error = %e, ?pause, "{what}: the store failed; retrying");
                tokio::time::sleep(pause).await;
            }
        }
    }
}

/// Sleeps `pause` unless `stop` is cancelled first; `false` if it was.
pub async fn pause_unless(stop: &CancellationToken, pause: Duration) -> bool {
    tokio::select! {
        _ = tokio::time::sleep(pause) => true,
        _ = stop.cancelled() => false,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pauses_double_up_to_the_cap_and_reset() {
        let mut b = Backoff::default();
        let pauses: Vec<u128> = (0..8).map(|_| b.next().as_millis()).collect();
        assert_eq!(pauses, [200, 400, 800, 1600, 3200, 6400, 10_000, 10_000]);
        b.reset();
        assert_eq!(b.next(), FIRST_PAUSE);
    }

    #[tokio::test]
    async fn a_store_that_comes_back_gets_the_record() {
        let mut failures = 2;
        let got = until_stored("test", || {
            let fail = failures > 0;
            failures -= 1;
            async move {
                if fail {
                    Err(StoreError::Corrupt("down".into()))
                } else {
                    Ok(7)
                }
            }
        })
        .await;
        assert_eq!(got.ok(), Some(7));
    }
}
