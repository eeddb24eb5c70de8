//! SPH interpolation of particles to a grid of pixels: each pixel gets, for each
//! particle, the mean over the pixel of the particle's kernel in the picture plane, times
//! the particle's weights (two sums at once: a field and its normalisation).
//!
//! How the mean over a pixel is found depends on the particle's size s, its in-plane
//! support radius in pixels:
//! - s < [`EXACT_BELOW_PIXELS`]: exactly, as splash renders (Petkova, Laibe & Bonnell
//!   2018, J. Comput. Phys. 353, 300): the integral of a radial profile g over a
//!   rectangle is the signed sum over its four edges of the integrals over the triangles
//!   that the edges make with the particle, and each triangle's integral is
//!   int C(d / cos phi) dphi over the angles the edge spans, where d is the edge line's
//!   distance from the particle and C(q) = int_0^q g(s) s ds (`profile`). That angle
//!   integral is analytic past the support (C is constant there) and Gauss-Legendre
//!   within it. Neighbouring pixels share their edges' integrals, so a particle's weight
//!   over the pixels it covers sums to its whole kernel exactly, however small it is.
//! - larger particles: projections and 2D runs by Gauss-Legendre quadrature over the
//!   pixel ([`QUADRATURE_POINTS_NEAR`] points a side up to [`FEW_POINTS_FROM_PIXELS`],
//!   [`QUADRATURE_POINTS_FAR`] beyond), whose error falls as (pixel / h)^(2n); slices
//!   by the kernel at the pixel centre, as splash's cross-sections.
//!
//! Each band of [`BAND_ROWS`] rows is filled by one task from the particles that reach
//! it, in their order, so that the result does not depend on the thread count.
//!
//! **Depends on**: `profile`, rayon. **Never touches**: files, snapshots.

use rayon::prelude::*;

use super::profile::{gauss_legendre, Radial, SliceKernel, Tabulated, GAUSS_POINTS};

/// Particles whose support radius spans fewer pixels than this are integrated exactly.
pub const EXACT_BELOW_PIXELS: f64 = 6.0;
/// Gauss-Legendre points a side of a pixel for particles from `EXACT_BELOW_PIXELS` up to
/// `FEW_POINTS_FROM_PIXELS`, and beyond.
pub const QUADRATURE_POINTS_NEAR: usize = 3;
pub const QUADRATURE_POINTS_FAR: usize = 2;
pub const FEW_POINTS_FROM_PIXELS: f64 = 24.0;
/// Rows of pixels that one task fills.
const BAND_ROWS: usize = 8;
/// Cost, in kernel evaluations, of an exactly integrated pixel (two edges of
/// `GAUSS_POINTS` points each, shared with the neighbours).
const EXACT_PIXEL_COST: u64 = 2 * GAUSS_POINTS as u64;

/// The pixels: `nx` by `ny` of `dx` by `dy`, the first with its lower left corner at
/// (`x0`, `y0`); rows run from the bottom up.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Frame {
    pub nx: usize,
    pub ny: usize,
    pub x0: f64,
    pub y0: f64,
    pub dx: f64,
    pub dy: f64,
}

/// A particle as the picture sees it: its position in the plane, its distance from the
/// slice plane (slices only), its h, and what it adds to each of the two sums per unit
/// of kernel.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Splat {
    pub x: f64,
    pub y: f64,
    pub dz: f64,
    pub h: f64,
    pub w: [f64; 2],
}

/// The kernel in the picture plane.
#[derive(Clone, Copy)]
pub enum PlaneKernel<'a> {
    /// A 2D run's kernel, or a 3D one integrated along the line of sight (per unit
    /// area: divided by h^2).
    Surface(&'a Tabulated),
    /// A 3D kernel cut by the plane (per unit volume: divided by h^3).
    Slice(&'a SliceKernel),
}

/// How one particle's pixels are found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Method {
    Exact,
    Quadrature(usize),
    Centre,
}

/// The two sums on the frame's pixels, row-major from the bottom row.
#[derive(Debug, Clone, PartialEq)]
pub struct Sums {
    pub frame: Frame,
    pub sums: [Vec<f64>; 2],
}

/// Which particles reach which bands, and what filling them costs.
pub struct Plan<'a> {
    frame: Frame,
    kernel: PlaneKernel<'a>,
    splats: &'a [Splat],
    bands: Vec<Vec<u32>>,
    /// Kernel evaluations the fill will make (saturating).
    pub work: u64,
}

