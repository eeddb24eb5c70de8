//! Smoothing kernels W(r, h) = sigma_d / h^d f(q), q = r / h.
//!
//! Convention (Phantom's, which the contract follows): the support radius is `RADIUS * h`
//! with RADIUS = 2 for M4 and the Wendland kernels, 2.5 for M5 and 3 for M6, and h is tied
//! to density by h = hfact (m / rho)^(1/d). (SWIFT instead scales every kernel to a
//! per-dimension `kernel_gamma`; hfact values are not interchangeable between the two.)
//!
//! # Kernels
//! - [`M4`], [`M5`], [`M6`]: the cubic, quartic and quintic B-splines of Schoenberg (1946)
//!   as used in SPH since Monaghan & Lattanzio (1985); shapes and normalisations as in
//!   Price (2012, J. Comput. Phys. 231, 759) and Phantom's
//!   `kernel_cubic.f90`, `kernel_quartic.f90`, `kernel_quintic.f90`.
//! - [`WendlandC2`], [`WendlandC4`], [`WendlandC6`]: Wendland (1995) functions as listed in
//!   Dehnen & Aly (2012, MNRAS 425, 1068), Table 1, there with support H = 1; here
//!   stretched to support 2h (Phantom's convention), so that with u = q/2,
//!   f(q) = psi(u) and sigma_d = sigma_d^{DA} / 2^d.
//!
//! # Which shape goes with which normalisation
//! A Wendland function is positive definite only up to the dimension it was built for,
//! and the lowest-order one differs between 1D and 2D/3D (Dehnen & Aly 2012, Table 1).
//! So the shape may depend on the dimension: always pair `norm(D)` with
//! [`Kernel::f_df_d::<D>`] (or use the helpers [`Kernel::w`], [`Kernel::grad_w`],
//! [`Kernel::dw_dh`], which do). `f_df` is the 2D/3D shape; for the B-splines it is the
//! shape in every dimension.
//!
//! **Depends on**: nothing. **Never touches**: particles, neighbours, I/O.

use std::f64::consts::PI;

use super::poly::{self, Poly};

/// A Wendland shape (1 - q/2)^k poly(q) on [0, 2): one piece.
fn wendland_piece(k: u32, rest: &[f64]) -> Vec<(f64, Poly)> {
    vec![(2.0, poly::mul(&poly::pow_linear(1.0, -0.5, k), rest))]
}

