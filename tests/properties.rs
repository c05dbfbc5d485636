//! Property tests of the solver (issue 6): random valid meshes on random
//! surfaces with random parameters never panic the solver, never fold an
//! unfolded input, and keep every node on the surface.
//!
//! They live here, beside the other integration tests, and not in
//! `src/solver/`, because they are properties of the contract that a client
//! of the library sees: they drive only the public API (`adapt_with_solver`,
//! the mesh generators, `SurfaceSpec`, the JSON and glTF encoders) and check
//! its outputs with code of their own (signed areas, boundary edges, the
//! surface map), not the solver's internals. A bug one of them finds is fixed
//! in `src/solver/` with a unit test beside the code that reproduces the
//! shrunk case.
//!
//! # Inputs
//! - Surfaces: every catalog surface; graphs z = f(u, v) of one to three
//!   smooth terms (sines, cosines, polynomials, a Gaussian, tanh) over a random
//!   rectangle; surfaces of revolution with a wavy radius, closed (periodic in
//!   u) or an open arc; sheared graphs. Each generated formula is regular by
//!   construction (see the strategies).
//! - Meshes: structured quad grids and split triangle grids (either
//!   diagonal) of 2–20 nodes a side, hybrids (a random share of the quads
//!   split, each along a random diagonal), and seeded Delaunay meshes of 4–300
//!   points. Nodes are jittered by up to 45 % of the spacing (boundary nodes
//!   along their edge only, corners not at all, the two sides of a seam
//!   alike); the jitter is halved until the solver's own fold test
//!   (`count_folded`) finds no folded cell, so every input of the fold and
//!   surface properties is unfolded. Some meshes are given clockwise (the
//!   solver reorients them) and some carry a node that no cell uses.
//! - Parameters: λ² = 0, the default, or log-uniform in [1e-5, 1000]; every
//!   target metric with c = −0.001, in [−0.05, 0.05] or in [−1, 10]; both
//!   boundary modes; every stop rule with 1–30 iterations, tolerance 0, 1e-9
//!   or log-uniform up to 1, patience 1–30; both quadrature rules; every
//!   linear solver; one or two threads.
//!
//! # Properties (64 cases each)
//! - (a) `solver_never_panics`: on unfolded input and on folded input
//!   (jitter up to the full spacing, not undone), the solver returns a result
//!   or a documented error; a panic is caught and fails the case.
//! - (b) `unfolded_input_never_folds`: no folded cell in the report (initial,
//!   every iterate, final, per cell) nor by signed areas computed here, the
//!   cells tile the domain, and the result is a valid input again.
//! - (c) `nodes_stay_on_the_surface`: (u, v) in the domain, xyz = x(u, v) in
//!   the result, the JSON and the glTF output; boundary nodes on their edge
//!   (fixed: not moved; sliding: the coordinate across the edge unchanged,
//!   corners not moved); unused nodes not moved; periodic seams closed.
//! - (d) `report_is_finite_and_json_round_trips`: every number of the report
//!   finite, its counts and stop reason consistent with the parameters, and
//!   JSON mesh encode → decode exact for the input and the output.
//!
//! `shrunk_case_a_collapsing_cell` keeps a case (b) shrank to: a large λ²
//! collapses a cell until the assembly would fail on it, unless the Picard
//! fold guard refuses the degenerate cell, as it must.
//!
//! # Errors that are not failures
//! The only error a valid input may get is the documented one for a
//! quadratic target metric whose weight c < 0 makes I + c ∇f∇fᵀ indefinite
//! somewhere (`NotPositiveDefinite` with 1 + c |∇f|² ≤ 0). With folded input
//! (only the no-panic property makes some) a cell whose own vertices are
//! degenerate at a quadrature point is reported as documented in
//! `assembly::integrate` (`Degenerate`). Any other error fails the property.
//!
//! # Running
//! Each property runs a bounded number of cases (see [`config`]) so that the
//! file stays fast under the test profile (about 3 s for all); `PROPTEST_CASES=N`
//! overrides the count for a deeper run:
//! `PROPTEST_CASES=2000 cargo test --test properties` (about 80 s).

use std::collections::HashMap;
use std::f64::consts::PI;
use std::panic::{AssertUnwindSafe, catch_unwind};

use beltrami::formats::json;
use beltrami::solver::assembly::AssemblyError;
use beltrami::solver::generate::{self, Diagonal, SplitMix64};
use beltrami::solver::mesh::{MeshError, count_folded};
use beltrami::solver::surface::{Builtin, Domain, SurfaceSpec};
use beltrami::solver::target_metric::TargetError;
use beltrami::solver::{
    Adapted, BoundaryCondition, Cell, LinearSolver, Mesh, NoProgress, Parallelism, Params,
    Quadrature, SolveError, StopReason, StopRule, Surface, TargetMetric, adapt_with_solver,
};
use proptest::prelude::*;
use proptest::test_runner::{FileFailurePersistence, TestCaseError};

