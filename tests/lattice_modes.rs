//! Issue 25: the linear stability of the sound wave's lattices, from the engine's own
//! forces. A displacement q_i = eps sin(2 pi k x_i) e_y of a uniform lattice (each x-layer
//! sliding along y, alternate layers apart for k at half the layer count) has
//! omega^2 = -sum_i q_i . (a_i(q) - a_i(0)) / (eps sum_i |q_i|^2); omega^2 < 0 is a mode
//! that grows as exp(sqrt(-omega^2) t) whatever the timestep. A shear of this kind changes
//! no density to first order, so u is left as it is.
//!
//! Measured against runs (`spmhd run --scene sound_wave`, amplitude 1e-4, transverse
//! velocity rms between snapshots): 2D M4 at resolution 32 grew at 1.45 per unit time
//! (Courant 0.3 and the same at 0.15), 3D M4 at resolution 16 at 3.0-3.2 and 3D M6 at
//! 0.63-0.64, as these omega^2 give; Wendland C4 did not grow.

use spmhd::engine;
use spmhd::scenes;
use spmhd::spec::RunConfig;

mod runs;

/// Relative size of the displacement: small enough to be linear, large enough that the
/// force difference is far above round-off.
const EPS: f64 = 1e-7;

/// omega^2 of the layers' shear at wavenumber `k` (waves per unit length along x) on the
/// lattice `config`'s scene lays out.
fn shear_omega2(config: &RunConfig, k: f64) -> f64 {
    let scene = scenes::find(&config.scene).expect("a known scene");
    let mut ic = scene.setup(config);
    ic.particles.v.iter_mut().for_each(|v| *v = [0.0; 3]);
    let base = ic.clone();
    let shape: Vec<f64> = ic
        .particles
        .x
        .iter()
        .map(|x| (2.0 * std::f64::consts::PI * k * x[0]).sin())
        .collect();
    let eps = EPS * ic.particles.h[0];
    for (x, q) in ic.particles.x.iter_mut().zip(&shape) {
        x[1] += eps * q;
    }
    let accelerations = |ic| {
        let s = runs::pool(1)
            .install(|| engine::build(config, ic))
            .expect("a valid set-up")
            .state();
        // By id: the engine sorts its particles in memory.
        let mut a = vec![0.0; s.len()];
        for (i, &id) in s.id.iter().enumerate() {
            a[id as usize] = s.a[i][1];
        }
        a
    };
    let (a0, a1) = (accelerations(base), accelerations(ic));
    let work: f64 = (0..shape.len()).map(|i| shape[i] * (a1[i] - a0[i])).sum();
    let norm: f64 = shape.iter().map(|q| q * q).sum();
    -work / (eps * norm)
}

fn wave(dim: u8, resolution: u32, kernel: &str) -> RunConfig {
    runs::config(
        "sound_wave",
        &[
            format!("dim={dim}"),
            format!("resolution={resolution}"),
            format!("kernel={kernel}"),
            "params.amplitude=1e-8".to_string(),
        ],
    )
}

#[test]
fn m4_close_packed_layers_shear_apart_at_the_default_hfact_in_2d_and_3d() {
    // Alternate layers (k = half the layer count): 2D -2.10, 3D -7.45.
    let two = shear_omega2(&wave(2, 32, "m4"), 16.0);
    let three = shear_omega2(&wave(3, 16, "m4"), 8.0);
    println!("M4 hfact 1.2 shear of alternate layers: omega^2 2D {two:.4}, 3D {three:.4}");
    // The runs' growth rates, 1.45 and 3.0-3.2 per unit time, within 15 %.
    assert!((1.25..1.65).contains(&(-two).sqrt()), "2D omega^2 {two}");
    assert!((2.55..3.5).contains(&(-three).sqrt()), "3D omega^2 {three}");
}

#[test]
fn m6_layers_shear_apart_slowly_in_3d_and_wendland_c4_layers_hold() {
    // M6 (hfact 1.0) at four layers a wave: -0.42, the runs' 0.64 per unit time.
    let mut at_1 = wave(3, 16, "m6");
    at_1.hfact = 1.0;
    let m6 = shear_omega2(&at_1, 4.0);
    println!("M6 hfact 1.0, 3D shear at 4 layers a wave: omega^2 {m6:.4}");
    assert!((0.55..0.75).contains(&(-m6).sqrt()), "M6 omega^2 {m6}");
    // Wendland C4 (hfact 1.3): every shear from 2 to 8 waves is stable (0.98 .. 6.31).
    for k in [2.0, 3.0, 4.0, 6.0, 8.0] {
        let w = shear_omega2(&wave(3, 16, "wendland_c4"), k);
        println!("Wendland C4, 3D shear at k = {k}: omega^2 {w:.4}");
        assert!(w > 0.5, "k = {k}: omega^2 {w}");
    }
}

/// The slowest growth a run of 100 periods can carry: exp(100 sqrt(-omega^2)) <= e^10
/// from round-off (1e-16 of the amplitude) stays far below it.
const SLOW_GROWTH_OMEGA2: f64 = -0.01;

#[test]
fn the_scenes_m6_holds_every_shear_of_its_layers_in_2d_and_3d() {
    // The sound wave's defaults: M6 at hfact 1.0 in 2D, 1.1 in 3D (where 1.0 shears).
    // Measured: 2D -0.0036 and -0.0080 at k = 1 and 2 (the longest shears, e^6 and e^9
    // in 100 periods), 0.06 to 6.5 above; 3D 0.07 to 1.2.
    for (dim, resolution, ks) in [
        (2, 32, &[1.0, 2.0, 4.0, 8.0, 12.0, 16.0][..]),
        (3, 16, &[1.0, 2.0, 3.0, 4.0, 6.0, 8.0]),
    ] {
        let c = runs::config(
            "sound_wave",
            &[
                format!("dim={dim}"),
                format!("resolution={resolution}"),
                "params.amplitude=1e-8".to_string(),
            ],
        );
        assert_eq!(c.kernel, spmhd::spec::KernelKind::M6);
        for &k in ks {
            let w = shear_omega2(&c, k);
            println!(
                "{dim}D M6 hfact {}, shear at k = {k}: omega^2 {w:.4}",
                c.hfact
            );
            assert!(w > SLOW_GROWTH_OMEGA2, "{dim}D k = {k}: omega^2 {w}");
        }
    }
}
