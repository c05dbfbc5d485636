//! Results that must be right, or refused: regression tests that drive the
//! real `beltrami` binary on inputs where it once returned a wrong result
//! without a word.

use std::process::Command;

use serde_json::Value;

const BIN: &str = env!("CARGO_BIN_EXE_beltrami");

/// Runs `beltrami adapt ARGS -o out.json --report report.json` in a scratch
/// folder; returns the adapted mesh and the report.
fn adapt(args: &[&str]) -> (Value, Value) {
    let dir = tempfile::tempdir().expect("a scratch folder");
    let out = Command::new(BIN)
        .arg("adapt")
        .args(args)
        .args(["-o", "out.json", "--report", "report.json", "--quiet"])
        .current_dir(dir.path())
        .output()
        .expect("run beltrami");
    assert!(
        out.status.success(),
        "beltrami adapt {} failed: {}",
        args.join(" "),
        String::from_utf8_lossy(&out.stderr)
    );
    let read = |name: &str| -> Value {
        let bytes = std::fs::read(dir.path().join(name)).expect("read an output");
        serde_json::from_slice(&bytes).expect("JSON output")
    };
    (read("out.json"), read("report.json"))
}

fn uv_of(mesh: &Value) -> Vec<[f64; 2]> {
    mesh["uv"]
        .as_array()
        .expect("uv")
        .iter()
        .map(|p| [p[0].as_f64().unwrap(), p[1].as_f64().unwrap()])
        .collect()
}

/// An orthogonal grid on a flat periodic surface (the built-in cylinder,
/// periodic in u) is a fixed point of the method, as the same grid on the
/// same cylinder written without its seam is: a seam class's nodes see one
/// neighbourhood, and a corner of the band is a boundary point. (Before,
/// the grid drifted to a 0.11° mean deviation, a worst corner of 99°, in
/// 200 iterations.)
#[test]
fn an_orthogonal_grid_on_a_periodic_cylinder_stays_orthogonal() {
    let args = |surface: &'static str| {
        [
            "--surface",
            surface,
            "--generate",
            "structured:61x21",
            "--stop",
            "iterations",
            "--max-iterations",
            "200",
        ]
    };
    let (periodic, report) = adapt(&args("cylinder"));
    let (open, open_report) = adapt(&args(
        r#"{"kind": "parametric", "x": "cos(u)", "y": "sin(u)", "z": "v", "domain": [0, 6.283185307179586, 0, 2]}"#,
    ));
    for (name, r) in [("periodic", &report), ("open", &open_report)] {
        let mean = r["final"]["mean_deviation_deg"].as_f64().unwrap();
        let worst = r["final"]["max_angle_deg"].as_f64().unwrap();
        assert!(mean < 1e-8, "{name}: mean deviation {mean}°");
        assert!((worst - 90.0).abs() < 1e-6, "{name}: worst corner {worst}°");
    }
    // node for node, the periodic run and the open one agree
    let (a, b) = (uv_of(&periodic), uv_of(&open));
    let most = a
        .iter()
        .zip(&b)
        .map(|(p, q)| (p[0] - q[0]).abs().max((p[1] - q[1]).abs()))
        .fold(0.0, f64::max);
    assert!(most < 1e-9, "the seam moved the nodes by {most}");
}

/// A surface with a pole on a node of the mesh is refused, naming the node,
/// instead of running and returning `null` coordinates as a success. (The
/// surface's own check samples a grid, which the pole at u = 0.2 misses.)
#[test]
fn a_pole_on_a_node_is_refused_naming_the_node() {
    let dir = tempfile::tempdir().expect("a scratch folder");
    let out = Command::new(BIN)
        .args([
            "adapt",
            "--surface",
            r#"{"kind": "explicit", "f": "1/(x - 0.2)", "domain": [0, 1, 0, 1]}"#,
            "--generate",
            "structured:11x11",
            "-o",
            "out.json",
            "--quiet",
        ])
        .current_dir(dir.path())
        .output()
        .expect("run beltrami");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "stderr: {stderr}");
    assert!(
        stderr.contains("not finite") && stderr.contains("(u, v) = (0.2, 0)"),
        "{stderr}"
    );
    assert_eq!(stderr.lines().count(), 1, "{stderr}");
    assert!(
        !dir.path().join("out.json").exists(),
        "no result is written"
    );
}
