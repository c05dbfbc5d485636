//! NURBS and B-spline surface patches: a tensor-product control net of
//! degree p × q over two knot vectors, rational when weights are given
//! (Piegl & Tiller, The NURBS Book, 2nd ed.).
//!
//! x(u, v) = Σᵢ Σⱼ N_{i,p}(u) N_{j,q}(v) wᵢⱼ Pᵢⱼ / Σᵢ Σⱼ N_{i,p}(u) N_{j,q}(v) wᵢⱼ
//! over the knot box `[knots_u[p], knots_u[n_u]] × [knots_v[q], knots_v[n_v]]`
//! (n_u rows of n_v control points). The first and second derivatives are
//! exact: the basis-function derivatives by the Cox–de Boor recurrences
//! (`basis`, A2.2/A2.3), the derivatives of the homogeneous surface
//! (wx, wy, wz, w) as for a non-rational one (A3.6), and for a rational patch
//! the quotient rule on them (A4.4).
//!
//! Smoothness: at a knot of multiplicity m the patch is C^{p−m} in that
//! direction. Interior knots may repeat up to p times, so the patch is
//! continuous; where p − m < 2 its second derivatives — and so the Beltrami
//! differentials (Eq. 14) — jump across the knot line, and [`NurbsSurface::jet`]
//! gives the one-sided values from the span above it, finite on either side.
//! The solver reads (F, G) at quadrature points inside cells, which is all a
//! piecewise-smooth driving term needs.
//!
//! Limits ([`MAX_DEGREE`], [`MAX_CONTROL_POINTS`]) bound the work of one
//! evaluation and of the checks, as the expression limits do for expressions;
//! `validate` names the field and index of every fault.

mod basis;
mod validate;

use serde::{Deserialize, Serialize};

use super::{Domain, Jet, Surface, SurfaceError, SurfaceInfo};
use basis::Basis;

/// Highest degree in u or in v.
pub const MAX_DEGREE: usize = 10;

/// Most control points in a net (n_u × n_v).
pub const MAX_CONTROL_POINTS: usize = 1 << 16;

/// A NURBS patch as a request gives it (`{"kind": "nurbs", …}`, see
/// [`super::SurfaceSpec`]): checked by [`NurbsSpec::build`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NurbsSpec {
    /// [p, q], the degrees in u and in v.
    pub degree: [usize; 2],
    /// n_u + p + 1 non-decreasing knots.
    pub knots_u: Vec<f64>,
    /// n_v + q + 1 non-decreasing knots.
    pub knots_v: Vec<f64>,
    /// n_u rows of n_v points: `control_points[i][j]` = P_ij.
    pub control_points: Vec<Vec<[f64; 3]>>,
    /// Positive weights, the net's shape; none: a (non-rational) B-spline.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub weights: Option<Vec<Vec<f64>>>,
    #[serde(default)]
    pub periodic_u: bool,
    #[serde(default)]
    pub periodic_v: bool,
}

impl NurbsSpec {
    /// Checks the spec (`validate`) and builds the patch: every field
    /// first, then that a periodic patch closes, then that the patch is
    /// finite and regular (h > 0) over its knot spans.
    pub fn build(&self) -> Result<NurbsSurface, SurfaceError> {
        validate::spec(self)?;
        let [p, q] = self.degree;
        let (nu, nv) = (self.control_points.len(), self.control_points[0].len());
        let homogeneous = self
            .control_points
            .iter()
            .enumerate()
            .flat_map(|(i, row)| {
                row.iter().enumerate().map(move |(j, x)| {
                    let w = self.weights.as_ref().map_or(1.0, |w| w[i][j]);
                    [w * x[0], w * x[1], w * x[2], w]
                })
            })
            .collect();
        let surface = NurbsSurface {
            u: Basis::new(p, nu, self.knots_u.clone()),
            v: Basis::new(q, nv, self.knots_v.clone()),
            columns: nv,
            homogeneous,
            rational: self.weights.is_some(),
            periodic: [self.periodic_u, self.periodic_v],
        };
        validate::surface(&surface, self)?;
        Ok(surface)
    }
}

