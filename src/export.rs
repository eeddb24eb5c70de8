//! Exports of a snapshot to other codes' formats; today Phantom's native dump, which
//! splash and sarracen read (`spmhd export --format phantom`, and the download
//! `GET /v1/jobs/{id}/snapshots/{index}?format=phantom`). `docs/phantom.md` is the user's
//! account of what is written and why.
//!
//! This module maps a snapshot (through `io::snapshot`) and its stored run specification
//! to the tags of a Phantom dump; `io::phantom` writes the bytes. It reads the
//! specification as JSON rather than as `spec::RunConfig`, so that a snapshot written by
//! an older or newer spmhd, whose specification has other fields, still exports.

use std::path::Path;
use std::str::FromStr;

use serde_json::Value;

use crate::io::phantom::{self, Array, ArrayData, Block, Dump, FormatError, Header};
use crate::io::snapshot::{self, Column, ColumnData, Snapshot, WrittenFile};
use crate::io::IoError;

/// The formats `spmhd export --format` and `?format=` take.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    Phantom,
}

/// The names of [`Format`], as errors list them.
pub const FORMAT_NAMES: &str = "phantom";

impl FromStr for Format {
    type Err = ExportError;

    fn from_str(text: &str) -> Result<Self, ExportError> {
        match text {
            "phantom" => Ok(Format::Phantom),
            other => Err(ExportError::UnknownFormat(other.to_string())),
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    #[error("unknown export format '{0}' (known: {FORMAT_NAMES})")]
    UnknownFormat(String),
    /// Displayed whole, without its source as a cause, so that a chain of contexts
    /// (the CLI's) says each reason once.
    #[error("{0}")]
    Io(IoError),
    /// The snapshot lacks what the format needs, or holds what it cannot carry.
    #[error("{0}")]
    Snapshot(String),
    #[error("Phantom format: {0}")]
    Format(#[from] FormatError),
}

impl From<IoError> for ExportError {
    fn from(e: IoError) -> Self {
        ExportError::Io(e)
    }
}

impl ExportError {
    /// Whether the snapshot itself cannot be exported (as opposed to a file that could
    /// not be read or written): the API answers these with 422.
    pub fn is_unexportable(&self) -> bool {
        matches!(self, ExportError::Snapshot(_) | ExportError::Format(_))
    }
}

/// Phantom's particle types (`part::igas`, `part::iboundary`), 1-based as in its files.
const ITYPE_GAS: i8 = 1;
const ITYPE_BOUNDARY: i8 = 3;

/// Entries of Phantom's per-type header arrays (`npartoftype`, `massoftype`). Phantom
/// writes `maxtypes` entries, which depends on its build; splash needs the gas and
/// boundary slots (1 and 3) and warns when fewer than its own count of base types are
/// present, so the eight base types of a dust-free build are written.
const NTYPES: usize = 8;

/// Phantom's equation-of-state codes (`eos::ieos`): 1 isothermal, 2 adiabatic.
const IEOS_ISOTHERMAL: i32 = 1;
const IEOS_ADIABATIC: i32 = 2;

/// Phantom's index of the first dust type (`part::idust`), which its header records.
const IDUST: i32 = 7;

/// Phantom's block numbers, as `readwrite_dumps` lays them out: 1 SPH particles, 2 sink
/// particles, 3 unused (sphNG's radiative transfer), 4 MHD arrays of the SPH particles.
const BLOCKS_HYDRO: usize = 2;
const BLOCKS_MHD: usize = 4;

/// Masses of one particle type may differ by this relative amount (rounding in a
/// user's initial conditions) and still be written as one `massoftype`; the first
/// particle's mass is the one written.
pub const MASS_RELATIVE_TOLERANCE: f64 = 1e-12;

/// The magnetic field unit of Phantom's code units with mu_0 = 1 (as spmhd's), in gauss,
/// for udist = umass = utime = 1: Phantom's `unit_Bfield = sqrt(umass mu0_cgs / udist) /
/// utime` with the Gaussian mu0_cgs = 4 pi.
const UMAGFD: f64 = 3.544_907_701_811_032; // sqrt(4 pi)

/// The dump of `snapshot` in `format`, written atomically to `out`.
pub fn export_file(
    format: Format,
    snapshot: &Path,
    out: &Path,
) -> Result<WrittenFile, ExportError> {
    let snap = snapshot::read_snapshot(snapshot)?;
    match format {
        Format::Phantom => Ok(phantom::write_dump(out, &phantom_dump(&snap)?)?),
    }
}

/// The bytes of the Phantom dump of the snapshot file at `path` (the API's download).
pub fn phantom_bytes(path: &Path) -> Result<Vec<u8>, ExportError> {
    let snap = snapshot::read_snapshot(path)?;
    Ok(phantom::encode(&phantom_dump(&snap)?)?)
}

/// A snapshot as a Phantom full dump.
///
/// Header: counts per type, `nblocks` 1, `ieos`, `time`, `hfact`, `gamma`, the step
/// constants, `massoftype`, the units (`udist`, `umass`, `utime` 1 and `umagfd`
/// sqrt(4 pi): code units read as cgs), and `ndim`, the snapshot's dimension (Phantom has
/// none: its files are 3D). Block 1: `itype` where there are walls, `iorig`, x, y, z, vx,
/// vy, vz, u, `pressure` (default reals), h, `alpha` and `rho` (real*4, as Phantom writes
/// h and sphNG rho); block 4, for MHD: Bx, By, Bz, `psi` (psi / c_h, as Phantom's),
/// `divB`. Positions are the scene's own coordinates (the file's plus `Origin`).
pub fn phantom_dump(snap: &Snapshot) -> Result<Dump, ExportError> {
    let h = &snap.header;
    let n = usize::try_from(h.num_part)
        .map_err(|_| ExportError::Snapshot("the particle count does not fit in memory".into()))?;
    let cols = Columns {
        columns: &snap.columns,
        rows: n,
    };
    let spec = Spec::parse(&h.specification)?;

    let x = cols.f64s("Coordinates", 3)?;
    let v = cols.f64s("Velocities", 3)?;
    let m = cols.f64s("Masses", 1)?;
    let hsml = cols.f64s("SmoothingLengths", 1)?;
    let rho = cols.f64s("Densities", 1)?;
    let u = cols.f64s("InternalEnergies", 1)?;
    let walls = cols.u8s("IsBoundary")?;
    let itype: Vec<i8> = (0..n)
        .map(|i| match walls.map(|w| w[i]) {
            Some(1) => ITYPE_BOUNDARY,
            _ => ITYPE_GAS,
        })
        .collect();
    let ids = cols.u64s("ParticleIDs")?;
    let masses = type_masses(m, &itype, ids)?;

    let n_boundary = itype.iter().filter(|&&t| t == ITYPE_BOUNDARY).count();
    let n_gas = n - n_boundary;
    let mut npartoftype = [0usize; NTYPES];
    npartoftype[type_slot(ITYPE_GAS)] = n_gas;
    npartoftype[type_slot(ITYPE_BOUNDARY)] = n_boundary;
    let mhd = cols.find("MagneticFluxDensities").is_some();

    let mut header = Header::default();
    let count32 = |k: usize| {
        i32::try_from(k).map_err(|_| {
            ExportError::Snapshot(format!("{k} particles: more than Phantom's 32-bit counts"))
        })
    };
    header.ints.push(("nparttot".into(), count32(n)?));
    header.ints.push(("ntypes".into(), count32(NTYPES)?));
    for k in npartoftype {
        header.ints.push(("npartoftype".into(), count32(k)?));
    }
    header.ints.push(("nblocks".into(), 1));
    header.ints.push(("nptmass".into(), 0));
    header.ints.push(("ndustlarge".into(), 0));
    header.ints.push(("ndustsmall".into(), 0));
    header.ints.push(("idust".into(), IDUST));
    header.ints.push(("ndim".into(), h.dimension));
    let count64 = |k: usize| {
        i64::try_from(k).map_err(|_| {
            ExportError::Snapshot(format!("{k} particles: more than Phantom's 64-bit counts"))
        })
    };
    header.int8s.push(("nparttot".into(), count64(n)?));
    header.int8s.push(("ntypes".into(), count64(NTYPES)?));
    for k in npartoftype {
        header.int8s.push(("npartoftype".into(), count64(k)?));
    }
    // spmhd's external fields are not Phantom's: none is recorded.
    header.int4s.push(("iexternalforce".into(), 0));
    header.int4s.push(("ieos".into(), spec.ieos));

    let r = &mut header.reals;
    r.push(("time".into(), h.time));
    if let Some(dt) = spec.snapshot_interval {
        r.push(("dtmax".into(), dt));
    }
    r.push(("hfact".into(), spec.hfact));
    for (tag, value) in [
        ("tolh", spec.h_tolerance),
        ("C_cour", spec.courant),
        ("C_force", spec.force_factor),
        ("alpha", spec.alpha),
        ("alphau", spec.alpha_u),
    ] {
        if let Some(value) = value {
            r.push((tag.into(), value));
        }
    }
    for mass in masses {
        r.push(("massoftype".into(), mass));
    }
    r.push(("gamma".into(), spec.gamma));
    if let Some(polyk) = spec.polyk {
        // Phantom stores 3/2 polyk (polyk = c_s^2 for an isothermal gas).
        r.push(("RK2".into(), 1.5 * polyk));
    }
    for (tag, value) in [
        ("udist", 1.0),
        ("umass", 1.0),
        ("utime", 1.0),
        ("umagfd", UMAGFD),
    ] {
        header.real8s.push((tag.into(), value));
    }

    let component = |values: &[f64], k: usize, shift: f64| -> Vec<f64> {
        values.chunks_exact(3).map(|c| c[k] + shift).collect()
    };
    let mut hydro = Vec::new();
    if n_boundary > 0 {
        hydro.push(array("itype", ArrayData::Int1(itype)));
    }
    if let Some(ids) = ids {
        let ids = ids
            .iter()
            .map(|&id| i64::try_from(id))
            .collect::<Result<Vec<i64>, _>>()
            .map_err(|_| ExportError::Snapshot("a ParticleID exceeds Phantom's iorig".into()))?;
        hydro.push(array("iorig", ArrayData::Int8(ids)));
    }
    for (k, tag) in ["x", "y", "z"].into_iter().enumerate() {
        hydro.push(array(tag, ArrayData::Real(component(x, k, h.origin[k]))));
    }
    for (k, tag) in ["vx", "vy", "vz"].into_iter().enumerate() {
        hydro.push(array(tag, ArrayData::Real(component(v, k, 0.0))));
    }
    hydro.push(array("u", ArrayData::Real(u.to_vec())));
    if cols.find("Pressures").is_some() {
        hydro.push(array(
            "pressure",
            ArrayData::Real(cols.f64s("Pressures", 1)?.to_vec()),
        ));
    }
    hydro.push(array(
        "h",
        ArrayData::Real4(single("SmoothingLengths", hsml)?),
    ));
    if cols.find("ViscosityParameters").is_some() {
        let alpha = cols.f64s("ViscosityParameters", 1)?;
        hydro.push(array(
            "alpha",
            ArrayData::Real4(single("ViscosityParameters", alpha)?),
        ));
    }
    hydro.push(array("rho", ArrayData::Real4(single("Densities", rho)?)));

    let len = h.num_part;
    let empty = Block {
        len: 0,
        arrays: vec![],
    };
    let mut blocks = vec![Block { len, arrays: hydro }, empty.clone()];
    if mhd {
        let b = cols.f64s("MagneticFluxDensities", 3)?;
        let mut arrays: Vec<Array> = ["Bx", "By", "Bz"]
            .into_iter()
            .enumerate()
            .map(|(k, tag)| array(tag, ArrayData::Real(component(b, k, 0.0))))
            .collect();
        for (name, tag) in [
            ("DivergenceCleaningScalars", "psi"),
            ("MagneticDivergences", "divB"),
        ] {
            if cols.find(name).is_some() {
                arrays.push(array(tag, ArrayData::Real(cols.f64s(name, 1)?.to_vec())));
            }
        }
        blocks.push(empty);
        blocks.push(Block { len, arrays });
    }
    debug_assert_eq!(blocks.len(), if mhd { BLOCKS_MHD } else { BLOCKS_HYDRO });

    Ok(Dump {
        file_id: file_id(snap, mhd, &spec.kernel),
        header,
        blocks,
    })
}

fn array(tag: &str, data: ArrayData) -> Array {
    Array {
        tag: tag.to_string(),
        data,
    }
}

/// The slot of a 1-based Phantom type in the per-type header arrays.
fn type_slot(itype: i8) -> usize {
    usize::from(itype.unsigned_abs()) - 1
}

/// `F` full dump, `T` tagged, `Phantom` the dialect (what splash and Phantom look for),
/// then which code wrote it, hydro or MHD as Phantom says, and what Phantom's header has
/// no place for: the kernel, the dimension and the scene. ASCII, at most 100 characters.
fn file_id(snap: &Snapshot, mhd: bool, kernel: &str) -> String {
    let h = &snap.header;
    let physics = if mhd { "mhd+clean" } else { "hydro" };
    let text = format!(
        "FT:Phantom:{} {}:{} ({physics}): kernel {kernel}, {}D, scene {}",
        h.code_name, h.code_version, h.git_revision, h.dimension, h.scene
    );
    text.chars()
        .map(|c| {
            if c.is_ascii() && !c.is_ascii_control() {
                c
            } else {
                '?'
            }
        })
        .take(phantom::FILE_ID_LEN)
        .collect()
}

/// `massoftype`: each type's mass, if all its particles share it (to
/// [`MASS_RELATIVE_TOLERANCE`]); otherwise an error naming the first particle that
/// differs. Phantom has no per-particle mass for gas, and splash takes masses from
/// `massoftype` alone, so a file with other masses would be read wrongly.
fn type_masses(m: &[f64], itype: &[i8], ids: Option<&[u64]>) -> Result<[f64; NTYPES], ExportError> {
    let mut masses = [0.0f64; NTYPES];
    let mut seen = [false; NTYPES];
    for (i, (&mass, &t)) in m.iter().zip(itype).enumerate() {
        let slot = type_slot(t);
        let name = if t == ITYPE_BOUNDARY { "wall" } else { "gas" };
        let particle = || match ids {
            Some(ids) => format!("particle {} (ParticleID {})", i, ids[i]),
            None => format!("particle {i}"),
        };
        if !(mass.is_finite() && mass > 0.0) {
            return Err(ExportError::Snapshot(format!(
                "{}: mass {mass} is not a positive number",
                particle()
            )));
        }
        if !seen[slot] {
            seen[slot] = true;
            masses[slot] = mass;
        } else if (mass - masses[slot]).abs() > MASS_RELATIVE_TOLERANCE * masses[slot] {
            return Err(ExportError::Snapshot(format!(
                "the {name} particles have different masses ({} and {mass} at {}): Phantom's \
                 format holds one mass per particle type (massoftype), so this snapshot \
                 cannot be exported without changing its masses",
                masses[slot],
                particle()
            )));
        }
    }
    Ok(masses)
}

/// Values that Phantom writes in single precision (h, alpha, rho); each must stay finite.
fn single(name: &str, values: &[f64]) -> Result<Vec<f32>, ExportError> {
    values
        .iter()
        .enumerate()
        .map(|(i, &v)| {
            // The narrowing is the format's (real*4); range is checked just below.
            let s = v as f32;
            if s.is_finite() {
                Ok(s)
            } else {
                Err(ExportError::Snapshot(format!(
                    "{name} of particle {i} ({v}) is not a finite single-precision number"
                )))
            }
        })
        .collect()
}

/// A snapshot's columns by name, with the checks of width that the format needs.
struct Columns<'a> {
    columns: &'a [Column],
    rows: usize,
}

impl<'a> Columns<'a> {
    fn find(&self, name: &str) -> Option<&'a ColumnData> {
        self.columns
            .iter()
            .find(|c| c.name == name)
            .map(|c| &c.data)
    }

    fn missing(name: &str) -> ExportError {
        ExportError::Snapshot(format!("the snapshot has no dataset /PartType0/{name}"))
    }

    fn f64s(&self, name: &str, want: usize) -> Result<&'a [f64], ExportError> {
        match self.find(name) {
            Some(ColumnData::F64 { width, values })
                if *width == want && self.rows.checked_mul(want) == Some(values.len()) =>
            {
                Ok(values)
            }
            Some(_) => Err(ExportError::Snapshot(format!(
                "/PartType0/{name} is not {want} doubles per particle"
            ))),
            None => Err(Self::missing(name)),
        }
    }

