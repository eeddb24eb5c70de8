//! Neighbour search: a k-d tree over particle positions, with each node's largest
//! smoothing length so that one walk finds every pair closer than max(R h_a, R h_b).
//!
//! The tree is built into reused buffers (no allocation once warm) and refitted to the
//! moved particles between builds (`Tree::refit`). Walks visit nodes in a fixed order,
//! so each particle's neighbour list, and with it every sum over neighbours, has the
//! same order on any number of threads. Handles periodic
//! directions by the minimum image and is O(N log N) to build, O(N_neigh) a query, however
//! much h varies across the run (Sedov: 100x).

use rayon::prelude::*;

use super::pool::{column, Pool};
use super::simd;
use super::space::Space;

mod reuse;
pub use reuse::{Reuse, GROWTH};

/// Leaves hold at most this many particles (at least half as many): small enough to prune
/// well, large enough that the walk and the copies of candidates, once per leaf, stay
/// small against the filter, once per particle. 16 since the filter's kept list is built
/// four lanes wide (`compact_avx2`): the list build was 1.28x faster than with 8, and 32
/// no faster than 16 (BENCHMARKS.md, "The filter's kept list on AVX2").
const LEAF_SIZE: usize = 16;

#[derive(Debug, Clone, Copy)]
struct Node<const D: usize> {
    lo: [f64; D],
    hi: [f64; D],
    /// Largest h of the particles below this node.
    hmax: f64,
    start: u32,
    end: u32,
    /// Index of the first child; the second follows its subtree. 0 for a leaf.
    left: u32,
    right: u32,
}

#[derive(Debug, Clone, Default)]
pub struct Tree<const D: usize> {
    order: Vec<u32>,
    nodes: Vec<Node<D>>,
}

impl<const D: usize> Tree<D> {
    /// Builds the tree over `x`, with node h bounds from `h`. Subtrees are built in
    /// parallel: a subtree's place in the node array depends only on how many particles
    /// it holds, so each half of a split writes its own part of the array, and the tree
    /// is the same on any number of threads.
    pub fn build(&mut self, x: &[[f64; D]], h: &[f64]) {
        self.order.clear();
        self.order.extend(0..x.len() as u32);
        self.nodes.clear();
        if !x.is_empty() {
            let empty = Node {
                lo: [0.0; D],
                hi: [0.0; D],
                hmax: 0.0,
                start: 0,
                end: 0,
                left: 0,
                right: 0,
            };
            self.nodes.resize(node_count(x.len()), empty);
            split(x, &mut self.nodes, 0, &mut self.order, 0);
            self.refit_h(h);
        }
    }

    /// Updates each node's largest h after h changed (positions unchanged).
    pub fn refit_h(&mut self, h: &[f64]) {
        let order = &self.order;
        self.nodes
            .par_iter_mut()
            .filter(|node| node.left == 0)
            .for_each(|leaf| leaf.hmax = leaf_hmax(order, leaf, h));
        self.merge_inner(|parent, l, r| parent.hmax = l.hmax.max(r.hmax));
    }

    /// Sets each inner node from its two children with `merge(node, left, right)`, once
    /// the leaves are set. The leaves hold every particle and are set in parallel; the
    /// inner nodes, one per 8-16 particles, in one sweep: children come after their
    /// parent, so a reverse sweep sees them first.
    fn merge_inner(&mut self, merge: impl Fn(&mut Node<D>, &Node<D>, &Node<D>)) {
        for n in (0..self.nodes.len()).rev() {
            let mut node = self.nodes[n];
            if node.left != 0 {
                let (l, r) = (node.left as usize, node.right as usize);
                merge(&mut node, &self.nodes[l], &self.nodes[r]);
                self.nodes[n] = node;
            }
        }
    }

    /// Fits every node's box and largest h to moved particles, keeping which particles
    /// each leaf holds: O(N) with no partition, where `build` sorts. The walks stay exact
    /// (a box bounds its particles, however they moved), only less tight as particles
    /// drift from the leaves they were split into.
    ///
    /// Returns false, with the tree left for `build`, if the tree holds another number of
    /// particles or some leaf has come to span half a periodic length (a particle wrapped
    /// across a face): its box would then reach across the whole domain, and so would
    /// every box above it.
    pub fn refit(&mut self, space: &Space<D>, x: &[[f64; D]], h: &[f64]) -> bool {
        if x.is_empty() || self.order.len() != x.len() {
            return false;
        }
        let order = &self.order;
        let wide = self
            .nodes
            .par_iter_mut()
            .filter(|node| node.left == 0)
            .any(|leaf| {
                (leaf.lo, leaf.hi) = bounds(x, &order[leaf.start as usize..leaf.end as usize]);
                leaf.hmax = leaf_hmax(order, leaf, h);
                (0..D).any(|k| space.periodic[k] && leaf.hi[k] - leaf.lo[k] >= 0.5 * space.size[k])
            });
        if wide {
            return false;
        }
        self.merge_inner(|parent, l, r| {
            parent.lo = std::array::from_fn(|k| l.lo[k].min(r.lo[k]));
            parent.hi = std::array::from_fn(|k| l.hi[k].max(r.hi[k]));
            parent.hmax = l.hmax.max(r.hmax);
        });
        true
    }

