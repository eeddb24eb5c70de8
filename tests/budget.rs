//! A run's budgets (`driver::Budget`): each one stops the run with its own error, the
//! snapshots written before it stay, and a resumed run counts what it spent before.

use serde_json::json;

use spmhd::driver::{self, Budget, RunError, Start};
use spmhd::io::folder;
use spmhd::spec::{self, Limits, RunConfig};

fn config() -> RunConfig {
    spec::resolve_with_sets(
        json!({"scene": "sod"}),
        &["resolution=100", "snapshot_interval=0.02"],
        &Limits::default(),
    )
    .expect("config")
}

fn passed(result: Result<driver::Outcome, RunError>) -> driver::BudgetExceeded {
    match result {
        Err(RunError::Budget(b)) => b,
        other => panic!("expected a budget error, got {other:?}"),
    }
}

#[test]
fn each_budget_stops_the_run_by_name_and_keeps_its_snapshots() {
    let c = config();
    let wall = Budget {
        max_wall_s: 0.0,
        ..Budget::UNLIMITED
    };
    let steps = Budget {
        max_particle_steps: 5_000,
        ..Budget::UNLIMITED
    };
    for (budget, what) in [(wall, "wall_s"), (steps, "particle_steps")] {
        let dir = tempfile::tempdir().expect("tempdir");
        let b = passed(driver::run_bounded(
            &c,
            dir.path(),
            Start::Fresh,
            &mut (),
            &budget,
        ));
        assert_eq!(b.what, what);
        assert!(b.used > b.limit, "{b:?}");
        let kept = folder::list_complete_snapshots(dir.path()).expect("list");
        assert!(!kept.is_empty(), "{what}: the first snapshot is kept");
    }
}

#[test]
fn the_byte_budget_is_never_passed_and_a_resumed_run_counts_earlier_snapshots() {
    let c = config();
    let dir = tempfile::tempdir().expect("tempdir");
    driver::run(&c, dir.path(), Start::Fresh, &mut ()).expect("an unbounded run");
    let sizes: Vec<u64> = folder::list_complete_snapshots(dir.path())
        .expect("list")
        .iter()
        .map(|(_, p)| std::fs::metadata(p).expect("size").len())
        .collect();
    let all: u64 = sizes.iter().sum();
    assert!(sizes.len() > 5, "{sizes:?}");

    // Room for three and a half first snapshots: two or three fit, then the run stops
    // before the one that would not.
    let cap = sizes[0] * 7 / 2;
    let bytes = Budget {
        max_bytes: cap,
        ..Budget::UNLIMITED
    };
    let fresh = tempfile::tempdir().expect("tempdir");
    let b = passed(driver::run_bounded(
        &c,
        fresh.path(),
        Start::Fresh,
        &mut (),
        &bytes,
    ));
    assert_eq!(b.what, "bytes");
    let kept = folder::list_complete_snapshots(fresh.path()).expect("list");
    let on_disk: u64 = kept
        .iter()
        .map(|(_, p)| std::fs::metadata(p).expect("size").len())
        .sum();
    assert!(
        on_disk <= cap && kept.len() >= 2,
        "{} files, {on_disk} of {cap} bytes",
        kept.len()
    );
    // Resumed with the same budget, it stops before its next snapshot: the folder's
    // earlier ones count.
    let again = passed(driver::run_bounded(
        &c,
        fresh.path(),
        Start::Resume,
        &mut (),
        &bytes,
    ));
    assert_eq!(again.what, "bytes");
    assert_eq!(
        folder::list_complete_snapshots(fresh.path())
            .expect("list")
            .len(),
        kept.len()
    );
    // And with room for all, it finishes.
    let room = Budget {
        max_bytes: all * 2,
        ..Budget::UNLIMITED
    };
    driver::run_bounded(&c, fresh.path(), Start::Resume, &mut (), &room).expect("finishes");
}
