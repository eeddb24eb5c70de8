//! Initial-conditions files: the SWIFT/GADGET IC convention that spmhd's own snapshots
//! also follow (`shared/contract.md`, "The second wave's outside").
//!
//! `/Header`: `BoxSize` (one value or one per axis), `Dimension`, `NumPart_Total` (gas at
//! index 0; one count is accepted too), optional `Origin` and `Time`. `/PartType0`:
//! `Coordinates`, `Velocities`, `Masses`, `InternalEnergies` (or SWIFT's
//! `InternalEnergy`), `ParticleIDs`; optional `SmoothingLengths` (or `SmoothingLength`),
//! `MagneticFluxDensities`, `IsBoundary`. Floats may be stored as f32 or f64, IDs and
//! flags as any integer type; every other dataset is ignored, unread.
//!
//! A file may be hostile: only the datasets above are opened, each must have one row a
//! particle and at most [`MAX_WIDTH`] columns, and the particle count is capped by the
//! caller, so what is decoded is bounded by that cap whatever the file declares. A
//! reader that panics on a malformed file is reported as an error of that file.
//! What the values mean (finite, positive, unique) is checked by `crate::ic`.

use std::collections::HashMap;
use std::path::Path;

use hdf5_pure::{AttrValue, DType};

/// Columns wider than this are refused (vectors have 3 components).
const MAX_WIDTH: u64 = 3;

/// What went wrong, naming the dataset or attribute (`/PartType0/Masses`, `/Header`).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{place}: {message}")]
pub struct IcFileError {
    pub place: String,
    pub message: String,
}

fn err(place: impl Into<String>, message: impl Into<String>) -> IcFileError {
    IcFileError {
        place: place.into(),
        message: message.into(),
    }
}

/// The contents of an initial-conditions file, as stored (not yet checked for meaning).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct IcFile {
    pub dimension: i64,
    /// Per axis; one stored value is a cube.
    pub box_size: [f64; 3],
    /// Scene coordinates = file coordinates + origin (absent: zero).
    pub origin: [f64; 3],
    /// `/Header` `Time`, 0 when absent.
    pub time: f64,
    /// Rows, each padded to 3 components.
    pub coordinates: Vec<[f64; 3]>,
    pub velocities: Vec<[f64; 3]>,
    pub masses: Vec<f64>,
    pub internal_energies: Vec<f64>,
    pub ids: Vec<u64>,
    pub smoothing_lengths: Option<Vec<f64>>,
    pub magnetic: Option<Vec<[f64; 3]>>,
    pub boundary: Option<Vec<u8>>,
    /// The names of the datasets read, as the file spells them.
    pub fields: Vec<String>,
    /// Which axes the run that wrote it had periodic, for an spmhd snapshot (its
    /// `/Restart` `domain_periodic_{x,y,z}`).
    pub periodic: Option<[bool; 3]>,
}

/// The spellings of the specific internal energy's dataset, the contract's first.
pub const ENERGIES: [&str; 2] = ["InternalEnergies", "InternalEnergy"];
/// The spellings of the smoothing lengths' dataset, the contract's first.
pub const LENGTHS: [&str; 2] = ["SmoothingLengths", "SmoothingLength"];

/// Reads `path` as an initial-conditions file of at most `max_particles` particles.
pub fn read_initial_conditions(path: &Path, max_particles: u64) -> Result<IcFile, IcFileError> {
    let read = || read_file(path, max_particles);
    std::panic::catch_unwind(read)
        .unwrap_or_else(|_| Err(err("file", "malformed HDF5 (the reader gave up on it)")))
}

