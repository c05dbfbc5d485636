//! The built-in surfaces: the paper's test surfaces (same formulas and domains
//! as the independent checker `mesh_quality.py`) and a few classic ones.

use std::f64::consts::PI;

use super::super::trig::{exp_lanes, sincos_lanes, sincos_wide_lanes};
use super::metric::MetricError;
use super::{
    Domain, Jet, ParametricMap, Scalar, Surface, SurfaceInfo, beltrami_of_graph,
    beltrami_one_by_one, graph_beltrami,
};

/// A surface of the built-in catalog.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Builtin {
    /// z = 0 on [0, 1]².
    Plane,
    /// z = u³ − 3u²v on [−1, 1]² (as printed in the paper).
    MonkeySaddle,
    /// z = ½ tanh(80 [1/16 − (u − ½)² − (v − ½)²]) on [0, 1]².
    Table,
    /// x = (4 + ½ sin 3v) cos u, y = (4 + ½ sin 3v) sin u, z = v on [0, 2π]², periodic in u.
    Corrugated,
    /// x = (cos v cos u, cos v sin u, sin v + u) on [0, 2π] × [−π/2, π/2].
    Corkscrew,
    /// The unit sphere, a band away from the poles: v ∈ [−π/3, π/3], periodic in u.
    Sphere,
    /// Torus with radii R = 2, r = ½ on [0, 2π]², periodic in u and v.
    Torus,
    /// The unit cylinder x = (cos u, sin u, v) on [0, 2π] × [0, 2], periodic in u.
    Cylinder,
}

const TORUS_R: f64 = 2.0;
const TORUS_RR: f64 = 0.5;
const TABLE_A: f64 = 0.5;

impl Builtin {
    pub const ALL: [Builtin; 8] = [
        Builtin::Plane,
        Builtin::MonkeySaddle,
        Builtin::Table,
        Builtin::Corrugated,
        Builtin::Corkscrew,
        Builtin::Sphere,
        Builtin::Torus,
        Builtin::Cylinder,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Builtin::Plane => "plane",
            Builtin::MonkeySaddle => "monkey_saddle",
            Builtin::Table => "table",
            Builtin::Corrugated => "corrugated",
            Builtin::Corkscrew => "corkscrew",
            Builtin::Sphere => "sphere",
            Builtin::Torus => "torus",
            Builtin::Cylinder => "cylinder",
        }
    }

    /// Looks a surface up by name (`-` and `_` are interchangeable).
    pub fn from_name(name: &str) -> Option<Builtin> {
        let name = name.replace('-', "_");
        Builtin::ALL.into_iter().find(|b| b.name() == name)
    }

    pub fn formula(self) -> &'static str {
        match self {
            Builtin::Plane => "x = (u, v, 0)",
            Builtin::MonkeySaddle => "x = (u, v, u^3 - 3 u^2 v)",
            Builtin::Table => "x = (u, v, 0.5 tanh(80 (1/16 - (u - 1/2)^2 - (v - 1/2)^2)))",
            Builtin::Corrugated => "x = ((4 + 0.5 sin 3v) cos u, (4 + 0.5 sin 3v) sin u, v)",
            Builtin::Corkscrew => "x = (cos v cos u, cos v sin u, sin v + u)",
            Builtin::Sphere => "x = (cos v cos u, cos v sin u, sin v)",
            Builtin::Torus => "x = ((2 + 0.5 cos v) cos u, (2 + 0.5 cos v) sin u, 0.5 sin v)",
            Builtin::Cylinder => "x = (cos u, sin u, v)",
        }
    }

    pub fn domain(self) -> Domain {
        match self {
            Builtin::Plane | Builtin::Table => Domain::new(0.0, 1.0, 0.0, 1.0),
            Builtin::MonkeySaddle => Domain::new(-1.0, 1.0, -1.0, 1.0),
            Builtin::Corrugated | Builtin::Torus => Domain::new(0.0, 2.0 * PI, 0.0, 2.0 * PI),
            Builtin::Corkscrew => Domain::new(0.0, 2.0 * PI, -PI / 2.0, PI / 2.0),
            Builtin::Sphere => Domain::new(0.0, 2.0 * PI, -PI / 3.0, PI / 3.0),
            Builtin::Cylinder => Domain::new(0.0, 2.0 * PI, 0.0, 2.0),
        }
    }

    pub fn periodic_flags(self) -> [bool; 2] {
        match self {
            Builtin::Corrugated | Builtin::Sphere | Builtin::Cylinder => [true, false],
            Builtin::Torus => [true, true],
            _ => [false, false],
        }
    }

    /// Graphs z = f(u, v).
    pub fn is_explicit(self) -> bool {
        matches!(
            self,
            Builtin::Plane | Builtin::MonkeySaddle | Builtin::Table
        )
    }
}

