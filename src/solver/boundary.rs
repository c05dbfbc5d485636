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
use super::linear::{Cholesky, LinearError, LowerPattern};
use super::mesh::{Mesh, Topology};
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
/// A solve that needed more CG iterations than this refactorises before the
/// next one, so the preconditioner stays close to K.
pub const REFACTOR_AFTER: usize = 5;
/// Relative residual ‖r‖ ≤ CG_RTOL ‖b‖ ends the CG iteration.
pub const CG_RTOL: f64 = 1e-13;

/// K restricted to the free nodes of one Dirichlet set, with a Cholesky
/// factorisation; serves one or both coordinates.
///
/// K changes little from one Picard iteration to the next, so the factor of
/// an earlier K is an excellent preconditioner for the current one: each
/// solve runs conjugate gradients on the current K, warm-started from the
/// current nodes and preconditioned by the last factor, and refactorises only
/// when CG needs many iterations (more than [`REFACTOR_AFTER`]) or fails to
/// converge in [`MAX_CG_ITERATIONS`] (then it solves directly). The first
/// solve is always a direct one. The residual is driven to [`CG_RTOL`]
/// relative to the right-hand side, far below the displacement tolerances.
pub struct ReducedSystem {
    /// The coordinates (0 = u, 1 = v) this system solves for.
    pub coords: Vec<usize>,
    /// The nodes of each reduced unknown (one, or a seam pair): those of
    /// unknown k are `nodes[node_start[k]..node_start[k + 1]]`.
    node_start: Vec<usize>,
    nodes: Vec<usize>,
    /// Reduced index of each node (usize::MAX for fixed nodes).
    index: Vec<usize>,
    /// Slots in the full K summed into each entry of the reduced lower
    /// pattern: entry e sums `slots[slot_start[e]..slot_start[e + 1]]`.
    slot_start: Vec<usize>,
    slots: Vec<usize>,
    values: Vec<f64>,
    chol: Cholesky,
    /// The factor is of the current K or recent enough to precondition it.
    usable_factor: bool,
    rhs: Vec<f64>,
    /// Counters for the report.
    pub stats: LinearStats,
}

/// What the linear solves did over a run.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct LinearStats {
    /// Numeric Cholesky factorisations.
    pub factorisations: usize,
    /// Solves done by CG preconditioned with an earlier factor.
    pub cg_solves: usize,
    /// CG iterations in all.
    pub cg_iterations: usize,
}

impl std::fmt::Debug for ReducedSystem {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ReducedSystem")
            .field("coords", &self.coords)
            .field("unknowns", &self.unknowns())
            .field("cholesky", &self.chol)
            .finish()
    }
}

/// Σ x_i y_i over fixed-size chunks added in order: the same result for any
/// number of threads.
fn dot(x: &[f64], y: &[f64]) -> f64 {
    x.par_chunks(4096)
        .zip(y.par_chunks(4096))
        .map(|(a, b)| a.iter().zip(b).map(|(p, q)| p * q).sum::<f64>())
        .collect::<Vec<f64>>()
        .iter()
        .sum()
}

impl ReducedSystem {
    /// Builds the reduced pattern for the nodes with `fixed[i] == false`
    /// (node i using the unknown of `twin[i]`) and analyses it (symbolic
    /// factorisation, done once).
    pub fn new(
        asm: &Assembly,
        fixed: &[bool],
        twin: &[usize],
        coords: Vec<usize>,
        par: faer::Par,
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
        // column J of the lower pattern: every (I ≥ J, full slot) of the rows
        // of J's nodes, merged by I
        let mut col_ptr = vec![0usize];
        let mut row_idx = vec![];
        let mut slot_start = vec![0usize];
        let mut slots = vec![];
        let mut entries: Vec<(usize, usize)> = vec![];
        for jj in 0..count {
            entries.clear();
            for &j in &nodes[node_start[jj]..node_start[jj + 1]] {
                for s in asm.row_start[j]..asm.row_start[j + 1] {
                    let ii = index[asm.col[s]];
                    if ii != usize::MAX && ii >= jj {
                        entries.push((ii, s));
                    }
                }
            }
            entries.sort_unstable();
            for (k, &(ii, s)) in entries.iter().enumerate() {
                if k == 0 || entries[k - 1].0 != ii {
                    if k > 0 {
                        slot_start.push(slots.len());
                    }
                    row_idx.push(ii);
                }
                slots.push(s);
            }
            if !entries.is_empty() {
                slot_start.push(slots.len());
            }
            col_ptr.push(row_idx.len());
        }
        let chol = Cholesky::analyse(
            LowerPattern {
                n: count,
                col_ptr,
                row_idx,
            },
            par,
        )?;
        Ok(Self {
            values: vec![0.0; slot_start.len() - 1],
            rhs: vec![0.0; count * coords.len()],
            coords,
            node_start,
            nodes,
            index,
            slot_start,
            slots,
            chol,
            usable_factor: false,
            stats: LinearStats::default(),
        })
    }

    fn nodes_of(&self, k: usize) -> &[usize] {
        &self.nodes[self.node_start[k]..self.node_start[k + 1]]
    }

    pub fn unknowns(&self) -> usize {
        self.node_start.len() - 1
    }

    pub fn factor_nnz(&self) -> usize {
        self.chol.factor_nnz()
    }

