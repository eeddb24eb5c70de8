//! The force pass: for each particle a, visit its neighbours (every b with
//! r_ab < R max(h_a, h_b), taken from the step's candidate lists) and add up the pair
//! terms of `hydro` and, in MHD runs, of `mhd`.
//!
//! One gather serves both: the interacting neighbours are found from x and h alone
//! (`blocks::Interacting`), their other inputs copied by field in blocks of 64
//! (`blocks::Columns`), the pair functions evaluated over a block in a loop without
//! branches (`pair_terms`), and the block's terms added in `simd::sum`'s lanes. The
//! magnetic columns and terms are compiled into the MHD instantiation alone.
//!
//! This is a gather loop: rayon splits over a, each a reads its neighbours and writes
//! only itself, so there are no races, and the summation order, fixed by the lists and
//! by `simd::sum`'s lanes, is the same on any number of threads.

mod blocks;
pub mod hydro;
pub mod mhd;

use rayon::prelude::*;

use super::density::KernelScale;
use super::kernel::Kernel;
use super::neighbours::Lists;
use super::pool::Pool;
use super::simd;
use super::space::Space;
pub use blocks::Scratch;
use blocks::{Columns, Rows, Terms, BLOCK};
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
    /// |grad B|, the Frobenius norm of dB_i/dx_j, for the resistivity switch (zero
    /// unless the switch is on).
    pub grad_b: f64,
}

/// The magnetic inputs of the force pass; an empty slice for hydro runs.
pub struct MhdPass<'a> {
    pub input: &'a [MhdIn],
    pub params: &'a MhdParams,
}

/// What every particle's gather reads.
pub struct Pass<'a, const D: usize> {
    pub space: &'a Space<D>,
    /// The largest h of any particle: pairs interact within R hmax at most.
    pub hmax: f64,
    pub lists: &'a Lists<D>,
    pub input: &'a [ForceIn<D>],
    pub diss: &'a Dissipation,
    pub mhd: MhdPass<'a>,
}