    fn u8s(&self, name: &str) -> Result<Option<&'a [u8]>, ExportError> {
        match self.find(name) {
            Some(ColumnData::U8(values)) if values.len() == self.rows => Ok(Some(values)),
            Some(_) => Err(ExportError::Snapshot(format!(
                "/PartType0/{name} is not one byte per particle"
            ))),
            None => Ok(None),
        }
    }

    fn u64s(&self, name: &str) -> Result<Option<&'a [u64]>, ExportError> {
        match self.find(name) {
            Some(ColumnData::U64(values)) if values.len() == self.rows => Ok(Some(values)),
            Some(_) => Err(ExportError::Snapshot(format!(
                "/PartType0/{name} is not one integer per particle"
            ))),
            None => Ok(None),
        }
    }
}

/// What the header takes from the run's stored specification. Only `hfact` and the
/// equation of state are needed (splash and sarracen derive density from h with hfact);
/// the step constants are recorded when the specification has them.
struct Spec {
    hfact: f64,
    ieos: i32,
    gamma: f64,
    /// c_s^2 of an isothermal gas.
    polyk: Option<f64>,
    kernel: String,
    snapshot_interval: Option<f64>,
    h_tolerance: Option<f64>,
    courant: Option<f64>,
    force_factor: Option<f64>,
    /// Phantom's `alpha`: the constant viscosity, or the floor of a switch.
    alpha: Option<f64>,
    alpha_u: Option<f64>,
}

