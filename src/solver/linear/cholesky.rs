//! Sparse Cholesky factorisation (faer, supernodal or simplicial as faer
//! chooses, approximate-minimum-degree ordering) of an SPD matrix whose
//! pattern never changes: the **symbolic** analysis (ordering, elimination
//! tree, the pattern of L) is done once, each new matrix redoes only the
//! numeric factorisation. The direct strategy factorises its systems with
//! it, and reuses a factor as CG's preconditioner; the multigrid hierarchy
//! solves its coarsest level with it.

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::cholesky::llt::factor::{
    LltError as DenseLltError, LltParams, LltRegularization,
};
use faer::sparse::linalg::cholesky::{
    CholeskySymbolicParams, LltRef, SymbolicCholesky, SymbolicCholeskyRaw, SymmetricOrdering,
    factorize_symbolic_cholesky,
};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMatRef};
use faer::{Conj, MatMut, Par, Side, Spec};

use super::super::sparse::Csr;
use super::error::LinearError;

/// A symmetric matrix pattern in compressed-column form, lower triangle only
/// (row ≥ column), rows sorted within each column.
#[derive(Clone, Debug)]
pub struct LowerPattern {
    pub n: usize,
    pub col_ptr: Vec<usize>,
    pub row_idx: Vec<usize>,
}

impl LowerPattern {
    pub fn nnz(&self) -> usize {
        self.row_idx.len()
    }

    fn symbolic(&self) -> SymbolicSparseColMatRef<'_, usize> {
        SymbolicSparseColMatRef::new_checked(self.n, self.n, &self.col_ptr, None, &self.row_idx)
    }
}

/// The lower triangle of the symmetric matrix `a` in compressed columns
/// (row i of A restricted to columns ≥ i is column i of the lower triangle,
/// already sorted), and where each of its entries is in `a.val`.
pub(crate) fn lower_triangle(a: &Csr) -> (LowerPattern, Vec<u32>) {
    let mut col_ptr = vec![0];
    let mut row_idx = vec![];
    let mut at = vec![];
    for i in 0..a.rows {
        for p in a.ptr[i]..a.ptr[i + 1] {
            let j = a.idx[p] as usize;
            if j >= i {
                row_idx.push(j);
                at.push(p as u32);
            }
        }
        col_ptr.push(row_idx.len());
    }
    let pattern = LowerPattern {
        n: a.rows,
        col_ptr,
        row_idx,
    };
    (pattern, at)
}

/// How much faster a supernodal factorisation runs per multiply-add than a
/// sparse triangular solve per factor entry (dense blocks, both threads,
/// against a memory-bound sweep over L). Measured on the corkscrew,
/// `delaunay:1000000:1` (53 M factor entries a system, 2 threads): a
/// factorisation took 3.1 s and a CG iteration on its factor 0.27 s, 11.6
/// iterations, where the multiply-add count gives about 155.
pub const SUPERNODAL_FLOP_SPEEDUP: f64 = 13.0;

/// A sparse Cholesky factorisation whose symbolic part is computed once and
/// whose numeric part is recomputed in place for new values of the same pattern.
///
/// faer factorises and solves exactly ([`Cholesky::solve_in_place`]). As a
/// CG preconditioner ([`Cholesky::precondition_in_place`]) a simplicial
/// factor (what faer chooses on the small 2-D systems this path serves) is
/// applied by our own `SimplicialSolve`, on a copy of L rounded to f32:
/// the reduced systems are preconditioned one or two right-hand sides at a
/// time, several times a Picard iteration (CG on a stale factor), and
/// faer's general solve (any conjugation, any number of columns, the
/// permutation applied through a dense workspace) measured about 9.6
/// instructions per factor entry and solve there.
pub struct Cholesky {
    pattern: LowerPattern,
    symbolic: SymbolicCholesky<usize>,
    l_values: Vec<f64>,
    scratch: MemBuffer,
    par: Par,
    factored: bool,
    simplicial: Option<SimplicialSolve>,
}

