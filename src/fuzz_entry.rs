//! The bodies of the fuzz targets in `fuzz/` (see `fuzz/README.md`), here so
//! that the libFuzzer targets (nightly flags) and the corpus replay test
//! `tests/fuzz_corpora.rs` (stable) run the same code.
//!
//! Each function takes arbitrary bytes, feeds them to one reader of untrusted
//! input, and asserts what must hold of its answer: a panic is a finding. A
//! reader may reject its input, but then with an error that names a fault in
//! range (or, for the HTTP readers, a 4xx problem); what it accepts must obey
//! the invariants its callers rely on, checked here independently of the
//! reader's own checks.

use std::collections::HashMap;
use std::f64::consts::PI;

use crate::config::Limits;
use crate::formats::gltf::{self, UvSource};
use crate::formats::{FormatError, json};
use crate::http::error::ApiError;
use crate::http::submit::{self, PROJECT_TOLERANCE, Submission};
use crate::jobs::JobSpec;
use crate::solver::mesh::{Mesh, MeshCheck, MeshError, Topology, count_folded};
use crate::solver::metric::FirstFundamentalForm;
use crate::solver::surface::{
    Builtin, Domain, ExplicitSurface, Expr, ParametricMap, ParametricSurface, Scalar, Surface,
    SurfaceSpec, jet_of,
};

/// Makes rayon's global pool one thread, so that a fuzzing process uses one
/// core (the glTF reader projects vertices and the encoder computes normals
/// in parallel). Call it once before the first input; later calls do nothing.
pub fn init() {
    let _ = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build_global();
}

// ---------------------------------------------------------------------------
// Meshes
// ---------------------------------------------------------------------------

/// The uv as bits, so that meshes compare exactly (and `-0.0` differs from `0.0`).
fn uv_bits(m: &Mesh) -> Vec<[u64; 2]> {
    m.uv.iter()
        .map(|p| [p[0].to_bits(), p[1].to_bits()])
        .collect()
}

/// Every cell's nodes exist.
fn assert_indexed(m: &Mesh) {
    let n = m.uv.len();
    for (ci, c) in m.cells.iter().enumerate() {
        assert!(
            c.nodes().iter().all(|&a| a < n),
            "cell {ci} {c:?} refers to a node past {n}"
        );
    }
}

/// What [`Mesh::validate`] promises of a mesh it accepted, checked from scratch.
fn assert_valid(m: &Mesh, check: &MeshCheck, domain: &Domain) {
    assert!(!m.uv.is_empty() && !m.cells.is_empty());
    for (i, p) in m.uv.iter().enumerate() {
        assert!(p[0].is_finite() && p[1].is_finite(), "node {i} {p:?}");
        assert!(domain.contains(*p), "node {i} {p:?} outside {domain:?}");
    }
    assert_indexed(m);
    // each directed edge once at most, each undirected edge in at most two cells
    let mut uses: HashMap<(usize, usize), usize> = HashMap::new();
    for (ci, c) in m.cells.iter().enumerate() {
        let nodes = c.nodes();
        for (k, a) in nodes.iter().enumerate() {
            assert!(!nodes[..k].contains(a), "cell {ci} {c:?} repeats node {a}");
        }
        for (a, b) in c.edges() {
            let e = uses.entry((a, b)).or_default();
            *e += 1;
            assert_eq!(*e, 1, "edge ({a}, {b}) run the same way twice");
        }
    }
    let topology = Topology::build(m).expect("a validated mesh has a topology");
    for &[a, b] in &topology.edges {
        let count =
            uses.get(&(a, b)).copied().unwrap_or(0) + uses.get(&(b, a)).copied().unwrap_or(0);
        assert!((1..=2).contains(&count), "edge ({a}, {b}) in {count} cells");
    }
    assert_eq!(topology.edges.len(), {
        let mut undirected: Vec<_> = uses.keys().map(|&(a, b)| (a.min(b), a.max(b))).collect();
        undirected.sort_unstable();
        undirected.dedup();
        undirected.len()
    });
    assert_eq!(check.folded_cells, count_folded(&m.uv, &m.cells));
    assert!(check.folded_cells <= m.cells.len());
    if !check.reoriented {
        assert!(
            m.signed_area() >= 0.0,
            "a mesh kept as it was is not clockwise"
        );
    }
}

