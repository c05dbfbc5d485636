//! The reduced systems of the scalar Picard step: for each Dirichlet set
//! of [`Constraints`], K restricted to its free unknowns and the right-hand
//! sides −λ² f − K_fd a_d of the coordinates that share it (one system for
//! u and v when their sets agree, else one each).
//!
//! An unknown is a free node, or a seam pair of nodes sharing one unknown
//! (its rows and columns of K summed). Each system is refilled from the
//! assembly every Picard iteration and solved by an [`SpdSolver`] of its
//! own, warm-started from the caller's next iterate; the pass that refills
//! it also forms what the solve would otherwise spend a pass over the
//! matrix on (the start's residual, the smoother's diagonal).

use rayon::prelude::*;

use super::assembly::Assembly;
use super::constraints::Constraints;
use super::linear::amg::{bound_verdict, lanczos_estimate, merge_bounds};
use super::linear::{LinearError, LinearSolver, LinearStats, SpdSolver, System};
use super::sparse::Csr;

/// The vectors of the reduced systems' solves, which hold nothing between
/// solves: the unknowns, the warm start's residual, and the linear
/// algebra's own. One set serves every system of a run in turn and is kept
/// across iterations.
#[derive(Default)]
pub(crate) struct Workspace {
    x: Vec<f64>,
    /// The residual b − K_ff x of the warm start, every column, when the
    /// refill formed it (see [`ReducedSystem::refill`]).
    residual: Vec<f64>,
    linear: super::linear::Workspace,
    /// The Lanczos estimate of ρ(D⁻¹K) (NaN when it failed) for the K of an
    /// [`Assembly::version`], made by the first setup that needs it: every
    /// system whose matrix is K on its free nodes sets its finest smoother
    /// up with it (see [`lanczos_estimate`]). Kept across the systems of a
    /// Picard iteration, not across iterations: K is new each one.
    k_estimate: Option<(u64, f64)>,
}

/// The estimate of [`Workspace::k_estimate`] for the current K of `asm`,
/// made if `cache` holds none for it; None when it failed.
fn k_estimate(asm: &Assembly, cache: &mut Option<(u64, f64)>) -> Option<f64> {
    let version = asm.version();
    let estimate = match *cache {
        Some((v, e)) if v == version => e,
        _ => {
            let e = asm
                .inverse_diagonal()
                .map_or(f64::NAN, |dinv| lanczos_estimate(asm, &dinv));
            *cache = Some((version, e));
            e
        }
    };
    (estimate.is_finite() && estimate > 0.0).then_some(estimate)
}

/// The reduced entries of one system: for each row (or lower column), its
/// entries with their columns; entry e sums the full-K slots
/// `slots[slot_start[e]..slot_start[e + 1]]`.
struct Entries {
    ptr: Vec<usize>,
    idx: Vec<usize>,
    slot_start: Vec<u32>,
    slots: Vec<u32>,
}

/// Merges the rows of each unknown's nodes into reduced rows (all columns).
fn reduced_entries(
    asm: &Assembly,
    index: &[usize],
    node_start: &[usize],
    nodes: &[usize],
) -> Entries {
    let count = node_start.len() - 1;
    let mut out = Entries {
        ptr: vec![0],
        idx: vec![],
        slot_start: vec![0],
        slots: vec![],
    };
    let mut entries: Vec<(usize, usize)> = vec![];
    for jj in 0..count {
        entries.clear();
        for &j in &nodes[node_start[jj]..node_start[jj + 1]] {
            for s in asm.row_start[j]..asm.row_start[j + 1] {
                let ii = index[asm.col[s] as usize];
                if ii != usize::MAX {
                    entries.push((ii, s));
                }
            }
        }
        entries.sort_unstable();
        for (k, &(ii, s)) in entries.iter().enumerate() {
            if k == 0 || entries[k - 1].0 != ii {
                if k > 0 {
                    out.slot_start.push(out.slots.len() as u32);
                }
                out.idx.push(ii);
            }
            out.slots.push(s as u32);
        }
        if !entries.is_empty() {
            out.slot_start.push(out.slots.len() as u32);
        }
        out.ptr.push(out.idx.len());
    }
    // kept for the run: no growth slack
    out.slots.shrink_to_fit();
    out.slot_start.shrink_to_fit();
    out
}

