//! Density and smoothing length: rho_a = sum_b m_b W(r_ab, h_a) with
//! h_a = hfact (m_a / rho_a)^(1/d), solved together per particle (Price 2012, JCP 231,
//! eqs. 10-12), and the grad-h term Omega_a (Price 2012 eq. 28; Phantom paper eq. 5).
//!
//! The solve is Newton-Raphson on f(h) = rho_sum(h) - rho(h) (Price & Monaghan 2007),
//! falling back to bisection on a bracket when a Newton step leaves [h/2, 2h] or does
//! not converge. A particle that does not converge is an error naming it.
//!
//! The iterations sum only rho and drho/dh; the one pass over neighbours at the converged
//! h adds div v and curl v (Price 2012 eqs. 100-101), which the viscosity switches and
//! the tests use.

use super::kernel::Kernel;
use super::neighbours::Search;
use super::pool::column;
use super::simd;
use super::space::Space;
use super::vec;

/// What the density pass leaves for each particle.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct DensityState {
    pub h: f64,
    pub rho: f64,
    pub omega: f64,
    pub div_v: f64,
    pub curl_v: [f64; 3],
    /// d(div v)/dt = div a - (dv_i/dx_j)(dv_j/dx_i), from the last accelerations
    /// (Cullen & Dehnen 2010 eq. 9; the Phantom paper's eq. 45), for the viscosity switch.
    pub ddiv_v_dt: f64,
    /// Neighbours inside the support R h (self excluded).
    pub n_neigh: u32,
}

/// The kernel quantities of one pair at smoothing length h.
#[derive(Debug, Clone, Copy)]
pub struct KernelTerms {
    pub w: f64,
    /// dW/dr (negative inside the support).
    pub dw_dr: f64,
    /// dW/dh at fixed r.
    pub dw_dh: f64,
}

/// The factors of W(r, h) = sigma/h^d f(q) that depend on h alone: 1/h and sigma/h^d.
/// A pass that reads one particle's h for many pairs takes them once (the force pass
/// packs them per particle); `kernel_terms` takes them per call. Either way the pair's
/// terms are the same operations in the same order.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct KernelScale {
    pub hinv: f64,
    /// sigma / h^d (the kernel's `norm` is sigma alone)
    pub w_scale: f64,
}

impl KernelScale {
    #[inline(always)]
    pub fn new<const D: usize, K: Kernel>(h: f64) -> Self {
        let hinv = 1.0 / h;
        KernelScale {
            hinv,
            w_scale: K::norm(D) * hinv.powi(D as i32),
        }
    }

    /// dW/dr = sigma/h^(d+1) f'(q), q = r/h.
    #[inline(always)]
    pub fn dw_dr<const D: usize, K: Kernel>(&self, r: f64) -> f64 {
        self.w_scale * self.hinv * K::f_df_d::<D>(r * self.hinv).1
    }
}

/// W, dW/dr and dW/dh for W = sigma/h^d f(q), q = r/h:
/// dW/dr = sigma/h^(d+1) f'(q), dW/dh = -sigma/h^(d+1) (d f(q) + q f'(q)).
#[inline(always)]
pub fn kernel_terms<const D: usize, K: Kernel>(r: f64, h: f64) -> KernelTerms {
    let KernelScale { hinv, w_scale: s } = KernelScale::new::<D, K>(h);
    let q = r * hinv;
    let (f, df) = K::f_df_d::<D>(q);
    KernelTerms {
        w: s * f,
        dw_dr: s * hinv * df,
        dw_dh: -s * hinv * (D as f64 * f + q * df),
    }
}

/// What one particle's h solve reads of its candidate neighbours (the list itself is
/// read where it lies): their separations and masses, computed once and read by every
/// iteration (a per-thread scratch, reused between particles).
#[derive(Debug, Clone)]
pub struct Near<const D: usize> {
    dx: Vec<[f64; D]>,
    r2: Vec<f64>,
    /// |dx|, taken once here rather than in every iteration of the h solve.
    r: Vec<f64>,
    /// m_b, gathered once so that the pair loops read contiguous memory.
    m: Vec<f64>,
    /// One evaluation's pair terms (scratch): m_b W_ab, m_b dW_ab/dh, and with the
    /// gradient m_b (dW_ab/dr) / r_ab, whose product with x_a - x_b is m_b grad_a W_ab.
    /// Each is +0 where the pair does not count.
    w: Vec<f64>,
    dw_dh: Vec<f64>,
    m_dw_dr_r: Vec<f64>,
    inside: Vec<u32>,
}

