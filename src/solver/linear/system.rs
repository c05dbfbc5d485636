//! What a strategy is given to solve, and what it counts.

use serde::{Deserialize, Serialize};

use super::super::sparse::Csr;
use super::error::LinearError;

/// One SPD system A X = B as its owner refilled it for a solve.
pub(crate) struct System<'a> {
    /// A, symmetric positive definite.
    pub(crate) a: &'a Csr,
    /// The right-hand sides B, column-major (`a.rows` entries a column).
    pub(crate) b: &'a [f64],
    /// B − A X₀ of every column at the start X₀, when the owner formed it
    /// in the pass that refilled A (then no product with A is spent on it).
    pub(crate) residual: Option<&'a [f64]>,
    /// The Gershgorin bound of A when the owner's pass wrote A's diagonal
    /// into the multigrid hierarchy (see [`super::SpdSolver::finest_dinv_mut`]).
    pub(crate) finest_bound: Option<Result<f64, LinearError>>,
    /// An estimate of ρ(D⁻¹A) for a multigrid setup's finest smoother, made
    /// on a matrix of which A is a principal submatrix (see
    /// [`super::amg::lanczos_estimate`]); called only where a setup needs it.
    pub(crate) estimate: Option<&'a mut (dyn FnMut() -> Option<f64> + Send)>,
}

/// What the linear solves did over a run.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct LinearStats {
    /// Numeric Cholesky factorisations.
    pub factorisations: usize,
    /// Solves done by CG (preconditioned with an earlier factor, or multigrid).
    pub cg_solves: usize,
    /// CG iterations in all.
    pub cg_iterations: usize,
    /// Full multigrid setups (aggregation, prolongators, Galerkin products).
    #[serde(default)]
    pub multigrid_setups: usize,
    /// Multigrid refreshes: Galerkin products recomputed, aggregates kept.
    #[serde(default)]
    pub multigrid_refreshes: usize,
}

impl LinearStats {
    /// The counts of two runs added.
    pub fn combined(self, o: LinearStats) -> LinearStats {
        LinearStats {
            factorisations: self.factorisations + o.factorisations,
            cg_solves: self.cg_solves + o.cg_solves,
            cg_iterations: self.cg_iterations + o.cg_iterations,
            multigrid_setups: self.multigrid_setups + o.multigrid_setups,
            multigrid_refreshes: self.multigrid_refreshes + o.multigrid_refreshes,
        }
    }
}