/// A checked NURBS patch (see the module doc), built by [`NurbsSpec::build`].
#[derive(Clone, Debug)]
pub struct NurbsSurface {
    u: Basis,
    v: Basis,
    /// n_v, the length of a row of the net.
    columns: usize,
    /// (w x, w y, w z, w) of each control point, row by row: P_ij at `i * n_v + j`.
    homogeneous: Vec<[f64; 4]>,
    rational: bool,
    periodic: [bool; 2],
}

/// `acc += s · p`, coordinate by coordinate, for homogeneous points.
#[inline]
fn add_scaled(acc: &mut [f64; 4], s: f64, p: &[f64; 4]) {
    for c in 0..4 {
        acc[c] += s * p[c];
    }
}

impl NurbsSurface {
    /// The q + 1 control points P_{i, sv−q} … P_{i, sv} of row i: those
    /// whose v basis functions are non-zero on the knot span sv.
    #[inline]
    fn row(&self, i: usize, sv: usize) -> &[[f64; 4]] {
        let q = self.v.degree();
        let start = i * self.columns + sv - q;
        &self.homogeneous[start..=start + q]
    }

    /// The homogeneous point Σ N_i(u) N_j(v) (w P, w)_ij (A3.5 on the
    /// homogeneous net, the numerator and denominator of A4.3).
    fn homogeneous_point(&self, u: f64, v: f64) -> [f64; 4] {
        let (p, q) = (self.u.degree(), self.v.degree());
        let (su, sv) = (self.u.span(u), self.v.span(v));
        let (nu, nv) = (self.u.values(su, u), self.v.values(sv, v));
        let mut sum = [0.0; 4];
        for (r, &bu) in nu.iter().enumerate().take(p + 1) {
            let mut row = [0.0; 4];
            for (pw, &bv) in self.row(su - p + r, sv).iter().zip(&nv[..=q]) {
                add_scaled(&mut row, bv, pw);
            }
            add_scaled(&mut sum, bu, &row);
        }
        sum
    }

    /// The derivatives A^{(k,l)} = ∂ᵏ_u ∂ˡ_v of the homogeneous surface,
    /// k + l ≤ 2 (A3.6, SurfaceDerivsAlg1, on (w x, w y, w z, w)):
    /// `[A, A_u, A_v, A_uu, A_uv, A_vv]`.
    fn homogeneous_jet(&self, u: f64, v: f64) -> [[f64; 4]; 6] {
        let p = self.u.degree();
        let (bu, bv) = (self.u.jet(u), self.v.jet(v));
        let mut a = [[0.0; 4]; 6];
        for r in 0..=p {
            // Σ_s N_s^{(l)}(v) Pw_{r,s}, l = 0, 1, 2, along the row
            let mut along = [[0.0; 4]; 3];
            for (s, pw) in self.row(bu.span - p + r, bv.span).iter().enumerate() {
                for (l, acc) in along.iter_mut().enumerate() {
                    add_scaled(acc, bv.values[l][s], pw);
                }
            }
            let n = |k: usize| bu.values[k][r];
            add_scaled(&mut a[0], n(0), &along[0]);
            add_scaled(&mut a[1], n(1), &along[0]);
            add_scaled(&mut a[2], n(0), &along[1]);
            add_scaled(&mut a[3], n(2), &along[0]);
            add_scaled(&mut a[4], n(1), &along[1]);
            add_scaled(&mut a[5], n(0), &along[2]);
        }
        a
    }

    /// The degrees [p, q].
    pub fn degree(&self) -> [usize; 2] {
        [self.u.degree(), self.v.degree()]
    }

    /// The net's size [n_u, n_v].
    pub fn control_net_size(&self) -> [usize; 2] {
        [self.homogeneous.len() / self.columns, self.columns]
    }

    pub fn is_rational(&self) -> bool {
        self.rational
    }
}

/// The first three coordinates of a homogeneous point.
#[inline]
fn spatial(a: &[f64; 4]) -> [f64; 3] {
    [a[0], a[1], a[2]]
}

