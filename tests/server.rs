//! The service end to end: the real server on port 0 with a temporary data
//! folder, driven over HTTP.

use std::time::{Duration, Instant};

use beltrami::config::ServeConfig;
use beltrami::http::launch_with_tcp_listener;
use serde_json::{Value, json};

mod common;
use common::{Backing, Store};
use tokio::net::TcpListener;
use tokio::sync::oneshot;

/// `#[tokio::test]`s of each test body, one per store.
macro_rules! on_both_stores {
    ($($name:ident),* $(,)?) => {
        mod sqlite {
            $(
                #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
                async fn $name() {
                    super::$name(super::Store::Sqlite).await;
                }
            )*
        }
        mod postgres {
            $(
                #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
                async fn $name() {
                    let test = concat!(module_path!(), "::", stringify!($name));
                    if super::common::postgres_reachable(test) {
                        super::$name(super::Store::Postgres).await;
                    }
                }
            )*
        }
    };
}

struct Server {
    base: String,
    client: reqwest::Client,
    stop: Option<oneshot::Sender<()>>,
    handle: tokio::task::JoinHandle<Result<(), beltrami::http::ServeError>>,
    _dir: tempfile::TempDir,
    _backing: Backing,
}

impl Server {
    async fn start(store: Store, tweak: impl FnOnce(&mut ServeConfig)) -> Server {
        let dir = tempfile::tempdir().unwrap();
        let mut config = ServeConfig::with_data(dir.path().join("data"));
        config.workers = Some(1);
        config.solver_threads = Some(1);
        let backing = Backing::new(store);
        config.store = backing.store_url();
        tweak(&mut config);
        let listener = TcpListener::bind("127.0.0.1:0").await.unwrap();
        let addr = listener.local_addr().unwrap();
        let (tx, rx) = oneshot::channel::<()>();
        let handle = tokio::spawn(launch_with_tcp_listener(config, listener, async {
            let _ = rx.await;
        }));
        let server = Server {
            base: format!("http://{addr}"),
            client: reqwest::Client::new(),
            stop: Some(tx),
            handle,
            _dir: dir,
            _backing: backing,
        };
        // ready once /readyz answers
        let deadline = Instant::now() + Duration::from_secs(20);
        loop {
            if let Ok(r) = server.client.get(server.url("/readyz")).send().await
                && r.status() == 200
            {
                break;
            }
            assert!(Instant::now() < deadline, "server did not become ready");
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
        server
    }

    fn url(&self, path: &str) -> String {
        format!("{}{path}", self.base)
    }

    async fn post_json(&self, path: &str, body: &Value) -> reqwest::Response {
        self.client
            .post(self.url(path))
            .json(body)
            .send()
            .await
            .unwrap()
    }

    async fn get(&self, path: &str) -> reqwest::Response {
        self.client.get(self.url(path)).send().await.unwrap()
    }

    async fn delete(&self, path: &str) -> reqwest::Response {
        self.client.delete(self.url(path)).send().await.unwrap()
    }

    async fn get_json(&self, path: &str) -> (u16, Value) {
        let r = self.client.get(self.url(path)).send().await.unwrap();
        let status = r.status().as_u16();
        (status, r.json().await.unwrap_or(Value::Null))
    }

    /// Polls a job until `done(job)` or the timeout.
    async fn wait_job(&self, id: &str, timeout: Duration, done: impl Fn(&Value) -> bool) -> Value {
        let deadline = Instant::now() + timeout;
        loop {
            let (code, job) = self.get_json(&format!("/v1/jobs/{id}")).await;
            assert_eq!(code, 200, "{job}");
            if done(&job) {
                return job;
            }
            assert!(Instant::now() < deadline, "job {id} timed out: {job}");
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
    }

    async fn finished(&self, id: &str) -> Value {
        self.wait_job(id, Duration::from_secs(120), |j| {
            matches!(
                j["status"].as_str(),
                Some("succeeded" | "failed" | "cancelled")
            )
        })
        .await
    }

    async fn submit(&self, body: &Value) -> String {
        let r = self.post_json("/v1/jobs", body).await;
        assert_eq!(r.status(), 202);
        let loc = r.headers()["location"].to_str().unwrap().to_string();
        let v: Value = r.json().await.unwrap();
        assert_eq!(loc, format!("/v1/jobs/{}", v["id"].as_str().unwrap()));
        assert_eq!(v["status"], "queued");
        v["id"].as_str().unwrap().to_string()
    }

    async fn stop(mut self) {
        let _ = self.stop.take().unwrap().send(());
        tokio::time::timeout(Duration::from_secs(30), &mut self.handle)
            .await
            .expect("graceful shutdown in time")
            .unwrap()
            .unwrap();
    }
}

fn corkscrew_job(grid: &str, iterations: usize, stop: &str) -> Value {
    json!({
        "mesh": {"generate": format!("structured:{grid}")},
        "surface": {"kind": "builtin", "name": "corkscrew"},
        "params": {"lambda2": 0.002, "boundary": "sliding", "max_iterations": iterations, "stop": stop}
    })
}

async fn assert_problem(r: reqwest::Response, status: u16, needle: &str) -> Value {
    assert_eq!(r.status().as_u16(), status);
    assert_eq!(r.headers()["content-type"], "application/problem+json");
    let body: Value = r.json().await.unwrap();
    assert_eq!(body["status"], status);
    let detail = body["detail"].as_str().unwrap_or_default().to_string();
    assert!(
        detail.contains(needle),
        "problem detail {detail:?} does not name {needle:?}"
    );
    assert!(
        body["type"]
            .as_str()
            .unwrap()
            .starts_with("urn:beltrami:problem:")
    );
    body
}

async fn json_job_end_to_end_with_every_result_format(store: Store) {
    let s = Server::start(store, |_| {}).await;
    let id = s.submit(&corkscrew_job("21x11", 60, "iterations")).await;
    let job = s.finished(&id).await;
    assert_eq!(job["status"], "succeeded", "{job}");
    assert_eq!(job["progress"]["iteration"], 60);
    assert_eq!(job["mesh"]["nodes"], 231);

    // the same adaptation run directly gives the same mesh
    let r = s.get(&format!("/v1/jobs/{id}/result")).await;
    assert_eq!(r.headers()["content-type"], "application/json");
    let result = beltrami::formats::json::decode(&r.bytes().await.unwrap()).unwrap();
    let surface = beltrami::solver::surface::Builtin::Corkscrew;
    let mesh = beltrami::solver::generate::structured(&surface.domain(), 21, 11).unwrap();
    let params = beltrami::solver::Params {
        lambda2: 0.002,
        max_iterations: 60,
        stop: beltrami::solver::StopRule::Iterations,
        ..Default::default()
    };
    let direct = beltrami::solver::adapt(
        &mesh,
        &surface,
        &params,
        beltrami::solver::Parallelism::Sequential,
        &mut beltrami::solver::NoProgress,
    )
    .unwrap();
    assert_eq!(result.cells, direct.mesh.cells);
    for (a, b) in result.uv.iter().zip(&direct.mesh.uv) {
        assert!((a[0] - b[0]).abs() < 1e-12 && (a[1] - b[1]).abs() < 1e-12);
    }
    let (code, report) = s.get_json(&format!("/v1/jobs/{id}/report")).await;
    assert_eq!(code, 200);
    let mean = report["final"]["mean_deviation_deg"].as_f64().unwrap();
    assert!((mean - direct.report.final_quality.mean_deviation_deg).abs() < 1e-9);
    assert_eq!(report["iterations"], 60);

    // glb by Accept, gltf by ?format=, 406 for what we cannot give
    let r = s
        .client
        .get(s.url(&format!("/v1/jobs/{id}/result")))
        .header("accept", "model/gltf-binary")
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 200);
    assert_eq!(r.headers()["content-type"], "model/gltf-binary");
    let glb = r.bytes().await.unwrap();
    assert_eq!(&glb[..4], b"glTF");
    let (code, gltf) = s
        .get_json(&format!("/v1/jobs/{id}/result?format=gltf"))
        .await;
    assert_eq!(code, 200);
    assert_eq!(gltf["asset"]["version"], "2.0");
    let r = s
        .client
        .get(s.url(&format!("/v1/jobs/{id}/result")))
        .header("accept", "text/html")
        .send()
        .await
        .unwrap();
    assert_problem(r, 406, "application/json").await;

    // the glb goes back in as a multipart upload (TEXCOORD_0 = (u, v)), quads intact
    let spec = json!({"surface": {"kind": "builtin", "name": "corkscrew"}, "params": {"max_iterations": 5, "stop": "iterations"}});
    let form = reqwest::multipart::Form::new()
        .part(
            "spec",
            reqwest::multipart::Part::text(spec.to_string())
                .mime_str("application/json")
                .unwrap(),
        )
        .part(
            "mesh",
            reqwest::multipart::Part::bytes(glb.to_vec())
                .file_name("adapted.glb")
                .mime_str("model/gltf-binary")
                .unwrap(),
        );
    let r = s
        .client
        .post(s.url("/v1/jobs"))
        .multipart(form)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 202, "{:?}", r.text().await);
    let v: Value = r.json().await.unwrap();
    let job2 = s.finished(v["id"].as_str().unwrap()).await;
    assert_eq!(job2["status"], "succeeded", "{job2}");
    assert_eq!(job2["mesh"]["source"], "glb");
    assert_eq!(job2["mesh"]["cells"], 200);
    s.stop().await;
}

