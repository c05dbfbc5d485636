//! Durability of the real binary: `kill -9` while a job runs and two wait,
//! then a restart on the same data folder; a graceful SIGTERM; and the crash
//! harness, SIGKILLs at random moments while 50 jobs are submitted and run.

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use serde_json::{Value, json};

mod common;
use common::{Backing, Store};

struct Service {
    child: Child,
    base: String,
}

/// A `#[test]` of each test body, one per store.
macro_rules! on_both_stores {
    ($($name:ident),* $(,)?) => {
        mod sqlite {
            $(
                #[test]
                fn $name() {
                    super::$name(super::Store::Sqlite);
                }
            )*
        }
        mod postgres {
            $(
                #[test]
                fn $name() {
                    let test = concat!(module_path!(), "::", stringify!($name));
                    if super::common::postgres_reachable(test) {
                        super::$name(super::Store::Postgres);
                    }
                }
            )*
        }
    };
}

/// Starts `beltrami serve` with one worker on a free port.
fn start(data: &std::path::Path, backing: &Backing) -> Service {
    launch("serve", data, backing, "1")
}

/// Starts `beltrami SUBCOMMAND` (`serve` or `worker`) with `workers` workers
/// on a free port and reads the address from its JSON log line "beltrami is
/// serving".
fn launch(subcommand: &str, data: &std::path::Path, backing: &Backing, workers: &str) -> Service {
    let mut command = Command::new(env!("CARGO_BIN_EXE_beltrami"));
    command.arg(subcommand);
    if let Some(url) = backing.store_url() {
        command.arg("--store").arg(url);
    }
    let mut child = command
        .args([
            "--addr",
            "127.0.0.1:0",
            "--workers",
            workers,
            "--solver-threads",
            "1",
            "--log-format",
            "json",
            // a killed service's jobs come back once their lease runs out
            // (at once on SQLite, which only one process uses)
            "--lease-seconds",
            "2",
        ])
        .arg("--data")
        .arg(data)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap_or_else(|e| panic!("start beltrami {subcommand}: {e}"));
    let stderr = child.stderr.take().unwrap();
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let mut sent = false;
        for line in BufReader::new(stderr).lines() {
            let Ok(line) = line else { break };
            if !sent
                && let Ok(v) = serde_json::from_str::<Value>(&line)
                && v["message"] == "beltrami is serving"
            {
                let _ = tx.send(v["addr"].as_str().unwrap_or_default().to_string());
                sent = true;
            }
        }
    });
    let addr = rx
        .recv_timeout(Duration::from_secs(60))
        .expect("the service announces its address");
    Service {
        child,
        base: format!("http://{addr}"),
    }
}

fn client() -> reqwest::blocking::Client {
    reqwest::blocking::Client::builder()
        .timeout(Duration::from_secs(10))
        .build()
        .unwrap()
}

fn submit(s: &Service, grid: &str, iterations: usize) -> String {
    let body = json!({
        "mesh": {"generate": format!("structured:{grid}")},
        "surface": {"kind": "builtin", "name": "corkscrew"},
        "params": {"lambda2": 0.002, "max_iterations": iterations, "stop": "iterations"}
    });
    let r = client()
        .post(format!("{}/v1/jobs", s.base))
        .json(&body)
        .send()
        .unwrap();
    assert_eq!(r.status(), 202);
    r.json::<Value>().unwrap()["id"]
        .as_str()
        .unwrap()
        .to_string()
}

fn job(s: &Service, id: &str) -> Value {
    client()
        .get(format!("{}/v1/jobs/{id}", s.base))
        .send()
        .unwrap()
        .json()
        .unwrap()
}

fn wait(s: &Service, id: &str, timeout: Duration, done: impl Fn(&Value) -> bool) -> Value {
    let deadline = Instant::now() + timeout;
    loop {
        let j = job(s, id);
        if done(&j) {
            return j;
        }
        assert!(Instant::now() < deadline, "job {id} timed out: {j}");
        std::thread::sleep(Duration::from_millis(50));
    }
}