impl<const D: usize> Default for Near<D> {
    fn default() -> Self {
        Near {
            dx: column(),
            r2: column(),
            r: column(),
            m: column(),
            w: column(),
            dw_dh: column(),
            m_dw_dr_r: column(),
            inside: column(),
        }
    }
}

impl<const D: usize> Near<D> {
    /// Fills in the separations of particle `i` from its candidates, whose pairs within
    /// `radius` are all that the sums will count. `candidates` must leave `i` out (as the
    /// step's lists do), and the sums at the converged h (`solve_h`) are to be given the
    /// same slice.
    pub fn fill(
        &mut self,
        space: &Space<D>,
        i: usize,
        radius: f64,
        x: &[[f64; D]],
        m: &[f64],
        candidates: &[u32],
    ) {
        simd::wide(
            #[inline(always)]
            || {
                // Loops over columns resized in place rather than `extend`s, whose
                // out-of-line `spec_extend` would be compiled for the baseline CPU, not
                // here: the separations' rounding would be a library call there, and no
                // loop of the fill would use AVX2. Every element of dx, r2, r and m is
                // overwritten below, and the pair terms' scratch by each evaluation.
                let n = candidates.len();
                self.dx.resize(n, [0.0; D]);
                for column in [
                    &mut self.r2,
                    &mut self.r,
                    &mut self.m,
                    &mut self.w,
                    &mut self.dw_dh,
                    &mut self.m_dw_dr_r,
                ] {
                    column.resize(n, 0.0);
                }
                self.inside.resize(n, 0);
                let xi = &x[i];
                let pairs = self.dx.iter_mut().zip(candidates);
                if space.inside_by(xi, radius) {
                    for (dx, &j) in pairs {
                        *dx = vec::sub(xi, &x[j as usize]);
                    }
                } else {
                    for (dx, &j) in pairs {
                        *dx = space.separation_rounded(xi, &x[j as usize]);
                    }
                }
                let lengths = self.r2.iter_mut().zip(self.r.iter_mut());
                for ((r2, r), dx) in lengths.zip(&self.dx) {
                    *r2 = vec::norm2(dx);
                    *r = r2.sqrt();
                }
                for (mj, &j) in self.m.iter_mut().zip(candidates) {
                    *mj = m[j as usize];
                }
            },
        )
    }

    /// The pair terms at h into the scratch columns, candidates outside the support (or
    /// at r = 0) giving +0: a loop without branches, which the compiler vectorises (as
    /// branches, the support test and the kernel's pieces mispredict on a large share of
    /// the pairs). With `GRAD` also m_b (dW/dr) / r and the mask: one division
    /// per pair here, in the vectorised loop, rather than D in the velocity sums.
    #[inline(always)]
    fn pair_terms<K: Kernel, const GRAD: bool>(&mut self, h: f64) {
        let r2max = (K::RADIUS * h) * (K::RADIUS * h);
        let pairs = self.r.iter().zip(&self.r2).zip(&self.m);
        let kernel = self.w.iter_mut().zip(self.dw_dh.iter_mut());
        let grad = self.m_dw_dr_r.iter_mut().zip(self.inside.iter_mut());
        for (((w, dw_dh), (m_dw_dr_r, inside)), ((&r, &r2), &mj)) in kernel.zip(grad).zip(pairs) {
            let t = kernel_terms::<D, K>(r, h);
            let counts = !(r2 >= r2max || r2 == 0.0);
            *w = if counts { mj * t.w } else { 0.0 };
            *dw_dh = if counts { mj * t.dw_dh } else { 0.0 };
            if GRAD {
                *m_dw_dr_r = if counts { mj * t.dw_dr / r } else { 0.0 };
                *inside = u32::from(counts);
            }
        }
    }