async fn cancel_running_then_delete(store: Store) {
    let s = Server::start(store, |_| {}).await;
    let long = || corkscrew_job("101x51", 10_000, "iterations");
    let id = s.submit(&long()).await;
    s.wait_job(&id, Duration::from_secs(60), |j| j["status"] == "running")
        .await;
    let cancel = |id: &str| {
        s.client
            .post(s.url(&format!("/v1/jobs/{id}/cancel")))
            .send()
    };
    let r = cancel(&id).await.unwrap();
    assert_eq!(r.status(), 202);
    let v: Value = r.json().await.unwrap();
    assert_eq!(v["cancel_requested"], true);
    let job = s.finished(&id).await;
    assert_eq!(job["status"], "cancelled", "{job}");
    let r = s.get(&format!("/v1/jobs/{id}/result")).await;
    assert_problem(r, 409, "cancelled").await;
    assert_problem(cancel(&id).await.unwrap(), 409, "cannot be cancelled").await;
    let r = s.delete(&format!("/v1/jobs/{id}")).await;
    assert_eq!(r.status(), 204);
    let r = s.get(&format!("/v1/jobs/{id}")).await;
    assert_problem(r, 404, &id).await;

    // deleting a running job stops it and leaves nothing behind
    let id = s.submit(&long()).await;
    s.wait_job(&id, Duration::from_secs(60), |j| j["status"] == "running")
        .await;
    let r = s.delete(&format!("/v1/jobs/{id}")).await;
    assert_eq!(r.status(), 204);
    let r = s.get(&format!("/v1/jobs/{id}")).await;
    assert_problem(r, 404, &id).await;
    // the worker is free again
    let small = s.submit(&corkscrew_job("11x6", 5, "iterations")).await;
    assert_eq!(s.finished(&small).await["status"], "succeeded");
    s.stop().await;
}

