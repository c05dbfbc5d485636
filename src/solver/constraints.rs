//! Boundary conditions as per-coordinate Dirichlet sets: fixed nodes,
//! sliding nodes and periodic seams.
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

use serde::{Deserialize, Serialize};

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