/// The pattern of K_ff when every unknown is one node and the unknowns are
/// numbered in node order ([`Refill::Rows`]): row ii is the free part of
/// the row of node `nodes[ii]` of K, in K's order. The same rows as
/// [`reduced_entries`] (whose merge and sort are then the identity), formed
/// by blocks of rows in parallel and without the slot table.
fn free_rows(asm: &Assembly, index: &[usize], nodes: &[usize]) -> (Vec<usize>, Vec<u32>) {
    let blocks: Vec<(Vec<u32>, Vec<usize>)> = nodes
        .par_chunks(ROWS_PER_BLOCK)
        .map(|block| {
            let (mut idx, mut lens) = (Vec::new(), Vec::with_capacity(block.len()));
            for &j in block {
                let before = idx.len();
                let row = &asm.col[asm.row_start[j]..asm.row_start[j + 1]];
                // the unknowns are fewer than the nodes, which fit in 32 bits
                idx.extend(row.iter().filter_map(|&c| {
                    let ii = index[c as usize];
                    (ii != usize::MAX).then_some(ii as u32)
                }));
                lens.push(idx.len() - before);
            }
            (idx, lens)
        })
        .collect();
    let mut ptr = Vec::with_capacity(nodes.len() + 1);
    ptr.push(0);
    for &len in blocks.iter().flat_map(|b| &b.1) {
        ptr.push(ptr.last().unwrap() + len);
    }
    let mut idx = Vec::with_capacity(*ptr.last().unwrap());
    for (block, _) in &blocks {
        idx.extend_from_slice(block);
    }
    (ptr, idx)
}

/// How the entries of a reduced matrix are refilled from K each solve.
enum Refill {
    /// Every unknown is one node, numbered in node order (no seam pair): row
    /// ii of K_ff is the free part of K's row of its node, in the same order,
    /// so no table of slots is kept.
    Rows,
    /// Entry e sums K's entries at `slots[start[e]..start[e + 1]]`: with
    /// seam pairs, whose unknowns sum two nodes' rows and columns.
    Summed { start: Vec<u32>, slots: Vec<u32> },
}

/// Rows of a reduced matrix refilled by one task ([`Refill::Rows`]).
const ROWS_PER_BLOCK: usize = 2048;

/// The first `len` entries of every column, which keeps the rest.
fn split_heads<'a>(columns: &mut [&'a mut [f64]], len: usize) -> Vec<&'a mut [f64]> {
    columns
        .iter_mut()
        .map(|col| {
            let (head, tail) = std::mem::take(col).split_at_mut(len);
            *col = tail;
            head
        })
        .collect()
}

/// What one pass of a [`Refill::Rows`] refill reads.
struct RowsPass<'a> {
    asm: &'a Assembly,
    fixed: &'a [bool],
    lambda2: f64,
    uv: &'a [[f64; 2]],
    warm: &'a [[f64; 2]],
    nodes: &'a [usize],
    /// Row starts of the reduced matrix.
    ptr: &'a [usize],
}

impl RowsPass<'_> {
    /// Refills the reduced `rows` for the coordinates `coords`: their
    /// entries into `block`, the right-hand sides and the initial residuals
    /// into `rhs` and `res` (one column each), and 1/a_ii into `diag` when
    /// given. Returns the block's largest Gershgorin row bound and its first
    /// row whose diagonal is not positive and finite.
    fn block<const C: usize>(
        &self,
        coords: [usize; C],
        rows: std::ops::Range<usize>,
        block: &mut [f64],
        mut rhs: Vec<&mut [f64]>,
        mut res: Vec<&mut [f64]>,
        mut diag: Option<&mut [f64]>,
    ) -> (f64, Option<usize>) {
        let (asm, fixed, uv, warm) = (self.asm, self.fixed, self.uv, self.warm);
        let mut out = block;
        let (mut bound, mut bad) = (0.0f64, None);
        let smoother = diag.is_some();
        for (local, ii) in rows.enumerate() {
            let i = self.nodes[ii];
            // 0 − λ² f, not −λ² f: a zero stays +0 as before
            let mut b = coords.map(|c| 0.0 - self.lambda2 * asm.driving(c, i));
            // (K_ff x₀)_ii, summed as a row of spmv
            let mut kx = [0.0; C];
            let len = self.ptr[ii + 1] - self.ptr[ii];
            assert!(len <= out.len(), "reduced row {ii} changed");
            let (row_out, rest) = std::mem::take(&mut out).split_at_mut(len);
            out = rest;
            let (mut a_ii, mut row_abs) = (0.0, 0.0);
            let mut free = |j: usize, v: f64, o: &mut f64| {
                *o = v;
                for k in 0..C {
                    kx[k] += v * warm[j][coords[k]];
                }
                if smoother {
                    row_abs += v.abs();
                    if j == i {
                        a_ii = v;
                    }
                }
            };
            if asm.row_start[i + 1] - asm.row_start[i] == len {
                // no fixed column (most rows): K's row is the reduced row
                for ((j, v), o) in asm.row(i).zip(row_out) {
                    free(j, v, o);
                }
            } else {
                let mut row_out = row_out.iter_mut();
                for (j, v) in asm.row(i) {
                    if fixed[j] {
                        for k in 0..C {
                            b[k] -= v * uv[j][coords[k]];
                        }
                    } else {
                        let o = row_out
                            .next()
                            .expect("a reduced row as long as K's free part");
                        free(j, v, o);
                    }
                }
                assert!(row_out.next().is_none(), "reduced row {ii} changed");
            }
            for k in 0..C {
                rhs[k][local] = b[k];
                res[k][local] = b[k] - kx[k];
            }
            if let Some(d) = diag.as_mut() {
                if a_ii.is_finite() && a_ii > 0.0 {
                    d[local] = 1.0 / a_ii;
                    bound = bound.max(row_abs / a_ii);
                } else if bad.is_none() {
                    bad = Some(ii);
                }
            }
        }
        (bound, bad)
    }
}

