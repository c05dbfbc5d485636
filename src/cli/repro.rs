//! `beltrami repro table1 | table2 | figures`: the paper's results, with
//! the computation in [`crate::repro`].

use std::io::Write;
use std::path::{Path, PathBuf};

use clap::{Args, Subcommand};

use super::CliError;
use super::input::write_atomically;
use crate::render::Size;
use crate::repro::{self, Table};

#[derive(Debug, Subcommand)]
pub enum ReproCommand {
    /// Table 1: corkscrew, structured quads, every λ² of the paper.
    Table1(TableArgs),
    /// Table 2: corkscrew, triangles, λ² = 0.001.
    Table2(TableArgs),
    /// One PNG per figure of the paper (Figs. 3–19), initial beside adapted.
    Figures(FiguresArgs),
}

#[derive(Debug, Args)]
pub struct TableArgs {
    /// Also write the rows as JSON: {"rows": [{"lambda2", "paper_mean", …}]}.
    #[arg(long, value_name = "FILE")]
    pub json: Option<PathBuf>,
    /// Also write the table in Markdown.
    #[arg(long, value_name = "FILE")]
    pub markdown: Option<PathBuf>,
    /// Grid nodes NUxNV (the paper's: 101x51; a coarser one for quick checks).
    #[arg(long, value_name = "NUxNV", default_value = "101x51")]
    pub grid: String,
}

#[derive(Debug, Args)]
pub struct FiguresArgs {
    /// Folder for fig03.png … fig19.png (created if missing).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Size of each PNG, WIDTHxHEIGHT.
    #[arg(long, value_name = "WxH", default_value = "1000x440")]
    pub size: String,
    /// Only these figure numbers (comma-separated, e.g. 3,15).
    #[arg(long, value_name = "N,N,…", value_delimiter = ',')]
    pub only: Vec<u32>,
}

fn parse_grid(s: &str) -> Result<(usize, usize), CliError> {
    let bad = || CliError::input(format!("--grid '{s}' is not NUxNV (for example 101x51)"));
    let (a, b) = s.split_once('x').ok_or_else(bad)?;
    let nu: usize = a.parse().map_err(|_| bad())?;
    let nv: usize = b.parse().map_err(|_| bad())?;
    if !(2..=2001).contains(&nu) || !(2..=2001).contains(&nv) {
        return Err(CliError::input(format!(
            "--grid {s}: each side must be 2 to 2001 nodes"
        )));
    }
    Ok((nu, nv))
}

fn write_text(path: &Path, text: &str) -> Result<(), CliError> {
    write_atomically(path, |f| f.write_all(text.as_bytes()))
}

fn finish(
    table: &Table,
    args: &TableArgs,
    what: &str,
    grid: (usize, usize),
) -> Result<(), CliError> {
    if let Some(p) = &args.json {
        let text = serde_json::to_string_pretty(&repro::json(table)).expect("serialisable");
        write_text(p, &(text + "\n"))?;
    }
    if let Some(p) = &args.markdown {
        write_text(p, &repro::markdown(table))?;
    }
    println!(
        "{what}, corkscrew, {}x{} grid; protocol: coarse-grained metric, v = ±π/2 edges sliding, {} Picard iterations",
        grid.0,
        grid.1,
        repro::ITERATIONS
    );
    print!("{}", repro::text(table));
    println!("{:.1} s", table.seconds);
    Ok(())
}

pub fn run_repro(cmd: &ReproCommand) -> Result<(), CliError> {
    match cmd {
        ReproCommand::Table1(args) => {
            let (nu, nv) = parse_grid(&args.grid)?;
            let table = repro::table1(nu, nv).map_err(CliError::Failure)?;
            finish(
                &table,
                args,
                "Table 1 (quads, deviation from 90°)",
                (nu, nv),
            )
        }
        ReproCommand::Table2(args) => {
            let (nu, nv) = parse_grid(&args.grid)?;
            let table = repro::table2(nu, nv).map_err(CliError::Failure)?;
            println!(
                "initial triangle mesh: the {nu}x{nv} grid, each square split along its (i+1,j)-(i,j+1) diagonal"
            );
            finish(
                &table,
                args,
                "Table 2 (triangles, deviation from 60°)",
                (nu, nv),
            )
        }
        ReproCommand::Figures(args) => {
            let size: Size = args.size.parse().map_err(CliError::input)?;
            let all = repro::figures();
            for n in &args.only {
                if !all.iter().any(|f| f.number == *n) {
                    return Err(CliError::input(format!(
                        "--only {n}: there is no figure {n} (3 to 19)"
                    )));
                }
            }
            let specs: Vec<_> = all
                .into_iter()
                .filter(|f| args.only.is_empty() || args.only.contains(&f.number))
                .collect();
            std::fs::create_dir_all(&args.out).map_err(|e| {
                CliError::Failure(format!("cannot create '{}': {e}", args.out.display()))
            })?;
            let start = std::time::Instant::now();
            let figures = repro::render_figures(&specs, size).map_err(CliError::Failure)?;
            for f in &figures {
                let path = args.out.join(f.spec.file_name());
                write_atomically(&path, |w| w.write_all(&f.png))?;
                println!("{}  {}", path.display(), f.spec.title);
            }
            println!(
                "{} figures, {:.1} s",
                figures.len(),
                start.elapsed().as_secs_f64()
            );
            Ok(())
        }
    }
}