async fn full_queue_answers_503_with_retry_after(store: Store) {
    let s = Server::start(store, |c| c.queue_capacity = 1).await;
    let running = s
        .submit(&corkscrew_job("101x51", 10_000, "iterations"))
        .await;
    s.wait_job(&running, Duration::from_secs(60), |j| {
        j["status"] == "running"
    })
    .await;
    let queued = s.submit(&corkscrew_job("11x6", 5, "iterations")).await;
    let r = s
        .post_json("/v1/jobs", &corkscrew_job("11x6", 5, "iterations"))
        .await;
    assert!(r.headers().contains_key("retry-after"));
    assert_problem(r, 503, "queue is full").await;
    // a queued job cancelled at once frees its place
    let r = s
        .client
        .post(s.url(&format!("/v1/jobs/{queued}/cancel")))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 200);
    let (_, job) = s.get_json(&format!("/v1/jobs/{queued}")).await;
    assert_eq!(job["status"], "cancelled");
    s.submit(&corkscrew_job("11x6", 5, "iterations")).await;
    // result before the end
    let r = s.get(&format!("/v1/jobs/{running}/result")).await;
    assert_problem(r, 409, "running").await;
    let r = s.delete(&format!("/v1/jobs/{running}")).await;
    assert_eq!(r.status(), 204);
    s.stop().await;
}

