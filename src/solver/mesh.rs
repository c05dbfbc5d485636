//! Hybrid meshes of triangles and quadrilaterals in the (u, v) parameter
//! domain, their validation, edge adjacency and boundary classification.
//!
//! Cells are counter-clockwise in (u, v). A mesh given clockwise as a whole
//! (negative total signed area) is **reoriented**, not rejected: every cell's
//! node order is reversed and [`MeshCheck::reoriented`] says so. A single cell
//! turning the other way inside a counter-clockwise mesh is a *folded* cell,
//! which the solver untangles; two neighbouring cells that traverse their
//! shared edge in the same direction are an inconsistently oriented mesh and
//! are rejected.

use super::surface::{Domain, DomainEdges};

/// One cell: a linear triangle or a bilinear quadrilateral, nodes counter-clockwise.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Cell {
    Tri([usize; 3]),
    Quad([usize; 4]),
}

impl Cell {
    /// A cell from a list of 3 or 4 node indices.
    pub fn from_slice(nodes: &[usize]) -> Option<Cell> {
        match *nodes {
            [a, b, c] => Some(Cell::Tri([a, b, c])),
            [a, b, c, d] => Some(Cell::Quad([a, b, c, d])),
            _ => None,
        }
    }

    pub fn nodes(&self) -> &[usize] {
        match self {
            Cell::Tri(n) => n,
            Cell::Quad(n) => n,
        }
    }

    pub fn is_quad(&self) -> bool {
        matches!(self, Cell::Quad(_))
    }

    /// Calls `f(corner, next, previous)` for each corner, counter-clockwise
    /// (the node counts are constants in each arm, so no division is left).
    #[inline]
    pub fn for_each_corner(&self, mut f: impl FnMut(usize, usize, usize)) {
        match self {
            Cell::Tri(n) => (0..3).for_each(|i| f(n[i], n[(i + 1) % 3], n[(i + 2) % 3])),
            Cell::Quad(n) => (0..4).for_each(|i| f(n[i], n[(i + 1) % 4], n[(i + 3) % 4])),
        }
    }

    fn reversed(&self) -> Cell {
        match *self {
            Cell::Tri([a, b, c]) => Cell::Tri([a, c, b]),
            Cell::Quad([a, b, c, d]) => Cell::Quad([a, d, c, b]),
        }
    }

    /// The cell's edges as (from, to) in the cell's node order.
    pub fn edges(&self) -> impl Iterator<Item = (usize, usize)> + '_ {
        let n = self.nodes();
        (0..n.len()).map(move |k| (n[k], n[(k + 1) % n.len()]))
    }
}

/// A mesh in parameter space.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct Mesh {
    pub uv: Vec<[f64; 2]>,
    pub cells: Vec<Cell>,
}

/// Why a mesh was rejected. Every variant names the cell or node at fault.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum MeshError {
    #[error("the mesh has no nodes")]
    NoNodes,
    #[error("the mesh has no cells")]
    NoCells,
    #[error("cell {cell} has {len} nodes; cells must have 3 (triangle) or 4 (quadrilateral)")]
    CellArity { cell: usize, len: usize },
    #[error("cell {cell} refers to node {index}, but the mesh has {nodes} nodes (0..{nodes})")]
    IndexOutOfRange {
        cell: usize,
        index: i64,
        nodes: usize,
    },
    #[error("cell {cell} uses node {node} more than once")]
    RepeatedNode { cell: usize, node: usize },
    #[error("cell {cell}: its nodes {a} and {b} are at the same (u, v) = ({u}, {v})")]
    CoincidentNodes {
        cell: usize,
        a: usize,
        b: usize,
        u: f64,
        v: f64,
    },
    #[error("cell {cell} has no area in (u, v): its nodes lie on one line")]
    ZeroArea { cell: usize },
    #[error("node {node} has a non-finite coordinate ({u}, {v})")]
    NonFinite { node: usize, u: f64, v: f64 },
    #[error(
        "node {node} at (u, v) = ({u}, {v}) lies outside the surface's domain [{}, {}] × [{}, {}]",
        domain.u0, domain.u1, domain.v0, domain.v1
    )]
    OutsideDomain {
        node: usize,
        u: f64,
        v: f64,
        domain: Domain,
    },
    #[error("edge ({a}, {b}) is shared by {count} cells (at most 2 for a surface mesh)")]
    NonManifoldEdge { a: usize, b: usize, count: usize },
    #[error(
        "cells {first} and {second} run along their shared edge ({a}, {b}) in the same direction: the mesh is not consistently oriented"
    )]
    InconsistentOrientation {
        a: usize,
        b: usize,
        first: usize,
        second: usize,
    },
}

