//! Pictures of snapshots: `spmhd render` against sarracen's render of the same snapshot
//! (its Phantom export), and the route `GET /v1/jobs/{id}/snapshots/{index}/render.png`
//! on a real server with tokens.
//!
//! The agreement (`tests/render/compare.py` with `$SPMHD_PYTHON`, skipped with a note
//! where sarracen is not importable, except under `CI`): over the pixels where
//! sarracen's value is above 1 % of its largest, the relative difference is below the
//! issue's 1 % at every pixel ([`MAX_TOLERANCE`]), below [`P99_TOLERANCE`] at the 99th
//! percentile and [`MEDIAN_TOLERANCE`] at the median. The test prints the figures.
//! sarracen integrates the cubic spline exactly over pixels (`exact=True`) in
//! projections and 2D runs, as spmhd does for particles smaller than a few pixels (and
//! by quadrature for larger ones); its cross-sections take the kernel at pixel centres,
//! as spmhd's do for particles larger than a few pixels, which the test's resolution
//! makes every particle.

mod common;
mod python_probe;

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

use common::{ok, spmhd, Server};
use python_probe::{can_import, python};
use serde_json::{json, Value};

/// The 1 % the issue asks for, at every significant pixel; and the tighter agreement
/// that exact integration on both sides gives, at the 99th percentile and the median.
const MAX_TOLERANCE: f64 = 1e-2;
const P99_TOLERANCE: f64 = 1e-3;
const MEDIAN_TOLERANCE: f64 = 1e-4;
/// The PNG's margins around the grid (`render::png::size`).
const MARGINS: (u32, u32) = (240, 100);

fn path(p: &Path) -> &str {
    p.to_str().expect("a UTF-8 path")
}

/// Runs Sod with `sets` into `dir`; returns its snapshot 1.
fn run_sod(dir: &Path, sets: &[&str]) -> PathBuf {
    let mut args = vec!["run", "--scene", "sod", "--out", path(dir)];
    for set in sets {
        args.extend(["--set", set]);
    }
    ok(spmhd(&args), "spmhd run");
    dir.join("snapshot_0001.h5")
}

/// The grid `spmhd render` reports: (nx, ny, [x0, x1], [y0, y1], slice position).
fn render(snapshot: &Path, args: &[&str], out: &Path, values: &Path) -> Value {
    let mut all = vec![
        "render",
        path(snapshot),
        "--out",
        path(out),
        "--values",
        path(values),
    ];
    all.extend(args);
    let out = ok(spmhd(&all), "spmhd render");
    let line = String::from_utf8_lossy(&out.stdout).to_string();
    // "FILE: W x H, a grid of NX x NY over x [A, B] x y [C, D] cm[, a slice at z = Z]"
    let numbers: Vec<f64> = line
        .split(|c: char| !(c.is_ascii_digit() || c == '.' || c == '-' || c == 'e'))
        .filter_map(|w| w.parse().ok())
        .collect();
    let n = numbers.len();
    let tail = &numbers[n - if line.contains("slice") { 7 } else { 6 }..];
    json!({
        "nx": tail[0] as u64, "ny": tail[1] as u64,
        "xlim": [tail[2], tail[3]], "ylim": [tail[4], tail[5]],
        "z_slice": tail.get(6),
    })
}

fn export(snapshot: &Path, dump: &Path) {
    ok(
        spmhd(&["export", "--format", "phantom", path(snapshot), path(dump)]),
        "spmhd export",
    );
}

/// Width and height from a PNG's IHDR.
fn png_size(bytes: &[u8]) -> (u32, u32) {
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "not a PNG");
    let be =
        |at: usize| u32::from_be_bytes([bytes[at], bytes[at + 1], bytes[at + 2], bytes[at + 3]]);
    (be(16), be(20))
}

