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
pub mod npy;
pub mod phantom;
pub mod snapshot;

pub use snapshot::IoError;

/// Writes `bytes` to `path` as a whole, atomically (a picture, an array of its values).
pub fn write_bytes_atomic(path: &std::path::Path, bytes: &[u8]) -> Result<(), IoError> {
    use std::io::Write;
    atomic::write_atomically(path, |f| f.write_all(bytes).map_err(atomic::fs_error(path)))
}
