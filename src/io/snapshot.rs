//! HDF5 snapshots in the contract's SWIFT-style layout (see `shared/contract.md`).
//!
//! # Layout
//! - `/Header`: `Time`, `Dimension`, `NumPart_Total`, `NumPart_ThisFile`,
//!   `NumFilesPerSnapshot`, `BoxSize`, `Origin`, `Scene`, `Step`, plus the GADGET/SWIFT
//!   fields that readers of those codes expect (`MassTable`, `Redshift`, ..., and `Code`
//!   = "SWIFT", the format's name, by which yt tells a SWIFT file).
//! - `/Units`, `/InternalCodeUnits`: SWIFT's five cgs factors ([`UNITS`]).
//! - `/Parameters` `Specification` (JSON) and `InitialConditions:periodic`; `/Code`
//!   `Code`, `Version`, `GitRevision` (what wrote the file); `/Restart`: one f64
//!   attribute per restart scalar.
//! - `/Policy`, `/Cosmology`, `/HydroScheme`, `/SubgridScheme`: the groups by which yt and
//!   pynbody tell a SWIFT snapshot, saying that the run is not cosmological.
//! - `/PartType0/<column>`: f64 `(N,)` or `(N, w)`, u64 `(N,)`, u8 `(N,)`; chunked,
//!   shuffled and deflated; each column that [`DATASET_UNITS`] names carries SWIFT's unit
//!   exponents and a `Description`.
//!
//! Depends on `hdf5-pure` (pure Rust, no C library), `sha2`; knows column names only as
//! strings (and their units, for the readers), never what a particle is.

use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::fs;
use std::io::Write;
use std::path::Path;

use hdf5_pure::{AttrValue, DType, FileBuilder, GroupBuilder};
use sha2::{Digest, Sha256};

use super::atomic;

/// `/Header` (and `/Parameters`, `/Code`, `/Restart`) of a snapshot.
#[derive(Debug, Clone, PartialEq)]
pub struct SnapshotHeader {
    pub time: f64,
    pub dimension: i32,
    pub num_part: u64,
    pub box_size: [f64; 3],
    /// Where the scene's coordinates start: scene = file + origin (`Origin`; zero when
    /// a file has none).
    pub origin: [f64; 3],
    pub scene: String,
    pub step: u64,
    /// Which axes of the run are periodic (`/Header` `PeriodicAxes`, 1 or 0 per axis).
    /// SWIFT's one flag for all axes, `/Parameters` `InitialConditions:periodic`, is
    /// written as whether all of the dimension's axes are; a file without `PeriodicAxes`
    /// takes that flag for each of its axes (none where it has neither).
    pub periodic: [bool; 3],
    /// The resolved run specification, as JSON (`/Parameters` attribute `Specification`).
    pub specification: String,
    /// `/Code`: name, version, git revision.
    pub code_name: String,
    pub code_version: String,
    pub git_revision: String,
    /// Scalars besides particles that a restart needs (`/Restart` attributes, f64).
    pub restart: BTreeMap<String, f64>,
}

/// One `/PartType0/<name>` dataset.
#[derive(Debug, Clone, PartialEq)]
pub enum ColumnData {
    /// `width` columns a row (1 for scalars, 3 for vectors), row-major.
    F64 {
        width: usize,
        values: Vec<f64>,
    },
    U64(Vec<u64>),
    U8(Vec<u8>),
}

#[derive(Debug, Clone, PartialEq)]
pub struct Column {
    pub name: String,
    pub data: ColumnData,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Snapshot {
    pub header: SnapshotHeader,
    pub columns: Vec<Column>,
}

/// What was written: its size and SHA-256 (hex), for the job store and ETags.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct WrittenFile {
    pub bytes: u64,
    pub sha256: String,
}

#[derive(Debug, thiserror::Error)]
pub enum IoError {
    #[error("{path}: {source}")]
    Fs {
        path: String,
        source: std::io::Error,
    },
    #[error("{path}: HDF5: {message}")]
    Hdf5 { path: String, message: String },
    #[error("{path}: {message}")]
    Layout { path: String, message: String },
}

/// Rows per HDF5 chunk. 32768 rows of a 3-vector is 768 KiB: big enough that deflate sees
/// long runs and the chunk index stays small, small enough that a partial read (h5py
/// slicing, yt chunked IO) does not inflate megabytes it does not want.
const CHUNK_ROWS: u64 = 1 << 15;

/// zlib effort. Level 4 gets most of level 9's ratio on shuffled doubles at a fraction of
/// the CPU, and snapshot writes sit on the run's critical path.
const DEFLATE_LEVEL: u32 = 4;

/// The unit system, as SWIFT's factors in cgs (`/Units` and `/InternalCodeUnits`, SWIFT's
/// names). spmhd computes in code units; the files read them as 1 g, 1 cm, 1 s and 1 K, so
/// that swiftsimio, yt and pynbody report every value as it is stored, in cgs. The unit of
/// current is the one that makes mu0 = 1, as the MHD equations are written: mu0 =
/// 4 pi 1e-7 N/A^2 = 4 pi 1e-2 g cm s^-2 A^-2, so U_I = (4 pi 1e-2)^(-1/2) A, and a unit of
/// B is U_M / (U_t^2 U_I) = sqrt(4 pi) G (Heaviside-Lorentz, as Phantom's B).
pub const UNITS: [(&str, f64); 5] = [
    ("Unit mass in cgs (U_M)", 1.0),
    ("Unit length in cgs (U_L)", 1.0),
    ("Unit time in cgs (U_t)", 1.0),
    ("Unit current in cgs (U_I)", 2.820_947_917_738_781_3),
    ("Unit temperature in cgs (U_T)", 1.0),
];

