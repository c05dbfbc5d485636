//! Surfaces x(u, v): the map from the (u, v) parameter rectangle to 3-D space,
//! with exact first and second derivatives.
//!
//! Every surface here is written once as a map that is generic over the number
//! type ([`ParametricMap`]). Evaluated over `f64` it gives positions; evaluated
//! over hyper-dual numbers (`num_dual::HyperDual64`) it gives the exact first
//! and second partial derivatives that the Beltrami differentials need
//! (METHOD.md: "compute them exactly, not by finite differences").

pub mod catalog;
pub mod expr;
pub mod metric;
pub mod nurbs;
pub mod project;
pub mod spec;

use num_dual::{DualNum, HyperDual64};
use serde::{Deserialize, Serialize};

use metric::{FirstFundamentalForm, MetricError, metric_terms};

pub use catalog::{Builtin, catalog};
pub use expr::{ExplicitSurface, Expr, ExprError, ParametricSurface};
pub use spec::SurfaceSpec;

/// The (u, v) parameter rectangle `[u0, u1] × [v0, v1]`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Domain {
    pub u0: f64,
    pub u1: f64,
    pub v0: f64,
    pub v1: f64,
}

impl Domain {
    pub const fn new(u0: f64, u1: f64, v0: f64, v1: f64) -> Self {
        Self { u0, u1, v0, v1 }
    }

    /// The domain from `[u0, u1, v0, v1]`, checked: finite and `u0 < u1`, `v0 < v1`.
    pub fn from_array(d: [f64; 4]) -> Result<Self, String> {
        if d.iter().any(|x| !x.is_finite()) {
            return Err("domain bounds must be finite numbers".into());
        }
        if !(d[0] < d[1] && d[2] < d[3]) {
            return Err(format!(
                "domain [{}, {}, {}, {}] must have u0 < u1 and v0 < v1",
                d[0], d[1], d[2], d[3]
            ));
        }
        Ok(Self::new(d[0], d[1], d[2], d[3]))
    }

    pub fn as_array(&self) -> [f64; 4] {
        [self.u0, self.u1, self.v0, self.v1]
    }

    pub fn width(&self) -> f64 {
        self.u1 - self.u0
    }

    pub fn height(&self) -> f64 {
        self.v1 - self.v0
    }

    /// Length of the diagonal, the domain's natural length scale.
    pub fn diameter(&self) -> f64 {
        self.width().hypot(self.height())
    }

    /// Tolerance used to decide whether a point lies on an edge of the domain
    /// or outside it: `1e-9` of the larger side, the same rule as the checker.
    pub fn tolerance(&self) -> f64 {
        1e-9 * self.width().max(self.height()).max(1.0)
    }

    pub fn contains(&self, uv: [f64; 2]) -> bool {
        let t = self.tolerance();
        uv[0] >= self.u0 - t && uv[0] <= self.u1 + t && uv[1] >= self.v0 - t && uv[1] <= self.v1 + t
    }

    /// The points of a uniform `(n + 1) × (n + 1)` grid over the rectangle,
    /// corners included (n ≥ 1).
    pub fn grid(&self, n: usize) -> impl Iterator<Item = (f64, f64)> + '_ {
        let n = n.max(1);
        (0..=n).flat_map(move |i| {
            (0..=n).map(move |j| {
                (
                    self.u0 + self.width() * i as f64 / n as f64,
                    self.v0 + self.height() * j as f64 / n as f64,
                )
            })
        })
    }

    /// Which edges of the domain a point lies on.
    pub fn edges_of(&self, uv: [f64; 2]) -> DomainEdges {
        let t = self.tolerance();
        DomainEdges {
            u_min: (uv[0] - self.u0).abs() <= t,
            u_max: (uv[0] - self.u1).abs() <= t,
            v_min: (uv[1] - self.v0).abs() <= t,
            v_max: (uv[1] - self.v1).abs() <= t,
        }
    }
}

/// The edges of the domain rectangle a point lies on (a corner lies on two).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct DomainEdges {
    /// on the edge u = u0
    pub u_min: bool,
    /// on the edge u = u1
    pub u_max: bool,
    /// on the edge v = v0
    pub v_min: bool,
    /// on the edge v = v1
    pub v_max: bool,
}

impl DomainEdges {
    /// On an edge u = const (u0 or u1).
    pub fn on_u_edge(&self) -> bool {
        self.u_min || self.u_max
    }
    /// On an edge v = const (v0 or v1).
    pub fn on_v_edge(&self) -> bool {
        self.v_min || self.v_max
    }
    pub fn any(&self) -> bool {
        self.on_u_edge() || self.on_v_edge()
    }
    pub fn count(&self) -> usize {
        [self.u_min, self.u_max, self.v_min, self.v_max]
            .iter()
            .filter(|b| **b)
            .count()
    }
}

/// The surface point and its partial derivatives up to second order.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Jet {
    pub x: [f64; 3],
    pub xu: [f64; 3],
    pub xv: [f64; 3],
    pub xuu: [f64; 3],
    pub xuv: [f64; 3],
    pub xvv: [f64; 3],
}

