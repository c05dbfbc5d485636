//! The glTF reader and writer, on files written here and on hostile ones.

use std::borrow::Cow;

use base64::Engine as _;
use gltf_json::accessor::ComponentType;
use gltf_json::extras::RawValue;
use gltf_json::mesh::Semantic;
use gltf_json::validation::Checked;
use serde_json::{Value, json};

use super::read::{Elements, elements, snap_stored, u32_at};
use super::weld::{extras_cells, is_split_of};
use super::write::positions_and_normals;
use super::write::{deviation_colour, extras_json, glb_chunks, glb_length};
use super::*;
use crate::solver::generate::{self, Diagonal, SplitMix64};
use crate::solver::mesh::Cell;
use crate::solver::metric::unit_normal;
use crate::solver::quality;
use crate::solver::surface::{Builtin, Domain};
use crate::solver::vec3::{cross, dot, sub};

const NO_LIMITS: GltfLimits = GltfLimits {
    max_vertices: usize::MAX,
    max_triangles: usize::MAX,
};

/// The corners of the unit square on z = 0, counter-clockwise.
const SQUARE: [[f32; 3]; 4] = [
    [0.0, 0.0, 0.0],
    [1.0, 0.0, 0.0],
    [1.0, 1.0, 0.0],
    [0.0, 1.0, 0.0],
];

/// The square's two triangles, three vertices each.
fn square_triangles() -> [[f32; 3]; 6] {
    [0, 1, 2, 0, 2, 3].map(|k| SQUARE[k])
}

fn f32_bytes<const N: usize>(items: &[[f32; N]]) -> Vec<u8> {
    items
        .iter()
        .flatten()
        .flat_map(|c| c.to_le_bytes())
        .collect()
}

fn message(r: Result<Mesh, FormatError>) -> String {
    match r {
        Err(FormatError::Gltf(m)) => m,
        other => panic!("expected a glTF error, got {other:?}"),
    }
}

fn read(bytes: &[u8]) -> Result<Mesh, FormatError> {
    decode(bytes, UvSource::Texcoord, &Builtin::Plane, &NO_LIMITS)
}

/// Quads and triangles: every other grid square split in two.
fn hybrid(d: &Domain, nu: usize, nv: usize) -> Mesh {
    let quads = generate::structured(d, nu, nv).unwrap();
    let halves = generate::split_triangles(d, nu, nv, Diagonal::AntiDiagonal).unwrap();
    let split = |k: usize| k % 2 == 1;
    let cells = (quads.cells.iter().enumerate())
        .zip(halves.cells.chunks(2))
        .flat_map(|((k, quad), pair)| {
            if split(k) {
                pair
            } else {
                std::slice::from_ref(quad)
            }
        })
        .copied()
        .collect();
    Mesh::new(quads.uv, cells)
}

/// The (u, v) as stored in `f32`, back on the domain edges where they were on one.
fn f32_uv(m: &Mesh, d: &Domain) -> Vec<[f64; 2]> {
    let stored: Vec<[f64; 2]> = m.uv.iter().map(|p| p.map(|c| c as f32 as f64)).collect();
    for (a, b) in stored.iter().zip(&m.uv) {
        let on = |x: f64, e: f64| (x == e) as u8;
        let edges = |p: &[f64; 2]| {
            [
                on(p[0], d.u0),
                on(p[0], d.u1),
                on(p[1], d.v0),
                on(p[1], d.v1),
            ]
        };
        let snapped = snap_stored(d, *a);
        assert_eq!(edges(&snapped), edges(b), "{b:?} stored as {a:?}");
    }
    stored.into_iter().map(|p| snap_stored(d, p)).collect()
}

/// Decoded meshes validate, and their boundary nodes are on the same edges.
fn assert_same_boundary(back: &Mesh, m: &Mesh, d: &Domain) {
    let mut checked = back.clone();
    let check = checked.validate(d).unwrap();
    assert_eq!(check.folded_cells, 0);
    for (a, b) in back.uv.iter().zip(&m.uv) {
        assert_eq!(d.edges_of(*a), d.edges_of(*b), "{b:?} read back as {a:?}");
    }
}

