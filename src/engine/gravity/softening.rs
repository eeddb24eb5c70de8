//! Gravity softened by the smoothing kernel (3D), with h as the softening length: the
//! potential of a unit mass spread as W(r, h), its force, dphi/dh and dW/dr, exact
//! integrals of each kernel's polynomial pieces (`Kernel::shape_pieces`).
//!
//! ```text
//! M(q)    = 4 pi sigma int_0^q f(s) s^2 ds                   (mass within q; M(R) = 1)
//! phi(r)  = [-M(q)/q - 4 pi sigma int_q^R f(s) s ds] / h     (q = r/h < R; -1/r beyond)
//! dphi/dr = M(q) / (q^2 h^2)                                 (Newtonian 1/r^2 beyond)
//! dphi/dh = -(phi~ + q dphi~/dq) / h^2                      (zero beyond the support)
//! ```
//! (Price & Monaghan 2007, MNRAS 374, 1347, eqs. 12-19 and appendix A, there for M4; here
//! for any kernel.) On piece k of the shape, M(q) = c_k + 4 pi sigma I_k(q) with I_k a
//! polynomial from q^3 up, so phi~ = -c_k/q + P_k(q) and phi~ + q phi~' = P_k + q P_k'
//! (the 1/q term cancels): each quantity is a polynomial, or one plus a single power
//! of 1/q, evaluated by Horner's rule.
//!
//! **Depends on**: `kernel`, `poly`. **Never touches**: particles.

use std::f64::consts::PI;

use crate::engine::kernel::Kernel;
use crate::engine::poly::{self, Poly};

/// One piece of the shape, q below `end`.
#[derive(Debug, Clone, Default)]
struct Piece {
    end: f64,
    /// c_k: M(q) = c_k + 4 pi sigma I_k(q) on this piece.
    mass0: f64,
    /// 4 pi sigma I_k(q) / q^3.
    force: Poly,
    /// P_k(q): phi~ = -c_k / q + P_k(q).
    potential: Poly,
    /// P_k + q P_k'.
    dphi_dh: Poly,
    /// sigma df/dq.
    dw: Poly,
}

/// The softened potential and force of one kernel in 3D.
#[derive(Debug, Clone, Default)]
pub struct Softening {
    radius: f64,
    pieces: Vec<Piece>,
}

/// What one mass contributes at distance r with softening h.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Kernelled {
    /// (dphi/dr) / r: the acceleration is -G m this times r_ab.
    pub force: f64,
    /// phi(r, h) (negative; -1/r beyond the support).
    pub potential: f64,
    /// dW/dr at (r, h) (zero beyond the support).
    pub dw_dr: f64,
}

impl Softening {
    /// The tables of kernel K (built once per run).
    pub fn of<K: Kernel>() -> Self {
        let s = 4.0 * PI * K::norm(3);
        let shape = K::shape_pieces();
        // Per piece: the antiderivatives I_k of q^2 f and J_k of q f.
        let ints: Vec<(Poly, Poly)> = shape
            .iter()
            .map(|(_, p)| {
                (
                    poly::antiderivative(&poly::shift_up(p, 2)),
                    poly::antiderivative(&poly::shift_up(p, 1)),
                )
            })
            .collect();
        let starts: Vec<f64> = std::iter::once(0.0)
            .chain(shape.iter().map(|p| p.0))
            .collect();
        // int_{start_k}^{end_k} q f dq per piece, and its sum over the pieces beyond k.
        let segs: Vec<f64> = (0..shape.len())
            .map(|k| poly::eval(&ints[k].1, shape[k].0) - poly::eval(&ints[k].1, starts[k]))
            .collect();
        let mut mass_start = 0.0;
        let mut pieces = Vec::with_capacity(shape.len());
        for (k, (end, p)) in shape.iter().enumerate() {
            let (i, j) = &ints[k];
            let mass0 = mass_start - s * poly::eval(i, starts[k]);
            mass_start = mass0 + s * poly::eval(i, *end);
            let tail: f64 = segs[k + 1..].iter().sum();
            let constant = s * (poly::eval(j, *end) + tail);
            let potential = poly::add(
                &poly::add(
                    &poly::scale(&poly::shift_down(i, 1), -s),
                    &poly::scale(j, s),
                ),
                &[-constant],
            );
            let dphi_dh = potential
                .iter()
                .enumerate()
                .map(|(n, c)| c * (n + 1) as f64)
                .collect();
            pieces.push(Piece {
                end: *end,
                mass0,
                force: poly::scale(&poly::shift_down(i, 3), s),
                potential,
                dphi_dh,
                dw: poly::scale(&poly::derivative(p), K::norm(3)),
            });
        }
        Softening {
            radius: K::RADIUS,
            pieces,
        }
    }

