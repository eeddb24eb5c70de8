//! The force pass: for each particle a, visit its neighbours (every b with
//! r_ab < R max(h_a, h_b), taken from the step's candidate lists) and add up the pair
//! terms of `hydro`.
//!
//! This is a gather loop: rayon splits over a, each a reads its neighbours and writes
//! only itself, so there are no races, and the summation order, fixed by the tree's walk
//! (and, in the hydro pass, by `simd::sum`'s lanes), is the same on any number of threads.

pub mod hydro;
pub mod mhd;

use rayon::prelude::*;

use super::density::KernelScale;
use super::kernel::Kernel;
use super::neighbours::Lists;
use super::pool::{column, Pool};
use super::simd;
use super::space::Space;
use hydro::{Dissipation, ForceIn, Pair};
use mhd::{MhdIn, MhdParams};

/// What the force pass leaves for each particle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ForceOut<const D: usize> {
    pub a: [f64; D],
    pub du_dt: f64,
    /// Largest pair signal speed, for the Courant condition.
    pub v_sig: f64,
}

impl<const D: usize> Default for ForceOut<D> {
    fn default() -> Self {
        ForceOut {
            a: [0.0; D],
            du_dt: 0.0,
            v_sig: 0.0,
        }
    }
}

/// What the MHD instantiation of the force pass leaves for each particle.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct MhdOut {
    /// Magnetic acceleration (3 components; those beyond D move the 1.5D/2.5D velocity).
    pub a: [f64; 3],
    pub db_dt: [f64; 3],
    pub div_b: f64,
    /// |grad B|, the Frobenius norm of dB_i/dx_j, for the resistivity switch.
    pub grad_b: f64,
}

/// The magnetic inputs of the force pass; empty slices for hydro runs.
pub struct MhdPass<'a> {
    pub input: &'a [MhdIn],
    pub params: &'a MhdParams,
}

/// Computes accelerations and energy rates (and, with `MHD`, the magnetic rates) for
/// every `active` particle not held fixed (zero for fixed ones); the outputs of inactive
/// particles (block timesteps) are left as they were. `mout` is empty unless `MHD`.
/// `hmax` bounds every particle's h.
#[allow(clippy::too_many_arguments)]
pub fn compute<const D: usize, K: Kernel, const COND: bool, const MHD: bool>(
    space: &Space<D>,
    hmax: f64,
    lists: &Lists<D>,
    input: &[ForceIn<D>],
    fixed: &[bool],
    active: &[bool],
    diss: &Dissipation,
    mhd: &MhdPass,
    out: &mut [ForceOut<D>],
    mout: &mut [MhdOut],
    scratch: &Pool<Scratch<D>>,
) {
    if MHD {
        out.par_iter_mut()
            .zip(mout.par_iter_mut())
            .enumerate()
            .filter(|(a, _)| active[*a])
            .for_each(|(a, (o, m))| {
                (*o, *m) = if fixed[a] {
                    Default::default()
                } else {
                    gather_mhd::<D, K, COND>(a, space, lists, input, diss, mhd)
                }
            });
    } else {
        out.par_iter_mut()
            .enumerate()
            .filter(|(a, _)| active[*a])
            .for_each_init(
                || scratch.lend(),
                |lent, (a, o)| {
                    *o = if fixed[a] {
                        ForceOut::default()
                    } else {
                        gather_hydro::<D, K, COND>(a, space, hmax, lists.of(a), input, diss, lent)
                    }
                },
            );
    }
}

/// Whether the pair at squared separation `r2` interacts: r_ab < R max(h_a, h_b), and b
/// not at a's own position.
#[inline(always)]
pub fn interacts<K: Kernel>(r2: f64, ha: f64, hb: f64) -> bool {
    let reach = K::RADIUS * ha.max(hb);
    !(r2 >= reach * reach || r2 == 0.0)
}