/// A smoothing kernel, evaluated through its dimensionless shape f(q).
pub trait Kernel: Copy + Send + Sync + Default + 'static {
    /// Support radius in units of h.
    const RADIUS: f64;
    /// Name as in the run specification (`m4`, `wendland_c4`, ...).
    const NAME: &'static str;
    /// Normalisation sigma_d such that the integral of W over d dimensions is 1.
    ///
    /// It normalises the shape `f_df_d::<d>`, which for the Wendland kernels in 1D is not
    /// `f_df`. Panics for d outside 1..=3, which no run specification can reach.
    fn norm(dim: usize) -> f64;
    /// f(q) and df/dq together; both zero for q >= RADIUS.
    ///
    /// The 2D/3D shape: in 1D the Wendland kernels use another one, see [`Kernel::f_df_d`].
    fn f_df(q: f64) -> (f64, f64);

    /// f(q) and df/dq for a D-dimensional run; both zero for q >= RADIUS.
    ///
    /// A const generic rather than an argument so that the per-pair call has no branch
    /// on the dimension after monomorphisation. Defaults to [`Kernel::f_df`].
    #[inline(always)]
    fn f_df_d<const D: usize>(q: f64) -> (f64, f64) {
        Self::f_df(q)
    }

    /// The kernel W(r, h) = sigma_D f(q) / h^D with q = r/h.
    #[inline(always)]
    fn w<const D: usize>(r: f64, h: f64) -> f64 {
        let (f, _) = Self::f_df_d::<D>(r / h);
        Self::norm(D) * f / h.powi(D as i32)
    }

    /// The radial derivative dW/dr = sigma_D f'(q) / h^(D+1), a scalar: the gradient is
    /// this times the unit vector r_ab / |r_ab|.
    #[inline(always)]
    fn grad_w<const D: usize>(r: f64, h: f64) -> f64 {
        let (_, df) = Self::f_df_d::<D>(r / h);
        Self::norm(D) * df / h.powi(D as i32 + 1)
    }

    /// dW/dh at fixed r = -(D f(q) + q f'(q)) sigma_D / h^(D+1), the term that the
    /// grad-h correction Omega sums over neighbours (Springel & Hernquist 2002; Price 2012).
    #[inline(always)]
    fn dw_dh<const D: usize>(r: f64, h: f64) -> f64 {
        let q = r / h;
        let (f, df) = Self::f_df_d::<D>(q);
        -(D as f64 * f + q * df) * Self::norm(D) / h.powi(D as i32 + 1)
    }

    /// The 2D/3D shape f(q) (that of [`Kernel::f_df`]) as polynomials in q between its
    /// knots: `(upper knot, coefficients from q^0 up)` in increasing order, the last
    /// ending at RADIUS. Gravity's softening integrates these exactly
    /// (`gravity::softening`); built once per run, never in a pair loop.
    fn shape_pieces() -> Vec<(f64, Poly)>;

    /// Expected neighbour count in 1D for a given hfact: the number of particles within
    /// the support 2 RADIUS hfact of a uniform lattice of unit spacing.
    fn neighbours_1d(hfact: f64) -> f64 {
        2.0 * Self::RADIUS * hfact
    }

    /// Expected neighbour count in 2D: pi (RADIUS hfact)^2.
    fn neighbours_2d(hfact: f64) -> f64 {
        PI * (Self::RADIUS * hfact).powi(2)
    }

    /// Expected neighbour count in 3D: (4/3) pi (RADIUS hfact)^3 (e.g. ~58 for M4 with
    /// hfact 1.2, Phantom's default).
    fn neighbours_3d(hfact: f64) -> f64 {
        4.0 / 3.0 * PI * (Self::RADIUS * hfact).powi(3)
    }

    /// Expected neighbour count in `dim` dimensions (1, 2 or 3).
    fn neighbours(dim: usize, hfact: f64) -> f64 {
        match dim {
            1 => Self::neighbours_1d(hfact),
            2 => Self::neighbours_2d(hfact),
            3 => Self::neighbours_3d(hfact),
            _ => panic!("kernels are defined in 1, 2 or 3 dimensions, not {dim}"),
        }
    }
}

/// The panic for a dimension outside 1..=3, shared so every `norm` says the same.
#[cold]
fn bad_dim(dim: usize) -> ! {
    panic!("kernels are defined in 1, 2 or 3 dimensions, not {dim}")
}

/// M4 cubic B-spline, support 2h:
/// f = 1 - 3/2 q^2 + 3/4 q^3 (q < 1), 1/4 (2 - q)^3 (1 <= q < 2).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct M4;

impl Kernel for M4 {
    const RADIUS: f64 = 2.0;
    const NAME: &'static str = "m4";

    #[inline(always)]
    fn norm(dim: usize) -> f64 {
        match dim {
            1 => 2.0 / 3.0,
            2 => 10.0 / (7.0 * PI),
            3 => 1.0 / PI,
            _ => bad_dim(dim),
        }
    }

    /// (1/4) [(2 - q)_+^3 - 4 (1 - q)_+^3].
    fn shape_pieces() -> Vec<(f64, Poly)> {
        poly::truncated_powers(&[(0.25, 2.0), (-1.0, 1.0)], 3)
    }

    #[inline(always)]
    fn f_df(q: f64) -> (f64, f64) {
        if q < 1.0 {
            (1.0 - 1.5 * q * q + 0.75 * q * q * q, q * (2.25 * q - 3.0))
        } else if q < 2.0 {
            let a = 2.0 - q;
            (0.25 * a * a * a, -0.75 * a * a)
        } else {
            (0.0, 0.0)
        }
    }
}

/// M5 quartic B-spline, support 2.5h: f = (5/2 - q)^4 - 5 (3/2 - q)^4 + 10 (1/2 - q)^4,
/// each bracket dropped once it turns negative.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct M5;

impl Kernel for M5 {
    const RADIUS: f64 = 2.5;
    const NAME: &'static str = "m5";

    #[inline(always)]
    fn norm(dim: usize) -> f64 {
        match dim {
            1 => 1.0 / 24.0,
            2 => 96.0 / (1199.0 * PI),
            3 => 1.0 / (20.0 * PI),
            _ => bad_dim(dim),
        }
    }

