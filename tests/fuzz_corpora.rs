//! Replays the fuzz corpora (`fuzz/corpus/<target>/`) and the inputs of past
//! findings (`fuzz/regressions/<target>/`) through the fuzz targets' bodies,
//! on stable Rust, so that `cargo test` (and CI) keeps every one of them
//! passing. See `fuzz/README.md`.

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::Path;

use beltrami::fuzz_entry;

/// Runs `entry` on every file of the target's corpus and regressions; fails
/// naming every file that panics.
fn replay(target: &str, entry: fn(&[u8])) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz");
    let mut files = Vec::new();
    for dir in ["corpus", "regressions"] {
        let dir = root.join(dir).join(target);
        let Ok(entries) = std::fs::read_dir(&dir) else {
            continue;
        };
        for entry in entries {
            let path = entry.expect("a directory entry").path();
            if path.is_file() {
                files.push(path);
            }
        }
    }
    files.sort();
    assert!(
        !files.is_empty(),
        "no corpus for the fuzz target {target} under {}",
        root.display()
    );
    let mut failed = Vec::new();
    for path in &files {
        let data = std::fs::read(path).expect("a corpus file");
        if catch_unwind(AssertUnwindSafe(|| entry(&data))).is_err() {
            failed.push(path.display().to_string());
        }
    }
    assert!(
        failed.is_empty(),
        "{} of {} inputs of {target} fail:\n{}",
        failed.len(),
        files.len(),
        failed.join("\n")
    );
}

#[test]
fn json_mesh() {
    replay("json_mesh", fuzz_entry::json_mesh);
}

#[test]
fn gltf_import() {
    replay("gltf_import", fuzz_entry::gltf_import);
}

#[test]
fn expression() {
    replay("expression", fuzz_entry::expression);
}

#[test]
fn job_spec() {
    replay("job_spec", fuzz_entry::job_spec);
}