/// `cases` cases a property, unless `PROPTEST_CASES` says otherwise.
/// Failures are saved in `proptest-regressions/properties.txt` (relative to
/// the package, where cargo runs tests) and tried first on every run.
fn config(cases: u32) -> ProptestConfig {
    let mut c = ProptestConfig {
        failure_persistence: Some(Box::new(FileFailurePersistence::Direct(
            "proptest-regressions/properties.txt",
        ))),
        ..ProptestConfig::default()
    };
    if std::env::var_os("PROPTEST_CASES").is_none() {
        c.cases = cases;
    }
    c
}

// ---------------------------------------------------------------- surfaces

/// A number in [lo, hi) rounded to three decimals, so that the formulas of a
/// failing case read well.
fn num(lo: f64, hi: f64) -> impl Strategy<Value = f64> + Clone {
    (lo..hi).prop_map(|x| (x * 1000.0).round() / 1000.0)
}

/// One smooth term of a height function f(u, v).
fn height_term() -> impl Strategy<Value = String> {
    let a = num(-1.0, 1.0);
    let k = num(0.5, 3.0);
    prop_oneof![
        (a.clone(), k.clone(), k.clone()).prop_map(|(a, k, p)| format!("{a}*sin({k}*u + {p})")),
        (a.clone(), k.clone()).prop_map(|(a, k)| format!("{a}*cos({k}*v)")),
        a.clone().prop_map(|a| format!("{a}*u*v")),
        (a.clone(), a.clone()).prop_map(|(a, b)| format!("{a}*u^2 + {b}*v^2")),
        a.clone().prop_map(|a| format!("{a}*exp(-(u^2 + v^2))")),
        (a.clone(), k).prop_map(|(a, k)| format!("{a}*tanh({k}*(u - v))")),
        a.prop_map(|a| format!("{a}*(u^3 - 3*u*v^2)")),
    ]
}

/// A height function of one to three terms.
fn height() -> impl Strategy<Value = String> {
    prop::collection::vec(height_term(), 1..=3).prop_map(|t| t.join(" + "))
}

/// `[u0, u1, v0, v1]` with sides 0.5–3.
fn rectangle() -> impl Strategy<Value = [f64; 4]> {
    (num(-2.0, 1.0), num(0.5, 3.0), num(-2.0, 1.0), num(0.5, 3.0))
        .prop_map(|(u0, w, v0, h)| [u0, u0 + w, v0, v0 + h])
}

/// Every surface kind. Graphs are regular everywhere. The surface of
/// revolution has radius r(v) = R + A sin(K v) ≥ 0.5 and z = v + B sin u;
/// its normal vanishes nowhere (x_u × x_v has the horizontal part
/// (cos u (r − B r' sin u), B r' cos² u + r sin u), which vanishes only
/// where r = 0). The sheared graph x = (u + A sin v, v + B cos u, f) has
/// (x_u × x_v)_z = 1 + A B sin u cos v ≥ 1 − 0.36.
fn surface() -> impl Strategy<Value = SurfaceSpec> {
    let catalog =
        prop::sample::select(Builtin::ALL.to_vec()).prop_map(|b| SurfaceSpec::builtin(b.name()));
    let explicit =
        (height(), rectangle()).prop_map(|(f, domain)| SurfaceSpec::Explicit { f, domain });
    let revolution = (
        num(1.0, 3.0),
        num(0.0, 0.5),
        num(0.5, 3.0),
        num(-0.5, 0.5),
        prop::option::of(num(1.0, 6.0)),
        num(-2.0, 0.0),
        num(0.5, 3.0),
    )
        .prop_map(|(r, a, k, b, arc, v0, h)| {
            let radius = format!("({r} + {a}*sin({k}*v))");
            let (u1, periodic_u) = arc.map_or((2.0 * PI, true), |t| (t, false));
            SurfaceSpec::Parametric {
                x: format!("{radius}*cos(u)"),
                y: format!("{radius}*sin(u)"),
                z: format!("v + {b}*sin(u)"),
                domain: [0.0, u1, v0, v0 + h],
                periodic_u,
                periodic_v: false,
            }
        });
    let sheared =
        (num(-0.6, 0.6), num(-0.6, 0.6), height(), rectangle()).prop_map(|(a, b, f, domain)| {
            SurfaceSpec::Parametric {
                x: format!("u + {a}*sin(v)"),
                y: format!("v + {b}*cos(u)"),
                z: f,
                domain,
                periodic_u: false,
                periodic_v: false,
            }
        });
    prop_oneof![4 => catalog, 2 => explicit, 1 => revolution, 1 => sheared]
}