#[test]
fn renders_agree_with_sarracen_to_a_percent() {
    let py = python();
    if !can_import(&py, "sarracen, numpy", "the render agreement with sarracen") {
        return;
    }
    let dir = tempfile::tempdir().expect("tempdir");
    let d = dir.path();
    let sod3 = run_sod(
        &d.join("sod3"),
        &[
            "dim=3",
            "resolution=8",
            "t_end=0.05",
            "snapshot_interval=0.05",
        ],
    );
    let sod2 = run_sod(
        &d.join("sod2"),
        &[
            "dim=2",
            "resolution=32",
            "t_end=0.05",
            "snapshot_interval=0.05",
        ],
    );
    let (dump3, dump2) = (d.join("sod3_00001"), d.join("sod2_00001"));
    export(&sod3, &dump3);
    export(&sod2, &dump2);

    // (name, snapshot, dump, spmhd's arguments, sarracen's kind, target, axes). At 128
    // pixels the particles span 8 or more, at 24 about 1.5: integrated exactly.
    let cases = [
        (
            "projection_z_density_coarse",
            &sod3,
            &dump3,
            vec!["--kind", "projection", "--axis", "z", "--pixels", "24"],
            "projection",
            "rho",
            ("x", "y", "z"),
        ),
        (
            "projection_z_density",
            &sod3,
            &dump3,
            vec!["--kind", "projection", "--axis", "z"],
            "projection",
            "rho",
            ("x", "y", "z"),
        ),
        (
            "projection_y_internal_energy",
            &sod3,
            &dump3,
            vec![
                "--kind",
                "projection",
                "--axis",
                "y",
                "--field",
                "internal_energy",
            ],
            "projection",
            "u",
            ("x", "z", "y"),
        ),
        (
            "slice_z_density",
            &sod3,
            &dump3,
            vec!["--kind", "slice", "--axis", "z"],
            "slice",
            "rho",
            ("x", "y", "z"),
        ),
        (
            "plane_2d_density",
            &sod2,
            &dump2,
            vec![],
            "plane",
            "rho",
            ("x", "y", "z"),
        ),
    ];
    let mut specs = Vec::new();
    for (name, snap, dump, args, kind, target, (x, y, z)) in &cases {
        let values = d.join(format!("{name}.npy"));
        let mut args = args.clone();
        if !args.contains(&"--pixels") {
            args.extend(["--pixels", "128"]);
        }
        let mut grid = render(snap, &args, &d.join(format!("{name}.png")), &values);
        // The periodic axes, by sarracen's column name, with the box's extent along
        // them: compare.py gives sarracen the periodic images that spmhd draws.
        let header = spmhd::io::snapshot::read_snapshot(snap)
            .expect("the snapshot reads")
            .header;
        let periodic: serde_json::Map<String, Value> = ["x", "y", "z"]
            .iter()
            .enumerate()
            .filter(|&(k, _)| header.periodic[k])
            .map(|(k, c)| {
                let lo = header.origin[k];
                (c.to_string(), json!([lo, lo + header.box_size[k]]))
            })
            .collect();
        let g = grid.as_object_mut().expect("object");
        g.insert("periodic".into(), Value::Object(periodic));
        for (k, v) in [
            ("name", json!(name)),
            ("dump", json!(path(dump))),
            ("values", json!(path(&values))),
            ("kind", json!(kind)),
            ("target", json!(target)),
            ("x", json!(x)),
            ("y", json!(y)),
            ("z", json!(z)),
        ] {
            g.insert(k.into(), v);
        }
        specs.push(grid);
    }
    let cases_file = d.join("cases.json");
    std::fs::write(&cases_file, serde_json::to_vec(&specs).expect("JSON")).expect("write");
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/render/compare.py");
    let out = Command::new(&py)
        .arg(script)
        .arg(&cases_file)
        .output()
        .expect("run compare.py");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "compare.py failed:\n{}\n{stdout}",
        String::from_utf8_lossy(&out.stderr)
    );
    let result: Value = serde_json::from_str(&stdout).expect("JSON");
    eprintln!("render agreement with sarracen: {result}");
    for (name, ..) in &cases {
        let r = &result[*name];
        let stat = |k: &str| r[k].as_f64().unwrap_or_else(|| panic!("{name}: {r}"));
        assert!(r["pixels"].as_u64().unwrap_or(0) > 200, "{name}: {r}");
        assert!(
            stat("max") < MAX_TOLERANCE
                && stat("p99") < P99_TOLERANCE
                && stat("median") < MEDIAN_TOLERANCE,
            "{name}: {r}"
        );
    }
}