/// The dimensions of each dataset spmhd writes, as powers of mass, length, time and
/// current (temperature never appears), with a description: SWIFT's per-dataset
/// attributes `U_M exponent` ... `U_T exponent`, from which swiftsimio and pynbody take a
/// field's units (swiftsimio reads no field without them). Runs below 3D are slabs of
/// unit thickness along the missing axes, so every field has its 3D dimensions.
pub const DATASET_UNITS: &[(&str, [i8; 4], &str)] = &[
    (
        "Coordinates",
        [0, 1, 0, 0],
        "Positions; scene coordinates are these plus /Header Origin",
    ),
    ("Velocities", [0, 1, -1, 0], "Velocities"),
    ("Masses", [1, 0, 0, 0], "Masses"),
    (
        "SmoothingLengths",
        [0, 1, 0, 0],
        "Smoothing lengths h = hfact (m/rho)^(1/d)",
    ),
    ("Densities", [1, -3, 0, 0], "Densities (SPH sums)"),
    (
        "InternalEnergies",
        [0, 2, -2, 0],
        "Specific internal energies",
    ),
    ("Pressures", [1, -1, -2, 0], "Pressures"),
    ("ParticleIDs", [0, 0, 0, 0], "Unique particle identifiers"),
    (
        "ViscosityParameters",
        [0, 0, 0, 0],
        "Artificial viscosity parameters alpha",
    ),
    ("Accelerations", [0, 1, -2, 0], "Accelerations"),
    (
        "InternalEnergyRates",
        [0, 2, -3, 0],
        "Rates of change of the specific internal energy",
    ),
    ("VelocityDivergences", [0, 0, -1, 0], "Velocity divergences"),
    (
        "GradHTerms",
        [0, 0, 0, 0],
        "The grad-h correction factors Omega",
    ),
    ("TimeSteps", [0, 0, 1, 0], "Individual time steps"),
    (
        "GravitationalAccelerations",
        [0, 1, -2, 0],
        "The self-gravity part of the accelerations",
    ),
    (
        "Potentials",
        [0, 2, -2, 0],
        "Gravitational potentials (specific, self term included)",
    ),
    (
        "IsBoundary",
        [0, 0, 0, 0],
        "1 for the particles held fixed as walls",
    ),
    (
        "MagneticFluxDensities",
        [1, 0, -2, -1],
        "Magnetic flux densities B",
    ),
    (
        "DivergenceCleaningScalars",
        [1, 0, -2, -1],
        "Divergence cleaning scalars psi / c_h",
    ),
    (
        "MagneticFluxDensityRates",
        [1, 0, -3, -1],
        "Rates of change of B",
    ),
    (
        "DivergenceCleaningRates",
        [1, 0, -3, -1],
        "Rates of change of psi / c_h",
    ),
    ("MagneticDivergences", [1, -1, -2, -1], "Divergences of B"),
    (
        "ResistivityParameters",
        [0, 0, 0, 0],
        "Artificial resistivity parameters alpha_B",
    ),
];

/// The GADGET/SWIFT particle-type slots: gas is type 0, the only one spmhd writes.
const PARTICLE_TYPES: usize = 6;

/// Writes `snap` to `path` atomically: to a temporary name beside it, fsynced, then renamed.
///
/// The returned size and SHA-256 are of the bytes as they were written, hashed on the way
/// to disk (hdf5-pure emits the file front to back without seeking), so no second read is
/// needed.
pub fn write_snapshot(path: &Path, snap: &Snapshot) -> Result<WrittenFile, IoError> {
    validate(path, snap)?;
    let builder = build_file(snap);
    atomic::write_atomically(path, |file| {
        let mut sink = HashingWriter::new(file);
        builder.finish_to(&mut sink).map_err(hdf5_error(path))?;
        Ok(sink.finish())
    })
}

/// Reads back a snapshot written by [`write_snapshot`].
///
/// Columns come back **sorted by name** (HDF5 groups keep no insertion order that
/// hdf5-pure exposes), so compare against a snapshot whose columns are sorted the same way.
/// Header scalars are accepted both as scalars and as one-element arrays.
pub fn read_snapshot(path: &Path) -> Result<Snapshot, IoError> {
    read_snapshot_bounded(path, u64::MAX)
}

