//! Boundary conditions as per-coordinate Dirichlet sets, and the reduced
//! linear systems on the free nodes.
//!
//! - `fixed`: every node on the mesh boundary keeps both coordinates.
//! - `sliding`: a boundary node on a domain edge moves along that edge: on an
//!   edge v = const its u is free (v fixed), on an edge u = const its v is
//!   free; corners (on two edges) are fixed. Boundary nodes that lie on no
//!   domain edge (a mesh covering part of the domain, or with holes) are fixed.
//!
//! Nodes no cell uses are fixed in both coordinates. The Dirichlet values are
//! the nodes' input positions, so a sliding node stays exactly on its edge.
//!
//! On a surface periodic in u (or v) the two domain edges u = u0 and u = u1
//! are one seam on the surface. With `sliding`, a node on one side and the
//! node at the same v on the other side share one unknown for v, so the seam
//! stays closed; a seam node without a partner keeps its position.

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::assembly::Assembly;
use super::linear::LinearError;
use super::linear::amg::{self, CycleWork, Hierarchy, VCycle};
use super::linear::cholesky::{Cholesky, lower_triangle};
use super::linear::pcg::{self, CgFailure, CgStop, CgWork};
use super::mesh::{Mesh, Topology};
use super::sparse::{Csr, dot};
use super::surface::Domain;

/// How boundary nodes may move.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BoundaryCondition {
    /// Every boundary node stays where it is.
    Fixed,
    /// Boundary nodes slide along the domain edge they lie on; corners stay.
    #[default]
    Sliding,
}

impl BoundaryCondition {
    pub fn name(self) -> &'static str {
        match self {
            BoundaryCondition::Fixed => "fixed",
            BoundaryCondition::Sliding => "sliding",
        }
    }

    pub fn from_name(s: &str) -> Option<Self> {
        match s {
            "fixed" => Some(BoundaryCondition::Fixed),
            "sliding" => Some(BoundaryCondition::Sliding),
            _ => None,
        }
    }
}

/// For each coordinate (u, v), which nodes keep their value, and which free
/// nodes share an unknown with another (across a periodic seam).
#[derive(Clone, Debug, PartialEq)]
pub struct Constraints {
    pub fixed: [Vec<bool>; 2],
    /// `twin[c][i]` is the node whose coordinate-c unknown node i uses
    /// (i itself, except for the second node of a seam pair).
    pub twin: [Vec<usize>; 2],
}

impl Constraints {
    pub fn new(
        bc: BoundaryCondition,
        mesh: &Mesh,
        topology: &Topology,
        domain: &Domain,
        periodic: [bool; 2],
    ) -> Self {
        let n = mesh.uv.len();
        let mut fixed = [vec![false; n], vec![false; n]];
        let edges = topology.domain_edges(mesh, domain);
        for i in 0..n {
            if topology.unused[i] {
                fixed[0][i] = true;
                fixed[1][i] = true;
            } else if topology.on_boundary[i] {
                match bc {
                    BoundaryCondition::Fixed => {
                        fixed[0][i] = true;
                        fixed[1][i] = true;
                    }
                    BoundaryCondition::Sliding => {
                        let e = edges[i];
                        // on no domain edge: fixed; on a u-edge: u fixed; on a v-edge: v fixed
                        fixed[0][i] = e.on_u_edge() || !e.any();
                        fixed[1][i] = e.on_v_edge() || !e.any();
                    }
                }
            }
        }
        let mut twin = [(0..n).collect::<Vec<_>>(), (0..n).collect::<Vec<_>>()];
        // seam across u = u0 ~ u1 ties v; across v = v0 ~ v1 ties u
        for (dir, &is_periodic) in periodic.iter().enumerate() {
            let tied = 1 - dir;
            if !is_periodic || bc == BoundaryCondition::Fixed {
                continue;
            }
            let side = |max: bool| -> Vec<usize> {
                let mut v: Vec<usize> = (0..n)
                    .filter(|&i| !fixed[tied][i])
                    .filter(|&i| {
                        let e = edges[i];
                        match (dir, max) {
                            (0, false) => e.u_min,
                            (0, true) => e.u_max,
                            (_, false) => e.v_min,
                            (_, true) => e.v_max,
                        }
                    })
                    .collect();
                v.sort_by(|&a, &b| mesh.uv[a][tied].total_cmp(&mesh.uv[b][tied]));
                v
            };
            let (lo, hi) = (side(false), side(true));
            let tol = domain.tolerance();
            let (mut a, mut b) = (0, 0);
            let mut paired = vec![false; n];
            while a < lo.len() && b < hi.len() {
                let (x, y) = (mesh.uv[lo[a]][tied], mesh.uv[hi[b]][tied]);
                if (x - y).abs() <= tol {
                    twin[tied][hi[b]] = lo[a];
                    paired[lo[a]] = true;
                    paired[hi[b]] = true;
                    a += 1;
                    b += 1;
                } else if x < y {
                    a += 1;
                } else {
                    b += 1;
                }
            }
            for &i in lo.iter().chain(&hi) {
                if !paired[i] {
                    fixed[tied][i] = true;
                }
            }
        }
        Constraints { fixed, twin }
    }

