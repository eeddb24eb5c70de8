//! Runs from initial conditions (scene `custom`, and a scene continued from its own
//! snapshot): round trips against the scenes' own runs, a branch against one run to the
//! same end, and the external fields against their exact motions.

mod python_probe;

use std::path::{Path, PathBuf};
use std::process::Command;

use serde_json::{json, Value};

use python_probe::{can_import, python};
use spmhd::driver::{self, Outcome, Start, Summary};
use spmhd::io::snapshot::{self, Column, ColumnData, Snapshot, SnapshotHeader};
use spmhd::spec::{FoundIc, Limits, RunConfig, RunSpec};

/// Whether h5py can be used; under CI it must be.
fn h5py_available() -> bool {
    can_import(&python(), "h5py, numpy", "the h5py round trip")
}

/// Runs `script` with `args`, failing the test with its stderr if it fails.
fn run_python(script: &str, args: &[&Path]) {
    let out = Command::new(python())
        .args(["-c", script])
        .args(args)
        .output()
        .expect("python");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

fn resolve(spec: Value) -> RunConfig {
    RunSpec::from_value(spec)
        .and_then(|s| s.resolve(&Limits::default()))
        .expect("spec")
}

/// `spec` resolved against the file at `ic`, as `spmhd run --ic` does.
fn resolve_with_file(mut spec: Value, ic: &Path) -> Result<RunConfig, spmhd::spec::SpecError> {
    spec["initial_conditions"] = json!({"file": ic.display().to_string()});
    resolve_found(spec, ic)
}

/// `spec` (its `initial_conditions` already naming a source) resolved against the file
/// at `ic`, checked and hashed as the API or the command line finds it.
fn resolve_found(spec: Value, ic: &Path) -> Result<RunConfig, spmhd::spec::SpecError> {
    let summary = spmhd::ic::inspect(ic, Limits::default().max_particles).expect("valid ICs");
    let sha256 = snapshot::sha256_file(ic).expect("hash").sha256;
    let found = FoundIc { summary, sha256 };
    RunSpec::from_value(spec)?.resolve_from(&Limits::default(), Some(&found))
}

/// Sod 1D run to t = 0.1 (job "short") and to t = 0.2 (the one-job run), and a branch
/// of the first from its snapshot at t = 0.1 to 0.2, with `change` made to its spec: the
/// one-job run's summary and folder, the snapshot branched from, the branch's summary
/// and folder.
struct Branched {
    whole: Summary,
    whole_dir: PathBuf,
    from: PathBuf,
    branch: Summary,
    dir: PathBuf,
}

fn branch_sod(tmp: &Path, change: impl FnOnce(&mut Value)) -> Branched {
    let base = json!({"scene": "sod", "dim": 1, "resolution": 64, "snapshot_interval": 0.05});
    let mut short = base.clone();
    short["t_end"] = json!(0.1);
    let mut long = base.clone();
    long["t_end"] = json!(0.2);
    run(&resolve(short), &tmp.join("short"), None);
    let whole_dir = tmp.join("long");
    let whole = run(&resolve(long.clone()), &whole_dir, None);
    let from = snapshots(&tmp.join("short")).pop().expect("t = 0.1");
    // The service names the job; the file is what it resolves to.
    long["initial_conditions"] = json!({"job": "short", "snapshot": 2});
    change(&mut long);
    let config = resolve_found(long, &from).expect("branch spec");
    let dir = tmp.join("branch");
    let branch = run(&config, &dir, Some(&from));
    Branched {
        whole,
        whole_dir,
        from,
        branch,
        dir,
    }
}

fn run(config: &RunConfig, dir: &Path, ic: Option<&Path>) -> Summary {
    if let Some(ic) = ic {
        driver::place_initial_conditions(ic, dir).expect("place");
    }
    match driver::run(config, dir, Start::Fresh, &mut ()).expect("run") {
        Outcome::Finished(s) => s,
        other => panic!("{other:?}"),
    }
}

/// The scene's settings as a `custom` specification (no scene parameters, no resolution).
fn as_custom(config: &RunConfig) -> Value {
    let mut v = serde_json::to_value(config).expect("json");
    let o = v.as_object_mut().expect("object");
    for k in ["scene", "resolution", "params"] {
        o.remove(k);
    }
    o.insert("scene".into(), json!("custom"));
    v
}

fn snapshots(dir: &Path) -> Vec<PathBuf> {
    spmhd::io::folder::list_complete_snapshots(dir)
        .expect("list")
        .into_iter()
        .map(|(_, p)| p)
        .collect()
}

fn columns(path: &Path) -> Vec<Column> {
    snapshot::read_snapshot(path).expect("read").columns
}

fn f64_column(name: &str, width: usize, values: Vec<f64>) -> Column {
    Column {
        name: name.into(),
        data: ColumnData::F64 { width, values },
    }
}

/// An IC file of exactly what a scene's run starts from: its set-up in the snapshots'
/// frame, the first guesses of h included, and only the contract's IC datasets.
fn write_setup_file(config: &RunConfig, path: &Path) {
    let (ic, origin) = driver::scene_start(config).expect("set-up");
    let p = &ic.particles;
    let flat = |v: &[[f64; 3]]| v.iter().flatten().copied().collect::<Vec<f64>>();
    let mut cols = vec![
        f64_column("Coordinates", 3, flat(&p.x)),
        f64_column("Velocities", 3, flat(&p.v)),
        f64_column("Masses", 1, p.m.clone()),
        f64_column("InternalEnergies", 1, p.u.clone()),
        f64_column("SmoothingLengths", 1, p.h.clone()),
        Column {
            name: "ParticleIDs".into(),
            data: ColumnData::U64(p.id.clone()),
        },
    ];
    if p.fixed.iter().any(|&f| f) {
        cols.push(Column {
            name: "IsBoundary".into(),
            data: ColumnData::U8(p.fixed.iter().map(|&f| f as u8).collect()),
        });
    }
    if !p.b.is_empty() {
        cols.push(f64_column("MagneticFluxDensities", 3, flat(&p.b)));
    }
    write_ic(path, ic.dim as i32, ic.domain.size(), origin, cols);
}

/// Writes `columns` as an IC file at time 0 (the header's other fields unused).
fn write_ic(path: &Path, dim: i32, box_size: [f64; 3], origin: [f64; 3], columns: Vec<Column>) {
    let rows = match &columns[0].data {
        ColumnData::F64 { width, values } => values.len() / width,
        ColumnData::U64(v) => v.len(),
        ColumnData::U8(v) => v.len(),
    };
    let header = SnapshotHeader {
        time: 0.0,
        dimension: dim,
        num_part: rows as u64,
        box_size,
        origin,
        scene: "test".into(),
        step: 0,
        periodic: [false; 3],
        specification: String::new(),
        code_name: "test".into(),
        code_version: String::new(),
        git_revision: String::new(),
        restart: Default::default(),
    };
    snapshot::write_snapshot(path, &Snapshot { header, columns }).expect("write");
}

/// Where the file carries everything a scene's run starts from (its set-up, with the
/// first guesses of h), the custom run is the scene's run, bit for bit, snapshot by
/// snapshot: in a periodic box with an origin (Gresho), with walls (Sod, open along x)
/// and with a magnetic field (Orszag-Tang).
#[test]
fn a_scenes_set_up_as_a_file_runs_as_the_scene_bit_for_bit() {
    let cases = [
        (
            json!({"scene": "gresho", "resolution": 16, "t_end": 0.04, "snapshot_interval": 0.02}),
            json!({}),
        ),
        (
            json!({"scene": "sod", "dim": 2, "resolution": 16, "t_end": 0.04, "snapshot_interval": 0.02}),
            json!({"x": "open"}),
        ),
        (
            json!({"scene": "orszag_tang", "resolution": 16, "t_end": 0.02, "snapshot_interval": 0.01}),
            json!({}),
        ),
    ];
    for (spec, boundaries) in cases {
        let tmp = tempfile::tempdir().expect("tmp");
        let scene = resolve(spec.clone());
        run(&scene, &tmp.path().join("scene"), None);
        let file = tmp.path().join("setup.h5");
        write_setup_file(&scene, &file);
        let mut custom = as_custom(&scene);
        custom["boundaries"] = boundaries;
        let config = resolve_with_file(custom, &file).expect("custom spec");
        run(&config, &tmp.path().join("custom"), Some(&file));
        let (a, b) = (
            snapshots(&tmp.path().join("scene")),
            snapshots(&tmp.path().join("custom")),
        );
        assert_eq!(a.len(), b.len(), "{spec}");
        for (x, y) in a.iter().zip(&b) {
            assert!(columns(x) == columns(y), "{spec}: {} differs", y.display());
        }
    }
}

/// A scene's initial snapshot, written out by h5py with the IC datasets only and run as
/// `custom` with the scene's settings, gives the scene's errors to 1e-6 relative. Not
/// bit for bit: the snapshot holds the converged h, not the set-up's first guesses, and
/// the h solve always takes a Newton step, which moves h by an ulp.
#[test]
fn a_scenes_first_snapshot_written_by_h5py_gives_the_scenes_errors() {
    if !h5py_available() {
        return;
    }
    let tmp = tempfile::tempdir().expect("tmp");
    let spec = json!({"scene": "gresho", "resolution": 16, "t_end": 0.1, "snapshot_interval": 0.1});
    let scene = resolve(spec);
    let want = run(&scene, &tmp.path().join("scene"), None);
    let first = &snapshots(&tmp.path().join("scene"))[0];
    let file = tmp.path().join("ic.h5");
    let script = r#"
import sys, h5py
src, dst = h5py.File(sys.argv[1], "r"), h5py.File(sys.argv[2], "w")
h = dst.create_group("Header")
for k in ["BoxSize", "Dimension", "NumPart_Total", "Origin"]:
    h.attrs[k] = src["Header"].attrs[k]
p = dst.create_group("PartType0")
for k in ["Coordinates", "Velocities", "Masses", "InternalEnergies", "ParticleIDs",
          "SmoothingLengths"]:
    p[k] = src["PartType0"][k][...]
dst.close()
"#;
    run_python(script, &[first.as_path(), file.as_path()]);
    let config = resolve_with_file(as_custom(&scene), &file).expect("custom spec");
    let dir = tmp.path().join("custom");
    let got = run(&config, &dir, Some(&file));
    assert!(
        got.errors.is_empty(),
        "custom has no reference: {:?}",
        got.errors
    );
    let last = snapshots(&dir).pop().expect("snapshots");
    let (header, state) = driver::read_state(&last, u64::MAX).expect("state");
    let errors = driver::scene_errors(&scene, header.time, state, header.origin);
    assert_eq!(
        errors.keys().collect::<Vec<_>>(),
        want.errors.keys().collect::<Vec<_>>()
    );
    for (k, v) in &want.errors {
        let rel = (errors[k] - v).abs() / v.abs().max(1e-300);
        assert!(
            rel < 1e-6,
            "{k}: {} against the scene's {v} ({rel:e})",
            errors[k]
        );
    }
    let drift = (got.conservation["energy"] - want.conservation["energy"]).abs();
    assert!(drift < 1e-9, "energy drifts {got:?} vs {want:?}");
}

/// A job continued from another's snapshot with a longer t_end takes the first job's
/// steps from there on: its last snapshot is the one-job run's, bit for bit, and its
/// first is the snapshot it started from.
#[test]
fn a_branch_with_a_longer_t_end_ends_where_one_run_does_bit_for_bit() {
    let tmp = tempfile::tempdir().expect("tmp");
    let Branched {
        whole,
        whole_dir,
        from,
        branch,
        dir,
    } = branch_sod(tmp.path(), |_| {});
    let summary = spmhd::ic::inspect(&from, u64::MAX).expect("a valid IC file");
    assert_eq!(summary.time, 0.1);
    let (a, b) = (snapshots(&whole_dir), snapshots(&dir));
    assert_eq!(b.len(), 3, "t = 0.1, 0.15, 0.2");
    let (first, from_cols) = (columns(&b[0]), columns(&from));
    for (c, d) in first.iter().zip(&from_cols) {
        assert!(c == d, "{} differs", c.name);
    }
    assert_eq!(first.len(), from_cols.len());
    assert!(columns(a.last().unwrap()) == columns(b.last().unwrap()));
    assert_eq!(branch.errors, whole.errors);
    assert_eq!(branch.steps, whole.steps);
    // Provenance: the branch's snapshots name where its particles came from.
    let spec = snapshot::read_snapshot(b.last().unwrap())
        .expect("read")
        .header
        .specification;
    let stored: Value = serde_json::from_str(&spec).expect("json");
    assert_eq!(stored["initial_conditions"]["job"], "short");
    assert_eq!(stored["initial_conditions"]["snapshot"], 2);
}

/// An IC file of cold gas (u = 1e-6, m = 1e-3) at `x` moving at `v`, with first guesses
/// `h`, in 2D where `box_size[2]` is 0 and in 3D otherwise.
fn write_particles(path: &Path, x: &[[f64; 3]], v: &[[f64; 3]], h: f64, box_size: [f64; 3]) {
    let n = x.len();
    let flat = |v: &[[f64; 3]]| v.iter().flatten().copied().collect::<Vec<f64>>();
    let dim = if box_size[2] == 0.0 { 2 } else { 3 };
    let columns = vec![
        f64_column("Coordinates", 3, flat(x)),
        f64_column("Velocities", 3, flat(v)),
        f64_column("Masses", 1, vec![1e-3; n]),
        f64_column("InternalEnergies", 1, vec![1e-6; n]),
        f64_column("SmoothingLengths", 1, vec![h; n]),
        Column {
            name: "ParticleIDs".into(),
            data: ColumnData::U64((1..=n as u64).collect()),
        },
    ];
    write_ic(path, dim, box_size, [0.0; 3], columns);
}

/// A gas slab in a uniform field, open along g: its momentum grows as M g t exactly
/// (the pressure forces are pair forces), and e_kin + e_int + e_pot is kept.
#[test]
fn a_uniform_field_accelerates_the_centre_of_mass_at_g_and_keeps_the_energy() {
    let tmp = tempfile::tempdir().expect("tmp");
    let file = tmp.path().join("slab.h5");
    let (nx, ny) = (16, 8);
    let mut x = Vec::new();
    for j in 0..ny {
        for i in 0..nx {
            x.push([
                (i as f64 + 0.5) / nx as f64,
                0.3 + j as f64 / nx as f64,
                0.0,
            ]);
        }
    }
    let v = vec![[0.0; 3]; x.len()];
    write_particles(&file, &x, &v, 1.2 / nx as f64, [1.0, 1.0, 0.0]);
    let spec = json!({"scene": "custom", "t_end": 0.2, "snapshot_interval": 0.2,
        "boundaries": {"y": "open"}, "external": {"uniform": [0.0, -1.0, 0.0]}});
    let config = resolve_with_file(spec, &file).expect("spec");
    let dir = tmp.path().join("run");
    let s = run(&config, &dir, Some(&file));
    assert!(!s.conservation.contains_key("momentum"), "{s:?}");
    assert!(s.conservation["energy"] < 1e-4, "{s:?}");
    let (header, state) = driver::read_state(&snapshots(&dir).pop().unwrap(), u64::MAX).unwrap();
    let mass: f64 = state.m.iter().sum();
    let p_y: f64 = state.m.iter().zip(&state.v).map(|(m, v)| m * v[1]).sum();
    let want = -mass * header.time;
    assert!(
        (p_y - want).abs() < 1e-12 * mass,
        "P_y {p_y} against M g t = {want}"
    );
    let rows = std::fs::read_to_string(dir.join("diagnostics.jsonl")).unwrap();
    let last: Value = serde_json::from_str(rows.lines().last().unwrap()).unwrap();
    let e_pot = last["e_pot"].as_f64().expect("e_pot in the diagnostics");
    let sum = ["e_kin", "e_int", "e_mag"]
        .iter()
        .map(|k| last[k].as_f64().unwrap())
        .sum::<f64>();
    assert!((last["e_tot"].as_f64().unwrap() - (sum + e_pot)).abs() < 1e-12);
}

/// A cold ring of gas on a circular orbit about a point mass, its plane tilted to every
/// axis (the keynote's orbits that are orbits whatever the symmetry axes): after ten
/// orbits each particle keeps its radius to 1 %, the ring its plane, the angular momentum
/// about the mass is kept to round-off, and the energy to the leapfrog's error.
#[test]
fn orbits_about_a_point_mass_keep_their_radius_and_angular_momentum() {
    let tmp = tempfile::tempdir().expect("tmp");
    let file = tmp.path().join("orbits.h5");
    let centre = [2.0, 2.0, 2.0];
    let gm: f64 = 1.0;
    // A unit normal tilted to every axis, and two unit vectors in its plane.
    let [n, e1, e2] = spmhd::scenes::keplerian_ring::tilted_frame();
    let (mut x, mut v) = (Vec::new(), Vec::new());
    let r: f64 = 1.0;
    let count = 64;
    for k in 0..count {
        let phi = k as f64 * std::f64::consts::TAU / count as f64;
        let (c, s) = (phi.cos(), phi.sin());
        let speed = (gm / r).sqrt();
        x.push(std::array::from_fn(|i| {
            centre[i] + r * (c * e1[i] + s * e2[i])
        }));
        v.push(std::array::from_fn(|i| speed * (-s * e1[i] + c * e2[i])));
    }
    write_particles(&file, &x, &v, 0.1, [4.0; 3]);
    let period = std::f64::consts::TAU;
    let spec = json!({"scene": "custom", "t_end": 10.0 * period, "snapshot_interval": period,
        "boundaries": {"x": "open", "y": "open", "z": "open"},
        "external": {"point_mass": {"position": centre, "gm": gm, "softening": 1e-3}}});
    let config = resolve_with_file(spec, &file).expect("spec");
    let dir = tmp.path().join("run");
    let s = run(&config, &dir, Some(&file));
    assert!(s.conservation["angular_momentum"] < 1e-12, "{s:?}");
    assert!(s.conservation["energy"] < 1e-3, "{s:?}");
    let (_, state) = driver::read_state(&snapshots(&dir).pop().unwrap(), u64::MAX).unwrap();
    for (i, xi) in state.x.iter().enumerate() {
        let d: [f64; 3] = std::array::from_fn(|k| xi[k] - centre[k]);
        let radius = d.iter().map(|c| c * c).sum::<f64>().sqrt();
        assert!((radius - r).abs() < 1e-2, "particle {i} at radius {radius}");
        let out_of_plane = d.iter().zip(&n).map(|(a, b)| a * b).sum::<f64>();
        assert!(
            out_of_plane.abs() < 1e-9,
            "particle {i} leaves the plane by {out_of_plane}"
        );
    }
}

/// A file as SWIFT's and GADGET's IC writers make it, by h5py: f32 coordinates and
/// velocities, i32 IDs, SWIFT's singular `InternalEnergy` and `SmoothingLength`, one
/// `BoxSize` for a cube, a scalar `Dimension` of int64, and datasets spmhd does not read.
/// It is read as written, every value widened exactly.
#[test]
fn a_swift_style_file_by_h5py_reads_as_written() {
    if !h5py_available() {
        return;
    }
    let tmp = tempfile::tempdir().expect("tmp");
    let file = tmp.path().join("swift.h5");
    let script = r#"
import sys, h5py, numpy as np
n = 216
g = (np.arange(6) + 0.5) / 6
x = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(n, 3).astype(np.float32)
with h5py.File(sys.argv[1], "w") as f:
    h = f.create_group("Header")
    h.attrs["BoxSize"] = 1.0
    h.attrs["Dimension"] = 3
    h.attrs["NumPart_Total"] = np.array([n, 0, 0, 0, 0, 0], dtype=np.uint32)
    h.attrs["Time"] = 0.25
    p = f.create_group("PartType0")
    p["Coordinates"] = x
    p["Velocities"] = np.full((n, 3), 0.5, dtype=np.float32)
    p["Masses"] = np.full(n, 1.0 / n, dtype=np.float32)
    p["InternalEnergy"] = np.full(n, 1.5, dtype=np.float32)
    p["SmoothingLength"] = np.full(n, 0.2, dtype=np.float32)
    p["ParticleIDs"] = np.arange(100, 100 + n, dtype=np.int32)
    p["Potentials"] = np.zeros(n)
    f.create_group("PartType1")["Coordinates"] = np.zeros((5, 3))
"#;
    run_python(script, &[file.as_path()]);
    let s = spmhd::ic::inspect(&file, 1000).expect("a valid SWIFT-style file");
    assert_eq!(
        (s.particles, s.dim, s.box_size, s.time),
        (216, 3, [1.0; 3], 0.25)
    );
    assert!(!s.mhd);
    let names: Vec<&str> = s.fields.iter().map(String::as_str).collect();
    assert!(names.contains(&"InternalEnergy") && names.contains(&"SmoothingLength"));
    assert!(!names.contains(&"Potentials"));
    let g = (0.5f32 / 6.0) as f64;
    assert_eq!(s.lo, [g; 3], "f32 coordinates widen exactly");
    // And it runs, from its Time.
    let spec = json!({"scene": "custom", "t_end": 0.3, "snapshot_interval": 0.05});
    let config = resolve_with_file(spec, &file).expect("spec");
    let dir = tmp.path().join("run");
    let summary = run(&config, &dir, Some(&file));
    assert_eq!(summary.t_end, 0.3);
    let first = &snapshots(&dir)[0];
    let (header, state) = driver::read_state(first, 1000).expect("state");
    assert_eq!(header.time, 0.25);
    let mut ids = state.id.clone();
    ids.sort_unstable();
    assert_eq!(ids, (100..316).collect::<Vec<u64>>());
}

/// A branch with a field that changes the steps (another kernel) starts afresh from the
/// snapshot's particles at its time: it runs from t = 0.1 to 0.2 on the first job's grid
/// of snapshot times, and ends near the one-job run (the same tube, another kernel).
#[test]
fn a_branch_with_another_kernel_starts_afresh_at_the_snapshots_time() {
    let tmp = tempfile::tempdir().expect("tmp");
    let Branched {
        whole, branch, dir, ..
    } = branch_sod(tmp.path(), |spec| spec["kernel"] = json!("m6"));
    let times: Vec<f64> = snapshots(&dir)
        .iter()
        .map(|p| snapshot::read_snapshot(p).expect("read").header.time)
        .collect();
    assert_eq!(times, [0.1, 0.15000000000000002, 0.2]);
    let (a, b) = (whole.errors["density_l1"], branch.errors["density_l1"]);
    assert!(
        (b - a).abs() < 0.5 * a,
        "density L1 {b} against the one-job run's {a}"
    );
    assert!(branch.conservation["energy"] < 1e-3, "{branch:?}");
}

/// Files crafted to be hostile are refused without being decoded: a dataset declared
/// with a billion rows (chunked and deflated, a few KiB on disk: a decompression bomb)
/// where the header says 8, and a header that declares more particles than the limit;
/// groups nested 300 deep beside the datasets are never walked.
#[test]
fn hostile_files_are_refused_before_anything_is_decoded() {
    if !h5py_available() {
        return;
    }
    let tmp = tempfile::tempdir().expect("tmp");
    let script = r#"
import sys, h5py, numpy as np
def base(path, count, rows):
    f = h5py.File(path, "w")
    h = f.create_group("Header")
    h.attrs["BoxSize"] = [1.0, 1.0, 1.0]
    h.attrs["Dimension"] = 3
    h.attrs["NumPart_Total"] = [count, 0, 0, 0, 0, 0]
    p = f.create_group("PartType0")
    p.create_dataset("Coordinates", shape=(rows, 3), dtype="f8", chunks=(min(rows, 65536), 3),
                     compression="gzip", fillvalue=0.5)
    for k in ["Masses", "InternalEnergies"]:
        p[k] = np.ones(8)
    p["Velocities"] = np.zeros((8, 3))
    p["ParticleIDs"] = np.arange(8)
    return f
base(sys.argv[1] + "/bomb.h5", 8, 10**9).close()
base(sys.argv[1] + "/many.h5", 10**12, 8).close()
f = base(sys.argv[1] + "/deep.h5", 8, 8)
g = f
for i in range(300):
    g = g.create_group("g")
f.close()
"#;
    run_python(script, &[tmp.path()]);
    let bomb = tmp.path().join("bomb.h5");
    assert!(
        std::fs::metadata(&bomb).unwrap().len() < 1 << 20,
        "the bomb is small on disk"
    );
    let e = spmhd::ic::inspect(&bomb, 1000).expect_err("refused");
    assert_eq!(e.place, "/PartType0/Coordinates", "{e}");
    let e = spmhd::ic::inspect(&tmp.path().join("many.h5"), 1000).expect_err("refused");
    assert_eq!(e.place, "/Header/NumPart_Total", "{e}");
    // Nesting elsewhere in the file is never walked: the file is read as its datasets.
    let s = spmhd::ic::inspect(&tmp.path().join("deep.h5"), 1000).expect("read");
    assert_eq!(s.particles, 8);
}

/// The snapshot limit counts the snapshots a branch writes, from where it starts: a
/// branch from t = 0.1 to 0.15 every 1e-4 writes about 500 (accepted, though 0.15 / 1e-4
/// from t = 0 would be 1,500 of the limit's 1,000), every 4e-5 about 1,250 (refused).
#[test]
fn a_branch_counts_its_snapshots_from_its_start() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let base = json!({"scene": "sod", "dim": 1, "resolution": 64, "snapshot_interval": 0.05,
        "t_end": 0.1});
    run(&resolve(base.clone()), &tmp.path().join("short"), None);
    let from = snapshots(&tmp.path().join("short")).pop().expect("t = 0.1");
    let branch = |interval: f64| {
        let mut spec = base.clone();
        spec["t_end"] = json!(0.15);
        spec["snapshot_interval"] = json!(interval);
        spec["initial_conditions"] = json!({"job": "short", "snapshot": 2});
        resolve_found(spec, &from)
    };
    assert!(branch(1e-4).is_ok(), "{:?}", branch(1e-4));
    let e = branch(4e-5).expect_err("too many snapshots");
    assert_eq!(e.field, "snapshot_interval", "{e}");
    assert_eq!(
        Limits::default().max_snapshots,
        1000,
        "the figures above assume it"
    );
}