fn kill_9_loses_no_accepted_job(store: Store) {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    let backing = Backing::new(store);
    let mut a = start(&data, &backing);
    let long = submit(&a, "41x21", 10_000);
    let waiting = [submit(&a, "11x6", 30), submit(&a, "11x6", 40)];
    wait(&a, &long, Duration::from_secs(60), |j| {
        j["status"] == "running" && j["progress"]["iteration"].as_u64().unwrap_or(0) > 0
    });
    a.child.kill().unwrap(); // SIGKILL
    a.child.wait().unwrap();

    let mut b = start(&data, &backing);
    // the job that was running is queued again (on PostgreSQL once its lease
    // has run out) and runs first; cancel it once it has restarted so the
    // test does not wait for 10 000 iterations
    let j = wait(&b, &long, Duration::from_secs(60), |j| {
        j["status"] == "running" && j["attempts"] == 2
    });
    assert_eq!(j["attempts"], 2, "{j}");
    let r = client()
        .post(format!("{}/v1/jobs/{long}/cancel", b.base))
        .send()
        .unwrap();
    assert_eq!(r.status(), 202);
    assert_eq!(
        wait(&b, &long, Duration::from_secs(60), |j| j["status"]
            == "cancelled")["status"],
        "cancelled"
    );
    for id in &waiting {
        let j = wait(&b, id, Duration::from_secs(120), |j| {
            j["status"] == "succeeded"
        });
        assert_eq!(j["attempts"], 1);
    }
    b.child.kill().unwrap();
    b.child.wait().unwrap();
}

fn kill_9_then_restart_finishes_the_running_job(store: Store) {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    let backing = Backing::new(store);
    let mut a = start(&data, &backing);
    let id = submit(&a, "41x21", 400);
    wait(&a, &id, Duration::from_secs(60), |j| {
        j["status"] == "running"
    });
    a.child.kill().unwrap();
    a.child.wait().unwrap();
    let mut b = start(&data, &backing);
    let j = wait(&b, &id, Duration::from_secs(300), |j| {
        j["status"] == "succeeded"
    });
    assert_eq!(j["progress"]["iteration"], 400);
    assert!(j["attempts"].as_u64().unwrap() >= 1);
    b.child.kill().unwrap();
    b.child.wait().unwrap();
}

fn sigterm_hands_the_running_job_back_and_exits(store: Store) {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    let backing = Backing::new(store);
    let mut a = start(&data, &backing);
    let id = submit(&a, "41x21", 10_000);
    wait(&a, &id, Duration::from_secs(60), |j| {
        j["status"] == "running"
    });
    // an open event stream must not hold the shutdown up
    let events = reqwest::blocking::Client::new()
        .get(format!("{}/v1/jobs/{id}/events", a.base))
        .send()
        .unwrap();
    assert_eq!(events.status(), 200);
    let term = Command::new("kill")
        .args(["-TERM", &a.child.id().to_string()])
        .status()
        .unwrap();
    assert!(term.success());
    let t0 = Instant::now();
    let status = loop {
        if let Some(s) = a.child.try_wait().unwrap() {
            break s;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(30),
            "no exit after SIGTERM"
        );
        std::thread::sleep(Duration::from_millis(50));
    };
    assert!(status.success(), "{status:?}");
    drop(events);
    let mut b = start(&data, &backing);
    let j = job(&b, &id);
    assert!(j["status"] == "queued" || j["status"] == "running", "{j}");
    let r = client()
        .delete(format!("{}/v1/jobs/{id}", b.base))
        .send()
        .unwrap();
    assert_eq!(r.status(), 204);
    b.child.kill().unwrap();
    b.child.wait().unwrap();
}