async fn bad_inputs_get_problems_and_the_server_stays_healthy(store: Store) {
    let s = Server::start(store, |c| c.limits.max_body_bytes = 64 * 1024).await;
    let post_raw = |ct: &'static str, body: Vec<u8>| {
        let req = s
            .client
            .post(s.url("/v1/jobs"))
            .header("content-type", ct)
            .body(body);
        async move { req.send().await.unwrap() }
    };
    assert_problem(
        post_raw("application/json", b"{\"mesh\": [".to_vec()).await,
        400,
        "EOF",
    )
    .await;
    assert_problem(
        post_raw("text/plain", b"hello".to_vec()).await,
        415,
        "text/plain",
    )
    .await;
    let unknown = json!({"mesh": {"generate": "structured:5x5"}, "surface": {"kind": "builtin", "name": "klein"}});
    let p = assert_problem(s.post_json("/v1/jobs", &unknown).await, 422, "klein").await;
    assert_eq!(p["field"], "surface");
    let bad_index = json!({"mesh": {"uv": [[0, 0], [1, 0], [0, 1]], "cells": [[0, 1, 7]]}, "surface": {"kind": "builtin", "name": "plane"}});
    let p = assert_problem(s.post_json("/v1/jobs", &bad_index).await, 422, "node 7").await;
    assert_eq!(p["field"], "mesh");
    let bad_expr = json!({"mesh": {"generate": "structured:5x5"}, "surface": {"kind": "explicit", "f": "sin(u", "domain": [0, 1, 0, 1]}});
    assert_problem(s.post_json("/v1/jobs", &bad_expr).await, 422, "position").await;
    let bad_param = json!({"mesh": {"generate": "structured:5x5"}, "surface": {"kind": "builtin", "name": "plane"}, "params": {"lambda2": -1}});
    let p = assert_problem(s.post_json("/v1/jobs", &bad_param).await, 422, "lambda2").await;
    assert_eq!(p["field"], "params.lambda2");
    let unknown_param = json!({"mesh": {"generate": "structured:5x5"}, "surface": {"kind": "builtin", "name": "plane"}, "params": {"lamda2": 1}});
    assert_problem(s.post_json("/v1/jobs", &unknown_param).await, 422, "lamda2").await;
    let outside = json!({"mesh": {"uv": [[0, 0], [1, 0], [0, 1.5]], "cells": [[0, 1, 2]]}, "surface": {"kind": "builtin", "name": "plane"}});
    assert_problem(s.post_json("/v1/jobs", &outside).await, 422, "outside").await;
    // garbage .glb in a multipart upload
    let spec = json!({"surface": {"kind": "builtin", "name": "plane"}});
    let form = reqwest::multipart::Form::new()
        .text("spec", spec.to_string())
        .part(
            "mesh",
            reqwest::multipart::Part::bytes(b"glTF\x02\x00\x00\x00garbage".to_vec())
                .file_name("x.glb"),
        );
    let r = s
        .client
        .post(s.url("/v1/jobs"))
        .multipart(form)
        .send()
        .await
        .unwrap();
    assert_problem(r, 422, "glb").await;
    // over the body limit, by a byte (a body that fits the socket buffers:
    // reqwest writes it before it reads the early 413)
    let big = vec![b' '; 64 * 1024 + 1];
    assert_problem(post_raw("application/json", big).await, 413, "limit").await;
    // unknown job, unknown route, wrong method
    let r = s.get("/v1/jobs/no-such-job").await;
    assert_problem(r, 404, "no-such-job").await;
    let r = s.client.get(s.url("/v2/nothing")).send().await.unwrap();
    assert_problem(r, 404, "route").await;
    let r = s.client.put(s.url("/v1/jobs")).send().await.unwrap();
    assert_problem(r, 405, "method").await;
    let (code, _) = s.get_json("/healthz").await;
    assert_eq!(code, 200);
    s.stop().await;
}

