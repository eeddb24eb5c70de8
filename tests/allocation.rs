//! The engine's steps allocate nothing once its buffers have grown to the run (issue 6:
//! "no allocation per step"): every heap allocation of the process is counted by this
//! binary's allocator, the rayon threads' included, so this file holds one test alone
//! (the harness runs nothing else beside it).
//!
//! Fresh allocations and reallocations are counted apart. A step may still grow a
//! buffer it keeps, where a particle's candidate list outgrows what it has held so far
//! (as a shock reaches it), but never allocate a new one: scratch is lent from pools
//! that live as long as the engine, made with a buffer per thread. The count must not
//! hang on rayon's scheduling: on a loaded machine (or pinned to one core with `taskset
//! -c 0`) the second thread of the 2D run below first took a share of the force pass
//! after fifty steps, and its buffer was then made.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicU64, Ordering};

use spmhd::engine;
use spmhd::scenes;

mod runs;

/// The system allocator, counting allocations and reallocations.
struct Counting;

static ALLOCATIONS: AtomicU64 = AtomicU64::new(0);
static GROWTHS: AtomicU64 = AtomicU64::new(0);

// SAFETY: every call is passed on unchanged to the system allocator.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.alloc(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.alloc_zeroed(layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        GROWTHS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static COUNTING: Counting = Counting;

/// What a stretch of steps allocated.
#[derive(Debug)]
struct Allocated {
    particles: usize,
    /// Fresh allocations, step by step.
    fresh: Vec<u64>,
    /// Reallocations over all the steps.
    growths: u64,
}

/// The time the steps aim at: far enough that `warm_up + steps` steps never reach it,
/// and not a run's `t_end` (the scenes refuse one past their references' validity,
/// which for `sod` and `sedov` comes within 80 steps).
const TARGET: f64 = 1.0;

/// The allocations of `steps` steps of `scene` after `warm_up` steps, on two threads.
fn allocated(scene: &str, sets: &[&str], warm_up: u64, steps: u64) -> Allocated {
    let config = runs::config(scene, sets);
    let s = scenes::find(scene).expect("a known scene");
    runs::pool(2).install(|| {
        let mut sim = engine::build(&config, s.setup(&config)).expect("a valid set-up");
        let mut fresh = Vec::with_capacity(steps as usize);
        let mut growths = 0;
        while sim.clock().step < warm_up + steps && sim.clock().t < TARGET {
            let before = (
                ALLOCATIONS.load(Ordering::Relaxed),
                GROWTHS.load(Ordering::Relaxed),
            );
            sim.step(TARGET).expect("a step");
            if sim.clock().step > warm_up {
                fresh.push(ALLOCATIONS.load(Ordering::Relaxed) - before.0);
                growths += GROWTHS.load(Ordering::Relaxed) - before.1;
            }
        }
        Allocated {
            particles: sim.len(),
            fresh,
            growths,
        }
    })
}

#[test]
fn steps_allocate_nothing_once_the_buffers_have_grown() {
    // Global and block steps, hydro and MHD; 40 steps take each past a re-sort of the
    // particles in memory (every 32 steps).
    for (scene, sets) in [
        ("sod", &["dim=3", "resolution=16"][..]),
        (
            "sedov",
            &["dim=3", "resolution=16", "timestepping=block"][..],
        ),
        (
            "sedov",
            &["dim=2", "resolution=32", "timestepping=global"][..],
        ),
        ("orszag_tang", &["resolution=32", "t_end=1"][..]),
    ] {
        let a = allocated(scene, sets, 40, 40);
        println!("{scene} {sets:?}: {a:?}");
        assert_eq!(a.fresh.len(), 40, "{scene} {sets:?}: the run ended early");
        assert!(a.fresh.iter().all(|&c| c == 0), "{scene} {sets:?}: {a:?}");
        assert!(
            a.growths * 2 < a.particles as u64,
            "{scene} {sets:?}: {a:?}"
        );
    }
}
