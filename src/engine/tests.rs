//! Operator tests on periodic lattices: the engine against values known exactly.

use std::f64::consts::PI;

use super::eos::Adiabatic;
use super::kernel::{Kernel, M4};
use super::order::Permutation;
use super::sim::{Engine, Params, Simulation};
use super::state::{Domain, InitialConditions, ParticleState};
use super::{params, vec};
use crate::spec::{Limits, RunSpec};

pub(super) const HFACT: f64 = 1.2;

/// A periodic cubic lattice of nx x ny x nz cells of unit density, spacing 1/nx.
pub(super) fn lattice(nx: usize, ny: usize, nz: usize) -> (InitialConditions, f64) {
    let dx = 1.0 / nx as f64;
    let size = [1.0, ny as f64 * dx, nz as f64 * dx];
    // Cell centres, x fastest (the engine's tests build their own: scenes sit above it).
    let centre = |i: usize| (i as f64 + 0.5) * dx;
    let mut x: Vec<[f64; 3]> = (0..nz)
        .flat_map(|k| {
            (0..ny).flat_map(move |j| (0..nx).map(move |i| [centre(i), centre(j), centre(k)]))
        })
        .collect();
    // In the engine's memory order, so that its states line up with `x` index by index.
    let mut sort = Permutation::default();
    sort.morton(&x);
    sort.apply(&mut x);
    let n = x.len();
    let m = size[0] * size[1] * size[2] / n as f64;
    let p = ParticleState {
        id: (0..n as u64).collect(),
        v: vec![[0.0; 3]; n],
        m: vec![m; n],
        // Start away from the answer, so the solver has work to do.
        h: vec![1.3 * HFACT * dx; n],
        u: vec![1.0; n],
        fixed: vec![false; n],
        x,
        ..Default::default()
    };
    let domain = Domain {
        lo: [0.0; 3],
        hi: size,
        periodic: [true; 3],
    };
    (
        InitialConditions {
            dim: 3,
            domain,
            particles: p,
        },
        m,
    )
}

pub(super) fn config(switch: &str) -> crate::spec::RunConfig {
    let spec = serde_json::json!({
        "scene": "sod", "dim": 3, "hfact": HFACT, "h_tolerance": 1e-8,
        "viscosity": {"switch": switch}, "conductivity": {"alpha_u": 0.0}
    });
    RunSpec::from_value(spec)
        .unwrap()
        .resolve(&Limits::default())
        .unwrap()
}

fn engine(ic: InitialConditions, switch: &str) -> Engine<3, M4, false> {
    Engine::new(
        params(&config(switch)),
        Adiabatic { gamma: 5.0 / 3.0 }.into(),
        ic,
        0.0,
    )
    .unwrap()
}

#[test]
fn lattice_density_h_omega_and_neighbours_are_exact() {
    let (ic, m) = lattice(16, 16, 16);
    let dx = 1.0 / 16.0;
    let e = engine(ic, "none");
    let h_want = HFACT * (m / 1.0f64).cbrt();
    let d = e.density_states()[100];
    assert!(
        (d.h - h_want).abs() < 4e-4 * h_want,
        "h {} vs {}",
        d.h,
        h_want
    );

    // The lattice sums at the converged h, by brute force over lattice offsets.
    let reach = (M4::RADIUS * d.h / dx).ceil() as i64;
    let (mut count, mut rho, mut drho_dh) = (0u32, 0.0, 0.0);
    for i in -reach..=reach {
        for j in -reach..=reach {
            for k in -reach..=reach {
                let r = dx * ((i * i + j * j + k * k) as f64).sqrt();
                if r < M4::RADIUS * d.h {
                    if r > 0.0 {
                        count += 1;
                    }
                    let t = super::density::kernel_terms::<3, M4>(r, d.h);
                    rho += m * t.w;
                    drho_dh += m * t.dw_dh;
                }
            }
        }
    }
    let omega = 1.0 + d.h / (3.0 * rho) * drho_dh;
    for s in e.density_states() {
        assert_eq!(s.n_neigh, count);
        assert!((s.rho - rho).abs() < 1e-12 * rho);
        assert!(
            (s.omega - omega).abs() < 1e-5,
            "omega {} vs {}",
            s.omega,
            omega
        );
    }
}