impl Builtin {
    /// x at N points: [`ParametricMap::eval`]'s formulas over `f64`, with
    /// the sines and cosines of [`sincos_wide_lanes`] for angles over a
    /// whole turn and of [`sincos_lanes`] for the latitudes in [−π/2, π/2]
    /// (both musl's bits), and the table's height from `table_heights`
    /// (musl's `exp`), the jet's own, not `eval`'s tanh.
    #[inline]
    fn positions_of<const N: usize>(self, u: &[f64; N], v: &[f64; N]) -> [[f64; 3]; N] {
        match self {
            Builtin::Corkscrew | Builtin::Sphere => {
                let ((su, cu), (sv, cv)) = (sincos_wide_lanes(u), sincos_lanes(v));
                let corkscrew = self == Builtin::Corkscrew;
                std::array::from_fn(|k| {
                    let z = if corkscrew { sv[k] + u[k] } else { sv[k] };
                    [cv[k] * cu[k], cv[k] * su[k], z]
                })
            }
            Builtin::Torus => {
                let ((su, cu), (sv, cv)) = (sincos_wide_lanes(u), sincos_wide_lanes(v));
                std::array::from_fn(|k| {
                    let r = cv[k] * TORUS_RR + TORUS_R;
                    [r * cu[k], r * su[k], sv[k] * TORUS_RR]
                })
            }
            Builtin::Corrugated => {
                let (su, cu) = sincos_wide_lanes(u);
                let (s3, _) = sincos_wide_lanes(&v.map(|v| v * 3.0));
                std::array::from_fn(|k| {
                    let r = s3[k] * 0.5 + 4.0;
                    [r * cu[k], r * su[k], v[k]]
                })
            }
            Builtin::Cylinder => {
                let (su, cu) = sincos_wide_lanes(u);
                std::array::from_fn(|k| [cu[k], su[k], v[k]])
            }
            // the height of the jet's closed form, not `eval`'s tanh
            Builtin::Table => {
                let z = table_heights(u, v);
                std::array::from_fn(|k| [u[k], v[k], z[k][0]])
            }
            Builtin::Plane | Builtin::MonkeySaddle => {
                std::array::from_fn(|k| self.eval(u[k], v[k]))
            }
        }
    }
}

impl ParametricMap for Builtin {
    fn eval<D: Scalar>(&self, u: D, v: D) -> [D; 3] {
        match self {
            Builtin::Plane => [u, v, D::zero()],
            Builtin::MonkeySaddle => [u, v, u * u * u - u * u * v * 3.0],
            Builtin::Table => {
                let du = u - 0.5;
                let dv = v - 0.5;
                let arg = (-(du * du) - dv * dv + 1.0 / 16.0) * 80.0;
                [u, v, arg.tanh() * TABLE_A]
            }
            Builtin::Corrugated => {
                let r = (v * 3.0).sin() * 0.5 + 4.0;
                [r * u.cos(), r * u.sin(), v]
            }
            Builtin::Corkscrew => [v.cos() * u.cos(), v.cos() * u.sin(), v.sin() + u],
            Builtin::Sphere => [v.cos() * u.cos(), v.cos() * u.sin(), v.sin()],
            Builtin::Torus => {
                let r = v.cos() * TORUS_RR + TORUS_R;
                [r * u.cos(), r * u.sin(), v.sin() * TORUS_RR]
            }
            Builtin::Cylinder => [u.cos(), u.sin(), v],
        }
    }
}