/// What [`ReducedSystem::refill`] formed besides the matrix and the
/// right-hand sides.
struct Refilled {
    /// The initial residual of every column is in the workspace.
    residual: bool,
    /// The finest smoother's diagonal was written: its Gershgorin bound.
    finest_bound: Option<Result<f64, LinearError>>,
}

/// K restricted to the free nodes of one Dirichlet set, with the
/// right-hand sides of the coordinates (one or both) that share the set,
/// and the solver that keeps its strategy across the run.
pub(crate) struct ReducedSystem {
    /// The coordinates (0 = u, 1 = v) this system solves for.
    pub(crate) coords: Vec<usize>,
    /// The nodes of each reduced unknown (one, or a seam pair): those of
    /// unknown k are `nodes[node_start[k]..node_start[k + 1]]`.
    node_start: Vec<usize>,
    nodes: Vec<usize>,
    /// How the entries are refilled from K (see [`Refill`]).
    refill: Refill,
    /// K restricted to the free nodes (all of it: CG multiplies by it on
    /// both strategies), refilled in place from the assembly each solve.
    matrix: Csr,
    rhs: Vec<f64>,
    solver: SpdSolver,
}

impl std::fmt::Debug for ReducedSystem {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ReducedSystem")
            .field("coords", &self.coords)
            .field("unknowns", &self.unknowns())
            .field("solver", &self.solver)
            .finish()
    }
}

impl ReducedSystem {
    /// Builds the reduced pattern for the nodes with `fixed[i] == false`
    /// (node i using the unknown of `twin[i]`), and the solver `solver`
    /// picks for it (the direct strategy analyses the pattern once).
    pub(crate) fn new(
        asm: &Assembly,
        fixed: &[bool],
        twin: &[usize],
        coords: Vec<usize>,
        par: faer::Par,
        solver: LinearSolver,
    ) -> Result<Self, LinearError> {
        let n = fixed.len();
        let mut index = vec![usize::MAX; n];
        let mut count = 0;
        for i in 0..n {
            if !fixed[i] && twin[i] == i {
                index[i] = count;
                count += 1;
            }
        }
        for i in 0..n {
            if !fixed[i] && twin[i] != i {
                index[i] = index[twin[i]];
            }
        }
        let mut node_start = vec![0usize; count + 1];
        for &k in index.iter().filter(|k| **k != usize::MAX) {
            node_start[k + 1] += 1;
        }
        for k in 0..count {
            node_start[k + 1] += node_start[k];
        }
        let mut fill = node_start.clone();
        let mut nodes = vec![0usize; node_start[count]];
        for (i, &k) in index.iter().enumerate() {
            if k != usize::MAX {
                nodes[fill[k]] = i;
                fill[k] += 1;
            }
        }
        let (ptr, idx, refill) = if nodes.len() == count {
            // one node an unknown, numbered in node order: see Refill::Rows
            let (ptr, idx) = free_rows(asm, &index, &nodes);
            (ptr, idx, Refill::Rows)
        } else {
            let e = reduced_entries(asm, &index, &node_start, &nodes);
            let idx = e.idx.iter().map(|&j| j as u32).collect();
            let (start, slots) = (e.slot_start, e.slots);
            (e.ptr, idx, Refill::Summed { start, slots })
        };
        let entries = idx.len();
        let matrix = Csr {
            rows: count,
            cols: count,
            ptr,
            idx,
            val: vec![0.0; entries],
        };
        let solver = SpdSolver::new(&matrix, solver, par)?;
        Ok(Self {
            matrix,
            rhs: vec![0.0; count * coords.len()],
            coords,
            node_start,
            nodes,
            refill,
            solver,
        })
    }

    fn nodes_of(&self, k: usize) -> &[usize] {
        &self.nodes[self.node_start[k]..self.node_start[k + 1]]
    }

    pub(crate) fn unknowns(&self) -> usize {
        self.node_start.len() - 1
    }

    /// What this system's solves did so far.
    pub(crate) fn stats(&self) -> LinearStats {
        self.solver.stats()
    }

