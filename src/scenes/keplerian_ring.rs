//! `keplerian_ring`: a cold ring of gas on circular orbits about a point mass, its plane
//! tilted to every axis of the box (the keynote's orbits that stay orbits whatever the
//! symmetry axes; the point mass is the `external` field of `engine::external`).
//!
//! GM = 1 at the origin, Plummer softening `SOFTENING`; the ring's mid-line has radius
//! R0 = 1 (period 2 pi) in the plane whose normal is (1, 2, 3) / sqrt(14), a tube of radius
//! `params.width` around it of uniform density 1, on `resolution` particles across its
//! diameter: rings of particles at each point (s, z) of a square lattice of the cross
//! section, evenly spaced in phi. Each moves at the circular speed of its own radius,
//! v_phi = sqrt(GM R^2 / (R^2 + z^2 + eps^2)^(3/2)); its sound speed is v_K(R0) / `mach`
//! (1000 by default: cold, so that the tube's free expansion, c_s t, stays below its
//! radius over ten orbits). Open space, no viscosity by default.
//!
//! Errors: `radius_error` = |mean_i |x_i| - its value at the start| / R0 (the ring
//! neither spreads nor migrates on average), `tilt` = the angle (radians) between the total angular
//! momentum and the initial normal (the plane is kept). The summary's conservation holds
//! the angular momentum about the mass, which the scheme keeps to round-off: every pair
//! force is along the pair, and the mass's force is central.

use std::collections::BTreeMap;
use std::f64::consts::TAU;

use super::{Param, Scene};
use crate::engine::state::{Domain, InitialConditions, ParticleState};
use crate::spec::{
    Eos, External, PointMass, RunConfig, SceneDefaults, SpecError, Viscosity, ViscositySwitch,
};

pub struct KeplerianRing;

const GM: f64 = 1.0;
const R0: f64 = 1.0;
const SOFTENING: f64 = 0.01;
const RHO: f64 = 1.0;
const GAMMA: f64 = 5.0 / 3.0;

const PARAMS: &[Param] = &[
    Param {
        name: "width",
        default: 0.1,
        doc: "radius of the ring's tube, in units of its radius",
    },
    Param {
        name: "mach",
        default: 1000.0,
        doc: "orbital speed over sound speed at the mid-line",
    },
];

/// The unit normal n of the ring's plane and two unit vectors in it, e1 and e2 = n x e1:
/// tilted to every axis (the tests' orbits use it too).
pub fn tilted_frame() -> [[f64; 3]; 3] {
    let n = [1.0, 2.0, 3.0].map(|c: f64| c / 14f64.sqrt());
    let e1 = [2.0, -1.0, 0.0].map(|c: f64| c / 5f64.sqrt());
    [n, e1, crate::engine::vec::cross3(&n, &e1)]
}

/// The cross-section's lattice points (s, z) within the tube, and the particles of each
/// ring about the axis (about the same spacing along phi as across).
fn rings(config: &RunConfig) -> Vec<(f64, f64, u64)> {
    let n = config.resolution as usize;
    let a = config.param("width") * R0;
    let dx = 2.0 * a / n as f64;
    let mut out = Vec::new();
    for i in 0..n {
        for j in 0..n {
            let s = (i as f64 + 0.5) * dx - a;
            let z = (j as f64 + 0.5) * dx - a;
            if s * s + z * z < a * a {
                let count = (TAU * (R0 + s) / dx).round().max(1.0) as u64;
                out.push((s, z, count));
            }
        }
    }
    out
}

/// The mean distance of the set-up's particles from the mass.
fn start_radius(config: &RunConfig) -> f64 {
    let (mut sum, mut count) = (0.0, 0u64);
    for (s, z, n) in rings(config) {
        sum += n as f64 * ((R0 + s).powi(2) + z * z).sqrt();
        count += n;
    }
    sum / count.max(1) as f64
}

