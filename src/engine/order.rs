//! The particles' order in memory: along a Morton (Z-order) curve, so that particles
//! close in space are close in memory.
//!
//! Why: the pair loops read each neighbour's fields by index. Where neighbours lie far
//! apart in memory every read is a cache miss; along the curve a leaf's candidates are a
//! few contiguous runs. Scenes build lattices row by row, which is nearly as good, but
//! particles arriving in any other order (a shuffled set: 3D Sod res 64 ran 2x slower)
//! and flows that mix them lose it. The engine sorts at the start and every
//! [`REORDER_EVERY`] steps after (`Params::sort_every`).
//!
//! The order depends only on the positions and the current order (ties break on the
//! index), so a run and its restart from any snapshot sort at the same steps into the
//! same order.

use rayon::prelude::*;

/// Steps between sorts: particles move a fraction of h a step, so the order decays over
/// tens of steps, and a sort is cheap against a step. The loop benchmark, 1 thread, 3D
/// Sod res 32: 3.2 ms to sort a hydro state's 14 fields from the reversed order, 60 ms
/// for one step's lists in the same run; the engine moves ~25 fields, so well under 0.1%
/// of a run at this cadence.
pub const REORDER_EVERY: u64 = 32;

/// Bits of the key per coordinate: 63 bits in all in 3D, 64 in 2D (and 1D).
const fn bits(d: usize) -> u32 {
    if d == 3 {
        21
    } else {
        32
    }
}

/// A permutation of the particles, `new[j] = old[order[j]]`, applied in place to each
/// field by following its cycles (no copy of a field is made).
#[derive(Debug, Clone, Default)]
pub struct Permutation {
    order: Vec<u32>,
    keys: Vec<u64>,
    /// The first index of each cycle of length > 1.
    cycles: Vec<u32>,
    seen: Vec<bool>,
}