/// A simplicial factor L laid out for the solves L Lᵀ (P x) = P b with
/// 32-bit indices, both substitutions sweeping the columns of L as faer
/// stores them: the forward one in scatter form (each solved unknown
/// updates the ones below it), the backward one in gather form (a dot
/// product per unknown, as a row of Lᵀ). The values and the reciprocal
/// diagonal are refreshed after each numeric factorisation.
///
/// The off-diagonal values are kept in f32 and the sums formed in f64: this
/// is a preconditioner (CG's residual, in f64, decides the accuracy), and
/// the rounding, 6e-8 of each entry, is far below the staleness of a factor
/// reused over Picard iterations. One layout in f32 is 8 bytes an entry
/// where a row and a column layout in f64 were 24: the sweeps are
/// memory-bound, and at 101 × 51 both systems' factors now stay in cache.
struct SimplicialSolve {
    /// Columns of L as faer stores them (diagonal first): starts, rows and
    /// values in f32 (the diagonal's slot unused).
    col_ptr: Vec<u32>,
    col_row: Vec<u32>,
    col_val: Vec<f32>,
    /// 1 / L_jj (L_jj is first in column j).
    diag_inv: Vec<f64>,
    /// `fwd[i]`: the original index of permuted unknown i.
    fwd: Vec<u32>,
    work: Vec<f64>,
}

impl SimplicialSolve {
    /// The layout of `symbolic` when it is simplicial, with the diagonal
    /// first in each column and every index fitting in 32 bits.
    fn new(symbolic: &SymbolicCholesky<usize>) -> Option<Self> {
        let SymbolicCholeskyRaw::Simplicial(s) = symbolic.raw() else {
            return None;
        };
        let n = s.nrows();
        let (ptr, idx) = (s.col_ptr(), s.row_idx());
        if ptr.len() != n + 1 || ptr[n] != idx.len() || u32::try_from(idx.len()).is_err() {
            return None;
        }
        let well_formed = (0..n).all(|j| {
            let (a, b) = (ptr[j], ptr[j + 1]);
            a < b && idx[a] == j && idx[a + 1..b].iter().all(|&i| i > j && i < n)
        });
        if !well_formed {
            return None;
        }
        Some(Self {
            col_ptr: ptr.iter().map(|&p| p as u32).collect(),
            col_row: idx.iter().map(|&i| i as u32).collect(),
            col_val: vec![0.0; idx.len()],
            diag_inv: vec![0.0; n],
            fwd: match symbolic.perm() {
                Some(p) => p.arrays().0.iter().map(|&i| i as u32).collect(),
                None => (0..n as u32).collect(),
            },
            work: vec![0.0; n],
        })
    }

    /// Takes faer's values of a new factor.
    fn refresh(&mut self, l: &[f64]) {
        for (v, &x) in self.col_val.iter_mut().zip(l) {
            *v = x as f32;
        }
        for (d, &p) in self.diag_inv.iter_mut().zip(&self.col_ptr) {
            *d = 1.0 / l[p as usize];
        }
    }

    /// x ← (L̃ L̃ᵀ)⁻¹ x for one column (original numbering), L̃ the factor
    /// last given to [`Self::refresh`] with its off-diagonal rounded to f32.
    fn precondition(&mut self, x: &mut [f64]) {
        let n = self.work.len();
        assert_eq!(x.len(), n);
        let work = &mut self.work;
        for (w, &i) in work.iter_mut().zip(&self.fwd) {
            *w = x[i as usize];
        }
        // L y = P b, column by column: y_j, then its share off the rows below
        for j in 0..n {
            let yj = work[j] * self.diag_inv[j];
            work[j] = yj;
            let (a, b) = (self.col_ptr[j] as usize + 1, self.col_ptr[j + 1] as usize);
            sparse_axpy(&self.col_row[a..b], &self.col_val[a..b], -yj, work);
        }
        // Lᵀ z = y, column of L by column, from the last
        for j in (0..n).rev() {
            let (a, b) = (self.col_ptr[j] as usize + 1, self.col_ptr[j + 1] as usize);
            let s = work[j] - sparse_dot(&self.col_row[a..b], &self.col_val[a..b], work);
            work[j] = s * self.diag_inv[j];
        }
        for (w, &i) in work.iter().zip(&self.fwd) {
            x[i as usize] = *w;
        }
    }
}

/// x[idx[k]] += alpha · val[k] for every k (in f64).
///
/// Every index must be below `x.len()` (checked by [`SimplicialSolve::new`]
/// for the factor's indices; asserted here in debug builds).
#[inline]
fn sparse_axpy(idx: &[u32], val: &[f32], alpha: f64, x: &mut [f64]) {
    debug_assert!(idx.iter().all(|&i| (i as usize) < x.len()));
    // SAFETY: the indices are below x.len() (see above)
    let mut add =
        |i: u32, v: f32| unsafe { *x.get_unchecked_mut(i as usize) += alpha * f64::from(v) };
    // the indices of a column are distinct: four updates need not wait on each other
    let (idx4, idx_rest) = idx.split_at(idx.len() / 4 * 4);
    let (val4, val_rest) = val.split_at(idx4.len());
    for (i, v) in idx4.chunks_exact(4).zip(val4.chunks_exact(4)) {
        add(i[0], v[0]);
        add(i[1], v[1]);
        add(i[2], v[2]);
        add(i[3], v[3]);
    }
    for (&i, &v) in idx_rest.iter().zip(val_rest) {
        add(i, v);
    }
}

