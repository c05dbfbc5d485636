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

/// K restricted to the free nodes of one Dirichlet set, lower triangle, with
/// its Cholesky factorisation; serves one or both coordinates.
pub struct ReducedSystem {
    /// The coordinates (0 = u, 1 = v) this system solves for.
    pub coords: Vec<usize>,
    /// Node of each reduced unknown.
    free: Vec<usize>,
    /// Slot in the full K of each entry of the reduced lower pattern.
    slots: Vec<usize>,
    values: Vec<f64>,
    chol: Cholesky,
    rhs: Vec<f64>,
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
            slots,
            chol,
        })
    }

    pub fn unknowns(&self) -> usize {
        self.free.len()
    }

    pub fn factor_nnz(&self) -> usize {
        self.chol.factor_nnz()
    }

    /// Factorises the current K and solves K_ff a_f = −λ² f_f − K_fd a_d for
    /// this system's coordinates, writing the free nodes' new values into `out`.
    /// `uv` holds the Dirichlet values.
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
        self.chol.factorize(&self.values)?;
        let m = self.free.len();
        for (k, &c) in self.coords.iter().enumerate() {
            let rhs = &mut self.rhs[k * m..(k + 1) * m];
            for (r, &i) in rhs.iter_mut().zip(&self.free) {
                let mut b = -lambda2 * asm.driving(c, i);
                for s in asm.row_start[i]..asm.row_start[i + 1] {
                    let j = asm.col[s];
                    if fixed[j] {
                        b -= asm.value(s) * uv[j][c];
                    }
                }
                *r = b;
            }
        }
        self.chol.solve_in_place(&mut self.rhs, self.coords.len());
        for (k, &c) in self.coords.iter().enumerate() {
            for (r, &i) in self.rhs[k * m..(k + 1) * m].iter().zip(&self.free) {
                out[i][c] = *r;
            }
        }
        Ok(())
    }
}
