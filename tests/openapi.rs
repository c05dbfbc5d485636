//! `openapi.yaml` is the contract: every route of the router is in it, and it
//! has no route the router lacks.

use std::collections::BTreeSet;

use beltrami::config::ServeConfig;
use beltrami::http::{ROUTES, launch_with_tcp_listener};

/// (METHOD, path) pairs of the `paths:` section of openapi.yaml.
fn documented() -> BTreeSet<(String, String)> {
    let text =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/openapi.yaml")).unwrap();
    let mut out = BTreeSet::new();
    let mut in_paths = false;
    let mut path: Option<String> = None;
    for line in text.lines() {
        if !line.starts_with(' ') && !line.is_empty() {
            in_paths = line.trim_end() == "paths:";
            path = None;
            continue;
        }
        if !in_paths {
            continue;
        }
        if let Some(p) = line.strip_prefix("  ").and_then(|l| l.strip_suffix(':'))
            && p.starts_with('/')
        {
            path = Some(p.to_string());
            continue;
        }
        if let (Some(p), Some(m)) = (
            &path,
            line.strip_prefix("    ").and_then(|l| l.strip_suffix(':')),
        ) && ["get", "post", "put", "patch", "delete", "head", "options"].contains(&m)
        {
            out.insert((m.to_uppercase(), p.clone()));
        }
    }
    out
}

#[test]
fn openapi_lists_exactly_the_routes() {
    let routes: BTreeSet<(String, String)> = ROUTES
        .iter()
        .map(|(m, p)| (m.to_string(), p.to_string()))
        .collect();
    let doc = documented();
    let missing: Vec<_> = routes.difference(&doc).collect();
    let extra: Vec<_> = doc.difference(&routes).collect();
    assert!(
        missing.is_empty(),
        "routes not in openapi.yaml: {missing:?}"
    );
    assert!(
        extra.is_empty(),
        "openapi.yaml routes the server lacks: {extra:?}"
    );
}

/// Every listed route reaches a handler (not the router's 404 or 405 fallbacks),
/// and a method the list lacks gets the fallback.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_router_answers_exactly_the_listed_routes() {
    let dir = tempfile::tempdir().unwrap();
    let mut config = ServeConfig::with_data(dir.path().join("data"));
    config.workers = Some(1);
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let base = format!("http://{}", listener.local_addr().unwrap());
    let (tx, rx) = tokio::sync::oneshot::channel::<()>();
    let server = tokio::spawn(launch_with_tcp_listener(config, listener, async {
        let _ = rx.await;
    }));
    let client = reqwest::Client::new();
    let fallback = |status: u16, body: &str| {
        (status == 404 && body.contains("no such route")) || status == 405
    };
    for _ in 0..200 {
        if client.get(format!("{base}/healthz")).send().await.is_ok() {
            break;
        }
        tokio::time::sleep(std::time::Duration::from_millis(50)).await;
    }
    for (method, path) in ROUTES {
        let url = format!("{base}{}", path.replace("{id}", "no-such-job"));
        let req = client.request(method.parse().unwrap(), &url);
        let req = if path.ends_with("/events") {
            req.timeout(std::time::Duration::from_secs(5))
        } else {
            req
        };
        let r = req.send().await.unwrap();
        let status = r.status().as_u16();
        let body = r.text().await.unwrap_or_default();
        assert!(
            !fallback(status, &body),
            "{method} {path} is not routed: {status} {body}"
        );
    }
    for (method, path) in [
        ("PUT", "/v1/jobs"),
        ("PATCH", "/v1/jobs/x"),
        ("POST", "/healthz"),
    ] {
        let r = client
            .request(method.parse().unwrap(), format!("{base}{path}"))
            .send()
            .await
            .unwrap();
        assert_eq!(r.status(), 405, "{method} {path}");
    }
    let _ = tx.send(());
    server.await.unwrap().unwrap();
}