/// The geometry of a pair at separation `dx` (a - b) and distance `r > 0`: one reciprocal
/// of r for the D components of the unit vector.
#[inline(always)]
fn geometry<const D: usize, K: Kernel>(
    dx: &[f64; D],
    r: f64,
    sa: &KernelScale,
    sb: &KernelScale,
) -> Pair<D> {
    let rinv = 1.0 / r;
    Pair {
        rhat: dx.map(|c| c * rinv),
        f_a: sa.dw_dr::<D, K>(r),
        f_b: sb.dw_dr::<D, K>(r),
    }
}

/// The geometry of the pair (a, b) and whether it interacts (`interacts`). For a pair
/// that does not, r is taken as 1 so that the terms stay finite: they are then discarded.
#[inline(always)]
fn pair_of<const D: usize, K: Kernel>(
    space: &Space<D>,
    pa: &ForceIn<D>,
    pb: &ForceIn<D>,
) -> (bool, Pair<D>) {
    let dx = space.separation(&pa.x, &pb.x);
    let r2 = super::vec::norm2(&dx);
    let counts = interacts::<K>(r2, pa.h, pb.h);
    let r = if counts { r2.sqrt() } else { 1.0 };
    (counts, geometry::<D, K>(&dx, r, &pa.scale, &pb.scale))
}

/// m, rho, pressure, cs, u, alpha, 1/(Omega rho^2), 1/h, sigma/h^d: the scalar fields of
/// `ForceIn` that the pair terms read, as `Columns` holds them.
const SCALARS: usize = 9;

/// Neighbours per block of the hydro sums. Every field that `Columns::load` copies sits at
/// a fixed offset from one address, so that its stores need no column pointers (one
/// growable column per field needs more pointers than there are registers, reloaded every
/// row; `Interacting::find` writes D + 2 growable columns, which fit). A multiple of
/// `simd::sum`'s lanes, so that sums carried from block to block are those of one sum
/// over all the terms.
const BLOCK: usize = 64;
const _: () = assert!(
    BLOCK.is_multiple_of(simd::LANES),
    "blocks must hold whole lanes"
);

/// A job's working space for the hydro sums of a particle (lent from the engine's pool):
/// its interacting neighbours, a block of their inputs copied out by field, and the pair
/// terms the pair loop leaves.
pub struct Scratch<const D: usize> {
    found: Interacting<D>,
    columns: Box<Columns<D>>,
    terms: Box<Terms<D>>,
}

impl<const D: usize> Default for Scratch<D> {
    fn default() -> Self {
        Scratch {
            found: Interacting::default(),
            columns: Box::new(Columns {
                v: [[0.0; BLOCK]; D],
                scalars: [[0.0; BLOCK]; SCALARS],
                len: 0,
            }),
            terms: Box::new(Terms {
                dv_dt: [[0.0; BLOCK]; D],
                du_dt: [0.0; BLOCK],
                v_sig: [0.0; BLOCK],
            }),
        }
    }
}

impl<const D: usize> Scratch<D> {
    /// The sums over the `found` interacting rows of `Interacting::find`, block by block:
    /// their inputs copied by field (`Columns::load`), the pair terms by `pair_loop`, then
    /// the block's terms added in `simd::sum`'s order.
    #[inline(always)]
    fn sum_blocks(
        &mut self,
        found: usize,
        input: &[ForceIn<D>],
        mut pair_loop: impl FnMut(&Rows<D>, &Columns<D>, &mut Terms<D>),
    ) -> ForceOut<D> {
        let mut sums = Sums::default();
        for start in (0..found).step_by(BLOCK) {
            self.columns
                .load(&self.found, start..found.min(start + BLOCK), input);
            pair_loop(&self.found.rows(start), &self.columns, &mut self.terms);
            sums.add(&self.terms, self.columns.len);
        }
        sums.total()
    }
}

/// The pair terms of a block by field (`ForceTerm`'s fields as columns), so that the
/// pair loop's stores and the sums' loads are of contiguous memory.
struct Terms<const D: usize> {
    dv_dt: [[f64; BLOCK]; D],
    du_dt: [f64; BLOCK],
    v_sig: [f64; BLOCK],
}

