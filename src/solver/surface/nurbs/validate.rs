//! The checks of a NURBS patch: each field of the spec, with the field and
//! index of the first fault ([`spec`]); then, on the built patch, that a
//! declared-periodic patch closes and that the patch is finite and regular
//! (h = det h_ij > 0) at sample points in every knot span ([`surface`]).

use super::{MAX_CONTROL_POINTS, MAX_DEGREE, NurbsSpec, NurbsSurface};
use crate::solver::metric::FirstFundamentalForm;
use crate::solver::surface::{Surface, SurfaceError, check_regular};

/// Sample points a knot span, along u and along v: at the span's start and
/// at ¼, ½ and ¾ of its width (the domain's upper end is added once).
const SAMPLES_PER_SPAN: usize = 4;

/// The uniform grid of [`check_regular`], on top of the span samples.
const CHECK_GRID: usize = 17;

/// Tangents closer to parallel than this (sin² of their angle) make the
/// patch degenerate: below it h = h_uu h_vv − h_uv² is rounding.
const MIN_SIN2_ANGLE: f64 = 1e-12;

/// The smallest area element √h = |x_u × x_v|, as a fraction of the patch's
/// own scale (its size squared over the domain's area).
const MIN_RELATIVE_AREA: f64 = 1e-12;

/// How far apart (relative to the patch's size) the two sides of a periodic
/// patch may be and still count as closed.
const CLOSURE_TOLERANCE: f64 = 1e-9;

fn fault(field: impl Into<String>, message: impl Into<String>) -> SurfaceError {
    SurfaceError::Nurbs {
        field: field.into(),
        message: message.into(),
    }
}

/// Every field of `spec`: degrees, the control net's shape, size and
/// values, the weights, the knot vectors; the first fault found.
pub(super) fn spec(spec: &NurbsSpec) -> Result<(), SurfaceError> {
    for (k, &d) in spec.degree.iter().enumerate() {
        if !(1..=MAX_DEGREE).contains(&d) {
            return Err(fault(
                format!("degree[{k}]"),
                format!("the degree {d} is out of range: degrees are 1 to {MAX_DEGREE}"),
            ));
        }
    }
    let [p, q] = spec.degree;
    let (nu, nv) = net_shape(&spec.control_points, p, q)?;
    for (i, row) in spec.control_points.iter().enumerate() {
        for (j, x) in row.iter().enumerate() {
            if !x.iter().all(|c| c.is_finite()) {
                return Err(fault(
                    format!("control_points[{i}][{j}]"),
                    format!("the point {x:?} is not finite"),
                ));
            }
        }
    }
    if let Some(weights) = &spec.weights {
        check_weights(weights, &spec.control_points, nu, nv)?;
    }
    knot_vector("knots_u", &spec.knots_u, p, nu, "rows of control points")?;
    knot_vector("knots_v", &spec.knots_v, q, nv, "control points a row")?;
    Ok(())
}

/// The net's rows and columns [n_u, n_v]: rectangular, within
/// [`MAX_CONTROL_POINTS`], and at least degree + 1 each way.
fn net_shape(net: &[Vec<[f64; 3]>], p: usize, q: usize) -> Result<(usize, usize), SurfaceError> {
    let Some(first) = net.first() else {
        return Err(fault("control_points", "the control net has no rows"));
    };
    let (nu, nv) = (net.len(), first.len());
    if let Some((i, row)) = net.iter().enumerate().find(|(_, r)| r.len() != nv) {
        return Err(fault(
            format!("control_points[{i}]"),
            format!(
                "the row has {} points and row 0 has {nv}: the net must be rectangular",
                row.len()
            ),
        ));
    }
    if nu.saturating_mul(nv) > MAX_CONTROL_POINTS {
        return Err(fault(
            "control_points",
            format!("{nu} × {nv} control points, more than the limit of {MAX_CONTROL_POINTS}"),
        ));
    }
    if nu <= p {
        return Err(fault(
            "control_points",
            format!("{nu} rows: degree {p} in u needs at least {} rows", p + 1),
        ));
    }
    if nv <= q {
        return Err(fault(
            "control_points",
            format!(
                "{nv} points a row: degree {q} in v needs at least {} a row",
                q + 1
            ),
        ));
    }
    Ok((nu, nv))
}

