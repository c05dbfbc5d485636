//! Reproductions of the paper's results (Hansen & Zardecki 2007): Table 1
//! (corkscrew, structured quads, λ² sweep), Table 2 (corkscrew, triangles)
//! and the figures. Pure and synchronous: numbers and PNG bytes in memory; the
//! CLI writes them.
//!
//! ## The protocol (one for every row of both tables)
//! - mesh: the uniform 101 × 51 grid of the corkscrew's parameter rectangle
//!   (it gives the paper's initial 30.8°/13.4° exactly); Table 2 splits each of
//!   its squares along the (i + 1, j)–(i, j + 1) diagonal;
//! - target metric: coarse-grained (Eqs. 21–24: each reference vertex is the
//!   mean of its edge neighbours), 2 × 2 Gauss;
//! - boundary: the nodes on v = ±π/2 slide along their edges (u free), the
//!   edges u = 0 and u = 2π are fixed: the initial distortion is a shear that
//!   needs the v-edges to move (METHOD.md; with every boundary node fixed the
//!   mean stays near 30°);
//! - stop rule: exactly [`ITERATIONS`] Picard iterations of Eq. 32, the last
//!   iterate reported. The paper does not state its count; the iteration never
//!   reaches a displacement tolerance (each iteration adds about the same
//!   displacement once the metric follows the mesh), so the count decides the
//!   result. 400 is the count METHOD.md's independent prototype found to give
//!   the paper's U-shape; among fixed counts 100…1000 it is also the one
//!   closest to the paper's six rows (see docs/REPRODUCTION.md), and it is the
//!   same for every row.

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::solver::generate::{self, Diagonal};
use crate::solver::surface::Builtin;
use crate::solver::{
    self, BoundaryCondition, Mesh, NoProgress, Parallelism, Params, Quadrature, SolveError,
    StopRule, TargetMetric,
};

/// Picard iterations of every row.
pub const ITERATIONS: usize = 400;

/// The paper's grid for Table 1 (nodes in u and in v).
pub const TABLE1_GRID: (usize, usize) = (101, 51);

/// Table 1 of the paper: λ² (None: the initial mesh), mean, std (degrees).
pub const PAPER_TABLE1: [(Option<f64>, f64, f64); 7] = [
    (None, 30.8, 13.4),
    (Some(0.0002), 28.7, 12.8),
    (Some(0.0005), 25.3, 12.1),
    (Some(0.001), 19.1, 12.4),
    (Some(0.002), 16.2, 11.6),
    (Some(0.004), 27.4, 15.4),
    (Some(0.005), 31.5, 17.3),
];

/// Table 2 of the paper (triangles, deviation from 60°).
pub const PAPER_TABLE2: [(Option<f64>, f64, f64); 2] =
    [(None, 11.2, 12.4), (Some(0.001), 3.95, 8.07)];

/// One row of a table: the paper's numbers beside ours.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Row {
    /// λ²; `null` for the initial mesh.
    pub lambda2: Option<f64>,
    pub paper_mean: f64,
    pub paper_std: f64,
    pub mean: f64,
    pub std: f64,
    pub folded_cells: usize,
}

/// A table: its rows and how long it took.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Table {
    pub rows: Vec<Row>,
    /// Wall-clock seconds of the whole table.
    pub seconds: f64,
}

/// The solver parameters of the protocol at one λ².
pub fn protocol(lambda2: f64) -> Params {
    Params {
        lambda2,
        metric: TargetMetric::Coarse,
        boundary: BoundaryCondition::Sliding,
        stop: StopRule::Iterations,
        max_iterations: ITERATIONS,
        quadrature: Quadrature::Gauss2,
        ..Params::default()
    }
}