fn read_file(path: &Path, max_particles: u64) -> Result<IcFile, IcFileError> {
    let file =
        hdf5_pure::File::open(path).map_err(|e| err("file", format!("not an HDF5 file: {e}")))?;
    let header = file
        .group("Header")
        .and_then(|g| g.attrs())
        .map_err(|e| err("/Header", format!("missing or unreadable: {e}")))?;
    let h = Header(header);
    let n = h.count("NumPart_Total")?;
    if n > max_particles {
        return Err(err(
            "/Header/NumPart_Total",
            format!("{n} particles, more than the limit of {max_particles}"),
        ));
    }
    if n == 0 {
        return Err(err("/Header/NumPart_Total", "no gas particles"));
    }
    let group = file
        .group("PartType0")
        .map_err(|e| err("/PartType0", format!("missing or unreadable: {e}")))?;
    let names = group
        .datasets()
        .map_err(|e| err("/PartType0", format!("unreadable: {e}")))?;
    let mut out = IcFile {
        dimension: h.int("Dimension")?,
        box_size: h.box_size()?,
        origin: h.optional_vec3("Origin")?.unwrap_or([0.0; 3]),
        time: h.optional_f64("Time")?.unwrap_or(0.0),
        ..IcFile::default()
    };
    let mut fields = Vec::new();
    // The dataset by the first of its spellings the file has, if any.
    let mut open = |choices: &[&str]| -> Result<Option<Dataset>, IcFileError> {
        let Some(name) = choices.iter().find(|c| names.iter().any(|n| n == *c)) else {
            return Ok(None);
        };
        let ds = group
            .dataset(name)
            .map_err(|e| err(format!("/PartType0/{name}"), format!("unreadable: {e}")))?;
        fields.push(name.to_string());
        Ok(Some(Dataset::new(name, ds, n)?))
    };
    let missing = |choices: &[&str]| {
        err(
            format!("/PartType0/{}", choices[0]),
            "required dataset is missing",
        )
    };
    let (c, v, m, ids) = (["Coordinates"], ["Velocities"], ["Masses"], ["ParticleIDs"]);
    out.coordinates = open(&c)?.ok_or_else(|| missing(&c))?.vectors()?;
    out.velocities = open(&v)?.ok_or_else(|| missing(&v))?.vectors()?;
    out.masses = open(&m)?.ok_or_else(|| missing(&m))?.scalars()?;
    out.internal_energies = open(&ENERGIES)?
        .ok_or_else(|| missing(&ENERGIES))?
        .scalars()?;
    out.ids = open(&ids)?.ok_or_else(|| missing(&ids))?.ids()?;
    out.smoothing_lengths = open(&LENGTHS)?.map(|d| d.scalars()).transpose()?;
    out.magnetic = open(&["MagneticFluxDensities"])?
        .map(|d| d.vectors())
        .transpose()?;
    out.boundary = open(&["IsBoundary"])?.map(|d| d.flags()).transpose()?;
    out.fields = fields;
    out.periodic = restart_periodic(&file);
    Ok(out)
}

/// The periodic axes an spmhd snapshot's `/Restart` records, if it has them.
fn restart_periodic(file: &hdf5_pure::File) -> Option<[bool; 3]> {
    let attrs = file.group("Restart").and_then(|g| g.attrs()).ok()?;
    let axis = |a: &str| {
        attrs
            .get(&format!("domain_periodic_{a}"))
            .and_then(AttrValue::as_f64)
            .map(|p| p != 0.0)
    };
    Some([axis("x")?, axis("y")?, axis("z")?])
}

/// `/Header`'s attributes with getters that accept what h5py and SWIFT write (scalars or
/// one-element arrays, any integer width).
struct Header(HashMap<String, AttrValue>);

impl Header {
    fn get(&self, name: &str) -> Result<&AttrValue, IcFileError> {
        self.0
            .get(name)
            .ok_or_else(|| err(format!("/Header/{name}"), "required attribute is missing"))
    }

    fn int(&self, name: &str) -> Result<i64, IcFileError> {
        self.get(name)?
            .as_i64()
            .ok_or_else(|| err(format!("/Header/{name}"), "not one integer"))
    }

    /// The gas count: index 0 of GADGET's six per-type counts, or a single count.
    fn count(&self, name: &str) -> Result<u64, IcFileError> {
        let counts = self
            .get(name)?
            .to_u64s()
            .ok_or_else(|| err(format!("/Header/{name}"), "not non-negative integers"))?;
        match counts.as_slice() {
            [gas] => Ok(*gas),
            [gas, _, _, _, _, _] => Ok(*gas),
            _ => Err(err(format!("/Header/{name}"), "not 1 or 6 counts")),
        }
    }

    fn floats(&self, name: &str) -> Result<Vec<f64>, IcFileError> {
        let v = self.get(name)?;
        v.to_f64s()
            .or_else(|| {
                v.to_i64s()
                    .map(|i| i.into_iter().map(|x| x as f64).collect())
            })
            .ok_or_else(|| err(format!("/Header/{name}"), "not numbers"))
    }

    fn box_size(&self) -> Result<[f64; 3], IcFileError> {
        match self.floats("BoxSize")?.as_slice() {
            [l] => Ok([*l; 3]),
            [x, y, z] => Ok([*x, *y, *z]),
            _ => Err(err("/Header/BoxSize", "not 1 or 3 values")),
        }
    }

    fn optional_vec3(&self, name: &str) -> Result<Option<[f64; 3]>, IcFileError> {
        if !self.0.contains_key(name) {
            return Ok(None);
        }
        match self.floats(name)?.as_slice() {
            [x, y, z] => Ok(Some([*x, *y, *z])),
            _ => Err(err(format!("/Header/{name}"), "not 3 values")),
        }
    }

    fn optional_f64(&self, name: &str) -> Result<Option<f64>, IcFileError> {
        if !self.0.contains_key(name) {
            return Ok(None);
        }
        match self.floats(name)?.as_slice() {
            [t] => Ok(Some(*t)),
            _ => Err(err(format!("/Header/{name}"), "not one value")),
        }
    }
}