// ------------------------------------------------------------------ meshes

/// Which generator makes the mesh.
#[derive(Clone, Copy, Debug)]
enum Layout {
    Quads {
        nu: usize,
        nv: usize,
    },
    Triangles {
        nu: usize,
        nv: usize,
        diagonal: Diagonal,
    },
    /// A share `split` of the quads cut in two, each along a random diagonal.
    Hybrid {
        nu: usize,
        nv: usize,
        split: f64,
    },
    Delaunay {
        n: usize,
        seed: u64,
    },
}

/// A random mesh: a layout, jittered by `jitter` of the spacing (nodes drawn
/// from `seed`), optionally clockwise and with a node that no cell uses.
#[derive(Clone, Debug)]
struct MeshCase {
    layout: Layout,
    jitter: f64,
    seed: u64,
    clockwise: bool,
    unused_node: bool,
}

fn layout() -> impl Strategy<Value = Layout> {
    let side = 2usize..=20;
    let diagonal = prop_oneof![Just(Diagonal::AntiDiagonal), Just(Diagonal::MainDiagonal)];
    prop_oneof![
        (side.clone(), side.clone()).prop_map(|(nu, nv)| Layout::Quads { nu, nv }),
        (side.clone(), side.clone(), diagonal).prop_map(|(nu, nv, diagonal)| Layout::Triangles {
            nu,
            nv,
            diagonal
        }),
        (side.clone(), side, num(0.0, 1.0)).prop_map(|(nu, nv, split)| Layout::Hybrid {
            nu,
            nv,
            split
        }),
        (4usize..=300, any::<u64>()).prop_map(|(n, seed)| Layout::Delaunay { n, seed }),
    ]
}

/// Meshes with jitter up to `max_jitter` of the spacing.
fn mesh_case(max_jitter: f64) -> impl Strategy<Value = MeshCase> {
    (
        layout(),
        num(0.0, max_jitter),
        any::<u64>(),
        prop::bool::weighted(0.2),
        prop::bool::weighted(0.2),
    )
        .prop_map(|(layout, jitter, seed, clockwise, unused_node)| MeshCase {
            layout,
            jitter,
            seed,
            clockwise,
            unused_node,
        })
}

/// Which domain edges a point lies on: (on u = u0 or u1, on v = v0 or v1).
fn on_edges(d: &Domain, p: [f64; 2]) -> (bool, bool) {
    let t = d.tolerance();
    (
        (p[0] - d.u0).abs() <= t || (p[0] - d.u1).abs() <= t,
        (p[1] - d.v0).abs() <= t || (p[1] - d.v1).abs() <= t,
    )
}

impl MeshCase {
    /// The generator's mesh and its node spacing in u and v.
    fn generated(&self, d: &Domain) -> Result<(Mesh, [f64; 2]), TestCaseError> {
        let fail = |e: generate::GenerateError| TestCaseError::fail(format!("generator: {e}"));
        let grid_spacing =
            |nu: usize, nv: usize| [d.width() / (nu - 1) as f64, d.height() / (nv - 1) as f64];
        Ok(match self.layout {
            Layout::Quads { nu, nv } => (
                generate::structured(d, nu, nv).map_err(fail)?,
                grid_spacing(nu, nv),
            ),
            Layout::Triangles { nu, nv, diagonal } => (
                generate::split_triangles(d, nu, nv, diagonal).map_err(fail)?,
                grid_spacing(nu, nv),
            ),
            Layout::Hybrid { nu, nv, split } => {
                let quads = generate::structured(d, nu, nv).map_err(fail)?;
                let mut rng = SplitMix64::new(self.seed ^ 0x9e37_79b9);
                let mut cells = Vec::new();
                for cell in &quads.cells {
                    let &Cell::Quad([a, b, c, e]) = cell else {
                        unreachable!("structured grids are quads")
                    };
                    if rng.next_f64() >= split {
                        cells.push(*cell);
                    } else if rng.next_f64() < 0.5 {
                        cells.extend([Cell::Tri([a, b, c]), Cell::Tri([a, c, e])]);
                    } else {
                        cells.extend([Cell::Tri([a, b, e]), Cell::Tri([b, c, e])]);
                    }
                }
                (Mesh::new(quads.uv, cells), grid_spacing(nu, nv))
            }
            Layout::Delaunay { n, seed } => {
                let h = (d.width() * d.height() / n as f64).sqrt();
                (generate::delaunay(d, n, seed).map_err(fail)?, [h, h])
            }
        })
    }

