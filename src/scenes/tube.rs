//! The shock tube shared by `sod` and `brio_wu`: x in [-0.5, 0.5], interface at x = 0,
//! equal-mass particles whose spacing makes a density ratio of 8, walls of fixed
//! particles at both x ends, periodic in y and z.
//!
//! Equal-mass particles on close-packed lattices whose rows run along x, as Phantom's shock
//! set-up lays them: `resolution` particles a row on the left (spacing 0.5/res), 24 (2D) or
//! 24 x 24 (3D) rows on the left and 12 or 12 x 12 on the right, the right rows spaced to
//! give the density ratio of 8. Rows along x matter because the rarefaction stretches the
//! left gas 2x along x: with the close-packed planes stacked across x instead, a kernel
//! (hfact 1.2) holds little more than one plane a side, and in 3D that held the expansion
//! back (Sod, gamma 5/3, res 64: left plateau rho 0.51 and P 0.33 against the exact 0.480
//! and 0.294; density L1 1.8e-2, now 1.1e-2). Walls of fixed particles, thicker than two
//! kernel supports, continue each lattice beyond x = +-0.5.
//!
//! **Depends on**: `lattice`, `engine::state`. **Never touches**: reference solutions.

use super::lattice::{self, Packing};
use crate::engine::state::{Domain, InitialConditions, ParticleState};
use crate::spec::RunConfig;

/// The density ratio left / right that the lattice spacing makes.
pub const DENSITY_RATIO: f64 = 8.0;

/// Rows a side of the left lattice's cross-section (12 on the right).
const SIDE_LEFT: usize = 24;

/// Close-packed rows along x in 2D and 3D (see `Packing::ClosePackedRows`); in 1D a plain
/// row.
const PACKING: Packing = Packing::ClosePackedRows;

/// The fluid state on one side of the interface (the walls take it too).
#[derive(Debug, Clone, Copy)]
pub struct Side {
    pub rho: f64,
    pub p: f64,
}

struct Layout {
    dim: u8,
    /// The nearest-neighbour (in-row) spacing on the left; the right lattice's rows are
    /// 2x further apart across x, and its x-layers `ratio` (2 in 3D, 4 in 2D) times.
    d_left: f64,
    dx_left: f64,
    dx_right: f64,
    layers_left: usize,
    layers_right: usize,
    wall_layers_left: usize,
    wall_layers_right: usize,
    per_layer_left: usize,
    per_layer_right: usize,
    /// Rows (1D: particles) a side of the cross-section, left and right.
    side_left: usize,
    side_right: usize,
    cross: [f64; 2],
}

fn layout(config: &RunConfig) -> Layout {
    let dim = config.dim;
    let n = config.resolution as usize;
    let d_left = 0.5 / n as f64;
    // The right lattice's x-layers are `ratio` times further apart: in 2D its 12 rows are
    // 2x further apart than the 24 on the left, so 4x along x; in 3D 2x in every direction.
    let ratio = match dim {
        1 => DENSITY_RATIO,
        2 => 4.0,
        _ => 2.0,
    };
    let (side_left, side_right) = if dim == 1 {
        (1, 1)
    } else {
        (SIDE_LEFT, SIDE_LEFT / 2)
    };
    let per = |side: usize| lattice::layer_points(dim, PACKING, side, d_left, 0).len();
    let dx_left = lattice::layer_spacing(dim, PACKING, d_left);
    let dx_right = ratio * dx_left;
    // Walls: enough layers to cover two kernel supports, h ~ hfact x the in-row spacing
    // along x, the largest spacing of each lattice: d on the left, `ratio` d on the right
    // (its rows are only 2x further apart across x).
    let support = crate::engine::kernel::radius(config.kernel) * config.hfact;
    let wall = |spacing: f64, dx: f64| (2.0 * support * spacing / dx).ceil() as usize + 1;
    let layers = |dx: f64| ((0.5 / dx).round() as usize).max(1);
    Layout {
        dim,
        d_left,
        dx_left,
        dx_right,
        layers_left: layers(dx_left),
        layers_right: layers(dx_right),
        wall_layers_left: wall(d_left, dx_left),
        wall_layers_right: wall(ratio * d_left, dx_right),
        per_layer_left: per(side_left),
        per_layer_right: per(side_right),
        side_left,
        side_right,
        cross: lattice::cross_section_size(dim, PACKING, SIDE_LEFT, d_left),
    }
}

/// The number of particles (walls included) that [`build`] makes.
pub fn particle_count(config: &RunConfig) -> u64 {
    let l = layout(config);
    ((l.layers_left + l.wall_layers_left) * l.per_layer_left
        + (l.layers_right + l.wall_layers_right) * l.per_layer_right) as u64
}

