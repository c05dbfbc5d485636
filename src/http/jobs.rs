//! `/v1/jobs`: submit, list, inspect, cancel and delete jobs; results,
//! reports, progress events and PNG previews.

use std::convert::Infallible;
use std::future::Future;
use std::time::Duration;

use axum::Json;
use axum::Router;
use axum::body::Bytes;
use axum::extract::rejection::BytesRejection;
use axum::extract::{FromRequest, FromRequestParts, Multipart, Path, Query, Request, State};
use axum::http::{HeaderMap, HeaderName, HeaderValue, StatusCode, header};
use axum::response::sse::{Event, KeepAlive, Sse};
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use futures_util::stream::{self, Stream};
use serde::{Deserialize, Serialize};
use serde_json::json;

use super::AppState;
use super::auth::Tenant;
use super::error::{ApiError, ApiResult};
use super::submit;
use crate::formats::{gltf, json as json_mesh};
use crate::jobs::{CancelOutcome, Idempotency, JobRecord, JobSpec, JobStatus, ListQuery, NewJob};
use crate::solver::quality;

pub fn router() -> Router<AppState> {
    Router::new()
        .route("/v1/jobs", get(list).post(submit))
        .route("/v1/jobs/{id}", get(status).delete(delete))
        .route("/v1/jobs/{id}/cancel", axum::routing::post(cancel))
        .route("/v1/jobs/{id}/result", get(result))
        .route("/v1/jobs/{id}/report", get(report))
        .route("/v1/jobs/{id}/events", get(events))
        .route("/v1/jobs/{id}/preview.png", get(preview))
}

/// RFC 3339 time of a millisecond timestamp.
fn time(ms: i64) -> String {
    let t = std::time::UNIX_EPOCH + Duration::from_millis(ms.max(0) as u64);
    humantime::format_rfc3339_millis(t).to_string()
}

/// A job as the API shows it.
#[derive(Serialize)]
pub struct JobView {
    pub id: String,
    pub status: JobStatus,
    pub created_at: String,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub started_at: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub finished_at: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub progress: Option<crate::solver::IterationInfo>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub error: Option<crate::jobs::JobError>,
    pub attempts: u32,
    pub cancel_requested: bool,
    pub surface: serde_json::Value,
    pub params: serde_json::Value,
    pub mesh: serde_json::Value,
    pub links: serde_json::Value,
}

impl JobView {
    pub fn of(job: &JobRecord) -> JobView {
        let base = format!("/v1/jobs/{}", job.id);
        let part = |k: &str| job.spec.get(k).cloned().unwrap_or(serde_json::Value::Null);
        JobView {
            id: job.id.clone(),
            status: job.status,
            created_at: time(job.created_at_ms),
            started_at: job.started_at_ms.map(time),
            finished_at: job.finished_at_ms.map(time),
            progress: job.progress,
            error: job.error.clone(),
            attempts: job.attempts,
            cancel_requested: job.cancel_requested,
            surface: part("surface"),
            params: part("params"),
            mesh: part("mesh"),
            links: json!({
                "self": base,
                "result": format!("{base}/result"),
                "report": format!("{base}/report"),
                "events": format!("{base}/events"),
                "cancel": format!("{base}/cancel"),
                "preview": format!("{base}/preview.png"),
            }),
        }
    }
}

/// The `{id}` of a job route; a malformed one is a 400 problem, and one
/// that is not a UUID (no job has such an id) a 404, before any store sees
/// it (PostgreSQL refuses a string with a NUL byte, for one).
pub struct JobId(pub String);

impl<S: Send + Sync> FromRequestParts<S> for JobId {
    type Rejection = ApiError;

    async fn from_request_parts(
        parts: &mut axum::http::request::Parts,
        state: &S,
    ) -> Result<Self, Self::Rejection> {
        Path::<String>::from_request_parts(parts, state)
            .await
            .map_err(|e| ApiError::bad_request("invalid-path", e.body_text()))
            .and_then(|Path(id)| match uuid::Uuid::try_parse(&id) {
                Ok(_) => Ok(JobId(id)),
                Err(_) => Err(ApiError::job_not_found(&id)),
            })
    }
}

fn content_type(headers: &HeaderMap) -> String {
    headers
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .unwrap_or("")
        .split(';')
        .next()
        .unwrap_or("")
        .trim()
        .to_ascii_lowercase()
}