/// Computes accelerations and energy rates (and, with `MHD`, the magnetic rates into
/// `mout`) for every `active` particle not held fixed (zero for fixed ones); the
/// outputs of inactive particles (block timesteps) are left as they were. `mout` is
/// empty unless `MHD`.
pub fn compute<const D: usize, K: Kernel, const COND: bool, const MHD: bool>(
    pass: &Pass<D>,
    fixed: &[bool],
    active: &[bool],
    out: &mut [ForceOut<D>],
    mout: &mut [MhdOut],
    scratch: &Pool<Scratch<D>>,
) {
    let one = |s: &mut Scratch<D>, a: usize| {
        if fixed[a] {
            Default::default()
        } else {
            gather::<D, K, COND, MHD>(pass, a, s)
        }
    };
    if MHD {
        out.par_iter_mut()
            .zip(mout.par_iter_mut())
            .enumerate()
            .filter(|(a, _)| active[*a])
            .for_each_init(
                || scratch.lend(),
                |lent, (a, (o, m))| (*o, *m) = one(lent, a),
            );
    } else {
        out.par_iter_mut()
            .enumerate()
            .filter(|(a, _)| active[*a])
            .for_each_init(|| scratch.lend(), |lent, (a, o)| *o = one(lent, a).0);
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

/// Particle a's side of the pair loop, and the run's constants, by value: read through
/// one reference argument, which the compiler knows no store of the loop overlaps (read
/// through references held in it, they could be, and the loop would stay scalar).
struct Own<const D: usize> {
    input: ForceIn<D>,
    field: MhdIn,
    diss: Dissipation,
    mhd: MhdParams,
}

/// The pair terms of particle a with the neighbours at `rows` and in `columns`, in a
/// loop without branches: `hydro::force_pair`, and with `MHD` `mhd::mhd_pair`.
#[inline(always)]
fn pair_terms<const D: usize, K: Kernel, const COND: bool, const MHD: bool>(
    own: &Own<D>,
    rows: &Rows<D>,
    columns: &Columns<D>,
    terms: &mut Terms<D>,
) {
    let pa = &own.input;
    // The bound tells the compiler that j < BLOCK: no bounds checks on the columns.
    for j in 0..columns.len.min(BLOCK) {
        let pb = columns.get(j);
        let dx = std::array::from_fn(|k| rows.dx[k][j]);
        let g = geometry::<D, K>(&dx, rows.r2[j].sqrt(), &pa.scale, &pb.scale);
        let t = hydro::force_pair::<D, COND>(pa, &pb, &g, &own.diss);
        let mut du_dt = t.du_dt;
        if MHD {
            let mb = columns.field.get(j);
            let m = mhd::mhd_pair::<D>(pa, &pb, &own.field, &mb, &g, &own.mhd);
            terms.field.store(j, &m, &g.rhat);
            du_dt += m.du_dt;
        }
        for k in 0..D {
            terms.dv_dt[k][j] = t.dv_dt[k];
        }
        terms.du_dt[j] = du_dt;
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
unsafe fn pair_terms_avx2<const D: usize, K: Kernel, const COND: bool, const MHD: bool>(
    own: &Own<D>,
    rows: &Rows<D>,
    columns: &Columns<D>,
    terms: &mut Terms<D>,
) {
    pair_terms::<D, K, COND, MHD>(own, rows, columns, terms)
}

/// The sums over one particle's neighbours: the interacting ones found
/// (`Interacting::find`), then summed block by block (`Scratch::sum_blocks`) with the
/// pair terms of `pair_terms`, on AVX2 where the CPU has it.
#[inline(always)]
fn gather<const D: usize, K: Kernel, const COND: bool, const MHD: bool>(
    pass: &Pass<D>,
    a: usize,
    s: &mut Scratch<D>,
) -> (ForceOut<D>, MhdOut) {
    let (input, candidates) = (pass.input, pass.lists.of(a));
    let own = Own {
        input: input[a],
        field: if MHD { pass.mhd.input[a] } else { NO_FIELD },
        diss: *pass.diss,
        mhd: *pass.mhd.params,
    };
    // Pairs interact within R max(h_a, h_b), at most R hmax.
    let found = if pass.space.inside_by(&own.input.x, K::RADIUS * pass.hmax) {
        s.found
            .find::<K, true>(pass.space, &own.input, candidates, input)
    } else {
        s.found
            .find::<K, false>(pass.space, &own.input, candidates, input)
    };
    // Only the resistivity switch reads |grad B|.
    let grad_b = MHD && pass.mhd.params.fast_speed > 0.0;
    s.sum_blocks::<MHD>(
        found,
        input,
        pass.mhd.input,
        grad_b,
        |rows, columns, terms| {
            #[cfg(target_arch = "x86_64")]
            if simd::has_avx2() {
                // SAFETY: the CPU supports AVX2, checked just above.
                unsafe { pair_terms_avx2::<D, K, COND, MHD>(&own, rows, columns, terms) };
            } else {
                pair_terms::<D, K, COND, MHD>(&own, rows, columns, terms);
            }
            #[cfg(not(target_arch = "x86_64"))]
            pair_terms::<D, K, COND, MHD>(&own, rows, columns, terms);
        },
    )
}

/// The magnetic inputs of particle a in a hydro run, which its pair loop does not read.
const NO_FIELD: MhdIn = MhdIn {
    v: [0.0; 3],
    b: [0.0; 3],
    psi: 0.0,
    alpha_b: 0.0,
};

#[cfg(test)]
mod tests {
    use super::*;
    use crate::engine::kernel::{WendlandC4, M4};
    use crate::engine::neighbours::{Search, Tree};

    /// The force pass over `input`, with its largest h, and the magnetic inputs `mhd`.
    fn pass_over<'a, const D: usize>(
        space: &'a Space<D>,
        lists: &'a Lists<D>,
        input: &'a [ForceIn<D>],
        diss: &'a Dissipation,
        mhd: MhdPass<'a>,
    ) -> Pass<'a, D> {
        let hmax = input.iter().map(|p| p.h).fold(0.0, f64::max);
        Pass {
            space,
            hmax,
            lists,
            input,
            diss,
            mhd,
        }
    }

    /// The geometry of the pair (a, b) and whether it interacts, one pair at a time.
    fn pair_of<const D: usize, K: Kernel>(
        space: &Space<D>,
        pa: &ForceIn<D>,
        pb: &ForceIn<D>,
    ) -> (bool, Pair<D>) {
        let dx = space.separation(&pa.x, &pb.x);
        let r2 = crate::engine::vec::norm2(&dx);
        let counts = interacts::<K>(r2, pa.h, pb.h);
        let r = if counts { r2.sqrt() } else { 1.0 };
        (counts, geometry::<D, K>(&dx, r, &pa.scale, &pb.scale))
    }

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
        let mut out = vec![ForceOut::<D>::default(); n];
        let no_field = MhdParams::default();
        let pass = pass_over(
            &space,
            &lists,
            &input,
            &diss,
            MhdPass {
                input: &[],
                params: &no_field,
            },
        );
        let hmax = pass.hmax;
        compute::<D, K, true, false>(&pass, &fixed, &active, &mut out, &mut [], &Pool::default());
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
            let own = Own {
                input: input[a],
                field: NO_FIELD,
                diss,
                mhd: MhdParams::default(),
            };
            let (baseline, _) =
                scratch.sum_blocks::<false>(found, &input, &[], false, |rows, columns, terms| {
                    pair_terms::<D, K, true, false>(&own, rows, columns, terms)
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

    /// The magnetic sums of the MHD instantiation against `mhd::mhd_pair` summed pair by
    /// pair over the interacting neighbours (to round-off), and the hydrodynamic sums
    /// against those of the hydro instantiation, to the bit where the magnetic terms add
    /// nothing to them (the accelerations and v_sig).
    fn mhd_sums_are_the_interacting_pairs<const D: usize, K: Kernel>() {
        let n = 300;
        let (space, input, lists) = particles::<D, K>(n);
        let mut rng = crate::rng::Lcg(5);
        let mut next = || rng.next_f64() - 0.5;
        let field: Vec<MhdIn> = (0..n)
            .map(|_| MhdIn {
                v: std::array::from_fn(|_| next()),
                b: std::array::from_fn(|_| next()),
                psi: next(),
                alpha_b: next() + 0.5,
            })
            .collect();
        let params = MhdParams {
            fast_speed: 1.0,
            ..MhdParams::default()
        };
        let diss = Dissipation {
            beta: 2.0,
            alpha_u: 0.0,
        };
        let pass = pass_over(
            &space,
            &lists,
            &input,
            &diss,
            MhdPass {
                input: &field,
                params: &params,
            },
        );
        let (fixed, active) = (vec![false; n], vec![true; n]);
        let mut out = vec![ForceOut::<D>::default(); n];
        let mut mout = vec![MhdOut::default(); n];
        compute::<D, K, false, true>(
            &pass,
            &fixed,
            &active,
            &mut out,
            &mut mout,
            &Pool::default(),
        );
        let mut hydro_out = vec![ForceOut::<D>::default(); n];
        let hydro_pass = Pass {
            mhd: MhdPass {
                input: &[],
                params: &params,
            },
            ..pass
        };
        compute::<D, K, false, false>(
            &hydro_pass,
            &fixed,
            &active,
            &mut hydro_out,
            &mut [],
            &Pool::default(),
        );
        let close = |got: f64, want: f64, size: f64| (got - want).abs() <= 1e-13 * size;
        let mut with_field = 0;
        for a in 0..n {
            assert_eq!(out[a].a, hydro_out[a].a, "{a}");
            assert_eq!(out[a].v_sig, hydro_out[a].v_sig, "{a}");
            let (mut want, mut size) = (MhdOut::default(), MhdOut::default());
            let (mut du, mut du_size) = (0.0, 0.0);
            let (mut grad, mut grad_size) = ([[0.0; 3]; 3], [[0.0f64; 3]; 3]);
            for &b in lists.of(a) {
                let b = b as usize;
                let (counts, g) = pair_of::<D, K>(&space, &input[a], &input[b]);
                if !counts {
                    continue;
                }
                let t = hydro::force_pair::<D, false>(&input[a], &input[b], &g, &diss);
                let m = mhd::mhd_pair(&input[a], &input[b], &field[a], &field[b], &g, &params);
                for i in 0..3 {
                    want.a[i] += m.dv_dt[i];
                    size.a[i] += m.dv_dt[i].abs();
                    want.db_dt[i] += m.db_dt[i];
                    size.db_dt[i] += m.db_dt[i].abs();
                    for k in 0..D {
                        grad[i][k] += m.grad_b_row[i] * g.rhat[k];
                        grad_size[i][k] += (m.grad_b_row[i] * g.rhat[k]).abs();
                    }
                }
                want.div_b += m.div_b;
                size.div_b += m.div_b.abs();
                du += t.du_dt + m.du_dt;
                du_size += t.du_dt.abs() + m.du_dt.abs();
            }
            for i in 0..3 {
                assert!(close(mout[a].a[i], want.a[i], size.a[i]), "{a} {i}");
                assert!(
                    close(mout[a].db_dt[i], want.db_dt[i], size.db_dt[i]),
                    "{a} {i}"
                );
            }
            assert!(close(mout[a].div_b, want.div_b, size.div_b), "{a}");
            assert!(close(out[a].du_dt, du, du_size), "{a}");
            let grad_b = grad.iter().flatten().map(|g| g * g).sum::<f64>().sqrt();
            // The norm moves by at most the norm of its components' round-off.
            let round_off = grad_size
                .iter()
                .flatten()
                .map(|s| s * s)
                .sum::<f64>()
                .sqrt();
            assert!((mout[a].grad_b - grad_b).abs() <= 1e-13 * round_off, "{a}");
            with_field += usize::from(mout[a].grad_b > 0.0 && mout[a].div_b != 0.0);
        }
        // Random positions leave a few particles of the 1D set without a neighbour.
        assert!(with_field > n * 9 / 10, "{with_field}");
    }

    #[test]
    fn mhd_sums_are_the_interacting_pairs_in_the_same_gather() {
        mhd_sums_are_the_interacting_pairs::<3, M4>();
        mhd_sums_are_the_interacting_pairs::<2, WendlandC4>();
        mhd_sums_are_the_interacting_pairs::<1, M4>();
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
