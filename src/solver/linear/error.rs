//! Why a linear solve failed.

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