/// The body as bytes, with an over-limit body as a 413 problem.
pub fn body_bytes(body: Result<Bytes, BytesRejection>) -> ApiResult<Bytes> {
    body.map_err(|e| {
        if e.status() == StatusCode::PAYLOAD_TOO_LARGE {
            ApiError::too_large(format!("the request body is over the limit: {e}"))
        } else {
            ApiError::bad_request("invalid-body", e.body_text())
        }
    })
}

/// Runs `read` (which reads a request's body) within the body deadline
/// (`--body-timeout`): a client that sends its body too slowly gets a 408.
pub async fn within_body_deadline<T>(
    state: &AppState,
    read: impl Future<Output = ApiResult<T>>,
) -> ApiResult<T> {
    let limit = Duration::from_secs(state.config.limits.body_timeout);
    tokio::time::timeout(limit, read).await.map_err(|_| {
        ApiError::request_timeout(format!(
            "the request body did not arrive within {} s",
            limit.as_secs()
        ))
    })?
}

/// The `Idempotency-Key` header: 1 to [`MAX_IDEMPOTENCY_KEY`] visible ASCII
/// characters, or none.
fn idempotency_key(headers: &HeaderMap) -> ApiResult<Option<String>> {
    let Some(v) = headers.get("idempotency-key") else {
        return Ok(None);
    };
    let bad = || {
        ApiError::invalid(
            "invalid-idempotency-key",
            "Idempotency-Key",
            format!("Idempotency-Key must be 1 to {MAX_IDEMPOTENCY_KEY} visible ASCII characters"),
        )
    };
    let key = v.to_str().map_err(|_| bad())?.trim();
    if key.is_empty()
        || key.len() > MAX_IDEMPOTENCY_KEY
        || !key.bytes().all(|b| b.is_ascii_graphic())
    {
        return Err(bad());
    }
    Ok(Some(key.to_string()))
}

/// Longest `Idempotency-Key`.
pub const MAX_IDEMPOTENCY_KEY: usize = 255;

/// The digest of what a submission asks for: its spec and its input mesh as
/// stored, whatever the transport (JSON or multipart, field order, spacing).
fn request_hash(spec: &serde_json::Value, input: &[u8]) -> String {
    use sha2::{Digest, Sha256};
    let mut h = Sha256::new();
    h.update(serde_json::to_vec(spec).expect("serialisable"));
    h.update([0u8]);
    h.update(input);
    super::auth::hex(&h.finalize())
}

