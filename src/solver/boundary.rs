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

/// For each coordinate (u, v), which nodes keep their value.
#[derive(Clone, Debug, PartialEq)]
pub struct Constraints {
    pub fixed: [Vec<bool>; 2],
}

impl Constraints {
    pub fn new(bc: BoundaryCondition, mesh: &Mesh, topology: &Topology, domain: &Domain) -> Self {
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
        Constraints { fixed }
    }

    /// Both coordinates have the same free set (one factorisation serves both).
    pub fn same_for_both(&self) -> bool {
        self.fixed[0] == self.fixed[1]
    }

    pub fn free_count(&self, coord: usize) -> usize {
        self.fixed[coord].iter().filter(|f| !**f).count()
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
    /// Node of each reduced unknown.
    free: Vec<usize>,
    /// Reduced index of each node (usize::MAX for fixed nodes).
    index: Vec<usize>,
    /// Slot in the full K of each entry of the reduced lower pattern.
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
            .field("free", &self.free.len())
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
    /// Builds the reduced pattern for the nodes with `fixed[i] == false` and
    /// analyses it (symbolic factorisation, done once).
    pub fn new(
        asm: &Assembly,
        fixed: &[bool],
        coords: Vec<usize>,
        par: faer::Par,
    ) -> Result<Self, LinearError> {
        let n = fixed.len();
        let mut index = vec![usize::MAX; n];
        let mut free = vec![];
        for i in 0..n {
            if !fixed[i] {
                index[i] = free.len();
                free.push(i);
            }
        }
        // Node order is kept, so for free node j (column) the lower entries are
        // the free columns i ≥ j of its (symmetric) row.
        let mut col_ptr = vec![0usize];
        let mut row_idx = vec![];
        let mut slots = vec![];
        for &j in &free {
            for s in asm.row_start[j]..asm.row_start[j + 1] {
                let i = asm.col[s];
                if i >= j && index[i] != usize::MAX {
                    row_idx.push(index[i]);
                    slots.push(s);
                }
            }
            col_ptr.push(row_idx.len());
        }
        let m = free.len();
        let chol = Cholesky::analyse(
            LowerPattern {
                n: m,
                col_ptr,
                row_idx,
            },
            par,
        )?;
        Ok(Self {
            values: vec![0.0; slots.len()],
            rhs: vec![0.0; m * coords.len()],
            coords,
            free,
            index,
            slots,
            chol,
            usable_factor: false,
            stats: LinearStats::default(),
        })
    }

    pub fn unknowns(&self) -> usize {
        self.free.len()
    }

    pub fn factor_nnz(&self) -> usize {
        self.chol.factor_nnz()
    }

    /// y = K_ff x for the columns of x (reduced numbering, column-major).
    fn multiply(&self, asm: &Assembly, x: &[f64], y: &mut [f64], columns: usize) {
        let m = self.free.len();
        for k in 0..columns {
            let xk = &x[k * m..(k + 1) * m];
            y[k * m..(k + 1) * m]
                .par_iter_mut()
                .zip(&self.free)
                .for_each(|(yi, &i)| {
                    let mut acc = 0.0;
                    for s in asm.row_start[i]..asm.row_start[i + 1] {
                        let j = self.index[asm.col[s]];
                        if j != usize::MAX {
                            acc += asm.value(s) * xk[j];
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
        let m = self.free.len();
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
                if !(pq > 0.0) {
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
        if self.free.is_empty() {
            return Ok(());
        }
        for (v, &s) in self.values.iter_mut().zip(&self.slots) {
            *v = asm.value(s);
        }
        let m = self.free.len();
        for (k, &c) in self.coords.iter().enumerate() {
            let rhs = &mut self.rhs[k * m..(k + 1) * m];
            rhs.par_iter_mut().zip(&self.free).for_each(|(r, &i)| {
                let mut b = -lambda2 * asm.driving(c, i);
                for s in asm.row_start[i]..asm.row_start[i + 1] {
                    let j = asm.col[s];
                    if fixed[j] {
                        b -= asm.value(s) * uv[j][c];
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
                for (xi, &i) in x[k * m..(k + 1) * m].iter_mut().zip(&self.free) {
                    *xi = uv[i][c];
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
            for (r, &i) in x[k * m..(k + 1) * m].iter().zip(&self.free) {
                out[i][c] = *r;
            }
        }
        Ok(())
    }
}
