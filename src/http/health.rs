//! `GET /healthz`, `GET /readyz` (always open) and `GET /metrics`.

use axum::Json;
use axum::Router;
use axum::extract::State;
use axum::http::{HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use serde_json::json;

use super::AppState;
use super::error::{ApiError, ApiResult};

/// `/healthz` and `/readyz`.
pub fn router() -> Router<AppState> {
    Router::new()
        .route("/healthz", get(healthz))
        .route("/readyz", get(readyz))
}

/// `/metrics`.
pub fn metrics_router() -> Router<AppState> {
    Router::new().route("/metrics", get(metrics))
}

/// The process answers.
async fn healthz() -> Json<serde_json::Value> {
    Json(json!({"status": "ok"}))
}

/// The store answers.
async fn readyz(State(state): State<AppState>) -> ApiResult<Json<serde_json::Value>> {
    state.store.ping().await.map_err(|e| {
        ApiError::new(StatusCode::SERVICE_UNAVAILABLE, "not-ready", "Not ready", e).retry_after(5)
    })?;
    Ok(Json(json!({"status": "ready"})))
}

/// Prometheus text exposition.
async fn metrics(State(state): State<AppState>) -> ApiResult<Response> {
    let counts = state.store.counts().await?;
    let text = state.metrics.render(&counts);
    let mut res = text.into_response();
    res.headers_mut().insert(
        header::CONTENT_TYPE,
        HeaderValue::from_static("application/openmetrics-text; version=1.0.0; charset=utf-8"),
    );
    Ok(res)
}
