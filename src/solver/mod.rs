//! The solver core: Laplace–Beltrami target-metric adaptation of surface meshes
//! (Hansen & Zardecki, J. Comput. Phys. 2007).
//!
//! Pure and synchronous: no I/O, no async. It takes a mesh in the (u, v)
//! parameter domain, a surface x(u, v) and parameters, and returns the adapted
//! mesh with a quality report, telling a [`picard::Progress`] observer about
//! each iteration (which may also cancel the run).

pub mod generate;
pub mod mesh;
pub mod metric;
pub mod surface;
