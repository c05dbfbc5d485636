//! glTF 2.0 meshes: `.glb` (binary) and `.gltf` (JSON with the buffer embedded
//! as a base64 data URI).
//!
//! # Reading
//!
//! [`decode`] takes every `TRIANGLES` primitive of every mesh of the file
//! (node transforms and the scene graph are ignored), merges them and welds
//! vertices: two vertices are one node when their POSITION is the same `f32`
//! triple, bit for bit (`-0.0` counts as `0.0`), *and* their (u, v) is the
//! same, so that a texture seam, where one position carries two (u, v), stays
//! open. Where (u, v) comes from is the caller's choice ([`UvSource`]):
//! `TEXCOORD_0`, the x and y of POSITION (graphs z = f(u, v)), or the
//! inversion of x(u, v) for each position.
//!
//! A file written by [`encode_glb`] or [`encode_gltf`] carries the original
//! cells in the glTF mesh's `extras` as `{"beltrami": {"cells": [...]}}`.
//! When the file still has the encoder's layout (one primitive, one vertex per
//! node, the triangles exactly the encoder's split of those cells), the cells
//! are read from there, so quadrilaterals come back as quadrilaterals and
//! nodes keep their numbering. Otherwise (say the file went through an editor
//! that kept the extras but reordered the vertices) the triangles are used.
//!
//! Triangles keep the file's winding. glTF winds front faces counter-clockwise
//! seen from outside, which may be clockwise in (u, v); [`Mesh::validate`]
//! reorients a mesh that is clockwise as a whole.
//!
//! Input is untrusted. Buffers come only from the `.glb` BIN chunk or from
//! `data:` URIs (never from files or the network); every accessor is checked
//! against its buffer view and buffer before it is read; counts are checked
//! against [`GltfLimits`] before anything is allocated for them; non-finite
//! positions and (u, v), index values out of range and degenerate triangles
//! are errors that name the mesh, primitive and vertex or triangle.
//!
//! # Writing
//!
//! One vertex per mesh node, in node order: POSITION = x(u, v), NORMAL = the
//! unit normal x_u × x_v / |x_u × x_v|, TEXCOORD_0 = (u, v), all `f32`, and
//! optionally COLOR_0, a blue (0°) to red (45° and more) colour per node from
//! the mean deviation from orthogonality of the cells around it. Cells are
//! counter-clockwise in (u, v), which is counter-clockwise seen from the side
//! x_u × x_v points to, so the triangles keep the (u, v) order; a quad
//! `[a, b, c, d]` is split into `(a, b, c)` and `(a, c, d)`.

use std::borrow::Cow;
use std::collections::{BTreeMap, HashMap};

use base64::Engine as _;
use base64::engine::{DecodePaddingMode, GeneralPurpose, GeneralPurposeConfig};
use gltf_json::accessor::{ComponentType, GenericComponentType, Type};
use gltf_json::extras::RawValue;
use gltf_json::mesh::{Mode, Semantic};
use gltf_json::validation::{Checked, USize64};
use gltf_json::{Index, Root};
use rayon::prelude::*;
use serde::Deserialize;

use super::FormatError;
use crate::solver::mesh::{Cell, Mesh, RawCell};
use crate::solver::metric::unit_normal;
use crate::solver::quality::CellQuality;
use crate::solver::surface::{Domain, Surface};
use crate::solver::vec3::{dist2, dot, normalised, sub};

/// Where the (u, v) of each vertex comes from.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub enum UvSource {
    /// The `TEXCOORD_0` attribute, which every primitive must have.
    #[default]
    Texcoord,
    /// u = x, v = y of POSITION, for graphs z = f(u, v).
    PositionXy,
    /// The (u, v) whose x(u, v) is nearest to POSITION, found by Gauss–Newton
    /// from the best point of a coarse grid over the domain. A vertex farther
    /// than `tolerance` (a distance in the units of x) from the surface is an
    /// error. On a surface that meets itself (a closed seam) a point on the
    /// seam may come back on either side of it.
    Project { tolerance: f64 },
}

/// Size limits of a glTF input, checked before anything is allocated.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct GltfLimits {
    /// Vertices of all primitives together, before welding.
    pub max_vertices: usize,
    /// Triangles of all primitives together.
    pub max_triangles: usize,
}

impl GltfLimits {
    /// 10 million vertices, 20 million triangles (the command line's limits).
    pub const DEFAULT: Self = Self {
        max_vertices: 10_000_000,
        max_triangles: 20_000_000,
    };
}

impl Default for GltfLimits {
    fn default() -> Self {
        Self::DEFAULT
    }
}

fn err(message: impl Into<String>) -> FormatError {
    FormatError::Gltf(message.into())
}

// ---------------------------------------------------------------------------
// Reading
// ---------------------------------------------------------------------------

/// Reads a mesh from a `.glb` or `.gltf` file (see the module documentation).
///
/// Checks the file, the accessors, index range, finiteness and degenerate
/// triangles; the geometric checks (inside the domain, orientation) are
/// [`Mesh::validate`]'s.
pub fn decode(
    bytes: &[u8],
    uv_source: UvSource,
    surface: &dyn Surface,
    limits: &GltfLimits,
) -> Result<Mesh, FormatError> {
    if let UvSource::Project { tolerance } = uv_source
        && !(tolerance.is_finite() && tolerance >= 0.0)
    {
        return Err(err(format!(
            "the projection tolerance must be a finite number ≥ 0, got {tolerance}"
        )));
    }
    let (root, blob) = parse(bytes)?;
    let buffers = resolve_buffers(&root, blob.as_deref())?;
    let primitives = triangle_primitives(&root)?;
    check_limits(&root, &primitives, limits)?;

    let mut uvs = UvReader::new(uv_source, surface);
    let mut raw = Vec::with_capacity(primitives.len());
    for p in &primitives {
        raw.push(read_primitive(&root, &buffers, p, &mut uvs)?);
    }

    // The encoder's own layout: keep its nodes and cells.
    if let [only] = raw.as_slice()
        && let Some(cells) = root.meshes[only.at.mesh]
            .extras
            .as_deref()
            .and_then(extras_cells)
        && only
            .indices
            .as_deref()
            .is_some_and(|indices| is_split_of(&cells, indices))
    {
        let only = raw.pop().expect("one primitive");
        return Ok(Mesh::from_indices(only.uv, &cells)?);
    }
    weld(&raw)
}