/// What validation found and did.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct MeshCheck {
    /// The mesh was clockwise as a whole and every cell was reversed.
    pub reoriented: bool,
    /// Cells with a non-positive corner triangle, before any solve.
    pub folded_cells: usize,
}

/// Signed area of the triangle (a, b, c) in (u, v): positive when counter-clockwise.
#[inline]
pub fn signed_area(a: [f64; 2], b: [f64; 2], c: [f64; 2]) -> f64 {
    0.5 * ((b[0] - a[0]) * (c[1] - a[1]) - (c[0] - a[0]) * (b[1] - a[1]))
}

/// A cell is folded when the signed area of any of its corner triangles
/// (corner, next node, previous node) is not positive. For a triangle that is
/// its own signed area; for a quad it catches both inverted and non-convex cells.
#[inline]
pub fn is_folded(uv: &[[f64; 2]], cell: &Cell) -> bool {
    let mut folded = false;
    cell.for_each_corner(|p, q, r| folded |= signed_area(uv[p], uv[q], uv[r]) <= 0.0);
    folded
}

/// How thin a cell may become before it counts as degenerate: twice the area
/// of its smallest corner triangle over the square of its longest edge (see
/// [`is_degenerate`]).
pub const DEGENERATE_RATIO: f64 = 1e-8;

/// A cell is degenerate when it is folded ([`is_folded`]) or so thin that the
/// smallest cross product of its corner triangles (twice their signed area)
/// is at most [`DEGENERATE_RATIO`] times the square of its longest edge.
///
/// A cell that is not degenerate can be integrated on its own vertices: at
/// every point of its master element |det J| > DEGENERATE_RATIO / 2 · tr(JᵀJ).
/// (A triangle's J holds two of its edges. A bilinear quad's det J is affine
/// in (ξ, η), so at least its smallest corner value, a quarter of the smallest
/// corner cross product; each column of J is at most half the longest edge.)
/// That is far above the 1e-12 below which
/// [`super::target_metric::diffusion`] gives up, for every quadratic
/// target-metric term I + c ∇f∇fᵀ of condition number below 2.5e7.
pub fn is_degenerate(uv: &[[f64; 2]], cell: &Cell) -> bool {
    cell_state(uv, cell).degenerate
}

/// Whether a cell is folded ([`is_folded`]) and whether it is degenerate
/// ([`is_degenerate`]), from one pass over its corners: folded is the
/// smallest corner cross product at or below zero.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct CellState {
    pub folded: bool,
    pub degenerate: bool,
}

/// The [`CellState`] of `cell` at the positions `uv`.
///
/// Each edge is formed once, not once for each of the two corners it
/// bounds: corner k's triangle (x_k, x_{k+1}, x_{k−1}) has the edges
/// e_k = x_{k+1} − x_k and −e_{k−1}, and negating a difference is exact, so
/// its cross product is [`signed_area`]'s to the bit (the test
/// `cell_state_is_the_corner_triangles_to_the_bit` compares them).
#[inline]
pub fn cell_state(uv: &[[f64; 2]], cell: &Cell) -> CellState {
    let (min_cross, max_edge_sq) = match cell {
        Cell::Tri(n) => corner_extremes(uv, n),
        Cell::Quad(n) => corner_extremes(uv, n),
    };
    CellState {
        folded: min_cross <= 0.0,
        degenerate: min_cross <= DEGENERATE_RATIO * max_edge_sq,
    }
}

/// The smallest corner cross product (twice [`signed_area`] of the corner
/// triangle) and the largest squared edge of a cell, corners in the order
/// of [`Cell::for_each_corner`].
#[inline]
fn corner_extremes<const K: usize>(uv: &[[f64; 2]], nodes: &[usize; K]) -> (f64, f64) {
    let x: [[f64; 2]; K] = std::array::from_fn(|k| uv[nodes[k]]);
    let edge: [[f64; 2]; K] =
        std::array::from_fn(|k| [x[(k + 1) % K][0] - x[k][0], x[(k + 1) % K][1] - x[k][1]]);
    let mut min_cross = f64::INFINITY;
    let mut max_edge_sq: f64 = 0.0;
    for k in 0..K {
        let (e, back) = (edge[k], edge[(k + K - 1) % K]);
        // signed_area(x_k, x_{k+1}, x_{k−1}) with r − p = −back:
        // e₀(−back₁) − (−back₀)e₁ = back₀e₁ − e₀back₁, the same bits
        min_cross = min_cross.min(2.0 * (0.5 * (back[0] * e[1] - e[0] * back[1])));
        max_edge_sq = max_edge_sq.max(e[0].powi(2) + e[1].powi(2));
    }
    (min_cross, max_edge_sq)
}

/// Number of folded cells of `cells` at the positions `uv`.
pub fn count_folded(uv: &[[f64; 2]], cells: &[Cell]) -> usize {
    cells.iter().filter(|c| is_folded(uv, c)).count()
}