/// [`read_snapshot`] of a file that may be hostile: it holds at most `max_rows` particles,
/// and no dataset may declare more data than its file could hold compressed (deflate
/// expands at most [`DEFLATE_MAX_RATIO`] times), so that what is allocated is bounded by
/// `max_rows` and the file's size whatever its header claims. A reader that panics on a
/// malformed file is caught and reported as an error of that file.
pub fn read_snapshot_bounded(path: &Path, max_rows: u64) -> Result<Snapshot, IoError> {
    let read = || -> Result<Snapshot, IoError> {
        let file_len = fs::metadata(path).map_err(atomic::fs_error(path))?.len();
        let file = hdf5_pure::File::open(path).map_err(hdf5_error(path))?;
        let header = read_header(path, &file)?;
        if header.num_part > max_rows {
            return Err(layout_error(
                path,
                format!(
                    "{} particles, more than the {max_rows} allowed",
                    header.num_part
                ),
            ));
        }
        let bound = DataBound {
            rows: header.num_part,
            max_bytes: file_len.saturating_mul(DEFLATE_MAX_RATIO),
        };
        let columns = read_columns(path, &file, bound)?;
        Ok(Snapshot { header, columns })
    };
    std::panic::catch_unwind(read).unwrap_or_else(|_| {
        Err(IoError::Hdf5 {
            path: path.display().to_string(),
            message: "malformed file (the HDF5 reader gave up on it)".into(),
        })
    })
}

/// The largest expansion of deflate (RFC 1951): a stream of maximal-length matches gives
/// 258 bytes for each 2 bits, about 1032 to 1.
pub const DEFLATE_MAX_RATIO: u64 = 1032;

/// Columns wider than this are refused (spmhd writes scalars and 3-vectors).
const MAX_WIDTH: u64 = 16;

/// What the columns of one file may hold.
#[derive(Debug, Clone, Copy)]
struct DataBound {
    rows: u64,
    /// Decoded bytes of one dataset.
    max_bytes: u64,
}

/// Size and SHA-256 of a file on disk, to check a snapshot against the job store.
pub fn sha256_file(path: &Path) -> Result<WrittenFile, IoError> {
    let mut file = fs::File::open(path).map_err(atomic::fs_error(path))?;
    let mut sink = HashingWriter::new(std::io::sink());
    std::io::copy(&mut file, &mut sink).map_err(atomic::fs_error(path))?;
    Ok(sink.finish())
}

// ---------------------------------------------------------------------------------------
// Writing

/// Refuses a snapshot whose columns disagree with `num_part` before any byte is written,
/// so that a bad file never replaces a good one.
fn validate(path: &Path, snap: &Snapshot) -> Result<(), IoError> {
    let rows = usize::try_from(snap.header.num_part)
        .map_err(|_| layout_error(path, "num_part does not fit in memory"))?;
    let mut seen = BTreeSet::new();
    for column in &snap.columns {
        check_name(path, "column", &column.name)?;
        if !seen.insert(column.name.as_str()) {
            return Err(layout_error(path, format!("column {} twice", column.name)));
        }
        let (width, len) = match &column.data {
            ColumnData::F64 { width, values } => (*width, values.len()),
            ColumnData::U64(values) => (1, values.len()),
            ColumnData::U8(values) => (1, values.len()),
        };
        if width == 0 || rows.checked_mul(width) != Some(len) {
            return Err(layout_error(
                path,
                format!(
                    "column {}: {len} values for {rows} rows of width {width}",
                    column.name
                ),
            ));
        }
    }
    for name in snap.header.restart.keys() {
        check_name(path, "restart entry", name)?;
    }
    Ok(())
}

/// An HDF5 link or attribute name: not empty, and (for links) without a path separator.
fn check_name(path: &Path, what: &str, name: &str) -> Result<(), IoError> {
    if name.is_empty() || name == "." || name.contains('/') {
        return Err(layout_error(path, format!("bad {what} name {name:?}")));
    }
    Ok(())
}

fn build_file(snap: &Snapshot) -> FileBuilder {
    let mut fb = FileBuilder::new();
    let h = &snap.header;
    add_header(&mut fb, h);
    add_units(&mut fb, "Units");
    add_units(&mut fb, "InternalCodeUnits");
    add_attr_group(&mut fb, "Parameters", |g| {
        g.set_attr("Specification", AttrValue::String(h.specification.clone()));
        g.set_attr(PERIODIC, AttrValue::I32(i32::from(h.all_periodic())));
    });
    add_swift_groups(&mut fb);
    add_attr_group(&mut fb, "Code", |g| {
        g.set_attr("Code", AttrValue::String(h.code_name.clone()));
        g.set_attr("Version", AttrValue::String(h.code_version.clone()));
        g.set_attr("GitRevision", AttrValue::String(h.git_revision.clone()));
    });
    add_attr_group(&mut fb, "Restart", |g| {
        for (name, value) in &h.restart {
            g.set_attr(name, AttrValue::F64(*value));
        }
    });
    add_particles(&mut fb, h.num_part, &snap.columns);
    fb
}