    /// The leaves, in node order (which is the order of their slots).
    fn leaves(&self) -> impl Iterator<Item = &Node<D>> {
        self.nodes.iter().filter(|node| node.left == 0)
    }

    /// The leaves' indices in the node array, in the order of `leaves`.
    fn leaf_indices(&self) -> impl Iterator<Item = u32> + '_ {
        let leaves = self.nodes.iter().enumerate();
        leaves
            .filter(|(_, node)| node.left == 0)
            .map(|(n, _)| n as u32)
    }

    /// Largest h in the tree.
    pub fn hmax(&self) -> f64 {
        self.nodes.first().map_or(0.0, |n| n.hmax)
    }

    /// Appends to `out` every particle j with |x - x_j| < max(radius, support h_j),
    /// `support` being the kernel radius in units of h. With `support = 0` this is a
    /// plain gather search within `radius`.
    #[allow(clippy::too_many_arguments)]
    pub fn find(
        &self,
        space: &Space<D>,
        xi: &[f64; D],
        radius: f64,
        support: f64,
        x: &[[f64; D]],
        h: &[f64],
        out: &mut Vec<u32>,
    ) {
        if self.nodes.is_empty() {
            return;
        }
        let mut stack = [0u32; 64];
        let mut top = 1;
        while top > 0 {
            top -= 1;
            let node = &self.nodes[stack[top] as usize];
            let reach = radius.max(support * node.hmax);
            if box_distance2(space, xi, node) >= reach * reach {
                continue;
            }
            if node.left == 0 {
                for &j in &self.order[node.start as usize..node.end as usize] {
                    let j_us = j as usize;
                    let r2 = super::vec::norm2(&space.separation(xi, &x[j_us]));
                    let rj = radius.max(support * h[j_us]);
                    if r2 < rj * rj {
                        out.push(j);
                    }
                }
            } else {
                // Right pushed first so the left subtree is walked first: a fixed order.
                stack[top] = node.right;
                stack[top + 1] = node.left;
                top += 2;
            }
        }
    }
}

/// What a list build searches: a tree and the particles it was built or refitted over,
/// with their h.
#[derive(Debug, Clone, Copy)]
pub struct Search<'a, const D: usize> {
    pub tree: &'a Tree<D>,
    pub space: &'a Space<D>,
    pub x: &'a [[f64; D]],
    pub h: &'a [f64],
}

impl<'a, const D: usize> Search<'a, D> {
    pub fn new(tree: &'a Tree<D>, space: &'a Space<D>, x: &'a [[f64; D]], h: &'a [f64]) -> Self {
        Search { tree, space, x, h }
    }
}

/// Candidate neighbours of every particle, found with one tree walk per leaf (not per
/// particle) and read by the density and force passes of a step; with global steps a
/// leaf's lists may be kept for later steps (`Reuse`). Lists and the builds' scratch
/// are kept in reused buffers: once they have grown to the run, a build allocates
/// nothing.
///
/// The tree must have been built or refitted with the same `h`: its node h bounds prune
/// the walk and bound the reach of the periodic-image shortcut.
#[derive(Debug, Clone, Default)]
pub struct Lists<const D: usize> {
    /// Particle -> its slot in the tree's order.
    slot_of: Vec<u32>,
    /// Candidate lists by slot, so that a leaf's lists are one contiguous slice.
    lists: Vec<Vec<u32>>,
    /// The leaves (their indices in the tree's nodes) that a build walks.
    walked: Vec<u32>,
    scratch: Pool<Scratch<D>>,
}

impl<const D: usize> Lists<D> {
    /// The candidates of particle `i` (itself excluded).
    #[inline(always)]
    pub fn of(&self, i: usize) -> &[u32] {
        &self.lists[self.slot_of[i] as usize]
    }

    /// For each particle a, every b != a with |x_a - x_b| < reach max(h_a, h_b).
    pub fn build(&mut self, search: Search<D>, reach: f64) {
        self.build_active(search, reach, |_| true);
    }

    /// As `build`, for the particles a with `active(a)` only (block timesteps): leaves
    /// without an active particle are not walked, the others from the box and largest h
    /// of their active particles, and inactive particles' lists are left empty.
    pub fn build_active(
        &mut self,
        search: Search<D>,
        reach: f64,
        active: impl Fn(usize) -> bool + Sync,
    ) {
        self.build_where(search, reach, |_| true, active);
    }

    /// As `build`, for the leaves whose `stale` flag is set (by their order in the tree,
    /// as `Reuse::stale`), the others' lists kept as they are. The tree must have been
    /// refitted, not built, since those lists were made: they are stored by slot.
    pub fn build_stale(&mut self, search: Search<D>, reach: f64, stale: &[bool]) {
        self.build_where(search, reach, |leaf| stale[leaf], |_| true);
    }