impl PlaneKernel<'_> {
    /// The in-plane support radius of `p` in its own h, if it reaches the plane.
    fn reach(&self, p: &Splat) -> Option<f64> {
        match self {
            PlaneKernel::Surface(t) => Some(t.radius()),
            PlaneKernel::Slice(s) => s.at(p.dz / p.h).map(|sl| sl.radius()),
        }
    }

    fn method(&self, frame: &Frame, radius_h: f64, h: f64) -> Method {
        let s = radius_h * h / frame.dx.min(frame.dy);
        match self {
            _ if s < EXACT_BELOW_PIXELS => Method::Exact,
            PlaneKernel::Slice(_) => Method::Centre,
            PlaneKernel::Surface(_) if s < FEW_POINTS_FROM_PIXELS => {
                Method::Quadrature(QUADRATURE_POINTS_NEAR)
            }
            PlaneKernel::Surface(_) => Method::Quadrature(QUADRATURE_POINTS_FAR),
        }
    }
}

/// Pixel index range [lo, hi) that a support [c - r, c + r] touches along one axis.
fn span(c: f64, r: f64, start: f64, step: f64, n: usize) -> (usize, usize) {
    let lo = ((c - r - start) / step).floor().max(0.0);
    let hi = ((c + r - start) / step).floor() + 1.0;
    let hi = hi.min(n as f64);
    if lo.is_nan() || hi.is_nan() || hi <= lo {
        return (0, 0);
    }
    (lo as usize, hi as usize)
}

/// The particles' bands and the cost of filling them.
pub fn plan<'a>(frame: Frame, kernel: PlaneKernel<'a>, splats: &'a [Splat]) -> Plan<'a> {
    let n_bands = frame.ny.div_ceil(BAND_ROWS);
    let mut bands: Vec<Vec<u32>> = vec![Vec::new(); n_bands];
    let mut work = 0u64;
    for (b, p) in splats.iter().enumerate() {
        let usable = p.x.is_finite() && p.y.is_finite() && p.h.is_finite() && p.h > 0.0;
        let Some(radius_h) = kernel.reach(p).filter(|_| usable) else {
            continue;
        };
        let r = radius_h * p.h;
        let (i0, i1) = span(p.x, r, frame.x0, frame.dx, frame.nx);
        let (j0, j1) = span(p.y, r, frame.y0, frame.dy, frame.ny);
        if i0 >= i1 || j0 >= j1 {
            continue;
        }
        let cost = match kernel.method(&frame, radius_h, p.h) {
            Method::Exact => EXACT_PIXEL_COST,
            Method::Quadrature(n) => (n * n) as u64,
            Method::Centre => 1,
        };
        let pixels = ((i1 - i0) * (j1 - j0)) as u64;
        work = work.saturating_add(pixels.saturating_mul(cost));
        // Particle indices fit u32: a snapshot's rows are capped far below.
        let index = b as u32;
        for band in &mut bands[j0 / BAND_ROWS..=(j1 - 1) / BAND_ROWS] {
            band.push(index);
        }
    }
    Plan {
        frame,
        kernel,
        splats,
        bands,
        work,
    }
}

impl Plan<'_> {
    /// The two sums on every pixel.
    pub fn fill(&self) -> Sums {
        let f = self.frame;
        let cells = f.nx * f.ny;
        let mut a = vec![0.0; cells];
        let mut b = vec![0.0; cells];
        let rule_edges = gauss_legendre(GAUSS_POINTS);
        let rules = [
            gauss_legendre(QUADRATURE_POINTS_NEAR),
            gauss_legendre(QUADRATURE_POINTS_FAR),
        ];
        let chunk = BAND_ROWS * f.nx;
        a.par_chunks_mut(chunk)
            .zip(b.par_chunks_mut(chunk))
            .zip(self.bands.par_iter())
            .enumerate()
            .for_each(|(k, ((a, b), members))| {
                let rows = k * BAND_ROWS..(k * BAND_ROWS + a.len() / f.nx);
                let mut band = Band {
                    frame: &f,
                    rows,
                    out: [a, b],
                    edges: &rule_edges,
                    rules: &rules,
                };
                for &m in members {
                    let p = &self.splats[m as usize];
                    band.add(self.kernel, p);
                }
            });
        Sums {
            frame: f,
            sums: [a, b],
        }
    }
}

/// The rows of one band, being filled.
struct Band<'a> {
    frame: &'a Frame,
    rows: std::ops::Range<usize>,
    out: [&'a mut [f64]; 2],
    edges: &'a [(f64, f64)],
    rules: &'a [Vec<(f64, f64)>; 2],
}

