//! `polytrope`: a self-gravitating n = 1 polytrope in equilibrium (3D, open), the
//! reference its analytic Lane-Emden profile; the test is that it holds.
//!
//! G = M = R = 1 (`gravity.G` scales the pressure with it): rho = rho_c sin(xi) / xi with
//! xi = pi r / R, rho_c = pi M / (4 R^3), and P = K rho^2, K = 2 G R^2 / pi (gamma = 2),
//! the solution of the Lane-Emden equation of index 1 (Chandrasekhar 1939, ch. IV). The
//! mass within r is M (sin xi - xi cos xi) / pi. Particles: the cubic lattice of
//! `resolution` points across the diameter, cut to the ball and stretched radially to
//! that mass profile (`sphere`); u = K rho(r) at each one's radius, at rest. There is no
//! relaxation phase: the SPH density of the stretched lattice differs from the
//! analytic one within a smoothing length or two of the surface, where the sphere
//! settles in its first sound-crossing times, damped by the viscosity switch.
//!
//! The sound speed is c_s = sqrt(2 K rho), 1 at the centre for G = M = R = 1, and the
//! sound-crossing time t_sc = int_0^R dr / c_s = 1.87 R^(3/2) / sqrt(G M); t_end is ten
//! of them.
//!
//! Errors, about the centre of mass x_c: `density_l1` = mean_i |rho_i - rho(|x_i - x_c|)|
//! / rho_c, and `centre_of_mass` = |x_c| / R (the set-up's is zero).

use std::collections::BTreeMap;
use std::f64::consts::PI;

use super::{sphere, Scene};
use crate::engine::state::{InitialConditions, ParticleState};
use crate::spec::{Eos, RunConfig, SceneDefaults, SpecError, Viscosity, ViscositySwitch};

pub struct Polytrope;

const RADIUS: f64 = 1.0;
const MASS: f64 = 1.0;
const GAMMA: f64 = 2.0;

/// rho_c = pi M / (4 R^3).
pub fn central_density() -> f64 {
    PI * MASS / (4.0 * RADIUS.powi(3))
}

/// rho(r) (zero beyond R).
pub fn density(r: f64) -> f64 {
    if r >= RADIUS {
        return 0.0;
    }
    let xi = PI * r / RADIUS;
    central_density() * if xi > 0.0 { xi.sin() / xi } else { 1.0 }
}

/// The mass fraction within r / R = s: (sin xi - xi cos xi) / pi, xi = pi s.
fn mass_fraction(s: f64) -> f64 {
    let xi = PI * s;
    (xi.sin() - xi * xi.cos()) / PI
}

/// K = 2 G R^2 / pi.
pub fn polytropic_constant(g: f64) -> f64 {
    2.0 * g * RADIUS * RADIUS / PI
}

/// int_0^R dr / c_s for G = 1, by Simpson after r = R (1 - s^2), which takes the
/// integrable 1/sqrt(R - r) away.
pub fn sound_crossing_time() -> f64 {
    let k = polytropic_constant(1.0);
    let integrand = |s: f64| {
        let r = RADIUS * (1.0 - s * s);
        let cs = (2.0 * k * density(r.min(RADIUS * (1.0 - 1e-300)))).sqrt();
        if s == 0.0 {
            // r -> R: rho ~ rho_c (1 - r/R), so 2 s R / c_s -> 2 R / sqrt(2 K rho_c / R).
            2.0 * RADIUS / (2.0 * k * central_density() / RADIUS).sqrt()
        } else {
            2.0 * s * RADIUS / cs
        }
    };
    let n = 2000;
    let ds = 1.0 / n as f64;
    let mut sum = integrand(0.0) + integrand(1.0);
    for i in 1..n {
        sum += if i % 2 == 1 { 4.0 } else { 2.0 } * integrand(i as f64 * ds);
    }
    sum * ds / 3.0
}

fn g_of(config: &RunConfig) -> f64 {
    config.gravity.map_or(1.0, |g| g.g)
}

