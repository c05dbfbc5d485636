//! Node and cell numbering for memory locality.
//!
//! The solver's arrays follow the mesh's numbering: K's rows and columns are
//! the nodes, the assembly walks the cells in order, and every matrix
//! product reads the vector at the columns of a row. A mesh whose nodes are
//! numbered at random (a Delaunay mesh of random points, or a mesher's
//! insertion order) makes each of those reads a cache miss. When the
//! numbering is that poor ([`NodeOrder::of`]), the solver works on a copy
//! numbered along a Hilbert curve in (u, v), neighbours in the plane being
//! neighbours in memory, and hands back the nodes, cells and per-cell
//! results in the caller's numbering ([`NodeOrder::restore_mesh`], [`NodeOrder::restore_nodes`]).

use super::mesh::{Cell, Mesh};

/// Side of the Hilbert grid: 2¹⁶ × 2¹⁶ cells over the mesh's bounding box.
const HILBERT_ORDER: u32 = 16;

/// A mesh is renumbered when its cells span on average more than this many
/// times √n node numbers (max − min index of a cell's nodes). A structured
/// grid numbered by rows spans about √n, so it keeps its numbering.
const SPAN_FACTOR: f64 = 4.0;

/// The renumbering of a mesh: `new_node[old]` and `old_cell[new]`.
#[derive(Debug, Clone, PartialEq)]
pub struct NodeOrder {
    new_node: Vec<u32>,
    old_cell: Vec<u32>,
}

/// The mean over the cells of the span of their node numbers.
pub fn mean_cell_span(mesh: &Mesh) -> f64 {
    if mesh.cells.is_empty() {
        return 0.0;
    }
    let total: f64 = mesh
        .cells
        .iter()
        .map(|c| {
            let n = c.nodes();
            let (lo, hi) = n
                .iter()
                .fold((usize::MAX, 0), |(lo, hi), &i| (lo.min(i), hi.max(i)));
            (hi - lo) as f64
        })
        .sum();
    total / mesh.cells.len() as f64
}

/// The index of the point (x, y) of the 2^order × 2^order grid along the
/// Hilbert curve (the classic iterative conversion: at each scale, the
/// quadrant, then the rotation that makes the sub-curve continue).
fn hilbert_index(order: u32, mut x: u32, mut y: u32) -> u64 {
    let side = 1u32 << order;
    debug_assert!(x < side && y < side);
    let mut d = 0u64;
    let mut s = side >> 1;
    while s > 0 {
        let rx = u32::from(x & s != 0);
        let ry = u32::from(y & s != 0);
        d += u64::from(s) * u64::from(s) * u64::from((3 * rx) ^ ry);
        if ry == 0 {
            if rx == 1 {
                x = side - 1 - x;
                y = side - 1 - y;
            }
            std::mem::swap(&mut x, &mut y);
        }
        s >>= 1;
    }
    d
}

/// The cell's corners through `map`.
fn relabel(cell: &Cell, map: impl Fn(usize) -> usize) -> Cell {
    match *cell {
        Cell::Tri(t) => Cell::Tri(t.map(&map)),
        Cell::Quad(q) => Cell::Quad(q.map(&map)),
    }
}

