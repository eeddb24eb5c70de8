//! External forces: fields that act on each particle from outside the fluid, each with
//! its potential, so that the total energy including sum_a m_a Phi(x_a) is conserved.
//!
//! ```text
//! uniform:     a = g,                                  Phi = -g . x
//! point mass:  a = -GM r / (r^2 + eps^2)^(3/2),        Phi = -GM / sqrt(r^2 + eps^2)
//!              (Plummer softening, r = x - x_M)
//! ```
//!
//! A per-particle pass apart from the pair loops: a run without a field has no pass at
//! all (`Params::external` is `None`), and the pair loops are the same for both.

use super::vec;
pub use crate::spec::PointMass;

/// The external field of a run, the sum of its parts.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Field {
    pub uniform: [f64; 3],
    pub point_mass: Option<PointMass>,
}

impl Field {
    /// The acceleration at `x` (3 components, zero beyond the run's dimensions).
    #[inline]
    pub fn acceleration(&self, x: &[f64; 3]) -> [f64; 3] {
        let mut a = self.uniform;
        if let Some(p) = &self.point_mass {
            let r = vec::sub(x, &p.position);
            let s2 = vec::norm2(&r) + p.softening * p.softening;
            let w = -p.gm / (s2 * s2.sqrt());
            for k in 0..3 {
                a[k] += w * r[k];
            }
        }
        a
    }

    /// The potential Phi(x) whose gradient is minus [`Field::acceleration`].
    #[inline]
    pub fn potential(&self, x: &[f64; 3]) -> f64 {
        let mut phi = -vec::dot(&self.uniform, x);
        if let Some(p) = &self.point_mass {
            let r = vec::sub(x, &p.position);
            phi -= p.gm / (vec::norm2(&r) + p.softening * p.softening).sqrt();
        }
        phi
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The acceleration is minus the potential's gradient (central differences).
    #[test]
    fn the_acceleration_is_the_gradient_of_the_potential() {
        let f = Field {
            uniform: [0.1, -0.5, 0.2],
            point_mass: Some(PointMass {
                position: [0.3, -0.2, 0.1],
                gm: 2.0,
                softening: 0.05,
            }),
        };
        let x = [0.7, 0.4, -0.3];
        let a = f.acceleration(&x);
        let eps = 1e-6;
        for k in 0..3 {
            let (mut xp, mut xm) = (x, x);
            xp[k] += eps;
            xm[k] -= eps;
            let grad = (f.potential(&xp) - f.potential(&xm)) / (2.0 * eps);
            assert!(
                (a[k] + grad).abs() < 1e-8,
                "axis {k}: {} vs {}",
                a[k],
                -grad
            );
        }
    }
}