impl Surface for Builtin {
    fn domain(&self) -> Domain {
        Builtin::domain(*self)
    }
    fn periodic(&self) -> [bool; 2] {
        self.periodic_flags()
    }
    /// `eval` over `f64`, with musl's sines and cosines (the bits of
    /// `libm::sincos`, as in every closed form of the catalog) and the
    /// table's height from musl's `exp` as in its jet, so that a position
    /// is the same on every platform.
    fn position(&self, u: f64, v: f64) -> [f64; 3] {
        self.positions_of(&[u], &[v])[0]
    }
    /// Four nodes at a time through `Builtin::positions_of`, the rest one
    /// by one: the same bits as [`Surface::position`].
    fn positions(&self, uv: &[[f64; 2]], out: &mut [[f64; 3]]) {
        assert_eq!(uv.len(), out.len(), "one position a point");
        let mut chunks = uv.chunks_exact(4);
        let mut outs = out.chunks_exact_mut(4);
        for (p, o) in (&mut chunks).zip(&mut outs) {
            let u: [f64; 4] = std::array::from_fn(|k| p[k][0]);
            let v: [f64; 4] = std::array::from_fn(|k| p[k][1]);
            o.copy_from_slice(&self.positions_of(&u, &v));
        }
        for (p, o) in chunks.remainder().iter().zip(outs.into_remainder()) {
            *o = self.position(p[0], p[1]);
        }
    }
    /// Closed-form derivatives: each catalog surface is a product of a few
    /// elementary functions whose derivatives are written out here (one
    /// exponential, or one `sin`/`cos` pair per variable), about ten times cheaper
    /// than the three hyper-dual passes of [`jet_of`](super::jet_of) that user formulas use.
    /// The test `closed_form_jets_match_hyper_duals` checks both agree.
    /// Sines, cosines and exponentials are musl's, as in [`Surface::position`].
    fn jet(&self, u: f64, v: f64) -> Jet {
        closed_form_jet(*self, u, v)
    }
    /// Closed forms of Eq. 14 where the surface has them (the test
    /// `closed_form_beltrami_differentials_match_the_jet` checks each against
    /// the general form on the jet); the graphs use their height's closed-form
    /// derivatives in [`beltrami_of_graph`].
    ///
    /// Sines, cosines and exponentials here are musl's (the `libm` crate):
    /// within 1 ulp like glibc's, and faster, with no rounding-mode save
    /// and restore; the assembly asks for (F, G) at every quadrature point
    /// of every iteration.
    fn beltrami(&self, u: f64, v: f64) -> Result<[f64; 2], MetricError> {
        let fg = match self {
            // flat and isometric in (u, v)
            Builtin::Plane | Builtin::Cylinder => [0.0, 0.0],
            // h = 1, h_uu = 1 + cos²v, h_uv = cos v, h_vv = 1
            Builtin::Corkscrew => {
                let (sv, cv) = libm::sincos(v);
                corkscrew_beltrami(sv, cv)
            }
            // h_uu = cos²v, h_uv = 0, h_vv = 1, √h = cos v
            Builtin::Sphere => [0.0, -v.tan()],
            // h_uu = ρ², h_uv = 0, h_vv = r², √h = r ρ, ρ = R + r cos v
            Builtin::Torus => {
                let (sv, cv) = libm::sincos(v);
                torus_beltrami(sv, cv)
            }
            // ρ = 4 + ½ sin 3v: h_uu = ρ², h_uv = 0, h_vv = 1 + ρ'², √h = ρ s
            // with s² = 1 + ρ'²: G = ρ' (s² − ρ ρ'') / (ρ s⁴)
            Builtin::Corrugated => {
                let (s3, c3) = libm::sincos(3.0 * v);
                let (r, rv, rvv) = (4.0 + 0.5 * s3, 1.5 * c3, -4.5 * s3);
                let s2 = 1.0 + rv * rv;
                [0.0, rv * (s2 - r * rvv) / (r * s2 * s2)]
            }
            Builtin::MonkeySaddle => beltrami_of_graph(&self.jet(u, v)),
            Builtin::Table => {
                let [_, zu, zv, zuu, zuv, zvv] = table_height(u, v);
                graph_beltrami(zu, zv, zuu, zuv, zvv)
            }
        };
        if fg.iter().all(|x| x.is_finite()) {
            Ok(fg)
        } else {
            Err(MetricError::NotFinite { u, v })
        }
    }
    /// The corkscrew's and the torus's (F, G) depend on sin v and cos v
    /// alone: four points at a time take them from `trig::sincos_lanes`, the
    /// bits of `libm::sincos` without its branches and call, and so the
    /// bits of [`Surface::beltrami`] (the test
    /// `beltrami_points_are_beltrami_to_the_bit` holds it). The table's
    /// come four at a time from its heights' lanes (`table_heights`, with
    /// `trig::exp_lanes`). Every other surface, and the points left over,
    /// go one by one.
    fn beltrami_points(
        &self,
        points: &[[f64; 2]],
        out: &mut [[f64; 2]],
    ) -> Result<(), MetricError> {
        assert_eq!(points.len(), out.len(), "one (F, G) a point");
        let mut done = 0;
        if matches!(self, Builtin::Corkscrew | Builtin::Torus | Builtin::Table) {
            for (p, o) in points.chunks_exact(4).zip(out.chunks_exact_mut(4)) {
                let v: [f64; 4] = std::array::from_fn(|k| p[k][1]);
                if *self == Builtin::Table {
                    let u: [f64; 4] = std::array::from_fn(|k| p[k][0]);
                    let z = table_heights(&u, &v);
                    for k in 0..4 {
                        let [_, zu, zv, zuu, zuv, zvv] = z[k];
                        o[k] = graph_beltrami(zu, zv, zuu, zuv, zvv);
                    }
                } else {
                    let (sv, cv) = sincos_lanes(&v);
                    for k in 0..4 {
                        o[k] = if *self == Builtin::Corkscrew {
                            corkscrew_beltrami(sv[k], cv[k])
                        } else {
                            torus_beltrami(sv[k], cv[k])
                        };
                    }
                }
                if let Some(k) = (0..4).find(|&k| !o[k].iter().all(|x| x.is_finite())) {
                    return Err(MetricError::NotFinite {
                        u: p[k][0],
                        v: p[k][1],
                    });
                }
                done += 4;
            }
        }
        beltrami_one_by_one(self, &points[done..], &mut out[done..])
    }
    fn info(&self) -> SurfaceInfo {
        let [pu, pv] = self.periodic_flags();
        SurfaceInfo {
            name: self.name().to_string(),
            formula: self.formula().to_string(),
            domain: Builtin::domain(*self).as_array(),
            periodic_u: pu,
            periodic_v: pv,
            explicit: self.is_explicit(),
        }
    }
}

