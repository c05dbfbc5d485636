//! Service metrics (prometheus-client): jobs by status, queue depth, job
//! durations, and HTTP request durations by route.

use std::sync::Mutex;
use std::time::Instant;

use axum::extract::{MatchedPath, Request, State};
use axum::middleware::Next;
use axum::response::Response;
use prometheus_client::encoding::EncodeLabelSet;
use prometheus_client::encoding::text::encode;
use prometheus_client::metrics::counter::Counter;
use prometheus_client::metrics::family::Family;
use prometheus_client::metrics::gauge::Gauge;
use prometheus_client::metrics::histogram::{Histogram, exponential_buckets};
use prometheus_client::registry::Registry;

use super::AppState;
use crate::jobs::JobStatus;
use crate::jobs::worker::JobObserver;

#[derive(Clone, Debug, Hash, PartialEq, Eq, EncodeLabelSet)]
struct RouteLabels {
    method: String,
    route: String,
    status: u16,
}

#[derive(Clone, Debug, Hash, PartialEq, Eq, EncodeLabelSet)]
struct StatusLabels {
    status: String,
}

/// The registry and its metrics.
pub struct Metrics {
    registry: Mutex<Registry>,
    jobs: Family<StatusLabels, Gauge>,
    queue_depth: Gauge,
    job_seconds: Family<StatusLabels, Histogram>,
    http_seconds: Family<RouteLabels, Histogram>,
    http_requests: Family<RouteLabels, Counter>,
}

impl Default for Metrics {
    fn default() -> Self {
        let mut registry = Registry::with_prefix("beltrami");
        let jobs = Family::<StatusLabels, Gauge>::default();
        let queue_depth = Gauge::default();
        let job_seconds = Family::<StatusLabels, Histogram>::new_with_constructor(|| {
            Histogram::new(exponential_buckets(0.01, 2.0, 18))
        });
        let http_seconds = Family::<RouteLabels, Histogram>::new_with_constructor(|| {
            Histogram::new(exponential_buckets(0.0005, 2.0, 16))
        });
        let http_requests = Family::<RouteLabels, Counter>::default();
        registry.register("jobs", "Jobs in the store by status", jobs.clone());
        registry.register(
            "queue_depth",
            "Jobs waiting in the queue",
            queue_depth.clone(),
        );
        registry.register(
            "job_duration_seconds",
            "Time a worker spent on a job, by outcome",
            job_seconds.clone(),
        );
        registry.register(
            "http_request_duration_seconds",
            "HTTP request durations by route",
            http_seconds.clone(),
        );
        registry.register(
            "http_requests",
            "HTTP requests by route and status",
            http_requests.clone(),
        );
        Metrics {
            registry: Mutex::new(registry),
            jobs,
            queue_depth,
            job_seconds,
            http_seconds,
            http_requests,
        }
    }
}

impl Metrics {
    /// The exposition text, with job counts read from the store just now.
    pub fn render(&self, counts: &[(JobStatus, u64)]) -> String {
        for (status, n) in counts {
            self.jobs
                .get_or_create(&StatusLabels {
                    status: status.as_str().into(),
                })
                .set(*n as i64);
            if *status == JobStatus::Queued {
                self.queue_depth.set(*n as i64);
            }
        }
        let mut out = String::new();
        encode(&mut out, &self.registry.lock().expect("lock")).expect("writing to a String");
        out
    }

    fn observe_http(&self, method: &str, route: &str, status: u16, seconds: f64) {
        let labels = RouteLabels {
            method: method.into(),
            route: route.into(),
            status,
        };
        self.http_seconds.get_or_create(&labels).observe(seconds);
        self.http_requests.get_or_create(&labels).inc();
    }
}

impl JobObserver for Metrics {
    fn finished(&self, status: &'static str, seconds: f64) {
        self.job_seconds
            .get_or_create(&StatusLabels {
                status: status.into(),
            })
            .observe(seconds);
    }
}

/// Middleware: times every request under its route template.
pub async fn track(State(state): State<AppState>, req: Request, next: Next) -> Response {
    let route = req
        .extensions()
        .get::<MatchedPath>()
        .map(|p| p.as_str().to_string())
        .unwrap_or_else(|| "unmatched".into());
    let method = req.method().to_string();
    let start = Instant::now();
    let res = next.run(req).await;
    state.metrics.observe_http(
        &method,
        &route,
        res.status().as_u16(),
        start.elapsed().as_secs_f64(),
    );
    res
}