impl Band<'_> {
    fn add(&mut self, kernel: PlaneKernel<'_>, p: &Splat) {
        let Some(radius_h) = kernel.reach(p) else {
            return;
        };
        let method = kernel.method(self.frame, radius_h, p.h);
        match kernel {
            PlaneKernel::Surface(t) => self.add_profile(t, p, method, p.h * p.h),
            PlaneKernel::Slice(s) => {
                if let Some(sliced) = s.at(p.dz / p.h) {
                    self.add_profile(&sliced, p, method, p.h * p.h * p.h);
                }
            }
        }
    }

    /// Adds `p`'s weights times the mean over each pixel of g(|r - r_p| / h) / `h_d`.
    fn add_profile<R: Radial>(&mut self, g: &R, p: &Splat, method: Method, h_d: f64) {
        let f = *self.frame;
        let r = g.radius() * p.h;
        let (i0, i1) = span(p.x, r, f.x0, f.dx, f.nx);
        let (j0, j1) = span(p.y, r, f.y0, f.dy, f.ny);
        let (j0, j1) = (j0.max(self.rows.start), j1.min(self.rows.end));
        if i0 >= i1 || j0 >= j1 {
            return;
        }
        let means = match method {
            Method::Exact => exact_means(g, p, &f, (i0, i1), (j0, j1), self.edges),
            Method::Quadrature(n) => {
                let rule = if n == QUADRATURE_POINTS_NEAR {
                    &self.rules[0]
                } else {
                    &self.rules[1]
                };
                quadrature_means(g, p, &f, (i0, i1), (j0, j1), rule)
            }
            Method::Centre => quadrature_means(g, p, &f, (i0, i1), (j0, j1), &[(0.0, 2.0)]),
        };
        let width = i1 - i0;
        for j in j0..j1 {
            let row = (j - self.rows.start) * f.nx;
            for i in i0..i1 {
                let k = means[(j - j0) * width + (i - i0)] / h_d;
                self.out[0][row + i] += p.w[0] * k;
                self.out[1][row + i] += p.w[1] * k;
            }
        }
    }
}

/// Means of g over pixels by the product rule `rule` (on [-1, 1], weights summing to 2).
fn quadrature_means<R: Radial>(
    g: &R,
    p: &Splat,
    f: &Frame,
    (i0, i1): (usize, usize),
    (j0, j1): (usize, usize),
    rule: &[(f64, f64)],
) -> Vec<f64> {
    let mut out = Vec::with_capacity((i1 - i0) * (j1 - j0));
    let inv_h = 1.0 / p.h;
    for j in j0..j1 {
        let yc = f.y0 + (j as f64 + 0.5) * f.dy - p.y;
        for i in i0..i1 {
            let xc = f.x0 + (i as f64 + 0.5) * f.dx - p.x;
            let mut sum = 0.0;
            for &(ny, wy) in rule {
                let y = yc + 0.5 * f.dy * ny;
                for &(nx, wx) in rule {
                    let x = xc + 0.5 * f.dx * nx;
                    sum += wx * wy * g.value((x * x + y * y).sqrt() * inv_h);
                }
            }
            out.push(0.25 * sum);
        }
    }
    out
}

/// Exact means of g over pixels, from the integrals over their edges (module doc).
fn exact_means<R: Radial>(
    g: &R,
    p: &Splat,
    f: &Frame,
    (i0, i1): (usize, usize),
    (j0, j1): (usize, usize),
    rule: &[(f64, f64)],
) -> Vec<f64> {
    let inv_h = 1.0 / p.h;
    // Pixel corners relative to the particle, in units of its h.
    let xs: Vec<f64> = (i0..=i1)
        .map(|i| (f.x0 + i as f64 * f.dx - p.x) * inv_h)
        .collect();
    let ys: Vec<f64> = (j0..=j1)
        .map(|j| (f.y0 + j as f64 * f.dy - p.y) * inv_h)
        .collect();
    let (w, hgt) = (i1 - i0, j1 - j0);
    // v[a][j]: the signed integral over the vertical edge x = xs[a], y in [ys[j], ys[j+1]];
    // u[j][a]: over the horizontal edge y = ys[j], x in [xs[a], xs[a+1]].
    let mut v = vec![0.0; (w + 1) * hgt];
    for a in 0..=w {
        for j in 0..hgt {
            v[a * hgt + j] = xs[a].signum() * edge(g, xs[a].abs(), ys[j], ys[j + 1], rule);
        }
    }
    let mut u = vec![0.0; (hgt + 1) * w];
    for j in 0..=hgt {
        for a in 0..w {
            u[j * w + a] = ys[j].signum() * edge(g, ys[j].abs(), xs[a], xs[a + 1], rule);
        }
    }
    let area = (f.dx * inv_h) * (f.dy * inv_h);
    let mut out = Vec::with_capacity(w * hgt);
    for j in 0..hgt {
        for a in 0..w {
            // Counter-clockwise: bottom, right, top, left.
            let integral =
                -u[j * w + a] + v[(a + 1) * hgt + j] + u[(j + 1) * w + a] - v[a * hgt + j];
            out.push(integral / area);
        }
    }
    out
}

