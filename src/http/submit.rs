//! Reading a job submission (`POST /v1/jobs`) or a quality request: the
//! surface, the parameters and the mesh, each checked with an error that
//! names the field at fault.
//!
//! JSON body: `{"mesh": <JSON mesh> | {"generate": "structured:101x51"},
//! "surface": {…}, "params": {…}}`. Multipart body: a `spec` part (the same
//! JSON without `mesh`, plus an optional `uv_source`) and a `mesh` file part:
//! `.glb`, `.gltf` with embedded buffers, or a JSON mesh, recognised by the
//! part's glTF content type, then the `glTF` magic bytes, then the file
//! name, then an `asset` member; anything else is read as a JSON mesh.

use axum::extract::Multipart;
use serde::Deserialize;
use serde_json::value::RawValue;

use super::error::{ApiError, ApiResult};
use crate::config::Limits;
use crate::formats::gltf::{self, GltfLimits, UvSource};
use crate::formats::json;
use crate::jobs::{JobSpec, MeshInfo};
use crate::solver::generate::GenerateSpec;
use crate::solver::surface::{Surface, SurfaceSpec};
use crate::solver::{Mesh, Params, SolveError};

/// A checked submission: what to store.
pub struct Submission {
    pub spec: JobSpec,
    pub surface: Box<dyn Surface>,
    pub mesh: Mesh,
}

/// The top level of a JSON request, each part kept raw so that its errors
/// can name it.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawRequest<'a> {
    #[serde(borrow, default)]
    mesh: Option<&'a RawValue>,
    #[serde(borrow, default)]
    surface: Option<&'a RawValue>,
    #[serde(borrow, default)]
    params: Option<&'a RawValue>,
    #[serde(borrow, default)]
    uv_source: Option<&'a RawValue>,
}

/// How the (u, v) of glTF vertices are found (multipart glTF uploads).
#[derive(Clone, Copy, Debug, Default, Deserialize)]
#[serde(rename_all = "snake_case")]
enum UvSourceSpec {
    /// TEXCOORD_0 holds (u, v).
    #[default]
    Texcoord,
    /// u = x, v = y (explicit surfaces z = f(x, y)).
    PositionXy,
    /// Invert x(u, v) for every POSITION.
    Project,
}

/// Largest distance of a projected glTF vertex from the surface.
pub const PROJECT_TOLERANCE: f64 = 1e-6;

fn json_error(e: serde_json::Error, field: &str) -> ApiError {
    use serde_json::error::Category;
    match e.classify() {
        Category::Syntax | Category::Eof | Category::Io => ApiError::bad_json(e),
        Category::Data => ApiError::invalid(
            &format!("invalid-{}", field.split('.').next().unwrap_or(field)),
            field,
            format!("{field}: {e}"),
        ),
    }
}

/// `raw` must be a JSON object (serde's derived structs would also take an
/// array of the field values).
fn object<'a>(raw: &'a RawValue, field: &str) -> ApiResult<&'a RawValue> {
    if raw.get().trim_start().starts_with('{') {
        Ok(raw)
    } else {
        let slug = match field {
            "surface" => "invalid-surface",
            "params" => "invalid-params",
            "mesh" => "invalid-mesh",
            _ => "invalid-request",
        };
        Err(ApiError::invalid(
            slug,
            field,
            format!("{field} must be a JSON object"),
        ))
    }
}

fn read_request<'a>(bytes: &'a [u8], field: &str) -> ApiResult<RawRequest<'a>> {
    let top: &RawValue = serde_json::from_slice(bytes).map_err(ApiError::bad_json)?;
    object(top, field)?;
    serde_json::from_str(top.get()).map_err(|e| {
        use serde_json::error::Category;
        match e.classify() {
            Category::Data => ApiError::invalid("invalid-request", field, format!("{field}: {e}")),
            _ => ApiError::bad_json(e),
        }
    })
}

