//! Integration tests that drive the real `beltrami` binary and judge its
//! output with the suite's own oracle, `tests/oracle/mesh_check.py`: a
//! second computation of the quality, the folds, the domain and the test
//! grids, written apart from the crate (Python standard library, run with
//! `python3`; its usage is at its top).
//!
//! A missing `python3` is a test failure, never a skip.

use std::collections::BTreeSet;
use std::f64::consts::PI;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use serde_json::{Value, json};

const BIN: &str = env!("CARGO_BIN_EXE_beltrami");

/// The oracle script, in the crate's `tests/oracle/`.
fn oracle_path() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/oracle/mesh_check.py")
}

/// One test's scratch folder; every command runs inside it.
struct Work {
    dir: tempfile::TempDir,
}

impl Work {
    fn new() -> Work {
        Work {
            dir: tempfile::tempdir().expect("create a temporary folder"),
        }
    }

    fn path(&self, name: &str) -> PathBuf {
        self.dir.path().join(name)
    }

    /// The names of the files in the folder.
    fn files(&self) -> BTreeSet<String> {
        std::fs::read_dir(self.dir.path())
            .expect("list the temporary folder")
            .map(|e| {
                e.expect("folder entry")
                    .file_name()
                    .to_string_lossy()
                    .into_owned()
            })
            .collect()
    }

    /// Runs `beltrami ARGS` in the folder.
    fn run(&self, args: &[&str]) -> Output {
        Command::new(BIN)
            .args(args)
            .current_dir(self.dir.path())
            .output()
            .unwrap_or_else(|e| panic!("cannot run {BIN}: {e}"))
    }

