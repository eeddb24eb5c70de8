//! A small deterministic generator (a 64-bit LCG) for random arrangements: the random
//! box's particles and the engine's tests. The same seed gives the same numbers on every
//! machine. It depends on nothing, so that scenes and the engine's tests can share it
//! without one importing the other.

/// A 64-bit linear congruential generator (Knuth's MMIX constants).
pub struct Lcg(pub u64);

impl Lcg {
    /// The next number, uniform in [0, 1) on the 53 high bits.
    pub fn next_f64(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
}
