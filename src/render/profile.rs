//! What one particle adds to the picture plane: a radial profile g(q) of the in-plane
//! distance q (in units of its h) and its cumulative C(q) = int_0^q g(s) s ds, for the
//! snapshot's own kernel (`engine::kernel`, normalisation included).
//!
//! - A 2D run: g = sigma_2 f(q), C = sigma_2 F(q), with F(u) = int_0^u f(t) t dt.
//! - A projection of a 3D run: the kernel integrated along the line of sight,
//!   g(q) = Y(q) = sigma_3 int f(sqrt(q^2 + z^2)) dz, and C = int_0^q Y(s) s ds.
//! - A slice of a 3D run at a distance q_z from the particle: g = sigma_3
//!   f(sqrt(q^2 + q_z^2)), whose cumulative is sigma_3 (F(sqrt(q^2 + q_z^2)) - F(q_z))
//!   (substituting u^2 = s^2 + q_z^2).
//!
//! Y and the cumulatives are tabulated once per picture on [`TABLE_INTERVALS`] intervals
//! of [0, R] by Gauss-Legendre quadrature between the kernels' knots (multiples of 1/2),
//! and read back by linear interpolation (relative error below 1e-7).
//!
//! **Depends on**: `engine::kernel`. **Never touches**: particles, files.

use crate::engine::kernel::{Kernel, WendlandC2, WendlandC4, WendlandC6, M4, M5, M6};
use crate::spec::KernelKind;

/// Intervals of the tables over [0, R].
pub const TABLE_INTERVALS: usize = 4096;
/// Gauss-Legendre points per piece of the tables' integrals and per edge of the exact
/// pixel integral (`grid`).
pub const GAUSS_POINTS: usize = 16;
/// Points per table interval of the cumulatives (exact for cubics in s).
const CUMULATIVE_POINTS: usize = 4;
/// Every kernel's knots lie on multiples of this (M5's at 1/2, 3/2, 5/2).
const KNOT_SPACING: f64 = 0.5;

/// The nodes and weights of n-point Gauss-Legendre quadrature on [-1, 1], by Newton's
/// iteration on the Legendre polynomial P_n from the Chebyshev first guess
/// cos(pi (i + 3/4) / (n + 1/2)) (Abramowitz & Stegun 25.4.29).
pub fn gauss_legendre(n: usize) -> Vec<(f64, f64)> {
    let nf = n as f64;
    (0..n)
        .map(|i| {
            let mut x = (std::f64::consts::PI * (i as f64 + 0.75) / (nf + 0.5)).cos();
            let mut dp = 1.0;
            for _ in 0..100 {
                // P_n(x) by the three-term recurrence, and P_n' from P_{n-1}.
                let (mut p0, mut p1) = (1.0, x);
                for k in 2..=n {
                    let kf = k as f64;
                    let p2 = ((2.0 * kf - 1.0) * x * p1 - (kf - 1.0) * p0) / kf;
                    p0 = p1;
                    p1 = p2;
                }
                // P_n' = n (x P_n - P_{n-1}) / (x^2 - 1).
                dp = nf * (x * p1 - p0) / (x * x - 1.0);
                let step = p1 / dp;
                x -= step;
                if step.abs() < 1e-16 {
                    break;
                }
            }
            (x, 2.0 / ((1.0 - x * x) * dp * dp))
        })
        .collect()
}

/// `int_a^b f` by `rule` (nodes and weights on [-1, 1]).
fn integrate(rule: &[(f64, f64)], a: f64, b: f64, f: impl Fn(f64) -> f64) -> f64 {
    let (mid, half) = (0.5 * (a + b), 0.5 * (b - a));
    half * rule
        .iter()
        .map(|&(x, w)| w * f(mid + half * x))
        .sum::<f64>()
}

/// A kernel chosen at run time: its shape in the picture's dimension, sigma_d and R.
#[derive(Clone, Copy)]
pub struct Shape {
    pub f: fn(f64) -> f64,
    pub norm: f64,
    pub radius: f64,
}

fn f_of<K: Kernel, const D: usize>(q: f64) -> f64 {
    K::f_df_d::<D>(q).0
}

fn shape_of<K: Kernel, const D: usize>() -> Shape {
    Shape {
        f: f_of::<K, D>,
        norm: K::norm(D),
        radius: K::RADIUS,
    }
}

impl Shape {
    /// `kind` in `dim` (2 or 3) dimensions; `None` for another dimension.
    pub fn new(kind: KernelKind, dim: usize) -> Option<Shape> {
        macro_rules! pick {
            ($k:ty) => {
                match dim {
                    2 => Some(shape_of::<$k, 2>()),
                    3 => Some(shape_of::<$k, 3>()),
                    _ => None,
                }
            };
        }
        match kind {
            KernelKind::M4 => pick!(M4),
            KernelKind::M5 => pick!(M5),
            KernelKind::M6 => pick!(M6),
            KernelKind::WendlandC2 => pick!(WendlandC2),
            KernelKind::WendlandC4 => pick!(WendlandC4),
            KernelKind::WendlandC6 => pick!(WendlandC6),
        }
    }

