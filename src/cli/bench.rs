//! `beltrami bench`: one table of where the time of a Picard iteration goes,
//! for generated meshes of growing size.

use std::time::Instant;

use super::input::{generate_mesh, generate_spec, load_surface, parallelism};
use super::{BenchArgs, CliError};
use crate::solver::{self, Control, IterationInfo, Params, StopRule};

/// Peak resident memory of this process so far (VmHWM of /proc/self/status),
/// in MiB; None where the file does not exist.
fn peak_mib() -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kib: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib / 1024.0)
}

pub fn run_bench(args: &BenchArgs) -> Result<(), CliError> {
    let surface = load_surface(&args.surface)?;
    let params = Params {
        max_iterations: args.iterations,
        stop: StopRule::Iterations,
        ..Params::default()
    };
    // bad input fails before the table starts: one line on stderr, exit 2
    params.validate().map_err(CliError::input)?;
    let specs = args
        .generate
        .iter()
        .map(|s| generate_spec(s))
        .collect::<Result<Vec<_>, _>>()?;
    let parallelism = parallelism(args.threads);
    println!(
        "{:>9} {:>9} {:>5} | {:>8} {:>8} {:>8} {:>8} {:>8} {:>8} | {:>8} {:>8} | {:>8} {:>9} {:>8} {:>9}",
        "nodes",
        "cells",
        "iters",
        "metric",
        "assembly",
        "linear",
        "fold",
        "quality",
        "total",
        "first",
        "then",
        "setup_s",
        "total_s",
        "cg/solve",
        "peak_MiB"
    );
    for spec in &specs {
        let mesh = generate_mesh(spec, surface.as_ref())?;
        // the end of every iteration, to tell the first (which sets the
        // linear solver up and starts CG cold) from the ones after it
        let mut ends: Vec<Instant> = Vec::with_capacity(args.iterations);
        let mut progress = |_: &IterationInfo| {
            ends.push(Instant::now());
            Control::Continue
        };
        let adapted = solver::adapt_owned(
            mesh,
            surface.as_ref(),
            &params,
            parallelism,
            args.linear_solver.into(),
            &mut progress,
        )
        .map_err(|e| CliError::Failure(e.to_string()))?;
        let r = &adapted.report;
        let p = r.solver.phases;
        let per = |s: f64| 1e3 * s / r.iterations.max(1) as f64;
        let linear = r.solver.linear;
        let total = p.target_metric + p.assembly + p.linear + p.fold_guard + p.quality;
        let (first, then) = match (ends.first(), ends.last()) {
            (Some(a), Some(b)) if ends.len() > 1 => {
                let later = (*b - *a).as_secs_f64();
                (total - later, later / (ends.len() - 1) as f64)
            }
            _ => (total, f64::NAN),
        };
        println!(
            "{:>9} {:>9} {:>5} | {:>8.1} {:>8.1} {:>8.1} {:>8.1} {:>8.1} {:>8.1} | {:>8.1} {:>8.1} | {:>8.2} {:>9.2} {:>8.1} {:>9.0}",
            r.nodes,
            r.cells,
            r.iterations,
            per(p.target_metric),
            per(p.assembly),
            per(p.linear),
            per(p.fold_guard),
            per(p.quality),
            per(total),
            1e3 * first,
            1e3 * then,
            p.setup,
            r.seconds,
            linear.cg_iterations as f64 / linear.cg_solves.max(1) as f64,
            peak_mib().unwrap_or(f64::NAN)
        );
    }
    println!(
        "(phases in ms per iteration, their mean over all; first: the first iteration, ms, which sets the linear solver up and starts CG from the input; then: the mean of each later one, ms; peak_MiB is the process's peak so far, so run one size per process for a clean figure)"
    );
    Ok(())
}