    /// The mesh for domain `d`. With `unfold`, the jitter is halved until no
    /// cell is folded (by the solver's own test), so the mesh is unfolded.
    fn build(&self, d: &Domain, unfold: bool) -> Result<Mesh, TestCaseError> {
        let (base, spacing) = self.generated(d)?;
        let mut rng = SplitMix64::new(self.seed);
        let mut offsets: Vec<[f64; 2]> = base
            .uv
            .iter()
            .map(|&p| {
                let (on_u, on_v) = on_edges(d, p);
                let r = [2.0 * rng.next_f64() - 1.0, 2.0 * rng.next_f64() - 1.0];
                [
                    if on_u { 0.0 } else { r[0] * spacing[0] },
                    if on_v { 0.0 } else { r[1] * spacing[1] },
                ]
            })
            .collect();
        // the two sides of a seam alike, so that periodic surfaces keep their pairs
        let tol = d.tolerance();
        for i in 0..base.uv.len() {
            let p = base.uv[i];
            let twin = |j: usize| {
                let q = base.uv[j];
                ((p[0] - d.u1).abs() <= tol
                    && (q[0] - d.u0).abs() <= tol
                    && (p[1] - q[1]).abs() <= tol)
                    || ((p[1] - d.v1).abs() <= tol
                        && (q[1] - d.v0).abs() <= tol
                        && (p[0] - q[0]).abs() <= tol)
            };
            if let Some(j) = (0..base.uv.len()).find(|&j| twin(j)) {
                offsets[i] = offsets[j];
            }
        }
        let jittered = |scale: f64| -> Vec<[f64; 2]> {
            base.uv
                .iter()
                .zip(&offsets)
                .map(|(p, o)| {
                    [
                        (p[0] + scale * o[0]).clamp(d.u0, d.u1),
                        (p[1] + scale * o[1]).clamp(d.v0, d.v1),
                    ]
                })
                .collect()
        };
        let mut scale = self.jitter;
        let mut uv = jittered(scale);
        while unfold && count_folded(&uv, &base.cells) > 0 {
            prop_assert!(scale > 0.0, "the generator made a folded mesh");
            scale = if scale > 1e-6 { 0.5 * scale } else { 0.0 };
            uv = jittered(scale);
        }
        let mut cells = base.cells;
        if self.clockwise {
            for c in &mut cells {
                let mut n = c.nodes().to_vec();
                n.reverse();
                *c = Cell::from_slice(&n).expect("3 or 4 nodes");
            }
        }
        if self.unused_node {
            uv.push([
                d.u0 + d.width() * rng.next_f64(),
                d.v0 + d.height() * rng.next_f64(),
            ]);
        }
        Ok(Mesh::new(uv, cells))
    }
}

// -------------------------------------------------------------- parameters

prop_compose! {
    /// Every parameter over its valid range (see the module documentation).
    fn params()(
        lambda2 in prop_oneof![
            Just(0.0),
            Just(beltrami::solver::DEFAULT_LAMBDA2),
            (-5.0f64..3.0).prop_map(|e| 10f64.powf(e)),
        ],
        metric in prop::sample::select(TargetMetric::ALL.to_vec()),
        c in prop_oneof![Just(-0.001), num(-0.05, 0.05), num(-1.0, 10.0)],
        boundary in prop_oneof![
            Just(BoundaryCondition::Fixed),
            Just(BoundaryCondition::Sliding),
        ],
        max_iterations in 1usize..=30,
        tolerance in prop_oneof![
            Just(0.0),
            Just(1e-9),
            (-8.0f64..0.0).prop_map(|e| 10f64.powf(e)),
        ],
        stop in prop_oneof![
            Just(StopRule::Best),
            Just(StopRule::Tolerance),
            Just(StopRule::Iterations),
        ],
        patience in 1usize..=30,
        quadrature in prop_oneof![Just(Quadrature::Gauss2), Just(Quadrature::Gauss3)],
    ) -> Params {
        Params {
            lambda2,
            metric,
            c,
            boundary,
            max_iterations,
            tolerance,
            stop,
            patience,
            quadrature,
        }
    }
}

/// One adaptation to run.
#[derive(Clone, Debug)]
struct Case {
    surface: SurfaceSpec,
    mesh: MeshCase,
    params: Params,
    solver: LinearSolver,
    parallelism: Parallelism,
}

fn case(max_jitter: f64) -> impl Strategy<Value = Case> {
    (
        surface(),
        mesh_case(max_jitter),
        params(),
        prop_oneof![
            Just(LinearSolver::Auto),
            Just(LinearSolver::Direct),
            Just(LinearSolver::Multigrid)
        ],
        prop_oneof![Just(Parallelism::Sequential), Just(Parallelism::Threads(2))],
    )
        .prop_map(|(surface, mesh, params, solver, parallelism)| Case {
            surface,
            mesh,
            params,
            solver,
            parallelism,
        })
}