/// Parses and validates the document; returns it with the BIN chunk of a `.glb`.
fn parse(bytes: &[u8]) -> Result<(Root, Option<Vec<u8>>), FormatError> {
    let input = if bytes.starts_with(b"glTF") {
        check_glb(bytes)?
    } else {
        let text = bytes.strip_prefix(b"\xEF\xBB\xBF").unwrap_or(bytes);
        match text.iter().find(|b| !b.is_ascii_whitespace()) {
            Some(b'{') => text,
            _ => {
                let head: String = bytes
                    .iter()
                    .take(4)
                    .flat_map(|b| std::ascii::escape_default(*b))
                    .map(char::from)
                    .collect();
                return Err(err(format!(
                    "not a glTF file: neither binary .glb (magic \"glTF\") nor .gltf JSON \
                     (the file starts with \"{head}\")"
                )));
            }
        }
    };
    // `Gltf::from_slice` would validate as well, but the gltf-json validator
    // indexes the accessor list with a primitive's POSITION index before
    // checking its range (a panic on hostile input), so the document is
    // parsed first, that index checked here, and then validated.
    let gltf = ::gltf::Gltf::from_slice_without_validation(input).map_err(library_error)?;
    let blob = gltf.blob;
    let root = gltf.document.into_json();
    for (m, mesh) in root.meshes.iter().enumerate() {
        for (p, prim) in mesh.primitives.iter().enumerate() {
            if let Some(a) = prim.attributes.get(&Checked::Valid(Semantic::Positions))
                && a.value() >= root.accessors.len()
            {
                return Err(err(format!(
                    "mesh {m} primitive {p}: POSITION is accessor {}, but the file has {} accessors",
                    a.value(),
                    root.accessors.len()
                )));
            }
        }
    }
    let document = ::gltf::Document::from_json(root).map_err(library_error)?;
    Ok((document.into_json(), blob))
}

/// A message for the gltf crate's errors; validation errors name their JSON paths.
fn library_error(e: ::gltf::Error) -> FormatError {
    match e {
        ::gltf::Error::Validation(errors) => {
            let shown: Vec<String> = errors
                .iter()
                .take(5)
                .map(|(path, e)| format!("{path}: {e}"))
                .collect();
            let more = match errors.len() {
                n if n > 5 => format!(" (and {} more)", n - 5),
                _ => String::new(),
            };
            err(format!("invalid glTF: {}{more}", shown.join("; ")))
        }
        ::gltf::Error::Deserialize(e) => err(format!("invalid glTF JSON: {e}")),
        other => err(format!("invalid .glb: {other}")),
    }
}

fn u32_at(bytes: &[u8], at: usize) -> u32 {
    u32::from_le_bytes(bytes[at..at + 4].try_into().expect("4 bytes"))
}

/// Checks the `.glb` header and chunk headers against the file (the gltf
/// crate computes with the header's length before checking it), and returns
/// the bytes the header claims.
fn check_glb(bytes: &[u8]) -> Result<&[u8], FormatError> {
    if bytes.len() < 20 {
        return Err(err(format!(
            "truncated .glb: {} bytes, too short for the header and a chunk header (20 bytes)",
            bytes.len()
        )));
    }
    let version = u32_at(bytes, 4);
    if version != 2 {
        return Err(err(format!(
            ".glb version {version} is not supported (glTF 2.0 is version 2)"
        )));
    }
    let length = u32_at(bytes, 8) as usize;
    if length > bytes.len() {
        return Err(err(format!(
            "truncated .glb: the header says {length} bytes, the file has {}",
            bytes.len()
        )));
    }
    if length < 20 {
        return Err(err(format!(
            "invalid .glb: the header's length {length} is shorter than the header and a chunk header"
        )));
    }
    let bytes = &bytes[..length];
    let json_len = u32_at(bytes, 12) as usize;
    if &bytes[16..20] != b"JSON" {
        return Err(err("invalid .glb: the first chunk must be the JSON chunk"));
    }
    let json_end = 20usize.saturating_add(json_len);
    if json_end > length {
        return Err(err(format!(
            "truncated .glb: the JSON chunk of {json_len} bytes runs past the end of the file ({length} bytes)"
        )));
    }
    if json_end < length {
        if json_end + 8 > length {
            return Err(err(format!(
                "truncated .glb: {} bytes after the JSON chunk, too few for a chunk header",
                length - json_end
            )));
        }
        let bin_len = u32_at(bytes, json_end) as usize;
        if &bytes[json_end + 4..json_end + 8] != b"BIN\0" {
            return Err(err("invalid .glb: the second chunk must be the BIN chunk"));
        }
        if (json_end + 8).saturating_add(bin_len) > length {
            return Err(err(format!(
                "truncated .glb: the BIN chunk of {bin_len} bytes runs past the end of the file ({length} bytes)"
            )));
        }
    }
    Ok(bytes)
}

/// The two media types glTF allows for an embedded buffer.
const DATA_URI_PREFIXES: [&str; 2] = [
    "data:application/octet-stream;base64,",
    "data:application/gltf-buffer;base64,",
];

/// Standard base64; missing `=` padding is accepted.
const BASE64: GeneralPurpose = GeneralPurpose::new(
    &base64::alphabet::STANDARD,
    GeneralPurposeConfig::new().with_decode_padding_mode(DecodePaddingMode::Indifferent),
);

/// At most the first 60 characters of a URI, for messages.
fn short(uri: &str) -> String {
    match uri.char_indices().nth(60) {
        Some((at, _)) => format!("{}…", &uri[..at]),
        None => uri.to_string(),
    }
}

/// The bytes of every buffer, `byteLength` long: the BIN chunk for a `.glb`'s
/// buffer 0 without a URI, else a decoded data URI. Nothing else is fetched.
fn resolve_buffers<'a>(
    root: &Root,
    blob: Option<&'a [u8]>,
) -> Result<Vec<Cow<'a, [u8]>>, FormatError> {
    let mut out = Vec::with_capacity(root.buffers.len());
    for (i, buffer) in root.buffers.iter().enumerate() {
        let data: Cow<'a, [u8]> = match (&buffer.uri, blob) {
            (None, Some(bin)) if i == 0 => Cow::Borrowed(bin),
            (None, _) if i == 0 => {
                return Err(err(
                    "buffer 0 has no uri, and the file has no .glb BIN chunk to stand for it",
                ));
            }
            (None, _) => {
                return Err(err(format!(
                    "buffer {i} has no uri (only buffer 0 of a .glb may use the BIN chunk)"
                )));
            }
            (Some(uri), _) => match DATA_URI_PREFIXES.iter().find_map(|p| uri.strip_prefix(p)) {
                Some(b64) => Cow::Owned(BASE64.decode(b64).map_err(|e| {
                    err(format!(
                        "buffer {i}: the data URI is not valid base64 ({e})"
                    ))
                })?),
                None if uri.starts_with("data:") => {
                    return Err(err(format!(
                        "buffer {i}: unsupported data URI ({}); expected {} or {}",
                        short(uri),
                        DATA_URI_PREFIXES[0],
                        DATA_URI_PREFIXES[1]
                    )));
                }
                None => {
                    return Err(err(format!(
                        "external buffer URIs are not accepted (buffer {i}: {}); embed the buffer \
                         as a base64 data URI or use .glb",
                        short(uri)
                    )));
                }
            },
        };
        let claimed = buffer.byte_length.0;
        if (data.len() as u64) < claimed {
            return Err(err(format!(
                "buffer {i} declares byteLength {claimed} but holds {} bytes",
                data.len()
            )));
        }
        let claimed = claimed as usize; // ≤ data.len()
        out.push(match data {
            Cow::Borrowed(b) => Cow::Borrowed(&b[..claimed]),
            Cow::Owned(mut v) => {
                v.truncate(claimed);
                Cow::Owned(v)
            }
        });
    }
    Ok(out)
}

