//! Writing a mesh as glTF: one vertex per node with its position, normal,
//! (u, v) and, optionally, quality colour; the cells split into triangles,
//! and kept whole in the mesh's extras.

use std::borrow::Cow;
use std::collections::BTreeMap;

use base64::Engine as _;
use gltf_json::accessor::{ComponentType, GenericComponentType, Type};
use gltf_json::extras::RawValue;
use gltf_json::mesh::{Mode, Semantic};
use gltf_json::validation::{Checked, USize64};
use gltf_json::{Index, Root};
use rayon::prelude::*;

use super::read::DATA_URI_PREFIXES;
use crate::formats::EncodeError;
use crate::solver::mesh::{Cell, Mesh};
use crate::solver::metric::unit_normal;
use crate::solver::quality::CellQuality;
use crate::solver::surface::Surface;
use crate::solver::vec3::normalised;

/// The extras the encoder writes, `{"beltrami":{"cells":[[a,b,c],…]}}`,
/// serialised straight from the cells (a `serde_json::Value` of them was
/// five allocations a cell).
pub(super) fn extras_json(cells: &[Cell]) -> String {
    struct Cells<'a>(&'a [Cell]);
    impl serde::Serialize for Cells<'_> {
        fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
            s.collect_seq(self.0.iter().map(Cell::nodes))
        }
    }
    #[derive(serde::Serialize)]
    struct Inner<'a> {
        cells: Cells<'a>,
    }
    #[derive(serde::Serialize)]
    struct Outer<'a> {
        beltrami: Inner<'a>,
    }
    serde_json::to_string(&Outer {
        beltrami: Inner {
            cells: Cells(cells),
        },
    })
    .expect("integers serialise")
}

/// The mesh as binary glTF (`.glb`): one vertex per node with POSITION,
/// NORMAL, TEXCOORD_0 and, given the per-cell quality (one entry per cell),
/// COLOR_0; the cells in the mesh's extras. A mesh too large for a `.glb`
/// (whose length is a `u32`) is an [`EncodeError::TooLargeForGlb`].
pub fn encode_glb(
    mesh: &Mesh,
    surface: &dyn Surface,
    cell_quality: Option<&[CellQuality]>,
) -> Result<Vec<u8>, EncodeError> {
    let glb = glb_chunks(mesh, surface, cell_quality);
    fits_a_glb(&glb)?;
    Ok(glb.to_vec().expect("writing to a Vec cannot fail"))
}

/// [`encode_glb`] into `w`: the same bytes, written from the document's two
/// chunks without a copy of the whole file formed in memory first. A mesh
/// too large for a `.glb` is an [`std::io::ErrorKind::InvalidInput`] error.
pub fn encode_glb_to(
    mesh: &Mesh,
    surface: &dyn Surface,
    cell_quality: Option<&[CellQuality]>,
    w: &mut dyn std::io::Write,
) -> std::io::Result<()> {
    let glb = glb_chunks(mesh, surface, cell_quality);
    fits_a_glb(&glb).map_err(std::io::Error::from)?;
    glb.to_writer(w).map_err(|e| match e {
        ::gltf::Error::Io(e) => e,
        other => std::io::Error::other(other.to_string()),
    })
}

/// The `.glb` of a mesh as its JSON and BIN chunks.
pub(super) fn glb_chunks(
    mesh: &Mesh,
    surface: &dyn Surface,
    cell_quality: Option<&[CellQuality]>,
) -> ::gltf::binary::Glb<'static> {
    let (root, bin) = document(mesh, surface, cell_quality);
    let json = gltf_json::serialize::to_vec(&root).expect("a glTF document serialises");
    ::gltf::binary::Glb {
        header: ::gltf::binary::Header {
            magic: *b"glTF",
            version: 2,
            length: 0, // computed by `to_writer`
        },
        json: Cow::Owned(json),
        bin: (!bin.is_empty()).then_some(Cow::Owned(bin)),
    }
}

/// The length of a `.glb` file of these chunks: the header, each chunk's
/// header and its bytes padded to a multiple of four.
pub(super) fn glb_length(glb: &::gltf::binary::Glb<'_>) -> usize {
    let chunk = |len: usize| 8 + len.div_ceil(4) * 4;
    12 + chunk(glb.json.len()) + glb.bin.as_ref().map_or(0, |b| chunk(b.len()))
}

/// Whether a `.glb` of these chunks can state its length (a u32).
fn fits_a_glb(glb: &::gltf::binary::Glb<'_>) -> Result<(), EncodeError> {
    let length = glb_length(glb);
    if u32::try_from(length).is_err() {
        return Err(EncodeError::TooLargeForGlb { length });
    }
    Ok(())
}