    /// The support radius in units of h.
    pub fn radius(&self) -> f64 {
        self.radius
    }

    #[inline(always)]
    fn piece(&self, q: f64) -> Option<&Piece> {
        self.pieces.iter().find(|p| q < p.end)
    }

    /// Force, potential and dW/dr of a unit mass at r > 0 with softening h.
    #[inline]
    pub fn at(&self, r: f64, h: f64) -> Kernelled {
        let q = r / h;
        match self.piece(q) {
            None => Kernelled {
                force: 1.0 / (r * r * r),
                potential: -1.0 / r,
                dw_dr: 0.0,
            },
            Some(p) => {
                let (ih, iq) = (1.0 / h, 1.0 / q);
                let ih3 = ih * ih * ih;
                Kernelled {
                    force: (p.mass0 * iq * iq * iq + poly::eval(&p.force, q)) * ih3,
                    potential: (poly::eval(&p.potential, q) - p.mass0 * iq) * ih,
                    dw_dr: poly::eval(&p.dw, q) * ih3 * ih,
                }
            }
        }
    }

    /// phi(0, h): a particle's potential at its own position (the self term).
    #[inline]
    pub fn self_potential(&self, h: f64) -> f64 {
        self.pieces[0].potential[0] / h
    }

    /// dphi/dh at fixed r (r = 0 included), zero beyond the support.
    #[inline]
    pub fn dphi_dh(&self, r: f64, h: f64) -> f64 {
        let q = r / h;
        self.piece(q)
            .map_or(0.0, |p| -poly::eval(&p.dphi_dh, q) / (h * h))
    }