/// A rejected mesh's error names a node or cell that exists.
fn assert_error_in_range(m: &Mesh, e: &MeshError) {
    let (n, cells) = (m.uv.len(), m.cells.len());
    match *e {
        MeshError::NoNodes => assert_eq!(n, 0),
        MeshError::NoCells => assert_eq!(cells, 0),
        MeshError::CellArity { cell, .. }
        | MeshError::RepeatedNode { cell, .. }
        | MeshError::ZeroArea { cell } => assert!(cell < cells),
        MeshError::CoincidentNodes { cell, a, b, u, v } => {
            assert!(cell < cells && a < b && b < n && m.uv[a] == [u, v] && m.uv[b] == [u, v])
        }
        MeshError::IndexOutOfRange { cell, index, nodes } => {
            assert!(cell < cells && nodes == n && (index < 0 || index as u64 >= n as u64))
        }
        MeshError::NonFinite { node, u, v } => {
            assert!(node < n && !(u.is_finite() && v.is_finite()))
        }
        MeshError::OutsideDomain { node, u, v, domain } => {
            assert!(node < n && !domain.contains([u, v]))
        }
        MeshError::NonManifoldEdge { a, b, count } => assert!(a < n && b < n && count > 2),
        MeshError::InconsistentOrientation {
            a,
            b,
            first,
            second,
        } => assert!(a < n && b < n && first < second && second < cells),
    }
}

/// Validates a copy of `mesh` for `domain`, checks the answer either way, and
/// returns the validated mesh.
fn validated(mesh: &Mesh, domain: &Domain) -> Option<(Mesh, MeshCheck)> {
    let mut m = mesh.clone();
    match m.validate(domain) {
        Ok(check) => {
            assert_valid(&m, &check, domain);
            Some((m, check))
        }
        Err(e) => {
            assert_error_in_range(mesh, &e);
            None
        }
    }
}

/// The JSON mesh reader and the validator: [`json::decode`], then
/// [`Mesh::validate`] on the domain of every built-in surface, and the JSON
/// writer's round trip of every mesh read.
pub fn json_mesh(data: &[u8]) {
    let mesh = match json::decode(data) {
        Ok(mesh) => mesh,
        Err(FormatError::Mesh(e)) => {
            assert!(matches!(
                e,
                MeshError::CellArity { .. } | MeshError::IndexOutOfRange { .. }
            ));
            return;
        }
        Err(e) => {
            assert!(matches!(
                e,
                FormatError::Json(_) | FormatError::XyzLength { .. }
            ));
            return;
        }
    };
    assert_indexed(&mesh);
    // JSON has no NaN or Infinity, and a number past f64 is an error, not ∞
    assert!(mesh.uv.iter().flatten().all(|c| c.is_finite()));
    let round_trip = |m: &Mesh, s: &dyn Surface| {
        let back = json::decode(&json::encode(m, s)).expect("the writer's JSON reads back");
        assert_eq!(uv_bits(&back), uv_bits(m), "uv changed in a round trip");
        assert_eq!(back.cells, m.cells, "cells changed in a round trip");
        back
    };
    round_trip(&mesh, &Builtin::Plane);
    for surface in Builtin::ALL {
        let domain = surface.domain();
        let Some((m, check)) = validated(&mesh, &domain) else {
            continue;
        };
        let back = round_trip(&m, &surface);
        let (again, check2) = validated(&back, &domain).expect("a valid mesh read back is valid");
        if !check2.reoriented {
            assert_eq!(again, m);
            assert_eq!(check2.folded_cells, check.folded_cells);
        }
    }
}

// ---------------------------------------------------------------------------
// glTF
// ---------------------------------------------------------------------------

/// The gap from |x| (as `f32`) to the next `f32` above it.
fn f32_gap(x: f64) -> f64 {
    let f = (x as f32).abs();
    (f.next_up() - f) as f64
}