/// A thin periodic slab along x, where the fields vary: 128 particles a wavelength.
fn slab() -> InitialConditions {
    lattice(128, 8, 8).0
}

#[test]
fn div_and_curl_of_a_sine_field_match_the_analytic_values() {
    let mut ic = slab();
    let k = 2.0 * PI;
    for (x, v) in ic.particles.x.iter().zip(ic.particles.v.iter_mut()) {
        // div v = k A cos(kx) from v_x; curl_z v = k A cos(kx) from v_y.
        *v = [0.01 * (k * x[0]).sin(), 0.01 * (k * x[0]).sin(), 0.0];
    }
    let xs = ic.particles.x.clone();
    let e = engine(ic, "none");
    let amp = 0.01 * k;
    for (x, d) in xs.iter().zip(e.density_states()) {
        let want = amp * (k * x[0]).cos();
        assert!(
            (d.div_v - want).abs() < 1e-3 * amp,
            "div {} vs {want}",
            d.div_v
        );
        assert!(
            (d.curl_v[2] - want).abs() < 1e-3 * amp,
            "curl {} vs {want}",
            d.curl_v[2]
        );
        assert!(d.curl_v[0].abs() < 1e-12 && d.curl_v[1].abs() < 1e-12);
    }
}

#[test]
fn pressure_force_and_work_of_sine_fields_match_the_analytic_values() {
    let mut ic = slab();
    let k = 2.0 * PI;
    let (amp_p, amp_v) = (0.01, 0.01);
    let gamma = 5.0 / 3.0;
    for i in 0..ic.particles.len() {
        let x = ic.particles.x[i][0];
        // rho = 1 on the lattice, so P = (gamma - 1) u: P = 1 + A sin(kx).
        ic.particles.u[i] = (1.0 + amp_p * (k * x).sin()) / (gamma - 1.0);
        ic.particles.v[i] = [amp_v * (k * x).sin(), 0.0, 0.0];
    }
    let xs = ic.particles.x.clone();
    let e = engine(ic, "none");
    let s = e.state();
    for i in 0..s.len() {
        let x = xs[i][0];
        // dv/dt = -grad P / rho; du/dt = -(P / rho) div v.
        let a_want = -amp_p * k * (k * x).cos();
        let p = 1.0 + amp_p * (k * x).sin();
        let du_want = -p * amp_v * k * (k * x).cos();
        assert!(
            (s.a[i][0] - a_want).abs() < 1e-3 * amp_p * k,
            "a {} vs {a_want}",
            s.a[i][0]
        );
        assert!(s.a[i][1].abs() < 1e-12 && s.a[i][2].abs() < 1e-12);
        // With global steps the P dV work is taken along the adiabat, -(P / rho) div v
        // from the density pass, and the force pass's own sum of it is subtracted from
        // the rate u is kicked with: the two agree to round-off, leaving no heating.
        let du_adiabatic = -s.pressure[i] / s.rho[i] * s.div_v[i];
        assert!(
            (du_adiabatic - du_want).abs() < 1e-3 * amp_v * k,
            "du {du_adiabatic} vs {du_want}"
        );
        assert!(
            s.du_dt[i].abs() < 1e-12 * amp_v * k,
            "non-adiabatic du/dt {} without dissipation",
            s.du_dt[i]
        );
    }
}