/// One dataset whose first dimension has been checked to be the particle count.
struct Dataset {
    place: String,
    ds: hdf5_pure::Dataset,
    dtype: DType,
    width: usize,
    rows: usize,
}

impl Dataset {
    fn new(name: &str, ds: hdf5_pure::Dataset, rows: u64) -> Result<Self, IcFileError> {
        let place = format!("/PartType0/{name}");
        let shape = ds
            .shape()
            .map_err(|e| err(&place, format!("unreadable shape: {e}")))?;
        let dtype = ds
            .dtype()
            .map_err(|e| err(&place, format!("unreadable type: {e}")))?;
        let width = match shape.as_slice() {
            [r] if *r == rows => 1,
            [r, w] if *r == rows && (1..=MAX_WIDTH).contains(w) => *w,
            _ => {
                return Err(err(
                    &place,
                    format!("shape {shape:?}: expected ({rows},) or ({rows}, 1..=3)"),
                ))
            }
        };
        let rows = usize::try_from(rows).map_err(|_| err(&place, "too many rows"))?;
        Ok(Dataset {
            place,
            ds,
            dtype,
            width: width as usize,
            rows,
        })
    }

    fn bad_type(&self, want: &str) -> IcFileError {
        err(
            &self.place,
            format!("stored as {}, expected {want}", self.dtype),
        )
    }

    fn read_err(&self) -> impl Fn(hdf5_pure::Error) -> IcFileError + '_ {
        move |e| err(&self.place, format!("unreadable: {e}"))
    }

    /// The values as f64, from f32 or f64 storage.
    fn floats(&self) -> Result<Vec<f64>, IcFileError> {
        let values = match self.dtype {
            DType::F64 => self.ds.read_f64().map_err(self.read_err())?,
            DType::F32 => self
                .ds
                .read_f32()
                .map_err(self.read_err())?
                .into_iter()
                .map(f64::from)
                .collect(),
            _ => return Err(self.bad_type("f32 or f64")),
        };
        self.check_len(values)
    }

    fn check_len<T>(&self, values: Vec<T>) -> Result<Vec<T>, IcFileError> {
        if values.len() == self.rows * self.width {
            Ok(values)
        } else {
            Err(err(
                &self.place,
                format!("{} values for {} rows", values.len(), self.rows),
            ))
        }
    }

    /// Refuses a dataset of more than one column.
    fn one_column(&self) -> Result<(), IcFileError> {
        if self.width == 1 {
            Ok(())
        } else {
            Err(err(&self.place, "expected one value a particle"))
        }
    }

    fn scalars(self) -> Result<Vec<f64>, IcFileError> {
        self.one_column()?;
        self.floats()
    }

    /// Rows of 1 to 3 components, padded with zeros to 3.
    fn vectors(self) -> Result<Vec<[f64; 3]>, IcFileError> {
        let w = self.width;
        let values = self.floats()?;
        Ok(values
            .chunks_exact(w)
            .map(|c| std::array::from_fn(|k| c.get(k).copied().unwrap_or(0.0)))
            .collect())
    }

    /// Integers of any width as u64; a negative one is refused.
    fn ints(&self) -> Result<Vec<u64>, IcFileError> {
        let negative = || err(&self.place, "holds a negative value");
        let signed = |v: Vec<i64>| -> Result<Vec<u64>, IcFileError> {
            v.into_iter()
                .map(|x| u64::try_from(x).map_err(|_| negative()))
                .collect()
        };
        let values = match self.dtype {
            DType::U64 => self.ds.read_u64().map_err(self.read_err())?,
            DType::U32 | DType::U16 => self
                .ds
                .read_u32()
                .map_err(self.read_err())?
                .into_iter()
                .map(u64::from)
                .collect(),
            DType::U8 => self
                .ds
                .read_u8()
                .map_err(self.read_err())?
                .into_iter()
                .map(u64::from)
                .collect(),
            DType::I64 => signed(self.ds.read_i64().map_err(self.read_err())?)?,
            DType::I32 | DType::I16 | DType::I8 => signed(
                self.ds
                    .read_i32()
                    .map_err(self.read_err())?
                    .into_iter()
                    .map(i64::from)
                    .collect(),
            )?,
            _ => return Err(self.bad_type("an integer type")),
        };
        self.check_len(values)
    }

    fn ids(self) -> Result<Vec<u64>, IcFileError> {
        self.one_column()?;
        self.ints()
    }

    /// 0 or 1 a particle.
    fn flags(self) -> Result<Vec<u8>, IcFileError> {
        self.one_column()?;
        self.ints()?
            .into_iter()
            .map(|f| match f {
                0 | 1 => Ok(f as u8),
                _ => Err(err(&self.place, format!("holds {f}; flags are 0 or 1"))),
            })
            .collect()
    }
}