    fn shape_pieces() -> Vec<(f64, Poly)> {
        poly::truncated_powers(&[(1.0, 2.5), (-5.0, 1.5), (10.0, 0.5)], 4)
    }

    #[inline(always)]
    fn f_df(q: f64) -> (f64, f64) {
        if q >= 2.5 {
            return (0.0, 0.0);
        }
        // Sum the truncated powers from the outside in: (x)_+^4 with x = knot - q.
        let a = 2.5 - q;
        let mut f = a.powi(4);
        let mut df = -4.0 * a.powi(3);
        if q < 1.5 {
            let b = 1.5 - q;
            f -= 5.0 * b.powi(4);
            df += 20.0 * b.powi(3);
        }
        if q < 0.5 {
            let c = 0.5 - q;
            f += 10.0 * c.powi(4);
            df -= 40.0 * c.powi(3);
        }
        (f, df)
    }
}

/// M6 quintic B-spline, support 3h: f = (3 - q)^5 - 6 (2 - q)^5 + 15 (1 - q)^5, each
/// bracket dropped once it turns negative.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct M6;

impl Kernel for M6 {
    const RADIUS: f64 = 3.0;
    const NAME: &'static str = "m6";

    #[inline(always)]
    fn norm(dim: usize) -> f64 {
        match dim {
            1 => 1.0 / 120.0,
            2 => 7.0 / (478.0 * PI),
            3 => 1.0 / (120.0 * PI),
            _ => bad_dim(dim),
        }
    }

    fn shape_pieces() -> Vec<(f64, Poly)> {
        poly::truncated_powers(&[(1.0, 3.0), (-6.0, 2.0), (15.0, 1.0)], 5)
    }

    #[inline(always)]
    fn f_df(q: f64) -> (f64, f64) {
        if q >= 3.0 {
            return (0.0, 0.0);
        }
        let a = 3.0 - q;
        let mut f = a.powi(5);
        let mut df = -5.0 * a.powi(4);
        if q < 2.0 {
            let b = 2.0 - q;
            f -= 6.0 * b.powi(5);
            df += 30.0 * b.powi(4);
        }
        if q < 1.0 {
            let c = 1.0 - q;
            f += 15.0 * c.powi(5);
            df -= 75.0 * c.powi(4);
        }
        (f, df)
    }
}

/// Wendland C2, support 2h. With u = q/2 (Dehnen & Aly 2012, Table 1):
/// 2D/3D psi = (1-u)^4 (1+4u); 1D psi = (1-u)^3 (1+3u).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct WendlandC2;

impl Kernel for WendlandC2 {
    const RADIUS: f64 = 2.0;
    const NAME: &'static str = "wendland_c2";

    /// Dehnen & Aly's 5/4, 7/pi, 21/(2 pi) for support 1, divided by 2^d.
    #[inline(always)]
    fn norm(dim: usize) -> f64 {
        match dim {
            1 => 5.0 / 8.0,
            2 => 7.0 / (4.0 * PI),
            3 => 21.0 / (16.0 * PI),
            _ => bad_dim(dim),
        }
    }

    /// (1 - q/2)^4 (1 + 2q).
    fn shape_pieces() -> Vec<(f64, Poly)> {
        wendland_piece(4, &[1.0, 2.0])
    }

    #[inline(always)]
    fn f_df(q: f64) -> (f64, f64) {
        if q >= 2.0 {
            return (0.0, 0.0);
        }
        let u = 0.5 * q;
        let a = 1.0 - u;
        let a3 = a * a * a;
        // psi' = -20 u (1-u)^3, and d/dq = (1/2) d/du.
        (a3 * a * (1.0 + 4.0 * u), -10.0 * u * a3)
    }

    #[inline(always)]
    fn f_df_d<const D: usize>(q: f64) -> (f64, f64) {
        if D != 1 {
            return Self::f_df(q);
        }
        if q >= 2.0 {
            return (0.0, 0.0);
        }
        let u = 0.5 * q;
        let a = 1.0 - u;
        // psi' = -12 u (1-u)^2.
        (a * a * a * (1.0 + 3.0 * u), -6.0 * u * a * a)
    }
}

