//! The HTTP service: API v1 over axum, one `router()` per resource module,
//! one error type ([`error::ApiError`], RFC 9457 problems), and
//! [`launch_with_tcp_listener`] so that tests and embedders hand in the
//! socket and the shutdown signal.

mod activity;
pub mod auth;
pub mod connections;
pub mod error;
pub mod health;
pub mod jobs;
pub mod metrics;
mod preview_slots;
pub mod quality;
pub mod submit;

use std::future::Future;
use std::sync::Arc;
use std::time::Duration;

use axum::Router;
use axum::extract::DefaultBodyLimit;
use axum::http::{HeaderName, Request};
use tokio::net::TcpListener;
use tokio::sync::Notify;
use tokio_util::sync::CancellationToken;
use tower_http::request_id::{
    MakeRequestUuid, PropagateRequestIdLayer, RequestId, SetRequestIdLayer,
};
use tower_http::trace::TraceLayer;
use tracing::info;

use crate::config::{Role, ServeConfig};
use crate::jobs::worker::{Running, WorkerContext, spawn_lease_reaper, spawn_workers};
use crate::jobs::{JobStore, StoreError};
use error::ApiError;
use metrics::Metrics;

/// Every route of [`router`] as (method, path template), in the form
/// `openapi.yaml` uses. The contract test checks this list against the
/// file and against the running router.
pub const ROUTES: &[(&str, &str)] = &[
    ("POST", "/v1/jobs"),
    ("GET", "/v1/jobs"),
    ("GET", "/v1/jobs/{id}"),
    ("DELETE", "/v1/jobs/{id}"),
    ("POST", "/v1/jobs/{id}/cancel"),
    ("GET", "/v1/jobs/{id}/result"),
    ("GET", "/v1/jobs/{id}/report"),
    ("GET", "/v1/jobs/{id}/events"),
    ("GET", "/v1/jobs/{id}/preview.png"),
    ("POST", "/v1/quality"),
    ("GET", "/v1/surfaces"),
    ("GET", "/healthz"),
    ("GET", "/readyz"),
    ("GET", "/metrics"),
];

/// What every handler can reach.
#[derive(Clone)]
pub struct AppState {
    pub store: Arc<dyn JobStore>,
    pub config: Arc<ServeConfig>,
    /// Wakes an idle worker when a job is queued.
    pub wake: Arc<Notify>,
    /// Cancelled when the server shuts down (ends event streams).
    pub shutdown: CancellationToken,
    pub running: Running,
    pub metrics: Arc<Metrics>,
    /// How `/v1` requests are authenticated.
    pub auth: auth::Auth,
    /// The previews rendering now.
    pub(crate) previews: Arc<preview_slots::PreviewSlots>,
}

/// The whole API. The `/v1` routes need a tenant ([`auth::require_tenant`]);
/// `/healthz` and `/readyz` are open; `/metrics` is open without tokens and
/// needs one with them, unless it is served on an address of its own
/// (`--metrics-addr`, [`metrics_app`]), when the API has none.
pub fn router(state: AppState) -> Router {
    let tenant = axum::middleware::from_fn_with_state(state.clone(), auth::require_tenant);
    let metrics_here = state.config.metrics_addr.is_none();
    let routes = match state.config.role {
        Role::Service => {
            let mut authenticated = Router::new().merge(jobs::router()).merge(quality::router());
            if metrics_here {
                authenticated = authenticated.merge(health::metrics_router());
            }
            Router::new()
                .merge(authenticated.route_layer(tenant))
                .merge(health::router())
        }
        // a worker process answers only its health and metrics
        Role::Worker if metrics_here => health::router().merge(health::metrics_router()),
        Role::Worker => health::router(),
    };
    layered(routes, state)
}

/// `/metrics` alone, open, for `--metrics-addr`.
pub fn metrics_app(state: AppState) -> Router {
    layered(health::metrics_router(), state)
}

/// The layers every route has: problem bodies for unknown routes and
/// methods, metrics, the body limit (a declared length over it is refused at
/// once, before a byte of the body is read), request ids and traces.
fn layered(routes: Router<AppState>, state: AppState) -> Router {
    let x_request_id = HeaderName::from_static("x-request-id");
    let body_limit = state.config.limits.max_body_bytes;
    routes
        .fallback(|| async { ApiError::not_found("no such route") })
        .method_not_allowed_fallback(|| async { ApiError::method_not_allowed() })
        .layer(axum::middleware::from_fn_with_state(state.clone(), metrics::track))
        .layer(DefaultBodyLimit::max(body_limit))
        .layer(axum::middleware::from_fn(move |req, next| {
            refuse_declared_oversize(body_limit, req, next)
        }))
        .layer(PropagateRequestIdLayer::new(x_request_id.clone()))
        .layer(TraceLayer::new_for_http().make_span_with(|req: &Request<_>| {
            let id = req
                .extensions()
                .get::<RequestId>()
                .and_then(|id| id.header_value().to_str().ok())
                .unwrap_or("-")
                .to_string();
            tracing::info_span!("request", method = %req.method(), uri = %req.uri(), request_id = %id)
        }))
        .layer(SetRequestIdLayer::new(x_request_id, MakeRequestUuid))
        .with_state(state)
}

