//! Linear solves of symmetric positive definite systems A X = B with one or
//! more right-hand-side columns, refilled and solved once a Picard
//! iteration.
//!
//! - [`SpdSolver`] solves one system over a run: it picks the strategy
//!   ([`LinearSolver`]), keeps what the strategy keeps between solves, falls
//!   back from multigrid to the direct strategy when CG fails, and counts
//!   ([`LinearStats`]). Its owner refills A and B before each solve and
//!   hands them over as a [`System`], with the warm start X₀ and what its
//!   refill formed on the way (B − A X₀, A's diagonal for the smoother).
//! - [`direct`]: sparse Cholesky ([`cholesky`]), an earlier factor reused
//!   as CG's preconditioner while it pays; for the small systems.
//! - [`multigrid`]: CG ([`pcg`]) preconditioned by a smoothed-aggregation
//!   hierarchy ([`amg`]) kept and refreshed across solves; for the large
//!   ones. Sparse Cholesky's fill grows faster than the mesh
//!   (nested-dissection orderings give O(n log n) entries and O(n^1.5)
//!   work on 2-D meshes), while multigrid CG costs O(n) an iteration with
//!   a count that hardly grows with n.
//!
//! The strategies know nothing of meshes: A is any SPD [`Csr`] matrix, B
//! any number of columns. The scalar Picard step has one such system per
//! Dirichlet set (K on the free nodes of u, of v, or of both; see
//! [`super::reduced`]).
//!
//! **A coupled system plugs in the same way.** The shape mode's Picard
//! step solves one SPD system Σ_e (K^ref_e ⊗ h_e) a = b with a 2 × 2 block
//! per node pair on the free unknowns (a sliding node keeps only its
//! tangential unknown, a periodic seam pair shares its unknowns). Its
//! owner numbers the unknowns node by node (a node's u and v adjacent),
//! refills that matrix into a [`Csr`] and B into one column, and calls an
//! [`SpdSolver`] of its own: tolerances, workspace, the direct-or-multigrid
//! choice, the hierarchy's upkeep, warm starts, the fallback and the counts
//! are the same code. The direct strategy needs nothing more (its symbolic
//! analysis takes any pattern). The multigrid strategy needs the unknowns'
//! nodes for its setup: aggregation over the node graph with both unknowns
//! of a node in one aggregate, two near-null vectors (a constant in u, a
//! constant in v) in the tentative prolongator, and a smoother that relaxes
//! a node's 2 × 2 block together; these enter [`amg::Hierarchy`]'s setup as
//! a description of the unknowns, beside the scalar default.

pub(crate) mod amg;
pub(crate) mod cholesky;
pub(crate) mod direct;
mod error;
pub(crate) mod multigrid;
pub(crate) mod pcg;
mod solver;
mod system;

#[cfg(doc)]
use super::sparse::Csr;

pub use error::LinearError;
pub use solver::LinearSolver;
pub(crate) use solver::{SpdSolver, Workspace};
pub use system::LinearStats;
pub(crate) use system::System;
