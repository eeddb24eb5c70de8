//! `gravity`: self-gravity, `{"self": true, "theta": 0.5, "G": 1.0}` (the contract's
//! second wave), with `timestep_factor` for the condition dt <= C sqrt(h / |a_grav|).
//!
//! On by default for the scenes whose problem is self-gravitating (`Scene::gravity`),
//! off elsewhere; `"self": false` turns it off, and a `gravity` object without `self`
//! means on. It needs 3D and open boundaries: the tree sums no periodic images, so a run
//! with a periodic axis is refused until periodic gravity exists.

use serde::{Deserialize, Serialize};

use super::SpecError;

/// The opening angle's default and its range (0, THETA_MAX]: beyond about 1 the
/// expansion's error grows past a per cent (BENCHMARKS.md, "Gravity").
pub const THETA_DEFAULT: f64 = 0.5;
pub const THETA_MAX: f64 = 1.5;
/// C_grav's default, the force condition's.
pub const TIMESTEP_FACTOR_DEFAULT: f64 = 0.25;

/// `gravity`, as sent.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GravitySpec {
    #[serde(rename = "self", default, skip_serializing_if = "Option::is_none")]
    pub self_gravity: Option<bool>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub theta: Option<f64>,
    #[serde(rename = "G", default, skip_serializing_if = "Option::is_none")]
    pub g: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub timestep_factor: Option<f64>,
}

/// Self-gravity as it runs (`self` is always true: a run without gravity has none).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Gravity {
    #[serde(rename = "self")]
    pub self_gravity: bool,
    pub theta: f64,
    #[serde(rename = "G")]
    pub g: f64,
    pub timestep_factor: f64,
}

/// What decides whether a run may have gravity.
pub(super) struct Context<'a> {
    pub scene: &'a str,
    /// The scene's problem is self-gravitating.
    pub scene_gravitates: bool,
    /// Scene `custom`, whose physics is the user's.
    pub custom: bool,
    pub dim: u8,
    pub periodic: [bool; 3],
}

/// Checks `gravity`; `None` when the run has none.
pub(super) fn resolve(
    spec: Option<&GravitySpec>,
    c: &Context<'_>,
) -> Result<Option<Gravity>, SpecError> {
    let on = match spec {
        None => c.scene_gravitates,
        Some(s) => s.self_gravity.unwrap_or(true),
    };
    if !on {
        return Ok(None);
    }
    if !(c.scene_gravitates || c.custom) {
        return Err(SpecError::new(
            "unsupported",
            "gravity",
            format!(
                "scene '{}' is not self-gravitating (gravity is for the gravitating scenes \
                 and scene custom)",
                c.scene
            ),
        ));
    }
    if c.dim != 3 {
        return Err(SpecError::new(
            "unsupported",
            "gravity",
            format!("self-gravity is 3D only, not {}D", c.dim),
        ));
    }
    if let Some(k) = (0..3).find(|&k| c.periodic[k]) {
        return Err(SpecError::new(
            "unsupported",
            "gravity",
            format!(
                "axis {} is periodic, and gravity has open boundaries only (no periodic \
                 images yet); make every axis open or set gravity.self to false",
                ["x", "y", "z"][k]
            ),
        ));
    }
    let s = spec.cloned().unwrap_or_default();
    let theta = s.theta.unwrap_or(THETA_DEFAULT);
    if !(theta > 0.0 && theta <= THETA_MAX) {
        return Err(SpecError::invalid(
            "gravity.theta",
            format!("must lie in (0, {THETA_MAX}], got {theta}"),
        ));
    }
    let g = s.g.unwrap_or(1.0);
    super::resolve::positive("gravity.G", g)?;
    let timestep_factor = s.timestep_factor.unwrap_or(TIMESTEP_FACTOR_DEFAULT);
    super::resolve::at_least(
        "gravity.timestep_factor",
        timestep_factor,
        super::bounds::FACTOR_MIN,
    )?;
    Ok(Some(Gravity {
        self_gravity: true,
        theta,
        g,
        timestep_factor,
    }))
}

