//! The nonlinear iteration (paper Eq. 32): Picard iterations with dilatation λ².
//!
//! The target metric depends on the nodes, so the grid equations are
//! nonlinear. Each iteration freezes the reference elements at the current
//! nodes, assembles K and f, and solves the two linear systems
//! K a^i = −λ² f^i (with the boundary values of the `constraints` module) for the
//! next nodes.
//!
//! ## Stopping
//! METHOD.md shows that once the target metric follows the mesh, every
//! iteration adds about the same displacement: a displacement tolerance may
//! never be reached, and the iteration count decides the result (the paper's
//! Table 1 is reproduced by a fixed ≈ 400 iterations). Three rules:
//! - `best` (the default): after each iteration the paper's quality metric is
//!   evaluated; the best iterate so far (fewest folded cells, then lowest mean
//!   deviation) is kept, and the run stops when it has not improved for
//!   `patience` iterations (default 50), when the displacement falls below
//!   `tolerance`, or after `max_iterations` (default 1000). It returns the best
//!   iterate, which beats the paper's own best column on Table 1.
//! - `tolerance`: stops when the largest nodal displacement in (u, v) is at
//!   most `tolerance` (default 1e-9), or after `max_iterations`; returns the last iterate.
//! - `iterations`: runs exactly `max_iterations`; returns the last iterate.
//!
//! The report's `stop_reason` says which rule ended the run.
//!
//! ## Fold safety
//! An iterate that would fold a cell that was not folded before (a corner
//! triangle with non-positive signed area in (u, v)), make such a cell
//! degenerate (a sliver the next assembly could not integrate; see
//! [`is_degenerate`](super::mesh::is_degenerate)), or put a node outside
//! the domain, is damped: the step is halved, up to [`MAX_HALVINGS`] times,
//! until no new fold appears. If no
//! damped step is valid the run stops with the last valid iterate
//! (`stop_reason: fold_guard`). The report counts damped steps. Folded (or
//! degenerate) input cells are not "new" folds: the coarse-grained metric
//! untangles them (planar untangling on a convex domain with a fixed boundary).

use std::time::Instant;

use rayon::prelude::*;

use super::assembly::{Assembly, ElementParams};
use super::constraints::Constraints;
use super::linear::LinearSolver;
use super::mesh::{Cell, CellState, Mesh, Topology, cell_state};
use super::params::{
    Adapted, Control, IterationInfo, IterationRecord, Params, PhaseSeconds, Progress, Report,
    SolveError, SolverStats, StopReason, StopRule,
};
use super::quality::{self, QualitySummary};
use super::reduced::ReducedSystems;
use super::surface::Surface;
use super::target_metric::{Seams, reference_positions};

/// How many times a step that folds a cell is halved before the run stops.
pub const MAX_HALVINGS: usize = 12;

/// None when `next` folds or degenerates a cell that `was` says was neither
/// ([`super::mesh::is_degenerate`]), or puts a node outside the domain;
/// else the number of cells folded at `next` (a cell folded in `was` may
/// stay folded).
///
/// Degenerate, not only folded: at a large λ² a step may shrink a cell by
/// orders of magnitude while its corner triangles stay positive, and the next
/// assembly cannot integrate a cell that thin.
///
/// Unless a node is outside the domain, `now` receives every cell's state at
/// `next`: the flags of the next iteration when `next` is taken, and the
/// folded cells its record counts, so the cells are not examined twice.
fn fold_check(
    mesh: &Mesh,
    was: &[CellState],
    next: &[[f64; 2]],
    surface: &dyn Surface,
    now: &mut [CellState],
) -> Option<usize> {
    let d = surface.domain();
    if next.par_iter().any(|p| !d.contains(*p)) {
        return None;
    }
    fold_check_cells(mesh, was, next, now)
}

/// [`fold_check`] for nodes known to be inside the domain: the cells alone.
fn fold_check_cells(
    mesh: &Mesh,
    was: &[CellState],
    next: &[[f64; 2]],
    now: &mut [CellState],
) -> Option<usize> {
    let (anew, folded) = now
        .par_iter_mut()
        .zip(mesh.cells.par_iter().zip(was))
        .with_min_len(1024)
        .fold(
            || (false, 0usize),
            |(anew, folded), (now, (c, was))| {
                *now = cell_state(next, c);
                (
                    anew | (now.degenerate && !was.degenerate),
                    folded + usize::from(now.folded),
                )
            },
        )
        .reduce(|| (false, 0), |a, b| (a.0 | b.0, a.1 + b.1));
    (!anew).then_some(folded)
}

/// The largest `hypot` of a run of node displacements, computed only for
/// the displacements that may be the largest: a displacement whose squared
/// length d₀² + d₁² (in floating point, within 2ε of the exact square) is
/// below `hypot²` by more than 16ε is shorter than `hypot` even after
/// `hypot`'s own rounding (within an ulp), so the maximum is the one over
/// every node, to the bit. Below 10⁻¹⁵⁰ the squares may lose their
/// relative accuracy (subnormal), above 10¹⁵⁰ they may overflow, and there
/// every displacement is measured.
#[derive(Clone, Copy, Debug, Default)]
struct LargestStep {
    hypot: f64,
    /// A squared length below this cannot be the largest (0: measure every one).
    below: f64,
}

impl LargestStep {
    #[inline]
    fn with(self, d: [f64; 2]) -> Self {
        if d[0] * d[0] + d[1] * d[1] < self.below {
            return self;
        }
        let h = d[0].hypot(d[1]);
        if h > self.hypot {
            let below = if h > 1e-150 && h < 1e150 {
                h * h * (1.0 - 16.0 * f64::EPSILON)
            } else {
                0.0
            };
            Self { hypot: h, below }
        } else {
            self
        }
    }
}

