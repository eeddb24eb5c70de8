//! Lattices of particles: close-packed, built layer by layer along x so that equal-mass
//! particles make a density contrast by their spacing (Sod), or fill a periodic box
//! uniformly; and cubic boxes.

use std::f64::consts::PI;

use crate::spec::{RunConfig, SpecError};

/// How particles sit in the cross-section (y, z) of one x-layer. In 1D a layer is one
/// particle and either packing gives the same evenly spaced row.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Packing {
    /// Alternate layers shifted: triangular in 2D, hexagonal close-packed (ABAB) in 3D, with
    /// the close-packed planes across x (x is the stacking direction).
    ClosePacked,
    /// The same lattices turned so that their close-packed rows run along x, as Phantom's
    /// shock tubes lay them: along x the particles of a row are `d` apart and the rows of
    /// alternate phase sit half-way between, so x-layers are `d / 2` apart and each holds
    /// the rows of one phase. A stretch or squeeze along x then still leaves several
    /// x-layers inside a kernel, where the stacked planes of `ClosePacked` would leave one.
    ClosePackedRows,
}

/// Transverse geometry of a layer with `n` particles a side and in-plane spacing `d` (for
/// `ClosePackedRows`: `n` rows a side, `d` the nearest-neighbour spacing): the (y, z)
/// extent that makes it periodic.
pub fn cross_section_size(dim: u8, packing: Packing, n: usize, d: f64) -> [f64; 2] {
    let row = row_spacing(d);
    match (dim, packing) {
        (1, _) => [0.0, 0.0],
        (2, Packing::ClosePackedRows) => [n as f64 * row, 0.0],
        (2, _) => [n as f64 * d, 0.0],
        (_, Packing::ClosePacked) => [n as f64 * d, n as f64 * row],
        // n rows of spacing row in y, n hcp planes of spacing sqrt(2/3) d in z.
        (_, Packing::ClosePackedRows) => [n as f64 * row, n as f64 * d * (2.0f64 / 3.0).sqrt()],
    }
}

/// Spacing between x-layers for in-plane spacing `d`.
pub fn layer_spacing(dim: u8, packing: Packing, d: f64) -> f64 {
    match (dim, packing) {
        (1, _) => d,
        (_, Packing::ClosePackedRows) => d / 2.0,
        (2, Packing::ClosePacked) => row_spacing(d),
        (_, Packing::ClosePacked) => plane_spacing(d),
    }
}

/// The (y, z) positions of layer number `layer` with `n` particles a side, spacing `d`
/// (for `ClosePackedRows`: `n` rows a side, `n` even, of which each layer holds half).
pub fn layer_points(dim: u8, packing: Packing, n: usize, d: f64, layer: i64) -> Vec<[f64; 2]> {
    let parity = layer.rem_euclid(2) as usize;
    if packing == Packing::ClosePackedRows && dim >= 2 {
        return row_points(dim, n, d, parity);
    }
    // Left here: a 1D layer (one particle), or `ClosePacked`, whose odd layers shift.
    let odd = parity == 1;
    match dim {
        1 => vec![[0.0, 0.0]],
        2 => {
            let shift = if odd { 0.5 } else { 0.0 };
            (0..n)
                .map(|j| [(j as f64 + 0.25 + shift) * d, 0.0])
                .collect()
        }
        _ => {
            let [_, lz] = cross_section_size(dim, packing, n, d);
            let row = lz / n as f64;
            let mut pts = Vec::with_capacity(n * n);
            for k in 0..n {
                let (mut sy, mut sz) = (0.25, 0.25);
                // Triangular rows; the B layer over the centroids of the A triangles.
                if k % 2 == 1 {
                    sy += 0.5;
                }
                if odd {
                    sy += 0.5;
                    sz += 1.0 / 3.0;
                }
                for j in 0..n {
                    pts.push([(j as f64 + sy) * d, (k as f64 + sz) * row]);
                }
            }
            pts
        }
    }
}

/// The (y, z) positions of the rows of phase `parity` in `ClosePackedRows`: in each plane
/// alternate rows are shifted by d/2 along x, and the B planes of hcp by (d/2, row/3), over
/// the centroids of the A triangles; a row's phase is whether it is shifted along x.
fn row_points(dim: u8, n: usize, d: f64, parity: usize) -> Vec<[f64; 2]> {
    debug_assert!(
        n.is_multiple_of(2),
        "alternating rows need an even count, got {n}"
    );
    let (row, plane) = (row_spacing(d), plane_spacing(d));
    let planes = if dim >= 3 { n } else { 1 };
    let mut pts = Vec::with_capacity(n * planes / 2);
    for k in 0..planes {
        let sy = 0.25 + if k % 2 == 1 { 1.0 / 3.0 } else { 0.0 };
        let z = if dim >= 3 {
            (k as f64 + 0.25) * plane
        } else {
            0.0
        };
        for j in (0..n).filter(|j| (j + k) % 2 == parity) {
            pts.push([(j as f64 + sy) * row, z]);
        }
    }
    pts
}

