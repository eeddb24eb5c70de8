//! Candidate lists kept across steps (Verlet lists, with the lists' margin as the skin):
//! a leaf's lists are rebuilt only when some pair of its particles might now be within
//! reach without being listed. In a 3D Sod run most of the tube is at rest and keeps its
//! lists, while the leaves near the waves are rebuilt every step.
//!
//! Why a kept list still holds every pair. Lists built at step n hold every b with
//! r_ab(n) < reach max(h_a(n), h_b(n)) (`Lists`). Take the tree's last build as the
//! epoch, and for each particle c the largest distance u_c it has been from its place
//! then, and its smallest h since, h_low,c; both bound what happened between n and now
//! (m): |x_c(m) - x_c(n)| <= 2 u_c, and h_c(n) >= h_low,c. An unlisted b then has
//!
//!   r_ab(m) >= r_ab(n) - 2 u_a - 2 u_b >= reach h_low,c - 2 u_a - 2 u_b  (c = a or b).
//!
//! After the density pass, pairs interact within support max(h_a, h_b), h being the new
//! smoothing lengths; the engine checks that none grew past `GROWTH` times the h the
//! lists were planned with, so that they interact within support GROWTH h_c. No unlisted
//! pair does if, for c either particle of the pair and o the other,
//!
//!   slack_c = reach h_low,c - support GROWTH h_c - 2 u_c >= 2 u_o,
//!
//! which a leaf checks against every node that might hold a partner (one within reach of
//! its box): a whole subtree whose largest u and smallest slack pass is not opened, so
//! that the check stops high in the tree where nothing moves. And the density pass of a
//! kept list's particle a may search within reach h_low,a - 2 u_a - slack_L, slack_L
//! being the leaf's smallest, since every possible partner has 2 u_b <= slack_L.
//!
//! Decisions depend only on the particles since the epoch, and the engine starts an
//! epoch where snapshots (and so restarts) are written: a restarted run keeps and
//! rebuilds the lists its run did.

use rayon::prelude::*;

use super::{box_gap2, Search, Space, Tree};

/// How much an h may grow in one density pass and leave the kept lists complete; the
/// engine rebuilds every list after a pass in which some h grew more. The lists' margin
/// (reach / support = 1.1) less this is the room for particles to move, about 0.05 R h.
pub const GROWTH: f64 = 1.05;

/// The state that decides which leaves keep their lists (module comment).
#[derive(Debug, Clone, Default)]
pub struct Reuse<const D: usize> {
    /// Each particle's position at the epoch.
    origin: Vec<[f64; D]>,
    /// u_c: the largest distance from its origin since.
    moved: Vec<f64>,
    /// h_low,c: the smallest h since, taken at each `plan`. That sees every h a list was
    /// built with: the h of the plan's own step, and the h of a density pass after it,
    /// which is the next plan's.
    h_low: Vec<f64>,
    /// Per node: the largest u and the smallest slack below it.
    node_moved: Vec<f64>,
    node_slack: Vec<f64>,
    /// The leaves' node indices, in tree order.
    leaf_nodes: Vec<u32>,
    /// Per leaf, in tree order: its smallest slack if it keeps its lists, else NaN.
    leaf_slack: Vec<f64>,
    /// Per leaf: whether its lists are to be rebuilt.
    stale: Vec<bool>,
    /// Per particle: the radius within which its list holds every particle now.
    radius: Vec<f64>,
}

impl<const D: usize> Reuse<D> {
    /// Begins an epoch at a tree just built (every list to be rebuilt).
    pub fn start(&mut self, tree: &Tree<D>, x: &[[f64; D]], h: &[f64], reach: f64) {
        self.origin.clear();
        self.origin.extend_from_slice(x);
        self.moved.clear();
        self.moved.resize(x.len(), 0.0);
        self.h_low.clear();
        self.h_low.extend_from_slice(h);
        self.leaf_nodes.clear();
        self.leaf_nodes.extend(tree.leaf_indices());
        self.stale.clear();
        self.stale.resize(self.leaf_nodes.len(), true);
        self.radius.clear();
        self.radius.extend(h.iter().map(|&h| reach * h));
    }

