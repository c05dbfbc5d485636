//! Finite-element assembly of the grid equations (paper Eqs. 19–20, 25–27).
//!
//! Weak form per coordinate u^i (METHOD.md):
//! Σ_n K_mn a_n^i = −λ² f_m^i with
//! K_mn = ∫ ∂φ_m/∂ξ^α √g g^{αβ} ∂φ_n/∂ξ^β dξ and f_m^i = ∫ φ_m F^i √g dξ,
//! integrated over each element's master coordinates with the target metric g
//! of [`super::target_metric`]. Bilinear quadrilaterals use a 2 × 2 (or 3 × 3)
//! Gauss rule on [−1, 1]²; linear triangles a 3-point rule of degree 2 on the
//! unit triangle. K is the same for both coordinates; f has one column each.
//!
//! The sparsity pattern (compressed rows over all nodes) and each cell's slots
//! in it are built once; every iteration refills the values in place. Cells
//! are cut into blocks of consecutive cells, and the blocks greedily
//! coloured so that no two blocks of one colour share a node; the blocks of a
//! colour are assembled in parallel (rayon), each by one thread in cell
//! order, colours one after the other. Each matrix entry therefore receives
//! its contributions in the same order whatever the number of threads, and
//! the result is bit-for-bit independent of the thread count.
//!
//! Blocks rather than single cells, because the values are far larger than
//! the caches at 10⁶ nodes: a colour of single cells touches every row of K,
//! so four colours of a quad grid stream K four times an iteration, where a
//! block's cells share their rows while they are in cache. Where the cells'
//! numbering is not local (a block would then share nodes with too many
//! others), each block is one cell: the classic cell colouring.

use std::sync::atomic::{AtomicU64, Ordering::Relaxed};

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::mesh::{Cell, Mesh};
use super::sparse::RowDot;
use super::surface::metric::MetricError;
use super::surface::{Surface, beltrami_of_jet, height_gradient};
use super::target_metric::{DEGENERATE_AREA, Diffusion, TargetError, TargetMetric, diffusion};

/// Gauss rule for quadrilaterals.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Quadrature {
    /// 2 × 2 Gauss points (the default; exact for K on parallelograms).
    #[default]
    Gauss2,
    /// 3 × 3 Gauss points.
    Gauss3,
}

/// One quadrature point of a master element: weight, shape values and
/// shape gradients with respect to (ξ, η).
#[derive(Clone, Copy, Debug)]
struct Point<const K: usize> {
    w: f64,
    phi: [f64; K],
    dphi: [[f64; 2]; K],
}

/// Bilinear shape functions on [−1, 1]², nodes counter-clockwise from (−1, −1).
const fn quad_point(xi: f64, eta: f64, w: f64) -> Point<4> {
    let s = [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)];
    let mut p = Point {
        w,
        phi: [0.0; 4],
        dphi: [[0.0; 2]; 4],
    };
    let mut k = 0;
    while k < 4 {
        let (a, b) = s[k];
        p.phi[k] = 0.25 * (1.0 + a * xi) * (1.0 + b * eta);
        p.dphi[k] = [0.25 * a * (1.0 + b * eta), 0.25 * b * (1.0 + a * xi)];
        k += 1;
    }
    p
}

/// The tensor product of a 1-D Gauss rule (abscissae `x`, weights `w`).
const fn tensor_rule<const N: usize, const P: usize>(x: [f64; N], w: [f64; N]) -> [Point<4>; P] {
    assert!(P == N * N);
    let mut pts = [quad_point(0.0, 0.0, 0.0); P];
    let mut i = 0;
    while i < N {
        let mut j = 0;
        while j < N {
            pts[i * N + j] = quad_point(x[i], x[j], w[i] * w[j]);
            j += 1;
        }
        i += 1;
    }
    pts
}

/// 1/√3, the abscissa of the 2-point Gauss rule (checked in the tests).
const GAUSS2_X: f64 = 0.577_350_269_189_625_8;
/// √(3/5), the outer abscissa of the 3-point Gauss rule.
const GAUSS3_X: f64 = 0.774_596_669_241_483_4;

/// 2 × 2 Gauss points on [−1, 1]². The rules are constants: nothing is
/// built per assembly, and the element loop runs over a known count.
const QUAD_GAUSS2: [Point<4>; 4] = tensor_rule([-GAUSS2_X, GAUSS2_X], [1.0, 1.0]);
/// 3 × 3 Gauss points on [−1, 1]².
const QUAD_GAUSS3: [Point<4>; 9] = tensor_rule(
    [-GAUSS3_X, 0.0, GAUSS3_X],
    [5.0 / 9.0, 8.0 / 9.0, 5.0 / 9.0],
);

/// Linear shape functions on the unit triangle (0,0), (1,0), (0,1), with the
/// 3-point interior rule of degree 2 (weights 1/6).
const TRI_RULE: [Point<3>; 3] = {
    const fn point(xi: f64, eta: f64) -> Point<3> {
        Point {
            w: 1.0 / 6.0,
            phi: [1.0 - xi - eta, xi, eta],
            dphi: [[-1.0, -1.0], [1.0, 0.0], [0.0, 1.0]],
        }
    }
    [
        point(1.0 / 6.0, 1.0 / 6.0),
        point(2.0 / 3.0, 1.0 / 6.0),
        point(1.0 / 6.0, 2.0 / 3.0),
    ]
};

/// What fails inside the assembly, with the cell it failed in.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum AssemblyError {
    #[error("cell {cell}: {source}")]
    Target { cell: usize, source: TargetError },
    #[error("cell {cell}: {source}")]
    Metric { cell: usize, source: MetricError },
}

/// The parameters the element integrals depend on.
#[derive(Clone, Copy, Debug)]
pub struct ElementParams {
    pub metric: TargetMetric,
    /// Weight c of the quadratic term.
    pub c: f64,
    /// Whether the driving term f is needed (λ² ≠ 0).
    pub driving: bool,
    pub quadrature: Quadrature,
}

/// The element stiffness matrix and driving vectors of one cell.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Element {
    pub k: [[f64; 4]; 4],
    pub f: [[f64; 4]; 2],
}