async fn listing_events_quality_surfaces_and_metrics(store: Store) {
    let s = Server::start(store, |_| {}).await;
    let mut ids = vec![];
    for _ in 0..5 {
        ids.push(s.submit(&corkscrew_job("11x6", 20, "iterations")).await);
    }
    // events of the last one: updates, then an end event with the finished job
    let r = s.get(&format!("/v1/jobs/{}/events", ids[4])).await;
    assert_eq!(r.headers()["content-type"], "text/event-stream");
    let text = tokio::time::timeout(Duration::from_secs(60), r.text())
        .await
        .unwrap()
        .unwrap();
    assert!(text.contains("event: end"), "{text}");
    assert!(text.contains("\"status\":\"succeeded\""), "{text}");
    for id in &ids {
        assert_eq!(s.finished(id).await["status"], "succeeded");
    }
    // newest first, two per page, no gaps
    let (code, page1) = s.get_json("/v1/jobs?limit=2").await;
    assert_eq!(code, 200);
    let mut seen: Vec<String> = page1["jobs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|j| j["id"].as_str().unwrap().to_string())
        .collect();
    let mut next = page1["links"]["next"].as_str().map(String::from);
    while let Some(link) = next {
        let (_, page) = s.get_json(&link).await;
        seen.extend(
            page["jobs"]
                .as_array()
                .unwrap()
                .iter()
                .map(|j| j["id"].as_str().unwrap().to_string()),
        );
        next = page["links"]["next"].as_str().map(String::from);
    }
    let mut want = ids.clone();
    want.reverse();
    assert_eq!(seen, want);
    let (_, filtered) = s.get_json("/v1/jobs?status=failed").await;
    assert!(filtered["jobs"].as_array().unwrap().is_empty());
    let r = s.get("/v1/jobs?status=sleeping").await;
    assert_problem(r, 422, "sleeping").await;

    // synchronous quality
    let mesh: Value = serde_json::from_slice(&beltrami::formats::json::encode(
        &beltrami::solver::generate::structured(
            &beltrami::solver::surface::Builtin::Corkscrew.domain(),
            21,
            21,
        )
        .unwrap(),
        &beltrami::solver::surface::Builtin::Corkscrew,
    ))
    .unwrap();
    let r = s
        .post_json(
            "/v1/quality",
            &json!({"mesh": mesh, "surface": {"kind": "builtin", "name": "corkscrew"}}),
        )
        .await;
    assert_eq!(r.status(), 200);
    let q: Value = r.json().await.unwrap();
    assert!(
        (q["mean_deviation_deg"].as_f64().unwrap() - 31.0).abs() < 0.05,
        "{q}"
    );

    let (code, cat) = s.get_json("/v1/surfaces").await;
    assert_eq!(code, 200);
    assert_eq!(cat["surfaces"].as_array().unwrap().len(), 8);

    let text = s.get("/metrics").await.text().await.unwrap();
    assert!(
        text.contains("beltrami_jobs{status=\"succeeded\"} 5"),
        "{text}"
    );
    assert!(
        text.contains("beltrami_http_request_duration_seconds"),
        "{text}"
    );
    // a request id is echoed, or made
    let r = s
        .client
        .get(s.url("/healthz"))
        .header("x-request-id", "abc-123")
        .send()
        .await
        .unwrap();
    assert_eq!(r.headers()["x-request-id"], "abc-123");
    let r = s.client.get(s.url("/healthz")).send().await.unwrap();
    assert!(r.headers().contains_key("x-request-id"));
    s.stop().await;
}

/// `GET /v1/jobs/{id}/preview.png`: PNG pictures of the adapted and the
/// initial mesh; problems for an unknown job, a bad query and an adapted
/// mesh that is not there yet.
async fn preview_png_of_a_job(store: Store) {
    let s = Server::start(store, |_| {}).await;
    let id = s.submit(&corkscrew_job("21x11", 20, "iterations")).await;
    let job = s.finished(&id).await;
    assert_eq!(job["status"], "succeeded");
    assert_eq!(
        job["links"]["preview"],
        format!("/v1/jobs/{id}/preview.png")
    );
    let get = |query: String| {
        let url = s.url(&format!("/v1/jobs/{id}/preview.png{query}"));
        let client = s.client.clone();
        async move { client.get(url).send().await.unwrap() }
    };
    for (query, size) in [
        (String::new(), (800, 600)),
        (
            "?view=parameter&color=curvature&size=300x200".into(),
            (300, 200),
        ),
        (
            "?mesh=initial&view=surface&color=quality&size=256x256".into(),
            (256, 256),
        ),
    ] {
        let r = get(query.clone()).await;
        assert_eq!(r.status(), 200, "{query}");
        assert_eq!(r.headers()["content-type"], "image/png");
        let png = r.bytes().await.unwrap();
        let pm = tiny_skia::Pixmap::decode_png(&png).expect("a PNG");
        assert_eq!((pm.width(), pm.height()), size, "{query}");
        let colours: std::collections::BTreeSet<_> = pm
            .pixels()
            .iter()
            .map(|p| (p.red() >> 3, p.green() >> 3, p.blue() >> 3))
            .collect();
        assert!(colours.len() > 20, "{query}: {} colours", colours.len());
    }
    for (query, field) in [
        ("?view=side", "view"),
        ("?color=rainbow", "color"),
        ("?size=5000x100", "size"),
        ("?size=big", "size"),
        ("?mesh=final", "mesh"),
        ("?zoom=2", "query"),
    ] {
        let body = assert_problem(get(query.into()).await, 422, "").await;
        assert_eq!(body["field"], field, "{query}");
        assert_eq!(body["type"], "urn:beltrami:problem:invalid-query");
    }
    let r = s.get("/v1/jobs/no-such-job/preview.png").await;
    assert_problem(r, 404, "no-such-job").await;

    // a job still queued or running has an initial mesh but no adapted one yet
    let slow = s.submit(&corkscrew_job("101x51", 5000, "iterations")).await;
    let url = |q: &str| s.url(&format!("/v1/jobs/{slow}/preview.png{q}"));
    let r = s.client.get(url("")).send().await.unwrap();
    let body = assert_problem(r, 409, &slow).await;
    assert_eq!(body["type"], "urn:beltrami:problem:not-finished");
    let r = s.client.get(url("?mesh=initial")).send().await.unwrap();
    assert_eq!(r.status(), 200);
    assert_eq!(r.headers()["content-type"], "image/png");
    let r = s.delete(&format!("/v1/jobs/{slow}")).await;
    assert_eq!(r.status(), 204);
    s.stop().await;
}

/// Two tenants' tokens in a tokens file: (file, acme's token, globex's token).
fn tokens_file() -> (tempfile::NamedTempFile, &'static str, &'static str) {
    use sha2::{Digest, Sha256};
    let (acme, globex) = ("acme-0f8e2d7c6b5a4938", "globex-1a2b3c4d5e6f7081");
    let hex = |t: &str| {
        Sha256::digest(t.as_bytes())
            .iter()
            .map(|b| format!("{b:02x}"))
            .collect::<String>()
    };
    let mut f = tempfile::NamedTempFile::new().unwrap();
    use std::io::Write;
    writeln!(
        f,
        "# tenant:sha256\nacme:{}\nglobex:{}",
        hex(acme),
        hex(globex)
    )
    .unwrap();
    (f, acme, globex)
}

async fn tenants_see_only_their_own_jobs(store: Store) {
    let (tokens, acme, globex) = tokens_file();
    let path = tokens.path().to_path_buf();
    let s = Server::start(store, move |c| c.tokens = Some(path)).await;
    let job = corkscrew_job("11x6", 5, "iterations");
    // acme's job
    let r = s
        .client
        .post(s.url("/v1/jobs"))
        .bearer_auth(acme)
        .json(&job)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 202);
    let id = r.json::<Value>().await.unwrap()["id"]
        .as_str()
        .unwrap()
        .to_string();

    // Without a token, or with a wrong one: 401 on every /v1 route, with the
    // bearer challenge; health stays open.
    let routes = [
        ("POST", "/v1/jobs".to_string()),
        ("GET", "/v1/jobs".to_string()),
        ("GET", format!("/v1/jobs/{id}")),
        ("DELETE", format!("/v1/jobs/{id}")),
        ("POST", format!("/v1/jobs/{id}/cancel")),
        ("GET", format!("/v1/jobs/{id}/result")),
        ("GET", format!("/v1/jobs/{id}/report")),
        ("GET", format!("/v1/jobs/{id}/events")),
        ("GET", format!("/v1/jobs/{id}/preview.png")),
        ("POST", "/v1/quality".to_string()),
        ("GET", "/v1/surfaces".to_string()),
        ("GET", "/metrics".to_string()),
    ];
    for (method, path) in &routes {
        for token in [None, Some("not-a-token")] {
            let mut req = s
                .client
                .request(method.parse().unwrap(), s.url(path))
                .json(&job);
            if let Some(t) = token {
                req = req.bearer_auth(t);
            }
            let r = req.send().await.unwrap();
            let challenge = r.headers()["www-authenticate"]
                .to_str()
                .unwrap()
                .to_string();
            assert!(
                challenge.starts_with("Bearer"),
                "{method} {path}: {challenge}"
            );
            let needle = if token.is_some() {
                "not valid"
            } else {
                "Bearer"
            };
            assert_problem(r, 401, needle).await;
        }
    }
    for path in ["/healthz", "/readyz"] {
        assert_eq!(s.get(path).await.status(), 200, "{path}");
    }

    // globex cannot see, cancel, delete or read acme's job: 404, as for a
    // job that does not exist
    for (method, path) in &routes[2..9] {
        let r = s
            .client
            .request(method.parse().unwrap(), s.url(path))
            .bearer_auth(globex)
            .send()
            .await
            .unwrap();
        assert_problem(r, 404, &id).await;
    }
    let list = |token: &'static str| {
        let req = s.client.get(s.url("/v1/jobs")).bearer_auth(token);
        async move { req.send().await.unwrap().json::<Value>().await.unwrap() }
    };
    assert_eq!(list(globex).await["jobs"], json!([]));
    // acme sees it, whole, after globex's attempts
    let mine = list(acme).await;
    assert_eq!(mine["jobs"].as_array().unwrap().len(), 1);
    assert_eq!(mine["jobs"][0]["id"], id.as_str());
    let get_as = |path: String, token: &'static str| {
        let req = s.client.get(s.url(&path)).bearer_auth(token);
        async move { req.send().await.unwrap() }
    };
    let done = loop {
        let r = get_as(format!("/v1/jobs/{id}"), acme).await;
        assert_eq!(r.status(), 200);
        let v: Value = r.json().await.unwrap();
        if v["status"] == "succeeded" {
            break v;
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    };
    assert_eq!(done["attempts"], 1);
    let r = get_as(format!("/v1/jobs/{id}/result"), acme).await;
    assert_eq!(r.status(), 200);
    // /metrics with any tenant's token
    assert_eq!(get_as("/metrics".into(), globex).await.status(), 200);
    s.stop().await;
}