    /// The lists of the particles a with `active(a)` in the leaves with `walk(leaf)`; in
    /// those leaves the other particles' lists are emptied, and other leaves are left
    /// alone.
    fn build_where(
        &mut self,
        search: Search<D>,
        reach: f64,
        walk: impl Fn(usize) -> bool + Sync,
        active: impl Fn(usize) -> bool + Sync,
    ) {
        let (tree, n) = (search.tree, search.x.len());
        self.slot_of.resize(n, 0);
        for (slot, &i) in tree.order.iter().enumerate() {
            self.slot_of[i as usize] = slot as u32;
        }
        self.lists.resize_with(n, Vec::new);
        self.walked.clear();
        for (l, node) in tree.leaf_indices().enumerate() {
            if walk(l) {
                self.walked.push(node);
            }
        }
        let pool = &self.scratch;
        let job = |walked: &[u32], lists: &mut [Vec<u32>], first: usize| {
            let mut scratch = pool.lend();
            for &node in walked {
                let leaf = &tree.nodes[node as usize];
                let (start, end) = (leaf.start as usize - first, leaf.end as usize - first);
                list_leaf(
                    &mut scratch,
                    search,
                    reach,
                    leaf,
                    &mut lists[start..end],
                    &active,
                );
            }
        };
        split_leaves(&tree.nodes, &self.walked, &mut self.lists, 0, &job);
    }
}

/// Leaves per job of a list build: a few hundred particles.
const LEAVES_PER_JOB: usize = 16;

/// Runs `job(leaves, their lists, slot of the first list)` over the `walked` leaves
/// (indices in `nodes`, in slot order) in parallel: halves split at the first slot of a
/// leaf, so that each job holds the lists of its own leaves alone.
fn split_leaves<const D: usize>(
    nodes: &[Node<D>],
    walked: &[u32],
    lists: &mut [Vec<u32>],
    first: usize,
    job: &(impl Fn(&[u32], &mut [Vec<u32>], usize) + Sync),
) {
    if walked.len() <= LEAVES_PER_JOB {
        return job(walked, lists, first);
    }
    let (left, right) = walked.split_at(walked.len() / 2);
    let middle = nodes[right[0] as usize].start as usize;
    let (low, high) = lists.split_at_mut(middle - first);
    rayon::join(
        || split_leaves(nodes, left, low, first, job),
        || split_leaves(nodes, right, high, middle, job),
    );
}

/// The lists of one leaf's particles with `active(a)`, the others' emptied.
fn list_leaf<const D: usize>(
    scratch: &mut Scratch<D>,
    search: Search<D>,
    reach: f64,
    leaf: &Node<D>,
    lists: &mut [Vec<u32>],
    active: &impl Fn(usize) -> bool,
) {
    let Search { tree, space, x, h } = search;
    let slots = &tree.order[leaf.start as usize..leaf.end as usize];
    let listed = slots.iter().filter(|&&a| active(a as usize));
    match listed.clone().count() {
        0 => {
            lists.iter_mut().for_each(Vec::clear);
            return;
        }
        // Only some particles of the leaf need lists (block steps): the
        // candidates are those near their box and h, not the whole leaf's.
        some if some < slots.len() => {
            let (lo, hi) = bounds(x, listed.clone());
            let hmax = listed.fold(0.0, |m: f64, &a| m.max(h[a as usize]));
            let part = Node {
                lo,
                hi,
                hmax,
                ..*leaf
            };
            scratch.gather(tree, space, &part, reach, x, h);
        }
        _ => scratch.gather(tree, space, leaf, reach, x, h),
    }
    // The filter's distance loops, four lanes wide where the CPU allows.
    simd::wide(
        #[inline(always)]
        || {
            for (list, &a) in lists.iter_mut().zip(slots) {
                list.clear();
                if active(a as usize) {
                    let (xa, ha) = (&x[a as usize], h[a as usize]);
                    scratch.keep(list, a, xa, ha, reach, space);
                }
            }
        },
    );
}

/// A job's working space for the lists of a leaf (lent from the lists' pool): the leaf's
/// candidates, gathered once so that the filter of each of its particles reads
/// contiguous memory, with coordinates by component (structure of arrays) so that the
/// distance loops vectorise.
#[derive(Debug)]
pub struct Scratch<const D: usize> {
    cand: Vec<u32>,
    /// Coordinates of each candidate's periodic image nearest to the leaf (its own
    /// position when `exact_wrap`), one vector per component.
    cx: [Vec<f64>; D],
    ch: Vec<f64>,
    /// Squared separations from the particle being filtered.
    r2: Vec<f64>,
    /// The filter's output before it is copied to the list (so that a list's capacity
    /// follows what it keeps, not the candidates).
    kept: Vec<u32>,
    /// The leaf's half-width plus the largest reach is too wide against the period for
    /// one image per candidate to serve all its particles: separations take the minimum
    /// image pair by pair.
    exact_wrap: bool,
}

impl<const D: usize> Default for Scratch<D> {
    fn default() -> Self {
        Scratch {
            cand: column(),
            cx: std::array::from_fn(|_| column()),
            ch: column(),
            r2: column(),
            kept: column(),
            exact_wrap: false,
        }
    }
}

