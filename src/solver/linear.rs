//! Linear solves of the grid equations: K a = b on the free nodes.
//!
//! K is symmetric positive definite on the free nodes (it is a stiffness
//! matrix with at least one Dirichlet node per connected component). We use a
//! sparse Cholesky factorisation (faer, supernodal or simplicial as faer
//! chooses, approximate-minimum-degree ordering): the **symbolic** analysis
//! (ordering, elimination tree, the pattern of L) is done once per free-node
//! set, since the sparsity pattern never changes between Picard iterations;
//! each iteration refills K's values and redoes only the numeric factorisation.
//! Both coordinates share K, so with the same free set for u and v one
//! factorisation serves two right-hand sides; with sliding boundaries the free
//! sets differ and each coordinate has its own factorisation.
//!
//! **Which solver, by measurement.** This module serves the small systems.
//! Sparse Cholesky's fill grows faster than the mesh (nested-dissection
//! orderings give O(n log n) entries and O(n^1.5) work on 2-D meshes; faer's
//! AMD measured 148 M factor entries and 5.2 s a Picard iteration at 10⁶
//! nodes, 2.8 GB peak), while CG with a multigrid preconditioner
//! ([`super::amg`]) costs O(n) per iteration with a count that hardly grows
//! (7–11 per solve from 10⁴ to 10⁶ nodes, warm-started). The two meet near
//! 3 × 10⁴ unknowns (the figures are in [`super::boundary::LinearSolver`]):
//! above [`super::boundary::DIRECT_MAX_UNKNOWNS`] the reduced systems of
//! quadrilateral meshes use multigrid CG, below it (and on meshes with
//! triangles, see [`super::boundary::LinearSolver::Auto`]) this
//! factorisation, reused as a CG preconditioner over Picard iterations,
//! which is exact to 1e-13 and as fast there.

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::cholesky::llt::factor::{
    LltError as DenseLltError, LltParams, LltRegularization,
};
use faer::sparse::linalg::cholesky::{
    CholeskySymbolicParams, LltRef, SymbolicCholesky, SymmetricOrdering,
    factorize_symbolic_cholesky,
};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMatRef};
use faer::{Conj, MatMut, Par, Side, Spec};

/// Why a linear solve failed.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum LinearError {
    #[error(
        "the stiffness matrix is not positive definite (pivot {pivot} of the reduced system): a cell's target metric is degenerate or a node is unconstrained"
    )]
    NotPositiveDefinite { pivot: usize },
    #[error("sparse factorisation failed: {0}")]
    Factorisation(String),
    #[error(
        "conjugate gradients broke down at iteration {iteration} (pᵀKp ≤ 0 or not finite): the stiffness matrix or its preconditioner is not positive definite"
    )]
    Breakdown { iteration: usize },
    #[error(
        "conjugate gradients did not converge in {iterations} iterations (residual {residual:e})"
    )]
    NotConverged { iterations: usize, residual: f64 },
}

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

/// A sparse Cholesky factorisation whose symbolic part is computed once and
/// whose numeric part is recomputed in place for new values of the same pattern.
pub struct Cholesky {
    pattern: LowerPattern,
    symbolic: SymbolicCholesky<usize>,
    l_values: Vec<f64>,
    scratch: MemBuffer,
    par: Par,
    factored: bool,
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
        Ok(Self {
            pattern,
            symbolic,
            l_values,
            scratch,
            par,
            factored: false,
        })
    }

    pub fn dim(&self) -> usize {
        self.pattern.n
    }

    /// Number of stored entries of L.
    pub fn factor_nnz(&self) -> usize {
        self.l_values.len()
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
        self.factored = true;
        Ok(())
    }

    /// Solves in place for every column of `rhs` (n × k, column-major).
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
}
