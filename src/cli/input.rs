//! Reading the inputs of a command: surfaces and meshes.

use std::path::Path;

use super::CliError;
use crate::formats::gltf::GltfLimits;
use crate::formats::json;
use crate::solver::generate::GenerateSpec;
use crate::solver::surface::{Surface, SurfaceSpec};
use crate::solver::{Mesh, Parallelism};

/// The most nodes a command takes in one mesh, generated or read from a
/// glTF file (which states its counts before anything is allocated): the
/// glTF reader's default, ten million. An adaptation peaks near 1 GiB at
/// 10⁶ nodes and grows linearly (docs/PERFORMANCE.md), so this is about as
/// large as a machine of a few tens of GiB can run; a larger request fails
/// at once with exit 2 rather than running the machine out of memory.
pub const MAX_NODES: usize = GltfLimits::DEFAULT.max_vertices;

/// `--generate SPEC` read, and refused when it asks for more than
/// [`MAX_NODES`] nodes (before anything is allocated).
pub fn generate_spec(spec: &str) -> Result<GenerateSpec, CliError> {
    let parsed = GenerateSpec::parse(spec).map_err(CliError::input)?;
    let nodes = parsed.node_count();
    if nodes > MAX_NODES {
        return Err(CliError::input(format!(
            "mesh spec `{spec}`: {nodes} nodes, more than the {MAX_NODES} a mesh may have here"
        )));
    }
    Ok(parsed)
}

/// The mesh of a [`generate_spec`] on `surface`'s domain.
pub fn generate_mesh(spec: &GenerateSpec, surface: &dyn Surface) -> Result<Mesh, CliError> {
    spec.generate(&surface.domain()).map_err(CliError::input)
}

/// A surface from a built-in name, `@file.json`, or an inline JSON definition
/// (`{"kind": …}`).
/// `--threads N` as the solver takes it: 1 is sequential, 0 one thread per core.
pub fn parallelism(threads: usize) -> Parallelism {
    match threads {
        1 => Parallelism::Sequential,
        n => Parallelism::Threads(n),
    }
}

pub fn load_surface(arg: &str) -> Result<Box<dyn Surface>, CliError> {
    let spec = if let Some(path) = arg.strip_prefix('@') {
        let text = std::fs::read(path)
            .map_err(|e| CliError::input(format!("surface file '{path}': {e}")))?;
        serde_json::from_slice::<SurfaceSpec>(&text)
            .map_err(|e| CliError::input(format!("surface file '{path}': {e}")))?
    } else if arg.trim_start().starts_with('{') {
        serde_json::from_str::<SurfaceSpec>(arg)
            .map_err(|e| CliError::input(format!("surface definition: {e}")))?
    } else {
        SurfaceSpec::builtin(arg)
    };
    spec.build()
        .map_err(|e| CliError::input(format!("surface: {e}")))
}

/// The mesh file formats, by file name: `.glb`, `.gltf`, anything else JSON.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MeshFile {
    Json,
    Glb,
    Gltf,
}

impl MeshFile {
    pub fn of(path: &Path) -> MeshFile {
        match path
            .extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase)
            .as_deref()
        {
            Some("glb") => MeshFile::Glb,
            Some("gltf") => MeshFile::Gltf,
            _ => MeshFile::Json,
        }
    }
}

/// A mesh from a file: the JSON mesh format, or `.glb` / `.gltf` with (u, v)
/// in TEXCOORD_0 (shape and index checks; the geometric checks come with
/// the surface).
pub fn load_mesh(path: &Path, surface: &dyn Surface) -> Result<Mesh, CliError> {
    let name = path.display();
    let bytes =
        std::fs::read(path).map_err(|e| CliError::input(format!("mesh file '{name}': {e}")))?;
    match MeshFile::of(path) {
        MeshFile::Json => json::decode(&bytes),
        MeshFile::Glb | MeshFile::Gltf => crate::formats::gltf::decode(
            &bytes,
            crate::formats::gltf::UvSource::Texcoord,
            surface,
            &GltfLimits::DEFAULT,
        ),
    }
    .map_err(|e| CliError::input(format!("mesh '{name}': {e}")))
}

/// Writes a mesh in the format its file name says (`.glb`, `.gltf`, else JSON).
pub fn save_mesh(
    path: &Path,
    mesh: &Mesh,
    surface: &dyn Surface,
    cell_quality: &[crate::solver::CellQuality],
) -> Result<(), CliError> {
    use std::io::Write;
    write_atomically(path, |f| match MeshFile::of(path) {
        MeshFile::Json => json::encode_to(mesh, surface, f),
        MeshFile::Glb => crate::formats::gltf::encode_glb_to(mesh, surface, Some(cell_quality), f),
        MeshFile::Gltf => f.write_all(&crate::formats::gltf::encode_gltf(
            mesh,
            surface,
            Some(cell_quality),
        )),
    })
}

/// Writes `bytes` to `path` through a temporary file in the same folder and a
/// rename, so a failed write never leaves a half-written file behind.
pub fn write_atomically(
    path: &Path,
    write: impl FnOnce(&mut std::fs::File) -> std::io::Result<()>,
) -> Result<(), CliError> {
    let fail =
        |e: std::io::Error| CliError::Failure(format!("cannot write '{}': {e}", path.display()));
    let file_name = path.file_name().ok_or_else(|| {
        CliError::input(format!("output path '{}' has no file name", path.display()))
    })?;
    let tmp = path.with_file_name(format!(
        ".{}.{}.tmp",
        file_name.to_string_lossy(),
        std::process::id()
    ));
    let result = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        write(&mut f)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if let Err(e) = result {
        let _ = std::fs::remove_file(&tmp);
        return Err(fail(e));
    }
    Ok(())
}