/// Weights of the net's shape, positive and finite, with every w·P finite.
fn check_weights(
    weights: &[Vec<f64>],
    net: &[Vec<[f64; 3]>],
    nu: usize,
    nv: usize,
) -> Result<(), SurfaceError> {
    if weights.len() != nu {
        return Err(fault(
            "weights",
            format!(
                "{} rows of weights, the control net has {nu}",
                weights.len()
            ),
        ));
    }
    for (i, row) in weights.iter().enumerate() {
        if row.len() != nv {
            return Err(fault(
                format!("weights[{i}]"),
                format!(
                    "{} weights, the control net's rows have {nv} points",
                    row.len()
                ),
            ));
        }
        for (j, &w) in row.iter().enumerate() {
            if !(w > 0.0 && w.is_finite()) {
                return Err(fault(
                    format!("weights[{i}][{j}]"),
                    format!("the weight {w} must be positive and finite"),
                ));
            }
            if !net[i][j].iter().all(|c| (w * c).is_finite()) {
                return Err(fault(
                    format!("weights[{i}][{j}]"),
                    format!(
                        "the weight {w} times the control point {:?} overflows",
                        net[i][j]
                    ),
                ));
            }
        }
    }
    Ok(())
}

/// One knot vector of degree `p` for `n` control points: n + p + 1 finite,
/// non-decreasing knots, a non-empty domain `[knots[p], knots[n]]` of finite
/// width, knots repeated at most p times inside the domain (the patch stays
/// continuous) and at most p + 1 times anywhere.
fn knot_vector(
    field: &str,
    knots: &[f64],
    p: usize,
    n: usize,
    what: &str,
) -> Result<(), SurfaceError> {
    let want = n + p + 1;
    if knots.len() != want {
        return Err(fault(
            field,
            format!(
                "{} knots, but degree {p} and {n} {what} need {want}",
                knots.len()
            ),
        ));
    }
    if let Some((i, k)) = knots.iter().enumerate().find(|(_, k)| !k.is_finite()) {
        return Err(fault(
            format!("{field}[{i}]"),
            format!("the knot {k} is not finite"),
        ));
    }
    if let Some(i) = (1..knots.len()).find(|&i| knots[i] < knots[i - 1]) {
        return Err(fault(
            format!("{field}[{i}]"),
            format!(
                "the knot {} is less than {field}[{}] = {}: knots must be non-decreasing",
                knots[i],
                i - 1,
                knots[i - 1]
            ),
        ));
    }
    let (a, b) = (knots[p], knots[n]);
    if a >= b {
        return Err(fault(
            field,
            format!("the domain [{field}[{p}], {field}[{n}]] = [{a}, {b}] is empty"),
        ));
    }
    if !(b - a).is_finite() {
        return Err(fault(
            field,
            format!("the domain [{a}, {b}] is too wide to compute with"),
        ));
    }
    let mut start = 0;
    while start < knots.len() {
        let k = knots[start];
        let end = start + knots[start..].iter().take_while(|&&x| x == k).count();
        let m = end - start;
        let range = format!("{field}[{start}..{end}]");
        if a < k && k < b && m > p {
            return Err(fault(
                range,
                format!(
                    "the interior knot {k} is repeated {m} times: at most {p} (the degree) \
                     keep the patch continuous"
                ),
            ));
        }
        if m > p + 1 {
            return Err(fault(
                range,
                format!(
                    "the knot {k} is repeated {m} times, more than {} (degree + 1)",
                    p + 1
                ),
            ));
        }
        start = end;
    }
    Ok(())
}