impl Scene for KeplerianRing {
    fn name(&self) -> &'static str {
        "keplerian_ring"
    }
    fn description(&self) -> &'static str {
        "a cold gas ring orbiting a point mass, its plane tilted to every axis"
    }
    fn dims(&self) -> &'static [u8] {
        &[3]
    }
    fn defaults(&self, _dim: u8) -> SceneDefaults {
        SceneDefaults {
            resolution: 8,
            // One orbit at the mid-line.
            t_end: TAU,
            eos: Eos::Adiabatic { gamma: GAMMA },
            // A cold flow without shocks: no dissipation. The Cullen-Dehnen switch wakes
            // in its shear at any Mach number (alpha -> 1 from the first step at Mach
            // 20 to 1000, as v_sig = c_s is small), and the viscosity then spreads the
            // ring within two orbits.
            viscosity: Viscosity::with_switch(ViscositySwitch::None),
            alpha_u: 0.0,
            snapshot_interval: TAU / 4.0,
        }
    }
    fn params(&self) -> &'static [Param] {
        PARAMS
    }
    fn reference(&self) -> &'static str {
        "circular orbits: the ring's mean radius and its plane kept"
    }
    fn external(&self) -> Option<External> {
        Some(External {
            uniform: None,
            point_mass: Some(PointMass {
                position: [0.0; 3],
                gm: GM,
                softening: SOFTENING,
            }),
        })
    }
    fn particle_count(&self, config: &RunConfig) -> u64 {
        rings(config).iter().map(|r| r.2).sum()
    }
    fn validate(&self, config: &RunConfig) -> Result<(), SpecError> {
        let width = config.param("width");
        if !(width > 0.0 && width <= 0.5) {
            return Err(SpecError::invalid("params.width", "must lie in (0, 0.5]"));
        }
        let mach = config.param("mach");
        if !(mach.is_finite() && mach >= 1.0) {
            return Err(SpecError::invalid("params.mach", "must be at least 1"));
        }
        super::require_adiabatic(
            config,
            "keplerian_ring sets its sound speed through u; use an adiabatic eos",
        )?;
        Ok(())
    }
    fn setup(&self, config: &RunConfig) -> InitialConditions {
        let [n, e1, e2] = tilted_frame();
        let dx = 2.0 * config.param("width") * R0 / config.resolution as f64;
        let cs = (GM / R0).sqrt() / config.param("mach");
        let gamma = super::gamma(config);
        let u = cs * cs / (gamma * (gamma - 1.0));
        let mut p = ParticleState::default();
        for (s, z, count) in rings(config) {
            let r = R0 + s;
            let v = (GM * r * r / (r * r + z * z + SOFTENING * SOFTENING).powf(1.5)).sqrt();
            let m = RHO * TAU * r / count as f64 * dx * dx;
            for k in 0..count {
                let phi = (k as f64 + 0.5) * TAU / count as f64;
                let (sin, cos) = phi.sin_cos();
                p.x.push(std::array::from_fn(|c| {
                    r * (cos * e1[c] + sin * e2[c]) + z * n[c]
                }));
                p.v.push(std::array::from_fn(|c| v * (-sin * e1[c] + cos * e2[c])));
                p.m.push(m);
                p.u.push(u);
                p.h.push(config.hfact * dx);
            }
        }
        let len = p.x.len();
        p.id = (0..len as u64).collect();
        p.fixed = vec![false; len];
        InitialConditions {
            dim: 3,
            domain: Domain {
                lo: [-2.0 * R0; 3],
                hi: [2.0 * R0; 3],
                periodic: [false; 3],
            },
            particles: p,
        }
    }
    fn errors(&self, config: &RunConfig, _t: f64, s: &ParticleState) -> BTreeMap<String, f64> {
        if s.is_empty() {
            return BTreeMap::new();
        }
        let mut radius = 0.0;
        let mut l = [0.0; 3];
        for i in 0..s.len() {
            let x = s.x[i];
            radius += x.iter().map(|c| c * c).sum::<f64>().sqrt();
            let v = s.v[i];
            let li = [
                x[1] * v[2] - x[2] * v[1],
                x[2] * v[0] - x[0] * v[2],
                x[0] * v[1] - x[1] * v[0],
            ];
            for c in 0..3 {
                l[c] += s.m[i] * li[c];
            }
        }
        let norm = l.iter().map(|c| c * c).sum::<f64>().sqrt();
        let start = start_radius(config);
        let n = tilted_frame()[0];
        let cos = (l.iter().zip(&n).map(|(a, b)| a * b).sum::<f64>() / norm).clamp(-1.0, 1.0);
        BTreeMap::from([
            (
                "radius_error".to_string(),
                (radius / s.len() as f64 - start).abs() / R0,
            ),
            ("tilt".to_string(), cos.acos()),
        ])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_count_is_the_set_ups_and_the_start_has_no_error() {
        let c = crate::scenes::test_config("keplerian_ring", 3);
        let ic = KeplerianRing.setup(&c);
        assert_eq!(ic.particles.len() as u64, KeplerianRing.particle_count(&c));
        let e = KeplerianRing.errors(&c, 0.0, &ic.particles);
        assert!(e["radius_error"] < 1e-12, "{e:?}");
        assert!(e["tilt"] < 1e-12, "{e:?}");
    }
}