/// The glTF reader: [`gltf::decode`] with every [`UvSource`] on the table
/// (the seeds' surface) and the corkscrew (a domain whose edges are no `f32`),
/// with the limits the service uses; a mesh read that validates is written
/// as `.glb` and `.gltf` and read back.
pub fn gltf_import(data: &[u8]) {
    let limits = submit::gltf_limits(&Limits::default());
    let project = UvSource::Project {
        tolerance: PROJECT_TOLERANCE,
    };
    for (surface, source) in [
        (Builtin::Table, UvSource::Texcoord),
        (Builtin::Corkscrew, UvSource::Texcoord),
        (Builtin::Table, UvSource::PositionXy),
        (Builtin::Corkscrew, UvSource::PositionXy),
        (Builtin::Table, project),
    ] {
        let mesh = match gltf::decode(data, source, &surface, &limits) {
            Ok(mesh) => mesh,
            Err(FormatError::Gltf(message)) => {
                assert!(!message.is_empty());
                continue;
            }
            Err(FormatError::Mesh(e)) => {
                // the cells kept in the encoder's extras
                assert!(matches!(
                    e,
                    MeshError::CellArity { .. } | MeshError::IndexOutOfRange { .. }
                ));
                continue;
            }
            Err(e) => panic!("a glTF reader gave a JSON mesh error: {e}"),
        };
        assert_indexed(&mesh);
        let domain = surface.domain();
        for p in &mesh.uv {
            assert!(p[0].is_finite() && p[1].is_finite(), "{source:?}: uv {p:?}");
            match source {
                // f32 values, or put onto a domain edge
                UvSource::PositionXy => {
                    let edges = [domain.u0, domain.u1, domain.v0, domain.v1];
                    for c in p {
                        assert!(*c as f32 as f64 == *c || edges.contains(c), "uv {p:?}");
                    }
                }
                UvSource::Project { .. } => assert!(domain.contains(*p), "projected {p:?}"),
                UvSource::Texcoord => {}
            }
        }
        if let Some((m, _)) = validated(&mesh, &domain) {
            gltf_round_trip(&m, &surface);
        }
    }
}

/// A valid mesh written as `.glb` and `.gltf` reads back with the same cells
/// and its (u, v) rounded to `f32`, and a second round trip changes nothing.
fn gltf_round_trip(m: &Mesh, surface: &Builtin) {
    let limits = submit::gltf_limits(&Limits::default());
    let read = |bytes: &[u8]| {
        gltf::decode(bytes, UvSource::Texcoord, surface, &limits)
            .unwrap_or_else(|e| panic!("the writer's glTF does not read back: {e}"))
    };
    let glb = read(&gltf::encode_glb(m, surface, None).expect("a fuzzed mesh fits a .glb"));
    let gltf = read(&gltf::encode_gltf(m, surface, None));
    assert_eq!(uv_bits(&glb), uv_bits(&gltf));
    assert_eq!(glb.cells, m.cells, "cells changed in a glTF round trip");
    assert_eq!(gltf.cells, m.cells, "cells changed in a glTF round trip");
    // rounded to f32 (half a gap), and put onto a domain edge within a gap
    // of the edge (`snap_stored`)
    for (a, b) in m.uv.iter().zip(&glb.uv) {
        for k in 0..2 {
            assert!(
                (a[k] - b[k]).abs() <= 2.0 * f32_gap(a[k]).max(f32_gap(b[k])),
                "uv {a:?} read back as {b:?}"
            );
        }
    }
    let again = read(&gltf::encode_glb(&glb, surface, None).expect("a fuzzed mesh fits a .glb"));
    assert_eq!(
        uv_bits(&again),
        uv_bits(&glb),
        "a second round trip moved nodes"
    );
    assert_eq!(again.cells, glb.cells);
}

// ---------------------------------------------------------------------------
// Expressions and surface specs
// ---------------------------------------------------------------------------

/// Sample points, inside and outside the usual domains.
const POINTS: [[f64; 2]; 6] = [
    [0.0, 0.0],
    [1.0, 1.0],
    [-1.0, 0.5],
    [0.3, -2.7],
    [1e3, -1e-3],
    [PI, 0.25],
];

/// One expression as all three coordinates of a map, for [`jet_of`].
struct Coordinate<'a>(&'a Expr);

impl ParametricMap for Coordinate<'_> {
    fn eval<D: Scalar>(&self, u: D, v: D) -> [D; 3] {
        let x = self.0.eval(u, v);
        [x, x, x]
    }
}

/// Whether the expression text names a variable: its names are the maximal
/// runs of letters, digits and `_` that the lexer reads (a run glued to a
/// number is a syntax error, so never part of a parsed expression).
fn names_any(src: &str, names: [&str; 2]) -> bool {
    src.split(|c: char| !(c.is_alphanumeric() || c == '_'))
        .any(|w| names.contains(&w))
}