/// The sample parameters along one knot vector: [`SAMPLES_PER_SPAN`] in
/// each non-empty span of the domain, and the domain's upper end.
fn span_samples(knots: &[f64], p: usize, n: usize) -> Vec<f64> {
    let mut out = Vec::new();
    for s in p..n {
        let (k0, k1) = (knots[s], knots[s + 1]);
        if k0 < k1 {
            out.extend(
                (0..SAMPLES_PER_SPAN).map(|f| k0 + (k1 - k0) * f as f64 / SAMPLES_PER_SPAN as f64),
            );
        }
    }
    out.push(knots[n]);
    out
}

/// The diagonal of the control net's bounding box: the patch lies in the
/// net's convex hull (the weights are positive), so this bounds its size.
fn net_size(spec: &NurbsSpec) -> f64 {
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for x in spec.control_points.iter().flatten() {
        for c in 0..3 {
            lo[c] = lo[c].min(x[c]);
            hi[c] = hi[c].max(x[c]);
        }
    }
    (0..3).map(|c| (hi[c] - lo[c]).powi(2)).sum::<f64>().sqrt()
}

/// The built patch: closed where declared periodic, then finite and regular
/// at the span samples and on the [`check_regular`] grid.
pub(super) fn surface(surface: &NurbsSurface, spec: &NurbsSpec) -> Result<(), SurfaceError> {
    let [p, q] = spec.degree;
    let [nu, nv] = surface.control_net_size();
    let us = span_samples(&spec.knots_u, p, nu);
    let vs = span_samples(&spec.knots_v, q, nv);
    let size = net_size(spec);
    let d = surface.domain();
    if spec.periodic_u {
        closes(surface, "u", size, &vs, |v| ([d.u0, v], [d.u1, v]))?;
    }
    if spec.periodic_v {
        closes(surface, "v", size, &us, |u| ([u, d.v0], [u, d.v1]))?;
    }
    let min_area = MIN_RELATIVE_AREA * size * size / (d.width() * d.height());
    for &u in &us {
        for &v in &vs {
            let jet = surface.jet(u, v);
            let all = [jet.x, jet.xu, jet.xv, jet.xuu, jet.xuv, jet.xvv];
            if all.iter().flatten().any(|c| !c.is_finite()) {
                return Err(SurfaceError::NotFinite { u, v });
            }
            let h = FirstFundamentalForm::from_jet(&jet);
            // finite, checked above
            let parallel = h.det <= MIN_SIN2_ANGLE * h.huu * h.hvv;
            if parallel || h.det.sqrt() <= min_area {
                return Err(fault(
                    "control_points",
                    format!(
                        "the patch is degenerate at (u, v) = ({u}, {v}): h = det h_ij = {:e}, \
                         x_u × x_v vanishes there (a collapsed edge or parallel tangents)",
                        h.det
                    ),
                ));
            }
        }
    }
    check_regular(surface, CHECK_GRID)
}