/// J = ∂(u, v)/∂(ξ, η) of the element with `vertices` at a quadrature
/// point with shape gradients `dphi`: `J[i][α] = Σ_n u^i_n ∂φ_n/∂ξ^α`.
#[inline]
fn jacobian<const K: usize>(vertices: &[[f64; 2]; K], dphi: &[[f64; 2]; K]) -> [[f64; 2]; 2] {
    let mut jac = [[0.0; 2]; 2];
    for n in 0..K {
        for i in 0..2 {
            for a in 0..2 {
                jac[i][a] += vertices[n][i] * dphi[n][a];
            }
        }
    }
    jac
}

/// Integrates one element into `e` (its K and f, Eqs. 25–27; overwritten).
/// `cur` are the element's current vertices (they place the quadrature
/// points on the surface), `reference` the vertices of its reference
/// element. If the reference element is degenerate at a point, the
/// element's own vertices are used instead (documented fallback of the
/// coarse-grained metric); if those are degenerate too, the cell is reported.
#[inline]
fn integrate<const K: usize, const P: usize>(
    rule: &[Point<K>; P],
    cur: &[[f64; 2]; K],
    reference: &[[f64; 2]; K],
    surface: &dyn Surface,
    p: &ElementParams,
    e: &mut Element,
) -> Result<(), AssemblyError> {
    *e = Element::default();
    let quadratic_metric = p.metric.is_quadratic();
    let points = quadrature_points(rule, cur);
    // the driving term asks the surface for (F, G) alone (Eq. 14), all the
    // cell's points in one call; with the quadratic term, from the jet
    let mut beltrami = [[0.0; 2]; P];
    if p.driving && !quadratic_metric {
        beltrami = beltrami_at(surface, &points)?;
    }
    for ((q, pos), fg) in rule.iter().zip(points).zip(beltrami) {
        let jac = jacobian(reference, &q.dphi);
        // the jet only where the quadratic term needs the height gradient
        let jet = quadratic_metric.then(|| surface.jet(pos[0], pos[1]));
        let quadratic = jet.as_ref().map(|j| (p.c, height_gradient(j)));
        let d: Diffusion = match diffusion(jac, quadratic) {
            Ok(d) => d,
            Err(TargetError::Degenerate { .. }) => diffusion(jacobian(cur, &q.dphi), quadratic)
                .map_err(|source| AssemblyError::Target {
                    cell: usize::MAX,
                    source,
                })?,
            Err(source) => {
                return Err(AssemblyError::Target {
                    cell: usize::MAX,
                    source,
                });
            }
        };
        // the upper triangle of w ∇φ_m · A ∇φ_n; K is symmetric (mirrored below)
        let [a11, a12, a22] = d.tensor.map(|a| q.w * a);
        let mut flux = [[0.0; 2]; K];
        for n in 0..K {
            let g = q.dphi[n];
            flux[n] = [a11 * g[0] + a12 * g[1], a12 * g[0] + a22 * g[1]];
        }
        for m in 0..K {
            let g = q.dphi[m];
            for n in m..K {
                e.k[m][n] += g[0] * flux[n][0] + g[1] * flux[n][1];
            }
        }
        if p.driving {
            let fg = match &jet {
                Some(j) => {
                    beltrami_of_jet(j, pos[0], pos[1]).map_err(|source| AssemblyError::Metric {
                        cell: usize::MAX,
                        source,
                    })?
                }
                None => fg,
            };
            for m in 0..K {
                let s = q.w * q.phi[m] * d.sqrt_g;
                e.f[0][m] += s * fg[0];
                e.f[1][m] += s * fg[1];
            }
        }
    }
    for m in 1..K {
        for n in 0..m {
            e.k[m][n] = e.k[n][m];
        }
    }
    Ok(())
}

/// The element's quadrature points in (u, v): Σ_n φ_n(q) `cur[n]`.
#[inline]
fn quadrature_points<const K: usize, const P: usize>(
    rule: &[Point<K>; P],
    cur: &[[f64; 2]; K],
) -> [[f64; 2]; P] {
    std::array::from_fn(|k| {
        let mut pos = [0.0; 2];
        for n in 0..K {
            for i in 0..2 {
                pos[i] += rule[k].phi[n] * cur[n][i];
            }
        }
        pos
    })
}

/// (F, G) of Eq. 14 at `points`, in one call to the surface.
#[inline]
fn beltrami_at<const P: usize>(
    surface: &dyn Surface,
    points: &[[f64; 2]; P],
) -> Result<[[f64; 2]; P], AssemblyError> {
    let mut fg = [[0.0; 2]; P];
    surface
        .beltrami_points(points, &mut fg)
        .map_err(|source| AssemblyError::Metric {
            cell: usize::MAX,
            source,
        })?;
    // a surface whose closed form gives no error of its own (a graph's) is
    // checked here: no quadrature point may carry a non-finite driving term
    if let Some(k) = (0..P).find(|&k| !(fg[k][0].is_finite() && fg[k][1].is_finite())) {
        return Err(AssemblyError::Metric {
            cell: usize::MAX,
            source: MetricError::NotFinite {
                u: points[k][0],
                v: points[k][1],
            },
        });
    }
    Ok(fg)
}

/// The 2 × 2 Gauss rule's shape gradients by node, direction and point:
/// `GAUSS2_DPHI[n][a][q]` = ∂φ_n/∂ξ^a at point q, so that a loop over the
/// points runs over adjacent values.
const GAUSS2_DPHI: [[[f64; 4]; 2]; 4] = {
    let mut t = [[[0.0; 4]; 2]; 4];
    let mut q = 0;
    while q < 4 {
        let mut n = 0;
        while n < 4 {
            t[n][0][q] = QUAD_GAUSS2[q].dphi[n][0];
            t[n][1][q] = QUAD_GAUSS2[q].dphi[n][1];
            n += 1;
        }
        q += 1;
    }
    t
};

