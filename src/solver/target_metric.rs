//! Target metrics g on each element's master coordinates (ξ, η) (paper Eqs. 16–18, 21–24).
//!
//! g = Jᵀ M J, where J = ∂(u, v)/∂(ξ, η) is the Jacobian of a *reference
//! element* at the quadrature point and M is the identity, or, for the
//! quadratic variants, I + h_quad with h_quad = c [f_u², f_u f_v; f_u f_v, f_v²]
//! (the paper uses c = −0.001 on the table surface).
//!
//! - `euclidean`: the reference element is the element itself (its current
//!   vertices): alone it produces no motion, the current mesh is a fixed point.
//! - `coarse` (the default): each vertex is replaced by the unweighted mean of
//!   its edge-connected neighbours; nodes on the mesh boundary keep their own
//!   position. This is what smooths the mesh.
//!
//! In 2-D the diffusion tensor √g g^{-1} is invariant under scaling of g, so K
//! depends only on the reference element's shape, and the driving term scales
//! with its area √g.

use serde::{Deserialize, Serialize};

use super::mesh::{Mesh, Topology};
use super::surface::Domain;

/// The reference element a target metric is built from.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TargetMetric {
    Euclidean,
    EuclideanQuadratic,
    #[default]
    Coarse,
    CoarseQuadratic,
}

impl TargetMetric {
    pub const ALL: [TargetMetric; 4] = [
        TargetMetric::Euclidean,
        TargetMetric::EuclideanQuadratic,
        TargetMetric::Coarse,
        TargetMetric::CoarseQuadratic,
    ];

    /// The reference vertices are coarse-grained.
    pub fn is_coarse(self) -> bool {
        matches!(self, TargetMetric::Coarse | TargetMetric::CoarseQuadratic)
    }

    /// The quadratic term c ∇f∇fᵀ is added.
    pub fn is_quadratic(self) -> bool {
        matches!(
            self,
            TargetMetric::EuclideanQuadratic | TargetMetric::CoarseQuadratic
        )
    }

    pub fn name(self) -> &'static str {
        match self {
            TargetMetric::Euclidean => "euclidean",
            TargetMetric::EuclideanQuadratic => "euclidean_quadratic",
            TargetMetric::Coarse => "coarse",
            TargetMetric::CoarseQuadratic => "coarse_quadratic",
        }
    }

    /// Parses `coarse`, `coarse-quadratic`, `coarse_quadratic`, … .
    pub fn from_name(s: &str) -> Option<TargetMetric> {
        let s = s.replace('-', "_");
        TargetMetric::ALL.into_iter().find(|m| m.name() == s)
    }
}

/// The nodes that are one point of the surface across periodic seams
/// (u = u0 ~ u1, v = v0 ~ v1): a seam class. On the surface such a point is
/// an interior point, whose neighbours lie on every side of the seams; a
/// class that also lies on an edge of the domain that is not periodic (a
/// corner of a cylinder's band) is a boundary point of the surface.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Seams {
    /// `class[i]`: the index in `classes` of node i's seam class, or
    /// [`Seams::NONE`] for a node that is on no seam.
    class: Vec<usize>,
    /// The members of each class, in node order (two, or four at a corner
    /// where two seams meet).
    classes: Vec<Vec<usize>>,
    /// Whether each class is an interior point of the surface.
    interior: Vec<bool>,
    /// The periods in u and v (0 where the surface is not periodic).
    period: [f64; 2],
}

impl Seams {
    const NONE: usize = usize::MAX;

    /// No seams (a surface without periodic directions).
    pub fn none(n: usize) -> Seams {
        Seams {
            class: vec![Seams::NONE; n],
            classes: Vec::new(),
            interior: Vec::new(),
            period: [0.0; 2],
        }
    }

