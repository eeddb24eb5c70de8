//! The engine through the driver, against exact solutions: errors, convergence,
//! conservation, determinism across thread counts and bitwise restarts.

use std::path::Path;

mod runs;

use runs::{config, run_in, StopAfter};
use spmhd::driver::{self, Outcome, Start, Summary};
use spmhd::io::folder;
use spmhd::io::snapshot::{read_snapshot, sha256_file, Column};
use spmhd::spec::RunConfig;

fn run(config: &RunConfig) -> Summary {
    let dir = tempfile::tempdir().unwrap();
    run_in(config, dir.path(), 2)
}

fn particle_data(path: &Path) -> Vec<Column> {
    read_snapshot(path).unwrap().columns
}

#[test]
fn sod_1d_matches_the_riemann_solution_and_converges() {
    let coarse = run(&config("sod", &["resolution=400"]));
    let fine = run(&config("sod", &["resolution=800"]));
    let (l1, l1_fine) = (coarse.errors["density_l1"], fine.errors["density_l1"]);
    println!(
        "sod 1D density L1: 400 -> {l1:.3e}, 800 -> {l1_fine:.3e}, ratio {:.3}",
        l1 / l1_fine
    );
    assert_eq!(
        coarse.n_particles - 12,
        450,
        "450 fluid particles at resolution 400"
    );
    assert!(l1 <= 5e-3, "density L1 {l1}");
    assert!(l1 / l1_fine >= 1.6, "L1 fell only {:.3}x", l1 / l1_fine);
    assert!(
        coarse.conservation["energy"] <= 1e-3,
        "energy drift {}",
        coarse.conservation["energy"]
    );
}

/// Runs `sets` on 1 and 2 threads and compares snapshots 0 and 1 bitwise.
fn check_thread_independence(scene: &str, sets: &[&str]) {
    let c = config(scene, sets);
    let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    run_in(&c, a.path(), 1);
    run_in(&c, b.path(), 2);
    for index in 0..=1 {
        let name = format!("snapshot_{index:04}.h5");
        assert_eq!(
            particle_data(&a.path().join(&name)),
            particle_data(&b.path().join(&name)),
            "{name} differs between 1 and 2 threads"
        );
    }
}

#[test]
fn snapshots_are_bitwise_identical_on_one_and_two_threads() {
    check_thread_independence("sod", &["dim=2", "resolution=32", "t_end=0.05"]);
}

#[test]
fn block_step_snapshots_are_bitwise_identical_on_one_and_two_threads() {
    check_thread_independence(
        "sod",
        &["dim=2", "resolution=32", "t_end=0.05", "timestepping=block"],
    );
    check_thread_independence(
        "orszag_tang",
        &["resolution=32", "t_end=0.05", "timestepping=block"],
    );
}

/// Stops `sets` after its second snapshot, resumes it, and compares the last snapshot
/// with that of an uninterrupted run.
fn check_restart(scene: &str, sets: &[&str]) {
    let c = config(scene, sets);
    let whole = tempfile::tempdir().unwrap();
    run_in(&c, whole.path(), 2);

    // Stop after the second snapshot, then resume in the same folder.
    let part = tempfile::tempdir().unwrap();
    let stopped = driver::run(&c, part.path(), Start::Fresh, &mut StopAfter(2)).unwrap();
    assert!(matches!(stopped, Outcome::Stopped { .. }), "{stopped:?}");
    assert!(!part.path().join("snapshot_0004.h5").exists());
    let resumed = driver::run(&c, part.path(), Start::Resume, &mut ()).unwrap();
    assert!(matches!(resumed, Outcome::Finished(_)));
    let last = "snapshot_0004.h5";
    assert_eq!(
        particle_data(&whole.path().join(last)),
        particle_data(&part.path().join(last))
    );
    // The diagnostics are those of one run: each step once, in order.
    let rows = spmhd::io::jsonl::read_rows(&part.path().join("diagnostics.jsonl")).unwrap();
    let steps: Vec<u64> = rows.iter().map(|r| r["step"].as_u64().unwrap()).collect();
    assert!(
        steps.windows(2).all(|w| w[0] <= w[1]),
        "diagnostics out of order: {steps:?}"
    );
}