/// The tube at rest, `left` for x < 0 and `right` for x > 0, with u = P / ((gamma - 1) rho).
/// The particle masses give `left.rho` on the left; the right side has `left.rho / 8`
/// whatever `right.rho` says, so callers check that ratio.
pub fn build(config: &RunConfig, gamma: f64, left: Side, right: Side) -> InitialConditions {
    let l = layout(config);
    let area = match l.dim {
        1 => 1.0,
        2 => l.cross[0],
        _ => l.cross[0] * l.cross[1],
    };
    let mass = left.rho * 0.5 * area / (l.layers_left * l.per_layer_left) as f64;
    let mut p = ParticleState::default();
    let mut add_side = |x0: f64,
                        layers: std::ops::Range<i64>,
                        fluid: std::ops::Range<i64>,
                        dx: f64,
                        d: f64,
                        side: usize,
                        state: Side| {
        for layer in layers {
            let x = x0 + (layer as f64 + 0.5) * dx;
            for yz in lattice::layer_points(l.dim, PACKING, side, d, layer) {
                p.x.push([x, yz[0], yz[1]]);
                p.v.push([0.0; 3]);
                p.m.push(mass);
                p.u.push(state.p / ((gamma - 1.0) * state.rho));
                p.h.push(config.hfact * (mass / state.rho).powf(1.0 / l.dim as f64));
                p.fixed.push(!fluid.contains(&layer));
            }
        }
    };
    let (nl, nr) = (l.layers_left as i64, l.layers_right as i64);
    let (wl, wr) = (l.wall_layers_left as i64, l.wall_layers_right as i64);
    add_side(-0.5, -wl..nl, 0..nl, l.dx_left, l.d_left, l.side_left, left);
    add_side(
        0.0,
        0..nr + wr,
        0..nr,
        l.dx_right,
        2.0 * l.d_left,
        l.side_right,
        right,
    );
    p.id = (0..p.x.len() as u64).collect();
    let x_lo = -0.5 - l.wall_layers_left as f64 * l.dx_left;
    // The right lattice ends where its layers do, at 0.5 only when they tile it (in 1D
    // when the resolution is a multiple of 8, in 2D when it is even).
    let x_hi = (nr + wr) as f64 * l.dx_right;
    InitialConditions {
        dim: l.dim,
        domain: Domain {
            lo: [x_lo, 0.0, 0.0],
            hi: [x_hi, l.cross[0], l.cross[1]],
            periodic: [false, l.dim >= 2, l.dim >= 3],
        },
        particles: p,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::engine::kernel;
    use crate::spec::{default_hfact, KernelKind};

    /// The domain's x range holds every particle, walls included, and ends within half a
    /// layer of the outermost ones, whether or not the layers tile [0, 0.5].
    #[test]
    fn the_domain_encloses_the_walls_at_any_resolution() {
        let side = Side { rho: 1.0, p: 1.0 };
        for (dim, res) in [(1, 64), (1, 100), (1, 203), (2, 37), (3, 20)] {
            let mut c = crate::scenes::test_config("sod", dim);
            c.resolution = res;
            let ic = build(&c, 1.4, side, side);
            let xs = ic.particles.x.iter().map(|x| x[0]);
            let lo = xs.clone().fold(f64::INFINITY, f64::min);
            let hi = xs.fold(f64::NEG_INFINITY, f64::max);
            let l = layout(&c);
            let (d_lo, d_hi) = (lo - ic.domain.lo[0], ic.domain.hi[0] - hi);
            let within = |gap: f64, dx: f64| (gap - 0.5 * dx).abs() < 1e-12;
            assert!(within(d_lo, l.dx_left), "{dim}D res {res}: x_lo gap {d_lo}");
            assert!(
                within(d_hi, l.dx_right),
                "{dim}D res {res}: x_hi gap {d_hi}"
            );
        }
    }

    #[test]
    fn walls_are_two_kernel_supports_thick_on_both_sides() {
        let side = Side { rho: 1.0, p: 1.0 };
        for dim in [1, 2, 3] {
            for k in [KernelKind::M4, KernelKind::M6, KernelKind::WendlandC4] {
                let mut c = crate::scenes::test_config("sod", dim);
                c.resolution = 64;
                c.kernel = k;
                c.hfact = default_hfact(k);
                let p = build(&c, 1.4, side, side).particles;
                assert_eq!(particle_count(&c), p.len() as u64);
                let reach = 2.0 * kernel::radius(k);
                // The deepest wall particle against the widest support (R h) next to it.
                let wall = |left: bool| {
                    let (depth, h) = (0..p.len())
                        .filter(|&i| p.fixed[i] && (p.x[i][0] < 0.0) == left)
                        .fold((0.0f64, 0.0f64), |(depth, h), i| {
                            (depth.max(p.x[i][0].abs() - 0.5), h.max(p.h[i]))
                        });
                    (depth, reach * h)
                };
                for left in [true, false] {
                    let (depth, need) = wall(left);
                    assert!(depth >= need, "{dim}D {k:?} left {left}: {depth} < {need}");
                }
            }
        }
    }
}