impl Spec {
    fn parse(text: &str) -> Result<Spec, ExportError> {
        let bad = |what: &str| {
            ExportError::Snapshot(format!("the snapshot's /Parameters Specification {what}"))
        };
        let value: Value = serde_json::from_str(text).map_err(|_| bad("is not JSON"))?;
        let number = |path: &[&str]| -> Option<f64> {
            path.iter()
                .try_fold(&value, |v, key| v.get(key))
                .and_then(Value::as_f64)
                .filter(|x| x.is_finite())
        };
        let hfact = number(&["hfact"])
            .filter(|&x| x > 0.0)
            .ok_or_else(|| bad("has no positive hfact"))?;
        let (ieos, gamma, polyk) = match value.pointer("/eos/type").and_then(Value::as_str) {
            Some("adiabatic") => {
                let gamma = number(&["eos", "gamma"])
                    .filter(|&g| g > 1.0)
                    .ok_or_else(|| bad("has an adiabatic eos without gamma > 1"))?;
                (IEOS_ADIABATIC, gamma, None)
            }
            Some("isothermal") => {
                let cs = number(&["eos", "cs"])
                    .filter(|&c| c > 0.0)
                    .ok_or_else(|| bad("has an isothermal eos without cs > 0"))?;
                (IEOS_ISOTHERMAL, 1.0, Some(cs * cs))
            }
            _ => return Err(bad("has no eos of type adiabatic or isothermal")),
        };
        let alpha = match value.pointer("/viscosity/switch").and_then(Value::as_str) {
            Some("none") => Some(0.0),
            Some("constant") => number(&["viscosity", "alpha_max"]),
            Some(_) => number(&["viscosity", "alpha_min"]),
            None => None,
        };
        // No conductivity block means none (isothermal runs, or alpha_u switched off).
        let alpha_u = Some(number(&["conductivity", "alpha_u"]).unwrap_or(0.0));
        Ok(Spec {
            hfact,
            ieos,
            gamma,
            polyk,
            kernel: value
                .get("kernel")
                .and_then(Value::as_str)
                .unwrap_or("unknown")
                .to_string(),
            snapshot_interval: number(&["snapshot_interval"]),
            h_tolerance: number(&["h_tolerance"]),
            courant: number(&["courant"]),
            force_factor: number(&["force_factor"]),
            alpha,
            alpha_u,
        })
    }
}