    /// M(q): the fraction of the kernel's mass within q (for tests).
    pub fn mass_within(&self, q: f64) -> f64 {
        self.piece(q)
            .map_or(1.0, |p| p.mass0 + poly::eval(&p.force, q) * q * q * q)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::engine::kernel::{WendlandC2, WendlandC4, WendlandC6, M4, M5, M6};

    /// Composite Simpson of g over [a, b] with n (even) intervals.
    fn simpson(g: impl Fn(f64) -> f64, a: f64, b: f64, n: usize) -> f64 {
        let dx = (b - a) / n as f64;
        let mut s = g(a) + g(b);
        for i in 1..n {
            s += if i % 2 == 1 { 4.0 } else { 2.0 } * g(a + i as f64 * dx);
        }
        s * dx / 3.0
    }

    /// The mass within q by direct quadrature of the kernel (`Kernel::f_df`), split at
    /// the half-integer knots so that Simpson is exact to round-off on each piece.
    fn mass_quadrature<K: Kernel>(q: f64) -> f64 {
        let g = |s: f64| 4.0 * PI * K::norm(3) * K::f_df(s).0 * s * s;
        let mut total = 0.0;
        let mut a = 0.0;
        while a < q {
            let b = (a + 0.5).min(q);
            total += simpson(g, a, b, 512);
            a = b;
        }
        total
    }

    /// Force, potential and dphi/dh against independent quadratures of the kernel mass
    /// (force = M(q)/r^3 h^0; phi = -1/(R h) - int_r^{R h} M/r'^2 dr'), dW/dr against
    /// the kernel's own gradient, dphi/dh against a central difference in h, and the
    /// Newtonian forms beyond the support.
    fn check<K: Kernel>() {
        let soft = Softening::of::<K>();
        let h = 0.7;
        let r_max = K::RADIUS * h;
        assert!(
            (soft.mass_within(K::RADIUS - 1e-14) - 1.0).abs() < 1e-12,
            "{}",
            K::NAME
        );
        for i in 1..60 {
            let r = i as f64 / 60.0 * 1.2 * r_max + 1.3e-3;
            let k = soft.at(r, h);
            let m = mass_quadrature::<K>((r / h).min(K::RADIUS));
            let want_force = m / (r * r * r);
            assert!(
                (k.force - want_force).abs() < 1e-9 * want_force,
                "{} force at r={r}: {} vs {want_force}",
                K::NAME,
                k.force
            );
            let outside = simpson(
                |s| mass_quadrature::<K>(s / h) / (s * s),
                r.min(r_max),
                r_max,
                200,
            );
            let want_phi = -1.0 / r.max(r_max) - outside;
            assert!(
                (k.potential - want_phi).abs() < 1e-8 * want_phi.abs(),
                "{} potential at r={r}: {} vs {want_phi}",
                K::NAME,
                k.potential
            );
            let grad = K::grad_w::<3>(r, h);
            assert!(
                (k.dw_dr - grad).abs() < 1e-10 * (1.0 + grad.abs()),
                "{} dW/dr at r={r}: {} vs {grad}",
                K::NAME,
                k.dw_dr
            );
            let eps = 1e-6 * h;
            let fd = (soft.at(r, h + eps).potential - soft.at(r, h - eps).potential) / (2.0 * eps);
            let dh = soft.dphi_dh(r, h);
            assert!(
                (dh - fd).abs() < 1e-6 * (1.0 + fd.abs()),
                "{} dphi/dh at r={r}: {dh} vs {fd}",
                K::NAME
            );
            if r >= r_max {
                assert_eq!(k.force, 1.0 / (r * r * r));
                assert_eq!(k.potential, -1.0 / r);
                assert_eq!(dh, 0.0);
            }
        }
        // The self term is the limit r -> 0.
        let near = soft.at(1e-7 * h, h).potential;
        assert!((soft.self_potential(h) - near).abs() < 1e-9, "{}", K::NAME);
        let fd = (soft.self_potential(h + 1e-6) - soft.self_potential(h - 1e-6)) / 2e-6;
        assert!((soft.dphi_dh(0.0, h) - fd).abs() < 1e-6, "{}", K::NAME);
    }

    #[test]
    fn every_kernel_matches_its_mass_integrals() {
        check::<M4>();
        check::<M5>();
        check::<M6>();
        check::<WendlandC2>();
        check::<WendlandC4>();
        check::<WendlandC6>();
    }

    /// M4 against the closed forms of Price & Monaghan (2007), appendix A (there with
    /// h^2 phi' and h phi written out piece by piece).
    #[test]
    fn m4_matches_the_closed_form() {
        let soft = Softening::of::<M4>();
        for i in 1..40 {
            let q = i as f64 * 0.05 + 1e-4;
            let (phi, dphi) = if q < 1.0 {
                (
                    2.0 / 3.0 * q * q - 0.3 * q.powi(4) + 0.1 * q.powi(5) - 1.4,
                    4.0 / 3.0 * q - 1.2 * q.powi(3) + 0.5 * q.powi(4),
                )
            } else {
                (
                    4.0 / 3.0 * q * q - q.powi(3) + 0.3 * q.powi(4) - q.powi(5) / 30.0 - 1.6
                        + 1.0 / (15.0 * q),
                    8.0 / 3.0 * q - 3.0 * q * q + 1.2 * q.powi(3)
                        - q.powi(4) / 6.0
                        - 1.0 / (15.0 * q * q),
                )
            };
            let k = soft.at(q, 1.0);
            assert!(
                (k.potential - phi).abs() < 1e-13,
                "phi({q}) {} {phi}",
                k.potential
            );
            assert!(
                (k.force * q - dphi).abs() < 1e-13,
                "phi'({q}) {} {dphi}",
                k.force * q
            );
        }
        assert!((soft.self_potential(1.0) + 1.4).abs() < 1e-13);
    }
}