/// The inputs of up to `BLOCK` interacting neighbours of one particle a by field
/// (structure of arrays), so that the pair loop reads contiguous columns and vectorises.
/// Their separations are read where `Interacting` left them (`Rows`).
struct Columns<const D: usize> {
    v: [[f64; BLOCK]; D],
    /// The scalar fields, in the order of `SCALARS`.
    scalars: [[f64; BLOCK]; SCALARS],
    /// How many neighbours the block holds.
    len: usize,
}

/// The candidates of one particle a that interact with it, in the candidates' order:
/// their indices and separations from a by field. The columns grow to whole blocks of
/// the longest list seen and never shrink, so that every block is a fixed-size array.
struct Interacting<const D: usize> {
    index: Vec<u32>,
    /// x_a - x_b, the minimum image: positions enter the pair terms only through it.
    dx: [Vec<f64>; D],
    r2: Vec<f64>,
}

/// One block of `Interacting`'s separations, as the pair loop reads them.
struct Rows<'a, const D: usize> {
    dx: [&'a [f64; BLOCK]; D],
    r2: &'a [f64; BLOCK],
}

impl<const D: usize> Default for Interacting<D> {
    fn default() -> Self {
        Interacting {
            index: column(),
            dx: std::array::from_fn(|_| column()),
            r2: column(),
        }
    }
}

impl<const D: usize> Interacting<D> {
    /// Keeps those of `candidates` that interact with `pa` and returns how many: each
    /// candidate's index, separation and r^2 are written at the next free row, and the
    /// row is kept only if the pair interacts, with no branch on which ones do. About a
    /// fifth of the lists' candidates do not: the lists reach 1.1 R max(h_a, h_b) with the
    /// h and positions of their build (this step's start, or an earlier step's where a
    /// leaf kept its lists), the pairs R max(h_a, h_b) with the new. Only the candidates'
    /// x and h are read here; the other inputs are copied for the rows kept alone
    /// (`Columns::load`).
    ///
    /// With `PLAIN` the separations are plain differences, which `Space::inside_by`
    /// allows for a particle far enough from the periodic faces; otherwise the rounded
    /// minimum image, which has no comparison to mispredict and whose bits are
    /// `Space::separation`'s for every pair that interacts (closer than R hmax, which
    /// `Engine::check_support` keeps below half a period; the two could differ only
    /// within rounding of half a period).
    #[inline(always)]
    fn find<K: Kernel, const PLAIN: bool>(
        &mut self,
        space: &Space<D>,
        pa: &ForceIn<D>,
        candidates: &[u32],
        input: &[ForceIn<D>],
    ) -> usize {
        // Inside `simd::wide`, so that the rounding is one instruction, not a call.
        simd::wide(
            #[inline(always)]
            || {
                let n = candidates.len();
                let whole = n.next_multiple_of(BLOCK);
                if self.r2.len() < whole {
                    self.index.resize(whole, 0);
                    for column in self.dx.iter_mut().chain([&mut self.r2]) {
                        column.resize(whole, 0.0);
                    }
                }
                // Slices of length n, so that one test of the row bounds every store.
                let (index, r2s) = (&mut self.index[..n], &mut self.r2[..n]);
                let dxs = self.dx.each_mut().map(|column| &mut column[..n]);
                let mut row = 0;
                for &b in candidates {
                    let p = &input[b as usize];
                    let dx = if PLAIN {
                        super::vec::sub(&pa.x, &p.x)
                    } else {
                        space.separation_rounded(&pa.x, &p.x)
                    };
                    let r2 = super::vec::norm2(&dx);
                    // At most one row per candidate read: row < n.
                    assert!(row < n);
                    index[row] = b;
                    for k in 0..D {
                        dxs[k][row] = dx[k];
                    }
                    r2s[row] = r2;
                    row += usize::from(interacts::<K>(r2, pa.h, p.h));
                }
                row
            },
        )
    }

