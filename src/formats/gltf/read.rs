//! Reading a glTF file: the container (`.glb` chunks or `.gltf` JSON), its
//! buffers (the BIN chunk or `data:` URIs, nothing else), the accessors of
//! its triangle primitives, checked against their buffers, and the (u, v) of
//! each vertex.

use std::borrow::Cow;
use std::collections::HashMap;

use base64::Engine as _;
use base64::engine::{DecodePaddingMode, GeneralPurpose, GeneralPurposeConfig};
use gltf_json::Root;
use gltf_json::accessor::{ComponentType, GenericComponentType, Type};
use gltf_json::mesh::{Mode, Semantic};
use gltf_json::validation::Checked;
use rayon::prelude::*;

use crate::formats::FormatError;
use crate::solver::surface::project::Projector;
use crate::solver::surface::{Domain, Surface};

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

pub(super) fn err(message: impl Into<String>) -> FormatError {
    FormatError::Gltf(message.into())
}

/// Parses and validates the document; returns it with the BIN chunk of a `.glb`.
pub(super) fn parse(bytes: &[u8]) -> Result<(Root, Option<Vec<u8>>), FormatError> {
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

pub(super) fn u32_at(bytes: &[u8], at: usize) -> u32 {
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
pub(super) const DATA_URI_PREFIXES: [&str; 2] = [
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
pub(super) fn resolve_buffers<'a>(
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
pub(super) struct At {
    pub(super) mesh: usize,
    primitive: usize,
}

impl std::fmt::Display for At {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "mesh {} primitive {}", self.mesh, self.primitive)
    }
}

/// One primitive to read: where it is and its accessors.
pub(super) struct PrimitiveRef {
    at: At,
    position: usize,
    texcoord: Option<usize>,
    indices: Option<usize>,
}

/// Every primitive of every mesh; all must be triangles.
pub(super) fn triangle_primitives(root: &Root) -> Result<Vec<PrimitiveRef>, FormatError> {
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
pub(super) fn check_limits(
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
pub(super) struct Elements<'a> {
    /// From the accessor's first byte to the end of its buffer view.
    data: &'a [u8],
    stride: usize,
    pub(super) count: usize,
    pub(super) component: ComponentType,
    pub(super) dims: usize,
    pub(super) normalized: bool,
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
    pub(super) fn get(&self, k: usize, c: usize) -> f64 {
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
    pub(super) fn get_index(&self, k: usize) -> u32 {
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
pub(super) fn elements<'a>(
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
pub(super) struct RawPrimitive {
    pub(super) at: At,
    pub(super) positions: Vec<[f32; 3]>,
    pub(super) uv: Vec<[f64; 2]>,
    pub(super) indices: Option<Vec<u32>>,
}

pub(super) fn read_primitive(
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
pub(super) struct UvReader<'a> {
    source: UvSource,
    surface: &'a dyn Surface,
    projector: Option<Projector<'a>>,
    projected: HashMap<[u32; 3], [f64; 2]>,
}

impl<'a> UvReader<'a> {
    pub(super) fn new(source: UvSource, surface: &'a dyn Surface) -> Self {
        Self {
            source,
            surface,
            projector: None,
            projected: HashMap::new(),
        }
    }

    pub(super) fn read(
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
                        // the distance at which an edge point is as near as
                        // the `f32` rounding of the position allows
                        let slack = p.iter().map(|&c| f32_ulp(c)).fold(0.0, f64::max) * 3f64.sqrt();
                        (projector.snap_to_edges(uv, p, distance, slack), distance)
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
pub(super) fn f32_ulp(x: f64) -> f64 {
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
pub(super) fn snap_stored(domain: &Domain, mut uv: [f64; 2]) -> [f64; 2] {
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
pub(super) fn position_key(x: &[f32; 3]) -> [u32; 3] {
    x.map(|c| (c + 0.0).to_bits())
}
