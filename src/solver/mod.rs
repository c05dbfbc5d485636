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
pub mod picard;
pub mod quality;
pub(crate) mod reduced;
pub(crate) mod sparse;
pub mod surface;
pub mod target_metric;
mod trig;
pub(crate) mod vec3;

use serde::{Deserialize, Serialize};

use assembly::AssemblyError;

pub use assembly::Quadrature;
pub use constraints::BoundaryCondition;
pub use linear::{LinearError, LinearSolver, LinearStats};
pub use mesh::{Cell, Mesh, MeshError};
pub use picard::{
    Control, IterationInfo, IterationRecord, NoProgress, Progress, StopReason, StopRule,
};
pub use quality::{CellQuality, QualitySummary};
/// The surface metric ([`surface::metric`]), also at this path for the
/// renderer, the formats and the fuzz targets.
pub use surface::metric;
pub use surface::{Surface, SurfaceInfo};
pub use target_metric::TargetMetric;

/// The parameters of one adaptation. Every field has a default
/// ([`Params::default`]); see [`picard`] for the stop rules.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Params {
    /// Dilatation parameter λ² (Eq. 32), ≥ 0: the weight of the surface's
    /// driving terms. 0 smooths the mesh in (u, v) only.
    pub lambda2: f64,
    /// The target metric (default `coarse`).
    pub metric: TargetMetric,
    /// Weight c of the quadratic target-metric term (the paper: −0.001 on the table).
    pub c: f64,
    /// How boundary nodes move (default `sliding`).
    pub boundary: BoundaryCondition,
    /// Upper bound on Picard iterations (default 1000).
    pub max_iterations: usize,
    /// Displacement tolerance in (u, v) units (default 1e-9).
    pub tolerance: f64,
    /// Stop rule (default `best`).
    pub stop: StopRule,
    /// `best`: iterations without improvement before stopping (default 50).
    pub patience: usize,
    /// Gauss rule for quadrilaterals (default 2 × 2).
    pub quadrature: Quadrature,
}

impl Default for Params {
    fn default() -> Self {
        Self {
            lambda2: DEFAULT_LAMBDA2,
            metric: TargetMetric::Coarse,
            c: -0.001,
            boundary: BoundaryCondition::Sliding,
            max_iterations: 1000,
            tolerance: 1e-9,
            stop: StopRule::Best,
            patience: 50,
            quadrature: Quadrature::Gauss2,
        }
    }
}

/// Default λ².
pub const DEFAULT_LAMBDA2: f64 = 0.002;

impl Params {
    /// Checks every field; the error names the field.
    pub fn validate(&self) -> Result<(), SolveError> {
        let bad = |field: &'static str, message: String| Err(SolveError::Param { field, message });
        if !self.lambda2.is_finite() || self.lambda2 < 0.0 {
            return bad(
                "lambda2",
                format!("must be a finite number ≥ 0, got {}", self.lambda2),
            );
        }
        if !self.c.is_finite() {
            return bad("c", format!("must be a finite number, got {}", self.c));
        }
        if self.max_iterations == 0 {
            return bad("max_iterations", "must be at least 1".into());
        }
        if !self.tolerance.is_finite() || self.tolerance < 0.0 {
            return bad(
                "tolerance",
                format!("must be a finite number ≥ 0, got {}", self.tolerance),
            );
        }
        if self.patience == 0 {
            return bad("patience", "must be at least 1".into());
        }
        Ok(())
    }
}

/// How many threads the solver may use (an explicit argument, as in faer).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Parallelism {
    /// One thread.
    Sequential,
    /// A pool of this many threads; 0 means one per core.
    Threads(usize),
}

/// Sizes and counts of the linear algebra, for the report.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SolverStats {
    /// Free unknowns for u and for v.
    pub unknowns: [usize; 2],
    /// Linear systems per iteration (1 when u and v share the free set, else 2).
    pub systems: usize,
    /// Factorisations and preconditioned-CG work over the run.
    pub linear: LinearStats,
    pub matrix_nnz: usize,
    pub factor_nnz: usize,
    /// Colours of the parallel assembly.
    pub colours: usize,
    pub threads: usize,
    /// Wall-clock seconds by phase, summed over the run.
    pub phases: PhaseSeconds,
}

/// Where the time of a run went, in wall-clock seconds summed over all
/// iterations (`setup` once, before the first).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PhaseSeconds {
    /// Topology, boundary constraints, sparsity pattern, symbolic
    /// factorisation and the initial quality.
    pub setup: f64,
    /// Reference positions of the target metric (eqs. 9–12).
    pub target_metric: f64,
    /// Metric, driving terms and element matrices (eqs. 5–8, 13–16).
    pub assembly: f64,
    /// Reduced systems: refill, factorisation or preconditioned CG.
    pub linear: f64,
    /// Fold and domain checks of the new iterate, with damping.
    pub fold_guard: f64,
    /// Surface positions and the quality of each iterate.
    pub quality: f64,
}

/// What an adaptation reports.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Report {
    pub surface: SurfaceInfo,
    pub params: Params,
    pub nodes: usize,
    pub cells: usize,
    /// The input mesh was clockwise and its cells were reversed.
    pub reoriented: bool,
    pub initial: QualitySummary,
    #[serde(rename = "final")]
    pub final_quality: QualitySummary,
    /// Picard iterations run.
    pub iterations: usize,
    /// The iteration whose nodes were returned (0: the input).
    pub returned_iteration: usize,
    pub stop_reason: StopReason,
    /// Iterations whose step was damped to avoid a new fold.
    pub damped_steps: usize,
    pub history: Vec<IterationRecord>,
    pub seconds: f64,
    pub solver: SolverStats,
}

/// The adapted mesh, its positions x(u, v), the report and per-cell quality.
#[derive(Clone, Debug)]
pub struct Adapted {
    pub mesh: Mesh,
    pub xyz: Vec<[f64; 3]>,
    pub report: Report,
    pub cell_quality: Vec<CellQuality>,
}

/// Why an adaptation failed.
#[derive(Debug, thiserror::Error)]
pub enum SolveError {
    #[error("parameter {field}: {message}")]
    Param {
        field: &'static str,
        message: String,
    },
    #[error("mesh: {0}")]
    Mesh(#[from] MeshError),
    #[error("assembly: {0}")]
    Assembly(#[from] assembly::AssemblyError),
    #[error("linear solve: {0}")]
    Linear(#[from] linear::LinearError),
    #[error("iteration {iteration} produced non-finite node coordinates")]
    NotFinite { iteration: usize },
    #[error("cancelled at iteration {iteration}")]
    Cancelled { iteration: usize },
    #[error("could not start the solver's threads: {0}")]
    Threads(String),
}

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