    /// The block of separations from row `start`, a multiple of `BLOCK` below the
    /// number found.
    #[inline(always)]
    fn rows(&self, start: usize) -> Rows<'_, D> {
        fn block(column: &[f64], start: usize) -> &[f64; BLOCK] {
            column[start..start + BLOCK]
                .try_into()
                .expect("a block of BLOCK rows")
        }
        Rows {
            dx: self.dx.each_ref().map(|column| block(column, start)),
            r2: block(&self.r2, start),
        }
    }
}

impl<const D: usize> Columns<D> {
    /// Copies into the block the inputs of the interacting neighbours `rows` of `found`
    /// (at most `BLOCK` of them).
    #[inline(always)]
    fn load(&mut self, found: &Interacting<D>, rows: std::ops::Range<usize>, input: &[ForceIn<D>]) {
        let len = rows.len();
        for (row, &b) in found.index[rows].iter().enumerate() {
            let p = &input[b as usize];
            for k in 0..D {
                self.v[k][row] = p.v[k];
            }
            let fields = [
                p.m,
                p.rho,
                p.pressure,
                p.cs,
                p.u,
                p.alpha,
                p.inv_omega_rho2,
                p.scale.hinv,
                p.scale.w_scale,
            ];
            for (column, value) in self.scalars.iter_mut().zip(fields) {
                column[row] = value;
            }
        }
        self.len = len;
    }

    /// Neighbour j's inputs (but `x` and `h`, which the pair terms do not read).
    #[inline(always)]
    fn get(&self, j: usize) -> ForceIn<D> {
        let f = &self.scalars;
        ForceIn {
            x: [0.0; D],
            v: std::array::from_fn(|k| self.v[k][j]),
            m: f[0][j],
            h: 0.0,
            rho: f[1][j],
            pressure: f[2][j],
            cs: f[3][j],
            u: f[4][j],
            alpha: f[5][j],
            inv_omega_rho2: f[6][j],
            scale: KernelScale {
                hinv: f[7][j],
                w_scale: f[8][j],
            },
        }
    }
}

/// The pair terms of particle `pa` with the neighbours at `rows` and in `columns`, in a
/// loop without branches.
#[inline(always)]
fn pair_terms<const D: usize, K: Kernel, const COND: bool>(
    pa: &ForceIn<D>,
    diss: &Dissipation,
    rows: &Rows<D>,
    columns: &Columns<D>,
    terms: &mut Terms<D>,
) {
    // The bound tells the compiler that j < BLOCK: no bounds checks on the columns.
    for j in 0..columns.len.min(BLOCK) {
        let pb = columns.get(j);
        let dx = std::array::from_fn(|k| rows.dx[k][j]);
        let g = geometry::<D, K>(&dx, rows.r2[j].sqrt(), &pa.scale, &pb.scale);
        let t = hydro::force_pair::<D, COND>(pa, &pb, &g, diss);
        for k in 0..D {
            terms.dv_dt[k][j] = t.dv_dt[k];
        }
        terms.du_dt[j] = t.du_dt;
        terms.v_sig[j] = t.v_sig;
    }
}

/// `pair_terms` compiled for AVX2, as a function of its own rather than inside
/// `simd::wide`: inlined into the pass, the loop stays scalar, the compiler unable to
/// see that the terms do not overlap the columns (they all hang off one scratch); as
/// arguments of a function that is not inlined, they are known apart, and the loop
/// vectorises.
///
/// # Safety
/// The CPU must support AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline(never)]
unsafe fn pair_terms_avx2<const D: usize, K: Kernel, const COND: bool>(
    pa: &ForceIn<D>,
    diss: &Dissipation,
    rows: &Rows<D>,
    columns: &Columns<D>,
    terms: &mut Terms<D>,
) {
    pair_terms::<D, K, COND>(pa, diss, rows, columns, terms)
}