#[test]
fn the_command_writes_a_png_of_the_grid_and_refuses_bad_values() {
    let dir = tempfile::tempdir().expect("tempdir");
    let d = dir.path();
    let sod2 = run_sod(
        &d.join("sod2"),
        &[
            "dim=2",
            "resolution=8",
            "t_end=0.02",
            "snapshot_interval=0.02",
        ],
    );
    let (png, values) = (d.join("a.png"), d.join("a.npy"));
    let grid = render(&sod2, &["--pixels", "100", "--log"], &png, &values);
    let (nx, ny) = (
        grid["nx"].as_u64().unwrap() as u32,
        grid["ny"].as_u64().unwrap() as u32,
    );
    assert_eq!(nx.max(ny), 100, "{grid}");
    let (w, h) = png_size(&std::fs::read(&png).expect("png"));
    assert_eq!((w, h), (nx + MARGINS.0, ny + MARGINS.1));
    // The array: the .npy header, then nx * ny doubles.
    let bytes = std::fs::read(&values).expect("npy");
    assert_eq!(&bytes[..6], b"\x93NUMPY");
    let header = u16::from_le_bytes([bytes[8], bytes[9]]) as usize;
    assert_eq!(bytes.len() - 10 - header, 8 * (nx * ny) as usize);

    for (args, param) in [
        (vec!["--kind", "cube"], "kind"),
        (vec!["--axis", "x"], "axis"),
        (vec!["--axis", "w"], "axis"),
        (vec!["--pixels", "8"], "pixels"),
        (vec!["--field", "colour"], "field"),
    ] {
        let mut all = vec!["render", path(&sod2), "--out", path(&png)];
        all.extend(&args);
        let out = spmhd(&all);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(
            !out.status.success() && stderr.contains(param),
            "{args:?}: {stderr}"
        );
    }
    let sod1 = run_sod(
        &d.join("sod1"),
        &["resolution=20", "t_end=0.02", "snapshot_interval=0.02"],
    );
    let out = spmhd(&["render", path(&sod1), "--out", path(&png)]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && stderr.contains("1D"), "{stderr}");
}

/// A token made in the store of `data`.
fn token(data: &Path, name: &str) -> String {
    let out = ok(
        spmhd(&["token", "create", "--data", path(data), "--name", name]),
        "spmhd token create",
    );
    String::from_utf8_lossy(&out.stdout).trim().to_string()
}