/// Distance between neighbouring rows of a triangular layer of spacing d.
fn row_spacing(d: f64) -> f64 {
    d * 3f64.sqrt() / 2.0
}

/// Distance between the close-packed planes of hcp of spacing d.
fn plane_spacing(d: f64) -> f64 {
    d * (2.0f64 / 3.0).sqrt()
}

/// A periodic box of `n_x` close-packed x-layers (triangular in 2D, hcp in 3D), from
/// [`close_packed_box`].
#[derive(Debug, Clone)]
pub struct PackedBox {
    pub points: Vec<[f64; 3]>,
    /// The extent of the periodic box: `size_x` and `size_y` as asked; in 3D the z extent
    /// is what the hcp rows of the fitted in-plane spacing need.
    pub size: [f64; 3],
}

/// The in-plane spacing and particles a side of a layer for [`close_packed_box`]: the
/// spacing of an undistorted lattice with layer spacing `size_x / n_x`, refitted so that a
/// whole number of particles (even in 3D, for the alternating rows) spans `size_y`.
fn fit_layers(dim: u8, n_x: usize, size_x: f64, size_y: f64) -> (f64, usize) {
    let dx = size_x / n_x as f64;
    let d = dx * dx / layer_spacing(dim, Packing::ClosePacked, dx);
    let side = match dim {
        1 => 1,
        2 => ((size_y / d).round() as usize).max(1),
        _ => 2 * ((size_y / (2.0 * d)).round() as usize).max(1),
    };
    (size_y / side as f64, side)
}

/// The number of points [`close_packed_box`] makes.
pub fn close_packed_count(dim: u8, n_x: usize, size_x: f64, size_y: f64) -> usize {
    let (_, side) = fit_layers(dim, n_x, size_x, size_y);
    n_x * side.pow(dim as u32 - 1)
}

/// Fills the periodic box [lo, lo + size) with `n_x` x-layers spaced `size_x / n_x`, each a
/// close-packed layer whose in-plane spacing is refitted to span `size_y` exactly (a
/// slightly stretched lattice where the box does not fit an ideal one). `n_x` must be even
/// for the ABAB layers to be periodic along x.
pub fn close_packed_box(dim: u8, n_x: usize, lo: [f64; 3], size_x: f64, size_y: f64) -> PackedBox {
    let (d, side) = fit_layers(dim, n_x, size_x, size_y);
    let dx = size_x / n_x as f64;
    let cross = cross_section_size(dim, Packing::ClosePacked, side, d);
    let mut points = Vec::with_capacity(close_packed_count(dim, n_x, size_x, size_y));
    for layer in 0..n_x {
        let x = lo[0] + (layer as f64 + 0.5) * dx;
        for yz in layer_points(dim, Packing::ClosePacked, side, d, layer as i64) {
            // The shifted rows of hcp reach past the box in y: wrap them (periodic).
            let y = if dim >= 2 {
                lo[1] + yz[0].rem_euclid(size_y)
            } else {
                0.0
            };
            let z = if dim >= 3 { lo[2] + yz[1] } else { 0.0 };
            points.push([x, y, z]);
        }
    }
    let size = match dim {
        1 => [size_x, 0.0, 0.0],
        2 => [size_x, size_y, 0.0],
        _ => [size_x, size_y, cross[1]],
    };
    PackedBox { points, size }
}

/// Refuses an odd resolution where close-packed layers alternate (ABAB) along a periodic x.
pub fn require_even_layers(config: &RunConfig) -> Result<(), SpecError> {
    if config.dim >= 2 && config.resolution % 2 == 1 {
        return Err(SpecError::new(
            "invalid_value",
            "resolution",
            format!(
                "must be even in {}D (close-packed layers alternate along the periodic x), got {}",
                config.dim, config.resolution
            ),
        ));
    }
    Ok(())
}

/// Points of a cubic lattice filling [lo, lo + n*spacing) in each of `dim` directions,
/// padded to 3 components.
pub fn cubic_box(dim: u8, n: [usize; 3], lo: [f64; 3], spacing: [f64; 3]) -> Vec<[f64; 3]> {
    let count = |k: usize| if k < dim as usize { n[k] } else { 1 };
    let mut pts = Vec::with_capacity(count(0) * count(1) * count(2));
    for k in 0..count(2) {
        for j in 0..count(1) {
            for i in 0..count(0) {
                let c = [i, j, k];
                pts.push(std::array::from_fn(|a| {
                    if a < dim as usize {
                        lo[a] + (c[a] as f64 + 0.5) * spacing[a]
                    } else {
                        0.0
                    }
                }));
            }
        }
    }
    pts
}