/// [`integrate`] for a quad with the 2 × 2 rule and the metric without the
/// quadratic term (the default protocol, and every iteration of Table 1
/// and of the 10⁶-node benchmark): the same operations in the same order,
/// so the same bits, written as loops over the four points, which the
/// compiler turns into paired (SIMD) arithmetic. Any other case, and a
/// cell whose reference element is degenerate at a point (whose fallback
/// and errors [`integrate`] handles), goes to [`integrate`].
///
/// The cell is its `nodes` in `uv` and `reference_uv`, read here, not arrays
/// gathered by the caller: a gathered array is written a point (16 bytes)
/// at a time and was read back four coordinates (32 bytes) at a time, a
/// load that the two stores before it cannot forward to (measured: a
/// quarter of the kernel's time on the Table 1 row went to such copies).
/// Only the fallback, which takes the arrays by reference, gathers them.
#[inline]
fn integrate_quad_gauss2(
    uv: &[[f64; 2]],
    reference_uv: &[[f64; 2]],
    nodes: &[usize; 4],
    surface: &dyn Surface,
    p: &ElementParams,
    e: &mut Element,
) -> Result<(), AssemblyError> {
    if p.metric.is_quadratic() {
        return integrate_gathered(&QUAD_GAUSS2, uv, reference_uv, nodes, surface, p, e);
    }
    let cur: [[f64; 2]; 4] = nodes.map(|n| uv[n]);
    let reference: [[f64; 2]; 4] = nodes.map(|n| reference_uv[n]);
    let dphi = &GAUSS2_DPHI;
    // J[i][a] at each point (jacobian's sums, node by node)
    let mut jac = [[[0.0; 4]; 2]; 2];
    for n in 0..4 {
        for i in 0..2 {
            for a in 0..2 {
                for q in 0..4 {
                    jac[i][a][q] += reference[n][i] * dphi[n][a][q];
                }
            }
        }
    }
    // diffusion() with M = I, point by point
    let (mut sqrt_g, mut tensor) = ([0.0; 4], [[0.0; 4]; 3]);
    let mut regular = true;
    for q in 0..4 {
        let (j00, j01, j10, j11) = (jac[0][0][q], jac[0][1][q], jac[1][0][q], jac[1][1][q]);
        let det_j = j00 * j11 - j01 * j10;
        let g11 = j00 * j00 + j10 * j10;
        let g12 = j00 * j01 + j10 * j11;
        let g22 = j01 * j01 + j11 * j11;
        let sg = det_j.abs();
        regular &= sg.is_finite() && sg > DEGENERATE_AREA * (g11 + g22);
        let inv = 1.0 / sg;
        let w = QUAD_GAUSS2[q].w;
        sqrt_g[q] = sg;
        tensor[0][q] = w * (g22 * inv);
        tensor[1][q] = w * (-g12 * inv);
        tensor[2][q] = w * (g11 * inv);
    }
    if !regular {
        return integrate_gathered(&QUAD_GAUSS2, uv, reference_uv, nodes, surface, p, e);
    }
    *e = Element::default();
    // flux[n][c][q] = (A ∇φ_n)_c; K's upper triangle summed point by point
    let mut flux = [[[0.0; 4]; 2]; 4];
    for n in 0..4 {
        for q in 0..4 {
            let (g0, g1) = (dphi[n][0][q], dphi[n][1][q]);
            flux[n][0][q] = tensor[0][q] * g0 + tensor[1][q] * g1;
            flux[n][1][q] = tensor[1][q] * g0 + tensor[2][q] * g1;
        }
    }
    for m in 0..4 {
        for n in m..4 {
            let mut t = [0.0; 4];
            for q in 0..4 {
                t[q] = dphi[m][0][q] * flux[n][0][q] + dphi[m][1][q] * flux[n][1][q];
            }
            for tq in t {
                e.k[m][n] += tq;
            }
        }
    }
    if p.driving {
        let fg = beltrami_at(surface, &quadrature_points(&QUAD_GAUSS2, &cur))?;
        for q in 0..4 {
            let rule = &QUAD_GAUSS2[q];
            for m in 0..4 {
                let s = rule.w * rule.phi[m] * sqrt_g[q];
                e.f[0][m] += s * fg[q][0];
                e.f[1][m] += s * fg[q][1];
            }
        }
    }
    for m in 1..4 {
        for n in 0..m {
            e.k[m][n] = e.k[n][m];
        }
    }
    Ok(())
}

fn gather<const K: usize>(uv: &[[f64; 2]], nodes: &[usize]) -> [[f64; 2]; K] {
    std::array::from_fn(|k| uv[nodes[k]])
}

/// [`integrate`] of the cell with `nodes` in `uv` and `reference`: the
/// arrays gathered here, out of line (the quad kernel's fallback).
#[cold]
#[inline(never)]
fn integrate_gathered<const P: usize>(
    rule: &[Point<4>; P],
    uv: &[[f64; 2]],
    reference: &[[f64; 2]],
    nodes: &[usize; 4],
    surface: &dyn Surface,
    p: &ElementParams,
    e: &mut Element,
) -> Result<(), AssemblyError> {
    let (cur, refv) = (gather(uv, nodes), gather(reference, nodes));
    integrate(rule, &cur, &refv, surface, p, e)
}

/// Nodes a task forms the rows of K's pattern for ([`Assembly::new`]).
const PATTERN_BLOCK: usize = 4096;
/// Colours at most; blocks that would need more are assembled one by one.
const MAX_COLOURS: usize = 64;
/// Colours of blocks at most, so that a colour has blocks for every thread
/// (at least [`BLOCKS_MIN`] / 32 on average). Measured: quad grids numbered
/// row by row need two to four, the Delaunay generator's triangles ten to
/// fifteen, even a random numbering seven (a block's cells then touch few
/// of the nodes); a mesh where every block shares a node (a fan) needs one
/// colour a block, and its cells are coloured one by one.
const MAX_BLOCK_COLOURS: usize = 32;
/// Cells per block at most: four rows of a 1000-wide quad grid, whose
/// entries of K (about 300 KB) stay in cache while the block is assembled.
const BLOCK_CELLS_MAX: usize = 4096;
/// Blocks per mesh at least (where the mesh has as many cells), so that a
/// colour has blocks enough for every thread.
const BLOCKS_MIN: usize = 256;

/// The fixed sparsity pattern of K (compressed rows over all nodes, columns
/// sorted), each cell's slots in it, the cell colouring, and the values.
pub struct Assembly {
    /// Row starts: the entries of row i are `row_start[i]..row_start[i + 1]`.
    pub row_start: Vec<usize>,
    /// Column of each entry (32-bit: the slots of a cell are too).
    pub col: Vec<u32>,
    /// K's values, one per entry (bits of f64; see the module doc).
    values: Vec<AtomicU64>,
    /// f for both coordinates, one per node.
    rhs: [Vec<AtomicU64>; 2],
    slots: Vec<u32>,
    /// Stride of `slots`: room for the largest element matrix of the mesh,
    /// 9 when every cell is a triangle (2 × 10⁶ triangles at 10⁶ nodes: 72
    /// MB, where room for a quadrilateral's 4 × 4 would take 128 MB), else 16.
    slot_stride: usize,
    /// Cell ranges [start, end) of each colour; no two of a colour share a node.
    colours: Vec<Vec<(u32, u32)>>,
    quadrature: Quadrature,
    /// How many times K was assembled: what is computed from K once and
    /// kept (see [`Assembly::version`]) is known by it.
    version: u64,
}