    /// Runs `beltrami ARGS` and requires exit 0.
    fn run_ok(&self, args: &[&str]) -> Output {
        let out = self.run(args);
        assert!(
            out.status.success(),
            "beltrami {} failed with {}:\nstdout: {}\nstderr: {}",
            args.join(" "),
            out.status,
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
        out
    }

    /// Runs `python3 tests/oracle/mesh_check.py ARGS` in the folder; returns
    /// its stdout.
    fn oracle_text(&self, args: &[&str]) -> String {
        let out = Command::new("python3")
            .arg(oracle_path())
            .args(args)
            .current_dir(self.dir.path())
            .output()
            .unwrap_or_else(|e| {
                panic!("python3 is needed to run the oracle tests/oracle/mesh_check.py, and it could not be started: {e}")
            });
        assert!(
            out.status.success(),
            "oracle {} failed with {}:\n{}",
            args.join(" "),
            out.status,
            String::from_utf8_lossy(&out.stderr)
        );
        String::from_utf8(out.stdout).expect("oracle output is UTF-8")
    }

    /// Runs the oracle and parses its JSON output.
    fn oracle(&self, args: &[&str]) -> Value {
        let text = self.oracle_text(args);
        serde_json::from_str(&text)
            .unwrap_or_else(|e| panic!("oracle {} printed no JSON ({e}): {text}", args.join(" ")))
    }

    /// Runs one of the oracle's mesh writers (`grid`, `trigrid`, `jitter`)
    /// and saves the mesh as `name`.
    fn oracle_mesh(&self, args: &[&str], name: &str) -> Value {
        let text = self.oracle_text(args);
        std::fs::write(self.path(name), &text).expect("write the mesh");
        serde_json::from_str(&text).expect("oracle mesh is JSON")
    }

    /// `mesh_check.py stats SURFACE MESH [--initial INITIAL]`.
    fn stats(&self, surface: &str, mesh: &str, initial: Option<&str>) -> Value {
        match initial {
            Some(initial) => self.oracle(&["stats", surface, mesh, "--initial", initial]),
            None => self.oracle(&["stats", surface, mesh]),
        }
    }

    fn write(&self, name: &str, text: &str) {
        std::fs::write(self.path(name), text).expect("write a file");
    }

    fn write_json(&self, name: &str, value: &Value) {
        self.write(name, &value.to_string());
    }

    fn read_json(&self, name: &str) -> Value {
        let text =
            std::fs::read_to_string(self.path(name)).unwrap_or_else(|e| panic!("read {name}: {e}"));
        serde_json::from_str(&text).unwrap_or_else(|e| panic!("{name} is not JSON: {e}"))
    }
}

/// A number field of a JSON object.
fn num(v: &Value, key: &str) -> f64 {
    v.get(key)
        .and_then(Value::as_f64)
        .unwrap_or_else(|| panic!("no number `{key}` in {v}"))
}

/// A count field of a JSON object.
fn count(v: &Value, key: &str) -> u64 {
    v.get(key)
        .and_then(Value::as_u64)
        .unwrap_or_else(|| panic!("no count `{key}` in {v}"))
}

/// The (u, v) array of a mesh.
fn uv(mesh: &Value) -> Vec<[f64; 2]> {
    mesh["uv"]
        .as_array()
        .expect("mesh has uv")
        .iter()
        .map(|p| {
            [
                p[0].as_f64().expect("u is a number"),
                p[1].as_f64().expect("v is a number"),
            ]
        })
        .collect()
}

/// The largest coordinate difference between two meshes' nodes.
fn max_move(a: &Value, b: &Value) -> f64 {
    let (a, b) = (uv(a), uv(b));
    assert_eq!(a.len(), b.len(), "node counts differ");
    a.iter()
        .zip(&b)
        .map(|(p, q)| (p[0] - q[0]).abs().max((p[1] - q[1]).abs()))
        .fold(0.0, f64::max)
}

/// Asserts a quality summary has the fields the report promises.
fn assert_summary(report: &Value, which: &str) {
    let s = &report[which];
    for key in [
        "mean_deviation_deg",
        "std_deviation_deg",
        "min_angle_deg",
        "max_angle_deg",
    ] {
        let x = num(s, key);
        assert!(x.is_finite(), "{which}.{key} = {x}");
    }
    count(s, "folded_cells");
}

/// Asserts the oracle's judgement of an adapted mesh: no fold, nothing
/// outside the domain, no boundary node off the boundary, the topology kept.
fn assert_valid(stats: &Value) {
    assert_eq!(count(stats, "folded_cells"), 0, "folded cells: {stats}");
    assert_eq!(count(stats, "nodes_outside_domain"), 0, "{stats}");
    assert_eq!(stats["topology_changed"], json!(false), "{stats}");
    assert_eq!(count(stats, "boundary_nodes_left_boundary"), 0, "{stats}");
}

// ---------------------------------------------------------------------------
// 1. Table 1 of the paper: corkscrew, 101 × 51 structured grid, λ² = 0.002.

#[test]
fn table1_corkscrew_structured_grid() {
    let w = Work::new();
    w.oracle_mesh(&["grid", "corkscrew", "101", "51"], "c.json");
    w.run_ok(&[
        "adapt",
        "--surface",
        "corkscrew",
        "--mesh",
        "c.json",
        "--lambda2",
        "0.002",
        "--boundary",
        "sliding",
        "-o",
        "o.json",
        "--report",
        "r.json",
    ]);
    let stats = w.stats("corkscrew", "o.json", Some("c.json"));
    let mean = num(&stats, "mean_deviation_deg");
    assert!(
        mean <= 12.0,
        "Table 1 mean deviation {mean}° > 12°: {stats}"
    );
    assert_valid(&stats);
    let xyz_error = num(&stats, "max_xyz_error");
    assert!(xyz_error < 1e-9, "xyz off the surface by {xyz_error}");

    let report = w.read_json("r.json");
    assert_summary(&report, "initial");
    assert_summary(&report, "final");
    let initial_mean = num(&report["initial"], "mean_deviation_deg");
    let initial_std = num(&report["initial"], "std_deviation_deg");
    assert!(
        (initial_mean - 30.8).abs() <= 0.1,
        "initial mean {initial_mean}"
    );
    assert!(
        (initial_std - 13.4).abs() <= 0.1,
        "initial std {initial_std}"
    );
    let final_mean = num(&report["final"], "mean_deviation_deg");
    assert!(
        (final_mean - mean).abs() <= 1e-9,
        "report's final mean {final_mean} vs the oracle's {mean}"
    );
    assert_eq!(count(&report["final"], "folded_cells"), 0);
    let iterations = count(&report, "iterations");
    assert!(iterations >= 1);
    assert!(count(&report, "returned_iteration") <= iterations);
    assert!(
        report["stop_reason"]
            .as_str()
            .is_some_and(|s| !s.is_empty()),
        "stop_reason: {}",
        report["stop_reason"]
    );
    let history = report["history"].as_array().expect("history is an array");
    assert!(!history.is_empty(), "empty history");
    for entry in history {
        assert!(num(entry, "displacement").is_finite(), "{entry}");
        assert!(num(entry, "mean_deviation_deg").is_finite(), "{entry}");
    }
    assert!(num(&report, "seconds") >= 0.0);
}

// ---------------------------------------------------------------------------
// 2. A seeded Delaunay mesh on the corkscrew.

#[test]
fn delaunay_corkscrew_improves_by_30_percent() {
    let w = Work::new();
    w.run_ok(&[
        "adapt",
        "--surface",
        "corkscrew",
        "--generate",
        "delaunay:4000:1",
        "--lambda2",
        "0.001",
        "--boundary",
        "sliding",
        "-o",
        "o.json",
        "--report",
        "r.json",
    ]);
    let report = w.read_json("r.json");
    let initial = num(&report["initial"], "mean_deviation_deg");
    let last = num(&report["final"], "mean_deviation_deg");
    assert!(
        last <= 0.7 * initial,
        "report: mean {initial}° → {last}°, less than 30% better"
    );
    assert_eq!(count(&report["final"], "folded_cells"), 0);
    let stats = w.stats("corkscrew", "o.json", None);
    let checked = num(&stats, "mean_deviation_deg");
    assert!(
        checked <= 0.7 * initial,
        "oracle: mean {initial}° → {checked}°, less than 30% better"
    );
    assert_eq!(count(&stats, "folded_cells"), 0, "{stats}");
    assert_eq!(count(&stats, "nodes_outside_domain"), 0, "{stats}");
}

// ---------------------------------------------------------------------------
// 3. The same grid split into triangles.

#[test]
fn split_grid_corkscrew_does_not_get_worse() {
    let w = Work::new();
    w.oracle_mesh(&["trigrid", "corkscrew", "101", "51"], "t.json");
    w.run_ok(&[
        "adapt",
        "--surface",
        "corkscrew",
        "--mesh",
        "t.json",
        "--lambda2",
        "0.001",
        "--boundary",
        "sliding",
        "-o",
        "o.json",
    ]);
    let before = num(&w.stats("corkscrew", "t.json", None), "mean_deviation_deg");
    let stats = w.stats("corkscrew", "o.json", Some("t.json"));
    let after = num(&stats, "mean_deviation_deg");
    assert!(after <= before, "mean {before}° → {after}°");
    assert_valid(&stats);
}

// ---------------------------------------------------------------------------
// 4. λ² = 0 on the plane smooths a jittered grid back towards squares.

fn smooth_jittered_plane(amplitude: &str, initially_folded: u64, max_mean: f64) {
    let w = Work::new();
    w.oracle_mesh(&["jitter", "plane", "41", "41", amplitude, "7"], "j.json");
    let initial = w.stats("plane", "j.json", None);
    assert_eq!(
        count(&initial, "folded_cells"),
        initially_folded,
        "jittered input: {initial}"
    );
    w.run_ok(&[
        "adapt",
        "--surface",
        "plane",
        "--mesh",
        "j.json",
        "--lambda2",
        "0",
        "--boundary",
        "fixed",
        "-o",
        "o.json",
    ]);
    let stats = w.stats("plane", "o.json", Some("j.json"));
    let mean = num(&stats, "mean_deviation_deg");
    assert!(mean <= max_mean, "mean {mean}° > {max_mean}°: {stats}");
    assert_valid(&stats);
}

#[test]
fn planar_smoothing_of_a_jittered_grid() {
    smooth_jittered_plane("0.3", 0, 1.0);
}

#[test]
fn planar_smoothing_unfolds_a_folded_grid() {
    smooth_jittered_plane("0.55", 90, 1.5);
}

// ---------------------------------------------------------------------------
// 5. A uniform grid on the plane is a fixed point of pure smoothing.

#[test]
fn uniform_plane_grid_is_a_fixed_point() {
    let w = Work::new();
    let input = w.oracle_mesh(&["grid", "plane", "21", "21"], "p.json");
    w.run_ok(&[
        "adapt",
        "--surface",
        "plane",
        "--mesh",
        "p.json",
        "--lambda2",
        "0",
        "--boundary",
        "fixed",
        "-o",
        "o.json",
    ]);
    let output = w.read_json("o.json");
    let moved = max_move(&input, &output);
    assert!(moved <= 1e-12, "a node moved by {moved}");
}

// ---------------------------------------------------------------------------
// 6. A hybrid mesh (quads and triangles) on the table, every target metric.

#[test]
fn hybrid_mesh_on_the_table_with_every_metric() {
    let w = Work::new();
    let grid = w.oracle(&["grid", "table", "21", "21"]);
    let mut cells = Vec::new();
    for (k, cell) in grid["cells"].as_array().expect("cells").iter().enumerate() {
        if k % 2 == 0 {
            let (a, b, c, d) = (&cell[0], &cell[1], &cell[2], &cell[3]);
            cells.push(json!([a, b, d]));
            cells.push(json!([b, c, d]));
        } else {
            cells.push(cell.clone());
        }
    }
    w.write_json("h.json", &json!({"uv": grid["uv"], "cells": cells}));
    for metric in [
        "coarse",
        "coarse-quadratic",
        "euclidean",
        "euclidean-quadratic",
    ] {
        let out = format!("o-{metric}.json");
        w.run_ok(&[
            "adapt",
            "--surface",
            "table",
            "--mesh",
            "h.json",
            "--metric",
            metric,
            "-o",
            &out,
        ]);
        let stats = w.stats("table", &out, Some("h.json"));
        assert_eq!(
            count(&stats, "folded_cells"),
            0,
            "--metric {metric}: {stats}"
        );
        assert_eq!(
            count(&stats, "boundary_nodes_left_boundary"),
            0,
            "--metric {metric}: {stats}"
        );
    }
}

// ---------------------------------------------------------------------------
// 7. Bad input: exit 2, one line on stderr naming the problem, nothing on
//    stdout, no output file.

/// Runs `beltrami ARGS` (which must fail on bad input) and checks how it fails.
fn assert_bad_input(w: &Work, args: &[&str], needle: &str) {
    let before = w.files();
    let out = w.run(args);
    let stderr = String::from_utf8_lossy(&out.stderr);
    let command = args.join(" ");
    assert_eq!(
        out.status.code(),
        Some(2),
        "beltrami {command}: exit status {}, stderr: {stderr}",
        out.status
    );
    assert!(
        out.stdout.is_empty(),
        "beltrami {command}: stdout not empty: {}",
        String::from_utf8_lossy(&out.stdout)
    );
    let lines: Vec<&str> = stderr.lines().collect();
    assert_eq!(
        lines.len(),
        1,
        "beltrami {command}: stderr is not one line: {stderr:?}"
    );
    assert!(
        stderr.ends_with('\n'),
        "beltrami {command}: stderr line is not terminated: {stderr:?}"
    );
    let line = lines[0];
    let message = line.strip_prefix("beltrami: ").unwrap_or_else(|| {
        panic!("beltrami {command}: stderr does not start with `beltrami: `: {line:?}")
    });
    assert!(
        !message.trim().is_empty(),
        "beltrami {command}: empty message"
    );
    assert!(
        line.contains(needle),
        "beltrami {command}: stderr does not mention `{needle}`: {line:?}"
    );
    assert!(
        !w.path("o.json").exists(),
        "beltrami {command}: wrote an output file"
    );
    assert_eq!(w.files(), before, "beltrami {command}: left files behind");
}

const SQUARE: &str = r#"{"uv": [[0, 0], [1, 0], [1, 1], [0, 1]], "cells": [[0, 1, 2, 3]]}"#;

/// `adapt` on the unit square mesh `m.json` (written from `mesh`) on `surface`.
fn assert_bad_mesh(mesh: &str, surface: &str, needle: &str) {
    let w = Work::new();
    w.write("m.json", mesh);
    assert_bad_input(
        &w,
        &[
            "adapt",
            "--surface",
            surface,
            "--mesh",
            "m.json",
            "-o",
            "o.json",
        ],
        needle,
    );
}

#[test]
fn bad_input_cell_index_out_of_range() {
    assert_bad_mesh(
        r#"{"uv": [[0, 0], [1, 0], [1, 1], [0, 1]], "cells": [[0, 1, 2, 7]]}"#,
        "plane",
        "node 7",
    );
}

#[test]
fn bad_input_nan_coordinate() {
    let w = Work::new();
    // the literal NaN exactly as Python's json.dump writes it
    let out = Command::new("python3")
        .args([
            "-c",
            "import json; json.dump({'uv': [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [float('nan'), 1.0]], \
             'cells': [[0, 1, 2, 3]]}, open('m.json', 'w'))",
        ])
        .current_dir(w.dir.path())
        .output()
        .unwrap_or_else(|e| panic!("python3 is needed and could not be started: {e}"));
    assert!(out.status.success(), "python3 failed: {out:?}");
    let text = std::fs::read_to_string(w.path("m.json")).expect("read m.json");
    assert!(text.contains("NaN"), "python wrote {text}");
    assert_bad_input(
        &w,
        &[
            "adapt",
            "--surface",
            "plane",
            "--mesh",
            "m.json",
            "-o",
            "o.json",
        ],
        "NaN",
    );
}

#[test]
fn bad_input_cell_with_5_nodes() {
    assert_bad_mesh(
        r#"{"uv": [[0, 0], [1, 0], [1, 1], [0, 1], [0.5, 0.5]], "cells": [[0, 1, 2, 3, 4]]}"#,
        "plane",
        "5 nodes",
    );
}

#[test]
fn bad_input_no_cells() {
    assert_bad_mesh(
        r#"{"uv": [[0, 0], [1, 0], [1, 1], [0, 1]], "cells": []}"#,
        "plane",
        "no cells",
    );
}

#[test]
fn bad_input_unknown_surface() {
    assert_bad_mesh(SQUARE, "klein_bottle", "klein_bottle");
}

#[test]
fn bad_input_malformed_surface_expression() {
    let w = Work::new();
    w.write("m.json", SQUARE);
    w.write_json(
        "surface.json",
        &json!({"kind": "explicit", "f": "sin(u", "domain": [0, 1, 0, 1]}),
    );
    assert_bad_input(
        &w,
        &[
            "adapt",
            "--surface",
            "@surface.json",
            "--mesh",
            "m.json",
            "-o",
            "o.json",
        ],
        "position",
    );
}

#[test]
fn bad_input_node_outside_the_domain() {
    assert_bad_mesh(
        r#"{"uv": [[0, 0], [1, 0], [1.5, 1], [0, 1]], "cells": [[0, 1, 2, 3]]}"#,
        "plane",
        "outside",
    );
}

#[test]
fn bad_input_missing_mesh_file() {
    let w = Work::new();
    assert_bad_input(
        &w,
        &[
            "adapt",
            "--surface",
            "plane",
            "--mesh",
            "missing.json",
            "-o",
            "o.json",
        ],
        "missing.json",
    );
}

#[test]
fn bad_input_malformed_generate_spec() {
    let w = Work::new();
    assert_bad_input(
        &w,
        &[
            "adapt",
            "--surface",
            "plane",
            "--generate",
            "delaunay:lots",
            "-o",
            "o.json",
        ],
        "delaunay:lots",
    );
}

/// A generated mesh above the command line's node limit (10⁷) is refused
/// before anything is allocated (an allocation for 10¹⁰ nodes would fail and
/// abort the process).
#[test]
fn bad_input_generate_spec_above_the_node_limit() {
    let w = Work::new();
    for spec in [
        "delaunay:10000000000",
        "structured:100000x100000",
        "triangles:3163x3163",
    ] {
        assert_bad_input(
            &w,
            &[
                "adapt",
                "--surface",
                "corkscrew",
                "--generate",
                spec,
                "-o",
                "o.json",
            ],
            &format!("mesh spec `{spec}`"),
        );
    }
}

/// `bench` checks its parameters and every mesh spec before it prints the
/// table's header, so bad input leaves stdout empty.
#[test]
fn bench_bad_input_exits_2_before_the_table() {
    let w = Work::new();
    let bench = [
        "bench",
        "--surface",
        "corkscrew",
        "--generate",
        "structured:5x5",
    ];
    for (extra, needle) in [
        (["--iterations", "0"], "max_iterations"),
        (["--generate", "delaunay:99999999999"], "10000000"),
    ] {
        let args: Vec<&str> = bench.iter().chain(&extra).copied().collect();
        assert_bad_input(&w, &args, needle);
    }
}

#[test]
fn bad_input_negative_lambda2() {
    let w = Work::new();
    w.write("m.json", SQUARE);
    assert_bad_input(
        &w,
        &[
            "adapt",
            "--surface",
            "plane",
            "--mesh",
            "m.json",
            "--lambda2",
            "-1",
            "-o",
            "o.json",
        ],
        "lambda2",
    );
}

// ---------------------------------------------------------------------------
// 8. `beltrami quality` and `beltrami surfaces`.

#[test]
fn quality_agrees_with_the_oracle() {
    let w = Work::new();
    w.oracle_mesh(&["grid", "corkscrew", "101", "51"], "c.json");
    let out = w.run_ok(&["quality", "--surface", "corkscrew", "c.json"]);
    let quality: Value = serde_json::from_slice(&out.stdout).expect("quality prints JSON");
    let ours = num(&quality, "mean_deviation_deg");
    let theirs = num(&w.stats("corkscrew", "c.json", None), "mean_deviation_deg");
    assert!(
        (ours - theirs).abs() <= 1e-9,
        "quality says {ours}°, the oracle {theirs}°"
    );
}

/// `adapt -o X.glb` / `X.gltf` write glTF; `quality` and `adapt --mesh` read
/// it back with (u, v) from TEXCOORD_0, and the quads survive the round trip.
#[test]
fn gltf_files_in_and_out() {
    let w = Work::new();
    w.oracle_mesh(&["grid", "table", "21", "11"], "t.json");
    let mut means = Vec::new();
    for out in ["t.json", "t.glb", "t.gltf"] {
        let adapted = format!("adapted-{out}");
        w.run_ok(&[
            "adapt",
            "--surface",
            "table",
            "--mesh",
            "t.json",
            "--max-iterations",
            "20",
            "--stop",
            "iterations",
            "-o",
            &adapted,
        ]);
        let bytes = std::fs::read(w.path(&adapted)).expect("read the output");
        match out.rsplit('.').next() {
            Some("glb") => assert_eq!(&bytes[..4], b"glTF", "a .glb starts with its magic"),
            Some("gltf") => {
                let doc: Value = serde_json::from_slice(&bytes).expect(".gltf is JSON");
                assert_eq!(doc["asset"]["version"], "2.0");
            }
            _ => {}
        }
        let q = w.run_ok(&["quality", "--surface", "table", &adapted]);
        let q: Value = serde_json::from_slice(&q.stdout).expect("quality prints JSON");
        assert_eq!(count(&q, "cells"), 200, "the quads come back as quads: {q}");
        means.push(num(&q, "mean_deviation_deg"));
        // A glTF file is accepted as the input of another run.
        w.run_ok(&[
            "adapt",
            "--surface",
            "table",
            "--mesh",
            &adapted,
            "--max-iterations",
            "1",
            "--stop",
            "iterations",
            "-o",
            "again.json",
        ]);
    }
    // glTF stores (u, v) as f32: the quality agrees to f32 rounding.
    for m in &means[1..] {
        assert!(
            (m - means[0]).abs() <= 1e-4,
            "JSON and glTF disagree: {means:?}"
        );
    }
}

/// The surfaces `beltrami surfaces` lists.
fn catalog(w: &Work) -> Vec<Value> {
    let out = w.run_ok(&["surfaces"]);
    match serde_json::from_slice(&out.stdout).expect("surfaces prints JSON") {
        Value::Array(list) => list,
        other => panic!("surfaces prints a JSON array, not {other}"),
    }
}

#[test]
fn surfaces_lists_the_catalog() {
    let w = Work::new();
    let list = catalog(&w);
    assert_eq!(list.len(), 8, "{list:?}");
    let corkscrew = list
        .iter()
        .find(|s| s["name"] == "corkscrew")
        .expect("corkscrew is listed");
    let domain: Vec<f64> = corkscrew["domain"]
        .as_array()
        .expect("domain")
        .iter()
        .map(|x| x.as_f64().expect("number"))
        .collect();
    let expected = [0.0, 2.0 * PI, -PI / 2.0, PI / 2.0];
    assert_eq!(domain.len(), 4);
    for (got, want) in domain.iter().zip(expected) {
        assert!((got - want).abs() <= 1e-12, "domain {domain:?}");
    }
}

/// The oracle's surfaces are the catalog's: the same domains, and the
/// positions `adapt` writes are the oracle's own x(u, v).
#[test]
fn the_oracles_surfaces_are_the_catalogs() {
    let w = Work::new();
    let catalog = catalog(&w);
    let known = w.oracle(&["surfaces"]);
    let known = known.as_array().expect("a JSON array");
    assert!(known.len() >= 5, "the oracle knows {known:?}");
    for surface in known {
        let name = surface["name"].as_str().expect("a surface name");
        let listed = catalog
            .iter()
            .find(|s| s["name"] == name)
            .unwrap_or_else(|| panic!("{name} is not in the catalog"));
        assert_eq!(listed["domain"], surface["domain"], "the domain of {name}");
        w.run_ok(&[
            "adapt",
            "--surface",
            name,
            "--generate",
            "structured:9x7",
            "--stop",
            "iterations",
            "--max-iterations",
            "3",
            "-o",
            "o.json",
        ]);
        let stats = w.stats(name, "o.json", None);
        let error = num(&stats, "max_xyz_error");
        assert!(error <= 1e-12, "{name}: xyz off the oracle's by {error}");
        assert_eq!(count(&stats, "folded_cells"), 0, "{name}: {stats}");
    }
}

// ---------------------------------------------------------------------------
// 9. A clockwise mesh is read reversed.

#[test]
fn clockwise_mesh_is_reoriented() {
    let w = Work::new();
    let mut mesh = w.oracle(&["grid", "corkscrew", "31", "16"]);
    for cell in mesh["cells"].as_array_mut().expect("cells") {
        cell.as_array_mut().expect("cell").reverse();
    }
    w.write_json("cw.json", &mesh);
    let input = w.stats("corkscrew", "cw.json", None);
    assert_eq!(
        count(&input, "folded_cells"),
        count(&input, "cells"),
        "the reversed input should be clockwise everywhere: {input}"
    );
    w.run_ok(&[
        "adapt",
        "--surface",
        "corkscrew",
        "--mesh",
        "cw.json",
        "-o",
        "o.json",
        "--report",
        "r.json",
    ]);
    let stats = w.stats("corkscrew", "o.json", None);
    assert_eq!(count(&stats, "folded_cells"), 0, "{stats}");
    assert_eq!(count(&stats, "nodes_outside_domain"), 0, "{stats}");
    let report = w.read_json("r.json");
    assert_eq!(report["reoriented"], json!(true), "reoriented");
}

// ---------------------------------------------------------------------------
// 10. User-defined surfaces from `@surface.json` adapt like the built-in one.

#[test]
fn explicit_and_parametric_surfaces_match_the_builtin() {
    let w = Work::new();
    w.write_json(
        "explicit.json",
        &json!({"kind": "explicit", "f": "x^3-3*x^2*y", "domain": [-1, 1, -1, 1]}),
    );
    w.write_json(
        "parametric.json",
        &json!({"kind": "parametric", "x": "u", "y": "v", "z": "u^3-3*u^2*v",
                "domain": [-1, 1, -1, 1]}),
    );
    // a fixed count of iterations, so that the mesh surely moves
    let adapt = |surface: &str, name: &str| -> (Value, Value) {
        let out = format!("o-{name}.json");
        let report = format!("r-{name}.json");
        w.run_ok(&[
            "adapt",
            "--surface",
            surface,
            "--generate",
            "structured:21x21",
            "--lambda2",
            "0.002",
            "--stop",
            "iterations",
            "--max-iterations",
            "50",
            "-o",
            &out,
            "--report",
            &report,
        ]);
        (w.read_json(&out), w.read_json(&report))
    };
    let (builtin_mesh, builtin) = adapt("monkey_saddle", "builtin");
    let builtin_mean = num(&builtin["final"], "mean_deviation_deg");
    // the generated grid is the oracle's grid, node for node
    let grid = w.oracle(&["grid", "monkey_saddle", "21", "21"]);
    let moved = max_move(&builtin_mesh, &grid);
    assert!(
        moved > 1e-3,
        "the monkey saddle mesh hardly moved ({moved})"
    );
    for name in ["explicit", "parametric"] {
        let (mesh, report) = adapt(&format!("@{name}.json"), name);
        let mean = num(&report["final"], "mean_deviation_deg");
        assert!(
            (mean - builtin_mean).abs() <= 1e-9,
            "{name}: final mean {mean}° vs built-in {builtin_mean}°"
        );
        let apart = max_move(&mesh, &builtin_mesh);
        assert!(apart <= 1e-9, "{name}: nodes differ by {apart}");
    }
}

// ---------------------------------------------------------------------------
// 11. The paper's tables and figures, and pictures of meshes.

/// Decodes a PNG and checks its size and that it is not blank.
fn assert_picture(png: &[u8], width: u32, height: u32) {
    let pm = tiny_skia::Pixmap::decode_png(png).expect("a valid PNG");
    assert_eq!((pm.width(), pm.height()), (width, height));
    let colours: BTreeSet<(u8, u8, u8)> = pm
        .pixels()
        .iter()
        .map(|p| (p.red() >> 3, p.green() >> 3, p.blue() >> 3))
        .collect();
    assert!(colours.len() > 20, "only {} colours", colours.len());
    let inked = pm
        .pixels()
        .iter()
        .filter(|p| p.red() < 240 || p.green() < 240 || p.blue() < 240)
        .count();
    assert!(
        inked * 20 > pm.pixels().len(),
        "mostly blank: {inked} pixels"
    );
}

#[test]
fn repro_table1_writes_every_row_as_json_and_markdown() {
    let w = Work::new();
    let out = w.run_ok(&[
        "repro",
        "table1",
        "--grid",
        "21x11",
        "--json",
        "t.json",
        "--markdown",
        "t.md",
    ]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("paper mean"), "{stdout}");
    assert!(stdout.contains("400 Picard iterations"), "{stdout}");
    let t = w.read_json("t.json");
    let rows = t["rows"].as_array().expect("rows");
    let lambdas: Vec<Value> = rows.iter().map(|r| r["lambda2"].clone()).collect();
    assert_eq!(
        lambdas,
        vec![
            Value::Null,
            json!(0.0002),
            json!(0.0005),
            json!(0.001),
            json!(0.002),
            json!(0.004),
            json!(0.005)
        ]
    );
    let paper = [30.8, 28.7, 25.3, 19.1, 16.2, 27.4, 31.5];
    for (r, p) in rows.iter().zip(paper) {
        let keys: BTreeSet<&str> = r.as_object().unwrap().keys().map(String::as_str).collect();
        assert_eq!(
            keys,
            BTreeSet::from([
                "lambda2",
                "paper_mean",
                "paper_std",
                "mean",
                "std",
                "folded_cells"
            ])
        );
        assert_eq!(num(r, "paper_mean"), p);
        assert!(num(r, "mean") > 0.0 && num(r, "std") > 0.0, "{r}");
        assert_eq!(count(r, "folded_cells"), 0, "{r}");
    }
    let md = std::fs::read_to_string(w.path("t.md")).unwrap();
    assert_eq!(md.lines().count(), 9, "{md}");
    assert!(
        md.lines()
            .nth(2)
            .unwrap()
            .starts_with("| initial | 30.80 | 13.40 |"),
        "{md}"
    );
}

#[test]
fn repro_table2_prints_initial_adapted_and_paper() {
    let w = Work::new();
    let out = w.run_ok(&["repro", "table2", "--grid", "21x11", "--json", "t.json"]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        stdout.contains("11.20") && stdout.contains("3.95"),
        "{stdout}"
    );
    let rows = w.read_json("t.json")["rows"].as_array().unwrap().clone();
    assert_eq!(rows.len(), 2);
    assert_eq!(rows[0]["lambda2"], Value::Null);
    assert_eq!(rows[1]["lambda2"], json!(0.001));
}

#[test]
fn repro_bad_input_exits_2() {
    let w = Work::new();
    assert_bad_input(&w, &["repro", "table1", "--grid", "ten"], "--grid");
    assert_bad_input(&w, &["repro", "table1", "--grid", "1x5"], "--grid");
    assert_bad_input(
        &w,
        &["repro", "figures", "--out", "f", "--only", "99"],
        "99",
    );
    assert_bad_input(
        &w,
        &["repro", "figures", "--out", "f", "--size", "10x10"],
        "size",
    );
}

#[test]
fn repro_figures_writes_a_png_per_figure_asked() {
    let w = Work::new();
    w.run_ok(&[
        "repro", "figures", "--out", "figs", "--only", "3,8", "--size", "500x240",
    ]);
    let names: BTreeSet<String> = std::fs::read_dir(w.path("figs"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(
        names,
        BTreeSet::from(["fig03.png".into(), "fig08.png".into()])
    );
    for n in &names {
        assert_picture(&std::fs::read(w.path("figs").join(n)).unwrap(), 500, 240);
    }
}

#[test]
fn render_writes_png_and_svg() {
    let w = Work::new();
    w.oracle_mesh(&["grid", "corkscrew", "21", "11"], "g.json");
    for (view, color) in [("parameter", "quality"), ("surface", "curvature")] {
        w.run_ok(&[
            "render",
            "--surface",
            "corkscrew",
            "g.json",
            "-o",
            "g.png",
            "--view",
            view,
            "--color",
            color,
            "--size",
            "400x300",
        ]);
        assert_picture(&std::fs::read(w.path("g.png")).unwrap(), 400, 300);
    }
    w.run_ok(&["render", "--surface", "corkscrew", "g.json", "-o", "g.svg"]);
    let svg = std::fs::read_to_string(w.path("g.svg")).unwrap();
    assert!(
        svg.starts_with("<svg") && svg.contains("<polygon"),
        "{svg:.200}"
    );
    assert_eq!(svg.matches("<polygon").count(), 20 * 10 + 1);
}

#[test]
fn render_bad_input_exits_2() {
    let w = Work::new();
    w.oracle_mesh(&["grid", "corkscrew", "5", "5"], "g.json");
    let base = ["render", "--surface", "corkscrew", "g.json", "-o"];
    let with = |extra: &[&'static str]| -> Vec<&str> {
        base.iter().copied().chain(extra.iter().copied()).collect()
    };
    assert_bad_input(&w, &with(&["p.png", "--view", "side"]), "view");
    assert_bad_input(&w, &with(&["p.png", "--color", "rainbow"]), "colouring");
    assert_bad_input(&w, &with(&["p.png", "--size", "5000x100"]), "size");
    assert_bad_input(&w, &with(&["p.png", "--size", "big"]), "size");
    assert_bad_input(&w, &with(&["p.gif"]), ".png or .svg");
    assert_bad_input(
        &w,
        &[
            "render",
            "--surface",
            "corkscrew",
            "missing.json",
            "-o",
            "p.png",
        ],
        "missing.json",
    );
    assert_bad_input(
        &w,
        &["render", "--surface", "moebius", "g.json", "-o", "p.png"],
        "moebius",
    );
}

/// The scale-out roles need a shared store: refused with exit 2 on SQLite.
#[test]
fn bad_input_worker_roles_without_a_shared_store() {
    let w = Work::new();
    assert_bad_input(&w, &["worker", "--data", "d"], "needs a shared store");
    assert_bad_input(
        &w,
        &["serve", "--workers", "0", "--data", "d"],
        "needs a shared store",
    );
}

/// An API on an address other hosts reach needs tokens (or an explicit
/// `--insecure-no-auth`), and a tokens file with a fault is named by line.
#[test]
fn bad_input_an_open_api_or_a_bad_tokens_file() {
    let w = Work::new();
    assert_bad_input(
        &w,
        &["serve", "--addr", "0.0.0.0:0", "--data", "d"],
        "without authentication",
    );
    assert_bad_input(
        &w,
        &["serve", "--addr", "[::]:0", "--data", "d"],
        "--insecure-no-auth",
    );
    w.write("tokens", "# ok\nacme:0123\n");
    assert_bad_input(
        &w,
        &["serve", "--tokens", "tokens", "--data", "d"],
        "tokens file line 2",
    );
    w.write("empty", "# nothing\n");
    assert_bad_input(
        &w,
        &["serve", "--tokens", "empty", "--data", "d"],
        "no tokens",
    );
    assert_bad_input(
        &w,
        &["serve", "--tokens", "missing", "--data", "d"],
        "cannot read the tokens file",
    );
}

/// `beltrami bench` prints one header and one row a mesh, with its node and
/// cell counts; `--linear-solver multigrid` works on a small mesh.
#[test]
fn bench_prints_one_row_a_mesh() {
    let w = Work::new();
    let out = w.run_ok(&[
        "bench",
        "--surface",
        "corkscrew",
        "--generate",
        "structured:21x11",
        "--generate",
        "delaunay:300:1",
        "--iterations",
        "2",
        "--linear-solver",
        "multigrid",
    ]);
    let text = String::from_utf8(out.stdout).unwrap();
    let rows: Vec<Vec<&str>> = text
        .lines()
        .map(|l| l.split_whitespace().collect())
        .filter(|r: &Vec<&str>| r.first().is_some_and(|c| c.parse::<usize>().is_ok()))
        .collect();
    assert_eq!(rows.len(), 2, "{text}");
    assert_eq!(rows[0][..3], ["231", "200", "2"], "{text}");
    assert_eq!(rows[1][0], "300", "{text}");
    assert!(text.lines().next().unwrap().contains("assembly"), "{text}");
}
