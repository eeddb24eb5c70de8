//! Operator tests of the MHD terms on periodic lattices: uniform states, analytic sine
//! fields, conservation by the pair terms, and the cleaning's energy guarantee.

use std::f64::consts::PI;

use super::eos::Adiabatic;
use super::forces::mhd::MhdParams;
use super::kernel::M4;
use super::sim::{Engine, Params, Simulation};
use super::state::{InitialConditions, ParticleState};
use super::tests::{config, lattice, sorting_changes_only_round_off, stirred, HFACT};
use super::vec;
use crate::rng::Lcg;
use crate::spec::Resistivity;

type Mhd3 = Engine<3, M4, true>;

const GAMMA: f64 = 5.0 / 3.0;

/// Ideal MHD unless the caller turns terms on: no Borve, no cleaning, no resistivity.
fn ideal() -> Params {
    let mut p = super::params(&config("none"));
    p.mhd = MhdParams {
        borve: 0.0,
        cleaning: 0.0,
        sigma: 1.0,
        overcleaning: 1.0,
        shear_speed: 0.0,
        fast_speed: 0.0,
    };
    p.resistivity = Resistivity::None;
    p
}

fn engine(p: Params, ic: InitialConditions) -> Mhd3 {
    Engine::new(p, Adiabatic { gamma: GAMMA }.into(), ic, 0.0).expect("engine")
}

/// Sets B (and zero psi) on initial conditions.
fn with_field(mut ic: InitialConditions, b: impl Fn(&[f64; 3]) -> [f64; 3]) -> InitialConditions {
    let p = &mut ic.particles;
    p.b = p.x.iter().map(&b).collect();
    p.psi = vec![0.0; p.len()];
    ic
}

#[test]
fn a_uniform_field_in_uniform_motion_feels_no_force_and_does_not_change() {
    let (mut ic, _) = lattice(12, 12, 12);
    ic.particles
        .v
        .iter_mut()
        .for_each(|v| *v = [0.3, -0.2, 0.1]);
    let ic = with_field(ic, |_| [0.3, -0.2, 0.5]);
    let mut p = ideal();
    p.mhd.borve = 1.0;
    p.mhd.cleaning = 1.0;
    p.mhd.shear_speed = 1.0;
    p.resistivity = Resistivity::Shear;
    let s = engine(p, ic).state();
    // One pair term is of size B^2 / (rho h) ~ 12.
    for i in 0..s.len() {
        for k in 0..3 {
            assert!(s.a[i][k].abs() < 1e-12, "a = {:?}", s.a[i]);
            assert!(s.db_dt[i][k].abs() < 1e-12, "dB/dt = {:?}", s.db_dt[i]);
        }
        assert!(s.div_b[i].abs() < 1e-12);
        assert!(s.du_dt[i].abs() < 1e-12);
    }
}

/// The slab of `tests`: 128 particles a wavelength along x.
fn slab() -> InitialConditions {
    lattice(128, 8, 8).0
}