    /// Stored entries of the Cholesky factor (the coarsest level's for multigrid).
    pub(crate) fn factor_nnz(&self) -> usize {
        self.solver.factor_nnz()
    }

    /// Whether this system's multigrid hierarchies are safe (false on the
    /// direct strategy).
    #[cfg(test)]
    pub(crate) fn is_safe(&self) -> bool {
        self.solver.is_safe()
    }

    /// Whether this system is solved by multigrid-preconditioned CG.
    #[cfg(test)]
    pub(crate) fn is_multigrid(&self) -> bool {
        self.solver.is_multigrid()
    }

    /// Solves K_ff a_f = −λ² f_f − K_fd a_d for this system's coordinates with
    /// the current K. `uv` holds the Dirichlet values; `out` holds the warm
    /// start on entry and the free nodes' new values on return.
    pub(crate) fn solve(
        &mut self,
        asm: &Assembly,
        fixed: &[bool],
        lambda2: f64,
        uv: &[[f64; 2]],
        out: &mut [[f64; 2]],
        ws: &mut Workspace,
    ) -> Result<(), LinearError> {
        let m = self.unknowns();
        if m == 0 {
            return Ok(());
        }
        let columns = self.coords.len();
        let Workspace {
            x,
            residual,
            linear,
            k_estimate: cache,
        } = ws;
        residual.resize(m * columns, 0.0);
        let refilled = self.refill(asm, fixed, lambda2, uv, out, residual);
        x.resize(m * columns, 0.0);
        for (k, &c) in self.coords.iter().enumerate() {
            let (nodes, node_start) = (&self.nodes, &self.node_start);
            x[k * m..(k + 1) * m]
                .par_iter_mut()
                .enumerate()
                .with_min_len(4096)
                .for_each(|(ii, xi)| *xi = out[nodes[node_start[ii]]][c]);
        }
        // K_ff is a principal submatrix of K when each unknown is one node:
        // K's estimate of ρ serves its smoother
        let mut estimate = || k_estimate(asm, cache);
        let principal = matches!(self.refill, Refill::Rows);
        let sys = System {
            a: &self.matrix,
            b: &self.rhs,
            residual: refilled.residual.then_some(&residual[..]),
            finest_bound: refilled.finest_bound,
            estimate: principal
                .then_some(&mut estimate as &mut (dyn FnMut() -> Option<f64> + Send)),
        };
        self.solver.solve(sys, x, linear)?;
        for (k, &c) in self.coords.iter().enumerate() {
            for (ii, r) in x[k * m..(k + 1) * m].iter().enumerate() {
                for &i in self.nodes_of(ii) {
                    out[i][c] = *r;
                }
            }
        }
        Ok(())
    }