/// A request whose `Content-Length` is over `limit` gets its 413 before any
/// of the body is read (the connection then closes, unread). A body without
/// a declared length is cut off at the limit as it streams in
/// ([`DefaultBodyLimit`]).
async fn refuse_declared_oversize(
    limit: usize,
    req: axum::extract::Request,
    next: axum::middleware::Next,
) -> axum::response::Response {
    use axum::response::IntoResponse;
    let declared = req
        .headers()
        .get(axum::http::header::CONTENT_LENGTH)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.trim().parse::<u64>().ok());
    match declared {
        Some(n) if n > limit as u64 => ApiError::too_large(format!(
            "the request body is {n} bytes, the limit is {limit}"
        ))
        .into_response(),
        _ => next.run(req).await,
    }
}

/// Why the service could not run.
#[derive(Debug, thiserror::Error)]
pub enum ServeError {
    #[error("{0}")]
    Store(#[from] StoreError),
    #[error("cannot create the data folder '{path}': {source}")]
    DataFolder {
        path: String,
        source: std::io::Error,
    },
    #[error("{0}")]
    Tokens(#[from] auth::TokensError),
    #[error("cannot listen for metrics on {addr}: {source}")]
    MetricsAddr {
        addr: std::net::SocketAddr,
        source: std::io::Error,
    },
    #[error("server: {0}")]
    Io(#[from] std::io::Error),
}

/// Opens the store, hands crashed jobs back to the queue, starts the
/// workers and serves on `listener` until `shutdown` completes; then stops
/// accepting, stops the running solves and hands their jobs back to the
/// queue, and returns.
pub async fn launch_with_tcp_listener(
    config: ServeConfig,
    listener: TcpListener,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> Result<(), ServeError> {
    let auth = match &config.tokens {
        Some(path) => auth::Auth::Tokens(Arc::new(auth::Tokens::load(path)?)),
        None => auth::Auth::Open,
    };
    if config.store.is_none() {
        std::fs::create_dir_all(&config.data).map_err(|source| ServeError::DataFolder {
            path: config.data.display().to_string(),
            source,
        })?;
    }
    let store = crate::jobs::open(&config.store_url()).await?;
    let requeued = store.requeue_running().await?;
    if requeued > 0 {
        info!(
            requeued,
            "jobs that were running when the service stopped are queued again"
        );
    }
    let token = CancellationToken::new();
    let metrics = Arc::new(Metrics::default());
    let state = AppState {
        store: store.clone(),
        config: Arc::new(config),
        wake: Arc::new(Notify::new()),
        shutdown: token.clone(),
        running: Running::default(),
        metrics: metrics.clone(),
        auth,
        previews: Arc::new(preview_slots::PreviewSlots::new(ServeConfig::cores())),
    };
    let ctx = WorkerContext {
        store,
        wake: state.wake.clone(),
        shutdown: token.clone(),
        running: state.running.clone(),
        threads_per_solve: state.config.threads_per_solve(),
        observer: metrics,
        lease: state.config.lease(),
        job_timeout: Duration::from_secs(state.config.limits.job_timeout),
    };
    spawn_lease_reaper(&ctx, state.config.max_attempts);
    {
        // wake idle workers at once when another process enqueues a job
        let (store, wake, stop) = (ctx.store.clone(), ctx.wake.clone(), token.clone());
        tokio::spawn(async move { store.watch_queue(wake, stop).await });
    }
    let workers = spawn_workers(&ctx, state.config.worker_count());
    info!(
        addr = %listener.local_addr()?,
        workers = workers.len(),
        threads_per_solve = ctx.threads_per_solve,
        store = %crate::jobs::redacted_url(&state.config.store_url()),
        role = ?state.config.role,
        "beltrami is serving"
    );
    let connection_limits = state.config.connection_limits();
    let metrics_server = match state.config.metrics_addr {
        Some(addr) => {
            let l = TcpListener::bind(addr)
                .await
                .map_err(|source| ServeError::MetricsAddr { addr, source })?;
            info!(addr = %l.local_addr()?, "metrics are served on their own address");
            let app = metrics_app(state.clone());
            Some(tokio::spawn(connections::serve(
                l,
                app,
                connection_limits,
                token.clone(),
            )))
        }
        None => None,
    };
    let app = router(state);
    let stop = token.clone();
    tokio::spawn(async move {
        shutdown.await;
        stop.cancel();
    });
    connections::serve(listener, app, connection_limits, token.clone()).await?;
    if let Some(m) = metrics_server {
        let _ = m.await;
    }
    for w in workers {
        let _ = w.await;
    }
    info!("beltrami stopped");
    Ok(())
}