impl Scene for Polytrope {
    fn name(&self) -> &'static str {
        "polytrope"
    }
    fn description(&self) -> &'static str {
        "a self-gravitating n = 1 polytrope (Lane-Emden) holding its equilibrium"
    }
    fn dims(&self) -> &'static [u8] {
        &[3]
    }
    fn gravity(&self) -> bool {
        true
    }
    fn defaults(&self, _dim: u8) -> SceneDefaults {
        SceneDefaults {
            resolution: 24,
            t_end: 10.0 * sound_crossing_time(),
            eos: Eos::Adiabatic { gamma: GAMMA },
            viscosity: Viscosity::with_switch(ViscositySwitch::CullenDehnen),
            alpha_u: 0.0,
            snapshot_interval: sound_crossing_time(),
        }
    }
    fn reference(&self) -> &'static str {
        "the analytic n = 1 Lane-Emden density profile, held"
    }
    fn particle_count(&self, config: &RunConfig) -> u64 {
        sphere::ball_count(config.resolution as u64)
    }
    fn validate(&self, config: &RunConfig) -> Result<(), SpecError> {
        sphere::validate(
            config,
            "the polytrope's pressure is K rho^2 (gamma 2)",
            "the polytrope is held together by its own gravity",
        )
    }

    fn setup(&self, config: &RunConfig) -> InitialConditions {
        let n = config.resolution as u64;
        let shape = |s: f64| 4.0 * PI * s * s * density(s * RADIUS) * RADIUS.powi(3) / MASS;
        let (x, m) = sphere::stretched_ball(n, RADIUS, MASS, mass_fraction, shape);
        let k = polytropic_constant(g_of(config));
        let gamma = super::gamma(config);
        let floor = 0.05 * central_density();
        let radius = |p: &[f64; 3]| p.iter().map(|c| c * c).sum::<f64>().sqrt();
        let u = x
            .iter()
            .map(|p| {
                k * density(radius(p)).powi(2) / ((gamma - 1.0) * density(radius(p)).max(floor))
            })
            .collect();
        let h = x
            .iter()
            .map(|p| config.hfact * (m / density(radius(p)).max(floor)).cbrt())
            .collect();
        InitialConditions {
            dim: 3,
            domain: sphere::open_domain(RADIUS),
            particles: sphere::at_rest(x, m, u, h),
        }
    }

    fn errors(&self, _config: &RunConfig, _t: f64, s: &ParticleState) -> BTreeMap<String, f64> {
        let mut e = BTreeMap::new();
        if s.is_empty() || s.rho.len() != s.len() {
            return e;
        }
        let c = sphere::centre_of_mass(s);
        let l1: f64 = sphere::radial(s, &c)
            .iter()
            .zip(&s.rho)
            .map(|((r, _), rho)| (rho - density(*r)).abs())
            .sum::<f64>()
            / (s.len() as f64 * central_density());
        e.insert("density_l1".to_string(), l1);
        let offset = c.iter().map(|x| x * x).sum::<f64>().sqrt() / RADIUS;
        e.insert("centre_of_mass".to_string(), offset);
        e
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_profile_holds_its_mass_and_the_crossing_time_its_value() {
        let mass =
            super::super::stretch::simpson(|r| 4.0 * PI * r * r * density(r), 0.0, RADIUS, 2000);
        assert!((mass - MASS).abs() < 1e-10, "{mass}");
        assert!((mass_fraction(1.0) - 1.0).abs() < 1e-15);
        let t = sound_crossing_time();
        assert!((t - 1.8745).abs() < 2e-3, "{t}");
    }

    /// Hydrostatic: dP/dr = -G M(r) rho / r^2.
    #[test]
    fn the_profile_is_in_hydrostatic_equilibrium() {
        let k = polytropic_constant(1.0);
        for i in 1..20 {
            let r = i as f64 / 20.0;
            let eps = 1e-6;
            let dp = k * (density(r + eps).powi(2) - density(r - eps).powi(2)) / (2.0 * eps);
            let pull = -MASS * mass_fraction(r) * density(r) / (r * r);
            assert!((dp - pull).abs() < 1e-7, "r = {r}: {dp} vs {pull}");
        }
    }
}
