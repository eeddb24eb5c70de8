//! `rayleigh_taylor`: a heavy fluid over a light one in a uniform field, one seeded mode
//! (the box, densities, gravity and pressure of Abel 2011 and Frontiere et al. 2017, the
//! smoothed interface of Hopkins 2015); the reference is the mode's linear growth.
//!
//! x periodic in [0, 0.5), y in [0, 1] between walls of fixed particles; g = 0.5 down
//! (the scene's `external` field), gamma 1.4. The density rises from 1 to 2 across
//! y = 1/2 as rho = 3/2 + tanh((y - 1/2) / w) / 2, w = `INTERFACE_WIDTH` (Hopkins'
//! logistic of width 0.025), and P = 2.5 - g int_{1/2}^y rho is hydrostatic. The
//! particles sit on one triangular lattice of `resolution` a row, with masses
//! rho(y) times their area.
//!
//! The seed is the atmosphere's own fastest linear mode of wavelength 0.5
//! (`reference::rt_mode`: compressible, adiabatic), A = `params.amplitude` its peak
//! vertical velocity. From a velocity with no displacement the mode's velocity grows as
//! A cosh(sigma t).
//!
//! The kernel is M6 at hfact 1.0: a lattice under pressure has an elastic stiffness of
//! the kernel's sums, proportional to P and not to the resolution, which competes with
//! buoyancy (rho g k against P k^2). Measured on this seed at resolutions 64 and 128,
//! M4 at hfact 1.2 turns the mode into an oscillation (omega ~ 4.6), M5 and M4 at hfact
//! 1.5 grow it two to five times too fast; M6 grows it at the reference rate.
//!
//! Errors: `mode_velocity`, the velocity's projection onto the mode over A; in the
//! linear phase (`LINEAR_LIMIT`) and for gamma 1.4, the reference's, also `growth_rate`
//! = acosh of it over t, `reference_growth_rate` = sigma and `growth_error` =
//! |growth_rate / sigma - 1|.

use std::collections::BTreeMap;
use std::f64::consts::PI;
use std::sync::OnceLock;

use super::reference::rt_mode::{ln_cosh, Atmosphere, Mode};
use super::{Param, Scene};
use crate::engine::state::{Domain, InitialConditions, ParticleState};
use crate::spec::{
    default_hfact, Eos, External, KernelKind, RunConfig, SceneDefaults, SpecError, Viscosity,
    ViscositySwitch,
};

pub struct RayleighTaylor;

const WIDTH: f64 = 0.5;
const HEIGHT: f64 = 1.0;
const INTERFACE: f64 = 0.5;
const RHO_LIGHT: f64 = 1.0;
const RHO_HEAVY: f64 = 2.0;
/// Width w of the tanh density profile.
const INTERFACE_WIDTH: f64 = 0.05;
const G: f64 = 0.5;
const P_INTERFACE: f64 = 2.5;
const GAMMA: f64 = 1.4;

/// The linear phase: while the seeded displacement's k A sinh(sigma t) / sigma stays
/// below this (t = 1 at the default amplitude gives 0.16).
const LINEAR_LIMIT: f64 = 0.2;

const PARAMS: &[Param] = &[Param {
    name: "amplitude",
    default: 0.01,
    doc: "peak velocity of the seeded mode",
}];

fn wavenumber() -> f64 {
    2.0 * PI / WIDTH
}

const MEAN: f64 = (RHO_HEAVY + RHO_LIGHT) / 2.0;
const JUMP: f64 = (RHO_HEAVY - RHO_LIGHT) / 2.0;

fn density(y: f64) -> f64 {
    MEAN + JUMP * ((y - INTERFACE) / INTERFACE_WIDTH).tanh()
}

fn density_slope(y: f64) -> f64 {
    JUMP / INTERFACE_WIDTH * (1.0 - ((y - INTERFACE) / INTERFACE_WIDTH).tanh().powi(2))
}