fn same(a: f64, b: f64) -> bool {
    a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan())
}

/// 0 where a derivative must vanish, or NaN where the value is not defined.
fn zero_or_nan(x: f64) -> bool {
    x == 0.0 || x.is_nan()
}

/// The expression parser and evaluator ([`Expr::parse`], [`Expr::eval`] over
/// `f64` and hyper-dual numbers, the explicit and parametric surfaces built
/// from it) or, for input that starts with `{`, the surface spec as a request
/// gives it ([`SurfaceSpec`], [`SurfaceSpec::build`]).
pub fn expression(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    if text.trim_start().starts_with('{') {
        surface_spec(text);
        return;
    }
    let e = match Expr::parse(text) {
        Ok(e) => e,
        Err(err) => {
            let chars = text.chars().count();
            assert!(!err.message.is_empty());
            assert!(
                err.position >= 1
                    && err.position
                        <= (chars + 1).max(crate::solver::surface::expr::MAX_EXPRESSION_LEN + 1),
                "error position {} in {chars} characters",
                err.position
            );
            return;
        }
    };
    assert_eq!(e.source(), text.trim());
    assert_eq!(e.to_string(), e.source());
    let again = Expr::parse(e.source()).expect("the source of a parsed expression parses");
    let uses_u = names_any(e.source(), ["u", "x"]);
    let uses_v = names_any(e.source(), ["v", "y"]);
    for [u, v] in POINTS {
        let x = e.eval(u, v);
        assert!(
            same(x, again.eval(u, v)),
            "reparse changed the value at {u}, {v}"
        );
        if let Some(c) = e.constant() {
            assert!(same(x, c), "constant {c} evaluates to {x} at {u}, {v}");
        }
        if !uses_u && !uses_v {
            assert!(
                same(x, e.eval(-u, v * 2.0)),
                "no variable, yet the value varies"
            );
        }
        let jet = jet_of(&Coordinate(&e), u, v);
        let (xu, xv, xuu, xuv, xvv) = (jet.xu[0], jet.xv[0], jet.xuu[0], jet.xuv[0], jet.xvv[0]);
        if e.constant().is_some() {
            assert!([xu, xv, xuu, xuv, xvv].iter().all(|d| *d == 0.0), "{jet:?}");
            assert!(same(jet.x[0], x));
        }
        if !uses_u {
            assert!([xu, xuu, xuv].into_iter().all(zero_or_nan), "no u, {jet:?}");
        }
        if !uses_v {
            assert!([xv, xvv, xuv].into_iter().all(zero_or_nan), "no v, {jet:?}");
        }
    }
    let unit = Domain::new(-1.0, 1.0, -1.0, 1.0);
    if let Ok(s) = ExplicitSurface::new(text, unit) {
        assert_eq!(s.height().source(), e.source());
        assert_regular_corners(&s);
    }
    let band = Domain::new(0.0, 2.0 * PI, 0.0, 1.0);
    if let Ok(s) = ParametricSurface::new("cos(u)", "sin(u)", text, band, [true, false]) {
        assert_regular_corners(&s);
        // closed in u at the checked points
        let a = s.position(0.0, 0.5);
        let b = s.position(2.0 * PI, 0.5);
        assert!((a[2] - b[2]).abs() <= 1e-9 * a[2].abs().max(b[2].abs()).max(1.0));
    }
}

/// A built surface passed its check on a grid that has the domain's corners
/// and centre: finite, with a regular metric, there.
fn assert_regular_corners(s: &dyn Surface) {
    let d = s.domain();
    let mid = |a: f64, b: f64| a + (b - a) * 8.0 / 16.0;
    for [u, v] in [
        [d.u0, d.v0],
        [d.u0 + d.width(), d.v0],
        [d.u0, d.v0 + d.height()],
        [mid(d.u0, d.u1), mid(d.v0, d.v1)],
    ] {
        let jet = s.jet(u, v);
        let all = [jet.x, jet.xu, jet.xv, jet.xuu, jet.xuv, jet.xvv];
        assert!(
            all.iter().flatten().all(|c| c.is_finite()),
            "{jet:?} at {u}, {v}"
        );
        let det = FirstFundamentalForm::from_jet(&jet).det;
        assert!(det > 0.0, "singular at {u}, {v}: {jet:?}");
    }
}

