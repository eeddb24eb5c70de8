//! The snapshot layout of the contract: which engine field goes to which
//! `/PartType0` dataset, in one table, both ways.
//!
//! **API Boundary**: the dataset names are fixed by `shared/contract.md`. Besides the
//! contract's datasets, a snapshot carries what a bitwise restart needs
//! (`Accelerations`, `InternalEnergyRates`, `VelocityDivergences`, `GradHTerms`, and for
//! MHD `MagneticFluxDensityRates`, `DivergenceCleaningRates`, `MagneticDivergences`,
//! `ResistivityParameters`, with block timesteps `TimeSteps`, and with self-gravity
//! `GravitationalAccelerations` and `Potentials`).
//! `DivergenceCleaningScalars` holds the evolved variable psi / c_h. `InternalEnergyRates`
//! is the du/dt the engine kicks u with: all of it with block timesteps, and with global
//! ones its non-adiabatic part (heating and conductivity), the adiabatic part being taken
//! along each particle's adiabat in the drift (`engine::sim`).

use crate::engine::state::ParticleState;
use crate::io::snapshot::{Column, ColumnData};

fn vectors(v: &[[f64; 3]]) -> ColumnData {
    ColumnData::F64 {
        width: 3,
        values: v.iter().flatten().copied().collect(),
    }
}

fn scalars(v: &[f64]) -> ColumnData {
    ColumnData::F64 {
        width: 1,
        values: v.to_vec(),
    }
}

/// The columns of one snapshot.
pub fn to_columns(s: &ParticleState) -> Vec<Column> {
    let mut cols = vec![
        ("Coordinates", vectors(&s.x)),
        ("Velocities", vectors(&s.v)),
        ("Masses", scalars(&s.m)),
        ("SmoothingLengths", scalars(&s.h)),
        ("Densities", scalars(&s.rho)),
        ("InternalEnergies", scalars(&s.u)),
        ("Pressures", scalars(&s.pressure)),
        ("ParticleIDs", ColumnData::U64(s.id.clone())),
        ("ViscosityParameters", scalars(&s.alpha)),
        ("Accelerations", vectors(&s.a)),
        ("InternalEnergyRates", scalars(&s.du_dt)),
        ("VelocityDivergences", scalars(&s.div_v)),
        ("GradHTerms", scalars(&s.omega)),
    ];
    if !s.b.is_empty() {
        cols.extend([
            ("MagneticFluxDensities", vectors(&s.b)),
            ("DivergenceCleaningScalars", scalars(&s.psi)),
            ("MagneticFluxDensityRates", vectors(&s.db_dt)),
            ("DivergenceCleaningRates", scalars(&s.dpsi_dt)),
            ("MagneticDivergences", scalars(&s.div_b)),
            ("ResistivityParameters", scalars(&s.alpha_b)),
        ]);
    }
    if !s.dt.is_empty() {
        cols.push(("TimeSteps", scalars(&s.dt)));
    }
    if !s.a_grav.is_empty() {
        cols.extend([
            ("GravitationalAccelerations", vectors(&s.a_grav)),
            ("Potentials", scalars(&s.potential)),
        ]);
    }
    if s.fixed.iter().any(|&f| f) {
        cols.push((
            "IsBoundary",
            ColumnData::U8(s.fixed.iter().map(|&f| f as u8).collect()),
        ));
    }
    cols.into_iter()
        .map(|(name, data)| Column {
            name: name.to_string(),
            data,
        })
        .collect()
}