    /// The seam classes of a mesh on a surface periodic in the directions
    /// `periodic`: boundary nodes on opposite periodic edges of the domain
    /// whose other coordinate agrees within the domain's tolerance are one
    /// point of the surface.
    pub fn new(mesh: &Mesh, topology: &Topology, domain: &Domain, periodic: [bool; 2]) -> Seams {
        let n = mesh.uv.len();
        let mut seams = Seams::none(n);
        if !periodic[0] && !periodic[1] {
            return seams;
        }
        seams.period = [
            if periodic[0] { domain.width() } else { 0.0 },
            if periodic[1] { domain.height() } else { 0.0 },
        ];
        let edges = topology.domain_edges(mesh, domain);
        // union-find over the pairs across each seam
        let mut parent: Vec<usize> = (0..n).collect();
        fn root(parent: &mut [usize], mut i: usize) -> usize {
            while parent[i] != i {
                parent[i] = parent[parent[i]];
                i = parent[i];
            }
            i
        }
        let tol = domain.tolerance();
        for (dir, &is_periodic) in periodic.iter().enumerate() {
            if !is_periodic {
                continue;
            }
            let along = 1 - dir;
            let side = |max: bool| -> Vec<usize> {
                let mut v: Vec<usize> = (0..n)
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
                v.sort_by(|&a, &b| mesh.uv[a][along].total_cmp(&mesh.uv[b][along]));
                v
            };
            let (lo, hi) = (side(false), side(true));
            let (mut a, mut b) = (0, 0);
            while a < lo.len() && b < hi.len() {
                let (x, y) = (mesh.uv[lo[a]][along], mesh.uv[hi[b]][along]);
                if (x - y).abs() <= tol {
                    let (ra, rb) = (root(&mut parent, lo[a]), root(&mut parent, hi[b]));
                    parent[ra.max(rb)] = ra.min(rb);
                    a += 1;
                    b += 1;
                } else if x < y {
                    a += 1;
                } else {
                    b += 1;
                }
            }
        }
        for i in 0..n {
            let r = root(&mut parent, i);
            if r != i {
                if seams.class[r] == Seams::NONE {
                    seams.class[r] = seams.classes.len();
                    seams.classes.push(vec![r]);
                    seams.interior.push(true);
                }
                let c = seams.class[r];
                seams.class[i] = c;
                seams.classes[c].push(i);
            }
        }
        for (c, members) in seams.classes.iter_mut().enumerate() {
            members.sort_unstable();
            // on an edge of the domain that is not periodic: a boundary point
            seams.interior[c] = members.iter().all(|&m| {
                let e = edges[m];
                (!e.on_u_edge() || periodic[0]) && (!e.on_v_edge() || periodic[1])
            });
        }
        seams
    }

    /// The other nodes of node i's seam class (empty for a node on no seam).
    fn class_of(&self, i: usize) -> Option<&[usize]> {
        let c = self.class[i];
        (c != Seams::NONE).then(|| self.classes[c].as_slice())
    }

    /// Node i is on a seam and is an interior point of the surface.
    fn interior(&self, i: usize) -> bool {
        let c = self.class[i];
        c != Seams::NONE && self.interior[c]
    }

    /// What brings node m's side of the seams to node i's: whole periods in
    /// each periodic direction.
    fn shift(&self, uv: &[[f64; 2]], i: usize, m: usize) -> [f64; 2] {
        std::array::from_fn(|d| {
            let p = self.period[d];
            if p > 0.0 {
                ((uv[i][d] - uv[m][d]) / p).round() * p
            } else {
                0.0
            }
        })
    }

    /// The representative of node j's point of the surface (its class's
    /// first member, or j itself).
    fn point_of(&self, j: usize) -> usize {
        self.class_of(j).map_or(j, |m| m[0])
    }
}

/// The reference-element vertex positions for every node (the coarse-grained
/// target metric of Section 3: each reference vertex is the unweighted mean of
/// the node's edge-connected neighbours).
///
/// `euclidean`: the current positions. `coarse`: the unweighted mean of the
/// edge-connected neighbours; nodes on the boundary of the surface (and nodes
/// of no cell) keep their own positions. A node on a periodic seam that is
/// an interior point of the surface ([`Seams`]) averages the neighbours of
/// every node of its seam class, each brought to its own side of the seam
/// (shifted by the period) and each point of the surface counted once, so
/// that every node of the class sees the same neighbourhood.
pub fn reference_positions(
    metric: TargetMetric,
    uv: &[[f64; 2]],
    topology: &Topology,
    seams: &Seams,
    out: &mut Vec<[f64; 2]>,
) {
    use rayon::prelude::*;
    out.clear();
    if !metric.is_coarse() {
        out.extend_from_slice(uv);
        return;
    }
    out.par_extend((0..uv.len()).into_par_iter().map(|i| {
        let nb = topology.neighbours_of(i);
        if nb.is_empty() || (topology.on_boundary[i] && !seams.interior(i)) {
            return uv[i];
        }
        let Some(class) = seams.class_of(i).filter(|_| seams.interior(i)) else {
            let mut s = [0.0, 0.0];
            for &j in nb {
                s[0] += uv[j][0];
                s[1] += uv[j][1];
            }
            let k = nb.len() as f64;
            return [s[0] / k, s[1] / k];
        };
        seam_mean(i, class, uv, topology, seams)
    }));
}

