//! The phases of a Picard iteration, on structured quads (table surface) and
//! random Delaunay triangles (corkscrew), with the default parameters
//! (`Params::default()`: λ² = 0.002, coarse-grained metric, sliding boundary,
//! 2 × 2 Gauss points) and the linear solver `auto` picks (multigrid CG
//! above 3 × 10⁴ unknowns, Cholesky below; before 0d9f4e8 triangle meshes
//! stayed on Cholesky at every size, as in the figures of that time).
//!
//! `cargo bench --bench solver`; sizes and threads: see `common/mod.rs`
//! (`BELTRAMI_BENCH_SIZES=1e4,1e5,1e6` adds the 10⁶-node meshes).
//! docs/PERFORMANCE.md has the figures.

mod common;

use std::sync::Arc;

use beltrami::solver::mesh::Topology;
use beltrami::solver::ordering::NodeOrder;
use beltrami::solver::picard::{Step, Stepper};
use beltrami::solver::{LinearSolver, Mesh, Params, quality};
use common::{Case, cases, surface};
use divan::{Bencher, black_box};

fn main() {
    common::init_threads();
    divan::main();
}

fn par() -> faer::Par {
    match rayon::current_num_threads() {
        1 => faer::Par::Seq,
        n => faer::Par::rayon(n),
    }
}

/// Builds the stepper of a case and hands it to `f` (the mesh and params
/// outlive it). The mesh is in the numbering the solver works in: `adapt`
/// renumbers a poorly numbered mesh before its setup
/// ([`NodeOrder`], a Hilbert order), and so does this, or the random
/// Delaunay meshes would lose to cache misses that a run does not have.
fn with_stepper(case: &Case, f: impl FnOnce(&mut Stepper<'_>)) {
    let mesh = case.mesh();
    let mesh = match NodeOrder::of(&mesh) {
        Some(order) => Arc::new(order.apply(Mesh::clone(&mesh))),
        None => mesh,
    };
    let params = Params::default();
    let topology = Topology::build(&mesh).expect("a valid benchmark mesh");
    let mut s = Stepper::new(
        &mesh,
        topology,
        surface(case),
        &params,
        par(),
        LinearSolver::Auto,
    )
    .expect("the benchmark mesh sets up");
    f(&mut s);
}

/// Target metric (reference positions) and assembly of K and f.
#[divan::bench(args = cases(), sample_count = 20, max_time = 10)]
fn metric_assembly(bencher: Bencher, case: &Case) {
    with_stepper(case, |s| bencher.bench_local(|| s.assemble().unwrap()));
}

/// The linear phase of one iteration: every reduced system (two with sliding
/// boundaries) refilled and solved from the current nodes as the solver does
/// it, after a first solve that factorises or sets the multigrid hierarchy up
/// (kept across iterations, as in a run).
#[divan::bench(args = cases(), sample_count = 20, max_time = 10)]
fn linear_solve(bencher: Bencher, case: &Case) {
    with_stepper(case, |s| {
        s.assemble().unwrap();
        s.solve_linear().unwrap();
        bencher.bench_local(|| s.solve_linear().unwrap());
    });
}

/// One whole Picard iteration (metric, assembly, linear, fold guard,
/// quality), after a first one (factorisation or multigrid setup); the mesh
/// moves on from sample to sample, as in a run.
#[divan::bench(args = cases(), sample_count = 20, max_time = 10)]
fn picard_iteration(bencher: Bencher, case: &Case) {
    with_stepper(case, |s| {
        let mut it = 1;
        s.step(it).unwrap();
        bencher.bench_local(|| {
            it += 1;
            let step = s.step(it).unwrap();
            assert!(matches!(step, Step::Taken(_)), "iteration {it}: {step:?}");
        });
    });
}

/// The full quality report of a mesh (positions, every cell's angles, aspect
/// ratio and scaled Jacobian, the summary), as `beltrami quality` computes it.
#[divan::bench(args = cases(), sample_count = 20, max_time = 10)]
fn quality_report(bencher: Bencher, case: &Case) {
    let mesh = case.mesh();
    let surface = surface(case);
    bencher.bench_local(|| quality::assess(black_box(&mesh.cells), &mesh.uv, surface));
}