/// Volume of the unit ball in d dimensions times r^d (length, area, volume).
pub fn ball_volume(dim: u8, r: f64) -> f64 {
    match dim {
        1 => 2.0 * r,
        2 => PI * r * r,
        _ => 4.0 / 3.0 * PI * r * r * r,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn close_packed_3d_has_the_hcp_number_density() {
        // hcp: one particle per d^3 / sqrt(2).
        let d = 0.1;
        let [ly, lz] = cross_section_size(3, Packing::ClosePacked, 4, d);
        let per_layer = layer_points(3, Packing::ClosePacked, 4, d, 0).len() as f64;
        let density = per_layer / (ly * lz * layer_spacing(3, Packing::ClosePacked, d));
        assert!((density - 2f64.sqrt() / (d * d * d)).abs() < 1e-9 * density);
    }

    #[test]
    fn a_close_packed_box_is_periodic_and_fills_it_evenly() {
        for dim in [2u8, 3] {
            let (lx, ly) = (5f64.sqrt(), 5f64.sqrt() / 2.0);
            let b = close_packed_box(dim, 32, [0.0; 3], lx, ly);
            assert_eq!(b.points.len(), close_packed_count(dim, 32, lx, ly));
            // Every point inside, and the minimum-image nearest-neighbour distance the
            // same for all (no seam at the periodic boundaries).
            let d = dim as usize;
            let mut nearest = Vec::new();
            for p in &b.points {
                assert!((0..d).all(|k| p[k] >= 0.0 && p[k] < b.size[k]), "{p:?}");
                let best = b
                    .points
                    .iter()
                    .map(|q| min_image(d, &b.size, p, q))
                    .filter(|&r| r > 0.0)
                    .fold(f64::INFINITY, f64::min);
                nearest.push(best);
            }
            let (lo, hi) = nearest
                .iter()
                .fold((f64::INFINITY, 0.0f64), |(a, b), &r| (a.min(r), b.max(r)));
            assert!(hi - lo < 1e-9 * hi, "{dim}D: nearest {lo} .. {hi}");
        }
    }

    /// The minimum-image distance between p and q in the first `dim` directions of a
    /// periodic box of `size`.
    fn min_image(dim: usize, size: &[f64; 3], p: &[f64; 3], q: &[f64; 3]) -> f64 {
        (0..dim)
            .map(|k| {
                let dk = p[k] - q[k];
                let dk = dk - size[k] * (dk / size[k]).round();
                dk * dk
            })
            .sum::<f64>()
            .sqrt()
    }

    #[test]
    fn close_packed_rows_are_the_close_packed_lattices_turned_along_x() {
        // A periodic block of 8 x-layers (4 d along x) of 4 (x 4) rows: every particle has
        // its 6 (2D) or 12 (3D) nearest neighbours at d, and the number density is the
        // triangular lattice's 2 / (sqrt 3 d^2) or hcp's sqrt 2 / d^3.
        let (d, n) = (1.0, 4);
        for (dim, neighbours, want) in [
            (2u8, 6, 2.0 / (3f64.sqrt() * d * d)),
            (3, 12, 2f64.sqrt() / (d * d * d)),
        ] {
            let dx = layer_spacing(dim, Packing::ClosePackedRows, d);
            let [ly, lz] = cross_section_size(dim, Packing::ClosePackedRows, n, d);
            let size = [8.0 * dx, ly, lz];
            let pts: Vec<[f64; 3]> = (0..8)
                .flat_map(|layer| {
                    layer_points(dim, Packing::ClosePackedRows, n, d, layer)
                        .into_iter()
                        .map(move |yz| [(layer as f64 + 0.5) * dx, yz[0], yz[1]])
                })
                .collect();
            let volume: f64 = size[..dim as usize].iter().product();
            let density = pts.len() as f64 / volume;
            assert!((density - want).abs() < 1e-9 * density, "{dim}D: {density}");
            for p in &pts {
                let dist: Vec<f64> = pts
                    .iter()
                    .map(|q| min_image(dim as usize, &size, p, q))
                    .filter(|&r| r > 0.0)
                    .collect();
                let nearest = dist.iter().cloned().fold(f64::INFINITY, f64::min);
                let at_d = dist.iter().filter(|&&r| (r - d).abs() < 1e-9).count();
                assert!(
                    (nearest - d).abs() < 1e-9 && at_d == neighbours,
                    "{dim}D {p:?}: {nearest}, {at_d}"
                );
            }
        }
        // In 1D the rows are single points on the axis.
        assert_eq!(
            layer_points(1, Packing::ClosePackedRows, 1, d, 1),
            vec![[0.0, 0.0]]
        );
    }

    #[test]
    fn nearest_neighbours_in_close_packing_are_at_d() {
        let d = 1.0;
        let a = layer_points(3, Packing::ClosePacked, 4, d, 0);
        let b = layer_points(3, Packing::ClosePacked, 4, d, 1);
        let dx = layer_spacing(3, Packing::ClosePacked, d);
        let p = a[5];
        let nearest = b
            .iter()
            .map(|q| ((q[0] - p[0]).powi(2) + (q[1] - p[1]).powi(2) + dx * dx).sqrt())
            .fold(f64::INFINITY, f64::min);
        assert!((nearest - d).abs() < 1e-12, "{nearest}");
    }
}
