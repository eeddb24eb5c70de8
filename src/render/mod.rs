//! Pictures of a snapshot: a field interpolated to a grid of pixels with the snapshot's
//! own kernel (a slice through the box's middle, or a projection through the whole box),
//! drawn as a PNG with a colour bar, labelled axes and the time (`spmhd render`, and
//! `GET /v1/jobs/{id}/snapshots/{index}/render.png`). `docs/render.md` is the user's
//! account.
//!
//! What a pixel holds (m, rho, h a particle's mass, density and smoothing length, A the
//! field, W the kernel and Y the kernel integrated along the line of sight, each
//! averaged over the pixel, see `grid`):
//! - `density`: the SPH sum, sum m W (a slice, or a 2D run), or the column density
//!   sum m Y / h^2 (a projection);
//! - any other field: its normalised interpolation sum (m / rho) A W / sum (m / rho) W
//!   in a slice or a 2D run, and its density-weighted mean along the line of sight
//!   sum m A Y / sum m Y in a projection (splash's and sarracen's defaults); a vector
//!   field's magnitude |A| per particle. Pixels that no particle reaches have no value.
//!
//! 1D snapshots are refused (their profile is a line, read it from the file); a 2D
//! snapshot is seen along z only, where slice and projection are the same picture.
//!
//! The modules: `profile` (the kernel in the plane), `grid` (the interpolation, pure),
//! `view` (axes, pixels and periodic images), `png` (the drawing); this one reads the
//! snapshot's columns and ties them together.

pub mod font;
pub mod grid;
pub mod png;
pub mod profile;
pub mod view;

use std::path::Path;
use std::str::FromStr;

use crate::io::snapshot::{self, Column, ColumnData, Snapshot, DATASET_UNITS};
use crate::io::IoError;
use crate::spec::KernelKind;
use grid::{Frame, PlaneKernel};
use profile::{Shape, SliceKernel, Tabulated};

/// The bounds of `pixels`, along the longer side of the picture.
pub const MIN_PIXELS: u32 = 16;
pub const MAX_PIXELS: u32 = 2048;
pub const DEFAULT_PIXELS: u32 = 512;
/// The most kernel evaluations one picture may take (a few seconds of a core); a
/// picture that needs more is refused, naming `pixels`, before any is made.
pub const MAX_WORK: u64 = 4_000_000_000;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    Slice,
    Projection,
}

/// The line of sight.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Axis {
    X,
    Y,
    Z,
}

impl Axis {
    pub fn index(self) -> usize {
        match self {
            Axis::X => 0,
            Axis::Y => 1,
            Axis::Z => 2,
        }
    }

    pub fn name(index: usize) -> &'static str {
        ["x", "y", "z"][index.min(2)]
    }
}

/// What a picture shows. Parsed from text by [`Query::parse`] with the same messages
/// on the command line and over HTTP.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Query {
    pub field: String,
    pub kind: Kind,
    pub axis: Axis,
    pub log: bool,
    pub pixels: u32,
}

impl Default for Query {
    fn default() -> Self {
        Query {
            field: "density".into(),
            kind: Kind::Projection,
            axis: Axis::Z,
            log: false,
            pixels: DEFAULT_PIXELS,
        }
    }
}

/// Query values as text; `None` takes the default.
#[derive(Debug, Clone, Default, serde::Deserialize)]
pub struct QueryText {
    pub field: Option<String>,
    pub kind: Option<String>,
    pub axis: Option<String>,
    pub log: Option<String>,
    pub pixels: Option<String>,
}

#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    /// A query value that is not one of those accepted: `param` names it.
    #[error("{param}: {message}")]
    BadQuery {
        param: &'static str,
        message: String,
    },
    /// A snapshot that has no picture (1D), or one too costly to make.
    #[error("{0}")]
    Unrenderable(String),
    /// Displayed whole, without its source as a cause (as `export` does).
    #[error("{0}")]
    Io(IoError),
    /// The snapshot lacks what a picture needs.
    #[error("{0}")]
    Snapshot(String),
    #[error("drawing the picture: {0}")]
    Draw(String),
}