    /// Both coordinates have the same unknowns (one factorisation serves both).
    pub fn same_for_both(&self) -> bool {
        self.fixed[0] == self.fixed[1] && self.twin[0] == self.twin[1]
    }

    /// Unknowns of coordinate `coord` (free nodes, a seam pair counted once).
    pub fn free_count(&self, coord: usize) -> usize {
        (0..self.fixed[coord].len())
            .filter(|&i| !self.fixed[coord][i] && self.twin[coord][i] == i)
            .count()
    }
}

/// Conjugate-gradient iterations allowed with a stale factor before the
/// system is refactorised and solved directly.
pub const MAX_CG_ITERATIONS: usize = 40;
/// Relative residual ‖r‖ ≤ CG_RTOL ‖b‖ ends the CG iteration (direct path).
///
/// As for [`MG_RTOL`], CG works on the Picard update alone (warm start near
/// the solution). Measured against 1e-13 on the corkscrew, 101 × 51,
/// λ² = 0.002, 400 iterations: 4.2 instead of 4.6 CG iterations a solve and
/// 10 instead of 37 refactorisations (linear phase 1.10 s against 1.36 s),
/// and the final mean deviation differs by 7e-7 degrees.
pub const CG_RTOL: f64 = 1e-10;

/// Reduced systems with more unknowns than this are solved by CG with the
/// multigrid preconditioner of [`super::amg`], smaller ones by sparse
/// Cholesky (see [`LinearSolver::Auto`] for the measurement behind it).
pub const DIRECT_MAX_UNKNOWNS: usize = 30_000;
/// Relative residual ‖r‖ ≤ MG_RTOL ‖b‖ ends multigrid-preconditioned CG
/// (as does the forcing term [`MG_FORCING`], whichever comes first).
///
/// The solve need only be accurate relative to the Picard update: each
/// iteration starts near the solution, so CG works on the update alone
/// (from the current nodes the residual was about 2e-7 of ‖b‖ at 10⁶ nodes
/// on the table surface, so CG reduced it by some 2000×; the extrapolated
/// start of [`super::picard::Stepper::solve_linear`] leaves less to do). Measured effect: the iterates
/// agree with Cholesky's to 1e-8 in (u, v) (test
/// `multigrid_agrees_with_cholesky_and_ignores_thread_count`) and the final
/// mean deviation after 5 iterations at 10⁶ nodes to 3e-8 degrees. A mesh
/// that is already a fixed point has a residual at rounding level and takes
/// no CG iteration at all.
pub const MG_RTOL: f64 = 1e-10;
/// Multigrid-preconditioned CG also ends once the residual has fallen to
/// MG_FORCING times that of its start, the forcing term of an inexact Picard
/// step (the inexact Newton methods of Dembo, Eisenstat & Steihaug 1982):
/// ‖r‖ ≤ max(MG_RTOL ‖b‖, MG_FORCING ‖r₀‖).
///
/// CG starts from the extrapolated next iterate, so r₀ measures how far that
/// guess is from this iteration's solution: the residual left in the new
/// nodes is 10⁻⁶ of the guess's, and their error a small part of the
/// Picard step.
/// Where the guess is good (structured quads: the residual of the start is
/// 2000 MG_RTOL ‖b‖ or less at 10⁶ nodes on the table surface, from the input
/// itself) MG_RTOL decides, as before. Where each step moves the nodes far
/// (random Delaunay meshes: the start's residual is 5 × 10⁸ MG_RTOL ‖b‖
/// every iteration, and 5 × 10⁹ in the first at 10⁶ nodes) the solve stops
/// at a reduction of 10⁶ instead of 10⁹ or more. Measured on the corkscrew,
/// `delaunay:100000:1`, 30 iterations (CG iterations in all; largest node
/// distance from the Cholesky path's iterate, in median edge lengths h; final
/// mean deviation):
///
/// | MG_FORCING | CG iterations | distance | mean deviation |
/// |---|---|---|---|
/// | 0 | 823 | 6.7e-6 h | 21.728913969° |
/// | 1e-7 | 768 | 2.6e-5 h | 21.728913920° |
/// | 1e-6 | 700 | 3.4e-4 h | 21.728919362° |
/// | 1e-5 | 612 | 1.1e-3 h | 21.728897781° |
/// | 1e-4 | 523 | 4.9e-3 h | 21.728839009° |
///
/// (the Cholesky path: 21.728914045°). At 10⁻⁶ the iterates stay within a
/// few ten-thousandths of an edge of the exact solves' ones, and CG takes
/// 15.6 instead of 24.3 iterations a solve over 5 iterations at 10⁵ nodes,
/// 35.0 instead of 63.3 over 3 at 10⁶ (`beltrami bench --surface corkscrew
/// --generate delaunay:N:1`). The direct path's CG, on a stale factor from a
/// start as good as the quads' (about one iteration a solve on Table 1), has
/// nothing to gain from it and keeps [`CG_RTOL`] alone.
pub const MG_FORCING: f64 = 1e-6;
/// Multigrid-preconditioned CG iterations allowed before a solve fails.
pub const MG_MAX_ITERATIONS: usize = 200;