/// The hydrodynamic sums over one particle's neighbours: the interacting ones found
/// (`Interacting::find`), then summed block by block (`Scratch::sum_blocks`) with the
/// pair terms of `pair_terms`, on AVX2 where the CPU has it.
#[inline(always)]
fn gather_hydro<const D: usize, K: Kernel, const COND: bool>(
    a: usize,
    space: &Space<D>,
    hmax: f64,
    candidates: &[u32],
    input: &[ForceIn<D>],
    diss: &Dissipation,
    s: &mut Scratch<D>,
) -> ForceOut<D> {
    let pa = &input[a];
    // Pairs interact within R max(h_a, h_b), at most R hmax.
    let found = if space.inside_by(&pa.x, K::RADIUS * hmax) {
        s.found.find::<K, true>(space, pa, candidates, input)
    } else {
        s.found.find::<K, false>(space, pa, candidates, input)
    };
    s.sum_blocks(found, input, |rows, columns, terms| {
        #[cfg(target_arch = "x86_64")]
        if simd::has_avx2() {
            // SAFETY: the CPU supports AVX2, checked just above.
            unsafe { pair_terms_avx2::<D, K, COND>(pa, diss, rows, columns, terms) };
        } else {
            pair_terms::<D, K, COND>(pa, diss, rows, columns, terms);
        }
        #[cfg(not(target_arch = "x86_64"))]
        pair_terms::<D, K, COND>(pa, diss, rows, columns, terms);
    })
}

/// The sums of one particle's pair terms, block by block, in `simd::sum`'s order.
struct Sums<const D: usize> {
    a: [simd::Sum; D],
    du_dt: simd::Sum,
    v_sig: f64,
}

impl<const D: usize> Default for Sums<D> {
    fn default() -> Self {
        Sums {
            a: [simd::Sum::default(); D],
            du_dt: simd::Sum::default(),
            v_sig: 0.0,
        }
    }
}

impl<const D: usize> Sums<D> {
    /// Adds the first `len` terms of a block: all but the last block must be full
    /// (`BLOCK`).
    fn add(&mut self, terms: &Terms<D>, len: usize) {
        for k in 0..D {
            self.a[k].add_of(&terms.dv_dt[k][..len], |t| *t);
        }
        self.du_dt.add_of(&terms.du_dt[..len], |t| *t);
        // The largest is the same in any order.
        self.v_sig = terms.v_sig[..len]
            .iter()
            .fold(self.v_sig, |m, &t| if t > m { t } else { m });
    }

    fn total(&self) -> ForceOut<D> {
        ForceOut {
            a: self.a.map(|s| s.total()),
            du_dt: self.du_dt.total(),
            v_sig: self.v_sig,
        }
    }
}

