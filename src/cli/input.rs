//! Reading the inputs of a command: surfaces and meshes.

use std::path::Path;

use super::CliError;
use crate::formats::json;
use crate::solver::Mesh;
use crate::solver::surface::{Surface, SurfaceSpec};

/// A surface from a built-in name, `@file.json`, or an inline JSON definition
/// (`{"kind": …}`).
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

/// A mesh from a file in the JSON mesh format (shape and index checks; the
/// geometric checks come with the surface).
pub fn load_mesh(path: &Path) -> Result<Mesh, CliError> {
    let name = path.display();
    let bytes =
        std::fs::read(path).map_err(|e| CliError::input(format!("mesh file '{name}': {e}")))?;
    json::decode(&bytes).map_err(|e| CliError::input(format!("mesh '{name}': {e}")))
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