/// x and its derivatives up to order 2 from those of the homogeneous
/// surface A = (w x, w) (A4.4, RatSurfaceDerivs, with d = 2): from A = w x,
/// x^{(k,l)} = (A^{(k,l)} − Σ_{(i,j) ≠ (0,0)} C(k,i) C(l,j) w^{(i,j)} x^{(k−i,l−j)}) / w.
fn rational_jet(a: &[[f64; 4]; 6]) -> Jet {
    let w = a[0][3];
    let (wu, wv, wuu, wuv, wvv) = (a[1][3], a[2][3], a[3][3], a[4][3], a[5][3]);
    let mut jet = Jet {
        x: [0.0; 3],
        xu: [0.0; 3],
        xv: [0.0; 3],
        xuu: [0.0; 3],
        xuv: [0.0; 3],
        xvv: [0.0; 3],
    };
    for c in 0..3 {
        let x = a[0][c] / w;
        let xu = (a[1][c] - wu * x) / w;
        let xv = (a[2][c] - wv * x) / w;
        jet.x[c] = x;
        jet.xu[c] = xu;
        jet.xv[c] = xv;
        jet.xuu[c] = (a[3][c] - 2.0 * wu * xu - wuu * x) / w;
        jet.xuv[c] = (a[4][c] - wv * xu - wu * xv - wuv * x) / w;
        jet.xvv[c] = (a[5][c] - 2.0 * wv * xv - wvv * x) / w;
    }
    jet
}

impl Surface for NurbsSurface {
    fn domain(&self) -> Domain {
        let (u0, u1) = self.u.bounds();
        let (v0, v1) = self.v.bounds();
        Domain::new(u0, u1, v0, v1)
    }

    fn periodic(&self) -> [bool; 2] {
        self.periodic
    }

    fn position(&self, u: f64, v: f64) -> [f64; 3] {
        let a = self.homogeneous_point(u, v);
        if self.rational {
            [a[0] / a[3], a[1] / a[3], a[2] / a[3]]
        } else {
            spatial(&a)
        }
    }

    fn jet(&self, u: f64, v: f64) -> Jet {
        let a = self.homogeneous_jet(u, v);
        if self.rational {
            rational_jet(&a)
        } else {
            Jet {
                x: spatial(&a[0]),
                xu: spatial(&a[1]),
                xv: spatial(&a[2]),
                xuu: spatial(&a[3]),
                xuv: spatial(&a[4]),
                xvv: spatial(&a[5]),
            }
        }
    }