    /// Copies K_ff's entries from the assembly into `matrix` and forms the
    /// right-hand sides −λ² f_f − K_fd a_d of every coordinate. With
    /// [`Refill::Rows`] both come from one pass over K's rows (a row's free
    /// entries go to the matrix, its fixed ones into the right-hand sides).
    ///
    /// With [`Refill::Rows`] the same pass also forms CG's initial residual
    /// b − K_ff x₀ of every coordinate into `residual` from the warm start
    /// x₀ in `warm` (the sums of [`Csr::spmv`]'s rows, in the same
    /// order, so the same bits), which saves the solve a product with K_ff;
    /// and with a multigrid hierarchy kept as it is, it writes 1/a_ii into
    /// the finest smoother and returns the Gershgorin bound for
    /// [`System::finest_bound`] (the matrix is then read once, not
    /// three times).
    fn refill(
        &mut self,
        asm: &Assembly,
        fixed: &[bool],
        lambda2: f64,
        uv: &[[f64; 2]],
        warm: &[[f64; 2]],
        residual: &mut [f64],
    ) -> Refilled {
        let matrix = &mut self.matrix;
        let (coords, nodes, node_start) = (&self.coords, &self.nodes, &self.node_start);
        let m = matrix.rows;
        match &self.refill {
            Refill::Rows => {
                let mut dinv = self.solver.finest_dinv_mut();
                let smoother = dinv.is_some();
                // blocks of rows, each writing its own part of the values, of
                // every right-hand side column and of the smoother's diagonal
                let mut columns: Vec<&mut [f64]> = self.rhs.chunks_exact_mut(m).collect();
                let mut r_columns: Vec<&mut [f64]> = residual.chunks_exact_mut(m).collect();
                let mut blocks = Vec::with_capacity(m / ROWS_PER_BLOCK + 1);
                let mut rest = &mut matrix.val[..];
                for r0 in (0..m).step_by(ROWS_PER_BLOCK) {
                    let r1 = (r0 + ROWS_PER_BLOCK).min(m);
                    let (block, tail) =
                        std::mem::take(&mut rest).split_at_mut(matrix.ptr[r1] - matrix.ptr[r0]);
                    rest = tail;
                    let rhs = split_heads(&mut columns, r1 - r0);
                    let res = split_heads(&mut r_columns, r1 - r0);
                    let diag = dinv.as_mut().map(|d| {
                        let (head, tail) = std::mem::take(d).split_at_mut(r1 - r0);
                        *d = tail;
                        head
                    });
                    blocks.push((r0..r1, block, rhs, res, diag));
                }
                let pass = RowsPass {
                    asm,
                    fixed,
                    lambda2,
                    uv,
                    warm,
                    nodes,
                    ptr: &matrix.ptr,
                };
                // per block: the largest row bound and the first row whose
                // diagonal is not positive and finite (as amg's Gershgorin pass)
                let (bound, bad) = blocks
                    .into_par_iter()
                    .map(|(rows, block, rhs, res, diag)| match coords[..] {
                        [c] => pass.block([c], rows, block, rhs, res, diag),
                        [c, d] => pass.block([c, d], rows, block, rhs, res, diag),
                        _ => unreachable!("a system solves one or two coordinates"),
                    })
                    .reduce(|| (0.0, None), merge_bounds);
                Refilled {
                    residual: true,
                    finest_bound: smoother.then(|| bound_verdict(bound, bad)),
                }
            }
            Refill::Summed { start, slots } => {
                matrix
                    .val
                    .par_iter_mut()
                    .enumerate()
                    .with_min_len(4096)
                    .for_each(|(e, v)| {
                        *v = slots[start[e] as usize..start[e + 1] as usize]
                            .iter()
                            .map(|&s| asm.value(s as usize))
                            .sum()
                    });
                for (k, &c) in coords.iter().enumerate() {
                    let rhs = &mut self.rhs[k * m..(k + 1) * m];
                    rhs.par_iter_mut().enumerate().for_each(|(ii, r)| {
                        let mut b = 0.0;
                        for &i in &nodes[node_start[ii]..node_start[ii + 1]] {
                            b -= lambda2 * asm.driving(c, i);
                            for s in asm.row_start[i]..asm.row_start[i + 1] {
                                let j = asm.col[s] as usize;
                                if fixed[j] {
                                    b -= asm.value(s) * uv[j][c];
                                }
                            }
                        }
                        *r = b;
                    });
                }
                Refilled {
                    residual: false,
                    finest_bound: None,
                }
            }
        }
    }
}

/// The reduced systems of a run, one a Dirichlet set of [`Constraints`],
/// and the vectors their solves share.
pub(crate) struct ReducedSystems {
    systems: Vec<ReducedSystem>,
    workspace: Workspace,
}

impl ReducedSystems {
    /// One system for both coordinates when their Dirichlet sets agree (one
    /// factorisation or hierarchy serves both), else one each. With `safe`,
    /// multigrid hierarchies start safe (see [`LinearSolver::Auto`]).
    pub(crate) fn new(
        asm: &Assembly,
        constraints: &Constraints,
        par: faer::Par,
        solver: LinearSolver,
        safe: bool,
    ) -> Result<Self, LinearError> {
        let groups = if constraints.same_for_both() {
            vec![vec![0, 1]]
        } else {
            vec![vec![0], vec![1]]
        };
        let mut systems = groups
            .into_iter()
            .map(|coords| {
                let c = coords[0];
                let (fixed, twin) = (&constraints.fixed[c], &constraints.twin[c]);
                ReducedSystem::new(asm, fixed, twin, coords, par, solver)
            })
            .collect::<Result<Vec<_>, _>>()?;
        if safe {
            for sys in &mut systems {
                sys.solver.start_safe();
            }
        }
        Ok(ReducedSystems {
            systems,
            workspace: Workspace::default(),
        })
    }

    /// Every system solved with the current K and f of `asm`: `uv` holds the
    /// Dirichlet values, `out` the warm start on entry and the new nodes on
    /// return.
    pub(crate) fn solve(
        &mut self,
        asm: &Assembly,
        constraints: &Constraints,
        lambda2: f64,
        uv: &[[f64; 2]],
        out: &mut [[f64; 2]],
    ) -> Result<(), LinearError> {
        for sys in &mut self.systems {
            let fixed = &constraints.fixed[sys.coords[0]];
            sys.solve(asm, fixed, lambda2, uv, out, &mut self.workspace)?;
        }
        Ok(())
    }

    /// The systems.
    pub(crate) fn iter(&self) -> impl Iterator<Item = &ReducedSystem> {
        self.systems.iter()
    }

    /// How many systems (1 when u and v share the free set, else 2).
    pub(crate) fn len(&self) -> usize {
        self.systems.len()
    }

    /// What all solves did so far.
    pub(crate) fn stats(&self) -> LinearStats {
        self.iter()
            .fold(LinearStats::default(), |a, sys| a.combined(sys.stats()))
    }