/// Wendland C4, support 2h. With u = q/2 (Dehnen & Aly 2012, Table 1):
/// 2D/3D psi = (1-u)^6 (1 + 6u + 35/3 u^2); 1D psi = (1-u)^5 (1 + 5u + 8u^2).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct WendlandC4;

impl Kernel for WendlandC4 {
    const RADIUS: f64 = 2.0;
    const NAME: &'static str = "wendland_c4";

    /// Dehnen & Aly's 3/2, 9/pi, 495/(32 pi) for support 1, divided by 2^d.
    #[inline(always)]
    fn norm(dim: usize) -> f64 {
        match dim {
            1 => 3.0 / 4.0,
            2 => 9.0 / (4.0 * PI),
            3 => 495.0 / (256.0 * PI),
            _ => bad_dim(dim),
        }
    }

    /// (1 - q/2)^6 (1 + 3q + 35/12 q^2).
    fn shape_pieces() -> Vec<(f64, Poly)> {
        wendland_piece(6, &[1.0, 3.0, 35.0 / 12.0])
    }

    #[inline(always)]
    fn f_df(q: f64) -> (f64, f64) {
        if q >= 2.0 {
            return (0.0, 0.0);
        }
        let u = 0.5 * q;
        let a = 1.0 - u;
        let a5 = a.powi(5);
        // psi' = -(56/3) u (1 + 5u) (1-u)^5.
        (
            a5 * a * (1.0 + 6.0 * u + 35.0 / 3.0 * u * u),
            -28.0 / 3.0 * u * (1.0 + 5.0 * u) * a5,
        )
    }

    #[inline(always)]
    fn f_df_d<const D: usize>(q: f64) -> (f64, f64) {
        if D != 1 {
            return Self::f_df(q);
        }
        if q >= 2.0 {
            return (0.0, 0.0);
        }
        let u = 0.5 * q;
        let a = 1.0 - u;
        let a4 = a.powi(4);
        // psi' = -14 u (1 + 4u) (1-u)^4.
        (
            a4 * a * (1.0 + 5.0 * u + 8.0 * u * u),
            -7.0 * u * (1.0 + 4.0 * u) * a4,
        )
    }
}

/// Wendland C6, support 2h. With u = q/2 (Dehnen & Aly 2012, Table 1):
/// 2D/3D psi = (1-u)^8 (1 + 8u + 25u^2 + 32u^3); 1D psi = (1-u)^7 (1 + 7u + 19u^2 + 21u^3).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct WendlandC6;

impl Kernel for WendlandC6 {
    const RADIUS: f64 = 2.0;
    const NAME: &'static str = "wendland_c6";

    /// Dehnen & Aly's 55/32, 78/(7 pi), 1365/(64 pi) for support 1, divided by 2^d.
    #[inline(always)]
    fn norm(dim: usize) -> f64 {
        match dim {
            1 => 55.0 / 64.0,
            2 => 39.0 / (14.0 * PI),
            3 => 1365.0 / (512.0 * PI),
            _ => bad_dim(dim),
        }
    }

    /// (1 - q/2)^8 (1 + 4q + 25/4 q^2 + 4 q^3).
    fn shape_pieces() -> Vec<(f64, Poly)> {
        wendland_piece(8, &[1.0, 4.0, 6.25, 4.0])
    }

    #[inline(always)]
    fn f_df(q: f64) -> (f64, f64) {
        if q >= 2.0 {
            return (0.0, 0.0);
        }
        let u = 0.5 * q;
        let a = 1.0 - u;
        let a7 = a.powi(7);
        // psi' = -22 u (1 + 7u + 16u^2) (1-u)^7.
        (
            a7 * a * (1.0 + u * (8.0 + u * (25.0 + 32.0 * u))),
            -11.0 * u * (1.0 + u * (7.0 + 16.0 * u)) * a7,
        )
    }

    #[inline(always)]
    fn f_df_d<const D: usize>(q: f64) -> (f64, f64) {
        if D != 1 {
            return Self::f_df(q);
        }
        if q >= 2.0 {
            return (0.0, 0.0);
        }
        let u = 0.5 * q;
        let a = 1.0 - u;
        let a6 = a.powi(6);
        // psi' = -6 u (3 + 18u + 35u^2) (1-u)^6.
        (
            a6 * a * (1.0 + u * (7.0 + u * (19.0 + 21.0 * u))),
            -3.0 * u * (3.0 + u * (18.0 + 35.0 * u)) * a6,
        )
    }
}