#[test]
fn induction_and_lorentz_force_of_sine_fields_match_the_analytic_values() {
    let k = 2.0 * PI;
    let (b0, c, amp) = (1.0, 0.5, 0.01);
    let mut ic = slab();
    for (x, v) in ic.particles.x.iter().zip(ic.particles.v.iter_mut()) {
        *v = [0.0, amp * (k * x[0]).sin(), 0.0];
    }
    // B = (B0, 0, C + A sin kx): the tension of B_x on v_y is absent (dB_y/dx = 0),
    // the magnetic pressure of B_z pushes along x.
    let ic = with_field(ic, |x| [b0, 0.0, c + amp * (k * x[0]).sin()]);
    let xs = ic.particles.x.clone();
    let s = engine(ideal(), ic).state();
    for i in 0..s.len() {
        let (sin, cos) = (k * xs[i][0]).sin_cos();
        // dB_y/dt = B_x dv_y/dx; dB_z/dt = 0 (v_x = 0, v_z = 0).
        let db_want = b0 * amp * k * cos;
        // rho a_x = -d(B_z^2/2)/dx (magnetic pressure); rho a_z = B_x dB_z/dx (tension).
        let ax_want = -(c + amp * sin) * amp * k * cos;
        let az_want = b0 * amp * k * cos;
        // The field terms' smoothing error at 128 particles a wavelength is ~1.3e-3 of
        // their amplitude (the pressure force's, in `tests`, is below 1e-3).
        let tol = 2e-3 * amp * k;
        assert!(
            (s.db_dt[i][1] - db_want).abs() < tol,
            "dBy/dt {} vs {db_want}",
            s.db_dt[i][1]
        );
        assert!(s.db_dt[i][2].abs() < tol, "dBz/dt {}", s.db_dt[i][2]);
        assert!(
            (s.a[i][0] - ax_want).abs() < tol,
            "a_x {} vs {ax_want}",
            s.a[i][0]
        );
        assert!(
            (s.a[i][2] - az_want).abs() < tol,
            "a_z {} vs {az_want}",
            s.a[i][2]
        );
        assert!(s.div_b[i].abs() < 1e-10, "div B {}", s.div_b[i]);
    }
}

fn random_field_box(seed: u64) -> InitialConditions {
    let (mut ic, _) = lattice(10, 10, 10);
    let mut rng = Lcg(seed);
    for v in ic.particles.v.iter_mut() {
        *v = std::array::from_fn(|_| rng.next_f64() - 0.5);
    }
    let b: Vec<[f64; 3]> = (0..ic.particles.len())
        .map(|_| std::array::from_fn(|_| rng.next_f64() - 0.5))
        .collect();
    with_field(ic, |_| [0.0; 3]).tap_b(b)
}

trait TapB {
    fn tap_b(self, b: Vec<[f64; 3]>) -> Self;
}

impl TapB for InitialConditions {
    fn tap_b(mut self, b: Vec<[f64; 3]>) -> Self {
        self.particles.b = b;
        self
    }
}

fn total_force(s: &ParticleState) -> ([f64; 3], f64) {
    let (mut f, mut scale) = ([0.0; 3], 0.0);
    for i in 0..s.len() {
        for k in 0..3 {
            f[k] += s.m[i] * s.a[i][k];
            scale += (s.m[i] * s.a[i][k]).abs();
        }
    }
    (f, scale)
}

#[test]
fn the_magnetic_force_conserves_momentum_without_the_borve_term_and_not_with_it() {
    let (f, scale) = total_force(&engine(ideal(), random_field_box(5)).state());
    assert!(
        f.iter().all(|c| c.abs() < 1e-13 * scale),
        "net force {f:?} of {scale:e}"
    );
    let mut p = ideal();
    p.mhd.borve = 1.0;
    let (f, scale) = total_force(&engine(p, random_field_box(5)).state());
    assert!(
        f.iter().any(|c| c.abs() > 1e-6 * scale),
        "the Borve term should exert a net force on a field with div B != 0: {f:?}"
    );
}

#[test]
fn resistivity_heats_exactly_what_it_takes_from_the_field() {
    // v = 0: no induction and no viscosity; the `switch` speed (the fast speed) is > 0.
    let mut ic = random_field_box(9);
    ic.particles.v.iter_mut().for_each(|v| *v = [0.0; 3]);
    let mut p = ideal();
    p.mhd.fast_speed = 1.0;
    p.resistivity = Resistivity::Switch;
    let s = engine(p, ic).state();
    let (mut total, mut scale) = (0.0f64, 0.0f64);
    for i in 0..s.len() {
        assert!(s.du_dt[i] >= 0.0, "particle {i} cools: {}", s.du_dt[i]);
        let field = s.m[i] * vec::dot(&s.b[i], &s.db_dt[i]) / s.rho[i];
        total += field + s.m[i] * s.du_dt[i];
        scale += field.abs();
    }
    assert!(scale > 0.0);
    assert!(
        total.abs() < 1e-12 * scale,
        "energy changes at {total:e} of {scale:e}"
    );
}