    /// Stored entries of all Cholesky factors.
    pub(crate) fn factor_nnz(&self) -> usize {
        self.iter().map(ReducedSystem::factor_nnz).sum()
    }
}

#[cfg(test)]
mod tests {
    use super::super::assembly::{ElementParams, Quadrature};
    use super::super::constraints::BoundaryCondition;
    use super::super::generate;
    use super::super::linear::amg::{CycleWork, Hierarchy, RHO_SAFETY, VCycle, lanczos_largest};
    use super::super::linear::multigrid::{MG_FORCING, MG_MAX_ITERATIONS, MG_RTOL};
    use super::super::linear::pcg::{CgStop, CgWork, Start, pcg};
    use super::super::mesh::{Mesh, Topology};
    use super::super::sparse::dot;
    use super::super::surface::{Builtin, Surface};
    use super::super::target_metric::TargetMetric;
    use super::*;

    /// The element parameters of the Euclidean target metric, with f.
    fn euclidean() -> ElementParams {
        ElementParams {
            metric: TargetMetric::Euclidean,
            c: 0.0,
            driving: true,
            quadrature: Quadrature::Gauss2,
        }
    }

    /// The table's structured nu × nv grid and its assembly with the
    /// Euclidean target metric at the grid itself (the first iteration's K
    /// and f of a run from that grid).
    fn table_grid_assembly(nu: usize, nv: usize) -> (Mesh, Assembly) {
        let surface = Builtin::Table;
        let mesh = generate::structured(&surface.domain(), nu, nv).unwrap();
        let mut asm = Assembly::new(&mesh, Quadrature::Gauss2);
        asm.assemble(&mesh.cells, &mesh.uv, &mesh.uv, &surface, &euclidean())
            .unwrap();
        (mesh, asm)
    }

    /// The sliding boundary's constraints on `mesh`, and each coordinate's
    /// reduced system (direct path) of `asm`.
    fn sliding_systems(
        asm: &Assembly,
        mesh: &Mesh,
        surface: Builtin,
    ) -> (Constraints, Vec<ReducedSystem>) {
        sliding_systems_with(asm, mesh, surface, LinearSolver::Direct)
    }

    fn sliding_systems_with(
        asm: &Assembly,
        mesh: &Mesh,
        surface: Builtin,
        solver: LinearSolver,
    ) -> (Constraints, Vec<ReducedSystem>) {
        let topology = Topology::build(mesh).unwrap();
        let constraints = Constraints::new(
            BoundaryCondition::Sliding,
            mesh,
            &topology,
            &surface.domain(),
            surface.periodic(),
        );
        let systems = (0..2)
            .map(|c| {
                let (fixed, twin) = (&constraints.fixed[c], &constraints.twin[c]);
                ReducedSystem::new(asm, fixed, twin, vec![c], faer::Par::Seq, solver).unwrap()
            })
            .collect();
        (constraints, systems)
    }