/// The mesh as glTF JSON (`.gltf`) with the buffer embedded as a base64 data
/// URI; otherwise as [`encode_glb`].
pub fn encode_gltf(
    mesh: &Mesh,
    surface: &dyn Surface,
    cell_quality: Option<&[CellQuality]>,
) -> Vec<u8> {
    let (mut root, bin) = document(mesh, surface, cell_quality);
    if let Some(buffer) = root.buffers.first_mut() {
        buffer.uri = Some(format!(
            "{}{}",
            DATA_URI_PREFIXES[0],
            base64::engine::general_purpose::STANDARD.encode(&bin)
        ));
    }
    gltf_json::serialize::to_vec(&root).expect("a glTF document serialises")
}

/// The colour of a mean deviation from orthogonality: blue at 0°, red at 45° and more.
pub(super) fn deviation_colour(deg: f64) -> [u8; 4] {
    let t = if deg.is_finite() {
        (deg / 45.0).clamp(0.0, 1.0)
    } else {
        0.0
    };
    [
        (255.0 * t).round() as u8,
        0,
        (255.0 * (1.0 - t)).round() as u8,
        255,
    ]
}

/// The mean of the cells' mean deviations around each node, as colours.
fn node_colours(mesh: &Mesh, quality: &[CellQuality]) -> Vec<[u8; 4]> {
    let mut sum = vec![(0.0f64, 0usize); mesh.uv.len()];
    for (c, q) in mesh.cells.iter().zip(quality) {
        if !q.mean_deviation_deg.is_finite() {
            continue;
        }
        for &n in c.nodes() {
            if let Some(s) = sum.get_mut(n) {
                s.0 += q.mean_deviation_deg;
                s.1 += 1;
            }
        }
    }
    sum.iter()
        .map(|&(s, k)| deviation_colour(if k > 0 { s / k as f64 } else { 0.0 }))
        .collect()
}

/// Positions and unit normals of every node. Where the surface's normal is
/// not defined (x_u × x_v = 0, as at the apex of a cone) the node takes the
/// mean of the surface's normals a little way into each of its cells, and
/// failing that +z, so that the file stays valid.
pub(super) fn positions_and_normals(
    mesh: &Mesh,
    surface: &dyn Surface,
) -> (Vec<[f64; 3]>, Vec<[f64; 3]>) {
    let normal_at = |p: [f64; 2]| normalised(unit_normal(&surface.jet(p[0], p[1])));
    let (xyz, mut normals): (Vec<[f64; 3]>, Vec<Option<[f64; 3]>>) = mesh
        .uv
        .par_iter()
        .map(|p| {
            let jet = surface.jet(p[0], p[1]);
            (jet.x, normalised(unit_normal(&jet)))
        })
        .unzip();
    if normals.iter().any(Option::is_none) {
        let mut sum = vec![[0.0; 3]; mesh.uv.len()];
        for c in &mesh.cells {
            let n = c.nodes();
            if n.iter().any(|&i| i >= mesh.uv.len()) {
                continue;
            }
            let k = n.len() as f64;
            let centre = n.iter().fold([0.0; 2], |s, &i| {
                [s[0] + mesh.uv[i][0] / k, s[1] + mesh.uv[i][1] / k]
            });
            for &a in n.iter().filter(|&&a| normals[a].is_none()) {
                let p = mesh.uv[a];
                let inside = [0, 1].map(|j| p[j] + 1e-3 * (centre[j] - p[j]));
                if let Some(v) = normal_at(inside) {
                    for (s, c) in sum[a].iter_mut().zip(v) {
                        *s += c;
                    }
                }
            }
        }
        for (n, s) in normals.iter_mut().zip(&sum) {
            if n.is_none() {
                *n = Some(normalised(*s).unwrap_or([0.0, 0.0, 1.0]));
            }
        }
    }
    let normals = normals.into_iter().map(|n| n.expect("filled")).collect();
    (xyz, normals)
}

/// Appends an attribute's bytes to the buffer and describes them with a buffer
/// view and an accessor.
struct Writer {
    root: Root,
    bin: Vec<u8>,
}

impl Writer {
    fn push_view(
        &mut self,
        bytes: &[u8],
        target: gltf_json::buffer::Target,
    ) -> Index<gltf_json::buffer::View> {
        debug_assert_eq!(self.bin.len() % 4, 0);
        let offset = self.bin.len();
        self.bin.extend_from_slice(bytes);
        while !self.bin.len().is_multiple_of(4) {
            self.bin.push(0);
        }
        self.root.push(gltf_json::buffer::View {
            buffer: Index::new(0),
            byte_length: USize64::from(bytes.len()),
            byte_offset: Some(USize64::from(offset)),
            byte_stride: None,
            target: Some(Checked::Valid(target)),
            extensions: None,
            extras: None,
        })
    }

    fn push_accessor(
        &mut self,
        bytes: &[u8],
        target: gltf_json::buffer::Target,
        elements: Layout,
        min_max: Option<([f32; 3], [f32; 3])>,
    ) -> Index<gltf_json::Accessor> {
        let view = self.push_view(bytes, target);
        self.root.push(gltf_json::Accessor {
            buffer_view: Some(view),
            byte_offset: None,
            count: USize64::from(elements.count),
            component_type: Checked::Valid(GenericComponentType(elements.component)),
            extensions: None,
            extras: None,
            type_: Checked::Valid(elements.ty),
            min: min_max.map(|(lo, _)| serde_json::json!(lo)),
            max: min_max.map(|(_, hi)| serde_json::json!(hi)),
            normalized: elements.normalized,
            sparse: None,
        })
    }
}