/// int_{atan(a/d)}^{atan(b/d)} C(d / cos phi) dphi (a < b): the integral of g over the
/// triangle that the particle makes with the segment from a to b of a line at distance
/// d from it (0 when the line passes through it).
fn edge<R: Radial>(g: &R, d: f64, a: f64, b: f64, rule: &[(f64, f64)]) -> f64 {
    if d <= 0.0 {
        return 0.0;
    }
    let (pa, pb) = (a.atan2(d), b.atan2(d));
    let radius = g.radius();
    let total = g.total();
    if d >= radius {
        return total * (pb - pa);
    }
    // Beyond the angle where d / cos phi = R, C holds its total.
    let pc = (d / radius).acos();
    let (lo, hi) = (pa.max(-pc), pb.min(pc));
    let inside = (hi - lo).max(0.0);
    let mut sum = total * ((pb - pa) - inside);
    if inside > 0.0 {
        let (mid, half) = (0.5 * (lo + hi), 0.5 * (hi - lo));
        sum += half
            * rule
                .iter()
                .map(|&(x, wt)| wt * g.cumulative(d / (mid + half * x).cos()))
                .sum::<f64>();
    }
    sum
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::render::profile::Shape;
    use crate::spec::KernelKind;

    fn frame(n: usize, width: f64) -> Frame {
        Frame {
            nx: n,
            ny: n,
            x0: 0.0,
            y0: 0.0,
            dx: width / n as f64,
            dy: width / n as f64,
        }
    }

    /// The mean of g over the pixel [x0, x1] x [y0, y1] (in h units) by a fine midpoint
    /// rule: the reference the exact integral is held to.
    fn brute_mean(g: &impl Radial, (x0, x1): (f64, f64), (y0, y1): (f64, f64)) -> f64 {
        let n = 2000;
        let (dx, dy) = ((x1 - x0) / n as f64, (y1 - y0) / n as f64);
        let mut sum = 0.0;
        for j in 0..n {
            let y = y0 + (j as f64 + 0.5) * dy;
            for i in 0..n {
                let x = x0 + (i as f64 + 0.5) * dx;
                sum += g.value((x * x + y * y).sqrt());
            }
        }
        sum / (n * n) as f64
    }

    #[test]
    fn the_exact_pixel_mean_matches_a_fine_midpoint_rule() {
        let g = Tabulated::column(Shape::new(KernelKind::M4, 3).unwrap());
        let rule = gauss_legendre(GAUSS_POINTS);
        let f = Frame {
            nx: 1,
            ny: 1,
            x0: 0.0,
            y0: 0.0,
            dx: 1.0,
            dy: 1.0,
        };
        // Pixels holding the particle, cut by its support, and beside it.
        for (x0, y0, side) in [
            (-0.3, -0.6, 1.1),
            (0.4, -1.9, 1.3),
            (-2.5, -2.5, 5.0),
            (1.0, 0.2, 0.5),
        ] {
            let p = Splat {
                x: -x0,
                y: -y0,
                dz: 0.0,
                h: 1.0,
                w: [1.0, 0.0],
            };
            let f = Frame {
                dx: side,
                dy: side,
                ..f
            };
            let got = exact_means(&g, &p, &f, (0, 1), (0, 1), &rule)[0];
            let want = brute_mean(&g, (x0, x0 + side), (y0, y0 + side));
            assert!(
                (got - want).abs() < 2e-6 * want.max(1e-3),
                "{x0} {y0}: {got} {want}"
            );
        }
    }

    /// However small a particle is against the pixels, its pixels hold its whole
    /// weight (per unit area, m / h^2 times the kernel integrates to m).
    #[test]
    fn a_small_particle_puts_its_whole_weight_on_the_pixels() {
        let g = Tabulated::column(Shape::new(KernelKind::M6, 3).unwrap());
        let f = frame(32, 1.0);
        for h in [0.001, 0.004, 0.02] {
            let splats = [Splat {
                x: 0.5013,
                y: 0.4999,
                dz: 0.0,
                h,
                w: [2.0, 1.0],
            }];
            let sums = plan(f, PlaneKernel::Surface(&g), &splats).fill();
            let mass: f64 = sums.sums[0].iter().sum::<f64>() * f.dx * f.dy;
            assert!((mass - 2.0).abs() < 1e-9, "h {h}: {mass}");
        }
    }

    /// Particles on a lattice of spacing dx with m / rho = dx^2 give a surface density
    /// near 1 whichever method fills the pixels: within the lattice's own SPH error
    /// (a few 1e-3 between the particles for M4 at hfact 1.2), and its mean
    /// over the pixels 1 to round-off, since every particle's weight is kept whole.
    #[test]
    fn a_uniform_lattice_renders_uniform() {
        let g = Tabulated::plane(Shape::new(KernelKind::M4, 2).unwrap());
        let spacing = 1.0 / 64.0;
        let mut splats = Vec::new();
        for j in -8..72 {
            for i in -8..72 {
                splats.push(Splat {
                    x: (i as f64 + 0.5) * spacing,
                    y: (j as f64 + 0.5) * spacing,
                    dz: 0.0,
                    h: 1.2 * spacing,
                    w: [spacing * spacing, 0.0],
                });
            }
        }
        // Support radii of 0.6 and 2.4 pixels (exact), 19 and 77 (quadrature).
        for n in [16, 64, 512, 2048] {
            let sums = plan(frame(n, 1.0), PlaneKernel::Surface(&g), &splats).fill();
            let values = &sums.sums[0];
            for &v in values {
                assert!((v - 1.0).abs() < 4e-3, "{n} pixels: {v}");
            }
            let mean = values.iter().sum::<f64>() / values.len() as f64;
            assert!((mean - 1.0).abs() < 1e-6, "{n} pixels: mean {mean}");
        }
    }

    /// Particles of 10 and 40 pixels, whose pixels are means by quadrature, against the
    /// fine midpoint rule: to 1e-5 of the kernel's peak.
    #[test]
    fn quadrature_means_match_a_fine_midpoint_rule() {
        let g = Tabulated::column(Shape::new(KernelKind::M6, 3).unwrap());
        for s in [10.0, 40.0] {
            let f = frame(200, 1.0);
            let h = s * f.dx / g.radius();
            let p = Splat {
                x: 0.5013,
                y: 0.4871,
                dz: 0.0,
                h,
                w: [1.0, 0.0],
            };
            let method = PlaneKernel::Surface(&g).method(&f, g.radius(), h);
            assert!(matches!(method, Method::Quadrature(_)), "{method:?}");
            let sums = plan(f, PlaneKernel::Surface(&g), &[p]).fill();
            for (i, j) in [(100, 97), (101, 99), (103, 97), (100 + s as usize / 2, 97)] {
                let x0 = (f.x0 + i as f64 * f.dx - p.x) / h;
                let y0 = (f.y0 + j as f64 * f.dy - p.y) / h;
                let want = brute_mean(&g, (x0, x0 + f.dx / h), (y0, y0 + f.dy / h)) / (h * h);
                let got = sums.sums[0][j * f.nx + i];
                let peak = g.value(0.0) / (h * h);
                assert!(
                    (got - want).abs() < 1e-5 * peak,
                    "{s}: ({i}, {j}) {got} {want}"
                );
            }
        }
    }

    #[test]
    fn the_result_does_not_depend_on_the_thread_count() {
        let g = SliceKernel::new(Shape::new(KernelKind::WendlandC4, 3).unwrap());
        let mut rng = crate::rng::Lcg(7);
        let splats: Vec<Splat> = (0..500)
            .map(|_| Splat {
                x: rng.next_f64(),
                y: rng.next_f64(),
                dz: 0.1 * (rng.next_f64() - 0.5),
                h: 0.01 + 0.05 * rng.next_f64(),
                w: [1.0, rng.next_f64()],
            })
            .collect();
        let f = frame(100, 1.0);
        let one = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap();
        let a = one.install(|| plan(f, PlaneKernel::Slice(&g), &splats).fill());
        let b = plan(f, PlaneKernel::Slice(&g), &splats).fill();
        assert_eq!(a, b);
    }
}