    /// rho and drho/dh of a particle of mass `mi` at h: all that an h iteration needs,
    /// on the CPU's widest path (`simd::wide`).
    fn density_sums<K: Kernel>(&mut self, mi: f64, h: f64) -> (f64, f64) {
        simd::wide(
            #[inline(always)]
            || self.density_sums_here::<K>(mi, h),
        )
    }

    /// `density_sums` as compiled for its caller: the pair terms (`pair_terms`), then
    /// their sums (`pair_sums`), the same as `sums_at`'s to the bit.
    #[inline(always)]
    fn density_sums_here<K: Kernel>(&mut self, mi: f64, h: f64) -> (f64, f64) {
        self.pair_terms::<K, false>(h);
        self.pair_sums::<K>(mi, h)
    }

    /// rho and drho/dh from the pair terms of the last `pair_terms` at h: the self-term
    /// plus the terms' sums in `simd::sum`'s order.
    #[inline(always)]
    fn pair_sums<K: Kernel>(&self, mi: f64, h: f64) -> (f64, f64) {
        let self_terms = kernel_terms::<D, K>(0.0, h);
        (
            mi * self_terms.w + simd::sum(&self.w),
            mi * self_terms.dw_dh + simd::sum(&self.dw_dh),
        )
    }
}

/// The sums of one particle at one h: the density (self-contribution included), its
/// h-derivative and the raw velocity-derivative sums, all in one pass over neighbours.
#[derive(Debug, Clone, Copy)]
struct Sums {
    rho: f64,
    drho_dh: f64,
    /// sum_b m_b a_ab . grad W_ab(h_a)
    div_a: f64,
    /// sum_b m_b (v_ab)_k (grad W_ab(h_a))_l (zero beyond D)
    grad_v: [[f64; 3]; 3],
    n: u32,
}

impl Sums {
    /// sum_b m_b v_ab . grad W_ab(h_a), the trace of `grad_v`.
    fn div(&self) -> f64 {
        let g = &self.grad_v;
        g[0][0] + g[1][1] + g[2][2]
    }

    /// sum_b m_b v_ab x grad W_ab(h_a), from the antisymmetric part of `grad_v`.
    fn curl(&self) -> [f64; 3] {
        let g = &self.grad_v;
        [g[1][2] - g[2][1], g[2][0] - g[0][2], g[0][1] - g[1][0]]
    }
}

/// Every sum, at the converged h: the pair terms (`Near::pair_terms`), then rho and
/// drho/dh as `Near::density_sums` takes them (so the h found does not depend on which
/// of the two ran), and the velocity sums in candidate order with no branch per pair (a
/// pair outside the support adds +0 or -0 to each, which leaves it as it was). That needs
/// finite v and a, which the engine checks every step: an infinite one outside the
/// support would give inf x 0 = NaN where a branch would have skipped it. div v and
/// curl v come from the D x D sums of v_ab grad W, so that a pair adds D^2 + 1 products
/// rather than D^2 + 5. `candidates` are those `near` was filled from.
fn sums_at<const D: usize, K: Kernel>(
    i: usize,
    h: f64,
    m: &[f64],
    v: &[[f64; D]],
    a: &[[f64; D]],
    near: &mut Near<D>,
    candidates: &[u32],
) -> Sums {
    simd::wide(
        #[inline(always)]
        || {
            near.pair_terms::<K, true>(h);
            let (rho, drho_dh) = near.pair_sums::<K>(m[i], h);
            let mut s = Sums {
                rho,
                drho_dh,
                div_a: 0.0,
                grad_v: [[0.0; 3]; 3],
                n: 0,
            };
            let pair = candidates.iter().zip(&near.dx);
            for (&m_dw_dr_r, (&j, dx)) in near.m_dw_dr_r.iter().zip(pair) {
                let j = j as usize;
                // m_b grad_a W_ab = m_b (x_a - x_b) (dW/dr) / r
                let grad: [f64; D] = std::array::from_fn(|k| dx[k] * m_dw_dr_r);
                let vab = vec::sub(&v[i], &v[j]);
                s.div_a += vec::dot(&vec::sub(&a[i], &a[j]), &grad);
                for k in 0..D {
                    for l in 0..D {
                        s.grad_v[k][l] += vab[k] * grad[l];
                    }
                }
            }
            s.n = near.inside.iter().sum();
            s
        },
    )
}

