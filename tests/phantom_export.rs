//! `spmhd export --format phantom`, read back by the tools Phantom users have: sarracen
//! (`read_phantom`) and Daniel Price's splash (`splash to ascii`), against the snapshot
//! the dump came from, read with h5py.
//!
//! Runs `tests/phantom/check_dump.py` with `$SPMHD_PYTHON` (default `python3`). Where
//! sarracen is not importable the test is skipped with a note, except under `CI`, which
//! must have it (`.ci/run` installs it). splash is skipped with a note only where its
//! binary is absent (`.ci/run` installs Debian's `splash`).
//!
//! Tolerances, per quantity (relative unless said):
//! - positions, velocities (absolute), u, masses, B: 1e-12, since they are written as
//!   doubles (splash's ASCII keeps 16 digits);
//! - h and the `rho` array: 1e-7, since Phantom's layout keeps them in single precision
//!   (rounding is at most 2^-24 = 6e-8);
//! - the density sarracen derives, m (hfact / h)^dim, against the snapshot's densities:
//!   dim x the run's h tolerance (1e-4) + 1e-6, since h is solved to that tolerance.

mod common;
mod python_probe;

use common::{ok, spmhd};
use python_probe::{can_import, python};
use std::path::{Path, PathBuf};
use std::process::Command;

use serde_json::Value;

/// The runs' h-rho tolerance (the specification's default `h_tolerance`).
const H_TOLERANCE: f64 = 1e-4;
/// What the Python side of these checks imports.
const MODULES: &str = "sarracen, h5py, numpy";
/// What the doubles of the dump may differ by from the snapshot's.
const DOUBLE_TOL: f64 = 1e-12;
/// What values kept in single precision (h, rho) may differ by, relatively.
const SINGLE_TOL: f64 = 1e-7;
/// sqrt(4 pi): splash shows B in gauss, code B times the dump's `umagfd`.
const UMAGFD: f64 = 3.544_907_701_811_032;

/// Whether the `splash` binary is there to run.
fn splash_available() -> bool {
    let found = Command::new("splash").arg("--version").output().is_ok();
    if !found {
        eprintln!("note: skipping the splash half of the Phantom export check: no splash binary");
    }
    found
}

/// Runs `scene` with `sets` into `dir/run` and exports its last snapshot to
/// `dir/NAME_00001`; returns (snapshot, dump).
fn run_and_export(dir: &Path, scene: &str, sets: &[&str], name: &str) -> (PathBuf, PathBuf) {
    let out = dir.join("run");
    let out_s = out.to_str().expect("utf-8 path");
    let mut args = vec!["run", "--scene", scene, "--out", out_s];
    for set in sets {
        args.extend(["--set", set]);
    }
    ok(spmhd(&args), "spmhd run");
    let snapshot = out.join("snapshot_0001.h5");
    let dump = dir.join(format!("{name}_00001"));
    let export = spmhd(&[
        "export",
        "--format",
        "phantom",
        snapshot.to_str().expect("utf-8"),
        dump.to_str().expect("utf-8"),
    ]);
    ok(export, "spmhd export");
    (snapshot, dump)
}

/// splash's ASCII conversion of `dump` (written beside it as `DUMP.ascii`).
fn splash_ascii(dump: &Path) -> PathBuf {
    let dir = dump.parent().expect("a folder");
    let name = dump.file_name().and_then(|n| n.to_str()).expect("a name");
    let out = Command::new("splash")
        .args(["to", "ascii", "-f", "phantom", name])
        .current_dir(dir)
        .output()
        .expect("run splash");
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "splash failed:\n{text}");
    // splash reports a file it cannot read on stdout and goes on: the count says it.
    assert!(
        text.contains("n(gas)"),
        "splash did not read the dump:\n{text}"
    );
    dir.join(format!("{name}.ascii"))
}

fn check(python: &str, snapshot: &Path, dump: &Path, ascii: Option<&Path>) -> Value {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/phantom/check_dump.py");
    let mut cmd = Command::new(python);
    cmd.arg(&script).arg(snapshot).arg(dump);
    if let Some(ascii) = ascii {
        cmd.arg(ascii);
    }
    let out = cmd.output().expect("run the check");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "check failed ({}):\n{}\n{stdout}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_str(&stdout).expect("the check prints JSON")
}

fn num(v: &Value, key: &str) -> f64 {
    v[key]
        .as_f64()
        .unwrap_or_else(|| panic!("{key} is not a number in {v}"))
}

