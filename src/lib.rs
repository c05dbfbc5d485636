//! beltrami: surface-mesh adaptation by the Laplace–Beltrami target-metric method.

// Numeric kernels index several arrays with one loop variable (nodes of an
// element, rows and columns of an element matrix); iterator chains would hide the
// formulas they implement.
#![allow(clippy::needless_range_loop)]

pub mod cli;
pub mod config;
pub mod formats;
#[doc(hidden)]
pub mod fuzz_entry;
pub mod http;
pub mod jobs;
pub mod render;
pub mod repro;
pub mod solver;