/// The table's height z = a tanh s, s = 80 (1/16 − du² − dv²), and its
/// derivatives [z, z_u, z_v, z_uu, z_uv, z_vv].
#[inline]
fn table_height(u: f64, v: f64) -> [f64; 6] {
    table_heights(&[u], &[v])[0]
}

/// [`table_height`] at N points, the exponentials four at a time from
/// `trig::exp_lanes` (the bits of `libm::exp`), the divisions side by side.
///
/// tanh s and sech² s come from one exponential e = e^{−2|s|}, accurate
/// where tanh saturates (1 − tanh² would cancel there):
/// tanh |s| = (1 − e)/(1 + e), sech² s = 4e/(1 + e)². Near the rim
/// (2|s| ≤ 1) 1 − e would cancel, so there m = e − 1 comes from
/// `libm::expm1`: tanh |s| = −m/(2 + m), sech² s = 4(1 + m)/(2 + m)².
/// Both are num/den and 4q/den², so the lanes share the arithmetic.
/// Inlined always, so that a caller that wants the height alone (the
/// positions) leaves the derivatives and their division out.
#[inline(always)]
fn table_heights<const N: usize>(u: &[f64; N], v: &[f64; N]) -> [[f64; 6]; N] {
    let (du, dv): ([f64; N], [f64; N]) = (u.map(|u| u - 0.5), v.map(|v| v - 0.5));
    let s: [f64; N] = std::array::from_fn(|k| 80.0 * (1.0 / 16.0 - du[k] * du[k] - dv[k] * dv[k]));
    let a2 = s.map(|s| 2.0 * s.abs());
    let e = exp_lanes(&a2.map(|a| -a));
    let (mut num, mut q, mut den) = (e.map(|e| 1.0 - e), e, e.map(|e| 1.0 + e));
    // the rim, 2|s| ≤ 1 (a NaN lane stays on exp's side, and NaN)
    for k in 0..N {
        if a2[k] <= 1.0 {
            let m = libm::expm1(-a2[k]);
            (num[k], q[k], den[k]) = (-m, 1.0 + m, 2.0 + m);
        }
    }
    std::array::from_fn(|k| {
        let t = (num[k] / den[k]).copysign(s[k]);
        let t1 = 4.0 * q[k] / (den[k] * den[k]);
        table_derivatives(t, t1, du[k], dv[k])
    })
}

