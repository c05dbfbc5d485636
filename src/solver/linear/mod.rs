//! Linear solves of the reduced systems: A x = b for an SPD matrix A (the
//! stiffness matrix K on the free unknowns) and one or more right-hand
//! sides.
//!
//! - [`cholesky`]: sparse Cholesky factorisation, its symbolic analysis
//!   done once per pattern.
//! - [`pcg`]: preconditioned conjugate gradients.
//! - [`amg`]: the smoothed-aggregation multigrid hierarchy that
//!   preconditions CG on the large systems.
//!
//! Sparse Cholesky's fill grows faster than the mesh (nested-dissection
//! orderings give O(n log n) entries and O(n^1.5) work on 2-D meshes), while
//! CG with a multigrid preconditioner costs O(n) an iteration with a count
//! that hardly grows with n: small systems are factorised, large ones go to
//! multigrid CG.

pub(crate) mod amg;
pub(crate) mod cholesky;
mod error;
pub(crate) mod pcg;

pub use error::LinearError;