/// `/Header`. Numeric scalars are one-element arrays because that is how SWIFT writes
/// them and swiftsimio reads them (`header["Time"][0]`); h5py users get `attrs["Time"][0]`.
/// (yt's SWIFT frontend takes `float()` of them, which numpy 2.4 refuses for arrays: no
/// one layout serves both, and SWIFT's own is the one swiftsimio needs.)
/// `Code` is "SWIFT", the name of the format, by which yt tells a SWIFT snapshot (it
/// compares the fixed-length bytes); what wrote the file is `/Code`.
/// `Redshift`, `Scale-factor`, `MassTable`, `Flag_Entropy_ICs` and
/// `NumPart_Total_HighWord` are not in the contract: they are the GADGET/SWIFT fields a
/// non-cosmological run still carries, so that readers written for those codes find them.
fn add_header(fb: &mut FileBuilder, h: &SnapshotHeader) {
    let mut counts = [0u64; PARTICLE_TYPES];
    counts[0] = h.num_part;
    add_attr_group(fb, "Header", |g| {
        g.set_attr("Time", AttrValue::F64Array(vec![h.time]));
        g.set_attr("Dimension", AttrValue::I32Array(vec![h.dimension]));
        g.set_attr("NumPart_Total", AttrValue::U64Array(counts.to_vec()));
        g.set_attr("NumPart_ThisFile", AttrValue::U64Array(counts.to_vec()));
        g.set_attr(
            "NumPart_Total_HighWord",
            AttrValue::U32Array(vec![0; PARTICLE_TYPES]),
        );
        g.set_attr("NumFilesPerSnapshot", AttrValue::I32Array(vec![1]));
        g.set_attr("BoxSize", AttrValue::F64Array(h.box_size.to_vec()));
        g.set_attr("Origin", AttrValue::F64Array(h.origin.to_vec()));
        let periodic = h.periodic.map(i32::from).to_vec();
        g.set_attr(PERIODIC_AXES, AttrValue::I32Array(periodic));
        g.set_attr("Scene", AttrValue::String(h.scene.clone()));
        g.set_attr("Step", AttrValue::U64Array(vec![h.step]));
        g.set_attr("Code", AttrValue::AsciiString("SWIFT".into()));
        g.set_attr("MassTable", AttrValue::F64Array(vec![0.0; PARTICLE_TYPES]));
        g.set_attr(
            "Flag_Entropy_ICs",
            AttrValue::U32Array(vec![0; PARTICLE_TYPES]),
        );
        g.set_attr("Redshift", AttrValue::F64Array(vec![0.0]));
        g.set_attr("Scale-factor", AttrValue::F64Array(vec![1.0]));
    });
}

/// `/Parameters` attribute of SWIFT's periodic flag, which yt reads for every axis.
const PERIODIC: &str = "InitialConditions:periodic";
/// `/Header` attribute of the periodic axes, one flag each.
const PERIODIC_AXES: &str = "PeriodicAxes";

impl SnapshotHeader {
    /// Whether every axis of the dimension is periodic (SWIFT's one flag).
    pub fn all_periodic(&self) -> bool {
        let dim = usize::try_from(self.dimension).unwrap_or(0).min(3);
        dim > 0 && self.periodic[..dim].iter().all(|&p| p)
    }
}

/// The groups by which yt (`Policy`, `HydroScheme`, `SubgridScheme`) and pynbody
/// (`Policy`, `Cosmology`) tell a SWIFT snapshot from a GADGET one, saying that the run is
/// not cosmological (scale factor 1, no comoving units). Scalars: yt converts them with
/// `int()`, which numpy refuses for arrays, and pynbody takes either.
fn add_swift_groups(fb: &mut FileBuilder) {
    add_attr_group(fb, "Policy", |g| {
        g.set_attr("cosmological integration", AttrValue::I32(0));
    });
    add_attr_group(fb, "Cosmology", |g| {
        g.set_attr("Cosmological run", AttrValue::I32(0));
    });
    add_attr_group(fb, "HydroScheme", |g| {
        g.set_attr("Scheme", AttrValue::String("SPMHD (spmhd)".into()));
    });
    add_attr_group(fb, "SubgridScheme", |_| {});
}

fn add_units(fb: &mut FileBuilder, group: &str) {
    add_attr_group(fb, group, |g| {
        for (name, cgs) in UNITS {
            g.set_attr(name, AttrValue::F64Array(vec![cgs]));
        }
    });
}

fn add_attr_group(fb: &mut FileBuilder, name: &str, fill: impl FnOnce(&mut GroupBuilder)) {
    let mut group = fb.create_group(name);
    fill(&mut group);
    fb.add_group(group.finish());
}

/// `/PartType0`: one chunked, shuffled and deflated dataset per column. Shuffle groups the
/// bytes of equal significance of neighbouring doubles, which is what lets deflate find
/// the repeated exponents; both filters are built into every HDF5 reader, and both are
/// lossless, so doubles come back bit for bit.
fn add_particles(fb: &mut FileBuilder, rows: u64, columns: &[Column]) {
    let mut group = fb.create_group("PartType0");
    // At least one row a chunk: HDF5 forbids zero-sized chunk dimensions, even for an
    // empty dataset.
    let chunk_rows = rows.clamp(1, CHUNK_ROWS);
    for column in columns {
        let ds = group.create_dataset(&column.name);
        match &column.data {
            ColumnData::F64 { width, values } if *width > 1 => {
                let width = *width as u64;
                ds.with_f64_data(values)
                    .with_shape(&[rows, width])
                    .with_chunks(&[chunk_rows, width]);
            }
            ColumnData::F64 { values, .. } => {
                ds.with_f64_data(values).with_chunks(&[chunk_rows]);
            }
            ColumnData::U64(values) => {
                ds.with_u64_data(values).with_chunks(&[chunk_rows]);
            }
            ColumnData::U8(values) => {
                ds.with_u8_data(values).with_chunks(&[chunk_rows]);
            }
        }
        ds.with_shuffle().with_deflate(DEFLATE_LEVEL);
        if let Some((_, [m, l, t, i], description)) =
            DATASET_UNITS.iter().find(|(name, ..)| *name == column.name)
        {
            for (unit, exponent) in [("U_M", m), ("U_L", l), ("U_t", t), ("U_I", i)] {
                ds.set_attr(
                    &format!("{unit} exponent"),
                    AttrValue::F64Array(vec![f64::from(*exponent)]),
                );
            }
            ds.set_attr("U_T exponent", AttrValue::F64Array(vec![0.0]));
            ds.set_attr("a-scale exponent", AttrValue::F64Array(vec![0.0]));
            ds.set_attr("Description", AttrValue::String((*description).into()));
        }
    }
    fb.add_group(group.finish());
}

