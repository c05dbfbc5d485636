//! What an adaptation takes and gives: its parameters ([`Params`]), the
//! observer of its iterations ([`Progress`]), its result ([`Adapted`] with
//! its [`Report`]) and why it failed ([`SolveError`]).

use serde::{Deserialize, Serialize};

use super::assembly::{AssemblyError, Quadrature};
use super::constraints::BoundaryCondition;
use super::linear::{LinearError, LinearStats};
use super::mesh::{Mesh, MeshError};
use super::quality::{CellQuality, QualitySummary};
use super::surface::SurfaceInfo;
use super::target_metric::TargetMetric;

/// The parameters of one adaptation. Every field has a default
/// ([`Params::default`]); see [`super::picard`] for the stop rules.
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
    Assembly(#[from] AssemblyError),
    #[error("linear solve: {0}")]
    Linear(#[from] LinearError),
    #[error("iteration {iteration} produced non-finite node coordinates")]
    NotFinite { iteration: usize },
    /// The surface has no finite position at a node: the mesh reaches a
    /// pole or a singularity of the surface (a node of the input at
    /// iteration 0).
    #[error(
        "the surface is not finite at node {node}, (u, v) = ({u}, {v}) (iteration {iteration})"
    )]
    SurfaceNotFinite {
        iteration: usize,
        node: usize,
        u: f64,
        v: f64,
    },
    #[error("cancelled at iteration {iteration}")]
    Cancelled { iteration: usize },
    #[error("could not start the solver's threads: {0}")]
    Threads(String),
}

/// Which rule ends the iteration.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StopRule {
    /// Keep the best iterate by the paper's quality metric; stop after
    /// `patience` iterations without improvement.
    #[default]
    Best,
    /// Stop when the displacement is at most `tolerance`.
    Tolerance,
    /// Run exactly `max_iterations`.
    Iterations,
}

impl StopRule {
    pub fn name(self) -> &'static str {
        match self {
            StopRule::Best => "best",
            StopRule::Tolerance => "tolerance",
            StopRule::Iterations => "iterations",
        }
    }

    pub fn from_name(s: &str) -> Option<Self> {
        [StopRule::Best, StopRule::Tolerance, StopRule::Iterations]
            .into_iter()
            .find(|r| r.name() == s)
    }
}

/// Why the iteration ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StopReason {
    /// The displacement fell to `tolerance` or below.
    Converged,
    /// `best`: the quality did not improve for `patience` iterations.
    NoImprovement,
    /// `max_iterations` were run.
    MaxIterations,
    /// A step would have folded a cell (or made it degenerate) even after damping.
    FoldGuard,
}

/// What an observer learns after each iteration.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct IterationInfo {
    pub iteration: usize,
    pub max_iterations: usize,
    /// Largest nodal displacement in (u, v) in this iteration.
    pub displacement: f64,
    /// Mean deviation from orthogonality of this iterate, degrees.
    pub mean_deviation_deg: f64,
    pub folded_cells: usize,
    /// The best iterate so far (by folded cells, then mean deviation).
    pub best_iteration: usize,
    pub best_mean_deviation_deg: f64,
}

/// Whether to go on.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Control {
    Continue,
    Cancel,
}

/// Observes the iterations and may cancel the run. Called on the solver's
/// thread after every iteration; `Send` so that a service can hand the solve
/// to a worker thread.
pub trait Progress: Send {
    fn iteration(&mut self, info: &IterationInfo) -> Control;
}

impl<F: FnMut(&IterationInfo) -> Control + Send> Progress for F {
    fn iteration(&mut self, info: &IterationInfo) -> Control {
        self(info)
    }
}

/// An observer that never cancels.
pub struct NoProgress;

impl Progress for NoProgress {
    fn iteration(&mut self, _: &IterationInfo) -> Control {
        Control::Continue
    }
}

/// One row of the report's history.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct IterationRecord {
    pub iteration: usize,
    pub displacement: f64,
    pub mean_deviation_deg: f64,
    pub folded_cells: usize,
    /// Step length after damping (1 when the full step was taken).
    pub step: f64,
}