fn surface_of(raw: Option<&RawValue>) -> ApiResult<(SurfaceSpec, Box<dyn Surface>)> {
    let raw = raw.ok_or_else(|| {
        ApiError::invalid("invalid-surface", "surface", "the request has no `surface`")
    })?;
    let spec: SurfaceSpec = serde_json::from_str(object(raw, "surface")?.get())
        .map_err(|e| json_error(e, "surface"))?;
    let surface = spec
        .build()
        .map_err(|e| ApiError::invalid("invalid-surface", "surface", format!("surface: {e}")))?;
    Ok((spec, surface))
}

fn params_of(raw: Option<&RawValue>, limits: &Limits) -> ApiResult<Params> {
    let params: Params = match raw {
        Some(raw) => serde_json::from_str(object(raw, "params")?.get())
            .map_err(|e| json_error(e, "params"))?,
        None => Params::default(),
    };
    if let Err(SolveError::Param { field, message }) = params.validate() {
        return Err(ApiError::invalid(
            "invalid-params",
            &format!("params.{field}"),
            format!("params.{field} {message}"),
        ));
    }
    if params.max_iterations > limits.max_iterations {
        return Err(ApiError::invalid(
            "limit-exceeded",
            "params.max_iterations",
            format!(
                "params.max_iterations is {}, the limit is {}",
                params.max_iterations, limits.max_iterations
            ),
        ));
    }
    Ok(params)
}

fn check_size(nodes: usize, cells: usize, limits: &Limits) -> ApiResult<()> {
    if nodes > limits.max_nodes {
        return Err(ApiError::invalid(
            "limit-exceeded",
            "mesh",
            format!(
                "the mesh has {nodes} nodes, the limit is {}",
                limits.max_nodes
            ),
        ));
    }
    if cells > limits.max_cells {
        return Err(ApiError::invalid(
            "limit-exceeded",
            "mesh",
            format!(
                "the mesh has {cells} cells, the limit is {}",
                limits.max_cells
            ),
        ));
    }
    Ok(())
}

/// `{"generate": "structured:101x51"}` as the mesh.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Generate {
    generate: String,
}

fn validated(mut mesh: Mesh, surface: &dyn Surface, limits: &Limits) -> ApiResult<Mesh> {
    check_size(mesh.uv.len(), mesh.cells.len(), limits)?;
    mesh.validate(&surface.domain())
        .map_err(|e| ApiError::invalid("invalid-mesh", "mesh", format!("mesh: {e}")))?;
    Ok(mesh)
}

/// The mesh of a JSON request: a JSON mesh or a generator spec.
fn mesh_of(
    raw: Option<&RawValue>,
    surface: &dyn Surface,
    limits: &Limits,
) -> ApiResult<(Mesh, String)> {
    let raw =
        raw.ok_or_else(|| ApiError::invalid("invalid-mesh", "mesh", "the request has no `mesh`"))?;
    let raw = object(raw, "mesh")?;
    if let Ok(g) = serde_json::from_str::<Generate>(raw.get()) {
        let spec = GenerateSpec::parse(&g.generate)
            .map_err(|e| ApiError::invalid("invalid-mesh", "mesh.generate", e))?;
        check_size(spec.node_count(), 0, limits)?;
        let mesh = spec
            .generate(&surface.domain())
            .map_err(|e| ApiError::invalid("invalid-mesh", "mesh.generate", e))?;
        return Ok((validated(mesh, surface, limits)?, spec.to_string()));
    }
    let mesh = json::decode(raw.get().as_bytes())
        .map_err(|e| ApiError::invalid("invalid-mesh", "mesh", format!("mesh: {e}")))?;
    Ok((validated(mesh, surface, limits)?, "json".into()))
}