    fn info(&self) -> SurfaceInfo {
        let [p, q] = self.degree();
        let [nu, nv] = self.control_net_size();
        let kind = if self.rational {
            "rational (NURBS)"
        } else {
            "B-spline"
        };
        SurfaceInfo {
            name: "nurbs".into(),
            formula: format!("{kind} patch of degree {p} × {q}, {nu} × {nv} control points"),
            domain: self.domain().as_array(),
            periodic_u: self.periodic[0],
            periodic_v: self.periodic[1],
            explicit: false,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::solver::generate::SplitMix64;
    use crate::solver::metric::metric_terms;
    use crate::solver::surface::SurfaceSpec;
    use std::f64::consts::FRAC_1_SQRT_2;

    /// The jet's six vectors, in a fixed order, for comparisons.
    fn parts(j: &Jet) -> [(&'static str, [f64; 3]); 6] {
        [
            ("x", j.x),
            ("xu", j.xu),
            ("xv", j.xv),
            ("xuu", j.xuu),
            ("xuv", j.xuv),
            ("xvv", j.xvv),
        ]
    }

    fn assert_close(what: &str, got: f64, want: f64, tol: f64) {
        assert!(
            (got - want).abs() <= tol * want.abs().max(1.0),
            "{what}: {got} vs {want} (difference {:e})",
            (got - want).abs()
        );
    }

    /// A quarter of the cylinder x² + y² = 1, 0 ≤ z ≤ height: the rational
    /// quadratic arc from (1, 0) to (0, 1) (weights 1, √2/2, 1) in u, a
    /// line in v.
    fn quarter_cylinder(height: f64) -> NurbsSpec {
        let arc = [[1.0, 0.0], [1.0, 1.0], [0.0, 1.0]];
        NurbsSpec {
            degree: [2, 1],
            knots_u: vec![0.0, 0.0, 0.0, 1.0, 1.0, 1.0],
            knots_v: vec![0.0, 0.0, 1.0, 1.0],
            control_points: arc
                .iter()
                .map(|c| vec![[c[0], c[1], 0.0], [c[0], c[1], height]])
                .collect(),
            weights: Some(vec![
                vec![1.0, 1.0],
                vec![FRAC_1_SQRT_2, FRAC_1_SQRT_2],
                vec![1.0, 1.0],
            ]),
            periodic_u: false,
            periodic_v: false,
        }
    }

    /// The rational quadratic arc c(u) = (X, Y)/W with X = B₀ + c B₁,
    /// Y = c B₁ + B₂, W = B₀ + c B₁ + B₂ (Bernstein B₀ = (1−u)², B₁ = 2u(1−u),
    /// B₂ = u², c = √2/2), differentiated by hand: c, c′, c″.
    fn arc_by_hand(u: f64) -> [[f64; 2]; 3] {
        let c = FRAC_1_SQRT_2;
        let (b0, b1, b2) = ((1.0 - u).powi(2), 2.0 * u * (1.0 - u), u * u);
        let (d0, d1, d2) = (-2.0 * (1.0 - u), 2.0 - 4.0 * u, 2.0 * u);
        let (e0, e1, e2) = (2.0, -4.0, 2.0);
        let w = b0 + c * b1 + b2;
        let w1 = d0 + c * d1 + d2;
        let w2 = e0 + c * e1 + e2;
        let coordinate = |n: f64, n1: f64, n2: f64| {
            let q = n1 * w - n * w1;
            [
                n / w,
                q / (w * w),
                (n2 * w - n * w2) / (w * w) - 2.0 * w1 * q / (w * w * w),
            ]
        };
        let x = coordinate(b0 + c * b1, d0 + c * d1, e0 + c * e1);
        let y = coordinate(c * b1 + b2, c * d1 + d2, c * e1 + e2);
        [[x[0], y[0]], [x[1], y[1]], [x[2], y[2]]]
    }

    /// On the cylinder (c(u), H v) with speed s = |c′|: h_uu = s², h_uv = 0,
    /// h_vv = H², and Eq. 14 gives F = (1/(sH)) ∂u(H²/(sH)) = −s′/s³ with
    /// s′ = c′·c″/s, and G = 0 (nothing depends on v).
    #[test]
    fn a_rational_quarter_cylinder_has_the_closed_form_metric() {
        let height = 2.5;
        let s = quarter_cylinder(height).build().unwrap();
        assert!(s.is_rational());
        assert_eq!(s.domain(), Domain::new(0.0, 1.0, 0.0, 1.0));
        let mut rng = SplitMix64::new(35);
        for _ in 0..1000 {
            let (u, v) = (rng.next_f64(), rng.next_f64());
            let [c, c1, c2] = arc_by_hand(u);
            let jet = s.jet(u, v);
            // on the unit circle, at the height H v
            assert_close("radius", jet.x[0].hypot(jet.x[1]), 1.0, 1e-15);
            assert_close("x", jet.x[0], c[0], 1e-15);
            assert_close("z", jet.x[2], height * v, 1e-15);
            let m = metric_terms(&jet).unwrap();
            let speed2 = c1[0] * c1[0] + c1[1] * c1[1];
            let f = -(c1[0] * c2[0] + c1[1] * c2[1]) / (speed2 * speed2);
            assert_close("h_uu", m.h.huu, speed2, 1e-12);
            assert_close("h_uv", m.h.huv, 0.0, 1e-12);
            assert_close("h_vv", m.h.hvv, height * height, 1e-12);
            assert_close("F", m.beltrami[0], f, 1e-12);
            assert_close("G", m.beltrami[1], 0.0, 1e-12);
            assert_eq!(s.beltrami(u, v).unwrap(), m.beltrami);
        }
    }

    /// The blossom (polar form) of u^k in degree 3 at (a, b, c):
    /// e_k(a, b, c)/C(3, k), whose values at consecutive knot triples are the
    /// B-spline coefficients of u^k (Marsden's identity).
    fn monomial_blossom(k: usize, t: [f64; 3]) -> f64 {
        let [a, b, c] = t;
        match k {
            0 => 1.0,
            1 => (a + b + c) / 3.0,
            2 => (a * b + b * c + c * a) / 3.0,
            3 => a * b * c,
            _ => unreachable!("degree 3"),
        }
    }

    /// A bicubic patch that is exactly x = (u, v, g(u, v)), g a bicubic
    /// polynomial, on knots with simple and double interior knots: its control
    /// points are the blossoms of u, v and g at the knot triples.
    #[test]
    fn a_bicubic_patch_reproduces_its_polynomial_and_derivatives() {
        let knots_u = [0.0, 0.0, 0.0, 0.0, 0.3, 0.55, 0.55, 1.0, 1.0, 1.0, 1.0];
        let knots_v = [-1.0, -1.0, -1.0, -1.0, 0.0, 0.4, 1.0, 1.0, 1.0, 1.0];
        // g = Σ a[k][l] u^k v^l
        let a = [
            [0.2, -0.5, 0.3, 0.1],
            [1.0, 0.4, -0.2, 0.7],
            [-0.6, 0.25, 0.9, -0.3],
            [0.5, -0.8, 0.15, 0.4],
        ];
        let triple = |t: &[f64], i: usize| [t[i + 1], t[i + 2], t[i + 3]];
        let (nu, nv) = (knots_u.len() - 4, knots_v.len() - 4);
        let control_points = (0..nu)
            .map(|i| {
                (0..nv)
                    .map(|j| {
                        let (tu, tv) = (triple(&knots_u, i), triple(&knots_v, j));
                        let mut g = 0.0;
                        for (k, row) in a.iter().enumerate() {
                            for (l, &c) in row.iter().enumerate() {
                                g += c * monomial_blossom(k, tu) * monomial_blossom(l, tv);
                            }
                        }
                        [monomial_blossom(1, tu), monomial_blossom(1, tv), g]
                    })
                    .collect()
            })
            .collect();
        let s = NurbsSpec {
            degree: [3, 3],
            knots_u: knots_u.to_vec(),
            knots_v: knots_v.to_vec(),
            control_points,
            weights: None,
            periodic_u: false,
            periodic_v: false,
        }
        .build()
        .unwrap();
        // ∂ᵈ(t^k) = k!/(k−d)! t^{k−d}
        let power = |t: f64, k: usize, d: usize| -> f64 {
            if d > k {
                return 0.0;
            }
            let falling: f64 = (k - d + 1..=k).map(|f| f as f64).product();
            falling * t.powi((k - d) as i32)
        };
        let g = |u: f64, v: f64, du: usize, dv: usize| {
            let mut sum = 0.0;
            for (k, row) in a.iter().enumerate() {
                for (l, &c) in row.iter().enumerate() {
                    sum += c * power(u, k, du) * power(v, l, dv);
                }
            }
            sum
        };
        let mut rng = SplitMix64::new(3);
        let mut points: Vec<(f64, f64)> = (0..500)
            .map(|_| (rng.next_f64(), 2.0 * rng.next_f64() - 1.0))
            .collect();
        // the knots themselves and the corners
        for u in [0.0, 0.3, 0.55, 1.0] {
            for v in [-1.0, 0.0, 0.4, 1.0] {
                points.push((u, v));
            }
        }
        for (u, v) in points {
            let jet = s.jet(u, v);
            let want = Jet {
                x: [u, v, g(u, v, 0, 0)],
                xu: [1.0, 0.0, g(u, v, 1, 0)],
                xv: [0.0, 1.0, g(u, v, 0, 1)],
                xuu: [0.0, 0.0, g(u, v, 2, 0)],
                xuv: [0.0, 0.0, g(u, v, 1, 1)],
                xvv: [0.0, 0.0, g(u, v, 0, 2)],
            };
            for ((name, got), (_, want)) in parts(&jet).into_iter().zip(parts(&want)) {
                for c in 0..3 {
                    assert_close(
                        &format!("{name}[{c}] at ({u}, {v})"),
                        got[c],
                        want[c],
                        1e-12,
                    );
                }
            }
            assert_eq!(s.position(u, v), jet.x);
        }
    }

    /// One surface of the fixture written by `tests/oracle/nurbs_scipy.py`:
    /// the patch, points, and scipy's jets there.
    struct ScipyCase {
        name: String,
        spec: NurbsSpec,
        points: Vec<[f64; 2]>,
        jets: Vec<serde_json::Value>,
    }

    fn scipy_cases() -> Vec<ScipyCase> {
        let text = include_str!("../../../../tests/fixtures/nurbs_scipy.json");
        let fixture: serde_json::Value = serde_json::from_str(text).unwrap();
        fixture["cases"]
            .as_array()
            .unwrap()
            .iter()
            .map(|case| {
                let spec: SurfaceSpec = serde_json::from_value(case["surface"].clone()).unwrap();
                let SurfaceSpec::Nurbs(spec) = spec else {
                    panic!("not a nurbs surface: {spec:?}")
                };
                ScipyCase {
                    name: case["name"].as_str().unwrap().to_string(),
                    spec,
                    points: serde_json::from_value(case["points"].clone()).unwrap(),
                    jets: case["jets"].as_array().unwrap().clone(),
                }
            })
            .collect()
    }

    #[test]
    fn derivatives_agree_with_scipy() {
        let cases = scipy_cases();
        assert_eq!(cases.len(), 2);
        for ScipyCase {
            name,
            spec,
            points,
            jets,
        } in cases
        {
            let s = spec.build().unwrap();
            assert_eq!(s.is_rational(), name == "rational");
            assert_eq!(points.len(), jets.len());
            for ([u, v], want) in points.iter().zip(&jets) {
                let jet = s.jet(*u, *v);
                for (part, got) in parts(&jet) {
                    let want: [f64; 3] = serde_json::from_value(want[part].clone()).unwrap();
                    for c in 0..3 {
                        let what = format!("{name} {part}[{c}] at ({u}, {v})");
                        assert_close(&what, got[c], want[c], 1e-10);
                    }
                }
            }
        }
    }

    /// First derivatives against central differences of the positions, second
    /// ones against central differences of the first, on the rational fixture
    /// patch (away from knots, where the third derivatives jump).
    #[test]
    fn derivatives_agree_with_finite_differences() {
        let spec = scipy_cases().pop().unwrap().spec;
        let s = spec.build().unwrap();
        let d = s.domain();
        let h = 1e-5;
        let near_a_knot = |t: f64, knots: &[f64]| knots.iter().any(|k| (t - k).abs() < 10.0 * h);
        let mut rng = SplitMix64::new(7);
        let mut checked = 0;
        while checked < 200 {
            let u = d.u0 + 2.0 * h + (d.width() - 4.0 * h) * rng.next_f64();
            let v = d.v0 + 2.0 * h + (d.height() - 4.0 * h) * rng.next_f64();
            if near_a_knot(u, &spec.knots_u) || near_a_knot(v, &spec.knots_v) {
                continue;
            }
            checked += 1;
            let jet = s.jet(u, v);
            let (up, um) = (s.jet(u + h, v), s.jet(u - h, v));
            let (vp, vm) = (s.jet(u, v + h), s.jet(u, v - h));
            let diff = |a: [f64; 3], b: [f64; 3], c: usize| (a[c] - b[c]) / (2.0 * h);
            for c in 0..3 {
                let at = format!("[{c}] at ({u}, {v})");
                assert_close(&format!("xu{at}"), jet.xu[c], diff(up.x, um.x, c), 1e-7);
                assert_close(&format!("xv{at}"), jet.xv[c], diff(vp.x, vm.x, c), 1e-7);
                assert_close(&format!("xuu{at}"), jet.xuu[c], diff(up.xu, um.xu, c), 1e-7);
                assert_close(&format!("xvv{at}"), jet.xvv[c], diff(vp.xv, vm.xv, c), 1e-7);
                assert_close(&format!("xuv{at}"), jet.xuv[c], diff(vp.xu, vm.xu, c), 1e-7);
                assert_close(&format!("xvu{at}"), jet.xuv[c], diff(up.xv, um.xv, c), 1e-7);
            }
            assert_eq!(s.position(u, v), s.position(u, v));
            for c in 0..3 {
                assert_close("position", s.position(u, v)[c], jet.x[c], 1e-15);
            }
        }
    }

    /// The full circle of nine control points (degree 2, double knots at the
    /// quarters) times a line: closed in u.
    fn full_cylinder(periodic_u: bool, periodic_v: bool) -> NurbsSpec {
        let c = FRAC_1_SQRT_2;
        let ring = [
            [1.0, 0.0],
            [1.0, 1.0],
            [0.0, 1.0],
            [-1.0, 1.0],
            [-1.0, 0.0],
            [-1.0, -1.0],
            [0.0, -1.0],
            [1.0, -1.0],
            [1.0, 0.0],
        ];
        NurbsSpec {
            degree: [2, 1],
            knots_u: vec![
                0.0, 0.0, 0.0, 0.25, 0.25, 0.5, 0.5, 0.75, 0.75, 1.0, 1.0, 1.0,
            ],
            knots_v: vec![0.0, 0.0, 1.0, 1.0],
            control_points: ring
                .iter()
                .map(|p| vec![[p[0], p[1], 0.0], [p[0], p[1], 1.0]])
                .collect(),
            weights: Some(
                (0..9)
                    .map(|i| vec![if i % 2 == 1 { c } else { 1.0 }; 2])
                    .collect(),
            ),
            periodic_u,
            periodic_v,
        }
    }

    #[test]
    fn a_declared_periodic_patch_must_close() {
        let s = full_cylinder(true, false).build().unwrap();
        assert_eq!(s.periodic(), [true, false]);
        for u in [0.1, 0.25, 0.6, 0.9] {
            let x = s.position(u, 0.5);
            assert_close("radius", x[0].hypot(x[1]), 1.0, 1e-15);
        }
        match full_cylinder(true, true).build() {
            Err(SurfaceError::Nurbs { field, message }) => {
                assert_eq!(field, "periodic_v");
                assert!(message.contains("does not close in v"), "{message}");
            }
            other => panic!("{other:?}"),
        }
        let mut quarter = quarter_cylinder(1.0);
        quarter.periodic_u = true;
        match quarter.build() {
            Err(SurfaceError::Nurbs { field, .. }) => assert_eq!(field, "periodic_u"),
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn the_json_form_parses_builds_and_round_trips() {
        let json = r#"{"kind": "nurbs", "degree": [2, 1], "knots_u": [0, 0, 0, 1, 1, 1],
            "knots_v": [0, 0, 1, 1],
            "control_points": [[[1, 0, 0], [1, 0, 2.5]], [[1, 1, 0], [1, 1, 2.5]],
                               [[0, 1, 0], [0, 1, 2.5]]],
            "weights": [[1, 1], [0.7071067811865476, 0.7071067811865476], [1, 1]]}"#;
        let spec: SurfaceSpec = serde_json::from_str(json).unwrap();
        assert_eq!(spec, SurfaceSpec::Nurbs(quarter_cylinder(2.5)));
        let s = spec.build().unwrap();
        let info = s.info();
        assert_eq!(info.name, "nurbs");
        assert_eq!(info.domain, [0.0, 1.0, 0.0, 1.0]);
        assert!(!info.explicit && !info.periodic_u && !info.periodic_v);
        assert!(
            info.formula.contains("degree 2 × 1, 3 × 2 control points"),
            "{}",
            info.formula
        );
        let back = serde_json::to_string(&spec).unwrap();
        assert_eq!(serde_json::from_str::<SurfaceSpec>(&back).unwrap(), spec);
        // no weights: a B-spline, and `weights` is left out of the JSON
        let mut plain = quarter_cylinder(1.0);
        plain.weights = None;
        let text = serde_json::to_string(&SurfaceSpec::Nurbs(plain.clone())).unwrap();
        assert!(
            text.starts_with(r#"{"kind":"nurbs","degree":[2,1]"#),
            "{text}"
        );
        assert!(!text.contains("weights"), "{text}");
        assert!(!plain.build().unwrap().is_rational());
        for bad in [
            json.replace("\"weights\"", "\"weight\""),
            json.replace("[2, 1]", "[2, -1]"),
            json.replace("[1, 0, 0]", "[1, 0]"),
            json.replace("\"kind\": \"nurbs\", ", ""),
        ] {
            assert!(serde_json::from_str::<SurfaceSpec>(&bad).is_err(), "{bad}");
        }
    }
}