/// Where a primitive is in the file.
#[derive(Clone, Copy, Debug)]
struct At {
    mesh: usize,
    primitive: usize,
}

impl std::fmt::Display for At {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "mesh {} primitive {}", self.mesh, self.primitive)
    }
}

/// One primitive to read: where it is and its accessors.
struct PrimitiveRef {
    at: At,
    position: usize,
    texcoord: Option<usize>,
    indices: Option<usize>,
}

/// Every primitive of every mesh; all must be triangles.
fn triangle_primitives(root: &Root) -> Result<Vec<PrimitiveRef>, FormatError> {
    let mut out = Vec::new();
    for (m, mesh) in root.meshes.iter().enumerate() {
        for (p, prim) in mesh.primitives.iter().enumerate() {
            let at = At {
                mesh: m,
                primitive: p,
            };
            match prim.mode {
                Checked::Valid(Mode::Triangles) => {}
                Checked::Valid(mode) => {
                    return Err(err(format!(
                        "{at} has mode {mode:?} ({}); only TRIANGLES (4) can be read",
                        mode.as_gl_enum()
                    )));
                }
                Checked::Invalid => return Err(err(format!("{at} has an invalid mode"))),
            }
            let position = prim
                .attributes
                .get(&Checked::Valid(Semantic::Positions))
                .ok_or_else(|| err(format!("{at} has no POSITION attribute")))?
                .value();
            out.push(PrimitiveRef {
                at,
                position,
                texcoord: prim
                    .attributes
                    .get(&Checked::Valid(Semantic::TexCoords(0)))
                    .map(|a| a.value()),
                indices: prim.indices.map(|a| a.value()),
            });
        }
    }
    if out.is_empty() {
        return Err(err("the file has no mesh primitives"));
    }
    Ok(out)
}

/// Checks the claimed vertex and triangle counts against the limits.
fn check_limits(
    root: &Root,
    primitives: &[PrimitiveRef],
    limits: &GltfLimits,
) -> Result<(), FormatError> {
    let count = |a: usize| root.accessors.get(a).map_or(0, |a| a.count.0);
    let (mut vertices, mut triangles) = (0u64, 0u64);
    for p in primitives {
        let v = count(p.position);
        vertices = vertices.saturating_add(v);
        triangles = triangles.saturating_add(p.indices.map_or(v, count) / 3);
    }
    if vertices > limits.max_vertices as u64 {
        return Err(err(format!(
            "the file has {vertices} vertices, more than the limit of {}",
            limits.max_vertices
        )));
    }
    if triangles > limits.max_triangles as u64 {
        return Err(err(format!(
            "the file has {triangles} triangles, more than the limit of {}",
            limits.max_triangles
        )));
    }
    Ok(())
}

/// The elements of an accessor, checked to lie inside its buffer view and buffer.
struct Elements<'a> {
    /// From the accessor's first byte to the end of its buffer view.
    data: &'a [u8],
    stride: usize,
    count: usize,
    component: ComponentType,
    dims: usize,
    normalized: bool,
}

impl Elements<'_> {
    fn component_size(c: ComponentType) -> usize {
        match c {
            ComponentType::I8 | ComponentType::U8 => 1,
            ComponentType::I16 | ComponentType::U16 => 2,
            ComponentType::U32 | ComponentType::F32 => 4,
        }
    }

    /// Component `c` of element `k` as f64 (normalized integers mapped to [0, 1]).
    fn get(&self, k: usize, c: usize) -> f64 {
        let size = Self::component_size(self.component);
        let at = k * self.stride + c * size;
        let b = &self.data[at..at + size];
        let scale = |x: f64, max: f64| if self.normalized { x / max } else { x };
        match self.component {
            ComponentType::F32 => f32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
            ComponentType::U32 => u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
            ComponentType::U16 => scale(u16::from_le_bytes([b[0], b[1]]) as f64, 65535.0),
            ComponentType::U8 => scale(b[0] as f64, 255.0),
            ComponentType::I16 => scale(i16::from_le_bytes([b[0], b[1]]) as f64, 32767.0).max(-1.0),
            ComponentType::I8 => scale(b[0] as i8 as f64, 127.0).max(-1.0),
        }
    }

    /// Component `c` of element `k` as f32, for an F32 accessor.
    fn get_f32(&self, k: usize, c: usize) -> f32 {
        let at = k * self.stride + c * 4;
        let b = &self.data[at..at + 4];
        f32::from_le_bytes([b[0], b[1], b[2], b[3]])
    }

    /// Element `k` of an unsigned integer scalar accessor.
    fn get_index(&self, k: usize) -> u32 {
        let at = k * self.stride;
        let b = &self.data[at..];
        match self.component {
            ComponentType::U8 => b[0] as u32,
            ComponentType::U16 => u16::from_le_bytes([b[0], b[1]]) as u32,
            _ => u32::from_le_bytes([b[0], b[1], b[2], b[3]]),
        }
    }
}