/// Jitter of the unfolded inputs, as a share of the spacing.
const JITTER: f64 = 0.45;

// ----------------------------------------------------------------- running

/// What an adaptation ran on.
struct Run {
    surface: Box<dyn Surface>,
    input: Mesh,
}

/// What an adaptation that did not panic returned.
type Outcome = Result<Adapted, SolveError>;

fn panic_message(payload: &(dyn std::any::Any + Send)) -> String {
    payload
        .downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| payload.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "(a panic without a message)".to_string())
}

/// Builds the case's surface and mesh and adapts; a panic is a failure.
fn run(case: &Case, unfold: bool) -> Result<(Run, Outcome), TestCaseError> {
    let surface = case
        .surface
        .build()
        .map_err(|e| TestCaseError::fail(format!("the generated surface is invalid: {e}")))?;
    let input = case.mesh.build(&surface.domain(), unfold)?;
    let result = catch_unwind(AssertUnwindSafe(|| {
        adapt_with_solver(
            &input,
            &*surface,
            &case.params,
            case.parallelism,
            case.solver,
            &mut NoProgress,
        )
    }))
    .map_err(|payload| {
        TestCaseError::fail(format!("the solver panicked: {}", panic_message(&*payload)))
    })?;
    Ok((Run { surface, input }, result))
}

/// Passes the documented errors that a valid input may get (module
/// documentation); fails on any other.
fn expected_error(case: &Case, input_folded: bool, e: &SolveError) -> Result<(), TestCaseError> {
    match e {
        SolveError::Assembly(AssemblyError::Target {
            source: TargetError::NotPositiveDefinite { value },
            ..
        }) if case.params.metric.is_quadratic() && case.params.c < 0.0 && *value <= 0.0 => Ok(()),
        SolveError::Assembly(AssemblyError::Target {
            source: TargetError::Degenerate { .. },
            ..
        }) if input_folded => Ok(()),
        // a folded input may fold a cell flat: refused with the mesh
        SolveError::Mesh(MeshError::ZeroArea { .. } | MeshError::CoincidentNodes { .. })
            if input_folded =>
        {
            Ok(())
        }
        other => Err(TestCaseError::fail(format!(
            "valid input, unexpected error: {other} ({other:?})"
        ))),
    }
}

/// The adapted mesh of an unfolded input, or `None` after an expected error.
fn adapted(case: &Case) -> Result<Option<(Run, Adapted)>, TestCaseError> {
    match run(case, true)? {
        (run, Ok(a)) => Ok(Some((run, a))),
        (_, Err(e)) => expected_error(case, false, &e).map(|()| None),
    }
}

// ------------------------------------------------------------- independent checks

/// Twice the signed area of the triangle (p, q, r) in (u, v).
fn cross(p: [f64; 2], q: [f64; 2], r: [f64; 2]) -> f64 {
    (q[0] - p[0]) * (r[1] - p[1]) - (q[1] - p[1]) * (r[0] - p[0])
}

/// The nodes on an edge that only one cell uses.
fn boundary_nodes(mesh: &Mesh) -> Vec<bool> {
    let mut uses: HashMap<(usize, usize), usize> = HashMap::new();
    for c in &mesh.cells {
        let n = c.nodes();
        for k in 0..n.len() {
            let (a, b) = (n[k], n[(k + 1) % n.len()]);
            *uses.entry((a.min(b), a.max(b))).or_default() += 1;
        }
    }
    let mut on = vec![false; mesh.uv.len()];
    for (&(a, b), &count) in &uses {
        if count == 1 {
            on[a] = true;
            on[b] = true;
        }
    }
    on
}

fn used_nodes(mesh: &Mesh) -> Vec<bool> {
    let mut used = vec![false; mesh.uv.len()];
    for c in &mesh.cells {
        for &i in c.nodes() {
            used[i] = true;
        }
    }
    used
}

/// Every corner triangle of every cell has positive signed area (triangles
/// counter-clockwise, quads strictly convex), and the cells' areas add up to
/// the domain's: a tiling of the rectangle without overlap.
fn check_unfolded(mesh: &Mesh, d: &Domain) -> Result<(), TestCaseError> {
    let uv = &mesh.uv;
    let mut total = 0.0;
    for (k, c) in mesh.cells.iter().enumerate() {
        let n = c.nodes();
        let m = n.len();
        for i in 0..m {
            let (p, q, r) = (uv[n[i]], uv[n[(i + 1) % m]], uv[n[(i + m - 1) % m]]);
            let a = cross(p, q, r);
            prop_assert!(
                a > 0.0,
                "cell {k} {:?} folded at corner {i}: 2 × area {a}, nodes {:?}",
                n,
                n.iter().map(|&j| uv[j]).collect::<Vec<_>>()
            );
        }
        total += (0..m)
            .map(|i| {
                let (a, b) = (uv[n[i]], uv[n[(i + 1) % m]]);
                0.5 * (a[0] * b[1] - b[0] * a[1])
            })
            .sum::<f64>();
    }
    let area = d.width() * d.height();
    prop_assert!(
        (total - area).abs() <= 1e-9 * (area + 1.0),
        "cells cover {total}, the domain {area}"
    );
    Ok(())
}