/// What one Picard iteration did.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Step {
    /// The iterate moved on (the step perhaps damped).
    Taken(IterationRecord),
    /// Every damped step folded a cell: the iterate stays where it was.
    FoldGuard,
}

/// The state of one adaptation between Picard iterations: what [`run`] sets
/// up once (topology, boundary constraints, sparsity pattern, reduced
/// systems) and the current iterate, advanced one iteration by
/// [`Stepper::step`]. Public, but not part of the API, for the benchmarks,
/// which time the phases of an iteration one by one
/// ([`Stepper::assemble`], [`Stepper::solve_linear`]).
#[doc(hidden)]
pub struct Stepper<'a> {
    mesh: &'a Mesh,
    surface: &'a dyn Surface,
    params: &'a Params,
    topology: Topology,
    constraints: Constraints,
    seams: Seams,
    asm: Assembly,
    systems: ReducedSystems,
    eparams: ElementParams,
    /// The quality of the input mesh.
    pub initial: QualitySummary,
    cur: Vec<[f64; 2]>,
    /// The last two steps of each node, a_k − a_{k−1} and a_{k−1} − a_{k−2}
    /// (zero before there were any), in f32: they only place the linear
    /// solves' starting point (see [`Stepper::solve_linear`]).
    steps: Vec<[[f32; 2]; 2]>,
    /// Iterations taken so far (how many of `steps` are real).
    taken: usize,
    next: Vec<[f64; 2]>,
    trial: Vec<[f64; 2]>,
    reference: Vec<[f64; 2]>,
    xyz: Vec<[f64; 3]>,
    /// The cells' states (folded, degenerate) at the current iterate.
    cell_states: Vec<CellState>,
    /// The cells' states at a candidate iterate (see [`fold_check`]).
    candidate_states: Vec<CellState>,
    /// Wall-clock seconds by phase so far.
    pub phases: PhaseSeconds,
    clock: Instant,
}

impl<'a> Stepper<'a> {
    /// Sets an adaptation up on a validated mesh and the topology its
    /// validation built (see [`Mesh::validate_with_topology`]), inside the
    /// thread pool the caller chose; `par` is the linear algebra's share of
    /// it.
    pub fn new(
        mesh: &'a Mesh,
        mut topology: Topology,
        surface: &'a dyn Surface,
        params: &'a Params,
        par: faer::Par,
        solver: LinearSolver,
    ) -> Result<Self, SolveError> {
        let start = Instant::now();
        let domain = surface.domain();
        let constraints = Constraints::new(
            params.boundary,
            mesh,
            &topology,
            &domain,
            surface.periodic(),
        );
        let seams = Seams::new(mesh, &topology, &domain, surface.periodic());
        topology.forget_edges();
        let asm = Assembly::new(mesh, params.quadrature);
        // see LinearSolver::Auto: triangles start on the safe hierarchies
        let safe = mesh.cells.iter().any(|c| matches!(c, Cell::Tri(_)));
        let systems = ReducedSystems::new(&asm, &constraints, par, solver, safe)?;
        let eparams = ElementParams {
            metric: params.metric,
            c: params.c,
            driving: params.lambda2 != 0.0,
            quadrature: params.quadrature,
        };
        let cur = mesh.uv.clone();
        let xyz = quality::positions(surface, &cur);
        finite_positions(&cur, &xyz, 0)?;
        let initial = quality::summarize(&mesh.cells, &cur, &xyz);
        let cell_states: Vec<CellState> =
            mesh.cells.par_iter().map(|c| cell_state(&cur, c)).collect();
        Ok(Stepper {
            mesh,
            surface,
            params,
            topology,
            constraints,
            seams,
            asm,
            systems,
            eparams,
            initial,
            next: cur.clone(),
            steps: vec![[[0.0; 2]; 2]; cur.len()],
            taken: 0,
            // allocated on the first damped step (most runs take none)
            trial: Vec::new(),
            reference: Vec::with_capacity(cur.len()),
            cur,
            xyz,
            candidate_states: vec![CellState::default(); cell_states.len()],
            cell_states,
            phases: PhaseSeconds {
                setup: start.elapsed().as_secs_f64(),
                ..PhaseSeconds::default()
            },
            clock: Instant::now(),
        })
    }

    /// The current iterate.
    pub fn nodes(&self) -> &[[f64; 2]] {
        &self.cur
    }

    /// Adds the seconds since the last lap to one phase.
    fn lap(&mut self, phase: fn(&mut PhaseSeconds) -> &mut f64) {
        let now = Instant::now();
        *phase(&mut self.phases) += (now - self.clock).as_secs_f64();
        self.clock = now;
    }

    /// The first two phases of an iteration: the target metric's reference
    /// positions and the assembly of K and f at the current iterate.
    pub fn assemble(&mut self) -> Result<(), SolveError> {
        self.clock = Instant::now();
        reference_positions(
            self.params.metric,
            &self.cur,
            &self.topology,
            &self.seams,
            &mut self.reference,
        );
        self.lap(|p| &mut p.target_metric);
        self.asm.assemble(
            &self.mesh.cells,
            &self.cur,
            &self.reference,
            self.surface,
            &self.eparams,
        )?;
        self.lap(|p| &mut p.assembly);
        Ok(())
    }

