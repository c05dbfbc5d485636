//! The one error type of the API: an RFC 9457 problem (`application/problem+json`).

use axum::http::{HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use serde::Serialize;

use crate::jobs::StoreError;

/// A problem: status, a stable type, a title, and a detail naming the fault.
#[derive(Clone, Debug, Serialize)]
pub struct Problem {
    /// `urn:beltrami:problem:<slug>`.
    #[serde(rename = "type")]
    pub kind: String,
    pub title: &'static str,
    pub status: u16,
    pub detail: String,
    /// The request field at fault (`surface`, `params.lambda2`, `mesh`, …).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub field: Option<String>,
    #[serde(skip)]
    pub retry_after: Option<u64>,
    /// The `WWW-Authenticate` challenge of a 401.
    #[serde(skip)]
    pub www_authenticate: Option<String>,
}

/// The API's error.
#[derive(Clone, Debug)]
pub struct ApiError(pub Box<Problem>);

impl ApiError {
    pub fn new(status: StatusCode, slug: &str, title: &'static str, detail: impl ToString) -> Self {
        ApiError(Box::new(Problem {
            kind: format!("urn:beltrami:problem:{slug}"),
            title,
            status: status.as_u16(),
            detail: detail.to_string(),
            field: None,
            retry_after: None,
            www_authenticate: None,
        }))
    }

    pub fn field(mut self, field: impl Into<String>) -> Self {
        self.0.field = Some(field.into());
        self
    }

    pub fn retry_after(mut self, seconds: u64) -> Self {
        self.0.retry_after = Some(seconds);
        self
    }

    pub fn status(&self) -> StatusCode {
        StatusCode::from_u16(self.0.status).unwrap_or(StatusCode::INTERNAL_SERVER_ERROR)
    }

    pub fn bad_json(detail: impl ToString) -> Self {
        Self::new(
            StatusCode::BAD_REQUEST,
            "invalid-json",
            "Malformed JSON",
            detail,
        )
    }

    pub fn bad_request(slug: &str, detail: impl ToString) -> Self {
        Self::new(StatusCode::BAD_REQUEST, slug, "Bad request", detail)
    }

    pub fn invalid(slug: &str, field: &str, detail: impl ToString) -> Self {
        Self::new(
            StatusCode::UNPROCESSABLE_ENTITY,
            slug,
            "Invalid input",
            detail,
        )
        .field(field)
    }

    pub fn too_large(detail: impl ToString) -> Self {
        Self::new(
            StatusCode::PAYLOAD_TOO_LARGE,
            "too-large",
            "Request too large",
            detail,
        )
    }

    pub fn unsupported_media_type(detail: impl ToString) -> Self {
        Self::new(
            StatusCode::UNSUPPORTED_MEDIA_TYPE,
            "unsupported-media-type",
            "Unsupported media type",
            detail,
        )
    }

    pub fn not_acceptable(detail: impl ToString) -> Self {
        Self::new(
            StatusCode::NOT_ACCEPTABLE,
            "not-acceptable",
            "Not acceptable",
            detail,
        )
    }

    /// 401 with a `WWW-Authenticate: Bearer` challenge (RFC 6750), carrying
    /// `error` when a token was given but is unusable.
    pub fn unauthorized(slug: &str, detail: impl ToString, error: Option<&str>) -> Self {
        let mut e = Self::new(StatusCode::UNAUTHORIZED, slug, "Unauthorized", detail);
        e.0.www_authenticate = Some(match error {
            Some(code) => format!("Bearer realm=\"beltrami\", error=\"{code}\""),
            None => "Bearer realm=\"beltrami\"".to_string(),
        });
        e
    }

    /// 408: the request's body did not arrive in time.
    pub fn request_timeout(detail: impl ToString) -> Self {
        Self::new(
            StatusCode::REQUEST_TIMEOUT,
            "request-timeout",
            "Request timeout",
            detail,
        )
    }

    pub fn not_found(detail: impl ToString) -> Self {
        Self::new(StatusCode::NOT_FOUND, "not-found", "Not found", detail)
    }

    pub fn job_not_found(id: &str) -> Self {
        Self::not_found(format!("there is no job '{id}'"))
    }

    pub fn conflict(slug: &str, detail: impl ToString) -> Self {
        Self::new(StatusCode::CONFLICT, slug, "Conflict", detail)
    }

    pub fn method_not_allowed() -> Self {
        Self::new(
            StatusCode::METHOD_NOT_ALLOWED,
            "method-not-allowed",
            "Method not allowed",
            "this route does not answer that method",
        )
    }

    pub fn internal(detail: impl ToString) -> Self {
        Self::new(
            StatusCode::INTERNAL_SERVER_ERROR,
            "internal",
            "Internal error",
            detail,
        )
    }
}

impl From<StoreError> for ApiError {
    fn from(e: StoreError) -> Self {
        match e {
            StoreError::QueueFull { .. } => ApiError::new(
                StatusCode::SERVICE_UNAVAILABLE,
                "queue-full",
                "Queue full",
                e,
            )
            .retry_after(5),
            StoreError::TenantQueueFull { .. } => ApiError::new(
                StatusCode::TOO_MANY_REQUESTS,
                "tenant-queue-full",
                "Too many queued jobs",
                e,
            )
            .retry_after(5),
            StoreError::IdempotencyConflict { .. } => ApiError::invalid(
                "idempotency-key-reused",
                "Idempotency-Key",
                format!("{e}; send a new key for a new request"),
            ),
            StoreError::Unavailable(_) => ApiError::new(
                StatusCode::SERVICE_UNAVAILABLE,
                "store-unavailable",
                "Store unavailable",
                e,
            )
            .retry_after(5),
            StoreError::Backend(_) | StoreError::BadUrl(_) => {
                tracing::error!(error = %e, "store failure");
                ApiError::internal(e)
            }
        }
    }
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        let status = self.status();
        let body = serde_json::to_vec(&*self.0).expect("serialisable");
        let mut res = (status, body).into_response();
        let h = res.headers_mut();
        h.insert(
            header::CONTENT_TYPE,
            HeaderValue::from_static("application/problem+json"),
        );
        // A 413 or 408 leaves the request body unread: the connection cannot
        // carry another request, and saying so keeps a client from sending
        // its next one into a connection the server is closing.
        if matches!(self.0.status, 408 | 413) {
            h.insert(header::CONNECTION, HeaderValue::from_static("close"));
        }
        if let Some(s) = self.0.retry_after {
            h.insert(header::RETRY_AFTER, HeaderValue::from(s));
        }
        if let Some(c) = self
            .0
            .www_authenticate
            .as_deref()
            .and_then(|c| HeaderValue::from_str(c).ok())
        {
            h.insert(header::WWW_AUTHENTICATE, c);
        }
        res
    }
}

pub type ApiResult<T> = Result<T, ApiError>;