/// The mean of the neighbours of node i's seam class, seen from node i. An
/// edge along a seam is an edge of two nodes of the class (one on each
/// side): it counts once. Two edges from the class to the same point in
/// different periods (a mesh one cell around) count twice, as on the
/// surface.
fn seam_mean(
    i: usize,
    class: &[usize],
    uv: &[[f64; 2]],
    topology: &Topology,
    seams: &Seams,
) -> [f64; 2] {
    let mut seen: Vec<(usize, [f64; 2])> = Vec::with_capacity(16);
    let me = seams.point_of(i);
    // copies of a point in different periods are a period apart
    let half = 0.5
        * seams
            .period
            .iter()
            .copied()
            .filter(|&p| p > 0.0)
            .fold(f64::INFINITY, f64::min);
    let mut s = [0.0, 0.0];
    // node i's own neighbours first, then those of its twins
    for m in std::iter::once(i).chain(class.iter().copied().filter(|&m| m != i)) {
        let shift = seams.shift(uv, i, m);
        for &j in topology.neighbours_of(m) {
            let p = seams.point_of(j);
            let x = [uv[j][0] + shift[0], uv[j][1] + shift[1]];
            let again = |&(q, y): &(usize, [f64; 2])| {
                q == p && (y[0] - x[0]).abs() < half && (y[1] - x[1]).abs() < half
            };
            if p == me || seen.iter().any(again) {
                continue;
            }
            seen.push((p, x));
            s[0] += x[0];
            s[1] += x[1];
        }
    }
    let k = seen.len() as f64;
    [s[0] / k, s[1] / k]
}

/// A reference element is degenerate at a point where √g ≤ this × tr g
/// (its area element against the squares of its sides): [`diffusion`]'s
/// rule, and the assembly's quad kernel's.
pub const DEGENERATE_AREA: f64 = 1e-12;

/// The diffusion tensor of the grid equations at one quadrature point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Diffusion {
    /// √g g^{αβ}, symmetric: [a11, a12, a22].
    pub tensor: [f64; 3],
    /// √g, the reference element's area element.
    pub sqrt_g: f64,
}

/// Why a target metric could not be formed at a point.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
pub enum TargetError {
    #[error("the reference element is degenerate (det J = {det_j})")]
    Degenerate { det_j: f64 },
    #[error(
        "the quadratic target metric is not positive definite: 1 + c |∇f|² = {value} (reduce |c|)"
    )]
    NotPositiveDefinite { value: f64 },
}

