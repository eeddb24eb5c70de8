//! Polynomials in one variable, as coefficients from the constant term up: the pieces of
//! the kernels' shapes (`kernel::Kernel::shape_pieces`) and the exact integrals that
//! gravity's softening (`gravity::softening`) builds from them.
//!
//! **Depends on**: nothing. Only set-up code builds these; the pair loops evaluate them
//! with [`eval`].

/// Coefficients c_0, c_1, ... of c_0 + c_1 x + c_2 x^2 + ...
pub type Poly = Vec<f64>;

/// p(x) by Horner's rule.
#[inline(always)]
pub fn eval(p: &[f64], x: f64) -> f64 {
    p.iter().rev().fold(0.0, |acc, &c| acc * x + c)
}

/// a + b.
pub fn add(a: &[f64], b: &[f64]) -> Poly {
    (0..a.len().max(b.len()))
        .map(|k| a.get(k).copied().unwrap_or(0.0) + b.get(k).copied().unwrap_or(0.0))
        .collect()
}

/// s a.
pub fn scale(a: &[f64], s: f64) -> Poly {
    a.iter().map(|c| c * s).collect()
}

/// a b.
pub fn mul(a: &[f64], b: &[f64]) -> Poly {
    if a.is_empty() || b.is_empty() {
        return Vec::new();
    }
    let mut out = vec![0.0; a.len() + b.len() - 1];
    for (i, x) in a.iter().enumerate() {
        for (j, y) in b.iter().enumerate() {
            out[i + j] += x * y;
        }
    }
    out
}

/// (c0 + c1 x)^n.
pub fn pow_linear(c0: f64, c1: f64, n: u32) -> Poly {
    (0..n).fold(vec![1.0], |p, _| mul(&p, &[c0, c1]))
}

/// x^k a.
pub fn shift_up(a: &[f64], k: usize) -> Poly {
    let mut out = vec![0.0; k];
    out.extend_from_slice(a);
    out
}

/// a / x^k, dropping the coefficients below x^k (the caller knows they vanish or takes
/// them apart first).
pub fn shift_down(a: &[f64], k: usize) -> Poly {
    a.iter().skip(k).copied().collect()
}

/// The antiderivative that vanishes at 0.
pub fn antiderivative(a: &[f64]) -> Poly {
    let mut out = vec![0.0];
    out.extend(a.iter().enumerate().map(|(k, c)| c / (k + 1) as f64));
    out
}

pub fn derivative(a: &[f64]) -> Poly {
    a.iter()
        .enumerate()
        .skip(1)
        .map(|(k, c)| c * k as f64)
        .collect()
}

/// A spline written as a sum of truncated powers, sum_j w_j (k_j - x)_+^n, as one
/// polynomial per interval between knots: `(upper knot, polynomial)` in increasing
/// order, the last ending at the largest knot. `terms` are `(w_j, k_j)`.
pub fn truncated_powers(terms: &[(f64, f64)], n: u32) -> Vec<(f64, Poly)> {
    let mut knots: Vec<f64> = terms.iter().map(|t| t.1).collect();
    knots.sort_by(f64::total_cmp);
    knots
        .iter()
        .map(|&end| {
            let p = terms
                .iter()
                .filter(|t| t.1 >= end)
                .fold(Vec::new(), |p, &(w, k)| {
                    add(&p, &scale(&pow_linear(k, -1.0, n), w))
                });
            (end, p)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn products_powers_and_integrals_agree_with_direct_evaluation() {
        let p = pow_linear(2.0, -0.5, 5);
        for x in [-1.0, 0.0, 0.3, 1.7, 4.0] {
            assert!((eval(&p, x) - (2.0 - 0.5 * x).powi(5)).abs() < 1e-12);
            let q = mul(&p, &[1.0, 3.0]);
            assert!((eval(&q, x) - eval(&p, x) * (1.0 + 3.0 * x)).abs() < 1e-10);
        }
        // d/dx of the antiderivative is the polynomial again.
        let a = antiderivative(&p);
        assert_eq!(eval(&a, 0.0), 0.0);
        let back = derivative(&a);
        for (x, y) in back.iter().zip(&p) {
            assert!((x - y).abs() < 1e-12);
        }
        // The integral of (2 - x/2)^5 over [0, 4] is 2^6 / 3.
        assert!((eval(&a, 4.0) - 64.0 / 3.0).abs() < 1e-12);
    }

    #[test]
    fn truncated_powers_drop_each_term_past_its_knot() {
        let pieces = truncated_powers(&[(1.0, 2.0), (-4.0, 1.0)], 3);
        assert_eq!(pieces.len(), 2);
        assert_eq!(pieces[0].0, 1.0);
        let x = 0.4;
        let want = (2.0f64 - x).powi(3) - 4.0 * (1.0f64 - x).powi(3);
        assert!((eval(&pieces[0].1, x) - want).abs() < 1e-12);
        assert!((eval(&pieces[1].1, 1.5) - 0.125).abs() < 1e-12);
    }
}