/// Scale-out on one PostgreSQL store: an API-only node (`serve --workers 0`)
/// takes the jobs, two `beltrami worker` processes run them, each exactly
/// once; a worker answers only health and metrics.
#[test]
fn an_api_node_and_two_worker_processes_share_a_postgres_store() {
    let test = concat!(
        module_path!(),
        "::an_api_node_and_two_worker_processes_share_a_postgres_store"
    );
    if !common::postgres_reachable(test) {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let backing = Backing::new(Store::Postgres);
    let mut api = launch("serve", &dir.path().join("api"), &backing, "0");
    let mut workers = [
        launch("worker", &dir.path().join("w1"), &backing, "1"),
        launch("worker", &dir.path().join("w2"), &backing, "1"),
    ];
    let ids: Vec<String> = (0..12).map(|k| submit(&api, "11x6", 20 + k)).collect();
    for id in &ids {
        let j = wait(&api, id, Duration::from_secs(120), |j| {
            j["status"] == "succeeded"
        });
        assert_eq!(j["attempts"], 1, "run exactly once: {j}");
    }
    for w in &workers {
        let health = client().get(format!("{}/healthz", w.base)).send().unwrap();
        assert_eq!(health.status(), 200);
        let metrics = client().get(format!("{}/metrics", w.base)).send().unwrap();
        assert_eq!(metrics.status(), 200);
        let jobs = client().get(format!("{}/v1/jobs", w.base)).send().unwrap();
        assert_eq!(jobs.status(), 404, "a worker has no API");
    }
    for s in workers.iter_mut().chain([&mut api]) {
        s.child.kill().unwrap();
        s.child.wait().unwrap();
    }
}

/// A small deterministic generator for the harness's random moments
/// (xorshift64*), seeded from the clock or `BELTRAMI_CRASH_SEED`.
struct Moments(u64);

impl Moments {
    fn new() -> Moments {
        let seed = std::env::var("BELTRAMI_CRASH_SEED")
            .ok()
            .and_then(|s| s.parse().ok())
            .unwrap_or_else(|| {
                std::time::SystemTime::now()
                    .duration_since(std::time::UNIX_EPOCH)
                    .unwrap()
                    .as_nanos() as u64
            });
        eprintln!("crash harness seed: {seed} (BELTRAMI_CRASH_SEED to replay)");
        Moments(seed | 1)
    }

    /// Uniform in `lo..hi` milliseconds.
    fn millis(&mut self, lo: u64, hi: u64) -> Duration {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        let r = self.0.wrapping_mul(0x2545_f491_4f6c_dd1d);
        Duration::from_millis(lo + r % (hi - lo))
    }
}

/// The harness's jobs: 50 different ones (grids, surfaces, λ², lengths), of
/// a few hundred milliseconds each.
fn harness_jobs() -> Vec<Value> {
    (0..50)
        .map(|k| {
            let surface = ["corkscrew", "table", "monkey_saddle"][k % 3];
            json!({
                "mesh": {"generate": format!("structured:{}x{}", 31 + 2 * (k % 6), 16 + k % 4)},
                "surface": {"kind": "builtin", "name": surface},
                "params": {
                    "lambda2": 0.0005 + 0.0001 * k as f64,
                    "boundary": "sliding",
                    "max_iterations": 60 + 4 * k,
                    "stop": "iterations"
                }
            })
        })
        .collect()
}

/// Submits job `k` under the idempotency key `harness-k` to whichever
/// service `base` names now, retrying through refused connections and
/// lost answers until a 202 comes back: its job id.
fn submit_until_accepted(base: &std::sync::Mutex<String>, k: usize, body: &Value) -> String {
    let client = client();
    loop {
        let url = format!("{}/v1/jobs", base.lock().unwrap());
        match client
            .post(url)
            .header("Idempotency-Key", format!("harness-{k}"))
            .json(body)
            .send()
        {
            Ok(r) if r.status() == 202 => {
                return r.json::<Value>().unwrap()["id"]
                    .as_str()
                    .unwrap()
                    .to_string();
            }
            Ok(r) => assert!(
                r.status().is_server_error(),
                "job {k}: unexpected {}",
                r.status()
            ),
            Err(_) => {} // the service was killed under the request
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Every job of the list, following the pages.
fn all_jobs(s: &Service) -> Vec<Value> {
    let mut out = Vec::new();
    let mut next = Some("/v1/jobs?limit=20".to_string());
    while let Some(path) = next {
        let page: Value = client()
            .get(format!("{}{path}", s.base))
            .send()
            .unwrap()
            .json()
            .unwrap();
        out.extend(page["jobs"].as_array().unwrap().iter().cloned());
        next = page["links"]["next"].as_str().map(str::to_string);
    }
    out
}

fn result_of(s: &Service, id: &str) -> Vec<u8> {
    let r = client()
        .get(format!("{}/v1/jobs/{id}/result", s.base))
        .send()
        .unwrap();
    assert_eq!(r.status(), 200, "result of {id}");
    r.bytes().unwrap().to_vec()
}

/// The crash harness: 50 jobs submitted (with idempotency keys, retried
/// through the crashes) while the service is SIGKILLed at random moments at
/// least 5 times and restarted on the same data folder. Every accepted job
/// ends `succeeded`, exactly once (one job per key, no job the client did
/// not get an id for), with a result identical, byte for byte, to the same
/// job's on an undisturbed service.
fn sigkill_at_random_moments_loses_and_repeats_no_job(store: Store) {
    const KILLS: usize = 6;
    let jobs = harness_jobs();
    let dir = tempfile::tempdir().unwrap();

    // the undisturbed run
    let reference: Vec<Vec<u8>> = {
        let backing = Backing::new(store);
        let mut s = launch("serve", &dir.path().join("reference"), &backing, "2");
        let base = std::sync::Mutex::new(s.base.clone());
        let ids: Vec<String> = (0..jobs.len())
            .map(|k| submit_until_accepted(&base, k, &jobs[k]))
            .collect();
        let out = ids
            .iter()
            .map(|id| {
                wait(&s, id, Duration::from_secs(300), |j| {
                    j["status"] == "succeeded"
                });
                result_of(&s, id)
            })
            .collect();
        s.child.kill().unwrap();
        s.child.wait().unwrap();
        out
    };

    // the same jobs, with SIGKILLs
    let backing = Backing::new(store);
    let data = dir.path().join("crashing");
    let mut s = launch("serve", &data, &backing, "2");
    let base = std::sync::Arc::new(std::sync::Mutex::new(s.base.clone()));
    let submitter = {
        let (base, jobs) = (base.clone(), jobs.clone());
        std::thread::spawn(move || {
            (0..jobs.len())
                .map(|k| {
                    let id = submit_until_accepted(&base, k, &jobs[k]);
                    std::thread::sleep(Duration::from_millis(15));
                    id
                })
                .collect::<Vec<String>>()
        })
    };
    let mut moments = Moments::new();
    let mut running_at_kill = Vec::new();
    for _ in 0..KILLS {
        std::thread::sleep(moments.millis(150, 900));
        let running = client()
            .get(format!("{}/v1/jobs?status=running", s.base))
            .send()
            .ok()
            .and_then(|r| r.json::<Value>().ok())
            .map_or(0, |v| v["jobs"].as_array().map_or(0, Vec::len));
        running_at_kill.push(running);
        s.child.kill().unwrap(); // SIGKILL
        s.child.wait().unwrap();
        s = launch("serve", &data, &backing, "2");
        *base.lock().unwrap() = s.base.clone();
    }
    let accepted = submitter.join().unwrap();

    let deadline = Instant::now() + Duration::from_secs(600);
    let listed = loop {
        let listed = all_jobs(&s);
        if listed.len() == accepted.len() && listed.iter().all(|j| j["status"] == "succeeded") {
            break listed;
        }
        assert!(
            listed
                .iter()
                .all(|j| j["status"] != "failed" && j["status"] != "cancelled"),
            "a job did not succeed: {listed:?}"
        );
        assert!(Instant::now() < deadline, "jobs did not finish: {listed:?}");
        std::thread::sleep(Duration::from_millis(100));
    };
    // exactly the accepted jobs, each once
    let mut listed_ids: Vec<&str> = listed.iter().map(|j| j["id"].as_str().unwrap()).collect();
    listed_ids.sort_unstable();
    let mut accepted_ids: Vec<&str> = accepted.iter().map(String::as_str).collect();
    accepted_ids.sort_unstable();
    accepted_ids.dedup();
    assert_eq!(accepted_ids.len(), 50, "one job per idempotency key");
    assert_eq!(listed_ids, accepted_ids);
    for (k, id) in accepted.iter().enumerate() {
        assert!(
            result_of(&s, id) == reference[k],
            "job {k} ({id}): its result differs from the undisturbed run's"
        );
    }
    let rerun = listed
        .iter()
        .filter(|j| j["attempts"].as_u64() > Some(1))
        .count();
    eprintln!(
        "crash harness: {KILLS} SIGKILLs, running jobs at each kill {running_at_kill:?}, \
         {rerun} of 50 jobs ran more than once, every result identical"
    );
    assert!(
        running_at_kill.iter().any(|&n| n > 0),
        "no kill landed while a job ran: {running_at_kill:?}"
    );
    s.child.kill().unwrap();
    s.child.wait().unwrap();
}

on_both_stores!(
    sigkill_at_random_moments_loses_and_repeats_no_job,
    kill_9_loses_no_accepted_job,
    kill_9_then_restart_finishes_the_running_job,
    sigterm_hands_the_running_job_back_and_exits,
);