/// rho(h) = m (hfact / h)^d: the density that h stands for.
#[inline(always)]
pub fn rho_of_h<const D: usize>(m: f64, h: f64, hfact: f64) -> f64 {
    m * (hfact / h).powi(D as i32)
}

/// Why a particle's h could not be found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum HFailure {
    /// The candidates were searched within too small a radius for the h now wanted.
    NeedsWiderSearch { h: f64 },
    /// Neither Newton-Raphson nor bisection converged.
    NoConvergence,
}

/// Newton-Raphson steps before the solve falls back to bisection.
const NEWTON_STEPS: usize = 30;
/// Halvings (and growths by 1.5) that may be tried to bracket the root.
const BRACKET_STEPS: usize = 60;
/// Bisection steps: 2^-200 of the bracket, far below any tolerance, so hitting the cap
/// means the bracket held no root.
const BISECTION_STEPS: usize = 200;
/// Fresh tree searches, each wider than the last, that one particle's solve may ask for
/// before it is reported as not converging.
const WIDER_SEARCHES: usize = 20;

/// A density job's scratch: the h solve's separations, and the candidates of a wider
/// search for a particle whose h outgrew its list.
#[derive(Debug)]
pub struct HSolve<const D: usize> {
    near: Near<D>,
    wider: Vec<u32>,
}

impl<const D: usize> Default for HSolve<D> {
    fn default() -> Self {
        HSolve {
            near: Near::default(),
            wider: column(),
        }
    }
}

/// The rates the density pass reads beside the masses: velocities for div v and curl v,
/// accelerations for d(div v)/dt.
pub struct Motion<'a, const D: usize> {
    pub m: &'a [f64],
    pub v: &'a [[f64; D]],
    pub a: &'a [[f64; D]],
}

/// Solves h of particle `i` from its current h, first among `listed` (every b within
/// `radius`), and, each time h grows past them, among a fresh search of `search`'s tree
/// within `margin` times the support of the h wanted; `None` if it does not converge
/// (after at most [`WIDER_SEARCHES`] searches).
#[allow(clippy::too_many_arguments)]
pub fn solve_h_searching<const D: usize, K: Kernel>(
    i: usize,
    hfact: f64,
    tol: f64,
    mut radius: f64,
    margin: f64,
    motion: &Motion<D>,
    search: &Search<D>,
    scratch: &mut HSolve<D>,
    listed: &[u32],
) -> Option<DensityState> {
    let HSolve { near, wider } = scratch;
    // A local borrow, which may point at `wider` after a search.
    let mut candidates = listed;
    let Motion { m, v, a } = *motion;
    near.fill(search.space, i, radius, search.x, m, candidates);
    let mut guess = search.h[i];
    for _ in 0..WIDER_SEARCHES {
        match solve_h::<D, K>(i, guess, hfact, tol, radius, m, v, a, near, candidates) {
            Ok(state) => return Some(state),
            Err(HFailure::NeedsWiderSearch { h: wanted }) => {
                radius = margin * K::RADIUS * wanted.max(guess);
                guess = wanted;
                wider.clear();
                let (x, h) = (search.x, search.h);
                search
                    .tree
                    .find(search.space, &x[i], radius, 0.0, x, h, wider);
                wider.retain(|&j| j as usize != i);
                candidates = wider;
                near.fill(search.space, i, radius, x, m, candidates);
            }
            Err(HFailure::NoConvergence) => return None,
        }
    }
    None
}

