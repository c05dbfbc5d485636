//! `beltrami render`: a picture of a mesh on a surface (PNG, or SVG by the
//! output's extension).

use std::io::Write;

use super::input::{load_mesh, load_surface, write_atomically};
use super::{CliError, RenderArgs};
use crate::render::{self, Options, Size};

pub fn run_render(args: &RenderArgs) -> Result<(), CliError> {
    let view = args.view.parse().map_err(CliError::input)?;
    let color = args.color.parse().map_err(CliError::input)?;
    let size: Size = args.size.parse().map_err(CliError::input)?;
    let svg = match args
        .output
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase)
        .as_deref()
    {
        Some("png") => false,
        Some("svg") => true,
        _ => {
            return Err(CliError::input(format!(
                "output '{}': the name must end in .png or .svg",
                args.output.display()
            )));
        }
    };
    let surface = load_surface(&args.surface)?;
    let mut mesh = load_mesh(&args.mesh, surface.as_ref())?;
    mesh.validate(&surface.domain())
        .map_err(|e| CliError::input(format!("mesh '{}': {e}", args.mesh.display())))?;
    let opts = Options {
        view,
        color,
        size: Some(size),
        label: args.title.clone().unwrap_or_default(),
    };
    let bytes = if svg {
        render::render_svg(&mesh, surface.as_ref(), &opts).map(String::into_bytes)
    } else {
        render::render_png(&mesh, surface.as_ref(), &opts)
    }
    .map_err(CliError::input)?;
    write_atomically(&args.output, |f| f.write_all(&bytes))
}
