//! The gravity pass on random clouds: momentum, thread independence, tree against
//! direct summation.

use super::*;
use crate::engine::kernel::M4;
use crate::rng::Lcg;

/// A cloud of n particles in the unit ball, denser to the centre, with h from a
/// density estimate of the nearest 50 (rho ~ 1 / r).
fn cloud(n: usize) -> (Vec<[f64; 3]>, Vec<f64>, Vec<f64>) {
    let mut rng = Lcg(11);
    let mut x = Vec::with_capacity(n);
    while x.len() < n {
        let p = [0; 3].map(|_| 2.0 * rng.next_f64() - 1.0);
        let r2: f64 = p.iter().map(|c| c * c).sum();
        if r2 < 1.0 && rng.next_f64() < 1.0 - 0.7 * r2.sqrt() {
            x.push(p);
        }
    }
    let m = vec![1.0 / n as f64; n];
    let h = x
        .iter()
        .map(|p| {
            let r = p.iter().map(|c| c * c).sum::<f64>().sqrt();
            0.12 * (0.2 + r).powf(1.0 / 3.0)
        })
        .collect();
    (x, m, h)
}

fn run(x: &[[f64; 3]], m: &[f64], h: &[f64], theta: f64) -> SelfGravity {
    let n = x.len();
    let mut g = SelfGravity::new::<M4>(n);
    g.x = x.to_vec();
    let rho: Vec<f64> = (0..n).map(|i| m[i] * (1.2 / h[i]).powi(3)).collect();
    let omega = vec![1.0; n];
    let params = Params {
        g: 1.0,
        theta,
        timestep_factor: 0.25,
    };
    g.load_density(rho.iter().copied().zip(omega));
    g.solve(&params, m, h, &vec![true; n]);
    g
}

/// sum_b m_b a_b relative to sum_b m_b |a_b|.
fn momentum_residual(m: &[f64], a: &[[f64; 3]]) -> f64 {
    let mut sum = [0.0; 3];
    let mut scale = 0.0;
    for (mi, ai) in m.iter().zip(a) {
        for k in 0..3 {
            sum[k] += mi * ai[k];
        }
        scale += mi * ai.iter().map(|c| c * c).sum::<f64>().sqrt();
    }
    sum.iter().map(|c| c * c).sum::<f64>().sqrt() / scale
}

/// With every node opened (theta -> 0) the tree is a direct sum of antisymmetric pair
/// terms, the softening and its correction included: momentum to round-off.
#[test]
fn an_opened_tree_conserves_momentum_to_round_off() {
    let (x, m, h) = cloud(1500);
    let g = run(&x, &m, &h, 1e-6);
    let residual = momentum_residual(&m, &g.acc);
    assert!(residual < 1e-13, "sum m a / sum m |a| = {residual:e}");
    // The correction terms are there and not negligible.
    assert!(g.xi.iter().any(|&xi| xi.abs() > 1e-3), "xi all ~0");
    // At the default theta the expansion breaks the pairs' symmetry only at its accuracy.
    let residual = momentum_residual(&m, &run(&x, &m, &h, 0.5).acc);
    assert!(residual < 1e-3, "theta 0.5: {residual:e}");
}

#[test]
fn the_tree_agrees_with_direct_summation() {
    let (x, m, h) = cloud(3000);
    let g = run(&x, &m, &h, 0.5);
    let p = Particles {
        x: &x,
        m: &m,
        h: &h,
    };
    let mut exact = vec![([0.0; 3], 0.0); x.len()];
    walk::direct(&g.soft, &p, &g.xi, &mut exact);
    let mut worst: f64 = 0.0;
    for (i, (a, phi)) in exact.iter().enumerate() {
        let da: f64 = (0..3)
            .map(|k| (g.acc[i][k] - a[k]).powi(2))
            .sum::<f64>()
            .sqrt();
        let amag = a.iter().map(|c| c * c).sum::<f64>().sqrt();
        worst = worst.max(da / amag);
        assert!((g.phi[i] - phi).abs() < 1e-3 * phi.abs(), "phi {i}");
    }
    assert!(worst < 0.05, "largest relative force error {worst:e}");
    // An opened tree is the direct sum up to the order of summation.
    let g = run(&x, &m, &h, 1e-6);
    for (i, (a, _)) in exact.iter().enumerate() {
        let da: f64 = (0..3).map(|k| (g.acc[i][k] - a[k]).abs()).sum();
        assert!(
            da < 1e-10 * a.iter().map(|c| c.abs()).sum::<f64>(),
            "particle {i}"
        );
    }
}

/// The same bits on one and on two threads.
#[test]
fn the_pass_is_independent_of_the_thread_count() {
    let (x, m, h) = cloud(2000);
    let on = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .map(|pool| pool.install(|| run(&x, &m, &h, 0.5)))
            .map(|g| (g.acc, g.phi))
    };
    let (one, two) = (on(1).ok(), on(2).ok());
    assert!(one.is_some());
    assert_eq!(one, two);
}