/// Vectors that every reduced system of a run uses in turn during its solve
/// and that hold nothing between solves: the unknowns, the warm start kept
/// for a retry, the warm start's residual, and multigrid's vectors. One for
/// all systems, kept across iterations: at 10⁶ nodes the set is about 74 MB,
/// of which each solve used to allocate 48 MB afresh, and fresh pages cost
/// time.
#[derive(Default)]
pub struct Workspace {
    x: Vec<f64>,
    start: Vec<f64>,
    /// The residual b − K_ff x of the warm start, every column, when the
    /// refill formed it (see [`ReducedSystem::refill`]).
    residual: Vec<f64>,
    cg: CgWork,
    cycle: CycleWork,
    direct: DirectWork,
    /// The Lanczos estimate of ρ(D⁻¹K) (NaN when it failed) for the K of an
    /// [`Assembly::version`], made by the first setup that needs it: every
    /// system whose matrix is K on its free nodes sets its finest smoother
    /// up with it (see [`amg::lanczos_estimate`]). Kept across the systems
    /// of a Picard iteration, not across iterations: K is new each one.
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
                .map_or(f64::NAN, |dinv| amg::lanczos_estimate(asm, &dinv));
            *cache = Some((version, e));
            e
        }
    };
    (estimate.is_finite() && estimate > 0.0).then_some(estimate)
}

/// CG's residual, preconditioned residual, direction and K × direction on
/// the direct path. Kept, not allocated each solve: two solves a Picard
/// iteration took four zeroed vectors each, and as the allocator gave the
/// top of its heap back and took it again, a Table 1 row (400 iterations)
/// faulted in about 2600 fresh pages for them.
#[derive(Default)]
struct DirectWork {
    r: Vec<f64>,
    z: Vec<f64>,
    p: Vec<f64>,
    q: Vec<f64>,
}

/// Which linear solver the reduced systems use.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum LinearSolver {
    /// Sparse Cholesky up to [`DIRECT_MAX_UNKNOWNS`] unknowns, multigrid CG
    /// above. Measured on the table surface (structured quads, sliding
    /// boundary, two systems, 10 iterations, 2 cores, linear phase per
    /// iteration, direct / multigrid): 101² nodes 8.5 / 8.6 ms, 173² 34–48 /
    /// 31–41 ms, 245² 94–104 / 67–74 ms, 317² 180–202 / 122–137 ms, and at
    /// 1001² 5.2 s (the factor has 148 M entries) / about 0.7 s. The two
    /// meet near 3 × 10⁴ unknowns;
    /// below, the exact factor costs nothing extra.
    ///
    /// Meshes with triangles follow the same rule (until the ℓ1 smoothers
    /// of [`super::amg::Hierarchy::safe`] they stayed on Cholesky), and
    /// start on safe hierarchies ([`ReducedSystem::start_safe`]): on random
    /// Delaunay meshes (corkscrew) the Jacobi smoother with the estimated
    /// bound let CG break down (the local modes of badly shaped cells escape
    /// the Lanczos steps) and the solve was redone. Corkscrew
    /// `delaunay:N:1`, linear phase (and the setup, which holds the direct
    /// path's symbolic analysis), direct / multigrid with the breakdown:
    /// 6 × 10⁴ nodes, 5 iterations, 1.24 (0.26) / 0.97 (0.08) s; 10⁵, 5
    /// iterations, 2.29 (0.50) / 1.46 (0.12) s; 10⁶, 3 iterations, 26.4
    /// (8.4) / 22.7 (1.4) s, with a peak of 2.1 / 1.2 GB. Starting safe
    /// (with the renumbering of [`super::ordering`]; `bench`, whole run):
    /// 10⁵ nodes, 5 iterations, 1.25 s against 1.27 – 1.41 s; 10⁶, 3
    /// iterations, 17.1 against 16.5 s but a peak of 1072 against 1193 MiB,
    /// one setup a system instead of two. A system whose CG fails on the
    /// safe hierarchy falls back to the direct path. [`super::picard`]
    /// applies the safe start, since it knows the cells.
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

/// Whether the direct path refactorises before the next solve, given the CG
/// iterations `used` by the solve just done on the stale factor and the cost
/// of the current cycle (the factorisation and every solve since, in CG
/// iterations; `solves` of them).
///
/// Each cycle pays one factorisation, then solves whose CG counts grow as K
/// drifts from the factored one. The average cost per solve of a cycle falls
/// while a solve costs less than the average so far and rises after, so the
/// cycle ends (the next solve refactorises) when the last solve cost more
/// than the cycle's average before it: the optimal rule for a renewal cycle
/// with rising costs. With a cheap factorisation (small meshes: about 5
/// iterations) a factor is kept while CG stays near its count; with an
/// expensive one (10⁶ triangles: over a hundred) CG may take many more
/// iterations before refactorising pays.
fn refactorise_next(used: usize, cycle_cost: f64, solves: usize) -> bool {
    solves > 0 && used as f64 > cycle_cost / solves as f64
}

