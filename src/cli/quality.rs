//! `beltrami quality`.

use super::input::{load_mesh, load_surface};
use super::{CliError, QualityArgs};
use crate::solver::quality::QualityReport;

pub fn run_quality(args: &QualityArgs) -> Result<(), CliError> {
    let surface = load_surface(&args.surface)?;
    let mut mesh = load_mesh(&args.mesh, surface.as_ref())?;
    let report = QualityReport::of(&mut mesh, surface.as_ref(), args.cells)
        .map_err(|e| CliError::input(format!("mesh '{}': {e}", args.mesh.display())))?;
    println!(
        "{}",
        serde_json::to_string_pretty(&report).expect("serialisable")
    );
    Ok(())
}