impl<const D: usize> Scratch<D> {
    /// The candidates of `leaf` with their images' coordinates and h.
    fn gather(
        &mut self,
        tree: &Tree<D>,
        space: &Space<D>,
        leaf: &Node<D>,
        reach: f64,
        x: &[[f64; D]],
        h: &[f64],
    ) {
        self.cand.clear();
        let hmax = tree.leaf_candidates(space, leaf, reach, &mut self.cand);
        // The largest reach of a pair of this leaf, from the h found near it rather than
        // the run's largest h, so that a wide h range (Sedov) does not force the exact
        // wrap on every leaf.
        let image = ImageShift::new(space, leaf, reach * hmax);
        self.exact_wrap = image.is_none();
        for (k, cx) in self.cx.iter_mut().enumerate() {
            cx.clear();
            let coordinate = |&b: &u32| x[b as usize][k];
            match image.as_ref().filter(|s| s.wraps(k)) {
                Some(s) => cx.extend(self.cand.iter().map(|b| s.nearest(k, coordinate(b)))),
                None => cx.extend(self.cand.iter().map(coordinate)),
            }
        }
        self.ch.clear();
        self.ch.extend(self.cand.iter().map(|&b| h[b as usize]));
        self.r2.resize(self.cand.len(), 0.0);
        self.kept.resize(self.cand.len(), 0);
    }

    /// Appends to `list` every candidate b != a with |x_a - x_b| < reach max(h_a, h_b),
    /// in candidate order.
    #[inline(always)]
    fn keep(
        &mut self,
        list: &mut Vec<u32>,
        a: u32,
        xa: &[f64; D],
        ha: f64,
        reach: f64,
        space: &Space<D>,
    ) {
        for (k, cx) in self.cx.iter().enumerate() {
            let xk = xa[k];
            let (r2, first) = (&mut self.r2[..], k == 0);
            if self.exact_wrap {
                add_squares(r2, cx, first, |xb| space.wrap_delta(k, xk - xb));
            } else {
                add_squares(r2, cx, first, |xb| xk - xb);
            }
        }
        let filter = Filter {
            cand: &self.cand,
            ch: &self.ch,
            r2: &self.r2,
            a,
            ha,
            reach,
        };
        let n = compact(filter, &mut self.kept);
        // A list that must grow takes half as much again as it needs: neighbour counts
        // drift as waves cross the particles, and a list is one particle's for a run
        // (between sorts), so its first growth should be its last.
        if list.capacity() < n {
            list.reserve_exact(n + n / 2);
        }
        list.extend_from_slice(&self.kept[..n]);
    }
}

/// Adds the squared separations along one direction, `d(x_b)`, to `r2`; the first
/// direction sets them instead, which is the same bits as adding them to zeros (0 + d^2
/// is d^2, never -0) without a pass that writes the zeros. One loop per case, so that
/// neither tests `first` per candidate.
#[inline(always)]
fn add_squares(r2: &mut [f64], cx: &[f64], first: bool, d: impl Fn(f64) -> f64) {
    let pairs = r2.iter_mut().zip(cx);
    let square = |xb: f64| {
        let dk = d(xb);
        dk * dk
    };
    if first {
        pairs.for_each(|(r2, &xb)| *r2 = square(xb));
    } else {
        pairs.for_each(|(r2, &xb)| *r2 += square(xb));
    }
}

/// What the filter tests for one particle a: the leaf's candidates, their h and their
/// squared separations from a, a's h and the lists' reach.
#[derive(Clone, Copy)]
struct Filter<'s> {
    cand: &'s [u32],
    ch: &'s [f64],
    r2: &'s [f64],
    a: u32,
    ha: f64,
    reach: f64,
}

/// Writes to the front of `kept` every `cand[i]` with r2[i] < (reach max(h_a, ch[i]))^2
/// and cand[i] != a, in candidate order, and returns how many; `kept` is as long as
/// `cand`. Four candidates a step on AVX2, where the CPU has it (`compact_avx2`), the
/// same list either way.
#[inline(always)]
fn compact(t: Filter, kept: &mut [u32]) -> usize {
    #[cfg(target_arch = "x86_64")]
    if simd::has_avx2() {
        // SAFETY: the CPU supports AVX2, checked just above.
        return unsafe { compact_avx2(t, kept) };
    }
    compact_from(t, 0, 0, kept)
}

/// `compact` one candidate at a time, from candidate `start` with `n` already kept.
///
/// Branch-free: every candidate is written, and the length advances only past the kept
/// ones (a kept/dropped branch per candidate would be mispredicted about a third of the
/// time).
#[inline(always)]
fn compact_from(t: Filter, start: usize, mut n: usize, kept: &mut [u32]) -> usize {
    let (a, ha, reach) = (t.a, t.ha, t.reach);
    let tested = t.cand[start..]
        .iter()
        .zip(&t.ch[start..])
        .zip(&t.r2[start..]);
    for ((&b, &hb), &r2) in tested {
        // max(h_a, h_b) without f64::max's NaN handling, which h (finite, checked every
        // step) never needs.
        let rr = reach * if hb > ha { hb } else { ha };
        kept[n] = b;
        n += usize::from(r2 < rr * rr && b != a);
    }
    n
}