#[tokio::test]
async fn the_render_route_serves_pngs_and_names_each_bad_parameter() {
    let dir = tempfile::tempdir().expect("tempdir");
    let data = dir.path().join("data");
    std::fs::create_dir_all(&data).expect("mkdir");
    let (alice, bob) = (token(&data, "alice"), token(&data, "bob"));
    let server = Server::start(&data, &[]);
    let c = common::client();
    let auth = |t: &str| format!("Bearer {t}");
    let post = |spec: Value| {
        c.post(server.url("/v1/jobs"))
            .header("authorization", auth(&alice))
            .json(&spec)
            .send()
    };
    let job2: Value = post(json!({"scene": "sod", "dim": 2, "resolution": 8, "t_end": 0.02, "snapshot_interval": 0.02}))
        .await
        .expect("POST")
        .json()
        .await
        .expect("JSON");
    let job1: Value = post(json!({"scene": "sod", "dim": 1, "resolution": 20, "t_end": 0.02, "snapshot_interval": 0.02}))
        .await
        .expect("POST")
        .json()
        .await
        .expect("JSON");
    let (id2, id1) = (
        job2["id"].as_str().expect("id"),
        job1["id"].as_str().expect("id"),
    );
    for id in [id2, id1] {
        let deadline = std::time::Instant::now() + Duration::from_secs(60);
        loop {
            let job: Value = c
                .get(server.url(&format!("/v1/jobs/{id}")))
                .header("authorization", auth(&alice))
                .send()
                .await
                .expect("GET")
                .json()
                .await
                .expect("JSON");
            if common::is_final(&job) {
                assert_eq!(job["status"], "succeeded", "{job}");
                break;
            }
            assert!(std::time::Instant::now() < deadline, "{job}");
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
    }
    let get = |id: &str, index: u32, query: &str, token: Option<&str>| {
        let mut r = c.get(server.url(&format!(
            "/v1/jobs/{id}/snapshots/{index}/render.png{query}"
        )));
        if let Some(t) = token {
            r = r.header("authorization", auth(t));
        }
        r.send()
    };

    // A picture of the asked size, the same bytes as the command's.
    let r = get(
        id2,
        1,
        "?field=density&kind=projection&axis=z&log=true&pixels=64",
        Some(&alice),
    )
    .await
    .expect("GET");
    assert_eq!(r.status(), 200);
    assert_eq!(r.headers()["content-type"], "image/png");
    let served = r.bytes().await.expect("body").to_vec();
    let (w, h) = png_size(&served);
    assert_eq!((w - MARGINS.0).max(h - MARGINS.1), 64, "{w} x {h}");
    let file = data.join("jobs").join(id2).join("snapshot_0001.h5");
    let (png, values) = (dir.path().join("cli.png"), dir.path().join("cli.npy"));
    render(&file, &["--log", "--pixels", "64"], &png, &values);
    assert_eq!(std::fs::read(&png).expect("png"), served);

    // Each bad value is a 400 naming its parameter.
    for (query, param) in [
        ("?field=colour", "field"),
        ("?kind=cube", "kind"),
        ("?axis=w", "axis"),
        ("?axis=x", "axis"),
        ("?pixels=15", "pixels"),
        ("?pixels=2049", "pixels"),
        ("?pixels=1e3", "pixels"),
        ("?log=maybe", "log"),
    ] {
        let r = get(id2, 1, query, Some(&alice)).await.expect("GET");
        assert_eq!(r.status(), 400, "{query}");
        let body: Value = r.json().await.expect("JSON");
        assert_eq!(body["error"]["field"], param, "{query}: {body}");
    }
    // At t = 0 the gas is at rest: no speed has a log.
    let r = get(id2, 0, "?field=velocity&log=true", Some(&alice))
        .await
        .expect("GET");
    assert_eq!(r.status(), 400);
    let body: Value = r.json().await.expect("JSON");
    assert_eq!(body["error"]["field"], "log", "{body}");
    // A 1D snapshot has no picture.
    let r = get(id1, 1, "", Some(&alice)).await.expect("GET");
    assert_eq!(r.status(), 422);
    let body: Value = r.json().await.expect("JSON");
    assert_eq!(body["error"]["code"], "not_renderable", "{body}");

    // Missing snapshots and jobs are 404s; without a token 401; another's job 404.
    let missing = "00000000-0000-4000-8000-000000000000";
    for (id, index, token, status) in [
        (id2, 99, Some(alice.as_str()), 404),
        (missing, 0, Some(alice.as_str()), 404),
        (id2, 1, None, 401),
        (id2, 1, Some(bob.as_str()), 404),
    ] {
        let r = get(id, index, "", token).await.expect("GET");
        assert_eq!(r.status(), status, "{id} {index} {token:?}");
    }
}