/// Hydrostatic pressure, P' = -g rho: the integral of the tanh is w ln cosh.
fn pressure(y: f64) -> f64 {
    let s = (y - INTERFACE) / INTERFACE_WIDTH;
    P_INTERFACE - G * (MEAN * (y - INTERFACE) + JUMP * INTERFACE_WIDTH * ln_cosh(s))
}

/// The atmosphere's fastest mode at the seeded wavenumber, for the scene's gamma (solved
/// once).
pub fn mode() -> &'static Mode {
    static MODE: OnceLock<Mode> = OnceLock::new();
    MODE.get_or_init(|| {
        Atmosphere {
            density: &density,
            density_slope: &density_slope,
            pressure: &pressure,
            gamma: GAMMA,
            g: G,
            k: wavenumber(),
            height: HEIGHT,
        }
        .fastest()
        .expect("heavy over light grows")
    })
}

/// Rows of fixed particles beyond each wall: two kernel supports and one more.
fn wall_rows(config: &RunConfig) -> usize {
    let support = crate::engine::kernel::radius(config.kernel) * config.hfact;
    (2.0 * support).ceil() as usize + 1
}

/// Rows of a triangular lattice are this far apart, for neighbours 1 apart.
const ROW_SPACING: f64 = 0.866_025_403_784_438_6;

/// Particles a row, fluid rows, wall rows at each end.
fn layout(config: &RunConfig) -> (usize, usize, usize) {
    let n = config.resolution as usize;
    let rows = (HEIGHT / WIDTH * n as f64 / ROW_SPACING).round() as usize;
    (n, rows, wall_rows(config))
}

impl Scene for RayleighTaylor {
    fn name(&self) -> &'static str {
        "rayleigh_taylor"
    }
    fn description(&self) -> &'static str {
        "Rayleigh-Taylor instability: heavy over light fluid in a uniform field, one mode"
    }
    fn dims(&self) -> &'static [u8] {
        &[2]
    }
    fn kernel(&self, _dim: u8) -> (KernelKind, f64) {
        (KernelKind::M6, default_hfact(KernelKind::M6))
    }
    fn defaults(&self, _dim: u8) -> SceneDefaults {
        SceneDefaults {
            resolution: 64,
            t_end: 1.0,
            eos: Eos::Adiabatic { gamma: GAMMA },
            viscosity: Viscosity::with_switch(ViscositySwitch::CullenDehnen),
            // Conductivity with the pressure-jump signal speed would carry heat down the
            // hydrostatic u gradient and undo the balance.
            alpha_u: 0.0,
            snapshot_interval: 0.25,
        }
    }
    fn params(&self) -> &'static [Param] {
        PARAMS
    }
    fn reference(&self) -> &'static str {
        "linear growth of the seeded mode, A cosh(sigma t), sigma of the profile's eigenmode"
    }
    fn external(&self) -> Option<External> {
        Some(External {
            uniform: Some([0.0, -G, 0.0]),
            point_mass: None,
        })
    }
    fn particle_count(&self, config: &RunConfig) -> u64 {
        let (n, rows, walls) = layout(config);
        (n * (rows + 2 * walls)) as u64
    }
    fn validate(&self, config: &RunConfig) -> Result<(), SpecError> {
        let a = config.param("amplitude");
        if !(a.is_finite() && a > 0.0 && a <= 0.1) {
            return Err(SpecError::invalid(
                "params.amplitude",
                "must lie in (0, 0.1]",
            ));
        }
        if config.resolution < 8 {
            return Err(SpecError::invalid("resolution", "must be at least 8"));
        }
        super::require_adiabatic(
            config,
            "the stratification is set through u; use an adiabatic eos",
        )?;
        Ok(())
    }
    fn setup(&self, config: &RunConfig) -> InitialConditions {
        let (n, rows, walls) = layout(config);
        let amplitude = config.param("amplitude");
        let gamma = super::gamma(config);
        let dx = WIDTH / n as f64;
        let dy = HEIGHT / rows as f64;
        let mut p = ParticleState::default();
        for j in 0..rows + 2 * walls {
            let y = (j as f64 - walls as f64 + 0.5) * dy;
            let shift = if j % 2 == 0 { 0.25 } else { 0.75 };
            let wall = j < walls || j >= rows + walls;
            let (rho, pressure) = (density(y), pressure(y));
            for i in 0..n {
                let x = [(i as f64 + shift) * dx, y, 0.0];
                let [vx, vy] = match wall {
                    true => [0.0; 2],
                    false => mode().velocity(wavenumber(), [x[0], y], amplitude),
                };
                p.v.push([vx, vy, 0.0]);
                p.x.push(x);
                p.m.push(rho * dx * dy);
                p.u.push(pressure / ((gamma - 1.0) * rho));
                p.h.push(config.hfact * dx);
                p.fixed.push(wall);
            }
        }
        p.id = (0..p.x.len() as u64).collect();
        let extent = walls as f64 * dy;
        InitialConditions {
            dim: 2,
            domain: Domain {
                lo: [0.0, -extent, 0.0],
                hi: [WIDTH, HEIGHT + extent, 0.0],
                periodic: [true, false, false],
            },
            particles: p,
        }
    }
    fn errors(&self, config: &RunConfig, t: f64, s: &ParticleState) -> BTreeMap<String, f64> {
        let Some(ratio) = mode_velocity(s).map(|v| v / config.param("amplitude")) else {
            return BTreeMap::new();
        };
        let mut e = BTreeMap::from([("mode_velocity".to_string(), ratio)]);
        let standard_gas = matches!(config.eos, Eos::Adiabatic { gamma } if gamma == GAMMA);
        let sigma = mode().growth_rate;
        let displacement = wavenumber() * config.param("amplitude") * (sigma * t).sinh() / sigma;
        if t > 0.0 && standard_gas && displacement <= LINEAR_LIMIT {
            let rate = ratio.max(1.0).acosh() / t;
            e.insert("growth_rate".to_string(), rate);
            e.insert("reference_growth_rate".to_string(), sigma);
            e.insert("growth_error".to_string(), (rate / sigma - 1.0).abs());
        }
        e
    }
}