/// Shuffles (for `_mm_shuffle_epi8`) that move the 32-bit lanes whose bit is set in the
/// index to the front, in order; the lanes after them are don't-cares.
#[cfg(target_arch = "x86_64")]
const COMPRESS_LANES: [[u8; 16]; 16] = {
    let mut table = [[0x80u8; 16]; 16];
    let mut mask = 0;
    while mask < 16 {
        let mut out = 0;
        let mut lane = 0;
        while lane < 4 {
            if mask & (1 << lane) != 0 {
                let mut byte = 0;
                while byte < 4 {
                    table[mask][4 * out + byte] = (4 * lane + byte) as u8;
                    byte += 1;
                }
                out += 1;
            }
            lane += 1;
        }
        mask += 1;
    }
    table
};

/// `compact` four candidates a step: the reach test as four-lane compares, and the kept
/// indices moved to the front of a vector by a table of shuffles, which is stored at the
/// list's end (the lanes past the kept ones are overwritten by the next store). The
/// compiler cannot vectorise the one-at-a-time loop, whose store address depends on the
/// count before it. The same operations as `compact_from`: `_mm256_max_pd(hb, ha)` is
/// `if hb > ha { hb } else { ha }` lane by lane, and an ordered `<` is false for NaN.
///
/// # Safety
/// The CPU must support AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn compact_avx2(t: Filter, kept: &mut [u32]) -> usize {
    use std::arch::x86_64::*;
    let (cand, ch, r2) = (t.cand, t.ch, t.r2);
    let len = cand.len();
    assert!(ch.len() == len && r2.len() == len && kept.len() >= len);
    let (ha4, reach4) = (_mm256_set1_pd(t.ha), _mm256_set1_pd(t.reach));
    let a4 = _mm_set1_epi32(t.a as i32);
    let mut n = 0;
    let mut i = 0;
    while i + 4 <= len {
        // SAFETY: i + 4 <= len bounds the loads; n <= i, so the store at n..n + 4 stays
        // inside `kept`, which is at least len long.
        unsafe {
            let hb = _mm256_loadu_pd(ch.as_ptr().add(i));
            let rr = _mm256_mul_pd(reach4, _mm256_max_pd(hb, ha4));
            let near = _mm256_cmp_pd::<_CMP_LT_OQ>(
                _mm256_loadu_pd(r2.as_ptr().add(i)),
                _mm256_mul_pd(rr, rr),
            );
            let b = _mm_loadu_si128(cand.as_ptr().add(i).cast());
            let itself = _mm_castsi128_ps(_mm_cmpeq_epi32(b, a4));
            let mask = (_mm256_movemask_pd(near) & !_mm_movemask_ps(itself)) as usize;
            let moved = _mm_shuffle_epi8(b, _mm_loadu_si128(COMPRESS_LANES[mask].as_ptr().cast()));
            _mm_storeu_si128(kept.as_mut_ptr().add(n).cast(), moved);
            n += mask.count_ones() as usize;
        }
        i += 4;
    }
    compact_from(t, i, n, kept)
}

/// The periodic image of each candidate of a leaf that lies nearest to the leaf's centre.
///
/// Why: that image serves every particle a of the leaf and every b within reach of it if
/// the leaf's half-width plus the largest reach stays below half the period: then a and
/// the centre see the same image of b, and a pair seen through another image is more
/// than half a period apart and fails the reach test both ways. The filter then needs no
/// minimum-image comparisons per pair, the larger part of its cost. The 1 % margin dwarfs
/// any rounding.
///
/// x_a - (x_b + L) can differ from the minimum image (x_a - x_b) + L by rounding (half an
/// ulp of L), so a pair within that of the lists' edge, reach max(h_a, h_b) = 1.1 R h,
/// may be kept or dropped differently from an exact test. No pass reads such a pair: the
/// density and force passes cut at R h with their own exact separations, and an h that
/// grows by the 10 % margin triggers a fresh search.
///
/// Along a direction where the leaf's box grown by the largest reach (and 1 %) stays
/// inside the domain, no particle is within reach through a periodic wrap: a b within reach
/// lies in the grown box, nearer the centre than half a period, where `nearest` returns
/// x_b itself, and one that is not stays out of reach either way. Those directions take
/// x_b as it is, the same bits without the comparisons.
struct ImageShift<const D: usize> {
    centre: [f64; D],
    /// The period along directions where some candidate may need an image, 0 along the
    /// others.
    period: [f64; D],
}

impl<const D: usize> ImageShift<D> {
    /// None if the leaf or the reach is too wide against the period.
    fn new(space: &Space<D>, leaf: &Node<D>, reach_max: f64) -> Option<Self> {
        let fits = (0..D).all(|k| {
            !space.periodic[k]
                || 0.5 * (leaf.hi[k] - leaf.lo[k]) + reach_max < 0.99 * 0.5 * space.size[k]
        });
        let grown = 1.01 * reach_max;
        let inside = |k: usize| {
            leaf.lo[k] - grown > space.lo[k] && leaf.hi[k] + grown < space.lo[k] + space.size[k]
        };
        fits.then(|| ImageShift {
            centre: std::array::from_fn(|k| 0.5 * (leaf.lo[k] + leaf.hi[k])),
            period: std::array::from_fn(|k| {
                if space.periodic[k] && !inside(k) {
                    space.size[k]
                } else {
                    0.0
                }
            }),
        })
    }

