//! The force gather's working space for one particle a: its interacting neighbours
//! (`Interacting`), a block of their inputs copied out by field (`Columns`), the pair
//! terms the pair loop leaves by field (`Terms`) and their sums (`Sums`). Every field is
//! a named column of `BLOCK` rows, so that the pair loop reads and writes contiguous
//! memory and vectorises; the magnetic columns are filled and read by the MHD
//! instantiation alone.

use super::hydro::ForceIn;
use super::mhd::{MhdIn, MhdTerm};
use super::{interacts, ForceOut, MhdOut};
use crate::engine::density::KernelScale;
use crate::engine::kernel::Kernel;
use crate::engine::pool::column;
use crate::engine::simd::{self, Sum};
use crate::engine::space::Space;

/// Neighbours per block. Every column that `Columns::load` writes sits at a fixed offset
/// from one address, so that its stores need no column pointers (one growable column per
/// field needs more pointers than there are registers, reloaded every row;
/// `Interacting::find` writes D + 2 growable columns, which fit). A multiple of
/// `simd::sum`'s lanes, so that sums carried from block to block are those of one sum
/// over all the terms.
pub const BLOCK: usize = 64;
const _: () = assert!(
    BLOCK.is_multiple_of(simd::LANES),
    "blocks must hold whole lanes"
);

/// One column of a block.
pub type Col = [f64; BLOCK];

/// A job's working space for the sums of a particle (lent from the engine's pool).
pub struct Scratch<const D: usize> {
    pub(super) found: Interacting<D>,
    pub(super) columns: Box<Columns<D>>,
    pub(super) terms: Box<Terms<D>>,
}

impl<const D: usize> Default for Scratch<D> {
    fn default() -> Self {
        Scratch {
            found: Interacting::default(),
            columns: Box::new(Columns::default()),
            terms: Box::new(Terms::default()),
        }
    }
}

impl<const D: usize> Scratch<D> {
    /// The sums over the `found` interacting rows of `Interacting::find`, block by block:
    /// their inputs copied by field (`Columns::load`, with the magnetic ones if `MHD`),
    /// the pair terms by `pair_loop`, then the block's terms added in `simd::sum`'s order
    /// (with the gradient of B if `grad_b`).
    #[inline(always)]
    pub(super) fn sum_blocks<const MHD: bool>(
        &mut self,
        found: usize,
        input: &[ForceIn<D>],
        field: &[MhdIn],
        grad_b: bool,
        mut pair_loop: impl FnMut(&Rows<D>, &Columns<D>, &mut Terms<D>),
    ) -> (ForceOut<D>, MhdOut) {
        let mut sums = Sums::default();
        for start in (0..found).step_by(BLOCK) {
            let rows = start..found.min(start + BLOCK);
            self.columns.load(&self.found.index[rows.clone()], input);
            if MHD {
                self.columns.field.load(&self.found.index[rows], field);
            }
            pair_loop(&self.found.rows(start), &self.columns, &mut self.terms);
            sums.add::<MHD>(&self.terms, self.columns.len, grad_b);
        }
        sums.total()
    }
}

/// The candidates of one particle a that interact with it, in the candidates' order:
/// their indices and separations from a by field. The columns grow to whole blocks of
/// the longest list seen and never shrink, so that every block is a fixed-size array.
pub struct Interacting<const D: usize> {
    pub(super) index: Vec<u32>,
    /// x_a - x_b, the minimum image: positions enter the pair terms only through it.
    pub(super) dx: [Vec<f64>; D],
    pub(super) r2: Vec<f64>,
}

