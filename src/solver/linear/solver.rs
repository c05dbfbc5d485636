//! Which strategy solves a system, and the state it keeps across a run.

use super::super::sparse::Csr;
use super::amg::CycleWork;
use super::direct::Direct;
use super::error::LinearError;
use super::multigrid::{MG_MAX_ITERATIONS, Multigrid};
use super::pcg::CgWork;
use super::system::{LinearStats, System};

/// Systems with more unknowns than this are solved by multigrid CG under
/// [`LinearSolver::Auto`], smaller ones by sparse Cholesky: the two cost
/// about the same near 3 × 10⁴ unknowns, and below, the exact factor costs
/// nothing extra.
pub(crate) const DIRECT_MAX_UNKNOWNS: usize = 30_000;

/// Which linear solver the reduced systems use.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum LinearSolver {
    /// Sparse Cholesky up to `DIRECT_MAX_UNKNOWNS` unknowns, multigrid CG
    /// above. Meshes with triangles follow the same rule and start on safe
    /// hierarchies (`SpdSolver::start_safe`): on random Delaunay meshes
    /// the Jacobi smoother with the estimated bound lets CG break down (the
    /// local modes of badly shaped cells escape the Lanczos steps), and a
    /// safe start costs one setup a system instead of two. A system whose
    /// CG fails on the safe hierarchy falls back to the direct strategy.
    #[default]
    Auto,
    /// Always sparse Cholesky (with CG on a stale factor).
    Direct,
    /// Always CG with the smoothed-aggregation multigrid preconditioner.
    Multigrid,
}

impl LinearSolver {
    fn multigrid(self, unknowns: usize) -> bool {
        match self {
            LinearSolver::Auto => unknowns > DIRECT_MAX_UNKNOWNS,
            LinearSolver::Direct => false,
            LinearSolver::Multigrid => true,
        }
    }
}

/// The vectors of a solve that hold nothing between solves: the warm start
/// kept for a retry, CG's and the V-cycle's. One set serves every system
/// of a run in turn and is kept across iterations, so no solve takes fresh
/// pages.
#[derive(Default)]
pub(crate) struct Workspace {
    start: Vec<f64>,
    cg: CgWork,
    cycle: CycleWork,
}

/// How a system is solved.
#[derive(Debug)]
enum Strategy {
    Direct(Direct),
    Multigrid(Multigrid),
}

/// How one SPD system is solved over a run: its strategy, with what it
/// keeps between solves (a factor, a hierarchy), and its counts.
#[derive(Debug)]
pub(crate) struct SpdSolver {
    strategy: Strategy,
    /// Parallelism of the factorisations (also for a system that falls back
    /// to the direct strategy from multigrid).
    par: faer::Par,
    /// Multigrid-preconditioned CG iterations allowed before a solve fails
    /// ([`MG_MAX_ITERATIONS`]; fewer in tests of the fallback).
    mg_max_iterations: usize,
    /// Counters for the report.
    stats: LinearStats,
}

impl SpdSolver {
    /// The strategy `choice` picks for A's size, set up for A's pattern
    /// (A's values come with each solve).
    pub(crate) fn new(a: &Csr, choice: LinearSolver, par: faer::Par) -> Result<Self, LinearError> {
        let strategy = if choice.multigrid(a.rows) {
            Strategy::Multigrid(Multigrid::new())
        } else {
            Strategy::Direct(Direct::new(a, par)?)
        };
        Ok(SpdSolver {
            strategy,
            par,
            mg_max_iterations: MG_MAX_ITERATIONS,
            stats: LinearStats::default(),
        })
    }

    /// What the solves did so far.
    pub(crate) fn stats(&self) -> LinearStats {
        self.stats
    }

    /// Sets multigrid hierarchies up safe from the start
    /// ([`super::amg::Hierarchy::safe`]: ℓ1 smoothers, no estimate) instead
    /// of after a first CG breakdown; nothing for the direct strategy.
    pub(crate) fn start_safe(&mut self) {
        if let Strategy::Multigrid(mg) = &mut self.strategy {
            mg.start_safe();
        }
    }

    /// Whether the multigrid hierarchies are safe (false for direct).
    #[cfg(test)]
    pub(crate) fn is_safe(&self) -> bool {
        matches!(&self.strategy, Strategy::Multigrid(mg) if mg.is_safe())
    }

    /// Whether the system is solved by multigrid-preconditioned CG.
    #[cfg(test)]
    pub(crate) fn is_multigrid(&self) -> bool {
        matches!(self.strategy, Strategy::Multigrid(_))
    }

    /// Fewer multigrid-preconditioned CG iterations before a solve fails.
    #[cfg(test)]
    pub(crate) fn limit_multigrid_iterations(&mut self, max_iterations: usize) {
        self.mg_max_iterations = max_iterations;
    }

    /// Stored entries of the Cholesky factor (the coarsest level's for
    /// multigrid).
    pub(crate) fn factor_nnz(&self) -> usize {
        match &self.strategy {
            Strategy::Direct(d) => d.factor_nnz(),
            Strategy::Multigrid(mg) => mg.factor_nnz(),
        }
    }

    /// Where the owner's refill may write 1/a_ii of the next solve's A (a
    /// multigrid hierarchy kept as it is, with the estimated bound), to
    /// return the Gershgorin bound as [`System::finest_bound`]: the matrix
    /// is then read once, not three times.
    pub(crate) fn finest_dinv_mut(&mut self) -> Option<&mut [f64]> {
        match &mut self.strategy {
            Strategy::Direct(_) => None,
            Strategy::Multigrid(mg) => mg.finest_dinv_mut(),
        }
    }

    /// Solves A X = B for every column of `sys.b` into `x` (column-major,
    /// the warm start on entry). A multigrid solve that fails on its safe
    /// retry falls back to the direct strategy, for the rest of the run:
    /// CG on a safe hierarchy cannot break down in exact arithmetic but may
    /// run out of iterations, and the direct strategy solves any SPD system.
    pub(crate) fn solve(
        &mut self,
        sys: System<'_>,
        x: &mut [f64],
        ws: &mut Workspace,
    ) -> Result<(), LinearError> {
        let Workspace { start, cg, cycle } = ws;
        let (a, b, r0) = (sys.a, sys.b, sys.residual);
        let stats = &mut self.stats;
        let outcome = match &mut self.strategy {
            Strategy::Direct(d) => return d.solve((a, b), x, r0, cg, stats),
            Strategy::Multigrid(mg) => {
                mg.solve(sys, x, (start, cg, cycle), stats, self.mg_max_iterations)
            }
        };
        match outcome {
            Err(LinearError::NotConverged { .. } | LinearError::Breakdown { .. }) => {
                let mut direct = Direct::new(a, self.par)?;
                x.copy_from_slice(start);
                let solved = direct.solve((a, b), x, r0, cg, &mut self.stats);
                self.strategy = Strategy::Direct(direct);
                solved
            }
            other => other,
        }
    }
}