#[cfg(test)]
mod tests {
    use std::collections::BTreeMap;

    use super::*;
    use crate::io::phantom::read::{parse, Value as Hv};
    use crate::io::snapshot::SnapshotHeader;

    fn f64_column(name: &str, width: usize, values: Vec<f64>) -> Column {
        Column {
            name: name.into(),
            data: ColumnData::F64 { width, values },
        }
    }

    /// A 2D MHD snapshot of 4 particles, the first a wall, with an origin shift.
    fn snapshot() -> Snapshot {
        let n = 4;
        let x: Vec<f64> = (0..n).flat_map(|i| [0.1 * i as f64, 0.2, 0.0]).collect();
        let columns = vec![
            f64_column("Coordinates", 3, x),
            f64_column("Velocities", 3, (0..3 * n).map(|i| i as f64).collect()),
            f64_column("Masses", 1, vec![0.25; n]),
            f64_column("SmoothingLengths", 1, vec![0.3, 0.31, 0.32, 0.33]),
            f64_column("Densities", 1, vec![1.0, 1.5, 2.0, 2.5]),
            f64_column("InternalEnergies", 1, vec![2.5; n]),
            f64_column("Pressures", 1, vec![0.6; n]),
            f64_column("ViscosityParameters", 1, vec![0.1; n]),
            f64_column(
                "MagneticFluxDensities",
                3,
                (0..3 * n).map(|i| -(i as f64)).collect(),
            ),
            f64_column("DivergenceCleaningScalars", 1, vec![0.01; n]),
            f64_column("MagneticDivergences", 1, vec![0.02; n]),
            Column {
                name: "ParticleIDs".into(),
                data: ColumnData::U64(vec![7, 8, 9, 10]),
            },
            Column {
                name: "IsBoundary".into(),
                data: ColumnData::U8(vec![1, 0, 0, 0]),
            },
        ];
        Snapshot {
            header: SnapshotHeader {
                time: 0.125,
                dimension: 2,
                num_part: n as u64,
                box_size: [1.0, 1.0, 0.0],
                origin: [-0.5, 0.0, 0.0],
                scene: "orszag_tang".into(),
                step: 3,
                periodic: [true; 3],
                specification: r#"{"scene":"orszag_tang","dim":2,"kernel":"m6","hfact":1.0,
                    "eos":{"type":"adiabatic","gamma":1.6666666666666667},
                    "viscosity":{"switch":"cullen_dehnen","alpha_max":1.0,"alpha_min":0.05,"beta":2.0},
                    "courant":0.3,"force_factor":0.25,"h_tolerance":1e-4,"snapshot_interval":0.1}"#
                    .into(),
                code_name: "spmhd".into(),
                code_version: "0.1.0".into(),
                git_revision: "abc".into(),
                restart: BTreeMap::new(),
            },
            columns,
        }
    }

    fn reals(a: &ArrayData) -> Vec<f64> {
        match a {
            ArrayData::Real(v) => v.clone(),
            ArrayData::Real4(v) => v.iter().map(|&x| f64::from(x)).collect(),
            ArrayData::Int1(v) => v.iter().map(|&x| f64::from(x)).collect(),
            ArrayData::Int8(v) => v.iter().map(|&x| x as f64).collect(),
        }
    }

    #[test]
    fn the_written_bytes_parse_back_to_the_snapshot() {
        let snap = snapshot();
        let bytes = phantom::encode(&phantom_dump(&snap).unwrap()).unwrap();
        let p = parse(&bytes).unwrap();
        assert_eq!(p.pattern, (60769, 60878.0, 60878, 1, 690706));
        assert!(p
            .file_id
            .starts_with("FT:Phantom:spmhd 0.1.0:abc (mhd+clean): kernel m6, 2D"));
        let one = |tag: &str| p.header_values(tag)[0].clone();
        assert_eq!(one("nparttot"), Hv::Int(4));
        assert_eq!(one("ndim"), Hv::Int(2));
        assert_eq!(one("ieos"), Hv::Int(2));
        assert_eq!(one("time"), Hv::Real(0.125));
        assert_eq!(one("hfact"), Hv::Real(1.0));
        assert_eq!(one("gamma"), Hv::Real(1.6666666666666667));
        assert_eq!(one("alpha"), Hv::Real(0.05));
        assert_eq!(one("umagfd"), Hv::Real(UMAGFD));
        let types: Vec<_> = p
            .header_values("npartoftype")
            .into_iter()
            .take(NTYPES)
            .collect();
        assert_eq!(types[0], &Hv::Int(3));
        assert_eq!(types[2], &Hv::Int(1));
        let masses = p.header_values("massoftype");
        assert_eq!(masses.len(), NTYPES);
        assert_eq!((masses[0], masses[2]), (&Hv::Real(0.25), &Hv::Real(0.25)));

        // Four blocks: hydro, no sinks, none, MHD.
        assert_eq!(p.blocks.len(), BLOCKS_MHD);
        let lens: Vec<i64> = p.blocks.iter().map(|b| b.0).collect();
        assert_eq!(lens, [4, 0, 0, 4]);
        let get = |block: usize, tag: &str| {
            let (_, _, arrays) = &p.blocks[block];
            let found = arrays.iter().find(|(t, _)| t == tag);
            reals(&found.unwrap_or_else(|| panic!("no {tag}")).1)
        };
        assert_eq!(get(0, "itype"), [3.0, 1.0, 1.0, 1.0]);
        assert_eq!(get(0, "iorig"), [7.0, 8.0, 9.0, 10.0]);
        // x is shifted by the origin into the scene's coordinates.
        let want: Vec<f64> = (0..4).map(|i| 0.1 * i as f64 - 0.5).collect();
        assert_eq!(get(0, "x"), want);
        assert_eq!(get(0, "z"), [0.0; 4]);
        assert_eq!(get(0, "vy"), [1.0, 4.0, 7.0, 10.0]);
        let h = get(0, "h");
        for (a, b) in h.iter().zip([0.3, 0.31, 0.32, 0.33]) {
            assert!((a - b).abs() < 1e-7 * b, "{a} {b}");
        }
        assert_eq!(get(0, "rho"), [1.0, 1.5, 2.0, 2.5]);
        assert_eq!(get(3, "Bz"), [-2.0, -5.0, -8.0, -11.0]);
        assert_eq!(get(3, "psi"), [0.01; 4]);
        assert_eq!(get(3, "divB"), [0.02; 4]);
        // Record counts of block 1: itype (int*1), iorig (int*8), 8 reals, 3 real*4.
        assert_eq!(p.blocks[0].1, [0, 1, 0, 0, 1, 8, 3, 0]);
    }

    #[test]
    fn a_hydro_snapshot_has_two_blocks_and_no_itype() {
        let mut snap = snapshot();
        snap.columns.retain(|c| {
            !matches!(
                c.name.as_str(),
                "MagneticFluxDensities"
                    | "DivergenceCleaningScalars"
                    | "MagneticDivergences"
                    | "IsBoundary"
            )
        });
        let p = parse(&phantom::encode(&phantom_dump(&snap).unwrap()).unwrap()).unwrap();
        assert_eq!(p.blocks.len(), BLOCKS_HYDRO);
        assert!(p.file_id.contains("(hydro)"));
        assert!(!p.blocks[0].2.iter().any(|(t, _)| t == "itype"));
    }

    #[test]
    fn unequal_masses_are_refused_naming_the_particle() {
        let mut snap = snapshot();
        if let Some(ColumnData::F64 { values, .. }) = snap
            .columns
            .iter_mut()
            .find(|c| c.name == "Masses")
            .map(|c| &mut c.data)
        {
            values[3] = 0.5;
        }
        let err = phantom_dump(&snap).unwrap_err().to_string();
        assert!(
            err.contains("ParticleID 10") && err.contains("massoftype"),
            "{err}"
        );
        // Walls and gas may differ from each other, and rounding is forgiven.
        if let Some(ColumnData::F64 { values, .. }) = snap
            .columns
            .iter_mut()
            .find(|c| c.name == "Masses")
            .map(|c| &mut c.data)
        {
            values[0] = 0.75;
            values[3] = 0.25 * (1.0 + 1e-15);
        }
        assert!(phantom_dump(&snap).is_ok());
    }

    #[test]
    fn a_specification_without_hfact_or_eos_is_refused() {
        let mut snap = snapshot();
        snap.header.specification = r#"{"eos":{"type":"adiabatic","gamma":1.4}}"#.into();
        assert!(phantom_dump(&snap)
            .unwrap_err()
            .to_string()
            .contains("hfact"));
        snap.header.specification = r#"{"hfact":1.2}"#.into();
        assert!(phantom_dump(&snap).unwrap_err().to_string().contains("eos"));
        snap.header.specification = "not json".into();
        assert!(phantom_dump(&snap).is_err());
    }

    #[test]
    fn formats_parse_by_name() {
        assert_eq!("phantom".parse::<Format>().unwrap(), Format::Phantom);
        let err = "vtk".parse::<Format>().unwrap_err().to_string();
        assert!(err.contains("'vtk'") && err.contains("phantom"), "{err}");
    }
}