/// A `.gltf` document with one primitive, its buffer as a data URI; and the buffer.
fn doc(
    positions: &[[f32; 3]],
    texcoords: Option<&[[f32; 2]]>,
    indices: Option<&[u16]>,
) -> (Value, Vec<u8>) {
    let mut bin = f32_bytes(positions);
    let mut lo = [f32::INFINITY; 3];
    let mut hi = [f32::NEG_INFINITY; 3];
    for x in positions {
        for k in 0..3 {
            lo[k] = lo[k].min(x[k]);
            hi[k] = hi[k].max(x[k]);
        }
    }
    let mut views = vec![json!({"buffer": 0, "byteOffset": 0, "byteLength": bin.len()})];
    let mut accessors = vec![
        json!({"bufferView": 0, "componentType": 5126, "count": positions.len(),
                                    "type": "VEC3", "min": lo, "max": hi}),
    ];
    let mut attributes = json!({"POSITION": 0});
    if let Some(tc) = texcoords {
        let bytes = f32_bytes(tc);
        views.push(json!({"buffer": 0, "byteOffset": bin.len(), "byteLength": bytes.len()}));
        accessors.push(json!({"bufferView": views.len() - 1, "componentType": 5126,
                              "count": tc.len(), "type": "VEC2"}));
        attributes["TEXCOORD_0"] = json!(accessors.len() - 1);
        bin.extend(bytes);
    }
    let mut primitive = json!({"attributes": attributes});
    if let Some(idx) = indices {
        let bytes: Vec<u8> = idx.iter().flat_map(|i| i.to_le_bytes()).collect();
        views.push(json!({"buffer": 0, "byteOffset": bin.len(), "byteLength": bytes.len()}));
        accessors.push(json!({"bufferView": views.len() - 1, "componentType": 5123,
                              "count": idx.len(), "type": "SCALAR"}));
        primitive["indices"] = json!(accessors.len() - 1);
        bin.extend(bytes);
        while !bin.len().is_multiple_of(4) {
            bin.push(0);
        }
    }
    let uri = format!(
        "data:application/octet-stream;base64,{}",
        base64::engine::general_purpose::STANDARD.encode(&bin)
    );
    let v = json!({
        "asset": {"version": "2.0"},
        "buffers": [{"byteLength": bin.len(), "uri": uri}],
        "bufferViews": views,
        "accessors": accessors,
        "meshes": [{"primitives": [primitive]}],
        "nodes": [{"mesh": 0}],
        "scenes": [{"nodes": [0]}],
        "scene": 0
    });
    (v, bin)
}

fn bytes(v: &Value) -> Vec<u8> {
    serde_json::to_vec(v).unwrap()
}

/// The document as `.glb`: buffer 0 in the BIN chunk, chunks padded.
fn glb(v: &Value, bin: &[u8]) -> Vec<u8> {
    let mut v = v.clone();
    v["buffers"][0].as_object_mut().unwrap().remove("uri");
    let mut json = serde_json::to_vec(&v).unwrap();
    while !json.len().is_multiple_of(4) {
        json.push(b' ');
    }
    let mut bin = bin.to_vec();
    while !bin.len().is_multiple_of(4) {
        bin.push(0);
    }
    let total = 12 + 8 + json.len() + 8 + bin.len();
    let mut out = b"glTF".to_vec();
    out.extend(2u32.to_le_bytes());
    out.extend((total as u32).to_le_bytes());
    out.extend((json.len() as u32).to_le_bytes());
    out.extend(b"JSON");
    out.extend(json);
    out.extend((bin.len() as u32).to_le_bytes());
    out.extend(b"BIN\0");
    out.extend(bin);
    out
}

/// Two triangles of the unit square on z = 0, not indexed: 6 vertices, 4 positions.
fn two_triangles() -> (Value, Vec<u8>) {
    let p = square_triangles();
    let tc: Vec<[f32; 2]> = p.iter().map(|x| [x[0], x[1]]).collect();
    doc(&p, Some(&tc), None)
}

