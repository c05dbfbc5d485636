//! `POST /v1/quality` and `GET /v1/surfaces`.

use axum::body::Bytes;
use axum::extract::State;
use axum::extract::rejection::BytesRejection;
use axum::http::HeaderMap;
use axum::routing::{get, post};
use axum::{Json, Router};

use super::AppState;
use super::error::{ApiError, ApiResult};
use super::jobs::body_bytes;
use super::submit;
use crate::solver::quality::QualityReport;
use crate::solver::surface::{SurfaceInfo, catalog};

pub fn router() -> Router<AppState> {
    Router::new()
        .route("/v1/quality", post(quality))
        .route("/v1/surfaces", get(surfaces))
}

/// `POST /v1/quality`: the quality report of `{"mesh", "surface"}`, at once.
async fn quality(
    State(state): State<AppState>,
    headers: HeaderMap,
    body: Result<Bytes, BytesRejection>,
) -> ApiResult<Json<QualityReport>> {
    let ct = headers
        .get(axum::http::header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .unwrap_or("");
    if !ct
        .split(';')
        .next()
        .unwrap_or("")
        .trim()
        .eq_ignore_ascii_case("application/json")
    {
        return Err(ApiError::unsupported_media_type(format!(
            "Content-Type '{ct}' is not accepted: send application/json"
        )));
    }
    let body = body_bytes(body)?;
    let limits = state.config.limits.clone();
    let report = tokio::task::spawn_blocking(move || -> ApiResult<QualityReport> {
        let (surface, mut mesh) = submit::quality_request(&body, &limits)?;
        QualityReport::of(&mut mesh, surface.as_ref(), false)
            .map_err(|e| ApiError::invalid("invalid-mesh", "mesh", format!("mesh: {e}")))
    })
    .await
    .map_err(ApiError::internal)??;
    Ok(Json(report))
}

/// `GET /v1/surfaces`: the built-in catalog.
async fn surfaces() -> Json<serde_json::Value> {
    let list: Vec<SurfaceInfo> = catalog();
    Json(serde_json::json!({ "surfaces": list }))
}