impl From<IoError> for RenderError {
    fn from(e: IoError) -> Self {
        RenderError::Io(e)
    }
}

fn bad(param: &'static str, message: impl Into<String>) -> RenderError {
    RenderError::BadQuery {
        param,
        message: message.into(),
    }
}

impl FromStr for Kind {
    type Err = RenderError;
    fn from_str(text: &str) -> Result<Kind, RenderError> {
        match text {
            "slice" => Ok(Kind::Slice),
            "projection" => Ok(Kind::Projection),
            _ => Err(bad("kind", format!("'{text}' is not slice or projection"))),
        }
    }
}

impl FromStr for Axis {
    type Err = RenderError;
    fn from_str(text: &str) -> Result<Axis, RenderError> {
        match text {
            "x" => Ok(Axis::X),
            "y" => Ok(Axis::Y),
            "z" => Ok(Axis::Z),
            _ => Err(bad("axis", format!("'{text}' is not x, y or z"))),
        }
    }
}

impl Query {
    pub fn parse(text: &QueryText) -> Result<Query, RenderError> {
        let d = Query::default();
        let field = match text.field.as_deref() {
            None => d.field,
            Some("") => return Err(bad("field", "empty: name a field, e.g. density")),
            Some(f) => f.to_string(),
        };
        let log = match text.log.as_deref() {
            None | Some("false") => false,
            Some("true") => true,
            Some(other) => return Err(bad("log", format!("'{other}' is not true or false"))),
        };
        let pixels = match text.pixels.as_deref() {
            None => d.pixels,
            Some(p) => canonical_u32(p)
                .filter(|n| (MIN_PIXELS..=MAX_PIXELS).contains(n))
                .ok_or_else(|| {
                    bad(
                        "pixels",
                        format!("'{p}' is not a whole number from {MIN_PIXELS} to {MAX_PIXELS}"),
                    )
                })?,
        };
        Ok(Query {
            field,
            kind: text.kind.as_deref().map_or(Ok(d.kind), str::parse)?,
            axis: text.axis.as_deref().map_or(Ok(d.axis), str::parse)?,
            log,
            pixels,
        })
    }
}

/// A whole number in canonical decimal (no sign, no leading zero), as the API's other
/// integers.
fn canonical_u32(text: &str) -> Option<u32> {
    let digits = !text.is_empty() && text.bytes().all(|b| b.is_ascii_digit());
    let canonical = text == "0" || !text.starts_with('0');
    (digits && canonical).then(|| text.parse().ok()).flatten()
}

/// The fields by their short names, with the datasets they read. Any other
/// `/PartType0` dataset of doubles is a field by its own name too.
pub const FIELDS: &[(&str, &str)] = &[
    ("density", "Densities"),
    ("velocity", "Velocities"),
    ("internal_energy", "InternalEnergies"),
    ("pressure", "Pressures"),
    ("smoothing_length", "SmoothingLengths"),
    ("mass", "Masses"),
    ("viscosity_alpha", "ViscosityParameters"),
    ("magnetic_field", "MagneticFluxDensities"),
    ("psi", "DivergenceCleaningScalars"),
    ("div_b", "MagneticDivergences"),
    ("div_v", "VelocityDivergences"),
    ("acceleration", "Accelerations"),
    ("resistivity_alpha", "ResistivityParameters"),
];

