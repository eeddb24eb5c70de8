//! Where a fresh run's particles come from: its scene's set-up, moved into the frame of
//! the snapshots, or an initial-conditions file placed in the run's folder.
//!
//! Snapshots follow SWIFT: the coordinates lie in [0, BoxSize), along a scene's periodic
//! and open axes alike, and `/Header` `Origin` says where the scene's own coordinates
//! start (scene = file + origin). The engine runs in the file's frame, so that a snapshot
//! is the run's state bit for bit and any snapshot is valid initial conditions; the
//! scene's errors are measured back in its own frame, and a point mass's position, given
//! in that frame, is moved into the engine's.

use std::path::Path;

use super::RunError;
use crate::engine::state::{InitialConditions, ParticleState};
use crate::ic;
use crate::io::snapshot;
use crate::scenes::Scene;
use crate::spec::{External, RunConfig};

/// The initial conditions of a run from a file, in its folder: the command line and the
/// workers link (or copy) the file there before the run starts.
pub const IC_FILE: &str = "initial_conditions.h5";

/// A fresh run's particles, the origin of its scene's frame and its start time.
pub struct Fresh {
    pub ic: InitialConditions,
    pub origin: [f64; 3],
    pub t0: f64,
}

/// Refuses a run whose initial-conditions file is not the one it was submitted with.
pub fn verify(config: &RunConfig, dir: &Path) -> Result<(), RunError> {
    let Some(source) = &config.initial_conditions else {
        return Ok(());
    };
    let path = dir.join(IC_FILE);
    let written = snapshot::sha256_file(&path)?;
    if source.sha256.as_ref() != Some(&written.sha256) {
        return Err(RunError::Setup(format!(
            "{} is not the file the run was submitted with (SHA-256 {}, expected {})",
            path.display(),
            written.sha256,
            source.sha256.as_deref().unwrap_or("unknown")
        )));
    }
    Ok(())
}

pub fn fresh(config: &RunConfig, scene: &dyn Scene, dir: &Path) -> Result<Fresh, RunError> {
    if config.initial_conditions.is_none() {
        let (ic, origin) = scene_setup(config, scene);
        return Ok(Fresh {
            ic,
            origin,
            t0: 0.0,
        });
    }
    let path = dir.join(IC_FILE);
    let how = ic::Load {
        dim: config.dim,
        hfact: config.hfact,
        // A scene continued from its own snapshot: the boundaries the file records.
        boundaries: config.boundaries.map(|b| b.axes()),
        mhd: config.mhd.is_some(),
    };
    let (ic, origin, t0) = ic::load(&path, config.particle_count(), how)
        .map_err(|e| RunError::Setup(format!("{}: {e}", path.display())))?;
    Ok(Fresh { ic, origin, t0 })
}

/// `scene`'s set-up for `config` in the snapshots' frame, and the origin of its own.
pub(super) fn scene_setup(config: &RunConfig, scene: &dyn Scene) -> (InitialConditions, [f64; 3]) {
    to_file_frame(scene.setup(config))
}

/// A scene's set-up moved by -lo (into [0, size)), and the origin that moves it back.
/// Periodic axes and open ones alike (the walled tubes' x), so that readers which keep
/// only the particles in [0, BoxSize) (yt) keep them all.
fn to_file_frame(mut ic: InitialConditions) -> (InitialConditions, [f64; 3]) {
    let d = ic.domain;
    let origin = d.lo;
    if origin == [0.0; 3] {
        return (ic, origin);
    }
    let size = d.size();
    for x in &mut ic.particles.x {
        for k in 0..3 {
            if origin[k] != 0.0 {
                x[k] -= origin[k];
                // x just below hi can round up to the period itself.
                if d.periodic[k] && x[k] >= size[k] {
                    x[k] -= size[k];
                }
            }
        }
    }
    for k in 0..3 {
        ic.domain.lo[k] -= origin[k];
        ic.domain.hi[k] -= origin[k];
    }
    (ic, origin)
}

/// `external` in the engine's frame, the snapshots': the specification gives a point
/// mass's position in the scene's (scene = file + origin). A uniform field has none.
pub(super) fn external_in_file_frame(
    external: Option<External>,
    origin: [f64; 3],
) -> Option<External> {
    external.map(|mut e| {
        if let Some(p) = &mut e.point_mass {
            for k in 0..3 {
                p.position[k] -= origin[k];
            }
        }
        e
    })
}

/// `config` as the engine runs it, with its scene's coordinates starting at `origin`.
pub(super) fn engine_config(config: &RunConfig, origin: [f64; 3]) -> RunConfig {
    let mut c = config.clone();
    c.external = external_in_file_frame(c.external, origin);
    c
}

/// `state` in its scene's own coordinates, for the scene's errors.
pub fn in_scene_frame(mut state: ParticleState, origin: [f64; 3]) -> ParticleState {
    if origin != [0.0; 3] {
        for x in &mut state.x {
            for k in 0..3 {
                x[k] += origin[k];
            }
        }
    }
    state
}

/// Puts `source` into `dir` as the run's [`IC_FILE`]: a hard link where the file system
/// allows one (no copy of a large file), else a copy written under a temporary name.
pub fn place_initial_conditions(source: &Path, dir: &Path) -> Result<(), RunError> {
    let target = dir.join(IC_FILE);
    let fs_error = |path: &Path| {
        let path = path.display().to_string();
        move |source| RunError::Io(snapshot::IoError::Fs { path, source })
    };
    std::fs::create_dir_all(dir).map_err(fs_error(dir))?;
    if target.exists() {
        std::fs::remove_file(&target).map_err(fs_error(&target))?;
    }
    if std::fs::hard_link(source, &target).is_ok() {
        return Ok(());
    }
    let partial = dir.join(format!(".{IC_FILE}.partial"));
    std::fs::copy(source, &partial).map_err(fs_error(source))?;
    std::fs::rename(&partial, &target).map_err(fs_error(&target))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::engine::state::Domain;
    use crate::spec::PointMass;

    /// A tube open along x from -0.6, periodic along y from -0.5: both axes start at 0
    /// in the file, where a reader's box [0, BoxSize) holds every particle, and the
    /// origin takes them back; a point mass given in the scene's frame moves with them.
    #[test]
    fn open_and_periodic_axes_start_at_zero_and_a_point_mass_moves_along() {
        let ic = InitialConditions {
            dim: 2,
            domain: Domain {
                lo: [-0.6, -0.5, 0.0],
                hi: [0.6, 0.5, 0.0],
                periodic: [false, true, false],
            },
            particles: ParticleState {
                x: vec![[-0.55, -0.5, 0.0], [0.55, 0.4999999999999999, 0.0]],
                ..ParticleState::default()
            },
        };
        let (ic, origin) = to_file_frame(ic);
        assert_eq!(origin, [-0.6, -0.5, 0.0]);
        assert_eq!(ic.domain.lo, [0.0; 3]);
        for x in &ic.particles.x {
            assert!(
                (0.0..1.2).contains(&x[0]) && (0.0..1.0).contains(&x[1]),
                "{x:?}"
            );
        }
        let external = Some(External {
            uniform: None,
            point_mass: Some(PointMass {
                position: [0.0; 3],
                gm: 1.0,
                softening: 0.01,
            }),
        });
        let moved = external_in_file_frame(external, origin);
        assert_eq!(
            moved.and_then(|e| e.point_mass).map(|p| p.position),
            Some([0.6, 0.5, 0.0])
        );
    }
}