impl std::fmt::Debug for Assembly {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Assembly")
            .field("nodes", &(self.row_start.len() - 1))
            .field("nnz", &self.col.len())
            .field("colours", &self.colours.len())
            .finish()
    }
}

#[inline]
fn add(a: &AtomicU64, x: f64) {
    // Race-free: within one colour no two cells touch the same entry.
    a.store((f64::from_bits(a.load(Relaxed)) + x).to_bits(), Relaxed);
}

/// The bit of a slot that marks the cell writing it first (see
/// [`Assembly::assemble`]).
const FIRST: u32 = 1 << 31;

/// [`add`] to zero when `first` (0 + x, not x: a −0 contribution stays +0,
/// as when the entry was zeroed before), else [`add`].
#[inline]
fn put(a: &AtomicU64, x: f64, first: bool) {
    if first {
        a.store((0.0 + x).to_bits(), Relaxed);
    } else {
        add(a, x);
    }
}

impl Assembly {
    /// Builds the pattern, the slot table and the colouring for a mesh.
    pub fn new(mesh: &Mesh, quadrature: Quadrature) -> Self {
        let n = mesh.uv.len();
        // node -> cells
        let mut deg = vec![0usize; n + 1];
        for c in &mesh.cells {
            for &a in c.nodes() {
                deg[a + 1] += 1;
            }
        }
        for i in 0..n {
            deg[i + 1] += deg[i];
        }
        let mut fill = deg.clone();
        let mut node_cells = vec![0usize; deg[n]];
        for (ci, c) in mesh.cells.iter().enumerate() {
            for &a in c.nodes() {
                node_cells[fill[a]] = ci;
                fill[a] += 1;
            }
        }
        assert!(n < u32::MAX as usize, "matrix too large for 31-bit slots");
        // rows: every node sharing a cell with i (including i itself), formed
        // block by block of nodes into one buffer a block (a vector a node
        // took 0.44 s at 10⁶ nodes, most of it in the allocator)
        let blocks: Vec<(Vec<u32>, Vec<u32>)> = (0..n.div_ceil(PATTERN_BLOCK))
            .into_par_iter()
            .map(|b| {
                let block = b * PATTERN_BLOCK..((b + 1) * PATTERN_BLOCK).min(n);
                let (mut cols, mut lens) = (Vec::new(), Vec::with_capacity(block.len()));
                let mut row = Vec::new();
                for i in block {
                    row.clear();
                    row.extend(
                        node_cells[deg[i]..deg[i + 1]]
                            .iter()
                            .flat_map(|&c| mesh.cells[c].nodes().iter().map(|&a| a as u32)),
                    );
                    row.push(i as u32);
                    row.sort_unstable();
                    row.dedup();
                    lens.push(row.len() as u32);
                    cols.extend_from_slice(&row);
                }
                (cols, lens)
            })
            .collect();
        let mut row_start = Vec::with_capacity(n + 1);
        row_start.push(0);
        for &len in blocks.iter().flat_map(|b| &b.1) {
            row_start.push(row_start.last().unwrap() + len as usize);
        }
        assert!(
            row_start[n] < FIRST as usize,
            "matrix too large for 31-bit slots"
        );
        let mut col = Vec::with_capacity(row_start[n]);
        for (cols, _) in &blocks {
            col.extend_from_slice(cols);
        }
        drop(blocks);
        let slot_stride = mesh
            .cells
            .iter()
            .map(|c| c.nodes().len().pow(2))
            .max()
            .unwrap_or(0);
        let mut slots = vec![u32::MAX; mesh.cells.len() * slot_stride];
        slots
            .par_chunks_mut(slot_stride.max(1))
            .zip(&mesh.cells)
            .for_each(|(s, c)| {
                let nodes = c.nodes();
                let k = nodes.len();
                for a in 0..k {
                    let row = &col[row_start[nodes[a]]..row_start[nodes[a] + 1]];
                    for b in 0..k {
                        let pos = row
                            .binary_search(&(nodes[b] as u32))
                            .expect("pattern holds the cell");
                        s[a * k + b] = (row_start[nodes[a]] + pos) as u32;
                    }
                }
            });
        let colours = colour_cells(&mesh.cells, n);
        // each entry's first writer in the order assemble visits the cells:
        // the colours in turn, and in a colour (whose blocks share no node,
        // so no entry) each block's cells in order
        let mut written = vec![false; col.len()];
        for &(start, end) in colours.iter().flatten() {
            for ci in start as usize..end as usize {
                let k = mesh.cells[ci].nodes().len();
                for s in &mut slots[ci * slot_stride..ci * slot_stride + k * k] {
                    if !std::mem::replace(&mut written[*s as usize], true) {
                        *s |= FIRST;
                    }
                }
            }
        }
        drop(written);
        // in parallel: K's values are 72 MB at 10⁶ nodes, and their first
        // touch (the page faults) is most of the cost
        let zeros = |len: usize| {
            (0..len)
                .into_par_iter()
                .map(|_| AtomicU64::new(0))
                .collect::<Vec<_>>()
        };
        Assembly {
            values: zeros(col.len()),
            rhs: [zeros(n), zeros(n)],
            row_start,
            col,
            slots,
            slot_stride,
            colours,
            quadrature,
            version: 0,
        }
    }

    pub fn nnz(&self) -> usize {
        self.col.len()
    }

    pub fn colour_count(&self) -> usize {
        self.colours.len()
    }

