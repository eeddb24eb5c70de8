//! Files a run writes: HDF5 snapshots, `diagnostics.jsonl`, `summary.json`.
//!
//! **Architecture Invariant**: only this module opens HDF5 files. It knows column names
//! and types but not what a particle is: the driver maps engine state to columns.
//!
//! Every file that is replaced as a whole goes through `atomic` (temporary name, fsync,
//! rename, fsync of the directory), so readers never see a half-written file.

mod atomic;
pub mod folder;
pub mod initial;
pub mod jsonl;
pub mod phantom;
pub mod snapshot;

pub use snapshot::IoError;