#[test]
fn a_lattice_in_uniform_motion_feels_no_force() {
    let (mut ic, _) = lattice(12, 12, 12);
    ic.particles
        .v
        .iter_mut()
        .for_each(|v| *v = [0.3, -0.2, 0.1]);
    let e = engine(ic, "constant");
    let s = e.state();
    let scale = 1.0 / (1.0 / 12.0); // P / (rho h): the size of one pair term
    for i in 0..s.len() {
        assert_eq!(s.du_dt[i], 0.0, "particle {i} heats in uniform motion");
        for k in 0..3 {
            assert!(s.a[i][k].abs() < 1e-13 * scale, "a = {:?}", s.a[i]);
        }
    }
}

#[test]
fn viscosity_heats_and_conserves_energy() {
    let (mut ic, _) = lattice(12, 12, 12);
    let mut rng = crate::rng::Lcg(3);
    for v in ic.particles.v.iter_mut() {
        *v = std::array::from_fn(|_| rng.next_f64() - 0.5);
    }
    // u = 0: no pressure, so all of du/dt is viscous heating.
    ic.particles.u.iter_mut().for_each(|u| *u = 0.0);
    let e = engine(ic, "constant");
    let s = e.state();
    let (mut total, mut scale) = (0.0, 0.0);
    for i in 0..s.len() {
        assert!(s.du_dt[i] >= 0.0, "particle {i} cools: {}", s.du_dt[i]);
        let work = s.m[i] * vec::dot(&s.v[i], &s.a[i]);
        total += work + s.m[i] * s.du_dt[i];
        scale += work.abs() + (s.m[i] * s.du_dt[i]).abs();
    }
    assert!(
        total.abs() < 5e-12 * scale,
        "energy changes at {:e} of {scale:e}",
        total
    );
    assert!(Adiabatic { gamma: 1.4 }.pressure(1.0, 0.0) == 0.0);
}

/// A random permutation of `n` rows.
pub(super) fn shuffle(n: usize, seed: u64) -> Permutation {
    let mut rng = crate::rng::Lcg(seed);
    let mut order: Vec<u32> = (0..n as u32).collect();
    for i in (1..n).rev() {
        let j = ((rng.next_f64() * (i + 1) as f64) as usize).min(i);
        order.swap(i, j);
    }
    Permutation::from_order(order)
}

/// The ids in the Morton order of the positions of `s`.
pub(super) fn morton_ids(s: &ParticleState) -> Vec<u64> {
    let mut sort = Permutation::default();
    sort.morton(&s.x);
    let mut ids = s.id.clone();
    sort.apply(&mut ids);
    ids
}

/// Particles handed over in any order are sorted along the Morton curve at the start,
/// and again every `REORDER_EVERY` steps, with every field carried along: a run resumed
/// from a shuffled copy of its state just before a sort gives the same bits as the run
/// itself (a field left behind by the sort would land on other particles in one of the
/// two, which were shuffled differently).
#[test]
fn particles_are_sorted_at_the_start_and_on_cadence_carrying_every_field() {
    let (mut ic, _) = lattice(16, 8, 8);
    let mut rng = crate::rng::Lcg(11);
    for v in ic.particles.v.iter_mut() {
        *v = std::array::from_fn(|_| 0.3 * (rng.next_f64() - 0.5));
    }
    let n = ic.particles.len();
    let mut shuffled = ic.clone();
    shuffled.particles.permute(&shuffle(n, 5));
    let mut a = engine(ic.clone(), "cullen_dehnen");
    let b = engine(shuffled, "cullen_dehnen");
    assert_eq!(b.state().id, a.state().id);
    assert_eq!(morton_ids(&b.state()), b.state().id);
    for _ in 0..super::order::REORDER_EVERY {
        a.step(f64::INFINITY).unwrap();
    }
    // The particles have moved out of the order they started in.
    let mut before = a.state();
    let want = morton_ids(&before);
    assert_ne!(want, before.id);
    before.permute(&shuffle(n, 9));
    let resumed = InitialConditions {
        particles: before,
        ..ic
    };
    let p = params(&config("cullen_dehnen"));
    let eos = Adiabatic { gamma: 5.0 / 3.0 }.into();
    let mut b = Engine::<3, M4, false>::restore(p, eos, resumed, a.clock()).unwrap();
    for _ in 0..2 {
        a.step(f64::INFINITY).unwrap();
        b.step(f64::INFINITY).unwrap();
    }
    let (sa, sb) = (a.state(), b.state());
    assert_eq!(sa.id[..], want[..]);
    assert_eq!(sa, sb);
    assert_eq!(a.clock(), b.clock());
}