impl NodeOrder {
    /// The Hilbert renumbering of `mesh` when its numbering is poor (see
    /// `SPAN_FACTOR`), else None. The nodes go in the order of their
    /// Hilbert index in the bounding box of (u, v) (ties by old number), the
    /// cells in the order of their lowest new node number (ties by old
    /// number). The mesh must be valid (finite coordinates, indices in range).
    pub fn of(mesh: &Mesh) -> Option<NodeOrder> {
        let n = mesh.uv.len();
        if n < 2 || n > u32::MAX as usize || mesh.cells.len() > u32::MAX as usize {
            return None;
        }
        if mean_cell_span(mesh) <= SPAN_FACTOR * (n as f64).sqrt() {
            return None;
        }
        let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        for p in &mesh.uv {
            for k in 0..2 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
        // one scale for both axes, so that the curve's cells are squares in (u, v)
        let extent = (hi[0] - lo[0]).max(hi[1] - lo[1]);
        let cells = f64::from((1u32 << HILBERT_ORDER) - 1);
        let scale = if extent > 0.0 { cells / extent } else { 0.0 };
        let key: Vec<u64> = mesh
            .uv
            .iter()
            .map(|p| {
                let at = |k: usize| ((p[k] - lo[k]) * scale).clamp(0.0, cells) as u32;
                hilbert_index(HILBERT_ORDER, at(0), at(1))
            })
            .collect();
        let mut old_node: Vec<u32> = (0..n as u32).collect();
        old_node.sort_by_key(|&i| (key[i as usize], i));
        let mut new_node = vec![0u32; n];
        for (new, &old) in old_node.iter().enumerate() {
            new_node[old as usize] = new as u32;
        }
        let low = |c: &Cell| c.nodes().iter().map(|&i| new_node[i]).min().unwrap_or(0);
        let mut old_cell: Vec<u32> = (0..mesh.cells.len() as u32).collect();
        old_cell.sort_by_key(|&c| (low(&mesh.cells[c as usize]), c));
        Some(NodeOrder { new_node, old_cell })
    }

    /// `mesh` in the new numbering (cells keep their corner order).
    pub fn apply(&self, mesh: Mesh) -> Mesh {
        let mut uv = vec![[0.0; 2]; mesh.uv.len()];
        for (old, p) in mesh.uv.into_iter().enumerate() {
            uv[self.new_node[old] as usize] = p;
        }
        let cells = self
            .old_cell
            .iter()
            .map(|&c| relabel(&mesh.cells[c as usize], |i| self.new_node[i] as usize))
            .collect();
        Mesh::new(uv, cells)
    }

    /// Per-node values in the new numbering, back in the old one.
    pub fn restore_nodes<T: Copy>(&self, new: &[T]) -> Vec<T> {
        self.new_node.iter().map(|&k| new[k as usize]).collect()
    }

    /// Per-cell values in the new order, back in the old one.
    pub fn restore_cells<T: Copy + Default>(&self, new: &[T]) -> Vec<T> {
        let mut old = vec![T::default(); new.len()];
        for (k, &c) in self.old_cell.iter().enumerate() {
            old[c as usize] = new[k];
        }
        old
    }

    /// A mesh in the new numbering, back in the old one: the inverse of
    /// [`NodeOrder::apply`].
    pub fn restore_mesh(&self, mesh: Mesh) -> Mesh {
        let mut old_node = vec![0usize; self.new_node.len()];
        for (old, &new) in self.new_node.iter().enumerate() {
            old_node[new as usize] = old;
        }
        let mut cells = vec![Cell::Tri([0; 3]); mesh.cells.len()];
        for (k, c) in mesh.cells.iter().enumerate() {
            cells[self.old_cell[k] as usize] = relabel(c, |i| old_node[i]);
        }
        Mesh::new(self.restore_nodes(&mesh.uv), cells)
    }

    /// The old number of the cell numbered `new`.
    pub fn old_cell(&self, new: usize) -> usize {
        self.old_cell[new] as usize
    }
}

#[cfg(test)]
mod tests {
    use super::super::generate::{self, SplitMix64};
    use super::super::surface::Builtin;
    use super::super::{NoProgress, Parallelism, Params, StopRule, adapt};
    use super::*;

    /// The curve visits every point of the grid once, each step to a
    /// neighbour (the defining property of a Hilbert curve).
    #[test]
    fn hilbert_index_is_a_path_through_every_point() {
        let order = 4;
        let side = 1u32 << order;
        let mut at = vec![None; (side * side) as usize];
        for x in 0..side {
            for y in 0..side {
                let d = hilbert_index(order, x, y) as usize;
                assert!(at[d].is_none(), "index {d} twice");
                at[d] = Some((x, y));
            }
        }
        for w in at.windows(2) {
            let ((x0, y0), (x1, y1)) = (w[0].unwrap(), w[1].unwrap());
            assert_eq!(x0.abs_diff(x1) + y0.abs_diff(y1), 1, "{w:?}");
        }
    }