fn submission(
    surface: (SurfaceSpec, Box<dyn Surface>),
    params: Params,
    mesh: Mesh,
    source: String,
) -> Submission {
    let (spec, surface) = surface;
    Submission {
        spec: JobSpec {
            surface: spec,
            params,
            mesh: MeshInfo {
                nodes: mesh.uv.len(),
                cells: mesh.cells.len(),
                source,
            },
        },
        surface,
        mesh,
    }
}

/// A JSON job submission.
pub fn from_json(bytes: &[u8], limits: &Limits) -> ApiResult<Submission> {
    let raw = read_request(bytes, "body")?;
    if raw.uv_source.is_some() {
        return Err(ApiError::invalid(
            "invalid-request",
            "uv_source",
            "uv_source applies to glTF uploads (multipart `spec` part); a JSON mesh carries its (u, v)",
        ));
    }
    let surface = surface_of(raw.surface)?;
    let params = params_of(raw.params, limits)?;
    let (mesh, source) = mesh_of(raw.mesh, surface.1.as_ref(), limits)?;
    Ok(submission(surface, params, mesh, source))
}

/// A JSON quality request: `{"mesh": …, "surface": …}`.
pub fn quality_request(bytes: &[u8], limits: &Limits) -> ApiResult<(Box<dyn Surface>, Mesh)> {
    let raw = read_request(bytes, "body")?;
    if raw.params.is_some() || raw.uv_source.is_some() {
        return Err(ApiError::invalid(
            "invalid-request",
            if raw.params.is_some() {
                "params"
            } else {
                "uv_source"
            },
            "a quality request takes only `mesh` and `surface`",
        ));
    }
    let (_, surface) = surface_of(raw.surface)?;
    let (mesh, _) = mesh_of(raw.mesh, surface.as_ref(), limits)?;
    Ok((surface, mesh))
}

/// The kind of an uploaded mesh file.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MeshFormat {
    Json,
    Glb,
    Gltf,
}

impl MeshFormat {
    fn name(self) -> &'static str {
        match self {
            MeshFormat::Json => "json",
            MeshFormat::Glb => "glb",
            MeshFormat::Gltf => "gltf",
        }
    }
}

/// Recognises a mesh file by content type, then file name, then first bytes.
pub fn sniff(content_type: Option<&str>, file_name: Option<&str>, bytes: &[u8]) -> MeshFormat {
    let ct = content_type
        .unwrap_or("")
        .split(';')
        .next()
        .unwrap_or("")
        .trim();
    match ct {
        "model/gltf-binary" => return MeshFormat::Glb,
        "model/gltf+json" => return MeshFormat::Gltf,
        _ => {}
    }
    if bytes.starts_with(b"glTF") {
        return MeshFormat::Glb;
    }
    let name = file_name.unwrap_or("").to_ascii_lowercase();
    if name.ends_with(".glb") {
        return MeshFormat::Glb;
    }
    if name.ends_with(".gltf") {
        return MeshFormat::Gltf;
    }
    #[derive(Deserialize)]
    struct Probe {
        #[serde(default)]
        asset: Option<serde::de::IgnoredAny>,
    }
    match serde_json::from_slice::<Probe>(bytes) {
        Ok(Probe { asset: Some(_) }) => MeshFormat::Gltf,
        _ => MeshFormat::Json,
    }
}

/// The `spec` part of a multipart submission, read and checked.
pub struct SpecPart {
    pub surface_spec: SurfaceSpec,
    pub surface: Box<dyn Surface>,
    pub params: Params,
    /// Where the (u, v) of a glTF mesh part come from.
    pub uv_source: UvSource,
}