/// Runs a shuffled copy of `ic` for `steps` steps towards `t_target`, sorted in memory
/// on the engine's cadence and never sorted: the particles, matched by id, agree to
/// round-off (the sums over neighbours are taken in another order). A field that the
/// sort left behind would put one particle's value on another.
pub(super) fn sorting_changes_only_round_off<const MHD: bool>(
    mut p: Params,
    ic: &InitialConditions,
    t_target: f64,
    steps: u64,
) {
    let n = ic.particles.len();
    let mut shuffled = ic.clone();
    shuffled.particles.permute(&shuffle(n, 5));
    let mut run = |sort_every| {
        p.sort_every = sort_every;
        let eos = Adiabatic { gamma: 5.0 / 3.0 }.into();
        let mut e = Engine::<3, M4, MHD>::new(p, eos, shuffled.clone(), 0.0).unwrap();
        for _ in 0..steps {
            e.step(t_target).unwrap();
        }
        (e.state(), e.clock())
    };
    let (sorted, clock) = run(super::order::REORDER_EVERY);
    let (unsorted, clock_unsorted) = run(0);
    assert_eq!(clock.step, steps);
    assert!((clock.t / clock_unsorted.t - 1.0).abs() < 1e-12);
    assert_ne!(sorted.id, unsorted.id);
    let mut row = vec![0; n];
    for (r, &id) in unsorted.id.iter().enumerate() {
        row[id as usize] = r;
    }
    let close = |a: f64, b: f64| (a - b).abs() <= 1e-10 * a.abs().max(1.0);
    for (i, &id) in sorted.id.iter().enumerate() {
        let j = row[id as usize];
        for k in 0..3 {
            assert!(close(sorted.x[i][k], unsorted.x[j][k]), "x of id {id}");
            assert!(close(sorted.v[i][k], unsorted.v[j][k]), "v of id {id}");
            if MHD {
                assert!(close(sorted.b[i][k], unsorted.b[j][k]), "B of id {id}");
            }
        }
        assert!(close(sorted.u[i], unsorted.u[j]), "u of id {id}");
        assert!(close(sorted.rho[i], unsorted.rho[j]), "rho of id {id}");
        assert!(
            close(sorted.alpha[i], unsorted.alpha[j]),
            "alpha of id {id}"
        );
    }
}

/// Random velocities, so that the flow reorders the particles and the viscosity switch
/// varies from particle to particle, and a hot half (u 30x higher: a shock tube), so
/// that block steps fall into several bins.
pub(super) fn stirred() -> InitialConditions {
    let (mut ic, _) = lattice(16, 8, 8);
    let mut rng = crate::rng::Lcg(11);
    let p = &mut ic.particles;
    for ((v, u), x) in p.v.iter_mut().zip(p.u.iter_mut()).zip(&p.x) {
        *v = std::array::from_fn(|_| 0.3 * (rng.next_f64() - 0.5));
        if x[0] < 0.5 {
            *u = 30.0;
        }
    }
    ic
}

#[test]
fn sorting_in_memory_changes_only_round_off_with_global_and_block_steps() {
    let mut p = params(&config("cullen_dehnen"));
    let steps = super::order::REORDER_EVERY + 8;
    sorting_changes_only_round_off::<false>(p, &stirred(), f64::INFINITY, steps);
    // Several bins within one block: a particle's step boundaries (start, end) must
    // move with it, or it is updated at another's times.
    p.block = true;
    sorting_changes_only_round_off::<false>(p, &stirred(), 10.0, steps);
}