/// Solves for h of particle `i` from the guess `h0`, with neighbours known within
/// `search_radius` (the `candidates` that `near` was filled from), and returns the
/// particle's density state at that h.
///
/// Newton-Raphson stops when its step changes h by less than `tol h`. The state is then
/// evaluated once more at the new h, so that rho, Omega, div v and curl v are exactly the
/// kernel sums at the h reported. (Keeping the last evaluated h instead would freeze h
/// wherever it changes by less than `tol` a step, as in a small-amplitude sound wave,
/// and break the grad-h consistency of the equations of motion.)
#[allow(clippy::too_many_arguments)]
pub fn solve_h<const D: usize, K: Kernel>(
    i: usize,
    h0: f64,
    hfact: f64,
    tol: f64,
    search_radius: f64,
    m: &[f64],
    v: &[[f64; D]],
    a: &[[f64; D]],
    near: &mut Near<D>,
    candidates: &[u32],
) -> Result<DensityState, HFailure> {
    // The sums zip the list with the scratch: another list would pair the wrong rows.
    assert_eq!(
        candidates.len(),
        near.r.len(),
        "candidates not those filled"
    );
    let fits = |h: f64| K::RADIUS * h <= search_radius;
    // f(h) and f'(h) of the iteration, from rho and drho/dh alone.
    let eval = |near: &mut Near<D>, h: f64| {
        let (rho, drho_dh) = near.density_sums::<K>(m[i], h);
        let rho_h = rho_of_h::<D>(m[i], h, hfact);
        (rho - rho_h, drho_dh + D as f64 * rho_h / h)
    };
    // The state at the h found: every sum, velocity derivatives included.
    let finish = |near: &mut Near<D>, h: f64| {
        let s = sums_at::<D, K>(i, h, m, v, a, near, candidates);
        // Omega = 1 - (dh/drho) sum m dW/dh with dh/drho = -h/(d rho) (Price 2012 eq. 28).
        let omega = 1.0 + h / (D as f64 * s.rho) * s.drho_dh;
        // div v = -sum/(Omega rho), curl v = +sum/(Omega rho) (Price 2012 eqs. 100-101).
        let norm = 1.0 / (omega * s.rho);
        let mut shear = 0.0;
        for k in 0..D {
            for l in 0..D {
                shear += s.grad_v[k][l] * s.grad_v[l][k];
            }
        }
        DensityState {
            ddiv_v_dt: -s.div_a * norm - shear * norm * norm,
            h,
            rho: s.rho,
            omega,
            div_v: -s.div() * norm,
            curl_v: s.curl().map(|c| c * norm),
            n_neigh: s.n,
        }
    };

    let mut h = h0;
    for _ in 0..NEWTON_STEPS {
        let (f, df) = eval(near, h);
        let h_new = h - f / df;
        if !(h_new.is_finite() && h_new > 0.5 * h && h_new < 2.0 * h) {
            break;
        }
        if (h_new - h).abs() < tol * h {
            return Ok(finish(near, h_new));
        }
        if !fits(h_new) {
            return Err(HFailure::NeedsWiderSearch { h: h_new });
        }
        h = h_new;
    }
    let h = bisect(h0, tol, fits, |h| eval(near, h).0)?;
    Ok(finish(near, h))
}