/// Σ_k val[k] · x[idx[k]] (in f64) with four partial sums, so that the additions of
/// a row do not wait on each other (a single running sum makes the
/// substitutions latency-bound: one floating-point add a step).
///
/// Every index must be below `x.len()` (checked by [`SimplicialSolve::new`]
/// for the factor's indices; asserted here in debug builds).
#[inline]
fn sparse_dot(idx: &[u32], val: &[f32], x: &[f64]) -> f64 {
    debug_assert!(idx.iter().all(|&i| (i as usize) < x.len()));
    // SAFETY: the indices are below x.len() (see above)
    let at = |i: u32| unsafe { *x.get_unchecked(i as usize) };
    let mut acc = [0.0; 4];
    let (idx4, idx_rest) = idx.split_at(idx.len() / 4 * 4);
    let (val4, val_rest) = val.split_at(idx4.len());
    for (i, v) in idx4.chunks_exact(4).zip(val4.chunks_exact(4)) {
        acc[0] += f64::from(v[0]) * at(i[0]);
        acc[1] += f64::from(v[1]) * at(i[1]);
        acc[2] += f64::from(v[2]) * at(i[2]);
        acc[3] += f64::from(v[3]) * at(i[3]);
    }
    for (&i, &v) in idx_rest.iter().zip(val_rest) {
        acc[0] += f64::from(v) * at(i);
    }
    (acc[0] + acc[1]) + (acc[2] + acc[3])
}

impl std::fmt::Debug for Cholesky {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Cholesky")
            .field("n", &self.pattern.n)
            .field("nnz_a", &self.pattern.nnz())
            .field("nnz_l", &self.l_values.len())
            .finish()
    }
}

impl Cholesky {
    /// Symbolic analysis of `pattern` (done once).
    pub fn analyse(pattern: LowerPattern, par: Par) -> Result<Self, LinearError> {
        let symbolic = factorize_symbolic_cholesky(
            pattern.symbolic(),
            Side::Lower,
            SymmetricOrdering::Amd,
            CholeskySymbolicParams::default(),
        )
        .map_err(|e| LinearError::Factorisation(format!("{e:?}")))?;
        let l_values = vec![0.0; symbolic.len_val()];
        let factor_req =
            symbolic.factorize_numeric_llt_scratch::<f64>(par, Spec::<LltParams, f64>::default());
        let solve_req = symbolic.solve_in_place_scratch::<f64>(2, par);
        let scratch = MemBuffer::new(factor_req.or(solve_req));
        let simplicial = SimplicialSolve::new(&symbolic);
        Ok(Self {
            pattern,
            symbolic,
            l_values,
            scratch,
            par,
            factored: false,
            simplicial,
        })
    }

    pub fn dim(&self) -> usize {
        self.pattern.n
    }

    /// Number of stored entries of L.
    pub fn factor_nnz(&self) -> usize {
        self.l_values.len()
    }

    /// The cost of a numeric factorisation in units of one solve with the
    /// factor: Σ_j c_j² (c_j the entries of column j of L, the
    /// multiply-adds of a left-looking factorisation) over 2 nnz(L) (the
    /// forward and backward substitutions), and for a supernodal factor
    /// divided by [`SUPERNODAL_FLOP_SPEEDUP`]. Deterministic: read off the
    /// symbolic analysis, not a clock.
    pub fn factorisation_in_solves(&self) -> f64 {
        let squares: f64 = match self.symbolic.raw() {
            SymbolicCholeskyRaw::Simplicial(s) => s
                .col_ptr()
                .windows(2)
                .map(|w| ((w[1] - w[0]) as f64).powi(2))
                .sum(),
            SymbolicCholeskyRaw::Supernodal(s) => {
                let (begin, end) = (s.supernode_begin(), s.supernode_end());
                let rows = s.col_ptr_for_row_idx();
                (0..s.n_supernodes())
                    .map(|k| {
                        let below = (rows[k + 1] - rows[k]) as f64;
                        (begin[k]..end[k])
                            .map(|j| ((end[k] - j) as f64 + below).powi(2))
                            .sum::<f64>()
                    })
                    .sum::<f64>()
                    / SUPERNODAL_FLOP_SPEEDUP
            }
        };
        squares / (2.0 * self.l_values.len().max(1) as f64)
    }

