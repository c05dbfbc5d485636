//! Sparse matrices in compressed rows, their products, and the dense vector
//! kernels beside them: the one matrix type that the finite-element
//! assembly, the reduced systems, CG and the multigrid hierarchy share.
//!
//! Every kernel computes each output row (or chunk of a sum) from its own
//! inputs in a fixed order, and rayon only splits rows between threads: the
//! results are bit-for-bit the same for any number of threads.

mod csr;
mod product;
mod vector;

pub(crate) use csr::{Csr, RowDot};
pub(crate) use product::{from_short_rows, galerkin};
pub(crate) use vector::{CHUNK, add_into, dot, split_by};