fn below(v: &Value, key: &str, tol: f64) {
    let x = num(v, key);
    assert!(x <= tol, "{key}: {x} > {tol} in {v}");
}

/// What both readers must agree on, for a snapshot of `dim` dimensions.
fn assert_report(report: &Value, dim: u64, mhd: bool) {
    let n = report["snapshot"]["count"].as_u64().expect("count");
    assert!(n > 0);
    assert_eq!(report["snapshot"]["dim"], dim);
    let s = &report["sarracen"];
    assert_eq!(s["count"], n, "{s}");
    assert_eq!(s["time"], report["snapshot"]["time"]);
    assert_eq!(s["ndim_param"], dim);
    assert_eq!(s["sarracen_dim"], dim);
    for key in ["x", "v", "u", "mass"] {
        below(s, key, DOUBLE_TOL);
    }
    for key in ["h", "rho_column"] {
        below(s, key, SINGLE_TOL);
    }
    below(s, "rho_derived", dim as f64 * H_TOLERANCE + 1e-6);
    if mhd {
        assert!(num(s, "B_scale") > 0.0, "{s}");
        below(s, "B", DOUBLE_TOL * num(s, "B_scale"));
    }
    if let Some(sp) = report.get("splash") {
        assert_eq!(sp["count"], n, "{sp}");
        for key in ["x", "u", "mass"] {
            below(sp, key, DOUBLE_TOL);
        }
        // splash takes the dump's rho as its density column.
        for key in ["h", "density"] {
            below(sp, key, SINGLE_TOL);
        }
        if mhd {
            below(sp, "B_gauss", DOUBLE_TOL * UMAGFD * num(s, "B_scale"));
        }
    }
}

#[test]
fn sarracen_and_splash_read_a_3d_sod_export() {
    let python = python();
    if !can_import(&python, MODULES, "the Phantom export check") {
        return;
    }
    let dir = tempfile::tempdir().expect("tempdir");
    // 9,144 particles, walls included (Phantom's boundary type), a few steps.
    let (snapshot, dump) = run_and_export(
        dir.path(),
        "sod",
        &[
            "dim=3",
            "resolution=8",
            "t_end=0.02",
            "snapshot_interval=0.02",
        ],
        "sod",
    );
    let ascii = splash_available().then(|| splash_ascii(&dump));
    let report = check(&python, &snapshot, &dump, ascii.as_deref());
    assert_report(&report, 3, false);
}

#[test]
fn sarracen_and_splash_read_a_2d_mhd_export() {
    let python = python();
    if !can_import(&python, MODULES, "the Phantom export check") {
        return;
    }
    let dir = tempfile::tempdir().expect("tempdir");
    let (snapshot, dump) = run_and_export(
        dir.path(),
        "orszag_tang",
        &["resolution=16", "t_end=0.01", "snapshot_interval=0.01"],
        "ot",
    );
    let ascii = splash_available().then(|| splash_ascii(&dump));
    let report = check(&python, &snapshot, &dump, ascii.as_deref());
    assert_report(&report, 2, true);
}

#[test]
fn export_errors_name_the_format_and_the_file_and_exit_nonzero() {
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().join("out");
    let out = out.to_str().expect("utf-8");
    let missing = dir.path().join("missing.h5");
    let missing = missing.to_str().expect("utf-8");

    let unknown = spmhd(&["export", "--format", "vtk", missing, out]);
    assert!(!unknown.status.success());
    let err = String::from_utf8_lossy(&unknown.stderr);
    assert!(err.contains("'vtk'") && err.contains("phantom"), "{err}");
    assert_eq!(err.trim().lines().count(), 1, "{err}");

    let unreadable = spmhd(&["export", "--format", "phantom", missing, out]);
    assert!(!unreadable.status.success());
    let err = String::from_utf8_lossy(&unreadable.stderr);
    assert!(err.contains("missing.h5"), "{err}");
    assert_eq!(err.trim().lines().count(), 1, "{err}");

    // Not an HDF5 file at all.
    let garbage = dir.path().join("garbage.h5");
    std::fs::write(&garbage, b"not a snapshot").expect("write");
    let bad = spmhd(&[
        "export",
        "--format",
        "phantom",
        garbage.to_str().expect("utf-8"),
        out,
    ]);
    assert!(!bad.status.success());
    assert!(
        !Path::new(out).exists(),
        "nothing is written for a bad snapshot"
    );
}
