//! What a run reports and the job store keeps: its progress, its diagnostics rows and its
//! finished snapshots. The driver makes them and the store records them; here, so that
//! neither room imports the other for them.

use serde::{Deserialize, Serialize};

/// Progress of a run, reported at least once a second of wall time.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Progress {
    pub t: f64,
    pub t_end: f64,
    pub step: u64,
    pub fraction: f64,
    /// Estimated seconds of wall time left; `None` until it can be estimated.
    pub eta_s: Option<f64>,
}

/// One line of `diagnostics.jsonl` (contract: "Outputs of a run").
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DiagnosticsRow {
    pub step: u64,
    pub t: f64,
    pub dt: f64,
    pub n_active: u64,
    pub e_kin: f64,
    pub e_int: f64,
    pub e_mag: f64,
    /// Potential energy in the external field; runs with one only.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub e_pot: Option<f64>,
    /// e_kin + e_int + e_mag (+ e_pot).
    pub e_tot: f64,
    pub momentum: [f64; 3],
    pub angular_momentum: [f64; 3],
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub divb_mean: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub divb_max: Option<f64>,
    pub wall_s: f64,
}

/// A snapshot that is complete on disk (renamed into place).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct SnapshotRecord {
    pub index: u32,
    pub t_bits: u64,
    /// File name inside the run's folder, e.g. `snapshot_0003.h5`.
    pub file: String,
    pub bytes: u64,
    pub sha256: String,
}

impl SnapshotRecord {
    pub fn t(&self) -> f64 {
        f64::from_bits(self.t_bits)
    }
}