/// The checked element layout of accessor `index`; `what` names it in messages.
fn elements<'a>(
    root: &Root,
    buffers: &'a [Cow<'a, [u8]>],
    index: usize,
    what: &str,
) -> Result<Elements<'a>, FormatError> {
    let what = format!("{what} (accessor {index})");
    let acc = root
        .accessors
        .get(index)
        .ok_or_else(|| err(format!("{what} does not exist")))?;
    if acc.sparse.is_some() {
        return Err(err(format!(
            "{what} is sparse; sparse accessors are not supported"
        )));
    }
    let (Checked::Valid(GenericComponentType(component)), Checked::Valid(ty)) =
        (acc.component_type, acc.type_)
    else {
        return Err(err(format!("{what} has an invalid componentType or type")));
    };
    let dims = match ty {
        Type::Scalar => 1,
        Type::Vec2 => 2,
        Type::Vec3 => 3,
        Type::Vec4 => 4,
        Type::Mat2 | Type::Mat3 | Type::Mat4 => {
            return Err(err(format!("{what} is a matrix accessor")));
        }
    };
    let view_index = acc
        .buffer_view
        .ok_or_else(|| err(format!("{what} has no bufferView")))?
        .value();
    let view = root
        .buffer_views
        .get(view_index)
        .ok_or_else(|| err(format!("{what}: bufferView {view_index} does not exist")))?;
    let buffer = buffers.get(view.buffer.value()).ok_or_else(|| {
        err(format!(
            "bufferView {view_index}: its buffer does not exist"
        ))
    })?;
    let view_offset = view.byte_offset.map_or(0, |o| o.0) as u128;
    let view_len = view.byte_length.0 as u128;
    if view_offset + view_len > buffer.len() as u128 {
        return Err(err(format!(
            "bufferView {view_index} (bytes {view_offset}..{}) runs past the end of buffer {} ({} bytes)",
            view_offset + view_len,
            view.buffer.value(),
            buffer.len()
        )));
    }
    let element = (dims * Elements::component_size(component)) as u128;
    let stride = view.byte_stride.map_or(element, |s| s.0 as u128);
    if stride < element {
        return Err(err(format!(
            "{what}: bufferView {view_index} has byteStride {stride}, less than the element size {element}"
        )));
    }
    let offset = acc.byte_offset.map_or(0, |o| o.0) as u128;
    let count = acc.count.0 as u128;
    let end = if count == 0 {
        offset
    } else {
        offset + stride * (count - 1) + element
    };
    if end > view_len {
        return Err(err(format!(
            "{what}: {count} elements of {element} bytes every {stride} bytes from byte {offset} \
             need {end} bytes, but bufferView {view_index} has {view_len}"
        )));
    }
    // Everything is now within the buffer, whose length is a usize.
    let start = (view_offset + offset) as usize;
    let stop = (view_offset + view_len) as usize;
    Ok(Elements {
        data: &buffer[start..stop],
        stride: stride as usize,
        count: count as usize,
        component,
        dims,
        normalized: acc.normalized,
    })
}

/// One primitive as read: per-vertex positions and (u, v), and its indices.
struct RawPrimitive {
    at: At,
    positions: Vec<[f32; 3]>,
    uv: Vec<[f64; 2]>,
    indices: Option<Vec<u32>>,
}

fn read_primitive(
    root: &Root,
    buffers: &[Cow<'_, [u8]>],
    p: &PrimitiveRef,
    uvs: &mut UvReader<'_>,
) -> Result<RawPrimitive, FormatError> {
    let at = p.at;
    let pos = elements(root, buffers, p.position, &format!("{at} POSITION"))?;
    if pos.component != ComponentType::F32 || pos.dims != 3 {
        return Err(err(format!(
            "{at}: POSITION must be VEC3 of FLOAT (5126), got {} components of {:?}",
            pos.dims, pos.component
        )));
    }
    let mut positions = Vec::with_capacity(pos.count);
    for k in 0..pos.count {
        let x = [pos.get_f32(k, 0), pos.get_f32(k, 1), pos.get_f32(k, 2)];
        if !x.iter().all(|c| c.is_finite()) {
            return Err(err(format!(
                "{at} vertex {k} has a non-finite POSITION ({}, {}, {})",
                x[0], x[1], x[2]
            )));
        }
        positions.push(x);
    }
    let uv = uvs.read(root, buffers, p, &positions)?;
    let indices = match p.indices {
        Some(a) => {
            let idx = elements(root, buffers, a, &format!("{at} indices"))?;
            if idx.dims != 1
                || idx.normalized
                || !matches!(
                    idx.component,
                    ComponentType::U8 | ComponentType::U16 | ComponentType::U32
                )
            {
                return Err(err(format!(
                    "{at}: indices must be SCALAR of UNSIGNED_BYTE, UNSIGNED_SHORT or UNSIGNED_INT"
                )));
            }
            if idx.count % 3 != 0 {
                return Err(err(format!(
                    "{at} has {} indices, not a multiple of 3 (TRIANGLES)",
                    idx.count
                )));
            }
            let mut out = Vec::with_capacity(idx.count);
            for k in 0..idx.count {
                let i = idx.get_index(k);
                if i as usize >= positions.len() {
                    return Err(err(format!(
                        "{at}: index {k} is {i}, but the primitive has {} vertices",
                        positions.len()
                    )));
                }
                out.push(i);
            }
            Some(out)
        }
        None => {
            if positions.len() % 3 != 0 {
                return Err(err(format!(
                    "{at} has {} vertices and no indices, not a multiple of 3 (TRIANGLES)",
                    positions.len()
                )));
            }
            None
        }
    };
    Ok(RawPrimitive {
        at,
        positions,
        uv,
        indices,
    })
}

/// Reads or computes the (u, v) of vertices; caches projections per position.
struct UvReader<'a> {
    source: UvSource,
    surface: &'a dyn Surface,
    projector: Option<Projector<'a>>,
    projected: HashMap<[u32; 3], [f64; 2]>,
}

impl<'a> UvReader<'a> {
    fn new(source: UvSource, surface: &'a dyn Surface) -> Self {
        Self {
            source,
            surface,
            projector: None,
            projected: HashMap::new(),
        }
    }

