//! The command-line front end: `beltrami adapt`, `beltrami quality`,
//! `beltrami surfaces`, `beltrami serve`, `beltrami worker`, `beltrami render`,
//! `beltrami repro`, `beltrami bench`. A thin shell around [`crate::solver`] and
//! [`crate::formats`].
//!
//! Exit codes: 0 success; 2 bad input (arguments, files, meshes, surfaces,
//! parameters), with one line on stderr naming the problem; 1 when the work
//! itself fails (an output file cannot be written, the solver breaks an
//! invariant).

mod adapt;
mod bench;
mod input;
mod quality;
mod render;
mod repro;
mod serve;

use std::ffi::OsString;
use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Args, Parser, Subcommand, ValueEnum};

use crate::solver::{BoundaryCondition, Quadrature, StopRule, TargetMetric};

pub use adapt::run_adapt;
pub use input::{MeshFile, load_mesh, load_surface, save_mesh};

/// Surface-mesh adaptation by the Laplace–Beltrami target-metric method.
#[derive(Debug, Parser)]
#[command(name = "beltrami", version, about, propagate_version = true)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Adapt a mesh on a surface and write the adapted mesh (and a report).
    Adapt(AdaptArgs),
    /// Print the quality report of a mesh on a surface as JSON.
    Quality(QualityArgs),
    /// List the built-in surfaces as JSON.
    Surfaces,
    /// Run the HTTP service with its job workers.
    Serve(crate::config::ServeConfig),
    /// Run only job workers, on a store other processes share
    /// (--store postgres://…); /healthz, /readyz and /metrics on --addr.
    Worker(crate::config::ServeConfig),
    /// Draw a mesh on a surface as PNG or SVG.
    Render(RenderArgs),
    /// Reproduce the paper's tables and figures.
    #[command(subcommand)]
    Repro(repro::ReproCommand),
    /// Time the Picard iteration by phase on generated meshes: one table row a mesh.
    Bench(BenchArgs),
}

#[derive(Debug, Args)]
pub struct RenderArgs {
    /// Built-in surface name, @surface.json, or an inline JSON surface definition.
    #[arg(long, value_name = "NAME|@surface.json")]
    pub surface: String,
    /// The mesh (JSON mesh format, .glb or .gltf).
    #[arg(value_name = "MESH.json|MESH.glb|MESH.gltf")]
    pub mesh: PathBuf,
    /// Output picture: .png or .svg.
    #[arg(short = 'o', long = "output", value_name = "OUT.png|OUT.svg")]
    pub output: PathBuf,
    /// parameter: cells in (u, v); surface: 3-D view of the cells on the surface.
    #[arg(long, value_name = "parameter|surface", default_value = "surface")]
    pub view: String,
    /// quality: mean deviation from orthogonality per cell; curvature: Gaussian curvature.
    #[arg(long, value_name = "quality|curvature", default_value = "quality")]
    pub color: String,
    /// Picture size WIDTHxHEIGHT, each side 64 to 4096.
    #[arg(long, value_name = "WxH", default_value = "800x600")]
    pub size: String,
    /// Caption label before the quality numbers.
    #[arg(long, value_name = "TEXT")]
    pub title: Option<String>,
}

/// `beltrami bench`.
#[derive(Debug, Args)]
pub struct BenchArgs {
    /// Surface: a catalog name or @surface.json.
    #[arg(long, value_name = "NAME|@surface.json", default_value = "table")]
    pub surface: String,
    /// Meshes to time, as `adapt --generate` takes them; one row each.
    #[arg(
        long,
        value_name = "SPEC",
        default_values_t = [
            "structured:101x101".to_string(),
            "structured:317x317".to_string(),
            "structured:1001x1001".to_string(),
        ]
    )]
    pub generate: Vec<String>,
    /// Picard iterations per mesh (stop rule `iterations`).
    #[arg(long, value_name = "N", default_value_t = 5)]
    pub iterations: usize,
    /// Solver threads (0: one per core).
    #[arg(long, value_name = "N", default_value_t = 0)]
    pub threads: usize,
    /// Linear solver, as for `adapt`.
    #[arg(long, value_enum, default_value_t = LinearSolverArg::Auto)]
    pub linear_solver: LinearSolverArg,
}