/// What the linear solves did over a run.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct LinearStats {
    /// Numeric Cholesky factorisations.
    pub factorisations: usize,
    /// Solves done by CG (preconditioned with an earlier factor, or multigrid).
    pub cg_solves: usize,
    /// CG iterations in all.
    pub cg_iterations: usize,
    /// Full multigrid setups (aggregation, prolongators, Galerkin products).
    #[serde(default)]
    pub multigrid_setups: usize,
    /// Multigrid refreshes: Galerkin products recomputed, aggregates kept.
    #[serde(default)]
    pub multigrid_refreshes: usize,
}

impl LinearStats {
    /// The counts of two runs added.
    pub fn combined(self, o: LinearStats) -> LinearStats {
        LinearStats {
            factorisations: self.factorisations + o.factorisations,
            cg_solves: self.cg_solves + o.cg_solves,
            cg_iterations: self.cg_iterations + o.cg_iterations,
            multigrid_setups: self.multigrid_setups + o.multigrid_setups,
            multigrid_refreshes: self.multigrid_refreshes + o.multigrid_refreshes,
        }
    }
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
/// by blocks of rows in parallel and without the slot table: at 10⁶ nodes
/// this took 0.45 s of the setup.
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
    /// so no table is kept (at 10⁶ nodes it would be 36 MB a system).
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

/// How a reduced system is solved.
enum Method {
    /// Sparse Cholesky; the factor of an earlier K preconditions CG.
    Direct {
        chol: Box<Cholesky>,
        /// Where each entry of the factorised lower triangle (by columns) is
        /// in the full reduced matrix, and its values gathered from there.
        lower: Vec<u32>,
        lower_values: Vec<f64>,
        /// The factor is of the current K or recent enough to precondition it.
        usable_factor: bool,
        /// What a factorisation costs in CG iterations on this system (see
        /// [`refactorise_next`]), and the cost of the solves since the last
        /// factorisation in the same unit, with their count.
        refactor_cost: f64,
        cycle_cost: f64,
        cycle_solves: usize,
    },
    /// CG preconditioned by smoothed-aggregation multigrid.
    Multigrid {
        hierarchy: Option<Box<Hierarchy>>,
        /// What to do to the hierarchy before the next solve.
        pending: Upkeep,
        /// How the hierarchy was last prepared, and the CG iterations of the
        /// first solve after the last full setup.
        last: Upkeep,
        baseline: usize,
        /// A solve broke down with the estimated smoother bounds: from then
        /// on the hierarchy uses the safe ones.
        safe: bool,
    },
}

/// Upkeep of a multigrid hierarchy between solves.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Upkeep {
    /// Use it as it is.
    Keep,
    /// Recompute the Galerkin products (aggregates and prolongators kept).
    Refresh,
    /// Full setup.
    Rebuild,
}

/// K restricted to the free nodes of one Dirichlet set; serves one or both
/// coordinates.
///
/// **Direct** (small systems): K changes little from one Picard iteration to
/// the next, so the Cholesky factor of an earlier K is an excellent
/// preconditioner for the current one: each solve runs conjugate gradients on
/// the current K, warm-started from the caller's start (the extrapolated
/// iterate of [`super::picard::Stepper::solve_linear`]) and preconditioned by
/// the last factor, and refactorises only when CG needs many iterations (see
/// `refactorise_next`) or fails to converge in [`MAX_CG_ITERATIONS`]
/// (then it solves directly). The first solve is always a direct one. The
/// residual is driven to [`CG_RTOL`] relative to the right-hand side.
///
/// **Multigrid** (large systems): CG on the current K, warm-started the same
/// way, preconditioned by one V-cycle of [`super::amg`], to [`MG_RTOL`] or
/// the forcing term [`MG_FORCING`]. The hierarchy is set up on the first
/// solve and kept; when a solve needs clearly more iterations than the
/// first one after the last setup (more than baseline + max(2,
/// baseline/2)), the next solve first refreshes the Galerkin products, and
/// if that does not bring the count back, sets the hierarchy up anew. A solve that fails is retried once with
/// a fresh hierarchy (with the safe smoother bounds of [`Hierarchy::safe`]
/// after a breakdown, or when the failed one was fresh) before the error is
/// returned; the safe bounds then stay for the rest of the run.
pub struct ReducedSystem {
    /// The coordinates (0 = u, 1 = v) this system solves for.
    pub coords: Vec<usize>,
    /// The nodes of each reduced unknown (one, or a seam pair): those of
    /// unknown k are `nodes[node_start[k]..node_start[k + 1]]`.
    node_start: Vec<usize>,
    nodes: Vec<usize>,
    /// How the entries are refilled from K (see [`Refill`]).
    refill: Refill,
    /// K restricted to the free nodes (all of it: CG multiplies by it on
    /// both paths), refilled in place from the assembly each solve.
    matrix: Csr,
    method: Method,
    rhs: Vec<f64>,
    /// Parallelism of the direct path's factorisations (also for a system
    /// that falls back to it from multigrid).
    par: faer::Par,
    /// Multigrid-preconditioned CG iterations allowed before a solve fails
    /// ([`MG_MAX_ITERATIONS`]; fewer in tests of the fallback).
    mg_max_iterations: usize,
    /// Counters for the report.
    pub stats: LinearStats,
}

