//! The simulated region in D dimensions: minimum-image separations and wrapping of
//! positions for periodic directions.

use super::state::Domain;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Space<const D: usize> {
    pub lo: [f64; D],
    pub size: [f64; D],
    pub periodic: [bool; D],
    /// The period along each direction, infinite where it is not periodic, so that the
    /// minimum image needs no test of the flag.
    period: [f64; D],
    half_period: [f64; D],
    /// The period where periodic and 0 elsewhere, and its inverse (0 elsewhere too), for
    /// `separation_rounded`.
    period_or_zero: [f64; D],
    inv_period: [f64; D],
}

impl<const D: usize> Space<D> {
    pub fn new(lo: [f64; D], size: [f64; D], periodic: [bool; D]) -> Self {
        let period = std::array::from_fn(|k| if periodic[k] { size[k] } else { f64::INFINITY });
        Space {
            lo,
            size,
            periodic,
            period,
            half_period: period.map(|p| 0.5 * p),
            period_or_zero: std::array::from_fn(|k| if periodic[k] { size[k] } else { 0.0 }),
            inv_period: std::array::from_fn(|k| if periodic[k] { 1.0 / size[k] } else { 0.0 }),
        }
    }

    pub fn from_domain(domain: &Domain) -> Self {
        let size = domain.size();
        Space::new(
            std::array::from_fn(|k| domain.lo[k]),
            std::array::from_fn(|k| size[k]),
            std::array::from_fn(|k| domain.periodic[k]),
        )
    }

    /// a - b, taking the nearest periodic image. Valid while interaction radii stay below
    /// half the box, which the neighbour search checks.
    #[inline(always)]
    pub fn separation(&self, a: &[f64; D], b: &[f64; D]) -> [f64; D] {
        std::array::from_fn(|k| self.wrap_delta(k, a[k] - b[k]))
    }

    /// `separation` as d - L rint(d / L) along each direction (L and 1/L being 0 where it
    /// is not periodic): no comparisons, so that a loop over candidates has no branch to
    /// mispredict. The same bits as `separation` wherever |d| is not within rounding of
    /// L/2, which is far beyond any pair's support: both give d for |d| < L/2 (the shift
    /// is +0, and d - (+0) is d, -0 included) and d -+ L beyond. For code compiled for
    /// AVX2 (inside `simd::wide`), where rint is one instruction; without SSE4.1 it is a
    /// library call.
    #[inline(always)]
    pub fn separation_rounded(&self, a: &[f64; D], b: &[f64; D]) -> [f64; D] {
        std::array::from_fn(|k| {
            let d = a[k] - b[k];
            // + 0.0 turns a shift of -0 into +0, so that d = -0 stays -0 as in `separation`.
            d - (self.period_or_zero[k] * (d * self.inv_period[k]).round_ties_even() + 0.0)
        })
    }

    /// Whether `x` lies at least `radius` from every periodic face. Then the plain
    /// difference from `x` to any point within `radius` of it is the minimum image, and
    /// to any other point it is at least as long as the minimum image, so also beyond
    /// `radius`: pair loops that count only pairs within `radius` may skip the wrap.
    #[inline(always)]
    pub fn inside_by(&self, x: &[f64; D], radius: f64) -> bool {
        (0..D).all(|k| {
            !self.periodic[k]
                || (x[k] - self.lo[k] >= radius && self.lo[k] + self.size[k] - x[k] >= radius)
        })
    }

    /// Maps a coordinate difference along `k` onto [-L/2, L/2] where `k` is periodic.
    /// Positions are kept inside the box, so |d| < L and one shift suffices; comparisons
    /// rather than `round`, which is a library call and dominated the neighbour walk.
    #[inline(always)]
    pub fn wrap_delta(&self, k: usize, d: f64) -> f64 {
        let (l, half) = (self.period[k], self.half_period[k]);
        if d > half {
            d - l
        } else if d < -half {
            d + l
        } else {
            d
        }
    }

    /// Puts a position back inside the box along periodic directions.
    #[inline(always)]
    pub fn wrap(&self, x: &mut [f64; D]) {
        for k in 0..D {
            if self.periodic[k] {
                let l = self.size[k];
                let mut s = x[k] - self.lo[k];
                s -= l * (s / l).floor();
                // floor can leave s == l through rounding; keep the half-open interval.
                if s >= l {
                    s -= l;
                }
                x[k] = self.lo[k] + s;
            }
        }
    }

    /// The smallest periodic length, bounding the interaction radius.
    pub fn min_periodic_length(&self) -> f64 {
        (0..D)
            .filter(|&k| self.periodic[k])
            .map(|k| self.size[k])
            .fold(f64::INFINITY, f64::min)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Lcg;

    /// The rounded minimum image gives `separation`'s bits for random pairs of points in
    /// a box periodic along x and z and not along y, across the faces and away from them
    /// (leaving out the pairs within rounding of half a period apart, where either image
    /// is the nearest).
    #[test]
    fn rounded_separation_matches_the_compared_one() {
        let space = Space::new([-0.5, 0.0, 1.0], [1.0, 0.3, 0.7], [true, false, true]);
        let mut rng = Lcg(5);
        let mut point = || -> [f64; 3] {
            std::array::from_fn(|k| space.lo[k] + space.size[k] * rng.next_f64())
        };
        let mut wrapped = 0;
        for n in 0..100_000 {
            let (mut a, mut b) = (point(), point());
            if n % 1000 == 0 {
                // Signed zeros, which a plain difference keeps as -0 along y.
                (a[1], b[1]) = (-0.0, 0.0);
            }
            let (want, got) = (space.separation(&a, &b), space.separation_rounded(&a, &b));
            for k in 0..3 {
                let half = 0.5 * space.size[k];
                if space.periodic[k] && ((a[k] - b[k]).abs() - half).abs() < 1e-12 {
                    continue;
                }
                wrapped += usize::from(want[k] != a[k] - b[k]);
                assert_eq!(
                    got[k].to_bits(),
                    want[k].to_bits(),
                    "{a:?} - {b:?} along {k}"
                );
            }
        }
        assert!(wrapped > 10_000, "only {wrapped} pairs were wrapped");
    }
}