    /// y = K_ff x for the columns of x (reduced numbering, column-major).
    fn multiply(&self, asm: &Assembly, x: &[f64], y: &mut [f64], columns: usize) {
        let m = self.unknowns();
        for k in 0..columns {
            let xk = &x[k * m..(k + 1) * m];
            y[k * m..(k + 1) * m]
                .par_iter_mut()
                .enumerate()
                .for_each(|(ii, yi)| {
                    let mut acc = 0.0;
                    for &i in self.nodes_of(ii) {
                        for s in asm.row_start[i]..asm.row_start[i + 1] {
                            let j = self.index[asm.col[s]];
                            if j != usize::MAX {
                                acc += asm.value(s) * xk[j];
                            }
                        }
                    }
                    *yi = acc;
                });
        }
    }

    fn factorize(&mut self) -> Result<(), LinearError> {
        self.chol.factorize(&self.values)?;
        self.stats.factorisations += 1;
        self.usable_factor = true;
        Ok(())
    }

    /// Preconditioned CG on every column of `self.rhs`, from `x` (in/out).
    /// Returns the iterations used, or None when a column did not converge.
    fn pcg(&mut self, asm: &Assembly, x: &mut [f64]) -> Option<usize> {
        let m = self.unknowns();
        let k = self.coords.len();
        let b = std::mem::take(&mut self.rhs);
        let mut r = vec![0.0; m * k];
        self.multiply(asm, x, &mut r, k);
        r.par_iter_mut().zip(&b).for_each(|(ri, bi)| *ri = bi - *ri);
        let target: Vec<f64> = (0..k)
            .map(|c| CG_RTOL * dot(&b[c * m..(c + 1) * m], &b[c * m..(c + 1) * m]).sqrt())
            .collect();
        let mut done: Vec<bool> = (0..k)
            .map(|c| dot(&r[c * m..(c + 1) * m], &r[c * m..(c + 1) * m]).sqrt() <= target[c])
            .collect();
        let mut z = r.clone();
        self.chol.solve_in_place(&mut z, k);
        let mut p = z.clone();
        let mut rz: Vec<f64> = (0..k)
            .map(|c| dot(&r[c * m..(c + 1) * m], &z[c * m..(c + 1) * m]))
            .collect();
        let mut q = vec![0.0; m * k];
        let mut used = 0;
        while !done.iter().all(|d| *d) {
            if used == MAX_CG_ITERATIONS {
                self.rhs = b;
                return None;
            }
            used += 1;
            self.multiply(asm, &p, &mut q, k);
            for c in 0..k {
                if done[c] {
                    continue;
                }
                let cols = c * m..(c + 1) * m;
                let pq = dot(&p[cols.clone()], &q[cols.clone()]);
                if pq.is_nan() || pq <= 0.0 {
                    self.rhs = b;
                    return None;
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
            z.copy_from_slice(&r);
            self.chol.solve_in_place(&mut z, k);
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
        Some(used)
    }

    /// Solves K_ff a_f = −λ² f_f − K_fd a_d for this system's coordinates with
    /// the current K, writing the free nodes' new values into `out`. `uv` holds
    /// the Dirichlet values and the warm start.
    pub fn solve(
        &mut self,
        asm: &Assembly,
        fixed: &[bool],
        lambda2: f64,
        uv: &[[f64; 2]],
        out: &mut [[f64; 2]],
    ) -> Result<(), LinearError> {
        let m = self.unknowns();
        if m == 0 {
            return Ok(());
        }
        let (slot_start, slots) = (&self.slot_start, &self.slots);
        self.values.par_iter_mut().enumerate().for_each(|(e, v)| {
            *v = slots[slot_start[e]..slot_start[e + 1]]
                .iter()
                .map(|&s| asm.value(s))
                .sum();
        });
        let (node_start, nodes) = (&self.node_start, &self.nodes);
        for (k, &c) in self.coords.iter().enumerate() {
            let rhs = &mut self.rhs[k * m..(k + 1) * m];
            rhs.par_iter_mut().enumerate().for_each(|(ii, r)| {
                let mut b = 0.0;
                for &i in &nodes[node_start[ii]..node_start[ii + 1]] {
                    b -= lambda2 * asm.driving(c, i);
                    for s in asm.row_start[i]..asm.row_start[i + 1] {
                        let j = asm.col[s];
                        if fixed[j] {
                            b -= asm.value(s) * uv[j][c];
                        }
                    }
                }
                *r = b;
            });
        }
        let columns = self.coords.len();
        let mut solution = None;
        if self.usable_factor {
            let mut x = vec![0.0; m * columns];
            for (k, &c) in self.coords.iter().enumerate() {
                for (ii, xi) in x[k * m..(k + 1) * m].iter_mut().enumerate() {
                    *xi = uv[self.nodes_of(ii)[0]][c];
                }
            }
            if let Some(used) = self.pcg(asm, &mut x) {
                self.stats.cg_solves += 1;
                self.stats.cg_iterations += used;
                if used > REFACTOR_AFTER {
                    self.usable_factor = false;
                }
                solution = Some(x);
            }
        }
        let x = match solution {
            Some(x) => x,
            None => {
                self.factorize()?;
                let mut x = self.rhs.clone();
                self.chol.solve_in_place(&mut x, columns);
                x
            }
        };
        for (k, &c) in self.coords.iter().enumerate() {
            for (ii, r) in x[k * m..(k + 1) * m].iter().enumerate() {
                for &i in self.nodes_of(ii) {
                    out[i][c] = *r;
                }
            }
        }
        Ok(())
    }
}