    /// The linear phase: every reduced system solved with the K and f of the
    /// last [`Stepper::assemble`], from the current iterate to the candidate
    /// next one (the iterate itself does not change, so this may be repeated).
    ///
    /// Each solve starts from the quadratic extrapolation of the last three
    /// iterates, 3 a_k − 3 a_{k−1} + a_{k−2} = a_k + 2 s_k − s_{k−1} with
    /// s_k = a_k − a_{k−1}: the iterates move smoothly from one iteration to
    /// the next (once the metric follows the mesh, by about the same step),
    /// so this starts CG far closer to the solution than a_k does. Measured
    /// (CG iterations over a run): corkscrew 101 × 51, 400 iterations, direct
    /// path, 2304 from a_k, 1671 from the linear extrapolation, 846 from this
    /// one (factorisations 39, 14, 7); table 317², 10 iterations, multigrid,
    /// 207, 128, 95. After the first iteration there is one step only, and
    /// the start is the linear extrapolation a_k + s_k (the quadratic one
    /// with s_{k−1} = 0 would double the first step, the largest of a run):
    /// CG iterations over 10 iterations, multigrid, table 317² 95 → 86 and
    /// 1001² 56 → 45; the same on the direct path (corkscrew 101 × 51, 400
    /// iterations, 848; Delaunay 2 × 10⁴ nodes, 20 iterations, 306 → 304).
    /// The residual tolerance decides the accuracy: [`super::linear::direct::CG_RTOL`]
    /// or [`super::linear::multigrid::MG_RTOL`] of ‖b‖, or where the forcing term
    /// [`super::linear::multigrid::MG_FORCING`] decides (random Delaunay meshes), a
    /// fraction of this start's residual. On such a mesh both extrapolations
    /// start farther than a_k itself (the early steps relax noise the next
    /// step no longer has), and still take fewer CG iterations than a_k to
    /// the same accuracy; the start nearest the solution in the plane of
    /// the last two steps took as many (docs/PERFORMANCE.md, "The later
    /// Delaunay iterations"). A coordinate that does not move has zero
    /// steps and starts exactly where it is.
    pub fn solve_linear(&mut self) -> Result<(), SolveError> {
        // a_k + 2 s_k − s_{k−1}; a_k + s_k while s_k is the only step
        let (ws, wt) = if self.taken >= 2 {
            (2.0, 1.0)
        } else {
            (1.0, 0.0)
        };
        self.next
            .par_iter_mut()
            .zip(self.cur.par_iter().zip(&self.steps))
            .with_min_len(4096)
            .for_each(|(n, (c, [s, t]))| {
                *n = std::array::from_fn(|i| {
                    // not c + 0, which would turn a −0 coordinate into +0
                    let d = ws * s[i] as f64 - wt * t[i] as f64;
                    if d == 0.0 { c[i] } else { c[i] + d }
                });
            });
        self.systems.solve(
            &self.asm,
            &self.constraints,
            self.params.lambda2,
            &self.cur,
            &mut self.next,
        )?;
        self.lap(|p| &mut p.linear);
        Ok(())
    }

    /// One whole Picard iteration, number `it`: [`Stepper::assemble`],
    /// [`Stepper::solve_linear`], the fold guard and the quality of the new iterate.
    pub fn step(&mut self, it: usize) -> Result<Step, SolveError> {
        self.assemble()?;
        self.solve_linear()?;
        let (mesh, surface) = (self.mesh, self.surface);
        // one pass over the nodes for both checks (a node that is not finite
        // is reported as such, not as outside the domain)
        let domain = surface.domain();
        let (not_finite, outside) = self
            .next
            .par_iter()
            .with_min_len(4096)
            .fold(
                || (false, false),
                |(nf, out), p| {
                    let finite = p[0].is_finite() && p[1].is_finite();
                    (nf | !finite, out | !domain.contains(*p))
                },
            )
            .reduce(|| (false, false), |a, b| (a.0 | b.0, a.1 | b.1));
        if not_finite {
            return Err(SolveError::NotFinite { iteration: it });
        }
        // fold safety: halve the step until no new fold appears
        let mut step = 1.0;
        let mut folded = if outside {
            None
        } else {
            fold_check_cells(
                mesh,
                &self.cell_states,
                &self.next,
                &mut self.candidate_states,
            )
        };
        if folded.is_none() {
            self.trial.resize(self.next.len(), [0.0; 2]);
            for _ in 0..MAX_HALVINGS {
                step *= 0.5;
                self.trial
                    .par_iter_mut()
                    .zip(self.cur.par_iter().zip(&self.next))
                    .for_each(|(t, (c, n))| {
                        *t = [c[0] + step * (n[0] - c[0]), c[1] + step * (n[1] - c[1])];
                    });
                folded = fold_check(
                    mesh,
                    &self.cell_states,
                    &self.trial,
                    surface,
                    &mut self.candidate_states,
                );
                if folded.is_some() {
                    break;
                }
            }
            if folded.is_none() {
                return Ok(Step::FoldGuard);
            }
            std::mem::swap(&mut self.next, &mut self.trial);
        }
        let nfolded = folded.expect("a step without a new fold");
        let displacement = self
            .steps
            .par_iter_mut()
            .zip(self.cur.par_iter().zip(&self.next))
            .fold(LargestStep::default, |largest, (s, (a, b))| {
                let d = [b[0] - a[0], b[1] - a[1]];
                *s = [[d[0] as f32, d[1] as f32], s[0]];
                largest.with(d)
            })
            .map(|largest| largest.hypot)
            .reduce(|| 0.0, f64::max);
        self.taken += 1;
        std::mem::swap(&mut self.cur, &mut self.next);
        std::mem::swap(&mut self.cell_states, &mut self.candidate_states);
        self.lap(|p| &mut p.fold_guard);
        quality::positions_into(surface, &self.cur, &mut self.xyz);
        finite_positions(&self.cur, &self.xyz, it)?;
        let mean = quality::mean_deviation(&mesh.cells, &self.xyz);
        self.lap(|p| &mut p.quality);
        Ok(Step::Taken(IterationRecord {
            iteration: it,
            displacement,
            mean_deviation_deg: mean,
            folded_cells: nfolded,
            step,
        }))
    }
}