/// Counts and hashes what passes through it, so the digest is of exactly the bytes written.
struct HashingWriter<W> {
    inner: W,
    hasher: Sha256,
    bytes: u64,
}

impl<W: Write> HashingWriter<W> {
    fn new(inner: W) -> Self {
        Self {
            inner,
            hasher: Sha256::new(),
            bytes: 0,
        }
    }

    fn finish(self) -> WrittenFile {
        WrittenFile {
            bytes: self.bytes,
            sha256: hex::encode(self.hasher.finalize()),
        }
    }
}

impl<W: Write> Write for HashingWriter<W> {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let n = self.inner.write(buf)?;
        // Hash only what the inner writer accepted: a short write is retried with the rest.
        self.hasher.update(&buf[..n]);
        self.bytes += n as u64;
        Ok(n)
    }

    fn flush(&mut self) -> std::io::Result<()> {
        self.inner.flush()
    }
}

// ---------------------------------------------------------------------------------------
// Reading

fn read_header(path: &Path, file: &hdf5_pure::File) -> Result<SnapshotHeader, IoError> {
    let header = Attrs::of(path, file, "Header")?;
    let parameters = Attrs::of(path, file, "Parameters")?;
    let code = Attrs::of(path, file, "Code")?;
    let restart = Attrs::of(path, file, "Restart")?;
    let box_size = header.f64s("BoxSize")?;
    let box_size: [f64; 3] = box_size
        .try_into()
        .map_err(|_| header.bad("BoxSize", "not 3 values"))?;
    Ok(SnapshotHeader {
        time: header.f64("Time")?,
        dimension: header.i32("Dimension")?,
        num_part: header.gas_count("NumPart_Total")?,
        box_size,
        origin: match header.map.contains_key("Origin") {
            true => header
                .f64s("Origin")?
                .try_into()
                .map_err(|_| header.bad("Origin", "not 3 values"))?,
            false => [0.0; 3],
        },
        scene: header.string("Scene")?,
        step: header.u64("Step")?,
        periodic: read_periodic(&header, &parameters)?,
        specification: parameters.string("Specification")?,
        code_name: code.string("Code")?,
        code_version: code.string("Version")?,
        git_revision: code.string("GitRevision")?,
        restart: restart.all_f64()?,
    })
}

/// The periodic axes: `PeriodicAxes`, else SWIFT's one flag for each of the dimension's
/// axes (absent from snapshots written before the SWIFT readers' metadata: none).
fn read_periodic(header: &Attrs, parameters: &Attrs) -> Result<[bool; 3], IoError> {
    if header.map.contains_key(PERIODIC_AXES) {
        let flags = header
            .get(PERIODIC_AXES)?
            .to_i64s()
            .filter(|f| f.len() == 3)
            .ok_or_else(|| header.bad(PERIODIC_AXES, "not 3 integer flags"))?;
        return Ok(std::array::from_fn(|k| flags[k] != 0));
    }
    let all = parameters.map.contains_key(PERIODIC) && parameters.i32(PERIODIC)? != 0;
    let dim = usize::try_from(header.i32("Dimension")?).unwrap_or(0);
    Ok(std::array::from_fn(|k| all && k < dim))
}

/// The attributes of one group, with typed getters whose errors name the group and key.
struct Attrs<'a> {
    path: &'a Path,
    group: &'static str,
    map: HashMap<String, AttrValue>,
}

impl<'a> Attrs<'a> {
    fn of(path: &'a Path, file: &hdf5_pure::File, group: &'static str) -> Result<Self, IoError> {
        let map = file
            .group(group)
            .and_then(|g| g.attrs())
            .map_err(hdf5_error(path))?;
        Ok(Self { path, group, map })
    }

    fn bad(&self, name: &str, what: &str) -> IoError {
        layout_error(self.path, format!("/{}/{name}: {what}", self.group))
    }

    fn get(&self, name: &str) -> Result<&AttrValue, IoError> {
        self.map.get(name).ok_or_else(|| self.bad(name, "missing"))
    }

    fn f64(&self, name: &str) -> Result<f64, IoError> {
        self.get(name)?
            .as_f64()
            .ok_or_else(|| self.bad(name, "not one float"))
    }

    fn f64s(&self, name: &str) -> Result<Vec<f64>, IoError> {
        self.get(name)?
            .to_f64s()
            .ok_or_else(|| self.bad(name, "not floats"))
    }

    fn u64(&self, name: &str) -> Result<u64, IoError> {
        self.get(name)?
            .as_u64()
            .ok_or_else(|| self.bad(name, "not one unsigned integer"))
    }

    fn i32(&self, name: &str) -> Result<i32, IoError> {
        self.get(name)?
            .as_i64()
            .and_then(|v| i32::try_from(v).ok())
            .ok_or_else(|| self.bad(name, "not one 32-bit integer"))
    }

