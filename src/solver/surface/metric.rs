//! The surface metric and the driving terms of the grid equations.
//!
//! - First fundamental form h_ij = x_i · x_j and h = det(h_ij) (paper Eq. 13).
//! - Beltrami differentials (paper Eq. 14, METHOD.md "Ingredients"):
//!   F = h^{-1/2} [ ∂u(h_vv/√h) − ∂v(h_uv/√h) ],
//!   G = h^{-1/2} [ ∂v(h_uu/√h) − ∂u(h_uv/√h) ].
//!   They are the Laplace–Beltrami operator applied to the coordinate
//!   functions u and v, and need the second derivatives of x(u, v), which the
//!   surfaces provide exactly.
//! - Gaussian curvature K = (LN − M²)/h from the second fundamental form.

use super::super::vec3::{cross, dot};
use super::{Jet, Surface};

/// h_uu, h_uv, h_vv and h = h_uu h_vv − h_uv² at one point (Eq. 13).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FirstFundamentalForm {
    pub huu: f64,
    pub huv: f64,
    pub hvv: f64,
    pub det: f64,
}

impl FirstFundamentalForm {
    pub fn from_jet(j: &Jet) -> Self {
        let huu = dot(j.xu, j.xu);
        let huv = dot(j.xu, j.xv);
        let hvv = dot(j.xv, j.xv);
        Self {
            huu,
            huv,
            hvv,
            det: huu * hvv - huv * huv,
        }
    }
}

/// Everything the solver needs of the surface at one point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MetricTerms {
    pub h: FirstFundamentalForm,
    /// √h, the area element of the surface in (u, v).
    pub sqrt_h: f64,
    /// Beltrami differentials (F, G) = (Δ_S u, Δ_S v) (Eq. 14).
    pub beltrami: [f64; 2],
}

/// Why the metric could not be evaluated.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
pub enum MetricError {
    #[error("the surface is singular at (u, v) = ({u}, {v}): h = {det}")]
    Singular { u: f64, v: f64, det: f64 },
    #[error("the surface derivatives are not finite at (u, v) = ({u}, {v})")]
    NotFinite { u: f64, v: f64 },
}

/// h_ij, √h and the Beltrami differentials F, G from a jet (Eqs. 13–14).
///
/// With a = h_vv/√h, b = h_uv/√h, c = h_uu/√h:
/// F = (a_u − b_v)/√h and G = (c_v − b_u)/√h, where each derivative of
/// q/√h is q'/√h − q h'/(2 h^{3/2}) and the h_ij' come from x's second derivatives.
pub fn metric_terms(j: &Jet) -> Result<MetricTerms, MetricError> {
    let (u, v) = (f64::NAN, f64::NAN);
    let h = FirstFundamentalForm::from_jet(j);
    if !h.det.is_finite() {
        return Err(MetricError::NotFinite { u, v });
    }
    if h.det <= 0.0 {
        return Err(MetricError::Singular { u, v, det: h.det });
    }
    // derivatives of h_ij along u and v
    let huu_u = 2.0 * dot(j.xuu, j.xu);
    let huu_v = 2.0 * dot(j.xuv, j.xu);
    let huv_u = dot(j.xuu, j.xv) + dot(j.xu, j.xuv);
    let huv_v = dot(j.xuv, j.xv) + dot(j.xu, j.xvv);
    let hvv_u = 2.0 * dot(j.xuv, j.xv);
    let hvv_v = 2.0 * dot(j.xvv, j.xv);
    let det_u = huu_u * h.hvv + h.huu * hvv_u - 2.0 * h.huv * huv_u;
    let det_v = huu_v * h.hvv + h.huu * hvv_v - 2.0 * h.huv * huv_v;
    let s = h.det.sqrt();
    // ∂(q/√h) = q'/√h − q h'/(2 h √h)
    let d = |q: f64, dq: f64, ddet: f64| dq / s - q * ddet / (2.0 * h.det * s);
    let f = (d(h.hvv, hvv_u, det_u) - d(h.huv, huv_v, det_v)) / s;
    let g = (d(h.huu, huu_v, det_v) - d(h.huv, huv_u, det_u)) / s;
    if !f.is_finite() || !g.is_finite() {
        return Err(MetricError::NotFinite { u, v });
    }
    Ok(MetricTerms {
        h,
        sqrt_h: s,
        beltrami: [f, g],
    })
}

impl MetricError {
    /// The same error, located at (u, v).
    pub fn at(self, u: f64, v: f64) -> MetricError {
        match self {
            MetricError::Singular { det, .. } => MetricError::Singular { u, v, det },
            MetricError::NotFinite { .. } => MetricError::NotFinite { u, v },
        }
    }
}

/// [`metric_terms`] of a surface at (u, v), with the location in the error.
pub fn metric_at(surface: &dyn Surface, u: f64, v: f64) -> Result<MetricTerms, MetricError> {
    metric_terms(&surface.jet(u, v)).map_err(|e| e.at(u, v))
}

/// Gaussian curvature K = (LN − M²)/(h_uu h_vv − h_uv²) with L = x_uu·n,
/// M = x_uv·n, N = x_vv·n and n the unit normal.
pub fn gaussian_curvature(j: &Jet) -> f64 {
    let n = cross(j.xu, j.xv);
    let len = dot(n, n).sqrt();
    let n = [n[0] / len, n[1] / len, n[2] / len];
    let (l, m, nn) = (dot(j.xuu, n), dot(j.xuv, n), dot(j.xvv, n));
    let h = FirstFundamentalForm::from_jet(j);
    (l * nn - m * m) / h.det
}