/// Every node's surface position is finite, or the error names the first
/// node that is not, at iteration `iteration`.
fn finite_positions(uv: &[[f64; 2]], xyz: &[[f64; 3]], iteration: usize) -> Result<(), SolveError> {
    let bad = xyz
        .par_iter()
        .with_min_len(4096)
        .position_first(|p| !p.iter().all(|c| c.is_finite()));
    match bad {
        None => Ok(()),
        Some(node) => Err(SolveError::SurfaceNotFinite {
            iteration,
            node,
            u: uv[node][0],
            v: uv[node][1],
        }),
    }
}

/// A mesh that passed [`Mesh::validate_with_topology`], with the topology
/// it built and whether it reversed the cells.
pub(super) struct Validated {
    pub mesh: Mesh,
    pub topology: Topology,
    pub reoriented: bool,
}

/// Runs the Picard iteration on a validated mesh. Called by [`super::adapt`]
/// inside the thread pool the caller chose.
pub(super) fn run(
    Validated {
        mesh,
        topology,
        reoriented,
    }: Validated,
    surface: &dyn Surface,
    params: &Params,
    par: faer::Par,
    solver: LinearSolver,
    progress: &mut dyn Progress,
) -> Result<Adapted, SolveError> {
    let start = Instant::now();
    let mut s = Stepper::new(&mesh, topology, surface, params, par, solver)?;
    let initial = s.initial.clone();
    let mut best = (initial.folded_cells, initial.mean_deviation_deg, 0usize);
    // the best iterate's nodes are kept only where they may be returned
    let keep_best = params.stop == StopRule::Best;
    let mut best_uv = if keep_best { s.cur.clone() } else { vec![] };
    let mut history = Vec::new();
    let mut damped_steps = 0;
    let mut stop_reason = StopReason::MaxIterations;
    let mut iterations = 0;

    for it in 1..=params.max_iterations {
        let record = match s.step(it)? {
            Step::Taken(record) => record,
            Step::FoldGuard => {
                stop_reason = StopReason::FoldGuard;
                break;
            }
        };
        iterations = it;
        if record.step < 1.0 {
            damped_steps += 1;
        }
        history.push(record);
        let (displacement, mean, nfolded) = (
            record.displacement,
            record.mean_deviation_deg,
            record.folded_cells,
        );
        if (nfolded, mean) < (best.0, best.1) {
            best = (nfolded, mean, it);
            if keep_best {
                best_uv.copy_from_slice(&s.cur);
            }
        }
        let info = IterationInfo {
            iteration: it,
            max_iterations: params.max_iterations,
            displacement,
            mean_deviation_deg: mean,
            folded_cells: nfolded,
            best_iteration: best.2,
            best_mean_deviation_deg: best.1,
        };
        if progress.iteration(&info) == Control::Cancel {
            return Err(SolveError::Cancelled { iteration: it });
        }
        match params.stop {
            StopRule::Iterations => {}
            StopRule::Tolerance | StopRule::Best if displacement <= params.tolerance => {
                stop_reason = StopReason::Converged;
                break;
            }
            StopRule::Best if it - best.2 >= params.patience => {
                stop_reason = StopReason::NoImprovement;
                break;
            }
            _ => {}
        }
    }

    let (final_uv, returned) = match params.stop {
        StopRule::Best => (best_uv, best.2),
        _ => (std::mem::take(&mut s.cur), iterations),
    };
    let solver = SolverStats {
        unknowns: [s.constraints.free_count(0), s.constraints.free_count(1)],
        systems: s.systems.len(),
        linear: s.systems.stats(),
        matrix_nnz: s.asm.nnz(),
        factor_nnz: s.systems.factor_nnz(),
        colours: s.asm.colour_count(),
        threads: rayon::current_num_threads(),
        phases: s.phases,
    };
    // the solver's matrices and hierarchies go before the final quality's
    // arrays come (the run's peak memory was here)
    drop(s);
    let final_xyz = quality::positions(surface, &final_uv);
    let (final_quality, cell_quality): (QualitySummary, _) =
        quality::evaluate(&mesh.cells, &final_uv, &final_xyz);
    let report = Report {
        surface: surface.info(),
        params: params.clone(),
        nodes: mesh.uv.len(),
        cells: mesh.cells.len(),
        reoriented,
        initial,
        final_quality,
        iterations,
        returned_iteration: returned,
        stop_reason,
        damped_steps,
        history,
        seconds: start.elapsed().as_secs_f64(),
        solver,
    };
    Ok(Adapted {
        mesh: Mesh::new(final_uv, mesh.cells),
        xyz: final_xyz,
        report,
        cell_quality,
    })
}

#[cfg(test)]
mod tests {
    use super::super::constraints::BoundaryCondition;
    use super::super::generate::{self, Diagonal};
    use super::super::linear::LinearSolver;
    use super::super::mesh::{count_folded, is_degenerate};
    use super::super::params::{NoProgress, Parallelism};
    use super::super::surface::Builtin;
    use super::super::target_metric::TargetMetric;
    use super::*;
    use crate::solver::{adapt, adapt_with_solver};

    /// The largest change of a coordinate between two node sets.
    fn max_moved(a: &[[f64; 2]], b: &[[f64; 2]]) -> f64 {
        a.iter()
            .zip(b)
            .map(|(x, y)| (x[0] - y[0]).abs().max((x[1] - y[1]).abs()))
            .fold(0.0, f64::max)
    }