    /// Index 0 (gas) of a GADGET per-type count array.
    fn gas_count(&self, name: &str) -> Result<u64, IoError> {
        let counts = self
            .get(name)?
            .to_u64s()
            .ok_or_else(|| self.bad(name, "not unsigned integers"))?;
        match counts.as_slice() {
            [gas, ..] if counts.len() == PARTICLE_TYPES => Ok(*gas),
            _ => Err(self.bad(name, "not 6 counts")),
        }
    }

    fn string(&self, name: &str) -> Result<String, IoError> {
        self.get(name)?
            .as_str()
            .map(str::to_string)
            .ok_or_else(|| self.bad(name, "not a string"))
    }

    fn all_f64(&self) -> Result<BTreeMap<String, f64>, IoError> {
        self.map
            .keys()
            .map(|name| Ok((name.clone(), self.f64(name)?)))
            .collect()
    }
}

fn read_columns(
    path: &Path,
    file: &hdf5_pure::File,
    bound: DataBound,
) -> Result<Vec<Column>, IoError> {
    let group = file.group("PartType0").map_err(hdf5_error(path))?;
    let mut names = group.datasets().map_err(hdf5_error(path))?;
    names.sort();
    names
        .into_iter()
        .map(|name| {
            let ds = group.dataset(&name).map_err(hdf5_error(path))?;
            let data = read_column(path, &name, &ds, bound)?;
            Ok(Column { name, data })
        })
        .collect()
}

/// One dataset as a [`ColumnData`], chosen by its stored type and rank, never by its name:
/// hdf5-pure's typed readers convert, so reading with the wrong one would silently lose
/// bits rather than fail.
fn read_column(
    path: &Path,
    name: &str,
    ds: &hdf5_pure::Dataset,
    bound: DataBound,
) -> Result<ColumnData, IoError> {
    let rows = bound.rows;
    let bad = |what: String| layout_error(path, format!("/PartType0/{name}: {what}"));
    let shape = ds.shape().map_err(hdf5_error(path))?;
    let dtype = ds.dtype().map_err(hdf5_error(path))?;
    if shape.first() != Some(&rows) {
        return Err(bad(format!("shape {shape:?} for {rows} particles")));
    }
    let width = shape.get(1).copied().unwrap_or(1);
    let bytes = rows
        .checked_mul(width)
        .and_then(|n| n.checked_mul(8))
        .filter(|&b| width <= MAX_WIDTH && b <= bound.max_bytes);
    if bytes.is_none() {
        return Err(bad(format!(
            "shape {shape:?} declares more data than the file can hold"
        )));
    }
    let data = match (dtype, shape.as_slice()) {
        (DType::F64, [_]) => ColumnData::F64 {
            width: 1,
            values: ds.read_f64().map_err(hdf5_error(path))?,
        },
        (DType::F64, [_, width]) if *width > 0 => ColumnData::F64 {
            width: usize::try_from(*width).map_err(|_| bad("width too large".into()))?,
            values: ds.read_f64().map_err(hdf5_error(path))?,
        },
        (DType::U64, [_]) => ColumnData::U64(ds.read_u64().map_err(hdf5_error(path))?),
        (DType::U8, [_]) => ColumnData::U8(ds.read_u8().map_err(hdf5_error(path))?),
        (dtype, _) => return Err(bad(format!("unsupported {dtype} of shape {shape:?}"))),
    };
    check_length(&data, rows).map_err(bad)?;
    Ok(data)
}

/// Guards against a dataset whose stored extent and decoded length disagree.
fn check_length(data: &ColumnData, rows: u64) -> Result<(), String> {
    let (width, len) = match data {
        ColumnData::F64 { width, values } => (*width as u64, values.len()),
        ColumnData::U64(values) => (1, values.len()),
        ColumnData::U8(values) => (1, values.len()),
    };
    if rows.checked_mul(width) == Some(len as u64) {
        Ok(())
    } else {
        Err(format!("{len} values for {rows} rows of width {width}"))
    }
}

// ---------------------------------------------------------------------------------------
// Errors

fn hdf5_error(path: &Path) -> impl Fn(hdf5_pure::Error) -> IoError + '_ {
    move |err| match err {
        hdf5_pure::Error::Io(source) => IoError::Fs {
            path: path.display().to_string(),
            source,
        },
        other => IoError::Hdf5 {
            path: path.display().to_string(),
            message: other.to_string(),
        },
    }
}