/// What an accessor describes: how many elements, and of what.
#[derive(Clone, Copy)]
struct Layout {
    count: usize,
    component: ComponentType,
    ty: Type,
    normalized: bool,
}

impl Layout {
    fn floats(count: usize, ty: Type) -> Self {
        Self {
            count,
            component: ComponentType::F32,
            ty,
            normalized: false,
        }
    }
}

/// The little-endian bytes of `items` rounded to `f32`.
fn f32_bytes_of<const N: usize>(items: &[[f64; N]]) -> Vec<u8> {
    items
        .iter()
        .flatten()
        .flat_map(|&c| (c as f32).to_le_bytes())
        .collect()
}

/// The glTF document and its one binary buffer.
fn document(
    mesh: &Mesh,
    surface: &dyn Surface,
    cell_quality: Option<&[CellQuality]>,
) -> (Root, Vec<u8>) {
    use gltf_json::buffer::Target::{ArrayBuffer, ElementArrayBuffer};

    let mut w = Writer {
        root: Root {
            asset: gltf_json::Asset {
                generator: Some("beltrami".to_string()),
                version: "2.0".to_string(),
                ..Default::default()
            },
            ..Default::default()
        },
        bin: Vec::new(),
    };
    let n = mesh.uv.len();
    if n == 0 || mesh.cells.is_empty() {
        // nothing to draw: a valid file with no scene (a scene needs a node)
        return (w.root, w.bin);
    }
    let (xyz, normals) = positions_and_normals(mesh, surface);
    let mut lo = [f32::INFINITY; 3];
    let mut hi = [f32::NEG_INFINITY; 3];
    for x in &xyz {
        let x = x.map(|c| c as f32);
        for k in 0..3 {
            lo[k] = lo[k].min(x[k]);
            hi[k] = hi[k].max(x[k]);
        }
    }

    let mut attributes = BTreeMap::new();
    for (semantic, bytes, ty, min_max) in [
        (
            Semantic::Positions,
            f32_bytes_of(&xyz),
            Type::Vec3,
            Some((lo, hi)),
        ),
        (Semantic::Normals, f32_bytes_of(&normals), Type::Vec3, None),
        (
            Semantic::TexCoords(0),
            f32_bytes_of(&mesh.uv),
            Type::Vec2,
            None,
        ),
    ] {
        let accessor = w.push_accessor(&bytes, ArrayBuffer, Layout::floats(n, ty), min_max);
        attributes.insert(Checked::Valid(semantic), accessor);
    }
    if let Some(quality) = cell_quality {
        let colours: Vec<u8> = node_colours(mesh, quality).into_iter().flatten().collect();
        let rgba = Layout {
            count: n,
            component: ComponentType::U8,
            ty: Type::Vec4,
            normalized: true,
        };
        let colour = w.push_accessor(&colours, ArrayBuffer, rgba, None);
        attributes.insert(Checked::Valid(Semantic::Colors(0)), colour);
    }

    let mut indices: Vec<u32> = Vec::with_capacity(6 * mesh.cells.len());
    for c in &mesh.cells {
        match *c {
            Cell::Tri([a, b, c]) => indices.extend([a, b, c].map(|i| i as u32)),
            Cell::Quad([a, b, c, d]) => indices.extend([a, b, c, a, c, d].map(|i| i as u32)),
        }
    }
    let index_bytes: Vec<u8> = indices.iter().flat_map(|i| i.to_le_bytes()).collect();
    let scalars = Layout {
        count: indices.len(),
        component: ComponentType::U32,
        ty: Type::Scalar,
        normalized: false,
    };
    let indices = w.push_accessor(&index_bytes, ElementArrayBuffer, scalars, None);

    let extras = extras_json(&mesh.cells);
    let gltf_mesh = w.root.push(gltf_json::Mesh {
        extensions: None,
        extras: Some(RawValue::from_string(extras).expect("serde_json wrote valid JSON")),
        primitives: vec![gltf_json::mesh::Primitive {
            attributes,
            extensions: None,
            extras: None,
            indices: Some(indices),
            material: None,
            mode: Checked::Valid(Mode::Triangles),
            targets: None,
        }],
        weights: None,
    });
    let node = w.root.push(gltf_json::Node {
        mesh: Some(gltf_mesh),
        ..Default::default()
    });
    let scene = w.root.push(gltf_json::Scene {
        extensions: None,
        extras: None,
        nodes: vec![node],
    });
    w.root.scene = Some(scene);
    let bin = std::mem::take(&mut w.bin);
    w.root.push(gltf_json::Buffer {
        byte_length: USize64::from(bin.len()),
        uri: None,
        extensions: None,
        extras: None,
    });
    (w.root, bin)
}