    fn params(lambda2: f64, boundary: BoundaryCondition, stop: StopRule, n: usize) -> Params {
        Params {
            lambda2,
            boundary,
            stop,
            max_iterations: n,
            ..Params::default()
        }
    }

    proptest::proptest! {
        /// The largest step measured with the squares' shortcut is the
        /// largest `hypot` of all, to the bit: lengths spread over many
        /// scales (subnormal to 10²⁰⁰), near-ties a few ulps apart, in
        /// runs of any order.
        #[test]
        fn largest_step_is_the_largest_hypot(
            steps in proptest::collection::vec(
                (-1.0f64..1.0, -1.0f64..1.0, -320i32..200, 0u64..4),
                0..64,
            ),
        ) {
            let mut d: Vec<[f64; 2]> = vec![];
            for &(a, b, e, ulps) in &steps {
                // ulps > 0: the previous step a few ulps longer (a near-tie)
                let next = match d.last() {
                    Some(&[pa, pb]) if ulps > 0 => [f64::from_bits(pa.to_bits() + ulps), pb],
                    _ => {
                        let scale = 10f64.powi(e);
                        [a * scale, b * scale]
                    }
                };
                d.push(next);
            }
            let want = d.iter().map(|x| x[0].hypot(x[1])).fold(0.0, f64::max);
            let got = d.iter().fold(LargestStep::default(), |l, &x| l.with(x)).hypot;
            proptest::prop_assert_eq!(got.to_bits(), want.to_bits());
        }
    }

    #[test]
    fn uniform_plane_grid_is_a_fixed_point() {
        let mesh = generate::structured(&Builtin::Plane.domain(), 21, 21).unwrap();
        for stop in [StopRule::Tolerance, StopRule::Iterations] {
            let p = params(0.0, BoundaryCondition::Fixed, stop, 5);
            let a = adapt(
                &mesh,
                &Builtin::Plane,
                &p,
                Parallelism::Sequential,
                &mut NoProgress,
            )
            .unwrap();
            let moved = max_moved(&mesh.uv, &a.mesh.uv);
            assert!(moved <= 1e-12, "{stop:?}: moved {moved}");
        }
    }

    /// The same invariant on the multigrid path: the warm start is the
    /// solution, so CG takes no iteration and no node moves.
    #[test]
    fn uniform_plane_grid_is_a_fixed_point_with_multigrid() {
        let mesh = generate::structured(&Builtin::Plane.domain(), 41, 41).unwrap();
        let p = params(0.0, BoundaryCondition::Fixed, StopRule::Iterations, 5);
        let a = adapt_with_solver(
            &mesh,
            &Builtin::Plane,
            &p,
            Parallelism::Threads(2),
            LinearSolver::Multigrid,
            &mut NoProgress,
        )
        .unwrap();
        let moved = max_moved(&mesh.uv, &a.mesh.uv);
        assert!(moved <= 1e-12, "moved {moved}");
        assert_eq!(a.report.solver.linear.multigrid_setups, 1);
        assert_eq!(a.report.solver.linear.factorisations, 0);
    }

    /// Multigrid CG and sparse Cholesky give the same iterates (to far below
    /// the displacement tolerance), with sliding edges and two systems, and
    /// the multigrid result does not depend on the thread count.
    #[test]
    fn multigrid_agrees_with_cholesky_and_ignores_thread_count() {
        let mesh = generate::structured(&Builtin::Corkscrew.domain(), 61, 31).unwrap();
        let p = params(0.002, BoundaryCondition::Sliding, StopRule::Iterations, 8);
        let run = |solver, par| {
            adapt_with_solver(&mesh, &Builtin::Corkscrew, &p, par, solver, &mut NoProgress).unwrap()
        };
        let direct = run(LinearSolver::Direct, Parallelism::Sequential);
        let mg1 = run(LinearSolver::Multigrid, Parallelism::Sequential);
        let mg2 = run(LinearSolver::Multigrid, Parallelism::Threads(2));
        assert_eq!(mg1.mesh.uv, mg2.mesh.uv);
        assert_eq!(mg1.report.solver.systems, 2);
        assert!(mg1.report.solver.linear.multigrid_setups >= 2);
        let diff = max_moved(&direct.mesh.uv, &mg1.mesh.uv);
        assert!(diff < 1e-8, "multigrid vs direct: {diff}");
    }

    /// On a random Delaunay mesh (cells of every shape) multigrid CG still
    /// gives Cholesky's iterates (to the forcing term's accuracy), on the
    /// safe hierarchies that meshes with triangles start on: one setup a
    /// system, no breakdown.
    #[test]
    fn multigrid_agrees_with_cholesky_on_delaunay_triangles() {
        let mesh = generate::delaunay(&Builtin::Corkscrew.domain(), 3000, 1).unwrap();
        let p = params(0.002, BoundaryCondition::Sliding, StopRule::Iterations, 4);
        let run = |solver| {
            adapt_with_solver(
                &mesh,
                &Builtin::Corkscrew,
                &p,
                Parallelism::Threads(2),
                solver,
                &mut NoProgress,
            )
            .unwrap()
        };
        let (direct, mg) = (run(LinearSolver::Direct), run(LinearSolver::Multigrid));
        // to the accuracy of the forcing term (linear::multigrid::MG_FORCING): within
        // 1e-5 of the mean spacing (the measured distance is 3.0e-7)
        let d = Builtin::Corkscrew.domain();
        let h = (d.width() * d.height() / mesh.uv.len() as f64).sqrt();
        let diff = max_moved(&direct.mesh.uv, &mg.mesh.uv);
        assert!(diff < 1e-5 * h, "multigrid vs direct: {diff}, spacing {h}");
        let linear = mg.report.solver.linear;
        assert_eq!(linear.factorisations, 0, "{linear:?}");
        // triangles start safe, quads on the estimated bounds
        let quads = generate::structured(&Builtin::Corkscrew.domain(), 40, 20).unwrap();
        for (m, safe) in [(&mesh, true), (&quads, false)] {
            let topology = Topology::build(m).unwrap();
            let (surface, par) = (&Builtin::Corkscrew, faer::Par::Seq);
            let s = Stepper::new(m, topology, surface, &p, par, LinearSolver::Multigrid).unwrap();
            assert!(s.systems.iter().all(|sys| sys.is_multigrid()));
            assert!(s.systems.iter().all(|sys| sys.is_safe() == safe));
        }
    }

