//! Wider vector instructions for the pair loops, chosen at run time.
//!
//! The build targets baseline x86-64 (SSE2: two f64 lanes, no blend instruction), since
//! the machines that run it are not known in advance. The loops over a particle's
//! candidates are written without branches so that the compiler vectorises them, but
//! with SSE2 the selects that replace the kernel's pieces and the support test cost more
//! than the branches they replace. Compiled for AVX2 (four lanes, blends) the same loops
//! are 2-2.5x faster per pair than the branching ones on this machine's CPU. [`wide`]
//! runs a closure compiled for AVX2 where the CPU has it, and as built elsewhere.
//!
//! Results do not depend on the path: the closures do the same IEEE operations in the
//! same order either way (Rust never contracts a * b + c into a fused multiply-add on
//! its own, and sums over pairs are taken in [`sum`]'s fixed order, not one the compiler
//! picks), so a run gives the same bits on any x86-64 CPU, as the tests check.
//!
//! The force pass dispatches its pair loop itself (`forces::pair_terms_avx2`): inside
//! `wide` the compiler left that loop scalar.

/// Whether this CPU has AVX2 (the check is a cached load after the first call).
#[inline(always)]
pub fn has_avx2() -> bool {
    #[cfg(target_arch = "x86_64")]
    return std::arch::is_x86_feature_detected!("avx2");
    #[cfg(not(target_arch = "x86_64"))]
    false
}

/// Runs `f`, compiled for AVX2 when this CPU has it. `f` should be a closure marked
/// `#[inline(always)]` whose callees are too, so that they are compiled into the AVX2
/// copy rather than called as built for the baseline.
#[inline(always)]
pub fn wide<R>(f: impl FnOnce() -> R) -> R {
    #[cfg(target_arch = "x86_64")]
    if has_avx2() {
        // SAFETY: the CPU supports AVX2, checked just above.
        return unsafe { with_avx2(f) };
    }
    f()
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn with_avx2<R>(f: impl FnOnce() -> R) -> R {
    f()
}

/// Partial sums a sum over pairs is split into.
pub const LANES: usize = 8;

/// The sum of `x` in a fixed order that vectorises: element k is added to partial sum
/// k mod 8, and the partial sums are combined pairwise. A sequential sum is one chain of
/// dependent additions, which the vectorised pair loops would wait on; this order is
/// the code's, not the compiler's, so it is the same on every path and thread count.
#[inline(always)]
pub fn sum(x: &[f64]) -> f64 {
    sum_of(x, |v| *v)
}

/// The sum of `part(t)` over `x`, in the order of [`sum`].
#[inline(always)]
pub fn sum_of<T>(x: &[T], part: impl Fn(&T) -> f64) -> f64 {
    let mut s = Sum::default();
    s.add_of(x, part);
    s.total()
}

/// A sum in [`sum`]'s order taken piece by piece: pieces whose lengths are multiples of
/// the lanes' number (8), and any last one, give the bits of [`sum`] over them joined.
#[derive(Debug, Clone, Copy, Default)]
pub struct Sum {
    lanes: [f64; LANES],
}

impl Sum {
    /// Adds `part(t)` over `x`, element k to partial sum k mod 8.
    #[inline(always)]
    pub fn add_of<T>(&mut self, x: &[T], part: impl Fn(&T) -> f64) {
        let chunks = x.chunks_exact(LANES);
        let rest = chunks.remainder();
        for chunk in chunks {
            for (lane, v) in self.lanes.iter_mut().zip(chunk) {
                *lane += part(v);
            }
        }
        for (lane, v) in self.lanes.iter_mut().zip(rest) {
            *lane += part(v);
        }
    }

    /// The partial sums combined pairwise.
    #[inline(always)]
    pub fn total(&self) -> f64 {
        let [a, b, c, d, e, f, g, h] = self.lanes;
        ((a + b) + (c + d)) + ((e + f) + (g + h))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sum_adds_in_lanes_and_is_exact_on_integers() {
        // Integers below 2^53 add exactly in any order: the lanes lose nothing.
        for n in [0, 1, 7, 8, 9, 76, 1000] {
            let x: Vec<f64> = (1..=n).map(|k| k as f64).collect();
            assert_eq!(sum(&x), (n * (n + 1) / 2) as f64, "{n}");
        }
        // The order is the lanes': 1e16 and -1e16 meet in lane 0 before the ones are
        // added, where a left-to-right sum loses the ones to rounding against 1e16.
        let x = [1e16, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, -1e16];
        assert_ne!(x.iter().sum::<f64>(), 7.0);
        assert_eq!(sum(&x), 7.0);
        assert_eq!(wide(|| sum(&x)).to_bits(), sum(&x).to_bits());
    }

    #[test]
    fn a_sum_by_pieces_of_whole_lanes_is_the_sum_of_them_joined() {
        // As above, 1e16 and -1e16 cancel in lane 0 before the ones are added.
        let mut x = vec![1.0; 24];
        (x[0], x[8]) = (1e16, -1e16);
        assert_eq!(sum(&x), 22.0);
        let mut s = Sum::default();
        s.add_of(&x[..8], |v| *v);
        s.add_of(&x[8..], |v| *v);
        assert_eq!(s.total().to_bits(), sum(&x).to_bits());
        // A piece that is not whole lanes moves the elements after it to other lanes.
        let mut s = Sum::default();
        s.add_of(&x[..3], |v| *v);
        s.add_of(&x[3..], |v| *v);
        assert_ne!(s.total().to_bits(), sum(&x).to_bits());
    }
}