/// [z, z_u, z_v, z_uu, z_uv, z_vv] of the table from t = tanh s and
/// t1 = sech² s (so tanh' = t1, tanh'' = −2 t t1) by the chain rule through
/// s = 80 (1/16 − du² − dv²), s_u = −160 du, s_v = −160 dv, s_uu = s_vv = −160.
#[inline(always)]
fn table_derivatives(t: f64, t1: f64, du: f64, dv: f64) -> [f64; 6] {
    let t2 = -2.0 * t * t1;
    let (su, sv, sss) = (-160.0 * du, -160.0 * dv, -160.0);
    [
        TABLE_A * t,
        TABLE_A * t1 * su,
        TABLE_A * t1 * sv,
        TABLE_A * (t2 * su * su + t1 * sss),
        TABLE_A * t2 * su * sv,
        TABLE_A * (t2 * sv * sv + t1 * sss),
    ]
}

/// x and its first and second derivatives for a catalog surface, by hand.
fn closed_form_jet(b: Builtin, u: f64, v: f64) -> Jet {
    const O: [f64; 3] = [0.0; 3];
    match b {
        Builtin::Plane => Jet {
            x: [u, v, 0.0],
            xu: [1.0, 0.0, 0.0],
            xv: [0.0, 1.0, 0.0],
            xuu: O,
            xuv: O,
            xvv: O,
        },
        Builtin::MonkeySaddle => Jet {
            x: [u, v, u * u * u - 3.0 * u * u * v],
            xu: [1.0, 0.0, 3.0 * u * u - 6.0 * u * v],
            xv: [0.0, 1.0, -3.0 * u * u],
            xuu: [0.0, 0.0, 6.0 * u - 6.0 * v],
            xuv: [0.0, 0.0, -6.0 * u],
            xvv: O,
        },
        Builtin::Table => {
            let [z, zu, zv, zuu, zuv, zvv] = table_height(u, v);
            Jet {
                x: [u, v, z],
                xu: [1.0, 0.0, zu],
                xv: [0.0, 1.0, zv],
                xuu: [0.0, 0.0, zuu],
                xuv: [0.0, 0.0, zuv],
                xvv: [0.0, 0.0, zvv],
            }
        }
        Builtin::Corrugated => {
            let (su, cu) = libm::sincos(u);
            let (s3, c3) = libm::sincos(3.0 * v);
            let (r, rv, rvv) = (4.0 + 0.5 * s3, 1.5 * c3, -4.5 * s3);
            Jet {
                x: [r * cu, r * su, v],
                xu: [-r * su, r * cu, 0.0],
                xv: [rv * cu, rv * su, 1.0],
                xuu: [-r * cu, -r * su, 0.0],
                xuv: [-rv * su, rv * cu, 0.0],
                xvv: [rvv * cu, rvv * su, 0.0],
            }
        }
        Builtin::Corkscrew | Builtin::Sphere => {
            let (su, cu) = libm::sincos(u);
            let (sv, cv) = libm::sincos(v);
            let corkscrew = b == Builtin::Corkscrew;
            Jet {
                x: [cv * cu, cv * su, if corkscrew { sv + u } else { sv }],
                xu: [-cv * su, cv * cu, if corkscrew { 1.0 } else { 0.0 }],
                xv: [-sv * cu, -sv * su, cv],
                xuu: [-cv * cu, -cv * su, 0.0],
                xuv: [sv * su, -sv * cu, 0.0],
                xvv: [-cv * cu, -cv * su, -sv],
            }
        }
        Builtin::Torus => {
            let (su, cu) = libm::sincos(u);
            let (sv, cv) = libm::sincos(v);
            let (r, rv, rvv) = (TORUS_RR * cv + TORUS_R, -TORUS_RR * sv, -TORUS_RR * cv);
            Jet {
                x: [r * cu, r * su, TORUS_RR * sv],
                xu: [-r * su, r * cu, 0.0],
                xv: [rv * cu, rv * su, TORUS_RR * cv],
                xuu: [-r * cu, -r * su, 0.0],
                xuv: [-rv * su, rv * cu, 0.0],
                xvv: [rvv * cu, rvv * su, -TORUS_RR * sv],
            }
        }
        Builtin::Cylinder => {
            let (su, cu) = libm::sincos(u);
            Jet {
                x: [cu, su, v],
                xu: [-su, cu, 0.0],
                xv: [0.0, 0.0, 1.0],
                xuu: [-cu, -su, 0.0],
                xuv: O,
                xvv: O,
            }
        }
    }
}