    /// Which leaves keep their lists at the current positions and h (the h of the
    /// lists' build; the density pass may grow them by `GROWTH`), for a tree refitted
    /// since `start`; `reach` and `support` in units of h, as for `Lists`.
    pub fn plan(&mut self, search: Search<D>, reach: f64, support: f64) {
        let Search { tree, space, x, h } = search;
        let origin = &self.origin;
        self.moved
            .par_iter_mut()
            .zip(self.h_low.par_iter_mut())
            .enumerate()
            .for_each(|(c, (u, low))| {
                let d = crate::engine::vec::norm2(&space.separation(&x[c], &origin[c])).sqrt();
                *u = u.max(d);
                *low = low.min(h[c]);
            });
        let slack =
            |c: usize| reach * self.h_low[c] - support * GROWTH * h[c] - 2.0 * self.moved[c];
        // The leaves, which hold every particle, in parallel; then the inner nodes from
        // their children, which come after their parent: a reverse sweep sees them first.
        let nodes = &tree.nodes;
        self.node_moved.resize(nodes.len(), 0.0);
        self.node_slack.resize(nodes.len(), 0.0);
        let moved = &self.moved;
        nodes
            .par_iter()
            .zip(self.node_moved.par_iter_mut())
            .zip(self.node_slack.par_iter_mut())
            .filter(|((node, _), _)| node.left == 0)
            .for_each(|((leaf, u), s)| {
                (*u, *s) = tree.order[leaf.start as usize..leaf.end as usize]
                    .iter()
                    .fold((0.0, f64::INFINITY), |(u, s), &c| {
                        (moved[c as usize].max(u), slack(c as usize).min(s))
                    });
            });
        for (n, node) in nodes.iter().enumerate().rev() {
            if node.left != 0 {
                let (l, r) = (node.left as usize, node.right as usize);
                self.node_moved[n] = self.node_moved[l].max(self.node_moved[r]);
                self.node_slack[n] = self.node_slack[l].min(self.node_slack[r]);
            }
        }
        let mut leaf_slack = std::mem::take(&mut self.leaf_slack);
        let this = &*self;
        this.leaf_nodes
            .par_iter()
            .map(|&n| this.kept_slack(tree, space, n as usize, reach))
            .collect_into_vec(&mut leaf_slack);
        self.leaf_slack = leaf_slack;
        self.stale.clear();
        self.stale
            .extend(self.leaf_slack.iter().map(|s| s.is_nan()));
        for (leaf, &s) in tree.leaves().zip(&self.leaf_slack) {
            for &c in &tree.order[leaf.start as usize..leaf.end as usize] {
                let c = c as usize;
                self.radius[c] = if s.is_nan() {
                    reach * h[c]
                } else {
                    reach * self.h_low[c] - 2.0 * self.moved[c] - s
                };
            }
        }
    }

    /// The smallest slack of leaf `n` if it keeps its lists, else NaN: every node within
    /// reach of the leaf's box has its largest u within half the leaf's smallest slack,
    /// and its smallest slack at least twice the leaf's largest u.
    fn kept_slack(&self, tree: &Tree<D>, space: &Space<D>, n: usize, reach: f64) -> f64 {
        let leaf = &tree.nodes[n];
        let (slack, moved) = (self.node_slack[n], self.node_moved[n]);
        if slack < 2.0 * moved {
            return f64::NAN;
        }
        let mut stack = [0u32; 64];
        let mut top = 1;
        while top > 0 {
            top -= 1;
            let id = stack[top] as usize;
            let node = &tree.nodes[id];
            let r = reach * leaf.hmax.max(node.hmax);
            if box_gap2(space, leaf, node) >= r * r {
                continue;
            }
            if 2.0 * self.node_moved[id] <= slack && self.node_slack[id] >= 2.0 * moved {
                continue;
            }
            if node.left == 0 {
                return f64::NAN;
            }
            stack[top] = node.right;
            stack[top + 1] = node.left;
            top += 2;
        }
        slack
    }