    /// A grid numbered by rows keeps its numbering; a random Delaunay mesh
    /// is renumbered, its cells then span far fewer numbers, and restoring
    /// gives the caller's mesh back exactly.
    #[test]
    fn poor_numberings_are_renumbered_and_restored() {
        let d = Builtin::Corkscrew.domain();
        let grid = generate::structured(&d, 60, 30).unwrap();
        assert_eq!(NodeOrder::of(&grid), None);
        let mesh = generate::delaunay(&d, 5000, 3).unwrap();
        let order = NodeOrder::of(&mesh).expect("a random numbering");
        let renumbered = order.apply(mesh.clone());
        let (before, after) = (mean_cell_span(&mesh), mean_cell_span(&renumbered));
        assert!(after * 20.0 < before, "{before} → {after}");
        assert_eq!(NodeOrder::of(&renumbered), None);
        for (k, c) in renumbered.cells.iter().enumerate() {
            let old = &mesh.cells[order.old_cell(k)];
            for (&i, &j) in c.nodes().iter().zip(old.nodes()) {
                assert_eq!(renumbered.uv[i], mesh.uv[j]);
            }
        }
        let quality: Vec<usize> = (0..renumbered.cells.len()).collect();
        let back = order.restore_cells(&quality);
        assert!(
            back.iter()
                .enumerate()
                .all(|(c, &k)| order.old_cell(k) == c)
        );
        assert_eq!(order.restore_mesh(renumbered), mesh);
    }

    /// Adapting a grid whose nodes and cells were shuffled gives the same
    /// nodes (in the shuffled numbering), cells and per-cell quality as
    /// adapting the grid itself: the solver's renumbering is invisible but
    /// for rounding (sums over cells in another order).
    #[test]
    fn a_shuffled_mesh_adapts_as_the_original() {
        let surface = Builtin::Table;
        let grid = generate::structured(&surface.domain(), 23, 19).unwrap();
        let n = grid.uv.len();
        let mut rng = SplitMix64::new(11);
        let mut shuffle: Vec<usize> = (0..n).collect();
        for i in (1..n).rev() {
            shuffle.swap(i, (rng.next_u64() % (i as u64 + 1)) as usize);
        }
        // node i of the grid is node shuffle[i] of the shuffled mesh
        let mut uv = vec![[0.0; 2]; n];
        for (i, &k) in shuffle.iter().enumerate() {
            uv[k] = grid.uv[i];
        }
        let mut cells: Vec<Cell> = grid
            .cells
            .iter()
            .map(|c| relabel(c, |i| shuffle[i]))
            .collect();
        cells.reverse();
        let shuffled = Mesh::new(uv, cells);
        assert!(NodeOrder::of(&shuffled).is_some());
        let params = Params {
            max_iterations: 6,
            stop: StopRule::Iterations,
            ..Params::default()
        };
        let run = |m: &Mesh| {
            adapt(
                m,
                &surface,
                &params,
                Parallelism::Threads(2),
                &mut NoProgress,
            )
        };
        let (a, b) = (run(&grid).unwrap(), run(&shuffled).unwrap());
        assert_eq!(b.mesh.cells, shuffled.cells);
        let mut moved = 0.0f64;
        for (i, &k) in shuffle.iter().enumerate() {
            for c in 0..2 {
                moved = moved.max((a.mesh.uv[i][c] - b.mesh.uv[k][c]).abs());
            }
            assert!(
                a.xyz[i]
                    .iter()
                    .zip(&b.xyz[k])
                    .all(|(p, q)| (p - q).abs() < 1e-9)
            );
        }
        assert!(a.mesh.uv != grid.uv, "the nodes move");
        assert!(moved < 1e-9, "{moved}");
        let m = a.cell_quality.len();
        for c in 0..m {
            let (p, q) = (a.cell_quality[c], b.cell_quality[m - 1 - c]);
            assert!((p.mean_deviation_deg - q.mean_deviation_deg).abs() < 1e-6);
        }
        let (fa, fb) = (a.report.final_quality, b.report.final_quality);
        assert!((fa.mean_deviation_deg - fb.mean_deviation_deg).abs() < 1e-9);
    }
}