/// Rebuilds the particle state from a snapshot's columns.
pub fn from_columns(cols: &[Column], n: usize) -> Result<ParticleState, String> {
    let find = |name: &str| cols.iter().find(|c| c.name == name).map(|c| &c.data);
    let f64s = |name: &str, width: usize| -> Result<Vec<f64>, String> {
        match find(name) {
            Some(ColumnData::F64 { width: w, values })
                if *w == width && values.len() == n * width =>
            {
                Ok(values.clone())
            }
            Some(_) => Err(format!("dataset {name} has the wrong shape")),
            None => Err(format!("dataset {name} is missing")),
        }
    };
    let vecs = |name: &str| -> Result<Vec<[f64; 3]>, String> {
        Ok(f64s(name, 3)?
            .chunks_exact(3)
            .map(|c| [c[0], c[1], c[2]])
            .collect())
    };
    let id = match find("ParticleIDs") {
        Some(ColumnData::U64(v)) if v.len() == n => v.clone(),
        _ => return Err("dataset ParticleIDs is missing or has the wrong shape".into()),
    };
    let fixed = match find("IsBoundary") {
        Some(ColumnData::U8(v)) if v.len() == n => v.iter().map(|&f| f != 0).collect(),
        Some(_) => return Err("dataset IsBoundary has the wrong shape".into()),
        None => vec![false; n],
    };
    // MHD runs only: present together or not at all.
    let mhd = find("MagneticFluxDensities").is_some();
    let optional = |v: Result<Vec<f64>, String>| if mhd { v } else { Ok(Vec::new()) };
    let optional3 = |v: Result<Vec<[f64; 3]>, String>| if mhd { v } else { Ok(Vec::new()) };
    // Block timesteps only.
    let dt = match find("TimeSteps") {
        Some(_) => f64s("TimeSteps", 1)?,
        None => Vec::new(),
    };
    // Self-gravity only: present together or not at all.
    let gravity = find("GravitationalAccelerations").is_some();
    let (a_grav, potential) = if gravity {
        (vecs("GravitationalAccelerations")?, f64s("Potentials", 1)?)
    } else {
        (Vec::new(), Vec::new())
    };
    Ok(ParticleState {
        dt,
        a_grav,
        potential,
        b: optional3(vecs("MagneticFluxDensities"))?,
        psi: optional(f64s("DivergenceCleaningScalars", 1))?,
        db_dt: optional3(vecs("MagneticFluxDensityRates"))?,
        dpsi_dt: optional(f64s("DivergenceCleaningRates", 1))?,
        div_b: optional(f64s("MagneticDivergences", 1))?,
        alpha_b: optional(f64s("ResistivityParameters", 1))?,
        id,
        x: vecs("Coordinates")?,
        v: vecs("Velocities")?,
        m: f64s("Masses", 1)?,
        h: f64s("SmoothingLengths", 1)?,
        u: f64s("InternalEnergies", 1)?,
        fixed,
        alpha: f64s("ViscosityParameters", 1)?,
        rho: f64s("Densities", 1)?,
        pressure: f64s("Pressures", 1)?,
        omega: f64s("GradHTerms", 1)?,
        div_v: f64s("VelocityDivergences", 1)?,
        a: vecs("Accelerations")?,
        du_dt: f64s("InternalEnergyRates", 1)?,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::snapshot::DATASET_UNITS;

    /// Every dataset a snapshot can hold has its units in the file, for swiftsimio and
    /// pynbody (swiftsimio reads no dataset without them).
    #[test]
    fn every_dataset_has_its_units() {
        let one = |n: usize| vec![1.0; n];
        let s = ParticleState {
            id: vec![1],
            x: vec![[0.0; 3]],
            v: vec![[0.0; 3]],
            m: one(1),
            h: one(1),
            u: one(1),
            fixed: vec![true],
            alpha: one(1),
            rho: one(1),
            pressure: one(1),
            omega: one(1),
            div_v: one(1),
            a: vec![[0.0; 3]],
            du_dt: one(1),
            dt: one(1),
            b: vec![[0.0; 3]],
            psi: one(1),
            db_dt: vec![[0.0; 3]],
            dpsi_dt: one(1),
            div_b: one(1),
            alpha_b: one(1),
            a_grav: vec![[0.0; 3]],
            potential: one(1),
        };
        let columns = to_columns(&s);
        assert_eq!(columns.len(), 23);
        for c in &columns {
            assert!(
                DATASET_UNITS.iter().any(|(name, ..)| *name == c.name),
                "{} has no units",
                c.name
            );
        }
    }
}
