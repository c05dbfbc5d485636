//! beltrami: surface-mesh adaptation by the Laplace–Beltrami target-metric method.

pub mod cli;
pub mod formats;
pub mod solver;