    /// Every reduced matrix, refilled by rows (a plain surface) or by summed
    /// slots (the cylinder's periodic seam), is K on its free nodes with a
    /// seam pair's rows and columns added, and its right-hand side is
    /// −λ² f − K_fd a_d on the free nodes.
    #[test]
    fn reduced_systems_are_k_on_the_free_nodes_and_the_fixed_part_on_the_right() {
        for surface in [Builtin::Table, Builtin::Cylinder] {
            let mesh = generate::structured(&surface.domain(), 7, 6).unwrap();
            let mut asm = Assembly::new(&mesh, Quadrature::Gauss2);
            let p = euclidean();
            asm.assemble(&mesh.cells, &mesh.uv, &mesh.uv, &surface, &p)
                .unwrap();
            let (constraints, systems) = sliding_systems(&asm, &mesh, surface);
            let mut pairs = 0;
            for (c, mut sys) in systems.into_iter().enumerate() {
                let fixed = &constraints.fixed[c];
                pairs += sys.nodes.len() - sys.unknowns();
                let lambda2 = 0.7;
                // a warm start off the mesh's nodes, for the initial residual
                let warm: Vec<[f64; 2]> = (0..mesh.uv.len())
                    .map(|i| {
                        let t = i as f64;
                        [
                            mesh.uv[i][0] + 0.01 * t.sin(),
                            mesh.uv[i][1] + 0.02 * t.cos(),
                        ]
                    })
                    .collect();
                let mut residual = vec![0.0; sys.unknowns()];
                let refilled = sys.refill(&asm, fixed, lambda2, &mesh.uv, &warm, &mut residual);
                assert_eq!(refilled.residual, matches!(sys.refill, Refill::Rows));
                if refilled.residual {
                    let x0: Vec<f64> = (0..sys.unknowns())
                        .map(|ii| warm[sys.nodes[ii]][c])
                        .collect();
                    let mut kx = vec![0.0; sys.unknowns()];
                    sys.matrix.spmv(&x0, &mut kx);
                    for ii in 0..sys.unknowns() {
                        // the same sums as b − K_ff x₀ after spmv, to the bit
                        assert_eq!(
                            residual[ii].to_bits(),
                            (sys.rhs[ii] - kx[ii]).to_bits(),
                            "{surface:?} coordinate {c}: residual {ii}"
                        );
                    }
                }
                let k = |i: usize, j: usize| asm.slot(i, j).map_or(0.0, |s| asm.value(s));
                for ii in 0..sys.unknowns() {
                    // −λ² f_f − K_fd a_d, summed over a seam pair's nodes
                    let want: f64 = sys
                        .nodes_of(ii)
                        .iter()
                        .map(|&i| {
                            -lambda2 * asm.driving(c, i)
                                - (0..mesh.uv.len())
                                    .filter(|&j| fixed[j])
                                    .map(|j| k(i, j) * mesh.uv[j][c])
                                    .sum::<f64>()
                        })
                        .sum();
                    let got = sys.rhs[ii];
                    assert!(
                        (got - want).abs() <= 1e-12 * want.abs().max(1.0),
                        "{surface:?} coordinate {c}: right-hand side {ii} {got} against {want}"
                    );
                }
                for ii in 0..sys.unknowns() {
                    for jj in 0..sys.unknowns() {
                        let want: f64 = sys
                            .nodes_of(ii)
                            .iter()
                            .flat_map(|&i| sys.nodes_of(jj).iter().map(move |&j| (i, j)))
                            .map(|(i, j)| k(i, j))
                            .sum();
                        let (idx, val) = sys.matrix.row(ii);
                        let got = idx
                            .iter()
                            .position(|&j| j as usize == jj)
                            .map_or(0.0, |p| val[p]);
                        assert!(
                            (got - want).abs() <= 1e-12 * want.abs().max(1.0),
                            "{surface:?} coordinate {c}: ({ii}, {jj}) {got} against {want}"
                        );
                    }
                }
            }
            assert_eq!(
                pairs > 0,
                surface.periodic() != [false, false],
                "{surface:?}"
            );
        }
    }

    /// The run's first multigrid solve starts from the input mesh, whose
    /// error is the whole first step: it takes the nested-iteration start
    /// of [`Hierarchy`], and CG needs fewer iterations than from the
    /// input itself, to the same tolerance (the table 257², the first
    /// Picard iteration's u- and v-systems: 5 and 5 against 6 and 6; a
    /// wrong interpolation or sign in the start costs CG iterations).
    #[test]
    fn first_multigrid_solve_takes_the_nested_start() {
        let surface = Builtin::Table;
        let (mesh, asm) = table_grid_assembly(257, 257);
        let (constraints, mut systems) =
            sliding_systems_with(&asm, &mesh, surface, LinearSolver::Multigrid);
        let mut out = mesh.uv.clone();
        let mut ws = Workspace::default();
        for sys in &mut systems {
            let fixed = &constraints.fixed[sys.coords[0]];
            sys.solve(&asm, fixed, 0.002, &mesh.uv, &mut out, &mut ws)
                .unwrap();
            let (m, c) = (sys.unknowns(), sys.coords[0]);
            assert_eq!(sys.coords.len(), 1);
            // the same system again from the input, with and without the start
            let mut counts = vec![];
            for start in [Start::MayNest, Start::AsGiven] {
                let mut x: Vec<f64> = (0..m)
                    .map(|ii| mesh.uv[sys.nodes[sys.node_start[ii]]][c])
                    .collect();
                let b = &sys.rhs[..m];
                let stop = CgStop {
                    absolute: MG_RTOL * dot(b, b).sqrt(),
                    forcing: MG_FORCING,
                    max_iterations: MG_MAX_ITERATIONS,
                };
                let mut h = Hierarchy::build(&sys.matrix, false).unwrap();
                let (mut cycle, mut cg) = (CycleWork::default(), CgWork::default());
                let mut m = VCycle::new(&mut h, &mut cycle);
                counts.push(
                    pcg(
                        &sys.matrix,
                        &mut m,
                        &mut cg,
                        (b, None),
                        (&mut x, start),
                        stop,
                    )
                    .unwrap(),
                );
                for (ii, xi) in x.iter().enumerate() {
                    let got = out[sys.nodes[sys.node_start[ii]]][c];
                    assert!((xi - got).abs() < 1e-9, "{xi} against {got}");
                }
            }
            assert!(counts[0] < counts[1], "{counts:?}");
            // the solve itself took it (with K's estimate of ρ, as the runs do)
            assert!(
                sys.stats().cg_iterations < counts[1],
                "{} against {counts:?}",
                sys.stats().cg_iterations
            );
        }
    }