impl std::fmt::Debug for ReducedSystem {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let mut d = f.debug_struct("ReducedSystem");
        d.field("coords", &self.coords)
            .field("unknowns", &self.unknowns());
        match &self.method {
            Method::Direct { chol, .. } => d.field("cholesky", chol),
            Method::Multigrid { hierarchy, .. } => d.field("multigrid", hierarchy),
        };
        d.finish()
    }
}

/// The direct path's method for `matrix`: the symbolic Cholesky factorisation
/// of its pattern (done once), and where each entry of its lower triangle is.
fn direct_method(matrix: &Csr, par: faer::Par) -> Result<Method, LinearError> {
    let (pattern, lower) = lower_triangle(matrix);
    let chol = Cholesky::analyse(pattern, par)?;
    // one CG iteration: a solve with L Lᵀ and a multiply by K_ff
    let solve = 2.0 * chol.factor_nnz() as f64;
    let refactor_cost = chol.factorisation_in_solves() * solve / (solve + matrix.nnz() as f64);
    Ok(Method::Direct {
        chol: Box::new(chol),
        lower_values: vec![0.0; lower.len()],
        lower,
        usable_factor: false,
        refactor_cost,
        cycle_cost: 0.0,
        cycle_solves: 0,
    })
}

impl ReducedSystem {
    /// Builds the reduced pattern for the nodes with `fixed[i] == false`
    /// (node i using the unknown of `twin[i]`); for the direct method it
    /// analyses the pattern (symbolic factorisation, done once).
    pub fn new(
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
        let method = if solver.multigrid(count) {
            Method::Multigrid {
                hierarchy: None,
                pending: Upkeep::Rebuild,
                last: Upkeep::Rebuild,
                baseline: 0,
                safe: false,
            }
        } else {
            direct_method(&matrix, par)?
        };
        Ok(Self {
            matrix,
            rhs: vec![0.0; count * coords.len()],
            coords,
            node_start,
            nodes,
            refill,
            method,
            par,
            mg_max_iterations: MG_MAX_ITERATIONS,
            stats: LinearStats::default(),
        })
    }

    fn nodes_of(&self, k: usize) -> &[usize] {
        &self.nodes[self.node_start[k]..self.node_start[k + 1]]
    }

    pub fn unknowns(&self) -> usize {
        self.node_start.len() - 1
    }

    /// Stored entries of the Cholesky factor (the coarsest level's for multigrid).
    pub fn factor_nnz(&self) -> usize {
        match &self.method {
            Method::Direct { chol, .. } => chol.factor_nnz(),
            Method::Multigrid { hierarchy, .. } => {
                hierarchy.as_ref().map_or(0, |h| h.coarse_factor_nnz())
            }
        }
    }

    /// Sets this system's multigrid hierarchies up safe from the start
    /// ([`super::amg::Hierarchy::safe`]: ℓ1 smoothers, no estimate) instead
    /// of after a first CG breakdown; nothing on the direct path.
    pub fn start_safe(&mut self) {
        if let Method::Multigrid { safe, .. } = &mut self.method {
            *safe = true;
        }
    }

    /// Whether this system's multigrid hierarchies are safe (false on the
    /// direct path).
    #[cfg(test)]
    pub fn is_safe(&self) -> bool {
        matches!(self.method, Method::Multigrid { safe: true, .. })
    }

    /// Whether this system is solved by multigrid-preconditioned CG.
    pub fn is_multigrid(&self) -> bool {
        matches!(self.method, Method::Multigrid { .. })
    }

    /// y = K_ff x for the columns of x (reduced numbering, column-major).
    fn multiply(&self, x: &[f64], y: &mut [f64]) {
        let m = self.unknowns();
        for (xk, yk) in x.chunks_exact(m).zip(y.chunks_exact_mut(m)) {
            self.matrix.spmv(xk, yk);
        }
    }