// -------------------------------------------------------------- properties

proptest! {
    #![proptest_config(config(64))]

    /// (a) The solver never panics, on unfolded and on folded input (jitter
    /// up to the full spacing, no unfolding): it returns a result or one of
    /// the documented errors.
    #[test]
    fn solver_never_panics(case in case(1.0)) {
        let (run, result) = run(&case, false)?;
        if let Err(e) = &result {
            let folded = count_folded(&run.input.uv, &run.input.cells) > 0;
            expected_error(&case, folded, e)?;
        }
    }

    /// (b) An unfolded input never comes back folded: not by the solver's
    /// report (initial, every iterate, final, every cell), and not by the
    /// signed areas of the returned cells; and the result is a valid input
    /// again.
    #[test]
    fn unfolded_input_never_folds(case in case(JITTER)) {
        let Some((run, a)) = adapted(&case)? else { return Ok(()) };
        check_never_folds(&case, &run, &a)?;
    }
}

/// (b) for one adaptation (see [`unfolded_input_never_folds`]).
fn check_never_folds(case: &Case, run: &Run, a: &Adapted) -> Result<(), TestCaseError> {
    let r = &a.report;
    prop_assert_eq!(r.initial.folded_cells, 0);
    for h in &r.history {
        prop_assert_eq!(h.folded_cells, 0, "iteration {} folded", h.iteration);
    }
    prop_assert_eq!(r.final_quality.folded_cells, 0);
    prop_assert!(a.cell_quality.iter().all(|c| !c.folded));
    prop_assert_eq!(a.mesh.cells.len(), run.input.cells.len());
    check_unfolded(&a.mesh, &run.surface.domain())?;
    // one more iteration on the result runs: no cell is left too thin to assemble
    let again = Params {
        max_iterations: 1,
        ..case.params.clone()
    };
    let rerun = adapt_with_solver(
        &a.mesh,
        &*run.surface,
        &again,
        Parallelism::Sequential,
        case.solver,
        &mut NoProgress,
    );
    if let Err(e) = rerun {
        expected_error(case, false, &e)?;
    }
    Ok(())
}

/// The case `unfolded_input_never_folds` shrank to when it found that a large
/// λ² collapsed a cell, corner triangles positive, until the next assembly
/// failed on it (fixed in the Picard fold guard; the unit test
/// `picard::tests::steps_that_collapse_a_cell_are_damped` reproduces it on
/// unjittered meshes).
#[test]
fn shrunk_case_a_collapsing_cell() -> Result<(), TestCaseError> {
    let case = Case {
        surface: SurfaceSpec::Explicit {
            f: "0.857*(u^3 - 3*u*v^2)".into(),
            domain: [-0.164, 2.481, -0.098, 1.64],
        },
        mesh: MeshCase {
            layout: Layout::Delaunay {
                n: 116,
                seed: 1728341145430472290,
            },
            jitter: 0.141,
            seed: 1461362353156722402,
            clockwise: false,
            unused_node: false,
        },
        params: Params {
            lambda2: 2.8585072112373764,
            metric: TargetMetric::Euclidean,
            c: -0.001,
            boundary: BoundaryCondition::Fixed,
            max_iterations: 16,
            tolerance: 0.0,
            stop: StopRule::Best,
            patience: 15,
            quadrature: Quadrature::Gauss2,
        },
        solver: LinearSolver::Auto,
        parallelism: Parallelism::Sequential,
    };
    let (run, result) = run(&case, true)?;
    let a = result.map_err(|e| TestCaseError::fail(format!("{e}")))?;
    prop_assert!(a.report.damped_steps > 0);
    check_never_folds(&case, &run, &a)
}