/// The number types a surface map is evaluated over: `f64` for positions,
/// hyper-dual numbers for exact derivatives.
pub trait Scalar: DualNum<Primitive = f64> + Copy {}
impl<T: DualNum<Primitive = f64> + Copy> Scalar for T {}

/// A map (u, v) ↦ x(u, v) written once for every number type, so that the same
/// code yields positions (over `f64`) and exact derivatives (over hyper-duals).
pub trait ParametricMap {
    fn eval<D: Scalar>(&self, u: D, v: D) -> [D; 3];
}

/// x, its first and its second derivatives at (u, v) by three hyper-dual
/// evaluations: (u, u) gives x_uu, (u, v) gives x_u, x_v and x_uv, (v, v) gives x_vv.
pub fn jet_of<M: ParametricMap + ?Sized>(map: &M, u: f64, v: f64) -> Jet {
    let c = |x: f64| HyperDual64::from_re(x);
    let uu = map.eval(c(u).derivative1().derivative2(), c(v));
    let uv = map.eval(c(u).derivative1(), c(v).derivative2());
    let vv = map.eval(c(u), c(v).derivative1().derivative2());
    let pick = |p: &[HyperDual64; 3], f: fn(&HyperDual64) -> f64| [f(&p[0]), f(&p[1]), f(&p[2])];
    Jet {
        x: pick(&uv, |d| d.re),
        xu: pick(&uv, |d| d.eps1),
        xv: pick(&uv, |d| d.eps2),
        xuu: pick(&uu, |d| d.eps1eps2),
        xuv: pick(&uv, |d| d.eps1eps2),
        xvv: pick(&vv, |d| d.eps1eps2),
    }
}

/// (F, G) of Eq. 14 from the jet at (u, v), errors located there.
pub fn beltrami_of_jet(jet: &Jet, u: f64, v: f64) -> Result<[f64; 2], MetricError> {
    metric_terms(jet)
        .map(|m| m.beltrami)
        .map_err(|e| e.at(u, v))
}

/// (F, G) of Eq. 14 for a graph x = (u, v, f(u, v)), from the derivatives of
/// its height in the jet: with W² = det h = 1 + f_u² + f_v² and
/// h^{-1} = I − ∇f∇fᵀ/W², the terms in ∂W cancel and
/// F = −f_u Q / W⁴, G = −f_v Q / W⁴, Q = (1 + f_v²) f_uu − 2 f_u f_v f_uv + (1 + f_u²) f_vv,
/// that is ΔB x = 2H n with W · 2H = Q / W². One division and no square root,
/// where the general form of [`metric_terms`] takes ten and one: the
/// assembly asks for (F, G) at every quadrature point of every iteration.
#[inline]
pub fn beltrami_of_graph(jet: &Jet) -> [f64; 2] {
    graph_beltrami(jet.xu[2], jet.xv[2], jet.xuu[2], jet.xuv[2], jet.xvv[2])
}

/// [`beltrami_of_graph`] from the height's derivatives themselves.
#[inline]
pub fn graph_beltrami(fu: f64, fv: f64, fuu: f64, fuv: f64, fvv: f64) -> [f64; 2] {
    let w2 = 1.0 + fu * fu + fv * fv;
    let q = (1.0 + fv * fv) * fuu - 2.0 * fu * fv * fuv + (1.0 + fu * fu) * fvv;
    let s = -q / (w2 * w2);
    [fu * s, fv * s]
}

/// The gradient (z_u, z_v) of the height z(u, v) from a jet, used by the
/// quadratic target metric (METHOD.md: h_quad = c [f_u², f_u f_v; f_u f_v, f_v²]
/// for z = f(u, v)). For a graph it is exactly (f_u, f_v).
#[inline]
pub fn height_gradient(jet: &Jet) -> [f64; 2] {
    [jet.xu[2], jet.xv[2]]
}

/// What a client may want to know about a surface: its name, formula, domain.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SurfaceInfo {
    pub name: String,
    pub formula: String,
    pub domain: [f64; 4],
    pub periodic_u: bool,
    pub periodic_v: bool,
    /// True for graphs z = f(u, v), the surfaces the quadratic target metric is meant for.
    pub explicit: bool,
}