/// g = Jᵀ M J with M = I + c ∇f∇fᵀ (or I), and from it √g g^{-1} (Eqs. 21–24).
///
/// `jac` is J with `jac[i][α] = ∂u^i/∂ξ^α`; `quadratic` is (c, ∇f).
/// det M = 1 + c |∇f|² must be positive. √g = |det J| √det M, and
/// √g g^{-1} = adj(g)/√g.
#[inline]
pub fn diffusion(
    jac: [[f64; 2]; 2],
    quadratic: Option<(f64, [f64; 2])>,
) -> Result<Diffusion, TargetError> {
    let det_j = jac[0][0] * jac[1][1] - jac[0][1] * jac[1][0];
    // M = I + c ∇f ∇fᵀ
    let (m11, m12, m22, det_m) = match quadratic {
        None => (1.0, 0.0, 1.0, 1.0),
        Some((c, [fu, fv])) => {
            let det_m = 1.0 + c * (fu * fu + fv * fv);
            if det_m.is_nan() || det_m <= 0.0 {
                return Err(TargetError::NotPositiveDefinite { value: det_m });
            }
            (1.0 + c * fu * fu, c * fu * fv, 1.0 + c * fv * fv, det_m)
        }
    };
    // g_αβ = Σ_ij J_iα M_ij J_jβ
    let col = |a: usize| [jac[0][a], jac[1][a]];
    let mdot = |p: [f64; 2], q: [f64; 2]| {
        p[0] * (m11 * q[0] + m12 * q[1]) + p[1] * (m12 * q[0] + m22 * q[1])
    };
    let (c0, c1) = (col(0), col(1));
    // with M = I the products with its ones and zeros are left out: g = JᵀJ
    let (g11, g12, g22) = match quadratic {
        None => {
            let dot = |p: [f64; 2], q: [f64; 2]| p[0] * q[0] + p[1] * q[1];
            (dot(c0, c0), dot(c0, c1), dot(c1, c1))
        }
        Some(_) => (mdot(c0, c0), mdot(c0, c1), mdot(c1, c1)),
    };
    let sqrt_g = det_j.abs() * det_m.sqrt();
    let scale = g11 + g22;
    if !sqrt_g.is_finite() || sqrt_g <= DEGENERATE_AREA * scale {
        return Err(TargetError::Degenerate { det_j });
    }
    // √g g^{αβ} = adj(g) / √g, since det g = (√g)²: one division, not three
    let inv = 1.0 / sqrt_g;
    Ok(Diffusion {
        tensor: [g22 * inv, -g12 * inv, g11 * inv],
        sqrt_g,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::solver::mesh::{Cell, Mesh};

    #[test]
    fn identity_jacobian_gives_identity_tensor() {
        let d = diffusion([[1.0, 0.0], [0.0, 1.0]], None).unwrap();
        assert_eq!(d.tensor, [1.0, 0.0, 1.0]);
        assert_eq!(d.sqrt_g, 1.0);
    }

    #[test]
    fn tensor_is_scale_invariant_and_sqrt_g_scales_with_area() {
        let j = [[0.7, 0.2], [-0.1, 0.4]];
        let a = diffusion(j, None).unwrap();
        let s = 3.0;
        let b = diffusion(
            [[s * j[0][0], s * j[0][1]], [s * j[1][0], s * j[1][1]]],
            None,
        )
        .unwrap();
        for k in 0..3 {
            assert!((a.tensor[k] - b.tensor[k]).abs() < 1e-14);
        }
        assert!((b.sqrt_g - s * s * a.sqrt_g).abs() < 1e-14);
    }

    #[test]
    fn tensor_is_inverse_metric_times_area() {
        // J = diag(2, 1/2): g = diag(4, 1/4), √g = 1, √g g^{-1} = diag(1/4, 4)
        let d = diffusion([[2.0, 0.0], [0.0, 0.5]], None).unwrap();
        assert_eq!(d.tensor, [0.25, 0.0, 4.0]);
        // quadratic with ∇f = (1, 0), c = 3: M = diag(4, 1), J = I → g = M
        let d = diffusion([[1.0, 0.0], [0.0, 1.0]], Some((3.0, [1.0, 0.0]))).unwrap();
        assert!((d.sqrt_g - 2.0).abs() < 1e-15);
        assert!((d.tensor[0] - 0.5).abs() < 1e-15 && (d.tensor[2] - 2.0).abs() < 1e-15);
    }

    #[test]
    fn bad_metrics_fail_loudly() {
        assert!(matches!(
            diffusion([[1.0, 2.0], [2.0, 4.0]], None),
            Err(TargetError::Degenerate { .. })
        ));
        assert!(matches!(
            diffusion([[1.0, 0.0], [0.0, 1.0]], Some((-0.01, [20.0, 0.0]))),
            Err(TargetError::NotPositiveDefinite { .. })
        ));
    }

    #[test]
    fn coarse_positions_average_neighbours_and_keep_boundary() {
        // 3 × 3 nodes, centre node displaced
        let mut uv = vec![];
        for i in 0..3 {
            for j in 0..3 {
                uv.push([i as f64, j as f64]);
            }
        }
        uv[4] = [1.3, 0.8];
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
        let mesh = Mesh::new(uv.clone(), cells);
        let topo = Topology::build(&mesh).unwrap();
        let mut out = vec![];
        reference_positions(TargetMetric::Coarse, &uv, &topo, &Seams::none(9), &mut out);
        assert_eq!(out[4], [1.0, 1.0]);
        assert_eq!(out[0], uv[0]);
        reference_positions(
            TargetMetric::Euclidean,
            &uv,
            &topo,
            &Seams::none(9),
            &mut out,
        );
        assert_eq!(out, uv);
    }

    /// A grid of `n × n` quads over [0, n]², its nodes numbered i * (n + 1) + j.
    fn square_grid(n: usize) -> Mesh {
        let m = n + 1;
        let uv = (0..m * m)
            .map(|k| [(k / m) as f64, (k % m) as f64])
            .collect();
        let mut cells = vec![];
        for i in 0..n {
            for j in 0..n {
                let id = |i: usize, j: usize| i * m + j;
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

    /// A node on a periodic seam averages its neighbours on both sides; the
    /// same node without the seam is a boundary node and keeps its place.
    #[test]
    fn seam_nodes_average_across_the_seam() {
        // 3 × 3 nodes on [0, 2]², periodic in u with period 2: column i = 2
        // is column i = 0 again.
        let id = |i: usize, j: usize| i * 3 + j;
        let mut mesh = square_grid(2);
        mesh.uv[id(1, 1)] = [1.0, 1.2];
        let uv = mesh.uv.clone();
        let topo = Topology::build(&mesh).unwrap();
        let domain = Domain::new(0.0, 2.0, 0.0, 2.0);
        let seams = Seams::new(&mesh, &topo, &domain, [true, false]);
        let mut out = vec![];
        reference_positions(TargetMetric::Coarse, &uv, &topo, &seams, &mut out);
        // node (0, 1): (0, 0), (0, 2), (1, 1.2) on its side; (1, 1.2) − (2, 0) across.
        let r = out[id(0, 1)];
        assert!(r[0].abs() < 1e-15 && (r[1] - 1.1).abs() < 1e-15, "{r:?}");
        // its partner sees the same neighbours from the other side
        let r = out[id(2, 1)];
        assert!(
            (r[0] - 2.0).abs() < 1e-15 && (r[1] - 1.1).abs() < 1e-15,
            "{r:?}"
        );
        // the corners lie on the edges v = 0 and v = 2, which are not
        // periodic: boundary points of the surface, kept
        for corner in [id(0, 0), id(2, 0), id(0, 2), id(2, 2)] {
            assert_eq!(out[corner], uv[corner]);
        }
        reference_positions(TargetMetric::Coarse, &uv, &topo, &Seams::none(9), &mut out);
        assert_eq!(out[id(0, 1)], uv[id(0, 1)]);
    }

    /// On a uniform grid every node is the mean of its neighbours, so the
    /// coarse-grained positions are the nodes themselves, across the seams
    /// too: periodic in u (a cylinder's band, whose corners lie on the
    /// edges that are not periodic), and in both directions (a torus, whose
    /// four corners are one point).
    #[test]
    fn a_uniform_grid_is_its_own_coarse_grid_across_seams() {
        let mesh = square_grid(6);
        let topo = Topology::build(&mesh).unwrap();
        let domain = Domain::new(0.0, 6.0, 0.0, 6.0);
        for periodic in [[true, false], [false, true], [true, true]] {
            let seams = Seams::new(&mesh, &topo, &domain, periodic);
            let mut out = vec![];
            reference_positions(TargetMetric::Coarse, &mesh.uv, &topo, &seams, &mut out);
            for (k, (r, p)) in out.iter().zip(&mesh.uv).enumerate() {
                assert!(
                    (r[0] - p[0]).abs() < 1e-14 && (r[1] - p[1]).abs() < 1e-14,
                    "periodic {periodic:?}, node {k}: {r:?} for {p:?}"
                );
            }
        }
        // the torus's corner class holds the four corners
        let seams = Seams::new(&mesh, &topo, &domain, [true, true]);
        assert_eq!(seams.class_of(0).map(<[usize]>::len), Some(4));
        assert!(seams.interior(0));
        let band = Seams::new(&mesh, &topo, &domain, [true, false]);
        assert!(!band.interior(0) && band.interior(1));
    }
}