/// Where the input mesh comes from.
#[derive(Debug, Args)]
#[group(required = true, multiple = false)]
pub struct MeshSource {
    /// Input mesh: JSON mesh format, or .glb / .gltf with (u, v) in TEXCOORD_0.
    #[arg(long, value_name = "IN.json|IN.glb|IN.gltf")]
    pub mesh: Option<PathBuf>,
    /// Generate the input mesh: `structured:NUxNV`, `triangles:NUxNV` or `delaunay:N[:SEED]`.
    #[arg(long, value_name = "SPEC")]
    pub generate: Option<String>,
}

#[derive(Debug, Args)]
pub struct AdaptArgs {
    /// Built-in surface name, @surface.json, or an inline JSON surface definition.
    #[arg(long, value_name = "NAME|@surface.json")]
    pub surface: String,
    #[command(flatten)]
    pub source: MeshSource,
    /// Dilatation parameter λ² (≥ 0).
    #[arg(long, value_name = "X", default_value_t = crate::solver::DEFAULT_LAMBDA2, allow_negative_numbers = true)]
    pub lambda2: f64,
    /// Target metric.
    #[arg(long, value_enum, default_value_t = MetricArg::Coarse)]
    pub metric: MetricArg,
    /// Weight c of the quadratic target-metric term.
    #[arg(long, value_name = "X", default_value_t = -0.001, allow_negative_numbers = true)]
    pub c: f64,
    /// Boundary treatment.
    #[arg(long, value_enum, default_value_t = BoundaryArg::Sliding)]
    pub boundary: BoundaryArg,
    /// Upper bound on Picard iterations.
    #[arg(long, value_name = "N", default_value_t = 1000)]
    pub max_iterations: usize,
    /// Displacement tolerance in (u, v) units.
    #[arg(
        long,
        value_name = "X",
        default_value_t = 1e-9,
        allow_negative_numbers = true
    )]
    pub tolerance: f64,
    /// Stop rule: best iterate by quality, displacement tolerance, or a fixed count.
    #[arg(long, value_enum, default_value_t = StopArg::Best)]
    pub stop: StopArg,
    /// Iterations without improvement before `--stop best` ends the run.
    #[arg(long, value_name = "N", default_value_t = 50)]
    pub patience: usize,
    /// Gauss rule for quadrilaterals.
    #[arg(long, value_enum, default_value_t = QuadratureArg::Gauss2)]
    pub quadrature: QuadratureArg,
    /// Solver threads (0: one per core).
    #[arg(long, value_name = "N", default_value_t = 0)]
    pub threads: usize,
    /// Linear solver: sparse Cholesky for small systems and multigrid CG for
    /// large ones (auto), or either always.
    #[arg(long, value_enum, default_value_t = LinearSolverArg::Auto)]
    pub linear_solver: LinearSolverArg,
    /// Output mesh, by extension: .glb, .gltf (buffers embedded), else the JSON mesh format.
    #[arg(short = 'o', long = "output", value_name = "OUT.json|OUT.glb|OUT.gltf")]
    pub output: PathBuf,
    /// Write the quality report (JSON) here.
    #[arg(long, value_name = "REPORT.json")]
    pub report: Option<PathBuf>,
    /// Print nothing on success.
    #[arg(short, long)]
    pub quiet: bool,
}

#[derive(Debug, Args)]
pub struct QualityArgs {
    /// Built-in surface name, @surface.json, or an inline JSON surface definition.
    #[arg(long, value_name = "NAME|@surface.json")]
    pub surface: String,
    /// The mesh (JSON mesh format, .glb or .gltf).
    #[arg(value_name = "MESH.json|MESH.glb|MESH.gltf")]
    pub mesh: PathBuf,
    /// Include the per-cell values.
    #[arg(long)]
    pub cells: bool,
}

#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum MetricArg {
    Coarse,
    CoarseQuadratic,
    Euclidean,
    EuclideanQuadratic,
}

impl From<MetricArg> for TargetMetric {
    fn from(m: MetricArg) -> Self {
        match m {
            MetricArg::Coarse => TargetMetric::Coarse,
            MetricArg::CoarseQuadratic => TargetMetric::CoarseQuadratic,
            MetricArg::Euclidean => TargetMetric::Euclidean,
            MetricArg::EuclideanQuadratic => TargetMetric::EuclideanQuadratic,
        }
    }
}

