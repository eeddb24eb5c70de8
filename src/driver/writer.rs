//! Snapshots written beside the stepping. hdf5-pure shuffles and deflates a file's chunks
//! on one thread, which left the other cores idle for 7-8 % of a 2-thread run's wall time
//! (BENCHMARKS.md, "Where the second thread waits"); on a thread of its own the write
//! overlaps the steps that follow it.
//!
//! A snapshot is announced only once it is complete on disk, renamed into place: that is
//! when the job store may list it as a restart point. At most one is in flight, so a run
//! whose snapshots come faster than they are written waits for the one before.

use std::path::Path;
use std::thread::JoinHandle;

use super::{fs_error, Event, Observer, RunError, SnapshotRecord};
use crate::io::folder;
use crate::io::snapshot::{self, IoError, Snapshot, WrittenFile};

#[derive(Default)]
pub struct Writer {
    pending: Option<Pending>,
}

struct Pending {
    index: u32,
    t_bits: u64,
    file: String,
    job: JoinHandle<Result<WrittenFile, IoError>>,
}

impl Writer {
    /// Starts writing `snap` into `dir` as snapshot `index`, once the one before is out.
    pub fn start(
        &mut self,
        dir: &Path,
        index: u32,
        snap: Snapshot,
        observer: &mut dyn Observer,
    ) -> Result<(), RunError> {
        self.finish(observer)?;
        let file = folder::snapshot_file_name(index);
        let path = dir.join(&file);
        let t_bits = snap.header.time.to_bits();
        let job = std::thread::Builder::new()
            .name("snapshot".into())
            .spawn({
                let path = path.clone();
                move || snapshot::write_snapshot(&path, &snap)
            })
            .map_err(|e| fs_error(&path, e))?;
        self.pending = Some(Pending {
            index,
            t_bits,
            file,
            job,
        });
        Ok(())
    }

    /// Announces the snapshot in flight if it is done; never waits.
    pub fn poll(&mut self, observer: &mut dyn Observer) -> Result<(), RunError> {
        if self.pending.as_ref().is_some_and(|p| p.job.is_finished()) {
            self.finish(observer)?;
        }
        Ok(())
    }

    /// Waits for the snapshot in flight, if any, and announces it.
    pub fn finish(&mut self, observer: &mut dyn Observer) -> Result<(), RunError> {
        let Some(p) = self.pending.take() else {
            return Ok(());
        };
        let written = match p.job.join() {
            Ok(written) => written?,
            // A panic while writing is the run's panic, as it was before the thread.
            Err(panic) => std::panic::resume_unwind(panic),
        };
        observer.event(Event::Snapshot(SnapshotRecord {
            index: p.index,
            t_bits: p.t_bits,
            file: p.file,
            bytes: written.bytes,
            sha256: written.sha256,
        }));
        Ok(())
    }
}