    /// What the default path's multigrid costs above the direct path's
    /// size, as counts (not times): each system's hierarchy is set up once
    /// and kept, and CG stays within a few iterations a solve. Measured
    /// (release, 2 threads): the table 201² over 8 iterations 55 CG
    /// iterations in 16 solves (3.4 a solve, 4.5 on 81², 2.6 on 317²; 56,
    /// 72 and 44 before the first solve's nested-iteration start); the
    /// corkscrew's `delaunay:40000:1` over 4 iterations 89 in 8 (11.1 a
    /// solve). Before the smoother's interval [ρ/5, ρ] of
    /// [`super::super::linear::amg::CHEBYSHEV_LOWER`] (pyamg's [ρ/30, ρ]) they were
    /// 4.6, 6.6, 3.75 and 13.4 a solve. The bounds leave about a fifth
    /// more: that smoother (checked), a weaker prolongator or stop rule
    /// crosses them. And the first iteration alone on the raw
    /// `delaunay:100000:1`, where the rows of its slivers made CG stall:
    /// 15.0 a solve with the block smoother (20.0 on [ρ/30, ρ], and 26.5
    /// there with the point ℓ1 smoother on every row).
    #[test]
    fn default_multigrid_keeps_its_hierarchies_and_few_cg_iterations() {
        let d = Builtin::Table.domain();
        let table = (
            generate::structured(&d, 201, 201).unwrap(),
            Builtin::Table,
            8,
            4.2,
        );
        let d = Builtin::Corkscrew.domain();
        let random = (
            generate::delaunay(&d, 40_000, 1).unwrap(),
            Builtin::Corkscrew,
            4,
            13.0,
        );
        let raw = (
            generate::delaunay(&d, 100_000, 1).unwrap(),
            Builtin::Corkscrew,
            1,
            18.0,
        );
        for (mesh, surface, n, bound) in [table, random, raw] {
            let p = params(0.002, BoundaryCondition::Sliding, StopRule::Iterations, n);
            let a = adapt_with_solver(
                &mesh,
                &surface,
                &p,
                Parallelism::Threads(2),
                LinearSolver::Auto,
                &mut NoProgress,
            )
            .unwrap();
            let linear = a.report.solver.linear;
            assert_eq!(a.report.iterations, n);
            assert_eq!(linear.factorisations, 0, "{surface:?}: {linear:?}");
            assert_eq!(linear.multigrid_setups, 2, "{surface:?}: {linear:?}");
            assert_eq!(linear.multigrid_refreshes, 0, "{surface:?}: {linear:?}");
            assert_eq!(linear.cg_solves, 2 * n, "{surface:?}: {linear:?}");
            let per_solve = linear.cg_iterations as f64 / linear.cg_solves as f64;
            assert!(per_solve <= bound, "{surface:?}: {per_solve} a solve");
        }
    }

    /// A jittered plane grid with folded cells comes out unfolded and nearly
    /// uniform (planar untangling, convex domain, fixed boundary).
    #[test]
    fn folded_plane_mesh_is_untangled() {
        let d = Builtin::Plane.domain();
        let mut mesh = generate::structured(&d, 11, 11).unwrap();
        let mut rng = generate::SplitMix64::new(3);
        for p in mesh.uv.iter_mut() {
            if p[0] > 0.0 && p[0] < 1.0 && p[1] > 0.0 && p[1] < 1.0 {
                p[0] += (rng.next_f64() - 0.5) * 0.09;
                p[1] += (rng.next_f64() - 0.5) * 0.09;
            }
        }
        let before = count_folded(&mesh.uv, &mesh.cells);
        assert!(before > 0, "the test mesh must start folded");
        let p = params(0.0, BoundaryCondition::Fixed, StopRule::Best, 300);
        let a = adapt(
            &mesh,
            &Builtin::Plane,
            &p,
            Parallelism::Sequential,
            &mut NoProgress,
        )
        .unwrap();
        assert_eq!(a.report.initial.folded_cells, before);
        assert_eq!(a.report.final_quality.folded_cells, 0);
        assert!(
            a.report.final_quality.mean_deviation_deg < 1.0,
            "{}",
            a.report.final_quality.mean_deviation_deg
        );
    }

    /// Sliding: corners stay, edge nodes keep their fixed coordinate exactly.
    #[test]
    fn sliding_nodes_stay_on_their_edges() {
        let d = Builtin::Corkscrew.domain();
        let mut mesh = generate::structured(&d, 21, 11).unwrap();
        // the edge u = 0 written as −0: fixed coordinates come back bit for bit
        for p in mesh.uv.iter_mut().filter(|p| p[0] == 0.0) {
            p[0] = -0.0;
        }
        let p = params(0.002, BoundaryCondition::Sliding, StopRule::Iterations, 60);
        let a = adapt(
            &mesh,
            &Builtin::Corkscrew,
            &p,
            Parallelism::Threads(2),
            &mut NoProgress,
        )
        .unwrap();
        let mut slid = 0;
        for (x, y) in mesh.uv.iter().zip(&a.mesh.uv) {
            let e = d.edges_of(*x);
            let same = |c: usize| x[c].to_bits() == y[c].to_bits();
            if e.count() == 2 {
                assert!(same(0) && same(1), "corner moved: {x:?} -> {y:?}");
            } else if e.on_v_edge() {
                assert!(same(1), "{x:?} -> {y:?}");
                slid += (x[0] != y[0]) as usize;
            } else if e.on_u_edge() {
                assert!(same(0), "{x:?} -> {y:?}");
            }
        }
        assert!(slid > 0, "nodes on v = ±π/2 must slide in u");
        assert_eq!(a.report.final_quality.folded_cells, 0);
        assert!(a.report.final_quality.mean_deviation_deg < a.report.initial.mean_deviation_deg);
    }

