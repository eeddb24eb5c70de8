//! The linear sound wave in 2D and 3D: the velocity error after one period falls as
//! resolution^-2 (the 1D case is in `tests/physics.rs`).
//!
//! With a fixed number of neighbours (fixed `hfact`) the SPH pressure force on a lattice
//! has a discretisation error that does not shrink with resolution: it makes the wave
//! travel at a speed that is off by a fixed fraction. For the cubic spline (M4, hfact 1.2)
//! that fraction is about 2% in 2D, which is an error of ~0.1 after one period at every
//! resolution. The quintic spline (M6) on the close-packed lattice of the scene keeps it
//! below ~1e-4: in 2D that is under the second-order error at resolutions 32-128, in 3D
//! at 8-32 but not at 64 (see the 3D test). M6 is the scene's kernel in 2D (hfact 1.0) and
//! 3D (hfact 1.1, where the layers hold, `tests/lattice_modes.rs`), so these tests run at
//! its defaults. See `src/scenes/sound_wave.rs` for the measurements.

use std::time::Instant;

use spmhd::driver::Summary;
use spmhd::spec::RunConfig;

mod runs;

fn run(config: &RunConfig) -> Summary {
    let dir = tempfile::tempdir().unwrap();
    runs::run_in(config, dir.path(), 2)
}

/// The velocity L2 errors after one period at `resolutions`, and the measured orders
/// between successive resolutions.
fn errors_and_orders(dim: u8, sets: &[&str], resolutions: [u32; 3]) -> (Vec<f64>, Vec<f64>) {
    let errors: Vec<f64> = resolutions
        .iter()
        .map(|r| {
            let mut all = vec![format!("dim={dim}"), format!("resolution={r}")];
            all.extend(sets.iter().map(|s| s.to_string()));
            let start = Instant::now();
            let s = run(&runs::config("sound_wave", &all));
            let e = s.errors["velocity_l2"];
            println!(
                "sound wave {dim}D {sets:?} resolution {r}: {} particles, velocity L2 {e:.3e}, {:.1} s",
                s.n_particles,
                start.elapsed().as_secs_f64()
            );
            assert!(
                s.conservation["momentum"] <= 1e-12,
                "momentum drift {}",
                s.conservation["momentum"]
            );
            e
        })
        .collect();
    let orders: Vec<f64> = errors.windows(2).map(|w| (w[0] / w[1]).log2()).collect();
    println!(
        "sound wave {dim}D {sets:?} at {resolutions:?}: errors {errors:?}, orders {orders:.2?}"
    );
    (errors, orders)
}

#[test]
fn sound_wave_2d_converges_at_second_order() {
    let (errors, orders) = errors_and_orders(2, &[], [32, 64, 128]);
    assert!(orders[1] >= 1.8, "errors {errors:?}, orders {orders:?}");
    assert!(errors[2] < 1e-3, "errors {errors:?}");
}

/// The 3D wave on the close-packed lattice at its defaults (M6, hfact 1.1): second order
/// or better between the two finest of 8, 16 and 32 layers per wavelength (measured:
/// 9.6e-2, 5.0e-3, 5.1e-4; orders 4.3, 3.3).
///
/// At 64 the error stops falling (5.1e-4). Two floors, measured: the wave's own
/// nonlinearity, a second harmonic of relative size (gamma + 1)/2 pi A c_s t / sqrt 2
/// = 3e-4 at A = 1e-4 against the linear reference (at A = 1e-6 the errors are 5.5e-4 and
/// 4.2e-4 at 32 and 64), and the lattice error of the pressure force at a fixed number of
/// neighbours, a wave speed off by ~1e-4 (see the module docs). Wendland C4 (hfact 1.3,
/// 1.6) and C6 (1.6) sit at 0.9-2.5e-2 at every resolution.
#[test]
fn sound_wave_3d_converges_at_second_order_up_to_32_layers() {
    let (errors, orders) = errors_and_orders(3, &[], [8, 16, 32]);
    assert!(orders[1] >= 1.8, "errors {errors:?}, orders {orders:?}");
    assert!(errors[2] < 1e-3, "errors {errors:?}");
}

/// One doubling further the error stops falling (measured 6.7e-4 at 64 layers, against
/// 5.1e-4 at 32): it sits on the two floors of the 3D test's documentation, the wave's
/// nonlinearity (its second harmonic, 3e-4 at A = 1e-4 after one period) and the
/// lattice's error of the wave's speed. Asserted: no better than the nonlinear floor
/// allows, and no worse than that plus the measured lattice part.
#[test]
fn sound_wave_3d_at_64_layers_stops_on_the_nonlinear_and_lattice_floors() {
    let s = run(&runs::config("sound_wave", &["dim=3", "resolution=64"]));
    let e = s.errors["velocity_l2"];
    println!("sound wave 3D M6 resolution 64: velocity L2 {e:.3e}");
    assert!(
        (NONLINEAR_FLOOR..=FLOORS_64).contains(&e),
        "velocity L2 {e:e} outside [{NONLINEAR_FLOOR:e}, {FLOORS_64:e}]"
    );
}

/// (gamma + 1)/2 pi A c_s t / sqrt 2 of the amplitude at t = 1, A = 1e-4.
const NONLINEAR_FLOOR: f64 = 3e-4;
/// The nonlinear floor plus the lattice part measured at 32 and 64 layers (~2-4e-4).
const FLOORS_64: f64 = 8e-4;