/// Gaussian curvature at every node.
pub fn gaussian_curvature_at_nodes(surface: &dyn Surface, uv: &[[f64; 2]]) -> Vec<f64> {
    uv.iter()
        .map(|p| gaussian_curvature(&surface.jet(p[0], p[1])))
        .collect()
}

/// Unit surface normal x_u × x_v / |x_u × x_v|.
pub fn unit_normal(j: &Jet) -> [f64; 3] {
    let n = cross(j.xu, j.xv);
    let len = dot(n, n).sqrt();
    [n[0] / len, n[1] / len, n[2] / len]
}

#[cfg(test)]
mod tests {
    use super::super::Builtin;
    use super::*;

    fn close(a: f64, b: f64, tol: f64) {
        assert!((a - b).abs() <= tol, "{a} vs {b}");
    }

    #[test]
    fn corkscrew_closed_form() {
        // h = 1, h_uu = 1 + cos²v, h_uv = cos v, h_vv = 1, F = sin v, G = −sin 2v
        for &(u, v) in &[(0.3, -1.2), (2.0, 0.0), (5.9, 0.7), (3.1, 1.5)] {
            let m = metric_at(&Builtin::Corkscrew, u, v).unwrap();
            close(m.h.det, 1.0, 1e-13);
            close(m.h.huu, 1.0 + v.cos().powi(2), 1e-13);
            close(m.h.huv, v.cos(), 1e-13);
            close(m.beltrami[0], v.sin(), 1e-12);
            close(m.beltrami[1], -(2.0 * v).sin(), 1e-12);
        }
    }

    /// The closed forms of [`Surface::beltrami`] agree with Eq. 14 evaluated
    /// on the jet, on a grid over every built-in surface's domain.
    #[test]
    fn closed_form_beltrami_differentials_match_the_jet() {
        for b in Builtin::ALL {
            for (u, v) in b.domain().grid(16) {
                let got = b.beltrami(u, v).unwrap();
                let want = metric_at(&b, u, v).unwrap().beltrami;
                for c in 0..2 {
                    let tol = 1e-12 * want[c].abs().max(1.0);
                    assert!(
                        (got[c] - want[c]).abs() <= tol,
                        "{} at ({u}, {v}), component {c}: {} vs {}",
                        b.name(),
                        got[c],
                        want[c]
                    );
                }
            }
        }
    }

    #[test]
    fn plane_has_no_driving_term() {
        let m = metric_at(&Builtin::Plane, 0.2, 0.9).unwrap();
        assert_eq!(m.beltrami, [0.0, 0.0]);
        close(m.sqrt_h, 1.0, 0.0);
        close(gaussian_curvature(&Builtin::Plane.jet(0.2, 0.9)), 0.0, 0.0);
    }

    #[test]
    fn sphere_by_hand() {
        // h_uu = cos²v, h_vv = 1, √h = cos v: F = 0, G = −tan v, K = 1
        for &(u, v) in &[(0.4, 0.3), (4.0, -0.9)] {
            let m = metric_at(&Builtin::Sphere, u, v).unwrap();
            close(m.sqrt_h, v.cos(), 1e-14);
            close(m.beltrami[0], 0.0, 1e-13);
            close(m.beltrami[1], -v.tan(), 1e-13);
            close(gaussian_curvature(&Builtin::Sphere.jet(u, v)), 1.0, 1e-13);
        }
    }

    #[test]
    fn torus_by_hand() {
        // ρ = R + r cos v: h_uu = ρ², h_vv = r², F = 0,
        // G = −sin v/(r ρ), K = cos v/(r ρ)
        let (rr, r) = (2.0, 0.5);
        for &(u, v) in &[(0.4, 0.3), (1.0, 2.5), (5.0, 4.0)] {
            let rho = rr + r * f64::cos(v);
            let m = metric_at(&Builtin::Torus, u, v).unwrap();
            close(m.sqrt_h, r * rho, 1e-13);
            close(m.beltrami[0], 0.0, 1e-13);
            close(m.beltrami[1], -f64::sin(v) / (r * rho), 1e-13);
            close(
                gaussian_curvature(&Builtin::Torus.jet(u, v)),
                f64::cos(v) / (r * rho),
                1e-13,
            );
        }
    }

    #[test]
    fn cylinder_is_flat_and_undriven() {
        let m = metric_at(&Builtin::Cylinder, 1.0, 0.5).unwrap();
        close(m.beltrami[0], 0.0, 1e-14);
        close(m.beltrami[1], 0.0, 1e-14);
        close(
            gaussian_curvature(&Builtin::Cylinder.jet(1.0, 0.5)),
            0.0,
            1e-14,
        );
    }

    #[test]
    fn monkey_saddle_curvature() {
        // graph z = f: K = (f_uu f_vv − f_uv²)/(1 + f_u² + f_v²)²
        let (u, v) = (0.3_f64, -0.4_f64);
        let (fu, fv) = (3.0 * u * u - 6.0 * u * v, -3.0 * u * u);
        let (fuu, fuv, fvv) = (6.0 * u - 6.0 * v, -6.0 * u, 0.0);
        let k = (fuu * fvv - fuv * fuv) / (1.0 + fu * fu + fv * fv).powi(2);
        close(
            gaussian_curvature(&Builtin::MonkeySaddle.jet(u, v)),
            k,
            1e-13,
        );
    }
}