/// The corkscrew's (F, G) of Eq. 14 from sin v and cos v (h = 1,
/// h_uu = 1 + cos²v, h_uv = cos v, h_vv = 1).
#[inline]
fn corkscrew_beltrami(sv: f64, cv: f64) -> [f64; 2] {
    [sv, -2.0 * sv * cv]
}

/// The torus's (F, G) of Eq. 14 from sin v and cos v (ρ = R + r cos v).
#[inline]
fn torus_beltrami(sv: f64, cv: f64) -> [f64; 2] {
    [0.0, -sv / (TORUS_RR * (TORUS_R + TORUS_RR * cv))]
}

/// The whole built-in catalog, for listings.
pub fn catalog() -> Vec<SurfaceInfo> {
    Builtin::ALL.iter().map(|b| b.info()).collect()
}

#[cfg(test)]
mod tests {
    use super::super::jet_of;
    use super::*;

    #[test]
    fn names_round_trip() {
        for b in Builtin::ALL {
            assert_eq!(Builtin::from_name(b.name()), Some(b));
        }
        assert_eq!(
            Builtin::from_name("monkey-saddle"),
            Some(Builtin::MonkeySaddle)
        );
        assert_eq!(Builtin::from_name("klein_bottle"), None);
    }

    /// The batched (F, G) of every catalog surface are its point-by-point
    /// ones to the bit, over a grid of each domain and its edges (an odd
    /// count of points, so some go one by one after the batches of four).
    #[test]
    fn beltrami_points_are_beltrami_to_the_bit() {
        for b in Builtin::ALL {
            // 37 × 37 points: an odd count, so some go one by one after the batches
            let points: Vec<[f64; 2]> = b
                .domain()
                .grid(36)
                .map(|(u, v)| [u, v])
                // stay off the sphere's poles, where tan v is unbounded
                .filter(|p| b != Builtin::Sphere || p[1].abs() < 1.5)
                .collect();
            let mut out = vec![[0.0; 2]; points.len()];
            b.beltrami_points(&points, &mut out).unwrap();
            for (p, o) in points.iter().zip(&out) {
                let e = b.beltrami(p[0], p[1]).unwrap();
                assert_eq!(
                    o.map(f64::to_bits),
                    e.map(f64::to_bits),
                    "{} at {p:?}",
                    b.name()
                );
            }
        }
    }

    /// Batched positions are the point-by-point ones to the bit, both are
    /// `eval`'s formula (with the platform's sines and tanh) to an ulp or
    /// two, and the jets hold the same x.
    #[test]
    fn positions_are_position_to_the_bit() {
        for b in Builtin::ALL {
            let uv: Vec<[f64; 2]> = b.domain().grid(40).map(|(u, v)| [u, v]).collect();
            let mut out = vec![[0.0; 3]; uv.len()];
            b.positions(&uv, &mut out);
            for (p, o) in uv.iter().zip(&out) {
                let x = b.position(p[0], p[1]);
                assert_eq!(
                    o.map(f64::to_bits),
                    x.map(f64::to_bits),
                    "{} at {p:?}",
                    b.name()
                );
                let e = b.eval(p[0], p[1]);
                for c in 0..3 {
                    assert!((x[c] - e[c]).abs() <= 4.0 * f64::EPSILON * e[c].abs().max(1.0));
                }
                // the jets hold the same x (the monkey saddle's height is
                // summed in another order there)
                if b != Builtin::MonkeySaddle {
                    assert_eq!(b.jet(p[0], p[1]).x.map(f64::to_bits), x.map(f64::to_bits));
                }
            }
        }
    }

    #[test]
    fn corkscrew_matches_formula() {
        let (u, v) = (1.1_f64, 0.4_f64);
        let x = Builtin::Corkscrew.position(u, v);
        assert!((x[0] - v.cos() * u.cos()).abs() < 1e-15);
        assert!((x[2] - (v.sin() + u)).abs() < 1e-15);
        let j = Builtin::Corkscrew.jet(u, v);
        // x_u = (-cos v sin u, cos v cos u, 1)
        assert!((j.xu[0] + v.cos() * u.sin()).abs() < 1e-15);
        assert!((j.xu[2] - 1.0).abs() < 1e-15);
        // x_vv = (-cos v cos u, -cos v sin u, -sin v)
        assert!((j.xvv[2] + v.sin()).abs() < 1e-15);
    }