    /// Preconditioned CG with the (possibly stale) Cholesky factor on every
    /// column of `self.rhs`, from `x` (in/out), whose residual `r0` the
    /// refill may have formed. Returns the iterations used, or None when a
    /// column did not converge.
    fn direct_pcg(
        &mut self,
        x: &mut [f64],
        r0: Option<&[f64]>,
        work: &mut DirectWork,
    ) -> Option<usize> {
        let m = self.unknowns();
        let k = self.coords.len();
        let DirectWork { r, z, p, q } = work;
        let b = std::mem::take(&mut self.rhs);
        // every vector is written whole before it is read
        r.resize(m * k, 0.0);
        match r0 {
            Some(r0) => r.copy_from_slice(r0),
            None => {
                self.multiply(x, r);
                r.par_iter_mut().zip(&b).for_each(|(ri, bi)| *ri = bi - *ri);
            }
        }
        let target: Vec<f64> = (0..k)
            .map(|c| CG_RTOL * dot(&b[c * m..(c + 1) * m], &b[c * m..(c + 1) * m]).sqrt())
            .collect();
        let mut done: Vec<bool> = (0..k)
            .map(|c| dot(&r[c * m..(c + 1) * m], &r[c * m..(c + 1) * m]).sqrt() <= target[c])
            .collect();
        if done.iter().all(|d| *d) {
            self.rhs = b;
            return Some(0);
        }
        let Method::Direct { chol, .. } = &mut self.method else {
            unreachable!("direct_pcg on a multigrid system")
        };
        z.clear();
        z.extend_from_slice(r);
        chol.precondition_in_place(z, k);
        p.clear();
        p.extend_from_slice(z);
        let mut rz: Vec<f64> = (0..k)
            .map(|c| dot(&r[c * m..(c + 1) * m], &z[c * m..(c + 1) * m]))
            .collect();
        q.resize(m * k, 0.0);
        let mut used = 0;
        let mut result = None;
        while result.is_none() {
            if used == MAX_CG_ITERATIONS {
                result = Some(None);
                break;
            }
            used += 1;
            for (pk, qk) in p.chunks_exact(m).zip(q.chunks_exact_mut(m)) {
                self.matrix.spmv(pk, qk);
            }
            for c in 0..k {
                if done[c] {
                    continue;
                }
                let cols = c * m..(c + 1) * m;
                let pq = dot(&p[cols.clone()], &q[cols.clone()]);
                if pq.is_nan() || pq <= 0.0 {
                    result = Some(None);
                    break;
                }
                let alpha = rz[c] / pq;
                x[cols.clone()]
                    .par_iter_mut()
                    .zip(&p[cols.clone()])
                    .for_each(|(xi, pi)| *xi += alpha * pi);
                r[cols.clone()]
                    .par_iter_mut()
                    .zip(&q[cols.clone()])
                    .for_each(|(ri, qi)| *ri -= alpha * qi);
                if dot(&r[cols.clone()], &r[cols.clone()]).sqrt() <= target[c] {
                    done[c] = true;
                }
            }
            if result.is_some() {
                break;
            }
            if done.iter().all(|d| *d) {
                // converged: no preconditioner solve for a next direction
                result = Some(Some(used));
                break;
            }
            z.copy_from_slice(r);
            chol.precondition_in_place(z, k);
            for c in 0..k {
                if done[c] {
                    continue;
                }
                let cols = c * m..(c + 1) * m;
                let rz_new = dot(&r[cols.clone()], &z[cols.clone()]);
                let beta = rz_new / rz[c];
                rz[c] = rz_new;
                p[cols.clone()]
                    .par_iter_mut()
                    .zip(&z[cols.clone()])
                    .for_each(|(pi, zi)| *pi = zi + beta * *pi);
            }
        }
        self.rhs = b;
        result.flatten()
    }