/// Bisection on f(h) = rho_sum - rho(h), which is negative for small h (only the
/// self-term counts) and positive for large h (rho(h) falls as h^-d).
fn bisect(
    h0: f64,
    tol: f64,
    fits: impl Fn(f64) -> bool,
    mut f: impl FnMut(f64) -> f64,
) -> Result<f64, HFailure> {
    let (mut lo, mut hi) = (h0, h0);
    for _ in 0..BRACKET_STEPS {
        if f(lo) < 0.0 {
            break;
        }
        lo *= 0.5;
    }
    for _ in 0..BRACKET_STEPS {
        if !fits(hi) {
            return Err(HFailure::NeedsWiderSearch { h: hi });
        }
        if f(hi) > 0.0 {
            break;
        }
        hi *= 1.5;
    }
    if !(f(lo) < 0.0 && f(hi) > 0.0) {
        return Err(HFailure::NoConvergence);
    }
    for _ in 0..BISECTION_STEPS {
        let mid = 0.5 * (lo + hi);
        if f(mid) < 0.0 {
            lo = mid;
        } else {
            hi = mid;
        }
        if hi - lo < tol * lo {
            return Ok(0.5 * (lo + hi));
        }
    }
    Err(HFailure::NoConvergence)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::engine::kernel::{WendlandC2, WendlandC4, WendlandC6, M4, M5, M6};

    /// The force pass's per-particle scale gives kernel_terms' dW/dr to the bit, so
    /// packing it once per particle changes no run.
    fn scale_matches_kernel_terms<K: Kernel, const D: usize>() {
        let h = 0.0137;
        let scale = KernelScale::new::<D, K>(h);
        for i in 0..200 {
            let r = i as f64 * 1.01 * K::RADIUS * h / 200.0;
            let want = kernel_terms::<D, K>(r, h).dw_dr;
            assert_eq!(
                scale.dw_dr::<D, K>(r).to_bits(),
                want.to_bits(),
                "{} r {r}",
                K::NAME
            );
        }
    }

    /// Candidates of particle 0 scattered to 1.3 supports, one at its own position.
    fn scattered<const D: usize>(support: f64) -> (Space<D>, Vec<[f64; D]>, Vec<f64>, Vec<u32>) {
        let space = Space::<D>::new([0.0; D], [1.0; D], [true; D]);
        let mut rng = crate::rng::Lcg(7);
        let mut next = || rng.next_f64();
        let mut x = vec![[0.5; D]];
        for _ in 0..150 {
            x.push(std::array::from_fn(|_| {
                0.5 + 2.6 * support * (next() - 0.5)
            }));
        }
        x.push(x[0]);
        let m: Vec<f64> = (0..x.len()).map(|j| 1.0 + 0.1 * (j % 3) as f64).collect();
        // Particle 0's candidates: every other (one at its very position).
        let candidates = (1..x.len() as u32).collect();
        (space, x, m, candidates)
    }

    fn density_sums_are_the_interacting_pairs<K: Kernel, const D: usize>() {
        let h = 0.05;
        let (space, x, m, candidates) = scattered::<D>(K::RADIUS * h);
        let mut near = Near::<D>::default();
        near.fill(&space, 0, f64::INFINITY, &x, &m, &candidates);
        // Far enough from the periodic faces, the plain differences are the minimum
        // images (the candidates lie within 0.2 of particle 0, in the box's middle).
        let mut plain = Near::<D>::default();
        plain.fill(&space, 0, 0.4, &x, &m, &candidates);
        assert!(space.inside_by(&x[0], 0.4));
        assert_eq!(plain.dx, near.dx);
        // The pairs inside the support, summed one by one with branches.
        let self_terms = kernel_terms::<D, K>(0.0, h);
        let (mut rho, mut drho_dh) = (m[0] * self_terms.w, m[0] * self_terms.dw_dh);
        let mut inside = 0u32;
        let r2max = (K::RADIUS * h) * (K::RADIUS * h);
        for ((&j, &r), &r2) in candidates.iter().zip(&near.r).zip(&near.r2) {
            if r2 < r2max && r2 > 0.0 {
                let t = kernel_terms::<D, K>(r, h);
                rho += m[j as usize] * t.w;
                drho_dh += m[j as usize] * t.dw_dh;
                inside += 1;
            }
        }
        assert!(
            inside > 20 && inside as usize + 20 < candidates.len(),
            "{inside}"
        );
        // The lanes of `simd::sum` add in another order than one by one: round-off.
        let (got_rho, got_drho_dh) = near.density_sums::<K>(m[0], h);
        assert!(
            (got_rho / rho - 1.0).abs() < 1e-14,
            "{} {got_rho} {rho}",
            K::NAME
        );
        assert!(
            (got_drho_dh / drho_dh - 1.0).abs() < 1e-13,
            "{} {got_drho_dh}",
            K::NAME
        );
        // Every path and both passes give the same bits.
        let bits = |(a, b): (f64, f64)| (a.to_bits(), b.to_bits());
        let want = bits((got_rho, got_drho_dh));
        assert_eq!(
            bits(near.density_sums_here::<K>(m[0], h)),
            want,
            "{}",
            K::NAME
        );
        // The velocity sums of the final pass, with random v and a, against the branching
        // loop over the same pairs in the same order: the same bits, since a pair outside
        // the support (and the one at r = 0) adds +0 or -0 to each.
        let wobble = |j: usize, k: usize| ((j * 7 + k * 3) % 11) as f64 / 11.0 - 0.5;
        let v: Vec<[f64; D]> = (0..x.len())
            .map(|j| std::array::from_fn(|k| wobble(j, k)))
            .collect();
        let a: Vec<[f64; D]> = (0..x.len())
            .map(|j| std::array::from_fn(|k| wobble(j + 5, k)))
            .collect();
        // Also each pair's v_ab . grad W and v_ab x grad W, which the sums' trace and
        // antisymmetric part give to round-off, and the size that bounds it.
        let (mut div_a, mut grad_v) = (0.0, [[0.0; 3]; 3]);
        let (mut div, mut curl, mut size) = (0.0, [0.0; 3], 0.0);
        for ((&j, dx), (&r, &r2)) in candidates
            .iter()
            .zip(&near.dx)
            .zip(near.r.iter().zip(&near.r2))
        {
            if !(r2 < r2max && r2 > 0.0) {
                continue;
            }
            let j = j as usize;
            let m_dw_dr_r = m[j] * kernel_terms::<D, K>(r, h).dw_dr / r;
            let grad: [f64; D] = std::array::from_fn(|k| dx[k] * m_dw_dr_r);
            let vab = vec::sub(&v[0], &v[j]);
            div_a += vec::dot(&vec::sub(&a[0], &a[j]), &grad);
            for k in 0..D {
                for l in 0..D {
                    grad_v[k][l] += vab[k] * grad[l];
                }
            }
            div += vec::dot(&vab, &grad);
            let c = vec::cross3(&vab, &grad);
            for k in 0..3 {
                curl[k] += c[k];
            }
            size += vec::norm2(&vab).sqrt() * vec::norm2(&grad).sqrt();
        }
        let all = sums_at::<D, K>(0, h, &m, &v, &a, &mut near, &candidates);
        assert_eq!(bits((all.rho, all.drho_dh)), want, "{}", K::NAME);
        assert_eq!(all.n, inside);
        assert!(div != 0.0 && div_a != 0.0, "{div} {div_a}");
        assert_eq!(all.div_a.to_bits(), div_a.to_bits());
        assert!(
            (all.div() - div).abs() < 1e-13 * size,
            "{} {div}",
            all.div()
        );
        for k in 0..3 {
            assert!((all.curl()[k] - curl[k]).abs() < 1e-13 * size, "{k}");
        }
        assert!(D < 2 || curl[2] != 0.0, "{curl:?}");
        assert_eq!(
            all.grad_v.map(|row| row.map(f64::to_bits)),
            grad_v.map(|row| row.map(f64::to_bits)),
            "{}",
            K::NAME
        );
    }

    #[test]
    fn density_sums_are_the_interacting_pairs_and_the_same_bits_on_every_path() {
        // The dispatched path (AVX2 where the CPU has it) and the baseline build give the
        // same bits: the sums of the pairs inside the support, taken one by one, to
        // round-off.
        density_sums_are_the_interacting_pairs::<M4, 3>();
        density_sums_are_the_interacting_pairs::<M5, 1>();
        density_sums_are_the_interacting_pairs::<M6, 2>();
        density_sums_are_the_interacting_pairs::<WendlandC2, 1>();
        density_sums_are_the_interacting_pairs::<WendlandC4, 1>();
        density_sums_are_the_interacting_pairs::<WendlandC4, 3>();
        density_sums_are_the_interacting_pairs::<WendlandC6, 2>();
    }

    #[test]
    fn kernel_scale_is_kernel_terms_to_the_bit() {
        scale_matches_kernel_terms::<M4, 1>();
        scale_matches_kernel_terms::<M4, 3>();
        scale_matches_kernel_terms::<M6, 2>();
        scale_matches_kernel_terms::<WendlandC4, 1>();
        scale_matches_kernel_terms::<WendlandC4, 3>();
    }
}