/// Support radius (in units of h) of the kernel a specification names.
pub fn radius(kind: crate::spec::KernelKind) -> f64 {
    use crate::spec::KernelKind as K;
    match kind {
        K::M4 => M4::RADIUS,
        K::M5 => M5::RADIUS,
        K::M6 => M6::RADIUS,
        K::WendlandC2 => WendlandC2::RADIUS,
        K::WendlandC4 => WendlandC4::RADIUS,
        K::WendlandC6 => WendlandC6::RADIUS,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The d-dimensional shell measure: the "area" of the unit sphere times r^(d-1).
    fn shell(dim: usize, r: f64) -> f64 {
        match dim {
            1 => 2.0,
            2 => 2.0 * PI * r,
            3 => 4.0 * PI * r * r,
            _ => unreachable!(),
        }
    }

    fn shape<K: Kernel>(dim: usize, q: f64) -> (f64, f64) {
        match dim {
            1 => K::f_df_d::<1>(q),
            2 => K::f_df_d::<2>(q),
            3 => K::f_df_d::<3>(q),
            _ => unreachable!(),
        }
    }

    /// Composite Simpson over [0, RADIUS] with h = 1. The kernels are piecewise
    /// polynomials with knots at multiples of 1/2, which the 6000 intervals hit exactly,
    /// so the rule's error is far below the 1e-6 tolerance.
    fn integral<K: Kernel>(dim: usize) -> f64 {
        let n = 6000;
        let dq = K::RADIUS / n as f64;
        let g = |q: f64| K::norm(dim) * shape::<K>(dim, q).0 * shell(dim, q);
        let mut s = g(0.0) + g(K::RADIUS);
        for i in 1..n {
            let w = if i % 2 == 1 { 4.0 } else { 2.0 };
            s += w * g(i as f64 * dq);
        }
        s * dq / 3.0
    }

    /// The polynomial pieces are the shape f_df evaluates, piece by piece.
    fn check_pieces<K: Kernel>() {
        let pieces = K::shape_pieces();
        assert_eq!(pieces.last().map(|p| p.0), Some(K::RADIUS), "{}", K::NAME);
        for i in 0..1000 {
            let q = i as f64 * K::RADIUS / 1000.0 + 1.1e-4;
            let Some((_, p)) = pieces.iter().find(|(end, _)| q < *end) else {
                continue;
            };
            let f = K::f_df(q).0;
            assert!(
                (poly::eval(p, q) - f).abs() < 1e-12 * (1.0 + f.abs()),
                "{} f({q})",
                K::NAME
            );
        }
    }

    fn check_all<K: Kernel>() {
        check_pieces::<K>();
        for dim in 1..=3 {
            // (a) normalisation.
            let total = integral::<K>(dim);
            assert!(
                (total - 1.0).abs() < 1e-6,
                "{} {dim}D: integral of W = {total}",
                K::NAME
            );
            // (b) df/dq against a central difference at many q, away from q = 0 where
            // the shape is even and the difference is trivially right.
            let eps = 1e-6;
            for i in 1..400 {
                let q = i as f64 * K::RADIUS / 400.0 + 1.234e-4;
                if q + eps >= K::RADIUS {
                    continue;
                }
                let (_, df) = shape::<K>(dim, q);
                let fd = (shape::<K>(dim, q + eps).0 - shape::<K>(dim, q - eps).0) / (2.0 * eps);
                assert!(
                    (df - fd).abs() <= 1e-6 * (1.0 + df.abs()),
                    "{} {dim}D: df({q}) = {df}, finite difference {fd}",
                    K::NAME
                );
            }
            // (c) compact support, and continuity at its edge.
            for q in [K::RADIUS, K::RADIUS + 1e-12, K::RADIUS + 0.5, 10.0, 1e300] {
                assert_eq!(shape::<K>(dim, q), (0.0, 0.0), "{} {dim}D q={q}", K::NAME);
            }
            let (f_edge, df_edge) = shape::<K>(dim, K::RADIUS - 1e-6);
            assert!(f_edge.abs() < 1e-12 && df_edge.abs() < 1e-8, "{}", K::NAME);
            // (d) a positive peak with zero slope at the centre, positive inside.
            let (f0, df0) = shape::<K>(dim, 0.0);
            assert!(f0 > 0.0 && K::norm(dim) > 0.0, "{}", K::NAME);
            assert_eq!(df0, 0.0, "{} {dim}D: df(0)", K::NAME);
            for i in 0..100 {
                let q = i as f64 * K::RADIUS / 100.0;
                assert!(shape::<K>(dim, q).0 > 0.0, "{} {dim}D f({q})", K::NAME);
            }
        }
    }

    #[test]
    fn m4() {
        check_all::<M4>();
    }
    #[test]
    fn m5() {
        check_all::<M5>();
    }
    #[test]
    fn m6() {
        check_all::<M6>();
    }
    #[test]
    fn wendland_c2() {
        check_all::<WendlandC2>();
    }
    #[test]
    fn wendland_c4() {
        check_all::<WendlandC4>();
    }
    #[test]
    fn wendland_c6() {
        check_all::<WendlandC6>();
    }

    /// Phantom's `kernel_cubic.f90` values, written out rather than recomputed.
    #[test]
    fn m4_matches_phantom() {
        assert_eq!(M4::norm(1), 2.0 / 3.0);
        assert_eq!(M4::norm(2), 10.0 / (7.0 * PI));
        assert_eq!(M4::norm(3), 1.0 / PI);
        assert_eq!(M4::f_df(0.0), (1.0, 0.0));
        assert_eq!(M4::f_df(1.0), (0.25, -0.75));
        let q: f64 = 1.5;
        assert!((M4::f_df(q).0 - 0.25 * (2.0 - q).powi(3)).abs() < 1e-15);
    }

    /// In 3D the Wendland kernels are Phantom's `kernel_WendlandC*.f90`, e.g. C2's
    /// W(0) = 21/(16 pi) / h^3.
    #[test]
    fn wendland_peak_3d() {
        assert!((WendlandC2::w::<3>(0.0, 1.0) - 21.0 / (16.0 * PI)).abs() < 1e-15);
        assert!((WendlandC4::w::<3>(0.0, 1.0) - 495.0 / (256.0 * PI)).abs() < 1e-15);
        assert!((WendlandC6::w::<3>(0.0, 1.0) - 1365.0 / (512.0 * PI)).abs() < 1e-15);
        // The 1D shapes really are different functions.
        assert_ne!(WendlandC2::f_df_d::<1>(0.7), WendlandC2::f_df_d::<3>(0.7));
    }

    /// `grad_w` and `dw_dh` against finite differences of `w` in r and h.
    fn check_helpers<K: Kernel, const D: usize>() {
        let h = 0.37;
        let eps = 1e-7;
        for i in 1..50 {
            let r = i as f64 * K::RADIUS * h / 50.0 + 1e-5;
            let gr = (K::w::<D>(r + eps, h) - K::w::<D>(r - eps, h)) / (2.0 * eps);
            let gh = (K::w::<D>(r, h + eps) - K::w::<D>(r, h - eps)) / (2.0 * eps);
            let scale = K::w::<D>(0.0, h) / h;
            assert!(
                (K::grad_w::<D>(r, h) - gr).abs() < 1e-6 * scale,
                "{}",
                K::NAME
            );
            assert!(
                (K::dw_dh::<D>(r, h) - gh).abs() < 1e-6 * scale,
                "{}",
                K::NAME
            );
        }
    }

    #[test]
    fn helpers_match_finite_differences() {
        check_helpers::<M4, 1>();
        check_helpers::<M5, 2>();
        check_helpers::<M6, 3>();
        check_helpers::<WendlandC2, 1>();
        check_helpers::<WendlandC4, 2>();
        check_helpers::<WendlandC6, 3>();
        check_helpers::<WendlandC6, 1>();
    }

    #[test]
    fn neighbour_numbers() {
        // Phantom's default M4 with hfact 1.2 has about 58 neighbours in 3D.
        assert!((M4::neighbours_3d(1.2) - 57.9).abs() < 0.1);
        assert_eq!(M4::neighbours_1d(1.2), 4.8);
        assert!((M6::neighbours(2, 1.0) - 9.0 * PI).abs() < 1e-12);
    }
}