async fn a_repeated_submission_with_an_idempotency_key_is_one_job(store: Store) {
    let s = Server::start(store, |c| c.workers = Some(0)).await;
    let post = |key: &str, body: &Value| {
        s.client
            .post(s.url("/v1/jobs"))
            .header("Idempotency-Key", key)
            .json(body)
            .send()
    };
    let job = corkscrew_job("11x6", 5, "iterations");
    let first = post("order-17", &job).await.unwrap();
    assert_eq!(first.status(), 202);
    assert!(!first.headers().contains_key("idempotent-replayed"));
    let first: Value = first.json().await.unwrap();
    // the same request again (a client retrying after a lost answer)
    let again = post("order-17", &job).await.unwrap();
    assert_eq!(again.status(), 202);
    assert_eq!(again.headers()["idempotent-replayed"], "true");
    let again: Value = again.json().await.unwrap();
    assert_eq!(again["id"], first["id"]);
    // the same key with a different body: 422, and nothing new
    let other = corkscrew_job("11x6", 6, "iterations");
    let r = post("order-17", &other).await.unwrap();
    let problem = assert_problem(r, 422, "different request").await;
    assert_eq!(problem["field"], "Idempotency-Key");
    // another key is another job; a key that is not one is refused
    assert_eq!(post("order-18", &job).await.unwrap().status(), 202);
    for bad in ["", &"k".repeat(256), "a key"] {
        let r = post(bad, &job).await.unwrap();
        assert_problem(r, 422, "Idempotency-Key").await;
    }
    let (_, list) = s.get_json("/v1/jobs").await;
    assert_eq!(list["jobs"].as_array().unwrap().len(), 2);
    s.stop().await;
}

