//! `beltrami adapt`.

use std::io::Write;

use super::input::{
    generate_mesh, generate_spec, load_mesh, load_surface, parallelism, save_mesh, write_atomically,
};
use super::{AdaptArgs, CliError};
use crate::solver::{self, NoProgress, Params, SolveError};

/// Maps a solver error to an exit code: what the input causes is exit 2.
fn solve_error(e: SolveError) -> CliError {
    match e {
        SolveError::Param { .. }
        | SolveError::Mesh(_)
        | SolveError::Assembly(_)
        | SolveError::Linear(_)
        | SolveError::SurfaceNotFinite { .. } => CliError::input(e),
        SolveError::NotFinite { .. } | SolveError::Cancelled { .. } | SolveError::Threads(_) => {
            CliError::Failure(e.to_string())
        }
    }
}

pub fn run_adapt(args: &AdaptArgs) -> Result<(), CliError> {
    let surface = load_surface(&args.surface)?;
    let mesh = match (&args.source.mesh, &args.source.generate) {
        (Some(path), _) => load_mesh(path, surface.as_ref())?,
        (None, Some(spec)) => generate_mesh(&generate_spec(spec)?, surface.as_ref())?,
        (None, None) => return Err(CliError::input("give --mesh or --generate")),
    };
    let params = Params {
        lambda2: args.lambda2,
        metric: args.metric.into(),
        c: args.c,
        boundary: args.boundary.into(),
        max_iterations: args.max_iterations,
        tolerance: args.tolerance,
        stop: args.stop.into(),
        patience: args.patience,
        quadrature: args.quadrature.into(),
    };
    let parallelism = parallelism(args.threads);
    let adapted = solver::adapt_owned(
        mesh,
        surface.as_ref(),
        &params,
        parallelism,
        args.linear_solver.into(),
        &mut NoProgress,
    )
    .map_err(solve_error)?;
    save_mesh(
        &args.output,
        &adapted.mesh,
        surface.as_ref(),
        &adapted.cell_quality,
    )?;
    if let Some(path) = &args.report {
        write_atomically(path, |f| {
            serde_json::to_writer_pretty(&mut *f, &adapted.report)?;
            f.write_all(b"\n")
        })?;
    }
    if !args.quiet {
        let r = &adapted.report;
        eprintln!(
            "adapted {} nodes, {} cells on {}: mean deviation {:.2}° → {:.2}° (std {:.2}° → {:.2}°), {} folded cells, {} iterations (returned {}, {}), {:.2} s",
            r.nodes,
            r.cells,
            r.surface.name,
            r.initial.mean_deviation_deg,
            r.final_quality.mean_deviation_deg,
            r.initial.std_deviation_deg,
            r.final_quality.std_deviation_deg,
            r.final_quality.folded_cells,
            r.iterations,
            r.returned_iteration,
            serde_json::to_value(r.stop_reason)
                .ok()
                .and_then(|v| v.as_str().map(String::from))
                .unwrap_or_default(),
            r.seconds
        );
    }
    Ok(())
}