/// Runs the protocol on `mesh` for every row of `paper` (one row a core at
/// a time, see `each_on_a_core`); the initial row is the mesh itself.
///
/// The rows start in order of decreasing λ²: a larger λ² moves the nodes
/// farther each iteration, so its CG solves need more iterations and its
/// factor is refreshed more often (at 101 × 51, one thread: 0.83 s for
/// 0.005 against 0.65 s for 0.0002), and the longest rows first keep both
/// cores busy to the end.
pub fn run_rows(mesh: &Mesh, paper: &[(Option<f64>, f64, f64)]) -> Result<Table, SolveError> {
    let start = std::time::Instant::now();
    let surface = Builtin::Corkscrew;
    let rows = each_on_a_core(
        paper,
        |&(lambda2, _, _)| lambda2.unwrap_or(0.0),
        |&(lambda2, paper_mean, paper_std)| {
            let q = match lambda2 {
                None => {
                    let xyz = solver::quality::positions(&surface, &mesh.uv);
                    solver::quality::summarize(&mesh.cells, &mesh.uv, &xyz)
                }
                Some(l) => {
                    solver::adapt(
                        mesh,
                        &surface,
                        &protocol(l),
                        Parallelism::Sequential,
                        &mut NoProgress,
                    )?
                    .report
                    .final_quality
                }
            };
            Ok(Row {
                lambda2,
                paper_mean,
                paper_std,
                mean: q.mean_deviation_deg,
                std: q.std_deviation_deg,
                folded_cells: q.folded_cells,
            })
        },
    )
    .into_iter()
    .collect::<Result<Vec<_>, SolveError>>()?;
    Ok(Table {
        rows,
        seconds: start.elapsed().as_secs_f64(),
    })
}

/// `run` of every item, on one thread a core, each thread taking the next
/// item when it is done with one, the items of the largest `cost` first;
/// the results in the items' order.
///
/// For independent sequential solves (a table's rows, a figure's cases).
/// Not rayon's `par_iter`: a row solves on its own one-thread pool, and a
/// rayon worker that waits for another pool steals more rows meanwhile, so
/// every row of Table 1 ran at once (six solving threads on two cores).
fn each_on_a_core<T: Sync, R: Send>(
    items: &[T],
    cost: impl Fn(&T) -> f64,
    run: impl Fn(&T) -> R + Sync,
) -> Vec<R> {
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    each_on_threads(items, cores, cost, run)
}

/// [`each_on_a_core`] on `threads` threads.
fn each_on_threads<T: Sync, R: Send>(
    items: &[T],
    threads: usize,
    cost: impl Fn(&T) -> f64,
    run: impl Fn(&T) -> R + Sync,
) -> Vec<R> {
    let mut order: Vec<usize> = (0..items.len()).collect();
    order.sort_by(|&a, &b| cost(&items[b]).total_cmp(&cost(&items[a])));
    let next = std::sync::atomic::AtomicUsize::new(0);
    let mut done: Vec<(usize, R)> = std::thread::scope(|scope| {
        let workers: Vec<_> = (0..threads.max(1).min(items.len()))
            .map(|_| {
                scope.spawn(|| {
                    let mut mine = Vec::new();
                    loop {
                        let k = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                        let Some(&i) = order.get(k) else { break mine };
                        mine.push((i, run(&items[i])));
                    }
                })
            })
            .collect();
        workers
            .into_iter()
            .flat_map(|w| w.join().unwrap_or_else(|e| std::panic::resume_unwind(e)))
            .collect()
    });
    done.sort_by_key(|&(i, _)| i);
    done.into_iter().map(|(_, r)| r).collect()
}

/// The Table 1 mesh: a uniform `nu × nv` quad grid of the corkscrew.
pub fn table1_mesh(nu: usize, nv: usize) -> Result<Mesh, generate::GenerateError> {
    generate::structured(&Builtin::Corkscrew.domain(), nu, nv)
}

/// The Table 2 mesh: the same grid, each square split along the
/// (i + 1, j)–(i, j + 1) diagonal (the checker's `trigrid`).
pub fn table2_mesh(nu: usize, nv: usize) -> Result<Mesh, generate::GenerateError> {
    generate::split_triangles(&Builtin::Corkscrew.domain(), nu, nv, Diagonal::AntiDiagonal)
}

/// Table 1 on a `nu × nv` grid (the paper's: [`TABLE1_GRID`]).
pub fn table1(nu: usize, nv: usize) -> Result<Table, String> {
    let mesh = table1_mesh(nu, nv).map_err(|e| e.to_string())?;
    run_rows(&mesh, &PAPER_TABLE1).map_err(|e| e.to_string())
}

/// Table 2 on the split `nu × nv` grid.
pub fn table2(nu: usize, nv: usize) -> Result<Table, String> {
    let mesh = table2_mesh(nu, nv).map_err(|e| e.to_string())?;
    run_rows(&mesh, &PAPER_TABLE2).map_err(|e| e.to_string())
}

fn lambda_label(l: Option<f64>) -> String {
    l.map_or("initial".to_string(), |l| format!("{l}"))
}

