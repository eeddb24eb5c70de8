//! Cross-checks a snapshot written by spmhd's pure-Rust HDF5 writer with h5py, which reads
//! it through the reference C library: the files must be plain HDF5 that any tool opens.
//!
//! Runs `tests/h5py/check_snapshot.py` with `$SPMHD_PYTHON` (default `python3`). Where
//! h5py is not importable the test is skipped with a note, except under `CI`, which must
//! have it. Set `SPMHD_H5PY_KEEP=DIR` to keep a copy of the file for a look by hand
//! (`h5dump`, `h5ls -v`).

mod python_probe;

use python_probe::{can_import, python};
use std::collections::BTreeMap;
use std::path::Path;
use std::process::Command;

use spmhd::io::snapshot::{write_snapshot, Column, ColumnData, Snapshot, SnapshotHeader};

fn f64_column(rows: usize, name: &str, width: usize, f: impl Fn(usize) -> f64) -> Column {
    Column {
        name: name.to_string(),
        data: ColumnData::F64 {
            width,
            values: (0..rows * width).map(f).collect(),
        },
    }
}

/// A hand-made hydro snapshot with every contract dataset, and MHD and wall flags too.
fn snapshot(rows: usize) -> Snapshot {
    let n = rows as f64;
    let columns = vec![
        f64_column(rows, "Coordinates", 3, |i| (i / 3) as f64 / n),
        f64_column(
            rows,
            "Velocities",
            3,
            |i| if i % 3 == 0 { 0.5 } else { 0.0 },
        ),
        f64_column(rows, "Masses", 1, |_| 1.0 / n),
        f64_column(rows, "SmoothingLengths", 1, |_| 1.2 / n),
        f64_column(rows, "Densities", 1, |i| 1.0 + 0.25 * (i % 4) as f64),
        f64_column(rows, "InternalEnergies", 1, |_| 2.5),
        f64_column(rows, "Pressures", 1, |_| 1.0),
        f64_column(rows, "ViscosityParameters", 1, |_| 0.1),
        f64_column(rows, "MagneticFluxDensities", 3, |i| (i % 3) as f64),
        f64_column(rows, "DivergenceCleaningScalars", 1, |_| 0.0),
        Column {
            name: "ParticleIDs".into(),
            data: ColumnData::U64((0..rows as u64).map(|i| i + (1 << 40)).collect()),
        },
        Column {
            name: "IsBoundary".into(),
            data: ColumnData::U8((0..rows).map(|i| u8::from(i < 10)).collect()),
        },
    ];
    Snapshot {
        header: SnapshotHeader {
            time: 0.05,
            dimension: 3,
            num_part: rows as u64,
            box_size: [1.0, 0.1, 0.1],
            origin: [0.0; 3],
            scene: "sod".into(),
            step: 17,
            periodic: [false; 3],
            specification: r#"{"scene":"sod","dim":3,"resolution":64}"#.into(),
            code_name: spmhd::CODE_NAME.into(),
            code_version: spmhd::CODE_VERSION.into(),
            git_revision: spmhd::git_revision().into(),
            restart: BTreeMap::from([("dt".to_string(), 1e-4), ("t_next".to_string(), 0.1)]),
        },
        columns,
    }
}

fn run_check(python: &str, path: &Path) -> serde_json::Value {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/h5py/check_snapshot.py");
    let out = Command::new(python)
        .arg(&script)
        .arg(path)
        .output()
        .expect("run the h5py check");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "h5py check failed ({}):\n{}\n{stdout}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_str(&stdout).expect("the check prints JSON")
}

/// Writes a snapshot of `rows` particles and checks what h5py reports against it.
fn check_rows(python: &str, rows: usize) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("snapshot_0001.h5");
    write_snapshot(&path, &snapshot(rows)).unwrap();
    if let Some(keep) = std::env::var_os("SPMHD_H5PY_KEEP") {
        let name = format!("snapshot_rows_{rows}.h5");
        std::fs::copy(&path, Path::new(&keep).join(name)).unwrap();
    }

    let report = run_check(python, &path);
    let header = &report["header"];
    assert_eq!(header["num_part"], rows as u64);
    assert_eq!(header["dimension"], 3);
    assert_eq!(header["step"], 17);
    assert_eq!(header["time"], 0.05);
    assert_eq!(header["scene"], "sod");
    assert_eq!(report["specification"]["resolution"], 64);
    assert_eq!(report["code"]["Code"], "spmhd");
    assert_eq!(report["restart"]["dt"], 1e-4);

    // Sums of exactly representable values, so equality is exact in any order.
    let densities: f64 = (0..rows).map(|i| 1.0 + 0.25 * (i % 4) as f64).sum();
    assert_eq!(report["sum_densities"], densities);
    let datasets = &report["datasets"];
    assert_eq!(
        datasets["Coordinates"]["shape"],
        serde_json::json!([rows, 3])
    );
    assert_eq!(datasets["Coordinates"]["dtype"], "<f8");
    assert_eq!(datasets["Coordinates"]["compression"], "gzip");
    assert_eq!(datasets["IsBoundary"]["dtype"], "|u1");
    assert_eq!(datasets["IsBoundary"]["sum"], rows.min(10) as f64);
    assert_eq!(datasets["ParticleIDs"]["dtype"], "<u8");
    assert_eq!(
        datasets["Densities"]["units"],
        serde_json::json!({"U_M": 1.0, "U_L": -3.0, "U_t": 0.0, "U_I": 0.0, "U_T": 0.0})
    );
    if rows > 0 {
        assert_eq!(report["max_particle_id"], (1u64 << 40) + rows as u64 - 1);
    }
}

#[test]
fn h5py_reads_the_contract_layout() {
    let python = python();
    if !can_import(&python, "h5py, numpy", "the h5py cross-check") {
        return;
    }
    // Empty, one chunk, and several chunks (the chunk index takes another form).
    for rows in [0, 1000, 70_000] {
        check_rows(&python, rows);
    }
}