/// Reads the `spec` part of a multipart submission: the JSON request without
/// `mesh`, with an optional `uv_source`.
pub fn spec_part(bytes: &[u8], limits: &Limits) -> ApiResult<SpecPart> {
    let raw = read_request(bytes, "spec")?;
    if raw.mesh.is_some() {
        return Err(ApiError::invalid(
            "invalid-request",
            "spec.mesh",
            "with multipart, the mesh goes in the `mesh` part, not in `spec`",
        ));
    }
    let (surface_spec, surface) = surface_of(raw.surface)?;
    let params = params_of(raw.params, limits)?;
    let uv_source: UvSourceSpec = match raw.uv_source {
        Some(r) => serde_json::from_str(r.get()).map_err(|e| json_error(e, "uv_source"))?,
        None => UvSourceSpec::default(),
    };
    let uv_source = match uv_source {
        UvSourceSpec::Texcoord => UvSource::Texcoord,
        UvSourceSpec::PositionXy => UvSource::PositionXy,
        UvSourceSpec::Project => UvSource::Project {
            tolerance: PROJECT_TOLERANCE,
        },
    };
    Ok(SpecPart {
        surface_spec,
        surface,
        params,
        uv_source,
    })
}

/// The glTF size limits that go with the service's mesh limits: welding
/// merges vertices, so a file may have more vertices than the mesh has nodes.
pub fn gltf_limits(limits: &Limits) -> GltfLimits {
    GltfLimits {
        max_vertices: limits.max_nodes.saturating_mul(8),
        max_triangles: limits.max_cells.saturating_mul(2),
    }
}

fn multipart_error(e: axum::extract::multipart::MultipartError) -> ApiError {
    if e.status() == axum::http::StatusCode::PAYLOAD_TOO_LARGE {
        ApiError::too_large(format!("the request body is over the limit: {e}"))
    } else {
        ApiError::bad_request("invalid-multipart", format!("multipart body: {e}"))
    }
}

/// A multipart job submission: `spec` and `mesh` parts.
pub async fn from_multipart(mut multipart: Multipart, limits: &Limits) -> ApiResult<Submission> {
    let mut spec_bytes = None;
    let mut mesh_part = None;
    while let Some(field) = multipart.next_field().await.map_err(multipart_error)? {
        match field.name() {
            Some("spec") => spec_bytes = Some(field.bytes().await.map_err(multipart_error)?),
            Some("mesh") => {
                let ct = field.content_type().map(str::to_string);
                let name = field.file_name().map(str::to_string);
                let bytes = field.bytes().await.map_err(multipart_error)?;
                mesh_part = Some((ct, name, bytes));
            }
            Some(other) => {
                return Err(ApiError::invalid(
                    "invalid-request",
                    other,
                    format!("unknown part '{other}' (expected `spec` and `mesh`)"),
                ));
            }
            None => {
                return Err(ApiError::bad_request(
                    "invalid-multipart",
                    "a part has no name",
                ));
            }
        }
    }
    let spec_bytes = spec_bytes.ok_or_else(|| {
        ApiError::invalid("invalid-request", "spec", "the `spec` part is missing")
    })?;
    let (ct, name, bytes) = mesh_part
        .ok_or_else(|| ApiError::invalid("invalid-mesh", "mesh", "the `mesh` part is missing"))?;
    let SpecPart {
        surface_spec,
        surface,
        params,
        uv_source,
    } = spec_part(&spec_bytes, limits)?;
    let surface = (surface_spec, surface);
    let format = sniff(ct.as_deref(), name.as_deref(), &bytes);
    let mesh = match format {
        MeshFormat::Json => json::decode(&bytes)
            .map_err(|e| ApiError::invalid("invalid-mesh", "mesh", format!("mesh: {e}")))?,
        MeshFormat::Glb | MeshFormat::Gltf => {
            let glimits = gltf_limits(limits);
            gltf::decode(&bytes, uv_source, surface.1.as_ref(), &glimits).map_err(|e| {
                ApiError::invalid(
                    "invalid-mesh",
                    "mesh",
                    format!("mesh ({}): {e}", format.name()),
                )
            })?
        }
    };
    let mesh = validated(mesh, surface.1.as_ref(), limits)?;
    Ok(submission(surface, params, mesh, format.name().into()))
}
