//! A user's initial conditions: an IC file (`io::initial`) checked for meaning and turned
//! into the engine's `InitialConditions`.
//!
//! [`inspect`] reads and checks a file once, when it is uploaded or named on the command
//! line, and sums it up ([`IcSummary`]); `spec` resolves a run against that summary (its
//! dimension, count, box and field) without reading the file again; [`load`] builds the
//! run's particles from it in the driver.
//!
//! Coordinates follow SWIFT: along periodic axes in [0, BoxSize); the engine runs in the
//! file's coordinates, and `/Header` `Origin` (scene coordinates = file + origin) is
//! carried through to the run's snapshots.

use std::collections::HashSet;
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::engine::state::{Domain, InitialConditions, ParticleState};
use crate::io::initial::{self, IcFile};

/// Why a file is not valid initial conditions, naming the dataset or attribute.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{place}: {message}")]
pub struct IcError {
    pub place: String,
    pub message: String,
}

impl From<initial::IcFileError> for IcError {
    fn from(e: initial::IcFileError) -> Self {
        IcError {
            place: e.place,
            message: e.message,
        }
    }
}

fn err(place: &str, message: impl Into<String>) -> IcError {
    IcError {
        place: place.to_string(),
        message: message.into(),
    }
}

/// What a checked file holds: enough for `spec` to resolve a run against it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct IcSummary {
    pub particles: u64,
    pub dim: u8,
    /// The datasets read, as the file names them.
    pub fields: Vec<String>,
    pub box_size: [f64; 3],
    pub origin: [f64; 3],
    /// `/Header` `Time`.
    pub time: f64,
    /// Whether it has `MagneticFluxDensities`.
    pub mhd: bool,
    /// The smallest and largest coordinate along each axis.
    pub lo: [f64; 3],
    pub hi: [f64; 3],
    /// Which axes were periodic, where the file is an spmhd snapshot (`/Restart`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub periodic: Option<[bool; 3]>,
}

/// Reads and checks `path` (at most `max_particles` particles).
pub fn inspect(path: &Path, max_particles: u64) -> Result<IcSummary, IcError> {
    let file = initial::read_initial_conditions(path, max_particles)?;
    check(&file)
}

/// Every check that needs no run specification; the summary of a file that passes.
pub fn check(f: &IcFile) -> Result<IcSummary, IcError> {
    let dim = match f.dimension {
        1..=3 => f.dimension as usize,
        d => return Err(err("/Header/Dimension", format!("{d} is not 1, 2 or 3"))),
    };
    for k in 0..dim {
        if !(f.box_size[k].is_finite() && f.box_size[k] > 0.0) {
            return Err(err(
                "/Header/BoxSize",
                format!("axis {k}: {} is not a positive length", f.box_size[k]),
            ));
        }
    }
    if !f.origin.iter().all(|o| o.is_finite()) {
        return Err(err("/Header/Origin", "not finite"));
    }
    if !f.time.is_finite() {
        return Err(err("/Header/Time", "not finite"));
    }
    check_vectors("Coordinates", &f.coordinates, dim)?;
    check_vectors("Velocities", &f.velocities, 3)?;
    check_positive("Masses", &f.masses)?;
    check_positive(spelling(f, &initial::ENERGIES), &f.internal_energies)?;
    if let Some(h) = &f.smoothing_lengths {
        check_positive(spelling(f, &initial::LENGTHS), h)?;
    }
    if let Some(b) = &f.magnetic {
        check_vectors("MagneticFluxDensities", b, 3)?;
    }
    let mut seen = HashSet::with_capacity(f.ids.len());
    if let Some(dup) = f.ids.iter().find(|id| !seen.insert(**id)) {
        return Err(err(
            "/PartType0/ParticleIDs",
            format!("{dup} appears twice; IDs must be unique"),
        ));
    }
    let mut lo = [0.0; 3];
    let mut hi = [0.0; 3];
    for k in 0..3 {
        let along = f.coordinates.iter().map(|x| x[k]);
        lo[k] = along.clone().fold(f64::INFINITY, f64::min);
        hi[k] = along.fold(f64::NEG_INFINITY, f64::max);
    }
    Ok(IcSummary {
        particles: f.masses.len() as u64,
        dim: dim as u8,
        fields: f.fields.clone(),
        box_size: f.box_size,
        origin: f.origin,
        time: f.time,
        mhd: f.magnetic.is_some(),
        lo,
        hi,
        periodic: f.periodic,
    })
}