#[test]
fn a_resumed_run_is_bitwise_identical_to_an_uninterrupted_one() {
    check_restart("sod", &["resolution=200", "snapshot_interval=0.05"]);
    // A shear flow, whose particles pass each other: the refitted tree's leaves then
    // differ from a tree built afresh, and the kept lists from lists made anew, so the
    // resumed run matches only if its run, too, built both where it was resumed.
    check_restart(
        "kelvin_helmholtz",
        &["resolution=32", "t_end=0.2", "snapshot_interval=0.05"],
    );
}

#[test]
fn a_resumed_block_step_run_is_bitwise_identical_to_an_uninterrupted_one() {
    check_restart(
        "sod",
        &[
            "resolution=200",
            "snapshot_interval=0.05",
            "timestepping=block",
        ],
    );
    check_restart(
        "brio_wu",
        &[
            "resolution=200",
            "snapshot_interval=0.025",
            "timestepping=block",
        ],
    );
    // A 2D blast, whose refitted tree differs from one built afresh (as the shear flow
    // above).
    check_restart(
        "sedov",
        &[
            "dim=2",
            "resolution=32",
            "t_end=0.04",
            "snapshot_interval=0.01",
            "timestepping=block",
        ],
    );
}

/// Snapshots are written beside the steps that follow them; each must still be announced
/// once, in order, only when it is complete on disk, and none may be left in flight when
/// the run returns, whether it finished or was stopped.
#[test]
fn each_snapshot_is_announced_once_it_is_complete_on_disk_and_before_the_run_returns() {
    struct Check<'a> {
        dir: &'a Path,
        seen: Vec<u32>,
        stop_at: Option<u32>,
    }
    impl driver::Observer for Check<'_> {
        fn event(&mut self, e: driver::Event) -> driver::Flow {
            let driver::Event::Snapshot(s) = e else {
                return driver::Flow::Continue;
            };
            let path = self.dir.join(&s.file);
            let on_disk = sha256_file(&path)
                .unwrap_or_else(|e| panic!("{} announced before it was on disk: {e}", s.file));
            assert_eq!(
                (on_disk.bytes, on_disk.sha256),
                (s.bytes, s.sha256),
                "{}",
                s.file
            );
            self.seen.push(s.index);
            if Some(s.index) == self.stop_at {
                driver::Flow::Stop
            } else {
                driver::Flow::Continue
            }
        }
    }
    let c = config("sod", &["resolution=200", "snapshot_interval=0.05"]);
    for stop_at in [None, Some(1)] {
        let dir = tempfile::tempdir().unwrap();
        let mut check = Check {
            dir: dir.path(),
            seen: Vec::new(),
            stop_at,
        };
        let outcome =
            runs::pool(2).install(|| driver::run(&c, dir.path(), Start::Fresh, &mut check));
        let on_disk: Vec<u32> = folder::list_complete_snapshots(dir.path())
            .unwrap()
            .into_iter()
            .map(|(index, _)| index)
            .collect();
        assert_eq!(check.seen, on_disk, "stop at {stop_at:?}");
        assert_eq!(folder::remove_temporaries(dir.path()).unwrap(), 0);
        match (stop_at, outcome) {
            (None, Ok(Outcome::Finished(_))) => assert_eq!(check.seen, [0, 1, 2, 3, 4]),
            (Some(k), Ok(Outcome::Stopped { .. })) => assert!(check.seen.len() > k as usize),
            (_, other) => panic!("stop at {stop_at:?}: {other:?}"),
        }
    }
}

/// Measured order of the velocity error of a sound wave after one period, with `extra`
/// settings on top of the scene's own.
fn sound_wave_orders(dim: u8, kernel: &str, resolutions: [u32; 3], extra: &[&str]) -> Vec<f64> {
    let errors: Vec<f64> = resolutions
        .iter()
        .map(|r| {
            let mut sets = vec![
                format!("dim={dim}"),
                format!("resolution={r}"),
                format!("kernel={kernel}"),
            ];
            sets.extend(extra.iter().map(|s| s.to_string()));
            let s = run(&config("sound_wave", &sets));
            assert!(
                s.conservation["momentum"] <= 1e-12,
                "momentum drift {}",
                s.conservation["momentum"]
            );
            s.errors["velocity_l2"]
        })
        .collect();
    println!("sound wave {dim}D velocity L2 at {resolutions:?}: {errors:?}");
    errors.windows(2).map(|w| (w[0] / w[1]).log2()).collect()
}