/// A row's cells as printed: λ² (or `initial`), the paper's mean and std,
/// ours, and the folded cells.
fn cells(r: &Row) -> [String; 6] {
    [
        lambda_label(r.lambda2),
        format!("{:.2}", r.paper_mean),
        format!("{:.2}", r.paper_std),
        format!("{:.2}", r.mean),
        format!("{:.2}", r.std),
        r.folded_cells.to_string(),
    ]
}

/// The table as aligned text columns.
pub fn text(table: &Table) -> String {
    let line = |c: &[String; 6]| {
        format!(
            "{:<8}  {:>10}  {:>9}  {:>8}  {:>7}  {:>6}\n",
            c[0], c[1], c[2], c[3], c[4], c[5]
        )
    };
    let head = ["λ²", "paper mean", "paper std", "mean", "std", "folded"].map(String::from);
    let mut out = line(&head);
    for r in &table.rows {
        out.push_str(&line(&cells(r)));
    }
    out
}

/// The table in Markdown.
pub fn markdown(table: &Table) -> String {
    let mut out = String::from(
        "| λ² | paper mean (°) | paper std (°) | mean (°) | std (°) | folded cells |\n|---|---:|---:|---:|---:|---:|\n",
    );
    for r in &table.rows {
        out.push_str(&format!("| {} |\n", cells(r).join(" | ")));
    }
    out
}

/// The table as JSON: `{"rows": [...]}`.
pub fn json(table: &Table) -> serde_json::Value {
    serde_json::json!({ "rows": table.rows })
}

/// One of the paper's figures, drawn as the initial mesh beside the adapted one.
#[derive(Clone, Debug)]
pub struct FigureSpec {
    /// The paper's figure number.
    pub number: u32,
    pub title: &'static str,
    pub surface: Builtin,
    /// The initial mesh (a [`generate::GenerateSpec`]).
    pub mesh: &'static str,
    pub params: Params,
    pub view: crate::render::View,
    pub color: crate::render::ColorBy,
}

impl FigureSpec {
    /// The PNG's file name, `figNN.png`.
    pub fn file_name(&self) -> String {
        format!("fig{:02}.png", self.number)
    }
}

/// Fixed-count parameters for the figures of the other surfaces: their
/// adaptation is about where the nodes go (curvature), not orthogonality, so
/// the `best` rule would keep the initial mesh; a fixed count shows the motion.
fn figure_params(lambda2: f64, metric: TargetMetric, iterations: usize) -> Params {
    Params {
        lambda2,
        metric,
        boundary: BoundaryCondition::Sliding,
        stop: StopRule::Iterations,
        max_iterations: iterations,
        ..Params::default()
    }
}

