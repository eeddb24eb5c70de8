//! `evrard`: the adiabatic collapse of a cold self-gravitating gas sphere (Evrard 1988),
//! 3D, open; the reference is a converged run of the project's own 1D spherical
//! Lagrangian solver (`reference::collapse`).
//!
//! G = M = R = 1: rho = M / (2 pi R^2 r) within R (the mass within r is M r^2 / R^2),
//! u = 0.05 G M / R, gamma 5/3, at rest. Particles: the cubic lattice of `resolution`
//! points across the diameter, cut to the ball and stretched radially to that mass
//! profile (`sphere`). The sphere falls, a shock bounces off its centre near t = 0.8
//! and moves out, and the kinetic energy peaks at about t = 1.
//!
//! Errors, about the centre of mass, against the reference at the same time (particles
//! beyond the reference's outer shell compared with that shell): `density_log_l1` =
//! mean_i |log10(rho_i / rho_ref(r_i))|, `velocity_l1` = mean_i |v_r,i - v_ref(r_i)|,
//! `entropy_log_l1` = mean_i |log10(A_i / A_ref(r_i))| with A = P / rho^gamma.

use std::collections::BTreeMap;
use std::f64::consts::PI;
use std::sync::{Arc, Mutex};

use super::reference::collapse::{self, Profile};
use super::{sphere, Scene};
use crate::engine::state::{InitialConditions, ParticleState};
use crate::spec::{Eos, RunConfig, SceneDefaults, SpecError, Viscosity, ViscositySwitch};

pub struct Evrard;

const RADIUS: f64 = 1.0;
const MASS: f64 = 1.0;
const U0: f64 = 0.05;
const GAMMA: f64 = 5.0 / 3.0;
/// Shells of the reference: converged to below a per cent at t = 0.8 (its test).
pub const REFERENCE_SHELLS: usize = 2000;

/// rho(r) = M / (2 pi R^2 r).
fn density(r: f64) -> f64 {
    MASS / (2.0 * PI * RADIUS * RADIUS * r.max(1e-300))
}

/// The reference's profiles at time t, kept for the last time asked.
fn reference(t: f64) -> Arc<Profile> {
    static LAST: Mutex<Option<(u64, Arc<Profile>)>> = Mutex::new(None);
    let mut last = LAST.lock().unwrap_or_else(|e| e.into_inner());
    if let Some((bits, p)) = last.as_ref() {
        if *bits == t.to_bits() {
            return p.clone();
        }
    }
    let p = Arc::new(collapse::evrard(REFERENCE_SHELLS, t).0);
    *last = Some((t.to_bits(), p.clone()));
    p
}

impl Scene for Evrard {
    fn name(&self) -> &'static str {
        "evrard"
    }
    fn description(&self) -> &'static str {
        "Evrard's adiabatic collapse of a cold, self-gravitating gas sphere"
    }
    fn dims(&self) -> &'static [u8] {
        &[3]
    }
    fn gravity(&self) -> bool {
        true
    }
    fn defaults(&self, _dim: u8) -> SceneDefaults {
        SceneDefaults {
            resolution: 20,
            t_end: 0.8,
            eos: Eos::Adiabatic { gamma: GAMMA },
            viscosity: Viscosity::with_switch(ViscositySwitch::CullenDehnen),
            alpha_u: 1.0,
            snapshot_interval: 0.1,
        }
    }
    fn reference(&self) -> &'static str {
        "a converged 1D spherical Lagrangian hydro run with self-gravity"
    }
    fn particle_count(&self, config: &RunConfig) -> u64 {
        sphere::ball_count(config.resolution as u64)
    }
    fn validate(&self, config: &RunConfig) -> Result<(), SpecError> {
        sphere::validate(
            config,
            "the collapse is adiabatic (gamma 5/3)",
            "the collapse is driven by the sphere's own gravity",
        )
    }

    fn setup(&self, config: &RunConfig) -> InitialConditions {
        let n = config.resolution as u64;
        let (x, m) = sphere::stretched_ball(n, RADIUS, MASS, |s| s * s, |s| 2.0 * s);
        let g = config.gravity.map_or(1.0, |g| g.g);
        let u = vec![U0 * g * MASS / RADIUS; x.len()];
        let h = x
            .iter()
            .map(|p| {
                let r = p.iter().map(|c| c * c).sum::<f64>().sqrt();
                config.hfact * (m / density(r.max(0.05 * RADIUS))).cbrt()
            })
            .collect();
        InitialConditions {
            dim: 3,
            domain: sphere::open_domain(RADIUS),
            particles: sphere::at_rest(x, m, u, h),
        }
    }

    fn errors(&self, config: &RunConfig, t: f64, s: &ParticleState) -> BTreeMap<String, f64> {
        let mut e = BTreeMap::new();
        let g = config.gravity.map_or(1.0, |g| g.g);
        if s.is_empty() || s.rho.len() != s.len() || g != 1.0 || super::gamma(config) != GAMMA {
            return e;
        }
        let reference = reference(t);
        let centre = sphere::centre_of_mass(s);
        let (mut d, mut v, mut a) = (0.0, 0.0, 0.0);
        for (i, (r, vr)) in sphere::radial(s, &centre).into_iter().enumerate() {
            let (rho, v_ref, a_ref) = reference.at(r);
            d += (s.rho[i] / rho).log10().abs();
            v += (vr - v_ref).abs();
            let entropy = s.pressure[i] / s.rho[i].powf(GAMMA);
            a += (entropy / a_ref).log10().abs();
        }
        let n = s.len() as f64;
        e.insert("density_log_l1".to_string(), d / n);
        e.insert("velocity_l1".to_string(), v / n);
        e.insert("entropy_log_l1".to_string(), a / n);
        e
    }
}