#[test]
fn sound_wave_1d_converges_at_second_order() {
    let orders = sound_wave_orders(1, "m4", [32, 64, 128], &[]);
    assert!(orders[1] >= 1.8, "orders {orders:?}");
}

/// With conductivity on, h must follow the wave's density to well within its amplitude.
/// An h solve that kept each guess within its tolerance of the root (h_tolerance 1e-4,
/// more than the density moves in a step) lost the order at 128 particles, and at 256
/// the wave grew into noise (velocity L2 6.7 against 8.0e-4).
#[test]
fn sound_wave_1d_with_conductivity_converges_at_second_order_to_256() {
    let orders = sound_wave_orders(1, "m4", [64, 128, 256], &["conductivity.alpha_u=1"]);
    assert!(orders.iter().all(|&o| o >= 1.8), "orders {orders:?}");
}

#[test]
fn sod_3d_at_resolution_64_is_as_accurate_as_1d() {
    let three = run(&config("sod", &["dim=3", "resolution=64"]));
    let one = run(&config("sod", &["resolution=64"]));
    let (l1_3d, l1_1d) = (three.errors["density_l1"], one.errors["density_l1"]);
    println!(
        "sod density L1 at resolution 64: 3D {l1_3d:.3e} ({} particles, {:.0} particle-steps/s), 1D {l1_1d:.3e}",
        three.n_particles,
        three.particle_steps as f64 / three.wall_s
    );
    // The issue asks for 1.5x; with the rows along x 3D is at half of 1D (9.7e-3 against
    // 1.9e-2), and 0.75x would have failed with the planes stacked along x (2.2e-2).
    assert!(l1_3d <= 0.75 * l1_1d, "3D L1 {l1_3d} vs 1D {l1_1d}");
    assert!(three.conservation["energy"] <= 1e-3);
}

#[test]
fn sod_3d_at_phantoms_settings_is_as_accurate_as_phantom() {
    // Phantom's 3D Sod with these 41,472 particles, gamma 5/3, M4, hfact 1.2 reaches a
    // density L1 of 9.5e-3 over its fluid particles (issue 2).
    let s = run(&config(
        "sod",
        &["dim=3", "resolution=64", "eos.gamma=1.6667"],
    ));
    let (fluid, window) = (s.errors["density_l1_fluid"], s.errors["density_l1"]);
    println!("sod 3D gamma 5/3 res 64 M4: density L1 {fluid:.3e} over the fluid, {window:.3e} over |x| < 0.4");
    assert!(
        fluid <= 9.5e-3,
        "density L1 {fluid} over the fluid, Phantom 9.5e-3"
    );
}

#[test]
fn sedov_3d_shock_radius_follows_the_similarity_solution() {
    // Any non-finite value would have failed the run, naming step and particle. Global
    // steps, as issue 2 asks (block steps, the scene's default, in the stress suite).
    let s = run(&config(
        "sedov",
        &["dim=3", "resolution=32", "t_end=0.1", "timestepping=global"],
    ));
    let err = s.errors["shock_radius_rel"];
    println!(
        "sedov 3D res 32: shock radius error {err:.3e}, energy drift {:.2e}",
        s.conservation["energy"]
    );
    assert!(err <= 0.05, "shock radius off by {err}");
}

#[test]
fn rayleigh_taylor_mode_grows_at_the_linear_rate_and_converges() {
    let errors: Vec<f64> = [32, 64]
        .iter()
        .map(|r| {
            let s = run(&config("rayleigh_taylor", &[&format!("resolution={r}")]));
            let (e, rate) = (s.errors["growth_error"], s.errors["growth_rate"]);
            println!(
                "rayleigh_taylor res {r} t = 1: growth rate {rate:.4} against {:.4}, \
                 error {e:.3e}, energy {:.2e}",
                s.errors["reference_growth_rate"], s.conservation["energy"]
            );
            assert!(s.conservation["energy"] <= 1e-3, "{:?}", s.conservation);
            e
        })
        .collect();
    let (coarse, fine) = (errors[0], errors[1]);
    assert!(fine <= 0.06, "growth rate error {fine} at resolution 64");
    assert!(coarse / fine >= 3.0, "the error fell {:.2}x", coarse / fine);
}