/// The fluid's projection onto the mode: sum m v_y phi / sum m phi^2 with
/// phi = w(y) cos(kx), the seed's amplitude at t = 0.
fn mode_velocity(s: &ParticleState) -> Option<f64> {
    let (k, m) = (wavenumber(), mode());
    let (mut num, mut den) = (0.0, 0.0);
    for i in (0..s.len()).filter(|&i| !s.is_fixed(i)) {
        let phi = m.w(s.x[i][1]) * (k * s.x[i][0]).cos();
        num += s.m[i] * phi * s.v[i][1];
        den += s.m[i] * phi * phi;
    }
    (den > 0.0).then(|| num / den)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_count_is_the_set_ups_and_the_seed_is_the_mode() {
        let c = crate::scenes::test_config("rayleigh_taylor", 2);
        let ic = RayleighTaylor.setup(&c);
        assert_eq!(ic.particles.len() as u64, RayleighTaylor.particle_count(&c));
        // The state of t = 0 projects onto the seed exactly.
        let e = RayleighTaylor.errors(&c, 1.0, &ic.particles);
        assert!((e["mode_velocity"] - 1.0).abs() < 1e-12, "{e:?}");
        // The resolved profile grows below the sharp interface's sqrt(At k g).
        let sharp = (wavenumber() * G / 3.0).sqrt();
        let sigma = mode().growth_rate;
        assert!(
            sigma < sharp && sigma > 0.8 * sharp,
            "{sigma} against {sharp}"
        );
    }

    #[test]
    fn the_pressure_is_hydrostatic() {
        for y in [0.1, 0.49, 0.5, 0.52, 0.9] {
            let d = 1e-5;
            let slope = (pressure(y + d) - pressure(y - d)) / (2.0 * d);
            assert!((slope + G * density(y)).abs() < 1e-8, "{y}: {slope}");
        }
        assert_eq!(pressure(INTERFACE), P_INTERFACE);
    }
}
