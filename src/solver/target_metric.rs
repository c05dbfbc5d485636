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

use super::mesh::Topology;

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

/// The pairs of nodes that are one point of the surface across a periodic
/// seam (u = u0 ~ u1, or v = v0 ~ v1): on the surface such a node is an
/// interior node, whose neighbours lie on both sides of the seam.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Seams {
    /// `partner[i]`: the node across the seam (i itself when there is none).
    partner: Vec<usize>,
    /// What to add to the partner side's (u, v) to bring it to node i's side
    /// (± the period in the seam's direction).
    shift: Vec<[f64; 2]>,
}

impl Seams {
    /// No seams (a surface without periodic directions, or fixed boundaries).
    pub fn none(n: usize) -> Seams {
        Seams {
            partner: (0..n).collect(),
            shift: vec![[0.0; 2]; n],
        }
    }

    /// The pairs of the boundary constraints' shared unknowns: `twin[c][i] = t`
    /// (t ≠ i) ties coordinate c of i to t's across a seam in the other
    /// direction 1 − c.
    pub fn from_twins(twin: &[Vec<usize>; 2], uv: &[[f64; 2]]) -> Seams {
        let mut seams = Seams::none(uv.len());
        for (tied, twins) in twin.iter().enumerate() {
            let dir = 1 - tied;
            for (i, &t) in twins.iter().enumerate() {
                if t != i {
                    seams.partner[i] = t;
                    seams.partner[t] = i;
                    seams.shift[i][dir] = uv[i][dir] - uv[t][dir];
                    seams.shift[t][dir] = uv[t][dir] - uv[i][dir];
                }
            }
        }
        seams
    }

    fn partner(&self, i: usize) -> Option<usize> {
        let t = self.partner[i];
        (t != i).then_some(t)
    }
}

/// The reference-element vertex positions for every node (the coarse-grained
/// target metric of Section 3: each reference vertex is the unweighted mean of
/// the node's edge-connected neighbours).
///
/// `euclidean`: the current positions. `coarse`: the unweighted mean of the
/// edge-connected neighbours; nodes on the mesh boundary (and nodes of no
/// cell) keep their own positions, except a node on a periodic seam
/// ([`Seams`]), whose neighbours on the far side are counted too (shifted by
/// the period; the far side's own seam nodes are the near side's again and
/// count once).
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
        let partner = seams.partner(i);
        if nb.is_empty() || (topology.on_boundary[i] && partner.is_none()) {
            return uv[i];
        }
        let mut s = [0.0, 0.0];
        for &j in nb {
            s[0] += uv[j][0];
            s[1] += uv[j][1];
        }
        let mut k = nb.len();
        if let Some(t) = partner {
            let shift = seams.shift[i];
            for &j in topology.neighbours_of(t) {
                if seams.partner(j).is_none() {
                    s[0] += uv[j][0] + shift[0];
                    s[1] += uv[j][1] + shift[1];
                    k += 1;
                }
            }
        }
        let k = k as f64;
        [s[0] / k, s[1] / k]
    }));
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

    /// A node on a periodic seam averages its neighbours on both sides; the
    /// same node without the seam is a boundary node and keeps its place.
    #[test]
    fn seam_nodes_average_across_the_seam() {
        // 3 × 3 nodes on [0, 2]², periodic in u with period 2: column i = 2
        // is column i = 0 again.
        let id = |i: usize, j: usize| i * 3 + j;
        let mut uv: Vec<[f64; 2]> = (0..9).map(|k| [(k / 3) as f64, (k % 3) as f64]).collect();
        uv[id(1, 1)] = [1.0, 1.2];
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
        let mut twin_v: Vec<usize> = (0..9).collect();
        for j in 0..3 {
            twin_v[id(2, j)] = id(0, j);
        }
        let seams = Seams::from_twins(&[(0..9).collect(), twin_v], &uv);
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
        reference_positions(TargetMetric::Coarse, &uv, &topo, &Seams::none(9), &mut out);
        assert_eq!(out[id(0, 1)], uv[id(0, 1)]);
    }
}