/// A cell as a reader found it, before [`Mesh::from_indices`] checks it:
/// how many node indices it listed, and the first four of them (a list of
/// another length is an error, which names the length). Fixed-size, so
/// that a reader keeps no vector a cell: at 10⁶ cells those were 10⁶
/// allocations of the JSON and `.glb` readers.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct RawCell {
    pub len: usize,
    pub first: [i64; 4],
}

impl RawCell {
    /// The cell of a list of node indices.
    pub fn from_slice(nodes: &[i64]) -> Self {
        let mut c = RawCell::default();
        for &i in nodes {
            c.push(i);
        }
        c
    }

    /// Appends one node index (one past the fourth is counted, not kept).
    #[inline]
    pub fn push(&mut self, node: i64) {
        if let Some(slot) = self.first.get_mut(self.len) {
            *slot = node;
        }
        self.len += 1;
    }

    /// The node indices of a triangle or a quadrilateral; None for any
    /// other length.
    pub fn nodes(&self) -> Option<&[i64]> {
        matches!(self.len, 3 | 4).then(|| &self.first[..self.len])
    }
}

impl Mesh {
    pub fn new(uv: Vec<[f64; 2]>, cells: Vec<Cell>) -> Self {
        Self { uv, cells }
    }

    /// Builds a mesh from untrusted index lists (as read from a file), checking
    /// cell arity and index range.
    pub fn from_indices(uv: Vec<[f64; 2]>, cells: &[RawCell]) -> Result<Mesh, MeshError> {
        let n = uv.len();
        let mut out = Vec::with_capacity(cells.len());
        let mut buf = [0usize; 4];
        for (ci, c) in cells.iter().enumerate() {
            let Some(nodes) = c.nodes() else {
                return Err(MeshError::CellArity {
                    cell: ci,
                    len: c.len,
                });
            };
            for (k, &i) in nodes.iter().enumerate() {
                if i < 0 || i as u64 >= n as u64 {
                    return Err(MeshError::IndexOutOfRange {
                        cell: ci,
                        index: i,
                        nodes: n,
                    });
                }
                buf[k] = i as usize;
            }
            out.push(Cell::from_slice(&buf[..nodes.len()]).expect("arity checked"));
        }
        Ok(Mesh { uv, cells: out })
    }

    pub fn node_count(&self) -> usize {
        self.uv.len()
    }

    pub fn cell_count(&self) -> usize {
        self.cells.len()
    }

    /// Sum of the cells' signed (shoelace) areas in (u, v).
    pub fn signed_area(&self) -> f64 {
        self.cells
            .iter()
            .map(|c| {
                let n = c.nodes();
                let k = n.len();
                (0..k)
                    .map(|i| {
                        let (a, b) = (self.uv[n[i]], self.uv[n[(i + 1) % k]]);
                        0.5 * (a[0] * b[1] - b[0] * a[1])
                    })
                    .sum::<f64>()
            })
            .sum()
    }

    /// Validates the mesh for a surface's domain, and reorients a clockwise mesh.
    ///
    /// Checks, in order: nodes and cells present, index range and arity (for
    /// meshes not built by [`Mesh::from_indices`]), no node repeated in a cell,
    /// finite coordinates inside the domain, every edge shared by at most two
    /// cells, consistent orientation of neighbouring cells.
    pub fn validate(&mut self, domain: &Domain) -> Result<MeshCheck, MeshError> {
        self.validate_with_topology(domain).map(|(check, _)| check)
    }

    /// [`Mesh::validate`], and the [`Topology`] it builds on the way (of
    /// the mesh as validation leaves it), for a caller that needs it next:
    /// at 10⁶ nodes building it takes about 0.16 s.
    pub fn validate_with_topology(
        &mut self,
        domain: &Domain,
    ) -> Result<(MeshCheck, Topology), MeshError> {
        if self.uv.is_empty() {
            return Err(MeshError::NoNodes);
        }
        if self.cells.is_empty() {
            return Err(MeshError::NoCells);
        }
        let n = self.uv.len();
        for (node, p) in self.uv.iter().enumerate() {
            if !p[0].is_finite() || !p[1].is_finite() {
                return Err(MeshError::NonFinite {
                    node,
                    u: p[0],
                    v: p[1],
                });
            }
            if !domain.contains(*p) {
                return Err(MeshError::OutsideDomain {
                    node,
                    u: p[0],
                    v: p[1],
                    domain: *domain,
                });
            }
        }
        for (ci, c) in self.cells.iter().enumerate() {
            let nodes = c.nodes();
            for (k, &a) in nodes.iter().enumerate() {
                if a >= n {
                    return Err(MeshError::IndexOutOfRange {
                        cell: ci,
                        index: a as i64,
                        nodes: n,
                    });
                }
                if nodes[..k].contains(&a) {
                    return Err(MeshError::RepeatedNode { cell: ci, node: a });
                }
            }
            degenerate_cell(&self.uv, ci, nodes)?;
        }
        let mut check = MeshCheck::default();
        if self.signed_area() < 0.0 {
            for c in &mut self.cells {
                *c = c.reversed();
            }
            check.reoriented = true;
        }
        let topology = Topology::build(self)?;
        check.folded_cells = count_folded(&self.uv, &self.cells);
        Ok((check, topology))
    }
}