/// The spelling of a dataset that the file used (of `choices`, the contract's first).
fn spelling<'a>(f: &'a IcFile, choices: &[&'a str]) -> &'a str {
    f.fields
        .iter()
        .find(|n| choices.contains(&n.as_str()))
        .map_or(choices[0], String::as_str)
}

fn place(name: &str) -> String {
    format!("/PartType0/{name}")
}

/// Finite, and zero beyond the first `dim` components.
fn check_vectors(name: &str, rows: &[[f64; 3]], dim: usize) -> Result<(), IcError> {
    for (i, x) in rows.iter().enumerate() {
        if let Some(k) = (0..3).find(|&k| !x[k].is_finite()) {
            return Err(err(
                &place(name),
                format!("row {i}, component {k} is {}", x[k]),
            ));
        }
        if let Some(k) = (dim..3).find(|&k| x[k] != 0.0) {
            return Err(err(
                &place(name),
                format!(
                    "row {i} has component {k} = {}, but /Header/Dimension is {dim}",
                    x[k]
                ),
            ));
        }
    }
    Ok(())
}

fn check_positive(name: &str, values: &[f64]) -> Result<(), IcError> {
    match values
        .iter()
        .enumerate()
        .find(|(_, v)| !(v.is_finite() && **v > 0.0))
    {
        Some((i, v)) => Err(err(
            &place(name),
            format!("row {i} is {v}; must be positive and finite"),
        )),
        None => Ok(()),
    }
}

/// Per axis: a periodic box edge or open space.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Boundary {
    #[default]
    Periodic,
    Open,
}

impl Boundary {
    /// Periodic where `periodic`, else open.
    pub fn from_periodic(periodic: bool) -> Self {
        if periodic {
            Boundary::Periodic
        } else {
            Boundary::Open
        }
    }
}

/// The axes among the first `dim` that are periodic.
pub fn periodic_axes(boundaries: &[Boundary; 3], dim: u8) -> [bool; 3] {
    std::array::from_fn(|k| k < dim as usize && boundaries[k] == Boundary::Periodic)
}

/// Whether the particles lie where `boundaries` allow: in [0, BoxSize) along every
/// periodic axis. The message names the axis.
pub fn check_box(s: &IcSummary, boundaries: &[Boundary; 3]) -> Result<(), String> {
    for k in 0..s.dim as usize {
        if boundaries[k] == Boundary::Periodic && (s.lo[k] < 0.0 || s.hi[k] >= s.box_size[k]) {
            return Err(format!(
                "axis {k} is periodic but the coordinates span [{}, {}], outside [0, {})",
                s.lo[k], s.hi[k], s.box_size[k]
            ));
        }
    }
    Ok(())
}

/// What the engine needs to start from a checked file.
#[derive(Debug, Clone, Copy)]
pub struct Load {
    pub dim: u8,
    pub hfact: f64,
    /// `None`: the ones the file records (an spmhd snapshot's `/Restart`).
    pub boundaries: Option<[Boundary; 3]>,
    pub mhd: bool,
}

/// The engine's initial conditions from `path` (checked again: the file may have been
/// replaced since it was inspected), and the file's `Origin` and `Time`.
pub fn load(
    path: &Path,
    max_particles: u64,
    how: Load,
) -> Result<(InitialConditions, [f64; 3], f64), IcError> {
    let f = initial::read_initial_conditions(path, max_particles)?;
    let s = check(&f)?;
    if s.dim != how.dim {
        return Err(err(
            "/Header/Dimension",
            format!("{} but the run is {}D", s.dim, how.dim),
        ));
    }
    let boundaries = match (how.boundaries, s.periodic) {
        (Some(b), _) => b,
        (None, Some(own)) => own.map(Boundary::from_periodic),
        (None, None) => {
            return Err(err(
                "/Restart",
                "no boundaries given and none recorded: not an spmhd snapshot",
            ))
        }
    };
    check_box(&s, &boundaries).map_err(|m| err("/PartType0/Coordinates", m))?;
    Ok((particles(f, &s, &boundaries, how), s.origin, s.time))
}

fn particles(f: IcFile, s: &IcSummary, boundaries: &[Boundary; 3], how: Load) -> InitialConditions {
    let d = s.dim as usize;
    let n = f.masses.len();
    let mut hi = [0.0; 3];
    hi[..d].copy_from_slice(&s.box_size[..d]);
    let periodic = periodic_axes(boundaries, s.dim);
    // Without a first guess, h from the box's mean density (h is solved as always).
    let h = f.smoothing_lengths.unwrap_or_else(|| {
        let volume: f64 = s.box_size[..d].iter().product();
        let rho_mean = f.masses.iter().sum::<f64>() / volume;
        f.masses
            .iter()
            .map(|m| how.hfact * (m / rho_mean).powf(1.0 / d as f64))
            .collect()
    });
    let fixed = f
        .boundary
        .map_or(vec![false; n], |b| b.iter().map(|&x| x != 0).collect());
    let b = if how.mhd {
        f.magnetic.unwrap_or_else(|| vec![[0.0; 3]; n])
    } else {
        Vec::new()
    };
    let psi = if how.mhd { vec![0.0; n] } else { Vec::new() };
    InitialConditions {
        dim: s.dim,
        domain: Domain {
            lo: [0.0; 3],
            hi,
            periodic,
        },
        particles: ParticleState {
            id: f.ids,
            x: f.coordinates,
            v: f.velocities,
            m: f.masses,
            h,
            u: f.internal_energies,
            fixed,
            b,
            psi,
            ..ParticleState::default()
        },
    }
}