/// The hydrodynamic and magnetic sums over one particle's neighbours.
#[inline(always)]
fn gather_mhd<const D: usize, K: Kernel, const COND: bool>(
    a: usize,
    space: &Space<D>,
    lists: &Lists<D>,
    input: &[ForceIn<D>],
    diss: &Dissipation,
    mhd: &MhdPass,
) -> (ForceOut<D>, MhdOut) {
    let mut acc = ForceOut::<D>::default();
    let mut macc = MhdOut::default();
    let pa = &input[a];
    let mut grad_b = [[0.0; 3]; 3];
    for &b in lists.of(a) {
        let b = b as usize;
        let pb = &input[b];
        let (counts, g) = pair_of::<D, K>(space, pa, pb);
        if !counts {
            continue;
        }
        let t = hydro::force_pair::<D, COND>(pa, pb, &g, diss);
        for k in 0..D {
            acc.a[k] += t.dv_dt[k];
        }
        acc.du_dt += t.du_dt;
        acc.v_sig = acc.v_sig.max(t.v_sig);
        let m = mhd::mhd_pair::<D>(pa, pb, &mhd.input[a], &mhd.input[b], &g, mhd.params);
        for k in 0..3 {
            macc.a[k] += m.dv_dt[k];
            macc.db_dt[k] += m.db_dt[k];
        }
        // Only the resistivity switch reads |grad B|: a branch on a run constant,
        // the same way for every pair of the run.
        if mhd.params.fast_speed > 0.0 {
            for k in 0..3 {
                for l in 0..D {
                    grad_b[k][l] += m.grad_b_row[k] * g.rhat[l];
                }
            }
        }
        acc.du_dt += m.du_dt;
        macc.div_b += m.div_b;
    }
    macc.grad_b = grad_b.iter().flatten().map(|g| g * g).sum::<f64>().sqrt();
    (acc, macc)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::engine::kernel::{WendlandC4, M4};
    use crate::engine::neighbours::{Search, Tree};

    /// A jittered periodic box of particles with varied h, velocities and pressures.
    fn particles<const D: usize, K: Kernel>(n: usize) -> (Space<D>, Vec<ForceIn<D>>, Lists<D>) {
        let space = Space::<D>::new([0.0; D], [1.0; D], [true; D]);
        let mut rng = crate::rng::Lcg(11);
        let mut next = || rng.next_f64();
        let spacing = (1.0 / n as f64).powf(1.0 / D as f64);
        let input: Vec<ForceIn<D>> = (0..n)
            .map(|_| {
                let h = 1.2 * spacing * (0.8 + 0.4 * next());
                let rho = 1.0 + next();
                ForceIn {
                    x: std::array::from_fn(|_| next()),
                    v: std::array::from_fn(|_| next() - 0.5),
                    m: 1.0 / n as f64,
                    h,
                    rho,
                    pressure: 0.5 + next(),
                    cs: 1.0 + next(),
                    u: 1.0 + next(),
                    alpha: next(),
                    inv_omega_rho2: 1.0 / (rho * rho * (0.9 + 0.2 * next())),
                    scale: KernelScale::new::<D, K>(h),
                }
            })
            .collect();
        let x: Vec<[f64; D]> = input.iter().map(|p| p.x).collect();
        let h: Vec<f64> = input.iter().map(|p| p.h).collect();
        let mut tree = Tree::default();
        tree.build(&x, &h);
        let mut lists = Lists::default();
        let search = Search::new(&tree, &space, &x, &h);
        lists.build(search, 1.1 * K::RADIUS);
        (space, input, lists)
    }

    fn hydro_sums_are_the_interacting_pairs<const D: usize, K: Kernel>() {
        let n = 400;
        let (space, input, lists) = particles::<D, K>(n);
        let diss = Dissipation {
            beta: 2.0,
            alpha_u: 1.0,
        };
        let mut fixed = vec![false; n];
        fixed[3] = true;
        let active = vec![true; n];
        let no_mhd = MhdPass {
            input: &[],
            params: &MhdParams::default(),
        };
        let mut out = vec![ForceOut::<D>::default(); n];
        let hmax = input.iter().map(|p| p.h).fold(0.0, f64::max);
        compute::<D, K, true, false>(
            &space,
            hmax,
            &lists,
            &input,
            &fixed,
            &active,
            &diss,
            &no_mhd,
            &mut out,
            &mut [],
            &Pool::default(),
        );
        let bits = |o: &ForceOut<D>| (o.a.map(f64::to_bits), o.du_dt.to_bits(), o.v_sig.to_bits());
        let mut scratch = Scratch::default();
        let (mut pairs, mut candidates, mut blocks, mut plain) = (0, 0, 0, 0);
        for a in 0..n {
            plain += usize::from(space.inside_by(&input[a].x, K::RADIUS * hmax));
            if fixed[a] {
                assert_eq!(bits(&out[a]), bits(&ForceOut::default()));
                continue;
            }
            // The interacting pairs summed one by one, with a branch, and the sums of
            // the terms' magnitudes, which bound the round-off of any order; and the
            // terms themselves, for their sums in `simd::sum`'s order.
            let mut want = ForceOut::<D>::default();
            let mut magnitude = ForceOut::<D>::default();
            let (mut dv_dt, mut du_dt) = ([(); D].map(|_| Vec::new()), Vec::new());
            candidates += lists.of(a).len();
            let mut interacting = Vec::new();
            for &b in lists.of(a) {
                let pb = &input[b as usize];
                let (counts, g) = pair_of::<D, K>(&space, &input[a], pb);
                if counts {
                    let t = hydro::force_pair::<D, true>(&input[a], pb, &g, &diss);
                    for k in 0..D {
                        want.a[k] += t.dv_dt[k];
                        magnitude.a[k] += t.dv_dt[k].abs();
                        dv_dt[k].push(t.dv_dt[k]);
                    }
                    du_dt.push(t.du_dt);
                    want.du_dt += t.du_dt;
                    magnitude.du_dt += t.du_dt.abs();
                    want.v_sig = want.v_sig.max(t.v_sig);
                    interacting.push(b);
                }
            }
            // The lanes of `simd::sum` add in another order: round-off.
            let close = |got: f64, want: f64, size: f64| (got - want).abs() <= 1e-14 * size;
            for k in 0..D {
                assert!(close(out[a].a[k], want.a[k], magnitude.a[k]), "{a} {k}");
            }
            assert!(close(out[a].du_dt, want.du_dt, magnitude.du_dt), "{a}");
            assert_eq!(out[a].v_sig, want.v_sig);
            // Summed block by block, the pass gives the bits of one sum over all the
            // terms, whatever the blocks' size.
            let lanes = ForceOut {
                a: dv_dt.each_ref().map(|terms| simd::sum(terms)),
                du_dt: simd::sum(&du_dt),
                v_sig: want.v_sig,
            };
            assert_eq!(bits(&lanes), bits(&out[a]), "{} {a}", K::NAME);
            pairs += interacting.len();
            // The interacting pairs alone are kept, in the list's order, with the bits of
            // `Space::separation`; then the baseline build of the pair loop, with minimum
            // images for every pair, gives the dispatched pass's bits (plain differences
            // where the pass may take them).
            let found = scratch
                .found
                .find::<K, false>(&space, &input[a], lists.of(a), &input);
            assert_eq!(scratch.found.index[..found], interacting, "{a}");
            for (row, &b) in interacting.iter().enumerate() {
                let dx = space.separation(&input[a].x, &input[b as usize].x);
                for k in 0..D {
                    assert_eq!(
                        scratch.found.dx[k][row].to_bits(),
                        dx[k].to_bits(),
                        "{a} {b}"
                    );
                }
            }
            let baseline = scratch.sum_blocks(found, &input, |rows, columns, terms| {
                pair_terms::<D, K, true>(&input[a], &diss, rows, columns, terms)
            });
            assert_eq!(bits(&baseline), bits(&out[a]), "{} {a}", K::NAME);
            blocks += found.div_ceil(BLOCK);
        }
        // Some particles have more neighbours than a block holds.
        assert!(D < 3 || blocks > n, "{blocks}");
        // In 1D and 2D the supports are small enough against the box for some particles
        // to take plain differences (in 3D none do).
        assert!(D == 3 || plain > n / 4, "{plain}");
        // The lists hold pairs outside the support too, which must add nothing.
        assert!(pairs > 4 * n && pairs < candidates, "{pairs} {candidates}");
    }

    #[test]
    fn hydro_sums_are_the_interacting_pairs_and_the_same_bits_on_every_path() {
        // The dispatched pass (AVX2 where the CPU has it) and the baseline build of its
        // pair loop give the same bits: the sums of the interacting pairs, taken one by
        // one, to round-off.
        hydro_sums_are_the_interacting_pairs::<3, M4>();
        hydro_sums_are_the_interacting_pairs::<2, WendlandC4>();
        hydro_sums_are_the_interacting_pairs::<1, M4>();
    }
}