impl Permutation {
    /// The order of the particles at `x` along the Morton curve through their bounding
    /// box.
    pub fn morton<const D: usize>(&mut self, x: &[[f64; D]]) {
        let n = x.len();
        let mut lo = [f64::INFINITY; D];
        let mut hi = [f64::NEG_INFINITY; D];
        for p in x {
            for k in 0..D {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
        let cells = (1u64 << bits(D)) as f64;
        // Scaled so that the largest coordinate maps to the last cell, not past it.
        let scale: [f64; D] = std::array::from_fn(|k| {
            let w = hi[k] - lo[k];
            if w > 0.0 {
                (cells - 1.0) / w
            } else {
                0.0
            }
        });
        self.keys.clear();
        self.keys.par_extend(x.par_iter().map(|p| {
            let cell: [u64; D] = std::array::from_fn(|k| ((p[k] - lo[k]) * scale[k]) as u64);
            interleave(&cell)
        }));
        self.order.clear();
        self.order.extend(0..n as u32);
        let keys = &self.keys;
        self.order
            .par_sort_unstable_by_key(|&i| (keys[i as usize], i));
        self.find_cycles();
    }

    /// The permutation `new[j] = old[order[j]]` (tests and the loop benchmark shuffle
    /// states with it). `order` must be a permutation of 0..n.
    pub fn from_order(order: Vec<u32>) -> Self {
        let mut p = Permutation {
            order,
            ..Default::default()
        };
        p.find_cycles();
        p
    }

    fn find_cycles(&mut self) {
        self.seen.clear();
        self.seen.resize(self.order.len(), false);
        self.cycles.clear();
        for s in 0..self.order.len() {
            if self.seen[s] {
                continue;
            }
            let mut j = s;
            while !self.seen[j] {
                self.seen[j] = true;
                j = self.order[j] as usize;
            }
            if self.order[s] as usize != s {
                self.cycles.push(s as u32);
            }
        }
    }

    /// Reorders one field: afterwards `v[j]` holds what `v[order[j]]` held.
    pub fn apply<T>(&self, v: &mut [T]) {
        if v.is_empty() {
            return;
        }
        for &s in &self.cycles {
            let s = s as usize;
            let mut j = s;
            loop {
                let k = self.order[j] as usize;
                if k == s {
                    break;
                }
                v.swap(j, k);
                j = k;
            }
        }
    }

    /// Whether the permutation leaves every particle where it was.
    pub fn is_identity(&self) -> bool {
        self.cycles.is_empty()
    }
}

/// The Morton key of a cell: bit b of coordinate k goes to bit D b + k.
fn interleave<const D: usize>(cell: &[u64; D]) -> u64 {
    match D {
        1 => cell[0],
        2 => spread2(cell[0]) | (spread2(cell[1]) << 1),
        _ => spread3(cell[0]) | (spread3(cell[1]) << 1) | (spread3(cell[2]) << 2),
    }
}

/// The low 32 bits of `v` moved to the even bits.
fn spread2(v: u64) -> u64 {
    let mut v = v & 0xffff_ffff;
    v = (v | (v << 16)) & 0x0000_ffff_0000_ffff;
    v = (v | (v << 8)) & 0x00ff_00ff_00ff_00ff;
    v = (v | (v << 4)) & 0x0f0f_0f0f_0f0f_0f0f;
    v = (v | (v << 2)) & 0x3333_3333_3333_3333;
    (v | (v << 1)) & 0x5555_5555_5555_5555
}

/// The low 21 bits of `v` moved to every third bit.
fn spread3(v: u64) -> u64 {
    let mut v = v & 0x1f_ffff;
    v = (v | (v << 32)) & 0x001f_0000_0000_ffff;
    v = (v | (v << 16)) & 0x001f_0000_ff00_00ff;
    v = (v | (v << 8)) & 0x100f_00f0_0f00_f00f;
    v = (v | (v << 4)) & 0x10c3_0c30_c30c_30c3;
    (v | (v << 2)) & 0x1249_2492_4924_9249
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The bit-by-bit definition the magic masks must agree with.
    fn interleave_slowly(cell: &[u64], bits: u32) -> u64 {
        let d = cell.len() as u32;
        let mut key = 0;
        for b in 0..bits {
            for (k, &c) in cell.iter().enumerate() {
                key |= ((c >> b) & 1) << (d * b + k as u32);
            }
        }
        key
    }

    #[test]
    fn keys_interleave_the_coordinates_bits() {
        let mut rng = crate::rng::Lcg(3);
        for _ in 0..1000 {
            let mut cell = || (rng.next_f64() * (1u64 << 21) as f64) as u64;
            let c3 = [cell(), cell(), cell()];
            assert_eq!(interleave(&c3), interleave_slowly(&c3, 21));
            let c2 = [cell() << 11, cell() << 11];
            assert_eq!(interleave(&c2), interleave_slowly(&c2, 32));
        }
        // The corner of the box is the curve's end.
        let top = (1u64 << 21) - 1;
        assert_eq!(interleave(&[top; 3]), (1u64 << 63) - 1);
    }

    #[test]
    fn morton_order_visits_quadrants_in_z_order_and_permutes_in_place() {
        // A 4 x 4 lattice listed row by row: the curve takes the 2 x 2 quadrants one
        // after another, (0,0) (1,0) (0,1) (1,1) within each.
        let x: Vec<[f64; 2]> = (0..16).map(|i| [(i % 4) as f64, (i / 4) as f64]).collect();
        let mut p = Permutation::default();
        p.morton(&x);
        let want = [0, 1, 4, 5, 2, 3, 6, 7, 8, 9, 12, 13, 10, 11, 14, 15];
        assert_eq!(p.order, want);
        let mut ids: Vec<u32> = (0..16).collect();
        p.apply(&mut ids);
        assert_eq!(ids, want);
        let mut pos = x.clone();
        p.apply(&mut pos);
        for (j, &i) in want.iter().enumerate() {
            assert_eq!(pos[j], x[i as usize]);
        }
        // Sorted input is left alone; an empty field is allowed.
        p.morton(&pos);
        assert!(p.is_identity());
        p.apply::<f64>(&mut []);
    }

    #[test]
    fn a_shuffled_set_sorts_to_the_same_order_in_3d() {
        let mut rng = crate::rng::Lcg(5);
        let x: Vec<[f64; 3]> = (0..3000)
            .map(|_| std::array::from_fn(|_| rng.next_f64()))
            .collect();
        let mut p = Permutation::default();
        p.morton(&x);
        let mut sorted = x.clone();
        p.apply(&mut sorted);
        // Reversing the input changes the permutation, not the order it produces.
        let mut reversed = x.clone();
        reversed.reverse();
        p.morton(&reversed);
        p.apply(&mut reversed);
        assert_eq!(reversed, sorted);
        // Keys along the result never decrease.
        p.morton(&sorted);
        assert!(p.is_identity());
    }
}