    /// Per leaf in tree order, for `Lists::build_stale`.
    pub fn stale(&self) -> &[bool] {
        &self.stale
    }

    /// The radius within which particle i's list holds every particle now.
    #[inline(always)]
    pub fn radius(&self, i: usize) -> f64 {
        self.radius[i]
    }
}

#[cfg(test)]
mod tests {
    use super::super::tests::random_set;
    use super::super::{brute_force, Lists};
    use super::*;

    /// Over steps in which one end of the box advances on the rest (each particle there by
    /// 0.01-0.1 h a step, so that lists are kept while pairs close in; h changing by up to
    /// GROWTH a pass) and the rest is still: the kept and rebuilt lists hold every pair
    /// the force pass needs and every particle within the density radius, and the still
    /// part keeps its lists.
    #[test]
    fn kept_lists_hold_every_pair_within_reach() {
        let (n, support) = (3000, 2.0);
        let reach = 1.1 * support;
        let (mut x, _, mut tree, space) = random_set::<3>(n, 17, [false, true, true], 0.0003);
        let mut rng = crate::scenes::lattice::Lcg(23);
        // About 1.2 mean spacings, as hfact gives.
        let mut h: Vec<f64> = (0..n).map(|_| 0.07 + 0.03 * rng.next_f64()).collect();
        tree.refit_h(&h);
        let (mut reuse, mut lists) = (Reuse::default(), Lists::default());
        reuse.start(&tree, &x, &h, reach);
        lists.build_stale(Search::new(&tree, &space, &x, &h), reach, reuse.stale());
        let moving: Vec<bool> = x.iter().map(|xi| xi[0] < 0.2).collect();
        let (mut kept, mut rebuilt) = (0, 0);
        for step in 0..12 {
            for ((xi, &hi), _) in x.iter_mut().zip(&h).zip(&moving).filter(|(_, &m)| m) {
                xi[0] += hi * (0.01 + 0.09 * rng.next_f64());
                xi[1] += 0.01 * hi * (rng.next_f64() - 0.5);
            }
            assert!(tree.refit(&space, &x, &h));
            reuse.plan(Search::new(&tree, &space, &x, &h), reach, support);
            lists.build_stale(Search::new(&tree, &space, &x, &h), reach, reuse.stale());
            if step > 0 {
                kept += reuse.stale().iter().filter(|&&s| !s).count();
                rebuilt += reuse.stale().iter().filter(|&&s| s).count();
            }
            // The density pass may grow h by up to GROWTH (or shrink it) where particles
            // move.
            let grown: Vec<f64> = h
                .iter()
                .zip(&moving)
                .map(|(&hi, &m)| match m {
                    true => hi * (0.95 + (GROWTH - 0.95) * rng.next_f64()),
                    false => hi,
                })
                .collect();
            for i in 0..n {
                let list = lists.of(i);
                let mut want = brute_force(&space, &x[i], support * grown[i], support, &x, &grown);
                want.extend(brute_force(&space, &x[i], reuse.radius(i), 0.0, &x, &h));
                let missing = want
                    .iter()
                    .find(|&&j| j as usize != i && !list.contains(&j));
                assert!(
                    missing.is_none(),
                    "step {step}, particle {i} lacks {missing:?}"
                );
                assert!(reuse.radius(i) >= support * GROWTH * h[i] * (1.0 - 1e-12));
            }
            h = grown;
            tree.refit_h(&h);
        }
        assert!(
            kept > rebuilt / 2 && rebuilt > 0,
            "kept {kept}, rebuilt {rebuilt}"
        );
    }
}