    fn read(
        &mut self,
        root: &Root,
        buffers: &[Cow<'_, [u8]>],
        p: &PrimitiveRef,
        positions: &[[f32; 3]],
    ) -> Result<Vec<[f64; 2]>, FormatError> {
        let at = p.at;
        let domain = self.surface.domain();
        match self.source {
            UvSource::Texcoord => {
                let a = p.texcoord.ok_or_else(|| {
                    err(format!(
                        "{at} has no TEXCOORD_0 attribute; the (u, v) of its vertices are needed \
                         (or read them from the positions with another UV source)"
                    ))
                })?;
                let tc = elements(root, buffers, a, &format!("{at} TEXCOORD_0"))?;
                let ok = tc.dims == 2
                    && match tc.component {
                        ComponentType::F32 => true,
                        ComponentType::U8 | ComponentType::U16 => tc.normalized,
                        _ => false,
                    };
                if !ok {
                    return Err(err(format!(
                        "{at}: TEXCOORD_0 must be VEC2 of FLOAT, or of normalized UNSIGNED_BYTE or UNSIGNED_SHORT"
                    )));
                }
                if tc.count != positions.len() {
                    return Err(err(format!(
                        "{at}: TEXCOORD_0 has {} entries but POSITION has {}",
                        tc.count,
                        positions.len()
                    )));
                }
                (0..tc.count)
                    .map(|k| {
                        let uv = [tc.get(k, 0), tc.get(k, 1)];
                        if uv.iter().all(|c| c.is_finite()) {
                            Ok(snap_stored(&domain, uv))
                        } else {
                            Err(err(format!(
                                "{at} vertex {k} has a non-finite TEXCOORD_0 ({}, {})",
                                uv[0], uv[1]
                            )))
                        }
                    })
                    .collect()
            }
            UvSource::PositionXy => Ok(positions
                .iter()
                .map(|x| snap_stored(&domain, [x[0] as f64, x[1] as f64]))
                .collect()),
            UvSource::Project { tolerance } => {
                let surface = self.surface;
                let projector = self
                    .projector
                    .get_or_insert_with(|| Projector::new(surface));
                // each position not seen before, at its first vertex, projected in parallel
                let mut first = HashMap::new();
                for (k, x) in positions.iter().enumerate() {
                    let key = position_key(x);
                    if !self.projected.contains_key(&key) {
                        first.entry(key).or_insert(k);
                    }
                }
                let mut todo: Vec<usize> = first.into_values().collect();
                todo.sort_unstable();
                let found: Vec<([f64; 2], f64)> = todo
                    .par_iter()
                    .map(|&k| {
                        let p = positions[k].map(|c| c as f64);
                        let (uv, distance) = projector.project(p);
                        (projector.snap(uv, p, distance), distance)
                    })
                    .collect();
                for (&k, &(uv, distance)) in todo.iter().zip(&found) {
                    // a NaN distance (the surface is not finite there) is rejected too
                    if distance.is_nan() || distance > tolerance {
                        let x = positions[k];
                        return Err(err(format!(
                            "{at} vertex {k} at ({}, {}, {}) is {distance:e} from the surface, \
                             farther than the tolerance {tolerance:e}",
                            x[0], x[1], x[2]
                        )));
                    }
                    self.projected.insert(position_key(&positions[k]), uv);
                }
                let out = positions
                    .iter()
                    .map(|x| self.projected[&position_key(x)])
                    .collect();
                Ok(out)
            }
        }
    }
}

/// The gap between |x| rounded to `f32` and the next `f32` above it: at least
/// twice the rounding error of storing x as `f32`.
fn f32_ulp(x: f64) -> f64 {
    let f = (x as f32).abs();
    if f.is_finite() {
        (f32::from_bits(f.to_bits() + 1) - f) as f64
    } else {
        f64::INFINITY
    }
}

/// A (u, v) stored as `f32` is put back onto a domain edge it is within `f32`
/// rounding of: the edges of most domains (π/2, 2π, …) are no `f32`, and
/// without this a boundary node would come back just outside the domain, or
/// just inside it and no longer on the boundary.
fn snap_stored(domain: &Domain, mut uv: [f64; 2]) -> [f64; 2] {
    let edges = [[domain.u0, domain.u1], [domain.v0, domain.v1]];
    for (c, [lo, hi]) in uv.iter_mut().zip(edges) {
        for edge in [lo, hi] {
            if (*c - edge).abs() <= f32_ulp(edge) {
                *c = edge;
            }
        }
    }
    uv
}

/// The bits of a position, with −0 as +0.
fn position_key(x: &[f32; 3]) -> [u32; 3] {
    x.map(|c| (c + 0.0).to_bits())
}

/// The extras the encoder writes on the glTF mesh.
#[derive(Deserialize)]
struct Extras {
    beltrami: Option<BeltramiExtras>,
}

#[derive(Deserialize)]
struct BeltramiExtras {
    cells: Vec<ExtrasCell>,
}

/// One cell of the extras: a list of integers, read without a vector.
struct ExtrasCell(RawCell);

impl<'de> Deserialize<'de> for ExtrasCell {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> serde::de::Visitor<'de> for V {
            type Value = ExtrasCell;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("a list of node indices")
            }
            fn visit_seq<A: serde::de::SeqAccess<'de>>(
                self,
                mut seq: A,
            ) -> Result<ExtrasCell, A::Error> {
                let mut cell = RawCell::default();
                while let Some(i) = seq.next_element::<i64>()? {
                    cell.push(i);
                }
                Ok(ExtrasCell(cell))
            }
        }
        d.deserialize_seq(V)
    }
}

/// The cells in a mesh's extras, if they are there in the encoder's shape.
fn extras_cells(raw: &RawValue) -> Option<Vec<RawCell>> {
    let cells = serde_json::from_str::<Extras>(raw.get())
        .ok()?
        .beltrami?
        .cells;
    Some(cells.into_iter().map(|c| c.0).collect())
}

/// The extras the encoder writes, `{"beltrami":{"cells":[[a,b,c],…]}}`,
/// serialised straight from the cells (a `serde_json::Value` of them was
/// five allocations a cell).
fn extras_json(cells: &[Cell]) -> String {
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

/// Whether `indices` are exactly the encoder's triangles of `cells`.
fn is_split_of(cells: &[RawCell], indices: &[u32]) -> bool {
    let mut k = 0;
    for c in cells {
        let (corners, nodes): (&[usize], _) = match c.nodes() {
            Some(n @ [_, _, _]) => (&[0, 1, 2], n),
            Some(n @ [_, _, _, _]) => (&[0, 1, 2, 0, 2, 3], n),
            _ => return false,
        };
        for &j in corners {
            if indices.get(k).map(|&i| i as i64) != Some(nodes[j]) {
                return false;
            }
            k += 1;
        }
    }
    k == indices.len()
}

/// Merges the primitives, one node per distinct (position, (u, v)).
fn weld(raw: &[RawPrimitive]) -> Result<Mesh, FormatError> {
    let mut nodes: HashMap<([u32; 3], [u64; 2]), usize> = HashMap::new();
    let mut uv = Vec::new();
    let mut cells = Vec::new();
    for p in raw {
        let node_of: Vec<usize> = p
            .positions
            .iter()
            .zip(&p.uv)
            .map(|(x, w)| {
                let key = (position_key(x), w.map(|c| (c + 0.0).to_bits()));
                *nodes.entry(key).or_insert_with(|| {
                    uv.push(*w);
                    uv.len() - 1
                })
            })
            .collect();
        let corner = |k: usize| p.indices.as_ref().map_or(k, |i| i[k] as usize);
        let corners = p.indices.as_ref().map_or(p.positions.len(), Vec::len);
        for t in 0..corners / 3 {
            let v = [corner(3 * t), corner(3 * t + 1), corner(3 * t + 2)];
            let n = v.map(|k| node_of[k]);
            for (a, b) in [(0, 1), (1, 2), (0, 2)] {
                if n[a] == n[b] {
                    return Err(err(format!(
                        "{} triangle {t} is degenerate: its vertices {} and {} are the same node \
                         (same position and (u, v))",
                        p.at, v[a], v[b]
                    )));
                }
            }
            cells.push(Cell::Tri(n));
        }
    }
    Ok(Mesh::new(uv, cells))
}

// ---------------------------------------------------------------------------
// Projection onto the surface
// ---------------------------------------------------------------------------

/// Samples per side of the coarse grid that starts the projection.
const GRID: usize = 64;
/// Grid samples the Gauss–Newton iteration is started from, nearest first.
const STARTS: usize = 3;
const MAX_ITERATIONS: usize = 100;

/// Finds the (u, v) of the surface point nearest to a point in space.
struct Projector<'a> {
    surface: &'a dyn Surface,
    domain: Domain,
    /// (u, v) and x(u, v) of the coarse grid (non-finite samples left out).
    samples: Vec<([f64; 2], [f64; 3])>,
}