/// sum m (B^2 + (psi/c_h)^2) / (2 rho): what cleaning may only remove.
fn field_energies(s: &ParticleState) -> (f64, f64) {
    let (mut e_b, mut e_psi) = (0.0, 0.0);
    for i in 0..s.len() {
        e_b += 0.5 * s.m[i] * vec::norm2(&s.b[i]) / s.rho[i];
        e_psi += 0.5 * s.m[i] * s.psi[i] * s.psi[i] / s.rho[i];
    }
    (e_b, e_psi)
}

#[test]
fn cleaning_alone_never_increases_the_magnetic_energy() {
    // A static lattice with a divergent blob in B_x (after Tricco & Price 2012 sec. 4.1)
    // and a uniform B_z; only the cleaning terms act (v = 0, no resistivity), integrated
    // here with the particles held in place: each step rebuilds the engine from the
    // updated B, psi/c_h. The guarantee is one of the equations: at every state
    // d/dt sum m (B^2 + (psi/c_h)^2)/(2 rho) <= 0, the damping being the only change.
    // The same holds with over-cleaning (c_h = 3 v_fast); with v = 0 the cleaning then
    // depends on time only through c_h t, so steps of 0.1 h / c_h reach the same div B.
    let (divb1, divb3) = (
        cleaning_removes_field_energy_only(1.0),
        cleaning_removes_field_energy_only(3.0),
    );
    assert!(
        (divb1 - divb3).abs() < 1e-9 * divb1,
        "max |div B| {divb1:e} with c_h = v_fast, {divb3:e} with 3 v_fast"
    );
}

/// Steps the cleaning alone, checking the energy at every step; the final max |div B|.
fn cleaning_removes_field_energy_only(overcleaning: f64) -> f64 {
    let (ic, _) = lattice(24, 24, 6);
    let r0 = 1.0 / 8.0;
    let mut ic = with_field(ic, |x| {
        let r2 = ((x[0] - 0.5).powi(2) + (x[1] - 0.5).powi(2)) / (r0 * r0);
        let bx = if r2 < 1.0 {
            (r2 * r2 - 2.0 * r2 + 1.0) / (4.0 * PI).sqrt()
        } else {
            0.0
        };
        [bx, 0.0, 1.0 / (4.0 * PI).sqrt()]
    });
    let mut p = ideal();
    p.mhd.cleaning = 1.0;
    p.mhd.overcleaning = overcleaning;
    let h = HFACT / 24.0;
    let mut s = engine(p, ic.clone()).state();
    let (e_b0, _) = field_energies(&s);
    let divb0 = s.div_b.iter().map(|d| d.abs()).fold(0.0, f64::max);
    for step in 0..60 {
        let (mut rate, mut scale) = (0.0, 0.0);
        for i in 0..s.len() {
            let w = s.m[i] / s.rho[i];
            let field = w * vec::dot(&s.b[i], &s.db_dt[i]);
            let psi = w * s.psi[i] * s.dpsi_dt[i];
            rate += field + psi;
            scale += field.abs() + psi.abs();
        }
        assert!(
            rate <= 1e-12 * scale,
            "c_h / v_fast = {overcleaning}, step {step}: the field energy rises at {rate:e}"
        );
        let (e_b, _) = field_energies(&s);
        assert!(
            e_b <= e_b0 * (1.0 + 1e-3),
            "c_h / v_fast = {overcleaning}, step {step}: magnetic energy {e_b} above {e_b0}"
        );
        let c_h = (0..s.len())
            .map(|i| (GAMMA * s.pressure[i] / s.rho[i] + vec::norm2(&s.b[i]) / s.rho[i]).sqrt())
            .fold(0.0, f64::max)
            * overcleaning;
        let dt = 0.1 * h / c_h;
        // Semi-implicit Euler: B with the old psi, then psi with the new B.
        for i in 0..s.len() {
            s.b[i] = vec::axpy(&s.b[i], dt, &s.db_dt[i]);
        }
        ic.particles.b = s.b.clone();
        ic.particles.psi = s.psi.clone();
        let mid = engine(p, ic.clone()).state();
        for i in 0..s.len() {
            s.psi[i] += dt * mid.dpsi_dt[i];
        }
        ic.particles.psi = s.psi.clone();
        s = engine(p, ic.clone()).state();
    }
    let (e_b, e_psi) = field_energies(&s);
    assert!(
        e_b + e_psi < e_b0,
        "no energy was removed: {e_b0} -> {}",
        e_b + e_psi
    );
    let divb = s.div_b.iter().map(|d| d.abs()).fold(0.0, f64::max);
    assert!(divb < 0.2 * divb0, "max |div B| {divb0:e} -> {divb:e}");
    divb
}

