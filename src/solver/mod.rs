//! The solver core: Laplace–Beltrami target-metric adaptation of surface meshes
//! (Hansen & Zardecki, J. Comput. Phys. 2007).
//!
//! Pure and synchronous: no I/O, no async. [`adapt`] takes a mesh in the
//! (u, v) parameter domain, a surface x(u, v) and [`Params`], and returns the
//! adapted mesh with a quality [`Report`], telling a [`Progress`] observer
//! about each iteration (the observer may cancel). Nodes move in (u, v) only,
//! so they stay exactly on the surface. All types are `Send`.

pub mod assembly;
pub(crate) mod constraints;
pub mod generate;
pub(crate) mod linear;
pub mod mesh;
pub mod ordering;
pub mod params;
pub mod picard;
pub mod quality;
pub(crate) mod reduced;
pub(crate) mod sparse;
pub mod surface;
pub mod target_metric;
mod trig;
pub(crate) mod vec3;

use assembly::AssemblyError;

pub use assembly::Quadrature;
pub use constraints::BoundaryCondition;
pub use linear::{LinearError, LinearSolver, LinearStats};
pub use mesh::{Cell, Mesh, MeshError};
pub use params::{
    Adapted, Control, DEFAULT_LAMBDA2, IterationInfo, IterationRecord, NoProgress, Parallelism,
    Params, PhaseSeconds, Progress, Report, SolveError, SolverStats, StopReason, StopRule,
};
pub use quality::{CellQuality, QualitySummary};
/// The surface metric ([`surface::metric`]), also at this path for the
/// renderer, the formats and the fuzz targets.
pub use surface::metric;
pub use surface::{Surface, SurfaceInfo};
pub use target_metric::TargetMetric;

/// Adapts `mesh` on `surface` (validates the mesh and the parameters first).
///
/// The mesh must lie in the surface's domain, cells counter-clockwise (a
/// mesh clockwise as a whole is reoriented; see [`mesh`]).
pub fn adapt(
    mesh: &Mesh,
    surface: &dyn Surface,
    params: &Params,
    parallelism: Parallelism,
    progress: &mut dyn Progress,
) -> Result<Adapted, SolveError> {
    adapt_with_solver(
        mesh,
        surface,
        params,
        parallelism,
        LinearSolver::Auto,
        progress,
    )
}

/// [`adapt`] with an explicit choice of linear solver (for tests and
/// benchmarks; [`LinearSolver::Auto`] picks by system size).
pub fn adapt_with_solver(
    mesh: &Mesh,
    surface: &dyn Surface,
    params: &Params,
    parallelism: Parallelism,
    solver: LinearSolver,
    progress: &mut dyn Progress,
) -> Result<Adapted, SolveError> {
    params.validate()?;
    adapt_owned(mesh.clone(), surface, params, parallelism, solver, progress)
}

/// [`adapt_with_solver`] on a mesh the caller gives up: no copy of it is
/// made, and its cells become the adapted mesh's (for callers that read a
/// mesh only to adapt it: a million-node mesh's cells are 40 MB).
pub fn adapt_owned(
    mut mesh: Mesh,
    surface: &dyn Surface,
    params: &Params,
    parallelism: Parallelism,
    solver: LinearSolver,
    progress: &mut dyn Progress,
) -> Result<Adapted, SolveError> {
    params.validate()?;
    let (check, mut topology) = mesh.validate_with_topology(&surface.domain())?;
    // a poorly numbered mesh is solved in a numbering with locality, and
    // everything handed back (nodes, cells, per-cell quality, a cell named
    // in an error) is in the caller's
    let order = ordering::NodeOrder::of(&mesh);
    if let Some(order) = &order {
        drop(topology);
        mesh = order.apply(mesh);
        topology = mesh::Topology::build(&mesh)?;
    }
    let threads = match parallelism {
        Parallelism::Sequential => 1,
        Parallelism::Threads(0) => std::thread::available_parallelism().map_or(1, |n| n.get()),
        Parallelism::Threads(n) => n,
    };
    let par = if threads > 1 {
        faer::Par::rayon(threads)
    } else {
        faer::Par::Seq
    };
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| SolveError::Threads(e.to_string()))?;
    let adapted = pool.install(|| {
        picard::run(
            picard::Validated {
                mesh,
                topology,
                reoriented: check.reoriented,
            },
            surface,
            params,
            par,
            solver,
            progress,
        )
    });
    let Some(order) = order else {
        return adapted;
    };
    match adapted {
        Ok(a) => Ok(Adapted {
            mesh: order.restore_mesh(a.mesh),
            xyz: order.restore_nodes(&a.xyz),
            report: a.report,
            cell_quality: order.restore_cells(&a.cell_quality),
        }),
        Err(SolveError::Assembly(e)) => Err(SolveError::Assembly(match e {
            AssemblyError::Target { cell, source } => AssemblyError::Target {
                cell: order.old_cell(cell),
                source,
            },
            AssemblyError::Metric { cell, source } => AssemblyError::Metric {
                cell: order.old_cell(cell),
                source,
            },
        })),
        Err(e) => Err(e),
    }
}