impl<'a> Projector<'a> {
    fn new(surface: &'a dyn Surface) -> Self {
        let d = surface.domain();
        let at = |k: usize, lo: f64, hi: f64| {
            if k == GRID - 1 {
                hi
            } else {
                lo + (hi - lo) * k as f64 / (GRID - 1) as f64
            }
        };
        let samples = (0..GRID * GRID)
            .map(|k| [at(k / GRID, d.u0, d.u1), at(k % GRID, d.v0, d.v1)])
            .map(|uv| (uv, surface.position(uv[0], uv[1])))
            .filter(|(_, x)| x.iter().all(|c| c.is_finite()))
            .collect();
        Self {
            surface,
            domain: d,
            samples,
        }
    }

    /// The (u, v) in the domain whose x(u, v) is nearest to `p`, and the distance.
    fn project(&self, p: [f64; 3]) -> ([f64; 2], f64) {
        let mut best = [(f64::INFINITY, usize::MAX); STARTS];
        for (k, (_, x)) in self.samples.iter().enumerate() {
            let d = dist2(*x, p);
            if d < best[STARTS - 1].0 {
                best[STARTS - 1] = (d, k);
                best.sort_by(|a, b| a.0.total_cmp(&b.0));
            }
        }
        let exact = 1e-14 * (1.0 + dot(p, p).sqrt());
        let mut found = ([f64::NAN; 2], f64::INFINITY);
        for &(_, k) in best.iter().filter(|(_, k)| *k != usize::MAX) {
            let (uv, distance) = self.refine(self.samples[k].0, p);
            if distance < found.1 {
                found = (uv, distance);
            }
            if found.1 <= exact {
                break;
            }
        }
        found
    }

    /// A projected (u, v) near a domain edge is put onto the edge when the
    /// surface point there is as close to `p` as `p`'s own `f32` rounding
    /// allows (for the same reason as [`snap_stored`]).
    fn snap(&self, mut uv: [f64; 2], p: [f64; 3], distance: f64) -> [f64; 2] {
        let d = &self.domain;
        let storage = p.iter().map(|&c| f32_ulp(c)).fold(0.0, f64::max) * 3f64.sqrt();
        let near = 1e-4 * d.width().max(d.height());
        for (axis, edges) in [(0, [d.u0, d.u1]), (1, [d.v0, d.v1])] {
            for edge in edges {
                if uv[axis] != edge && (uv[axis] - edge).abs() <= near {
                    let mut on = uv;
                    on[axis] = edge;
                    if dist2(self.surface.position(on[0], on[1]), p).sqrt() <= distance + storage {
                        uv = on;
                    }
                }
            }
        }
        uv
    }

    /// Gauss–Newton on |x(u, v) − p|² with the exact x_u, x_v, kept inside the
    /// domain: a coordinate on a domain edge whose step points outward is held
    /// there and the other is solved alone; steps are halved until the
    /// distance does not grow.
    fn refine(&self, start: [f64; 2], p: [f64; 3]) -> ([f64; 2], f64) {
        let d = &self.domain;
        let lo = [d.u0, d.v0];
        let hi = [d.u1, d.v1];
        let clamp = |w: [f64; 2]| [w[0].clamp(d.u0, d.u1), w[1].clamp(d.v0, d.v1)];
        let settled = 1e-15 * d.diameter().max(1.0);
        let mut uv = start;
        let mut jet = self.surface.jet(uv[0], uv[1]);
        let mut f = dist2(jet.x, p);
        for _ in 0..MAX_ITERATIONS {
            let r = sub(jet.x, p);
            let (a11, a12, a22) = (
                dot(jet.xu, jet.xu),
                dot(jet.xu, jet.xv),
                dot(jet.xv, jet.xv),
            );
            let g = [dot(jet.xu, r), dot(jet.xv, r)];
            let det = a11 * a22 - a12 * a12;
            let mut step = if det > 0.0 {
                [
                    (a12 * g[1] - a22 * g[0]) / det,
                    (a12 * g[0] - a11 * g[1]) / det,
                ]
            } else {
                [0.0, 0.0]
            };
            let outward = |s: [f64; 2], i: usize| {
                (uv[i] <= lo[i] && s[i] < 0.0) || (uv[i] >= hi[i] && s[i] > 0.0)
            };
            if outward(step, 0) {
                step = [0.0, if a22 > 0.0 { -g[1] / a22 } else { 0.0 }];
                if outward(step, 1) {
                    step[1] = 0.0;
                }
            } else if outward(step, 1) {
                step = [if a11 > 0.0 { -g[0] / a11 } else { 0.0 }, 0.0];
                if outward(step, 0) {
                    step[0] = 0.0;
                }
            }
            if !(step[0].is_finite() && step[1].is_finite()) || step == [0.0, 0.0] {
                break;
            }
            let mut t = 1.0;
            let mut accepted = None;
            for _ in 0..40 {
                let trial = clamp([uv[0] + t * step[0], uv[1] + t * step[1]]);
                let ft = dist2(self.surface.position(trial[0], trial[1]), p);
                if ft <= f {
                    accepted = Some((trial, ft));
                    break;
                }
                t *= 0.5;
            }
            let Some((next, fnext)) = accepted else { break };
            let moved = (next[0] - uv[0]).hypot(next[1] - uv[1]);
            uv = next;
            f = fnext;
            jet = self.surface.jet(uv[0], uv[1]);
            if moved <= settled {
                break;
            }
        }
        (uv, f.sqrt())
    }
}

// ---------------------------------------------------------------------------
// Writing
// ---------------------------------------------------------------------------