/// A surface spec a request may carry: what builds, rebuilds from the JSON the
/// job store keeps, to a surface with the spec's domain.
fn surface_spec(text: &str) {
    let Ok(spec) = serde_json::from_str::<SurfaceSpec>(text) else {
        return;
    };
    let Ok(surface) = spec.build() else {
        return;
    };
    assert_regular_corners(surface.as_ref());
    let stored = serde_json::to_string(&spec).expect("a spec serialises");
    let back: SurfaceSpec = serde_json::from_str(&stored).expect("a stored spec reads back");
    assert_eq!(back, spec);
    let rebuilt = back.build().expect("a stored spec builds again");
    assert_eq!(rebuilt.info(), surface.info());
    let info = surface.info();
    match &spec {
        SurfaceSpec::Builtin { .. } => {}
        SurfaceSpec::Explicit { domain, .. } => {
            assert_eq!(info.domain, *domain);
            assert!(info.explicit);
        }
        SurfaceSpec::Parametric {
            domain,
            periodic_u,
            periodic_v,
            ..
        } => {
            assert_eq!(info.domain, *domain);
            assert_eq!(surface.periodic(), [*periodic_u, *periodic_v]);
        }
        SurfaceSpec::Nurbs(nurbs) => {
            let [p, q] = nurbs.degree;
            let (nu, nv) = (nurbs.control_points.len(), nurbs.control_points[0].len());
            let knot_box = [
                nurbs.knots_u[p],
                nurbs.knots_u[nu],
                nurbs.knots_v[q],
                nurbs.knots_v[nv],
            ];
            assert_eq!(info.domain, knot_box);
            assert_eq!(surface.periodic(), [nurbs.periodic_u, nurbs.periodic_v]);
        }
    }
}

// ---------------------------------------------------------------------------
// Job requests
// ---------------------------------------------------------------------------

/// The service's limits, but with meshes of at most 10 000 nodes, so that a
/// generator spec (`{"generate": "delaunay:2000000"}`, which the service
/// accepts and meshes) stays a fast fuzz input.
fn request_limits() -> Limits {
    Limits {
        max_nodes: 10_000,
        max_cells: 20_000,
        ..Limits::default()
    }
}

/// An invalid request is a client error, a problem with a type, and a field
/// when it is 422.
fn assert_problem(e: &ApiError) {
    let p = &e.0;
    assert!(
        p.status == 400 || p.status == 422,
        "status {} for {}",
        p.status,
        p.detail
    );
    assert!(p.kind.starts_with("urn:beltrami:problem:"));
    assert!(!p.detail.is_empty());
    if p.status == 422 {
        assert!(p.field.is_some(), "422 without a field: {}", p.detail);
    }
}

/// A checked submission: the stored spec reads back and rebuilds its surface,
/// the mesh is valid for it and within the limits.
fn assert_submission(s: &Submission, limits: &Limits) {
    let domain = s.surface.domain();
    validated(&s.mesh, &domain).expect("a submitted mesh is valid");
    assert_eq!(s.spec.mesh.nodes, s.mesh.uv.len());
    assert_eq!(s.spec.mesh.cells, s.mesh.cells.len());
    assert!(s.mesh.uv.len() <= limits.max_nodes && s.mesh.cells.len() <= limits.max_cells);
    s.spec
        .params
        .validate()
        .expect("submitted parameters are valid");
    assert!(s.spec.params.max_iterations <= limits.max_iterations);
    let stored = serde_json::to_string(&s.spec).expect("a job spec serialises");
    let back: JobSpec = serde_json::from_str(&stored).expect("a stored job spec reads back");
    assert_eq!(back, s.spec);
    let rebuilt = back.surface.build().expect("a stored surface builds again");
    assert_eq!(rebuilt.domain(), domain);
}

const BOUNDARY: &str = "beltramifuzzboundary";

/// A JSON mesh valid on [0, 1]², for the `mesh` part.
const MESH_PART: &str =
    r#"{"uv": [[0, 0], [1, 0], [1, 1], [0, 1]], "cells": [[0, 1, 2], [0, 2, 3]]}"#;