/// A picture's values and what the drawing says about them.
#[derive(Debug, Clone, PartialEq)]
pub struct Picture {
    pub frame: Frame,
    /// Row-major from the bottom row; NaN where no particle reaches.
    pub values: Vec<f64>,
    /// The field as named, `|name|` for a vector's magnitude.
    pub label: String,
    /// Its units in cgs (as the snapshot declares them), `code units` where it has no
    /// cgs spelling (magnetic fields, whose unit is sqrt(4 pi) G).
    pub units: String,
    /// The picture's horizontal and vertical axes (0, 1, 2 for x, y, z).
    pub axes: (usize, usize),
    pub query: Query,
    /// Where a slice lies along the line of sight (scene coordinates).
    pub slice_at: Option<f64>,
    pub time: f64,
    pub dim: i32,
}

/// The picture of the snapshot file at `path`, and its PNG.
pub fn render_file(path: &Path, query: &Query) -> Result<(Picture, Vec<u8>), RenderError> {
    let snap = snapshot::read_snapshot(path)?;
    let picture = picture(&snap, query)?;
    let png = png::draw(&picture)?;
    Ok((picture, png))
}

/// Interpolates `query`'s field of `snap` to its pixels.
pub fn picture(snap: &Snapshot, query: &Query) -> Result<Picture, RenderError> {
    let h = &snap.header;
    let dim = usize::try_from(h.dimension).unwrap_or(0);
    check_view(dim, query)?;
    let cols = Columns::new(snap)?;
    let (dataset, label) = field_dataset(snap, &query.field)?;
    let field = cols.scalar(dataset)?;
    let kernel = kernel_kind(&h.specification)?;
    let shape = Shape::new(kernel, dim)
        .ok_or_else(|| RenderError::Unrenderable(format!("a {dim}D snapshot")))?;
    let density = dataset == "Densities";
    let slice = dim == 3 && query.kind == Kind::Slice;
    let weights = weights(&cols, &field, density, slice || dim == 2);
    let particles = view::Particles {
        positions: &cols.positions,
        h: cols.h,
        weights,
        radius: shape.radius,
        origin: h.origin,
        box_size: h.box_size,
        periodic: h.periodic,
    };
    let los = query.axis.index();
    let axes = view::plane_axes(los);
    let sides = [h.box_size[axes.0], h.box_size[axes.1]];
    if !sides.iter().all(|l| l.is_finite() && *l > 0.0) {
        return Err(RenderError::Snapshot(format!(
            "the snapshot's BoxSize {:?} has no extent across the line of sight",
            h.box_size
        )));
    }
    let frame = view::frame(h.origin, h.box_size, axes, query.pixels);
    let splats = particles.splats(los, slice);
    let (surface, cut);
    let plane = if slice {
        cut = SliceKernel::new(shape);
        PlaneKernel::Slice(&cut)
    } else {
        surface = if dim == 2 {
            Tabulated::plane(shape)
        } else {
            Tabulated::column(shape)
        };
        PlaneKernel::Surface(&surface)
    };
    let plan = grid::plan(frame, plane, &splats);
    if plan.work > MAX_WORK {
        return Err(RenderError::Unrenderable(format!(
            "this picture needs {} kernel evaluations, more than {MAX_WORK}: ask fewer pixels",
            plan.work
        )));
    }
    let sums = plan.fill();
    let values = finish(sums.sums, density);
    if query.log && !values.iter().any(|&v| v > 0.0 && v.is_finite()) {
        return Err(bad(
            "log",
            format!("{label} has no positive value to take the log of"),
        ));
    }
    let projected_density = density && dim == 3 && !slice;
    Ok(Picture {
        frame,
        values,
        units: units(dataset, projected_density),
        label,
        axes,
        query: query.clone(),
        slice_at: slice.then(|| h.origin[los] + 0.5 * h.box_size[los]),
        time: h.time,
        dim: h.dimension,
    })
}

/// 1D snapshots have no picture; a 2D one is seen along z only.
fn check_view(dim: usize, query: &Query) -> Result<(), RenderError> {
    match dim {
        2 if query.axis != Axis::Z => Err(bad(
            "axis",
            format!(
                "a 2D snapshot lies in the x-y plane: it is seen along z, not {}",
                Axis::name(query.axis.index())
            ),
        )),
        2 | 3 => Ok(()),
        _ => Err(RenderError::Unrenderable(format!(
            "a {dim}D snapshot has no picture: its profile is in /PartType0 (Coordinates \
             and the field) of the file"
        ))),
    }
}