    /// Numeric factorisation for `values`, laid out as the pattern's `row_idx`.
    pub fn factorize(&mut self, values: &[f64]) -> Result<(), LinearError> {
        assert_eq!(values.len(), self.pattern.nnz());
        self.factored = false;
        let a = SparseColMatRef::new(self.pattern.symbolic(), values);
        self.symbolic
            .factorize_numeric_llt::<f64>(
                &mut self.l_values,
                a,
                Side::Lower,
                LltRegularization::default(),
                self.par,
                MemStack::new(&mut self.scratch),
                Spec::<LltParams, f64>::default(),
            )
            .map_err(|e| match e {
                DenseLltError::NonPositivePivot { index } => {
                    LinearError::NotPositiveDefinite { pivot: index }
                }
            })?;
        if let Some(simplicial) = &mut self.simplicial {
            simplicial.refresh(&self.l_values);
        }
        self.factored = true;
        Ok(())
    }

    /// Applies the factorisation as a preconditioner to every column of
    /// `rhs` (n × k, column-major): the solve with L rounded to f32 when L
    /// is simplicial (see `SimplicialSolve`), else the exact solve.
    pub fn precondition_in_place(&mut self, rhs: &mut [f64], columns: usize) {
        assert!(self.factored, "solve before a successful factorisation");
        let n = self.pattern.n;
        assert_eq!(rhs.len(), n * columns);
        match &mut self.simplicial {
            Some(simplicial) => {
                for x in rhs.chunks_exact_mut(n.max(1)) {
                    simplicial.precondition(x);
                }
            }
            None => self.solve_in_place(rhs, columns),
        }
    }

