//! Hostile input at the boundary: the specification parser and the HDF5 reader behind
//! restarts take any input and answer with a typed error, never a panic, and never an
//! allocation beyond what the input's size allows.

use std::alloc::{GlobalAlloc, Layout, System};
use std::path::Path;
use std::sync::atomic::{AtomicUsize, Ordering};

use proptest::prelude::*;
use serde_json::{json, Value};

use spmhd::driver::{self, Start};
use spmhd::io::snapshot;
use spmhd::spec::{self, Limits, RunSpec};

/// The system allocator, remembering the largest single request.
struct Watched;

static LARGEST: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Watched {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        LARGEST.fetch_max(layout.size(), Ordering::Relaxed);
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        LARGEST.fetch_max(new_size, Ordering::Relaxed);
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static ALLOCATOR: Watched = Watched;

/// No allocation of a hostile file's reading may exceed this: the files here are a few
/// tens of kilobytes, so anything near it means a declared size was believed.
const ALLOCATION_CAP: usize = 64 << 20;

/// JSON values built from the specification's own keys and values near their edges.
fn json_value() -> impl Strategy<Value = Value> {
    let keys = prop::sample::select(vec![
        "scene",
        "dim",
        "resolution",
        "t_end",
        "kernel",
        "hfact",
        "eos",
        "type",
        "gamma",
        "cs",
        "viscosity",
        "switch",
        "alpha_max",
        "alpha_min",
        "beta",
        "conductivity",
        "alpha_u",
        "mhd",
        "cleaning",
        "resistivity",
        "borve",
        "cleaning_sigma",
        "overcleaning",
        "timestepping",
        "courant",
        "force_factor",
        "h_tolerance",
        "snapshot_interval",
        "params",
        "amplitude",
        "seed",
        "bogus",
    ]);
    let leaf = prop_oneof![
        Just(Value::Null),
        any::<bool>().prop_map(Value::Bool),
        any::<i64>().prop_map(Value::from),
        any::<u64>().prop_map(Value::from),
        prop::num::f64::ANY
            .prop_map(|f| serde_json::Number::from_f64(f).map_or(Value::Null, Value::Number)),
        prop::sample::select(vec![
            "sod",
            "sedov",
            "sound_wave",
            "orszag_tang",
            "m4",
            "wendland_c6",
            "adiabatic",
            "isothermal",
            "cullen_dehnen",
            "block",
            "",
            "\u{0}",
        ])
        .prop_map(|s| Value::String(s.into())),
        prop::sample::select(vec![
            0.0, 1e-300, 1e308, -1.0, 0.5, 1.0, 3.0, 4194304.0, 1e-12
        ])
        .prop_map(Value::from),
    ];
    leaf.prop_recursive(4, 64, 8, move |inner| {
        prop_oneof![
            prop::collection::vec(inner.clone(), 0..4).prop_map(Value::Array),
            prop::collection::btree_map(keys.clone(), inner, 0..8).prop_map(|m| Value::Object(
                m.into_iter().map(|(k, v)| (k.to_string(), v)).collect()
            )),
        ]
    })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 2000, ..ProptestConfig::default() })]

    #[test]
    fn any_specification_value_resolves_or_names_a_field(v in json_value()) {
        let mut spec = v;
        if let Value::Object(m) = &mut spec {
            m.entry("scene").or_insert(json!("sod"));
        }
        // Small limits keep the accepted runs' particle counts cheap to compute.
        let limits = Limits { max_particles: 100_000, max_snapshots: 1_000 };
        match RunSpec::from_value(spec).and_then(|s| s.resolve(&limits)) {
            Ok(c) => {
                prop_assert!(c.courant >= spec::bounds::FACTOR_MIN);
                prop_assert!(spec::snapshot_count(0.0, c.t_end, c.snapshot_interval) <= 1_000.0);
            }
            Err(e) => prop_assert!(!e.code.is_empty()),
        }
    }

    #[test]
    fn any_text_parses_or_is_refused_as_json(text in ".{0,200}") {
        let _ = RunSpec::from_json(&text);
    }

    #[test]
    fn set_paths_never_panic(path in "[a-z_.]{0,20}", value in ".{0,20}") {
        let mut v = json!({"scene": "sod"});
        let _ = spec::apply_set(&mut v, &format!("{path}={value}"));
    }
}

