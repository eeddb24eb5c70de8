//! A run in progress, and its round trip through a snapshot: each snapshot holds the
//! whole evolved state plus the few scalars below, so a run resumed from it takes the
//! same steps, bit for bit, as one that never stopped.

use std::collections::BTreeMap;
use std::path::Path;

use super::{layout, RunError, DIAGNOSTICS_FILE};
use crate::engine::state::{Clock, Domain, InitialConditions, Totals};
use crate::engine::{self, Simulation};
use crate::io::snapshot::{self, Snapshot, SnapshotHeader};
use crate::io::{folder, jsonl};
use crate::scenes::Scene;
use crate::spec::RunConfig;

/// What the driver carries between steps.
pub struct Progress {
    pub sim: Box<dyn Simulation>,
    pub domain: Domain,
    /// Totals at t = 0, for the conservation figures of the summary.
    pub initial: Totals,
    pub next_snapshot: u32,
    pub particle_steps: u64,
    /// Wall time spent so far, over every session of the run.
    pub wall_s: f64,
    /// Where the scene's own coordinates start in the engine's (the snapshots' `Origin`).
    pub origin: [f64; 3],
    /// The snapshot grid's index of snapshot 0 (`driver::snapshot_time`).
    pub snapshot_base: u32,
}

impl Progress {
    pub fn fresh(sim: Box<dyn Simulation>, domain: Domain, initial: Totals) -> Self {
        Progress {
            sim,
            domain,
            initial,
            next_snapshot: 0,
            particle_steps: 0,
            wall_s: 0.0,
            origin: [0.0; 3],
            snapshot_base: 0,
        }
    }
}

const AXES: [&str; 3] = ["x", "y", "z"];

fn restart_scalars(run: &Progress) -> BTreeMap<String, f64> {
    let clock = run.sim.clock();
    let mut r = BTreeMap::from([
        ("dt_next".to_string(), clock.dt_next),
        ("snapshot_index".to_string(), run.next_snapshot as f64),
        ("particle_steps".to_string(), run.particle_steps as f64),
        ("wall_s".to_string(), run.wall_s),
        ("initial_e_kin".to_string(), run.initial.e_kin),
        ("initial_e_int".to_string(), run.initial.e_int),
        ("initial_e_mag".to_string(), run.initial.e_mag),
        ("initial_e_pot".to_string(), run.initial.e_pot),
        ("snapshot_base".to_string(), run.snapshot_base as f64),
    ]);
    for (k, axis) in AXES.iter().enumerate() {
        r.insert(format!("initial_momentum_{axis}"), run.initial.momentum[k]);
        r.insert(
            format!("initial_angular_momentum_{axis}"),
            run.initial.angular_momentum[k],
        );
        r.insert(format!("domain_lo_{axis}"), run.domain.lo[k]);
        r.insert(format!("domain_hi_{axis}"), run.domain.hi[k]);
        r.insert(
            format!("domain_periodic_{axis}"),
            run.domain.periodic[k] as u8 as f64,
        );
    }
    r
}

/// The snapshot of the run as it stands (to be written as index `run.next_snapshot`).
pub fn to_snapshot(config: &RunConfig, scene: &dyn Scene, run: &Progress) -> Snapshot {
    let state = run.sim.state();
    let clock = run.sim.clock();
    Snapshot {
        header: SnapshotHeader {
            time: clock.t,
            dimension: config.dim as i32,
            num_part: state.len() as u64,
            box_size: box_size(config.dim, &run.domain, &state.x),
            origin: run.origin,
            scene: scene.name().to_string(),
            step: clock.step,
            periodic: std::array::from_fn(|k| k < config.dim as usize && run.domain.periodic[k]),
            specification: serde_json::to_string(config).unwrap_or_default(),
            code_name: crate::CODE_NAME.to_string(),
            code_version: crate::CODE_VERSION.to_string(),
            git_revision: crate::git_revision().to_string(),
            restart: restart_scalars(run),
        },
        columns: layout::to_columns(&state),
    }
}

/// `/Header` `BoxSize`: readers (yt) keep only the particles in [0, BoxSize). Along
/// periodic axes that is the period; along open axes the domain, which the snapshots'
/// frame starts at 0 (`start::to_file_frame`), stretched to hold any particle that moved
/// past its end; along the axes a run below 3D lacks, 1, the unit thickness of the slab
/// (or rod) it stands for, in which every particle sits at 0.
fn box_size(dim: u8, domain: &Domain, x: &[[f64; 3]]) -> [f64; 3] {
    let size = domain.size();
    std::array::from_fn(|k| {
        if k >= dim as usize {
            1.0
        } else if domain.periodic[k] {
            size[k]
        } else {
            x.iter().map(|x| x[k].next_up()).fold(size[k], f64::max)
        }
    })
}

