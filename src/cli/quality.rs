//! `beltrami quality`.

use serde::Serialize;

use super::input::{load_mesh, load_surface};
use super::{CliError, QualityArgs};
use crate::solver::quality::{self, CellQuality, QualitySummary};
use crate::solver::surface::SurfaceInfo;

/// The quality report of a mesh on a surface.
#[derive(Debug, Serialize)]
pub struct QualityReport {
    pub surface: SurfaceInfo,
    pub cells: usize,
    /// The mesh was clockwise as a whole and was read reversed.
    pub reoriented: bool,
    #[serde(flatten)]
    pub quality: QualitySummary,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub per_cell: Option<Vec<CellQuality>>,
}

pub fn run_quality(args: &QualityArgs) -> Result<(), CliError> {
    let surface = load_surface(&args.surface)?;
    let mut mesh = load_mesh(&args.mesh)?;
    let check = mesh
        .validate(&surface.domain())
        .map_err(|e| CliError::input(format!("mesh '{}': {e}", args.mesh.display())))?;
    let (summary, per_cell) = quality::assess(&mesh.cells, &mesh.uv, surface.as_ref());
    let report = QualityReport {
        surface: surface.info(),
        cells: mesh.cells.len(),
        reoriented: check.reoriented,
        quality: summary,
        per_cell: args.cells.then_some(per_cell),
    };
    println!(
        "{}",
        serde_json::to_string_pretty(&report).expect("serialisable")
    );
    Ok(())
}
