//! swiftsimio, yt (its SWIFT frontend) and pynbody (its SWIFT reader) open spmhd
//! snapshots as written: a 3D Sod tube (open along x, periodic along y and z) and a 2D
//! MHD Orszag-Tang vortex, each made by `spmhd run`.
//!
//! Runs `tests/readers/check_readers.py` with `$SPMHD_PYTHON` (default `python3`), once
//! for both files (importing yt and swiftsimio takes seconds). Where the readers are not
//! importable the Python part is skipped with a note, except under `CI`, which must have
//! them (`.ci/run` installs them). Set `SPMHD_READERS_KEEP=DIR` to keep the snapshots and
//! the pictures for a look by hand.

mod common;

mod python_probe;

use python_probe::{can_import, python};
use std::path::{Path, PathBuf};
use std::process::Command;

use serde_json::Value;
use spmhd::io::snapshot::{self, ColumnData};

/// `spmhd run` of `scene` with `sets`, into `dir`; the path of its last snapshot.
fn run_scene(dir: &Path, scene: &str, sets: &[&str]) -> PathBuf {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_spmhd"));
    cmd.args(["run", "--scene", scene, "--out"]).arg(dir);
    for set in sets {
        cmd.args(["--set", set]);
    }
    let out = cmd.output().expect("run spmhd");
    assert!(
        out.status.success(),
        "spmhd run --scene {scene} failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let (_, last) = spmhd::io::folder::list_complete_snapshots(dir)
        .expect("list snapshots")
        .pop()
        .expect("a snapshot");
    last
}

/// What any reader that keeps only [0, BoxSize) needs: every coordinate inside the box,
/// along open axes too. Returns the header's particle count and `Origin`.
fn check_frame(path: &Path) -> (u64, [f64; 3]) {
    let snap = snapshot::read_snapshot(path).expect("read");
    let h = &snap.header;
    let Some(ColumnData::F64 { values, .. }) = snap
        .columns
        .iter()
        .find(|c| c.name == "Coordinates")
        .map(|c| &c.data)
    else {
        panic!("no coordinates");
    };
    for x in values.chunks_exact(3) {
        for (k, (x, size)) in x.iter().zip(h.box_size).enumerate() {
            assert!(
                (0.0..size).contains(x),
                "{}: axis {k}: {x} outside [0, {size})",
                path.display(),
            );
        }
    }
    (h.num_part, h.origin)
}

#[test]
fn swiftsimio_yt_and_pynbody_open_snapshots_as_written() {
    let tmp = tempfile::tempdir().unwrap();
    let sod = run_scene(
        &tmp.path().join("sod"),
        "sod",
        &[
            "dim=3",
            "resolution=16",
            "t_end=0.02",
            "snapshot_interval=0.02",
        ],
    );
    let vortex = run_scene(
        &tmp.path().join("orszag_tang"),
        "orszag_tang",
        &["resolution=32", "t_end=0.01", "snapshot_interval=0.01"],
    );
    // Sod's open x was moved to start at its left wall, beyond x = -0.5 in the scene's
    // frame; the vortex's box is [0, 1)^2 already.
    let (n_sod, origin) = check_frame(&sod);
    assert!(
        origin[0] < -0.5 && origin[1..] == [0.0; 2],
        "Sod's origin {origin:?}"
    );
    let (n_vortex, origin) = check_frame(&vortex);
    assert_eq!(origin, [0.0; 3]);

    let python = python();
    if !can_import(
        &python,
        "h5py, numpy, swiftsimio, yt, pynbody",
        "the readers' checks",
    ) {
        return;
    }
    let pictures = tmp.path().join("pictures");
    std::fs::create_dir_all(&pictures).unwrap();
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/readers/check_readers.py");
    let out = Command::new(&python)
        .arg(&script)
        .arg(&pictures)
        .arg(&sod)
        .arg(&vortex)
        .output()
        .expect("run the readers' check");
    let stdout = String::from_utf8_lossy(&out.stdout);
    if let Some(keep) = std::env::var_os("SPMHD_READERS_KEEP") {
        let keep = Path::new(&keep);
        std::fs::copy(&sod, keep.join("sod_3d.h5")).unwrap();
        std::fs::copy(&vortex, keep.join("orszag_tang_2d.h5")).unwrap();
        for entry in std::fs::read_dir(&pictures).unwrap() {
            let entry = entry.unwrap();
            std::fs::copy(entry.path(), keep.join(entry.file_name())).unwrap();
        }
    }
    assert!(
        out.status.success(),
        "the readers' check failed ({}):\n{}\n{stdout}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    let report: Value = serde_json::from_str(&stdout).expect("the check prints JSON");
    let of = |path: &Path| &report[path.to_str().unwrap()];

    let s = of(&sod);
    for reader in ["swiftsimio", "yt", "pynbody"] {
        assert_eq!(s[reader]["count"], n_sod, "{reader} on 3D Sod");
        let png = s[reader]["slice"]["png"].as_str().expect("a slice");
        assert!(std::fs::metadata(png).unwrap().len() > 1000, "{png}");
    }
    assert_eq!(s["swiftsimio"]["density_units"], "g/cm**3");
    assert_eq!(s["pynbody"]["density_units"], "g cm**-3");
    // yt keeps code units, which the file makes 1 g and 1 cm (checked in the script).
    assert_eq!(s["yt"]["density_units"], "code_mass/code_length**3");

    let v = of(&vortex);
    assert_eq!(v["swiftsimio"]["count"], n_vortex);
    assert_eq!(v["yt"]["count"], n_vortex);
    assert!(v["swiftsimio"]["b_units"].as_str().unwrap().contains("A"));
    assert!(v["swiftsimio"]["projection"]["png"].is_string());
    assert!(v["yt"]["slice"]["png"].is_string());
    // The readers' own limits on 2D files (see the script): pinned, so that a release
    // that lifts them shows here.
    assert_eq!(v["yt"]["needs_force_periodicity"], true);
    assert!(v["pynbody"]["unsupported"].is_string());
}

/// The README's Python example (`docs/examples/sod_density.py`) against a real server:
/// it submits a 1D Sod job, downloads the last snapshot, plots its density against the
/// exact Riemann solution it computes itself, and opens the file with swiftsimio.
#[test]
fn the_readme_python_example_plots_sod_against_the_exact_solution() {
    let python = python();
    if !can_import(
        &python,
        "h5py, numpy, matplotlib, swiftsimio",
        "the README's Python example",
    ) {
        return;
    }
    let dir = tempfile::tempdir().expect("tempdir");
    let server = common::Server::start(&dir.path().join("data"), &["--threads", "1"]);
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/examples/sod_density.py");
    let out = Command::new(&python)
        .arg(&script)
        .args(["--url", &server.url(""), "--out", "sod.png"])
        .current_dir(dir.path())
        .output()
        .expect("run the example");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    println!("{stdout}");
    // "t = 0.200: 225 fluid particles, density L1 6.482e-03; sod.png"
    let l1: f64 = stdout
        .split("density L1 ")
        .nth(1)
        .and_then(|rest| rest.split(';').next())
        .and_then(|v| v.parse().ok())
        .unwrap_or_else(|| panic!("no L1 in {stdout}"));
    assert!(
        l1 > 0.0 && l1 < 1e-2,
        "density L1 {l1} against the exact solution"
    );
    assert!(
        stdout.contains("swiftsimio:") && stdout.contains("g/cm**3"),
        "{stdout}"
    );
    let png = std::fs::metadata(dir.path().join("sod.png")).expect("the plot");
    assert!(png.len() > 10_000, "a plot of {} bytes", png.len());
}