    /// `int_lo^hi g`, split at the kernel's knots in u(s) = sqrt(s^2 + offset^2) so
    /// that each piece is smooth.
    fn piecewise(
        &self,
        rule: &[(f64, f64)],
        lo: f64,
        hi: f64,
        offset: f64,
        g: impl Fn(f64) -> f64,
    ) -> f64 {
        let mut cuts = vec![lo];
        let mut knot = KNOT_SPACING;
        while knot < self.radius {
            if knot > offset {
                let s = (knot * knot - offset * offset).sqrt();
                if s > lo && s < hi {
                    cuts.push(s);
                }
            }
            knot += KNOT_SPACING;
        }
        cuts.push(hi);
        cuts.windows(2)
            .map(|w| integrate(rule, w[0], w[1], &g))
            .sum()
    }

    /// The column kernel Y(q) = sigma_3 int f(sqrt(q^2 + z^2)) dz over the support.
    fn column(&self, rule: &[(f64, f64)], q: f64) -> f64 {
        if q >= self.radius {
            return 0.0;
        }
        let z_max = (self.radius * self.radius - q * q).sqrt();
        let f = self.f;
        2.0 * self.norm * self.piecewise(rule, 0.0, z_max, q, |z| f((q * q + z * z).sqrt()))
    }
}

/// A function of q on [0, R] by linear interpolation of its values at the nodes; past R
/// it keeps its value at R.
#[derive(Debug, Clone)]
pub struct Table {
    step: f64,
    values: Vec<f64>,
}

impl Table {
    fn from_fn(radius: f64, value: impl Fn(f64) -> f64) -> Table {
        let step = radius / TABLE_INTERVALS as f64;
        let values = (0..=TABLE_INTERVALS)
            .map(|k| value(k as f64 * step))
            .collect();
        Table { step, values }
    }

    /// The cumulative int_0^q g(s) s ds at the nodes, integrated per interval.
    fn cumulative(radius: f64, g: impl Fn(f64) -> f64) -> Table {
        let rule = gauss_legendre(CUMULATIVE_POINTS);
        let step = radius / TABLE_INTERVALS as f64;
        let mut values = Vec::with_capacity(TABLE_INTERVALS + 1);
        let mut sum = 0.0;
        values.push(0.0);
        for k in 0..TABLE_INTERVALS {
            let (a, b) = (k as f64 * step, (k + 1) as f64 * step);
            sum += integrate(&rule, a, b, |s| g(s) * s);
            values.push(sum);
        }
        Table { step, values }
    }

    #[inline]
    pub fn at(&self, q: f64) -> f64 {
        let x = (q / self.step).max(0.0);
        let k = x as usize;
        if k >= TABLE_INTERVALS {
            return self.values[TABLE_INTERVALS];
        }
        let t = x - k as f64;
        self.values[k] + t * (self.values[k + 1] - self.values[k])
    }

    pub fn last(&self) -> f64 {
        self.values[TABLE_INTERVALS]
    }
}

/// A radially symmetric in-plane profile: what `grid` integrates over pixels.
pub trait Radial {
    /// Where g falls to zero, in units of h.
    fn radius(&self) -> f64;
    /// g(q).
    fn value(&self, q: f64) -> f64;
    /// C(q) = int_0^q g(s) s ds, equal to C(radius) beyond it.
    fn cumulative(&self, q: f64) -> f64;
    /// C(radius): the whole plane holds 2 pi times this.
    fn total(&self) -> f64;
}

/// g and C both from tables: a 2D run, or a projection of a 3D one.
#[derive(Debug, Clone)]
pub struct Tabulated {
    radius: f64,
    g: Table,
    c: Table,
}

impl Tabulated {
    /// The 2D kernel, sigma_2 f(q).
    pub fn plane(shape: Shape) -> Tabulated {
        let g = move |q: f64| shape.norm * (shape.f)(q);
        Tabulated {
            radius: shape.radius,
            g: Table::from_fn(shape.radius, g),
            c: Table::cumulative(shape.radius, g),
        }
    }

    /// The column kernel Y(q) of a 3D kernel.
    pub fn column(shape: Shape) -> Tabulated {
        let rule = gauss_legendre(GAUSS_POINTS);
        let y = |q: f64| shape.column(&rule, q);
        Tabulated {
            radius: shape.radius,
            g: Table::from_fn(shape.radius, y),
            c: Table::cumulative(shape.radius, y),
        }
    }
}

impl Radial for Tabulated {
    fn radius(&self) -> f64 {
        self.radius
    }
    #[inline]
    fn value(&self, q: f64) -> f64 {
        if q >= self.radius {
            0.0
        } else {
            self.g.at(q)
        }
    }
    #[inline]
    fn cumulative(&self, q: f64) -> f64 {
        self.c.at(q)
    }
    fn total(&self) -> f64 {
        self.c.last()
    }
}

/// The 3D kernel and its cumulative F(u) = int_0^u f(t) t dt, for slices.
#[derive(Debug, Clone)]
pub struct SliceKernel {
    shape_f: fn(f64) -> f64,
    norm: f64,
    radius: f64,
    f_cumulative: Table,
}