    /// Refills K and f for the current positions `uv` and reference vertices.
    ///
    /// No pass zeroes them first: the first cell to write an entry stores
    /// its contribution (its slot carries `FIRST`) and the later ones add,
    /// the same sums in the same order as adding to zero. The entries of f
    /// at a node have the same first cell as the node's diagonal entry of K,
    /// whose flag they use. (At 10⁶ nodes K's values are 72 MB a pass.)
    pub fn assemble(
        &mut self,
        cells: &[Cell],
        uv: &[[f64; 2]],
        reference: &[[f64; 2]],
        surface: &dyn Surface,
        params: &ElementParams,
    ) -> Result<(), AssemblyError> {
        self.version += 1;
        if !params.driving {
            for r in &self.rhs {
                r.par_iter().for_each(|a| a.store(0, Relaxed));
            }
        }
        let this = &*self;
        let assemble_cell = |ci: usize| -> Result<(), AssemblyError> {
            let cell = &cells[ci];
            let nodes = cell.nodes();
            // written in place, not returned: a returned element (192 bytes in
            // a Result) was copied through the stack twice a cell, in loads
            // that the stores before them could not forward to
            let mut e = Element::default();
            match cell {
                Cell::Quad(q) => match this.quadrature {
                    Quadrature::Gauss2 => {
                        integrate_quad_gauss2(uv, reference, q, surface, params, &mut e)
                    }
                    Quadrature::Gauss3 => integrate(
                        &QUAD_GAUSS3,
                        &gather(uv, q),
                        &gather(reference, q),
                        surface,
                        params,
                        &mut e,
                    ),
                },
                Cell::Tri(_) => integrate(
                    &TRI_RULE,
                    &gather(uv, nodes),
                    &gather(reference, nodes),
                    surface,
                    params,
                    &mut e,
                ),
            }
            .map_err(|e| with_cell(e, ci))?;
            let k = nodes.len();
            let s = &this.slots[ci * this.slot_stride..];
            for a in 0..k {
                for b in 0..k {
                    let slot = s[a * k + b];
                    put(
                        &this.values[(slot & !FIRST) as usize],
                        e.k[a][b],
                        slot & FIRST != 0,
                    );
                }
                if params.driving {
                    let first = s[a * k + a] & FIRST != 0;
                    put(&this.rhs[0][nodes[a]], e.f[0][a], first);
                    put(&this.rhs[1][nodes[a]], e.f[1][a], first);
                }
            }
            Ok(())
        };
        for colour in &this.colours {
            colour.par_iter().try_for_each(|&(start, end)| {
                (start as usize..end as usize).try_for_each(assemble_cell)
            })?;
        }
        Ok(())
    }

    /// Which K this is: it changes with every [`Assembly::assemble`] (also
    /// one that fails), so a value computed from K and kept with the version
    /// it was computed for is current while the two agree.
    pub fn version(&self) -> u64 {
        self.version
    }

    /// 1/k_ii for every node, or None when a diagonal entry is not positive
    /// and finite (then K is not positive definite on any set of free nodes
    /// that holds the node).
    pub fn inverse_diagonal(&self) -> Option<Vec<f64>> {
        (0..self.row_start.len() - 1)
            .into_par_iter()
            .with_min_len(4096)
            .map(|i| {
                let d = self.slot(i, i).map_or(0.0, |s| self.value(s));
                (d.is_finite() && d > 0.0).then(|| 1.0 / d)
            })
            .collect()
    }

    /// Row i of K: its entries' columns and values, in column order.
    #[inline]
    pub fn row(&self, i: usize) -> impl Iterator<Item = (usize, f64)> + '_ {
        let r = self.row_start[i]..self.row_start[i + 1];
        self.col[r.clone()]
            .iter()
            .zip(&self.values[r])
            .map(|(&j, v)| (j as usize, f64::from_bits(v.load(Relaxed))))
    }

    /// K's value at entry `slot`.
    #[inline]
    pub fn value(&self, slot: usize) -> f64 {
        f64::from_bits(self.values[slot].load(Relaxed))
    }

    /// f^i at node `node` (i = 0 for u, 1 for v), without the factor λ².
    #[inline]
    pub fn driving(&self, coord: usize, node: usize) -> f64 {
        f64::from_bits(self.rhs[coord][node].load(Relaxed))
    }

    /// The slot of entry (row, col), if it is in the pattern.
    pub fn slot(&self, row: usize, col: usize) -> Option<usize> {
        let r = &self.col[self.row_start[row]..self.row_start[row + 1]];
        r.binary_search(&(col as u32))
            .ok()
            .map(|p| self.row_start[row] + p)
    }

    /// y = K x over all nodes (for tests and residuals).
    pub fn multiply(&self, x: &[f64]) -> Vec<f64> {
        (0..self.row_start.len() - 1)
            .into_par_iter()
            .map(|i| self.row_dot(i, x))
            .collect()
    }
}

/// K's rows for the Lanczos estimate of ρ(D⁻¹K) that every reduced system's
/// multigrid setup can use (see [`super::linear::amg::lanczos_estimate`]).
impl RowDot for Assembly {
    fn rows(&self) -> usize {
        self.row_start.len() - 1
    }

    #[inline]
    fn row_dot(&self, i: usize, x: &[f64]) -> f64 {
        let r = self.row_start[i]..self.row_start[i + 1];
        self.col[r.clone()]
            .iter()
            .zip(&self.values[r])
            .map(|(&j, v)| f64::from_bits(v.load(Relaxed)) * x[j as usize])
            .sum()
    }
}

fn with_cell(e: AssemblyError, cell: usize) -> AssemblyError {
    match e {
        AssemblyError::Target { source, .. } => AssemblyError::Target { cell, source },
        AssemblyError::Metric { source, .. } => AssemblyError::Metric { cell, source },
    }
}

/// Block colouring (see the module doc): consecutive cells in blocks of
/// `cells / BLOCKS_MIN` (at least one, at most [`BLOCK_CELLS_MAX`]), coloured
/// greedily; where that needs more than [`MAX_BLOCK_COLOURS`] colours, the
/// cells one by one. The block size depends on the mesh alone, never on the
/// thread count.
fn colour_cells(cells: &[Cell], nodes: usize) -> Vec<Vec<(u32, u32)>> {
    assert!(
        cells.len() < u32::MAX as usize,
        "too many cells for 32-bit ranges"
    );
    let block = (cells.len() / BLOCKS_MIN).clamp(1, BLOCK_CELLS_MAX);
    if block > 1
        && let Some(colours) = colour_blocks(cells, nodes, block)
    {
        return colours;
    }
    colour_blocks(cells, nodes, 1).unwrap_or_else(|| unreachable!("cells always colour"))
}