/// The dataset and the label of a field name, or a 400 listing this snapshot's fields.
fn field_dataset<'a>(snap: &'a Snapshot, name: &str) -> Result<(&'a str, String), RenderError> {
    let found = |dataset: &str| {
        snap.columns
            .iter()
            .find(|c| c.name == dataset && matches!(c.data, ColumnData::F64 { .. }))
    };
    let alias = FIELDS.iter().find(|(n, _)| *n == name).map(|(_, d)| *d);
    let column: Option<&Column> = found(alias.unwrap_or(name));
    let Some(column) = column else {
        let known: Vec<&str> = FIELDS
            .iter()
            .filter(|(_, d)| found(d).is_some())
            .map(|(n, _)| *n)
            .collect();
        return Err(bad(
            "field",
            format!(
                "this snapshot has no field '{name}': it has {}, or any /PartType0 dataset by name",
                known.join(", ")
            ),
        ));
    };
    let vector = matches!(column.data, ColumnData::F64 { width: 3, .. });
    let label = if vector {
        format!("|{name}|")
    } else {
        name.to_string()
    };
    Ok((column.name.as_str(), label))
}

/// The kernel the run used, from its stored specification.
fn kernel_kind(specification: &str) -> Result<KernelKind, RenderError> {
    let value: serde_json::Value = serde_json::from_str(specification)
        .map_err(|_| RenderError::Snapshot("the snapshot's Specification is not JSON".into()))?;
    value
        .get("kernel")
        .cloned()
        .and_then(|k| serde_json::from_value(k).ok())
        .ok_or_else(|| RenderError::Snapshot("the snapshot's Specification names no kernel".into()))
}

/// Each particle's weights in the two sums (module doc): `volume` weighting (m / rho)
/// in slices and 2D runs, mass weighting in projections.
fn weights(cols: &Columns<'_>, field: &[f64], density: bool, volume: bool) -> Vec<[f64; 2]> {
    cols.m
        .iter()
        .zip(cols.rho)
        .zip(field)
        .map(|((&m, &rho), &a)| match (density, volume) {
            (true, _) => [m, 0.0],
            (false, true) if rho > 0.0 => [m / rho * a, m / rho],
            (false, true) => [0.0, 0.0],
            (false, false) => [m * a, m],
        })
        .collect()
}

/// The pixel values from the two sums: the first for density, else their ratio (none
/// where no particle reaches).
fn finish(sums: [Vec<f64>; 2], density: bool) -> Vec<f64> {
    let [a, b] = sums;
    if density {
        return a;
    }
    a.iter()
        .zip(&b)
        .map(|(&a, &b)| if b > 0.0 { a / b } else { f64::NAN })
        .collect()
}

/// A dataset's units in cgs from its declared dimensions (`DATASET_UNITS`), with one
/// more length for a column density.
fn units(dataset: &str, column: bool) -> String {
    let Some((_, [m, l, t, i], _)) = DATASET_UNITS.iter().find(|(n, _, _)| *n == dataset) else {
        return "code units".into();
    };
    if *i != 0 {
        return "code units".into();
    }
    let l = if column { l + 1 } else { *l };
    let parts: Vec<String> = [("g", *m), ("cm", l), ("s", *t)]
        .iter()
        .filter(|(_, e)| *e != 0)
        .map(|(u, e)| {
            if *e == 1 {
                u.to_string()
            } else {
                format!("{u}^{e}")
            }
        })
        .collect();
    if parts.is_empty() {
        "dimensionless".into()
    } else {
        parts.join(" ")
    }
}