    /// `best` returns the iterate with the lowest mean deviation it saw.
    /// The seam u = 0 = 2π of the corrugated surface is interior on the
    /// surface: the cells beside it adapt like the others (with seam nodes
    /// kept as boundary nodes of the coarse-grained metric they distorted to
    /// 29° here and the mean got worse).
    #[test]
    fn cells_beside_a_periodic_seam_are_not_distorted() {
        let mesh = generate::structured(&Builtin::Corrugated.domain(), 25, 13).unwrap();
        let p = params(0.2, BoundaryCondition::Sliding, StopRule::Iterations, 100);
        let a = adapt(
            &mesh,
            &Builtin::Corrugated,
            &p,
            Parallelism::Threads(2),
            &mut NoProgress,
        )
        .unwrap();
        let (initial, last) = (&a.report.initial, &a.report.final_quality);
        assert_eq!(last.folded_cells, 0);
        assert!(
            last.mean_deviation_deg < initial.mean_deviation_deg,
            "{} → {}",
            initial.mean_deviation_deg,
            last.mean_deviation_deg
        );
        assert!(last.max_deviation_deg < 15.0, "{}", last.max_deviation_deg);
    }

    #[test]
    fn best_rule_returns_the_best_iterate() {
        let d = Builtin::Corkscrew.domain();
        let mesh = generate::structured(&d, 26, 13).unwrap();
        let p = Params {
            patience: 20,
            ..params(0.005, BoundaryCondition::Sliding, StopRule::Best, 400)
        };
        let a = adapt(
            &mesh,
            &Builtin::Corkscrew,
            &p,
            Parallelism::Sequential,
            &mut NoProgress,
        )
        .unwrap();
        let r = &a.report;
        let min = r
            .history
            .iter()
            .map(|h| h.mean_deviation_deg)
            .fold(r.initial.mean_deviation_deg, f64::min);
        assert!((r.final_quality.mean_deviation_deg - min).abs() < 1e-9);
        assert_eq!(r.stop_reason, StopReason::NoImprovement);
        assert_eq!(r.iterations - r.returned_iteration, 20);
        assert_eq!(r.history[r.returned_iteration - 1].mean_deviation_deg, min);
    }

    #[test]
    fn iterations_rule_runs_exactly_the_count_and_progress_can_cancel() {
        let mesh = generate::structured(&Builtin::Corkscrew.domain(), 11, 6).unwrap();
        let p = params(0.002, BoundaryCondition::Sliding, StopRule::Iterations, 7);
        let mut seen = vec![];
        let a = adapt(
            &mesh,
            &Builtin::Corkscrew,
            &p,
            Parallelism::Sequential,
            &mut |i: &IterationInfo| {
                seen.push(i.iteration);
                Control::Continue
            },
        )
        .unwrap();
        assert_eq!(a.report.iterations, 7);
        assert_eq!(a.report.history.len(), 7);
        assert_eq!(seen, (1..=7).collect::<Vec<_>>());
        let err = adapt(
            &mesh,
            &Builtin::Corkscrew,
            &p,
            Parallelism::Sequential,
            &mut |i: &IterationInfo| {
                if i.iteration == 3 {
                    Control::Cancel
                } else {
                    Control::Continue
                }
            },
        )
        .unwrap_err();
        assert!(
            matches!(err, SolveError::Cancelled { iteration: 3 }),
            "{err}"
        );
    }

    /// Triangles and quads together, every target metric: no fold.
    #[test]
    fn hybrid_mesh_adapts_with_every_metric() {
        let d = Builtin::Table.domain();
        let quads = generate::structured(&d, 17, 17).unwrap();
        let tris = generate::split_triangles(&d, 17, 17, Diagonal::AntiDiagonal).unwrap();
        let mut cells = vec![];
        for (k, c) in quads.cells.iter().enumerate() {
            if k % 2 == 0 {
                cells.push(*c)
            } else {
                cells.extend_from_slice(&tris.cells[2 * k..2 * k + 2])
            }
        }
        let mesh = Mesh::new(quads.uv.clone(), cells);
        for metric in TargetMetric::ALL {
            let p = Params {
                metric,
                ..params(0.002, BoundaryCondition::Sliding, StopRule::Best, 150)
            };
            let a = adapt(
                &mesh,
                &Builtin::Table,
                &p,
                Parallelism::Sequential,
                &mut NoProgress,
            )
            .unwrap();
            assert_eq!(a.report.final_quality.folded_cells, 0, "{metric:?}");
        }
    }