    /// Solves exactly (in f64) for every column of `rhs` (n × k, column-major).
    pub fn solve_in_place(&mut self, rhs: &mut [f64], columns: usize) {
        assert!(self.factored, "solve before a successful factorisation");
        let n = self.pattern.n;
        assert_eq!(rhs.len(), n * columns);
        let mat = MatMut::from_column_major_slice_mut(rhs, n, columns);
        LltRef::new(&self.symbolic, &self.l_values).solve_in_place_with_conj(
            Conj::No,
            mat,
            self.par,
            MemStack::new(&mut self.scratch),
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// 1-D Laplacian tridiag(−1, 2, −1): solve against a known solution.
    #[test]
    fn solves_tridiagonal_with_two_rhs() {
        let n = 50;
        let mut col_ptr = vec![0];
        let mut row_idx = vec![];
        let mut vals = vec![];
        for j in 0..n {
            row_idx.push(j);
            vals.push(2.0);
            if j + 1 < n {
                row_idx.push(j + 1);
                vals.push(-1.0);
            }
            col_ptr.push(row_idx.len());
        }
        let pattern = LowerPattern {
            n,
            col_ptr,
            row_idx,
        };
        let mut chol = Cholesky::analyse(pattern, Par::Seq).unwrap();
        // x1 = i, x2 = sin(i): b = K x
        let x: Vec<Vec<f64>> = vec![
            (0..n).map(|i| i as f64).collect(),
            (0..n).map(|i| (i as f64).sin()).collect(),
        ];
        let mut b = vec![0.0; 2 * n];
        for c in 0..2 {
            for i in 0..n {
                let left = if i > 0 { x[c][i - 1] } else { 0.0 };
                let right = if i + 1 < n { x[c][i + 1] } else { 0.0 };
                b[c * n + i] = 2.0 * x[c][i] - left - right;
            }
        }
        for _ in 0..2 {
            let mut rhs = b.clone();
            chol.factorize(&vals).unwrap();
            chol.solve_in_place(&mut rhs, 2);
            for c in 0..2 {
                for i in 0..n {
                    assert!((rhs[c * n + i] - x[c][i]).abs() < 1e-10);
                }
            }
        }
    }

    #[test]
    fn indefinite_matrix_is_reported() {
        let pattern = LowerPattern {
            n: 2,
            col_ptr: vec![0, 2, 3],
            row_idx: vec![0, 1, 1],
        };
        let mut chol = Cholesky::analyse(pattern, Par::Seq).unwrap();
        let err = chol.factorize(&[1.0, 2.0, 1.0]).unwrap_err();
        assert!(
            matches!(err, LinearError::NotPositiveDefinite { .. }),
            "{err:?}"
        );
    }

    /// The 9-point stencil of a `k × k` grid with varying weights, diagonally
    /// dominant (so SPD), lower triangle by columns: a 2-D system like the
    /// grid equations, with a fill-reducing permutation that is not the
    /// identity.
    fn grid_system(k: usize) -> (LowerPattern, Vec<f64>) {
        let n = k * k;
        let (mut col_ptr, mut row_idx, mut vals) = (vec![0], vec![], vec![]);
        for j in 0..n {
            let (x, y) = (j % k, j / k);
            let mut entries = vec![];
            // the neighbours after j: right, up-left, up, up-right
            for (dx, dy) in [(1, 0), (-1, 1), (0, 1), (1, 1)] {
                let (xx, yy) = (x as isize + dx, y + dy);
                if (0..k as isize).contains(&xx) && yy < k {
                    let i = yy * k + xx as usize;
                    entries.push((i, -1.0 - 0.3 * ((i * 7 + j * 3) % 5) as f64 / 5.0));
                }
            }
            entries.sort_by_key(|e| e.0);
            row_idx.push(j);
            vals.push(9.0 + (j % 3) as f64);
            for (i, v) in entries {
                row_idx.push(i);
                vals.push(v);
            }
            col_ptr.push(row_idx.len());
        }
        (
            LowerPattern {
                n,
                col_ptr,
                row_idx,
            },
            vals,
        )
    }

    /// The f32 simplicial preconditioner agrees with faer's exact solve on
    /// the same factor to f32's precision, for one and two right-hand sides,
    /// and the exact solve is exact.
    #[test]
    fn simplicial_preconditioner_agrees_with_the_exact_solve() {
        let (pattern, vals) = grid_system(30);
        let n = pattern.n;
        let mut chol = Cholesky::analyse(pattern.clone(), Par::Seq).unwrap();
        assert!(chol.simplicial.is_some(), "a 2-D grid factor is simplicial");
        let perm = chol.symbolic.perm().expect("AMD permutes");
        assert!(perm.arrays().0.iter().enumerate().any(|(i, &p)| p != i));
        chol.factorize(&vals).unwrap();
        // K x for the lower-triangle storage
        let multiply = |x: &[f64]| {
            let mut y = vec![0.0; n];
            for j in 0..n {
                for p in pattern.col_ptr[j]..pattern.col_ptr[j + 1] {
                    let i = pattern.row_idx[p];
                    y[i] += vals[p] * x[j];
                    if i != j {
                        y[j] += vals[p] * x[i];
                    }
                }
            }
            y
        };
        for columns in [1, 2] {
            let b: Vec<f64> = (0..n * columns)
                .map(|i| ((i * 37) % 101) as f64 / 50.0 - 1.0)
                .collect();
            let (mut x, mut y) = (b.clone(), b.clone());
            chol.solve_in_place(&mut x, columns);
            chol.precondition_in_place(&mut y, columns);
            for c in 0..columns {
                let cols = c * n..(c + 1) * n;
                let r = multiply(&x[cols.clone()]);
                let res = r.iter().zip(&b[cols.clone()]).map(|(a, b)| (a - b).abs());
                assert!(res.fold(0.0, f64::max) < 1e-12, "the exact solve is exact");
                let scale = x[cols.clone()].iter().fold(0.0f64, |m, v| m.max(v.abs()));
                let err = x[cols.clone()]
                    .iter()
                    .zip(&y[cols])
                    .map(|(a, b)| (a - b).abs())
                    .fold(0.0, f64::max);
                assert!(err > 0.0, "the preconditioner rounds L to f32");
                assert!(
                    err < 1e-5 * scale,
                    "{columns} columns: difference {err:e} of {scale}"
                );
            }
        }
    }

    /// A tridiagonal factor has two entries a column (one in the last):
    /// Σ c_j² = 4 (n − 1) + 1 over 2 nnz(L) = 2 (2n − 1).
    #[test]
    fn factorisation_cost_of_a_tridiagonal_factor() {
        let n = 50;
        let mut col_ptr = vec![0];
        let mut row_idx = vec![];
        for j in 0..n {
            row_idx.push(j);
            if j + 1 < n {
                row_idx.push(j + 1);
            }
            col_ptr.push(row_idx.len());
        }
        let chol = Cholesky::analyse(
            LowerPattern {
                n,
                col_ptr,
                row_idx,
            },
            Par::Seq,
        )
        .unwrap();
        assert_eq!(chol.factor_nnz(), 2 * n - 1);
        let want = (4 * (n - 1) + 1) as f64 / (2 * (2 * n - 1)) as f64;
        assert!((chol.factorisation_in_solves() - want).abs() < 1e-12);
    }
}