    /// A multigrid system whose CG fails (here: allowed one iteration) falls
    /// back to the direct path for good, and gives Cholesky's solution.
    #[test]
    fn failed_multigrid_solve_falls_back_to_cholesky() {
        let surface = Builtin::Table;
        let (mesh, asm) = table_grid_assembly(41, 33);
        let solve = |solver, max_iterations| {
            let (constraints, mut systems) = sliding_systems_with(&asm, &mesh, surface, solver);
            let mut out = mesh.uv.clone();
            let mut ws = Workspace::default();
            for sys in &mut systems {
                sys.solver.limit_multigrid_iterations(max_iterations);
                let fixed = &constraints.fixed[sys.coords[0]];
                sys.solve(&asm, fixed, 0.7, &mesh.uv, &mut out, &mut ws)
                    .unwrap();
            }
            (out, systems)
        };
        let (direct, _) = solve(LinearSolver::Direct, MG_MAX_ITERATIONS);
        let (multigrid, systems) = solve(LinearSolver::Multigrid, MG_MAX_ITERATIONS);
        let (fallen, fell) = solve(LinearSolver::Multigrid, 1);
        let moved = |a: &[[f64; 2]], b: &[[f64; 2]]| {
            a.iter()
                .zip(b)
                .map(|(p, q)| (p[0] - q[0]).abs().max((p[1] - q[1]).abs()))
                .fold(0.0, f64::max)
        };
        assert!(direct != mesh.uv, "the driving term moves the nodes");
        assert!(systems.iter().all(|s| s.is_multigrid()));
        assert!(moved(&direct, &multigrid) < 1e-8);
        for sys in &fell {
            assert!(!sys.is_multigrid());
            // the first setup, the safe retry, then one factorisation
            assert_eq!(sys.stats().multigrid_setups, 2);
            assert_eq!(sys.stats().factorisations, 1);
        }
        assert!(moved(&direct, &fallen) < 1e-12);
    }

    /// ρ(D⁻¹A) of each coordinate's reduced system (K on its free nodes)
    /// is at most ρ(D⁻¹K) (Cauchy's interlacing), and K's estimate of
    /// [`k_estimate`] times the safety factor bounds it, as the smoothers
    /// set up from it need; the estimate is made once for each K.
    #[test]
    fn k_estimate_bounds_every_reduced_system() {
        let surface = Builtin::Table;
        let mesh = generate::structured(&surface.domain(), 41, 33).unwrap();
        let mut asm = Assembly::new(&mesh, Quadrature::Gauss2);
        let p = euclidean();
        // positions off the grid (a smooth shear), so K is not a stencil
        let uv: Vec<[f64; 2]> = mesh
            .uv
            .iter()
            .map(|&[u, v]| [u + 0.05 * (3.0 * v).sin() * u * (1.0 - u), v])
            .collect();
        asm.assemble(&mesh.cells, &uv, &mesh.uv, &surface, &p)
            .unwrap();
        let mut cache = None;
        let estimate = k_estimate(&asm, &mut cache).unwrap();
        assert_eq!(cache, Some((asm.version(), estimate)));
        let k_dinv = asm.inverse_diagonal().unwrap();
        let k_rho = lanczos_largest(&asm, &k_dinv, 300);
        assert!(estimate <= k_rho * (1.0 + 1e-12), "{estimate} {k_rho}");
        let (constraints, systems) = sliding_systems(&asm, &mesh, surface);
        for (c, mut sys) in systems.into_iter().enumerate() {
            let fixed = &constraints.fixed[c];
            assert!(matches!(sys.refill, Refill::Rows));
            let mut residual = vec![0.0; sys.unknowns()];
            sys.refill(&asm, fixed, 0.7, &uv, &uv, &mut residual);
            let a = &sys.matrix;
            let dinv: Vec<f64> = a.diagonal().iter().map(|d| 1.0 / d).collect();
            let rho = lanczos_largest(a, &dinv, 300);
            assert!(
                rho <= k_rho * (1.0 + 1e-12),
                "coordinate {c}: {rho} {k_rho}"
            );
            assert!(
                rho <= RHO_SAFETY * estimate,
                "coordinate {c}: {rho} {estimate}"
            );
            // and near it: the smoother is not much looser than its own
            assert!(estimate <= 1.05 * rho, "coordinate {c}: {rho} {estimate}");
        }
        // the same K: kept; a new one: made again
        cache = Some((asm.version(), 1.25));
        assert_eq!(k_estimate(&asm, &mut cache), Some(1.25));
        asm.assemble(&mesh.cells, &mesh.uv, &mesh.uv, &surface, &p)
            .unwrap();
        let again = k_estimate(&asm, &mut cache).unwrap();
        assert_ne!(again, 1.25);
        assert_eq!(cache, Some((asm.version(), again)));
    }
}