#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum BoundaryArg {
    Fixed,
    Sliding,
}

impl From<BoundaryArg> for BoundaryCondition {
    fn from(b: BoundaryArg) -> Self {
        match b {
            BoundaryArg::Fixed => BoundaryCondition::Fixed,
            BoundaryArg::Sliding => BoundaryCondition::Sliding,
        }
    }
}

#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum StopArg {
    Best,
    Tolerance,
    Iterations,
}

impl From<StopArg> for StopRule {
    fn from(s: StopArg) -> Self {
        match s {
            StopArg::Best => StopRule::Best,
            StopArg::Tolerance => StopRule::Tolerance,
            StopArg::Iterations => StopRule::Iterations,
        }
    }
}

#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum QuadratureArg {
    Gauss2,
    Gauss3,
}

impl From<QuadratureArg> for Quadrature {
    fn from(q: QuadratureArg) -> Self {
        match q {
            QuadratureArg::Gauss2 => Quadrature::Gauss2,
            QuadratureArg::Gauss3 => Quadrature::Gauss3,
        }
    }
}

#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum LinearSolverArg {
    Auto,
    Direct,
    Multigrid,
}

impl From<LinearSolverArg> for crate::solver::LinearSolver {
    fn from(s: LinearSolverArg) -> Self {
        use crate::solver::LinearSolver as L;
        match s {
            LinearSolverArg::Auto => L::Auto,
            LinearSolverArg::Direct => L::Direct,
            LinearSolverArg::Multigrid => L::Multigrid,
        }
    }
}

/// A failure of a command, with the exit code it maps to.
#[derive(Debug, thiserror::Error)]
pub enum CliError {
    /// The input is at fault: exit code 2.
    #[error("{0}")]
    Input(String),
    /// The work failed: exit code 1.
    #[error("{0}")]
    Failure(String),
}

impl CliError {
    pub fn input(msg: impl std::fmt::Display) -> Self {
        CliError::Input(msg.to_string())
    }

    pub fn exit_code(&self) -> ExitCode {
        match self {
            CliError::Input(_) => ExitCode::from(2),
            CliError::Failure(_) => ExitCode::from(1),
        }
    }
}

/// Parses the arguments and runs the command.
pub fn main_with_args<I, T>(args: I) -> ExitCode
where
    I: IntoIterator<Item = T>,
    T: Into<OsString> + Clone,
{
    let cli = match Cli::try_parse_from(args) {
        Ok(cli) => cli,
        Err(e) => {
            use clap::error::ErrorKind;
            if matches!(e.kind(), ErrorKind::DisplayHelp | ErrorKind::DisplayVersion) {
                let _ = e.print();
                return ExitCode::SUCCESS;
            }
            if e.kind() == ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand {
                let _ = e.print();
                return ExitCode::from(2);
            }
            // one line: clap's message up to the usage block, lines joined
            let text = e.render().to_string();
            let line = text
                .split("\n\n")
                .next()
                .unwrap_or("bad arguments")
                .lines()
                .map(str::trim)
                .collect::<Vec<_>>()
                .join(" ");
            eprintln!("beltrami: {}", line.trim_start_matches("error: "));
            return ExitCode::from(2);
        }
    };
    let result = match cli.command {
        Command::Adapt(args) => adapt::run_adapt(&args),
        Command::Quality(args) => quality::run_quality(&args),
        Command::Serve(config) => serve::run_serve(&config),
        Command::Worker(config) => serve::run_worker(config),
        Command::Render(args) => render::run_render(&args),
        Command::Repro(cmd) => repro::run_repro(&cmd),
        Command::Bench(args) => bench::run_bench(&args),
        Command::Surfaces => {
            let list = crate::solver::surface::catalog();
            println!(
                "{}",
                serde_json::to_string_pretty(&list).expect("serialisable")
            );
            Ok(())
        }
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            let msg = e.to_string();
            eprintln!("beltrami: {}", msg.lines().next().unwrap_or("failed"));
            e.exit_code()
        }
    }
}

/// Entry point of the binary.
pub fn main() -> ExitCode {
    main_with_args(std::env::args_os())
}