/// The extras are the JSON of the cells' node lists, as a
/// `serde_json::Value` of them prints, and read back as the same cells;
/// a cell of another length or a non-integer index is not the encoder's.
#[test]
fn extras_are_the_json_of_the_cells() {
    let cells = vec![
        Cell::Quad([0, 1, 4, 3]),
        Cell::Tri([1, 2, 4]),
        Cell::Tri([2, 5, 4]),
        Cell::Quad([3, 4, 7, 6]),
    ];
    let lists: Vec<&[usize]> = cells.iter().map(|c| c.nodes()).collect();
    let want = json!({"beltrami": {"cells": lists}}).to_string();
    let got = extras_json(&cells);
    assert_eq!(got, want);
    let raw = RawValue::from_string(got).unwrap();
    let read = extras_cells(&raw).expect("the encoder's extras");
    let nodes: Vec<Vec<i64>> = read.iter().map(|c| c.nodes().unwrap().to_vec()).collect();
    let want: Vec<Vec<i64>> = lists
        .iter()
        .map(|l| l.iter().map(|&i| i as i64).collect())
        .collect();
    assert_eq!(nodes, want);
    let five = RawValue::from_string(r#"{"beltrami":{"cells":[[0,1,2,3,4]]}}"#.into()).unwrap();
    assert_eq!(extras_cells(&five).unwrap()[0].len, 5);
    assert!(!is_split_of(&extras_cells(&five).unwrap(), &[0, 1, 2]));
    let float = RawValue::from_string(r#"{"beltrami":{"cells":[[0,1,2.5]]}}"#.into()).unwrap();
    assert!(extras_cells(&float).is_none());
}

/// The streamed `.glb` is the in-memory one, byte for byte, and its
/// length the one the header states.
#[test]
fn glb_written_to_a_stream_is_the_same_file() {
    let s = Builtin::Corkscrew;
    let mesh = generate::split_triangles(&s.domain(), 7, 5, Diagonal::AntiDiagonal).unwrap();
    let whole = encode_glb(&mesh, &s, None).unwrap();
    let mut streamed = Vec::new();
    encode_glb_to(&mesh, &s, None, &mut streamed).unwrap();
    assert_eq!(streamed, whole);
    let stated = u32::from_le_bytes(whole[8..12].try_into().unwrap()) as usize;
    assert_eq!(stated, whole.len());
    assert_eq!(glb_length(&glb_chunks(&mesh, &s, None)), whole.len());
}

/// `.glb` (with and without colours) and `.gltf` read back as the mesh written.
#[test]
fn round_trips_keep_cells_and_uv() {
    let s = Builtin::Corkscrew;
    let d = s.domain();
    for m in [generate::structured(&d, 9, 6).unwrap(), hybrid(&d, 7, 5)] {
        let (_, per_cell) = quality::assess(&m.cells, &m.uv, &s);
        let gltf = encode_gltf(&m, &s, Some(&per_cell));
        assert!(gltf.starts_with(b"{"));
        let glb = [None, Some(per_cell.as_slice())].map(|q| encode_glb(&m, &s, q).unwrap());
        for file in glb.iter().chain([&gltf]) {
            let back = decode(file, UvSource::Texcoord, &s, &NO_LIMITS).unwrap();
            assert_eq!(back.cells, m.cells);
            assert_eq!(back.uv, f32_uv(&m, &d));
            assert_same_boundary(&back, &m, &d);
        }
    }
}

#[test]
fn output_layout_and_attributes() {
    let s = Builtin::Corkscrew;
    let m = hybrid(&s.domain(), 7, 5);
    let (_, per_cell) = quality::assess(&m.cells, &m.uv, &s);
    let out = encode_glb(&m, &s, Some(&per_cell)).unwrap();
    assert_eq!(out.len() % 4, 0);
    assert_eq!(u32_at(&out, 8) as usize, out.len());
    let json_len = u32_at(&out, 12) as usize;
    assert_eq!(json_len % 4, 0);
    let gltf = ::gltf::Gltf::from_slice(&out).unwrap();
    let root = gltf.document.as_json();
    assert_eq!(root.asset.version, "2.0");
    assert_eq!(root.asset.generator.as_deref(), Some("beltrami"));
    for v in &root.buffer_views {
        assert_eq!(v.byte_offset.map_or(0, |o| o.0) % 4, 0);
    }
    let bin = gltf.blob.as_deref().unwrap();
    let buffers = vec![Cow::Borrowed(bin)];
    let prim = &root.meshes[0].primitives[0];
    let attr = |s: Semantic| prim.attributes[&Checked::Valid(s)].value();
    let pos = elements(root, &buffers, attr(Semantic::Positions), "p").unwrap();
    let nor = elements(root, &buffers, attr(Semantic::Normals), "n").unwrap();
    let col = elements(root, &buffers, attr(Semantic::Colors(0)), "c").unwrap();
    assert_eq!(pos.count, m.uv.len());
    assert!(col.normalized && col.component == ComponentType::U8 && col.dims == 4);
    let at = |e: &Elements, k: usize| [e.get(k, 0), e.get(k, 1), e.get(k, 2)];
    for (k, p) in m.uv.iter().enumerate() {
        let want = s.position(p[0], p[1]).map(|c| c as f32 as f64);
        assert_eq!(at(&pos, k), want);
        let n = at(&nor, k);
        assert!((dot(n, n).sqrt() - 1.0).abs() < 1e-6);
    }
    // front faces (counter-clockwise) agree with NORMAL
    let idx = elements(root, &buffers, prim.indices.unwrap().value(), "i").unwrap();
    // 12 quads and 24 triangles
    assert_eq!(idx.count, 6 * 12 + 3 * 24);
    for t in 0..idx.count / 3 {
        let [a, b, c] = [0, 1, 2].map(|j| idx.get_index(3 * t + j) as usize);
        let face = cross(sub(at(&pos, b), at(&pos, a)), sub(at(&pos, c), at(&pos, a)));
        assert!(dot(face, at(&nor, a)) > 0.0, "triangle {t}");
    }
    // without quality, no COLOR_0
    let plain = ::gltf::Gltf::from_slice(&encode_glb(&m, &s, None).unwrap()).unwrap();
    let attrs = &plain.document.as_json().meshes[0].primitives[0].attributes;
    assert!(!attrs.contains_key(&Checked::Valid(Semantic::Colors(0))));
    assert_eq!(deviation_colour(0.0), [0, 0, 255, 255]);
    assert_eq!(deviation_colour(90.0), [255, 0, 0, 255]);
}

/// The cone x = (v cos u, v sin u, v), whose normal is undefined at the apex v = 0.
struct Cone;
impl crate::solver::surface::ParametricMap for Cone {
    fn eval<D: crate::solver::surface::Scalar>(&self, u: D, v: D) -> [D; 3] {
        [v * u.cos(), v * u.sin(), v]
    }
}
impl Surface for Cone {
    fn domain(&self) -> Domain {
        Domain::new(0.0, 6.0, 0.0, 1.0)
    }
    fn position(&self, u: f64, v: f64) -> [f64; 3] {
        [v * u.cos(), v * u.sin(), v]
    }
    fn jet(&self, u: f64, v: f64) -> crate::solver::surface::Jet {
        crate::solver::surface::jet_of(self, u, v)
    }
    fn info(&self) -> crate::solver::surface::SurfaceInfo {
        unimplemented!()
    }
}

#[test]
fn normals_where_the_surface_has_none() {
    let m = hybrid(&Cone.domain(), 7, 4);
    let (_, normals) = positions_and_normals(&m, &Cone);
    for (p, n) in m.uv.iter().zip(&normals) {
        assert!((dot(*n, *n) - 1.0).abs() < 1e-12);
        // the apex takes the normal of the cone beside it: (cos u, sin u, −1)/√2
        let want = [p[0].cos(), p[0].sin(), -1.0].map(|c| c / 2f64.sqrt());
        assert!(dot(*n, want) > 0.99, "{p:?}: {n:?}");
    }
    let back = read(&encode_glb(&m, &Cone, None).unwrap()).unwrap();
    assert_eq!(back.cells, m.cells);
}

#[test]
fn minimal_glb_welds_shared_positions() {
    let (v, bin) = two_triangles();
    for file in [glb(&v, &bin), bytes(&v)] {
        let m = read(&file).unwrap();
        assert_eq!(m.uv, vec![[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]);
        assert_eq!(m.cells, vec![Cell::Tri([0, 1, 2]), Cell::Tri([0, 2, 3])]);
    }
    // indexed, with u16 indices
    let tc: Vec<[f32; 2]> = SQUARE.iter().map(|x| [x[0], x[1]]).collect();
    let (v, bin) = doc(&SQUARE, Some(&tc), Some(&[0, 1, 2, 0, 2, 3]));
    let m = read(&glb(&v, &bin)).unwrap();
    assert_eq!(m.cells, vec![Cell::Tri([0, 1, 2]), Cell::Tri([0, 2, 3])]);
    assert_eq!(m.uv.len(), 4);
}

#[test]
fn an_empty_mesh_is_a_file_with_nothing_to_read() {
    let s = Builtin::Plane;
    for out in [
        encode_glb(&Mesh::default(), &s, None).unwrap(),
        encode_gltf(&Mesh::default(), &s, None),
    ] {
        assert!(::gltf::Gltf::from_slice(&out).is_ok());
        assert_eq!(message(read(&out)), "the file has no mesh primitives");
    }
    // a byte order mark before the JSON is skipped
    let mut with_bom = b"\xEF\xBB\xBF".to_vec();
    with_bom.extend(bytes(&two_triangles().0));
    assert_eq!(read(&with_bom).unwrap().uv.len(), 4);
}

#[test]
fn a_texture_seam_stays_open() {
    // the same two positions with two different (u, v) each: 6 nodes
    let p = square_triangles();
    let tc = [
        [0.0, 0.0],
        [1.0, 0.0],
        [1.0, 1.0],
        [0.5, 0.0],
        [0.5, 1.0],
        [0.0, 1.0],
    ];
    let m = read(&bytes(&doc(&p, Some(&tc), None).0)).unwrap();
    assert_eq!(m.uv.len(), 6);
    // a texcoord that welds two corners of one triangle is degenerate
    let p = [[0.0, 0.0, 0.0], [0.0, 0.0, -0.0], [0.0, 1.0, 0.0]];
    let tc = [[0.0, 0.0], [0.0, 0.0], [0.0, 1.0]];
    let e = message(read(&bytes(&doc(&p, Some(&tc), None).0)));
    assert!(
        e.contains("mesh 0 primitive 0 triangle 0 is degenerate"),
        "{e}"
    );
}

#[test]
fn position_xy_on_an_explicit_surface() {
    let s = Builtin::MonkeySaddle;
    let m = hybrid(&s.domain(), 6, 5);
    let back = decode(
        &encode_glb(&m, &s, None).unwrap(),
        UvSource::PositionXy,
        &s,
        &NO_LIMITS,
    )
    .unwrap();
    assert_eq!(back.cells, m.cells);
    assert_eq!(back.uv, f32_uv(&m, &s.domain()));
    assert_same_boundary(&back, &m, &s.domain());
    // no TEXCOORD_0 needed
    let p = [[0.25, 0.5, 1.0], [1.0, 0.5, 2.0], [0.5, 1.0, 3.0]];
    let m = decode(
        &bytes(&doc(&p, None, None).0),
        UvSource::PositionXy,
        &s,
        &NO_LIMITS,
    )
    .unwrap();
    assert_eq!(m.uv, vec![[0.25, 0.5], [1.0, 0.5], [0.5, 1.0]]);
    let e = message(read(&bytes(&doc(&p, None, None).0)));
    assert!(e.contains("mesh 0 primitive 0 has no TEXCOORD_0"), "{e}");
}

#[test]
fn project_reads_positions_and_rejects_points_off_the_surface() {
    let s = Builtin::Corkscrew;
    let sub_domain = Domain::new(0.5, 5.5, -1.2, 1.2);
    let m = hybrid(&sub_domain, 7, 6);
    let source = UvSource::Project { tolerance: 1e-5 };
    let back = decode(&encode_glb(&m, &s, None).unwrap(), source, &s, &NO_LIMITS).unwrap();
    assert_eq!(back.cells, m.cells);
    for (a, b) in back.uv.iter().zip(&m.uv) {
        assert!((a[0] - b[0]).abs() < 1e-5 && (a[1] - b[1]).abs() < 1e-5);
    }
    // nodes on the domain's edges u = 0 and u = 2π come back on them
    let d = s.domain();
    let m = hybrid(&Domain::new(d.u0, d.u1, -1.2, 1.2), 9, 6);
    let back = decode(&encode_glb(&m, &s, None).unwrap(), source, &s, &NO_LIMITS).unwrap();
    assert_same_boundary(&back, &m, &d);
    for (a, b) in back.uv.iter().zip(&m.uv) {
        assert!((a[0] - b[0]).abs() < 1e-5 && (a[1] - b[1]).abs() < 1e-5);
    }
    // and on a graph, on all four edges
    let g = Builtin::MonkeySaddle;
    let m = hybrid(&g.domain(), 6, 7);
    let back = decode(&encode_glb(&m, &g, None).unwrap(), source, &g, &NO_LIMITS).unwrap();
    assert_same_boundary(&back, &m, &g.domain());
    // vertex 2 is 0.1 off the surface along the normal
    let on = |u: f64, v: f64| s.position(u, v).map(|c| c as f32);
    let n = unit_normal(&s.jet(2.0, 0.5));
    let x = s.position(2.0, 0.5);
    let off = [0, 1, 2].map(|k| (x[k] + 0.1 * n[k]) as f32);
    let p = [on(1.0, 0.0), on(1.5, 0.0), off];
    let e = message(decode(
        &bytes(&doc(&p, None, None).0),
        source,
        &s,
        &NO_LIMITS,
    ));
    assert!(e.contains("mesh 0 primitive 0 vertex 2 at"), "{e}");
    assert!(e.contains("is 1.0000") || e.contains("is 9.999"), "{e}");
    let bad = UvSource::Project {
        tolerance: f64::NAN,
    };
    assert!(
        message(decode(&bytes(&doc(&p, None, None).0), bad, &s, &NO_LIMITS)).contains("tolerance")
    );
}

#[test]
fn edited_file_falls_back_to_the_triangles() {
    // extras present but the index list changed: the triangles are read and welded
    let s = Builtin::Plane;
    let m = generate::structured(&s.domain(), 3, 3).unwrap();
    let out = encode_gltf(&m, &s, None);
    let mut v: Value = serde_json::from_slice(&out).unwrap();
    v["meshes"][0]["extras"]["beltrami"]["cells"][0] = json!([0, 3, 4]);
    let back = read(&bytes(&v)).unwrap();
    assert_eq!(back.cells.len(), 8);
    assert!(back.cells.iter().all(|c| !c.is_quad()));
    assert_eq!(back.uv, m.uv);
}

#[test]
fn hostile_containers_are_errors() {
    let s = Builtin::Plane;
    let m = generate::structured(&s.domain(), 3, 3).unwrap();
    let good = encode_glb(&m, &s, None).unwrap();
    for len in 0..good.len() {
        assert!(read(&good[..len]).is_err(), "truncated to {len}");
    }
    let mut bad = good.clone();
    bad[3] = b'X';
    assert!(message(read(&bad)).starts_with("not a glTF file"));
    let mut bad = good.clone();
    bad[4] = 1;
    assert!(message(read(&bad)).contains("version 1"));
    let mut bad = good.clone();
    bad[8..12].copy_from_slice(&5u32.to_le_bytes());
    assert!(message(read(&bad)).contains("shorter than the header"));
    let mut bad = good.clone();
    bad[12..16].copy_from_slice(&u32::MAX.to_le_bytes());
    assert!(message(read(&bad)).contains("JSON chunk"));
    assert!(message(read(b"")).starts_with("not a glTF file"));
    assert!(message(read(b"solid cube\n")).starts_with("not a glTF file"));
    assert!(message(read(b"{\"asset\": ")).starts_with("invalid glTF JSON"));
    assert!(message(read(b"{\"asset\": {}}")).starts_with("invalid glTF JSON"));
    let e = message(read(br#"{"asset": {"version": "2.0"}}"#));
    assert_eq!(e, "the file has no mesh primitives");
    // BIN chunk shorter than the buffer claims
    let (mut v, bin) = two_triangles();
    v["buffers"][0]["byteLength"] = json!(bin.len() + 8);
    assert!(message(read(&glb(&v, &bin))).contains("declares byteLength"));
    // a .glb without BIN chunk, buffer without uri
    let (mut v, _) = two_triangles();
    v["buffers"][0].as_object_mut().unwrap().remove("uri");
    assert!(message(read(&bytes(&v))).contains("no .glb BIN chunk"));
}

#[test]
fn hostile_buffers_are_errors() {
    let (v, _) = two_triangles();
    let with_uri = |uri: &str| {
        let mut v = v.clone();
        v["buffers"][0]["uri"] = json!(uri);
        bytes(&v)
    };
    let e = message(read(&with_uri(
        "data:application/octet-stream;base64,AAAA!!!!",
    )));
    assert!(
        e.contains("buffer 0: the data URI is not valid base64"),
        "{e}"
    );
    let e = message(read(&with_uri("mesh.bin")));
    assert_eq!(
        e,
        "external buffer URIs are not accepted (buffer 0: mesh.bin); embed the buffer as a \
         base64 data URI or use .glb"
    );
    let e = message(read(&with_uri("https://example.invalid/mesh.bin")));
    assert!(
        e.starts_with("external buffer URIs are not accepted (buffer 0: https://"),
        "{e}"
    );
    let e = message(read(&with_uri("data:text/plain;base64,AAAA")));
    assert!(e.contains("unsupported data URI"), "{e}");
    // the gltf-buffer media type and unpadded base64 are accepted
    let uri = v["buffers"][0]["uri"].as_str().unwrap().to_string();
    let other = uri.replace("octet-stream", "gltf-buffer");
    assert_eq!(read(&with_uri(&other)).unwrap().uv.len(), 4);
}

#[test]
fn hostile_accessors_are_errors() {
    let (v, bin) = two_triangles();
    let edit = |f: &dyn Fn(&mut Value)| {
        let mut v = v.clone();
        f(&mut v);
        read(&glb(&v, &bin))
    };
    let e = message(edit(&|v| {
        v["accessors"][0]["count"] = json!(1_000_000_000u64)
    }));
    assert!(
        e.contains("mesh 0 primitive 0 POSITION (accessor 0): 1000000000 elements"),
        "{e}"
    );
    let e = message(edit(&|v| v["accessors"][0]["count"] = json!(u64::MAX)));
    assert!(e.contains("POSITION"), "{e}");
    let e = message(edit(&|v| v["accessors"][0]["byteOffset"] = json!(4)));
    assert!(e.contains("need 76 bytes, but bufferView 0 has 72"), "{e}");
    let e = message(edit(&|v| v["bufferViews"][0]["byteStride"] = json!(16)));
    assert!(e.contains("every 16 bytes"), "{e}");
    let e = message(edit(&|v| v["bufferViews"][0]["byteStride"] = json!(8)));
    assert!(e.contains("less than the element size 12"), "{e}");
    let e = message(edit(&|v| {
        v["bufferViews"][1]["byteLength"] = json!(1u64 << 40)
    }));
    assert!(
        e.contains("bufferView 1 (bytes 72..") && e.contains("runs past the end"),
        "{e}"
    );
    let e = message(edit(&|v| {
        v["bufferViews"][1]["byteOffset"] = json!(u64::MAX)
    }));
    assert!(e.contains("runs past the end"), "{e}");
    let e = message(edit(&|v| v["accessors"][1]["count"] = json!(5)));
    assert!(
        e.contains("TEXCOORD_0 has 5 entries but POSITION has 6"),
        "{e}"
    );
    let e = message(edit(&|v| {
        v["accessors"][0]["count"] = json!(5);
        v["accessors"][1]["count"] = json!(5);
    }));
    assert!(
        e.contains("has 5 vertices and no indices, not a multiple of 3"),
        "{e}"
    );
    let e = message(edit(&|v| v["accessors"][0]["componentType"] = json!(5123)));
    assert!(e.contains("POSITION must be VEC3 of FLOAT"), "{e}");
    let e = message(edit(&|v| v["accessors"][1]["componentType"] = json!(5121)));
    assert!(e.contains("TEXCOORD_0 must be VEC2"), "{e}");
    let e = message(edit(&|v| {
        v["accessors"][0]["sparse"] = json!({"count": 1,
        "indices": {"bufferView": 0, "componentType": 5125}, "values": {"bufferView": 0}})
    }));
    assert!(e.contains("sparse"), "{e}");
    let e = message(edit(&|v| v["accessors"][1]["bufferView"] = json!(7)));
    assert!(e.starts_with("invalid glTF: "), "{e}");
    // the library's validator would index the accessors with this
    let e = message(edit(&|v| {
        v["meshes"][0]["primitives"][0]["attributes"]["POSITION"] = json!(9)
    }));
    assert!(
        e.contains("POSITION is accessor 9, but the file has 2 accessors"),
        "{e}"
    );
    let e = message(edit(&|v| {
        v["meshes"][0]["primitives"][0]["mode"] = json!(5)
    }));
    assert!(
        e.contains("mesh 0 primitive 0 has mode TriangleStrip (5)"),
        "{e}"
    );
    let e = message(edit(&|v| {
        v["meshes"][0]["primitives"][0]["mode"] = json!(9)
    }));
    assert!(e.starts_with("invalid glTF"), "{e}");
}

#[test]
fn hostile_values_are_errors() {
    let p = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];
    let tc = [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]];
    let error = |p: &[[f32; 3]], tc: &[[f32; 2]], indices: Option<&[u16]>| {
        let (v, bin) = doc(p, Some(tc), indices);
        message(read(&glb(&v, &bin)))
    };
    // index out of range
    assert_eq!(
        error(&p, &tc, Some(&[0, 1, 3])),
        "mesh 0 primitive 0: index 2 is 3, but the primitive has 3 vertices"
    );
    // non-finite position and texcoord
    let (mut q, mut t) = (p, tc);
    q[1][2] = f32::NAN;
    t[2][0] = f32::INFINITY;
    for (positions, texcoords, want) in [
        (
            &q,
            &tc,
            "mesh 0 primitive 0 vertex 1 has a non-finite POSITION",
        ),
        (
            &p,
            &t,
            "mesh 0 primitive 0 vertex 2 has a non-finite TEXCOORD_0",
        ),
    ] {
        let e = error(positions, texcoords, None);
        assert!(e.starts_with(want), "{e}");
    }
}

#[test]
fn limits_are_checked_before_reading() {
    let (v, bin) = two_triangles();
    let file = glb(&v, &bin);
    let s = Builtin::Plane;
    let limits = GltfLimits {
        max_vertices: 5,
        max_triangles: 10,
    };
    let e = message(decode(&file, UvSource::Texcoord, &s, &limits));
    assert_eq!(e, "the file has 6 vertices, more than the limit of 5");
    let limits = GltfLimits {
        max_vertices: 6,
        max_triangles: 1,
    };
    let e = message(decode(&file, UvSource::Texcoord, &s, &limits));
    assert_eq!(e, "the file has 2 triangles, more than the limit of 1");
    // a huge claimed count hits the limit first
    let mut v = v.clone();
    v["accessors"][0]["count"] = json!(1_000_000_000u64);
    let e = message(decode(
        &glb(&v, &bin),
        UvSource::Texcoord,
        &s,
        &GltfLimits::default(),
    ));
    assert!(e.contains("more than the limit"), "{e}");
}

#[test]
fn corrupted_files_never_panic() {
    let s = Builtin::Corkscrew;
    let m = hybrid(&s.domain(), 4, 4);
    let (_, per_cell) = quality::assess(&m.cells, &m.uv, &s);
    let mut rng = SplitMix64::new(11);
    for good in [
        encode_glb(&m, &s, Some(&per_cell)).unwrap(),
        encode_gltf(&m, &s, None),
    ] {
        for _ in 0..1500 {
            let mut bad = good.clone();
            for _ in 0..1 + rng.next_u64() % 4 {
                let at = (rng.next_u64() % bad.len() as u64) as usize;
                bad[at] = rng.next_u64() as u8;
            }
            let _ = read(&bad);
            let _ = decode(&bad, UvSource::Project { tolerance: 1e-3 }, &s, &NO_LIMITS);
        }
    }
    // numbers in the JSON (counts, offsets, strides, lengths, indices) set to odd values
    let (v, bin) = two_triangles();
    let mut paths = vec![];
    numbers(&v, &mut vec![], &mut paths);
    let odd = [
        0u64,
        1,
        2,
        3,
        4,
        7,
        9,
        255,
        65536,
        1 << 31,
        1 << 32,
        u64::MAX >> 1,
        u64::MAX,
    ];
    for _ in 0..3000 {
        let mut bad = v.clone();
        for _ in 0..1 + rng.next_u64() % 3 {
            let path = &paths[(rng.next_u64() % paths.len() as u64) as usize];
            let slot = path.iter().fold(&mut bad, |v, key| match key {
                Key::Field(f) => &mut v[f.as_str()],
                Key::Item(i) => &mut v[*i],
            });
            *slot = json!(odd[(rng.next_u64() % odd.len() as u64) as usize]);
        }
        let _ = read(&bytes(&bad));
        let _ = read(&glb(&bad, &bin));
    }
}

enum Key {
    Field(String),
    Item(usize),
}

/// The paths of all numbers in a JSON value.
fn numbers(v: &Value, at: &mut Vec<Key>, out: &mut Vec<Vec<Key>>) {
    let copy = |at: &Vec<Key>| {
        at.iter()
            .map(|k| match k {
                Key::Field(f) => Key::Field(f.clone()),
                Key::Item(i) => Key::Item(*i),
            })
            .collect()
    };
    match v {
        Value::Number(_) => out.push(copy(at)),
        Value::Array(a) => {
            for (i, x) in a.iter().enumerate() {
                at.push(Key::Item(i));
                numbers(x, at, out);
                at.pop();
            }
        }
        Value::Object(o) => {
            for (k, x) in o {
                at.push(Key::Field(k.clone()));
                numbers(x, at, out);
                at.pop();
            }
        }
        _ => {}
    }
}