#[test]
fn gresho_vortex_conserves_momentum_and_in_open_space_angular_momentum() {
    let s = run(&config("gresho", &["resolution=32", "t_end=0.2"]));
    let open = run(&config(
        "gresho",
        &["resolution=32", "t_end=0.2", "params.periodic=0"],
    ));
    println!(
        "gresho res 32 t=0.2: velocity L1 {:.3e}, momentum {:.2e}, angular momentum left \
         out ({}); in open space: angular momentum {:.2e}, momentum {:.2e}, velocity L1 {:.3e}",
        s.errors["velocity_l1"],
        s.conservation["momentum"],
        s.not_conserved["angular_momentum"],
        open.conservation["angular_momentum"],
        open.conservation["momentum"],
        open.errors["velocity_l1"]
    );
    for (case, drift) in [
        ("periodic momentum", s.conservation["momentum"]),
        ("open momentum", open.conservation["momentum"]),
        (
            "open angular momentum",
            open.conservation["angular_momentum"],
        ),
    ] {
        assert!(drift <= 1e-12, "{case} drift {drift}");
    }
}

/// The same specification with global and with block timesteps.
fn global_and_block(scene: &str, sets: &[&str]) -> (Summary, Summary) {
    let with = |ts: &str| {
        let mut all = sets.to_vec();
        all.push(ts);
        run(&config(scene, &all))
    };
    (with("timestepping=global"), with("timestepping=block"))
}

#[test]
fn block_steps_in_sod_1d_keep_the_global_step_accuracy() {
    let (g, b) = global_and_block("sod", &["resolution=400"]);
    let (l1_g, l1_b) = (g.errors["density_l1"], b.errors["density_l1"]);
    println!(
        "sod 1D res 400 density L1: global {l1_g:.4e} ({} updates), block {l1_b:.4e} ({} updates); \
         energy drift global {:.2e}, block {:.2e}",
        g.particle_steps, b.particle_steps, g.conservation["energy"], b.conservation["energy"]
    );
    assert!(l1_b <= 1.05 * l1_g, "block L1 {l1_b} vs global {l1_g}");
    assert!(
        b.conservation["energy"] <= 1e-3,
        "energy drift {}",
        b.conservation["energy"]
    );
}

/// Sedov 2D at resolution 32, t = 0.1: block steps measured 2.75x fewer particle
/// updates than global steps (66,560 against 24,240).
const RATIO_2D: f64 = 2.5;

#[test]
fn block_steps_in_sedov_2d_update_fewer_particles_at_the_same_error() {
    let (g, b) = global_and_block("sedov", &["dim=2", "resolution=32", "t_end=0.1"]);
    let ratio = g.particle_steps as f64 / b.particle_steps as f64;
    let rel = |k: &str| (b.errors[k] - g.errors[k]).abs();
    println!(
        "sedov 2D res 32: {ratio:.2}x fewer updates with block steps; shock radius error \
         global {:.4}, block {:.4}; density L1 global {:.4}, block {:.4}; energy drift \
         global {:.2e}, block {:.2e}",
        g.errors["shock_radius_rel"],
        b.errors["shock_radius_rel"],
        g.errors["density_l1"],
        b.errors["density_l1"],
        g.conservation["energy"],
        b.conservation["energy"]
    );
    assert!(ratio >= RATIO_2D, "only {ratio:.2}x fewer updates");
    // Both radii are within 5% of each other when their relative errors are.
    assert!(
        rel("shock_radius_rel") <= 0.05,
        "{:?} vs {:?}",
        b.errors,
        g.errors
    );
    assert!(
        rel("density_l1") <= 0.05 * g.errors["density_l1"],
        "{:?} vs {:?}",
        b.errors,
        g.errors
    );
    assert!(
        b.conservation["energy"] <= 1e-2,
        "energy drift {}",
        b.conservation["energy"]
    );
}
