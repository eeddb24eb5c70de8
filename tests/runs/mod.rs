//! What the physics test binaries share: a scene's configuration with `--set`-style
//! overrides, the rayon pool a run steps on, and a run through the driver to its end.
// Each test binary uses its own part of this module.
#![allow(dead_code)]

use std::path::Path;

use spmhd::driver::{self, Outcome, Start, Summary};
use spmhd::spec::{resolve_with_sets, Limits, RunConfig};

/// `scene` with its defaults and the overrides `sets` (`key=value`, as `--set` takes).
pub fn config(scene: &str, sets: &[impl AsRef<str>]) -> RunConfig {
    resolve_with_sets(
        serde_json::json!({ "scene": scene }),
        sets,
        &Limits::default(),
    )
    .unwrap_or_else(|e| {
        let sets: Vec<&str> = sets.iter().map(AsRef::as_ref).collect();
        panic!("{scene} {sets:?}: {e}")
    })
}

/// A rayon pool of `threads` threads.
pub fn pool(threads: usize) -> rayon::ThreadPool {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .expect("a rayon pool")
}

/// Runs `config` fresh into `dir` on `threads` threads; panics unless it finishes.
pub fn run_in(config: &RunConfig, dir: &Path, threads: usize) -> Summary {
    match pool(threads).install(|| driver::run(config, dir, Start::Fresh, &mut ())) {
        Ok(Outcome::Finished(s)) => s,
        other => panic!("run did not finish: {other:?}"),
    }
}

/// An observer that stops a run once snapshot `.0` is out (to resume it after).
pub struct StopAfter(pub u32);

impl driver::Observer for StopAfter {
    fn event(&mut self, e: driver::Event) -> driver::Flow {
        match e {
            driver::Event::Snapshot(s) if s.index >= self.0 => driver::Flow::Stop,
            _ => driver::Flow::Continue,
        }
    }
}