/// The figures of the paper (Figs. 3–19), one PNG each.
pub fn figures() -> Vec<FigureSpec> {
    use crate::render::{ColorBy as C, View as V};
    let ms = |l| figure_params(l, TargetMetric::Coarse, 100);
    let table = |m| figure_params(0.05, m, 100);
    let corr = figure_params(0.2, TargetMetric::Coarse, 100);
    let f = |number, title, surface, mesh, params, view, color| FigureSpec {
        number,
        title,
        surface,
        mesh,
        params,
        view,
        color,
    };
    use Builtin::{Corkscrew as K, Corrugated as R, MonkeySaddle as M, Table as T};
    vec![
        f(
            3,
            "FIG 3 MONKEY SADDLE, PARAMETER SPACE",
            M,
            "structured:41x41",
            ms(0.05),
            V::Parameter,
            C::Quality,
        ),
        f(
            4,
            "FIG 4 MONKEY SADDLE, SURFACE",
            M,
            "structured:41x41",
            ms(0.05),
            V::Surface,
            C::Quality,
        ),
        f(
            5,
            "FIG 5 MONKEY SADDLE, GAUSSIAN CURVATURE",
            M,
            "structured:41x41",
            ms(0.05),
            V::Surface,
            C::Curvature,
        ),
        f(
            6,
            "FIG 6 MONKEY SADDLE, TRIANGLES",
            M,
            "triangles:41x41",
            ms(0.05),
            V::Surface,
            C::Quality,
        ),
        f(
            7,
            "FIG 7 TABLE, COARSE + QUADRATIC METRIC, PARAMETER SPACE",
            T,
            "structured:41x41",
            table(TargetMetric::CoarseQuadratic),
            V::Parameter,
            C::Quality,
        ),
        f(
            8,
            "FIG 8 TABLE, EUCLIDEAN METRIC",
            T,
            "structured:41x41",
            table(TargetMetric::Euclidean),
            V::Surface,
            C::Quality,
        ),
        f(
            9,
            "FIG 9 TABLE, EUCLIDEAN + QUADRATIC METRIC",
            T,
            "structured:41x41",
            table(TargetMetric::EuclideanQuadratic),
            V::Surface,
            C::Quality,
        ),
        f(
            10,
            "FIG 10 TABLE, COARSE METRIC",
            T,
            "structured:41x41",
            table(TargetMetric::Coarse),
            V::Surface,
            C::Quality,
        ),
        f(
            11,
            "FIG 11 TABLE, COARSE + QUADRATIC METRIC",
            T,
            "structured:41x41",
            table(TargetMetric::CoarseQuadratic),
            V::Surface,
            C::Quality,
        ),
        f(
            12,
            "FIG 12 CORRUGATED, PARAMETER SPACE",
            R,
            "structured:49x25",
            corr.clone(),
            V::Parameter,
            C::Quality,
        ),
        f(
            13,
            "FIG 13 CORRUGATED, SURFACE",
            R,
            "structured:49x25",
            corr.clone(),
            V::Surface,
            C::Quality,
        ),
        f(
            14,
            "FIG 14 CORRUGATED, GAUSSIAN CURVATURE",
            R,
            "structured:49x25",
            corr,
            V::Surface,
            C::Curvature,
        ),
        f(
            15,
            "FIG 15 CORKSCREW QUADS (TABLE 1, λ²=0.002), PARAMETER SPACE",
            K,
            "structured:101x51",
            protocol(0.002),
            V::Parameter,
            C::Quality,
        ),
        f(
            16,
            "FIG 16 CORKSCREW QUADS (TABLE 1, λ²=0.002), SURFACE",
            K,
            "structured:101x51",
            protocol(0.002),
            V::Surface,
            C::Quality,
        ),
        f(
            17,
            "FIG 17 CORKSCREW QUADS, GAUSSIAN CURVATURE",
            K,
            "structured:101x51",
            protocol(0.002),
            V::Surface,
            C::Curvature,
        ),
        f(
            18,
            "FIG 18 CORKSCREW TRIANGLES (TABLE 2, λ²=0.001), PARAMETER SPACE",
            K,
            "triangles:101x51",
            protocol(0.001),
            V::Parameter,
            C::Quality,
        ),
        f(
            19,
            "FIG 19 CORKSCREW TRIANGLES (TABLE 2, λ²=0.001), SURFACE",
            K,
            "triangles:101x51",
            protocol(0.001),
            V::Surface,
            C::Quality,
        ),
    ]
}

/// A rendered figure.
pub struct Figure {
    pub spec: FigureSpec,
    pub png: Vec<u8>,
}

