//! `custom`: a run whose particles come from initial conditions (an upload, another job's
//! snapshot, `--ic FILE`), with the specification's defaults and no reference solution.
//! The driver builds its particles from the file (`crate::ic`); `spec` refuses a custom
//! run without one, so [`Scene::setup`] is never asked for them.

use std::collections::BTreeMap;

use super::Scene;
use crate::engine::state::{InitialConditions, ParticleState};
use crate::spec::{Eos, RunConfig, SceneDefaults, Viscosity, ViscositySwitch};

pub struct Custom;

impl Scene for Custom {
    fn name(&self) -> &'static str {
        crate::spec::CUSTOM
    }
    fn description(&self) -> &'static str {
        "your own particles, from an upload, another job's snapshot or --ic FILE \
         (SWIFT/GADGET IC layout), with boundaries per axis and external forces"
    }
    fn dims(&self) -> &'static [u8] {
        &[3, 2, 1]
    }
    fn mhd(&self) -> bool {
        true
    }
    fn defaults(&self, _dim: u8) -> SceneDefaults {
        SceneDefaults {
            // The file's particles, whatever this says.
            resolution: 1,
            t_end: 1.0,
            eos: Eos::Adiabatic { gamma: 5.0 / 3.0 },
            viscosity: Viscosity::with_switch(ViscositySwitch::CullenDehnen),
            alpha_u: 1.0,
            snapshot_interval: 0.1,
        }
    }
    fn reference(&self) -> &'static str {
        "none: the summary reports conservation only"
    }
    fn particle_count(&self, config: &RunConfig) -> u64 {
        config
            .initial_conditions
            .as_ref()
            .and_then(|i| i.particles)
            .unwrap_or(0)
    }
    fn setup(&self, config: &RunConfig) -> InitialConditions {
        // Unreachable through `spec`: an empty run of the right dimension.
        InitialConditions {
            dim: config.dim,
            domain: crate::engine::state::Domain {
                lo: [0.0; 3],
                hi: [1.0; 3],
                periodic: [true; 3],
            },
            particles: ParticleState::default(),
        }
    }
    fn errors(&self, _: &RunConfig, _: f64, _: &ParticleState) -> BTreeMap<String, f64> {
        BTreeMap::new()
    }
}