/// A cell with two nodes at one point, or (a triangle, or a quad as a whole)
/// with no area in (u, v): no element can be formed on it, so it is refused
/// with the mesh rather than failing in the assembly. A folded cell (its
/// area negative, or a quad's corner reflex) is accepted: the solver
/// untangles it.
fn degenerate_cell(uv: &[[f64; 2]], cell: usize, nodes: &[usize]) -> Result<(), MeshError> {
    let k = nodes.len();
    let mut longest: f64 = 0.0;
    let mut twice_area = 0.0;
    for i in 0..k {
        let (a, b) = (nodes[i], nodes[(i + 1) % k]);
        let (p, q) = (uv[a], uv[b]);
        if p == q {
            return Err(MeshError::CoincidentNodes {
                cell,
                a: a.min(b),
                b: a.max(b),
                u: p[0],
                v: p[1],
            });
        }
        longest = longest.max((q[0] - p[0]).hypot(q[1] - p[1]));
        twice_area += (p[0] - uv[nodes[0]][0]) * (q[1] - uv[nodes[0]][1])
            - (q[0] - uv[nodes[0]][0]) * (p[1] - uv[nodes[0]][1]);
    }
    // relative to the cell's size, as the assembly judges a degenerate element
    if twice_area.abs() <= ZERO_AREA * longest * longest {
        return Err(MeshError::ZeroArea { cell });
    }
    Ok(())
}

/// A cell has no area when twice its (u, v) area is at most this times the
/// square of its longest edge: the rounding of collinear nodes.
const ZERO_AREA: f64 = 1e-14;

/// Edge adjacency and boundary structure of a mesh.
#[derive(Clone, Debug)]
pub struct Topology {
    /// Undirected edges (a < b); empty after [`Topology::forget_edges`].
    pub edges: Vec<[usize; 2]>,
    /// Edges used by exactly one cell; empty after [`Topology::forget_edges`].
    pub boundary_edges: Vec<[usize; 2]>,
    /// Edge-connected neighbours of each node, in CSR form: the neighbours of
    /// node i are `neighbours[neighbour_start[i]..neighbour_start[i + 1]]`, sorted.
    pub neighbour_start: Vec<usize>,
    pub neighbours: Vec<usize>,
    /// True for nodes on a boundary edge.
    pub on_boundary: Vec<bool>,
    /// True for nodes no cell uses.
    pub unused: Vec<bool>,
}