    /// Solves K_ff a_f = −λ² f_f − K_fd a_d for this system's coordinates with
    /// the current K. `uv` holds the Dirichlet values; `out` holds the warm
    /// start on entry and the free nodes' new values on return.
    pub fn solve(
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
            start,
            residual,
            cg,
            cycle,
            direct,
            k_estimate,
        } = ws;
        residual.resize(m * columns, 0.0);
        let refilled = self.refill(asm, fixed, lambda2, uv, out, residual);
        let r0 = refilled.residual.then_some(&residual[..]);
        x.resize(m * columns, 0.0);
        for (k, &c) in self.coords.iter().enumerate() {
            let (nodes, node_start) = (&self.nodes, &self.node_start);
            x[k * m..(k + 1) * m]
                .par_iter_mut()
                .enumerate()
                .with_min_len(4096)
                .for_each(|(ii, xi)| *xi = out[nodes[node_start[ii]]][c]);
        }
        if self.is_multigrid() {
            // K_ff is a principal submatrix of K when each unknown is one node
            let k = matches!(self.refill, Refill::Rows).then_some((asm, k_estimate));
            match self.solve_multigrid(x, start, (cg, cycle), refilled.finest_bound, r0, k) {
                // CG failed on the safe hierarchy too (it cannot break down
                // in exact arithmetic, but may run out of iterations): the
                // direct path solves any SPD system, for the rest of the run
                Err(LinearError::NotConverged { .. } | LinearError::Breakdown { .. }) => {
                    self.method = direct_method(&self.matrix, self.par)?;
                    x.copy_from_slice(start);
                    self.solve_direct(x, r0, direct)?;
                }
                other => other?,
            }
        } else {
            self.solve_direct(x, r0, direct)?;
        }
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
    /// [`Hierarchy::set_finest_bound`] (the matrix is then read once, not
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
                let mut dinv = match &mut self.method {
                    Method::Multigrid {
                        hierarchy: Some(h),
                        pending: Upkeep::Keep,
                        ..
                    } => h.finest_dinv_mut(),
                    _ => None,
                };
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
                    .reduce(|| (0.0, None), amg::merge_bounds);
                Refilled {
                    residual: true,
                    finest_bound: smoother.then(|| amg::bound_verdict(bound, bad)),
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

    /// The direct path: CG on a stale factor, else refactorise and solve.
    fn solve_direct(
        &mut self,
        x: &mut [f64],
        r0: Option<&[f64]>,
        work: &mut DirectWork,
    ) -> Result<(), LinearError> {
        let Method::Direct { usable_factor, .. } = &self.method else {
            unreachable!("solve_direct on a multigrid system")
        };
        if *usable_factor && let Some(used) = self.direct_pcg(x, r0, work) {
            self.stats.cg_solves += 1;
            self.stats.cg_iterations += used;
            if let Method::Direct {
                usable_factor,
                cycle_cost,
                cycle_solves,
                ..
            } = &mut self.method
            {
                if refactorise_next(used, *cycle_cost, *cycle_solves) {
                    *usable_factor = false;
                }
                *cycle_cost += used as f64;
                *cycle_solves += 1;
            }
            return Ok(());
        }
        let columns = self.coords.len();
        let Method::Direct {
            chol,
            lower,
            lower_values,
            usable_factor,
            refactor_cost,
            cycle_cost,
            cycle_solves,
        } = &mut self.method
        else {
            unreachable!()
        };
        let full = &self.matrix.val;
        lower_values
            .par_iter_mut()
            .zip(lower.par_iter())
            .with_min_len(4096)
            .for_each(|(v, &p)| *v = full[p as usize]);
        chol.factorize(lower_values)?;
        self.stats.factorisations += 1;
        *usable_factor = true;
        // this solve: the factorisation and about one iteration's worth of solve
        *cycle_cost = *refactor_cost + 1.0;
        *cycle_solves = 1;
        x.copy_from_slice(&self.rhs);
        chol.solve_in_place(x, columns);
        Ok(())
    }

    /// The multigrid path (see the type's doc for the upkeep rule).
    /// `finest_bound` is what [`ReducedSystem::refill`] returned. With `k`
    /// (the assembly, when this system's matrix is a principal submatrix of
    /// its K, and the workspace's [`Workspace::k_estimate`]), a setup takes
    /// its finest smoother's estimate of ρ from K's.
    fn solve_multigrid(
        &mut self,
        x: &mut [f64],
        start: &mut Vec<f64>,
        (cg, cycle): (&mut CgWork, &mut CycleWork),
        mut finest_bound: Option<Result<f64, LinearError>>,
        mut r0: Option<&[f64]>,
        mut k: Option<(&Assembly, &mut Option<(u64, f64)>)>,
    ) -> Result<(), LinearError> {
        let m = self.unknowns();
        let matrix = &self.matrix;
        let Method::Multigrid {
            hierarchy,
            pending,
            last,
            baseline,
            safe,
        } = &mut self.method
        else {
            unreachable!("solve_multigrid on a direct system")
        };
        start.clear();
        start.extend_from_slice(x);
        let mut retried = false;
        loop {
            let upkeep = if hierarchy.is_none() {
                Upkeep::Rebuild
            } else {
                *pending
            };
            match upkeep {
                Upkeep::Rebuild => {
                    // K's estimate beside the finest aggregation, if no
                    // system has made it for this K yet
                    let k = k.as_mut().map(|(asm, cache)| (*asm, &mut **cache));
                    let finest = || k.and_then(|(asm, cache)| k_estimate(asm, cache));
                    *hierarchy = Some(Box::new(Hierarchy::build_with(matrix, *safe, finest)?));
                    self.stats.multigrid_setups += 1;
                }
                Upkeep::Refresh => {
                    let h = hierarchy.as_mut().expect("built");
                    let finest = match &mut k {
                        Some((asm, cache)) if !h.safe => k_estimate(asm, cache),
                        _ => None,
                    };
                    h.refresh_with(matrix, finest)?;
                    self.stats.multigrid_refreshes += 1;
                }
                Upkeep::Keep => {}
            }
            let h = hierarchy.as_mut().expect("built");
            // the refill's pass already wrote the diagonal of a kept hierarchy;
            // one set up or refreshed now has the current matrix's
            match (upkeep, finest_bound.take()) {
                (Upkeep::Keep, Some(bound)) => h.set_finest_bound(bound?),
                (Upkeep::Keep, None) => h.update_finest(matrix)?,
                _ => {}
            }
            let mut used = 0;
            let mut failure = None;
            // the warm start's residual holds for the first attempt only
            let residuals = r0.take();
            // the run's first solve starts from the input mesh, not from a
            // prediction: its error is the whole first step, smooth
            let cg_start = if self.stats.cg_solves == 0 {
                pcg::Start::MayNest
            } else {
                pcg::Start::AsGiven
            };
            for k in 0..self.coords.len() {
                let cols = k * m..(k + 1) * m;
                let b = &self.rhs[cols.clone()];
                let bnorm = dot(b, b).sqrt();
                if bnorm == 0.0 {
                    x[cols].iter_mut().for_each(|v| *v = 0.0);
                    continue;
                }
                let r0 = residuals.map(|r| &r[cols.clone()]);
                let stop = CgStop {
                    absolute: MG_RTOL * bnorm,
                    forcing: MG_FORCING,
                    max_iterations: self.mg_max_iterations,
                };
                let mut m = VCycle::new(h, cycle);
                match pcg::pcg(matrix, &mut m, cg, (b, r0), (&mut x[cols], cg_start), stop) {
                    Ok(u) => {
                        used = used.max(u);
                        self.stats.cg_solves += 1;
                        self.stats.cg_iterations += u;
                    }
                    Err(f) => {
                        failure = Some(f);
                        break;
                    }
                }
            }
            match failure {
                None => {
                    let limit = |b: usize| b + (b / 2).max(2);
                    *pending = match upkeep {
                        Upkeep::Rebuild => {
                            *baseline = used;
                            Upkeep::Keep
                        }
                        _ if used <= limit(*baseline) => Upkeep::Keep,
                        Upkeep::Refresh => Upkeep::Rebuild,
                        Upkeep::Keep if *last == Upkeep::Refresh => Upkeep::Rebuild,
                        Upkeep::Keep => Upkeep::Refresh,
                    };
                    if upkeep != Upkeep::Keep {
                        *last = upkeep;
                    }
                    return Ok(());
                }
                Some(f) if !retried => {
                    // a kept hierarchy may have aged; a breakdown with fresh
                    // estimated bounds means the estimate missed local modes
                    retried = true;
                    if upkeep == Upkeep::Rebuild || matches!(f, CgFailure::Breakdown { .. }) {
                        *safe = true;
                    }
                    *pending = Upkeep::Rebuild;
                    x.copy_from_slice(start);
                }
                Some(CgFailure::Breakdown { iteration }) => {
                    return Err(LinearError::Breakdown { iteration });
                }
                Some(CgFailure::NotConverged {
                    iterations,
                    residual,
                }) => {
                    return Err(LinearError::NotConverged {
                        iterations,
                        residual,
                    });
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::assembly::ElementParams;
    use super::super::generate;
    use super::super::surface::{Builtin, Surface};
    use super::super::{Quadrature, TargetMetric};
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
    /// of [`amg::Hierarchy`], and CG needs fewer iterations than from the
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
            for start in [pcg::Start::MayNest, pcg::Start::AsGiven] {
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
                    pcg::pcg(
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
                sys.stats.cg_iterations < counts[1],
                "{} against {counts:?}",
                sys.stats.cg_iterations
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
                sys.mg_max_iterations = max_iterations;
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
            assert_eq!(sys.stats.multigrid_setups, 2);
            assert_eq!(sys.stats.factorisations, 1);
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
        let k_rho = amg::lanczos_largest(&asm, &k_dinv, 300);
        assert!(estimate <= k_rho * (1.0 + 1e-12), "{estimate} {k_rho}");
        let (constraints, systems) = sliding_systems(&asm, &mesh, surface);
        for (c, mut sys) in systems.into_iter().enumerate() {
            let fixed = &constraints.fixed[c];
            assert!(matches!(sys.refill, Refill::Rows));
            let mut residual = vec![0.0; sys.unknowns()];
            sys.refill(&asm, fixed, 0.7, &uv, &uv, &mut residual);
            let a = &sys.matrix;
            let dinv: Vec<f64> = a.diagonal().iter().map(|d| 1.0 / d).collect();
            let rho = amg::lanczos_largest(a, &dinv, 300);
            assert!(
                rho <= k_rho * (1.0 + 1e-12),
                "coordinate {c}: {rho} {k_rho}"
            );
            assert!(
                rho <= amg::RHO_SAFETY * estimate,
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

    /// The renewal rule: a cycle that paid a factorisation of 20 iterations
    /// (and its solve, 1) keeps the factor while a solve costs less than
    /// the average so far, and ends after one that costs more.
    #[test]
    fn a_factor_is_kept_while_a_solve_costs_less_than_the_average() {
        let mut cost = 21.0;
        let mut solves = 1;
        for used in [4, 4, 5, 5, 6] {
            assert!(
                !refactorise_next(used, cost, solves),
                "{used} of {cost}/{solves}"
            );
            cost += used as f64;
            solves += 1;
        }
        // average now 45 / 6 = 7.5
        assert!(!refactorise_next(7, cost, solves));
        assert!(refactorise_next(8, cost, solves));
        // nothing to compare with before the cycle's first solve
        assert!(!refactorise_next(100, 0.0, 0));
    }
}
