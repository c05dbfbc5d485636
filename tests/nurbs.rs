//! NURBS surfaces end to end: the real `beltrami` binary adapting the Table 1
//! grid on a bicubic B-spline fit of the corkscrew beside the built-in
//! corkscrew, and bad NURBS input through the binary (exit 2) and the real
//! server, `beltrami serve` on port 0 (422).

use std::f64::consts::FRAC_1_SQRT_2;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use serde_json::{Value, json};

const BIN: &str = env!("CARGO_BIN_EXE_beltrami");

/// The committed fit: `api/examples/corkscrew-bspline.py` writes it.
fn corkscrew_bspline() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("api/examples/corkscrew-bspline.json")
}

/// A valid rational patch: a quarter of the unit cylinder, 0 ≤ z ≤ 1.
fn quarter_cylinder() -> Value {
    json!({
        "kind": "nurbs",
        "degree": [2, 1],
        "knots_u": [0, 0, 0, 1, 1, 1],
        "knots_v": [0, 0, 1, 1],
        "control_points": [
            [[1, 0, 0], [1, 0, 1]],
            [[1, 1, 0], [1, 1, 1]],
            [[0, 1, 0], [0, 1, 1]]
        ],
        "weights": [[1, 1], [FRAC_1_SQRT_2, FRAC_1_SQRT_2], [1, 1]]
    })
}