/// That x(a) and x(b) agree within [`CLOSURE_TOLERANCE`] of the patch's
/// size for each pair `ends(t)` across the seam in `direction`.
fn closes(
    surface: &NurbsSurface,
    direction: &str,
    size: f64,
    along: &[f64],
    ends: impl Fn(f64) -> ([f64; 2], [f64; 2]),
) -> Result<(), SurfaceError> {
    let other = if direction == "u" { "v" } else { "u" };
    for &t in along {
        let (a, b) = ends(t);
        let (xa, xb) = (surface.position(a[0], a[1]), surface.position(b[0], b[1]));
        let gap = (0..3).map(|c| (xa[c] - xb[c]).powi(2)).sum::<f64>().sqrt();
        if gap.is_nan() || gap > CLOSURE_TOLERANCE * size {
            return Err(fault(
                format!("periodic_{direction}"),
                format!(
                    "the patch does not close in {direction}: x = {xa:?} at ({}, {}) and \
                     {xb:?} at ({}, {}) are {gap:e} apart at {other} = {t}, more than \
                     {CLOSURE_TOLERANCE:e} of the patch's size {size}",
                    a[0], a[1], b[0], b[1]
                ),
            ));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A clamped, uniform `nu × nv` sheet of degree `p × q` over [0, 1]²,
    /// gently curved: valid as it stands.
    fn sheet(p: usize, q: usize, nu: usize, nv: usize) -> NurbsSpec {
        let clamped = |p: usize, n: usize| {
            let spans = n - p;
            let mut k = vec![0.0; p];
            k.extend((0..=spans).map(|s| s as f64 / spans as f64));
            k.extend(vec![1.0; p]);
            k
        };
        NurbsSpec {
            degree: [p, q],
            knots_u: clamped(p, nu),
            knots_v: clamped(q, nv),
            control_points: (0..nu)
                .map(|i| {
                    (0..nv)
                        .map(|j| {
                            let (x, y) = (i as f64 / (nu - 1) as f64, j as f64 / (nv - 1) as f64);
                            [x, y, 0.2 * (3.0 * x + 2.0 * y).sin()]
                        })
                        .collect()
                })
                .collect(),
            weights: None,
            periodic_u: false,
            periodic_v: false,
        }
    }

    /// The fault `spec` is rejected with: its field and message.
    fn fault_of(spec: &NurbsSpec) -> (String, String) {
        match spec.build() {
            Err(SurfaceError::Nurbs { field, message }) => (field, message),
            Err(other) => panic!("not a nurbs fault: {other}"),
            Ok(s) => panic!("accepted: {}", s.info().formula),
        }
    }

    fn assert_fault(spec: &NurbsSpec, field: &str, words: &str) {
        let (f, message) = fault_of(spec);
        assert_eq!(f, field, "{message}");
        assert!(message.contains(words), "'{words}' not in: {message}");
    }

    #[test]
    fn a_valid_sheet_builds() {
        let s = sheet(3, 2, 6, 5).build().unwrap();
        assert_eq!(s.degree(), [3, 2]);
        assert_eq!(s.control_net_size(), [6, 5]);
        assert_eq!(s.domain().as_array(), [0.0, 1.0, 0.0, 1.0]);
    }

    #[test]
    fn degrees_out_of_range_are_named() {
        let mut s = sheet(3, 2, 6, 5);
        s.degree = [0, 2];
        assert_fault(&s, "degree[0]", "degree 0 is out of range");
        s.degree = [3, MAX_DEGREE + 1];
        assert_fault(&s, "degree[1]", "degrees are 1 to 10");
    }

    #[test]
    fn the_net_must_be_rectangular_finite_and_large_enough() {
        let mut s = sheet(3, 2, 6, 5);
        s.control_points[2].pop();
        assert_fault(
            &s,
            "control_points[2]",
            "the row has 4 points and row 0 has 5",
        );
        let mut s = sheet(3, 2, 6, 5);
        s.control_points[1][3][2] = f64::NAN;
        assert_fault(&s, "control_points[1][3]", "is not finite");
        let mut s = sheet(3, 2, 6, 5);
        s.control_points.clear();
        assert_fault(&s, "control_points", "no rows");
        let mut s = sheet(3, 2, 6, 5);
        s.degree = [3, 5];
        assert_fault(&s, "control_points", "degree 5 in v needs at least 6");
        let mut s = sheet(1, 1, 2, 2);
        s.control_points = vec![vec![[0.0; 3]; 256]; 257];
        assert_fault(
            &s,
            "control_points",
            "257 × 256 control points, more than the limit of 65536",
        );
    }

    #[test]
    fn weights_must_be_positive_finite_and_of_the_net_shape() {
        let with = |weights: Vec<Vec<f64>>| NurbsSpec {
            weights: Some(weights),
            ..sheet(2, 2, 4, 3)
        };
        let ones = || vec![vec![1.0; 3]; 4];
        assert!(with(ones()).build().unwrap().is_rational());
        for bad in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            let mut w = ones();
            w[2][1] = bad;
            assert_fault(&with(w), "weights[2][1]", "must be positive and finite");
        }
        let mut w = ones();
        w.pop();
        assert_fault(
            &with(w),
            "weights",
            "3 rows of weights, the control net has 4",
        );
        let mut w = ones();
        w[1].push(1.0);
        assert_fault(&with(w), "weights[1]", "4 weights");
        let mut w = ones();
        w[0][0] = 1e300;
        let mut s = with(w);
        s.control_points[0][0] = [1e10, 0.0, 0.0];
        assert_fault(&s, "weights[0][0]", "overflows");
    }

    #[test]
    fn knot_vectors_are_checked_field_by_field() {
        let mut s = sheet(3, 2, 6, 5);
        s.knots_u.pop();
        assert_fault(
            &s,
            "knots_u",
            "9 knots, but degree 3 and 6 rows of control points need 10",
        );
        let mut s = sheet(3, 2, 6, 5);
        s.knots_v.push(1.0);
        assert_fault(
            &s,
            "knots_v",
            "9 knots, but degree 2 and 5 control points a row need 8",
        );
        let mut s = sheet(3, 2, 6, 5);
        s.knots_u[5] = 0.1; // after 0.333…
        assert_fault(&s, "knots_u[5]", "less than knots_u[4]");
        let mut s = sheet(3, 2, 6, 5);
        s.knots_v[3] = f64::NAN;
        assert_fault(&s, "knots_v[3]", "not finite");
        let mut s = sheet(2, 2, 3, 3);
        s.knots_u = vec![0.0; 6];
        assert_fault(
            &s,
            "knots_u",
            "the domain [knots_u[2], knots_u[3]] = [0, 0] is empty",
        );
        let mut s = sheet(2, 2, 6, 3);
        s.knots_u = vec![0.0, 0.0, 0.0, 0.5, 0.5, 0.5, 1.0, 1.0, 1.0];
        assert_fault(
            &s,
            "knots_u[3..6]",
            "the interior knot 0.5 is repeated 3 times",
        );
        let mut s = sheet(2, 2, 4, 3);
        s.knots_u = vec![0.0, 0.0, 0.0, 0.0, 1.0, 1.0, 1.0];
        assert_fault(&s, "knots_u[0..4]", "repeated 4 times, more than 3");
        let mut s = sheet(2, 2, 3, 3);
        s.knots_v = vec![-1e308, -1e308, -1e308, 1e308, 1e308, 1e308];
        assert_fault(&s, "knots_v", "too wide");
        // p repeats inside the domain are allowed: a crease, finite either side
        let mut s = sheet(2, 2, 5, 3);
        s.knots_u = vec![0.0, 0.0, 0.0, 0.5, 0.5, 1.0, 1.0, 1.0];
        assert!(s.build().is_ok());
    }

    #[test]
    fn a_degenerate_patch_is_named_where() {
        // the first row collapsed to a point: x_v = 0 all along u = 0
        let mut s = sheet(2, 2, 4, 3);
        s.control_points[0] = vec![[0.0, 0.5, 0.0]; 3];
        let (field, message) = fault_of(&s);
        assert_eq!(field, "control_points");
        assert!(
            message.contains("degenerate at (u, v) = (0, 0)"),
            "{message}"
        );
        // x = (u (1 − 2v), v, 0): x_u = 0 on the line v = ½ inside the domain
        let fold = NurbsSpec {
            degree: [1, 1],
            knots_u: vec![0.0, 0.0, 1.0, 1.0],
            knots_v: vec![0.0, 0.0, 1.0, 1.0],
            control_points: vec![
                vec![[0.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
                vec![[1.0, 0.0, 0.0], [-1.0, 1.0, 0.0]],
            ],
            weights: None,
            periodic_u: false,
            periodic_v: false,
        };
        let (field, message) = fault_of(&fold);
        assert_eq!(field, "control_points");
        assert!(message.contains(", 0.5): h = det h_ij = 0"), "{message}");
    }

    #[test]
    fn the_error_names_the_surface_kind_and_field() {
        let mut s = sheet(3, 2, 6, 5);
        s.knots_u[5] = 0.1;
        let text = s.build().unwrap_err().to_string();
        assert!(
            text.starts_with("nurbs knots_u[5]: the knot 0.1 is less than"),
            "{text}"
        );
    }
}
