//! Self-gravity's cost split into its phases: the tree's partition, its moments, and the
//! walks (zeta and the accelerations), on the polytrope's set-up at resolution 58
//! (102,000 particles, M4, h from the analytic density), at theta 0.5, on one and on
//! two threads. Divide by the particle count for the cost per particle-step.
//!
//! Run with `cargo bench --bench gravity` (a few minutes here).

use std::time::Duration;

use criterion::{criterion_group, criterion_main, Criterion};

use spmhd::engine::gravity::{Params, SelfGravity};
use spmhd::engine::kernel::M4;
use spmhd::spec::Limits;

fn gravity(c: &mut Criterion) {
    let spec = serde_json::json!({"scene": "polytrope", "resolution": 58});
    let config = spmhd::spec::resolve_with_sets(spec, &[] as &[&str], &Limits::default())
        .expect("the polytrope specification is valid");
    let scene = spmhd::scenes::find("polytrope").expect("the polytrope scene exists");
    let p = scene.setup(&config).particles;
    let n = p.len();
    let rho: Vec<f64> = (0..n)
        .map(|i| p.m[i] * (config.hfact / p.h[i]).powi(3))
        .collect();
    let params = Params {
        g: 1.0,
        theta: 0.5,
        timestep_factor: 0.25,
    };
    let all = vec![true; n];
    let mut g = SelfGravity::new::<M4>(n);
    g.x = p.x.clone();
    g.load_density(rho.iter().map(|&r| (r, 1.0)));
    g.solve(&params, &p.m, &p.h, &all);
    println!("{n} particles");
    for threads in [1, 2] {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .expect("a rayon pool");
        let mut group = c.benchmark_group(format!("gravity_{threads}_threads"));
        group.sample_size(10);
        group.measurement_time(Duration::from_secs(10));
        group.bench_function("tree_build", |b| b.iter(|| pool.install(|| g.build_tree())));
        group.bench_function("moments", |b| {
            b.iter(|| pool.install(|| g.moments(&p.m, &p.h)))
        });
        group.bench_function("walks", |b| {
            b.iter(|| pool.install(|| g.walks(&params, &p.m, &p.h, &all)))
        });
        group.finish();
    }
}

criterion_group!(benches, gravity);
criterion_main!(benches);