impl Topology {
    /// Builds the adjacency; fails on non-manifold or inconsistently oriented
    /// edges, naming the first offending edge in the order of the cells and
    /// of each cell's edges.
    ///
    /// The half-edges (one per cell side) are bucketed by their smaller node
    /// (a counting sort, in the order of the cells), and each bucket (a few
    /// entries) is grouped by the larger node: the edges come out sorted
    /// with no hash map and no global sort (at 10⁶ quads: 4 × 10⁶
    /// half-edges, a hash map of 2 × 10⁶ edges took about a second).
    pub fn build(mesh: &Mesh) -> Result<Topology, MeshError> {
        let n = mesh.uv.len();
        // bucket a's half-edges {a, b} (a < b): the larger node, and the cell
        // with one bit for the direction (a -> b in the cell's order)
        let mut bucket_start = vec![0usize; n + 1];
        for c in &mesh.cells {
            for (a, b) in c.edges() {
                bucket_start[a.min(b) + 1] += 1;
            }
        }
        for i in 0..n {
            bucket_start[i + 1] += bucket_start[i];
        }
        let mut fill = bucket_start.clone();
        let mut half = vec![HalfEdge::default(); bucket_start[n]];
        for (ci, c) in mesh.cells.iter().enumerate() {
            for (a, b) in c.edges() {
                let low = a.min(b);
                half[fill[low]] = HalfEdge {
                    other: a.max(b),
                    cell_forward: ci << 1 | usize::from(a < b),
                };
                fill[low] += 1;
            }
        }
        drop(fill);
        let mut edges = Vec::with_capacity(half.len() / 2 + 1);
        let mut boundary_edges = Vec::new();
        // the offending half-edge met first in the cells' order
        let mut first_error: Option<((usize, usize), MeshError)> = None;
        for a in 0..n {
            let bucket = &mut half[bucket_start[a]..bucket_start[a + 1]];
            // stable: within an edge, the half-edges stay in the cells' order
            bucket.sort_by_key(|h| h.other);
            for group in bucket.chunk_by(|x, y| x.other == y.other) {
                let b = group[0].other;
                let error = match group {
                    [first, second, ..] if first.forward() == second.forward() => {
                        let (from, to) = if second.forward() { (a, b) } else { (b, a) };
                        Some((
                            second.cell(),
                            (from, to),
                            MeshError::InconsistentOrientation {
                                a: from,
                                b: to,
                                first: first.cell(),
                                second: second.cell(),
                            },
                        ))
                    }
                    [_, _, third, ..] => {
                        let (from, to) = if third.forward() { (a, b) } else { (b, a) };
                        Some((
                            third.cell(),
                            (from, to),
                            MeshError::NonManifoldEdge { a, b, count: 3 },
                        ))
                    }
                    _ => None,
                };
                if let Some((cell, side, e)) = error {
                    let k = mesh.cells[cell]
                        .edges()
                        .position(|s| s == side)
                        .expect("a half-edge is one of its cell's sides");
                    if first_error.as_ref().is_none_or(|(at, _)| (cell, k) < *at) {
                        first_error = Some(((cell, k), e));
                    }
                }
                edges.push([a, b]);
                if group.len() == 1 {
                    boundary_edges.push([a, b]);
                }
            }
        }
        if let Some((_, e)) = first_error {
            return Err(e);
        }
        drop(half);

        let mut neighbour_start = vec![0usize; n + 1];
        for &[a, b] in &edges {
            neighbour_start[a + 1] += 1;
            neighbour_start[b + 1] += 1;
        }
        for i in 0..n {
            neighbour_start[i + 1] += neighbour_start[i];
        }
        let mut fill = neighbour_start.clone();
        let mut neighbours = vec![0usize; neighbour_start[n]];
        // edges are sorted, so each node receives its smaller neighbours (as
        // the b of an earlier edge) in order before its larger ones
        for &[a, b] in &edges {
            neighbours[fill[a]] = b;
            fill[a] += 1;
            neighbours[fill[b]] = a;
            fill[b] += 1;
        }
        debug_assert!(
            (0..n).all(|i| neighbours[neighbour_start[i]..neighbour_start[i + 1]].is_sorted())
        );
        let (on_boundary, unused) = node_flags(mesh, &boundary_edges);
        Ok(Topology {
            edges,
            boundary_edges,
            neighbour_start,
            neighbours,
            on_boundary,
            unused,
        })
    }

    /// Frees the edge lists, keeping the adjacency and the node flags: the
    /// Picard iteration reads only those after its setup (at 10⁶ nodes the
    /// edges are 32 MB).
    pub fn forget_edges(&mut self) {
        self.edges = Vec::new();
        self.boundary_edges = Vec::new();
    }

    pub fn neighbours_of(&self, node: usize) -> &[usize] {
        &self.neighbours[self.neighbour_start[node]..self.neighbour_start[node + 1]]
    }

    /// For each node on the mesh boundary, the edges of the domain rectangle it
    /// lies on (a corner lies on two); interior nodes lie on none.
    pub fn domain_edges(&self, mesh: &Mesh, domain: &Domain) -> Vec<DomainEdges> {
        mesh.uv
            .iter()
            .zip(&self.on_boundary)
            .map(|(p, &b)| {
                if b {
                    domain.edges_of(*p)
                } else {
                    DomainEdges::default()
                }
            })
            .collect()
    }
}

/// [`Topology::on_boundary`] and [`Topology::unused`] of every node.
fn node_flags(mesh: &Mesh, boundary_edges: &[[usize; 2]]) -> (Vec<bool>, Vec<bool>) {
    let n = mesh.uv.len();
    let mut on_boundary = vec![false; n];
    for &[a, b] in boundary_edges {
        on_boundary[a] = true;
        on_boundary[b] = true;
    }
    let mut unused = vec![true; n];
    for c in &mesh.cells {
        for &a in c.nodes() {
            unused[a] = false;
        }
    }
    (on_boundary, unused)
}

/// One cell side in [`Topology::build`]'s buckets, which are keyed by the
/// side's smaller node.
#[derive(Clone, Copy, Default)]
struct HalfEdge {
    /// The larger node.
    other: usize,
    /// The cell's index shifted left by one, and 1 if the cell goes from the
    /// smaller node to the larger.
    cell_forward: usize,
}

impl HalfEdge {
    fn cell(self) -> usize {
        self.cell_forward >> 1
    }