/// The columns a picture reads, checked for their widths.
struct Columns<'a> {
    snap: &'a Snapshot,
    rows: usize,
    /// Scene coordinates (the file's plus `Origin`).
    positions: Vec<f64>,
    h: &'a [f64],
    m: &'a [f64],
    rho: &'a [f64],
}

impl<'a> Columns<'a> {
    fn new(snap: &'a Snapshot) -> Result<Columns<'a>, RenderError> {
        let rows = usize::try_from(snap.header.num_part)
            .map_err(|_| RenderError::Snapshot("too many particles for memory".into()))?;
        let mut cols = Columns {
            snap,
            rows,
            positions: Vec::new(),
            h: &[],
            m: &[],
            rho: &[],
        };
        let origin = snap.header.origin;
        cols.positions = cols
            .f64s("Coordinates", 3)?
            .chunks_exact(3)
            .flat_map(|x| [x[0] + origin[0], x[1] + origin[1], x[2] + origin[2]])
            .collect();
        cols.h = cols.f64s("SmoothingLengths", 1)?;
        cols.m = cols.f64s("Masses", 1)?;
        cols.rho = cols.f64s("Densities", 1)?;
        Ok(cols)
    }

    fn f64s(&self, name: &str, want: usize) -> Result<&'a [f64], RenderError> {
        let column = self.snap.columns.iter().find(|c| c.name == name);
        match column.map(|c| &c.data) {
            Some(ColumnData::F64 { width, values })
                if *width == want && self.rows.checked_mul(want) == Some(values.len()) =>
            {
                Ok(values)
            }
            Some(_) => Err(RenderError::Snapshot(format!(
                "/PartType0/{name} is not {want} doubles per particle"
            ))),
            None => Err(RenderError::Snapshot(format!(
                "the snapshot has no dataset /PartType0/{name}"
            ))),
        }
    }

    /// A dataset as one value per particle: itself, or a vector's magnitude.
    fn scalar(&self, name: &str) -> Result<Vec<f64>, RenderError> {
        match self.f64s(name, 1) {
            Ok(values) => Ok(values.to_vec()),
            Err(_) => Ok(self
                .f64s(name, 3)?
                .chunks_exact(3)
                .map(|v| (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt())
                .collect()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn text(pairs: &[(&str, &str)]) -> QueryText {
        let get = |k: &str| pairs.iter().find(|p| p.0 == k).map(|p| p.1.to_string());
        QueryText {
            field: get("field"),
            kind: get("kind"),
            axis: get("axis"),
            log: get("log"),
            pixels: get("pixels"),
        }
    }

    #[test]
    fn each_bad_query_value_names_its_parameter() {
        assert_eq!(Query::parse(&text(&[])).unwrap(), Query::default());
        for (param, value) in [
            ("kind", "surface"),
            ("axis", "w"),
            ("log", "yes"),
            ("pixels", "15"),
            ("pixels", "2049"),
            ("pixels", "0512"),
            ("pixels", "-1"),
            ("field", ""),
        ] {
            match Query::parse(&text(&[(param, value)])) {
                Err(RenderError::BadQuery { param: p, .. }) => assert_eq!(p, param, "{value}"),
                other => panic!("{param}={value}: {other:?}"),
            }
        }
        let q = Query::parse(&text(&[
            ("kind", "slice"),
            ("axis", "x"),
            ("log", "true"),
            ("pixels", "16"),
        ]));
        let q = q.unwrap();
        assert_eq!(
            (q.kind, q.axis, q.log, q.pixels),
            (Kind::Slice, Axis::X, true, 16)
        );
    }

    #[test]
    fn units_follow_the_declared_dimensions() {
        assert_eq!(units("Densities", false), "g cm^-3");
        assert_eq!(units("Densities", true), "g cm^-2");
        assert_eq!(units("Velocities", false), "cm s^-1");
        assert_eq!(units("ViscosityParameters", false), "dimensionless");
        assert_eq!(units("MagneticFluxDensities", false), "code units");
    }
}