    /// The table's heights at four points at a time are the scalar
    /// formula for tanh and sech² with libm's `exp` and `expm1` to the bit, over the domain
    /// and densely across the rim (2|s| ≤ 1, where expm1 takes over), the
    /// lanes mixing both sides of it.
    #[test]
    fn table_heights_are_the_scalar_formula_to_the_bit() {
        let scalar = |u: f64, v: f64| -> [f64; 6] {
            let (du, dv) = (u - 0.5, v - 0.5);
            let s = 80.0 * (1.0 / 16.0 - du * du - dv * dv);
            let a2 = 2.0 * s.abs();
            let (t, t1) = if a2 > 1.0 {
                let e = libm::exp(-a2);
                ((1.0 - e) / (1.0 + e), 4.0 * e / ((1.0 + e) * (1.0 + e)))
            } else {
                let m = libm::expm1(-a2);
                (-m / (2.0 + m), 4.0 * (1.0 + m) / ((2.0 + m) * (2.0 + m)))
            };
            table_derivatives(t.copysign(s), t1, du, dv)
        };
        let mut points: Vec<[f64; 2]> = Builtin::Table
            .domain()
            .grid(200)
            .map(|(u, v)| [u, v])
            .collect();
        // radii across the rim r = ¼ (s = 0), where 2|s| ≤ 1 for |r − ¼| ≲ 1/80
        for i in 0..4001 {
            let r = 0.25 + (i as f64 - 2000.0) * 1e-5;
            let phi = i as f64 * 0.7;
            points.push([0.5 + r * phi.cos(), 0.5 + r * phi.sin()]);
        }
        let rim = points
            .iter()
            .filter(|p| {
                let s = 80.0 * (1.0 / 16.0 - (p[0] - 0.5).powi(2) - (p[1] - 0.5).powi(2));
                2.0 * s.abs() <= 1.0
            })
            .count();
        assert!(rim > 1000, "the sweep crosses the rim ({rim} points)");
        for p in points.chunks_exact(4) {
            let u: [f64; 4] = std::array::from_fn(|k| p[k][0]);
            let v: [f64; 4] = std::array::from_fn(|k| p[k][1]);
            let got = table_heights(&u, &v);
            for k in 0..4 {
                assert_eq!(
                    got[k].map(f64::to_bits),
                    scalar(u[k], v[k]).map(f64::to_bits),
                    "table at ({}, {})",
                    u[k],
                    v[k]
                );
            }
        }
    }

    #[test]
    fn table_height_gradient_is_exact() {
        let (u, v) = (0.62_f64, 0.41_f64);
        let g = super::super::height_gradient(&Builtin::Table.jet(u, v));
        let arg = 80.0 * (1.0 / 16.0 - (u - 0.5).powi(2) - (v - 0.5).powi(2));
        let sech2 = 1.0 / arg.cosh().powi(2);
        assert!((g[0] - 0.5 * sech2 * 80.0 * -2.0 * (u - 0.5)).abs() < 1e-12);
        assert!((g[1] - 0.5 * sech2 * 80.0 * -2.0 * (v - 0.5)).abs() < 1e-12);
    }

    /// The hand-written jets agree with three hyper-dual passes over the
    /// same formula (`eval`), on a grid over each domain.
    #[test]
    fn closed_form_jets_match_hyper_duals() {
        for b in Builtin::ALL {
            for (u, v) in b.domain().grid(12) {
                let (got, want) = (b.jet(u, v), jet_of(&b, u, v));
                let parts = |j: &Jet| [j.x, j.xu, j.xv, j.xuu, j.xuv, j.xvv];
                for (k, (g, w)) in parts(&got).iter().zip(parts(&want)).enumerate() {
                    for c in 0..3 {
                        // hyper-duals lose ~1e-12 where tanh saturates (1 − tanh²)
                        let tol = 1e-10 * w[c].abs().max(1.0);
                        assert!(
                            (g[c] - w[c]).abs() <= tol,
                            "{} at ({u}, {v}), part {k}[{c}]: {} vs {}",
                            b.name(),
                            g[c],
                            w[c]
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn every_builtin_is_regular_on_its_domain() {
        for b in Builtin::ALL {
            super::super::check_regular(&b, 33).unwrap_or_else(|e| panic!("{}: {e}", b.name()));
        }
    }
}
