//! `POST /v1/quality` and `GET /v1/surfaces`.

use axum::body::Bytes;
use axum::extract::{FromRequest, Request, State};
use axum::routing::{get, post};
use axum::{Json, Router};

use super::AppState;
use super::error::{ApiError, ApiResult};
use super::jobs::{body_bytes, within_body_deadline};
use super::submit;
use crate::solver::quality::QualityReport;
use crate::solver::surface::{SurfaceInfo, catalog};

pub fn router() -> Router<AppState> {
    Router::new()
        .route("/v1/quality", post(quality))
        .route("/v1/surfaces", get(surfaces))
}

/// `POST /v1/quality`: the quality report of `{"mesh", "surface"}`, at once.
async fn quality(State(state): State<AppState>, req: Request) -> ApiResult<Json<QualityReport>> {
    let ct = req
        .headers()
        .get(axum::http::header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .unwrap_or("")
        .to_string();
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
    let body = within_body_deadline(&state, async {
        body_bytes(Bytes::from_request(req, &state).await)
    })
    .await?;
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