/// Adapts and draws every figure of `specs` at `size` (adaptations shared
/// between figures of the same case are run once; cases run in parallel).
pub fn render_figures(
    specs: &[FigureSpec],
    size: crate::render::Size,
) -> Result<Vec<Figure>, String> {
    use crate::render::{Panel, panels_png};
    let key = |s: &FigureSpec| format!("{}|{}|{:?}", s.surface.name(), s.mesh, s.params);
    let mut cases: Vec<&FigureSpec> = Vec::new();
    for s in specs {
        if !cases.iter().any(|c| key(c) == key(s)) {
            cases.push(s);
        }
    }
    // the cases in the order of the list (no cost known beforehand)
    let solved = each_on_a_core(
        &cases,
        |_| 0.0,
        |s| {
            let mesh = generate::GenerateSpec::parse(s.mesh)
                .and_then(|g| g.generate(&s.surface.domain()))
                .map_err(|e| e.to_string())?;
            let a = solver::adapt(
                &mesh,
                &s.surface,
                &s.params,
                Parallelism::Sequential,
                &mut NoProgress,
            )
            .map_err(|e| format!("figure {}: {e}", s.number))?;
            Ok((key(s), mesh, a.mesh))
        },
    )
    .into_iter()
    .collect::<Result<Vec<_>, String>>()?;
    specs
        .par_iter()
        .map(|s| {
            let (_, initial, adapted) = solved
                .iter()
                .find(|(k, _, _)| *k == key(s))
                .expect("every case was solved");
            let panel = |mesh, label: &str| Panel {
                mesh,
                surface: &s.surface,
                view: s.view,
                color: s.color,
                label: label.to_string(),
            };
            let png = panels_png(
                &[panel(initial, "INITIAL"), panel(adapted, "ADAPTED")],
                Some(s.title),
                size,
            )
            .map_err(|e| format!("figure {}: {e}", s.number))?;
            Ok(Figure {
                spec: s.clone(),
                png,
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_initial_rows_match_the_paper() {
        let mesh = table1_mesh(101, 51).unwrap();
        let t = run_rows(&mesh, &PAPER_TABLE1[..1]).unwrap();
        let r = &t.rows[0];
        assert_eq!(r.lambda2, None);
        assert!(
            (r.mean - 30.8).abs() < 0.1 && (r.std - 13.4).abs() < 0.05,
            "{r:?}"
        );
        let t = run_rows(&table2_mesh(101, 51).unwrap(), &PAPER_TABLE2[..1]).unwrap();
        assert!((t.rows[0].mean - 12.74).abs() < 0.01, "{:?}", t.rows[0]);
    }

    /// The Table 1 protocol as a regression test, on a 41 × 21 grid for
    /// speed (`beltrami repro table1` runs the paper's 101 × 51): three rows,
    /// each within 0.5° of the values this protocol gave when it was fixed
    /// (101 × 51 gives 25.22 / 10.00 / 33.61), no folded cell, and the
    /// U-shape: 0.002 beats both neighbours of the sweep.
    #[test]
    fn table1_protocol_regression_on_a_coarse_grid() {
        let mesh = table1_mesh(41, 21).unwrap();
        let rows = [
            (Some(0.0005), 25.3, 12.1),
            (Some(0.002), 16.2, 11.6),
            (Some(0.005), 31.5, 17.3),
        ];
        let t = run_rows(&mesh, &rows).unwrap();
        let means: Vec<f64> = t.rows.iter().map(|r| r.mean).collect();
        for (got, want) in means.iter().zip([25.76, 13.27, 34.28]) {
            assert!((got - want).abs() < 0.5, "{means:?}");
        }
        assert!(t.rows.iter().all(|r| r.folded_cells == 0), "{:?}", t.rows);
        assert!(means[1] < means[0] && means[1] < means[2]);
    }

    /// Every item runs once and its result comes back in the items' place,
    /// whatever the thread count; one thread runs them by decreasing cost,
    /// the equal costs in the items' order.
    #[test]
    fn each_item_runs_once_the_costliest_first() {
        use std::sync::Mutex;
        let items: Vec<usize> = (0..23).collect();
        let cost = |&i: &usize| ((i * 7) % 5) as f64;
        for threads in [1, 2, 5, 40] {
            let started = Mutex::new(Vec::new());
            let results = each_on_threads(&items, threads, cost, |&i| {
                started.lock().unwrap().push(i);
                i * i
            });
            assert_eq!(results, items.iter().map(|i| i * i).collect::<Vec<_>>());
            let mut started = started.into_inner().unwrap();
            if threads == 1 {
                let mut want = items.clone();
                want.sort_by(|a, b| cost(b).total_cmp(&cost(a)));
                assert_eq!(started, want);
                assert_eq!(cost(&started[0]), 4.0);
            }
            started.sort();
            assert_eq!(started, items, "{threads} threads");
        }
        assert!(each_on_threads(&[] as &[usize], 2, cost, |&i| i).is_empty());
    }

    #[test]
    fn every_figure_of_the_paper_is_listed_once() {
        let numbers: Vec<u32> = figures().iter().map(|f| f.number).collect();
        assert_eq!(numbers, (3..=19).collect::<Vec<_>>());
        for f in figures() {
            generate::GenerateSpec::parse(f.mesh).unwrap();
            f.params.validate().unwrap();
        }
    }

    #[test]
    fn formats_list_every_row() {
        let table = Table {
            rows: vec![
                Row {
                    lambda2: None,
                    paper_mean: 30.8,
                    paper_std: 13.4,
                    mean: 30.85,
                    std: 13.41,
                    folded_cells: 0,
                },
                Row {
                    lambda2: Some(0.002),
                    paper_mean: 16.2,
                    paper_std: 11.6,
                    mean: 10.0,
                    std: 9.86,
                    folded_cells: 0,
                },
            ],
            seconds: 1.0,
        };
        let md = markdown(&table);
        assert_eq!(md.lines().count(), 4);
        assert!(md.contains("| initial | 30.80 | 13.40 | 30.85 | 13.41 | 0 |"));
        assert!(text(&table).contains("0.002"));
        let j = json(&table);
        assert_eq!(j["rows"][0]["lambda2"], serde_json::Value::Null);
        assert_eq!(j["rows"][1]["lambda2"], 0.002);
    }
}