/// A real snapshot's bytes, from a few steps of 1D Sod.
fn real_snapshot(dir: &Path) -> (spec::RunConfig, Vec<u8>) {
    let config = spec::resolve_with_sets(
        json!({"scene": "sod"}),
        &["resolution=20", "t_end=0.002", "snapshot_interval=0.001"],
        &Limits::default(),
    )
    .expect("config");
    driver::run(&config, dir, Start::Fresh, &mut ()).expect("run");
    let bytes = std::fs::read(dir.join("snapshot_0002.h5")).expect("snapshot");
    (config, bytes)
}

/// What a resumed run of a damaged file may spend, as the service bounds a job: the real
/// run takes a few hundred particle-steps.
const RESUME_BUDGET: driver::Budget = driver::Budget {
    max_particle_steps: 1_000_000,
    max_wall_s: 10.0,
    max_bytes: 1 << 26,
};

/// Mutations of a file: bytes overwritten, a tail cut, a block zeroed or set to 0xff.
#[derive(Debug, Clone)]
enum Damage {
    Set { at: usize, byte: u8 },
    Cut { keep: usize },
    Fill { at: usize, len: usize, byte: u8 },
}

fn damage() -> impl Strategy<Value = Vec<Damage>> {
    let one = prop_oneof![
        (any::<usize>(), any::<u8>()).prop_map(|(at, byte)| Damage::Set { at, byte }),
        any::<usize>().prop_map(|keep| Damage::Cut { keep }),
        (
            any::<usize>(),
            1usize..64,
            prop::sample::select(vec![0u8, 0xff, 0x7f])
        )
            .prop_map(|(at, len, byte)| Damage::Fill { at, len, byte }),
    ];
    prop::collection::vec(one, 1..6)
}

fn apply(file: &[u8], damage: &[Damage]) -> Vec<u8> {
    let mut out = file.to_vec();
    for d in damage {
        let n = out.len().max(1);
        match *d {
            Damage::Set { at, byte } => {
                if let Some(b) = out.get_mut(at % n) {
                    *b = byte;
                }
            }
            Damage::Cut { keep } => out.truncate(keep % n),
            Damage::Fill { at, len, byte } => {
                let start = at % n;
                let end = (start + len).min(out.len());
                out[start.min(end)..end].fill(byte);
            }
        }
    }
    out
}

#[test]
fn damaged_snapshots_are_refused_by_the_restart_reader_without_panic_or_huge_allocation() {
    let dir = tempfile::tempdir().expect("tempdir");
    let (config, file) = real_snapshot(dir.path());
    let n = file.len();
    let resume_dir = tempfile::tempdir().expect("tempdir");
    let target = resume_dir.path().join("snapshot_0000.h5");
    let mut runner = proptest::test_runner::TestRunner::new(ProptestConfig {
        cases: 400,
        failure_persistence: None,
        ..ProptestConfig::default()
    });
    let refused = std::cell::Cell::new(0usize);
    runner
        .run(&damage(), |d| {
            let bytes = apply(&file, &d);
            std::fs::write(&target, &bytes).expect("write");
            LARGEST.store(0, Ordering::Relaxed);
            let read = snapshot::read_snapshot_bounded(&target, 1_000);
            let largest = LARGEST.load(Ordering::Relaxed);
            prop_assert!(
                largest < ALLOCATION_CAP,
                "{largest} bytes at once for {d:?}"
            );
            if read.is_err() {
                refused.set(refused.get() + 1);
            }
            // The restart path as a resumed job takes it, within a job's budgets: an
            // error, never a panic. (Unbounded, a damaged h or position that the reader
            // cannot tell from a real one can make the resumed run step for hours.)
            let _ = driver::run_bounded(
                &config,
                resume_dir.path(),
                Start::Resume,
                &mut (),
                &RESUME_BUDGET,
            );
            for entry in std::fs::read_dir(resume_dir.path()).expect("dir") {
                std::fs::remove_file(entry.expect("entry").path()).expect("clear");
            }
            Ok(())
        })
        .expect("no damaged file panics or allocates without bound");
    let refused = refused.get();
    assert!(
        refused > 100,
        "only {refused} of 400 damaged files of {n} bytes were refused"
    );
    std::fs::write(&target, &file).expect("write");
    assert!(
        snapshot::read_snapshot_bounded(&target, 1_000).is_ok(),
        "the undamaged file reads"
    );
    let e = snapshot::read_snapshot_bounded(&target, 10).expect_err("more rows than allowed");
    assert!(e.to_string().contains("allowed"), "{e}");
}