/// (c) Every node of `a` is on the surface (see [`nodes_stay_on_the_surface`]).
fn check_on_surface(case: &Case, run: &Run, a: &Adapted) -> Result<(), TestCaseError> {
    let surface = &*run.surface;
    let d = surface.domain();
    let tol = d.tolerance();
    let (before, after) = (&run.input.uv, &a.mesh.uv);
    prop_assert_eq!(after.len(), before.len());
    for (i, p) in after.iter().enumerate() {
        prop_assert!(
            p[0] >= d.u0 - tol && p[0] <= d.u1 + tol && p[1] >= d.v0 - tol && p[1] <= d.v1 + tol,
            "node {i} at {p:?} left the domain {d:?}"
        );
    }
    // the positions returned are x(u, v), exactly
    prop_assert_eq!(a.xyz.len(), after.len());
    for (i, (p, x)) in after.iter().zip(&a.xyz).enumerate() {
        prop_assert_eq!(*x, surface.position(p[0], p[1]), "node {}", i);
    }
    // boundary nodes stay on their edge, corners and unused nodes stay put
    let boundary = boundary_nodes(&run.input);
    let used = used_nodes(&run.input);
    for i in 0..before.len() {
        let (p, q) = (before[i], after[i]);
        if !used[i] {
            prop_assert_eq!(p, q, "unused node {} moved", i);
        } else if boundary[i] {
            match (case.params.boundary, on_edges(&d, p)) {
                (BoundaryCondition::Fixed, _) => {
                    prop_assert_eq!(p, q, "fixed boundary node {} moved", i)
                }
                (BoundaryCondition::Sliding, (true, true)) => {
                    prop_assert_eq!(p, q, "corner {} moved", i)
                }
                (BoundaryCondition::Sliding, (false, false)) => {
                    prop_assert_eq!(p, q, "boundary node {} on no domain edge moved", i)
                }
                (BoundaryCondition::Sliding, (true, false)) => {
                    prop_assert_eq!(p[0], q[0], "node {} left its edge u = {}", i, p[0])
                }
                (BoundaryCondition::Sliding, (false, true)) => {
                    prop_assert_eq!(p[1], q[1], "node {} left its edge v = {}", i, p[1])
                }
            }
        }
    }
    // a periodic seam stays closed: the nodes of a pair across it keep one position
    for (dir, periodic) in surface.periodic().into_iter().enumerate() {
        if !periodic || case.params.boundary != BoundaryCondition::Sliding {
            continue;
        }
        let tied = 1 - dir;
        let (lo, hi) = if dir == 0 { (d.u0, d.u1) } else { (d.v0, d.v1) };
        let side = |at: f64| -> Vec<usize> {
            (0..before.len())
                .filter(|&i| boundary[i] && (before[i][dir] - at).abs() <= tol)
                .filter(|&i| on_edges(&d, before[i]) != (true, true))
                .collect()
        };
        for i in side(lo) {
            for j in side(hi) {
                if (before[i][tied] - before[j][tied]).abs() <= tol {
                    prop_assert_eq!(
                        after[i][tied],
                        after[j][tied],
                        "seam pair {} ~ {} split",
                        i,
                        j
                    );
                }
            }
        }
    }
    // the JSON mesh carries uv and xyz = x(uv), exactly
    let doc: serde_json::Value = serde_json::from_slice(&json::encode(&a.mesh, surface))
        .map_err(|e| TestCaseError::fail(format!("JSON output does not parse: {e}")))?;
    let triples = |key: &str| -> Vec<Vec<f64>> {
        doc[key]
            .as_array()
            .map(|rows| {
                rows.iter()
                    .map(|r| {
                        r.as_array()
                            .map(|c| c.iter().map(|x| x.as_f64().unwrap_or(f64::NAN)).collect())
                            .unwrap_or_default()
                    })
                    .collect()
            })
            .unwrap_or_default()
    };
    let (uv, xyz) = (triples("uv"), triples("xyz"));
    prop_assert_eq!(uv.len(), after.len());
    prop_assert_eq!(xyz.len(), after.len());
    for (i, p) in after.iter().enumerate() {
        prop_assert_eq!(&uv[i], &p.to_vec(), "JSON uv of node {}", i);
        prop_assert_eq!(
            &xyz[i],
            &surface.position(p[0], p[1]).to_vec(),
            "JSON xyz of node {}",
            i
        );
    }
    // the glTF mesh: one vertex a node, POSITION = x(uv) and TEXCOORD_0 = uv as f32
    let glb =
        beltrami::formats::gltf::encode_glb(&a.mesh, surface, Some(a.cell_quality.as_slice()))
            .map_err(|e| TestCaseError::fail(format!("no .glb: {e}")))?;
    let doc = ::gltf::Gltf::from_slice(&glb)
        .map_err(|e| TestCaseError::fail(format!("glb output does not parse: {e}")))?;
    let blob = doc.blob.as_deref();
    let mesh = doc.meshes().next().expect("one mesh");
    let primitive = mesh.primitives().next().expect("one primitive");
    let reader = primitive.reader(|_| blob);
    let positions: Vec<[f32; 3]> = reader.read_positions().expect("POSITION").collect();
    let texcoords: Vec<[f32; 2]> = reader
        .read_tex_coords(0)
        .expect("TEXCOORD_0")
        .into_f32()
        .collect();
    prop_assert_eq!(positions.len(), after.len());
    prop_assert_eq!(texcoords.len(), after.len());
    for (i, p) in after.iter().enumerate() {
        let x = surface.position(p[0], p[1]).map(|c| c as f32);
        prop_assert_eq!(positions[i], x, "glb POSITION of node {}", i);
        prop_assert_eq!(
            texcoords[i],
            [p[0] as f32, p[1] as f32],
            "glb uv of node {}",
            i
        );
    }
    Ok(())
}