fn scalar(r: &BTreeMap<String, f64>, name: &str) -> Result<f64, RunError> {
    r.get(name)
        .copied()
        .ok_or_else(|| RunError::Setup(format!("snapshot lacks restart value {name}")))
}

/// The run as the last complete snapshot in `dir` left it, or `None` if there is none.
/// Diagnostics rows after that snapshot's step are dropped, since the run redoes them.
pub fn load_last(config: &RunConfig, dir: &Path) -> Result<Option<Progress>, RunError> {
    let Some((index, path)) = folder::list_complete_snapshots(dir)?.pop() else {
        return Ok(None);
    };
    // No more particles than the run has: a damaged or foreign file cannot make the
    // reader allocate beyond the run's own size.
    let snap = snapshot::read_snapshot_bounded(&path, config.particle_count())?;
    let stored: Option<RunConfig> = serde_json::from_str(&snap.header.specification).ok();
    if stored.as_ref() != Some(config) {
        return Err(RunError::Setup(format!(
            "{} was made by another specification; not resuming from it",
            path.display()
        )));
    }
    let mut run = from_snapshot(config, &path, snap)?;
    run.next_snapshot = index + 1;
    jsonl::retain_rows_up_to_step(&dir.join(DIAGNOSTICS_FILE), run.sim.clock().step)?;
    Ok(Some(run))
}

/// A run continued from another job's snapshot at `path` (the run's initial conditions)
/// with the whole state it holds, where the run that wrote it differs from `config` only
/// in what does not change a step: `t_end`, `snapshot_interval`, where its own particles
/// came from. Then the steps are the ones the first run would have taken, bit for bit.
/// `None` where it differs in more (or the file is no full spmhd snapshot): the run
/// starts afresh from the file's particles.
pub fn continuation(config: &RunConfig, path: &Path) -> Result<Option<Progress>, RunError> {
    let Ok(snap) = snapshot::read_snapshot_bounded(path, config.particle_count()) else {
        return Ok(None);
    };
    let Ok(mut stored) = serde_json::from_str::<RunConfig>(&snap.header.specification) else {
        return Ok(None);
    };
    stored.t_end = config.t_end;
    stored.snapshot_interval = config.snapshot_interval;
    stored
        .initial_conditions
        .clone_from(&config.initial_conditions);
    if stored != *config {
        return Ok(None);
    }
    let mut run = from_snapshot(config, path, snap)?;
    // A new job: its own snapshot 0 (this state), its own budget.
    run.next_snapshot = 0;
    run.snapshot_base = crate::driver::snapshot_base(config, run.sim.clock().t);
    run.particle_steps = 0;
    run.wall_s = 0.0;
    Ok(Some(run))
}

/// The run a snapshot holds, restored whole.
fn from_snapshot(config: &RunConfig, path: &Path, snap: Snapshot) -> Result<Progress, RunError> {
    let r = &snap.header.restart;
    let n = snap.header.num_part as usize;
    let particles = layout::from_columns(&snap.columns, n)
        .map_err(|m| RunError::Setup(format!("{}: {m}", path.display())))?;
    let vec3 = |prefix: &str| -> Result<[f64; 3], RunError> {
        Ok([
            scalar(r, &format!("{prefix}_x"))?,
            scalar(r, &format!("{prefix}_y"))?,
            scalar(r, &format!("{prefix}_z"))?,
        ])
    };
    let periodic = vec3("domain_periodic")?.map(|p| p != 0.0);
    let domain = Domain {
        lo: vec3("domain_lo")?,
        hi: vec3("domain_hi")?,
        periodic,
    };
    let clock = Clock {
        t: snap.header.time,
        step: snap.header.step,
        dt_next: scalar(r, "dt_next")?,
    };
    let initial = Totals {
        e_kin: scalar(r, "initial_e_kin")?,
        e_int: scalar(r, "initial_e_int")?,
        // Absent from snapshots written before MHD existed: those runs had none.
        e_mag: r.get("initial_e_mag").copied().unwrap_or(0.0),
        // Absent from snapshots written before external fields existed.
        e_pot: r.get("initial_e_pot").copied().unwrap_or(0.0),
        momentum: vec3("initial_momentum")?,
        angular_momentum: vec3("initial_angular_momentum")?,
    };
    let ic = InitialConditions {
        dim: config.dim,
        domain,
        particles,
    };
    let sim = engine::restore(
        &super::start::engine_config(config, snap.header.origin),
        ic,
        clock,
    )?;
    Ok(Progress {
        sim,
        domain,
        initial,
        next_snapshot: 0,
        particle_steps: scalar(r, "particle_steps")? as u64,
        wall_s: scalar(r, "wall_s")?,
        origin: snap.header.origin,
        // Absent from snapshots of runs that all started at t = 0.
        snapshot_base: r.get("snapshot_base").map_or(0, |&b| b as u32),
    })
}