    /// Whether some candidate may need an image along `k`.
    fn wraps(&self, k: usize) -> bool {
        self.period[k] != 0.0
    }

    /// The image of coordinate `xb` along `k` nearest to the centre.
    #[inline(always)]
    fn nearest(&self, k: usize, xb: f64) -> f64 {
        let (l, e) = (self.period[k], self.centre[k] - xb);
        // Along a direction that is not periodic l = 0 and either branch returns xb.
        if e > 0.5 * l {
            xb + l
        } else if e < -0.5 * l {
            xb - l
        } else {
            xb
        }
    }
}

impl<const D: usize> Tree<D> {
    /// Every particle of the leaves that may hold some b within reach max(h_a, h_b) of
    /// some particle a of `leaf`, in the walk's fixed order. Whole leaves: a test per
    /// candidate against the leaf's box costs more than the vectorised filter that then
    /// rejects the extra candidates.
    ///
    /// Returns the largest h of the leaf and its candidates, which bounds every pair's
    /// reach.
    fn leaf_candidates(
        &self,
        space: &Space<D>,
        leaf: &Node<D>,
        reach: f64,
        out: &mut Vec<u32>,
    ) -> f64 {
        let mut hmax = leaf.hmax;
        let mut stack = [0u32; 64];
        let mut top = 1;
        while top > 0 {
            top -= 1;
            let node = &self.nodes[stack[top] as usize];
            let r = reach * leaf.hmax.max(node.hmax);
            if box_gap2(space, leaf, node) >= r * r {
                continue;
            }
            if node.left == 0 {
                out.extend_from_slice(&self.order[node.start as usize..node.end as usize]);
                hmax = hmax.max(node.hmax);
            } else {
                stack[top] = node.right;
                stack[top + 1] = node.left;
                top += 2;
            }
        }
        hmax
    }
}

/// Squared gap between two nodes' boxes, along the nearest periodic image.
#[inline(always)]
fn box_gap2<const D: usize>(space: &Space<D>, a: &Node<D>, b: &Node<D>) -> f64 {
    let mut d2 = 0.0;
    for k in 0..D {
        let centres = 0.5 * (a.lo[k] + a.hi[k]) - 0.5 * (b.lo[k] + b.hi[k]);
        let halves = 0.5 * (a.hi[k] - a.lo[k]) + 0.5 * (b.hi[k] - b.lo[k]);
        let d = (space.wrap_delta(k, centres).abs() - halves).max(0.0);
        d2 += d * d;
    }
    d2
}

/// Nodes of the subtree over `len` particles: a leaf, or a node and its two halves (the
/// lower half holds len / 2, as in `split`).
fn node_count(len: usize) -> usize {
    if len <= LEAF_SIZE {
        1
    } else {
        1 + node_count(len / 2) + node_count(len - len / 2)
    }
}

/// Below this many particles a subtree is built on the calling thread: the split's own
/// work is then too small to pay for handing half of it to another.
const PARALLEL_SPLIT: usize = 4096;

/// Builds the subtree over `order` (slots `start..start + order.len()` of the tree's
/// order) into `nodes`, whose first element is node `id`: the node, then its lower half's
/// subtree, then its upper half's.
fn split<const D: usize>(
    x: &[[f64; D]],
    nodes: &mut [Node<D>],
    id: u32,
    order: &mut [u32],
    start: usize,
) {
    let (lo, hi) = bounds(x, &*order);
    let len = order.len();
    let mut node = Node {
        lo,
        hi,
        hmax: 0.0,
        start: start as u32,
        end: (start + len) as u32,
        left: 0,
        right: 0,
    };
    let (head, rest) = nodes.split_at_mut(1);
    if len > LEAF_SIZE {
        // Split the widest extent at the median: balanced, and deterministic because
        // select_nth is a deterministic algorithm and ties break on the index.
        let axis = (0..D)
            .max_by(|&a, &b| (hi[a] - lo[a]).total_cmp(&(hi[b] - lo[b])))
            .unwrap_or(0);
        let half = len / 2;
        order.select_nth_unstable_by(half, |&a, &b| {
            x[a as usize][axis]
                .total_cmp(&x[b as usize][axis])
                .then(a.cmp(&b))
        });
        let (lower, upper) = order.split_at_mut(half);
        let (lower_nodes, upper_nodes) = rest.split_at_mut(node_count(half));
        node.left = id + 1;
        node.right = id + 1 + lower_nodes.len() as u32;
        let right = node.right;
        let mut build_lower = || split(x, lower_nodes, id + 1, lower, start);
        let mut build_upper = || split(x, upper_nodes, right, upper, start + half);
        if len >= PARALLEL_SPLIT {
            rayon::join(build_lower, build_upper);
        } else {
            build_lower();
            build_upper();
        }
    }
    head[0] = node;
}