/// The JSON paths of the nulls in `v`: non-finite numbers serialise as null.
fn nulls(v: &serde_json::Value, path: String, out: &mut Vec<String>) {
    match v {
        serde_json::Value::Null => out.push(path),
        serde_json::Value::Array(items) => {
            for (k, x) in items.iter().enumerate() {
                nulls(x, format!("{path}[{k}]"), out);
            }
        }
        serde_json::Value::Object(fields) => {
            for (k, x) in fields {
                nulls(x, format!("{path}.{k}"), out);
            }
        }
        _ => {}
    }
}

proptest! {
    #![proptest_config(config(64))]

    /// (c) Every output node is on the surface: (u, v) inside the domain
    /// (within its tolerance), xyz = x(u, v) in the result and in the JSON and
    /// glTF outputs; boundary nodes on their edge (fixed: not moved; sliding:
    /// the coordinate across the edge unchanged), corners and unused nodes
    /// not moved, periodic seams closed.
    #[test]
    fn nodes_stay_on_the_surface(case in case(JITTER)) {
        let Some((run, a)) = adapted(&case)? else { return Ok(()) };
        check_on_surface(&case, &run, &a)?;
    }

    /// (d) The report's numbers are finite and agree with one another, and
    /// the JSON mesh encode → decode round trip is exact, for the input and
    /// the output mesh.
    #[test]
    fn report_is_finite_and_json_round_trips(case in case(JITTER)) {
        let Some((run, a)) = adapted(&case)? else { return Ok(()) };
        let r = &a.report;
        let value = serde_json::to_value(r)
            .map_err(|e| TestCaseError::fail(format!("report does not serialise: {e}")))?;
        let mut bad = Vec::new();
        nulls(&value, "report".to_string(), &mut bad);
        prop_assert!(bad.is_empty(), "non-finite report fields: {:?}", bad);

        let p = &case.params;
        prop_assert_eq!(r.history.len(), r.iterations);
        prop_assert!(r.iterations <= p.max_iterations);
        prop_assert!(r.returned_iteration <= r.iterations);
        prop_assert_eq!(r.reoriented, case.mesh.clockwise);
        prop_assert_eq!(r.nodes, run.input.uv.len());
        prop_assert_eq!(r.cells, run.input.cells.len());
        let quads = run.input.cells.iter().filter(|c| c.is_quad()).count();
        let triangles = run.input.cells.len() - quads;
        for q in [&r.initial, &r.final_quality] {
            prop_assert_eq!((q.quads, q.triangles), (quads, triangles));
            prop_assert_eq!(q.corners, 4 * quads + 3 * triangles);
            // (no bound on the angles: a cell of a mesh one cell wide around
            // a periodic surface has two vertices at one point, up to rounding)
            prop_assert_eq!(q.degenerate_corners, 0);
        }
        match (p.stop, r.stop_reason) {
            (_, StopReason::FoldGuard) => {}
            (StopRule::Iterations, reason) => {
                prop_assert_eq!(reason, StopReason::MaxIterations);
                prop_assert_eq!(r.iterations, p.max_iterations);
            }
            (_, StopReason::Converged) => {
                prop_assert!(r.history.last().is_some_and(|h| h.displacement <= p.tolerance));
            }
            (StopRule::Best, StopReason::NoImprovement) => {
                prop_assert_eq!(r.iterations - r.returned_iteration, p.patience);
            }
            (_, StopReason::MaxIterations) => prop_assert_eq!(r.iterations, p.max_iterations),
            (rule, reason) => prop_assert!(false, "rule {:?} stopped by {:?}", rule, reason),
        }
        if p.stop == StopRule::Best {
            // the input is a candidate, so the best iterate is no worse
            prop_assert!(r.final_quality.mean_deviation_deg <= r.initial.mean_deviation_deg);
        } else {
            prop_assert_eq!(r.returned_iteration, r.iterations);
        }
        for h in &r.history {
            prop_assert!(h.step > 0.0 && h.step <= 1.0, "step {}", h.step);
        }

        for mesh in [&run.input, &a.mesh] {
            let bytes = json::encode(mesh, &*run.surface);
            let back = json::decode(&bytes)
                .map_err(|e| TestCaseError::fail(format!("JSON mesh does not decode: {e}")))?;
            prop_assert_eq!(&back, mesh);
        }
    }
}