/// `POST /v1/jobs`. With an `Idempotency-Key`, a repeated submission (same
/// tenant, key and request) answers with the job the first one created,
/// marked `Idempotent-Replayed: true`; the same key with another request is
/// a 422.
async fn submit(
    State(state): State<AppState>,
    tenant: Tenant,
    req: Request,
) -> ApiResult<Response> {
    let ct = content_type(req.headers());
    let key = idempotency_key(req.headers())?;
    let limits = state.config.limits.clone();
    let sub = match ct.as_str() {
        "application/json" => {
            let body = within_body_deadline(&state, async {
                body_bytes(Bytes::from_request(req, &state).await)
            })
            .await?;
            tokio::task::spawn_blocking(move || submit::from_json(&body, &limits))
                .await
                .map_err(ApiError::internal)??
        }
        "multipart/form-data" => {
            let mp = Multipart::from_request(req, &state)
                .await
                .map_err(|e| ApiError::bad_request("invalid-multipart", e.body_text()))?;
            within_body_deadline(&state, submit::from_multipart(mp, &limits)).await?
        }
        "" => {
            return Err(ApiError::unsupported_media_type(
                "no Content-Type: send application/json or multipart/form-data",
            ));
        }
        other => {
            return Err(ApiError::unsupported_media_type(format!(
                "Content-Type '{other}' is not accepted: send application/json or multipart/form-data"
            )));
        }
    };
    let spec = serde_json::to_value(&sub.spec).expect("serialisable");
    let (spec, input, idempotency) = tokio::task::spawn_blocking(move || {
        let input = json_mesh::encode(&sub.mesh, sub.surface.as_ref());
        let idempotency = key.map(|key| Idempotency {
            request_hash: request_hash(&spec, &input),
            key,
        });
        (spec, input, idempotency)
    })
    .await
    .map_err(ApiError::internal)?;
    let enqueued = state
        .store
        .enqueue(
            NewJob {
                tenant: tenant.0,
                spec,
                input,
                idempotency,
            },
            state.config.queue_limits(),
        )
        .await?;
    let job = enqueued.job;
    if enqueued.replayed {
        tracing::info!(id = %job.id, "repeated submission answered with its job");
    } else {
        state.wake.notify_one();
        tracing::info!(id = %job.id, "job queued");
    }
    let view = JobView::of(&job);
    let location = HeaderValue::from_str(&format!("/v1/jobs/{}", job.id)).expect("ascii id");
    let mut res = (
        StatusCode::ACCEPTED,
        Json(json!({"id": view.id, "status": view.status, "links": view.links})),
    )
        .into_response();
    res.headers_mut().insert(header::LOCATION, location);
    if enqueued.replayed {
        res.headers_mut().insert(
            HeaderName::from_static("idempotent-replayed"),
            HeaderValue::from_static("true"),
        );
    }
    Ok(res)
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ListParams {
    status: Option<String>,
    limit: Option<usize>,
    cursor: Option<String>,
}

/// Most jobs on one page.
pub const MAX_PAGE: usize = 500;

/// `GET /v1/jobs`.
async fn list(
    State(state): State<AppState>,
    tenant: Tenant,
    query: Result<Query<ListParams>, axum::extract::rejection::QueryRejection>,
) -> ApiResult<Json<serde_json::Value>> {
    let Query(q) = query.map_err(|e| ApiError::invalid("invalid-query", "query", e.body_text()))?;
    let status = match q.status.as_deref() {
        None => None,
        Some(s) => Some(JobStatus::parse(s).ok_or_else(|| {
            ApiError::invalid(
                "invalid-query",
                "status",
                format!("unknown status '{s}' (queued, running, succeeded, failed, cancelled)"),
            )
        })?),
    };
    let limit = q.limit.unwrap_or(50);
    if limit == 0 || limit > MAX_PAGE {
        return Err(ApiError::invalid(
            "invalid-query",
            "limit",
            format!("limit must be between 1 and {MAX_PAGE}"),
        ));
    }
    let page = state
        .store
        .list(&ListQuery {
            tenant: Some(tenant.0),
            status,
            limit,
            after: q.cursor,
        })
        .await?;
    let next = page.next.as_ref().map(|c| {
        let mut link = format!("/v1/jobs?limit={limit}&cursor={c}");
        if let Some(s) = status {
            link.push_str(&format!("&status={s}"));
        }
        link
    });
    Ok(Json(json!({
        "jobs": page.jobs.iter().map(JobView::of).collect::<Vec<_>>(),
        "next_cursor": page.next,
        "links": {"next": next},
    })))
}

/// The job `id` of `tenant`: another tenant's job is not found, as if it
/// did not exist (its existence is not revealed either).
async fn find(state: &AppState, tenant: &Tenant, id: &str) -> ApiResult<JobRecord> {
    state
        .store
        .get(id)
        .await?
        .filter(|job| job.tenant == tenant.0)
        .ok_or_else(|| ApiError::job_not_found(id))
}

/// `GET /v1/jobs/{id}`.
async fn status(
    State(state): State<AppState>,
    tenant: Tenant,
    JobId(id): JobId,
) -> ApiResult<Json<JobView>> {
    Ok(Json(JobView::of(&find(&state, &tenant, &id).await?)))
}

/// `DELETE /v1/jobs/{id}`: the job is gone, with its input, result and
/// report. A queued job never runs; a running job is cancelled (its solve
/// stops within one iteration and writes nothing).
async fn delete(
    State(state): State<AppState>,
    tenant: Tenant,
    JobId(id): JobId,
) -> ApiResult<StatusCode> {
    find(&state, &tenant, &id).await?;
    if state.store.delete(&id).await? {
        state.running.cancel(&id);
        Ok(StatusCode::NO_CONTENT)
    } else {
        Err(ApiError::job_not_found(&id))
    }
}

/// `POST /v1/jobs/{id}/cancel`: cancels a queued job at once (200) or asks a
/// running one to stop (202, it ends `cancelled`); the job stays, with its
/// status. A finished job cannot be cancelled (409).
async fn cancel(
    State(state): State<AppState>,
    tenant: Tenant,
    JobId(id): JobId,
) -> ApiResult<Response> {
    find(&state, &tenant, &id).await?;
    match state.store.cancel(&id).await? {
        CancelOutcome::NotFound => Err(ApiError::job_not_found(&id)),
        CancelOutcome::Cancelled(job) => {
            Ok((StatusCode::OK, Json(JobView::of(&job))).into_response())
        }
        CancelOutcome::Requested(job) => {
            state.running.cancel(&id);
            Ok((StatusCode::ACCEPTED, Json(JobView::of(&job))).into_response())
        }
        CancelOutcome::Finished(job) => Err(ApiError::conflict(
            "already-finished",
            format!(
                "job {} has already {}; it cannot be cancelled",
                job.id, job.status
            ),
        )),
    }
}

fn not_finished(job: &JobRecord) -> ApiError {
    match job.status {
        JobStatus::Queued | JobStatus::Running => ApiError::conflict(
            "not-finished",
            format!(
                "job {} is {}; its result is there once it has succeeded",
                job.id, job.status
            ),
        ),
        _ => ApiError::conflict(
            "no-result",
            format!("job {} {}; it has no result", job.id, job.status),
        ),
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ResultParams {
    format: Option<String>,
}

/// The result formats, by media type and `?format=` name.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum ResultFormat {
    Json,
    Glb,
    Gltf,
}

impl ResultFormat {
    fn media_type(self) -> &'static str {
        match self {
            ResultFormat::Json => "application/json",
            ResultFormat::Glb => "model/gltf-binary",
            ResultFormat::Gltf => "model/gltf+json",
        }
    }

    fn from_name(s: &str) -> Option<Self> {
        match s {
            "json" => Some(ResultFormat::Json),
            "glb" => Some(ResultFormat::Glb),
            "gltf" => Some(ResultFormat::Gltf),
            _ => None,
        }
    }

    /// The first acceptable type of an `Accept` header (no header or `*/*`: JSON).
    fn negotiate(accept: Option<&str>) -> Option<Self> {
        let Some(accept) = accept else {
            return Some(ResultFormat::Json);
        };
        let mut best: Option<(f32, Self)> = None;
        for item in accept.split(',') {
            let mut parts = item.split(';');
            let ty = parts.next().unwrap_or("").trim().to_ascii_lowercase();
            let q = parts
                .filter_map(|p| {
                    p.trim()
                        .strip_prefix("q=")
                        .and_then(|v| v.parse::<f32>().ok())
                })
                .next()
                .unwrap_or(1.0);
            let f = match ty.as_str() {
                "application/json" | "*/*" | "application/*" => ResultFormat::Json,
                "model/gltf-binary" => ResultFormat::Glb,
                "model/gltf+json" | "model/*" => ResultFormat::Gltf,
                _ => continue,
            };
            if q > 0.0 && best.is_none_or(|(bq, _)| q > bq) {
                best = Some((q, f));
            }
        }
        best.map(|(_, f)| f)
    }
}

/// `GET /v1/jobs/{id}/result`.
async fn result(
    State(state): State<AppState>,
    tenant: Tenant,
    JobId(id): JobId,
    query: Result<Query<ResultParams>, axum::extract::rejection::QueryRejection>,
    headers: HeaderMap,
) -> ApiResult<Response> {
    let Query(q) = query.map_err(|e| ApiError::invalid("invalid-query", "query", e.body_text()))?;
    let format = match q.format.as_deref() {
        Some(name) => ResultFormat::from_name(name).ok_or_else(|| {
            ApiError::invalid("invalid-query", "format", format!("unknown format '{name}' (json, glb, gltf)"))
        })?,
        None => ResultFormat::negotiate(headers.get(header::ACCEPT).and_then(|v| v.to_str().ok()))
            .ok_or_else(|| {
                ApiError::not_acceptable("the result is available as application/json, model/gltf-binary or model/gltf+json")
            })?,
    };
    let job = find(&state, &tenant, &id).await?;
    if job.status != JobStatus::Succeeded {
        return Err(not_finished(&job));
    }
    let bytes = state
        .store
        .result(&id)
        .await?
        .ok_or_else(|| not_finished(&job))?;
    let body = match format {
        ResultFormat::Json => bytes,
        ResultFormat::Glb | ResultFormat::Gltf => {
            let spec: JobSpec =
                serde_json::from_value(job.spec.clone()).map_err(ApiError::internal)?;
            tokio::task::spawn_blocking(move || -> ApiResult<Vec<u8>> {
                let surface = spec.surface.build().map_err(ApiError::internal)?;
                let mut mesh = json_mesh::decode(&bytes).map_err(ApiError::internal)?;
                let q = quality::QualityReport::of(&mut mesh, surface.as_ref(), true)
                    .map_err(ApiError::internal)?;
                let per_cell = q.per_cell.unwrap_or_default();
                Ok(match format {
                    // the request limits (by default) keep a mesh far within
                    // what a .glb holds: one it cannot hold is a stored job
                    // that cannot be converted
                    ResultFormat::Glb => gltf::encode_glb(&mesh, surface.as_ref(), Some(&per_cell))
                        .map_err(ApiError::internal)?,
                    _ => gltf::encode_gltf(&mesh, surface.as_ref(), Some(&per_cell)),
                })
            })
            .await
            .map_err(ApiError::internal)??
        }
    };
    let mut res = body.into_response();
    res.headers_mut().insert(
        header::CONTENT_TYPE,
        HeaderValue::from_static(format.media_type()),
    );
    res.headers_mut()
        .insert(header::VARY, HeaderValue::from_static("accept"));
    Ok(res)
}

/// `GET /v1/jobs/{id}/report`.
async fn report(
    State(state): State<AppState>,
    tenant: Tenant,
    JobId(id): JobId,
) -> ApiResult<Response> {
    let job = find(&state, &tenant, &id).await?;
    if job.status != JobStatus::Succeeded {
        return Err(not_finished(&job));
    }
    let bytes = state
        .store
        .report(&id)
        .await?
        .ok_or_else(|| not_finished(&job))?;
    let mut res = bytes.into_response();
    res.headers_mut().insert(
        header::CONTENT_TYPE,
        HeaderValue::from_static("application/json"),
    );
    Ok(res)
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct PreviewParams {
    view: Option<String>,
    color: Option<String>,
    size: Option<String>,
    mesh: Option<String>,
}

/// Which mesh of a job a preview shows.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum PreviewMesh {
    Initial,
    Adapted,
}

/// `GET /v1/jobs/{id}/preview.png`: a PNG of the job's adapted mesh (a
/// succeeded job) or of its input mesh (`mesh=initial`, any stored job),
/// drawn by [`crate::render`]. The query (422) is checked before the job
/// (404, 409). Rendering runs on a blocking thread, a few at a time within
/// a budget of pixels (503 with `Retry-After` past it, see
/// [`super::preview_slots`]).
async fn preview(
    State(state): State<AppState>,
    tenant: Tenant,
    JobId(id): JobId,
    query: Result<Query<PreviewParams>, axum::extract::rejection::QueryRejection>,
) -> ApiResult<Response> {
    use crate::render::{self, ColorBy, Options, Size, View};
    let Query(q) = query.map_err(|e| ApiError::invalid("invalid-query", "query", e.body_text()))?;
    let bad = |field: &str, e: render::RenderError| ApiError::invalid("invalid-query", field, e);
    let view = match q.view.as_deref() {
        None => View::Surface,
        Some(v) => v.parse().map_err(|e| bad("view", e))?,
    };
    let color = match q.color.as_deref() {
        None => ColorBy::Quality,
        Some(c) => c.parse().map_err(|e| bad("color", e))?,
    };
    let size = match q.size.as_deref() {
        None => render::DEFAULT_SIZE,
        Some(s) => s.parse::<Size>().map_err(|e| bad("size", e))?,
    };
    let which = match q.mesh.as_deref() {
        None | Some("adapted") => PreviewMesh::Adapted,
        Some("initial") => PreviewMesh::Initial,
        Some(other) => {
            return Err(ApiError::invalid(
                "invalid-query",
                "mesh",
                format!("unknown mesh '{other}' (initial, adapted)"),
            ));
        }
    };
    let job = find(&state, &tenant, &id).await?;
    // held until the render has ended, on the blocking thread
    let permit = state.previews.try_admit(size)?;
    let bytes = match which {
        PreviewMesh::Initial => state
            .store
            .input(&id)
            .await?
            .ok_or_else(|| ApiError::job_not_found(&id))?,
        PreviewMesh::Adapted => {
            if job.status != JobStatus::Succeeded {
                return Err(not_finished(&job));
            }
            state
                .store
                .result(&id)
                .await?
                .ok_or_else(|| not_finished(&job))?
        }
    };
    let spec: JobSpec = serde_json::from_value(job.spec.clone()).map_err(ApiError::internal)?;
    let png = tokio::task::spawn_blocking(move || -> ApiResult<Vec<u8>> {
        let _permit = permit;
        let surface = spec.surface.build().map_err(ApiError::internal)?;
        let mut mesh = json_mesh::decode(&bytes).map_err(ApiError::internal)?;
        mesh.validate(&surface.domain())
            .map_err(ApiError::internal)?;
        let opts = Options {
            view,
            color,
            size: Some(size),
            label: match which {
                PreviewMesh::Initial => "INITIAL".into(),
                PreviewMesh::Adapted => "ADAPTED".into(),
            },
        };
        render::render_png(&mesh, surface.as_ref(), &opts).map_err(ApiError::internal)
    })
    .await
    .map_err(ApiError::internal)??;
    let mut res = png.into_response();
    res.headers_mut()
        .insert(header::CONTENT_TYPE, HeaderValue::from_static("image/png"));
    Ok(res)
}

/// How often the event stream looks at the job.
pub const EVENT_POLL: Duration = Duration::from_millis(200);

/// `GET /v1/jobs/{id}/events`: Server-Sent Events. An `update` event with the
/// job (as `GET /v1/jobs/{id}` shows it) whenever its status or progress
/// changes, and an `end` event once it has finished; the stream then closes.
/// It also closes when the server shuts down.
async fn events(
    State(state): State<AppState>,
    tenant: Tenant,
    JobId(id): JobId,
) -> ApiResult<Sse<impl Stream<Item = Result<Event, Infallible>>>> {
    let first = find(&state, &tenant, &id).await?;
    struct S {
        state: AppState,
        id: String,
        last: Option<(JobStatus, Option<usize>)>,
        pending: Option<JobRecord>,
        done: bool,
    }
    let init = S {
        state,
        id,
        last: None,
        pending: Some(first),
        done: false,
    };
    let stream = stream::unfold(init, |mut s| async move {
        if s.done {
            return None;
        }
        loop {
            let job = match s.pending.take() {
                Some(j) => Some(j),
                None => {
                    tokio::select! {
                        _ = tokio::time::sleep(EVENT_POLL) => {}
                        _ = s.state.shutdown.cancelled() => return None,
                    }
                    match s.state.store.get(&s.id).await {
                        Ok(j) => j,
                        Err(_) => continue,
                    }
                }
            };
            let Some(job) = job else {
                // deleted meanwhile
                s.done = true;
                return Some((Ok(Event::default().event("end").data("{}")), s));
            };
            let key = (job.status, job.progress.map(|p| p.iteration));
            if job.status.is_final() {
                s.done = true;
                let data = serde_json::to_string(&JobView::of(&job)).expect("serialisable");
                return Some((Ok(Event::default().event("end").data(data)), s));
            }
            if s.last != Some(key) {
                s.last = Some(key);
                let data = serde_json::to_string(&JobView::of(&job)).expect("serialisable");
                return Some((Ok(Event::default().event("update").data(data)), s));
            }
        }
    });
    Ok(Sse::new(stream).keep_alive(KeepAlive::default()))
}

#[cfg(test)]
mod tests {
    use super::ResultFormat;

    #[test]
    fn accept_negotiation() {
        assert_eq!(ResultFormat::negotiate(None), Some(ResultFormat::Json));
        assert_eq!(
            ResultFormat::negotiate(Some("model/gltf-binary")),
            Some(ResultFormat::Glb)
        );
        assert_eq!(
            ResultFormat::negotiate(Some("model/gltf+json;q=0.5, model/gltf-binary;q=0.9")),
            Some(ResultFormat::Glb)
        );
        assert_eq!(
            ResultFormat::negotiate(Some("*/*")),
            Some(ResultFormat::Json)
        );
        assert_eq!(ResultFormat::negotiate(Some("text/html")), None);
    }
}