#[test]
fn over_cleaning_shortens_the_timestep_by_its_factor() {
    // At rest in a uniform field every signal speed is the fast speed, so the Courant
    // step is C h / v_fast; with c_h = 3 v_fast the psi waves set it, 3x shorter.
    let ic = with_field(lattice(12, 12, 12).0, |_| [0.3, 0.0, 0.4]);
    let dt = |overcleaning: f64| {
        let mut p = ideal();
        p.mhd.cleaning = 1.0;
        p.mhd.overcleaning = overcleaning;
        engine(p, ic.clone()).clock().dt_next
    };
    let (dt1, dt3) = (dt(1.0), dt(3.0));
    assert!(dt1.is_finite() && dt1 > 0.0, "{dt1}");
    assert!((dt1 / dt3 - 3.0).abs() < 1e-12, "{dt1} / {dt3}");
}

#[test]
fn an_mhd_run_steps_and_conserves_energy_without_dissipation() {
    // A small-amplitude sine field in a periodic box, stepped: the ideal terms
    // conserve total energy to the time integration error.
    let k = 2.0 * PI;
    let (mut ic, _) = lattice(32, 8, 8);
    for (x, v) in ic.particles.x.iter().zip(ic.particles.v.iter_mut()) {
        *v = [0.0, 0.05 * (k * x[0]).sin(), 0.0];
    }
    let ic = with_field(ic, |_| [1.0, 0.0, 0.0]);
    let mut e = engine(ideal(), ic);
    let t0 = e.totals();
    for _ in 0..50 {
        e.step(1.0).expect("step");
    }
    let t1 = e.totals();
    let (e0, e1) = (
        t0.e_kin + t0.e_int + t0.e_mag,
        t1.e_kin + t1.e_int + t1.e_mag,
    );
    assert!(
        t1.e_mag > t0.e_mag,
        "the Alfven wave should turn kinetic into magnetic energy"
    );
    assert!(((e1 - e0) / e0).abs() < 1e-6, "energy {e0} -> {e1}");
    for k in 0..3 {
        assert!(t1.momentum[k].abs() < 1e-13, "momentum {:?}", t1.momentum);
    }
}

#[test]
fn sorting_in_memory_carries_the_magnetic_fields_along() {
    let k = 2.0 * PI;
    let ic = with_field(stirred(), |x| [0.5, 0.2 * (k * x[0]).sin(), 0.3]);
    let mut p = ideal();
    p.mhd.borve = 1.0;
    p.mhd.cleaning = 1.0;
    p.mhd.shear_speed = 1.0;
    p.resistivity = Resistivity::Shear;
    let steps = super::order::REORDER_EVERY + 8;
    sorting_changes_only_round_off::<true>(p, &ic, f64::INFINITY, steps);
}