fn bounds<'a, const D: usize>(
    x: &[[f64; D]],
    idx: impl IntoIterator<Item = &'a u32>,
) -> ([f64; D], [f64; D]) {
    let mut lo = [f64::INFINITY; D];
    let mut hi = [f64::NEG_INFINITY; D];
    for &i in idx {
        let p = &x[i as usize];
        for k in 0..D {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    (lo, hi)
}

/// Largest h of the particles of `leaf`.
fn leaf_hmax<const D: usize>(order: &[u32], leaf: &Node<D>, h: &[f64]) -> f64 {
    order[leaf.start as usize..leaf.end as usize]
        .iter()
        .map(|&j| h[j as usize])
        .fold(0.0, f64::max)
}

/// Squared distance from a point to a node's box, along the nearest periodic image.
#[inline(always)]
fn box_distance2<const D: usize>(space: &Space<D>, xi: &[f64; D], node: &Node<D>) -> f64 {
    let mut d2 = 0.0;
    for k in 0..D {
        let centre = 0.5 * (node.lo[k] + node.hi[k]);
        let half = 0.5 * (node.hi[k] - node.lo[k]);
        let d = (space.wrap_delta(k, xi[k] - centre).abs() - half).max(0.0);
        d2 += d * d;
    }
    d2
}

/// The O(N^2) search that the tree is checked against in tests.
#[cfg(test)]
pub fn brute_force<const D: usize>(
    space: &Space<D>,
    xi: &[f64; D],
    radius: f64,
    support: f64,
    x: &[[f64; D]],
    h: &[f64],
) -> Vec<u32> {
    (0..x.len() as u32)
        .filter(|&j| {
            let r2 = super::vec::norm2(&space.separation(xi, &x[j as usize]));
            let rj = radius.max(support * h[j as usize]);
            r2 < rj * rj
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `n` random points in the unit box, with smoothing lengths spanning a factor of 100
    /// (as in a Sedov blast), the tree over them, and the space.
    pub(super) fn random_set<const D: usize>(
        n: usize,
        seed: u64,
        periodic: [bool; D],
        h_min: f64,
    ) -> (Vec<[f64; D]>, Vec<f64>, Tree<D>, Space<D>) {
        let mut rng = crate::rng::Lcg(seed);
        let x: Vec<[f64; D]> = (0..n)
            .map(|_| std::array::from_fn(|_| rng.next_f64()))
            .collect();
        let h: Vec<f64> = (0..n)
            .map(|_| h_min * 100f64.powf(rng.next_f64()))
            .collect();
        let mut tree = Tree::default();
        tree.build(&x, &h);
        (x, h, tree, Space::new([0.0; D], [1.0; D], periodic))
    }

    fn check<const D: usize>(periodic: [bool; D]) {
        let n = 2000;
        let (x, h, tree, space) = random_set::<D>(n, 7, periodic, 0.002);
        let mut out = Vec::new();
        for i in (0..n).step_by(7) {
            for (radius, support) in [(2.0 * h[i], 2.0), (0.1, 0.0)] {
                out.clear();
                tree.find(&space, &x[i], radius, support, &x, &h, &mut out);
                let mut got = out.clone();
                got.sort();
                let want = brute_force(&space, &x[i], radius, support, &x, &h);
                assert_eq!(got, want, "particle {i}");
            }
        }
    }

    /// The lists of reach 2.4 max(h_a, h_b) built on `tree` are those of the O(N^2)
    /// search.
    fn assert_lists_are_brute_force<const D: usize>(
        tree: &Tree<D>,
        space: &Space<D>,
        x: &[[f64; D]],
        h: &[f64],
    ) {
        let mut lists = Lists::default();
        lists.build(Search::new(tree, space, x, h), 2.4);
        for i in 0..x.len() {
            let mut got = lists.of(i).to_vec();
            got.sort();
            let mut want = brute_force(space, &x[i], 2.4 * h[i], 2.4, x, h);
            want.retain(|&j| j as usize != i);
            assert_eq!(got, want, "particle {i}");
        }
    }

    /// `h_min` 0.002 gives supports up to half the box (the exact-wrap path of the
    /// filter), 0.0005 supports small against it (the image-shift path).
    fn check_lists<const D: usize>(periodic: [bool; D], h_min: f64) {
        let n = 1500;
        let (x, h, tree, space) = random_set::<D>(n, 11, periodic, h_min);
        assert_lists_are_brute_force(&tree, &space, &x, &h);
    }

    /// Every node's box and largest h are those of the particles below it, exactly: the
    /// walks stay exact with looser bounds, so only this sees a bound left stale.
    fn assert_nodes_fit<const D: usize>(tree: &Tree<D>, x: &[[f64; D]], h: &[f64]) {
        for (n, node) in tree.nodes.iter().enumerate() {
            let below = &tree.order[node.start as usize..node.end as usize];
            let hmax = below.iter().map(|&j| h[j as usize]).fold(0.0, f64::max);
            assert_eq!((node.lo, node.hi), bounds(x, below), "node {n}");
            assert_eq!(node.hmax, hmax, "node {n}");
        }
    }

    /// After particles move (by up to 5 h, h changed too), a refitted tree finds the
    /// brute-force lists; a particle carried across a periodic face makes its leaf span
    /// the box, and the refit then asks for a build.
    #[test]
    fn refitted_tree_finds_the_lists_of_moved_particles() {
        let n = 1500;
        let (mut x, mut h, mut tree, space) = random_set::<3>(n, 13, [true, false, true], 0.0005);
        let mut rng = crate::rng::Lcg(29);
        for (xi, hi) in x.iter_mut().zip(&mut h) {
            *hi = 0.01 * (0.5 + rng.next_f64());
            for c in xi.iter_mut() {
                *c = (*c + 0.1 * (rng.next_f64() - 0.5)).clamp(0.0, 1.0 - 1e-12);
            }
        }
        assert!(tree.refit(&space, &x, &h));
        assert_nodes_fit(&tree, &x, &h);
        assert_lists_are_brute_force(&tree, &space, &x, &h);
        // h alone changed, smaller than before in part of the box.
        for (xi, hi) in x.iter().zip(&mut h) {
            *hi *= 0.2 + xi[0];
        }
        tree.refit_h(&h);
        assert_nodes_fit(&tree, &x, &h);
        // The particle nearest the lower z face, wrapped to just below the upper one.
        let low = (0..n).min_by(|&a, &b| x[a][2].total_cmp(&x[b][2])).unwrap();
        x[low][2] = 1.0 - 1e-9;
        assert!(!tree.refit(&space, &x, &h));
        // Along the direction that is not periodic the box just grows.
        x[low][2] = 0.0;
        let low = (0..n).min_by(|&a, &b| x[a][1].total_cmp(&x[b][1])).unwrap();
        x[low][1] = 1.0 - 1e-9;
        assert!(tree.refit(&space, &x, &h));
        assert!(!tree.refit(&space, &x[1..], &h[1..]));
    }

    /// Block timesteps: the active particles' lists are the brute-force sets, the others
    /// are empty, whatever was in them from the build before.
    #[test]
    fn active_lists_match_brute_force_and_inactive_ones_are_empty() {
        let n = 1200;
        let (x, h, tree, space) = random_set::<3>(n, 5, [true, false, true], 0.0005);
        let mut lists = Lists::default();
        lists.build(Search::new(&tree, &space, &x, &h), 2.4);
        let mut rng = crate::rng::Lcg(3);
        let active: Vec<bool> = (0..n).map(|_| rng.next_f64() < 0.3).collect();
        lists.build_active(Search::new(&tree, &space, &x, &h), 2.4, |i| active[i]);
        for i in 0..n {
            let mut got = lists.of(i).to_vec();
            got.sort();
            let want = if active[i] {
                let mut want = brute_force(&space, &x[i], 2.4 * h[i], 2.4, &x, &h);
                want.retain(|&j| j as usize != i);
                want
            } else {
                Vec::new()
            };
            assert_eq!(got, want, "particle {i}, active {}", active[i]);
        }
    }

    /// The four-lane compaction keeps the one-at-a-time loop's list, ties and the
    /// particle itself included, at every length's remainder.
    #[test]
    fn compaction_on_every_path_keeps_the_same_candidates() {
        let mut rng = crate::rng::Lcg(19);
        let (a, ha, reach) = (7u32, 0.5, 2.2);
        for len in [0, 1, 3, 4, 5, 8, 31, 200] {
            let cand: Vec<u32> = (0..len as u32).map(|j| (j * 5) % 13).collect();
            // h_b on either side of h_a and equal to it; r2 on either side of the reach
            // and exactly on it.
            let ch: Vec<f64> = (0..len).map(|j| [0.25, 0.5, 0.75][j % 3]).collect();
            let r2: Vec<f64> = (0..len)
                .map(|j| {
                    let rr = reach * if ch[j] > ha { ch[j] } else { ha };
                    match j % 4 {
                        0 => rr * rr,
                        1 => 2.0 * rr * rr * rng.next_f64(),
                        2 => 0.0,
                        _ => rr * rr * (1.0 - 1e-16),
                    }
                })
                .collect();
            let (mut got, mut want) = (vec![0; len], vec![0; len]);
            let filter = Filter {
                cand: &cand,
                ch: &ch,
                r2: &r2,
                a,
                ha,
                reach,
            };
            let n_got = compact(filter, &mut got);
            let n_want = compact_from(filter, 0, 0, &mut want);
            assert_eq!(got[..n_got], want[..n_want], "length {len}");
            if len >= 31 {
                assert!(n_want > 2 && n_want + 2 < len, "{n_want} of {len}");
                assert!(!want[..n_want].contains(&a));
            }
        }
    }

    #[test]
    fn leaf_lists_match_brute_force() {
        for h_min in [0.002, 0.0005] {
            check_lists::<1>([true], h_min);
            check_lists::<2>([true, false], h_min);
            check_lists::<3>([true, true, false], h_min);
        }
    }

    #[test]
    fn tree_matches_brute_force_in_every_dimension() {
        check::<1>([true]);
        check::<2>([true, false]);
        check::<3>([true, true, true]);
        check::<3>([false, true, false]);
    }
}