/// A surface patch x(u, v) over a parameter rectangle.
///
/// Implementations must be exact: [`Surface::jet`] returns analytic derivatives.
pub trait Surface: Send + Sync {
    /// The parameter rectangle the surface is defined on.
    fn domain(&self) -> Domain;
    /// Whether the surface closes on itself in u and in v.
    fn periodic(&self) -> [bool; 2] {
        [false, false]
    }
    /// x(u, v).
    fn position(&self, u: f64, v: f64) -> [f64; 3];
    /// [`Surface::position`] at each of `uv`, into `out` (as long): the
    /// quality asks for every node's position in every iteration; this
    /// default, compiled for each surface type, calls `position` directly.
    fn positions(&self, uv: &[[f64; 2]], out: &mut [[f64; 3]]) {
        assert_eq!(uv.len(), out.len(), "one position a point");
        for (p, o) in uv.iter().zip(out) {
            *o = self.position(p[0], p[1]);
        }
    }
    /// x(u, v) with its exact first and second derivatives.
    fn jet(&self, u: f64, v: f64) -> Jet;
    /// The Beltrami differentials (F, G) = (Δ_S u, Δ_S v) at (u, v) (paper
    /// Eq. 14), the only surface input of the driving term. By default Eq. 14
    /// on the jet ([`metric_terms`]); a surface with a closed form overrides
    /// it, since the assembly asks for it at every quadrature point.
    fn beltrami(&self, u: f64, v: f64) -> Result<[f64; 2], MetricError> {
        beltrami_of_jet(&self.jet(u, v), u, v)
    }
    /// [`Surface::beltrami`] at each of `points`, into `out` (as long): the
    /// assembly asks for a cell's quadrature points in one call, and this
    /// default, compiled for each surface type, calls its `beltrami`
    /// directly rather than through the trait object once a point.
    fn beltrami_points(
        &self,
        points: &[[f64; 2]],
        out: &mut [[f64; 2]],
    ) -> Result<(), MetricError> {
        beltrami_one_by_one(self, points, out)
    }
    /// Name, formula and flags, for reports and the catalog.
    fn info(&self) -> SurfaceInfo;
}

/// [`Surface::beltrami`] at each of `points` in turn, into `out` (as long).
pub(crate) fn beltrami_one_by_one<S: Surface + ?Sized>(
    surface: &S,
    points: &[[f64; 2]],
    out: &mut [[f64; 2]],
) -> Result<(), MetricError> {
    assert_eq!(points.len(), out.len(), "one (F, G) a point");
    for (p, o) in points.iter().zip(out) {
        *o = surface.beltrami(p[0], p[1])?;
    }
    Ok(())
}

/// Why a surface could not be built or evaluated.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum SurfaceError {
    #[error("unknown surface '{name}' (built-in surfaces: {known})")]
    UnknownBuiltin { name: String, known: String },
    #[error("expression '{field}': {message} at position {position}")]
    Expression {
        /// Which expression of the surface definition (`f`, `x`, `y` or `z`).
        field: String,
        message: String,
        /// 1-based character position of the fault in the expression.
        position: usize,
    },
    #[error("invalid domain: {0}")]
    Domain(String),
    #[error("the surface is not finite at (u, v) = ({u}, {v})")]
    NotFinite { u: f64, v: f64 },
    #[error("the surface is singular at (u, v) = ({u}, {v}): x_u and x_v are parallel")]
    Singular { u: f64, v: f64 },
    #[error("nurbs {field}: {message}")]
    Nurbs {
        /// The field at fault, with its index (`knots_u[4]`, `weights[2][0]`).
        field: String,
        message: String,
    },
}

/// Checks that a surface can be evaluated over its domain: finite positions and
/// derivatives and a regular (non-degenerate) metric on a `n × n` sample grid.
/// Returns the first bad sample point.
pub fn check_regular(surface: &dyn Surface, n: usize) -> Result<(), SurfaceError> {
    for (u, v) in surface.domain().grid(n.max(2) - 1) {
        let jet = surface.jet(u, v);
        let all = [jet.x, jet.xu, jet.xv, jet.xuu, jet.xuv, jet.xvv];
        if all.iter().flatten().any(|c| !c.is_finite()) {
            return Err(SurfaceError::NotFinite { u, v });
        }
        let m = FirstFundamentalForm::from_jet(&jet);
        if !m.det.is_finite() || m.det <= 0.0 {
            return Err(SurfaceError::Singular { u, v });
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    struct Poly;
    impl ParametricMap for Poly {
        fn eval<D: Scalar>(&self, u: D, v: D) -> [D; 3] {
            [u * v, u * u * v, (u * 2.0).sin() * v * v]
        }
    }

    #[test]
    fn jet_matches_hand_derivatives() {
        let (u, v) = (0.3, -0.7);
        let j = jet_of(&Poly, u, v);
        let close = |a: f64, b: f64| assert!((a - b).abs() < 1e-14, "{a} vs {b}");
        close(j.x[1], u * u * v);
        close(j.xu[1], 2.0 * u * v);
        close(j.xv[1], u * u);
        close(j.xuu[1], 2.0 * v);
        close(j.xuv[1], 2.0 * u);
        close(j.xvv[1], 0.0);
        close(j.xuu[2], -4.0 * (2.0 * u).sin() * v * v);
        close(j.xuv[2], 4.0 * (2.0 * u).cos() * v);
        close(j.xvv[2], 2.0 * (2.0 * u).sin());
        close(j.xuv[0], 1.0);
    }

    #[test]
    fn domain_edges_classify_corners() {
        let d = Domain::new(0.0, 1.0, 0.0, 2.0);
        let e = d.edges_of([0.0, 2.0]);
        assert!(e.u_min && e.v_max && e.count() == 2);
        assert!(!d.edges_of([0.5, 1.0]).any());
        assert!(d.contains([1.0, 2.0]));
        assert!(!d.contains([1.1, 2.0]));
    }
}