async fn a_tenant_over_its_queue_limit_gets_429(store: Store) {
    let s = Server::start(store, |c| {
        c.workers = Some(0);
        c.max_queued_per_tenant = 2;
    })
    .await;
    let job = corkscrew_job("11x6", 5, "iterations");
    s.submit(&job).await;
    let second = s.submit(&job).await;
    let r = s.post_json("/v1/jobs", &job).await;
    assert_eq!(r.headers()["retry-after"], "5");
    assert_problem(r, 429, "limit").await;
    // a job that leaves the queue frees its place
    assert_eq!(s.delete(&format!("/v1/jobs/{second}")).await.status(), 204);
    s.submit(&job).await;
    s.stop().await;
}

async fn a_job_over_its_time_limit_fails_and_the_worker_moves_on(store: Store) {
    let s = Server::start(store, |c| c.limits.job_timeout = 1).await;
    let long = s
        .submit(&corkscrew_job("101x51", 10_000, "iterations"))
        .await;
    let next = s.submit(&corkscrew_job("11x6", 5, "iterations")).await;
    let started = Instant::now();
    let job = s.finished(&long).await;
    assert_eq!(job["status"], "failed", "{job}");
    assert_eq!(job["error"]["kind"], "timeout", "{job}");
    assert!(
        job["error"]["message"]
            .as_str()
            .unwrap()
            .contains("time limit of 1 s"),
        "{job}"
    );
    assert!(started.elapsed() < Duration::from_secs(30));
    assert_eq!(s.finished(&next).await["status"], "succeeded");
    s.stop().await;
}

on_both_stores!(
    tenants_see_only_their_own_jobs,
    a_repeated_submission_with_an_idempotency_key_is_one_job,
    a_tenant_over_its_queue_limit_gets_429,
    a_job_over_its_time_limit_fails_and_the_worker_moves_on,
    json_job_end_to_end_with_every_result_format,
    cancel_running_then_delete,
    full_queue_answers_503_with_retry_after,
    bad_inputs_get_problems_and_the_server_stays_healthy,
    listing_events_quality_surfaces_and_metrics,
    preview_png_of_a_job,
);

/// Reads what the server sends on `c` until it closes the connection, or
/// `within` has passed: (bytes, whether it closed).
async fn read_until_closed(c: &mut tokio::net::TcpStream, within: Duration) -> (String, bool) {
    use tokio::io::AsyncReadExt;
    let mut got = Vec::new();
    let mut buf = [0u8; 4096];
    let deadline = Instant::now() + within;
    loop {
        let left = deadline.saturating_duration_since(Instant::now());
        match tokio::time::timeout(left, c.read(&mut buf)).await {
            Ok(Ok(0)) | Ok(Err(_)) => return (String::from_utf8_lossy(&got).into(), true),
            Ok(Ok(n)) => got.extend_from_slice(&buf[..n]),
            Err(_) => return (String::from_utf8_lossy(&got).into(), false),
        }
    }
}