/// The mesh as binary glTF (`.glb`): one vertex per node with POSITION,
/// NORMAL, TEXCOORD_0 and, given the per-cell quality (one entry per cell),
/// COLOR_0; the cells in the mesh's extras.
///
/// # Panics
///
/// When the mesh is too large for glTF (more than 4 GiB of data).
pub fn encode_glb(
    mesh: &Mesh,
    surface: &dyn Surface,
    cell_quality: Option<&[CellQuality]>,
) -> Vec<u8> {
    let glb = glb_chunks(mesh, surface, cell_quality);
    if let Err(e) = fits_a_glb(&glb) {
        panic!("{e}");
    }
    glb.to_vec().expect("writing to a Vec cannot fail")
}

/// [`encode_glb`] into `w`: the same bytes, written from the document's two
/// chunks without the whole file formed in memory first (at 10⁶ nodes a
/// copy of 90 MB). A mesh too large for a `.glb` is an error here.
pub fn encode_glb_to(
    mesh: &Mesh,
    surface: &dyn Surface,
    cell_quality: Option<&[CellQuality]>,
    w: &mut dyn std::io::Write,
) -> std::io::Result<()> {
    let glb = glb_chunks(mesh, surface, cell_quality);
    fits_a_glb(&glb)?;
    glb.to_writer(w).map_err(|e| match e {
        ::gltf::Error::Io(e) => e,
        other => std::io::Error::other(other.to_string()),
    })
}