/// One block of `Interacting`'s separations, as the pair loop reads them.
pub struct Rows<'a, const D: usize> {
    pub dx: [&'a Col; D],
    pub r2: &'a Col,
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
    pub(super) fn find<K: Kernel, const PLAIN: bool>(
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
                        crate::engine::vec::sub(&pa.x, &p.x)
                    } else {
                        space.separation_rounded(&pa.x, &p.x)
                    };
                    let r2 = crate::engine::vec::norm2(&dx);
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
    pub(super) fn rows(&self, start: usize) -> Rows<'_, D> {
        fn block(column: &[f64], start: usize) -> &Col {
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

/// The inputs of up to `BLOCK` interacting neighbours of one particle a by field
/// (structure of arrays): the fields of `ForceIn` that the pair terms read (not x and
/// h, which enter through `Rows`), and in MHD runs those of `MhdIn`.
pub struct Columns<const D: usize> {
    v: [Col; D],
    m: Col,
    rho: Col,
    pressure: Col,
    cs: Col,
    u: Col,
    alpha: Col,
    inv_omega_rho2: Col,
    hinv: Col,
    w_scale: Col,
    pub(super) field: FieldColumns,
    /// How many neighbours the block holds.
    pub len: usize,
}

impl<const D: usize> Default for Columns<D> {
    fn default() -> Self {
        let col = [0.0; BLOCK];
        Columns {
            v: [col; D],
            m: col,
            rho: col,
            pressure: col,
            cs: col,
            u: col,
            alpha: col,
            inv_omega_rho2: col,
            hinv: col,
            w_scale: col,
            field: FieldColumns::default(),
            len: 0,
        }
    }
}

impl<const D: usize> Columns<D> {
    /// Copies into the block the inputs of the neighbours `index` (at most `BLOCK`).
    #[inline(always)]
    fn load(&mut self, index: &[u32], input: &[ForceIn<D>]) {
        for (row, &b) in index.iter().enumerate() {
            let p = &input[b as usize];
            for k in 0..D {
                self.v[k][row] = p.v[k];
            }
            self.m[row] = p.m;
            self.rho[row] = p.rho;
            self.pressure[row] = p.pressure;
            self.cs[row] = p.cs;
            self.u[row] = p.u;
            self.alpha[row] = p.alpha;
            self.inv_omega_rho2[row] = p.inv_omega_rho2;
            self.hinv[row] = p.scale.hinv;
            self.w_scale[row] = p.scale.w_scale;
        }
        self.len = index.len();
    }

    /// Neighbour j's inputs (but `x` and `h`, which the pair terms do not read).
    #[inline(always)]
    pub fn get(&self, j: usize) -> ForceIn<D> {
        ForceIn {
            x: [0.0; D],
            v: std::array::from_fn(|k| self.v[k][j]),
            m: self.m[j],
            h: 0.0,
            rho: self.rho[j],
            pressure: self.pressure[j],
            cs: self.cs[j],
            u: self.u[j],
            alpha: self.alpha[j],
            inv_omega_rho2: self.inv_omega_rho2[j],
            scale: KernelScale {
                hinv: self.hinv[j],
                w_scale: self.w_scale[j],
            },
        }
    }
}

/// The magnetic inputs of a block's neighbours, by field of `MhdIn`.
pub struct FieldColumns {
    v: [Col; 3],
    b: [Col; 3],
    psi: Col,
    alpha_b: Col,
}

impl Default for FieldColumns {
    fn default() -> Self {
        let col = [0.0; BLOCK];
        FieldColumns {
            v: [col; 3],
            b: [col; 3],
            psi: col,
            alpha_b: col,
        }
    }
}

impl FieldColumns {
    #[inline(always)]
    fn load(&mut self, index: &[u32], field: &[MhdIn]) {
        for (row, &b) in index.iter().enumerate() {
            let p = &field[b as usize];
            for k in 0..3 {
                self.v[k][row] = p.v[k];
                self.b[k][row] = p.b[k];
            }
            self.psi[row] = p.psi;
            self.alpha_b[row] = p.alpha_b;
        }
    }

    /// Neighbour j's magnetic inputs.
    #[inline(always)]
    pub fn get(&self, j: usize) -> MhdIn {
        MhdIn {
            v: std::array::from_fn(|k| self.v[k][j]),
            b: std::array::from_fn(|k| self.b[k][j]),
            psi: self.psi[j],
            alpha_b: self.alpha_b[j],
        }
    }
}

/// The pair terms of a block by field (`ForceTerm`'s and, in MHD runs, `MhdTerm`'s), so
/// that the pair loop's stores and the sums' loads are of contiguous memory.
pub struct Terms<const D: usize> {
    pub dv_dt: [Col; D],
    /// The hydrodynamic rate and, in MHD runs, the resistive heating.
    pub du_dt: Col,
    pub v_sig: Col,
    pub field: FieldTerms<D>,
}

impl<const D: usize> Default for Terms<D> {
    fn default() -> Self {
        let col = [0.0; BLOCK];
        Terms {
            dv_dt: [col; D],
            du_dt: col,
            v_sig: col,
            field: FieldTerms {
                dv_dt: [col; 3],
                db_dt: [col; 3],
                div_b: col,
                grad_b: [[col; D]; 3],
            },
        }
    }
}

/// The magnetic terms of a block by field.
pub struct FieldTerms<const D: usize> {
    dv_dt: [Col; 3],
    db_dt: [Col; 3],
    div_b: Col,
    /// Row j's share of dB_i/dx_k, `grad_b_row[i] * r_hat[k]`.
    grad_b: [[Col; D]; 3],
}

impl<const D: usize> FieldTerms<D> {
    /// Stores pair j's magnetic terms, with the direction `rhat` of the pair.
    #[inline(always)]
    pub fn store(&mut self, j: usize, t: &MhdTerm, rhat: &[f64; D]) {
        for i in 0..3 {
            self.dv_dt[i][j] = t.dv_dt[i];
            self.db_dt[i][j] = t.db_dt[i];
            for k in 0..D {
                self.grad_b[i][k][j] = t.grad_b_row[i] * rhat[k];
            }
        }
        self.div_b[j] = t.div_b;
    }
}

/// The sums of one particle's pair terms, block by block, in `simd::sum`'s order.
struct Sums<const D: usize> {
    a: [Sum; D],
    du_dt: Sum,
    v_sig: f64,
    field_a: [Sum; 3],
    db_dt: [Sum; 3],
    div_b: Sum,
    grad_b: [[Sum; D]; 3],
}

impl<const D: usize> Default for Sums<D> {
    fn default() -> Self {
        let s = Sum::default();
        Sums {
            a: [s; D],
            du_dt: s,
            v_sig: 0.0,
            field_a: [s; 3],
            db_dt: [s; 3],
            div_b: s,
            grad_b: [[s; D]; 3],
        }
    }
}

impl<const D: usize> Sums<D> {
    /// Adds the first `len` terms of a block: all but the last block must be full
    /// (`BLOCK`). The magnetic terms with `MHD`, their gradient of B with `grad_b`.
    #[inline(always)]
    fn add<const MHD: bool>(&mut self, terms: &Terms<D>, len: usize, grad_b: bool) {
        let add = |s: &mut Sum, col: &Col| s.add_of(&col[..len], |t| *t);
        for k in 0..D {
            add(&mut self.a[k], &terms.dv_dt[k]);
        }
        add(&mut self.du_dt, &terms.du_dt);
        // The largest is the same in any order.
        self.v_sig = terms.v_sig[..len]
            .iter()
            .fold(self.v_sig, |m, &t| if t > m { t } else { m });
        if !MHD {
            return;
        }
        let f = &terms.field;
        for i in 0..3 {
            add(&mut self.field_a[i], &f.dv_dt[i]);
            add(&mut self.db_dt[i], &f.db_dt[i]);
        }
        add(&mut self.div_b, &f.div_b);
        if grad_b {
            for i in 0..3 {
                for k in 0..D {
                    add(&mut self.grad_b[i][k], &f.grad_b[i][k]);
                }
            }
        }
    }

    fn total(&self) -> (ForceOut<D>, MhdOut) {
        let grad_b = self.grad_b.iter().flatten().map(|s| s.total().powi(2));
        (
            ForceOut {
                a: self.a.map(|s| s.total()),
                du_dt: self.du_dt.total(),
                v_sig: self.v_sig,
            },
            MhdOut {
                a: self.field_a.map(|s| s.total()),
                db_dt: self.db_dt.map(|s| s.total()),
                div_b: self.div_b.total(),
                grad_b: grad_b.sum::<f64>().sqrt(),
            },
        )
    }
}