/// Bodies over the limit and clients too slow to send their request are cut
/// off, each with its problem, and the server goes on serving.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn oversized_and_slow_requests_are_cut_off() {
    use tokio::io::AsyncWriteExt;
    use tokio::net::TcpStream;
    const LIMIT: usize = 1 << 20;
    let s = Server::start(Store::Sqlite, |c| {
        c.limits.max_body_bytes = LIMIT;
        c.limits.body_timeout = 1;
        c.limits.header_timeout = 1;
    })
    .await;
    let addr = s.base.trim_start_matches("http://").to_string();

    // A declared 2 GiB body, on the JSON and the quality routes: 413 before
    // a byte of it is sent. (A raw connection: a client such as reqwest that
    // writes the body before it reads may see the connection closed under
    // it instead of the answer, which is a race of the client's, not a
    // verdict on the server.)
    for path in ["/v1/jobs", "/v1/quality"] {
        let mut c = TcpStream::connect(&addr).await.unwrap();
        c.write_all(
            format!(
                "POST {path} HTTP/1.1\r\nHost: t\r\nContent-Type: application/json\r\n\
                 Content-Length: 2147483648\r\n\r\n"
            )
            .as_bytes(),
        )
        .await
        .unwrap();
        let (answer, _) = read_until_closed(&mut c, Duration::from_secs(5)).await;
        assert!(answer.starts_with("HTTP/1.1 413"), "{path}: {answer}");
        assert!(
            answer.contains("application/problem+json"),
            "{path}: {answer}"
        );
        assert!(answer.contains("the limit is 1048576"), "{path}: {answer}");
        // the body stays unread, so the connection cannot carry another request
        assert!(
            answer.to_ascii_lowercase().contains("connection: close"),
            "{path}: {answer}"
        );
    }

    // A chunked body (no declared length) is cut off once it passes the
    // limit: the server stops reading long before the client is done.
    let c = TcpStream::connect(&addr).await.unwrap();
    let (mut rd, mut wr) = c.into_split();
    let writer = tokio::spawn(async move {
        wr.write_all(
            b"POST /v1/jobs HTTP/1.1\r\nHost: t\r\nContent-Type: application/json\r\n\
              Transfer-Encoding: chunked\r\n\r\n",
        )
        .await
        .unwrap();
        let chunk = vec![b' '; 64 * 1024];
        let mut sent = 0usize;
        while sent < 256 * LIMIT {
            let head = format!("{:x}\r\n", chunk.len());
            let ok = tokio::time::timeout(Duration::from_secs(5), async {
                wr.write_all(head.as_bytes()).await?;
                wr.write_all(&chunk).await?;
                wr.write_all(b"\r\n").await
            })
            .await;
            if !matches!(ok, Ok(Ok(()))) {
                break;
            }
            sent += chunk.len();
        }
        sent
    });
    let mut answer = Vec::new();
    let _ = tokio::time::timeout(Duration::from_secs(20), async {
        use tokio::io::AsyncReadExt;
        let mut buf = [0u8; 4096];
        while let Ok(n) = rd.read(&mut buf).await {
            if n == 0 {
                break;
            }
            answer.extend_from_slice(&buf[..n]);
        }
    })
    .await;
    let sent = writer.await.unwrap();
    let answer = String::from_utf8_lossy(&answer);
    assert!(
        sent < 64 * LIMIT,
        "the server read {sent} bytes of a body over its {LIMIT}-byte limit"
    );
    if !answer.is_empty() {
        assert!(answer.starts_with("HTTP/1.1 413"), "{answer}");
    }

    // A body that arrives too slowly: 408 after the body deadline.
    let mut c = TcpStream::connect(&addr).await.unwrap();
    c.write_all(
        b"POST /v1/jobs HTTP/1.1\r\nHost: t\r\nContent-Type: application/json\r\n\
          Content-Length: 100\r\n\r\n{\"mesh\":",
    )
    .await
    .unwrap();
    let t = Instant::now();
    let (answer, _) = read_until_closed(&mut c, Duration::from_secs(10)).await;
    assert!(answer.starts_with("HTTP/1.1 408"), "{answer}");
    assert!(answer.contains("within 1 s"), "{answer}");
    assert!(t.elapsed() >= Duration::from_millis(900));

    // Headers that never end: the connection is closed after the header
    // deadline.
    let mut c = TcpStream::connect(&addr).await.unwrap();
    c.write_all(b"GET /healthz HTTP/1.1\r\nHost: t\r\nX-Slow: ")
        .await
        .unwrap();
    let (_, closed) = read_until_closed(&mut c, Duration::from_secs(10)).await;
    assert!(
        closed,
        "a client that never finishes its headers keeps its connection"
    );

    // and the server is well
    assert_eq!(s.get("/healthz").await.status(), 200);
    let id = s.submit(&corkscrew_job("11x6", 5, "iterations")).await;
    assert_eq!(s.finished(&id).await["status"], "succeeded");
    s.stop().await;
}

/// With `--metrics-addr`, `/metrics` is served there, open even when the API
/// needs tokens, and the API's address has no `/metrics`.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn metrics_can_have_an_address_of_their_own() {
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let metrics: std::net::SocketAddr = format!("127.0.0.1:{port}").parse().unwrap();
    let (tokens, acme, _) = tokens_file();
    let path = tokens.path().to_path_buf();
    let s = Server::start(Store::Sqlite, move |c| {
        c.tokens = Some(path);
        c.metrics_addr = Some(metrics);
    })
    .await;
    let r = s
        .client
        .get(format!("http://{metrics}/metrics"))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 200);
    assert!(r.text().await.unwrap().contains("beltrami_jobs"));
    let r = s
        .client
        .get(s.url("/metrics"))
        .bearer_auth(acme)
        .send()
        .await
        .unwrap();
    assert_problem(r, 404, "no such route").await;
    // the metrics address has nothing else
    let r = s
        .client
        .get(format!("http://{metrics}/v1/jobs"))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 404);
    s.stop().await;
}