/// The two faults of the acceptance, each with the words that name it.
fn bad_surfaces() -> [(Value, &'static str); 2] {
    let mut non_monotone = quarter_cylinder();
    non_monotone["knots_u"] = json!([0, 0, 0.5, 0.25, 1, 1]);
    let mut zero_weight = quarter_cylinder();
    zero_weight["weights"][1][0] = json!(0);
    [
        (
            non_monotone,
            "knots_u[3]: the knot 0.25 is less than knots_u[2] = 0.5",
        ),
        (zero_weight, "weights[1][0]: the weight 0 must be positive"),
    ]
}

fn run(dir: &Path, args: &[&str]) -> Output {
    Command::new(BIN)
        .args(args)
        .current_dir(dir)
        .output()
        .unwrap_or_else(|e| panic!("cannot run {BIN}: {e}"))
}

fn read_json(path: &Path) -> Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn uv(mesh: &Value) -> Vec<[f64; 2]> {
    serde_json::from_value(mesh["uv"].clone()).expect("a mesh's uv")
}

/// The Table 1 protocol at λ² = 0.002 (as `beltrami repro table1` runs it:
/// the 101 × 51 grid, coarse-grained metric, 2 × 2 Gauss, sliding edges,
/// exactly 400 iterations) on `surface`, started as a process; its mesh in
/// `{name}.json`, its report in `{name}-report.json`.
fn table1_row(dir: &Path, surface: &str, name: &str) -> Child {
    Command::new(BIN)
        .args([
            "adapt",
            "--surface",
            surface,
            "--generate",
            "structured:101x51",
            "--lambda2",
            "0.002",
            "--metric",
            "coarse",
            "--quadrature",
            "gauss2",
            "--boundary",
            "sliding",
            "--stop",
            "iterations",
            "--max-iterations",
            "400",
            "--threads",
            "1",
            "--quiet",
            "-o",
            &format!("{name}.json"),
            "--report",
            &format!("{name}-report.json"),
        ])
        .current_dir(dir)
        .spawn()
        .unwrap_or_else(|e| panic!("cannot run {BIN}: {e}"))
}

#[test]
fn a_bicubic_fit_of_the_corkscrew_adapts_like_the_corkscrew() {
    let dir = tempfile::tempdir().unwrap();
    let spline = format!("@{}", corkscrew_bspline().display());
    // both rows at once, one a core
    let mut runs = [
        table1_row(dir.path(), "corkscrew", "builtin"),
        table1_row(dir.path(), &spline, "spline"),
    ];
    for run in &mut runs {
        let status = run.wait().unwrap();
        assert!(status.success(), "adapt failed: {status}");
    }
    let report = |name: &str| read_json(&dir.path().join(format!("{name}-report.json")));
    let (builtin, spline) = (report("builtin"), report("spline"));
    assert_eq!(spline["surface"]["name"], "nurbs");
    assert_eq!(spline["surface"]["domain"], builtin["surface"]["domain"]);
    let mean = |r: &Value| r["final"]["mean_deviation_deg"].as_f64().unwrap();
    let difference = mean(&spline) - mean(&builtin);
    eprintln!(
        "mean deviation: built-in {:.4}°, spline {:.4}° ({difference:+.4}°)",
        mean(&builtin),
        mean(&spline)
    );
    assert!(
        difference.abs() <= 0.1,
        "the row's mean is {:.4}° on the spline and {:.4}° on the corkscrew",
        mean(&spline),
        mean(&builtin)
    );
    for r in [&builtin, &spline] {
        assert_eq!(r["final"]["folded_cells"], 0, "{}", r["final"]);
        assert_eq!(r["iterations"], 400);
    }
    let mesh = |name: &str| uv(&read_json(&dir.path().join(format!("{name}.json"))));
    let (a, b) = (mesh("builtin"), mesh("spline"));
    assert_eq!(a.len(), 101 * 51);
    assert_eq!(a.len(), b.len());
    let farthest = a
        .iter()
        .zip(&b)
        .map(|(p, q)| (p[0] - q[0]).hypot(p[1] - q[1]))
        .fold(0.0, f64::max);
    eprintln!("the farthest node is {farthest:.3e} from the built-in run's in (u, v)");
    assert!(farthest <= 2e-3, "a node is {farthest:e} away in (u, v)");
}

#[test]
fn bad_nurbs_input_is_exit_2_with_one_line_naming_the_fault() {
    let dir = tempfile::tempdir().unwrap();
    for (k, (surface, words)) in bad_surfaces().into_iter().enumerate() {
        let file = format!("bad{k}.json");
        std::fs::write(dir.path().join(&file), surface.to_string()).unwrap();
        let arg = format!("@{file}");
        let out = run(
            dir.path(),
            &[
                "adapt",
                "--surface",
                &arg,
                "--generate",
                "structured:5x5",
                "-o",
                "o.json",
            ],
        );
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{stderr}");
        assert_eq!(stderr.trim_end().lines().count(), 1, "{stderr}");
        assert!(stderr.contains(words), "{words:?} not in {stderr:?}");
        assert!(!dir.path().join("o.json").exists());
    }
    // the valid patch adapts
    std::fs::write(dir.path().join("ok.json"), quarter_cylinder().to_string()).unwrap();
    let out = run(
        dir.path(),
        &[
            "adapt",
            "--surface",
            "@ok.json",
            "--generate",
            "structured:9x9",
            "--max-iterations",
            "20",
            "-o",
            "o.json",
            "--quiet",
        ],
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// The real server: `beltrami serve` on port 0 with a scratch data folder,
/// its address read from its first JSON log line; stopped when dropped.
struct Server {
    base: String,
    client: reqwest::blocking::Client,
    process: Child,
    _dir: tempfile::TempDir,
}

impl Server {
    fn start() -> Server {
        let dir = tempfile::tempdir().unwrap();
        let data = dir.path().join("data");
        let mut process = Command::new(BIN)
            .args([
                "serve",
                "--addr",
                "127.0.0.1:0",
                "--workers",
                "1",
                "--log-format",
                "json",
            ])
            .arg("--data")
            .arg(&data)
            .stderr(Stdio::piped())
            .spawn()
            .unwrap_or_else(|e| panic!("cannot run {BIN}: {e}"));
        let (tx, rx) = mpsc::channel();
        let log = BufReader::new(process.stderr.take().unwrap());
        // read the log to its end, so that the server never blocks on it
        std::thread::spawn(move || {
            for line in log.lines().map_while(Result::ok) {
                let entry: Value = serde_json::from_str(&line).unwrap_or(Value::Null);
                if let Some(addr) = entry["addr"].as_str() {
                    let _ = tx.send(addr.to_string());
                }
            }
        });
        let addr = rx
            .recv_timeout(Duration::from_secs(30))
            .expect("the server logs its address");
        let server = Server {
            base: format!("http://{addr}"),
            client: reqwest::blocking::Client::new(),
            process,
            _dir: dir,
        };
        let deadline = Instant::now() + Duration::from_secs(20);
        while !server
            .client
            .get(server.url("/readyz"))
            .send()
            .is_ok_and(|r| r.status() == 200)
        {
            assert!(Instant::now() < deadline, "the server did not become ready");
            std::thread::sleep(Duration::from_millis(50));
        }
        server
    }

    fn url(&self, path: &str) -> String {
        format!("{}{path}", self.base)
    }

    /// POSTs `body` as JSON: status, content type, JSON answer.
    fn post(&self, path: &str, body: &Value) -> (u16, String, Value) {
        let r = self.client.post(self.url(path)).json(body).send().unwrap();
        let status = r.status().as_u16();
        let content_type = r.headers()["content-type"].to_str().unwrap().to_string();
        (status, content_type, r.json().unwrap())
    }

    fn get(&self, path: &str) -> Value {
        self.client
            .get(self.url(path))
            .send()
            .unwrap()
            .json()
            .unwrap()
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.process.kill();
        let _ = self.process.wait();
    }
}

#[test]
fn the_api_answers_bad_nurbs_with_422_and_runs_a_good_one() {
    let s = Server::start();
    for (surface, words) in bad_surfaces() {
        let mesh = json!({"generate": "structured:5x5"});
        for route in ["/v1/jobs", "/v1/quality"] {
            let body = json!({"mesh": mesh, "surface": surface});
            let (status, content_type, problem) = s.post(route, &body);
            assert_eq!(status, 422, "{route}: {problem}");
            assert_eq!(content_type, "application/problem+json");
            assert_eq!(problem["type"], "urn:beltrami:problem:invalid-surface");
            assert_eq!(problem["field"], "surface");
            let detail = problem["detail"].as_str().unwrap();
            assert!(
                detail.contains(words),
                "{route}: {words:?} not in {detail:?}"
            );
        }
    }
    // the corkscrew fit as a job: kept in the store and read back by the worker
    let job = json!({
        "mesh": {"generate": "structured:21x11"},
        "surface": read_json(&corkscrew_bspline()),
        "params": {"lambda2": 0.002, "max_iterations": 30, "stop": "iterations"}
    });
    let (status, _, accepted) = s.post("/v1/jobs", &job);
    assert_eq!(status, 202, "{accepted}");
    let id = accepted["id"].as_str().unwrap();
    let deadline = Instant::now() + Duration::from_secs(120);
    let done = loop {
        let j = s.get(&format!("/v1/jobs/{id}"));
        if matches!(
            j["status"].as_str(),
            Some("succeeded" | "failed" | "cancelled")
        ) {
            break j;
        }
        assert!(Instant::now() < deadline, "job {id} timed out: {j}");
        std::thread::sleep(Duration::from_millis(50));
    };
    assert_eq!(done["status"], "succeeded", "{done}");
    assert_eq!(done["progress"]["iteration"], 30, "{done}");
}