/// `from_multipart` on a real multipart body with `spec` as its spec part,
/// on a current-thread runtime.
fn multipart(spec: &[u8], limits: &Limits) -> Result<Submission, ApiError> {
    use axum::extract::{FromRequest, Multipart};
    let mut body = Vec::new();
    body.extend_from_slice(
        format!("--{BOUNDARY}\r\nContent-Disposition: form-data; name=\"spec\"\r\n\r\n").as_bytes(),
    );
    body.extend_from_slice(spec);
    body.extend_from_slice(
        format!(
            "\r\n--{BOUNDARY}\r\nContent-Disposition: form-data; name=\"mesh\"; filename=\"mesh.json\"\r\n\
             Content-Type: application/json\r\n\r\n{MESH_PART}\r\n--{BOUNDARY}--\r\n"
        )
        .as_bytes(),
    );
    let request = axum::http::Request::builder()
        .method("POST")
        .uri("/v1/jobs")
        .header(
            "content-type",
            format!("multipart/form-data; boundary={BOUNDARY}"),
        )
        .body(axum::body::Body::from(body))
        .expect("a request");
    let runtime = tokio::runtime::Builder::new_current_thread()
        .build()
        .expect("a current-thread runtime");
    runtime.block_on(async {
        let parts = Multipart::from_request(request, &())
            .await
            .expect("a multipart/form-data request");
        submit::from_multipart(parts, limits).await
    })
}

fn problem_json(e: &ApiError) -> serde_json::Value {
    serde_json::to_value(&*e.0).expect("a problem serialises")
}

/// The job request readers: [`submit::from_json`] and
/// [`submit::quality_request`] on the bytes as a JSON body, and
/// [`submit::spec_part`] and [`submit::from_multipart`] on them as the
/// multipart `spec` part (beside a fixed JSON mesh part).
pub fn job_spec(data: &[u8]) {
    let limits = request_limits();
    let job = submit::from_json(data, &limits);
    match &job {
        Ok(s) => assert_submission(s, &limits),
        Err(e) => assert_problem(e),
    }
    let quality = submit::quality_request(data, &limits);
    match (&job, &quality) {
        (Ok(s), Ok((surface, mesh))) => {
            assert_eq!(surface.info(), s.surface.info());
            assert_eq!(uv_bits(mesh), uv_bits(&s.mesh));
            assert_eq!(mesh.cells, s.mesh.cells);
        }
        // the two differ only in `params`, which a quality request may not have
        (Ok(_), Err(e)) => {
            assert_problem(e);
            assert_eq!(e.0.field.as_deref(), Some("params"), "{}", e.0.detail);
        }
        (Err(e), Ok(_)) => {
            let field = e.0.field.as_deref().unwrap_or_default();
            assert!(field.starts_with("params"), "{field}: {}", e.0.detail);
        }
        (Err(_), Err(e)) => assert_problem(e),
    }

    let part = submit::spec_part(data, &limits);
    match &part {
        Ok(p) => {
            p.params.validate().expect("spec parameters are valid");
            assert!(p.params.max_iterations <= limits.max_iterations);
            let rebuilt = p
                .surface_spec
                .build()
                .expect("the spec's surface builds again");
            assert_eq!(rebuilt.info(), p.surface.info());
        }
        Err(e) => assert_problem(e),
    }
    // the body framing needs the boundary kept out of the part
    if data
        .windows(BOUNDARY.len())
        .any(|w| w == BOUNDARY.as_bytes())
    {
        return;
    }
    let upload = multipart(data, &limits);
    match (&part, &upload) {
        (Err(a), Err(b)) => assert_eq!(problem_json(a), problem_json(b)),
        (Err(a), Ok(_)) => panic!(
            "the spec part was rejected ({}), the upload not",
            a.0.detail
        ),
        (Ok(p), Ok(s)) => {
            assert_eq!(s.spec.surface, p.surface_spec);
            assert_eq!(s.spec.params, p.params);
            assert_eq!(s.spec.mesh.source, "json");
            assert_submission(s, &limits);
        }
        // the fixed mesh may lie outside the spec's surface's domain
        (Ok(_), Err(e)) => {
            assert_problem(e);
            assert_eq!(e.0.field.as_deref(), Some("mesh"), "{}", e.0.detail);
        }
    }
}
