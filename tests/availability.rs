//! Availability of the real binary against clients that hold or use up its
//! resources: connections that never send a request (HTTP/2 preface only)
//! under a low file-descriptor limit; concurrent large previews; job ids
//! that are not UUIDs, on both stores.

use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpStream;
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Barrier};
use std::time::{Duration, Instant};

use serde_json::{Value, json};

mod common;
use common::{Backing, Store};

/// A running `beltrami serve`, killed when dropped.
struct Service {
    child: Child,
    addr: String,
    _log: std::sync::mpsc::Receiver<String>,
}

impl Drop for Service {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

impl Service {
    /// Starts `beltrami serve ARGS` on a free port, under `ulimit -n FDS`
    /// when given, and reads its address from its log line "beltrami is
    /// serving".
    fn start(data: &std::path::Path, fds: Option<u32>, args: &[&str]) -> Service {
        let bin = env!("CARGO_BIN_EXE_beltrami");
        let mut command = match fds {
            Some(n) => {
                let mut c = Command::new("sh");
                c.arg("-c")
                    .arg(format!("ulimit -n {n} && exec \"$0\" \"$@\""))
                    .arg(bin);
                c
            }
            None => Command::new(bin),
        };
        command
            .arg("serve")
            .args([
                "--addr",
                "127.0.0.1:0",
                "--workers",
                "1",
                "--solver-threads",
                "1",
                "--log-format",
                "json",
            ])
            .arg("--data")
            .arg(data)
            .args(args)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::piped());
        let mut child = command.spawn().expect("start beltrami serve");
        let stderr = child.stderr.take().unwrap();
        let (tx, rx) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stderr).lines().map_while(Result::ok) {
                if tx.send(line).is_err() {
                    break;
                }
            }
        });
        let deadline = Instant::now() + Duration::from_secs(60);
        let addr = loop {
            let left = deadline.saturating_duration_since(Instant::now());
            let line = rx
                .recv_timeout(left)
                .expect("the service announces its address");
            if let Ok(v) = serde_json::from_str::<serde_json::Value>(&line)
                && v["message"] == "beltrami is serving"
            {
                break v["addr"].as_str().unwrap().to_string();
            }
        };
        Service {
            child,
            addr,
            _log: rx,
        }
    }

    fn url(&self, path: &str) -> String {
        format!("http://{}{path}", self.addr)
    }
}

fn client() -> reqwest::blocking::Client {
    reqwest::blocking::Client::builder()
        .timeout(Duration::from_secs(5))
        .build()
        .unwrap()
}

/// Whether the peer closes `stream` (end of stream or a reset) before
/// `deadline`, reading and discarding whatever it sends first.
fn closed_by(mut stream: &TcpStream, deadline: Instant) -> bool {
    let mut buf = [0u8; 1024];
    loop {
        let left = deadline.saturating_duration_since(Instant::now());
        if left.is_zero() {
            return false;
        }
        stream.set_read_timeout(Some(left)).unwrap();
        match stream.read(&mut buf) {
            Ok(0) => return true,
            Ok(_) => continue,
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) =>
            {
                return false;
            }
            Err(_) => return true,
        }
    }
}

/// 1000 connections that send the HTTP/2 preface and nothing else, to a
/// service allowed 256 file descriptors: `/healthz` still answers while they
/// are open, other routes answer 503 with Retry-After, and every one of them
/// is closed by the header deadline (the first request's).
#[test]
fn http2_preface_only_connections_neither_starve_health_nor_stay_open() {
    const PREFACE: &[u8] = b"PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n";
    let dir = tempfile::tempdir().unwrap();
    let service = Service::start(
        &dir.path().join("data"),
        Some(256),
        &["--header-timeout", "10"],
    );
    let opened = Instant::now();
    let addr: std::net::SocketAddr = service.addr.parse().unwrap();
    let held: Vec<TcpStream> = (0..1000)
        .map(|i| {
            let mut s = TcpStream::connect_timeout(&addr, Duration::from_secs(5))
                .unwrap_or_else(|e| panic!("connection {i} is not accepted: {e}"));
            s.write_all(PREFACE).expect("send the preface");
            s
        })
        .collect();
    let client = client();
    let health = client
        .get(service.url("/healthz"))
        .send()
        .expect("/healthz answers with 1000 idle connections open");
    assert_eq!(health.status(), 200);
    let ready = client.get(service.url("/readyz")).send().expect("/readyz");
    assert_eq!(ready.status(), 200);
    assert!(
        opened.elapsed() < Duration::from_secs(10),
        "the probes came too late to see the cap: {:?}",
        opened.elapsed()
    );
    let busy = client
        .get(service.url("/v1/jobs"))
        .send()
        .expect("/v1/jobs");
    assert_eq!(busy.status(), 503);
    assert!(busy.headers().contains_key("retry-after"));
    assert_eq!(busy.headers()["content-type"], "application/problem+json");
    // the header deadline (10 s) and a margin for a loaded machine
    let deadline = opened + Duration::from_secs(20);
    let open = held.iter().filter(|s| !closed_by(s, deadline)).count();
    assert_eq!(open, 0, "preface-only connections still open after 20 s");
    let jobs = client
        .get(service.url("/v1/jobs"))
        .send()
        .expect("/v1/jobs");
    assert_eq!(jobs.status(), 200, "the cap frees up once they are closed");
}