fn layout_error(path: &Path, message: impl Into<String>) -> IoError {
    IoError::Layout {
        path: path.display().to_string(),
        message: message.into(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// splitmix64: a deterministic source of arbitrary bit patterns, without a crate.
    struct Bits(u64);

    impl Bits {
        fn next(&mut self) -> u64 {
            self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
            let mut z = self.0;
            z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
            z ^ (z >> 31)
        }

        /// Any double but NaN: subnormals, infinities and both zeros included.
        fn f64(&mut self) -> f64 {
            loop {
                let v = f64::from_bits(self.next());
                if !v.is_nan() {
                    return v;
                }
            }
        }
    }

    fn header(num_part: u64) -> SnapshotHeader {
        SnapshotHeader {
            time: 0.125,
            dimension: 3,
            num_part,
            box_size: [1.0, 0.5, 0.25],
            origin: [-0.5, 0.0, 0.25],
            scene: "sod".into(),
            step: 42,
            periodic: [false; 3],
            specification: r#"{"scene":"sod","dim":3}"#.into(),
            code_name: "spmhd".into(),
            code_version: "0.1.0".into(),
            git_revision: "abc123".into(),
            restart: BTreeMap::from([
                ("dt".to_string(), 1.5e-4),
                ("e_tot_initial".to_string(), -0.0),
                ("t_next_snapshot".to_string(), 0.15),
            ]),
        }
    }

    /// A snapshot with random doubles, its columns already sorted by name as a read returns.
    fn random_snapshot(rows: usize, seed: u64) -> Snapshot {
        let mut bits = Bits(seed);
        let mut coords: Vec<f64> = (0..rows * 3).map(|_| bits.f64()).collect();
        if let Some(first) = coords.first_mut() {
            *first = -0.0;
        }
        let densities: Vec<f64> = (0..rows).map(|_| bits.f64()).collect();
        let ids: Vec<u64> = (0..rows).map(|_| bits.next()).collect();
        let flags: Vec<u8> = (0..rows).map(|_| (bits.next() % 2) as u8).collect();
        let mut columns = vec![
            Column {
                name: "Coordinates".into(),
                data: ColumnData::F64 {
                    width: 3,
                    values: coords,
                },
            },
            Column {
                name: "Densities".into(),
                data: ColumnData::F64 {
                    width: 1,
                    values: densities,
                },
            },
            Column {
                name: "IsBoundary".into(),
                data: ColumnData::U8(flags),
            },
            Column {
                name: "ParticleIDs".into(),
                data: ColumnData::U64(ids),
            },
        ];
        columns.sort_by(|a, b| a.name.cmp(&b.name));
        Snapshot {
            header: header(rows as u64),
            columns,
        }
    }

    /// Equality on the bits of every double, so that -0.0 != 0.0 would be caught.
    fn assert_bitwise_equal(a: &Snapshot, b: &Snapshot) {
        assert_eq!(a, b);
        assert_eq!(a.header.time.to_bits(), b.header.time.to_bits());
        for (x, y) in a.columns.iter().zip(&b.columns) {
            if let (ColumnData::F64 { values: u, .. }, ColumnData::F64 { values: v, .. }) =
                (&x.data, &y.data)
            {
                let ub: Vec<u64> = u.iter().map(|f| f.to_bits()).collect();
                let vb: Vec<u64> = v.iter().map(|f| f.to_bits()).collect();
                assert_eq!(ub, vb, "{}", x.name);
            }
        }
        for (k, v) in &a.header.restart {
            assert_eq!(v.to_bits(), b.header.restart[k].to_bits(), "{k}");
        }
    }

    #[test]
    fn round_trip_is_bit_exact() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("snapshot_0003.h5");
        let snap = random_snapshot(1000, 7);
        let written = write_snapshot(&path, &snap).unwrap();
        let back = read_snapshot(&path).unwrap();
        assert_bitwise_equal(&snap, &back);
        assert_eq!(written.bytes, fs::metadata(&path).unwrap().len());
    }

    /// What swiftsimio, yt and pynbody look for beyond the contract (their readers are
    /// run on real snapshots by `tests/readers.rs`): the format's name, the groups that
    /// say "SWIFT, not cosmological", the periodic flag and each dataset's units.
    #[test]
    fn the_swift_readers_metadata_is_written() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("snapshot_0000.h5");
        let mut snap = random_snapshot(10, 2);
        (snap.header.dimension, snap.header.periodic) = (2, [true, true, false]);
        write_snapshot(&path, &snap).unwrap();
        let read = read_snapshot(&path).unwrap().header;
        assert_eq!(read.periodic, [true, true, false]);
        // The 2D snapshot is periodic on both its axes: SWIFT's flag is set.
        assert!(read.all_periodic());
        let file = hdf5_pure::File::open(&path).unwrap();
        let attrs = |group: &str| file.group(group).unwrap().attrs().unwrap();
        assert_eq!(attrs("Header")["Code"].as_str(), Some("SWIFT"));
        assert_eq!(attrs("Code")["Code"].as_str(), Some("spmhd"));
        assert_eq!(
            attrs("Policy")["cosmological integration"].as_i64(),
            Some(0)
        );
        assert_eq!(attrs("Cosmology")["Cosmological run"].as_i64(), Some(0));
        assert_eq!(attrs("Parameters")[PERIODIC].as_i64(), Some(1));
        for group in ["HydroScheme", "SubgridScheme"] {
            assert!(file.group(group).is_ok(), "{group}");
        }
        for group in ["Units", "InternalCodeUnits"] {
            let units = attrs(group);
            let cgs = |name: &str| units[name].to_f64s().unwrap()[0];
            // mu0 = 4 pi 1e-2 g cm s^-2 A^-2 is 1 in code units.
            let mu0 = 4.0 * std::f64::consts::PI * 1e-2 * cgs("Unit current in cgs (U_I)").powi(2)
                / (cgs("Unit mass in cgs (U_M)") * cgs("Unit length in cgs (U_L)")
                    / cgs("Unit time in cgs (U_t)").powi(2));
            assert!((mu0 - 1.0).abs() < 1e-15, "{group}: mu0 = {mu0}");
        }
        let exponents = |name: &str| {
            let a = file
                .dataset(&format!("PartType0/{name}"))
                .unwrap()
                .attrs()
                .unwrap();
            ["U_M", "U_L", "U_t", "U_I", "U_T", "a-scale"]
                .map(|u| a[&format!("{u} exponent")].to_f64s().unwrap()[0])
        };
        assert_eq!(exponents("Densities"), [1.0, -3.0, 0.0, 0.0, 0.0, 0.0]);
        assert_eq!(exponents("Coordinates"), [0.0, 1.0, 0.0, 0.0, 0.0, 0.0]);
        assert_eq!(exponents("ParticleIDs"), [0.0; 6]);
    }

    #[test]
    fn columns_come_back_sorted_by_name() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("snapshot_0000.h5");
        let mut snap = random_snapshot(10, 1);
        snap.columns.reverse();
        write_snapshot(&path, &snap).unwrap();
        snap.columns.sort_by(|a, b| a.name.cmp(&b.name));
        assert_bitwise_equal(&snap, &read_snapshot(&path).unwrap());
    }

    #[test]
    fn empty_and_odd_snapshots_round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("snapshot_0000.h5");
        let mut snap = random_snapshot(0, 3);
        snap.header.restart.clear();
        snap.header.git_revision = String::new();
        snap.header.specification = r#"{"scene":"sod","note":"ρ ≥ 0"}"#.into();
        write_snapshot(&path, &snap).unwrap();
        assert_bitwise_equal(&snap, &read_snapshot(&path).unwrap());

        let single = random_snapshot(1, 4);
        write_snapshot(&path, &single).unwrap();
        assert_bitwise_equal(&single, &read_snapshot(&path).unwrap());
    }

    #[test]
    fn several_chunks_round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("snapshot_0001.h5");
        let snap = random_snapshot(CHUNK_ROWS as usize * 2 + 17, 11);
        write_snapshot(&path, &snap).unwrap();
        assert_bitwise_equal(&snap, &read_snapshot(&path).unwrap());
    }

    #[test]
    fn no_temporary_remains_and_the_hash_matches_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("snapshot_0002.h5");
        let written = write_snapshot(&path, &random_snapshot(100, 5)).unwrap();
        let names: Vec<_> = fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names, ["snapshot_0002.h5"]);
        assert_eq!(sha256_file(&path).unwrap(), written);
        assert_eq!(written.sha256.len(), 64);
    }

    #[test]
    fn an_inconsistent_snapshot_is_refused_before_writing() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("snapshot_0002.h5");
        let mut snap = random_snapshot(10, 5);
        snap.header.num_part = 11;
        assert!(matches!(
            write_snapshot(&path, &snap),
            Err(IoError::Layout { .. })
        ));
        let mut twice = random_snapshot(10, 5);
        twice.columns.push(twice.columns[0].clone());
        assert!(matches!(
            write_snapshot(&path, &twice),
            Err(IoError::Layout { .. })
        ));
        assert_eq!(fs::read_dir(dir.path()).unwrap().count(), 0);
    }

    #[test]
    fn deflate_is_on() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("snapshot_0004.h5");
        let rows = 100_000;
        let mut snap = random_snapshot(0, 0);
        snap.header.num_part = rows as u64;
        snap.columns = vec![
            Column {
                name: "Coordinates".into(),
                data: ColumnData::F64 {
                    width: 3,
                    values: (0..rows * 3).map(|i| (i / 3) as f64 * 1e-3).collect(),
                },
            },
            Column {
                name: "Masses".into(),
                data: ColumnData::F64 {
                    width: 1,
                    values: vec![1e-5; rows],
                },
            },
            Column {
                name: "ParticleIDs".into(),
                data: ColumnData::U64((0..rows as u64).collect()),
            },
        ];
        let raw = (rows * (3 + 1 + 1) * 8) as u64;
        let written = write_snapshot(&path, &snap).unwrap();
        assert!(
            written.bytes * 4 < raw,
            "{} bytes for {raw} raw",
            written.bytes
        );
        let file = hdf5_pure::File::open(&path).unwrap();
        let ds = file.dataset("PartType0/Coordinates").unwrap();
        assert_eq!(ds.chunk_shape().unwrap(), Some(vec![CHUNK_ROWS, 3]));
        // HDF5 filter ids: 1 deflate, 2 shuffle.
        let filters = ds.filters();
        assert!(filters.contains(&1) && filters.contains(&2), "{filters:?}");
    }

    #[test]
    fn a_truncated_or_garbled_file_is_an_error_not_a_panic() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("snapshot_0005.h5");
        write_snapshot(&path, &random_snapshot(5000, 9)).unwrap();
        let bytes = fs::read(&path).unwrap();
        let cut = dir.path().join("cut.h5");
        let len = bytes.len();
        for keep in [0, 7, 100, 1000, len / 3, len / 2, len - 100, len - 1] {
            fs::write(&cut, &bytes[..keep]).unwrap();
            assert!(read_snapshot(&cut).is_err(), "kept {keep} of {len} bytes");
        }
        assert!(matches!(
            read_snapshot(&dir.path().join("missing.h5")),
            Err(IoError::Fs { .. } | IoError::Hdf5 { .. })
        ));
    }
}