#[cfg(test)]
mod tests {
    use crate::spec::{Limits, RunSpec};

    fn resolve(json: serde_json::Value) -> Result<crate::spec::RunConfig, crate::spec::SpecError> {
        RunSpec::from_value(json)?.resolve(&Limits::default())
    }

    /// The field a refused specification names.
    fn refused(json: serde_json::Value) -> String {
        match resolve(json.clone()) {
            Ok(_) => panic!("{json} was accepted"),
            Err(e) => e.field,
        }
    }

    #[test]
    fn the_gravitating_scenes_have_it_by_default_and_can_turn_it_off_only_to_be_refused() {
        let c = resolve(serde_json::json!({"scene": "polytrope"})).unwrap();
        let g = c.gravity.unwrap();
        assert_eq!((g.theta, g.g, g.self_gravity), (0.5, 1.0, true));
        let c = resolve(serde_json::json!({"scene": "evrard", "gravity": {"theta": 0.7}})).unwrap();
        assert_eq!(c.gravity.map(|g| g.theta), Some(0.7));
        assert_eq!(
            refused(serde_json::json!({"scene": "evrard", "gravity": {"self": false}})),
            "gravity.self"
        );
        // Hydro scenes have none, and `self: false` asks for nothing.
        assert_eq!(
            resolve(serde_json::json!({"scene": "sod"}))
                .unwrap()
                .gravity,
            None
        );
        let off = serde_json::json!({"scene": "sod", "gravity": {"self": false}});
        assert_eq!(resolve(off).unwrap().gravity, None);
    }

    #[test]
    fn bad_gravity_is_refused_naming_the_field() {
        for (gravity, field) in [
            (serde_json::json!({"theta": 0.0}), "gravity.theta"),
            (serde_json::json!({"theta": 1.6}), "gravity.theta"),
            (serde_json::json!({"theta": -0.5}), "gravity.theta"),
            (serde_json::json!({"G": 0.0}), "gravity.G"),
            (serde_json::json!({"G": -1.0}), "gravity.G"),
            (
                serde_json::json!({"timestep_factor": 0.0}),
                "gravity.timestep_factor",
            ),
            (serde_json::json!({"softening": 0.1}), "gravity.softening"),
        ] {
            let spec = serde_json::json!({"scene": "polytrope", "gravity": gravity});
            assert_eq!(refused(spec), field, "{gravity}");
        }
        // At 1.5, the top of the range, it runs.
        let edge = serde_json::json!({"scene": "polytrope", "gravity": {"theta": 1.5}});
        assert!(resolve(edge).is_ok());
    }

    /// A scene that is not self-gravitating, in any dimension and with its periodic
    /// box, refuses gravity, naming the field.
    #[test]
    fn periodic_and_non_gravitating_runs_refuse_gravity() {
        for spec in [
            serde_json::json!({"scene": "sedov", "dim": 3, "gravity": {"self": true}}),
            serde_json::json!({"scene": "sod", "dim": 1, "gravity": {}}),
        ] {
            let e = resolve(spec).unwrap_err();
            assert_eq!((e.field.as_str(), e.code), ("gravity", "unsupported"));
        }
        // Scene custom: open axes run, a periodic one is refused until periodic gravity
        // exists, and so is 2D.
        let custom = |dim: u8, periodic: [bool; 3]| super::Context {
            scene: "custom",
            scene_gravitates: false,
            custom: true,
            dim,
            periodic,
        };
        let asked = super::GravitySpec::default();
        assert!(super::resolve(Some(&asked), &custom(3, [false; 3])).is_ok_and(|g| g.is_some()));
        for (dim, periodic) in [(3, [false, false, true]), (2, [false; 3])] {
            let e = super::resolve(Some(&asked), &custom(dim, periodic)).unwrap_err();
            assert_eq!(e.field, "gravity", "{dim}D {periodic:?}: {e}");
        }
    }
}