/// Submits a small job and returns its id.
fn submit(service: &Service) -> String {
    let body = json!({
        "mesh": {"generate": "structured:21x21"},
        "surface": {"kind": "builtin", "name": "corkscrew"},
        "params": {"max_iterations": 2, "stop": "iterations"}
    });
    let submitted: Value = client()
        .post(service.url("/v1/jobs"))
        .json(&body)
        .send()
        .and_then(|r| r.error_for_status())
        .expect("the job is accepted")
        .json()
        .unwrap();
    submitted["id"].as_str().expect("a job id").to_owned()
}

/// Six 4096 × 4096 previews at once: some are refused with 503, a problem
/// with Retry-After; none fails; `/healthz` answers while they render.
#[test]
fn concurrent_large_previews_are_capped() {
    const AT_ONCE: usize = 6;
    let dir = tempfile::tempdir().unwrap();
    let service = Service::start(&dir.path().join("data"), None, &[]);
    let id = submit(&service);
    let url = service.url(&format!(
        "/v1/jobs/{id}/preview.png?mesh=initial&size=4096x4096"
    ));
    let start = Arc::new(Barrier::new(AT_ONCE + 1));
    let previews: Vec<_> = (0..AT_ONCE)
        .map(|_| {
            let (url, start) = (url.clone(), start.clone());
            std::thread::spawn(move || {
                let client = reqwest::blocking::Client::builder()
                    .timeout(Duration::from_secs(300))
                    .build()
                    .unwrap();
                start.wait();
                let r = client.get(&url).send().expect("a preview answers");
                let header = |name: &str| {
                    r.headers()
                        .get(name)
                        .map(|v| v.to_str().unwrap().to_string())
                };
                (
                    r.status().as_u16(),
                    header("retry-after"),
                    header("content-type"),
                )
            })
        })
        .collect();
    start.wait();
    std::thread::sleep(Duration::from_millis(100));
    let health = client()
        .get(service.url("/healthz"))
        .send()
        .expect("/healthz answers while previews render");
    assert_eq!(health.status(), 200);
    let answers: Vec<_> = previews.into_iter().map(|p| p.join().unwrap()).collect();
    let refused = answers.iter().filter(|a| a.0 == 503).count();
    assert!(
        answers.iter().all(|a| a.0 == 200 || a.0 == 503),
        "a preview neither rendered nor was refused as busy: {answers:?}"
    );
    assert!(
        refused > 0 && refused < AT_ONCE,
        "{refused} of {AT_ONCE} concurrent 4096x4096 previews refused: {answers:?}"
    );
    for (_, retry_after, content_type) in answers.iter().filter(|a| a.0 == 503) {
        assert!(retry_after.is_some(), "a 503 without Retry-After");
        assert_eq!(content_type.as_deref(), Some("application/problem+json"));
    }
}

/// A job id that is not a UUID (a NUL byte in it, among others) answers 404
/// with a problem on every job route, on both stores.
fn ids_that_are_not_uuids_are_not_found(store: Store) {
    let dir = tempfile::tempdir().unwrap();
    let backing = Backing::new(store);
    let url = backing.store_url();
    let mut args = vec![];
    if let Some(url) = &url {
        args.extend(["--store", url.as_str()]);
    }
    let service = Service::start(&dir.path().join("data"), None, &args);
    let client = client();
    for id in [
        "a%00b",
        "%00",
        "not-a-uuid",
        "0000000-0000-0000-0000-000000000000%00",
    ] {
        let routes = [
            (reqwest::Method::GET, format!("/v1/jobs/{id}")),
            (reqwest::Method::DELETE, format!("/v1/jobs/{id}")),
            (reqwest::Method::POST, format!("/v1/jobs/{id}/cancel")),
            (reqwest::Method::GET, format!("/v1/jobs/{id}/result")),
            (reqwest::Method::GET, format!("/v1/jobs/{id}/report")),
            (reqwest::Method::GET, format!("/v1/jobs/{id}/events")),
            (reqwest::Method::GET, format!("/v1/jobs/{id}/preview.png")),
        ];
        for (method, path) in routes {
            let r = client
                .request(method.clone(), service.url(&path))
                .send()
                .unwrap();
            assert_eq!(r.status(), 404, "{method} {path}");
            assert_eq!(
                r.headers()["content-type"],
                "application/problem+json",
                "{method} {path}"
            );
        }
    }
}

#[test]
fn ids_that_are_not_uuids_are_not_found_sqlite() {
    ids_that_are_not_uuids_are_not_found(Store::Sqlite);
}

#[test]
fn ids_that_are_not_uuids_are_not_found_postgres() {
    let test = concat!(
        module_path!(),
        "::ids_that_are_not_uuids_are_not_found_postgres"
    );
    if common::postgres_reachable(test) {
        ids_that_are_not_uuids_are_not_found(Store::Postgres);
    }
}