    /// Found by the property `unfolded_input_never_folds`
    /// (`tests/properties.rs`; shrunk: a 116-point Delaunay mesh on a cubic
    /// graph, Euclidean metric, λ² ≈ 2.9, fixed boundary). At large λ² the
    /// driving term collapses a cell: every corner triangle stayed positive,
    /// so the fold guard took each step, but the cell's area fell 10–30× an
    /// iteration until the next assembly found it degenerate (det J ≈ 1e-16)
    /// and the run failed. These unjittered meshes fail the same way; the
    /// guard now damps a step that makes a cell degenerate, and the run ends
    /// on a mesh the assembly accepts.
    #[test]
    fn steps_that_collapse_a_cell_are_damped() {
        use TargetMetric::{Coarse, Euclidean};
        let (fixed, sliding) = (BoundaryCondition::Fixed, BoundaryCondition::Sliding);
        let saddle = Builtin::MonkeySaddle.domain();
        let table = Builtin::Table.domain();
        let corkscrew = Builtin::Corkscrew.domain();
        for (surface, mesh, metric, boundary, lambda2) in [
            (
                Builtin::MonkeySaddle,
                generate::split_triangles(&saddle, 9, 9, Diagonal::MainDiagonal).unwrap(),
                Coarse,
                sliding,
                10.0,
            ),
            (
                Builtin::Table,
                generate::split_triangles(&table, 9, 9, Diagonal::AntiDiagonal).unwrap(),
                Euclidean,
                fixed,
                3.0,
            ),
            (
                Builtin::Corrugated,
                generate::structured(&Builtin::Corrugated.domain(), 9, 9).unwrap(),
                Euclidean,
                sliding,
                3.0,
            ),
            (
                Builtin::Corkscrew,
                generate::delaunay(&corkscrew, 60, 1).unwrap(),
                Coarse,
                sliding,
                1.0,
            ),
        ] {
            let p = Params {
                metric,
                ..params(lambda2, boundary, StopRule::Iterations, 30)
            };
            let a = adapt(
                &mesh,
                &surface,
                &p,
                Parallelism::Sequential,
                &mut NoProgress,
            )
            .unwrap_or_else(|e| panic!("{}: {e}", surface.name()));
            let r = &a.report;
            assert!(
                r.damped_steps > 0 || r.stop_reason == StopReason::FoldGuard,
                "{}: {:?} after {} iterations",
                surface.name(),
                r.stop_reason,
                r.iterations
            );
            assert_eq!(r.final_quality.folded_cells, 0, "{}", surface.name());
            for (k, c) in a.mesh.cells.iter().enumerate() {
                assert!(
                    !is_degenerate(&a.mesh.uv, c),
                    "{}: cell {k}",
                    surface.name()
                );
            }
        }
    }

    #[test]
    fn bad_parameters_are_named() {
        let mesh = generate::structured(&Builtin::Plane.domain(), 3, 3).unwrap();
        for (p, field) in [
            (
                Params {
                    lambda2: -1.0,
                    ..Params::default()
                },
                "lambda2",
            ),
            (
                Params {
                    lambda2: f64::NAN,
                    ..Params::default()
                },
                "lambda2",
            ),
            (
                Params {
                    c: f64::INFINITY,
                    ..Params::default()
                },
                "c",
            ),
            (
                Params {
                    max_iterations: 0,
                    ..Params::default()
                },
                "max_iterations",
            ),
            (
                Params {
                    tolerance: -1.0,
                    ..Params::default()
                },
                "tolerance",
            ),
            (
                Params {
                    patience: 0,
                    ..Params::default()
                },
                "patience",
            ),
        ] {
            match adapt(
                &mesh,
                &Builtin::Plane,
                &p,
                Parallelism::Sequential,
                &mut NoProgress,
            ) {
                Err(SolveError::Param { field: f, .. }) => assert_eq!(f, field),
                other => panic!("{field}: {other:?}"),
            }
        }
    }

    /// A quadratic weight that makes I + c ∇f∇fᵀ indefinite fails loudly.
    #[test]
    fn indefinite_quadratic_metric_fails_loudly() {
        let mesh = generate::structured(&Builtin::Table.domain(), 21, 21).unwrap();
        let p = Params {
            metric: TargetMetric::CoarseQuadratic,
            c: -0.05,
            ..Params::default()
        };
        let err = adapt(
            &mesh,
            &Builtin::Table,
            &p,
            Parallelism::Sequential,
            &mut NoProgress,
        )
        .unwrap_err();
        assert!(err.to_string().contains("not positive definite"), "{err}");
    }
}

#[cfg(test)]
mod seam_tests {
    use super::super::constraints::BoundaryCondition;
    use super::super::generate;
    use super::super::params::{NoProgress, Parallelism};
    use super::super::surface::Builtin;
    use super::*;
    use crate::solver::adapt;

    /// On the corrugated surface (periodic in u) the nodes of u = 0 and
    /// u = 2π slide together: the seam stays closed.
    #[test]
    fn periodic_seam_stays_closed() {
        let d = Builtin::Corrugated.domain();
        let mesh = generate::structured(&d, 25, 25).unwrap();
        let p = Params {
            lambda2: 0.002,
            boundary: BoundaryCondition::Sliding,
            stop: StopRule::Iterations,
            max_iterations: 40,
            ..Params::default()
        };
        let a = adapt(
            &mesh,
            &Builtin::Corrugated,
            &p,
            Parallelism::Sequential,
            &mut NoProgress,
        )
        .unwrap();
        let nv = 25;
        let mut moved = 0.0f64;
        for j in 1..nv - 1 {
            let (lo, hi) = (a.mesh.uv[j], a.mesh.uv[24 * nv + j]);
            assert_eq!(lo[0], d.u0);
            assert_eq!(hi[0], d.u1);
            assert_eq!(lo[1], hi[1], "seam node pair {j} split");
            moved = moved.max((lo[1] - mesh.uv[j][1]).abs());
        }
        assert!(moved > 0.0, "seam nodes must be free to slide");
        assert_eq!(a.report.final_quality.folded_cells, 0);
    }
}