/// Greedy colouring of blocks of `block` consecutive cells: each takes the
/// lowest colour not used by any block that shares one of its nodes. With
/// `block` = 1, cells that would need more than [`MAX_COLOURS`] colours go
/// to a last group of single-cell colours; larger blocks that would need
/// more than [`MAX_BLOCK_COLOURS`] return None (the numbering is not local
/// enough for blocks).
fn colour_blocks(cells: &[Cell], nodes: usize, block: usize) -> Option<Vec<Vec<(u32, u32)>>> {
    let mut used = vec![0u64; nodes];
    let mut colours: Vec<Vec<(u32, u32)>> = vec![];
    let mut overflow = vec![];
    for start in (0..cells.len()).step_by(block) {
        let range = start..(start + block).min(cells.len());
        let touched = || {
            cells[range.clone()]
                .iter()
                .flat_map(|c| c.nodes().iter().copied())
        };
        let mask = touched().fold(0u64, |m, a| m | used[a]);
        let k = (!mask).trailing_zeros() as usize;
        let span = (range.start as u32, range.end as u32);
        if block > 1 && k >= MAX_BLOCK_COLOURS {
            return None;
        }
        if k >= MAX_COLOURS {
            overflow.push(vec![span]);
            continue;
        }
        for a in touched() {
            used[a] |= 1 << k;
        }
        if colours.len() <= k {
            colours.resize(k + 1, vec![]);
        }
        colours[k].push(span);
    }
    colours.extend(overflow);
    Some(colours)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::solver::mesh::Topology;
    use crate::solver::surface::{Builtin, Domain};
    use crate::solver::target_metric::{Seams, reference_positions};

    fn grid(nu: usize, nv: usize, d: Domain, tri: bool) -> Mesh {
        let mut uv = vec![];
        for i in 0..nu {
            for j in 0..nv {
                uv.push([
                    d.u0 + d.width() * i as f64 / (nu - 1) as f64,
                    d.v0 + d.height() * j as f64 / (nv - 1) as f64,
                ]);
            }
        }
        let id = |i: usize, j: usize| i * nv + j;
        let mut cells = vec![];
        for i in 0..nu - 1 {
            for j in 0..nv - 1 {
                let (a, b, c, dd) = (id(i, j), id(i + 1, j), id(i + 1, j + 1), id(i, j + 1));
                if tri {
                    cells.push(Cell::Tri([a, b, dd]));
                    cells.push(Cell::Tri([b, c, dd]));
                } else {
                    cells.push(Cell::Quad([a, b, c, dd]));
                }
            }
        }
        Mesh::new(uv, cells)
    }

    /// The element an integration writes, or its error (on a fresh element
    /// full of NaN, so that every entry it leaves unwritten shows).
    fn element(
        integrate: impl FnOnce(&mut Element) -> Result<(), AssemblyError>,
    ) -> Result<Element, AssemblyError> {
        let mut e = Element {
            k: [[f64::NAN; 4]; 4],
            f: [[f64::NAN; 4]; 2],
        };
        integrate(&mut e).map(|()| e)
    }

    fn params(metric: TargetMetric) -> ElementParams {
        ElementParams {
            metric,
            c: 0.0,
            driving: true,
            quadrature: Quadrature::Gauss2,
        }
    }

    #[test]
    fn quadrature_rules_integrate_polynomials_exactly() {
        assert_eq!(GAUSS2_X, 1.0 / 3f64.sqrt());
        assert_eq!(GAUSS3_X, (3.0f64 / 5.0).sqrt());
        // ∫∫ ξ^a η^b over [−1, 1]²: 4 / ((a + 1)(b + 1)) for even a, b
        let square = |a: i32, b: i32| 4.0 / f64::from((a + 1) * (b + 1));
        let quad = |rule: &[Point<4>], a: i32, b: i32| -> f64 {
            rule.iter()
                .map(|q| {
                    // the point's (ξ, η) from its bilinear shape values
                    let xi = q.phi[1] + q.phi[2] - q.phi[0] - q.phi[3];
                    let eta = q.phi[2] + q.phi[3] - q.phi[0] - q.phi[1];
                    q.w * xi.powi(a) * eta.powi(b)
                })
                .sum()
        };
        for (a, b) in [(0, 0), (2, 0), (0, 2), (2, 2)] {
            assert!((quad(&QUAD_GAUSS2, a, b) - square(a, b)).abs() < 1e-14);
        }
        for (a, b) in [(0, 0), (4, 0), (2, 4), (4, 4)] {
            assert!((quad(&QUAD_GAUSS3, a, b) - square(a, b)).abs() < 1e-14);
        }
        // the triangle rule: area 1/2, ∫ ξ² = ∫ ξη · 2 = 1/12 on the unit triangle
        let tri = |f: &dyn Fn(f64, f64) -> f64| -> f64 {
            TRI_RULE.iter().map(|q| q.w * f(q.phi[1], q.phi[2])).sum()
        };
        assert!((tri(&|_, _| 1.0) - 0.5).abs() < 1e-15);
        assert!((tri(&|x, _| x * x) - 1.0 / 12.0).abs() < 1e-15);
        assert!((tri(&|x, y| 2.0 * x * y) - 1.0 / 12.0).abs() < 1e-15);
        // shape gradients sum to zero (a constant field has no gradient)
        for q in QUAD_GAUSS2.iter().chain(&QUAD_GAUSS3) {
            assert!((q.phi.iter().sum::<f64>() - 1.0).abs() < 1e-15);
            assert!(q.dphi.iter().map(|d| d[0]).sum::<f64>().abs() < 1e-15);
        }
    }

    /// The quad kernel is [`integrate`] to the bit: on distorted quads of
    /// several surfaces, with and without the driving term, and it hands a
    /// degenerate reference element (and the quadratic metric) to it.
    #[test]
    fn quad_kernel_is_the_general_integral_to_the_bit() {
        let bits = |e: &Element| -> Vec<u64> {
            e.k.iter()
                .chain(&e.f)
                .flatten()
                .map(|x| x.to_bits())
                .collect()
        };
        for surface in [Builtin::Corkscrew, Builtin::Table, Builtin::Torus] {
            let d = surface.domain();
            for seed in 0..50u32 {
                let t = seed as f64;
                let at = |a: f64, b: f64| {
                    [
                        d.u0 + d.width() * (0.3 + 0.2 * a),
                        d.v0 + d.height() * (0.3 + 0.2 * b),
                    ]
                };
                let wobble = |k: f64| 0.3 * (t * 1.7 + k).sin();
                let cur = [
                    at(0.0 + wobble(1.0), 0.0 + wobble(2.0)),
                    at(1.0 + wobble(3.0), 0.0 + wobble(4.0)),
                    at(1.0 + wobble(5.0), 1.0 + wobble(6.0)),
                    at(0.0 + wobble(7.0), 1.0 + wobble(8.0)),
                ];
                let mut reference = cur;
                reference[2][0] += 0.01 * wobble(9.0);
                if seed % 10 == 9 {
                    // degenerate: all four reference vertices on one line
                    reference = [cur[0], cur[0], cur[0], cur[0]];
                }
                for driving in [false, true] {
                    for metric in [TargetMetric::Coarse, TargetMetric::CoarseQuadratic] {
                        let p = ElementParams {
                            metric,
                            c: -0.001,
                            driving,
                            quadrature: Quadrature::Gauss2,
                        };
                        let general =
                            element(|e| integrate(&QUAD_GAUSS2, &cur, &reference, &surface, &p, e));
                        // the cell's nodes in a longer node list, not in order
                        let (uv, refs) = (
                            [[9.0; 2], cur[2], cur[0], cur[3], cur[1]],
                            [
                                [9.0; 2],
                                reference[2],
                                reference[0],
                                reference[3],
                                reference[1],
                            ],
                        );
                        let kernel = element(|e| {
                            integrate_quad_gauss2(&uv, &refs, &[2, 4, 1, 3], &surface, &p, e)
                        });
                        match (general, kernel) {
                            (Ok(a), Ok(b)) => assert_eq!(bits(&a), bits(&b), "{surface:?} {seed}"),
                            (a, b) => assert_eq!(a, b, "{surface:?} {seed}"),
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn unit_square_quad_stiffness_is_the_laplacian() {
        // the classic bilinear Laplacian element on a square: diagonal 2/3,
        // edge neighbours −1/6, opposite corner −1/3
        let sq = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]];
        let e = element(|e| {
            integrate(
                &QUAD_GAUSS2,
                &sq,
                &sq,
                &Builtin::Plane,
                &params(TargetMetric::Euclidean),
                e,
            )
        })
        .unwrap();
        let close = |a: f64, b: f64| assert!((a - b).abs() < 1e-14, "{a} vs {b}");
        close(e.k[0][0], 2.0 / 3.0);
        close(e.k[0][1], -1.0 / 6.0);
        close(e.k[0][2], -1.0 / 3.0);
        close(e.k[0][3], -1.0 / 6.0);
        for m in 0..4 {
            close(e.k[m].iter().sum::<f64>(), 0.0);
        }
    }

    #[test]
    fn triangle_stiffness_is_cotangent_laplacian() {
        // right triangle (0,0), (1,0), (0,1): K = ½ [[2,−1,−1],[−1,1,0],[−1,0,1]]
        let t = [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]];
        let e = element(|e| {
            integrate(
                &TRI_RULE,
                &t,
                &t,
                &Builtin::Plane,
                &params(TargetMetric::Euclidean),
                e,
            )
        })
        .unwrap();
        let want = [[1.0, -0.5, -0.5], [-0.5, 0.5, 0.0], [-0.5, 0.0, 0.5]];
        for m in 0..3 {
            for n in 0..3 {
                assert!((e.k[m][n] - want[m][n]).abs() < 1e-14);
            }
        }
    }

    /// With the euclidean target the current mesh is harmonic: K u = 0 at interior nodes.
    #[test]
    fn euclidean_target_is_a_fixed_point() {
        for tri in [false, true] {
            let d = Builtin::Corkscrew.domain();
            let mut mesh = grid(9, 7, d, tri);
            // distort the interior smoothly
            for p in mesh.uv.iter_mut() {
                let (s, t) = ((p[0] - d.u0) / d.width(), (p[1] - d.v0) / d.height());
                p[0] += 0.2 * (std::f64::consts::PI * s).sin() * (std::f64::consts::PI * t).sin();
            }
            let topo = Topology::build(&mesh).unwrap();
            let mut asm = Assembly::new(&mesh, Quadrature::Gauss2);
            asm.assemble(
                &mesh.cells,
                &mesh.uv,
                &mesh.uv,
                &Builtin::Corkscrew,
                &params(TargetMetric::Euclidean),
            )
            .unwrap();
            for c in 0..2 {
                let x: Vec<f64> = mesh.uv.iter().map(|p| p[c]).collect();
                let r = asm.multiply(&x);
                for i in 0..mesh.uv.len() {
                    if !topo.on_boundary[i] {
                        assert!(r[i].abs() < 1e-12, "tri={tri} node {i} coord {c}: {}", r[i]);
                    }
                }
            }
        }
    }

    /// f = ∫ φ F √g: on the corkscrew (F = sin v, G = −sin 2v) with the
    /// euclidean target on a uniform grid of the unit square, Σ_m f_m is the
    /// integral of F over the square (the shape functions sum to one).
    #[test]
    fn driving_term_integrates_beltrami_differential() {
        let d = Domain::new(0.0, 1.0, 0.0, 1.0);
        let mesh = grid(11, 11, d, false);
        let p = ElementParams {
            quadrature: Quadrature::Gauss3,
            ..params(TargetMetric::Euclidean)
        };
        let mut asm3 = Assembly::new(&mesh, Quadrature::Gauss3);
        asm3.assemble(&mesh.cells, &mesh.uv, &mesh.uv, &Builtin::Corkscrew, &p)
            .unwrap();
        // ∫_0^1 ∫_0^1 sin v du dv = 1 − cos 1 ; ∫∫ −sin 2v = (cos 2 − 1)/2
        let total_f: f64 = (0..mesh.uv.len()).map(|i| asm3.driving(0, i)).sum();
        let total_g: f64 = (0..mesh.uv.len()).map(|i| asm3.driving(1, i)).sum();
        assert!((total_f - (1.0 - 1f64.cos())).abs() < 1e-9, "{total_f}");
        assert!(
            (total_g - (2f64.cos() - 1.0) / 2.0).abs() < 1e-9,
            "{total_g}"
        );
    }

    /// A refill (no pass zeroes K or f: each entry's first cell stores) is
    /// a fresh assembly to the bit, on quads and on triangles, with an
    /// unused node, with and without the driving term; and in an
    /// assembly over the refilled values, the first cells do store.
    #[test]
    fn refills_are_fresh_assemblies_to_the_bit() {
        let d = Builtin::Table.domain();
        for tri in [false, true] {
            let mut mesh = grid(12, 9, d, tri);
            // a node no cell uses: its diagonal entry is never written
            mesh.uv.push([0.5, 0.5]);
            let moved: Vec<[f64; 2]> = mesh
                .uv
                .iter()
                .enumerate()
                .map(|(k, p)| {
                    let inside = p[0] > 0.0 && p[0] < 1.0 && p[1] > 0.0 && p[1] < 1.0;
                    let w = if inside { 0.01 } else { 0.0 };
                    [
                        p[0] + w * ((k % 5) as f64 - 2.0) / 2.0,
                        p[1] + w * ((k % 3) as f64 - 1.0),
                    ]
                })
                .collect();
            for driving in [true, false] {
                let p = ElementParams {
                    driving,
                    ..params(TargetMetric::Coarse)
                };
                let bits = |asm: &Assembly| {
                    let k: Vec<u64> = (0..asm.nnz()).map(|s| asm.value(s).to_bits()).collect();
                    let f: Vec<[u64; 2]> = (0..mesh.uv.len())
                        .map(|i| [asm.driving(0, i).to_bits(), asm.driving(1, i).to_bits()])
                        .collect();
                    (k, f)
                };
                let mut fresh = Assembly::new(&mesh, Quadrature::Gauss2);
                fresh
                    .assemble(&mesh.cells, &moved, &mesh.uv, &Builtin::Table, &p)
                    .unwrap();
                let mut refilled = Assembly::new(&mesh, Quadrature::Gauss2);
                let driven = ElementParams { driving: true, ..p };
                for (uv, q) in [(&mesh.uv, &driven), (&moved, &p)] {
                    refilled
                        .assemble(&mesh.cells, uv, &mesh.uv, &Builtin::Table, q)
                        .unwrap();
                }
                assert_eq!(
                    bits(&refilled),
                    bits(&fresh),
                    "tri {tri}, driving {driving}"
                );
                let (k, f) = bits(&fresh);
                assert!(k.iter().any(|&v| f64::from_bits(v) != 0.0));
                assert_eq!(
                    driving,
                    f.iter().flatten().any(|&v| f64::from_bits(v) != 0.0)
                );
            }
        }
    }

    #[test]
    fn result_does_not_depend_on_thread_count() {
        let d = Builtin::Table.domain();
        let mut mesh = grid(30, 30, d, false);
        for (k, p) in mesh.uv.iter_mut().enumerate() {
            if p[0] > 0.0 && p[0] < 1.0 && p[1] > 0.0 && p[1] < 1.0 {
                p[0] += 0.004 * ((k * 7919 % 13) as f64 - 6.0) / 6.0;
                p[1] += 0.004 * ((k * 104729 % 11) as f64 - 5.0) / 5.0;
            }
        }
        let topo = Topology::build(&mesh).unwrap();
        let mut reference = vec![];
        reference_positions(
            TargetMetric::Coarse,
            &mesh.uv,
            &topo,
            &Seams::none(mesh.uv.len()),
            &mut reference,
        );
        let p = ElementParams {
            c: -0.001,
            ..params(TargetMetric::CoarseQuadratic)
        };
        let run = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            pool.install(|| {
                let mut asm = Assembly::new(&mesh, Quadrature::Gauss2);
                asm.assemble(&mesh.cells, &mesh.uv, &reference, &Builtin::Table, &p)
                    .unwrap();
                let k: Vec<u64> = (0..asm.nnz()).map(|s| asm.value(s).to_bits()).collect();
                let f: Vec<u64> = (0..mesh.uv.len())
                    .map(|i| asm.driving(1, i).to_bits())
                    .collect();
                (k, f)
            })
        };
        assert_eq!(run(1), run(4));
    }

    /// Every cell is in exactly one block of one colour, and no two blocks
    /// of a colour share a node (cells of one block may).
    fn check_colouring(mesh: &Mesh, colours: &[Vec<(u32, u32)>]) {
        let mut seen = vec![false; mesh.cells.len()];
        for c in colours {
            let mut owner = vec![usize::MAX; mesh.uv.len()];
            for (k, &(start, end)) in c.iter().enumerate() {
                for ci in start as usize..end as usize {
                    assert!(!seen[ci]);
                    seen[ci] = true;
                    for &a in mesh.cells[ci].nodes() {
                        assert!(
                            owner[a] == usize::MAX || owner[a] == k,
                            "colour shares node {a}"
                        );
                        owner[a] = k;
                    }
                }
            }
        }
        assert!(seen.iter().all(|&s| s));
    }

    #[test]
    fn colouring_separates_cells_sharing_nodes() {
        let d = Domain::new(0.0, 1.0, 0.0, 1.0);
        // few cells: one cell a block
        let small = grid(8, 6, d, true);
        let colours = colour_cells(&small.cells, small.uv.len());
        check_colouring(&small, &colours);
        assert!(colours.iter().flatten().all(|&(a, b)| b == a + 1));
        // a grid numbered row by row: blocks of consecutive cells, few colours
        let quads = grid(80, 60, d, false);
        let colours = colour_cells(&quads.cells, quads.uv.len());
        check_colouring(&quads, &colours);
        let block = quads.cells.len() / BLOCKS_MIN;
        assert!(block > 1);
        assert!(
            colours
                .iter()
                .flatten()
                .all(|&(a, b)| b - a <= block as u32)
        );
        assert!(colours.len() <= 4, "{} colours", colours.len());
        // the same cells numbered at random: blocks of scattered cells
        let n = quads.cells.len();
        let mut order: Vec<usize> = (0..n).collect();
        order.sort_by_key(|&k| (k as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15) >> 40);
        let mut scattered = quads.clone();
        scattered.cells = order.iter().map(|&k| quads.cells[k]).collect();
        check_colouring(&scattered, &colours_of(&scattered));
        // a fan of triangles around one node: every block shares it, so
        // blocks would need a colour each; cells go one by one (and past
        // MAX_COLOURS, each cell is its own colour)
        let m = 600;
        let mut uv = vec![[0.5, 0.5]];
        uv.extend((0..m).map(|k| {
            let t = std::f64::consts::TAU * k as f64 / m as f64;
            [0.5 + 0.4 * t.cos(), 0.5 + 0.4 * t.sin()]
        }));
        let cells = (0..m)
            .map(|k| Cell::Tri([0, 1 + k, 1 + (k + 1) % m]))
            .collect();
        let fan = Mesh::new(uv, cells);
        let colours = colours_of(&fan);
        check_colouring(&fan, &colours);
        assert!(colours.iter().flatten().all(|&(a, b)| b == a + 1));
        assert_eq!(colours.len(), m);
    }

    fn colours_of(mesh: &Mesh) -> Vec<Vec<(u32, u32)>> {
        colour_cells(&mesh.cells, mesh.uv.len())
    }
}