impl SliceKernel {
    pub fn new(shape: Shape) -> SliceKernel {
        SliceKernel {
            shape_f: shape.f,
            norm: shape.norm,
            radius: shape.radius,
            f_cumulative: Table::cumulative(shape.radius, shape.f),
        }
    }

    /// The in-plane profile of a particle at `qz` (in units of its h) from the plane;
    /// `None` when its support does not reach the plane.
    pub fn at(&self, qz: f64) -> Option<Sliced<'_>> {
        let qz = qz.abs();
        (qz < self.radius).then(|| Sliced {
            kernel: self,
            qz,
            radius: (self.radius * self.radius - qz * qz).sqrt(),
            base: self.f_cumulative.at(qz),
        })
    }

    pub fn radius(&self) -> f64 {
        self.radius
    }
}

/// One particle's profile in the slice plane.
pub struct Sliced<'a> {
    kernel: &'a SliceKernel,
    qz: f64,
    radius: f64,
    base: f64,
}

impl Radial for Sliced<'_> {
    fn radius(&self) -> f64 {
        self.radius
    }
    #[inline]
    fn value(&self, q: f64) -> f64 {
        let u = (q * q + self.qz * self.qz).sqrt();
        self.kernel.norm * (self.kernel.shape_f)(u)
    }
    #[inline]
    fn cumulative(&self, q: f64) -> f64 {
        let u = (q * q + self.qz * self.qz).sqrt();
        self.kernel.norm * (self.kernel.f_cumulative.at(u) - self.base)
    }
    fn total(&self) -> f64 {
        self.kernel.norm * (self.kernel.f_cumulative.last() - self.base)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    const KINDS: [KernelKind; 6] = [
        KernelKind::M4,
        KernelKind::M5,
        KernelKind::M6,
        KernelKind::WendlandC2,
        KernelKind::WendlandC4,
        KernelKind::WendlandC6,
    ];

    #[test]
    fn gauss_legendre_integrates_polynomials_of_degree_2n_minus_1() {
        for n in [1, 2, 3, 4, 16] {
            let rule = gauss_legendre(n);
            let weights: f64 = rule.iter().map(|r| r.1).sum();
            assert!((weights - 2.0).abs() < 1e-13, "{n}: {weights}");
            let k = 2 * n - 1 - (2 * n - 1) % 2; // the highest even power it is exact for
            let got = integrate(&rule, -1.0, 1.0, |x| x.powi(k as i32));
            assert!((got - 2.0 / (k as f64 + 1.0)).abs() < 1e-12, "{n}: {got}");
        }
    }

    /// Every profile holds the kernel's whole weight: 2 pi C(R) = 1 in 2D and for the
    /// column kernel, and the slices' in-plane weights, summed over planes, make 1.
    #[test]
    fn the_profiles_are_normalised_for_every_kernel() {
        for kind in KINDS {
            let plane = Tabulated::plane(Shape::new(kind, 2).unwrap());
            assert!((2.0 * PI * plane.total() - 1.0).abs() < 1e-9, "{kind:?} 2D");
            let column = Tabulated::column(Shape::new(kind, 3).unwrap());
            assert!(
                (2.0 * PI * column.total() - 1.0).abs() < 1e-9,
                "{kind:?} column"
            );
            // The slices' in-plane integrals, summed over planes (by the midpoint rule
            // over q_z), give the 3D normalisation.
            let slices = SliceKernel::new(Shape::new(kind, 3).unwrap());
            let n = 4000;
            let dz = 2.0 * slices.radius() / n as f64;
            let sum: f64 = (0..n)
                .filter_map(|k| slices.at(-slices.radius() + (k as f64 + 0.5) * dz))
                .map(|s| 2.0 * PI * s.total() * dz)
                .sum();
            assert!((sum - 1.0).abs() < 1e-5, "{kind:?} slices {sum}");
            // Y(q) is the in-plane profile of the line of sight: Y(q) = int g_slice(q) dz.
            let q = 0.7;
            let y: f64 = (0..n)
                .filter_map(|k| slices.at(-slices.radius() + (k as f64 + 0.5) * dz))
                .map(|s| s.value(q) * dz)
                .sum();
            assert!(
                (y - column.value(q)).abs() < 1e-5 * column.value(0.0),
                "{kind:?} Y"
            );
        }
    }

    /// The M4 column kernel at q = 0 in closed form: 2 sigma_3 int_0^2 f(z) dz with
    /// int_0^1 (1 - 3/2 z^2 + 3/4 z^3) = 11/16 and int_1^2 (2 - z)^3 / 4 = 1/16.
    #[test]
    fn the_m4_column_kernel_at_its_centre_is_3_over_2_pi() {
        let column = Tabulated::column(Shape::new(KernelKind::M4, 3).unwrap());
        let want = 2.0 / PI * (11.0 / 16.0 + 1.0 / 16.0);
        assert!(
            (column.value(0.0) - want).abs() < 1e-12,
            "{}",
            column.value(0.0)
        );
    }
}