    fn forward(self) -> bool {
        self.cell_forward & 1 == 1
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A cell with two nodes at one point, or whose nodes lie on one line,
    /// is refused with the mesh, naming the cell.
    #[test]
    fn cells_without_area_are_refused() {
        let d = Domain::new(0.0, 1.0, 0.0, 1.0);
        let square = |cells: Vec<Cell>, uv: Vec<[f64; 2]>| Mesh::new(uv, cells).validate(&d);
        let uv = vec![
            [0.0, 0.0],
            [0.5, 0.0],
            [1.0, 0.0],
            [1.0, 1.0],
            [0.0, 1.0],
            [1.0, 1.0],
        ];
        let collinear = vec![
            Cell::Tri([0, 1, 2]),
            Cell::Tri([0, 2, 3]),
            Cell::Tri([0, 3, 4]),
        ];
        assert!(matches!(
            square(collinear, uv.clone()),
            Err(MeshError::ZeroArea { cell: 0 })
        ));
        let coincident = vec![Cell::Tri([0, 2, 3]), Cell::Tri([0, 3, 5])];
        match square(coincident, uv.clone()) {
            Err(
                e @ MeshError::CoincidentNodes {
                    cell: 1,
                    a: 3,
                    b: 5,
                    ..
                },
            ) => {
                assert!(e.to_string().contains("(u, v) = (1, 1)"), "{e}")
            }
            other => panic!("expected CoincidentNodes, got {other:?}"),
        }
        // a triangle-shaped quad (a straight corner) still has its area
        let quad = vec![Cell::Quad([0, 1, 2, 3]), Cell::Tri([0, 3, 4])];
        assert!(square(quad, uv).is_ok());
    }

    fn unit() -> Domain {
        Domain::new(0.0, 1.0, 0.0, 1.0)
    }

    /// 2 × 2 quads on the unit square.
    fn small() -> Mesh {
        let mut uv = vec![];
        for i in 0..3 {
            for j in 0..3 {
                uv.push([i as f64 / 2.0, j as f64 / 2.0]);
            }
        }
        let id = |i: usize, j: usize| i * 3 + j;
        let mut cells = vec![];
        for i in 0..2 {
            for j in 0..2 {
                cells.push(Cell::Quad([
                    id(i, j),
                    id(i + 1, j),
                    id(i + 1, j + 1),
                    id(i, j + 1),
                ]));
            }
        }
        Mesh::new(uv, cells)
    }

    /// Edges, boundary edges, neighbour starts and neighbours.
    type Adjacency = (Vec<[usize; 2]>, Vec<[usize; 2]>, Vec<usize>, Vec<usize>);

    /// The edge map [`Topology::build`] replaced: every cell side into a
    /// hash map in the cells' order, failing at the first side that makes
    /// an edge non-manifold or inconsistently oriented.
    fn topology_by_map(mesh: &Mesh) -> Result<Adjacency, MeshError> {
        use std::collections::HashMap;
        let n = mesh.uv.len();
        // edge -> (cell going low -> high, cell going high -> low, uses)
        type Uses = (Option<usize>, Option<usize>, usize);
        let mut map: HashMap<(usize, usize), Uses> = HashMap::new();
        for (ci, c) in mesh.cells.iter().enumerate() {
            for (a, b) in c.edges() {
                let key = (a.min(b), a.max(b));
                let e = map.entry(key).or_default();
                e.2 += 1;
                if e.2 > 2 {
                    return Err(MeshError::NonManifoldEdge {
                        a: key.0,
                        b: key.1,
                        count: e.2,
                    });
                }
                let slot = if a < b { &mut e.0 } else { &mut e.1 };
                if let Some(first) = *slot {
                    return Err(MeshError::InconsistentOrientation {
                        a,
                        b,
                        first,
                        second: ci,
                    });
                }
                *slot = Some(ci);
            }
        }
        let mut edges: Vec<[usize; 2]> = map.keys().map(|&(a, b)| [a, b]).collect();
        edges.sort_unstable();
        let mut boundary_edges: Vec<[usize; 2]> = map
            .iter()
            .filter(|(_, e)| e.2 == 1)
            .map(|(&(a, b), _)| [a, b])
            .collect();
        boundary_edges.sort_unstable();
        let mut lists = vec![Vec::new(); n];
        for &[a, b] in &edges {
            lists[a].push(b);
            lists[b].push(a);
        }
        let mut neighbour_start = vec![0];
        let mut neighbours = vec![];
        for l in &mut lists {
            l.sort_unstable();
            neighbours.extend_from_slice(l);
            neighbour_start.push(neighbours.len());
        }
        Ok((edges, boundary_edges, neighbour_start, neighbours))
    }

    proptest::proptest! {
        /// The bucketed build is the edge map's, adjacency and errors alike,
        /// on grids of quads and split quads with cells reversed, repeated
        /// and removed at random (so most cases are rejected somewhere).
        #[test]
        fn bucketed_topology_is_the_edge_map(
            nu in 2usize..7,
            nv in 2usize..7,
            split in proptest::collection::vec(0u8..3, 36),
            edits in proptest::collection::vec((0u8..4, 0usize..72), 0..4),
        ) {
            let id = |i: usize, j: usize| j * nu + i;
            let mut cells = vec![];
            for j in 0..nv - 1 {
                for i in 0..nu - 1 {
                    let [a, b, c, d] = [id(i, j), id(i + 1, j), id(i + 1, j + 1), id(i, j + 1)];
                    match split[j * 6 + i] {
                        0 => cells.push(Cell::Quad([a, b, c, d])),
                        1 => cells.extend([Cell::Tri([a, b, c]), Cell::Tri([a, c, d])]),
                        _ => cells.extend([Cell::Tri([a, b, d]), Cell::Tri([b, c, d])]),
                    }
                }
            }
            for (kind, at) in edits {
                let k = at % cells.len();
                match kind {
                    0 => cells[k] = cells[k].reversed(),
                    1 => cells.insert((at / 2) % cells.len(), cells[k]),
                    2 if cells.len() > 1 => {
                        cells.remove(k);
                    }
                    _ => cells.push(cells[k].reversed()),
                }
            }
            let uv = (0..nu * nv).map(|k| [(k % nu) as f64, (k / nu) as f64]).collect();
            let mesh = Mesh::new(uv, cells);
            match (Topology::build(&mesh), topology_by_map(&mesh)) {
                (Ok(t), Ok(r)) => {
                    let (on_boundary, unused) = node_flags(&mesh, &r.1);
                    proptest::prop_assert_eq!(t.edges, r.0);
                    proptest::prop_assert_eq!(t.boundary_edges, r.1);
                    proptest::prop_assert_eq!(t.neighbour_start, r.2);
                    proptest::prop_assert_eq!(t.neighbours, r.3);
                    proptest::prop_assert_eq!(t.on_boundary, on_boundary);
                    proptest::prop_assert_eq!(t.unused, unused);
                }
                (t, r) => proptest::prop_assert_eq!(t.err(), r.err()),
            }
        }
    }

    #[test]
    fn grid_validates_and_classifies_boundary() {
        let mut m = small();
        let check = m.validate(&unit()).unwrap();
        assert_eq!(
            check,
            MeshCheck {
                reoriented: false,
                folded_cells: 0
            }
        );
        let t = Topology::build(&m).unwrap();
        assert_eq!(t.edges.len(), 12);
        assert_eq!(t.boundary_edges.len(), 8);
        assert_eq!(t.neighbours_of(4), &[1, 3, 5, 7]);
        assert!(!t.on_boundary[4]);
        let de = t.domain_edges(&m, &unit());
        assert_eq!(de[0].count(), 2); // corner (0, 0)
        assert!(de[1].u_min && !de[1].on_v_edge()); // (0, 0.5)
        assert!(!de[4].any());
    }

    #[test]
    fn clockwise_mesh_is_reoriented() {
        let mut m = small();
        for c in &mut m.cells {
            *c = c.reversed();
        }
        let check = m.validate(&unit()).unwrap();
        assert!(check.reoriented);
        assert_eq!(m, small());
    }

    #[test]
    fn errors_name_the_fault() {
        let uv = vec![[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]];
        assert_eq!(
            Mesh::from_indices(uv.clone(), &[RawCell::from_slice(&[0, 1, 3])]).unwrap_err(),
            MeshError::IndexOutOfRange {
                cell: 0,
                index: 3,
                nodes: 3
            }
        );
        assert_eq!(
            Mesh::from_indices(uv.clone(), &[RawCell::from_slice(&[0, 1, 2, 0, 1])]).unwrap_err(),
            MeshError::CellArity { cell: 0, len: 5 }
        );
        let mut m = Mesh::from_indices(uv.clone(), &[RawCell::from_slice(&[0, 1, 1])]).unwrap();
        assert_eq!(
            m.validate(&unit()).unwrap_err(),
            MeshError::RepeatedNode { cell: 0, node: 1 }
        );
        let mut m = Mesh::new(
            vec![[0.0, f64::NAN], [1.0, 0.0], [0.0, 1.0]],
            vec![Cell::Tri([0, 1, 2])],
        );
        assert!(matches!(
            m.validate(&unit()),
            Err(MeshError::NonFinite { node: 0, .. })
        ));
        let mut m = Mesh::new(
            vec![[0.0, 0.0], [1.5, 0.0], [0.0, 1.0]],
            vec![Cell::Tri([0, 1, 2])],
        );
        assert!(matches!(
            m.validate(&unit()),
            Err(MeshError::OutsideDomain { node: 1, .. })
        ));
        let mut m = Mesh::new(uv.clone(), vec![]);
        assert_eq!(m.validate(&unit()).unwrap_err(), MeshError::NoCells);
        // two triangles on the same side of edge (0, 1): same direction
        let mut m = Mesh::new(
            vec![[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [1.0, 1.0]],
            vec![Cell::Tri([0, 1, 2]), Cell::Tri([0, 1, 3])],
        );
        assert!(matches!(
            m.validate(&unit()),
            Err(MeshError::InconsistentOrientation { .. })
        ));
    }

    #[test]
    fn thin_and_folded_cells_are_degenerate() {
        let uv = vec![[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0], [0.5, 1e-9]];
        let square = Cell::Quad([0, 1, 2, 3]);
        assert!(!is_degenerate(&uv, &square));
        assert!(!is_degenerate(&uv, &Cell::Tri([0, 1, 2])));
        // a sliver: positive area, so not folded, but 2 × area / edge² = 1e-9
        let sliver = Cell::Tri([0, 1, 4]);
        assert!(!is_folded(&uv, &sliver) && is_degenerate(&uv, &sliver));
        // a quad with one corner almost straight
        let mut flat = uv.clone();
        flat[2] = [1.0, 1e-9];
        assert!(!is_folded(&flat, &square) && is_degenerate(&flat, &square));
        // folded and clockwise cells are degenerate too
        assert!(is_degenerate(&uv, &Cell::Tri([0, 2, 1])));
        let mut folded = uv.clone();
        folded[2] = [0.2, 0.2];
        assert!(is_folded(&folded, &square) && is_degenerate(&folded, &square));
        // one pass tells both
        for (uv, c) in [
            (&uv, &square),
            (&uv, &sliver),
            (&flat, &square),
            (&folded, &square),
        ] {
            let s = cell_state(uv, c);
            assert_eq!(
                (s.folded, s.degenerate),
                (is_folded(uv, c), is_degenerate(uv, c))
            );
        }
        let clockwise = cell_state(&uv, &Cell::Tri([0, 2, 1]));
        assert!(clockwise.folded && clockwise.degenerate);
        // the measure does not depend on the cell's size
        let tiny: Vec<[f64; 2]> = uv.iter().map(|p| [1e-6 * p[0], 1e-6 * p[1]]).collect();
        assert!(!is_degenerate(&tiny, &square) && is_degenerate(&tiny, &sliver));
    }

    /// `cell_state` with each edge formed once is the corner triangles'
    /// signed areas and edges formed corner by corner, to the bit: random
    /// quads and triangles (convex, non-convex, folded, slivers, repeated
    /// nodes) from a fixed linear congruential sequence.
    #[test]
    fn cell_state_is_the_corner_triangles_to_the_bit() {
        let mut seed = 0x2545_f491_4f6c_dd1d_u64;
        let mut next = || {
            seed = seed.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1);
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut uv: Vec<[f64; 2]> = (0..4000).map(|_| [next() * 3.0 - 1.0, next()]).collect();
        // a few exact repeats and collinear points
        uv[1] = uv[0];
        uv[2] = [2.0 * uv[3][0] - uv[4][0], 2.0 * uv[3][1] - uv[4][1]];
        for i in 0..1000 {
            let n: [usize; 4] = std::array::from_fn(|k| (4 * i + k) % uv.len());
            for cell in [
                Cell::Quad(n),
                Cell::Tri([n[0], n[1], n[2]]),
                Cell::Quad([0, 1, 3, 4]),
            ] {
                let mut min_cross = f64::INFINITY;
                let mut max_edge_sq: f64 = 0.0;
                cell.for_each_corner(|p, q, r| {
                    let (p, q, r) = (uv[p], uv[q], uv[r]);
                    min_cross = min_cross.min(2.0 * signed_area(p, q, r));
                    max_edge_sq = max_edge_sq.max((q[0] - p[0]).powi(2) + (q[1] - p[1]).powi(2));
                });
                let (got_cross, got_edge) = match &cell {
                    Cell::Tri(n) => corner_extremes(&uv, n),
                    Cell::Quad(n) => corner_extremes(&uv, n),
                };
                assert_eq!(got_cross.to_bits(), min_cross.to_bits(), "{cell:?}");
                assert_eq!(got_edge.to_bits(), max_edge_sq.to_bits(), "{cell:?}");
            }
        }
    }

    #[test]
    fn folded_cells_are_counted_not_rejected() {
        let mut m = small();
        m.uv[4] = [0.9, 0.9]; // centre node pushed past the far corner's diagonal
        let check = m.validate(&unit()).unwrap();
        assert!(check.folded_cells > 0);
        assert!(!check.reoriented);
    }
}