/// The `.glb` of a mesh as its JSON and BIN chunks.
fn glb_chunks(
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
fn glb_length(glb: &::gltf::binary::Glb<'_>) -> usize {
    let chunk = |len: usize| 8 + len.div_ceil(4) * 4;
    12 + chunk(glb.json.len()) + glb.bin.as_ref().map_or(0, |b| chunk(b.len()))
}

/// Whether a `.glb` of these chunks can state its length (a u32).
fn fits_a_glb(glb: &::gltf::binary::Glb<'_>) -> std::io::Result<()> {
    let length = glb_length(glb);
    if u32::try_from(length).is_err() {
        return Err(std::io::Error::new(
            std::io::ErrorKind::InvalidInput,
            format!("the mesh is too large for a .glb ({length} bytes)"),
        ));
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
fn deviation_colour(deg: f64) -> [u8; 4] {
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
fn positions_and_normals(mesh: &Mesh, surface: &dyn Surface) -> (Vec<[f64; 3]>, Vec<[f64; 3]>) {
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

    #[allow(clippy::too_many_arguments)]
    fn push_accessor(
        &mut self,
        bytes: &[u8],
        target: gltf_json::buffer::Target,
        count: usize,
        component: ComponentType,
        ty: Type,
        normalized: bool,
        min_max: Option<([f32; 3], [f32; 3])>,
    ) -> Index<gltf_json::Accessor> {
        let view = self.push_view(bytes, target);
        self.root.push(gltf_json::Accessor {
            buffer_view: Some(view),
            byte_offset: None,
            count: USize64::from(count),
            component_type: Checked::Valid(GenericComponentType(component)),
            extensions: None,
            extras: None,
            type_: Checked::Valid(ty),
            min: min_max.map(|(lo, _)| serde_json::json!(lo)),
            max: min_max.map(|(_, hi)| serde_json::json!(hi)),
            normalized,
            sparse: None,
        })
    }
}

fn f32_bytes<const N: usize>(items: &[[f32; N]]) -> Vec<u8> {
    items
        .iter()
        .flatten()
        .flat_map(|c| c.to_le_bytes())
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
    let positions: Vec<[f32; 3]> = xyz.iter().map(|x| x.map(|c| c as f32)).collect();
    let mut lo = [f32::INFINITY; 3];
    let mut hi = [f32::NEG_INFINITY; 3];
    for x in &positions {
        for k in 0..3 {
            lo[k] = lo[k].min(x[k]);
            hi[k] = hi[k].max(x[k]);
        }
    }
    let normals: Vec<[f32; 3]> = normals.iter().map(|x| x.map(|c| c as f32)).collect();
    let texcoords: Vec<[f32; 2]> = mesh.uv.iter().map(|p| p.map(|c| c as f32)).collect();

    let mut attributes = BTreeMap::new();
    let position = w.push_accessor(
        &f32_bytes(&positions),
        ArrayBuffer,
        n,
        ComponentType::F32,
        Type::Vec3,
        false,
        Some((lo, hi)),
    );
    attributes.insert(Checked::Valid(Semantic::Positions), position);
    let normal = w.push_accessor(
        &f32_bytes(&normals),
        ArrayBuffer,
        n,
        ComponentType::F32,
        Type::Vec3,
        false,
        None,
    );
    attributes.insert(Checked::Valid(Semantic::Normals), normal);
    let texcoord = w.push_accessor(
        &f32_bytes(&texcoords),
        ArrayBuffer,
        n,
        ComponentType::F32,
        Type::Vec2,
        false,
        None,
    );
    attributes.insert(Checked::Valid(Semantic::TexCoords(0)), texcoord);
    if let Some(quality) = cell_quality {
        let colours: Vec<u8> = node_colours(mesh, quality).into_iter().flatten().collect();
        let colour = w.push_accessor(
            &colours,
            ArrayBuffer,
            n,
            ComponentType::U8,
            Type::Vec4,
            true,
            None,
        );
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
    let indices = w.push_accessor(
        &index_bytes,
        ElementArrayBuffer,
        indices.len(),
        ComponentType::U32,
        Type::Scalar,
        false,
        None,
    );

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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::solver::generate::{self, Diagonal, SplitMix64};
    use crate::solver::quality;
    use crate::solver::surface::Builtin;
    use crate::solver::vec3::cross;
    use serde_json::{Value, json};

    const NO_LIMITS: GltfLimits = GltfLimits {
        max_vertices: usize::MAX,
        max_triangles: usize::MAX,
    };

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
        let tris = generate::split_triangles(d, nu, nv, Diagonal::AntiDiagonal).unwrap();
        let mut cells = vec![];
        for (k, c) in quads.cells.iter().enumerate() {
            if k % 2 == 0 {
                cells.push(*c)
            } else {
                cells.extend_from_slice(&tris.cells[2 * k..2 * k + 2])
            }
        }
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
        let p = [
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [1.0, 1.0, 0.0],
            [0.0, 0.0, 0.0],
            [1.0, 1.0, 0.0],
            [0.0, 1.0, 0.0],
        ];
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
        let whole = encode_glb(&mesh, &s, None);
        let mut streamed = Vec::new();
        encode_glb_to(&mesh, &s, None, &mut streamed).unwrap();
        assert_eq!(streamed, whole);
        let stated = u32::from_le_bytes(whole[8..12].try_into().unwrap()) as usize;
        assert_eq!(stated, whole.len());
        assert_eq!(glb_length(&glb_chunks(&mesh, &s, None)), whole.len());
    }

    #[test]
    fn glb_round_trip_keeps_cells_and_uv() {
        let s = Builtin::Corkscrew;
        let d = s.domain();
        for m in [generate::structured(&d, 9, 6).unwrap(), hybrid(&d, 7, 5)] {
            let (_, per_cell) = quality::assess(&m.cells, &m.uv, &s);
            for q in [None, Some(per_cell.as_slice())] {
                let back = decode(&encode_glb(&m, &s, q), UvSource::Texcoord, &s, &NO_LIMITS);
                let back = back.unwrap();
                assert_eq!(back.cells, m.cells);
                assert_eq!(back.uv, f32_uv(&m, &d));
                assert_same_boundary(&back, &m, &d);
            }
        }
    }

    #[test]
    fn gltf_round_trip_keeps_cells_and_uv() {
        let s = Builtin::Corkscrew;
        let d = s.domain();
        for m in [generate::structured(&d, 9, 6).unwrap(), hybrid(&d, 7, 5)] {
            let (_, per_cell) = quality::assess(&m.cells, &m.uv, &s);
            let bytes = encode_gltf(&m, &s, Some(&per_cell));
            assert!(bytes.starts_with(b"{"));
            let back = decode(&bytes, UvSource::Texcoord, &s, &NO_LIMITS).unwrap();
            assert_eq!(back.cells, m.cells);
            assert_eq!(back.uv, f32_uv(&m, &d));
            assert_same_boundary(&back, &m, &d);
        }
    }

    #[test]
    fn output_layout_and_attributes() {
        let s = Builtin::Corkscrew;
        let m = hybrid(&s.domain(), 7, 5);
        let (_, per_cell) = quality::assess(&m.cells, &m.uv, &s);
        let out = encode_glb(&m, &s, Some(&per_cell));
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
        let plain = ::gltf::Gltf::from_slice(&encode_glb(&m, &s, None)).unwrap();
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
        let back = read(&encode_glb(&m, &Cone, None)).unwrap();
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
        let p = [
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [1.0, 1.0, 0.0],
            [0.0, 1.0, 0.0],
        ];
        let tc: Vec<[f32; 2]> = p.iter().map(|x| [x[0], x[1]]).collect();
        let (v, bin) = doc(&p, Some(&tc), Some(&[0, 1, 2, 0, 2, 3]));
        let m = read(&glb(&v, &bin)).unwrap();
        assert_eq!(m.cells, vec![Cell::Tri([0, 1, 2]), Cell::Tri([0, 2, 3])]);
        assert_eq!(m.uv.len(), 4);
    }

    #[test]
    fn an_empty_mesh_is_a_file_with_nothing_to_read() {
        let s = Builtin::Plane;
        for out in [
            encode_glb(&Mesh::default(), &s, None),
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
        let p = [
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [1.0, 1.0, 0.0],
            [0.0, 0.0, 0.0],
            [1.0, 1.0, 0.0],
            [0.0, 1.0, 0.0],
        ];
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
            &encode_glb(&m, &s, None),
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
    fn projection_inverts_the_corkscrew() {
        let s = Builtin::Corkscrew;
        let d = s.domain();
        let proj = Projector::new(&s);
        let mut rng = SplitMix64::new(3);
        let mut points: Vec<[f64; 2]> = (0..200)
            .map(|_| {
                [
                    d.u0 + d.width() * rng.next_f64(),
                    -1.3 + 2.6 * rng.next_f64(),
                ]
            })
            .collect();
        // on the domain's u edges and near the corners of the sample grid
        points.extend([[0.0, 0.3], [d.u1, -0.7], [d.u1, 1.3], [1e-3, -1.3]]);
        for uv in points {
            let (got, distance) = proj.project(s.position(uv[0], uv[1]));
            assert!(
                (got[0] - uv[0]).abs() < 1e-9 && (got[1] - uv[1]).abs() < 1e-9,
                "{uv:?} -> {got:?}"
            );
            assert!(distance < 1e-12, "{distance}");
        }
    }

    #[test]
    fn project_reads_positions_and_rejects_points_off_the_surface() {
        let s = Builtin::Corkscrew;
        let sub_domain = Domain::new(0.5, 5.5, -1.2, 1.2);
        let m = hybrid(&sub_domain, 7, 6);
        let source = UvSource::Project { tolerance: 1e-5 };
        let back = decode(&encode_glb(&m, &s, None), source, &s, &NO_LIMITS).unwrap();
        assert_eq!(back.cells, m.cells);
        for (a, b) in back.uv.iter().zip(&m.uv) {
            assert!((a[0] - b[0]).abs() < 1e-5 && (a[1] - b[1]).abs() < 1e-5);
        }
        // nodes on the domain's edges u = 0 and u = 2π come back on them
        let d = s.domain();
        let m = hybrid(&Domain::new(d.u0, d.u1, -1.2, 1.2), 9, 6);
        let back = decode(&encode_glb(&m, &s, None), source, &s, &NO_LIMITS).unwrap();
        assert_same_boundary(&back, &m, &d);
        for (a, b) in back.uv.iter().zip(&m.uv) {
            assert!((a[0] - b[0]).abs() < 1e-5 && (a[1] - b[1]).abs() < 1e-5);
        }
        // and on a graph, on all four edges
        let g = Builtin::MonkeySaddle;
        let m = hybrid(&g.domain(), 6, 7);
        let back = decode(&encode_glb(&m, &g, None), source, &g, &NO_LIMITS).unwrap();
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
            message(decode(&bytes(&doc(&p, None, None).0), bad, &s, &NO_LIMITS))
                .contains("tolerance")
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
        let good = encode_glb(&m, &s, None);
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
        // index out of range
        let (v, bin) = doc(&p, Some(&tc), Some(&[0, 1, 3]));
        let e = message(read(&glb(&v, &bin)));
        assert_eq!(
            e,
            "mesh 0 primitive 0: index 2 is 3, but the primitive has 3 vertices"
        );
        // non-finite position and texcoord
        let mut q = p;
        q[1][2] = f32::NAN;
        let (v, bin) = doc(&q, Some(&tc), None);
        let e = message(read(&glb(&v, &bin)));
        assert!(
            e.starts_with("mesh 0 primitive 0 vertex 1 has a non-finite POSITION"),
            "{e}"
        );
        let mut t = tc;
        t[2][0] = f32::INFINITY;
        let (v, bin) = doc(&p, Some(&t), None);
        let e = message(read(&glb(&v, &bin)));
        assert!(
            e.starts_with("mesh 0 primitive 0 vertex 2 has a non-finite TEXCOORD_0"),
            "{e}"
        );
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
            encode_glb(&m, &s, Some(&per_cell)),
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
}
