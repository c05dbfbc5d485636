//! Whether a connection is in use: its requests in flight, each counted from
//! the moment it reaches the service until its response body has been sent
//! or dropped (an event stream is in flight for as long as it streams), and
//! [`Activity::idle_expired`], which resolves once a connection has had
//! nothing in flight for longer than it may.
//!
//! hyper closes an HTTP/1 connection whose headers are late, but has no such
//! deadline for HTTP/2 (nor for the bytes that tell the two apart): a client
//! that sends the HTTP/2 preface and nothing else, or opens a connection and
//! never uses it, would hold it forever. This deadline covers both protocols.

use std::convert::Infallible;
use std::future::Future;
use std::pin::Pin;
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::task::{Context, Poll};
use std::time::Duration;

use axum::Router;
use axum::body::{Body, Bytes};
use axum::http::{Request, Response};
use axum::response::IntoResponse;
use tokio::sync::Notify;

use super::error::ApiError;

/// The requests in flight on one connection.
#[derive(Default)]
pub(crate) struct Activity {
    in_flight: AtomicUsize,
    changed: Notify,
}

/// One request in flight; dropping it ends it.
pub(crate) struct InFlight(Arc<Activity>);

impl Activity {
    fn begin(self: &Arc<Self>) -> InFlight {
        if self.in_flight.fetch_add(1, Ordering::SeqCst) == 0 {
            self.changed.notify_waiters();
        }
        InFlight(self.clone())
    }

    fn busy(&self) -> bool {
        self.in_flight.load(Ordering::SeqCst) > 0
    }

    /// Resolves once the connection has had no request in flight for `first`
    /// since it opened (before its first request), or for `idle` since its
    /// last request ended.
    pub(crate) async fn idle_expired(&self, first: Duration, idle: Duration) {
        let mut allowed = first;
        loop {
            let changed = self.changed.notified();
            tokio::pin!(changed);
            changed.as_mut().enable();
            if self.busy() {
                changed.await;
                allowed = idle;
                continue;
            }
            tokio::select! {
                _ = tokio::time::sleep(allowed) => {
                    if !self.busy() {
                        return;
                    }
                }
                _ = changed => {}
            }
            allowed = idle;
        }
    }
}

impl Drop for InFlight {
    fn drop(&mut self) {
        if self.0.in_flight.fetch_sub(1, Ordering::SeqCst) == 1 {
            self.0.changed.notify_waiters();
        }
    }
}

/// A response body that keeps its request in flight until it ends.
struct TrackedBody {
    inner: Body,
    _in_flight: InFlight,
}

impl http_body::Body for TrackedBody {
    type Data = Bytes;
    type Error = axum::Error;

    fn poll_frame(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
    ) -> Poll<Option<Result<http_body::Frame<Bytes>, axum::Error>>> {
        Pin::new(&mut self.inner).poll_frame(cx)
    }

    fn is_end_stream(&self) -> bool {
        self.inner.is_end_stream()
    }

    fn size_hint(&self) -> http_body::SizeHint {
        self.inner.size_hint()
    }
}

/// The routes a connection over the cap may still use: the health checks.
const HEALTH_ROUTES: &[&str] = &["/healthz", "/readyz"];

/// The app as one connection serves it: every request counted in the
/// connection's [`Activity`]; on a connection over the cap
/// (`over_cap`), every route but the health checks answers 503.
#[derive(Clone)]
pub(crate) struct Tracked {
    pub(crate) app: Router,
    pub(crate) activity: Arc<Activity>,
    pub(crate) over_cap: bool,
}

impl<B> tower::Service<Request<B>> for Tracked
where
    B: http_body::Body<Data = Bytes> + Send + 'static,
    B::Error: Into<axum::BoxError>,
{
    type Response = Response<Body>;
    type Error = Infallible;
    type Future = Pin<Box<dyn Future<Output = Result<Response<Body>, Infallible>> + Send>>;

    fn poll_ready(&mut self, _cx: &mut Context<'_>) -> Poll<Result<(), Infallible>> {
        Poll::Ready(Ok(()))
    }

    fn call(&mut self, req: Request<B>) -> Self::Future {
        let in_flight = self.activity.begin();
        if self.over_cap && !HEALTH_ROUTES.contains(&req.uri().path()) {
            let busy = ApiError::new(
                axum::http::StatusCode::SERVICE_UNAVAILABLE,
                "too-many-connections",
                "Too many connections",
                "the service holds as many connections as it may; retry later",
            )
            .retry_after(1)
            .into_response();
            return Box::pin(std::future::ready(Ok(busy)));
        }
        let served = tower::ServiceExt::oneshot(self.app.clone(), req.map(Body::new));
        Box::pin(async move {
            let response = served.await?;
            Ok(response.map(|inner| {
                Body::new(TrackedBody {
                    inner,
                    _in_flight: in_flight,
                })
            }))
        })
    }
}
